//! Faults: a killed run leaves the previous output intact (and its temporary file is cleaned up
//! by the next successful write), and the CPU backend gives the same bytes run after run and
//! with any thread count. See docs/RELIABILITY.md.

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

fn fbs() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_fbs"));
    c.env("RUST_BACKTRACE", "1");
    c
}

fn tmpdir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("fbs-faults-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn run(args: &[&str], dir: &Path) -> Output {
    let o = fbs().args(args).current_dir(dir).output().unwrap();
    assert!(
        o.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    o
}

fn names(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

fn crc32(bytes: &[u8]) -> u32 {
    let mut c = 0xffff_ffffu32;
    for &b in bytes {
        c ^= b as u32;
        for _ in 0..8 {
            c = if c & 1 != 0 {
                0xedb8_8320 ^ (c >> 1)
            } else {
                c >> 1
            };
        }
    }
    !c
}

/// Whether `b` is a complete PNG: the signature, then chunks whose CRCs all match, IHDR first
/// and IEND last with nothing after it. Returns (width, height).
fn complete_png(b: &[u8]) -> Result<(u32, u32), String> {
    if b.len() < 8 || &b[..8] != b"\x89PNG\r\n\x1a\n" {
        return Err("no PNG signature".into());
    }
    let mut i = 8;
    let mut size = None;
    loop {
        if i + 12 > b.len() {
            return Err(format!("truncated at byte {i} of {}", b.len()));
        }
        let len = u32::from_be_bytes(b[i..i + 4].try_into().unwrap()) as usize;
        let end = i + 12 + len;
        if end > b.len() {
            return Err(format!("chunk at {i} runs past the end"));
        }
        let kind = &b[i + 4..i + 8];
        let crc = u32::from_be_bytes(b[end - 4..end].try_into().unwrap());
        if crc32(&b[i + 4..end - 4]) != crc {
            return Err(format!(
                "bad CRC in chunk {}",
                String::from_utf8_lossy(kind)
            ));
        }
        if size.is_none() {
            if kind != b"IHDR" {
                return Err("IHDR is not first".into());
            }
            let d = &b[i + 8..];
            size = Some((
                u32::from_be_bytes(d[..4].try_into().unwrap()),
                u32::from_be_bytes(d[4..8].try_into().unwrap()),
            ));
        }
        i = end;
        if kind == b"IEND" {
            return if i == b.len() {
                Ok(size.unwrap())
            } else {
                Err("bytes after IEND".into())
            };
        }
    }
}

#[test]
fn png_checker_spots_damage() {
    let d = tmpdir("checker");
    run(&["render", "sphere", "--size", "16x8", "-o", "s.png"], &d);
    let b = std::fs::read(d.join("s.png")).unwrap();
    assert_eq!(complete_png(&b), Ok((16, 8)));
    assert!(complete_png(&b[..b.len() - 1]).is_err());
    let mut flipped = b.clone();
    flipped[40] ^= 1;
    assert!(complete_png(&flipped).is_err());
}

/// When to kill a run: after a fraction of a whole run's time, or at a moment of the write.
#[derive(Clone, Copy, Debug)]
enum KillAt {
    /// After this fraction of the time a whole run takes (while it renders).
    Fraction(f64),
    /// As soon as the temporary file beside the target exists.
    TempCreated,
    /// Once the temporary file holds at least this fraction of the image's bytes.
    TempFilled(f64),
    /// As soon as the target has changed (just after the rename).
    Renamed,
}

/// `fbs render` of a big frame killed (SIGKILL) at several points of its run, over an existing
/// file: the target is always either the old file, byte for byte, or the complete new image. A
/// run killed while writing leaves its hidden temporary `.out.png.PID.tmp` (a killed process
/// cannot clean up); the next successful write to the same target removes it.
#[test]
fn killed_runs_leave_the_old_file_or_the_complete_new_one() {
    let d = tmpdir("kill");
    let args = [
        "render",
        "paper-1024",
        "--size",
        "4096x4096",
        "--threads",
        "2",
        "-o",
        "out.png",
    ];
    // The complete new image, and how long a whole run takes.
    let t = Instant::now();
    run(
        &args[..args.len() - 1]
            .iter()
            .copied()
            .chain(["new.png"])
            .collect::<Vec<_>>(),
        &d,
    );
    let whole = t.elapsed();
    let new = std::fs::read(d.join("new.png")).unwrap();
    assert_eq!(complete_png(&new), Ok((4096, 4096)));
    let old = b"the previous output, which must survive".to_vec();
    let (mut kept, mut replaced, mut leftovers) = (0, 0, 0);
    let plan = [
        KillAt::Fraction(0.1),
        KillAt::Fraction(0.5),
        KillAt::TempCreated,
        KillAt::TempFilled(0.5),
        KillAt::TempFilled(1.0),
        KillAt::Renamed,
    ];
    for at in plan {
        std::fs::write(d.join("out.png"), &old).unwrap();
        let mut child = fbs()
            .args(args)
            .current_dir(&d)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        let tmp = d.join(format!(".out.png.{}.tmp", child.id()));
        let start = Instant::now();
        loop {
            let due = match at {
                KillAt::Fraction(f) => start.elapsed() >= whole.mul_f64(f),
                KillAt::TempCreated => tmp.exists(),
                KillAt::TempFilled(f) => {
                    std::fs::metadata(&tmp).is_ok_and(|m| m.len() as f64 >= f * new.len() as f64)
                }
                KillAt::Renamed => std::fs::read(d.join("out.png")).is_ok_and(|b| b != old),
            };
            if due || child.try_wait().unwrap().is_some() || start.elapsed() > whole * 4 {
                break;
            }
            std::thread::sleep(Duration::from_micros(200));
        }
        let _ = child.kill(); // SIGKILL; an error means it had already exited
        let status = child.wait().unwrap();
        let got = std::fs::read(d.join("out.png")).unwrap();
        let outcome = if got == old {
            kept += 1;
            "old file kept"
        } else {
            assert_eq!(
                got.len(),
                new.len(),
                "killed at {at:?} ({status}): a partial file"
            );
            assert!(
                got == new,
                "killed at {at:?}: neither the old file nor the new image"
            );
            replaced += 1;
            "new image complete"
        };
        let stray: Vec<String> = names(&d)
            .into_iter()
            .filter(|n| n.ends_with(".tmp"))
            .collect();
        assert!(
            stray
                .iter()
                .all(|n| n.starts_with(".out.png.") && n.ends_with(".tmp")),
            "{stray:?}"
        );
        leftovers += stray.len();
        eprintln!(
            "killed at {at:?} ({:.2?} of {whole:.2?}; {status}): {outcome}, {} temporary file(s) present",
            start.elapsed(),
            stray.len()
        );
    }
    assert!(
        kept >= 2,
        "too few kills landed before the rename: the test does not test anything"
    );
    eprintln!(
        "{kept} kept, {replaced} replaced; killed runs left {leftovers} temporary file(s) in all"
    );
    // The next successful write to the target removes what killed runs left behind (but not
    // the files of other targets, nor a temporary file of a live process).
    std::fs::write(d.join(".out.png.4194305.tmp"), b"x").unwrap(); // above any pid_max: dead
    std::fs::write(d.join(".other.png.4194305.tmp"), b"x").unwrap();
    let live = format!(".out.png.{}.tmp", std::process::id());
    std::fs::write(d.join(&live), b"x").unwrap();
    run(&["render", "sphere", "--size", "8x8", "-o", "out.png"], &d);
    let tmp: Vec<String> = names(&d)
        .into_iter()
        .filter(|n| n.ends_with(".tmp"))
        .collect();
    assert_eq!(
        tmp,
        vec![".other.png.4194305.tmp".to_string(), live],
        "stale temporary files were not removed"
    );
    assert_eq!(
        complete_png(&std::fs::read(d.join("out.png")).unwrap()),
        Ok((8, 8))
    );
}

/// Same input, same bytes: PNG, depth and normals across runs and with 1, 2 and 3 threads.
#[test]
fn outputs_are_identical_across_runs_and_thread_counts() {
    let d = tmpdir("determinism");
    let examples = Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap()
        .join("examples");
    let csg = examples.join("csg-hole.toml");
    let persp = examples.join("perspective.toml");
    let scenes = [
        "paper-256",
        "bumps-64",
        csg.to_str().unwrap(),
        persp.to_str().unwrap(),
    ];
    for scene in scenes {
        let mut reference: Option<Vec<Vec<u8>>> = None;
        for (k, threads) in ["1", "2", "3", "2", "1"].iter().enumerate() {
            let o = format!("i{k}.png");
            let dp = format!("d{k}.npy");
            let np = format!("n{k}.npy");
            run(
                &[
                    "render",
                    scene,
                    "--size",
                    "123x77",
                    "--threads",
                    threads,
                    "-o",
                    &o,
                    "--depth",
                    &dp,
                    "--normals",
                    &np,
                ],
                &d,
            );
            let files: Vec<Vec<u8>> = [&o, &dp, &np]
                .iter()
                .map(|f| std::fs::read(d.join(f)).unwrap())
                .collect();
            match &reference {
                None => reference = Some(files),
                Some(r) => {
                    for (i, what) in ["image", "depth", "normals"].iter().enumerate() {
                        assert!(
                            r[i] == files[i],
                            "{scene}: the {what} with --threads {threads} (run {k}) differs"
                        );
                    }
                }
            }
        }
    }
}

/// A render that is still running holds nothing at the target: the old file stays until the
/// new one is complete, then the rename swaps it in one step.
#[test]
fn the_target_is_never_partial_while_a_render_runs() {
    let d = tmpdir("watch");
    std::fs::write(d.join("out.png"), b"old").unwrap();
    let mut child = fbs()
        .args([
            "render",
            "paper-256",
            "--size",
            "2048x2048",
            "--threads",
            "1",
            "-o",
            "out.png",
        ])
        .current_dir(&d)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let start = Instant::now();
    let mut seen_new = false;
    loop {
        let b = std::fs::read(d.join("out.png")).unwrap();
        if b != b"old" {
            complete_png(&b).unwrap_or_else(|e| panic!("the target was seen incomplete: {e}"));
            seen_new = true;
        }
        if let Some(s) = child.try_wait().unwrap() {
            assert!(s.success());
            break;
        }
        assert!(
            start.elapsed() < Duration::from_secs(120),
            "the render did not finish"
        );
        std::thread::sleep(Duration::from_millis(5));
    }
    let b = std::fs::read(d.join("out.png")).unwrap();
    assert_eq!(complete_png(&b), Ok((2048, 2048)));
    let _ = seen_new;
    assert!(names(&d).iter().all(|n| !n.ends_with(".tmp")));
}
