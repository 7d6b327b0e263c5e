//! `fbs-bench accuracy`: speed against accuracy of the CPU ray solvers.
//!
//! For each scene ([`accuracy_scene`]) and each method and parameter ([`method_grid`]) the
//! frame is timed (median of `--frames` after one warm-up, `--threads` threads) and compared
//! pixel by pixel with the exact reference of `fbs-tests` ([`Errors`]): depth and normal errors
//! on the pixels both hit, and the pixels only one of them hits. One row per scene, method and
//! parameter goes to `DIR/accuracy.csv` ([`ErrRow`]); the charts are drawn from that file only
//! ([`crate::accplot`]).

use std::path::{Path, PathBuf};
use std::time::Instant;

use fbs_core::{FlatScene, Frame, RayCaster, Scene, View};
use fbs_cpu::Method;
use fbs_tests::{Reference, Tolerances};

use serde::{Deserialize, Serialize};

use crate::csv::{num, Layout};
use crate::BenchError;

/// The scenes of the accuracy study, by name.
pub const ACCURACY_SCENES: &[&str] = &["sphere", "paper-64", "bumps-64", "csg-drill"];

/// One method with its parameter, as run.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MethodRun {
    /// The CPU method.
    pub method: Method,
    /// The view's epsilon it runs with.
    pub epsilon: f64,
}

impl MethodRun {
    /// `taylor`, `interval`, `march`, `sphere`, `analytic`.
    pub fn name(&self) -> &'static str {
        self.method.name()
    }

    /// The parameter in words, CSV-safe (no commas): `eps=1e-5`, `steps=256`,
    /// `factor=1;max_steps=512`.
    pub fn param(&self) -> String {
        match self.method {
            Method::Taylor | Method::Interval | Method::Analytic => {
                format!("eps={:e}", self.epsilon)
            }
            Method::March { steps } => format!("steps={steps}"),
            Method::Sphere { factor, max_steps } => {
                format!("factor={factor};max_steps={max_steps}")
            }
        }
    }

    /// The curve this point belongs to in the Pareto chart (`sphere x0.5`, ...).
    pub fn series(&self) -> String {
        match self.method {
            Method::Sphere { factor, .. } => format!("sphere x{factor}"),
            m => m.name().to_string(),
        }
    }

    /// A short label (`march-256`, `sphere-1x-512`, `taylor`, ...), used in the stability study.
    pub fn label(&self) -> String {
        match self.method {
            Method::March { steps } => format!("march-{steps}"),
            Method::Sphere { factor, max_steps } => format!("sphere-{factor}x-{max_steps}"),
            m => m.name().to_string(),
        }
    }
}

/// The method grid of the accuracy study: taylor at four epsilons, interval at 1e-5, march at
/// six step counts, sphere tracing at three factors times three step limits, and analytic
/// (plain quadrics only). March and sphere refine with the default epsilon 1e-5.
pub fn method_grid() -> Vec<MethodRun> {
    let mut v = Vec::new();
    for eps in [1e-3, 1e-4, 1e-5, 1e-6] {
        v.push(MethodRun {
            method: Method::Taylor,
            epsilon: eps,
        });
    }
    v.push(MethodRun {
        method: Method::Interval,
        epsilon: 1e-5,
    });
    for steps in [32, 64, 128, 256, 512, 1024] {
        v.push(MethodRun {
            method: Method::March { steps },
            epsilon: 1e-5,
        });
    }
    for factor in [0.5, 1.0, 2.0] {
        for max_steps in [128, 512, 2048] {
            v.push(MethodRun {
                method: Method::Sphere { factor, max_steps },
                epsilon: 1e-5,
            });
        }
    }
    v.push(MethodRun {
        method: Method::Analytic,
        epsilon: 1e-5,
    });
    v
}

/// The error for a `--scenes` entry that is neither a built-in nor a scene file.
fn unknown(entry: &str) -> BenchError {
    BenchError::Usage(format!(
        "unknown scene `{entry}`: expected sphere, paper-N, bumps-N, csg-drill or a .toml scene file"
    ))
}

/// A scene of the accuracy study by name: the built-ins `sphere`, `paper-N`, `bumps-N`, and
/// `csg-drill` (the conformance case `difference_perturbed`: a bumpy sphere drilled by a bumpy
/// cylinder).
pub fn accuracy_scene(name: &str) -> Option<Scene> {
    if name == "csg-drill" {
        return fbs_tests::case("difference_perturbed").map(|c| (c.build)().0);
    }
    fbs_core::builtin::by_name(name)
}

/// Errors of a frame against the exact reference.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Errors {
    /// Pixels in the image.
    pub pixels: usize,
    /// Pixels the reference hits.
    pub reference_hits: usize,
    /// Mean |depth - reference depth| over the pixels both hit (0 when none).
    pub mean_depth_error: f64,
    /// Largest of those.
    pub max_depth_error: f64,
    /// Pixels the reference hits and the frame misses.
    pub missed: usize,
    /// Pixels the frame hits and the reference misses.
    pub false_hits: usize,
    /// Mean angle between the normals, degrees, over the pixels both hit.
    pub mean_normal_error: f64,
    /// Largest of those.
    pub max_normal_error: f64,
    /// Of the missed and false hits, those the conformance suite would excuse as near-tangent
    /// (the reference itself is ill-conditioned there).
    pub excused: usize,
}

impl Errors {
    /// Missed plus false hits.
    pub fn mask_errors(&self) -> usize {
        self.missed + self.false_hits
    }
}

/// Compare a frame with the reference pixel by pixel (no pixel is excused; the near-tangent
/// count of the conformance suite is reported on the side in [`Errors::excused`]).
pub fn errors(reference: &Reference, frame: &Frame) -> Errors {
    let mut e = Errors {
        pixels: reference.pixels.len(),
        ..Errors::default()
    };
    let (mut sum_d, mut sum_n, mut both) = (0.0, 0.0, 0usize);
    let view = reference.view();
    let tol = Tolerances::new(fbs_tests::Precision::F64, view.epsilon);
    let w = view.width as usize;
    for (i, r) in reference.pixels.iter().enumerate() {
        let d = frame.depth.get(i).copied().unwrap_or(f32::NAN);
        match (r, d.is_nan()) {
            (Some(h), false) => {
                both += 1;
                let de = (d as f64 - h.t).abs();
                sum_d += de;
                e.max_depth_error = e.max_depth_error.max(de);
                let n = frame.normals[i];
                let dot = (n[0] as f64 * h.normal[0]
                    + n[1] as f64 * h.normal[1]
                    + n[2] as f64 * h.normal[2])
                    / ((n[0] as f64).hypot(n[1] as f64).hypot(n[2] as f64)).max(1e-300);
                let ang = if dot.is_nan() {
                    180.0
                } else {
                    dot.clamp(-1.0, 1.0).acos().to_degrees()
                };
                sum_n += ang;
                e.max_normal_error = e.max_normal_error.max(ang);
            }
            (Some(_), true) => e.missed += 1,
            (None, false) => e.false_hits += 1,
            (None, true) => {}
        }
        if r.is_some() == d.is_nan()
            && reference.near_tangent((i / w) as u32, (i % w) as u32, tol.tangent_delta)
        {
            e.excused += 1;
        }
    }
    e.reference_hits = reference.pixels.iter().filter(|p| p.is_some()).count();
    if both > 0 {
        e.mean_depth_error = sum_d / both as f64;
        e.mean_normal_error = sum_n / both as f64;
    }
    e
}

/// One row of `accuracy.csv` or `stability.csv`.
#[derive(Clone, Debug, PartialEq)]
pub struct ErrRow {
    /// Scene name.
    pub scene: String,
    /// Method name (`taylor`, `march`, ..., or a GPU backend's name).
    pub method: String,
    /// The parameter (`eps=1e-5`, `steps=256`, `factor=1;max_steps=512`).
    pub param: String,
    /// The curve in the chart (`sphere x0.5` etc.).
    pub series: String,
    /// Backend (`cpu` with the thread count, `wgpu`, `vulkan`).
    pub backend: String,
    /// Image width.
    pub width: u32,
    /// Image height.
    pub height: u32,
    /// Median frame time, ms (NaN when the method could not run).
    pub ms: f64,
    /// The errors against the reference.
    pub errors: Errors,
    /// Empty, or why the method did not run on this scene.
    pub note: String,
}

/// The columns of `accuracy.csv` and `stability.csv`.
pub const HEADER: &[&str] = &[
    "scene",
    "method",
    "param",
    "series",
    "backend",
    "width",
    "height",
    "ms",
    "mean_depth_error",
    "max_depth_error",
    "missed",
    "false_hits",
    "mean_normal_error",
    "max_normal_error",
    "reference_hits",
    "pixels",
    "excused_tangent",
    "note",
];

/// A row as an error CSV has it, every column by name; when read, a missing or empty column
/// is empty text, no count or a NaN number.
#[derive(Debug, Serialize, Deserialize)]
struct ErrRecord {
    #[serde(default)]
    scene: String,
    #[serde(default)]
    method: String,
    #[serde(default)]
    param: String,
    #[serde(default)]
    series: String,
    #[serde(default)]
    backend: String,
    #[serde(default)]
    width: Option<u32>,
    #[serde(default)]
    height: Option<u32>,
    #[serde(default = "nan", deserialize_with = "nan_if_empty")]
    #[serde(serialize_with = "num::fixed4")]
    ms: f64,
    #[serde(default = "nan", deserialize_with = "nan_if_empty")]
    #[serde(serialize_with = "num::exp")]
    mean_depth_error: f64,
    #[serde(default = "nan", deserialize_with = "nan_if_empty")]
    #[serde(serialize_with = "num::exp")]
    max_depth_error: f64,
    #[serde(default)]
    missed: Option<usize>,
    #[serde(default)]
    false_hits: Option<usize>,
    #[serde(default = "nan", deserialize_with = "nan_if_empty")]
    #[serde(serialize_with = "num::fixed6")]
    mean_normal_error: f64,
    #[serde(default = "nan", deserialize_with = "nan_if_empty")]
    #[serde(serialize_with = "num::fixed6")]
    max_normal_error: f64,
    #[serde(default)]
    reference_hits: Option<usize>,
    #[serde(default)]
    pixels: Option<usize>,
    #[serde(default)]
    excused_tangent: Option<usize>,
    #[serde(default, serialize_with = "num::one_line")]
    note: String,
}

fn nan() -> f64 {
    f64::NAN
}

/// An empty number field reads as NaN.
fn nan_if_empty<'de, D: serde::Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
}

impl From<&ErrRow> for ErrRecord {
    fn from(r: &ErrRow) -> ErrRecord {
        let e = &r.errors;
        ErrRecord {
            scene: r.scene.clone(),
            method: r.method.clone(),
            param: r.param.clone(),
            series: r.series.clone(),
            backend: r.backend.clone(),
            width: Some(r.width),
            height: Some(r.height),
            ms: r.ms,
            mean_depth_error: e.mean_depth_error,
            max_depth_error: e.max_depth_error,
            missed: Some(e.missed),
            false_hits: Some(e.false_hits),
            mean_normal_error: e.mean_normal_error,
            max_normal_error: e.max_normal_error,
            reference_hits: Some(e.reference_hits),
            pixels: Some(e.pixels),
            excused_tangent: Some(e.excused),
            note: r.note.clone(),
        }
    }
}

impl From<ErrRecord> for ErrRow {
    fn from(r: ErrRecord) -> ErrRow {
        let series = Some(r.series)
            .filter(|s| !s.is_empty())
            .unwrap_or_else(|| r.method.clone());
        ErrRow {
            scene: r.scene,
            method: r.method,
            param: r.param,
            series,
            backend: r.backend,
            width: r.width.unwrap_or(0),
            height: r.height.unwrap_or(0),
            ms: r.ms,
            errors: Errors {
                pixels: r.pixels.unwrap_or(0),
                reference_hits: r.reference_hits.unwrap_or(0),
                mean_depth_error: r.mean_depth_error,
                max_depth_error: r.max_depth_error,
                missed: r.missed.unwrap_or(0),
                false_hits: r.false_hits.unwrap_or(0),
                mean_normal_error: r.mean_normal_error,
                max_normal_error: r.max_normal_error,
                excused: r.excused_tangent.unwrap_or(0),
            },
            note: r.note,
        }
    }
}

/// The columns an error CSV must have.
const NEED: &[&str] = &[
    "scene",
    "method",
    "backend",
    "ms",
    "max_depth_error",
    "missed",
    "false_hits",
];

/// The text of an error CSV (`accuracy.csv`, `stability.csv`).
pub fn format_rows(rows: &[ErrRow]) -> Result<String, BenchError> {
    let records: Vec<ErrRecord> = rows.iter().map(ErrRecord::from).collect();
    crate::csv::to_text(Path::new("accuracy.csv"), HEADER, &records)
}

/// Parse an error CSV (columns found by name, so extra columns are allowed, and short
/// records read as empty where they end).
pub fn parse_rows(path: &Path, text: &str) -> Result<Vec<ErrRow>, BenchError> {
    let layout = Layout {
        written: HEADER,
        required: NEED,
        exact: false,
        flexible: true,
    };
    Ok(crate::csv::from_text::<ErrRecord>(path, text, &layout)?
        .into_iter()
        .map(|(_, r)| ErrRow::from(r))
        .collect())
}

/// Read an error CSV.
pub fn read_rows(path: &Path) -> Result<Vec<ErrRow>, BenchError> {
    parse_rows(path, &crate::csv::read_text(path)?)
}

/// A timed render: the last frame and the median wall time of `frames` renders after one
/// warm-up render.
pub fn timed(
    caster: &mut dyn RayCaster,
    flat: &FlatScene,
    view: &View,
    frames: u32,
) -> Result<(Frame, f64), String> {
    let mut frame = Frame::default();
    caster
        .render_into(flat, view, &mut frame)
        .map_err(|e| e.to_string())?;
    let mut times = Vec::new();
    for _ in 0..frames.max(1) {
        let t0 = Instant::now();
        caster
            .render_into(flat, view, &mut frame)
            .map_err(|e| e.to_string())?;
        times.push(t0.elapsed().as_secs_f64() * 1e3);
    }
    Ok((frame, crate::stats::median(&times)))
}

/// One line of progress on stderr.
fn progress(row: &ErrRow) {
    eprintln!(
        "{:<10} {:<9} {:<26} {:>9.2} ms  max depth {:.2e}  missed {:>5}  false {:>5} {}",
        row.scene,
        row.method,
        row.param,
        row.ms,
        row.errors.max_depth_error,
        row.errors.missed,
        row.errors.false_hits,
        row.note
    );
}

/// A row not measured yet (NaN time, no errors, no note).
fn blank_row(
    scene: &str,
    method: &str,
    param: String,
    series: String,
    backend: String,
    size: (u32, u32),
) -> ErrRow {
    ErrRow {
        scene: scene.into(),
        method: method.into(),
        param,
        series,
        backend,
        width: size.0,
        height: size.1,
        ms: f64::NAN,
        errors: Errors::default(),
        note: String::new(),
    }
}

/// Options of an accuracy run.
#[derive(Clone, Debug)]
pub struct AccuracyOptions {
    /// Image width and height.
    pub size: (u32, u32),
    /// Output folder.
    pub out: PathBuf,
    /// Scene names and scene files ([`crate::scenefile`]).
    pub scenes: Vec<String>,
    /// Timed frames per point (median).
    pub frames: u32,
    /// CPU threads.
    pub threads: usize,
    /// Skip a method's remaining parameters on a scene once one frame takes longer than this
    /// (ms); 0 = never.
    pub budget_ms: f64,
    /// The command line, for the README.
    pub command: String,
}

/// Run the accuracy study; returns the rows (also written to `DIR/accuracy.csv`).
pub fn run_accuracy(o: &AccuracyOptions) -> Result<Vec<ErrRow>, BenchError> {
    std::fs::create_dir_all(&o.out).map_err(|e| BenchError::io(&o.out, e))?;
    let grid = method_grid();
    let mut rows = Vec::new();
    // Peer renderers (cargo feature `peers`) run on the same threads as the CPU methods.
    let (mut peers, peers_skipped) = crate::backends::start_peers(o.threads);
    for s in &peers_skipped {
        eprintln!("accuracy: peer {} skipped: {}", s.name, s.reason);
    }
    let files = crate::scenefile::load_all(&o.scenes, &[], o.size.0, o.size.1)?;
    for entry in &o.scenes {
        let (name, scene, flat) = match files.iter().find(|f| f.path.as_os_str() == entry.as_str())
        {
            Some(f) => (f.name().to_string(), f.scene.clone(), f.flat.clone()),
            None => {
                let scene = accuracy_scene(entry).ok_or_else(|| unknown(entry))?;
                let flat = FlatScene::lower(&scene)?;
                (entry.clone(), scene, flat)
            }
        };
        let name = &name;
        // a scene file's camera and precision; the built-ins' are View::new's
        let base = crate::scenefile::view_of(&scene, o.size.0, o.size.1);
        // The reference is exact (it does not use the view's epsilon): one per scene.
        let reference =
            Reference::render(&flat, &base).map_err(|e| BenchError::Usage(e.to_string()))?;
        let mut slow: Vec<String> = Vec::new();
        for run in &grid {
            let view = View {
                epsilon: run.epsilon,
                ..base
            };
            let mut caster =
                crate::backends::open_cpu(o.threads, run.method).map_err(BenchError::Usage)?;
            let mut row = blank_row(
                name,
                run.name(),
                run.param(),
                run.series(),
                format!("{}{}", crate::backends::cpu_name(), o.threads),
                o.size,
            );
            if slow.contains(&row.series) {
                row.note = format!(
                    "skipped: a cheaper setting of {} took over {} ms",
                    row.series, o.budget_ms
                );
            } else {
                match timed(&mut caster, &flat, &view, o.frames) {
                    Ok((frame, ms)) => {
                        row.ms = ms;
                        row.errors = errors(&reference, &frame);
                        if o.budget_ms > 0.0 && ms > o.budget_ms {
                            slow.push(row.series.clone());
                        }
                    }
                    Err(e) => row.note = e,
                }
            }
            progress(&row);
            rows.push(row);
            crate::write_atomic(&o.out.join("accuracy.csv"), format_rows(&rows)?.as_bytes())?;
        }
        for p in peers.iter_mut() {
            let view = base;
            let mut row = blank_row(
                name,
                &p.name,
                format!("voxels={}x{}x{}", o.size.0, o.size.1, o.size.1),
                p.name.clone(),
                format!("{}{}", p.name, o.threads),
                o.size,
            );
            match timed(p.caster.as_mut(), &flat, &view, o.frames) {
                Ok((frame, ms)) => {
                    row.ms = ms;
                    row.errors = errors(&reference, &frame);
                }
                Err(e) => row.note = e,
            }
            progress(&row);
            rows.push(row);
            crate::write_atomic(&o.out.join("accuracy.csv"), format_rows(&rows)?.as_bytes())?;
        }
    }
    write_readme(&o.out, "accuracy", &o.command, o, &rows)?;
    Ok(rows)
}

/// A markdown table of rows.
pub fn table(rows: &[ErrRow]) -> String {
    let mut s = String::from(
        "| scene | method | param | ms | mean depth err | max depth err | missed | false hits | mean normal err (deg) | max normal err (deg) |\n|---|---|---|---:|---:|---:|---:|---:|---:|---:|\n",
    );
    for r in rows {
        let e = &r.errors;
        if !r.note.is_empty() {
            s.push_str(&format!(
                "| {} | {} | {} | – | – | – | – | – | – | {} |\n",
                r.scene, r.method, r.param, r.note
            ));
            continue;
        }
        s.push_str(&format!(
            "| {} | {} | {} | {:.2} | {:.1e} | {:.1e} | {} | {} | {:.3} | {:.2} |\n",
            r.scene,
            r.method,
            r.param,
            r.ms,
            e.mean_depth_error,
            e.max_depth_error,
            e.missed,
            e.false_hits,
            e.mean_normal_error,
            e.max_normal_error
        ));
    }
    s
}

/// The README beside a CSV: command, revision, machine, date, and the table.
pub fn write_readme(
    dir: &Path,
    what: &str,
    command: &str,
    o: &AccuracyOptions,
    rows: &[ErrRow],
) -> Result<(), BenchError> {
    let rev = crate::meta::git_revision()
        .map(|r| r.to_string())
        .unwrap_or_else(|| "unknown (not a git checkout)".into());
    let cpu = fbs_cpu::cpu_model();
    let text = format!(
        "# fbs-bench {what}\n\n- command: `{command}`\n- git revision: {rev}\n- machine: {} ({cpu}, {} logical CPUs), load average {}\n- date (UTC): {}\n- image: {}x{}, CPU threads: {}, timed frames per point: {} (median, after one warm-up)\n\nRaw data: `{what}.csv` (one row per scene, method and parameter). Charts: `fbs-bench plot-accuracy DIR` redraws them from the CSV alone.\n\n{}",
        crate::meta::hostname(),
        crate::meta::threads(),
        crate::meta::load_average().unwrap_or_else(|| "unknown".into()),
        crate::meta::UtcTime::now().iso(),
        o.size.0,
        o.size.1,
        o.threads,
        o.frames,
        table(rows)
    );
    crate::write_atomic(&dir.join("README.md"), text.as_bytes())
}

/// `fbs-bench accuracy`: run, then chart.
pub fn cli(a: &crate::args::AccuracyArgs, command: String) -> Result<(), BenchError> {
    let out = a.out.clone().unwrap_or_else(|| {
        PathBuf::from(format!(
            "results/accuracy-{}",
            crate::meta::UtcTime::now().date()
        ))
    });
    for s in &a.scenes {
        if !crate::scenefile::is_file(s) && accuracy_scene(s).is_none() {
            return Err(unknown(s));
        }
    }
    let o = AccuracyOptions {
        size: (a.size.width, a.size.height),
        out: out.clone(),
        scenes: a.scenes.clone(),
        frames: a.frames,
        threads: a.threads as usize,
        budget_ms: a.budget_ms,
        command,
    };
    let rows = run_accuracy(&o)?;
    println!("{}", table(&rows));
    println!("wrote {}", out.join("accuracy.csv").display());
    println!("wrote {}", out.join("README.md").display());
    if !a.no_plot {
        for f in crate::accplot::plot_dir(&out)? {
            println!("wrote {}", f.display());
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn header_is_the_record_fields() {
        let row = ErrRow {
            scene: "s".into(),
            method: "taylor".into(),
            param: String::new(),
            series: "taylor".into(),
            backend: "cpu".into(),
            width: 1,
            height: 1,
            ms: 1.0,
            errors: Errors::default(),
            note: String::new(),
        };
        let mut w = ::csv::Writer::from_writer(Vec::new());
        w.serialize(ErrRecord::from(&row)).unwrap();
        let text = String::from_utf8(w.into_inner().unwrap()).unwrap();
        assert_eq!(text.lines().next().unwrap(), HEADER.join(","));
    }
}
