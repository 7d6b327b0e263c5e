//! The cells of a tile whose perturbations are all ellipsoids, some sphere-shaped and some
//! not: each cell's list in two parts, the sphere-shaped terms first ([`super::spheres`]'s
//! columns), then the others ([`super::ellipsoids`]' columns), so each kind takes its own
//! vector path and neither falls back to the term-by-term one because of the other. The
//! child of such a list is again one (the kept terms of each part, in order), its split the
//! number of sphere-shaped terms kept. The enclosures are those of the parts added; the
//! small cells' first-order forms hold the sphere-shaped terms term by term (as in a tile of
//! sphere-shaped terms alone) and the others' parts from their columns
//! ([`super::ellforms::add_cell`], [`super::ellforms::add_slope`]).

use fbs_core::bound::{Cell, CellSlopeSum, CellSum, Interval};
use fbs_core::FlatScene;

use super::ellipsoids::{self, EllCols};
use super::spheres::{self, SphereCols};
use super::width::ColWidth;
use super::{ellforms, isotropic_cube_slope, tighten};

/// Whether the two-part columns take `active`: every term an ellipsoid, at least one
/// sphere-shaped and one not (a list of one kind takes that kind's columns alone).
pub(crate) fn is_mixed(scene: &FlatScene, active: &[u32]) -> bool {
    let (mut iso, mut other) = (false, false);
    for &i in active {
        let p = &scene.perts[i as usize];
        match (&p.iso, &p.ell) {
            (Some(_), _) => iso = true,
            (None, Some(_)) => other = true,
            (None, None) => return false,
        }
    }
    iso && other
}

/// `active` reordered with its sphere-shaped terms first, each part in its own order; the
/// number of those.
pub(crate) fn partition(scene: &FlatScene, active: &mut [u32]) -> usize {
    let is_iso = |i: u32| scene.perts[i as usize].iso.is_some();
    let mut others: Vec<u32> = active.iter().copied().filter(|&i| !is_iso(i)).collect();
    let mut n = 0;
    for j in 0..active.len() {
        if is_iso(active[j]) {
            active[n] = active[j];
            n += 1;
        }
    }
    active[n..].swap_with_slice(&mut others);
    n
}

/// The columns of a two-part list: the sphere-shaped part's and the others'.
pub(crate) struct Parts<'a> {
    pub(crate) spheres: &'a SphereCols,
    pub(crate) ellipsoids: &'a EllCols,
}

/// Where [`enclose`] writes the child's columns.
pub(crate) struct PartsOut<'a> {
    pub(crate) spheres: &'a mut SphereCols,
    pub(crate) ellipsoids: &'a mut EllCols,
}

/// The enclosure over `cell` of the sum of the terms `active` (its first `split` sphere-shaped,
/// their columns `cols`), to be added to the base's: [`spheres::enclose`] of the first part
/// and [`ellipsoids::enclose`] of the rest, added; the kept terms go to `out` and `kept`, the
/// sphere-shaped part first, their columns to `out_cols`. `rest` is room for the second
/// part's child. Returns the enclosure and the child's split.
#[allow(clippy::too_many_arguments)]
pub(crate) fn enclose(
    width: ColWidth,
    scene: &FlatScene,
    cell: &Cell,
    active: &[u32],
    split: usize,
    cols: Parts,
    out: &mut Vec<u32>,
    out_cols: PartsOut,
    kept: &mut Vec<(Interval, f64)>,
    rest: &mut (Vec<u32>, Vec<(Interval, f64)>),
) -> (Interval, usize) {
    let (a, b) = active.split_at(split);
    let s = spheres::enclose(
        width.avx512(),
        cell,
        a,
        cols.spheres,
        out,
        out_cols.spheres,
        kept,
    );
    let n = out.len();
    let (rest_out, rest_kept) = rest;
    let e = ellipsoids::enclose(
        width,
        scene,
        cell,
        b,
        cols.ellipsoids,
        rest_out,
        out_cols.ellipsoids,
        rest_kept,
    );
    out.extend_from_slice(rest_out);
    kept.extend_from_slice(rest_kept);
    (s.add(e), n)
}

/// The slope along -z over `cell` of the terms kept by [`enclose`] (`active`, its first
/// `split` sphere-shaped; their columns `cols`, their ranges `kept`):
/// [`spheres::slope_minus_z`] of the first part and [`ellipsoids::slope_minus_z`] of the rest,
/// added.
#[allow(clippy::too_many_arguments)]
pub(crate) fn slope_minus_z(
    width: ColWidth,
    scene: &FlatScene,
    cell: &Cell,
    active: &[u32],
    split: usize,
    cols: Parts,
    kept: &[(Interval, f64)],
) -> Interval {
    let (ks, ke) = kept.split_at(split);
    let s = spheres::slope_minus_z(width.avx512(), cell, cols.spheres, ks);
    let e = ellipsoids::slope_minus_z(width, scene, cell, &active[split..], cols.ellipsoids, ke);
    s.add(e)
}

/// [`super::combine_cell`] for a two-part list kept by [`enclose`]: the sphere-shaped terms
/// term by term, then the others' parts from their columns `cols`
/// ([`ellforms::add_cell`]), intersected with `e`.
#[allow(clippy::too_many_arguments)]
pub(crate) fn combine_cell(
    width: ColWidth,
    scene: &FlatScene,
    cell: &Cell,
    active: &[u32],
    split: usize,
    cols: &EllCols,
    kept: &[(Interval, f64)],
    e: &mut Interval,
) {
    let mut sum = CellSum::new(cell);
    for (&i, (q, _)) in active[..split].iter().zip(kept) {
        let p = &scene.perts[i as usize];
        let s = p.iso.as_ref().expect("the sphere-shaped part");
        sum.add_isotropic(s, p.f, *q, cell);
    }
    let (a, k) = (&active[split..], &kept[split..]);
    ellforms::add_cell(width, scene, cell, a, cols, k, &mut sum);
    tighten(e, sum.finish(&scene.objects[0].base, cell));
}

/// [`super::combine_slope`] for a two-part list kept by [`enclose`], as [`combine_cell`].
#[allow(clippy::too_many_arguments)]
pub(crate) fn combine_slope(
    width: ColWidth,
    scene: &FlatScene,
    cell: &Cell,
    active: &[u32],
    split: usize,
    cols: &EllCols,
    kept: &[(Interval, f64)],
    e: &mut Interval,
) {
    let mut sum = CellSlopeSum::new(cell);
    for (&i, (q, w)) in active[..split].iter().zip(kept) {
        let p = &scene.perts[i as usize];
        let s = p.iso.as_ref().expect("the sphere-shaped part");
        if q.lo > 0.0 {
            sum.add_isotropic(s, p.f, *q, cell);
        } else if q.hi > 0.0 {
            sum.add_apart(isotropic_cube_slope(s, p.f, 0.0, q.hi, *w, cell));
        }
    }
    let (a, k) = (&active[split..], &kept[split..]);
    ellforms::add_slope(width, scene, cell, a, cols, k, &mut sum);
    tighten(e, sum.finish(&scene.objects[0].base, cell));
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::enclose::{combine_cell, combine_slope, enclose_objects_keep, slope_objects_kept};
    use fbs_core::bound::{quadric_slope_minus_z, Counters, QuadricBound, TaylorMethod};
    use fbs_core::builtin::SplitMix64;
    use fbs_core::glam::DVec3;
    use fbs_core::Quadric;

    /// `bumps-n` with the bumps and dents of index i, (i / 2) odd, turned ellipsoids of radii
    /// 1.4 r, r and 0.7 r (the heights kept), the others the spheres.
    fn mixed_bumps(n: usize) -> FlatScene {
        let mut scene = fbs_core::builtin::bumps(n);
        let mut g = SplitMix64(23);
        for (i, p) in scene.objects[0].form.perturbations.iter_mut().enumerate() {
            let s = p.quadric.isotropic().expect("bumps are spheres");
            let rot = DVec3::new(
                g.range(0.0, 360.0),
                g.range(0.0, 360.0),
                g.range(0.0, 360.0),
            );
            if (i / 2) % 2 == 0 {
                continue;
            }
            let r = (s.w / s.k).sqrt();
            let aff = fbs_core::affine_from_srt(DVec3::ONE, rot, s.m);
            let q =
                Quadric::ellipsoid(DVec3::ZERO, DVec3::new(1.4 * r, r, 0.7 * r)).transformed(&aff);
            p.quadric = q.scaled(s.w / q.eval(s.m));
        }
        FlatScene::lower(&scene).unwrap()
    }

    /// The two-part lists against the term-by-term path they replace (`enclose_objects_keep`,
    /// `slope_objects_kept`, `combine_cell`, `combine_slope`) on the same, partitioned, list:
    /// the same child lists (sphere-shaped part first, its split) and kept ranges bit for bit,
    /// both parts' child columns those of the child's parts; value and slope enclosures,
    /// with and without the combined forms, within rounding of the sequential sums; every
    /// column width the same bits as the portable one. Cells of many sizes around turned and
    /// round overlapping bumps and dents, lists of many lengths.
    #[test]
    fn mixed_columns_enclose_as_the_terms() {
        let widths = super::super::width::widths_for_test("mixed_columns_enclose_as_the_terms");
        let scene = mixed_bumps(256);
        let base = &scene.objects[0].base;
        let mut g = SplitMix64(9);
        let all: Vec<u32> = (0..scene.perts.len() as u32).collect();
        let (mut objs, mut kept, mut slopes) = (Vec::new(), Vec::new(), Vec::new());
        let mut counters = Counters::default();
        let (mut mixed_cases, mut narrowed) = (0, 0);
        for t in 0..600 {
            let n = [2, 3, 5, 8, 9, 12, 17, 30, 64, 256][t % 10];
            let start = g.next_u64() as usize % (all.len() - n + 1);
            let mut active = all[start..start + n].to_vec();
            if !is_mixed(&scene, &active) {
                continue;
            }
            mixed_cases += 1;
            let split = partition(&scene, &mut active);
            assert!(active[..split]
                .iter()
                .all(|&i| scene.perts[i as usize].iso.is_some()));
            assert!(active[split..]
                .iter()
                .all(|&i| scene.perts[i as usize].iso.is_none()));
            let m = scene.perts[active[0] as usize].iso.unwrap().m;
            let h = 0.002 * (1 << (t % 9)) as f64;
            let cell = Cell {
                center: DVec3::from_array(std::array::from_fn(|i| m[i] + g.range(-0.08, 0.08))),
                half: DVec3::new(h, h * g.range(0.5, 2.0), h * g.range(0.5, 4.0)),
            };
            let combine = t % 3 == 0;
            let mut want = Vec::new();
            enclose_objects_keep::<TaylorMethod>(
                &scene,
                &cell,
                &active,
                &mut want,
                &mut objs,
                &mut kept,
                &mut counters,
                false,
            );
            let mut want_e = objs[0];
            if combine && want_e.straddles_zero() {
                combine_cell(&scene, &cell, &want, &kept, &mut want_e);
            }
            let want_kept = kept.clone();
            let minus_z = [0.0, 0.0, -1.0].map(Interval::point);
            slope_objects_kept(
                None,
                &scene,
                &cell,
                &minus_z,
                &want,
                &kept,
                &mut slopes,
                &mut counters,
                false,
            );
            let mut want_d = slopes[0];
            if combine && want_d.straddles_zero() {
                combine_slope(&scene, &cell, &want, &kept, &mut want_d);
            }
            let want_split = want
                .iter()
                .take_while(|&&i| scene.perts[i as usize].iso.is_some())
                .count();
            let mut sc = SphereCols::default();
            sc.load(&scene, &active[..split]);
            let mut ec = EllCols::default();
            ec.load(&scene, &active[split..]);
            let mut runs = Vec::new();
            for &w in &widths {
                let (mut out, mut k2) = (Vec::new(), Vec::new());
                let (mut osc, mut oec) = (SphereCols::default(), EllCols::default());
                let mut rest = (Vec::new(), Vec::new());
                let parts = Parts {
                    spheres: &sc,
                    ellipsoids: &ec,
                };
                let outs = PartsOut {
                    spheres: &mut osc,
                    ellipsoids: &mut oec,
                };
                let (sum, s2) = enclose(
                    w, &scene, &cell, &active, split, parts, &mut out, outs, &mut k2, &mut rest,
                );
                assert_eq!((&out, s2), (&want, want_split), "case {t}");
                let bits = |k: &[(Interval, f64)]| {
                    k.iter()
                        .map(|(q, w)| [q.lo, q.hi, *w].map(f64::to_bits))
                        .collect::<Vec<_>>()
                };
                assert_eq!(bits(&k2), bits(&want_kept), "case {t}");
                let mut again = SphereCols::default();
                again.load(&scene, &out[..s2]);
                assert_eq!(osc.n, s2);
                assert_eq!(
                    osc.data[..osc.n].to_vec(),
                    again.data[..again.n].to_vec(),
                    "case {t}: sphere columns"
                );
                let mut e = TaylorMethod::enclose(base, &cell).add(sum);
                if combine && e.straddles_zero() {
                    let before = e;
                    combine_cell_mixed(w, &scene, &cell, &out, s2, &oec, &k2, &mut e);
                    narrowed += (e != before) as usize;
                }
                let parts = Parts {
                    spheres: &osc,
                    ellipsoids: &oec,
                };
                let mut d = quadric_slope_minus_z(base, &cell)
                    .add(slope_minus_z(w, &scene, &cell, &out, s2, parts, &k2));
                if combine && d.straddles_zero() {
                    combine_slope_mixed(w, &scene, &cell, &out, s2, &oec, &k2, &mut d);
                }
                let close = |a: Interval, b: Interval| {
                    let tol = 1e-12 * (1.0 + b.lo.abs().max(b.hi.abs()));
                    (a.lo - b.lo).abs() <= tol && (a.hi - b.hi).abs() <= tol
                };
                assert!(
                    close(e, want_e) && close(d, want_d),
                    "case {t}: {e:?} {d:?} vs {want_e:?} {want_d:?}"
                );
                runs.push([e.lo, e.hi, d.lo, d.hi].map(f64::to_bits));
            }
            for (w, r) in widths.iter().zip(&runs).skip(1) {
                assert_eq!(runs[0], *r, "case {t}: {w:?} and portable differ");
            }
        }
        assert!(mixed_cases > 400, "{mixed_cases} mixed lists");
        assert!(narrowed > 30, "the combined form narrowed {narrowed} cells");
    }

    use super::{combine_cell as combine_cell_mixed, combine_slope as combine_slope_mixed};
}
