//! The rows of `scaling.csv` ([`ScalingRow`], one scene on one backend) and their CSV form,
//! through the `csv` crate ([`crate::csv::to_text`], [`crate::csv::from_text`]): columns
//! [`HEADER`], found by name when read, of which only [`REQUIRED`] must be there (older or
//! hand-made files); numbers in their shortest exact form, in exponent notation below 1e-3,
//! empty where unknown.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::accuracy::Errors;
use crate::csv::{num, Layout};
use crate::BenchError;

/// The columns of `scaling.csv`, in order.
pub const HEADER: &[&str] = &[
    "family",
    "n",
    "scene",
    "backend",
    "device",
    "width",
    "height",
    "ms",
    "min_ms",
    "frame_ms",
    "frames",
    "cells_per_pixel",
    "terms_per_pixel",
    "hit_pixels",
    "reference_hits",
    "missed",
    "false_hits",
    "max_depth_error",
    "mean_depth_error",
    "mean_normal_error",
    "max_normal_error",
    "excused_tangent",
    "depth_off_pixels",
    "note",
];

/// The columns [`parse`] needs; the others may be missing (older or hand-made files).
pub const REQUIRED: &[&str] = &["family", "n", "scene", "backend", "ms"];

/// One row of `scaling.csv`: one scene on one backend.
#[derive(Clone, Debug, PartialEq)]
pub struct ScalingRow {
    /// `paper`, `bumps` or `sphere`.
    pub family: String,
    /// Number of perturbations.
    pub n: usize,
    /// Scene name.
    pub scene: String,
    /// Registry name of the backend.
    pub backend: String,
    /// `RayCaster::device()`.
    pub device: String,
    /// Image width.
    pub width: u32,
    /// Image height.
    pub height: u32,
    /// Median wall time of `render()` over the timed frames, ms (NaN: not run).
    pub ms: f64,
    /// The fastest of those frames, ms (NaN: not run, or not recorded by an older run): on a
    /// shared machine the least disturbed frame, a steadier reading than the median.
    pub min_ms: f64,
    /// Median of the backend's own `FrameStats::frame_ms` (without scene upload), ms.
    pub frame_ms: f64,
    /// Frames timed (1 when the warm-up frame was over the budget).
    pub frames: u32,
    /// `FrameStats::cell_tests` per pixel of the image (`None`: the backend does not count).
    pub cells_per_pixel: Option<f64>,
    /// `FrameStats::terms_evaluated` per pixel of the image (`None`: not counted).
    pub terms_per_pixel: Option<f64>,
    /// Pixels hit (`None`: not run).
    pub hit_pixels: Option<u64>,
    /// Errors against the exact reference (`None` without `--check` or when not run).
    pub errors: Option<Errors>,
    /// With the errors: the pixels both hit whose depth is off by more than [`DEPTH_OFF`](crate::scaling::DEPTH_OFF).
    pub depth_off_pixels: Option<u64>,
    /// Empty, or what went wrong or was skipped.
    pub note: String,
}

impl ScalingRow {
    /// Whether the row has a frame time.
    pub fn ran(&self) -> bool {
        self.ms.is_finite()
    }
}

/// A row as the CSV has it: every column by name, empty (`None`) where unknown.
#[derive(Debug, Default, Serialize, Deserialize)]
#[serde(default)]
struct Record {
    family: String,
    n: Option<u64>,
    scene: String,
    backend: String,
    #[serde(serialize_with = "num::one_line")]
    device: String,
    width: Option<u64>,
    height: Option<u64>,
    #[serde(serialize_with = "num::compact_opt")]
    ms: Option<f64>,
    #[serde(serialize_with = "num::compact_opt")]
    min_ms: Option<f64>,
    #[serde(serialize_with = "num::compact_opt")]
    frame_ms: Option<f64>,
    frames: Option<u64>,
    #[serde(serialize_with = "num::compact_opt")]
    cells_per_pixel: Option<f64>,
    #[serde(serialize_with = "num::compact_opt")]
    terms_per_pixel: Option<f64>,
    hit_pixels: Option<u64>,
    reference_hits: Option<u64>,
    missed: Option<u64>,
    false_hits: Option<u64>,
    #[serde(serialize_with = "num::compact_opt")]
    max_depth_error: Option<f64>,
    #[serde(serialize_with = "num::compact_opt")]
    mean_depth_error: Option<f64>,
    #[serde(serialize_with = "num::compact_opt")]
    mean_normal_error: Option<f64>,
    #[serde(serialize_with = "num::compact_opt")]
    max_normal_error: Option<f64>,
    excused_tangent: Option<u64>,
    depth_off_pixels: Option<u64>,
    #[serde(serialize_with = "num::one_line")]
    note: String,
}

impl From<&ScalingRow> for Record {
    fn from(r: &ScalingRow) -> Record {
        let e = r.errors.as_ref();
        Record {
            family: r.family.clone(),
            n: Some(r.n as u64),
            scene: r.scene.clone(),
            backend: r.backend.clone(),
            device: r.device.clone(),
            width: Some(r.width.into()),
            height: Some(r.height.into()),
            ms: Some(r.ms),
            min_ms: Some(r.min_ms),
            frame_ms: Some(r.frame_ms),
            frames: Some(r.frames.into()),
            cells_per_pixel: r.cells_per_pixel,
            terms_per_pixel: r.terms_per_pixel,
            hit_pixels: r.hit_pixels,
            reference_hits: e.map(|e| e.reference_hits as u64),
            missed: e.map(|e| e.missed as u64),
            false_hits: e.map(|e| e.false_hits as u64),
            max_depth_error: e.map(|e| e.max_depth_error),
            mean_depth_error: e.map(|e| e.mean_depth_error),
            mean_normal_error: e.map(|e| e.mean_normal_error),
            max_normal_error: e.map(|e| e.max_normal_error),
            excused_tangent: e.map(|e| e.excused as u64),
            depth_off_pixels: r.depth_off_pixels,
            note: r.note.clone(),
        }
    }
}

impl Record {
    /// The row, or what is wrong with the record.
    fn row(self) -> Result<ScalingRow, String> {
        // a number column holds a number or nothing: `NaN` is not a value of its own
        for (name, v) in [
            ("ms", self.ms),
            ("min_ms", self.min_ms),
            ("frame_ms", self.frame_ms),
            ("cells_per_pixel", self.cells_per_pixel),
            ("terms_per_pixel", self.terms_per_pixel),
            ("max_depth_error", self.max_depth_error),
            ("mean_depth_error", self.mean_depth_error),
            ("mean_normal_error", self.mean_normal_error),
            ("max_normal_error", self.max_normal_error),
        ] {
            if v.is_some_and(f64::is_nan) {
                return Err(format!("column `{name}`: `NaN` is not a number"));
            }
        }
        let n = self.n.ok_or("column `n` is empty")? as usize;
        let ms = self.ms.unwrap_or(f64::NAN);
        if ms < 0.0 {
            return Err(format!("column `ms`: `{ms}` is negative"));
        }
        let width = self.width.unwrap_or(0) as u32;
        let height = self.height.unwrap_or(0) as u32;
        let errors = self.missed.map(|missed| Errors {
            pixels: width as usize * height as usize,
            reference_hits: self.reference_hits.unwrap_or(0) as usize,
            mean_depth_error: self.mean_depth_error.unwrap_or(f64::NAN),
            max_depth_error: self.max_depth_error.unwrap_or(f64::NAN),
            missed: missed as usize,
            false_hits: self.false_hits.unwrap_or(0) as usize,
            mean_normal_error: self.mean_normal_error.unwrap_or(f64::NAN),
            max_normal_error: self.max_normal_error.unwrap_or(f64::NAN),
            excused: self.excused_tangent.unwrap_or(0) as usize,
        });
        Ok(ScalingRow {
            family: self.family,
            n,
            scene: self.scene,
            backend: self.backend,
            device: self.device,
            width,
            height,
            ms,
            min_ms: self.min_ms.unwrap_or(f64::NAN),
            frame_ms: self.frame_ms.unwrap_or(f64::NAN),
            frames: self.frames.unwrap_or(0) as u32,
            cells_per_pixel: self.cells_per_pixel,
            terms_per_pixel: self.terms_per_pixel,
            hit_pixels: self.hit_pixels,
            errors,
            depth_off_pixels: self.depth_off_pixels,
            note: self.note,
        })
    }
}

const LAYOUT: Layout = Layout {
    written: HEADER,
    required: REQUIRED,
    exact: false,
    flexible: false,
};

/// The text of `scaling.csv`.
pub fn format(rows: &[ScalingRow]) -> Result<String, BenchError> {
    let records: Vec<Record> = rows.iter().map(Record::from).collect();
    crate::csv::to_text(Path::new("scaling.csv"), HEADER, &records)
}

/// Parse the text of `scaling.csv` (`path` only names it in errors). Columns are found by
/// name: [`REQUIRED`] must be there, the others may be missing or empty.
pub fn parse(path: &Path, text: &str) -> Result<Vec<ScalingRow>, BenchError> {
    crate::csv::from_text::<Record>(path, text, &LAYOUT)?
        .into_iter()
        .map(|(line, r)| {
            r.row().map_err(|msg| BenchError::Csv {
                path: path.to_path_buf(),
                line,
                msg,
            })
        })
        .collect()
}

/// Write `scaling.csv` (atomically).
pub fn write(path: &Path, rows: &[ScalingRow]) -> Result<(), BenchError> {
    crate::write_atomic(path, format(rows)?.as_bytes())
}

/// Read `scaling.csv`.
pub fn read(path: &Path) -> Result<Vec<ScalingRow>, BenchError> {
    parse(path, &crate::csv::read_text(path)?)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn header_is_the_record_fields() {
        let mut w = ::csv::Writer::from_writer(Vec::new());
        w.serialize(Record::default()).unwrap();
        let text = String::from_utf8(w.into_inner().unwrap()).unwrap();
        assert_eq!(text.lines().next().unwrap(), HEADER.join(","));
    }
}
