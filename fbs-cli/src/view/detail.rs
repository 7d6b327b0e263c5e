//! How finely to render while the camera moves: the reduced resolution that keeps frames
//! within a time budget, learned from the frames' own render times.
//!
//! A frame's render time grows about with its pixel count, so the time per pixel of the last
//! frames predicts the time at another divisor of the window size; the divisor chosen is the
//! smallest of [`DIVISORS`] whose predicted time fits [`MOVING_BUDGET_MS`] (half of it for the
//! full size: larger frames cost less per pixel, so that prediction is optimistic).

/// The divisors of the window's width and height tried while moving (1: full resolution).
pub const DIVISORS: &[f64] = &[1.0, 1.5, 2.0, 3.0, 4.0, 6.0, 8.0, 12.0, 16.0, 24.0, 32.0];

/// Render time budget of one frame while the camera moves, ms. It trades sharpness while
/// moving for presented frames per second: on 2 cores the window's own drawing and the upload
/// take a share too, and the budget leaves room for 30 presented frames per second (picked by
/// the viewer's script-mode measure, docs/BENCHMARKS.md "Viewer").
pub const MOVING_BUDGET_MS: f64 = 20.0;

/// The learned cost of frames.
#[derive(Clone, Copy, Debug, Default)]
pub struct Detail {
    /// Render time per pixel of the last frame, ms (0: none yet).
    ms_per_pixel: f64,
}

impl Detail {
    /// Learn from a finished frame of `pixels` pixels that took `ms`.
    pub fn learn(&mut self, pixels: u64, ms: f64) {
        if pixels > 0 && ms.is_finite() && ms > 0.0 {
            let now = ms / pixels as f64;
            // Half the last estimate: one odd frame (a cheap view, a busy machine) does not
            // swing the size from one end to the other.
            self.ms_per_pixel = if self.ms_per_pixel == 0.0 {
                now
            } else {
                0.5 * (self.ms_per_pixel + now)
            };
        }
    }

    /// Forget what was learned (a new backend or scene costs differently).
    pub fn forget(&mut self) {
        self.ms_per_pixel = 0.0;
    }

    /// The render size while moving, for a window of `full` pixels.
    pub fn moving_size(&self, full: (u32, u32)) -> (u32, u32) {
        let pixels = full.0 as f64 * full.1 as f64;
        let d = if self.ms_per_pixel == 0.0 {
            // Nothing learned yet: a quarter of each side is cheap on any backend.
            4.0
        } else {
            *DIVISORS
                .iter()
                .find(|&&d| {
                    // Larger frames cost less per pixel, so the full size, predicted from
                    // smaller ones, must fit the budget twice over.
                    let budget = if d == 1.0 { 0.5 } else { 1.0 } * MOVING_BUDGET_MS;
                    self.ms_per_pixel * pixels / (d * d) <= budget
                })
                .unwrap_or(DIVISORS.last().expect("not empty"))
        };
        scaled(full, d)
    }
}

/// A size divided by `d`, at least one pixel a side.
pub fn scaled(full: (u32, u32), d: f64) -> (u32, u32) {
    let s = |v: u32| ((v as f64 / d).round() as u32).max(1);
    (s(full.0), s(full.1))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_size_fits_the_budget() {
        let mut d = Detail::default();
        assert_eq!(d.moving_size((1024, 768)), (256, 192));
        // 120 ms for the full frame: a third of each side predicts 13 ms.
        d.learn(1024 * 768, 120.0);
        assert_eq!(d.moving_size((1024, 768)), (341, 256));
        let mut slow = Detail::default();
        slow.learn(1, 1e9);
        assert_eq!(slow.moving_size((1024, 768)), (32, 24));
        let mut fast = Detail::default();
        fast.learn(1024 * 768, 12.0);
        assert_eq!(fast.moving_size((1024, 768)), (683, 512));
        fast.learn(1024 * 768, 8.0);
        assert_eq!(fast.moving_size((1024, 768)), (1024, 768));
    }
}
