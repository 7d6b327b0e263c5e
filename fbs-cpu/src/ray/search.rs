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
    let SearchScratch { stack, vals } = scratch;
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
