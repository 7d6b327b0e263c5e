//! `fbs-bench scaling`: scaling.csv round trip, charts from a small CSV, a tiny end-to-end run,
//! the budget, the targets, and bad arguments (exit 2).

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use fbs_bench::accuracy::Errors;
use fbs_bench::scaling::{self, ScalingRow, HEADER};
use fbs_bench::BenchError;

fn bin() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_fbs-bench"));
    c.env("RUST_BACKTRACE", "1");
    c
}

fn tempdir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("fbs-bench-scaling-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn text(o: &Output) -> (String, String) {
    (
        String::from_utf8_lossy(&o.stdout).into_owned(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

fn row(family: &str, n: usize, backend: &str, ms: f64) -> ScalingRow {
    let scene = if family == "sphere" {
        "sphere".to_string()
    } else {
        format!("{family}-{n}")
    };
    ScalingRow {
        family: family.into(),
        n,
        scene,
        backend: backend.into(),
        device: format!("{backend} device, \"quoted\""),
        width: 64,
        height: 48,
        ms,
        min_ms: ms * 0.8,
        frame_ms: ms * 0.9,
        frames: 3,
        cells_per_pixel: (backend != "fidget").then_some(1.25 + n as f64 / 1000.0),
        terms_per_pixel: (backend != "fidget").then_some(0.1 + n as f64 / 7.0),
        hit_pixels: Some(1000 + n as u64),
        errors: Some(Errors {
            pixels: 64 * 48,
            reference_hits: 1000,
            mean_depth_error: 1.5e-8,
            max_depth_error: 3.0e-8 * (1.0 + n as f64),
            missed: n % 3,
            false_hits: 1,
            mean_normal_error: 1e-5,
            max_normal_error: 0.25,
            excused: 1,
        }),
        depth_off_pixels: Some(n as u64 / 100),
        note: String::new(),
    }
}

/// cpu, wgpu and fidget on sphere, paper-{0,16,1024,16384} and bumps-{0,256,1024}.
fn synthetic() -> Vec<ScalingRow> {
    let mut rows = Vec::new();
    let scenes: Vec<(&str, usize)> = vec![
        ("sphere", 0),
        ("paper", 0),
        ("paper", 16),
        ("paper", 1024),
        ("paper", 16384),
        ("bumps", 0),
        ("bumps", 256),
        ("bumps", 1024),
    ];
    for (f, n) in scenes {
        for (b, k) in [("cpu", 1.0), ("wgpu", 40.0), ("fidget", 6.0)] {
            let mut r = row(f, n, b, k * (10.0 + (n as f64).sqrt()));
            if b == "wgpu" && n >= 1024 {
                r.ms = f64::NAN;
                r.frame_ms = f64::NAN;
                r.frames = 0;
                r.cells_per_pixel = None;
                r.terms_per_pixel = None;
                r.hit_pixels = None;
                r.errors = None;
                r.depth_off_pixels = None;
                r.note = "skipped: wgpu took 5001 ms on paper-16, over the budget".into();
            }
            rows.push(r);
        }
    }
    rows
}

#[test]
fn csv_round_trip() {
    let rows = synthetic();
    let text = scaling::format(&rows).unwrap();
    assert!(text.starts_with(&HEADER.join(",")));
    let back = scaling::parse(Path::new("scaling.csv"), &text).unwrap();
    assert_eq!(back.len(), rows.len());
    for (a, b) in rows.iter().zip(&back) {
        if a.ran() {
            assert_eq!(a, b);
        } else {
            assert!(!b.ran());
            assert_eq!(a.note, b.note);
            assert_eq!(a.errors, b.errors);
            assert_eq!(a.hit_pixels, b.hit_pixels);
            assert_eq!(a.depth_off_pixels, b.depth_off_pixels);
        }
    }
    assert_eq!(scaling::format(&back).unwrap(), text);
    // columns are found by name: a reordered file with only the required ones reads
    let minimal = "scene,n,family,backend,ms\npaper-4,4,paper,cpu,1.5\n";
    let r = scaling::parse(Path::new("m.csv"), minimal).unwrap();
    assert_eq!((r[0].n, r[0].ms, r[0].errors), (4, 1.5, None));
}

#[test]
fn malformed_csv_names_the_line() {
    let p = Path::new("s.csv");
    for (text, line, what) in [
        ("", 1, "empty"),
        ("family,n,scene\n", 1, "no column `backend`"),
        (
            "family,n,scene,backend,ms\npaper,0,paper-0,cpu,1\npaper,x,paper-x,cpu,1\n",
            3,
            "`n`",
        ),
        (
            "family,n,scene,backend,ms\npaper,0,paper-0,cpu,fast\n",
            2,
            "`ms`",
        ),
        (
            "family,n,scene,backend,ms\npaper,0,paper-0,cpu\n",
            2,
            "fields",
        ),
    ] {
        match scaling::parse(p, text) {
            Err(e @ BenchError::Csv { .. }) => {
                let BenchError::Csv { line: l, msg, .. } = &e else {
                    unreachable!()
                };
                assert_eq!(*l, line, "{text:?}: {e}");
                assert!(msg.contains(what), "{text:?}: {msg}");
                assert_eq!(e.exit_code(), 2);
            }
            other => panic!("{text:?}: {other:?}"),
        }
    }
}

#[test]
fn ratios_and_targets() {
    let rows = synthetic();
    let find = |s: &str, b: &str| {
        rows.iter()
            .find(|r| r.scene == s && r.backend == b)
            .unwrap()
    };
    let p1024 = find("paper-1024", "cpu");
    let r = scaling::ratio_to_zero(&rows, p1024).unwrap();
    assert!((r - 42.0 / 10.0).abs() < 1e-12, "{r}");
    let f = find("paper-16", "fidget");
    assert!((scaling::ratio_to_cpu(&rows, f).unwrap() - 6.0).abs() < 1e-12);
    assert_eq!(scaling::ratio_to_zero(&rows, find("sphere", "cpu")), None);
    assert_eq!(
        scaling::ratio_to_cpu(&rows, find("paper-1024", "wgpu")),
        None
    );

    let t = scaling::targets(&rows);
    let by = |what: &str| t.iter().find(|t| t.what.contains(what)).unwrap();
    // paper-1024 / paper-0 = 4.2 > 3; paper-16384 / paper-0 = 13.8 > 6
    assert_eq!(by("paper-1024 <= 3x").met, Some(false));
    assert_eq!(by("paper-16384 <= 6x").met, Some(false));
    // the fastest frames' ratio is reported beside the medians' (min_ms = 0.8 ms here)
    assert!(
        by("paper-1024 <= 3x")
            .measured
            .contains("fastest frames: 4.20x"),
        "{}",
        by("paper-1024 <= 3x").measured
    );
    // fidget is 6x slower everywhere at the same accuracy: met on sphere, paper-N, bumps-N <= 256
    for s in ["sphere", "paper-0", "paper-16384", "bumps-0", "bumps-256"] {
        assert_eq!(by(&format!("fidget on {s},")).met, Some(true), "{s}");
    }
    assert!(!t.iter().any(|t| t.what.contains("bumps-1024")));
    // a more accurate fidget: the speed alone does not meet the target
    let mut better = rows.clone();
    for r in better
        .iter_mut()
        .filter(|r| r.backend == "fidget" && r.scene == "bumps-256")
    {
        let e = r.errors.as_mut().unwrap();
        (e.missed, e.false_hits) = (0, 0);
        r.depth_off_pixels = Some(0);
    }
    let tb = scaling::targets(&better);
    let t256 = tb.iter().find(|t| t.what.contains("bumps-256")).unwrap();
    assert_eq!(t256.met, Some(false), "{t256:?}");
    assert!(
        t256.measured.contains("cpu 4 vs fidget 0"),
        "{}",
        t256.measured
    );
    let table = scaling::targets_table(&t);
    assert!(table.contains("| **no** |") && table.contains("| yes |"));

    let time = scaling::time_table(&rows);
    assert!(
        time.contains("| scene | cpu ms | cpu ÷ N=0 | wgpu ms |"),
        "{time}"
    );
    assert!(time.contains("| paper-1024 | 42.0 | 4.20 |"), "{time}");
    assert!(time.contains("skipped"), "{time}");
}

#[test]
fn plot_scaling_from_a_small_csv() {
    let dir = tempdir("plot");
    scaling::write(&dir.join("scaling.csv"), &synthetic()).unwrap();
    let o = bin().arg("plot-scaling").arg(&dir).output().unwrap();
    let (out, err) = text(&o);
    assert_eq!(o.status.code(), Some(0), "{err}");
    let have_font = fbs_bench::plot::font().is_ok();
    for stem in fbs_bench::scaleplot::CHARTS {
        let svg = std::fs::read_to_string(dir.join(format!("{stem}.svg"))).unwrap();
        assert!(svg.starts_with("<svg") && svg.contains("</svg>"), "{stem}");
        assert!(svg.contains(">\n0\n<"), "{stem}.svg lacks the tick N = 0");
        if have_font {
            let png = std::fs::read(dir.join(format!("{stem}.png"))).unwrap();
            assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n", "{stem}.png");
        }
    }
    let paper = std::fs::read_to_string(dir.join("frame_time-paper.svg")).unwrap();
    for label in [
        ">\n16384\n<",
        "cpu: cpu device",
        "wgpu: wgpu device",
        "fidget",
    ] {
        assert!(
            paper.contains(label),
            "frame_time-paper.svg lacks {label:?}"
        );
    }
    // fidget does not count cells: no fidget line in the counts charts
    let cells = std::fs::read_to_string(dir.join("cells_per_pixel.svg")).unwrap();
    assert!(cells.contains("cpu, bumps-N") && !cells.contains("fidget"));
    let files = if have_font { 8 } else { 4 };
    assert_eq!(
        out.lines().filter(|l| l.starts_with("wrote ")).count(),
        files,
        "{out}"
    );

    // a folder without scaling.csv is an I/O error (1), a bad one bad input (2)
    let empty = tempdir("plot-empty");
    let o = bin().arg("plot-scaling").arg(&empty).output().unwrap();
    assert_eq!(o.status.code(), Some(1), "{}", text(&o).1);
    assert!(text(&o).1.contains("scaling.csv"));
    std::fs::write(empty.join("scaling.csv"), "family,n\n").unwrap();
    let o = bin().arg("plot-scaling").arg(&empty).output().unwrap();
    assert_eq!(o.status.code(), Some(2), "{}", text(&o).1);
    assert!(text(&o).1.starts_with("error:"));
}

#[test]
fn tiny_run_end_to_end() {
    let dir = tempdir("run").join("out");
    let o = bin()
        .args([
            "scaling",
            "--size",
            "32x32",
            "--paper",
            "0,4",
            "--bumps",
            "0",
            "--backends",
            "cpu",
            "--frames",
            "2",
            "--check",
            "--out",
        ])
        .arg(&dir)
        .output()
        .unwrap();
    let (out, err) = text(&o);
    assert_eq!(o.status.code(), Some(0), "{err}");
    assert!(err.contains("paper-4"), "progress goes to stderr: {err}");
    let rows = scaling::read(&dir.join("scaling.csv")).unwrap();
    let scenes: Vec<&str> = rows.iter().map(|r| r.scene.as_str()).collect();
    assert_eq!(scenes, ["paper-0", "paper-4", "bumps-0"]);
    for r in &rows {
        assert!(r.ran() && r.ms > 0.0 && r.note.is_empty(), "{r:?}");
        assert_eq!(
            (r.backend.as_str(), r.width, r.height, r.frames),
            ("cpu", 32, 32, 2)
        );
        assert!(r.device.contains("2 threads"), "{}", r.device);
        assert!(r.cells_per_pixel.unwrap() > 0.0 && r.terms_per_pixel.unwrap() > 0.0);
        let e = r.errors.expect("--check fills the error columns");
        assert!(e.reference_hits > 0 && r.hit_pixels.unwrap() > 0);
        assert!(e.mean_depth_error < 1e-4, "{e:?}");
        assert!(r.depth_off_pixels.is_some());
    }
    let readme = std::fs::read_to_string(dir.join("README.md")).unwrap();
    for s in [
        "- command: `",
        "scaling --size 32x32",
        "- git revision:",
        "- load average",
        "| paper-4 |",
        "÷ N=0",
        "max depth err",
        "depth off > 1e-3",
    ] {
        assert!(readme.contains(s), "README lacks {s:?}:\n{readme}");
    }
    for stem in [
        "frame_time-paper",
        "frame_time-bumps",
        "cells_per_pixel",
        "terms_per_pixel",
    ] {
        assert!(dir.join(format!("{stem}.svg")).exists(), "{stem}");
    }
    assert!(out.contains("| paper-4 |"), "{out}");
    assert!(
        out.contains("wrote ") && out.contains("scaling.csv"),
        "{out}"
    );
}

/// A cpu-only scaling run of paper-0 and paper-4 at 16x16 into a fresh folder, with `extra`
/// flags: the exit status, stderr, and the rows as (scene, timed frames).
fn tiny_rounds(tag: &str, extra: &[&str]) -> (Option<i32>, String, PathBuf, Vec<(String, u32)>) {
    let dir = tempdir(tag);
    let o = bin()
        .args([
            "scaling",
            "--size",
            "16x16",
            "--paper",
            "0,4",
            "--bumps",
            "none",
            "--backends",
            "cpu",
            "--no-plot",
        ])
        .args(extra)
        .arg("--out")
        .arg(&dir)
        .output()
        .unwrap();
    let (_, err) = text(&o);
    let rows = scaling::read(&dir.join("scaling.csv")).unwrap_or_default();
    let got = rows.iter().map(|r| (r.scene.clone(), r.frames)).collect();
    (o.status.code(), err, dir, got)
}

#[test]
fn rounds_extend_every_row_that_ran() {
    let (code, err, dir, got) = tiny_rounds("rounds", &["--frames", "2", "--rounds", "3"]);
    assert_eq!(code, Some(0), "{err}");
    assert!(
        err.contains("round 3/3"),
        "later rounds report progress: {err}"
    );
    assert_eq!(got, [("paper-0".into(), 6), ("paper-4".into(), 6)]);
    for r in scaling::read(&dir.join("scaling.csv")).unwrap() {
        assert!(r.ran() && r.min_ms <= r.ms && r.note.is_empty(), "{r:?}");
    }
    let readme = std::fs::read_to_string(dir.join("README.md")).unwrap();
    assert!(
        readme.contains("timed frames per point: 6") && readme.contains("taken in 3 rounds of 2"),
        "{readme}"
    );
    // a row timed by its warm-up frame alone (over the budget) is not repeated
    let (code, err, _, got) = tiny_rounds(
        "rounds-budget",
        &["--rounds", "2", "--budget-ms", "0.000001"],
    );
    assert_eq!(code, Some(0), "{err}");
    assert_eq!(got, [("paper-0".into(), 1), ("paper-4".into(), 0)]);
}

#[test]
fn budget_skips_larger_n() {
    let dir = tempdir("budget");
    let o = bin()
        .args([
            "scaling",
            "--size",
            "16x16",
            "--paper",
            "0,4,16",
            "--bumps",
            "none",
            "--sphere",
            "--backends",
            "cpu",
            "--budget-ms",
            "0.000001",
            "--no-plot",
            "--out",
        ])
        .arg(&dir)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(0), "{}", text(&o).1);
    let rows = scaling::read(&dir.join("scaling.csv")).unwrap();
    let got: Vec<(&str, u32, bool)> = rows
        .iter()
        .map(|r| (r.scene.as_str(), r.frames, r.ran()))
        .collect();
    // every family's first scene is timed once (its warm-up frame), the rest are skipped
    assert_eq!(
        got,
        [
            ("sphere", 1, true),
            ("paper-0", 1, true),
            ("paper-4", 0, false),
            ("paper-16", 0, false)
        ]
    );
    assert!(
        rows[1].note.starts_with("warm-up frame only"),
        "{}",
        rows[1].note
    );
    assert!(
        rows[2].note.starts_with("skipped: cpu took"),
        "{}",
        rows[2].note
    );
    assert!(!dir.join("frame_time-paper.svg").exists());
}

#[test]
fn bad_arguments_exit_2() {
    let cases: &[&[&str]] = &[
        &["scaling", "--size", "0x12"],
        &["scaling", "--size", "16"],
        &["scaling", "--paper", "0,x"],
        &["scaling", "--paper", "100001"],
        &["scaling", "--bumps", "-1"],
        &["scaling", "--backends", "cpu,nope"],
        &["scaling", "--frames", "0"],
        &["scaling", "--threads", "0"],
        &["scaling", "--budget-ms", "-5"],
        &["scaling", "--budget-ms", "inf"],
        &["scaling", "--paper", "none", "--bumps", "none"],
        &["scaling", "--bogus"],
        &["plot-scaling"],
    ];
    for args in cases {
        let o = bin()
            .args(*args)
            .args(["--out", "/nonexistent/never-written"])
            .output()
            .unwrap();
        let (_, err) = text(&o);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.starts_with("error:"), "{args:?}: {err}");
        assert!(!err.contains("panicked"), "{args:?}: {err}");
    }
    let help = bin().args(["scaling", "--help"]).output().unwrap();
    assert_eq!(help.status.code(), Some(0));
    assert!(text(&help).0.contains("--budget-ms"));
}

/// `cpu` at least 100x faster than the peer on each structure file, and only on those.
#[test]
fn structure_targets() {
    let mut rows = Vec::new();
    for (scene, cpu, fidget) in [
        ("1tii", 50.0, 6000.0),
        ("pept", 10.0, 500.0),
        ("blob", 1.0, 500.0),
    ] {
        for (b, ms) in [("cpu", cpu), ("fidget", fidget)] {
            let mut r = row("x", 0, b, ms);
            (r.family, r.scene) = (scene.into(), scene.into());
            rows.push(r);
        }
    }
    let names = ["1tii".to_string(), "pept".to_string()];
    let t = scaling::structure_targets(&rows, &names);
    assert_eq!(t.len(), 2, "{t:?}");
    assert_eq!(
        t[0].what,
        "cpu >= 100x faster than fidget on structure 1tii"
    );
    assert_eq!(t[0].met, Some(true));
    assert!(t[0].measured.ends_with("= 120.0x"), "{}", t[0].measured);
    assert_eq!(t[1].met, Some(false), "{:?}", t[1]);
    // the names: the scenes read from structure files, not other scene files
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let files = [
        "/usr/share/pymol/data/demo/pept.pdb".to_string(),
        root.join("examples/blob.toml")
            .to_string_lossy()
            .into_owned(),
    ];
    let loaded = fbs_bench::scenefile::load_all(&files, &[], 64, 48).unwrap();
    let scenes = scaling::file_scenes(loaded);
    assert_eq!(scaling::structure_names(&scenes), ["pept"]);
}
