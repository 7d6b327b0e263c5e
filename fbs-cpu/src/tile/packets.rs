//! A tile's cells in ray packets ([`crate::packet`]): the open rays of a cell gathered into
//! packets of the CPU's width, resolved or searched two at a time, their hits written.

use fbs_core::bound::QuadricBound;
use fbs_core::Ray;

use super::state::{write_lane, TileRender};
use crate::packet;
use crate::plan::Rect;

impl<B: QuadricBound> TileRender<'_, '_, B> {
    /// Every pending ray of `r` over `[t0, t1]` in packets ([`packet`]): the tile's rays are
    /// the orthographic `u` but for their origins, the program is object `o`, `perts` its
    /// active perturbations here. With `search = None` the closed-form (no `perts`) or
    /// monotone solve; with `Some(level)` the rays' 1D searches, the perturbations those of
    /// level `level`.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn packets(
        &mut self,
        simd: packet::Simd,
        o: u32,
        u: &Ray,
        perts: &[&fbs_core::FlatPert],
        r: &Rect,
        t0: f64,
        t1: f64,
        search: Option<usize>,
    ) {
        let scene = self.scene;
        let sink = self.out.sink;
        let obj = &scene.objects[o as usize];
        let shared = packet::Shared {
            base: &obj.base,
            perts,
            albedo: obj.color.to_array(),
            paint: packet::TermColors::of(scene),
            tmin: u.tmin,
            entry_normal: u.entry_normal.to_array(),
            eps: self.eps,
            shader: &sink.shader,
            simd,
            split_root: self.policy.split_root(),
            rays: None,
            eye: &[],
        };
        // The rays are parallel and enter and leave the bounds together: one segment.
        let (s0, s1) = (t0.max(u.tmin), t1.min(u.tmax));
        if s0 > s1 {
            return;
        }
        // Packets are resolved or searched two at a time (`packet::resolve_pair`,
        // `packet::search_pair`): a full packet waits for the next one, and two monotone or
        // searched packets are solved together (closed-form ones one after the other).
        let mut p = [packet::Packet::new(simd, u.origin[2], s0, s1); 2];
        let mut res = [packet::Resolved::new(), packet::Resolved::new()];
        let mut cur = 0;
        // The current packet's lanes, kept in a register (`Packet::push` would store and
        // reload its count for every ray: a chain through memory).
        let (mut n, cap) = (0, p[0].cap);
        for row in r.r0..=r.r1 {
            // The open pixels of the row, in column order.
            for (i, fi, col) in self.open_pixels(r, row) {
                let ray = self.tile.ray_at(i as usize, row, col);
                let pk = &mut p[cur];
                pk.idx[n] = i;
                pk.fi[n] = fi;
                pk.x[n] = ray.origin[0];
                pk.y[n] = ray.origin[1];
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

    /// Resolve (`search`: see [`Self::packets`]) two packets together (the first full) and
    /// write their hits into the frame, the first packet's before the second's (as
    /// [`Self::flush`] one after the other).
    pub(super) fn flush_pair(
        &mut self,
        shared: &packet::Shared,
        p: &mut [packet::Packet; 2],
        res: &mut [packet::Resolved; 2],
        search: Option<usize>,
    ) {
        if let Some(level) = search {
            self.flush_search_pair(shared, p, res, level);
            return;
        }
        let [p0, p1] = p;
        let [r0, r1] = res;
        packet::count(shared, p0, &mut self.counters);
        packet::count(shared, p1, &mut self.counters);
        packet::resolve_pair(shared.simd, shared, [p0, p1], [r0, r1]);
        for (p, r) in p.iter_mut().zip(res.iter()) {
            self.write_hits(shared, p, r);
            p.n = 0;
        }
    }

    /// Resolve a packet (`search`: see [`Self::packets`]) and write its hits into the frame.
    pub(super) fn flush(
        &mut self,
        shared: &packet::Shared,
        p: &mut packet::Packet,
        res: &mut packet::Resolved,
        search: Option<usize>,
    ) {
        if let Some(level) = search {
            self.flush_search(shared, p, res, level);
            return;
        }
        packet::count(shared, p, &mut self.counters);
        packet::resolve(shared.simd, shared, p, res);
        self.write_hits(shared, p, res);
        p.n = 0;
    }

    /// Write the hits of a resolved packet into the frame (their colours the packet's, or
    /// through the queue).
    pub(super) fn write_hits(
        &mut self,
        shared: &packet::Shared,
        p: &packet::Packet,
        res: &packet::Resolved,
    ) {
        // The packet's colours came with it (`packet::Resolved::shaded`, either camera):
        // written with the hits.
        if res.shaded {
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
            return;
        }
        if let Some(rays) = shared.rays {
            self.write_hits_persp(shared, rays, p, res);
            return;
        }
        for k in 0..p.n {
            if res.hit >> k & 1 == 0 {
                continue;
            }
            let queue = self
                .out
                .queue
                .as_mut()
                .expect("packets shade through the queue");
            let albedo = lane_albedo(shared, res, k);
            write_lane(self.out.sink, queue, albedo, [0.0, 0.0, -1.0], p, res, k);
            self.open.bits.clear(p.idx[k] as usize);
            self.open.count -= 1;
            self.out.hits += 1;
        }
    }

    /// [`Self::write_hits`] of the perspective camera's rays (`rays`: the tile's).
    fn write_hits_persp(
        &mut self,
        shared: &packet::Shared,
        rays: &[fbs_core::Ray],
        p: &packet::Packet,
        res: &packet::Resolved,
    ) {
        for k in 0..p.n {
            if res.hit >> k & 1 == 0 {
                continue;
            }
            let ray = &rays[p.idx[k] as usize];
            let albedo = lane_albedo(shared, res, k);
            let queue = self
                .out
                .queue
                .as_mut()
                .expect("packets shade through the queue");
            write_lane(self.out.sink, queue, albedo, ray.dir.to_array(), p, res, k);
            self.open.bits.clear(p.idx[k] as usize);
            self.open.count -= 1;
            self.out.hits += 1;
        }
    }

    /// The 1D searches of a packet's rays ([`packet::search`]): its hits written into the
    /// frame, the rays it hands over searched one by one from where it left them.
    pub(super) fn flush_search(
        &mut self,
        shared: &packet::Shared,
        p: &mut packet::Packet,
        res: &mut packet::Resolved,
        level: usize,
    ) {
        let mut ps = std::mem::take(&mut self.scratch.packet_search[0]);
        let visits = packet::search(shared.simd, shared, p, res, &mut ps);
        self.searched(shared, p, res, &ps, visits, level);
        self.scratch.packet_search[0] = ps;
    }

    /// [`Self::flush_search`] of two packets searched together ([`packet::search_pair`]), the
    /// first packet's hits and handed rays before the second's.
    pub(super) fn flush_search_pair(
        &mut self,
        shared: &packet::Shared,
        p: &mut [packet::Packet; 2],
        res: &mut [packet::Resolved; 2],
        level: usize,
    ) {
        let [mut ps0, mut ps1] = std::mem::take(&mut self.scratch.packet_search);
        let [p0, p1] = p;
        let [r0, r1] = res;
        let [v0, v1] = packet::search_pair(
            shared.simd,
            shared,
            [p0, p1],
            [r0, r1],
            [&mut ps0, &mut ps1],
        );
        self.searched(shared, p0, r0, &ps0, v0, level);
        self.searched(shared, p1, r1, &ps1, v1, level);
        self.scratch.packet_search = [ps0, ps1];
    }

    /// A searched packet: its segments counted, its hits written, the rays it handed over
    /// searched one by one from where it left them.
    pub(super) fn searched(
        &mut self,
        shared: &packet::Shared,
        p: &mut packet::Packet,
        res: &packet::Resolved,
        ps: &packet::PacketSearch,
        visits: u64,
        level: usize,
    ) {
        self.counters.cells += visits;
        self.counters.terms += visits * (1 + shared.perts.len() as u64);
        self.write_hits(shared, p, res);
        for &(k, start, end) in &ps.handed {
            let i = p.idx[k] as usize;
            let ray = self.tile.ray(i);
            self.search_pixel_from(i, &ray, &ps.segs[start..end], level);
        }
        p.n = 0;
    }
}

/// The albedo of lane k's hit: the object's colour, or with per-term colours the packet's
/// blend at the hit ([`packet::Resolved::albedo`]).
#[inline(always)]
fn lane_albedo(shared: &packet::Shared, res: &packet::Resolved, k: usize) -> [f64; 3] {
    match shared.paint {
        None => shared.albedo,
        Some(_) => [res.albedo[0][k], res.albedo[1][k], res.albedo[2][k]],
    }
}
