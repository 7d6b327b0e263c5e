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
//! differs from that of the scene they hold; the uniform block every frame. One command buffer is re-recorded per frame:
//!
//! 1. reset the four timestamp queries; a memory barrier against the previous frame's shader
//!    and transfer writes (frames are also separated by the fence wait, but the barrier makes
//!    the ordering explicit for synchronisation validation);
//! 2. copies from staging buffers (discrete GPUs), then a transfer → compute barrier;
//! 3. timestamp, the cull pass (⌈W/64⌉ × ⌈H/64⌉ workgroups, one per coarse tile, writing the
//!    tile buffer), timestamp, a compute → compute barrier (its writes before the pixel pass's
//!    reads), timestamp, the pixel pass (⌈W/8⌉ × ⌈H/8⌉ workgroups), timestamp;
//! 4. compute → host barrier (through copies into the readback staging buffers where needed)
//!    for what the host reads: the image (4 bytes a pixel), the workgroups' counter records,
//!    and depth and normals only when they are wanted ([`Host::geometry`]).
//!
//! The fence wait has a timeout: a timeout or `VK_ERROR_DEVICE_LOST` gives
//! [`RenderError::DeviceLost`], and the caster stays lost (its command buffer may still be
//! pending), failing every later frame the same way.

use std::ptr::NonNull;
use std::time::{Duration, Instant};

use ash::vk;
use fbs_core::gpu::plan::{self, binding, Access, Binding, Flow, Host, SceneStamp};
use fbs_core::gpu::GpuOutput;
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
/// ([`plan::buffer_size`]); returns whether it was replaced. The GPU must be idle (it is
/// between frames: every frame waits for its fence).
fn ensure(
    gpu: &Gpu,
    slot: &mut Option<Buffer>,
    b: &Binding,
    size: u64,
) -> Result<bool, VulkanError> {
    if slot
        .as_ref()
        .is_some_and(|buf| plan::keep_buffer(b, buf.main.size, size))
    {
        return Ok(false);
    }
    let size = plan::buffer_size(size);
    if let Some(mut old) = slot.take() {
        // SAFETY: no frame is pending between frames.
        unsafe { old.destroy(&gpu.device) };
    }
    let usage = match b.access {
        Access::Uniform => vk::BufferUsageFlags::UNIFORM_BUFFER,
        Access::Read | Access::ReadWrite => vk::BufferUsageFlags::STORAGE_BUFFER,
    };
    *slot = Some(match b.flow {
        Flow::Scene | Flow::Frame => Buffer::new(gpu, size, usage, Transfer::Upload, b.what)?,
        Flow::Readback => Buffer::new(gpu, size, usage, Transfer::Readback, b.what)?,
        Flow::Device => Buffer::device_only(gpu, size, usage, b.what)?,
    });
    Ok(true)
}

fn get(slot: &Option<Buffer>) -> Result<&Buffer, VulkanError> {
    slot.as_ref().ok_or_else(|| VulkanError::Call {
        call: "buffer allocation",
        result: "a buffer is missing after allocation".into(),
    })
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
    cmd: vk::CommandBuffer,
    fence: vk::Fence,
    queries: vk::QueryPool,
    timeout: Duration,
    /// Set when a frame timed out or the device was lost: every later frame fails.
    lost: Option<String>,
    /// The options, flags and uploaded scene, as every GPU backend keeps them.
    pub(crate) host: Host,
}

/// Timestamp queries per frame: the start and end of each of the two passes.
const QUERIES: u32 = 4;

impl FrameState {
    pub(crate) fn new(gpu: &Gpu, timeout: Duration) -> Result<FrameState, VulkanError> {
        let mut f = FrameState {
            buffers: Default::default(),
            bound: false,
            pool: vk::CommandPool::null(),
            cmd: vk::CommandBuffer::null(),
            fence: vk::Fence::null(),
            queries: vk::QueryPool::null(),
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
                f.cmd = d
                    .allocate_command_buffers(
                        &vk::CommandBufferAllocateInfo::default()
                            .command_pool(f.pool)
                            .level(vk::CommandBufferLevel::PRIMARY)
                            .command_buffer_count(1),
                    )
                    .map_err(vk_error("vkAllocateCommandBuffers"))?
                    .into_iter()
                    .next()
                    .unwrap_or_default();
                f.fence = d
                    .create_fence(&vk::FenceCreateInfo::default(), None)
                    .map_err(vk_error("vkCreateFence"))?;
                if gpu.timestamps.is_some() {
                    f.queries = d
                        .create_query_pool(
                            &vk::QueryPoolCreateInfo::default()
                                .query_type(vk::QueryType::TIMESTAMP)
                                .query_count(QUERIES),
                            None,
                        )
                        .map_err(vk_error("vkCreateQueryPool"))?;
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

    /// Write the scene buffers if they do not hold `scene` (the staging copies to record go
    /// to `copies`); returns the stamp of what was written, for once the frame has run.
    fn upload_scene(
        &mut self,
        gpu: &Gpu,
        scene: &FlatScene,
        copies: &mut Vec<(vk::Buffer, vk::Buffer, u64)>,
    ) -> Result<Option<SceneStamp>, RenderError> {
        let Some(sp) = self.host.scene_to_upload(scene, &limits(&gpu.limits))? else {
            return Ok(None);
        };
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
        Ok(Some(sp.stamp))
    }

    /// Render one frame into `out` (its buffers reused), again where its coarse lists
    /// overflowed a capacity that can grow ([`plan::render_full`]). Every error leaves the
    /// state consistent for the next frame (or, for a lost device, failing every next frame).
    pub(crate) fn render(
        &mut self,
        gpu: &Gpu,
        pipe: &Pipeline,
        scene: &FlatScene,
        view: &View,
        out: &mut Frame,
    ) -> Result<(), RenderError> {
        let start = Instant::now();
        plan::render_full(|| self.render_once(gpu, pipe, scene, view, out, start))
    }

    /// One render of a frame; true when it must be rendered again ([`Host::finish`]).
    fn render_once(
        &mut self,
        gpu: &Gpu,
        pipe: &Pipeline,
        scene: &FlatScene,
        view: &View,
        out: &mut Frame,
        start: Instant,
    ) -> Result<bool, RenderError> {
        if let Some(msg) = &self.lost {
            return Err(RenderError::DeviceLost(msg.clone()));
        }
        let plan = self.host.plan(scene, view, true, &limits(&gpu.limits))?;
        let errors_before = gpu.instance.messages.error_count();
        let messages_before = gpu.instance.messages.len();

        let d = &gpu.device;
        let mut copies = Vec::new();
        let written = self.upload_scene(gpu, scene, &mut copies)?;
        for (b, bytes) in plan.buffers() {
            if ensure(gpu, &mut self.buffers[b.binding as usize], &b, bytes)? {
                self.bound = false;
            }
        }
        let params_b = get(&self.buffers[binding::PARAMS as usize])?;
        let params = plan.params_bytes();
        params_b.host().write(d, &params)?;
        if let Some(s) = &params_b.staging {
            copies.push((s.buffer, params_b.main.buffer, params.len() as u64));
        }
        let mut set = [(vk::Buffer::null(), 0); binding::COUNT];
        for (e, slot) in set.iter_mut().zip(&self.buffers) {
            let b = get(slot)?;
            *e = (b.main.buffer, b.main.size);
        }
        if !self.bound {
            // SAFETY: no frame is pending; the buffers are valid.
            unsafe { pipe.bind(d, set) };
            self.bound = true;
        }

        let reads = plan
            .reads()
            .map(|(b, bytes)| get(&self.buffers[b.binding as usize]).map(|buf| (buf, bytes)))
            .collect::<Result<Vec<_>, _>>()?;
        let [cull, pixels] = plan.dispatches().map(|d| d.1);
        // SAFETY: the command buffer is not pending (the previous frame's fence was waited
        // for); every handle recorded is valid and lives until the fence is waited for.
        unsafe { self.record(gpu, pipe, &copies, &reads, cull, pixels) }?;
        let cmds = [self.cmd];
        let submit = [vk::SubmitInfo::default().command_buffers(&cmds)];
        // SAFETY: a recorded command buffer, an unsignalled fence.
        if let Err(e) = unsafe { d.queue_submit(gpu.queue, &submit, self.fence) } {
            let e = vk_error("vkQueueSubmit")(e);
            if let VulkanError::DeviceLost(m) = &e {
                self.lost = Some(m.clone());
            }
            return Err(e.into());
        }
        let timeout_ns = u64::try_from(self.timeout.as_nanos()).unwrap_or(u64::MAX);
        // SAFETY: a valid fence.
        match unsafe { d.wait_for_fences(&[self.fence], true, timeout_ns) } {
            Ok(()) => {}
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
                return Err(RenderError::DeviceLost(msg));
            }
        }
        // SAFETY: the fence is signalled and not in use.
        unsafe { d.reset_fences(&[self.fence]) }.map_err(vk_error("vkResetFences"))?;

        let times = match gpu.timestamps {
            Some(ts) if self.queries != vk::QueryPool::null() => {
                let mut t = [0u64; QUERIES as usize];
                // SAFETY: every query was written by the finished command buffer.
                let r = unsafe {
                    d.get_query_pool_results(
                        self.queries,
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
        let [(image, image_bytes), (groups, group_bytes), geometry @ ..] = reads.as_slice() else {
            return Err(RenderError::Backend(
                "the frame reads back neither image nor counters".into(),
            ));
        };
        let flags = image.host().read(d, *image_bytes, |img| {
            groups.host().read(d, *group_bytes, |grp| {
                let mut unpack = |geo: Option<&[u8]>| {
                    let output = GpuOutput {
                        image: img,
                        geometry: geo,
                        groups: grp,
                    };
                    plan.decode(output, out)
                };
                match geometry.first() {
                    Some((pixels, bytes)) => pixels.host().read(d, *bytes, |p| unpack(Some(p))),
                    None => Ok(unpack(None)),
                }
            })
        })????;
        if let Some(stamp) = written {
            self.host.uploaded(stamp);
        }
        let messages = &gpu.instance.messages;
        if messages.error_count() > errors_before {
            return Err(RenderError::Backend(format!(
                "Vulkan validation reported errors during the frame: {}",
                messages.since(messages_before).join("; ")
            )));
        }
        // Mesa's llvmpipe (lavapipe) silently ends loops early once an invocation group has run
        // 65535 iterations; the kernel sees that exactly, and such a frame would be wrong.
        let again = self.host.finish(&plan, flags, &gpu.info.name)?;
        plan::set_times(out, times, start);
        Ok(again)
    }

    /// Record the frame's command buffer.
    ///
    /// # Safety
    /// The command buffer must not be pending; the handles must stay valid until the frame's
    /// fence has been waited for.
    #[allow(clippy::too_many_arguments)]
    unsafe fn record(
        &self,
        gpu: &Gpu,
        pipe: &Pipeline,
        copies: &[(vk::Buffer, vk::Buffer, u64)],
        reads: &[(&Buffer, u64)],
        [cx, cy]: [u32; 2],
        [gx, gy]: [u32; 2],
    ) -> Result<(), VulkanError> {
        use vk::AccessFlags as A;
        use vk::PipelineStageFlags as S;
        let d = &gpu.device;
        let cmd = self.cmd;
        let barrier = |src: S, dst: S, sa: A, da: A| {
            let m = [vk::MemoryBarrier::default()
                .src_access_mask(sa)
                .dst_access_mask(da)];
            // SAFETY: recording into a valid command buffer.
            unsafe {
                d.cmd_pipeline_barrier(cmd, src, dst, vk::DependencyFlags::empty(), &m, &[], &[])
            };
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
            let ts = self.queries != vk::QueryPool::null();
            if ts {
                d.cmd_reset_query_pool(cmd, self.queries, 0, QUERIES);
            }
            barrier(
                S::COMPUTE_SHADER | S::TRANSFER,
                S::COMPUTE_SHADER | S::TRANSFER,
                A::SHADER_WRITE | A::TRANSFER_WRITE,
                A::SHADER_READ
                    | A::SHADER_WRITE
                    | A::UNIFORM_READ
                    | A::TRANSFER_READ
                    | A::TRANSFER_WRITE,
            );
            if !copies.is_empty() {
                for &(src, dst, size) in copies {
                    let region = [vk::BufferCopy {
                        src_offset: 0,
                        dst_offset: 0,
                        size,
                    }];
                    d.cmd_copy_buffer(cmd, src, dst, &region);
                }
                barrier(
                    S::TRANSFER,
                    S::COMPUTE_SHADER,
                    A::TRANSFER_WRITE,
                    A::SHADER_READ | A::UNIFORM_READ,
                );
            }
            if ts {
                d.cmd_write_timestamp(cmd, S::TOP_OF_PIPE, self.queries, 0);
            }
            d.cmd_bind_descriptor_sets(
                cmd,
                vk::PipelineBindPoint::COMPUTE,
                pipe.layout,
                0,
                &[pipe.set],
                &[],
            );
            d.cmd_bind_pipeline(cmd, vk::PipelineBindPoint::COMPUTE, pipe.cull);
            d.cmd_dispatch(cmd, cx, cy, 1);
            if ts {
                d.cmd_write_timestamp(cmd, S::BOTTOM_OF_PIPE, self.queries, 1);
            }
            // The cull pass's tile lists before the pixel pass reads them.
            barrier(
                S::COMPUTE_SHADER,
                S::COMPUTE_SHADER,
                A::SHADER_WRITE,
                A::SHADER_READ,
            );
            if ts {
                d.cmd_write_timestamp(cmd, S::TOP_OF_PIPE, self.queries, 2);
            }
            d.cmd_bind_pipeline(cmd, vk::PipelineBindPoint::COMPUTE, pipe.pipeline);
            d.cmd_dispatch(cmd, gx, gy, 1);
            if ts {
                d.cmd_write_timestamp(cmd, S::BOTTOM_OF_PIPE, self.queries, 3);
            }
            let staged: Vec<_> = reads
                .iter()
                .filter_map(|(b, size)| {
                    b.staging.as_ref().map(|s| (b.main.buffer, s.buffer, *size))
                })
                .collect();
            if staged.is_empty() {
                barrier(S::COMPUTE_SHADER, S::HOST, A::SHADER_WRITE, A::HOST_READ);
            } else {
                barrier(
                    S::COMPUTE_SHADER,
                    S::TRANSFER,
                    A::SHADER_WRITE,
                    A::TRANSFER_READ,
                );
                for (src, dst, size) in staged {
                    let region = [vk::BufferCopy {
                        src_offset: 0,
                        dst_offset: 0,
                        size,
                    }];
                    d.cmd_copy_buffer(cmd, src, dst, &region);
                }
                barrier(
                    S::COMPUTE_SHADER | S::TRANSFER,
                    S::HOST,
                    A::SHADER_WRITE | A::TRANSFER_WRITE,
                    A::HOST_READ,
                );
            }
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
            d.destroy_query_pool(self.queries, None);
            d.destroy_fence(self.fence, None);
            d.destroy_command_pool(self.pool, None);
        }
        self.queries = vk::QueryPool::null();
        self.fence = vk::Fence::null();
        self.pool = vk::CommandPool::null();
        self.cmd = vk::CommandBuffer::null();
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
        let mut gpu = Gpu::open(false, None, None).expect("a Vulkan device");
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
