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
///
/// Near a simple root Newton's error after a step s is about `K s²`, and each step is about
/// the previous one's error: `K ≈ |s| / s_prev²`, so the next step is predicted at `|s|³ /
/// s_prev²`. A step (the second Newton step on, not one after a bisection) whose predicted
/// successor, four times over, is at most [`converged`]'s bound ends the refinement without
/// the evaluation that would confirm it; so does a step of at most the tolerance, as before. A
/// step of at most the tolerance that cannot move t (it lands on the bracket's end t just
/// became) ends it at t.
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
    // A quarter of `converged`'s bound, times the previous Newton step squared (none before
    // the first and after a bisection).
    let fine = 0.25 * converged(tol, b);
    let mut q = 0.0;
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
        let small = step.abs() <= tol;
        let s2 = step * step;
        if tn > lo && tn < hi {
            if small || step.abs() * s2 <= q {
                return tn;
            }
            q = fine * s2;
            t = tn;
        } else {
            if small {
                return t;
            }
            q = 0.0;
            t = 0.5 * (lo + hi);
        }
    }
    hi
}

/// The relative error at which [`refine_with`] accepts a Newton step unconfirmed ([`converged`]):
/// far below the f32 depths' relative resolution (6e-8).
pub(crate) const FINE: f64 = 1e-10;

/// The predicted error at which [`refine_with`] accepts a Newton step unconfirmed: [`FINE`]` ·
/// (1 + |b|)`, or the tolerance `tol` where that is smaller.
#[inline(always)]
pub(crate) fn converged(tol: f64, b: f64) -> f64 {
    (FINE * (1.0 + b.abs())).min(tol)
}
