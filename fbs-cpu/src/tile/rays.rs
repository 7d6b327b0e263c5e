//! A phase-2 tile's rays: stored per pixel, or (orthographic tiles) built from their row and
//! column where a cell needs them, with the bit sets of the tile's pixels and the ray
//! coordinates its cells are built from.

use fbs_core::bound::Cell;
use fbs_core::{Aabb, Ray, RayGen, TileFrustum};
use glam::DVec3;

use crate::plan::{Rect, TILE};

/// A phase-2 tile's ray coordinates, so that a cell of the tile is built from its corners
/// without the camera's divisions: the orthographic rays' x per column and y per row (the
/// values of [`RayGen::tile_cell`]'s corners), or the perspective camera's image-plane
/// coordinates per column and row ([`PerspGrid`]).
#[derive(Clone, Copy)]
pub(super) enum Grid {
    Ortho {
        xs: [f64; TILE as usize],
        ys: [f64; TILE as usize],
        bounds: Aabb,
    },
    Persp(PerspGrid),
}

impl Grid {
    /// [`crate::plan::cell_of`] for the sub-rectangle `r` of the tile at (`c0`, `r0`): the box of its rays
    /// over `[t0, t1]` clipped to the bounds, from the corners directly.
    #[inline]
    pub(super) fn cell(&self, tile: &Rect, r: &Rect, t0: f64, t1: f64) -> Option<Cell> {
        let (xs, ys, b) = match self {
            Grid::Ortho { xs, ys, bounds } => (xs, ys, bounds),
            Grid::Persp(g) => return g.cell(tile, r, t0, t1),
        };
        let (cx, ry) = ((r.c0 - tile.c0) as usize, (r.r0 - tile.r0) as usize);
        let (cx1, ry1) = ((r.c1 - tile.c0) as usize, (r.r1 - tile.r0) as usize);
        let min = [
            xs[cx].max(b.min[0]),
            ys[ry1].max(b.min[1]),
            (1.0 - t1).max(b.min[2]),
        ];
        let max = [
            xs[cx1].min(b.max[0]),
            ys[ry].min(b.max[1]),
            (1.0 - t0).min(b.max[2]),
        ];
        if (0..3).all(|i| min[i] <= max[i]) {
            Some(Cell::from_corners(min.into(), max.into()))
        } else {
            None
        }
    }
}

/// A perspective tile's pixel centres on the image plane: `u` per column and `v` per row
/// ([`RayGen::tile_frustum`]'s values), for [`crate::plan::cell_of`]'s boxes of its
/// sub-rectangles, the same bits, without the camera's divisions and with
/// [`Frustum::cell`]'s box.
#[derive(Clone, Copy)]
pub(super) struct PerspGrid {
    us: [f64; TILE as usize],
    vs: [f64; TILE as usize],
    frame: fbs_core::PerspectiveFrame,
    bounds: Aabb,
}

impl PerspGrid {
    /// The grid of a perspective tile of at most [`TILE`] rows and columns; `None` otherwise.
    pub(super) fn grid(rays: &RayGen, r: &Rect) -> Option<Grid> {
        let frame = rays.perspective_frame()?;
        if r.cols() > TILE || r.rows() > TILE {
            return None;
        }
        let (w, h) = (rays.width() as f64, rays.height() as f64);
        let mut g = PerspGrid {
            us: [0.0; TILE as usize],
            vs: [0.0; TILE as usize],
            frame,
            bounds: rays.bounds(),
        };
        for (k, c) in (r.c0..=r.c1).enumerate() {
            g.us[k] = (-1.0 + (2.0 * c as f64 + 1.0) / w) * frame.tx;
        }
        for (k, row) in (r.r0..=r.r1).enumerate() {
            g.vs[k] = (1.0 - (2.0 * row as f64 + 1.0) / h) * frame.ty;
        }
        Some(Grid::Persp(g))
    }

    /// The rays of the sub-rectangle `r` of the tile at (`c0`, `r0`):
    /// [`RayGen::tile_frustum`] of `r`, from the columns' and rows' coordinates.
    #[inline]
    pub(super) fn frustum(&self, tile: &Rect, r: &Rect) -> Frustum {
        let f = &self.frame;
        let (u0, u1) = (
            self.us[(r.c0 - tile.c0) as usize],
            self.us[(r.c1 - tile.c0) as usize],
        );
        let (v0, v1) = (
            self.vs[(r.r1 - tile.r0) as usize],
            self.vs[(r.r0 - tile.r0) as usize],
        );
        let near = |a: f64, b: f64| {
            if a <= 0.0 && b >= 0.0 {
                0.0
            } else {
                a.abs().min(b.abs())
            }
        };
        let far = |a: f64, b: f64| a.abs().max(b.abs());
        let dmin = (1.0 + near(u0, u1).powi(2) + near(v0, v1).powi(2)).sqrt();
        let dmax = (1.0 + far(u0, u1).powi(2) + far(v0, v1).powi(2)).sqrt();
        let (fwd, right, up) = (f.fwd.to_array(), f.right.to_array(), f.up.to_array());
        let corner = |u: f64, v: f64| -> [f64; 3] {
            std::array::from_fn(|i| fwd[i] + u * right[i] + v * up[i])
        };
        let corners = [
            corner(u0, v0),
            corner(u1, v0),
            corner(u0, v1),
            corner(u1, v1),
        ];
        Frustum::persp(f.eye.to_array(), &corners, dmin, dmax)
    }

    /// [`crate::plan::cell_of`] for the sub-rectangle `r` of the tile.
    #[inline]
    pub(super) fn cell(&self, tile: &Rect, r: &Rect, t0: f64, t1: f64) -> Option<Cell> {
        self.frustum(tile, r).clipped_cell(t0, t1, &self.bounds)
    }
}

/// [`crate::plan::clipped`] of `c`, the same bits: the box's corners, their intersection with the bounds
/// and its test on arrays, inlined into the cell loops (the bounds' `Aabb::intersect` is a
/// call indexing glam vectors axis by axis).
#[inline(always)]
fn clip_box(c: Cell, b: &Aabb) -> Option<Cell> {
    let (cc, ch) = (c.center.to_array(), c.half.to_array());
    let (lo, hi) = (b.min.to_array(), b.max.to_array());
    let mut min = [0.0; 3];
    let mut max = [0.0; 3];
    for i in 0..3 {
        // `Cell::min` and `Cell::max`, then `Aabb::intersect`.
        min[i] = (cc[i] - ch[i]).max(lo[i]);
        max[i] = (cc[i] + ch[i]).min(hi[i]);
    }
    // Every axis tested (no early exit: one branch).
    let inside = (min[0] <= max[0]) & (min[1] <= max[1]) & (min[2] <= max[2]);
    if !inside {
        return None;
    }
    Some(Cell::from_corners(min.into(), max.into()))
}

/// The rays through a rectangle of pixel centres, for the boxes holding their points over
/// depth ranges: [`TileFrustum::cell`]'s boxes, the same bits, under the perspective camera
/// from the corner directions' least and largest component per axis. For `s >= 0`,
/// `eye + s·d` (each operation rounded) does not decrease as `d` grows, so its least value
/// over the four corners is the one at their least component (and the largest at the
/// largest): six products and sums per box instead of twenty-four and their comparisons.
#[derive(Clone, Copy)]
pub(super) enum Frustum {
    Persp {
        eye: [f64; 3],
        /// Per axis the least and the largest component of the corners' directions.
        lo: [f64; 3],
        hi: [f64; 3],
        dmin: f64,
        dmax: f64,
    },
    Other(TileFrustum),
}

impl Frustum {
    pub(super) fn new(f: TileFrustum) -> Self {
        match f {
            TileFrustum::Persp {
                eye,
                corners,
                dmin,
                dmax,
            } => Frustum::persp(eye, &corners, dmin, dmax),
            f => Frustum::Other(f),
        }
    }

    /// [`TileFrustum::Persp`] of these fields.
    #[inline]
    fn persp(eye: [f64; 3], corners: &[[f64; 3]; 4], dmin: f64, dmax: f64) -> Self {
        let (mut lo, mut hi) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
        for d in corners {
            for i in 0..3 {
                lo[i] = lo[i].min(d[i]);
                hi[i] = hi[i].max(d[i]);
            }
        }
        Frustum::Persp {
            eye,
            lo,
            hi,
            dmin,
            dmax,
        }
    }

    /// [`TileFrustum::cell`] over `[t0, t1]` (`0 <= t0 <= t1`).
    #[inline]
    pub(super) fn cell(&self, t0: f64, t1: f64) -> Cell {
        match self {
            Frustum::Persp {
                eye,
                lo,
                hi,
                dmin,
                dmax,
            } => {
                let (s0, s1) = (t0 / dmax, t1 / dmin);
                let min = std::array::from_fn(|i| (eye[i] + s0 * lo[i]).min(eye[i] + s1 * lo[i]));
                let max = std::array::from_fn(|i| (eye[i] + s0 * hi[i]).max(eye[i] + s1 * hi[i]));
                Cell::from_corners(min.into(), max.into())
            }
            Frustum::Other(f) => f.cell(t0, t1),
        }
    }

    /// [`crate::plan::clipped`] of [`Self::cell`] (`0 <= t0 <= t1`): the same bits.
    #[inline]
    pub(super) fn clipped_cell(&self, t0: f64, t1: f64, b: &Aabb) -> Option<Cell> {
        clip_box(self.cell(t0, t1), b)
    }
}

/// The orthographic rays of a tile at most [`TILE`] columns wide, as `tile_rays_into` builds
/// them and `plain_tile` reads them: the common ray (its clip against the bounds' depth slab,
/// done once; its origin the first pixel's) and, per column, the x of the origins and whether
/// it lies in the bounds' x range. `None` for a wider rectangle or a perspective camera.
#[derive(Clone, Copy)]
pub(super) struct OrthoTile {
    pub(super) template: Ray,
    pub(super) cols: usize,
    pub(super) xs: [f64; TILE as usize],
    pub(super) x_in: [bool; TILE as usize],
}

impl OrthoTile {
    pub(super) fn new(rays: &RayGen, r: &Rect) -> Option<Self> {
        let cols = r.cols() as usize;
        if !rays.is_orthographic() || cols > TILE as usize {
            return None;
        }
        let b = rays.bounds();
        let (o, d) = rays.ray_at(r.c0 as f64 + 0.5, r.r0 as f64 + 0.5);
        let slab = Aabb {
            min: DVec3::new(f64::NEG_INFINITY, f64::NEG_INFINITY, b.min[2]),
            max: DVec3::new(f64::INFINITY, f64::INFINITY, b.max[2]),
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
    pub(super) fn ray(&self, k: usize, y: f64, z: f64, y_in: bool) -> Ray {
        let mut ray = self.template;
        ray.origin = DVec3::new(self.xs[k], y, z);
        if !(y_in && self.x_in[k]) {
            ray.tmax = -1.0;
        }
        ray
    }

    /// The origins' y and z of a row, and whether y lies in the bounds' y range.
    pub(super) fn row(rays: &RayGen, r: &Rect, row: u32) -> (f64, f64, bool) {
        let b = rays.bounds();
        let (o, _) = rays.ray_at(r.c0 as f64 + 0.5, row as f64 + 0.5);
        (o[1], o[2], !(o[1] < b.min[1] || o[1] > b.max[1]))
    }
}

/// A set of a tile's pixels (at most [`TILE`]² of them, row-major), as bits.
#[derive(Clone, Copy, Default)]
pub(super) struct PixBits([u64; (TILE * TILE / 64) as usize]);

impl PixBits {
    #[inline]
    pub(super) fn get(&self, i: usize) -> bool {
        self.0[i >> 6] >> (i & 63) & 1 == 1
    }
    #[inline]
    pub(super) fn set(&mut self, i: usize) {
        self.0[i >> 6] |= 1 << (i & 63);
    }
    #[inline]
    pub(super) fn clear(&mut self, i: usize) {
        self.0[i >> 6] &= !(1 << (i & 63));
    }
    pub(super) fn count(&self) -> usize {
        self.0.iter().map(|w| w.count_ones() as usize).sum()
    }
    /// Pixels `start..start + len` (`len` at most 32) as the low bits.
    #[inline]
    pub(super) fn row(&self, start: usize, len: usize) -> u32 {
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
/// of 88 bytes written per tile and read back: a few operations per ray traded for the memory
/// traffic of the stored records.
#[derive(Clone, Copy)]
pub(super) struct LazyRays {
    pub(super) t: OrthoTile,
    pub(super) ys: [f64; TILE as usize],
    pub(super) zs: [f64; TILE as usize],
    pub(super) y_in: [bool; TILE as usize],
}

impl LazyRays {
    /// For an orthographic tile of at most [`TILE`] rows and columns, with the template of
    /// [`tile_rays_grid`] and the cells' grid.
    pub(super) fn new(rays: &RayGen, r: &Rect) -> Option<(Self, Option<Ray>, Grid)> {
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
        let grid = Grid::Ortho {
            xs: t.xs,
            ys: l.ys,
            bounds: rays.bounds(),
        };
        Some((l, is_minus_z(t.template.dir).then_some(t.template), grid))
    }

    /// The ray of the pixel at row `k` and column `c` of the tile (from its first).
    #[inline]
    pub(super) fn ray(&self, k: usize, c: usize) -> Ray {
        self.t.ray(c, self.ys[k], self.zs[k], self.y_in[k])
    }

    /// [`Ray::is_live`] of [`Self::ray`], without building the ray.
    #[inline]
    pub(super) fn live(&self, k: usize, c: usize) -> bool {
        let u = &self.t.template;
        u.tmin
            <= if self.y_in[k] && self.t.x_in[c] {
                u.tmax
            } else {
                -1.0
            }
    }
}

/// Whether every ray is the orthographic direction -z (the packets' assumption).
pub(super) fn is_minus_z(d: DVec3) -> bool {
    d == DVec3::NEG_Z
}

/// The primary rays of a tile's pixels, row-major, into a reused buffer. Orthographic rays are parallel: their clip against the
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
pub(super) fn tile_rays_grid(
    rays: &RayGen,
    r: &Rect,
    pix: &mut Vec<Ray>,
) -> (Option<Ray>, Option<Grid>) {
    pix.clear();
    if let Some(t) = OrthoTile::new(rays, r) {
        let mut ys = [0.0; TILE as usize];
        for row in r.r0..=r.r1 {
            let (y, z, y_in) = OrthoTile::row(rays, r, row);
            if r.rows() <= TILE {
                ys[(row - r.r0) as usize] = y;
            }
            for k in 0..t.cols {
                pix.push(t.ray(k, y, z, y_in));
            }
        }
        let grid = (r.rows() <= TILE).then_some(Grid::Ortho {
            xs: t.xs,
            ys,
            bounds: rays.bounds(),
        });
        return (is_minus_z(t.template.dir).then_some(t.template), grid);
    }
    // A perspective camera, or not a phase-1 tile: the general path.
    for row in r.r0..=r.r1 {
        for col in r.c0..=r.c1 {
            pix.push(rays.ray(row, col));
        }
    }
    (None, PerspGrid::grid(rays, r))
}

/// A tile's rays: stored per pixel, or built where needed ([`LazyRays`]), with the pixels
/// whose ray passes through the bounds and the orthographic tile's ray coordinates.
pub(super) struct TileRays<'a> {
    /// The tile's pixels.
    pub(super) rect: Rect,
    /// The tile's rays, row-major (empty with `lazy`), borrowed from the thread's scratch
    /// buffer (so that the packets can read them while the tile's state changes).
    pub(super) stored: &'a [Ray],
    /// An orthographic tile's rays by row and column, instead of `stored`.
    pub(super) lazy: Option<LazyRays>,
    /// The pixels whose ray passes through the bounds.
    pub(super) live: PixBits,
    /// The orthographic tile's ray coordinates, for its cells.
    pub(super) grid: Option<Grid>,
}

impl TileRays<'_> {
    /// Pixel index in the tile of frame pixel (`row`, `col`).
    #[inline]
    pub(super) fn index(&self, row: u32, col: u32) -> usize {
        ((row - self.rect.r0) * self.rect.cols() + (col - self.rect.c0)) as usize
    }

    /// The ray of pixel `i` of the tile, at `row` and `col` of the frame.
    #[inline]
    pub(super) fn ray_at(&self, i: usize, row: u32, col: u32) -> Ray {
        match &self.lazy {
            Some(l) => l.ray((row - self.rect.r0) as usize, (col - self.rect.c0) as usize),
            None => self.stored[i],
        }
    }

    /// The ray of pixel `i` of the tile.
    #[inline]
    pub(super) fn ray(&self, i: usize) -> Ray {
        match &self.lazy {
            Some(l) => {
                let w = self.rect.cols() as usize;
                l.ray(i / w, i % w)
            }
            None => self.stored[i],
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plan::plan;
    use fbs_core::bound::TaylorMethod;
    use fbs_core::builtin::SplitMix64;
    use fbs_core::{Camera, FlatScene};

    /// [`clip_box`] is [`crate::plan::clipped`] bit for bit: boxes inside, across and outside
    /// the bounds on each axis, touching a face, and of zero width.
    #[test]
    fn clip_box_is_clipped() {
        let bits = |c: &Option<Cell>| {
            c.map(|c| {
                let v = [c.center.to_array(), c.half.to_array()].concat();
                v.into_iter().map(f64::to_bits).collect::<Vec<_>>()
            })
        };
        let b = Aabb {
            min: DVec3::new(-1.0, -0.7, -0.9),
            max: DVec3::new(0.8, 1.0, 1.0),
        };
        let mut g = SplitMix64(11);
        let mut u = |lo: f64, hi: f64| lo + (hi - lo) * (g.next_u64() % 100_001) as f64 / 1e5;
        let (mut some, mut none) = (0, 0);
        for k in 0..4000 {
            let mut lo = [0.0; 3];
            let mut hi = [0.0; 3];
            for i in 0..3 {
                lo[i] = u(-1.6, 1.4);
                hi[i] = match k % 4 {
                    0 => lo[i],
                    1 => b.max[i],
                    _ => lo[i] + u(0.0, 1.5),
                };
            }
            let c = Cell::from_corners(lo.into(), hi.into());
            let (want, got) = (crate::plan::clipped(c, &b), clip_box(c, &b));
            assert_eq!(bits(&got), bits(&want), "{c:?}");
            match want {
                Some(_) => some += 1,
                None => none += 1,
            }
        }
        assert!(some > 500 && none > 500, "{some} kept, {none} outside");
    }

    /// The rays an orthographic tile builds where needed ([`LazyRays`]) are the rays
    /// [`tile_rays_grid`] stores, with the same template, grid and live count, on every tile of
    /// a frame whose bounds leave rays outside (misses in the corners and along the edges),
    /// tiles of odd sizes included.
    #[test]
    pub(super) fn lazy_rays_are_the_stored_rays() {
        let scene = FlatScene::lower(&fbs_core::builtin::by_name("paper-16").unwrap()).unwrap();
        // Bounds narrower than the view: rays outside them in x and in y.
        let bounds = Aabb {
            min: DVec3::new(-0.5, -0.4, -2.0),
            max: DVec3::new(0.5, 0.4, 2.0),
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
                let (Some(Grid::Ortho { xs, ys, .. }), Grid::Ortho { xs: x2, ys: y2, .. }) =
                    (grid, g2)
                else {
                    panic!("orthographic grids");
                };
                assert_eq!((xs, ys), (x2, y2));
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

    /// A perspective tile's grid gives [`crate::plan::cell_of`]'s boxes bit for bit (or none
    /// where that is none) for sub-rectangles of every size of every tile, over depth ranges
    /// from the eye on, under cameras in front, obliquely above, inside the bounds and along
    /// an axis.
    #[test]
    fn perspective_grid_cells_are_the_plan_cells() {
        use crate::plan::cell_of;
        let bits = |c: &Option<Cell>| {
            c.map(|c| [c.center.to_array(), c.half.to_array()].concat())
                .map(|v| v.into_iter().map(f64::to_bits).collect::<Vec<_>>())
        };
        let mut g = SplitMix64(11);
        let mut some = 0;
        for (eye, fov) in [
            (DVec3::new(0.0, 0.0, 3.0), 38.0),
            (DVec3::new(1.2, 1.9, 1.4), 75.0),
            (DVec3::new(0.1, 0.2, 0.5), 100.0),
            (DVec3::new(3.0, 0.0, 0.0), 30.0),
        ] {
            let camera = Camera::perspective(eye, DVec3::ZERO, DVec3::Y, fov);
            let rays = RayGen::new(&camera, 100, 70, None).unwrap();
            for (c0, r0) in [(0, 0), (48, 32), (84, 54), (96, 64)] {
                let tile = Rect {
                    c0,
                    c1: (c0 + TILE - 1).min(99),
                    r0,
                    r1: (r0 + TILE - 1).min(69),
                };
                let grid = PerspGrid::grid(&rays, &tile).expect("a perspective tile");
                for _ in 0..300 {
                    let mut pick = |n: u32| (g.next_u64() % n as u64) as u32;
                    let a = tile.c0 + pick(tile.cols());
                    let b = tile.r0 + pick(tile.rows());
                    let r = Rect {
                        c0: a,
                        c1: a + pick(tile.c1 - a + 1),
                        r0: b,
                        r1: b + pick(tile.r1 - b + 1),
                    };
                    let t0 = 6.0 * (g.next_u64() % 1000) as f64 / 999.0;
                    let t1 = t0 + 3.0 * (g.next_u64() % 1000) as f64 / 999.0;
                    let want = cell_of(&rays, &r, t0, t1);
                    some += want.is_some() as usize;
                    assert_eq!(
                        bits(&grid.cell(&tile, &r, t0, t1)),
                        bits(&want),
                        "{eye} {r:?} [{t0}, {t1}]"
                    );
                }
            }
        }
        assert!(some > 1000, "{some} boxes in the bounds");
    }

    /// A row of [`PixBits`] is its pixels' bits, rows across the 64-bit words included.
    #[test]
    pub(super) fn pixel_bits_rows() {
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
}
