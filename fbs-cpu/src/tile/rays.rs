//! A phase-2 tile's rays: stored per pixel, or (orthographic tiles) built from their row and
//! column where a cell needs them, with the bit sets of the tile's pixels and the ray
//! coordinates its cells are built from.

use fbs_core::bound::Cell;
use fbs_core::{Aabb, Ray, RayGen};
use glam::DVec3;

use crate::plan::{Rect, TILE};

/// The orthographic rays' x per column and y per row of a phase-2 tile (the values of
/// [`RayGen::tile_cell`]'s corners), so that a cell of the tile is built from its corners
/// without the camera's divisions.
#[derive(Clone, Copy)]
pub(super) struct Grid {
    pub(super) xs: [f64; TILE as usize],
    pub(super) ys: [f64; TILE as usize],
    pub(super) bounds: Aabb,
}

impl Grid {
    /// [`crate::plan::cell_of`] for the sub-rectangle `r` of the tile at (`c0`, `r0`): the box of its rays
    /// over `[t0, t1]` clipped to the bounds, from the corners directly.
    #[inline]
    pub(super) fn cell(&self, tile: &Rect, r: &Rect, t0: f64, t1: f64) -> Option<Cell> {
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
            Some(Cell::from_corners(min.into(), max.into()))
        } else {
            None
        }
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
        let grid = Grid {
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
