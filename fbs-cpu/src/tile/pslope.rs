//! The slope of a one-object free form of sphere-shaped terms along the perspective camera's
//! rays of a cell, for the monotone test: every ray direction `d` of the cell lies in a box
//! `a ± δ` about its centre `a`, and `∇F·d = ∇F·a + ∇F·δ`. The part along the one direction
//! `a` is bounded as the orthographic cells bound theirs along -z (each term's product form
//! narrowed by its shape bound, and where that straddles zero the first-order Taylor form of
//! the summed slopes), and the part along `δ`, small in a tile's narrow fan of rays, by the
//! largest gradient components over the cell.
//!
//! The directions need not be unit: a ray's slope along a positive multiple of its direction
//! has the same sign, and the sign is all the monotone test asks.

use fbs_core::bound::{
    cube_slope_bound_root, isotropic_slope_rest, narrow_symmetric, Cell, Interval,
};
use fbs_core::quadric::coef;
use fbs_core::{FlatPert, FlatScene, Isotropic, Quadric};
use std::ops::Add;

use crate::enclose::spheres::SphereCols;
use crate::enclose::width::ColWidth;

/// Relative slack on the bounds formed here from rounded operations (the deviation's radius
/// and the line maxima's distances).
const SLACK: f64 = 1e-9;

/// The terms of `active` that can be positive over the cell (range `q.hi > 0` in `kept`),
/// each with its sphere and its range.
fn positive_terms<'a>(
    scene: &'a FlatScene,
    active: &'a [u32],
    kept: &'a [(Interval, f64)],
) -> impl Iterator<Item = (&'a FlatPert, &'a Isotropic, &'a Interval)> + 'a {
    active
        .iter()
        .zip(kept)
        .filter(|(_, (q, _))| q.hi > 0.0)
        .map(|(&i, (q, _))| {
            let p = &scene.perts[i as usize];
            let s = p
                .iso
                .as_ref()
                .expect("a sphere-shaped term (the tile's columns)");
            (p, s, q)
        })
}

/// A bound on `∇F(X)·d` over the points `X` of `cell` and the directions `d` of the box `dir`
/// (per axis an interval), F the one object's base plus `f max(Q, 0)³` of the sphere-shaped
/// terms `active`, whose ranges over the cell are `kept` (their second fields are unused).
/// With `combine`, a straddling sum along the centre direction is intersected with the
/// first-order form of the summed slopes.
///
/// The first pass over the terms runs four or eight terms at a time where `width` has
/// vector instructions, reading the terms from `cols` (the columns of `active`), with the
/// same bits ([`crate::packet::fan_terms`]).
#[allow(clippy::too_many_arguments)]
pub(super) fn slope(
    width: ColWidth,
    scene: &FlatScene,
    cell: &Cell,
    dir: &[Interval; 3],
    active: &[u32],
    cols: &SphereCols,
    kept: &[(Interval, f64)],
    combine: bool,
) -> Interval {
    debug_assert_eq!(scene.objects.len(), 1);
    debug_assert_eq!(active.len(), kept.len());
    #[cfg(not(target_arch = "x86_64"))]
    let _ = (width, cols);
    let a: [f64; 3] = std::array::from_fn(|i| 0.5 * (dir[i].lo + dir[i].hi));
    let rad: [f64; 3] =
        std::array::from_fn(|i| (dir[i].hi - a[i]).max(a[i] - dir[i].lo).max(0.0) * (1.0 + SLACK));
    let h = cell.half.to_array();
    let c = cell.center.to_array();
    let norm_a = (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt();
    let unit_a = a.map(|x| x / norm_a);
    // The range of `(X - c)·a` over the cell is `±hza`.
    let hza = a[0].abs() * h[0] + a[1].abs() * h[1] + a[2].abs() * h[2];
    let half_diag = (h[0] * h[0] + h[1] * h[1] + h[2] * h[2]).sqrt();
    let base = &scene.objects[0].base;
    let (mut along, mut dev) = base_parts(base, cell, &a, &rad);
    let geo = Geometry {
        a,
        unit_a,
        norm_a,
        hza,
        half_diag,
    };
    #[cfg(target_arch = "x86_64")]
    let fan = crate::packet::Fan {
        c,
        h,
        a,
        unit_a,
        norm_a,
        hza,
        half_diag,
        rad,
        slack: SLACK,
    };
    #[cfg(target_arch = "x86_64")]
    let lanes = crate::packet::fan_terms(width, &fan, cols, kept, &mut along, &mut dev);
    #[cfg(not(target_arch = "x86_64"))]
    let lanes = false;
    // The scalar pass (the terms' own order).
    let terms = if lanes { &active[..0] } else { active };
    for (p, s, q) in positive_terms(scene, terms, kept) {
        let e = [c[0] - s.m[0], c[1] - s.m[1], c[2] - s.m[2]];
        along = along.add(term_slope(s, p.f, *q, &e, &geo));
        // |∂_i f Q³| = 3 |f| Q² 2k |X_i - m_i|.
        let g = 6.0 * p.f.abs() * s.k * q.hi * q.hi;
        dev += g
            * (rad[0] * (e[0].abs() + h[0])
                + rad[1] * (e[1].abs() + h[1])
                + rad[2] * (e[2].abs() + h[2]));
    }
    // Where the sum straddles zero, the first-order form of the summed slopes: a second pass
    // over the terms, only there.
    if combine && along.straddles_zero() {
        let mut sum = AlongSum::new(cell);
        #[cfg(target_arch = "x86_64")]
        if lanes {
            let mut parts = crate::packet::FanSum {
                c0: sum.c0,
                g: sum.g,
                rest: sum.rest,
            };
            crate::packet::fan_sum(width, &fan, sum.d2, cols, kept, &mut parts);
            (sum.c0, sum.g, sum.rest) = (parts.c0, parts.g, parts.rest);
        }
        for (p, s, q) in positive_terms(scene, terms, kept) {
            let e = [c[0] - s.m[0], c[1] - s.m[1], c[2] - s.m[2]];
            if q.lo > 0.0 {
                let z0 = -(e[0] * a[0] + e[1] * a[1] + e[2] * a[2]);
                sum.add_isotropic(s, p.f, *q, &e, z0, hza, &a);
            } else {
                sum.rest = sum.rest.add(term_slope(s, p.f, *q, &e, &geo));
            }
        }
        let f = sum.finish(base, cell, &a);
        let (lo, hi) = (along.lo.max(f.lo), along.hi.min(f.hi));
        if lo <= hi {
            along = Interval::new(lo, hi);
        }
    }
    let dev = dev * (1.0 + SLACK);
    Interval::new(along.lo - dev, along.hi + dev)
}

/// What every term's slope along the centre direction `a` takes from the cell: `a`, its unit
/// vector and length, the range `±hza` of `(X - c)·a` and the cell's half-diagonal.
struct Geometry {
    a: [f64; 3],
    unit_a: [f64; 3],
    norm_a: f64,
    hza: f64,
    half_diag: f64,
}

/// The slope along `a` of `f max(Q, 0)³` for the sphere-shaped `Q = s` whose range over the
/// cell is `q` (`q.hi > 0`), `e` the cell's centre less m: `6 f k Q² ζ`, `ζ = (m - X)·a`,
/// narrowed by the shape bound.
#[inline]
fn term_slope(s: &Isotropic, f: f64, q: Interval, e: &[f64; 3], g: &Geometry) -> Interval {
    let (a, u) = (&g.a, &g.unit_a);
    let (l, hq) = (q.lo.max(0.0), q.hi.max(0.0));
    let z0 = -(e[0] * a[0] + e[1] * a[1] + e[2] * a[2]);
    let zeta = Interval::new(z0 - g.hza, z0 + g.hza);
    let d = Interval::new(l * l, hq * hq)
        .nonneg_mul(zeta)
        .scale(6.0 * f * s.k);
    // Along a line X0 + s a, Q = W - k |a|² (s - s*)², W its largest value on the line: at
    // most Q at m less k times the least distance from m to the cell's lines along a.
    let along_e = e[0] * u[0] + e[1] * u[1] + e[2] * u[2];
    let perp2 = (e[0] * e[0] + e[1] * e[1] + e[2] * e[2] - along_e * along_e).max(0.0);
    let near = ((perp2.sqrt() - g.half_diag) * (1.0 - SLACK)).max(0.0);
    let w = s.w - s.k * near * near;
    let m = cube_slope_bound_root(l, hq, w, s.root_k * g.norm_a);
    narrow_symmetric(d, 3.0 * f.abs() * m * (1.0 + SLACK))
}

/// The base quadric's slope along `a` over the cell (linear in X: exact up to rounding) and
/// the bound on its `∇q·δ` for `|δ_i| <= rad_i`.
fn base_parts(q: &Quadric, cell: &Cell, a: &[f64; 3], rad: &[f64; 3]) -> (Interval, f64) {
    let c = &q.c;
    let g = q.grad(cell.center).to_array();
    let h = cell.half.to_array();
    let ha = hess_a(q, a);
    let s0 = g[0] * a[0] + g[1] * a[1] + g[2] * a[2];
    let lin = ha[0].abs() * h[0] + ha[1].abs() * h[1] + ha[2].abs() * h[2];
    // |∂_i q| over the cell (the bounds of `fbs_core::bound::quadric_slope`).
    let r = [
        2.0 * c[coef::XX].abs() * h[0] + c[coef::XY].abs() * h[1] + c[coef::XZ].abs() * h[2],
        c[coef::XY].abs() * h[0] + 2.0 * c[coef::YY].abs() * h[1] + c[coef::YZ].abs() * h[2],
        c[coef::XZ].abs() * h[0] + c[coef::YZ].abs() * h[1] + 2.0 * c[coef::ZZ].abs() * h[2],
    ];
    let dev = (0..3).map(|i| rad[i] * (g[i].abs() + r[i])).sum();
    (Interval::new(s0 - lin, s0 + lin), dev)
}

/// The Hessian of `q` times `a`: the gradient of `∇q·a`.
fn hess_a(q: &Quadric, a: &[f64; 3]) -> [f64; 3] {
    let c = &q.c;
    [
        2.0 * c[coef::XX] * a[0] + c[coef::XY] * a[1] + c[coef::XZ] * a[2],
        c[coef::XY] * a[0] + 2.0 * c[coef::YY] * a[1] + c[coef::YZ] * a[2],
        c[coef::XZ] * a[0] + c[coef::YZ] * a[1] + 2.0 * c[coef::ZZ] * a[2],
    ]
}

/// `fbs_core::bound::CellSlopeSum` along the direction `a` instead of -z: the slopes summed
/// as one first-order form about the cell's centre (`c0 + g·(X - c)`) and the bound `rest` of
/// what it leaves out.
struct AlongSum {
    c0: f64,
    g: [f64; 3],
    rest: Interval,
    d2: f64,
}

impl AlongSum {
    fn new(cell: &Cell) -> Self {
        let h = cell.half;
        AlongSum {
            c0: 0.0,
            g: [0.0; 3],
            rest: Interval::point(0.0),
            d2: h[0] * h[0] + h[1] * h[1] + h[2] * h[2],
        }
    }

    /// Add the slope along `a` of `f Q³` for the sphere-shaped `Q = s` positive over the
    /// cell, where its range is `q` (`q.lo > 0`); `e` the centre less m, `z0 = -e·a`, `hza`
    /// the range of `(X - c)·a`. With `Q = q0 + u`, `ζ = z0 + dζ` (`dζ = -a·(X - c)`) and
    /// `u = ∇Q·(X - c) - k |X - c|²`, the slope `6 f k Q² ζ` is
    /// `6 f k [q0² z0 + (-q0² a + 2 q0 z0 ∇Q)·(X - c)]` plus
    /// `6 f k [-2 q0 z0 k |X - c|² + 2 q0 u dζ + u² ζ]`.
    #[allow(clippy::too_many_arguments)]
    fn add_isotropic(
        &mut self,
        s: &Isotropic,
        f: f64,
        q: Interval,
        e: &[f64; 3],
        z0: f64,
        hza: f64,
        a: &[f64; 3],
    ) {
        let q0 = s.w - s.k * (e[0] * e[0] + e[1] * e[1] + e[2] * e[2]);
        let c = 6.0 * f * s.k;
        let r = isotropic_slope_rest(s.k, q0, z0, hza, self.d2, q);
        self.rest = self.rest.add(r.scale(c));
        self.c0 += c * q0 * q0 * z0;
        // ∇Q = -2k e.
        let m = -4.0 * c * q0 * z0 * s.k;
        for i in 0..3 {
            self.g[i] += m * e[i] - c * q0 * q0 * a[i];
        }
    }

    /// The enclosure with the base quadric `base` over the cell.
    fn finish(&self, base: &Quadric, cell: &Cell, a: &[f64; 3]) -> Interval {
        let g0 = base.grad(cell.center).to_array();
        let ha = hess_a(base, a);
        let s0 = g0[0] * a[0] + g0[1] * a[1] + g0[2] * a[2] + self.c0;
        let h = cell.half.to_array();
        let g: [f64; 3] = std::array::from_fn(|i| self.g[i] + ha[i]);
        let lin = g[0].abs() * h[0] + g[1].abs() * h[1] + g[2].abs() * h[2];
        Interval::new(s0 - lin + self.rest.lo, s0 + lin + self.rest.hi)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use fbs_core::bound::{QuadricBound, TaylorMethod};
    use fbs_core::builtin::SplitMix64;
    use fbs_core::glam::DVec3;

    /// F's slope at a point along a direction, from the scene's terms.
    fn true_slope(scene: &FlatScene, x: DVec3, d: DVec3) -> f64 {
        let o = &scene.objects[0];
        let mut g = o.base.grad(x);
        for p in &scene.perts {
            let q = p.q.eval(x);
            if q > 0.0 {
                g += 3.0 * p.f * q * q * p.q.grad(x);
            }
        }
        g.dot(d)
    }

    /// The bound holds every slope sampled at points of the cell along directions of the box
    /// (corners and inside), with and without the combined form, on cells of many sizes all
    /// over `bumps-256` (overlapping bumps and dents) and direction boxes of the widths of
    /// tiles and their parts under wide and narrow fields of view; and it decides: many of
    /// those cells get a slope that excludes zero.
    #[test]
    fn perspective_slope_holds_the_sampled_slopes() {
        let scene = FlatScene::lower(&fbs_core::builtin::by_name("bumps-256").unwrap()).unwrap();
        assert!(scene.perts.iter().all(|p| p.iso.is_some()));
        let mut g = SplitMix64(5);
        let mut u = |lo: f64, hi: f64| lo + (hi - lo) * (g.next_u64() % 100_001) as f64 / 1e5;
        let (mut cells, mut decided) = (0, 0);
        for _ in 0..3000 {
            let center = DVec3::new(u(-0.9, 0.9), u(-0.9, 0.9), u(-0.9, 0.9));
            let side = [0.002, 0.01, 0.05][cells % 3];
            let half = DVec3::new(u(0.2, 1.0) * side, u(0.2, 1.0) * side, u(0.2, 2.0) * side);
            let cell = Cell { center, half };
            let spread = [0.001, 0.01, 0.05][(cells / 3) % 3];
            let dir: [Interval; 3] = std::array::from_fn(|i| {
                let c = if i == 2 { -1.0 } else { u(-0.4, 0.4) };
                let w = u(0.0, spread);
                Interval::new(c - w, c + w)
            });
            let (mut active, mut kept) = (Vec::new(), Vec::new());
            for (i, p) in scene.perts.iter().enumerate() {
                let q = TaylorMethod::enclose_pert(p, &cell);
                if q.hi > 0.0 {
                    active.push(i as u32);
                    kept.push((q, 0.0));
                }
            }
            cells += 1;
            for combine in [false, true] {
                let mut cols = SphereCols::default();
                cols.load(&scene, &active);
                let w = crate::enclose::width::ColWidth::Portable;
                let b = slope(w, &scene, &cell, &dir, &active, &cols, &kept, combine);
                decided += (combine && (b.lo > 0.0 || b.hi < 0.0)) as usize;
                let pick = |v: f64, iv: Interval| iv.lo + v * (iv.hi - iv.lo);
                let mut g2 = SplitMix64(cells as u64);
                let mut v = || (g2.next_u64() % 3) as f64 * 0.5;
                for _ in 0..40 {
                    let x = center
                        + half * DVec3::new(2.0 * v() - 1.0, 2.0 * v() - 1.0, 2.0 * v() - 1.0);
                    let d = DVec3::new(pick(v(), dir[0]), pick(v(), dir[1]), pick(v(), dir[2]));
                    let s = true_slope(&scene, x, d);
                    let tol = 1e-9 * (1.0 + s.abs());
                    assert!(
                        b.lo - tol <= s && s <= b.hi + tol,
                        "{s} outside {b:?} at {x} along {d} (combine {combine})"
                    );
                }
            }
        }
        assert!(decided > cells / 4, "{decided} of {cells} cells decided");
    }

    /// The vector forms of the passes over the terms (AVX2 and AVX-512, where the CPU has
    /// them) give the portable slope bit for bit, with and without the combined form: cells
    /// of many sizes around `bumps-256`, direction boxes of narrow and wide fans, lists of
    /// every length up to 40 (tails of every width) with terms whose range is not positive
    /// mixed in (skipped by every form).
    #[test]
    fn vector_passes_are_the_portable_slope() {
        use crate::enclose::width::{widths_for_test, ColWidth};
        let widths = widths_for_test("vector_passes_are_the_portable_slope");
        let scene = FlatScene::lower(&fbs_core::builtin::by_name("bumps-256").unwrap()).unwrap();
        let mut g = SplitMix64(17);
        let mut u = |lo: f64, hi: f64| lo + (hi - lo) * (g.next_u64() % 100_001) as f64 / 1e5;
        let (mut cases, mut straddled) = (0, 0);
        for t in 0..3000 {
            let center = DVec3::new(u(-0.9, 0.9), u(-0.9, 0.9), u(-0.9, 0.9));
            let side = [0.002, 0.01, 0.05, 0.2][t % 4];
            let half = DVec3::new(u(0.2, 1.0) * side, u(0.2, 1.0) * side, u(0.2, 2.0) * side);
            let cell = Cell { center, half };
            let spread = [0.001, 0.01, 0.05][(t / 4) % 3];
            let dir: [Interval; 3] = std::array::from_fn(|i| {
                let c = if i == 2 { -1.0 } else { u(-0.4, 0.4) };
                let w = u(0.0, spread);
                Interval::new(c - w, c + w)
            });
            // The terms nearest the cell, positive or not, up to the list's length.
            let n = t % 41;
            let mut near: Vec<(f64, u32)> = (0..scene.perts.len() as u32)
                .map(|i| {
                    let m = scene.perts[i as usize].iso.as_ref().unwrap().m;
                    ((m - center).length(), i)
                })
                .collect();
            near.sort_by(|a, b| a.0.total_cmp(&b.0));
            let active: Vec<u32> = near.iter().take(n).map(|&(_, i)| i).collect();
            let kept: Vec<(Interval, f64)> = active
                .iter()
                .map(|&i| {
                    (
                        TaylorMethod::enclose_pert(&scene.perts[i as usize], &cell),
                        0.0,
                    )
                })
                .collect();
            let mut cols = SphereCols::default();
            cols.load(&scene, &active);
            for combine in [false, true] {
                let want = slope(
                    ColWidth::Portable,
                    &scene,
                    &cell,
                    &dir,
                    &active,
                    &cols,
                    &kept,
                    combine,
                );
                for &w in &widths {
                    let got = slope(w, &scene, &cell, &dir, &active, &cols, &kept, combine);
                    assert_eq!(
                        (got.lo.to_bits(), got.hi.to_bits()),
                        (want.lo.to_bits(), want.hi.to_bits()),
                        "{w:?}: {got:?} vs {want:?} (cell {cell:?}, {n} terms, combine {combine})"
                    );
                }
                cases += 1;
            }
            let first = slope(
                ColWidth::Portable,
                &scene,
                &cell,
                &dir,
                &active,
                &cols,
                &kept,
                false,
            );
            straddled += first.straddles_zero() as usize;
        }
        // The combined form's pass ran on many of them.
        assert!(straddled > cases / 8, "{straddled} of {cases} straddle");
    }
}
