//! The accuracy and stability studies: scene list, a tiny stability run, and the CSV -> chart
//! path on synthetic data.

use std::path::PathBuf;
use std::process::Command;

use fbs_bench::accuracy::{self, errors, ErrRow, Errors};
use fbs_bench::{accplot, stability};
use fbs_core::{FlatScene, View};
use fbs_tests::Reference;

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("fbs-bench-acc-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

#[test]
fn stability_scenes_build_and_lower() {
    let scenes = stability::scenes();
    assert!(scenes.len() >= 10);
    let mut names: Vec<&str> = scenes.iter().map(|s| s.name).collect();
    names.sort_unstable();
    names.dedup();
    assert_eq!(names.len(), scenes.len(), "scene names are unique");
    for sc in scenes {
        assert!(sc.why.len() > 20, "{} says why it is hard", sc.name);
        for (w, h) in [(16, 16), (256, 256), (33, 17)] {
            let (scene, view) = (sc.build)(w, h);
            assert_eq!((view.width, view.height), (w, h));
            FlatScene::lower(&scene).unwrap_or_else(|e| panic!("{} does not lower: {e}", sc.name));
        }
    }
}

#[test]
fn accuracy_scenes_lower_and_grid_is_complete() {
    for s in accuracy::ACCURACY_SCENES {
        let scene = accuracy::accuracy_scene(s).unwrap();
        FlatScene::lower(&scene).unwrap();
    }
    let grid = accuracy::method_grid();
    // 4 taylor + 1 interval + 6 march + 9 sphere + analytic
    assert_eq!(grid.len(), 21);
    for m in &grid {
        assert!(!m.param().contains(','), "param is CSV-safe: {}", m.param());
    }
}

#[test]
fn reference_against_itself_has_no_error() {
    let scene = fbs_core::builtin::paper(4);
    let flat = FlatScene::lower(&scene).unwrap();
    let r = Reference::render(&flat, &View::new(24, 24)).unwrap();
    let e = errors(&r, &r.frame);
    assert_eq!((e.missed, e.false_hits), (0, 0));
    assert!(e.max_depth_error < 1e-6, "{e:?}");
    assert!(e.max_normal_error < 0.01, "{e:?}");
    assert!(e.reference_hits > 0);
}

#[test]
fn tiny_stability_run_writes_the_csv() {
    let dir = tmp("stab");
    let out = Command::new(env!("CARGO_BIN_EXE_fbs-bench"))
        .args([
            "stability",
            "--size",
            "16x16",
            "--frames",
            "1",
            "--gpu",
            "",
            "--out",
        ])
        .arg(&dir)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = std::fs::read_to_string(dir.join("stability.csv")).unwrap();
    let head: Vec<&str> = text.lines().next().unwrap().split(',').collect();
    for col in [
        "scene",
        "method",
        "backend",
        "missed",
        "false_hits",
        "max_depth_error",
        "ms",
    ] {
        assert!(head.contains(&col), "column {col} in {head:?}");
    }
    let rows = accuracy::parse_rows(&dir.join("stability.csv"), &text).unwrap();
    assert_eq!(
        rows.len(),
        stability::scenes().len() * stability::stability_methods().len()
    );
    assert!(
        rows.iter().all(|r| r.ms.is_finite() && r.note.is_empty()),
        "every method ran"
    );
    assert!(dir.join("stability.svg").exists());
    assert!(dir.join("README.md").exists());
    let _ = std::fs::remove_dir_all(&dir);
}

fn row(scene: &str, method: &str, series: &str, ms: f64, max: f64, missed: usize) -> ErrRow {
    ErrRow {
        scene: scene.into(),
        method: method.into(),
        param: "p".into(),
        series: series.into(),
        backend: "cpu2".into(),
        width: 64,
        height: 64,
        ms,
        errors: Errors {
            pixels: 4096,
            reference_hits: 2000,
            mean_depth_error: max / 3.0,
            max_depth_error: max,
            missed,
            false_hits: 0,
            mean_normal_error: 0.1,
            max_normal_error: 1.0,
            excused: 0,
        },
        note: String::new(),
    }
}

#[test]
fn synthetic_csv_to_charts() {
    let dir = tmp("plot");
    let rows = vec![
        row("a", "taylor", "taylor", 10.0, 1e-8, 0),
        row("a", "taylor", "taylor", 5.0, 1e-4, 0),
        row("a", "march", "march", 3.0, 0.0, 12),
        row("a", "march", "march", 30.0, 1e-9, 0),
        row("b", "sphere", "sphere x0.5", 2.0, 0.1, 100),
        row("b", "sphere", "sphere x1", 4.0, 1e-5, 0),
    ];
    std::fs::write(
        dir.join("accuracy.csv"),
        accuracy::format_rows(&rows).unwrap(),
    )
    .unwrap();
    std::fs::write(
        dir.join("stability.csv"),
        accuracy::format_rows(&rows).unwrap(),
    )
    .unwrap();
    // the CSV round-trips
    let back = accuracy::read_rows(&dir.join("accuracy.csv")).unwrap();
    assert_eq!(back.len(), rows.len());
    assert_eq!(back[2].errors.missed, 12);
    assert_eq!(back[4].series, "sphere x0.5");
    let files = accplot::plot_dir(&dir).unwrap();
    for stem in ["accuracy", "accuracy-score", "stability"] {
        let svg = dir.join(format!("{stem}.svg"));
        assert!(files.contains(&svg), "{stem}.svg written");
        assert!(std::fs::read_to_string(&svg).unwrap().contains("<svg"));
    }
    // a CSV without a needed column is refused with its path and line
    std::fs::write(dir.join("accuracy.csv"), "scene,method\nx,y\n").unwrap();
    let err = accplot::plot_dir(&dir).unwrap_err().to_string();
    assert!(err.contains("accuracy.csv:1"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}
