//! The check that a frame's jobs write disjoint pixels and every pixel whole (debug builds and
//! the crate's tests).
//!
//! The frame's buffers start uninitialised and are written through raw pointers from many
//! threads ([`crate::frame::FrameWriter`]). That is sound when each job writes only the pixels
//! of its own rectangle, the rectangles are disjoint, and every pixel's depth, normal and
//! colour are written before the buffers are taken as initialised. The partition of the image
//! into the jobs' rectangles is checked for every frame in every build
//! ([`crate::plan::check_partition`]); what the jobs write is checked here, per write: the
//! writing thread's current job ([`claim`]) must own the pixel, no other job may have written
//! it, and at the end every part of every pixel must have been written ([`Owners::complete`]).

use std::cell::Cell;
use std::sync::atomic::{AtomicU32, AtomicU8, Ordering};

use crate::plan::Rect;

/// The parts of a pixel: depth, normal, colour.
pub(crate) const DEPTH: u8 = 1;
/// See [`DEPTH`].
pub(crate) const NORMAL: u8 = 2;
/// See [`DEPTH`].
pub(crate) const COLOR: u8 = 4;
const ALL: u8 = DEPTH | NORMAL | COLOR;

thread_local! {
    /// The job this thread runs (its number and rectangle).
    static JOB: Cell<Option<(u32, Rect)>> = const { Cell::new(None) };
}

/// The running job of this thread while alive ([`claim`]).
pub(crate) struct Claim(());

impl Drop for Claim {
    fn drop(&mut self) {
        JOB.with(|j| j.set(None));
    }
}

/// This thread runs job `id`, which owns the pixels of `rect`, until the returned guard drops.
pub(crate) fn claim(id: u32, rect: Rect) -> Claim {
    JOB.with(|j| {
        assert!(j.get().is_none(), "job {id} claimed inside another job");
        j.set(Some((id, rect)));
    });
    Claim(())
}

/// Per pixel: the job that wrote it (its number plus one; 0 for none) and the parts written.
pub(crate) struct Owners {
    width: usize,
    job: Vec<AtomicU32>,
    parts: Vec<AtomicU8>,
}

impl Owners {
    /// Nothing written yet in a frame of `len` pixels, `width` a row.
    pub(crate) fn new(len: usize, width: usize) -> Self {
        Owners {
            width,
            job: (0..len).map(|_| AtomicU32::new(0)).collect(),
            parts: (0..len).map(|_| AtomicU8::new(0)).collect(),
        }
    }

    /// Record a write of `parts` of pixels `i..i + n` by this thread's job; panics when no
    /// job runs, the job does not own a pixel, or another job wrote it.
    pub(crate) fn write(&self, i: usize, n: usize, parts: u8) {
        let Some((id, r)) = JOB.with(|j| j.get()) else {
            panic!("pixel {i} written outside any job");
        };
        for k in i..i + n {
            let (row, col) = ((k / self.width) as u32, (k % self.width) as u32);
            assert!(
                (r.r0..=r.r1).contains(&row) && (r.c0..=r.c1).contains(&col),
                "job {id} ({r:?}) wrote pixel ({row}, {col}) outside its rectangle"
            );
            if let Err(other) =
                self.job[k].compare_exchange(0, id + 1, Ordering::Relaxed, Ordering::Relaxed)
            {
                assert!(
                    other == id + 1,
                    "pixel ({row}, {col}) written by jobs {} and {id}",
                    other - 1
                );
            }
            self.parts[k].fetch_or(parts, Ordering::Relaxed);
        }
    }

    /// Panics unless every part of every pixel was written.
    pub(crate) fn complete(&self) {
        for (k, p) in self.parts.iter().enumerate() {
            let p = p.load(Ordering::Relaxed);
            assert!(
                p == ALL,
                "pixel ({}, {}) not written whole (parts {p:#b})",
                k / self.width,
                k % self.width
            );
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rect(c0: u32, c1: u32, r0: u32, r1: u32) -> Rect {
        Rect { c0, c1, r0, r1 }
    }

    #[test]
    fn a_job_writes_its_own_pixels_whole() {
        let o = Owners::new(12, 4);
        {
            let _c = claim(0, rect(0, 1, 0, 2));
            for row in 0..3 {
                o.write(row * 4, 2, ALL);
            }
        }
        let _c = claim(1, rect(2, 3, 0, 2));
        for row in 0..3 {
            o.write(row * 4 + 2, 2, DEPTH | NORMAL);
            o.write(row * 4 + 2, 1, COLOR);
            o.write(row * 4 + 3, 1, COLOR);
        }
        o.complete();
    }

    #[test]
    #[should_panic(expected = "written by jobs 0 and 1")]
    fn two_jobs_on_one_pixel_panic() {
        let o = Owners::new(4, 2);
        {
            let _c = claim(0, rect(0, 1, 0, 1));
            o.write(3, 1, ALL);
        }
        let _c = claim(1, rect(1, 1, 1, 1));
        o.write(3, 1, COLOR);
    }

    #[test]
    #[should_panic(expected = "outside its rectangle")]
    fn a_write_outside_the_job_panics() {
        let o = Owners::new(4, 2);
        let _c = claim(0, rect(0, 0, 0, 1));
        o.write(1, 1, ALL);
    }

    #[test]
    #[should_panic(expected = "outside any job")]
    fn a_write_without_a_job_panics() {
        Owners::new(4, 2).write(0, 1, ALL);
    }

    #[test]
    #[should_panic(expected = "not written whole")]
    fn a_pixel_left_out_panics() {
        let o = Owners::new(4, 2);
        let _c = claim(0, rect(0, 1, 0, 1));
        o.write(0, 4, DEPTH | NORMAL);
        o.write(0, 3, COLOR);
        o.complete();
    }
}
