//! Ray packets: the per-pixel work of one-object cells, 4 or 8 rays at a time, under either
//! camera.
//!
//! Most pixels of a one-object scene end in one of two cells:
//! a cell where no perturbation is active (the base quadric alone: a closed-form root) or a
//! cell where F is proven monotone along every ray (a sign test at the two ends and a
//! safeguarded Newton refinement). Both do the same arithmetic on every ray of the cell — the
//! same terms, the same constants, only the rays differ — so the rays are grouped into
//! packets and every step (the quadratics along the rays, the root, Newton's iterations, the
//! gradient and normal, the shading and the sRGB table) runs over the packet's lanes with
//! vector instructions. The steps are written once, generic over [`wide::Wide`] (selects instead of
//! branches), and compiled for AVX2 registers of four f64 ([`v4`]) and AVX-512 registers of
//! eight ([`v8`]) in functions with those target features, picked at run time ([`Packets::best`],
//! [`crate::Packets`]). The module exists on x86-64 only; elsewhere, and on CPUs without
//! AVX2, the same cells take the scalar path.
//!
//! Every lane does exactly the operations of the scalar path, in the same order
//! ([`crate::roots::first_nonnegative`], [`crate::ray::OneObject::eval`],
//! [`crate::roots::refine_with`], [`crate::hit::hit_at`], the shading of [`crate::shade::Shader`]):
//! the frames are bit-identical at every width (`tests/packets.rs`).
//!
//! A packet's Newton refinement is one chain of dependent steps (the terms' sum, a division,
//! the next point), which keeps few of the core's units busy; so a cell's monotone packets, and
//! its searched packets, are solved two at a time ([`resolve_pair`], [`search_pair`]), their
//! iterations interleaved, each with the operations it has alone.
//!
//! Under the orthographic camera the rays are parallel: a packet carries the x and y of their
//! origins, and the terms take their -z forms. Under the perspective camera every ray starts
//! at the eye: a packet's lanes read their directions, segments and entry faces from the
//! tile's rays ([`Shared::rays`]) and the terms are [`fbs_core::Quadric::along`] lane by lane;
//! the searches' packets hold rays whose segments are the cell's whole depth range (one
//! segment tree), the others are searched alone.

#[cfg(target_arch = "x86_64")]
mod closed;
#[cfg(target_arch = "x86_64")]
mod csg;
#[cfg(target_arch = "x86_64")]
mod dispatch;
#[cfg(target_arch = "x86_64")]
mod hits;
#[cfg(target_arch = "x86_64")]
mod lanes;
#[cfg(target_arch = "x86_64")]
mod monotone;
#[cfg(target_arch = "x86_64")]
mod pslope;
#[cfg(target_arch = "x86_64")]
mod raygen;
#[cfg(target_arch = "x86_64")]
mod search;
#[cfg(target_arch = "x86_64")]
mod terms;
#[cfg(target_arch = "x86_64")]
mod v4;
#[cfg(target_arch = "x86_64")]
mod v8;
#[cfg(target_arch = "x86_64")]
mod wide;
mod width;

#[cfg(target_arch = "x86_64")]
pub(crate) use closed::{plain_tile_persp, resolve_plain_persp, PlainCount};
#[cfg(target_arch = "x86_64")]
pub(crate) use csg::{csg_tile_persp, operands_at_eye, resolve_csg, CsgShared};
#[cfg(target_arch = "x86_64")]
pub(crate) use dispatch::{resolve, resolve_pair, search, search_pair};
#[cfg(target_arch = "x86_64")]
pub(crate) use hits::ShadeQueue;
#[cfg(target_arch = "x86_64")]
pub(crate) use lanes::{count, perts_of, Packet, Resolved, Shared, TermColors};
#[cfg(target_arch = "x86_64")]
pub(crate) use pslope::{fan_sum, fan_terms, Fan, FanSum};
#[cfg(target_arch = "x86_64")]
pub(crate) use raygen::{perspective_rays, PerspRays};
#[cfg(target_arch = "x86_64")]
pub(crate) use search::PacketSearch;
#[cfg(target_arch = "x86_64")]
pub(crate) use terms::AtEye;
pub use width::Packets;
#[cfg(target_arch = "x86_64")]
pub(crate) use width::Simd;
