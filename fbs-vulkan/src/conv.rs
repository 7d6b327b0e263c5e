//! Glue between `fbs_core::gpu`'s plan, Vulkan results and the device's limits: the error
//! of a failed call, and the limits a frame is checked against before anything is allocated
//! or dispatched, as plain numbers.

use ash::vk;
use fbs_core::gpu::plan;

use crate::device::Limits;
use crate::VulkanError;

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

/// The device's limits that a frame is checked against
/// ([`fbs_core::gpu::plan::FramePlan::check`]).
pub(crate) fn limits(l: &Limits) -> plan::Limits {
    let (range, alloc) = (l.max_storage_range, l.max_allocation);
    let [mx, my, _] = l.max_group_count;
    plan::Limits {
        device: "device",
        max_storage: range.min(alloc),
        storage_names: format!(
            "maxStorageBufferRange = {range}, maxMemoryAllocationSize = {alloc}"
        ),
        max_uniform: l.max_uniform_range,
        uniform_name: "maxUniformBufferRange",
        max_groups: [mx, my],
        groups_name: "maxComputeWorkGroupCount",
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn limits_table() -> Limits {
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
    fn the_device_limits_name_vulkan_fields() {
        let mut t = limits_table();
        t.max_allocation = 1 << 26;
        let l = limits(&t);
        assert_eq!((l.max_storage, l.max_uniform), (1 << 26, 1 << 16));
        assert_eq!(l.max_groups, [65535, 65535]);
        let m = l
            .check_storage("the image", 1 << 27)
            .unwrap_err()
            .to_string();
        assert!(
            m.contains("this device allows at most 67108864 bytes")
                && m.contains("maxStorageBufferRange = 134217728")
                && m.contains("maxMemoryAllocationSize = 67108864"),
            "{m}"
        );
        let m = l.check_uniform(1 << 17).unwrap_err().to_string();
        assert!(m.contains("maxUniformBufferRange"), "{m}");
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
