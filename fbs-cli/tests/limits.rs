//! Limits are checked before work starts: every oversized input is refused with exit 2, a
//! message that starts with `error:` and names the limit, within a second (docs/RELIABILITY.md).

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::{Duration, Instant};

/// How long a refusal may take, process start and scene parsing included.
const REFUSED_WITHIN: Duration = Duration::from_secs(1);
/// The same for the 5 MB file of 100001 perturbations, whose TOML parsing alone takes a good
/// part of a second.
const BIG_FILE_REFUSED_WITHIN: Duration = Duration::from_secs(3);

const OBJ: &str = "[[object]]\nbase = \"0.64 - x^2 - y^2 - z^2\"\n";

fn tmpdir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("fbs-limits-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A run that has not ended after this long is killed (and then fails its time budget), so that
/// a limit that is not checked makes the test fail instead of hang.
const KILL_AFTER: Duration = Duration::from_secs(20);

fn run(args: &[&str], dir: &Path) -> (Output, Duration) {
    use std::io::Read;
    use std::process::Stdio;
    let t = Instant::now();
    let mut child = Command::new(env!("CARGO_BIN_EXE_fbs"))
        .args(args)
        .current_dir(dir)
        .env("RUST_BACKTRACE", "1")
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let pipe = |mut r: Box<dyn Read + Send>| {
        std::thread::spawn(move || {
            let mut v = Vec::new();
            let _ = r.read_to_end(&mut v);
            v
        })
    };
    let out = pipe(Box::new(child.stdout.take().unwrap()));
    let err = pipe(Box::new(child.stderr.take().unwrap()));
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        if t.elapsed() > KILL_AFTER {
            let _ = child.kill();
            break child.wait().unwrap();
        }
        std::thread::sleep(Duration::from_millis(5));
    };
    let took = t.elapsed();
    let o = Output {
        status,
        stdout: out.join().unwrap(),
        stderr: err.join().unwrap(),
    };
    (o, took)
}

/// Run `fbs ARGS` in `dir` and assert a quick exit 2 whose message mentions `needle`, with no
/// output file written.
#[track_caller]
fn refused(args: &[&str], dir: &Path, needle: &str) {
    refused_within(args, dir, needle, REFUSED_WITHIN)
}

#[track_caller]
fn refused_within(args: &[&str], dir: &Path, needle: &str, budget: Duration) {
    let (o, took) = run(args, dir);
    let e = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{args:?}: {e}");
    assert!(e.starts_with("error:"), "{args:?}: {e}");
    assert!(
        e.contains(needle),
        "{args:?} should mention `{needle}`: {e}"
    );
    assert!(!e.contains("panicked") && !e.contains("backtrace"), "{e}");
    assert!(took < budget, "{args:?} took {took:?} to be refused");
    for f in ["out.png", "out.gif"] {
        assert!(!dir.join(f).exists(), "{args:?} wrote {f}");
    }
    eprintln!(
        "{took:>10.3?}  {args:?}: {}",
        e.lines()
            .next()
            .unwrap_or("")
            .chars()
            .take(140)
            .collect::<String>()
    );
}

fn write(dir: &Path, name: &str, text: &str) -> String {
    std::fs::write(dir.join(name), text).unwrap();
    name.to_string()
}

#[test]
fn command_line_limits() {
    let d = tmpdir("cli");
    let r = |extra: &[&str]| {
        let mut a = vec!["render", "sphere", "-o", "out.png"];
        a.extend_from_slice(extra);
        a.into_iter().map(String::from).collect::<Vec<_>>()
    };
    let cases: &[(&[&str], &str)] = &[
        (&["--size", "20000x20000"], "--size"),
        (&["--size", "16385x1"], "--size"),
        (&["--size", "99999999999x1"], "--size"),
        (&["--size", "16384x16384"], "4 GiB"),
        (&["--size", "14655x14655"], "4 GiB"),
        (&["--repeat", "100001"], "--repeat"),
        (&["--repeat", "1000000000000000000000000"], "--repeat"),
        (&["--threads", "100000"], "--threads"),
        (&["--threads", "18446744073709551616"], "--threads"),
        (&["--epsilon", "1e-300"], "epsilon"),
        (&["--epsilon", "2"], "epsilon"),
        (&["--epsilon", "inf"], "--epsilon"),
        (
            &["--method", "march", "--steps", "4294967295"],
            "--steps must be from 1 to 16384",
        ),
        (&["--method", "march", "--steps", "16385"], "16384"),
        (&["--method", "sphere", "--steps", "16385"], "16384"),
        (&["--method", "march", "--steps", "0"], "--steps"),
    ];
    for (extra, needle) in cases {
        let a = r(extra);
        refused(
            &a.iter().map(String::as_str).collect::<Vec<_>>(),
            &d,
            needle,
        );
    }
    refused(&["render", "paper-100001", "-o", "out.png"], &d, "paper-");
    refused(
        &["render", "bumps-18446744073709551616", "-o", "out.png"],
        &d,
        "bumps-",
    );
}

#[test]
fn animate_limits() {
    let d = tmpdir("animate");
    let cases: &[(&[&str], &str)] = &[
        (&["--threads", "100000"], "--threads must be from 1 to 1024"),
        (&["--threads", "0"], "--threads"),
        // 100 frames of 4096 x 4096: 1.7e9 pixels, over the GIF's 2^30
        (
            &["--size", "4096x4096", "--frames", "100"],
            "1073741824 pixels",
        ),
        (
            &["--size", "16384x16384", "--frames", "10000"],
            "1073741824 pixels",
        ),
    ];
    for (extra, needle) in cases {
        let mut a = vec!["animate", "sphere", "-o", "out.gif"];
        a.extend_from_slice(extra);
        refused(&a, &d, needle);
    }
}

#[test]
fn scene_file_limits() {
    let d = tmpdir("file");
    let mut perts = String::from(OBJ);
    for _ in 0..100_001 {
        perts.push_str("[[object.perturbation]]\nquadric = \"1\"\nform_factor = 1\n");
    }
    let objects = OBJ.repeat(1025);
    let lights = format!("{}{OBJ}", "[[light]]\n".repeat(1025));
    let open = "(".repeat(300);
    let close = ")".repeat(300);
    let nested =
        format!("[[object]]\nname = \"a\"\nbase = \"1\"\n[scene]\ncombine = \"{open}a{close}\"\n");
    let chain = format!(
        "[[object]]\nname = \"a\"\nbase = \"1\"\n[scene]\ncombine = \"{}\"\n",
        vec!["a"; 300].join(" | ")
    );
    let long_combine = format!(
        "[[object]]\nname = \"a\"\nbase = \"1\"\n[scene]\ncombine = \"a{}\"\n",
        " | a".repeat(2_500_000)
    );
    let long_expr = format!("[[object]]\nbase = \"1{}\"\n", " + x".repeat(2_500_000));
    let deep_expr = format!("[[object]]\nbase = \"{open}x{close}\"\n");
    let cases: Vec<(String, &str)> = vec![
        (write(&d, "perts.toml", &perts), "too many perturbations"),
        (write(&d, "objects.toml", &objects), "too many objects"),
        (write(&d, "lights.toml", &lights), "1025 lights"),
        (write(&d, "nested.toml", &nested), "nest too deeply"),
        (write(&d, "chain.toml", &chain), "too deep"),
        (write(&d, "long-combine.toml", &long_combine), "too long"),
        (write(&d, "long-expr.toml", &long_expr), "too long"),
        (write(&d, "deep-expr.toml", &deep_expr), "nests too deeply"),
        (
            write(
                &d,
                "exponent.toml",
                "[[object]]\nbase = \"(x+y+z)^100000000\"\n",
            ),
            "exponent",
        ),
        (
            write(&d, "exponent64.toml", "[[object]]\nbase = \"(x+y+z)^64\"\n"),
            "degree too high",
        ),
        (
            write(&d, "width.toml", &format!("[render]\nwidth = 16385\n{OBJ}")),
            "too large",
        ),
        (
            write(
                &d,
                "frame.toml",
                &format!("[render]\nwidth = 16384\nheight = 16384\n{OBJ}"),
            ),
            "4 GiB",
        ),
        (
            write(
                &d,
                "coef.toml",
                "[[object]]\nbase = { coefficients = { xx = -1, c = 1e31 } }\n",
            ),
            "1e30",
        ),
        (
            write(
                &d,
                "form.toml",
                &format!(
                    "{OBJ}[[object.perturbation]]\nquadric = \"0.01 - x^2\"\nform_factor = -2e30\n"
                ),
            ),
            "1e30",
        ),
        (
            // Q reaches 1e13 in the view volume: its cube, 1e39, overflows f32.
            write(
                &d,
                "cube.toml",
                &format!(
                    "{OBJ}[[object.perturbation]]\nquadric = \"1e13 - x^2\"\nform_factor = 1\n"
                ),
            ),
            "more than f32 can hold",
        ),
        (
            write(
                &d,
                "tiny-eps.toml",
                &format!("[render]\nepsilon = 1e-13\n{OBJ}"),
            ),
            "epsilon",
        ),
    ];
    for (file, needle) in &cases {
        let budget = if file == "perts.toml" {
            BIG_FILE_REFUSED_WITHIN
        } else {
            REFUSED_WITHIN
        };
        refused_within(&["render", file, "-o", "out.png"], &d, needle, budget);
        refused_within(&["check", file], &d, needle, budget);
    }
    // A file over 64 MiB is refused before it is read.
    let big = d.join("big.toml");
    let f = std::fs::File::create(&big).unwrap();
    f.set_len((64 << 20) + 1).unwrap();
    refused(&["render", "big.toml", "-o", "out.png"], &d, "too large");
}

/// Text inputs that are not regular files, or are links to devices, are refused at once: a FIFO
/// would block the open or the read until a writer came, `/dev/zero` would never end.
#[cfg(unix)]
#[test]
fn inputs_that_are_not_regular_files() {
    let d = tmpdir("special");
    let mkfifo = |name: &str| {
        let ok = Command::new("mkfifo")
            .arg(d.join(name))
            .status()
            .unwrap()
            .success();
        assert!(ok, "mkfifo {name}");
    };
    mkfifo("fifo.toml");
    mkfifo("cam-fifo.toml");
    mkfifo("script-fifo.txt");
    std::os::unix::fs::symlink("/dev/zero", d.join("zero.toml")).unwrap();
    std::os::unix::fs::symlink("/dev/zero", d.join("cam-zero.toml")).unwrap();
    std::fs::create_dir(d.join("dir.toml")).unwrap();
    let fifo = "FIFO (named pipe), not a regular file";
    let chardev = "character device, not a regular file";
    refused(&["render", "fifo.toml", "-o", "out.png"], &d, fifo);
    refused(&["check", "fifo.toml"], &d, fifo);
    refused(&["animate", "fifo.toml", "-o", "out.gif"], &d, fifo);
    refused(&["render", "zero.toml", "-o", "out.png"], &d, chardev);
    refused(&["animate", "zero.toml", "-o", "out.gif"], &d, chardev);
    refused(
        &["render", "dir.toml", "-o", "out.png"],
        &d,
        "directory, not a regular file",
    );
    for cam in ["cam-fifo.toml", "cam-zero.toml"] {
        let needle = if cam == "cam-fifo.toml" {
            fifo
        } else {
            chardev
        };
        refused(
            &["render", "sphere", "--camera", cam, "-o", "out.png"],
            &d,
            needle,
        );
        refused(
            &["animate", "sphere", "--camera", cam, "-o", "out.gif"],
            &d,
            needle,
        );
    }
    refused(&["view", "sphere", "--script", "script-fifo.txt"], &d, fifo);
    // a camera file over its 1 MiB limit
    let f = std::fs::File::create(d.join("big-cam.toml")).unwrap();
    f.set_len((1 << 20) + 1).unwrap();
    refused(
        &[
            "render",
            "sphere",
            "--camera",
            "big-cam.toml",
            "-o",
            "out.png",
        ],
        &d,
        "too large",
    );
}

#[test]
fn everything_shipped_is_within_the_limits() {
    let d = tmpdir("ok");
    let root = Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap()
        .join("examples");
    let mut scenes: Vec<String> = std::fs::read_dir(&root)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .map(|p| p.to_string_lossy().into_owned())
        .collect();
    assert!(scenes.len() >= 3);
    scenes.extend(["sphere", "paper-0", "paper-100000", "bumps-100000"].map(String::from));
    for s in &scenes {
        let (o, _) = run(&["check", s], &d);
        assert!(
            o.status.success(),
            "{s}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
    }
    // The largest frames allowed pass the check (rendering them is another matter: 1-pixel
    // rows keep this quick).
    for size in ["16384x1", "1x16384", "16x8"] {
        let (o, _) = run(
            &[
                "render",
                "paper-64",
                "--size",
                size,
                "-o",
                "out.png",
                "--epsilon",
                "1e-12",
            ],
            &d,
        );
        assert!(
            o.status.success(),
            "{size}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
    }
}
