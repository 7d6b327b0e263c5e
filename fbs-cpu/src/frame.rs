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
//! ([`Output::prefetch`], [`FrameWriter::prefetch`]); that took about 40–45 % off the frames of
//! `paper-0`, `paper-16` and the sphere (docs/BENCHMARKS.md).
//!
//! Shading is [`fbs_core::shade::shade`] followed by [`fbs_core::shade::to_rgba8`], bit for
//! bit, with the half-vectors of the lights computed once per frame when the view direction
//! is the same for every pixel (the orthographic camera); `tests::shader_is_bit_identical`
//! checks that against the shared function.

use std::mem::MaybeUninit;

use fbs_core::Vec3;

use crate::hit::Hit;
use crate::shade::Shader;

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
    /// Every pixel must have been written through a [`FrameWriter`] of these buffers.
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
pub(crate) struct FrameWriter {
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
unsafe impl Send for FrameWriter {}
unsafe impl Sync for FrameWriter {}

impl FrameWriter {
    /// Views of the buffers of an image `width` pixels wide.
    pub fn new(bufs: &mut FrameBufs, width: u32, background: [u8; 4]) -> Self {
        let len = bufs.depth.len();
        assert!(bufs.normals.len() == len && bufs.rgba.len() == len);
        FrameWriter {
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

/// Where a tile's resolved pixels go: the frame, shaded.
pub(crate) struct Output<'a> {
    /// The frame buffers.
    pub out: FrameWriter,
    /// The shading constants.
    pub shader: Shader,
    /// The scene (object colours).
    pub scene: &'a fbs_core::FlatScene,
}

impl Output<'_> {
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
    pub fn prefetch(&self, r: &crate::plan::Rect) {
        let n = (r.c1 - r.c0 + 1) as usize;
        for row in r.r0..=r.r1 {
            self.out.prefetch(self.index(row, r.c0), n);
        }
    }

    /// Write misses over a rectangle of pixels, each row's lines asked for while the row
    /// above is written.
    pub fn misses(&self, r: &crate::plan::Rect) {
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
