//! Animation: keyframed and periodic tracks, morphing, offsets, cut-aways, and the
//! [`AnimatedScene`] that evaluates to a plain [`Scene`] at any time t.
//!
//! Everything here is built from the model's own parts, so that every backend renders an
//! animated, morphed, offset or clipped scene exactly, with no kernel special case:
//!
//! - a [`Track`] gives a number (or a 3-vector) as a function of time: keyframes with linear or
//!   smoothstep easing, clamped outside the key range, or `offset + amplitude sin(2π t/period +
//!   phase)`;
//! - [`FreeForm::morph`] blends two free forms, `(1 - s) F_A + s F_B`, into one free form (base
//!   quadrics blend coefficient by coefficient, the perturbations of both are kept with their form
//!   factors scaled by `1 - s` and `s`);
//! - [`FreeForm::offset`] is `F - c`, a change of the base quadric's constant term only;
//! - a [`Clip`] intersects (or subtracts) a half-space or a box (six half-spaces) with the
//!   scene's set-operation tree, pushed down to the leaves so that a cut face takes the colour
//!   of the object it cuts.
//!
//! The scene file syntax is in docs/scene-format.md, section "Animation"; the loader
//! ([`crate::load::load_animated`], [`crate::load::parse_animated`]) builds an
//! [`AnimatedScene`].

#![allow(clippy::result_large_err)] // SceneError is the loader's located error; errors are cold

use std::sync::Arc;

use crate::load::SceneError;
use crate::model::{Aabb, Csg, FreeForm, Object, Perturbation, Scene};
use glam::DVec3;

use crate::quadric::{coef, Quadric};

/// How keyframes blend between two keys.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Ease {
    /// Straight lines between keys.
    #[default]
    Linear,
    /// Smoothstep `u² (3 - 2u)` between keys: zero slope at every key.
    Smooth,
}

/// A value a track can take: a number or a 3-vector.
pub trait TrackValue: Copy + PartialEq + std::fmt::Debug {
    /// `a + (b - a) s`.
    fn lerp(a: Self, b: Self, s: f64) -> Self;
    /// `offset + amplitude k`.
    fn scaled_add(offset: Self, amplitude: Self, k: f64) -> Self;
}

impl TrackValue for f64 {
    fn lerp(a: f64, b: f64, s: f64) -> f64 {
        if s == 0.0 {
            a
        } else if s == 1.0 {
            b
        } else {
            a + (b - a) * s
        }
    }
    fn scaled_add(offset: f64, amplitude: f64, k: f64) -> f64 {
        offset + amplitude * k
    }
}

impl TrackValue for DVec3 {
    fn lerp(a: DVec3, b: DVec3, s: f64) -> DVec3 {
        DVec3::from_array([0, 1, 2].map(|i| f64::lerp(a[i], b[i], s)))
    }
    fn scaled_add(offset: DVec3, amplitude: DVec3, k: f64) -> DVec3 {
        offset + amplitude * k
    }
}

/// A value as a function of time.
#[derive(Clone, Debug, PartialEq)]
pub enum Track<V> {
    /// Keyframes `(t_i, v_i)`, times strictly increasing (at least one key); the value is
    /// clamped to the first and last key outside their range.
    Keys {
        /// The keys.
        keys: Vec<(f64, V)>,
        /// Blending between neighbouring keys.
        ease: Ease,
    },
    /// `offset + amplitude sin(2π t / period + phase)`, period > 0, phase in radians.
    Sin {
        /// Amplitude.
        amplitude: V,
        /// Period (> 0).
        period: f64,
        /// Phase in radians.
        phase: f64,
        /// Offset (the mean value).
        offset: V,
    },
}

impl<V: TrackValue> Track<V> {
    /// The value at time t.
    pub fn eval(&self, t: f64) -> V {
        match self {
            Track::Keys { keys, ease } => {
                let (t0, v0) = keys[0];
                if t <= t0 {
                    return v0;
                }
                let (tn, vn) = keys[keys.len() - 1];
                if t >= tn {
                    return vn;
                }
                // the first key after t (exists: t < tn), and the one before it
                let j = keys.partition_point(|k| k.0 <= t);
                let ((ta, va), (tb, vb)) = (keys[j - 1], keys[j]);
                let u = ((t - ta) / (tb - ta)).clamp(0.0, 1.0);
                let s = match ease {
                    Ease::Linear => u,
                    Ease::Smooth => u * u * (3.0 - 2.0 * u),
                };
                V::lerp(va, vb, s)
            }
            Track::Sin {
                amplitude,
                period,
                phase,
                offset,
            } => {
                let k = (std::f64::consts::TAU * (t / period) + phase).sin();
                V::scaled_add(*offset, *amplitude, k)
            }
        }
    }

    /// The time the track needs to play once: the last key's time (at least 0), or one period.
    pub fn duration(&self) -> f64 {
        match self {
            Track::Keys { keys, .. } => keys[keys.len() - 1].0.max(0.0),
            Track::Sin { period, .. } => *period,
        }
    }
}

impl FreeForm {
    /// The blend `(1 - s) self + s other`, again a free form: the base quadrics blend
    /// coefficient by coefficient, and the perturbations of `self` (form factors times `1 - s`)
    /// are followed by those of `other` (form factors times `s`). Perturbations whose factor
    /// becomes zero are dropped, so `s = 0` gives `self` and `s = 1` gives `other` exactly.
    pub fn morph(&self, other: &FreeForm, s: f64) -> FreeForm {
        let (wa, wb) = (1.0 - s, s);
        let base = if s == 0.0 {
            self.base
        } else if s == 1.0 {
            other.base
        } else {
            self.base.scaled(wa).plus(&other.base.scaled(wb))
        };
        let scaled = |p: &Perturbation, w: f64| Perturbation {
            quadric: p.quadric,
            form_factor: if w == 1.0 {
                p.form_factor
            } else {
                p.form_factor * w
            },
        };
        // Per-term colours survive a morph only when both sides have them (a side without
        // them has only its object's colour, which the free form does not know).
        let colors_of = |f: &FreeForm| match &f.colors {
            Some(c) => c.iter().map(|&c| Some(c)).collect::<Vec<_>>(),
            None => vec![None; f.perturbations.len()],
        };
        let keep_colors = self.colors.is_some() && other.colors.is_some();
        let (perturbations, colors): (Vec<Perturbation>, Vec<Option<glam::DVec3>>) = self
            .perturbations
            .iter()
            .map(|p| scaled(p, wa))
            .zip(colors_of(self))
            .chain(
                other
                    .perturbations
                    .iter()
                    .map(|p| scaled(p, wb))
                    .zip(colors_of(other)),
            )
            .filter(|(p, _)| p.form_factor != 0.0)
            .unzip();
        FreeForm {
            base,
            perturbations,
            colors: keep_colors.then(|| colors.into_iter().flatten().collect()),
        }
    }

    /// The offset free form `F' - c`: for c > 0 the solid shrinks (it is where `F' >= c`), for
    /// c < 0 it grows. Only the base quadric's constant term changes. In distance units only
    /// where |∇F'| = 1 (the `plane` shorthand); for the sphere `r² - |X|²` the radius becomes
    /// `sqrt(r² - c)`.
    pub fn offset(&self, c: f64) -> FreeForm {
        let mut f = self.clone();
        f.base.c[coef::C] -= c;
        f
    }
}

/// The shape of a cut-away.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ClipShape {
    /// The half-space `normal · X <= offset` (the `plane` shorthand).
    Plane {
        /// Outward normal of the cut face (non-zero, any length).
        normal: DVec3,
        /// Offset along the normal (in units of |normal|).
        offset: f64,
    },
    /// An axis-aligned box, the intersection of six half-spaces.
    Box(Aabb),
}

/// A cut-away: the scene is intersected with the clip solid (or, with `keep_outside`, the clip
/// solid is subtracted from it).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Clip {
    /// The clip solid.
    pub shape: ClipShape,
    /// Keep what lies outside the clip solid instead of inside.
    pub keep_outside: bool,
    /// The colour of the cut faces; `None`: the colour of the object being cut.
    pub color: Option<DVec3>,
}

impl Clip {
    /// The half-spaces whose intersection is the clip solid (one for a plane, six for a box),
    /// each positive inside. `None` for a zero plane normal.
    pub fn half_spaces(&self) -> Option<Vec<Quadric>> {
        match self.shape {
            ClipShape::Plane { normal, offset } => Some(vec![Quadric::plane(normal, offset)?]),
            ClipShape::Box(b) => {
                let mut v = Vec::with_capacity(6);
                for i in 0..3 {
                    let mut n = DVec3::ZERO;
                    n[i] = 1.0;
                    v.push(Quadric::plane(n, b.max[i])?);
                    n[i] = -1.0;
                    v.push(Quadric::plane(n, -b.min[i])?);
                }
                Some(v)
            }
        }
    }

    /// Apply the cut-away to a scene: add the half-spaces as objects (one set per cut colour)
    /// and replace the set-operation tree by one with the same function, `min(F, C)` (or
    /// `min(F, -C)`), written so that each cut face belongs to a copy coloured like the object it
    /// cuts: max and min distribute over each other, so `(A | B) & C = (A & C) | (B & C)`,
    /// `(A & B) & C = (A & C) & B` and `(A - B) & C = (A & C) - B`. `None` for a zero plane
    /// normal or a scene without objects.
    pub fn apply(&self, scene: &mut Scene) -> Option<()> {
        let planes = self.half_spaces()?;
        let csg = scene.csg()?;
        // colour bits -> index of the first of its half-space objects
        let mut sets: Vec<([u64; 3], usize)> = Vec::new();
        let mut leaf = |i: usize, objects: &mut Vec<Object>| -> Csg {
            let color = self.color.unwrap_or(objects[i].color);
            let bits = color.to_array().map(f64::to_bits);
            let first = match sets.iter().find(|s| s.0 == bits) {
                Some(s) => s.1,
                None => {
                    let first = objects.len();
                    for q in &planes {
                        objects.push(Object {
                            name: None,
                            color,
                            form: FreeForm::new(*q),
                        });
                    }
                    sets.push((bits, first));
                    first
                }
            };
            let solid = (first + 1..first + planes.len())
                .fold(Csg::Object(first), |a, j| inter(a, Csg::Object(j)));
            if self.keep_outside {
                Csg::Difference(Box::new(Csg::Object(i)), Box::new(solid))
            } else {
                (first..first + planes.len()).fold(Csg::Object(i), |a, j| inter(a, Csg::Object(j)))
            }
        };
        fn inter(a: Csg, b: Csg) -> Csg {
            Csg::Intersection(Box::new(a), Box::new(b))
        }
        fn push_down(
            c: &Csg,
            objects: &mut Vec<Object>,
            leaf: &mut dyn FnMut(usize, &mut Vec<Object>) -> Csg,
        ) -> Csg {
            match c {
                Csg::Object(i) => leaf(*i, objects),
                Csg::Union(a, b) => Csg::Union(
                    Box::new(push_down(a, objects, leaf)),
                    Box::new(push_down(b, objects, leaf)),
                ),
                Csg::Intersection(a, b) => {
                    Csg::Intersection(Box::new(push_down(a, objects, leaf)), b.clone())
                }
                Csg::Difference(a, b) => {
                    Csg::Difference(Box::new(push_down(a, objects, leaf)), b.clone())
                }
            }
        }
        let tree = push_down(&csg, &mut scene.objects, &mut leaf);
        scene.combine = Some(tree);
        Some(())
    }
}

/// A scene whose numbers may change with time; [`AnimatedScene::at`] gives the plain
/// [`Scene`] at a time t. A static scene (a built-in, or a file without tracks) is the special
/// case that gives the same scene at every t.
///
/// Built by [`crate::load::load_animated`] or [`crate::load::parse_animated`] (which check every
/// track once, at t = 0) or by [`AnimatedScene::from_scene`].
#[derive(Clone, Debug)]
pub struct AnimatedScene {
    first: Scene,
    doc: Option<Arc<Document>>,
    tracks: usize,
    duration: f64,
}

/// A parsed scene file kept for evaluation at other times.
#[derive(Debug)]
pub(crate) struct Document {
    pub(crate) doc: toml_edit::ImDocument<String>,
    pub(crate) file: String,
}

impl AnimatedScene {
    /// A static animation: `scene` at every time.
    pub fn from_scene(scene: Scene) -> Self {
        AnimatedScene {
            first: scene,
            doc: None,
            tracks: 0,
            duration: 0.0,
        }
    }

    /// From a parsed document, its scene at t = 0 and the number and duration of its tracks.
    pub(crate) fn from_document(
        doc: toml_edit::ImDocument<String>,
        file: &str,
        first: Scene,
        tracks: usize,
        duration: f64,
    ) -> Self {
        if tracks == 0 {
            return AnimatedScene::from_scene(first);
        }
        AnimatedScene {
            first,
            doc: Some(Arc::new(Document {
                doc,
                file: file.to_string(),
            })),
            tracks,
            duration,
        }
    }

    /// The scene at time t. Every track was checked on loading; values that depend on t are
    /// checked here (a radius that becomes negative, a colour leaving [0, 1]), located like
    /// every loader error and saying the time.
    pub fn at(&self, t: f64) -> Result<Scene, SceneError> {
        if !t.is_finite() {
            return Err(SceneError::new(format!(
                "the time must be a finite number, found {t}"
            )));
        }
        match &self.doc {
            Some(d) if t != 0.0 => crate::load::scene_at(&d.doc, &d.file, &self.first.name, t)
                .map_err(|mut e| {
                    e.message = format!("when t = {t}: {}", e.message);
                    e
                }),
            _ => Ok(self.first.clone()),
        }
    }

    /// The scene at t = 0.
    pub fn first(&self) -> &Scene {
        &self.first
    }

    /// The scene's name (the file stem or built-in name).
    pub fn name(&self) -> &str {
        &self.first.name
    }

    /// Whether the scene is the same at every time (no tracks).
    pub fn is_static(&self) -> bool {
        self.tracks == 0
    }

    /// Number of tracks in the scene file.
    pub fn track_count(&self) -> usize {
        self.tracks
    }

    /// The time the animation needs to play once: the largest of its tracks' last key times and
    /// periods; 0 for a static scene.
    pub fn duration(&self) -> f64 {
        self.duration
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::flat::FlatScene;

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() <= 1e-12 * (1.0 + a.abs().max(b.abs()))
    }

    #[test]
    fn keys_give_key_values_and_clamp() {
        for ease in [Ease::Linear, Ease::Smooth] {
            let t = Track::Keys {
                keys: vec![(0.0, 1.0), (1.0, 3.0), (3.0, -1.0)],
                ease,
            };
            assert_eq!(t.eval(0.0), 1.0);
            assert_eq!(t.eval(1.0), 3.0);
            assert_eq!(t.eval(3.0), -1.0);
            assert_eq!(t.eval(-5.0), 1.0);
            assert_eq!(t.eval(7.0), -1.0);
            assert_eq!(t.duration(), 3.0);
        }
    }

    #[test]
    fn linear_and_smooth_between_keys() {
        let lin = Track::Keys {
            keys: vec![(0.0, 1.0), (2.0, 3.0)],
            ease: Ease::Linear,
        };
        assert!(close(lin.eval(0.5), 1.5));
        assert!(close(lin.eval(1.0), 2.0));
        let smo = Track::Keys {
            keys: vec![(0.0, 1.0), (2.0, 3.0)],
            ease: Ease::Smooth,
        };
        // u = 0.25: s = 0.0625 * 2.5 = 0.15625
        assert!(close(smo.eval(0.5), 1.0 + 2.0 * 0.15625));
        assert!(close(smo.eval(1.0), 2.0));
        // zero slope at the keys
        let h = 1e-6;
        assert!((smo.eval(h) - 1.0).abs() < 1e-10);
        assert!((smo.eval(2.0 - h) - 3.0).abs() < 1e-10);
        // one key: constant
        let one = Track::Keys {
            keys: vec![(0.5, 7.0)],
            ease: Ease::Linear,
        };
        assert_eq!(one.eval(-1.0), 7.0);
        assert_eq!(one.eval(9.0), 7.0);
    }

    #[test]
    fn vector_keys() {
        let t: Track<DVec3> = Track::Keys {
            keys: vec![
                (0.0, DVec3::new(0.0, 1.0, 2.0)),
                (1.0, DVec3::new(1.0, 1.0, 0.0)),
            ],
            ease: Ease::Linear,
        };
        assert_eq!(t.eval(0.0), DVec3::new(0.0, 1.0, 2.0));
        assert_eq!(t.eval(1.0), DVec3::new(1.0, 1.0, 0.0));
        let m = t.eval(0.25);
        assert!(close(m[0], 0.25) && close(m[1], 1.0) && close(m[2], 1.5));
    }

    #[test]
    fn periodic() {
        let t = Track::Sin {
            amplitude: 2.0,
            period: 4.0,
            phase: 0.0,
            offset: 1.0,
        };
        assert!(close(t.eval(0.0), 1.0));
        assert!(close(t.eval(1.0), 3.0));
        assert!((t.eval(2.0) - 1.0).abs() < 1e-12);
        assert!(close(t.eval(3.0), -1.0));
        assert!(close(t.eval(5.0), 3.0));
        assert_eq!(t.duration(), 4.0);
        let p = Track::Sin {
            amplitude: 1.0,
            period: 1.0,
            phase: std::f64::consts::FRAC_PI_2,
            offset: 0.0,
        };
        assert!(close(p.eval(0.0), 1.0));
        let v: Track<DVec3> = Track::Sin {
            amplitude: DVec3::new(1.0, 0.0, 2.0),
            period: 4.0,
            phase: 0.0,
            offset: DVec3::new(0.0, 5.0, 0.0),
        };
        let a = v.eval(1.0);
        assert!(close(a[0], 1.0) && close(a[1], 5.0) && close(a[2], 2.0));
    }

    fn two_forms() -> (FreeForm, FreeForm) {
        let mut a = FreeForm::new(Quadric::sphere(DVec3::ZERO, 0.6));
        a.perturbations.push(Perturbation {
            quadric: Quadric::sphere(DVec3::new(0.0, 0.6, 0.0), 0.2),
            form_factor: 1875.0,
        });
        let mut b = FreeForm::new(Quadric::ellipsoid(DVec3::ZERO, DVec3::new(0.8, 0.4, 0.5)));
        b.perturbations.push(Perturbation {
            quadric: Quadric::sphere(DVec3::new(0.8, 0.0, 0.0), 0.25),
            form_factor: -900.0,
        });
        b.perturbations.push(Perturbation {
            quadric: Quadric::sphere(DVec3::new(0.0, 0.0, 0.5), 0.2),
            form_factor: 500.0,
        });
        (a, b)
    }

    #[test]
    fn morph_is_the_blend_of_functions() {
        let (a, b) = two_forms();
        assert_eq!(a.morph(&b, 0.0), a);
        assert_eq!(a.morph(&b, 1.0), b);
        for s in [0.25, 0.5, 0.9, -0.5, 1.5] {
            let m = a.morph(&b, s);
            assert_eq!(m.perturbations.len(), 3);
            for p in [
                [0.0, 0.0, 0.0],
                [0.1, 0.55, 0.0],
                [0.7, 0.1, 0.1],
                [0.0, 0.1, 0.45],
            ] {
                let want =
                    (1.0 - s) * a.eval(DVec3::from_array(p)) + s * b.eval(DVec3::from_array(p));
                assert!(
                    close(m.eval(DVec3::from_array(p)), want),
                    "s {s} at {p:?}: {} vs {want}",
                    m.eval(DVec3::from_array(p))
                );
            }
        }
    }

    #[test]
    fn offset_changes_the_constant_only() {
        let (a, _) = two_forms();
        let o = a.offset(0.15);
        assert_eq!(o.perturbations, a.perturbations);
        for p in [[0.0, 0.0, 0.0], [0.1, 0.55, 0.0], [0.7, 0.1, 0.1]] {
            assert!(close(
                o.eval(DVec3::from_array(p)),
                a.eval(DVec3::from_array(p)) - 0.15
            ));
        }
        // the sphere r^2 - |X|^2 offset by c is the sphere of radius sqrt(r^2 - c)
        let s = FreeForm::new(Quadric::sphere(DVec3::ZERO, 0.8)).offset(0.15);
        assert!(s.eval(DVec3::new(0.7, 0.0, 0.0)).abs() < 1e-15);
    }

    fn csg_scene() -> Scene {
        let mk = |q: Quadric, c: DVec3| Object {
            name: None,
            color: c,
            form: FreeForm::new(q),
        };
        let mut s = Scene::new(
            "c",
            vec![
                mk(Quadric::sphere(DVec3::ZERO, 0.7), DVec3::new(1.0, 0.0, 0.0)),
                mk(
                    Quadric::sphere(DVec3::new(0.0, 0.0, 0.0), 0.3),
                    DVec3::new(0.0, 1.0, 0.0),
                ),
                mk(
                    Quadric::sphere(DVec3::new(0.5, 0.5, 0.0), 0.3),
                    DVec3::new(0.0, 0.0, 1.0),
                ),
                mk(
                    Quadric::plane(DVec3::new(0.0, 1.0, 0.0), 0.4).unwrap(),
                    DVec3::new(1.0, 1.0, 0.0),
                ),
            ],
        );
        // ((0 & 3) - 1) | 2
        s.combine = Some(Csg::Union(
            Box::new(Csg::Difference(
                Box::new(Csg::Intersection(
                    Box::new(Csg::Object(0)),
                    Box::new(Csg::Object(3)),
                )),
                Box::new(Csg::Object(1)),
            )),
            Box::new(Csg::Object(2)),
        ));
        s
    }

    fn grid() -> Vec<DVec3> {
        let mut v = Vec::new();
        for i in 0..9 {
            for j in 0..9 {
                for k in 0..9 {
                    v.push(DVec3::from_array(
                        [i, j, k].map(|c| -0.95 + 0.2375 * c as f64 + 0.013),
                    ));
                }
            }
        }
        v
    }

    #[test]
    fn clip_is_the_intersection_with_the_clip_solid() {
        let s = csg_scene();
        let plain = FlatScene::lower(&s).unwrap();
        let shapes = [
            ClipShape::Plane {
                normal: DVec3::new(0.3, 0.0, 1.0),
                offset: 0.1,
            },
            ClipShape::Box(Aabb {
                min: DVec3::new(-0.5, -0.6, -0.4),
                max: DVec3::new(0.2, 0.5, 0.3),
            }),
        ];
        for shape in shapes {
            for keep_outside in [false, true] {
                let clip = Clip {
                    shape,
                    keep_outside,
                    color: None,
                };
                let c = clip.half_spaces().unwrap();
                let mut cs = s.clone();
                clip.apply(&mut cs).unwrap();
                let flat = FlatScene::lower(&cs).unwrap();
                // one set of half-spaces per colour of a cut object (0 and 2; 1 is only subtracted)
                assert_eq!(cs.objects.len(), 4 + 2 * c.len());
                assert!(flat.stack_depth <= plain.stack_depth + 2);
                for p in grid() {
                    let cv = c.iter().map(|q| q.eval(p)).fold(f64::INFINITY, f64::min);
                    let want = if keep_outside {
                        plain.eval(p).min(-cv)
                    } else {
                        plain.eval(p).min(cv)
                    };
                    assert_eq!(flat.eval(p), want, "{shape:?} at {p:?}");
                }
            }
        }
    }

    #[test]
    fn cut_faces_take_the_colour_of_the_object_cut() {
        let mut s = csg_scene();
        let clip = Clip {
            shape: ClipShape::Plane {
                normal: DVec3::new(0.0, 0.0, 1.0),
                offset: 0.0,
            },
            keep_outside: false,
            color: None,
        };
        clip.apply(&mut s).unwrap();
        let flat = FlatScene::lower(&s).unwrap();
        // on the cut face z = 0 inside object 0 (outside 1) and inside object 2
        for (p, color) in [
            ([-0.5, 0.0, 0.0], [1.0, 0.0, 0.0]),
            ([0.6, 0.55, 0.0], [0.0, 0.0, 1.0]),
        ] {
            let smp = flat.sample(DVec3::from_array(p));
            assert!(smp.value.abs() < 1e-12, "{p:?}: {smp:?}");
            assert_eq!(
                flat.objects[smp.object as usize].color,
                DVec3::from_array(color)
            );
            let n = flat.normal(DVec3::from_array(p));
            assert!(close(n[2], 1.0), "{n:?}");
        }
        // an explicit colour
        let mut s = csg_scene();
        let clip = Clip {
            color: Some(DVec3::new(0.2, 0.2, 0.2)),
            ..clip
        };
        clip.apply(&mut s).unwrap();
        assert_eq!(s.objects.len(), 5);
        let flat = FlatScene::lower(&s).unwrap();
        let smp = flat.sample(DVec3::new(-0.5, 0.0, 0.0));
        assert_eq!(
            flat.objects[smp.object as usize].color,
            DVec3::new(0.2, 0.2, 0.2)
        );
    }

    #[test]
    fn static_scene_is_the_same_at_every_time() {
        let a = AnimatedScene::from_scene(csg_scene());
        assert!(a.is_static());
        assert_eq!(a.duration(), 0.0);
        assert_eq!(a.at(3.5).unwrap(), csg_scene());
        assert!(a.at(f64::NAN).is_err());
    }
}
