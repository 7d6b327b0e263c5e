//! Packets of rays of any direction (the perspective camera): the closed-form first root of
//! one object's base quadric along each lane's ray, for the cells where the program is that
//! object without an active perturbation. Each lane does the operations of the scalar path
//! ([`fbs_core::Quadric::along`], then [`crate::roots::first_nonnegative`]), so the roots are
//! the scalar ones bit for bit; the hit records stay scalar.

use fbs_core::Quadric;
use glam::DVec3;

use super::closed::first_nonnegative;
use super::lanes::{L, MAX_LANES};
use super::terms::{q_eval, q_grad, Along, PV};
use super::v4::V4;
use super::v8::V8;
use super::wide::Wide;
use super::width::{Kind, Simd};

/// The rays of a packet: their pixels in the tile, origins, directions and segments (lanes
/// `n..` repeat lane 0 once padded).
pub(crate) struct AnyRays {
    pub n: usize,
    pub cap: usize,
    /// Pixel index in the tile.
    pub idx: [u32; MAX_LANES],
    o: [L; 3],
    d: [L; 3],
    s0: L,
    s1: L,
}

impl AnyRays {
    pub fn new(simd: Simd) -> Self {
        AnyRays {
            n: 0,
            cap: simd.lanes(),
            idx: [0; MAX_LANES],
            o: [[0.0; MAX_LANES]; 3],
            d: [[0.0; MAX_LANES]; 3],
            s0: [0.0; MAX_LANES],
            s1: [0.0; MAX_LANES],
        }
    }

    /// Add the ray `o + t d` over `[s0, s1]` of tile pixel `idx`; true when the packet is full.
    #[inline]
    pub fn push(&mut self, idx: u32, o: DVec3, d: DVec3, s0: f64, s1: f64) -> bool {
        let k = self.n;
        self.idx[k] = idx;
        for j in 0..3 {
            self.o[j][k] = o[j];
            self.d[j][k] = d[j];
        }
        self.s0[k] = s0;
        self.s1[k] = s1;
        self.n += 1;
        self.n == self.cap
    }

    fn pad(&mut self) {
        for k in self.n..MAX_LANES {
            for j in 0..3 {
                self.o[j][k] = self.o[j][0];
                self.d[j][k] = self.d[j][0];
            }
            self.s0[k] = self.s0[0];
            self.s1[k] = self.s1[0];
        }
    }
}

/// `q.along(o, d)` lane by lane (the operations of [`Quadric::along`]).
#[inline(always)]
fn along_any<W: Wide>(q: &Quadric, o: &[W; 3], d: &[W; 3]) -> Along<W> {
    let c = q.c.map(W::splat);
    let a = c[0] * d[0] * d[0]
        + c[1] * d[1] * d[1]
        + c[2] * d[2] * d[2]
        + c[3] * d[0] * d[1]
        + c[4] * d[0] * d[2]
        + c[5] * d[1] * d[2];
    let g = q_grad(q, o[0], o[1], o[2]);
    Along {
        a,
        a2: a,
        b: g[0] * d[0] + g[1] * d[1] + g[2] * d[2],
        c: q_eval(q, o[0], o[1], o[2]),
    }
}

#[inline(always)]
fn roots_body<W: Wide>(q: &Quadric, p: &AnyRays) -> (u32, L) {
    let o = p.o.each_ref().map(W::from_lanes);
    let d = p.d.each_ref().map(W::from_lanes);
    let t = along_any(q, &o, &d);
    let pv = PV {
        x: o[0],
        y: o[1],
        z: o[2],
        s0: W::from_lanes(&p.s0),
        s1: W::from_lanes(&p.s1),
    };
    let (hit, r, linear) = first_nonnegative(&t, &pv);
    let (mut hit, mut r) = (W::bits(hit), r.to_lanes());
    let linear = W::bits(linear);
    if linear != 0 {
        // Degenerate (linear) lanes: the scalar function, as the closed-form packets do.
        let (a, b, c) = (t.a.to_lanes(), t.b.to_lanes(), t.c.to_lanes());
        for k in 0..W::N {
            if linear >> k & 1 == 1 {
                match crate::roots::first_nonnegative(a[k], b[k], c[k], p.s0[k], p.s1[k]) {
                    Some(x) => {
                        hit |= 1 << k;
                        r[k] = x;
                    }
                    None => hit &= !(1 << k),
                }
            }
        }
    }
    (hit, r)
}

#[target_feature(enable = "avx2")]
fn roots_avx2(q: &Quadric, p: &AnyRays) -> (u32, L) {
    roots_body::<V4>(q, p)
}

#[target_feature(enable = "avx512f,avx2")]
fn roots_avx512(q: &Quadric, p: &AnyRays) -> (u32, L) {
    roots_body::<V8>(q, p)
}

/// Per lane below `p.n`: whether the ray meets `{q >= 0}` in its segment (bit k) and the
/// first such parameter ([`crate::roots::first_nonnegative`] of `q.along(o, d)`). The packet
/// was made for `simd`.
pub(crate) fn first_roots(simd: Simd, q: &Quadric, p: &mut AnyRays) -> (u32, L) {
    debug_assert!(p.n > 0 && p.cap == simd.lanes());
    p.pad();
    // SAFETY: a `Simd` is made only for a width the CPU runs (`Simd::new`).
    let (hit, t) = unsafe {
        match simd.kind() {
            Kind::Avx512 => roots_avx512(q, p),
            Kind::Avx2 => roots_avx2(q, p),
        }
    };
    (hit & ((1u32 << p.n) - 1), t)
}
