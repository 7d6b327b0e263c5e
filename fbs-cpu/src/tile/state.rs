//! The state of resolving one tile, by concern: its rays ([`TileRays`]), the pixels still open
//! ([`Open`]), what its cells may take ([`Policy`]), where its resolved pixels go
//! ([`TileOut`]), and the per-thread buffers ([`Scratch`]); and the writes of its pixels.

use fbs_core::bound::{Counters, Interval, QuadricBound};
use fbs_core::{FlatScene, Op, Ray, RayGen};

use super::rays::{PixBits, TileRays};
use crate::enclose::width::ColWidth;
use crate::enclose::{ellipsoids, spheres};
use crate::features::Avx512;
use crate::frame::Output;
use crate::hit::Hit;
#[cfg(target_arch = "x86_64")]
use crate::packet;
use crate::plan::{Rect, TILE};
use crate::ray::{self, RayTerms};

/// A cell of at most this many pixels that fails the monotonicity test is solved by each ray's
/// 1D search ([`ray::search_segments`]) instead of being split further.
pub const SEARCH_PIXELS: u32 = 4;

/// [`SEARCH_PIXELS`] in the tiles whose rays' searches run in packets (one-object tiles, under
/// either camera, and the Taylor method; with packets on x86-64 with AVX2, and the same cells without,
/// so that the frames do not depend on the packets): there a search costs a fraction of the
/// two more levels of cells (value and slope enclosures) it replaces. It trades the searches'
/// segments against those levels of cells; the instruction counts of `paper-1024`,
/// `paper-16384` and `bumps-256` at 1024² pick it.
pub const SEARCH_PIXELS_PACKETS: u32 = 16;

/// In the tiles of [`SEARCH_PIXELS_PACKETS`], a failing cell of up to twice as many pixels
/// goes to the searches too when its rays carry at most this many perturbations: a cell costs
/// a fixed part (its box, the pending rays, the enclosures' and slopes' set-up) besides its
/// terms, and with few terms the searches' segments are cheaper than two more levels of cells.
/// More segments and terms are counted and less time is spent; the frame times of
/// `paper-1024`, `paper-16384` and `bumps-256` at 1024² pick it.
pub const SEARCH_FEW_TERMS: usize = 4;

/// Per-thread scratch space, reused across tiles.
pub struct Scratch {
    pub(super) levels: Vec<Vec<u32>>,
    /// The lists of `levels` as columns, in the tiles of [`Columns::Spheres`].
    pub(super) spheres: Vec<spheres::SphereCols>,
    /// The same in the tiles of [`Columns::Ellipsoids`].
    pub(super) ellipsoids: Vec<ellipsoids::EllCols>,
    pub(super) objs: Vec<Interval>,
    pub(super) slopes: Vec<Interval>,
    pub(super) pairs: Vec<(Interval, Interval)>,
    pub(super) stack: Vec<Interval>,
    /// The stack of [`crate::enclose::prune::single_operand`].
    pub(super) forms: Vec<(Interval, crate::enclose::prune::Form)>,
    pub(crate) terms: RayTerms,
    /// The one-object terms of a ray.
    pub(super) one: ray::OneObject,
    pub(super) search: ray::SearchScratch,
    pub(crate) pix: Vec<Ray>,
    /// Enclosures of the child list's perturbations in the last enclosed cell.
    pub(super) kept: Vec<(Interval, f64)>,
    /// The packets' 1D searches.
    #[cfg(target_arch = "x86_64")]
    pub(super) packet_search: [packet::PacketSearch; 2],
    /// The perspective cells' perturbations at the eye.
    #[cfg(target_arch = "x86_64")]
    pub(super) at_eye: super::persp::EyeTerms,
}

impl Scratch {
    /// Scratch for a scene.
    pub fn new(scene: &FlatScene) -> Self {
        Scratch {
            levels: Vec::new(),
            spheres: Vec::new(),
            ellipsoids: Vec::new(),
            objs: Vec::with_capacity(scene.objects.len()),
            slopes: Vec::with_capacity(scene.objects.len()),
            pairs: Vec::with_capacity(scene.stack_depth),
            stack: Vec::with_capacity(scene.stack_depth),
            forms: Vec::with_capacity(scene.stack_depth),
            terms: RayTerms::new(scene),
            one: ray::OneObject::new(),
            search: ray::SearchScratch::default(),
            pix: Vec::with_capacity((TILE * TILE) as usize),
            kept: Vec::new(),
            #[cfg(target_arch = "x86_64")]
            packet_search: Default::default(),
            #[cfg(target_arch = "x86_64")]
            at_eye: Default::default(),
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

/// The live pixels of a tile not resolved yet.
#[derive(Clone, Copy)]
pub(super) struct Open {
    /// Their bits.
    pub(super) bits: PixBits,
    /// How many.
    pub(super) count: usize,
}

/// What the cells of a tile may take, decided once per tile, and again for the cells inside
/// one where the program reduces to one object ([`crate::enclose::prune`]).
#[derive(Clone, Copy)]
pub(super) struct Policy {
    /// The object of a one-object program (the scene's, or the one the program reduces to in
    /// these cells): with no active perturbation F is then that base quadric, an exact
    /// quadratic along each ray.
    pub(super) single: Option<u32>,
    /// `[Op::Push(single)]` when `single` is some: the program of these cells.
    pub(super) one: [Op; 1],
    /// Whether the scene's program has several operands, at most
    /// [`ray::csg::CLOSED_OPERANDS`] ([`ray::csg::Operands::of`]), and `single` is none: a
    /// cell of them without an active perturbation is solved in closed form
    /// (`TileRender::solve_csg`).
    pub(super) csg: bool,
    /// The orthographic tile's common ray data and the packets the CPU runs, whatever the
    /// program (`uniform` where it is one object).
    #[cfg(target_arch = "x86_64")]
    pub(super) packet_rays: Option<(Ray, packet::Simd)>,
    /// The packets the CPU runs, for the rays of any direction (`TileRender::packets_persp`).
    #[cfg(target_arch = "x86_64")]
    pub(super) simd: Option<packet::Simd>,
    /// Whether the tile's rays are those of the packets' cells (the orthographic tile's common
    /// ray, or the perspective camera's rays; the Taylor method), with or without packets: the one-object cells then search
    /// with [`SEARCH_PIXELS_PACKETS`].
    pub(super) packet_cells: bool,
    /// The orthographic tile's common ray data (entry parameter and face), when the rays are
    /// parallel and share them, and the packets the CPU runs: the cells of a one-object
    /// program then go through packets.
    #[cfg(target_arch = "x86_64")]
    pub(super) uniform: Option<(Ray, packet::Simd)>,
    /// The largest squared half-diagonal of the cells that enclose their terms as one
    /// first-order Taylor form ([`crate::enclose::combine_below`]).
    pub(super) combine_below: f64,
    /// [`SEARCH_PIXELS`] or [`SEARCH_PIXELS_PACKETS`].
    pub(super) search_pixels: u32,
    /// The AVX-512 paths, where the CPU has them ([`crate::enclose::slope_objects_kept`]).
    pub(super) avx512: Option<Avx512>,
    /// The vector width of the columns ([`spheres::enclose`], [`ellipsoids::enclose`]): the
    /// widest the CPU runs within the packet width.
    pub(super) width: ColWidth,
    /// Whether the cells enclose their terms from columns, and which.
    pub(super) columns: Columns,
}

/// Whether a tile's cells enclose their terms from columns: in a one-object scene with the
/// Taylor method, where every active perturbation is sphere-shaped ([`spheres`]) or every one
/// an ellipsoid that is not ([`ellipsoids`]).
#[derive(Clone, Copy, PartialEq, Eq)]
pub(super) enum Columns {
    /// Term by term ([`crate::enclose::enclose_objects_keep`]).
    No,
    /// [`spheres::SphereCols`].
    Spheres,
    /// [`ellipsoids::EllCols`].
    Ellipsoids,
}

impl Policy {
    /// The set-operation program of the cells of this policy: `scene`'s, or the one object it
    /// reduces to there.
    #[inline]
    pub(super) fn program<'p>(&'p self, scene: &'p FlatScene) -> &'p [Op] {
        match self.single {
            Some(_) => &self.one,
            None => &scene.program,
        }
    }

    /// The policy of the cells where the program reduces to object `o` alone.
    pub(super) fn reduced_to(&self, o: u32) -> Policy {
        Policy {
            single: Some(o),
            one: [Op::Push(o)],
            csg: false,
            #[cfg(target_arch = "x86_64")]
            uniform: self.packet_rays,
            search_pixels: if self.packet_cells {
                SEARCH_PIXELS_PACKETS
            } else {
                SEARCH_PIXELS
            },
            ..*self
        }
    }

    /// Whether the searches of this tile start at the two halves of a ray's segment instead
    /// of the whole (in the tiles whose searches run in packets, with or without them, so the
    /// frames do not depend on the packets): a search starts in a cell whose own enclosures
    /// could not decide, and there the whole segment's enclosure leaves most rays undecided
    /// too, so it is mostly work done twice; the rays it would have decided are decided by the
    /// halves instead.
    pub(super) fn split_root(&self) -> bool {
        self.search_pixels == SEARCH_PIXELS_PACKETS
    }
}

/// Where a tile's resolved pixels go: the frame's [`Output`], and (with packets) the queue
/// their colours wait in.
pub(super) struct TileOut<'a, 'b> {
    pub(super) sink: &'a Output<'b>,
    /// Hits waiting for their colour.
    #[cfg(target_arch = "x86_64")]
    pub(super) queue: Option<packet::ShadeQueue>,
    /// Pixels that hit a surface.
    pub(super) hits: u64,
}

/// The state of resolving one tile (see the module notes).
pub(super) struct TileRender<'a, 'b, B> {
    /// The scene of the current cells: the frame's, or [`Self::negated`] where the program
    /// reduces to the negation of one object.
    pub(super) scene: &'a FlatScene,
    /// The frame's scene with every free form negated, where its program has a difference.
    pub(super) negated: Option<&'a FlatScene>,
    pub(super) rays: &'a RayGen,
    pub(super) eps: f64,
    pub(super) tile: TileRays<'a>,
    pub(super) open: Open,
    pub(super) policy: Policy,
    pub(super) out: TileOut<'a, 'b>,
    pub(super) scratch: &'a mut Scratch,
    pub(super) counters: Counters,
    pub(super) _b: std::marker::PhantomData<B>,
}

impl<B: QuadricBound> TileRender<'_, '_, B> {
    /// The cells where the program of a scene of several objects reduces to object `o`
    /// (`self.policy` already reduced to it, `self.scene` the scene it is solved in): where
    /// the tile's cells enclose their terms one by one, the rays are the orthographic ones
    /// and every perturbation of the child list at `level` is sphere-shaped, they enclose
    /// them from columns from here on ([`Columns::Spheres`], the list loaded as level
    /// `level`'s), as a one-object scene's cells do: the same ranges term by term, summed by
    /// position ([`spheres::enclose`]).
    pub(super) fn reduced_columns(&mut self, level: usize) {
        if self.policy.columns != Columns::No || !B::EXACT_ISOTROPIC || !self.rays.is_orthographic()
        {
            return;
        }
        let (scene, sc) = (self.scene, &mut *self.scratch);
        let child = &sc.levels[level];
        if !child.iter().all(|&i| scene.perts[i as usize].iso.is_some()) {
            return;
        }
        while sc.spheres.len() <= level {
            sc.spheres.push(Default::default());
        }
        sc.spheres[level].load(scene, child);
        self.policy.columns = Columns::Spheres;
        #[cfg(test)]
        tests::REDUCED_COLUMNS.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    }

    /// Record a hit of pixel `i` of the tile: shade it and write it into the frame.
    #[inline]
    pub(super) fn resolve(&mut self, i: usize, h: &Hit) {
        let w = self.tile.rect.cols() as usize;
        let (row, col) = (
            self.tile.rect.r0 + (i / w) as u32,
            self.tile.rect.c0 + (i % w) as u32,
        );
        self.resolve_at(i, row, col, h);
    }

    /// [`Self::resolve`] where the caller knows the pixel's row and column.
    #[inline]
    pub(super) fn resolve_at(&mut self, i: usize, row: u32, col: u32, h: &Hit) {
        let sink = self.out.sink;
        #[cfg(target_arch = "x86_64")]
        if let Some(q) = &mut self.out.queue {
            let dir = if q.per_ray() {
                self.tile.ray_at(i, row, col).dir.to_array()
            } else {
                [0.0, 0.0, -1.0]
            };
            queue_hit(
                sink,
                q,
                sink.index(row, col),
                h.t,
                h.normal.to_array(),
                h.albedo.to_array(),
                dir,
            );
        } else {
            sink.hit(row, col, self.tile.ray_at(i, row, col).dir, h);
        }
        #[cfg(not(target_arch = "x86_64"))]
        sink.hit(row, col, self.tile.ray_at(i, row, col).dir, h);
        self.open.bits.clear(i);
        self.open.count -= 1;
        self.out.hits += 1;
    }

    /// Write the tile's unresolved pixels as misses.
    pub(super) fn write_misses(&self) {
        let r = self.tile.rect;
        let w = r.cols() as usize;
        let all = (1u32 << w) - 1;
        for row in r.r0..=r.r1 {
            let start = self.tile.index(row, r.c0);
            // Not live, or live and unresolved; written run by run.
            let mut bits = (!self.tile.live.row(start, w) | self.open.bits.row(start, w)) & all;
            while bits != 0 {
                let c = bits.trailing_zeros();
                let run = (bits >> c).trailing_ones();
                let sink = self.out.sink;
                sink.out.misses(sink.index(row, r.c0 + c), run as usize);
                bits &= !(((1u64 << run) - 1) << c) as u32;
            }
        }
    }

    /// Pixel `i`'s ray and its segment within `[t0, t1]`, when it is unresolved, live and the
    /// segment is not empty.
    #[inline]
    pub(super) fn open_segment(&self, i: usize, t0: f64, t1: f64) -> Option<(Ray, f64, f64)> {
        let p = self.tile.ray(i);
        let (s0, s1) = (t0.max(p.tmin), t1.min(p.tmax));
        (self.open.bits.get(i) && s0 <= s1).then_some((p, s0, s1))
    }

    /// Whether some ray of `r` is unresolved and overlaps `[t0, t1]`.
    pub(super) fn pending(&self, r: &Rect, t0: f64, t1: f64) -> bool {
        if let Some(l) = &self.tile.lazy {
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
                let p = self.tile.ray_at(self.tile.index(row, col), row, col);
                if p.tmin <= t1 && p.tmax >= t0 {
                    return true;
                }
            }
        }
        false
    }

    /// The open pixels of `r` in frame row `row`: bit `c` for column `r.c0 + c`.
    #[inline]
    pub(super) fn open_row(&self, r: &Rect, row: u32) -> u32 {
        self.open
            .bits
            .row(self.tile.index(row, r.c0), r.cols() as usize)
    }

    /// The open pixels of `r` in frame row `row` ([`Self::open_row`]), in column order.
    #[inline(always)]
    pub(super) fn open_pixels(&self, r: &Rect, row: u32) -> OpenPixels {
        OpenPixels {
            bits: self.open_row(r, row),
            c0: r.c0,
            tile_c0: self.tile.rect.c0,
            base: (row - self.tile.rect.r0) * self.tile.rect.cols(),
            frame_row: self.out.sink.index(row, 0),
        }
    }
}

/// The open pixels of a row of a cell ([`TileRender::open_pixels`]): per pixel its index in
/// the tile, its index in the frame and its column.
pub(super) struct OpenPixels {
    /// The open pixels left: bit `c` for column `c0 + c`.
    bits: u32,
    c0: u32,
    /// The tile's first column.
    tile_c0: u32,
    /// The tile index of the row's first pixel.
    base: u32,
    /// The frame index of the row's column 0.
    frame_row: usize,
}

impl Iterator for OpenPixels {
    type Item = (u32, usize, u32);

    #[inline(always)]
    fn next(&mut self) -> Option<Self::Item> {
        if self.bits == 0 {
            return None;
        }
        let col = self.c0 + self.bits.trailing_zeros();
        self.bits &= self.bits - 1;
        let i = self.base + (col - self.tile_c0);
        Some((i, self.frame_row + col as usize, col))
    }
}

#[cfg(target_arch = "x86_64")]
/// Write lane k of a resolved packet, a hit on a ray of direction `dir`, into the frame (its
/// colour through `queue`).
#[inline]
pub(super) fn write_lane(
    sink: &Output,
    queue: &mut packet::ShadeQueue,
    albedo: [f64; 3],
    dir: [f64; 3],
    p: &packet::Packet,
    res: &packet::Resolved,
    k: usize,
) {
    let n = [res.n[0][k], res.n[1][k], res.n[2][k]];
    queue_hit(sink, queue, p.fi[k], res.t[k], n, albedo, dir);
}

#[cfg(target_arch = "x86_64")]
/// Write the depth and unit normal of a hit at frame pixel `fi` on a ray of direction `dir`;
/// its colour comes from `queue`.
#[inline]
fn queue_hit(
    sink: &Output,
    queue: &mut packet::ShadeQueue,
    fi: usize,
    t: f64,
    n: [f64; 3],
    albedo: [f64; 3],
    dir: [f64; 3],
) {
    sink.out
        .shape(fi, t as f32, [n[0] as f32, n[1] as f32, n[2] as f32]);
    queue.push(fi, n, albedo, dir, &sink.shader, &sink.out);
}

#[cfg(test)]
mod tests {
    use std::sync::atomic::{AtomicU64, Ordering};

    use fbs_core::glam::DVec3;
    use fbs_core::View;
    use fbs_core::{Csg, FlatScene, FreeForm, Object, Perturbation, Quadric, Scene};

    /// The cells where a program of several objects reduced to one and went on enclosing
    /// from columns ([`super::TileRender::reduced_columns`]).
    pub(super) static REDUCED_COLUMNS: AtomicU64 = AtomicU64::new(0);

    /// A ball of radius `r` about `c` with sphere-shaped bumps and dents on its front.
    fn bumpy(c: DVec3, r: f64, color: [f64; 3], bumps: &[(f64, f64, f64)]) -> Object {
        let mut form = FreeForm::new(Quadric::sphere(c, r));
        for &(x, y, h) in bumps {
            let z = (r * r - x * x - y * y).max(0.0).sqrt();
            let radius = 0.15;
            form.perturbations.push(Perturbation {
                quadric: Quadric::sphere(c + DVec3::new(x, y, z), radius),
                form_factor: h * 2.0 * r / radius.powi(6),
            });
        }
        let mut o = Object::new(form);
        o.color = DVec3::from(color);
        o
    }

    /// Two bumpy balls of different sizes, united (the cells of each reduce to it) and the
    /// second subtracted from the first (the cells of the subtrahend reduce to its negation):
    /// the reduced cells enclose their sphere-shaped terms from columns, each with its own
    /// object's base and its own scene's form factors, and the frames match the exact
    /// reference within the conformance suite's tolerances, the same bits at every packet
    /// width.
    #[test]
    fn reduced_cells_enclose_from_columns() {
        let a = bumpy(
            DVec3::new(-0.35, 0.0, 0.0),
            0.55,
            [0.8, 0.5, 0.3],
            &[(0.1, 0.15, 0.04), (-0.2, -0.1, -0.03), (0.25, -0.25, 0.03)],
        );
        let b = bumpy(
            DVec3::new(0.45, 0.1, 0.2),
            0.4,
            [0.3, 0.5, 0.8],
            &[(-0.1, 0.1, 0.03), (0.15, -0.05, -0.025)],
        );
        let leaf = |i| Box::new(Csg::Object(i));
        for op in [Csg::Union as fn(_, _) -> Csg, Csg::Difference] {
            let mut scene = Scene::new("two-balls", vec![a.clone(), b.clone()]);
            scene.combine = Some(op(leaf(0), leaf(1)));
            let flat = FlatScene::lower(&scene).unwrap();
            super::super::testing::same_at_every_width(
                &flat,
                &View::new(128, 96),
                1500,
                || REDUCED_COLUMNS.load(Ordering::Relaxed),
                10,
                "reduced cells from columns",
                &format!("{:?}", scene.combine.as_ref().unwrap()),
            );
        }
    }
}
