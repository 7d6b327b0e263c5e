//! The cell recursion of a tile: enclose, reject, fill, solve the monotone cells directly,
//! hand the small cells to the 1D search, or split.

use fbs_core::bound::{
    enclose_program, enclose_program_with_slope, quadric_slope_minus_z, Cell, Interval,
    QuadricBound,
};
use fbs_core::Op;
use std::ops::{Add, Neg};

use super::pslope;
use super::state::{Columns, TileRender, SEARCH_FEW_TERMS, SEARCH_PIXELS_PACKETS};
use crate::enclose::{combine_cell, combine_slope, enclose_objects_keep, slope_objects_kept};
use crate::enclose::{ellforms, ellipsoids, prune, spheres};
use crate::hit::hit_at;
#[cfg(target_arch = "x86_64")]
use crate::packet;
use crate::plan::{cell_of, Rect};
use crate::ray;
use crate::roots::refine_with;

/// The largest cell of several operands without an active perturbation, and not reduced to
/// one, that is solved in closed form ray by ray (`TileRender::solve_csg`) under the
/// orthographic camera; a larger one is split first, so that its parts may reduce to one
/// operand, whose closed form costs less (the instruction counts of `ball-csg-0` and
/// `csg-hole` at 1024² pick it).
pub(super) const CSG_CELL_PIXELS: u32 = 64;

/// [`CSG_CELL_PIXELS`] under the perspective camera: a whole tile, whose rays are then made in
/// the lanes that solve them instead of stored for the cells (the instruction counts of
/// `ball-csg-0` and `examples/perspective.toml` under a perspective camera at 1024² pick it).
pub(super) const CSG_CELL_PIXELS_PERSP: u32 = crate::plan::TILE * crate::plan::TILE;

/// [`CSG_CELL_PIXELS`] or [`CSG_CELL_PIXELS_PERSP`] for the camera of `rays`.
pub(super) fn csg_cell_pixels(rays: &fbs_core::RayGen) -> u32 {
    if rays.is_orthographic() {
        CSG_CELL_PIXELS
    } else {
        CSG_CELL_PIXELS_PERSP
    }
}

/// A small cell whose slope enclosure `d` holds zero but whose smaller side (`-d.lo` or
/// `d.hi`) is under this fraction of its width has its rays' slopes tested one by one before
/// they are searched ([`TileRender::search_cell`]'s `ray_slopes`): the single-thread
/// instruction counts of `paper-16384`, `paper-1024` and `bumps-256` at 1024² pick it.
pub(super) const RAY_SLOPES_NEAR: f64 = 0.2;

impl<B: QuadricBound> TileRender<'_, '_, B> {
    pub(super) fn cell(&mut self, r: Rect, t0: f64, t1: f64, level: usize) {
        if self.open.count == 0 || !self.pending(&r, t0, t1) {
            return;
        }
        if let Some(o) = self.policy.single {
            if self.scratch.levels[level].is_empty() {
                self.solve_exact(o, &r, t0, t1);
                return;
            }
        }
        if r.cols() == 1 && r.rows() == 1 {
            // Several operands, no active perturbation: the program's closed form.
            if self.policy.csg && self.scratch.levels[level].is_empty() {
                self.solve_csg(&r, t0, t1);
                return;
            }
            self.search_cell(&r, t0, t1, level, false);
            return;
        }
        let cell = match &self.tile.grid {
            Some(g) => g.cell(&self.tile.rect, &r, t0, t1),
            None => cell_of(self.rays, &r, t0, t1),
        };
        let Some(cell) = cell else {
            return;
        };
        // Small against the tile's bumps: its terms are also enclosed as one Taylor form.
        let h = cell.half;
        let combine = h[0] * h[0] + h[1] * h[1] + h[2] * h[2] <= self.policy.combine_below;
        if self.scratch.levels.len() <= level + 1 {
            self.scratch.levels.push(Vec::new());
        }
        let active = std::mem::take(&mut self.scratch.levels[level]);
        let mut child = std::mem::take(&mut self.scratch.levels[level + 1]);
        if self.policy.columns != Columns::No {
            self.enclose_columns(&cell, &active, &mut child, level, combine);
        } else {
            enclose_objects_keep::<B>(
                self.scene,
                &cell,
                &active,
                &mut child,
                &mut self.scratch.objs,
                &mut self.scratch.kept,
                &mut self.counters,
                combine,
            );
        }
        let e = enclose_program(
            self.policy.program(self.scene),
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
        // Several objects: where the program has one object's sign over the whole cell, the
        // cell and the cells inside it are that object's alone (its perturbations, its
        // closed-form, monotone and packet paths).
        // Its negation (a difference's subtrahend): that object of the negated scene.
        if self.policy.single.is_none() {
            let sc = &mut *self.scratch;
            let reduced = prune::single_operand(&self.scene.program, &sc.objs, &mut sc.forms);
            let scene = match reduced {
                Some((_, false)) => Some(self.scene),
                Some((_, true)) => self.negated,
                None => None,
            };
            if let (Some((o, neg)), Some(scene)) = (reduced, scene) {
                self.keep_object(o, level + 1);
                let (tile_policy, tile_scene) = (self.policy, self.scene);
                self.policy = tile_policy.reduced_to(o);
                self.scene = scene;
                if neg {
                    let v = &mut self.scratch.objs[o as usize];
                    *v = v.neg();
                }
                self.reduced_columns(level + 1);
                if self.scratch.levels[level + 1].is_empty() {
                    self.solve_exact(o, &r, t0, t1);
                } else {
                    self.split_or_solve(r, t0, t1, level, &cell, combine);
                }
                self.policy = tile_policy;
                self.scene = tile_scene;
                return;
            }
            // No perturbation active in the cell and no one operand's sign: F is the program
            // of the base quadrics, solved in closed form ray by ray.
            if self.policy.csg && self.scratch.levels[level + 1].is_empty() {
                if r.cols() * r.rows() <= csg_cell_pixels(self.rays) {
                    self.solve_csg(&r, t0, t1);
                } else {
                    self.split(r, t0, t1, level);
                }
                return;
            }
        }
        self.split_or_solve(r, t0, t1, level, &cell, combine);
    }

    /// The rest of [`Self::cell`] for a cell that holds the surface somewhere, `cell` its box
    /// (enclosed, its child list at `level + 1`): solve its rays directly where F is monotone
    /// along all of them, hand them to the 1D search where it is small, or split it.
    fn split_or_solve(
        &mut self,
        r: Rect,
        t0: f64,
        t1: f64,
        level: usize,
        cell: &Cell,
        combine: bool,
    ) {
        // Split the longer side in scene units: depth, or the tile.
        // Depth splits stop at epsilon (a pixel footprint can be far smaller, e.g. a tiny fov_y);
        // `eps` is at least the frame's `crate::roots::depth_step`, so a split depth range's
        // midpoint lies strictly inside it and the recursion is at most `log2(range / eps)`
        // depth levels deep, and eight tile levels.
        let deep = self.deep(r, t0, t1);
        if !deep {
            // Before splitting the tile: if the derivative along every ray of the cell excludes
            // zero, each ray holds at most one simple root here; solve each ray directly.
            let dir = self.rays.tile_dirs(r.c0, r.c1, r.r0, r.r1);
            if self.policy.columns != Columns::No && fbs_core::bound::is_minus_z(&dir) {
                self.slope_columns(cell, level + 1, combine);
            } else if self.policy.columns == Columns::Spheres {
                // The perspective camera's rays: along the cell's centre direction as the
                // orthographic cells along -z, plus the rest of the fan.
                let sc = &mut *self.scratch;
                let child = &sc.levels[level + 1];
                self.counters.terms += (self.scene.objects.len() + child.len()) as u64;
                let (width, cols) = (self.policy.width, &sc.spheres[level + 1]);
                let d = pslope::slope(
                    width, self.scene, cell, &dir, child, cols, &sc.kept, combine,
                );
                sc.slopes.clear();
                sc.slopes.push(d);
            } else {
                let child = &self.scratch.levels[level + 1];
                slope_objects_kept(
                    self.policy.avx512,
                    self.scene,
                    cell,
                    &dir,
                    child,
                    &self.scratch.kept,
                    &mut self.scratch.slopes,
                    &mut self.counters,
                    combine,
                );
            }
            let (_, d) = enclose_program_with_slope(
                self.policy.program(self.scene),
                &self.scratch.objs,
                &self.scratch.slopes,
                &mut self.scratch.pairs,
            );
            if d.lo > 0.0 || d.hi < 0.0 {
                self.solve_monotone(&r, t0, t1, level + 1);
                return;
            }
            // A small cell whose rays are not all monotone: each ray's 1D search from here
            // costs less than the two more levels of cells (enclosures and slopes) down to
            // single pixels; a cell twice that size too where its rays carry few terms.
            let px = r.cols() * r.rows();
            if px <= self.policy.search_pixels
                || (self.policy.search_pixels == SEARCH_PIXELS_PACKETS
                    && px <= 2 * SEARCH_PIXELS_PACKETS
                    && self.scratch.levels[level + 1].len() <= SEARCH_FEW_TERMS)
            {
                // Where the cell's slope enclosure nearly excludes zero (its smaller side under
                // a fifth of its width), most rays' own slopes do, and testing them costs less
                // than the searches it spares; elsewhere it mostly costs.
                let near = (-d.lo).min(d.hi) < RAY_SLOPES_NEAR * (d.hi - d.lo);
                self.search_cell(&r, t0, t1, level + 1, near);
                return;
            }
        }
        self.halves(r, t0, t1, level, deep);
    }

    /// Whether the cell's depth range is the side to split: longer in scene units than
    /// [`Self::depth_ratio`] times its tile's lateral width (and than epsilon).
    #[inline(always)]
    fn deep(&self, r: Rect, t0: f64, t1: f64) -> bool {
        let lateral = self.rays.pixel_footprint(t1) * r.cols().max(r.rows()) as f64;
        t1 - t0 > (self.depth_ratio() * lateral).max(self.eps)
    }

    /// The cell's two halves in depth (`deep`) or across its tile, front to back.
    #[inline(always)]
    fn halves(&mut self, r: Rect, t0: f64, t1: f64, level: usize, deep: bool) {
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

    /// How many times its lateral width a cell's depth range may be before the depth is split
    /// rather than the tile: 2 for the orthographic rays; 4 for the perspective camera's,
    /// whose cells' boxes around an oblique slice of a ray fan are wider than the tile, so that
    /// a deeper cell costs less than two more levels of those boxes.
    #[inline(always)]
    fn depth_ratio(&self) -> f64 {
        if self.rays.is_orthographic() {
            2.0
        } else {
            4.0
        }
    }

    /// Split the cell along the longer side in scene units ([`Self::split_or_solve`]'s rule),
    /// the halves front to back.
    #[inline(never)]
    fn split(&mut self, r: Rect, t0: f64, t1: f64, level: usize) {
        let deep = self.deep(r, t0, t1);
        self.halves(r, t0, t1, level, deep);
    }

    /// The child list at `level` (and the kept enclosures beside it) narrowed to the
    /// perturbations of object `o`, the one the program reduces to in the cell.
    fn keep_object(&mut self, o: u32, level: usize) {
        let scene = self.scene;
        let sc = &mut *self.scratch;
        let child = &mut sc.levels[level];
        debug_assert_eq!(child.len(), sc.kept.len());
        let mut n = 0;
        for j in 0..child.len() {
            let i = child[j];
            if scene.perts[i as usize].object == o {
                child[n] = i;
                sc.kept[n] = sc.kept[j];
                n += 1;
            }
        }
        child.truncate(n);
        sc.kept.truncate(n);
    }

    /// [`enclose_objects_keep`] in the tiles of [`Columns::Spheres`] and
    /// [`Columns::Ellipsoids`]: the terms from the columns of level `level`
    /// ([`spheres::enclose`], [`ellipsoids::enclose`]), the child list's columns into level
    /// `level + 1`'s.
    pub(super) fn enclose_columns(
        &mut self,
        cell: &Cell,
        active: &[u32],
        child: &mut Vec<u32>,
        level: usize,
        combine: bool,
    ) {
        let scene = self.scene;
        let sc = &mut *self.scratch;
        self.counters.cells += 1;
        self.counters.terms += (scene.objects.len() + active.len()) as u64;
        // The one object of the cells (the program's, or the one it reduces to here).
        let o = self.policy.single.unwrap_or(0) as usize;
        let base = B::enclose(&scene.objects[o].base, cell);
        let width = self.policy.width;
        let sum = if self.policy.columns == Columns::Spheres {
            while sc.spheres.len() <= level + 1 {
                sc.spheres.push(Default::default());
            }
            let (parent, below) = sc.spheres.split_at_mut(level + 1);
            let (cols, out) = (&parent[level], &mut below[0]);
            spheres::enclose(width, cell, active, cols, child, out, &mut sc.kept)
        } else {
            while sc.ellipsoids.len() <= level + 1 {
                sc.ellipsoids.push(Default::default());
            }
            let (parent, below) = sc.ellipsoids.split_at_mut(level + 1);
            let (cols, out) = (&parent[level], &mut below[0]);
            ellipsoids::enclose(width, scene, cell, active, cols, child, out, &mut sc.kept)
        };
        sc.objs.clear();
        if o > 0 {
            // Read at index o alone (the program is `[Op::Push(o)]`).
            sc.objs.resize(o, Interval::point(0.0));
        }
        sc.objs.push(base.add(sum));
        if combine && sc.objs[o].straddles_zero() {
            if self.policy.columns == Columns::Spheres {
                combine_cell(scene, cell, child, &sc.kept, &mut sc.objs[o]);
            } else {
                let cols = &sc.ellipsoids[level + 1];
                let e = &mut sc.objs[o];
                ellforms::combine_cell(width, scene, cell, child, cols, &sc.kept, e);
            }
        }
    }

    /// [`slope_objects_kept`] along the orthographic rays in the tiles of [`Columns::Spheres`]
    /// and [`Columns::Ellipsoids`]: the kept terms of level `level` (the child list of the
    /// last enclosure) from their columns ([`spheres::slope_minus_z`],
    /// [`ellipsoids::slope_minus_z`]).
    pub(super) fn slope_columns(&mut self, cell: &Cell, level: usize, combine: bool) {
        let scene = self.scene;
        let sc = &mut *self.scratch;
        let child = &sc.levels[level];
        self.counters.terms += (scene.objects.len() + child.len()) as u64;
        let o = self.policy.single.unwrap_or(0) as usize;
        let base = quadric_slope_minus_z(&scene.objects[o].base, cell);
        let width = self.policy.width;
        let sum = if self.policy.columns == Columns::Spheres {
            spheres::slope_minus_z(width, cell, &sc.spheres[level], &sc.kept)
        } else {
            let cols = &sc.ellipsoids[level];
            ellipsoids::slope_minus_z(width, scene, cell, child, cols, &sc.kept)
        };
        sc.slopes.clear();
        if o > 0 {
            // Read at index o alone (the program is `[Op::Push(o)]`).
            sc.slopes.resize(o, Interval::point(0.0));
        }
        sc.slopes.push(base.add(sum));
        if combine && sc.slopes[o].straddles_zero() {
            if self.policy.columns == Columns::Spheres {
                combine_slope(scene, cell, child, &sc.kept, &mut sc.slopes[o]);
            } else {
                let (cols, e) = (&sc.ellipsoids[level], &mut sc.slopes[o]);
                ellforms::combine_slope(width, scene, cell, child, cols, &sc.kept, e);
            }
        }
    }

    /// A cell entirely inside: every pending ray hits at its first point in the cell.
    pub(super) fn fill(&mut self, r: &Rect, t0: f64, t1: f64, level: usize) {
        let (scene, policy) = (self.scene, self.policy);
        let program = policy.program(scene);
        for row in r.r0..=r.r1 {
            let mut bits = self.open_row(r, row);
            while bits != 0 {
                let col = r.c0 + bits.trailing_zeros();
                bits &= bits - 1;
                let i = self.tile.index(row, col);
                let p = self.tile.ray_at(i, row, col);
                if p.tmin <= t1 && p.tmax >= t0 {
                    let t = t0.max(p.tmin);
                    let h = hit_at(
                        scene,
                        program,
                        &p,
                        t,
                        &self.scratch.levels[level],
                        self.scratch.terms.vals(),
                    );
                    self.resolve(i, &h);
                }
            }
        }
    }

    /// A cell where no perturbation is active and the program is one object: F along each
    /// ray is that object's base quadric, an exact quadratic in t, so each pending ray's first
    /// point with F >= 0 in `[t0, t1]` is found in closed form (one term, one "cell" per ray).
    pub(super) fn solve_exact(&mut self, o: u32, r: &Rect, t0: f64, t1: f64) {
        #[cfg(target_arch = "x86_64")]
        if let Some((u, simd)) = self.policy.uniform {
            self.packets(simd, o, &u, &[], r, t0, t1, None);
            return;
        }
        #[cfg(target_arch = "x86_64")]
        if let Some(simd) = self.persp_packets() {
            self.packets_persp(simd, o, &[], r, t0, t1, None);
            return;
        }
        let ortho = self.rays.is_orthographic();
        let q = &self.scene.objects[o as usize].base;
        let one = [Op::Push(o)];
        for row in r.r0..=r.r1 {
            for col in r.c0..=r.c1 {
                let i = self.tile.index(row, col);
                let Some((p, s0, s1)) = self.open_segment(i, t0, t1) else {
                    continue;
                };
                self.counters.cells += 1;
                self.counters.terms += 1;
                let k = if ortho {
                    ray::along_ortho(q, p.origin)
                } else {
                    q.along(p.origin, p.dir)
                };
                if let Some(t) = crate::roots::first_nonnegative(k.a, k.b, k.c, s0, s1) {
                    let h = hit_at(self.scene, &one, &p, t, &[], self.scratch.terms.vals());
                    self.resolve_at(i, row, col, &h);
                }
            }
        }
    }

    /// A cell in which F is strictly monotone along every ray: per ray, the signs at the ends
    /// of its segment decide, and a sign change is refined by safeguarded Newton.
    pub(super) fn solve_monotone(&mut self, r: &Rect, t0: f64, t1: f64, level: usize) {
        // No perturbation of the one object active: F along each ray is its base quadratic,
        // solved in closed form as in any such cell (the packets' closed-form solve, too).
        if let Some(o) = self.policy.single {
            let scene = self.scene;
            let active = &self.scratch.levels[level];
            if !active.iter().any(|&i| scene.perts[i as usize].object == o) {
                self.solve_exact(o, r, t0, t1);
                return;
            }
        }
        #[cfg(target_arch = "x86_64")]
        if let (Some(o), Some((u, simd))) = (self.policy.single, self.policy.uniform) {
            let scene = self.scene;
            let mut buf = [const { std::mem::MaybeUninit::uninit() }; ray::ONE_OBJECT_MAX];
            if let Some(perts) = packet::perts_of(scene, o, &self.scratch.levels[level], &mut buf) {
                self.packets(simd, o, &u, perts, r, t0, t1, None);
                return;
            }
        }
        #[cfg(target_arch = "x86_64")]
        if let (Some(o), Some(simd)) = (self.policy.single, self.persp_packets()) {
            let scene = self.scene;
            let mut buf = [const { std::mem::MaybeUninit::uninit() }; ray::ONE_OBJECT_MAX];
            if let Some(perts) = packet::perts_of(scene, o, &self.scratch.levels[level], &mut buf) {
                self.packets_persp(simd, o, perts, r, t0, t1, None);
                return;
            }
        }
        for row in r.r0..=r.r1 {
            for col in r.c0..=r.c1 {
                let i = self.tile.index(row, col);
                let Some((p, s0, s1)) = self.open_segment(i, t0, t1) else {
                    continue;
                };
                if let Some(o) = self.policy.single {
                    let one = [Op::Push(o)];
                    // One object, few perturbations: the terms on the stack.
                    let sc = &mut *self.scratch;
                    let active = &sc.levels[level];
                    if sc.one.load(self.scene, o, &p, active) {
                        let terms = &sc.one;
                        self.counters.cells += 1;
                        self.counters.terms += terms.count();
                        let Some(t) = terms.monotone_root(s0, s1, self.eps) else {
                            continue;
                        };
                        let h = hit_at(self.scene, &one, &p, t, active, sc.terms.vals());
                        self.resolve_at(i, row, col, &h);
                        continue;
                    }
                }
                let active = &self.scratch.levels[level];
                let terms = &mut self.scratch.terms;
                terms.load(self.scene, &p, active);
                self.counters.cells += 1;
                self.counters.terms += terms.count();
                // The scene's program, or the one object it reduces to here.
                let program = self.policy.program(self.scene);
                let fa = terms.eval(program, s0).0;
                let t = if fa >= 0.0 {
                    s0
                } else {
                    let fb = terms.eval(program, s1).0;
                    if fb < 0.0 {
                        continue;
                    }
                    refine_with(|t| terms.eval(program, t), s0, s1, fa, fb, self.eps)
                };
                let h = hit_at(self.scene, program, &p, t, active, terms.vals());
                self.resolve(i, &h);
            }
        }
    }
}
