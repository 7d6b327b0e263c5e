//! The charts of `fbs-bench scaling`, drawn from `DIR/scaling.csv` alone
//! (`fbs-bench plot-scaling DIR`).
//!
//! - `frame_time-paper` and `frame_time-bumps` (`.svg`, and `.png` where a font is found, see
//!   [`crate::plot::font`]): median frame time against N, one line per backend.
//! - `cells_per_pixel` and `terms_per_pixel`: the cells whose enclosure was computed and the
//!   terms evaluated, per pixel, against N; one line per backend and family (only backends
//!   that count them).
//!
//! The x axis is logarithmic in N + 1 (so that N = 0 has a place), ticks at the measured N
//! labelled with N; the y axis is logarithmic where the values span more than a factor of 20,
//! linear from 0 otherwise (the axis title says which). Rows without a time (skipped, failed)
//! are not drawn.

use std::path::{Path, PathBuf};

use plotters::coord::Shift;
use plotters::prelude::*;

use crate::accplot::PALETTE;
use crate::plot::{truncate, x_of, EstimatedText, Ticked};
use crate::scaling::{self, unique, ScalingRow};
use crate::BenchError;

/// The chart files `plot_dir` writes, without extension (families without rows are left out).
pub const CHARTS: &[&str] = &[
    "frame_time-paper",
    "frame_time-bumps",
    "cells_per_pixel",
    "terms_per_pixel",
];

/// Size of a chart, pixels, without the legend below it.
pub const SIZE: (u32, u32) = (1100, 700);

/// Height of a legend row below the chart, pixels.
const LEGEND_ROW: u32 = 24;

/// The canvas of a chart: the chart and its legend below, one line a row.
pub fn canvas_size(chart: &Chart) -> (u32, u32) {
    (SIZE.0, SIZE.1 + 12 + chart.lines.len() as u32 * LEGEND_ROW)
}

/// One line of a chart.
#[derive(Clone, Debug, PartialEq)]
pub struct Line {
    /// Legend text.
    pub label: String,
    /// (N, value), N ascending.
    pub points: Vec<(usize, f64)>,
}

/// One chart, before drawing.
#[derive(Clone, Debug, PartialEq)]
pub struct Chart {
    /// File name without extension.
    pub stem: String,
    /// Caption.
    pub title: String,
    /// y axis title.
    pub y_desc: String,
    /// The lines.
    pub lines: Vec<Line>,
}

impl Chart {
    fn counts(&self) -> Vec<usize> {
        let mut c: Vec<usize> = self
            .lines
            .iter()
            .flat_map(|l| l.points.iter().map(|p| p.0))
            .collect();
        c.sort_unstable();
        c.dedup();
        c
    }
}

fn points(rows: &[&ScalingRow], value: impl Fn(&ScalingRow) -> Option<f64>) -> Vec<(usize, f64)> {
    let mut p: Vec<(usize, f64)> = rows
        .iter()
        .filter(|r| r.ran())
        .filter_map(|r| {
            value(r)
                .filter(|v| v.is_finite() && *v > 0.0)
                .map(|v| (r.n, v))
        })
        .collect();
    p.sort_by_key(|p| p.0);
    p.dedup_by_key(|p| p.0);
    p
}

/// The charts of a set of rows (those with no line left out).
pub fn charts(rows: &[ScalingRow]) -> Vec<Chart> {
    let backends = unique(rows.iter().map(|r| r.backend.clone()));
    let size = rows
        .first()
        .map(|r| format!("{}x{}", r.width, r.height))
        .unwrap_or_default();
    let device = |b: &str| {
        rows.iter()
            .find(|r| r.backend == b)
            .map(|r| r.device.clone())
            .unwrap_or_default()
    };
    let mut out = Vec::new();
    for family in ["paper", "bumps"] {
        let lines: Vec<Line> = backends
            .iter()
            .map(|b| {
                let mine: Vec<&ScalingRow> = rows
                    .iter()
                    .filter(|r| &r.backend == b && r.family == family)
                    .collect();
                Line {
                    label: format!("{b}: {}", truncate(&device(b), 90)),
                    points: points(&mine, |r| Some(r.ms)),
                }
            })
            .filter(|l| !l.points.is_empty())
            .collect();
        out.push(Chart {
            stem: format!("frame_time-{family}"),
            title: format!("Frame time against N, {family}-N at {size}"),
            y_desc: "frame time, ms (median)".into(),
            lines,
        });
    }
    type Value = fn(&ScalingRow) -> Option<f64>;
    let counted: [(&str, &str, &str, Value); 2] = [
        (
            "cells_per_pixel",
            "Cells tested per pixel",
            "cells whose enclosure was computed, per pixel",
            |r| r.cells_per_pixel,
        ),
        (
            "terms_per_pixel",
            "Terms evaluated per pixel",
            "terms (quadrics and perturbations) evaluated, per pixel",
            |r| r.terms_per_pixel,
        ),
    ];
    for (stem, title, y_desc, value) in counted {
        let mut lines = Vec::new();
        for b in &backends {
            for family in ["paper", "bumps"] {
                let mine: Vec<&ScalingRow> = rows
                    .iter()
                    .filter(|r| &r.backend == b && r.family == family)
                    .collect();
                let p = points(&mine, value);
                if !p.is_empty() {
                    lines.push(Line {
                        label: format!("{b}, {family}-N"),
                        points: p,
                    });
                }
            }
        }
        out.push(Chart {
            stem: stem.into(),
            title: format!("{title} against N at {size}"),
            y_desc: y_desc.into(),
            lines,
        });
    }
    out.retain(|c| !c.lines.is_empty());
    out
}

/// A y axis: log10 where the values span more than a factor of 20, else linear from 0.
struct YAxis {
    log: bool,
    range: std::ops::Range<f64>,
    ticks: Vec<f64>,
}

impl YAxis {
    fn new(values: &[f64]) -> YAxis {
        let lo = values.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = values.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        if !(lo.is_finite() && hi.is_finite() && hi > 0.0) {
            return YAxis {
                log: false,
                range: 0.0..1.0,
                ticks: vec![0.0, 0.5, 1.0],
            };
        }
        if hi / lo > 20.0 {
            let (a, b) = (lo.log10(), hi.log10());
            let pad = 0.06 * (b - a);
            let range = (a - pad)..(b + pad);
            let decades = (range.end.ceil() - range.start.floor()) as i32;
            let mantissas: &[f64] = if decades <= 4 {
                &[1.0, 2.0, 5.0]
            } else {
                &[1.0]
            };
            let mut ticks = Vec::new();
            for k in (range.start.floor() as i32)..=(range.end.ceil() as i32) {
                for m in mantissas {
                    let t = (m * 10f64.powi(k)).log10();
                    if range.contains(&t) {
                        ticks.push(t);
                    }
                }
            }
            YAxis {
                log: true,
                range,
                ticks,
            }
        } else {
            let top = hi * 1.12;
            let raw = top / 6.0;
            let mag = 10f64.powf(raw.log10().floor());
            let step = [1.0, 2.0, 2.5, 5.0, 10.0]
                .iter()
                .map(|m| m * mag)
                .find(|s| *s >= raw)
                .unwrap_or(10.0 * mag);
            let ticks = (0..)
                .map(|i| i as f64 * step)
                .take_while(|t| *t <= top)
                .collect();
            YAxis {
                log: false,
                range: 0.0..top,
                ticks,
            }
        }
    }

    fn to(&self, v: f64) -> f64 {
        if self.log {
            v.log10()
        } else {
            v
        }
    }

    fn from(&self, t: f64) -> f64 {
        if self.log {
            10f64.powf(t)
        } else {
            t
        }
    }
}

fn e2s<E: std::fmt::Display>(e: E) -> String {
    e.to_string()
}

/// Draw one chart.
pub fn draw<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, chart: &Chart) -> Result<(), String>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE).map_err(e2s)?;
    let values: Vec<f64> = chart
        .lines
        .iter()
        .flat_map(|l| l.points.iter().map(|p| p.1))
        .collect();
    let y = YAxis::new(&values);
    let counts = chart.counts();
    let (x0, x1) = match (counts.first(), counts.last()) {
        (Some(a), Some(b)) if a != b => (x_of(*a), x_of(*b)),
        (Some(a), _) => (x_of(*a) - 1.0, x_of(*a) + 1.0),
        _ => (0.0, 1.0),
    };
    let pad = 0.04 * (x1 - x0);
    let x_ticks: Vec<f64> = counts.iter().map(|n| x_of(*n)).collect();
    let (chart_area, legend_area) = root.split_vertically(SIZE.1);
    let mut c = ChartBuilder::on(&chart_area)
        .caption(&chart.title, ("sans-serif", 24))
        .margin(16)
        .x_label_area_size(56)
        .y_label_area_size(80)
        .build_cartesian_2d(
            Ticked {
                range: (x0 - pad)..(x1 + pad),
                ticks: x_ticks.clone(),
            },
            Ticked {
                range: y.range.clone(),
                ticks: y.ticks.clone(),
            },
        )
        .map_err(e2s)?;
    let x_fmt = |x: &f64| format!("{}", (2f64.powf(*x) - 1.0).round() as i64);
    let y_fmt = |t: &f64| crate::plot::tick_label(y.from(*t));
    let y_desc = if y.log {
        format!("{} (log scale)", chart.y_desc)
    } else {
        chart.y_desc.clone()
    };
    c.configure_mesh()
        .x_labels(x_ticks.len().max(2))
        .y_labels(y.ticks.len().max(2))
        .x_label_formatter(&x_fmt)
        .y_label_formatter(&y_fmt)
        .x_desc("number of perturbation functions N (log scale of N + 1)")
        .y_desc(y_desc)
        .label_style(("sans-serif", 15))
        .axis_desc_style(("sans-serif", 17))
        .bold_line_style(RGBColor(225, 225, 225))
        .draw()
        .map_err(e2s)?;
    for (i, l) in chart.lines.iter().enumerate() {
        let color = PALETTE[i % PALETTE.len()];
        let pts: Vec<(f64, f64)> = l.points.iter().map(|p| (x_of(p.0), y.to(p.1))).collect();
        c.draw_series(LineSeries::new(pts.clone(), color.stroke_width(2)))
            .map_err(e2s)?;
        c.draw_series(pts.iter().map(|p| Circle::new(*p, 3, color.filled())))
            .map_err(e2s)?;
    }
    // the legend below the chart, drawn by hand, so that it never hides a line
    for (i, l) in chart.lines.iter().enumerate() {
        let color = PALETTE[i % PALETTE.len()];
        let (x, cy) = (96, 6 + i as i32 * LEGEND_ROW as i32 + LEGEND_ROW as i32 / 2);
        legend_area
            .draw(&PathElement::new(
                vec![(x, cy), (x + 26, cy)],
                color.stroke_width(2),
            ))
            .map_err(e2s)?;
        legend_area
            .draw(&Circle::new((x + 13, cy), 3, color.filled()))
            .map_err(e2s)?;
        legend_area
            .draw(&Text::new(
                l.label.clone(),
                (x + 36, cy),
                ("sans-serif", 15).into_font().color(&BLACK).pos(
                    plotters::style::text_anchor::Pos::new(
                        plotters::style::text_anchor::HPos::Left,
                        plotters::style::text_anchor::VPos::Center,
                    ),
                ),
            ))
            .map_err(e2s)?;
    }
    root.present().map_err(e2s)
}

/// Write one chart as `DIR/<stem>.svg` and, where a font is loaded, `DIR/<stem>.png`.
pub fn write_chart(dir: &Path, chart: &Chart) -> Result<Vec<PathBuf>, BenchError> {
    let have_font = crate::plot::font().is_ok();
    let mut files = Vec::new();
    let svg_path = dir.join(format!("{}.svg", chart.stem));
    let mut text = String::new();
    {
        let backend = EstimatedText::new(
            SVGBackend::with_string(&mut text, canvas_size(chart)),
            !have_font,
        );
        draw(&backend.into_drawing_area(), chart).map_err(|msg| BenchError::Plot {
            path: svg_path.clone(),
            msg,
        })?;
    }
    crate::write_atomic(&svg_path, text.as_bytes())?;
    files.push(svg_path);
    if have_font {
        let png_path = dir.join(format!("{}.png", chart.stem));
        let plot_err = |msg: String| BenchError::Plot {
            path: png_path.clone(),
            msg,
        };
        let (w, h) = canvas_size(chart);
        let mut buf = vec![0u8; w as usize * h as usize * 3];
        {
            let backend = BitMapBackend::with_buffer(&mut buf, (w, h));
            draw(&backend.into_drawing_area(), chart).map_err(plot_err)?;
        }
        let png = fbs_core::output::encode_png_rgb(w, h, &buf).map_err(plot_err)?;
        crate::write_atomic(&png_path, &png)?;
        files.push(png_path);
    }
    Ok(files)
}

/// `fbs-bench plot-scaling DIR`: read `DIR/scaling.csv`, write the charts into DIR. Returns
/// the files written.
pub fn plot_dir(dir: &Path) -> Result<Vec<PathBuf>, BenchError> {
    let path = dir.join(scaling::CSV_NAME);
    let rows = scaling::read(&path)?;
    if !rows.iter().any(|r| r.ran()) {
        return Err(BenchError::Csv {
            path,
            line: 2,
            msg: "no row with a frame time: nothing to chart".into(),
        });
    }
    if let Err(why) = crate::plot::font() {
        eprintln!("fbs-bench: warning: PNG charts skipped, SVG only: {why}");
    }
    let mut files = Vec::new();
    for chart in charts(&rows) {
        files.extend(write_chart(dir, &chart)?);
    }
    Ok(files)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn axes() {
        let lin = YAxis::new(&[1.0, 5.0]);
        assert!(!lin.log && lin.range.start == 0.0 && lin.ticks.len() >= 3);
        let log = YAxis::new(&[1.0, 500.0]);
        assert!(log.log && log.ticks.contains(&0.0) && log.ticks.contains(&2.0));
        assert_eq!(x_of(1023), 10.0);
    }
}
