//! `raw.csv` (one row per timed frame) and `agreement.csv` (each backend's image against
//! `cpu1`'s): writers and readers.
//!
//! Plain RFC 4180 CSV: a header line, comma-separated fields, a field quoted with `"` where it
//! holds a comma or a quote (quotes doubled inside). Numbers are written in Rust's shortest
//! round-trip form, so a file read back gives the same values.

use std::path::Path;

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
#[derive(Clone, Debug, PartialEq)]
pub struct RawRow {
    /// Registry name of the backend (`cpu1`, `cpu`, `wgpu`, ...).
    pub backend: String,
    /// `RayCaster::device()`.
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
    pub wall_ms: f64,
    /// `FrameStats::gpu_ms`, where the backend measures it.
    pub gpu_ms: Option<f64>,
    /// Pixels whose ray hit the surface.
    pub hit_pixels: u64,
    /// Cells whose enclosure was computed.
    pub cell_tests: u64,
    /// `Frame::image_hash()`.
    pub image_hash: u64,
}

/// One backend's image compared with `cpu1`'s, for one N.
#[derive(Clone, Debug, PartialEq)]
pub struct AgreementRow {
    /// Registry name of the backend.
    pub backend: String,
    /// Number of perturbations.
    pub n: usize,
    /// Pixels whose colour differs by more than 2/255 in a channel, or that one image hits
    /// and the other misses.
    pub pixels_differing: u64,
    /// `pixels_differing` over all pixels.
    pub fraction: f64,
    /// Largest depth difference over pixels both images hit (`None` where there are none).
    pub max_depth_diff: Option<f64>,
    /// `fraction <= 0.5 %`.
    pub ok: bool,
}

/// Quote a field where it needs it (newlines become spaces).
pub fn escape(field: &str) -> String {
    let f = field.replace(['\n', '\r'], " ");
    if f.contains([',', '"']) {
        format!("\"{}\"", f.replace('"', "\"\""))
    } else {
        f
    }
}

/// Split one CSV line into fields.
pub fn split_line(line: &str) -> Result<Vec<String>, String> {
    let mut fields = Vec::new();
    let mut cur = String::new();
    let mut chars = line.chars().peekable();
    let mut quoted = false;
    let mut at_start = true;
    while let Some(c) = chars.next() {
        if quoted {
            if c == '"' {
                if chars.peek() == Some(&'"') {
                    chars.next();
                    cur.push('"');
                } else {
                    quoted = false;
                    match chars.peek() {
                        None | Some(',') => {}
                        Some(x) => return Err(format!("unexpected `{x}` after a closing quote")),
                    }
                }
            } else {
                cur.push(c);
            }
        } else if c == ',' {
            fields.push(std::mem::take(&mut cur));
            at_start = true;
            continue;
        } else if c == '"' && at_start {
            quoted = true;
        } else {
            cur.push(c);
        }
        at_start = false;
    }
    if quoted {
        return Err("unterminated quoted field".into());
    }
    fields.push(cur);
    Ok(fields)
}

fn fmt_f64(v: f64) -> String {
    format!("{v}")
}

/// The text of `raw.csv`.
pub fn format_raw(rows: &[RawRow]) -> String {
    let mut s = RAW_HEADER.join(",");
    s.push('\n');
    for r in rows {
        let fields = [
            escape(&r.backend),
            escape(&r.device),
            r.n.to_string(),
            r.width.to_string(),
            r.height.to_string(),
            r.frame.to_string(),
            fmt_f64(r.wall_ms),
            r.gpu_ms.map(fmt_f64).unwrap_or_default(),
            r.hit_pixels.to_string(),
            r.cell_tests.to_string(),
            format!("{:016x}", r.image_hash),
        ];
        s.push_str(&fields.join(","));
        s.push('\n');
    }
    s
}

/// The text of `agreement.csv`.
pub fn format_agreement(rows: &[AgreementRow]) -> String {
    let mut s = AGREEMENT_HEADER.join(",");
    s.push('\n');
    for r in rows {
        let fields = [
            escape(&r.backend),
            r.n.to_string(),
            r.pixels_differing.to_string(),
            fmt_f64(r.fraction),
            r.max_depth_diff.map(fmt_f64).unwrap_or_default(),
            r.ok.to_string(),
        ];
        s.push_str(&fields.join(","));
        s.push('\n');
    }
    s
}

/// Write `raw.csv` (atomically).
pub fn write_raw(path: &Path, rows: &[RawRow]) -> Result<(), BenchError> {
    crate::write_atomic(path, format_raw(rows).as_bytes())
}

/// Write `agreement.csv` (atomically).
pub fn write_agreement(path: &Path, rows: &[AgreementRow]) -> Result<(), BenchError> {
    crate::write_atomic(path, format_agreement(rows).as_bytes())
}

/// Parse a table: check the header, split the records. Yields (line number, fields).
fn records(
    path: &Path,
    text: &str,
    header: &[&str],
) -> Result<Vec<(usize, Vec<String>)>, BenchError> {
    let err = |line: usize, msg: String| BenchError::Csv {
        path: path.to_path_buf(),
        line,
        msg,
    };
    let mut lines = text.lines().enumerate();
    let first = loop {
        match lines.next() {
            Some((_, l)) if l.trim().is_empty() => continue,
            Some((i, l)) => break (i + 1, l),
            None => {
                return Err(err(
                    1,
                    format!("empty file; expected the header `{}`", header.join(",")),
                ))
            }
        }
    };
    let got = split_line(first.1.trim_start_matches('\u{feff}')).map_err(|m| err(first.0, m))?;
    if got.iter().map(|s| s.trim()).ne(header.iter().copied()) {
        return Err(err(
            first.0,
            format!("header is `{}`; expected `{}`", first.1, header.join(",")),
        ));
    }
    let mut out = Vec::new();
    for (i, l) in lines {
        if l.trim().is_empty() {
            continue;
        }
        let f = split_line(l).map_err(|m| err(i + 1, m))?;
        if f.len() != header.len() {
            return Err(err(
                i + 1,
                format!(
                    "{} fields; expected {} ({})",
                    f.len(),
                    header.len(),
                    header.join(",")
                ),
            ));
        }
        out.push((i + 1, f));
    }
    Ok(out)
}

fn field<T: std::str::FromStr>(
    path: &Path,
    line: usize,
    col: &str,
    v: &str,
    what: &str,
) -> Result<T, BenchError> {
    v.trim().parse().map_err(|_| BenchError::Csv {
        path: path.to_path_buf(),
        line,
        msg: format!("column `{col}`: `{v}` is not {what}"),
    })
}

fn opt_f64(path: &Path, line: usize, col: &str, v: &str) -> Result<Option<f64>, BenchError> {
    if v.trim().is_empty() {
        Ok(None)
    } else {
        field(path, line, col, v, "a number (or empty)").map(Some)
    }
}

/// Parse the text of `raw.csv` (`path` only names it in errors).
pub fn parse_raw(path: &Path, text: &str) -> Result<Vec<RawRow>, BenchError> {
    let mut rows = Vec::new();
    for (line, f) in records(path, text, RAW_HEADER)? {
        let hash = u64::from_str_radix(f[10].trim(), 16).map_err(|_| BenchError::Csv {
            path: path.to_path_buf(),
            line,
            msg: format!("column `image_hash`: `{}` is not 16 hex digits", f[10]),
        })?;
        let wall_ms: f64 = field(path, line, "wall_ms", &f[6], "a number")?;
        if !(wall_ms.is_finite() && wall_ms >= 0.0) {
            return Err(BenchError::Csv {
                path: path.to_path_buf(),
                line,
                msg: format!("column `wall_ms`: `{}` is not a non-negative time", f[6]),
            });
        }
        rows.push(RawRow {
            backend: f[0].clone(),
            device: f[1].clone(),
            n: field(path, line, "n", &f[2], "a count")?,
            width: field(path, line, "width", &f[3], "a width")?,
            height: field(path, line, "height", &f[4], "a height")?,
            frame: field(path, line, "frame", &f[5], "a frame index")?,
            wall_ms,
            gpu_ms: opt_f64(path, line, "gpu_ms", &f[7])?,
            hit_pixels: field(path, line, "hit_pixels", &f[8], "a count")?,
            cell_tests: field(path, line, "cell_tests", &f[9], "a count")?,
            image_hash: hash,
        });
    }
    Ok(rows)
}

/// Parse the text of `agreement.csv`.
pub fn parse_agreement(path: &Path, text: &str) -> Result<Vec<AgreementRow>, BenchError> {
    let mut rows = Vec::new();
    for (line, f) in records(path, text, AGREEMENT_HEADER)? {
        rows.push(AgreementRow {
            backend: f[0].clone(),
            n: field(path, line, "n", &f[1], "a count")?,
            pixels_differing: field(path, line, "pixels_differing", &f[2], "a count")?,
            fraction: field(path, line, "fraction", &f[3], "a number")?,
            max_depth_diff: opt_f64(path, line, "max_depth_diff", &f[4])?,
            ok: field(path, line, "ok", &f[5], "true or false")?,
        });
    }
    Ok(rows)
}

fn read_text(path: &Path) -> Result<String, BenchError> {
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

    #[test]
    fn split() {
        assert_eq!(split_line("a,b,,c").unwrap(), ["a", "b", "", "c"]);
        assert_eq!(split_line("\"x, \"\"y\"\"\",z").unwrap(), ["x, \"y\"", "z"]);
        assert!(split_line("\"open").is_err());
        assert!(split_line("\"a\"b").is_err());
        for s in ["plain", "with, comma", "with \"quote\"", ""] {
            assert_eq!(split_line(&escape(s)).unwrap(), [s]);
        }
    }
}
