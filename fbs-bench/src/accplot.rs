//! Charts of the accuracy and stability studies, drawn from their CSVs only
//! (`fbs-bench plot-accuracy DIR`).
//!
//! - `accuracy.svg`/`.png`: one panel per scene, frame time (ms, log) against the largest depth
//!   error on the pixels both hit (log); one curve per method (sphere tracing: one per bound
//!   factor, along the step limit). A red ring marks points with missed or false-hit pixels,
//!   the number beside it. Errors of 0 are drawn at the bottom of the axis.
//! - `accuracy-score.svg`/`.png`: the same with the error score `mean depth error +
//!   (missed + false hits) / pixels`, which charges a wrong pixel like a depth error of 1.
//! - `stability.svg`/`.png`: grouped bars of missed + false-hit pixels per scene and method,
//!   on a log10(1 + n) axis.

use std::path::{Path, PathBuf};

use plotters::coord::Shift;
use plotters::prelude::*;

use crate::accuracy::{read_rows, ErrRow};
use crate::plot::EstimatedText;
use crate::BenchError;

type DrawResult = Result<(), String>;

fn e2s<E: std::fmt::Debug>(e: E) -> String {
    format!("{e:?}")
}

/// Line colours, in order of first appearance.
pub(crate) const PALETTE: &[RGBColor] = &[
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
];

fn unique<'a>(it: impl Iterator<Item = &'a str>) -> Vec<String> {
    let mut v: Vec<String> = Vec::new();
    for s in it {
        if !v.iter().any(|x| x == s) {
            v.push(s.to_string());
        }
    }
    v
}

/// Which error a Pareto chart shows.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Metric {
    /// Largest depth error on pixels both hit.
    MaxDepth,
    /// Mean depth error + (missed + false hits) / pixels.
    Score,
}

impl Metric {
    fn of(&self, r: &ErrRow) -> f64 {
        let e = &r.errors;
        match self {
            Metric::MaxDepth => e.max_depth_error,
            Metric::Score => e.mean_depth_error + e.mask_errors() as f64 / e.pixels.max(1) as f64,
        }
    }
    fn title(&self) -> &'static str {
        match self {
            Metric::MaxDepth => "max depth error (pixels both hit)",
            Metric::Score => "mean depth error + (missed + false) / pixels",
        }
    }
}

/// Draw the Pareto panels.
pub fn draw_pareto<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    rows: &[ErrRow],
    metric: Metric,
) -> DrawResult {
    root.fill(&WHITE).map_err(e2s)?;
    let rows: Vec<&ErrRow> = rows
        .iter()
        .filter(|r| r.ms.is_finite() && r.ms > 0.0)
        .collect();
    let scenes = unique(rows.iter().map(|r| r.scene.as_str()));
    let series = unique(rows.iter().map(|r| r.series.as_str()));
    if scenes.is_empty() {
        return Err("no rows with a frame time".into());
    }
    let cols = if scenes.len() > 1 { 2 } else { 1 };
    let nrows = scenes.len().div_ceil(cols);
    let (title_area, body) = root.split_vertically(40);
    let size = rows
        .first()
        .map(|r| format!("{}x{}", r.width, r.height))
        .unwrap_or_default();
    title_area
        .titled(
            &format!(
                "Speed against accuracy ({size}, {}): {}",
                rows[0].backend,
                metric.title()
            ),
            ("sans-serif", 22),
        )
        .map_err(e2s)?;
    let panels = body.split_evenly((nrows, cols));
    for (scene, panel) in scenes.iter().zip(panels.iter()) {
        let mine: Vec<&&ErrRow> = rows.iter().filter(|r| &r.scene == scene).collect();
        let xs: Vec<f64> = mine.iter().map(|r| r.ms).collect();
        let ys: Vec<f64> = mine
            .iter()
            .map(|r| metric.of(r))
            .filter(|v| *v > 0.0 && v.is_finite())
            .collect();
        let (x0, x1) = (
            xs.iter().cloned().fold(f64::INFINITY, f64::min),
            xs.iter().cloned().fold(0.0, f64::max),
        );
        let y1 = ys.iter().cloned().fold(1e-12, f64::max) * 3.0;
        let y0 = (ys.iter().cloned().fold(f64::INFINITY, f64::min) / 3.0)
            .min(y1 / 10.0)
            .max(1e-14);
        let floor = y0 * 1.2;
        let mut chart = ChartBuilder::on(panel)
            .caption(scene, ("sans-serif", 18))
            .margin(10)
            .x_label_area_size(36)
            .y_label_area_size(64)
            .build_cartesian_2d((x0 / 1.5..x1 * 1.5).log_scale(), (y0..y1).log_scale())
            .map_err(e2s)?;
        chart
            .configure_mesh()
            .x_desc("frame time (ms, log)")
            .y_desc("error (log)")
            .x_label_formatter(&|v| crate::plot::tick_label(*v))
            .y_label_formatter(&|v| format!("{v:.0e}"))
            .label_style(("sans-serif", 12))
            .draw()
            .map_err(e2s)?;
        for (k, s) in series.iter().enumerate() {
            let color = PALETTE[k % PALETTE.len()];
            let pts: Vec<(f64, f64, usize)> = mine
                .iter()
                .filter(|r| &r.series == s)
                .map(|r| (r.ms, metric.of(r).max(floor), r.errors.mask_errors()))
                .collect();
            if pts.is_empty() {
                continue;
            }
            chart
                .draw_series(LineSeries::new(
                    pts.iter().map(|p| (p.0, p.1)),
                    color.stroke_width(2),
                ))
                .map_err(e2s)?
                .label(s.as_str())
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 18, y)], color.stroke_width(2))
                });
            chart
                .draw_series(
                    pts.iter()
                        .map(|p| Circle::new((p.0, p.1), 4, color.filled())),
                )
                .map_err(e2s)?;
            chart
                .draw_series(
                    pts.iter()
                        .filter(|p| p.2 > 0)
                        .map(|p| Circle::new((p.0, p.1), 8, RED.stroke_width(2))),
                )
                .map_err(e2s)?;
            chart
                .draw_series(pts.iter().filter(|p| p.2 > 0).map(|p| {
                    Text::new(
                        format!("{}", p.2),
                        (p.0 * 1.08, p.1 * 1.25),
                        ("sans-serif", 11).into_font().color(&RED),
                    )
                }))
                .map_err(e2s)?;
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font(("sans-serif", 11))
            .position(SeriesLabelPosition::UpperRight)
            .draw()
            .map_err(e2s)?;
    }
    root.present().map_err(e2s)
}

/// Draw grouped bars of missed + false hits per scene and method.
pub fn draw_stability<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    rows: &[ErrRow],
) -> DrawResult {
    root.fill(&WHITE).map_err(e2s)?;
    let scenes = unique(rows.iter().map(|r| r.scene.as_str()));
    let methods = unique(rows.iter().map(|r| r.method.as_str()));
    if scenes.is_empty() {
        return Err("no rows".into());
    }
    let k = methods.len() as i32 + 1;
    let n = scenes.len() as i32;
    let val = |r: &ErrRow| ((1 + r.errors.mask_errors()) as f64).log10();
    let ymax = rows.iter().map(val).fold(1.0, f64::max).ceil() + 0.3;
    let size = rows
        .first()
        .map(|r| format!("{}x{}", r.width, r.height))
        .unwrap_or_default();
    let mut chart = ChartBuilder::on(root)
        .caption(format!("Where each method fails ({size}): missed + false-hit pixels against the exact reference"), ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(60)
        .y_label_area_size(70)
        .build_cartesian_2d(0..n * k, 0f64..ymax)
        .map_err(e2s)?;
    let names = scenes.clone();
    chart
        .configure_mesh()
        .disable_x_mesh()
        .x_labels((n * k) as usize)
        .x_label_formatter(&|i| {
            if i % k == (k - 1) / 2 {
                names.get((i / k) as usize).cloned().unwrap_or_default()
            } else {
                String::new()
            }
        })
        .y_desc("missed + false hits (log10(1 + n) axis)")
        .y_label_formatter(&|y| format!("{:.0}", 10f64.powf(*y) - 1.0))
        .label_style(("sans-serif", 11))
        .draw()
        .map_err(e2s)?;
    for (j, m) in methods.iter().enumerate() {
        let color = PALETTE[j % PALETTE.len()];
        let bars: Vec<(i32, f64)> = rows
            .iter()
            .filter(|r| &r.method == m && r.note.is_empty())
            .filter_map(|r| {
                scenes
                    .iter()
                    .position(|s| *s == r.scene)
                    .map(|i| (i as i32 * k + j as i32, val(r)))
            })
            .collect();
        chart
            .draw_series(
                bars.iter().map(|&(x, y)| {
                    Rectangle::new([(x, 0.0), (x + 1, y.max(0.01))], color.filled())
                }),
            )
            .map_err(e2s)?
            .label(m.as_str())
            .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 12, y + 5)], color.filled()));
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", 12))
        .position(SeriesLabelPosition::UpperRight)
        .draw()
        .map_err(e2s)?;
    root.present().map_err(e2s)
}

/// Write `<stem>.svg` and, where a font is loaded, `<stem>.png`, with `f` drawing on either.
macro_rules! write_chart {
    ($dir:expr, $stem:expr, $size:expr, $files:expr, |$area:ident| $body:expr) => {{
        let have_font = crate::plot::font().is_ok();
        let svg_path = $dir.join(format!("{}.svg", $stem));
        let mut text = String::new();
        {
            let backend = EstimatedText::new(SVGBackend::with_string(&mut text, $size), !have_font);
            let $area = backend.into_drawing_area();
            $body.map_err(|msg| BenchError::Plot {
                path: svg_path.clone(),
                msg,
            })?;
        }
        crate::write_atomic(&svg_path, text.as_bytes())?;
        $files.push(svg_path);
        if have_font {
            let png_path = $dir.join(format!("{}.png", $stem));
            let (w, h) = $size;
            let mut buf = vec![0u8; w as usize * h as usize * 3];
            {
                let backend = BitMapBackend::with_buffer(&mut buf, (w, h));
                let $area = backend.into_drawing_area();
                $body.map_err(|msg| BenchError::Plot {
                    path: png_path.clone(),
                    msg,
                })?;
            }
            let png =
                fbs_core::output::encode_png_rgb(w, h, &buf).map_err(|msg| BenchError::Plot {
                    path: png_path.clone(),
                    msg,
                })?;
            crate::write_atomic(&png_path, &png)?;
            $files.push(png_path);
        } else {
            eprintln!(
                "warning: PNG charts skipped: no font ({})",
                crate::plot::font()
                    .as_ref()
                    .err()
                    .cloned()
                    .unwrap_or_default()
            );
        }
    }};
}

/// `fbs-bench plot-accuracy DIR`: draw the charts of whichever of `DIR/accuracy.csv` and
/// `DIR/stability.csv` exist. Returns the files written.
pub fn plot_dir(dir: &Path) -> Result<Vec<PathBuf>, BenchError> {
    let mut files = Vec::new();
    let acc = dir.join("accuracy.csv");
    let stab = dir.join("stability.csv");
    if !acc.exists() && !stab.exists() {
        return Err(BenchError::Usage(format!(
            "{} holds neither accuracy.csv nor stability.csv",
            dir.display()
        )));
    }
    if acc.exists() {
        let rows = read_rows(&acc)?;
        let scenes = unique(rows.iter().map(|r| r.scene.as_str())).len().max(1);
        let size = (1400u32, 80 + 520 * scenes.div_ceil(2) as u32);
        write_chart!(dir, "accuracy", size, files, |area| draw_pareto(
            &area,
            &rows,
            Metric::MaxDepth
        ));
        write_chart!(dir, "accuracy-score", size, files, |area| draw_pareto(
            &area,
            &rows,
            Metric::Score
        ));
    }
    if stab.exists() {
        let rows = read_rows(&stab)?;
        write_chart!(dir, "stability", (1600u32, 700u32), files, |area| {
            draw_stability(&area, &rows)
        });
    }
    Ok(files)
}
