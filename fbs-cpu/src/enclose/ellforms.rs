//! The combined first-order Taylor forms of small cells' ellipsoidal perturbations that are
//! not sphere-shaped, eight at a time: [`combine_cell`] for the value and [`combine_slope`]
//! for the slope along the orthographic rays, from the columns of [`super::ellipsoids`] with
//! AVX-512 or AVX2 ([`super::ellavx2`]) and term by term from the scene elsewhere (the same
//! bits).

use fbs_core::bound::{Cell, CellSlopeSum, CellSum, Interval};
use fbs_core::FlatScene;
use std::ops::Add;

#[cfg(target_arch = "x86_64")]
use super::ellipsoids::slope8;
use super::ellipsoids::{EllCols, F, MAX_K, MIN_COLUMN_TERMS};
use super::width::ColWidth;

/// [`super::combine_cell`] for the terms kept by [`enclose`] (`active`, `kept`; their columns
/// `cols` with AVX-512 or AVX2): the first-order Taylor form of the base and the terms
/// ([`CellSum::add_quadric`]'s parts, term by term the same operations) summed before it is
/// bounded, the terms in eight partial sums by position (the same bits at every
/// width), intersected with `e`.
#[allow(clippy::too_many_arguments)]
pub(crate) fn combine_cell(
    width: ColWidth,
    scene: &FlatScene,
    cell: &Cell,
    active: &[u32],
    cols: &EllCols,
    kept: &[(Interval, f64)],
    e: &mut Interval,
) {
    assert_eq!(active.len(), kept.len(), "combine_cell: one list");
    let h = cell.half;
    let d2 = h[0] * h[0] + h[1] * h[1] + h[2] * h[2];
    let mut p = [[0.0; 8]; 6];
    #[cfg(target_arch = "x86_64")]
    if width.columns() && kept.len() >= MIN_COLUMN_TERMS {
        assert_eq!(cols.n, kept.len(), "combine_cell: columns of the list");
        match width {
            // SAFETY: an `Avx512` is made only where the CPU has the features (`Avx512::detect`).
            ColWidth::Avx512(_) => unsafe { combine_avx512(cell, d2, cols, kept, &mut p) },
            // SAFETY: an `Avx2` is made only where the CPU has AVX2 (`Avx2::detect`).
            ColWidth::Avx2(_) => unsafe { super::ellavx2::combine(cell, d2, cols, kept, &mut p) },
            ColWidth::Portable => unreachable!("the portable form reads no columns"),
        }
    } else {
        combine_portable(scene, cell, d2, active, kept, &mut p);
    }
    #[cfg(not(target_arch = "x86_64"))]
    combine_portable(scene, cell, d2, active, kept, &mut p);
    let _ = (width, cols);
    let total = |k: usize| {
        let p = &p[k];
        ((p[0] + p[1]) + (p[2] + p[3])) + ((p[4] + p[5]) + (p[6] + p[7]))
    };
    let mut sum = CellSum::new(cell);
    sum.add_parts(
        total(0),
        [total(1), total(2), total(3)],
        Interval::new(total(4), total(5)),
    );
    super::tighten(e, sum.finish(&scene.objects[0].base, cell));
}

/// One term's parts of the first-order form ([`CellSum::add_quadric`]'s): value and gradient
/// at the centre times `3 f Q²`-type factors, and the rest, for Q = `q` with range `range`
/// (`range.hi > 0`) over the cell of squared half-diagonal `d2`.
#[inline(always)]
fn combine_term(
    q: &fbs_core::Quadric,
    max_k: f64,
    f: f64,
    range: Interval,
    cell: &Cell,
    d2: f64,
) -> [f64; 6] {
    if range.lo <= 0.0 {
        let r = range.clamped_cube_times(f);
        return [0.0, 0.0, 0.0, 0.0, r.lo, r.hi];
    }
    let q0 = q.eval(cell.center);
    let g = q.grad(cell.center);
    let (ul, uh) = (range.lo - q0, range.hi - q0);
    let k3 = 3.0 * q0 * q0;
    let um = ul.abs().max(uh.abs());
    let r = Interval::new(
        -k3 * max_k * d2 + ul * ul * ul,
        3.0 * q0 * (um * um) + uh * uh * uh,
    )
    .scale(f);
    let m = f * k3;
    [f * q0 * q0 * q0, m * g[0], m * g[1], m * g[2], r.lo, r.hi]
}

fn combine_portable(
    scene: &FlatScene,
    cell: &Cell,
    d2: f64,
    active: &[u32],
    kept: &[(Interval, f64)],
    p: &mut [[f64; 8]; 6],
) {
    for (j, (&i, &(q, _))) in active.iter().zip(kept).enumerate() {
        let pt = &scene.perts[i as usize];
        let e = pt.ell.as_ref().expect("an ellipsoidal list");
        let t = combine_term(&pt.q, e.max_k, pt.f, q, cell, d2);
        for k in 0..6 {
            p[k][j % 8] += t[k];
        }
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512vl,avx512dq")]
/// [`combine_portable`] eight terms at a time (the same operations lane by lane; the two
/// cases of [`combine_term`] as blends).
fn combine_avx512(
    cell: &Cell,
    d2: f64,
    cols: &EllCols,
    kept: &[(Interval, f64)],
    p: &mut [[f64; 8]; 6],
) {
    use std::arch::x86_64::*;
    let n_in = kept.len();
    let s = cols.stride;
    let sp = cols.data.as_ptr();
    // kept's ranges, gathered (masked to its length); the loads read 8 entries of one column
    // within its stride (a multiple of 8, at least kept's length).
    let Some(ranges) = super::kept::Ranges8::new(kept) else {
        return;
    };
    let zero = _mm512_setzero_pd();
    let abs_mask = _mm512_set1_epi64(i64::MAX);
    let sign = _mm512_set1_epi64(i64::MIN);
    let abs = |v: __m512d| _mm512_castsi512_pd(_mm512_and_si512(_mm512_castpd_si512(v), abs_mask));
    let negate = |v: __m512d| _mm512_castsi512_pd(_mm512_xor_si512(_mm512_castpd_si512(v), sign));
    let [x, y, z] = cell.center.to_array().map(|v| _mm512_set1_pd(v));
    let d2 = _mm512_set1_pd(d2);
    let two = _mm512_set1_pd(2.0);
    let three = _mm512_set1_pd(3.0);
    let mul = |a, b| _mm512_mul_pd(a, b);
    let add = |a, b| _mm512_add_pd(a, b);
    let sub = |a, b| _mm512_sub_pd(a, b);
    let mut acc = [zero; 6];
    let mut j = 0usize;
    while j < n_in {
        let left = n_in - j;
        let tail: __mmask8 = if left >= 8 { 0xff } else { (1u8 << left) - 1 };
        // SAFETY: entries j.. of `kept`, masked to its length (above).
        let (lo, hi) = unsafe { ranges.get(j, tail) };
        // SAFETY: in the column (above).
        let c: [__m512d; 10] =
            std::array::from_fn(|k| unsafe { _mm512_loadu_pd(sp.add(k * s + j)) });
        // SAFETY: in the columns (above).
        let (f, max_k) = unsafe {
            (
                _mm512_loadu_pd(sp.add(F * s + j)),
                _mm512_loadu_pd(sp.add(MAX_K * s + j)),
            )
        };
        let fneg = _mm512_cmp_pd_mask::<_CMP_LT_OQ>(f, zero);
        let scale = |a: __m512d, b: __m512d| {
            let (u, v) = (mul(f, a), mul(f, b));
            (
                _mm512_mask_blend_pd(fneg, u, v),
                _mm512_mask_blend_pd(fneg, v, u),
            )
        };
        // range.lo <= 0: the clamped cube alone.
        let l = _mm512_max_pd(lo, zero);
        let u = _mm512_max_pd(hi, zero);
        let (alo, ahi) = scale(mul(mul(l, l), l), mul(mul(u, u), u));
        // Quadric::eval and Quadric::grad at the centre.
        let q0 = add(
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
        let (ul, uh) = (sub(lo, q0), sub(hi, q0));
        let k3 = mul(mul(three, q0), q0);
        let um = _mm512_max_pd(abs(ul), abs(uh));
        let rlo = add(mul(mul(negate(k3), max_k), d2), mul(mul(ul, ul), ul));
        let rhi = add(mul(mul(three, q0), mul(um, um)), mul(mul(uh, uh), uh));
        let (blo, bhi) = scale(rlo, rhi);
        let m = mul(f, k3);
        let apart = _mm512_cmp_pd_mask::<_CMP_LE_OQ>(lo, zero);
        let whole = tail & !apart;
        let t = [
            mul(mul(mul(f, q0), q0), q0),
            mul(m, gx),
            mul(m, gy),
            mul(m, gz),
        ];
        for k in 0..4 {
            acc[k] = _mm512_mask_add_pd(acc[k], tail, acc[k], _mm512_maskz_mov_pd(whole, t[k]));
        }
        acc[4] = _mm512_mask_add_pd(acc[4], tail, acc[4], _mm512_mask_blend_pd(apart, blo, alo));
        acc[5] = _mm512_mask_add_pd(acc[5], tail, acc[5], _mm512_mask_blend_pd(apart, bhi, ahi));
        j += 8;
    }
    for k in 0..6 {
        // SAFETY: eight f64 into an array of eight.
        unsafe { _mm512_storeu_pd(p[k].as_mut_ptr(), acc[k]) };
    }
}

/// [`super::combine_slope`] for the terms kept by [`enclose`] (`active`, `kept`; their
/// columns `cols` with AVX-512 or AVX2): the first-order Taylor form of the base's and the terms'
/// slopes along -z ([`CellSlopeSum::add_quadric`]'s parts for a term positive over the cell,
/// its own narrowed slope for one whose support ends inside it, term by term the same
/// operations) summed before it is bounded, in eight partial sums by position (the same bits
/// at every width), intersected with `e`.
#[allow(clippy::too_many_arguments)]
pub(crate) fn combine_slope(
    width: ColWidth,
    scene: &FlatScene,
    cell: &Cell,
    active: &[u32],
    cols: &EllCols,
    kept: &[(Interval, f64)],
    e: &mut Interval,
) {
    assert_eq!(active.len(), kept.len(), "combine_slope: one list");
    let h = cell.half;
    let d2 = h[0] * h[0] + h[1] * h[1] + h[2] * h[2];
    let mut p = [[0.0; 8]; 6];
    #[cfg(target_arch = "x86_64")]
    if width.columns() && kept.len() >= MIN_COLUMN_TERMS {
        assert_eq!(cols.n, kept.len(), "combine_slope: columns of the list");
        match width {
            // SAFETY: an `Avx512` is made only where the CPU has the features (`Avx512::detect`).
            ColWidth::Avx512(_) => unsafe { combine_slope_avx512(cell, d2, cols, kept, &mut p) },
            // SAFETY: an `Avx2` is made only where the CPU has AVX2 (`Avx2::detect`).
            ColWidth::Avx2(_) => unsafe {
                super::ellavx2::combine_slope(cell, d2, cols, kept, &mut p)
            },
            ColWidth::Portable => unreachable!("the portable form reads no columns"),
        }
    } else {
        combine_slope_portable(scene, cell, d2, active, kept, &mut p);
    }
    #[cfg(not(target_arch = "x86_64"))]
    combine_slope_portable(scene, cell, d2, active, kept, &mut p);
    let _ = (width, cols);
    let total = |k: usize| {
        let p = &p[k];
        ((p[0] + p[1]) + (p[2] + p[3])) + ((p[4] + p[5]) + (p[6] + p[7]))
    };
    let mut sum = CellSlopeSum::new(cell);
    sum.add_parts(
        total(0),
        [total(1), total(2), total(3)],
        Interval::new(total(4), total(5)),
    );
    super::tighten(e, sum.finish(&scene.objects[0].base, cell));
}

/// One term's parts of the first-order form of the slopes ([`CellSlopeSum::add_quadric`]'s
/// where `range.lo > 0`, else the term's own narrowed slope as the rest), for the ellipsoid
/// `q` (`e`) with form factor `f` and range `range` (`range.hi > 0`) over the cell of squared
/// half-diagonal `d2`.
#[inline(always)]
fn combine_slope_term(
    q: &fbs_core::Quadric,
    e: &fbs_core::Ellipsoidal,
    f: f64,
    range: Interval,
    cell: &Cell,
    d2: f64,
) -> [f64; 6] {
    if range.lo <= 0.0 || range.lo.is_nan() {
        let d = super::ellipsoidal_cube_slope(q, e, f, 0.0, range.hi, cell);
        return [0.0, 0.0, 0.0, 0.0, d.lo, d.hi];
    }
    let c = &q.c;
    let q0 = q.eval(cell.center);
    let g = q.grad(cell.center);
    let s0 = -g[2];
    let sigma = [-c[4], -c[5], -2.0 * c[2]];
    let h = cell.half;
    let lin = sigma[0].abs() * h[0] + sigma[1].abs() * h[1] + sigma[2].abs() * h[2];
    let (ul, uh) = (range.lo - q0, range.hi - q0);
    let um = ul.abs().max(uh.abs());
    let un = ul.abs().min(uh.abs());
    let u2 = Interval::new(if ul <= 0.0 && uh >= 0.0 { 0.0 } else { un * un }, um * um);
    let t1 = -2.0 * q0 * s0 * e.max_k;
    let r = Interval::new(t1.min(0.0) * d2, t1.max(0.0) * d2)
        .add(Interval::new(-2.0 * q0 * um * lin, 2.0 * q0 * um * lin))
        .add(u2.nonneg_mul(Interval::new(s0 - lin, s0 + lin)))
        .scale(3.0 * f);
    let c3 = 3.0 * f;
    let (a, b) = (c3 * q0 * q0, c3 * 2.0 * q0 * s0);
    [
        c3 * q0 * q0 * s0,
        a * sigma[0] + b * g[0],
        a * sigma[1] + b * g[1],
        a * sigma[2] + b * g[2],
        r.lo,
        r.hi,
    ]
}

fn combine_slope_portable(
    scene: &FlatScene,
    cell: &Cell,
    d2: f64,
    active: &[u32],
    kept: &[(Interval, f64)],
    p: &mut [[f64; 8]; 6],
) {
    for (j, (&i, &(q, _))) in active.iter().zip(kept).enumerate() {
        let pt = &scene.perts[i as usize];
        let e = pt.ell.as_ref().expect("an ellipsoidal list");
        let t = combine_slope_term(&pt.q, e, pt.f, q, cell, d2);
        for k in 0..6 {
            p[k][j % 8] += t[k];
        }
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512vl,avx512dq")]
/// [`combine_slope_portable`] eight terms at a time (the same operations lane by lane; the
/// two cases of [`combine_slope_term`] and the selects of its intervals as blends).
fn combine_slope_avx512(
    cell: &Cell,
    d2: f64,
    cols: &EllCols,
    kept: &[(Interval, f64)],
    p: &mut [[f64; 8]; 6],
) {
    use std::arch::x86_64::*;
    let n_in = kept.len();
    let s = cols.stride;
    let sp = cols.data.as_ptr();
    // kept's ranges, gathered (masked to its length); the loads read 8 entries of one column
    // within its stride (a multiple of 8, at least kept's length).
    let Some(ranges) = super::kept::Ranges8::new(kept) else {
        return;
    };
    let zero = _mm512_setzero_pd();
    let abs_mask = _mm512_set1_epi64(i64::MAX);
    let sign = _mm512_set1_epi64(i64::MIN);
    let abs = |v: __m512d| _mm512_castsi512_pd(_mm512_and_si512(_mm512_castpd_si512(v), abs_mask));
    let negate = |v: __m512d| _mm512_castsi512_pd(_mm512_xor_si512(_mm512_castpd_si512(v), sign));
    let [x, y, z] = cell.center.to_array().map(|v| _mm512_set1_pd(v));
    let [hx, hy, hz] = cell.half.to_array().map(|v| _mm512_set1_pd(v));
    let d2 = _mm512_set1_pd(d2);
    let two = _mm512_set1_pd(2.0);
    let three = _mm512_set1_pd(3.0);
    let mul = |a, b| _mm512_mul_pd(a, b);
    let add = |a, b| _mm512_add_pd(a, b);
    let sub = |a, b| _mm512_sub_pd(a, b);
    let mut acc = [zero; 6];
    let mut j = 0usize;
    while j < n_in {
        let left = n_in - j;
        let tail: __mmask8 = if left >= 8 { 0xff } else { (1u8 << left) - 1 };
        // SAFETY: entries j.. of `kept`, masked to its length (above).
        let (lo, hi) = unsafe { ranges.get(j, tail) };
        // The terms whose support ends inside the cell: their narrowed slopes.
        // SAFETY: entries j..j + 8 of the columns (above).
        let (alo, ahi) = unsafe { slope8(cell, sp, s, j, zero, hi) };
        // SAFETY: in the column (above).
        let c: [__m512d; 10] =
            std::array::from_fn(|k| unsafe { _mm512_loadu_pd(sp.add(k * s + j)) });
        // SAFETY: in the columns (above).
        let (f, max_k) = unsafe {
            (
                _mm512_loadu_pd(sp.add(F * s + j)),
                _mm512_loadu_pd(sp.add(MAX_K * s + j)),
            )
        };
        // Quadric::eval and Quadric::grad at the centre.
        let q0 = add(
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
        let s0 = negate(gz);
        let sigma = [negate(c[4]), negate(c[5]), mul(_mm512_set1_pd(-2.0), c[2])];
        let lin = add(
            add(mul(abs(sigma[0]), hx), mul(abs(sigma[1]), hy)),
            mul(abs(sigma[2]), hz),
        );
        let (ul, uh) = (sub(lo, q0), sub(hi, q0));
        let um = _mm512_max_pd(abs(ul), abs(uh));
        let un = _mm512_min_pd(abs(ul), abs(uh));
        let straddle =
            _mm512_cmp_pd_mask::<_CMP_LE_OQ>(ul, zero) & _mm512_cmp_pd_mask::<_CMP_GE_OQ>(uh, zero);
        let u2lo = _mm512_maskz_mov_pd(!straddle, mul(un, un));
        let u2hi = mul(um, um);
        let t1 = mul(mul(mul(_mm512_set1_pd(-2.0), q0), s0), max_k);
        let (tlo, thi) = (
            mul(_mm512_min_pd(t1, zero), d2),
            mul(_mm512_max_pd(t1, zero), d2),
        );
        let w = mul(mul(mul(two, q0), um), lin);
        let wl = mul(mul(mul(_mm512_set1_pd(-2.0), q0), um), lin);
        // u2.nonneg_mul([s0 - lin, s0 + lin]).
        let (vlo, vhi) = (sub(s0, lin), add(s0, lin));
        let lo_neg = _mm512_cmp_pd_mask::<_CMP_LT_OQ>(vlo, zero);
        let hi_pos = _mm512_cmp_pd_mask::<_CMP_GT_OQ>(vhi, zero);
        let mlo = mul(_mm512_mask_blend_pd(lo_neg, u2lo, u2hi), vlo);
        let mhi = mul(_mm512_mask_blend_pd(hi_pos, u2lo, u2hi), vhi);
        let rlo = add(add(tlo, wl), mlo);
        let rhi = add(add(thi, w), mhi);
        let c3 = mul(three, f);
        let neg = _mm512_cmp_pd_mask::<_CMP_LT_OQ>(c3, zero);
        let (u, v) = (mul(c3, rlo), mul(c3, rhi));
        let (blo, bhi) = (
            _mm512_mask_blend_pd(neg, u, v),
            _mm512_mask_blend_pd(neg, v, u),
        );
        let a = mul(mul(c3, q0), q0);
        let b = mul(mul(mul(c3, two), q0), s0);
        let whole = tail & _mm512_cmp_pd_mask::<_CMP_GT_OQ>(lo, zero);
        let t = [
            mul(mul(mul(c3, q0), q0), s0),
            add(mul(a, sigma[0]), mul(b, gx)),
            add(mul(a, sigma[1]), mul(b, gy)),
            add(mul(a, sigma[2]), mul(b, gz)),
        ];
        for k in 0..4 {
            acc[k] = _mm512_mask_add_pd(acc[k], tail, acc[k], _mm512_maskz_mov_pd(whole, t[k]));
        }
        acc[4] = _mm512_mask_add_pd(acc[4], tail, acc[4], _mm512_mask_blend_pd(whole, alo, blo));
        acc[5] = _mm512_mask_add_pd(acc[5], tail, acc[5], _mm512_mask_blend_pd(whole, ahi, bhi));
        j += 8;
    }
    for k in 0..6 {
        // SAFETY: eight f64 into an array of eight.
        unsafe { _mm512_storeu_pd(p[k].as_mut_ptr(), acc[k]) };
    }
}
