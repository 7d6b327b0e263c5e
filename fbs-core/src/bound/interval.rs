//! Intervals and box cells: the arithmetic every enclosure is built from.

use glam::DVec3;

/// A closed interval `[lo, hi]`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Interval {
    /// Lower end.
    pub lo: f64,
    /// Upper end.
    pub hi: f64,
}

impl Interval {
    /// `[lo, hi]`.
    #[inline]
    pub const fn new(lo: f64, hi: f64) -> Self {
        Interval { lo, hi }
    }
    /// The point interval `[v, v]`.
    #[inline]
    pub const fn point(v: f64) -> Self {
        Interval { lo: v, hi: v }
    }
    /// Whether `v` lies in the interval.
    #[inline]
    pub fn contains(&self, v: f64) -> bool {
        self.lo <= v && v <= self.hi
    }
    /// Whether the interval contains zero (the cell may hold the surface).
    #[inline]
    pub fn straddles_zero(&self) -> bool {
        self.lo <= 0.0 && self.hi >= 0.0
    }
    /// Width `hi - lo`.
    #[inline]
    pub fn width(&self) -> f64 {
        self.hi - self.lo
    }
    /// Product with a scalar.
    #[inline]
    pub fn scale(self, k: f64) -> Interval {
        // Both products, then a select on the sign (the same values as a branch; the sign of
        // k is data, e.g. perturbations alternating between bumps and dents, and a branch on
        // it is mispredicted half the time).
        let (a, b) = (k * self.lo, k * self.hi);
        let neg = k < 0.0;
        Interval::new(if neg { b } else { a }, if neg { a } else { b })
    }
    /// The product `*` for a non-negative `self` (`0 <= lo <= hi`), the squared ranges of the
    /// perturbation slopes: the same interval from two products and two selects instead of
    /// four products and six comparisons. Unlike `mul`'s `min`/`max`, which drop a NaN product,
    /// a NaN end stays NaN here, so a sign test on it fails (the safe way).
    #[inline]
    pub fn nonneg_mul(self, o: Interval) -> Interval {
        debug_assert!(self.lo >= 0.0 && self.lo <= self.hi);
        let lo = if o.lo < 0.0 { self.hi } else { self.lo } * o.lo;
        let hi = if o.hi > 0.0 { self.hi } else { self.lo } * o.hi;
        Interval::new(lo, hi)
    }
    /// Square (tight: non-negative).
    #[inline]
    pub fn sqr(self) -> Interval {
        let a = self.lo * self.lo;
        let b = self.hi * self.hi;
        if self.lo >= 0.0 {
            Interval::new(a, b)
        } else if self.hi <= 0.0 {
            Interval::new(b, a)
        } else {
            Interval::new(0.0, a.max(b))
        }
    }
    /// `max(a, b)` elementwise.
    #[inline]
    pub fn max(self, o: Interval) -> Interval {
        Interval::new(self.lo.max(o.lo), self.hi.max(o.hi))
    }
    /// `min(a, b)` elementwise.
    #[inline]
    pub fn min(self, o: Interval) -> Interval {
        Interval::new(self.lo.min(o.lo), self.hi.min(o.hi))
    }
    /// Smallest interval holding both.
    #[inline]
    pub fn hull(self, o: Interval) -> Interval {
        Interval::new(self.lo.min(o.lo), self.hi.max(o.hi))
    }
    /// The enclosure of `f · max(q, 0)³` for `q` in `self`.
    #[inline]
    pub fn clamped_cube_times(self, f: f64) -> Interval {
        let l = self.lo.max(0.0);
        let h = self.hi.max(0.0);
        Interval::new(l * l * l, h * h * h).scale(f)
    }
}

/// A box cell: centre and half-widths.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Cell {
    /// Centre P.
    pub center: DVec3,
    /// Half-widths (>= 0) per axis.
    pub half: DVec3,
}

impl Cell {
    /// The cell spanning two corners.
    pub fn from_corners(min: DVec3, max: DVec3) -> Self {
        Cell {
            center: 0.5 * (min + max),
            half: 0.5 * (max - min),
        }
    }
    /// Lower corner.
    pub fn min(&self) -> DVec3 {
        self.center - self.half
    }
    /// Upper corner.
    pub fn max(&self) -> DVec3 {
        self.center + self.half
    }
}

/// Sum.
impl std::ops::Add for Interval {
    type Output = Interval;
    #[inline]
    fn add(self, o: Interval) -> Interval {
        Interval::new(self.lo + o.lo, self.hi + o.hi)
    }
}

/// Product of two intervals.
impl std::ops::Mul for Interval {
    type Output = Interval;
    #[inline]
    fn mul(self, o: Interval) -> Interval {
        let a = self.lo * o.lo;
        let b = self.lo * o.hi;
        let c = self.hi * o.lo;
        let d = self.hi * o.hi;
        Interval::new(a.min(b).min(c).min(d), a.max(b).max(c).max(d))
    }
}

/// Negation.
impl std::ops::Neg for Interval {
    type Output = Interval;
    #[inline]
    fn neg(self) -> Interval {
        Interval::new(-self.hi, -self.lo)
    }
}
