//! Sharing the wgpu backend between threads (docs/RELIABILITY.md, "Send and Sync"): a
//! `WgpuCaster` holds a wgpu device, queue, pipeline and buffers, all `Send + Sync` on native
//! targets, so the caster may move to another thread or sit behind a `Mutex`. `render` takes
//! `&mut self` (it reuses its buffers), so frames are rendered one at a time per caster.
//! Compile-time checks only: they need no GPU.

use fbs_wgpu::WgpuCaster;

fn assert_send<T: Send>() {}
fn assert_sync<T: Sync>() {}

#[test]
fn the_wgpu_backend_is_send_and_sync() {
    assert_send::<WgpuCaster>();
    assert_sync::<WgpuCaster>();
    assert_send::<std::sync::Mutex<WgpuCaster>>();
    assert_sync::<std::sync::Mutex<WgpuCaster>>();
}
