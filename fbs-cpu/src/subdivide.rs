//! The view-volume subdivision: a quadtree over the image, binary subdivision along depth.

use fbs_core::bound::{
    enclose_objects, enclose_program, enclose_program_with_slope, isotropic_slope_minus_z,
    quadric_slope, quadric_slope_minus_z, Cell, Counters, Interval, ObjectSums, QuadricBound,
};
use fbs_core::{Aabb, FlatScene, FrameStats, Isotropic, Op, Ray, RayGen};

use crate::coarse;
use crate::isocells;
use crate::out::Sink;
#[cfg(target_arch = "x86_64")]
use crate::packet;
use crate::ray::{self, Hit, RayTerms};

/// Tiles of the first phase are at most this many pixels on a side.
pub const TILE: u32 = 16;

/// A cell of at most this many pixels that fails the monotonicity test is solved by each ray's
/// 1D search ([`ray::search`]) instead of being split further.
pub const SEARCH_PIXELS: u32 = 4;

/// [`SEARCH_PIXELS`] in the tiles whose rays' searches run in packets (one-object orthographic
/// tiles and the Taylor method; with packets on x86-64 with AVX2, and the same cells without,
/// so that the frames do not depend on the packets): there a search costs a fraction of the
/// two more levels of cells (value and slope enclosures) it replaces. Instructions at 1024²,
/// 1 thread (AVX2 packets), with 4, 8, 16, 32 and 64: paper-16384 845, 791, 783, 946, 1076 M;
/// paper-1024 432, 404, 390, 394, 398 M; bumps-256 819, 793, 782, 762, 760 M. Without packets
/// 16 costs paper-16384 4 % more than 4 and saves paper-1024 3 %; with the interval method
/// (which keeps 4) it would cost 39 % (paper-1024 at 512²).
pub const SEARCH_PIXELS_PACKETS: u32 = 16;

/// In the tiles of [`SEARCH_PIXELS_PACKETS`], a failing cell of up to twice as many pixels
/// goes to the searches too when its rays carry at most this many perturbations: a cell costs
/// a fixed part (its box, the pending rays, the enclosures' and slopes' set-up) besides its
/// terms, and with few terms the searches' segments are cheaper than two more levels of cells
/// (more segments and terms counted, less time: wall pairs at 1024², 2 threads, with 2, 3, 4,
/// 6: paper-1024 0.927, 0.932, 0.929, 0.922; paper-16384 0.928, 0.942, 0.939, 0.976;
/// bumps-256 0.971, 0.976, 0.971, 0.954; 8 costs paper-16384 5 %; docs/BENCHMARKS.md).
pub const SEARCH_FEW_TERMS: usize = 4;

/// A cell whose half-diagonal is at most this fraction of the smallest support radius of its
/// tile's perturbations encloses its terms, value and slope, as one first-order Taylor form
/// ([`fbs_core::bound::CellSum`], [`fbs_core::bound::CellSlopeSum`], with the Taylor method):
/// small against the bumps, their linear parts dominate, and those of overlapping bumps and
/// dents cancel. On larger cells the terms' own second-order bounds are wide and the sum of
/// their exact ranges wins; there the second pass costs more than it saves. Instructions at
/// 1024², 1 thread, value form only, with the fraction 1, 1/2, 1/4, 1/8: paper-16384 951, 910,
/// 898, 898 M, bumps-256 893, 891, 888, 912 M; with the slope form too, 0.18, 0.25, 0.35, 0.5:
/// paper-16384 901, 900, 901, 927 M, bumps-256 846, 820, 822, 824 M, bumps-1024 2968, 3017,
/// 3019, 3031 M.
pub const COMBINED_CELLS: f64 = 0.25;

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

/// The orthographic rays' x per column and y per row of a phase-2 tile (the values of
/// [`RayGen::tile_cell`]'s corners), so that a cell of the tile is built from its corners
/// without the camera's divisions.
#[derive(Clone, Copy)]
struct Grid {
    xs: [f64; TILE as usize],
    ys: [f64; TILE as usize],
    bounds: Aabb,
}

impl Grid {
    /// [`cell_of`] for the sub-rectangle `r` of the tile at (`c0`, `r0`): the box of its rays
    /// over `[t0, t1]` clipped to the bounds, from the corners directly.
    #[inline]
    fn cell(&self, tile: &Rect, r: &Rect, t0: f64, t1: f64) -> Option<Cell> {
        let (cx, ry) = ((r.c0 - tile.c0) as usize, (r.r0 - tile.r0) as usize);
        let (cx1, ry1) = ((r.c1 - tile.c0) as usize, (r.r1 - tile.r0) as usize);
        let b = &self.bounds;
        let min = [
            self.xs[cx].max(b.min[0]),
            self.ys[ry1].max(b.min[1]),
            (1.0 - t1).max(b.min[2]),
        ];
        let max = [
            self.xs[cx1].min(b.max[0]),
            self.ys[ry].min(b.max[1]),
            (1.0 - t0).min(b.max[2]),
        ];
        if (0..3).all(|i| min[i] <= max[i]) {
            Some(Cell::from_corners(min, max))
        } else {
            None
        }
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
    plan_with::<B>(scene, rays, crate::has_avx512())
}

/// [`plan`], with the coarse filter's AVX-512 path or not (the same plan either way).
fn plan_with<B: QuadricBound>(
    scene: &FlatScene,
    rays: &RayGen,
    avx512: bool,
) -> (Vec<Tile>, Vec<Rect>, FrameStats) {
    let (t0, t1) = rays.t_range();
    let root = Rect {
        c0: 0,
        c1: rays.width() - 1,
        r0: 0,
        r1: rays.height() - 1,
    };
    let mut q = Quad {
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
    };
    if B::EXACT_ISOTROPIC {
        // The sphere-shaped perturbations as columns for the coarse filter, the others (and
        // those whose support is empty) by index.
        let mut sup = coarse::take(scene.perts.len());
        let mut other = Vec::new();
        for (i, p) in scene.perts.iter().enumerate() {
            match support_of(p, i as u32) {
                Some(e) => sup.push(&e),
                None => other.push(i as u32),
            }
        }
        q.quad_iso::<B>(root, &sup, &other);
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

/// What phase 1's nodes above the tiles need of a sphere-shaped perturbation: the box around
/// its support (where Q > 0) and the enclosure of `f max(Q, 0)³` over all space,
/// `[min(0, f w³), max(0, f w³)]` (Q is at most w). None for the others and for an empty
/// support (they are enclosed exactly at every node).
fn support_of(p: &fbs_core::FlatPert, index: u32) -> Option<coarse::Entry> {
    let s = p.iso.as_ref()?;
    if s.w <= 0.0 {
        return None;
    }
    // The radius sqrt(w / k), inflated against rounding.
    let rho = (s.w / s.k).sqrt() * (1.0 + 1e-9);
    let pad = |c: f64| rho + 1e-12 * (1.0 + c.abs());
    let w3 = p.f * s.w * s.w * s.w;
    Some(coarse::Entry {
        min: s.m.map(|c| c - pad(c)),
        max: s.m.map(|c| c + pad(c)),
        all: Interval::new(w3.min(0.0), w3.max(0.0)),
        index,
        object: p.object,
    })
}

struct Quad<'a> {
    scene: &'a FlatScene,
    rays: &'a RayGen,
    /// The coarse filter's AVX-512 path.
    avx512: bool,
    t0: f64,
    t1: f64,
    out: Vec<Tile>,
    gaps: Vec<Rect>,
    counters: Counters,
    objs: Vec<Interval>,
    stack: Vec<Interval>,
}

impl Quad<'_> {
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

    /// A node with [`QuadricBound::EXACT_ISOTROPIC`]: its sphere-shaped perturbations `sup`
    /// as columns, the others `other` by index. Above the tiles the enclosures are coarser
    /// than [`enclose_objects`]'s and far cheaper: a sphere-shaped perturbation stays when the
    /// box of its support meets the cell and adds its enclosure over all space
    /// ([`coarse::filter`]); the others are enclosed exactly. A tile encloses the perturbations
    /// that met its cell exactly: a sphere's range over a box only shrinks with the box, so
    /// the tiles keep the same perturbations as exact enclosures all the way down would, and
    /// reject as before; only a node above them that the exact sums would have dropped may
    /// now be split into tiles that are dropped.
    fn quad_iso<B: QuadricBound>(&mut self, r: Rect, sup: &coarse::Supports, other: &[u32]) {
        let Some(cell) = cell_of(self.rays, &r, self.t0, self.t1) else {
            self.gaps.push(r);
            return;
        };
        let scene = self.scene;
        let (lo, hi) = (cell.min(), cell.max());
        let mut kept = coarse::take(sup.len());
        let part = coarse::filter(self.avx512, sup, &lo, &hi, &mut kept);
        if is_leaf(&r) {
            // The exact enclosures of what met the cell, in index order; counted as the
            // perturbations tested.
            let mut active = Vec::with_capacity(kept.len() + other.len());
            merge_sorted(kept.indices(), other.iter().copied(), &mut active);
            coarse::give(kept);
            let mut child = Vec::with_capacity(active.len());
            enclose_objects::<B>(
                scene,
                &cell,
                &active,
                &mut child,
                &mut self.objs,
                &mut self.counters,
            );
            self.counters.terms += (sup.len() + other.len() - active.len()) as u64;
            if !self.rejects(r) {
                self.tile(r, child);
            }
            return;
        }
        self.objs.clear();
        self.counters.cells += 1;
        self.counters.terms += (scene.objects.len() + sup.len() + other.len()) as u64;
        for o in &scene.objects {
            self.objs.push(B::enclose(&o.base, &cell));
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
        coarse::give(kept);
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
        if !parallel {
            node(self, a);
            node(self, b);
            return;
        }
        let (mut left, mut right) = (self.fork(), self.fork());
        rayon::join(|| node(&mut left, a), || node(&mut right, b));
        for half in [left, right] {
            self.out.extend(half.out);
            self.gaps.extend(half.gaps);
            self.counters.cells += half.counters.cells;
            self.counters.terms += half.counters.terms;
        }
    }

    /// An empty node collector over the same scene and rays.
    fn fork(&self) -> Self {
        Quad {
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
        }
    }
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

/// Per-thread scratch space, reused across tiles.
pub struct Scratch {
    pub(crate) levels: Vec<Vec<u32>>,
    /// The lists of `levels` as columns, in the tiles of [`TileCtx::iso_cells`].
    iso: Vec<isocells::IsoCols>,
    objs: Vec<Interval>,
    slopes: Vec<Interval>,
    pairs: Vec<(Interval, Interval)>,
    stack: Vec<Interval>,
    pub(crate) terms: RayTerms,
    /// The one-object terms of a ray.
    one: ray::OneObject,
    search: ray::SearchScratch,
    pub(crate) pix: Vec<Ray>,
    /// Enclosures of the child list's perturbations in the last enclosed cell.
    kept: Vec<(Interval, f64)>,
    /// The packets' 1D searches.
    #[cfg(target_arch = "x86_64")]
    packet_search: [packet::PacketSearch; 2],
}

impl Scratch {
    /// Scratch for a scene.
    pub fn new(scene: &FlatScene) -> Self {
        Scratch {
            levels: Vec::new(),
            iso: Vec::new(),
            objs: Vec::with_capacity(scene.objects.len()),
            slopes: Vec::with_capacity(scene.objects.len()),
            pairs: Vec::with_capacity(scene.stack_depth),
            stack: Vec::with_capacity(scene.stack_depth),
            terms: RayTerms::new(scene),
            one: ray::OneObject::new(),
            search: ray::SearchScratch::default(),
            pix: Vec::with_capacity((TILE * TILE) as usize),
            kept: Vec::new(),
            #[cfg(target_arch = "x86_64")]
            packet_search: Default::default(),
        }
    }
}

/// What one tile did.
#[derive(Clone, Copy, Debug, Default)]
pub struct TileWork {
    /// Enclosures and terms evaluated.
    pub counters: Counters,
    /// Pixels that hit a surface.
    pub hits: u64,
}

struct TileCtx<'a, 'b, B> {
    scene: &'a FlatScene,
    rays: &'a RayGen,
    eps: f64,
    rect: Rect,
    /// The tile's rays, row-major (empty with `lazy`).
    pix: Vec<Ray>,
    /// An orthographic tile's rays by row and column ([`LazyRays`]), instead of `pix`.
    lazy: Option<LazyRays>,
    /// The pixels whose ray passes through the bounds.
    live: PixBits,
    /// The live pixels not resolved yet.
    open: PixBits,
    unresolved: usize,
    scratch: &'a mut Scratch,
    sink: &'a Sink<'b>,
    /// The object of a one-object program: with no active perturbation F is then that base
    /// quadric, an exact quadratic along each ray.
    single: Option<u32>,
    /// The orthographic tile's common ray data (entry parameter and face), when the rays are
    /// parallel and share them: the cells of a one-object program then go through packets.
    uniform: Option<Ray>,
    /// The orthographic tile's ray coordinates, for its cells.
    grid: Option<Grid>,
    /// Hits waiting for their colour (with packets, under the orthographic camera).
    #[cfg(target_arch = "x86_64")]
    queue: Option<packet::ShadeQueue>,
    counters: Counters,
    hits: u64,
    combine_below: f64,
    /// [`SEARCH_PIXELS`] or [`SEARCH_PIXELS_PACKETS`].
    search_pixels: u32,
    /// Whether the CPU has AVX-512 ([`slope_objects_kept`], [`isocells::enclose`]).
    avx512: bool,
    /// Whether the cells enclose their terms from columns ([`isocells`]): a one-object scene,
    /// every active perturbation sphere-shaped, the Taylor method.
    iso_cells: bool,
    _b: std::marker::PhantomData<B>,
}

/// [`fbs_core::bound::enclose_objects`], also keeping the enclosure of each perturbation of the child list in
/// `kept` (same order), for [`slope_objects_kept`].
#[allow(clippy::too_many_arguments)]
fn enclose_objects_keep<B: QuadricBound>(
    scene: &FlatScene,
    cell: &Cell,
    active: &[u32],
    out: &mut Vec<u32>,
    objs: &mut Vec<Interval>,
    kept: &mut Vec<(Interval, f64)>,
    counters: &mut Counters,
    combine: bool,
) {
    out.clear();
    objs.clear();
    kept.clear();
    counters.cells += 1;
    counters.terms += (scene.objects.len() + active.len()) as u64;
    for o in &scene.objects {
        objs.push(B::enclose(&o.base, cell));
    }
    // Without a branch on which terms stay (which is data, mispredicted often): every term
    // is written at the end of the child list, and the list grows by one where it stays; a
    // term that drops out adds its enclosure `[0, 0]` (nothing) to its object's. The lists
    // are written into their spare capacity, not first filled and then overwritten.
    out.reserve(active.len());
    kept.reserve(active.len());
    let (slots, kept_slots) = (out.spare_capacity_mut(), kept.spare_capacity_mut());
    let (slots, kept_slots) = (&mut slots[..active.len()], &mut kept_slots[..active.len()]);
    let mut n = 0;
    let mut sums = ObjectSums::new(objs);
    for (j, &i) in active.iter().enumerate() {
        let p = &scene.perts[i as usize];
        let (q, w) = B::enclose_pert_line_max(p, cell);
        // n <= j < active.len(): the slots exist (the compiler cannot see it).
        debug_assert!(n <= j);
        let n_ = n.min(j);
        slots[n_].write(i);
        kept_slots[n_].write((q, w));
        sums.add(p.object, q.clamped_cube_times(p.f));
        n += (q.hi > 0.0) as usize;
    }
    drop(sums);
    // SAFETY: the first n slots of both lists were written above (n <= active.len(), within
    // the capacity reserved).
    unsafe {
        out.set_len(n);
        kept.set_len(n);
    }
    if combine && objs[0].straddles_zero() {
        combine_cell(scene, cell, out, kept, &mut objs[0]);
    }
}

/// The largest squared half-diagonal of the cells of `tile` that enclose their terms as one
/// first-order Taylor form ([`combine_cell`]): with the Taylor method, in a one-object scene
/// whose tile has only sphere-shaped perturbations, `(COMBINED_CELLS · r)²` for the smallest
/// support radius r among them; otherwise 0 (none).
fn combine_below<B: QuadricBound>(scene: &FlatScene, tile: &Tile) -> f64 {
    if !B::EXACT_ISOTROPIC || scene.objects.len() != 1 {
        return 0.0;
    }
    let k = COMBINED_CELLS * COMBINED_CELLS;
    tile.active
        .iter()
        .try_fold(f64::INFINITY, |m, &i| {
            let s = scene.perts[i as usize].iso.as_ref()?;
            Some(m.min(k * s.w / s.k))
        })
        .unwrap_or(0.0)
}

/// A small cell of a one-object scene whose enclosure holds zero: the first-order Taylor form
/// of the base and the kept perturbations summed before it is bounded
/// ([`fbs_core::bound::CellSum`]), intersected with `e`, the sum of the terms' ranges.
/// Every kept perturbation is sphere-shaped (the tile's `combine_below` is zero otherwise).
fn combine_cell(
    scene: &FlatScene,
    cell: &Cell,
    active: &[u32],
    kept: &[(Interval, f64)],
    e: &mut Interval,
) {
    let mut sum = fbs_core::bound::CellSum::new(cell);
    for (&i, (q, _)) in active.iter().zip(kept) {
        let p = &scene.perts[i as usize];
        let Some(s) = &p.iso else {
            return;
        };
        sum.add_isotropic(s, p.f, *q, cell);
    }
    tighten(e, sum.finish(&scene.objects[0].base, cell));
}

/// `e` narrowed to its intersection with `c` (both enclose the same function); `e` itself
/// where rounding would leave the intersection empty (both nearly touch there).
#[inline]
fn tighten(e: &mut Interval, c: Interval) {
    let (lo, hi) = (e.lo.max(c.lo), e.hi.min(c.hi));
    if lo <= hi {
        *e = Interval::new(lo, hi);
    }
}

/// [`fbs_core::bound::slope_objects`] over the cell just enclosed by [`enclose_objects_keep`], whose child
/// list is `active`: the perturbations' value enclosures are the kept ones instead of being
/// computed again (the same intervals; the same terms counted).
///
/// With `avx512` (the caller checked the CPU) the same code compiled for AVX-512
/// ([`slope_objects_kept_avx512`]): the same operations, so the same intervals, without the
/// branches of the baseline's selects (the narrowing's square root and minima): about 30 %
/// fewer samples in this function on paper-16384 (docs/BENCHMARKS.md).
#[allow(clippy::too_many_arguments)]
fn slope_objects_kept(
    avx512: bool,
    scene: &FlatScene,
    cell: &Cell,
    dir: &[Interval; 3],
    active: &[u32],
    kept: &[(Interval, f64)],
    slopes: &mut Vec<Interval>,
    counters: &mut Counters,
    combine: bool,
) {
    #[cfg(target_arch = "x86_64")]
    if avx512 {
        // SAFETY: the caller checked that the CPU has the features enabled there.
        unsafe {
            slope_objects_kept_avx512(scene, cell, dir, active, kept, slopes, counters, combine)
        };
        return;
    }
    let _ = avx512;
    slope_objects_kept_body(scene, cell, dir, active, kept, slopes, counters, combine);
}

/// [`slope_objects_kept_body`] compiled with AVX-512 (the baseline's scalar code, its
/// selects done with masks).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512dq,avx512vl,avx512bw,avx2")]
#[allow(clippy::too_many_arguments)]
unsafe fn slope_objects_kept_avx512(
    scene: &FlatScene,
    cell: &Cell,
    dir: &[Interval; 3],
    active: &[u32],
    kept: &[(Interval, f64)],
    slopes: &mut Vec<Interval>,
    counters: &mut Counters,
    combine: bool,
) {
    slope_objects_kept_body(scene, cell, dir, active, kept, slopes, counters, combine);
}

#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn slope_objects_kept_body(
    scene: &FlatScene,
    cell: &Cell,
    dir: &[Interval; 3],
    active: &[u32],
    kept: &[(Interval, f64)],
    slopes: &mut Vec<Interval>,
    counters: &mut Counters,
    combine: bool,
) {
    debug_assert_eq!(active.len(), kept.len());
    slopes.clear();
    counters.terms += (scene.objects.len() + active.len()) as u64;
    // The orthographic direction: the z row of the slope only (the same bounds).
    let minus_z = fbs_core::bound::is_minus_z(dir);
    let slope = |q: &fbs_core::Quadric| {
        if minus_z {
            quadric_slope_minus_z(q, cell)
        } else {
            quadric_slope(q, cell, dir)
        }
    };
    for o in &scene.objects {
        slopes.push(slope(&o.base));
    }
    let mut sums = ObjectSums::new(slopes);
    for (&i, (q, w)) in active.iter().zip(kept) {
        let p = &scene.perts[i as usize];
        if q.hi > 0.0 {
            let (l, h) = (q.lo.max(0.0), q.hi.max(0.0));
            let d = match (&p.iso, minus_z) {
                (Some(s), true) => isotropic_cube_slope(s, p.f, l, h, *w, cell),
                _ => Interval::new(l * l, h * h)
                    .nonneg_mul(slope(&p.q))
                    .scale(3.0 * p.f),
            };
            sums.add(p.object, d);
        }
    }
    drop(sums);
    if minus_z && combine && slopes[0].straddles_zero() {
        combine_slope(scene, cell, active, kept, &mut slopes[0]);
    }
}

/// [`combine_cell`] for the slope along the orthographic rays: the first-order Taylor form of
/// the base's and the kept perturbations' slopes summed before it is bounded
/// ([`fbs_core::bound::CellSlopeSum`]), intersected with `e`, the sum of their enclosures.
fn combine_slope(
    scene: &FlatScene,
    cell: &Cell,
    active: &[u32],
    kept: &[(Interval, f64)],
    e: &mut Interval,
) {
    let mut sum = fbs_core::bound::CellSlopeSum::new(cell);
    for (&i, (q, w)) in active.iter().zip(kept) {
        let p = &scene.perts[i as usize];
        let Some(s) = &p.iso else {
            return;
        };
        if q.lo > 0.0 {
            sum.add_isotropic(s, p.f, *q, cell);
        } else if q.hi > 0.0 {
            sum.add_apart(isotropic_cube_slope(s, p.f, 0.0, q.hi, *w, cell));
        }
    }
    tighten(e, sum.finish(&scene.objects[0].base, cell));
}

/// The slope enclosure of `f max(Q, 0)³` along -z over a cell where `max(Q, 0)` lies in
/// `[l, h]`, for the isotropic Q = `s` whose largest value on the cell's lines along z is `w`:
/// `3 f [l², h²] · ∂Q/∂t`, narrowed by the shape bound ([`narrow_isotropic`]).
#[inline]
fn isotropic_cube_slope(s: &Isotropic, f: f64, l: f64, h: f64, w: f64, cell: &Cell) -> Interval {
    let d = Interval::new(l * l, h * h)
        .nonneg_mul(isotropic_slope_minus_z(s, cell))
        .scale(3.0 * f);
    narrow_isotropic(d, s, f, w, l, h)
}

/// The slope enclosure `d` of `f max(Q, 0)³` along -z over a cell where `max(Q, 0)` lies in
/// `[l, h]`, Q is the isotropic `s` and `w` its largest value on the cell's lines along z
/// ([`fbs_core::bound::isotropic_line_max_z`]), narrowed by the shape bound
/// ([`fbs_core::bound::cube_slope_bound`]).
#[inline]
fn narrow_isotropic(d: Interval, s: &Isotropic, f: f64, w: f64, l: f64, h: f64) -> Interval {
    let m = fbs_core::bound::cube_slope_bound_root(l, h, w, s.root_k);
    fbs_core::bound::narrow_symmetric(d, 3.0 * f.abs() * m)
}

/// Phase 2: resolve every pixel of one tile and write it into the frame.
pub(crate) fn render_tile<B: QuadricBound>(
    scene: &FlatScene,
    rays: &RayGen,
    eps: f64,
    tile: &Tile,
    scratch: &mut Scratch,
    sink: &Sink,
) -> TileWork {
    #[cfg(target_arch = "x86_64")]
    if let ([Op::Push(o)], true, true, true) = (
        &scene.program[..],
        tile.active.is_empty(),
        sink.packets != crate::Packets::Off,
        rays.is_orthographic(),
    ) {
        if let Some(work) = plain_tile(scene, rays, eps, tile, sink, *o) {
            return work;
        }
    }
    let r = tile.rect;
    let mut pix = std::mem::take(&mut scratch.pix);
    // An orthographic tile's rays from its rows and columns, built where needed; the others'
    // rays stored.
    let (template, grid, lazy) = match LazyRays::new(rays, &r) {
        Some((l, template, grid)) => {
            pix.clear();
            (template, Some(grid), Some(l))
        }
        None => {
            let (template, grid) = tile_rays_grid(rays, &r, &mut pix);
            (template, grid, None)
        }
    };
    let mut live = PixBits::default();
    let w = r.cols() as usize;
    for k in 0..r.rows() as usize {
        for c in 0..w {
            let is_live = match &lazy {
                Some(l) => l.live(k, c),
                None => pix[k * w + c].is_live(),
            };
            if is_live {
                live.set(k * w + c);
            }
        }
    }
    let unresolved = live.count();
    if scratch.levels.is_empty() {
        scratch.levels.push(Vec::new());
    }
    scratch.levels[0].clear();
    scratch.levels[0].extend_from_slice(&tile.active);
    let iso_cells = B::EXACT_ISOTROPIC
        && scene.objects.len() == 1
        && tile
            .active
            .iter()
            .all(|&i| scene.perts[i as usize].iso.is_some());
    if iso_cells {
        if scratch.iso.is_empty() {
            scratch.iso.push(Default::default());
        }
        scratch.iso[0].load(scene, &tile.active);
    }
    let single = match scene.program[..] {
        [Op::Push(o)] => Some(o),
        _ => None,
    };
    let mut ctx = TileCtx::<B> {
        scene,
        rays,
        eps,
        rect: r,
        pix,
        lazy,
        live,
        open: live,
        unresolved,
        scratch,
        sink,
        single,
        uniform: template.filter(|_| single.is_some() && sink.packets != crate::Packets::Off),
        grid,
        #[cfg(target_arch = "x86_64")]
        queue: (sink.packets != crate::Packets::Off && sink.shader.fixed())
            .then(|| packet::ShadeQueue::new(sink.packets)),
        counters: Counters::default(),
        hits: 0,
        combine_below: combine_below::<B>(scene, tile),
        iso_cells,
        search_pixels: SEARCH_PIXELS,
        avx512: crate::has_avx512(),
        _b: std::marker::PhantomData,
    };
    // Where packets would search (with or without them: the same cells either way, so the
    // frames do not depend on the packets).
    if template.is_some() && single.is_some() && B::COMBINED_SEGMENTS {
        ctx.search_pixels = SEARCH_PIXELS_PACKETS;
    }
    if ctx.unresolved > 0 {
        ctx.cell(r, tile.t0, tile.t1, 0);
    }
    ctx.write_misses();
    #[cfg(target_arch = "x86_64")]
    if let Some(q) = &mut ctx.queue {
        q.flush(&sink.shader, &sink.out);
    }
    let work = TileWork {
        counters: ctx.counters,
        hits: ctx.hits,
    };
    ctx.scratch.pix = ctx.pix;
    work
}

/// A tile with no active perturbation of a one-object scene under the orthographic camera: F
/// is the base quadric in the whole tile, so every ray is solved in closed form, in packets,
/// straight from the pixel coordinates (no per-pixel ray records, no cell recursion): the
/// same rays, values, hits, misses and counters as [`TileCtx::solve_exact`] on the tile.
/// `None` where the tile's rays do not take the packets' shape (the caller goes the general
/// way).
#[cfg(target_arch = "x86_64")]
pub(crate) fn plain_tile(
    scene: &FlatScene,
    rays: &RayGen,
    eps: f64,
    tile: &Tile,
    sink: &Sink,
    o: u32,
) -> Option<TileWork> {
    let r = tile.rect;
    // The rays of `tile_rays_into`, straight from the pixel coordinates.
    let t = OrthoTile::new(rays, &r)?;
    if !is_minus_z(t.template.dir) {
        return None;
    }
    let (u, cols) = (t.template, t.cols);
    let obj = &scene.objects[o as usize];
    let job = packet::Job {
        base: &obj.base,
        perts: &[],
        albedo: obj.color,
        tmin: u.tmin,
        entry_normal: u.entry_normal,
        eps,
        shader: &sink.shader,
        split_root: false,
    };
    let (s0, s1) = (tile.t0.max(u.tmin), tile.t1.min(u.tmax));
    let live = u.is_live() && s0 <= s1;
    let mut work = TileWork::default();
    let mut p = packet::Packet::new(sink.packets, u.origin[2], s0, s1);
    let mut res = packet::Resolved::new();
    let mut flush = |p: &mut packet::Packet, work: &mut TileWork| {
        packet::count(&job, p, &mut work.counters);
        packet::resolve(sink.packets, &job, p, &mut res);
        for k in 0..p.n {
            if res.hit >> k & 1 == 1 {
                let n = [res.n[0][k] as f32, res.n[1][k] as f32, res.n[2][k] as f32];
                sink.out.hit(p.fi[k], res.t[k] as f32, n, res.rgba[k]);
                work.hits += 1;
            } else {
                sink.out.misses(p.fi[k], 1);
            }
        }
        p.n = 0;
    };
    for row in r.r0..=r.r1 {
        let (y, _, y_in) = OrthoTile::row(rays, &r, row);
        let first = sink.index(row, r.c0);
        if !(live && y_in) {
            sink.out.misses(first, cols);
            continue;
        }
        for k in 0..cols {
            if !t.x_in[k] {
                sink.out.misses(first + k, 1);
            } else if p.push(0, first + k, t.xs[k], y) {
                flush(&mut p, &mut work);
            }
        }
    }
    if p.n > 0 {
        flush(&mut p, &mut work);
    }
    Some(work)
}

/// The orthographic rays of a tile at most [`TILE`] columns wide, as `tile_rays_into` builds
/// them and `plain_tile` reads them: the common ray (its clip against the bounds' depth slab,
/// done once; its origin the first pixel's) and, per column, the x of the origins and whether
/// it lies in the bounds' x range. `None` for a wider rectangle or a perspective camera.
#[derive(Clone, Copy)]
struct OrthoTile {
    template: Ray,
    cols: usize,
    xs: [f64; TILE as usize],
    x_in: [bool; TILE as usize],
}

impl OrthoTile {
    fn new(rays: &RayGen, r: &Rect) -> Option<Self> {
        let cols = r.cols() as usize;
        if !rays.is_orthographic() || cols > TILE as usize {
            return None;
        }
        let b = rays.bounds();
        let (o, d) = rays.ray_at(r.c0 as f64 + 0.5, r.r0 as f64 + 0.5);
        let slab = Aabb {
            min: [f64::NEG_INFINITY, f64::NEG_INFINITY, b.min[2]],
            max: [f64::INFINITY, f64::INFINITY, b.max[2]],
        };
        let mut t = OrthoTile {
            template: fbs_core::camera::clip(o, d, &slab),
            cols,
            xs: [0.0; TILE as usize],
            x_in: [false; TILE as usize],
        };
        for k in 0..cols {
            let x = rays
                .ray_at((r.c0 + k as u32) as f64 + 0.5, r.r0 as f64 + 0.5)
                .0[0];
            t.xs[k] = x;
            t.x_in[k] = !(x < b.min[0] || x > b.max[0]);
        }
        Some(t)
    }

    /// The ray of column `k` in a row whose origins have `y` and `z` (`y_in`: y lies in the
    /// bounds' y range): the template from there, marked as missing the bounds outside them.
    #[inline]
    fn ray(&self, k: usize, y: f64, z: f64, y_in: bool) -> Ray {
        let mut ray = self.template;
        ray.origin = [self.xs[k], y, z];
        if !(y_in && self.x_in[k]) {
            ray.tmax = -1.0;
        }
        ray
    }

    /// The origins' y and z of a row, and whether y lies in the bounds' y range.
    fn row(rays: &RayGen, r: &Rect, row: u32) -> (f64, f64, bool) {
        let b = rays.bounds();
        let (o, _) = rays.ray_at(r.c0 as f64 + 0.5, row as f64 + 0.5);
        (o[1], o[2], !(o[1] < b.min[1] || o[1] > b.max[1]))
    }
}

/// A set of a tile's pixels (at most [`TILE`]² of them, row-major), as bits.
#[derive(Clone, Copy, Default)]
struct PixBits([u64; (TILE * TILE / 64) as usize]);

impl PixBits {
    #[inline]
    fn get(&self, i: usize) -> bool {
        self.0[i >> 6] >> (i & 63) & 1 == 1
    }
    #[inline]
    fn set(&mut self, i: usize) {
        self.0[i >> 6] |= 1 << (i & 63);
    }
    #[inline]
    fn clear(&mut self, i: usize) {
        self.0[i >> 6] &= !(1 << (i & 63));
    }
    fn count(&self) -> usize {
        self.0.iter().map(|w| w.count_ones() as usize).sum()
    }
    /// Pixels `start..start + len` (`len` at most 32) as the low bits.
    #[inline]
    fn row(&self, start: usize, len: usize) -> u32 {
        let (w, off) = (start >> 6, start & 63);
        let mut bits = self.0[w] >> off;
        if off + len > 64 {
            bits |= self.0[w + 1] << (64 - off);
        }
        (bits & ((1u64 << len) - 1)) as u32
    }
}

/// An orthographic phase-1 tile's rays, kept by column and row: the rays of
/// [`tile_rays_grid`] (the same values), each built where it is needed instead of 256 records
/// of 88 bytes written per tile and read back (3 % of paper-1024's frame).
#[derive(Clone, Copy)]
struct LazyRays {
    t: OrthoTile,
    ys: [f64; TILE as usize],
    zs: [f64; TILE as usize],
    y_in: [bool; TILE as usize],
}

impl LazyRays {
    /// For an orthographic tile of at most [`TILE`] rows and columns, with the template of
    /// [`tile_rays_grid`] and the cells' grid.
    fn new(rays: &RayGen, r: &Rect) -> Option<(Self, Option<Ray>, Grid)> {
        if r.rows() > TILE {
            return None;
        }
        let t = OrthoTile::new(rays, r)?;
        let mut l = LazyRays {
            t,
            ys: [0.0; TILE as usize],
            zs: [0.0; TILE as usize],
            y_in: [false; TILE as usize],
        };
        for row in r.r0..=r.r1 {
            let k = (row - r.r0) as usize;
            (l.ys[k], l.zs[k], l.y_in[k]) = OrthoTile::row(rays, r, row);
        }
        let grid = Grid {
            xs: t.xs,
            ys: l.ys,
            bounds: rays.bounds(),
        };
        Some((l, is_minus_z(t.template.dir).then_some(t.template), grid))
    }

    /// The ray of the pixel at row `k` and column `c` of the tile (from its first).
    #[inline]
    fn ray(&self, k: usize, c: usize) -> Ray {
        self.t.ray(c, self.ys[k], self.zs[k], self.y_in[k])
    }

    /// [`Ray::is_live`] of [`Self::ray`], without building the ray.
    #[inline]
    fn live(&self, k: usize, c: usize) -> bool {
        let u = &self.t.template;
        u.tmin
            <= if self.y_in[k] && self.t.x_in[c] {
                u.tmax
            } else {
                -1.0
            }
    }
}

/// The primary rays of a tile's pixels, row-major.
pub fn tile_rays(rays: &RayGen, r: &Rect) -> Vec<Ray> {
    let mut pix = Vec::new();
    tile_rays_into(rays, r, &mut pix);
    pix
}

/// Write lane k of a resolved packet, a hit, into the frame (its colour through `queue`).
#[cfg(target_arch = "x86_64")]
#[inline]
fn write_lane(
    sink: &Sink,
    queue: &mut packet::ShadeQueue,
    albedo: [f64; 3],
    p: &packet::Packet,
    res: &packet::Resolved,
    k: usize,
) {
    let n = [res.n[0][k], res.n[1][k], res.n[2][k]];
    queue_hit(sink, queue, p.fi[k], res.t[k], n, albedo);
}

/// Write the depth and unit normal of a hit at frame pixel `fi`; its colour comes from `queue`.
#[cfg(target_arch = "x86_64")]
#[inline]
fn queue_hit(
    sink: &Sink,
    queue: &mut packet::ShadeQueue,
    fi: usize,
    t: f64,
    n: [f64; 3],
    albedo: [f64; 3],
) {
    sink.out
        .shape(fi, t as f32, [n[0] as f32, n[1] as f32, n[2] as f32]);
    queue.push(fi, n, albedo, &sink.shader, &sink.out);
}

/// Whether every ray is the orthographic direction -z (the packets' assumption).
fn is_minus_z(d: [f64; 3]) -> bool {
    d == [0.0, 0.0, -1.0]
}

/// [`tile_rays`] into a reused buffer. Orthographic rays are parallel: their clip against the
/// bounds' depth slab is the same for every pixel, so it is done once per tile
/// ([`fbs_core::camera::clip`] on a box unbounded in x and y), and per pixel only the origin
/// and the x and y slab tests remain — the same values as [`RayGen::ray`], bit for bit.
/// Returns that common ray (its origin is the first pixel's) when the rays are parallel to -z
/// and every live one shares its direction, entry parameter, exit and entry face.
pub fn tile_rays_into(rays: &RayGen, r: &Rect, pix: &mut Vec<Ray>) -> Option<Ray> {
    tile_rays_grid(rays, r, pix).0
}

/// [`tile_rays_into`], also returning the orthographic tile's ray coordinates for its cells
/// (`None` for a perspective camera or a rectangle larger than a tile).
fn tile_rays_grid(rays: &RayGen, r: &Rect, pix: &mut Vec<Ray>) -> (Option<Ray>, Option<Grid>) {
    pix.clear();
    if let Some(t) = OrthoTile::new(rays, r) {
        let mut grid = (r.rows() <= TILE).then_some(Grid {
            xs: t.xs,
            ys: [0.0; TILE as usize],
            bounds: rays.bounds(),
        });
        for row in r.r0..=r.r1 {
            let (y, z, y_in) = OrthoTile::row(rays, r, row);
            if let Some(g) = &mut grid {
                g.ys[(row - r.r0) as usize] = y;
            }
            for k in 0..t.cols {
                pix.push(t.ray(k, y, z, y_in));
            }
        }
        return (is_minus_z(t.template.dir).then_some(t.template), grid);
    }
    // A perspective camera, or not a phase-1 tile: the general path.
    for row in r.r0..=r.r1 {
        for col in r.c0..=r.c1 {
            pix.push(rays.ray(row, col));
        }
    }
    (None, None)
}

impl<B: QuadricBound> TileCtx<'_, '_, B> {
    #[inline]
    fn index(&self, row: u32, col: u32) -> usize {
        ((row - self.rect.r0) * self.rect.cols() + (col - self.rect.c0)) as usize
    }

    /// The ray of pixel `i` of the tile, at `row` and `col` of the frame.
    #[inline]
    fn ray_at(&self, i: usize, row: u32, col: u32) -> Ray {
        match &self.lazy {
            Some(l) => l.ray((row - self.rect.r0) as usize, (col - self.rect.c0) as usize),
            None => self.pix[i],
        }
    }

    /// The ray of pixel `i` of the tile.
    #[inline]
    fn ray(&self, i: usize) -> Ray {
        match &self.lazy {
            Some(l) => {
                let w = self.rect.cols() as usize;
                l.ray(i / w, i % w)
            }
            None => self.pix[i],
        }
    }

    /// Record a hit of pixel `i` of the tile: shade it and write it into the frame.
    #[inline]
    fn resolve(&mut self, i: usize, h: &Hit) {
        let w = self.rect.cols() as usize;
        let (row, col) = (self.rect.r0 + (i / w) as u32, self.rect.c0 + (i % w) as u32);
        self.resolve_at(i, row, col, h);
    }

    /// [`Self::resolve`] where the caller knows the pixel's row and column.
    #[inline]
    fn resolve_at(&mut self, i: usize, row: u32, col: u32, h: &Hit) {
        #[cfg(target_arch = "x86_64")]
        if let Some(q) = &mut self.queue {
            let sink = self.sink;
            let albedo = sink.scene.objects[h.object as usize].color;
            queue_hit(sink, q, sink.index(row, col), h.t, h.normal, albedo);
        } else {
            self.sink.hit(row, col, self.ray_at(i, row, col).dir, h);
        }
        #[cfg(not(target_arch = "x86_64"))]
        self.sink.hit(row, col, self.ray_at(i, row, col).dir, h);
        self.open.clear(i);
        self.unresolved -= 1;
        self.hits += 1;
    }

    /// Write the tile's unresolved pixels as misses.
    fn write_misses(&self) {
        let r = self.rect;
        let w = r.cols() as usize;
        let all = (1u32 << w) - 1;
        for row in r.r0..=r.r1 {
            let start = self.index(row, r.c0);
            // Not live, or live and unresolved; written run by run.
            let mut bits = (!self.live.row(start, w) | self.open.row(start, w)) & all;
            while bits != 0 {
                let c = bits.trailing_zeros();
                let run = (bits >> c).trailing_ones();
                self.sink
                    .out
                    .misses(self.sink.index(row, r.c0 + c), run as usize);
                bits &= !(((1u64 << run) - 1) << c) as u32;
            }
        }
    }

    /// A cell where no perturbation is active and the program is one object: F along each
    /// ray is that object's base quadric, an exact quadratic in t, so each pending ray's first
    /// point with F >= 0 in `[t0, t1]` is found in closed form (one term, one "cell" per ray).
    fn solve_exact(&mut self, o: u32, r: &Rect, t0: f64, t1: f64) {
        #[cfg(target_arch = "x86_64")]
        if let Some(u) = self.uniform {
            self.packets(o, &u, &[], r, t0, t1, None);
            return;
        }
        let q = &self.scene.objects[o as usize].base;
        let ortho = self.rays.is_orthographic();
        for row in r.r0..=r.r1 {
            for col in r.c0..=r.c1 {
                let i = self.index(row, col);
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
                if let Some(t) = crate::methods::first_nonnegative(k.a, k.b, k.c, s0, s1) {
                    let h = ray::hit_at(self.scene, &p, t, &[], self.scratch.terms.vals());
                    self.resolve_at(i, row, col, &h);
                }
            }
        }
    }

    /// Pixel `i`'s ray and its segment within `[t0, t1]`, when it is unresolved, live and the
    /// segment is not empty.
    #[inline]
    fn open_segment(&self, i: usize, t0: f64, t1: f64) -> Option<(Ray, f64, f64)> {
        let p = self.ray(i);
        let (s0, s1) = (t0.max(p.tmin), t1.min(p.tmax));
        (self.open.get(i) && s0 <= s1).then_some((p, s0, s1))
    }

    /// Whether some ray of `r` is unresolved and overlaps `[t0, t1]`.
    fn pending(&self, r: &Rect, t0: f64, t1: f64) -> bool {
        if let Some(l) = &self.lazy {
            // The live rays of an orthographic tile share their segment.
            let u = &l.t.template;
            return u.tmin <= t1
                && u.tmax >= t0
                && (r.r0..=r.r1).any(|row| self.open_row(r, row) != 0);
        }
        for row in r.r0..=r.r1 {
            let mut bits = self.open_row(r, row);
            while bits != 0 {
                let col = r.c0 + bits.trailing_zeros();
                bits &= bits - 1;
                let p = self.ray_at(self.index(row, col), row, col);
                if p.tmin <= t1 && p.tmax >= t0 {
                    return true;
                }
            }
        }
        false
    }

    /// The open pixels of `r` in frame row `row`: bit `c` for column `r.c0 + c`.
    #[inline]
    fn open_row(&self, r: &Rect, row: u32) -> u32 {
        self.open.row(self.index(row, r.c0), r.cols() as usize)
    }

    fn cell(&mut self, r: Rect, t0: f64, t1: f64, level: usize) {
        if self.unresolved == 0 || !self.pending(&r, t0, t1) {
            return;
        }
        if let Some(o) = self.single {
            if self.scratch.levels[level].is_empty() {
                self.solve_exact(o, &r, t0, t1);
                return;
            }
        }
        if r.cols() == 1 && r.rows() == 1 {
            self.search_cell(&r, t0, t1, level);
            return;
        }
        let cell = match &self.grid {
            Some(g) => g.cell(&self.rect, &r, t0, t1),
            None => cell_of(self.rays, &r, t0, t1),
        };
        let Some(cell) = cell else {
            return;
        };
        // Small against the tile's bumps: its terms are also enclosed as one Taylor form.
        let h = cell.half;
        let combine = h[0] * h[0] + h[1] * h[1] + h[2] * h[2] <= self.combine_below;
        if self.scratch.levels.len() <= level + 1 {
            self.scratch.levels.push(Vec::new());
        }
        let active = std::mem::take(&mut self.scratch.levels[level]);
        let mut child = std::mem::take(&mut self.scratch.levels[level + 1]);
        if self.iso_cells {
            self.enclose_iso(&cell, &active, &mut child, level, combine);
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
            if self.iso_cells && fbs_core::bound::is_minus_z(&dir) {
                self.slope_iso(&cell, level + 1, combine);
            } else {
                let child = &self.scratch.levels[level + 1];
                slope_objects_kept(
                    self.avx512,
                    self.scene,
                    &cell,
                    &dir,
                    child,
                    &self.scratch.kept,
                    &mut self.scratch.slopes,
                    &mut self.counters,
                    combine,
                );
            }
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
            // A small cell whose rays are not all monotone: each ray's 1D search from here
            // costs less than the two more levels of cells (enclosures and slopes) down to
            // single pixels; a cell twice that size too where its rays carry few terms.
            let px = r.cols() * r.rows();
            if px <= self.search_pixels
                || (self.search_pixels == SEARCH_PIXELS_PACKETS
                    && px <= 2 * SEARCH_PIXELS_PACKETS
                    && self.scratch.levels[level + 1].len() <= SEARCH_FEW_TERMS)
            {
                self.search_cell(&r, t0, t1, level + 1);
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

    /// [`enclose_objects_keep`] in the tiles of [`Self::iso_cells`]: the terms from the columns
    /// of level `level` ([`isocells::enclose`]), the child list's columns into level
    /// `level + 1`'s.
    fn enclose_iso(
        &mut self,
        cell: &Cell,
        active: &[u32],
        child: &mut Vec<u32>,
        level: usize,
        combine: bool,
    ) {
        let scene = self.scene;
        let sc = &mut *self.scratch;
        while sc.iso.len() <= level + 1 {
            sc.iso.push(Default::default());
        }
        let (parent, below) = sc.iso.split_at_mut(level + 1);
        let cols = &parent[level];
        self.counters.cells += 1;
        self.counters.terms += (scene.objects.len() + active.len()) as u64;
        let base = B::enclose(&scene.objects[0].base, cell);
        let sum = isocells::enclose(
            self.avx512,
            cell,
            active,
            cols,
            child,
            &mut below[0],
            &mut sc.kept,
        );
        sc.objs.clear();
        sc.objs.push(base.add(sum));
        if combine && sc.objs[0].straddles_zero() {
            combine_cell(scene, cell, child, &sc.kept, &mut sc.objs[0]);
        }
    }

    /// [`slope_objects_kept`] along the orthographic rays in the tiles of [`Self::iso_cells`]:
    /// the kept terms of level `level` (the child list of the last enclosure) from their
    /// columns ([`isocells::slope_minus_z`]).
    fn slope_iso(&mut self, cell: &Cell, level: usize, combine: bool) {
        let scene = self.scene;
        let sc = &mut *self.scratch;
        let child = &sc.levels[level];
        self.counters.terms += (scene.objects.len() + child.len()) as u64;
        let base = quadric_slope_minus_z(&scene.objects[0].base, cell);
        let sum = isocells::slope_minus_z(self.avx512, cell, &sc.iso[level], &sc.kept);
        sc.slopes.clear();
        sc.slopes.push(base.add(sum));
        if combine && sc.slopes[0].straddles_zero() {
            combine_slope(scene, cell, child, &sc.kept, &mut sc.slopes[0]);
        }
    }

    /// [`Self::search_rays`], in packets where the tile's cells go through packets (with the
    /// Taylor method): the rays of a packet search one segment tree together
    /// ([`packet::search`]); a ray still undecided at epsilon goes on alone (the same frames
    /// and counters as one by one).
    fn search_cell(&mut self, r: &Rect, t0: f64, t1: f64, level: usize) {
        #[cfg(target_arch = "x86_64")]
        if let (Some(o), Some(u), true) = (self.single, self.uniform, B::COMBINED_SEGMENTS) {
            let scene = self.scene;
            let mut buf = [const { std::mem::MaybeUninit::uninit() }; ray::ONE_OBJECT_MAX];
            if let Some(perts) = packet::perts_of(scene, o, &self.scratch.levels[level], &mut buf) {
                self.packets(o, &u, perts, r, t0, t1, Some(level));
                return;
            }
        }
        self.search_rays(r, t0, t1, level);
    }

    #[cfg(target_arch = "x86_64")]
    /// The 1D searches of a packet's rays ([`packet::search`]): its hits written into the
    /// frame, the rays it hands over searched one by one from where it left them.
    fn flush_search(
        &mut self,
        job: &packet::Job,
        p: &mut packet::Packet,
        res: &mut packet::Resolved,
        level: usize,
    ) {
        let mut ps = std::mem::take(&mut self.scratch.packet_search[0]);
        let visits = packet::search(self.sink.packets, job, p, res, &mut ps);
        self.searched(job, p, res, &ps, visits, level);
        self.scratch.packet_search[0] = ps;
    }

    #[cfg(target_arch = "x86_64")]
    /// [`Self::flush_search`] of two packets searched together ([`packet::search_pair`]), the
    /// first packet's hits and handed rays before the second's.
    fn flush_search_pair(
        &mut self,
        job: &packet::Job,
        p: &mut [packet::Packet; 2],
        res: &mut [packet::Resolved; 2],
        level: usize,
    ) {
        let [mut ps0, mut ps1] = std::mem::take(&mut self.scratch.packet_search);
        let [p0, p1] = p;
        let [r0, r1] = res;
        let [v0, v1] = packet::search_pair(
            self.sink.packets,
            job,
            [p0, p1],
            [r0, r1],
            [&mut ps0, &mut ps1],
        );
        self.searched(job, p0, r0, &ps0, v0, level);
        self.searched(job, p1, r1, &ps1, v1, level);
        self.scratch.packet_search = [ps0, ps1];
    }

    #[cfg(target_arch = "x86_64")]
    /// A searched packet: its segments counted, its hits written, the rays it handed over
    /// searched one by one from where it left them.
    fn searched(
        &mut self,
        job: &packet::Job,
        p: &mut packet::Packet,
        res: &packet::Resolved,
        ps: &packet::PacketSearch,
        visits: u64,
        level: usize,
    ) {
        self.counters.cells += visits;
        self.counters.terms += visits * (1 + job.perts.len() as u64);
        self.write_hits(job, p, res);
        for &(k, start, end) in &ps.handed {
            let i = p.idx[k] as usize;
            let ray = self.ray(i);
            self.search_pixel_from(i, &ray, &ps.segs[start..end], level);
        }
        p.n = 0;
    }

    /// The 1D search of every pending ray of `r` over its segment within `[t0, t1]`.
    fn search_rays(&mut self, r: &Rect, t0: f64, t1: f64, level: usize) {
        for row in r.r0..=r.r1 {
            for col in r.c0..=r.c1 {
                let i = self.index(row, col);
                if let Some((ray, s0, s1)) = self.open_segment(i, t0, t1) {
                    self.search_pixel(i, &ray, s0, s1, level);
                }
            }
        }
    }

    /// The 1D search ([`ray::search`]) of pixel `i` of the tile (its ray `ray`) over
    /// `[s0, s1]` with the perturbations of level `level`; a hit is resolved.
    fn search_pixel(&mut self, i: usize, ray: &Ray, s0: f64, s1: f64, level: usize) {
        if self.split_root() && s1 - s0 > self.eps {
            let tm = 0.5 * (s0 + s1);
            self.search_pixel_from(i, ray, &[(tm, s1), (s0, tm)], level);
        } else {
            self.search_pixel_from(i, ray, &[(s0, s1)], level);
        }
    }

    /// Whether the searches of this tile start at the two halves of a ray's segment instead
    /// of the whole (in the tiles whose searches run in packets, with or without them, so the
    /// frames do not depend on the packets): a search starts in a cell whose own enclosures
    /// could not decide, and there the whole segment's enclosure leaves most rays undecided
    /// too (61 % of the lanes on paper-16384), so it is mostly work done twice; the rays it
    /// would have decided are decided by the halves instead. Wall pairs at 1024²: paper-16384
    /// 0.954–0.977, paper-4096 0.969, bumps-256 1.015 (more segments there: its root
    /// segments decide more), the rest within 1 % (docs/BENCHMARKS.md).
    fn split_root(&self) -> bool {
        self.search_pixels == SEARCH_PIXELS_PACKETS
    }

    /// [`Self::search_pixel`] from the pending segments `segs` (the last searched first; see
    /// [`ray::search_segments`]).
    fn search_pixel_from(&mut self, i: usize, ray: &Ray, segs: &[(f64, f64)], level: usize) {
        let sc = &mut *self.scratch;
        let active = &sc.levels[level];
        let (scene, eps, counters) = (self.scene, self.eps, &mut self.counters);
        // One object with few perturbations: the terms on the stack.
        let mut terms = match self.single {
            Some(o) if sc.one.load(scene, o, ray, active) => ray::AnyTerms::One(&mut sc.one),
            _ => {
                sc.terms.load(scene, ray, active);
                ray::AnyTerms::Program(ray::WithProgram {
                    terms: &mut sc.terms,
                    program: &scene.program,
                })
            }
        };
        let hit = ray::search_segments::<B, _>(
            scene,
            ray,
            &mut terms,
            active,
            segs,
            eps,
            counters,
            &mut sc.search,
        );
        if let Some(h) = hit {
            self.resolve(i, &h);
        }
    }

    /// A cell in which F is strictly monotone along every ray: per ray, the signs at the ends
    /// of its segment decide, and a sign change is refined by safeguarded Newton.
    fn solve_monotone(&mut self, r: &Rect, t0: f64, t1: f64, level: usize) {
        #[cfg(target_arch = "x86_64")]
        if let (Some(o), Some(u)) = (self.single, self.uniform) {
            let scene = self.scene;
            let mut buf = [const { std::mem::MaybeUninit::uninit() }; ray::ONE_OBJECT_MAX];
            if let Some(perts) = packet::perts_of(scene, o, &self.scratch.levels[level], &mut buf) {
                self.packets(o, &u, perts, r, t0, t1, None);
                return;
            }
        }
        for row in r.r0..=r.r1 {
            for col in r.c0..=r.c1 {
                let i = self.index(row, col);
                let Some((p, s0, s1)) = self.open_segment(i, t0, t1) else {
                    continue;
                };
                if let Some(o) = self.single {
                    // One object, few perturbations: the terms on the stack.
                    let sc = &mut *self.scratch;
                    let active = &sc.levels[level];
                    if sc.one.load(self.scene, o, &p, active) {
                        let terms = &sc.one;
                        self.counters.cells += 1;
                        self.counters.terms += terms.count();
                        let fa = terms.eval(s0).0;
                        let t = if fa >= 0.0 {
                            s0
                        } else {
                            let fb = terms.eval(s1).0;
                            if fb < 0.0 {
                                continue;
                            }
                            ray::refine_with(|t| terms.eval(t), s0, s1, fa, fb, self.eps)
                        };
                        let h = ray::hit_at(self.scene, &p, t, active, sc.terms.vals());
                        self.resolve_at(i, row, col, &h);
                        continue;
                    }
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
                let h = ray::hit_at(self.scene, &p, t, active, terms.vals());
                self.resolve(i, &h);
            }
        }
    }

    #[cfg(target_arch = "x86_64")]
    /// Every pending ray of `r` over `[t0, t1]` in packets ([`packet`]): the tile's rays are
    /// the orthographic `u` but for their origins, the program is object `o`, `perts` its
    /// active perturbations here. With `search = None` the closed-form (no `perts`) or
    /// monotone solve; with `Some(level)` the rays' 1D searches, the perturbations those of
    /// level `level`.
    #[allow(clippy::too_many_arguments)]
    fn packets(
        &mut self,
        o: u32,
        u: &Ray,
        perts: &[&fbs_core::FlatPert],
        r: &Rect,
        t0: f64,
        t1: f64,
        search: Option<usize>,
    ) {
        let scene = self.scene;
        let sink = self.sink;
        let obj = &scene.objects[o as usize];
        let job = packet::Job {
            base: &obj.base,
            perts,
            albedo: obj.color,
            tmin: u.tmin,
            entry_normal: u.entry_normal,
            eps: self.eps,
            shader: &sink.shader,
            split_root: self.split_root(),
        };
        // The rays are parallel and enter and leave the bounds together: one segment.
        let (s0, s1) = (t0.max(u.tmin), t1.min(u.tmax));
        if s0 > s1 {
            return;
        }
        // Packets are resolved or searched two at a time (`packet::resolve_pair`,
        // `packet::search_pair`): a full packet waits for the next one, and two monotone or
        // searched packets are solved together (closed-form ones one after the other).
        let mut p = [packet::Packet::new(sink.packets, u.origin[2], s0, s1); 2];
        let mut res = [packet::Resolved::new(), packet::Resolved::new()];
        let mut cur = 0;
        // The current packet's lanes, kept in a register (`Packet::push` would store and
        // reload its count for every ray: a chain through memory).
        let (mut n, cap) = (0, p[0].cap);
        let w = self.rect.cols();
        for row in r.r0..=r.r1 {
            let base = (row - self.rect.r0) * w;
            let frame_row = sink.index(row, 0);
            // The open pixels of the row, in column order.
            let mut bits = self.open_row(r, row);
            while bits != 0 {
                let col = r.c0 + bits.trailing_zeros();
                bits &= bits - 1;
                let i = base + (col - self.rect.c0);
                let ray = self.ray_at(i as usize, row, col);
                let pk = &mut p[cur];
                pk.idx[n] = i;
                pk.fi[n] = frame_row + col as usize;
                pk.x[n] = ray.origin[0];
                pk.y[n] = ray.origin[1];
                n += 1;
                if n < cap {
                    continue;
                }
                pk.n = n;
                n = 0;
                if cur == 0 {
                    cur = 1;
                } else {
                    self.flush_pair(&job, &mut p, &mut res, search);
                    cur = 0;
                }
            }
        }
        p[cur].n = n;
        if p[1].n > 0 {
            self.flush_pair(&job, &mut p, &mut res, search);
        } else if p[0].n > 0 {
            self.flush(&job, &mut p[0], &mut res[0], search);
        }
    }

    #[cfg(target_arch = "x86_64")]
    /// Resolve (`search`: see [`Self::packets`]) two packets together (the first full) and
    /// write their hits into the frame, the first packet's before the second's (as
    /// [`Self::flush`] one after the other).
    fn flush_pair(
        &mut self,
        job: &packet::Job,
        p: &mut [packet::Packet; 2],
        res: &mut [packet::Resolved; 2],
        search: Option<usize>,
    ) {
        if let Some(level) = search {
            self.flush_search_pair(job, p, res, level);
            return;
        }
        let [p0, p1] = p;
        let [r0, r1] = res;
        packet::count(job, p0, &mut self.counters);
        packet::count(job, p1, &mut self.counters);
        packet::resolve_pair(self.sink.packets, job, [p0, p1], [r0, r1]);
        for (p, r) in p.iter_mut().zip(res.iter()) {
            self.write_hits(job, p, r);
            p.n = 0;
        }
    }

    #[cfg(target_arch = "x86_64")]
    /// Resolve a packet (`search`: see [`Self::packets`]) and write its hits into the frame.
    fn flush(
        &mut self,
        job: &packet::Job,
        p: &mut packet::Packet,
        res: &mut packet::Resolved,
        search: Option<usize>,
    ) {
        if let Some(level) = search {
            self.flush_search(job, p, res, level);
            return;
        }
        packet::count(job, p, &mut self.counters);
        packet::resolve(self.sink.packets, job, p, res);
        self.write_hits(job, p, res);
        p.n = 0;
    }

    #[cfg(target_arch = "x86_64")]
    /// Write the hits of a resolved packet into the frame (their colours through the queue).
    fn write_hits(&mut self, job: &packet::Job, p: &packet::Packet, res: &packet::Resolved) {
        for k in 0..p.n {
            if res.hit >> k & 1 == 0 {
                continue;
            }
            let queue = self
                .queue
                .as_mut()
                .expect("packets shade through the queue");
            write_lane(self.sink, queue, job.albedo, p, res, k);
            self.open.clear(p.idx[k] as usize);
            self.unresolved -= 1;
            self.hits += 1;
        }
    }

    /// A cell entirely inside: every pending ray hits at its first point in the cell.
    fn fill(&mut self, r: &Rect, t0: f64, t1: f64, level: usize) {
        for row in r.r0..=r.r1 {
            let mut bits = self.open_row(r, row);
            while bits != 0 {
                let col = r.c0 + bits.trailing_zeros();
                bits &= bits - 1;
                let i = self.index(row, col);
                let p = self.ray_at(i, row, col);
                if p.tmin <= t1 && p.tmax >= t0 {
                    let t = t0.max(p.tmin);
                    let h = ray::hit_at(
                        self.scene,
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
}

#[cfg(test)]
mod tests {
    use super::*;
    use fbs_core::bound::{isotropic_line_max_z, quadric_taylor, TaylorMethod};
    use fbs_core::builtin::SplitMix64;
    use fbs_core::{Camera, Quadric};

    /// Phase 1's coarse nodes lose nothing: every tile's list is exactly the perturbations
    /// whose exact enclosure over the tile's cell is positive, taken from all of them, under
    /// both cameras, with one object and several, with sphere-shaped perturbations and
    /// others; every gap is outside the bounds or proven empty by the exact enclosures of
    /// all the terms over its own cell; and the coarse filter's AVX-512 path (where the CPU
    /// has it) gives the same plan as the portable one.
    #[test]
    fn coarse_nodes_keep_every_tile_list() {
        let persp = Camera::perspective([0.4, 0.3, 3.0], [0.0; 3], [0.0, 1.0, 0.0], 35.0);
        let example = |f: &str| {
            let path = format!("{}/../examples/{f}", env!("CARGO_MANIFEST_DIR"));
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
            ("blob", example("blob.toml"), Camera::default()),
            ("csg-hole", example("csg-hole.toml"), Camera::default()),
            ("transforms", example("transforms.toml"), Camera::default()),
            ("morph", example("morph.toml"), Camera::default()),
        ] {
            let scene = FlatScene::lower(&scene).unwrap();
            let rays = RayGen::new(&camera, 160, 120, scene.bounds).unwrap();
            let (tiles, gaps, stats) = plan::<TaylorMethod>(&scene, &rays);
            let (t2, g2, s2) = plan_with::<TaylorMethod>(&scene, &rays, false);
            assert_eq!(stats, s2, "{name}");
            assert_eq!(gaps, g2, "{name}");
            let lists = |t: &[Tile]| {
                t.iter()
                    .map(|t| (t.rect, t.active.clone()))
                    .collect::<Vec<_>>()
            };
            assert_eq!(lists(&tiles), lists(&t2), "{name}");
            assert!(!tiles.is_empty() && !gaps.is_empty(), "{name}");
            let all: Vec<u32> = (0..scene.perts.len() as u32).collect();
            let mut kept = 0;
            for t in &tiles {
                let cell = cell_of(&rays, &t.rect, t.t0, t.t1).unwrap();
                let exact: Vec<u32> = all
                    .iter()
                    .copied()
                    .filter(|&i| {
                        TaylorMethod::enclose_pert(&scene.perts[i as usize], &cell).hi > 0.0
                    })
                    .collect();
                assert_eq!(t.active, exact, "{name}: tile {:?}", t.rect);
                kept += exact.len();
            }
            assert!(kept > 0, "{name}: no tile has a perturbation");
            let (t0, t1) = rays.t_range();
            for g in &gaps {
                let Some(cell) = cell_of(&rays, g, t0, t1) else {
                    continue;
                };
                let e = fbs_core::bound::enclose_scene::<TaylorMethod>(&scene, &cell);
                assert!(e.hi < 0.0, "{name}: gap {g:?} may hold the surface: {e:?}");
            }
        }
    }

    /// The cells' column path ([`isocells`]) against the per-term one it replaces in the tiles
    /// of [`TileCtx::iso_cells`]: the same child list and kept ranges as
    /// [`enclose_objects_keep`], value and slope enclosures bit for bit the same with one
    /// term (the partial sums are then the term itself), within rounding of the sequential
    /// sums with many, and the same bits with AVX-512 as without. Cells of many sizes around
    /// the overlapping bumps and dents of `bumps-256`, with and without the combined form.
    #[test]
    fn column_cells_enclose_as_the_terms() {
        let scene = FlatScene::lower(&fbs_core::builtin::by_name("bumps-256").unwrap()).unwrap();
        let base = &scene.objects[0].base;
        let minus_z = [
            Interval::point(0.0),
            Interval::point(0.0),
            Interval::point(-1.0),
        ];
        let mut g = SplitMix64(5);
        let all: Vec<u32> = (0..scene.perts.len() as u32).collect();
        let (mut objs, mut kept, mut slopes) = (Vec::new(), Vec::new(), Vec::new());
        let mut counters = Counters::default();
        let mut kept_terms = 0;
        for t in 0..600 {
            let n = [1, 1, 2, 3, 7, 8, 9, 17, 30, 256][t % 10];
            let start = g.next_u64() as usize % (all.len() - n + 1);
            let active = &all[start..start + n];
            let m = scene.perts[active[0] as usize].iso.unwrap().m;
            let h = 0.002 * (1 << (t % 9)) as f64;
            let cell = Cell {
                center: std::array::from_fn(|i| m[i] + g.range(-0.05, 0.05)),
                half: [h, h * g.range(0.5, 2.0), h * g.range(0.5, 4.0)],
            };
            let combine = t % 3 == 0;
            let mut want = Vec::new();
            enclose_objects_keep::<TaylorMethod>(
                &scene,
                &cell,
                active,
                &mut want,
                &mut objs,
                &mut kept,
                &mut counters,
                combine,
            );
            let (want_e, want_kept) = (objs[0], kept.clone());
            slope_objects_kept_body(
                &scene,
                &cell,
                &minus_z,
                &want,
                &kept,
                &mut slopes,
                &mut counters,
                combine,
            );
            let want_d = slopes[0];
            kept_terms += want.len();
            let mut cols = isocells::IsoCols::default();
            cols.load(&scene, active);
            let mut runs = Vec::new();
            for avx in [false, crate::has_avx512()] {
                let (mut out, mut oc, mut k2) = (Vec::new(), Default::default(), Vec::new());
                let sum = isocells::enclose(avx, &cell, active, &cols, &mut out, &mut oc, &mut k2);
                let mut e = TaylorMethod::enclose(base, &cell).add(sum);
                if combine && e.straddles_zero() {
                    combine_cell(&scene, &cell, &out, &k2, &mut e);
                }
                assert_eq!(out, want, "case {t}");
                assert_eq!(k2, want_kept, "case {t}");
                let mut d = quadric_slope_minus_z(base, &cell)
                    .add(isocells::slope_minus_z(avx, &cell, &oc, &k2));
                if combine && d.straddles_zero() {
                    combine_slope(&scene, &cell, &out, &k2, &mut d);
                }
                let close = |a: Interval, b: Interval| {
                    let tol = 1e-12 * (1.0 + b.lo.abs().max(b.hi.abs()));
                    (a.lo - b.lo).abs() <= tol && (a.hi - b.hi).abs() <= tol
                };
                if n == 1 {
                    assert_eq!((e, d), (want_e, want_d), "case {t}: one term");
                } else {
                    assert!(
                        close(e, want_e) && close(d, want_d),
                        "case {t}: {e:?} {d:?}"
                    );
                }
                runs.push([e.lo, e.hi, d.lo, d.hi].map(f64::to_bits));
            }
            assert_eq!(runs[0], runs[1], "case {t}: AVX-512 and portable differ");
        }
        assert!(
            kept_terms > 1000,
            "the cells keep too few terms: {kept_terms}"
        );
    }

    /// The rays an orthographic tile builds where needed ([`LazyRays`]) are the rays
    /// [`tile_rays_grid`] stores, with the same template, grid and live count, on every tile of
    /// a frame whose bounds leave rays outside (misses in the corners and along the edges),
    /// tiles of odd sizes included.
    #[test]
    fn lazy_rays_are_the_stored_rays() {
        let scene = FlatScene::lower(&fbs_core::builtin::by_name("paper-16").unwrap()).unwrap();
        // Bounds narrower than the view: rays outside them in x and in y.
        let bounds = Aabb {
            min: [-0.5, -0.4, -2.0],
            max: [0.5, 0.4, 2.0],
        };
        for (w, h) in [(160, 120), (100, 37)] {
            let rays = RayGen::new(&Camera::default(), w, h, Some(bounds)).unwrap();
            let (tiles, gaps, _) = plan::<TaylorMethod>(&scene, &rays);
            let mut dead = 0;
            for r in tiles.iter().map(|t| t.rect).chain(gaps) {
                if r.cols() > TILE || r.rows() > TILE {
                    continue;
                }
                let mut pix = Vec::new();
                let (template, grid) = tile_rays_grid(&rays, &r, &mut pix);
                let (l, t2, g2) = LazyRays::new(&rays, &r).expect("an orthographic tile");
                assert_eq!(template, t2);
                let g = grid.unwrap();
                assert_eq!((g.xs, g.ys), (g2.xs, g2.ys));
                for (i, p) in pix.iter().enumerate() {
                    let (k, c) = (i / r.cols() as usize, i % r.cols() as usize);
                    assert_eq!(*p, l.ray(k, c), "{r:?} pixel {i}");
                    assert_eq!(p.is_live(), l.live(k, c), "{r:?} pixel {i}");
                    dead += !p.is_live() as usize;
                }
            }
            assert!(dead > 0, "no ray misses the bounds at {w}x{h}");
        }
    }

    /// A row of [`PixBits`] is its pixels' bits, rows across the 64-bit words included.
    #[test]
    fn pixel_bits_rows() {
        let mut g = SplitMix64(3);
        for _ in 0..200 {
            let mut b = PixBits::default();
            let mut naive = [false; (TILE * TILE) as usize];
            for (i, v) in naive.iter_mut().enumerate() {
                if g.next_u64().is_multiple_of(3) {
                    b.set(i);
                    *v = true;
                }
            }
            let i = g.next_u64() as usize % naive.len();
            b.clear(i);
            naive[i] = false;
            assert_eq!(b.count(), naive.iter().filter(|&&v| v).count());
            for len in 1..=TILE as usize {
                for start in 0..=naive.len() - len {
                    let want = (0..len).fold(0u32, |m, k| m | (naive[start + k] as u32) << k);
                    assert_eq!(b.row(start, len), want, "start {start} len {len}");
                }
            }
        }
    }

    /// The narrowed slope of a sphere-shaped perturbation holds the true derivative along -z
    /// at sampled points of random cells (and is often much narrower than the product form).
    #[test]
    fn isotropic_slope_bound_holds_the_derivative() {
        let mut g = SplitMix64(21);
        let dir = [
            Interval::point(0.0),
            Interval::point(0.0),
            Interval::point(-1.0),
        ];
        let mut narrower = 0;
        for case in 0..4000 {
            let r = g.range(0.01, 0.4);
            let c = [g.range(-0.8, 0.8), g.range(-0.8, 0.8), g.range(-0.8, 0.8)];
            // Spheres as the scenes build them, and scaled (k != 1).
            let q = Quadric::sphere(c, r).scaled(if case % 2 == 0 {
                1.0
            } else {
                g.range(0.1, 30.0)
            });
            let f = g.range(-1e6, 1e6);
            let hx = g.range(1e-4, 0.3);
            let cell = Cell {
                center: [
                    c[0] + g.range(-1.5, 1.5) * r,
                    c[1] + g.range(-1.5, 1.5) * r,
                    c[2] + g.range(-1.5, 1.5) * r,
                ],
                half: [hx, hx * g.range(0.2, 1.0), g.range(1e-4, 0.5)],
            };
            let e = quadric_taylor(&q, &cell);
            if e.hi <= 0.0 {
                continue;
            }
            let (l, h) = (e.lo.max(0.0), e.hi.max(0.0));
            let plain = Interval::new(l * l, h * h)
                .mul(quadric_slope(&q, &cell, &dir))
                .scale(3.0 * f);
            let s = q.isotropic().unwrap();
            let w = isotropic_line_max_z(&s, &cell);
            let d = narrow_isotropic(plain, &s, f, w, l, h);
            if d.width() < 0.5 * plain.width() {
                narrower += 1;
            }
            for _ in 0..200 {
                let p = [
                    cell.center[0] + g.range(-1.0, 1.0) * cell.half[0],
                    cell.center[1] + g.range(-1.0, 1.0) * cell.half[1],
                    cell.center[2] + g.range(-1.0, 1.0) * cell.half[2],
                ];
                let v = q.eval(p);
                // d/dt of f max(Q, 0)^3 along -z.
                let dt = if v > 0.0 {
                    3.0 * f * v * v * -q.grad(p)[2]
                } else {
                    0.0
                };
                let tol = 1e-9 * (d.lo.abs().max(d.hi.abs())) + 1e-300;
                assert!(
                    d.lo - tol <= dt && dt <= d.hi + tol,
                    "case {case}: {dt} outside {d:?} (product {plain:?})"
                );
            }
        }
        assert!(
            narrower > 100,
            "the shape bound narrowed only {narrower} cases"
        );
    }
}
