//! The terms of a one-object packet along its rays: each quadric's quadratic in t per lane
//! ([`crate::ray::along_ortho`], `crate::ray::along_iso` for the orthographic rays,
//! [`Quadric::along`] for the perspective camera's), their values and derivatives
//! ([`crate::ray::OneObject::eval`]), lane by lane.

use std::mem::MaybeUninit;

use fbs_core::Quadric;

use super::lanes::{Packet, Shared, MAX_LANES};
use super::wide::Wide;
use crate::ray::ONE_OBJECT_MAX;

/// The orthographic ray direction.
pub(super) const DIR: [f64; 3] = [0.0, 0.0, -1.0];

/// `q.eval(o)` lane by lane (the operations of [`Quadric::eval`]).
#[inline(always)]
pub(super) fn q_eval<W: Wide>(q: &Quadric, x: W, y: W, z: W) -> W {
    let c = q.c.map(W::splat);
    x * (c[0] * x + c[3] * y + c[4] * z + c[6])
        + y * (c[1] * y + c[5] * z + c[7])
        + z * (c[2] * z + c[8])
        + c[9]
}

/// `q.grad(p)` lane by lane (the operations of [`Quadric::grad`]).
#[inline(always)]
pub(super) fn q_grad<W: Wide>(q: &Quadric, x: W, y: W, z: W) -> [W; 3] {
    let c = q.c.map(W::splat);
    let two = W::splat(2.0);
    [
        two * c[0] * x + c[3] * y + c[4] * z + c[6],
        two * c[1] * y + c[3] * x + c[5] * z + c[7],
        two * c[2] * z + c[4] * x + c[5] * y + c[8],
    ]
}

/// The quadratic of one term along the packet's rays ([`crate::ray::along_ortho`]), with
/// `2a` (the derivative's coefficient: the same product the scalar code forms first).
#[derive(Clone, Copy)]
pub(super) struct Along<W> {
    pub(super) a: W,
    pub(super) a2: W,
    pub(super) b: W,
    pub(super) c: W,
}

/// The packet's origins and segments as lanes.
#[derive(Clone, Copy)]
pub(super) struct PV<W> {
    pub(super) x: W,
    pub(super) y: W,
    pub(super) z: W,
    pub(super) s0: W,
    pub(super) s1: W,
}

/// The lanes' directions, entry parameters and entry faces (the orthographic ones the same
/// in every lane), formed where they are used ([`Terms::new`], [`super::hits::finish`]), so
/// that the orthographic kernels hold no more than their constants.
#[derive(Clone, Copy)]
pub(super) struct RayLanes<W> {
    pub(super) d: [W; 3],
    pub(super) tmin: W,
    pub(super) entry: [W; 3],
}

/// The lanes of a packet of the orthographic rays (`P = false`: one segment) or of the
/// perspective camera's (`P = true`: each lane's ray's segment within the cell's, as
/// `TileRender::open_segment` clips it, from [`Shared::rays`]); `P` is a constant of each
/// kernel, so that the orthographic kernels keep their constants folded.
#[inline(always)]
pub(super) fn lanes<W: Wide, const P: bool>(shared: &Shared, p: &Packet) -> PV<W> {
    let (x, y, z) = (W::from_lanes(&p.x), W::from_lanes(&p.y), W::splat(p.z));
    let rays = match shared.rays {
        Some(rays) if P => rays,
        _ => {
            debug_assert!(!P && shared.rays.is_none());
            let (s0, s1) = (W::splat(p.s0), W::splat(p.s1));
            return PV { x, y, z, s0, s1 };
        }
    };
    let (mut s0, mut s1) = ([0.0; MAX_LANES], [0.0; MAX_LANES]);
    for k in 0..W::N {
        let r = &rays[lane_ray(p, k)];
        s0[k] = p.s0.max(r.tmin);
        s1[k] = p.s1.min(r.tmax);
    }
    let (s0, s1) = (W::from_lanes(&s0), W::from_lanes(&s1));
    PV { x, y, z, s0, s1 }
}

/// The ray of lane k in the tile's rays (the padded lanes repeat lane 0).
#[inline(always)]
fn lane_ray(p: &Packet, k: usize) -> usize {
    (if k < p.n { p.idx[k] } else { p.idx[0] }) as usize
}

/// The lanes' [`RayLanes`]: -z and the common entry of the orthographic rays (`P = false`),
/// or each lane's ray's (`P = true`).
#[inline(always)]
pub(super) fn ray_lanes<W: Wide, const P: bool>(shared: &Shared, p: &Packet) -> RayLanes<W> {
    let rays = match shared.rays {
        Some(rays) if P => rays,
        _ => {
            return RayLanes {
                d: DIR.map(W::splat),
                tmin: W::splat(shared.tmin),
                entry: shared.entry_normal.map(W::splat),
            }
        }
    };
    let [d0, d1, d2, tmin, _, e0, e1, e2] = W::ray_lanes(&lane_rays::<W>(rays, p));
    RayLanes {
        d: [d0, d1, d2],
        tmin,
        entry: [e0, e1, e2],
    }
}

/// The rays of a packet's `W::N` lanes in the tile's rays (the padded lanes repeat lane 0's;
/// the entries past `W::N` are lane 0's too, unread).
#[inline(always)]
fn lane_rays<'r, W: Wide>(rays: &'r [fbs_core::Ray], p: &Packet) -> [&'r fbs_core::Ray; MAX_LANES] {
    let mut r = [&rays[p.idx[0] as usize]; MAX_LANES];
    for k in 1..W::N {
        r[k] = &rays[lane_ray(p, k)];
    }
    r
}

/// [`lanes`] and [`ray_lanes`] of a packet of the perspective camera's rays in one pass over
/// its lanes' rays (each ray read once): the same lanes.
#[inline(always)]
pub(super) fn persp_lanes<W: Wide>(shared: &Shared, p: &Packet) -> (PV<W>, RayLanes<W>) {
    let rays = shared
        .rays
        .expect("persp_lanes of the perspective camera's rays");
    let [d0, d1, d2, tmin, tmax, e0, e1, e2] = W::ray_lanes(&lane_rays::<W>(rays, p));
    let (s0, s1) = clip(p.s0, p.s1, tmin, tmax);
    // Every lane's origin is the eye (`Packet`): lane 0's in all.
    debug_assert!(p.x.iter().all(|&x| x == p.x[0]) && p.y.iter().all(|&y| y == p.y[0]));
    let (x, y, z) = (W::splat(p.x[0]), W::splat(p.y[0]), W::splat(p.z));
    (
        PV { x, y, z, s0, s1 },
        RayLanes {
            d: [d0, d1, d2],
            tmin,
            entry: [e0, e1, e2],
        },
    )
}

/// Each lane's ray's segment `[tmin, tmax]` within the cell's `[s0, s1]`: `s0.max(tmin)` and
/// `s1.min(tmax)` lane by lane, the ray's end where it lies inside, else the cell's (equal
/// values give the cell's, as MAXSD and MINSD do in the scalar code; a NaN cell end gives the
/// ray's, as `f64::max` and `f64::min` do).
#[inline(always)]
fn clip<W: Wide>(s0: f64, s1: f64, tmin: W, tmax: W) -> (W, W) {
    let (c0, c1) = (W::splat(s0), W::splat(s1));
    let lo = if s0.is_nan() {
        tmin
    } else {
        W::select(tmin.gt(c0), tmin, c0)
    };
    let hi = if s1.is_nan() {
        tmax
    } else {
        W::select(tmax.lt(c1), tmax, c1)
    };
    (lo, hi)
}

/// What [`Quadric::along`] takes from the origin alone, for the perspective camera's rays
/// (every one from the eye): the quadric's value and gradient there, formed once for a cell's
/// packets instead of in every lane of every packet ([`Quadric::eval`] and [`Quadric::grad`]:
/// the operations of [`q_eval`] and [`q_grad`], so the same values).
#[derive(Clone, Copy)]
pub(crate) struct AtEye {
    c: f64,
    g: [f64; 3],
    /// Whether the quadric has no cross terms and its squares' coefficients all one sign, none
    /// near underflow (a sphere-shaped term's): then `along_any`'s cross products add zeros
    /// to a nonzero sum and can be left out, the same value.
    diagonal: bool,
}

impl AtEye {
    pub(crate) fn new(q: &Quadric, eye: fbs_core::glam::DVec3) -> Self {
        let c = &q.c;
        let sq = [c[0], c[1], c[2]];
        AtEye {
            c: q.eval(eye),
            g: q.grad(eye).to_array(),
            diagonal: c[3] == 0.0
                && c[4] == 0.0
                && c[5] == 0.0
                && (sq.iter().all(|&v| v <= -1e-300) || sq.iter().all(|&v| v >= 1e-300)),
        }
    }
}

/// `q.along(eye, d)` lane by lane (the operations of [`Quadric::along`]), with `2a`; `e` is
/// `q` at the eye.
#[inline(always)]
pub(super) fn along_any<W: Wide>(q: &Quadric, e: &AtEye, d: &[W; 3]) -> Along<W> {
    let c = q.c.map(W::splat);
    // The unit directions' squares do not all vanish, so with `e.diagonal` the first three
    // products have one sign and a nonzero sum, to which the cross products (zeros) add
    // nothing.
    let squares = c[0] * d[0] * d[0] + c[1] * d[1] * d[1] + c[2] * d[2] * d[2];
    let a = if e.diagonal {
        squares
    } else {
        squares + c[3] * d[0] * d[1] + c[4] * d[0] * d[2] + c[5] * d[1] * d[2]
    };
    let g = e.g.map(W::splat);
    Along {
        a,
        a2: W::splat(2.0) * a,
        b: g[0] * d[0] + g[1] * d[1] + g[2] * d[2],
        c: W::splat(e.c),
    }
}

/// The quadratic of `q` along the packet's rays: [`along_any`] for the perspective camera's
/// rays of directions `d` (`q` at the eye with them), else the orthographic form.
#[inline(always)]
pub(super) fn along<W: Wide>(q: &Quadric, p: &PV<W>, d: Option<(&[W; 3], &AtEye)>) -> Along<W> {
    if let Some((d, e)) = d {
        return along_any(q, e, d);
    }
    let (a, a2) = ortho_a(q);
    let (b, c) = ortho_bc(q, p);
    Along { a, a2, b, c }
}

/// `a` and `2a` of [`along`]'s orthographic form: the same in every lane of every packet.
#[inline(always)]
fn ortho_a<W: Wide>(q: &Quadric) -> (W, W) {
    (W::splat(q.c[2]), W::splat(2.0 * q.c[2]))
}

/// `b` and `c` of [`along`]'s orthographic form: the lanes' own.
#[inline(always)]
fn ortho_bc<W: Wide>(q: &Quadric, p: &PV<W>) -> (W, W) {
    let c = &q.c;
    let b = (W::splat(2.0) * W::splat(c[2]) * p.z
        + W::splat(c[4]) * p.x
        + W::splat(c[5]) * p.y
        + W::splat(c[8]))
    .neg();
    (b, q_eval(q, p.x, p.y, p.z))
}

/// [`along`] of a sphere-shaped `w - k |X - m|²`: the operations of
/// `crate::ray::along_iso`, with `2a`.
#[inline(always)]
pub(super) fn along_iso<W: Wide>(s: &fbs_core::Isotropic, p: &PV<W>) -> Along<W> {
    let (a, a2) = iso_a(s);
    let (b, c) = iso_bc(s, p);
    Along { a, a2, b, c }
}

/// `a` and `2a` of [`along_iso`]: the same in every lane of every packet.
#[inline(always)]
fn iso_a<W: Wide>(s: &fbs_core::Isotropic) -> (W, W) {
    (W::splat(-s.k), W::splat(2.0 * -s.k))
}

/// `b` and `c` of [`along_iso`]: the lanes' own.
#[inline(always)]
fn iso_bc<W: Wide>(s: &fbs_core::Isotropic, p: &PV<W>) -> (W, W) {
    let (dx, dy, dz) = (
        p.x - W::splat(s.m[0]),
        p.y - W::splat(s.m[1]),
        p.z - W::splat(s.m[2]),
    );
    (
        W::splat(2.0 * s.k) * dz,
        W::splat(s.w) - W::splat(s.k) * (dx * dx + dy * dy + dz * dz),
    )
}

/// The terms of a one-object shared along the packet's rays.
pub(super) struct Terms<W> {
    pub(super) base: Along<W>,
    /// The first `n` are written: each term's quadratic, f and 3f.
    pub(super) perts: [MaybeUninit<(Along<W>, W, W)>; ONE_OBJECT_MAX],
    pub(super) n: usize,
}

impl<W: Wide> Terms<W> {
    /// The base alone; [`Terms::load`] writes the perturbations in place (the struct is a
    /// kilobyte or two: built where it stays, not returned).
    #[inline(always)]
    pub(super) fn new(shared: &Shared, p: &PV<W>, d: Option<&[W; 3]>) -> Self {
        Terms {
            base: along(shared.base, p, d.map(|d| (d, &shared.eye[0]))),
            perts: [const { MaybeUninit::uninit() }; ONE_OBJECT_MAX],
            n: 0,
        }
    }

    #[inline(always)]
    pub(super) fn load(&mut self, shared: &Shared, p: &PV<W>, d: Option<&[W; 3]>) {
        self.n = shared.perts.len();
        let slots = self.perts.iter_mut().zip(shared.perts);
        let Some(d) = d else {
            for (slot, pt) in slots {
                // Sphere-shaped terms by their own form along -z only (`crate::ray::along_pert`).
                let t = match &pt.iso {
                    Some(s) => along_iso(s, p),
                    None => along(&pt.q, p, None),
                };
                slot.write((t, W::splat(pt.f), W::splat(3.0 * pt.f)));
            }
            return;
        };
        // Each perturbation with its terms at the eye (`Shared::eye`, after the base's).
        let eyes = shared.eye.get(1..).unwrap_or_default();
        assert!(
            eyes.len() >= self.n,
            "a perturbation without its terms at the eye"
        );
        for ((slot, pt), e) in slots.zip(eyes) {
            let t = along_any(&pt.q, e, d);
            slot.write((t, W::splat(pt.f), W::splat(3.0 * pt.f)));
        }
    }

    /// [`Terms::load`] of `K` packets of the orthographic rays at once: each term's `a`, `2a`,
    /// `f` and `3f` (the same in every packet) formed once for all of them, `b` and `c` per
    /// packet; the same values. With `ENDS`, also each packet's [`Terms::value`] at the ends
    /// of its segment, `(value(s0), value(s1))`, summed as the terms are formed (the same
    /// operations in the same order, so the same values); else zeros.
    #[inline(always)]
    pub(super) fn load_ortho<const K: usize, const ENDS: bool>(
        terms: &mut [Terms<W>; K],
        shared: &Shared,
        p: &[PV<W>; K],
    ) -> [(W, W); K] {
        let zero = W::splat(0.0);
        let mut ends = [(zero, zero); K];
        for k in 0..K {
            terms[k].n = shared.perts.len();
            if ENDS {
                let q = &terms[k].base;
                let (s0, s1) = (p[k].s0, p[k].s1);
                ends[k] = ((q.a * s0 + q.b) * s0 + q.c, (q.a * s1 + q.b) * s1 + q.c);
            }
        }
        // Adds a term of quadratic `(a, b, c)` and factor `f` to `v`, the sum at `t`.
        #[inline(always)]
        fn add<W: Wide>(v: W, t: W, a: W, b: W, c: W, f: W) -> W {
            let x = (a * t + b) * t + c;
            W::select(x.gt(W::splat(0.0)), v + f * x * x * x, v)
        }
        for (i, pt) in shared.perts.iter().enumerate().take(ONE_OBJECT_MAX) {
            let (f, f3) = (W::splat(pt.f), W::splat(3.0 * pt.f));
            // Sphere-shaped terms by their own form along -z only (`crate::ray::along_pert`).
            match &pt.iso {
                Some(s) => {
                    let (a, a2) = iso_a(s);
                    for k in 0..K {
                        let (b, c) = iso_bc(s, &p[k]);
                        terms[k].perts[i].write((Along { a, a2, b, c }, f, f3));
                        if ENDS {
                            let (v0, v1) = ends[k];
                            ends[k] = (add(v0, p[k].s0, a, b, c, f), add(v1, p[k].s1, a, b, c, f));
                        }
                    }
                }
                None => {
                    let (a, a2) = ortho_a(&pt.q);
                    for k in 0..K {
                        let (b, c) = ortho_bc(&pt.q, &p[k]);
                        terms[k].perts[i].write((Along { a, a2, b, c }, f, f3));
                        if ENDS {
                            let (v0, v1) = ends[k];
                            ends[k] = (add(v0, p[k].s0, a, b, c, f), add(v1, p[k].s1, a, b, c, f));
                        }
                    }
                }
            }
        }
        ends
    }

    /// Value at t of every lane (the value of [`crate::ray::OneObject::eval`]).
    #[inline(always)]
    pub(super) fn value(&self, t: W) -> W {
        let q = &self.base;
        let mut v = (q.a * t + q.b) * t + q.c;
        for slot in &self.perts[..self.n] {
            // SAFETY: the first n slots are written by `load`.
            let (q, f, _) = unsafe { slot.assume_init_ref() };
            let x = (q.a * t + q.b) * t + q.c;
            v = W::select(x.gt(W::splat(0.0)), v + *f * x * x * x, v);
        }
        v
    }

    /// Values at `t0` and at `t1` of every lane (the value of
    /// [`crate::ray::OneObject::eval`] at each), in one pass over the terms.
    #[inline(always)]
    pub(super) fn values2(&self, t0: W, t1: W) -> (W, W) {
        let q = &self.base;
        let mut v0 = (q.a * t0 + q.b) * t0 + q.c;
        let mut v1 = (q.a * t1 + q.b) * t1 + q.c;
        for slot in &self.perts[..self.n] {
            // SAFETY: the first n slots are written by `load`.
            let (q, f, _) = unsafe { slot.assume_init_ref() };
            let x0 = (q.a * t0 + q.b) * t0 + q.c;
            let x1 = (q.a * t1 + q.b) * t1 + q.c;
            v0 = W::select(x0.gt(W::splat(0.0)), v0 + *f * x0 * x0 * x0, v0);
            v1 = W::select(x1.gt(W::splat(0.0)), v1 + *f * x1 * x1 * x1, v1);
        }
        (v0, v1)
    }

    /// Value and derivative at t of every lane ([`crate::ray::OneObject::eval`]).
    #[inline(always)]
    pub(super) fn eval(&self, t: W) -> (W, W) {
        let q = &self.base;
        let mut v = (q.a * t + q.b) * t + q.c;
        let mut d = q.a2 * t + q.b;
        for slot in &self.perts[..self.n] {
            // SAFETY: the first n slots are written by `load`.
            let (q, f, f3) = unsafe { slot.assume_init_ref() };
            let x = (q.a * t + q.b) * t + q.c;
            let dq = q.a2 * t + q.b;
            let pos = x.gt(W::splat(0.0));
            v = W::select(pos, v + *f * x * x * x, v);
            d = W::select(pos, d + *f3 * x * x * dq, d);
        }
        (v, d)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::packet::v4::V4;
    use fbs_core::builtin::SplitMix64;
    use fbs_core::glam::DVec3;

    /// [`along_any`] of four directions, with AVX2.
    #[target_feature(enable = "avx2")]
    fn along4(q: &Quadric, eye: DVec3, d: &[DVec3; 4]) -> [[f64; MAX_LANES]; 3] {
        let mut lanes = [[0.0; MAX_LANES]; 3];
        for (k, d) in d.iter().enumerate() {
            for j in 0..3 {
                lanes[j][k] = d[j];
            }
        }
        let d = lanes.each_ref().map(V4::from_lanes);
        let t = along_any(q, &AtEye::new(q, eye), &d);
        [t.a.to_lanes(), t.b.to_lanes(), t.c.to_lanes()]
    }

    /// [`persp_lanes`]'s gather and clip of packet `p`'s rays on `W`: `[s0, s1, tmin, d (3),
    /// entry (3)]` lane by lane.
    #[inline(always)]
    fn gathered<W: Wide>(rays: &[fbs_core::Ray], p: &Packet) -> [[f64; MAX_LANES]; 9] {
        let [d0, d1, d2, tmin, tmax, e0, e1, e2] = W::ray_lanes(&lane_rays::<W>(rays, p));
        let (s0, s1) = clip(p.s0, p.s1, tmin, tmax);
        [s0, s1, tmin, d0, d1, d2, e0, e1, e2].map(W::to_lanes)
    }

    #[target_feature(enable = "avx2")]
    fn gathered4(rays: &[fbs_core::Ray], p: &Packet) -> [[f64; MAX_LANES]; 9] {
        gathered::<V4>(rays, p)
    }

    #[target_feature(enable = "avx512f,avx2")]
    fn gathered8(rays: &[fbs_core::Ray], p: &Packet) -> [[f64; MAX_LANES]; 9] {
        gathered::<crate::packet::v8::V8>(rays, p)
    }

    /// The perspective packets' lanes, gathered by vector loads and transposes, are the rays'
    /// fields read one by one (lanes past `n` repeating lane 0's ray), their segments clipped as
    /// `f64::max` and `f64::min` clip them, cell ends NaN and equal to the rays' included, on
    /// every packet width this CPU has (the Off width reads the rays one by one itself).
    #[test]
    fn perspective_lanes_are_the_rays_fields() {
        let mut g = SplitMix64(5);
        let mut u = |lo: f64, hi: f64| lo + (hi - lo) * (g.next_u64() % 1_000_001) as f64 / 1e6;
        let rays: Vec<fbs_core::Ray> = (0..64)
            .map(|_| {
                let tmin = u(0.5, 3.0);
                fbs_core::Ray {
                    origin: DVec3::new(u(-1.0, 1.0), u(-1.0, 1.0), 3.0),
                    dir: DVec3::new(u(-1.0, 1.0), u(-1.0, 1.0), u(-1.0, 1.0)),
                    tmin,
                    tmax: tmin + u(0.0, 2.0),
                    entry_normal: DVec3::new(u(-1.0, 1.0), u(-1.0, 1.0), u(-1.0, 1.0)),
                }
            })
            .collect();
        type Gather = fn(&[fbs_core::Ray], &Packet) -> [[f64; MAX_LANES]; 9];
        let widths: [(usize, Gather); 2] = [
            // SAFETY (both): called below only where the CPU has the features.
            (4, |r, p| unsafe { gathered4(r, p) }),
            (8, |r, p| unsafe { gathered8(r, p) }),
        ];
        let has = [
            is_x86_feature_detected!("avx2"),
            is_x86_feature_detected!("avx512f") && is_x86_feature_detected!("avx2"),
        ];
        let mut tried = 0;
        for ((lanes, f), has) in widths.into_iter().zip(has) {
            if !has {
                continue;
            }
            for i in 0..500 {
                let n = 1 + i % lanes;
                let mut idx = [0; MAX_LANES];
                for slot in &mut idx[..n] {
                    *slot = (u(0.0, 1.0) * (rays.len() - 1) as f64).round() as u32;
                }
                let r0 = &rays[idx[0] as usize];
                let (s0, s1) = match i % 4 {
                    0 => (f64::NAN, f64::NAN),
                    1 => (r0.tmin, r0.tmax),
                    _ => (u(0.0, 3.0), u(2.0, 5.0)),
                };
                let p = Packet {
                    n,
                    cap: lanes,
                    idx,
                    fi: [0; MAX_LANES],
                    x: [0.0; MAX_LANES],
                    y: [0.0; MAX_LANES],
                    z: 3.0,
                    s0,
                    s1,
                };
                let got = f(&rays, &p);
                for k in 0..lanes {
                    let r = &rays[idx[if k < n { k } else { 0 }] as usize];
                    let want = [
                        s0.max(r.tmin),
                        s1.min(r.tmax),
                        r.tmin,
                        r.dir.x,
                        r.dir.y,
                        r.dir.z,
                        r.entry_normal.x,
                        r.entry_normal.y,
                        r.entry_normal.z,
                    ];
                    for j in 0..9 {
                        assert_eq!(
                            got[j][k].to_bits(),
                            want[j].to_bits(),
                            "width {lanes}, packet {i}, lane {k}, value {j}"
                        );
                    }
                }
            }
            tried += 1;
        }
        assert!(tried > 0 || !has[0], "no width tried");
    }

    /// The packets' quadratics along the perspective camera's rays are [`Quadric::along`]'s
    /// bit for bit, for sphere-shaped quadrics (whose cross products `along_any` leaves out),
    /// axis-aligned ellipsoids and hyperboloids, and general quadrics, along unit directions
    /// with and without zero components.
    #[test]
    fn perspective_quadratics_are_the_scalar_ones() {
        if !is_x86_feature_detected!("avx2") {
            return;
        }
        let mut g = SplitMix64(17);
        let mut u = |lo: f64, hi: f64| lo + (hi - lo) * (g.next_u64() % 1_000_001) as f64 / 1e6;
        let mut diagonal = 0;
        for i in 0..4000 {
            let m = DVec3::new(u(-1.0, 1.0), u(-1.0, 1.0), u(-1.0, 1.0));
            let q = match i % 4 {
                0 => Quadric::sphere(m, u(0.05, 0.9)),
                1 => {
                    let s = Quadric::sphere(m, u(0.05, 0.9));
                    let mut c = s.c;
                    c[0] *= u(0.2, 5.0);
                    c[2] *= u(0.2, 5.0);
                    Quadric { c }
                }
                2 => {
                    let mut c = Quadric::sphere(m, 0.5).c;
                    c[1] = -c[1];
                    Quadric { c }
                }
                _ => Quadric {
                    c: std::array::from_fn(|_| u(-3.0, 3.0)),
                },
            };
            let eye = DVec3::new(u(-4.0, 4.0), u(-4.0, 4.0), u(-4.0, 4.0));
            let d: [DVec3; 4] = std::array::from_fn(|k| {
                let v = DVec3::new(u(-1.0, 1.0), u(-1.0, 1.0), u(-1.0, 1.0));
                // Zero components in some lanes: a camera looking along an axis.
                let v = match (i + k) % 5 {
                    0 => DVec3::new(0.0, v.y, v.z),
                    1 => DVec3::new(v.x, 0.0, 0.0),
                    _ => v,
                };
                fbs_core::quadric::unit(v).unwrap_or(DVec3::X)
            });
            diagonal += AtEye::new(&q, eye).diagonal as usize;
            // SAFETY: the CPU has AVX2 (checked above).
            let got = unsafe { along4(&q, eye, &d) };
            for (k, d) in d.iter().enumerate() {
                let want = q.along(eye, *d);
                let bits = |v: [f64; 3]| v.map(f64::to_bits);
                assert_eq!(
                    bits([got[0][k], got[1][k], got[2][k]]),
                    bits([want.a, want.b, want.c]),
                    "{q:?} along {d}"
                );
            }
        }
        assert!(
            (1500..=2500).contains(&diagonal),
            "{diagonal} diagonal quadrics"
        );
    }
}
