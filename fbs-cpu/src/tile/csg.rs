//! Tiles and cells of a program of several operands where no perturbation is active, in
//! closed form ([`crate::ray::csg`]): every ray's first point with F >= 0 from its operands'
//! quadratics, in packets where the CPU runs them ([`crate::packet`]'s `csg.rs`), else ray by
//! ray with the same operations. A cell of the recursion whose list is empty and whose program
//! does not reduce to one operand is solved so ([`TileRender::solve_csg`]); so is a whole
//! tile without active perturbations whose first cell does not reduce, straight from its
//! pixel coordinates ([`csg_plain_tile`]; the perspective camera's in
//! [`super::plain::persp_plain_tile`]), with the counters of the recursion on that tile.
//!
//! Counters: one cell per ray solved and one term per operand, as the one-object closed form
//! counts one cell and one term per ray.

use fbs_core::bound::QuadricBound;
use fbs_core::{FlatScene, RayGen, RayQuadratic};

use super::rays::{is_minus_z, OrthoTile};
use super::state::{TileRender, TileWork};
use crate::frame::Output;
#[cfg(target_arch = "x86_64")]
use crate::packet::{self, Simd};
use crate::plan::{Rect, Tile};
use crate::ray::csg::{self, Operands, CLOSED_OPERANDS};

/// The packets' shared data of the orthographic rays `u` (the tile's template: entry
/// parameter and face) for `ops` of `scene`.
#[cfg(target_arch = "x86_64")]
fn ortho_shared<'a>(
    scene: &'a FlatScene,
    ops: &'a Operands,
    u: &fbs_core::Ray,
    eps: f64,
    sink: &'a Output,
    simd: Simd,
) -> packet::CsgShared<'a> {
    let obj = &scene.objects[ops.objects[0] as usize];
    packet::CsgShared {
        scene,
        ops,
        rays: super::plain::ortho_shared(obj, u, eps, sink, simd),
    }
}

/// A tile with no active perturbation of a program of several operands under the
/// orthographic camera, whose first cell does not reduce to one operand: every ray in closed
/// form, in packets, straight from the pixel coordinates (the rays of `plain_tile`), the
/// same hits, misses and per-ray counters as [`TileRender::solve_csg`] on the tile. `None`
/// where the tile's rays do not take the packets' shape.
#[cfg(target_arch = "x86_64")]
pub(crate) fn csg_plain_tile(
    scene: &FlatScene,
    rays: &RayGen,
    eps: f64,
    tile: &Tile,
    sink: &Output,
    simd: Simd,
    ops: &Operands,
) -> Option<TileWork> {
    let r = tile.rect;
    let t = OrthoTile::new(rays, &r)?;
    if !is_minus_z(t.template.dir) {
        return None;
    }
    let cs = ortho_shared(scene, ops, &t.template, eps, sink, simd);
    let terms = ops.n as u64;
    let walk = super::plain::ortho_closed_tile(rays, tile, &t, sink, simd, |p, res, counters| {
        counters.cells += p.n as u64;
        counters.terms += p.n as u64 * terms;
        csg::note_solved(ops, p.n as u64);
        packet::resolve_csg(simd, &cs, p, res);
    });
    Some(walk)
}

impl<B: QuadricBound> TileRender<'_, '_, B> {
    /// A cell where no perturbation is active and the program has several operands
    /// ([`super::state::Policy::csg`]): each pending ray's first point with F >= 0 in
    /// `[t0, t1]` in closed form, one cell and one term per operand per ray.
    #[inline(never)]
    pub(super) fn solve_csg(&mut self, r: &Rect, t0: f64, t1: f64) {
        let Some(ops) = Operands::of(&self.scene.program) else {
            debug_assert!(false, "Policy::csg without operands");
            return;
        };
        let ops = &ops;
        #[cfg(target_arch = "x86_64")]
        if let Some((u, simd)) = self.policy.packet_rays {
            self.csg_packets(simd, ops, Some(&u), r, t0, t1);
            return;
        }
        #[cfg(target_arch = "x86_64")]
        if let (Some(simd), true, false) = (
            self.policy.simd,
            self.tile.lazy.is_none(),
            self.rays.is_orthographic(),
        ) {
            self.csg_packets(simd, ops, None, r, t0, t1);
            return;
        }
        let ortho = self.rays.is_orthographic();
        let mut q = [RayQuadratic {
            a: 0.0,
            b: 0.0,
            c: 0.0,
        }; CLOSED_OPERANDS];
        for row in r.r0..=r.r1 {
            for col in r.c0..=r.c1 {
                let i = self.tile.index(row, col);
                let Some((p, s0, s1)) = self.open_segment(i, t0, t1) else {
                    continue;
                };
                self.counters.cells += 1;
                self.counters.terms += ops.n as u64;
                csg::note_solved(ops, 1);
                csg::along(self.scene, ops, &p, ortho, &mut q);
                let q = &q[..ops.n];
                if let Some(t) = csg::first_hit(&self.scene.program, q, s0, s1) {
                    let h = csg::hit(self.scene, ops, q, &p, t);
                    self.resolve_at(i, row, col, &h);
                }
            }
        }
    }

    /// [`Self::solve_csg`] in packets: the orthographic rays of template `u`, or (`None`) the
    /// perspective camera's stored rays, each lane over its ray's segment within `[t0, t1]`.
    #[cfg(target_arch = "x86_64")]
    fn csg_packets(
        &mut self,
        simd: Simd,
        ops: &Operands,
        u: Option<&fbs_core::Ray>,
        r: &Rect,
        t0: f64,
        t1: f64,
    ) {
        let scene = self.scene;
        let sink = self.out.sink;
        let stored = self.tile.stored;
        let mut at_eye = [const { std::mem::MaybeUninit::uninit() }; CLOSED_OPERANDS];
        let (cs, mut p) = match u {
            Some(u) => {
                let (s0, s1) = (t0.max(u.tmin), t1.min(u.tmax));
                if s0 > s1 {
                    return;
                }
                let cs = ortho_shared(scene, ops, u, self.eps, sink, simd);
                (cs, packet::Packet::new(simd, u.origin[2], s0, s1))
            }
            None => {
                let Some(eye) = stored.first().map(|p| p.origin) else {
                    return;
                };
                let at_eye = packet::operands_at_eye(scene, ops, eye, &mut at_eye);
                let mut cs = ortho_shared(scene, ops, &stored[0], self.eps, sink, simd);
                cs.rays.rays = Some(stored);
                cs.rays.eye = at_eye;
                (cs, packet::Packet::new(simd, eye[2], t0, t1))
            }
        };
        let mut res = packet::Resolved::new();
        for row in r.r0..=r.r1 {
            for (i, fi, col) in self.open_pixels(r, row) {
                let ray = self.tile.ray_at(i as usize, row, col);
                if u.is_none() && t0.max(ray.tmin) > t1.min(ray.tmax) {
                    // `TileRender::open_segment`: no segment in the cell.
                    continue;
                }
                if p.push(i, fi, ray.origin[0], ray.origin[1]) {
                    self.csg_flush(&cs, &mut p, &mut res);
                }
            }
        }
        if p.n > 0 {
            self.csg_flush(&cs, &mut p, &mut res);
        }
    }

    /// Solve a packet of [`Self::csg_packets`] and write its hits.
    #[cfg(target_arch = "x86_64")]
    fn csg_flush(
        &mut self,
        cs: &packet::CsgShared,
        p: &mut packet::Packet,
        res: &mut packet::Resolved,
    ) {
        self.counters.cells += p.n as u64;
        self.counters.terms += p.n as u64 * cs.ops.n as u64;
        csg::note_solved(cs.ops, p.n as u64);
        packet::resolve_csg(cs.rays.simd, cs, p, res);
        let sink = self.out.sink;
        for k in 0..p.n {
            if res.hit >> k & 1 == 0 {
                continue;
            }
            let n = [res.n[0][k] as f32, res.n[1][k] as f32, res.n[2][k] as f32];
            sink.out.hit(p.fi[k], res.t[k] as f32, n, res.rgba[k]);
            self.open.bits.clear(p.idx[k] as usize);
            self.open.count -= 1;
            self.out.hits += 1;
        }
        p.n = 0;
    }
}

#[cfg(test)]
mod tests {
    use std::sync::atomic::Ordering;

    use crate::ray::csg::SOLVED;
    use fbs_core::glam::DVec3;
    use fbs_core::{Camera, Csg, FlatScene, FreeForm, Object, Quadric, Scene, View};

    fn object(q: Quadric, color: [f64; 3]) -> Object {
        let mut o = Object::new(FreeForm::new(q));
        o.color = DVec3::from(color);
        o
    }

    fn leaf(i: usize) -> Box<Csg> {
        Box::new(Csg::Object(i))
    }

    /// A ball with a hole bored through it, united with a flat slab, intersected with a
    /// second ball that cuts it, united with a knob (five operands: difference, union and
    /// intersection), and with `dent` a sixth, subtracted.
    fn scene(dent: bool) -> Scene {
        let mut objects = vec![
            object(Quadric::sphere(DVec3::ZERO, 0.8), [0.45, 0.6, 0.85]),
            object(
                Quadric::cylinder(DVec3::ZERO, DVec3::new(0.3, 0.2, 1.0), 0.3).unwrap(),
                [0.9, 0.3, 0.2],
            ),
            object(
                Quadric::ellipsoid(DVec3::ZERO, DVec3::new(0.95, 0.12, 0.95)),
                [0.75, 0.75, 0.8],
            ),
            object(
                Quadric::sphere(DVec3::new(0.25, 0.2, 0.3), 0.85),
                [0.3, 0.8, 0.4],
            ),
            object(
                Quadric::sphere(DVec3::new(-0.55, 0.55, 0.35), 0.25),
                [0.8, 0.7, 0.2],
            ),
        ];
        let body = Csg::Intersection(
            Box::new(Csg::Union(
                Box::new(Csg::Difference(leaf(0), leaf(1))),
                leaf(2),
            )),
            leaf(3),
        );
        let mut combine = Csg::Union(Box::new(body), leaf(4));
        if dent {
            objects.push(object(
                Quadric::sphere(DVec3::new(0.45, -0.35, 0.7), 0.3),
                [0.2, 0.2, 0.9],
            ));
            combine = Csg::Difference(Box::new(combine), leaf(5));
        }
        let mut s = Scene::new("csg", objects);
        s.combine = Some(combine);
        s
    }

    /// Programs of several operands without perturbations are solved in closed form (the
    /// rays counted by operand count, five operands under the orthographic camera and six
    /// under the perspective one, counts no other test of this crate uses), and the frames
    /// match the exact reference within the conformance suite's tolerances, the same bits at
    /// every packet width.
    #[test]
    fn programs_without_perturbations_are_solved_in_closed_form() {
        let persp = Camera::perspective(DVec3::new(0.6, 0.9, 2.6), DVec3::ZERO, DVec3::Y, 45.0);
        for (dent, camera) in [(false, None), (true, Some(persp))] {
            let scene = scene(dent);
            let flat = FlatScene::lower(&scene).unwrap();
            let mut view = View::new(128, 112);
            if let Some(c) = camera {
                view.camera = c;
            }
            let n = flat.objects.len();
            super::super::testing::same_at_every_width(
                &flat,
                &view,
                4000,
                || SOLVED[n].load(Ordering::Relaxed),
                1000,
                "rays in closed form",
                &format!("{n} operands"),
            );
        }
    }
}
