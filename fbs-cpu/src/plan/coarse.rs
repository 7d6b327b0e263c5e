//! Phase 1's coarse filter: a quadtree node's perturbations of bounded support as columns.
//!
//! Above the tiles (with [`fbs_core::bound::QuadricBound::EXACT_ISOTROPIC`]) a node keeps a
//! perturbation whose support is bounded (a sphere-shaped one or another ellipsoid) when the
//! box around its support meets the node's cell, and adds
//! its enclosure over all space to the node's (see `crate::plan::Planner`). That test is most of
//! phase 1 on scenes of thousands of perturbations (a node test per perturbation per node), so
//! a node's perturbations are kept as columns ([`Supports`]: box corners,
//! enclosure, index, object), filtered into the child's columns sixteen at a time with
//! AVX-512 where the CPU has it ([`filter`]), in the same order, by the same comparisons, with
//! the same sums, as the portable loop. The test reads memory more than it computes, so the
//! boxes and enclosures are `f32`, rounded outwards (the box and the enclosure only grow; the
//! node's cell is rounded outwards too): a node keeps what the `f64` test keeps and perhaps a
//! little more, and the tiles, which enclose what met their cells exactly, are unchanged.
//!
//! The sums: a one-object scene adds the kept enclosures (in `f64`) into eight partial sums
//! by position (entry `j` into sum `j % 8`), reduced in one fixed order ([`Partial::total`]),
//! in both paths, so the two give the same bits. The column buffers come from a per-thread
//! free list ([`take`], [`give`]) and keep their capacity across nodes and frames.

use std::cell::RefCell;

use fbs_core::bound::Interval;

use crate::features::Avx512;
use crate::partial::Partial;

/// Columns per entry: the box's min x, y, z and max x, y, z, the enclosure's lo and hi (the
/// bits of `f32`s), the global index and the object; under the perspective camera also the
/// support's cap seen from the eye (`cone.rs`: its direction's x, y, z, the cosine and the
/// sine of its radius, `f32`s rounded to nearest).
const COLS: usize = 15;
/// The columns without the cap.
const BOX_COLS: usize = 10;
const MIN: usize = 0;
const MAX: usize = 3;
const LO: usize = 6;
const HI: usize = 7;
const IDX: usize = 8;
const OBJ: usize = 9;
const CAP: usize = 10;

/// The `f32` cone test's slack: far above the rounding of the caps', the cones' and the
/// test's own `f32` values (each a few units of 2⁻²⁴ of numbers at most 1).
const CONE_MARGIN: f32 = 4e-6;

/// The perturbations of bounded support of a node, column by column.
#[derive(Default)]
pub(crate) struct Supports {
    n: usize,
    /// Entries per column (a multiple of 16, at least `n`).
    stride: usize,
    /// `COLS` columns of `stride` entries (entries past `n` are stale).
    data: Vec<u32>,
    /// Whether the entries have their caps (the columns from [`CAP`] on).
    caps: bool,
}

/// A node's cone of rays (`cone.rs`) in `f32`, for [`filter`]'s test of the caps.
#[derive(Clone, Copy, Debug)]
pub(crate) struct NodeCone {
    pub axis: [f32; 3],
    pub cos: f32,
    pub sin: f32,
}

/// A perturbation of bounded support as [`Supports`] keeps it.
pub(crate) struct Entry {
    /// Box around the support (where Q > 0).
    pub min: [f64; 3],
    /// Its other corner.
    pub max: [f64; 3],
    /// The term's enclosure over all space.
    pub all: Interval,
    /// Global index.
    pub index: u32,
    /// Its object.
    pub object: u32,
}

impl Supports {
    /// Entries.
    pub(crate) fn len(&self) -> usize {
        self.n
    }

    /// Empty, with room for `n` entries.
    pub(crate) fn reset(&mut self, n: usize) {
        self.n = 0;
        self.caps = false;
        self.stride = n.div_ceil(16) * 16;
        let need = COLS * self.stride;
        if self.data.len() < need {
            self.data.resize(need, 0);
        }
    }

    /// Whether the entries have their caps.
    pub(crate) fn has_caps(&self) -> bool {
        self.caps
    }

    /// Columns copied per entry.
    fn cols(&self) -> usize {
        if self.caps {
            COLS
        } else {
            BOX_COLS
        }
    }

    /// Append an entry (within the room of the last [`Self::reset`]), its box and enclosure
    /// rounded outwards to `f32`, with its cap (`[dir x, y, z, cos, sin]`) where the caller
    /// gives every entry one.
    pub(crate) fn push(&mut self, e: &Entry, cap: Option<[f64; 5]>) {
        if let Some(c) = cap {
            assert!(
                self.n == 0 || self.caps,
                "Supports::push: some entries without caps"
            );
            self.caps = true;
            for (k, v) in c.into_iter().enumerate() {
                self.data[(CAP + k) * self.stride + self.n] = (v as f32).to_bits();
            }
        } else {
            assert!(!self.caps, "Supports::push: some entries without caps");
        }
        let (j, s) = (self.n, self.stride);
        assert!(j < s, "Supports::push past the room reserved");
        let (d, u) = (|x| down(x).to_bits(), |x| up(x).to_bits());
        let vals = [
            d(e.min[0]),
            d(e.min[1]),
            d(e.min[2]),
            u(e.max[0]),
            u(e.max[1]),
            u(e.max[2]),
            d(e.all.lo),
            u(e.all.hi),
            e.index,
            e.object,
        ];
        for (k, v) in vals.into_iter().enumerate() {
            self.data[k * s + j] = v;
        }
        self.n += 1;
    }

    fn col(&self, k: usize) -> &[u32] {
        &self.data[k * self.stride..k * self.stride + self.n]
    }

    /// The global indices, in order.
    pub(crate) fn indices(&self) -> &[u32] {
        self.col(IDX)
    }

    /// Each entry's object and enclosure, in order.
    pub(crate) fn enclosures(&self) -> impl Iterator<Item = (u32, Interval)> + '_ {
        let (o, lo, hi) = (self.col(OBJ), self.col(LO), self.col(HI));
        (0..self.n).map(move |j| (o[j], Interval::new(f64_of(lo[j]), f64_of(hi[j]))))
    }
}

/// An `f32` at most `x` (`x` less a relative 2⁻²² and a tiny absolute margin, rounded to
/// nearest: that rounding moves it by at most a relative 2⁻²⁴, so the result is below `x`
/// over the range of `f32`, one or two steps away; without the branches of an exact
/// directed rounding, which the support boxes' random signs mispredict).
fn down(x: f64) -> f32 {
    // Past the range of f32, `as` gives ±inf: +inf is not below x, f32::MAX is.
    ((x - x.abs() * MARGIN - TINY) as f32).min(f32::MAX)
}

/// An `f32` at least `x` (as [`down`]).
fn up(x: f64) -> f32 {
    ((x + x.abs() * MARGIN + TINY) as f32).max(f32::MIN)
}

const MARGIN: f64 = 1.0 / (1 << 22) as f64;
/// Twice the smallest normal `f32`.
const TINY: f64 = 2.0 * f32::MIN_POSITIVE as f64;

fn f64_of(bits: u32) -> f64 {
    f32::from_bits(bits) as f64
}

/// Fill `dst` with the entries of `src` whose box meets `[lo, hi]` (in order) and, where
/// `cone` is given and the entries have caps, whose cap meets it; return the partial sums of
/// their enclosures; with AVX-512 where `avx512` says the CPU has it.
pub(crate) fn filter(
    avx512: Option<Avx512>,
    src: &Supports,
    lo: &[f64; 3],
    hi: &[f64; 3],
    cone: Option<&NodeCone>,
    dst: &mut Supports,
) -> Partial {
    dst.reset(src.n);
    dst.caps = src.caps;
    let cone = cone.filter(|_| src.caps);
    #[cfg(target_arch = "x86_64")]
    if avx512.is_some() {
        // SAFETY: an `Avx512` is made only where the CPU has the features (`Avx512::detect`).
        return unsafe { filter_avx512(src, lo, hi, cone, dst) };
    }
    let _ = avx512;
    let none = NodeCone {
        axis: [0.0; 3],
        cos: 0.0,
        sin: 0.0,
    };
    match (cone, src.caps) {
        (Some(c), _) => filter_portable::<true, COLS>(src, lo, hi, c, dst),
        (None, true) => filter_portable::<false, COLS>(src, lo, hi, &none, dst),
        (None, false) => filter_portable::<false, BOX_COLS>(src, lo, hi, &none, dst),
    }
}

/// The cone test of a cap (`dir`, `cos`, `sin`): `cone.rs`'s in `f32`, with a larger slack;
/// the AVX-512 path's operations in the same order.
#[inline(always)]
pub(super) fn cone_meets(c: &NodeCone, dir: [f32; 3], cos: f32, sin: f32) -> bool {
    let dot = (dir[0] * c.axis[0] + dir[1] * c.axis[1]) + dir[2] * c.axis[2];
    dot >= (c.cos * cos - c.sin * sin) - CONE_MARGIN
}

/// The portable filter, with the caps' test (`CONE`) or without, copying `N` columns.
fn filter_portable<const CONE: bool, const N: usize>(
    src: &Supports,
    lo: &[f64; 3],
    hi: &[f64; 3],
    cone: &NodeCone,
    dst: &mut Supports,
) -> Partial {
    let (ss, ds) = (src.stride, dst.stride);
    let d = &src.data;
    let (lo, hi) = (lo.map(down), hi.map(up));
    let mut p = Partial::default();
    let mut m = 0;
    for j in 0..src.n {
        let f = |k: usize| f32::from_bits(d[k * ss + j]);
        let meets = (0..3).all(|a| f(MIN + a) <= hi[a] && f(MAX + a) >= lo[a])
            && (!CONE || {
                let dir = [f(CAP), f(CAP + 1), f(CAP + 2)];
                cone_meets(cone, dir, f(CAP + 3), f(CAP + 4))
            });
        if meets {
            for k in 0..N {
                dst.data[k * ds + m] = d[k * ss + j];
            }
            p.lo[j % 8] += f(LO) as f64;
            p.hi[j % 8] += f(HI) as f64;
            m += 1;
        }
    }
    dst.n = m;
    p
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
/// [`filter_portable`], sixteen entries at a time: the kept lanes compressed to the front of
/// a register and stored whole at the child's end (the lanes past it are overwritten next).
fn filter_avx512(
    src: &Supports,
    lo: &[f64; 3],
    hi: &[f64; 3],
    cone: Option<&NodeCone>,
    dst: &mut Supports,
) -> Partial {
    use std::arch::x86_64::*;
    let (ss, ds) = (src.stride, dst.stride);
    // The memory the unsafe blocks below touch: both buffers hold COLS * stride initialised
    // entries (Supports::reset), each stride a multiple of 16 and at least `room`, the source's
    // entries rounded up to 16 (the source's stride is its room when it was reset, which may
    // exceed its entries; the destination was reset to the source's entries). Every load reads
    // 16 entries of one source column from j < n, a multiple of 16, so ending at
    // j + 16 <= room <= ss; every store writes 16 entries of one destination column from
    // m <= j, so ending at most at j + 16 <= room <= ds.
    let room = src.n.div_ceil(16) * 16;
    assert!(ss >= room && ds >= room && src.data.len() >= COLS * ss && dst.data.len() >= COLS * ds);
    let sp = src.data.as_ptr() as *const i32;
    let dp = dst.data.as_mut_ptr() as *mut i32;
    let mut lov = [_mm512_setzero_ps(); 3];
    let mut hiv = [_mm512_setzero_ps(); 3];
    for a in 0..3 {
        lov[a] = _mm512_set1_ps(down(lo[a]));
        hiv[a] = _mm512_set1_ps(up(hi[a]));
    }
    let cols = src.cols();
    let cv = cone.map(|c| {
        let s = _mm512_set1_ps;
        let axis = [s(c.axis[0]), s(c.axis[1]), s(c.axis[2])];
        (axis, s(c.cos), s(c.sin), s(CONE_MARGIN))
    });
    let mut plo = _mm512_setzero_pd();
    let mut phi = _mm512_setzero_pd();
    let mut m = 0usize;
    let mut j = 0usize;
    while j < src.n {
        let left = src.n - j;
        let mut mask: __mmask16 = if left >= 16 {
            0xffff
        } else {
            (1u16 << left) - 1
        };
        for a in 0..3 {
            let mn = _mm512_castsi512_ps(unsafe {
                _mm512_loadu_si512(sp.add((MIN + a) * ss + j) as *const _)
            });
            let mx = _mm512_castsi512_ps(unsafe {
                _mm512_loadu_si512(sp.add((MAX + a) * ss + j) as *const _)
            });
            mask = _mm512_mask_cmp_ps_mask::<_CMP_LE_OQ>(mask, mn, hiv[a]);
            mask = _mm512_mask_cmp_ps_mask::<_CMP_GE_OQ>(mask, mx, lov[a]);
        }
        if let (Some((axis, cc, sc, margin)), true) = (cv, mask != 0) {
            // `cone_meets`, lane by lane.
            let col = |k: usize| {
                _mm512_castsi512_ps(unsafe { _mm512_loadu_si512(sp.add(k * ss + j) as *const _) })
            };
            let (dx, dy, dz) = (col(CAP), col(CAP + 1), col(CAP + 2));
            let (cb, sb) = (col(CAP + 3), col(CAP + 4));
            let dot = _mm512_add_ps(
                _mm512_add_ps(_mm512_mul_ps(dx, axis[0]), _mm512_mul_ps(dy, axis[1])),
                _mm512_mul_ps(dz, axis[2]),
            );
            let thr = _mm512_sub_ps(
                _mm512_sub_ps(_mm512_mul_ps(cc, cb), _mm512_mul_ps(sc, sb)),
                margin,
            );
            mask = _mm512_mask_cmp_ps_mask::<_CMP_GE_OQ>(mask, dot, thr);
        }
        if mask != 0 {
            for k in 0..cols {
                let v = unsafe { _mm512_loadu_si512(sp.add(k * ss + j) as *const _) };
                // SAFETY: within the destination column (above).
                unsafe {
                    _mm512_storeu_si512(
                        dp.add(k * ds + m) as *mut _,
                        _mm512_maskz_compress_epi32(mask, v),
                    )
                };
            }
            // The sums in f64: the low eight entries, then the high eight, each into the
            // partial sum of its position mod 8 (the portable loop's order).
            let l = unsafe { _mm512_loadu_si512(sp.add(LO * ss + j) as *const _) };
            let h = unsafe { _mm512_loadu_si512(sp.add(HI * ss + j) as *const _) };
            let (m0, m1) = (mask as __mmask8, (mask >> 8) as __mmask8);
            let l0 = _mm512_cvtps_pd(_mm256_castsi256_ps(_mm512_castsi512_si256(l)));
            let l1 = _mm512_cvtps_pd(_mm256_castsi256_ps(_mm512_extracti64x4_epi64::<1>(l)));
            let h0 = _mm512_cvtps_pd(_mm256_castsi256_ps(_mm512_castsi512_si256(h)));
            let h1 = _mm512_cvtps_pd(_mm256_castsi256_ps(_mm512_extracti64x4_epi64::<1>(h)));
            plo = _mm512_mask_add_pd(plo, m0, plo, l0);
            plo = _mm512_mask_add_pd(plo, m1, plo, l1);
            phi = _mm512_mask_add_pd(phi, m0, phi, h0);
            phi = _mm512_mask_add_pd(phi, m1, phi, h1);
            m += mask.count_ones() as usize;
        }
        j += 16;
    }
    dst.n = m;
    let mut p = Partial::default();
    // SAFETY: eight f64 into arrays of eight.
    unsafe {
        _mm512_storeu_pd(p.lo.as_mut_ptr(), plo);
        _mm512_storeu_pd(p.hi.as_mut_ptr(), phi);
    }
    p
}

thread_local! {
    static FREE: RefCell<Vec<Supports>> = const { RefCell::new(Vec::new()) };
}

/// A column buffer for `n` entries from this thread's free list (the smallest that holds
/// them, else the largest, grown), or a new one; empty.
pub(crate) fn take(n: usize) -> Supports {
    let need = COLS * n.div_ceil(16) * 16;
    let mut s = FREE
        .with(|f| {
            let mut f = f.borrow_mut();
            let cap = |s: &Supports| s.data.len();
            let best = (0..f.len())
                .filter(|&i| cap(&f[i]) >= need)
                .min_by_key(|&i| cap(&f[i]))
                .or_else(|| (0..f.len()).max_by_key(|&i| cap(&f[i])));
            best.map(|i| f.swap_remove(i))
        })
        .unwrap_or_default();
    s.reset(n);
    s
}

/// Return a buffer to this thread's free list.
pub(crate) fn give(s: Supports) {
    FREE.with(|f| f.borrow_mut().push(s));
}

#[cfg(test)]
mod tests {
    use super::*;
    use fbs_core::builtin::SplitMix64;

    fn random(g: &mut SplitMix64, n: usize) -> (Supports, Vec<Entry>) {
        let mut s = Supports::default();
        s.reset(n);
        let mut all = Vec::new();
        for i in 0..n {
            let c: [f64; 3] = std::array::from_fn(|_| g.range(-1.0, 1.0));
            let r = 0.05 + 0.2 * g.unit();
            let f = g.unit() - 0.5;
            let e = Entry {
                min: c.map(|v| v - r),
                max: c.map(|v| v + r),
                all: Interval::new(f.min(0.0), f.max(0.0)),
                index: 3 * i as u32,
                object: (i % 3) as u32,
            };
            s.push(&e, None);
            all.push(e);
        }
        (s, all)
    }

    /// A source with more room than entries (as every node below the first is: its columns
    /// were reserved for its parent's entries) has a longer stride than the destination it is
    /// filtered into; both paths give the same columns and sums, level after level. Found by
    /// fuzzing (`render_tiles`): the AVX-512 path asserted equal strides.
    #[test]
    fn filter_from_a_source_with_room_to_spare() {
        let avx512 = crate::features::avx512_for_test("filter_from_a_source_with_room_to_spare");
        let mut g = SplitMix64(11);
        for (room, n) in [(100, 20), (64, 1), (33, 17), (200, 150), (48, 0)] {
            // reserved for `room` entries, holding the first `n`
            let (mut src, _) = random(&mut g, room);
            src.n = n;
            assert!(src.stride > n.div_ceil(16) * 16);
            let cells = [
                ([-1.0; 3], [1.0; 3]),
                ([-0.6; 3], [0.7; 3]),
                ([0.0; 3], [0.4; 3]),
            ];
            let mut a = None::<Supports>;
            let mut b = None::<Supports>;
            for (lo, hi) in cells {
                let mut da = Supports::default();
                let pa = filter(None, a.as_ref().unwrap_or(&src), &lo, &hi, None, &mut da);
                if let Some(avx) = avx512 {
                    let mut db = Supports::default();
                    let pb = filter(
                        Some(avx),
                        b.as_ref().unwrap_or(&src),
                        &lo,
                        &hi,
                        None,
                        &mut db,
                    );
                    for k in 0..da.cols() {
                        assert_eq!(da.col(k), db.col(k), "room {room}, n {n}, column {k}");
                    }
                    assert_eq!(pa.lo.map(f64::to_bits), pb.lo.map(f64::to_bits));
                    assert_eq!(pa.hi.map(f64::to_bits), pb.hi.map(f64::to_bits));
                    b = Some(db);
                }
                a = Some(da);
            }
        }
    }

    /// With caps and a node's cone, both paths keep the entries whose `f32` box meets the cell
    /// and whose cap meets the cone ([`cone_meets`]), in order, with the same columns and sums
    /// (caps of balls seen from an eye, cones of rectangles of a perspective camera's image).
    #[test]
    fn filter_keeps_the_caps_that_meet_the_cone() {
        let avx512 = crate::features::avx512_for_test("filter_keeps_the_caps_that_meet_the_cone");
        let mut g = SplitMix64(13);
        let eye = [0.3, -0.2, 2.8];
        let cam = fbs_core::Camera::perspective(
            eye.into(),
            fbs_core::glam::DVec3::ZERO,
            fbs_core::glam::DVec3::Y,
            45.0,
        );
        let rays = fbs_core::RayGen::new(&cam, 64, 64, None).unwrap();
        for n in [1, 15, 16, 17, 100, 333] {
            let (plain, all) = random(&mut g, n);
            let mut src = Supports::default();
            src.reset(n);
            let mut caps = Vec::new();
            for e in &all {
                let c: [f64; 3] = std::array::from_fn(|a| 0.5 * (e.min[a] + e.max[a]));
                let cap = super::super::cone::Cap::of_ball(eye, c, 0.5 * (e.max[0] - e.min[0]));
                src.push(e, Some(cap.values()));
                caps.push(cap.values().map(|v| v as f32));
            }
            assert_eq!(plain.n, src.n);
            let mut kept_some = 0;
            for _ in 0..20 {
                let c0 = (g.unit() * 60.0) as u32;
                let r0 = (g.unit() * 60.0) as u32;
                let (c1, r1) = (c0 + (g.unit() * 4.0) as u32, r0 + (g.unit() * 4.0) as u32);
                let f = rays.tile_frustum(c0, c1, r0, r1);
                let cone = super::super::cone::Cone::of(&f).unwrap().in_f32();
                let (lo, hi) = ([-1.0; 3], [1.0; 3]);
                let want: Vec<u32> = all
                    .iter()
                    .zip(&caps)
                    .filter(|(e, v)| {
                        let boxed = (0..3)
                            .all(|a| down(e.min[a]) <= up(hi[a]) && up(e.max[a]) >= down(lo[a]));
                        boxed && cone_meets(&cone, [v[0], v[1], v[2]], v[3], v[4])
                    })
                    .map(|(e, _)| e.index)
                    .collect();
                let mut a = Supports::default();
                let pa = filter(None, &src, &lo, &hi, Some(&cone), &mut a);
                assert_eq!(a.indices(), &want[..], "n {n}");
                kept_some += (!want.is_empty() && want.len() < n) as usize;
                if let Some(avx) = avx512 {
                    let mut b = Supports::default();
                    let pb = filter(Some(avx), &src, &lo, &hi, Some(&cone), &mut b);
                    for k in 0..COLS {
                        assert_eq!(a.col(k), b.col(k), "n {n}, column {k}, AVX-512");
                    }
                    assert_eq!(pa.lo.map(f64::to_bits), pb.lo.map(f64::to_bits));
                    assert_eq!(pa.hi.map(f64::to_bits), pb.hi.map(f64::to_bits));
                }
            }
            assert!(
                n < 100 || kept_some > 0,
                "n {n}: the cones keep all or none"
            );
        }
    }

    /// Both paths keep the entries whose `f32` boxes meet the cell rounded outwards, in
    /// order — every entry whose `f64` box meets the cell among them — with the same partial
    /// sums bit for bit, each enclosure holding the `f64` one (sizes around the blocks of 16,
    /// cells small and large, some touching a box exactly).
    #[test]
    fn filter_keeps_the_boxes_that_meet_the_cell() {
        let avx512 = crate::features::avx512_for_test("filter_keeps_the_boxes_that_meet_the_cell");
        let mut g = SplitMix64(7);
        for n in [0, 1, 7, 8, 9, 15, 16, 17, 31, 33, 100, 1001] {
            let (src, all) = random(&mut g, n);
            for t in 0..20 {
                let c: [f64; 3] = std::array::from_fn(|_| g.range(-1.0, 1.0));
                let h = 0.5 * g.unit();
                let (mut lo, hi) = (c.map(|v| v - h), c.map(|v| v + h));
                assert!(down(1e300) <= f32::MAX && up(-1e300) >= f32::MIN);
                for x in [0.0, 1e-40, -1e-40, 1.0, -1.0, 0.1, -0.1, 3.0e38, 1e-30] {
                    assert!((down(x) as f64) < x && (up(x) as f64) > x, "{x}");
                }
                if t % 4 == 0 && n > 0 {
                    // A cell whose low x is exactly some box's high x: kept.
                    lo[0] = all[n / 2].max[0];
                }
                let meets64 = |e: &Entry| (0..3).all(|a| e.min[a] <= hi[a] && e.max[a] >= lo[a]);
                let meets32 = |e: &Entry| {
                    (0..3).all(|a| down(e.min[a]) <= up(hi[a]) && up(e.max[a]) >= down(lo[a]))
                };
                let want: Vec<u32> = all.iter().filter(|e| meets32(e)).map(|e| e.index).collect();
                let mut a = Supports::default();
                let pa = filter(None, &src, &lo, &hi, None, &mut a);
                let got: Vec<u32> = a.indices().to_vec();
                assert_eq!(got, want, "n {n}");
                for e in all.iter().filter(|e| meets64(e)) {
                    assert!(got.contains(&e.index), "n {n}: {} lost", e.index);
                }
                for ((o, q), i) in a.enclosures().zip(&got) {
                    let e = &all[*i as usize / 3];
                    assert_eq!(o, e.object);
                    assert!(
                        q.lo <= e.all.lo && q.hi >= e.all.hi,
                        "n {n}: {q:?} {:?}",
                        e.all
                    );
                }
                let seq = a.enclosures().fold(Interval::point(0.0), |s, (_, e)| s + e);
                let t = pa.total();
                assert!((t.lo - seq.lo).abs() <= 1e-12 && (t.hi - seq.hi).abs() <= 1e-12);
                if let Some(avx) = avx512 {
                    let mut b = Supports::default();
                    let pb = filter(Some(avx), &src, &lo, &hi, None, &mut b);
                    for k in 0..a.cols() {
                        assert_eq!(a.col(k), b.col(k), "n {n}, column {k}, AVX-512");
                    }
                    assert_eq!(pa.lo.map(f64::to_bits), pb.lo.map(f64::to_bits));
                    assert_eq!(pa.hi.map(f64::to_bits), pb.hi.map(f64::to_bits));
                }
            }
        }
    }
}
