//! Adapter selection: `FBS_WGPU_ADAPTER` naming no adapter is an error that lists the adapters
//! there are, and turns into `RenderError::Unavailable`. (The kernel's limits as errors are in
//! the backend suite, `conformance::wgpu::gpu_kernel_limits` and `gpu_loop_budget`.) One test
//! in its own binary, so that setting the variable cannot race another test opening a device.
//! Needs an adapter (lavapipe will do).

use fbs_core::{RayCaster, RenderError};

#[test]
fn adapter_selection() {
    let d = fbs_wgpu::describe().expect("an adapter");
    assert!(d.contains('('), "{d}");
    let c = fbs_wgpu::WgpuCaster::new().expect("the default adapter opens");
    assert_eq!(c.name(), "wgpu");
    assert!(!c.device().is_empty());
    drop(c);
    std::env::set_var(fbs_wgpu::ADAPTER_ENV, "no-such-adapter-anywhere");
    let e = fbs_wgpu::WgpuCaster::new()
        .err()
        .expect("no adapter matches");
    std::env::remove_var(fbs_wgpu::ADAPTER_ENV);
    let msg = e.to_string();
    assert!(
        msg.contains("no-such-adapter-anywhere") && msg.contains("available"),
        "{msg}"
    );
    let r: RenderError = e.into();
    assert!(matches!(r, RenderError::Unavailable { .. }));
}
