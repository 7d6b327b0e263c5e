//! Clear errors instead of panics: limits of the kernel, bad views, adapter selection. Needs an
//! adapter (lavapipe will do).

use fbs_core::glam::DVec3;
use fbs_core::model::{Csg, FreeForm, Light, Object};
use fbs_core::{builtin, FlatScene, Quadric, RayCaster, RenderError, Scene, View};

fn caster() -> fbs_wgpu::WgpuCaster {
    fbs_wgpu::WgpuCaster::new().expect("a wgpu adapter (install lavapipe)")
}

fn kernel_limits_are_errors_and_the_caster_survives_them() {
    let mut c = caster();
    assert_eq!(c.name(), "wgpu");
    assert!(!c.device().is_empty());

    let mut lit = builtin::sphere();
    lit.lights = vec![Light::default(); fbs_core::gpu::MAX_LIGHTS + 1];
    let e = c
        .render(&FlatScene::lower(&lit).unwrap(), &View::new(8, 8))
        .unwrap_err();
    assert!(matches!(e, RenderError::Limit(_)), "{e}");
    assert!(e.to_string().contains("lights"), "{e}");

    let objs: Vec<Object> = (0..2)
        .map(|i| {
            Object::new(FreeForm::new(Quadric::sphere(
                DVec3::new(0.1 * i as f64, 0.0, 0.0),
                0.5,
            )))
        })
        .collect();
    let mut deep = Scene::new("deep", objs);
    let mut t = Csg::Object(0);
    for _ in 0..fbs_core::gpu::MAX_PROGRAM_STACK {
        t = Csg::Union(Box::new(Csg::Object(1)), Box::new(t));
    }
    deep.combine = Some(t);
    let e = c
        .render(&FlatScene::lower(&deep).unwrap(), &View::new(8, 8))
        .unwrap_err();
    assert!(matches!(e, RenderError::Limit(_)), "{e}");

    let e = c
        .render(
            &FlatScene::lower(&builtin::sphere()).unwrap(),
            &View::new(0, 4),
        )
        .unwrap_err();
    assert!(matches!(e, RenderError::View(_)), "{e}");

    // Still usable, and a second frame of the same scene (no re-upload) is the same image.
    let s = FlatScene::lower(&builtin::paper(16)).unwrap();
    let a = c.render(&s, &View::new(40, 30)).unwrap();
    let b = c.render(&s, &View::new(40, 30)).unwrap();
    assert_eq!(a.image_hash(), b.image_hash());
    assert!(a.stats.hit_pixels > 0 && a.stats.cell_tests > 0 && a.stats.terms_evaluated > 0);
    // A different scene, then a bigger image: buffers are replaced and grown.
    let s2 = FlatScene::lower(&builtin::bumps(32)).unwrap();
    let d = c.render(&s2, &View::new(64, 48)).unwrap();
    assert_eq!(d.depth.len(), 64 * 48);
    assert_ne!(d.image_hash(), a.image_hash());
}

fn adapter_selection() {
    let d = fbs_wgpu::describe().expect("an adapter");
    assert!(d.contains('('), "{d}");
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

/// A sphere under `n` perturbations that all overlap one another on an 8×8 image: every ray
/// evaluates all of them along its whole segment.
fn overlapping(n: usize) -> FlatScene {
    let mut form = FreeForm::new(Quadric::sphere(DVec3::ZERO, 0.8));
    for i in 0..n {
        form.perturbations.push(fbs_core::model::Perturbation {
            quadric: Quadric::sphere(DVec3::new(1e-4 * i as f64, 0.0, 0.0), 0.9),
            form_factor: 1e-6,
        });
    }
    FlatScene::lower(&Scene::new("overlap", vec![Object::new(form)])).unwrap()
}

/// llvmpipe ends a SIMD group's loop nest after 65535 iterations without a word: a frame that
/// needs more is a Limit error there, never a wrong image (with a per-pixel budget of 60 000,
/// 2000 overlapping perturbations lost 4 of 32 hit pixels silently), and one below the budget
/// renders right.
fn llvmpipe_loop_cap_is_an_error_not_a_wrong_image() {
    let mut c = caster();
    if !c.device().to_lowercase().contains("llvmpipe") {
        return; // other drivers have no such cap: nothing to refuse
    }
    let view = View::new(8, 8);
    let ok = c.render(&overlapping(1000), &view).unwrap();
    let mut cpu_hits = 0;
    let reference = fbs_tests::Reference::render(&overlapping(1000), &view).unwrap();
    for p in &reference.pixels {
        cpu_hits += p.is_some() as u64;
    }
    assert_eq!(ok.stats.hit_pixels, cpu_hits);
    let e = c.render(&overlapping(2000), &view).unwrap_err();
    assert!(matches!(e, RenderError::Limit(_)), "{e}");
    assert!(e.to_string().contains("65535"), "{e}");
}

/// One test, so that setting `FBS_WGPU_ADAPTER` cannot race another test opening a device.
#[test]
fn errors_not_panics() {
    kernel_limits_are_errors_and_the_caster_survives_them();
    llvmpipe_loop_cap_is_an_error_not_a_wrong_image();
    adapter_selection();
}
