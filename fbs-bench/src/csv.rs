//! fbs-bench's CSV files, read and written with the `csv` crate and serde: `raw.csv` (one row
//! per timed frame, [`RawRow`]) and `agreement.csv` (each backend's image against `cpu1`'s,
//! [`AgreementRow`]) here; `scaling.csv` and the error CSVs of `accuracy` and `stability` beside
//! their runs, through [`to_text`] and [`from_text`].
//!
//! RFC 4180: a header line, comma-separated fields, a field quoted with `"` where it holds a
//! comma, a quote or a line break (quotes doubled inside). Fields are trimmed when read, and
//! columns are found by name. Each number column has one textual form ([`num`]): most are
//! Rust's shortest round-trip form, so a file read back gives the same values.

use std::path::Path;

use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

use crate::BenchError;

/// Columns of `raw.csv`, in order.
pub const RAW_HEADER: &[&str] = &[
    "backend",
    "device",
    "n",
    "width",
    "height",
    "frame",
    "wall_ms",
    "gpu_ms",
    "hit_pixels",
    "cell_tests",
    "image_hash",
];

/// Columns of `agreement.csv`, in order.
pub const AGREEMENT_HEADER: &[&str] = &[
    "backend",
    "n",
    "pixels_differing",
    "fraction",
    "max_depth_diff",
    "ok",
];

/// One timed frame.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RawRow {
    /// Registry name of the backend (`cpu1`, `cpu`, `wgpu`, ...).
    pub backend: String,
    /// `RayCaster::device()`.
    #[serde(serialize_with = "num::one_line")]
    pub device: String,
    /// Number of perturbations (the scene is `paper-N`).
    pub n: usize,
    /// Image width.
    pub width: u32,
    /// Image height.
    pub height: u32,
    /// Index of the timed frame (0-based, warm-up frames not counted).
    pub frame: u32,
    /// `FrameStats::frame_ms`: wall time of the frame.
    #[serde(serialize_with = "num::shortest")]
    pub wall_ms: f64,
    /// `FrameStats::gpu_ms`, where the backend measures it.
    #[serde(serialize_with = "num::shortest_opt")]
    pub gpu_ms: Option<f64>,
    /// Pixels whose ray hit the surface.
    pub hit_pixels: u64,
    /// Cells whose enclosure was computed.
    pub cell_tests: u64,
    /// `Frame::image_hash()`, written as 16 hex digits.
    #[serde(with = "num::hex16")]
    pub image_hash: u64,
}

/// One backend's image compared with `cpu1`'s, for one N.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AgreementRow {
    /// Registry name of the backend.
    pub backend: String,
    /// Number of perturbations.
    pub n: usize,
    /// Pixels whose colour differs by more than 2/255 in a channel, or that one image hits
    /// and the other misses.
    pub pixels_differing: u64,
    /// `pixels_differing` over all pixels.
    #[serde(serialize_with = "num::shortest")]
    pub fraction: f64,
    /// Largest depth difference over pixels both images hit (`None` where there are none).
    #[serde(serialize_with = "num::shortest_opt")]
    pub max_depth_diff: Option<f64>,
    /// `fraction <= 0.5 %`.
    pub ok: bool,
}

/// The textual forms of the number columns, and the one-line form of free text (a line
/// break in a note or a device name becomes a space, so that every row is one line).
pub mod num {
    use serde::{Deserialize, Deserializer, Serializer};

    /// Rust's shortest round-trip form (`0.1`, `1e-7`, `NaN`).
    pub fn shortest<S: Serializer>(v: &f64, s: S) -> Result<S::Ok, S::Error> {
        s.collect_str(v)
    }

    /// [`shortest`], empty for `None`.
    pub fn shortest_opt<S: Serializer>(v: &Option<f64>, s: S) -> Result<S::Ok, S::Error> {
        match v {
            Some(v) => s.collect_str(v),
            None => s.serialize_str(""),
        }
    }

    /// The shortest exact form, in exponent notation below 1e-3; empty where unknown (`None`,
    /// NaN or infinite).
    pub fn compact_opt<S: Serializer>(v: &Option<f64>, s: S) -> Result<S::Ok, S::Error> {
        match v {
            Some(v) if v.is_finite() && *v != 0.0 && v.abs() < 1e-3 => {
                s.collect_str(&format_args!("{v:e}"))
            }
            Some(v) if v.is_finite() => s.collect_str(v),
            _ => s.serialize_str(""),
        }
    }

    /// Four decimals (`12.3457`, `NaN`).
    pub fn fixed4<S: Serializer>(v: &f64, s: S) -> Result<S::Ok, S::Error> {
        s.collect_str(&format_args!("{v:.4}"))
    }

    /// Six decimals.
    pub fn fixed6<S: Serializer>(v: &f64, s: S) -> Result<S::Ok, S::Error> {
        s.collect_str(&format_args!("{v:.6}"))
    }

    /// The shortest exact form in exponent notation (`1.5e-6`, `0e0`, `NaN`).
    pub fn exp<S: Serializer>(v: &f64, s: S) -> Result<S::Ok, S::Error> {
        s.collect_str(&format_args!("{v:e}"))
    }

    /// Free text on one line.
    pub fn one_line<S: Serializer>(v: &str, s: S) -> Result<S::Ok, S::Error> {
        if v.contains(['\n', '\r']) {
            s.serialize_str(&v.replace(['\n', '\r'], " "))
        } else {
            s.serialize_str(v)
        }
    }

    /// A 64-bit hash as 16 hex digits.
    pub mod hex16 {
        use super::*;

        /// Write 16 lower-case hex digits.
        pub fn serialize<S: Serializer>(v: &u64, s: S) -> Result<S::Ok, S::Error> {
            s.collect_str(&format_args!("{v:016x}"))
        }

        /// Read hex digits.
        pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<u64, D::Error> {
            let s = String::deserialize(d)?;
            u64::from_str_radix(s.trim(), 16)
                .map_err(|_| serde::de::Error::custom("not 16 hex digits"))
        }
    }
}

/// The text of a CSV file: `header`, then one record per row. `T` serializes to the columns
/// of `header`, in order (the tests of each row type check it).
pub fn to_text<T: Serialize>(
    path: &Path,
    header: &[&str],
    rows: &[T],
) -> Result<String, BenchError> {
    let mut w = ::csv::WriterBuilder::new()
        .has_headers(false)
        .from_writer(Vec::new());
    let bad = |line: usize, e: ::csv::Error| BenchError::Csv {
        path: path.to_path_buf(),
        line,
        msg: format!("cannot write the row: {e}"),
    };
    w.write_record(header).map_err(|e| bad(1, e))?;
    for (i, r) in rows.iter().enumerate() {
        w.serialize(r).map_err(|e| bad(i + 2, e))?;
    }
    let bytes = w.into_inner().map_err(|e| BenchError::Csv {
        path: path.to_path_buf(),
        line: rows.len() + 1,
        msg: format!("cannot write: {e}"),
    })?;
    String::from_utf8(bytes).map_err(|e| BenchError::Csv {
        path: path.to_path_buf(),
        line: 1,
        msg: format!("not UTF-8: {e}"),
    })
}

/// How [`from_text`] reads a file.
pub struct Layout<'a> {
    /// The columns written, for messages.
    pub written: &'a [&'a str],
    /// The columns a file must have.
    pub required: &'a [&'a str],
    /// Whether the header must be exactly `written`, in order.
    pub exact: bool,
    /// Whether records may have fewer or more fields than the header.
    pub flexible: bool,
}

/// Parse CSV text (`path` only names it in errors) into rows of `T`, each with its line
/// number; a leading byte-order mark and blank lines are skipped. Errors name the line and,
/// for a bad value, the column.
pub fn from_text<T: DeserializeOwned>(
    path: &Path,
    text: &str,
    layout: &Layout,
) -> Result<Vec<(usize, T)>, BenchError> {
    let err = |line: usize, msg: String| BenchError::Csv {
        path: path.to_path_buf(),
        line,
        msg,
    };
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let mut rd = ::csv::ReaderBuilder::new()
        .trim(::csv::Trim::All)
        .flexible(layout.flexible)
        .from_reader(text.as_bytes());
    let headers = rd.headers().map_err(|e| read_error(path, e, None))?.clone();
    let head_line = headers.position().map_or(1, |p| p.line() as usize);
    if headers.iter().all(|h| h.is_empty()) {
        return Err(err(
            1,
            format!(
                "empty file; expected the header `{}`",
                layout.written.join(",")
            ),
        ));
    }
    if layout.exact && headers.iter().ne(layout.written.iter().copied()) {
        return Err(err(
            head_line,
            format!(
                "header is `{}`; expected `{}`",
                headers.iter().collect::<Vec<_>>().join(","),
                layout.written.join(",")
            ),
        ));
    }
    if let Some(missing) = layout
        .required
        .iter()
        .find(|c| !headers.iter().any(|h| h == **c))
    {
        return Err(err(
            head_line,
            format!(
                "no column `{missing}` (needs at least {}; written: {})",
                layout.required.join(", "),
                layout.written.join(",")
            ),
        ));
    }
    let mut rows = Vec::new();
    for record in rd.records() {
        let record = record.map_err(|e| read_error(path, e, Some(&headers)))?;
        let line = record.position().map_or(0, |p| p.line() as usize);
        let row = record
            .deserialize(Some(&headers))
            .map_err(|e| match e.kind() {
                ::csv::ErrorKind::Deserialize { err: de, .. } => {
                    let col = de.field().map(|i| i as usize);
                    let name = col.and_then(|i| headers.get(i)).unwrap_or("?");
                    let value = col.and_then(|i| record.get(i)).unwrap_or("");
                    err(line, format!("column `{name}`: `{value}`: {}", de.kind()))
                }
                _ => read_error(path, e, Some(&headers)),
            })?;
        rows.push((line, row));
    }
    Ok(rows)
}

/// A reader's error as [`BenchError::Csv`], with its line.
fn read_error(path: &Path, e: ::csv::Error, headers: Option<&::csv::StringRecord>) -> BenchError {
    let line = e.position().map_or(0, |p| p.line() as usize);
    let msg = match e.kind() {
        ::csv::ErrorKind::UnequalLengths {
            expected_len, len, ..
        } => format!(
            "{len} fields; expected {expected_len}{}",
            headers
                .map(|h| format!(" ({})", h.iter().collect::<Vec<_>>().join(",")))
                .unwrap_or_default()
        ),
        ::csv::ErrorKind::Utf8 { .. } => "not UTF-8 text".into(),
        _ => e.to_string(),
    };
    BenchError::Csv {
        path: path.to_path_buf(),
        line,
        msg,
    }
}

/// The layout of `raw.csv`: exactly its columns.
const RAW: Layout = Layout {
    written: RAW_HEADER,
    required: RAW_HEADER,
    exact: true,
    flexible: false,
};

/// The layout of `agreement.csv`: exactly its columns.
const AGREEMENT: Layout = Layout {
    written: AGREEMENT_HEADER,
    required: AGREEMENT_HEADER,
    exact: true,
    flexible: false,
};

/// The text of `raw.csv`.
pub fn format_raw(rows: &[RawRow]) -> Result<String, BenchError> {
    to_text(Path::new("raw.csv"), RAW_HEADER, rows)
}

/// The text of `agreement.csv`.
pub fn format_agreement(rows: &[AgreementRow]) -> Result<String, BenchError> {
    to_text(Path::new("agreement.csv"), AGREEMENT_HEADER, rows)
}

/// Write `raw.csv` (atomically).
pub fn write_raw(path: &Path, rows: &[RawRow]) -> Result<(), BenchError> {
    crate::write_atomic(path, to_text(path, RAW_HEADER, rows)?.as_bytes())
}

/// Write `agreement.csv` (atomically).
pub fn write_agreement(path: &Path, rows: &[AgreementRow]) -> Result<(), BenchError> {
    crate::write_atomic(path, to_text(path, AGREEMENT_HEADER, rows)?.as_bytes())
}

/// Parse the text of `raw.csv` (`path` only names it in errors).
pub fn parse_raw(path: &Path, text: &str) -> Result<Vec<RawRow>, BenchError> {
    let mut rows = Vec::new();
    for (line, r) in from_text::<RawRow>(path, text, &RAW)? {
        if !(r.wall_ms.is_finite() && r.wall_ms >= 0.0) {
            return Err(BenchError::Csv {
                path: path.to_path_buf(),
                line,
                msg: format!(
                    "column `wall_ms`: `{}` is not a non-negative time",
                    r.wall_ms
                ),
            });
        }
        rows.push(r);
    }
    Ok(rows)
}

/// Parse the text of `agreement.csv`.
pub fn parse_agreement(path: &Path, text: &str) -> Result<Vec<AgreementRow>, BenchError> {
    Ok(from_text::<AgreementRow>(path, text, &AGREEMENT)?
        .into_iter()
        .map(|(_, r)| r)
        .collect())
}

/// Read a text file.
pub fn read_text(path: &Path) -> Result<String, BenchError> {
    std::fs::read_to_string(path).map_err(|e| BenchError::io(path, e))
}

/// Read `raw.csv`.
pub fn read_raw(path: &Path) -> Result<Vec<RawRow>, BenchError> {
    parse_raw(path, &read_text(path)?)
}

/// Read `agreement.csv`.
pub fn read_agreement(path: &Path) -> Result<Vec<AgreementRow>, BenchError> {
    parse_agreement(path, &read_text(path)?)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The header serde derives for `row` (field names in order).
    pub(crate) fn derived_header<T: Serialize>(row: &T) -> String {
        let mut w = ::csv::Writer::from_writer(Vec::new());
        w.serialize(row).unwrap();
        let text = String::from_utf8(w.into_inner().unwrap()).unwrap();
        text.lines().next().unwrap().to_string()
    }

    #[test]
    fn headers_are_the_derived_field_names() {
        let raw = RawRow {
            backend: "cpu".into(),
            device: "d".into(),
            n: 0,
            width: 1,
            height: 1,
            frame: 0,
            wall_ms: 1.0,
            gpu_ms: None,
            hit_pixels: 0,
            cell_tests: 0,
            image_hash: 0,
        };
        assert_eq!(derived_header(&raw), RAW_HEADER.join(","));
        let agree = AgreementRow {
            backend: "cpu".into(),
            n: 0,
            pixels_differing: 0,
            fraction: 0.0,
            max_depth_diff: None,
            ok: true,
        };
        assert_eq!(derived_header(&agree), AGREEMENT_HEADER.join(","));
    }

    #[test]
    fn quoting_and_free_text() {
        #[derive(Serialize, Deserialize, PartialEq, Debug)]
        struct T {
            a: String,
            #[serde(serialize_with = "num::one_line")]
            b: String,
        }
        let rows = vec![
            T {
                a: "with, comma".into(),
                b: "two\nlines".into(),
            },
            T {
                a: "with \"quote\"".into(),
                b: String::new(),
            },
        ];
        let text = to_text(Path::new("t.csv"), &["a", "b"], &rows).unwrap();
        assert_eq!(
            text,
            "a,b\n\"with, comma\",two lines\n\"with \"\"quote\"\"\",\n"
        );
        let layout = Layout {
            written: &["a", "b"],
            required: &["a"],
            exact: false,
            flexible: false,
        };
        let back: Vec<(usize, T)> = from_text(Path::new("t.csv"), &text, &layout).unwrap();
        assert_eq!(back[0].0, 2);
        assert_eq!(back[0].1.b, "two lines");
        assert_eq!(back[1].1, rows[1]);
        // a byte-order mark and blank lines are skipped
        let bom = format!("\u{feff}{}\n\n", text);
        assert_eq!(
            from_text::<T>(Path::new("t.csv"), &bom, &layout)
                .unwrap()
                .len(),
            2
        );
    }
}
