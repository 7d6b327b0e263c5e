//! The ranges of a cell's kept terms (`kept`, the `(Interval, f64)` entries of
//! `enclose_objects_keep` and the columns' enclosures) and their line maxima read into vector
//! lanes by gathers: the set-up shared by the column loops that take four terms at a time
//! (AVX2, [`Ranges4`]) or eight (AVX-512, [`Ranges8`]).

use std::arch::x86_64::*;

use fbs_core::bound::Interval;

/// f64 per entry of `kept`.
const STEP: usize = std::mem::size_of::<(Interval, f64)>() / 8;
const _: () = assert!(std::mem::size_of::<(Interval, f64)>() == 8 * STEP);

/// The offsets in f64 of the first entry's range ends and line maximum from its start (the
/// layout of a tuple is the compiler's), `None` when `kept` is empty.
fn offsets(kept: &[(Interval, f64)]) -> Option<[i64; 3]> {
    let kp = kept.as_ptr() as *const f64;
    let off = |x: *const f64| ((x as usize - kp as usize) / 8) as i64;
    kept.first()
        .map(|e| [off(&e.0.lo), off(&e.0.hi), off(&e.1)])
}

/// The gathers of entries `j..j + 4` of `kept` (AVX2).
pub(super) struct Ranges4 {
    kp: *const f64,
    i_lo: __m256i,
    i_hi: __m256i,
    i_w: __m256i,
}

impl Ranges4 {
    /// The set-up for `kept` (`None` when it is empty).
    #[target_feature(enable = "avx2")]
    #[inline]
    pub(super) fn new(kept: &[(Interval, f64)]) -> Option<Ranges4> {
        let [o_lo, o_hi, o_w] = offsets(kept)?;
        let s = STEP as i64;
        let lanes = |o: i64| _mm256_set_epi64x(3 * s + o, 2 * s + o, s + o, o);
        Some(Ranges4 {
            kp: kept.as_ptr() as *const f64,
            i_lo: lanes(o_lo),
            i_hi: lanes(o_hi),
            i_w: lanes(o_w),
        })
    }

    /// The lower and upper ends of entries `j..j + 4`, in the lanes of `m` (zero elsewhere).
    ///
    /// # Safety
    /// The lanes of `m` are entries below `kept`'s length.
    #[target_feature(enable = "avx2")]
    #[inline]
    pub(super) unsafe fn get(&self, j: usize, m: __m256d) -> (__m256d, __m256d) {
        // SAFETY: the lanes read are entries j.. of `kept` below its length (the caller's).
        unsafe {
            let base = self.kp.add(STEP * j);
            let z = _mm256_setzero_pd();
            (
                _mm256_mask_i64gather_pd::<8>(z, base, self.i_lo, m),
                _mm256_mask_i64gather_pd::<8>(z, base, self.i_hi, m),
            )
        }
    }

    /// The line maxima of entries `j..j + 4`, in the lanes of `m` (zero elsewhere).
    ///
    /// # Safety
    /// As [`Self::get`]'s.
    #[target_feature(enable = "avx2")]
    #[inline]
    pub(super) unsafe fn line_max(&self, j: usize, m: __m256d) -> __m256d {
        // SAFETY: as `get`.
        unsafe {
            let base = self.kp.add(STEP * j);
            _mm256_mask_i64gather_pd::<8>(_mm256_setzero_pd(), base, self.i_w, m)
        }
    }
}

/// The gathers of entries `j..j + 8` of `kept` (AVX-512).
pub(super) struct Ranges8 {
    kp: *const f64,
    i_lo: __m512i,
    i_hi: __m512i,
    i_w: __m512i,
}

impl Ranges8 {
    /// The set-up for `kept` (`None` when it is empty).
    #[target_feature(enable = "avx512f")]
    #[inline]
    pub(super) fn new(kept: &[(Interval, f64)]) -> Option<Ranges8> {
        let [o_lo, o_hi, o_w] = offsets(kept)?;
        let s = STEP as i64;
        let lanes = |o: i64| {
            _mm512_set_epi64(
                7 * s + o,
                6 * s + o,
                5 * s + o,
                4 * s + o,
                3 * s + o,
                2 * s + o,
                s + o,
                o,
            )
        };
        Some(Ranges8 {
            kp: kept.as_ptr() as *const f64,
            i_lo: lanes(o_lo),
            i_hi: lanes(o_hi),
            i_w: lanes(o_w),
        })
    }

    /// The lower and upper ends of entries `j..j + 8`, in the lanes of `tail` (zero
    /// elsewhere).
    ///
    /// # Safety
    /// The lanes of `tail` are entries below `kept`'s length.
    #[target_feature(enable = "avx512f")]
    #[inline]
    pub(super) unsafe fn get(&self, j: usize, tail: __mmask8) -> (__m512d, __m512d) {
        // SAFETY: the lanes read are entries j.. of `kept` below its length (the caller's).
        unsafe {
            let base = self.kp.add(STEP * j);
            let z = _mm512_setzero_pd();
            (
                _mm512_mask_i64gather_pd::<8>(z, tail, self.i_lo, base),
                _mm512_mask_i64gather_pd::<8>(z, tail, self.i_hi, base),
            )
        }
    }

    /// The line maxima of entries `j..j + 8`, in the lanes of `tail` (zero elsewhere).
    ///
    /// # Safety
    /// As [`Self::get`]'s.
    #[target_feature(enable = "avx512f")]
    #[inline]
    pub(super) unsafe fn line_max(&self, j: usize, tail: __mmask8) -> __m512d {
        // SAFETY: as `get`.
        unsafe {
            let base = self.kp.add(STEP * j);
            _mm512_mask_i64gather_pd::<8>(_mm512_setzero_pd(), tail, self.i_w, base)
        }
    }
}
