//! Enclosures of the scene function over cells: the paper's Taylor bound, generalised.
//!
//! The paper tests a cell B(P, δ) by expanding f about the cell centre P and checking
//! `|f0| - Σ_h F_h δ^h >= 0` (then the cell cannot hold a zero). Here the same expansion gives a
//! two-sided enclosure `[lo, hi]` of the function over a box cell with centre P and half-widths
//! `h = (hx, hy, hz)`:
//!
//! - a quadric is exact at second order: `q(P + d) = q(P) + ∇q(P)·d + Σ a_ii d_i² + Σ a_ij d_i d_j`,
//!   so `q ∈ q(P) ± Σ|∂_i q| h_i + [Σ min(0, a_ii) h_i², Σ max(0, a_ii) h_i²] ± Σ |a_ij| h_i h_j`;
//! - a perturbation `f max(Q, 0)³` is bounded through the monotonicity of `s ↦ max(s, 0)³`:
//!   `[max(lo_Q, 0)³, max(hi_Q, 0)³]` times f. When `hi_Q < 0` the term is identically zero in
//!   the cell and drops out of it and of every cell inside it;
//! - set operations are monotone in both arguments, so `max`, `min` and `min(a, -b)` apply to
//!   the interval ends.
//!
//! The cell holds no surface point when `lo > 0` (all inside) or `hi < 0` (all outside). The
//! math, and how tight it is against plain interval arithmetic, is in docs/taylor-bound.md.
//! [`IntervalMethod`] is that plain interval arithmetic (the `interval` method and the
//! comparison).
//!
//! The files, each on one idea, in the order they build on each other: [`Interval`] and
//! [`Cell`] (`interval.rs`); one quadric over a cell or a segment (`quadric.rs`); polynomial
//! sums over a ray segment (`segment.rs`); first-order forms of an object over a cell
//! (`cellsum.rs`); the whole scene over a cell (`program.rs`).

mod cellsum;
mod interval;
mod program;
mod quadric;
mod segment;
#[cfg(test)]
mod tests;

pub use cellsum::{isotropic_slope_rest, CellSlopeSum, CellSum};
pub use interval::{Cell, Interval};
pub use program::{
    enclose_objects, enclose_program, enclose_program_with_slope, enclose_scene, pick_max,
    pick_min, slope_objects, ActiveList, Counters, ObjectSums,
};
pub use quadric::{
    cube_slope_bound, cube_slope_bound_root, is_minus_z, isotropic_line_max_z, isotropic_range,
    isotropic_range_line_max_z, isotropic_slope_minus_z, narrow_symmetric, quadratic_deriv_range,
    quadratic_taylor, quadric_interval, quadric_slope, quadric_slope_minus_z, quadric_taylor,
    quadric_taylor_paper, IntervalMethod, PaperTaylorMethod, QuadricBound, TaylorMethod,
};
pub use segment::{SegmentPoly, SegmentSum};
