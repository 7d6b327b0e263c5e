//! Every loop along a ray ends for any valid input (`src/roots.rs`, "How every loop along a ray
//! ends"): frames seen from far away, where f64 resolves depths more coarsely than the finest
//! epsilon the scene format allows, end with every method, and the work per pixel stays within
//! the documented bounds.

use std::sync::mpsc;
use std::time::Duration;

use fbs_core::glam::DVec3;
use fbs_core::{
    Camera, FlatScene, FreeForm, Object, Perturbation, Projection, Quadric, RayCaster, Scene, View,
};
use fbs_cpu::{CpuCaster, Method};

/// A ball of radius 0.8 (with one bump, or none) seen from `eye` on the z axis.
fn far_view(eye_z: f64, fov_y: f64, bump: bool) -> (FlatScene, View) {
    let mut form = FreeForm::new(Quadric::sphere(DVec3::ZERO, 0.8));
    if bump {
        form.perturbations.push(Perturbation {
            quadric: Quadric::sphere(DVec3::new(0.0, 0.0, 0.8), 0.3),
            form_factor: 100.0,
        });
    }
    let scene = FlatScene::lower(&Scene::new("far", vec![Object::new(form)])).unwrap();
    let mut view = View::new(32, 32);
    view.epsilon = 1e-12;
    view.camera = Camera {
        projection: Projection::Perspective {
            eye: DVec3::new(0.0, 0.0, eye_z),
            target: DVec3::ZERO,
            up: DVec3::new(0.0, 1.0, 0.0),
            fov_y,
        },
    };
    (scene, view)
}

/// Render on another thread; fail if it has not ended after a minute (a frame of 32 × 32
/// pixels takes milliseconds: this only tells a loop that ends from one that does not).
fn render_ends(method: Method, scene: FlatScene, view: View) -> fbs_core::Frame {
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        let mut cpu = CpuCaster::with_method(Some(1), method).unwrap();
        let _ = tx.send(cpu.render(&scene, &view).unwrap());
    });
    rx.recv_timeout(Duration::from_secs(60))
        .unwrap_or_else(|_| panic!("{} did not end", method.name()))
}

const METHODS: [Method; 4] = [
    Method::Taylor,
    Method::Interval,
    Method::March { steps: 256 },
    Method::Sphere {
        factor: 1.0,
        max_steps: 512,
    },
];

#[test]
fn far_views_end_with_every_method() {
    for (eye_z, fov_y) in [(1e3, 0.1), (1e6, 1e-4)] {
        for bump in [false, true] {
            let (scene, view) = far_view(eye_z, fov_y, bump);
            let mut methods = METHODS.to_vec();
            if !bump {
                methods.push(Method::Analytic);
            }
            let reference = render_ends(Method::Taylor, scene.clone(), view);
            let hits = reference.depth.iter().filter(|d| !d.is_nan()).count();
            assert!(hits > 100, "eye {eye_z}: {hits} hits");
            for m in methods {
                let f = render_ends(m, scene.clone(), view);
                let px = (view.width * view.height) as u64;
                // The march: its samples and at most 50 bisection steps per pixel; the others:
                // the cells and segments of a subdivision, or the steps of a trace.
                let per_pixel = f.stats.terms_evaluated / px;
                let bound = match m {
                    Method::March { steps } => 2 * (steps as u64 + 1 + 50),
                    Method::Sphere { max_steps, .. } => 2 * max_steps as u64 + 64,
                    // Plain interval arithmetic in t this far away is loose by about 4 t w
                    // over a segment of half-width w, so its searches go deep: within the
                    // documented bound, a binary tree of segments no shorter than the frame's
                    // depth step (2 terms a segment, and the tiles' cells).
                    Method::Interval => {
                        let (t0, t1) = fbs_core::RayGen::new(&view.camera, 32, 32, None)
                            .unwrap()
                            .t_range();
                        let step = 1e-13 * (1.0 + t1);
                        2 * (4.0 * (t1 - t0) / step) as u64 + 5_000
                    }
                    _ => 5_000,
                };
                assert!(
                    per_pixel <= bound,
                    "eye {eye_z}, bump {bump}, {}: {per_pixel} terms per pixel (bound {bound})",
                    m.name()
                );
                let same = f
                    .depth
                    .iter()
                    .zip(&reference.depth)
                    .filter(|(a, b)| a.is_nan() == b.is_nan())
                    .count();
                assert!(
                    same as u64 >= px - px / 20,
                    "eye {eye_z}, {}: hit masks differ on {} pixels",
                    m.name(),
                    px as usize - same
                );
            }
        }
    }
}
