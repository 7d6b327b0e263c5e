//! Regressions from fuzzing and mutation testing (docs/RELIABILITY.md), and a replay of the
//! committed fuzz seeds through the same checks as the fuzz targets, so that plain
//! `cargo test` covers them without libFuzzer.

use std::path::{Path, PathBuf};

use fbs_core::limits::{self, LimitError};
use fbs_core::load::{parse_combine, parse_quadric_expr, parse_scene, MAX_CSG_DEPTH};
use fbs_core::{FlatScene, View};

/// Found by the CLI mutation test (fbs-cli/tests/mutations.rs): a perspective camera with a
/// denormal `fov_y` (any fov_y below about 1e-13 degrees at small sizes) made the CPU backend's
/// depth subdivision recurse until the stack overflowed — an abort, not a panic, so the CLI could
/// not even report it. The pixel footprint was below the f64 resolution of the ray parameter, so
/// halving the depth range never made it "short enough". `limits::check` now refuses such views
/// (`MIN_PIXEL_ANGLE`) before any backend sees them.
#[test]
fn hair_thin_field_of_view_is_refused_before_rendering() {
    for fov in ["5e-324", "1e-300", "1e-20", "1e-12"] {
        let text = format!(
            "[camera]\nprojection = \"perspective\"\neye = [0, 0, 3]\ntarget = [0, 0, 0]\nfov_y = {fov}\n\
             [[object]]\nbase = \"0.64 - x^2 - y^2 - z^2\"\n"
        );
        let s =
            parse_scene(&text, "f.toml", "f").expect("the loader accepts any fov_y in (0, 180)");
        let flat = FlatScene::lower(&s).unwrap();
        for (w, h) in [(8, 6), (4, 3), (640, 480)] {
            let v = View {
                width: w,
                height: h,
                camera: s.camera,
                epsilon: 1e-5,
            };
            let e = limits::check(&flat, &v).unwrap_err();
            assert!(
                matches!(e, LimitError::FieldOfView { .. }),
                "fov_y {fov}, {w}x{h}: {e}"
            );
            assert!(e.to_string().contains("widen fov_y"), "{e}");
        }
    }
}

fn seeds(target: &str) -> Vec<(PathBuf, Vec<u8>)> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../tests/fuzz/seeds")
        .join(target);
    let mut v: Vec<(PathBuf, Vec<u8>)> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| {
            let p = e.unwrap().path();
            let b = std::fs::read(&p).unwrap();
            (p, b)
        })
        .collect();
    v.sort();
    assert!(v.len() >= 50, "{}: only {} seeds", dir.display(), v.len());
    v
}

#[test]
fn scene_seeds_load_or_fail_with_located_errors() {
    for (p, b) in seeds("scene") {
        let Ok(text) = std::str::from_utf8(&b) else {
            continue;
        };
        match parse_scene(text, "fuzz.toml", "fuzz") {
            Ok(s) => {
                let flat = FlatScene::lower(&s).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
                let v = View {
                    width: 4,
                    height: 3,
                    camera: s.camera,
                    epsilon: s.render.epsilon.max(1e-3),
                };
                let _ = limits::check(&flat, &v);
            }
            Err(e) => {
                if let Some(line) = e.line {
                    assert!(line <= text.split('\n').count(), "{}: {e}", p.display());
                }
            }
        }
    }
}

#[test]
fn expression_and_combine_seeds_parse_or_fail_inside_the_text() {
    for (p, b) in seeds("expr") {
        let Ok(text) = std::str::from_utf8(&b) else {
            continue;
        };
        match parse_quadric_expr(text) {
            Ok(q) => assert!(q.is_finite(), "{}", p.display()),
            Err(e) => assert!(e.offset <= text.len(), "{}: {e}", p.display()),
        }
    }
    let names: Vec<Option<String>> = ["a", "b", "c", "d", "body", "hole"]
        .iter()
        .map(|n| Some(n.to_string()))
        .collect();
    for (p, b) in seeds("combine") {
        let Ok(text) = std::str::from_utf8(&b[1..]) else {
            continue;
        };
        match parse_combine(text, &names) {
            Ok(c) => assert!(c.depth() <= MAX_CSG_DEPTH, "{}", p.display()),
            Err(e) => assert!(e.offset <= text.len(), "{}: {e}", p.display()),
        }
    }
}
