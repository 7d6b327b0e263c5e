//! The packets' entry points: each picks the kernel compiled for the packet's width and calls
//! it.

use super::closed::{plain_avx2, plain_avx512};
use super::lanes::{Packet, Resolved, Shared};
use super::monotone::{monotone2_avx2, monotone2_avx512, monotone_avx2, monotone_avx512};
use super::search::{search2_avx2, search2_avx512, search_avx2, search_avx512, PacketSearch};
use super::width::{Kind, Simd};
use crate::ray::ONE_OBJECT_MAX;

/// The rays' 1D searches in a packet ([`super::search::search_n`]): the hits in `out` (lanes below
/// `p.n`), the rays handed to the scalar search in `sc.handed`; returns the segments enclosed
/// for the lanes. The packet was made for `simd`.
#[inline]
pub(crate) fn search(
    simd: Simd,
    shared: &Shared,
    p: &mut Packet,
    out: &mut Resolved,
    sc: &mut PacketSearch,
) -> u64 {
    debug_assert!(p.n > 0 && shared.perts.len() <= ONE_OBJECT_MAX && p.cap == simd.lanes());
    p.pad();
    // SAFETY: a `Simd` is made only for a width the CPU runs (`Simd::new`).
    unsafe {
        if shared.rays.is_some() {
            return persp::search(simd, shared, p, out, sc);
        }
        match simd.kind() {
            Kind::Avx512 => search_avx512::<false>(shared, p, out, sc),
            Kind::Avx2 => search_avx2::<false>(shared, p, out, sc),
        }
    }
}

/// [`search`] of two packets of one surface at once ([`super::search::search_n`]): the same results as one
/// after the other.
#[inline]
pub(crate) fn search_pair(
    simd: Simd,
    shared: &Shared,
    p: [&mut Packet; 2],
    out: [&mut Resolved; 2],
    sc: [&mut PacketSearch; 2],
) -> [u64; 2] {
    let [p0, p1] = p;
    debug_assert!(p0.n > 0 && p1.n > 0 && shared.perts.len() <= ONE_OBJECT_MAX);
    debug_assert!(p0.cap == simd.lanes() && p1.cap == simd.lanes());
    p0.pad();
    p1.pad();
    // SAFETY: a `Simd` is made only for a width the CPU runs (`Simd::new`).
    unsafe {
        if shared.rays.is_some() {
            return persp::search2(simd, shared, [p0, p1], out, sc);
        }
        match simd.kind() {
            Kind::Avx512 => search2_avx512::<false>(shared, [p0, p1], out, sc),
            Kind::Avx2 => search2_avx2::<false>(shared, [p0, p1], out, sc),
        }
    }
}

/// Resolve a packet: the closed-form root when `shared` has no perturbation, otherwise the
/// monotone solve. The packet's unused lanes are padded; `out` holds one result per lane.
/// The packet was made for `simd`.
#[inline]
pub(crate) fn resolve(simd: Simd, shared: &Shared, p: &mut Packet, out: &mut Resolved) {
    debug_assert!(p.n > 0 && shared.perts.len() <= ONE_OBJECT_MAX && p.cap == simd.lanes());
    p.pad();
    let plain = shared.perts.is_empty();
    // SAFETY: a `Simd` is made only for a width the CPU runs (`Simd::new`).
    unsafe {
        if shared.rays.is_some() {
            return persp::resolve(simd, plain, shared, p, out);
        }
        match (simd.kind(), plain) {
            (Kind::Avx512, true) => plain_avx512::<false>(shared, p, out),
            (Kind::Avx512, false) => monotone_avx512::<false>(shared, p, out),
            (Kind::Avx2, true) => plain_avx2::<false>(shared, p, out),
            (Kind::Avx2, false) => monotone_avx2::<false>(shared, p, out),
        }
    }
}

/// [`resolve`] of two packets of one surface: the monotone solves of both at once
/// ([`super::monotone::monotone_n`]); the same results as one after the other.
#[inline]
pub(crate) fn resolve_pair(
    simd: Simd,
    shared: &Shared,
    p: [&mut Packet; 2],
    out: [&mut Resolved; 2],
) {
    let [p0, p1] = p;
    let [o0, o1] = out;
    if shared.perts.is_empty() {
        resolve(simd, shared, p0, o0);
        resolve(simd, shared, p1, o1);
        return;
    }
    debug_assert!(shared.perts.len() <= ONE_OBJECT_MAX);
    debug_assert!(p0.cap == simd.lanes() && p1.cap == simd.lanes());
    p0.pad();
    p1.pad();
    // SAFETY: a `Simd` is made only for a width the CPU runs (`Simd::new`).
    unsafe {
        if shared.rays.is_some() {
            return persp::monotone2(simd, shared, [p0, p1], [o0, o1]);
        }
        match simd.kind() {
            Kind::Avx512 => monotone2_avx512::<false>(shared, [p0, p1], [o0, o1]),
            Kind::Avx2 => monotone2_avx2::<false>(shared, [p0, p1], [o0, o1]),
        }
    }
}

/// The kernels of the perspective camera's packets (`P = true`), apart from the orthographic
/// entry points so that those stay as small as they were (and inline where they did).
mod persp {
    use super::*;

    /// [`super::search`] of the perspective camera's rays.
    /// # Safety
    /// `simd` is a width the CPU runs.
    #[inline(never)]
    pub(super) unsafe fn search(
        simd: Simd,
        shared: &Shared,
        p: &mut Packet,
        out: &mut Resolved,
        sc: &mut PacketSearch,
    ) -> u64 {
        // SAFETY: the caller's.
        unsafe {
            match simd.kind() {
                Kind::Avx512 => search_avx512::<true>(shared, p, out, sc),
                Kind::Avx2 => search_avx2::<true>(shared, p, out, sc),
            }
        }
    }

    /// [`super::search_pair`] of the perspective camera's rays.
    /// # Safety
    /// `simd` is a width the CPU runs.
    #[inline(never)]
    pub(super) unsafe fn search2(
        simd: Simd,
        shared: &Shared,
        p: [&mut Packet; 2],
        out: [&mut Resolved; 2],
        sc: [&mut PacketSearch; 2],
    ) -> [u64; 2] {
        let [p0, p1] = p;
        // SAFETY: the caller's.
        unsafe {
            match simd.kind() {
                Kind::Avx512 => search2_avx512::<true>(shared, [p0, p1], out, sc),
                Kind::Avx2 => search2_avx2::<true>(shared, [p0, p1], out, sc),
            }
        }
    }

    /// [`super::resolve`] of the perspective camera's rays (`plain`: no perturbation).
    /// # Safety
    /// `simd` is a width the CPU runs.
    #[inline(never)]
    pub(super) unsafe fn resolve(
        simd: Simd,
        plain: bool,
        shared: &Shared,
        p: &mut Packet,
        out: &mut Resolved,
    ) {
        // SAFETY: the caller's.
        unsafe {
            match (simd.kind(), plain) {
                (Kind::Avx512, true) => plain_avx512::<true>(shared, p, out),
                (Kind::Avx512, false) => monotone_avx512::<true>(shared, p, out),
                (Kind::Avx2, true) => plain_avx2::<true>(shared, p, out),
                (Kind::Avx2, false) => monotone_avx2::<true>(shared, p, out),
            }
        }
    }

    /// [`super::resolve_pair`] of the perspective camera's rays.
    /// # Safety
    /// `simd` is a width the CPU runs.
    #[inline(never)]
    pub(super) unsafe fn monotone2(
        simd: Simd,
        shared: &Shared,
        p: [&mut Packet; 2],
        out: [&mut Resolved; 2],
    ) {
        let [p0, p1] = p;
        // SAFETY: the caller's.
        unsafe {
            match simd.kind() {
                Kind::Avx512 => monotone2_avx512::<true>(shared, [p0, p1], out),
                Kind::Avx2 => monotone2_avx2::<true>(shared, [p0, p1], out),
            }
        }
    }
}
