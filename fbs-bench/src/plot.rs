//! `fbs-bench plot DIR`: the three charts of the paper, from `DIR/raw.csv` (and
//! `DIR/agreement.csv`, if present) only.
//!
//! Each chart has one line per backend against the number of perturbations N. The x axis is
//! logarithmic in **N + 1** (so that N = 0 has a place), with ticks at the measured N labelled
//! with N itself. The y axis is logarithmic where the values span more than a factor of 20,
//! linear from 0 otherwise (the axis title says which). The frame-time chart shows the spread
//! of the timed frames as a min–max whisker at each point. Points where a backend's image
//! disagrees with `cpu1`'s (`ok = false` in `agreement.csv`) get a hollow red ring and a
//! "(mismatch with cpu1)" entry in the legend.
//!
//! Charts are written as SVG and PNG. Text in PNGs needs a TrueType font, loaded at run time:
//! `$FBS_BENCH_FONT` (a path; `none` for no font), else DejaVu Sans or Liberation Sans from the
//! usual system folders (Debian: package fonts-dejavu-core). Without one the PNGs are skipped
//! with a warning and the SVGs are still written (their text is laid out with estimated
//! widths and drawn by the viewer's fonts).

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use plotters::coord::ranged1d::{DefaultFormatting, KeyPointHint, Ranged};
use plotters::coord::Shift;
use plotters::prelude::*;

pub use text::EstimatedText;

use crate::csv::{self, AgreementRow, RawRow};
use crate::stats::{self, Summary};
use crate::BenchError;

/// The chart files `plot` writes, without extension.
pub const CHARTS: &[&str] = &["fps", "frame_time", "speedup"];

/// Size of every chart in pixels, without the legend below it.
pub const CHART_SIZE: (u32, u32) = (1024, 640);

/// The environment variable that names the font file for PNG text (`none`: no font).
pub const FONT_ENV: &str = "FBS_BENCH_FONT";

/// Font files tried when `$FBS_BENCH_FONT` is not set.
pub const FONT_CANDIDATES: &[&str] = &[
    "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/TTF/DejaVuSans.ttf",
    "/usr/share/fonts/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/dejavu-sans-fonts/DejaVuSans.ttf",
    "/usr/share/fonts/truetype/liberation/LiberationSans-Regular.ttf",
    "/usr/share/fonts/liberation/LiberationSans-Regular.ttf",
    "/usr/local/share/fonts/DejaVuSans.ttf",
    "/Library/Fonts/Arial.ttf",
    "/System/Library/Fonts/Supplemental/Arial.ttf",
    "C:\\Windows\\Fonts\\arial.ttf",
];

const FONT_FAMILY: &str = "sans-serif";

/// What `plot` did.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Plotted {
    /// The files written.
    pub files: Vec<PathBuf>,
    /// Warnings (no font, no baseline, ...), also printed to stderr.
    pub warnings: Vec<String>,
    /// The font used for PNG text, if any.
    pub font: Option<PathBuf>,
    /// The points marked as mismatching.
    pub mismatches: Vec<AgreementRow>,
}

/// Load a font for plotters once per process: `Ok(path)` or `Err(why not)`.
pub fn font() -> &'static Result<PathBuf, String> {
    static FONT: OnceLock<Result<PathBuf, String>> = OnceLock::new();
    FONT.get_or_init(|| {
        let candidates: Vec<PathBuf> = match std::env::var_os(FONT_ENV) {
            Some(v) if v == "none" => return Err(format!("{FONT_ENV}=none")),
            Some(v) => vec![PathBuf::from(v)],
            None => FONT_CANDIDATES.iter().map(PathBuf::from).collect(),
        };
        for path in &candidates {
            let Ok(bytes) = std::fs::read(path) else { continue };
            let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
            if plotters::style::register_font(FONT_FAMILY, FontStyle::Normal, bytes).is_ok() {
                return Ok(path.clone());
            }
        }
        Err(format!(
            "no usable TrueType font (tried {}; set {FONT_ENV}=/path/to/font.ttf, or install fonts-dejavu-core)",
            candidates.iter().map(|p| p.display().to_string()).collect::<Vec<_>>().join(", ")
        ))
    })
}

/// One point of a series.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Point {
    n: usize,
    y: f64,
    lo: f64,
    hi: f64,
    mismatch: bool,
}

/// One line of a chart.
#[derive(Clone, Debug)]
struct Series {
    label: String,
    backend: String,
    color: RGBColor,
    points: Vec<Point>,
}

/// One chart, before drawing.
#[derive(Clone, Debug)]
struct Chart {
    title: String,
    y_desc: String,
    series: Vec<Series>,
    counts: Vec<usize>,
    whiskers: bool,
    note: Option<String>,
}

/// The mark beside a legend entry.
#[derive(Clone, Copy, Debug)]
enum LegendMark {
    Line(RGBColor),
    Ring,
}

/// The legend's entries: one line per backend, one ring per backend with mismatches.
fn legend_entries(chart: &Chart) -> Vec<(String, LegendMark)> {
    let mut out = Vec::new();
    for s in &chart.series {
        out.push((s.label.clone(), LegendMark::Line(s.color)));
        if s.points.iter().any(|p| p.mismatch) {
            out.push((
                format!("{} (mismatch with cpu1)", s.backend),
                LegendMark::Ring,
            ));
        }
    }
    out
}

/// Height of a legend row, pixels.
const LEGEND_ROW: u32 = 24;

/// The canvas: the chart, and the legend below it (one entry a row).
fn canvas_size(chart: &Chart) -> (u32, u32) {
    let rows = legend_entries(chart).len() as u32;
    (
        CHART_SIZE.0,
        CHART_SIZE.1 + if rows > 0 { 16 + rows * LEGEND_ROW } else { 0 },
    )
}

/// The legend, drawn by hand (plotters' own needs font metrics, which an SVG without a font
/// file has only as estimates through the backend).
fn draw_legend<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    entries: &[(String, LegendMark)],
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    if entries.is_empty() {
        return Ok(());
    }
    let style = (FONT_FAMILY, 15).into_font().color(&BLACK);
    let mark_w = 34;
    for (i, (label, mark)) in entries.iter().enumerate() {
        let x = 96;
        let cy = 8 + i as i32 * LEGEND_ROW as i32 + LEGEND_ROW as i32 / 2;
        match mark {
            LegendMark::Line(color) => {
                area.draw(&PathElement::new(
                    vec![(x, cy), (x + mark_w - 8, cy)],
                    color.stroke_width(2),
                ))?;
                area.draw(&Circle::new((x + (mark_w - 8) / 2, cy), 3, color.filled()))?
            }
            LegendMark::Ring => area.draw(&Circle::new(
                (x + (mark_w - 8) / 2, cy),
                7,
                RED.stroke_width(2),
            ))?,
        }
        area.draw(&Text::new(
            label.clone(),
            (x + mark_w, cy),
            style.pos(plotters::style::text_anchor::Pos::new(
                plotters::style::text_anchor::HPos::Left,
                plotters::style::text_anchor::VPos::Center,
            )),
        ))?;
    }
    Ok(())
}

/// The colour of a backend's line by its place in the registry, so that a backend keeps its
/// colour across charts (red is kept for mismatch marks); a name the registry lacks takes one
/// of the others by its place in the chart.
fn color_of(backend: &str, index: usize) -> RGBColor {
    const BY_REGISTRY: [RGBColor; 8] = [
        RGBColor(60, 60, 60),
        RGBColor(31, 119, 180),
        RGBColor(44, 160, 44),
        RGBColor(255, 127, 14),
        RGBColor(148, 103, 189),
        RGBColor(140, 86, 75),
        RGBColor(227, 119, 194),
        RGBColor(23, 190, 207),
    ];
    match crate::backends::ALL.iter().position(|b| b.name == backend) {
        Some(i) if i < BY_REGISTRY.len() => BY_REGISTRY[i],
        _ => {
            let more = &BY_REGISTRY[crate::backends::ALL.len().min(4)..];
            more[index % more.len()]
        }
    }
}

/// `s`, cut to `max` characters with an ellipsis.
pub(crate) fn truncate(s: &str, max: usize) -> String {
    if s.chars().count() <= max {
        s.to_string()
    } else {
        format!("{}…", s.chars().take(max - 1).collect::<String>())
    }
}

/// What a chart plots of a summary: (value, whisker low, whisker high).
type Metric = dyn Fn(&Summary) -> Option<(f64, f64, f64)>;

fn charts(rows: &[RawRow], summaries: &[Summary], agreement: &[AgreementRow]) -> Vec<Chart> {
    let counts = stats::counts(rows);
    let backends = stats::backends(rows);
    let (w, h) = rows.first().map(|r| (r.width, r.height)).unwrap_or((0, 0));
    let mismatch = |b: &str, n: usize| {
        agreement
            .iter()
            .any(|a| a.backend == b && a.n == n && !a.ok)
    };
    let series = |value: &Metric| -> Vec<Series> {
        backends
            .iter()
            .enumerate()
            .map(|(i, b)| {
                let mine: Vec<&Summary> = summaries.iter().filter(|s| &s.backend == b).collect();
                let device = mine.first().map(|s| s.device.as_str()).unwrap_or("");
                Series {
                    label: format!("{b}: {}", truncate(device, 100)),
                    backend: b.clone(),
                    color: color_of(b, i),
                    points: mine
                        .iter()
                        .filter_map(|s| {
                            let (y, lo, hi) = value(s)?;
                            (y.is_finite() && y > 0.0).then_some(Point {
                                n: s.n,
                                y,
                                lo,
                                hi,
                                mismatch: mismatch(b, s.n),
                            })
                        })
                        .collect(),
                }
            })
            .collect()
    };
    let has_base = backends.iter().any(|b| b == stats::baseline());
    vec![
        Chart {
            title: format!("Frames per second, paper-N at {w}x{h}"),
            y_desc: "frames per second (median frame)".into(),
            series: series(&|s| Some((s.fps, s.fps, s.fps))),
            counts: counts.clone(),
            whiskers: false,
            note: None,
        },
        Chart {
            title: format!("Frame time, paper-N at {w}x{h}"),
            y_desc: "frame time, ms (median; whiskers min-max)".into(),
            series: series(&|s| Some((s.median_ms, s.min_ms, s.max_ms))),
            counts: counts.clone(),
            whiskers: true,
            note: None,
        },
        Chart {
            title: format!("Speedup over cpu1 (one CPU thread), paper-N at {w}x{h}"),
            y_desc: "speedup vs cpu1 (median frame times)".into(),
            series: series(&|s| s.speedup.map(|v| (v, v, v))),
            counts,
            whiskers: false,
            note: (!has_base).then(|| "no cpu1 rows in raw.csv: no speedups to chart".to_string()),
        },
    ]
}

/// An axis: a linear or log10 transform, its range and its ticks (in transformed units).
struct Axis {
    log: bool,
    range: std::ops::Range<f64>,
    ticks: Vec<f64>,
}

impl Axis {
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

    /// A y axis for positive values.
    fn for_values(values: &[f64]) -> Axis {
        let lo = values.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = values.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        if !(lo.is_finite() && hi.is_finite()) {
            return Axis {
                log: false,
                range: 0.0..1.0,
                ticks: vec![0.0, 0.5, 1.0],
            };
        }
        if hi / lo > 20.0 {
            let (a, b) = (lo.log10(), hi.log10());
            let pad = 0.06 * (b - a);
            let range = (a - pad)..(b + pad);
            let mut ticks = Vec::new();
            let decades = (range.end.ceil() - range.start.floor()) as i32;
            let mantissas: &[f64] = if decades <= 4 {
                &[1.0, 2.0, 5.0]
            } else {
                &[1.0]
            };
            for k in (range.start.floor() as i32)..=(range.end.ceil() as i32) {
                for m in mantissas {
                    let t = (m * 10f64.powi(k)).log10();
                    if range.contains(&t) {
                        ticks.push(t);
                    }
                }
            }
            Axis {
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
            let ticks: Vec<f64> = (0..)
                .map(|i| i as f64 * step)
                .take_while(|t| *t <= top)
                .collect();
            Axis {
                log: false,
                range: 0.0..top,
                ticks,
            }
        }
    }
}

/// A number for a tick label: no more digits than it needs.
pub fn tick_label(v: f64) -> String {
    let a = v.abs();
    if a == 0.0 {
        "0".into()
    } else if !(1e-3..1e5).contains(&a) {
        format!("{v:.0e}")
    } else if a >= 10.0 {
        format!("{}", v.round())
    } else {
        let s = format!("{v:.3}");
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    }
}

/// x position of N: log2(N + 1).
pub(crate) fn x_of(n: usize) -> f64 {
    (n as f64 + 1.0).log2()
}

type DrawResult = Result<(), String>;

fn draw<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, chart: &Chart) -> DrawResult
where
    DB::ErrorType: 'static,
{
    let e = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    root.fill(&WHITE).map_err(e)?;
    let mut values = Vec::new();
    for s in &chart.series {
        for p in &s.points {
            values.extend(
                [p.y, p.lo, p.hi]
                    .into_iter()
                    .filter(|v| v.is_finite() && *v > 0.0),
            );
        }
    }
    let y = Axis::for_values(&values);
    let (x0, x1) = match (chart.counts.first(), chart.counts.last()) {
        (Some(a), Some(b)) if a != b => (x_of(*a), x_of(*b)),
        (Some(a), _) => (x_of(*a) - 1.0, x_of(*a) + 1.0),
        _ => (0.0, 1.0),
    };
    let pad = 0.04 * (x1 - x0);
    let x_ticks: Vec<f64> = chart.counts.iter().map(|n| x_of(*n)).collect();
    let (chart_area, legend_area) = root.split_vertically(CHART_SIZE.1);
    let mut c = ChartBuilder::on(&chart_area)
        .caption(&chart.title, (FONT_FAMILY, 26))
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
        .map_err(e)?;
    let x_fmt = |x: &f64| format!("{}", (2f64.powf(*x) - 1.0).round() as i64);
    let y_fmt = |t: &f64| tick_label(y.from(*t));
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
        .label_style((FONT_FAMILY, 15))
        .axis_desc_style((FONT_FAMILY, 17))
        .bold_line_style(RGBColor(225, 225, 225))
        .draw()
        .map_err(e)?;
    for s in &chart.series {
        let color = s.color;
        let pts: Vec<(f64, f64)> = s.points.iter().map(|p| (x_of(p.n), y.to(p.y))).collect();
        c.draw_series(LineSeries::new(pts.clone(), color.stroke_width(2)))
            .map_err(e)?;
        c.draw_series(pts.iter().map(|p| Circle::new(*p, 3, color.filled())))
            .map_err(e)?;
        if chart.whiskers {
            for p in &s.points {
                if p.hi > p.lo {
                    let x = x_of(p.n);
                    c.draw_series(std::iter::once(PathElement::new(
                        vec![(x, y.to(p.lo)), (x, y.to(p.hi))],
                        color.stroke_width(1),
                    )))
                    .map_err(e)?;
                }
            }
        }
        let bad: Vec<(f64, f64)> = s
            .points
            .iter()
            .filter(|p| p.mismatch)
            .map(|p| (x_of(p.n), y.to(p.y)))
            .collect();
        if !bad.is_empty() {
            c.draw_series(
                bad.into_iter()
                    .map(|p| Circle::new(p, 8, RED.stroke_width(2))),
            )
            .map_err(e)?;
        }
    }
    draw_legend(&legend_area, &legend_entries(chart)).map_err(e)?;
    if let Some(note) = &chart.note {
        root.draw(&Text::new(
            note.clone(),
            (120, CHART_SIZE.1 as i32 / 2),
            (FONT_FAMILY, 20).into_font().color(&RED),
        ))
        .map_err(e)?;
    }
    root.present().map_err(e)?;
    Ok(())
}

/// A linear f64 coordinate with ticks exactly at given values.
#[derive(Clone, Debug)]
pub(crate) struct Ticked {
    pub(crate) range: std::ops::Range<f64>,
    pub(crate) ticks: Vec<f64>,
}

impl Ranged for Ticked {
    type ValueType = f64;
    type FormatOption = DefaultFormatting;

    fn map(&self, v: &f64, limit: (i32, i32)) -> i32 {
        let span = self.range.end - self.range.start;
        let f = if span > 0.0 {
            (v - self.range.start) / span
        } else {
            0.5
        };
        limit.0 + ((limit.1 - limit.0) as f64 * f + 1e-3).floor() as i32
    }

    fn key_points<H: KeyPointHint>(&self, _hint: H) -> Vec<f64> {
        self.ticks.clone()
    }

    fn range(&self) -> std::ops::Range<f64> {
        self.range.clone()
    }
}

mod text {
    use plotters::prelude::DrawingBackend;
    use plotters_backend::{
        BackendColor, BackendCoord, BackendStyle, BackendTextStyle, DrawingErrorKind,
    };

    /// A drawing backend that forwards to another and, where no font is loaded, estimates text
    /// sizes (0.55 em a character) instead of measuring them, so that SVGs can be laid out
    /// without a font file.
    pub struct EstimatedText<DB> {
        inner: DB,
        estimate: bool,
    }

    impl<DB: DrawingBackend> EstimatedText<DB> {
        /// Wrap a backend; `estimate` where no font is loaded.
        pub fn new(inner: DB, estimate: bool) -> Self {
            EstimatedText { inner, estimate }
        }
    }

    impl<DB: DrawingBackend> DrawingBackend for EstimatedText<DB> {
        type ErrorType = DB::ErrorType;
        fn get_size(&self) -> (u32, u32) {
            self.inner.get_size()
        }
        fn ensure_prepared(&mut self) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
            self.inner.ensure_prepared()
        }
        fn present(&mut self) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
            self.inner.present()
        }
        fn draw_pixel(
            &mut self,
            p: BackendCoord,
            c: BackendColor,
        ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
            self.inner.draw_pixel(p, c)
        }
        fn draw_line<S: BackendStyle>(
            &mut self,
            a: BackendCoord,
            b: BackendCoord,
            s: &S,
        ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
            self.inner.draw_line(a, b, s)
        }
        fn draw_rect<S: BackendStyle>(
            &mut self,
            a: BackendCoord,
            b: BackendCoord,
            s: &S,
            fill: bool,
        ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
            self.inner.draw_rect(a, b, s, fill)
        }
        fn draw_path<S: BackendStyle, I: IntoIterator<Item = BackendCoord>>(
            &mut self,
            path: I,
            s: &S,
        ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
            self.inner.draw_path(path, s)
        }
        fn draw_circle<S: BackendStyle>(
            &mut self,
            c: BackendCoord,
            r: u32,
            s: &S,
            fill: bool,
        ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
            self.inner.draw_circle(c, r, s, fill)
        }
        fn fill_polygon<S: BackendStyle, I: IntoIterator<Item = BackendCoord>>(
            &mut self,
            vert: I,
            s: &S,
        ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
            self.inner.fill_polygon(vert, s)
        }
        fn draw_text<T: BackendTextStyle>(
            &mut self,
            text: &str,
            style: &T,
            pos: BackendCoord,
        ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
            self.inner.draw_text(text, style, pos)
        }
        fn estimate_text_size<T: BackendTextStyle>(
            &self,
            text: &str,
            style: &T,
        ) -> Result<(u32, u32), DrawingErrorKind<Self::ErrorType>> {
            if self.estimate {
                let em = style.size() / 1.24;
                Ok(((text.chars().count() as f64 * 0.55 * em) as u32, em as u32))
            } else {
                self.inner.estimate_text_size(text, style)
            }
        }
        fn blit_bitmap(
            &mut self,
            pos: BackendCoord,
            (w, h): (u32, u32),
            src: &[u8],
        ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
            self.inner.blit_bitmap(pos, (w, h), src)
        }
    }
}

/// Draw one chart into an SVG file (written beside, then renamed).
fn write_svg(path: &Path, chart: &Chart, have_font: bool) -> Result<(), BenchError> {
    let mut text = String::new();
    {
        let backend = EstimatedText::new(
            SVGBackend::with_string(&mut text, canvas_size(chart)),
            !have_font,
        );
        draw(&backend.into_drawing_area(), chart).map_err(|msg| BenchError::Plot {
            path: path.to_path_buf(),
            msg,
        })?;
    }
    crate::write_atomic(path, text.as_bytes())
}

/// Draw one chart into a PNG file (written beside, then renamed).
fn write_png(path: &Path, chart: &Chart) -> Result<(), BenchError> {
    let (w, h) = canvas_size(chart);
    let mut buf = vec![0u8; w as usize * h as usize * 3];
    let plot_err = |msg: String| BenchError::Plot {
        path: path.to_path_buf(),
        msg,
    };
    {
        let backend = BitMapBackend::with_buffer(&mut buf, (w, h));
        draw(&backend.into_drawing_area(), chart).map_err(plot_err)?;
    }
    let png = fbs_core::output::encode_png_rgb(w, h, &buf).map_err(plot_err)?;
    crate::write_atomic(path, &png)
}

/// `fbs-bench plot DIR`: read `DIR/raw.csv` and `DIR/agreement.csv` (if present), write
/// `fps`, `frame_time` and `speedup` as `.svg` and `.png` into DIR.
pub fn plot(dir: &Path) -> Result<Plotted, BenchError> {
    let raw_path = dir.join("raw.csv");
    let rows = csv::read_raw(&raw_path)?;
    if rows.is_empty() {
        return Err(BenchError::Csv {
            path: raw_path,
            line: 2,
            msg: "no rows: nothing to chart".into(),
        });
    }
    let agreement_path = dir.join("agreement.csv");
    let agreement = if agreement_path.exists() {
        csv::read_agreement(&agreement_path)?
    } else {
        Vec::new()
    };
    let summaries = stats::summarise(&rows);
    let mut out = Plotted {
        mismatches: agreement.iter().filter(|a| !a.ok).cloned().collect(),
        ..Plotted::default()
    };
    let font = font();
    match font {
        Ok(p) => out.font = Some(p.clone()),
        Err(why) => out
            .warnings
            .push(format!("PNG charts skipped, SVG only: {why}")),
    }
    if !stats::backends(&rows)
        .iter()
        .any(|b| b == stats::baseline())
    {
        out.warnings
            .push("raw.csv has no cpu1 rows: the speedup chart is empty".into());
    }
    for (name, chart) in CHARTS.iter().zip(charts(&rows, &summaries, &agreement)) {
        let svg = dir.join(format!("{name}.svg"));
        write_svg(&svg, &chart, font.is_ok())?;
        out.files.push(svg);
        if font.is_ok() {
            let png = dir.join(format!("{name}.png"));
            write_png(&png, &chart)?;
            out.files.push(png);
        }
    }
    for w in &out.warnings {
        eprintln!("fbs-bench: warning: {w}");
    }
    for m in &out.mismatches {
        eprintln!(
            "fbs-bench: marked as mismatch: {} paper-{} ({} pixels, {:.3} % differ from cpu1)",
            m.backend,
            m.n,
            m.pixels_differing,
            100.0 * m.fraction
        );
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn labels() {
        assert_eq!(tick_label(0.0), "0");
        assert_eq!(tick_label(2.5), "2.5");
        assert_eq!(tick_label(20.0), "20");
        assert_eq!(tick_label(0.05), "0.05");
        assert_eq!(x_of(0), 0.0);
        assert_eq!(x_of(1023), 10.0);
    }

    #[test]
    fn axes() {
        let lin = Axis::for_values(&[1.0, 5.0]);
        assert!(!lin.log && lin.range.start == 0.0 && lin.ticks.len() >= 3);
        let log = Axis::for_values(&[1.0, 500.0]);
        assert!(log.log && log.ticks.contains(&0.0) && log.ticks.contains(&2.0));
    }
}
