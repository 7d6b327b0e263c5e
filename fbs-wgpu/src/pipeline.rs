//! The compute pipelines: the kernel of `fbs_core::gpu` specialised for a frame's
//! [`KernelKey`], compiled the first time a frame needs it into one shader module and one
//! pipeline per dispatched entry point (the cull pass, then the general or the closed-form
//! pixel pass), kept for the later frames of that key; every pipeline has the same bind group
//! layout (uniform params, objects, perturbations, program, depth and normals, coarse tiles,
//! image, workgroup counters, per-term colours).

use std::collections::HashMap;
use std::sync::Mutex;

use fbs_core::gpu::plan::{Access, Binding, BINDINGS};
use fbs_core::gpu::{self, KernelKey};

use crate::device::Gpu;
use crate::WgpuError;

pub(crate) struct Pipeline {
    pub(crate) layout: wgpu::BindGroupLayout,
    pipeline_layout: wgpu::PipelineLayout,
    /// Per kernel key, one pipeline per entry point of [`KernelKey::entry_points`]: the cull
    /// pass (one workgroup per coarse tile), then the pixel pass (one workgroup per tile of
    /// pixels).
    variants: Mutex<HashMap<KernelKey, [wgpu::ComputePipeline; 4]>>,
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
    /// The bind group layout; the pipelines are made by [`Pipeline::passes`].
    pub(crate) fn new(gpu: &Gpu) -> Pipeline {
        let device = &gpu.device;
        let entries: Vec<_> = BINDINGS.iter().map(entry).collect();
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("fbs bindings"),
            entries: &entries,
        });
        let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("fbs pipeline layout"),
            bind_group_layouts: &[Some(&layout)],
            immediate_size: 0,
        });
        Pipeline {
            layout,
            pipeline_layout,
            variants: Mutex::new(HashMap::new()),
        }
    }

    /// The pipelines of `key`'s frames, made the first time they are asked for.
    pub(crate) fn passes(
        &self,
        gpu: &Gpu,
        key: KernelKey,
    ) -> Result<[wgpu::ComputePipeline; 4], WgpuError> {
        let mut variants = self
            .variants
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        if let Some(p) = variants.get(&key) {
            return Ok(p.clone());
        }
        let made = self.make(gpu, key)?;
        variants.insert(key, made.clone());
        Ok(made)
    }

    fn make(&self, gpu: &Gpu, key: KernelKey) -> Result<[wgpu::ComputePipeline; 4], WgpuError> {
        let device = &gpu.device;
        let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let src = gpu::kernel_source(key);
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("fbs raycast kernel"),
            source: wgpu::ShaderSource::Wgsl(src.into()),
        });
        let make = |entry_point: &str| {
            device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                label: Some(&format!("fbs {entry_point}")),
                layout: Some(&self.pipeline_layout),
                module: &module,
                entry_point: Some(entry_point),
                compilation_options: wgpu::PipelineCompilationOptions::default(),
                cache: None,
            })
        };
        let [cull, pixel] = key.entry_points();
        // The cull pass only where it is dispatched; else the pixel pass in both places.
        // Then the closed-form pixel pass and the split pass of a frame that splits its tiles
        // (else the pixel pass again, not dispatched).
        let general = make(pixel);
        let [closed, split] = if key.split {
            [make(gpu::CLOSED_ENTRY_POINT), make(gpu::SPLIT_ENTRY_POINT)]
        } else {
            [general.clone(), general.clone()]
        };
        let passes = [
            make(if key.culls() { cull } else { pixel }),
            general,
            closed,
            split,
        ];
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
        Ok(passes)
    }
}
