//! What a frame reads back: with depth and normals (the default) and with the image alone
//! (`RayCaster::set_geometry(false)`), the same image and the same counters, summed on the GPU
//! per workgroup; and the GPU time of each pass where the adapter has timestamp queries.
//! Needs an adapter (lavapipe will do).

use fbs_core::model::{Camera, Projection};
use fbs_core::{builtin, FlatScene, Frame, RayCaster, View};
use fbs_wgpu::WgpuCaster;

fn views() -> Vec<View> {
    // Sizes that are not multiples of a workgroup (8) or a coarse tile (64).
    let mut persp = View::new(77, 45);
    persp.camera = Camera {
        projection: Projection::Perspective {
            eye: fbs_core::glam::DVec3::new(1.6, 0.9, 2.4),
            target: fbs_core::glam::DVec3::ZERO,
            up: fbs_core::glam::DVec3::Y,
            fov_y: 40.0,
        },
    };
    vec![View::new(70, 9), persp]
}

fn check(c: &mut WgpuCaster) {
    for (scene, view) in [builtin::paper(64), builtin::bumps(16)]
        .into_iter()
        .flat_map(|s| views().into_iter().map(move |v| (s.clone(), v)))
    {
        let s = FlatScene::lower(&scene).unwrap();
        let what = format!("{} {}x{}", scene.name, view.width, view.height);
        c.set_geometry(true);
        let full = c.render(&s, &view).unwrap();
        let n = view.pixels();
        assert_eq!((full.depth.len(), full.normals.len()), (n, n), "{what}");
        // The hits summed by the workgroups are the pixels with a depth.
        assert_eq!(full.stats.hit_pixels, full.count_hits(), "{what}: hits");
        assert!(full.stats.hit_pixels > 0, "{what}: no hits");
        assert!(full.stats.cell_tests >= n as u64, "{what}: cells");
        c.set_geometry(false);
        let mut image = Frame::default();
        c.render_into(&s, &view, &mut image).unwrap();
        assert!(image.depth.is_empty() && image.normals.is_empty(), "{what}");
        assert_eq!(image.rgba, full.rgba, "{what}: image");
        assert_eq!(
            (
                image.stats.hit_pixels,
                image.stats.cell_tests,
                image.stats.terms_evaluated
            ),
            (
                full.stats.hit_pixels,
                full.stats.cell_tests,
                full.stats.terms_evaluated
            ),
            "{what}: counters"
        );
        // Into the same frame again, with depth and normals: they are back, bit for bit.
        c.set_geometry(true);
        c.render_into(&s, &view, &mut image).unwrap();
        let bits = |f: &Frame| -> Vec<u32> {
            f.depth
                .iter()
                .copied()
                .chain(f.normals.iter().flatten().copied())
                .map(f32::to_bits)
                .collect()
        };
        assert!(bits(&image) == bits(&full), "{what}: depth and normals");
    }
}

fn pass_times(c: &mut WgpuCaster) {
    let s = FlatScene::lower(&builtin::paper(64)).unwrap();
    let f = c.render(&s, &View::new(64, 64)).unwrap();
    if !c.has_timestamps() {
        assert!(f.stats.gpu_pass_ms.is_none());
        eprintln!("no timestamp queries on {}", c.device());
        return;
    }
    let total = f.stats.gpu_ms.expect("GPU time");
    let [cull, pixel] = f.stats.gpu_pass_ms.expect("GPU time per pass");
    eprintln!(
        "{}: gpu {total:.3} ms, cull {cull:.3} ms, pixel {pixel:.3} ms",
        c.device()
    );
    assert!(cull >= 0.0 && pixel > 0.0, "{cull} {pixel}");
    assert!(
        cull + pixel <= total * (1.0 + 1e-9),
        "{cull} + {pixel} > {total}"
    );
}

/// One test: one device for both checks.
#[test]
fn image_only_frames_and_pass_times() {
    let mut c = WgpuCaster::new().expect("a wgpu adapter (lavapipe will do)");
    check(&mut c);
    pass_times(&mut c);
}
