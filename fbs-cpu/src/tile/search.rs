//! The 1D searches of a tile's small cells: every open ray of the cell searched along its
//! segment ([`crate::ray::search_segments`]), in packets where the tile's cells go through them.

use fbs_core::bound::QuadricBound;
use fbs_core::Ray;

use super::state::TileRender;
#[cfg(target_arch = "x86_64")]
use crate::packet;
use crate::plan::Rect;
use crate::ray;

impl<B: QuadricBound> TileRender<'_, '_, B> {
    /// [`Self::search_rays`], in packets where the tile's cells go through packets (with the
    /// Taylor method): the rays of a packet search one segment tree together
    /// ([`packet::search`]); a ray still undecided at epsilon goes on alone (the same frames
    /// and counters as one by one). With `ray_slopes`, a ray along which F is monotone by
    /// its terms' own slopes ([`ray::monotone_along`]) is decided without the search, in
    /// packets and alone alike.
    pub(super) fn search_cell(
        &mut self,
        r: &Rect,
        t0: f64,
        t1: f64,
        level: usize,
        ray_slopes: bool,
    ) {
        self.scratch.search.ray_slopes = ray_slopes;
        #[cfg(target_arch = "x86_64")]
        for ps in &mut self.scratch.packet_search {
            ps.ray_slopes = ray_slopes;
        }
        self.search_cell_rays(r, t0, t1, level);
        self.scratch.search.ray_slopes = false;
        #[cfg(target_arch = "x86_64")]
        for ps in &mut self.scratch.packet_search {
            ps.ray_slopes = false;
        }
    }

    /// [`Self::search_cell`] once the flags are set.
    fn search_cell_rays(&mut self, r: &Rect, t0: f64, t1: f64, level: usize) {
        #[cfg(target_arch = "x86_64")]
        if let (Some(o), Some((u, simd)), true) = (
            self.policy.single,
            self.policy.uniform,
            B::COMBINED_SEGMENTS,
        ) {
            let scene = self.scene;
            let mut buf = [const { std::mem::MaybeUninit::uninit() }; ray::ONE_OBJECT_MAX];
            if let Some(perts) = packet::perts_of(scene, o, &self.scratch.levels[level], &mut buf) {
                self.packets(simd, o, &u, perts, r, t0, t1, Some(level));
                return;
            }
        }
        #[cfg(target_arch = "x86_64")]
        if let (Some(o), Some(simd), true) = (
            self.policy.single,
            self.persp_packets(),
            B::COMBINED_SEGMENTS,
        ) {
            let scene = self.scene;
            let mut buf = [const { std::mem::MaybeUninit::uninit() }; ray::ONE_OBJECT_MAX];
            if let Some(perts) = packet::perts_of(scene, o, &self.scratch.levels[level], &mut buf) {
                self.packets_persp(simd, o, perts, r, t0, t1, Some(level));
                return;
            }
        }
        self.search_rays(r, t0, t1, level);
    }

    /// The 1D search of every pending ray of `r` over its segment within `[t0, t1]`.
    pub(super) fn search_rays(&mut self, r: &Rect, t0: f64, t1: f64, level: usize) {
        for row in r.r0..=r.r1 {
            for col in r.c0..=r.c1 {
                let i = self.tile.index(row, col);
                if let Some((ray, s0, s1)) = self.open_segment(i, t0, t1) {
                    self.search_pixel(i, &ray, s0, s1, level);
                }
            }
        }
    }

    /// The 1D search ([`ray::search_segments`]) of pixel `i` of the tile (its ray `ray`) over
    /// `[s0, s1]` with the perturbations of level `level`; a hit is resolved.
    pub(super) fn search_pixel(&mut self, i: usize, ray: &Ray, s0: f64, s1: f64, level: usize) {
        if self.scratch.search.ray_slopes
            && self.policy.split_root()
            && B::COMBINED_SEGMENTS
            && self.monotone_pixel(i, ray, s0, s1, level)
        {
            return;
        }
        if self.policy.split_root() && s1 - s0 > self.eps {
            let tm = 0.5 * (s0 + s1);
            self.search_pixel_from(i, ray, &[(tm, s1), (s0, tm)], level);
        } else {
            self.search_pixel_from(i, ray, &[(s0, s1)], level);
        }
    }

    /// Where the tile's searches run in packets (with or without them): a ray of one object
    /// whose F is monotone over `[s0, s1]` by [`ray::monotone_along`] is decided there as the
    /// search decides a monotone segment (one segment counted), as the packets' lanes are
    /// (`packet::search`); false where the search is still to be made.
    fn monotone_pixel(&mut self, i: usize, ray: &Ray, s0: f64, s1: f64, level: usize) -> bool {
        let Some(o) = self.policy.single else {
            return false;
        };
        let sc = &mut *self.scratch;
        let active = &sc.levels[level];
        let (scene, eps) = (self.scene, self.eps);
        if !sc.one.load(scene, o, ray, active) {
            return false;
        }
        let terms = &sc.one;
        let (base, perts) = terms.terms();
        if !ray::monotone_along(base, perts, s0, s1) {
            return false;
        }
        self.counters.cells += 1;
        self.counters.terms += terms.count();
        let Some(t) = terms.monotone_root(s0, s1, eps) else {
            return true;
        };
        let program = self.policy.program(scene);
        let h = crate::hit::hit_at(scene, program, ray, t, active, sc.terms.vals());
        self.resolve(i, &h);
        true
    }

    /// [`Self::search_pixel`] from the pending segments `segs` (the last searched first; see
    /// [`ray::search_segments`]).
    pub(super) fn search_pixel_from(
        &mut self,
        i: usize,
        ray: &Ray,
        segs: &[(f64, f64)],
        level: usize,
    ) {
        let sc = &mut *self.scratch;
        let active = &sc.levels[level];
        let (scene, eps, counters) = (self.scene, self.eps, &mut self.counters);
        // The scene's program, or the one object it reduces to here.
        let program = self.policy.program(scene);
        // One object with few perturbations: the terms on the stack.
        let mut terms = match self.policy.single {
            Some(o) if sc.one.load(scene, o, ray, active) => ray::AnyTerms::One(&mut sc.one),
            _ => {
                sc.terms.load(scene, ray, active);
                ray::AnyTerms::Program(ray::WithProgram {
                    terms: &mut sc.terms,
                    program,
                })
            }
        };
        let hit = ray::search_segments::<B, _>(
            scene,
            program,
            ray,
            &mut terms,
            active,
            segs,
            eps,
            counters,
            &mut sc.search,
        );
        if let Some(h) = hit {
            self.resolve(i, &h);
        }
    }
}
