//! The backend suite (fbs-tests) for the wgpu backend: one test per conformance case,
//! `conformance::wgpu::<case>`, `render_into`, the animated examples, `Send + Sync`, and the
//! GPU kernel's lists, overflow flags and limits (`conformance::wgpu::gpu_*`). It needs an
//! adapter (lavapipe will do) and fails without one. Failure images go to
//! `target/conformance/wgpu/<case>/`.

fbs_tests::backend_suite!(
    wgpu,
    fbs_tests::Precision::F32,
    || fbs_wgpu::WgpuCaster::new().unwrap(),
    gpu
);
