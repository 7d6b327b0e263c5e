//! The compute pipelines: the kernel of `fbs_core::gpu` compiled once into one shader module,
//! one pipeline per entry point (the cull pass, then the pixel pass), both with the same bind
//! group layout (uniform params, objects, perturbations, program, depth and normals, coarse
//! tiles, image, workgroup counters, per-term colours).

use fbs_core::gpu;
use fbs_core::gpu::plan::{Access, Binding, BINDINGS};

use crate::device::Gpu;
use crate::WgpuError;

pub(crate) struct Pipeline {
    pub(crate) layout: wgpu::BindGroupLayout,
    /// One pipeline per entry point, in [`gpu::ENTRY_POINTS`] order: the cull pass (one
    /// workgroup per coarse tile), then the pixel pass (one workgroup per tile of pixels).
    pub(crate) passes: Vec<wgpu::ComputePipeline>,
}

/// The layout entry of a binding ([`fbs_core::gpu::plan::BINDINGS`]).
fn entry(b: &Binding) -> wgpu::BindGroupLayoutEntry {
    let ty = match b.access {
        Access::Uniform => wgpu::BufferBindingType::Uniform,
        Access::Read => wgpu::BufferBindingType::Storage { read_only: true },
        Access::ReadWrite => wgpu::BufferBindingType::Storage { read_only: false },
    };
    wgpu::BindGroupLayoutEntry {
        binding: b.binding,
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
        let entries: Vec<_> = BINDINGS.iter().map(entry).collect();
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("fbs bindings"),
            entries: &entries,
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
        let passes = gpu::ENTRY_POINTS
            .iter()
            .map(|ep| make(&format!("fbs {ep}"), ep))
            .collect();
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
        Ok(Pipeline { layout, passes })
    }
}
