//! Medians, percentiles and the per-(backend, N) summary of `raw.csv`.

use crate::csv::RawRow;

/// The baseline of the speedups.
pub fn baseline() -> &'static str {
    crate::backends::baseline().name
}

/// The p-th quantile (0 <= p <= 1) of sorted values, linearly interpolated between order
/// statistics (the "type 7" rule of R and NumPy). NaN for no values.
pub fn quantile(sorted: &[f64], p: f64) -> f64 {
    match sorted.len() {
        0 => f64::NAN,
        1 => sorted[0],
        n => {
            let h = p.clamp(0.0, 1.0) * (n - 1) as f64;
            let lo = h.floor() as usize;
            let hi = (lo + 1).min(n - 1);
            sorted[lo] + (h - lo as f64) * (sorted[hi] - sorted[lo])
        }
    }
}

/// The median.
pub fn median(values: &[f64]) -> f64 {
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    quantile(&v, 0.5)
}

/// The summary of one (backend, N).
#[derive(Clone, Debug, PartialEq)]
pub struct Summary {
    /// Registry name of the backend.
    pub backend: String,
    /// Its device.
    pub device: String,
    /// Number of perturbations.
    pub n: usize,
    /// Image size.
    pub width: u32,
    /// Image size.
    pub height: u32,
    /// Timed frames.
    pub frames: usize,
    /// Median wall time, ms.
    pub median_ms: f64,
    /// Fastest frame, ms.
    pub min_ms: f64,
    /// Slowest frame, ms.
    pub max_ms: f64,
    /// 10th percentile, ms.
    pub p10_ms: f64,
    /// 90th percentile, ms.
    pub p90_ms: f64,
    /// Median GPU time, ms, where the backend measures it.
    pub median_gpu_ms: Option<f64>,
    /// Hit pixels of the first timed frame.
    pub hit_pixels: u64,
    /// Cell tests of the first timed frame.
    pub cell_tests: u64,
    /// Whether every timed frame had the same image hash.
    pub stable_image: bool,
    /// The image hash of the first timed frame.
    pub image_hash: u64,
    /// Frames per second at the median: 1000 / median_ms.
    pub fps: f64,
    /// Median wall time of `cpu1` at this N over this backend's (`None` without `cpu1`).
    pub speedup: Option<f64>,
}

/// The backends of a set of rows, in order of first appearance.
pub fn backends(rows: &[RawRow]) -> Vec<String> {
    let mut out: Vec<String> = Vec::new();
    for r in rows {
        if !out.contains(&r.backend) {
            out.push(r.backend.clone());
        }
    }
    out
}

/// The distinct N of a set of rows, ascending.
pub fn counts(rows: &[RawRow]) -> Vec<usize> {
    let mut n: Vec<usize> = rows.iter().map(|r| r.n).collect();
    n.sort_unstable();
    n.dedup();
    n
}

/// Summarise rows per (backend, N): backends in order of first appearance, N ascending.
pub fn summarise(rows: &[RawRow]) -> Vec<Summary> {
    let mut out = Vec::new();
    for b in backends(rows) {
        for n in counts(rows) {
            let group: Vec<&RawRow> = rows.iter().filter(|r| r.backend == b && r.n == n).collect();
            let Some(first) = group.first() else { continue };
            let mut wall: Vec<f64> = group.iter().map(|r| r.wall_ms).collect();
            wall.sort_by(f64::total_cmp);
            let gpu: Vec<f64> = group.iter().filter_map(|r| r.gpu_ms).collect();
            let median_ms = quantile(&wall, 0.5);
            out.push(Summary {
                backend: b.clone(),
                device: first.device.clone(),
                n,
                width: first.width,
                height: first.height,
                frames: group.len(),
                median_ms,
                min_ms: wall[0],
                max_ms: wall[wall.len() - 1],
                p10_ms: quantile(&wall, 0.1),
                p90_ms: quantile(&wall, 0.9),
                median_gpu_ms: (!gpu.is_empty()).then(|| median(&gpu)),
                hit_pixels: first.hit_pixels,
                cell_tests: first.cell_tests,
                stable_image: group.iter().all(|r| r.image_hash == first.image_hash),
                image_hash: first.image_hash,
                fps: if median_ms > 0.0 {
                    1e3 / median_ms
                } else {
                    f64::INFINITY
                },
                speedup: None,
            });
        }
    }
    let base: Vec<(usize, f64)> = out
        .iter()
        .filter(|s| s.backend == baseline())
        .map(|s| (s.n, s.median_ms))
        .collect();
    for s in &mut out {
        s.speedup = base.iter().find(|(n, _)| *n == s.n).map(|(_, m)| {
            if s.median_ms > 0.0 {
                m / s.median_ms
            } else {
                f64::INFINITY
            }
        });
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles() {
        let v = [1.0, 2.0, 3.0, 4.0, 5.0];
        assert_eq!(quantile(&v, 0.5), 3.0);
        assert_eq!(quantile(&v, 0.0), 1.0);
        assert_eq!(quantile(&v, 1.0), 5.0);
        assert!((quantile(&v, 0.1) - 1.4).abs() < 1e-12);
        assert_eq!(median(&[4.0, 1.0]), 2.5);
        assert!(quantile(&[], 0.5).is_nan());
    }
}
