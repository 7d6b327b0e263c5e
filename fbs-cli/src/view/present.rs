//! Presenting: the window's wgpu surface, the newest frame on it, and egui's overlay on top.
//!
//! The window's surface has a non-sRGB 8-bit format, and egui (which works in gamma space) draws
//! without dithering, so the window shows the frame's sRGB bytes as they are. A frame's CPU
//! pixels (the cpu backend, and the GPU backends' frames read back) reach the surface in one of
//! two ways:
//!
//! - *copied* ([`Presenter::upload`]), where the surface accepts copies: the pixels, fitted to
//!   the window (a reduced frame repeated nearest-neighbour) and in the surface's byte order,
//!   are written into the surface texture, and egui draws only the overlay over them. No
//!   fragment shading touches the frame, which matters on a software rasterizer: drawing a
//!   window-sized textured quad on lavapipe costs more than rendering a moving frame.
//! - *uploaded*, elsewhere: the pixels go into an `Rgba8Unorm` texture that egui draws as the
//!   window's background ([`Presenter::show_texture`]).
//!
//! A backend that renders on the window's own device ([`Presenter::shared`]: the wgpu backend)
//! hands over a texture instead, which is drawn the same way with no copy through the CPU
//! (*device*); [`Presenter::read_shown`] reads it back for a screenshot.
//!
//! The device is opened with the adapter's own limits and timestamp queries where offered, so
//! that a backend on it has what it would have on a device of its own.

use std::sync::Arc;

use fbs_core::Frame;
use winit::window::Window;

/// The frame texture's format (sRGB-encoded bytes, sampled as they are).
pub const FRAME_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8Unorm;

struct Shown {
    texture: wgpu::Texture,
    size: (u32, u32),
    id: egui::TextureId,
    filter: wgpu::FilterMode,
    /// Made here for uploads (else handed over by a backend, never written here).
    owned: bool,
}

/// The window's device, for a backend to render on.
#[derive(Clone)]
pub struct Shared {
    /// The device.
    pub device: wgpu::Device,
    /// Its queue.
    pub queue: wgpu::Queue,
    /// Its adapter.
    pub info: wgpu::AdapterInfo,
}

/// The window's device, surface and egui renderer.
pub struct Presenter {
    surface: wgpu::Surface<'static>,
    config: wgpu::SurfaceConfiguration,
    device: wgpu::Device,
    queue: wgpu::Queue,
    adapter_name: String,
    info: wgpu::AdapterInfo,
    renderer: egui_wgpu::Renderer,
    /// Whether frames are copied into the surface (else drawn from `shown`).
    copy: bool,
    /// The surface's byte order is BGRA.
    bgra: bool,
    /// The frame fitted to the surface, in its byte order (copy mode).
    image: Vec<u8>,
    /// The size `image` was fitted to.
    image_size: (u32, u32),
    shown: Option<Shown>,
}

impl Presenter {
    /// Open the window's surface on a wgpu adapter that can present to it.
    pub fn new(
        window: Arc<Window>,
        display: winit::event_loop::OwnedDisplayHandle,
    ) -> Result<Self, String> {
        let desc = wgpu::InstanceDescriptor::new_without_display_handle_from_env()
            .with_display_handle(Box::new(display));
        let instance = wgpu::Instance::new(desc);
        let size = window.inner_size();
        let surface = instance
            .create_surface(window)
            .map_err(|e| format!("cannot create the window surface: {e}"))?;
        let adapter = pollster::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions {
            power_preference: wgpu::PowerPreference::HighPerformance,
            force_fallback_adapter: false,
            compatible_surface: Some(&surface),
            apply_limit_buckets: false,
        }))
        .map_err(|e| format!("no graphics adapter can present to the window: {e}"))?;
        let mut required_features = wgpu::Features::empty();
        if adapter.features().contains(wgpu::Features::TIMESTAMP_QUERY) {
            required_features |= wgpu::Features::TIMESTAMP_QUERY;
        }
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("fbs view"),
            required_features,
            required_limits: adapter.limits(),
            ..Default::default()
        }))
        .map_err(|e| format!("cannot open the graphics device: {e}"))?;
        let caps = surface.get_capabilities(&adapter);
        let format = caps
            .formats
            .iter()
            .copied()
            .find(|f| {
                matches!(
                    f,
                    wgpu::TextureFormat::Bgra8Unorm | wgpu::TextureFormat::Rgba8Unorm
                )
            })
            .ok_or_else(|| {
                format!(
                    "the window offers no 8-bit non-sRGB format (offers {:?})",
                    caps.formats
                )
            })?;
        // Mailbox never waits for the display; FIFO is there everywhere.
        let present_mode = if caps.present_modes.contains(&wgpu::PresentMode::Mailbox) {
            wgpu::PresentMode::Mailbox
        } else if caps.present_modes.contains(&wgpu::PresentMode::Immediate) {
            wgpu::PresentMode::Immediate
        } else {
            wgpu::PresentMode::Fifo
        };
        let copy = caps.usages.contains(wgpu::TextureUsages::COPY_DST);
        let mut usage = wgpu::TextureUsages::RENDER_ATTACHMENT;
        if copy {
            usage |= wgpu::TextureUsages::COPY_DST;
        }
        let config = wgpu::SurfaceConfiguration {
            usage,
            format,
            width: size.width.max(1),
            height: size.height.max(1),
            present_mode,
            desired_maximum_frame_latency: 1,
            alpha_mode: caps.alpha_modes[0],
            view_formats: vec![],
            color_space: wgpu::SurfaceColorSpace::default(),
        };
        surface.configure(&device, &config);
        let renderer = egui_wgpu::Renderer::new(
            &device,
            format,
            egui_wgpu::RendererOptions {
                msaa_samples: 1,
                depth_stencil_format: None,
                dithering: false,
                predictable_texture_filtering: false,
            },
        );
        let info = adapter.get_info();
        Ok(Presenter {
            surface,
            config,
            device,
            queue,
            adapter_name: format!("{} ({:?})", info.name, info.backend),
            info,
            renderer,
            copy,
            bgra: format == wgpu::TextureFormat::Bgra8Unorm,
            image: Vec::new(),
            image_size: (0, 0),
            shown: None,
        })
    }

    /// The adapter presenting the window, in words.
    pub fn adapter(&self) -> &str {
        &self.adapter_name
    }

    /// The window's device, queue and adapter.
    pub fn shared(&self) -> Shared {
        Shared {
            device: self.device.clone(),
            queue: self.queue.clone(),
            info: self.info.clone(),
        }
    }

    /// Whether CPU pixels are copied into the surface (else uploaded into a texture).
    pub fn copies(&self) -> bool {
        self.copy
    }

    /// Follow a new window size.
    pub fn resize(&mut self, width: u32, height: u32) {
        if width > 0 && height > 0 && (width, height) != (self.config.width, self.config.height) {
            self.config.width = width;
            self.config.height = height;
            self.surface.configure(&self.device, &self.config);
        }
    }

    /// Whether the CPU pixels shown must be given again (after a resize, in copy mode).
    pub fn stale(&self) -> bool {
        self.copy
            && self.shown.is_none()
            && self.image_size != (self.config.width, self.config.height)
    }

    /// Show a frame's CPU pixels.
    pub fn upload(&mut self, frame: &Frame) {
        if self.copy {
            // A texture handed over before is no longer drawn.
            if let Some(old) = self.shown.take() {
                self.renderer.free_texture(&old.id);
            }
            let size = (self.config.width, self.config.height);
            fit(frame, size, self.bgra, &mut self.image);
            self.image_size = size;
            return;
        }
        let size = (frame.width, frame.height);
        if self
            .shown
            .as_ref()
            .is_none_or(|s| s.size != size || !s.owned)
        {
            let texture = self.device.create_texture(&wgpu::TextureDescriptor {
                label: Some("frame"),
                size: wgpu::Extent3d {
                    width: size.0,
                    height: size.1,
                    depth_or_array_layers: 1,
                },
                mip_level_count: 1,
                sample_count: 1,
                dimension: wgpu::TextureDimension::D2,
                format: FRAME_FORMAT,
                usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
                view_formats: &[],
            });
            self.show(texture, true);
        }
        let shown = self.shown.as_ref().expect("made above");
        self.queue.write_texture(
            wgpu::TexelCopyTextureInfo {
                texture: &shown.texture,
                mip_level: 0,
                origin: wgpu::Origin3d::ZERO,
                aspect: wgpu::TextureAspect::All,
            },
            frame.rgba.as_flattened(),
            wgpu::TexelCopyBufferLayout {
                offset: 0,
                bytes_per_row: Some(4 * size.0),
                rows_per_image: Some(size.1),
            },
            wgpu::Extent3d {
                width: size.0,
                height: size.1,
                depth_or_array_layers: 1,
            },
        );
    }

    /// Show a texture of the window's device ([`FRAME_FORMAT`], `TEXTURE_BINDING`) as the
    /// frame, from now on; it is only read here.
    pub fn show_texture(&mut self, texture: wgpu::Texture) {
        // The surface gets no copied pixels under it any more.
        self.image_size = (0, 0);
        self.show(texture, false);
    }

    fn show(&mut self, texture: wgpu::Texture, owned: bool) {
        let size = (texture.width(), texture.height());
        // Nearest at one texel per pixel keeps the bytes exact; linear smooths a reduced frame.
        let filter = if size == (self.config.width, self.config.height) {
            wgpu::FilterMode::Nearest
        } else {
            wgpu::FilterMode::Linear
        };
        let view = texture.create_view(&wgpu::TextureViewDescriptor::default());
        let id = match self.shown.take() {
            Some(old) => {
                self.renderer.update_egui_texture_from_wgpu_texture(
                    &self.device,
                    &view,
                    filter,
                    old.id,
                );
                old.id
            }
            None => self
                .renderer
                .register_native_texture(&self.device, &view, filter),
        };
        self.shown = Some(Shown {
            texture,
            size,
            id,
            filter,
            owned,
        });
    }

    /// Read the frame texture drawn now (one handed over: RGBA8, `COPY_SRC`) back as a
    /// frame's pixels (no depth and normals, no counters). Waits for the device.
    pub fn read_shown(&self) -> Result<Frame, String> {
        let s = self.shown.as_ref().ok_or("no frame texture is drawn")?;
        self.read_texture(&s.texture)
    }

    fn read_texture(&self, texture: &wgpu::Texture) -> Result<Frame, String> {
        let (w, h) = (texture.width(), texture.height());
        let pitch = (4 * w).next_multiple_of(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT);
        let buf = self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("frame read back"),
            size: pitch as u64 * h as u64,
            usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
            mapped_at_creation: false,
        });
        let mut enc = self
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("frame read back"),
            });
        enc.copy_texture_to_buffer(
            texture.as_image_copy(),
            wgpu::TexelCopyBufferInfo {
                buffer: &buf,
                layout: wgpu::TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(pitch),
                    rows_per_image: None,
                },
            },
            texture.size(),
        );
        let index = self.queue.submit([enc.finish()]);
        let (tx, rx) = std::sync::mpsc::channel();
        buf.map_async(wgpu::MapMode::Read, .., move |r| {
            let _ = tx.send(r);
        });
        self.device
            .poll(wgpu::PollType::Wait {
                submission_index: Some(index),
                timeout: Some(std::time::Duration::from_secs(60)),
            })
            .map_err(|e| format!("reading the frame back: {e}"))?;
        match rx.try_recv() {
            Ok(Ok(())) => {}
            Ok(Err(e)) => return Err(format!("reading the frame back: {e}")),
            Err(_) => return Err("reading the frame back: the map did not finish".into()),
        }
        let mut frame = Frame {
            width: w,
            height: h,
            ..Frame::default()
        };
        {
            let v = buf
                .slice(..)
                .get_mapped_range()
                .map_err(|e| format!("reading the frame back: {e}"))?;
            frame.rgba = v
                .chunks(pitch as usize)
                .flat_map(|row| row[..4 * w as usize].chunks_exact(4))
                .map(|c| [c[0], c[1], c[2], c[3]])
                .collect();
        }
        buf.unmap();
        Ok(frame)
    }

    /// The frame texture's egui id and size, once a frame was shown.
    pub fn frame_texture(&self) -> Option<(egui::TextureId, (u32, u32))> {
        self.shown.as_ref().map(|s| (s.id, s.size))
    }

    /// Refilter the frame texture after the window's size changed.
    pub fn refilter(&mut self) {
        let want = |s: &Shown| {
            if s.size == (self.config.width, self.config.height) {
                wgpu::FilterMode::Nearest
            } else {
                wgpu::FilterMode::Linear
            }
        };
        if let Some(s) = self.shown.as_ref().filter(|s| want(s) != s.filter) {
            let (texture, owned) = (s.texture.clone(), s.owned);
            self.show(texture, owned);
        }
    }

    /// Draw egui's output (the frame image and the overlay) and present it. Returns whether a
    /// frame was presented (false when the surface had none to give, e.g. a hidden window).
    pub fn draw(
        &mut self,
        ctx: &egui::Context,
        output: egui::FullOutput,
        pixels_per_point: f32,
    ) -> Result<bool, String> {
        let prims = ctx.tessellate(output.shapes, pixels_per_point);
        for (id, deltas) in output.textures_delta.set.iter() {
            for delta in deltas {
                self.renderer
                    .update_texture(&self.device, &self.queue, *id, delta);
            }
        }
        let screen = egui_wgpu::ScreenDescriptor {
            size_in_pixels: [self.config.width, self.config.height],
            pixels_per_point,
        };
        let surface_texture = match self.surface.get_current_texture() {
            wgpu::CurrentSurfaceTexture::Success(t) => t,
            wgpu::CurrentSurfaceTexture::Suboptimal(t) => {
                self.surface.configure(&self.device, &self.config);
                t
            }
            wgpu::CurrentSurfaceTexture::Outdated | wgpu::CurrentSurfaceTexture::Lost => {
                self.surface.configure(&self.device, &self.config);
                return Ok(false);
            }
            wgpu::CurrentSurfaceTexture::Timeout | wgpu::CurrentSurfaceTexture::Occluded => {
                return Ok(false)
            }
            other => return Err(format!("cannot draw the window: {other:?}")),
        };
        let mut encoder = self
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("view"),
            });
        let extra =
            self.renderer
                .update_buffers(&self.device, &self.queue, &mut encoder, &prims, &screen);
        let copied = self.copy && self.image_size == (self.config.width, self.config.height);
        if copied {
            let (w, h) = self.image_size;
            self.queue.write_texture(
                wgpu::TexelCopyTextureInfo {
                    texture: &surface_texture.texture,
                    mip_level: 0,
                    origin: wgpu::Origin3d::ZERO,
                    aspect: wgpu::TextureAspect::All,
                },
                &self.image,
                wgpu::TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(4 * w),
                    rows_per_image: Some(h),
                },
                wgpu::Extent3d {
                    width: w,
                    height: h,
                    depth_or_array_layers: 1,
                },
            );
        }
        let target = surface_texture
            .texture
            .create_view(&wgpu::TextureViewDescriptor::default());
        {
            let pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("view"),
                color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                    view: &target,
                    resolve_target: None,
                    ops: wgpu::Operations {
                        load: if copied {
                            wgpu::LoadOp::Load
                        } else {
                            wgpu::LoadOp::Clear(wgpu::Color::BLACK)
                        },
                        store: wgpu::StoreOp::Store,
                    },
                    depth_slice: None,
                })],
                depth_stencil_attachment: None,
                timestamp_writes: None,
                occlusion_query_set: None,
                multiview_mask: None,
            });
            self.renderer
                .render(&mut pass.forget_lifetime(), &prims, &screen);
        }
        self.queue
            .submit(extra.into_iter().chain(std::iter::once(encoder.finish())));
        self.queue.present(surface_texture);
        for id in &output.textures_delta.free {
            self.renderer.free_texture(id);
        }
        Ok(true)
    }
}

/// Fit a frame to a `size` window (nearest neighbour where the sizes differ) as RGBA or BGRA
/// bytes into `out`.
pub fn fit(frame: &Frame, size: (u32, u32), bgra: bool, out: &mut Vec<u8>) {
    let (w, h) = (size.0 as usize, size.1 as usize);
    let (fw, fh) = (frame.width as usize, frame.height as usize);
    out.clear();
    out.resize(w * h * 4, 0);
    if fw == 0 || fh == 0 || frame.rgba.len() != fw * fh {
        return;
    }
    let cols: Vec<usize> = (0..w).map(|x| (x * fw / w).min(fw - 1)).collect();
    for (y, row) in out.chunks_exact_mut(w * 4).enumerate() {
        let src = &frame.rgba[(y * fh / h).min(fh - 1) * fw..][..fw];
        if fw == w && !bgra {
            row.copy_from_slice(src.as_flattened());
            continue;
        }
        for (px, &x) in row.chunks_exact_mut(4).zip(&cols) {
            let p = src[x];
            px.copy_from_slice(&if bgra { [p[2], p[1], p[0], p[3]] } else { p });
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fitting_repeats_pixels_and_swaps_channels() {
        let mut f = Frame::empty(2, 1, [0, 0, 0, 255]);
        f.rgba = vec![[1, 2, 3, 255], [4, 5, 6, 255]];
        let mut out = Vec::new();
        fit(&f, (4, 2), true, &mut out);
        let px: Vec<&[u8]> = out.chunks(4).collect();
        assert_eq!(px[0], [3, 2, 1, 255]);
        assert_eq!(px[1], [3, 2, 1, 255]);
        assert_eq!(px[2], [6, 5, 4, 255]);
        assert_eq!(px[7], [6, 5, 4, 255]);
        fit(&f, (2, 1), false, &mut out);
        assert_eq!(out, [1, 2, 3, 255, 4, 5, 6, 255]);
    }
}
