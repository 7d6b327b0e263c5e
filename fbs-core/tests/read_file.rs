//! `load::read_text_file`: regular files only, read with a bound, never blocking on a FIFO.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use fbs_core::load::{read_text_file, ReadError};

fn tmpdir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("fbs-readfile-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// `read_text_file` on another thread, failing the test if it does not return within 5 s
/// (a blocked open or an endless read).
fn read_quickly(path: &Path, max: u64) -> Result<String, ReadError> {
    let (tx, rx) = std::sync::mpsc::channel();
    let p = path.to_path_buf();
    std::thread::spawn(move || {
        let _ = tx.send(read_text_file(&p, "scene file", max));
    });
    let t = Instant::now();
    let r = rx
        .recv_timeout(Duration::from_secs(5))
        .unwrap_or_else(|_| panic!("reading {} did not return within 5 s", path.display()));
    assert!(t.elapsed() < Duration::from_secs(5));
    r
}

#[test]
fn a_regular_file_within_the_limit_is_read() {
    let d = tmpdir("ok");
    let p = d.join("a.toml");
    std::fs::write(&p, "[render]\nwidth = 8\n").unwrap();
    assert_eq!(read_quickly(&p, 19).unwrap(), "[render]\nwidth = 8\n");
    let e = read_quickly(&p, 18).unwrap_err();
    assert!(
        matches!(e, ReadError::TooLarge { max_bytes: 18, .. }),
        "{e}"
    );
    assert!(e.to_string().contains("too large"), "{e}");
    std::fs::write(&p, b"ok\n\xff").unwrap();
    let e = read_quickly(&p, 100).unwrap_err();
    assert!(
        matches!(
            e,
            ReadError::NotUtf8 {
                line: 2,
                column: 1,
                ..
            }
        ),
        "{e}"
    );
    let e = read_quickly(&d.join("missing.toml"), 100).unwrap_err();
    assert!(matches!(e, ReadError::NotFound { .. }), "{e}");
    assert!(e.to_string().contains("missing.toml"), "{e}");
}

#[cfg(unix)]
#[test]
fn a_fifo_is_refused_without_blocking() {
    let d = tmpdir("fifo");
    let p = d.join("fifo.toml");
    let ok = std::process::Command::new("mkfifo")
        .arg(&p)
        .status()
        .unwrap()
        .success();
    assert!(ok);
    let e = read_quickly(&p, 1 << 20).unwrap_err();
    assert!(
        matches!(
            e,
            ReadError::NotRegular {
                kind: "a FIFO (named pipe)",
                ..
            }
        ),
        "{e}"
    );
    assert!(e.to_string().contains("fifo.toml"), "{e}");
}

#[cfg(unix)]
#[test]
fn links_to_devices_and_directories_are_refused() {
    let d = tmpdir("dev");
    let z = d.join("zero.toml");
    std::os::unix::fs::symlink("/dev/zero", &z).unwrap();
    let e = read_quickly(&z, 64 << 20).unwrap_err();
    assert!(
        matches!(
            e,
            ReadError::NotRegular {
                kind: "a character device",
                ..
            }
        ),
        "{e}"
    );
    let e = read_quickly(&d, 100).unwrap_err();
    assert!(
        matches!(
            e,
            ReadError::NotRegular {
                kind: "a directory",
                ..
            }
        ),
        "{e}"
    );
}

/// Files that report no size (procfs) are still read with the bound.
#[cfg(target_os = "linux")]
#[test]
fn a_file_that_reports_no_size_is_read_with_the_bound() {
    let p = Path::new("/proc/self/maps");
    assert_eq!(std::fs::metadata(p).unwrap().len(), 0);
    let e = read_quickly(p, 16).unwrap_err();
    assert!(
        matches!(e, ReadError::TooLarge { max_bytes: 16, .. }),
        "{e}"
    );
}
