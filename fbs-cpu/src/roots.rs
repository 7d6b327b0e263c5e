//! Roots along one ray: the closed-form first root of a quadratic and safeguarded Newton on a
//! bracket. Every CPU path that ends a ray at a root goes through these two (the packets repeat
//! their operations lane by lane).
//!
//! **How every loop along a ray ends.** A bisection of a ray's depth (the tiles' depth splits,
//! the 1D search's segments, the march's bracket) stops at a length of at least
//! [`RESOLUTION`]` · (1 + |t|)`, about 450 units in the last place of t, so its midpoints lie
//! strictly inside and each split halves what is left: at most `log2(range / step)` levels,
//! fewer than 50 for any depth range f64 holds ([`depth_step`]). Newton's iterations here are
//! at most 100, its tolerance on the same floor.

/// The relative resolution of depths: `RESOLUTION · (1 + |t|)` is far above the spacing of f64
/// values near t (2.2e-16 t) and far below any depth precision the scene format allows
/// (1e-12 and up, at depths up to about 1e3); only frames seen from far away (depths of 1e5
/// and more) are resolved more coarsely than their epsilon.
pub(crate) const RESOLUTION: f64 = 1e-13;

/// The finest depth step of a frame whose rays end by `t_far`: the view's `eps`, raised to
/// [`RESOLUTION`]` · (1 + t_far)` where f64 cannot resolve it (see the module notes).
pub(crate) fn depth_step(eps: f64, t_far: f64) -> f64 {
    eps.max(RESOLUTION * (1.0 + t_far.abs()))
}

/// The smallest t in `[t0, t1]` with `a t² + b t + c >= 0`.
pub(crate) fn first_nonnegative(a: f64, b: f64, c: f64, t0: f64, t1: f64) -> Option<f64> {
    if (a * t0 + b) * t0 + c >= 0.0 {
        return Some(t0);
    }
    let scale = a.abs().max(b.abs()).max(c.abs());
    let root = if a.abs() <= 1e-14 * scale {
        // Linear: increasing crosses zero at -c/b.
        if b > 0.0 {
            -c / b
        } else {
            return None;
        }
    } else {
        let disc = b * b - 4.0 * a * c;
        if disc < 0.0 {
            return None;
        }
        let sq = disc.sqrt();
        let q = -0.5 * (b + if b >= 0.0 { sq } else { -sq });
        let (mut r0, mut r1) = if q != 0.0 { (q / a, c / q) } else { (0.0, 0.0) };
        if r0 > r1 {
            std::mem::swap(&mut r0, &mut r1);
        }
        // Negative at t0: the set {q >= 0} starts at the first root after t0.
        if r0 > t0 {
            r0
        } else if r1 > t0 {
            r1
        } else {
            return None;
        }
    };
    (root <= t1).then_some(root.max(t0))
}

/// Safeguarded Newton on a bracket `[a, b]` with `f(a) = fa < 0 <= f(b) = fb`, from any
/// evaluation of value and derivative at t; returns the root.
#[inline]
pub fn refine_with(
    mut eval: impl FnMut(f64) -> (f64, f64),
    a: f64,
    b: f64,
    fa: f64,
    fb: f64,
    eps: f64,
) -> f64 {
    let (mut lo, mut hi) = (a, b);
    let mut t = if fb > fa {
        a - fa * (b - a) / (fb - fa)
    } else {
        0.5 * (a + b)
    };
    // Far below the depth precision, and never below what f64 resolves.
    let tol = (eps * 1e-3).max(RESOLUTION * (1.0 + b.abs()));
    // At most 100 iterations (each either a Newton step inside the bracket or a bisection).
    for _ in 0..100 {
        let (f, df) = eval(t);
        if f >= 0.0 {
            hi = t;
        } else {
            lo = t;
        }
        if f == 0.0 || hi - lo <= tol {
            return hi;
        }
        let step = if df != 0.0 { f / df } else { f64::INFINITY };
        let tn = t - step;
        if tn > lo && tn < hi {
            if step.abs() <= tol {
                return tn;
            }
            t = tn;
        } else {
            t = 0.5 * (lo + hi);
        }
    }
    hi
}
