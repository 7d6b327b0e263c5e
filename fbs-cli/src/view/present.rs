//! Presenting: the window's wgpu surface, the texture that holds the newest frame, and egui
//! drawing that texture under the overlay.
//!
//! The frame texture is `Rgba8Unorm` holding sRGB-encoded bytes, drawn by egui (which works in
//! gamma space and is given a non-sRGB surface format) without dithering, so the window shows
//! the frame's bytes as they are. The texture is registered with egui as a native texture:
//! [`Presenter::upload`] fills it from a frame's CPU pixels (the cpu backend, and the GPU
//! backends' frames read back); a backend that renders on the window's own device would hand
//! its texture to [`Presenter::show_texture`] instead, with no copy through the CPU.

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
}

/// The window's device, surface and egui renderer.
pub struct Presenter {
    surface: wgpu::Surface<'static>,
    config: wgpu::SurfaceConfiguration,
    device: wgpu::Device,
    queue: wgpu::Queue,
    adapter_name: String,
    renderer: egui_wgpu::Renderer,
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
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("fbs view"),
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
        let config = wgpu::SurfaceConfiguration {
            usage: wgpu::TextureUsages::RENDER_ATTACHMENT,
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
                predictable_texture_filtering: true,
            },
        );
        let info = adapter.get_info();
        Ok(Presenter {
            surface,
            config,
            device,
            queue,
            adapter_name: format!("{} ({:?})", info.name, info.backend),
            renderer,
            shown: None,
        })
    }

    /// The adapter presenting the window, in words.
    pub fn adapter(&self) -> &str {
        &self.adapter_name
    }

    /// Follow a new window size.
    pub fn resize(&mut self, width: u32, height: u32) {
        if width > 0 && height > 0 && (width, height) != (self.config.width, self.config.height) {
            self.config.width = width;
            self.config.height = height;
            self.surface.configure(&self.device, &self.config);
        }
    }

    /// Show a frame's CPU pixels: copy them into the frame texture.
    pub fn upload(&mut self, frame: &Frame) {
        let size = (frame.width, frame.height);
        if self.shown.as_ref().is_none_or(|s| s.size != size) {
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
            self.show_texture(texture);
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
    /// frame, from now on.
    pub fn show_texture(&mut self, texture: wgpu::Texture) {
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
        });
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
            let texture = s.texture.clone();
            self.show_texture(texture);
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
                        load: wgpu::LoadOp::Clear(wgpu::Color::BLACK),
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
