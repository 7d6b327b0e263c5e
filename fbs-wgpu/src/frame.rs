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
//! where the adapter has them; wgpu orders the tile buffer's writes before the reads. The
//! frame then copies what the host needs into one readback buffer: the image (4 bytes a
//! pixel), the workgroups' counter records, and depth and normals only when they are wanted
//! ([`Host::geometry`]).
//!
//! A frame may instead leave its image on the device: [`FrameState::render`] with a target
//! texture copies the image buffer into it (one copy where a row is a multiple of 256 bytes,
//! one copy a row otherwise) and reads back only the counters, in the same frame (one record
//! per 8 × 8 pixels, an eighth of the image's bytes). Nothing of the image is mapped.

use std::sync::mpsc;
use std::time::{Duration, Instant};

use fbs_core::gpu::plan::{self, binding, Access, Binding, Flow, Host, BINDINGS};
use fbs_core::gpu::GpuOutput;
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

struct Timestamps {
    set: wgpu::QuerySet,
    resolve: wgpu::Buffer,
    readback: wgpu::Buffer,
    period_ns: f64,
}

/// The per-frame state of a [`crate::WgpuCaster`].
#[derive(Default)]
pub(crate) struct FrameState {
    /// The kernel's buffers, by binding number.
    buffers: [Option<Buf>; binding::COUNT],
    readback: Option<Buf>,
    bind_group: Option<wgpu::BindGroup>,
    timestamps: Option<Timestamps>,
    /// The options, flags and uploaded scene, as every GPU backend keeps them.
    pub(crate) host: Host,
}

/// Timestamp queries per frame: the start and end of each of the two passes.
const QUERIES: u32 = 4;

impl FrameState {
    /// Write the scene buffers if they do not hold `scene`; returns whether a buffer was
    /// replaced (the bind group must be made again).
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
            let readback = d.create_buffer(&wgpu::BufferDescriptor {
                label: Some("fbs timestamp readback"),
                size: QUERIES as u64 * 8,
                usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            });
            self.timestamps = Some(Timestamps {
                set,
                resolve,
                readback,
                period_ns: gpu.queue.get_timestamp_period() as f64,
            });
        }
    }

    /// Render one frame into `out` (its buffers reused), again where its coarse lists
    /// overflowed a capacity that can grow ([`plan::render_full`]). With a `target` texture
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
        let start = Instant::now();
        plan::render_full(|| self.render_once(gpu, pipe, scene, view, out, target, start))
    }

    /// One render of a frame; true when it must be rendered again ([`Host::finish`]).
    #[allow(clippy::too_many_arguments)]
    fn render_once(
        &mut self,
        gpu: &Gpu,
        pipe: &Pipeline,
        scene: &FlatScene,
        view: &View,
        out: &mut Frame,
        target: Option<&wgpu::Texture>,
        start: Instant,
    ) -> Result<bool, RenderError> {
        if let Some(msg) = gpu.errors.lost() {
            return Err(RenderError::DeviceLost(msg));
        }
        if let Some(t) = target {
            check_target(t, view)?;
        }
        let plan = self
            .host
            .plan(scene, view, target.is_none(), &limits(&gpu.limits))?;
        // The readback buffer: what the plan reads back, one after the other, each at an
        // offset aligned for mapping.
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

        let mut rebind = match self.upload_scene(gpu, scene) {
            Ok(c) => c,
            Err(e) => {
                drop(val);
                drop(oom);
                return Err(e);
            }
        };
        self.ensure_timestamps(gpu);
        for (b, bytes) in plan.buffers() {
            rebind |= ensure_binding(d, &mut self.buffers, &b, bytes);
        }
        let rb_usage = wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST;
        ensure(
            d,
            &mut self.readback,
            readback_bytes,
            rb_usage,
            "fbs readback",
            |cap, size| cap >= plan::buffer_size(size),
        );
        let (Some(bufs), Some(readback)) = (
            self.buffers
                .iter()
                .map(Option::as_ref)
                .collect::<Option<Vec<&Buf>>>(),
            &self.readback,
        ) else {
            return Err(RenderError::Backend(
                "buffers missing after allocation".into(),
            ));
        };
        gpu.queue
            .write_buffer(&bufs[binding::PARAMS as usize].buf, 0, &plan.params_bytes());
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
        let readback_buf = readback.buf.clone();
        let ts = self.timestamps.as_ref();

        let mut enc = d.create_command_encoder(&wgpu::CommandEncoderDescriptor {
            label: Some("fbs frame"),
        });
        for (k, ((entry, groups, _), pipeline)) in
            plan.dispatches().into_iter().zip(&pipe.passes).enumerate()
        {
            let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some(entry),
                timestamp_writes: ts.map(|t| wgpu::ComputePassTimestampWrites {
                    query_set: &t.set,
                    beginning_of_pass_write_index: Some(2 * k as u32),
                    end_of_pass_write_index: Some(2 * k as u32 + 1),
                }),
            });
            pass.set_bind_group(0, bind_group, &[]);
            pass.set_pipeline(pipeline);
            pass.dispatch_workgroups(groups[0], groups[1], 1);
        }
        if let Some(t) = target {
            copy_image_to_texture(&mut enc, &bufs[binding::IMAGE as usize].buf, t);
        }
        for &(b, at, bytes) in &reads {
            enc.copy_buffer_to_buffer(&bufs[b.binding as usize].buf, 0, &readback_buf, at, bytes);
        }
        if let Some(t) = ts {
            enc.resolve_query_set(&t.set, 0..QUERIES, &t.resolve, 0);
            enc.copy_buffer_to_buffer(&t.resolve, 0, &t.readback, 0, QUERIES as u64 * 8);
        }
        let index = gpu.queue.submit([enc.finish()]);

        let (tx, rx) = mpsc::channel();
        let tx2 = tx.clone();
        readback_buf.map_async(wgpu::MapMode::Read, 0..readback_bytes, move |r| {
            let _ = tx.send(("pixels", r));
        });
        let ts_buf = ts.map(|t| t.readback.clone());
        let period_ns = ts.map_or(1.0, |t| t.period_ns);
        let mut expected = 1;
        if let Some(b) = &ts_buf {
            expected += 1;
            b.map_async(wgpu::MapMode::Read, .., move |r| {
                let _ = tx2.send(("timestamps", r));
            });
        } else {
            drop(tx2);
        }
        let polled = d.poll(wgpu::PollType::Wait {
            submission_index: Some(index),
            timeout: Some(FRAME_TIMEOUT),
        });
        let val_err = pollster::block_on(val.pop());
        let oom_err = pollster::block_on(oom.pop());
        let mut mapped_ok = true;
        let mut ts_ok = false;
        for _ in 0..expected {
            match rx.try_recv() {
                Ok(("timestamps", r)) => ts_ok = r.is_ok(),
                Ok((_, r)) => mapped_ok &= r.is_ok(),
                Err(_) => mapped_ok = false,
            }
        }
        let failure = if let Err(e) = polled {
            Some(match e {
                wgpu::PollError::Timeout => RenderError::DeviceLost(format!(
                    "the GPU did not finish the frame within {} s",
                    FRAME_TIMEOUT.as_secs()
                )),
                e => RenderError::Backend(format!("waiting for the GPU: {e}")),
            })
        } else if let Some(msg) = gpu.errors.lost() {
            Some(RenderError::DeviceLost(msg))
        } else if let Some(e) = oom_err {
            Some(RenderError::Limit(format!("out of GPU memory: {e}")))
        } else if let Some(e) = val_err {
            Some(RenderError::Backend(format!("wgpu validation: {e}")))
        } else if !mapped_ok {
            Some(RenderError::Backend("reading the frame back failed".into()))
        } else {
            None
        };
        if let Some(e) = failure {
            // Start afresh next frame: buffers in an unknown (maybe still mapping) state go.
            self.reset();
            gpu.errors.take_uncaptured();
            return Err(e);
        }
        let decoded = match readback_buf.slice(0..readback_bytes).get_mapped_range() {
            Ok(v) => {
                let read = |which: u32| {
                    reads
                        .iter()
                        .find(|r| r.0.binding == which)
                        .map(|&(_, at, bytes)| &v[at as usize..(at + bytes) as usize])
                };
                let output = GpuOutput {
                    image: read(binding::IMAGE).unwrap_or(&[]),
                    groups: read(binding::GROUPS).unwrap_or(&[]),
                    geometry: read(binding::PIXELS),
                };
                plan.decode(output, out)
            }
            Err(e) => Err(RenderError::Backend(format!(
                "mapping the readback buffer: {e}"
            ))),
        };
        let times = match (&ts_buf, ts_ok) {
            (Some(b), true) => b.slice(..).get_mapped_range().ok().and_then(|v| {
                let mut t = [0u64; QUERIES as usize];
                for (t, c) in t.iter_mut().zip(v.chunks_exact(8)) {
                    *t = u64::from_le_bytes(c.try_into().expect("8 bytes"));
                }
                plan::pass_times(t, period_ns, u64::MAX)
            }),
            _ => None,
        };
        readback_buf.unmap();
        if let (Some(b), true) = (&ts_buf, ts_ok) {
            b.unmap();
        } else if ts_buf.is_some() {
            self.timestamps = None;
        }
        let stray = gpu.errors.take_uncaptured();
        if !stray.is_empty() {
            self.reset();
            return Err(RenderError::Backend(format!("wgpu: {}", stray.join("; "))));
        }
        let again = self.host.finish(&plan, decoded?, &gpu.info.name)?;
        plan::set_times(out, times, start);
        Ok(again)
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
