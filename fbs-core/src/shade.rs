//! Local illumination shared by every backend: ambient + Lambert + Blinn-Phong, then sRGB.
//!
//! The GPU kernel mirrors these constants; `fbs-wgpu` checks that they agree.

use crate::model::Light;
use crate::quadric::{dot, normalize, Vec3};

/// Ambient term (fraction of the albedo).
pub const AMBIENT: f64 = 0.12;
/// Specular weight (white highlights).
pub const SPECULAR: f64 = 0.25;
/// Blinn-Phong exponent.
pub const SHININESS: f64 = 48.0;

/// Shade a hit: `albedo (ambient + Σ I max(0, n·l)) + Σ I ks max(0, n·h)^s`, clamped to [0, 1].
/// `view` points from the hit towards the viewer.
pub fn shade(albedo: Vec3, normal: Vec3, view: Vec3, lights: &[Light]) -> Vec3 {
    let mut diffuse = AMBIENT;
    let mut spec = 0.0;
    for l in lights {
        let ndl = dot(normal, l.direction);
        if ndl > 0.0 {
            diffuse += l.intensity * ndl;
            if let Some(h) = normalize([
                l.direction[0] + view[0],
                l.direction[1] + view[1],
                l.direction[2] + view[2],
            ]) {
                let ndh = dot(normal, h).max(0.0);
                spec += l.intensity * SPECULAR * ndh.powf(SHININESS);
            }
        }
    }
    [
        (albedo[0] * diffuse + spec).clamp(0.0, 1.0),
        (albedo[1] * diffuse + spec).clamp(0.0, 1.0),
        (albedo[2] * diffuse + spec).clamp(0.0, 1.0),
    ]
}

/// Linear [0, 1] to 8-bit sRGB.
pub fn to_srgb8(v: f64) -> u8 {
    let v = if v.is_nan() { 0.0 } else { v.clamp(0.0, 1.0) };
    let s = if v <= 0.003_130_8 {
        12.92 * v
    } else {
        1.055 * v.powf(1.0 / 2.4) - 0.055
    };
    (s * 255.0 + 0.5).floor().clamp(0.0, 255.0) as u8
}

/// Linear RGB to an opaque sRGB RGBA8 pixel.
pub fn to_rgba8(c: Vec3) -> [u8; 4] {
    [to_srgb8(c[0]), to_srgb8(c[1]), to_srgb8(c[2]), 255]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn srgb_endpoints() {
        assert_eq!(to_srgb8(0.0), 0);
        assert_eq!(to_srgb8(1.0), 255);
        assert_eq!(to_srgb8(0.5), 188);
    }

    #[test]
    fn facing_light_is_brighter() {
        let l = [Light::default()];
        let a = shade([0.5; 3], l[0].direction, [0.0, 0.0, 1.0], &l);
        let b = shade([0.5; 3], [0.0, 0.0, -1.0], [0.0, 0.0, 1.0], &l);
        assert!(a[0] > b[0]);
        assert!((b[0] - 0.5 * AMBIENT).abs() < 1e-12);
    }
}
