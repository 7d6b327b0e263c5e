//! Eight lanes in an AVX-512 register (AVX-512F; AVX2 for the 8 × i32 table gather).
//!
//! **Safety.** Every `unsafe` block here calls a AVX-512F (and AVX2) intrinsic (in `from_lanes` and
//! `to_lanes` also reading or writing an array of eight through its own reference). A `V8`
//! exists only inside the packet kernels, which run in functions compiled for AVX-512F (and AVX2)
//! (`#[target_feature]`) and are entered only through a `Simd` made for a CPU that has it
//! (`super::width::Simd::new`); these methods are `#[inline(always)]` into them. (Rust does not
//! let a safe trait method carry `#[target_feature]`, so this one rule is kept by hand, inside
//! this folder.)

use super::lanes::MAX_LANES;
use super::v4::{rays4, store_rays4};
use super::wide::{ops, Wide};
use crate::shade::{SrgbTable, SRGB_BUCKET_SHIFT, SRGB_LOW_BITS};
use fbs_core::glam::DVec3;
use fbs_core::Ray;
use std::arch::x86_64::*;
use std::mem::MaybeUninit;
use std::ops::{Add, BitAnd, BitOr, Div, Mul, Not, Sub};

#[derive(Clone, Copy)]
pub struct V8(pub __m512d);
/// Lane masks: bit k for lane k.
#[derive(Clone, Copy)]
pub struct M8(pub __mmask8);

ops!(
    V8,
    _mm512_add_pd,
    _mm512_sub_pd,
    _mm512_mul_pd,
    _mm512_div_pd
);

impl BitAnd for M8 {
    type Output = M8;
    #[inline(always)]
    fn bitand(self, o: M8) -> M8 {
        M8(self.0 & o.0)
    }
}
impl BitOr for M8 {
    type Output = M8;
    #[inline(always)]
    fn bitor(self, o: M8) -> M8 {
        M8(self.0 | o.0)
    }
}
impl Not for M8 {
    type Output = M8;
    #[inline(always)]
    fn not(self) -> M8 {
        M8(!self.0)
    }
}

macro_rules! cmp {
    ($f:ident, $p:ident) => {
        #[inline(always)]
        fn $f(self, o: V8) -> M8 {
            M8(unsafe { _mm512_cmp_pd_mask::<$p>(self.0, o.0) })
        }
    };
}

#[inline(always)]
pub(super) fn sign() -> __m512i {
    unsafe { _mm512_set1_epi64(i64::MIN) }
}

impl Wide for V8 {
    type M = M8;
    const N: usize = 8;
    #[inline(always)]
    fn splat(x: f64) -> V8 {
        V8(unsafe { _mm512_set1_pd(x) })
    }
    #[inline(always)]
    fn from_lanes(a: &[f64; MAX_LANES]) -> V8 {
        let e = |k: usize| unsafe { std::ptr::read_volatile(&a[k]) };
        V8(unsafe { _mm512_setr_pd(e(0), e(1), e(2), e(3), e(4), e(5), e(6), e(7)) })
    }
    #[inline(always)]
    fn to_lanes(self) -> [f64; MAX_LANES] {
        let mut a = [0.0; MAX_LANES];
        unsafe { _mm512_storeu_pd(a.as_mut_ptr(), self.0) };
        a
    }
    #[inline(always)]
    fn load(s: &[f64]) -> V8 {
        let s = &s[..8];
        // The eight values of `s` (its length checked just above).
        V8(unsafe { _mm512_loadu_pd(s.as_ptr()) })
    }
    #[inline(always)]
    fn sqrt(self) -> V8 {
        V8(unsafe { _mm512_sqrt_pd(self.0) })
    }
    #[inline(always)]
    fn abs(self) -> V8 {
        V8(
            unsafe {
                _mm512_castsi512_pd(_mm512_andnot_si512(sign(), _mm512_castpd_si512(self.0)))
            },
        )
    }
    #[inline(always)]
    fn neg(self) -> V8 {
        V8(unsafe { _mm512_castsi512_pd(_mm512_xor_si512(sign(), _mm512_castpd_si512(self.0))) })
    }
    #[inline(always)]
    fn max0(self) -> V8 {
        V8(unsafe { _mm512_max_pd(self.0, _mm512_setzero_pd()) })
    }
    #[inline(always)]
    fn select(m: M8, a: V8, b: V8) -> V8 {
        V8(unsafe { _mm512_mask_blend_pd(m.0, b.0, a.0) })
    }
    cmp!(lt, _CMP_LT_OQ);
    cmp!(le, _CMP_LE_OQ);
    cmp!(gt, _CMP_GT_OQ);
    cmp!(ge, _CMP_GE_OQ);
    cmp!(eq, _CMP_EQ_OQ);
    cmp!(ne, _CMP_NEQ_UQ);
    #[inline(always)]
    fn bits(m: M8) -> u32 {
        m.0 as u32
    }
    #[inline(always)]
    fn from_bits(b: u32) -> M8 {
        M8(b as u8)
    }
    #[inline(always)]
    fn ray_lanes(r: &[&Ray; MAX_LANES]) -> [V8; 8] {
        // SAFETY: AVX-512 with AVX2 (the module's note); `rays4` reads within the rays.
        unsafe {
            let lo = rays4([r[0], r[1], r[2], r[3]]);
            let hi = rays4([r[4], r[5], r[6], r[7]]);
            // A loop, not a closure's map (see `rays4`).
            let mut out = [V8(_mm512_setzero_pd()); 8];
            for j in 0..8 {
                out[j] = V8(_mm512_insertf64x4::<1>(
                    _mm512_castpd256_pd512(lo[j]),
                    hi[j],
                ));
            }
            out
        }
    }
    #[inline(always)]
    fn store_rays(v: [V8; 8], eye: DVec3, out: &mut [MaybeUninit<Ray>]) {
        let (lo, hi) = out[..8].split_at_mut(4);
        let (lo, hi): (&mut [_; 4], &mut [_; 4]) = (lo.try_into().unwrap(), hi.try_into().unwrap());
        // SAFETY: AVX-512 with AVX2 (the module's note). Loops, not closures (see `rays4`).
        unsafe {
            let (mut l, mut h) = ([_mm256_setzero_pd(); 8], [_mm256_setzero_pd(); 8]);
            for j in 0..8 {
                l[j] = _mm512_castpd512_pd256(v[j].0);
                h[j] = _mm512_extractf64x4_pd::<1>(v[j].0);
            }
            store_rays4(l, eye, lo);
            store_rays4(h, eye, hi);
        }
    }
    #[inline(always)]
    fn rgba8(c: [V8; 3], table: &SrgbTable) -> [[u8; 4]; MAX_LANES] {
        unsafe {
            let r = srgb_channel(c[0].0, table);
            let g = _mm512_slli_epi64::<8>(srgb_channel(c[1].0, table));
            let b = _mm512_slli_epi64::<16>(srgb_channel(c[2].0, table));
            let a = _mm512_set1_epi64(0xff << 24);
            let px = _mm512_cvtepi64_epi32(_mm512_or_si512(
                _mm512_or_si512(r, g),
                _mm512_or_si512(b, a),
            ));
            let mut out = [[0u8; 4]; MAX_LANES];
            // SAFETY: `out` is eight RGBA8 pixels, 32 bytes, as the store writes.
            _mm256_storeu_si256(out.as_mut_ptr() as *mut __m256i, px);
            out
        }
    }
}

/// `Srgb8::get` of the lanes of `x` (its output in each 64-bit lane).
#[inline(always)]
fn srgb_channel(x: __m512d, table: &SrgbTable) -> __m512i {
    unsafe {
        // MAXPD returns its second operand where one is NaN: NaN becomes 2^-13.
        let lo = _mm512_set1_pd(f64::from_bits(SRGB_LOW_BITS));
        let v = _mm512_min_pd(_mm512_max_pd(x, lo), _mm512_set1_pd(1.0));
        let off = _mm512_sub_epi64(
            _mm512_castpd_si512(v),
            _mm512_set1_epi64(SRGB_LOW_BITS as i64),
        );
        let ff = _mm512_set1_epi64(0xff);
        let key = _mm512_or_si512(_mm512_slli_epi64::<8>(off), ff);
        let bucket = _mm512_srli_epi64::<SRGB_BUCKET_SHIFT>(off);
        // The buckets of values in [2^-13, 1] are within the table (`Srgb8`).
        let e = _mm512_i64gather_epi64::<8>(bucket, table.as_ptr() as *const i64);
        let up = _mm512_cmple_epu64_mask(e, key);
        let k = _mm512_and_si512(e, ff);
        _mm512_mask_add_epi64(k, up, k, _mm512_set1_epi64(1))
    }
}
