//! A whole tile in closed form: a tile where F is one object's base quadric alone (a
//! one-object scene's tile with no active perturbation, or a tile whose program reduces to
//! one unperturbed object), every ray's first root of the base quadric solved in packets
//! straight from the pixel coordinates, under either camera.

use fbs_core::bound::{enclose_program, Cell, Counters, QuadricBound};
use fbs_core::{FlatScene, Op, RayGen};

use super::rays::{is_minus_z, OrthoTile};
use super::state::{Scratch, TileWork};
use crate::enclose::{enclose_objects_keep, prune};
use crate::frame::Output;
use crate::packet::{self, Simd};
use crate::plan::{cell_of, Tile};

/// A tile with no active perturbation of a one-object scene under the orthographic camera: F
/// is the base quadric in the whole tile, so every ray is solved in closed form, in packets,
/// straight from the pixel coordinates (no per-pixel ray records, no cell recursion): the
/// same rays, values, hits, misses and counters as `TileRender::solve_exact` on the tile.
/// `None` where the tile's rays do not take the packets' shape (the caller goes the general
/// way).
pub(crate) fn plain_tile(
    scene: &FlatScene,
    rays: &RayGen,
    eps: f64,
    tile: &Tile,
    sink: &Output,
    simd: Simd,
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
    let shared = packet::Shared {
        base: &obj.base,
        perts: &[],
        albedo: obj.color.to_array(),
        paint: None,
        tmin: u.tmin,
        entry_normal: u.entry_normal.to_array(),
        eps,
        shader: &sink.shader,
        simd,
        split_root: false,
        rays: None,
        eye: &[],
    };
    let (s0, s1) = (tile.t0.max(u.tmin), tile.t1.min(u.tmax));
    let live = u.is_live() && s0 <= s1;
    let mut work = TileWork::default();
    let mut p = packet::Packet::new(simd, u.origin[2], s0, s1);
    let mut res = packet::Resolved::new();
    let mut flush = |p: &mut packet::Packet, work: &mut TileWork| {
        packet::count(&shared, p, &mut work.counters);
        packet::resolve(simd, &shared, p, &mut res);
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

/// A tile of a program of several objects whose first cell (`cell`, the tile over its depth
/// range) holds the surface and reduces to one object without an active perturbation there
/// ([`prune`]): [`plain_tile`] of that object (of `negated` where it is a difference's
/// subtrahend), with the counters of that first cell's enclosure — what the cell recursion
/// does on the tile (the enclosure, then `solve_exact` on the whole tile), straight from the
/// pixel coordinates. `None` where the tile does not reduce so (the caller goes the general
/// way).
#[allow(clippy::too_many_arguments)]
pub(crate) fn reduced_plain_tile<B: QuadricBound>(
    scene: &FlatScene,
    negated: Option<&FlatScene>,
    rays: &RayGen,
    eps: f64,
    tile: &Tile,
    cell: &Cell,
    scratch: &mut Scratch,
    sink: &Output,
    simd: Simd,
) -> Option<TileWork> {
    let (s, o, counters) = reduce::<B>(scene, negated, tile, cell, scratch)?;
    let mut work = plain_tile(s, rays, eps, tile, sink, simd, o)?;
    work.counters.cells += counters.cells;
    work.counters.terms += counters.terms;
    Some(work)
}

/// The one object, without an active perturbation, that a program of several objects
/// reduces to over `cell` where the cell holds the surface, as the cell recursion's first
/// cell finds it (`TileRender::cell`): the enclosure of every object with the tile's
/// perturbations, the program's enclosure straddling zero, [`prune::single_operand`]; the
/// scene to solve it in (`negated` for a difference's subtrahend), the object, and the
/// enclosure's counters. `None` where the tile does not reduce so.
fn reduce<'s, B: QuadricBound>(
    scene: &'s FlatScene,
    negated: Option<&'s FlatScene>,
    tile: &Tile,
    cell: &Cell,
    scratch: &mut Scratch,
) -> Option<(&'s FlatScene, u32, Counters)> {
    let mut counters = Counters::default();
    let sc = scratch;
    while sc.levels.len() < 2 {
        sc.levels.push(Vec::new());
    }
    let mut child = std::mem::take(&mut sc.levels[1]);
    enclose_objects_keep::<B>(
        scene,
        cell,
        &tile.active,
        &mut child,
        &mut sc.objs,
        &mut sc.kept,
        &mut counters,
        false,
    );
    let e = enclose_program(&scene.program, &sc.objs, &mut sc.stack);
    let reduced = prune::single_operand(&scene.program, &sc.objs, &mut sc.forms);
    let perturbed = |o: u32| child.iter().any(|&i| scene.perts[i as usize].object == o);
    let target = match reduced {
        _ if e.hi < 0.0 || e.lo > 0.0 => None,
        Some((o, _)) if perturbed(o) => None,
        Some((o, false)) => Some((scene, o)),
        Some((o, true)) => negated.map(|n| (n, o)),
        None => None,
    };
    sc.levels[1] = child;
    target.map(|(s, o)| (s, o, counters))
}

/// A perspective tile where F is one object's base quadric alone from depth `t0` (where the
/// tile's depth slabs start, [`super::slabs::front`], their enclosures counted in
/// `counters`) to the tile's end: a one-object scene's tile with no active perturbation, or a
/// tile of several objects whose first cell (the tile's rays over `[t0, t1]`) reduces to one
/// object without an active perturbation there (the rules of [`reduced_plain_tile`]). Every
/// ray is made and solved in closed form in the packets' lanes
/// ([`packet::plain_tile_persp`]), without storing the tile's rays: the same rays, segments,
/// hits, misses, colours and counters as the cell recursion on the tile, whose first cell then
/// solves every ray in closed form in packets (`TileRender::solve_exact`), the enclosure of
/// that cell counted only where some ray of the tile meets `[t0, t1]` (the recursion's first
/// test). `None` where the tile is not so (the caller goes the general way).
#[allow(clippy::too_many_arguments)]
pub(crate) fn persp_plain_tile<B: QuadricBound>(
    scene: &FlatScene,
    negated: Option<&FlatScene>,
    rays: &RayGen,
    eps: f64,
    tile: &Tile,
    t0: f64,
    scratch: &mut Scratch,
    sink: &Output,
    simd: Simd,
    mut counters: Counters,
) -> Option<TileWork> {
    let pr = packet::PerspRays::new(rays)?;
    let r = tile.rect;
    let (s, o, first_cell) = match scene.program[..] {
        [Op::Push(o)] if tile.active.is_empty() => (scene, o, Counters::default()),
        [Op::Push(_)] => return None,
        // A one-pixel tile's first cell goes to the 1D search (`TileRender::cell`).
        _ if r.cols() * r.rows() <= 1 => return None,
        _ => {
            let cell = cell_of(rays, &r, t0, tile.t1)?;
            reduce::<B>(scene, negated, tile, &cell, scratch)?
        }
    };
    let obj = &s.objects[o as usize];
    let at_eye = [packet::AtEye::new(&obj.base, pr.eye())];
    let shared = packet::Shared {
        base: &obj.base,
        perts: &[],
        albedo: obj.color.to_array(),
        paint: packet::TermColors::of(s),
        tmin: f64::NAN,
        entry_normal: [f64::NAN; 3],
        eps,
        shader: &sink.shader,
        simd,
        split_root: false,
        rays: None,
        eye: &at_eye,
    };
    let c = packet::plain_tile_persp(simd, &shared, &pr, &r, t0, tile.t1, sink);
    if c.rays > 0 {
        counters.cells += first_cell.cells;
        counters.terms += first_cell.terms;
    }
    // One cell and one term per ray solved (`packet::count`).
    counters.cells += c.rays;
    counters.terms += c.rays;
    Some(TileWork {
        counters,
        hits: c.hits,
    })
}
