//! End-to-end tests of the `fbs` binary: outputs, exit codes, messages, and no panics.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn fbs() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_fbs"));
    c.env("RUST_BACKTRACE", "1");
    c
}

fn tmpdir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("fbs-cli-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn run(args: &[&str], dir: &Path) -> Output {
    fbs().args(args).current_dir(dir).output().unwrap()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn assert_no_panic(o: &Output) {
    let e = stderr(o);
    assert!(
        !e.contains("panicked") && !e.contains("RUST_BACKTRACE") && !e.contains("stack backtrace"),
        "{e}"
    );
}

/// Parse a .npy header: (descr, shape) and the payload length.
fn npy(path: &Path) -> (String, Vec<usize>, usize) {
    let b = std::fs::read(path).unwrap();
    assert_eq!(&b[..8], b"\x93NUMPY\x01\x00");
    let hl = u16::from_le_bytes([b[8], b[9]]) as usize;
    assert_eq!((10 + hl) % 64, 0);
    let h = std::str::from_utf8(&b[10..10 + hl]).unwrap();
    assert!(h.contains("'fortran_order': False"));
    let descr = h
        .split("'descr': '")
        .nth(1)
        .unwrap()
        .split('\'')
        .next()
        .unwrap()
        .to_string();
    let shape: Vec<usize> = h
        .split("'shape': (")
        .nth(1)
        .unwrap()
        .split(')')
        .next()
        .unwrap()
        .split(',')
        .filter_map(|s| s.trim().parse().ok())
        .collect();
    (descr, shape, b.len() - 10 - hl)
}

#[test]
fn render_writes_all_four_files() {
    let d = tmpdir("four");
    let o = run(
        &[
            "render",
            "paper-16",
            "-o",
            "p.png",
            "--depth",
            "d.npy",
            "--normals",
            "n.npy",
            "--stats",
            "s.json",
            "--size",
            "64x48",
            "--repeat",
            "3",
        ],
        &d,
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let png = std::fs::read(d.join("p.png")).unwrap();
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
    // IHDR: width and height.
    assert_eq!(u32::from_be_bytes(png[16..20].try_into().unwrap()), 64);
    assert_eq!(u32::from_be_bytes(png[20..24].try_into().unwrap()), 48);
    assert_eq!(
        npy(&d.join("d.npy")),
        ("<f4".into(), vec![48, 64], 48 * 64 * 4)
    );
    assert_eq!(
        npy(&d.join("n.npy")),
        ("<f4".into(), vec![48, 64, 3], 48 * 64 * 12)
    );
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("s.json")).unwrap()).unwrap();
    for key in [
        "backend",
        "device",
        "width",
        "height",
        "threads",
        "frame_ms",
        "frame_ms_all",
        "hit_pixels",
        "cell_tests",
    ] {
        assert!(s.get(key).is_some(), "stats lack {key}: {s}");
    }
    assert_eq!(s["backend"], "cpu");
    assert_eq!(s["width"], 64);
    assert_eq!(s["height"], 48);
    assert_eq!(s["frame_ms_all"].as_array().unwrap().len(), 3);
    assert!(s["hit_pixels"].as_u64().unwrap() > 0);
    // No temporary files left behind.
    let names: Vec<String> = std::fs::read_dir(&d)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert!(names.iter().all(|n| !n.ends_with(".tmp")), "{names:?}");
}

#[test]
fn default_output_is_scene_name_png() {
    let d = tmpdir("default");
    let o = run(
        &["render", "sphere", "--size", "16x16", "--threads", "1"],
        &d,
    );
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(d.join("sphere.png").exists());
}

#[test]
fn depth_of_the_sphere_is_exact() {
    let d = tmpdir("depth");
    let o = run(
        &[
            "render", "sphere", "--size", "33x21", "--depth", "d.npy", "-o", "s.png",
        ],
        &d,
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let b = std::fs::read(d.join("d.npy")).unwrap();
    let data: Vec<f32> = b[128..]
        .chunks(4)
        .map(|c| f32::from_le_bytes(c.try_into().unwrap()))
        .collect();
    let (w, h) = (33usize, 21usize);
    let a = w as f64 / h as f64;
    for r in 0..h {
        for c in 0..w {
            let x = a * (-1.0 + (2 * c + 1) as f64 / w as f64);
            let y = 1.0 - (2 * r + 1) as f64 / h as f64;
            let z2 = 0.64 - x * x - y * y;
            let got = data[r * w + c];
            if z2.abs() < 1e-9 {
                continue;
            }
            if z2 < 0.0 {
                assert!(got.is_nan());
            } else {
                assert!(
                    (got as f64 - (1.0 - z2.sqrt())).abs() < 1e-5,
                    "({r},{c}) {got}"
                );
            }
        }
    }
}

#[test]
fn scenes_check_and_backends() {
    let d = tmpdir("info");
    let o = run(&["scenes"], &d);
    assert!(o.status.success());
    let out = String::from_utf8_lossy(&o.stdout);
    for s in ["sphere", "paper-N", "bumps-N"] {
        assert!(out.contains(s), "{out}");
    }
    let o = run(&["check", "bumps-64"], &d);
    assert!(o.status.success(), "{}", stderr(&o));
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(
        out.contains("perturbations: 64") && out.contains("size in bytes"),
        "{out}"
    );
    let o = run(&["backends"], &d);
    assert!(o.status.success());
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(out.contains("cpu") && out.contains("available"), "{out}");
}

#[test]
fn bad_input_exits_2_with_a_located_message() {
    let d = tmpdir("bad");
    std::fs::write(d.join("bad.toml"), "[[object]]\nbase = \"x^3 + y\"\n").unwrap();
    std::fs::write(
        d.join("typo.toml"),
        "[render]\nwidht = 3\n[[object]]\nbase = \"1 - x^2\"\n",
    )
    .unwrap();
    std::fs::write(d.join("syntax.toml"), "[[object]\nbase = 1\n").unwrap();
    std::fs::write(d.join("empty.toml"), "").unwrap();
    let cases: &[(&[&str], &str)] = &[
        (&["render", "bad.toml"], "bad.toml:2:"),
        (&["render", "typo.toml"], "widht"),
        (&["check", "syntax.toml"], "syntax.toml:1"),
        (&["render", "empty.toml"], "object"),
        (&["render", "missing.toml"], "missing.toml"),
        (&["render", "no-such-scene"], "no-such-scene"),
        (&["render", "paper-1000000"], "paper-"),
        (&["render", "sphere", "--size", "0x10"], "--size"),
        (&["render", "sphere", "--size", "abc"], "--size"),
        (&["render", "sphere", "--threads", "0"], "--threads"),
        (&["render", "sphere", "--repeat", "0"], "--repeat"),
        (&["render", "sphere", "--epsilon", "-1"], "--epsilon"),
        (&["render", "sphere", "--epsilon", "nan"], "--epsilon"),
        (&["render", "sphere", "--backend", "nope"], "nope"),
        (&["render", "sphere", "--method", "nope"], "nope"),
        (&["render", "sphere", "--packets", "avx3"], "--packets"),
        (&["render", "sphere", "--bogus"], "--bogus"),
        (&["frobnicate"], "frobnicate"),
        (&["render"], "SCENE"),
    ];
    for (args, needle) in cases {
        let o = run(args, &d);
        let e = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {e}");
        assert!(e.starts_with("error:"), "{args:?}: {e}");
        assert!(e.contains(needle), "{args:?} should mention {needle}: {e}");
        assert_no_panic(&o);
    }
    assert!(stderr(&run(&["render", "bad.toml"], &d)).contains("x^3"));
}

#[test]
fn io_failure_exits_1() {
    let d = tmpdir("io");
    let o = run(
        &[
            "render",
            "sphere",
            "--size",
            "8x8",
            "-o",
            "no/such/dir/x.png",
        ],
        &d,
    );
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(stderr(&o).starts_with("error:"));
    assert_no_panic(&o);
}

#[test]
fn failed_write_keeps_the_previous_file() {
    let d = tmpdir("keep");
    std::fs::write(d.join("s.png"), b"previous").unwrap();
    // The depth file cannot be written (its directory does not exist): the image is written
    // first and completely, and nothing half-written is left for the depth.
    let o = run(
        &[
            "render",
            "sphere",
            "--size",
            "8x8",
            "-o",
            "s.png",
            "--depth",
            "nope/d.npy",
        ],
        &d,
    );
    assert_eq!(o.status.code(), Some(1));
    let png = std::fs::read(d.join("s.png")).unwrap();
    assert_eq!(&png[..4], b"\x89PNG");
    let names: Vec<String> = std::fs::read_dir(&d)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert!(names.iter().all(|n| !n.ends_with(".tmp")), "{names:?}");
}

#[test]
fn example_scenes_render() {
    let d = tmpdir("examples");
    let root = Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap()
        .join("examples");
    let mut n = 0;
    for e in std::fs::read_dir(&root).unwrap() {
        let p = e.unwrap().path();
        if p.extension().is_some_and(|x| x == "toml") {
            let o = run(
                &[
                    "render",
                    p.to_str().unwrap(),
                    "--size",
                    "48x40",
                    "-o",
                    "x.png",
                ],
                &d,
            );
            assert!(o.status.success(), "{}: {}", p.display(), stderr(&o));
            n += 1;
        }
    }
    assert!(n >= 3);
}

#[test]
fn gpu_backends_render_and_reject_cpu_flags() {
    let d = tmpdir("gpu");
    for b in ["wgpu", "vulkan"] {
        let o = fbs()
            .args([
                "render",
                "paper-4",
                "--backend",
                b,
                "--size",
                "24x16",
                "--depth",
                "d.npy",
                "--stats",
                "s.json",
                "-o",
                "g.png",
            ])
            .env("NODEVICE_SELECT", "1")
            .current_dir(&d)
            .output()
            .unwrap();
        assert!(o.status.success(), "{b}: {}", stderr(&o));
        let s: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(d.join("s.json")).unwrap()).unwrap();
        assert_eq!(s["backend"], b);
        assert!(s["hit_pixels"].as_u64().unwrap() > 0);
        let o = run(&["render", "sphere", "--backend", b, "--threads", "2"], &d);
        assert_eq!(o.status.code(), Some(2), "{b}: {}", stderr(&o));
        let o = run(
            &["render", "sphere", "--backend", b, "--method", "march"],
            &d,
        );
        assert_eq!(o.status.code(), Some(2), "{b}: {}", stderr(&o));
        let o = run(
            &["render", "sphere", "--backend", b, "--packets", "off"],
            &d,
        );
        assert_eq!(o.status.code(), Some(2), "{b}: {}", stderr(&o));
    }
}

#[test]
fn packets_flag_gives_the_same_image_at_every_width() {
    let d = tmpdir("packets");
    let mut hashes = Vec::new();
    for p in ["off", "avx2", "avx512"] {
        let o = run(
            &[
                "render",
                "bumps-16",
                "--size",
                "96x80",
                "--packets",
                p,
                "--stats",
                "s.json",
                "-o",
                "p.png",
            ],
            &d,
        );
        assert!(o.status.success(), "{p}: {}", stderr(&o));
        let s: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(d.join("s.json")).unwrap()).unwrap();
        if p == "off" {
            assert!(!s["device"].as_str().unwrap().contains("packets"), "{s}");
        }
        hashes.push(s["image_hash"].as_str().unwrap().to_string());
    }
    assert!(hashes.iter().all(|h| *h == hashes[0]), "{hashes:?}");
}
