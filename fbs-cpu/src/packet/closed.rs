//! The closed-form packets: no perturbation active, so each ray's first point with F >= 0 is
//! the first root of the base quadric's quadratic ([`crate::roots::first_nonnegative`], lane
//! by lane); and a whole perspective tile in closed form, its rays made in the lanes that
//! solve them ([`plain_tile_persp`]).

use super::hits::{finish, shade, shade_per_ray};
use super::lanes::{Packet, Resolved, Shared, MAX_LANES};
use super::raygen::{PerspRays, RayChunk};
use super::terms::{along, along_any, lanes, ray_lanes, Along, AtEye, PV};
use super::v4::V4;
use super::v8::V8;
use super::wide::Wide;
use super::width::{Kind, Simd};
use crate::frame::Output;
use crate::plan::Rect;

/// [`crate::roots::first_nonnegative`] lane by lane: the hit mask and root; lanes where the
/// quadratic is degenerate (linear) are flagged for the scalar function.
#[inline(always)]
pub(super) fn first_nonnegative<W: Wide>(t: &Along<W>, p: &PV<W>) -> (W::M, W, W::M) {
    let zero = W::splat(0.0);
    let (a, b, c, t0, t1) = (t.a, t.b, t.c, p.s0, p.s1);
    let inside = ((a * t0 + b) * t0 + c).ge(zero);
    let Quadratic {
        linear,
        disc,
        lo,
        hi,
    } = quadratic(a, b, c);
    let linear = !inside & linear;
    let after_lo = lo.gt(t0);
    let r = W::select(after_lo, lo, hi);
    let found = disc.ge(zero) & (after_lo | hi.gt(t0)) & r.le(t1);
    // The root is after t0, so `root.max(t0)` is the root.
    (inside | found, W::select(inside, t0, r), linear)
}

/// A quadratic `a t^2 + b t + c` lane by lane: whether it is degenerate (linear: `|a|` at
/// most `1e-14` times the largest of `|a|`, `|b|`, `|c|`), its discriminant, and its roots by
/// the stable formula in order (meaningless where the discriminant is negative).
pub(super) struct Quadratic<W: Wide> {
    pub(super) linear: W::M,
    pub(super) disc: W,
    pub(super) lo: W,
    pub(super) hi: W,
}

/// [`Quadratic`] of `a`, `b`, `c`.
#[inline(always)]
pub(super) fn quadratic<W: Wide>(a: W, b: W, c: W) -> Quadratic<W> {
    let zero = W::splat(0.0);
    // scale = max(|a|, |b|, |c|) (no NaN for finite inputs).
    let (aa, ab, ac) = (a.abs(), b.abs(), c.abs());
    let m = W::select(ab.gt(aa), ab, aa);
    let scale = W::select(ac.gt(m), ac, m);
    let linear = aa.le(W::splat(1e-14) * scale);
    let disc = b * b - W::splat(4.0) * a * c;
    let sq = disc.sqrt();
    let q = W::splat(-0.5) * (b + W::select(b.ge(zero), sq, sq.neg()));
    let nz = q.ne(zero);
    let r0 = W::select(nz, q / a, zero);
    let r1 = W::select(nz, c / q, zero);
    let swap = r0.gt(r1);
    Quadratic {
        linear,
        disc,
        lo: W::select(swap, r1, r0),
        hi: W::select(swap, r0, r1),
    }
}

/// The lanes of `linear` (bits) of [`first_nonnegative`]'s `hit` and `t` solved by the scalar
/// [`crate::roots::first_nonnegative`] (each lane's segment from `p`).
#[inline(always)]
fn linear_lanes<W: Wide>(terms: &Along<W>, p: &PV<W>, linear: u32, hit: W::M, t: W) -> (W::M, W) {
    let (a, b, c) = (terms.a.to_lanes(), terms.b.to_lanes(), terms.c.to_lanes());
    let (s0, s1) = (p.s0.to_lanes(), p.s1.to_lanes());
    let mut h = W::bits(hit);
    let mut ts = t.to_lanes();
    for k in 0..W::N {
        if linear >> k & 1 == 1 {
            match crate::roots::first_nonnegative(a[k], b[k], c[k], s0[k], s1[k]) {
                Some(r) => {
                    h |= 1 << k;
                    ts[k] = r;
                }
                None => h &= !(1 << k),
            }
        }
    }
    (W::from_bits(h), W::from_lanes(&ts))
}

/// The closed-form solve: no perturbation active (`shared.perts` empty).
#[inline(always)]
pub(super) fn plain_body<W: Wide, const P: bool>(shared: &Shared, p: &Packet, out: &mut Resolved) {
    let pv = lanes::<W, P>(shared, p);
    let rl = ray_lanes::<W, P>(shared, p);
    let terms = along(shared.base, &pv, P.then(|| (&rl.d, &shared.eye[0])));
    let (mut hit, mut t, linear) = first_nonnegative(&terms, &pv);
    let linear = W::bits(linear);
    if linear != 0 {
        (hit, t) = linear_lanes(&terms, &pv, linear, hit, t);
    }
    let nl = finish(shared, &pv, &rl, hit, t, out);
    if P {
        // The view differs per ray: the hits are shaded where they are written.
        return;
    }
    // Closed-form packets are mostly hits: shaded here (`finish` shades those whose every
    // lane hits).
    if !out.shaded {
        let albedo = shared.albedo.map(W::splat);
        shade(shared.shader, &albedo, &nl, &mut out.rgba);
        out.shaded = true;
    }
}

/// [`plain_body`] of the perspective camera's rays (`P = true`), the hits also shaded, each
/// on its own ray's view ([`shade_per_ray`]: the colours of [`super::ShadeQueue`], lane for
/// lane), into `out.rgba`.
#[inline(always)]
fn plain_shaded_body<W: Wide>(shared: &Shared, p: &Packet, out: &mut Resolved) {
    let pv = lanes::<W, true>(shared, p);
    let rl = ray_lanes::<W, true>(shared, p);
    let terms = along(shared.base, &pv, Some((&rl.d, &shared.eye[0])));
    let (mut hit, mut t, linear) = first_nonnegative(&terms, &pv);
    let linear = W::bits(linear);
    if linear != 0 {
        (hit, t) = linear_lanes(&terms, &pv, linear, hit, t);
    }
    let nl = finish(shared, &pv, &rl, hit, t, out);
    if out.hit == 0 {
        return;
    }
    let albedo = match shared.paint {
        None => shared.albedo.map(W::splat),
        Some(_) => out.albedo.each_ref().map(W::from_lanes),
    };
    shade_per_ray(shared.shader, &albedo, &nl, &rl.d, &mut out.rgba);
}

/// The closed-form solve of a packet of the perspective camera's rays (no perturbation
/// active, [`Shared::rays`] the tile's), its hits' colours included in `out.rgba`. The
/// packet was made for `simd`.
pub(crate) fn resolve_plain_persp(simd: Simd, shared: &Shared, p: &mut Packet, out: &mut Resolved) {
    debug_assert!(p.n > 0 && shared.perts.is_empty() && shared.rays.is_some());
    p.pad();
    // SAFETY: a `Simd` is made only for a width the CPU runs (`Simd::new`).
    unsafe {
        match simd.kind() {
            Kind::Avx512 => plain_shaded_avx512(shared, p, out),
            Kind::Avx2 => plain_shaded_avx2(shared, p, out),
        }
    }
}

#[target_feature(enable = "avx2")]
fn plain_shaded_avx2(shared: &Shared, p: &Packet, out: &mut Resolved) {
    plain_shaded_body::<V4>(shared, p, out)
}

#[target_feature(enable = "avx512f,avx2")]
fn plain_shaded_avx512(shared: &Shared, p: &Packet, out: &mut Resolved) {
    plain_shaded_body::<V8>(shared, p, out)
}

#[target_feature(enable = "avx2")]
pub(super) fn plain_avx2<const P: bool>(shared: &Shared, p: &Packet, out: &mut Resolved) {
    plain_body::<V4, P>(shared, p, out)
}

#[target_feature(enable = "avx512f,avx2")]
pub(super) fn plain_avx512<const P: bool>(shared: &Shared, p: &Packet, out: &mut Resolved) {
    plain_body::<V8, P>(shared, p, out)
}

/// What a perspective tile in closed form solved: the rays solved (one cell and one term
/// each, as the packets' count) and the hits.
#[derive(Clone, Copy, Default, Debug, PartialEq, Eq)]
pub(crate) struct PlainCount {
    pub rays: u64,
    pub hits: u64,
}

/// Every pixel of `r` under the perspective camera of `rays`, where F is `shared.base` alone
/// (no perturbation; `shared.eye[0]` the base at the eye) over the depth range `[t0, t1]`:
/// each ray's first root in closed form, straight from the pixel coordinates, and the pixel
/// written (hit or miss). The rays of [`super::perspective_rays`], the segments, roots, hit
/// records and colours of the tile's packets ([`plain_body`] with `P = true`, then the
/// [`super::ShadeQueue`]'s per-ray shading), lane for lane, without storing the rays.
pub(crate) fn plain_tile_persp(
    simd: Simd,
    shared: &Shared,
    rays: &PerspRays,
    r: &Rect,
    t0: f64,
    t1: f64,
    sink: &Output,
) -> PlainCount {
    debug_assert!(shared.perts.is_empty() && !shared.eye.is_empty());
    tile_persp(simd, shared, rays, r, t0, t1, sink)
}

impl PerspSolve for Shared<'_> {
    #[inline(always)]
    fn chunks<W: Wide>(&self) -> impl ChunkSolve<W> {
        PlainChunks {
            shared: self,
            at_eye: &self.eye[0],
            rgba: [[0; 4]; MAX_LANES],
        }
    }
}

/// A closed form of a whole perspective tile ([`tile_persp`]): its solve of a chunk at each
/// width.
pub(super) trait PerspSolve {
    /// The solve of the chunks of `W::N` rays.
    fn chunks<W: Wide>(&self) -> impl ChunkSolve<W>;
}

/// [`walk_persp_tile`] of the chunks of `s` at the width of `simd`. Returns the rays solved
/// and the hits.
pub(super) fn tile_persp(
    simd: Simd,
    s: &impl PerspSolve,
    rays: &PerspRays,
    r: &Rect,
    t0: f64,
    t1: f64,
    sink: &Output,
) -> PlainCount {
    // SAFETY: a `Simd` is made only for a width the CPU runs (`Simd::new`).
    unsafe {
        match simd.kind() {
            Kind::Avx512 => tile_persp_avx512(s, rays, r, t0, t1, sink),
            Kind::Avx2 => tile_persp_avx2(s, rays, r, t0, t1, sink),
        }
    }
}

#[target_feature(enable = "avx2")]
fn tile_persp_avx2(
    s: &impl PerspSolve,
    rays: &PerspRays,
    r: &Rect,
    t0: f64,
    t1: f64,
    sink: &Output,
) -> PlainCount {
    walk_persp_tile::<V4>(rays, r, t0, t1, sink, &mut s.chunks::<V4>())
}

#[target_feature(enable = "avx512f,avx2")]
fn tile_persp_avx512(
    s: &impl PerspSolve,
    rays: &PerspRays,
    r: &Rect,
    t0: f64,
    t1: f64,
    sink: &Output,
) -> PlainCount {
    walk_persp_tile::<V8>(rays, r, t0, t1, sink, &mut s.chunks::<V8>())
}

/// [`plain_tile_persp`]'s solve of a chunk: the base quadric's first roots.
struct PlainChunks<'s, 'a> {
    shared: &'s Shared<'a>,
    /// The base at the eye.
    at_eye: &'s AtEye,
    /// The colours of the chunk's hits.
    rgba: [[u8; 4]; MAX_LANES],
}

impl<W: Wide> ChunkSolve<W> for PlainChunks<'_, '_> {
    #[inline(always)]
    fn solve(
        &mut self,
        pv: &PV<W>,
        ch: &RayChunk<W>,
        open: W::M,
        open_bits: u32,
        res: &mut Resolved,
    ) -> bool {
        let shared = self.shared;
        let terms = along_any(shared.base, self.at_eye, &ch.d);
        let (mut hit, mut t, linear) = first_nonnegative(&terms, pv);
        let linear = W::bits(linear) & open_bits;
        if linear != 0 {
            (hit, t) = linear_lanes(&terms, pv, linear, hit, t);
        }
        let hit = hit & open;
        if W::bits(hit) == 0 {
            return false;
        }
        let nl = finish(shared, pv, &ch.ray_lanes(), hit, t, res);
        let albedo = match shared.paint {
            None => shared.albedo.map(W::splat),
            Some(_) => res.albedo.each_ref().map(W::from_lanes),
        };
        shade_per_ray(shared.shader, &albedo, &nl, &ch.d, &mut self.rgba);
        true
    }

    #[inline(always)]
    fn rgba<'r>(&'r self, _: &'r Resolved) -> &'r [[u8; 4]; MAX_LANES] {
        &self.rgba
    }
}

/// The closed-form solve of a chunk of [`walk_persp_tile`] (a trait, not a closure: its
/// method is inlined into the walk and compiled for the walk's width).
pub(super) trait ChunkSolve<W: Wide> {
    /// The rays `ch` from the eye over the segments of `pv`, the open lanes `open` (as bits
    /// `open_bits`): the hit records and colours into `res`; whether any lane hit.
    fn solve(
        &mut self,
        pv: &PV<W>,
        ch: &RayChunk<W>,
        open: W::M,
        open_bits: u32,
        res: &mut Resolved,
    ) -> bool;

    /// The colours of the hits [`Self::solve`] wrote into `res`.
    fn rgba<'r>(&'r self, res: &'r Resolved) -> &'r [[u8; 4]; MAX_LANES];
}

/// Every pixel of `r` under the perspective camera of `rays` over the depth range
/// `[t0, t1]`, in chunks of `W::N` pixels of a row, the rays made in the lanes: the rays that
/// pass through the bounds (`Ray::is_live`) and whose segment within `[t0, t1]` is not empty
/// (`TileRender::open_segment`) solved by `chunks`, and the pixels written (hit or miss). Returns the rays solved
/// and the hits.
#[inline(always)]
pub(super) fn walk_persp_tile<W: Wide>(
    rays: &PerspRays,
    r: &Rect,
    t0: f64,
    t1: f64,
    sink: &Output,
    chunks: &mut impl ChunkSolve<W>,
) -> PlainCount {
    let eye = rays.eye().to_array().map(W::splat);
    let (t0w, t1w) = (W::splat(t0), W::splat(t1));
    let mut res = Resolved::new();
    let mut count = PlainCount::default();
    for row in r.r0..=r.r1 {
        let v = rays.row_v(row);
        let mut col = r.c0;
        while col <= r.c1 {
            let n = (r.c1 - col + 1).min(W::N as u32) as usize;
            let fi = sink.index(row, col);
            col += n as u32;
            let ch = rays.chunk::<W>(v, col - n as u32, n);
            // `t0.max(tmin)`, `t1.min(tmax)` (neither is NaN).
            let live = ch.tmin.le(ch.tmax) & W::from_bits((1u32 << n) - 1);
            let s0 = W::select(ch.tmin.gt(t0w), ch.tmin, t0w);
            let s1 = W::select(ch.tmax.lt(t1w), ch.tmax, t1w);
            let open = live & s0.le(s1);
            let open_bits = W::bits(open);
            if open_bits == 0 {
                sink.out.misses(fi, n);
                continue;
            }
            count.rays += open_bits.count_ones() as u64;
            let pv = PV {
                x: eye[0],
                y: eye[1],
                z: eye[2],
                s0,
                s1,
            };
            if !chunks.solve(&pv, &ch, open, open_bits, &mut res) {
                sink.out.misses(fi, n);
                continue;
            }
            let rgba = chunks.rgba(&res);
            for (k, &c) in rgba.iter().enumerate().take(n) {
                if res.hit >> k & 1 == 1 {
                    let nk = [res.n[0][k] as f32, res.n[1][k] as f32, res.n[2][k] as f32];
                    sink.out.hit(fi + k, res.t[k] as f32, nk, c);
                    count.hits += 1;
                } else {
                    sink.out.misses(fi + k, 1);
                }
            }
        }
    }
    count
}
