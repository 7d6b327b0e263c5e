//! First-order Taylor forms of one object's free form over a box cell, summed before they are
//! bounded (values and slopes).

use super::interval::{Cell, Interval};
use super::quadric::axis_range;
use crate::quadric::{coef, Isotropic, Quadric};
use std::ops::{Add, Mul};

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

    /// Add terms summed elsewhere (in another order than one by one): their value `c0` and
    /// gradient `g` at the centre and their bound `rest` of what the linear part leaves out,
    /// as [`Self::add_quadric`] adds each term's.
    #[inline]
    pub fn add_parts(&mut self, c0: f64, g: [f64; 3], rest: Interval) {
        let t = &mut self.0;
        t.c0 += c0;
        for (gi, g) in t.g.iter_mut().zip(g) {
            *gi += g;
        }
        t.rest = t.rest.add(rest);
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

    /// Add terms' slopes summed elsewhere (in another order than one by one): their slope
    /// `c0` and its gradient `g` at the centre and their bound `rest` of what the linear
    /// part leaves out (the terms added apart included), as [`Self::add_quadric`] and
    /// [`Self::add_apart`] add each term's.
    #[inline]
    pub fn add_parts(&mut self, c0: f64, g: [f64; 3], rest: Interval) {
        let t = &mut self.0;
        t.c0 += c0;
        for (gi, g) in t.g.iter_mut().zip(g) {
            *gi += g;
        }
        t.rest = t.rest.add(rest);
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
        let r = isotropic_slope_rest(s.k, q0, z0, cell.half[2], t.d2, q);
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

/// What the linear part of a sphere-shaped term's slope leaves out, before the factor
/// `6 f k`: `-2 q0 z0 k |d|² + 2 q0 u dζ + u² ζ` over a cell where `|d|² <= d2`, `dζ` lies in
/// `[-hz, hz]` about `z0` and `Q = q0 + u` has the range `q` (the slope along -z of
/// [`CellSlopeSum::add_isotropic`], and the slope along any direction alike).
#[inline]
pub fn isotropic_slope_rest(k: f64, q0: f64, z0: f64, hz: f64, d2: f64, q: Interval) -> Interval {
    let (ul, uh) = (q.lo - q0, q.hi - q0);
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
    let t1 = -2.0 * q0 * z0 * k;
    Interval::new(t1.min(0.0) * d2, t1.max(0.0) * d2)
        .add(Interval::new(-2.0 * q0 * um * hz, 2.0 * q0 * um * hz))
        .add(u2.mul(zeta))
}
