//! Polynomials of degree <= 6 in one variable and their real roots on an interval.
//!
//! Along a ray every quadric is a quadratic in t, so a free form restricted to the ray is, between
//! the breakpoints where a perturbing quadric changes sign, a polynomial of degree <= 6. Its real
//! roots are isolated by the classical derivative recursion: the roots of `p'` cut the interval
//! into pieces on which `p` is monotone, so each piece holds at most one root, bracketed by a sign
//! change and finished by a safeguarded Newton iteration (bisection whenever Newton leaves the
//! bracket or stalls). Nothing here depends on the backends' enclosures.

/// Highest degree handled.
pub const MAX_DEGREE: usize = 6;

/// `Σ c[k] s^k`, k = 0..=6.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Poly {
    /// Coefficients, constant first.
    pub c: [f64; MAX_DEGREE + 1],
}

impl Poly {
    /// The quadratic `a s² + b s + c`.
    pub fn quadratic(a: f64, b: f64, c: f64) -> Self {
        let mut p = Poly::default();
        p.c[0] = c;
        p.c[1] = b;
        p.c[2] = a;
        p
    }

    /// Add `f · (a s² + b s + c)³`.
    pub fn add_cube(&mut self, f: f64, a: f64, b: f64, c: f64) {
        // q² = a² s⁴ + 2ab s³ + (b² + 2ac) s² + 2bc s + c²
        let q2 = [c * c, 2.0 * b * c, b * b + 2.0 * a * c, 2.0 * a * b, a * a];
        let q = [c, b, a];
        for (i, &u) in q2.iter().enumerate() {
            for (j, &v) in q.iter().enumerate() {
                self.c[i + j] += f * u * v;
            }
        }
    }

    /// Degree (of the highest non-zero coefficient; 0 for constants and the zero polynomial).
    pub fn degree(&self) -> usize {
        (0..=MAX_DEGREE)
            .rev()
            .find(|&k| self.c[k] != 0.0)
            .unwrap_or(0)
    }

    /// Value at s (Horner).
    #[inline]
    pub fn eval(&self, s: f64) -> f64 {
        let mut v = 0.0;
        for k in (0..=MAX_DEGREE).rev() {
            v = v * s + self.c[k];
        }
        v
    }

    /// Value and first derivative at s.
    #[inline]
    pub fn eval_d(&self, s: f64) -> (f64, f64) {
        let mut v = 0.0;
        let mut d = 0.0;
        for k in (0..=MAX_DEGREE).rev() {
            d = d * s + v;
            v = v * s + self.c[k];
        }
        (v, d)
    }

    /// The derivative.
    pub fn derivative(&self) -> Poly {
        let mut p = Poly::default();
        for k in 1..=MAX_DEGREE {
            p.c[k - 1] = k as f64 * self.c[k];
        }
        p
    }

    /// A bound on `|p(s) - p(0)|` for `|s| <= h`: `Σ_{k>=1} |c_k| h^k`.
    pub fn variation_bound(&self, h: f64) -> f64 {
        let mut v = 0.0;
        for k in (1..=MAX_DEGREE).rev() {
            v = (v + self.c[k].abs()) * h;
        }
        v
    }

    /// The real roots in `[lo, hi]` where `p` changes sign or is exactly zero, ascending, written to
    /// `out`; returns how many. Roots of even multiplicity (touching zero without a sign change)
    /// are found only where rounding makes the value exactly 0 or flips its sign.
    pub fn roots_in(&self, lo: f64, hi: f64, out: &mut [f64; MAX_DEGREE + 2]) -> usize {
        let n = self.degree();
        match n {
            0 => 0,
            1 => {
                let r = -self.c[0] / self.c[1];
                if lo <= r && r <= hi {
                    out[0] = r;
                    1
                } else {
                    0
                }
            }
            _ => {
                let mut crit = [0.0; MAX_DEGREE + 2];
                let k = self.derivative().roots_in(lo, hi, &mut crit);
                let mut count = 0;
                let mut x0 = lo;
                let mut v0 = self.eval(lo);
                if v0 == 0.0 {
                    out[0] = lo;
                    count = 1;
                }
                for &x1 in crit[..k].iter().chain(std::iter::once(&hi)) {
                    if x1 <= x0 || count == out.len() {
                        continue;
                    }
                    let v1 = self.eval(x1);
                    if v1 == 0.0 {
                        if count == 0 || out[count - 1] != x1 {
                            out[count] = x1;
                            count += 1;
                        }
                    } else if v0 != 0.0 && (v0 < 0.0) != (v1 < 0.0) {
                        out[count] = self.solve(x0, x1, v0 < 0.0);
                        count += 1;
                    }
                    x0 = x1;
                    v0 = v1;
                }
                count
            }
        }
    }

    /// The root in `[a, b]`, where the sign changes once (`neg_at_a`: p(a) < 0).
    fn solve(&self, mut a: f64, mut b: f64, neg_at_a: bool) -> f64 {
        let mut x = 0.5 * (a + b);
        let mut last_width = b - a;
        for _ in 0..200 {
            let (v, d) = self.eval_d(x);
            if v == 0.0 {
                return x;
            }
            if (v < 0.0) == neg_at_a {
                a = x;
            } else {
                b = x;
            }
            let width = b - a;
            if width <= 2.0 * f64::EPSILON * a.abs().max(b.abs()).max(1e-300) {
                return 0.5 * (a + b);
            }
            let newton = x - v / d;
            let step_ok = d != 0.0 && newton > a && newton < b;
            if step_ok && (newton - x).abs() <= 1e-15 * x.abs().max(1.0) {
                return newton;
            }
            // Newton inside the bracket while the bracket keeps shrinking fast; else bisect.
            x = if step_ok && width < 0.75 * last_width {
                newton
            } else {
                0.5 * (a + b)
            };
            last_width = width;
        }
        x
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn from_roots(roots: &[f64], lead: f64) -> Poly {
        let mut p = Poly::default();
        p.c[0] = lead;
        for &r in roots {
            let mut q = Poly::default();
            for k in 0..MAX_DEGREE {
                q.c[k + 1] += p.c[k];
                q.c[k] -= r * p.c[k];
            }
            p = q;
        }
        p
    }

    #[test]
    fn sextic_roots() {
        let roots = [-0.9, -0.31, 0.0001, 0.2, 0.57, 0.93];
        let p = from_roots(&roots, -3.0);
        let mut out = [0.0; MAX_DEGREE + 2];
        let n = p.roots_in(-1.0, 1.0, &mut out);
        assert_eq!(n, 6);
        for (a, b) in out[..n].iter().zip(roots) {
            assert!((a - b).abs() < 1e-13, "{a} vs {b}");
        }
        assert_eq!(p.roots_in(0.3, 0.5, &mut out), 0);
        assert_eq!(p.roots_in(0.15, 0.58, &mut out), 2);
    }

    #[test]
    fn cube_expansion() {
        let mut p = Poly::quadratic(0.5, -1.0, 0.25);
        p.add_cube(7.0, -1.2, 0.3, 0.04);
        for s in [-1.0, -0.2, 0.0, 0.4, 1.3] {
            let q: f64 = -1.2 * s * s + 0.3 * s + 0.04;
            let want = 0.5 * s * s - s + 0.25 + 7.0 * q.powi(3);
            assert!((p.eval(s) - want).abs() < 1e-12);
        }
        assert_eq!(p.degree(), 6);
    }

    #[test]
    fn double_root_is_not_a_crossing() {
        let p = from_roots(&[0.25, 0.25], 1.0);
        let mut out = [0.0; MAX_DEGREE + 2];
        let n = p.roots_in(-1.0, 1.0, &mut out);
        // the touch may or may not be reported (exact zero at the critical point), never twice
        assert!(n <= 1);
    }
}
