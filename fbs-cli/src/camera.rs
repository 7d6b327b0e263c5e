//! The camera of `--camera FILE` (render, animate, view) and of `fbs view`'s `c` key: SPEC.md's
//! two projections, where the orthographic one may also be turned, moved and zoomed.
//!
//! The backends render the orthographic camera in its one position only: rays along -z through
//! the view volume `[-a, a] × [-1, 1] × [-1, 1]`. A turned, moved or zoomed orthographic camera
//! is rendered exactly by carrying the scene into the camera's frame instead: every quadric, the
//! lights and the bounds move by the similarity `X' = zoom · Rᵀ (X - target)` (a quadric stays a
//! quadric under an affine map, and the perturbations' form factors do not change), and the depth
//! precision scales by `zoom`. [`Placement::to_scene`] carries depth and normals back to scene
//! units and axes. The view volume so seen is the box of half-sizes `(a, 1, 1) / zoom` around
//! `target`, turned with the camera. Explicit `[scene] bounds` turn into the axis-aligned box
//! around the turned bounds (the same box where the camera is not turned).
//!
//! The perspective camera needs none of this: its eye, target, up and fov_y are the scene's.

use std::path::Path;

use fbs_core::{Aabb, Camera, Frame, Projection, Scene, SceneError};
use glam::{DAffine3, DMat3, DVec3};
use toml_edit::{ImDocument, Item, Value};

use crate::textfile::{line_col, read_bounded};
use crate::CliError;

/// Largest camera file accepted, in bytes.
pub const MAX_CAMERA_FILE: u64 = 1 << 20;

/// An orthographic camera: SPEC.md's, turned to look along `forward` with `up` up, centred on
/// `target`, its view volume shrunk by `zoom`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ortho {
    /// Centre of the view volume.
    pub target: DVec3,
    /// Viewing direction (any length > 0).
    pub forward: DVec3,
    /// Up hint (not parallel to `forward`).
    pub up: DVec3,
    /// Magnification (> 0): the view volume is `[-a, a] × [-1, 1] × [-1, 1] / zoom`.
    pub zoom: f64,
}

impl Ortho {
    /// SPEC.md's orthographic camera.
    pub const DEFAULT: Ortho = Ortho {
        target: DVec3::ZERO,
        forward: DVec3::NEG_Z,
        up: DVec3::Y,
        zoom: 1.0,
    };

    /// The right-handed camera-to-scene rotation: columns right, up and back (-forward).
    /// `None` for a degenerate `forward` or `up`.
    pub fn rotation(&self) -> Option<DMat3> {
        basis(self.forward, self.up)
    }
}

/// Columns right, up, back of a camera looking along `forward` with the up hint `up`.
pub fn basis(forward: DVec3, up: DVec3) -> Option<DMat3> {
    let f = forward.try_normalize()?;
    let r = f.cross(up).try_normalize()?;
    let u = r.cross(f);
    Some(DMat3::from_cols(r, u, -f))
}

/// A camera as `--camera` files hold it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ViewCamera {
    /// The orthographic camera, possibly turned, moved and zoomed.
    Orthographic(Ortho),
    /// SPEC.md's perspective camera.
    Perspective {
        /// Eye position.
        eye: DVec3,
        /// Point looked at.
        target: DVec3,
        /// Up hint.
        up: DVec3,
        /// Vertical field of view in degrees, in (0, 180).
        fov_y: f64,
    },
}

impl ViewCamera {
    /// The camera a scene file's `[camera]` table gave.
    pub fn from_scene(c: &Camera) -> Self {
        match c.projection {
            Projection::Orthographic => ViewCamera::Orthographic(Ortho::DEFAULT),
            Projection::Perspective {
                eye,
                target,
                up,
                fov_y,
            } => ViewCamera::Perspective {
                eye,
                target,
                up,
                fov_y,
            },
        }
    }

    /// Whether every number is finite and the camera well defined (the checks of the scene
    /// loader, and `zoom > 0`); the error names the offending key.
    pub fn check(&self) -> Result<(), (&'static str, String)> {
        match *self {
            ViewCamera::Orthographic(o) => {
                if !(o.target.is_finite() && o.forward.is_finite() && o.up.is_finite()) {
                    return Err(("target", "camera coordinates must be finite".into()));
                }
                if !(o.zoom > 0.0 && o.zoom.is_finite()) {
                    return Err((
                        "zoom",
                        format!("zoom must be a positive finite number, found {}", o.zoom),
                    ));
                }
                if o.forward.try_normalize().is_none() {
                    return Err(("forward", "forward must not be zero".into()));
                }
                if o.rotation().is_none() {
                    return Err(("up", "up is zero or parallel to forward".into()));
                }
                Ok(())
            }
            ViewCamera::Perspective {
                eye,
                target,
                up,
                fov_y,
            } => {
                if !(eye.is_finite() && target.is_finite() && up.is_finite()) {
                    return Err(("eye", "camera coordinates must be finite".into()));
                }
                if !(fov_y > 0.0 && fov_y < 180.0) {
                    return Err((
                        "fov_y",
                        format!(
                            "fov_y must be between 0 and 180 degrees (exclusive), found {fov_y}"
                        ),
                    ));
                }
                if (target - eye).try_normalize().is_none() {
                    return Err(("target", "target must differ from eye".into()));
                }
                if basis(target - eye, up).is_none() {
                    return Err(("up", "up is zero or parallel to the view direction".into()));
                }
                Ok(())
            }
        }
    }

    /// The camera as a `[camera]` TOML table, every number written so that it reads back
    /// exactly.
    pub fn to_toml(self) -> String {
        let a = |p: DVec3| format!("[{:?}, {:?}, {:?}]", p.x, p.y, p.z);
        match self {
            ViewCamera::Orthographic(o) => format!(
                "[camera]\nprojection = \"orthographic\"\ntarget = {}\nforward = {}\nup = {}\nzoom = {:?}\n",
                a(o.target),
                a(o.forward),
                a(o.up),
                o.zoom
            ),
            ViewCamera::Perspective {
                eye,
                target,
                up,
                fov_y,
            } => format!(
                "[camera]\nprojection = \"perspective\"\neye = {}\ntarget = {}\nup = {}\nfov_y = {:?}\n",
                a(eye),
                a(target),
                a(up),
                fov_y
            ),
        }
    }

    /// Read the `[camera]` table of a file (other tables are ignored, so a scene file works).
    pub fn load(path: &Path) -> Result<Self, CliError> {
        let text = read_bounded(path, MAX_CAMERA_FILE, "camera file")?;
        parse(&text, &path.display().to_string()).map_err(CliError::input)
    }

    /// Put the scene in view of this camera: set its camera, and for a turned, moved or zoomed
    /// orthographic camera carry it into the camera's frame (module docs). Returns how to carry
    /// the rendered frame back and how to scale the depth precision.
    pub fn place(&self, scene: &mut Scene) -> Placement {
        match *self {
            ViewCamera::Perspective {
                eye,
                target,
                up,
                fov_y,
            } => {
                scene.camera = Camera::perspective(eye, target, up, fov_y);
                Placement::IDENTITY
            }
            ViewCamera::Orthographic(o) => {
                scene.camera = Camera::default();
                let r = o.rotation().unwrap_or(DMat3::IDENTITY);
                if r == DMat3::IDENTITY && o.target == DVec3::ZERO && o.zoom == 1.0 {
                    // SPEC.md's camera itself: the scene as it is, frames bit for bit the same.
                    return Placement::IDENTITY;
                }
                let rt = r.transpose();
                let lin = rt * o.zoom;
                let shift = -(lin * o.target);
                let to_camera = DAffine3::from_mat3_translation(lin, shift);
                for obj in &mut scene.objects {
                    obj.form = obj.form.transformed(&to_camera);
                }
                for l in &mut scene.lights {
                    l.direction = (rt * l.direction).normalize_or_zero();
                }
                if let Some(b) = scene.bounds {
                    scene.bounds = Some(moved_box(&b, &to_camera));
                }
                Placement {
                    rotation: r,
                    zoom: o.zoom,
                }
            }
        }
    }
}

/// The axis-aligned box around a box carried by an affine map.
fn moved_box(b: &Aabb, m: &DAffine3) -> Aabb {
    let mut min = DVec3::INFINITY;
    let mut max = DVec3::NEG_INFINITY;
    for corner in 0..8 {
        let p = DVec3::new(
            if corner & 1 == 0 { b.min[0] } else { b.max[0] },
            if corner & 2 == 0 { b.min[1] } else { b.max[1] },
            if corner & 4 == 0 { b.min[2] } else { b.max[2] },
        );
        let q = m.transform_point3(p);
        for i in 0..3 {
            min[i] = min[i].min(q[i]);
            max[i] = max[i].max(q[i]);
        }
    }
    Aabb { min, max }
}

/// How a scene was carried into a camera's frame ([`ViewCamera::place`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Placement {
    /// Camera-to-scene rotation.
    pub rotation: DMat3,
    /// Scale from scene units to camera units.
    pub zoom: f64,
}

impl Placement {
    /// The scene was not moved.
    pub const IDENTITY: Placement = Placement {
        rotation: DMat3::IDENTITY,
        zoom: 1.0,
    };

    /// Whether the scene was left as it is.
    pub fn is_identity(&self) -> bool {
        *self == Placement::IDENTITY
    }

    /// The depth precision to render with for a precision in scene units.
    pub fn epsilon(&self, scene_epsilon: f64) -> f64 {
        scene_epsilon * self.zoom
    }

    /// Carry a frame rendered in the camera's frame back to scene units (depth) and axes
    /// (normals). Colours need nothing: the lights moved with the scene.
    pub fn to_scene(self, frame: &mut Frame) {
        if self.is_identity() {
            return;
        }
        let k = 1.0 / self.zoom;
        for d in &mut frame.depth {
            *d = (*d as f64 * k) as f32;
        }
        for n in &mut frame.normals {
            if n[0].is_nan() {
                continue;
            }
            let w = self.rotation * DVec3::new(n[0] as f64, n[1] as f64, n[2] as f64);
            *n = [w.x as f32, w.y as f32, w.z as f32];
        }
    }
}

/// Parse the `[camera]` table of a TOML text; `file` names it in errors.
pub fn parse(text: &str, file: &str) -> Result<ViewCamera, SceneError> {
    let at = |span: Option<std::ops::Range<usize>>, key: Option<&str>, msg: String| {
        let mut e = SceneError::new(msg).with_file(file);
        if let Some(s) = span {
            let (l, c) = line_col(text, s.start);
            e = e.at(l, c);
        }
        if let Some(k) = key {
            e = e.with_key(format!("camera.{k}"));
        }
        e
    };
    let doc = ImDocument::parse(text)
        .map_err(|e| at(e.span(), None, format!("not valid TOML: {}", e.message())))?;
    let Some(item) = doc.get("camera") else {
        return Err(at(None, None, "no [camera] table".into())
            .with_hint("a camera file holds a [camera] table, as `fbs view` saves it (key `c`)"));
    };
    let Some(t) = item.as_table() else {
        return Err(at(item.span(), None, "`camera` must be a table".into()));
    };
    let get = |k: &str| t.get(k);
    let span_of = |k: &str| t.get(k).and_then(Item::span).or_else(|| t.span());
    let projection = match get("projection") {
        None => "orthographic",
        Some(i) => i.as_str().ok_or_else(|| {
            at(
                i.span(),
                Some("projection"),
                "expected a string: \"orthographic\" or \"perspective\"".into(),
            )
        })?,
    };
    let vec3 = |k: &str| -> Result<Option<DVec3>, SceneError> {
        let Some(i) = get(k) else { return Ok(None) };
        let bad = || {
            at(
                i.span(),
                Some(k),
                "expected an array of 3 numbers, e.g. [0.0, 1.0, 0.0]".into(),
            )
        };
        let arr = i.as_array().ok_or_else(bad)?;
        if arr.len() != 3 {
            return Err(bad());
        }
        let mut out = [0.0; 3];
        for (o, x) in out.iter_mut().zip(arr.iter()) {
            *o = number(x).ok_or_else(bad)?;
        }
        Ok(Some(DVec3::from_array(out)))
    };
    let num = |k: &str| -> Result<Option<f64>, SceneError> {
        let Some(i) = get(k) else { return Ok(None) };
        i.as_value()
            .and_then(number)
            .map(Some)
            .ok_or_else(|| at(i.span(), Some(k), "expected a number".into()))
    };
    let allowed: &[&str] = match projection {
        "orthographic" => &["projection", "target", "forward", "up", "zoom"],
        "perspective" => &["projection", "eye", "target", "up", "fov_y"],
        other => {
            return Err(at(
                span_of("projection"),
                Some("projection"),
                format!("unknown projection `{other}`"),
            )
            .with_hint("valid: orthographic, perspective"))
        }
    };
    if let Some((k, _)) = t.iter().find(|(k, _)| !allowed.contains(k)) {
        return Err(at(
            t.key(k).and_then(|k| k.span()).or_else(|| span_of(k)),
            Some(k),
            format!("unknown key for the {projection} camera"),
        )
        .with_hint(format!("valid: {}", allowed.join(", "))));
    }
    let cam = match projection {
        "orthographic" => ViewCamera::Orthographic(Ortho {
            target: vec3("target")?.unwrap_or(Ortho::DEFAULT.target),
            forward: vec3("forward")?.unwrap_or(Ortho::DEFAULT.forward),
            up: vec3("up")?.unwrap_or(Ortho::DEFAULT.up),
            zoom: num("zoom")?.unwrap_or(1.0),
        }),
        "perspective" => {
            let need = |k: &str| -> Result<DVec3, SceneError> {
                vec3(k)?.ok_or_else(|| {
                    at(
                        t.span(),
                        Some(k),
                        format!("the perspective camera needs {k} = [x, y, z]"),
                    )
                })
            };
            ViewCamera::Perspective {
                eye: need("eye")?,
                target: need("target")?,
                up: vec3("up")?.unwrap_or(DVec3::Y),
                fov_y: num("fov_y")?.unwrap_or(45.0),
            }
        }
        _ => unreachable!("checked above"),
    };
    cam.check().map_err(|(k, m)| at(span_of(k), Some(k), m))?;
    Ok(cam)
}

fn number(x: &Value) -> Option<f64> {
    x.as_float().or_else(|| x.as_integer().map(|i| i as f64))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tables_read_back_exactly() {
        let cams = [
            ViewCamera::Orthographic(Ortho::DEFAULT),
            ViewCamera::Orthographic(Ortho {
                target: DVec3::new(0.1, -0.2, 1.0 / 3.0),
                forward: DVec3::new(0.3, -0.4, -0.8),
                up: DVec3::new(0.0, 1.0, 1e-17),
                zoom: 2.5,
            }),
            ViewCamera::Perspective {
                eye: DVec3::new(0.0, 0.5, 3.0),
                target: DVec3::ZERO,
                up: DVec3::Y,
                fov_y: 40.000000000000014,
            },
        ];
        for c in cams {
            assert_eq!(parse(&c.to_toml(), "f").unwrap(), c);
        }
    }

    #[test]
    fn errors_name_the_line_and_key() {
        let e = parse(
            "# c\n[camera]\nprojection = \"orthographic\"\nzoom = -1\n",
            "c.toml",
        )
        .unwrap_err();
        assert_eq!((e.line, e.key.as_deref()), (Some(4), Some("camera.zoom")));
        let e = parse(
            "[camera]\nprojection = \"perspective\"\neye = [0, 0, 3]\nforward = [0, 0, 1]\n",
            "c",
        )
        .unwrap_err();
        assert_eq!(
            (e.line, e.key.as_deref()),
            (Some(4), Some("camera.forward"))
        );
        assert!(parse("[render]\nwidth = 3\n", "c").is_err());
        assert!(parse("[camera\n", "c").unwrap_err().line.is_some());
    }

    #[test]
    fn the_default_orthographic_camera_leaves_the_scene_alone() {
        let mut s = fbs_core::builtin::by_name("bumps-4").unwrap();
        let before = s.clone();
        let p = ViewCamera::Orthographic(Ortho::DEFAULT).place(&mut s);
        assert!(p.is_identity());
        assert_eq!(s, before);
    }

    #[test]
    fn a_turned_camera_sees_the_turned_scene() {
        // Looking along +x at the sphere of radius 0.5 centred at (0.3, 0, 0): in the camera's
        // frame the centre is in front of the viewer, 0.3 nearer than the origin.
        let mut s = fbs_core::builtin::by_name("sphere").unwrap();
        s.objects[0].form =
            fbs_core::FreeForm::new(fbs_core::Quadric::sphere(DVec3::new(0.3, 0.0, 0.0), 0.5));
        let cam = ViewCamera::Orthographic(Ortho {
            target: DVec3::ZERO,
            forward: DVec3::X,
            up: DVec3::Y,
            zoom: 2.0,
        });
        let p = cam.place(&mut s);
        let q = s.objects[0].form.base;
        // (0.3, 0, 0) -> zoom * R^T x = 2 * (0, 0, -0.3)
        assert!(q.eval(DVec3::new(0.0, 0.0, -0.6)) > 0.0);
        assert!((q.eval(DVec3::new(0.0, 0.0, -0.6 + 1.0)) - 0.0).abs() < 1e-12);
        assert_eq!(p.epsilon(1e-5), 2e-5);
    }
}
