//! The cells' enclosures of ellipsoidal perturbations that are not sphere-shaped, eight at a
//! time: [`super::spheres`] for turned and stretched bumps.
//!
//! In a tile of a one-object scene whose active perturbations are all such ellipsoids (the
//! Taylor method), [`enclose`] computes the terms' Taylor enclosures over the cell
//! ([`fbs_core::bound::quadric_taylor`]'s operations, so the same ranges bit for bit), their
//! cubes and the child list. With AVX-512 or AVX2 (the tile's [`ColWidth`]) each cell's list
//! is also kept as columns ([`EllCols`]: the ten coefficients, the form factor, and the
//! centre's x and y, the top value, the lateral curvature and `√A_zz` of
//! [`fbs_core::Ellipsoidal`], per term in the list's order) and eight (AVX-512) or four (AVX2,
//! [`super::ellavx2`]) terms are taken at a time, the kept ones' indices, columns and ranges
//! compressed into the child's; elsewhere the terms are read from the scene one by one.
//! The terms' sums go into eight partial sums by position as [`super::spheres`]'s do (the
//! same bits on every CPU, within rounding of the sequential sums); [`slope_minus_z`] does the
//! same for the kept terms' slopes along the orthographic rays
//! (`crate::enclose::slope_objects_kept`'s bound for them, `ellipsoidal_cube_slope`).

use fbs_core::bound::{quadric_taylor, Cell, Interval};
use fbs_core::FlatScene;

use super::cols::Cols;
use super::width::ColWidth;
use crate::partial::Partial;

/// Columns per term: the coefficients c0..c9, f, m x, m y, top, lateral k, √A_zz, max k.
pub(super) const COLS: usize = 17;
pub(super) const F: usize = 10;
pub(super) const MX: usize = 11;
pub(super) const TOP: usize = 13;
pub(super) const LAT: usize = 14;
pub(super) const ROOT_KZ: usize = 15;
pub(super) const MAX_K: usize = 16;

/// The vector paths take lists of at least this many terms (whose columns exist: a list is
/// never longer than its parent's, so a list this long has its columns from the enclosure
/// that made it); shorter ones are taken term by term from the scene, the same bits without
/// the columns' upkeep, which costs more than it saves on a block of eight that is mostly
/// empty.
pub(crate) const MIN_COLUMN_TERMS: usize = 4;

/// A cell list's ellipsoidal perturbations, column by column (the list's order), for the
/// vector paths.
pub(crate) type EllCols = Cols<COLS>;

impl EllCols {
    /// The columns of `active` (every one an ellipsoid that is not sphere-shaped: the caller
    /// checked).
    pub(crate) fn load(&mut self, scene: &FlatScene, active: &[u32]) {
        self.fill(active.len(), |j| {
            let p = &scene.perts[active[j] as usize];
            let e = p
                .ell
                .as_ref()
                .filter(|_| p.iso.is_none())
                .expect("EllCols::load of an ellipsoidal list");
            let c = &p.q.c;
            [
                c[0],
                c[1],
                c[2],
                c[3],
                c[4],
                c[5],
                c[6],
                c[7],
                c[8],
                c[9],
                p.f,
                e.m[0],
                e.m[1],
                e.top,
                e.lateral_k,
                e.root_kz,
                e.max_k,
            ]
        });
    }
}

/// Whether [`EllCols`] takes the terms `active`: each an ellipsoid that is not sphere-shaped.
pub(crate) fn all_ellipsoidal(scene: &FlatScene, active: &[u32]) -> bool {
    active.iter().all(|&i| {
        let p = &scene.perts[i as usize];
        p.iso.is_none() && p.ell.is_some()
    })
}

/// The enclosure over `cell` of the sum of the terms `active` of `scene`, to be added to the
/// base's: the terms whose range over the cell is positive go to `out` (indices) and `kept`
/// (their range, and NaN where the sphere-shaped terms keep their line maximum, as
/// `enclose_objects_keep` keeps them), in order. With the vector instructions of `width`
/// (AVX-512 or AVX2) on lists of [`MIN_COLUMN_TERMS`] or more: the terms from their columns
/// `cols`, the kept ones' into `out_cols` (untouched otherwise).
#[allow(clippy::too_many_arguments)]
pub(crate) fn enclose(
    width: ColWidth,
    scene: &FlatScene,
    cell: &Cell,
    active: &[u32],
    cols: &EllCols,
    out: &mut Vec<u32>,
    out_cols: &mut EllCols,
    kept: &mut Vec<(Interval, f64)>,
) -> Interval {
    out.clear();
    kept.clear();
    out.reserve(active.len() + 8);
    kept.reserve(active.len());
    let mut p = Partial::default();
    #[cfg(target_arch = "x86_64")]
    if width.columns() && active.len() >= MIN_COLUMN_TERMS {
        debug_assert_eq!(active.len(), cols.n);
        out_cols.reset(active.len());
        match width {
            // SAFETY: an `Avx512` is made only where the CPU has the features (`Avx512::detect`).
            ColWidth::Avx512(_) => unsafe {
                enclose_avx512(cell, active, cols, out, out_cols, kept, &mut p)
            },
            // SAFETY: an `Avx2` is made only where the CPU has AVX2 (`Avx2::detect`).
            ColWidth::Avx2(_) => unsafe {
                super::ellavx2::enclose(cell, active, cols, out, out_cols, kept, &mut p)
            },
            ColWidth::Portable => unreachable!("the portable form reads no columns"),
        }
        return p.total();
    }
    let _ = (width, cols, out_cols);
    for (j, &i) in active.iter().enumerate() {
        let pt = &scene.perts[i as usize];
        let q = quadric_taylor(&pt.q, cell);
        let e = q.clamped_cube_times(pt.f);
        p.lo[j % 8] += e.lo;
        p.hi[j % 8] += e.hi;
        if q.hi > 0.0 {
            out.push(i);
            kept.push((q, f64::NAN));
        }
    }
    p.total()
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512vl")]
/// [`enclose`]'s loop eight terms at a time: [`quadric_taylor`]'s operations lane by lane (so
/// the same values; its branch on the vertex a blend), the kept lanes compressed to the front
/// of a register and stored whole at the child's end (the lanes past it are overwritten next).
fn enclose_avx512(
    cell: &Cell,
    active: &[u32],
    cols: &EllCols,
    out: &mut Vec<u32>,
    out_cols: &mut EllCols,
    kept: &mut Vec<(Interval, f64)>,
    p: &mut Partial,
) {
    use std::arch::x86_64::*;
    let n_in = active.len();
    let (s, os) = (cols.stride, out_cols.stride);
    // The memory the unsafe blocks below touch: cols and out_cols hold COLS * stride
    // initialised entries, each stride a multiple of 8 and at least n_in (the parent's may be
    // longer): the loads read 8 entries of one column within its stride, the stores write 8
    // entries of one column from n <= j, so up to j + 8 <= the child's stride; `out` has room
    // for n_in + 8 indices and `kept` for n_in entries (reserved by `enclose`), the index
    // load is masked to the list.
    debug_assert!(s >= n_in && os >= n_in && s % 8 == 0 && os % 8 == 0);
    debug_assert!(out.capacity() >= n_in + 8 && kept.capacity() >= n_in);
    let sp = cols.data.as_ptr();
    let dp = out_cols.data.as_mut_ptr();
    let ip = active.as_ptr() as *const i32;
    let op = out.as_mut_ptr() as *mut i32;
    let kp = kept.as_mut_ptr();
    let zero = _mm512_setzero_pd();
    let two = _mm512_set1_pd(2.0);
    let four = _mm512_set1_pd(4.0);
    let abs_mask = _mm512_set1_epi64(i64::MAX);
    let sign = _mm512_set1_epi64(i64::MIN);
    let abs = |v: __m512d| _mm512_castsi512_pd(_mm512_and_si512(_mm512_castpd_si512(v), abs_mask));
    let [x, y, z] = cell.center.to_array().map(|v| _mm512_set1_pd(v));
    let [hx, hy, hz] = cell.half.to_array().map(|v| _mm512_set1_pd(v));
    // `axis_range(a, g, h)`: the ends a h² ± |g| h, and the vertex -g²/(4a) where it lies
    // inside (|g| < 2|a| h, false for a = 0 as the scalar code's test).
    let axis = |a: __m512d, g: __m512d, h: __m512d| {
        let ga = abs(g);
        let lin = _mm512_mul_pd(ga, h);
        let sq = _mm512_mul_pd(_mm512_mul_pd(a, h), h);
        let (lo, hi) = (_mm512_sub_pd(sq, lin), _mm512_add_pd(sq, lin));
        let inside =
            _mm512_cmp_pd_mask::<_CMP_LT_OQ>(ga, _mm512_mul_pd(_mm512_mul_pd(two, abs(a)), h));
        let ng = _mm512_castsi512_pd(_mm512_xor_si512(_mm512_castpd_si512(g), sign));
        let v = _mm512_div_pd(_mm512_mul_pd(ng, g), _mm512_mul_pd(four, a));
        let pos = _mm512_cmp_pd_mask::<_CMP_GT_OQ>(a, zero);
        (
            _mm512_mask_blend_pd(inside & pos, lo, v),
            _mm512_mask_blend_pd(inside & !pos, hi, v),
        )
    };
    let mut plo = zero;
    let mut phi = zero;
    let mut n = 0usize;
    let mut j = 0usize;
    while j < n_in {
        let left = n_in - j;
        let tail: __mmask8 = if left >= 8 { 0xff } else { (1u8 << left) - 1 };
        // SAFETY: in the column (above).
        let c: [__m512d; 10] =
            std::array::from_fn(|k| unsafe { _mm512_loadu_pd(sp.add(k * s + j)) });
        let f = unsafe { _mm512_loadu_pd(sp.add(F * s + j)) }; // SAFETY: in the column (above)
        let mul = |a, b| _mm512_mul_pd(a, b);
        let add = |a, b| _mm512_add_pd(a, b);
        // Quadric::eval and Quadric::grad at the centre.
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
        let (rxl, rxh) = axis(c[0], gx, hx);
        let (ryl, ryh) = axis(c[1], gy, hy);
        let (rzl, rzh) = axis(c[2], gz, hz);
        let cross = add(
            add(mul(mul(abs(c[3]), hx), hy), mul(mul(abs(c[4]), hx), hz)),
            mul(mul(abs(c[5]), hy), hz),
        );
        let qlo = _mm512_sub_pd(add(add(add(f0, rxl), ryl), rzl), cross);
        let qhi = add(add(add(add(f0, rxh), ryh), rzh), cross);
        // clamped_cube_times(f).
        let l = _mm512_max_pd(qlo, zero);
        let u = _mm512_max_pd(qhi, zero);
        let l3 = mul(mul(l, l), l);
        let u3 = mul(mul(u, u), u);
        let (a, b) = (mul(f, l3), mul(f, u3));
        let neg = _mm512_cmp_pd_mask::<_CMP_LT_OQ>(f, zero);
        let elo = _mm512_mask_blend_pd(neg, a, b);
        let ehi = _mm512_mask_blend_pd(neg, b, a);
        plo = _mm512_mask_add_pd(plo, tail, plo, elo);
        phi = _mm512_mask_add_pd(phi, tail, phi, ehi);
        let keep = _mm512_mask_cmp_pd_mask::<_CMP_GT_OQ>(tail, qhi, zero);
        if keep != 0 {
            for kk in 0..COLS {
                // SAFETY: within the columns (above).
                unsafe {
                    let v = _mm512_loadu_pd(sp.add(kk * s + j));
                    _mm512_storeu_pd(dp.add(kk * os + n), _mm512_maskz_compress_pd(keep, v));
                }
            }
            // SAFETY: masked to the list (above).
            let idx = unsafe { _mm256_maskz_loadu_epi32(tail, ip.add(j)) };
            // SAFETY: within the room of `out` (above).
            unsafe {
                _mm256_storeu_si256(
                    op.add(n) as *mut __m256i,
                    _mm256_maskz_compress_epi32(keep, idx),
                )
            };
            let mut lo8 = [0.0; 8];
            let mut hi8 = [0.0; 8];
            // SAFETY: eight f64 into arrays of eight.
            unsafe {
                _mm512_storeu_pd(lo8.as_mut_ptr(), _mm512_maskz_compress_pd(keep, qlo));
                _mm512_storeu_pd(hi8.as_mut_ptr(), _mm512_maskz_compress_pd(keep, qhi));
            }
            let kn = keep.count_ones() as usize;
            for t in 0..kn {
                // SAFETY: n + t < n_in, within the room of `kept` (above).
                unsafe {
                    kp.add(n + t)
                        .write((Interval::new(lo8[t], hi8[t]), f64::NAN))
                };
            }
            n += kn;
        }
        j += 8;
    }
    // SAFETY: the first n entries of `out` and `kept` were written above (n <= n_in, within
    // the capacity reserved).
    unsafe {
        out.set_len(n);
        kept.set_len(n);
    }
    out_cols.n = n;
    // SAFETY: eight f64 into arrays of eight.
    unsafe {
        _mm512_storeu_pd(p.lo.as_mut_ptr(), plo);
        _mm512_storeu_pd(p.hi.as_mut_ptr(), phi);
    }
}

/// The slope along `(0, 0, -1)` over `cell` of the sum of the terms kept by [`enclose`]
/// (`active`, `kept`; their columns `cols` with AVX-512 or AVX2), to be added to the base's: per term `3 f max(Q, 0)² ∂Q/∂(-z)` enclosed
/// as `crate::enclose::slope_objects_kept` does it for an ellipsoid (the product form
/// narrowed by the shape bound [`fbs_core::bound::cube_slope_bound_root`] with the line
/// maximum `top - lateral_k · r²`), the same operations; partial sums as [`enclose`]'s.
pub(crate) fn slope_minus_z(
    width: ColWidth,
    scene: &FlatScene,
    cell: &Cell,
    active: &[u32],
    cols: &EllCols,
    kept: &[(Interval, f64)],
) -> Interval {
    assert_eq!(
        active.len(),
        kept.len(),
        "slope_minus_z: indices and ranges of one list"
    );
    let mut p = Partial::default();
    #[cfg(target_arch = "x86_64")]
    if width.columns() && kept.len() >= MIN_COLUMN_TERMS {
        assert_eq!(
            cols.n,
            kept.len(),
            "slope_minus_z: columns and ranges of one list"
        );
        match width {
            // SAFETY: an `Avx512` is made only where the CPU has the features (`Avx512::detect`).
            ColWidth::Avx512(_) => unsafe { slope_avx512(cell, cols, kept, &mut p) },
            // SAFETY: an `Avx2` is made only where the CPU has AVX2 (`Avx2::detect`).
            ColWidth::Avx2(_) => unsafe { super::ellavx2::slope(cell, cols, kept, &mut p) },
            ColWidth::Portable => unreachable!("the portable form reads no columns"),
        }
        return p.total();
    }
    let _ = (width, cols);
    for (j, (&i, &(q, _))) in active.iter().zip(kept).enumerate() {
        let pt = &scene.perts[i as usize];
        let e = pt.ell.as_ref().expect("an ellipsoidal list");
        let (l, h) = (q.lo.max(0.0), q.hi.max(0.0));
        let d = super::ellipsoidal_cube_slope(&pt.q, e, pt.f, l, h, cell);
        p.lo[j % 8] += d.lo;
        p.hi[j % 8] += d.hi;
    }
    p.total()
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512vl,avx512dq")]
/// [`slope_minus_z`]'s loop eight terms at a time (the same operations lane by lane; the
/// selects of `nonneg_mul`, `scale` and `narrow_symmetric` as blends).
fn slope_avx512(cell: &Cell, cols: &EllCols, kept: &[(Interval, f64)], p: &mut Partial) {
    use std::arch::x86_64::*;
    let n_in = kept.len();
    let s = cols.stride;
    let sp = cols.data.as_ptr();
    // The memory the unsafe blocks below touch: the gathers read two fields of entries
    // j..j + 8 of `kept`, masked to its length; the loads read 8 entries of one column within
    // its stride (a multiple of 8, at least its length, which is kept's).
    let Some(ranges) = super::kept::Ranges8::new(kept) else {
        return;
    };
    let zero = _mm512_setzero_pd();
    let mut plo = zero;
    let mut phi = zero;
    let mut j = 0usize;
    while j < n_in {
        let left = n_in - j;
        let tail: __mmask8 = if left >= 8 { 0xff } else { (1u8 << left) - 1 };
        // SAFETY: entries j.. of `kept`, masked to its length (above).
        let (qlo, qhi) = unsafe { ranges.get(j, tail) };
        let l = _mm512_max_pd(qlo, zero);
        let h = _mm512_max_pd(qhi, zero);
        // SAFETY: entries j..j + 8 of the columns (above).
        let (rlo, rhi) = unsafe { slope8(cell, sp, s, j, l, h) };
        plo = _mm512_mask_add_pd(plo, tail, plo, rlo);
        phi = _mm512_mask_add_pd(phi, tail, phi, rhi);
        j += 8;
    }
    // SAFETY: eight f64 into arrays of eight.
    unsafe {
        _mm512_storeu_pd(p.lo.as_mut_ptr(), plo);
        _mm512_storeu_pd(p.hi.as_mut_ptr(), phi);
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512vl,avx512dq")]
#[inline]
/// The slopes of eight kept terms ([`slope_minus_z`]'s per term, lane by lane): entries
/// `j..j + 8` of the columns at `sp` (stride `s`), `l` and `h` their ranges clamped at 0.
///
/// # Safety
/// Entries `j..j + 8` of every column lie within the columns.
pub(super) unsafe fn slope8(
    cell: &Cell,
    sp: *const f64,
    s: usize,
    j: usize,
    l: std::arch::x86_64::__m512d,
    h: std::arch::x86_64::__m512d,
) -> (std::arch::x86_64::__m512d, std::arch::x86_64::__m512d) {
    use std::arch::x86_64::*;
    let zero = _mm512_setzero_pd();
    let abs_mask = _mm512_set1_epi64(i64::MAX);
    let abs = |v: __m512d| _mm512_castsi512_pd(_mm512_and_si512(_mm512_castpd_si512(v), abs_mask));
    let [x, y, z] = cell.center.to_array().map(|v| _mm512_set1_pd(v));
    let [hx, hy, hz] = cell.half.to_array().map(|v| _mm512_set1_pd(v));
    let two = _mm512_set1_pd(2.0);
    let three = _mm512_set1_pd(3.0);
    let pt8 = _mm512_set1_pd(0.8);
    let inflate = _mm512_set1_pd(1.0 + 1e-9);
    let tiny = _mm512_set1_pd(f64::MIN_POSITIVE);
    let mul = |a, b| _mm512_mul_pd(a, b);
    let add = |a, b| _mm512_add_pd(a, b);
    let sub = |a, b| _mm512_sub_pd(a, b);
    // SAFETY: in the columns (the caller's).
    let col = |k: usize| unsafe { _mm512_loadu_pd(sp.add(k * s + j)) };
    let (c2, c4, c5, c8, f) = (col(2), col(4), col(5), col(8), col(F));
    // quadric_slope_minus_z.
    let gz = add(add(add(mul(mul(two, c2), z), mul(c4, x)), mul(c5, y)), c8);
    let rz = add(
        add(mul(abs(c4), hx), mul(abs(c5), hy)),
        mul(mul(two, abs(c2)), hz),
    );
    let sign = _mm512_set1_epi64(i64::MIN);
    let negate = |v: __m512d| _mm512_castsi512_pd(_mm512_xor_si512(_mm512_castpd_si512(v), sign));
    let dlo = negate(add(gz, rz));
    let dhi = negate(sub(gz, rz));
    let (ll, hh) = (mul(l, l), mul(h, h));
    // nonneg_mul: lo = (dlo < 0 ? hh : ll) * dlo, hi = (dhi > 0 ? hh : ll) * dhi.
    let lo_neg = _mm512_cmp_pd_mask::<_CMP_LT_OQ>(dlo, zero);
    let hi_pos = _mm512_cmp_pd_mask::<_CMP_GT_OQ>(dhi, zero);
    let plo_ = mul(_mm512_mask_blend_pd(lo_neg, ll, hh), dlo);
    let phi_ = mul(_mm512_mask_blend_pd(hi_pos, ll, hh), dhi);
    // scale(3f).
    let f3 = mul(three, f);
    let (a, b) = (mul(f3, plo_), mul(f3, phi_));
    let neg = _mm512_cmp_pd_mask::<_CMP_LT_OQ>(f3, zero);
    let slo = _mm512_mask_blend_pd(neg, a, b);
    let shi = _mm512_mask_blend_pd(neg, b, a);
    // The line maximum top - lateral_k (nx² + ny²).
    let nx = _mm512_max_pd(sub(abs(sub(x, col(MX))), hx), zero);
    let ny = _mm512_max_pd(sub(abs(sub(y, col(MX + 1))), hy), zero);
    let w = sub(col(TOP), mul(col(LAT), add(mul(nx, nx), mul(ny, ny))));
    // cube_slope_bound_root(l, h, w, √A_zz).
    let wm = _mm512_max_pd(w, h);
    let qq = _mm512_min_pd(_mm512_max_pd(mul(pt8, wm), l), h);
    let root = _mm512_sqrt_pd(_mm512_max_pd(sub(wm, qq), zero));
    let m = mul(mul(mul(mul(two, col(ROOT_KZ)), qq), qq), root);
    let m = add(mul(m, inflate), tiny);
    // narrow_symmetric(d, 3|f| m).
    let big = mul(mul(three, abs(f)), m);
    let nlo = _mm512_max_pd(slo, negate(big));
    let nhi = _mm512_min_pd(shi, big);
    let ok = _mm512_cmp_pd_mask::<_CMP_LE_OQ>(nlo, nhi);
    let rlo = _mm512_mask_blend_pd(ok, slo, nlo);
    let rhi = _mm512_mask_blend_pd(ok, shi, nhi);
    (rlo, rhi)
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::enclose::{enclose_objects_keep, slope_objects_kept};
    use fbs_core::bound::{quadric_slope_minus_z, Counters, QuadricBound, TaylorMethod};
    use fbs_core::builtin::SplitMix64;
    use fbs_core::glam::DVec3;
    use fbs_core::Quadric;

    /// `bumps-n` with each bump and dent a turned ellipsoid of radii 1.4 r, r and 0.7 r about
    /// its centre instead of the sphere of radius r (the heights kept), lowered.
    pub(crate) fn turned_bumps(n: usize) -> FlatScene {
        let mut scene = fbs_core::builtin::bumps(n);
        let mut g = SplitMix64(17);
        for p in &mut scene.objects[0].form.perturbations {
            let s = p.quadric.isotropic().expect("bumps are spheres");
            let r = (s.w / s.k).sqrt();
            let rot = DVec3::new(
                g.range(0.0, 360.0),
                g.range(0.0, 360.0),
                g.range(0.0, 360.0),
            );
            let aff = fbs_core::affine_from_srt(DVec3::ONE, rot, s.m);
            let q =
                Quadric::ellipsoid(DVec3::ZERO, DVec3::new(1.4 * r, r, 0.7 * r)).transformed(&aff);
            p.quadric = q.scaled(s.w / q.eval(s.m));
        }
        let flat = FlatScene::lower(&scene).unwrap();
        assert!(all_ellipsoidal(&flat, &(0..n as u32).collect::<Vec<_>>()));
        flat
    }

    /// The column path against the per-term one it replaces (`enclose_objects_keep`,
    /// `slope_objects_kept`) on the cells of turned overlapping bumps and dents: the same
    /// child lists, kept ranges and child columns bit for bit; value and slope enclosures
    /// the same bits with one term (the partial sums are then the term itself), within
    /// rounding of the sequential sums with many; AVX2 and AVX-512 (where the CPU has them)
    /// the same bits as portable. Cells of many sizes, lists of many lengths, with and without the
    /// combined form.
    #[test]
    fn ellipsoid_columns_enclose_as_the_terms() {
        let widths = super::super::width::widths_for_test("ellipsoid_columns_enclose_as_the_terms");
        let scene = turned_bumps(256);
        let base = &scene.objects[0].base;
        let mut g = SplitMix64(5);
        let all: Vec<u32> = (0..scene.perts.len() as u32).collect();
        let (mut objs, mut kept, mut slopes) = (Vec::new(), Vec::new(), Vec::new());
        let mut counters = Counters::default();
        let (mut kept_terms, mut narrowed, mut slopes_narrowed) = (0, 0, 0);
        for t in 0..800 {
            let n = [1, 1, 2, 3, 7, 8, 9, 17, 30, 256][t % 10];
            let start = g.next_u64() as usize % (all.len() - n + 1);
            let active = &all[start..start + n];
            let m = scene.perts[active[0] as usize].ell.unwrap().m;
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
                active,
                &mut want,
                &mut objs,
                &mut kept,
                &mut counters,
                combine,
            );
            let (want_e, want_kept) = (objs[0], kept.clone());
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
                combine,
            );
            let want_d = slopes[0];
            kept_terms += want.len();
            let mut cols = EllCols::default();
            cols.load(&scene, active);
            let mut again = EllCols::default();
            again.load(&scene, &want);
            let mut runs = Vec::new();
            for &avx in &widths {
                let (mut out, mut oc, mut k2) = (Vec::new(), EllCols::default(), Vec::new());
                let sum = enclose(
                    avx, &scene, &cell, active, &cols, &mut out, &mut oc, &mut k2,
                );
                let mut e = TaylorMethod::enclose(base, &cell) + sum;
                if combine && e.straddles_zero() {
                    let before = e;
                    crate::enclose::ellforms::combine_cell(
                        avx, &scene, &cell, &out, &oc, &k2, &mut e,
                    );
                    narrowed += (e != before) as usize;
                }
                assert_eq!(out, want, "case {t}");
                let bits = |k: &[(Interval, f64)]| {
                    k.iter()
                        .map(|(q, w)| [q.lo, q.hi, *w].map(f64::to_bits))
                        .collect::<Vec<_>>()
                };
                assert_eq!(bits(&k2), bits(&want_kept), "case {t}");
                if avx.columns() && n >= MIN_COLUMN_TERMS {
                    assert_eq!(oc.n, out.len());
                    for k in 0..COLS {
                        let col = |c: &EllCols| c.data[k * c.stride..k * c.stride + c.n].to_vec();
                        assert_eq!(col(&oc), col(&again), "case {t}, column {k}");
                    }
                }
                let mut d = quadric_slope_minus_z(base, &cell)
                    + slope_minus_z(avx, &scene, &cell, &out, &oc, &k2);
                if combine && d.straddles_zero() {
                    let before = d;
                    crate::enclose::ellforms::combine_slope(
                        avx, &scene, &cell, &out, &oc, &k2, &mut d,
                    );
                    slopes_narrowed += (d != before) as usize;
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
                        "case {t}: {e:?} {d:?} vs {want_e:?} {want_d:?}"
                    );
                }
                runs.push([e.lo, e.hi, d.lo, d.hi].map(f64::to_bits));
            }
            for (w, r) in widths.iter().zip(&runs).skip(1) {
                assert_eq!(runs[0], *r, "case {t}: {w:?} and portable differ");
            }
        }
        assert!(
            kept_terms > 1000,
            "the cells keep too few terms: {kept_terms}"
        );
        assert!(narrowed > 50, "the combined form narrowed {narrowed} cells");
        assert!(
            slopes_narrowed > 20,
            "the combined slope narrowed {slopes_narrowed} cells"
        );
    }
}
