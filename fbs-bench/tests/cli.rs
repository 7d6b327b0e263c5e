//! The binary: flags, `plot` on a synthetic CSV, a tiny end-to-end `paper` run.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use fbs_bench::csv::{self, AgreementRow, RawRow, RAW_HEADER};

fn bin() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_fbs-bench"));
    c.env("RUST_BACKTRACE", "1");
    c
}

fn tempdir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("fbs-bench-cli-{tag}-{}", std::process::id()));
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

#[test]
fn bad_flags_exit_2_with_a_message() {
    let cases: &[&[&str]] = &[
        &["paper", "--frames", "0"],
        &["paper", "--size", "16"],
        &["paper", "--size", "0x12"],
        &["paper", "--counts", "0,x"],
        &["paper", "--counts", "100001"],
        &["paper", "--backends", "cpu1,nope"],
        &["paper", "--bogus"],
        &["plot"],
        &["frobnicate"],
    ];
    for args in cases {
        let o = bin().args(*args).output().unwrap();
        let (_, err) = text(&o);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.starts_with("error:"), "{args:?}: {err}");
        assert!(
            !err.contains("panicked") && !err.contains("backtrace"),
            "{args:?}: {err}"
        );
    }
    let o = bin()
        .args(["paper", "--backends", "cpu1,nope"])
        .output()
        .unwrap();
    assert!(
        text(&o).1.contains("cpu1, cpu, wgpu, vulkan"),
        "{}",
        text(&o).1
    );
    let help = bin().arg("--help").output().unwrap();
    assert_eq!(help.status.code(), Some(0));
}

#[test]
fn plot_of_missing_or_bad_csv_is_an_error() {
    let dir = tempdir("badplot");
    let o = bin().arg("plot").arg(&dir).output().unwrap();
    assert_eq!(o.status.code(), Some(1), "{}", text(&o).1);
    assert!(text(&o).1.contains("raw.csv"));
    std::fs::write(dir.join("raw.csv"), "backend,n\n").unwrap();
    let o = bin().arg("plot").arg(&dir).output().unwrap();
    assert_eq!(o.status.code(), Some(2), "{}", text(&o).1);
    assert!(text(&o).1.starts_with("error:"));
}

fn synthetic(dir: &Path) {
    let mut rows = Vec::new();
    for (b, dev, k) in [
        ("cpu1", "cpu, 1 thread", 1.0),
        ("cpu", "cpu, 2 threads", 0.55),
        ("wgpu", "a GPU", 0.02),
    ] {
        for n in [0usize, 1, 4, 64, 1024] {
            for frame in 0..3 {
                rows.push(RawRow {
                    backend: b.into(),
                    device: dev.into(),
                    n,
                    width: 64,
                    height: 48,
                    frame,
                    wall_ms: k * (2.0 + (n as f64).sqrt()) * (1.0 + 0.05 * frame as f64),
                    gpu_ms: (b == "wgpu").then_some(0.01 * (1.0 + n as f64)),
                    hit_pixels: 1000,
                    cell_tests: 5000 + n as u64,
                    image_hash: 0x1234,
                });
            }
        }
    }
    csv::write_raw(&dir.join("raw.csv"), &rows).unwrap();
    let agreement: Vec<AgreementRow> = [0usize, 1, 4, 64, 1024]
        .iter()
        .flat_map(|&n| {
            ["cpu", "wgpu"].map(|b| AgreementRow {
                backend: b.into(),
                n,
                pixels_differing: if b == "wgpu" && n == 64 { 100 } else { 0 },
                fraction: if b == "wgpu" && n == 64 {
                    100.0 / 3072.0
                } else {
                    0.0
                },
                max_depth_diff: Some(1e-6),
                ok: !(b == "wgpu" && n == 64),
            })
        })
        .collect();
    csv::write_agreement(&dir.join("agreement.csv"), &agreement).unwrap();
}

#[test]
fn plot_writes_six_files() {
    let dir = tempdir("plot");
    synthetic(&dir);
    let o = bin().arg("plot").arg(&dir).output().unwrap();
    let (out, err) = text(&o);
    assert_eq!(o.status.code(), Some(0), "{err}");
    let have_font = fbs_bench::plot::font().is_ok();
    for name in ["fps", "frame_time", "speedup"] {
        let svg = std::fs::read_to_string(dir.join(format!("{name}.svg"))).unwrap();
        assert!(
            svg.starts_with("<svg") && svg.contains("</svg>"),
            "{name}.svg"
        );
        // axis labels show N itself, the legend names each backend and the mismatch
        for label in [
            ">\n0\n<",
            ">\n1024\n<",
            "cpu1: cpu, 1 thread",
            "wgpu (mismatch with cpu1)",
        ] {
            assert!(svg.contains(label), "{name}.svg lacks {label:?}");
        }
        if have_font {
            let png = std::fs::read(dir.join(format!("{name}.png"))).unwrap();
            assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n", "{name}.png");
        }
    }
    if have_font {
        assert_eq!(
            out.lines().filter(|l| l.starts_with("wrote ")).count(),
            6,
            "{out}"
        );
    }
    assert!(err.contains("mismatch: wgpu paper-64"), "{err}");
}

#[test]
fn plot_without_a_font_writes_svg_only() {
    let dir = tempdir("nofont");
    synthetic(&dir);
    let o = bin()
        .arg("plot")
        .arg(&dir)
        .env("FBS_BENCH_FONT", "none")
        .output()
        .unwrap();
    let (_, err) = text(&o);
    assert_eq!(o.status.code(), Some(0), "{err}");
    assert!(err.contains("warning: PNG charts skipped"), "{err}");
    for name in ["fps", "frame_time", "speedup"] {
        assert!(dir.join(format!("{name}.svg")).exists());
        assert!(!dir.join(format!("{name}.png")).exists());
    }
}

#[test]
fn tiny_paper_run_end_to_end() {
    let dir = tempdir("paper").join("out");
    let o = bin()
        .args([
            "paper",
            "--counts",
            "0,2",
            "--size",
            "16x12",
            "--frames",
            "2",
            "--warmup",
            "0",
            "--backends",
            "cpu1,cpu",
            "--out",
        ])
        .arg(&dir)
        .output()
        .unwrap();
    let (out, err) = text(&o);
    assert_eq!(o.status.code(), Some(0), "{err}");
    let raw = std::fs::read_to_string(dir.join("raw.csv")).unwrap();
    let mut lines = raw.lines();
    assert_eq!(lines.next().unwrap(), RAW_HEADER.join(","));
    assert_eq!(lines.count(), 2 * 2 * 2);
    let rows = csv::read_raw(&dir.join("raw.csv")).unwrap();
    assert!(rows
        .iter()
        .all(|r| r.width == 16 && r.height == 12 && r.gpu_ms.is_none()));
    assert!(rows.iter().all(|r| r.hit_pixels > 0));
    // one thread or two: the same image
    for n in [0, 2] {
        let h: Vec<u64> = rows
            .iter()
            .filter(|r| r.n == n)
            .map(|r| r.image_hash)
            .collect();
        assert!(h.iter().all(|x| *x == h[0]), "paper-{n}: {h:x?}");
    }
    let agreement = csv::read_agreement(&dir.join("agreement.csv")).unwrap();
    assert_eq!(agreement.len(), 2);
    assert!(agreement
        .iter()
        .all(|a| a.backend == "cpu" && a.ok && a.pixels_differing == 0));
    let readme = std::fs::read_to_string(dir.join("README.md")).unwrap();
    for needle in [
        "--counts 0,2",
        "git revision",
        "Median wall time",
        "| cpu1 |",
        "rustc",
    ] {
        assert!(
            readme.contains(needle),
            "README lacks {needle:?}:\n{readme}"
        );
    }
    assert!(dir.join("fps.svg").exists() && dir.join("speedup.svg").exists());
    assert!(out.contains("| N | cpu1 | cpu |"), "{out}");
}

#[test]
fn unavailable_backends_are_skipped_not_fatal() {
    // wgpu cannot start when asked for an adapter that does not exist (nor when not built in)
    let no_adapter = ("FBS_WGPU_ADAPTER", "no-such-adapter-anywhere");
    let dir = tempdir("skip");
    let o = bin()
        .args(["paper", "--counts", "0", "--size", "8x6", "--frames", "1"])
        .args([
            "--warmup",
            "0",
            "--backends",
            "wgpu,cpu1",
            "--no-plot",
            "--out",
        ])
        .arg(&dir)
        .env(no_adapter.0, no_adapter.1)
        .output()
        .unwrap();
    let (_, err) = text(&o);
    assert_eq!(o.status.code(), Some(0), "{err}");
    assert!(err.contains("skipping backend `wgpu`"), "{err}");
    let readme = std::fs::read_to_string(dir.join("README.md")).unwrap();
    assert!(readme.contains("| wgpu | skipped:"), "{readme}");
    // nothing that can run: exit 1
    let o = bin()
        .args([
            "paper",
            "--counts",
            "0",
            "--size",
            "8x6",
            "--backends",
            "wgpu",
            "--out",
        ])
        .arg(&dir)
        .env(no_adapter.0, no_adapter.1)
        .output()
        .unwrap();
    let (_, err) = text(&o);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("error: no requested backend can run here"),
        "{err}"
    );
}
