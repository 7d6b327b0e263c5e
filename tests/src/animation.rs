//! Animation frames against the exact reference: the three animated examples of `examples/`,
//! each at three times, must agree with the reference within the conformance tolerance of the
//! given precision. GPU backends call this from their own tests.

use fbs_core::{FlatScene, RayCaster, View};

use crate::{compare, Precision, Reference, Tolerances};

/// The animated examples checked by [`check_animated_examples`].
pub const EXAMPLES: [&str; 3] = ["breathing-blob", "morph", "cutaway"];

/// Render each animated example at 0, 0.37 and 0.81 of its duration (64 × 48) and panic with
/// the comparison's summary on the first frame that fails.
pub fn check_animated_examples<R: RayCaster + ?Sized>(backend: &mut R, precision: Precision) {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("workspace root")
        .join("examples");
    for name in EXAMPLES {
        let path = root.join(format!("{name}.toml"));
        let anim = fbs_core::load::load_animated(path.to_str().expect("utf-8 path"))
            .expect("example loads");
        let d = anim.duration();
        for t in [0.0, 0.37 * d, 0.81 * d] {
            let scene = anim.at(t).expect("scene at t");
            let flat = FlatScene::lower(&scene).expect("lowers");
            let mut view = View::new(64, 48);
            view.camera = scene.camera;
            view.epsilon = scene.render.epsilon;
            let reference = Reference::render(&flat, &view).expect("reference");
            let frame = backend.render(&flat, &view).expect("backend renders");
            let c = compare(
                &reference,
                &frame,
                &Tolerances::new(precision, view.epsilon),
            );
            assert!(!c.failed(), "{name} at t = {t}: {}", c.summary());
        }
    }
}
