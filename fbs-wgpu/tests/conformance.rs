//! The conformance suite (fbs-tests) for the wgpu backend: one test per case,
//! `conformance::wgpu::<case>`. It needs an adapter (lavapipe will do) and fails without one.
//! Failure images go to `target/conformance/wgpu/<case>/`.

fbs_tests::conformance_suite!(wgpu, fbs_tests::Precision::F32, || {
    fbs_wgpu::WgpuCaster::new().unwrap()
});
