//! Comparing a backend's frame with the reference, and reporting failures with images.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use fbs_core::glam::{DVec3, Vec3};
use fbs_core::Frame;

use crate::reference::Reference;

/// The arithmetic a backend computes in; it selects the tolerances.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Precision {
    /// Single precision (GPU backends).
    F32,
    /// Double precision.
    F64,
}

/// What the suite accepts for one case. See the crate documentation for the rationale.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Tolerances {
    /// Largest accepted depth error (scene units): 1e-4 (F32) or 1e-5 (F64), or the view's
    /// epsilon where that is larger. The f32 rounding of the stored depth comes on top.
    pub depth: f64,
    /// Largest accepted angle between normals, degrees (0.5).
    pub normal_deg: f64,
    /// Largest accepted difference per colour channel, in 8-bit steps (2).
    pub colour_step: u8,
    /// Smallest accepted fraction of pixels whose colours agree (0.995).
    pub colour_fraction: f64,
    /// The scale δ of the near-tangent test ([`Reference::near_tangent`]): max(10 ε, 1e-6) for
    /// F64, max(10 ε, 1e-4) for F32.
    pub tangent_delta: f64,
    /// Hits closer than this to a change of the active operand (a CSG edge, the rim of a cut
    /// face) have an ill-defined normal: twice the depth tolerance.
    pub edge_delta: f64,
}

impl Tolerances {
    /// The tolerances for a precision and a view's epsilon.
    pub fn new(precision: Precision, epsilon: f64) -> Self {
        let (depth, floor) = match precision {
            Precision::F32 => (1e-4, 1e-4),
            Precision::F64 => (1e-5, 1e-6),
        };
        let depth = f64::max(depth, epsilon);
        Tolerances {
            depth,
            normal_deg: 0.5,
            colour_step: 2,
            colour_fraction: 0.995,
            tangent_delta: f64::max(10.0 * epsilon, floor),
            edge_delta: 2.0 * depth,
        }
    }
}

/// How one pixel compared.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PixelStatus {
    /// Agrees.
    Ok,
    /// Differs, but the reference is ill-defined there (near-tangent or an edge).
    Excused,
    /// The backend hits where the reference misses.
    ExtraHit,
    /// The backend misses where the reference hits.
    MissingHit,
    /// Depth beyond tolerance.
    Depth,
    /// Normal beyond tolerance (or not a unit vector, or not NaN on a miss).
    Normal,
    /// Only the colour differs beyond tolerance.
    Colour,
}

/// One differing pixel, for the failure message.
#[derive(Clone, Debug, PartialEq)]
pub struct PixelIssue {
    /// Row (0 at the top).
    pub row: u32,
    /// Column (0 at the left).
    pub col: u32,
    /// Size of the error (depth units, degrees, colour steps; 1 for mask errors).
    pub error: f64,
    /// The backend's value.
    pub backend: String,
    /// The reference's value.
    pub reference: String,
}

/// The outcome of comparing one frame with the reference.
#[derive(Clone, Debug, Default)]
pub struct Comparison {
    /// Pixels in the image.
    pub pixels: usize,
    /// Pixels the reference hits.
    pub reference_hits: usize,
    /// Pixels the backend hits.
    pub backend_hits: usize,
    /// Structural problems (size, NaN conventions).
    pub malformed: Vec<String>,
    /// Hit-mask differences not excused.
    pub mask: Vec<PixelIssue>,
    /// Depth errors not excused.
    pub depth: Vec<PixelIssue>,
    /// Normal errors not excused.
    pub normal: Vec<PixelIssue>,
    /// Colour differences (pixels not otherwise excused), worst first.
    pub colour: Vec<PixelIssue>,
    /// Colour differences accepted (`floor((1 - colour_fraction) · pixels)`).
    pub colour_allowed: usize,
    /// Mask differences excused as near-tangent.
    pub excused_mask: usize,
    /// Depth errors excused as near-tangent.
    pub excused_depth: usize,
    /// Normal errors excused as near-tangent.
    pub excused_normal_tangent: usize,
    /// Normal errors excused at CSG edges or cut-face rims.
    pub excused_normal_edge: usize,
    /// Pixels excused as near-tangent (for their mask, depth or normal), each counted once.
    pub excused_tangent: usize,
    /// The silhouette pixels of the reference: pixels whose hit status differs from one of
    /// their four neighbours'.
    pub silhouette: usize,
    /// The most pixels that may be excused as near-tangent ([`tangent_cap`]); more fail the
    /// case.
    pub tangent_cap: usize,
    /// Largest depth error over the hits compared (excused pixels left out).
    pub max_depth_error: f64,
    /// Largest normal angle (degrees) over the hits compared (excused pixels left out).
    pub max_normal_deg: f64,
    /// Largest colour difference (8-bit steps) over pixels not excused.
    pub max_colour_step: u8,
    /// Per pixel (row-major).
    pub status: Vec<PixelStatus>,
}

impl Comparison {
    /// Whether the frame fails the case.
    pub fn failed(&self) -> bool {
        !self.malformed.is_empty()
            || !self.mask.is_empty()
            || !self.depth.is_empty()
            || !self.normal.is_empty()
            || self.colour.len() > self.colour_allowed
            || self.excused_tangent > self.tangent_cap
    }

    fn finish(&mut self) {
        for list in [
            &mut self.mask,
            &mut self.depth,
            &mut self.normal,
            &mut self.colour,
        ] {
            list.sort_by(|a, b| b.error.total_cmp(&a.error));
        }
    }

    /// Counts in one line.
    pub fn summary(&self) -> String {
        format!(
            "{} pixels, reference hits {}, backend hits {}; mask errors {} (+{} excused near-tangent); \
             depth errors {} (+{} excused, max {:.3e}); normal errors {} (+{} near-tangent, +{} edges excused, max {:.4}°); \
             colour differences {} (allowed {}, max {} steps); near-tangent pixels excused {} (at most {}: {} silhouette pixels)",
            self.pixels,
            self.reference_hits,
            self.backend_hits,
            self.mask.len(),
            self.excused_mask,
            self.depth.len(),
            self.excused_depth,
            self.max_depth_error,
            self.normal.len(),
            self.excused_normal_tangent,
            self.excused_normal_edge,
            self.max_normal_deg,
            self.colour.len(),
            self.colour_allowed,
            self.max_colour_step,
            self.excused_tangent,
            self.tangent_cap,
            self.silhouette,
        )
    }
}

/// Share of the reference's silhouette pixels that may be excused as near-tangent.
pub const TANGENT_SHARE: f64 = 0.1;
/// Near-tangent pixels excused in any case, however short its silhouette.
pub const TANGENT_FLOOR: usize = 8;

/// The most pixels of a case that may be excused as near-tangent: `TANGENT_FLOOR` or a
/// `TANGENT_SHARE` of the reference's silhouette pixels, whichever is larger. The near-tangent
/// band is about 2δ wide along the silhouettes, under a pixel, so a backend exact to within δ
/// differs on a few of the pixels the silhouettes cross; a backend that misses a band of
/// silhouette pixels differs on most of them.
pub fn tangent_cap(silhouette: usize) -> usize {
    TANGENT_FLOOR.max((TANGENT_SHARE * silhouette as f64).ceil() as usize)
}

/// The silhouette pixels of a reference frame: those whose hit status differs from one of
/// their four neighbours' (on both sides of the silhouette).
pub fn silhouette_pixels(reference: &Reference) -> usize {
    let v = reference.view();
    let (w, h) = (v.width as usize, v.height as usize);
    let hit = |r: usize, c: usize| reference.pixels[r * w + c].is_some();
    let mut n = 0;
    for r in 0..h {
        for c in 0..w {
            let me = hit(r, c);
            let differs = (r > 0 && hit(r - 1, c) != me)
                || (r + 1 < h && hit(r + 1, c) != me)
                || (c > 0 && hit(r, c - 1) != me)
                || (c + 1 < w && hit(r, c + 1) != me);
            n += differs as usize;
        }
    }
    n
}

fn fmt_hit(depth: f64, normal: DVec3) -> String {
    if depth.is_nan() {
        "miss".into()
    } else {
        format!(
            "t={depth:.7} n=({:.5}, {:.5}, {:.5})",
            normal[0], normal[1], normal[2]
        )
    }
}

fn angle_deg(a: DVec3, b: DVec3) -> f64 {
    let c = a.dot(b) / (a.length() * b.length());
    c.clamp(-1.0, 1.0).acos().to_degrees()
}

/// Compare a backend's frame with the reference under the given tolerances.
pub fn compare(reference: &Reference, frame: &Frame, tol: &Tolerances) -> Comparison {
    let view = reference.view();
    let n = view.pixels();
    let mut c = Comparison {
        pixels: n,
        reference_hits: reference.frame.count_hits() as usize,
        colour_allowed: ((1.0 - tol.colour_fraction) * n as f64 + 1e-9).floor() as usize,
        status: vec![PixelStatus::Ok; n],
        ..Comparison::default()
    };
    if frame.width != view.width || frame.height != view.height {
        c.malformed.push(format!(
            "frame is {}x{}, the view {}x{}",
            frame.width, frame.height, view.width, view.height
        ));
    }
    if frame.depth.len() != n || frame.normals.len() != n || frame.rgba.len() != n {
        c.malformed.push(format!(
            "frame buffers hold {} depths, {} normals, {} colours for {} pixels",
            frame.depth.len(),
            frame.normals.len(),
            frame.rgba.len(),
            n
        ));
        return c;
    }
    c.backend_hits = frame.count_hits() as usize;
    c.silhouette = silhouette_pixels(reference);
    c.tangent_cap = tangent_cap(c.silhouette);
    let w = view.width;
    let depth_ulp = 2f64.powi(-23);
    for i in 0..n {
        let (row, col) = (i as u32 / w, i as u32 % w);
        let mut tangent: Option<bool> = None;
        let mut near_tangent =
            || *tangent.get_or_insert_with(|| reference.near_tangent(row, col, tol.tangent_delta));
        let bd = frame.depth[i] as f64;
        let bn = Vec3::from_array(frame.normals[i]).as_dvec3();
        let rh = reference.pixels[i];
        let (rd, rn) = rh.map_or((f64::NAN, DVec3::NAN), |h| (h.t, h.normal));
        let issue = |error: f64| PixelIssue {
            row,
            col,
            error,
            backend: fmt_hit(bd, bn),
            reference: fmt_hit(rd, rn),
        };
        let mut status = PixelStatus::Ok;
        match (rh, bd.is_nan()) {
            (None, true) => {
                if !bn.is_nan_mask().all() {
                    status = PixelStatus::Normal;
                    c.normal.push(PixelIssue {
                        backend: format!("miss with normal {:?}", bn.to_array()),
                        ..issue(f64::INFINITY)
                    });
                }
            }
            (None, false) | (Some(_), true) => {
                if near_tangent() {
                    c.excused_mask += 1;
                    status = PixelStatus::Excused;
                } else {
                    status = if rh.is_none() {
                        PixelStatus::ExtraHit
                    } else {
                        PixelStatus::MissingHit
                    };
                    c.mask.push(issue(1.0));
                }
            }
            (Some(h), false) => {
                let err = (bd - h.t).abs();
                let bad = err > tol.depth + depth_ulp * h.t.abs();
                if bad && near_tangent() {
                    c.excused_depth += 1;
                    status = PixelStatus::Excused;
                } else {
                    c.max_depth_error = c.max_depth_error.max(err);
                    if bad {
                        status = PixelStatus::Depth;
                        c.depth.push(issue(err));
                    }
                }
                let len = bn.length();
                if !(len - 1.0).abs().le(&1e-3) {
                    status = PixelStatus::Normal;
                    c.normal.push(PixelIssue {
                        backend: format!("normal {:?} of length {len}", bn.to_array()),
                        ..issue(f64::INFINITY)
                    });
                } else if h.normal.is_finite() {
                    let a = angle_deg(bn, h.normal);
                    let bad = a > tol.normal_deg;
                    if bad && h.edge_distance < tol.edge_delta {
                        c.excused_normal_edge += 1;
                        status = PixelStatus::Excused;
                    } else if bad && near_tangent() {
                        c.excused_normal_tangent += 1;
                        status = PixelStatus::Excused;
                    } else if status != PixelStatus::Excused {
                        c.max_normal_deg = c.max_normal_deg.max(a);
                        if bad {
                            if status == PixelStatus::Ok {
                                status = PixelStatus::Normal;
                            }
                            c.normal.push(issue(a));
                        }
                    }
                }
            }
        }
        let (bc, rc) = (frame.rgba[i], reference.frame.rgba[i]);
        let step = (0..3).map(|k| bc[k].abs_diff(rc[k])).max().unwrap_or(0);
        if status != PixelStatus::Excused {
            c.max_colour_step = c.max_colour_step.max(step);
            if step > tol.colour_step {
                if status == PixelStatus::Ok {
                    status = PixelStatus::Colour;
                }
                c.colour.push(PixelIssue {
                    row,
                    col,
                    error: step as f64,
                    backend: format!("rgb({}, {}, {})", bc[0], bc[1], bc[2]),
                    reference: format!("rgb({}, {}, {})", rc[0], rc[1], rc[2]),
                });
            }
        }
        c.status[i] = status;
        // near_tangent() was asked only where a difference needed the excuse
        if tangent == Some(true) && status == PixelStatus::Excused {
            c.excused_tangent += 1;
        }
    }
    c.finish();
    c
}

/// The difference image: agreeing pixels as the reference at a quarter brightness, excused ones
/// dark cyan, extra hits red, missing hits blue, depth errors magenta, normal errors yellow,
/// colour-only differences orange.
pub fn diff_image(reference: &Reference, c: &Comparison) -> Vec<[u8; 4]> {
    c.status
        .iter()
        .zip(&reference.frame.rgba)
        .map(|(s, r)| match s {
            PixelStatus::Ok => {
                let l = (r[0] as u32 + r[1] as u32 + r[2] as u32) / 12;
                [l as u8, l as u8, l as u8, 255]
            }
            PixelStatus::Excused => [0, 110, 110, 255],
            PixelStatus::ExtraHit => [255, 0, 0, 255],
            PixelStatus::MissingHit => [0, 80, 255, 255],
            PixelStatus::Depth => [255, 0, 255, 255],
            PixelStatus::Normal => [255, 255, 0, 255],
            PixelStatus::Colour => [255, 140, 0, 255],
        })
        .collect()
}

/// The directory failure images go to: `<target>/conformance/<backend>/<case>/`, with the target
/// directory from `CARGO_TARGET_DIR`, else `target/` of the workspace: beside the first
/// `Cargo.toml` at or above `CARGO_MANIFEST_DIR` (the crate running the tests) that declares a
/// `[workspace]`, as cargo finds it.
pub fn failure_dir(backend: &str, case: &str) -> PathBuf {
    target_dir()
        .join("conformance")
        .join(sanitize(backend))
        .join(sanitize(case))
}

fn sanitize(s: &str) -> String {
    s.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                c
            } else {
                '_'
            }
        })
        .collect()
}

/// The cargo target directory (see [`failure_dir`]).
pub fn target_dir() -> PathBuf {
    if let Some(t) = std::env::var_os("CARGO_TARGET_DIR") {
        return PathBuf::from(t);
    }
    let start = std::env::var_os("CARGO_MANIFEST_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")));
    let root = start.ancestors().find(|dir| {
        std::fs::read_to_string(dir.join("Cargo.toml"))
            .is_ok_and(|text| text.lines().any(|l| l.trim() == "[workspace]"))
    });
    root.unwrap_or(&start).join("target")
}

/// Write the backend's image, the reference image and the difference image into `dir`.
pub fn write_failure_images(
    dir: &Path,
    reference: &Reference,
    frame: &Frame,
    c: &Comparison,
) -> Result<(), String> {
    std::fs::create_dir_all(dir).map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
    let v = reference.view();
    let png = |name: &str, rgba: &[[u8; 4]]| -> Result<(), String> {
        let bytes = fbs_core::output::encode_png(v.width, v.height, rgba)?;
        fbs_core::output::write_atomic(&dir.join(name), &bytes).map_err(|e| e.to_string())
    };
    if frame.rgba.len() == v.pixels() {
        png("backend.png", &frame.rgba)?;
    }
    png("reference.png", &reference.frame.rgba)?;
    png("diff.png", &diff_image(reference, c))?;
    Ok(())
}

/// The failure message: counts, then the worst pixels of each kind.
pub fn failure_message(
    case: &str,
    backend: &str,
    c: &Comparison,
    tol: &Tolerances,
    images: &str,
) -> String {
    let mut m = format!(
        "conformance case `{case}` failed for backend `{backend}`\n  {}\n",
        c.summary()
    );
    let _ = writeln!(
        m,
        "  tolerances: depth {:.1e}, normal {}°, colour {} steps on {}% of pixels, near-tangent δ {:.1e}, edge {:.1e}",
        tol.depth,
        tol.normal_deg,
        tol.colour_step,
        tol.colour_fraction * 100.0,
        tol.tangent_delta,
        tol.edge_delta
    );
    for s in &c.malformed {
        let _ = writeln!(m, "  malformed frame: {s}");
    }
    if c.excused_tangent > c.tangent_cap {
        let _ = writeln!(
            m,
            "  too many near-tangent pixels: {} differ and are near-tangent, at most {} may be \
             excused ({TANGENT_FLOOR}, or {}% of the {} silhouette pixels); the excused pixels are dark cyan in diff.png",
            c.excused_tangent,
            c.tangent_cap,
            TANGENT_SHARE * 100.0,
            c.silhouette
        );
    }
    for (what, list) in [
        ("hit-mask", &c.mask),
        ("depth", &c.depth),
        ("normal", &c.normal),
        ("colour", &c.colour),
    ] {
        if list.is_empty() || (what == "colour" && list.len() <= c.colour_allowed) {
            continue;
        }
        let _ = writeln!(m, "  worst {what} errors ({} pixels):", list.len());
        for p in list.iter().take(8) {
            let _ = writeln!(
                m,
                "    (row {}, col {}): error {:.4e}: backend {} vs reference {}",
                p.row, p.col, p.error, p.backend, p.reference
            );
        }
    }
    let _ = write!(m, "  images: {images}");
    m
}
