//! A perspective tile proven empty before its rays are built: phase 1 encloses each tile over
//! the whole depth range, and under the perspective camera that box (of rays that fan out) is
//! far larger than the rays' own volume, so many tiles it keeps hold no surface. Their rays
//! (a unit direction and a clip each) and closed-form roots are most of such a tile's cost;
//! a few depth slabs enclosed first prove most of those tiles empty.

use fbs_core::bound::{enclose_program, Counters, QuadricBound};
use fbs_core::{FlatScene, RayGen};

use super::state::Scratch;
use crate::enclose::enclose_objects_keep;
use crate::plan::{cell_of, Tile};

/// Depth slabs a tile's range is cut into for [`empty`].
const SLABS: u32 = 8;

/// Whether every one of [`SLABS`] equal depth slabs of `tile` (the box of its rays over the
/// slab, [`cell_of`]) has a negative enclosure of the scene (the tile's active perturbations),
/// so that no ray of the tile meets the surface: then its pixels are misses. Front to back,
/// stopping at the first slab that is not rejected; the enclosures are counted as cells.
pub(super) fn empty<B: QuadricBound>(
    scene: &FlatScene,
    rays: &RayGen,
    tile: &Tile,
    scratch: &mut Scratch,
    counters: &mut Counters,
) -> bool {
    let sc = scratch;
    while sc.levels.len() < 2 {
        sc.levels.push(Vec::new());
    }
    let mut child = std::mem::take(&mut sc.levels[1]);
    let step = (tile.t1 - tile.t0) / SLABS as f64;
    let mut all = true;
    for k in 0..SLABS {
        let a = tile.t0 + step * k as f64;
        let b = if k + 1 == SLABS {
            tile.t1
        } else {
            tile.t0 + step * (k + 1) as f64
        };
        // Rays never leave the bounds: a slab outside them holds none of their points.
        let Some(cell) = cell_of(rays, &tile.rect, a, b) else {
            continue;
        };
        enclose_objects_keep::<B>(
            scene,
            &cell,
            &tile.active,
            &mut child,
            &mut sc.objs,
            &mut sc.kept,
            counters,
            false,
        );
        if enclose_program(&scene.program, &sc.objs, &mut sc.stack).hi >= 0.0 {
            all = false;
            break;
        }
    }
    sc.levels[1] = child;
    all
}
