//! Structures (PDB, mmCIF) end to end, on the real files of Debian's `pymol-data` (which
//! `.ci/test` installs): rendering, checking, importing, the `[molecule]` table, and bad files.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

const DATA: &str = "/usr/share/pymol";

/// A structure of pymol-data; a missing file fails the test (never skips).
fn structure(rel: &str) -> String {
    let p = format!("{DATA}/{rel}");
    assert!(
        Path::new(&p).is_file(),
        "{p} is missing: install Debian's pymol-data (.ci/test does)"
    );
    p
}

fn tmpdir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("fbs-mol-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn run(args: &[&str], dir: &Path) -> Output {
    Command::new(env!("CARGO_BIN_EXE_fbs"))
        .args(args)
        .current_dir(dir)
        .output()
        .unwrap()
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

fn ok(o: &Output) {
    assert!(o.status.success(), "{}", text(&o.stderr));
}

#[test]
fn every_structure_renders_and_checks() {
    let d = tmpdir("all");
    // (file, chain objects, atoms without waters)
    for (rel, objects, atoms) in [
        ("data/demo/pept.pdb", 1, 107),
        ("test/dat/3al1.pdb", 3, 470),
        ("data/tut/1hpv.pdb", 3, 1551),
        ("data/demo/il2.pdb", 1, 2084),
        ("data/demo/1tii.pdb", 7, 5469),
    ] {
        let f = structure(rel);
        let o = run(&["check", &f], &d);
        ok(&o);
        let out = text(&o.stdout);
        assert!(
            out.contains(&format!("objects: {objects}\n")),
            "{rel}: {out}"
        );
        assert!(
            out.contains(&format!("perturbations: {atoms}\n")),
            "{rel}: {out}"
        );
        let png = d.join("m.png");
        let st = d.join("s.json");
        let o = run(
            &[
                "render",
                &f,
                "-o",
                png.to_str().unwrap(),
                "--size",
                "96x96",
                "--stats",
                st.to_str().unwrap(),
            ],
            &d,
        );
        ok(&o);
        let stats: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&st).unwrap()).unwrap();
        let hits = stats["hit_pixels"].as_u64().unwrap();
        // Framed into the view: a good part of the image, not all of it.
        assert!(hits > 96 * 96 / 10 && hits < 96 * 96, "{rel}: {hits} hits");
    }
}

#[test]
fn import_renders_the_same_image() {
    let d = tmpdir("import");
    for (rel, color) in [
        ("data/demo/pept.pdb", "element"),
        ("data/tut/1hpv.pdb", "element"),
        ("test/dat/3al1.pdb", "residue"),
        ("data/demo/1tii.pdb", "chain"),
    ] {
        let f = structure(rel);
        let toml = d.join("x.toml");
        let o = run(
            &["import", &f, "-o", toml.to_str().unwrap(), "--color", color],
            &d,
        );
        ok(&o);
        let a = d.join("a.png");
        let b = d.join("b.png");
        let o = run(
            &[
                "render",
                toml.to_str().unwrap(),
                "-o",
                a.to_str().unwrap(),
                "--size",
                "128x128",
            ],
            &d,
        );
        ok(&o);
        // The structure with the same colouring, through a [molecule] table.
        let scene = d.join("m.toml");
        std::fs::write(
            &scene,
            format!("[molecule]\npath = \"{f}\"\ncolor = \"{color}\"\n"),
        )
        .unwrap();
        let o = run(
            &[
                "render",
                scene.to_str().unwrap(),
                "-o",
                b.to_str().unwrap(),
                "--size",
                "128x128",
            ],
            &d,
        );
        ok(&o);
        let same = |x: &Path, y: &Path| std::fs::read(x).unwrap() == std::fs::read(y).unwrap();
        assert!(
            same(&a, &b),
            "{rel} ({color}): the imported scene renders differently"
        );
        if color == "element" {
            let c = d.join("c.png");
            let o = run(
                &["render", &f, "-o", c.to_str().unwrap(), "--size", "128x128"],
                &d,
            );
            ok(&o);
            assert!(
                same(&a, &c),
                "{rel}: the imported scene renders differently"
            );
        }
    }
}

#[test]
fn molecule_table_options_select_atoms() {
    let d = tmpdir("table");
    let f = structure("data/tut/1hpv.pdb");
    let scene = d.join("s.toml");
    let check = |body: &str| {
        std::fs::write(&scene, format!("[molecule]\npath = \"{f}\"\n{body}")).unwrap();
        run(&["check", scene.to_str().unwrap()], &d)
    };
    let count = |o: &Output| {
        ok(o);
        let out = text(&o.stdout);
        let line = out
            .lines()
            .find(|l| l.starts_with("perturbations: "))
            .unwrap()
            .to_string();
        line["perturbations: ".len()..].parse::<usize>().unwrap()
    };
    assert_eq!(count(&check("")), 1551);
    assert_eq!(count(&check("waters = true\n")), 1631);
    assert_eq!(count(&check("hetero = false\n")), 1516);
    assert_eq!(count(&check("chains = [\"A\"]\n")), 758);
    // Relative to the scene file, with a camera of the scene's own.
    let local = d.join("1hpv.pdb");
    std::fs::copy(&f, &local).unwrap();
    std::fs::write(
        &scene,
        "[camera]\nprojection = \"perspective\"\neye = [0, 0, 3]\ntarget = [0, 0, 0]\n[molecule]\npath = \"1hpv.pdb\"\n",
    )
    .unwrap();
    ok(&run(&["check", scene.to_str().unwrap()], &d));
    // Bad options are located in the scene file.
    for (body, want) in [
        (
            "blend = 0.9\n",
            "s.toml:3:9: at `molecule.blend`: the blend factor must be greater than 1",
        ),
        (
            "color = \"rainbow\"\n",
            "s.toml:3:9: at `molecule.color`: unknown colouring `rainbow`",
        ),
        (
            "chains = [\"Z\"]\n",
            "no atoms selected (the file's chains: A, B",
        ),
        (
            "water = true\n",
            "unknown key `water` (did you mean `waters`?",
        ),
    ] {
        let o = check(body);
        assert_eq!(o.status.code(), Some(2), "{body}");
        assert!(
            text(&o.stderr).contains(want),
            "{body}: {}",
            text(&o.stderr)
        );
    }
}

#[test]
fn malformed_pdb_lines_exit_2_with_file_and_line() {
    let d = tmpdir("bad");
    let src = std::fs::read_to_string(structure("data/demo/pept.pdb")).unwrap();
    // Line 5 becomes an atom with a coordinate that is not a number.
    let mut lines: Vec<String> = src.lines().map(String::from).collect();
    let k = lines.iter().position(|l| l.starts_with("ATOM")).unwrap() + 4;
    lines[k].replace_range(31..38, " 1.2x.4");
    let bad = d.join("bad.pdb");
    std::fs::write(&bad, lines.join("\n") + "\n").unwrap();
    let want = format!("bad.pdb:{}:", k + 1);
    for cmd in [
        vec!["check", "bad.pdb"],
        vec!["render", "bad.pdb", "-o", "x.png"],
        vec!["import", "bad.pdb", "-o", "x.toml"],
    ] {
        let o = run(&cmd, &d);
        assert_eq!(o.status.code(), Some(2), "{cmd:?}");
        let e = text(&o.stderr);
        assert!(
            e.starts_with("error: ") && e.contains(&want),
            "{cmd:?}: {e}"
        );
        assert!(!e.contains("panicked"), "{e}");
    }
    assert!(!d.join("x.png").exists() && !d.join("x.toml").exists());
    // Through a [molecule] table: the structure file and its line.
    std::fs::write(d.join("s.toml"), "[molecule]\npath = \"bad.pdb\"\n").unwrap();
    let o = run(&["check", "s.toml"], &d);
    assert_eq!(o.status.code(), Some(2));
    assert!(text(&o.stderr).contains(&want), "{}", text(&o.stderr));
    // A missing structure file, and one that is not text.
    let o = run(&["render", "missing.pdb"], &d);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        text(&o.stderr).contains("missing.pdb: no such structure file"),
        "{}",
        text(&o.stderr)
    );
    std::fs::write(d.join("bin.cif"), [0xffu8, 0xfe, 0x00]).unwrap();
    let o = run(&["check", "bin.cif"], &d);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        text(&o.stderr).contains("bin.cif:1:1: the structure file is not valid UTF-8"),
        "{}",
        text(&o.stderr)
    );
}

/// The GPU backends colour a structure by element as the CPU backend does: `fbs render
/// pept.pdb --backend B` against `--backend cpu`, the conformance suite's colour tolerance
/// (within 2/255 per channel on at least 99.5 % of the pixels), and the CPU image really has
/// atoms of several colours (oxygen red, nitrogen blue, carbon grey).
#[test]
fn gpu_backends_colour_by_element() {
    let d = tmpdir("gpucolor");
    let f = structure("data/demo/pept.pdb");
    let render = |backend: &str| {
        let png = d.join(format!("{backend}.png"));
        let o = Command::new(env!("CARGO_BIN_EXE_fbs"))
            .args([
                "render",
                &f,
                "--backend",
                backend,
                "--size",
                "128x128",
                "-o",
                png.to_str().unwrap(),
            ])
            .env("NODEVICE_SELECT", "1")
            .current_dir(&d)
            .output()
            .unwrap();
        assert!(o.status.success(), "{backend}: {}", text(&o.stderr));
        image::open(&png).unwrap().to_rgba8()
    };
    let cpu = render("cpu");
    let count = |img: &image::RgbaImage, p: fn(i32, i32, i32) -> bool| {
        img.pixels()
            .filter(|c| p(c[0] as i32, c[1] as i32, c[2] as i32))
            .count()
    };
    let red = |r: i32, g: i32, b: i32| r > g + 60 && r > b + 60;
    let blue = |r: i32, g: i32, b: i32| b > r + 60 && b > g + 20;
    let grey = |r: i32, g: i32, b: i32| (r - g).abs() < 8 && (g - b).abs() < 8 && r > 40;
    for (what, p) in [
        ("red", red as fn(_, _, _) -> _),
        ("blue", blue),
        ("grey", grey),
    ] {
        let n = count(&cpu, p);
        assert!(n > 100, "cpu: only {n} {what} pixels");
    }
    let mut gpus = Vec::new();
    if cfg!(feature = "wgpu") {
        gpus.push("wgpu");
    }
    if cfg!(feature = "vulkan") {
        gpus.push("vulkan");
    }
    assert!(!gpus.is_empty(), "build with the wgpu or vulkan feature");
    for b in gpus {
        let gpu = render(b);
        assert_eq!(gpu.dimensions(), cpu.dimensions());
        let off = cpu
            .pixels()
            .zip(gpu.pixels())
            .filter(|(a, g)| (0..4).any(|k| a[k].abs_diff(g[k]) > 2))
            .count();
        let allowed = cpu.len() / 4 / 200;
        assert!(
            off <= allowed,
            "{b}: {off} pixels differ from the cpu image by more than 2/255 (at most {allowed})"
        );
    }
}
