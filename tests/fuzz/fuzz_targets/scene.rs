//! The scene loader on arbitrary text: never a panic or a hang; every error is located
//! inside the text; every scene it accepts satisfies what docs/scene-format.md promises.
#![no_main]

use fbs_core::load::{parse_scene, MAX_CSG_DEPTH, MAX_IMAGE_SIDE, MAX_OBJECTS, MAX_PERTURBATIONS};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    match parse_scene(text, "fuzz.toml", "fuzz") {
        Ok(s) => {
            assert!(!s.objects.is_empty() && s.objects.len() <= MAX_OBJECTS);
            assert!(s.perturbation_count() <= MAX_PERTURBATIONS);
            assert!(!s.lights.is_empty());
            for l in &s.lights {
                let n = l.direction.length();
                assert!((n - 1.0).abs() < 1e-9 && l.intensity >= 0.0 && l.intensity.is_finite());
            }
            for o in &s.objects {
                assert!(o.form.base.is_finite());
                assert!(o.color.to_array().iter().all(|c| (0.0..=1.0).contains(c)));
                for p in &o.form.perturbations {
                    assert!(p.quadric.is_finite() && p.form_factor.is_finite());
                }
            }
            let r = &s.render;
            assert!(r.width >= 1 && r.width as i64 <= MAX_IMAGE_SIDE);
            assert!(r.height >= 1 && r.height as i64 <= MAX_IMAGE_SIDE);
            assert!(r.epsilon > 0.0 && r.epsilon <= 1.0);
            assert!(r.background.to_array().iter().all(|c| (0.0..=1.0).contains(c)));
            if let Some(c) = &s.combine {
                assert!(c.depth() <= MAX_CSG_DEPTH);
            }
            if let Some(b) = &s.bounds {
                assert!(b.is_valid());
            }
        }
        Err(e) => {
            assert_eq!(e.file.as_deref(), Some("fuzz.toml"));
            assert!(!e.message.is_empty());
            if let Some(line) = e.line {
                assert!(
                    line >= 1 && line <= text.split('\n').count(),
                    "line {line}: {e}"
                );
                let col = e.column.expect("a line comes with a column");
                let len = text.split('\n').nth(line - 1).unwrap().chars().count();
                assert!(col >= 1 && col <= len + 1, "column {col} of {len}: {e}");
            }
            let _ = e.to_string();
        }
    }
});
