//! Ray packets: the per-pixel work of one-object orthographic cells, 4 or 8 rays at a time.
//!
//! Most pixels of a one-object scene under the orthographic camera end in one of two cells:
//! a cell where no perturbation is active (the base quadric alone: a closed-form root) or a
//! cell where F is proven monotone along every ray (a sign test at the two ends and a
//! safeguarded Newton refinement). Both do the same arithmetic on every ray of the cell — the
//! same terms, the same constants, only the ray origins differ — so the rays are grouped into
//! packets and every step (the quadratics along the rays, the root, Newton's iterations, the
//! gradient and normal, the shading and the sRGB table) runs over the packet's lanes with
//! vector instructions. The steps are written once, generic over [`Wide`] (selects instead of
//! branches), and compiled for AVX2 registers of four f64 ([`v4`]) and AVX-512 registers of
//! eight ([`v8`]) in functions with those target features, picked at run time ([`best`],
//! [`crate::Packets`]). The module exists on x86-64 only; elsewhere, and on CPUs without
//! AVX2, the same cells take the scalar path.
//!
//! Every lane does exactly the operations of the scalar path, in the same order
//! ([`crate::methods::first_nonnegative`], [`crate::ray::OneObject::eval`],
//! [`crate::ray::refine_with`], [`crate::ray::hit_at`], the shading of [`crate::out::Shader`]):
//! the frames are bit-identical at every width (`tests/packets.rs`).
//!
//! A packet's Newton refinement is one chain of dependent steps (the terms' sum, a division,
//! the next point), which keeps few of the core's units busy; so a cell's monotone packets, and
//! its searched packets, are solved two at a time ([`resolve_pair`], [`search_pair`]), their
//! iterations interleaved, each with the operations it has alone.

use std::mem::MaybeUninit;
use std::ops::{Add, BitAnd, BitOr, Div, Mul, Not, Sub};

use fbs_core::bound::Counters;
use fbs_core::shade::{AMBIENT, SPECULAR};
use fbs_core::{FlatScene, Quadric};

use crate::out::{powi_shininess, FrameOut, Shader, SRGB_BUCKETS};
use crate::ray::ONE_OBJECT_MAX;

/// Most rays per packet (the AVX-512 width).
pub const MAX_LANES: usize = 8;

pub use crate::Packets;

type L = [f64; MAX_LANES];

/// The rays of a packet: their pixels and the x and y of their origins (lanes `n..` repeat
/// lane 0). The origins' z and the segment `[s0, s1]` are the same for every ray of a cell
/// (parallel rays entering the bounds through the same face), given with the packet.
#[derive(Clone, Copy)]
pub(crate) struct Packet {
    pub n: usize,
    /// Lanes of the packet's width.
    pub cap: usize,
    /// Pixel index in the tile.
    pub idx: [u32; MAX_LANES],
    /// Pixel index in the frame.
    pub fi: [usize; MAX_LANES],
    pub x: L,
    pub y: L,
    /// The common origin z and segment of the rays.
    pub z: f64,
    pub s0: f64,
    pub s1: f64,
}

impl Packet {
    pub fn new(width: Packets, z: f64, s0: f64, s1: f64) -> Self {
        Packet {
            n: 0,
            cap: width.lanes(),
            idx: [0; MAX_LANES],
            fi: [0; MAX_LANES],
            x: [0.0; MAX_LANES],
            y: [0.0; MAX_LANES],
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
        self.n == self.cap
    }

    /// Fill the unused lanes with lane 0 (their results are ignored).
    #[inline]
    fn pad(&mut self) {
        for k in self.n..MAX_LANES {
            self.x[k] = self.x[0];
            self.y[k] = self.y[0];
        }
    }
}

/// What a packet resolved: per lane, whether it hit (bit k of `hit`), and the hit's depth,
/// normal and colour.
pub(crate) struct Resolved {
    pub hit: u32,
    pub t: L,
    pub n: [L; 3],
    /// The colours, from the closed-form job only (the monotone job's hits go through a
    /// [`ShadeQueue`]).
    pub rgba: [[u8; 4]; MAX_LANES],
}

/// Hits waiting for their colour: the shading runs over full packets of hits (any path's,
/// in any order) instead of over each solve's packet, whose lanes are often half empty (rays
/// without a hit in the cell's depth range). Each lane's colour is the scalar shader's, bit
/// for bit, so the frames do not depend on the grouping.
pub(crate) struct ShadeQueue {
    n: usize,
    cap: usize,
    width: Packets,
    fi: [usize; MAX_LANES],
    normal: [L; 3],
    albedo: [L; 3],
}

impl ShadeQueue {
    /// An empty queue for packets of `width` (one the CPU runs).
    pub fn new(width: Packets) -> Self {
        ShadeQueue {
            n: 0,
            cap: width.lanes(),
            width,
            fi: [0; MAX_LANES],
            normal: [[0.0; MAX_LANES]; 3],
            albedo: [[0.0; MAX_LANES]; 3],
        }
    }

    /// Queue frame pixel `fi` (its depth and normal already written) with its unit normal
    /// and albedo; a full queue is shaded into `out` first.
    #[inline]
    pub fn push(
        &mut self,
        fi: usize,
        normal: [f64; 3],
        albedo: [f64; 3],
        shader: &Shader,
        out: &FrameOut,
    ) {
        let k = self.n;
        self.fi[k] = fi;
        for j in 0..3 {
            self.normal[j][k] = normal[j];
            self.albedo[j][k] = albedo[j];
        }
        self.n += 1;
        if self.n == self.cap {
            self.flush(shader, out);
        }
    }

    /// Shade the queued pixels and write their colours.
    pub fn flush(&mut self, shader: &Shader, out: &FrameOut) {
        if self.n == 0 {
            return;
        }
        debug_assert!(shader.fixed());
        for k in self.n..MAX_LANES {
            for j in 0..3 {
                self.normal[j][k] = self.normal[j][0];
                self.albedo[j][k] = self.albedo[j][0];
            }
        }
        let mut rgba = [[0u8; 4]; MAX_LANES];
        // SAFETY: the queue was made for a width the CPU has (`best`).
        unsafe {
            match self.width {
                Packets::Avx512 => shade_avx512(shader, &self.normal, &self.albedo, &mut rgba),
                Packets::Avx2 => shade_avx2(shader, &self.normal, &self.albedo, &mut rgba),
                Packets::Off => unreachable!("no packets without AVX2"),
            }
        }
        for (&fi, &c) in self.fi.iter().zip(&rgba).take(self.n) {
            out.color(fi, c);
        }
        self.n = 0;
    }
}

/// [`shade`] of lanes given as columns.
#[inline(always)]
fn shade_columns<W: Wide>(
    shader: &Shader,
    n: &[L; 3],
    albedo: &[L; 3],
    out: &mut [[u8; 4]; MAX_LANES],
) {
    let n = n.each_ref().map(W::from_lanes);
    let a = albedo.each_ref().map(W::from_lanes);
    shade(shader, &a, &n, out)
}

#[target_feature(enable = "avx2")]
unsafe fn shade_avx2(shader: &Shader, n: &[L; 3], albedo: &[L; 3], out: &mut [[u8; 4]; MAX_LANES]) {
    shade_columns::<V4>(shader, n, albedo, out)
}

#[target_feature(enable = "avx512f,avx2")]
unsafe fn shade_avx512(
    shader: &Shader,
    n: &[L; 3],
    albedo: &[L; 3],
    out: &mut [[u8; 4]; MAX_LANES],
) {
    shade_columns::<V8>(shader, n, albedo, out)
}

/// The constant data of a packet job: the object, its perturbations active in the cell, the
/// ray direction (the orthographic -z), the entry face of the rays and the shading.
pub(crate) struct Job<'a> {
    /// The object's base quadric.
    pub base: &'a Quadric,
    /// The active perturbations of the object.
    pub perts: &'a [&'a fbs_core::FlatPert],
    /// Albedo of the object.
    pub albedo: [f64; 3],
    /// Entry parameter of the rays into the bounds (the same for every orthographic ray).
    pub tmin: f64,
    /// Outward normal of the entry face.
    pub entry_normal: [f64; 3],
    /// Depth precision (Newton's tolerance is far below it).
    pub eps: f64,
    pub shader: &'a Shader,
    /// Whether a search starts at the two halves of its segment (`TileCtx::search_segments`).
    pub split_root: bool,
}

/// A vector of f64 lanes: the operations the packets need, each the IEEE operation of the
/// scalar code (so every lane rounds exactly like the scalar path). The implementations use
/// AVX2 ([`v4::V4`], four lanes) and AVX-512 ([`v8::V8`], eight lanes) and are only used
/// inside functions compiled with those features, after a run-time check.
pub(crate) trait Wide:
    Copy + Add<Output = Self> + Sub<Output = Self> + Mul<Output = Self> + Div<Output = Self>
{
    /// A lane mask.
    type M: Copy + BitAnd<Output = Self::M> + BitOr<Output = Self::M> + Not<Output = Self::M>;
    /// Lanes.
    const N: usize;
    fn splat(x: f64) -> Self;
    /// The first N values, read element by element: an array just written element by element
    /// is not read back as one vector, which would wait for the store buffer to drain (frame
    /// writes included) instead of forwarding the stores.
    fn from_lanes(a: &[f64; MAX_LANES]) -> Self;
    fn to_lanes(self) -> [f64; MAX_LANES];
    fn sqrt(self) -> Self;
    /// `|x|` (the sign bit cleared, as `f64::abs`).
    fn abs(self) -> Self;
    /// `-x` (the sign bit flipped, as unary minus).
    fn neg(self) -> Self;
    /// `x.max(0.0)`: NaN gives 0 as with `f64::max` (MAXPD returns its second operand); on
    /// ±0 the sign may differ, which callers square away.
    fn max0(self) -> Self;
    /// `if m { a } else { b }` per lane.
    fn select(m: Self::M, a: Self, b: Self) -> Self;
    fn lt(self, o: Self) -> Self::M;
    fn le(self, o: Self) -> Self::M;
    fn gt(self, o: Self) -> Self::M;
    fn ge(self, o: Self) -> Self::M;
    fn eq(self, o: Self) -> Self::M;
    /// `!=`: true on NaN, as in Rust.
    fn ne(self, o: Self) -> Self::M;
    /// Lane k's flag in bit k.
    fn bits(m: Self::M) -> u32;
    fn from_bits(b: u32) -> Self::M;
    /// `to_srgb8` of the lanes with the tables of `Shader::srgb_tables` (two gathers): the
    /// value clamped to [0, 1] (NaN to 0, as `Srgb8::get`), its bucket's start and one step.
    fn srgb8(self, steps: &[f64; 256], start: &[i32; SRGB_BUCKETS + 1]) -> [u8; MAX_LANES];
}

macro_rules! ops {
    ($t:ident, $add:ident, $sub:ident, $mul:ident, $div:ident) => {
        impl Add for $t {
            type Output = $t;
            #[inline(always)]
            fn add(self, o: $t) -> $t {
                // SAFETY: only reached from code compiled with the feature (see `Wide`).
                $t(unsafe { $add(self.0, o.0) })
            }
        }
        impl Sub for $t {
            type Output = $t;
            #[inline(always)]
            fn sub(self, o: $t) -> $t {
                $t(unsafe { $sub(self.0, o.0) })
            }
        }
        impl Mul for $t {
            type Output = $t;
            #[inline(always)]
            fn mul(self, o: $t) -> $t {
                $t(unsafe { $mul(self.0, o.0) })
            }
        }
        impl Div for $t {
            type Output = $t;
            #[inline(always)]
            fn div(self, o: $t) -> $t {
                $t(unsafe { $div(self.0, o.0) })
            }
        }
    };
}

mod v4 {
    //! Four lanes in an AVX register (AVX2).
    use super::{Wide, MAX_LANES, SRGB_BUCKETS};
    use std::arch::x86_64::*;
    use std::ops::{Add, BitAnd, BitOr, Div, Mul, Not, Sub};

    #[derive(Clone, Copy)]
    pub struct V4(pub __m256d);
    /// Lane masks (all bits set: true).
    #[derive(Clone, Copy)]
    pub struct M4(pub __m256d);

    ops!(
        V4,
        _mm256_add_pd,
        _mm256_sub_pd,
        _mm256_mul_pd,
        _mm256_div_pd
    );

    impl BitAnd for M4 {
        type Output = M4;
        #[inline(always)]
        fn bitand(self, o: M4) -> M4 {
            M4(unsafe { _mm256_and_pd(self.0, o.0) })
        }
    }
    impl BitOr for M4 {
        type Output = M4;
        #[inline(always)]
        fn bitor(self, o: M4) -> M4 {
            M4(unsafe { _mm256_or_pd(self.0, o.0) })
        }
    }
    impl Not for M4 {
        type Output = M4;
        #[inline(always)]
        fn not(self) -> M4 {
            M4(unsafe { _mm256_xor_pd(self.0, _mm256_castsi256_pd(_mm256_set1_epi64x(-1))) })
        }
    }

    macro_rules! cmp {
        ($f:ident, $p:ident) => {
            #[inline(always)]
            fn $f(self, o: V4) -> M4 {
                M4(unsafe { _mm256_cmp_pd::<$p>(self.0, o.0) })
            }
        };
    }

    impl Wide for V4 {
        type M = M4;
        const N: usize = 4;
        #[inline(always)]
        fn splat(x: f64) -> V4 {
            V4(unsafe { _mm256_set1_pd(x) })
        }
        #[inline(always)]
        fn from_lanes(a: &[f64; MAX_LANES]) -> V4 {
            // Volatile: kept as element loads (plain ones would be merged into a vector load).
            let e = |k: usize| unsafe { std::ptr::read_volatile(&a[k]) };
            V4(unsafe { _mm256_setr_pd(e(0), e(1), e(2), e(3)) })
        }
        #[inline(always)]
        fn to_lanes(self) -> [f64; MAX_LANES] {
            let mut a = [0.0; MAX_LANES];
            unsafe { _mm256_storeu_pd(a.as_mut_ptr(), self.0) };
            a
        }
        #[inline(always)]
        fn sqrt(self) -> V4 {
            V4(unsafe { _mm256_sqrt_pd(self.0) })
        }
        #[inline(always)]
        fn abs(self) -> V4 {
            V4(unsafe { _mm256_andnot_pd(_mm256_set1_pd(-0.0), self.0) })
        }
        #[inline(always)]
        fn neg(self) -> V4 {
            V4(unsafe { _mm256_xor_pd(_mm256_set1_pd(-0.0), self.0) })
        }
        #[inline(always)]
        fn max0(self) -> V4 {
            V4(unsafe { _mm256_max_pd(self.0, _mm256_setzero_pd()) })
        }
        #[inline(always)]
        fn select(m: M4, a: V4, b: V4) -> V4 {
            V4(unsafe { _mm256_blendv_pd(b.0, a.0, m.0) })
        }
        cmp!(lt, _CMP_LT_OQ);
        cmp!(le, _CMP_LE_OQ);
        cmp!(gt, _CMP_GT_OQ);
        cmp!(ge, _CMP_GE_OQ);
        cmp!(eq, _CMP_EQ_OQ);
        cmp!(ne, _CMP_NEQ_UQ);
        #[inline(always)]
        fn bits(m: M4) -> u32 {
            unsafe { _mm256_movemask_pd(m.0) as u32 }
        }
        #[inline(always)]
        fn from_bits(b: u32) -> M4 {
            let f = |k: u32| if b >> k & 1 == 1 { -1i64 } else { 0 };
            M4(unsafe { _mm256_castsi256_pd(_mm256_setr_epi64x(f(0), f(1), f(2), f(3))) })
        }
        #[inline(always)]
        fn srgb8(self, steps: &[f64; 256], start: &[i32; SRGB_BUCKETS + 1]) -> [u8; MAX_LANES] {
            unsafe {
                let v = _mm256_min_pd(
                    _mm256_max_pd(self.0, _mm256_setzero_pd()),
                    _mm256_set1_pd(1.0),
                );
                let b = _mm256_cvttpd_epi32(_mm256_mul_pd(v, _mm256_set1_pd(SRGB_BUCKETS as f64)));
                let b = _mm_min_epi32(b, _mm_set1_epi32(SRGB_BUCKETS as i32));
                let k = _mm_i32gather_epi32::<4>(start.as_ptr(), b);
                let s = _mm256_i32gather_pd::<8>(steps.as_ptr(), k);
                let up = _mm256_movemask_pd(_mm256_cmp_pd::<_CMP_LE_OQ>(s, v)) as u32;
                let mut ks = [0i32; 4];
                _mm_storeu_si128(ks.as_mut_ptr() as *mut __m128i, k);
                let mut out = [0u8; MAX_LANES];
                for (i, o) in out.iter_mut().take(4).enumerate() {
                    *o = (ks[i] as u32 + (up >> i & 1)) as u8;
                }
                out
            }
        }
    }
}

mod v8 {
    //! Eight lanes in an AVX-512 register (AVX-512F; AVX2 for the 8 × i32 table gather).
    use super::{Wide, MAX_LANES, SRGB_BUCKETS};
    use std::arch::x86_64::*;
    use std::ops::{Add, BitAnd, BitOr, Div, Mul, Not, Sub};

    #[derive(Clone, Copy)]
    pub struct V8(pub __m512d);
    /// Lane masks: bit k for lane k.
    #[derive(Clone, Copy)]
    pub struct M8(pub __mmask8);

    ops!(
        V8,
        _mm512_add_pd,
        _mm512_sub_pd,
        _mm512_mul_pd,
        _mm512_div_pd
    );

    impl BitAnd for M8 {
        type Output = M8;
        #[inline(always)]
        fn bitand(self, o: M8) -> M8 {
            M8(self.0 & o.0)
        }
    }
    impl BitOr for M8 {
        type Output = M8;
        #[inline(always)]
        fn bitor(self, o: M8) -> M8 {
            M8(self.0 | o.0)
        }
    }
    impl Not for M8 {
        type Output = M8;
        #[inline(always)]
        fn not(self) -> M8 {
            M8(!self.0)
        }
    }

    macro_rules! cmp {
        ($f:ident, $p:ident) => {
            #[inline(always)]
            fn $f(self, o: V8) -> M8 {
                M8(unsafe { _mm512_cmp_pd_mask::<$p>(self.0, o.0) })
            }
        };
    }

    #[inline(always)]
    fn sign() -> __m512i {
        unsafe { _mm512_set1_epi64(i64::MIN) }
    }

    impl Wide for V8 {
        type M = M8;
        const N: usize = 8;
        #[inline(always)]
        fn splat(x: f64) -> V8 {
            V8(unsafe { _mm512_set1_pd(x) })
        }
        #[inline(always)]
        fn from_lanes(a: &[f64; MAX_LANES]) -> V8 {
            let e = |k: usize| unsafe { std::ptr::read_volatile(&a[k]) };
            V8(unsafe { _mm512_setr_pd(e(0), e(1), e(2), e(3), e(4), e(5), e(6), e(7)) })
        }
        #[inline(always)]
        fn to_lanes(self) -> [f64; MAX_LANES] {
            let mut a = [0.0; MAX_LANES];
            unsafe { _mm512_storeu_pd(a.as_mut_ptr(), self.0) };
            a
        }
        #[inline(always)]
        fn sqrt(self) -> V8 {
            V8(unsafe { _mm512_sqrt_pd(self.0) })
        }
        #[inline(always)]
        fn abs(self) -> V8 {
            V8(unsafe {
                _mm512_castsi512_pd(_mm512_andnot_si512(sign(), _mm512_castpd_si512(self.0)))
            })
        }
        #[inline(always)]
        fn neg(self) -> V8 {
            V8(unsafe {
                _mm512_castsi512_pd(_mm512_xor_si512(sign(), _mm512_castpd_si512(self.0)))
            })
        }
        #[inline(always)]
        fn max0(self) -> V8 {
            V8(unsafe { _mm512_max_pd(self.0, _mm512_setzero_pd()) })
        }
        #[inline(always)]
        fn select(m: M8, a: V8, b: V8) -> V8 {
            V8(unsafe { _mm512_mask_blend_pd(m.0, b.0, a.0) })
        }
        cmp!(lt, _CMP_LT_OQ);
        cmp!(le, _CMP_LE_OQ);
        cmp!(gt, _CMP_GT_OQ);
        cmp!(ge, _CMP_GE_OQ);
        cmp!(eq, _CMP_EQ_OQ);
        cmp!(ne, _CMP_NEQ_UQ);
        #[inline(always)]
        fn bits(m: M8) -> u32 {
            m.0 as u32
        }
        #[inline(always)]
        fn from_bits(b: u32) -> M8 {
            M8(b as u8)
        }
        #[inline(always)]
        fn srgb8(self, steps: &[f64; 256], start: &[i32; SRGB_BUCKETS + 1]) -> [u8; MAX_LANES] {
            unsafe {
                let v = _mm512_min_pd(
                    _mm512_max_pd(self.0, _mm512_setzero_pd()),
                    _mm512_set1_pd(1.0),
                );
                let b = _mm512_cvttpd_epi32(_mm512_mul_pd(v, _mm512_set1_pd(SRGB_BUCKETS as f64)));
                let b = _mm256_min_epi32(b, _mm256_set1_epi32(SRGB_BUCKETS as i32));
                let k = _mm256_i32gather_epi32::<4>(start.as_ptr(), b);
                let s = _mm512_i32gather_pd::<8>(k, steps.as_ptr());
                let up = _mm512_cmp_pd_mask::<_CMP_LE_OQ>(s, v) as u32;
                let mut ks = [0i32; 8];
                _mm256_storeu_si256(ks.as_mut_ptr() as *mut __m256i, k);
                let mut out = [0u8; MAX_LANES];
                for (i, o) in out.iter_mut().enumerate() {
                    *o = (ks[i] as u32 + (up >> i & 1)) as u8;
                }
                out
            }
        }
    }
}

use v4::V4;
use v8::V8;

/// The orthographic ray direction.
const DIR: [f64; 3] = [0.0, 0.0, -1.0];

/// `q.eval(o)` lane by lane (the operations of [`Quadric::eval`]).
#[inline(always)]
fn q_eval<W: Wide>(q: &Quadric, x: W, y: W, z: W) -> W {
    let c = q.c.map(W::splat);
    x * (c[0] * x + c[3] * y + c[4] * z + c[6])
        + y * (c[1] * y + c[5] * z + c[7])
        + z * (c[2] * z + c[8])
        + c[9]
}

/// `q.grad(p)` lane by lane (the operations of [`Quadric::grad`]).
#[inline(always)]
fn q_grad<W: Wide>(q: &Quadric, x: W, y: W, z: W) -> [W; 3] {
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
struct Along<W> {
    a: W,
    a2: W,
    b: W,
    c: W,
}

/// The packet's origins and segments as lanes.
#[derive(Clone, Copy)]
struct PV<W> {
    x: W,
    y: W,
    z: W,
    s0: W,
    s1: W,
}

#[inline(always)]
fn lanes<W: Wide>(p: &Packet) -> PV<W> {
    PV {
        x: W::from_lanes(&p.x),
        y: W::from_lanes(&p.y),
        z: W::splat(p.z),
        s0: W::splat(p.s0),
        s1: W::splat(p.s1),
    }
}

#[inline(always)]
fn along<W: Wide>(q: &Quadric, p: &PV<W>) -> Along<W> {
    let c = &q.c;
    let b = (W::splat(2.0) * W::splat(c[2]) * p.z
        + W::splat(c[4]) * p.x
        + W::splat(c[5]) * p.y
        + W::splat(c[8]))
    .neg();
    Along {
        a: W::splat(c[2]),
        a2: W::splat(2.0 * c[2]),
        b,
        c: q_eval(q, p.x, p.y, p.z),
    }
}

/// [`along`] of a sphere-shaped `w - k |X - m|²`: the operations of
/// [`crate::ray::along_iso`], with `2a`.
#[inline(always)]
fn along_iso<W: Wide>(s: &fbs_core::Isotropic, p: &PV<W>) -> Along<W> {
    let (dx, dy, dz) = (
        p.x - W::splat(s.m[0]),
        p.y - W::splat(s.m[1]),
        p.z - W::splat(s.m[2]),
    );
    Along {
        a: W::splat(-s.k),
        a2: W::splat(2.0 * -s.k),
        b: W::splat(2.0 * s.k) * dz,
        c: W::splat(s.w) - W::splat(s.k) * (dx * dx + dy * dy + dz * dz),
    }
}

/// The terms of a one-object job along the packet's rays.
struct Terms<W> {
    base: Along<W>,
    /// The first `n` are written: each term's quadratic, f and 3f.
    perts: [MaybeUninit<(Along<W>, W, W)>; ONE_OBJECT_MAX],
    n: usize,
}

impl<W: Wide> Terms<W> {
    /// The base alone; [`Terms::load`] writes the perturbations in place (the struct is a
    /// kilobyte or two: built where it stays, not returned).
    #[inline(always)]
    fn new(job: &Job, p: &PV<W>) -> Self {
        Terms {
            base: along(job.base, p),
            perts: [const { MaybeUninit::uninit() }; ONE_OBJECT_MAX],
            n: 0,
        }
    }

    #[inline(always)]
    fn load(&mut self, job: &Job, p: &PV<W>) {
        for (slot, pt) in self.perts.iter_mut().zip(job.perts) {
            let t = match &pt.iso {
                Some(s) => along_iso(s, p),
                None => along(&pt.q, p),
            };
            slot.write((t, W::splat(pt.f), W::splat(3.0 * pt.f)));
        }
        self.n = job.perts.len();
    }

    /// Value at t of every lane (the value of [`crate::ray::OneObject::eval`]).
    #[inline(always)]
    fn value(&self, t: W) -> W {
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

    /// Value and derivative at t of every lane ([`crate::ray::OneObject::eval`]).
    #[inline(always)]
    fn eval(&self, t: W) -> (W, W) {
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

/// [`crate::methods::first_nonnegative`] lane by lane: the hit mask and root; lanes where the
/// quadratic is degenerate (linear) are flagged for the scalar function.
#[inline(always)]
fn first_nonnegative<W: Wide>(t: &Along<W>, p: &PV<W>) -> (W::M, W, W::M) {
    let zero = W::splat(0.0);
    let (a, b, c, t0, t1) = (t.a, t.b, t.c, p.s0, p.s1);
    let inside = ((a * t0 + b) * t0 + c).ge(zero);
    // scale = max(|a|, |b|, |c|) (no NaN here: the inputs are finite).
    let (aa, ab, ac) = (a.abs(), b.abs(), c.abs());
    let m = W::select(ab.gt(aa), ab, aa);
    let scale = W::select(ac.gt(m), ac, m);
    let linear = !inside & aa.le(W::splat(1e-14) * scale);
    let disc = b * b - W::splat(4.0) * a * c;
    let sq = disc.sqrt();
    let q = W::splat(-0.5) * (b + W::select(b.ge(zero), sq, sq.neg()));
    let nz = q.ne(zero);
    let r0 = W::select(nz, q / a, zero);
    let r1 = W::select(nz, c / q, zero);
    let swap = r0.gt(r1);
    let lo = W::select(swap, r1, r0);
    let hi = W::select(swap, r0, r1);
    let after_lo = lo.gt(t0);
    let r = W::select(after_lo, lo, hi);
    let found = disc.ge(zero) & (after_lo | hi.gt(t0)) & r.le(t1);
    // The root is after t0, so `root.max(t0)` is the root.
    (inside | found, W::select(inside, t0, r), linear)
}

/// [`crate::ray::refine_with`] lane by lane on the lanes of `todo` (brackets `[a, b]` with
/// `f(a) = fa < 0 <= f(b) = fb`), the lanes iterating together until each has returned; for
/// `K` packets at once, each with its own terms, brackets and lanes, doing the same
/// operations as alone (the same results), their iterations interleaved. An iteration is a
/// chain of dependent steps (the terms' sum, the Newton division, the next point), so one
/// packet leaves most of the core's units idle; two independent chains fill them.
#[inline(always)]
fn refine_n<W: Wide, const K: usize>(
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

/// Hit records of the lanes at depths `t` ([`crate::ray::hit_at`]; the colours come from a
/// [`ShadeQueue`]): the normal of the base quadric plus the job's perturbations that are positive at
/// the hit, or the entry face's normal at the entry.
#[inline(always)]
fn finish<W: Wide>(job: &Job, p: &PV<W>, hit: W::M, t: W, out: &mut Resolved) -> [W; 3] {
    let zero = W::splat(0.0);
    let px = p.x + t * W::splat(DIR[0]);
    let py = p.y + t * W::splat(DIR[1]);
    let pz = p.z + t * W::splat(DIR[2]);
    let mut g = q_grad(job.base, px, py, pz);
    for pt in job.perts {
        let (v, h) = match &pt.iso {
            Some(s) => {
                let d = [
                    px - W::splat(s.m[0]),
                    py - W::splat(s.m[1]),
                    pz - W::splat(s.m[2]),
                ];
                let m2k = W::splat(-2.0 * s.k);
                (
                    W::splat(s.w) - W::splat(s.k) * (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]),
                    [m2k * d[0], m2k * d[1], m2k * d[2]],
                )
            }
            None => (q_eval(&pt.q, px, py, pz), q_grad(&pt.q, px, py, pz)),
        };
        let k = W::splat(3.0 * pt.f) * v * v;
        let pos = v.gt(zero);
        for j in 0..3 {
            g[j] = W::select(pos, g[j] + k * h[j], g[j]);
        }
    }
    let len = (g[0] * g[0] + g[1] * g[1] + g[2] * g[2]).sqrt();
    let ok = len.gt(zero) & len.lt(W::splat(f64::INFINITY));
    let entry = t.le(W::splat(job.tmin));
    let k = W::splat(-1.0) / len;
    let mut nl = [zero; 3];
    for j in 0..3 {
        let nv = g[j] * k;
        let fallback = W::select(entry, W::splat(job.entry_normal[j]), W::splat(-DIR[j]));
        nl[j] = W::select(ok & !entry, nv, fallback);
        out.n[j] = nl[j].to_lanes();
    }
    out.hit = W::bits(hit);
    out.t = t.to_lanes();
    nl
}

/// [`crate::out::Shader::rgba`] of the lanes' normals under the fixed orthographic view: the
/// operations of the scalar shader, lane by lane, and the sRGB table by gathers.
#[inline(always)]
fn shade<W: Wide>(shader: &Shader, albedo: &[W; 3], n: &[W; 3], out: &mut [[u8; 4]; MAX_LANES]) {
    debug_assert!(shader.fixed());
    let zero = W::splat(0.0);
    let mut diffuse = W::splat(AMBIENT);
    let mut spec = zero;
    for l in shader.lamps() {
        let d = l.direction.map(W::splat);
        let i = W::splat(l.intensity);
        let ndl = n[0] * d[0] + n[1] * d[1] + n[2] * d[2];
        let lit = ndl.gt(zero);
        diffuse = W::select(lit, diffuse + i * ndl, diffuse);
        if let Some(h) = l.half {
            let h = h.map(W::splat);
            let ndh = (n[0] * h[0] + n[1] * h[1] + n[2] * h[2]).max0();
            let s = spec + W::splat(l.intensity * SPECULAR) * powi_shininess(ndh, W::splat(1.0));
            spec = W::select(lit, s, spec);
        }
    }
    let (steps, start) = shader.srgb_tables();
    let mut c = [[0u8; MAX_LANES]; 3];
    for (j, cj) in c.iter_mut().enumerate() {
        let x = albedo[j] * diffuse + spec;
        // `clamp(0, 1)`: below 0 is 0, above 1 is 1 (NaN passes, as in `f64::clamp`).
        let x = W::select(x.lt(zero), zero, x);
        let x = W::select(x.gt(W::splat(1.0)), W::splat(1.0), x);
        *cj = x.srgb8(steps, start);
    }
    for (k, o) in out.iter_mut().enumerate().take(W::N) {
        *o = [c[0][k], c[1][k], c[2][k], 255];
    }
}

/// The closed-form job: no perturbation active (`job.perts` empty).
#[inline(always)]
fn plain_body<W: Wide>(job: &Job, p: &Packet, out: &mut Resolved) {
    let pv = lanes::<W>(p);
    let terms = along(job.base, &pv);
    let (mut hit, mut t, linear) = first_nonnegative(&terms, &pv);
    let linear = W::bits(linear);
    if linear != 0 {
        let (a, b, c) = (terms.a.to_lanes(), terms.b.to_lanes(), terms.c.to_lanes());
        let mut h = W::bits(hit);
        let mut ts = t.to_lanes();
        for k in 0..W::N {
            if linear >> k & 1 == 1 {
                match crate::methods::first_nonnegative(a[k], b[k], c[k], p.s0, p.s1) {
                    Some(r) => {
                        h |= 1 << k;
                        ts[k] = r;
                    }
                    None => h &= !(1 << k),
                }
            }
        }
        hit = W::from_bits(h);
        t = W::from_lanes(&ts);
    }
    let nl = finish(job, &pv, hit, t, out);
    // Closed-form packets are mostly hits: shaded here.
    let albedo = job.albedo.map(W::splat);
    shade(job.shader, &albedo, &nl, &mut out.rgba);
}

/// The monotone job: per lane the signs at the segment's ends decide, a sign change is refined
/// by safeguarded Newton ([`crate::subdivide`]'s `solve_monotone`).
#[inline(always)]
fn monotone_body<W: Wide>(job: &Job, p: &Packet, out: &mut Resolved) {
    monotone_n::<W, 1>(job, [p], [out]);
}

/// The lanes of `K` packets of one job and their terms, built in `terms` (a [`Terms`] is a
/// kilobyte or more: written where it stays). Loops, not closures (see `refine_n`).
#[inline(always)]
fn lanes_and_terms<'t, W: Wide, const K: usize>(
    job: &Job,
    p: [&Packet; K],
    terms: &'t mut [MaybeUninit<Terms<W>>; K],
) -> ([PV<W>; K], [&'t Terms<W>; K]) {
    let pv0 = lanes::<W>(p[0]);
    let mut pv = [pv0; K];
    for k in 1..K {
        pv[k] = lanes::<W>(p[k]);
    }
    for k in 0..K {
        let t = terms[k].write(Terms::new(job, &pv[k]));
        t.load(job, &pv[k]);
    }
    // SAFETY: every slot is written just above, and `MaybeUninit<T>` has `T`'s layout.
    let terms: &'t [Terms<W>; K] = unsafe { &*(terms as *const _ as *const [Terms<W>; K]) };
    (pv, terms.each_ref())
}

/// [`monotone_body`] of `K` packets of one job at once ([`refine_n`]: their refinements
/// interleaved, and their hit records one after the other, independent work for the core).
#[inline(always)]
fn monotone_n<W: Wide, const K: usize>(job: &Job, p: [&Packet; K], out: [&mut Resolved; K]) {
    // Loops, not closures (see `refine_n`).
    let zero = W::splat(0.0);
    let mut terms = [const { MaybeUninit::uninit() }; K];
    let (pv, tr) = lanes_and_terms(job, p, &mut terms);
    let (mut s0, mut s1, mut fa, mut fb) = ([zero; K], [zero; K], [zero; K], [zero; K]);
    let (mut inside, mut todo) = ([zero.lt(zero); K], [zero.lt(zero); K]);
    for k in 0..K {
        (s0[k], s1[k]) = (pv[k].s0, pv[k].s1);
        fa[k] = tr[k].value(s0[k]);
        fb[k] = tr[k].value(s1[k]);
        inside[k] = fa[k].ge(zero);
        todo[k] = !inside[k] & fb[k].ge(zero);
    }
    let r = refine_n(tr, s0, s1, fa, fb, job.eps, todo);
    for (k, out) in out.into_iter().enumerate() {
        let t = W::select(todo[k], r[k], s0[k]);
        finish(job, &pv[k], inside[k] | todo[k], t, out);
    }
}

/// `axis_range` of `fbs_core::bound` (the exact range of `a d² + g d` over `[-h, h]`) lane
/// by lane, as `(lo, hi)`.
#[inline(always)]
fn axis_range<W: Wide>(a: W, g: W, h: W) -> (W, W) {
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
fn scale<W: Wide>(lo: W, hi: W, k: W) -> (W, W) {
    let (a, b) = (k * lo, k * hi);
    let neg = k.lt(W::splat(0.0));
    (W::select(neg, b, a), W::select(neg, a, b))
}

/// `(k.min(0.0) * wk, k.max(0.0) * wk)` lane by lane (NaN gives 0, as `f64::min`/`max`).
#[inline(always)]
fn even<W: Wide>(k: W, wk: W) -> (W, W) {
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
/// `((value lo, hi), (derivative lo, hi))`.
#[inline(always)]
fn segment_sum<W: Wide>(terms: &Terms<W>, tc: f64, w: f64) -> ((W, W), (W, W)) {
    let zero = W::splat(0.0);
    let two = W::splat(2.0);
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
    for slot in &terms.perts[..terms.n] {
        // SAFETY: the first n slots are written by `load`.
        let (q, f, f3) = unsafe { slot.assume_init_ref() };
        // SegmentSum::add: the term's range (quadratic_taylor) decides how it is added.
        let c = (q.a * t + q.b) * t + q.c;
        let b = q.a2 * t + q.b;
        let (rl, rh) = axis_range(q.a, b, ww);
        let (el, eh) = (c + rl, c + rh);
        let live = eh.gt(zero);
        let whole = live & el.gt(zero);
        let part = live & !whole;
        // SegmentPoly::add_cube(f, a, b, c)
        let a = q.a;
        let q4 = a * a;
        let q3 = two * a * b;
        let q2 = b * b + two * a * c;
        let q1 = two * b * c;
        let q0 = c * c;
        let f = *f;
        p[6] = W::select(whole, p[6] + f * (q4 * a), p[6]);
        p[5] = W::select(whole, p[5] + f * (q4 * b + q3 * a), p[5]);
        p[4] = W::select(whole, p[4] + f * (q4 * c + q3 * b + q2 * a), p[4]);
        p[3] = W::select(whole, p[3] + f * (q3 * c + q2 * b + q1 * a), p[3]);
        p[2] = W::select(whole, p[2] + f * (q2 * c + q1 * b + q0 * a), p[2]);
        p[1] = W::select(whole, p[1] + f * (q1 * c + q0 * b), p[1]);
        p[0] = W::select(whole, p[0] + f * (q0 * c), p[0]);
        // The ranges of a term whose support ends inside the segment.
        let (l, h) = (el.max0(), eh.max0());
        let (cl, ch) = scale(l * l * l, h * h * h, f);
        vl = W::select(part, vl + cl, vl);
        vh = W::select(part, vh + ch, vh);
        let k = (q.a2 * ww).abs();
        let (ol, oh) = (b - k, b + k);
        let (l2, h2) = (l * l, h * h);
        let ml = W::select(ol.lt(zero), h2, l2) * ol;
        let mh = W::select(oh.gt(zero), h2, l2) * oh;
        let (sl, sh) = scale(ml, mh, *f3);
        dl = W::select(part, dl + sl, dl);
        dh = W::select(part, dh + sh, dh);
    }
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
    let at = |s: W| p.iter().rev().fold(zero, |acc, c| acc * s + *c);
    let (ea, eb) = (at(ww.neg()), at(ww));
    // f64::min / max: the other operand where one is NaN.
    let ml = W::select(ea.lt(eb) | eb.ne(eb), ea, eb);
    let mh = W::select(ea.gt(eb) | eb.ne(eb), ea, eb);
    let (yl, yh) = axis_range(p[2], p[1], ww);
    let o3 = p[3].abs() * w3v;
    let o5 = p[5].abs() * w5v;
    let (e4l, e4h) = even(p[4], w4v);
    let (e6l, e6h) = even(p[6], w6v);
    let bl = p[0] + yl - o3 + e4l - o5 + e6l;
    let bh = p[0] + yh + o3 + e4h + o5 + e6h;
    let (pl, ph) = (W::select(mono, ml, bl), W::select(mono, mh, bh));
    ((pl + vl, ph + vh), (derl + dl, derh + dh))
}

/// Reused buffers of a packet's 1D search ([`search`]): the pending segments with the lanes
/// that need them, and the rays handed to the scalar search with their pending segments.
#[derive(Default)]
pub(crate) struct PacketSearch {
    stack: Vec<(f64, f64, u32)>,
    /// Per ray handed over: its lane and its pending segments `segs[start..end]` (the last
    /// to be searched first, as in [`crate::ray::search_segments`]).
    pub handed: Vec<(usize, usize, usize)>,
    pub segs: Vec<(f64, f64)>,
}

/// The 1D search ([`crate::ray::search`] with the Taylor method) of every lane over the
/// packet's segment `[s0, s1]`, the lanes going down one segment tree together: each segment
/// is enclosed for the lanes whose own search visits it (the lanes it left undecided in its
/// parent and that have no hit yet), in the scalar search's order, so each lane sees the
/// segments and decisions of its own search. A lane whose segment is still undecided at
/// epsilon (the scalar search's sampling of a possible surface) is handed over, with its
/// pending segments, to the scalar search. Returns the segments enclosed for the lanes (to
/// count), the hits in `out`.
#[inline(always)]
fn search_body<W: Wide>(job: &Job, p: &Packet, out: &mut Resolved, sc: &mut PacketSearch) -> u64 {
    let [v] = search_n::<W, 1>(job, [p], [out], [sc]);
    v
}

/// One packet's search in [`search_n`]: the lanes still searching, the hits so far, the
/// segments enclosed, and the roots to refine, one bracket `[ra, rb]` (with the values at its
/// ends) per lane of `refining`: a lane's sign change decides its hit (its search ends
/// there), so the refinement waits until the tree is done and refines the lanes of all the
/// segments at once (each lane's iterations the same as alone).
#[derive(Clone, Copy)]
struct Searching<W: Wide> {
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

/// [`search_body`] of `K` packets of one job at once: each packet goes down its own segment
/// tree as alone (the same segments, decisions and results), one segment of each per step, and
/// their refinements run together at the end ([`refine_n`]), independent chains of dependent
/// steps interleaved. Loops, not closures, over the packets (see `refine_n`).
#[inline(always)]
fn search_n<W: Wide, const K: usize>(
    job: &Job,
    p: [&Packet; K],
    out: [&mut Resolved; K],
    sc: [&mut PacketSearch; K],
) -> [u64; K] {
    let zero = W::splat(0.0);
    let mut terms = [const { MaybeUninit::uninit() }; K];
    let (pv, tr) = lanes_and_terms(job, p, &mut terms);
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
        // The halves first where the scalar search starts there (`TileCtx::search_pixel`).
        let (s0, s1) = (p[k].s0, p[k].s1);
        if job.split_root && s1 - s0 > job.eps {
            let tm = 0.5 * (s0 + s1);
            sc.stack.push((tm, s1, all));
            sc.stack.push((s0, tm, all));
        } else {
            sc.stack.push((s0, s1, all));
        }
        (st[k].live, st[k].hit_t) = (all, pv[k].s0);
        (st[k].ra, st[k].rb) = (pv[k].s0, pv[k].s1);
    }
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
            if let Some((a, b, _)) = seg[k] {
                sums[k] = segment_sum(tr[k], 0.5 * (a + b), 0.5 * (b - a));
            }
        }
        for k in 0..K {
            if let Some(seg) = seg[k] {
                visit(job, p[k], tr[k], sc[k], &mut st[k], seg, sums[k]);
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
        refine_n(tr, ra, rb, rfa, rfb, job.eps, todo)
    } else {
        ra
    };
    let mut visits = [0; K];
    for (k, out) in out.into_iter().enumerate() {
        let hit_t = W::select(todo[k], r[k], st[k].hit_t);
        finish(job, &pv[k], W::from_bits(st[k].hit), hit_t, out);
        visits[k] = st[k].visits;
    }
    visits
}

/// The decisions of [`search_n`] on segment `(a, b)` for the lanes of mask `m`, given its
/// enclosures `((value lo, hi), (derivative lo, hi))`: hits recorded (their roots to refine
/// kept in `st`), undecided lanes pushed as the two halves or, at epsilon, handed over.
#[inline(always)]
fn visit<W: Wide>(
    job: &Job,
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
    let (aw, bw) = (W::splat(a), W::splat(b));
    let mono_m = W::bits(mono) & m;
    let mut found = W::bits(pos) & m;
    if mono_m != 0 {
        let fa = terms.value(aw);
        let fb = terms.value(bw);
        let inside = fa.ge(zero);
        let todo = W::from_bits(mono_m) & !inside & fb.ge(zero);
        if W::bits(todo) != 0 {
            st.ra = W::select(todo, aw, st.ra);
            st.rb = W::select(todo, bw, st.rb);
            st.rfa = W::select(todo, fa, st.rfa);
            st.rfb = W::select(todo, fb, st.rfb);
            st.refining |= W::bits(todo);
        }
        found |= mono_m & (W::bits(inside) | W::bits(todo));
    }
    st.hit_t = W::select(W::from_bits(found), aw, st.hit_t);
    st.hit |= found;
    st.live &= !found;
    let undecided = m & !(W::bits(neg) | W::bits(pos) | mono_m);
    if undecided != 0 && b - a <= job.eps {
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

#[target_feature(enable = "avx2")]
unsafe fn search_avx2(job: &Job, p: &Packet, out: &mut Resolved, sc: &mut PacketSearch) -> u64 {
    search_body::<V4>(job, p, out, sc)
}

#[target_feature(enable = "avx512f,avx2")]
unsafe fn search_avx512(job: &Job, p: &Packet, out: &mut Resolved, sc: &mut PacketSearch) -> u64 {
    search_body::<V8>(job, p, out, sc)
}

#[target_feature(enable = "avx2")]
unsafe fn search2_avx2(
    job: &Job,
    p: [&Packet; 2],
    out: [&mut Resolved; 2],
    sc: [&mut PacketSearch; 2],
) -> [u64; 2] {
    search_n::<V4, 2>(job, p, out, sc)
}

#[target_feature(enable = "avx512f,avx2")]
unsafe fn search2_avx512(
    job: &Job,
    p: [&Packet; 2],
    out: [&mut Resolved; 2],
    sc: [&mut PacketSearch; 2],
) -> [u64; 2] {
    search_n::<V8, 2>(job, p, out, sc)
}

/// The rays' 1D searches in a packet ([`search_body`]): the hits in `out` (lanes below
/// `p.n`), the rays handed to the scalar search in `sc.handed`; returns the segments enclosed
/// for the lanes. `width` is one this CPU runs, and the packet was made for it.
pub(crate) fn search(
    width: Packets,
    job: &Job,
    p: &mut Packet,
    out: &mut Resolved,
    sc: &mut PacketSearch,
) -> u64 {
    debug_assert!(p.n > 0 && job.perts.len() <= ONE_OBJECT_MAX && p.cap == width.lanes());
    p.pad();
    // SAFETY: the caller only asks for a width the CPU has (`best`).
    unsafe {
        match width {
            Packets::Avx512 => search_avx512(job, p, out, sc),
            Packets::Avx2 => search_avx2(job, p, out, sc),
            Packets::Off => unreachable!("no packets without AVX2"),
        }
    }
}

/// [`search`] of two packets of one job at once ([`search_n`]): the same results as one
/// after the other.
pub(crate) fn search_pair(
    width: Packets,
    job: &Job,
    p: [&mut Packet; 2],
    out: [&mut Resolved; 2],
    sc: [&mut PacketSearch; 2],
) -> [u64; 2] {
    let [p0, p1] = p;
    debug_assert!(p0.n > 0 && p1.n > 0 && job.perts.len() <= ONE_OBJECT_MAX);
    debug_assert!(p0.cap == width.lanes() && p1.cap == width.lanes());
    p0.pad();
    p1.pad();
    // SAFETY: the caller only asks for a width the CPU has (`best`).
    unsafe {
        match width {
            Packets::Avx512 => search2_avx512(job, [p0, p1], out, sc),
            Packets::Avx2 => search2_avx2(job, [p0, p1], out, sc),
            Packets::Off => unreachable!("no packets without AVX2"),
        }
    }
}

#[target_feature(enable = "avx2")]
unsafe fn plain_avx2(job: &Job, p: &Packet, out: &mut Resolved) {
    plain_body::<V4>(job, p, out)
}

#[target_feature(enable = "avx2")]
unsafe fn monotone_avx2(job: &Job, p: &Packet, out: &mut Resolved) {
    monotone_body::<V4>(job, p, out)
}

#[target_feature(enable = "avx512f,avx2")]
unsafe fn plain_avx512(job: &Job, p: &Packet, out: &mut Resolved) {
    plain_body::<V8>(job, p, out)
}

#[target_feature(enable = "avx512f,avx2")]
unsafe fn monotone_avx512(job: &Job, p: &Packet, out: &mut Resolved) {
    monotone_body::<V8>(job, p, out)
}

#[target_feature(enable = "avx2")]
unsafe fn monotone2_avx2(job: &Job, p: [&Packet; 2], out: [&mut Resolved; 2]) {
    monotone_n::<V4, 2>(job, p, out)
}

#[target_feature(enable = "avx512f,avx2")]
unsafe fn monotone2_avx512(job: &Job, p: [&Packet; 2], out: [&mut Resolved; 2]) {
    monotone_n::<V8, 2>(job, p, out)
}

/// The widest packets this CPU runs: AVX-512 (8 lanes), AVX2 (4), or none.
pub(crate) fn best() -> Packets {
    if std::arch::is_x86_feature_detected!("avx512f") && std::arch::is_x86_feature_detected!("avx2")
    {
        Packets::Avx512
    } else if std::arch::is_x86_feature_detected!("avx2") {
        Packets::Avx2
    } else {
        Packets::Off
    }
}

/// Resolve a packet: the closed-form root when the job has no perturbation, otherwise the
/// monotone solve. The packet's unused lanes are padded; `out` holds one result per lane.
/// `width` is one this CPU runs ([`best`] or narrower), and the packet was made for it.
pub(crate) fn resolve(width: Packets, job: &Job, p: &mut Packet, out: &mut Resolved) {
    debug_assert!(p.n > 0 && job.perts.len() <= ONE_OBJECT_MAX && p.cap == width.lanes());
    p.pad();
    let plain = job.perts.is_empty();
    // SAFETY: the caller only asks for a width the CPU has (`best`).
    unsafe {
        match (width, plain) {
            (Packets::Avx512, true) => plain_avx512(job, p, out),
            (Packets::Avx512, false) => monotone_avx512(job, p, out),
            (Packets::Avx2, true) => plain_avx2(job, p, out),
            (Packets::Avx2, false) => monotone_avx2(job, p, out),
            (Packets::Off, _) => unreachable!("no packets without AVX2"),
        }
    }
}

/// [`resolve`] of two packets of one job: the monotone solves of both at once
/// ([`monotone_n`]); the same results as one after the other.
pub(crate) fn resolve_pair(
    width: Packets,
    job: &Job,
    p: [&mut Packet; 2],
    out: [&mut Resolved; 2],
) {
    let [p0, p1] = p;
    let [o0, o1] = out;
    if job.perts.is_empty() {
        resolve(width, job, p0, o0);
        resolve(width, job, p1, o1);
        return;
    }
    debug_assert!(job.perts.len() <= ONE_OBJECT_MAX);
    debug_assert!(p0.cap == width.lanes() && p1.cap == width.lanes());
    p0.pad();
    p1.pad();
    // SAFETY: the caller only asks for a width the CPU has (`best`).
    unsafe {
        match width {
            Packets::Avx512 => monotone2_avx512(job, [p0, p1], [o0, o1]),
            Packets::Avx2 => monotone2_avx2(job, [p0, p1], [o0, o1]),
            Packets::Off => unreachable!("no packets without AVX2"),
        }
    }
}

impl Resolved {
    pub fn new() -> Self {
        Resolved {
            hit: 0,
            t: [0.0; MAX_LANES],
            n: [[0.0; MAX_LANES]; 3],
            rgba: [[0; 4]; MAX_LANES],
        }
    }
}

/// Count a packet's work like the scalar path: one cell and the job's terms per ray.
#[inline]
pub(crate) fn count(job: &Job, p: &Packet, counters: &mut Counters) {
    counters.cells += p.n as u64;
    counters.terms += p.n as u64 * (1 + job.perts.len() as u64);
}

/// The perturbations of `active` that belong to object `o` (in the order of `active`),
/// written into `out` (no slot is written twice, none initialised in
/// vain); `None` when they are more than [`ONE_OBJECT_MAX`] (the scalar path then takes the
/// cell).
pub(crate) fn perts_of<'a, 'b>(
    scene: &'a FlatScene,
    o: u32,
    active: &[u32],
    out: &'b mut [MaybeUninit<&'a fbs_core::FlatPert>; ONE_OBJECT_MAX],
) -> Option<&'b [&'a fbs_core::FlatPert]> {
    let mut n = 0;
    for &i in active {
        let p = &scene.perts[i as usize];
        if p.object != o {
            continue;
        }
        if n == ONE_OBJECT_MAX {
            return None;
        }
        out[n].write(p);
        n += 1;
    }
    // SAFETY: the first n slots were written just above.
    Some(unsafe { std::slice::from_raw_parts(out.as_ptr().cast(), n) })
}
