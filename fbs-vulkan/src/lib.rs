//! # fbs-vulkan: the fbs ray caster on raw Vulkan, running the shared WGSL kernel
//!
//! Internals, mirroring `fbs-wgpu`: [`VulkanCaster`] (here) owns a device (`device.rs`: the
//! loader opened at run time, instance, validation layer and debug messenger, physical-device
//! choice, one compute queue, limits), the pipelines (`pipeline.rs`: the kernel of
//! [`fbs_core::gpu`] specialised for each frame's [`fbs_core::gpu::KernelKey`], turned into
//! one SPIR-V module with every entry point by naga the first time a frame of that key comes,
//! its interface read from naga's module and checked, a pipeline per dispatched entry point
//! kept per key; one descriptor set layout, pipeline cache and descriptor set) and per-frame
//! state (`frame.rs`: buffers that only grow (the coarse tile lists sized from recent frames), staging where the host cannot map device memory, a
//! GPU-only buffer for the coarse tile lists, one command buffer recording the cull pass's
//! dispatch (none for a scene without perturbations), a compute → compute barrier and the
//! pixel pass's dispatch (the closed-form pixel pass for a scene without perturbations; where
//! the scene has perturbations and at most [`fbs_core::gpu::CLOSED_OBJECTS`] objects, the
//! split pass after the cull pass and two `vkCmdDispatchIndirect`s, the closed-form pass over
//! the coarse tiles that no perturbation reaches and the general pass over the others, from
//! the arguments the split pass wrote, behind an indirect-command-read barrier), a
//! fence waited with a
//! timeout, timestamp queries, read back). `memory.rs` chooses memory types (pure functions, unit-tested over the tables of
//! real devices); `conv.rs` maps Vulkan results onto errors and the device's limits onto the
//! plan's. The kernel, its algorithm and its buffer layouts live in [`fbs_core::gpu`]: the
//! WGSL source is the same text `fbs-wgpu` compiles, the buffers are packed by the same
//! `fbs_core::gpu::pack` code, and the frame's plan (bindings, sizes, dispatches, limits,
//! scene uploads, flags) is the same `fbs_core::gpu::plan`, so the two GPU backends cannot
//! drift.
//!
//! ## Use
//!
//! ```no_run
//! use fbs_core::{builtin, FlatScene, RayCaster, View};
//! let mut caster = fbs_vulkan::VulkanCaster::new()?;
//! let scene = FlatScene::lower(&builtin::paper(64))?;
//! let frame = caster.render(&scene, &View::new(512, 512))?;
//! println!("{} hits in {:.1} ms on {}", frame.stats.hit_pixels, frame.stats.frame_ms, caster.device());
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! ## Choosing the device
//!
//! Devices must offer Vulkan 1.1 and a compute queue. By default the most capable kind wins
//! (discrete, integrated, virtual, other, then a CPU implementation such as Mesa's lavapipe);
//! `FBS_VULKAN_DEVICE=<text>` picks the first device whose name contains `<text>` (ignoring
//! case), e.g. `FBS_VULKAN_DEVICE=llvmpipe`; no match is an error that lists the devices there
//! are. [`describe`] tells which device would be used, without opening it. On machines with
//! Mesa, `NODEVICE_SELECT=1` silences the device-select layer.
//!
//! Memory: on a discrete GPU the kernel's buffers live in device-local memory, reached through
//! host-visible staging buffers (upload: coherent system memory; readback: cached system
//! memory) and copies in the frame's command buffer. On unified memory (integrated GPUs,
//! lavapipe) they live in memory that is device-local *and* host-visible and are mapped
//! directly, with no copies. [`VulkanOptions::force_staging`] takes the discrete-GPU path on
//! any device (the tests use it on lavapipe).
//!
//! ## Validation
//!
//! [`VulkanCaster::new_validated`], [`VulkanOptions::validation`] or
//! `FBS_VULKAN_VALIDATION=1` turn on `VK_LAYER_KHRONOS_validation` (Debian:
//! `vulkan-validationlayers`), with synchronisation validation, and a `VK_EXT_debug_utils`
//! messenger that records every warning and error: [`VulkanCaster::validation_messages`].
//! Requested validation that is not installed is an error, not a silent fallback. While
//! validating, a frame during which the layer reported an error fails with
//! [`RenderError::Backend`] naming the messages.
//!
//! ## Accuracy and limits
//!
//! As `fbs-wgpu` (the same kernel, in f32): at most [`fbs_core::gpu::MAX_LIGHTS`] lights and a
//! set-operation stack depth of [`fbs_core::gpu::MAX_PROGRAM_STACK`]; every buffer must fit
//! `maxStorageBufferRange` and `maxMemoryAllocationSize` (the coarse tile lists included: up
//! to 16 KiB per 64 × 64 pixels), the image's ⌈W/8⌉ × ⌈H/8⌉ workgroups
//! `maxComputeWorkGroupCount`. Beyond any of these, rendering fails with [`RenderError::Limit`]
//! before anything is allocated or dispatched; so does running out of device memory. A frame
//! that does not finish within the fence timeout ([`VulkanOptions::fence_timeout`]; default
//! 10 s on a GPU and 120 s on a CPU implementation, `FBS_VULKAN_TIMEOUT=<seconds>` overrides)
//! or a lost device gives [`RenderError::DeviceLost`], and every later frame of that caster
//! fails the same way.
//!
//! ## Threads
//!
//! A `VulkanCaster` is `Send` and `Sync` (checked in `tests/send_sync.rs`): its handles are
//! plain Vulkan handles, the validation messages sit behind a `Mutex`, and every call that
//! needs external synchronisation (queue submission, command-buffer recording, mapped
//! memory) happens inside [`RayCaster::render`], which takes `&mut self`. Frames of one caster
//! are therefore rendered one at a time; use one caster per thread for parallel frames.
#![warn(missing_docs)]

mod conv;
mod device;
mod frame;
mod memory;
mod pipeline;

use std::time::Duration;

use std::sync::Arc;

use fbs_core::gpu::plan::CoarseSizing;
use fbs_core::{FlatScene, Frame, RayCaster, RenderError, View};

pub(crate) use conv::vk_error;
pub use device::{DEVICE_ENV, VALIDATION_ENV};

/// Environment variable that sets the fence timeout in seconds.
pub const TIMEOUT_ENV: &str = "FBS_VULKAN_TIMEOUT";
/// Default fence timeout on a GPU.
pub const DEFAULT_TIMEOUT: Duration = Duration::from_secs(10);
/// Default fence timeout on a CPU implementation (lavapipe), which is much slower.
pub const DEFAULT_CPU_TIMEOUT: Duration = Duration::from_secs(120);

/// Why the Vulkan backend cannot start or run.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum VulkanError {
    /// The Vulkan loader library could not be opened.
    #[error(
        "the Vulkan loader could not be loaded ({0}); install it and a driver (Debian: \
         apt-get install libvulkan1 mesa-vulkan-drivers, the latter for the lavapipe CPU driver)"
    )]
    NoLoader(String),
    /// The loader is older than Vulkan 1.1.
    #[error("the Vulkan loader supports Vulkan {found}; fbs needs 1.1 or later")]
    LoaderTooOld {
        /// The loader's version.
        found: String,
    },
    /// No device can run the kernel.
    #[error("no usable Vulkan device: {0}")]
    NoDevice(String),
    /// `FBS_VULKAN_DEVICE` matches no device.
    #[error(
        "no Vulkan device's name contains {wanted:?} (FBS_VULKAN_DEVICE); available: {available}"
    )]
    DeviceNotFound {
        /// The requested substring.
        wanted: String,
        /// The devices there are.
        available: String,
    },
    /// The device lacks a feature or limit the kernel needs.
    #[error("the Vulkan device {device} cannot run the kernel: {reason}")]
    Unsupported {
        /// The device's name.
        device: String,
        /// What is missing.
        reason: String,
    },
    /// Validation was requested but the layer or `VK_EXT_debug_utils` is missing.
    #[error("Vulkan validation was requested but is unavailable: {0}")]
    ValidationUnavailable(String),
    /// The WGSL kernel did not compile to SPIR-V, or its interface is not what this backend
    /// binds.
    #[error("the kernel could not be turned into SPIR-V: {0}")]
    Shader(String),
    /// A Vulkan call failed.
    #[error("{call} failed: {result}")]
    Call {
        /// The Vulkan function.
        call: &'static str,
        /// Its result.
        result: String,
    },
    /// A buffer or dispatch exceeds the device's limits, or memory ran out.
    #[error("limit exceeded: {0}")]
    Limit(String),
    /// The device was lost or a frame timed out.
    #[error("device lost: {0}")]
    DeviceLost(String),
}

impl From<VulkanError> for RenderError {
    fn from(e: VulkanError) -> Self {
        match e {
            VulkanError::Limit(m) => RenderError::Limit(m),
            VulkanError::DeviceLost(m) => RenderError::DeviceLost(m),
            VulkanError::Shader(_) | VulkanError::Call { .. } => {
                RenderError::Backend(format!("vulkan: {e}"))
            }
            e => RenderError::Unavailable {
                backend: "vulkan".into(),
                reason: e.to_string(),
            },
        }
    }
}

/// How to open a [`VulkanCaster`].
#[derive(Clone, Debug, Default, PartialEq)]
pub struct VulkanOptions {
    /// Enable `VK_LAYER_KHRONOS_validation` with a debug messenger (an error if missing).
    pub validation: bool,
    /// Pick the device whose name contains this (ignoring case); None: the best kind.
    pub device: Option<String>,
    /// How long a frame may take before it counts as a lost device; None: the default
    /// ([`DEFAULT_TIMEOUT`], [`DEFAULT_CPU_TIMEOUT`] on a CPU implementation).
    pub fence_timeout: Option<Duration>,
    /// How to zero the kernel's workgroup memory; None: natively where the device can, else
    /// by the polyfill. `Some(Native)` on a device without the feature is an error.
    pub workgroup_init: Option<WorkgroupInit>,
    /// Who bounds the kernel's buffer accesses; None: the driver where the device can, else
    /// the kernel. `Some(Driver)` on a device without the feature is an error.
    pub buffer_checks: Option<BufferChecks>,
    /// Route every upload and readback through staging buffers and copies, as on a discrete
    /// GPU, even where the memory could be mapped directly (to exercise that path on
    /// unified-memory devices such as lavapipe).
    pub force_staging: bool,
}

fn env_flag(name: &str) -> bool {
    std::env::var(name).is_ok_and(|v| {
        matches!(
            v.trim().to_ascii_lowercase().as_str(),
            "1" | "true" | "yes" | "on"
        )
    })
}

impl VulkanOptions {
    /// Options from the environment: `FBS_VULKAN_VALIDATION`, `FBS_VULKAN_DEVICE`,
    /// `FBS_VULKAN_TIMEOUT` (seconds; ignored unless a positive number).
    pub fn from_env() -> Self {
        VulkanOptions {
            validation: env_flag(VALIDATION_ENV),
            device: std::env::var(DEVICE_ENV)
                .ok()
                .filter(|s| !s.trim().is_empty()),
            fence_timeout: std::env::var(TIMEOUT_ENV)
                .ok()
                .and_then(|s| s.trim().parse::<f64>().ok())
                .filter(|s| *s > 0.0 && s.is_finite())
                .map(Duration::from_secs_f64),
            workgroup_init: None,
            buffer_checks: None,
            force_staging: false,
        }
    }
}

/// The ray caster on a Vulkan device. Device, pipeline, buffers, command buffer, fence and
/// queries are made once and reused across frames; `Drop` waits for the device to be idle and
/// destroys them in reverse order.
pub struct VulkanCaster {
    frame: frame::FrameState,
    pipeline: pipeline::Pipeline,
    /// Destroyed last (its `Drop` destroys the device, then the instance).
    gpu: device::Gpu,
    description: String,
    /// Frames in flight in [`RayCaster::render_frames`].
    ring: usize,
}

impl VulkanCaster {
    /// Open the device chosen by the environment ([`VulkanOptions::from_env`]).
    pub fn new() -> Result<Self, VulkanError> {
        Self::with_options(VulkanOptions::from_env())
    }

    /// As [`new`](Self::new), with validation on (an error if the layer is missing).
    pub fn new_validated() -> Result<Self, VulkanError> {
        Self::with_options(VulkanOptions {
            validation: true,
            ..VulkanOptions::from_env()
        })
    }

    /// Open a device with explicit options.
    pub fn with_options(options: VulkanOptions) -> Result<Self, VulkanError> {
        let zero_init = options.workgroup_init.map(|w| w == WorkgroupInit::Native);
        let robust = options.buffer_checks.map(|b| b == BufferChecks::Driver);
        let mut gpu = device::Gpu::open(
            options.validation,
            options.device.as_deref(),
            zero_init,
            robust,
        )?;
        gpu.force_staging = options.force_staging;
        let mut pipeline = pipeline::Pipeline::new(&gpu)?;
        let default = if gpu.info.kind == ash::vk::PhysicalDeviceType::CPU {
            DEFAULT_CPU_TIMEOUT
        } else {
            DEFAULT_TIMEOUT
        };
        let timeout = options.fence_timeout.unwrap_or(default);
        let frame = match frame::FrameState::new(&gpu, timeout) {
            Ok(f) => f,
            Err(e) => {
                // SAFETY: nothing was submitted.
                unsafe { pipeline.destroy(&gpu.device) };
                return Err(e);
            }
        };
        let mut description = gpu.info.describe();
        if gpu.timestamps.is_none() {
            description.push_str(", no timestamp queries");
        }
        Ok(VulkanCaster {
            frame,
            pipeline,
            gpu,
            description,
            ring: fbs_core::gpu::plan::RING,
        })
    }

    /// Every warning and error the validation layer reported so far (empty without
    /// validation).
    pub fn validation_messages(&self) -> Vec<String> {
        self.gpu.instance.messages.all()
    }

    /// Destroy the caster (as `Drop` does) and return every validation message, including
    /// those reported while its objects, device and instance were destroyed (such as leaked
    /// objects).
    pub fn close(self) -> Vec<String> {
        let sink = std::sync::Arc::clone(&self.gpu.instance.messages);
        drop(self);
        sink.all()
    }

    /// Whether the validation layer is on.
    pub fn validation_enabled(&self) -> bool {
        self.gpu.instance.validating()
    }

    /// How the kernel's workgroup memory is zeroed on this device.
    pub fn workgroup_init(&self) -> WorkgroupInit {
        if self.gpu.zero_init_workgroup {
            WorkgroupInit::Native
        } else {
            WorkgroupInit::Polyfill
        }
    }

    /// Who bounds the kernel's buffer accesses on this device.
    pub fn buffer_checks(&self) -> BufferChecks {
        if self.gpu.robust_buffers {
            BufferChecks::Driver
        } else {
            BufferChecks::Kernel
        }
    }

    /// Whether GPU times (`FrameStats::gpu_ms`) are measured with timestamp queries.
    pub fn has_timestamps(&self) -> bool {
        self.gpu.timestamps.is_some()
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

    /// Whether a frame timed out or the device was lost (every later frame then fails).
    pub fn is_lost(&self) -> bool {
        self.frame.lost().is_some()
    }
}

impl RayCaster for VulkanCaster {
    fn name(&self) -> &str {
        "vulkan"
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
            .render(&self.gpu, &self.pipeline, scene, view, frame)
    }

    /// Up to [`fbs_core::gpu::plan::RING`] frames in flight, each with its own command
    /// buffer, fence and read-back buffers: the next frames are submitted before a frame is
    /// waited for and read.
    fn render_frames(
        &mut self,
        next: &mut dyn FnMut(usize) -> Option<(Arc<FlatScene>, View)>,
        done: &mut dyn FnMut(usize, &mut Frame) -> bool,
    ) -> Result<usize, RenderError> {
        let mut frames = frame::Frames {
            state: &mut self.frame,
            gpu: &self.gpu,
            pipe: &self.pipeline,
        };
        fbs_core::gpu::plan::render_frames(&mut frames, self.ring, next, done)
    }

    /// Without depth and normals a frame reads back 4 bytes a pixel (the image) and the
    /// workgroups' counters, and leaves `Frame::depth` and `Frame::normals` empty.
    fn set_geometry(&mut self, wanted: bool) {
        self.frame.host.geometry = wanted;
    }
}

impl Drop for VulkanCaster {
    fn drop(&mut self) {
        // SAFETY: after the device is idle nothing is pending; objects go before the device
        // (destroyed by `Gpu`'s Drop after this), pipeline objects after the frame's.
        unsafe {
            let _ = self.gpu.device.device_wait_idle();
            self.frame.destroy(&self.gpu.device);
            self.pipeline.destroy(&self.gpu.device);
        }
    }
}

/// The device [`VulkanCaster::new`] would use: name, kind, driver and Vulkan version (for
/// `fbs backends`). Opens no device and enables no validation.
pub fn describe() -> Result<String, VulkanError> {
    device::describe(VulkanOptions::from_env().device.as_deref())
}

/// How the kernel's workgroup memory is zeroed (WGSL requires it).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum WorkgroupInit {
    /// By code naga adds at the start of the entry point: runs on any Vulkan 1.1 device.
    Polyfill,
    /// By null initialisers the driver honours: needs `shaderZeroInitializeWorkgroupMemory`
    /// (Vulkan 1.3 or `VK_KHR_zero_initialize_workgroup_memory`); used where the device has it.
    Native,
}

/// Who keeps the kernel's buffer accesses in bounds: either way an out-of-bounds read gives
/// zero and an out-of-bounds write is dropped.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BufferChecks {
    /// Checks naga adds to every buffer access: runs on any Vulkan 1.1 device.
    Kernel,
    /// The driver's `robustBufferAccess2` (`VK_EXT_robustness2`); used where the device has
    /// it, the kernel then has no checks of its own there (faster).
    Driver,
}

/// The kernel specialised for `key` as the SPIR-V words a pipeline is built from (SPIR-V
/// 1.3, no debug info).
pub fn kernel_spirv(
    init: WorkgroupInit,
    checks: BufferChecks,
    key: fbs_core::gpu::KernelKey,
) -> Result<Vec<u32>, VulkanError> {
    pipeline::compile(
        init == WorkgroupInit::Native,
        checks == BufferChecks::Driver,
        key,
    )
    .map(|k| k.words)
}
