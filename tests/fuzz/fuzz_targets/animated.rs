//! The animated loader on arbitrary text: `parse_animated`, then the scene at several times
//! (0, inside, at and past the end of the animation, negative): never a panic or a hang; every
//! scene it gives lowers, and the one halfway through renders at 64x64 (four by four
//! tiles) when it passes `limits::check` (CPU backend, one thread, epsilon at least 1e-3).
#![no_main]

use std::sync::{Mutex, OnceLock};

use fbs_core::{limits, load::parse_animated, FlatScene, RayCaster, View};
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
    let Ok(anim) = parse_animated(text, "fuzz.toml", "fuzz") else {
        return;
    };
    let d = anim.duration();
    assert!(d.is_finite() && d >= 0.0, "duration {d}");
    for t in [0.0, 0.37 * d, 0.5 * d, d, 2.0 * d + 1.0, -1.0, f64::NAN] {
        let Ok(scene) = anim.at(t) else { continue };
        assert!(t.is_finite());
        let flat = FlatScene::lower(&scene).expect("every scene the loader gives lowers");
        if t != 0.5 * d {
            continue;
        }
        let view = View {
            width: 64,
            height: 64,
            camera: scene.camera,
            epsilon: scene.render.epsilon.max(1e-3),
        };
        if limits::check(&flat, &view).is_err() {
            continue;
        }
        let frame = caster()
            .lock()
            .unwrap()
            .render(&flat, &view)
            .expect("a checked scene renders");
        assert_eq!(frame.rgba.len(), 64 * 64);
        assert_eq!(frame.stats.hit_pixels, frame.count_hits());
    }
});
