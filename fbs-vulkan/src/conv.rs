//! Glue between `fbs_core::gpu`'s packing, Vulkan results and the device's limits: error
//! conversion and the checks made before anything is allocated or dispatched.

use ash::vk;
use fbs_core::gpu::PackError;
use fbs_core::RenderError;

use crate::device::Limits;
use crate::VulkanError;

/// A packing error as the `RenderError` the trait reports.
pub(crate) fn pack_error(e: PackError) -> RenderError {
    match e {
        PackError::View(v) => RenderError::View(v),
        PackError::TooManyLights(_)
        | PackError::ProgramTooDeep(_)
        | PackError::TooMany { .. }
        | PackError::NotFinite(_) => RenderError::Limit(e.to_string()),
        PackError::ShortOutput { .. } => RenderError::Backend(e.to_string()),
    }
}

/// The error of a failed Vulkan call: device loss and exhausted memory get their own kinds.
pub(crate) fn vk_error(call: &'static str) -> impl Fn(vk::Result) -> VulkanError {
    move |r| match r {
        vk::Result::ERROR_DEVICE_LOST => VulkanError::DeviceLost(format!("{call}: {r}")),
        vk::Result::ERROR_OUT_OF_DEVICE_MEMORY | vk::Result::ERROR_OUT_OF_HOST_MEMORY => {
            VulkanError::Limit(format!("{call}: {r}"))
        }
        r => VulkanError::Call {
            call,
            result: r.to_string(),
        },
    }
}

/// Check that a storage buffer of `bytes` bytes can be allocated and bound on this device.
pub(crate) fn check_storage(what: &str, bytes: u64, limits: &Limits) -> Result<(), VulkanError> {
    let range = limits.max_storage_range;
    let alloc = limits.max_allocation;
    if bytes > range || bytes > alloc {
        return Err(VulkanError::Limit(format!(
            "{what} needs {bytes} bytes, but this device allows at most {} bytes per storage \
             buffer (maxStorageBufferRange = {range}, maxMemoryAllocationSize = {alloc})",
            range.min(alloc)
        )));
    }
    Ok(())
}

/// Check that the uniform block fits.
pub(crate) fn check_uniform(bytes: u64, limits: &Limits) -> Result<(), VulkanError> {
    if bytes > limits.max_uniform_range {
        return Err(VulkanError::Limit(format!(
            "the parameter block needs {bytes} bytes; maxUniformBufferRange is {}",
            limits.max_uniform_range
        )));
    }
    Ok(())
}

/// Check the dispatch size (`gx` × `gy` workgroups) of an image.
pub(crate) fn check_dispatch(gx: u32, gy: u32, limits: &Limits) -> Result<(), VulkanError> {
    let [mx, my, _] = limits.max_group_count;
    if gx > mx || gy > my {
        return Err(VulkanError::Limit(format!(
            "the image needs {gx} x {gy} workgroups of {} x {} pixels; this device dispatches at \
             most {mx} x {my} (maxComputeWorkGroupCount)",
            fbs_core::gpu::WORKGROUP_X,
            fbs_core::gpu::WORKGROUP_Y
        )));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn limits() -> Limits {
        Limits {
            max_storage_range: 1 << 27,
            max_uniform_range: 1 << 16,
            max_group_count: [65535, 65535, 65535],
            max_group_size: [1024, 1024, 64],
            max_group_invocations: 1024,
            max_shared_memory: 32768,
            max_allocation: 1 << 30,
            max_storage_buffers: 8,
            max_uniform_buffers: 12,
        }
    }

    #[test]
    fn limits_are_errors_with_numbers() {
        let l = limits();
        assert!(check_storage("x", 1 << 27, &l).is_ok());
        let e = check_storage("the output of a 8192x8192 image", 1 << 31, &l).unwrap_err();
        assert!(matches!(e, VulkanError::Limit(_)));
        let m = e.to_string();
        assert!(
            m.contains("2147483648") && m.contains("maxStorageBufferRange = 134217728"),
            "{m}"
        );
        assert!(check_dispatch(65535, 1, &l).is_ok());
        let m = check_dispatch(65536, 1, &l).unwrap_err().to_string();
        assert!(
            m.contains("65536 x 1") && m.contains("maxComputeWorkGroupCount"),
            "{m}"
        );
        assert!(check_uniform(256, &l).is_ok());
        assert!(check_uniform(1 << 17, &l).is_err());
        assert!(matches!(
            RenderError::from(check_dispatch(1, 1 << 20, &l).unwrap_err()),
            RenderError::Limit(_)
        ));
    }

    #[test]
    fn results_map_to_kinds() {
        assert!(matches!(
            vk_error("vkQueueSubmit")(vk::Result::ERROR_DEVICE_LOST),
            VulkanError::DeviceLost(_)
        ));
        assert!(matches!(
            vk_error("vkAllocateMemory")(vk::Result::ERROR_OUT_OF_DEVICE_MEMORY),
            VulkanError::Limit(_)
        ));
        let e = vk_error("vkCreateBuffer")(vk::Result::ERROR_UNKNOWN);
        assert!(e.to_string().starts_with("vkCreateBuffer failed"), "{e}");
    }
}
