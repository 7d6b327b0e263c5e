//! The closed form of a set-operation program of several operands in packets, where no
//! perturbation is active ([`crate::ray::csg`], lane by lane in its order): per lane the
//! operands' quadratics and their roots, the program's sign at the segment's start and
//! between consecutive roots, the first root after which it is inside; the hit record of the
//! active operand there and its colour. Lanes are rays, the loops run over the operands.
//! Orthographic packets, the perspective camera's packets of stored rays ([`Shared::rays`]),
//! and a whole perspective tile whose rays are made in the lanes ([`csg_tile_persp`]).

use std::mem::MaybeUninit;

use fbs_core::glam::DVec3;
use fbs_core::{FlatScene, Op};

use super::closed::{quadratic, tile_persp, ChunkSolve, PerspSolve, PlainCount, Quadratic};
use super::hits::{shade, shade_per_ray};
use super::lanes::{Packet, Resolved, Shared, MAX_LANES};
use super::raygen::{PerspRays, RayChunk};
use super::terms::{along, lanes, q_grad, ray_lanes, AtEye, RayLanes, PV};
use super::v4::V4;
use super::v8::V8;
use super::wide::Wide;
use super::width::{Kind, Simd};
use crate::frame::Output;
use crate::plan::Rect;
use crate::ray::csg::{Operands, CLOSED_OPERANDS};

/// What a packet solve of a program of several operands shares: the scene (its program, the
/// operands' bases and colours), the operands, and the rays' common data in `rays` (its
/// `tmin`, `entry_normal`, `rays`, `shader` and `simd`; `eye` the operands' bases at the eye
/// under the perspective camera, in operand order; its object fields unused).
pub(crate) struct CsgShared<'a> {
    pub scene: &'a FlatScene,
    pub ops: &'a Operands,
    pub rays: Shared<'a>,
}

/// One operand along the lanes' rays: its quadratic and roots (`+∞` where none).
#[derive(Clone, Copy)]
struct Operand<W> {
    a: W,
    b: W,
    c: W,
    r0: W,
    r1: W,
}

/// [`crate::ray::csg::roots`] lane by lane.
#[inline(always)]
fn roots<W: Wide>(a: W, b: W, c: W) -> (W, W) {
    let zero = W::splat(0.0);
    let inf = W::splat(f64::INFINITY);
    let Quadratic {
        linear,
        disc,
        lo,
        hi,
    } = quadratic(a, b, c);
    let lin = W::select(b.ne(zero), c.neg() / b, inf);
    let real = disc.ge(zero);
    let lo = W::select(real, lo, inf);
    let hi = W::select(real, hi, inf);
    (W::select(linear, lin, lo), W::select(linear, inf, hi))
}

/// [`crate::ray::csg::value`] lane by lane.
#[inline(always)]
fn value<W: Wide>(program: &[Op], mut v: impl FnMut(usize) -> W) -> W {
    let mut stack = [MaybeUninit::<W>::uninit(); CLOSED_OPERANDS];
    let (mut sp, mut k) = (0, 0);
    for op in program {
        if let Op::Push(_) = op {
            stack[sp].write(v(k));
            sp += 1;
            k += 1;
            continue;
        }
        sp -= 1;
        // SAFETY: a well-formed program (`Operands::of`) pops only what it pushed.
        let (a, b) = unsafe { (stack[sp - 1].assume_init(), stack[sp].assume_init()) };
        let r = match op {
            Op::Union => W::select(b.gt(a), b, a),
            Op::Intersect => W::select(b.lt(a), b, a),
            _ => {
                let nb = b.neg();
                W::select(nb.lt(a), nb, a)
            }
        };
        stack[sp - 1].write(r);
    }
    // SAFETY: the program pushed at least one value.
    unsafe { stack[0].assume_init() }
}

/// [`crate::ray::csg::active`] lane by lane: the active operand's index (as f64) and whether
/// it enters negated.
#[inline(always)]
fn active<W: Wide>(program: &[Op], mut v: impl FnMut(usize) -> W) -> (W, W::M) {
    let mut stack = [MaybeUninit::<(W, W, W::M)>::uninit(); CLOSED_OPERANDS];
    let (mut sp, mut k) = (0, 0);
    let none = W::from_bits(0);
    for op in program {
        if let Op::Push(_) = op {
            stack[sp].write((v(k), W::splat(k as f64), none));
            sp += 1;
            k += 1;
            continue;
        }
        sp -= 1;
        // SAFETY: as in `value`.
        let (a, b) = unsafe { (stack[sp - 1].assume_init(), stack[sp].assume_init()) };
        let (m, b) = match op {
            Op::Union => (b.0.gt(a.0), b),
            Op::Intersect => (b.0.lt(a.0), b),
            _ => {
                let nb = (b.0.neg(), b.1, !b.2);
                (nb.0.lt(a.0), nb)
            }
        };
        let r = (
            W::select(m, b.0, a.0),
            W::select(m, b.1, a.1),
            (m & b.2) | (!m & a.2),
        );
        stack[sp - 1].write(r);
    }
    // SAFETY: as in `value`.
    let s = unsafe { stack[0].assume_init() };
    (s.1, s.2)
}

/// `(a t + b) t + c`.
#[inline(always)]
fn at<W: Wide>(q: &Operand<W>, t: W) -> W {
    (q.a * t + q.b) * t + q.c
}

/// The first root after `cur` lane by lane.
#[inline(always)]
fn next_after<W: Wide>(q: &[Operand<W>], cur: W) -> W {
    let mut best = W::splat(f64::INFINITY);
    for o in q {
        best = W::select(o.r0.gt(cur) & o.r0.lt(best), o.r0, best);
        best = W::select(o.r1.gt(cur) & o.r1.lt(best), o.r1, best);
    }
    best
}

/// [`crate::ray::csg::first_hit`] lane by lane, the operands' quadratics along the rays from
/// the origins of `pv` (`d`: the perspective camera's directions, else -z) into `q`: the hit
/// mask and depth.
#[inline(always)]
fn solve<'q, W: Wide>(
    cs: &CsgShared,
    pv: &PV<W>,
    d: Option<&[W; 3]>,
    q: &'q mut [MaybeUninit<Operand<W>>; CLOSED_OPERANDS],
) -> (W::M, W, &'q [Operand<W>]) {
    let n = cs.ops.n;
    for (k, slot) in q.iter_mut().enumerate().take(n) {
        let base = &cs.scene.objects[cs.ops.objects[k] as usize].base;
        let t = along(base, pv, d.map(|d| (d, &cs.rays.eye[k])));
        let (r0, r1) = roots(t.a, t.b, t.c);
        slot.write(Operand {
            a: t.a,
            b: t.b,
            c: t.c,
            r0,
            r1,
        });
    }
    // SAFETY: the first n slots were written just above.
    let q: &[Operand<W>] = unsafe { std::slice::from_raw_parts(q.as_ptr().cast(), n) };
    let program = &cs.scene.program[..];
    let zero = W::splat(0.0);
    let (s0, s1) = (pv.s0, pv.s1);
    let mut hit = value(program, |k| at(&q[k], s0)).ge(zero);
    let mut t = s0;
    let mut next = next_after(q, s0);
    for _ in 0..2 * n {
        let open = !hit & next.le(s1);
        if W::bits(open) == 0 {
            break;
        }
        let after = next_after(q, next);
        let m = W::splat(0.5) * (next + W::select(after.lt(s1), after, s1));
        let h = open & value(program, |k| at(&q[k], m)).ge(zero);
        t = W::select(h, next, t);
        hit = hit | h;
        next = after;
    }
    (hit, t, q)
}

/// The hit records of the lanes at depths `t` ([`crate::ray::csg::hit`] lane by lane) and
/// their colours, into `out` (`shaded`: always).
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn record<W: Wide>(
    cs: &CsgShared,
    pv: &PV<W>,
    rl: &RayLanes<W>,
    q: &[Operand<W>],
    hit: W::M,
    t: W,
    persp: bool,
    out: &mut Resolved,
) {
    let zero = W::splat(0.0);
    let program = &cs.scene.program[..];
    let (id, negated) = active(program, |k| at(&q[k], t));
    let px = pv.x + t * rl.d[0];
    let py = pv.y + t * rl.d[1];
    let pz = pv.z + t * rl.d[2];
    let mut g = [zero; 3];
    let mut albedo = [zero; 3];
    for k in 0..cs.ops.n {
        let m = hit & id.eq(W::splat(k as f64));
        if W::bits(m) == 0 {
            continue;
        }
        let o = &cs.scene.objects[cs.ops.objects[k] as usize];
        let gk = q_grad(&o.base, px, py, pz);
        let c = o.color.to_array();
        for j in 0..3 {
            g[j] = W::select(m, gk[j], g[j]);
            albedo[j] = W::select(m, W::splat(c[j]), albedo[j]);
        }
    }
    let hits = W::bits(hit);
    if cs.scene.term_colors.is_some() && hits != 0 {
        // The blend of the object's own colour at the hit (`crate::hit::albedo`), per lane.
        let ids = id.to_lanes();
        let (x, y, z) = (px.to_lanes(), py.to_lanes(), pz.to_lanes());
        let mut a = [[0.0; MAX_LANES]; 3];
        for k in 0..W::N {
            if hits >> k & 1 == 1 {
                let o = cs.ops.objects[ids[k] as usize];
                let p = DVec3::new(x[k], y[k], z[k]);
                let v = crate::hit::albedo(cs.scene, o, p, &[]).to_array();
                for j in 0..3 {
                    a[j][k] = v[j];
                }
            }
        }
        albedo = a.each_ref().map(W::from_lanes);
    }
    let len = (g[0] * g[0] + g[1] * g[1] + g[2] * g[2]).sqrt();
    let ok = len.gt(zero) & len.lt(W::splat(f64::INFINITY));
    let entry = t.le(rl.tmin);
    let k = W::select(negated, W::splat(1.0), W::splat(-1.0)) / len;
    let mut nl = [zero; 3];
    for j in 0..3 {
        let fallback = W::select(entry, rl.entry[j], rl.d[j].neg());
        nl[j] = W::select(ok & !entry, g[j] * k, fallback);
        out.n[j] = nl[j].to_lanes();
    }
    out.hit = hits;
    out.t = t.to_lanes();
    out.shaded = true;
    if hits == 0 {
        return;
    }
    if persp {
        shade_per_ray(cs.rays.shader, &albedo, &nl, &rl.d, &mut out.rgba);
    } else {
        shade(cs.rays.shader, &albedo, &nl, &mut out.rgba);
    }
}

#[inline(always)]
fn body<W: Wide, const P: bool>(cs: &CsgShared, p: &Packet, out: &mut Resolved) {
    let pv = lanes::<W, P>(&cs.rays, p);
    let rl = ray_lanes::<W, P>(&cs.rays, p);
    let mut q = [const { MaybeUninit::uninit() }; CLOSED_OPERANDS];
    let (hit, t, q) = solve(cs, &pv, P.then_some(&rl.d), &mut q);
    record(cs, &pv, &rl, q, hit, t, P, out);
}

#[target_feature(enable = "avx2")]
fn body_avx2<const P: bool>(cs: &CsgShared, p: &Packet, out: &mut Resolved) {
    body::<V4, P>(cs, p, out)
}

#[target_feature(enable = "avx512f,avx2")]
fn body_avx512<const P: bool>(cs: &CsgShared, p: &Packet, out: &mut Resolved) {
    body::<V8, P>(cs, p, out)
}

/// Solve a packet in closed form (the orthographic rays, or the perspective camera's where
/// `cs.rays.rays` holds the tile's): per lane the hit, its depth, normal and colour
/// (`out.shaded`). The packet was made for `simd`; its unused lanes are padded.
pub(crate) fn resolve_csg(simd: Simd, cs: &CsgShared, p: &mut Packet, out: &mut Resolved) {
    debug_assert!(p.n > 0 && p.cap == simd.lanes());
    p.pad();
    let persp = cs.rays.rays.is_some();
    // SAFETY: a `Simd` is made only for a width the CPU runs (`Simd::new`).
    unsafe {
        match (simd.kind(), persp) {
            (Kind::Avx512, false) => body_avx512::<false>(cs, p, out),
            (Kind::Avx512, true) => body_avx512::<true>(cs, p, out),
            (Kind::Avx2, false) => body_avx2::<false>(cs, p, out),
            (Kind::Avx2, true) => body_avx2::<true>(cs, p, out),
        }
    }
}

/// Every pixel of `r` under the perspective camera of `rays`, where F is the program of the
/// operands' base quadrics (no perturbation; `cs.rays.eye` the operands at the eye) over the
/// depth range `[t0, t1]`: the rays made in the lanes ([`super::plain_tile_persp`]'s), each
/// solved in closed form, and the pixel written (hit or miss). Returns the rays solved and
/// the hits.
pub(crate) fn csg_tile_persp(
    simd: Simd,
    cs: &CsgShared,
    rays: &PerspRays,
    r: &Rect,
    t0: f64,
    t1: f64,
    sink: &Output,
) -> PlainCount {
    debug_assert_eq!(cs.rays.eye.len(), cs.ops.n);
    tile_persp(simd, cs, rays, r, t0, t1, sink)
}

impl PerspSolve for CsgShared<'_> {
    #[inline(always)]
    fn chunks<W: Wide>(&self) -> impl ChunkSolve<W> {
        CsgChunks {
            cs: self,
            q: [const { MaybeUninit::uninit() }; CLOSED_OPERANDS],
        }
    }
}

/// [`csg_tile_persp`]'s solve of a chunk: the program's first hits, the operands in `q`.
struct CsgChunks<'s, 'a, W> {
    cs: &'s CsgShared<'a>,
    q: [MaybeUninit<Operand<W>>; CLOSED_OPERANDS],
}

impl<W: Wide> ChunkSolve<W> for CsgChunks<'_, '_, W> {
    #[inline(always)]
    fn solve(
        &mut self,
        pv: &PV<W>,
        ch: &RayChunk<W>,
        open: W::M,
        _: u32,
        res: &mut Resolved,
    ) -> bool {
        let cs = self.cs;
        let (hit, t, qs) = solve(cs, pv, Some(&ch.d), &mut self.q);
        let hit = hit & open;
        if W::bits(hit) == 0 {
            return false;
        }
        record(cs, pv, &ch.ray_lanes(), qs, hit, t, true, res);
        true
    }

    #[inline(always)]
    fn rgba<'r>(&'r self, res: &'r Resolved) -> &'r [[u8; 4]; MAX_LANES] {
        &res.rgba
    }
}

/// The operands' bases at the eye, in operand order, into `out` (for [`CsgShared`]'s rays
/// under the perspective camera).
pub(crate) fn operands_at_eye<'b>(
    scene: &FlatScene,
    ops: &Operands,
    eye: DVec3,
    out: &'b mut [MaybeUninit<AtEye>; CLOSED_OPERANDS],
) -> &'b [AtEye] {
    for (slot, &o) in out.iter_mut().zip(ops.objects()) {
        slot.write(AtEye::new(&scene.objects[o as usize].base, eye));
    }
    // SAFETY: the first ops.n slots were written just above.
    unsafe { std::slice::from_raw_parts(out.as_ptr().cast(), ops.n) }
}
