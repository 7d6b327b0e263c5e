//! Enclosures of the scene function over cells: the paper's Taylor bound, generalised.
//!
//! The paper tests a cell B(P, δ) by expanding f about the cell centre P and checking
//! `|f0| - Σ_h F_h δ^h >= 0` (then the cell cannot hold a zero). Here the same expansion gives a
//! two-sided enclosure `[lo, hi]` of the function over a box cell with centre P and half-widths
//! `h = (hx, hy, hz)`:
//!
//! - a quadric is exact at second order: `q(P + d) = q(P) + ∇q(P)·d + Σ a_ii d_i² + Σ a_ij d_i d_j`,
//!   so `q ∈ q(P) ± Σ|∂_i q| h_i + [Σ min(0, a_ii) h_i², Σ max(0, a_ii) h_i²] ± Σ |a_ij| h_i h_j`;
//! - a perturbation `f max(Q, 0)³` is bounded through the monotonicity of `s ↦ max(s, 0)³`:
//!   `[max(lo_Q, 0)³, max(hi_Q, 0)³]` times f. When `hi_Q < 0` the term is identically zero in
//!   the cell and drops out of it and of every cell inside it;
//! - set operations are monotone in both arguments, so `max`, `min` and `min(a, -b)` apply to
//!   the interval ends.
//!
//! The cell holds no surface point when `lo > 0` (all inside) or `hi < 0` (all outside). The
//! math, and how tight it is against plain interval arithmetic, is in docs/taylor-bound.md.
//! [`IntervalMethod`] is that plain interval arithmetic (the `interval` method and the
//! comparison).

use crate::flat::{FlatPert, FlatScene, Op};
use glam::DVec3;

use crate::quadric::{coef, Isotropic, Quadric, RayQuadratic};

/// A closed interval `[lo, hi]`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Interval {
    /// Lower end.
    pub lo: f64,
    /// Upper end.
    pub hi: f64,
}

impl Interval {
    /// `[lo, hi]`.
    #[inline]
    pub const fn new(lo: f64, hi: f64) -> Self {
        Interval { lo, hi }
    }
    /// The point interval `[v, v]`.
    #[inline]
    pub const fn point(v: f64) -> Self {
        Interval { lo: v, hi: v }
    }
    /// Whether `v` lies in the interval.
    #[inline]
    pub fn contains(&self, v: f64) -> bool {
        self.lo <= v && v <= self.hi
    }
    /// Whether the interval contains zero (the cell may hold the surface).
    #[inline]
    pub fn straddles_zero(&self) -> bool {
        self.lo <= 0.0 && self.hi >= 0.0
    }
    /// Width `hi - lo`.
    #[inline]
    pub fn width(&self) -> f64 {
        self.hi - self.lo
    }
    /// Sum.
    #[inline]
    pub fn add(self, o: Interval) -> Interval {
        Interval::new(self.lo + o.lo, self.hi + o.hi)
    }
    /// Product with a scalar.
    #[inline]
    pub fn scale(self, k: f64) -> Interval {
        // Both products, then a select on the sign (the same values as a branch; the sign of
        // k is data, e.g. perturbations alternating between bumps and dents, and a branch on
        // it is mispredicted half the time).
        let (a, b) = (k * self.lo, k * self.hi);
        let neg = k < 0.0;
        Interval::new(if neg { b } else { a }, if neg { a } else { b })
    }
    /// Product of two intervals.
    #[inline]
    pub fn mul(self, o: Interval) -> Interval {
        let a = self.lo * o.lo;
        let b = self.lo * o.hi;
        let c = self.hi * o.lo;
        let d = self.hi * o.hi;
        Interval::new(a.min(b).min(c).min(d), a.max(b).max(c).max(d))
    }
    /// [`Interval::mul`] for a non-negative `self` (`0 <= lo <= hi`), the squared ranges of the
    /// perturbation slopes: the same interval from two products and two selects instead of
    /// four products and six comparisons. Unlike `mul`'s `min`/`max`, which drop a NaN product,
    /// a NaN end stays NaN here, so a sign test on it fails (the safe way).
    #[inline]
    pub fn nonneg_mul(self, o: Interval) -> Interval {
        debug_assert!(self.lo >= 0.0 && self.lo <= self.hi);
        let lo = if o.lo < 0.0 { self.hi } else { self.lo } * o.lo;
        let hi = if o.hi > 0.0 { self.hi } else { self.lo } * o.hi;
        Interval::new(lo, hi)
    }
    /// Square (tight: non-negative).
    #[inline]
    pub fn sqr(self) -> Interval {
        let a = self.lo * self.lo;
        let b = self.hi * self.hi;
        if self.lo >= 0.0 {
            Interval::new(a, b)
        } else if self.hi <= 0.0 {
            Interval::new(b, a)
        } else {
            Interval::new(0.0, a.max(b))
        }
    }
    /// `max(a, b)` elementwise.
    #[inline]
    pub fn max(self, o: Interval) -> Interval {
        Interval::new(self.lo.max(o.lo), self.hi.max(o.hi))
    }
    /// `min(a, b)` elementwise.
    #[inline]
    pub fn min(self, o: Interval) -> Interval {
        Interval::new(self.lo.min(o.lo), self.hi.min(o.hi))
    }
    /// Negation.
    #[inline]
    pub fn neg(self) -> Interval {
        Interval::new(-self.hi, -self.lo)
    }
    /// Smallest interval holding both.
    #[inline]
    pub fn hull(self, o: Interval) -> Interval {
        Interval::new(self.lo.min(o.lo), self.hi.max(o.hi))
    }
    /// The enclosure of `f · max(q, 0)³` for `q` in `self`.
    #[inline]
    pub fn clamped_cube_times(self, f: f64) -> Interval {
        let l = self.lo.max(0.0);
        let h = self.hi.max(0.0);
        Interval::new(l * l * l, h * h * h).scale(f)
    }
}

/// A box cell: centre and half-widths.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Cell {
    /// Centre P.
    pub center: DVec3,
    /// Half-widths (>= 0) per axis.
    pub half: DVec3,
}

impl Cell {
    /// The cell spanning two corners.
    pub fn from_corners(min: DVec3, max: DVec3) -> Self {
        Cell {
            center: 0.5 * (min + max),
            half: 0.5 * (max - min),
        }
    }
    /// Lower corner.
    pub fn min(&self) -> DVec3 {
        self.center - self.half
    }
    /// Upper corner.
    pub fn max(&self) -> DVec3 {
        self.center + self.half
    }
}

/// Exact range of `a d² + g d` for `d ∈ [-h, h]`.
#[inline]
fn axis_range(a: f64, g: f64, h: f64) -> Interval {
    let lin = g.abs() * h;
    let sq = a * h * h;
    // Ends of the interval: a h² ± g h.
    let (mut lo, mut hi) = (sq - lin, sq + lin);
    // The vertex d* = -g / (2a), when inside, is the other extreme.
    if a != 0.0 && g.abs() < 2.0 * a.abs() * h {
        let v = -g * g / (4.0 * a);
        if a > 0.0 {
            lo = v;
        } else {
            hi = v;
        }
    }
    Interval::new(lo, hi)
}

/// Taylor enclosure of a quadric over a box cell, expanded about the cell centre.
///
/// `q(P + d) = q(P) + Σ_i (a_ii d_i² + ∂_i q(P) d_i) + Σ_{i<j} a_ij d_i d_j`: each axis' part is a
/// univariate quadratic whose exact range over `[-h_i, h_i]` is taken (ends and vertex), the
/// cross terms are bounded by `|a_ij| h_i h_j`. This contains the paper's
/// `|f0| - F_1 δ - F_2 δ²` test as a special case and is never looser than it.
#[inline]
pub fn quadric_taylor(q: &Quadric, cell: &Cell) -> Interval {
    let c = &q.c;
    let p = cell.center;
    let [hx, hy, hz] = cell.half.to_array();
    let f0 = q.eval(p);
    let g = q.grad(p);
    let rx = axis_range(c[coef::XX], g[0], hx);
    let ry = axis_range(c[coef::YY], g[1], hy);
    let rz = axis_range(c[coef::ZZ], g[2], hz);
    let cross =
        c[coef::XY].abs() * hx * hy + c[coef::XZ].abs() * hx * hz + c[coef::YZ].abs() * hy * hz;
    Interval::new(
        f0 + rx.lo + ry.lo + rz.lo - cross,
        f0 + rx.hi + ry.hi + rz.hi + cross,
    )
}

/// The paper's bound as printed, generalised to a box: `q(P) ± (Σ|∂_i q| h_i + Σ|a_ij| h_i h_j)`
/// with the squares taken one-sided (`d_i² ∈ [0, h_i²]`). Kept for comparison; looser than
/// [`quadric_taylor`] on long cells.
#[inline]
pub fn quadric_taylor_paper(q: &Quadric, cell: &Cell) -> Interval {
    let c = &q.c;
    let p = cell.center;
    let [hx, hy, hz] = cell.half.to_array();
    let f0 = q.eval(p);
    let g = q.grad(p);
    let lin = g[0].abs() * hx + g[1].abs() * hy + g[2].abs() * hz;
    let (sx, sy, sz) = (
        c[coef::XX] * hx * hx,
        c[coef::YY] * hy * hy,
        c[coef::ZZ] * hz * hz,
    );
    let sq_lo = sx.min(0.0) + sy.min(0.0) + sz.min(0.0);
    let sq_hi = sx.max(0.0) + sy.max(0.0) + sz.max(0.0);
    let cross =
        c[coef::XY].abs() * hx * hy + c[coef::XZ].abs() * hx * hz + c[coef::YZ].abs() * hy * hz;
    Interval::new(f0 - lin + sq_lo - cross, f0 + lin + sq_hi + cross)
}

/// Taylor enclosure of a ray quadratic over `t ∈ [tc - w, tc + w]`, expanded about `tc`.
#[inline]
pub fn quadratic_taylor(q: &RayQuadratic, tc: f64, w: f64) -> Interval {
    let f0 = q.eval(tc);
    let r = axis_range(q.a, q.deriv(tc), w);
    Interval::new(f0 + r.lo, f0 + r.hi)
}

/// Enclosure of a ray quadratic's derivative `2 a t + b` over `[tc - w, tc + w]` (exact).
#[inline]
pub fn quadratic_deriv_range(q: &RayQuadratic, tc: f64, w: f64) -> Interval {
    let d0 = q.deriv(tc);
    let k = (2.0 * q.a * w).abs();
    Interval::new(d0 - k, d0 + k)
}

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

/// The first-order Taylor form of one object's free form over a box cell, summed before it is
/// bounded: the value at the centre and the gradient there of the base quadric and of every
/// sphere-shaped perturbation positive over the whole cell, plus each term's own bound of
/// what the linear part leaves out; the perturbations whose support ends inside the cell are
/// added by their separate ranges. The gradients of bumps and dents that lean against each
/// other cancel before the bound is taken, unlike in the sum of the terms' ranges.
#[derive(Clone, Copy, Debug)]
pub struct CellSum(FirstOrder);

/// A first-order Taylor form about a box's centre under construction: the value `c0` and the
/// gradient `g` there, the terms' bounds of what the linear part leaves out (`rest`), and the
/// box's squared half-diagonal `d2`.
#[derive(Clone, Copy, Debug)]
struct FirstOrder {
    c0: f64,
    g: [f64; 3],
    rest: Interval,
    d2: f64,
}

impl FirstOrder {
    #[inline]
    fn new(cell: &Cell) -> Self {
        let h = cell.half;
        FirstOrder {
            c0: 0.0,
            g: [0.0; 3],
            rest: Interval::point(0.0),
            d2: h[0] * h[0] + h[1] * h[1] + h[2] * h[2],
        }
    }

    /// The offset `e = centre - m` of the box's centre from a sphere-shaped Q's, and Q there.
    #[inline]
    fn centre(s: &Isotropic, cell: &Cell) -> ([f64; 3], f64) {
        let e = [
            cell.center[0] - s.m[0],
            cell.center[1] - s.m[1],
            cell.center[2] - s.m[2],
        ];
        (e, s.w - s.k * (e[0] * e[0] + e[1] * e[1] + e[2] * e[2]))
    }
}

impl CellSum {
    /// Nothing yet over `cell`.
    #[inline]
    pub fn new(cell: &Cell) -> Self {
        CellSum(FirstOrder::new(cell))
    }

    /// Add `f max(Q, 0)³` for the sphere-shaped `Q = s` whose range over the cell is `q`.
    #[inline]
    pub fn add_isotropic(&mut self, s: &Isotropic, f: f64, q: Interval, cell: &Cell) {
        if q.hi <= 0.0 {
            return;
        }
        let t = &mut self.0;
        if q.lo <= 0.0 {
            t.rest = t.rest.add(q.clamped_cube_times(f));
            return;
        }
        let (e, q0) = FirstOrder::centre(s, cell);
        // Q = q0 + u over the cell, u in [q.lo - q0, q.hi - q0]; f (q0 + u)³ - f q0³ -
        // 3 f q0² ∇Q·d = f (-3 q0² k |d|² + 3 q0 u² + u³).
        let (ul, uh) = (q.lo - q0, q.hi - q0);
        let k3 = 3.0 * q0 * q0;
        let r = Interval::new(
            -k3 * s.k * t.d2 + ul * ul * ul,
            3.0 * q0 * ul.abs().max(uh.abs()).powi(2) + uh * uh * uh,
        );
        t.rest = t.rest.add(r.scale(f));
        t.c0 += f * q0 * q0 * q0;
        let m = -2.0 * s.k * f * k3;
        for (g, e) in t.g.iter_mut().zip(e) {
            *g += m * e;
        }
    }

    /// Add `f max(Q, 0)³` for any quadric `Q = q` whose quadratic part is at least
    /// `-max_k |d|²` (an ellipsoid's: [`crate::Ellipsoidal::max_k`]) and whose range over the
    /// cell is `range`: [`Self::add_isotropic`]'s form, with Q's value and gradient at the
    /// centre and `Q(P + d) - Q(P) - ∇Q·d` in `[-max_k |d|², 0]`.
    #[inline]
    pub fn add_quadric(&mut self, q: &Quadric, max_k: f64, f: f64, range: Interval, cell: &Cell) {
        if range.hi <= 0.0 {
            return;
        }
        let t = &mut self.0;
        if range.lo <= 0.0 {
            t.rest = t.rest.add(range.clamped_cube_times(f));
            return;
        }
        let q0 = q.eval(cell.center);
        let g = q.grad(cell.center);
        // f (q0 + u)³ - f q0³ - 3 f q0² ∇Q·d = f (3 q0² (u - ∇Q·d) + 3 q0 u² + u³).
        let (ul, uh) = (range.lo - q0, range.hi - q0);
        let k3 = 3.0 * q0 * q0;
        let r = Interval::new(
            -k3 * max_k * t.d2 + ul * ul * ul,
            3.0 * q0 * ul.abs().max(uh.abs()).powi(2) + uh * uh * uh,
        );
        t.rest = t.rest.add(r.scale(f));
        t.c0 += f * q0 * q0 * q0;
        let m = f * k3;
        for (gi, g) in t.g.iter_mut().zip(g.to_array()) {
            *gi += m * g;
        }
    }

    /// The enclosure with the base quadric `base` over the cell.
    #[inline]
    pub fn finish(&self, base: &Quadric, cell: &Cell) -> Interval {
        let t = &self.0;
        let c = &base.c;
        let p = cell.center;
        let [hx, hy, hz] = cell.half.to_array();
        let gb = base.grad(p);
        let rx = axis_range(c[coef::XX], gb[0] + t.g[0], hx);
        let ry = axis_range(c[coef::YY], gb[1] + t.g[1], hy);
        let rz = axis_range(c[coef::ZZ], gb[2] + t.g[2], hz);
        let cross =
            c[coef::XY].abs() * hx * hy + c[coef::XZ].abs() * hx * hz + c[coef::YZ].abs() * hy * hz;
        let f0 = base.eval(p) + t.c0;
        Interval::new(
            f0 + rx.lo + ry.lo + rz.lo - cross + t.rest.lo,
            f0 + rx.hi + ry.hi + rz.hi + cross + t.rest.hi,
        )
    }
}

/// [`CellSum`] for the slope along the orthographic rays, `d/dt` along `(0, 0, -1)`: the
/// slope of the base quadric (linear in X) and of each sphere-shaped perturbation positive
/// over the cell as one first-order Taylor form about the centre, each term's second-order
/// bound added; the perturbations whose support ends inside the cell by their own ranges.
#[derive(Clone, Copy, Debug)]
pub struct CellSlopeSum(FirstOrder);

impl CellSlopeSum {
    /// Nothing yet over `cell`.
    #[inline]
    pub fn new(cell: &Cell) -> Self {
        CellSlopeSum(FirstOrder::new(cell))
    }

    /// Add the slope of a perturbation whose support ends inside the cell, by its own
    /// enclosure `d`.
    #[inline]
    pub fn add_apart(&mut self, d: Interval) {
        self.0.rest = self.0.rest.add(d);
    }

    /// Add the slope of `f Q³` for the sphere-shaped `Q = s` positive over the cell, where
    /// its range is `q` (`q.lo > 0`).
    #[inline]
    pub fn add_isotropic(&mut self, s: &Isotropic, f: f64, q: Interval, cell: &Cell) {
        debug_assert!(q.lo > 0.0);
        let t = &mut self.0;
        let (e, q0) = FirstOrder::centre(s, cell);
        // d/dt f Q³ = 6 f k Q² ζ with ζ = z - m_z. With Q = q0 + u, ζ = ζ0 + d_z and
        // u = ∇Q·d - k |d|²: 6 f k [q0² ζ0 + q0² d_z + 2 q0 ζ0 ∇Q·d] plus
        // 6 f k [-2 q0 ζ0 k |d|² + 2 q0 u d_z + u² ζ].
        let c = 6.0 * f * s.k;
        let z0 = e[2];
        let (ul, uh) = (q.lo - q0, q.hi - q0);
        let hz = cell.half[2];
        let zeta = Interval::new(z0 - hz, z0 + hz);
        let um = ul.abs().max(uh.abs());
        let u2 = Interval::new(
            if ul <= 0.0 && uh >= 0.0 {
                0.0
            } else {
                ul.abs().min(uh.abs()).powi(2)
            },
            um * um,
        );
        let t1 = -2.0 * q0 * z0 * s.k;
        let r = Interval::new(t1.min(0.0) * t.d2, t1.max(0.0) * t.d2)
            .add(Interval::new(-2.0 * q0 * um * hz, 2.0 * q0 * um * hz))
            .add(u2.mul(zeta));
        t.rest = t.rest.add(r.scale(c));
        t.c0 += c * q0 * q0 * z0;
        // ∇Q = -2k e.
        let m = -4.0 * c * q0 * z0 * s.k;
        t.g[0] += m * e[0];
        t.g[1] += m * e[1];
        t.g[2] += m * e[2] + c * q0 * q0;
    }

    /// [`Self::add_isotropic`] for any quadric `Q = q` positive over the cell (`range.lo >
    /// 0`) whose quadratic part is at least `-max_k |d|²`: the slope `3 f Q² s`, with
    /// `s = -∂Q/∂z = s0 + σ·d` linear, as `3 f [q0² s0 + (q0² σ + 2 q0 s0 ∇Q)·d]` plus
    /// `3 f [2 q0 s0 v + 2 q0 u σ·d + u² s]`, `u = Q - q0`, `v = u - ∇Q·d ∈ [-max_k |d|², 0]`.
    #[inline]
    pub fn add_quadric(&mut self, q: &Quadric, max_k: f64, f: f64, range: Interval, cell: &Cell) {
        debug_assert!(range.lo > 0.0);
        let t = &mut self.0;
        let c = &q.c;
        let q0 = q.eval(cell.center);
        let g = q.grad(cell.center);
        let s0 = -g[2];
        let sigma = [-c[coef::XZ], -c[coef::YZ], -2.0 * c[coef::ZZ]];
        let h = cell.half;
        let lin = sigma[0].abs() * h[0] + sigma[1].abs() * h[1] + sigma[2].abs() * h[2];
        let (ul, uh) = (range.lo - q0, range.hi - q0);
        let um = ul.abs().max(uh.abs());
        let u2 = Interval::new(
            if ul <= 0.0 && uh >= 0.0 {
                0.0
            } else {
                ul.abs().min(uh.abs()).powi(2)
            },
            um * um,
        );
        let t1 = -2.0 * q0 * s0 * max_k;
        let r = Interval::new(t1.min(0.0) * t.d2, t1.max(0.0) * t.d2)
            .add(Interval::new(-2.0 * q0 * um * lin, 2.0 * q0 * um * lin))
            .add(u2.mul(Interval::new(s0 - lin, s0 + lin)));
        let c3 = 3.0 * f;
        t.rest = t.rest.add(r.scale(c3));
        t.c0 += c3 * q0 * q0 * s0;
        let (a, b) = (c3 * q0 * q0, c3 * 2.0 * q0 * s0);
        for i in 0..3 {
            t.g[i] += a * sigma[i] + b * g[i];
        }
    }

    /// The enclosure with the base quadric `base` over the cell.
    #[inline]
    pub fn finish(&self, base: &Quadric, cell: &Cell) -> Interval {
        let t = &self.0;
        let c = &base.c;
        let [x, y, z] = cell.center.to_array();
        let [hx, hy, hz] = cell.half.to_array();
        // The base's slope -∂z F, linear: at the centre and its gradient.
        let s0 = -(2.0 * c[coef::ZZ] * z + c[coef::XZ] * x + c[coef::YZ] * y + c[coef::Z]) + t.c0;
        let g = [
            t.g[0] - c[coef::XZ],
            t.g[1] - c[coef::YZ],
            t.g[2] - 2.0 * c[coef::ZZ],
        ];
        let lin = g[0].abs() * hx + g[1].abs() * hy + g[2].abs() * hz;
        Interval::new(s0 - lin + t.rest.lo, s0 + lin + t.rest.hi)
    }
}

/// Plain interval arithmetic on the monomial form (about the origin), for comparison and for
/// the `interval` method: every monomial is enclosed from the coordinate intervals.
pub fn quadric_interval(q: &Quadric, cell: &Cell) -> Interval {
    let c = &q.c;
    let lo = cell.min();
    let hi = cell.max();
    let x = Interval::new(lo[0], hi[0]);
    let y = Interval::new(lo[1], hi[1]);
    let z = Interval::new(lo[2], hi[2]);
    x.sqr()
        .scale(c[coef::XX])
        .add(y.sqr().scale(c[coef::YY]))
        .add(z.sqr().scale(c[coef::ZZ]))
        .add(x.mul(y).scale(c[coef::XY]))
        .add(x.mul(z).scale(c[coef::XZ]))
        .add(y.mul(z).scale(c[coef::YZ]))
        .add(x.scale(c[coef::X]))
        .add(y.scale(c[coef::Y]))
        .add(z.scale(c[coef::Z]))
        .add(Interval::point(c[coef::C]))
}

/// [`isotropic_range`] and [`isotropic_line_max_z`] together, from the squared distances per
/// axis between the centre and the nearest and the farthest point of the box.
#[inline]
pub fn isotropic_range_line_max_z(s: &Isotropic, cell: &Cell) -> (Interval, f64) {
    let mut near = [0.0; 3];
    let mut far = [0.0; 3];
    for i in 0..3 {
        let e = (cell.center[i] - s.m[i]).abs();
        let n = (e - cell.half[i]).max(0.0);
        let f = e + cell.half[i];
        near[i] = n * n;
        far[i] = f * f;
    }
    let lateral = near[0] + near[1];
    (
        Interval::new(
            s.w - s.k * (far[0] + far[1] + far[2]),
            s.w - s.k * (lateral + near[2]),
        ),
        s.w - s.k * lateral,
    )
}

/// The range of an isotropic quadric `w - k |X - m|²` over a box cell: `w - k` times the
/// squared distance from m to the farthest and the nearest point of the box. This is
/// [`quadric_taylor`]'s bound (each axis' quadratic has its exact range; there are no cross
/// terms) computed about m instead of the cell centre: the same interval up to rounding, in
/// about a fifth of the operations and without its divisions.
#[inline]
pub fn isotropic_range(s: &Isotropic, cell: &Cell) -> Interval {
    isotropic_range_line_max_z(s, cell).0
}

/// The largest value of an isotropic quadric on the lines parallel to z through a box cell
/// (at the point of the cell's x-y rectangle nearest to m, and z = m_z): the `w` of
/// [`cube_slope_bound`] for the orthographic rays.
#[inline]
pub fn isotropic_line_max_z(s: &Isotropic, cell: &Cell) -> f64 {
    isotropic_range_line_max_z(s, cell).1
}

/// The derivative of an isotropic quadric along the direction `(0, 0, -1)` over a box cell,
/// `2k (z - m_z)` for z in the cell's z range (exact; [`quadric_slope_minus_z`]'s bound).
#[inline]
pub fn isotropic_slope_minus_z(s: &Isotropic, cell: &Cell) -> Interval {
    let k2 = 2.0 * s.k;
    let e = cell.center[2] - s.m[2];
    Interval::new(k2 * (e - cell.half[2]), k2 * (e + cell.half[2]))
}

/// How to enclose one quadric over a cell.
pub trait QuadricBound {
    /// Enclosure of `q` over `cell`.
    fn enclose(q: &Quadric, cell: &Cell) -> Interval;
    /// Enclosure of a perturbation's quadric over `cell` ([`Self::enclose`] of `p.q`, unless
    /// the method has a direct form for it).
    #[inline]
    fn enclose_pert(p: &FlatPert, cell: &Cell) -> Interval {
        Self::enclose(&p.q, cell)
    }
    /// [`Self::enclose_pert`], and for a sphere-shaped perturbation also its
    /// [`isotropic_line_max_z`] (NaN for others).
    #[inline]
    fn enclose_pert_line_max(p: &FlatPert, cell: &Cell) -> (Interval, f64) {
        let w = p
            .iso
            .as_ref()
            .map_or(f64::NAN, |s| isotropic_line_max_z(s, cell));
        (Self::enclose_pert(p, cell), w)
    }
    /// Enclosure of a ray quadratic over `t ∈ [tc - w, tc + w]`.
    fn enclose_ray(q: &RayQuadratic, tc: f64, w: f64) -> Interval;
    /// Whether [`Self::enclose_pert`] of a sphere-shaped perturbation is its range over the
    /// box ([`isotropic_range`]), which only shrinks with the box: a coarser pre-filter above
    /// (the box of the support) then changes no list of the cells below.
    const EXACT_ISOTROPIC: bool = false;
    /// Whether the 1D search along a ray encloses the terms that are polynomials over a
    /// segment as one polynomial ([`SegmentSum`]) rather than one by one.
    const COMBINED_SEGMENTS: bool = false;
}

/// The paper's Taylor bound about the cell centre.
pub struct TaylorMethod;
/// Plain interval arithmetic about the origin.
pub struct IntervalMethod;
/// The paper's bound as printed ([`quadric_taylor_paper`]), for comparison.
pub struct PaperTaylorMethod;

impl QuadricBound for PaperTaylorMethod {
    #[inline]
    fn enclose(q: &Quadric, cell: &Cell) -> Interval {
        quadric_taylor_paper(q, cell)
    }
    #[inline]
    fn enclose_ray(q: &RayQuadratic, tc: f64, w: f64) -> Interval {
        let f0 = q.eval(tc);
        let lin = q.deriv(tc).abs() * w;
        let s = q.a * w * w;
        Interval::new(f0 - lin + s.min(0.0), f0 + lin + s.max(0.0))
    }
}

impl QuadricBound for TaylorMethod {
    const EXACT_ISOTROPIC: bool = true;
    const COMBINED_SEGMENTS: bool = true;
    #[inline]
    fn enclose(q: &Quadric, cell: &Cell) -> Interval {
        quadric_taylor(q, cell)
    }
    /// Sphere-shaped perturbations through [`isotropic_range`] (the same bound).
    #[inline]
    fn enclose_pert(p: &FlatPert, cell: &Cell) -> Interval {
        match &p.iso {
            Some(s) => isotropic_range(s, cell),
            None => quadric_taylor(&p.q, cell),
        }
    }
    #[inline]
    fn enclose_pert_line_max(p: &FlatPert, cell: &Cell) -> (Interval, f64) {
        match &p.iso {
            Some(s) => isotropic_range_line_max_z(s, cell),
            None => (quadric_taylor(&p.q, cell), f64::NAN),
        }
    }
    #[inline]
    fn enclose_ray(q: &RayQuadratic, tc: f64, w: f64) -> Interval {
        quadratic_taylor(q, tc, w)
    }
}
impl QuadricBound for IntervalMethod {
    #[inline]
    fn enclose(q: &Quadric, cell: &Cell) -> Interval {
        quadric_interval(q, cell)
    }
    #[inline]
    fn enclose_ray(q: &RayQuadratic, tc: f64, w: f64) -> Interval {
        let t = Interval::new(tc - w, tc + w);
        t.sqr()
            .scale(q.a)
            .add(t.scale(q.b))
            .add(Interval::point(q.c))
    }
}

/// Work counters of enclosure evaluations.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Counters {
    /// Cells enclosed.
    pub cells: u64,
    /// Terms (base quadrics and perturbations) evaluated.
    pub terms: u64,
}

/// The perturbations still active in a cell: global indices into [`FlatScene::perts`],
/// sorted, grouped by object. A child cell's list is a subset of its parent's.
pub type ActiveList = Vec<u32>;

/// The enclosure of every object's free form over a cell, restricted to the active
/// perturbations `active`; the perturbations that can be non-zero in the cell are written to
/// `out` (the child list). Per-object enclosures go to `objs` (indexed by object).
pub fn enclose_objects<B: QuadricBound>(
    scene: &FlatScene,
    cell: &Cell,
    active: &[u32],
    out: &mut ActiveList,
    objs: &mut Vec<Interval>,
    counters: &mut Counters,
) {
    out.clear();
    objs.clear();
    counters.cells += 1;
    counters.terms += (scene.objects.len() + active.len()) as u64;
    for o in &scene.objects {
        objs.push(B::enclose(&o.base, cell));
    }
    let mut sums = ObjectSums::new(objs);
    for &i in active {
        let p = &scene.perts[i as usize];
        let q = B::enclose_pert(p, cell);
        if q.hi > 0.0 {
            out.push(i);
            sums.add(p.object, q.clamped_cube_times(p.f));
        }
    }
}

/// Adds perturbations' enclosures to their objects' (`objs[object]`), keeping a one-object
/// scene's sum in a register until dropped (the same additions in the same order: the same
/// intervals as adding in place).
pub struct ObjectSums<'a> {
    objs: &'a mut [Interval],
    single: bool,
    sum: Interval,
}

impl<'a> ObjectSums<'a> {
    /// Sums starting from the objects' current enclosures.
    #[inline]
    pub fn new(objs: &'a mut [Interval]) -> Self {
        let single = objs.len() == 1;
        let sum = objs.first().copied().unwrap_or(Interval::point(0.0));
        ObjectSums { objs, single, sum }
    }
    /// Add `e` to object `object`'s enclosure.
    #[inline]
    pub fn add(&mut self, object: u32, e: Interval) {
        if self.single {
            self.sum = self.sum.add(e);
        } else {
            let r = &mut self.objs[object as usize];
            *r = r.add(e);
        }
    }
}

impl Drop for ObjectSums<'_> {
    #[inline]
    fn drop(&mut self) {
        if self.single {
            self.objs[0] = self.sum;
        }
    }
}

/// Apply the set-operation program to per-object enclosures.
pub fn enclose_program(program: &[Op], objs: &[Interval], stack: &mut Vec<Interval>) -> Interval {
    stack.clear();
    for op in program {
        match *op {
            Op::Push(o) => stack.push(objs[o as usize]),
            op => {
                let b = stack.pop().unwrap_or(Interval::point(f64::NAN));
                let a = stack.pop().unwrap_or(Interval::point(f64::NAN));
                stack.push(match op {
                    Op::Union => a.max(b),
                    Op::Intersect => a.min(b),
                    _ => a.min(b.neg()),
                });
            }
        }
    }
    stack.pop().unwrap_or(Interval::point(f64::NAN))
}

/// Enclosure of the directional derivative `∇q · d` of a quadric over a box cell, for every
/// direction d in the box `dir`. The gradient is linear, so its componentwise range over the
/// cell is exact: `∂_i q(P) ± Σ_j |∂_ij q| h_j`.
#[inline]
pub fn quadric_slope(q: &Quadric, cell: &Cell, dir: &[Interval; 3]) -> Interval {
    let c = &q.c;
    let g = q.grad(cell.center);
    let [hx, hy, hz] = cell.half.to_array();
    let r = [
        2.0 * c[coef::XX].abs() * hx + c[coef::XY].abs() * hy + c[coef::XZ].abs() * hz,
        c[coef::XY].abs() * hx + 2.0 * c[coef::YY].abs() * hy + c[coef::YZ].abs() * hz,
        c[coef::XZ].abs() * hx + c[coef::YZ].abs() * hy + 2.0 * c[coef::ZZ].abs() * hz,
    ];
    let mut s = Interval::point(0.0);
    for i in 0..3 {
        s = s.add(Interval::new(g[i] - r[i], g[i] + r[i]).mul(dir[i]));
    }
    s
}

/// [`quadric_slope`] for the orthographic direction `dir = (0, 0, -1)` (exact point intervals):
/// only the z row remains, `-[∂q/∂z(P) ± r_z]`. The same bounds as the general function (it
/// multiplies the x and y rows by zero and the z row by -1, which are exact), up to the sign
/// of a zero bound; about a third of its operations.
#[inline]
pub fn quadric_slope_minus_z(q: &Quadric, cell: &Cell) -> Interval {
    let c = &q.c;
    let [x, y, z] = cell.center.to_array();
    let [hx, hy, hz] = cell.half.to_array();
    let gz = 2.0 * c[coef::ZZ] * z + c[coef::XZ] * x + c[coef::YZ] * y + c[coef::Z];
    let rz = c[coef::XZ].abs() * hx + c[coef::YZ].abs() * hy + 2.0 * c[coef::ZZ].abs() * hz;
    Interval::new(-(gz + rz), -(gz - rz))
}

/// A bound on `|d/dt q(t)²·q'(t)|`-type slopes of a perturbation along a line, from the
/// quadratic's shape rather than the product of two ranges. Along a line on which Q is a
/// quadratic with leading coefficient `-k < 0`, `q'² = 4k (W - q)` where `W` is the line's
/// maximum of Q; so where `q` lies in `[l, h]` (`0 <= l <= h`) and the line's maximum is at
/// most `w`, `q² |q'| <= 2 √k · max over [l, h] of q² √(w - q)`, whose maximum is at
/// `q = 4w/5` (clamped into `[l, h]`). Returns that bound (slightly inflated against
/// rounding). The product `[l², h²] · range(q')` takes the largest `q²` and the largest
/// `|q'|` together, which never happen at the same point: near a bump's axis it is up to
/// 3.5 times looser.
#[inline]
pub fn cube_slope_bound(l: f64, h: f64, w: f64, k: f64) -> f64 {
    cube_slope_bound_root(l, h, w, k.sqrt())
}

/// [`cube_slope_bound`] given `√k` (precomputed per perturbation: [`Isotropic::root_k`]).
#[inline]
pub fn cube_slope_bound_root(l: f64, h: f64, w: f64, root_k: f64) -> f64 {
    let w = w.max(h);
    // `clamp(l, h)` (l <= h here), without its check.
    let q = (0.8 * w).max(l).min(h);
    let m = 2.0 * root_k * q * q * (w - q).max(0.0).sqrt();
    m * (1.0 + 1e-9) + f64::MIN_POSITIVE
}

/// `d` narrowed to `[-m, m]`, or `d` itself where rounding would leave the intersection empty.
#[inline]
pub fn narrow_symmetric(d: Interval, m: f64) -> Interval {
    let (lo, hi) = (d.lo.max(-m), d.hi.min(m));
    if lo <= hi {
        Interval::new(lo, hi)
    } else {
        d
    }
}

/// Whether `dir` is the orthographic ray direction `(0, 0, -1)` exactly (see
/// [`quadric_slope_minus_z`]).
#[inline]
pub fn is_minus_z(dir: &[Interval; 3]) -> bool {
    dir[0] == Interval::point(0.0)
        && dir[1] == Interval::point(0.0)
        && dir[2] == Interval::point(-1.0)
}

/// Per-object enclosures of the directional derivative along `dir` over a cell, with the
/// active perturbations (`d/dt f max(Q,0)³ = 3 f max(Q,0)² ∇Q·d`).
pub fn slope_objects<B: QuadricBound>(
    scene: &FlatScene,
    cell: &Cell,
    dir: &[Interval; 3],
    active: &[u32],
    slopes: &mut Vec<Interval>,
    counters: &mut Counters,
) {
    slopes.clear();
    counters.terms += (scene.objects.len() + active.len()) as u64;
    for o in &scene.objects {
        slopes.push(quadric_slope(&o.base, cell, dir));
    }
    for &i in active {
        let p = &scene.perts[i as usize];
        let q = B::enclose_pert(p, cell);
        if q.hi > 0.0 {
            let (l, h) = (q.lo.max(0.0), q.hi.max(0.0));
            let d = Interval::new(l * l, h * h)
                .nonneg_mul(quadric_slope(&p.q, cell, dir))
                .scale(3.0 * p.f);
            let r = &mut slopes[p.object as usize];
            *r = r.add(d);
        }
    }
}

/// The set-operation program on (value, slope) enclosure pairs: a branch that cannot win in the
/// cell contributes nothing; where either may win, the slope is the hull of both.
pub fn enclose_program_with_slope(
    program: &[Op],
    objs: &[Interval],
    slopes: &[Interval],
    stack: &mut Vec<(Interval, Interval)>,
) -> (Interval, Interval) {
    stack.clear();
    let nan = (Interval::point(f64::NAN), Interval::point(f64::NAN));
    for op in program {
        match *op {
            Op::Push(o) => stack.push((objs[o as usize], slopes[o as usize])),
            op => {
                let b = stack.pop().unwrap_or(nan);
                let a = stack.pop().unwrap_or(nan);
                let b = if op == Op::Diff {
                    (b.0.neg(), b.1.neg())
                } else {
                    b
                };
                stack.push(if op == Op::Union {
                    pick_max(a, b)
                } else {
                    pick_min(a, b)
                });
            }
        }
    }
    stack.pop().unwrap_or(nan)
}

/// `max` of two (value, slope) pairs.
#[inline]
pub fn pick_max(a: (Interval, Interval), b: (Interval, Interval)) -> (Interval, Interval) {
    if a.0.lo > b.0.hi {
        a
    } else if b.0.lo > a.0.hi {
        b
    } else {
        (a.0.max(b.0), a.1.hull(b.1))
    }
}

/// `min` of two (value, slope) pairs.
#[inline]
pub fn pick_min(a: (Interval, Interval), b: (Interval, Interval)) -> (Interval, Interval) {
    if a.0.hi < b.0.lo {
        a
    } else if b.0.hi < a.0.lo {
        b
    } else {
        (a.0.min(b.0), a.1.hull(b.1))
    }
}

/// Enclosure of the whole scene function over a cell with every perturbation active
/// (convenience for tests and tools; the ray casters keep active lists).
pub fn enclose_scene<B: QuadricBound>(scene: &FlatScene, cell: &Cell) -> Interval {
    let all: Vec<u32> = (0..scene.perts.len() as u32).collect();
    let mut out = Vec::new();
    let mut objs = Vec::new();
    let mut stack = Vec::new();
    let mut c = Counters::default();
    enclose_objects::<B>(scene, cell, &all, &mut out, &mut objs, &mut c);
    enclose_program(&scene.program, &objs, &mut stack)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{Csg, FreeForm, Object, Perturbation, Scene};

    /// `nonneg_mul` is `mul` for a non-negative left factor, value for value (zero ends, zero
    /// widths and mixed signs on the right included).
    #[test]
    fn nonneg_mul_is_mul() {
        let mut g = Rng(31);
        for case in 0..20_000 {
            let pick = |g: &mut Rng, k: u32| match (case + k) % 5 {
                0 => 0.0,
                _ => g.range(-3.0, 3.0),
            };
            let (a, b) = (pick(&mut g, 0).abs(), pick(&mut g, 1).abs());
            let x = Interval::new(a.min(b), a.max(b));
            let (c, d) = (pick(&mut g, 2), pick(&mut g, 3));
            let y = Interval::new(c.min(d), c.max(d));
            let (m, n) = (x.mul(y), x.nonneg_mul(y));
            assert!(
                m.lo == n.lo && m.hi == n.hi,
                "{x:?} * {y:?}: {m:?} vs {n:?}"
            );
        }
    }

    /// A ray function of the Taylor method's 1D search: a base quadratic and perturbations
    /// `f max(Q, 0)³`, some positive over the segment, some ending inside it, some absent.
    fn segment_case(g: &mut Rng) -> (RayQuadratic, Vec<(RayQuadratic, f64)>, f64, f64) {
        let base = RayQuadratic {
            a: g.range(-2.0, 2.0),
            b: g.range(-3.0, 3.0),
            c: g.range(-1.0, 1.0),
        };
        let (tc, w) = (g.range(-1.0, 1.0), g.range(1e-4, 0.3));
        let perts = (0..g.range(1.0, 9.0) as usize)
            .map(|_| {
                // A support of radius r about a point near the segment: Q = r² - (t - m)².
                let (m, r) = (tc + g.range(-0.5, 0.5), g.range(0.05, 0.6));
                let k = g.range(0.5, 2.0);
                let q = RayQuadratic {
                    a: -k,
                    b: 2.0 * k * m,
                    c: k * (r * r - m * m),
                };
                let f = g.range(0.2, 3.0) / (r * r * r).powi(2)
                    * if g.next() < 0.5 { 1.0 } else { -1.0 };
                (q, f)
            })
            .collect();
        (base, perts, tc, w)
    }

    fn segment_eval(base: &RayQuadratic, perts: &[(RayQuadratic, f64)], t: f64) -> (f64, f64) {
        let (mut v, mut d) = (base.eval(t), base.deriv(t));
        for (q, f) in perts {
            let x = q.eval(t);
            if x > 0.0 {
                v += f * x * x * x;
                d += 3.0 * f * x * x * q.deriv(t);
            }
        }
        (v, d)
    }

    /// The polynomial of [`SegmentPoly`] is the sum it stands for: value and derivative at
    /// any s equal the terms' own to rounding.
    #[test]
    fn segment_poly_is_the_sum_of_its_cubes() {
        let mut g = Rng(41);
        for _ in 0..2000 {
            let (base, perts, tc, w) = segment_case(&mut g);
            let mut poly = SegmentPoly::quadratic(&base, tc);
            for (q, f) in &perts {
                poly.add_cube(*f, q.a, q.deriv(tc), q.eval(tc));
            }
            for k in 0..=8 {
                let s = w * (k as f64 / 4.0 - 1.0);
                let (mut v, mut d) = (base.eval(tc + s), base.deriv(tc + s));
                let mut size = 1.0 + v.abs();
                for (q, f) in &perts {
                    let x = q.eval(tc + s);
                    v += f * x * x * x;
                    d += 3.0 * f * x * x * q.deriv(tc + s);
                    size += (f * x * x * x).abs() + (3.0 * f * x * x * q.deriv(tc + s)).abs();
                }
                let p = &poly.p;
                let pv = p.iter().rev().fold(0.0, |acc, c| acc * s + c);
                let pd = (1..7).rev().fold(0.0, |acc, j| acc * s + j as f64 * p[j]);
                assert!((pv - v).abs() <= 1e-9 * size, "value at {s}: {pv} vs {v}");
                assert!(
                    (pd - d).abs() <= 1e-9 * size / w.min(1.0),
                    "slope at {s}: {pd} vs {d}"
                );
            }
        }
    }

    /// [`SegmentSum`] encloses value and derivative of `F + Σ f max(Q, 0)³` over its segment
    /// with both methods, and with the Taylor method a bump and the dent that cancels it
    /// leave only the base's range (one by one, their ranges would add up).
    #[test]
    fn segment_sum_encloses_the_ray_function() {
        fn check<B: QuadricBound>(g: &mut Rng) {
            let (base, perts, tc, w) = segment_case(g);
            let mut sum = SegmentSum::new::<B>(&base, tc, w);
            for (q, f) in &perts {
                sum.add::<B>(q, *f, tc, w);
            }
            let (v, d) = sum.finish::<B>(w);
            for k in 0..=64 {
                let t = tc + w * (k as f64 / 32.0 - 1.0);
                let (x, dx) = segment_eval(&base, &perts, t);
                let tol = 1e-9 * (1.0 + x.abs() + v.width());
                assert!(
                    v.lo - tol <= x && x <= v.hi + tol,
                    "value {x} outside {v:?}"
                );
                let tol = 1e-9 * (1.0 + dx.abs() + d.width());
                assert!(
                    d.lo - tol <= dx && dx <= d.hi + tol,
                    "slope {dx} outside {d:?}"
                );
            }
        }
        let mut g = Rng(43);
        for _ in 0..3000 {
            check::<TaylorMethod>(&mut g);
            check::<IntervalMethod>(&mut g);
        }
        // A bump and its opposite dent, positive over the whole segment.
        let base = RayQuadratic {
            a: -1.0,
            b: 0.5,
            c: 0.1,
        };
        let q = RayQuadratic {
            a: -1.0,
            b: 0.0,
            c: 1.0,
        };
        let (tc, w) = (0.0, 0.25);
        let mut sum = SegmentSum::new::<TaylorMethod>(&base, tc, w);
        sum.add::<TaylorMethod>(&q, 5.0, tc, w);
        sum.add::<TaylorMethod>(&q, -5.0, tc, w);
        let (v, d) = sum.finish::<TaylorMethod>(w);
        let (bv, bd) = (
            quadratic_taylor(&base, tc, w),
            quadratic_deriv_range(&base, tc, w),
        );
        assert!(
            (v.lo - bv.lo).abs() < 1e-12 && (v.hi - bv.hi).abs() < 1e-12,
            "{v:?} vs {bv:?}"
        );
        assert!(
            (d.lo - bd.lo).abs() < 1e-12 && (d.hi - bd.hi).abs() < 1e-12,
            "{d:?} vs {bd:?}"
        );
        let mut apart = SegmentSum::new::<IntervalMethod>(&base, tc, w);
        apart.add::<IntervalMethod>(&q, 5.0, tc, w);
        apart.add::<IntervalMethod>(&q, -5.0, tc, w);
        assert!(apart.finish::<IntervalMethod>(w).0.width() > v.width() + 1.0);
    }

    /// A small box, a base quadric and sphere-shaped perturbations of both signs about it
    /// (covering it, cutting it or missing it), for the [`CellSum`] tests.
    fn box_case(g: &mut Rng) -> (Quadric, Cell, Vec<(Isotropic, f64)>) {
        let base = g.quadric();
        let mut cell = g.cell();
        cell.half *= 0.2;
        let perts = (0..1 + (g.next() * 6.0) as usize)
            .map(|_| {
                let c =
                    DVec3::from_array(std::array::from_fn(|i| cell.center[i] + g.range(-0.3, 0.3)));
                let s = Quadric::sphere(c, g.range(0.05, 0.6)).isotropic().unwrap();
                let f = g.range(0.5, 20.0) * if g.next() < 0.5 { 1.0 } else { -1.0 };
                (s, f)
            })
            .collect();
        (base, cell, perts)
    }

    /// `v` at every point of a 7 × 7 × 7 grid of the box (its corners, faces and inside) lies
    /// in `e`, up to rounding.
    fn assert_encloses(cell: &Cell, e: Interval, v: impl Fn(DVec3) -> f64) {
        for k in 0..343 {
            let t = [k % 7, k / 7 % 7, k / 49].map(|j| j as f64 / 3.0 - 1.0);
            let v = v(DVec3::from_array(std::array::from_fn(|i| {
                cell.center[i] + t[i] * cell.half[i]
            })));
            let tol = 1e-9 * (1.0 + v.abs() + e.width());
            assert!(e.lo - tol <= v && v <= e.hi + tol, "{v} outside {e:?}");
        }
    }

    /// [`CellSum`] encloses `F + Σ f max(Q, 0)³` over a box: values sampled on a grid of
    /// the box (corners, faces, inside) lie in it, for sphere-shaped perturbations that cover
    /// the box, cut it, or miss it, of both signs; and where a bump and a dent lean against
    /// each other it is far tighter than the sum of their ranges.
    #[test]
    fn cell_sum_encloses_the_free_form() {
        let mut g = Rng(47);
        let mut tighter = 0;
        for _ in 0..1500 {
            let (base, cell, perts) = box_case(&mut g);
            let mut sum = CellSum::new(&cell);
            let mut apart = quadric_taylor(&base, &cell);
            for (s, f) in &perts {
                let q = isotropic_range(s, &cell);
                sum.add_isotropic(s, *f, q, &cell);
                apart = apart.add(q.clamped_cube_times(*f));
            }
            let e = sum.finish(&base, &cell);
            assert_encloses(&cell, e, |x| {
                perts.iter().fold(base.eval(x), |v, (s, f)| {
                    let q = s.eval(x).max(0.0);
                    v + f * q * q * q
                })
            });
            tighter += (e.width() < 0.8 * apart.width()) as usize;
        }
        assert!(
            tighter > 200,
            "only {tighter} of 1500 widths under 0.8 of the sum's"
        );
        // A bump and a dent of the same support: their linear parts cancel, and what is left
        // of them (their second-order bounds) is a fraction of their ranges.
        let base = Quadric::sphere(DVec3::ZERO, 0.8);
        let s = Quadric::sphere(DVec3::new(0.1, 0.0, 0.0), 0.5)
            .isotropic()
            .unwrap();
        let cell = Cell {
            center: DVec3::new(0.2, 0.1, 0.0),
            half: DVec3::splat(0.02),
        };
        let q = isotropic_range(&s, &cell);
        let mut sum = CellSum::new(&cell);
        sum.add_isotropic(&s, 40.0, q, &cell);
        sum.add_isotropic(&s, -40.0, q, &cell);
        let (e, b) = (sum.finish(&base, &cell), quadric_taylor(&base, &cell));
        let apart = q.clamped_cube_times(40.0).add(q.clamped_cube_times(-40.0));
        assert!(
            e.width() < b.width() + 0.25 * apart.width(),
            "{e:?} vs {b:?}, {apart:?}"
        );
    }

    /// [`CellSlopeSum`] encloses the slope along `(0, 0, -1)` of `F + Σ f max(Q, 0)³` over a
    /// box (sampled on a grid of it), for perturbations that cover the box, cut it, or miss
    /// it; and it is often far tighter than the sum of the terms' slope ranges.
    #[test]
    fn cell_slope_sum_encloses_the_slope() {
        let mut g = Rng(53);
        let mut tighter = 0;
        for _ in 0..1500 {
            let (base, cell, perts) = box_case(&mut g);
            let mut sum = CellSlopeSum::new(&cell);
            let mut apart = quadric_slope_minus_z(&base, &cell);
            for (s, f) in &perts {
                let q = isotropic_range(s, &cell);
                let (l, h) = (q.lo.max(0.0), q.hi.max(0.0));
                let d = Interval::new(l * l, h * h)
                    .nonneg_mul(isotropic_slope_minus_z(s, &cell))
                    .scale(3.0 * f);
                if q.lo > 0.0 {
                    sum.add_isotropic(s, *f, q, &cell);
                } else if q.hi > 0.0 {
                    sum.add_apart(d);
                }
                if q.hi > 0.0 {
                    apart = apart.add(d);
                }
            }
            let e = sum.finish(&base, &cell);
            assert_encloses(&cell, e, |x| {
                perts.iter().fold(-base.grad(x)[2], |v, (s, f)| {
                    let q = s.eval(x).max(0.0);
                    v - 3.0 * f * q * q * s.grad(x)[2]
                })
            });
            tighter += (e.width() < 0.8 * apart.width()) as usize;
        }
        assert!(
            tighter > 200,
            "only {tighter} of 1500 widths under 0.8 of the sum's"
        );
    }

    /// [`box_case`] with turned ellipsoids (radii about 0.05 to 0.6, up to 2.7 times one
    /// another, any rotation) instead of spheres: the quadric and its ellipsoidal form.
    fn ellipsoid_box_case(g: &mut Rng) -> (Quadric, Cell, Vec<(Quadric, crate::Ellipsoidal, f64)>) {
        let base = g.quadric();
        let mut cell = g.cell();
        cell.half *= 0.2;
        let perts = (0..1 + (g.next() * 6.0) as usize)
            .map(|_| {
                let c =
                    DVec3::from_array(std::array::from_fn(|i| cell.center[i] + g.range(-0.3, 0.3)));
                let r0 = g.range(0.05, 0.6);
                let r = DVec3::from_array(std::array::from_fn(|_| r0 * g.range(0.6, 1.6)));
                let rot = DVec3::from_array(std::array::from_fn(|_| g.range(0.0, 360.0)));
                let aff = crate::affine_from_srt(DVec3::ONE, rot, c);
                let q = Quadric::ellipsoid(DVec3::ZERO, r).transformed(&aff);
                let f = g.range(0.5, 20.0) * if g.next() < 0.5 { 1.0 } else { -1.0 };
                (q, q.ellipsoidal().unwrap(), f)
            })
            .collect();
        (base, cell, perts)
    }

    /// [`CellSum::add_quadric`] and [`CellSlopeSum::add_quadric`] enclose the value and the
    /// slope along `(0, 0, -1)` of `F + Σ f max(Q, 0)³` for turned ellipsoids (sampled on a
    /// grid of the box), often far tighter than the sums of the terms' ranges; and of a
    /// sphere they are [`CellSum::add_isotropic`]'s and [`CellSlopeSum::add_isotropic`]'s
    /// forms, the same widths up to rounding.
    #[test]
    fn cell_sums_of_ellipsoids_enclose_the_free_form() {
        let mut g = Rng(59);
        let (mut tighter, mut tighter_slope) = (0, 0);
        for _ in 0..1500 {
            let (base, cell, perts) = ellipsoid_box_case(&mut g);
            let mut sum = CellSum::new(&cell);
            let mut slope = CellSlopeSum::new(&cell);
            let mut apart = quadric_taylor(&base, &cell);
            let mut apart_slope = quadric_slope_minus_z(&base, &cell);
            for (q, e, f) in &perts {
                let r = quadric_taylor(q, &cell);
                sum.add_quadric(q, e.max_k, *f, r, &cell);
                apart = apart.add(r.clamped_cube_times(*f));
                let (l, h) = (r.lo.max(0.0), r.hi.max(0.0));
                let d = Interval::new(l * l, h * h)
                    .nonneg_mul(quadric_slope_minus_z(q, &cell))
                    .scale(3.0 * f);
                if r.lo > 0.0 {
                    slope.add_quadric(q, e.max_k, *f, r, &cell);
                } else if r.hi > 0.0 {
                    slope.add_apart(d);
                }
                if r.hi > 0.0 {
                    apart_slope = apart_slope.add(d);
                }
            }
            let e = sum.finish(&base, &cell);
            assert_encloses(&cell, e, |x| {
                perts.iter().fold(base.eval(x), |v, (q, _, f)| {
                    let u = q.eval(x).max(0.0);
                    v + f * u * u * u
                })
            });
            let d = slope.finish(&base, &cell);
            assert_encloses(&cell, d, |x| {
                perts.iter().fold(-base.grad(x)[2], |v, (q, _, f)| {
                    let u = q.eval(x).max(0.0);
                    v - 3.0 * f * u * u * q.grad(x)[2]
                })
            });
            tighter += (e.width() < 0.8 * apart.width()) as usize;
            tighter_slope += (d.width() < 0.8 * apart_slope.width()) as usize;
        }
        assert!(
            tighter > 200,
            "only {tighter} of 1500 value widths under 0.8"
        );
        assert!(
            tighter_slope > 200,
            "only {tighter_slope} of 1500 slope widths under 0.8"
        );
        for _ in 0..300 {
            let (base, cell, perts) = box_case(&mut g);
            let (mut a, mut b) = (CellSum::new(&cell), CellSum::new(&cell));
            let (mut sa, mut sb) = (CellSlopeSum::new(&cell), CellSlopeSum::new(&cell));
            for (s, f) in &perts {
                let q = Quadric::new([
                    -s.k,
                    -s.k,
                    -s.k,
                    0.0,
                    0.0,
                    0.0,
                    2.0 * s.k * s.m[0],
                    2.0 * s.k * s.m[1],
                    2.0 * s.k * s.m[2],
                    s.w - s.k * s.m.length_squared(),
                ]);
                let max_k = q.ellipsoidal().unwrap().max_k;
                let r = isotropic_range(s, &cell);
                a.add_isotropic(s, *f, r, &cell);
                b.add_quadric(&q, max_k, *f, r, &cell);
                if r.lo > 0.0 {
                    sa.add_isotropic(s, *f, r, &cell);
                    sb.add_quadric(&q, max_k, *f, r, &cell);
                }
            }
            let close = |x: Interval, y: Interval| {
                (x.width() - y.width()).abs() <= 1e-6 * (1.0 + x.width().abs())
            };
            let (ea, eb) = (a.finish(&base, &cell), b.finish(&base, &cell));
            assert!(close(ea, eb), "{ea:?} vs {eb:?}");
            let (da, db) = (sa.finish(&base, &cell), sb.finish(&base, &cell));
            assert!(close(da, db), "{da:?} vs {db:?}");
        }
    }

    #[test]
    fn cube_slope_bound_holds_along_lines() {
        let mut g = Rng(9);
        let mut tighter = 0;
        for case in 0..20_000 {
            // A quadratic with a < 0 along a line and a segment of it.
            let a = -g.range(0.01, 50.0);
            let (b, c) = (g.range(-5.0, 5.0), g.range(-1.0, 1.0));
            let q = RayQuadratic { a, b, c };
            let (t0, t1) = {
                let u = g.range(-2.0, 2.0);
                (u, u + g.range(1e-4, 1.0))
            };
            let e = quadratic_taylor(&q, 0.5 * (t0 + t1), 0.5 * (t1 - t0));
            if e.hi <= 0.0 {
                continue;
            }
            let (l, h) = (e.lo.max(0.0), e.hi.max(0.0));
            let top = c - b * b / (4.0 * a);
            let m = cube_slope_bound(l, h, top, -a);
            let d = quadratic_deriv_range(&q, 0.5 * (t0 + t1), 0.5 * (t1 - t0));
            if m < 0.5 * h * h * d.lo.abs().max(d.hi.abs()) {
                tighter += 1;
            }
            for k in 0..=400 {
                let t = t0 + (t1 - t0) * k as f64 / 400.0;
                let v = q.eval(t);
                if v > 0.0 {
                    let s = v * v * q.deriv(t).abs();
                    assert!(s <= m * (1.0 + 1e-9), "case {case}: q²|q'| = {s} > {m}");
                }
            }
        }
        assert!(
            tighter > 1000,
            "tighter than the product in only {tighter} cases"
        );
    }

    #[test]
    fn minus_z_slope_is_the_general_slope() {
        let dir = [
            Interval::point(0.0),
            Interval::point(0.0),
            Interval::point(-1.0),
        ];
        assert!(is_minus_z(&dir));
        assert!(!is_minus_z(&[
            Interval::point(0.0),
            Interval::point(0.0),
            Interval::point(1.0)
        ]));
        let mut g = Rng(5);
        for _ in 0..100_000 {
            let (q, cell) = (g.quadric(), g.cell());
            let a = quadric_slope(&q, &cell, &dir);
            let b = quadric_slope_minus_z(&q, &cell);
            // Equal as numbers (a zero bound may differ in sign only).
            assert!(a.lo == b.lo && a.hi == b.hi, "{a:?} vs {b:?}");
        }
    }

    /// The direct isotropic forms are the Taylor bounds of the same quadric, up to rounding:
    /// the value range, its line maximum along z and the slope along -z.
    #[test]
    fn isotropic_forms_are_the_taylor_bounds() {
        let mut g = Rng(13);
        let mut vertex_inside = 0;
        for case in 0..50_000 {
            let r = g.range(0.005, 0.5);
            let m = [g.range(-1.0, 1.0), g.range(-1.0, 1.0), g.range(-1.0, 1.0)];
            let k = if case % 2 == 0 {
                1.0
            } else {
                g.range(0.05, 40.0)
            };
            let q = Quadric::sphere(DVec3::from_array(m), r).scaled(k);
            let s = q.isotropic().expect("a scaled sphere is isotropic");
            let cell = g.cell();
            let (a, b) = (quadric_taylor(&q, &cell), isotropic_range(&s, &cell));
            let tol = 1e-12 * (1.0 + q.c.iter().fold(0.0f64, |x, v| x.max(v.abs())));
            assert!(
                (a.lo - b.lo).abs() <= tol && (a.hi - b.hi).abs() <= tol,
                "case {case}: taylor {a:?} direct {b:?}"
            );
            let (sa, sb) = (
                quadric_slope_minus_z(&q, &cell),
                isotropic_slope_minus_z(&s, &cell),
            );
            assert!(
                (sa.lo - sb.lo).abs() <= tol && (sa.hi - sb.hi).abs() <= tol,
                "case {case}: slope {sa:?} direct {sb:?}"
            );
            // The line maximum: Q at the cell's x-y point nearest m, at z = m_z.
            let near =
                |i: usize| m[i].clamp(cell.center[i] - cell.half[i], cell.center[i] + cell.half[i]);
            let w = q.eval(DVec3::new(near(0), near(1), m[2]));
            assert!((w - isotropic_line_max_z(&s, &cell)).abs() <= tol);
            if (0..3).all(|i| (cell.center[i] - m[i]).abs() < cell.half[i]) {
                vertex_inside += 1;
                assert!(
                    (b.hi - q.eval(DVec3::from_array(m))).abs() <= tol,
                    "the centre is the maximum"
                );
            }
        }
        assert!(vertex_inside > 100, "{vertex_inside} cells held the centre");
    }

    #[test]
    fn isotropic_detection() {
        let q = Quadric::sphere(DVec3::new(0.1, -0.2, 0.3), 0.25);
        let s = q.isotropic().unwrap();
        assert!((s.k - 1.0).abs() < 1e-15 && (s.w - 0.0625).abs() < 1e-15);
        for p in [[0.0, 0.0, 0.0], [0.3, 0.1, -0.4]] {
            assert!((s.eval(DVec3::from_array(p)) - q.eval(DVec3::from_array(p))).abs() < 1e-15);
            let (a, b) = (s.grad(DVec3::from_array(p)), q.grad(DVec3::from_array(p)));
            assert!(
                (0..3).all(|i| (a[i] - b[i]).abs() < 1e-15),
                "{a:?} vs {b:?}"
            );
        }
        // Not isotropic: an ellipsoid, a cross term, an inside-out sphere.
        assert!(Quadric::ellipsoid(DVec3::ZERO, DVec3::new(0.1, 0.2, 0.3))
            .isotropic()
            .is_none());
        let mut c = q;
        c.c[coef::XY] = 1e-9;
        assert!(c.isotropic().is_none());
        assert!(q.scaled(-1.0).isotropic().is_none());
        // Lowering marks the built-in perturbations.
        let flat = FlatScene::lower(&crate::builtin::paper(16)).unwrap();
        assert!(flat.perts.iter().all(|p| p.iso.is_some()));
    }

    /// Small deterministic generator for the property tests.
    struct Rng(u64);
    impl Rng {
        fn next(&mut self) -> f64 {
            self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = self.0;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
        }
        fn range(&mut self, a: f64, b: f64) -> f64 {
            a + (b - a) * self.next()
        }
        fn quadric(&mut self) -> Quadric {
            let mut c = [0.0; 10];
            for v in c.iter_mut() {
                *v = self.range(-2.0, 2.0);
            }
            Quadric::new(c)
        }
        fn cell(&mut self) -> Cell {
            let h = self.range(0.001, 0.5);
            Cell {
                center: DVec3::new(
                    self.range(-1.0, 1.0),
                    self.range(-1.0, 1.0),
                    self.range(-1.0, 1.0),
                ),
                half: DVec3::new(
                    h * self.range(0.1, 1.0),
                    h * self.range(0.1, 1.0),
                    h * self.range(0.1, 1.0),
                ),
            }
        }
        fn point_in(&mut self, c: &Cell) -> DVec3 {
            DVec3::new(
                c.center[0] + c.half[0] * self.range(-1.0, 1.0),
                c.center[1] + c.half[1] * self.range(-1.0, 1.0),
                c.center[2] + c.half[2] * self.range(-1.0, 1.0),
            )
        }
    }

    fn random_scene(rng: &mut Rng) -> FlatScene {
        let mut objects = Vec::new();
        for _ in 0..3 {
            let mut f = FreeForm::new(rng.quadric());
            for _ in 0..4 {
                let r = rng.range(0.1, 0.6);
                f.perturbations.push(Perturbation {
                    quadric: Quadric::sphere(
                        DVec3::new(
                            rng.range(-1.0, 1.0),
                            rng.range(-1.0, 1.0),
                            rng.range(-1.0, 1.0),
                        ),
                        r,
                    ),
                    form_factor: rng.range(-3.0, 3.0) / (r * r * r * r * r * r),
                });
            }
            objects.push(Object::new(f));
        }
        let mut s = Scene::new("r", objects);
        s.combine = Some(Csg::Difference(
            Box::new(Csg::Union(
                Box::new(Csg::Object(0)),
                Box::new(Csg::Object(1)),
            )),
            Box::new(Csg::Object(2)),
        ));
        FlatScene::lower(&s).unwrap()
    }

    #[test]
    fn quadric_enclosures_hold_samples() {
        let mut rng = Rng(1);
        for _ in 0..2000 {
            let q = rng.quadric();
            let c = rng.cell();
            let t = quadric_taylor(&q, &c);
            let tp = quadric_taylor_paper(&q, &c);
            assert!(
                tp.lo <= t.lo + 1e-12 && t.hi <= tp.hi + 1e-12,
                "never looser than the paper's form"
            );
            let i = quadric_interval(&q, &c);
            for _ in 0..50 {
                let v = q.eval(rng.point_in(&c));
                assert!(
                    t.lo - 1e-12 <= v && v <= t.hi + 1e-12,
                    "taylor {t:?} misses {v}"
                );
                assert!(
                    i.lo - 1e-12 <= v && v <= i.hi + 1e-12,
                    "interval {i:?} misses {v}"
                );
            }
            // corners too (extremes of the linear part)
            for k in 0..8 {
                let p = [
                    c.center[0] + if k & 1 == 0 { -c.half[0] } else { c.half[0] },
                    c.center[1] + if k & 2 == 0 { -c.half[1] } else { c.half[1] },
                    c.center[2] + if k & 4 == 0 { -c.half[2] } else { c.half[2] },
                ];
                let v = q.eval(DVec3::from_array(p));
                assert!(t.contains(v) || (v - t.lo).abs() < 1e-12 || (v - t.hi).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn scene_enclosures_hold_samples() {
        let mut rng = Rng(7);
        for _ in 0..300 {
            let s = random_scene(&mut rng);
            for _ in 0..20 {
                let c = rng.cell();
                let e = enclose_scene::<TaylorMethod>(&s, &c);
                let e2 = enclose_scene::<IntervalMethod>(&s, &c);
                for _ in 0..40 {
                    let v = s.eval(rng.point_in(&c));
                    let tol = 1e-9 * (1.0 + v.abs());
                    assert!(
                        e.lo - tol <= v && v <= e.hi + tol,
                        "taylor {e:?} misses {v}"
                    );
                    assert!(
                        e2.lo - tol <= v && v <= e2.hi + tol,
                        "interval {e2:?} misses {v}"
                    );
                }
            }
        }
    }

    #[test]
    fn ray_quadratic_enclosures_hold_samples() {
        let mut rng = Rng(3);
        for _ in 0..2000 {
            let q = RayQuadratic {
                a: rng.range(-3.0, 3.0),
                b: rng.range(-3.0, 3.0),
                c: rng.range(-3.0, 3.0),
            };
            let tc = rng.range(-1.0, 1.0);
            let w = rng.range(0.0, 0.5);
            let e = quadratic_taylor(&q, tc, w);
            let d = quadratic_deriv_range(&q, tc, w);
            for _ in 0..30 {
                let t = tc + w * rng.range(-1.0, 1.0);
                assert!(e.lo - 1e-12 <= q.eval(t) && q.eval(t) <= e.hi + 1e-12);
                assert!(d.lo - 1e-12 <= q.deriv(t) && q.deriv(t) <= d.hi + 1e-12);
            }
        }
    }

    #[test]
    fn slope_enclosures_hold_samples() {
        let mut rng = Rng(11);
        for _ in 0..200 {
            let s = random_scene(&mut rng);
            for _ in 0..10 {
                let c = rng.cell();
                let d = [
                    rng.range(-1.0, 1.0),
                    rng.range(-1.0, 1.0),
                    rng.range(-1.0, 1.0),
                ];
                let dir = [
                    Interval::point(d[0]),
                    Interval::point(d[1]),
                    Interval::point(d[2]),
                ];
                let all: Vec<u32> = (0..s.perts.len() as u32).collect();
                let (mut slopes, mut cn) = (Vec::new(), Counters::default());
                slope_objects::<TaylorMethod>(&s, &c, &dir, &all, &mut slopes, &mut cn);
                let mut objs = Vec::new();
                let mut out = Vec::new();
                enclose_objects::<TaylorMethod>(&s, &c, &all, &mut out, &mut objs, &mut cn);
                let mut pairs = Vec::new();
                let (_, total) = enclose_program_with_slope(&s.program, &objs, &slopes, &mut pairs);
                for _ in 0..20 {
                    let p = rng.point_in(&c);
                    // The scene function's slope (active operand's) lies in the program enclosure.
                    let smp = s.sample(p);
                    let g = s.grad_object(smp.object, p);
                    let k = if smp.negated { -1.0 } else { 1.0 };
                    let v = k * (g[0] * d[0] + g[1] * d[1] + g[2] * d[2]);
                    let tol = 1e-9 * (1.0 + v.abs());
                    assert!(
                        total.lo - tol <= v && v <= total.hi + tol,
                        "program slope {total:?} misses {v}"
                    );
                    for o in 0..s.objects.len() as u32 {
                        let g = s.grad_object(o, p);
                        let v = g[0] * d[0] + g[1] * d[1] + g[2] * d[2];
                        let e = slopes[o as usize];
                        let tol = 1e-9 * (1.0 + v.abs());
                        assert!(e.lo - tol <= v && v <= e.hi + tol, "slope {e:?} misses {v}");
                    }
                }
            }
        }
    }

    #[test]
    fn hull_holds_both() {
        let h = Interval::new(0.0, 5.0).hull(Interval::new(1.0, 2.0));
        assert_eq!(h, Interval::new(0.0, 5.0));
        let h = Interval::new(1.0, 2.0).hull(Interval::new(-3.0, 0.5));
        assert_eq!(h, Interval::new(-3.0, 2.0));
    }

    #[test]
    fn dead_perturbations_drop_out() {
        let mut f = FreeForm::new(Quadric::sphere(DVec3::ZERO, 0.5));
        f.perturbations.push(Perturbation {
            quadric: Quadric::sphere(DVec3::new(0.9, 0.0, 0.0), 0.05),
            form_factor: 1e6,
        });
        f.perturbations.push(Perturbation {
            quadric: Quadric::sphere(DVec3::new(-0.5, 0.0, 0.0), 0.1),
            form_factor: 1e4,
        });
        let s = FlatScene::lower(&Scene::new("d", vec![Object::new(f)])).unwrap();
        let cell = Cell {
            center: DVec3::new(-0.5, 0.0, 0.0),
            half: DVec3::splat(0.05),
        };
        let (mut out, mut objs, mut c) = (Vec::new(), Vec::new(), Counters::default());
        enclose_objects::<TaylorMethod>(&s, &cell, &[0, 1], &mut out, &mut objs, &mut c);
        assert_eq!(out, vec![1]);
        assert_eq!(c.terms, 3);
    }
}
