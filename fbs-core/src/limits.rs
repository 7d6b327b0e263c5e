//! Limits checked before a frame is rendered, so that no backend runs into them.
//!
//! [`check`] takes the lowered scene and the view and refuses, with a [`LimitError`] that says
//! what is wrong and what would be valid, anything that would exhaust memory, overflow the f32
//! arithmetic of the GPU backends, or make a backend's counters or buffers overflow. It is
//! cheap (linear in the number of terms, no allocation beyond the error) and every backend may
//! call it; the CLI calls it before it creates a backend and maps a refusal to exit 2.
//!
//! What is checked, precisely:
//!
//! 1. **Image size**: width and height from 1 to [`MAX_SIDE`], and the frame's buffers
//!    ([`FRAME_BYTES_PER_PIXEL`] bytes per pixel: depth, normal and colour) at most
//!    [`MAX_FRAME_BYTES`] (4 GiB, so at most 214 748 364 pixels: 16384 × 13107, or a square of
//!    14654 × 14654).
//! 2. **Counts**: at most [`MAX_OBJECTS`] objects, [`MAX_PERTURBATIONS`] perturbations,
//!    [`MAX_LIGHTS`] lights, a set-operation program of at most [`MAX_PROGRAM_LEN`] operations
//!    that needs a value stack of at most [`MAX_STACK_DEPTH`]; every perturbation's owner and
//!    every object's perturbation range consistent with the arrays.
//! 3. **Precision**: `epsilon` finite and in [[`MIN_EPSILON`], [`MAX_EPSILON`]]; for the
//!    perspective camera, one pixel spans at least [`MIN_PIXEL_ANGLE`] radians
//!    (`2 tan(fov_y / 2) / height`), so that pixels stay distinguishable in f64.
//! 4. **Magnitudes**: every coefficient of every base and perturbing quadric, every form factor,
//!    every light intensity, colour and the background finite; coefficients and form factors at
//!    most [`MAX_MAGNITUDE`] (1e30) in absolute value.
//! 5. **Value range over the bounds**: with `B` the box the view's rays are clipped to (the
//!    orthographic view volume intersected with the scene bounds, or the scene bounds / the cube
//!    [-1, 1]³ for the perspective camera), each object's function must stay representable in
//!    f32 everywhere in `B`: the interval bound
//!    `max|F| + Σ |f_i| · max(Q_i, 0)³` over `B` and the matching gradient bound
//!    `max|∇F| + Σ 3 |f_i| · max(Q_i, 0)² · max|∇Q_i|` (each maximum an interval-arithmetic
//!    enclosure over `B`, gradients in the max norm) must both be at most [`MAX_VALUE`]
//!    (`f32::MAX`, about 3.4e38). A perturbation whose `Q` is never positive in `B` contributes
//!    nothing. Since `R = Q³`, this is the check that catches perturbations whose cubes overflow:
//!    a coefficient of 1e13 on a box of side 2 is fine for `F`, but its cube (1e39) is not.

use crate::bound::{quadric_interval, Cell, Interval};
use crate::camera::{RayGen, ViewError};
use crate::flat::{FlatScene, Op};
use crate::model::Projection;
use crate::quadric::{coef, Quadric};
use crate::raycaster::View;
use std::ops::Add;

/// Largest image width or height.
pub const MAX_SIDE: u32 = 16_384;
/// Bytes of frame buffers per pixel: depth (f32), normal (3 × f32) and colour (RGBA8).
pub const FRAME_BYTES_PER_PIXEL: u64 = 4 + 12 + 4;
/// Most bytes of frame buffers a view may need (4 GiB).
pub const MAX_FRAME_BYTES: u64 = 4 << 30;
/// Most objects in a scene (as [`crate::load::MAX_OBJECTS`]).
pub const MAX_OBJECTS: usize = crate::load::MAX_OBJECTS;
/// Most perturbations in a scene (as [`crate::load::MAX_PERTURBATIONS`]).
pub const MAX_PERTURBATIONS: usize = crate::load::MAX_PERTURBATIONS;
/// Most lights in a scene (every pixel is shaded once per light).
pub const MAX_LIGHTS: usize = 1024;
/// Longest set-operation program (a `combine` string of at most 10 000 characters names at most
/// 5 000 objects: 9 999 operations).
pub const MAX_PROGRAM_LEN: usize = 2 * crate::load::MAX_EXPR_LEN;
/// Deepest value stack the program may need (as the `combine` tree depth limit).
pub const MAX_STACK_DEPTH: usize = crate::load::MAX_CSG_DEPTH;
/// Smallest depth precision accepted, in scene units.
pub const MIN_EPSILON: f64 = 1e-12;
/// Largest depth precision accepted, in scene units (as [`crate::load::MAX_EPSILON`]).
pub const MAX_EPSILON: f64 = crate::load::MAX_EPSILON;
/// Smallest angle one pixel of a perspective view may span, in radians (`2 tan(fov_y / 2) /
/// height`). Below about 1e-16 a pixel's footprint falls under the f64 resolution of the ray
/// parameter and subdivision cannot tell pixels apart; this keeps a margin of 1e5 over that.
pub const MIN_PIXEL_ANGLE: f64 = 1e-10;
/// Largest absolute value of a quadric coefficient or a form factor.
pub const MAX_MAGNITUDE: f64 = 1e30;
/// Largest value (and gradient component) an object's function may reach inside the bounds.
pub const MAX_VALUE: f64 = f32::MAX as f64;
/// Most samples per ray of the CPU backend's march method, and most steps per ray of its sphere
/// tracing (`--steps`): each is one evaluation of the scene per ray, so the work of a frame
/// grows linearly with it.
pub const MAX_STEPS: u32 = 16_384;

/// A limit a scene or view exceeds.
#[derive(Debug, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum LimitError {
    /// Width or height outside 1 to [`MAX_SIDE`].
    #[error("image size {width}x{height}: width and height must be from 1 to {MAX_SIDE}")]
    Side {
        /// Width asked for.
        width: u32,
        /// Height asked for.
        height: u32,
    },
    /// The frame's buffers would exceed [`MAX_FRAME_BYTES`].
    #[error(
        "image size {width}x{height}: its frame buffers would take {bytes} bytes, more than the \
         {MAX_FRAME_BYTES} (4 GiB) allowed; at most {max_pixels} pixels (e.g. 16384x13107 or 14654x14654)",
        max_pixels = MAX_FRAME_BYTES / FRAME_BYTES_PER_PIXEL
    )]
    FrameMemory {
        /// Width asked for.
        width: u32,
        /// Height asked for.
        height: u32,
        /// Bytes the frame would need.
        bytes: u64,
    },
    /// Too many of something.
    #[error("the scene has {count} {what}; at most {max} are supported")]
    TooMany {
        /// What (`objects`, `perturbations`, `lights`, `set operations`).
        what: &'static str,
        /// How many there are.
        count: usize,
        /// The limit.
        max: usize,
    },
    /// The set-operation program needs a deeper stack than [`MAX_STACK_DEPTH`].
    #[error("the set-operation program needs a stack of {0} values; at most {MAX_STACK_DEPTH} are supported")]
    ProgramTooDeep(usize),
    /// The flat scene is inconsistent (only possible for scenes built by hand).
    #[error("malformed flat scene: {0}")]
    Malformed(String),
    /// `epsilon` outside [[`MIN_EPSILON`], [`MAX_EPSILON`]].
    #[error("epsilon = {e} is out of range: the depth precision must be from {MIN_EPSILON:e} to {MAX_EPSILON} scene units", e = num(*.0))]
    Epsilon(f64),
    /// A perspective view so narrow that a pixel spans less than [`MIN_PIXEL_ANGLE`].
    #[error(
        "perspective camera: fov_y = {f} degrees over {height} pixels gives pixels of {a} radians, \
         narrower than the {MIN_PIXEL_ANGLE:e} that can be resolved; widen fov_y",
        f = num(*.fov_y), a = num(*.angle)
    )]
    FieldOfView {
        /// The vertical field of view, degrees.
        fov_y: f64,
        /// The image height.
        height: u32,
        /// The angle one pixel spans, radians.
        angle: f64,
    },
    /// A number is not finite or too large.
    #[error("{what} = {v} is too large: coefficients and form factors must be finite and at most {MAX_MAGNITUDE:e} in absolute value", v = num(*.value))]
    Magnitude {
        /// Which number (`object #2 base coefficient xx`).
        what: String,
        /// Its value.
        value: f64,
    },
    /// A light, colour or background that is not finite.
    #[error("{0} is not finite")]
    NotFinite(String),
    /// An object's function (or its gradient) may exceed [`MAX_VALUE`] inside the bounds.
    #[error(
        "object #{object}: its {what} can reach {b} inside the bounds, more than f32 can \
         hold ({MAX_VALUE:.4e}); scale the quadrics or form factors down, or shrink the bounds",
        b = num(*.bound)
    )]
    ValueRange {
        /// The object.
        object: usize,
        /// `value` or `gradient`.
        what: &'static str,
        /// The bound that was computed (may be infinite).
        bound: f64,
    },
    /// The view itself is invalid (empty image, degenerate camera, empty bounds).
    #[error(transparent)]
    View(#[from] ViewError),
}

/// A number for messages: plain where that is short, else in scientific notation.
fn num(v: f64) -> String {
    if v == 0.0 || !v.is_finite() || (1e-4..1e7).contains(&v.abs()) {
        format!("{v}")
    } else {
        format!("{v:.4e}")
    }
}

/// Check a scene and a view against every limit above, before any work starts.
pub fn check(scene: &FlatScene, view: &View) -> Result<(), LimitError> {
    check_size(view.width, view.height)?;
    check_counts(scene)?;
    let e = view.epsilon;
    if !(e.is_finite() && (MIN_EPSILON..=MAX_EPSILON).contains(&e)) {
        return Err(LimitError::Epsilon(e));
    }
    check_magnitudes(scene)?;
    if let Projection::Perspective { fov_y, .. } = view.camera.projection {
        let angle = 2.0 * (fov_y.to_radians() * 0.5).tan() / view.height as f64;
        if angle.is_nan() || angle < MIN_PIXEL_ANGLE {
            return Err(LimitError::FieldOfView {
                fov_y,
                height: view.height,
                angle,
            });
        }
    }
    let rays = RayGen::new(&view.camera, view.width, view.height, scene.bounds)?;
    let b = rays.bounds();
    check_ranges(scene, &Cell::from_corners(b.min, b.max))
}

/// The image-size part of [`check`]: sides and frame memory.
pub fn check_size(width: u32, height: u32) -> Result<(), LimitError> {
    if width == 0 || height == 0 || width > MAX_SIDE || height > MAX_SIDE {
        return Err(LimitError::Side { width, height });
    }
    let bytes = width as u64 * height as u64 * FRAME_BYTES_PER_PIXEL;
    if bytes > MAX_FRAME_BYTES {
        return Err(LimitError::FrameMemory {
            width,
            height,
            bytes,
        });
    }
    Ok(())
}

fn check_counts(s: &FlatScene) -> Result<(), LimitError> {
    let many = |what, count, max| {
        if count > max {
            Err(LimitError::TooMany { what, count, max })
        } else {
            Ok(())
        }
    };
    many("objects", s.objects.len(), MAX_OBJECTS)?;
    many("perturbations", s.perts.len(), MAX_PERTURBATIONS)?;
    many("lights", s.lights.len(), MAX_LIGHTS)?;
    many("set operations", s.program.len(), MAX_PROGRAM_LEN)?;
    if s.objects.is_empty() {
        return Err(LimitError::Malformed("no objects".into()));
    }
    let mut next = 0usize;
    for (i, o) in s.objects.iter().enumerate() {
        let (first, count) = (o.first as usize, o.count as usize);
        if first != next || first + count > s.perts.len() {
            return Err(LimitError::Malformed(format!(
                "object #{i}'s perturbations {first}..{} do not follow on from the previous object's",
                first + count
            )));
        }
        if s.perts[first..first + count]
            .iter()
            .any(|p| p.object as usize != i)
        {
            return Err(LimitError::Malformed(format!(
                "a perturbation of object #{i} names another owner"
            )));
        }
        next = first + count;
    }
    if next != s.perts.len() {
        return Err(LimitError::Malformed(
            "perturbations that belong to no object".into(),
        ));
    }
    // The program: every push names an object, every operation has two operands, one value left.
    let (mut depth, mut max) = (0usize, 0usize);
    for op in &s.program {
        match *op {
            Op::Push(o) if (o as usize) < s.objects.len() => {
                depth += 1;
                max = max.max(depth);
            }
            Op::Push(o) => {
                return Err(LimitError::Malformed(format!(
                    "the program pushes object #{o}"
                )))
            }
            _ if depth < 2 => {
                return Err(LimitError::Malformed(
                    "an operation lacks an operand".into(),
                ))
            }
            _ => depth -= 1,
        }
    }
    if depth != 1 {
        return Err(LimitError::Malformed(format!(
            "the program leaves {depth} values"
        )));
    }
    if max > MAX_STACK_DEPTH {
        return Err(LimitError::ProgramTooDeep(max));
    }
    if max > s.stack_depth {
        return Err(LimitError::Malformed(format!(
            "the program needs a stack of {max}, but stack_depth says {}",
            s.stack_depth
        )));
    }
    Ok(())
}

fn check_quadric(q: &Quadric, what: impl Fn() -> String) -> Result<(), LimitError> {
    for (i, v) in q.c.iter().enumerate() {
        if v.is_nan() || v.abs() > MAX_MAGNITUDE {
            return Err(LimitError::Magnitude {
                what: format!("{} coefficient {}", what(), coef::NAMES[i]),
                value: *v,
            });
        }
    }
    Ok(())
}

fn check_magnitudes(s: &FlatScene) -> Result<(), LimitError> {
    for (i, o) in s.objects.iter().enumerate() {
        check_quadric(&o.base, || format!("object #{i} base"))?;
        if !o.color.is_finite() {
            return Err(LimitError::NotFinite(format!("object #{i} colour")));
        }
    }
    for (j, p) in s.perts.iter().enumerate() {
        check_quadric(&p.q, || {
            format!("perturbation #{j} (of object #{}) quadric", p.object)
        })?;
        if p.f.is_nan() || p.f.abs() > MAX_MAGNITUDE {
            return Err(LimitError::Magnitude {
                what: format!("perturbation #{j} (of object #{}) form factor", p.object),
                value: p.f,
            });
        }
    }
    for (k, l) in s.lights.iter().enumerate() {
        if !(l.intensity.is_finite() && l.direction.is_finite()) {
            return Err(LimitError::NotFinite(format!("light #{k}")));
        }
    }
    if !s.background.is_finite() {
        return Err(LimitError::NotFinite("the background colour".into()));
    }
    Ok(())
}

fn abs_max(i: Interval) -> f64 {
    // NaN (from inf - inf) propagates as NaN and fails every comparison below.
    if i.lo.is_nan() || i.hi.is_nan() {
        f64::NAN
    } else {
        i.lo.abs().max(i.hi.abs())
    }
}

/// Max-norm bound of the gradient of `q` over the cell (each component is linear in X).
fn grad_bound(q: &Quadric, cell: &Cell) -> f64 {
    let c = &q.c;
    let (lo, hi) = (cell.min(), cell.max());
    let x = [
        Interval::new(lo[0], hi[0]),
        Interval::new(lo[1], hi[1]),
        Interval::new(lo[2], hi[2]),
    ];
    // d/dx = 2 xx x + xy y + xz z + x, and so on.
    let g = [
        x[0].scale(2.0 * c[coef::XX])
            .add(x[1].scale(c[coef::XY]))
            .add(x[2].scale(c[coef::XZ])),
        x[1].scale(2.0 * c[coef::YY])
            .add(x[0].scale(c[coef::XY]))
            .add(x[2].scale(c[coef::YZ])),
        x[2].scale(2.0 * c[coef::ZZ])
            .add(x[0].scale(c[coef::XZ]))
            .add(x[1].scale(c[coef::YZ])),
    ];
    let lin = [c[coef::X], c[coef::Y], c[coef::Z]];
    let mut m = 0.0f64;
    for i in 0..3 {
        let v = abs_max(g[i].add(Interval::point(lin[i])));
        if v.is_nan() {
            return f64::NAN;
        }
        m = m.max(v);
    }
    m
}

fn check_ranges(s: &FlatScene, cell: &Cell) -> Result<(), LimitError> {
    for (i, o) in s.objects.iter().enumerate() {
        let mut value = abs_max(quadric_interval(&o.base, cell));
        let mut grad = grad_bound(&o.base, cell);
        let perts = &s.perts[o.first as usize..(o.first + o.count) as usize];
        for p in perts {
            let q = quadric_interval(&p.q, cell);
            if q.hi.is_nan() || q.lo.is_nan() {
                value = f64::NAN;
                break;
            }
            if q.hi <= 0.0 {
                continue; // Q is never positive in the bounds: the term is zero there.
            }
            let qmax = q.hi;
            let f = p.f.abs();
            value += f * qmax * qmax * qmax;
            grad += 3.0 * f * qmax * qmax * grad_bound(&p.q, cell);
        }
        if value.is_nan() || value > MAX_VALUE {
            return Err(LimitError::ValueRange {
                object: i,
                what: "value",
                bound: value,
            });
        }
        if grad.is_nan() || grad > MAX_VALUE {
            return Err(LimitError::ValueRange {
                object: i,
                what: "gradient",
                bound: grad,
            });
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::flat::FlatScene;
    use crate::model::{FreeForm, Object, Perturbation, Scene};
    use glam::DVec3;

    fn flat(q: Quadric, perts: &[(Quadric, f64)]) -> FlatScene {
        let mut form = FreeForm::new(q);
        for &(quadric, form_factor) in perts {
            form.perturbations.push(Perturbation {
                quadric,
                form_factor,
            });
        }
        FlatScene::lower(&Scene::new("t", vec![Object::new(form)])).unwrap()
    }

    #[test]
    fn sizes_and_memory() {
        assert!(check_size(16384, 13107).is_ok());
        assert!(check_size(14654, 14654).is_ok());
        assert!(matches!(
            check_size(16384, 16384),
            Err(LimitError::FrameMemory { .. })
        ));
        assert!(matches!(check_size(16385, 1), Err(LimitError::Side { .. })));
        assert!(matches!(check_size(0, 1), Err(LimitError::Side { .. })));
    }

    #[test]
    fn ordinary_scenes_pass() {
        let s = flat(
            Quadric::sphere(DVec3::ZERO, 0.8),
            &[(Quadric::sphere(DVec3::new(0.0, 0.8, 0.0), 0.1), 2e5)],
        );
        assert_eq!(check(&s, &View::new(512, 512)), Ok(()));
        for name in [
            "sphere",
            "paper-0",
            "paper-1024",
            "paper-100000",
            "bumps-100000",
        ] {
            let s = FlatScene::lower(&crate::builtin::by_name(name).unwrap()).unwrap();
            assert_eq!(check(&s, &View::new(640, 480)), Ok(()), "{name}");
            assert_eq!(check(&s, &View::new(16384, 1)), Ok(()), "{name} wide");
        }
    }

    #[test]
    fn cubes_that_overflow_f32_are_refused() {
        // A perturbation whose Q reaches 1e13 inside the cube: Q³ = 1e39 > f32::MAX.
        let q = Quadric::constant(1e13);
        let s = flat(Quadric::sphere(DVec3::ZERO, 0.8), &[(q, 1.0)]);
        let e = check(&s, &View::new(8, 8)).unwrap_err();
        assert!(
            matches!(
                e,
                LimitError::ValueRange {
                    object: 0,
                    what: "value",
                    ..
                }
            ),
            "{e}"
        );
        // The same Q with a tiny form factor is fine...
        let s = flat(Quadric::sphere(DVec3::ZERO, 0.8), &[(q, 1e-6)]);
        assert_eq!(check(&s, &View::new(8, 8)), Ok(()));
        // ... and a Q that is never positive in the bounds contributes nothing.
        let s = flat(
            Quadric::sphere(DVec3::ZERO, 0.8),
            &[(Quadric::constant(-1e13), 1e20)],
        );
        assert_eq!(check(&s, &View::new(8, 8)), Ok(()));
    }

    #[test]
    fn magnitudes_epsilon_and_counts() {
        let s = flat(Quadric::constant(1e31), &[]);
        assert!(matches!(
            check(&s, &View::new(8, 8)),
            Err(LimitError::Magnitude { .. })
        ));
        let s = flat(
            Quadric::sphere(DVec3::ZERO, 0.8),
            &[(Quadric::sphere(DVec3::ZERO, 0.1), -2e30)],
        );
        assert!(matches!(
            check(&s, &View::new(8, 8)),
            Err(LimitError::Magnitude { .. })
        ));
        let mut s = flat(Quadric::sphere(DVec3::ZERO, 0.8), &[]);
        let mut v = View::new(8, 8);
        v.epsilon = 1e-13;
        assert_eq!(check(&s, &v), Err(LimitError::Epsilon(1e-13)));
        v.epsilon = f64::NAN;
        assert!(matches!(check(&s, &v), Err(LimitError::Epsilon(_))));
        s.lights = vec![crate::Light::default(); MAX_LIGHTS + 1];
        assert!(matches!(
            check(&s, &View::new(8, 8)),
            Err(LimitError::TooMany { what: "lights", .. })
        ));
    }

    #[test]
    fn hair_thin_perspective_views_are_refused() {
        let s = flat(Quadric::sphere(DVec3::ZERO, 0.8), &[]);
        let mut v = View::new(8, 6);
        let persp = |fov_y| crate::Camera {
            projection: Projection::Perspective {
                eye: DVec3::new(0.0, 0.0, 3.0),
                target: DVec3::ZERO,
                up: DVec3::new(0.0, 1.0, 0.0),
                fov_y,
            },
        };
        v.camera = persp(1e-20);
        assert!(matches!(check(&s, &v), Err(LimitError::FieldOfView { .. })));
        v.camera = persp(1e-3);
        assert_eq!(check(&s, &v), Ok(()));
        v.height = 16384;
        assert_eq!(check(&s, &v), Ok(()));
    }

    #[test]
    fn malformed_programs_are_refused() {
        let mut s = flat(Quadric::sphere(DVec3::ZERO, 0.8), &[]);
        s.program = vec![Op::Push(0), Op::Union];
        assert!(matches!(
            check(&s, &View::new(8, 8)),
            Err(LimitError::Malformed(_))
        ));
        s.program = vec![Op::Push(3)];
        assert!(matches!(
            check(&s, &View::new(8, 8)),
            Err(LimitError::Malformed(_))
        ));
        s.program = vec![Op::Push(0), Op::Push(0)];
        assert!(matches!(
            check(&s, &View::new(8, 8)),
            Err(LimitError::Malformed(_))
        ));
    }
}
