//! Whatever the loader accepts and `limits::check` lets through renders on the CPU backend at
//! an image size that reaches the whole pipeline: 64x64 (four by four 16x16 tiles) when the
//! input's length is even, 300x200 (partial tiles at the right and bottom edges) when it is
//! odd. One thread, epsilon at least 1e-3 so that each input stays fast. The render goes
//! through the quadtree, the tiles' cell recursion, the small cells' 1D searches, the raw
//! pointer writes into the frame and, for one-object orthographic scenes, the ray packets:
//! those are rendered a second time with packets off, and the two frames must agree bit for bit.
#![no_main]

use std::sync::{Mutex, OnceLock};

use fbs_core::{limits, load::parse_scene, FlatScene, Frame, Projection, RayCaster, View};
use fbs_cpu::{CpuCaster, Packets};
use libfuzzer_sys::fuzz_target;

fn caster() -> &'static Mutex<CpuCaster> {
    static C: OnceLock<Mutex<CpuCaster>> = OnceLock::new();
    C.get_or_init(|| Mutex::new(CpuCaster::new(Some(1)).expect("a one-thread pool")))
}

fn check_frame(frame: &Frame, w: u32, h: u32) {
    let n = w as usize * h as usize;
    assert_eq!((frame.width, frame.height), (w, h));
    assert!(frame.depth.len() == n && frame.normals.len() == n && frame.rgba.len() == n);
    for (d, nrm) in frame.depth.iter().zip(&frame.normals) {
        assert!(d.is_nan() || d.is_finite(), "depth {d}");
        assert!(
            nrm.iter().all(|v| v.is_nan() || v.is_finite()),
            "normal {nrm:?}"
        );
        assert_eq!(
            d.is_nan(),
            nrm.iter().all(|v| v.is_nan()),
            "depth {d}, normal {nrm:?}"
        );
    }
    assert_eq!(frame.stats.hit_pixels, frame.count_hits());
}

fn bits(f: &Frame) -> (Vec<u32>, Vec<[u32; 3]>, Vec<[u8; 4]>) {
    (
        f.depth.iter().map(|d| d.to_bits()).collect(),
        f.normals.iter().map(|n| n.map(f32::to_bits)).collect(),
        f.rgba.clone(),
    )
}

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let Ok(scene) = parse_scene(text, "fuzz.toml", "fuzz") else {
        return;
    };
    let flat = FlatScene::lower(&scene).expect("every scene the loader accepts lowers");
    let (width, height) = if data.len() % 2 == 0 {
        (64, 64)
    } else {
        (300, 200)
    };
    let view = View {
        width,
        height,
        camera: scene.camera,
        epsilon: scene.render.epsilon.max(1e-3),
    };
    if limits::check(&flat, &view).is_err() {
        return;
    }
    let mut c = caster().lock().unwrap();
    c.set_packets(Packets::best());
    let frame = c.render(&flat, &view).expect("a checked scene renders");
    check_frame(&frame, width, height);
    let packets = c.packets() != Packets::Off
        && flat.objects.len() == 1
        && matches!(scene.camera.projection, Projection::Orthographic);
    if packets {
        c.set_packets(Packets::Off);
        let scalar = c.render(&flat, &view).expect("a checked scene renders");
        c.set_packets(Packets::best());
        assert!(
            bits(&frame) == bits(&scalar),
            "packets and scalar frames differ"
        );
    }
});
