//! Writing resolved pixels straight into the frame, from the tile workers.
//!
//! Every pixel of the image belongs to exactly one job of a frame: a tile of phase 2 or rows of
//! a rejected rectangle of phase 1 (the quadtree's leaves partition the image). Each job writes
//! its own pixels — depth, normal and colour of a hit, or NaN and the background of a miss —
//! directly into the frame buffers, so there is no per-tile result buffer, no serial copy
//! into the frame and no serial background fill before the frame starts.
//!
//! **Why the raw writes are sound.** The buffers ([`FrameBufs`]) start uninitialised and are
//! written through raw pointers ([`FrameWriter`]) by the workers at once. (1) Every write is
//! in bounds: asserted at each write. (2) No two threads write one element: the jobs' pixels
//! are disjoint rectangles that partition the image (checked for every frame in every build,
//! `crate::plan::check_partition`), a job runs on one thread, and a job writes only the pixels
//! of its own rectangle (checked per write in debug builds and in the crate's tests, which
//! render every built-in, every example and random scenes and sizes: `crate::owners`).
//! (3) Every element is written before the buffers are taken as initialised: each job writes
//! each of its pixels whole (checked in the same builds at the end of the frame), and the
//! rectangles cover the image. The writer borrows the buffers for as long as it lives, so
//! they outlive every write and are read only after the last.
//!
//! The writes are what the small scenes' frames wait on: a row of a frame 1024 pixels wide is
//! 4 KiB of depth, so each row of a tile or a gap lies in other pages than the row above, and
//! the hardware prefetchers, which stop at page boundaries, do not fetch the lines ahead. So a
//! tile asks for all of its lines (depth, normals, colours: 80 lines for 16x16 pixels) before
//! its rays are solved, and a gap asks for each row's lines while it writes the row above
//! ([`Output::prefetch`], [`FrameWriter::prefetch`]).

use std::marker::PhantomData;
use std::mem::MaybeUninit;

use glam::DVec3;

use crate::hit::Hit;
#[cfg(any(debug_assertions, test))]
use crate::owners::{self, Owners, COLOR, DEPTH, NORMAL};
use crate::plan::Rect;
use crate::shade::Shader;

/// The parts of a pixel a write covers (for the checks of debug builds).
#[cfg(any(debug_assertions, test))]
const DEPTH_NORMAL: u8 = DEPTH | NORMAL;
#[cfg(any(debug_assertions, test))]
const COLOR_PART: u8 = COLOR;
#[cfg(not(any(debug_assertions, test)))]
const DEPTH_NORMAL: u8 = 0;
#[cfg(not(any(debug_assertions, test)))]
const COLOR_PART: u8 = 0;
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
    /// Every element of every buffer must have been written through a [`FrameWriter`] of
    /// these buffers (see the module notes).
    pub unsafe fn assume_init(self) -> (Vec<f32>, Vec<[f32; 3]>, Vec<[u8; 4]>) {
        (
            assume_init(self.depth),
            assume_init(self.normals),
            assume_init(self.rgba),
        )
    }
}

/// Raw views of a frame's buffers, shared by the workers of one frame (see the module notes
/// for why its writes are sound).
pub(crate) struct FrameWriter<'f> {
    depth: *mut f32,
    normals: *mut [f32; 3],
    rgba: *mut [u8; 4],
    len: usize,
    /// Image width.
    pub width: usize,
    /// Colour of a miss.
    pub background: [u8; 4],
    /// Who wrote what, checked per write.
    #[cfg(any(debug_assertions, test))]
    owners: Owners,
    /// The buffers, borrowed for as long as the writer lives.
    _bufs: PhantomData<&'f mut FrameBufs>,
}

// SAFETY: the pointers are only written through, each element by one job on one thread (see
// the module notes), and the buffers outlive the writer (it borrows them).
unsafe impl Send for FrameWriter<'_> {}
// SAFETY: as for Send: shared writers write disjoint elements.
unsafe impl Sync for FrameWriter<'_> {}

/// The job a thread runs, for the checks of debug builds (nothing in release builds).
pub(crate) struct Claim {
    #[cfg(any(debug_assertions, test))]
    _claim: owners::Claim,
}

impl<'f> FrameWriter<'f> {
    /// Views of the buffers of an image `width` pixels wide.
    pub fn new(bufs: &'f mut FrameBufs, width: u32, background: [u8; 4]) -> Self {
        let len = bufs.depth.len();
        assert!(bufs.normals.len() == len && bufs.rgba.len() == len);
        FrameWriter {
            depth: bufs.depth.as_mut_ptr() as *mut f32,
            normals: bufs.normals.as_mut_ptr() as *mut [f32; 3],
            rgba: bufs.rgba.as_mut_ptr() as *mut [u8; 4],
            len,
            width: width as usize,
            background,
            #[cfg(any(debug_assertions, test))]
            owners: Owners::new(len, width as usize),
            _bufs: PhantomData,
        }
    }

    /// The calling thread runs job `id`, whose pixels are `rect`, until the claim drops.
    #[inline]
    pub fn claim(&self, id: usize, rect: Rect) -> Claim {
        #[cfg(not(any(debug_assertions, test)))]
        let _ = (id, rect);
        Claim {
            #[cfg(any(debug_assertions, test))]
            _claim: owners::claim(id as u32, rect),
        }
    }

    /// Record a write of `parts` of pixels `i..i + n` (debug builds: the ownership check).
    #[inline(always)]
    fn check(&self, i: usize, n: usize, parts: u8) {
        #[cfg(any(debug_assertions, test))]
        self.owners.write(i, n, parts);
        #[cfg(not(any(debug_assertions, test)))]
        let _ = (i, n, parts);
    }

    /// Panics unless every pixel was written whole (debug builds; nothing in release builds).
    pub fn check_complete(&self) {
        #[cfg(any(debug_assertions, test))]
        self.owners.complete();
    }

    /// Write a hit at pixel `i`.
    #[inline]
    pub fn hit(&self, i: usize, depth: f32, normal: [f32; 3], rgba: [u8; 4]) {
        assert!(i < self.len);
        self.check(i, 1, DEPTH_NORMAL | COLOR_PART);
        // SAFETY: in bounds (asserted); pixel i is the calling job's only (module notes).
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
        self.check(i, 1, DEPTH_NORMAL);
        // SAFETY: in bounds (asserted); pixel i is the calling job's only (module notes).
        unsafe {
            self.depth.add(i).write(depth);
            self.normals.add(i).write(normal);
        }
    }

    /// Write the colour of pixel `i`.
    #[inline]
    pub fn color(&self, i: usize, rgba: [u8; 4]) {
        assert!(i < self.len);
        self.check(i, 1, COLOR_PART);
        // SAFETY: in bounds (asserted); pixel i is the calling job's only (module notes).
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
            // SAFETY: the pixels i..i + n are in bounds (checked above), so the pointers too.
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
        self.check(i, n, DEPTH_NORMAL | COLOR_PART);
        // SAFETY: in bounds (asserted); the pixels are the calling job's only (module notes).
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
    pub out: FrameWriter<'a>,
    /// The shading constants.
    pub shader: Shader,
}

impl Output<'_> {
    /// Frame index of a pixel.
    #[inline]
    pub fn index(&self, row: u32, col: u32) -> usize {
        row as usize * self.out.width + col as usize
    }

    /// Shade and write a hit at pixel (row, col).
    #[inline]
    pub fn hit(&self, row: u32, col: u32, ray_dir: DVec3, h: &Hit) {
        let c = self.shader.hit(h, ray_dir);
        let n = [h.normal[0] as f32, h.normal[1] as f32, h.normal[2] as f32];
        self.out.hit(self.index(row, col), h.t as f32, n, c);
    }

    /// Prefetch the output lines of a rectangle of pixels (a tile, before its rays are
    /// solved: the lines arrive while it computes).
    pub fn prefetch(&self, r: &Rect) {
        let n = (r.c1 - r.c0 + 1) as usize;
        for row in r.r0..=r.r1 {
            self.out.prefetch(self.index(row, r.c0), n);
        }
    }

    /// Write misses over a rectangle of pixels, each row's lines asked for while the row
    /// above is written.
    pub fn misses(&self, r: &Rect) {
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
