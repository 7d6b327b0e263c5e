//! Image agreement: a backend's frame against `cpu1`'s frame of the same N.
//!
//! Equal [`Frame::image_hash`]es mean equal images; otherwise the frames are compared pixel
//! by pixel, so that a backend that draws something else is flagged, not silently charted.

use fbs_core::Frame;

use crate::csv::AgreementRow;

/// A colour channel may differ by this much (in 1/255) before the pixel counts as differing.
pub const COLOUR_TOLERANCE: u8 = 2;

/// The largest fraction of differing pixels that still counts as agreeing (0.5 %).
pub const MAX_FRACTION: f64 = 0.005;

/// Compare `other` with `reference`: pixels whose colour differs by more than
/// [`COLOUR_TOLERANCE`] in any channel, or that one frame hits and the other misses, and the
/// largest depth difference where both hit. Frames of different sizes differ everywhere.
pub fn compare(backend: &str, n: usize, reference: &Frame, other: &Frame) -> AgreementRow {
    let pixels = reference.rgba.len().max(other.rgba.len()).max(1);
    if reference.width != other.width
        || reference.height != other.height
        || reference.rgba.len() != other.rgba.len()
        || reference.depth.len() != other.depth.len()
    {
        return AgreementRow {
            backend: backend.into(),
            n,
            pixels_differing: pixels as u64,
            fraction: 1.0,
            max_depth_diff: None,
            ok: false,
        };
    }
    let mut differing = 0u64;
    let mut max_depth: Option<f64> = None;
    for i in 0..reference.rgba.len() {
        let (a, b) = (reference.rgba[i], other.rgba[i]);
        let colour = a
            .iter()
            .zip(&b)
            .any(|(x, y)| x.abs_diff(*y) > COLOUR_TOLERANCE);
        let (da, db) = (reference.depth[i], other.depth[i]);
        let mask = da.is_nan() != db.is_nan();
        if colour || mask {
            differing += 1;
        }
        if !da.is_nan() && !db.is_nan() {
            let d = (da as f64 - db as f64).abs();
            max_depth = Some(max_depth.map_or(d, |m: f64| m.max(d)));
        }
    }
    let fraction = differing as f64 / pixels as f64;
    AgreementRow {
        backend: backend.into(),
        n,
        pixels_differing: differing,
        fraction,
        max_depth_diff: max_depth,
        ok: fraction <= MAX_FRACTION,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_differences() {
        let mut a = Frame::empty(4, 2, [0, 0, 0, 255]);
        a.depth[0] = 0.5;
        a.rgba[0] = [100, 100, 100, 255];
        let mut b = a.clone();
        let same = compare("x", 1, &a, &b);
        assert_eq!(same.pixels_differing, 0);
        assert_eq!(same.max_depth_diff, Some(0.0));
        assert!(same.ok);
        b.rgba[0] = [102, 100, 100, 255]; // within tolerance
        b.depth[0] = 0.25;
        b.depth[1] = 0.1; // hit where a misses
        let d = compare("x", 1, &a, &b);
        assert_eq!(d.pixels_differing, 1);
        assert_eq!(d.max_depth_diff, Some(0.25));
        assert_eq!(d.fraction, 1.0 / 8.0);
        assert!(!d.ok);
        let c = compare("x", 1, &a, &Frame::empty(2, 2, [0; 4]));
        assert_eq!(c.fraction, 1.0);
    }
}
