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
    let (mut t, mut tol) = (a, a);
    for k in 0..K {
        let (a, b, fa, fb) = (a[k], b[k], fa[k], fb[k]);
        t[k] = W::select(fb.gt(fa), a - fa * (b - a) / (fb - fa), half * (a + b));
        let tol_b = W::splat(1e-13) * (W::splat(1.0) + b.abs());
        let tol_e = W::splat(eps * 1e-3);
        tol[k] = W::select(tol_b.gt(tol_e), tol_b, tol_e);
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
            let close = inside & step.abs().le(tol[k]);
            let done = stop | close;
            out[k] = W::select(live[k] & done, W::select(stop, hi[k], tn), out[k]);
            live[k] = live[k] & !done;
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
        return (pv, terms.each_ref());
    }
    let pv0 = lanes::<W, P>(shared, p[0]);
    let mut pv = [pv0; K];
    for k in 1..K {
        pv[k] = lanes::<W, P>(shared, p[k]);
    }
    for k in 0..K {
        let rl = ray_lanes::<W, P>(shared, p[k]);
        let d = P.then_some(&rl.d);
        let t = terms[k].write(Terms::new(shared, &pv[k], d));
        t.load(shared, &pv[k], d);
        if P {
            rays[k].write(rl);
        }
    }
    // SAFETY: every slot is written just above, and `MaybeUninit<T>` has `T`'s layout.
    let terms: &'t [Terms<W>; K] = unsafe { &*(terms as *const _ as *const [Terms<W>; K]) };
    (pv, terms.each_ref())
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
    let (pv, tr) = lanes_and_terms::<W, K, P>(shared, p, &mut terms, &mut rls);
    let (mut s0, mut s1, mut fa, mut fb) = ([zero; K], [zero; K], [zero; K], [zero; K]);
    let (mut inside, mut todo) = ([zero.lt(zero); K], [zero.lt(zero); K]);
    for k in 0..K {
        (s0[k], s1[k]) = (pv[k].s0, pv[k].s1);
        fa[k] = tr[k].value(s0[k]);
        fb[k] = tr[k].value(s1[k]);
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
