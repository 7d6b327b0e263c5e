//! The perspective camera's rays of a tile in packets: [`RayGen::ray`] of every pixel (the
//! direction through the pixel centre, made unit length, clipped to the bounds by
//! [`fbs_core::camera::clip`]) with the same operations, the same rays bit for bit: the
//! directions, the slab parameters and the clip lane by lane, the clip's own comparisons only
//! for the rays where its rules for a zero direction component, a tie or a NaN could decide
//! (a lane with a zero component; every lane where the eye lies on a face of the bounds).

use fbs_core::{PerspectiveFrame, Ray, RayGen};
use glam::DVec3;

use super::lanes::MAX_LANES;
use super::terms::RayLanes;
use super::v4::V4;
use super::v8::V8;
use super::wide::Wide;
use super::width::{Kind, Simd};
use crate::plan::Rect;

/// The rays of the pixels of `r`, row-major, into `pix` (cleared first), for the perspective
/// camera of `rays`; false (nothing written) for the orthographic camera.
pub(crate) fn perspective_rays(simd: Simd, rays: &RayGen, r: &Rect, pix: &mut Vec<Ray>) -> bool {
    let Some(c) = PerspRays::new(rays) else {
        return false;
    };
    pix.clear();
    // SAFETY: a `Simd` is made only for a width the CPU runs (`Simd::new`).
    unsafe {
        match simd.kind() {
            Kind::Avx512 => rays_avx512(&c, r, pix),
            Kind::Avx2 => rays_avx2(&c, r, pix),
        }
    }
    true
}

#[target_feature(enable = "avx2")]
fn rays_avx2(c: &PerspRays, r: &Rect, pix: &mut Vec<Ray>) {
    rays_body::<V4>(c, r, pix)
}

#[target_feature(enable = "avx512f,avx2")]
fn rays_avx512(c: &PerspRays, r: &Rect, pix: &mut Vec<Ray>) {
    rays_body::<V8>(c, r, pix)
}

/// What the rays of a perspective frame's pixels are made from ([`RayGen::ray`]): the camera's
/// frame, the image size, and per axis the bounds' slab from the eye and where the eye lies
/// against it (`clip`'s tests).
#[derive(Clone, Copy)]
pub(crate) struct PerspRays {
    f: PerspectiveFrame,
    w: f64,
    h: f64,
    below: [f64; 3],
    above: [f64; 3],
    outside: [bool; 3],
    on_face: [bool; 3],
    /// Whether every lane takes `clip`'s own comparisons ([`clip_lane`]): the eye on a face of
    /// the bounds (a slab parameter of ±0, where `clip`'s tie rule decides), or a slab
    /// parameter or the forward direction not finite. Otherwise a lane's slab parameters are
    /// neither zero nor NaN wherever its direction component is not zero (a unit direction's
    /// reciprocal is at least about 1 in magnitude, so a nonzero finite product neither
    /// vanishes nor is NaN), and only a zero component needs `clip`'s own comparisons.
    all_odd: bool,
}

/// `k + 0.5` in lane k: the pixel centres of a chunk from its first column.
const CENTRES: [f64; MAX_LANES] = [0.5, 1.5, 2.5, 3.5, 4.5, 5.5, 6.5, 7.5];

/// The rays of up to a packet's width of consecutive pixels of a row, as lanes: the unit
/// directions, the entry and exit parameters of the bounds and the entry face's outward
/// normal ([`Ray`]'s fields but the origin, the eye).
#[derive(Clone, Copy)]
pub(super) struct RayChunk<W> {
    pub(super) d: [W; 3],
    pub(super) tmin: W,
    pub(super) tmax: W,
    pub(super) entry: [W; 3],
}

impl<W: Wide> RayChunk<W> {
    /// The rays as a packet's ray lanes.
    #[inline(always)]
    pub(super) fn ray_lanes(&self) -> RayLanes<W> {
        RayLanes {
            d: self.d,
            tmin: self.tmin,
            entry: self.entry,
        }
    }
}

impl PerspRays {
    /// For the perspective camera of `rays`; `None` for the orthographic camera.
    pub(crate) fn new(rays: &RayGen) -> Option<Self> {
        let f = rays.perspective_frame()?;
        let b = rays.bounds();
        let eye = f.eye.to_array();
        let (lo, hi) = (b.min.to_array(), b.max.to_array());
        let below: [f64; 3] = std::array::from_fn(|i| lo[i] - eye[i]);
        let above: [f64; 3] = std::array::from_fn(|i| hi[i] - eye[i]);
        let on_face = std::array::from_fn(|i| eye[i] == lo[i] || eye[i] == hi[i]);
        let plain = |x: f64| x != 0.0 && !x.is_nan();
        let all_odd = on_face.contains(&true)
            || !below.iter().chain(&above).all(|&x| plain(x))
            || !f.fwd.is_finite();
        Some(PerspRays {
            f,
            w: rays.width() as f64,
            h: rays.height() as f64,
            below,
            above,
            outside: std::array::from_fn(|i| eye[i] < lo[i] || eye[i] > hi[i]),
            on_face,
            all_odd,
        })
    }

    /// The eye, every ray's origin.
    #[inline(always)]
    pub(crate) fn eye(&self) -> DVec3 {
        self.f.eye
    }

    /// The image plane's `v` of pixel row `row` (`RayGen::ray_at(_, row + 0.5)`).
    #[inline(always)]
    pub(super) fn row_v(&self, row: u32) -> f64 {
        let ny = 1.0 - 2.0 * (row as f64 + 0.5) / self.h;
        ny * self.f.ty
    }

    /// The rays of the `n` pixels from column `col` of the row of `v` ([`Self::row_v`]), lane
    /// by lane with [`RayGen::ray`]'s operations; lanes `n..` repeat the last column.
    #[inline(always)]
    pub(super) fn chunk<W: Wide>(&self, v: f64, col: u32, n: usize) -> RayChunk<W> {
        let f = &self.f;
        let (fwd, right, up) = (f.fwd.to_array(), f.right.to_array(), f.up.to_array());
        let zero = W::splat(0.0);
        // The pixel centres `col + k + 0.5`: exact either way (integers and halves far below
        // 2^52).
        let cs = if n == W::N {
            W::splat(col as f64) + W::load(&CENTRES)
        } else {
            let mut cs = [0.0; MAX_LANES];
            for (k, c) in cs.iter_mut().enumerate() {
                // The padded lanes repeat the last column.
                *c = (col + k.min(n - 1) as u32) as f64 + 0.5;
            }
            W::from_lanes(&cs)
        };
        // `RayGen::ray_at(col + 0.5, row + 0.5)`.
        let nx = W::splat(-1.0) + W::splat(2.0) * cs / W::splat(self.w);
        let u = nx * W::splat(f.tx);
        let d: [W; 3] = std::array::from_fn(|i| {
            W::splat(fwd[i]) + u * W::splat(right[i]) + W::splat(v) * W::splat(up[i])
        });
        // `fbs_core::unit(d).unwrap_or(fwd)`.
        let len = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
        let ok = len.gt(zero) & len.lt(W::splat(f64::INFINITY));
        let d: [W; 3] = std::array::from_fn(|i| W::select(ok, d[i] / len, W::splat(fwd[i])));
        // `clip` lane by lane: per axis the slab's entry and exit, the latest entry (and
        // its face) and the earliest exit. A lane with a zero direction component takes
        // `clip`'s own comparisons instead ([`clip_lane`]), and so does every lane where
        // `all_odd`: there its ties (the eye on a face), its ±0 and its NaN rules decide.
        let mut tmin = zero;
        let mut tmax = W::splat(f64::INFINITY);
        let mut entry = [d[0].neg(), d[1].neg(), d[2].neg()];
        for (i, &di) in d.iter().enumerate() {
            let inv = W::splat(1.0) / di;
            // `inv > 0` is `d > 0` but where d is +0 (a lane of `clip_lane`).
            let pos = inv.gt(zero);
            let (a, c) = (W::splat(self.below[i]) * inv, W::splat(self.above[i]) * inv);
            let (e0, e1) = (W::select(pos, a, c), W::select(pos, c, a));
            let later = e0.gt(tmin);
            tmin = W::select(later, e0, tmin);
            let face = W::select(pos, W::splat(-1.0), W::splat(1.0));
            for (j, e) in entry.iter_mut().enumerate() {
                *e = W::select(later, if j == i { face } else { zero }, *e);
            }
            tmax = W::select(e1.lt(tmax), e1, tmax);
        }
        let lanes = (1u32 << n) - 1;
        let odd = if self.all_odd {
            lanes
        } else {
            W::bits(d[0].eq(zero) | d[1].eq(zero) | d[2].eq(zero)) & lanes
        };
        let mut out = RayChunk {
            d,
            tmin,
            tmax,
            entry,
        };
        if odd != 0 {
            self.clip_odd(&mut out, odd);
        }
        out
    }

    /// The lanes of `odd` (bits) of `c` clipped by [`clip_lane`] from their directions (the
    /// slab parameters formed again with the lanes' operations).
    #[inline(always)]
    fn clip_odd<W: Wide>(&self, c: &mut RayChunk<W>, odd: u32) {
        let dl = c.d.map(|x| x.to_lanes());
        let (mut tmin, mut tmax) = (c.tmin.to_lanes(), c.tmax.to_lanes());
        let mut entry = c.entry.map(|x| x.to_lanes());
        for k in 0..W::N {
            if odd >> k & 1 == 0 {
                continue;
            }
            let da = [dl[0][k], dl[1][k], dl[2][k]];
            let (mut e0, mut e1) = ([0.0; 3], [0.0; 3]);
            for i in 0..3 {
                let inv = 1.0 / da[i];
                let (a, c) = (self.below[i] * inv, self.above[i] * inv);
                (e0[i], e1[i]) = if inv > 0.0 { (a, c) } else { (c, a) };
            }
            let ray = clip_lane(self.f.eye, da, e0, e1, &self.outside, &self.on_face);
            (tmin[k], tmax[k]) = (ray.tmin, ray.tmax);
            for (e, n) in entry.iter_mut().zip(ray.entry_normal.to_array()) {
                e[k] = n;
            }
        }
        c.tmin = W::from_lanes(&tmin);
        c.tmax = W::from_lanes(&tmax);
        c.entry = entry.each_ref().map(W::from_lanes);
    }
}

#[inline(always)]
fn rays_body<W: Wide>(c: &PerspRays, r: &Rect, pix: &mut Vec<Ray>) {
    pix.reserve((r.cols() * r.rows()) as usize);
    for row in r.r0..=r.r1 {
        let v = c.row_v(row);
        let mut col = r.c0;
        while col <= r.c1 {
            let n = (r.c1 - col + 1).min(W::N as u32) as usize;
            let ch = c.chunk::<W>(v, col, n);
            if n == W::N {
                let [d0, d1, d2] = ch.d;
                let [e0, e1, e2] = ch.entry;
                let lanes = [d0, d1, d2, ch.tmin, ch.tmax, e0, e1, e2];
                W::store_rays(lanes, c.f.eye, &mut pix.spare_capacity_mut()[..n]);
                // SAFETY: the n slots after the length were written just above.
                unsafe { pix.set_len(pix.len() + n) };
                col += n as u32;
                continue;
            }
            let dl = ch.d.map(|x| x.to_lanes());
            let (tmin, tmax) = (ch.tmin.to_lanes(), ch.tmax.to_lanes());
            let entry = ch.entry.map(|x| x.to_lanes());
            // Written into the capacity reserved above: no capacity check per ray.
            let spare = &mut pix.spare_capacity_mut()[..n];
            for (k, slot) in spare.iter_mut().enumerate() {
                slot.write(Ray {
                    origin: c.f.eye,
                    dir: DVec3::new(dl[0][k], dl[1][k], dl[2][k]),
                    tmin: tmin[k],
                    tmax: tmax[k],
                    entry_normal: DVec3::new(entry[0][k], entry[1][k], entry[2][k]),
                });
            }
            // SAFETY: the n slots after the length were written just above.
            unsafe { pix.set_len(pix.len() + n) };
            col += n as u32;
        }
    }
}

/// [`fbs_core::camera::clip`] of the ray from `eye` along `da`, from its slab parameters
/// `e0` (entries) and `e1` (exits) per axis; `outside` and `on_face`: where the eye lies
/// against each axis's slab.
#[inline(never)]
fn clip_lane(
    eye: DVec3,
    da: [f64; 3],
    e0: [f64; 3],
    e1: [f64; 3],
    outside: &[bool; 3],
    on_face: &[bool; 3],
) -> Ray {
    let mut tmin = 0.0f64;
    let mut tmax = f64::INFINITY;
    let mut entry_normal = [-da[0], -da[1], -da[2]];
    for i in 0..3 {
        if da[i] == 0.0 {
            if outside[i] {
                tmax = -1.0;
            }
            continue;
        }
        if e0[i] > tmin {
            tmin = e0[i];
            entry_normal = [0.0; 3];
            entry_normal[i] = if da[i] > 0.0 { -1.0 } else { 1.0 };
        } else if e0[i] == tmin && tmin == 0.0 && on_face[i] {
            entry_normal = [0.0; 3];
            entry_normal[i] = if da[i] > 0.0 { -1.0 } else { 1.0 };
        }
        tmax = tmax.min(e1[i]);
    }
    Ray {
        origin: eye,
        dir: DVec3::from_array(da),
        tmin,
        tmax,
        entry_normal: DVec3::from_array(entry_normal),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Packets;
    use fbs_core::{Aabb, Camera};

    /// The packets' rays are [`RayGen::ray`]'s, field for field, for cameras outside, inside
    /// and on the face of the bounds, over rectangles of every width (padded lanes) at every
    /// width the CPU runs.
    #[test]
    fn packet_rays_are_the_scalar_rays() {
        let cams = [
            (DVec3::new(0.3, 0.4, 3.0), DVec3::ZERO, 40.0),
            (DVec3::new(0.1, 0.2, 0.5), DVec3::ZERO, 100.0),
            // The eye on the face z = 1 of the bounds.
            (DVec3::new(0.0, 0.0, 1.0), DVec3::ZERO, 60.0),
            // Looking along an axis: directions with zero components.
            (DVec3::new(3.0, 0.0, 0.0), DVec3::ZERO, 30.0),
            // The same above the bounds' y range: a zero y component there misses them.
            (DVec3::new(3.0, 1.5, 0.0), DVec3::new(0.0, 1.5, 0.0), 30.0),
        ];
        let widths: Vec<_> = [Packets::Avx2, Packets::Avx512]
            .into_iter()
            .filter_map(Simd::new)
            .collect();
        for (eye, target, fov) in cams {
            let cam = Camera::perspective(eye, target, DVec3::Y, fov);
            let bounds = Aabb {
                min: DVec3::new(-1.0, -0.7, -0.9),
                max: DVec3::new(0.8, 1.0, 1.0),
            };
            for (w, h) in [(37, 23), (64, 64), (5, 3)] {
                let rays = RayGen::new(&cam, w, h, Some(bounds)).unwrap();
                for rect in [
                    Rect {
                        c0: 0,
                        c1: w - 1,
                        r0: 0,
                        r1: h - 1,
                    },
                    Rect {
                        c0: 1,
                        c1: 1,
                        r0: 2,
                        r1: 2,
                    },
                    Rect {
                        c0: 2,
                        c1: w.min(18) - 1,
                        r0: 0,
                        r1: 1,
                    },
                ] {
                    for &simd in &widths {
                        let mut pix = Vec::new();
                        assert!(perspective_rays(simd, &rays, &rect, &mut pix));
                        let want: Vec<Ray> = (rect.r0..=rect.r1)
                            .flat_map(|row| (rect.c0..=rect.c1).map(move |c| (row, c)))
                            .map(|(row, c)| rays.ray(row, c))
                            .collect();
                        assert_eq!(pix.len(), want.len());
                        for (a, b) in pix.iter().zip(&want) {
                            let bits = |r: &Ray| {
                                let v = [r.origin, r.dir, r.entry_normal];
                                let mut out: Vec<u64> = v
                                    .iter()
                                    .flat_map(|x| x.to_array())
                                    .map(f64::to_bits)
                                    .collect();
                                out.extend([r.tmin.to_bits(), r.tmax.to_bits()]);
                                out
                            };
                            assert_eq!(bits(a), bits(b), "{eye} {w}x{h} {rect:?}: {a:?} vs {b:?}");
                        }
                    }
                }
            }
        }
        let ortho = RayGen::new(&Camera::default(), 8, 8, None).unwrap();
        if let Some(&simd) = widths.first() {
            let r = Rect {
                c0: 0,
                c1: 7,
                r0: 0,
                r1: 7,
            };
            assert!(!perspective_rays(simd, &ortho, &r, &mut Vec::new()));
        }
    }
}
