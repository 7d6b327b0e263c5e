//! Built-in scenes (docs/scene-format.md, "Built-in scenes"): `sphere`, `paper-N` and `bumps-N`.
//!
//! Both families draw from one fixed generator ([`SplitMix64`], seed given below), so the same
//! name is the same scene on every machine.
//!
//! **`paper-N`** (the benchmark family of the paper's charts): the base is the ellipsoid with
//! radii (0.7, 0.55, 0.5) at the origin. Perturbation i draws, in this order, a direction
//! (z = U(-1, 1), φ = U(0, 2π)), a radius jitter j = U(0.8, 1.2) and a sign s (bump when
//! U(0, 1) < 0.5, else dent). Its centre c is the point of the ellipsoid surface in that
//! direction; its quadric is the sphere `ρ² - |X - c|²` with `ρ = j · min(0.3, sqrt(2 A / (π N)))`
//! (A the ellipsoid's area, so about two supports cover each surface point whatever N is); its
//! form factor is `f = ±0.25 ρ |∇F(c)| / ρ⁶`, a bump or dent of height about a quarter of its
//! radius. Seed `0x00F0_5EED_0000_0001`.
//!
//! **`bumps-N`** (the overlapping worst case): the sphere `0.64 - |X|²` with perturbations
//! `Q_i = r_i² - |X - c_i|²`; perturbation i draws a direction (z, φ as above), a distance
//! `0.8 + U(-0.05, 0.05)`, `r_i = U(0.15, 0.30)` and `A_i = U(0.05, 0.20)`; `f_i = ±A_i / r_i⁶`
//! with signs alternating, + first. Seed `0x00F0_5EED_0000_0002`.

use crate::model::{FreeForm, Object, Perturbation, Scene};
use glam::DVec3;

use crate::quadric::Quadric;

/// The largest N of `paper-N` and `bumps-N`.
pub const MAX_N: usize = 100_000;

/// Names and one-line descriptions of the built-in scenes.
pub const LIST: &[(&str, &str)] = &[
    ("sphere", "0.64 - x^2 - y^2 - z^2: the sphere of radius 0.8"),
    (
        "paper-N",
        "N = 0..100000: ellipsoid with N non-overlapping bumps and dents (the paper's charts)",
    ),
    (
        "bumps-N",
        "N = 0..100000: sphere of radius 0.8 with N overlapping bumps and dents (peer comparisons)",
    ),
];

/// The fixed pseudo-random generator of the built-in scenes (SplitMix64).
#[derive(Clone, Debug)]
pub struct SplitMix64(pub u64);

impl SplitMix64 {
    /// Next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in [0, 1).
    pub fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
    /// Uniform in [a, b).
    pub fn range(&mut self, a: f64, b: f64) -> f64 {
        a + (b - a) * self.unit()
    }
    /// Uniform direction on the unit sphere (draws z, then φ).
    pub fn direction(&mut self) -> DVec3 {
        let z = self.range(-1.0, 1.0);
        let phi = self.range(0.0, std::f64::consts::TAU);
        let r = (1.0 - z * z).max(0.0).sqrt();
        DVec3::new(r * phi.cos(), r * phi.sin(), z)
    }
}

/// The built-in scene of this name, or `None`. N above [`MAX_N`] gives `None`.
pub fn by_name(name: &str) -> Option<Scene> {
    if name == "sphere" {
        return Some(sphere());
    }
    let parse_n = |s: &str| -> Option<usize> {
        if s.is_empty() || !s.bytes().all(|b| b.is_ascii_digit()) || s.len() > 6 {
            return None;
        }
        s.parse().ok().filter(|n| *n <= MAX_N)
    };
    if let Some(n) = name.strip_prefix("paper-") {
        return parse_n(n).map(paper);
    }
    if let Some(n) = name.strip_prefix("bumps-") {
        return parse_n(n).map(bumps);
    }
    None
}

/// Whether a name looks like a built-in family member with an out-of-range or malformed N.
pub fn family_hint(name: &str) -> Option<String> {
    for fam in ["paper-", "bumps-"] {
        if name.starts_with(fam) {
            return Some(format!(
                "built-in `{fam}N` takes an integer N from 0 to {MAX_N}"
            ));
        }
    }
    None
}

/// `sphere`: `0.64 - x² - y² - z²`.
pub fn sphere() -> Scene {
    Scene::new(
        "sphere",
        vec![Object::new(FreeForm::new(Quadric::sphere(
            DVec3::ZERO,
            0.8,
        )))],
    )
}

/// Radii of the `paper-N` base ellipsoid.
pub const PAPER_RADII: DVec3 = DVec3::new(0.7, 0.55, 0.5);

/// `paper-N` (see the module docs for the generator).
pub fn paper(n: usize) -> Scene {
    let r = PAPER_RADII;
    let base = Quadric::ellipsoid(DVec3::ZERO, r);
    // Knud Thomsen's approximation of the ellipsoid's area.
    let p = 1.6075f64;
    let area = 4.0
        * std::f64::consts::PI
        * (((r[0] * r[1]).powf(p) + (r[0] * r[2]).powf(p) + (r[1] * r[2]).powf(p)) / 3.0)
            .powf(1.0 / p);
    let rho_n = (2.0 * area / (std::f64::consts::PI * n.max(1) as f64))
        .sqrt()
        .min(0.3);
    let mut rng = SplitMix64(0x00F0_5EED_0000_0001);
    let mut form = FreeForm::new(base);
    for _ in 0..n {
        let u = rng.direction();
        let jitter = rng.range(0.8, 1.2);
        let bump = rng.unit() < 0.5;
        let k =
            1.0 / ((u[0] / r[0]).powi(2) + (u[1] / r[1]).powi(2) + (u[2] / r[2]).powi(2)).sqrt();
        let c = u * k;
        let rho = jitter * rho_n;
        let height = 0.25 * rho * base.grad(c).length();
        let f = if bump { height } else { -height } / rho.powi(6);
        form.perturbations.push(Perturbation {
            quadric: Quadric::sphere(c, rho),
            form_factor: f,
        });
    }
    let mut o = Object::new(form);
    o.name = Some("body".into());
    Scene::new(format!("paper-{n}"), vec![o])
}

/// `bumps-N` (see the module docs for the generator).
pub fn bumps(n: usize) -> Scene {
    let mut rng = SplitMix64(0x00F0_5EED_0000_0002);
    let mut form = FreeForm::new(Quadric::sphere(DVec3::ZERO, 0.8));
    for i in 0..n {
        let u = rng.direction();
        let dist = 0.8 + rng.range(-0.05, 0.05);
        let r = rng.range(0.15, 0.30);
        let a = rng.range(0.05, 0.20);
        let f = if i % 2 == 0 { a } else { -a } / r.powi(6);
        let c = u * dist;
        form.perturbations.push(Perturbation {
            quadric: Quadric::sphere(c, r),
            form_factor: f,
        });
    }
    let mut o = Object::new(form);
    o.name = Some("body".into());
    o.color = DVec3::new(0.45, 0.6, 0.85);
    Scene::new(format!("bumps-{n}"), vec![o])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_resolve() {
        assert!(by_name("sphere").is_some());
        assert_eq!(by_name("paper-16").unwrap().perturbation_count(), 16);
        assert_eq!(by_name("bumps-0").unwrap().perturbation_count(), 0);
        assert!(by_name("paper-100001").is_none());
        assert!(by_name("paper-").is_none());
        assert!(by_name("paper-+3").is_none());
        assert!(by_name("nope").is_none());
    }

    #[test]
    fn deterministic() {
        assert_eq!(paper(64), paper(64));
        assert_eq!(bumps(64), bumps(64));
    }

    #[test]
    fn paper_bumps_stay_inside_view_volume() {
        let s = paper(1);
        let p = &s.objects[0].form.perturbations[0];
        assert!(p.form_factor.is_finite());
        // the ellipsoid surface point plus a bump of a quarter of the largest radius stays well inside [-1, 1]^3
        assert!(PAPER_RADII
            .to_array()
            .iter()
            .all(|r| r + 0.25 * 0.3 * 1.2 < 1.0));
    }
}
