//! Eight partial sums of intervals by position, reduced in one fixed order.
//!
//! A list's entry `j` goes into sum `j % 8`: the lanes of an AVX-512 register and the portable
//! loops add the same numbers in the same order, so both give the same bits (phase 1's coarse
//! filter, [`crate::plan::coarse`], and the cells' columns, [`crate::enclose::spheres`] and
//! [`crate::enclose::ellipsoids`]).

use fbs_core::bound::Interval;

/// Eight partial sums of intervals, entry `j` of a list in sum `j % 8`.
#[derive(Clone, Copy, Default)]
pub(crate) struct Partial {
    pub(crate) lo: [f64; 8],
    pub(crate) hi: [f64; 8],
}

impl Partial {
    /// Their total, in one fixed order.
    pub(crate) fn total(&self) -> Interval {
        let r = |p: &[f64; 8]| ((p[0] + p[1]) + (p[2] + p[3])) + ((p[4] + p[5]) + (p[6] + p[7]));
        Interval::new(r(&self.lo), r(&self.hi))
    }
}
