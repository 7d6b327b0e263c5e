//! Phase 2: resolving every pixel of one tile of phase 1 and writing it into the frame.
//!
//! The tile's view volume is subdivided in 3D — the tile's rectangle or its depth range split,
//! whichever is longer in scene units — front to back ([`TileRender::cell`], `cells.rs`).
//! A cell whose enclosure is negative is dropped, one that is positive resolves its rays at
//! its front, one whose slope along every ray excludes zero solves each ray directly (the
//! signs at the ends and safeguarded Newton), and a small cell that is none of these hands
//! each ray to the 1D search (`search.rs`). Where the program is one object — the scene's, or
//! the one it reduces to in a cell (`crate::enclose::prune`) — those per-ray solves run in ray
//! packets (`packets.rs`; the perspective camera's rays in `persp.rs`). A cell where no
//! perturbation is active is solved in closed form: one object's quadratic, or a program of
//! several operands from its operands' quadratics (`csg.rs`). A tile's rays, stored or built
//! where needed, live in `rays.rs`.
//!
//! [`TileRender`] is the state of one tile, by concern: the tile's rays ([`TileRays`]), the
//! pixels still open ([`Open`]), what the tile's cells may take ([`Policy`]), where the
//! resolved pixels go ([`TileOut`]), and the per-thread buffers ([`Scratch`]).

use fbs_core::bound::{Counters, QuadricBound};
use fbs_core::{FlatScene, Op, RayGen};

use crate::enclose::combine_below;
use crate::enclose::width::ColWidth;
use crate::frame::Output;
#[cfg(target_arch = "x86_64")]
use crate::packet;
use crate::packet::Packets;
use crate::plan::Tile;
use rays::{tile_rays_grid, LazyRays, PixBits, TileRays};
use state::{Columns, Open, Policy, TileOut, TileRender, SEARCH_PIXELS, SEARCH_PIXELS_PACKETS};

mod cells;
mod csg;
#[cfg(target_arch = "x86_64")]
mod packets;
#[cfg(target_arch = "x86_64")]
mod persp;
#[cfg(target_arch = "x86_64")]
mod plain;
mod pslope;
mod rays;
mod search;
mod slabs;
mod state;
#[cfg(test)]
mod testing;

#[cfg(target_arch = "x86_64")]
pub(crate) use plain::plain_tile;
pub(crate) use rays::tile_rays_into;
pub(crate) use state::{Scratch, TileWork};

/// Phase 2: resolve every pixel of one tile and write it into the frame.
/// `negated` is `scene` with every free form negated ([`crate::enclose::prune::negated`]),
/// where its program has a difference.
#[allow(clippy::too_many_arguments)]
pub(crate) fn render_tile<B: QuadricBound>(
    scene: &FlatScene,
    negated: Option<&FlatScene>,
    rays: &RayGen,
    eps: f64,
    tile: &Tile,
    scratch: &mut Scratch,
    sink: &Output,
    packets: Packets,
) -> TileWork {
    #[cfg(target_arch = "x86_64")]
    let simd = packet::Simd::new(packets);
    #[cfg(not(target_arch = "x86_64"))]
    let _ = packets;
    #[cfg(target_arch = "x86_64")]
    if let ([Op::Push(o)], true, Some(simd), true) = (
        &scene.program[..],
        tile.active.is_empty(),
        simd,
        rays.is_orthographic(),
    ) {
        if let Some(work) = plain_tile(scene, rays, eps, tile, sink, simd, *o) {
            return work;
        }
    }
    let r = tile.rect;
    // A perspective tile whose depth slabs are all outside: misses, without building its rays;
    // the others' cells start at the first slab that is not.
    let mut counters = Counters::default();
    let mut t0 = tile.t0;
    if !rays.is_orthographic() {
        match slabs::front::<B>(scene, rays, tile, scratch, &mut counters) {
            Some(t) => t0 = t,
            None => {
                sink.misses(&r);
                return TileWork { counters, hits: 0 };
            }
        }
    }
    // F one object's base quadric from there on: the tile in closed form, its rays made where
    // they are solved.
    #[cfg(target_arch = "x86_64")]
    if let (Some(simd), false) = (simd, rays.is_orthographic()) {
        if let Some(work) = plain::persp_plain_tile::<B>(
            scene, negated, rays, eps, tile, t0, scratch, sink, simd, counters,
        ) {
            return work;
        }
    }
    let mut pix = std::mem::take(&mut scratch.pix);
    // An orthographic tile's rays from its rows and columns, built where needed; the others'
    // rays stored.
    let (template, grid, lazy) = match LazyRays::new(rays, &r) {
        Some((l, template, grid)) => {
            pix.clear();
            (template, Some(grid), Some(l))
        }
        // The perspective camera's rays in packets where the CPU runs them.
        #[cfg(target_arch = "x86_64")]
        None if simd.is_some_and(|s| packet::perspective_rays(s, rays, &r, &mut pix)) => {
            (None, rays::PerspGrid::grid(rays, &r), None)
        }
        None => {
            let (template, grid) = tile_rays_grid(rays, &r, &mut pix);
            (template, grid, None)
        }
    };
    // The live pixels, a row of bits at a time.
    let mut live = PixBits::default();
    let w = r.cols() as usize;
    match &lazy {
        Some(l) => {
            let x_mask = l.x_mask(w);
            for k in 0..r.rows() as usize {
                live.set_row(k * w, w, l.live_row(k, w, x_mask));
            }
        }
        None => {
            for (k, row) in pix.chunks_exact(w).take(r.rows() as usize).enumerate() {
                let bits = row
                    .iter()
                    .enumerate()
                    .fold(0, |m, (c, p)| m | (p.is_live() as u32) << c);
                live.set_row(k * w, w, bits);
            }
        }
    }
    let unresolved = live.count();
    // Several objects: a tile whose first cell reduces to one object without an active
    // perturbation is that object's plain tile; one without active perturbations whose first
    // cell does not reduce is the program's closed form on the whole tile.
    #[cfg(target_arch = "x86_64")]
    if let (Some(simd), Some(u), Some(g), true) = (simd, template, &grid, scene.program.len() > 1) {
        let pending = unresolved > 0 && u.tmin <= tile.t1 && u.tmax >= tile.t0;
        if pending && r.cols() * r.rows() > 1 {
            if let Some(cell) = g.cell(&r, &r, tile.t0, tile.t1) {
                if let Some(work) = plain::reduced_plain_tile::<B>(
                    scene, negated, rays, eps, tile, &cell, scratch, sink, simd,
                ) {
                    scratch.pix = pix;
                    return work;
                }
            }
        }
    }
    if scratch.levels.is_empty() {
        scratch.levels.push(Vec::new());
    }
    scratch.levels[0].clear();
    scratch.levels[0].extend_from_slice(&tile.active);
    // The enclosures' vector width: the widest the CPU runs within the packets'.
    let width = ColWidth::for_packets(packets);
    let columns = if !B::EXACT_ISOTROPIC || scene.objects.len() != 1 {
        Columns::No
    } else if tile
        .active
        .iter()
        .all(|&i| scene.perts[i as usize].iso.is_some())
    {
        if scratch.spheres.is_empty() {
            scratch.spheres.push(Default::default());
        }
        scratch.spheres[0].load(scene, &tile.active);
        Columns::Spheres
    } else if crate::enclose::ellipsoids::all_ellipsoidal(scene, &tile.active) {
        // The columns are read by the vector paths only, of long lists.
        if width.columns() && tile.active.len() >= crate::enclose::ellipsoids::MIN_COLUMN_TERMS {
            if scratch.ellipsoids.is_empty() {
                scratch.ellipsoids.push(Default::default());
            }
            scratch.ellipsoids[0].load(scene, &tile.active);
        }
        Columns::Ellipsoids
    } else {
        Columns::No
    };
    let single = match scene.program[..] {
        [Op::Push(o)] => Some(o),
        _ => None,
    };
    // The perspective camera's rays too: their cells go through packets as the orthographic
    // ones do (`TileRender::packets_persp`).
    let packet_cells = (template.is_some() || !rays.is_orthographic()) && B::COMBINED_SEGMENTS;
    let mut policy = Policy {
        single,
        one: [Op::Push(single.unwrap_or(0))],
        csg: crate::ray::csg::Operands::of(&scene.program).is_some(),
        #[cfg(target_arch = "x86_64")]
        packet_rays: template.zip(simd),
        #[cfg(target_arch = "x86_64")]
        simd,
        packet_cells,
        #[cfg(target_arch = "x86_64")]
        uniform: template.zip(simd).filter(|_| single.is_some()),
        combine_below: combine_below::<B>(scene, &tile.active),
        search_pixels: SEARCH_PIXELS,
        avx512: width.avx512(),
        width,
        columns,
    };
    // Where packets would search (with or without them: the same cells either way, so the
    // frames do not depend on the packets).
    if packet_cells && single.is_some() {
        policy.search_pixels = SEARCH_PIXELS_PACKETS;
    }
    let mut t = TileRender::<B> {
        scene,
        negated,
        rays,
        eps,
        tile: TileRays {
            rect: r,
            stored: &pix,
            lazy,
            live,
            grid,
        },
        open: Open {
            bits: live,
            count: unresolved,
        },
        policy,
        out: TileOut {
            sink,
            #[cfg(target_arch = "x86_64")]
            queue: simd.map(|s| packet::ShadeQueue::new(s, &sink.shader)),
            hits: 0,
        },
        scratch: &mut *scratch,
        counters,
        _b: std::marker::PhantomData,
    };
    if t.open.count > 0 {
        t.cell(r, t0, tile.t1, 0);
    }
    t.write_misses();
    #[cfg(target_arch = "x86_64")]
    if let Some(q) = &mut t.out.queue {
        q.flush(&sink.shader, &sink.out);
    }
    let work = TileWork {
        counters: t.counters,
        hits: t.out.hits,
    };
    scratch.pix = pix;
    work
}
