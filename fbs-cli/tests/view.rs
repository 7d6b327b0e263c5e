//! End-to-end tests of `fbs view`, run headless: each test starts the viewer under its own
//! Xvfb server (`xvfb-run`, which the test command installs) with a `--script`, and the
//! viewer presents on Mesa's software Vulkan driver. A window that cannot open fails the test.
//!
//! What the window shows is compared with `fbs render --camera` of the saved camera, within
//! the conformance suite's colour tolerance.

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::sync::Mutex;
use std::time::{Duration, Instant};

use fbs_tests::{Precision, Tolerances};

/// The viewers run one at a time: each renders on every core.
static ONE_AT_A_TIME: Mutex<()> = Mutex::new(());

/// Longest a viewer run may take before the test fails.
const TIMEOUT: Duration = Duration::from_secs(240);

fn fbs() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_fbs"));
    c.env("RUST_BACKTRACE", "1").env("NODEVICE_SELECT", "1");
    c
}

fn tmpdir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("fbs-view-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Start `fbs view ARGS --script SCRIPT` under a new Xvfb server in `dir`.
fn spawn_view(dir: &Path, args: &[&str], script: &str) -> std::process::Child {
    use std::os::unix::process::CommandExt as _;
    let s = dir.join("script.txt");
    std::fs::write(&s, script).unwrap();
    let mut c = Command::new("xvfb-run");
    c.args([
        "-a",
        "-s",
        "-screen 0 1280x1024x24",
        env!("CARGO_BIN_EXE_fbs"),
        "view",
    ])
    .args(args)
    .arg("--script")
    .arg(&s)
    .current_dir(dir)
    .env("RUST_BACKTRACE", "1")
    .env("NODEVICE_SELECT", "1")
    .stdout(Stdio::piped())
    .stderr(Stdio::piped())
    .process_group(0);
    c.spawn()
        .expect("xvfb-run must be installed (the test command installs xvfb and xauth)")
}

/// Wait for a viewer run, killing it (and its Xvfb) after `TIMEOUT`.
fn finish(mut child: std::process::Child) -> Output {
    let start = Instant::now();
    loop {
        if child.try_wait().unwrap().is_some() {
            return child.wait_with_output().unwrap();
        }
        if start.elapsed() > TIMEOUT {
            let _ = Command::new("kill")
                .args(["-KILL", "--", &format!("-{}", child.id())])
                .status();
            let o = child.wait_with_output().unwrap();
            panic!(
                "fbs view did not finish within {} s; stderr: {}",
                TIMEOUT.as_secs(),
                String::from_utf8_lossy(&o.stderr)
            );
        }
        std::thread::sleep(Duration::from_millis(50));
    }
}

fn view(dir: &Path, args: &[&str], script: &str) -> Output {
    finish(spawn_view(dir, args, script))
}

fn ok(o: &Output) {
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(
        o.status.success(),
        "exit {:?}; stderr: {e}",
        o.status.code()
    );
    assert!(!e.contains("panicked"), "{e}");
}

fn render(dir: &Path, args: &[&str]) {
    let o = fbs()
        .arg("render")
        .args(args)
        .current_dir(dir)
        .output()
        .unwrap();
    ok(&o);
}

fn png(path: &Path) -> (u32, u32, Vec<u8>) {
    let img = image::open(path).unwrap().to_rgb8();
    (img.width(), img.height(), img.into_raw())
}

/// The fraction of pixels whose channels differ by more than the conformance colour step.
fn differing(a: &Path, b: &Path, tol: &Tolerances) -> f64 {
    let (wa, ha, pa) = png(a);
    let (wb, hb, pb) = png(b);
    assert_eq!(
        (wa, ha),
        (wb, hb),
        "{} and {} differ in size",
        a.display(),
        b.display()
    );
    let bad = pa
        .chunks(3)
        .zip(pb.chunks(3))
        .filter(|(p, q)| {
            p.iter()
                .zip(q.iter())
                .any(|(x, y)| x.abs_diff(*y) > tol.colour_step)
        })
        .count();
    bad as f64 / (wa * ha) as f64
}

fn assert_same(a: &Path, b: &Path, precision: Precision) {
    let tol = Tolerances::new(precision, 1e-5);
    let f = differing(a, b, &tol);
    assert!(
        f <= 1.0 - tol.colour_fraction,
        "{} and {}: {:.3}% of pixels differ by more than {} steps (at most {:.3}% may)",
        a.display(),
        b.display(),
        f * 100.0,
        tol.colour_step,
        (1.0 - tol.colour_fraction) * 100.0
    );
}

fn status(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

fn examples() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples")
}

/// The cpu backend's pixels reach the window through the CPU; the wgpu backend renders on the
/// window's own device and its texture is drawn there (the status's `present`).
fn assert_present(s: &serde_json::Value, backend: &str) {
    let p = s["present"].as_str().unwrap_or_default();
    match backend {
        "wgpu" => assert_eq!(p, "device", "{s}"),
        _ => assert!(p == "copied" || p == "uploaded", "{s}"),
    }
}

#[test]
fn after_orbit_and_zoom_the_window_shows_what_render_gives_for_the_saved_camera() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let persp = examples().join("perspective.toml");
    let persp = persp.to_str().unwrap();
    for (backend, name, scene) in [
        ("cpu", "ortho", "bumps-16"),
        ("cpu", "persp", persp),
        ("wgpu", "ortho", "bumps-16"),
        ("wgpu", "persp", persp),
    ] {
        let d = tmpdir(&format!("orbit-{backend}-{name}"));
        // The wgpu backend's f32 frames against the f64 reference: the f32 tolerance.
        let precision = if backend == "cpu" {
            Precision::F64
        } else {
            Precision::F32
        };
        let o = view(
            &d,
            &[scene, "--size", "320x240", "--backend", backend],
            "wait 1\nscreenshot home.png\ndrag 60 25\nwait 1\ndrag 30 -10\nwheel 2\npan 12 -6\n\
             wait 2\nscreenshot moved.png\ncamera cam.toml\nstatus status.json\nquit\n",
        );
        ok(&o);
        render(
            &d,
            &[
                scene,
                "--size",
                "320x240",
                "--camera",
                "cam.toml",
                "-o",
                "render.png",
            ],
        );
        assert_same(&d.join("moved.png"), &d.join("render.png"), precision);
        // The camera did move: the view is not the scene's own.
        let tol = Tolerances::new(Precision::F64, 1e-5);
        assert!(differing(&d.join("home.png"), &d.join("moved.png"), &tol) > 0.05);
        render(&d, &[scene, "--size", "320x240", "-o", "plain.png"]);
        assert_same(&d.join("home.png"), &d.join("plain.png"), precision);
        let s = status(&d.join("status.json"));
        assert_eq!(s["backend"], backend);
        assert_present(&s, backend);
        assert!(s["error"].is_null());
        assert!(s["device"].as_str().is_some_and(|d| !d.is_empty()));
        assert!(s["frame_ms"].as_f64().is_some() && s["fps"].as_f64().is_some());
        assert_eq!(s["time"].as_f64(), Some(0.0));
        let cam = std::fs::read_to_string(d.join("cam.toml")).unwrap();
        assert!(cam.starts_with("[camera]\n"), "{cam}");
    }
}

/// Wait until the viewer has written `path` (a status file the script writes when it is ready
/// for the test's next step).
fn await_file(path: &Path, child: &mut std::process::Child) {
    let start = Instant::now();
    while !path.exists() {
        if let Some(s) = child.try_wait().unwrap() {
            panic!("fbs view exited ({s}) before writing {}", path.display());
        }
        assert!(start.elapsed() < TIMEOUT, "no {} in time", path.display());
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[test]
fn a_bad_save_shows_the_error_and_keeps_the_image_and_a_good_save_changes_it() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let d = tmpdir("reload");
    let scene = d.join("blob.toml");
    let good = std::fs::read_to_string(examples().join("blob.toml")).unwrap();
    std::fs::write(&scene, &good).unwrap();
    let mut child = spawn_view(
        &d,
        &["blob.toml", "--size", "200x150"],
        "wait 1\nscreenshot before.png\nstatus ready1.json\nwait-reload\nstatus bad.json\n\
         screenshot kept.png\nstatus ready2.json\nwait-reload\nscreenshot after.png\n\
         status good.json\nquit\n",
    );
    await_file(&d.join("ready1.json"), &mut child);
    // A bad save: a number where a table is expected, on line 3.
    std::fs::write(&scene, "# broken\n[render]\nwidth = \"wide\"\n").unwrap();
    await_file(&d.join("ready2.json"), &mut child);
    let changed = good.replacen("color = [0.85, 0.5, 0.3]", "color = [0.2, 0.4, 0.9]", 1);
    assert_ne!(changed, good);
    std::fs::write(&scene, &changed).unwrap();
    let o = finish(child);
    ok(&o);
    let bad = status(&d.join("bad.json"));
    let e = bad["error"].as_str().expect("the refused save's error");
    assert!(
        e.contains("blob.toml:3:"),
        "the error names file, line and column: {e}"
    );
    assert_same(&d.join("before.png"), &d.join("kept.png"), Precision::F64);
    let good = status(&d.join("good.json"));
    assert!(good["error"].is_null(), "{good}");
    let tol = Tolerances::new(Precision::F64, 1e-5);
    assert!(differing(&d.join("before.png"), &d.join("after.png"), &tol) > 0.05);
    render(&d, &["blob.toml", "--size", "200x150", "-o", "render.png"]);
    assert_same(&d.join("after.png"), &d.join("render.png"), Precision::F64);
}

#[test]
fn every_backend_opens_and_the_backend_switches_while_running() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    for backend in ["cpu", "wgpu", "vulkan"] {
        let d = tmpdir(&format!("backend-{backend}"));
        let o = view(
            &d,
            &["paper-16", "--size", "160x120", "--backend", backend],
            "wait 1\nscreenshot shot.png\nstatus status.json\nquit\n",
        );
        ok(&o);
        let s = status(&d.join("status.json"));
        assert_eq!(s["backend"], backend);
        assert_present(&s, backend);
        render(
            &d,
            &[
                "paper-16",
                "--size",
                "160x120",
                "--backend",
                backend,
                "-o",
                "r.png",
            ],
        );
        let precision = if backend == "cpu" {
            Precision::F64
        } else {
            Precision::F32
        };
        assert_same(&d.join("shot.png"), &d.join("r.png"), precision);
    }
    let d = tmpdir("switch");
    let o = view(
        &d,
        &["sphere", "--size", "96x96"],
        "wait 1\nkey b\nwait 1\nscreenshot wgpu.png\nstatus wgpu.json\nkey b\nwait 1\n\
         screenshot vulkan.png\nstatus vulkan.json\nkey b\nwait 1\nstatus cpu.json\nquit\n",
    );
    ok(&o);
    for b in ["wgpu", "vulkan", "cpu"] {
        let s = status(&d.join(format!("{b}.json")));
        assert_eq!(s["backend"], b);
        assert_present(&s, b);
    }
    // Switched to while running, wgpu renders on the window's device too, and the frame
    // drawn there is the one render gives.
    render(&d, &["sphere", "--size", "96x96", "-o", "r.png"]);
    for b in ["wgpu", "vulkan"] {
        assert_same(
            &d.join(format!("{b}.png")),
            &d.join("r.png"),
            Precision::F32,
        );
    }
}

#[test]
fn an_animated_scene_plays_pauses_and_scrubs() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let d = tmpdir("time");
    let morph = examples().join("morph.toml");
    let morph = morph.to_str().unwrap();
    let o = view(
        &d,
        &[morph, "--size", "128x128"],
        "wait 3\nstatus playing.json\ntime 1.5\nscreenshot t15.png\nstatus paused.json\n\
         key right\nstatus stepped.json\nkey space\nwait 2\nstatus again.json\nquit\n",
    );
    ok(&o);
    assert_eq!(status(&d.join("playing.json"))["playing"], true);
    let p = status(&d.join("paused.json"));
    assert_eq!(
        (p["playing"].as_bool(), p["time"].as_f64()),
        (Some(false), Some(1.5))
    );
    let t = status(&d.join("stepped.json"))["time"].as_f64().unwrap();
    assert!((t - (1.5 + 1.0 / 24.0)).abs() < 1e-9, "{t}");
    assert_eq!(status(&d.join("again.json"))["playing"], true);
    render(
        &d,
        &[morph, "--size", "128x128", "--frame", "1.5", "-o", "r.png"],
    );
    assert_same(&d.join("t15.png"), &d.join("r.png"), Precision::F64);
}

#[test]
fn orbited_while_it_plays_the_camera_comes_to_rest_for_a_screenshot() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let d = tmpdir("orbit-playing");
    let blob = examples().join("breathing-blob.toml");
    // A large window: frames are always in flight while the animation plays.
    let o = view(
        &d,
        &[blob.to_str().unwrap(), "--size", "1024x768"],
        "wait 3\ndrag 20 0\nwait 1\ndrag 20 0\nwait 2\nscreenshot orbited.png\n\
         status orbited.json\nquit\n",
    );
    ok(&o);
    let s = status(&d.join("orbited.json"));
    assert_eq!(s["playing"], true);
    assert!(s["error"].is_null(), "{s}");
    assert_eq!(png(&d.join("orbited.png")).0, 1024);
}

#[test]
fn quitting_or_escape_closes_the_window_with_exit_0() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    for script in ["quit\n", "wait 1\nkey escape\n"] {
        let d = tmpdir("quit");
        let o = view(&d, &["sphere", "--size", "64x64"], script);
        ok(&o);
    }
}

#[test]
fn bad_script_lines_and_flags_exit_2_with_the_line_number() {
    let d = tmpdir("bad-script");
    for (script, want) in [
        ("wait 1\nfly 3\n", "script.txt:2: unknown command `fly`"),
        ("\ndrag 1\n", "script.txt:2: `drag` takes 2 arguments"),
        ("key f13\n", "script.txt:1: unknown key `f13`"),
    ] {
        std::fs::write(d.join("script.txt"), script).unwrap();
        let o = fbs()
            .args(["view", "sphere", "--script", "script.txt"])
            .current_dir(&d)
            .output()
            .unwrap();
        assert_eq!(o.status.code(), Some(2));
        let e = String::from_utf8_lossy(&o.stderr);
        assert!(e.starts_with("error: ") && e.contains(want), "{e}");
    }
    for args in [
        &["view", "sphere", "--backend", "opengl"][..],
        &["view", "sphere", "--size", "0x3"],
        &["view", "no-such-scene"],
        &["view", "sphere", "--threads", "2", "--backend", "wgpu"],
        &["view", "sphere", "--script", "/dev/zero"],
        &["view", "sphere", "--camera", "/dev/zero"],
    ] {
        let o = fbs().args(args).current_dir(&d).output().unwrap();
        assert_eq!(o.status.code(), Some(2), "{args:?}");
    }
}

#[test]
fn without_a_display_the_viewer_fails_with_exit_1() {
    let o = fbs()
        .args(["view", "sphere"])
        .env_remove("DISPLAY")
        .env_remove("WAYLAND_DISPLAY")
        .env_remove("WAYLAND_SOCKET")
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(1));
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(e.starts_with("error: cannot open a window"), "{e}");
}

#[test]
fn render_accepts_a_camera_file_and_names_its_errors() {
    let d = tmpdir("camera-file");
    std::fs::write(
        d.join("c.toml"),
        "[camera]\nprojection = \"orthographic\"\nzoom = 0\n",
    )
    .unwrap();
    let o = fbs()
        .args(["render", "sphere", "--camera", "c.toml", "--size", "8x8"])
        .current_dir(&d)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(e.contains("c.toml:3:") && e.contains("camera.zoom"), "{e}");
    // The default camera written out renders the same frame as no camera file.
    std::fs::write(
        d.join("c.toml"),
        "[camera]\nprojection = \"orthographic\"\n",
    )
    .unwrap();
    render(
        &d,
        &[
            "bumps-8", "--size", "64x48", "--camera", "c.toml", "-o", "a.png",
        ],
    );
    render(&d, &["bumps-8", "--size", "64x48", "-o", "b.png"]);
    assert_eq!(png(&d.join("a.png")), png(&d.join("b.png")));
    // Looking at the sphere along +x from twice as far out: the rays start on the face
    // x = -2 of the view volume [-2, 2]^3, and depth comes back in scene units.
    std::fs::write(
        d.join("side.toml"),
        "[camera]\nprojection = \"orthographic\"\nforward = [1, 0, 0]\nzoom = 0.5\n",
    )
    .unwrap();
    render(
        &d,
        &[
            "sphere",
            "--size",
            "64x64",
            "--camera",
            "side.toml",
            "--depth",
            "d.npy",
            "-o",
            "s.png",
        ],
    );
    let b = std::fs::read(d.join("d.npy")).unwrap();
    let hl = u16::from_le_bytes([b[8], b[9]]) as usize;
    let depth: Vec<f32> = b[10 + hl..]
        .chunks(4)
        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
        .collect();
    // The centre pixel's ray passes 1/32 from the axis in y and in z.
    let want = 2.0 - (0.64f64 - 2.0 / 1024.0).sqrt();
    let got = depth[32 * 64 + 32] as f64;
    assert!((got - want).abs() < 1e-4, "depth {got}, want {want}");
}
