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
use crate::ray::csg::{Operands, CLOSED_OPERANDS};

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
    let shared = ortho_shared(&scene.objects[o as usize], &t.template, eps, sink, simd);
    Some(ortho_closed_tile(
        rays,
        tile,
        &t,
        sink,
        simd,
        |p, res, counters| {
            packet::count(&shared, p, counters);
            packet::resolve(simd, &shared, p, res);
        },
    ))
}

/// The packets' shared data of the orthographic rays `u` (the tile's template: entry
/// parameter and face) where F is `obj`'s base quadric alone.
pub(super) fn ortho_shared<'a>(
    obj: &'a fbs_core::FlatObject,
    u: &fbs_core::Ray,
    eps: f64,
    sink: &'a Output,
    simd: Simd,
) -> packet::Shared<'a> {
    packet::Shared {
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
    }
}

/// Every pixel of `tile` under the orthographic camera, the rays of `t` (its template's
/// direction -z): the rays in the bounds over their segment within the tile's depth range
/// in packets, each full packet (and the last) given to `solve` (which counts its rays into
/// the counters and writes the hit records and colours, `shaded`, into its `Resolved`), and
/// the pixels written (hit or miss). Returns the hits and the counters.
#[inline(always)]
pub(super) fn ortho_closed_tile(
    rays: &RayGen,
    tile: &Tile,
    t: &OrthoTile,
    sink: &Output,
    simd: Simd,
    mut solve: impl FnMut(&mut packet::Packet, &mut packet::Resolved, &mut Counters),
) -> TileWork {
    let r = tile.rect;
    let (u, cols) = (t.template, t.cols);
    let (s0, s1) = (tile.t0.max(u.tmin), tile.t1.min(u.tmax));
    let live = u.is_live() && s0 <= s1;
    let mut work = TileWork::default();
    let mut p = packet::Packet::new(simd, u.origin[2], s0, s1);
    let mut res = packet::Resolved::new();
    let mut flush = |p: &mut packet::Packet, work: &mut TileWork| {
        solve(p, &mut res, &mut work.counters);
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
    work
}

/// A tile of a program of several objects whose first cell (`cell`, the tile over its depth
/// range) holds the surface and reduces to one object without an active perturbation there
/// ([`prune`]): [`plain_tile`] of that object (of `negated` where it is a difference's
/// subtrahend), with the counters of that first cell's enclosure — what the cell recursion
/// does on the tile (the enclosure, then `solve_exact` on the whole tile), straight from the
/// pixel coordinates. A tile without active perturbations whose first cell does not reduce
/// is the program's closed form on the whole tile instead ([`super::csg::csg_plain_tile`],
/// as the recursion's `solve_csg` after that enclosure). `None` where the tile is neither (the
/// caller goes the general way).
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
    let (mut work, counters) = match reduce::<B>(rays, scene, negated, tile, cell, scratch)? {
        Reduced::One(s, o, counters) => (plain_tile(s, rays, eps, tile, sink, simd, o)?, counters),
        Reduced::Operands(ops, counters) => (
            super::csg::csg_plain_tile(scene, rays, eps, tile, sink, simd, &ops)?,
            counters,
        ),
    };
    work.counters.cells += counters.cells;
    work.counters.terms += counters.terms;
    Some(work)
}

/// What the cell recursion's first cell of a tile of several objects does where the cell
/// holds the surface and no perturbation is active in it ([`reduce`]).
enum Reduced<'s> {
    /// The program reduces to this object (of this scene: `negated` for a difference's
    /// subtrahend), solved alone (`TileRender::solve_exact`).
    One(&'s FlatScene, u32, Counters),
    /// The program does not reduce, the tile has no active perturbation: the program's closed
    /// form (`TileRender::solve_csg`).
    Operands(Operands, Counters),
}

/// What a program of several objects does over `cell` where the cell holds the surface, as
/// the cell recursion's first cell finds it (`TileRender::cell`): the enclosure of every
/// object with the tile's perturbations, the program's enclosure straddling zero,
/// [`prune::single_operand`]: the one object without an active perturbation it reduces to,
/// or, where it reduces to none and the tile has no active perturbation, its operands
/// ([`Operands::of`]); with the enclosure's counters. `None` where the tile is neither.
fn reduce<'s, B: QuadricBound>(
    rays: &RayGen,
    scene: &'s FlatScene,
    negated: Option<&'s FlatScene>,
    tile: &Tile,
    cell: &Cell,
    scratch: &mut Scratch,
) -> Option<Reduced<'s>> {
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
        Some((o, false)) => Some(Reduced::One(scene, o, counters)),
        Some((o, true)) => negated.map(|n| Reduced::One(n, o, counters)),
        None if child.is_empty()
            && tile.rect.cols() * tile.rect.rows() <= super::cells::csg_cell_pixels(rays) =>
        {
            Operands::of(&scene.program).map(|o| Reduced::Operands(o, counters))
        }
        None => None,
    };
    sc.levels[1] = child;
    target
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
    counters: Counters,
) -> Option<TileWork> {
    let pr = packet::PerspRays::new(rays)?;
    let r = tile.rect;
    let (s, o, first_cell) = match scene.program[..] {
        [Op::Push(o)] if tile.active.is_empty() => (scene, o, Counters::default()),
        [Op::Push(_)] => return None,
        // A one-pixel tile's first cell is solved without an enclosure (`TileRender::cell`).
        _ if r.cols() * r.rows() <= 1 => return None,
        _ => {
            let cell = cell_of(rays, &r, t0, tile.t1)?;
            match reduce::<B>(rays, scene, negated, tile, &cell, scratch)? {
                Reduced::One(s, o, c) => (s, o, c),
                Reduced::Operands(ops, c) => {
                    let mut at_eye = [const { std::mem::MaybeUninit::uninit() }; CLOSED_OPERANDS];
                    let at_eye = packet::operands_at_eye(scene, &ops, pr.eye(), &mut at_eye);
                    let obj = &scene.objects[ops.objects[0] as usize];
                    let cs = packet::CsgShared {
                        scene,
                        ops: &ops,
                        rays: packet::Shared {
                            base: &obj.base,
                            perts: &[],
                            albedo: obj.color.to_array(),
                            paint: None,
                            tmin: f64::NAN,
                            entry_normal: [f64::NAN; 3],
                            eps,
                            shader: &sink.shader,
                            simd,
                            split_root: false,
                            rays: None,
                            eye: at_eye,
                        },
                    };
                    let n = packet::csg_tile_persp(simd, &cs, &pr, &r, t0, tile.t1, sink);
                    crate::ray::csg::note_solved(&ops, n.rays);
                    return Some(persp_work(counters, c, n, ops.n as u64));
                }
            }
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
    Some(persp_work(counters, first_cell, c, 1))
}

/// The work of a perspective tile in closed form: the depth slabs' `counters`, the first
/// cell's enclosure (`first_cell`) where some ray of the tile meets the tile's depth range
/// (the recursion's first test), and one cell and `terms` terms per ray solved.
fn persp_work(
    mut counters: Counters,
    first_cell: Counters,
    c: packet::PlainCount,
    terms: u64,
) -> TileWork {
    if c.rays > 0 {
        counters.cells += first_cell.cells;
        counters.terms += first_cell.terms;
    }
    counters.cells += c.rays;
    counters.terms += c.rays * terms;
    TileWork {
        counters,
        hits: c.hits,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{CpuCaster, Packets};
    use fbs_core::bound::TaylorMethod;
    use fbs_core::glam::{DMat3, DVec3};
    use fbs_core::{
        affine_from_srt, Aabb, Camera, Csg, FreeForm, Object, Quadric, RayCaster, Scene, View,
    };

    fn object(q: Quadric) -> Object {
        Object::new(FreeForm::new(q))
    }

    /// The scenes: one quadric of every kind (an ellipsoid turned and moved, a hyperboloid of
    /// one sheet, a cylinder, a cone, a plane: F linear along every ray), and programs of
    /// several objects whose tiles reduce to one unperturbed object (a ball with a hole
    /// bored through it, the hole's wall a difference's subtrahend; two balls apart; a
    /// perturbed object beside a plain one), all inside explicit bounds that cut the surfaces.
    fn scenes() -> Vec<Scene> {
        let m = affine_from_srt(
            DVec3::ONE,
            DVec3::new(30.0, -20.0, 10.0),
            DVec3::new(0.1, -0.05, 0.0),
        );
        let hyperboloid = Quadric::from_matrix(
            DMat3::from_diagonal(DVec3::new(-1.0, -1.0, 1.0)),
            DVec3::ZERO,
            0.09,
        );
        let cone = Quadric::from_matrix(
            DMat3::from_diagonal(DVec3::new(-1.0, 0.25, -1.0)),
            DVec3::ZERO,
            0.0,
        )
        .transformed(&m);
        let ball = Quadric::sphere(DVec3::ZERO, 0.75);
        let hole = Quadric::cylinder(DVec3::ZERO, DVec3::new(0.3, 0.2, 1.0), 0.25).unwrap();
        let mut bumped = object(Quadric::sphere(DVec3::new(0.45, 0.0, 0.0), 0.4));
        bumped.form.perturbations.push(fbs_core::Perturbation {
            quadric: Quadric::sphere(DVec3::new(0.6, 0.3, 0.3), 0.15),
            form_factor: -2000.0,
        });
        let mut out = vec![
            Scene::new(
                "ellipsoid",
                vec![object(
                    Quadric::ellipsoid(DVec3::ZERO, DVec3::new(0.8, 0.5, 0.35)).transformed(&m),
                )],
            ),
            Scene::new("hyperboloid", vec![object(hyperboloid)]),
            Scene::new(
                "cylinder",
                vec![object(
                    Quadric::cylinder(DVec3::ZERO, DVec3::new(1.0, 0.4, 0.2), 0.3).unwrap(),
                )],
            ),
            Scene::new("cone", vec![object(cone)]),
            Scene::new(
                "plane",
                vec![object(
                    Quadric::plane(DVec3::new(0.2, 1.0, 0.1), 0.1).unwrap(),
                )],
            ),
        ];
        let mut holed = Scene::new("ball with a hole", vec![object(ball), object(hole)]);
        holed.combine = Some(Csg::Difference(
            Box::new(Csg::Object(0)),
            Box::new(Csg::Object(1)),
        ));
        out.push(holed);
        out.push(Scene::new(
            "two balls",
            vec![
                object(Quadric::sphere(DVec3::new(-0.5, 0.1, 0.0), 0.35)),
                object(Quadric::sphere(DVec3::new(0.5, -0.1, -0.2), 0.4)),
            ],
        ));
        out.push(Scene::new(
            "plain and perturbed",
            vec![
                object(Quadric::sphere(DVec3::new(-0.45, 0.0, 0.0), 0.4)),
                bumped,
            ],
        ));
        for s in &mut out {
            s.bounds = Some(Aabb {
                min: DVec3::new(-0.9, -0.8, -0.85),
                max: DVec3::new(0.95, 1.0, 1.0),
            });
        }
        out
    }

    /// The cameras: outside the bounds, inside them, on their face z = 1, and looking along
    /// the x axis (directions with zero components: the rays' clip lane by lane).
    fn cameras() -> [Camera; 4] {
        [
            Camera::perspective(DVec3::new(0.4, 0.7, 3.0), DVec3::ZERO, DVec3::Y, 40.0),
            Camera::perspective(DVec3::new(0.1, 0.2, 0.5), DVec3::ZERO, DVec3::Y, 100.0),
            Camera::perspective(DVec3::new(0.0, 0.0, 1.0), DVec3::ZERO, DVec3::Y, 60.0),
            Camera::perspective(DVec3::new(3.0, 0.0, 0.0), DVec3::ZERO, DVec3::Y, 30.0),
        ]
    }

    /// The tiles of a frame that the perspective closed form takes ([`persp_plain_tile`]'s
    /// conditions, after the tile's depth slabs): one-object tiles and reduced ones.
    fn plain_tiles(flat: &FlatScene, rays: &RayGen) -> (usize, usize) {
        let negated = flat
            .program
            .contains(&Op::Diff)
            .then(|| crate::enclose::prune::negated(flat));
        let (tiles, _, _) = crate::plan::plan::<TaylorMethod>(flat, rays);
        let mut scratch = Scratch::new(flat);
        let (mut one, mut reduced) = (0, 0);
        for tile in &tiles {
            let mut c = Counters::default();
            let Some(t0) =
                super::super::slabs::front::<TaylorMethod>(flat, rays, tile, &mut scratch, &mut c)
            else {
                continue;
            };
            match flat.program[..] {
                [Op::Push(_)] => one += tile.active.is_empty() as usize,
                _ if tile.rect.cols() * tile.rect.rows() > 1 => {
                    let Some(cell) = cell_of(rays, &tile.rect, t0, tile.t1) else {
                        continue;
                    };
                    let neg = negated.as_ref();
                    if reduce::<TaylorMethod>(rays, flat, neg, tile, &cell, &mut scratch).is_some()
                    {
                        reduced += 1;
                    }
                }
                _ => {}
            }
        }
        (one, reduced)
    }

    fn render(flat: &FlatScene, view: &View, packets: Packets) -> fbs_core::Frame {
        let mut c = CpuCaster::new(Some(2)).unwrap();
        assert_eq!(c.set_packets(packets), packets);
        c.render(flat, view).unwrap()
    }

    /// Perspective tiles solved whole in closed form ([`persp_plain_tile`]) give the frames of
    /// the general path (the cell recursion on the same tiles, scalar: the packets' lanes do
    /// its operations): depth, normals and colours bit for bit, and the same counters, for
    /// quadrics of every kind and programs that reduce to one object, under cameras outside,
    /// inside and on the bounds, at every packet width this CPU runs; the closed form takes
    /// many tiles of each kind (one-object and reduced) in these frames.
    #[test]
    fn perspective_closed_form_tiles_are_the_general_path() {
        let widths: Vec<Packets> = [Packets::Avx2, Packets::Avx512]
            .into_iter()
            .filter(|&w| w <= Packets::best())
            .collect();
        if widths.is_empty() {
            eprintln!("NOTE: no packets on this CPU: the perspective closed form is not run");
            return;
        }
        let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        let (mut one, mut reduced) = (0, 0);
        for scene in scenes() {
            let flat = FlatScene::lower(&scene).unwrap();
            for (k, cam) in cameras().iter().enumerate() {
                let view = View {
                    camera: *cam,
                    ..View::new(96, 80)
                };
                let rays = RayGen::new(cam, 96, 80, flat.bounds).unwrap();
                let (o, r) = plain_tiles(&flat, &rays);
                (one, reduced) = (one + o, reduced + r);
                let b = render(&flat, &view, Packets::Off);
                for &w in &widths {
                    let a = render(&flat, &view, w);
                    let name = format!("{} camera {k} {w:?}", scene.name);
                    assert_eq!(bits(&a.depth), bits(&b.depth), "{name}: depth");
                    let n = |f: &fbs_core::Frame| {
                        bits(&f.normals.iter().flatten().copied().collect::<Vec<_>>())
                    };
                    assert_eq!(n(&a), n(&b), "{name}: normals");
                    assert_eq!(a.rgba, b.rgba, "{name}: colours");
                    assert_eq!(a.stats.cell_tests, b.stats.cell_tests, "{name}: cells");
                    assert_eq!(
                        a.stats.terms_evaluated, b.stats.terms_evaluated,
                        "{name}: terms"
                    );
                    assert_eq!(a.stats.hit_pixels, b.stats.hit_pixels, "{name}: hits");
                }
            }
        }
        assert!(
            one >= 50 && reduced >= 20,
            "closed-form tiles: {one} of one object, {reduced} reduced"
        );
    }
}
