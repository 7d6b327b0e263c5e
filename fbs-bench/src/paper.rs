//! `fbs-bench paper`: render `paper-N` on each backend, record every timed frame.

use std::path::{Path, PathBuf};

use fbs_core::{builtin, FlatScene, Frame, View};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

use crate::args::PaperArgs;
use crate::backends::{self, Skipped};
use crate::csv::{AgreementRow, RawRow};
use crate::meta::{self, GitRevision, UtcTime};
use crate::stats::baseline;
use crate::BenchError;

/// A (backend, N) that failed to render.
#[derive(Clone, Debug, PartialEq)]
pub struct Failure {
    /// Registry name.
    pub backend: String,
    /// Number of perturbations.
    pub n: usize,
    /// The error.
    pub message: String,
}

/// Everything a run found, beside the files it wrote.
#[derive(Clone, Debug)]
pub struct Run {
    /// The output folder.
    pub dir: PathBuf,
    /// The command line.
    pub command_line: String,
    /// When it started.
    pub started: UtcTime,
    /// Wall time of the whole run, seconds.
    pub elapsed_s: f64,
    /// Git revision of the working tree, where there is one.
    pub git: Option<GitRevision>,
    /// CPU model.
    pub cpu_model: String,
    /// Logical CPUs.
    pub threads: usize,
    /// Load averages (1, 5, 15 min) when the measurement started and ended: other work on
    /// the machine makes times noisy.
    pub load: (Option<String>, Option<String>),
    /// Image size.
    pub width: u32,
    /// Image size.
    pub height: u32,
    /// Warm-up frames per (backend, N).
    pub warmup: u32,
    /// Timed frames per (backend, N).
    pub frames: u32,
    /// The backends that ran, with their devices.
    pub ran: Vec<(String, String)>,
    /// The backends that were asked for and did not run.
    pub skipped: Vec<Skipped>,
    /// The (backend, N) that failed.
    pub failures: Vec<Failure>,
    /// Every timed frame.
    pub rows: Vec<RawRow>,
    /// Image agreement with `cpu1` (empty without `cpu1`).
    pub agreement: Vec<AgreementRow>,
}

/// The default output folder: `results/<YYYY-MM-DD>-<hostname>/`.
pub fn default_out(now: &UtcTime) -> PathBuf {
    PathBuf::from("results").join(format!("{}-{}", now.date(), meta::hostname()))
}

fn progress(total: u64) -> ProgressBar {
    let pb = ProgressBar::with_draw_target(Some(total), ProgressDrawTarget::stderr());
    if let Ok(style) =
        ProgressStyle::with_template("{elapsed_precise} [{bar:40}] {pos}/{len} frames  {msg}")
    {
        pb.set_style(style.progress_chars("=> "));
    }
    pb
}

/// Measure: warm-up and timed frames of every N on every backend that starts. Prints
/// progress to stderr; writes nothing.
pub fn measure(args: &PaperArgs, dir: &Path, command_line: String) -> Result<Run, BenchError> {
    args.validate()?;
    let started = UtcTime::now();
    let load_before = meta::load_average();
    let clock = std::time::Instant::now();
    let counts = args.counts();
    let (mut running, skipped) = backends::start(&args.backend_names());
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
    let view = View::new(args.size.width, args.size.height);
    let per = (args.warmup + args.frames) as u64;
    let pb = progress(counts.len() as u64 * running.len() as u64 * per);
    let mut rows = Vec::new();
    let mut agreement = Vec::new();
    let mut failures = Vec::new();
    for &n in &counts {
        let scene = FlatScene::lower(&builtin::paper(n))?;
        let mut reference: Option<Frame> = None;
        let mut others: Vec<(String, Frame)> = Vec::new();
        for b in running.iter_mut() {
            pb.set_message(format!("{} paper-{n}", b.name));
            let mut timed = false;
            let mut failed = None;
            for i in 0..per {
                match b.render(&scene, &view) {
                    Ok(()) => {
                        let frame = &b.frame;
                        pb.inc(1);
                        if i < args.warmup as u64 {
                            continue;
                        }
                        let s = &frame.stats;
                        rows.push(RawRow {
                            backend: b.name.clone(),
                            device: b.device.clone(),
                            n,
                            width: frame.width,
                            height: frame.height,
                            frame: (i - args.warmup as u64) as u32,
                            wall_ms: s.frame_ms,
                            gpu_ms: s.gpu_ms,
                            hit_pixels: s.hit_pixels,
                            cell_tests: s.cell_tests,
                            image_hash: frame.image_hash(),
                        });
                        timed = true;
                    }
                    Err(message) => {
                        pb.inc(per - i);
                        failed = Some(message);
                        break;
                    }
                }
            }
            if let Some(message) = failed {
                pb.suspend(|| eprintln!("fbs-bench: `{}` failed on paper-{n}: {message}", b.name));
                failures.push(Failure {
                    backend: b.name.clone(),
                    n,
                    message,
                });
                continue;
            }
            if timed {
                let frame = b.frame.clone();
                if b.name == baseline() {
                    reference = Some(frame);
                } else {
                    others.push((b.name.clone(), frame));
                }
            }
        }
        if let Some(r) = &reference {
            for (name, frame) in &others {
                let a = crate::agree::compare(name, n, r, frame);
                if !a.ok {
                    pb.suspend(|| {
                        eprintln!(
                            "fbs-bench: `{name}` disagrees with cpu1 on paper-{n}: {} pixels ({:.3} %) differ",
                            a.pixels_differing,
                            100.0 * a.fraction
                        )
                    });
                }
                agreement.push(a);
            }
        }
    }
    pb.finish_and_clear();
    Ok(Run {
        dir: dir.to_path_buf(),
        command_line,
        started,
        elapsed_s: clock.elapsed().as_secs_f64(),
        git: meta::git_revision(),
        cpu_model: fbs_cpu::cpu_model(),
        threads: meta::threads(),
        load: (load_before, meta::load_average()),
        width: args.size.width,
        height: args.size.height,
        warmup: args.warmup,
        frames: args.frames,
        ran: running
            .iter()
            .map(|b| (b.name.clone(), b.device.clone()))
            .collect(),
        skipped,
        failures,
        rows,
        agreement,
    })
}

/// `fbs-bench paper`: measure, write `raw.csv`, `agreement.csv` (with `cpu1`), the charts
/// (unless `--no-plot`) and `README.md`. Returns the run and the chart outcome.
pub fn run(
    args: &PaperArgs,
    command_line: String,
) -> Result<(Run, Option<crate::plot::Plotted>), BenchError> {
    let now = UtcTime::now();
    let dir = args.out.clone().unwrap_or_else(|| default_out(&now));
    args.validate()?;
    std::fs::create_dir_all(&dir).map_err(|e| BenchError::io(&dir, e))?;
    let run = measure(args, &dir, command_line)?;
    crate::csv::write_raw(&dir.join("raw.csv"), &run.rows)?;
    let agreement_path = dir.join("agreement.csv");
    if run.ran.iter().any(|(n, _)| n == baseline()) {
        crate::csv::write_agreement(&agreement_path, &run.agreement)?;
    } else if agreement_path.exists() {
        // a stale file from an earlier run in the same folder would mark the wrong points
        std::fs::remove_file(&agreement_path).map_err(|e| BenchError::io(&agreement_path, e))?;
    }
    let plotted = if args.no_plot || run.rows.is_empty() {
        None
    } else {
        Some(crate::plot::plot(&dir)?)
    };
    crate::report::write_readme(&run, plotted.as_ref())?;
    Ok((run, plotted))
}
