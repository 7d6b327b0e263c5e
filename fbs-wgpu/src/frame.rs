//! One frame: upload what changed, dispatch, read back, decode: the wgpu glue around the
//! plan of `fbs_core::gpu::plan` (buffer and dispatch sizes, limits, what is read back, the
//! decoding of the flags), which the Vulkan backend shares.
//!
//! Buffers live across frames and only grow, but for the coarse tile lists, which follow the
//! capacity the plan sizes from recent frames ([`plan::CoarseSizing`]: grown when a frame
//! overflowed it, and that frame rendered again; given back when it is more than
//! [`plan::SHRINK_RATIO`] times too large). The scene buffers are rewritten only when the
//! [`FlatScene`]'s stamp ([`plan::SceneStamp`]: its contents, hashed in one pass) differs
//! from that of the scene they hold; the uniform block is rewritten every frame.
//!
//! Two compute passes: the cull pass (one workgroup per coarse tile, writing the tile buffer)
//! and then the pixel pass (reading it), each with timestamp queries at its start and end
//! where the adapter has them; wgpu orders the tile buffer's writes before the reads. Where
//! the frame splits its tiles ([`fbs_core::gpu::KernelKey::split`]), the cull pass also
//! dispatches the split pass (one workgroup, writing the tile queue), the queue's header (the
//! indirect arguments) is copied into an indirect buffer that no bind group holds (a buffer
//! bound for writing cannot be a dispatch's indirect buffer in the same pass), and the pixel
//! pass is two indirect dispatches, general then closed form. The
//! frame then copies what the host needs into the readback buffer of its ring slot (up to
//! [`plan::RING`] frames in flight in [`plan::render_frames`], each mapped once it is done,
//! while the next frames run): the image (4 bytes a
//! pixel), the workgroups' counter records, and depth and normals only when they are wanted
//! ([`Host::geometry`]).
//!
//! A frame may instead leave its image on the device: [`FrameState::render`] with a target
//! texture copies the image buffer into it (one copy where a row is a multiple of 256 bytes,
//! one copy a row otherwise) and reads back only the counters, in the same frame (one record
//! per 8 × 8 pixels, an eighth of the image's bytes). Nothing of the image is mapped.

use std::sync::mpsc;
use std::time::{Duration, Instant};

use fbs_core::gpu::plan::{self, binding, Access, Binding, Flow, FramePlan, Host, BINDINGS};
use fbs_core::gpu::{self, GpuOutput};
use fbs_core::{FlatScene, Frame, RenderError, View};

use crate::conv::limits;
use crate::device::Gpu;
use crate::pipeline::Pipeline;

/// How long a frame may take before it counts as a lost device.
const FRAME_TIMEOUT: Duration = Duration::from_secs(600);

struct Buf {
    buf: wgpu::Buffer,
    cap: u64,
}

/// Make sure `slot` holds a buffer of at least `size` bytes ([`plan::buffer_size`]) that
/// `keep(cap, size)` keeps; returns whether it was replaced.
fn ensure(
    device: &wgpu::Device,
    slot: &mut Option<Buf>,
    size: u64,
    usage: wgpu::BufferUsages,
    label: &str,
    keep: impl Fn(u64, u64) -> bool,
) -> bool {
    if slot.as_ref().is_some_and(|b| keep(b.cap, size)) {
        return false;
    }
    let size = plan::buffer_size(size);
    let buf = device.create_buffer(&wgpu::BufferDescriptor {
        label: Some(label),
        size,
        usage,
        mapped_at_creation: false,
    });
    *slot = Some(Buf { buf, cap: size });
    true
}

/// The usage of a binding's buffer: how the kernel binds it and how the host fills or reads it.
fn usage(b: &Binding) -> wgpu::BufferUsages {
    use wgpu::BufferUsages as U;
    let bind = match b.access {
        Access::Uniform => U::UNIFORM,
        Access::Read | Access::ReadWrite => U::STORAGE,
    };
    bind | match b.flow {
        Flow::Scene | Flow::Frame => U::COPY_DST,
        Flow::Readback => U::COPY_SRC,
        Flow::Device => U::empty(),
        // (Its header is copied to the indirect buffer, which the bind group does not hold:
        // a buffer bound for writing cannot also be a dispatch's indirect buffer.)
        Flow::Indirect => U::COPY_SRC,
    }
}

/// Make sure the buffer of binding `b` holds `size` bytes; returns whether it was replaced.
fn ensure_binding(d: &wgpu::Device, slots: &mut [Option<Buf>], b: &Binding, size: u64) -> bool {
    let label = format!("fbs {}", b.wgsl);
    let keep = |cap, size| plan::keep_buffer(b, cap, size);
    ensure(
        d,
        &mut slots[b.binding as usize],
        size,
        usage(b),
        &label,
        keep,
    )
}

/// The timestamp queries, shared by the frames in flight (each resolves them into its own
/// slot's read-back buffer, in queue order).
struct Timestamps {
    set: wgpu::QuerySet,
    resolve: wgpu::Buffer,
    period_ns: f64,
}

/// The read-back buffers of one slot of the ring ([`plan::RING`]).
#[derive(Default)]
struct Slot {
    readback: Option<Buf>,
    timestamps: Option<wgpu::Buffer>,
}

/// The per-frame state of a [`crate::WgpuCaster`].
#[derive(Default)]
pub(crate) struct FrameState {
    /// The kernel's buffers, by binding number.
    buffers: [Option<Buf>; binding::COUNT],
    slots: [Slot; plan::RING],
    bind_group: Option<wgpu::BindGroup>,
    /// The indirect dispatch arguments of a frame that splits its tiles, copied from the tile
    /// queue's header after the cull pass.
    indirect: Option<wgpu::Buffer>,
    timestamps: Option<Timestamps>,
    /// The options, flags and uploaded scene, as every GPU backend keeps them.
    pub(crate) host: Host,
}

/// Timestamp queries per frame: the start and end of each of the two passes.
const QUERIES: u32 = 4;

/// A frame submitted and not yet collected.
pub(crate) struct Submitted {
    plan: FramePlan,
    slot: usize,
    /// What the plan reads back: binding, offset in the slot's buffer, bytes.
    reads: Vec<(Binding, u64, u64)>,
    readback_bytes: u64,
    index: wgpu::SubmissionIndex,
    /// The map callbacks' results: the readback buffer's, then the timestamps' (where read).
    mapped: mpsc::Receiver<(bool, Result<(), wgpu::BufferAsyncError>)>,
    timestamps: bool,
}

/// A [`FrameState`] with the device, the pipelines and the frames' target texture: the
/// frames of [`plan::render_one`] and [`plan::render_frames`].
pub(crate) struct Frames<'a> {
    pub(crate) state: &'a mut FrameState,
    pub(crate) gpu: &'a Gpu,
    pub(crate) pipe: &'a Pipeline,
    /// Where the image goes instead of the host (see [`FrameState::render`]).
    pub(crate) target: Option<&'a wgpu::Texture>,
}

impl FrameState {
    /// Write the scene buffers if they do not hold `scene`; returns whether a buffer was
    /// replaced (the bind group must be made again). The queue orders the writes after the
    /// frames submitted before.
    fn upload_scene(&mut self, gpu: &Gpu, scene: &FlatScene) -> Result<bool, RenderError> {
        let Some(sp) = self.host.scene_to_upload(scene, &limits(&gpu.limits))? else {
            return Ok(false);
        };
        let mut changed = false;
        for (b, data) in &sp.buffers {
            changed |= ensure_binding(&gpu.device, &mut self.buffers, b, data.len() as u64);
            if let Some(buf) = &self.buffers[b.binding as usize] {
                gpu.queue.write_buffer(&buf.buf, 0, data);
            }
        }
        self.host.uploaded(sp.stamp);
        Ok(changed)
    }

    fn ensure_timestamps(&mut self, gpu: &Gpu) {
        if gpu.timestamps && self.timestamps.is_none() {
            let d = &gpu.device;
            let set = d.create_query_set(&wgpu::QuerySetDescriptor {
                label: Some("fbs timestamps"),
                ty: wgpu::QueryType::Timestamp,
                count: QUERIES,
            });
            let resolve = d.create_buffer(&wgpu::BufferDescriptor {
                label: Some("fbs timestamp resolve"),
                size: QUERIES as u64 * 8,
                usage: wgpu::BufferUsages::QUERY_RESOLVE | wgpu::BufferUsages::COPY_SRC,
                mapped_at_creation: false,
            });
            self.timestamps = Some(Timestamps {
                set,
                resolve,
                period_ns: gpu.queue.get_timestamp_period() as f64,
            });
        }
    }

    /// Render one frame into `out` (its buffers reused), again where its coarse lists
    /// overflowed a capacity that can grow ([`plan::render_one`]). With a `target` texture
    /// (the view's size, RGBA8, `COPY_DST`) the image goes into the texture instead and `out`
    /// gets the size and counters only (empty pixels, no depth and normals). Every error
    /// leaves the state consistent for the next frame.
    pub(crate) fn render(
        &mut self,
        gpu: &Gpu,
        pipe: &Pipeline,
        scene: &FlatScene,
        view: &View,
        out: &mut Frame,
        target: Option<&wgpu::Texture>,
    ) -> Result<(), RenderError> {
        let mut frames = Frames {
            state: self,
            gpu,
            pipe,
            target,
        };
        plan::render_one(&mut frames, scene, view, out)
    }
}

impl Frames<'_> {
    /// Submit a frame (see [`plan::Pipelined::submit`]).
    fn submit_frame(
        &mut self,
        scene: &FlatScene,
        view: &View,
        slot: usize,
    ) -> Result<Submitted, RenderError> {
        let (gpu, pipe, target) = (self.gpu, self.pipe, self.target);
        let st = &mut *self.state;
        if let Some(msg) = gpu.errors.lost() {
            return Err(RenderError::DeviceLost(msg));
        }
        if let Some(t) = target {
            check_target(t, view)?;
        }
        let plan = st
            .host
            .plan(scene, view, target.is_none(), &limits(&gpu.limits))?;
        // The slot's readback buffer: what the plan reads back, one after the other, each at
        // an offset aligned for mapping.
        let mut reads: Vec<(Binding, u64, u64)> = Vec::new();
        let mut readback_bytes = 0u64;
        for (b, bytes) in plan.reads() {
            let at = readback_bytes.next_multiple_of(wgpu::MAP_ALIGNMENT);
            reads.push((b, at, bytes));
            readback_bytes = at + bytes;
        }

        let d = &gpu.device;
        let oom = d.push_error_scope(wgpu::ErrorFilter::OutOfMemory);
        let val = d.push_error_scope(wgpu::ErrorFilter::Validation);
        let made = st.record(
            gpu,
            pipe,
            scene,
            &plan,
            &reads,
            readback_bytes,
            slot,
            target,
        );
        let val_err = pollster::block_on(val.pop());
        let oom_err = pollster::block_on(oom.pop());
        let index = match (made, oom_err, val_err) {
            (Ok(index), None, None) => index,
            (made, oom, val) => {
                let e = match (made, oom) {
                    (Err(e), _) => e,
                    (Ok(_), Some(e)) => RenderError::Limit(format!("out of GPU memory: {e}")),
                    (Ok(_), None) => RenderError::Backend(format!(
                        "wgpu validation: {}",
                        val.map_or_else(String::new, |e| e.to_string())
                    )),
                };
                st.reset();
                gpu.errors.take_uncaptured();
                return Err(e);
            }
        };
        // The slot's buffers are mapped once the frame is done; collect waits for that.
        let (tx, mapped) = mpsc::channel();
        let s = &st.slots[slot];
        let readback = &s.readback.as_ref().expect("made by record").buf;
        let tx2 = tx.clone();
        readback.map_async(wgpu::MapMode::Read, 0..readback_bytes, move |r| {
            let _ = tx.send((false, r));
        });
        let timestamps = match (&st.timestamps, &s.timestamps) {
            (Some(_), Some(b)) => {
                b.map_async(wgpu::MapMode::Read, .., move |r| {
                    let _ = tx2.send((true, r));
                });
                true
            }
            _ => false,
        };
        Ok(Submitted {
            plan,
            slot,
            reads,
            readback_bytes,
            index,
            mapped,
            timestamps,
        })
    }

    /// Wait for a submitted frame and map its slot's buffers: (mapped, timestamps mapped), or
    /// the error of the wait.
    fn wait(&self, f: &Submitted) -> Result<(bool, bool), RenderError> {
        let polled = self.gpu.device.poll(wgpu::PollType::Wait {
            submission_index: Some(f.index.clone()),
            timeout: Some(FRAME_TIMEOUT),
        });
        let (mut mapped_ok, mut ts_ok) = (true, false);
        for _ in 0..1 + usize::from(f.timestamps) {
            match f.mapped.try_recv() {
                Ok((true, r)) => ts_ok = r.is_ok(),
                Ok((false, r)) => mapped_ok &= r.is_ok(),
                Err(_) => mapped_ok = false,
            }
        }
        if let Err(e) = polled {
            return Err(match e {
                wgpu::PollError::Timeout => RenderError::DeviceLost(format!(
                    "the GPU did not finish the frame within {} s",
                    FRAME_TIMEOUT.as_secs()
                )),
                e => RenderError::Backend(format!("waiting for the GPU: {e}")),
            });
        }
        Ok((mapped_ok, ts_ok))
    }

    /// Collect a submitted frame (see [`plan::Pipelined::collect`]).
    fn collect_frame(
        &mut self,
        f: Submitted,
        out: &mut Frame,
        start: Instant,
    ) -> Result<bool, RenderError> {
        let gpu = self.gpu;
        let waited = self.wait(&f);
        let st = &mut *self.state;
        let failure = match waited {
            Err(e) => Err(e),
            Ok(_) if gpu.errors.lost().is_some() => Err(RenderError::DeviceLost(
                gpu.errors.lost().unwrap_or_default(),
            )),
            Ok((false, _)) => Err(RenderError::Backend("reading the frame back failed".into())),
            Ok((true, ts_ok)) => Ok(ts_ok),
        };
        let ts_ok = match failure {
            Ok(ts_ok) => ts_ok,
            Err(e) => {
                // Start afresh next frame: buffers in an unknown (maybe still mapping) state go.
                st.reset();
                gpu.errors.take_uncaptured();
                return Err(e);
            }
        };
        let slot = &st.slots[f.slot];
        let readback = &slot.readback.as_ref().expect("made by record").buf;
        let decoded = match readback.slice(0..f.readback_bytes).get_mapped_range() {
            Ok(v) => {
                let read = |which: u32| {
                    f.reads
                        .iter()
                        .find(|r| r.0.binding == which)
                        .map(|&(_, at, bytes)| &v[at as usize..(at + bytes) as usize])
                };
                let output = GpuOutput {
                    image: read(binding::IMAGE).unwrap_or(&[]),
                    groups: read(binding::GROUPS).unwrap_or(&[]),
                    geometry: read(binding::PIXELS),
                };
                f.plan.decode(output, out)
            }
            Err(e) => Err(RenderError::Backend(format!(
                "mapping the readback buffer: {e}"
            ))),
        };
        let period_ns = st.timestamps.as_ref().map_or(1.0, |t| t.period_ns);
        let times = match (&slot.timestamps, ts_ok) {
            (Some(b), true) => b.slice(..).get_mapped_range().ok().and_then(|v| {
                let mut t = [0u64; QUERIES as usize];
                for (t, c) in t.iter_mut().zip(v.chunks_exact(8)) {
                    *t = u64::from_le_bytes(c.try_into().expect("8 bytes"));
                }
                plan::pass_times(t, period_ns, u64::MAX)
            }),
            _ => None,
        };
        readback.unmap();
        match (&slot.timestamps, ts_ok) {
            (Some(b), true) => b.unmap(),
            (Some(_), false) if f.timestamps => st.timestamps = None,
            _ => {}
        }
        let stray = gpu.errors.take_uncaptured();
        if !stray.is_empty() {
            st.reset();
            return Err(RenderError::Backend(format!("wgpu: {}", stray.join("; "))));
        }
        let again = st.host.finish(&f.plan, decoded?, &gpu.info.name)?;
        plan::set_times(out, times, start);
        Ok(again)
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
        self.submit_frame(scene, view, slot)
    }

    fn collect(
        &mut self,
        f: Submitted,
        out: &mut Frame,
        start: Instant,
    ) -> Result<bool, RenderError> {
        self.collect_frame(f, out, start)
    }

    fn abandon(&mut self, frames: Vec<Submitted>) {
        for f in frames {
            if let Ok((mapped, ts)) = self.wait(&f) {
                let s = &self.state.slots[f.slot];
                if let (true, Some(b)) = (mapped, &s.readback) {
                    b.buf.unmap();
                }
                if let (true, Some(b)) = (ts, &s.timestamps) {
                    b.unmap();
                }
            } else {
                self.state.reset();
            }
        }
    }
}

impl FrameState {
    /// Make what a frame needs (scene written where it changed, buffers of the plan's sizes,
    /// the bind group, the slot's read-back buffers), record its passes and copies, and
    /// submit them.
    #[allow(clippy::too_many_arguments)]
    fn record(
        &mut self,
        gpu: &Gpu,
        pipe: &Pipeline,
        scene: &FlatScene,
        plan: &FramePlan,
        reads: &[(Binding, u64, u64)],
        readback_bytes: u64,
        slot: usize,
        target: Option<&wgpu::Texture>,
    ) -> Result<wgpu::SubmissionIndex, RenderError> {
        let d = &gpu.device;
        let mut rebind = self.upload_scene(gpu, scene)?;
        self.ensure_timestamps(gpu);
        for (b, bytes) in plan.buffers() {
            rebind |= ensure_binding(d, &mut self.buffers, &b, bytes);
        }
        let rb_usage = wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST;
        let s = &mut self.slots[slot];
        ensure(
            d,
            &mut s.readback,
            readback_bytes,
            rb_usage,
            "fbs readback",
            |cap, size| cap >= plan::buffer_size(size),
        );
        if self.timestamps.is_some() && s.timestamps.is_none() {
            s.timestamps = Some(d.create_buffer(&wgpu::BufferDescriptor {
                label: Some("fbs timestamp readback"),
                size: QUERIES as u64 * 8,
                usage: rb_usage,
                mapped_at_creation: false,
            }));
        }
        let (Some(bufs), Some(readback)) = (
            self.buffers
                .iter()
                .map(Option::as_ref)
                .collect::<Option<Vec<&Buf>>>(),
            &s.readback,
        ) else {
            return Err(RenderError::Backend(
                "buffers missing after allocation".into(),
            ));
        };
        gpu.queue
            .write_buffer(&bufs[binding::PARAMS as usize].buf, 0, &plan.params_bytes());
        let header = u64::from(gpu::QUEUE_HEADER) * 4;
        if plan.key.split && self.indirect.is_none() {
            self.indirect = Some(d.create_buffer(&wgpu::BufferDescriptor {
                label: Some("fbs indirect dispatch"),
                size: header,
                usage: wgpu::BufferUsages::INDIRECT | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            }));
        }
        if rebind || self.bind_group.is_none() {
            let entries: Vec<wgpu::BindGroupEntry<'_>> = BINDINGS
                .iter()
                .zip(&bufs)
                .map(|(b, buf)| wgpu::BindGroupEntry {
                    binding: b.binding,
                    resource: buf.buf.as_entire_binding(),
                })
                .collect();
            self.bind_group = Some(d.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("fbs bind group"),
                layout: &pipe.layout,
                entries: &entries,
            }));
        }
        let bind_group = self.bind_group.as_ref().expect("just made");
        let ts = self.timestamps.as_ref();

        let mut enc = d.create_command_encoder(&wgpu::CommandEncoderDescriptor {
            label: Some("fbs frame"),
        });
        let passes = pipe.passes(gpu, plan.key)?;
        let indirect = self.indirect.as_ref().filter(|_| plan.key.split);
        for (k, ((entry, groups, _), pipeline)) in
            plan.dispatches().into_iter().zip(&passes).enumerate()
        {
            if let (1, Some(ind)) = (k, indirect) {
                // The cull pass's counts of the two lists become the pixel passes' dispatches.
                enc.copy_buffer_to_buffer(&bufs[binding::QUEUE as usize].buf, 0, ind, 0, header);
            }
            let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some(entry),
                timestamp_writes: ts.map(|t| wgpu::ComputePassTimestampWrites {
                    query_set: &t.set,
                    beginning_of_pass_write_index: Some(2 * k as u32),
                    end_of_pass_write_index: Some(2 * k as u32 + 1),
                }),
            });
            // A frame without perturbations has no lists to cull: its cull pass is empty
            // (its timestamps still taken, so that the pass times keep their places).
            // A frame that splits its tiles runs its pixel pass as two indirect dispatches
            // (one row of workgroups a coarse tile of each list), in one timed pass.
            if let (1, Some(ind)) = (k, indirect) {
                pass.set_bind_group(0, bind_group, &[]);
                pass.set_pipeline(pipeline);
                let general = u64::from(gpu::QUEUE_GENERAL) * 4;
                pass.dispatch_workgroups_indirect(ind, general);
                pass.set_pipeline(&passes[2]);
                pass.dispatch_workgroups_indirect(ind, u64::from(gpu::QUEUE_CLOSED) * 4);
            } else if k > 0 || plan.key.culls() {
                pass.set_bind_group(0, bind_group, &[]);
                pass.set_pipeline(pipeline);
                pass.dispatch_workgroups(groups[0], groups[1], 1);
            }
            if k == 0 && indirect.is_some() {
                // The split pass, in the cull pass's time.
                pass.set_pipeline(&passes[3]);
                pass.dispatch_workgroups(1, 1, 1);
            }
        }
        if let Some(t) = target {
            copy_image_to_texture(&mut enc, &bufs[binding::IMAGE as usize].buf, t);
        }
        for &(b, at, bytes) in reads {
            enc.copy_buffer_to_buffer(&bufs[b.binding as usize].buf, 0, &readback.buf, at, bytes);
        }
        if let (Some(t), Some(rb)) = (ts, &s.timestamps) {
            enc.resolve_query_set(&t.set, 0..QUERIES, &t.resolve, 0);
            enc.copy_buffer_to_buffer(&t.resolve, 0, rb, 0, QUERIES as u64 * 8);
        }
        Ok(gpu.queue.submit([enc.finish()]))
    }

    /// Forget every buffer: the next frame allocates and uploads everything again.
    fn reset(&mut self) {
        let mut host = self.host.clone();
        host.forget_scene();
        *self = FrameState {
            host,
            ..FrameState::default()
        };
    }
}

/// A frame's target texture must take the image as it is: the view's size, 4-byte RGBA8
/// texels, a copy destination.
fn check_target(t: &wgpu::Texture, view: &View) -> Result<(), RenderError> {
    let rgba8 = matches!(
        t.format(),
        wgpu::TextureFormat::Rgba8Unorm | wgpu::TextureFormat::Rgba8UnormSrgb
    );
    let size = (t.width(), t.height(), t.depth_or_array_layers());
    if !rgba8 || size != (view.width, view.height, 1) || t.sample_count() != 1 {
        return Err(RenderError::Backend(format!(
            "the target texture is {}x{}x{} {:?}; a {}x{} frame needs one {}x{} Rgba8Unorm layer",
            size.0,
            size.1,
            size.2,
            t.format(),
            view.width,
            view.height,
            view.width,
            view.height
        )));
    }
    if !t.usage().contains(wgpu::TextureUsages::COPY_DST) {
        return Err(RenderError::Backend(
            "the target texture is not a copy destination (COPY_DST)".into(),
        ));
    }
    Ok(())
}

/// Copy the image buffer (rows of `4 * width` bytes, packed) into `t`: in one copy where a
/// row is a multiple of [`wgpu::COPY_BYTES_PER_ROW_ALIGNMENT`], else one copy a row (a single
/// row needs no row pitch, and its offset is a multiple of the 4-byte texel).
fn copy_image_to_texture(enc: &mut wgpu::CommandEncoder, image: &wgpu::Buffer, t: &wgpu::Texture) {
    let (w, h) = (t.width(), t.height());
    let row = 4 * w;
    let one = |enc: &mut wgpu::CommandEncoder, y: u32, rows: u32, bytes_per_row| {
        enc.copy_buffer_to_texture(
            wgpu::TexelCopyBufferInfo {
                buffer: image,
                layout: wgpu::TexelCopyBufferLayout {
                    offset: y as u64 * row as u64,
                    bytes_per_row,
                    rows_per_image: None,
                },
            },
            wgpu::TexelCopyTextureInfo {
                texture: t,
                mip_level: 0,
                origin: wgpu::Origin3d { x: 0, y, z: 0 },
                aspect: wgpu::TextureAspect::All,
            },
            wgpu::Extent3d {
                width: w,
                height: rows,
                depth_or_array_layers: 1,
            },
        );
    };
    if row % wgpu::COPY_BYTES_PER_ROW_ALIGNMENT == 0 {
        one(enc, 0, h, Some(row));
    } else {
        for y in 0..h {
            one(enc, y, 1, None);
        }
    }
}
