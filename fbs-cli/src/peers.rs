//! Peer renderers, run side by side with fbs (cargo feature `peers`).
//!
//! [`FidgetCaster`] renders a [`FlatScene`] with [fidget](https://github.com/mkeeter/fidget)
//! 0.5 (its JIT evaluator and its 3D voxel renderer, `fidget::raster::voxel`), behind the same
//! [`RayCaster`] interface as fbs's own backends, so `fbs-bench accuracy`, `stability`, `paper`
//! and `scaling` time it on the same scenes, at the same image size and with the same threads,
//! and judge its frames with the same exact reference.
//!
//! # How a scene becomes a fidget shape
//!
//! Each object's free form `F'(X) = F(X) + Σ f_i max(Q_i(X), 0)³` is written as one fidget
//! expression (every quadric monomial, `max`, a square and a product per perturbation; sums
//! as balanced trees), the postfix set-operation program as `max`/`min`/negation, and the whole
//! is negated, because fidget's inside is negative and fbs's is positive. fidget simplifies the
//! tape per tile by itself: a `max(Q, 0)` that is 0 over a tile drops its perturbation there,
//! which is fidget's form of fbs's per-cell active lists. The compiled shape is kept across
//! frames of the same scene (like a GPU backend keeps its buffers), so a frame's time is the
//! render, not the JIT compilation.
//!
//! # How the view becomes fidget's voxel grid
//!
//! fidget renders a `W × H × D` voxel grid through a 4×4 (projective) screen-to-model matrix
//! and reports, per pixel, the first voxel from the front whose centre is inside and the
//! gradient there. The matrix is built so that voxel column `(i, j)` is exactly fbs's ray of
//! pixel (row `j`, column `i`) (docs/conventions.md): for the orthographic camera voxel `k` sits
//! at `z = zlo + (k + ½) dz` over the view volume's depth; for a perspective camera the voxel
//! centres lie on the pixel's ray at parameters whose reciprocal is affine in `k` (the usual
//! perspective depth), between the nearest and farthest points of the bounds, and the shape
//! is intersected with the bounds box. `D` defaults to the image height (cubic voxels for the
//! orthographic camera), fidget's own convention.
//!
//! The depth reported is the midpoint between the last outside and the first inside voxel
//! centre, converted back to fbs's ray parameter `t`, so its error is up to half a voxel; the
//! normal is fidget's gradient (with respect to the voxel coordinates) mapped back to scene
//! space through the inverse transpose of the grid's Jacobian. Colours are fbs's shading
//! ([`fbs_core::shade`]) of that normal. Pixels whose ray misses the bounds are misses.
//! fidget's work counters are not exposed, so [`FrameStats`] counts only hit pixels.

use std::time::Instant;

use fbs_core::glam::{DMat3, DVec3, Vec3};
use fbs_core::model::{Aabb, Projection};
use fbs_core::quadric::{coef, Quadric};
use fbs_core::unit;
use fbs_core::{shade, FlatScene, Frame, FrameStats, Op, RayCaster, RayGen, RenderError, View};
use fidget::context::{Context, Node};
use fidget::jit::JitShape;
use fidget::raster::voxel::{self, EvalConfig, RenderConfig};
use fidget::render::{ThreadPool, VoxelSize};
use fidget::shape::BoundShape;
use nalgebra::Matrix4;
use rayon::prelude::*;

/// The fidget version this peer is built against (the crate is pinned in Cargo.toml).
pub const FIDGET_VERSION: &str = "0.5.1";

/// fidget 0.5 (JIT evaluator, voxel renderer) as a [`RayCaster`].
pub struct FidgetCaster {
    pool: ThreadPool,
    threads: usize,
    depth: Option<u32>,
    cache: Option<Compiled>,
}

struct Compiled {
    scene: FlatScene,
    clip: Option<Aabb>,
    shape: JitShape,
}

impl FidgetCaster {
    /// A fidget renderer on `threads` threads (`None`: every logical CPU), with `D` = image
    /// height voxels in depth.
    pub fn new(threads: Option<usize>) -> Result<Self, RenderError> {
        Self::with_depth(threads, None)
    }

    /// As [`FidgetCaster::new`], with `depth` voxels along each ray (`None`: the image height).
    pub fn with_depth(threads: Option<usize>, depth: Option<u32>) -> Result<Self, RenderError> {
        if depth == Some(0) {
            return Err(RenderError::Backend(
                "fidget: the voxel depth must be at least 1".into(),
            ));
        }
        let mut b = rayon::ThreadPoolBuilder::new();
        if let Some(n) = threads {
            b = b.num_threads(n.max(1));
        }
        let pool = b
            .build()
            .map_err(|e| RenderError::Backend(format!("fidget: thread pool: {e}")))?;
        let threads = pool.current_num_threads();
        Ok(FidgetCaster {
            pool: ThreadPool::Custom(pool),
            threads,
            depth,
            cache: None,
        })
    }

    /// The compiled shape of `scene` clipped to `clip`, compiling it on first use.
    fn shape(&mut self, scene: &FlatScene, clip: Option<Aabb>) -> Result<JitShape, RenderError> {
        if let Some(c) = &self.cache {
            if c.clip == clip && c.scene == *scene {
                return Ok(c.shape.clone());
            }
        }
        let mut ctx = Context::new();
        let root = build(&mut ctx, scene, clip).map_err(backend_error)?;
        let shape = JitShape::new(&ctx, root).map_err(backend_error)?;
        self.cache = Some(Compiled {
            scene: scene.clone(),
            clip,
            shape: shape.clone(),
        });
        Ok(shape)
    }
}

fn backend_error(e: impl std::fmt::Display) -> RenderError {
    RenderError::Backend(format!("fidget: {e}"))
}

impl RayCaster for FidgetCaster {
    fn name(&self) -> &str {
        "fidget"
    }

    fn device(&self) -> String {
        format!(
            "fidget {FIDGET_VERSION} JIT voxel renderer on {} ({} threads)",
            fbs_cpu::cpu_model(),
            self.threads
        )
    }

    fn render(&mut self, scene: &FlatScene, view: &View) -> Result<Frame, RenderError> {
        let rays = RayGen::new(&view.camera, view.width, view.height, scene.bounds)?;
        let depth = self.depth.unwrap_or(view.height);
        let grid = Grid::new(view, &rays, depth)?;
        let shape = self.shape(scene, grid.clip())?;

        let t0 = Instant::now();
        let size = VoxelSize::new(view.width, view.height, depth);
        let screen = size.screen_to_world().cast::<f64>();
        let to_screen = screen
            .try_inverse()
            .ok_or_else(|| backend_error("singular screen matrix"))?;
        let m = grid.matrix();
        let config = RenderConfig {
            image_size: size,
            world_to_model: (m * to_screen).cast::<f32>(),
        };
        let eval = EvalConfig {
            threads: Some(&self.pool),
            ..Default::default()
        };
        let bound = BoundShape::try_from(shape).map_err(backend_error)?;
        let image = voxel::render(bound, &config, &eval)
            .ok_or_else(|| backend_error("render cancelled"))?;
        let (pixels, _) = image.take();

        let bg = shade::to_rgba8(scene.background);
        let mut frame = Frame::empty(view.width, view.height, bg);
        let w = view.width as usize;
        let single_colour = (scene.objects.len() == 1).then(|| scene.objects[0].color);
        self.pool.run(|| {
            frame
                .depth
                .par_chunks_mut(w)
                .zip(frame.normals.par_chunks_mut(w))
                .zip(frame.rgba.par_chunks_mut(w))
                .enumerate()
                .for_each(|(row, ((depth_row, normal_row), rgba_row))| {
                    for col in 0..w {
                        let px = &pixels[row * w + col];
                        if px.depth == 0 {
                            continue;
                        }
                        let ray = rays.ray(row as u32, col as u32);
                        if !ray.is_live() {
                            continue;
                        }
                        let t = grid.depth(col as f64, row as f64, px.depth as f64);
                        let Some(n) =
                            grid.normal(col as f64, row as f64, px.depth as f64 - 1.0, px.normal)
                        else {
                            continue;
                        };
                        let p = ray.at(t);
                        let albedo = match single_colour {
                            Some(c) => c,
                            None => scene.objects[scene.sample(p).object as usize].color,
                        };
                        let v = -ray.dir;
                        depth_row[col] = t as f32;
                        normal_row[col] = [n[0] as f32, n[1] as f32, n[2] as f32];
                        rgba_row[col] = shade::to_rgba8(shade::shade(albedo, n, v, &scene.lights));
                    }
                });
        });
        frame.stats = FrameStats {
            frame_ms: t0.elapsed().as_secs_f64() * 1e3,
            hit_pixels: frame.count_hits(),
            ..FrameStats::default()
        };
        Ok(frame)
    }
}

/// The voxel grid of a view: voxel `(i, j, k)` (column, row, depth from the back) to scene
/// space, and back.
#[derive(Clone, Copy, Debug)]
enum Grid {
    /// Voxel centre `(a(-1 + (2i+1)/W), 1 - (2j+1)/H, zlo + (k + ½) dz)`.
    Ortho {
        w: f64,
        h: f64,
        a: f64,
        zlo: f64,
        dz: f64,
    },
    /// Voxel centre `eye + dir(i, j) / u(k)`, `dir(i, j) = d0 + i di + j dj` (unnormalised),
    /// `u(k) = u_far + (k + ½) du`.
    Persp {
        eye: DVec3,
        d0: DVec3,
        di: DVec3,
        dj: DVec3,
        u_far: f64,
        du: f64,
        bounds: Aabb,
    },
}

impl Grid {
    fn new(view: &View, rays: &RayGen, depth: u32) -> Result<Grid, RenderError> {
        let (w, h) = (view.width as f64, view.height as f64);
        let d = depth as f64;
        let b = rays.bounds();
        Ok(match view.camera.projection {
            Projection::Orthographic => Grid::Ortho {
                w,
                h,
                a: w / h,
                zlo: b.min[2],
                dz: (b.max[2] - b.min[2]) / d,
            },
            Projection::Perspective {
                eye,
                target,
                up,
                fov_y,
            } => {
                // The same frame as RayGen (checked by a test).
                let fwd =
                    unit(target - eye).ok_or_else(|| backend_error("eye and target coincide"))?;
                let right = unit(fwd.cross(up))
                    .ok_or_else(|| backend_error("up is parallel to the view direction"))?;
                let up = right.cross(fwd);
                let ty = (fov_y.to_radians() * 0.5).tan();
                let tx = ty * w / h;
                let di = right * (2.0 * tx / w);
                let dj = up * (-2.0 * ty / h);
                let d0 = fwd + (right * (tx * (1.0 / w - 1.0)) + up * (ty * (1.0 - 1.0 / h)));
                // Ray parameters s along the unnormalised directions (t = s |dir|, |dir| >= 1):
                // every clipped segment lies in [t_near / |dir|max, t_far].
                let (t_near, t_far) = rays.t_range();
                let corner = (1.0 + tx * tx + ty * ty).sqrt();
                let s_far = t_far.max(1e-9);
                let s_near = (t_near / corner).max(s_far * 1e-4);
                let (u_near, u_far) = (1.0 / s_near, 1.0 / s_far);
                Grid::Persp {
                    eye,
                    d0,
                    di,
                    dj,
                    u_far,
                    du: (u_near - u_far) / d,
                    bounds: b,
                }
            }
        })
    }

    /// The box the shape is intersected with (perspective only: the orthographic grid spans
    /// the view volume's depth exactly, and pixels outside the bounds are misses).
    fn clip(&self) -> Option<Aabb> {
        match *self {
            Grid::Ortho { .. } => None,
            Grid::Persp { bounds, .. } => Some(bounds),
        }
    }

    /// Rows of the homogeneous map `(i, j, k, 1)` → scene space.
    fn matrix(&self) -> Matrix4<f64> {
        match *self {
            Grid::Ortho { w, h, a, zlo, dz } => Matrix4::new(
                2.0 * a / w,
                0.0,
                0.0,
                a * (1.0 / w - 1.0),
                0.0,
                -2.0 / h,
                0.0,
                1.0 - 1.0 / h,
                0.0,
                0.0,
                dz,
                zlo + 0.5 * dz,
                0.0,
                0.0,
                0.0,
                1.0,
            ),
            Grid::Persp {
                eye,
                d0,
                di,
                dj,
                u_far,
                du,
                ..
            } => {
                let u0 = u_far + 0.5 * du;
                let row = |m: usize| [di[m], dj[m], eye[m] * du, d0[m] + eye[m] * u0];
                let (r0, r1, r2) = (row(0), row(1), row(2));
                Matrix4::new(
                    r0[0], r0[1], r0[2], r0[3], r1[0], r1[1], r1[2], r1[3], r2[0], r2[1], r2[2],
                    r2[3], 0.0, 0.0, du, u0,
                )
            }
        }
    }

    /// fbs's ray parameter of the point halfway between voxel centres `kf - 1` and `kf` of
    /// column `(i, j)` (`kf` = fidget's depth value: first inside voxel + 1).
    fn depth(&self, i: f64, j: f64, kf: f64) -> f64 {
        match *self {
            Grid::Ortho { zlo, dz, .. } => 1.0 - (zlo + kf * dz),
            Grid::Persp {
                d0,
                di,
                dj,
                u_far,
                du,
                ..
            } => {
                let dir = d0 + (di * i + dj * j);
                dir.length() / (u_far + kf * du)
            }
        }
    }

    /// The unit scene-space direction of the gradient `g` (with respect to voxel coordinates)
    /// at voxel centre `(i, j, k)`: solves `Jᵀ n = g` for the grid's Jacobian `J`.
    fn normal(&self, i: f64, j: f64, k: f64, g: [f32; 3]) -> Option<DVec3> {
        let (ci, cj, ck) = match *self {
            Grid::Ortho { w, h, a, dz, .. } => (
                DVec3::new(2.0 * a / w, 0.0, 0.0),
                DVec3::new(0.0, -2.0 / h, 0.0),
                DVec3::new(0.0, 0.0, dz),
            ),
            Grid::Persp {
                d0,
                di,
                dj,
                u_far,
                du,
                ..
            } => {
                let u = u_far + (k + 0.5) * du;
                let dir = d0 + (di * i + dj * j);
                (di * (1.0 / u), dj * (1.0 / u), dir * (-du / (u * u)))
            }
        };
        // J has the columns ci, cj, ck: n = J⁻ᵀ g.
        let jac = DMat3::from_cols(ci, cj, ck);
        let det = jac.determinant();
        if det == 0.0 || !det.is_finite() {
            return None;
        }
        unit(jac.inverse().transpose() * Vec3::from_array(g).as_dvec3())
    }
}

/// The monomials of a quadric (x², y², z², xy, xz, yz, x, y, z), built once per shape.
struct Monomials {
    m: [Node; 9],
}

impl Monomials {
    fn new(ctx: &mut Context) -> Result<Self, fidget::context::BadNode> {
        let [x, y, z] = ctx.axes();
        Ok(Monomials {
            m: [
                ctx.square(x)?,
                ctx.square(y)?,
                ctx.square(z)?,
                ctx.mul(x, y)?,
                ctx.mul(x, z)?,
                ctx.mul(y, z)?,
                x,
                y,
                z,
            ],
        })
    }

    /// A quadric as a fidget expression. Where it has a centre (an invertible quadratic part:
    /// spheres, ellipsoids, hyperboloids, every perturbation of the built-in scenes) it is
    /// written about that centre, `Σ a (x - p)(y - p) + Q(p)`, the form a fidget user would
    /// write: interval arithmetic on the expanded monomials `a x² + b x` loses everything to
    /// the dependency problem on small tiles far from the origin, so that form would make
    /// fidget far slower than its users would see it, which would be unfair to fidget.
    fn quadric(&self, ctx: &mut Context, q: &Quadric) -> Result<Node, fidget::context::BadNode> {
        let Some(p) = centre(q) else {
            return self.monomial(ctx, q);
        };
        let c = &q.c;
        // Linear part about p: b + 2 A p (zero up to rounding).
        let lin = [
            c[coef::X] + 2.0 * c[coef::XX] * p[0] + c[coef::XY] * p[1] + c[coef::XZ] * p[2],
            c[coef::Y] + c[coef::XY] * p[0] + 2.0 * c[coef::YY] * p[1] + c[coef::YZ] * p[2],
            c[coef::Z] + c[coef::XZ] * p[0] + c[coef::YZ] * p[1] + 2.0 * c[coef::ZZ] * p[2],
        ];
        let mut d = [self.m[6], self.m[7], self.m[8]];
        for i in 0..3 {
            if p[i] != 0.0 {
                d[i] = ctx.sub(d[i], p[i] as f32)?;
            }
        }
        let mut terms = Vec::with_capacity(10);
        let quad = [
            (coef::XX, 0, 0),
            (coef::YY, 1, 1),
            (coef::ZZ, 2, 2),
            (coef::XY, 0, 1),
            (coef::XZ, 0, 2),
            (coef::YZ, 1, 2),
        ];
        for (k, a, b) in quad {
            if c[k] != 0.0 {
                let m = if a == b {
                    ctx.square(d[a])?
                } else {
                    ctx.mul(d[a], d[b])?
                };
                terms.push(ctx.mul(m, c[k] as f32)?);
            }
        }
        let scale = c.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        for i in 0..3 {
            if lin[i].abs() > 1e-12 * scale {
                terms.push(ctx.mul(d[i], lin[i] as f32)?);
            }
        }
        terms.push(ctx.constant(q.eval(p) as f32));
        sum(ctx, terms)
    }

    /// A quadric as the sum of its monomials (no centre: planes, cylinders, cones' kin).
    fn monomial(&self, ctx: &mut Context, q: &Quadric) -> Result<Node, fidget::context::BadNode> {
        let mut terms = Vec::with_capacity(10);
        for (i, &m) in self.m.iter().enumerate() {
            let c = q.c[i];
            if c == 1.0 {
                terms.push(m);
            } else if c != 0.0 {
                terms.push(ctx.mul(m, c as f32)?);
            }
        }
        if q.c[coef::C] != 0.0 || terms.is_empty() {
            terms.push(ctx.constant(q.c[coef::C] as f32));
        }
        sum(ctx, terms)
    }
}

/// The centre of a quadric (where its gradient vanishes), if its quadratic part is invertible.
fn centre(q: &Quadric) -> Option<DVec3> {
    let (a, b, _) = q.to_matrix();
    let rhs = -0.5 * b;
    let det = a.determinant();
    let scale = a.abs().to_cols_array().into_iter().fold(0.0f64, f64::max);
    if scale == 0.0 || det.abs() <= 1e-9 * scale.powi(3) {
        return None;
    }
    // Cramer's rule on the columns.
    let p = DVec3::new(
        DMat3::from_cols(rhs, a.y_axis, a.z_axis).determinant(),
        DMat3::from_cols(a.x_axis, rhs, a.z_axis).determinant(),
        DMat3::from_cols(a.x_axis, a.y_axis, rhs).determinant(),
    ) / det;
    p.is_finite().then_some(p)
}

/// A balanced sum (fidget's tapes and its interval bounds do not care about the order, but a
/// deep chain of 16 384 additions is slow to build and to simplify).
fn sum(ctx: &mut Context, mut terms: Vec<Node>) -> Result<Node, fidget::context::BadNode> {
    if terms.is_empty() {
        return Ok(ctx.constant(0.0));
    }
    while terms.len() > 1 {
        let mut next = Vec::with_capacity(terms.len().div_ceil(2));
        for pair in terms.chunks(2) {
            next.push(match pair {
                [a, b] => ctx.add(*a, *b)?,
                [a] => *a,
                _ => unreachable!("chunks of two"),
            });
        }
        terms = next;
    }
    Ok(terms[0])
}

/// The fidget expression of `-F'` (inside negative), intersected with `clip`.
fn build(
    ctx: &mut Context,
    scene: &FlatScene,
    clip: Option<Aabb>,
) -> Result<Node, fidget::context::BadNode> {
    let mono = Monomials::new(ctx)?;
    let mut objects = Vec::with_capacity(scene.objects.len());
    for (o, obj) in scene.objects.iter().enumerate() {
        let mut terms = vec![mono.quadric(ctx, &obj.base)?];
        for p in scene.object_perts(o as u32) {
            let q = mono.quadric(ctx, &p.q)?;
            let r = ctx.max(q, 0.0)?;
            let r2 = ctx.square(r)?;
            let r3 = ctx.mul(r2, r)?;
            terms.push(ctx.mul(r3, p.f as f32)?);
        }
        objects.push(sum(ctx, terms)?);
    }
    let mut stack: Vec<Node> = Vec::with_capacity(scene.stack_depth);
    for op in &scene.program {
        match *op {
            Op::Push(o) => stack.push(objects[o as usize]),
            op => {
                let (Some(b), Some(a)) = (stack.pop(), stack.pop()) else {
                    return Err(fidget::context::BadNode);
                };
                stack.push(match op {
                    Op::Union => ctx.max(a, b)?,
                    Op::Intersect => ctx.min(a, b)?,
                    _ => {
                        let nb = ctx.neg(b)?;
                        ctx.min(a, nb)?
                    }
                });
            }
        }
    }
    let root = stack.pop().ok_or(fidget::context::BadNode)?;
    let mut f = ctx.neg(root)?;
    if let Some(b) = clip {
        let axes = ctx.axes();
        for (i, &x) in axes.iter().enumerate() {
            let lo = ctx.sub(b.min[i] as f32, x)?;
            let hi = ctx.sub(x, b.max[i] as f32)?;
            let outside = ctx.max(lo, hi)?;
            f = ctx.max(f, outside)?;
        }
    }
    Ok(f)
}

#[cfg(test)]
mod tests {
    use super::*;
    use fbs_core::builtin;
    use fbs_core::model::Camera;

    fn view(w: u32, h: u32, camera: Camera) -> View {
        View {
            camera,
            ..View::new(w, h)
        }
    }

    /// The voxel columns are fbs's rays: voxel centres lie on the pixel's ray, and depth maps
    /// back to the ray parameter of the point.
    #[test]
    fn grid_columns_are_the_pixel_rays() {
        let cams = [
            Camera::default(),
            Camera {
                projection: Projection::Perspective {
                    eye: DVec3::new(0.3, 0.4, 3.0),
                    target: DVec3::new(0.0, 0.1, 0.0),
                    up: DVec3::new(0.0, 1.0, 0.0),
                    fov_y: 40.0,
                },
            },
        ];
        for cam in cams {
            let v = view(40, 30, cam);
            let rays = RayGen::new(&v.camera, v.width, v.height, None).unwrap();
            let grid = Grid::new(&v, &rays, 30).unwrap();
            let m = grid.matrix();
            for (row, col, k) in [(0u32, 0u32, 0.0), (29, 39, 29.0), (12, 7, 13.0)] {
                let p = m * nalgebra::Vector4::new(col as f64, row as f64, k, 1.0);
                let p = DVec3::new(p[0], p[1], p[2]) / p[3];
                let (o, d) = rays.ray_at(col as f64 + 0.5, row as f64 + 0.5);
                let op = p - o;
                let t = op.dot(d);
                let off = op - d * t;
                assert!(off.length() < 1e-9, "{cam:?} ({row},{col}): off ray");
                // the depth of "kf = k + ½" is the voxel centre's t
                let td = grid.depth(col as f64, row as f64, k + 0.5);
                assert!((td - t).abs() < 1e-9, "{cam:?}: depth {td} vs {t}");
            }
        }
    }

    /// The normal of a linear function's gradient, mapped back, is the function's direction.
    #[test]
    fn gradients_map_back_to_scene_space() {
        let cam = Camera {
            projection: Projection::Perspective {
                eye: DVec3::new(0.0, 0.0, 3.0),
                target: DVec3::new(0.0, 0.0, 0.0),
                up: DVec3::new(0.0, 1.0, 0.0),
                fov_y: 50.0,
            },
        };
        for cam in [Camera::default(), cam] {
            let v = view(32, 32, cam);
            let rays = RayGen::new(&v.camera, v.width, v.height, None).unwrap();
            let grid = Grid::new(&v, &rays, 32).unwrap();
            let m = grid.matrix();
            let n_true = DVec3::new(0.3, -0.5, 0.8).normalize();
            let f = |i: f64, j: f64, k: f64| {
                let p = m * nalgebra::Vector4::new(i, j, k, 1.0);
                n_true.dot(DVec3::new(p[0], p[1], p[2]) / p[3])
            };
            let (i, j, k) = (9.0, 20.0, 11.0);
            let e = 1e-4;
            let g = [
                ((f(i + e, j, k) - f(i - e, j, k)) / (2.0 * e)) as f32,
                ((f(i, j + e, k) - f(i, j - e, k)) / (2.0 * e)) as f32,
                ((f(i, j, k + e) - f(i, j, k - e)) / (2.0 * e)) as f32,
            ];
            let n = grid.normal(i, j, k, g).unwrap();
            assert!(n.dot(n_true) > 0.9999, "{cam:?}: {n:?}");
        }
    }

    /// fidget's sphere agrees with the closed form to within a voxel, with the right normals
    /// and the same mask away from the silhouette.
    #[test]
    fn fidget_renders_the_sphere() {
        let flat = FlatScene::lower(&builtin::sphere()).unwrap();
        let v = View::new(64, 64);
        let mut c = FidgetCaster::new(Some(2)).unwrap();
        let f = c.render(&flat, &v).unwrap();
        let rays = RayGen::new(&v.camera, 64, 64, None).unwrap();
        let mut hits = 0;
        for row in 0..64u32 {
            for col in 0..64u32 {
                let (o, _) = rays.ray_at(col as f64 + 0.5, row as f64 + 0.5);
                let r2 = o[0] * o[0] + o[1] * o[1];
                let i = (row * 64 + col) as usize;
                let d = f.depth[i];
                if r2 < 0.8f64.powi(2) - 0.05 {
                    hits += 1;
                    let t = 1.0 - (0.64 - r2).sqrt();
                    assert!(
                        (d as f64 - t).abs() <= 2.0 / 64.0,
                        "({row},{col}) {d} vs {t}"
                    );
                    let p = [o[0], o[1], 1.0 - t];
                    let n = f.normals[i];
                    let c = (n[0] as f64 * p[0] + n[1] as f64 * p[1] + n[2] as f64 * p[2]) / 0.8;
                    assert!(c > 0.99, "({row},{col}) normal {n:?}");
                } else if r2 > 0.8f64.powi(2) + 0.05 {
                    assert!(d.is_nan(), "({row},{col}) false hit {d}");
                }
            }
        }
        assert!(hits > 1500, "{hits} hits");
        assert_eq!(f.stats.hit_pixels, f.count_hits());
    }

    /// Perturbations and the sign convention: the bumped sphere, against fbs-cpu.
    #[test]
    fn fidget_matches_fbs_on_perturbed_csg() {
        let flat = FlatScene::lower(&builtin::bumps(8)).unwrap();
        let v = View::new(48, 48);
        let mut fid = FidgetCaster::new(Some(1)).unwrap();
        let a = fid.render(&flat, &v).unwrap();
        let mut cpu = fbs_cpu::CpuCaster::new(Some(1)).unwrap();
        let b = cpu.render(&flat, &v).unwrap();
        let mut same_mask = 0;
        for i in 0..a.depth.len() {
            let (da, db) = (a.depth[i], b.depth[i]);
            if da.is_nan() == db.is_nan() {
                same_mask += 1;
                if !da.is_nan() {
                    assert!((da - db).abs() <= 3.0 / 48.0, "pixel {i}: {da} vs {db}");
                }
            }
        }
        assert!(same_mask as f64 >= 0.97 * a.depth.len() as f64);
        // a second frame reuses the compiled shape and gives the same image
        let again = fid.render(&flat, &v).unwrap();
        assert_eq!(again.image_hash(), a.image_hash());
    }

    /// The centred form is the same function as the monomial form.
    #[test]
    fn centred_quadrics_are_the_same_function() {
        let qs = [
            Quadric::sphere(DVec3::new(0.3, -0.2, 0.5), 0.4),
            Quadric::ellipsoid(DVec3::new(0.1, 0.2, -0.3), DVec3::new(0.5, 0.3, 0.7)),
            Quadric {
                c: [1.0, -2.0, 0.5, 0.3, -0.1, 0.2, 0.4, -0.6, 0.1, -0.3],
            },
            Quadric {
                c: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 2.0, -1.0, 0.5],
            },
        ];
        for q in qs {
            let mut ctx = Context::new();
            let mono = Monomials::new(&mut ctx).unwrap();
            let n = mono.quadric(&mut ctx, &q).unwrap();
            for p in [[0.0, 0.0, 0.0], [0.7, -0.4, 0.2], [-0.9, 0.9, -0.5]] {
                let v = ctx
                    .eval_xyz(n, p[0] as f32, p[1] as f32, p[2] as f32)
                    .unwrap() as f64;
                assert!(
                    (v - q.eval(DVec3::from_array(p))).abs() < 1e-5,
                    "{q:?} at {p:?}: {v} vs {}",
                    q.eval(DVec3::from_array(p))
                );
            }
        }
        assert!(centre(&Quadric::sphere(DVec3::new(0.3, -0.2, 0.5), 0.4)).is_some());
        assert!(centre(&Quadric {
            c: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 2.0, -1.0, 0.5]
        })
        .is_none());
    }

    #[test]
    fn zero_depth_is_an_error() {
        assert!(FidgetCaster::with_depth(Some(1), Some(0)).is_err());
    }
}
