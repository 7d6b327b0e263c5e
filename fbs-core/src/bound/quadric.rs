//! Enclosures of one quadric over a box cell or a ray segment: the Taylor bound (and the
//! paper's form of it), plain interval arithmetic, the sphere-shaped ranges and the slopes.

use super::interval::{Cell, Interval};
use crate::flat::FlatPert;
use crate::quadric::{coef, Isotropic, Quadric, RayQuadratic};
use std::ops::{Add, Mul};

/// Exact range of `a d² + g d` for `d ∈ [-h, h]`.
#[inline]
pub(super) fn axis_range(a: f64, g: f64, h: f64) -> Interval {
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
#[inline(always)]
pub fn quadric_taylor(q: &Quadric, cell: &Cell) -> Interval {
    let c = &q.c;
    // A non-zero constant (the base `-c` of every object of a molecule): every term below
    // but the constant is a zero, so the bound is the constant, bit for bit.
    if c[coef::C] != 0.0 && c[..coef::C].iter().all(|&v| v == 0.0) {
        return Interval::point(c[coef::C]);
    }
    taylor_expansion(q, cell)
}

/// [`quadric_taylor`]'s expansion about the cell centre, for any quadric.
#[inline]
pub(super) fn taylor_expansion(q: &Quadric, cell: &Cell) -> Interval {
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
    /// segment as one polynomial ([`SegmentSum`](super::SegmentSum)) rather than one by one.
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
