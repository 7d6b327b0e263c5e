//! Where a perspective tile's surface can start, found before its rays are built: phase 1
//! encloses each tile over the whole depth range, and under the perspective camera that box
//! (of rays that fan out) is far larger than the rays' own volume, so many tiles it keeps hold
//! no surface, and in the others the surface lies deep inside the range. Their rays (a unit
//! direction and a clip each) and closed-form roots are most of such a tile's cost; depth
//! slabs of the tile, enclosed front to back and halved where they are not rejected, prove
//! most of those tiles empty, and give the others the depth where their cells start.

use fbs_core::bound::{
    enclose_objects, enclose_program, isotropic_range, Cell, Counters, Interval, QuadricBound,
};
use fbs_core::{Aabb, FlatScene, Op, RayGen};
use std::ops::{Add, Neg};

use super::rays::Frustum;
use super::state::Scratch;
use crate::enclose::prune;
use crate::plan::Tile;

/// The finest slabs are at most this part of the tile's width at their far end (in scene
/// units) deep: a slab's box is wider than the tile's rays by the slab's depth times their
/// slope off the view axis, and the first slab not rejected is where the tile's cells start.
const FINEST_OF_WIDTH: f64 = 0.25;

/// [`FINEST_OF_WIDTH`] in a tile of one object without perturbations: each ray is solved in
/// closed form wherever its cells start, and the slabs only prove tiles empty.
const FINEST_OF_WIDTH_PLAIN: f64 = 1.0;

/// At most this many halvings of a tile's depth range (a tiny field of view makes the pixels'
/// footprints tiny).
const MAX_HALVINGS: usize = 12;

/// The start of the first of `tile`'s depth slabs (the box of its rays over the slab,
/// [`crate::plan::cell_of`]) whose enclosure of the scene is not negative: no ray of the tile meets the
/// surface before it. `None` when every slab is rejected: the tile's pixels are misses. The
/// range is halved front to back, a half rejected as a whole or halved again down to
/// [`FINEST_OF_WIDTH`]; a slab proven inside ends the search at its start. Each slab's perturbations
/// are those its parent's enclosure kept; the enclosures are counted as cells.
pub(super) fn front<B: QuadricBound>(
    scene: &FlatScene,
    rays: &RayGen,
    tile: &Tile,
    scratch: &mut Scratch,
    counters: &mut Counters,
) -> Option<f64> {
    let sc = scratch;
    // Level k + 1 holds the list of the slabs at depth k of the halving.
    while sc.levels.len() < MAX_HALVINGS + 3 {
        sc.levels.push(Vec::new());
    }
    sc.levels[1].clear();
    sc.levels[1].extend_from_slice(&tile.active);
    let r = &tile.rect;
    // A one-object scene's slabs enclose that object alone from the start (the same
    // intervals and counts as the program's enclosure: `enclose_one`).
    let only = match scene.program[..] {
        [Op::Push(o)] if scene.objects.len() == 1 => Some((o, false)),
        _ => None,
    };
    let mut s = Slabs {
        scene,
        base_iso: only
            .filter(|_| B::EXACT_ISOTROPIC)
            .and_then(|(o, _)| scene.objects[o as usize].base.isotropic()),
        rays,
        frustum: Frustum::new(rays.tile_frustum(r.c0, r.c1, r.r0, r.r1)),
        bounds: rays.bounds(),
        side: r.cols().max(r.rows()) as f64,
        finest: if tile.active.is_empty() && scene.program.len() == 1 {
            FINEST_OF_WIDTH_PLAIN
        } else {
            FINEST_OF_WIDTH
        },
        sc,
        counters,
    };
    s.first_open::<B>(tile.t0, tile.t1, 1, only)
}

struct Slabs<'a, 's> {
    scene: &'a FlatScene,
    /// The one object's base where it is sphere-shaped and the method encloses such terms by
    /// their exact range ([`QuadricBound::EXACT_ISOTROPIC`]).
    base_iso: Option<fbs_core::Isotropic>,
    rays: &'a RayGen,
    /// The tile's rays ([`crate::plan::cell_of`]'s boxes).
    frustum: Frustum,
    bounds: Aabb,
    /// The tile's longer side in pixels.
    side: f64,
    /// [`FINEST_OF_WIDTH`] or [`FINEST_OF_WIDTH_PLAIN`].
    finest: f64,
    sc: &'s mut Scratch,
    counters: &'s mut Counters,
}

impl Slabs<'_, '_> {
    /// [`front`] within `[a, b]`, the slab's perturbations at `level`; `only`: the one
    /// object (negated or not) whose sign the program has over the slab's parent, as the
    /// tile's cells take it ([`prune::single_operand`]), whose enclosure alone then decides.
    fn first_open<B: QuadricBound>(
        &mut self,
        a: f64,
        b: f64,
        level: usize,
        only: Option<(u32, bool)>,
    ) -> Option<f64> {
        // Rays never leave the bounds: a slab outside them holds none of their points.
        let cell = self.frustum.clipped_cell(a, b, &self.bounds)?;
        let scene = self.scene;
        let sc = &mut *self.sc;
        // The slab's list and its children's, borrowed side by side.
        let (upper, lower) = sc.levels.split_at_mut(level + 1);
        let (active, child) = (&upper[level], &mut lower[0]);
        let (e, only) = match only {
            Some((o, negated)) => {
                let base = self.base_iso.as_ref();
                let e = enclose_one::<B>(scene, o, base, &cell, active, child, self.counters);
                (if negated { e.neg() } else { e }, only)
            }
            None => {
                enclose_objects::<B>(scene, &cell, active, child, &mut sc.objs, self.counters);
                let e = enclose_program(&scene.program, &sc.objs, &mut sc.stack);
                let reduced = match scene.program.len() {
                    1 => None,
                    _ => prune::single_operand(&scene.program, &sc.objs, &mut sc.forms),
                };
                if let Some((o, _)) = reduced {
                    child.retain(|&i| scene.perts[i as usize].object == o);
                }
                (e, reduced)
            }
        };
        if e.hi < 0.0 {
            return None;
        }
        let width = self.rays.pixel_footprint(b) * self.side;
        if e.lo > 0.0 || level > MAX_HALVINGS || b - a <= self.finest * width {
            return Some(a);
        }
        let m = 0.5 * (a + b);
        self.first_open::<B>(a, m, level + 1, only)
            .or_else(|| self.first_open::<B>(m, b, level + 1, only))
    }
}

/// The enclosure of object `o`'s free form over `cell` (its base and those of `active`, all
/// its perturbations), the perturbations positive there into `child`; counted as a cell of
/// one object. The same interval as [`enclose_objects`]'s for the object, so a slab
/// where the program is one object decides as in the scene of that object alone; up to
/// rounding where the base is sphere-shaped (`base_iso`): its exact range over the cell
/// ([`isotropic_range`], the Taylor bound's interval computed about the centre of the sphere,
/// in a fraction of its operations).
#[allow(clippy::too_many_arguments)]
fn enclose_one<B: QuadricBound>(
    scene: &FlatScene,
    o: u32,
    base_iso: Option<&fbs_core::Isotropic>,
    cell: &Cell,
    active: &[u32],
    child: &mut Vec<u32>,
    counters: &mut Counters,
) -> Interval {
    child.clear();
    counters.cells += 1;
    counters.terms += 1 + active.len() as u64;
    let mut e = match base_iso {
        Some(s) => isotropic_range(s, cell),
        None => B::enclose(&scene.objects[o as usize].base, cell),
    };
    for &i in active {
        let p = &scene.perts[i as usize];
        // The enclosures of `enclose_objects`, added in the same order.
        let q = B::enclose_pert(p, cell);
        if q.hi > 0.0 {
            child.push(i);
            e = e.add(q.clamped_cube_times(p.f));
        }
    }
    e
}

#[cfg(test)]
mod tests {
    use super::*;
    use fbs_core::bound::TaylorMethod;
    use fbs_core::glam::DVec3;
    use fbs_core::Camera;

    /// [`Frustum::cell`] is [`TileFrustum::cell`] bit for bit: rectangles of every size all
    /// over the image (corner directions of either sign on each axis), depth ranges from the
    /// eye on, under cameras looking along an axis and obliquely.
    #[test]
    fn slab_boxes_are_the_frustum_boxes() {
        let bits = |c: &Cell| {
            let v = [c.center.to_array(), c.half.to_array()];
            v.concat().into_iter().map(f64::to_bits).collect::<Vec<_>>()
        };
        let mut g = fbs_core::builtin::SplitMix64(7);
        for (eye, fov) in [
            (DVec3::new(0.0, 0.0, 3.0), 38.0),
            (DVec3::new(1.2, -0.7, 1.9), 75.0),
            (DVec3::new(3.0, 0.0, 0.0), 30.0),
        ] {
            let camera = Camera::perspective(eye, DVec3::ZERO, DVec3::Y, fov);
            let rays = RayGen::new(&camera, 200, 150, None).unwrap();
            for _ in 0..400 {
                let mut pick = |n: u32| (g.next_u64() % n as u64) as u32;
                let (c0, r0) = (pick(200), pick(150));
                let (c1, r1) = (c0 + pick(200 - c0), r0 + pick(150 - r0));
                let f = rays.tile_frustum(c0, c1, r0, r1);
                let fast = Frustum::new(f);
                let t0 = [0.0, 0.5, 2.9][pick(3) as usize] * (g.next_u64() % 1000) as f64 / 999.0;
                let t1 = t0 + 4.0 * (g.next_u64() % 1000) as f64 / 999.0;
                assert_eq!(
                    bits(&fast.cell(t0, t1)),
                    bits(&f.cell(t0, t1)),
                    "{eye} ({c0}..{c1}, {r0}..{r1}) [{t0}, {t1}]"
                );
            }
        }
    }

    /// No ray of a tile meets the surface before [`front`]'s depth (the scene function sampled
    /// along every ray of the tile is negative before it), and none at all in a tile it
    /// rejects; some tiles are rejected and some start after the range's start. Under
    /// cameras in front of and beside the scene, for bumps, the paper's blobs and a CSG scene.
    #[test]
    fn no_surface_before_the_front() {
        let example = |f: &str| {
            let path = format!("{}/../{f}", env!("CARGO_MANIFEST_DIR"));
            let text = std::fs::read_to_string(&path).unwrap();
            fbs_core::load::parse_scene(&text, &path, f).unwrap()
        };
        let builtin = |n: &str| fbs_core::builtin::by_name(n).unwrap();
        for (name, scene, eye, fov) in [
            (
                "bumps-64",
                builtin("bumps-64"),
                DVec3::new(0.0, 0.0, 3.0),
                38.0,
            ),
            (
                "paper-256",
                builtin("paper-256"),
                DVec3::new(1.2, 0.5, 2.6),
                45.0,
            ),
            (
                "csg-hole",
                example("examples/csg-hole.toml"),
                DVec3::new(-0.8, 1.0, 2.4),
                50.0,
            ),
        ] {
            let scene = FlatScene::lower(&scene).unwrap();
            let camera = Camera::perspective(eye, DVec3::ZERO, DVec3::Y, fov);
            let rays = RayGen::new(&camera, 120, 96, scene.bounds).unwrap();
            let (tiles, _, _) = crate::plan::plan::<TaylorMethod>(&scene, &rays);
            let mut scratch = Scratch::new(&scene);
            let (mut empty, mut later) = (0, 0);
            for tile in &tiles {
                let mut counters = Counters::default();
                let start = front::<TaylorMethod>(&scene, &rays, tile, &mut scratch, &mut counters);
                match start {
                    None => empty += 1,
                    Some(t) if t > tile.t0 => later += 1,
                    Some(_) => {}
                }
                let stop = start.unwrap_or(f64::INFINITY);
                let r = tile.rect;
                for row in r.r0..=r.r1 {
                    for col in r.c0..=r.c1 {
                        let ray = rays.ray(row, col);
                        for k in 0..=500 {
                            let t = ray.tmin + (ray.tmax - ray.tmin) * k as f64 / 500.0;
                            if !ray.is_live() || t >= stop {
                                break;
                            }
                            let f = scene.eval(ray.at(t));
                            assert!(
                                f < 0.0,
                                "{name}: pixel ({row}, {col}) has F = {f} at t = {t}, before the \
                                 tile's start {start:?}"
                            );
                        }
                    }
                }
            }
            assert!(
                empty > 0 && later > 0,
                "{name}: {empty} empty, {later} later"
            );
        }
    }

    /// A slab's enclosure of a one-object scene whose base is a sphere (the base by its exact
    /// range about the sphere's centre) is the enclosure by the method's own bound up to
    /// rounding, with the same perturbations kept, over boxes of many sizes and places in and
    /// around the ball of `bumps-16`.
    #[test]
    fn sphere_shaped_base_encloses_as_the_method() {
        let scene = FlatScene::lower(&fbs_core::builtin::by_name("bumps-16").unwrap()).unwrap();
        let base = &scene.objects[0].base;
        let iso = base.isotropic().expect("a ball");
        let all: Vec<u32> = (0..scene.perts.len() as u32).collect();
        let mut g = fbs_core::builtin::SplitMix64(23);
        let mut u = |lo: f64, hi: f64| lo + (hi - lo) * (g.next_u64() % 100_001) as f64 / 1e5;
        let mut counters = Counters::default();
        let (mut a, mut b) = (Vec::new(), Vec::new());
        let mut straddle = 0;
        for i in 0..3000 {
            let side = [0.003, 0.03, 0.3, 1.5][i % 4];
            let cell = Cell {
                center: DVec3::new(u(-1.2, 1.2), u(-1.2, 1.2), u(-1.2, 1.2)),
                half: DVec3::new(u(0.1, 1.0) * side, u(0.1, 1.0) * side, u(0.1, 1.0) * side),
            };
            let c = &mut counters;
            let want = enclose_one::<TaylorMethod>(&scene, 0, None, &cell, &all, &mut a, c);
            let got = enclose_one::<TaylorMethod>(&scene, 0, Some(&iso), &cell, &all, &mut b, c);
            assert_eq!(a, b, "{cell:?}");
            let tol = 1e-12 * (1.0 + want.lo.abs().max(want.hi.abs()));
            assert!(
                (got.lo - want.lo).abs() <= tol && (got.hi - want.hi).abs() <= tol,
                "{got:?} against {want:?} over {cell:?}"
            );
            straddle += want.straddles_zero() as usize;
        }
        assert!(straddle > 300, "{straddle} boxes hold the surface");
    }
}
