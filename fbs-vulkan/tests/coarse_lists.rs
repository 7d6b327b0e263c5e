//! The GPU suite's list checks (fbs-tests `gpu`) on the Vulkan backend's discrete-GPU path
//! too (device buffers through staging buffers and copies), with the cull → pixel pass
//! barrier satisfying synchronisation validation: the layer reports nothing, with and without
//! staging. Needs a Vulkan driver (lavapipe will do) and `VK_LAYER_KHRONOS_validation`.

use fbs_vulkan::{VulkanCaster, VulkanOptions};

#[test]
fn coarse_lists_are_exact_and_validate_clean() {
    for force_staging in [false, true] {
        let c = VulkanCaster::with_options(VulkanOptions {
            validation: true,
            force_staging,
            ..VulkanOptions::from_env()
        })
        .expect("a Vulkan device with VK_LAYER_KHRONOS_validation");
        let mut g = fbs_tests::gpu_probe!(c);
        fbs_tests::gpu::check_coarse_lists(&mut g);
        fbs_tests::gpu::check_coarse_regrow(&mut g);
        fbs_tests::gpu::check_coarse_overflow(&mut g);
        fbs_tests::gpu::check_tile_overflow(&mut g);
        let m = g.caster.close();
        assert!(
            m.is_empty(),
            "validation (staging {force_staging}):\n{}",
            m.join("\n")
        );
    }
}
