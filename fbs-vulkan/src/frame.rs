//! One frame: upload what changed, record, submit, wait with a timeout, read back, decode:
//! the Vulkan glue around the plan of `fbs_core::gpu::plan` (buffer and dispatch sizes, limits,
//! what is read back, the decoding of the flags), which the wgpu backend shares.
//!
//! Buffers live across frames and only grow, but for the coarse tile lists, which follow the
//! capacity the plan sizes from recent frames ([`plan::CoarseSizing`]: grown when a frame
//! overflowed it, and that frame rendered again; given back when it is more than
//! [`plan::SHRINK_RATIO`] times too large). Each is one `VkBuffer` with its own allocation,
//! in the memory type [`crate::memory`] picks, plus a staging buffer where the host cannot map
//! it. Host-visible memory stays mapped for the buffer's life. The scene buffers are rewritten
//! only when the [`FlatScene`]'s stamp ([`SceneStamp`]: its contents, hashed in one pass)
//! differs from that of the scene they hold; the uniform block every frame.
//!
//! Up to [`plan::RING`] frames are in flight ([`plan::render_frames`]); each ring slot has its
//! own command buffer, fence, timestamp queries and host-visible read-back buffers. Before
//! the host writes the scene buffers or replaces a buffer, it waits for the frames in flight.
//! A slot's command buffer is re-recorded for each of its frames:
//!
//! 1. reset the slot's four timestamp queries; a memory barrier against the shader and
//!    transfer work of the frames submitted before;
//! 2. the uniform block (`vkCmdUpdateBuffer`, so that each frame in flight has its own) and
//!    copies from staging buffers (discrete GPUs), then a transfer → compute barrier;
//! 3. timestamp, the cull pass (⌈W/64⌉ × ⌈H/64⌉ workgroups, one per coarse tile, writing the
//!    tile buffer; where the frame splits its tiles, a compute → compute barrier and the split
//!    pass, one workgroup writing the tile queue), timestamp, a compute → compute and indirect
//!    barrier (its writes before the pixel pass's reads and the indirect arguments' read,
//!    `INDIRECT_COMMAND_READ` at `DRAW_INDIRECT`), timestamp, the pixel pass (⌈W/8⌉ × ⌈H/8⌉
//!    workgroups, or, where the frame splits its tiles, two `vkCmdDispatchIndirect`s from the
//!    tile queue: the general pass and the closed-form pass, a row of workgroups a coarse tile
//!    of each list), timestamp;
//! 4. copies of what the host reads into the slot's read-back buffers, then a transfer → host
//!    barrier: the image (4 bytes a pixel), the workgroups' counter records, and depth and
//!    normals only when they are wanted ([`Host::geometry`]).
//!
//! The fence wait has a timeout: a timeout or `VK_ERROR_DEVICE_LOST` gives
//! [`RenderError::DeviceLost`], and the caster stays lost (its command buffer may still be
//! pending), failing every later frame the same way.

use std::ptr::NonNull;
use std::time::{Duration, Instant};

use ash::vk;
use fbs_core::gpu::plan::{self, binding, Access, Binding, Flow, FramePlan, Host, ScenePlan};
use fbs_core::gpu::{self, GpuOutput};
use fbs_core::{FlatScene, Frame, RenderError, View};

use crate::conv::limits;
use crate::device::Gpu;
use crate::memory::{self, Transfer};
use crate::pipeline::Pipeline;
use crate::{vk_error, VulkanError};

/// A persistent host mapping of a buffer's memory.
struct Mapping(NonNull<u8>);

// SAFETY: the pointer is the mapping of device memory owned by the `Mem` holding it; it is
// dereferenced only inside `FrameState::render` (`&mut self`), never from two threads at once,
// and only while no GPU work touching the memory is pending.
unsafe impl Send for Mapping {}
// SAFETY: as above; `&FrameState` gives no access to the mapping.
unsafe impl Sync for Mapping {}

/// One buffer and its memory.
struct Mem {
    buffer: vk::Buffer,
    memory: vk::DeviceMemory,
    size: u64,
    map: Option<Mapping>,
    coherent: bool,
}

impl Mem {
    /// A buffer of `size` bytes; `pick` gets the allowed memory types and returns the type to
    /// use and whether to map it.
    fn new(
        gpu: &Gpu,
        size: u64,
        usage: vk::BufferUsageFlags,
        what: &str,
        pick: impl FnOnce(u32) -> Option<(u32, bool)>,
    ) -> Result<Mem, VulkanError> {
        let d = &gpu.device;
        let mut m = Mem {
            buffer: vk::Buffer::null(),
            memory: vk::DeviceMemory::null(),
            size,
            map: None,
            coherent: true,
        };
        let made = (|| -> Result<(), VulkanError> {
            let info = vk::BufferCreateInfo::default()
                .size(size)
                .usage(usage)
                .sharing_mode(vk::SharingMode::EXCLUSIVE);
            // SAFETY: valid device and create info; handles are stored in `m` at once, so
            // `destroy` frees them on any later error.
            unsafe {
                m.buffer = d
                    .create_buffer(&info, None)
                    .map_err(vk_error("vkCreateBuffer"))?;
                let req = d.get_buffer_memory_requirements(m.buffer);
                let (t, map) =
                    pick(req.memory_type_bits).ok_or_else(|| VulkanError::Unsupported {
                        device: gpu.info.name.clone(),
                        reason: format!(
                            "no suitable memory type for {what} (allowed types {:#b})",
                            req.memory_type_bits
                        ),
                    })?;
                let heap = gpu.memory.heap_size(t);
                if req.size > heap {
                    return Err(VulkanError::Limit(format!(
                        "{what} needs {} bytes, more than its memory heap holds ({heap} bytes)",
                        req.size
                    )));
                }
                let ai = vk::MemoryAllocateInfo::default()
                    .allocation_size(req.size)
                    .memory_type_index(t);
                m.memory = d.allocate_memory(&ai, None).map_err(|e| match e {
                    vk::Result::ERROR_OUT_OF_DEVICE_MEMORY
                    | vk::Result::ERROR_OUT_OF_HOST_MEMORY => VulkanError::Limit(format!(
                        "out of memory allocating {} bytes for {what}: {e}",
                        req.size
                    )),
                    e => vk_error("vkAllocateMemory")(e),
                })?;
                d.bind_buffer_memory(m.buffer, m.memory, 0)
                    .map_err(vk_error("vkBindBufferMemory"))?;
                let flags = gpu.memory.types[t as usize].property_flags;
                m.coherent = flags.contains(vk::MemoryPropertyFlags::HOST_COHERENT);
                if map {
                    let p = d
                        .map_memory(m.memory, 0, vk::WHOLE_SIZE, vk::MemoryMapFlags::empty())
                        .map_err(vk_error("vkMapMemory"))?;
                    m.map = Some(Mapping(NonNull::new(p.cast()).ok_or_else(|| {
                        VulkanError::Call {
                            call: "vkMapMemory",
                            result: "returned a null pointer".into(),
                        }
                    })?));
                }
            }
            Ok(())
        })();
        match made {
            Ok(()) => Ok(m),
            Err(e) => {
                // SAFETY: nothing uses the half-made buffer.
                unsafe { m.destroy(d) };
                Err(e)
            }
        }
    }

    fn mapping(&self) -> Result<NonNull<u8>, VulkanError> {
        self.map
            .as_ref()
            .map(|m| m.0)
            .ok_or_else(|| VulkanError::Call {
                call: "host access",
                result: "the buffer is not mapped".into(),
            })
    }

    fn range(&self) -> [vk::MappedMemoryRange<'static>; 1] {
        [vk::MappedMemoryRange::default()
            .memory(self.memory)
            .offset(0)
            .size(vk::WHOLE_SIZE)]
    }

    /// Copy `bytes` to the start of the mapped buffer (flushed when not coherent).
    fn write(&self, d: &ash::Device, bytes: &[u8]) -> Result<(), VulkanError> {
        let p = self.mapping()?;
        if bytes.len() as u64 > self.size {
            return Err(VulkanError::Call {
                call: "host write",
                result: format!("{} bytes into a buffer of {}", bytes.len(), self.size),
            });
        }
        // SAFETY: the mapping covers `self.size >= bytes.len()` bytes and no GPU work using
        // the buffer is pending (the caller waited for the previous frame).
        unsafe {
            std::ptr::copy_nonoverlapping(bytes.as_ptr(), p.as_ptr(), bytes.len());
            if !self.coherent {
                d.flush_mapped_memory_ranges(&self.range())
                    .map_err(vk_error("vkFlushMappedMemoryRanges"))?;
            }
        }
        Ok(())
    }

    /// Call `f` on the first `len` bytes of the mapped buffer (invalidated when not coherent).
    fn read<R>(
        &self,
        d: &ash::Device,
        len: u64,
        f: impl FnOnce(&[u8]) -> R,
    ) -> Result<R, VulkanError> {
        let p = self.mapping()?;
        if len > self.size {
            return Err(VulkanError::Call {
                call: "host read",
                result: format!("{len} bytes from a buffer of {}", self.size),
            });
        }
        // SAFETY: the mapping covers `len` bytes; the GPU finished writing them (fence) and
        // the host-read barrier made them visible.
        unsafe {
            if !self.coherent {
                d.invalidate_mapped_memory_ranges(&self.range())
                    .map_err(vk_error("vkInvalidateMappedMemoryRanges"))?;
            }
            Ok(f(std::slice::from_raw_parts(p.as_ptr(), len as usize)))
        }
    }

    /// # Safety
    /// No pending GPU work may use the buffer.
    unsafe fn destroy(&mut self, d: &ash::Device) {
        // SAFETY: per the caller; freeing mapped memory unmaps it; null handles are ignored.
        unsafe {
            d.destroy_buffer(self.buffer, None);
            d.free_memory(self.memory, None);
        }
        self.buffer = vk::Buffer::null();
        self.memory = vk::DeviceMemory::null();
        self.map = None;
    }
}

/// A buffer the kernel binds, with its staging buffer where the host cannot map it.
struct Buffer {
    main: Mem,
    staging: Option<Mem>,
}

impl Buffer {
    fn new(
        gpu: &Gpu,
        size: u64,
        usage: vk::BufferUsageFlags,
        dir: Transfer,
        what: &str,
    ) -> Result<Buffer, VulkanError> {
        let table = &gpu.memory;
        let (to_main, to_staging) = match dir {
            Transfer::Upload => (
                vk::BufferUsageFlags::TRANSFER_DST,
                vk::BufferUsageFlags::TRANSFER_SRC,
            ),
            Transfer::Readback => (
                vk::BufferUsageFlags::TRANSFER_SRC,
                vk::BufferUsageFlags::TRANSFER_DST,
            ),
        };
        let mut staged = false;
        let mut main = Mem::new(gpu, size, usage | to_main, what, |bits| {
            let p = memory::plan(table, bits, dir)?;
            staged = p.staged || gpu.force_staging;
            Some((p.device, !staged))
        })?;
        let staging = if staged {
            let s = Mem::new(
                gpu,
                size,
                to_staging,
                &format!("the staging buffer of {what}"),
                |bits| memory::host_type(table, bits, dir).map(|t| (t, true)),
            );
            match s {
                Ok(s) => Some(s),
                Err(e) => {
                    // SAFETY: the new buffer is unused.
                    unsafe { main.destroy(&gpu.device) };
                    return Err(e);
                }
            }
        } else {
            None
        };
        Ok(Buffer { main, staging })
    }

    /// The buffer the host maps.
    fn host(&self) -> &Mem {
        self.staging.as_ref().unwrap_or(&self.main)
    }

    /// A buffer only the GPU touches (the coarse tile lists): device memory, never mapped,
    /// never staged.
    fn device_only(
        gpu: &Gpu,
        size: u64,
        usage: vk::BufferUsageFlags,
        what: &str,
    ) -> Result<Buffer, VulkanError> {
        let main = Mem::new(gpu, size, usage, what, |bits| {
            memory::device_type(&gpu.memory, bits).map(|t| (t, false))
        })?;
        Ok(Buffer {
            main,
            staging: None,
        })
    }

    /// # Safety
    /// No pending GPU work may use the buffers.
    unsafe fn destroy(&mut self, d: &ash::Device) {
        // SAFETY: per the caller.
        unsafe {
            self.main.destroy(d);
            if let Some(s) = &mut self.staging {
                s.destroy(d);
            }
        }
    }
}

/// Make sure `slot` holds the buffer of binding `b` with at least `size` bytes
/// ([`plan::buffer_size`]) that [`plan::keep_buffer`] keeps; returns whether it was replaced.
/// No submitted frame may use it ([`FrameState::settle`] first where one would be replaced:
/// [`needs_buffer`]).
fn ensure(
    gpu: &Gpu,
    slot: &mut Option<Buffer>,
    b: &Binding,
    size: u64,
) -> Result<bool, VulkanError> {
    if !needs_buffer(slot, b, size) {
        return Ok(false);
    }
    let size = plan::buffer_size(size);
    if let Some(mut old) = slot.take() {
        // SAFETY: per the caller, no submitted frame uses it.
        unsafe { old.destroy(&gpu.device) };
    }
    let usage = match b.access {
        Access::Uniform => vk::BufferUsageFlags::UNIFORM_BUFFER,
        Access::Read | Access::ReadWrite => vk::BufferUsageFlags::STORAGE_BUFFER,
    };
    *slot = Some(match b.flow {
        Flow::Scene | Flow::Frame => Buffer::new(gpu, size, usage, Transfer::Upload, b.what)?,
        // Copied into the read-back buffers of the frame's slot.
        Flow::Readback => Buffer::device_only(
            gpu,
            size,
            usage | vk::BufferUsageFlags::TRANSFER_SRC,
            b.what,
        )?,
        Flow::Device => Buffer::device_only(gpu, size, usage, b.what)?,
        // The pixel passes' indirect dispatch arguments.
        Flow::Indirect => Buffer::device_only(
            gpu,
            size,
            usage | vk::BufferUsageFlags::INDIRECT_BUFFER,
            b.what,
        )?,
    });
    Ok(true)
}

/// Whether [`ensure`] would make the buffer of `slot` anew.
fn needs_buffer(slot: &Option<Buffer>, b: &Binding, size: u64) -> bool {
    !slot
        .as_ref()
        .is_some_and(|buf| plan::keep_buffer(b, buf.main.size, size))
}

fn get(slot: &Option<Buffer>) -> Result<&Buffer, VulkanError> {
    slot.as_ref().ok_or_else(|| VulkanError::Call {
        call: "buffer allocation",
        result: "a buffer is missing after allocation".into(),
    })
}

/// One slot of the ring of frames in flight ([`plan::RING`]): its command buffer, fence,
/// timestamp queries and host-visible read-back buffers (by binding number).
struct Slot {
    cmd: vk::CommandBuffer,
    fence: vk::Fence,
    queries: vk::QueryPool,
    reads: [Option<Mem>; binding::COUNT],
    /// Submitted and its fence not yet waited for and reset.
    pending: bool,
}

/// The per-frame state of a [`crate::VulkanCaster`]. Handles start null; [`destroy`] frees
/// whatever exists.
///
/// [`destroy`]: FrameState::destroy
pub(crate) struct FrameState {
    /// The kernel's buffers, by binding number.
    buffers: [Option<Buffer>; binding::COUNT],
    /// Whether the descriptor set points at the current buffers.
    bound: bool,
    pool: vk::CommandPool,
    slots: Vec<Slot>,
    timeout: Duration,
    /// Set when a frame timed out or the device was lost: every later frame fails.
    lost: Option<String>,
    /// The options, flags and uploaded scene, as every GPU backend keeps them.
    pub(crate) host: Host,
}

/// Timestamp queries per frame: the start and end of each of the two passes.
const QUERIES: u32 = 4;

/// A frame submitted and not yet collected.
pub(crate) struct Submitted {
    plan: FramePlan,
    slot: usize,
    /// What the plan reads back: binding, bytes.
    reads: Vec<(u32, u64)>,
    errors_before: usize,
    messages_before: usize,
}

/// A [`FrameState`] with the device and the pipelines: the frames of [`plan::render_one`]
/// and [`plan::render_frames`].
pub(crate) struct Frames<'a> {
    pub(crate) state: &'a mut FrameState,
    pub(crate) gpu: &'a Gpu,
    pub(crate) pipe: &'a Pipeline,
}

impl FrameState {
    pub(crate) fn new(gpu: &Gpu, timeout: Duration) -> Result<FrameState, VulkanError> {
        let mut f = FrameState {
            buffers: Default::default(),
            bound: false,
            pool: vk::CommandPool::null(),
            slots: Vec::new(),
            timeout,
            lost: None,
            host: Host::default(),
        };
        let d = &gpu.device;
        let made = (|| -> Result<(), VulkanError> {
            // SAFETY: valid device and create infos; handles are stored at once.
            unsafe {
                f.pool = d
                    .create_command_pool(
                        &vk::CommandPoolCreateInfo::default()
                            .flags(vk::CommandPoolCreateFlags::RESET_COMMAND_BUFFER)
                            .queue_family_index(gpu.family),
                        None,
                    )
                    .map_err(vk_error("vkCreateCommandPool"))?;
                let cmds = d
                    .allocate_command_buffers(
                        &vk::CommandBufferAllocateInfo::default()
                            .command_pool(f.pool)
                            .level(vk::CommandBufferLevel::PRIMARY)
                            .command_buffer_count(plan::RING as u32),
                    )
                    .map_err(vk_error("vkAllocateCommandBuffers"))?;
                for cmd in cmds {
                    f.slots.push(Slot {
                        cmd,
                        fence: vk::Fence::null(),
                        queries: vk::QueryPool::null(),
                        reads: Default::default(),
                        pending: false,
                    });
                    let s = f.slots.last_mut().expect("just pushed");
                    s.fence = d
                        .create_fence(&vk::FenceCreateInfo::default(), None)
                        .map_err(vk_error("vkCreateFence"))?;
                    if gpu.timestamps.is_some() {
                        s.queries = d
                            .create_query_pool(
                                &vk::QueryPoolCreateInfo::default()
                                    .query_type(vk::QueryType::TIMESTAMP)
                                    .query_count(QUERIES),
                                None,
                            )
                            .map_err(vk_error("vkCreateQueryPool"))?;
                    }
                }
            }
            Ok(())
        })();
        match made {
            Ok(()) => Ok(f),
            Err(e) => {
                // SAFETY: nothing was submitted.
                unsafe { f.destroy(d) };
                Err(e)
            }
        }
    }

    /// Write the scene buffers (the staging copies to record go to `copies`).
    fn upload_scene(
        &mut self,
        gpu: &Gpu,
        sp: &ScenePlan,
        copies: &mut Vec<(vk::Buffer, vk::Buffer, u64)>,
    ) -> Result<(), RenderError> {
        for (b, data) in &sp.buffers {
            let slot = &mut self.buffers[b.binding as usize];
            if ensure(gpu, slot, b, data.len() as u64)? {
                self.bound = false;
            }
            let buf = get(slot)?;
            buf.host().write(&gpu.device, data)?;
            if let Some(s) = &buf.staging {
                copies.push((s.buffer, buf.main.buffer, data.len() as u64));
            }
        }
        Ok(())
    }

    /// Wait for every submitted frame to finish (their fences stay signalled until they are
    /// collected): before the host writes or replaces what they use.
    fn settle(&mut self, gpu: &Gpu) -> Result<(), RenderError> {
        let fences: Vec<vk::Fence> = self
            .slots
            .iter()
            .filter(|s| s.pending)
            .map(|s| s.fence)
            .collect();
        if fences.is_empty() {
            return Ok(());
        }
        self.wait(gpu, &fences)
    }

    /// Wait for `fences` with the frame timeout; a timeout or a lost device makes the caster
    /// lost.
    fn wait(&mut self, gpu: &Gpu, fences: &[vk::Fence]) -> Result<(), RenderError> {
        let timeout_ns = u64::try_from(self.timeout.as_nanos()).unwrap_or(u64::MAX);
        // SAFETY: valid fences of submitted frames.
        match unsafe { gpu.device.wait_for_fences(fences, true, timeout_ns) } {
            Ok(()) => Ok(()),
            Err(e) => {
                let msg = match e {
                    vk::Result::TIMEOUT => format!(
                        "the GPU did not finish the frame within {:.1} s (fence timeout; see \
                         FBS_VULKAN_TIMEOUT)",
                        self.timeout.as_secs_f64()
                    ),
                    e => format!("waiting for the frame: {e}"),
                };
                self.lost = Some(msg.clone());
                Err(RenderError::DeviceLost(msg))
            }
        }
    }

    /// Wait for the frame of slot `k` and make the slot free again.
    fn finish_slot(&mut self, gpu: &Gpu, k: usize) -> Result<(), RenderError> {
        let fence = self.slots[k].fence;
        self.wait(gpu, &[fence])?;
        // SAFETY: the fence is signalled and not in use.
        unsafe { gpu.device.reset_fences(&[fence]) }.map_err(vk_error("vkResetFences"))?;
        self.slots[k].pending = false;
        Ok(())
    }

    /// Render one frame into `out` (its buffers reused), again where its coarse lists
    /// overflowed a capacity that can grow ([`plan::render_one`]). Every error leaves the
    /// state consistent for the next frame (or, for a lost device, failing every next frame).
    pub(crate) fn render(
        &mut self,
        gpu: &Gpu,
        pipe: &Pipeline,
        scene: &FlatScene,
        view: &View,
        out: &mut Frame,
    ) -> Result<(), RenderError> {
        let mut frames = Frames {
            state: self,
            gpu,
            pipe,
        };
        plan::render_one(&mut frames, scene, view, out)
    }
}

impl plan::Pipelined for Frames<'_> {
    type Submitted = Submitted;

    fn submit(
        &mut self,
        scene: &FlatScene,
        view: &View,
        slot: usize,
    ) -> Result<Submitted, RenderError> {
        let (gpu, pipe) = (self.gpu, self.pipe);
        let st = &mut *self.state;
        if let Some(msg) = &st.lost {
            return Err(RenderError::DeviceLost(msg.clone()));
        }
        let plan = st.host.plan(scene, view, true, &limits(&gpu.limits))?;
        let errors_before = gpu.instance.messages.error_count();
        let messages_before = gpu.instance.messages.len();

        let d = &gpu.device;
        let upload = st.host.scene_to_upload(scene, &limits(&gpu.limits))?;
        let replaced = plan
            .buffers()
            .any(|(b, bytes)| needs_buffer(&st.buffers[b.binding as usize], &b, bytes));
        if upload.is_some() || replaced {
            // The host writes or replaces buffers the frames in flight use.
            st.settle(gpu)?;
        }
        let mut copies = Vec::new();
        if let Some(sp) = &upload {
            st.upload_scene(gpu, sp, &mut copies)?;
        }
        for (b, bytes) in plan.buffers() {
            if ensure(gpu, &mut st.buffers[b.binding as usize], &b, bytes)? {
                st.bound = false;
            }
        }
        let mut set = [(vk::Buffer::null(), 0); binding::COUNT];
        for (e, slot) in set.iter_mut().zip(&st.buffers) {
            let b = get(slot)?;
            *e = (b.main.buffer, b.main.size);
        }
        if !st.bound {
            // SAFETY: no frame is in flight (buffers are replaced only after `settle`); the
            // buffers are valid.
            unsafe { pipe.bind(d, set) };
            st.bound = true;
        }
        // The slot's read-back buffers, host-visible, each as large as what it takes.
        let table = &gpu.memory;
        let mut reads = Vec::new();
        for (b, bytes) in plan.reads() {
            let r = &mut st.slots[slot].reads[b.binding as usize];
            if r.as_ref().is_none_or(|m| m.size < plan::buffer_size(bytes)) {
                if let Some(mut old) = r.take() {
                    // SAFETY: the slot's frame was collected or abandoned.
                    unsafe { old.destroy(d) };
                }
                let what = format!("the read-back buffer of {}", b.what);
                *r = Some(Mem::new(
                    gpu,
                    plan::buffer_size(bytes),
                    vk::BufferUsageFlags::TRANSFER_DST,
                    &what,
                    |bits| memory::host_type(table, bits, Transfer::Readback).map(|t| (t, true)),
                )?);
            }
            reads.push((b.binding, bytes));
        }
        let params = plan.params_bytes();
        let copies_out: Vec<(vk::Buffer, vk::Buffer, u64)> = reads
            .iter()
            .map(|&(b, bytes)| {
                let main = get(&st.buffers[b as usize])?.main.buffer;
                let host = st.slots[slot].reads[b as usize]
                    .as_ref()
                    .map(|m| m.buffer)
                    .unwrap_or_default();
                Ok((main, host, bytes))
            })
            .collect::<Result<_, VulkanError>>()?;
        let params_buf = get(&st.buffers[binding::PARAMS as usize])?.main.buffer;
        let queue = plan
            .key
            .split
            .then(|| get(&st.buffers[binding::QUEUE as usize]).map(|b| b.main.buffer))
            .transpose()?;
        let [mut cull, pixels] = plan.dispatches().map(|d| d.1);
        if !plan.key.culls() {
            // No lists to cull: the cull pass is not dispatched (its timestamps still taken).
            cull = [0, 0];
        }
        let passes = pipe.passes(gpu, plan.key)?;
        // SAFETY: the slot's command buffer is not pending (its frame was collected or
        // abandoned); every handle recorded is valid and lives until its fence is waited for.
        unsafe {
            st.record(
                gpu,
                pipe,
                passes,
                slot,
                &copies,
                (params_buf, &params),
                queue,
                &copies_out,
                cull,
                pixels,
            )
        }?;
        let s = &mut st.slots[slot];
        let cmds = [s.cmd];
        let submit = [vk::SubmitInfo::default().command_buffers(&cmds)];
        // SAFETY: a recorded command buffer, an unsignalled fence.
        if let Err(e) = unsafe { d.queue_submit(gpu.queue, &submit, s.fence) } {
            let e = vk_error("vkQueueSubmit")(e);
            if let VulkanError::DeviceLost(m) = &e {
                st.lost = Some(m.clone());
            }
            return Err(e.into());
        }
        s.pending = true;
        if let Some(sp) = upload {
            // Frames submitted after this one find the scene there (the queue runs them in
            // order); a failed frame forgets it.
            st.host.uploaded(sp.stamp);
        }
        Ok(Submitted {
            plan,
            slot,
            reads,
            errors_before,
            messages_before,
        })
    }

    fn collect(
        &mut self,
        f: Submitted,
        out: &mut Frame,
        start: Instant,
    ) -> Result<bool, RenderError> {
        let gpu = self.gpu;
        let st = &mut *self.state;
        let d = &gpu.device;
        if let Err(e) = st.finish_slot(gpu, f.slot) {
            st.host.forget_scene();
            return Err(e);
        }
        let s = &st.slots[f.slot];
        let times = match gpu.timestamps {
            Some(ts) if s.queries != vk::QueryPool::null() => {
                let mut t = [0u64; QUERIES as usize];
                // SAFETY: every query was written by the finished command buffer.
                let r = unsafe {
                    d.get_query_pool_results(
                        s.queries,
                        0,
                        &mut t,
                        vk::QueryResultFlags::TYPE_64 | vk::QueryResultFlags::WAIT,
                    )
                };
                r.ok()
                    .and_then(|()| plan::pass_times(t, ts.period_ns, ts.mask))
            }
            _ => None,
        };
        // What the plan reads back, in its order: the image, the counters, depth and normals
        // where asked for.
        let mems = f
            .reads
            .iter()
            .map(|&(b, bytes)| {
                s.reads[b as usize]
                    .as_ref()
                    .map(|m| (m, bytes))
                    .ok_or_else(|| RenderError::Backend("a read-back buffer is missing".into()))
            })
            .collect::<Result<Vec<_>, _>>()?;
        let [(image, image_bytes), (groups, group_bytes), geometry @ ..] = mems.as_slice() else {
            return Err(RenderError::Backend(
                "the frame reads back neither image nor counters".into(),
            ));
        };
        let counts = image.read(d, *image_bytes, |img| {
            groups.read(d, *group_bytes, |grp| {
                let mut unpack = |geo: Option<&[u8]>| {
                    let output = GpuOutput {
                        image: img,
                        geometry: geo,
                        groups: grp,
                    };
                    f.plan.decode(output, out)
                };
                match geometry.first() {
                    Some((pixels, bytes)) => pixels.read(d, *bytes, |p| unpack(Some(p))),
                    None => Ok(unpack(None)),
                }
            })
        })????;
        let messages = &gpu.instance.messages;
        if messages.error_count() > f.errors_before {
            st.host.forget_scene();
            return Err(RenderError::Backend(format!(
                "Vulkan validation reported errors during the frame: {}",
                messages.since(f.messages_before).join("; ")
            )));
        }
        // Mesa's llvmpipe (lavapipe) silently ends loops early once an invocation group has run
        // 65535 iterations; the kernel sees that exactly, and such a frame would be wrong.
        let again = st.host.finish(&f.plan, counts, &gpu.info.name)?;
        plan::set_times(out, times, start);
        Ok(again)
    }

    fn abandon(&mut self, frames: Vec<Submitted>) {
        for f in frames {
            let _ = self.state.finish_slot(self.gpu, f.slot);
        }
    }
}

impl FrameState {
    /// Record slot `slot`'s command buffer: the staging `copies` and the uniform block
    /// (`params`: buffer, bytes) in, the two passes, `reads` (device buffer, the slot's
    /// read-back buffer, bytes) out.
    ///
    /// # Safety
    /// The command buffer must not be pending; the handles must stay valid until the frame's
    /// fence has been waited for.
    #[allow(clippy::too_many_arguments)]
    unsafe fn record(
        &self,
        gpu: &Gpu,
        pipe: &Pipeline,
        [cull_pass, pixel_pass, closed_pass, split_pass]: [vk::Pipeline; 4],
        slot: usize,
        copies: &[(vk::Buffer, vk::Buffer, u64)],
        (params_buf, params): (vk::Buffer, &[u8]),
        queue: Option<vk::Buffer>,
        reads: &[(vk::Buffer, vk::Buffer, u64)],
        [cx, cy]: [u32; 2],
        [gx, gy]: [u32; 2],
    ) -> Result<(), VulkanError> {
        use vk::AccessFlags as A;
        use vk::PipelineStageFlags as S;
        let d = &gpu.device;
        let Slot { cmd, queries, .. } = self.slots[slot];
        let barrier = |src: S, dst: S, sa: A, da: A| {
            let m = [vk::MemoryBarrier::default()
                .src_access_mask(sa)
                .dst_access_mask(da)];
            // SAFETY: recording into a valid command buffer.
            unsafe {
                d.cmd_pipeline_barrier(cmd, src, dst, vk::DependencyFlags::empty(), &m, &[], &[])
            };
        };
        let copy = |src, dst, size| {
            let region = [vk::BufferCopy {
                src_offset: 0,
                dst_offset: 0,
                size,
            }];
            // SAFETY: recording into a valid command buffer; valid buffers.
            unsafe { d.cmd_copy_buffer(cmd, src, dst, &region) };
        };
        // SAFETY: per the caller.
        unsafe {
            d.reset_command_buffer(cmd, vk::CommandBufferResetFlags::empty())
                .map_err(vk_error("vkResetCommandBuffer"))?;
            d.begin_command_buffer(
                cmd,
                &vk::CommandBufferBeginInfo::default()
                    .flags(vk::CommandBufferUsageFlags::ONE_TIME_SUBMIT),
            )
            .map_err(vk_error("vkBeginCommandBuffer"))?;
            let ts = queries != vk::QueryPool::null();
            if ts {
                d.cmd_reset_query_pool(cmd, queries, 0, QUERIES);
            }
            // Against the frames submitted before: their shaders and copies are done with
            // the buffers before this frame writes them.
            // (The indirect stage too: the tile queue's arguments were read there.)
            barrier(
                S::COMPUTE_SHADER | S::TRANSFER | S::DRAW_INDIRECT,
                S::COMPUTE_SHADER | S::TRANSFER,
                A::SHADER_WRITE | A::TRANSFER_WRITE,
                A::SHADER_READ
                    | A::SHADER_WRITE
                    | A::UNIFORM_READ
                    | A::TRANSFER_READ
                    | A::TRANSFER_WRITE,
            );
            // The uniform block goes in with the commands, so frames in flight each have
            // their own.
            d.cmd_update_buffer(cmd, params_buf, 0, params);
            for &(src, dst, size) in copies {
                copy(src, dst, size);
            }
            barrier(
                S::TRANSFER,
                S::COMPUTE_SHADER,
                A::TRANSFER_WRITE,
                A::SHADER_READ | A::UNIFORM_READ,
            );
            if ts {
                d.cmd_write_timestamp(cmd, S::TOP_OF_PIPE, queries, 0);
            }
            d.cmd_bind_descriptor_sets(
                cmd,
                vk::PipelineBindPoint::COMPUTE,
                pipe.layout,
                0,
                &[pipe.set],
                &[],
            );
            if cx > 0 && cy > 0 {
                d.cmd_bind_pipeline(cmd, vk::PipelineBindPoint::COMPUTE, cull_pass);
                d.cmd_dispatch(cmd, cx, cy, 1);
            }
            if queue.is_some() {
                // The split pass, in the cull pass's time: the coarse tiles' counts first.
                barrier(
                    S::COMPUTE_SHADER,
                    S::COMPUTE_SHADER,
                    A::SHADER_WRITE,
                    A::SHADER_READ | A::SHADER_WRITE,
                );
                d.cmd_bind_pipeline(cmd, vk::PipelineBindPoint::COMPUTE, split_pass);
                d.cmd_dispatch(cmd, 1, 1, 1);
            }
            if ts {
                d.cmd_write_timestamp(cmd, S::BOTTOM_OF_PIPE, queries, 1);
            }
            // The cull pass's tile lists before the pixel pass reads them (and, where the
            // frame splits its tiles, the tile queue's counts before they are read as the
            // indirect dispatches' arguments).
            barrier(
                S::COMPUTE_SHADER,
                S::COMPUTE_SHADER | S::DRAW_INDIRECT,
                A::SHADER_WRITE,
                A::SHADER_READ | A::INDIRECT_COMMAND_READ,
            );
            if ts {
                d.cmd_write_timestamp(cmd, S::TOP_OF_PIPE, queries, 2);
            }
            d.cmd_bind_pipeline(cmd, vk::PipelineBindPoint::COMPUTE, pixel_pass);
            if let Some(buf) = queue {
                // One row of workgroups a coarse tile of each list.
                d.cmd_dispatch_indirect(cmd, buf, u64::from(gpu::QUEUE_GENERAL) * 4);
                d.cmd_bind_pipeline(cmd, vk::PipelineBindPoint::COMPUTE, closed_pass);
                d.cmd_dispatch_indirect(cmd, buf, u64::from(gpu::QUEUE_CLOSED) * 4);
            } else {
                d.cmd_dispatch(cmd, gx, gy, 1);
            }
            if ts {
                d.cmd_write_timestamp(cmd, S::BOTTOM_OF_PIPE, queries, 3);
            }
            barrier(
                S::COMPUTE_SHADER,
                S::TRANSFER,
                A::SHADER_WRITE,
                A::TRANSFER_READ,
            );
            for &(src, dst, size) in reads {
                copy(src, dst, size);
            }
            barrier(S::TRANSFER, S::HOST, A::TRANSFER_WRITE, A::HOST_READ);
            d.end_command_buffer(cmd)
                .map_err(vk_error("vkEndCommandBuffer"))?;
        }
        Ok(())
    }

    /// Whether a frame timed out or the device was lost.
    pub(crate) fn lost(&self) -> Option<&str> {
        self.lost.as_deref()
    }

    /// Destroy every object.
    ///
    /// # Safety
    /// The device must be idle.
    pub(crate) unsafe fn destroy(&mut self, d: &ash::Device) {
        // SAFETY: per the caller; null handles are ignored.
        unsafe {
            for slot in &mut self.buffers {
                if let Some(mut b) = slot.take() {
                    b.destroy(d);
                }
            }
            for s in &mut self.slots {
                for r in &mut s.reads {
                    if let Some(mut m) = r.take() {
                        m.destroy(d);
                    }
                }
                d.destroy_query_pool(s.queries, None);
                d.destroy_fence(s.fence, None);
            }
            d.destroy_command_pool(self.pool, None);
        }
        self.slots.clear();
        self.pool = vk::CommandPool::null();
        self.host.forget_scene();
        self.bound = false;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Where the memory is host-visible (lavapipe) buffers are mapped directly; forced
    /// staging gives every buffer a mapped staging twin and leaves the main buffer unmapped.
    #[test]
    fn staging_is_used_when_forced_or_needed() {
        let mut gpu = Gpu::open(false, None, None, None).expect("a Vulkan device");
        let storage = vk::BufferUsageFlags::STORAGE_BUFFER;
        for force in [false, true] {
            gpu.force_staging = force;
            for dir in [Transfer::Upload, Transfer::Readback] {
                let mut b = Buffer::new(&gpu, 1000, storage, dir, "a test buffer").unwrap();
                let mapped_type = memory::plan(&gpu.memory, u32::MAX, dir).unwrap();
                let staged = force || mapped_type.staged;
                assert_eq!(b.staging.is_some(), staged, "force {force}, {dir:?}");
                assert_eq!(b.main.map.is_some(), !staged);
                assert!(b.host().map.is_some());
                let data: Vec<u8> = (0..=255).collect();
                b.host().write(&gpu.device, &data).unwrap();
                let back = b.host().read(&gpu.device, 256, |s| s.to_vec()).unwrap();
                assert_eq!(back, data);
                assert!(b.host().write(&gpu.device, &vec![0; 2000]).is_err());
                // SAFETY: never used by the GPU.
                unsafe { b.destroy(&gpu.device) };
            }
        }
    }
}
