//! The compute pipelines: the WGSL kernel of `fbs_core::gpu` specialised for a frame's
//! [`KernelKey`], turned into one SPIR-V module by naga holding every entry point the first
//! time a frame needs it, and a pipeline per dispatched entry point (the cull pass, then the
//! general or the closed-form pixel pass) kept for the later frames of that key; one
//! descriptor set layout, pipeline layout, pipeline cache and descriptor set for all.
//!
//! [`compile`] runs `naga::front::wgsl` → `naga::valid` → `naga::back::spv` (SPIR-V 1.3 for
//! Vulkan 1.1, no debug info, only the `Shader` capability; bounds checks as wgpu has them on
//! a device with `robustBufferAccess2`: array indices clamped, out-of-bounds buffer reads zero
//! and writes dropped; workgroup memory zeroed by the driver where the device can, else by
//! naga's polyfill, as wgpu does), so both GPU backends run the same source with the same
//! semantics. It also reads from naga's module what the layout must be: the resource
//! bindings the WGSL declares (checked against [`BINDINGS`], which this backend binds), the
//! entry points' workgroup sizes and the workgroup memory the module declares (checked against
//! the device's limits before the pipelines are made).

use std::collections::HashMap;
use std::sync::Mutex;

use ash::vk;
use fbs_core::gpu::plan::{self, binding, Access};
use fbs_core::gpu::{self, KernelKey};

use crate::device::Gpu;
use crate::{vk_error, VulkanError};

/// What this backend binds: (set, binding, descriptor type), in binding order, from the
/// bindings every GPU backend shares ([`fbs_core::gpu::plan::BINDINGS`], all in set 0).
pub(crate) const BINDINGS: [(u32, u32, vk::DescriptorType); binding::COUNT] = {
    let mut out = [(0, 0, vk::DescriptorType::STORAGE_BUFFER); binding::COUNT];
    let mut i = 0;
    while i < binding::COUNT {
        let b = &plan::BINDINGS[i];
        let ty = match b.access {
            Access::Uniform => vk::DescriptorType::UNIFORM_BUFFER,
            Access::Read | Access::ReadWrite => vk::DescriptorType::STORAGE_BUFFER,
        };
        out[i] = (0, b.binding, ty);
        i += 1;
    }
    out
};

/// The kernel as SPIR-V, with what the pipeline and the limit checks need to know.
pub(crate) struct Kernel {
    /// SPIR-V words (every entry point of [`gpu::ALL_ENTRY_POINTS`]).
    pub(crate) words: Vec<u32>,
    /// Workgroup size of each entry point, in [`gpu::ALL_ENTRY_POINTS`] order.
    pub(crate) workgroups: Vec<[u32; 3]>,
    /// Bytes of workgroup memory the kernel declares.
    pub(crate) shared_bytes: u64,
    /// The resources the WGSL declares: (group, binding, descriptor type), sorted.
    pub(crate) bindings: Vec<(u32, u32, vk::DescriptorType)>,
}

/// Compile the shared WGSL kernel specialised for `key` to SPIR-V and read its interface.
/// With `native_zero_init` the workgroup variables get null initialisers (needs
/// `shaderZeroInitializeWorkgroupMemory`), else naga's polyfill zeroes them at the start of
/// the entry point. With `robust_buffers` the driver bounds buffer accesses
/// (`robustBufferAccess2`) and the kernel has no checks of its own there; else naga's checks
/// give an out-of-bounds read zero and drop an out-of-bounds write, as the driver would.
pub(crate) fn compile(
    native_zero_init: bool,
    robust_buffers: bool,
    key: KernelKey,
) -> Result<Kernel, VulkanError> {
    use naga::back::spv;
    use naga::valid::{Capabilities, ValidationFlags, Validator};

    let src = gpu::kernel_source(key);
    let module = naga::front::wgsl::parse_str(&src)
        .map_err(|e| VulkanError::Shader(e.emit_to_string(&src)))?;
    let info = Validator::new(ValidationFlags::all(), Capabilities::empty())
        .validate(&module)
        .map_err(|e| VulkanError::Shader(e.emit_to_string(&src)))?;
    let mut workgroups = Vec::new();
    for name in gpu::ALL_ENTRY_POINTS {
        let ep = module
            .entry_points
            .iter()
            .find(|e| e.name == name)
            .ok_or_else(|| VulkanError::Shader(format!("no entry point `{name}`")))?;
        if ep.stage != naga::ShaderStage::Compute {
            return Err(VulkanError::Shader(format!(
                "`{}` is not a compute entry point",
                ep.name
            )));
        }
        workgroups.push(ep.workgroup_size);
    }
    if module.entry_points.len() != gpu::ALL_ENTRY_POINTS.len() {
        return Err(VulkanError::Shader(format!(
            "the kernel has {} entry points, the Vulkan backend makes pipelines for {:?}",
            module.entry_points.len(),
            gpu::ALL_ENTRY_POINTS
        )));
    }
    let mut layouter = naga::proc::Layouter::default();
    layouter
        .update(module.to_ctx())
        .map_err(|e| VulkanError::Shader(format!("layout: {e}")))?;
    let mut bindings = Vec::new();
    let mut shared_bytes = 0u64;
    for (_, g) in module.global_variables.iter() {
        match (g.space, g.binding.as_ref()) {
            (naga::AddressSpace::WorkGroup, _) => {
                let l = &layouter[g.ty];
                shared_bytes = l.alignment.round_up(shared_bytes as u32) as u64 + l.size as u64;
            }
            (naga::AddressSpace::Uniform, Some(b)) => {
                bindings.push((b.group, b.binding, vk::DescriptorType::UNIFORM_BUFFER))
            }
            (naga::AddressSpace::Storage { .. }, Some(b)) => {
                bindings.push((b.group, b.binding, vk::DescriptorType::STORAGE_BUFFER))
            }
            (space, Some(b)) => {
                return Err(VulkanError::Shader(format!(
                    "the kernel declares a {space:?} resource at group {} binding {}, which the \
                     Vulkan backend does not bind",
                    b.group, b.binding
                )))
            }
            _ => {}
        }
    }
    bindings.sort_by_key(|&(g, b, _)| (g, b));

    // Every resource the WGSL declares goes to the set and binding this backend binds; one
    // it does not know makes naga fail (no fake bindings).
    let binding_map: spv::BindingMap = BINDINGS
        .iter()
        .map(|&(set, binding, _)| {
            (
                naga::ResourceBinding {
                    group: set,
                    binding,
                },
                spv::BindingInfo {
                    descriptor_set: set,
                    binding,
                    binding_array_size: None,
                },
            )
        })
        .collect();
    let mut caps = naga::FastHashSet::default();
    caps.insert(spv::Capability::Shader);
    let options = spv::Options {
        lang_version: (1, 3),
        flags: spv::WriterFlags::empty(),
        fake_missing_bindings: false,
        binding_map,
        capabilities: Some(caps),
        bounds_check_policies: naga::proc::BoundsCheckPolicies {
            index: naga::proc::BoundsCheckPolicy::Restrict,
            // Out-of-bounds buffer reads give zero and writes are dropped, by the driver
            // (robustBufferAccess2, as wgpu uses it where the device has it: lavapipe does)
            // or else by naga's checks.
            buffer: if robust_buffers {
                naga::proc::BoundsCheckPolicy::Unchecked
            } else {
                naga::proc::BoundsCheckPolicy::ReadZeroSkipWrite
            },
            image_load: naga::proc::BoundsCheckPolicy::Restrict,
            binding_array: naga::proc::BoundsCheckPolicy::Unchecked,
        },
        debug_info: None,
        zero_initialize_workgroup_memory: if native_zero_init {
            spv::ZeroInitializeWorkgroupMemoryMode::Native
        } else {
            spv::ZeroInitializeWorkgroupMemoryMode::Polyfill
        },
        force_loop_bounding: true,
        ..spv::Options::default()
    };
    // No pipeline options: every entry point goes into the one module.
    let words = spv::write_vec(&module, &info, &options, None)
        .map_err(|e| VulkanError::Shader(format!("SPIR-V output: {e}")))?;
    Ok(Kernel {
        words,
        workgroups,
        shared_bytes,
        bindings,
    })
}

/// Check the kernel's interface against [`BINDINGS`] and the device's limits.
pub(crate) fn check(kernel: &Kernel, gpu: &Gpu) -> Result<(), VulkanError> {
    if kernel.bindings != BINDINGS {
        return Err(VulkanError::Shader(format!(
            "the kernel declares the bindings {:?}, the Vulkan backend binds {:?}",
            kernel.bindings, BINDINGS
        )));
    }
    let l = &gpu.limits;
    let unsupported = |reason: String| VulkanError::Unsupported {
        device: gpu.info.name.clone(),
        reason,
    };
    for &[x, y, z] in &kernel.workgroups {
        if x > l.max_group_size[0] || y > l.max_group_size[1] || z > l.max_group_size[2] {
            return Err(unsupported(format!(
                "the kernel's workgroups are {x} x {y} x {z}; maxComputeWorkGroupSize is {:?}",
                l.max_group_size
            )));
        }
        if x * y * z > l.max_group_invocations {
            return Err(unsupported(format!(
                "the kernel's workgroups have {} invocations; maxComputeWorkGroupInvocations \
                 is {}",
                x * y * z,
                l.max_group_invocations
            )));
        }
    }
    if kernel.shared_bytes > l.max_shared_memory as u64 {
        return Err(unsupported(format!(
            "the kernel uses {} bytes of workgroup memory; maxComputeSharedMemorySize is {}",
            kernel.shared_bytes, l.max_shared_memory
        )));
    }
    let storage = BINDINGS
        .iter()
        .filter(|b| b.2 == vk::DescriptorType::STORAGE_BUFFER)
        .count() as u32;
    if storage > l.max_storage_buffers || l.max_uniform_buffers < 1 {
        return Err(unsupported(format!(
            "the kernel binds {storage} storage buffers and 1 uniform buffer; the device allows \
             {} and {} per stage",
            l.max_storage_buffers, l.max_uniform_buffers
        )));
    }
    Ok(())
}

/// The pipeline objects. Handles start null and are destroyed by [`Pipeline::destroy`]
/// (destroying a null handle is a no-op), so a half-built pipeline cleans up the same way.
#[derive(Default)]
pub(crate) struct Pipeline {
    pub(crate) set_layout: vk::DescriptorSetLayout,
    pub(crate) layout: vk::PipelineLayout,
    pub(crate) cache: vk::PipelineCache,
    /// Per kernel key, a pipeline per entry point of [`KernelKey::entry_points`]: the cull
    /// pass, then the pixel pass.
    variants: Mutex<HashMap<KernelKey, [vk::Pipeline; 4]>>,
    pub(crate) pool: vk::DescriptorPool,
    pub(crate) set: vk::DescriptorSet,
}

impl Pipeline {
    /// The layouts, the cache and the descriptor set, after checking the general kernel's
    /// interface against the device; the pipelines are made by [`Pipeline::passes`].
    pub(crate) fn new(gpu: &Gpu) -> Result<Pipeline, VulkanError> {
        let kernel = compile(
            gpu.zero_init_workgroup,
            gpu.robust_buffers,
            KernelKey::GENERAL,
        )?;
        check(&kernel, gpu)?;
        let mut p = Pipeline::default();
        match p.build(gpu) {
            Ok(()) => Ok(p),
            Err(e) => {
                // SAFETY: nothing made here is in use yet.
                unsafe { p.destroy(&gpu.device) };
                Err(e)
            }
        }
    }

    /// The pipelines of `key`'s frames (cull pass, pixel pass), made the first time they are
    /// asked for.
    pub(crate) fn passes(
        &self,
        gpu: &Gpu,
        key: KernelKey,
    ) -> Result<[vk::Pipeline; 4], VulkanError> {
        let mut variants = self
            .variants
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        if let Some(p) = variants.get(&key) {
            return Ok(*p);
        }
        let kernel = compile(gpu.zero_init_workgroup, gpu.robust_buffers, key)?;
        check(&kernel, gpu)?;
        let d = &gpu.device;
        let [cull, pixel] = key.entry_points();
        // The cull pass only where it is dispatched; else the pixel pass in both places.
        let mut eps = vec![if key.culls() { cull } else { pixel }, pixel];
        // The closed-form pixel pass and the split pass of a frame that splits its tiles
        // (else none: null).
        if key.split {
            eps.push(gpu::CLOSED_ENTRY_POINT);
            eps.push(gpu::SPLIT_ENTRY_POINT);
        }
        // SAFETY: valid device and create infos; the module is destroyed once the pipelines
        // are made, the pipelines recorded in `variants` (destroyed by `destroy`).
        unsafe {
            let module = d
                .create_shader_module(
                    &vk::ShaderModuleCreateInfo::default().code(&kernel.words),
                    None,
                )
                .map_err(vk_error("vkCreateShaderModule"))?;
            let names: Vec<_> = eps
                .iter()
                .map(|n| std::ffi::CString::new(*n).unwrap_or_default())
                .collect();
            let infos: Vec<_> = names
                .iter()
                .map(|name| {
                    vk::ComputePipelineCreateInfo::default()
                        .stage(
                            vk::PipelineShaderStageCreateInfo::default()
                                .stage(vk::ShaderStageFlags::COMPUTE)
                                .module(module)
                                .name(name),
                        )
                        .layout(self.layout)
                })
                .collect();
            let made = d.create_compute_pipelines(self.cache, &infos, None);
            d.destroy_shader_module(module, None);
            let made = match made {
                Ok(v) => v,
                Err((v, e)) => {
                    for p in v {
                        d.destroy_pipeline(p, None);
                    }
                    return Err(vk_error("vkCreateComputePipelines")(e));
                }
            };
            let pair = [
                made.first().copied().unwrap_or_default(),
                made.get(1).copied().unwrap_or_default(),
                made.get(2).copied().unwrap_or_default(),
                made.get(3).copied().unwrap_or_default(),
            ];
            variants.insert(key, pair);
            Ok(pair)
        }
    }

    fn build(&mut self, gpu: &Gpu) -> Result<(), VulkanError> {
        let d = &gpu.device;
        let entries: Vec<vk::DescriptorSetLayoutBinding> = BINDINGS
            .iter()
            .map(|&(_, b, ty)| {
                vk::DescriptorSetLayoutBinding::default()
                    .binding(b)
                    .descriptor_type(ty)
                    .descriptor_count(1)
                    .stage_flags(vk::ShaderStageFlags::COMPUTE)
            })
            .collect();
        // SAFETY: valid device and create infos; every handle is recorded in `self` at once
        // so that `destroy` frees it on any later error.
        unsafe {
            self.set_layout = d
                .create_descriptor_set_layout(
                    &vk::DescriptorSetLayoutCreateInfo::default().bindings(&entries),
                    None,
                )
                .map_err(vk_error("vkCreateDescriptorSetLayout"))?;
            let set_layouts = [self.set_layout];
            self.layout = d
                .create_pipeline_layout(
                    &vk::PipelineLayoutCreateInfo::default().set_layouts(&set_layouts),
                    None,
                )
                .map_err(vk_error("vkCreatePipelineLayout"))?;
            self.cache = d
                .create_pipeline_cache(&vk::PipelineCacheCreateInfo::default(), None)
                .map_err(vk_error("vkCreatePipelineCache"))?;
            let sizes = [
                vk::DescriptorPoolSize {
                    ty: vk::DescriptorType::UNIFORM_BUFFER,
                    descriptor_count: 1,
                },
                vk::DescriptorPoolSize {
                    ty: vk::DescriptorType::STORAGE_BUFFER,
                    descriptor_count: (BINDINGS.len() - 1) as u32,
                },
            ];
            self.pool = d
                .create_descriptor_pool(
                    &vk::DescriptorPoolCreateInfo::default()
                        .max_sets(1)
                        .pool_sizes(&sizes),
                    None,
                )
                .map_err(vk_error("vkCreateDescriptorPool"))?;
            self.set = d
                .allocate_descriptor_sets(
                    &vk::DescriptorSetAllocateInfo::default()
                        .descriptor_pool(self.pool)
                        .set_layouts(&set_layouts),
                )
                .map_err(vk_error("vkAllocateDescriptorSets"))?
                .into_iter()
                .next()
                .unwrap_or_default();
        }
        Ok(())
    }

    /// Point the descriptor set at `buffers` (buffer and bound range, in [`BINDINGS`] order).
    ///
    /// # Safety
    /// The set must not be in use by pending GPU work.
    pub(crate) unsafe fn bind(
        &self,
        device: &ash::Device,
        buffers: [(vk::Buffer, u64); BINDINGS.len()],
    ) {
        let infos: Vec<[vk::DescriptorBufferInfo; 1]> = buffers
            .iter()
            .map(|&(buffer, range)| {
                [vk::DescriptorBufferInfo {
                    buffer,
                    offset: 0,
                    range,
                }]
            })
            .collect();
        let writes: Vec<vk::WriteDescriptorSet> = BINDINGS
            .iter()
            .zip(&infos)
            .map(|(&(_, b, ty), info)| {
                vk::WriteDescriptorSet::default()
                    .dst_set(self.set)
                    .dst_binding(b)
                    .descriptor_type(ty)
                    .buffer_info(info)
            })
            .collect();
        // SAFETY: per the caller, the set is idle; the buffers are valid.
        unsafe { device.update_descriptor_sets(&writes, &[]) };
    }

    /// Destroy everything (the descriptor set goes with its pool).
    ///
    /// # Safety
    /// Nothing made here may be in use by pending GPU work.
    pub(crate) unsafe fn destroy(&mut self, device: &ash::Device) {
        // SAFETY: per the caller; null handles are ignored by vkDestroy*.
        unsafe {
            device.destroy_descriptor_pool(self.pool, None);
            let variants = self
                .variants
                .get_mut()
                .unwrap_or_else(std::sync::PoisonError::into_inner);
            for (_, pair) in variants.drain() {
                // (A pixel pass made for both places is destroyed once.)
                device.destroy_pipeline(pair[1], None);
                if pair[0] != pair[1] {
                    device.destroy_pipeline(pair[0], None);
                }
                device.destroy_pipeline(pair[2], None);
                device.destroy_pipeline(pair[3], None);
            }
            device.destroy_pipeline_cache(self.cache, None);
            device.destroy_pipeline_layout(self.layout, None);
            device.destroy_descriptor_set_layout(self.set_layout, None);
        }
        *self = Pipeline::default();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kernel_compiles_with_the_bindings_we_bind() {
        let k = compile(false, false, KernelKey::GENERAL).expect("the kernel compiles to SPIR-V");
        let n = compile(true, false, KernelKey::GENERAL)
            .expect("the kernel compiles with native zero-init");
        let r = compile(false, true, KernelKey::GENERAL)
            .expect("the kernel compiles without buffer bounds checks");
        assert_eq!(n.bindings, k.bindings);
        assert_ne!(n.words, k.words);
        assert_eq!(r.bindings, k.bindings);
        assert_eq!(r.workgroups, k.workgroups);
        // Without its own checks the kernel is shorter.
        assert!(
            r.words.len() < k.words.len(),
            "{} vs {}",
            r.words.len(),
            k.words.len()
        );
        assert_eq!(k.words[0], 0x0723_0203, "SPIR-V magic");
        assert_eq!(k.words[1], 0x0001_0300, "SPIR-V 1.3");
        assert_eq!(k.bindings, BINDINGS);
        assert_eq!(
            k.workgroups,
            [
                [gpu::WORKGROUP_SIZE, 1, 1],
                [gpu::WORKGROUP_X, gpu::WORKGROUP_Y, 1],
                [gpu::WORKGROUP_X, gpu::WORKGROUP_Y, 1],
                [gpu::WORKGROUP_SIZE, 1, 1]
            ]
        );
        // Every entry point is in the one module (OpEntryPoint, opcode 15).
        let eps = instructions(&k.words)
            .iter()
            .filter(|(op, _)| *op == 15)
            .count();
        assert_eq!(eps, gpu::ALL_ENTRY_POINTS.len());
        // The tile list and the tile's box and counters, well under the 16 KiB every device has.
        assert!(
            k.shared_bytes >= 4 * gpu::TILE_LIST_MAX as u64,
            "{}",
            k.shared_bytes
        );
        assert!(k.shared_bytes <= 16384, "{}", k.shared_bytes);
    }

    /// The instructions of a SPIR-V module: (opcode, operands).
    fn instructions(words: &[u32]) -> Vec<(u32, &[u32])> {
        let mut out = Vec::new();
        let mut i = 5;
        while i < words.len() {
            let (count, op) = ((words[i] >> 16) as usize, words[i] & 0xffff);
            assert!(
                count > 0 && i + count <= words.len(),
                "malformed at word {i}"
            );
            out.push((op, &words[i + 1..i + count]));
            i += count;
        }
        out
    }

    #[test]
    fn kernel_needs_only_the_shader_capability_and_no_extension() {
        // No Float64, Int64, Int16, Float16 or anything else: no device feature is needed.
        for ((native, robust), key) in [(false, false), (true, false), (false, true), (true, true)]
            .into_iter()
            .flat_map(|n| KernelKey::all().into_iter().map(move |k| (n, k)))
        {
            let k = compile(native, robust, key).unwrap();
            let ins = instructions(&k.words);
            let caps: Vec<u32> = ins
                .iter()
                .filter(|(op, _)| *op == 17)
                .map(|(_, o)| o[0])
                .collect();
            assert_eq!(caps, vec![1], "OpCapability operands (1 = Shader)");
            assert!(!ins.iter().any(|(op, _)| *op == 10), "no OpExtension");
        }
    }

    #[test]
    fn kernel_has_no_debug_info() {
        // OpSource (3), OpName (5), OpMemberName (6), OpString (7), OpLine (8) are debug info.
        for native in [false, true] {
            let k = compile(native, !native, KernelKey::GENERAL).unwrap();
            let mut i = 5;
            while i < k.words.len() {
                let (count, op) = ((k.words[i] >> 16) as usize, k.words[i] & 0xffff);
                assert!(
                    ![3, 5, 6, 7, 8].contains(&op),
                    "debug instruction {op} at word {i}"
                );
                assert!(count > 0);
                i += count;
            }
        }
    }
}
