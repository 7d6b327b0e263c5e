//! The scene model: free forms built from quadrics and perturbations, set operations, camera,
//! lights and render settings. This is what scene files load into and what
//! [`FlatScene::lower`](crate::FlatScene::lower) flattens for the backends.

use glam::{DAffine3, DVec3};

use crate::quadric::{unit, Quadric};

/// A perturbation `f · R(X)`, `R = Q³` where `Q >= 0` and 0 elsewhere.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Perturbation {
    /// The perturbing quadric Q.
    pub quadric: Quadric,
    /// The form factor f (> 0 bumps, < 0 dents).
    pub form_factor: f64,
}

impl Perturbation {
    /// Value `f · max(Q, 0)³` at a point.
    #[inline]
    pub fn eval(&self, p: DVec3) -> f64 {
        let q = self.quadric.eval(p);
        if q > 0.0 {
            self.form_factor * q * q * q
        } else {
            0.0
        }
    }

    /// Gradient `3 f Q² ∇Q` where `Q > 0`, else 0.
    #[inline]
    pub fn grad(&self, p: DVec3) -> DVec3 {
        let q = self.quadric.eval(p);
        if q > 0.0 {
            let k = 3.0 * self.form_factor * q * q;
            k * self.quadric.grad(p)
        } else {
            DVec3::ZERO
        }
    }

    /// The perturbation carried by an affine map (see [`Quadric::transformed`]).
    pub fn transformed(&self, m: &DAffine3) -> Self {
        Perturbation {
            quadric: self.quadric.transformed(m),
            form_factor: self.form_factor,
        }
    }
}

/// A free form `F'(X) = F(X) + Σ f_i R_i(X)`.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct FreeForm {
    /// The base quadric F.
    pub base: Quadric,
    /// The perturbations.
    pub perturbations: Vec<Perturbation>,
    /// Per-term colours (linear RGB), one per perturbation in order, or `None`: the whole
    /// object has its [`Object::color`]. A hit's albedo blends the object's colour (for the
    /// base) and these by each term's share of F' there ([`crate::paint`]).
    pub colors: Option<Vec<DVec3>>,
}

impl FreeForm {
    /// A free form without perturbations.
    pub fn new(base: Quadric) -> Self {
        FreeForm {
            base,
            perturbations: Vec::new(),
            colors: None,
        }
    }

    /// Value at a point.
    pub fn eval(&self, p: DVec3) -> f64 {
        self.base.eval(p) + self.perturbations.iter().map(|r| r.eval(p)).sum::<f64>()
    }

    /// Analytic gradient at a point.
    pub fn grad(&self, p: DVec3) -> DVec3 {
        let mut g = self.base.grad(p);
        for r in &self.perturbations {
            g += r.grad(p);
        }
        g
    }

    /// The free form carried by an affine map: base and perturbations move together.
    pub fn transformed(&self, m: &DAffine3) -> Self {
        FreeForm {
            base: self.base.transformed(m),
            perturbations: self
                .perturbations
                .iter()
                .map(|r| r.transformed(m))
                .collect(),
            colors: self.colors.clone(),
        }
    }
}

/// One object of a scene: a named, coloured free form.
#[derive(Clone, Debug, PartialEq)]
pub struct Object {
    /// Name, used by `combine` expressions.
    pub name: Option<String>,
    /// Linear RGB albedo in [0, 1].
    pub color: DVec3,
    /// The free form (already transformed into scene space).
    pub form: FreeForm,
}

/// Default object colour (linear RGB).
pub const DEFAULT_COLOR: DVec3 = DVec3::new(0.8, 0.55, 0.35);

impl Object {
    /// An unnamed object with the default colour.
    pub fn new(form: FreeForm) -> Self {
        Object {
            name: None,
            color: DEFAULT_COLOR,
            form,
        }
    }
}

/// A set-operation tree over objects (indices into [`Scene::objects`]).
#[derive(Clone, Debug, PartialEq)]
pub enum Csg {
    /// One object.
    Object(usize),
    /// `max(a, b)`.
    Union(Box<Csg>, Box<Csg>),
    /// `min(a, b)`.
    Intersection(Box<Csg>, Box<Csg>),
    /// `min(a, -b)`.
    Difference(Box<Csg>, Box<Csg>),
}

impl Csg {
    /// The union of objects `0..n` (what a scene without `combine` means). `None` for n = 0.
    pub fn union_of(n: usize) -> Option<Csg> {
        (0..n)
            .map(Csg::Object)
            .reduce(|a, b| Csg::Union(Box::new(a), Box::new(b)))
    }

    /// Nesting depth (an object is depth 1).
    pub fn depth(&self) -> usize {
        match self {
            Csg::Object(_) => 1,
            Csg::Union(a, b) | Csg::Intersection(a, b) | Csg::Difference(a, b) => {
                1 + a.depth().max(b.depth())
            }
        }
    }
}

/// A directional light.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Light {
    /// Unit direction towards the light.
    pub direction: DVec3,
    /// Intensity (1 = full).
    pub intensity: f64,
}

/// The default light direction (docs/scene-format.md, `[[light]]`; before normalisation).
pub const DEFAULT_LIGHT: DVec3 = DVec3::new(-0.4, 0.5, 1.0);

impl Light {
    /// A light towards `direction` (normalised here); `None` for a zero direction.
    pub fn new(direction: DVec3, intensity: f64) -> Option<Self> {
        Some(Light {
            direction: unit(direction)?,
            intensity,
        })
    }
}

impl Default for Light {
    fn default() -> Self {
        Light::new(DEFAULT_LIGHT, 1.0).expect("non-zero default light")
    }
}

/// An axis-aligned box.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Aabb {
    /// Lower corner.
    pub min: DVec3,
    /// Upper corner.
    pub max: DVec3,
}

impl Aabb {
    /// The default scene bounds, the cube [-1, 1]³.
    pub const CUBE: Aabb = Aabb {
        min: DVec3::NEG_ONE,
        max: DVec3::ONE,
    };

    /// Whether every side has positive length.
    pub fn is_valid(&self) -> bool {
        (0..3).all(|i| {
            self.min[i] < self.max[i] && self.min[i].is_finite() && self.max[i].is_finite()
        })
    }

    /// The intersection of two boxes (may be empty: check [`Aabb::is_valid`]).
    pub fn intersect(&self, o: &Aabb) -> Aabb {
        let mut r = *self;
        for i in 0..3 {
            r.min[i] = r.min[i].max(o.min[i]);
            r.max[i] = r.max[i].min(o.max[i]);
        }
        r
    }
}

/// How rays leave the camera.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Projection {
    /// The paper's camera: the view volume [-a, a] × [-1, 1] × [-1, 1] (a = width / height),
    /// rays along -z from the face z = +1.
    Orthographic,
    /// A pinhole camera.
    Perspective {
        /// Eye position.
        eye: DVec3,
        /// Point looked at.
        target: DVec3,
        /// Up hint.
        up: DVec3,
        /// Vertical field of view, degrees.
        fov_y: f64,
    },
}

/// The camera of a scene.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Camera {
    /// The projection.
    pub projection: Projection,
}

impl Camera {
    /// The perspective camera at `eye` looking at `target` (`up` the up hint, `fov_y` the
    /// vertical field of view in degrees).
    pub fn perspective(eye: DVec3, target: DVec3, up: DVec3, fov_y: f64) -> Self {
        Camera {
            projection: Projection::Perspective {
                eye,
                target,
                up,
                fov_y,
            },
        }
    }
}

impl Default for Camera {
    fn default() -> Self {
        Camera {
            projection: Projection::Orthographic,
        }
    }
}

/// Render settings of a scene file's `[render]` table.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RenderSettings {
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// Linear RGB background.
    pub background: DVec3,
    /// Depth precision in scene units.
    pub epsilon: f64,
}

/// Default depth precision.
pub const DEFAULT_EPSILON: f64 = 1e-5;

impl Default for RenderSettings {
    fn default() -> Self {
        RenderSettings {
            width: 512,
            height: 512,
            background: DVec3::ZERO,
            epsilon: DEFAULT_EPSILON,
        }
    }
}

/// A whole scene.
#[derive(Clone, Debug, PartialEq)]
pub struct Scene {
    /// Name of the scene (file stem or built-in name), used for default output names.
    pub name: String,
    /// Render settings.
    pub render: RenderSettings,
    /// The camera.
    pub camera: Camera,
    /// Lights (at least one).
    pub lights: Vec<Light>,
    /// Objects (at least one).
    pub objects: Vec<Object>,
    /// How objects combine; `None` means the union of all objects.
    pub combine: Option<Csg>,
    /// Scene bounds; `None` means the default (the cube for perspective cameras, the view
    /// volume for the orthographic camera).
    pub bounds: Option<Aabb>,
}

impl Scene {
    /// A scene of the given objects with every other setting at its default.
    pub fn new(name: impl Into<String>, objects: Vec<Object>) -> Self {
        Scene {
            name: name.into(),
            render: RenderSettings::default(),
            camera: Camera::default(),
            lights: vec![Light::default()],
            objects,
            combine: None,
            bounds: None,
        }
    }

    /// The set-operation tree in effect (the explicit one, or the union of all objects).
    pub fn csg(&self) -> Option<Csg> {
        self.combine
            .clone()
            .or_else(|| Csg::union_of(self.objects.len()))
    }

    /// Total number of perturbations over all objects.
    pub fn perturbation_count(&self) -> usize {
        self.objects
            .iter()
            .map(|o| o.form.perturbations.len())
            .sum()
    }
}
