//! The one interface every backend implements.

use std::sync::Arc;

use crate::flat::FlatScene;
use crate::model::{Camera, DEFAULT_EPSILON};

/// What to render: image size, camera and depth precision. The geometry comes separately as
/// a [`FlatScene`], so a backend can keep its device state across frames and views.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct View {
    /// Image width in pixels (>= 1).
    pub width: u32,
    /// Image height in pixels (>= 1).
    pub height: u32,
    /// The camera.
    pub camera: Camera,
    /// Depth precision in scene units (> 0).
    pub epsilon: f64,
}

impl View {
    /// A view with the default (orthographic) camera and precision.
    pub fn new(width: u32, height: u32) -> Self {
        View {
            width,
            height,
            camera: Camera::default(),
            epsilon: DEFAULT_EPSILON,
        }
    }

    /// Number of pixels.
    pub fn pixels(&self) -> usize {
        self.width as usize * self.height as usize
    }
}

/// Counters and timings of one frame.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct FrameStats {
    /// Wall time of the frame in milliseconds (ray casting and shading, without scene loading).
    pub frame_ms: f64,
    /// GPU time in milliseconds, where the backend measures it (timestamp queries).
    pub gpu_ms: Option<f64>,
    /// GPU time of each pass in milliseconds, in the order of
    /// [`gpu::ENTRY_POINTS`](crate::gpu::ENTRY_POINTS) (the cull pass, then the pixel pass),
    /// where the backend measures it.
    pub gpu_pass_ms: Option<[f64; 2]>,
    /// Number of cells (3D cells and ray segments) whose enclosure was computed.
    pub cell_tests: u64,
    /// Number of terms (base quadrics and perturbations) evaluated in those enclosures.
    pub terms_evaluated: u64,
    /// Pixels whose ray hit a surface.
    pub hit_pixels: u64,
}

/// A rendered frame. Pixels are row-major, row 0 at the top.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct Frame {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Depth (ray parameter t of the first hit), NaN on misses. Empty when the backend was
    /// told that only the image is wanted ([`RayCaster::set_geometry`]) and honours it.
    pub depth: Vec<f32>,
    /// Unit outward normals, NaN on misses. Empty exactly when `depth` is.
    pub normals: Vec<[f32; 3]>,
    /// Shaded colour, sRGB RGBA8 (the background on misses).
    pub rgba: Vec<[u8; 4]>,
    /// Counters and timings.
    pub stats: FrameStats,
}

impl Frame {
    /// A frame of misses: NaN depth and normals, the background colour everywhere.
    pub fn empty(width: u32, height: u32, background: [u8; 4]) -> Self {
        let n = width as usize * height as usize;
        Frame {
            width,
            height,
            depth: vec![f32::NAN; n],
            normals: vec![[f32::NAN; 3]; n],
            rgba: vec![background; n],
            stats: FrameStats::default(),
        }
    }

    /// Count hit pixels (non-NaN depth).
    pub fn count_hits(&self) -> u64 {
        self.depth.iter().filter(|d| !d.is_nan()).count() as u64
    }

    /// A 64-bit FNV-1a hash of the RGBA image, to compare frames across backends and runs.
    pub fn image_hash(&self) -> u64 {
        let mut h: u64 = 0xcbf2_9ce4_8422_2325;
        for p in &self.rgba {
            for b in p {
                h ^= *b as u64;
                h = h.wrapping_mul(0x0000_0100_0000_01b3);
            }
        }
        h
    }
}

/// Why a backend could not render.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum RenderError {
    /// The backend cannot run on this machine (no adapter, no loader, missing feature).
    #[error("backend `{backend}` cannot run here: {reason}")]
    Unavailable {
        /// The backend's name.
        backend: String,
        /// Why.
        reason: String,
    },
    /// The view is invalid (zero size, degenerate camera, bad bounds).
    #[error(transparent)]
    View(#[from] crate::camera::ViewError),
    /// The scene or view exceeds a limit of the backend (buffer sizes, counts).
    #[error("limit exceeded: {0}")]
    Limit(String),
    /// The device was lost or timed out during the frame.
    #[error("device lost: {0}")]
    DeviceLost(String),
    /// Any other backend failure.
    #[error("{0}")]
    Backend(String),
}

/// A ray-casting backend: created once, renders many frames.
///
/// Implementations must give, for every pixel, the first hit of its ray inside the bounds
/// (depth to within the view's epsilon), the unit outward normal there, and the shaded colour
/// of [`crate::shade`]; the conformance suite in `fbs-tests` checks all three against an exact
/// reference.
pub trait RayCaster {
    /// Short backend name (`cpu`, `wgpu`, `vulkan`, ...).
    fn name(&self) -> &str;

    /// The device it runs on, in words (CPU model and thread count, adapter and driver).
    fn device(&self) -> String;

    /// Render one frame of `scene` for `view`.
    fn render(&mut self, scene: &FlatScene, view: &View) -> Result<Frame, RenderError>;

    /// Render one frame into `frame`, reusing its buffers: the same frame as
    /// [`render`](RayCaster::render) gives (pixels, counters), written over whatever `frame`
    /// held, of any size. A caller that renders many frames — an animation,
    /// `fbs render --repeat`, a benchmark — keeps one [`Frame`] and so does not take fresh
    /// memory from the system for every frame (a 1024x1024 frame is 20 MB, which the allocator
    /// may hand back and map again between frames: page faults that cost about as much as
    /// ray casting a small scene). On an error `frame` holds a valid frame of unspecified
    /// content.
    ///
    /// The default moves a [`render`](RayCaster::render)ed frame in; a backend overrides it
    /// where it can write into the buffers it is given.
    fn render_into(
        &mut self,
        scene: &FlatScene,
        view: &View,
        frame: &mut Frame,
    ) -> Result<(), RenderError> {
        *frame = self.render(scene, view)?;
        Ok(())
    }

    /// Render a sequence of frames: `next(i)` gives frame `i`'s scene and view (None: no more
    /// frames), `done(i, frame)` takes each frame in order (false: stop after it); returns how
    /// many frames `done` took. Each frame is the one [`render_into`](RayCaster::render_into)
    /// gives; `done` may take the frame away (`std::mem::take`), the next one is then written
    /// into fresh buffers.
    ///
    /// The default renders each frame with `render_into` before asking for the next. A GPU
    /// backend pipelines: it submits the next frames (asking `next` for them) before it waits
    /// for the first and reads it back, so that the device works while the host prepares,
    /// reads back and hands over frames. On an error no further frame is asked for or handed
    /// over.
    fn render_frames(
        &mut self,
        next: &mut dyn FnMut(usize) -> Option<(Arc<FlatScene>, View)>,
        done: &mut dyn FnMut(usize, &mut Frame) -> bool,
    ) -> Result<usize, RenderError> {
        let mut frame = Frame::default();
        let mut i = 0;
        while let Some((scene, view)) = next(i) {
            self.render_into(&scene, &view, &mut frame)?;
            let go_on = done(i, &mut frame);
            i += 1;
            if !go_on {
                break;
            }
        }
        Ok(i)
    }

    /// Whether later frames need depth and normals (`true`, the default) or only the image and
    /// the counters. A backend that saves work without them (the GPU backends then read back
    /// 4 bytes a pixel instead of 20) leaves [`Frame::depth`] and [`Frame::normals`] empty;
    /// the default ignores it and always fills them.
    fn set_geometry(&mut self, wanted: bool) {
        let _ = wanted;
    }
}

/// A new frame from [`RayCaster::render_into`]: the `render` of a backend that overrides
/// `render_into` (`fn render(..) { fbs_core::render_new(self, scene, view) }`).
pub fn render_new<R: RayCaster + ?Sized>(
    caster: &mut R,
    scene: &FlatScene,
    view: &View,
) -> Result<Frame, RenderError> {
    let mut frame = Frame::default();
    caster.render_into(scene, view, &mut frame)?;
    Ok(frame)
}

impl<T: RayCaster + ?Sized> RayCaster for Box<T> {
    fn name(&self) -> &str {
        (**self).name()
    }
    fn device(&self) -> String {
        (**self).device()
    }
    fn render(&mut self, scene: &FlatScene, view: &View) -> Result<Frame, RenderError> {
        (**self).render(scene, view)
    }
    fn render_into(
        &mut self,
        scene: &FlatScene,
        view: &View,
        frame: &mut Frame,
    ) -> Result<(), RenderError> {
        (**self).render_into(scene, view, frame)
    }
    fn render_frames(
        &mut self,
        next: &mut dyn FnMut(usize) -> Option<(Arc<FlatScene>, View)>,
        done: &mut dyn FnMut(usize, &mut Frame) -> bool,
    ) -> Result<usize, RenderError> {
        (**self).render_frames(next, done)
    }
    fn set_geometry(&mut self, wanted: bool) {
        (**self).set_geometry(wanted)
    }
}
