//! Whatever the loader accepts lowers, passes or is refused by `limits::check`, and renders at
//! 4x3 on the CPU backend (one thread, epsilon at least 1e-3 so that each input stays fast)
//! without a panic, with a frame of the right size and only finite or NaN values.
#![no_main]

use std::sync::{Mutex, OnceLock};

use fbs_core::{limits, load::parse_scene, FlatScene, RayCaster, View};
use fbs_cpu::CpuCaster;
use libfuzzer_sys::fuzz_target;

fn caster() -> &'static Mutex<CpuCaster> {
    static C: OnceLock<Mutex<CpuCaster>> = OnceLock::new();
    C.get_or_init(|| Mutex::new(CpuCaster::new(Some(1)).expect("a one-thread pool")))
}

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let Ok(scene) = parse_scene(text, "fuzz.toml", "fuzz") else {
        return;
    };
    let flat = FlatScene::lower(&scene).expect("every scene the loader accepts lowers");
    assert!(!flat.program.is_empty() && flat.stack_depth >= 1);
    let view = View {
        width: 4,
        height: 3,
        camera: scene.camera,
        epsilon: scene.render.epsilon.max(1e-3),
    };
    if limits::check(&flat, &view).is_err() {
        return;
    }
    let frame = caster()
        .lock()
        .unwrap()
        .render(&flat, &view)
        .expect("a checked scene renders");
    assert_eq!((frame.width, frame.height), (4, 3));
    assert!(frame.depth.len() == 12 && frame.normals.len() == 12 && frame.rgba.len() == 12);
    for (d, n) in frame.depth.iter().zip(&frame.normals) {
        assert!(d.is_nan() || d.is_finite(), "depth {d}");
        assert!(
            n.iter().all(|v| v.is_nan() || v.is_finite()),
            "normal {n:?}"
        );
        assert!(
            !d.is_nan() || n.iter().all(|v| v.is_nan()),
            "a miss with a normal"
        );
    }
    assert_eq!(frame.stats.hit_pixels, frame.count_hits());
});
