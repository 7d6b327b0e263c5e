//! The enclosures of a phase-2 cell: every term's range over the cell (keeping the child
//! list and its terms' ranges for the slopes), the slopes along the rays, and the small cells'
//! first-order Taylor forms of the whole sum.

use fbs_core::bound::{
    isotropic_slope_minus_z, quadric_slope, quadric_slope_minus_z, Cell, Counters, Interval,
    ObjectSums, QuadricBound,
};
use fbs_core::quadric::coef;
use fbs_core::{Ellipsoidal, FlatScene, Isotropic};

use crate::features::Avx512;

mod cols;
#[cfg(target_arch = "x86_64")]
mod ellavx2;
pub(crate) mod ellforms;
pub(crate) mod ellipsoids;
#[cfg(target_arch = "x86_64")]
mod kept;
pub(crate) mod prune;
#[cfg(target_arch = "x86_64")]
mod sphavx2;
pub(crate) mod spheres;
pub(crate) mod width;

/// A cell whose half-diagonal is at most this fraction of the smallest support radius of its
/// tile's perturbations encloses its terms, value and slope, as one first-order Taylor form
/// ([`fbs_core::bound::CellSum`], [`fbs_core::bound::CellSlopeSum`], with the Taylor method):
/// small against the bumps, their linear parts dominate, and those of overlapping bumps and
/// dents cancel. On larger cells the terms' own second-order bounds are wide and the sum of
/// their exact ranges wins; there the second pass costs more than it saves. The fraction trades
/// the first-order form's tightness on small cells against its extra pass on large ones; the
/// single-thread instruction counts (callgrind) of `paper-16384`, `bumps-256` and `bumps-1024`
/// at 1024² pick it.
pub const COMBINED_CELLS: f64 = 0.25;

/// [`fbs_core::bound::enclose_objects`], also keeping the enclosure of each perturbation of the child list in
/// `kept` (same order), for [`slope_objects_kept`].
#[allow(clippy::too_many_arguments)]
pub(crate) fn enclose_objects_keep<B: QuadricBound>(
    scene: &FlatScene,
    cell: &Cell,
    active: &[u32],
    out: &mut Vec<u32>,
    objs: &mut Vec<Interval>,
    kept: &mut Vec<(Interval, f64)>,
    counters: &mut Counters,
    combine: bool,
) {
    out.clear();
    objs.clear();
    kept.clear();
    counters.cells += 1;
    counters.terms += (scene.objects.len() + active.len()) as u64;
    for o in &scene.objects {
        objs.push(B::enclose(&o.base, cell));
    }
    // Without a branch on which terms stay (which is data, mispredicted often): every term
    // is written at the end of the child list, and the list grows by one where it stays; a
    // term that drops out adds its enclosure `[0, 0]` (nothing) to its object's. The lists
    // are written into their spare capacity, not first filled and then overwritten.
    out.reserve(active.len());
    kept.reserve(active.len());
    let (slots, kept_slots) = (out.spare_capacity_mut(), kept.spare_capacity_mut());
    let (slots, kept_slots) = (&mut slots[..active.len()], &mut kept_slots[..active.len()]);
    let mut n = 0;
    let mut sums = ObjectSums::new(objs);
    for (j, &i) in active.iter().enumerate() {
        let p = &scene.perts[i as usize];
        let (q, w) = B::enclose_pert_line_max(p, cell);
        // n <= j < active.len(): the slots exist (the compiler cannot see it).
        debug_assert!(n <= j);
        let n_ = n.min(j);
        slots[n_].write(i);
        kept_slots[n_].write((q, w));
        sums.add(p.object, q.clamped_cube_times(p.f));
        n += (q.hi > 0.0) as usize;
    }
    drop(sums);
    // SAFETY: the first n slots of both lists were written above (n <= active.len(), within
    // the capacity reserved).
    unsafe {
        out.set_len(n);
        kept.set_len(n);
    }
    if combine && objs[0].straddles_zero() {
        combine_cell(scene, cell, out, kept, &mut objs[0]);
    }
}

/// The largest squared half-diagonal of the cells of `tile` that enclose their terms as one
/// first-order Taylor form ([`combine_cell`]): with the Taylor method, in a one-object scene
/// whose tile (its list `active`) has only ellipsoidal perturbations (sphere-shaped or not),
/// `(COMBINED_CELLS · r)²` for the smallest support radius r among them (for an ellipsoid
/// that is not sphere-shaped, the radius of the sphere of its top whose curvature is the mean
/// of its matrix's eigenvalues), where the object's base is not a constant; otherwise 0
/// (none).
pub(crate) fn combine_below<B: QuadricBound>(scene: &FlatScene, active: &[u32]) -> f64 {
    if !B::EXACT_ISOTROPIC || scene.objects.len() != 1 {
        return 0.0;
    }
    // A constant base (a molecule's -c): nothing of the base's slope for the terms' linear
    // parts to cancel, and the first-order form's extra pass costs more than it narrows.
    let base = &scene.objects[0].base.c;
    if base[..coef::C].iter().all(|&v| v == 0.0) {
        return 0.0;
    }
    let k = COMBINED_CELLS * COMBINED_CELLS;
    active
        .iter()
        .try_fold(f64::INFINITY, |m, &i| {
            let p = &scene.perts[i as usize];
            let r2 = match (&p.iso, &p.ell) {
                (Some(s), _) => s.w / s.k,
                // The squared radius of a sphere with A's mean eigenvalue as curvature.
                (None, Some(e)) => {
                    let c = &p.q.c;
                    let tr = -(c[coef::XX] + c[coef::YY] + c[coef::ZZ]);
                    3.0 * e.top / tr
                }
                (None, None) => return None,
            };
            Some(m.min(k * r2))
        })
        .unwrap_or(0.0)
}

/// A small cell of a one-object scene whose enclosure holds zero: the first-order Taylor form
/// of the base and the kept perturbations summed before it is bounded
/// ([`fbs_core::bound::CellSum`]), intersected with `e`, the sum of the terms' ranges.
/// Every kept perturbation is an ellipsoid (the tile's `combine_below` is zero otherwise).
pub(crate) fn combine_cell(
    scene: &FlatScene,
    cell: &Cell,
    active: &[u32],
    kept: &[(Interval, f64)],
    e: &mut Interval,
) {
    let mut sum = fbs_core::bound::CellSum::new(cell);
    for (&i, (q, _)) in active.iter().zip(kept) {
        let p = &scene.perts[i as usize];
        match (&p.iso, &p.ell) {
            (Some(s), _) => sum.add_isotropic(s, p.f, *q, cell),
            (None, Some(e)) => sum.add_quadric(&p.q, e.max_k, p.f, *q, cell),
            (None, None) => return,
        }
    }
    tighten(e, sum.finish(&scene.objects[0].base, cell));
}

/// `e` narrowed to its intersection with `c` (both enclose the same function); `e` itself
/// where rounding would leave the intersection empty (both nearly touch there).
#[inline]
pub(super) fn tighten(e: &mut Interval, c: Interval) {
    let (lo, hi) = (e.lo.max(c.lo), e.hi.min(c.hi));
    if lo <= hi {
        *e = Interval::new(lo, hi);
    }
}

/// [`fbs_core::bound::slope_objects`] over the cell just enclosed by [`enclose_objects_keep`], whose child
/// list is `active`: the perturbations' value enclosures are the kept ones instead of being
/// computed again (the same intervals; the same terms counted).
///
/// With `avx512` the same code compiled for AVX-512 ([`slope_objects_kept_avx512`]): the same
/// operations, so the same intervals, without the branches of the baseline's selects (the
/// narrowing's square root and minima).
#[allow(clippy::too_many_arguments)]
pub(crate) fn slope_objects_kept(
    avx512: Option<Avx512>,
    scene: &FlatScene,
    cell: &Cell,
    dir: &[Interval; 3],
    active: &[u32],
    kept: &[(Interval, f64)],
    slopes: &mut Vec<Interval>,
    counters: &mut Counters,
    combine: bool,
) {
    #[cfg(target_arch = "x86_64")]
    if avx512.is_some() {
        // SAFETY: an `Avx512` is made only where the CPU has the features (`Avx512::detect`).
        unsafe {
            slope_objects_kept_avx512(scene, cell, dir, active, kept, slopes, counters, combine)
        };
        return;
    }
    let _ = avx512;
    slope_objects_kept_body(scene, cell, dir, active, kept, slopes, counters, combine);
}

/// [`slope_objects_kept_body`] compiled with AVX-512 (the baseline's scalar code, its
/// selects done with masks).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512dq,avx512vl,avx512bw,avx2")]
#[allow(clippy::too_many_arguments)]
fn slope_objects_kept_avx512(
    scene: &FlatScene,
    cell: &Cell,
    dir: &[Interval; 3],
    active: &[u32],
    kept: &[(Interval, f64)],
    slopes: &mut Vec<Interval>,
    counters: &mut Counters,
    combine: bool,
) {
    slope_objects_kept_body(scene, cell, dir, active, kept, slopes, counters, combine);
}

#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn slope_objects_kept_body(
    scene: &FlatScene,
    cell: &Cell,
    dir: &[Interval; 3],
    active: &[u32],
    kept: &[(Interval, f64)],
    slopes: &mut Vec<Interval>,
    counters: &mut Counters,
    combine: bool,
) {
    debug_assert_eq!(active.len(), kept.len());
    slopes.clear();
    counters.terms += (scene.objects.len() + active.len()) as u64;
    // The orthographic direction: the z row of the slope only (the same bounds).
    let minus_z = fbs_core::bound::is_minus_z(dir);
    let slope = |q: &fbs_core::Quadric| {
        if minus_z {
            quadric_slope_minus_z(q, cell)
        } else {
            quadric_slope(q, cell, dir)
        }
    };
    for o in &scene.objects {
        slopes.push(slope(&o.base));
    }
    let mut sums = ObjectSums::new(slopes);
    for (&i, (q, w)) in active.iter().zip(kept) {
        let p = &scene.perts[i as usize];
        if q.hi > 0.0 {
            let (l, h) = (q.lo.max(0.0), q.hi.max(0.0));
            let d = match (&p.iso, &p.ell, minus_z) {
                (Some(s), _, true) => isotropic_cube_slope(s, p.f, l, h, *w, cell),
                (None, Some(e), true) => ellipsoidal_cube_slope(&p.q, e, p.f, l, h, cell),
                _ => Interval::new(l * l, h * h)
                    .nonneg_mul(slope(&p.q))
                    .scale(3.0 * p.f),
            };
            sums.add(p.object, d);
        }
    }
    drop(sums);
    if minus_z && combine && slopes[0].straddles_zero() {
        combine_slope(scene, cell, active, kept, &mut slopes[0]);
    }
}

/// [`combine_cell`] for the slope along the orthographic rays: the first-order Taylor form of
/// the base's and the kept perturbations' slopes summed before it is bounded
/// ([`fbs_core::bound::CellSlopeSum`]), intersected with `e`, the sum of their enclosures.
pub(crate) fn combine_slope(
    scene: &FlatScene,
    cell: &Cell,
    active: &[u32],
    kept: &[(Interval, f64)],
    e: &mut Interval,
) {
    let mut sum = fbs_core::bound::CellSlopeSum::new(cell);
    for (&i, (q, w)) in active.iter().zip(kept) {
        let p = &scene.perts[i as usize];
        match (&p.iso, &p.ell) {
            (Some(s), _) if q.lo > 0.0 => sum.add_isotropic(s, p.f, *q, cell),
            (Some(s), _) if q.hi > 0.0 => {
                sum.add_apart(isotropic_cube_slope(s, p.f, 0.0, q.hi, *w, cell))
            }
            (None, Some(e)) if q.lo > 0.0 => sum.add_quadric(&p.q, e.max_k, p.f, *q, cell),
            (None, Some(e)) if q.hi > 0.0 => {
                sum.add_apart(ellipsoidal_cube_slope(&p.q, e, p.f, 0.0, q.hi, cell))
            }
            (None, None) => return,
            _ => {}
        }
    }
    tighten(e, sum.finish(&scene.objects[0].base, cell));
}

/// The slope enclosure of `f max(Q, 0)³` along -z over a cell where `max(Q, 0)` lies in
/// `[l, h]`, for the isotropic Q = `s` whose largest value on the cell's lines along z is `w`:
/// `3 f [l², h²] · ∂Q/∂t`, narrowed by the shape bound ([`narrow_isotropic`]).
#[inline]
fn isotropic_cube_slope(s: &Isotropic, f: f64, l: f64, h: f64, w: f64, cell: &Cell) -> Interval {
    let d = Interval::new(l * l, h * h)
        .nonneg_mul(isotropic_slope_minus_z(s, cell))
        .scale(3.0 * f);
    narrow_isotropic(d, s, f, w, l, h)
}

/// The slope enclosure of `f max(Q, 0)³` along -z over a cell where `max(Q, 0)` lies in
/// `[l, h]`, for Q = `q`, an ellipsoid (`e`) that is not sphere-shaped: the product form
/// `3 f [l², h²] · ∂Q/∂t` narrowed by the shape bound
/// ([`fbs_core::bound::cube_slope_bound_root`]) with Q's leading coefficient along z and,
/// for the largest value of Q on the cell's lines along z, `top - lateral_k · r²`, r the
/// distance from the centre's (x, y) to the cell's x-y rectangle.
#[inline]
pub(super) fn ellipsoidal_cube_slope(
    q: &fbs_core::Quadric,
    e: &Ellipsoidal,
    f: f64,
    l: f64,
    h: f64,
    cell: &Cell,
) -> Interval {
    let d = Interval::new(l * l, h * h)
        .nonneg_mul(quadric_slope_minus_z(q, cell))
        .scale(3.0 * f);
    let near = |i: usize| ((cell.center[i] - e.m[i]).abs() - cell.half[i]).max(0.0);
    let (nx, ny) = (near(0), near(1));
    let w = e.top - e.lateral_k * (nx * nx + ny * ny);
    let m = fbs_core::bound::cube_slope_bound_root(l, h, w, e.root_kz);
    fbs_core::bound::narrow_symmetric(d, 3.0 * f.abs() * m)
}

/// The slope enclosure `d` of `f max(Q, 0)³` along -z over a cell where `max(Q, 0)` lies in
/// `[l, h]`, Q is the isotropic `s` and `w` its largest value on the cell's lines along z
/// ([`fbs_core::bound::isotropic_line_max_z`]), narrowed by the shape bound
/// ([`fbs_core::bound::cube_slope_bound`]).
#[inline]
fn narrow_isotropic(d: Interval, s: &Isotropic, f: f64, w: f64, l: f64, h: f64) -> Interval {
    let m = fbs_core::bound::cube_slope_bound_root(l, h, w, s.root_k);
    fbs_core::bound::narrow_symmetric(d, 3.0 * f.abs() * m)
}

#[cfg(test)]
mod tests {
    use super::*;
    use fbs_core::bound::{isotropic_line_max_z, quadric_taylor, TaylorMethod};
    use fbs_core::builtin::SplitMix64;
    use fbs_core::glam::DVec3;
    use fbs_core::Quadric;

    /// The first-order form is taken in the small cells of a one-object scene with
    /// sphere-shaped terms over a base that is not a constant (`bumps-16`'s ball), not over a
    /// constant base (the same terms on a molecule's `-c`), nor in a scene of two objects.
    #[test]
    fn combined_cells_only_over_a_base_that_varies() {
        let mut scene = FlatScene::lower(&fbs_core::builtin::by_name("bumps-16").unwrap()).unwrap();
        let all: Vec<u32> = (0..scene.perts.len() as u32).collect();
        let r2 = all
            .iter()
            .map(|&i| scene.perts[i as usize].iso.map(|s| s.w / s.k).unwrap())
            .fold(f64::INFINITY, f64::min);
        let want = COMBINED_CELLS * COMBINED_CELLS * r2;
        assert_eq!(combine_below::<TaylorMethod>(&scene, &all), want);
        scene.objects[0].base = Quadric::constant(-0.05);
        assert_eq!(combine_below::<TaylorMethod>(&scene, &all), 0.0);
        scene.objects[0].base = Quadric::sphere(DVec3::ZERO, 0.5);
        let second = scene.objects[0].clone();
        scene.objects.push(second);
        assert_eq!(combine_below::<TaylorMethod>(&scene, &all), 0.0);
    }

    /// The cells' column path ([`spheres`]) against the per-term one it replaces in the tiles
    /// of `crate::tile`'s sphere columns: the same child list and kept ranges as
    /// [`enclose_objects_keep`], value and slope enclosures bit for bit the same with one
    /// term (the partial sums are then the term itself), within rounding of the sequential
    /// sums with many, and the same bits at every column width the CPU runs (portable, AVX2,
    /// AVX-512). Cells of many sizes around the overlapping bumps and dents of `bumps-256`,
    /// with and without the combined form.
    #[test]
    fn column_cells_enclose_as_the_terms() {
        let widths = width::widths_for_test("column_cells_enclose_as_the_terms");
        let scene = FlatScene::lower(&fbs_core::builtin::by_name("bumps-256").unwrap()).unwrap();
        let base = &scene.objects[0].base;
        let minus_z = [
            Interval::point(0.0),
            Interval::point(0.0),
            Interval::point(-1.0),
        ];
        let mut g = SplitMix64(5);
        let all: Vec<u32> = (0..scene.perts.len() as u32).collect();
        let (mut objs, mut kept, mut slopes) = (Vec::new(), Vec::new(), Vec::new());
        let mut counters = Counters::default();
        let mut kept_terms = 0;
        for t in 0..600 {
            let n = [1, 1, 2, 3, 7, 8, 9, 17, 30, 256][t % 10];
            let start = g.next_u64() as usize % (all.len() - n + 1);
            let active = &all[start..start + n];
            let m = scene.perts[active[0] as usize].iso.unwrap().m;
            let h = 0.002 * (1 << (t % 9)) as f64;
            let cell = Cell {
                center: DVec3::from_array(std::array::from_fn(|i| m[i] + g.range(-0.05, 0.05))),
                half: DVec3::new(h, h * g.range(0.5, 2.0), h * g.range(0.5, 4.0)),
            };
            let combine = t % 3 == 0;
            let mut want = Vec::new();
            enclose_objects_keep::<TaylorMethod>(
                &scene,
                &cell,
                active,
                &mut want,
                &mut objs,
                &mut kept,
                &mut counters,
                combine,
            );
            let (want_e, want_kept) = (objs[0], kept.clone());
            slope_objects_kept_body(
                &scene,
                &cell,
                &minus_z,
                &want,
                &kept,
                &mut slopes,
                &mut counters,
                combine,
            );
            let want_d = slopes[0];
            kept_terms += want.len();
            let mut cols = spheres::SphereCols::default();
            cols.load(&scene, active);
            let mut runs = Vec::new();
            for &avx in &widths {
                let (mut out, mut oc, mut k2) = (Vec::new(), Default::default(), Vec::new());
                let sum = spheres::enclose(avx, &cell, active, &cols, &mut out, &mut oc, &mut k2);
                let mut e = TaylorMethod::enclose(base, &cell) + sum;
                if combine && e.straddles_zero() {
                    combine_cell(&scene, &cell, &out, &k2, &mut e);
                }
                assert_eq!(out, want, "case {t}");
                assert_eq!(k2, want_kept, "case {t}");
                let mut d = quadric_slope_minus_z(base, &cell)
                    + spheres::slope_minus_z(avx, &cell, &oc, &k2);
                if combine && d.straddles_zero() {
                    combine_slope(&scene, &cell, &out, &k2, &mut d);
                }
                let close = |a: Interval, b: Interval| {
                    let tol = 1e-12 * (1.0 + b.lo.abs().max(b.hi.abs()));
                    (a.lo - b.lo).abs() <= tol && (a.hi - b.hi).abs() <= tol
                };
                if n == 1 {
                    assert_eq!((e, d), (want_e, want_d), "case {t}: one term");
                } else {
                    assert!(
                        close(e, want_e) && close(d, want_d),
                        "case {t}: {e:?} {d:?}"
                    );
                }
                runs.push([e.lo, e.hi, d.lo, d.hi].map(f64::to_bits));
            }
            for (w, r) in widths.iter().zip(&runs) {
                assert_eq!(*r, runs[0], "case {t}: {w:?} and portable differ");
            }
        }
        assert!(
            kept_terms > 1000,
            "the cells keep too few terms: {kept_terms}"
        );
    }

    /// The narrowed slope of a turned ellipsoid ([`ellipsoidal_cube_slope`]) holds the true
    /// derivative along -z at sampled points of random cells, and is often much narrower
    /// than the product form.
    #[test]
    fn ellipsoidal_slope_bound_holds_the_derivative() {
        let mut g = SplitMix64(23);
        let mut narrower = 0;
        for case in 0..3000 {
            let r = DVec3::new(g.range(0.02, 0.4), g.range(0.02, 0.4), g.range(0.02, 0.4));
            let rot = DVec3::new(
                g.range(0.0, 360.0),
                g.range(0.0, 360.0),
                g.range(0.0, 360.0),
            );
            let c = DVec3::new(g.range(-0.8, 0.8), g.range(-0.8, 0.8), g.range(-0.8, 0.8));
            let aff = fbs_core::affine_from_srt(DVec3::ONE, rot, c);
            let q = Quadric::ellipsoid(DVec3::ZERO, r)
                .transformed(&aff)
                .scaled(g.range(0.1, 30.0));
            let Some(e) = q.ellipsoidal() else {
                continue;
            };
            let f = g.range(-1e6, 1e6);
            let hx = g.range(1e-4, 0.3);
            let rm = r.max_element();
            let cell = Cell {
                center: c + DVec3::new(
                    g.range(-1.5, 1.5) * rm,
                    g.range(-1.5, 1.5) * rm,
                    g.range(-1.5, 1.5) * rm,
                ),
                half: DVec3::new(hx, hx * g.range(0.2, 1.0), g.range(1e-4, 0.5)),
            };
            let qe = quadric_taylor(&q, &cell);
            if qe.hi <= 0.0 {
                continue;
            }
            let (l, h) = (qe.lo.max(0.0), qe.hi.max(0.0));
            let plain = Interval::new(l * l, h * h)
                .nonneg_mul(quadric_slope_minus_z(&q, &cell))
                .scale(3.0 * f);
            let d = ellipsoidal_cube_slope(&q, &e, f, l, h, &cell);
            if d.width() < 0.5 * plain.width() {
                narrower += 1;
            }
            for _ in 0..200 {
                let p = cell.center
                    + DVec3::new(g.range(-1.0, 1.0), g.range(-1.0, 1.0), g.range(-1.0, 1.0))
                        * cell.half;
                let v = q.eval(p);
                // d/dt of f max(Q, 0)^3 along -z.
                let dt = if v > 0.0 {
                    3.0 * f * v * v * -q.grad(p)[2]
                } else {
                    0.0
                };
                let tol = 1e-9 * (d.lo.abs().max(d.hi.abs())) + 1e-300;
                assert!(
                    d.lo - tol <= dt && dt <= d.hi + tol,
                    "case {case}: {dt} outside {d:?} (product {plain:?})"
                );
            }
        }
        assert!(
            narrower > 100,
            "the shape bound narrowed only {narrower} cases"
        );
    }

    /// The narrowed slope of a sphere-shaped perturbation holds the true derivative along -z
    /// at sampled points of random cells (and is often much narrower than the product form).
    #[test]
    fn isotropic_slope_bound_holds_the_derivative() {
        let mut g = SplitMix64(21);
        let dir = [
            Interval::point(0.0),
            Interval::point(0.0),
            Interval::point(-1.0),
        ];
        let mut narrower = 0;
        for case in 0..4000 {
            let r = g.range(0.01, 0.4);
            let c = [g.range(-0.8, 0.8), g.range(-0.8, 0.8), g.range(-0.8, 0.8)];
            // Spheres as the scenes build them, and scaled (k != 1).
            let q = Quadric::sphere(DVec3::from_array(c), r).scaled(if case % 2 == 0 {
                1.0
            } else {
                g.range(0.1, 30.0)
            });
            let f = g.range(-1e6, 1e6);
            let hx = g.range(1e-4, 0.3);
            let cell = Cell {
                center: DVec3::new(
                    c[0] + g.range(-1.5, 1.5) * r,
                    c[1] + g.range(-1.5, 1.5) * r,
                    c[2] + g.range(-1.5, 1.5) * r,
                ),
                half: DVec3::new(hx, hx * g.range(0.2, 1.0), g.range(1e-4, 0.5)),
            };
            let e = quadric_taylor(&q, &cell);
            if e.hi <= 0.0 {
                continue;
            }
            let (l, h) = (e.lo.max(0.0), e.hi.max(0.0));
            let plain =
                (Interval::new(l * l, h * h) * quadric_slope(&q, &cell, &dir)).scale(3.0 * f);
            let s = q.isotropic().unwrap();
            let w = isotropic_line_max_z(&s, &cell);
            let d = narrow_isotropic(plain, &s, f, w, l, h);
            if d.width() < 0.5 * plain.width() {
                narrower += 1;
            }
            for _ in 0..200 {
                let p = [
                    cell.center[0] + g.range(-1.0, 1.0) * cell.half[0],
                    cell.center[1] + g.range(-1.0, 1.0) * cell.half[1],
                    cell.center[2] + g.range(-1.0, 1.0) * cell.half[2],
                ];
                let v = q.eval(DVec3::from_array(p));
                // d/dt of f max(Q, 0)^3 along -z.
                let dt = if v > 0.0 {
                    3.0 * f * v * v * -q.grad(DVec3::from_array(p))[2]
                } else {
                    0.0
                };
                let tol = 1e-9 * (d.lo.abs().max(d.hi.abs())) + 1e-300;
                assert!(
                    d.lo - tol <= dt && dt <= d.hi + tol,
                    "case {case}: {dt} outside {d:?} (product {plain:?})"
                );
            }
        }
        assert!(
            narrower > 100,
            "the shape bound narrowed only {narrower} cases"
        );
    }
}
