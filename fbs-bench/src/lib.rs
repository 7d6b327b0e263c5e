//! # fbs-bench: the paper's FPS, frame-time and speedup charts, regenerated here
//!
//! Figures 2–4 of Vyatkin et al. chart, against the number of perturbation functions, the
//! frames per second, the average frame time and the speedup of the GPU over a CPU (an Intel
//! E8400). `fbs-bench paper` measures the same on whatever machine runs it, for every backend
//! that can run there, on the built-in `paper-N` scenes ([`fbs_core::builtin::paper`]); the
//! single-threaded CPU backend `cpu1` is the baseline, like the paper's E8400.
//!
//! The data comes first: `paper` writes one row per timed frame to `raw.csv`
//! ([`csv::RawRow`]), compares every backend's image with `cpu1`'s in `agreement.csv`
//! ([`agree`]), and a `README.md` with the machine, the revision and the summary table
//! ([`report`]). The charts are drawn from those files only ([`plot`]), so `fbs-bench plot DIR`
//! redraws them anywhere, later.
//!
//! Modules: [`args`] (the command line), [`backends`] (backends started through the registry
//! of fbs-cli, [`fbs_cli::backends`]), [`paper`] (the measurement loop), [`stats`] (medians and percentiles), [`meta`]
//! (revision, host, date).
//!
//! `fbs-bench scaling` ([`scaling`], charts in [`scaleplot`]) measures how the frame time, the
//! cells tested and the terms evaluated per pixel grow with N on `paper-N` and `bumps-N`, per
//! backend (peer renderers included where built), optionally with the errors against the exact
//! reference; it writes `scaling.csv` (per scene and backend the median and the fastest of the
//! timed frames, `ms` and `min_ms`), a `README.md` and charts that `fbs-bench plot-scaling DIR`
//! redraws from the CSV alone.
#![warn(missing_docs)]

pub mod accplot;
pub mod accuracy;
pub mod agree;
pub mod args;
pub mod backends;
pub mod csv;
pub mod meta;
pub mod paper;
pub mod plot;
pub mod report;
pub mod scaleplot;
pub mod scalerows;
pub mod scaling;
pub mod scenefile;
pub mod stability;
pub mod stats;

use std::path::PathBuf;

/// Everything that can go wrong in fbs-bench.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum BenchError {
    /// Bad usage: flags, values (exit 2).
    #[error("{0}")]
    Usage(String),
    /// A file could not be read or written (exit 1).
    #[error("{path}: {source}")]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// What the OS said.
        source: std::io::Error,
    },
    /// A CSV file is malformed (exit 2: bad input).
    #[error("{path}:{line}: {msg}")]
    Csv {
        /// The file.
        path: PathBuf,
        /// 1-based line number.
        line: usize,
        /// What is wrong, and what would be valid.
        msg: String,
    },
    /// A chart could not be drawn (exit 1).
    #[error("cannot draw {path}: {msg}")]
    Plot {
        /// The chart file.
        path: PathBuf,
        /// What plotters said.
        msg: String,
    },
    /// None of the requested backends could run here (exit 1).
    #[error("no requested backend can run here: {0}")]
    NoBackend(String),
    /// A built-in scene could not be lowered (a bug; exit 1).
    #[error(transparent)]
    Lower(#[from] fbs_core::LowerError),
}

impl BenchError {
    /// The process exit code this error maps to (as `fbs`'s, docs/CLI.md: 2 for bad usage or
    /// bad input, 1 for other failures).
    pub fn exit_code(&self) -> u8 {
        match self {
            BenchError::Usage(_) | BenchError::Csv { .. } => 2,
            _ => 1,
        }
    }

    /// An I/O error on a path.
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        BenchError::Io {
            path: path.into(),
            source,
        }
    }
}

/// Write a file beside its destination, then rename it into place, so that no half-written
/// file is ever left under the final name.
pub fn write_atomic(path: &std::path::Path, bytes: &[u8]) -> Result<(), BenchError> {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "out".into());
    let tmp = path.with_file_name(format!(".{name}.tmp-{}", std::process::id()));
    std::fs::write(&tmp, bytes).map_err(|e| BenchError::io(&tmp, e))?;
    std::fs::rename(&tmp, path).map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        BenchError::io(path, e)
    })
}
