//! Rays that pass within epsilon of a surface without meeting it are misses, and rays that
//! cut a surface by as little are hits: the possible-surface rule of the 1D search must not
//! turn a near miss into a hit (the exact reference agrees: no root there).

use fbs_core::glam::DVec3;
use fbs_core::model::{FreeForm, Object, Perturbation};
use fbs_core::{FlatScene, Quadric, RayCaster, Scene, View};

/// A 1 × 1 image (its one ray is x = y = 0 along -z) of a sphere of radius 0.5 whose surface
/// passes at signed distance `gap` from the ray (negative: the ray cuts it). A perturbation of
/// negligible form factor covers the closest point, so the ray goes through the general 1D
/// search (an unperturbed quadric is solved in closed form).
fn frame(gap: f64) -> fbs_core::Frame {
    let sphere = Quadric::sphere(DVec3::new(0.5 + gap, 0.0, 0.0), 0.5);
    let mut form = FreeForm::new(sphere);
    form.perturbations.push(Perturbation {
        quadric: Quadric::sphere(DVec3::new(0.0, 0.0, 0.0), 0.1),
        form_factor: 1e-12,
    });
    let scene = Scene::new("near", vec![Object::new(form)]);
    let flat = FlatScene::lower(&scene).unwrap();
    let view = View::new(1, 1); // epsilon 1e-5
    fbs_cpu::CpuCaster::new(Some(1))
        .unwrap()
        .render(&flat, &view)
        .unwrap()
}

#[test]
fn a_near_miss_within_epsilon_is_a_miss() {
    for gap in [3e-6, 1e-6, 5e-6, 9e-6] {
        let f = frame(gap);
        assert!(f.depth[0].is_nan(), "gap {gap}: hit at {}", f.depth[0]);
    }
}

#[test]
fn a_shallow_cut_is_a_hit() {
    for gap in [-3e-6, -1e-6, -1e-8] {
        let f = frame(gap);
        // the ray meets the sphere at z where (gap - 0.5)² + z² = 0.25, first at t = 1 - z
        let c = 0.5 + gap;
        let z = (0.25 - c * c).sqrt();
        let t = 1.0 - z;
        assert!(
            (f.depth[0] as f64 - t).abs() < 1e-5,
            "gap {gap}: depth {} vs {t}",
            f.depth[0]
        );
    }
}

/// Pixels of `bumps-64` at 1024 × 1024 whose rays pass within epsilon of a bump's flank without
/// meeting it, then hit the surface behind: the possible-surface rule used to report the near
/// miss (at t = 0.517, 0.529 and 1.087). The depths are the exact reference's
/// (`fbs_tests::Reference`, piecewise-polynomial roots), to 6 digits.
#[test]
fn near_misses_on_bumps_64_see_the_surface_behind() {
    let flat = FlatScene::lower(&fbs_core::builtin::bumps(64)).unwrap();
    let f = fbs_cpu::CpuCaster::new(Some(2))
        .unwrap()
        .render(&flat, &View::new(1024, 1024))
        .unwrap();
    for (row, col, t) in [
        (563, 865, 0.769108),
        (644, 829, 0.811685),
        (846, 294, 1.266094),
    ] {
        let d = f.depth[row * 1024 + col] as f64;
        assert!(
            (d - t).abs() < 1e-5,
            "pixel ({row}, {col}): depth {d}, reference {t}"
        );
    }
}
