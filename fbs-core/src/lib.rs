//! # fbs-core: function-based surfaces, the Taylor bound and the `RayCaster` trait
//!
//! A *function-based surface* (Vyatkin et al., "Fast ray casting of function-based surfaces") is
//! the boundary of a solid `F'(X) >= 0`, where `F'(X) = F(X) + Σ f_i R_i(X)` is a base
//! [`Quadric`] F perturbed by terms `f_i R_i` with `R_i = Q_i³` where the perturbing quadric
//! `Q_i >= 0` and 0 elsewhere. Solids combine by set operations ([`Csg`]): union `max`,
//! intersection `min`, difference `min(a, -b)`.
//!
//! This crate holds everything the backends share and nothing that needs a GPU:
//!
//! - the scene model ([`Scene`], [`Object`], [`FreeForm`], [`Perturbation`], [`Quadric`] with
//!   exact affine transforms) and its loader from TOML ([`load`]), with built-in scenes
//!   ([`builtin`]);
//! - the flat, backend-neutral form every backend consumes ([`FlatScene`]);
//! - the Taylor-bound enclosures of the paper, generalised to boxes, perturbations and set
//!   operations ([`bound`]), which reject cells that cannot hold the surface;
//! - camera rays ([`RayGen`]), shading ([`shade`]) and the [`RayCaster`] trait with its
//!   [`Frame`] and [`FrameStats`];
//! - output writers (PNG, NumPy `.npy`) that never leave half-written files ([`output`]).
//!
//! Points, directions and colours are glam's [`DVec3`](glam::DVec3), matrices
//! [`DMat3`](glam::DMat3) and transforms [`DAffine3`](glam::DAffine3), all f64; the crate
//! re-exports [`glam`]:
//!
//! ```
//! use fbs_core::glam::DVec3;
//! use fbs_core::{affine_from_srt, Quadric};
//!
//! let ball = Quadric::sphere(DVec3::new(0.1, 0.0, 0.0), 0.5); // 0.25 at the centre
//! let m = affine_from_srt(DVec3::ONE, DVec3::new(0.0, 0.0, 90.0), DVec3::new(0.0, 0.2, 0.0));
//! let moved = ball.transformed(&m);
//! let centre = m.transform_point3(DVec3::new(0.1, 0.0, 0.0));
//! assert!((moved.eval(centre) - 0.25).abs() < 1e-12);
//! ```
#![warn(missing_docs)]

/// The vector and matrix types of the API (`DVec3`, `DMat3`, `DAffine3`, …), re-exported.
pub use glam;

pub mod anim;
pub mod bound;
pub mod builtin;
pub mod camera;
pub mod flat;
pub mod gpu;
pub mod limits;
pub mod load;
pub mod model;
pub mod molecule;
pub mod output;
pub mod paint;
pub mod quadric;
pub mod raycaster;
pub mod shade;

pub use anim::{AnimatedScene, Clip, ClipShape, Ease, Track};
pub use bound::{Cell, Interval};
pub use camera::{PerspectiveFrame, Ray, RayGen, TileFrustum, ViewError};
pub use flat::{FlatObject, FlatPert, FlatScene, LowerError, Op, Sample};
pub use load::{load_animated, load_scene, SceneError};
pub use model::{
    Aabb, Camera, Csg, FreeForm, Light, Object, Perturbation, Projection, RenderSettings, Scene,
};
pub use quadric::{
    affine_from_srt, affine_inverse, unit, Ellipsoidal, Isotropic, Quadric, RayQuadratic,
};
pub use raycaster::{render_new, Frame, FrameStats, RayCaster, RenderError, View};
