//! Phase 1: the quadtree over the whole image down to [`TILE`]-sized tiles.
//!
//! Each node encloses the scene over its rays' whole depth range; a node whose enclosure is
//! negative is a *gap* (all outside), and each tile keeps only the perturbations that can be
//! non-zero in it (its *active list*). With the Taylor method the nodes above the tiles keep a
//! perturbation of bounded support (an ellipsoid, sphere-shaped or not) while the box of its
//! support meets them (under the perspective camera, and a ball around it the cone of their
//! rays, `cone.rs`), with its enclosure over all space (`coarse.rs`); the tiles enclose
//! exactly. The tiles and the gaps partition the
//! image. Large nodes with many terms split their halves in parallel, merged in the serial
//! order, so the plan does not depend on the threads.

use fbs_core::bound::{
    enclose_objects, enclose_program, Cell, Counters, Interval, ObjectSums, QuadricBound,
};
use fbs_core::{Aabb, FlatScene, FrameStats, RayGen};
use std::ops::Add;

pub(crate) mod coarse;
mod cone;

use crate::features::Avx512;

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
    pub(crate) fn cols(&self) -> u32 {
        self.c1 - self.c0 + 1
    }
    pub(crate) fn rows(&self) -> u32 {
        self.r1 - self.r0 + 1
    }
    /// Split along the longer side (columns on ties).
    pub(crate) fn split(&self) -> (Rect, Rect) {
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
pub(crate) fn cell_of(rays: &RayGen, r: &Rect, t0: f64, t1: f64) -> Option<Cell> {
    clipped(
        rays.tile_cell(r.c0, r.c1, r.r0, r.r1, t0, t1),
        &rays.bounds(),
    )
}

/// The cell `c` clipped to the bounds `b` ([`cell_of`]'s boxes from their corners).
pub(crate) fn clipped(c: Cell, b: &Aabb) -> Option<Cell> {
    let bx = Aabb {
        min: c.min(),
        max: c.max(),
    }
    .intersect(b);
    if (0..3).all(|i| bx.min[i] <= bx.max[i]) {
        Some(Cell::from_corners(bx.min, bx.max))
    } else {
        None
    }
}

/// Phase 1: the quadtree over the whole image down to [`TILE`]-sized tiles, each node enclosed
/// over the whole depth range. Tiles whose enclosure is negative (all outside) are dropped.
pub fn tiles<B: QuadricBound>(scene: &FlatScene, rays: &RayGen) -> (Vec<Tile>, FrameStats) {
    let (tiles, _, stats) = plan::<B>(scene, rays);
    (tiles, stats)
}

/// Phase 1 as [`tiles`], also returning the rejected rectangles (*gaps*): the tiles and the
/// gaps together partition the image, so every pixel is written by exactly one job.
pub fn plan<B: QuadricBound>(
    scene: &FlatScene,
    rays: &RayGen,
) -> (Vec<Tile>, Vec<Rect>, FrameStats) {
    plan_with::<B>(scene, rays, Avx512::detect())
}

/// [`plan`], with the coarse filter's AVX-512 path or not (the same plan either way).
fn plan_with<B: QuadricBound>(
    scene: &FlatScene,
    rays: &RayGen,
    avx512: Option<Avx512>,
) -> (Vec<Tile>, Vec<Rect>, FrameStats) {
    let (t0, t1) = rays.t_range();
    // Under the perspective camera each bounded support's cap as seen from the eye, by index
    // (the others' every direction; they are never pushed).
    let caps: Vec<cone::Cap> = match rays.perspective_frame() {
        Some(f) if B::EXACT_ISOTROPIC => {
            let eye = f.eye.to_array();
            let perts = scene.perts.iter().enumerate();
            perts
                .map(|(i, p)| match (support_of(p, i as u32), &p.iso, &p.ell) {
                    (Some(_), Some(s), None) => {
                        cone::Cap::of_ball(eye, s.m.to_array(), (s.w / s.k).sqrt())
                    }
                    (Some(e), _, _) => cone::Cap::of_box(eye, e.min, e.max),
                    (None, _, _) => cone::Cap::of_ball(eye, eye, 1.0),
                })
                .collect()
        }
        _ => Vec::new(),
    };
    let mut base_iso: Vec<Option<fbs_core::Isotropic>> = match rays.perspective_frame() {
        Some(_) => scene.objects.iter().map(|o| o.base.isotropic()).collect(),
        None => Vec::new(),
    };
    if base_iso.iter().all(Option::is_none) {
        base_iso.clear();
    }
    let root = Rect {
        c0: 0,
        c1: rays.width() - 1,
        r0: 0,
        r1: rays.height() - 1,
    };
    let mut q = Planner {
        scene,
        rays,
        avx512,
        t0,
        t1,
        out: Vec::new(),
        gaps: Vec::new(),
        counters: Counters::default(),
        objs: Vec::new(),
        stack: Vec::new(),
        merged: Vec::new(),
        depth: 0,
        bufs: Vec::new(),
        base_iso: &base_iso,
        bound: Vec::new(),
    };
    if B::EXACT_ISOTROPIC {
        // The perturbations of bounded support as columns for the coarse filter, the others
        // (and those whose support is empty) by index.
        let mut sup = coarse::take(scene.perts.len());
        let mut other = Vec::new();
        for (i, p) in scene.perts.iter().enumerate() {
            match support_of(p, i as u32) {
                Some(e) => sup.push(&e, caps.get(i).map(cone::Cap::values)),
                None => other.push(i as u32),
            }
        }
        q.quad_iso::<B>(root, &sup, &other);
        q.release();
        coarse::give(sup);
    } else {
        let all: Vec<u32> = (0..scene.perts.len() as u32).collect();
        q.quad::<B>(root, &all);
    }
    let stats = FrameStats {
        cell_tests: q.counters.cells,
        terms_evaluated: q.counters.terms,
        ..FrameStats::default()
    };
    (q.out, q.gaps, stats)
}

/// What phase 1's nodes above the tiles need of a perturbation whose support (where Q > 0) is
/// bounded: the box around its support and the enclosure of `f max(Q, 0)³` over all space,
/// `[min(0, f w³), max(0, f w³)]` (Q is at most w). For a sphere-shaped one the box of its
/// radius and w its top ([`fbs_core::Isotropic`]); for another ellipsoid its exact
/// axis-aligned box and top, widened against rounding ([`fbs_core::Quadric::ellipsoidal`]).
/// None for the others and for an empty support (they are enclosed exactly at every node).
fn support_of(p: &fbs_core::FlatPert, index: u32) -> Option<coarse::Entry> {
    let entry = |min: [f64; 3], max: [f64; 3], w: f64| {
        let w3 = p.f * w * w * w;
        coarse::Entry {
            min,
            max,
            all: Interval::new(w3.min(0.0), w3.max(0.0)),
            index,
            object: p.object,
        }
    };
    if let Some(e) = &p.ell {
        return Some(entry(e.min.to_array(), e.max.to_array(), e.top));
    }
    let s = p.iso.as_ref()?;
    if s.w <= 0.0 {
        return None;
    }
    // The radius sqrt(w / k), inflated against rounding.
    let rho = (s.w / s.k).sqrt() * (1.0 + 1e-9);
    let pad = |c: f64| rho + 1e-12 * (1.0 + c.abs());
    Some(entry(
        s.m.to_array().map(|c| c - pad(c)),
        s.m.to_array().map(|c| c + pad(c)),
        s.w,
    ))
}

struct Planner<'a> {
    scene: &'a FlatScene,
    rays: &'a RayGen,
    /// The coarse filter's AVX-512 path.
    avx512: Option<Avx512>,
    t0: f64,
    t1: f64,
    out: Vec<Tile>,
    gaps: Vec<Rect>,
    counters: Counters,
    objs: Vec<Interval>,
    stack: Vec<Interval>,
    /// A tile's list of perturbations met, reused from tile to tile.
    merged: Vec<u32>,
    /// The node's depth in the quadtree (the root's is 0).
    depth: usize,
    /// A column buffer per depth, reused by the nodes at that depth; drawn from and given
    /// back to the thread's free list ([`coarse::take`]) at the start and the end.
    bufs: Vec<Option<coarse::Supports>>,
    /// Under the perspective camera, each object's base where it is sphere-shaped; empty
    /// otherwise.
    base_iso: &'a [Option<fbs_core::Isotropic>],
    /// A tile's bounds by object from its base's value on its rays, reused from tile to tile.
    bound: Vec<f64>,
}

/// The largest value of the sphere-shaped base `s` on the rays of the cone: at most
/// `w - k d²`, d the least distance of its centre from the cone, rounded up.
fn base_on_rays(s: &fbs_core::Isotropic, cone: &cone::Cone) -> f64 {
    let d = cone.least_distance(s.m.to_array());
    let v = s.w - s.k * d * d;
    v + 1e-12 * (v.abs() + s.w.abs())
}

impl Planner<'_> {
    /// A node of the methods without [`QuadricBound::EXACT_ISOTROPIC`] (plain interval
    /// arithmetic and the paper's bound): every node encloses its list as the cells do.
    fn quad<B: QuadricBound>(&mut self, r: Rect, active: &[u32]) {
        let Some(cell) = cell_of(self.rays, &r, self.t0, self.t1) else {
            self.gaps.push(r);
            return;
        };
        let mut child = Vec::with_capacity(active.len());
        enclose_objects::<B>(
            self.scene,
            &cell,
            active,
            &mut child,
            &mut self.objs,
            &mut self.counters,
        );
        if self.rejects(r) {
            return;
        }
        if is_leaf(&r) {
            self.tile(r, child);
            return;
        }
        let par = self.parallel(&r, child.len());
        self.halves(r, par, |q, h| q.quad::<B>(h, &child));
    }

    /// A node with [`QuadricBound::EXACT_ISOTROPIC`]: its perturbations of bounded support
    /// `sup` as columns, the others `other` by index. Above the tiles the enclosures are
    /// coarser than [`enclose_objects`]'s and far cheaper: such a perturbation stays when the
    /// box of its support meets the cell and adds its enclosure over all space
    /// ([`coarse::filter`]); the others are enclosed exactly. A tile encloses the perturbations
    /// that met its cell exactly: a sphere's range over a box only shrinks with the box, so
    /// the tiles keep the same sphere-shaped perturbations as exact enclosures all the way
    /// down would, and reject as before; only a node above them that the exact sums would
    /// have dropped may now be split into tiles that are dropped. A tile keeps another
    /// ellipsoid when its exact enclosure is positive and its support box meets the tile
    /// (elsewhere it is zero).
    fn quad_iso<B: QuadricBound>(&mut self, r: Rect, sup: &coarse::Supports, other: &[u32]) {
        // `cell_of`, the same bits.
        let frustum = self.rays.tile_frustum(r.c0, r.c1, r.r0, r.r1);
        let Some(cell) = clipped(frustum.cell(self.t0, self.t1), &self.rays.bounds()) else {
            self.gaps.push(r);
            return;
        };
        let scene = self.scene;
        let (lo, hi) = (cell.min().to_array(), cell.max().to_array());
        let mut kept = self.take(sup.len());
        // Under the perspective camera, less the supports that miss the node's cone of rays.
        let cone = (sup.has_caps() || !self.base_iso.is_empty()).then(|| cone::Cone::of(&frustum));
        let cone = cone.flatten();
        let cone32 = cone.filter(|_| sup.has_caps()).map(|c| c.in_f32());
        let part = coarse::filter(self.avx512, sup, &lo, &hi, cone32.as_ref(), &mut kept);
        if is_leaf(&r) {
            // The exact enclosures of what met the cell, in index order; counted as the
            // perturbations tested.
            // Without others, the kept indices themselves; else merged in a reused buffer.
            let mut merged = std::mem::take(&mut self.merged);
            let active = if other.is_empty() {
                kept.indices()
            } else {
                merged.clear();
                let kept = kept.indices().iter().copied();
                merge_sorted(kept, other.iter().copied(), &mut merged);
                &merged
            };
            let mut child = Vec::with_capacity(active.len());
            enclose_objects::<B>(
                scene,
                &cell,
                active,
                &mut child,
                &mut self.objs,
                &mut self.counters,
            );
            self.counters.terms += (sup.len() + other.len() - active.len()) as u64;
            // Under the perspective camera, an object of a sphere-shaped base without other
            // perturbations is at most its base's largest value on the tile's rays plus its
            // kept perturbations' largest values over all space.
            if let (Some(cone), true, false) = (&cone, other.is_empty(), self.base_iso.is_empty()) {
                // Per object the bound (NaN where the base is not sphere-shaped).
                let bound = &mut self.bound;
                bound.clear();
                let on_rays = |b: &Option<fbs_core::Isotropic>| match b {
                    Some(s) => base_on_rays(s, cone),
                    None => f64::NAN,
                };
                bound.extend(self.base_iso.iter().map(on_rays));
                for (o, e) in kept.enclosures() {
                    bound[o as usize] += e.hi.max(0.0);
                }
                for (v, &b) in self.objs.iter_mut().zip(bound.iter()) {
                    // (A NaN bound leaves the enclosure as it is.)
                    v.hi = v.hi.min(b);
                }
            }
            self.give(kept);
            self.merged = merged;
            if !self.rejects(r) {
                self.tile(r, child);
            }
            return;
        }
        self.objs.clear();
        self.counters.cells += 1;
        self.counters.terms += (scene.objects.len() + sup.len() + other.len()) as u64;
        for (k, o) in scene.objects.iter().enumerate() {
            let mut e = B::enclose(&o.base, &cell);
            // Under the perspective camera, a sphere-shaped base at most its largest value on
            // the node's rays.
            if let (Some(cone), Some(Some(s))) = (&cone, self.base_iso.get(k)) {
                e.hi = e.hi.min(base_on_rays(s, cone)).max(e.lo);
            }
            self.objs.push(e);
        }
        if let [one] = self.objs.as_mut_slice() {
            *one = one.add(part.total());
        } else {
            for (o, e) in kept.enclosures() {
                let r = &mut self.objs[o as usize];
                *r = r.add(e);
            }
        }
        let mut child_other = Vec::new();
        {
            let mut sums = ObjectSums::new(&mut self.objs);
            for &i in other {
                let p = &scene.perts[i as usize];
                let q = B::enclose_pert(p, &cell);
                if q.hi > 0.0 {
                    child_other.push(i);
                    sums.add(p.object, q.clamped_cube_times(p.f));
                }
            }
        }
        if !self.rejects(r) {
            let par = self.parallel(&r, kept.len() + child_other.len());
            self.halves(r, par, |q, h| q.quad_iso::<B>(h, &kept, &child_other));
        }
        self.give(kept);
    }

    /// A column buffer for `n` entries, empty: this depth's, else one from the free list.
    fn take(&mut self, n: usize) -> coarse::Supports {
        match self.bufs.get_mut(self.depth).and_then(Option::take) {
            Some(mut s) => {
                s.reset(n);
                s
            }
            None => coarse::take(n),
        }
    }

    /// Keep a column buffer for the next node at this depth.
    fn give(&mut self, s: coarse::Supports) {
        if self.bufs.len() <= self.depth {
            self.bufs.resize_with(self.depth + 1, || None);
        }
        self.bufs[self.depth] = Some(s);
    }

    /// Return the buffers kept by depth to this thread's free list.
    fn release(&mut self) {
        for s in self.bufs.drain(..).flatten() {
            coarse::give(s);
        }
    }

    /// Whether the node's enclosure (of `objs`) is negative: then it is a gap.
    fn rejects(&mut self, r: Rect) -> bool {
        let e = enclose_program(&self.scene.program, &self.objs, &mut self.stack);
        if e.hi < 0.0 {
            self.gaps.push(r);
        }
        e.hi < 0.0
    }

    /// A tile of phase 2.
    fn tile(&mut self, r: Rect, active: Vec<u32>) {
        self.out.push(Tile {
            rect: r,
            t0: self.t0,
            t1: self.t1,
            active,
        });
    }

    /// Whether a node splits its halves in parallel: a large node with many terms (the
    /// quadtree's top levels over thousands of perturbations are most of phase 1's work).
    fn parallel(&self, r: &Rect, terms: usize) -> bool {
        r.cols() as u64 * r.rows() as u64 >= PAR_MIN_PIXELS && terms >= PAR_MIN_TERMS
    }

    /// The node `r`'s halves by `node`, in parallel or not. In parallel each half collects
    /// its own tiles, gaps and counters, appended in the serial order, so the plan is the
    /// same as the serial one.
    fn halves(&mut self, r: Rect, parallel: bool, node: impl Fn(&mut Self, Rect) + Sync) {
        let (a, b) = r.split();
        self.depth += 1;
        if !parallel {
            node(self, a);
            node(self, b);
            self.depth -= 1;
            return;
        }
        let (mut left, mut right) = (self.fork(), self.fork());
        // Each half's buffers go back to the free list of the thread that ran it.
        rayon::join(
            || {
                node(&mut left, a);
                left.release();
            },
            || {
                node(&mut right, b);
                right.release();
            },
        );
        self.depth -= 1;
        for half in [left, right] {
            self.out.extend(half.out);
            self.gaps.extend(half.gaps);
            self.counters.cells += half.counters.cells;
            self.counters.terms += half.counters.terms;
        }
    }

    /// An empty node collector over the same scene and rays.
    fn fork(&self) -> Self {
        Planner {
            scene: self.scene,
            rays: self.rays,
            avx512: self.avx512,
            t0: self.t0,
            t1: self.t1,
            out: Vec::new(),
            gaps: Vec::new(),
            counters: Counters::default(),
            objs: Vec::with_capacity(self.objs.capacity()),
            stack: Vec::with_capacity(self.stack.capacity()),
            merged: Vec::new(),
            depth: self.depth,
            bufs: Vec::new(),
            base_iso: self.base_iso,
            bound: Vec::new(),
        }
    }
}

/// Whether `rects` partition the `width` × `height` image: every rectangle inside it, none
/// overlapping another, every pixel in one (a bit per pixel). The frame's raw writes rest on
/// this (`crate::frame`): it is checked for every frame.
pub(crate) fn check_partition<'r>(
    width: u32,
    height: u32,
    rects: impl Iterator<Item = &'r Rect>,
) -> Result<(), String> {
    let (w, n) = (width as usize, width as usize * height as usize);
    let mut bits = vec![0u64; n.div_ceil(64)];
    let mut covered = 0;
    for r in rects {
        if r.c0 > r.c1 || r.r0 > r.r1 || r.c1 >= width || r.r1 >= height {
            return Err(format!("{r:?} is not inside the {width}x{height} image"));
        }
        for row in r.r0..=r.r1 {
            let start = row as usize * w + r.c0 as usize;
            let end = start + r.cols() as usize;
            let mut k = start;
            while k < end {
                let (word, off) = (k / 64, k % 64);
                let take = (64 - off).min(end - k);
                let mask = (u64::MAX >> (64 - take)) << off;
                if bits[word] & mask != 0 {
                    return Err(format!("{r:?} overlaps another rectangle in row {row}"));
                }
                bits[word] |= mask;
                k += take;
            }
        }
        covered += r.cols() as usize * r.rows() as usize;
    }
    if covered != n {
        return Err(format!("the rectangles cover {covered} of {n} pixels"));
    }
    Ok(())
}

/// Whether a node of phase 1 is a tile.
fn is_leaf(r: &Rect) -> bool {
    r.cols() <= TILE && r.rows() <= TILE
}

/// The union of two sorted lists of distinct indices (no index in both) into `out`, sorted.
fn merge_sorted(a: impl Iterator<Item = u32>, b: impl Iterator<Item = u32>, out: &mut Vec<u32>) {
    let (mut a, mut b) = (a.peekable(), b.peekable());
    loop {
        let next = match (a.peek(), b.peek()) {
            (Some(&x), Some(&y)) if x < y => a.next(),
            (Some(_), Some(_)) => b.next(),
            (Some(_), None) => a.next(),
            (None, Some(_)) => b.next(),
            (None, None) => return,
        };
        out.extend(next);
    }
}

/// Phase 1 splits a node's halves in parallel when the node has at least this many pixels...
const PAR_MIN_PIXELS: u64 = 64 * 64;
/// ... and at least this many active perturbations (below, the work is too small to share).
const PAR_MIN_TERMS: usize = 64;

#[cfg(test)]
mod tests {
    use super::*;
    use fbs_core::glam::DVec3;

    /// The partition check finds an overlap, a hole, a rectangle outside the image; and the
    /// plan of a frame passes it.
    #[test]
    fn partitions_are_checked() {
        let r = |c0, c1, r0, r1| Rect { c0, c1, r0, r1 };
        let ok = [r(0, 69, 0, 2), r(70, 99, 0, 2), r(0, 99, 3, 3)];
        assert_eq!(check_partition(100, 4, ok.iter()), Ok(()));
        let overlap = [r(0, 69, 0, 2), r(69, 99, 0, 2), r(0, 99, 3, 3)];
        assert!(check_partition(100, 4, overlap.iter())
            .unwrap_err()
            .contains("overlaps"));
        // An overlap plus a hole of the same area: the sum of the areas is right.
        let both = [r(0, 69, 0, 2), r(69, 98, 0, 2), r(0, 99, 3, 3)];
        assert!(check_partition(100, 4, both.iter())
            .unwrap_err()
            .contains("overlaps"));
        let hole = [r(0, 69, 0, 2), r(71, 99, 0, 2), r(0, 99, 3, 3)];
        assert!(check_partition(100, 4, hole.iter())
            .unwrap_err()
            .contains("cover"));
        let outside = [r(0, 100, 0, 3)];
        assert!(check_partition(100, 4, outside.iter())
            .unwrap_err()
            .contains("inside"));
        let scene = FlatScene::lower(&fbs_core::builtin::by_name("paper-64").unwrap()).unwrap();
        let rays = RayGen::new(&Camera::default(), 203, 77, scene.bounds).unwrap();
        let (tiles, gaps, _) = plan::<TaylorMethod>(&scene, &rays);
        let all = tiles.iter().map(|t| &t.rect).chain(&gaps);
        assert_eq!(check_partition(203, 77, all), Ok(()));
    }
    use fbs_core::bound::TaylorMethod;
    use fbs_core::Camera;

    /// Phase 1's coarse nodes lose nothing: every tile's list is the perturbations whose
    /// exact enclosure over the tile's cell is positive, taken from all of them, less only
    /// ellipsoids whose support box misses the cell (zero there; some are dropped so in the
    /// scene of turned ellipsoids), under both cameras, with one object and several, with
    /// sphere-shaped perturbations, other ellipsoids and others; every gap is outside the
    /// bounds or proven empty by the exact enclosures over its own cell of all the terms
    /// whose support may meet it (an ellipsoid's at most its top); and the coarse filter's
    /// AVX-512 path (where the CPU has it) gives the same plan as the portable one.
    #[test]
    fn coarse_nodes_keep_every_tile_list() {
        let avx512 = crate::features::avx512_for_test("coarse_nodes_keep_every_tile_list");
        let persp = Camera::perspective(
            DVec3::new(0.4, 0.3, 3.0),
            DVec3::ZERO,
            DVec3::new(0.0, 1.0, 0.0),
            35.0,
        );
        let example = |f: &str| {
            let path = format!("{}/../{f}", env!("CARGO_MANIFEST_DIR"));
            let text = std::fs::read_to_string(&path).unwrap();
            fbs_core::load::parse_scene(&text, &path, f).unwrap()
        };
        for (name, scene, camera) in [
            (
                "paper-1024",
                fbs_core::builtin::by_name("paper-1024").unwrap(),
                Camera::default(),
            ),
            (
                "bumps-64",
                fbs_core::builtin::by_name("bumps-64").unwrap(),
                Camera::default(),
            ),
            (
                "paper-256",
                fbs_core::builtin::by_name("paper-256").unwrap(),
                persp,
            ),
            ("blob", example("examples/blob.toml"), Camera::default()),
            (
                "csg-hole",
                example("examples/csg-hole.toml"),
                Camera::default(),
            ),
            (
                "transforms",
                example("examples/transforms.toml"),
                Camera::default(),
            ),
            ("morph", example("examples/morph.toml"), Camera::default()),
            (
                "ellipsoid-bumps-64",
                example("fbs-bench/scenes/ellipsoid-bumps-64.toml"),
                Camera::default(),
            ),
            (
                "ellipsoid-bumps-64 (perspective)",
                example("fbs-bench/scenes/ellipsoid-bumps-64.toml"),
                persp,
            ),
            (
                "csg-hole (perspective)",
                example("examples/csg-hole.toml"),
                persp,
            ),
            (
                "bumps-64 (perspective)",
                fbs_core::builtin::by_name("bumps-64").unwrap(),
                persp,
            ),
        ] {
            let scene = FlatScene::lower(&scene).unwrap();
            let rays = RayGen::new(&camera, 160, 120, scene.bounds).unwrap();
            let (tiles, gaps, stats) = plan_with::<TaylorMethod>(&scene, &rays, avx512);
            let (t2, g2, s2) = plan_with::<TaylorMethod>(&scene, &rays, None);
            assert_eq!(stats, s2, "{name}");
            assert_eq!(gaps, g2, "{name}");
            let lists = |t: &[Tile]| {
                t.iter()
                    .map(|t| (t.rect, t.active.clone()))
                    .collect::<Vec<_>>()
            };
            assert_eq!(lists(&tiles), lists(&t2), "{name}");
            assert!(!tiles.is_empty() && !gaps.is_empty(), "{name}");
            // Whether perturbation `p` may be non-zero in `cell`: not an ellipsoid whose
            // support box misses it.
            let may_meet = |p: &fbs_core::FlatPert, cell: &Cell| {
                p.ell.is_none_or(|e| {
                    (0..3).all(|a| e.min[a] <= cell.max()[a] && e.max[a] >= cell.min()[a])
                })
            };
            // Whether some ray of `r` may meet the support of `p` (a sphere-shaped one's
            // ball by the ray's distance from its centre, another ellipsoid's box by the
            // ray's clip): under the perspective camera the nodes drop those that none meets.
            let ray_meets = |p: &fbs_core::FlatPert, r: &Rect| {
                if rays.is_orthographic() {
                    return true;
                }
                (r.r0..=r.r1).any(|row| {
                    (r.c0..=r.c1).any(|c| {
                        let (o, d) = rays.ray_at(c as f64 + 0.5, row as f64 + 0.5);
                        match (&p.iso, &p.ell) {
                            (_, Some(e)) => {
                                let b = fbs_core::Aabb {
                                    min: e.min,
                                    max: e.max,
                                };
                                let ray = fbs_core::camera::clip(o, d, &b);
                                ray.tmin <= ray.tmax
                            }
                            (Some(s), None) if s.w > 0.0 => {
                                let v = s.m - o;
                                let t = v.dot(d).max(0.0);
                                (v - t * d).length() <= (s.w / s.k).sqrt() * (1.0 + 1e-6)
                            }
                            (Some(_), None) => false,
                            (None, None) => true,
                        }
                    })
                })
            };
            let mut kept = 0;
            let mut dropped = 0;
            let mut persp_dropped = 0;
            for t in &tiles {
                let cell = cell_of(&rays, &t.rect, t.t0, t.t1).unwrap();
                for (i, p) in scene.perts.iter().enumerate() {
                    let positive = TaylorMethod::enclose_pert(p, &cell).hi > 0.0;
                    let listed = t.active.binary_search(&(i as u32)).is_ok();
                    let tile = t.rect;
                    assert!(!listed || positive, "{name}: tile {tile:?} lists {i}");
                    if positive && may_meet(p, &cell) && ray_meets(p, &tile) {
                        assert!(listed, "{name}: tile {tile:?} lost {i}");
                    }
                    persp_dropped += (positive && may_meet(p, &cell) && !listed) as usize;
                    // Dropped by its box where the plain Taylor form alone keeps it.
                    let plain =
                        p.ell.is_some() && fbs_core::bound::quadric_taylor(&p.q, &cell).hi > 0.0;
                    dropped += (plain && !listed) as usize;
                }
                assert!(t.active.windows(2).all(|w| w[0] < w[1]), "{name}: unsorted");
                kept += t.active.len();
            }
            assert!(kept > 0, "{name}: no tile has a perturbation");
            if name.starts_with("ellipsoid") {
                assert!(dropped > 0, "{name}: no ellipsoid dropped by its box");
            }
            // (csg-hole's few perturbations all meet its rays.)
            if !rays.is_orthographic() && !name.starts_with("csg") {
                assert!(persp_dropped > 0, "{name}: none dropped by the cone");
            }
            let (t0, t1) = rays.t_range();
            let mut stack = Vec::new();
            let mut ray_gaps = 0;
            for g in &gaps {
                let Some(cell) = cell_of(&rays, g, t0, t1) else {
                    continue;
                };
                let mut objs: Vec<Interval> = scene
                    .objects
                    .iter()
                    .map(|o| TaylorMethod::enclose(&o.base, &cell))
                    .collect();
                let meets = |p: &&fbs_core::FlatPert| may_meet(p, &cell) && ray_meets(p, g);
                for p in scene.perts.iter().filter(meets) {
                    let mut q = TaylorMethod::enclose_pert(p, &cell);
                    if let Some(e) = &p.ell {
                        q.hi = q.hi.min(e.top);
                    }
                    let o = &mut objs[p.object as usize];
                    *o = o.add(q.clamped_cube_times(p.f));
                }
                let e = enclose_program(&scene.program, &objs, &mut stack);
                if e.hi < 0.0 {
                    continue;
                }
                // Under the perspective camera a gap may be proven by a sphere-shaped base's
                // largest value on the rays: the scene sampled along every ray is negative.
                assert!(
                    !rays.is_orthographic(),
                    "{name}: gap {g:?} may hold the surface: {e:?}"
                );
                for row in g.r0..=g.r1 {
                    for col in g.c0..=g.c1 {
                        let ray = rays.ray(row, col);
                        for k in 0..=200 {
                            let t = ray.tmin + (ray.tmax - ray.tmin) * k as f64 / 200.0;
                            if !ray.is_live() {
                                break;
                            }
                            let f = scene.eval(ray.at(t));
                            assert!(
                                f < 0.0,
                                "{name}: gap {g:?}: F = {f} at ({row}, {col}) t {t}"
                            );
                        }
                    }
                }
                ray_gaps += 1;
            }
            if name.contains("bumps-64 (perspective)") {
                assert!(ray_gaps > 0, "{name}: no gap proven on the rays alone");
            }
        }
    }
}
