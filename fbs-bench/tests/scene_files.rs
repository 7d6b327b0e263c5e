//! Users' scene files in the bench: `scaling --scenes` and `accuracy --scenes` render them
//! with their own camera next to the built-ins, name them by their stems, and refuse bad files
//! with exit 2; with `--features peers`, fidget renders every example file and agrees with fbs.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use fbs_bench::scaling;
use fbs_bench::scenefile::SceneFile;
use fbs_core::RayCaster;

fn bin() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_fbs-bench"));
    c.env("RUST_BACKTRACE", "1");
    c
}

fn tempdir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("fbs-bench-files-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn example(name: &str) -> String {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../examples")
        .join(format!("{name}.toml"))
        .to_string_lossy()
        .into_owned()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// A perturbed ball under a perspective camera, as `persp-1.toml`.
const PERSP: &str = "[camera]\nprojection = \"perspective\"\neye = [0.4, 0.3, 3]\n\
target = [0, 0, 0]\nfov_y = 40\n\n[[object]]\nbase = { sphere = { radius = 0.8 } }\n\n\
[[object.perturbation]]\nquadric = { sphere = { center = [0, 0, 0.8], radius = 0.2 } }\n\
form_factor = 2000\n";

/// The hits of a scene file rendered by fbs-cpu (one thread) with `view`.
fn hits(f: &SceneFile, view: &fbs_core::View) -> u64 {
    let mut cpu = fbs_cpu::CpuCaster::new(Some(1)).unwrap();
    cpu.render(&f.flat, view).unwrap().count_hits()
}

#[test]
fn scaling_renders_scene_files_with_their_cameras() {
    let d = tempdir("scaling");
    let persp = d.join("persp-1.toml");
    std::fs::write(&persp, PERSP).unwrap();
    let files = format!("{},{}", persp.display(), example("csg-hole"));
    let out = d.join("out");
    let o = bin()
        .args([
            "scaling",
            "--size",
            "40x32",
            "--paper",
            "none",
            "--bumps",
            "0",
            "--backends",
            "cpu",
            "--frames",
            "1",
            "--check",
            "--no-plot",
            "--scenes",
        ])
        .arg(&files)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let rows = scaling::read(&out.join("scaling.csv")).unwrap();
    let names: Vec<(&str, &str, usize)> = rows
        .iter()
        .map(|r| (r.scene.as_str(), r.family.as_str(), r.n))
        .collect();
    assert_eq!(
        names,
        [
            ("bumps-0", "bumps", 0),
            ("persp-1", "persp", 1),
            ("csg-hole", "csg-hole", 1)
        ]
    );
    for r in &rows {
        assert!(r.ran() && r.note.is_empty(), "{r:?}");
        let e = r.errors.unwrap();
        assert!(e.reference_hits > 0 && e.mean_depth_error < 1e-4, "{r:?}");
    }
    // the perspective file is rendered through its own camera, not the default one
    let f = SceneFile::load(&persp, 40, 32).unwrap();
    let own = hits(&f, &f.view(40, 32));
    assert_eq!(rows[1].hit_pixels, Some(own));
    assert_ne!(own, hits(&f, &fbs_core::View::new(40, 32)));
    let readme = std::fs::read_to_string(out.join("README.md")).unwrap();
    assert!(readme.contains("persp-1") && readme.contains("csg-hole"));
}

#[test]
fn accuracy_takes_scene_files() {
    let d = tempdir("accuracy");
    let persp = d.join("persp-1.toml");
    std::fs::write(&persp, PERSP).unwrap();
    let out = d.join("out");
    let o = bin()
        .args([
            "accuracy",
            "--size",
            "20x16",
            "--frames",
            "1",
            "--no-plot",
            "--scenes",
        ])
        .arg(format!("sphere,{}", persp.display()))
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let rows = fbs_bench::accuracy::read_rows(&out.join("accuracy.csv")).unwrap();
    assert!(rows.iter().any(|r| r.scene == "sphere"));
    let taylor = rows
        .iter()
        .find(|r| r.scene == "persp-1" && r.method == "taylor" && r.note.is_empty())
        .expect("taylor on persp-1");
    assert!(taylor.errors.reference_hits > 0);
    assert_eq!(
        taylor.errors.missed + taylor.errors.false_hits,
        0,
        "{taylor:?}"
    );
}

#[test]
fn bad_scene_files_exit_2() {
    let d = tempdir("bad");
    let broken = d.join("broken.toml");
    std::fs::write(&broken, "[[object]]\nbase = \"x^2 +\"\n").unwrap();
    let twin = d.join("sub");
    std::fs::create_dir_all(&twin).unwrap();
    std::fs::write(twin.join("persp-1.toml"), PERSP).unwrap();
    std::fs::write(d.join("persp-1.toml"), PERSP).unwrap();
    let cases: Vec<(Vec<String>, &str)> = vec![
        (
            vec![
                "--scenes".into(),
                d.join("missing.toml").display().to_string(),
            ],
            "no such scene file",
        ),
        (
            vec!["--scenes".into(), broken.display().to_string()],
            "broken.toml:2",
        ),
        (
            vec![
                "--scenes".into(),
                format!(
                    "{},{}",
                    d.join("persp-1.toml").display(),
                    twin.join("persp-1.toml").display()
                ),
            ],
            "rename one",
        ),
        (vec!["--scenes".into(), "sphere".into()], "not a scene file"),
    ];
    for (args, needle) in cases {
        let o = bin()
            .args([
                "scaling",
                "--size",
                "16x16",
                "--backends",
                "cpu",
                "--paper",
                "none",
            ])
            .args(["--bumps", "none", "--no-plot", "--out"])
            .arg(d.join("out"))
            .args(&args)
            .output()
            .unwrap();
        let e = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {e}");
        assert!(e.contains(needle), "{args:?}: {e}");
        assert!(!e.contains("panicked"), "{e}");
    }
    let o = bin()
        .args(["accuracy", "--size", "16x16", "--no-plot", "--scenes"])
        .arg(broken.display().to_string())
        .arg("--out")
        .arg(d.join("out"))
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("broken.toml:2"), "{}", stderr(&o));
}

/// fidget renders every example scene file (set operations, transforms, perspective cameras,
/// clip shapes, animated files at t = 0) and agrees with fbs-cpu where both are sure.
#[cfg(feature = "peers")]
#[test]
fn fidget_renders_every_example_file() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples");
    let mut names: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    names.sort();
    assert!(names.len() >= 8, "{names:?}");
    let (w, h) = (64, 48);
    for path in names {
        let f = SceneFile::load(&path, w, h).unwrap();
        let view = f.view(w, h);
        let mut fid = fbs_cli::peers::FidgetCaster::new(Some(2)).unwrap();
        let a = fid.render(&f.flat, &view).unwrap();
        let mut cpu = fbs_cpu::CpuCaster::new(Some(1)).unwrap();
        let b = cpu.render(&f.flat, &view).unwrap();
        let hits = b.count_hits() as usize;
        assert!(hits > 0, "{}", path.display());
        let mut mask_differs = 0;
        let mut depth_off = 0;
        for (da, db) in a.depth.iter().zip(&b.depth) {
            match (da.is_nan(), db.is_nan()) {
                (false, false) if (da - db).abs() > 0.1 => depth_off += 1,
                (x, y) if x != y => mask_differs += 1,
                _ => {}
            }
        }
        // fidget's depth is good to a voxel: silhouettes and thin parts may differ
        assert!(
            mask_differs <= hits / 10 && depth_off <= hits / 20,
            "{}: {mask_differs} pixels hit by one only, {depth_off} with depths apart, of {hits}",
            path.display()
        );
    }
}

/// `scaling --backends cpu,fidget --scenes FILE`: both on the user's file in one command.
#[cfg(feature = "peers")]
#[test]
fn scaling_compares_fidget_on_a_scene_file() {
    let d = tempdir("peers");
    let out = d.join("out");
    let o = bin()
        .args([
            "scaling",
            "--size",
            "32x32",
            "--paper",
            "none",
            "--bumps",
            "none",
            "--backends",
            "cpu,fidget",
            "--frames",
            "1",
            "--check",
            "--no-plot",
            "--scenes",
        ])
        .arg(example("perspective"))
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let rows = scaling::read(&out.join("scaling.csv")).unwrap();
    let backends: Vec<&str> = rows.iter().map(|r| r.backend.as_str()).collect();
    assert_eq!(backends, ["cpu", "fidget"]);
    for r in &rows {
        assert_eq!(r.scene, "perspective");
        assert!(r.ran() && r.note.is_empty(), "{r:?}");
        assert!(r.errors.unwrap().reference_hits > 0);
    }
}
