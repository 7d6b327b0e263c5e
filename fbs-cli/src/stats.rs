//! The `--stats FILE.json` files of `fbs render` and `fbs animate`: one JSON object each, its
//! keys the field names below (SPEC.md section 5 names the ones every file has). Numbers that
//! are not finite (a median of no frames) are written as `null`.

use std::path::Path;

use serde::Serialize;

use crate::CliError;

/// What `fbs render --stats` writes.
#[derive(Debug, Serialize)]
pub struct RenderStats<'a> {
    /// The scene's name.
    pub scene: &'a str,
    /// `RayCaster::name()`.
    pub backend: &'a str,
    /// The CPU method (`taylor`, ...).
    pub method: &'a str,
    /// `RayCaster::device()`.
    pub device: &'a str,
    /// Image width.
    pub width: u32,
    /// Image height.
    pub height: u32,
    /// CPU worker threads (0 for the GPU backends).
    pub threads: usize,
    /// Depth precision in scene units.
    pub epsilon: f64,
    /// Perturbations in the scene.
    pub perturbations: usize,
    /// Median frame time, ms.
    pub frame_ms: f64,
    /// Every frame's time, ms, in order.
    pub frame_ms_all: &'a [f64],
    /// Median GPU time, ms (`null` where the backend does not measure it).
    pub gpu_ms: Option<f64>,
    /// Every frame's GPU time, ms (empty where not measured).
    pub gpu_ms_all: &'a [f64],
    /// Median GPU time of each pass, ms, keyed by the pass's entry point (`cull`, `raycast`);
    /// `null` where the backend does not measure it.
    pub gpu_pass_ms: Option<std::collections::BTreeMap<&'static str, f64>>,
    /// Pixels whose ray hit a surface (last frame).
    pub hit_pixels: u64,
    /// Cells whose enclosure was computed (last frame).
    pub cell_tests: u64,
    /// Terms evaluated in those enclosures (last frame).
    pub terms_evaluated: u64,
    /// `cell_tests` per pixel.
    pub cell_tests_per_pixel: f64,
    /// `terms_evaluated` per pixel.
    pub terms_per_pixel: f64,
    /// `Frame::image_hash()` as 16 hex digits.
    pub image_hash: String,
}

/// What `fbs animate --stats` writes.
#[derive(Debug, Serialize)]
pub struct AnimateStats<'a> {
    /// The scene's name.
    pub scene: &'a str,
    /// `RayCaster::name()`.
    pub backend: &'a str,
    /// `RayCaster::device()`.
    pub device: &'a str,
    /// Image width.
    pub width: u32,
    /// Image height.
    pub height: u32,
    /// CPU worker threads (0 for the GPU backends).
    pub threads: usize,
    /// Frames rendered.
    pub frames: usize,
    /// Start time of the animation.
    pub from: f64,
    /// End time (exclusive).
    pub to: f64,
    /// `--fps`, the playback rate.
    pub fps_playback: f64,
    /// Median render time of a frame, ms.
    pub frame_ms: f64,
    /// Every frame's render time, ms.
    pub frame_ms_all: &'a [f64],
    /// Every frame's time to build and lower its scene, ms.
    pub scene_ms_all: &'a [f64],
    /// Frames per second of rendering alone.
    pub fps_render: f64,
    /// Frames per second of the whole run (scenes, rendering, encoding).
    pub fps_wall: f64,
    /// Wall time of the whole run, s.
    pub wall_s: f64,
    /// Hit pixels over all frames.
    pub hit_pixels: u64,
    /// Cell tests over all frames.
    pub cell_tests: u64,
}

/// Write `stats` as pretty JSON with a final newline, atomically.
pub fn write(path: &Path, stats: &impl Serialize) -> Result<(), CliError> {
    let text = serde_json::to_string_pretty(stats).map_err(CliError::failure)? + "\n";
    fbs_core::output::write_atomic(path, text.as_bytes()).map_err(CliError::failure)
}
