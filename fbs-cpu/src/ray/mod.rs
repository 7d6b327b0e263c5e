//! The 1D search along one ray: every quadric is an exact quadratic in t there.
//!
//! A segment `[a, b]` is enclosed with the 1D Taylor bound about its centre: with the Taylor
//! method the base quadric and every perturbation whose Q is positive over the whole segment
//! are one polynomial of degree 6 in `t - tc`, bounded as one (cancelling bumps and dents
//! cancel in it), and only the perturbations whose support ends inside the segment are
//! enclosed one by one ([`fbs_core::bound::SegmentSum`]). Negative: no
//! surface, skip. Positive: the ray is inside from `a` on, hit at `a`. Otherwise, if the
//! derivative enclosure excludes zero the function is monotone on the segment, so the signs
//! at the two ends decide: a sign change is a single simple root, refined by safeguarded
//! Newton; no sign change, no root. If not monotone, bisect, front half first. At the depth
//! precision epsilon a segment that is still ambiguous and shows no sign change at its ends and
//! centre is a "possible surface": it is reported as a hit at its highest sample when F has a
//! local maximum along the ray in the segment (F' >= 0 at its start, <= 0 at its end) and the
//! first-order distance estimate `|F| / |∇F|` there is within epsilon (a tangency, or a pair of
//! roots closer than epsilon); otherwise it is dropped (the enclosure was only loose there).
//! Before that, the mean-value bound of F on each half (the samples and the segment's
//! derivative enclosure) may prove F < 0 there: a ray that passes within epsilon of a surface
//! without meeting it is then no hit.

pub(crate) mod csg;
mod search;
mod terms;

pub use search::{monotone_along, search_segments, SearchScratch};
pub use terms::{along_ortho, AnyTerms, OneObject, RayTerms, WithProgram, ONE_OBJECT_MAX};
