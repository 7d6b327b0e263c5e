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
use super::wide::{ops, Wide};
use crate::shade::SRGB_BUCKETS;
use std::arch::x86_64::*;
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
    fn srgb8(self, steps: &[f64; 256], start: &[i32; SRGB_BUCKETS + 1]) -> [u8; MAX_LANES] {
        unsafe {
            let v = _mm512_min_pd(
                _mm512_max_pd(self.0, _mm512_setzero_pd()),
                _mm512_set1_pd(1.0),
            );
            let b = _mm512_cvttpd_epi32(_mm512_mul_pd(v, _mm512_set1_pd(SRGB_BUCKETS as f64)));
            let b = _mm256_min_epi32(b, _mm256_set1_epi32(SRGB_BUCKETS as i32));
            let k = _mm256_i32gather_epi32::<4>(start.as_ptr(), b);
            let s = _mm512_i32gather_pd::<8>(k, steps.as_ptr());
            let up = _mm512_cmp_pd_mask::<_CMP_LE_OQ>(s, v) as u32;
            let mut ks = [0i32; 8];
            _mm256_storeu_si256(ks.as_mut_ptr() as *mut __m256i, k);
            let mut out = [0u8; MAX_LANES];
            for (i, o) in out.iter_mut().enumerate() {
                *o = (ks[i] as u32 + (up >> i & 1)) as u8;
            }
            out
        }
    }
}
