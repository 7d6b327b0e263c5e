//! The monotone packets: F is proven monotone along every ray of the cell, so the signs at
//! the ends of each ray's segment decide and a sign change is refined by safeguarded Newton
//! ([`crate::roots::refine_with`], lane by lane).

use std::mem::MaybeUninit;

use super::hits::finish_p;
use super::lanes::{Packet, Resolved, Shared};
use super::terms::{lanes, persp_lanes, ray_lanes, RayLanes, Terms, PV};
use super::v4::V4;
use super::v8::V8;
use super::wide::Wide;

/// [`crate::roots::refine_with`] lane by lane on the lanes of `todo` (brackets `[a, b]` with
/// `f(a) = fa < 0 <= f(b) = fb`), the lanes iterating together until each has returned; for
/// `K` packets at once, each with its own terms, brackets and lanes, doing the same
/// operations as alone (the same results), their iterations interleaved. An iteration is a
/// chain of dependent steps (the terms' sum, the Newton division, the next point), so one
/// packet leaves most of the core's units idle; two independent chains fill them.
#[inline(always)]
pub(super) fn refine_n<W: Wide, const K: usize>(
    terms: [&Terms<W>; K],
    a: [W; K],
    b: [W; K],
    fa: [W; K],
    fb: [W; K],
    eps: f64,
    todo: [W::M; K],
) -> [W; K] {
    // Loops, not closures, over the packets: a closure is compiled without the vector
    // features of the function it is written in, and its intrinsics would not inline.
    let zero = W::splat(0.0);
    let half = W::splat(0.5);
    let (mut lo, mut hi) = (a, b);
    let (mut t, mut tol, mut fine, mut q) = (a, a, a, a);
    for k in 0..K {
        let (a, b, fa, fb) = (a[k], b[k], fa[k], fb[k]);
        t[k] = W::select(fb.gt(fa), a - fa * (b - a) / (fb - fa), half * (a + b));
        let tol_b = W::splat(1e-13) * (W::splat(1.0) + b.abs());
        let tol_e = W::splat(eps * 1e-3);
        tol[k] = W::select(tol_b.gt(tol_e), tol_b, tol_e);
        // A quarter of `crate::roots::converged` (`refine_with`'s `fine`).
        let c = W::splat(crate::roots::FINE) * (W::splat(1.0) + b.abs());
        fine[k] = W::splat(0.25) * W::select(c.lt(tol[k]), c, tol[k]);
        q[k] = zero;
    }
    let mut out = b;
    let mut live = todo;
    for _ in 0..100 {
        let mut any = 0;
        for m in live {
            any |= W::bits(m);
        }
        if any == 0 {
            return out;
        }
        for k in 0..K {
            if W::bits(live[k]) == 0 {
                continue;
            }
            let (f, df) = terms[k].eval(t[k]);
            let up = f.ge(zero);
            hi[k] = W::select(up, t[k], hi[k]);
            lo[k] = W::select(up, lo[k], t[k]);
            let stop = f.eq(zero) | (hi[k] - lo[k]).le(tol[k]);
            let step = W::select(df.ne(zero), f / df, W::splat(f64::INFINITY));
            let tn = t[k] - step;
            let inside = tn.gt(lo[k]) & tn.lt(hi[k]);
            let small = step.abs().le(tol[k]);
            let s2 = step * step;
            // The predicted next step against `fine` (`crate::roots::refine_with`).
            let quick = (step.abs() * s2).le(q[k]);
            // Done: a zero, a short bracket, a small step (to tn inside the bracket, else at t)
            // or a quick one (inside).
            let done = stop | small | (inside & quick);
            let res = W::select(stop, hi[k], W::select(inside, tn, t[k]));
            out[k] = W::select(live[k] & done, res, out[k]);
            live[k] = live[k] & !done;
            q[k] = W::select(inside, fine[k] * s2, zero);
            t[k] = W::select(inside, tn, half * (lo[k] + hi[k]));
        }
    }
    // Lanes still iterating after 100 steps return their upper bracket end.
    for k in 0..K {
        out[k] = W::select(live[k], hi[k], out[k]);
    }
    out
}

/// The monotone solve: per lane the signs at the segment's ends decide, a sign change is refined
/// by safeguarded Newton (`crate::tile`'s monotone cells).
#[inline(always)]
pub(super) fn monotone_body<W: Wide, const P: bool>(
    shared: &Shared,
    p: &Packet,
    out: &mut Resolved,
) {
    monotone_n::<W, 1, P>(shared, [p], [out]);
}

/// The lanes of `K` packets of one surface and their terms, built in `terms` (a [`Terms`] is a
/// kilobyte or more: written where it stays). Loops, not closures (see `refine_n`). Under the
/// perspective camera (`P`) the rays' lanes gathered for the terms are kept in `rays` for the
/// hit records ([`ray_lanes_of`]); the orthographic kernels leave it unwritten.
#[inline(always)]
pub(super) fn lanes_and_terms<'t, W: Wide, const K: usize, const P: bool>(
    shared: &Shared,
    p: [&Packet; K],
    terms: &'t mut [MaybeUninit<Terms<W>>; K],
    rays: &mut [MaybeUninit<RayLanes<W>>; K],
) -> ([PV<W>; K], [&'t Terms<W>; K]) {
    let (pv, tr, _) = lanes_terms_ends::<W, K, P, false>(shared, p, terms, rays);
    (pv, tr)
}

/// The packets' lanes, their terms and their values at the segments' ends
/// ([`lanes_terms_ends`]).
type LanesTermsEnds<'t, W, const K: usize> = ([PV<W>; K], [&'t Terms<W>; K], [(W, W); K]);

/// [`lanes_and_terms`], with `ENDS` also each packet's [`Terms::value`] at the ends of its
/// lanes' segments, `(value(s0), value(s1))` (else zeros); along the orthographic rays they
/// are summed as the terms are formed ([`Terms::load_ortho`]).
#[inline(always)]
pub(super) fn lanes_terms_ends<'t, W: Wide, const K: usize, const P: bool, const ENDS: bool>(
    shared: &Shared,
    p: [&Packet; K],
    terms: &'t mut [MaybeUninit<Terms<W>>; K],
    rays: &mut [MaybeUninit<RayLanes<W>>; K],
) -> LanesTermsEnds<'t, W, K> {
    if P {
        // The perspective camera's lanes: each ray read once for both.
        let (pv0, rl0) = persp_lanes::<W>(shared, p[0]);
        let mut pv = [pv0; K];
        for k in 0..K {
            let rl = if k == 0 {
                rl0
            } else {
                let (pvk, rl) = persp_lanes::<W>(shared, p[k]);
                pv[k] = pvk;
                rl
            };
            let t = terms[k].write(Terms::new(shared, &pv[k], Some(&rl.d)));
            t.load(shared, &pv[k], Some(&rl.d));
            rays[k].write(rl);
        }
        // SAFETY: every slot is written just above, and `MaybeUninit<T>` has `T`'s layout.
        let terms: &'t [Terms<W>; K] = unsafe { &*(terms as *const _ as *const [Terms<W>; K]) };
        let zero = W::splat(0.0);
        let mut ends = [(zero, zero); K];
        if ENDS {
            for k in 0..K {
                // Two passes, not `Terms::values2`'s one: the fused loop's branches are
                // mispredicted more often here than the two loops' are.
                ends[k] = (terms[k].value(pv[k].s0), terms[k].value(pv[k].s1));
            }
        }
        return (pv, terms.each_ref(), ends);
    }
    let pv0 = lanes::<W, P>(shared, p[0]);
    let mut pv = [pv0; K];
    for k in 1..K {
        pv[k] = lanes::<W, P>(shared, p[k]);
    }
    for k in 0..K {
        terms[k].write(Terms::new(shared, &pv[k], None));
    }
    // SAFETY: every slot is written just above (its perturbations by `load_ortho` below, as
    // by `Terms::load`), and `MaybeUninit<T>` has `T`'s layout.
    let terms: &'t mut [Terms<W>; K] = unsafe { &mut *(terms as *mut _ as *mut [Terms<W>; K]) };
    let ends = Terms::load_ortho::<K, ENDS>(terms, shared, &pv);
    let terms: &'t [Terms<W>; K] = terms;
    (pv, terms.each_ref(), ends)
}

/// Packet `p`'s rays' lanes for its hit records: those [`lanes_and_terms`] kept in `kept`
/// under the perspective camera, formed again from their constants for the orthographic rays
/// (so that those kernels hold no more than their constants across the solve).
#[inline(always)]
pub(super) fn ray_lanes_of<W: Wide, const P: bool>(
    shared: &Shared,
    p: &Packet,
    kept: &MaybeUninit<RayLanes<W>>,
) -> RayLanes<W> {
    if P {
        // SAFETY: `lanes_and_terms` writes every packet's under the perspective camera.
        unsafe { kept.assume_init() }
    } else {
        ray_lanes::<W, P>(shared, p)
    }
}

/// [`monotone_body`] of `K` packets of one surface at once ([`refine_n`]: their refinements
/// interleaved, and their hit records one after the other, independent work for the core).
#[inline(always)]
pub(super) fn monotone_n<W: Wide, const K: usize, const P: bool>(
    shared: &Shared,
    p: [&Packet; K],
    out: [&mut Resolved; K],
) {
    // Loops, not closures (see `refine_n`).
    let zero = W::splat(0.0);
    let mut terms = [const { MaybeUninit::uninit() }; K];
    let mut rls = [const { MaybeUninit::uninit() }; K];
    let (pv, tr, ends) = lanes_terms_ends::<W, K, P, true>(shared, p, &mut terms, &mut rls);
    let (mut s0, mut s1, mut fa, mut fb) = ([zero; K], [zero; K], [zero; K], [zero; K]);
    let (mut inside, mut todo) = ([zero.lt(zero); K], [zero.lt(zero); K]);
    for k in 0..K {
        (s0[k], s1[k]) = (pv[k].s0, pv[k].s1);
        (fa[k], fb[k]) = ends[k];
        inside[k] = fa[k].ge(zero);
        todo[k] = !inside[k] & fb[k].ge(zero);
    }
    let r = refine_n(tr, s0, s1, fa, fb, shared.eps, todo);
    for (k, out) in out.into_iter().enumerate() {
        let hit = inside[k] | todo[k];
        // No lane hits (every ray misses the surface in the cell): no record to form, the
        // hit bits are all that is read of it.
        if W::bits(hit) == 0 {
            out.hit = 0;
            continue;
        }
        let t = W::select(todo[k], r[k], s0[k]);
        let rl = ray_lanes_of::<W, P>(shared, p[k], &rls[k]);
        finish_p::<W, P>(shared, &pv[k], &rl, hit, t, out);
    }
}

#[target_feature(enable = "avx2")]
pub(super) fn monotone_avx2<const P: bool>(shared: &Shared, p: &Packet, out: &mut Resolved) {
    monotone_body::<V4, P>(shared, p, out)
}

#[target_feature(enable = "avx512f,avx2")]
pub(super) fn monotone_avx512<const P: bool>(shared: &Shared, p: &Packet, out: &mut Resolved) {
    monotone_body::<V8, P>(shared, p, out)
}

#[target_feature(enable = "avx2")]
pub(super) fn monotone2_avx2<const P: bool>(
    shared: &Shared,
    p: [&Packet; 2],
    out: [&mut Resolved; 2],
) {
    monotone_n::<V4, 2, P>(shared, p, out)
}

#[target_feature(enable = "avx512f,avx2")]
pub(super) fn monotone2_avx512<const P: bool>(
    shared: &Shared,
    p: [&Packet; 2],
    out: [&mut Resolved; 2],
) {
    monotone_n::<V8, 2, P>(shared, p, out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::packet::lanes::MAX_LANES;
    use crate::packet::terms::Along;
    use crate::ray::ONE_OBJECT_MAX;
    use crate::roots::{converged, refine_with};
    use fbs_core::builtin::SplitMix64;

    /// One lane's terms as plain numbers: the base's `(a, b, c)` and each perturbation's
    /// `(a, b, c, f)`.
    struct Lane {
        base: [f64; 3],
        perts: Vec<[f64; 4]>,
    }

    impl Lane {
        /// [`Terms::eval`]'s operations on one lane.
        fn eval(&self, t: f64) -> (f64, f64) {
            let [a, b, c] = self.base;
            let (mut v, mut d) = ((a * t + b) * t + c, 2.0 * a * t + b);
            for &[a, b, c, f] in &self.perts {
                let x = (a * t + b) * t + c;
                if x > 0.0 {
                    v += f * x * x * x;
                    d += 3.0 * f * x * x * (2.0 * a * t + b);
                }
            }
            (v, d)
        }
    }

    /// A random lane: an increasing base line through zero inside `[s0, s1]`, and up to
    /// [`ONE_OBJECT_MAX`] sphere-shaped perturbations (concave quadratics) of either sign that
    /// are positive on part of the segment or all of it.
    fn lane(g: &mut SplitMix64, n: usize, s0: f64, s1: f64) -> Lane {
        let root = g.range(s0, s1);
        let slope = g.range(0.5, 20.0);
        let curv = g.range(-1.0, 1.0);
        let b = slope - 2.0 * curv * root;
        let base = [curv, b, -((curv * root + b) * root)];
        let perts = (0..n)
            .map(|_| {
                let k = g.range(0.5, 4.0);
                let m = g.range(s0 - 0.3, s1 + 0.3);
                let w = g.range(-0.2, 0.5);
                // w - k (t - m)² = -k t² + 2 k m t + (w - k m²)
                [-k, 2.0 * k * m, w - k * m * m, g.range(-0.5, 0.5)]
            })
            .collect();
        Lane { base, perts }
    }

    /// `lanes` as the packets' [`Terms`] (each lane's perturbation `i` in slot `i`; lanes with
    /// fewer perturbations get ones that are never positive).
    fn terms<W: Wide>(lanes: &[Lane]) -> Terms<W> {
        let col = |f: &dyn Fn(&Lane) -> f64| {
            let mut v = [0.0; MAX_LANES];
            for (k, l) in lanes.iter().enumerate() {
                v[k] = f(l);
            }
            W::from_lanes(&v)
        };
        let n = lanes.iter().map(|l| l.perts.len()).max().unwrap_or(0);
        let pert = |l: &Lane, i: usize| l.perts.get(i).copied().unwrap_or([-1.0, 0.0, -1.0, 1.0]);
        let mut t = Terms {
            base: Along {
                a: col(&|l| l.base[0]),
                a2: col(&|l| 2.0 * l.base[0]),
                b: col(&|l| l.base[1]),
                c: col(&|l| l.base[2]),
            },
            perts: [const { MaybeUninit::uninit() }; ONE_OBJECT_MAX],
            n,
        };
        for i in 0..n {
            let q = Along {
                a: col(&|l| pert(l, i)[0]),
                a2: col(&|l| 2.0 * pert(l, i)[0]),
                b: col(&|l| pert(l, i)[1]),
                c: col(&|l| pert(l, i)[2]),
            };
            t.perts[i].write((q, col(&|l| pert(l, i)[3]), col(&|l| 3.0 * pert(l, i)[3])));
        }
        t
    }

    /// The root of a lane's F on `[lo, hi]` (`F(lo) < 0 <= F(hi)`), bisected to adjacent
    /// doubles: its smallest double with `F >= 0`.
    fn bisected(l: &Lane, mut lo: f64, mut hi: f64) -> f64 {
        loop {
            let m = 0.5 * (lo + hi);
            if m <= lo || m >= hi {
                return hi;
            }
            if l.eval(m).0 >= 0.0 {
                hi = m;
            } else {
                lo = m;
            }
        }
    }

    /// What [`check`] found: lanes refined, their Newton results beyond `converged`'s bound.
    #[derive(Default)]
    struct Found {
        lanes: usize,
        coarse: usize,
    }

    /// `refine_n` of two packets on `W`'s lanes against `refine_with` lane by lane on the same
    /// terms: the same bits in every lane that has a sign change, each within the tolerance of
    /// the root (and counted where beyond `converged`'s bound).
    #[inline(always)]
    fn check<W: Wide>(g: &mut SplitMix64, eps: f64, found: &mut Found) {
        let mut packets = Vec::new();
        for _ in 0..2 {
            let s0 = g.range(-2.0, 3.0);
            let s1 = s0 + g.range(1e-4, 0.3);
            let n = (g.next_u64() % (ONE_OBJECT_MAX as u64 + 1)) as usize;
            let ls: Vec<Lane> = (0..W::N).map(|_| lane(g, n, s0, s1)).collect();
            packets.push((s0, s1, ls));
        }
        let tr: Vec<Terms<W>> = packets.iter().map(|(_, _, ls)| terms::<W>(ls)).collect();
        let zero = W::splat(0.0);
        let (mut a, mut b, mut fa, mut fb, mut todo) = (
            [zero; 2],
            [zero; 2],
            [zero; 2],
            [zero; 2],
            [zero.lt(zero); 2],
        );
        for k in 0..2 {
            let (s0, s1, _) = &packets[k];
            (a[k], b[k]) = (W::splat(*s0), W::splat(*s1));
            (fa[k], fb[k]) = tr[k].values2(a[k], b[k]);
            todo[k] = fa[k].lt(zero) & fb[k].ge(zero);
        }
        let got = refine_n::<W, 2>([&tr[0], &tr[1]], a, b, fa, fb, eps, todo);
        for k in 0..2 {
            let (s0, s1, ls) = &packets[k];
            let (fa, fb, got) = (fa[k].to_lanes(), fb[k].to_lanes(), got[k].to_lanes());
            for (j, l) in ls.iter().enumerate() {
                if W::bits(todo[k]) >> j & 1 == 0 {
                    continue;
                }
                assert_eq!(
                    l.eval(*s0).0.to_bits(),
                    fa[j].to_bits(),
                    "lane {j}: F at s0"
                );
                let want = refine_with(|t| l.eval(t), *s0, *s1, fa[j], fb[j], eps);
                assert_eq!(got[j].to_bits(), want.to_bits(), "lane {j} of [{s0}, {s1}]");
                let tol = (eps * 1e-3).max(crate::roots::RESOLUTION * (1.0 + s1.abs()));
                let err = (got[j] - bisected(l, *s0, *s1)).abs();
                assert!(err <= tol, "lane {j} of [{s0}, {s1}]: error {err:e}");
                found.lanes += 1;
                found.coarse += (err > converged(tol, *s1)) as usize;
            }
        }
    }

    #[target_feature(enable = "avx2")]
    fn check4(g: &mut SplitMix64, eps: f64, found: &mut Found) {
        check::<V4>(g, eps, found)
    }

    #[target_feature(enable = "avx512f,avx2")]
    fn check8(g: &mut SplitMix64, eps: f64, found: &mut Found) {
        check::<V8>(g, eps, found)
    }

    /// The packets' Newton refinement (two packets interleaved) gives `refine_with`'s bits in
    /// every lane, on random terms, segments and depth precisions, at each width this CPU has;
    /// its results are within the tolerance of the root, and all but a few within
    /// `converged`'s bound (the steps accepted unconfirmed are that close).
    #[test]
    fn packet_newton_is_the_scalar_one() {
        let mut g = SplitMix64(41);
        let mut found = Found::default();
        for i in 0..3000 {
            let eps = [1e-3, 1e-5, 1e-8][i % 3];
            // SAFETY (both): called only where the CPU has the features.
            if is_x86_feature_detected!("avx2") {
                unsafe { check4(&mut g, eps, &mut found) };
            }
            if is_x86_feature_detected!("avx512f") && is_x86_feature_detected!("avx2") {
                unsafe { check8(&mut g, eps, &mut found) };
            }
        }
        if !is_x86_feature_detected!("avx2") {
            return;
        }
        assert!(found.lanes > 10_000, "{} lanes refined", found.lanes);
        assert!(
            found.coarse * 1000 <= found.lanes,
            "{} of {} lanes beyond converged's bound",
            found.coarse,
            found.lanes
        );
    }
}
