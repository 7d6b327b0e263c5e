//! Mutation testing of the CLI: the example scenes, mutated thousands of times with a fixed
//! seed (byte flips, deletions, duplications, numbers swapped for NaN, infinities, huge or
//! negative values, renamed keys, lost or doubled lines), must each give an image or a clear
//! error: `fbs check` and `fbs render --size 8x6` exit 0 or 2, never panic, say `error: ...`
//! on 2 and leave no partial file. Most mutants run in-process through the same library calls
//! as the CLI (load, lower, limits, render); a few hundred run the binary itself, whose exit
//! codes must agree with the in-process verdicts. See docs/RELIABILITY.md.

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::{Path, PathBuf};
use std::process::Command;

use fbs_core::{limits, load::parse_scene, FlatScene, RayCaster, RenderError, View};
use fbs_cpu::CpuCaster;

/// Mutants checked in-process, and how many of them also run through the binary.
const IN_PROCESS: usize = 4000;
const THROUGH_THE_BINARY: usize = 300;
const SEED: u64 = 0x5eed_f00d_2024_0001;

/// SplitMix64: a fixed, portable sequence.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
    fn pick<'a, T>(&mut self, v: &'a [T]) -> &'a T {
        &v[self.below(v.len())]
    }
}

const WEIRD_NUMBERS: &[&str] = &[
    "nan",
    "+nan",
    "-nan",
    "inf",
    "-inf",
    "1e308",
    "-1e308",
    "1.8e308",
    "1e39",
    "1e31",
    "1e13",
    "-1e13",
    "1e-300",
    "5e-324",
    "0",
    "-0",
    "0.0",
    "-1",
    "-0.5",
    "2",
    "65",
    "64",
    "16384",
    "16385",
    "100000",
    "4294967296",
    "-2147483649",
    "9223372036854775807",
    "99999999999999999999",
    "1e-13",
    "0x10",
    "1_000",
    "1e",
    ".",
    "--1",
];

const KEYS: &[&str] = &[
    "render",
    "width",
    "height",
    "background",
    "epsilon",
    "camera",
    "projection",
    "eye",
    "target",
    "up",
    "fov_y",
    "light",
    "direction",
    "intensity",
    "object",
    "name",
    "color",
    "base",
    "transform",
    "scale",
    "rotate",
    "translate",
    "perturbation",
    "quadric",
    "form_factor",
    "scene",
    "combine",
    "bounds",
    "sphere",
    "ellipsoid",
    "cylinder",
    "plane",
    "coefficients",
    "center",
    "radius",
    "radii",
    "axis",
    "normal",
    "offset",
    "xx",
    "c",
];

const INSERTS: &[&str] = &[
    "[",
    "]",
    "{",
    "}",
    "=",
    "\"",
    "'",
    ",",
    "\n",
    "#",
    ".",
    "-",
    "+",
    "e",
    "^",
    "(",
    ")",
    "|",
    "&",
    "x",
    " ",
    "\\",
    "[[object]]\n",
    "[[object.perturbation]]\n",
    "[scene]\n",
    "\u{e9}",
    "\u{0}",
    "\"\"\"",
];

/// Spans of number-like tokens (digits with signs, dots and exponents).
fn numbers(s: &[u8]) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    let mut i = 0;
    while i < s.len() {
        let starts = s[i].is_ascii_digit()
            || ((s[i] == b'-' || s[i] == b'+' || s[i] == b'.')
                && s.get(i + 1).is_some_and(|c| c.is_ascii_digit()));
        let after_ident = i > 0 && (s[i - 1].is_ascii_alphanumeric() || s[i - 1] == b'_');
        if starts && !after_ident {
            let j = i
                + 1
                + s[i + 1..]
                    .iter()
                    .take_while(|c| c.is_ascii_digit() || b".eE+-_".contains(c))
                    .count();
            out.push((i, j));
            i = j;
        } else {
            i += 1;
        }
    }
    out
}

/// Spans of keys: identifiers followed by optional spaces and `=`.
fn keys(s: &[u8]) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    let mut i = 0;
    while i < s.len() {
        if s[i].is_ascii_alphabetic() || s[i] == b'_' {
            let j = i + s[i..]
                .iter()
                .take_while(|c| c.is_ascii_alphanumeric() || **c == b'_')
                .count();
            let k = j + s[j..].iter().take_while(|c| **c == b' ').count();
            if s.get(k) == Some(&b'=') && s.get(k + 1) != Some(&b'=') {
                out.push((i, j));
            }
            i = j;
        } else {
            i += 1;
        }
    }
    out
}

fn lines(s: &[u8]) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    let mut start = 0;
    for (i, c) in s.iter().enumerate() {
        if *c == b'\n' {
            out.push((start, i + 1));
            start = i + 1;
        }
    }
    if start < s.len() {
        out.push((start, s.len()));
    }
    out
}

fn splice(s: &mut Vec<u8>, (a, b): (usize, usize), with: &[u8]) {
    s.splice(a..b, with.iter().copied());
}

fn mutate_once(rng: &mut Rng, s: &mut Vec<u8>) {
    if s.is_empty() {
        s.extend_from_slice(rng.pick(INSERTS).as_bytes());
        return;
    }
    match rng.below(10) {
        0 => {
            let i = rng.below(s.len());
            s[i] ^= 1 << rng.below(8);
        }
        1 => {
            let i = rng.below(s.len());
            let n = 1 + rng.below(16);
            s.drain(i..(i + n).min(s.len()));
        }
        2 => {
            let i = rng.below(s.len());
            let n = 1 + rng.below(64);
            let chunk = s[i..(i + n).min(s.len())].to_vec();
            let at = rng.below(s.len() + 1);
            splice(s, (at, at), &chunk);
        }
        3..=5 => {
            let spans = numbers(s);
            if !spans.is_empty() {
                let sp = *rng.pick(&spans);
                splice(s, sp, rng.pick(WEIRD_NUMBERS).as_bytes());
            }
        }
        6 => {
            let spans = keys(s);
            if !spans.is_empty() {
                let sp = *rng.pick(&spans);
                let name = match rng.below(3) {
                    0 => format!("{}x", String::from_utf8_lossy(&s[sp.0..sp.1])),
                    1 => String::from_utf8_lossy(&s[sp.0 + 1..sp.1]).into_owned(),
                    _ => rng.pick(KEYS).to_string(),
                };
                splice(s, sp, name.as_bytes());
            }
        }
        7 => {
            let ls = lines(s);
            let sp = *rng.pick(&ls);
            splice(s, sp, b"");
        }
        8 => {
            let ls = lines(s);
            let sp = *rng.pick(&ls);
            let line = s[sp.0..sp.1].to_vec();
            let at = rng.pick(&ls).0;
            splice(s, (at, at), &line);
        }
        _ => {
            let at = rng.below(s.len() + 1);
            splice(s, (at, at), rng.pick(INSERTS).as_bytes());
        }
    }
}

fn mutants(n: usize) -> Vec<Vec<u8>> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap()
        .join("examples");
    let mut sources: Vec<PathBuf> = std::fs::read_dir(&root)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .collect();
    sources.sort();
    assert!(sources.len() >= 3);
    let sources: Vec<Vec<u8>> = sources.iter().map(|p| std::fs::read(p).unwrap()).collect();
    let mut rng = Rng(SEED);
    (0..n)
        .map(|_| {
            let mut s = rng.pick(&sources).clone();
            for _ in 0..1 + rng.below(3) {
                mutate_once(&mut rng, &mut s);
            }
            s
        })
        .collect()
}

/// What the CLI would answer: `Ok` for exit 0, `Err(message)` for exit 2.
#[derive(Debug, PartialEq)]
struct Verdict {
    check: Result<(), String>,
    render: Result<(), String>,
}

/// The CLI's `check` and `render --size 8x6`, through the library.
fn in_process(text: &str, caster: &mut CpuCaster) -> Verdict {
    let scene = match parse_scene(text, "m.toml", "m") {
        Ok(s) => s,
        Err(e) => {
            return Verdict {
                check: Err(e.to_string()),
                render: Err(e.to_string()),
            }
        }
    };
    let flat = FlatScene::lower(&scene).expect("a loaded scene lowers");
    let r = &scene.render;
    let own = View {
        width: r.width,
        height: r.height,
        camera: scene.camera,
        epsilon: r.epsilon,
    };
    let check = limits::check(&flat, &own).map_err(|e| e.to_string());
    let tiny = View {
        width: 8,
        height: 6,
        ..own
    };
    let render = match limits::check(&flat, &tiny) {
        Err(e) => Err(e.to_string()),
        Ok(()) => match caster.render(&flat, &tiny) {
            Ok(f) => {
                assert_eq!((f.width, f.height, f.rgba.len()), (8, 6, 48));
                Ok(())
            }
            Err(e @ (RenderError::View(_) | RenderError::Limit(_))) => Err(e.to_string()),
            Err(e) => {
                panic!("a backend failure (exit 1) instead of an image or an input error: {e}")
            }
        },
    };
    Verdict { check, render }
}

fn show(m: &[u8]) -> String {
    String::from_utf8_lossy(m).chars().take(3000).collect()
}

#[test]
fn mutated_examples_give_an_image_or_a_clear_error() {
    let all = mutants(IN_PROCESS);
    let mut caster = CpuCaster::new(Some(1)).unwrap();
    let (mut utf8, mut ok, mut refused) = (0, 0, 0);
    let mut verdicts = Vec::with_capacity(all.len());
    for (i, m) in all.iter().enumerate() {
        let Ok(text) = std::str::from_utf8(m) else {
            utf8 += 1;
            verdicts.push(None);
            continue;
        };
        let v = catch_unwind(AssertUnwindSafe(|| in_process(text, &mut caster)))
            .unwrap_or_else(|_| panic!("mutant #{i} panicked:\n{}", show(m)));
        for e in [&v.check, &v.render]
            .into_iter()
            .filter_map(|r| r.as_ref().err())
        {
            assert!(!e.is_empty() && !e.contains("panicked"), "mutant #{i}: {e}");
        }
        if v.render.is_ok() {
            ok += 1;
        } else {
            refused += 1;
        }
        verdicts.push(Some(v));
    }
    eprintln!(
        "{} mutants: {ok} render, {refused} refused, {utf8} not UTF-8",
        all.len()
    );
    assert!(
        ok > all.len() / 20 && refused > all.len() / 20,
        "the mutations are too mild or too harsh"
    );

    // A sample through the binary, which must agree with the in-process verdicts.
    let d = std::env::temp_dir().join(format!("fbs-mutations-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    let step = all.len() / THROUGH_THE_BINARY;
    for (i, m) in all.iter().enumerate().step_by(step) {
        std::fs::write(d.join("m.toml"), m).unwrap();
        let _ = std::fs::remove_file(d.join("out.png"));
        for render in [false, true] {
            let mut c = Command::new(env!("CARGO_BIN_EXE_fbs"));
            c.current_dir(&d).env("RUST_BACKTRACE", "1");
            if render {
                c.args([
                    "render",
                    "m.toml",
                    "--size",
                    "8x6",
                    "--threads",
                    "1",
                    "-o",
                    "out.png",
                ]);
            } else {
                c.args(["check", "m.toml"]);
            }
            let o = c.output().unwrap();
            let err = String::from_utf8_lossy(&o.stderr);
            let what = if render { "render" } else { "check" };
            let ctx = || {
                format!(
                    "mutant #{i}, fbs {what}: exit {:?}\n{err}\n--- scene:\n{}",
                    o.status.code(),
                    show(m)
                )
            };
            assert!(matches!(o.status.code(), Some(0 | 2)), "{}", ctx());
            for bad in [
                "panicked",
                "internal error",
                "RUST_BACKTRACE",
                "stack backtrace",
            ] {
                assert!(!err.contains(bad), "{}", ctx());
            }
            if o.status.code() == Some(2) {
                assert!(err.starts_with("error:"), "{}", ctx());
            }
            if let Some(v) = &verdicts[i] {
                let expected = if render { &v.render } else { &v.check };
                assert_eq!(
                    o.status.code() == Some(0),
                    expected.is_ok(),
                    "in-process said {expected:?}; {}",
                    ctx()
                );
            } else {
                assert_eq!(o.status.code(), Some(2), "{}", ctx());
                assert!(err.contains("UTF-8"), "{}", ctx());
            }
            if render {
                let png = std::fs::read(d.join("out.png")).ok();
                match o.status.code() {
                    Some(0) => {
                        let b = png.unwrap_or_else(|| panic!("no image: {}", ctx()));
                        assert!(
                            b.starts_with(b"\x89PNG\r\n\x1a\n")
                                && b.ends_with(b"IEND\xae\x42\x60\x82"),
                            "{}",
                            ctx()
                        );
                    }
                    _ => assert!(png.is_none(), "an image after an error: {}", ctx()),
                }
            }
            let names: Vec<String> = std::fs::read_dir(&d)
                .unwrap()
                .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
                .collect();
            assert!(
                names.iter().all(|n| n == "m.toml" || n == "out.png"),
                "left behind: {names:?}; {}",
                ctx()
            );
        }
    }
}
