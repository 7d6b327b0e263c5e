//! `output::write_atomic` on targets that are not regular files: a FIFO or a device (through a
//! symbolic link) is written to, never replaced by a regular file.
#![cfg(unix)]

use std::io::Read as _;
use std::os::unix::fs::FileTypeExt as _;
use std::path::PathBuf;
use std::time::Duration;

use fbs_core::output::write_atomic;

fn tmpdir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("fbs-outtargets-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

#[test]
fn a_fifo_target_is_written_to_and_stays_a_fifo() {
    let d = tmpdir("fifo");
    let p = d.join("out.png");
    assert!(std::process::Command::new("mkfifo")
        .arg(&p)
        .status()
        .unwrap()
        .success());
    let (tx, rx) = std::sync::mpsc::channel();
    let reader = p.clone();
    std::thread::spawn(move || {
        let mut v = Vec::new();
        let r = std::fs::File::open(&reader).and_then(|mut f| f.read_to_end(&mut v));
        let _ = tx.send(r.map(|_| v));
    });
    let bytes: Vec<u8> = (0..100_000u32).map(|i| (i * 7) as u8).collect();
    write_atomic(&p, &bytes).unwrap();
    let meta = std::fs::symlink_metadata(&p).unwrap();
    assert!(
        meta.file_type().is_fifo(),
        "the FIFO was replaced by {:?}",
        meta.file_type()
    );
    let got = rx
        .recv_timeout(Duration::from_secs(5))
        .expect("the reader got the bytes within 5 s")
        .unwrap();
    assert!(got == bytes, "the reader got {} bytes", got.len());
    // no temporary file left beside it
    let left: Vec<_> = std::fs::read_dir(&d).unwrap().flatten().collect();
    assert_eq!(left.len(), 1, "{left:?}");
}

#[test]
fn a_link_to_dev_null_is_written_through() {
    let d = tmpdir("null");
    let p = d.join("out.png");
    std::os::unix::fs::symlink("/dev/null", &p).unwrap();
    write_atomic(&p, b"bytes for nowhere").unwrap();
    let meta = std::fs::symlink_metadata(&p).unwrap();
    assert!(
        meta.file_type().is_symlink(),
        "the link was replaced by {:?}",
        meta.file_type()
    );
    assert!(std::fs::metadata("/dev/null")
        .unwrap()
        .file_type()
        .is_char_device());
    let left: Vec<_> = std::fs::read_dir(&d).unwrap().flatten().collect();
    assert_eq!(left.len(), 1, "{left:?}");
}

#[test]
fn a_directory_target_is_an_error_and_stays() {
    let d = tmpdir("dir");
    let p = d.join("out.png");
    std::fs::create_dir(&p).unwrap();
    assert!(write_atomic(&p, b"x").is_err());
    assert!(std::fs::metadata(&p).unwrap().is_dir());
    let left: Vec<_> = std::fs::read_dir(&d).unwrap().flatten().collect();
    assert_eq!(left.len(), 1, "{left:?}");
}
