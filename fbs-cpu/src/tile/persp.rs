//! A tile's cells in ray packets under the perspective camera: every ray starts at the eye and
//! has its own direction, entry and exit, so a packet's lanes read them from the tile's stored
//! rays ([`packet::Shared::rays`]); the closed-form, monotone and searched cells of one object
//! run in the same packets as the orthographic ones.

use std::mem::MaybeUninit;

use fbs_core::bound::QuadricBound;

use super::state::TileRender;
use crate::packet;
use crate::plan::Rect;
use crate::ray;

impl<B: QuadricBound> TileRender<'_, '_, B> {
    /// The packets of the perspective camera's rays, where the tile's cells take them: a
    /// one-object program (the scene's, or the one it reduces to here) and packets on this
    /// CPU.
    pub(super) fn persp_packets(&self) -> Option<packet::Simd> {
        let persp = self.tile.lazy.is_none() && !self.rays.is_orthographic();
        self.policy
            .simd
            .filter(|_| persp && self.policy.single.is_some())
    }

    /// Every pending ray of `r` over `[t0, t1]` in packets of the perspective camera's rays:
    /// the program is object `o`, `perts` its active perturbations here. With `search = None`
    /// the closed-form (no `perts`) or monotone solve, each lane over its own ray's segment
    /// within `[t0, t1]`; with `Some(level)` the rays' 1D searches, the perturbations those of
    /// level `level`: a packet's lanes then share one segment tree, so a ray whose segment is
    /// not the whole `[t0, t1]` (it enters or leaves the bounds inside the cell) is searched
    /// alone, as the scalar path does.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn packets_persp(
        &mut self,
        simd: packet::Simd,
        o: u32,
        perts: &[&fbs_core::FlatPert],
        r: &Rect,
        t0: f64,
        t1: f64,
        search: Option<usize>,
    ) {
        let scene = self.scene;
        let sink = self.out.sink;
        let rays = self.tile.stored;
        let obj = &scene.objects[o as usize];
        // Every ray starts at the eye.
        let Some(eye) = rays.first().map(|p| p.origin) else {
            return;
        };
        // The terms at the eye, once for the cell's packets (the perturbations' once for the
        // thread's tiles).
        let mut at_eye = [const { MaybeUninit::uninit() }; ray::ONE_OBJECT_MAX + 1];
        at_eye[0].write(packet::AtEye::new(&obj.base, eye));
        if !perts.is_empty() {
            let table = self.scratch.at_eye.table(scene, eye);
            for (slot, pt) in at_eye[1..].iter_mut().zip(perts) {
                slot.write(table.get(scene, eye, pt));
            }
        }
        // `perts` comes from `packet::perts_of`: at most `ONE_OBJECT_MAX`.
        assert!(perts.len() < at_eye.len());
        // SAFETY: the first 1 + perts.len() slots were written just above.
        let at_eye: &[packet::AtEye] =
            unsafe { std::slice::from_raw_parts(at_eye.as_ptr().cast(), 1 + perts.len()) };
        let shared = packet::Shared {
            base: &obj.base,
            perts,
            albedo: obj.color.to_array(),
            paint: packet::TermColors::of(scene),
            tmin: f64::NAN,
            entry_normal: [f64::NAN; 3],
            eps: self.eps,
            shader: &sink.shader,
            simd,
            split_root: self.policy.split_root(),
            rays: Some(rays),
            eye: at_eye,
        };
        if perts.is_empty() && search.is_none() {
            self.plain_persp(&shared, r, t0, t1);
            return;
        }
        let mut p = [packet::Packet::new(simd, eye[2], t0, t1); 2];
        // Every lane's origin is the eye.
        for pk in &mut p {
            pk.x.fill(eye[0]);
            pk.y.fill(eye[1]);
        }
        let mut res = [packet::Resolved::new(), packet::Resolved::new()];
        let mut cur = 0;
        // The current packet's lanes, kept in a register (see `TileRender::packets`).
        let (mut n, cap) = (0, p[0].cap);
        for row in r.r0..=r.r1 {
            for (i, fi, _) in self.open_pixels(r, row) {
                let ray = &rays[i as usize];
                // `TileRender::open_segment`'s segment `[t0.max(tmin), t1.min(tmax)]`
                // (`open_empty`).
                if open_empty(ray, t0, t1) {
                    continue;
                }
                if let Some(level) = search {
                    // The segment is not the whole `[t0, t1]`.
                    if ray.tmin > t0 || ray.tmax < t1 {
                        let ray = *ray;
                        let (s0, s1) = (t0.max(ray.tmin), t1.min(ray.tmax));
                        self.search_pixel(i as usize, &ray, s0, s1, level);
                        continue;
                    }
                }
                let pk = &mut p[cur];
                pk.idx[n] = i;
                pk.fi[n] = fi;
                n += 1;
                if n < cap {
                    continue;
                }
                pk.n = n;
                n = 0;
                if cur == 0 {
                    cur = 1;
                } else {
                    self.flush_pair(&shared, &mut p, &mut res, search);
                    cur = 0;
                }
            }
        }
        p[cur].n = n;
        if p[1].n > 0 {
            self.flush_pair(&shared, &mut p, &mut res, search);
        } else if p[0].n > 0 {
            self.flush(&shared, &mut p[0], &mut res[0], search);
        }
    }

    /// The closed-form cells of [`Self::packets_persp`] (`shared` without perturbations):
    /// every pending ray of `r` over `[t0, t1]` in packets, their hits shaded in the packets
    /// that solve them ([`packet::resolve_plain_persp`]) and written with their colours (the
    /// colours of the shading queue, lane for lane).
    fn plain_persp(&mut self, shared: &packet::Shared, r: &Rect, t0: f64, t1: f64) {
        let rays = self.tile.stored;
        let eye = rays[0].origin;
        let mut p = packet::Packet::new(shared.simd, eye[2], t0, t1);
        p.x.fill(eye[0]);
        p.y.fill(eye[1]);
        let mut res = packet::Resolved::new();
        let (mut n, cap) = (0, p.cap);
        for row in r.r0..=r.r1 {
            for (i, fi, _) in self.open_pixels(r, row) {
                if open_empty(&rays[i as usize], t0, t1) {
                    continue;
                }
                p.idx[n] = i;
                p.fi[n] = fi;
                n += 1;
                if n == cap {
                    p.n = n;
                    n = 0;
                    self.flush_plain_persp(shared, &mut p, &mut res);
                }
            }
        }
        p.n = n;
        if p.n > 0 {
            self.flush_plain_persp(shared, &mut p, &mut res);
        }
    }

    /// Solve a packet of [`Self::plain_persp`] and write its hits, colours included.
    fn flush_plain_persp(
        &mut self,
        shared: &packet::Shared,
        p: &mut packet::Packet,
        res: &mut packet::Resolved,
    ) {
        packet::count(shared, p, &mut self.counters);
        packet::resolve_plain_persp(shared.simd, shared, p, res);
        for k in 0..p.n {
            if res.hit >> k & 1 == 0 {
                continue;
            }
            let n = [res.n[0][k] as f32, res.n[1][k] as f32, res.n[2][k] as f32];
            self.out
                .sink
                .out
                .hit(p.fi[k], res.t[k] as f32, n, res.rgba[k]);
            self.open.bits.clear(p.idx[k] as usize);
            self.open.count -= 1;
            self.out.hits += 1;
        }
        p.n = 0;
    }
}

/// Whether an open ray's segment within `[t0, t1]`, `[t0.max(tmin), t1.min(tmax)]`, is empty:
/// for a live ray (`tmin <= tmax`, neither NaN) and `t0 <= t1` exactly where it leaves the
/// bounds before `t0` or enters them after `t1`, two comparisons instead of `max`, `min` and
/// one (a cell's depth range with `t0 > t1` holds no segment: every ray's is empty).
#[inline(always)]
fn open_empty(ray: &fbs_core::Ray, t0: f64, t1: f64) -> bool {
    debug_assert!(ray.is_live());
    ray.tmax < t0 || ray.tmin > t1 || t0 > t1
}

/// The perturbations' [`packet::AtEye`] (their values and gradients at the eye, from which
/// every ray starts), formed once per scene, eye and perturbation for all the cells of a
/// thread's tiles instead of once per cell: a table per scene (the scene's and the one with
/// every free form negated, which a tile's cells may alternate between), by perturbation
/// index, each entry formed where first asked for.
#[derive(Default)]
pub(crate) struct EyeTerms {
    slots: [EyeTable; 2],
    /// The slot to replace next.
    next: usize,
}

#[derive(Default)]
pub(super) struct EyeTable {
    /// The address of the scene's perturbations (0: none yet) and the eye's bits.
    perts: usize,
    eye: [u64; 3],
    at: Vec<Option<packet::AtEye>>,
}

impl EyeTerms {
    /// The table of `scene`'s perturbations at `eye`.
    #[inline]
    pub(super) fn table(
        &mut self,
        scene: &fbs_core::FlatScene,
        eye: fbs_core::glam::DVec3,
    ) -> &mut EyeTable {
        let base = scene.perts.as_ptr() as usize;
        let key = eye.to_array().map(f64::to_bits);
        let n = scene.perts.len();
        let found = self
            .slots
            .iter()
            .position(|t| t.perts == base && t.eye == key && t.at.len() == n);
        let k = match found {
            Some(k) => k,
            None => {
                let k = self.next;
                self.next = 1 - k;
                let t = &mut self.slots[k];
                (t.perts, t.eye) = (base, key);
                t.at.clear();
                t.at.resize(n, None);
                k
            }
        };
        &mut self.slots[k]
    }
}

impl EyeTable {
    /// [`packet::AtEye::new`] of perturbation `p` of `scene` (the table's) at `eye` (the
    /// table's): the same value.
    #[inline(always)]
    pub(super) fn get(
        &mut self,
        scene: &fbs_core::FlatScene,
        eye: fbs_core::glam::DVec3,
        p: &fbs_core::FlatPert,
    ) -> packet::AtEye {
        let base = scene.perts.as_ptr() as usize;
        let i = (p as *const fbs_core::FlatPert as usize).wrapping_sub(base)
            / std::mem::size_of::<fbs_core::FlatPert>();
        match self.at.get_mut(i) {
            Some(slot) if std::ptr::eq(&scene.perts[i], p) => {
                *slot.get_or_insert_with(|| packet::AtEye::new(&p.q, eye))
            }
            _ => packet::AtEye::new(&p.q, eye),
        }
    }
}
