//! The exact reference: first hits computed in f64 from the polynomials along each ray, without
//! the subdivision or the enclosures of [`fbs_core::bound`] that the backends use.
//!
//! Rays come from [`fbs_core::RayGen`] (the camera conventions of docs/conventions.md); the
//! solid along each ray is the exact set of [`trace::Tracer`]; the first hit is the start of its
//! first span. A span starting at `tmin` is the cut face (the ray starts inside a solid), with
//! normal `ray.entry_normal`; otherwise the normal is `-∇F/|∇F|` of the object whose surface
//! starts the span (`+∇F/|∇F|` when it entered negated, as the subtrahend of a difference).
//!
//! Besides the [`Frame`], every hit records how well-defined it is ([`RefHit::edge_distance`],
//! [`RefHit::cos_incidence`]), and [`Reference::near_tangent`] says whether a pixel is a
//! silhouette at a given scale. The suite uses these to excuse the few pixels where a correct
//! backend may legitimately differ; see the crate documentation.

pub mod poly;
pub mod spans;
pub mod trace;

use std::time::Instant;

use fbs_core::camera::clip;
use fbs_core::glam::DVec3;
use fbs_core::shade::{shade, to_rgba8};
use fbs_core::unit;
use fbs_core::{
    FlatScene, Frame, FrameStats, Ray, RayCaster, RayGen, RenderError, View, ViewError,
};

use spans::Edge;
use trace::{Hit, Tracer};

/// Depth jumps under a lateral shift of δ that are larger than `δ / GRAZING_COS` mark a pixel as
/// near-tangent: a smooth surface seen at incidence θ moves by `δ tan θ < δ / cos θ`, so this
/// triggers only at occlusion boundaries, at (near-)double roots, and where `cos θ` < 0.02
/// (within about 1.1° of grazing), where the depth is ill-conditioned.
pub const GRAZING_COS: f64 = 0.02;

/// The reference's answer for one pixel that hits.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RefHit {
    /// Ray parameter of the first hit.
    pub t: f64,
    /// Unit outward normal.
    pub normal: DVec3,
    /// The object whose colour shades the pixel.
    pub object: u32,
    /// The active operand `(object, negated)` whose surface is hit; `None` for the cut face.
    pub surface: Option<(u32, bool)>,
    /// `|normal · dir|`, the cosine of the incidence angle.
    pub cos_incidence: f64,
    /// How far (scene units) the hit lies from a place where the operand that decides the normal
    /// changes: for a surface hit, the smaller of `t - tmin` (the cut face) and, over the other
    /// objects, the distance estimate `|F_j| / |∇F_j|` to their surfaces (CSG edges); for a cut
    /// face hit, the distance estimate from the entry point to every object's surface.
    pub edge_distance: f64,
}

/// The reference rendering of one scene and view.
pub struct Reference {
    scene: FlatScene,
    view: View,
    rays: RayGen,
    /// Per pixel (row-major): the hit, or `None`.
    pub pixels: Vec<Option<RefHit>>,
    /// The reference frame: depth (f32 of t), normals, shaded RGBA.
    pub frame: Frame,
}

/// Two unit vectors orthogonal to `d` and to each other.
fn basis(d: DVec3) -> (DVec3, DVec3) {
    let helper = if d[0].abs() < 0.9 { DVec3::X } else { DVec3::Y };
    let u = unit(helper.cross(d)).unwrap_or(DVec3::X);
    let v = d.cross(u);
    (u, v)
}

fn distance_estimate(scene: &FlatScene, obj: u32, p: DVec3) -> f64 {
    let v = scene.eval_object(obj, p);
    let g = scene.grad_object(obj, p).length();
    if g > 0.0 {
        v.abs() / g
    } else if v == 0.0 {
        0.0
    } else {
        f64::INFINITY
    }
}

impl Reference {
    /// Render the reference for a scene and view.
    pub fn render(scene: &FlatScene, view: &View) -> Result<Reference, ViewError> {
        let start = Instant::now();
        let rays = RayGen::new(&view.camera, view.width, view.height, scene.bounds)?;
        let background = to_rgba8(scene.background);
        let mut frame = Frame::empty(view.width, view.height, background);
        let mut pixels = vec![None; view.pixels()];
        let mut tracer = Tracer::new(scene);
        for row in 0..view.height {
            for col in 0..view.width {
                let i = row as usize * view.width as usize + col as usize;
                let ray = rays.ray(row, col);
                let Some(hit) = tracer.first_hit(&ray) else {
                    continue;
                };
                let h = describe(scene, &ray, hit);
                frame.depth[i] = h.t as f32;
                frame.normals[i] = h.normal.as_vec3().to_array();
                // The object's colour, or its terms' colours blended at the hit.
                let albedo = scene.albedo(h.object, ray.at(h.t));
                let view_dir = ray.dir.map(|v| -v);
                frame.rgba[i] = to_rgba8(shade(albedo, h.normal, view_dir, &scene.lights));
                pixels[i] = Some(h);
            }
        }
        frame.stats = FrameStats {
            frame_ms: start.elapsed().as_secs_f64() * 1e3,
            hit_pixels: frame.count_hits(),
            ..FrameStats::default()
        };
        Ok(Reference {
            scene: scene.clone(),
            view: *view,
            rays,
            pixels,
            frame,
        })
    }

    /// The scene.
    pub fn scene(&self) -> &FlatScene {
        &self.scene
    }

    /// The view.
    pub fn view(&self) -> &View {
        &self.view
    }

    /// The pixel's ray.
    pub fn ray(&self, row: u32, col: u32) -> Ray {
        self.rays.ray(row, col)
    }

    /// The reference hit of a pixel.
    pub fn hit(&self, row: u32, col: u32) -> Option<&RefHit> {
        self.pixels[row as usize * self.view.width as usize + col as usize].as_ref()
    }

    /// The first hit of an arbitrary ray, described like a pixel's.
    pub fn trace(&self, ray: &Ray) -> Option<RefHit> {
        Tracer::new(&self.scene)
            .first_hit(ray)
            .map(|h| describe(&self.scene, ray, h))
    }

    /// Whether the pixel is *near-tangent* at scale `delta`: some ray parallel to the pixel's
    /// ray, shifted sideways by `delta` (8 directions around it, clipped to the same bounds),
    /// differs from it in hit status, or its depth differs by more than `delta / GRAZING_COS`.
    ///
    /// A pixel away from every silhouette keeps its hit and moves its depth smoothly under such
    /// shifts; one whose ray passes within about `delta` of a tangency (a silhouette of an
    /// object or of a set operation, the rim where a solid leaves the bounds, a bump that
    /// grazes the ray in front of the body) does not. These are the pixels where a backend
    /// that is exact to within `delta` may legitimately report another hit status or depth.
    pub fn near_tangent(&self, row: u32, col: u32, delta: f64) -> bool {
        let ray = self.ray(row, col);
        let here = self.hit(row, col).map(|h| h.t);
        let mut tracer = Tracer::new(&self.scene);
        let (u, v) = basis(ray.dir);
        let bounds = self.rays.bounds();
        for k in 0..8 {
            let (s, c) = (k as f64 * std::f64::consts::FRAC_PI_4).sin_cos();
            let o = [0, 1, 2].map(|i| ray.origin[i] + delta * (c * u[i] + s * v[i]));
            let shifted = clip(DVec3::from_array(o), ray.dir, &bounds);
            let there = tracer.first_hit(&shifted).map(|h: Hit| h.t);
            match (here, there) {
                (Some(a), Some(b)) if (a - b).abs() <= delta / GRAZING_COS => {}
                (None, None) => {}
                _ => return true,
            }
        }
        false
    }

    /// [`Reference::near_tangent`] for every pixel (row-major). Costs 8 more traces per pixel:
    /// the suite only asks about pixels where a backend differs.
    pub fn tangent_mask(&self, delta: f64) -> Vec<bool> {
        let w = self.view.width;
        (0..self.view.pixels())
            .map(|i| self.near_tangent(i as u32 / w, i as u32 % w, delta))
            .collect()
    }
}

/// Normal, colour object and conditioning of a hit.
fn describe(scene: &FlatScene, ray: &Ray, hit: Hit) -> RefHit {
    let p = ray.at(hit.t);
    let (normal, object, surface) = match hit.edge {
        Edge::Bound => (ray.entry_normal, scene.sample(p).object, None),
        Edge::Surface { object, negated } => {
            let g = scene.grad_object(object, p);
            let k = if negated { 1.0 } else { -1.0 };
            let n = unit(g).map(|u| k * u).unwrap_or(DVec3::NAN);
            (n, object, Some((object, negated)))
        }
    };
    let mut edge_distance = f64::INFINITY;
    match surface {
        None => {
            for j in 0..scene.objects.len() as u32 {
                edge_distance = edge_distance.min(distance_estimate(scene, j, p));
            }
        }
        Some((obj, _)) => {
            edge_distance = hit.t - ray.tmin;
            for j in (0..scene.objects.len() as u32).filter(|&j| j != obj) {
                edge_distance = edge_distance.min(distance_estimate(scene, j, p));
            }
        }
    }
    RefHit {
        t: hit.t,
        normal,
        object,
        surface,
        cos_incidence: normal.dot(ray.dir).abs(),
        edge_distance,
    }
}

/// The reference as a backend (it passes the suite trivially; the suite's own tests use it).
#[derive(Clone, Copy, Debug, Default)]
pub struct ReferenceCaster;

impl RayCaster for ReferenceCaster {
    fn name(&self) -> &str {
        "reference"
    }

    fn device(&self) -> String {
        "exact f64 reference (fbs-tests), 1 thread".into()
    }

    fn render(&mut self, scene: &FlatScene, view: &View) -> Result<Frame, RenderError> {
        Ok(Reference::render(scene, view)?.frame)
    }
}
