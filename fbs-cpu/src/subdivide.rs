//! The view-volume subdivision: a quadtree over the image, binary subdivision along depth.

use fbs_core::bound::{
    enclose_objects, enclose_program, enclose_program_with_slope, slope_objects, Cell, Counters,
    Interval, QuadricBound,
};
use fbs_core::{Aabb, FlatScene, Frame, FrameStats, Ray, RayGen, Vec3};

use crate::ray::{self, Hit, RayTerms};

/// Tiles of the first phase are at most this many pixels on a side.
pub const TILE: u32 = 16;

/// A rectangle of pixels, inclusive bounds.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Rect {
    /// First column.
    pub c0: u32,
    /// Last column.
    pub c1: u32,
    /// First row.
    pub r0: u32,
    /// Last row.
    pub r1: u32,
}

impl Rect {
    fn cols(&self) -> u32 {
        self.c1 - self.c0 + 1
    }
    fn rows(&self) -> u32 {
        self.r1 - self.r0 + 1
    }
    /// Split along the longer side (columns on ties).
    fn split(&self) -> (Rect, Rect) {
        if self.cols() >= self.rows() {
            let m = self.c0 + self.cols() / 2;
            (Rect { c1: m - 1, ..*self }, Rect { c0: m, ..*self })
        } else {
            let m = self.r0 + self.rows() / 2;
            (Rect { r1: m - 1, ..*self }, Rect { r0: m, ..*self })
        }
    }
}

/// A tile of the second phase with the perturbations that may reach it.
#[derive(Clone, Debug)]
pub struct Tile {
    /// Its pixels.
    pub rect: Rect,
    /// Depth range holding every ray of the tile.
    pub t0: f64,
    /// End of the depth range.
    pub t1: f64,
    /// Active perturbations (global indices, sorted).
    pub active: Vec<u32>,
}

/// The cell of a tile's rays over `[t0, t1]`, clipped to the bounds (rays never leave them).
fn cell_of(rays: &RayGen, r: &Rect, t0: f64, t1: f64) -> Option<Cell> {
    let c = rays.tile_cell(r.c0, r.c1, r.r0, r.r1, t0, t1);
    let b: Aabb = rays.bounds();
    let bx = Aabb {
        min: c.min(),
        max: c.max(),
    }
    .intersect(&b);
    if (0..3).all(|i| bx.min[i] <= bx.max[i]) {
        Some(Cell::from_corners(bx.min, bx.max))
    } else {
        None
    }
}

/// Phase 1: the quadtree over the whole image down to [`TILE`]-sized tiles, each node enclosed
/// over the whole depth range. Tiles whose enclosure is negative (all outside) are dropped.
pub fn tiles<B: QuadricBound>(scene: &FlatScene, rays: &RayGen) -> (Vec<Tile>, FrameStats) {
    let (t0, t1) = rays.t_range();
    let root = Rect {
        c0: 0,
        c1: rays.width() - 1,
        r0: 0,
        r1: rays.height() - 1,
    };
    let all: Vec<u32> = (0..scene.perts.len() as u32).collect();
    let mut out = Vec::new();
    let mut counters = Counters::default();
    let mut objs = Vec::new();
    let mut stack = Vec::new();
    quad::<B>(
        scene,
        rays,
        root,
        t0,
        t1,
        &all,
        &mut out,
        &mut counters,
        &mut objs,
        &mut stack,
    );
    let stats = FrameStats {
        cell_tests: counters.cells,
        terms_evaluated: counters.terms,
        ..FrameStats::default()
    };
    (out, stats)
}

#[allow(clippy::too_many_arguments)]
fn quad<B: QuadricBound>(
    scene: &FlatScene,
    rays: &RayGen,
    r: Rect,
    t0: f64,
    t1: f64,
    active: &[u32],
    out: &mut Vec<Tile>,
    counters: &mut Counters,
    objs: &mut Vec<Interval>,
    stack: &mut Vec<Interval>,
) {
    let Some(cell) = cell_of(rays, &r, t0, t1) else {
        return;
    };
    let mut child = Vec::with_capacity(active.len());
    enclose_objects::<B>(scene, &cell, active, &mut child, objs, counters);
    let e = enclose_program(&scene.program, objs, stack);
    if e.hi < 0.0 {
        return;
    }
    if r.cols() <= TILE && r.rows() <= TILE {
        out.push(Tile {
            rect: r,
            t0,
            t1,
            active: child,
        });
        return;
    }
    let (a, b) = r.split();
    quad::<B>(scene, rays, a, t0, t1, &child, out, counters, objs, stack);
    quad::<B>(scene, rays, b, t0, t1, &child, out, counters, objs, stack);
}

/// Per-thread scratch space, reused across tiles.
pub struct Scratch {
    pub(crate) levels: Vec<Vec<u32>>,
    objs: Vec<Interval>,
    slopes: Vec<Interval>,
    pairs: Vec<(Interval, Interval)>,
    stack: Vec<Interval>,
    pub(crate) terms: RayTerms,
}

impl Scratch {
    /// Scratch for a scene.
    pub fn new(scene: &FlatScene) -> Self {
        Scratch {
            levels: Vec::new(),
            objs: Vec::with_capacity(scene.objects.len()),
            slopes: Vec::with_capacity(scene.objects.len()),
            pairs: Vec::with_capacity(scene.stack_depth),
            stack: Vec::with_capacity(scene.stack_depth),
            terms: RayTerms::new(scene),
        }
    }
}

/// What one tile resolved.
pub struct TileResult {
    rect: Rect,
    width: u32,
    hits: Vec<Option<Hit>>,
    background: [u8; 4],
    /// Work done.
    pub counters: Counters,
    shaded: Vec<[u8; 4]>,
}

impl TileResult {
    /// Copy the tile's pixels into the frame.
    pub fn write_into(&self, frame: &mut Frame) {
        let w = self.rect.cols() as usize;
        for (k, hit) in self.hits.iter().enumerate() {
            let (row, col) = (self.rect.r0 as usize + k / w, self.rect.c0 as usize + k % w);
            let i = row * self.width as usize + col;
            match hit {
                Some(h) => {
                    frame.depth[i] = h.t as f32;
                    frame.normals[i] = [h.normal[0] as f32, h.normal[1] as f32, h.normal[2] as f32];
                    frame.rgba[i] = self.shaded[k];
                }
                None => frame.rgba[i] = self.background,
            }
        }
    }
}

struct TileCtx<'a, B> {
    scene: &'a FlatScene,
    rays: &'a RayGen,
    eps: f64,
    rect: Rect,
    pix: Vec<Ray>,
    hits: Vec<Option<Hit>>,
    unresolved: usize,
    scratch: &'a mut Scratch,
    counters: Counters,
    _b: std::marker::PhantomData<B>,
}

/// Phase 2: resolve every pixel of one tile.
pub fn render_tile<B: QuadricBound>(
    scene: &FlatScene,
    rays: &RayGen,
    eps: f64,
    tile: &Tile,
    scratch: &mut Scratch,
) -> TileResult {
    let r = tile.rect;
    let pix = tile_rays(rays, &r);
    let n = pix.len();
    let unresolved = pix.iter().filter(|p| p.is_live()).count();
    if scratch.levels.is_empty() {
        scratch.levels.push(Vec::new());
    }
    scratch.levels[0].clear();
    scratch.levels[0].extend_from_slice(&tile.active);
    let mut ctx = TileCtx::<B> {
        scene,
        rays,
        eps,
        rect: r,
        pix,
        hits: vec![None; n],
        unresolved,
        scratch,
        counters: Counters::default(),
        _b: std::marker::PhantomData,
    };
    if ctx.unresolved > 0 {
        ctx.cell(r, tile.t0, tile.t1, 0);
    }
    finish(scene, rays, r, &ctx.pix, ctx.hits, ctx.counters)
}

/// The primary rays of a tile's pixels, row-major.
pub fn tile_rays(rays: &RayGen, r: &Rect) -> Vec<Ray> {
    let mut pix = Vec::with_capacity((r.cols() * r.rows()) as usize);
    for row in r.r0..=r.r1 {
        for col in r.c0..=r.c1 {
            pix.push(rays.ray(row, col));
        }
    }
    pix
}

/// Shade a tile's hits into a [`TileResult`].
pub fn finish(
    scene: &FlatScene,
    rays: &RayGen,
    r: Rect,
    pix: &[Ray],
    hits: Vec<Option<Hit>>,
    counters: Counters,
) -> TileResult {
    let shaded = hits
        .iter()
        .zip(pix)
        .map(|(h, ray)| match h {
            Some(h) => {
                let o = &scene.objects[h.object as usize];
                let view: Vec3 = [-ray.dir[0], -ray.dir[1], -ray.dir[2]];
                fbs_core::shade::to_rgba8(fbs_core::shade::shade(
                    o.color,
                    h.normal,
                    view,
                    &scene.lights,
                ))
            }
            None => [0; 4],
        })
        .collect();
    TileResult {
        rect: r,
        width: rays.width(),
        hits,
        background: fbs_core::shade::to_rgba8(scene.background),
        counters,
        shaded,
    }
}

impl<B: QuadricBound> TileCtx<'_, B> {
    #[inline]
    fn index(&self, row: u32, col: u32) -> usize {
        ((row - self.rect.r0) * self.rect.cols() + (col - self.rect.c0)) as usize
    }

    /// Whether some ray of `r` is unresolved and overlaps `[t0, t1]`.
    fn pending(&self, r: &Rect, t0: f64, t1: f64) -> bool {
        for row in r.r0..=r.r1 {
            for col in r.c0..=r.c1 {
                let i = self.index(row, col);
                let p = &self.pix[i];
                if self.hits[i].is_none() && p.is_live() && p.tmin <= t1 && p.tmax >= t0 {
                    return true;
                }
            }
        }
        false
    }

    fn cell(&mut self, r: Rect, t0: f64, t1: f64, level: usize) {
        if self.unresolved == 0 || !self.pending(&r, t0, t1) {
            return;
        }
        if r.cols() == 1 && r.rows() == 1 {
            let i = self.index(r.r0, r.c0);
            let ray = self.pix[i];
            let s0 = t0.max(ray.tmin);
            let s1 = t1.min(ray.tmax);
            if s0 <= s1 {
                let active = &self.scratch.levels[level];
                self.scratch.terms.load(self.scene, &ray, active);
                let hit = ray::search::<B>(
                    self.scene,
                    &ray,
                    &mut self.scratch.terms,
                    active,
                    s0,
                    s1,
                    self.eps,
                    &mut self.counters,
                );
                if hit.is_some() {
                    self.hits[i] = hit;
                    self.unresolved -= 1;
                }
            }
            return;
        }
        let Some(cell) = cell_of(self.rays, &r, t0, t1) else {
            return;
        };
        if self.scratch.levels.len() <= level + 1 {
            self.scratch.levels.push(Vec::new());
        }
        let active = std::mem::take(&mut self.scratch.levels[level]);
        let mut child = std::mem::take(&mut self.scratch.levels[level + 1]);
        enclose_objects::<B>(
            self.scene,
            &cell,
            &active,
            &mut child,
            &mut self.scratch.objs,
            &mut self.counters,
        );
        let e = enclose_program(
            &self.scene.program,
            &self.scratch.objs,
            &mut self.scratch.stack,
        );
        self.scratch.levels[level] = active;
        self.scratch.levels[level + 1] = child;
        if e.hi < 0.0 {
            return;
        }
        if e.lo > 0.0 {
            self.fill(&r, t0, t1, level + 1);
            return;
        }
        // Split the longer side in scene units: depth, or the tile.
        let lateral = self.rays.pixel_footprint(t1) * r.cols().max(r.rows()) as f64;
        // Depth splits stop at epsilon (a pixel footprint can be far smaller, e.g. a tiny fov_y).
        let deep = t1 - t0 > (2.0 * lateral).max(self.eps);
        if !deep {
            // Before splitting the tile: if the derivative along every ray of the cell excludes
            // zero, each ray holds at most one simple root here; solve each ray directly.
            let dir = self.rays.tile_dirs(r.c0, r.c1, r.r0, r.r1);
            let child = &self.scratch.levels[level + 1];
            slope_objects::<B>(
                self.scene,
                &cell,
                &dir,
                child,
                &mut self.scratch.slopes,
                &mut self.counters,
            );
            let (_, d) = enclose_program_with_slope(
                &self.scene.program,
                &self.scratch.objs,
                &self.scratch.slopes,
                &mut self.scratch.pairs,
            );
            if d.lo > 0.0 || d.hi < 0.0 {
                self.solve_monotone(&r, t0, t1, level + 1);
                return;
            }
        }
        if deep {
            let tm = 0.5 * (t0 + t1);
            self.cell(r, t0, tm, level + 1);
            self.cell(r, tm, t1, level + 1);
        } else {
            let (a, b) = r.split();
            self.cell(a, t0, t1, level + 1);
            self.cell(b, t0, t1, level + 1);
        }
    }

    /// A cell in which F is strictly monotone along every ray: per ray, the signs at the ends
    /// of its segment decide, and a sign change is refined by safeguarded Newton.
    fn solve_monotone(&mut self, r: &Rect, t0: f64, t1: f64, level: usize) {
        for row in r.r0..=r.r1 {
            for col in r.c0..=r.c1 {
                let i = self.index(row, col);
                let p = self.pix[i];
                if self.hits[i].is_some() || !p.is_live() {
                    continue;
                }
                let (s0, s1) = (t0.max(p.tmin), t1.min(p.tmax));
                if s0 > s1 {
                    continue;
                }
                let active = &self.scratch.levels[level];
                let terms = &mut self.scratch.terms;
                terms.load(self.scene, &p, active);
                self.counters.cells += 1;
                self.counters.terms += terms.count();
                let program = &self.scene.program;
                let fa = terms.eval(program, s0).0;
                let t = if fa >= 0.0 {
                    s0
                } else {
                    let fb = terms.eval(program, s1).0;
                    if fb < 0.0 {
                        continue;
                    }
                    ray::refine(terms, program, s0, s1, fa, fb, self.eps)
                };
                self.hits[i] = Some(ray::hit_at(self.scene, &p, t, active, terms.vals()));
                self.unresolved -= 1;
            }
        }
    }

    /// A cell entirely inside: every pending ray hits at its first point in the cell.
    fn fill(&mut self, r: &Rect, t0: f64, t1: f64, level: usize) {
        for row in r.r0..=r.r1 {
            for col in r.c0..=r.c1 {
                let i = self.index(row, col);
                let p = self.pix[i];
                if self.hits[i].is_none() && p.is_live() && p.tmin <= t1 && p.tmax >= t0 {
                    let t = t0.max(p.tmin);
                    self.hits[i] = Some(ray::hit_at(
                        self.scene,
                        &p,
                        t,
                        &self.scratch.levels[level],
                        self.scratch.terms.vals(),
                    ));
                    self.unresolved -= 1;
                }
            }
        }
    }
}
