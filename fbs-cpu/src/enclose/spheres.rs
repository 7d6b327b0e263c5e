//! The cells' enclosures of sphere-shaped perturbations, eight at a time.
//!
//! In a tile of a one-object scene whose active perturbations are all sphere-shaped (the
//! Taylor method; `paper-N` and `bumps-N`), and under the orthographic camera in the cells
//! where the program of several objects reduces to one whose perturbations there are
//! (molecules, one object per chain), each cell's list is also kept as columns
//! ([`SphereCols`]: centre, curvature, top value and form factor per term, in the list's order),
//! and [`enclose`] computes the terms' exact ranges over the cell
//! ([`fbs_core::bound::isotropic_range_line_max_z`]'s operations), their cubes and the child
//! list from the columns, eight terms at a time with AVX-512 or four with AVX2
//! ([`super::sphavx2`]; the tile's [`ColWidth`], the widest the CPU runs within the packet
//! width): the kept terms' indices, columns and ranges compressed into the child's.
//! `fbs_core::bound::enclose_objects` adds the terms
//! one after the other, a chain of dependent additions; here term `j` goes into partial sum
//! `j % 8` and the eight are reduced in one fixed order ([`crate::partial::Partial`]'s), in
//! every form, so the enclosures are the same on every CPU (and differ from the sequential
//! sums by rounding only). [`slope_minus_z`] does the same for the kept terms' slopes along
//! the orthographic rays (`crate::enclose::slope_objects_kept`'s bound for them).

use fbs_core::bound::{Cell, Interval};
use fbs_core::FlatScene;

use super::cols::Cols;
use super::width::ColWidth;
use crate::partial::Partial;

/// Columns per term: m x, y, z, k, w, f, √k.
pub(super) const COLS: usize = 7;
pub(crate) const M: usize = 0;
pub(crate) const K: usize = 3;
pub(crate) const W: usize = 4;
pub(crate) const F: usize = 5;
pub(crate) const ROOT_K: usize = 6;

/// A cell list's sphere-shaped perturbations, column by column (the list's order).
pub(crate) type SphereCols = Cols<COLS>;

impl SphereCols {
    /// The number of terms.
    pub(crate) fn len(&self) -> usize {
        self.n
    }

    /// Column `k` ([`M`] + axis, [`K`], [`W`], [`F`], [`ROOT_K`]): the terms' values, then
    /// padding up to the stride (a multiple of 8).
    pub(crate) fn column(&self, k: usize) -> &[f64] {
        assert!(k < COLS);
        &self.data[k * self.stride..(k + 1) * self.stride]
    }

    /// The columns of `active` (every one sphere-shaped: the caller checked).
    pub(crate) fn load(&mut self, scene: &FlatScene, active: &[u32]) {
        self.fill(active.len(), |j| {
            let p = &scene.perts[active[j] as usize];
            let iso = p
                .iso
                .as_ref()
                .expect("SphereCols::load of a sphere-shaped list");
            [iso.m[0], iso.m[1], iso.m[2], iso.k, iso.w, p.f, iso.root_k]
        });
    }
}

/// The enclosure over `cell` of the sum of the terms `active` (columns `cols`), to be added
/// to the base's: the terms whose range over the cell is positive go to `out` (indices),
/// `out_cols` and `kept` (their range and largest value on the cell's lines along z), in
/// order; with the vector instructions of `width`.
#[allow(clippy::too_many_arguments)]
pub(crate) fn enclose(
    width: ColWidth,
    cell: &Cell,
    active: &[u32],
    cols: &SphereCols,
    out: &mut Vec<u32>,
    out_cols: &mut SphereCols,
    kept: &mut Vec<(Interval, f64)>,
) -> Interval {
    debug_assert_eq!(active.len(), cols.n);
    out.clear();
    kept.clear();
    out.reserve(active.len() + 8);
    kept.reserve(active.len());
    out_cols.reset(active.len());
    let mut p = Partial::default();
    match width {
        // SAFETY: an `Avx512` is made only where the CPU has the features (`Avx512::detect`).
        #[cfg(target_arch = "x86_64")]
        ColWidth::Avx512(_) => unsafe {
            enclose_avx512(cell, active, cols, out, out_cols, kept, &mut p)
        },
        // SAFETY: an `Avx2` is made only where the CPU has AVX2 (`Avx2::detect`).
        #[cfg(target_arch = "x86_64")]
        ColWidth::Avx2(_) => unsafe {
            super::sphavx2::enclose(cell, active, cols, out, out_cols, kept, &mut p)
        },
        _ => enclose_portable(cell, active, cols, out, out_cols, kept, &mut p),
    }
    p.total()
}

/// One term: its range over the cell, its largest value on the cell's lines along z (both as
/// [`fbs_core::bound::isotropic_range_line_max_z`]) and `f max(Q, 0)³`'s enclosure
/// ([`Interval::clamped_cube_times`]).
#[inline(always)]
fn term(cell: &Cell, m: [f64; 3], k: f64, w: f64, f: f64) -> (Interval, f64, Interval) {
    let mut near = [0.0; 3];
    let mut far = [0.0; 3];
    for i in 0..3 {
        let e = (cell.center[i] - m[i]).abs();
        let n = (e - cell.half[i]).max(0.0);
        let g = e + cell.half[i];
        near[i] = n * n;
        far[i] = g * g;
    }
    let lateral = near[0] + near[1];
    let q = Interval::new(
        w - k * (far[0] + far[1] + far[2]),
        w - k * (lateral + near[2]),
    );
    (q, w - k * lateral, q.clamped_cube_times(f))
}

fn enclose_portable(
    cell: &Cell,
    active: &[u32],
    cols: &SphereCols,
    out: &mut Vec<u32>,
    out_cols: &mut SphereCols,
    kept: &mut Vec<(Interval, f64)>,
    p: &mut Partial,
) {
    let (s, d) = (cols.stride, &cols.data);
    let os = out_cols.stride;
    for (j, &i) in active.iter().enumerate() {
        let c = |k: usize| d[k * s + j];
        let (q, wl, e) = term(cell, [c(M), c(M + 1), c(M + 2)], c(K), c(W), c(F));
        p.lo[j % 8] += e.lo;
        p.hi[j % 8] += e.hi;
        if q.hi > 0.0 {
            let n = out.len();
            for k in 0..COLS {
                out_cols.data[k * os + n] = d[k * s + j];
            }
            out.push(i);
            kept.push((q, wl));
        }
    }
    out_cols.n = out.len();
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512vl")]
/// [`enclose_portable`], eight terms at a time: the same operations lane by lane (so the same
/// values), the kept lanes compressed to the front of a register and stored whole at the
/// child's end (the lanes past it are overwritten next).
fn enclose_avx512(
    cell: &Cell,
    active: &[u32],
    cols: &SphereCols,
    out: &mut Vec<u32>,
    out_cols: &mut SphereCols,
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
    debug_assert!(s >= n_in && os >= n_in && s.is_multiple_of(8) && os.is_multiple_of(8));
    debug_assert!(out.capacity() >= n_in + 8 && kept.capacity() >= n_in);
    let sp = cols.data.as_ptr();
    let dp = out_cols.data.as_mut_ptr();
    let ip = active.as_ptr() as *const i32;
    let op = out.as_mut_ptr() as *mut i32;
    let kp = kept.as_mut_ptr();
    let zero = _mm512_setzero_pd();
    let abs_mask = _mm512_set1_epi64(i64::MAX);
    let mut c = [zero; 3];
    let mut h = [zero; 3];
    for i in 0..3 {
        c[i] = _mm512_set1_pd(cell.center[i]);
        h[i] = _mm512_set1_pd(cell.half[i]);
    }
    let mut plo = zero;
    let mut phi = zero;
    let mut n = 0usize;
    let mut j = 0usize;
    while j < n_in {
        let left = n_in - j;
        let tail: __mmask8 = if left >= 8 { 0xff } else { (1u8 << left) - 1 };
        let mut near = [zero; 3];
        let mut far = [zero; 3];
        for i in 0..3 {
            let m = unsafe { _mm512_loadu_pd(sp.add((M + i) * s + j)) }; // SAFETY: in the column (above)
            let d = _mm512_sub_pd(c[i], m);
            let e = _mm512_castsi512_pd(_mm512_and_si512(_mm512_castpd_si512(d), abs_mask));
            // max(x, 0) as f64::max: 0 where x is NaN (the second operand wins then).
            let nn = _mm512_max_pd(_mm512_sub_pd(e, h[i]), zero);
            let g = _mm512_add_pd(e, h[i]);
            near[i] = _mm512_mul_pd(nn, nn);
            far[i] = _mm512_mul_pd(g, g);
        }
        let k = unsafe { _mm512_loadu_pd(sp.add(K * s + j)) }; // SAFETY: in the column (above)
        let w = unsafe { _mm512_loadu_pd(sp.add(W * s + j)) }; // SAFETY: in the column (above)
        let f = unsafe { _mm512_loadu_pd(sp.add(F * s + j)) }; // SAFETY: in the column (above)
        let lateral = _mm512_add_pd(near[0], near[1]);
        let far_sum = _mm512_add_pd(_mm512_add_pd(far[0], far[1]), far[2]);
        let qlo = _mm512_sub_pd(w, _mm512_mul_pd(k, far_sum));
        let qhi = _mm512_sub_pd(w, _mm512_mul_pd(k, _mm512_add_pd(lateral, near[2])));
        let wl = _mm512_sub_pd(w, _mm512_mul_pd(k, lateral));
        let l = _mm512_max_pd(qlo, zero);
        let u = _mm512_max_pd(qhi, zero);
        let l3 = _mm512_mul_pd(_mm512_mul_pd(l, l), l);
        let u3 = _mm512_mul_pd(_mm512_mul_pd(u, u), u);
        let (a, b) = (_mm512_mul_pd(f, l3), _mm512_mul_pd(f, u3));
        let neg = _mm512_cmp_pd_mask::<_CMP_LT_OQ>(f, zero);
        let elo = _mm512_mask_blend_pd(neg, a, b);
        let ehi = _mm512_mask_blend_pd(neg, b, a);
        plo = _mm512_mask_add_pd(plo, tail, plo, elo);
        phi = _mm512_mask_add_pd(phi, tail, phi, ehi);
        let keep = _mm512_mask_cmp_pd_mask::<_CMP_GT_OQ>(tail, qhi, zero);
        if keep != 0 {
            for kk in 0..COLS {
                let v = unsafe { _mm512_loadu_pd(sp.add(kk * s + j)) }; // SAFETY: in the column (above)
                                                                        // SAFETY: within the column (above).
                unsafe { _mm512_storeu_pd(dp.add(kk * os + n), _mm512_maskz_compress_pd(keep, v)) };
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
            let mut wl8 = [0.0; 8];
            // SAFETY: eight f64 into arrays of eight.
            unsafe {
                _mm512_storeu_pd(lo8.as_mut_ptr(), _mm512_maskz_compress_pd(keep, qlo));
                _mm512_storeu_pd(hi8.as_mut_ptr(), _mm512_maskz_compress_pd(keep, qhi));
                _mm512_storeu_pd(wl8.as_mut_ptr(), _mm512_maskz_compress_pd(keep, wl));
            }
            let kn = keep.count_ones() as usize;
            for t in 0..kn {
                // SAFETY: n + t < n_in, within the room of `kept` (above).
                unsafe { kp.add(n + t).write((Interval::new(lo8[t], hi8[t]), wl8[t])) };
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
/// (`cols`, `kept`), to be added to the base's: per term `3 f max(Q, 0)² ∂Q/∂(-z)` enclosed
/// as `crate::enclose::slope_objects_kept` does it (the product form narrowed by the shape bound
/// [`fbs_core::bound::cube_slope_bound_root`]), the same operations; partial sums as
/// [`enclose`]'s.
pub(crate) fn slope_minus_z(
    width: ColWidth,
    cell: &Cell,
    cols: &SphereCols,
    kept: &[(Interval, f64)],
) -> Interval {
    assert_eq!(
        cols.n,
        kept.len(),
        "slope_minus_z: columns and ranges of one list"
    );
    let mut p = Partial::default();
    match width {
        // SAFETY: an `Avx512` is made only where the CPU has the features (`Avx512::detect`).
        #[cfg(target_arch = "x86_64")]
        ColWidth::Avx512(_) => unsafe { slope_avx512(cell, cols, kept, &mut p) },
        // SAFETY: an `Avx2` is made only where the CPU has AVX2 (`Avx2::detect`).
        #[cfg(target_arch = "x86_64")]
        ColWidth::Avx2(_) => unsafe { super::sphavx2::slope(cell, cols, kept, &mut p) },
        _ => slope_portable(cell, cols, kept, &mut p),
    }
    p.total()
}

fn slope_portable(cell: &Cell, cols: &SphereCols, kept: &[(Interval, f64)], p: &mut Partial) {
    for (j, &(q, w)) in kept.iter().enumerate() {
        let c = |k: usize| cols.data[k * cols.stride + j];
        let d = term_slope(cell, q, w, c(M + 2), c(K), c(F), c(ROOT_K));
        p.lo[j % 8] += d.lo;
        p.hi[j % 8] += d.hi;
    }
}

/// One kept term's slope (see [`slope_minus_z`]).
#[inline(always)]
fn term_slope(cell: &Cell, q: Interval, w: f64, mz: f64, k: f64, f: f64, root_k: f64) -> Interval {
    use fbs_core::bound::{cube_slope_bound_root, narrow_symmetric};
    let (l, h) = (q.lo.max(0.0), q.hi.max(0.0));
    let k2 = 2.0 * k;
    let e = cell.center[2] - mz;
    let dq = Interval::new(k2 * (e - cell.half[2]), k2 * (e + cell.half[2]));
    let d = Interval::new(l * l, h * h).nonneg_mul(dq).scale(3.0 * f);
    narrow_symmetric(d, 3.0 * f.abs() * cube_slope_bound_root(l, h, w, root_k))
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512vl,avx512dq")]
/// [`slope_minus_z`]'s loop eight terms at a time (the same operations lane by lane; the
/// selects of `nonneg_mul`, `scale` and `narrow_symmetric` as blends).
fn slope_avx512(cell: &Cell, cols: &SphereCols, kept: &[(Interval, f64)], p: &mut Partial) {
    use std::arch::x86_64::*;
    let n_in = kept.len();
    let s = cols.stride;
    let sp = cols.data.as_ptr();
    // The memory the unsafe blocks below touch: the gathers read entries j..j + 8 of `kept`,
    // masked to its length; the loads read 8 entries of one column within its stride (a
    // multiple of 8, at least its length, which is kept's).
    debug_assert!(cols.n == n_in && s >= n_in && s.is_multiple_of(8));
    let Some(ranges) = super::kept::Ranges8::new(kept) else {
        return;
    };
    let zero = _mm512_setzero_pd();
    let abs_mask = _mm512_set1_epi64(i64::MAX);
    let sign = _mm512_set1_epi64(i64::MIN);
    let cz = _mm512_set1_pd(cell.center[2]);
    let hz = _mm512_set1_pd(cell.half[2]);
    let two = _mm512_set1_pd(2.0);
    let three = _mm512_set1_pd(3.0);
    let pt8 = _mm512_set1_pd(0.8);
    let inflate = _mm512_set1_pd(1.0 + 1e-9);
    let tiny = _mm512_set1_pd(f64::MIN_POSITIVE);
    let mut plo = zero;
    let mut phi = zero;
    let mut j = 0usize;
    while j < n_in {
        let left = n_in - j;
        let tail: __mmask8 = if left >= 8 { 0xff } else { (1u8 << left) - 1 };
        // SAFETY: entries j.. of `kept`, masked to its length (above).
        let ((qlo, qhi), w) = unsafe { (ranges.get(j, tail), ranges.line_max(j, tail)) };
        let mz = unsafe { _mm512_loadu_pd(sp.add((M + 2) * s + j)) }; // SAFETY: in the column (above)
        let k = unsafe { _mm512_loadu_pd(sp.add(K * s + j)) }; // SAFETY: in the column (above)
        let f = unsafe { _mm512_loadu_pd(sp.add(F * s + j)) }; // SAFETY: in the column (above)
        let rk = unsafe { _mm512_loadu_pd(sp.add(ROOT_K * s + j)) }; // SAFETY: in the column (above)
        let l = _mm512_max_pd(qlo, zero);
        let h = _mm512_max_pd(qhi, zero);
        let k2 = _mm512_mul_pd(two, k);
        let e = _mm512_sub_pd(cz, mz);
        let dlo = _mm512_mul_pd(k2, _mm512_sub_pd(e, hz));
        let dhi = _mm512_mul_pd(k2, _mm512_add_pd(e, hz));
        let (ll, hh) = (_mm512_mul_pd(l, l), _mm512_mul_pd(h, h));
        // nonneg_mul: lo = (dlo < 0 ? hh : ll) * dlo, hi = (dhi > 0 ? hh : ll) * dhi.
        let lo_neg = _mm512_cmp_pd_mask::<_CMP_LT_OQ>(dlo, zero);
        let hi_pos = _mm512_cmp_pd_mask::<_CMP_GT_OQ>(dhi, zero);
        let plo_ = _mm512_mul_pd(_mm512_mask_blend_pd(lo_neg, ll, hh), dlo);
        let phi_ = _mm512_mul_pd(_mm512_mask_blend_pd(hi_pos, ll, hh), dhi);
        // scale(3f).
        let f3 = _mm512_mul_pd(three, f);
        let (a, b) = (_mm512_mul_pd(f3, plo_), _mm512_mul_pd(f3, phi_));
        let neg = _mm512_cmp_pd_mask::<_CMP_LT_OQ>(f3, zero);
        let slo = _mm512_mask_blend_pd(neg, a, b);
        let shi = _mm512_mask_blend_pd(neg, b, a);
        // cube_slope_bound_root(l, h, w, rk).
        let wm = _mm512_max_pd(w, h);
        let qq = _mm512_min_pd(_mm512_max_pd(_mm512_mul_pd(pt8, wm), l), h);
        let root = _mm512_sqrt_pd(_mm512_max_pd(_mm512_sub_pd(wm, qq), zero));
        let m = _mm512_mul_pd(
            _mm512_mul_pd(_mm512_mul_pd(_mm512_mul_pd(two, rk), qq), qq),
            root,
        );
        let m = _mm512_add_pd(_mm512_mul_pd(m, inflate), tiny);
        // narrow_symmetric(d, 3|f| m).
        let fa = _mm512_castsi512_pd(_mm512_and_si512(_mm512_castpd_si512(f), abs_mask));
        let big = _mm512_mul_pd(_mm512_mul_pd(three, fa), m);
        let nb = _mm512_castsi512_pd(_mm512_xor_si512(_mm512_castpd_si512(big), sign));
        let nlo = _mm512_max_pd(slo, nb);
        let nhi = _mm512_min_pd(shi, big);
        let ok = _mm512_cmp_pd_mask::<_CMP_LE_OQ>(nlo, nhi);
        let rlo = _mm512_mask_blend_pd(ok, slo, nlo);
        let rhi = _mm512_mask_blend_pd(ok, shi, nhi);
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

#[cfg(test)]
mod tests {
    use super::*;
    use fbs_core::bound::{isotropic_range_line_max_z, Cell};
    use fbs_core::builtin::SplitMix64;
    use fbs_core::glam::DVec3;

    /// Both paths keep exactly the terms whose exact range over the cell is positive, in
    /// order, with the ranges and line maxima of `isotropic_range_line_max_z` bit for bit,
    /// the kept terms' columns, and a sum within rounding of the sequential one; and the
    /// AVX2 and AVX-512 forms (where the CPU has them) give the same bits as the portable one. Cells of
    /// many sizes around the perturbations of `bumps-256` (overlapping bumps and dents), lists
    /// of every length up to 40 and the tile's whole list.
    #[test]
    fn enclose_is_the_exact_ranges_of_the_terms() {
        let widths =
            super::super::width::widths_for_test("enclose_is_the_exact_ranges_of_the_terms");
        let scene = FlatScene::lower(&fbs_core::builtin::by_name("bumps-256").unwrap()).unwrap();
        let mut g = SplitMix64(11);
        let all: Vec<u32> = (0..scene.perts.len() as u32).collect();
        for t in 0..400 {
            let n = if t % 10 == 0 { all.len() } else { t % 41 };
            let start = g.next_u64() as usize % (all.len() - n + 1);
            let active = &all[start..start + n];
            let p0 = scene.perts[active.first().copied().unwrap_or(0) as usize]
                .iso
                .unwrap();
            let h = 0.002 * (1 << (t % 9)) as f64;
            let center: [f64; 3] = std::array::from_fn(|i| p0.m[i] + g.range(-0.1, 0.1));
            let cell = Cell {
                center: DVec3::from_array(center),
                half: DVec3::new(h, h * g.range(0.5, 2.0), h * g.range(0.5, 4.0)),
            };
            let mut cols = SphereCols::default();
            cols.load(&scene, active);
            let mut want = (Vec::new(), Vec::new(), Interval::point(0.0));
            for &i in active {
                let p = &scene.perts[i as usize];
                let (q, wl) = isotropic_range_line_max_z(p.iso.as_ref().unwrap(), &cell);
                want.2 = want.2 + q.clamped_cube_times(p.f);
                if q.hi > 0.0 {
                    want.0.push(i);
                    want.1.push((q, wl));
                }
            }
            let mut runs = Vec::new();
            for &avx in &widths {
                let (mut out, mut oc, mut kept) = (Vec::new(), SphereCols::default(), Vec::new());
                let sum = enclose(avx, &cell, active, &cols, &mut out, &mut oc, &mut kept);
                assert_eq!(out, want.0, "case {t}");
                let bits = |k: &[(Interval, f64)]| {
                    k.iter()
                        .map(|(q, w)| [q.lo, q.hi, *w].map(f64::to_bits))
                        .collect::<Vec<_>>()
                };
                assert_eq!(bits(&kept), bits(&want.1), "case {t}");
                let mut again = SphereCols::default();
                again.load(&scene, &out);
                assert_eq!(oc.n, out.len());
                for k in 0..COLS {
                    let col = |c: &SphereCols| c.data[k * c.stride..k * c.stride + c.n].to_vec();
                    assert_eq!(col(&oc), col(&again), "case {t}, column {k}");
                }
                let tol = 1e-12 * (1.0 + want.2.lo.abs().max(want.2.hi.abs()));
                assert!((sum.lo - want.2.lo).abs() <= tol && (sum.hi - want.2.hi).abs() <= tol);
                runs.push((out, bits(&kept), sum.lo.to_bits(), sum.hi.to_bits()));
            }
            for (w, r) in widths.iter().zip(&runs) {
                assert_eq!(*r, runs[0], "case {t}: {w:?} and portable differ");
            }
        }
    }
}
