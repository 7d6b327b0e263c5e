//! # fbs-wgpu: the fbs ray caster as wgpu compute dispatches
//!
//! Internals, in the manner of wgpu-hal: [`WgpuCaster`] (here) owns a device (`device.rs`:
//! instance, adapter choice, device with the adapter's limits, wgpu's errors caught into a
//! sink instead of its default panic), the pipelines (`pipeline.rs`: the kernel of
//! [`fbs_core::gpu`] specialised for each frame's [`fbs_core::gpu::KernelKey`], compiled the
//! first time a frame of that key comes and kept, one pipeline per dispatched entry point,
//! all sharing one bind group layout) and per-frame state (`frame.rs`: buffers that only grow
//! (the coarse tile lists sized from recent frames), scene re-uploaded only
//! when the [`FlatScene`] changes, two compute passes: the cull pass's dispatch (one
//! workgroup per 64 × 64 coarse tile, writing each tile's perturbation list to a GPU-only
//! buffer; an empty pass for a scene without perturbations) then the pixel pass's (one
//! workgroup per 8 × 8 tile, reading its coarse tile's list, or solving every ray in closed
//! form where the scene has no perturbations; where the scene has perturbations and at most
//! [`fbs_core::gpu::CLOSED_OBJECTS`] objects, the cull pass also runs the split pass, and the
//! pixel pass is two indirect dispatches, `dispatch_workgroups_indirect`, the closed-form
//! pass over the coarse tiles that no perturbation reaches and the general pass over the
//! others, from arguments the split pass wrote and a copy moved to an indirect buffer between
//! the passes), with wgpu's barrier between the two;
//! timestamp queries per pass; read back of the
//! image, the workgroups' counters and, where wanted, depth and normals, or the image copied
//! into a caller's texture and only the counters read back:
//! [`WgpuCaster::render_to_texture`]). `conv.rs` gives wgpu's limits as the plan's. The
//! kernel itself, its algorithm, its buffer layouts and the frame's plan (bindings, sizes,
//! dispatches, limits, scene uploads, flags: `fbs_core::gpu::plan`) live in
//! [`fbs_core::gpu`], shared unchanged by every GPU backend.
//!
//! ## Use
//!
//! ```no_run
//! use fbs_core::{builtin, FlatScene, RayCaster, View};
//! let mut caster = fbs_wgpu::WgpuCaster::new()?;
//! let scene = FlatScene::lower(&builtin::paper(64))?;
//! let frame = caster.render(&scene, &View::new(512, 512))?;
//! println!("{} hits in {:.1} ms", frame.stats.hit_pixels, frame.stats.frame_ms);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! ## On a device opened elsewhere
//!
//! [`WgpuCaster::on_device`] takes a `wgpu::Device` and `Queue` (a window's, say) and
//! [`WgpuCaster::render_to_texture`] leaves the frame's RGBA8 image in a texture of that
//! device, for the caller to draw: `fbs view` does this.
//!
//! ## Choosing the adapter
//!
//! By default the most capable adapter wins (discrete, integrated, virtual, other, then a CPU
//! implementation such as Mesa's lavapipe). `FBS_WGPU_ADAPTER=<text>` picks the first adapter
//! whose name contains `<text>` (ignoring case), e.g. `FBS_WGPU_ADAPTER=llvmpipe` for
//! lavapipe; no match is an error that lists the adapters there are. wgpu's own variables
//! apply as usual (`WGPU_BACKEND=vulkan`, ...). [`describe`] tells which adapter would be used.
//! On machines with Mesa, `NODEVICE_SELECT=1` silences the device-select layer's warning.
//!
//! Built with the `vulkan`, `metal` and `dx12` backends of wgpu (whichever the platform has)
//! and WGSL; no GL.
//!
//! ## Accuracy
//!
//! The kernel computes in f32 (the scene is converted from f64 when packed, each quadric
//! re-expanded about its centre so that small perturbations keep their precision). Against
//! the f64 CPU backend, depths differ by a few f32 steps and hit masks only on grazing
//! silhouette pixels (docs/ACCURACY.md has the current figures).
//! `cargo test --release -p fbs-wgpu --test against_cpu -- --nocapture` prints the
//! differences for several scenes; the conformance suite
//! (`tests/conformance.rs`, tolerance 1e-4 for f32 backends) passes every case.
//!
//! ## Limits
//!
//! At most [`fbs_core::gpu::MAX_LIGHTS`] lights and a set-operation stack depth of
//! [`fbs_core::gpu::MAX_PROGRAM_STACK`]; the scene and the outputs (the image, 4 bytes a pixel,
//! and depth and normals, 16 bytes a pixel) must each fit the adapter's
//! `max_storage_buffer_binding_size`, and so must the coarse tile lists (up to
//! 16 KiB per 64 × 64 pixels, fewer with fewer perturbations). Beyond any of these, rendering fails with
//! [`RenderError::Limit`] before anything is dispatched. A lost device or a frame that takes
//! longer than 10 minutes gives [`RenderError::DeviceLost`].
//!
//! Mesa's llvmpipe (lavapipe, Mesa 22) silently ends every loop of an invocation group early
//! once the group has run 65535 loop iterations in all. A sum over terms costs one loop
//! iteration per four terms, and a last loop that must run twice sees exactly whether the cap
//! was reached ([`fbs_core::gpu::FLAG_LOOP_CAP`]); such a frame is a [`RenderError::Limit`]
//! rather than a wrong image. A thousand perturbations overlapping on one spot still need more
//! than that (`tests/many_on_one_spot.rs` checks that such frames are right or refused);
//! hardware drivers have no such limit.
#![warn(missing_docs)]

mod conv;
mod device;
mod frame;
mod pipeline;

use std::sync::Arc;

use fbs_core::gpu::plan::CoarseSizing;
use fbs_core::{FlatScene, Frame, FrameStats, RayCaster, RenderError, View};

pub use device::ADAPTER_ENV;

/// Why the wgpu backend cannot start.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum WgpuError {
    /// No adapter at all.
    #[error("no GPU adapter: {0}")]
    NoAdapter(String),
    /// `FBS_WGPU_ADAPTER` matches no adapter.
    #[error("no adapter's name contains {wanted:?} (FBS_WGPU_ADAPTER); available: {available}")]
    AdapterNotFound {
        /// The requested substring.
        wanted: String,
        /// The adapters there are.
        available: String,
    },
    /// The adapter refused the device.
    #[error("could not open the device: {0}")]
    RequestDevice(String),
    /// The kernel did not compile or the pipeline could not be made.
    #[error("the compute pipeline could not be created: {0}")]
    Pipeline(String),
}

impl From<WgpuError> for RenderError {
    fn from(e: WgpuError) -> Self {
        match e {
            WgpuError::Pipeline(m) => RenderError::Backend(format!("wgpu pipeline: {m}")),
            e => RenderError::Unavailable {
                backend: "wgpu".into(),
                reason: e.to_string(),
            },
        }
    }
}

/// The ray caster on a wgpu device. Device, pipeline and buffers are made once and reused
/// across frames.
pub struct WgpuCaster {
    gpu: device::Gpu,
    pipeline: pipeline::Pipeline,
    frame: frame::FrameState,
    description: String,
    /// Frames in flight in [`RayCaster::render_frames`].
    ring: usize,
}

impl WgpuCaster {
    /// Open the adapter (see the crate docs for `FBS_WGPU_ADAPTER`), the device and the
    /// pipeline.
    pub fn new() -> Result<Self, WgpuError> {
        Self::with_gpu(device::Gpu::open()?)
    }

    /// The ray caster on a device opened elsewhere (a window's, so that frames can stay on
    /// it: [`WgpuCaster::render_to_texture`]), with the limits and features it was opened with;
    /// `info` is its adapter's. wgpu errors on the device outside an error scope fail the next
    /// frame from then on, instead of wgpu's default panic.
    pub fn on_device(
        device: wgpu::Device,
        queue: wgpu::Queue,
        info: wgpu::AdapterInfo,
    ) -> Result<Self, WgpuError> {
        let gpu = device::Gpu::on_device(device, queue, info);
        Self::with_gpu(gpu)
    }

    fn with_gpu(gpu: device::Gpu) -> Result<Self, WgpuError> {
        let pipeline = pipeline::Pipeline::new(&gpu);
        let mut description = device::describe_info(&gpu.info);
        if !gpu.timestamps {
            description.push_str(", no timestamp queries");
        }
        Ok(WgpuCaster {
            gpu,
            pipeline,
            frame: frame::FrameState::default(),
            description,
            ring: fbs_core::gpu::plan::RING,
        })
    }

    /// Render a frame whose image stays on the device: the passes of
    /// [`RayCaster::render`], then the image copied into `target` (a texture of this
    /// caster's device, the view's size, `Rgba8Unorm`, usage `COPY_DST`), the same sRGB bytes
    /// that `render` gives as `Frame::rgba`. Only the frame's counters are read back, in the
    /// same frame (the call waits for the GPU); no depth and normals. Returns the counters and
    /// timings.
    pub fn render_to_texture(
        &mut self,
        scene: &FlatScene,
        view: &View,
        target: &wgpu::Texture,
    ) -> Result<FrameStats, RenderError> {
        let mut out = Frame::default();
        self.frame.render(
            &self.gpu,
            &self.pipeline,
            scene,
            view,
            &mut out,
            Some(target),
        )?;
        Ok(out.stats)
    }

    /// The device this caster renders on (for textures given to
    /// [`WgpuCaster::render_to_texture`]).
    pub fn wgpu_device(&self) -> &wgpu::Device {
        &self.gpu.device
    }

    /// Whether GPU times (`FrameStats::gpu_ms`) are measured with timestamp queries.
    pub fn has_timestamps(&self) -> bool {
        self.gpu.timestamps
    }

    /// Whether some tile of the last frame had more active perturbations than its workgroup
    /// list holds ([`fbs_core::gpu::TILE_LIST_MAX`]) and fell back to all of them (exact, but
    /// slower).
    pub fn last_frame_overflowed(&self) -> bool {
        self.frame.host.tile_overflowed()
    }

    /// Whether some coarse tile of the last frame had more perturbations passing its cull than
    /// its list holds, so that its tiles scanned every perturbation (exact, but slower).
    pub fn last_frame_coarse_overflowed(&self) -> bool {
        self.frame.host.coarse_overflowed()
    }

    /// Limit the list capacity of the coarse tiles to `max` entries (None: the default,
    /// [`fbs_core::gpu::COARSE_LIST_MAX`]). A capacity below a list's length makes its coarse
    /// tile overflow and fall back to every perturbation, and that frame is not rendered
    /// again: the images stay exact (the tests use it to exercise that path; 0 makes every
    /// tile scan everything, as a single pass would).
    pub fn set_coarse_capacity(&mut self, max: Option<u32>) {
        self.frame.host.coarse.limit = max;
    }

    /// The sizing of the coarse tiles' lists: the last frame's capacity, longest list and
    /// buffer bytes ([`CoarseSizing::last`]), and how many frames were rendered again because
    /// a list overflowed ([`CoarseSizing::regrows`]).
    pub fn coarse_sizing(&self) -> &CoarseSizing {
        &self.frame.host.coarse
    }

    /// Forget the lengths of the coarse lists of earlier frames and size the next frames'
    /// from `floor` entries up ([`CoarseSizing::reset`]; the default floor is
    /// [`fbs_core::gpu::plan::COARSE_START`]). A tiny floor makes the next frame overflow and
    /// be rendered again with the capacity it needs (the tests use it).
    pub fn reset_coarse_sizing(&mut self, floor: u32) {
        self.frame.host.coarse.reset(floor);
    }

    /// Keep at most `frames` frames in flight in [`RayCaster::render_frames`] (1 to
    /// [`fbs_core::gpu::plan::RING`], the default; 1 renders each frame before submitting the
    /// next, for comparisons).
    pub fn set_frames_in_flight(&mut self, frames: usize) {
        self.ring = frames.clamp(1, fbs_core::gpu::plan::RING);
    }

    /// How many times this caster wrote a scene to its scene buffers: once for a scene, again
    /// only when a frame's scene differs from the one they hold (changed in place or not).
    pub fn scene_uploads(&self) -> u64 {
        self.frame.host.scene_uploads()
    }
}

impl RayCaster for WgpuCaster {
    fn name(&self) -> &str {
        "wgpu"
    }

    fn device(&self) -> String {
        self.description.clone()
    }

    fn render(&mut self, scene: &FlatScene, view: &View) -> Result<Frame, RenderError> {
        fbs_core::render_new(self, scene, view)
    }

    /// Decodes the read-back pixels into `frame`'s own allocations.
    fn render_into(
        &mut self,
        scene: &FlatScene,
        view: &View,
        frame: &mut Frame,
    ) -> Result<(), RenderError> {
        self.frame
            .render(&self.gpu, &self.pipeline, scene, view, frame, None)
    }

    /// Up to [`fbs_core::gpu::plan::RING`] frames in flight, each with its own read-back
    /// buffer: the next frames are submitted before a frame is waited for and mapped.
    fn render_frames(
        &mut self,
        next: &mut dyn FnMut(usize) -> Option<(Arc<FlatScene>, View)>,
        done: &mut dyn FnMut(usize, &mut Frame) -> bool,
    ) -> Result<usize, RenderError> {
        let mut frames = frame::Frames {
            state: &mut self.frame,
            gpu: &self.gpu,
            pipe: &self.pipeline,
            target: None,
        };
        fbs_core::gpu::plan::render_frames(&mut frames, self.ring, next, done)
    }

    /// Without depth and normals a frame reads back 4 bytes a pixel (the image) and the
    /// workgroups' counters, and leaves `Frame::depth` and `Frame::normals` empty.
    fn set_geometry(&mut self, wanted: bool) {
        self.frame.host.geometry = wanted;
    }
}

/// The adapter [`WgpuCaster::new`] would use: name, backend, device type and driver (for
/// `fbs backends`). Opens no device.
pub fn describe() -> Result<String, WgpuError> {
    device::describe()
}
