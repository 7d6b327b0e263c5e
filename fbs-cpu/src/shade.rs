//! Shading on the CPU: [`fbs_core::shade::shade`] followed by [`fbs_core::shade::to_rgba8`],
//! bit for bit, with per-frame constants.
//!
//! When the view direction is the same for every pixel (the orthographic camera) the lights'
//! half-vectors are computed once per frame; the sRGB conversion is one read of a packed
//! table ([`Shader::srgb_table`], which the packets read by a gather per channel). `tests::shader_is_bit_identical`
//! checks the whole against the shared function.

use fbs_core::model::Light;
use fbs_core::shade::{AMBIENT, SHININESS, SPECULAR};
use glam::DVec3;

use crate::hit::Hit;

/// One light with its half-vector for a fixed view direction, if the view is fixed (plain
/// arrays: the packets splat them).
#[derive(Clone, Copy)]
pub(crate) struct Lamp {
    pub direction: [f64; 3],
    pub intensity: f64,
    pub half: Option<[f64; 3]>,
}

/// The shading of [`fbs_core::shade`] with per-frame constants.
pub(crate) struct Shader {
    lamps: Vec<Lamp>,
    /// Whether the half-vectors are precomputed (the view is the same for every ray).
    fixed: bool,
    srgb: Srgb8,
}

/// [`fbs_core::shade::to_srgb8`] as one table read, without per-call initialisation check or
/// saturating casts: the same answer, the number of the table's steps (the linear values
/// where the rounded 8-bit output steps up) at or below the clamped value.
///
/// The buckets follow the bits of the f64 value: [`Srgb8::OCTAVE_BUCKETS`] per power of two
/// from `2^-13` (below the first step) to 1, so that they are narrow where the steps are
/// close (near 0) and each holds at most one step. A bucket's entry packs the output at its
/// low end (the low 8 bits) under the offset bits of the one step it may hold (the next step
/// above its low end; above the last step, 2.0, which no clamped value reaches):
/// `to_srgb8(v) = (e & 0xff) + (e <= key(v))` with `key(v) = (bits(v) - bits(2^-13)) << 8 |
/// 0xff` compared as unsigned integers (the offsets of non-negative values order as the
/// values), and the bucket `(bits(v) - bits(2^-13)) >> 46`. The packets read it by one gather
/// per channel.
struct Srgb8 {
    table: Box<SrgbTable>,
}

/// The packed sRGB table of [`Shader::srgb_table`].
pub(crate) type SrgbTable = [u64; SRGB_ENTRIES];

/// Entries of the sRGB table: 13 octaves of [`Srgb8::OCTAVE_BUCKETS`] from `2^-13`, and 1.0.
pub(crate) const SRGB_ENTRIES: usize = 13 * Srgb8::OCTAVE_BUCKETS + 1;

/// The bits of `2^-13`, the lowest value the sRGB table tells apart (every step is above it).
pub(crate) const SRGB_LOW_BITS: u64 = (1023 - 13) << 52;

/// The shift from a value's offset bits to its bucket: the exponent and the bucket's
/// mantissa bits ([`Srgb8::OCTAVE_BUCKETS`] = 2^7 per octave).
pub(crate) const SRGB_BUCKET_SHIFT: u32 = 52 - 7;

impl Srgb8 {
    const OCTAVE_BUCKETS: usize = 128;

    fn new() -> Self {
        let mut steps = [f64::INFINITY; 256];
        for (k, s) in steps.iter_mut().take(255).enumerate() {
            *s = fbs_core::shade::srgb_to_linear((k as f64 + 0.5) / 255.0);
        }
        let low = f64::from_bits(SRGB_LOW_BITS);
        assert!(steps[0] > low, "an sRGB step below the table's range");
        let mut table = Box::new([0u64; SRGB_ENTRIES]);
        for (b, e) in table.iter_mut().enumerate() {
            let lo = f64::from_bits(SRGB_LOW_BITS + ((b as u64) << SRGB_BUCKET_SHIFT));
            let hi = f64::from_bits(SRGB_LOW_BITS + ((b as u64 + 1) << SRGB_BUCKET_SHIFT));
            let k = steps.partition_point(|&s| s <= lo);
            // At most one step in the bucket [lo, hi): the next one after it lies above.
            assert!(
                k == 255 || steps[k + 1] >= hi,
                "two sRGB steps in bucket {b}"
            );
            let step = if k < 255 { steps[k] } else { 2.0 };
            *e = ((step.to_bits() - SRGB_LOW_BITS) << 8) | k as u64;
        }
        Srgb8 { table }
    }

    /// The table key of `v` and its bucket, for `v` already clamped to `[2^-13, 1]`.
    #[inline(always)]
    fn key(v: f64) -> (u64, usize) {
        let off = v.to_bits() - SRGB_LOW_BITS;
        ((off << 8) | 0xff, (off >> SRGB_BUCKET_SHIFT) as usize)
    }

    #[inline]
    #[allow(clippy::manual_clamp)] // `clamp` keeps a NaN, which must become 0 here
    fn get(&self, v: f64) -> u8 {
        // max/min map NaN to 2^-13 and clamp to [2^-13, 1]; every value below 2^-13 (-0.0,
        // NaN and the negatives included) has output 0, as 2^-13 has.
        let v = v.max(f64::from_bits(SRGB_LOW_BITS)).min(1.0);
        let (key, b) = Self::key(v);
        let e = self.table[b];
        // Output 255 has the sentinel step 2.0 above every key: k + 1 stays below 256.
        ((e & 0xff) + (e <= key) as u64) as u8
    }
}

impl Shader {
    /// A shader for the lights; `view`: the direction towards the viewer when it is the same
    /// for every pixel (`-dir` of the orthographic rays).
    pub fn new(lights: &[Light], view: Option<DVec3>) -> Self {
        let lamps = lights
            .iter()
            .map(|l| Lamp {
                direction: l.direction.to_array(),
                intensity: l.intensity,
                half: view.and_then(|v| half(l.direction.to_array(), v)),
            })
            .collect();
        Shader {
            lamps,
            fixed: view.is_some(),
            srgb: Srgb8::new(),
        }
    }

    /// `to_rgba8(shade(albedo, normal, view, lights))`, `view = -ray_dir`.
    #[inline]
    pub fn rgba(&self, albedo: DVec3, normal: DVec3, ray_dir: DVec3) -> [u8; 4] {
        let view = -ray_dir;
        let mut diffuse = AMBIENT;
        let mut spec = 0.0;
        for l in &self.lamps {
            let ndl = normal.dot(DVec3::from_array(l.direction));
            if ndl > 0.0 {
                diffuse += l.intensity * ndl;
                let h = if self.fixed {
                    l.half
                } else {
                    half(l.direction, view)
                };
                if let Some(h) = h {
                    let ndh = normal.dot(DVec3::from_array(h)).max(0.0);
                    spec += l.intensity * SPECULAR * ndh.powi(SHININESS);
                }
            }
        }
        // `Srgb8::get` clamps as `to_rgba8` does (NaN to 0).
        [
            self.srgb.get(albedo[0] * diffuse + spec),
            self.srgb.get(albedo[1] * diffuse + spec),
            self.srgb.get(albedo[2] * diffuse + spec),
            255,
        ]
    }

    /// The lights with their half-vectors.
    #[inline(always)]
    pub fn lamps(&self) -> &[Lamp] {
        &self.lamps
    }

    /// Whether the half-vectors are fixed (precomputed for the orthographic view).
    pub fn fixed(&self) -> bool {
        self.fixed
    }

    /// The packed sRGB table (`Srgb8`'s: per bucket of a value's bits, the output at its
    /// low end under the one step it may hold).
    pub fn srgb_table(&self) -> &SrgbTable {
        &self.srgb.table
    }

    /// The colour of a hit record on a ray.
    #[inline]
    pub fn hit(&self, h: &Hit, ray_dir: DVec3) -> [u8; 4] {
        self.rgba(h.albedo, h.normal, ray_dir)
    }
}

/// `x.powi(SHININESS)` by the square-and-multiply of `powi` (the factors x^(2^i) of the set
/// bits, multiplied from the lowest): the same product, written out so that it vectorises.
#[inline(always)]
pub(crate) fn powi_shininess<T: Copy + std::ops::Mul<Output = T>>(x: T, one: T) -> T {
    let mut r = one;
    let mut s = x;
    let mut b = SHININESS as u32;
    loop {
        if b & 1 == 1 {
            r = r * s;
        }
        b >>= 1;
        if b == 0 {
            return r;
        }
        s = s * s;
    }
}

#[inline]
fn half(l: [f64; 3], v: DVec3) -> Option<[f64; 3]> {
    fbs_core::unit(DVec3::from_array(l) + v).map(|h| h.to_array())
}

#[cfg(test)]
mod tests {
    use super::*;
    use fbs_core::builtin::SplitMix64;
    use fbs_core::shade::{shade, to_rgba8, to_srgb8};

    #[test]
    fn srgb_table_is_bit_identical() {
        let t = Srgb8::new();
        let mut g = SplitMix64(3);
        for i in 0..=300_000 {
            let v = i as f64 / 300_000.0;
            assert_eq!(t.get(v), to_srgb8(v), "{v}");
            let w = g.range(-0.1, 1.1);
            assert_eq!(t.get(w), to_srgb8(w), "{w}");
        }
        for k in 0..255 {
            // Both sides of every step.
            let s = fbs_core::shade::srgb_to_linear((k as f64 + 0.5) / 255.0);
            for v in [s, s.next_down(), s.next_up()] {
                assert_eq!(t.get(v), to_srgb8(v), "{v}");
            }
        }
        for v in [
            f64::NAN,
            -0.0,
            0.0,
            1.0,
            2.0,
            -1.0,
            f64::INFINITY,
            f64::NEG_INFINITY,
        ] {
            assert_eq!(t.get(v), to_srgb8(v), "{v}");
        }
    }

    #[test]
    fn shininess_product_is_powi() {
        // black_box: LLVM folds powi of a known value with the host's pow (correctly
        // rounded), which the multiplications at run time are not.
        use std::hint::black_box;
        let mut g = SplitMix64(11);
        for _ in 0..200_000 {
            let x = black_box(g.unit());
            assert_eq!(powi_shininess(x, 1.0), black_box(x).powi(SHININESS), "{x}");
        }
        for x in [0.0, -0.0, 1.0, 1.0f64.next_down(), 1e-300, 0.5].map(black_box) {
            assert_eq!(
                powi_shininess(x, 1.0).to_bits(),
                x.powi(SHININESS).to_bits(),
                "{x}"
            );
        }
    }

    #[test]
    fn shader_is_bit_identical() {
        let mut g = SplitMix64(7);
        let light_sets: Vec<Vec<Light>> = vec![
            vec![Light::default()],
            vec![],
            (0..3)
                .map(|_| Light {
                    direction: g.direction(),
                    intensity: g.range(0.0, 1.5),
                })
                .collect(),
            // A light straight at the viewer and one straight away (degenerate half-vector).
            vec![
                Light {
                    direction: DVec3::Z,
                    intensity: 0.7,
                },
                Light {
                    direction: DVec3::new(-0.0, 0.0, -1.0),
                    intensity: 0.7,
                },
            ],
        ];
        let dirs = [DVec3::NEG_Z, g.direction(), g.direction()];
        for lights in &light_sets {
            for &dir in &dirs {
                let view = -dir;
                let fixed = Shader::new(lights, Some(view));
                let free = Shader::new(lights, None);
                for _ in 0..20_000 {
                    let n = g.direction();
                    let albedo = DVec3::new(g.unit(), g.unit(), g.unit());
                    let want = to_rgba8(shade(albedo, n, view, lights));
                    assert_eq!(fixed.rgba(albedo, n, dir), want);
                    assert_eq!(free.rgba(albedo, n, dir), want);
                }
            }
        }
    }
}
