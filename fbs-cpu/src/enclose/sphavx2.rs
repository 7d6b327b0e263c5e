//! The AVX2 forms of the sphere columns' loops: [`super::spheres`]'s enclosure and slope. The
//! same operations as the AVX-512 forms lane by lane, in f64 (the portable forms' precision:
//! the same bits), four lanes to a register, in [`super::ellavx2`]'s loops: terms
//! `j..j + 4` go into the partial sums `j % 8..j % 8 + 4`, so the sums are those of the
//! portable and AVX-512 forms bit for bit.
//!
//! **Safety.** Every function here is compiled for AVX2 and entered only through a
//! [`crate::features::Avx2`] proof (the callers' `ColWidth::Avx2`). The memory each touches is
//! stated at its loads and stores.

use std::arch::x86_64::*;

use fbs_core::bound::{Cell, Interval};

use super::ellavx2::{
    abs, add, cell_lanes, col, cube_slope, enclose_lanes, max0, mul, scale, slope_lanes, sub,
};
use super::spheres::{SphereCols, F, K, M, ROOT_K, W};
use crate::partial::Partial;

/// `spheres::enclose_avx512` four terms at a time: `isotropic_range_line_max_z`'s operations
/// lane by lane, in [`enclose_lanes`]'s loop.
#[target_feature(enable = "avx2")]
pub(super) fn enclose(
    cell: &Cell,
    active: &[u32],
    cols: &SphereCols,
    out: &mut Vec<u32>,
    out_cols: &mut SphereCols,
    kept: &mut Vec<(Interval, f64)>,
    p: &mut Partial,
) {
    let zero = _mm256_setzero_pd();
    let (c, h) = cell_lanes(cell);
    enclose_lanes(active, cols, out, out_cols, kept, p, |sp, s, j| {
        let mut near = [zero; 3];
        let mut far = [zero; 3];
        for i in 0..3 {
            // SAFETY: entries j..j + 4 of the columns (`enclose_lanes`'s).
            let e = abs(sub(c[i], unsafe { col(sp, s, M + i, j) }));
            let nn = max0(sub(e, h[i]));
            let g = add(e, h[i]);
            near[i] = mul(nn, nn);
            far[i] = mul(g, g);
        }
        // SAFETY: as above.
        let [k, w, f] = [K, W, F].map(|c| unsafe { col(sp, s, c, j) });
        let lateral = add(near[0], near[1]);
        let far_sum = add(add(far[0], far[1]), far[2]);
        let qlo = sub(w, mul(k, far_sum));
        let qhi = sub(w, mul(k, add(lateral, near[2])));
        let wl = sub(w, mul(k, lateral));
        // clamped_cube_times(f).
        let (l, u) = (max0(qlo), max0(qhi));
        let (elo, ehi) = scale(f, mul(mul(l, l), l), mul(mul(u, u), u));
        ([qlo, qhi, wl], [elo, ehi])
    })
}

/// `spheres::slope_avx512` four terms at a time, in [`slope_lanes`]'s loop.
#[target_feature(enable = "avx2")]
pub(super) fn slope(cell: &Cell, cols: &SphereCols, kept: &[(Interval, f64)], p: &mut Partial) {
    let cz = _mm256_set1_pd(cell.center[2]);
    let hz = _mm256_set1_pd(cell.half[2]);
    let two = _mm256_set1_pd(2.0);
    slope_lanes(cols, kept, p, |sp, s, j, ranges, m| {
        // SAFETY: entries j.. of `kept` in the list's lanes (`slope_lanes`'s).
        let ((qlo, qhi), w) = unsafe { (ranges.get(j, m), ranges.line_max(j, m)) };
        // SAFETY: entries j..j + 4 of the columns (`slope_lanes`'s).
        let [mz, k, f, rk] = [M + 2, K, F, ROOT_K].map(|c| unsafe { col(sp, s, c, j) });
        let k2 = mul(two, k);
        let e = sub(cz, mz);
        let d = [mul(k2, sub(e, hz)), mul(k2, add(e, hz))];
        cube_slope([max0(qlo), max0(qhi)], d, f, w, rk)
    })
}
