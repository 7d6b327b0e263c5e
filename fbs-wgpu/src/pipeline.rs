//! The compute pipelines: the kernel of `fbs_core::gpu` compiled once into one shader module,
//! one pipeline per entry point (the cull pass, then the pixel pass), both with the same bind
//! group layout (uniform params, objects, perturbations, program, depth and normals, coarse
//! tiles, image, workgroup counters, per-term colours).

use fbs_core::gpu;

use crate::device::Gpu;
use crate::WgpuError;

/// Binding numbers, as in `layout.wgsl`.
pub(crate) mod binding {
    pub const PARAMS: u32 = 0;
    pub const OBJECTS: u32 = 1;
    pub const PERTS: u32 = 2;
    pub const PROGRAM: u32 = 3;
    pub const PIXELS: u32 = 4;
    pub const TILES: u32 = 5;
    pub const IMAGE: u32 = 6;
    pub const GROUPS: u32 = 7;
    pub const COLORS: u32 = 8;
}

pub(crate) struct Pipeline {
    pub(crate) layout: wgpu::BindGroupLayout,
    /// The cull pass ([`gpu::CULL_ENTRY_POINT`]): one workgroup per coarse tile.
    pub(crate) cull: wgpu::ComputePipeline,
    /// The pixel pass ([`gpu::ENTRY_POINT`]): one workgroup per tile of pixels.
    pub(crate) pipeline: wgpu::ComputePipeline,
}

fn entry(binding: u32, ty: wgpu::BufferBindingType) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::COMPUTE,
        ty: wgpu::BindingType::Buffer {
            ty,
            has_dynamic_offset: false,
            min_binding_size: None,
        },
        count: None,
    }
}

impl Pipeline {
    pub(crate) fn new(gpu: &Gpu) -> Result<Pipeline, WgpuError> {
        let device = &gpu.device;
        let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let src = gpu::kernel_source();
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("fbs raycast kernel"),
            source: wgpu::ShaderSource::Wgsl(src.into()),
        });
        let ro = wgpu::BufferBindingType::Storage { read_only: true };
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("fbs bindings"),
            entries: &[
                entry(binding::PARAMS, wgpu::BufferBindingType::Uniform),
                entry(binding::OBJECTS, ro),
                entry(binding::PERTS, ro),
                entry(binding::PROGRAM, ro),
                entry(
                    binding::PIXELS,
                    wgpu::BufferBindingType::Storage { read_only: false },
                ),
                entry(
                    binding::TILES,
                    wgpu::BufferBindingType::Storage { read_only: false },
                ),
                entry(
                    binding::IMAGE,
                    wgpu::BufferBindingType::Storage { read_only: false },
                ),
                entry(
                    binding::GROUPS,
                    wgpu::BufferBindingType::Storage { read_only: false },
                ),
                entry(binding::COLORS, ro),
            ],
        });
        let pl = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("fbs pipeline layout"),
            bind_group_layouts: &[Some(&layout)],
            immediate_size: 0,
        });
        let make = |label: &str, entry_point: &str| {
            device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                label: Some(label),
                layout: Some(&pl),
                module: &module,
                entry_point: Some(entry_point),
                compilation_options: wgpu::PipelineCompilationOptions::default(),
                cache: None,
            })
        };
        let cull = make("fbs cull", gpu::CULL_ENTRY_POINT);
        let pipeline = make("fbs raycast", gpu::ENTRY_POINT);
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(WgpuError::Pipeline(e.to_string()));
        }
        let info = pollster::block_on(module.get_compilation_info());
        let errors: Vec<String> = info
            .messages
            .iter()
            .filter(|m| m.message_type == wgpu::CompilationMessageType::Error)
            .map(|m| m.message.clone())
            .collect();
        if !errors.is_empty() {
            return Err(WgpuError::Pipeline(errors.join("\n")));
        }
        Ok(Pipeline {
            layout,
            cull,
            pipeline,
        })
    }
}
