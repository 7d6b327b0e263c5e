//! Local illumination shared by every backend: ambient + Lambert + Blinn-Phong, then sRGB.
//!
//! The GPU kernel mirrors these constants; `fbs-wgpu` checks that they agree.

use crate::model::Light;
use glam::DVec3;

use crate::quadric::unit;

/// Ambient term (fraction of the albedo).
pub const AMBIENT: f64 = 0.12;
/// Specular weight (white highlights).
pub const SPECULAR: f64 = 0.25;
/// Blinn-Phong exponent (an integer, so the highlight is a few multiplications).
pub const SHININESS: i32 = 48;

/// Shade a hit: `albedo (ambient + Σ I max(0, n·l)) + Σ I ks max(0, n·h)^s`, clamped to [0, 1].
/// `view` points from the hit towards the viewer.
pub fn shade(albedo: DVec3, normal: DVec3, view: DVec3, lights: &[Light]) -> DVec3 {
    let mut diffuse = AMBIENT;
    let mut spec = 0.0;
    for l in lights {
        let ndl = normal.dot(l.direction);
        if ndl > 0.0 {
            diffuse += l.intensity * ndl;
            if let Some(h) = unit(l.direction + view) {
                let ndh = normal.dot(h).max(0.0);
                spec += l.intensity * SPECULAR * ndh.powi(SHININESS);
            }
        }
    }
    (albedo * diffuse + spec).map(|v| v.clamp(0.0, 1.0))
}

/// Linear [0, 1] to sRGB [0, 1] (the exact transfer function).
pub fn linear_to_srgb(v: f64) -> f64 {
    let v = if v.is_nan() { 0.0 } else { v.clamp(0.0, 1.0) };
    if v <= 0.003_130_8 {
        12.92 * v
    } else {
        1.055 * v.powf(1.0 / 2.4) - 0.055
    }
}

/// sRGB [0, 1] to linear [0, 1].
pub fn srgb_to_linear(s: f64) -> f64 {
    if s <= 0.040_45 {
        s / 12.92
    } else {
        ((s + 0.055) / 1.055).powf(2.4)
    }
}

/// Linear [0, 1] to 8-bit sRGB: `round(255 · linear_to_srgb(v))`, by binary search in the
/// table of linear values where the rounded result steps up (no `powf` per pixel).
pub fn to_srgb8(v: f64) -> u8 {
    const BUCKETS: usize = 4096;
    struct Table {
        steps: [f64; 256],
        start: [u8; BUCKETS + 1],
    }
    static TABLE: std::sync::OnceLock<Table> = std::sync::OnceLock::new();
    let t = TABLE.get_or_init(|| {
        let mut steps = [f64::INFINITY; 256];
        for (k, s) in steps.iter_mut().take(255).enumerate() {
            // Output k + 1 starts where 255 · srgb = k + 0.5.
            *s = srgb_to_linear((k as f64 + 0.5) / 255.0);
        }
        // start[i]: the output at the bucket's lower end i / BUCKETS.
        let mut start = [0u8; BUCKETS + 1];
        for (i, st) in start.iter_mut().enumerate() {
            let v = i as f64 / BUCKETS as f64;
            *st = steps.partition_point(|&s| s <= v) as u8;
        }
        Table { steps, start }
    });
    let v = if v.is_nan() { 0.0 } else { v.clamp(0.0, 1.0) };
    let mut k = t.start[(v * BUCKETS as f64) as usize] as usize;
    while t.steps[k] <= v {
        k += 1;
    }
    k as u8
}

/// Linear RGB to an opaque sRGB RGBA8 pixel.
pub fn to_rgba8(c: DVec3) -> [u8; 4] {
    [to_srgb8(c[0]), to_srgb8(c[1]), to_srgb8(c[2]), 255]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn srgb_buckets_match_binary_search() {
        let steps: Vec<f64> = (0..255)
            .map(|k| srgb_to_linear((k as f64 + 0.5) / 255.0))
            .collect();
        for i in 0..=200_000 {
            let v = i as f64 / 200_000.0;
            assert_eq!(
                to_srgb8(v) as usize,
                steps.partition_point(|&s| s <= v),
                "{v}"
            );
        }
        assert_eq!(to_srgb8(-1.0), 0);
        assert_eq!(to_srgb8(2.0), 255);
        assert_eq!(to_srgb8(f64::NAN), 0);
    }

    #[test]
    fn srgb_table_matches_formula() {
        for i in 0..=100_000 {
            let v = i as f64 / 100_000.0;
            let exact = (linear_to_srgb(v) * 255.0 + 0.5).floor() as i32;
            let got = to_srgb8(v) as i32;
            assert!((exact - got).abs() <= 1, "{v}: {exact} vs {got}");
        }
    }

    #[test]
    fn srgb_endpoints() {
        assert_eq!(to_srgb8(0.0), 0);
        assert_eq!(to_srgb8(1.0), 255);
        assert_eq!(to_srgb8(0.5), 188);
    }

    #[test]
    fn facing_light_is_brighter() {
        let l = [Light::default()];
        let a = shade(DVec3::splat(0.5), l[0].direction, DVec3::Z, &l);
        let b = shade(DVec3::splat(0.5), DVec3::NEG_Z, DVec3::Z, &l);
        assert!(a[0] > b[0]);
        assert!((b[0] - 0.5 * AMBIENT).abs() < 1e-12);
    }
}
