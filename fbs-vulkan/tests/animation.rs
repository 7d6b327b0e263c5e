//! Animation frames from the GPU backend agree with the exact reference within the conformance
//! suite's f32 tolerance, at several times of each animated example.

use fbs_core::{FlatScene, RayCaster, View};
use fbs_tests::{compare, Precision, Reference, Tolerances};

#[test]
fn animated_examples_match_the_reference() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap()
        .join("examples");
    let mut backend = fbs_vulkan::VulkanCaster::new_validated().unwrap();
    for name in ["breathing-blob", "morph", "cutaway"] {
        let path = root.join(format!("{name}.toml"));
        let anim = fbs_core::load::load_animated(path.to_str().unwrap()).unwrap();
        let d = anim.duration();
        for t in [0.0, 0.37 * d, 0.81 * d] {
            let scene = anim.at(t).unwrap();
            let flat = FlatScene::lower(&scene).unwrap();
            let mut view = View::new(64, 48);
            view.camera = scene.camera;
            view.epsilon = scene.render.epsilon;
            let reference = Reference::render(&flat, &view).unwrap();
            let frame = backend.render(&flat, &view).unwrap();
            let c = compare(
                &reference,
                &frame,
                &Tolerances::new(Precision::F32, view.epsilon),
            );
            assert!(!c.failed(), "{name} at t = {t}: {}", c.summary());
        }
    }
}
