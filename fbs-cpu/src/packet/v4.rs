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
use super::wide::{ops, Wide};
use crate::shade::SRGB_BUCKETS;
use std::arch::x86_64::*;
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
    fn srgb8(self, steps: &[f64; 256], start: &[i32; SRGB_BUCKETS + 1]) -> [u8; MAX_LANES] {
        unsafe {
            let v = _mm256_min_pd(
                _mm256_max_pd(self.0, _mm256_setzero_pd()),
                _mm256_set1_pd(1.0),
            );
            let b = _mm256_cvttpd_epi32(_mm256_mul_pd(v, _mm256_set1_pd(SRGB_BUCKETS as f64)));
            let b = _mm_min_epi32(b, _mm_set1_epi32(SRGB_BUCKETS as i32));
            let k = _mm_i32gather_epi32::<4>(start.as_ptr(), b);
            let s = _mm256_i32gather_pd::<8>(steps.as_ptr(), k);
            let up = _mm256_movemask_pd(_mm256_cmp_pd::<_CMP_LE_OQ>(s, v)) as u32;
            let mut ks = [0i32; 4];
            _mm_storeu_si128(ks.as_mut_ptr() as *mut __m128i, k);
            let mut out = [0u8; MAX_LANES];
            for (i, o) in out.iter_mut().take(4).enumerate() {
                *o = (ks[i] as u32 + (up >> i & 1)) as u8;
            }
            out
        }
    }
}
