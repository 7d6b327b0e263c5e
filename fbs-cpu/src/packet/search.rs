//! The packets' 1D searches: the rays of a packet go down one tree of segments together, each
//! segment enclosed lane by lane ([`fbs_core::bound::SegmentSum`]'s operations) for the lanes
//! whose own search visits it, in the scalar search's order ([`crate::ray::search_segments`]).

use std::mem::MaybeUninit;

use super::hits::finish_p;
use super::lanes::{Packet, Resolved, Shared};
use super::monotone::{lanes_and_terms, ray_lanes_of, refine_n};
use super::terms::Terms;
use super::v4::V4;
use super::v8::V8;
use super::wide::Wide;

/// `axis_range` of `fbs_core::bound` (the exact range of `a d² + g d` over `[-h, h]`) lane
/// by lane, as `(lo, hi)`.
#[inline(always)]
pub(super) fn axis_range<W: Wide>(a: W, g: W, h: W) -> (W, W) {
    let zero = W::splat(0.0);
    let lin = g.abs() * h;
    let sq = a * h * h;
    let (lo, hi) = (sq - lin, sq + lin);
    let vertex = a.ne(zero) & g.abs().lt(W::splat(2.0) * a.abs() * h);
    let v = g.neg() * g / (W::splat(4.0) * a);
    let up = a.gt(zero);
    (
        W::select(vertex & up, v, lo),
        W::select(vertex & !up, v, hi),
    )
}

/// `Interval::scale(k)` lane by lane.
#[inline(always)]
pub(super) fn scale<W: Wide>(lo: W, hi: W, k: W) -> (W, W) {
    let (a, b) = (k * lo, k * hi);
    let neg = k.lt(W::splat(0.0));
    (W::select(neg, b, a), W::select(neg, a, b))
}

/// `(k.min(0.0) * wk, k.max(0.0) * wk)` lane by lane (NaN gives 0, as `f64::min`/`max`).
#[inline(always)]
pub(super) fn even<W: Wide>(k: W, wk: W) -> (W, W) {
    let zero = W::splat(0.0);
    (
        W::select(k.lt(zero), k, zero) * wk,
        W::select(k.gt(zero), k, zero) * wk,
    )
}

/// The Taylor method's enclosures of value and derivative over the segment `[tc - w, tc + w]`
/// of every lane ([`fbs_core::bound::SegmentSum`] with `TaylorMethod`: the base and the
/// perturbations positive over the whole segment summed as one polynomial of degree 6 in
/// `t - tc`, the others added by their ranges), operation for operation, as
/// `((value lo, hi), (derivative lo, hi))`: those of the lanes of mask `m`, the others'
/// left unspecified.
#[inline(always)]
pub(super) fn segment_sum<W: Wide>(terms: &Terms<W>, tc: f64, w: f64, m: u32) -> ((W, W), (W, W)) {
    let zero = W::splat(0.0);
    let (t, ww) = (W::splat(tc), W::splat(w));
    let q = &terms.base;
    // SegmentPoly::quadratic
    let mut p = [
        (q.a * t + q.b) * t + q.c,
        q.a2 * t + q.b,
        q.a,
        zero,
        zero,
        zero,
        zero,
    ];
    let (mut vl, mut vh, mut dl, mut dh) = (zero, zero, zero, zero);
    let all = (1u32 << W::N) - 1;
    for slot in &terms.perts[..terms.n] {
        // SAFETY: the first n slots are written by `load`.
        let (q, f, f3) = unsafe { slot.assume_init_ref() };
        // SegmentSum::add: the term's range (quadratic_taylor) decides how it is added.
        let c = (q.a * t + q.b) * t + q.c;
        let b = q.a2 * t + q.b;
        // `axis_range(q.a, b, ww)`: where Q opens downwards in every lane (a sphere-shaped
        // term's, a constant of the term: a branch taken the same way at every visit), its
        // low end is never the vertex; `2 |a| h` is `|2a h|`, formed once for both uses.
        let k = (q.a2 * ww).abs();
        let (el, eh) = if W::bits(q.a.lt(zero)) == all {
            let lin = b.abs() * ww;
            let sq = q.a * ww * ww;
            let vertex = b.abs().lt(k);
            let v = b.neg() * b / (W::splat(4.0) * q.a);
            (c + (sq - lin), c + W::select(vertex, v, sq + lin))
        } else {
            let (rl, rh) = axis_range(q.a, b, ww);
            (c + rl, c + rh)
        };
        let live = eh.gt(zero);
        let whole = live & el.gt(zero);
        let part = live & !whole;
        // A term is added to a lane's polynomial (`whole`) or to its ranges (`part`) or not at
        // all; what no lane of `m` takes is not formed (the selects would keep those lanes'
        // sums as they are; the other lanes' are not read). Deep in a search most terms reach
        // none of the packet's segments.
        let (any_whole, any_part) = (W::bits(whole) & m != 0, W::bits(part) & m != 0);
        if !any_whole && !any_part {
            continue;
        }
        let f = *f;
        if any_whole {
            add_cube(&mut p, whole, f, q.a, b, c);
        }
        if !any_part {
            continue;
        }
        // The ranges of a term whose support ends inside the segment.
        let (l, h) = (el.max0(), eh.max0());
        let (cl, ch) = scale(l * l * l, h * h * h, f);
        vl = W::select(part, vl + cl, vl);
        vh = W::select(part, vh + ch, vh);
        let (ol, oh) = (b - k, b + k);
        let (l2, h2) = (l * l, h * h);
        let ml = W::select(ol.lt(zero), h2, l2) * ol;
        let mh = W::select(oh.gt(zero), h2, l2) * oh;
        let (sl, sh) = scale(ml, mh, *f3);
        dl = W::select(part, dl + sl, dl);
        dh = W::select(part, dh + sh, dh);
    }
    segment_range(&p, w, m, (vl, vh), (dl, dh))
}

/// `SegmentPoly::add_cube(f, a, b, c)` in the lanes of `whole`: `f (a s² + b s + c)³` added
/// to the polynomial `p` in `s = t - tc`.
#[inline(always)]
fn add_cube<W: Wide>(p: &mut [W; 7], whole: W::M, f: W, a: W, b: W, c: W) {
    let two = W::splat(2.0);
    let q4 = a * a;
    let q3 = two * a * b;
    let q2 = b * b + two * a * c;
    let q1 = two * b * c;
    let q0 = c * c;
    p[6] = W::select(whole, p[6] + f * (q4 * a), p[6]);
    p[5] = W::select(whole, p[5] + f * (q4 * b + q3 * a), p[5]);
    p[4] = W::select(whole, p[4] + f * (q4 * c + q3 * b + q2 * a), p[4]);
    p[3] = W::select(whole, p[3] + f * (q3 * c + q2 * b + q1 * a), p[3]);
    p[2] = W::select(whole, p[2] + f * (q2 * c + q1 * b + q0 * a), p[2]);
    p[1] = W::select(whole, p[1] + f * (q1 * c + q0 * b), p[1]);
    p[0] = W::select(whole, p[0] + f * (q0 * c), p[0]);
}

/// `SegmentPoly::range` of the polynomial `p` over `[-w, w]`, plus the ranges `(vl, vh)` and
/// derivative ranges `(dl, dh)` of the terms added apart, as in [`segment_sum`]: the value
/// bounds of the lanes of `m` (the range by the ends where the derivative excludes zero, else
/// the bound; each formed only where one of those lanes takes it).
#[inline(always)]
fn segment_range<W: Wide>(
    p: &[W; 7],
    w: f64,
    m: u32,
    (vl, vh): (W, W),
    (dl, dh): (W, W),
) -> ((W, W), (W, W)) {
    let zero = W::splat(0.0);
    let two = W::splat(2.0);
    let ww = W::splat(w);
    // SegmentPoly::range
    let (w2, w3) = (w * w, w * w * w);
    let w4 = w2 * w2;
    let w5 = w4 * w;
    let (w3v, w4v, w5v, w6v) = (W::splat(w3), W::splat(w4), W::splat(w5), W::splat(w3 * w3));
    let (xl, xh) = axis_range(W::splat(3.0) * p[3], two * p[2], ww);
    let d3 = (W::splat(4.0) * p[4]).abs() * w3v;
    let (d4l, d4h) = even(W::splat(5.0) * p[5], w4v);
    let d5 = (W::splat(6.0) * p[6]).abs() * w5v;
    let derl = p[1] + xl - d3 + d4l - d5;
    let derh = p[1] + xh + d3 + d4h + d5;
    let mono = derl.gt(zero) | derh.lt(zero);
    // Only the lanes of `m` are read: the form none of them takes is not formed.
    let mono_m = W::bits(mono) & m;
    // Functions, not closures (a closure is compiled without the kernel's vector features).
    let ws = [w3v, w4v, w5v, w6v];
    let (pl, ph) = if mono_m == m {
        poly_ends(p, ww)
    } else if mono_m == 0 {
        poly_bound(p, ww, ws)
    } else {
        let ((ml, mh), (bl, bh)) = (poly_ends(p, ww), poly_bound(p, ww, ws));
        (W::select(mono, ml, bl), W::select(mono, mh, bh))
    };
    ((pl + vl, ph + vh), (derl + dl, derh + dh))
}

/// The range of the monotone polynomial `p` over `[-w, w]`: its values at the ends, lower
/// first (`SegmentPoly::range` where the derivative excludes zero).
#[inline(always)]
fn poly_ends<W: Wide>(p: &[W; 7], ww: W) -> (W, W) {
    let zero = W::splat(0.0);
    let at = |s: W| p.iter().rev().fold(zero, |acc, c| acc * s + *c);
    let (ea, eb) = (at(ww.neg()), at(ww));
    // f64::min / max: the other operand where one is NaN.
    let ml = W::select(ea.lt(eb) | eb.ne(eb), ea, eb);
    let mh = W::select(ea.gt(eb) | eb.ne(eb), ea, eb);
    (ml, mh)
}

/// `SegmentPoly::range`'s bound of `p` over `[-w, w]` where its derivative may vanish, `ws`
/// the powers `w³` to `w⁶`.
#[inline(always)]
fn poly_bound<W: Wide>(p: &[W; 7], ww: W, [w3v, w4v, w5v, w6v]: [W; 4]) -> (W, W) {
    let (yl, yh) = axis_range(p[2], p[1], ww);
    let o3 = p[3].abs() * w3v;
    let o5 = p[5].abs() * w5v;
    let (e4l, e4h) = even(p[4], w4v);
    let (e6l, e6h) = even(p[6], w6v);
    let bl = p[0] + yl - o3 + e4l - o5 + e6l;
    let bh = p[0] + yh + o3 + e4h + o5 + e6h;
    (bl, bh)
}

/// `x` where `x > y`, else `y`, lane by lane (`crate::ray::search`'s `gt_or`).
#[inline(always)]
fn gt_or<W: Wide>(x: W, y: W) -> W {
    W::select(x.gt(y), x, y)
}

/// `x` where `x < y`, else `y`, lane by lane.
#[inline(always)]
fn lt_or<W: Wide>(x: W, y: W) -> W {
    W::select(x.lt(y), x, y)
}

/// `v max(w - k v², 0)²` lane by lane.
#[inline(always)]
fn peak_fn<W: Wide>(w: W, k: W, v: W) -> W {
    let q = gt_or(w - k * v * v, W::splat(0.0));
    v * q * q
}

/// The lanes whose F' excludes zero along their ray over `[s0, s1]` by each term's exact
/// slope range along the ray ([`crate::ray::monotone_along`] lane by lane, operation for
/// operation, the terms in the same order): a lane where some term's Q opens upwards along
/// its ray is not one of them.
#[inline(always)]
pub(super) fn monotone_lanes<W: Wide>(terms: &Terms<W>, s0: f64, s1: f64) -> u32 {
    let zero = W::splat(0.0);
    let (a, b) = (W::splat(s0), W::splat(s1));
    let q = &terms.base;
    let (d0, d1) = (q.a2 * a + q.b, q.a2 * b + q.b);
    let mut lo = lt_or(d0, d1);
    let mut hi = gt_or(d0, d1);
    let mut mag = gt_or(lo.abs(), hi.abs());
    let mut ok = zero.le(zero);
    for slot in &terms.perts[..terms.n] {
        // SAFETY: the first n slots are written by `load`.
        let (q, f, _) = unsafe { slot.assume_init_ref() };
        ok = ok & q.a.lt(zero);
        let k = q.a.neg();
        let r = W::splat(1.0) / (k + k);
        let ts = q.b * r;
        let w = q.c + W::splat(0.5) * q.b * ts;
        let live = w.gt(zero);
        let (v0, v1) = (ts - b, ts - a);
        let peak = (W::splat(0.4) * w * r).sqrt();
        let (h0, h1) = (peak_fn(w, k, v0), peak_fn(w, k, v1));
        let neg_lo = gt_or(v1.neg(), zero);
        let tl = W::select(
            v0.lt(zero),
            peak_fn(w, k, lt_or(gt_or(peak, neg_lo), v0.neg())).neg(),
            lt_or(h0, h1),
        );
        let pos_lo = gt_or(v0, zero);
        let th = W::select(
            v1.gt(zero),
            peak_fn(w, k, lt_or(gt_or(peak, pos_lo), v1)),
            gt_or(h1, h0),
        );
        let s = W::splat(6.0) * *f * k;
        let (x, y) = (s * tl, s * th);
        let up = s.ge(zero);
        let (ta, tb) = (W::select(up, x, y), W::select(up, y, x));
        lo = W::select(live, lo + ta, lo);
        hi = W::select(live, hi + tb, hi);
        mag = W::select(live, mag + gt_or(ta.abs(), tb.abs()), mag);
    }
    let m = W::splat(1e-9) * mag + W::splat(f64::MIN_POSITIVE);
    W::bits(ok & ((lo - m).gt(zero) | (hi + m).lt(zero)))
}

/// Reused buffers of a packet's 1D search ([`search_n`]): the pending segments with the lanes
/// that need them, and the rays handed to the scalar search with their pending segments.
#[derive(Default)]
pub(crate) struct PacketSearch {
    stack: Vec<(f64, f64, u32)>,
    /// Per ray handed over: its lane and its pending segments `segs[start..end]` (the last
    /// to be searched first, as in [`crate::ray::search_segments`]).
    pub handed: Vec<(usize, usize, usize)>,
    pub segs: Vec<(f64, f64)>,
    /// Whether each lane's ray is first tested for a monotone F over the whole segment
    /// ([`monotone_lanes`]; the scalar searches' `crate::ray::SearchScratch::ray_slopes`).
    pub ray_slopes: bool,
}

/// The 1D search ([`crate::ray::search_segments`] with the Taylor method) of every lane over the
/// packet's segment `[s0, s1]`, the lanes going down one segment tree together: each segment
/// is enclosed for the lanes whose own search visits it (the lanes it left undecided in its
/// parent and that have no hit yet), in the scalar search's order, so each lane sees the
/// segments and decisions of its own search. A lane whose segment is still undecided at
/// epsilon (the scalar search's sampling of a possible surface) is handed over, with its
/// pending segments, to the scalar search. Returns the segments enclosed for the lanes (to
/// count), the hits in `out`.
#[inline(always)]
pub(super) fn search_body<W: Wide, const P: bool>(
    shared: &Shared,
    p: &Packet,
    out: &mut Resolved,
    sc: &mut PacketSearch,
) -> u64 {
    let [v] = search_n::<W, 1, P>(shared, [p], [out], [sc]);
    v
}

/// One packet's search in [`search_n`]: the lanes still searching, the hits so far, the
/// segments enclosed, and the roots to refine, one bracket `[ra, rb]` (with the values at its
/// ends) per lane of `refining`: a lane's sign change decides its hit (its search ends
/// there), so the refinement waits until the tree is done and refines the lanes of all the
/// segments at once (each lane's iterations the same as alone).
#[derive(Clone, Copy)]
pub(super) struct Searching<W: Wide> {
    live: u32,
    hit: u32,
    hit_t: W,
    visits: u64,
    ra: W,
    rb: W,
    rfa: W,
    rfb: W,
    refining: u32,
}

/// [`search_body`] of `K` packets of one surface at once: each packet goes down its own segment
/// tree as alone (the same segments, decisions and results), one segment of each per step, and
/// their refinements run together at the end ([`refine_n`]), independent chains of dependent
/// steps interleaved. Loops, not closures, over the packets (see `refine_n`).
#[inline(always)]
pub(super) fn search_n<W: Wide, const K: usize, const P: bool>(
    shared: &Shared,
    p: [&Packet; K],
    out: [&mut Resolved; K],
    sc: [&mut PacketSearch; K],
) -> [u64; K] {
    let zero = W::splat(0.0);
    let mut terms = [const { MaybeUninit::uninit() }; K];
    let mut rls = [const { MaybeUninit::uninit() }; K];
    let (pv, tr) = lanes_and_terms::<W, K, P>(shared, p, &mut terms, &mut rls);
    let mut st = [Searching {
        live: 0,
        hit: 0,
        hit_t: zero,
        visits: 0,
        ra: zero,
        rb: zero,
        rfa: zero,
        rfb: zero,
        refining: 0,
    }; K];
    for k in 0..K {
        let all = if p[k].n >= 32 {
            u32::MAX
        } else {
            (1u32 << p[k].n) - 1
        };
        let sc = &mut *sc[k];
        sc.stack.clear();
        sc.handed.clear();
        sc.segs.clear();
        // The halves first where the scalar search starts there (`TileRender::search_pixel`).
        let (s0, s1) = (p[k].s0, p[k].s1);
        if shared.split_root && s1 - s0 > shared.eps {
            let tm = 0.5 * (s0 + s1);
            sc.stack.push((tm, s1, all));
            sc.stack.push((s0, tm, all));
        } else {
            sc.stack.push((s0, s1, all));
        }
        (st[k].live, st[k].hit_t) = (all, pv[k].s0);
        (st[k].ra, st[k].rb) = (pv[k].s0, pv[k].s1);
        // The lanes whose F is monotone along their ray over the whole segment
        // ([`monotone_lanes`]) are decided there as the search decides a monotone segment,
        // each counted as one segment enclosed; the others search it.
        let mono = if sc.ray_slopes {
            monotone_lanes(tr[k], s0, s1) & all
        } else {
            0
        };
        if mono != 0 {
            decide_monotone(tr[k], &mut st[k], (s0, s1), mono);
            st[k].visits += mono.count_ones() as u64;
            st[k].live &= !mono;
        }
    }
    // Ends as the scalar search does (`crate::ray::search_segments`): a segment longer than
    // `eps` splits into halves strictly inside it, a shorter one decides or hands its lanes
    // over, so each packet's tree is at most `log2((s1 - s0) / eps)` deep.
    loop {
        // The next segment of each packet's search (one its live lanes visit).
        let mut seg = [None; K];
        let mut any = false;
        for k in 0..K {
            while let Some((a, b, m)) = sc[k].stack.pop() {
                let m = m & st[k].live;
                if m != 0 {
                    seg[k] = Some((a, b, m));
                    any = true;
                    break;
                }
            }
        }
        if !any {
            break;
        }
        let mut sums = [((zero, zero), (zero, zero)); K];
        for k in 0..K {
            if let Some((a, b, m)) = seg[k] {
                sums[k] = segment_sum(tr[k], 0.5 * (a + b), 0.5 * (b - a), m);
            }
        }
        for k in 0..K {
            if let Some(seg) = seg[k] {
                visit(shared, p[k], tr[k], sc[k], &mut st[k], seg, sums[k]);
            }
        }
    }
    let (mut ra, mut rb, mut rfa, mut rfb) = ([zero; K], [zero; K], [zero; K], [zero; K]);
    let mut todo = [zero.lt(zero); K];
    let mut refining = 0;
    for k in 0..K {
        (ra[k], rb[k], rfa[k], rfb[k]) = (st[k].ra, st[k].rb, st[k].rfa, st[k].rfb);
        todo[k] = W::from_bits(st[k].refining);
        refining |= st[k].refining;
    }
    // Many searches end without a sign change (no lane to refine): no refinement set up.
    let r = if refining != 0 {
        refine_n(tr, ra, rb, rfa, rfb, shared.eps, todo)
    } else {
        ra
    };
    let mut visits = [0; K];
    for (k, out) in out.into_iter().enumerate() {
        visits[k] = st[k].visits;
        // No lane hit (many searches end so): no record to form (see `monotone_n`).
        if st[k].hit == 0 {
            out.hit = 0;
            continue;
        }
        let hit_t = W::select(todo[k], r[k], st[k].hit_t);
        let rl = ray_lanes_of::<W, P>(shared, p[k], &rls[k]);
        finish_p::<W, P>(shared, &pv[k], &rl, W::from_bits(st[k].hit), hit_t, out);
    }
    visits
}

/// The decisions of [`search_n`] on segment `(a, b)` for the lanes of mask `m`, given its
/// enclosures `((value lo, hi), (derivative lo, hi))`: hits recorded (their roots to refine
/// kept in `st`), undecided lanes pushed as the two halves or, at epsilon, handed over.
#[inline(always)]
pub(super) fn visit<W: Wide>(
    shared: &Shared,
    p: &Packet,
    terms: &Terms<W>,
    sc: &mut PacketSearch,
    st: &mut Searching<W>,
    (a, b, m): (f64, f64, u32),
    ((vl, vh), (dl, dh)): ((W, W), (W, W)),
) {
    let zero = W::splat(0.0);
    let neg = vh.lt(zero);
    let pos = !neg & vl.gt(zero);
    let mono = !neg & !pos & (dl.gt(zero) | dh.lt(zero));
    let aw = W::splat(a);
    let mono_m = W::bits(mono) & m;
    let found = W::bits(pos) & m;
    st.hit_t = W::select(W::from_bits(found), aw, st.hit_t);
    st.hit |= found;
    st.live &= !found;
    if mono_m != 0 {
        decide_monotone(terms, st, (a, b), mono_m);
    }
    let undecided = m & !(W::bits(neg) | W::bits(pos) | mono_m);
    if undecided != 0 && b - a <= shared.eps {
        // The scalar search takes these lanes from this segment on (and counts it).
        st.visits += (m & !undecided).count_ones() as u64;
        for k in 0..p.n {
            if undecided >> k & 1 == 1 {
                let start = sc.segs.len();
                for &(sa, sb, sm) in &sc.stack {
                    if sm >> k & 1 == 1 {
                        sc.segs.push((sa, sb));
                    }
                }
                sc.segs.push((a, b));
                sc.handed.push((k, start, sc.segs.len()));
            }
        }
        st.live &= !undecided;
        return;
    }
    st.visits += m.count_ones() as u64;
    if undecided != 0 {
        let tc = 0.5 * (a + b);
        sc.stack.push((tc, b, undecided));
        sc.stack.push((a, tc, undecided));
    }
}

/// The lanes `mono` of segment `(a, b)`, along which F is monotone there: a lane inside at
/// `a` hits there, one that changes sign waits for its refinement on `[a, b]` (in `st`), the
/// others have no root in the segment.
#[inline(always)]
fn decide_monotone<W: Wide>(
    terms: &Terms<W>,
    st: &mut Searching<W>,
    (a, b): (f64, f64),
    mono: u32,
) {
    let zero = W::splat(0.0);
    let (aw, bw) = (W::splat(a), W::splat(b));
    let (fa, fb) = terms.values2(aw, bw);
    let inside = fa.ge(zero);
    let todo = W::from_bits(mono) & !inside & fb.ge(zero);
    if W::bits(todo) != 0 {
        st.ra = W::select(todo, aw, st.ra);
        st.rb = W::select(todo, bw, st.rb);
        st.rfa = W::select(todo, fa, st.rfa);
        st.rfb = W::select(todo, fb, st.rfb);
        st.refining |= W::bits(todo);
    }
    let found = mono & (W::bits(inside) | W::bits(todo));
    st.hit_t = W::select(W::from_bits(found), aw, st.hit_t);
    st.hit |= found;
    st.live &= !found;
}

#[target_feature(enable = "avx2")]
pub(super) fn search_avx2<const P: bool>(
    shared: &Shared,
    p: &Packet,
    out: &mut Resolved,
    sc: &mut PacketSearch,
) -> u64 {
    search_body::<V4, P>(shared, p, out, sc)
}

#[target_feature(enable = "avx512f,avx2")]
pub(super) fn search_avx512<const P: bool>(
    shared: &Shared,
    p: &Packet,
    out: &mut Resolved,
    sc: &mut PacketSearch,
) -> u64 {
    search_body::<V8, P>(shared, p, out, sc)
}

#[target_feature(enable = "avx2")]
pub(super) fn search2_avx2<const P: bool>(
    shared: &Shared,
    p: [&Packet; 2],
    out: [&mut Resolved; 2],
    sc: [&mut PacketSearch; 2],
) -> [u64; 2] {
    search_n::<V4, 2, P>(shared, p, out, sc)
}

#[target_feature(enable = "avx512f,avx2")]
pub(super) fn search2_avx512<const P: bool>(
    shared: &Shared,
    p: [&Packet; 2],
    out: [&mut Resolved; 2],
    sc: [&mut PacketSearch; 2],
) -> [u64; 2] {
    search_n::<V8, 2, P>(shared, p, out, sc)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::packet::lanes::MAX_LANES;
    use crate::packet::terms::Along;
    use fbs_core::builtin::SplitMix64;
    use fbs_core::glam::DVec3;
    use fbs_core::{FlatScene, RayQuadratic};

    /// One value per lane.
    type Lanes = [f64; MAX_LANES];
    /// A term's `a`, `2a`, `b`, `c` per lane.
    type AlongLanes = (Lanes, Lanes, Lanes, Lanes);

    /// A packet's terms from lane arrays: the base and each perturbation's `(a, 2a, b, c)` along
    /// the lanes' rays, with its form factor.
    fn terms_of<W: Wide>(base: AlongLanes, perts: &[(AlongLanes, Lanes)]) -> Terms<W> {
        let al = |(a, a2, b, c): AlongLanes| Along {
            a: W::from_lanes(&a),
            a2: W::from_lanes(&a2),
            b: W::from_lanes(&b),
            c: W::from_lanes(&c),
        };
        let mut t = Terms::<W> {
            base: al(base),
            perts: [const { MaybeUninit::uninit() }; crate::ray::ONE_OBJECT_MAX],
            n: perts.len(),
        };
        for (slot, (q, f)) in t.perts.iter_mut().zip(perts) {
            let f = W::from_lanes(f);
            slot.write((al(*q), f, W::splat(3.0) * f));
        }
        t
    }

    /// F' along one ray at t: the base's and every term's `3 f Q² Q'` where Q > 0.
    fn slope_at(base: &RayQuadratic, perts: &[(RayQuadratic, f64)], t: f64) -> f64 {
        let mut d = base.deriv(t);
        for (q, f) in perts {
            let x = q.eval(t);
            if x > 0.0 {
                d += 3.0 * f * x * x * q.deriv(t);
            }
        }
        d
    }

    /// [`segment_sum`] lane by lane is [`fbs_core::bound::SegmentSum`] with the Taylor method
    /// bit for bit, on four and eight lanes: terms opening downwards in every lane (the
    /// sphere-shaped form), terms of either sign of `a` lane by lane, and terms without
    /// support, over segments that hold a term's support whole, cut it or miss it.
    #[test]
    fn segment_sums_are_the_scalar_ones() {
        use fbs_core::bound::{QuadricBound, SegmentSum, TaylorMethod};
        fn packet<W: Wide>(
            base: AlongLanes,
            perts: &[(AlongLanes, Lanes)],
            tc: f64,
            w: f64,
        ) -> [Lanes; 4] {
            let t = terms_of::<W>(base, perts);
            let all = (1u32 << W::N) - 1;
            let ((vl, vh), (dl, dh)) = segment_sum(&t, tc, w, all);
            [vl, vh, dl, dh].map(W::to_lanes)
        }
        let mut widths = Vec::new();
        if is_x86_feature_detected!("avx2") {
            widths.push(4);
        }
        if is_x86_feature_detected!("avx512f") {
            widths.push(8);
        }
        let mut g = SplitMix64(41);
        let (mut whole, mut part) = (0, 0);
        for case in 0..3000 {
            let tc = g.range(0.5, 2.5);
            let w = 0.0005 * (1 << (g.next_u64() % 10)) as f64;
            let n = 1 + case % 7;
            // Per term: its kind, and for the downward ones a common k.
            let kinds: Vec<(u64, f64)> = (0..n)
                .map(|_| (g.next_u64() % 3, g.range(0.5, 40.0)))
                .collect();
            let mut rays = Vec::new();
            for _ in 0..MAX_LANES {
                let base = RayQuadratic {
                    a: g.range(-1.0, 1.0),
                    b: g.range(-2.0, 2.0),
                    c: g.range(-1.0, 1.0),
                };
                let perts: Vec<(RayQuadratic, f64)> = kinds
                    .iter()
                    .map(|&(kind, k)| {
                        // Support about tc, of radius up to a few half-widths.
                        let (m, r) = (tc + g.range(-3.0, 3.0) * w, g.range(0.0, 3.0) * w);
                        let q = match kind {
                            0 => RayQuadratic {
                                a: -k,
                                b: 2.0 * k * m,
                                c: k * (r * r - m * m),
                            },
                            1 => {
                                let a = g.range(-2.0, 2.0);
                                RayQuadratic {
                                    a,
                                    b: -2.0 * a * m,
                                    c: a * m * m + g.range(-1.0, 1.0) * w,
                                }
                            }
                            _ => RayQuadratic {
                                a: -k,
                                b: 2.0 * k * m,
                                c: -k * (m * m + r * r),
                            },
                        };
                        (q, g.range(-1.0, 1.0))
                    })
                    .collect();
                rays.push((base, perts));
            }
            let want: Vec<[f64; 4]> = rays
                .iter()
                .map(|(base, perts)| {
                    let mut s = SegmentSum::new::<TaylorMethod>(base, tc, w);
                    for (q, f) in perts {
                        let e = TaylorMethod::enclose_ray(q, tc, w);
                        whole += (e.lo > 0.0) as usize;
                        part += (e.hi > 0.0 && e.lo <= 0.0) as usize;
                        s.add::<TaylorMethod>(q, *f, tc, w);
                    }
                    let (v, d) = s.finish::<TaylorMethod>(w);
                    [v.lo, v.hi, d.lo, d.hi]
                })
                .collect();
            let lane = |f: &dyn Fn(usize) -> f64| -> Lanes { std::array::from_fn(f) };
            let along = |q: &dyn Fn(usize) -> RayQuadratic| {
                (
                    lane(&|k| q(k).a),
                    lane(&|k| 2.0 * q(k).a),
                    lane(&|k| q(k).b),
                    lane(&|k| q(k).c),
                )
            };
            let base = along(&|k| rays[k].0);
            let perts: Vec<_> = (0..n)
                .map(|j| (along(&|k| rays[k].1[j].0), lane(&|k| rays[k].1[j].1)))
                .collect();
            for &wd in &widths {
                let got = if wd == 4 {
                    packet::<V4>(base, &perts, tc, w)
                } else {
                    packet::<V8>(base, &perts, tc, w)
                };
                for (k, want) in want.iter().enumerate().take(wd) {
                    for i in 0..4 {
                        assert_eq!(
                            got[i][k].to_bits(),
                            want[i].to_bits(),
                            "case {case}, lane {k} of {wd}, bound {i}: {} vs {}",
                            got[i][k],
                            want[i]
                        );
                    }
                }
            }
        }
        // Both ways of adding a term are common.
        assert!(whole > 5000 && part > 5000, "{whole} whole, {part} cut");
    }

    /// The rays' slope test ([`crate::ray::monotone_along`]) on rays of `bumps-256` and
    /// `paper-1024` through their bumps, over segments of many lengths near the surface:
    /// where it says monotone, F' sampled densely along the segment has one sign; and the
    /// lanes' form ([`monotone_lanes`], four and eight lanes) gives the scalar answer in every
    /// lane (rays of different terms side by side, dead terms filling the shorter lists).
    #[test]
    fn ray_slopes_are_sound_and_lane_for_lane() {
        let mut g = SplitMix64(29);
        let (mut proven, mut cases) = (0, 0);
        for name in ["bumps-256", "paper-1024"] {
            let scene = FlatScene::lower(&fbs_core::builtin::by_name(name).unwrap()).unwrap();
            let base = &scene.objects[0].base;
            for _ in 0..400 {
                // MAX_LANES rays near one bump, each with the terms its line meets.
                let p = &scene.perts[g.next_u64() as usize % scene.perts.len()];
                let m = p.iso.as_ref().unwrap().m;
                // Segments about the bump's depth, from a few pixels' depth to a tenth of
                // the view volume.
                let len = 0.002 * (1 << (g.next_u64() % 7)) as f64;
                let s0 = 1.5 - m.z + g.range(-0.05, 0.05) - 0.5 * len;
                let s1 = s0 + len;
                let mut rays = Vec::new();
                for _ in 0..MAX_LANES {
                    let o = DVec3::new(m.x + g.range(-0.05, 0.05), m.y + g.range(-0.05, 0.05), 1.5);
                    let d = DVec3::NEG_Z;
                    let mut perts: Vec<(RayQuadratic, f64)> = scene
                        .perts
                        .iter()
                        .map(|p| (p.q.along(o, d), p.f))
                        .filter(|(q, _)| q.c - q.b * q.b / (4.0 * q.a) > 0.0)
                        .take(8)
                        .collect();
                    // A dead term (its Q negative along the whole line) fills the list.
                    let dead = RayQuadratic {
                        a: -1.0,
                        b: 0.0,
                        c: -1.0,
                    };
                    perts.resize(8, (dead, 1.0));
                    rays.push((base.along(o, d), perts));
                }
                let want: Vec<bool> = rays
                    .iter()
                    .map(|(b, ps)| crate::ray::monotone_along(b, ps, s0, s1))
                    .collect();
                for (k, (b, ps)) in rays.iter().enumerate() {
                    cases += 1;
                    if !want[k] {
                        continue;
                    }
                    proven += 1;
                    let d: Vec<f64> = (0..=400)
                        .map(|j| slope_at(b, ps, s0 + (s1 - s0) * j as f64 / 400.0))
                        .collect();
                    assert!(
                        d.iter().all(|&v| v > 0.0) || d.iter().all(|&v| v < 0.0),
                        "{name}: proven monotone on [{s0}, {s1}] but F' changes sign"
                    );
                }
                let lanes = |w: usize| -> u32 {
                    let lane = |f: &dyn Fn(usize) -> f64| {
                        let mut v = [0.0; MAX_LANES];
                        for (k, x) in v.iter_mut().enumerate().take(w) {
                            *x = f(k);
                        }
                        v
                    };
                    let along = |q: &dyn Fn(usize) -> RayQuadratic| {
                        (
                            lane(&|k| q(k).a),
                            lane(&|k| 2.0 * q(k).a),
                            lane(&|k| q(k).b),
                            lane(&|k| q(k).c),
                        )
                    };
                    fn build<W: Wide>(
                        base: AlongLanes,
                        perts: &[(AlongLanes, Lanes)],
                        s0: f64,
                        s1: f64,
                    ) -> u32 {
                        monotone_lanes(&terms_of::<W>(base, perts), s0, s1)
                    }
                    let base = along(&|k| rays[k].0);
                    let perts: Vec<_> = (0..8)
                        .map(|j| (along(&|k| rays[k].1[j].0), lane(&|k| rays[k].1[j].1)))
                        .collect();
                    if w == 4 {
                        build::<V4>(base, &perts, s0, s1)
                    } else {
                        build::<V8>(base, &perts, s0, s1)
                    }
                };
                let mut widths = Vec::new();
                if is_x86_feature_detected!("avx2") {
                    widths.push(4);
                }
                if is_x86_feature_detected!("avx512f") {
                    widths.push(8);
                }
                for w in widths {
                    let got = lanes(w);
                    for (k, &want) in want.iter().enumerate().take(w) {
                        assert_eq!(got >> k & 1 == 1, want, "{name}: lane {k} of {w}");
                    }
                }
            }
        }
        // Both answers are common: the test sees proofs and refusals alike.
        assert!(
            proven * 10 > cases && proven * 10 < 9 * cases,
            "{proven} of {cases} proven"
        );
    }
}
