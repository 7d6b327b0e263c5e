//! Four lanes in an AVX register (AVX2).
//!
//! **Safety.** Every `unsafe` block here calls a AVX2 intrinsic (in `from_lanes` and
//! `to_lanes` also reading or writing an array of eight through its own reference). A `V4`
//! exists only inside the packet kernels, which run in functions compiled for AVX2
//! (`#[target_feature]`) and are entered only through a `Simd` made for a CPU that has it
//! (`super::width::Simd::new`); these methods are `#[inline(always)]` into them. (Rust does not
//! let a safe trait method carry `#[target_feature]`, so this one rule is kept by hand, inside
//! this folder.)

use super::lanes::MAX_LANES;
use super::wide::{ops, Wide, RAY_RUNS};
use crate::shade::{SrgbTable, SRGB_BUCKET_SHIFT, SRGB_LOW_BITS};
use fbs_core::glam::DVec3;
use fbs_core::Ray;
use std::arch::x86_64::*;
use std::mem::MaybeUninit;
use std::ops::{Add, BitAnd, BitOr, Div, Mul, Not, Sub};

#[derive(Clone, Copy)]
pub struct V4(pub __m256d);
/// Lane masks (all bits set: true).
#[derive(Clone, Copy)]
pub struct M4(pub __m256d);

ops!(
    V4,
    _mm256_add_pd,
    _mm256_sub_pd,
    _mm256_mul_pd,
    _mm256_div_pd
);

impl BitAnd for M4 {
    type Output = M4;
    #[inline(always)]
    fn bitand(self, o: M4) -> M4 {
        M4(unsafe { _mm256_and_pd(self.0, o.0) })
    }
}
impl BitOr for M4 {
    type Output = M4;
    #[inline(always)]
    fn bitor(self, o: M4) -> M4 {
        M4(unsafe { _mm256_or_pd(self.0, o.0) })
    }
}
impl Not for M4 {
    type Output = M4;
    #[inline(always)]
    fn not(self) -> M4 {
        M4(unsafe { _mm256_xor_pd(self.0, _mm256_castsi256_pd(_mm256_set1_epi64x(-1))) })
    }
}

macro_rules! cmp {
    ($f:ident, $p:ident) => {
        #[inline(always)]
        fn $f(self, o: V4) -> M4 {
            M4(unsafe { _mm256_cmp_pd::<$p>(self.0, o.0) })
        }
    };
}

impl Wide for V4 {
    type M = M4;
    const N: usize = 4;
    #[inline(always)]
    fn splat(x: f64) -> V4 {
        V4(unsafe { _mm256_set1_pd(x) })
    }
    #[inline(always)]
    fn from_lanes(a: &[f64; MAX_LANES]) -> V4 {
        // Volatile: kept as element loads (plain ones would be merged into a vector load).
        let e = |k: usize| unsafe { std::ptr::read_volatile(&a[k]) };
        V4(unsafe { _mm256_setr_pd(e(0), e(1), e(2), e(3)) })
    }
    #[inline(always)]
    fn to_lanes(self) -> [f64; MAX_LANES] {
        let mut a = [0.0; MAX_LANES];
        unsafe { _mm256_storeu_pd(a.as_mut_ptr(), self.0) };
        a
    }
    #[inline(always)]
    fn load(s: &[f64]) -> V4 {
        let s = &s[..4];
        // The four values of `s` (its length checked just above).
        V4(unsafe { _mm256_loadu_pd(s.as_ptr()) })
    }
    #[inline(always)]
    fn sqrt(self) -> V4 {
        V4(unsafe { _mm256_sqrt_pd(self.0) })
    }
    #[inline(always)]
    fn abs(self) -> V4 {
        V4(unsafe { _mm256_andnot_pd(_mm256_set1_pd(-0.0), self.0) })
    }
    #[inline(always)]
    fn neg(self) -> V4 {
        V4(unsafe { _mm256_xor_pd(_mm256_set1_pd(-0.0), self.0) })
    }
    #[inline(always)]
    fn max0(self) -> V4 {
        V4(unsafe { _mm256_max_pd(self.0, _mm256_setzero_pd()) })
    }
    #[inline(always)]
    fn select(m: M4, a: V4, b: V4) -> V4 {
        V4(unsafe { _mm256_blendv_pd(b.0, a.0, m.0) })
    }
    cmp!(lt, _CMP_LT_OQ);
    cmp!(le, _CMP_LE_OQ);
    cmp!(gt, _CMP_GT_OQ);
    cmp!(ge, _CMP_GE_OQ);
    cmp!(eq, _CMP_EQ_OQ);
    cmp!(ne, _CMP_NEQ_UQ);
    #[inline(always)]
    fn bits(m: M4) -> u32 {
        unsafe { _mm256_movemask_pd(m.0) as u32 }
    }
    #[inline(always)]
    fn from_bits(b: u32) -> M4 {
        let f = |k: u32| if b >> k & 1 == 1 { -1i64 } else { 0 };
        M4(unsafe { _mm256_castsi256_pd(_mm256_setr_epi64x(f(0), f(1), f(2), f(3))) })
    }
    #[inline(always)]
    fn ray_lanes(r: &[&Ray; MAX_LANES]) -> [V4; 8] {
        // SAFETY: AVX2 (the module's note); `rays4` reads within the four rays.
        let v = unsafe { rays4([r[0], r[1], r[2], r[3]]) };
        [
            V4(v[0]),
            V4(v[1]),
            V4(v[2]),
            V4(v[3]),
            V4(v[4]),
            V4(v[5]),
            V4(v[6]),
            V4(v[7]),
        ]
    }
    #[inline(always)]
    fn store_rays(v: [V4; 8], eye: DVec3, out: &mut [MaybeUninit<Ray>]) {
        let out: &mut [MaybeUninit<Ray>; 4] = (&mut out[..4]).try_into().unwrap();
        let v = [
            v[0].0, v[1].0, v[2].0, v[3].0, v[4].0, v[5].0, v[6].0, v[7].0,
        ];
        // SAFETY: AVX2 (the module's note).
        unsafe { store_rays4(v, eye, out) }
    }
    #[inline(always)]
    fn rgba8(c: [V4; 3], table: &SrgbTable) -> [[u8; 4]; MAX_LANES] {
        unsafe {
            let r = srgb_channel(c[0].0, table);
            let g = _mm256_slli_epi64::<8>(srgb_channel(c[1].0, table));
            let b = _mm256_slli_epi64::<16>(srgb_channel(c[2].0, table));
            let a = _mm256_set1_epi64x(0xff << 24);
            let px = _mm256_or_si256(_mm256_or_si256(r, g), _mm256_or_si256(b, a));
            // The low 32 bits of each 64-bit lane, in the low 128 bits.
            let px = _mm256_permutevar8x32_epi32(px, _mm256_setr_epi32(0, 2, 4, 6, 0, 2, 4, 6));
            let mut out = [[0u8; 4]; MAX_LANES];
            // SAFETY: `out` holds eight RGBA8 pixels; the store writes the first four.
            _mm_storeu_si128(out.as_mut_ptr() as *mut __m128i, _mm256_castsi256_si128(px));
            out
        }
    }
}

/// [`Wide::ray_lanes`] of four rays: the runs `dir, tmin` and `tmax, entry_normal` of each (eight
/// consecutive f64 from [`RAY_RUNS`]) loaded as rows and transposed, four by four.
///
/// # Safety
/// AVX2 (the module's note). The loads stay within each ray (the layout asserted with
/// [`RAY_RUNS`]), through a pointer to the whole ray.
#[inline(always)]
pub(super) unsafe fn rays4(r: [&Ray; 4]) -> [__m256d; 8] {
    // Loops, not closures: a closure is compiled without the caller's vector features.
    let mut rows = [[_mm256_setzero_pd(); 4]; 2];
    for k in 0..4 {
        let p = (r[k] as *const Ray).cast::<f64>();
        for (h, half) in rows.iter_mut().enumerate() {
            // SAFETY: f64 `RAY_RUNS + 4h ..+ 4` of the ray, inside it (asserted in `wide.rs`).
            half[k] = unsafe { _mm256_loadu_pd(p.add(RAY_RUNS + 4 * h)) };
        }
    }
    let [a, b] = rows;
    let ([c0, c1, c2, c3], [c4, c5, c6, c7]) = (transpose4(a), transpose4(b));
    [c0, c1, c2, c3, c4, c5, c6, c7]
}

/// The 4x4 transpose of four rows of four f64 (its own inverse).
#[inline(always)]
fn transpose4([r0, r1, r2, r3]: [__m256d; 4]) -> [__m256d; 4] {
    // SAFETY: AVX2 (the module's note).
    unsafe {
        // [r0 a, r1 a, r0 c, r1 c], [r0 b, r1 b, r0 d, r1 d], and the same of r2, r3.
        let t0 = _mm256_unpacklo_pd(r0, r1);
        let t1 = _mm256_unpackhi_pd(r0, r1);
        let t2 = _mm256_unpacklo_pd(r2, r3);
        let t3 = _mm256_unpackhi_pd(r2, r3);
        [
            _mm256_permute2f128_pd::<0x20>(t0, t2),
            _mm256_permute2f128_pd::<0x20>(t1, t3),
            _mm256_permute2f128_pd::<0x31>(t0, t2),
            _mm256_permute2f128_pd::<0x31>(t1, t3),
        ]
    }
}

/// The inverse of [`rays4`]: four rays from `eye` whose lanes are `v` (`Wide::ray_lanes`'s
/// order) written into `out`, each ray's two runs transposed back and stored whole.
///
/// # Safety
/// AVX2 (the module's note).
#[inline(always)]
pub(super) unsafe fn store_rays4(v: [__m256d; 8], eye: DVec3, out: &mut [MaybeUninit<Ray>; 4]) {
    let [a0, a1, a2, a3, b0, b1, b2, b3] = v;
    let (a, b) = (transpose4([a0, a1, a2, a3]), transpose4([b0, b1, b2, b3]));
    for k in 0..4 {
        let p = out[k].as_mut_ptr();
        // SAFETY: `p` points at one ray's memory; the origin written as its field, the runs
        // as f64 `RAY_RUNS ..+ 8` within it (asserted in `wide.rs`): every byte of the ray but
        // none outside.
        unsafe {
            std::ptr::addr_of_mut!((*p).origin).write(eye);
            let f = p.cast::<f64>().add(RAY_RUNS);
            _mm256_storeu_pd(f, a[k]);
            _mm256_storeu_pd(f.add(4), b[k]);
        }
    }
}

/// `Srgb8::get` of the lanes of `x` (its output in each 64-bit lane).
#[inline(always)]
fn srgb_channel(x: __m256d, table: &SrgbTable) -> __m256i {
    unsafe {
        // MAXPD returns its second operand where one is NaN: NaN becomes 2^-13.
        let lo = _mm256_set1_pd(f64::from_bits(SRGB_LOW_BITS));
        let v = _mm256_min_pd(_mm256_max_pd(x, lo), _mm256_set1_pd(1.0));
        let off = _mm256_sub_epi64(
            _mm256_castpd_si256(v),
            _mm256_set1_epi64x(SRGB_LOW_BITS as i64),
        );
        let ff = _mm256_set1_epi64x(0xff);
        let key = _mm256_or_si256(_mm256_slli_epi64::<8>(off), ff);
        let bucket = _mm256_srli_epi64::<{ SRGB_BUCKET_SHIFT as i32 }>(off);
        // The buckets of values in [2^-13, 1] are within the table (`Srgb8`).
        let e = _mm256_i64gather_epi64::<8>(table.as_ptr() as *const i64, bucket);
        // e > key as unsigned integers (the sign bits flipped for the signed compare): -1.
        let sign = _mm256_set1_epi64x(i64::MIN);
        let above = _mm256_cmpgt_epi64(_mm256_xor_si256(e, sign), _mm256_xor_si256(key, sign));
        let k = _mm256_and_si256(e, ff);
        _mm256_add_epi64(k, _mm256_add_epi64(above, _mm256_set1_epi64x(1)))
    }
}
