//! The stability study's scene of many perturbations on one spot (`thousand-on-one-spot` in
//! fbs-bench, and the same with 4000): every ray near the spot sums a thousand or more terms
//! on every segment, and the subdivision goes deep; and a sphere under 1000 to 4000
//! perturbations that all overlap. A frame of them is right (against the
//! exact reference, within the conformance suite's f32 tolerances) or, on a driver that caps
//! loop iterations (llvmpipe), refused with a limit error: never a wrong image. Needs a device
//! (lavapipe will do).

use fbs_core::model::{FreeForm, Object, Perturbation};
use fbs_core::{FlatScene, Frame, Quadric, RayCaster, RenderError, Scene, View};
use fbs_wgpu::WgpuCaster;

/// A sphere with `n` bumps and dents of alternating sign, all centred on one surface point
/// (the construction of fbs-bench's stability scenes).
fn many_on_one_spot(n: usize) -> FlatScene {
    let r = 0.6;
    let c = fbs_core::glam::DVec3::new(0.1, 0.1, (r * r - 0.02f64).sqrt());
    let mut form = FreeForm::new(Quadric::sphere(fbs_core::glam::DVec3::ZERO, r));
    for k in 0..n {
        let rad = 0.1 + 0.15 * (k as f64 / n as f64);
        let height = if k % 2 == 0 { 0.02 } else { -0.0199 };
        form.perturbations.push(Perturbation {
            quadric: Quadric::sphere(c, rad),
            form_factor: height * 2.0 * r / rad.powi(6),
        });
    }
    let mut o = Object::new(form);
    o.color = fbs_core::glam::DVec3::new(0.8, 0.55, 0.35);
    FlatScene::lower(&Scene::new("many-on-one-spot", vec![o])).unwrap()
}

/// A sphere under `n` perturbations that all overlap one another: every ray evaluates all of
/// them along its whole segment.
fn overlapping(n: usize) -> FlatScene {
    let mut form = FreeForm::new(Quadric::sphere(fbs_core::glam::DVec3::ZERO, 0.8));
    for i in 0..n {
        form.perturbations.push(Perturbation {
            quadric: Quadric::sphere(fbs_core::glam::DVec3::new(1e-4 * i as f64, 0.0, 0.0), 0.9),
            form_factor: 1e-6,
        });
    }
    FlatScene::lower(&Scene::new("overlap", vec![Object::new(form)])).unwrap()
}

/// Against the exact reference, with the conformance suite's f32 tolerances.
fn near_reference(s: &FlatScene, view: &View, f: &Frame, what: &str) {
    let r = fbs_tests::Reference::render(s, view).expect("reference");
    let tol = fbs_tests::Tolerances::new(fbs_tests::Precision::F32, view.epsilon);
    let cmp = fbs_tests::compare(&r, f, &tol);
    eprintln!("{what}: {}", cmp.summary());
    assert!(!cmp.failed(), "{what}: {}", cmp.summary());
    assert!(
        f.stats.hit_pixels as usize > view.pixels() / 4,
        "{what}: hits"
    );
}

#[test]
fn many_perturbations_on_a_ray_are_right_or_refused() {
    let mut c = WgpuCaster::new().expect("a wgpu adapter (lavapipe will do)");
    let capped = c.device().to_lowercase().contains("llvmpipe");
    let spots = [1000, 4000].map(|n| (format!("{n} on one spot"), many_on_one_spot(n), 64));
    let overlaps = [1000, 2000, 4000].map(|n| (format!("{n} overlapping"), overlapping(n), 8));
    for (name, s, size) in spots.into_iter().chain(overlaps) {
        let view = View::new(size, size);
        let what = format!("{name}, {} ({})", c.name(), c.device());
        match c.render(&s, &view) {
            Ok(f) => near_reference(&s, &view, &f, &what),
            Err(RenderError::Limit(m)) if capped && m.contains("65535") => {
                eprintln!("{what}: refused: {m}")
            }
            Err(e) => panic!("{what}: {e}"),
        }
    }
}
