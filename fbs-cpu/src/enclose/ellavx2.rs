//! The AVX2 forms of the ellipsoid columns' loops: [`super::ellipsoids`]'s enclosure and slope,
//! [`super::ellforms`]'s combined first-order forms of value and slope. The same operations as
//! the AVX-512 forms lane by lane, in f64 (the portable forms' precision: the same bits), four
//! lanes to a register: terms `j..j + 4` go into the partial sums `j % 8..j % 8 + 4`, so the
//! sums are those of the portable and AVX-512 forms bit for bit. AVX2 has no mask registers:
//! a mask is a vector of all-ones lanes, a select a `blendv`, a masked sum a blend of the sum
//! and the old value, the kept lanes' compression a permutation from a table.
//!
//! The four-lane helpers here are shared with [`super::sphavx2`], the sphere columns' forms.
//!
//! **Safety.** Every function here is compiled for AVX2 and entered only through a
//! [`crate::features::Avx2`] proof (the callers' `ColWidth::Avx2`), or from another function
//! of this file or of [`super::sphavx2`] (the helpers, inlined into those). The memory each
//! touches is stated at its loads and stores.

use std::arch::x86_64::*;

use fbs_core::bound::{Cell, Interval};

use super::cols::Cols;
use super::ellipsoids::{EllCols, COLS, F, LAT, MAX_K, MX, ROOT_KZ, TOP};
use super::kept::Ranges4;
use crate::partial::Partial;

/// For each 4-bit set of kept lanes, the `permutevar8x32` indices that move those f64 lanes
/// (two 32-bit halves each) to the front in order (the rest: lane 0, overwritten later).
static COMPRESS: [[i32; 8]; 16] = compress_table();

const fn compress_table() -> [[i32; 8]; 16] {
    let mut t = [[0i32; 8]; 16];
    let mut m = 0;
    while m < 16 {
        let (mut k, mut l) = (0usize, 0i32);
        while l < 4 {
            if m & (1 << l) != 0 {
                t[m][2 * k] = 2 * l;
                t[m][2 * k + 1] = 2 * l + 1;
                k += 1;
            }
            l += 1;
        }
        m += 1;
    }
    t
}

#[inline(always)]
pub(super) fn abs(v: __m256d) -> __m256d {
    // SAFETY: AVX intrinsics, inlined into AVX2 functions (the module's note).
    unsafe { _mm256_andnot_pd(_mm256_set1_pd(-0.0), v) }
}

#[inline(always)]
pub(super) fn negate(v: __m256d) -> __m256d {
    // SAFETY: as `abs`.
    unsafe { _mm256_xor_pd(v, _mm256_set1_pd(-0.0)) }
}

#[inline(always)]
pub(super) fn mul(a: __m256d, b: __m256d) -> __m256d {
    // SAFETY: as `abs`.
    unsafe { _mm256_mul_pd(a, b) }
}

#[inline(always)]
pub(super) fn add(a: __m256d, b: __m256d) -> __m256d {
    // SAFETY: as `abs`.
    unsafe { _mm256_add_pd(a, b) }
}

#[inline(always)]
pub(super) fn sub(a: __m256d, b: __m256d) -> __m256d {
    // SAFETY: as `abs`.
    unsafe { _mm256_sub_pd(a, b) }
}

/// `if m { b } else { a }` per lane (`_mm512_mask_blend_pd(m, a, b)`).
#[inline(always)]
pub(super) fn blend(m: __m256d, a: __m256d, b: __m256d) -> __m256d {
    // SAFETY: as `abs`.
    unsafe { _mm256_blendv_pd(a, b, m) }
}

/// `x.max(0.0)` as MAXPD: 0 where x is NaN.
#[inline(always)]
pub(super) fn max0(x: __m256d) -> __m256d {
    // SAFETY: as `abs`.
    unsafe { _mm256_max_pd(x, _mm256_setzero_pd()) }
}

macro_rules! cmp {
    ($name:ident, $p:ident) => {
        #[inline(always)]
        pub(super) fn $name(a: __m256d, b: __m256d) -> __m256d {
            // SAFETY: as `abs`.
            unsafe { _mm256_cmp_pd::<$p>(a, b) }
        }
    };
}
cmp!(lt, _CMP_LT_OQ);
cmp!(le, _CMP_LE_OQ);
cmp!(gt, _CMP_GT_OQ);
cmp!(ge, _CMP_GE_OQ);

#[inline(always)]
pub(super) fn and(a: __m256d, b: __m256d) -> __m256d {
    // SAFETY: as `abs`.
    unsafe { _mm256_and_pd(a, b) }
}

/// `!a & b`.
#[inline(always)]
pub(super) fn andnot(a: __m256d, b: __m256d) -> __m256d {
    // SAFETY: as `abs`.
    unsafe { _mm256_andnot_pd(a, b) }
}

/// `acc + v` in the lanes of `m`, `acc` elsewhere (`_mm512_mask_add_pd(acc, m, acc, v)`).
#[inline(always)]
pub(super) fn add_in(acc: __m256d, m: __m256d, v: __m256d) -> __m256d {
    blend(m, acc, add(acc, v))
}

/// The lanes `0..left` of four.
#[inline(always)]
pub(super) fn tail(left: usize) -> __m256d {
    // SAFETY: as `abs`.
    unsafe {
        _mm256_cmp_pd::<_CMP_LT_OQ>(
            _mm256_set_pd(3.0, 2.0, 1.0, 0.0),
            _mm256_set1_pd(left.min(4) as f64),
        )
    }
}

/// The cell's centre and half sizes, each in four lanes.
#[inline(always)]
pub(super) fn cell_lanes(cell: &Cell) -> ([__m256d; 3], [__m256d; 3]) {
    // SAFETY: as `abs`.
    let splat = |v: f64| unsafe { _mm256_set1_pd(v) };
    (
        cell.center.to_array().map(splat),
        cell.half.to_array().map(splat),
    )
}

/// Four entries of column `k` from `j` (`j + 4` within the stride: the caller's).
#[inline(always)]
pub(super) unsafe fn col(sp: *const f64, s: usize, k: usize, j: usize) -> __m256d {
    // SAFETY: the caller's.
    unsafe { _mm256_loadu_pd(sp.add(k * s + j)) }
}

/// `Quadric::eval` and `Quadric::grad` at the centre `[x, y, z]` of the coefficients `c`, the
/// scalar code's operations.
#[inline(always)]
fn eval_grad(c: &[__m256d; 10], [x, y, z]: [__m256d; 3]) -> (__m256d, [__m256d; 3]) {
    // SAFETY: as `abs`.
    let two = unsafe { _mm256_set1_pd(2.0) };
    let f0 = add(
        add(
            add(
                mul(
                    x,
                    add(add(add(mul(c[0], x), mul(c[3], y)), mul(c[4], z)), c[6]),
                ),
                mul(y, add(add(mul(c[1], y), mul(c[5], z)), c[7])),
            ),
            mul(z, add(mul(c[2], z), c[8])),
        ),
        c[9],
    );
    let gx = add(
        add(add(mul(mul(two, c[0]), x), mul(c[3], y)), mul(c[4], z)),
        c[6],
    );
    let gy = add(
        add(add(mul(mul(two, c[1]), y), mul(c[3], x)), mul(c[5], z)),
        c[7],
    );
    let gz = add(
        add(add(mul(mul(two, c[2]), z), mul(c[4], x)), mul(c[5], y)),
        c[8],
    );
    (f0, [gx, gy, gz])
}

/// `scale(f)` of `[a, b]` per lane: `[f a, f b]`, swapped where `f < 0`.
#[inline(always)]
pub(super) fn scale(f: __m256d, a: __m256d, b: __m256d) -> (__m256d, __m256d) {
    // SAFETY: as `abs`.
    let neg = lt(f, unsafe { _mm256_setzero_pd() });
    let (u, v) = (mul(f, a), mul(f, b));
    (blend(neg, u, v), blend(neg, v, u))
}

/// Four partial-sum lanes into the eight of `p` (`half` 0: sums 0..4, 1: 4..8).
#[inline(always)]
pub(super) fn store_half(p: &mut [f64; 8], half: usize, v: __m256d) {
    // SAFETY: four f64 into entries 4 half.. of an array of eight (half < 2).
    unsafe { _mm256_storeu_pd(p[4 * half..4 * half + 4].as_mut_ptr(), v) }
}

/// The loop of a column enclosure four terms at a time: `term(sp, s, j)` gives terms
/// `j..j + 4`'s ranges over the cell with their line maxima, `[lo, hi, w]`, and their
/// enclosures `[lo, hi]` of `f max(Q, 0)³`, from entries `j..j + 4` of the columns at `sp`
/// (stride `s`; they lie within the columns). The enclosures go into the partial sums
/// `j % 8..j % 8 + 4` of `p` (the list's lanes); the terms whose range is positive to the child:
/// their columns permuted to the front of a register and stored whole at the child's end (the
/// lanes past it are overwritten next), their indices and ranges written one by one.
#[target_feature(enable = "avx2")]
#[inline]
pub(super) fn enclose_lanes<const C: usize>(
    active: &[u32],
    cols: &Cols<C>,
    out: &mut Vec<u32>,
    out_cols: &mut Cols<C>,
    kept: &mut Vec<(Interval, f64)>,
    p: &mut Partial,
    mut term: impl FnMut(*const f64, usize, usize) -> ([__m256d; 3], [__m256d; 2]),
) {
    let n_in = active.len();
    let (s, os) = (cols.stride, out_cols.stride);
    // The memory the unsafe blocks below touch: cols and out_cols hold C * stride initialised
    // entries, each stride a multiple of 8 and at least n_in (the parent's may be longer):
    // the loads read 4 entries of one column from j (a multiple of 4 below n_in, so
    // j + 4 <= stride), the stores write 4 entries of one column from n <= j; `out` has room
    // for n_in indices and `kept` for n_in entries (reserved by the caller), written below
    // n_in only.
    assert!(s >= n_in && os >= n_in && s.is_multiple_of(8) && os.is_multiple_of(8));
    assert!(out.capacity() >= n_in && kept.capacity() >= n_in);
    assert!(cols.data.len() >= C * s && out_cols.data.len() >= C * os);
    let sp = cols.data.as_ptr();
    let dp = out_cols.data.as_mut_ptr();
    let op = out.as_mut_ptr();
    let kp = kept.as_mut_ptr();
    let zero = _mm256_setzero_pd();
    let mut plo = [zero; 2];
    let mut phi = [zero; 2];
    let mut n = 0usize;
    let mut j = 0usize;
    while j < n_in {
        let half = (j / 4) % 2;
        let m = tail(n_in - j);
        let ([qlo, qhi, w], [elo, ehi]) = term(sp, s, j);
        plo[half] = add_in(plo[half], m, elo);
        phi[half] = add_in(phi[half], m, ehi);
        let keep = _mm256_movemask_pd(and(m, gt(qhi, zero))) as usize;
        if keep != 0 {
            // SAFETY: a table entry of eight i32; within the columns (above).
            unsafe {
                let perm = _mm256_loadu_si256(COMPRESS[keep].as_ptr() as *const __m256i);
                for k in 0..C {
                    let v = _mm256_castpd_ps(col(sp, s, k, j));
                    let v = _mm256_castps_pd(_mm256_permutevar8x32_ps(v, perm));
                    _mm256_storeu_pd(dp.add(k * os + n), v);
                }
            }
            let (mut lo4, mut hi4, mut w4) = ([0.0; 4], [0.0; 4], [0.0; 4]);
            // SAFETY: four f64 into arrays of four.
            unsafe {
                _mm256_storeu_pd(lo4.as_mut_ptr(), qlo);
                _mm256_storeu_pd(hi4.as_mut_ptr(), qhi);
                _mm256_storeu_pd(w4.as_mut_ptr(), w);
            }
            let mut b = keep;
            while b != 0 {
                let t = b.trailing_zeros() as usize;
                // SAFETY: n < n_in, within the room of `out` and `kept` (above).
                unsafe {
                    op.add(n).write(active[j + t]);
                    kp.add(n).write((Interval::new(lo4[t], hi4[t]), w4[t]));
                }
                n += 1;
                b &= b - 1;
            }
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

/// The loop of a column slope four terms at a time: `term(sp, s, j, ranges, m)` gives the
/// slopes `[lo, hi]` of kept terms `j..j + 4` from entries `j..j + 4` of the columns at `sp`
/// (stride `s`; they lie within the columns) and their entries of `kept` (read by `ranges`
/// in the lanes of `m`, those of the list), into the partial sums `j % 8..j % 8 + 4` of `p`.
#[target_feature(enable = "avx2")]
#[inline]
pub(super) fn slope_lanes<const C: usize>(
    cols: &Cols<C>,
    kept: &[(Interval, f64)],
    p: &mut Partial,
    mut term: impl FnMut(*const f64, usize, usize, &Ranges4, __m256d) -> (__m256d, __m256d),
) {
    let n_in = kept.len();
    let s = cols.stride;
    // The memory the terms read: entries j..j + 4 of `kept`, masked to its length; 4 entries
    // of one column from j (a multiple of 4 below n_in: within the stride, a multiple of 8 at
    // least kept's length).
    assert!(cols.n == n_in && s >= n_in && s.is_multiple_of(8) && cols.data.len() >= C * s);
    let sp = cols.data.as_ptr();
    let Some(ranges) = Ranges4::new(kept) else {
        return;
    };
    let zero = _mm256_setzero_pd();
    let mut plo = [zero; 2];
    let mut phi = [zero; 2];
    let mut j = 0usize;
    while j < n_in {
        let half = (j / 4) % 2;
        let m = tail(n_in - j);
        let (rlo, rhi) = term(sp, s, j, &ranges, m);
        plo[half] = add_in(plo[half], m, rlo);
        phi[half] = add_in(phi[half], m, rhi);
        j += 4;
    }
    for h in 0..2 {
        store_half(&mut p.lo, h, plo[h]);
        store_half(&mut p.hi, h, phi[h]);
    }
}

/// A kept term's slope per lane: `[l², h²].nonneg_mul([dlo, dhi]).scale(3f)` (`l`, `h` its
/// range clamped at 0, `[dlo, dhi]` the slope of its quadric) narrowed to
/// `3|f| cube_slope_bound_root(l, h, w, root_k)` by `narrow_symmetric`.
#[inline(always)]
pub(super) fn cube_slope(
    [l, h]: [__m256d; 2],
    [dlo, dhi]: [__m256d; 2],
    f: __m256d,
    w: __m256d,
    root_k: __m256d,
) -> (__m256d, __m256d) {
    // SAFETY: as `abs`.
    let splat = |v: f64| unsafe { _mm256_set1_pd(v) };
    let (two, three) = (splat(2.0), splat(3.0));
    let zero = splat(0.0);
    let (ll, hh) = (mul(l, l), mul(h, h));
    // nonneg_mul: lo = (dlo < 0 ? hh : ll) * dlo, hi = (dhi > 0 ? hh : ll) * dhi.
    let plo = mul(blend(lt(dlo, zero), ll, hh), dlo);
    let phi = mul(blend(gt(dhi, zero), ll, hh), dhi);
    // scale(3f).
    let (slo, shi) = scale(mul(three, f), plo, phi);
    // cube_slope_bound_root(l, h, w, root_k).
    // SAFETY: as `abs`.
    let (qq, root) = unsafe {
        let wm = _mm256_max_pd(w, h);
        let qq = _mm256_min_pd(_mm256_max_pd(mul(splat(0.8), wm), l), h);
        (qq, _mm256_sqrt_pd(max0(sub(wm, qq))))
    };
    let m = mul(mul(mul(mul(two, root_k), qq), qq), root);
    let m = add(mul(m, splat(1.0 + 1e-9)), splat(f64::MIN_POSITIVE));
    // narrow_symmetric(d, 3|f| m).
    let big = mul(mul(three, abs(f)), m);
    // SAFETY: as `abs`.
    let (nlo, nhi) = unsafe { (_mm256_max_pd(slo, negate(big)), _mm256_min_pd(shi, big)) };
    let ok = le(nlo, nhi);
    (blend(ok, slo, nlo), blend(ok, shi, nhi))
}

/// `ellipsoids::enclose_avx512` four terms at a time: `quadric_taylor`'s operations lane by
/// lane (its branch on the vertex a blend), in [`enclose_lanes`]'s loop.
#[target_feature(enable = "avx2")]
pub(super) fn enclose(
    cell: &Cell,
    active: &[u32],
    cols: &EllCols,
    out: &mut Vec<u32>,
    out_cols: &mut EllCols,
    kept: &mut Vec<(Interval, f64)>,
    p: &mut Partial,
) {
    let zero = _mm256_setzero_pd();
    let nan = _mm256_set1_pd(f64::NAN);
    let two = _mm256_set1_pd(2.0);
    let four = _mm256_set1_pd(4.0);
    let ([x, y, z], [hx, hy, hz]) = cell_lanes(cell);
    // `axis_range(a, g, h)`: the ends a h² ± |g| h, and the vertex -g²/(4a) where it lies
    // inside (|g| < 2|a| h, false for a = 0 as the scalar code's test).
    let axis = |a: __m256d, g: __m256d, h: __m256d| {
        let ga = abs(g);
        let lin = mul(ga, h);
        let sq = mul(mul(a, h), h);
        let (lo, hi) = (sub(sq, lin), add(sq, lin));
        let inside = lt(ga, mul(mul(two, abs(a)), h));
        let v = _mm256_div_pd(mul(negate(g), g), mul(four, a));
        let pos = gt(a, zero);
        (
            blend(and(inside, pos), lo, v),
            blend(andnot(pos, inside), hi, v),
        )
    };
    enclose_lanes(active, cols, out, out_cols, kept, p, |sp, s, j| {
        // SAFETY: entries j..j + 4 of the columns (`enclose_lanes`'s).
        let c: [__m256d; 10] = std::array::from_fn(|k| unsafe { col(sp, s, k, j) });
        let f = unsafe { col(sp, s, F, j) }; // SAFETY: as c
        let (f0, [gx, gy, gz]) = eval_grad(&c, [x, y, z]);
        let (rxl, rxh) = axis(c[0], gx, hx);
        let (ryl, ryh) = axis(c[1], gy, hy);
        let (rzl, rzh) = axis(c[2], gz, hz);
        let cross = add(
            add(mul(mul(abs(c[3]), hx), hy), mul(mul(abs(c[4]), hx), hz)),
            mul(mul(abs(c[5]), hy), hz),
        );
        let qlo = sub(add(add(add(f0, rxl), ryl), rzl), cross);
        let qhi = add(add(add(add(f0, rxh), ryh), rzh), cross);
        // clamped_cube_times(f).
        let (l, u) = (max0(qlo), max0(qhi));
        let (elo, ehi) = scale(f, mul(mul(l, l), l), mul(mul(u, u), u));
        ([qlo, qhi, nan], [elo, ehi])
    })
}

/// `ellipsoids::slope_avx512` four terms at a time.
#[target_feature(enable = "avx2")]
pub(super) fn slope(cell: &Cell, cols: &EllCols, kept: &[(Interval, f64)], p: &mut Partial) {
    slope_lanes(cols, kept, p, |sp, s, j, ranges, m| {
        // SAFETY: entries j.. of `kept` in the list's lanes, j..j + 4 of the columns
        // (`slope_lanes`'s).
        unsafe {
            let (qlo, qhi) = ranges.get(j, m);
            slope4(cell, sp, s, j, max0(qlo), max0(qhi))
        }
    })
}

/// The slopes of four kept terms (`ellipsoids::slope8`'s operations lane by lane): entries
/// `j..j + 4` of the columns at `sp` (stride `s`), `l` and `h` their ranges clamped at 0.
///
/// # Safety
/// Entries `j..j + 4` of every column lie within the columns.
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn slope4(
    cell: &Cell,
    sp: *const f64,
    s: usize,
    j: usize,
    l: __m256d,
    h: __m256d,
) -> (__m256d, __m256d) {
    let ([x, y, z], [hx, hy, hz]) = cell_lanes(cell);
    let two = _mm256_set1_pd(2.0);
    // SAFETY: in the columns (the caller's).
    let column = |k: usize| unsafe { col(sp, s, k, j) };
    let (c2, c4, c5, c8, f) = (column(2), column(4), column(5), column(8), column(F));
    // quadric_slope_minus_z.
    let gz = add(add(add(mul(mul(two, c2), z), mul(c4, x)), mul(c5, y)), c8);
    let rz = add(
        add(mul(abs(c4), hx), mul(abs(c5), hy)),
        mul(mul(two, abs(c2)), hz),
    );
    let d = [negate(add(gz, rz)), negate(sub(gz, rz))];
    // The line maximum top - lateral_k (nx² + ny²).
    let nx = max0(sub(abs(sub(x, column(MX))), hx));
    let ny = max0(sub(abs(sub(y, column(MX + 1))), hy));
    let w = sub(column(TOP), mul(column(LAT), add(mul(nx, nx), mul(ny, ny))));
    cube_slope([l, h], d, f, w, column(ROOT_KZ))
}

/// `ellforms::combine_avx512` four terms at a time (the two cases of `combine_term` as
/// blends).
#[target_feature(enable = "avx2")]
pub(super) fn combine(
    cell: &Cell,
    d2: f64,
    cols: &EllCols,
    kept: &[(Interval, f64)],
    p: &mut [[f64; 8]; 6],
) {
    let n_in = kept.len();
    let s = cols.stride;
    // The memory: as `slope`'s.
    assert!(cols.n == n_in && s >= n_in && cols.data.len() >= COLS * s);
    let sp = cols.data.as_ptr();
    let Some(ranges) = Ranges4::new(kept) else {
        return;
    };
    let zero = _mm256_setzero_pd();
    let (center, _) = cell_lanes(cell);
    let d2 = _mm256_set1_pd(d2);
    let three = _mm256_set1_pd(3.0);
    let mut acc = [[zero; 2]; 6];
    let mut j = 0usize;
    while j < n_in {
        let half = (j / 4) % 2;
        let tl = tail(n_in - j);
        // SAFETY: entries j.. of `kept`, masked to its length (above).
        let (lo, hi) = unsafe { ranges.get(j, tl) };
        // SAFETY: in the columns (above).
        let c: [__m256d; 10] = std::array::from_fn(|k| unsafe { col(sp, s, k, j) });
        let (f, max_k) = unsafe { (col(sp, s, F, j), col(sp, s, MAX_K, j)) }; // SAFETY: as c
                                                                              // range.lo <= 0: the clamped cube alone.
        let (l, u) = (max0(lo), max0(hi));
        let (alo, ahi) = scale(f, mul(mul(l, l), l), mul(mul(u, u), u));
        let (q0, [gx, gy, gz]) = eval_grad(&c, center);
        let (ul, uh) = (sub(lo, q0), sub(hi, q0));
        let k3 = mul(mul(three, q0), q0);
        let um = _mm256_max_pd(abs(ul), abs(uh));
        let rlo = add(mul(mul(negate(k3), max_k), d2), mul(mul(ul, ul), ul));
        let rhi = add(mul(mul(three, q0), mul(um, um)), mul(mul(uh, uh), uh));
        let (blo, bhi) = scale(f, rlo, rhi);
        let m = mul(f, k3);
        let apart = le(lo, zero);
        let whole = andnot(apart, tl);
        let t = [
            mul(mul(mul(f, q0), q0), q0),
            mul(m, gx),
            mul(m, gy),
            mul(m, gz),
        ];
        for k in 0..4 {
            acc[k][half] = add_in(acc[k][half], tl, and(whole, t[k]));
        }
        acc[4][half] = add_in(acc[4][half], tl, blend(apart, blo, alo));
        acc[5][half] = add_in(acc[5][half], tl, blend(apart, bhi, ahi));
        j += 4;
    }
    for (pk, ak) in p.iter_mut().zip(&acc) {
        for (h, &v) in ak.iter().enumerate() {
            store_half(pk, h, v);
        }
    }
}

/// `ellforms::combine_slope_avx512` four terms at a time (the two cases of
/// `combine_slope_term` and the selects of its intervals as blends).
#[target_feature(enable = "avx2")]
pub(super) fn combine_slope(
    cell: &Cell,
    d2: f64,
    cols: &EllCols,
    kept: &[(Interval, f64)],
    p: &mut [[f64; 8]; 6],
) {
    let n_in = kept.len();
    let s = cols.stride;
    // The memory: as `slope`'s.
    assert!(cols.n == n_in && s >= n_in && cols.data.len() >= COLS * s);
    let sp = cols.data.as_ptr();
    let Some(ranges) = Ranges4::new(kept) else {
        return;
    };
    let zero = _mm256_setzero_pd();
    let (center, [hx, hy, hz]) = cell_lanes(cell);
    let d2 = _mm256_set1_pd(d2);
    let two = _mm256_set1_pd(2.0);
    let minus_two = _mm256_set1_pd(-2.0);
    let three = _mm256_set1_pd(3.0);
    let mut acc = [[zero; 2]; 6];
    let mut j = 0usize;
    while j < n_in {
        let half = (j / 4) % 2;
        let tl = tail(n_in - j);
        // SAFETY: entries j.. of `kept`, masked to its length (above).
        let (lo, hi) = unsafe { ranges.get(j, tl) };
        // The terms whose support ends inside the cell: their narrowed slopes.
        // SAFETY: entries j..j + 4 of the columns (above).
        let (alo, ahi) = unsafe { slope4(cell, sp, s, j, zero, hi) };
        // SAFETY: in the columns (above).
        let c: [__m256d; 10] = std::array::from_fn(|k| unsafe { col(sp, s, k, j) });
        let (f, max_k) = unsafe { (col(sp, s, F, j), col(sp, s, MAX_K, j)) }; // SAFETY: as c
        let (q0, [gx, gy, gz]) = eval_grad(&c, center);
        let s0 = negate(gz);
        let sigma = [negate(c[4]), negate(c[5]), mul(minus_two, c[2])];
        let lin = add(
            add(mul(abs(sigma[0]), hx), mul(abs(sigma[1]), hy)),
            mul(abs(sigma[2]), hz),
        );
        let (ul, uh) = (sub(lo, q0), sub(hi, q0));
        let um = _mm256_max_pd(abs(ul), abs(uh));
        let un = _mm256_min_pd(abs(ul), abs(uh));
        let straddle = and(le(ul, zero), ge(uh, zero));
        let u2lo = andnot(straddle, mul(un, un));
        let u2hi = mul(um, um);
        let t1 = mul(mul(mul(minus_two, q0), s0), max_k);
        let (tlo, thi) = (
            mul(_mm256_min_pd(t1, zero), d2),
            mul(_mm256_max_pd(t1, zero), d2),
        );
        let w = mul(mul(mul(two, q0), um), lin);
        let wl = mul(mul(mul(minus_two, q0), um), lin);
        // u2.nonneg_mul([s0 - lin, s0 + lin]).
        let (vlo, vhi) = (sub(s0, lin), add(s0, lin));
        let mlo = mul(blend(lt(vlo, zero), u2lo, u2hi), vlo);
        let mhi = mul(blend(gt(vhi, zero), u2lo, u2hi), vhi);
        let rlo = add(add(tlo, wl), mlo);
        let rhi = add(add(thi, w), mhi);
        let c3 = mul(three, f);
        let (blo, bhi) = scale(c3, rlo, rhi);
        let a = mul(mul(c3, q0), q0);
        let b = mul(mul(mul(c3, two), q0), s0);
        let whole = and(tl, gt(lo, zero));
        let t = [
            mul(mul(mul(c3, q0), q0), s0),
            add(mul(a, sigma[0]), mul(b, gx)),
            add(mul(a, sigma[1]), mul(b, gy)),
            add(mul(a, sigma[2]), mul(b, gz)),
        ];
        for k in 0..4 {
            acc[k][half] = add_in(acc[k][half], tl, and(whole, t[k]));
        }
        acc[4][half] = add_in(acc[4][half], tl, blend(whole, alo, blo));
        acc[5][half] = add_in(acc[5][half], tl, blend(whole, ahi, bhi));
        j += 4;
    }
    for (pk, ak) in p.iter_mut().zip(&acc) {
        for (h, &v) in ak.iter().enumerate() {
            store_half(pk, h, v);
        }
    }
}
