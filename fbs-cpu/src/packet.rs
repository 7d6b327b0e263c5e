//! Ray packets: the per-pixel work of one-object orthographic cells, [`LANES`] rays at a time.
//!
//! Most pixels of a one-object scene under the orthographic camera end in one of two cells:
//! a cell where no perturbation is active (the base quadric alone: a closed-form root) or a
//! cell where F is proven monotone along every ray (a sign test at the two ends and a
//! safeguarded Newton refinement). Both do the same arithmetic on every ray of the cell — the
//! same terms, the same constants, only the ray origins differ — so the rays are grouped into
//! packets and every step (the quadratics along the rays, the root, Newton's iterations, the
//! gradient and normal, the shading) runs over the packet's lanes with vector instructions:
//! the steps are written on four-lane AVX registers ([`v`]) with selects instead of branches,
//! in functions compiled with AVX2 enabled, used after a run-time check ([`available`]). The
//! module exists on x86-64 only; elsewhere, and on CPUs without AVX2, the same cells take the
//! scalar path.
//!
//! Every lane does exactly the operations of the scalar path, in the same order
//! ([`crate::methods::first_nonnegative`], [`crate::ray::OneObject::eval`],
//! [`crate::ray::refine_with`], [`crate::ray::hit_at`], the shading of [`crate::out::Shader`]):
//! the frames are bit-identical (`tests::packets_match_scalar` and the frame tests in
//! `tests/packets.rs`).

use std::mem::MaybeUninit;

use fbs_core::bound::Counters;
use fbs_core::{FlatScene, Quadric};

use crate::out::{powi_shininess, Shader};
use crate::ray::ONE_OBJECT_MAX;
use fbs_core::shade::{AMBIENT, SPECULAR};

/// Rays per packet.
pub const LANES: usize = 4;

type L = [f64; LANES];

/// The rays of a packet: their pixels and the x and y of their origins (lanes `n..` repeat
/// lane 0). The origins' z and the segment `[s0, s1]` are the same for every ray of a cell
/// (parallel rays entering the bounds through the same face), given with the packet.
#[derive(Clone, Copy)]
pub(crate) struct Packet {
    pub n: usize,
    /// Pixel index in the tile.
    pub idx: [u32; LANES],
    /// Pixel index in the frame.
    pub fi: [usize; LANES],
    pub x: L,
    pub y: L,
    /// The common origin z and segment of the rays.
    pub z: f64,
    pub s0: f64,
    pub s1: f64,
}

impl Packet {
    pub fn new(z: f64, s0: f64, s1: f64) -> Self {
        Packet {
            n: 0,
            idx: [0; LANES],
            fi: [0; LANES],
            x: [0.0; LANES],
            y: [0.0; LANES],
            z,
            s0,
            s1,
        }
    }

    /// Add a ray; true when the packet is full.
    #[inline(always)]
    pub fn push(&mut self, idx: u32, fi: usize, x: f64, y: f64) -> bool {
        let k = self.n;
        self.idx[k] = idx;
        self.fi[k] = fi;
        self.x[k] = x;
        self.y[k] = y;
        self.n += 1;
        self.n == LANES
    }

    /// Fill the unused lanes with lane 0 (their results are ignored).
    #[inline]
    fn pad(&mut self) {
        for k in self.n..LANES {
            self.x[k] = self.x[0];
            self.y[k] = self.y[0];
        }
    }
}

/// What a packet resolved: per lane, whether it hit, and the hit's depth, normal and colour.
pub(crate) struct Resolved {
    pub hit: [bool; LANES],
    pub t: L,
    pub n: [L; 3],
    pub rgba: [[u8; 4]; LANES],
}

/// The constant data of a packet job: the object, its perturbations active in the cell, the
/// ray direction (the orthographic -z), the entry face of the rays and the shading.
pub(crate) struct Job<'a> {
    /// The object's base quadric.
    pub base: &'a Quadric,
    /// The active perturbations of the object: the quadric and form factor of each.
    pub perts: &'a [(&'a Quadric, f64)],
    /// Albedo of the object.
    pub albedo: [f64; 3],
    /// Entry parameter of the rays into the bounds (the same for every orthographic ray).
    pub tmin: f64,
    /// Outward normal of the entry face.
    pub entry_normal: [f64; 3],
    /// Depth precision (Newton's tolerance is far below it).
    pub eps: f64,
    pub shader: &'a Shader,
}

mod v {
    //! Four f64 lanes in an AVX register: the few operations the packets need, each the IEEE
    //! operation of the scalar code (so every lane rounds exactly like the scalar path).
    //! Only used inside functions compiled with AVX2 enabled, after a run-time check.
    #![allow(unsafe_op_in_unsafe_fn)]
    use std::arch::x86_64::*;
    use std::ops::{Add, BitAnd, BitOr, Div, Mul, Not, Sub};

    /// Four lanes.
    #[derive(Clone, Copy)]
    pub struct V(pub __m256d);
    /// Four lane masks (all bits set: true).
    #[derive(Clone, Copy)]
    pub struct M(pub __m256d);

    macro_rules! bin {
        ($t:ident, $f:ident, $i:ident) => {
            impl $t for V {
                type Output = V;
                #[inline(always)]
                fn $f(self, o: V) -> V {
                    // SAFETY: only reached from AVX2 code (see the module docs).
                    V(unsafe { $i(self.0, o.0) })
                }
            }
        };
    }
    bin!(Add, add, _mm256_add_pd);
    bin!(Sub, sub, _mm256_sub_pd);
    bin!(Mul, mul, _mm256_mul_pd);
    bin!(Div, div, _mm256_div_pd);

    impl BitAnd for M {
        type Output = M;
        #[inline(always)]
        fn bitand(self, o: M) -> M {
            M(unsafe { _mm256_and_pd(self.0, o.0) })
        }
    }
    impl BitOr for M {
        type Output = M;
        #[inline(always)]
        fn bitor(self, o: M) -> M {
            M(unsafe { _mm256_or_pd(self.0, o.0) })
        }
    }
    impl Not for M {
        type Output = M;
        #[inline(always)]
        fn not(self) -> M {
            M(unsafe { _mm256_xor_pd(self.0, _mm256_castsi256_pd(_mm256_set1_epi64x(-1))) })
        }
    }

    impl M {
        /// Lane k's flag in bit k.
        #[inline(always)]
        pub fn bits(self) -> u32 {
            unsafe { _mm256_movemask_pd(self.0) as u32 }
        }
        /// The lanes of a bool array.
        #[inline(always)]
        pub fn from_bools(b: [bool; 4]) -> M {
            let f = |x: bool| if x { -1i64 } else { 0 };
            M(unsafe {
                _mm256_castsi256_pd(_mm256_setr_epi64x(f(b[0]), f(b[1]), f(b[2]), f(b[3])))
            })
        }
        /// As a bool array.
        #[inline(always)]
        pub fn bools(self) -> [bool; 4] {
            let b = self.bits();
            [b & 1 != 0, b & 2 != 0, b & 4 != 0, b & 8 != 0]
        }
    }

    macro_rules! cmp {
        ($f:ident, $p:ident) => {
            #[inline(always)]
            pub fn $f(self, o: V) -> M {
                M(unsafe { _mm256_cmp_pd::<$p>(self.0, o.0) })
            }
        };
    }

    impl V {
        #[inline(always)]
        pub fn splat(x: f64) -> V {
            V(unsafe { _mm256_set1_pd(x) })
        }
        #[inline(always)]
        pub fn load(a: &[f64; 4]) -> V {
            V(unsafe { _mm256_loadu_pd(a.as_ptr()) })
        }
        /// The lanes from four scalars (element loads: an array just written element by
        /// element is not read back as one vector, which would wait for the stores to drain
        /// instead of forwarding them).
        #[inline(always)]
        pub fn gather4(a: &[f64; 4]) -> V {
            // Volatile: kept as four loads (LLVM would merge plain ones into the vector load).
            let e = |k: usize| unsafe { std::ptr::read_volatile(&a[k]) };
            V(unsafe { _mm256_setr_pd(e(0), e(1), e(2), e(3)) })
        }
        #[inline(always)]
        pub fn store(self) -> [f64; 4] {
            let mut a = [0.0; 4];
            unsafe { _mm256_storeu_pd(a.as_mut_ptr(), self.0) };
            a
        }
        #[inline(always)]
        pub fn sqrt(self) -> V {
            V(unsafe { _mm256_sqrt_pd(self.0) })
        }
        /// `|x|` (the sign bit cleared, as `f64::abs`).
        #[inline(always)]
        pub fn abs(self) -> V {
            V(unsafe { _mm256_andnot_pd(_mm256_set1_pd(-0.0), self.0) })
        }
        /// `-x` (the sign bit flipped, as unary minus).
        #[inline(always)]
        pub fn neg(self) -> V {
            V(unsafe { _mm256_xor_pd(_mm256_set1_pd(-0.0), self.0) })
        }
        /// `x.max(0.0)` for x not NaN or NaN (`f64::max` returns 0 then, as MAXPD does);
        /// on ±0 the sign may differ, which callers square away.
        #[inline(always)]
        pub fn max0(self) -> V {
            V(unsafe { _mm256_max_pd(self.0, _mm256_setzero_pd()) })
        }
        /// `if m { a } else { b }` per lane.
        #[inline(always)]
        pub fn select(m: M, a: V, b: V) -> V {
            V(unsafe { _mm256_blendv_pd(b.0, a.0, m.0) })
        }
        cmp!(lt, _CMP_LT_OQ);
        cmp!(le, _CMP_LE_OQ);
        cmp!(gt, _CMP_GT_OQ);
        cmp!(ge, _CMP_GE_OQ);
        cmp!(eq, _CMP_EQ_OQ);
        // `!=` is true on NaN, as in Rust.
        cmp!(ne, _CMP_NEQ_UQ);
    }
}

use v::{M, V};

/// The orthographic ray direction.
const DIR: [f64; 3] = [0.0, 0.0, -1.0];

/// `q.eval(o)` lane by lane (the operations of [`Quadric::eval`]).
#[inline(always)]
fn q_eval(q: &Quadric, x: V, y: V, z: V) -> V {
    let c = q.c.map(V::splat);
    x * (c[0] * x + c[3] * y + c[4] * z + c[6])
        + y * (c[1] * y + c[5] * z + c[7])
        + z * (c[2] * z + c[8])
        + c[9]
}

/// `q.grad(p)` lane by lane (the operations of [`Quadric::grad`]).
#[inline(always)]
fn q_grad(q: &Quadric, x: V, y: V, z: V) -> [V; 3] {
    let c = q.c.map(V::splat);
    let two = V::splat(2.0);
    [
        two * c[0] * x + c[3] * y + c[4] * z + c[6],
        two * c[1] * y + c[3] * x + c[5] * z + c[7],
        two * c[2] * z + c[4] * x + c[5] * y + c[8],
    ]
}

/// The quadratic of one term along the packet's rays ([`crate::ray::along_ortho`]).
#[derive(Clone, Copy)]
struct Along {
    a: V,
    b: V,
    c: V,
}

/// The packet's origins and segments as lanes.
#[derive(Clone, Copy)]
struct PV {
    x: V,
    y: V,
    z: V,
    s0: V,
    s1: V,
}

#[inline(always)]
fn lanes(p: &Packet) -> PV {
    PV {
        x: V::gather4(&p.x),
        y: V::gather4(&p.y),
        z: V::splat(p.z),
        s0: V::splat(p.s0),
        s1: V::splat(p.s1),
    }
}

#[inline(always)]
fn along(q: &Quadric, p: &PV) -> Along {
    let c = &q.c;
    let b = (V::splat(2.0) * V::splat(c[2]) * p.z
        + V::splat(c[4]) * p.x
        + V::splat(c[5]) * p.y
        + V::splat(c[8]))
    .neg();
    Along {
        a: V::splat(c[2]),
        b,
        c: q_eval(q, p.x, p.y, p.z),
    }
}

/// The terms of a one-object job along the packet's rays.
struct Terms {
    base: Along,
    /// The first `n` are written.
    perts: [MaybeUninit<(Along, V)>; ONE_OBJECT_MAX],
    n: usize,
}

impl Terms {
    /// The base alone; [`Terms::load`] writes the perturbations in place (the struct is a
    /// kilobyte: built where it stays, not returned).
    #[inline(always)]
    fn new(job: &Job, p: &PV) -> Self {
        Terms {
            base: along(job.base, p),
            perts: [const { MaybeUninit::uninit() }; ONE_OBJECT_MAX],
            n: 0,
        }
    }

    #[inline(always)]
    fn load(&mut self, job: &Job, p: &PV) {
        for (slot, (q, f)) in self.perts.iter_mut().zip(job.perts) {
            slot.write((along(q, p), V::splat(*f)));
        }
        self.n = job.perts.len();
    }

    /// Value and derivative at t of every lane ([`crate::ray::OneObject::eval`]).
    #[inline(always)]
    fn eval(&self, t: V) -> (V, V) {
        let two = V::splat(2.0);
        let three = V::splat(3.0);
        let q = &self.base;
        let mut v = (q.a * t + q.b) * t + q.c;
        let mut d = two * q.a * t + q.b;
        for slot in &self.perts[..self.n] {
            // SAFETY: the first n slots are written by `load`.
            let (q, f) = unsafe { slot.assume_init_ref() };
            let x = (q.a * t + q.b) * t + q.c;
            let dq = two * q.a * t + q.b;
            let pos = x.gt(V::splat(0.0));
            v = V::select(pos, v + *f * x * x * x, v);
            d = V::select(pos, d + three * *f * x * x * dq, d);
        }
        (v, d)
    }
}

/// [`crate::methods::first_nonnegative`] lane by lane: the hit mask and root; lanes where the
/// quadratic is degenerate (linear) are flagged for the scalar function.
#[inline(always)]
fn first_nonnegative(t: &Along, p: &PV) -> (M, V, M) {
    let zero = V::splat(0.0);
    let (a, b, c, t0, t1) = (t.a, t.b, t.c, p.s0, p.s1);
    let inside = ((a * t0 + b) * t0 + c).ge(zero);
    // scale = max(|a|, |b|, |c|) (no NaN here: the inputs are finite).
    let (aa, ab, ac) = (a.abs(), b.abs(), c.abs());
    let m = V::select(ab.gt(aa), ab, aa);
    let scale = V::select(ac.gt(m), ac, m);
    let linear = !inside & aa.le(V::splat(1e-14) * scale);
    let disc = b * b - V::splat(4.0) * a * c;
    let sq = disc.sqrt();
    let q = V::splat(-0.5) * (b + V::select(b.ge(zero), sq, sq.neg()));
    let nz = q.ne(zero);
    let r0 = V::select(nz, q / a, zero);
    let r1 = V::select(nz, c / q, zero);
    let swap = r0.gt(r1);
    let lo = V::select(swap, r1, r0);
    let hi = V::select(swap, r0, r1);
    let after_lo = lo.gt(t0);
    let r = V::select(after_lo, lo, hi);
    let found = disc.ge(zero) & (after_lo | hi.gt(t0)) & r.le(t1);
    // The root is after t0, so `root.max(t0)` is the root.
    (inside | found, V::select(inside, t0, r), linear)
}

/// [`crate::ray::refine_with`] lane by lane on the lanes of `todo` (brackets `[a, b]` with
/// `f(a) = fa < 0 <= f(b) = fb`), the lanes iterating together until each has returned.
#[inline(always)]
fn refine(terms: &Terms, a: V, b: V, fa: V, fb: V, eps: f64, todo: M) -> V {
    let zero = V::splat(0.0);
    let half = V::splat(0.5);
    let (mut lo, mut hi) = (a, b);
    let mut t = V::select(fb.gt(fa), a - fa * (b - a) / (fb - fa), half * (a + b));
    let tol_b = V::splat(1e-13) * (V::splat(1.0) + b.abs());
    let tol_e = V::splat(eps * 1e-3);
    let tol = V::select(tol_b.gt(tol_e), tol_b, tol_e);
    let mut out = b;
    let mut live = todo;
    for _ in 0..100 {
        if live.bits() == 0 {
            return out;
        }
        let (f, df) = terms.eval(t);
        let up = f.ge(zero);
        hi = V::select(up, t, hi);
        lo = V::select(up, lo, t);
        let stop = f.eq(zero) | (hi - lo).le(tol);
        let step = V::select(df.ne(zero), f / df, V::splat(f64::INFINITY));
        let tn = t - step;
        let inside = tn.gt(lo) & tn.lt(hi);
        let close = inside & step.abs().le(tol);
        let done = stop | close;
        out = V::select(live & done, V::select(stop, hi, tn), out);
        live = live & !done;
        t = V::select(inside, tn, half * (lo + hi));
    }
    // Lanes still iterating after 100 steps return their upper bracket end.
    V::select(live, hi, out)
}

/// Hit records and colours of the lanes at depths `t` ([`crate::ray::hit_at`] and the
/// shader): the normal of the base quadric plus the job's perturbations that are positive at
/// the hit, or the entry face's normal at the entry.
#[inline(always)]
fn finish(job: &Job, p: &PV, hit: M, t: V, out: &mut Resolved) {
    let zero = V::splat(0.0);
    let px = p.x + t * V::splat(DIR[0]);
    let py = p.y + t * V::splat(DIR[1]);
    let pz = p.z + t * V::splat(DIR[2]);
    let mut g = q_grad(job.base, px, py, pz);
    for (q, f) in job.perts {
        let v = q_eval(q, px, py, pz);
        let h = q_grad(q, px, py, pz);
        let k = V::splat(3.0) * V::splat(*f) * v * v;
        let pos = v.gt(zero);
        for j in 0..3 {
            g[j] = V::select(pos, g[j] + k * h[j], g[j]);
        }
    }
    let len = (g[0] * g[0] + g[1] * g[1] + g[2] * g[2]).sqrt();
    let ok = len.gt(zero) & len.lt(V::splat(f64::INFINITY));
    let entry = t.le(V::splat(job.tmin));
    let m1 = V::splat(-1.0);
    let mut n = [[0.0; LANES]; 3];
    let mut nl = [V::splat(0.0); 3];
    for j in 0..3 {
        let nv = m1 * g[j] / len;
        let fallback = V::select(entry, V::splat(job.entry_normal[j]), V::splat(-DIR[j]));
        nl[j] = V::select(ok & !entry, nv, fallback);
        n[j] = nl[j].store();
    }
    shade(job, &nl, &mut out.rgba);
    out.hit = hit.bools();
    out.t = t.store();
    out.n = n;
}

/// [`crate::out::Shader::rgba`] of the lanes' normals under the fixed orthographic view: the
/// operations of the scalar shader, lane by lane; the sRGB table per lane.
#[inline(always)]
fn shade(job: &Job, n: &[V; 3], out: &mut [[u8; 4]; LANES]) {
    debug_assert!(job.shader.fixed());
    let zero = V::splat(0.0);
    let mut diffuse = V::splat(AMBIENT);
    let mut spec = zero;
    for l in job.shader.lamps() {
        let d = l.direction.map(V::splat);
        let i = V::splat(l.intensity);
        let ndl = n[0] * d[0] + n[1] * d[1] + n[2] * d[2];
        let lit = ndl.gt(zero);
        diffuse = V::select(lit, diffuse + i * ndl, diffuse);
        if let Some(h) = l.half {
            let h = h.map(V::splat);
            let ndh = (n[0] * h[0] + n[1] * h[1] + n[2] * h[2]).max0();
            let s = spec + i * V::splat(SPECULAR) * powi_shininess(ndh, V::splat(1.0));
            spec = V::select(lit, s, spec);
        }
    }
    let mut c = [[0.0; LANES]; 3];
    for (j, cj) in c.iter_mut().enumerate() {
        let x = V::splat(job.albedo[j]) * diffuse + spec;
        // `clamp(0, 1)`: below 0 is 0, above 1 is 1 (NaN passes, as in `f64::clamp`).
        let x = V::select(x.lt(zero), zero, x);
        *cj = V::select(x.gt(V::splat(1.0)), V::splat(1.0), x).store();
    }
    for (k, o) in out.iter_mut().enumerate() {
        *o = [
            job.shader.srgb8(c[0][k]),
            job.shader.srgb8(c[1][k]),
            job.shader.srgb8(c[2][k]),
            255,
        ];
    }
}

/// The closed-form job: no perturbation active (`job.perts` empty).
#[inline(always)]
fn plain_body(job: &Job, p: &Packet, out: &mut Resolved) {
    let pv = lanes(p);
    let terms = along(job.base, &pv);
    let (hit, t, linear) = first_nonnegative(&terms, &pv);
    let (mut hit, mut t) = (hit, t);
    if linear.bits() != 0 {
        let (a, b, c) = (terms.a.store(), terms.b.store(), terms.c.store());
        let mut h = hit.bools();
        let mut ts = t.store();
        for (k, l) in linear.bools().into_iter().enumerate() {
            if l {
                match crate::methods::first_nonnegative(a[k], b[k], c[k], p.s0, p.s1) {
                    Some(r) => {
                        h[k] = true;
                        ts[k] = r;
                    }
                    None => h[k] = false,
                }
            }
        }
        hit = M::from_bools(h);
        t = V::load(&ts);
    }
    finish(job, &pv, hit, t, out);
}

/// The monotone job: per lane the signs at the segment's ends decide, a sign change is refined
/// by safeguarded Newton ([`crate::subdivide`]'s `solve_monotone`).
#[inline(always)]
fn monotone_body(job: &Job, p: &Packet, out: &mut Resolved) {
    let pv = lanes(p);
    let zero = V::splat(0.0);
    let mut terms = Terms::new(job, &pv);
    terms.load(job, &pv);
    let (fa, _) = terms.eval(pv.s0);
    let (fb, _) = terms.eval(pv.s1);
    let inside = fa.ge(zero);
    let todo = !inside & fb.ge(zero);
    let r = refine(&terms, pv.s0, pv.s1, fa, fb, job.eps, todo);
    let t = V::select(todo, r, pv.s0);
    finish(job, &pv, inside | todo, t, out);
}

#[target_feature(enable = "avx2")]
unsafe fn plain_avx2(job: &Job, p: &Packet, out: &mut Resolved) {
    plain_body(job, p, out)
}

#[target_feature(enable = "avx2")]
unsafe fn monotone_avx2(job: &Job, p: &Packet, out: &mut Resolved) {
    monotone_body(job, p, out)
}

/// Whether this CPU runs the packets (x86-64 with AVX2); elsewhere the cells take the scalar
/// path, which computes the same values.
pub(crate) fn available() -> bool {
    std::arch::is_x86_feature_detected!("avx2")
}

/// Resolve a packet: the closed-form root when the job has no perturbation, otherwise the
/// monotone solve. The packet's unused lanes are padded; `out` holds one result per lane.
/// Only called where [`available`] said yes.
pub(crate) fn resolve(job: &Job, p: &mut Packet, out: &mut Resolved) {
    debug_assert!(p.n > 0 && job.perts.len() <= ONE_OBJECT_MAX);
    p.pad();
    // SAFETY: the caller checked `available()`: the CPU has AVX2.
    unsafe {
        if job.perts.is_empty() {
            plain_avx2(job, p, out)
        } else {
            monotone_avx2(job, p, out)
        }
    }
}

impl Resolved {
    pub fn new() -> Self {
        Resolved {
            hit: [false; LANES],
            t: [0.0; LANES],
            n: [[0.0; LANES]; 3],
            rgba: [[0; 4]; LANES],
        }
    }
}

/// Count a packet's work like the scalar path: one cell and the job's terms per ray.
#[inline]
pub(crate) fn count(job: &Job, p: &Packet, counters: &mut Counters) {
    counters.cells += p.n as u64;
    counters.terms += p.n as u64 * (1 + job.perts.len() as u64);
}

/// The perturbations of `active` that belong to object `o` (quadric and form factor, in the
/// order of `active`), with their number; `None` when they are more than [`ONE_OBJECT_MAX`]
/// (the scalar path then takes the cell). Unused slots hold `filler`.
#[allow(clippy::type_complexity)]
pub(crate) fn perts_of<'a>(
    scene: &'a FlatScene,
    o: u32,
    active: &[u32],
    filler: &'a Quadric,
) -> Option<([(&'a Quadric, f64); ONE_OBJECT_MAX], usize)> {
    let mut out = [(filler, 0.0); ONE_OBJECT_MAX];
    let mut n = 0;
    for &i in active {
        let p = &scene.perts[i as usize];
        if p.object != o {
            continue;
        }
        if n == ONE_OBJECT_MAX {
            return None;
        }
        out[n] = (&p.q, p.f);
        n += 1;
    }
    Some((out, n))
}
