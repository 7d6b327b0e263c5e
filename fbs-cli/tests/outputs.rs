//! The float outputs by extension: `--depth` and `--normals` as `.exr` hold the same values as
//! the `.npy` files of the same frame, NaN on misses included; other extensions are bad input.
//! The `--stats` files of render and animate have their keys.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn tmpdir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("fbs-out-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn run(args: &[&str], dir: &Path) -> Output {
    Command::new(env!("CARGO_BIN_EXE_fbs"))
        .env("RUST_BACKTRACE", "1")
        .args(args)
        .current_dir(dir)
        .output()
        .unwrap()
}

#[track_caller]
fn assert_exit(o: &Output, code: i32) {
    let e = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(code), "{e}");
    assert!(!e.contains("panicked"), "{e}");
}

/// The `<f4` payload of a .npy file and its shape.
fn npy(path: &Path) -> (Vec<usize>, Vec<f32>) {
    let b = std::fs::read(path).unwrap();
    assert_eq!(&b[..8], b"\x93NUMPY\x01\x00");
    let hl = u16::from_le_bytes([b[8], b[9]]) as usize;
    let header = std::str::from_utf8(&b[10..10 + hl]).unwrap();
    assert!(header.contains("'descr': '<f4'"), "{header}");
    let shape = header.split('(').nth(1).unwrap().split(')').next().unwrap();
    let shape: Vec<usize> = shape
        .split(',')
        .filter(|s| !s.trim().is_empty())
        .map(|s| s.trim().parse().unwrap())
        .collect();
    let data = b[10 + hl..]
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes(c.try_into().unwrap()))
        .collect();
    (shape, data)
}

/// An image's size and its named channels (name, samples in rows from the top).
type Channels = ((usize, usize), Vec<(String, Vec<f32>)>);

/// The size and the `FLOAT` channels of an OpenEXR file.
fn exr(path: &Path) -> Channels {
    use exr::prelude::*;
    let image = read()
        .no_deep_data()
        .largest_resolution_level()
        .all_channels()
        .first_valid_layer()
        .all_attributes()
        .from_file(path)
        .unwrap();
    let layer = image.layer_data;
    let channels = layer
        .channel_data
        .list
        .into_iter()
        .map(|c| {
            let FlatSamples::F32(v) = c.sample_data else {
                panic!("channel {} is not FLOAT", c.name)
            };
            (c.name.to_string(), v)
        })
        .collect();
    ((layer.size.0, layer.size.1), channels)
}

fn bits(v: &[f32]) -> Vec<u32> {
    v.iter().map(|x| x.to_bits()).collect()
}

#[test]
fn exr_holds_the_npy_values() {
    let d = tmpdir("exr");
    // 48x40 of paper-16: hits and misses, and a non-square frame to catch swapped axes
    for ext in ["npy", "exr"] {
        let o = run(
            &[
                "render",
                "paper-16",
                "--size",
                "48x40",
                "--threads",
                "1",
                "-o",
                &format!("{ext}.png"),
                "--depth",
                &format!("d.{ext}"),
                "--normals",
                &format!("n.{ext}"),
            ],
            &d,
        );
        assert_exit(&o, 0);
    }
    let (dshape, depth) = npy(&d.join("d.npy"));
    let (nshape, normals) = npy(&d.join("n.npy"));
    assert_eq!((dshape, nshape), (vec![40, 48], vec![40, 48, 3]));
    let misses = depth.iter().filter(|v| v.is_nan()).count();
    assert!(misses > 0 && misses < depth.len(), "{misses} misses");

    let (size, z) = exr(&d.join("d.exr"));
    assert_eq!(size, (48, 40));
    assert_eq!(z.len(), 1);
    assert_eq!(z[0].0, "Z");
    assert_eq!(bits(&z[0].1), bits(&depth));

    let (size, rgb) = exr(&d.join("n.exr"));
    assert_eq!(size, (48, 40));
    let names: Vec<&str> = rgb.iter().map(|(n, _)| n.as_str()).collect();
    assert_eq!(names, ["B", "G", "R"]); // stored sorted by name
    for (k, name) in ["R", "G", "B"].iter().enumerate() {
        let got = &rgb.iter().find(|(n, _)| n == name).unwrap().1;
        let want: Vec<f32> = normals.iter().skip(k).step_by(3).copied().collect();
        assert_eq!(bits(got), bits(&want), "channel {name}");
    }
    // the image is the same either way, and nothing temporary is left
    assert_eq!(
        std::fs::read(d.join("npy.png")).unwrap(),
        std::fs::read(d.join("exr.png")).unwrap()
    );
    for e in std::fs::read_dir(&d).unwrap() {
        let n = e.unwrap().file_name().to_string_lossy().into_owned();
        assert!(!n.ends_with(".tmp"), "{n}");
    }
}

#[test]
fn unknown_float_extensions_exit_2_before_rendering() {
    let d = tmpdir("ext");
    for (flag, file) in [
        ("--depth", "d.png"),
        ("--normals", "n.txt"),
        ("--depth", "depth"),
    ] {
        let o = run(&["render", "sphere", "-o", "s.png", flag, file], &d);
        assert_exit(&o, 2);
        let e = String::from_utf8_lossy(&o.stderr);
        assert!(e.starts_with("error: "), "{e}");
        assert!(e.contains(flag) && e.contains(file), "{e}");
        assert!(e.contains(".npy") && e.contains(".exr"), "{e}");
        assert!(!d.join("s.png").exists() && !d.join(file).exists());
    }
}

/// The keys of a JSON object, sorted.
fn keys(path: &Path) -> (Vec<String>, serde_json::Value) {
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    let mut k: Vec<String> = v.as_object().unwrap().keys().cloned().collect();
    k.sort();
    (k, v)
}

#[test]
fn stats_files_have_their_keys() {
    let d = tmpdir("stats");
    let o = run(
        &[
            "render", "sphere", "--size", "20x10", "--repeat", "2", "-o", "s.png", "--stats",
            "r.json",
        ],
        &d,
    );
    assert_exit(&o, 0);
    let (k, v) = keys(&d.join("r.json"));
    let mut want = vec![
        "scene",
        "backend",
        "method",
        "device",
        "width",
        "height",
        "threads",
        "epsilon",
        "perturbations",
        "frame_ms",
        "frame_ms_all",
        "gpu_ms",
        "gpu_ms_all",
        "gpu_pass_ms",
        "hit_pixels",
        "cell_tests",
        "terms_evaluated",
        "cell_tests_per_pixel",
        "terms_per_pixel",
        "image_hash",
    ];
    want.sort();
    assert_eq!(k, want);
    assert_eq!(v["scene"], "sphere");
    // The CPU backend has no GPU passes to time.
    assert!(v["gpu_pass_ms"].is_null(), "{}", v["gpu_pass_ms"]);
    assert_eq!(v["method"], "taylor");
    assert_eq!(
        (v["width"].as_u64(), v["height"].as_u64()),
        (Some(20), Some(10))
    );
    assert_eq!(v["frame_ms_all"].as_array().unwrap().len(), 2);
    assert!(v["gpu_ms"].is_null(), "{v}"); // the CPU backend has no GPU time
    assert_eq!(v["gpu_ms_all"], serde_json::json!([]));
    let hash = v["image_hash"].as_str().unwrap();
    assert!(hash.len() == 16 && hash.chars().all(|c| c.is_ascii_hexdigit()));
    let per_pixel = v["cell_tests"].as_f64().unwrap() / 200.0;
    assert_eq!(v["cell_tests_per_pixel"].as_f64().unwrap(), per_pixel);

    let o = run(
        &[
            "animate", "sphere", "--frames", "2", "--size", "16x16", "-o", "a", "--stats", "a.json",
        ],
        &d,
    );
    assert_exit(&o, 0);
    let (k, v) = keys(&d.join("a.json"));
    let mut want = vec![
        "scene",
        "backend",
        "device",
        "width",
        "height",
        "threads",
        "frames",
        "from",
        "to",
        "fps_playback",
        "frame_ms",
        "frame_ms_all",
        "scene_ms_all",
        "fps_render",
        "fps_wall",
        "wall_s",
        "hit_pixels",
        "cell_tests",
    ];
    want.sort();
    assert_eq!(k, want);
    assert_eq!(v["frames"], 2);
    assert_eq!(v["scene_ms_all"].as_array().unwrap().len(), 2);
}
