//! `fbs-bench scaling`: how the cost of a frame grows with the number of perturbations.
//!
//! Every scene of the families `paper-N` (non-overlapping bumps that shrink like 1/sqrt(N)) and
//! `bumps-N` (overlapping bumps of a fixed size), and optionally `sphere`, is rendered on each
//! selected backend of the registry ([`crate::backends`]; `cpu` runs with `--threads`
//! threads): one warm-up frame, then `--frames` timed frames in one sequence of
//! `RayCaster::render_frames` (a GPU backend keeps several in flight), whose mean interval
//! between frames handed over is the sequence's time per frame; the median of those over the
//! rounds is the row's `ms`. With `--rounds R` the timed frames are taken in R
//! passes over all the scenes (the warm-up and the checks in the first), so that a machine
//! whose speed drifts during the run slows every scene alike. Beside it: the cells whose enclosure was computed
//! and the terms evaluated in them, per pixel (where the backend counts them), the pixels hit,
//! and with `--check` the errors against the exact reference of `fbs-tests`
//! ([`crate::accuracy::errors`], one reference per scene shared by all backends).
//!
//! A slow backend (a GPU backend on llvmpipe) would take minutes at large N: once one of its
//! frames on a family takes longer than `--budget-ms`, its larger N of that family are skipped
//! (a row with a `note` says so), and a warm-up frame over the budget is the only frame timed.
//!
//! One row per scene and backend goes to `DIR/scaling.csv` ([`ScalingRow`], [`HEADER`]),
//! rewritten after every row; `DIR/README.md` has the command, revision, machine, load and the
//! tables (ratios to N = 0 per backend and family, ratios to `cpu` per scene, the targets
//! [`targets`] decides); the charts are drawn from the CSV alone ([`crate::scaleplot`], also
//! `fbs-bench plot-scaling DIR`).

use std::path::PathBuf;
use std::time::Instant;

use fbs_core::{builtin, FlatScene, Frame, Scene, View};
use fbs_tests::Reference;

use crate::accuracy::{errors, Errors};
use crate::args::ScalingArgs;
use crate::backends::{self, Running, Skipped};
use crate::meta::{self, UtcTime};
use crate::scenefile::SceneFile;
use crate::BenchError;

pub use crate::scalerows::{format, parse, read, write, ScalingRow, HEADER, REQUIRED};

/// The CSV file a scaling run writes into its folder.
pub const CSV_NAME: &str = "scaling.csv";

/// The backend the ratios "to cpu" divide by: the registry's CPU backend.
pub fn cpu() -> &'static str {
    backends::cpu_name()
}

/// A pixel both hit counts in `depth_off_pixels` when its depth differs from the reference's
/// by more than this (scene units; the view volume is 2 wide).
pub const DEPTH_OFF: f64 = 1e-3;

/// Pixels that both the frame and the reference hit, with depths more than [`DEPTH_OFF`]
/// apart (a wrong surface or a wrong bump rather than rounding).
pub fn depth_off_pixels(reference: &Reference, frame: &Frame) -> u64 {
    reference
        .pixels
        .iter()
        .zip(&frame.depth)
        .filter(
            |(r, d)| matches!(r, Some(h) if !d.is_nan() && (**d as f64 - h.t).abs() > DEPTH_OFF),
        )
        .count() as u64
}

/// One scene of a scaling run.
#[derive(Clone, Debug)]
pub struct ScaleScene {
    /// `paper`, `bumps` or `sphere`; for a scene file its name without a trailing `-N`
    /// ([`crate::scenefile::family`]).
    pub family: String,
    /// Number of perturbations (0 for `sphere`).
    pub n: usize,
    /// The built-in's name (`paper-64`, ...) or the file's stem.
    pub name: String,
    /// The scene file, loaded and checked (`None`: a built-in).
    pub file: Option<SceneFile>,
}

/// The scenes of a run, in the order they are rendered: `sphere` (if asked), then `paper-N`
/// and `bumps-N` by ascending N.
pub fn scenes(paper: &[usize], bumps: &[usize], sphere: bool) -> Vec<ScaleScene> {
    let mut v = Vec::new();
    if sphere {
        v.push(ScaleScene {
            family: "sphere".into(),
            n: 0,
            name: "sphere".into(),
            file: None,
        });
    }
    for (family, counts) in [("paper", paper), ("bumps", bumps)] {
        let mut c = counts.to_vec();
        c.sort_unstable();
        c.dedup();
        for n in c {
            v.push(ScaleScene {
                family: family.into(),
                n,
                name: format!("{family}-{n}"),
                file: None,
            });
        }
    }
    v
}

/// The scenes of scene files, after the built-ins, in the order given: each file one scene,
/// named by its stem, N its number of perturbations.
pub fn file_scenes(files: Vec<SceneFile>) -> Vec<ScaleScene> {
    files
        .into_iter()
        .map(|f| ScaleScene {
            family: crate::scenefile::family(f.name()),
            n: f.scene.perturbation_count(),
            name: f.name().to_string(),
            file: Some(f),
        })
        .collect()
}

/// Options of a scaling run (the flags, resolved).
#[derive(Clone, Debug)]
pub struct ScalingOptions {
    /// Image width and height.
    pub size: (u32, u32),
    /// The scenes.
    pub scenes: Vec<ScaleScene>,
    /// Registry names of the backends, in order.
    pub backends: Vec<String>,
    /// Timed frames per scene and backend in each round.
    pub frames: u32,
    /// Rounds over all the scenes ([`crate::args::ScalingArgs::rounds`]; 1: one pass).
    pub rounds: u32,
    /// Threads of `cpu`.
    pub threads: usize,
    /// `cpu`'s packet width cap (None: the widest the CPU runs).
    pub packets: Option<fbs_cpu::Packets>,
    /// Compare with the exact reference.
    pub check: bool,
    /// Skip a backend's larger N of a family once a frame takes longer (ms; 0: never).
    pub budget_ms: f64,
    /// Output folder.
    pub out: PathBuf,
    /// The command line, for the README.
    pub command: String,
}

impl ScalingOptions {
    /// The options of the flags.
    pub fn from_args(a: &ScalingArgs, command: String) -> Result<Self, BenchError> {
        a.validate()?;
        let mut all = scenes(&a.paper.0, &a.bumps.0, a.sphere);
        let builtins: Vec<String> = all.iter().map(|s| s.name.clone()).collect();
        let files = crate::scenefile::load_all(&a.scenes, &builtins, a.size.width, a.size.height)?;
        all.extend(file_scenes(files));
        Ok(ScalingOptions {
            size: (a.size.width, a.size.height),
            scenes: all,
            backends: a.backend_names(),
            frames: a.frames,
            rounds: a.rounds,
            threads: a.threads as usize,
            packets: a.packets,
            check: a.check,
            budget_ms: a.budget_ms,
            out: a
                .out
                .clone()
                .unwrap_or_else(|| default_out(&UtcTime::now())),
            command,
        })
    }
}

/// The default output folder: `results/scaling-<YYYY-MM-DD>/`.
pub fn default_out(now: &UtcTime) -> PathBuf {
    PathBuf::from("results").join(format!("scaling-{}", now.date()))
}

/// What a run found, beside its rows.
#[derive(Clone, Debug)]
pub struct ScalingRun {
    /// Every row, in the order measured.
    pub rows: Vec<ScalingRow>,
    /// The backends that ran, with their devices.
    pub ran: Vec<(String, String)>,
    /// The backends that did not start.
    pub skipped: Vec<Skipped>,
    /// Load averages when the run started and ended.
    pub load: (Option<String>, Option<String>),
    /// When it started.
    pub started: UtcTime,
    /// Wall time of the whole run, s.
    pub elapsed_s: f64,
}

/// Start the backends: those that take a thread count (`cpu`, the peer renderers) on
/// `threads` threads, `cpu` with packets at most `packets` wide, the others as the registry
/// opens them.
pub fn start(
    names: &[String],
    threads: usize,
    packets: Option<fbs_cpu::Packets>,
) -> (Vec<Running>, Vec<Skipped>) {
    backends::start_with(
        names,
        &backends::Options {
            threads: Some(threads),
            packets,
            ..backends::Options::default()
        },
    )
}

/// Render one frame into `b.frame`, timed from outside (ms).
fn render(b: &mut Running, scene: &FlatScene, view: &View) -> Result<f64, String> {
    let t0 = Instant::now();
    b.render(scene, view)?;
    Ok(t0.elapsed().as_secs_f64() * 1e3)
}

/// A measured scene on one backend (its last frame is the backend's `frame`).
struct Measured {
    samples: Samples,
    over_budget_warmup: bool,
}

/// The timed frames of a row: wall times of `render()` and the frames' own `frame_ms`.
#[derive(Default)]
struct Samples {
    wall: Vec<f64>,
    own: Vec<f64>,
}

impl Samples {
    /// Time `frames` more frames, one sequence through `RayCaster::render_frames` (the last
    /// frame stays in `b.frame`): each frame's wall time is the sequence's mean interval (its
    /// time from the start until the last frame was handed over, over its frames). Where a GPU
    /// backend keeps frames in flight, frames can come back in bursts, so single intervals
    /// would be near zero or several frames long; the mean is the time per frame of the
    /// sequence.
    fn take(
        &mut self,
        b: &mut Running,
        scene: &FlatScene,
        view: &View,
        frames: u32,
    ) -> Result<(), String> {
        let start = Instant::now();
        let mut n = 0usize;
        b.render_frames(scene, view, frames.max(1) as usize, &mut |f| {
            self.own.push(f.stats.frame_ms);
            n += 1;
        })?;
        let mean = start.elapsed().as_secs_f64() * 1e3 / n.max(1) as f64;
        self.wall.extend(std::iter::repeat_n(mean, n));
        Ok(())
    }

    /// Write the medians, the fastest frame and the count into the row.
    fn fill(&self, row: &mut ScalingRow) {
        row.ms = crate::stats::median(&self.wall);
        row.min_ms = self.wall.iter().copied().fold(f64::INFINITY, f64::min);
        row.frame_ms = crate::stats::median(&self.own);
        row.frames = self.wall.len() as u32;
    }
}

fn measure(
    b: &mut Running,
    scene: &FlatScene,
    view: &View,
    frames: u32,
    budget_ms: f64,
) -> Result<Measured, String> {
    let warm_ms = render(b, scene, view)?;
    if budget_ms > 0.0 && warm_ms > budget_ms {
        return Ok(Measured {
            samples: Samples {
                wall: vec![warm_ms],
                own: vec![b.frame.stats.frame_ms],
            },
            over_budget_warmup: true,
        });
    }
    let mut samples = Samples::default();
    samples.take(b, scene, view, frames)?;
    Ok(Measured {
        samples,
        over_budget_warmup: false,
    })
}

fn lower(s: &ScaleScene) -> Result<(Scene, FlatScene), BenchError> {
    if let Some(f) = &s.file {
        return Ok((f.scene.clone(), f.flat.clone()));
    }
    let scene = builtin::by_name(&s.name)
        .ok_or_else(|| BenchError::Usage(format!("`{}` is not a built-in scene", s.name)))?;
    let flat = FlatScene::lower(&scene)?;
    Ok((scene, flat))
}

/// Run: every scene on every backend that starts, the CSV rewritten after every row.
pub fn run(o: &ScalingOptions) -> Result<ScalingRun, BenchError> {
    std::fs::create_dir_all(&o.out).map_err(|e| BenchError::io(&o.out, e))?;
    let started = UtcTime::now();
    let load_before = meta::load_average();
    let clock = Instant::now();
    let (mut running, skipped) = start(&o.backends, o.threads, o.packets);
    for s in &skipped {
        eprintln!("fbs-bench: skipping backend `{}`: {}", s.name, s.reason);
    }
    if running.is_empty() {
        let why: Vec<String> = skipped
            .iter()
            .map(|s| format!("{} ({})", s.name, s.reason))
            .collect();
        return Err(BenchError::NoBackend(why.join("; ")));
    }
    for b in &running {
        eprintln!("fbs-bench: backend `{}` on {}", b.name, b.device);
    }
    let (w, h) = o.size;
    let pixels = (w as u64 * h as u64) as f64;
    let csv_path = o.out.join(CSV_NAME);
    let mut rows: Vec<ScalingRow> = Vec::new();
    // (backend, family) -> the note of the frame that went over the budget
    let mut over: Vec<(String, String, String)> = Vec::new();
    // per scene: the lowered scene and, per backend, the frames of a row later rounds extend
    let mut repeat: Vec<(FlatScene, View, Vec<Option<Samples>>)> = Vec::new();
    for (k, s) in o.scenes.iter().enumerate() {
        let (scene, flat) = lower(s)?;
        // a scene file's own camera and precision; the built-ins' are View::new's
        let view = crate::scenefile::view_of(&scene, w, h);
        let mut again: Vec<Option<Samples>> = Vec::new();
        let reference = if o.check {
            let t0 = Instant::now();
            let r =
                Reference::render(&flat, &view).map_err(|e| BenchError::Usage(e.to_string()))?;
            eprintln!(
                "fbs-bench: [{}/{}] {}: exact reference in {:.1} s",
                k + 1,
                o.scenes.len(),
                s.name,
                t0.elapsed().as_secs_f64()
            );
            Some(r)
        } else {
            None
        };
        for b in running.iter_mut() {
            let mut row = ScalingRow {
                family: s.family.clone(),
                n: s.n,
                scene: s.name.clone(),
                backend: b.name.clone(),
                device: b.device.clone(),
                width: w,
                height: h,
                ms: f64::NAN,
                min_ms: f64::NAN,
                frame_ms: f64::NAN,
                frames: 0,
                cells_per_pixel: None,
                terms_per_pixel: None,
                hit_pixels: None,
                errors: None,
                depth_off_pixels: None,
                note: String::new(),
            };
            let mut kept = None;
            if let Some((_, _, why)) = over
                .iter()
                .find(|(bn, f, _)| *bn == b.name && *f == s.family)
            {
                row.note = format!("skipped: {why}");
            } else {
                match measure(b, &flat, &view, o.frames, o.budget_ms) {
                    Ok(m) => {
                        let frame = &b.frame;
                        let st = &frame.stats;
                        m.samples.fill(&mut row);
                        if st.cell_tests > 0 || st.terms_evaluated > 0 {
                            row.cells_per_pixel = Some(st.cell_tests as f64 / pixels);
                            row.terms_per_pixel = Some(st.terms_evaluated as f64 / pixels);
                        }
                        row.hit_pixels = Some(frame.count_hits());
                        row.errors = reference.as_ref().map(|r| errors(r, frame));
                        row.depth_off_pixels =
                            reference.as_ref().map(|r| depth_off_pixels(r, frame));
                        if m.over_budget_warmup {
                            row.note = format!(
                                "warm-up frame only: {:.0} ms > --budget-ms {}",
                                row.ms, o.budget_ms
                            );
                        } else {
                            kept = Some(m.samples);
                        }
                        if o.budget_ms > 0.0 && row.ms > o.budget_ms {
                            over.push((
                                b.name.clone(),
                                s.family.clone(),
                                format!(
                                    "{} took {:.0} ms on {} (> --budget-ms {})",
                                    b.name, row.ms, s.name, o.budget_ms
                                ),
                            ));
                        }
                    }
                    Err(e) => row.note = format!("failed: {e}"),
                }
            }
            eprintln!(
                "fbs-bench: [{}/{}] {}",
                k + 1,
                o.scenes.len(),
                progress_line(&row)
            );
            rows.push(row);
            write(&csv_path, &rows)?;
            again.push(kept);
        }
        repeat.push((flat, view, again));
    }
    // the later rounds: every row that ran in full, in the same order
    let per_scene = running.len();
    for round in 2..=o.rounds {
        for (k, (flat, view, again)) in repeat.iter_mut().enumerate() {
            for (bi, slot) in again.iter_mut().enumerate() {
                let Some(samples) = slot else { continue };
                let row = &mut rows[k * per_scene + bi];
                match samples.take(&mut running[bi], flat, view, o.frames) {
                    Ok(_) => samples.fill(row),
                    Err(e) => {
                        row.note = format!("failed in round {round}: {e}");
                        *slot = None;
                    }
                }
                eprintln!(
                    "fbs-bench: round {round}/{} [{}/{}] {}",
                    o.rounds,
                    k + 1,
                    o.scenes.len(),
                    progress_line(row)
                );
                write(&csv_path, &rows)?;
            }
        }
    }
    Ok(ScalingRun {
        rows,
        ran: running
            .iter()
            .map(|b| (b.name.clone(), b.device.clone()))
            .collect(),
        skipped,
        load: (load_before, meta::load_average()),
        started,
        elapsed_s: clock.elapsed().as_secs_f64(),
    })
}

fn progress_line(r: &ScalingRow) -> String {
    let mut s = format!("{:<11} {:<7}", r.scene, r.backend);
    if r.ran() {
        s.push_str(&format!(" {:>10.2} ms", r.ms));
        if let (Some(c), Some(t)) = (r.cells_per_pixel, r.terms_per_pixel) {
            s.push_str(&format!("  cells/px {c:>8.2}  terms/px {t:>9.2}"));
        }
        if let Some(e) = &r.errors {
            s.push_str(&format!(
                "  missed {:>5}  false {:>5}  depth off {:>5}  max depth {:.1e}",
                e.missed,
                e.false_hits,
                r.depth_off_pixels.unwrap_or(0),
                e.max_depth_error
            ));
        }
    }
    if !r.note.is_empty() {
        s.push_str("  ");
        s.push_str(&r.note);
    }
    s
}

/// The row of a scene and backend that ran.
fn find<'a>(rows: &'a [ScalingRow], scene: &str, backend: &str) -> Option<&'a ScalingRow> {
    rows.iter()
        .find(|r| r.scene == scene && r.backend == backend && r.ran())
}

/// `ms` of a row over that of the same backend's N = 0 of its family (`None` for `sphere`,
/// or where N = 0 did not run).
pub fn ratio_to_zero(rows: &[ScalingRow], r: &ScalingRow) -> Option<f64> {
    if r.family == "sphere" || !r.ran() {
        return None;
    }
    let z = find(rows, &format!("{}-0", r.family), &r.backend)?;
    (z.ms > 0.0).then(|| r.ms / z.ms)
}

/// `ms` of a row over that of `cpu` on the same scene (`None` without a `cpu` row).
pub fn ratio_to_cpu(rows: &[ScalingRow], r: &ScalingRow) -> Option<f64> {
    if !r.ran() {
        return None;
    }
    let c = find(rows, &r.scene, cpu())?;
    (c.ms > 0.0).then(|| r.ms / c.ms)
}

fn opt(v: Option<f64>, f: impl Fn(f64) -> String) -> String {
    v.filter(|x| x.is_finite())
        .map(f)
        .unwrap_or_else(|| "–".into())
}

/// The distinct values of a column, in order of first appearance.
pub fn unique(it: impl Iterator<Item = String>) -> Vec<String> {
    let mut v: Vec<String> = Vec::new();
    for s in it {
        if !v.contains(&s) {
            v.push(s);
        }
    }
    v
}

/// The frame-time table: one row per scene, per backend its median ms, its ratio to N = 0 of
/// the family, and (but for `cpu`) its ratio to `cpu`.
pub fn time_table(rows: &[ScalingRow]) -> String {
    let backends = unique(rows.iter().map(|r| r.backend.clone()));
    let scenes = unique(rows.iter().map(|r| r.scene.clone()));
    let mut head = String::from("| scene |");
    let mut rule = String::from("|---|");
    for b in &backends {
        head.push_str(&format!(" {b} ms | {b} ÷ N=0 |"));
        rule.push_str("---:|---:|");
        if b != cpu() {
            head.push_str(&format!(" {b} ÷ cpu |"));
            rule.push_str("---:|");
        }
    }
    let mut s = format!("{head}\n{rule}\n");
    for sc in &scenes {
        s.push_str(&format!("| {sc} |"));
        for b in &backends {
            let r = rows.iter().find(|r| &r.scene == sc && &r.backend == b);
            match r {
                Some(r) if r.ran() => {
                    s.push_str(&format!(
                        " {} | {} |",
                        fmt_ms(r.ms),
                        opt(ratio_to_zero(rows, r), |v| format!("{v:.2}"))
                    ));
                    if b != cpu() {
                        s.push_str(&format!(
                            " {} |",
                            opt(ratio_to_cpu(rows, r), |v| format!("{v:.2}"))
                        ));
                    }
                }
                Some(r) => {
                    let short = if r.note.starts_with("skipped") {
                        "skipped"
                    } else {
                        "failed"
                    };
                    s.push_str(&format!(" {short} | – |"));
                    if b != cpu() {
                        s.push_str(" – |");
                    }
                }
                None => {
                    s.push_str(" – | – |");
                    if b != cpu() {
                        s.push_str(" – |");
                    }
                }
            }
        }
        s.push('\n');
    }
    s
}

fn fmt_ms(v: f64) -> String {
    if v >= 100.0 {
        format!("{v:.0}")
    } else if v >= 10.0 {
        format!("{v:.1}")
    } else {
        format!("{v:.2}")
    }
}

/// The full table: one line per row of the CSV.
pub fn detail_table(rows: &[ScalingRow]) -> String {
    let check = rows.iter().any(|r| r.errors.is_some());
    let mut s = String::from(
        "| scene | backend | ms | frames | ÷ N=0 | ÷ cpu | cells/px | terms/px | hit px |",
    );
    let mut rule = String::from("|---|---|---:|---:|---:|---:|---:|---:|---:|");
    if check {
        s.push_str(
            " missed | false hits | of which near-tangent | depth off > 1e-3 | max depth err | mean depth err |",
        );
        rule.push_str("---:|---:|---:|---:|---:|---:|");
    }
    s.push_str(" note |\n");
    rule.push_str("---|\n");
    s.push_str(&rule);
    for r in rows {
        s.push_str(&format!(
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} |",
            r.scene,
            r.backend,
            opt(Some(r.ms), fmt_ms),
            r.frames,
            opt(ratio_to_zero(rows, r), |v| format!("{v:.2}")),
            opt(ratio_to_cpu(rows, r), |v| format!("{v:.2}")),
            opt(r.cells_per_pixel, |v| format!("{v:.2}")),
            opt(r.terms_per_pixel, |v| format!("{v:.2}")),
            r.hit_pixels
                .map(|v| v.to_string())
                .unwrap_or_else(|| "–".into()),
        ));
        if check {
            match &r.errors {
                Some(e) => s.push_str(&format!(
                    " {} | {} | {} | {} | {:.1e} | {:.1e} |",
                    e.missed,
                    e.false_hits,
                    e.excused,
                    r.depth_off_pixels
                        .map(|v| v.to_string())
                        .unwrap_or_else(|| "–".into()),
                    e.max_depth_error,
                    e.mean_depth_error
                )),
                None => s.push_str(" – | – | – | – | – | – |"),
            }
        }
        s.push_str(&format!(" {} |\n", r.note.replace('|', "/")));
    }
    s
}

/// One performance target, evaluated on a run's rows.
#[derive(Clone, Debug, PartialEq)]
pub struct Target {
    /// What is asked, in words.
    pub what: String,
    /// What the run measured, in words.
    pub measured: String,
    /// Whether it is met (`None`: the run lacks the data).
    pub met: Option<bool>,
}

/// The targets that a run's rows can decide: cpu paper-1024 within 3x and
/// paper-16384 within 6x of paper-0, and cpu at least 5x faster than `fidget` on sphere, every
/// paper-N and every bumps-N up to 256, at equal or better accuracy against the exact
/// reference (only with `--check`): no more wrong pixels (missed, false hits and depth off by
/// more than [`DEPTH_OFF`]) and no larger mean depth error. The largest depth error is reported
/// but not judged: it is one pixel's (a silhouette's) and says little of a whole image. The
/// targets are set for 1024x1024 with 2 threads; the README says what this run used.
pub fn targets(rows: &[ScalingRow]) -> Vec<Target> {
    let mut out = Vec::new();
    for (n, limit) in [(1024usize, 3.0), (16384, 6.0)] {
        if let Some(r) = find(rows, &format!("paper-{n}"), cpu()) {
            let v = ratio_to_zero(rows, r);
            // The same ratio of the fastest frames, where the run recorded them.
            let fastest = find(rows, "paper-0", cpu())
                .map(|z| r.min_ms / z.min_ms)
                .filter(|v| v.is_finite());
            let mut measured = opt(v, |v| format!("{v:.2}x"));
            if let Some(f) = fastest {
                measured.push_str(&format!(" (fastest frames: {f:.2}x)"));
            }
            out.push(Target {
                what: format!("{} paper-{n} <= {limit}x paper-0 (medians)", cpu()),
                measured,
                met: v.map(|v| v <= limit),
            });
        }
    }
    let peers: Vec<&str> = backends::of_role(backends::Role::Peer)
        .map(|b| b.name)
        .collect();
    for r in rows.iter().filter(|r| peers.contains(&r.backend.as_str())) {
        let (peer, cpu) = (&r.backend, cpu());
        if !(r.family == "sphere" || r.family == "paper" || (r.family == "bumps" && r.n <= 256)) {
            continue;
        }
        let Some(c) = find(rows, &r.scene, cpu) else {
            continue;
        };
        if !r.ran() {
            out.push(Target {
                what: format!("{cpu} >= 5x faster than {peer} on {}", r.scene),
                measured: format!("{peer} did not run: {}", r.note),
                met: None,
            });
            continue;
        }
        let speed = r.ms / c.ms;
        let mut measured = format!(
            "{peer} {} ms / {cpu} {} ms = {speed:.2}x",
            fmt_ms(r.ms),
            fmt_ms(c.ms)
        );
        let mut met = speed >= 5.0;
        match (&c.errors, &r.errors) {
            (Some(ce), Some(fe)) => {
                let wrong = |e: &Errors, r: &ScalingRow| {
                    e.mask_errors() as u64 + r.depth_off_pixels.unwrap_or(0)
                };
                let (cw, fw) = (wrong(ce, c), wrong(fe, r));
                let acc = cw <= fw && ce.mean_depth_error <= fe.mean_depth_error;
                measured.push_str(&format!(
                    "; wrong pixels (missed + false + depth off > {DEPTH_OFF:e}) {cpu} {cw} vs {peer} {fw}, mean depth err {cpu} {:.1e} vs {peer} {:.1e}, max {cpu} {:.1e} vs {peer} {:.1e}",
                    ce.mean_depth_error,
                    fe.mean_depth_error,
                    ce.max_depth_error,
                    fe.max_depth_error
                ));
                met &= acc;
            }
            _ => measured.push_str("; accuracy not checked (run with --check)"),
        }
        out.push(Target {
            what: format!(
                "{cpu} >= 5x faster than {peer} on {}, equal or better accuracy",
                r.scene
            ),
            measured,
            met: Some(met),
        });
    }
    out
}

/// How many times faster than a peer renderer `cpu` is to be on a structure file (a
/// molecule given with `--scenes`, such as `1tii.pdb`).
pub const STRUCTURE_PEER_SPEEDUP: f64 = 100.0;

/// The names of the scenes read from structure files (`.pdb`, `.cif`, ...:
/// [`fbs_core::molecule::Format::of_path`]).
pub fn structure_names(scenes: &[ScaleScene]) -> Vec<String> {
    scenes
        .iter()
        .filter(|s| {
            s.file.as_ref().is_some_and(|f| {
                fbs_core::molecule::Format::of_path(&f.path.to_string_lossy()).is_some()
            })
        })
        .map(|s| s.name.clone())
        .collect()
}

/// The targets of the structures among the scenes (`structures`, [`structure_names`]):
/// `cpu` at least [`STRUCTURE_PEER_SPEEDUP`] times faster than each peer renderer on each
/// (speed alone; the rows hold the accuracy).
pub fn structure_targets(rows: &[ScalingRow], structures: &[String]) -> Vec<Target> {
    let peers: Vec<&str> = backends::of_role(backends::Role::Peer)
        .map(|b| b.name)
        .collect();
    let k = STRUCTURE_PEER_SPEEDUP;
    let mut out = Vec::new();
    for r in rows
        .iter()
        .filter(|r| peers.contains(&r.backend.as_str()) && structures.contains(&r.scene))
    {
        let (peer, cpu) = (&r.backend, cpu());
        let Some(c) = find(rows, &r.scene, cpu) else {
            continue;
        };
        let what = format!("{cpu} >= {k}x faster than {peer} on structure {}", r.scene);
        if !r.ran() {
            out.push(Target {
                what,
                measured: format!("{peer} did not run: {}", r.note),
                met: None,
            });
            continue;
        }
        let speed = r.ms / c.ms;
        out.push(Target {
            what,
            measured: format!(
                "{peer} {} ms / {cpu} {} ms = {speed:.1}x",
                fmt_ms(r.ms),
                fmt_ms(c.ms)
            ),
            met: Some(speed >= k),
        });
    }
    out
}

/// The targets as a markdown table.
pub fn targets_table(t: &[Target]) -> String {
    let mut s = String::from("| target | measured | met |\n|---|---|---|\n");
    for t in t {
        s.push_str(&format!(
            "| {} | {} | {} |\n",
            t.what,
            t.measured,
            match t.met {
                Some(true) => "yes",
                Some(false) => "**no**",
                None => "–",
            }
        ));
    }
    s
}

/// The targets a run's rows decide: [`targets`], then [`structure_targets`] of its structure
/// files.
fn all_targets(o: &ScalingOptions, rows: &[ScalingRow]) -> Vec<Target> {
    let mut t = targets(rows);
    t.extend(structure_targets(rows, &structure_names(&o.scenes)));
    t
}

/// Write `DIR/README.md`: command, revision, machine, load, date, settings, backends, tables,
/// charts.
pub fn write_readme(
    o: &ScalingOptions,
    run: &ScalingRun,
    charts: &[PathBuf],
) -> Result<(), BenchError> {
    let rev = meta::git_revision()
        .map(|r| r.to_string())
        .unwrap_or_else(|| "unknown (not a git checkout)".into());
    let load = |l: &Option<String>| l.clone().unwrap_or_else(|| "unknown".into());
    let mut s = format!(
        "# fbs-bench scaling\n\n\
- command: `{}`\n\
- git revision: {rev}\n\
- machine: {} ({}, {} logical CPUs)\n\
- load average (1, 5, 15 min): {} at the start, {} at the end\n\
- date (UTC): {}; the run took {:.0} s\n\
- image: {}x{}; `cpu` threads: {}; timed frames per point: {} (per round, the mean interval between the frames `render_frames()` hands over; the median over the rounds; after one warm-up frame){}; budget: {}; reference check: {}\n\n",
        o.command,
        meta::hostname(),
        fbs_cpu::cpu_model(),
        meta::threads(),
        load(&run.load.0),
        load(&run.load.1),
        run.started.iso(),
        run.elapsed_s,
        o.size.0,
        o.size.1,
        o.threads,
        o.frames * o.rounds,
        if o.rounds > 1 {
            format!(
                ", taken in {} rounds of {} over all the scenes (interleaved: every scene sees the same stretches of the machine's speed)",
                o.rounds, o.frames
            )
        } else {
            String::new()
        },
        if o.budget_ms > 0.0 {
            format!("{} ms (a backend skips its larger N of a family after a slower frame)", o.budget_ms)
        } else {
            "none".into()
        },
        if o.check { "yes (exact f64 reference of fbs-tests)" } else { "no" },
    );
    s.push_str("## Backends\n\n");
    for (n, d) in &run.ran {
        s.push_str(&format!("- `{n}`: {d}\n"));
    }
    for k in &run.skipped {
        s.push_str(&format!("- `{}`: did not run: {}\n", k.name, k.reason));
    }
    s.push_str(&format!(
        "\n## Frame time\n\nMedian ms; `÷ N=0`: over the same backend's paper-0 or bumps-0; `÷ cpu`: over `cpu` on the same scene (above 1: slower than cpu).\n\n{}",
        time_table(&run.rows)
    ));
    let t = all_targets(o, &run.rows);
    if !t.is_empty() {
        s.push_str(&format!(
            "\n## Targets (set for 1024x1024 with 2 threads)\n\n{}",
            targets_table(&t)
        ));
    }
    s.push_str(&format!(
        "\n## Every row\n\ncells/px and terms/px: `FrameStats::cell_tests` and `terms_evaluated` over the pixels of the image (– where the backend does not count them).{}\n\n{}",
        if o.check {
            " missed / false hits: pixels the reference hits and the frame misses / the other way round; depth errors over the pixels both hit."
        } else {
            ""
        },
        detail_table(&run.rows)
    ));
    s.push_str(&format!(
        "\n## Files\n\n- `{CSV_NAME}`: one row per scene and backend (columns: `{}`)\n",
        HEADER.join(",")
    ));
    for c in charts {
        if let Some(name) = c.file_name() {
            s.push_str(&format!("- `{}`\n", name.to_string_lossy()));
        }
    }
    s.push_str(
        "\nThe charts are drawn from the CSV alone: `fbs-bench plot-scaling DIR` redraws them.\n",
    );
    crate::write_atomic(&o.out.join("README.md"), s.as_bytes())
}

/// `fbs-bench scaling`: run, write the CSV, the charts (unless `--no-plot`) and the README;
/// print the table and the files.
pub fn cli(a: &ScalingArgs, command: String) -> Result<(), BenchError> {
    let o = ScalingOptions::from_args(a, command)?;
    let run = run(&o)?;
    let charts = if a.no_plot || !run.rows.iter().any(|r| r.ran()) {
        Vec::new()
    } else {
        crate::scaleplot::plot_dir(&o.out)?
    };
    write_readme(&o, &run, &charts)?;
    println!("{}", time_table(&run.rows));
    let t = all_targets(&o, &run.rows);
    if !t.is_empty() {
        println!("{}", targets_table(&t));
    }
    println!("wrote {}", o.out.join(CSV_NAME).display());
    println!("wrote {}", o.out.join("README.md").display());
    for f in charts {
        println!("wrote {}", f.display());
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scene_order() {
        let s = scenes(&[16, 0, 16], &[4], true);
        let names: Vec<&str> = s.iter().map(|s| s.name.as_str()).collect();
        assert_eq!(names, ["sphere", "paper-0", "paper-16", "bumps-4"]);
        for sc in &s {
            assert!(builtin::by_name(&sc.name).is_some());
        }
    }
}
