//! The compute pipeline: the kernel of `fbs_core::gpu` compiled once, with its bind group
//! layout (uniform params, objects, perturbations, program, output pixels).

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
}

pub(crate) struct Pipeline {
    pub(crate) layout: wgpu::BindGroupLayout,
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
            ],
        });
        let pl = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("fbs pipeline layout"),
            bind_group_layouts: &[Some(&layout)],
            immediate_size: 0,
        });
        let pipeline = device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some("fbs raycast"),
            layout: Some(&pl),
            module: &module,
            entry_point: Some(gpu::ENTRY_POINT),
            compilation_options: wgpu::PipelineCompilationOptions::default(),
            cache: None,
        });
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
        Ok(Pipeline { layout, pipeline })
    }
}
