//! Writing resolved pixels straight into the frame, from the tile workers.
//!
//! Every pixel of the image belongs to exactly one job of a frame: a tile of phase 2 or a
//! rejected rectangle of phase 1 (the quadtree leaves partition the image). Each job writes
//! its own pixels — depth, normal and colour of a hit, or NaN and the background of a miss —
//! directly into the frame buffers, so there is no per-tile result buffer, no serial copy
//! into the frame and no serial background fill before the frame starts.
//!
//! The writes are what the small scenes' frames wait on: a row of a frame 1024 pixels wide is
//! 4 KiB of depth, so each row of a tile or a gap lies in other pages than the row above, and
//! the hardware prefetchers, which stop at page boundaries, do not fetch the lines ahead. So a
//! tile asks for all of its lines (depth, normals, colours: 80 lines for 16x16 pixels) before
//! its rays are solved, and a gap asks for each row's lines while it writes the row above
//! ([`Sink::prefetch`], [`FrameOut::prefetch`]); that took about 40–45 % off the frames of
//! `paper-0`, `paper-16` and the sphere (docs/BENCHMARKS.md).
//!
//! Shading is [`fbs_core::shade::shade`] followed by [`fbs_core::shade::to_rgba8`], bit for
//! bit, with the half-vectors of the lights computed once per frame when the view direction
//! is the same for every pixel (the orthographic camera); `tests::shader_is_bit_identical`
//! checks that against the shared function.

use fbs_core::model::Light;
use fbs_core::quadric::{dot, normalize};
use fbs_core::shade::{AMBIENT, SHININESS, SPECULAR};
use std::mem::MaybeUninit;

use fbs_core::Vec3;

use crate::ray::Hit;

/// A frame's buffers before every pixel is written.
pub(crate) struct FrameBufs {
    depth: Vec<MaybeUninit<f32>>,
    normals: Vec<MaybeUninit<[f32; 3]>>,
    rgba: Vec<MaybeUninit<[u8; 4]>>,
}

/// `v`'s allocation as `n` uninitialised elements (grown where it is smaller).
fn uninit<T>(v: Vec<T>, n: usize) -> Vec<MaybeUninit<T>> {
    let mut v = std::mem::ManuallyDrop::new(v);
    // SAFETY: MaybeUninit<T> has T's layout; the length is set to 0, so nothing is read.
    let mut v: Vec<MaybeUninit<T>> =
        unsafe { Vec::from_raw_parts(v.as_mut_ptr().cast(), 0, v.capacity()) };
    v.reserve_exact(n);
    // SAFETY: the capacity is at least n, and MaybeUninit needs no initialisation.
    unsafe { v.set_len(n) };
    v
}

fn assume_init<T>(v: Vec<MaybeUninit<T>>) -> Vec<T> {
    let mut v = std::mem::ManuallyDrop::new(v);
    // SAFETY: same layout, allocation and length; the caller promises every element is written.
    unsafe { Vec::from_raw_parts(v.as_mut_ptr() as *mut T, v.len(), v.capacity()) }
}

impl FrameBufs {
    /// Buffers of `n` pixels, uninitialised, in the allocations of `frame`'s buffers (which
    /// are left empty; a frame of another size is fine).
    pub fn take(frame: &mut fbs_core::Frame, n: usize) -> Self {
        FrameBufs {
            depth: uninit(std::mem::take(&mut frame.depth), n),
            normals: uninit(std::mem::take(&mut frame.normals), n),
            rgba: uninit(std::mem::take(&mut frame.rgba), n),
        }
    }

    /// The buffers as depth, normals and colours.
    ///
    /// # Safety
    /// Every pixel must have been written through a [`FrameOut`] of these buffers.
    pub unsafe fn assume_init(self) -> (Vec<f32>, Vec<[f32; 3]>, Vec<[u8; 4]>) {
        (
            assume_init(self.depth),
            assume_init(self.normals),
            assume_init(self.rgba),
        )
    }
}

/// Raw views of a frame's buffers, shared by the workers of one frame.
///
/// Safety contract: a pixel index is written by one job only (the quadtree leaves are
/// disjoint), and the buffers outlive every job (the jobs run inside `render`, which holds
/// them for that time).
pub(crate) struct FrameOut {
    depth: *mut f32,
    normals: *mut [f32; 3],
    rgba: *mut [u8; 4],
    len: usize,
    /// Image width.
    pub width: usize,
    /// Colour of a miss.
    pub background: [u8; 4],
}

// SAFETY: the jobs write disjoint pixels (see the type's contract).
unsafe impl Send for FrameOut {}
unsafe impl Sync for FrameOut {}

impl FrameOut {
    /// Views of the buffers of an image `width` pixels wide.
    pub fn new(bufs: &mut FrameBufs, width: u32, background: [u8; 4]) -> Self {
        let len = bufs.depth.len();
        assert!(bufs.normals.len() == len && bufs.rgba.len() == len);
        FrameOut {
            depth: bufs.depth.as_mut_ptr() as *mut f32,
            normals: bufs.normals.as_mut_ptr() as *mut [f32; 3],
            rgba: bufs.rgba.as_mut_ptr() as *mut [u8; 4],
            len,
            width: width as usize,
            background,
        }
    }

    /// Write a hit at pixel `i`.
    #[inline]
    pub fn hit(&self, i: usize, depth: f32, normal: [f32; 3], rgba: [u8; 4]) {
        assert!(i < self.len);
        // SAFETY: in bounds (checked), and pixel i belongs to the calling job only.
        unsafe {
            self.depth.add(i).write(depth);
            self.normals.add(i).write(normal);
            self.rgba.add(i).write(rgba);
        }
    }

    /// Write the depth and normal of a hit at pixel `i` (its colour follows: [`Self::color`]).
    #[inline]
    pub fn shape(&self, i: usize, depth: f32, normal: [f32; 3]) {
        assert!(i < self.len);
        // SAFETY: in bounds (checked), and pixel i belongs to the calling job only.
        unsafe {
            self.depth.add(i).write(depth);
            self.normals.add(i).write(normal);
        }
    }

    /// Write the colour of pixel `i`.
    #[inline]
    pub fn color(&self, i: usize, rgba: [u8; 4]) {
        assert!(i < self.len);
        // SAFETY: in bounds (checked), and pixel i belongs to the calling job only.
        unsafe { self.rgba.add(i).write(rgba) }
    }

    /// Ask for the cache lines of pixels `i..i + n` (one row segment) with intent to write,
    /// ahead of the writes (see the module notes: a frame's rows lie in different pages, which
    /// the hardware prefetchers do not cross). Only a hint: nothing changes but the timing.
    #[inline]
    pub fn prefetch(&self, i: usize, n: usize) {
        #[cfg(target_arch = "x86_64")]
        {
            use std::arch::x86_64::{_mm_prefetch, _MM_HINT_ET0};
            if n == 0 || i + n > self.len {
                return;
            }
            let lines = |p: *const u8, bytes: usize| {
                let end = p as usize + bytes;
                let mut a = p as usize & !63;
                while a < end {
                    // SAFETY: a prefetch is a hint that never faults or writes.
                    unsafe { _mm_prefetch::<_MM_HINT_ET0>(a as *const i8) };
                    a += 64;
                }
            };
            // SAFETY: the pixels i..i + n are in bounds (checked above).
            unsafe {
                lines(self.depth.add(i) as *const u8, 4 * n);
                lines(self.normals.add(i) as *const u8, 12 * n);
                lines(self.rgba.add(i) as *const u8, 4 * n);
            }
        }
        #[cfg(not(target_arch = "x86_64"))]
        let _ = (i, n);
    }

    /// Write a miss at pixels `i..i + n` (one row segment).
    #[inline]
    pub fn misses(&self, i: usize, n: usize) {
        assert!(i + n <= self.len);
        // SAFETY: in bounds (checked), and the pixels belong to the calling job only.
        unsafe {
            for k in i..i + n {
                self.depth.add(k).write(f32::NAN);
                self.normals.add(k).write([f32::NAN; 3]);
                self.rgba.add(k).write(self.background);
            }
        }
    }
}

/// One light with its half-vector for a fixed view direction, if the view is fixed.
#[derive(Clone, Copy)]
pub(crate) struct Lamp {
    pub direction: Vec3,
    pub intensity: f64,
    pub half: Option<Vec3>,
}

/// The shading of [`fbs_core::shade`] with per-frame constants.
pub(crate) struct Shader {
    lamps: Vec<Lamp>,
    /// Whether the half-vectors are precomputed (the view is the same for every ray).
    fixed: bool,
    srgb: Srgb8,
}

/// [`to_srgb8`] as a table walk without per-call initialisation check or saturating casts:
/// the same table (the linear values where the rounded 8-bit output steps up) and the same
/// answer, the number of steps at or below the clamped value.
struct Srgb8 {
    steps: [f64; 256],
    start: Box<[u8; Srgb8::BUCKETS + 1]>,
    /// `start` as i32, for the packets' gathers.
    start32: Box<[i32; Srgb8::BUCKETS + 1]>,
}

/// Buckets of the sRGB table ([`Shader::srgb_tables`]).
pub(crate) const SRGB_BUCKETS: usize = Srgb8::BUCKETS;

impl Srgb8 {
    const BUCKETS: usize = 4096;

    fn new() -> Self {
        let mut steps = [f64::INFINITY; 256];
        for (k, s) in steps.iter_mut().take(255).enumerate() {
            *s = fbs_core::shade::srgb_to_linear((k as f64 + 0.5) / 255.0);
        }
        // The closest steps are the first two (the transfer function is steepest at 0):
        // at least a bucket apart, so a bucket never holds two.
        assert!(
            steps
                .windows(2)
                .take(254)
                .all(|w| w[1] - w[0] > 1.0 / Self::BUCKETS as f64),
            "two sRGB steps in one bucket"
        );
        let mut start = Box::new([0u8; Self::BUCKETS + 1]);
        for (i, st) in start.iter_mut().enumerate() {
            let v = i as f64 / Self::BUCKETS as f64;
            *st = steps.partition_point(|&s| s <= v) as u8;
        }
        let mut start32 = Box::new([0i32; Self::BUCKETS + 1]);
        for (w, &b) in start32.iter_mut().zip(start.iter()) {
            *w = b as i32;
        }
        Srgb8 {
            steps,
            start,
            start32,
        }
    }

    #[inline]
    fn get(&self, v: f64) -> u8 {
        // max/min map NaN to 0 and clamp to [0, 1] (a -0.0 compares like 0.0 below).
        let v = v.max(0.0).min(1.0);
        // SAFETY: v is in [0, 1], so v · BUCKETS is in [0, BUCKETS] and fits an i32.
        let b = unsafe { (v * Self::BUCKETS as f64).to_int_unchecked::<i32>() } as usize;
        let k = self.start[b.min(Self::BUCKETS)] as usize;
        // A bucket holds at most one step (`new` checks that the steps are further apart than
        // a bucket is wide), and steps[255] is infinite, so k + 1 stays below 256.
        (k + (self.steps[k & 255] <= v) as usize) as u8
    }
}

impl Shader {
    /// A shader for the lights; `view`: the direction towards the viewer when it is the same
    /// for every pixel (`-dir` of the orthographic rays).
    pub fn new(lights: &[Light], view: Option<Vec3>) -> Self {
        let lamps = lights
            .iter()
            .map(|l| Lamp {
                direction: l.direction,
                intensity: l.intensity,
                half: view.and_then(|v| half(l.direction, v)),
            })
            .collect();
        Shader {
            lamps,
            fixed: view.is_some(),
            srgb: Srgb8::new(),
        }
    }

    /// `to_rgba8(shade(albedo, normal, view, lights))`, `view = -ray_dir`.
    #[inline]
    pub fn rgba(&self, albedo: Vec3, normal: Vec3, ray_dir: Vec3) -> [u8; 4] {
        let view = [-ray_dir[0], -ray_dir[1], -ray_dir[2]];
        let mut diffuse = AMBIENT;
        let mut spec = 0.0;
        for l in &self.lamps {
            let ndl = dot(normal, l.direction);
            if ndl > 0.0 {
                diffuse += l.intensity * ndl;
                let h = if self.fixed {
                    l.half
                } else {
                    half(l.direction, view)
                };
                if let Some(h) = h {
                    let ndh = dot(normal, h).max(0.0);
                    spec += l.intensity * SPECULAR * ndh.powi(SHININESS);
                }
            }
        }
        [
            self.srgb.get((albedo[0] * diffuse + spec).clamp(0.0, 1.0)),
            self.srgb.get((albedo[1] * diffuse + spec).clamp(0.0, 1.0)),
            self.srgb.get((albedo[2] * diffuse + spec).clamp(0.0, 1.0)),
            255,
        ]
    }

    /// The lights with their half-vectors.
    #[inline(always)]
    pub fn lamps(&self) -> &[Lamp] {
        &self.lamps
    }

    /// Whether the half-vectors are fixed (precomputed for the orthographic view).
    pub fn fixed(&self) -> bool {
        self.fixed
    }

    /// The sRGB table: the linear value of each 8-bit step (`steps[k]`: where the output
    /// steps from k to k + 1; `steps[255]` is infinite) and, per bucket of [`SRGB_BUCKETS`]
    /// over [0, 1], the output at the bucket's low end. A bucket holds at most one step:
    /// `to_srgb8(v) = start[⌊v · BUCKETS⌋] + (steps[start[..]] <= v)` for v in [0, 1].
    pub fn srgb_tables(&self) -> (&[f64; 256], &[i32; SRGB_BUCKETS + 1]) {
        (&self.srgb.steps, &self.srgb.start32)
    }

    /// The colour of a hit record on a ray.
    #[inline]
    pub fn hit(&self, scene: &fbs_core::FlatScene, h: &Hit, ray_dir: Vec3) -> [u8; 4] {
        self.rgba(scene.objects[h.object as usize].color, h.normal, ray_dir)
    }
}

/// Where a tile's resolved pixels go: the frame, shaded.
pub(crate) struct Sink<'a> {
    /// The frame buffers.
    pub out: FrameOut,
    /// The shading constants.
    pub shader: Shader,
    /// The scene (object colours).
    pub scene: &'a fbs_core::FlatScene,
    /// The ray packets one-object orthographic cells go through (`crate::packet`).
    pub packets: crate::Packets,
}

impl Sink<'_> {
    /// Frame index of a pixel.
    #[inline]
    pub fn index(&self, row: u32, col: u32) -> usize {
        row as usize * self.out.width + col as usize
    }

    /// Shade and write a hit at pixel (row, col).
    #[inline]
    pub fn hit(&self, row: u32, col: u32, ray_dir: Vec3, h: &Hit) {
        let c = self.shader.hit(self.scene, h, ray_dir);
        let n = [h.normal[0] as f32, h.normal[1] as f32, h.normal[2] as f32];
        self.out.hit(self.index(row, col), h.t as f32, n, c);
    }

    /// Prefetch the output lines of a rectangle of pixels (a tile, before its rays are
    /// solved: the lines arrive while it computes).
    pub fn prefetch(&self, r: &crate::subdivide::Rect) {
        let n = (r.c1 - r.c0 + 1) as usize;
        for row in r.r0..=r.r1 {
            self.out.prefetch(self.index(row, r.c0), n);
        }
    }

    /// Write misses over a rectangle of pixels, each row's lines asked for while the row
    /// above is written.
    pub fn misses(&self, r: &crate::subdivide::Rect) {
        let n = (r.c1 - r.c0 + 1) as usize;
        self.out.prefetch(self.index(r.r0, r.c0), n);
        for row in r.r0..=r.r1 {
            if row < r.r1 {
                self.out.prefetch(self.index(row + 1, r.c0), n);
            }
            self.out.misses(self.index(row, r.c0), n);
        }
    }
}

/// `x.powi(SHININESS)` by the square-and-multiply of `powi` (the factors x^(2^i) of the set
/// bits, multiplied from the lowest): the same product, written out so that it vectorises.
#[inline(always)]
pub(crate) fn powi_shininess<T: Copy + std::ops::Mul<Output = T>>(x: T, one: T) -> T {
    let mut r = one;
    let mut s = x;
    let mut b = SHININESS as u32;
    loop {
        if b & 1 == 1 {
            r = r * s;
        }
        b >>= 1;
        if b == 0 {
            return r;
        }
        s = s * s;
    }
}

#[inline]
fn half(l: Vec3, v: Vec3) -> Option<Vec3> {
    normalize([l[0] + v[0], l[1] + v[1], l[2] + v[2]])
}

#[cfg(test)]
mod tests {
    use super::*;
    use fbs_core::builtin::SplitMix64;
    use fbs_core::shade::{shade, to_rgba8, to_srgb8};

    #[test]
    fn srgb_table_is_bit_identical() {
        let t = Srgb8::new();
        let mut g = SplitMix64(3);
        for i in 0..=300_000 {
            let v = i as f64 / 300_000.0;
            assert_eq!(t.get(v), to_srgb8(v), "{v}");
            let w = g.range(-0.1, 1.1);
            assert_eq!(t.get(w), to_srgb8(w), "{w}");
        }
        for k in 0..255 {
            // Both sides of every step.
            let s = t.steps[k];
            for v in [s, s.next_down(), s.next_up()] {
                assert_eq!(t.get(v), to_srgb8(v), "{v}");
            }
        }
        for v in [
            f64::NAN,
            -0.0,
            0.0,
            1.0,
            2.0,
            -1.0,
            f64::INFINITY,
            f64::NEG_INFINITY,
        ] {
            assert_eq!(t.get(v), to_srgb8(v), "{v}");
        }
    }

    #[test]
    fn shininess_product_is_powi() {
        // black_box: LLVM folds powi of a known value with the host's pow (correctly
        // rounded), which the multiplications at run time are not.
        use std::hint::black_box;
        let mut g = SplitMix64(11);
        for _ in 0..200_000 {
            let x = black_box(g.unit());
            assert_eq!(powi_shininess(x, 1.0), black_box(x).powi(SHININESS), "{x}");
        }
        for x in [0.0, -0.0, 1.0, 1.0f64.next_down(), 1e-300, 0.5].map(black_box) {
            assert_eq!(
                powi_shininess(x, 1.0).to_bits(),
                x.powi(SHININESS).to_bits(),
                "{x}"
            );
        }
    }

    #[test]
    fn shader_is_bit_identical() {
        let mut g = SplitMix64(7);
        let light_sets: Vec<Vec<Light>> = vec![
            vec![Light::default()],
            vec![],
            (0..3)
                .map(|_| Light {
                    direction: g.direction(),
                    intensity: g.range(0.0, 1.5),
                })
                .collect(),
            // A light straight at the viewer and one straight away (degenerate half-vector).
            vec![
                Light {
                    direction: [0.0, 0.0, 1.0],
                    intensity: 0.7,
                },
                Light {
                    direction: [-0.0, 0.0, -1.0],
                    intensity: 0.7,
                },
            ],
        ];
        let dirs: Vec<Vec3> = vec![[0.0, 0.0, -1.0], g.direction(), g.direction()];
        for lights in &light_sets {
            for &dir in &dirs {
                let view = [-dir[0], -dir[1], -dir[2]];
                let fixed = Shader::new(lights, Some(view));
                let free = Shader::new(lights, None);
                for _ in 0..20_000 {
                    let n = g.direction();
                    let albedo = [g.unit(), g.unit(), g.unit()];
                    let want = to_rgba8(shade(albedo, n, view, lights));
                    assert_eq!(fixed.rgba(albedo, n, dir), want);
                    assert_eq!(free.rgba(albedo, n, dir), want);
                }
            }
        }
    }
}
