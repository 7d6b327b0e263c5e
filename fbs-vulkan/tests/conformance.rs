//! The backend suite (fbs-tests) for the Vulkan backend, with the Khronos validation layer on:
//! one test per conformance case, `conformance::vulkan::<case>`, `render_into`, the animated
//! examples, `Send + Sync`, and the GPU kernel's lists, overflow flags and limits
//! (`conformance::vulkan::gpu_*`). It needs a Vulkan driver (lavapipe will do) and the
//! validation layer, and fails without them. A frame during which the layer reports an error
//! fails its test (the backend returns an error). Failure images go to
//! `target/conformance/vulkan/<case>/`.

fbs_tests::backend_suite!(
    vulkan,
    fbs_tests::Precision::F32,
    || fbs_vulkan::VulkanCaster::new_validated().unwrap(),
    gpu
);
