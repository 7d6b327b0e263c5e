//! One frame: upload what changed, dispatch, read back, decode.
//!
//! Buffers live across frames and only grow. The scene buffers are rewritten only when the
//! [`FlatScene`] differs from the previous frame's; the uniform block is rewritten every frame.
//!
//! Two compute passes: the cull pass (one workgroup per coarse tile, writing the tile buffer)
//! and then the pixel pass (reading it), each with timestamp queries at its start and end
//! where the adapter has them; wgpu orders the tile buffer's writes before the reads. The
//! frame then copies what the host needs into one readback buffer: the image (4 bytes a
//! pixel), the workgroups' counter records, and depth and normals only when they are wanted
//! ([`FrameState::geometry`]).

use std::sync::mpsc;
use std::time::{Duration, Instant};

use fbs_core::gpu::pack::GpuStruct;
use fbs_core::gpu::{self, GpuOutput, GpuScene};
use fbs_core::{FlatScene, Frame, RenderError, View};

use crate::conv::{bytes, check_dispatch, check_storage, pack_error};
use crate::device::Gpu;
use crate::pipeline::{binding, Pipeline};

/// How long a frame may take before it counts as a lost device.
const FRAME_TIMEOUT: Duration = Duration::from_secs(600);

struct Buf {
    buf: wgpu::Buffer,
    cap: u64,
}

/// Make sure `slot` holds a buffer of at least `size` bytes; returns whether it was replaced.
fn ensure(
    device: &wgpu::Device,
    slot: &mut Option<Buf>,
    size: u64,
    usage: wgpu::BufferUsages,
    label: &str,
) -> bool {
    let size = size.max(16).next_multiple_of(16);
    if slot.as_ref().is_some_and(|b| b.cap >= size) {
        return false;
    }
    let buf = device.create_buffer(&wgpu::BufferDescriptor {
        label: Some(label),
        size,
        usage,
        mapped_at_creation: false,
    });
    *slot = Some(Buf { buf, cap: size });
    true
}

struct Timestamps {
    set: wgpu::QuerySet,
    resolve: wgpu::Buffer,
    readback: wgpu::Buffer,
    period_ns: f64,
}

/// The per-frame state of a [`crate::WgpuCaster`].
pub(crate) struct FrameState {
    params: Option<Buf>,
    objects: Option<Buf>,
    perts: Option<Buf>,
    program: Option<Buf>,
    pixels: Option<Buf>,
    tiles: Option<Buf>,
    image: Option<Buf>,
    groups: Option<Buf>,
    colors: Option<Buf>,
    readback: Option<Buf>,
    bind_group: Option<wgpu::BindGroup>,
    /// The scene in the scene buffers (None: must upload).
    uploaded: Option<FlatScene>,
    timestamps: Option<Timestamps>,
    /// OR of the pixels' `FLAG_*` bits of the last frame.
    pub(crate) last_flags: u32,
    /// Largest list capacity of a coarse tile (None: [`gpu::COARSE_LIST_MAX`]).
    pub(crate) coarse_capacity: Option<u32>,
    /// Whether frames read back depth and normals (else only the image and the counters).
    pub(crate) geometry: bool,
}

impl Default for FrameState {
    fn default() -> Self {
        FrameState {
            params: None,
            objects: None,
            perts: None,
            program: None,
            pixels: None,
            tiles: None,
            image: None,
            groups: None,
            colors: None,
            readback: None,
            bind_group: None,
            uploaded: None,
            timestamps: None,
            last_flags: 0,
            coarse_capacity: None,
            geometry: true,
        }
    }
}

/// Timestamp queries per frame: the start and end of each of the two passes.
const QUERIES: u32 = 4;

fn storage(dst: bool) -> wgpu::BufferUsages {
    let u = wgpu::BufferUsages::STORAGE;
    if dst {
        u | wgpu::BufferUsages::COPY_DST
    } else {
        u | wgpu::BufferUsages::COPY_SRC
    }
}

impl FrameState {
    fn upload_scene(&mut self, gpu: &Gpu, scene: &FlatScene) -> Result<bool, RenderError> {
        if self.uploaded.as_ref() == Some(scene) {
            return Ok(false);
        }
        self.uploaded = None;
        let packed = GpuScene::pack(scene).map_err(pack_error)?;
        let o = packed.object_words();
        let p = packed.pert_words();
        let g = packed.program_words();
        let c = packed.color_words();
        let l = &gpu.limits;
        check_storage("the object buffer", o.len() as u64 * 4, l)?;
        check_storage(
            &format!(
                "the perturbation buffer ({} perturbations)",
                packed.perts.len()
            ),
            p.len() as u64 * 4,
            l,
        )?;
        check_storage("the set-operation program", g.len() as u64 * 4, l)?;
        check_storage("the per-term colours", c.len() as u64 * 4, l)?;
        let d = &gpu.device;
        let mut changed = false;
        changed |= ensure(
            d,
            &mut self.objects,
            o.len() as u64 * 4,
            storage(true),
            "fbs objects",
        );
        changed |= ensure(
            d,
            &mut self.perts,
            p.len() as u64 * 4,
            storage(true),
            "fbs perts",
        );
        changed |= ensure(
            d,
            &mut self.program,
            g.len() as u64 * 4,
            storage(true),
            "fbs program",
        );
        changed |= ensure(
            d,
            &mut self.colors,
            c.len() as u64 * 4,
            storage(true),
            "fbs term colours",
        );
        let q = &gpu.queue;
        q.write_buffer(&self.objects.as_ref().expect("ensured").buf, 0, &bytes(&o));
        q.write_buffer(&self.perts.as_ref().expect("ensured").buf, 0, &bytes(&p));
        q.write_buffer(&self.program.as_ref().expect("ensured").buf, 0, &bytes(&g));
        q.write_buffer(&self.colors.as_ref().expect("ensured").buf, 0, &bytes(&c));
        self.uploaded = Some(scene.clone());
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

    /// Render one frame into `out` (its buffers reused). Every error leaves the state
    /// consistent for the next frame.
    pub(crate) fn render(
        &mut self,
        gpu: &Gpu,
        pipe: &Pipeline,
        scene: &FlatScene,
        view: &View,
        out: &mut Frame,
    ) -> Result<(), RenderError> {
        let start = Instant::now();
        if let Some(msg) = gpu.errors.lost() {
            return Err(RenderError::DeviceLost(msg));
        }
        let mut params = gpu::pack_params(scene, view).map_err(pack_error)?;
        if let Some(cap) = self.coarse_capacity {
            params.limit_coarse_capacity(cap);
        }
        params.set_geometry(self.geometry);
        let pixel_bytes = params.pixel_bytes();
        let image_bytes = params.image_bytes();
        let group_bytes = params.group_bytes();
        for (what, bytes) in [
            ("the depth and normals", pixel_bytes),
            ("the image", image_bytes),
            ("the workgroups' counters", group_bytes),
        ] {
            check_storage(
                &format!("{what} of a {}x{} image", view.width, view.height),
                bytes,
                &gpu.limits,
            )?;
        }
        // The readback buffer: image, counters, then depth and normals where wanted (offsets
        // aligned for mapping).
        let groups_at = image_bytes.next_multiple_of(wgpu::MAP_ALIGNMENT);
        let pixels_at = (groups_at + group_bytes).next_multiple_of(wgpu::MAP_ALIGNMENT);
        let readback_bytes = if self.geometry {
            pixels_at + pixel_bytes
        } else {
            groups_at + group_bytes
        };
        let tile_bytes = params.tile_bytes();
        check_storage(
            &format!(
                "the coarse tile lists of a {}x{} image",
                view.width, view.height
            ),
            tile_bytes,
            &gpu.limits,
        )?;
        let gx = view.width.div_ceil(gpu::WORKGROUP_X);
        let gy = view.height.div_ceil(gpu::WORKGROUP_Y);
        check_dispatch(gx, gy, &gpu.limits)?;
        let (cx, cy) = params.coarse_tiles();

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
        let uniform = wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST;
        rebind |= ensure(d, &mut self.params, PARAMS_SIZE, uniform, "fbs params");
        rebind |= ensure(
            d,
            &mut self.pixels,
            pixel_bytes,
            storage(false),
            "fbs pixels",
        );
        rebind |= ensure(
            d,
            &mut self.tiles,
            tile_bytes,
            wgpu::BufferUsages::STORAGE,
            "fbs coarse tiles",
        );
        rebind |= ensure(d, &mut self.image, image_bytes, storage(false), "fbs image");
        rebind |= ensure(
            d,
            &mut self.groups,
            group_bytes,
            storage(false),
            "fbs group counters",
        );
        let rb_usage = wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST;
        ensure(
            d,
            &mut self.readback,
            readback_bytes,
            rb_usage,
            "fbs readback",
        );
        let Some(colors) = &self.colors else {
            return Err(RenderError::Backend(
                "buffers missing after allocation".into(),
            ));
        };
        let (params_b, objects, perts, program, pixels, tiles, image, groups, readback) = match (
            &self.params,
            &self.objects,
            &self.perts,
            &self.program,
            &self.pixels,
            &self.tiles,
            &self.image,
            &self.groups,
            &self.readback,
        ) {
            (Some(a), Some(b), Some(c), Some(e), Some(f), Some(t), Some(i), Some(g), Some(r)) => {
                (a, b, c, e, f, t, i, g, r)
            }
            _ => {
                return Err(RenderError::Backend(
                    "buffers missing after allocation".into(),
                ))
            }
        };
        gpu.queue
            .write_buffer(&params_b.buf, 0, &bytes(&params.to_words()));
        if rebind || self.bind_group.is_none() {
            fn e(binding: u32, buf: &Buf) -> wgpu::BindGroupEntry<'_> {
                wgpu::BindGroupEntry {
                    binding,
                    resource: buf.buf.as_entire_binding(),
                }
            }
            self.bind_group = Some(d.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("fbs bind group"),
                layout: &pipe.layout,
                entries: &[
                    e(binding::PARAMS, params_b),
                    e(binding::OBJECTS, objects),
                    e(binding::PERTS, perts),
                    e(binding::PROGRAM, program),
                    e(binding::PIXELS, pixels),
                    e(binding::TILES, tiles),
                    e(binding::IMAGE, image),
                    e(binding::GROUPS, groups),
                    e(binding::COLORS, colors),
                ],
            }));
        }
        let bind_group = self.bind_group.as_ref().expect("just made");
        let readback_buf = readback.buf.clone();
        let ts = self.timestamps.as_ref();

        let mut enc = d.create_command_encoder(&wgpu::CommandEncoderDescriptor {
            label: Some("fbs frame"),
        });
        for (k, (label, pipeline, groups)) in [
            ("fbs cull", &pipe.cull, (cx, cy)),
            ("fbs raycast", &pipe.pipeline, (gx, gy)),
        ]
        .into_iter()
        .enumerate()
        {
            let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some(label),
                timestamp_writes: ts.map(|t| wgpu::ComputePassTimestampWrites {
                    query_set: &t.set,
                    beginning_of_pass_write_index: Some(2 * k as u32),
                    end_of_pass_write_index: Some(2 * k as u32 + 1),
                }),
            });
            pass.set_bind_group(0, bind_group, &[]);
            pass.set_pipeline(pipeline);
            pass.dispatch_workgroups(groups.0, groups.1, 1);
        }
        enc.copy_buffer_to_buffer(&image.buf, 0, &readback_buf, 0, image_bytes);
        enc.copy_buffer_to_buffer(&groups.buf, 0, &readback_buf, groups_at, group_bytes);
        if self.geometry {
            enc.copy_buffer_to_buffer(&pixels.buf, 0, &readback_buf, pixels_at, pixel_bytes);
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
                let (gs, ge) = (groups_at as usize, (groups_at + group_bytes) as usize);
                let output = GpuOutput {
                    image: &v[..image_bytes as usize],
                    groups: &v[gs..ge],
                    geometry: self.geometry.then(|| &v[pixels_at as usize..]),
                };
                gpu::unpack_frame_into(output, view.width, view.height, out).map_err(pack_error)
            }
            Err(e) => Err(RenderError::Backend(format!(
                "mapping the readback buffer: {e}"
            ))),
        };
        let times = match (&ts_buf, ts_ok) {
            (Some(b), true) => b.slice(..).get_mapped_range().ok().and_then(|v| {
                let t: Vec<u64> = v
                    .chunks_exact(8)
                    .map(|c| u64::from_le_bytes(c.try_into().expect("8 bytes")))
                    .collect();
                pass_times(&t, period_ns)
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
        let flags = decoded?;
        self.last_flags = flags;
        if flags & gpu::FLAG_LOOP_CAP != 0 {
            return Err(gpu::loop_cap_error(&gpu.info.name));
        }
        out.stats.gpu_ms = times.map(|t| t.0);
        out.stats.gpu_pass_ms = times.map(|t| t.1);
        out.stats.frame_ms = start.elapsed().as_secs_f64() * 1e3;
        Ok(())
    }

    /// Forget every buffer: the next frame allocates and uploads everything again.
    fn reset(&mut self) {
        *self = FrameState {
            coarse_capacity: self.coarse_capacity,
            geometry: self.geometry,
            ..FrameState::default()
        };
    }
}

/// The frame's GPU time and each pass's, in ms, from the four timestamps (start and end of
/// each pass; `None` where they are missing or out of order).
fn pass_times(t: &[u64], period_ns: f64) -> Option<(f64, [f64; 2])> {
    let [a0, a1, b0, b1] = *t.get(..4)? else {
        return None;
    };
    let ok = a0 != 0 && a0 <= a1 && a1 <= b0 && b0 <= b1;
    let ms = |d: u64| d as f64 * period_ns / 1e6;
    ok.then(|| (ms(b1 - a0), [ms(a1 - a0), ms(b1 - b0)]))
}

const PARAMS_SIZE: u64 = <gpu::GpuParams as GpuStruct>::SIZE as u64;
