//! Animation end to end: `fbs animate` (GIF, PNG sequence, MP4 with and without ffmpeg, errors),
//! `fbs render --frame`, and morphs and offsets rendered by the CPU backend against their
//! sources and closed forms.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use fbs_core::{FlatScene, Frame, RayCaster, Scene, View};

fn fbs() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_fbs"));
    c.env("RUST_BACKTRACE", "1");
    c
}

fn tmpdir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("fbs-anim-{}-{name}", std::process::id()));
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

#[track_caller]
fn assert_exit(o: &Output, code: i32) {
    let e = stderr(o);
    assert_eq!(o.status.code(), Some(code), "{e}");
    assert!(
        !e.contains("panicked") && !e.contains("stack backtrace"),
        "{e}"
    );
}

fn example(name: &str) -> String {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../examples")
        .join(format!("{name}.toml"))
        .to_string_lossy()
        .into_owned()
}

const BLOB: &str = "[render]\nwidth = 40\nheight = 32\n\
[[object]]\nbase = { sphere = { radius = { sin = { amplitude = 0.1, period = 2, offset = 0.5 } } } }\n\
[[object.perturbation]]\nquadric = { sphere = { center = [0, 0.5, 0], radius = 0.2 } }\n\
form_factor = { keys = [[0, 0], [1, 2000]], ease = \"smooth\" }\n";

#[test]
fn animate_writes_a_gif() {
    let d = tmpdir("gif");
    std::fs::write(d.join("blob.toml"), BLOB).unwrap();
    let o = run(
        &[
            "animate",
            "blob.toml",
            "--frames",
            "5",
            "--fps",
            "10",
            "--stats",
            "s.json",
        ],
        &d,
    );
    assert_exit(&o, 0);
    let bytes = std::fs::read(d.join("blob.gif")).unwrap();
    assert_eq!(&bytes[..6], b"GIF89a");
    use image::{AnimationDecoder as _, ImageDecoder as _};
    let dec = image::codecs::gif::GifDecoder::new(std::io::Cursor::new(&bytes)).unwrap();
    assert_eq!(dec.dimensions(), (40, 32));
    let frames = dec.into_frames().collect_frames().unwrap();
    assert_eq!(frames.len(), 5);
    // 10 frames per second: a delay of 100 ms each
    let delays: Vec<(u32, u32)> = frames.iter().map(|f| f.delay().numer_denom_ms()).collect();
    assert!(delays.iter().all(|&d| d == (100, 1)), "{delays:?}");
    // opaque frames of the rendered size, not all the same (the blob breathes)
    assert!(frames.iter().all(|f| f.buffer().dimensions() == (40, 32)));
    assert!(frames
        .iter()
        .all(|f| f.buffer().pixels().all(|p| p[3] == 255)));
    assert_ne!(frames[0].buffer(), frames[2].buffer());
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("s.json")).unwrap()).unwrap();
    assert_eq!(s["frames"], 5);
    assert_eq!(s["frame_ms_all"].as_array().unwrap().len(), 5);
    assert_eq!(s["to"], 2.0); // the duration: one period
    assert!(s["fps_render"].as_f64().unwrap() > 0.0);
    let names: Vec<String> = std::fs::read_dir(&d)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert!(names.iter().all(|n| !n.ends_with(".tmp")), "{names:?}");
}

#[test]
fn animate_writes_a_png_sequence() {
    let d = tmpdir("pngs");
    let o = run(
        &[
            "animate",
            &example("cutaway"),
            "--frames",
            "3",
            "--size",
            "24x20",
            "-o",
            "out",
            "--threads",
            "1",
        ],
        &d,
    );
    assert_exit(&o, 0);
    for i in 0..3 {
        let png = std::fs::read(d.join(format!("out/frame-{i:04}.png"))).unwrap();
        assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
        assert_eq!(u32::from_be_bytes(png[16..20].try_into().unwrap()), 24);
        assert_eq!(u32::from_be_bytes(png[20..24].try_into().unwrap()), 20);
    }
    assert!(!d.join("out/frame-0003.png").exists());
    // the same frames with --from and --to: t = 1, 2
    let o = run(
        &[
            "animate",
            &example("cutaway"),
            "--frames",
            "2",
            "--from",
            "1",
            "--to",
            "3",
            "--size",
            "24x20",
            "-o",
            "again",
        ],
        &d,
    );
    assert_exit(&o, 0);
    let o = run(
        &[
            "render",
            &example("cutaway"),
            "--frame",
            "2",
            "--size",
            "24x20",
            "-o",
            "t2.png",
        ],
        &d,
    );
    assert_exit(&o, 0);
    assert_eq!(
        std::fs::read(d.join("again/frame-0001.png")).unwrap(),
        std::fs::read(d.join("t2.png")).unwrap()
    );
}

#[test]
fn mp4_without_ffmpeg_is_a_clear_error() {
    let d = tmpdir("mp4-none");
    // a PATH without ffmpeg on it
    let empty = d.join("empty-path");
    std::fs::create_dir_all(&empty).unwrap();
    let o = fbs()
        .args([
            "animate", "sphere", "--frames", "2", "--size", "16x16", "-o", "a.mp4",
        ])
        .env("PATH", &empty)
        .current_dir(&d)
        .output()
        .unwrap();
    assert_exit(&o, 1);
    let e = stderr(&o);
    assert!(
        e.starts_with("error: ") && e.contains("ffmpeg is not installed"),
        "{e}"
    );
    assert!(e.contains(".gif") && e.contains("PNG sequence"), "{e}");
    assert!(!d.join("a.mp4").exists());
}

/// Whether `tool -version` runs.
fn have(tool: &str) -> bool {
    Command::new(tool)
        .arg("-version")
        .output()
        .is_ok_and(|o| o.status.success())
}

/// The first video stream of `path` as ffprobe sees it: (frames decoded, width, height,
/// frame rate, codec).
fn probe(path: &Path) -> (u64, u64, u64, String, String) {
    let o = Command::new("ffprobe")
        .args([
            "-v",
            "error",
            "-select_streams",
            "v:0",
            "-count_frames",
            "-show_entries",
            "stream=nb_read_frames,width,height,r_frame_rate,codec_name",
            "-of",
            "json",
        ])
        .arg(path)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let s = &v["streams"][0];
    let num = |k: &str| -> u64 {
        match &s[k] {
            serde_json::Value::String(t) => t.parse().unwrap(),
            other => other.as_u64().unwrap_or_else(|| panic!("{k}: {v}")),
        }
    };
    (
        num("nb_read_frames"),
        num("width"),
        num("height"),
        s["r_frame_rate"].as_str().unwrap().to_string(),
        s["codec_name"].as_str().unwrap().to_string(),
    )
}

#[test]
fn mp4_has_the_frames_and_size() {
    if !(have("ffmpeg") && have("ffprobe")) {
        // `.ci/test` installs Debian's ffmpeg, so under CI its absence is a failure
        assert!(
            std::env::var_os("CI").is_none(),
            "ffmpeg and ffprobe must be installed under CI (.ci/test installs them)"
        );
        eprintln!("skipped: ffmpeg or ffprobe not installed (CI installs them)");
        return;
    }
    let d = tmpdir("mp4");
    std::fs::write(d.join("blob.toml"), BLOB).unwrap();
    let o = run(
        &[
            "animate",
            "blob.toml",
            "--frames",
            "7",
            "--fps",
            "12",
            "--threads",
            "1",
            "-o",
            "blob.mp4",
        ],
        &d,
    );
    assert_exit(&o, 0);
    assert_eq!(
        probe(&d.join("blob.mp4")),
        (7, 40, 32, "12/1".to_string(), "h264".to_string())
    );
    // an odd size is padded to even sides (H.264 with 4:2:0 chroma needs them)
    let o = run(
        &[
            "animate", "sphere", "--frames", "3", "--fps", "5", "--size", "21x15", "-o", "odd.mp4",
        ],
        &d,
    );
    assert_exit(&o, 0);
    assert_eq!(
        probe(&d.join("odd.mp4")),
        (3, 22, 16, "5/1".to_string(), "h264".to_string())
    );
    let names: Vec<String> = std::fs::read_dir(&d)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert!(names.iter().all(|n| !n.ends_with(".tmp")), "{names:?}");
}

#[test]
fn bad_tracks_and_flags_exit_2() {
    let d = tmpdir("bad");
    std::fs::write(
        d.join("bad.toml"),
        "[[object]]\nbase = { sphere = { radius = { keys = [[1, 0.5], [0.5, 0.6]] } } }\n",
    )
    .unwrap();
    for cmd in ["animate", "render", "check"] {
        let o = run(&[cmd, "bad.toml"], &d);
        assert_exit(&o, 2);
        let e = stderr(&o);
        assert!(
            e.starts_with("error: bad.toml:2:51: at `object[0].base.sphere.radius.keys[1][0]`: key times must increase"),
            "{cmd}: {e}"
        );
    }
    std::fs::write(
        d.join("period.toml"),
        "[[object]]\nbase = { sphere = { radius = { sin = { amplitude = 0.1, period = -1 } } } }\n",
    )
    .unwrap();
    let o = run(&["animate", "period.toml"], &d);
    assert_exit(&o, 2);
    assert!(stderr(&o).contains("period.toml:2:66: at `object[0].base.sphere.radius.sin.period`: the period must be > 0"), "{}", stderr(&o));
    // a value that goes wrong at a later time: reported before anything is rendered
    std::fs::write(
        d.join("late.toml"),
        "[[object]]\nbase = { sphere = { radius = { keys = [[0, 0.5], [1, -0.5]] } } }\n",
    )
    .unwrap();
    let o = run(
        &["animate", "late.toml", "--frames", "4", "-o", "late.gif"],
        &d,
    );
    assert_exit(&o, 2);
    assert!(stderr(&o).contains("late.toml:2:30: at `object[0].base.sphere.radius`: when t = 0.5: radius must be positive, found 0"), "{}", stderr(&o));
    assert!(!d.join("late.gif").exists());
    let o = run(
        &["render", "late.toml", "--frame", "0.75", "--size", "8x8"],
        &d,
    );
    assert_exit(&o, 2);
    let o = run(
        &["render", "late.toml", "--frame", "0.25", "--size", "8x8"],
        &d,
    );
    assert_exit(&o, 0);
    for args in [
        &["animate", "sphere", "--frames", "0"][..],
        &["animate", "sphere", "--fps", "0"],
        &["animate", "sphere", "--from", "2", "--to", "1"],
        &["animate", "sphere", "-o", "a.png"],
        &["animate", "sphere", "-o", "a.avi"],
        &["animate", "sphere", "--threads", "0"],
        &["animate", "nosuch.toml"],
    ] {
        let o = run(args, &d);
        assert_exit(&o, 2);
        assert!(
            stderr(&o).starts_with("error: "),
            "{args:?}: {}",
            stderr(&o)
        );
    }
}

// ---------------------------------------------------------------- rendered by the CPU backend

fn render(scene: &Scene, w: u32, h: u32) -> Frame {
    let mut c = fbs_cpu::CpuCaster::new(Some(1)).unwrap();
    c.render(&FlatScene::lower(scene).unwrap(), &View::new(w, h))
        .unwrap()
}

fn depth_bits(f: &Frame) -> Vec<u32> {
    f.depth.iter().map(|d| d.to_bits()).collect()
}

fn parse(text: &str) -> fbs_core::AnimatedScene {
    fbs_core::load::parse_animated(text, "t.toml", "t").unwrap_or_else(|e| panic!("{e}"))
}

#[test]
fn morph_at_0_and_1_renders_as_its_sources() {
    let text = std::fs::read_to_string(example("morph")).unwrap();
    let a = parse(&text);
    // the sources alone, turned like the morph (the morph's rotate track is [15, 0, 0] at t = 0)
    let alone = |name: &str, turn: &str| {
        let t = text.split("[[object]]\nname = \"shape\"").next().unwrap();
        let t = format!("{t}[scene]\ncombine = \"{name}\"\n");
        let mut s = parse(&t).at(0.0).unwrap();
        let m = fbs_core::affine_from_srt(
            glam::DVec3::ONE,
            glam::DVec3::new(15.0, if turn == "half" { 180.0 } else { 0.0 }, 0.0),
            glam::DVec3::ZERO,
        );
        let i = s
            .objects
            .iter()
            .position(|o| o.name.as_deref() == Some(name))
            .unwrap();
        s.objects[i].form = s.objects[i].form.transformed(&m);
        s
    };
    for (t, name, turn) in [
        (0.0, "crown", "none"),
        (2.0, "pebble", "half"),
        (4.0, "crown", "full"),
    ] {
        let morph = a.at(t).unwrap();
        let src = alone(name, turn);
        let (fm, fs) = (render(&morph, 64, 64), render(&src, 64, 64));
        assert!(fm.count_hits() > 500, "t = {t}");
        if turn == "full" {
            // 360 degrees is the identity only up to rounding
            let diff = fm
                .depth
                .iter()
                .zip(&fs.depth)
                .filter(|(a, b)| a.is_nan() != b.is_nan() || (**a - **b).abs() > 1e-4)
                .count();
            assert!(diff <= 2, "t = {t}: {diff} pixels differ");
        } else {
            assert_eq!(
                depth_bits(&fm),
                depth_bits(&fs),
                "t = {t}: the morph differs from {name}"
            );
        }
    }
}

#[test]
fn offset_sphere_has_the_closed_form_depth() {
    let a = parse("[[object]]\nbase = { sphere = { radius = 0.8 } }\noffset = { keys = [[0, 0.15], [1, -0.17]] }\n");
    for (t, r2) in [(0.0, 0.49), (1.0, 0.81)] {
        let f = render(&a.at(t).unwrap(), 48, 48);
        let mut hits = 0;
        for row in 0..48 {
            for col in 0..48 {
                let x = -1.0 + (2.0 * col as f64 + 1.0) / 48.0;
                let y = 1.0 - (2.0 * row as f64 + 1.0) / 48.0;
                let d = f.depth[row * 48 + col] as f64;
                let q = r2 - x * x - y * y;
                if q.abs() < 1e-3 {
                    continue; // at the silhouette
                }
                if q > 0.0 {
                    hits += 1;
                    let want = 1.0 - q.sqrt();
                    assert!(
                        (d - want).abs() < 2e-5,
                        "t {t} pixel ({row}, {col}): {d} vs {want}"
                    );
                } else {
                    assert!(d.is_nan(), "t {t} pixel ({row}, {col}): {d}");
                }
            }
        }
        assert!(hits > 100);
    }
}

#[test]
fn unreferenced_objects_do_not_change_the_image() {
    // morph sources stay in the scene (not in its program): their perturbations must not leak
    // into the rendered object
    let two = "[[object]]\nname = \"a\"\nbase = { sphere = { radius = 0.5 } }\n\
               [[object]]\nname = \"b\"\nbase = { sphere = { radius = 0.5 } }\n\
               [[object.perturbation]]\nquadric = { sphere = { center = [0, 0, 0.5], radius = 0.3 } }\nform_factor = 500\n\
               [scene]\ncombine = \"a\"\n";
    let one = "[[object]]\nname = \"a\"\nbase = { sphere = { radius = 0.5 } }\n";
    let (f2, f1) = (
        render(&parse(two).at(0.0).unwrap(), 32, 32),
        render(&parse(one).at(0.0).unwrap(), 32, 32),
    );
    assert_eq!(depth_bits(&f2), depth_bits(&f1));
}
