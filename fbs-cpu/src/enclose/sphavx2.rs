//! The AVX2 forms of the sphere columns' loops: [`super::spheres`]'s enclosure and slope. The
//! same operations as the AVX-512 forms lane by lane, in f64 (the portable forms' precision:
//! the same bits), four lanes to a register, with [`super::ellavx2`]'s helpers: terms
//! `j..j + 4` go into the partial sums `j % 8..j % 8 + 4`, so the sums are those of the
//! portable and AVX-512 forms bit for bit; masks are vectors of all-ones lanes, the kept
//! lanes' compression a permutation from a table.
//!
//! **Safety.** Every function here is compiled for AVX2 and entered only through a
//! [`crate::features::Avx2`] proof (the callers' `ColWidth::Avx2`). The memory each touches is
//! stated at its loads and stores.

use std::arch::x86_64::*;

use fbs_core::bound::{Cell, Interval};

use super::ellavx2::{
    abs, add, add_in, and, cell_lanes, col, cube_slope, gt, keep_lanes, max0, mul, scale,
    store_half, sub, tail,
};
use super::kept::Ranges4;
use super::spheres::{SphereCols, COLS, F, K, M, ROOT_K, W};
use crate::partial::Partial;

/// `spheres::enclose_avx512` four terms at a time: `isotropic_range_line_max_z`'s operations
/// lane by lane, the kept lanes' columns permuted to the front of a register and stored whole
/// at the child's end (the lanes past it are overwritten next), their indices, ranges and line
/// maxima written one by one.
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
    let n_in = active.len();
    let (s, os) = (cols.stride, out_cols.stride);
    // The memory the unsafe blocks below touch: cols and out_cols hold COLS * stride
    // initialised entries, each stride a multiple of 8 and at least n_in (the parent's may be
    // longer): the loads read 4 entries of one column from j (a multiple of 4 below n_in, so
    // j + 4 <= stride), the stores write 4 entries of one column from n <= j; `out` has room
    // for n_in indices and `kept` for n_in entries (reserved by `enclose`), written below
    // n_in only.
    assert!(s >= n_in && os >= n_in && s % 8 == 0 && os % 8 == 0);
    assert!(out.capacity() >= n_in && kept.capacity() >= n_in);
    assert!(cols.data.len() >= COLS * s && out_cols.data.len() >= COLS * os);
    let sp = cols.data.as_ptr();
    let dp = out_cols.data.as_mut_ptr();
    let op = out.as_mut_ptr();
    let kp = kept.as_mut_ptr();
    let zero = _mm256_setzero_pd();
    let (c, h) = cell_lanes(cell);
    let mut plo = [zero; 2];
    let mut phi = [zero; 2];
    let mut n = 0usize;
    let mut j = 0usize;
    while j < n_in {
        let half = (j / 4) % 2;
        let m = tail(n_in - j);
        let mut near = [zero; 3];
        let mut far = [zero; 3];
        for i in 0..3 {
            // SAFETY: in the column (above).
            let e = abs(sub(c[i], unsafe { col(sp, s, M + i, j) }));
            let nn = max0(sub(e, h[i]));
            let g = add(e, h[i]);
            near[i] = mul(nn, nn);
            far[i] = mul(g, g);
        }
        // SAFETY: in the columns (above).
        let (k, w, f) = unsafe { (col(sp, s, K, j), col(sp, s, W, j), col(sp, s, F, j)) };
        let lateral = add(near[0], near[1]);
        let far_sum = add(add(far[0], far[1]), far[2]);
        let qlo = sub(w, mul(k, far_sum));
        let qhi = sub(w, mul(k, add(lateral, near[2])));
        let wl = sub(w, mul(k, lateral));
        // clamped_cube_times(f).
        let (l, u) = (max0(qlo), max0(qhi));
        let (elo, ehi) = scale(f, mul(mul(l, l), l), mul(mul(u, u), u));
        plo[half] = add_in(plo[half], m, elo);
        phi[half] = add_in(phi[half], m, ehi);
        let keep = _mm256_movemask_pd(and(m, gt(qhi, zero))) as usize;
        if keep != 0 {
            let ranges = [qlo, qhi, wl];
            // SAFETY: within the columns and the room of `out` and `kept` (above).
            n = unsafe {
                keep_lanes::<COLS>(keep, (sp, s), (dp, os), j, n, active, (op, kp), ranges)
            };
        }
        j += 4;
    }
    // SAFETY: the first n entries of `out` and `kept` were written above (n <= n_in, within
    // the capacity reserved).
    unsafe {
        out.set_len(n);
        kept.set_len(n);
    }
    out_cols.n = n;
    for h in 0..2 {
        store_half(&mut p.lo, h, plo[h]);
        store_half(&mut p.hi, h, phi[h]);
    }
}

/// `spheres::slope_avx512` four terms at a time.
#[target_feature(enable = "avx2")]
pub(super) fn slope(cell: &Cell, cols: &SphereCols, kept: &[(Interval, f64)], p: &mut Partial) {
    let n_in = kept.len();
    let s = cols.stride;
    // The memory the unsafe blocks below touch: the gathers read entries j..j + 4 of `kept`,
    // masked to its length; the loads read 4 entries of one column from j (a multiple of 4
    // below n_in: within the stride, a multiple of 8 at least kept's length).
    assert!(cols.n == n_in && s >= n_in && cols.data.len() >= COLS * s);
    let sp = cols.data.as_ptr();
    let Some(ranges) = Ranges4::new(kept) else {
        return;
    };
    let zero = _mm256_setzero_pd();
    let cz = _mm256_set1_pd(cell.center[2]);
    let hz = _mm256_set1_pd(cell.half[2]);
    let two = _mm256_set1_pd(2.0);
    let mut plo = [zero; 2];
    let mut phi = [zero; 2];
    let mut j = 0usize;
    while j < n_in {
        let half = (j / 4) % 2;
        let m = tail(n_in - j);
        // SAFETY: entries j.. of `kept`, masked to its length (above).
        let ((qlo, qhi), w) = unsafe { (ranges.get(j, m), ranges.line_max(j, m)) };
        // SAFETY: in the columns (above).
        let [mz, k, f, rk] = [M + 2, K, F, ROOT_K].map(|c| unsafe { col(sp, s, c, j) });
        let k2 = mul(two, k);
        let e = sub(cz, mz);
        let d = [mul(k2, sub(e, hz)), mul(k2, add(e, hz))];
        let (rlo, rhi) = cube_slope([max0(qlo), max0(qhi)], d, f, w, rk);
        plo[half] = add_in(plo[half], m, rlo);
        phi[half] = add_in(phi[half], m, rhi);
        j += 4;
    }
    for h in 0..2 {
        store_half(&mut p.lo, h, plo[h]);
        store_half(&mut p.hi, h, phi[h]);
    }
}
