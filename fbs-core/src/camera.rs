//! Rays of a view: the orthographic and perspective cameras of docs/conventions.md, clipped to
//! the scene bounds.

use crate::model::{Aabb, Camera, Projection};
use glam::DVec3;
use std::ops::Add;

use crate::quadric::unit;

/// One primary ray `origin + t · dir` for `t` in `[tmin, tmax]`. Its fields lie in this order
/// (`repr(C)`), so that vector code may read `dir` through `entry_normal` as eight f64.
#[derive(Clone, Copy, Debug, PartialEq)]
#[repr(C)]
pub struct Ray {
    /// Origin (orthographic: on the face z = +1; perspective: the eye).
    pub origin: DVec3,
    /// Direction (unit length).
    pub dir: DVec3,
    /// Entry parameter into the bounds.
    pub tmin: f64,
    /// Exit parameter from the bounds (`tmax < tmin`: the ray misses the bounds).
    pub tmax: f64,
    /// Outward normal of the bounding face where the ray enters (the cut-face normal).
    pub entry_normal: DVec3,
}

impl Ray {
    /// The point at parameter t.
    #[inline]
    pub fn at(&self, t: f64) -> DVec3 {
        self.origin + t * self.dir
    }

    /// Whether the ray passes through the bounds.
    #[inline]
    pub fn is_live(&self) -> bool {
        self.tmin <= self.tmax
    }
}

/// Errors of a view.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum ViewError {
    /// Zero image size.
    #[error("image size {0}x{1} is empty; width and height must be at least 1")]
    EmptyImage(u32, u32),
    /// Eye equals target, or up is parallel to the view direction.
    #[error("perspective camera: {0}")]
    BadCamera(&'static str),
    /// Field of view out of (0, 180).
    #[error("perspective camera: fov_y = {0} must be in (0, 180) degrees")]
    BadFov(f64),
    /// Bounds with non-positive extent.
    #[error("scene bounds must have min < max on every axis")]
    BadBounds,
    /// Depth precision not a positive finite number.
    #[error("epsilon = {0} must be a positive finite number")]
    BadEpsilon(f64),
}

/// The perspective camera's frame as [`RayGen`] holds it: the ray through the image position
/// `(nx, ny)` in `[-1, 1]²` is `fwd + (nx tx) right + (ny ty) up` from the eye, made unit
/// length ([`crate::unit`], `fwd` where that fails) and clipped to the bounds ([`clip`]). For
/// code that builds many rays at once with the same operations as [`RayGen::ray`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PerspectiveFrame {
    /// The eye, every ray's origin.
    pub eye: DVec3,
    /// The unit view direction.
    pub fwd: DVec3,
    /// The unit right vector of the image plane.
    pub right: DVec3,
    /// The unit up vector of the image plane.
    pub up: DVec3,
    /// `tan(fov_y / 2) · aspect`.
    pub tx: f64,
    /// `tan(fov_y / 2)`.
    pub ty: f64,
}

/// The rays through a rectangle of pixel centres ([`RayGen::tile_frustum`]), for the boxes
/// holding their points over depth ranges ([`TileFrustum::cell`], [`RayGen::tile_cell`]).
#[derive(Clone, Copy, Debug)]
pub enum TileFrustum {
    /// Parallel rays along -z from the face z = 1: the range of their x and y.
    Ortho {
        /// The first and last column's x.
        x: [f64; 2],
        /// The last and first row's y.
        y: [f64; 2],
    },
    /// Rays from the eye: the unnormalised directions `fwd + u right + v up` of the
    /// rectangle's corners and the least and largest length of those over the rectangle.
    Persp {
        /// The eye.
        eye: [f64; 3],
        /// The corners' directions, at `(u0, v0)`, `(u1, v0)`, `(u0, v1)`, `(u1, v1)`.
        corners: [[f64; 3]; 4],
        /// The least length of the rectangle's directions.
        dmin: f64,
        /// The largest.
        dmax: f64,
    },
}

impl TileFrustum {
    /// A box enclosing every point of the rays for `t` in `[t0, t1]` (`0 <= t0 <= t1`).
    pub fn cell(&self, t0: f64, t1: f64) -> crate::bound::Cell {
        match self {
            TileFrustum::Ortho { x, y } => crate::bound::Cell::from_corners(
                DVec3::new(x[0], y[0], 1.0 - t1),
                DVec3::new(x[1], y[1], 1.0 - t0),
            ),
            TileFrustum::Persp {
                eye,
                corners,
                dmin,
                dmax,
            } => {
                let (s0, s1) = (t0 / dmax, t1 / dmin);
                let mut lo = [f64::INFINITY; 3];
                let mut hi = [f64::NEG_INFINITY; 3];
                for d in corners {
                    for s in [s0, s1] {
                        for i in 0..3 {
                            let p = eye[i] + s * d[i];
                            lo[i] = lo[i].min(p);
                            hi[i] = hi[i].max(p);
                        }
                    }
                }
                crate::bound::Cell::from_corners(DVec3::from_array(lo), DVec3::from_array(hi))
            }
        }
    }
}

/// Generates the primary rays of a W × H image for a camera.
#[derive(Clone, Copy, Debug)]
pub struct RayGen {
    width: u32,
    height: u32,
    kind: Kind,
    bounds: Aabb,
}

#[derive(Clone, Copy, Debug)]
enum Kind {
    Ortho {
        a: f64,
    },
    Persp {
        eye: DVec3,
        fwd: DVec3,
        right: DVec3,
        up: DVec3,
        tx: f64,
        ty: f64,
    },
}

impl RayGen {
    /// Rays for a camera, an image size and the scene's explicit bounds (if any).
    ///
    /// Orthographic: the view volume `[-a, a] × [-1, 1] × [-1, 1]`, intersected with explicit
    /// bounds. Perspective: the explicit bounds, or the cube `[-1, 1]³`.
    pub fn new(
        camera: &Camera,
        width: u32,
        height: u32,
        bounds: Option<Aabb>,
    ) -> Result<Self, ViewError> {
        if width == 0 || height == 0 {
            return Err(ViewError::EmptyImage(width, height));
        }
        if let Some(b) = bounds {
            if !b.is_valid() {
                return Err(ViewError::BadBounds);
            }
        }
        let aspect = width as f64 / height as f64;
        let (kind, bounds) = match camera.projection {
            Projection::Orthographic => {
                let view = Aabb {
                    min: DVec3::new(-aspect, -1.0, -1.0),
                    max: DVec3::new(aspect, 1.0, 1.0),
                };
                (
                    Kind::Ortho { a: aspect },
                    bounds.map_or(view, |b| view.intersect(&b)),
                )
            }
            Projection::Perspective {
                eye,
                target,
                up,
                fov_y,
            } => {
                if !(fov_y > 0.0 && fov_y < 180.0) {
                    return Err(ViewError::BadFov(fov_y));
                }
                let fwd =
                    unit(target - eye).ok_or(ViewError::BadCamera("eye and target coincide"))?;
                let right = unit(fwd.cross(up)).ok_or(ViewError::BadCamera(
                    "up is zero or parallel to the view direction",
                ))?;
                let up = right.cross(fwd);
                let ty = (fov_y.to_radians() * 0.5).tan();
                (
                    Kind::Persp {
                        eye,
                        fwd,
                        right,
                        up,
                        tx: ty * aspect,
                        ty,
                    },
                    bounds.unwrap_or(Aabb::CUBE),
                )
            }
        };
        Ok(RayGen {
            width,
            height,
            kind,
            bounds,
        })
    }

    /// Image width.
    pub fn width(&self) -> u32 {
        self.width
    }

    /// Image height.
    pub fn height(&self) -> u32 {
        self.height
    }

    /// The box rays are clipped to.
    pub fn bounds(&self) -> Aabb {
        self.bounds
    }

    /// Whether the camera is the orthographic one (all rays parallel to -z).
    pub fn is_orthographic(&self) -> bool {
        matches!(self.kind, Kind::Ortho { .. })
    }

    /// The perspective camera's frame (`None` for the orthographic camera).
    pub fn perspective_frame(&self) -> Option<PerspectiveFrame> {
        match self.kind {
            Kind::Ortho { .. } => None,
            Kind::Persp {
                eye,
                fwd,
                right,
                up,
                tx,
                ty,
            } => Some(PerspectiveFrame {
                eye,
                fwd,
                right,
                up,
                tx,
                ty,
            }),
        }
    }

    /// The unclipped ray through a continuous image position (`col`, `row` in pixels; pixel
    /// centres at `c + 0.5`). Returns origin and unit direction.
    #[inline]
    pub fn ray_at(&self, col: f64, row: f64) -> (DVec3, DVec3) {
        let (w, h) = (self.width as f64, self.height as f64);
        let nx = -1.0 + 2.0 * col / w;
        let ny = 1.0 - 2.0 * row / h;
        match self.kind {
            Kind::Ortho { a } => (DVec3::new(a * nx, ny, 1.0), DVec3::NEG_Z),
            Kind::Persp {
                eye,
                fwd,
                right,
                up,
                tx,
                ty,
            } => {
                let d = fwd + nx * tx * right + ny * ty * up;
                (eye, unit(d).unwrap_or(fwd))
            }
        }
    }

    /// A box enclosing every point `origin + t · dir` of the rays through the pixel centres of
    /// columns `c0..=c1` and rows `r0..=r1`, for `t` in `[t0, t1]` (`0 <= t0 <= t1`). This is the
    /// world-space cell of one node of the view-volume subdivision (a quadtree over the image,
    /// binary along depth).
    pub fn tile_cell(
        &self,
        c0: u32,
        c1: u32,
        r0: u32,
        r1: u32,
        t0: f64,
        t1: f64,
    ) -> crate::bound::Cell {
        self.tile_frustum(c0, c1, r0, r1).cell(t0, t1)
    }

    /// The rays through the pixel centres of columns `c0..=c1` and rows `r0..=r1`, for the
    /// boxes of [`Self::tile_cell`] over many depth ranges: what does not depend on the range
    /// (the corner directions and their lengths) formed once.
    pub fn tile_frustum(&self, c0: u32, c1: u32, r0: u32, r1: u32) -> TileFrustum {
        let (w, h) = (self.width as f64, self.height as f64);
        let nx0 = -1.0 + (2.0 * c0 as f64 + 1.0) / w;
        let nx1 = -1.0 + (2.0 * c1 as f64 + 1.0) / w;
        let ny0 = 1.0 - (2.0 * r1 as f64 + 1.0) / h;
        let ny1 = 1.0 - (2.0 * r0 as f64 + 1.0) / h;
        match self.kind {
            Kind::Ortho { a } => TileFrustum::Ortho {
                x: [a * nx0, a * nx1],
                y: [ny0, ny1],
            },
            Kind::Persp {
                eye,
                fwd,
                right,
                up,
                tx,
                ty,
            } => {
                // Unnormalised directions d = fwd + u right + v up over the rectangle of (u, v);
                // t·d/|d| for t in [t0, t1] lies in { s d : s in [t0/max|d|, t1/min|d|] }, a
                // convex frustum spanned by the 8 scaled corner directions.
                let (u0, u1, v0, v1) = (nx0 * tx, nx1 * tx, ny0 * ty, ny1 * ty);
                let near = |a: f64, b: f64| {
                    if a <= 0.0 && b >= 0.0 {
                        0.0
                    } else {
                        a.abs().min(b.abs())
                    }
                };
                let far = |a: f64, b: f64| a.abs().max(b.abs());
                let dmin = (1.0 + near(u0, u1).powi(2) + near(v0, v1).powi(2)).sqrt();
                let dmax = (1.0 + far(u0, u1).powi(2) + far(v0, v1).powi(2)).sqrt();
                let corner =
                    |u: f64, v: f64| std::array::from_fn(|i| fwd[i] + u * right[i] + v * up[i]);
                TileFrustum::Persp {
                    eye: eye.to_array(),
                    corners: [
                        corner(u0, v0),
                        corner(u1, v0),
                        corner(u0, v1),
                        corner(u1, v1),
                    ],
                    dmin,
                    dmax,
                }
            }
        }
    }

    /// Componentwise ranges of (unnormalised) ray directions over the pixel centres of columns
    /// `c0..=c1` and rows `r0..=r1`: every ray's unit direction is a positive multiple of a
    /// vector in this box, which is all a sign test of a directional derivative needs.
    pub fn tile_dirs(&self, c0: u32, c1: u32, r0: u32, r1: u32) -> [crate::bound::Interval; 3] {
        use crate::bound::Interval;
        match self.kind {
            Kind::Ortho { .. } => [
                Interval::point(0.0),
                Interval::point(0.0),
                Interval::point(-1.0),
            ],
            Kind::Persp {
                fwd,
                right,
                up,
                tx,
                ty,
                ..
            } => {
                let (w, h) = (self.width as f64, self.height as f64);
                let u = Interval::new(
                    (-1.0 + (2.0 * c0 as f64 + 1.0) / w) * tx,
                    (-1.0 + (2.0 * c1 as f64 + 1.0) / w) * tx,
                );
                let v = Interval::new(
                    (1.0 - (2.0 * r1 as f64 + 1.0) / h) * ty,
                    (1.0 - (2.0 * r0 as f64 + 1.0) / h) * ty,
                );
                let comp = |i: usize| {
                    Interval::point(fwd[i])
                        .add(u.scale(right[i]))
                        .add(v.scale(up[i]))
                };
                [comp(0), comp(1), comp(2)]
            }
        }
    }

    /// World-space width of one pixel's footprint at ray parameter t (constant for the
    /// orthographic camera).
    #[inline]
    pub fn pixel_footprint(&self, t: f64) -> f64 {
        match self.kind {
            Kind::Ortho { .. } => 2.0 / self.height as f64,
            Kind::Persp { ty, .. } => 2.0 * ty * t.max(0.0) / self.height as f64,
        }
    }

    /// A range of t that holds every ray's clipped segment `[tmin, tmax]` (conservative).
    pub fn t_range(&self) -> (f64, f64) {
        let b = &self.bounds;
        match self.kind {
            Kind::Ortho { .. } => ((1.0 - b.max[2]).max(0.0), 1.0 - b.min[2]),
            Kind::Persp { eye, .. } => {
                let mut near = 0.0;
                let mut far: f64 = 0.0;
                for i in 0..3 {
                    let d = (b.min[i] - eye[i]).max(eye[i] - b.max[i]).max(0.0);
                    near += d * d;
                    let e = (eye[i] - b.min[i]).abs().max((eye[i] - b.max[i]).abs());
                    far += e * e;
                }
                (near.sqrt(), far.sqrt())
            }
        }
    }

    /// The ray of pixel (row, column), clipped to the bounds.
    #[inline]
    pub fn ray(&self, row: u32, col: u32) -> Ray {
        let (o, d) = self.ray_at(col as f64 + 0.5, row as f64 + 0.5);
        clip(o, d, &self.bounds)
    }
}

/// Clip the ray `o + t d`, `t >= 0`, to a box (slab method), recording the entry face.
pub fn clip(o: DVec3, d: DVec3, b: &Aabb) -> Ray {
    // Per-axis work on arrays: indexing glam vectors in a loop goes through a match that
    // keeps this function from being inlined into the tiles' ray loops.
    let (oa, da) = (o.to_array(), d.to_array());
    let (lo, hi) = (b.min.to_array(), b.max.to_array());
    let mut tmin = 0.0f64;
    let mut tmax = f64::INFINITY;
    let mut entry_normal = (-d).to_array();
    for i in 0..3 {
        if da[i] == 0.0 {
            if oa[i] < lo[i] || oa[i] > hi[i] {
                tmax = -1.0;
            }
            continue;
        }
        let inv = 1.0 / da[i];
        let (t0, t1) = if inv > 0.0 {
            ((lo[i] - oa[i]) * inv, (hi[i] - oa[i]) * inv)
        } else {
            ((hi[i] - oa[i]) * inv, (lo[i] - oa[i]) * inv)
        };
        if t0 > tmin {
            tmin = t0;
            entry_normal = [0.0; 3];
            entry_normal[i] = if da[i] > 0.0 { -1.0 } else { 1.0 };
        } else if t0 == tmin && tmin == 0.0 && (oa[i] == lo[i] || oa[i] == hi[i]) {
            // The origin lies on this face (the orthographic camera's z = +1).
            entry_normal = [0.0; 3];
            entry_normal[i] = if da[i] > 0.0 { -1.0 } else { 1.0 };
        }
        tmax = tmax.min(t1);
    }
    Ray {
        origin: o,
        dir: d,
        tmin,
        tmax,
        entry_normal: DVec3::from_array(entry_normal),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn orthographic_rays_follow_spec() {
        let g = RayGen::new(&Camera::default(), 4, 2, None).unwrap();
        let r = g.ray(0, 0);
        // a = 2: x = 2 * (-1 + 1/4) = -1.5, y = 1 - 1/2 = 0.5
        assert_eq!(r.origin, DVec3::new(-1.5, 0.5, 1.0));
        assert_eq!(r.dir, DVec3::NEG_Z);
        assert_eq!((r.tmin, r.tmax), (0.0, 2.0));
        assert_eq!(r.entry_normal, DVec3::Z);
    }

    #[test]
    fn perspective_rays_clip_to_cube() {
        let cam = Camera {
            projection: Projection::Perspective {
                eye: DVec3::new(0.0, 0.0, 3.0),
                target: DVec3::ZERO,
                up: DVec3::Y,
                fov_y: 30.0,
            },
        };
        let g = RayGen::new(&cam, 1, 1, None).unwrap();
        let r = g.ray(0, 0);
        assert!((r.tmin - 2.0).abs() < 1e-12 && (r.tmax - 4.0).abs() < 1e-12);
        assert_eq!(r.entry_normal, DVec3::Z);
    }

    #[test]
    fn tile_cells_enclose_their_rays() {
        let cams = [
            Camera::default(),
            Camera {
                projection: Projection::Perspective {
                    eye: DVec3::new(0.3, 0.4, 3.0),
                    target: DVec3::ZERO,
                    up: DVec3::Y,
                    fov_y: 50.0,
                },
            },
        ];
        for cam in cams {
            let g = RayGen::new(&cam, 37, 23, None).unwrap();
            for (c0, c1, r0, r1) in [
                (0, 36, 0, 22),
                (3, 9, 2, 2),
                (18, 18, 11, 11),
                (30, 36, 0, 5),
            ] {
                let (t0, t1) = (1.5, 3.5);
                let cell = g.tile_cell(c0, c1, r0, r1, t0, t1);
                let (lo, hi) = (cell.min(), cell.max());
                for r in r0..=r1 {
                    for c in c0..=c1 {
                        let (o, d) = g.ray_at(c as f64 + 0.5, r as f64 + 0.5);
                        for k in 0..=10 {
                            let t = t0 + (t1 - t0) * k as f64 / 10.0;
                            for i in 0..3 {
                                let p = o[i] + t * d[i];
                                assert!(p >= lo[i] - 1e-12 && p <= hi[i] + 1e-12);
                            }
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn bad_views_are_errors() {
        assert!(RayGen::new(&Camera::default(), 0, 3, None).is_err());
        let cam = Camera {
            projection: Projection::Perspective {
                eye: DVec3::ZERO,
                target: DVec3::ZERO,
                up: DVec3::Y,
                fov_y: 30.0,
            },
        };
        assert!(RayGen::new(&cam, 2, 2, None).is_err());
    }
}
