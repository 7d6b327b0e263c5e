//! Shading on the CPU: [`fbs_core::shade::shade`] followed by [`fbs_core::shade::to_rgba8`],
//! bit for bit, with per-frame constants.
//!
//! When the view direction is the same for every pixel (the orthographic camera) the lights'
//! half-vectors are computed once per frame; the sRGB conversion is a table walk
//! ([`Shader::srgb_tables`], which the packets read by gathers). `tests::shader_is_bit_identical`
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

/// [`fbs_core::shade::to_srgb8`] as a table walk without per-call initialisation check or saturating casts:
/// the same table (the linear values where the rounded 8-bit output steps up) and the same
/// answer, the number of steps at or below the clamped value.
struct Srgb8 {
    steps: [f64; 256],
    start: Box<[u8; Srgb8::BUCKETS + 1]>,
    /// `start` as i32, for the packets' gathers.
    start32: Box<[i32; Srgb8::BUCKETS + 1]>,
}

/// Buckets of the sRGB table ([`Shader::srgb_tables`]).
pub(crate) const SRGB_BUCKETS: usize = Srgb8::BUCKETS;

impl Srgb8 {
    const BUCKETS: usize = 4096;

    fn new() -> Self {
        let mut steps = [f64::INFINITY; 256];
        for (k, s) in steps.iter_mut().take(255).enumerate() {
            *s = fbs_core::shade::srgb_to_linear((k as f64 + 0.5) / 255.0);
        }
        // The closest steps are the first two (the transfer function is steepest at 0):
        // at least a bucket apart, so a bucket never holds two.
        assert!(
            steps
                .windows(2)
                .take(254)
                .all(|w| w[1] - w[0] > 1.0 / Self::BUCKETS as f64),
            "two sRGB steps in one bucket"
        );
        let mut start = Box::new([0u8; Self::BUCKETS + 1]);
        for (i, st) in start.iter_mut().enumerate() {
            let v = i as f64 / Self::BUCKETS as f64;
            *st = steps.partition_point(|&s| s <= v) as u8;
        }
        let mut start32 = Box::new([0i32; Self::BUCKETS + 1]);
        for (w, &b) in start32.iter_mut().zip(start.iter()) {
            *w = b as i32;
        }
        Srgb8 {
            steps,
            start,
            start32,
        }
    }

    #[inline]
    #[allow(clippy::manual_clamp)] // `clamp` keeps a NaN, which must become 0 here
    fn get(&self, v: f64) -> u8 {
        // max/min map NaN to 0 and clamp to [0, 1] (a -0.0 compares like 0.0 below).
        let v = v.max(0.0).min(1.0);
        // SAFETY: v is in [0, 1], so v · BUCKETS is in [0, BUCKETS] and fits an i32.
        let b = unsafe { (v * Self::BUCKETS as f64).to_int_unchecked::<i32>() } as usize;
        let k = self.start[b.min(Self::BUCKETS)] as usize;
        // A bucket holds at most one step (`new` checks that the steps are further apart than
        // a bucket is wide), and steps[255] is infinite, so k + 1 stays below 256.
        (k + (self.steps[k & 255] <= v) as usize) as u8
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
        [
            self.srgb.get((albedo[0] * diffuse + spec).clamp(0.0, 1.0)),
            self.srgb.get((albedo[1] * diffuse + spec).clamp(0.0, 1.0)),
            self.srgb.get((albedo[2] * diffuse + spec).clamp(0.0, 1.0)),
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

    /// The sRGB table: the linear value of each 8-bit step (`steps[k]`: where the output
    /// steps from k to k + 1; `steps[255]` is infinite) and, per bucket of [`SRGB_BUCKETS`]
    /// over [0, 1], the output at the bucket's low end. A bucket holds at most one step:
    /// `to_srgb8(v) = start[⌊v · BUCKETS⌋] + (steps[start[..]] <= v)` for v in [0, 1].
    pub fn srgb_tables(&self) -> (&[f64; 256], &[i32; SRGB_BUCKETS + 1]) {
        (&self.srgb.steps, &self.srgb.start32)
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
            let s = t.steps[k];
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
