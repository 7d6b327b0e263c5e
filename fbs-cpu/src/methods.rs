//! Ray solvers other than the paper's, for speed-against-accuracy comparisons
//! (`fbs render --method M`). All of them share phase 1 of the subdivision (the image quadtree
//! down to 16 × 16 tiles with per-tile active lists), so they differ only in how a ray's first
//! root is found, and all use the same hit record and shading.
//!
//! - **march**: fixed-step ray marching: `steps` samples over the ray's segment, the first
//!   sign change (outside to inside) refined by bisection to epsilon. Misses features thinner
//!   than a step and roots without a sign change (tangencies).
//! - **sphere**: sphere tracing with a Lipschitz bound. The bound L is derived from the scene per
//!   tile: the enclosure of the directional derivative along the tile's rays over the tile's cell
//!   (see `fbs_core::bound::slope_objects`), times an override `factor`. A step of `|F| / L`
//!   cannot cross the surface when L is a true bound; `factor < 1` makes it overshoot (wrong
//!   or missed hits), large L makes it crawl and run out of `max_steps` (missed hits at grazing
//!   angles).
//! - **analytic**: exact ray–quadric intersection per pixel for scenes of plain quadrics (no
//!   perturbations), the set operations on interval lists: the floor of this job.

use fbs_core::bound::{
    enclose_objects, enclose_program_with_slope, slope_objects, Counters, QuadricBound,
};
use fbs_core::{FlatScene, Op, Ray, RayGen};

use crate::frame::Output;
use crate::hit::{hit_at, Hit};
use crate::packet::Packets;
use crate::plan::Tile;
use crate::ray::RayTerms;
use crate::roots::{first_nonnegative, RESOLUTION};
use crate::tile::{tile_rays_into, Scratch, TileWork};

/// How rays are solved (`fbs render --method`).
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub enum Method {
    /// The paper's recursive subdivision with the Taylor bound about the cell centre (default).
    #[default]
    Taylor,
    /// The same subdivision with plain interval arithmetic on the monomials.
    Interval,
    /// Fixed-step ray marching with sign test and bisection.
    March {
        /// Samples per ray.
        steps: u32,
    },
    /// Sphere tracing with a Lipschitz bound derived per tile, times `factor`.
    Sphere {
        /// Override factor of the derived bound (1 = as derived).
        factor: f64,
        /// Step limit per ray.
        max_steps: u32,
    },
    /// Exact ray–quadric intersection, for scenes without perturbations.
    Analytic,
}

impl Method {
    /// Short name (`taylor`, `interval`, `march`, `sphere`, `analytic`).
    pub fn name(&self) -> &'static str {
        match self {
            Method::Taylor => "taylor",
            Method::Interval => "interval",
            Method::March { .. } => "march",
            Method::Sphere { .. } => "sphere",
            Method::Analytic => "analytic",
        }
    }
}

/// Render one tile with a per-ray method.
#[allow(clippy::too_many_arguments)]
pub(crate) fn render_tile<B: QuadricBound>(
    scene: &FlatScene,
    rays: &RayGen,
    eps: f64,
    tile: &Tile,
    scratch: &mut Scratch,
    method: Method,
    sink: &Output,
    packets: Packets,
) -> TileWork {
    // The closed form of one plain quadric under the orthographic camera: the ray packets of
    // the taylor method's plain tiles do exactly this (same root, normal and shading), so the
    // floor is measured with the same vector code as the method it is the floor of.
    #[cfg(target_arch = "x86_64")]
    if let ([Op::Push(o)], Method::Analytic, Some(simd), true) = (
        &scene.program[..],
        method,
        crate::packet::Simd::new(packets),
        rays.is_orthographic() && tile.active.is_empty(),
    ) {
        if let Some(work) = crate::tile::plain_tile(scene, rays, eps, tile, sink, simd, *o) {
            return work;
        }
    }
    let r = tile.rect;
    let mut pix = std::mem::take(&mut scratch.pix);
    tile_rays_into(rays, &r, &mut pix);
    let mut counters = Counters::default();
    // Sphere tracing: Lipschitz bounds along the tile's rays, per depth slab of about the
    // tile's lateral size (one bound over the whole depth would be needlessly loose).
    let mut slabs = Slabs {
        t0: tile.t0,
        dt: 0.0,
        bounds: Vec::new(),
    };
    if let Method::Sphere { factor, .. } = method {
        let lateral = rays.pixel_footprint(tile.t1)
            * r.c1
                .saturating_sub(r.c0)
                .max(r.r1.saturating_sub(r.r0))
                .max(1) as f64;
        let n = (((tile.t1 - tile.t0) / lateral).ceil() as usize).clamp(1, 256);
        slabs.dt = (tile.t1 - tile.t0) / n as f64;
        let dir = rays.tile_dirs(r.c0, r.c1, r.r0, r.r1);
        let (mut child, mut objs, mut slopes, mut pairs) =
            (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        for k in 0..n {
            let (a, b) = (
                tile.t0 + slabs.dt * k as f64,
                tile.t0 + slabs.dt * (k + 1) as f64,
            );
            let cell = rays.tile_cell(r.c0, r.c1, r.r0, r.r1, a, b);
            enclose_objects::<B>(
                scene,
                &cell,
                &tile.active,
                &mut child,
                &mut objs,
                &mut counters,
            );
            slope_objects::<B>(scene, &cell, &dir, &child, &mut slopes, &mut counters);
            let (_, d) = enclose_program_with_slope(&scene.program, &objs, &slopes, &mut pairs);
            slabs
                .bounds
                .push((d.lo.abs().max(d.hi.abs()) * factor).max(1e-300));
        }
    }
    let mut hits = 0;
    let w = r.cols() as usize;
    for (k, ray) in pix.iter().enumerate() {
        let (row, col) = (r.r0 + (k / w) as u32, r.c0 + (k % w) as u32);
        if !ray.is_live() {
            sink.out.misses(sink.index(row, col), 1);
            continue;
        }
        let terms = &mut scratch.terms;
        // The analytic method restricts the quadrics itself and needs no loaded terms.
        if method != Method::Analytic {
            terms.load(scene, ray, &tile.active);
        }
        let hit = match method {
            Method::March { steps } => march(
                scene,
                ray,
                terms,
                &tile.active,
                steps.max(1),
                eps,
                &mut counters,
            ),
            Method::Sphere { max_steps, .. } => sphere(
                scene,
                ray,
                terms,
                &tile.active,
                &slabs,
                max_steps,
                eps,
                &mut counters,
            ),
            Method::Analytic => analytic(scene, ray, terms, &tile.active, &mut counters),
            // The subdivision methods go through `crate::tile::render_tile` (see `crate::render`).
            Method::Taylor | Method::Interval => unreachable!("not a per-ray method"),
        };
        match hit {
            Some(h) => {
                sink.hit(row, col, ray.dir, &h);
                hits += 1;
            }
            None => sink.out.misses(sink.index(row, col), 1),
        }
    }
    scratch.pix = pix;
    TileWork { counters, hits }
}

fn march(
    scene: &FlatScene,
    ray: &Ray,
    terms: &mut RayTerms,
    active: &[u32],
    steps: u32,
    eps: f64,
    counters: &mut Counters,
) -> Option<Hit> {
    let p = &scene.program;
    let per = terms.count();
    let (t0, t1) = (ray.tmin, ray.tmax);
    counters.terms += per;
    if terms.eval(p, t0).0 >= 0.0 {
        return Some(hit_at(scene, &scene.program, ray, t0, active, terms.vals()));
    }
    let dt = (t1 - t0) / steps as f64;
    for k in 1..=steps {
        let t = if k == steps { t1 } else { t0 + dt * k as f64 };
        counters.cells += 1;
        counters.terms += per;
        if terms.eval(p, t).0 >= 0.0 {
            // Bisection to a thousandth of epsilon, never below what f64 resolves at t (a
            // bracket at the f64 spacing would not shrink): at most log2(dt / tol) steps,
            // fewer than 50 for any depth f64 holds; the midpoint test ends it regardless.
            let (mut lo, mut hi) = (t - dt, t);
            let tol = (eps * 1e-3).max(RESOLUTION * (1.0 + hi.abs()));
            while hi - lo > tol {
                let m = 0.5 * (lo + hi);
                if !(m > lo && m < hi) {
                    break;
                }
                counters.terms += per;
                if terms.eval(p, m).0 >= 0.0 {
                    hi = m;
                } else {
                    lo = m;
                }
            }
            return Some(hit_at(scene, &scene.program, ray, hi, active, terms.vals()));
        }
    }
    None
}

/// Lipschitz bounds of F along a tile's rays, per depth slab `[t0 + k dt, t0 + (k+1) dt]`.
struct Slabs {
    t0: f64,
    dt: f64,
    bounds: Vec<f64>,
}

#[allow(clippy::too_many_arguments)]
fn sphere(
    scene: &FlatScene,
    ray: &Ray,
    terms: &mut RayTerms,
    active: &[u32],
    slabs: &Slabs,
    max_steps: u32,
    eps: f64,
    counters: &mut Counters,
) -> Option<Hit> {
    let p = &scene.program;
    let per = terms.count();
    let mut t = ray.tmin;
    let last = slabs.bounds.len() - 1;
    // The slab index is carried along: recomputing it from t at a slab's end can land in the
    // same slab again through rounding, and the trace would stall there.
    let mut k = (((t - slabs.t0) / slabs.dt).floor().max(0.0) as usize).min(last);
    // At most `max_steps` steps (each a sample).
    for _ in 0..max_steps.max(1) {
        counters.cells += 1;
        counters.terms += per;
        let f = terms.eval(p, t).0;
        if f >= 0.0 {
            return Some(hit_at(scene, &scene.program, ray, t, active, terms.vals()));
        }
        // The bound holds inside the current slab: never step past its end.
        let end = slabs.t0 + slabs.dt * (k + 1) as f64;
        let step = -f / slabs.bounds[k];
        if step < eps {
            return Some(hit_at(
                scene,
                &scene.program,
                ray,
                t + step,
                active,
                terms.vals(),
            ));
        }
        if k < last && t + step >= end {
            t = end;
            k += 1;
        } else {
            t += step;
        }
        if t > ray.tmax {
            return None;
        }
    }
    None
}

/// `{t in [t0, t1] : a t² + b t + c >= 0}` as sorted disjoint intervals.
fn quadratic_set(a: f64, b: f64, c: f64, t0: f64, t1: f64, out: &mut Vec<(f64, f64)>) {
    out.clear();
    let mut push = |l: f64, h: f64| {
        let (l, h) = (l.max(t0), h.min(t1));
        if l <= h {
            out.push((l, h));
        }
    };
    let scale = a.abs().max(b.abs()).max(c.abs());
    if a.abs() <= 1e-14 * scale || a == 0.0 {
        if b == 0.0 {
            if c >= 0.0 {
                push(t0, t1);
            }
        } else if b > 0.0 {
            push(-c / b, f64::INFINITY);
        } else {
            push(f64::NEG_INFINITY, -c / b);
        }
        return;
    }
    let disc = b * b - 4.0 * a * c;
    if disc < 0.0 {
        if a > 0.0 {
            push(t0, t1);
        }
        return;
    }
    let sq = disc.sqrt();
    let q = -0.5 * (b + if b >= 0.0 { sq } else { -sq });
    let (mut r0, mut r1) = if q != 0.0 { (q / a, c / q) } else { (0.0, 0.0) };
    if r0 > r1 {
        std::mem::swap(&mut r0, &mut r1);
    }
    if a < 0.0 {
        push(r0, r1);
    } else {
        push(f64::NEG_INFINITY, r0);
        push(r1, f64::INFINITY);
    }
}

fn combine(a: &[(f64, f64)], b: &[(f64, f64)], op: Op, t0: f64, t1: f64) -> Vec<(f64, f64)> {
    let complement = |s: &[(f64, f64)]| {
        let mut out = Vec::new();
        let mut start = t0;
        for &(l, h) in s {
            if l > start {
                out.push((start, l));
            }
            start = start.max(h);
        }
        if start < t1 {
            out.push((start, t1));
        }
        out
    };
    let intersect = |x: &[(f64, f64)], y: &[(f64, f64)]| {
        let mut out = Vec::new();
        let (mut i, mut j) = (0, 0);
        while i < x.len() && j < y.len() {
            let (l, h) = (x[i].0.max(y[j].0), x[i].1.min(y[j].1));
            if l <= h {
                out.push((l, h));
            }
            if x[i].1 < y[j].1 {
                i += 1;
            } else {
                j += 1;
            }
        }
        out
    };
    match op {
        Op::Intersect => intersect(a, b),
        Op::Diff => intersect(a, &complement(b)),
        _ => {
            let mut all: Vec<(f64, f64)> = a.iter().chain(b).copied().collect();
            all.sort_by(|x, y| x.0.total_cmp(&y.0));
            let mut out: Vec<(f64, f64)> = Vec::new();
            for (l, h) in all {
                match out.last_mut() {
                    Some(last) if l <= last.1 => last.1 = last.1.max(h),
                    _ => out.push((l, h)),
                }
            }
            out
        }
    }
}

fn analytic(
    scene: &FlatScene,
    ray: &Ray,
    terms: &mut RayTerms,
    active: &[u32],
    counters: &mut Counters,
) -> Option<Hit> {
    let (t0, t1) = (ray.tmin, ray.tmax);
    counters.cells += 1;
    if let [Op::Push(o)] = scene.program[..] {
        // One quadric: the first point of {q >= 0} on [t0, t1], without interval lists.
        counters.terms += 1;
        let q = scene.objects[o as usize].base.along(ray.origin, ray.dir);
        let first = first_nonnegative(q.a, q.b, q.c, t0, t1)?;
        return Some(hit_at(
            scene,
            &scene.program,
            ray,
            first,
            active,
            terms.vals(),
        ));
    }
    let mut stack: Vec<Vec<(f64, f64)>> = Vec::with_capacity(scene.stack_depth);
    let mut set = Vec::new();
    for op in &scene.program {
        match *op {
            Op::Push(o) => {
                counters.terms += 1;
                let q = scene.objects[o as usize].base.along(ray.origin, ray.dir);
                quadratic_set(q.a, q.b, q.c, t0, t1, &mut set);
                stack.push(set.clone());
            }
            op => {
                let b = stack.pop()?;
                let a = stack.pop()?;
                stack.push(combine(&a, &b, op, t0, t1));
            }
        }
    }
    let first = stack.pop()?.first().copied()?;
    Some(hit_at(
        scene,
        &scene.program,
        ray,
        first.0,
        active,
        terms.vals(),
    ))
}
