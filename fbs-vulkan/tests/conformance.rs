//! The conformance suite (fbs-tests) for the Vulkan backend, with the Khronos validation layer
//! on: one test per case, `conformance::vulkan::<case>`. It needs a Vulkan driver (lavapipe
//! will do) and the validation layer, and fails without them. A frame during which the layer
//! reports an error fails its case (the backend returns an error). Failure images go to
//! `target/conformance/vulkan/<case>/`.

fbs_tests::conformance_suite!(vulkan, fbs_tests::Precision::F32, || {
    fbs_vulkan::VulkanCaster::new_validated().unwrap()
});
