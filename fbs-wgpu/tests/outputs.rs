//! The GPU time of each pass, where the device has timestamp queries (a method of this
//! backend's own, so not in the shared suite line). Needs a device (lavapipe will do).

use fbs_wgpu::WgpuCaster;

#[test]
fn pass_times() {
    let mut c = WgpuCaster::new().expect("a wgpu adapter (lavapipe will do)");
    let has = c.has_timestamps();
    fbs_tests::gpu::check_pass_times(&mut c, has);
}
