//! The run's `README.md` and the summary tables.

use std::fmt::Write as _;

use crate::agree::{COLOUR_TOLERANCE, MAX_FRACTION};
use crate::paper::Run;
use crate::plot::Plotted;
use crate::stats::{self, baseline, Summary};
use crate::BenchError;

fn ms(v: f64) -> String {
    if v >= 100.0 {
        format!("{v:.1}")
    } else if v >= 1.0 {
        format!("{v:.2}")
    } else {
        format!("{v:.3}")
    }
}

fn find<'a>(s: &'a [Summary], b: &str, n: usize) -> Option<&'a Summary> {
    s.iter().find(|x| x.backend == b && x.n == n)
}

/// A pivot table, one row per N and one column per backend.
pub fn pivot(summaries: &[Summary], cell: impl Fn(&Summary) -> String) -> String {
    let mut backends: Vec<&str> = Vec::new();
    for s in summaries {
        if !backends.contains(&s.backend.as_str()) {
            backends.push(&s.backend);
        }
    }
    let mut counts: Vec<usize> = summaries.iter().map(|s| s.n).collect();
    counts.sort_unstable();
    counts.dedup();
    let mut t = format!(
        "| N | {} |\n|---:|{}\n",
        backends.join(" | "),
        "---:|".repeat(backends.len())
    );
    for n in counts {
        let cells: Vec<String> = backends
            .iter()
            .map(|b| {
                find(summaries, b, n)
                    .map(&cell)
                    .unwrap_or_else(|| "–".into())
            })
            .collect();
        let _ = writeln!(t, "| {n} | {} |", cells.join(" | "));
    }
    t
}

/// The summary tables: median wall ms, fps and speedup vs cpu1 per N and backend.
pub fn summary_tables(summaries: &[Summary]) -> String {
    let mut s = String::new();
    s.push_str("Median wall time per frame, ms (FrameStats::frame_ms):\n\n");
    s.push_str(&pivot(summaries, |x| ms(x.median_ms)));
    s.push_str("\nFrames per second (1000 / median ms):\n\n");
    s.push_str(&pivot(summaries, |x| format!("{:.1}", x.fps)));
    if summaries.iter().any(|x| x.backend == baseline()) {
        s.push_str("\nSpeedup vs cpu1 (median cpu1 ms / median ms):\n\n");
        s.push_str(&pivot(summaries, |x| {
            x.speedup
                .map(|v| format!("{v:.2}"))
                .unwrap_or_else(|| "–".into())
        }));
    }
    s
}

/// The detailed table: spread, GPU time, counters.
pub fn detail_table(summaries: &[Summary]) -> String {
    let mut t = String::from(
        "| backend | N | frames | median ms | min ms | max ms | p10 ms | p90 ms | median gpu ms | fps | speedup | hit pixels | cell tests | same image every frame |\n\
         |---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|\n",
    );
    for x in summaries {
        let _ = writeln!(
            t,
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {:.1} | {} | {} | {} | {} |",
            x.backend,
            x.n,
            x.frames,
            ms(x.median_ms),
            ms(x.min_ms),
            ms(x.max_ms),
            ms(x.p10_ms),
            ms(x.p90_ms),
            x.median_gpu_ms.map(ms).unwrap_or_else(|| "–".into()),
            x.fps,
            x.speedup
                .map(|v| format!("{v:.2}"))
                .unwrap_or_else(|| "–".into()),
            x.hit_pixels,
            x.cell_tests,
            if x.stable_image { "yes" } else { "no" },
        );
    }
    t
}

/// The text of the run's README.md.
pub fn readme(run: &Run, plotted: Option<&Plotted>) -> String {
    let summaries = stats::summarise(&run.rows);
    let mut r = String::new();
    let _ = writeln!(
        r,
        "# fbs-bench paper: {}x{}, {}\n",
        run.width,
        run.height,
        run.started.date()
    );
    r.push_str(
        "The paper's figures 2-4 (frames per second, average frame time, speedup over a CPU) regenerated \
         on this machine: the built-in scene `paper-N` (fbs_core::builtin::paper) for each N, on each backend, \
         with the default orthographic camera. `cpu1` (one CPU thread) is the baseline of the speedups, \
         as the Intel E8400 is in the paper. Times are `FrameStats::frame_ms`, the backend's wall time for a \
         frame (ray casting and shading, without scene loading); GPU time (`gpu_ms`) is shown where the \
         backend measures it. The paper does not give its image size.\n\n",
    );
    r.push_str("## Run\n\n");
    let _ = writeln!(r, "- command: `{}`", run.command_line);
    let _ = writeln!(
        r,
        "- git revision: {}",
        run.git
            .as_ref()
            .map(|g| g.to_string())
            .unwrap_or_else(|| "unknown (not a git tree)".into())
    );
    let _ = writeln!(
        r,
        "- date: {} (run took {:.1} s)",
        run.started.iso(),
        run.elapsed_s
    );
    let _ = writeln!(r, "- CPU: {} ({} logical CPUs)", run.cpu_model, run.threads);
    if let (Some(a), Some(b)) = &run.load {
        let _ = writeln!(
            r,
            "- load average (1, 5, 15 min): {a} at the start, {b} at the end"
        );
    }
    let _ = writeln!(
        r,
        "- image: {}x{}, {} warm-up + {} timed frames per backend and N",
        run.width, run.height, run.warmup, run.frames
    );
    let _ = writeln!(
        r,
        "- versions: fbs {} (fbs-bench, fbs-core, fbs-cpu), {}",
        crate::meta::FBS_VERSION,
        crate::meta::RUSTC_VERSION
    );
    r.push_str("\nBackends:\n\n| backend | device |\n|---|---|\n");
    for (name, device) in &run.ran {
        let _ = writeln!(r, "| {name} | {device} |");
    }
    for s in &run.skipped {
        let _ = writeln!(r, "| {} | skipped: {} |", s.name, s.reason);
    }
    if !run.failures.is_empty() {
        r.push_str("\nFailed (no rows recorded):\n\n");
        for f in &run.failures {
            let _ = writeln!(r, "- {} on paper-{}: {}", f.backend, f.n, f.message);
        }
    }
    r.push_str("\n## Summary\n\n");
    r.push_str(&summary_tables(&summaries));
    r.push_str("\n## Agreement with cpu1\n\n");
    if run.ran.iter().any(|(n, _)| n == baseline()) {
        let _ = writeln!(
            r,
            "Each backend's last timed frame against cpu1's for the same N (agreement.csv): a pixel differs \
             when a colour channel differs by more than {COLOUR_TOLERANCE}/255 or one frame hits where the \
             other misses; a point agrees when at most {} % of the pixels differ.\n",
            100.0 * MAX_FRACTION
        );
        let bad: Vec<_> = run.agreement.iter().filter(|a| !a.ok).collect();
        if run.agreement.is_empty() {
            r.push_str("No other backend ran.\n");
        } else if bad.is_empty() {
            let worst = run.agreement.iter().map(|a| a.fraction).fold(0.0, f64::max);
            let depth = run
                .agreement
                .iter()
                .filter_map(|a| a.max_depth_diff)
                .fold(0.0, f64::max);
            let _ = writeln!(
                r,
                "Every backend agrees at every N (at most {:.4} % of pixels differ; largest depth difference {depth:.2e}).",
                100.0 * worst
            );
        } else {
            r.push_str("**Mismatches** (marked with red rings in the charts):\n\n| backend | N | pixels differing | fraction | max depth diff |\n|---|---:|---:|---:|---:|\n");
            for a in bad {
                let _ = writeln!(
                    r,
                    "| {} | {} | {} | {:.3} % | {} |",
                    a.backend,
                    a.n,
                    a.pixels_differing,
                    100.0 * a.fraction,
                    a.max_depth_diff
                        .map(|d| format!("{d:.2e}"))
                        .unwrap_or_else(|| "–".into())
                );
            }
        }
    } else {
        let _ = writeln!(
            r,
            "{} did not run: no images to compare against.",
            baseline()
        );
    }
    r.push_str("\n## Charts\n\n");
    match plotted {
        Some(p) => {
            r.push_str(
                "x: number of perturbation functions N, on a log scale of N + 1 (so that N = 0 appears), ticks \
                 labelled with N. y: log scale where the values span more than a factor of 20, else linear from 0.\n\n",
            );
            for name in crate::plot::CHARTS {
                let png = format!("{name}.png");
                if p.files.iter().any(|f| f.ends_with(&png)) {
                    let _ = writeln!(r, "![{name}]({png})\n");
                } else {
                    let _ = writeln!(r, "![{name}]({name}.svg)\n");
                }
            }
            for w in &p.warnings {
                let _ = writeln!(r, "- warning: {w}");
            }
        }
        None => r.push_str("Not drawn; run `cargo run --release -p fbs-bench -- plot DIR`.\n"),
    }
    r.push_str("\n## Details\n\n");
    r.push_str(&detail_table(&summaries));
    r.push_str(
        "\nFiles: `raw.csv` (one row per timed frame: backend, device, n, width, height, frame, wall_ms, \
         gpu_ms, hit_pixels, cell_tests, image_hash), `agreement.csv` (backend, n, pixels_differing, \
         fraction, max_depth_diff, ok), the charts as SVG and PNG. Redraw the charts with \
         `cargo run --release -p fbs-bench -- plot DIR`.\n",
    );
    r
}

/// Write `README.md` into the run's folder.
pub fn write_readme(run: &Run, plotted: Option<&Plotted>) -> Result<(), BenchError> {
    crate::write_atomic(&run.dir.join("README.md"), readme(run, plotted).as_bytes())
}
