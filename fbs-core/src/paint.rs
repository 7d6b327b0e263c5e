//! Per-term colours: the albedo of a hit blends the colours of an object's terms by each
//! term's share of F' there.
//!
//! Each term contributes its positive part: the base F with the object's colour, each
//! perturbation `f_i R_i` with its own colour ([`crate::FreeForm::colors`]). The albedo is
//! `Σ w_t c_t / Σ w_t` with `w_t = max(term_t(X), 0)`; where no term is positive it is the
//! object's colour. A molecule's base is the constant `-c`, so its surface takes the colours
//! of the atoms that hold it up, blended smoothly where neighbouring atoms meet. Every backend
//! that draws per-term colours, and the exact reference, use this arithmetic.

use glam::DVec3;

/// The running blend of a hit's terms.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Paint {
    weight: f64,
    rgb: [f64; 3],
}

impl Paint {
    /// A blend holding the base term (value `base` at the hit, the object's colour `color`).
    #[inline]
    pub fn new(base: f64, color: DVec3) -> Self {
        let mut p = Paint {
            weight: 0.0,
            rgb: [0.0; 3],
        };
        p.add(base, color);
        p
    }

    /// Add a term of value `value` at the hit and colour `color` (only a positive value
    /// counts).
    #[inline]
    pub fn add(&mut self, value: f64, color: DVec3) {
        if value > 0.0 && value.is_finite() {
            self.weight += value;
            for (a, c) in self.rgb.iter_mut().zip(color.to_array()) {
                *a += value * c;
            }
        }
    }

    /// Add a perturbation `f max(Q, 0)³` given its form factor and Q at the hit.
    #[inline]
    pub fn add_q(&mut self, f: f64, q: f64, color: DVec3) {
        if q > 0.0 {
            self.add(f * q * q * q, color);
        }
    }

    /// The blended albedo, or `fallback` where no term is positive.
    #[inline]
    pub fn albedo(&self, fallback: DVec3) -> DVec3 {
        if self.weight > 0.0 && self.weight.is_finite() {
            let k = 1.0 / self.weight;
            DVec3::new(self.rgb[0] * k, self.rgb[1] * k, self.rgb[2] * k)
        } else {
            fallback
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shares_weight_the_colours() {
        let mut p = Paint::new(-0.05, DVec3::from_array([0.5; 3]));
        p.add(3.0, DVec3::from_array([1.0, 0.0, 0.0]));
        p.add(1.0, DVec3::from_array([0.0, 0.0, 1.0]));
        p.add(-2.0, DVec3::from_array([0.0, 1.0, 0.0]));
        assert_eq!(
            p.albedo(DVec3::from_array([0.5; 3])).to_array(),
            [0.75, 0.0, 0.25]
        );
        // Nothing positive: the object's colour.
        let q = Paint::new(-1.0, DVec3::from_array([0.5; 3]));
        assert_eq!(
            q.albedo(DVec3::from_array([0.2, 0.3, 0.4])).to_array(),
            [0.2, 0.3, 0.4]
        );
        // A positive base counts with the object's colour.
        let mut b = Paint::new(1.0, DVec3::from_array([0.0, 1.0, 0.0]));
        b.add_q(1.0, 1.0, DVec3::from_array([1.0, 0.0, 0.0]));
        b.add_q(5.0, -1.0, DVec3::from_array([0.0, 0.0, 1.0]));
        assert_eq!(
            b.albedo(DVec3::from_array([0.0; 3])).to_array(),
            [0.5, 0.5, 0.0]
        );
    }
}
