//! The 1D search of one ray's segment (see the module notes of [`crate::ray`]).

use fbs_core::bound::{Counters, Interval, QuadricBound};
use fbs_core::{FlatScene, Op, Ray};

use crate::hit::{active_gradient, hit_at, Hit};
use crate::roots::refine_with;

use super::terms::RayFn;

/// Reused buffers of [`search_segments`].
#[derive(Default)]
pub struct SearchScratch {
    stack: Vec<(f64, f64)>,
    vals: Vec<f64>,
    /// Whether a fresh search of one object's ray first tests F for monotone over the whole
    /// segment ([`monotone_along`]), as its cell asks (set for each cell searched).
    pub ray_slopes: bool,
}

/// Search a ray (terms already loaded) for its first hit over the pending segments `segs`, the
/// last to be searched first (the search keeps its own that way), none of them enclosed yet.
#[allow(clippy::too_many_arguments)]
pub fn search_segments<B: QuadricBound, T: RayFn>(
    scene: &FlatScene,
    program: &[Op],
    ray: &Ray,
    terms: &mut T,
    active: &[u32],
    segs: &[(f64, f64)],
    eps: f64,
    counters: &mut Counters,
    scratch: &mut SearchScratch,
) -> Option<Hit> {
    let SearchScratch { stack, vals, .. } = scratch;
    stack.clear();
    stack.extend_from_slice(segs);
    let per = terms.count();
    // Ends: a segment longer than `eps` (at least the frame's `crate::roots::depth_step`, so
    // its midpoint lies strictly inside) is split in two, a shorter one is decided here, so the
    // segments form a binary tree at most `log2((s1 - s0) / eps)` deep.
    while let Some((a, b)) = stack.pop() {
        counters.cells += 1;
        counters.terms += per;
        let tc = 0.5 * (a + b);
        let w = 0.5 * (b - a);
        let (v, d) = terms.enclose::<B>(tc, w);
        if v.hi < 0.0 {
            continue;
        }
        if v.lo > 0.0 {
            return Some(hit_at(scene, program, ray, a, active, vals));
        }
        if d.lo > 0.0 || d.hi < 0.0 {
            let fa = terms.eval(a);
            if fa.0 >= 0.0 {
                return Some(hit_at(scene, program, ray, a, active, vals));
            }
            let fb = terms.eval(b);
            if fb.0 < 0.0 {
                continue;
            }
            let t = refine_with(|t| terms.eval(t), a, b, fa.0, fb.0, eps);
            return Some(hit_at(scene, program, ray, t, active, vals));
        }
        if b - a <= eps {
            let fa = terms.eval(a);
            if fa.0 >= 0.0 {
                return Some(hit_at(scene, program, ray, a, active, vals));
            }
            let fm = terms.eval(tc);
            if fm.0 >= 0.0 {
                let t = refine_with(|t| terms.eval(t), a, tc, fa.0, fm.0, eps);
                return Some(hit_at(scene, program, ray, t, active, vals));
            }
            let fb = terms.eval(b);
            if fb.0 >= 0.0 {
                let t = refine_with(|t| terms.eval(t), tc, b, fm.0, fb.0, eps);
                return Some(hit_at(scene, program, ray, t, active, vals));
            }
            // Possible surface: ambiguous at the finest level without a sign change. A hit only
            // if the surface comes within epsilon of the ray (a tangency); otherwise the
            // enclosure was merely loose here and the search goes on.
            let (t, v) = if fa.0 >= fm.0 && fa.0 >= fb.0 {
                (a, fa.0)
            } else if fm.0 >= fb.0 {
                (tc, fm.0)
            } else {
                (b, fb.0)
            };
            let peak = fa.1 >= 0.0 && fb.1 <= 0.0;
            // No root if the mean-value bound from the samples and the derivative enclosure
            // proves F < 0 on both halves (a ray that passes near a surface without meeting it).
            let margin = 64.0 * f64::EPSILON * (1.0 + fa.0.abs().max(fm.0.abs()).max(fb.0.abs()));
            if mean_value_max(a, tc, fa.0, fm.0, d) < -margin
                && mean_value_max(tc, b, fm.0, fb.0, d) < -margin
            {
                continue;
            }
            if peak && within(scene, program, ray, t, v, active, vals, eps) {
                return Some(hit_at(scene, program, ray, t, active, vals));
            }
            continue;
        }
        stack.push((tc, b));
        stack.push((a, tc));
    }
    None
}

/// An upper bound of F on `[a, b]` from its values at the ends and an enclosure `d` of F' over
/// the segment (mean value theorem): `F(t) <= min(F(a) + d.hi (t - a), F(b) + d.lo (t - b))`,
/// maximised over t.
fn mean_value_max(a: f64, b: f64, fa: f64, fb: f64, d: Interval) -> f64 {
    let up = |t: f64| (fa + d.hi * (t - a)).min(fb + d.lo * (t - b));
    let slope = d.hi - d.lo;
    let t = if slope > 0.0 {
        ((fb - fa + d.hi * a - d.lo * b) / slope).clamp(a, b)
    } else {
        a
    };
    up(t).max(up(a)).max(up(b))
}

/// Whether the surface comes within `eps` of the ray near parameter t, where F(t) = `value`
/// < 0: the first-order distance estimate `|F| / |∇F|` of the active operand.
#[allow(clippy::too_many_arguments)]
fn within(
    scene: &FlatScene,
    program: &[Op],
    ray: &Ray,
    t: f64,
    value: f64,
    active: &[u32],
    vals: &mut Vec<f64>,
    eps: f64,
) -> bool {
    let (_, g) = active_gradient(scene, program, ray.at(t), active, vals);
    let len = g.length();
    value.abs() <= eps * len
}

/// `x` where `x > y`, else `y` (the lanes' select, the same for NaN).
#[inline(always)]
fn gt_or(x: f64, y: f64) -> f64 {
    if x > y {
        x
    } else {
        y
    }
}

/// `x` where `x < y`, else `y`.
#[inline(always)]
fn lt_or(x: f64, y: f64) -> f64 {
    if x < y {
        x
    } else {
        y
    }
}

/// `v max(w - k v², 0)²`.
#[inline(always)]
fn peak_fn(w: f64, k: f64, v: f64) -> f64 {
    let q = gt_or(w - k * v * v, 0.0);
    v * q * q
}

/// Whether F' excludes zero along one ray over `[s0, s1]`, F the base quadratic `base` plus
/// `f max(Q, 0)³` for each `(Q, f)` of `perts` (a one-object function along the ray), from
/// each term's exact slope range along the ray; false where a Q opens upwards along it.
///
/// A Q with leading coefficient `a = -k < 0` is `W - k v²` along the ray, `v = t* - t` (t* its
/// vertex, W its largest value), and the slope of its term is `6 f k · v max(W - k v², 0)²`:
/// odd in v, on `v >= 0` rising from 0 to its peak at `√(W / 5k)` and falling back to 0 where
/// the support ends. Its range over the segment's `[v0, v1]` is therefore exact from the values
/// at the ends and at the peak where that lies inside. The base's slope is linear: spanned by
/// its ends. The sum of the ranges, widened by a relative 10⁻⁹ of the sum of their magnitudes
/// against rounding, bounds F'; the segment enclosures of the 1D search bound the sum of the
/// terms over a whole segment at once instead, much looser over the long first segments.
/// `crate::packet::search::monotone_lanes` is this test lane by lane, operation for operation.
pub fn monotone_along(
    base: &fbs_core::RayQuadratic,
    perts: &[(fbs_core::RayQuadratic, f64)],
    s0: f64,
    s1: f64,
) -> bool {
    let (d0, d1) = (base.deriv(s0), base.deriv(s1));
    let mut lo = lt_or(d0, d1);
    let mut hi = gt_or(d0, d1);
    let mut mag = gt_or(lo.abs(), hi.abs());
    for (q, f) in perts {
        if q.a.is_nan() || q.a >= 0.0 {
            return false;
        }
        let k = -q.a;
        let r = 1.0 / (k + k);
        let ts = q.b * r;
        let w = q.c + 0.5 * q.b * ts;
        if w.is_nan() || w <= 0.0 {
            continue;
        }
        let (v0, v1) = (ts - s1, ts - s0);
        // √(W / 5k); off by rounding, the peak's value is off by its square only.
        let peak = (0.4 * w * r).sqrt();
        let (h0, h1) = (peak_fn(w, k, v0), peak_fn(w, k, v1));
        // The range's lower end: the negative side's peak (mirrored onto v >= 0), or the
        // smaller end where v stays positive.
        let neg_lo = gt_or(-v1, 0.0);
        let tl = if v0 < 0.0 {
            -peak_fn(w, k, lt_or(gt_or(peak, neg_lo), -v0))
        } else {
            lt_or(h0, h1)
        };
        // Its upper end: the positive side's peak, or the larger end where v stays negative.
        let pos_lo = gt_or(v0, 0.0);
        let th = if v1 > 0.0 {
            peak_fn(w, k, lt_or(gt_or(peak, pos_lo), v1))
        } else {
            gt_or(h1, h0)
        };
        let s = 6.0 * f * k;
        let (x, y) = (s * tl, s * th);
        let (a, b) = if s >= 0.0 { (x, y) } else { (y, x) };
        lo += a;
        hi += b;
        mag += gt_or(a.abs(), b.abs());
    }
    let m = 1e-9 * mag + f64::MIN_POSITIVE;
    lo - m > 0.0 || hi + m < 0.0
}
