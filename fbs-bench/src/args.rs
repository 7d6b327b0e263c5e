//! The command line: `fbs-bench paper [flags]`, `fbs-bench plot DIR`, `fbs-bench backends`.

use std::path::PathBuf;

use clap::{Args, Parser, Subcommand};

use crate::BenchError;

/// The perturbation counts of the paper's charts (the default of `--counts`).
pub const DEFAULT_COUNTS: &[usize] = &[0, 1, 2, 4, 8, 16, 32, 64, 128, 256, 512, 1024];

/// The largest image `--size` accepts, in pixels (16384 × 16384).
pub const MAX_PIXELS: u64 = 1 << 28;

/// `fbs-bench`: the command line.
#[derive(Parser, Debug, Clone)]
#[command(
    name = "fbs-bench",
    version,
    about = "Regenerate the paper's FPS, frame-time and speedup charts (figures 2-4) on this machine",
    long_about = "Regenerate the paper's FPS, frame-time and speedup charts (figures 2-4) on this machine.\n\n\
`paper` renders the built-in scenes paper-N on every backend that runs here, writes raw.csv (one row per \
timed frame), agreement.csv (each backend's image against cpu1's), README.md (machine, revision, summary \
table) and then the charts. `plot DIR` redraws the charts from DIR/raw.csv and DIR/agreement.csv alone."
)]
pub struct Cli {
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
}

/// The subcommands.
#[derive(Subcommand, Debug, Clone)]
pub enum Command {
    /// Measure paper-N on each backend, write raw.csv, agreement.csv, README.md and the charts.
    Paper(PaperArgs),
    /// Draw fps, frame_time and speedup charts (SVG and PNG) from DIR/raw.csv.
    Plot(PlotArgs),
    /// List the backends this binary knows, and whether each can start here.
    Backends,
    /// Speed against accuracy of the CPU methods on a few scenes: accuracy.csv, README.md, charts.
    Accuracy(AccuracyArgs),
    /// Scenes where methods are known to fail: stability.csv, README.md, chart, worst images.
    Stability(StabilityArgs),
    /// Draw the accuracy and stability charts from DIR/accuracy.csv and/or DIR/stability.csv.
    PlotAccuracy(PlotArgs),
    /// Frame time, cells and terms per pixel against N for paper-N and bumps-N, per backend:
    /// scaling.csv, README.md, charts.
    Scaling(ScalingArgs),
    /// Draw the scaling charts from DIR/scaling.csv alone.
    PlotScaling(PlotArgs),
}

/// The `paper-N` counts of `fbs-bench scaling` (the default of `--paper`).
pub const SCALING_PAPER: &str = "0,16,64,256,1024,4096,16384";

/// The `bumps-N` counts of `fbs-bench scaling` (the default of `--bumps`).
pub const SCALING_BUMPS: &str = "0,16,64,256,1024";

/// A list of perturbation counts, sorted and without duplicates (`none` or empty: no count).
#[derive(Clone, Debug, PartialEq, Eq, Default)]
pub struct Counts(pub Vec<usize>);

/// Parse a comma-separated list of counts (each 0..=[`fbs_core::builtin::MAX_N`]); `none` or
/// the empty string is the empty list.
pub fn parse_counts(s: &str) -> Result<Counts, String> {
    let t = s.trim();
    if t.is_empty() || t == "none" {
        return Ok(Counts::default());
    }
    let mut v = t
        .split(',')
        .map(parse_count)
        .collect::<Result<Vec<usize>, String>>()?;
    v.sort_unstable();
    v.dedup();
    Ok(Counts(v))
}

/// Flags of `fbs-bench scaling`.
#[derive(Args, Debug, Clone)]
pub struct ScalingArgs {
    /// Image size WxH.
    #[arg(long, value_parser = parse_size, default_value = "1024x1024")]
    pub size: Size,
    /// The N of paper-N (comma-separated, each 0..=100000; `none` for no paper-N scenes).
    #[arg(long, value_parser = parse_counts, default_value = SCALING_PAPER)]
    pub paper: Counts,
    /// The N of bumps-N (comma-separated, each 0..=100000; `none` for no bumps-N scenes).
    #[arg(long, value_parser = parse_counts, default_value = SCALING_BUMPS)]
    pub bumps: Counts,
    /// Also render the built-in `sphere`.
    #[arg(long)]
    pub sphere: bool,
    /// Scene files (comma-separated .toml or structure .pdb/.cif paths), rendered after the built-ins, each one
    /// scene named by its file stem, with its own camera (orthographic or perspective) and
    /// epsilon at --size; the peer renderers (fidget, with --features peers) render the same
    /// files. `--paper none --bumps none --scenes my.toml` renders only the file.
    #[arg(long, value_delimiter = ',', value_name = "FILES")]
    pub scenes: Vec<String>,
    /// Backends (comma-separated; see `fbs-bench backends`). Default: every registered backend
    /// but cpu1 (cpu, the GPU backends, peers); those not built or unable to start here are
    /// skipped with a message and listed in the README.
    #[arg(long, value_delimiter = ',', value_parser = parse_backend)]
    pub backends: Option<Vec<String>>,
    /// Timed frames per backend and scene (median) in each round, after one warm-up frame.
    #[arg(long, default_value_t = 5, value_parser = clap::value_parser!(u32).range(1..=100_000))]
    pub frames: u32,
    /// Take the timed frames in this many rounds over all the scenes: round 1 renders every
    /// scene (warm-up and `--frames` frames per backend) as a run of one round does, each
    /// later round `--frames` more frames of every row that ran; a row's median is over all
    /// of them. On a machine whose speed drifts, every scene then sees the same stretches, so
    /// the ratios between scenes measured in one run are steadier.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..=1000))]
    pub rounds: u32,
    /// Threads of the CPU backend `cpu` and of the peer renderers (`fidget`).
    #[arg(long, default_value_t = 2, value_parser = clap::value_parser!(u32).range(1..=1024))]
    pub threads: u32,
    /// `cpu`'s ray packets and column enclosures at most this wide, as `fbs render --packets`:
    /// `avx512`, `avx2` (what a CPU with AVX2 alone runs), `off`; a width the CPU lacks falls
    /// back to the widest it has [default: the widest the CPU runs].
    #[arg(long, value_parser = parse_packets)]
    pub packets: Option<fbs_cpu::Packets>,
    /// Compare every frame with the exact reference (missed, false hits, depth errors).
    #[arg(long)]
    pub check: bool,
    /// Once a backend's frame takes longer than this many ms on a family, skip its larger N of
    /// that family (noted in the CSV); a warm-up frame over it is the only frame timed
    /// (0: never skip).
    #[arg(long, default_value_t = 5000.0, value_parser = parse_budget)]
    pub budget_ms: f64,
    /// Output folder [default: results/scaling-<YYYY-MM-DD>/].
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Do not draw the charts (run `fbs-bench plot-scaling DIR` later).
    #[arg(long)]
    pub no_plot: bool,
}

/// Parse a packet width: `off`, `avx2`, `avx512`.
pub fn parse_packets(s: &str) -> Result<fbs_cpu::Packets, String> {
    match s {
        "off" => Ok(fbs_cpu::Packets::Off),
        "avx2" => Ok(fbs_cpu::Packets::Avx2),
        "avx512" => Ok(fbs_cpu::Packets::Avx512),
        other => Err(format!(
            "unknown packet width `{other}`; valid: off, avx2, avx512"
        )),
    }
}

/// Parse a time budget in ms (finite, >= 0).
pub fn parse_budget(s: &str) -> Result<f64, String> {
    s.trim()
        .parse::<f64>()
        .ok()
        .filter(|v| v.is_finite() && *v >= 0.0)
        .ok_or_else(|| {
            format!("`{s}` is not a budget: expected a number of ms >= 0 (0: no budget)")
        })
}

impl ScalingArgs {
    /// The backend names in the order given, without duplicates; by default every registered
    /// backend but `cpu1`, in registry order.
    pub fn backend_names(&self) -> Vec<String> {
        let mut out: Vec<String> = Vec::new();
        match &self.backends {
            Some(list) => {
                for b in list {
                    if !out.contains(b) {
                        out.push(b.clone());
                    }
                }
            }
            None => out.extend(
                crate::backends::ALL
                    .iter()
                    .filter(|b| b.role != crate::backends::Role::Baseline)
                    .map(|b| b.name.to_string()),
            ),
        }
        out
    }

    /// Checks clap cannot express.
    pub fn validate(&self) -> Result<(), BenchError> {
        if self.paper.0.is_empty()
            && self.bumps.0.is_empty()
            && !self.sphere
            && self.scenes.is_empty()
        {
            return Err(BenchError::Usage(
                "nothing to render: --paper and --bumps are both `none`, and neither --sphere nor --scenes is given"
                    .into(),
            ));
        }
        if let Some(s) = self.scenes.iter().find(|s| !crate::scenefile::is_file(s)) {
            return Err(BenchError::Usage(format!(
                "--scenes `{s}`: not a scene file (expected a path to a .toml file; the built-ins are --paper, --bumps and --sphere)"
            )));
        }
        if matches!(&self.backends, Some(b) if b.is_empty()) {
            return Err(BenchError::Usage(
                "--backends needs at least one backend".into(),
            ));
        }
        Ok(())
    }
}

/// Flags of `fbs-bench accuracy`.
#[derive(Args, Debug, Clone)]
pub struct AccuracyArgs {
    /// Image size WxH.
    #[arg(long, value_parser = parse_size, default_value = "256x256")]
    pub size: Size,
    /// Output folder [default: results/accuracy-<YYYY-MM-DD>/].
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Scenes (comma-separated): sphere, paper-N, bumps-N, csg-drill, or scene files (.toml;
    /// each one scene named by its file stem, rendered with its own camera at --size); the
    /// peer renderers (fidget, with --features peers) render the same scenes.
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "sphere,paper-64,bumps-64,csg-drill"
    )]
    pub scenes: Vec<String>,
    /// Timed frames per point (median), after one warm-up.
    #[arg(long, default_value_t = 3, value_parser = clap::value_parser!(u32).range(1..=1000))]
    pub frames: u32,
    /// CPU threads.
    #[arg(long, default_value_t = 2, value_parser = clap::value_parser!(u32).range(1..=1024))]
    pub threads: u32,
    /// Skip a method's remaining (costlier) settings on a scene once a frame takes longer than
    /// this many ms (0: never skip).
    #[arg(long, default_value_t = 5000.0)]
    pub budget_ms: f64,
    /// Do not draw the charts.
    #[arg(long)]
    pub no_plot: bool,
}

/// Flags of `fbs-bench stability`.
#[derive(Args, Debug, Clone)]
pub struct StabilityArgs {
    /// Image size WxH.
    #[arg(long, value_parser = parse_size, default_value = "256x256")]
    pub size: Size,
    /// Output folder [default: results/stability-<YYYY-MM-DD>/].
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Timed frames per point (median), after one warm-up.
    #[arg(long, default_value_t = 3, value_parser = clap::value_parser!(u32).range(1..=1000))]
    pub frames: u32,
    /// CPU threads.
    #[arg(long, default_value_t = 2, value_parser = clap::value_parser!(u32).range(1..=1024))]
    pub threads: u32,
    /// GPU backends to add where they start (comma-separated; empty for none).
    #[arg(long, value_delimiter = ',', default_value = "wgpu,vulkan")]
    pub gpu: Vec<String>,
    /// Only these scenes (comma-separated; default all).
    #[arg(long, value_delimiter = ',')]
    pub scenes: Vec<String>,
    /// Do not draw the chart.
    #[arg(long)]
    pub no_plot: bool,
}

/// Flags of `fbs-bench paper`.
#[derive(Args, Debug, Clone)]
pub struct PaperArgs {
    /// Numbers of perturbations N (comma-separated, each 0..=100000).
    #[arg(long, value_delimiter = ',', value_parser = parse_count,
          default_value = "0,1,2,4,8,16,32,64,128,256,512,1024")]
    pub counts: Vec<usize>,
    /// Image size WxH (the paper does not give its own).
    #[arg(long, value_parser = parse_size, default_value = "1024x768")]
    pub size: Size,
    /// Timed frames per backend and N (>= 1).
    #[arg(long, default_value_t = 10, value_parser = clap::value_parser!(u32).range(1..=100_000))]
    pub frames: u32,
    /// Untimed frames before the timed ones, per backend and N.
    #[arg(long, default_value_t = 2, value_parser = clap::value_parser!(u32).range(0..=100_000))]
    pub warmup: u32,
    /// Backends to measure (comma-separated; see `fbs-bench backends`). Default: all of them;
    /// those not built into this binary or unable to start here are skipped with a message.
    #[arg(long, value_delimiter = ',', value_parser = parse_backend)]
    pub backends: Option<Vec<String>>,
    /// Output folder [default: results/<YYYY-MM-DD>-<hostname>/].
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Do not draw the charts at the end (run `fbs-bench plot DIR` later).
    #[arg(long)]
    pub no_plot: bool,
}

/// Flags of `fbs-bench plot`.
#[derive(Args, Debug, Clone)]
pub struct PlotArgs {
    /// A folder written by `fbs-bench paper` (raw.csv, maybe agreement.csv), `accuracy` or
    /// `stability`, or `scaling` (scaling.csv), by subcommand.
    pub dir: PathBuf,
}

/// An image size.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Size {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
}

impl std::fmt::Display for Size {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}x{}", self.width, self.height)
    }
}

/// Parse `WxH` (both >= 1, at most [`MAX_PIXELS`] pixels).
pub fn parse_size(s: &str) -> Result<Size, String> {
    let bad = || format!("`{s}` is not a size: expected WxH with positive integers, e.g. 1024x768");
    let (w, h) = s.split_once(['x', 'X']).ok_or_else(bad)?;
    let width: u32 = w.trim().parse().map_err(|_| bad())?;
    let height: u32 = h.trim().parse().map_err(|_| bad())?;
    if width == 0 || height == 0 {
        return Err(bad());
    }
    if width as u64 * height as u64 > MAX_PIXELS {
        return Err(format!(
            "{s} has more than {MAX_PIXELS} pixels (16384x16384)"
        ));
    }
    Ok(Size { width, height })
}

/// Parse one perturbation count (0..=[`fbs_core::builtin::MAX_N`]).
pub fn parse_count(s: &str) -> Result<usize, String> {
    let max = fbs_core::builtin::MAX_N;
    s.trim()
        .parse::<usize>()
        .ok()
        .filter(|n| *n <= max)
        .ok_or_else(|| {
            format!("`{s}` is not a perturbation count: expected an integer from 0 to {max}")
        })
}

/// Parse one backend name (one of the registry's, [`crate::backends::names`]).
pub fn parse_backend(s: &str) -> Result<String, String> {
    let s = s.trim();
    if crate::backends::get(s).is_some() {
        Ok(s.to_string())
    } else {
        Err(format!(
            "unknown backend `{s}`: expected one of {}",
            crate::backends::names().join(", ")
        ))
    }
}

impl PaperArgs {
    /// The counts, sorted, without duplicates.
    pub fn counts(&self) -> Vec<usize> {
        let mut c = self.counts.clone();
        c.sort_unstable();
        c.dedup();
        c
    }

    /// The backend names in the order given (or the registry's), without duplicates.
    pub fn backend_names(&self) -> Vec<String> {
        let mut out: Vec<String> = Vec::new();
        match &self.backends {
            Some(list) => {
                for b in list {
                    if !out.contains(b) {
                        out.push(b.clone());
                    }
                }
            }
            None => out.extend(crate::backends::names().iter().map(|s| s.to_string())),
        }
        out
    }

    /// Checks clap cannot express.
    pub fn validate(&self) -> Result<(), BenchError> {
        if self.counts.is_empty() {
            return Err(BenchError::Usage(
                "--counts needs at least one count".into(),
            ));
        }
        if matches!(&self.backends, Some(b) if b.is_empty()) {
            return Err(BenchError::Usage(
                "--backends needs at least one backend".into(),
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes() {
        assert_eq!(
            parse_size("16x12"),
            Ok(Size {
                width: 16,
                height: 12
            })
        );
        assert!(parse_size("0x12").is_err());
        assert!(parse_size("16").is_err());
        assert!(parse_size("16x-1").is_err());
        assert!(parse_size("100000x100000").is_err());
    }

    #[test]
    fn counts() {
        assert_eq!(parse_count("1024"), Ok(1024));
        assert!(parse_count("100001").is_err());
        assert!(parse_count("-1").is_err());
        assert_eq!(parse_counts("64,0,64"), Ok(Counts(vec![0, 64])));
        assert_eq!(parse_counts("none"), Ok(Counts(vec![])));
        assert!(parse_counts("0,x").is_err());
        assert!(parse_budget("-1").is_err());
        assert_eq!(parse_budget("0"), Ok(0.0));
    }
}
