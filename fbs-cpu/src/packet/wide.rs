//! The vector layer of the packets: [`Wide`], the operations the kernels need on lanes of
//! f64, each the IEEE operation of the scalar code, implemented for AVX2 ([`super::v4`]) and
//! AVX-512 ([`super::v8`]).

use std::ops::{Add, BitAnd, BitOr, Div, Mul, Not, Sub};

use fbs_core::Ray;

use super::lanes::MAX_LANES;
use crate::shade::SrgbTable;

/// A vector of f64 lanes: the operations the packets need, each the IEEE operation of the
/// scalar code (so every lane rounds exactly like the scalar path). The implementations use
/// AVX2 ([`super::v4::V4`], four lanes) and AVX-512 ([`super::v8::V8`], eight lanes) and are only used
/// inside functions compiled with those features, after a run-time check.
pub(crate) trait Wide:
    Copy + Add<Output = Self> + Sub<Output = Self> + Mul<Output = Self> + Div<Output = Self>
{
    /// A lane mask.
    type M: Copy + BitAnd<Output = Self::M> + BitOr<Output = Self::M> + Not<Output = Self::M>;
    /// Lanes.
    const N: usize;
    fn splat(x: f64) -> Self;
    /// The first N values, read element by element: an array just written element by element
    /// is not read back as one vector, which would wait for the store buffer to drain (frame
    /// writes included) instead of forwarding the stores.
    fn from_lanes(a: &[f64; MAX_LANES]) -> Self;
    fn to_lanes(self) -> [f64; MAX_LANES];
    /// The first N values of `s` as one vector load (memory not just written element by
    /// element: columns of terms). Panics when `s` is shorter.
    fn load(s: &[f64]) -> Self;
    fn sqrt(self) -> Self;
    /// `|x|` (the sign bit cleared, as `f64::abs`).
    fn abs(self) -> Self;
    /// `-x` (the sign bit flipped, as unary minus).
    fn neg(self) -> Self;
    /// `x.max(0.0)`: NaN gives 0 as with `f64::max` (MAXPD returns its second operand); on
    /// ±0 the sign may differ, which callers square away.
    fn max0(self) -> Self;
    /// `if m { a } else { b }` per lane.
    fn select(m: Self::M, a: Self, b: Self) -> Self;
    fn lt(self, o: Self) -> Self::M;
    fn le(self, o: Self) -> Self::M;
    fn gt(self, o: Self) -> Self::M;
    fn ge(self, o: Self) -> Self::M;
    fn eq(self, o: Self) -> Self::M;
    /// `!=`: true on NaN, as in Rust.
    fn ne(self, o: Self) -> Self::M;
    /// Lane k's flag in bit k.
    fn bits(m: Self::M) -> u32;
    fn from_bits(b: u32) -> Self::M;
    /// `[to_srgb8(r), to_srgb8(g), to_srgb8(b), 255]` of the lanes of `c = [r, g, b]`, by the
    /// packed table of `Shader::srgb_table` (`Srgb8::get`'s operations, one gather per
    /// channel): each value clamped to `[2^-13, 1]` (NaN to `2^-13`), its key and bucket from
    /// its bits, the bucket's output plus one where its step is at or below the value.
    fn rgba8(c: [Self; 3], table: &SrgbTable) -> [[u8; 4]; MAX_LANES];
    /// The lanes of the rays `r[k]` (`k < N`): `[dir x, dir y, dir z, tmin, tmax, entry x,
    /// entry y, entry z]`, each ray's two runs of four values ([`RAY_RUNS`]) read as two vector
    /// loads and transposed into lanes: the values read one by one, in fewer instructions.
    fn ray_lanes(r: &[&Ray; MAX_LANES]) -> [Self; 8];
    /// The inverse of [`Wide::ray_lanes`]: the `N` rays from `eye` whose lanes are `v` written
    /// into `out[..N]` (each ray's two runs transposed back and stored as two vectors).
    /// Panics when `out` is shorter.
    fn store_rays(v: [Self; 8], eye: fbs_core::glam::DVec3, out: &mut [std::mem::MaybeUninit<Ray>]);
}

/// Where [`Wide::ray_lanes`] reads a ray: its `dir`, `tmin`, `tmax` and `entry_normal` are eight
/// consecutive f64 (`Ray` is `repr(C)`), from the f64 at this index of the ray.
pub(super) const RAY_RUNS: usize = std::mem::offset_of!(Ray, dir) / 8;

const _: () = {
    use std::mem::{offset_of, size_of};
    let d = offset_of!(Ray, dir);
    assert!(d % 8 == 0 && size_of::<fbs_core::glam::DVec3>() == 24);
    assert!(offset_of!(Ray, tmin) == d + 24 && offset_of!(Ray, tmax) == d + 32);
    assert!(offset_of!(Ray, entry_normal) == d + 40 && size_of::<Ray>() >= d + 64);
};

macro_rules! ops {
    ($t:ident, $add:ident, $sub:ident, $mul:ident, $div:ident) => {
        impl Add for $t {
            type Output = $t;
            #[inline(always)]
            fn add(self, o: $t) -> $t {
                // SAFETY: only reached from code compiled with the feature (the Safety notes of
                // `v4.rs` and `v8.rs`).
                $t(unsafe { $add(self.0, o.0) })
            }
        }
        impl Sub for $t {
            type Output = $t;
            #[inline(always)]
            fn sub(self, o: $t) -> $t {
                $t(unsafe { $sub(self.0, o.0) })
            }
        }
        impl Mul for $t {
            type Output = $t;
            #[inline(always)]
            fn mul(self, o: $t) -> $t {
                $t(unsafe { $mul(self.0, o.0) })
            }
        }
        impl Div for $t {
            type Output = $t;
            #[inline(always)]
            fn div(self, o: $t) -> $t {
                $t(unsafe { $div(self.0, o.0) })
            }
        }
    };
}
pub(super) use ops;
