//! Polynomial sums over a ray segment: the terms that are polynomials over the whole segment,
//! summed before they are bounded.

use super::interval::Interval;
use super::quadric::{axis_range, quadratic_deriv_range, QuadricBound};
use crate::quadric::RayQuadratic;
use std::ops::Add;

/// The terms of a ray segment `[tc - w, tc + w]` that are polynomials over the whole segment,
/// summed into one polynomial of degree 6 in `s = t - tc`: a base quadratic and the
/// perturbations `f Q³` whose Q is positive over the whole segment (there `max(Q, 0)³ = Q³`).
/// The enclosure of the sum ([`SegmentPoly::range`]) is then the Taylor bound of one
/// function, so bumps and dents whose values and slopes cancel are enclosed by what is left,
/// not by the sum of their separate ranges.
#[derive(Clone, Copy, Debug)]
pub struct SegmentPoly {
    /// Coefficients of `s⁰ … s⁶`.
    pub p: [f64; 7],
}

impl SegmentPoly {
    /// The quadratic `q` about `tc`.
    #[inline]
    pub fn quadratic(q: &RayQuadratic, tc: f64) -> Self {
        SegmentPoly {
            p: [q.eval(tc), q.deriv(tc), q.a, 0.0, 0.0, 0.0, 0.0],
        }
    }

    /// Add `f Q(s)³` for the quadratic `Q(s) = a s² + b s + c` (coefficients about the centre).
    #[inline]
    pub fn add_cube(&mut self, f: f64, a: f64, b: f64, c: f64) {
        // Q² = q4 s⁴ + q3 s³ + q2 s² + q1 s + q0.
        let q4 = a * a;
        let q3 = 2.0 * a * b;
        let q2 = b * b + 2.0 * a * c;
        let q1 = 2.0 * b * c;
        let q0 = c * c;
        let p = &mut self.p;
        p[6] += f * (q4 * a);
        p[5] += f * (q4 * b + q3 * a);
        p[4] += f * (q4 * c + q3 * b + q2 * a);
        p[3] += f * (q3 * c + q2 * b + q1 * a);
        p[2] += f * (q2 * c + q1 * b + q0 * a);
        p[1] += f * (q1 * c + q0 * b);
        p[0] += f * (q0 * c);
    }

    /// Enclosures of the value and the derivative over `s ∈ [-w, w]`. The derivative: the
    /// exact range of its terms up to the quadratic, plus `|k p_k| w^(k-1)` for each higher
    /// odd power of s and `[min(0, k p_k), max(0, k p_k)] w^(k-1)` for each higher even one.
    /// The value: where that derivative enclosure excludes zero the polynomial is monotone
    /// and its range is spanned by its values at the ends; otherwise the same bound as the
    /// derivative's, one degree up.
    #[inline(always)]
    pub fn range(&self, w: f64) -> (Interval, Interval) {
        let p = &self.p;
        let w2 = w * w;
        let w3 = w2 * w;
        let w4 = w2 * w2;
        let w5 = w4 * w;
        let even = |k: f64, wk: f64| (k.min(0.0) * wk, k.max(0.0) * wk);
        // P' = p1 + 2 p2 s + 3 p3 s² + 4 p4 s³ + 5 p5 s⁴ + 6 p6 s⁵.
        let d = axis_range(3.0 * p[3], 2.0 * p[2], w);
        let d3 = (4.0 * p[4]).abs() * w3;
        let (d4l, d4h) = even(5.0 * p[5], w4);
        let d5 = (6.0 * p[6]).abs() * w5;
        let deriv = Interval::new(p[1] + d.lo - d3 + d4l - d5, p[1] + d.hi + d3 + d4h + d5);
        let value = if deriv.lo > 0.0 || deriv.hi < 0.0 {
            let at = |s: f64| p.iter().rev().fold(0.0, |acc, c| acc * s + c);
            let (a, b) = (at(-w), at(w));
            Interval::new(a.min(b), a.max(b))
        } else {
            let v = axis_range(p[2], p[1], w);
            let o3 = p[3].abs() * w3;
            let o5 = p[5].abs() * w5;
            let (e4l, e4h) = even(p[4], w4);
            let (e6l, e6h) = even(p[6], w3 * w3);
            Interval::new(
                p[0] + v.lo - o3 + e4l - o5 + e6l,
                p[0] + v.hi + o3 + e4h + o5 + e6h,
            )
        };
        (value, deriv)
    }
}

/// The enclosures of value and derivative of one object's free form over a ray segment
/// `[tc - w, tc + w]`, summed term by term: [`SegmentSum::new`] with the base quadratic,
/// [`SegmentSum::add`] for each active perturbation, [`SegmentSum::finish`].
///
/// With [`QuadricBound::COMBINED_SEGMENTS`] (the Taylor method) the base and every
/// perturbation whose Q is positive over the whole segment go into one [`SegmentPoly`], and
/// only the perturbations whose support ends inside the segment are enclosed one by one;
/// otherwise every term is enclosed on its own and the enclosures are added.
#[derive(Clone, Copy, Debug)]
pub struct SegmentSum {
    poly: SegmentPoly,
    value: Interval,
    deriv: Interval,
}

impl SegmentSum {
    /// The base quadratic `q` of the object.
    #[inline]
    pub fn new<B: QuadricBound>(q: &RayQuadratic, tc: f64, w: f64) -> Self {
        if B::COMBINED_SEGMENTS {
            SegmentSum {
                poly: SegmentPoly::quadratic(q, tc),
                value: Interval::point(0.0),
                deriv: Interval::point(0.0),
            }
        } else {
            SegmentSum {
                poly: SegmentPoly { p: [0.0; 7] },
                value: B::enclose_ray(q, tc, w),
                deriv: quadratic_deriv_range(q, tc, w),
            }
        }
    }

    /// Add the perturbation `f max(Q, 0)³` with `Q = q` along the ray.
    #[inline]
    pub fn add<B: QuadricBound>(&mut self, q: &RayQuadratic, f: f64, tc: f64, w: f64) {
        let e = B::enclose_ray(q, tc, w);
        if e.hi <= 0.0 {
            return;
        }
        if B::COMBINED_SEGMENTS && e.lo > 0.0 {
            self.poly.add_cube(f, q.a, q.deriv(tc), q.eval(tc));
            return;
        }
        let (l, h) = (e.lo.max(0.0), e.hi.max(0.0));
        self.value = self.value.add(Interval::new(l * l * l, h * h * h).scale(f));
        // (The shape bound of `cube_slope_bound` holds here too, for a < 0, but on the 1D
        // segments its extra work costs more than the segments it saves.)
        let d = Interval::new(l * l, h * h)
            .nonneg_mul(quadratic_deriv_range(q, tc, w))
            .scale(3.0 * f);
        self.deriv = self.deriv.add(d);
    }

    /// The enclosures of value and derivative over the segment of half-width `w`.
    #[inline]
    pub fn finish<B: QuadricBound>(&self, w: f64) -> (Interval, Interval) {
        if B::COMBINED_SEGMENTS {
            let (v, d) = self.poly.range(w);
            (v.add(self.value), d.add(self.deriv))
        } else {
            (self.value, self.deriv)
        }
    }
}
