//! Sets of ray parameters as sorted lists of closed spans, with the set operations of the scene's
//! postfix program. Every span end remembers what bounds it: the ray's range (the scene bounds)
//! or the surface of one object (negated when it entered as the subtrahend of a difference), so
//! the first hit knows its active operand without re-evaluating the scene near an edge.

/// What makes a span end.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Edge {
    /// The ray's range `[tmin, tmax]` (the scene bounds).
    Bound,
    /// The surface of an object.
    Surface {
        /// The object (index into `FlatScene::objects`).
        object: u32,
        /// Whether the object's function enters negated (the subtrahend of a difference).
        negated: bool,
    },
}

impl Edge {
    fn negate(self) -> Edge {
        match self {
            Edge::Bound => Edge::Bound,
            Edge::Surface { object, negated } => Edge::Surface {
                object,
                negated: !negated,
            },
        }
    }
}

/// A closed span `[lo, hi]` of the ray parameter, `lo < hi`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Span {
    /// Start.
    pub lo: f64,
    /// End.
    pub hi: f64,
    /// What bounds the start.
    pub lo_edge: Edge,
    /// What bounds the end.
    pub hi_edge: Edge,
}

/// Append a span to a sorted list, merging it with the last one when they touch or overlap.
pub fn push_merged(list: &mut Vec<Span>, s: Span) {
    if let Some(last) = list.last_mut() {
        if s.lo <= last.hi {
            if s.hi > last.hi {
                last.hi = s.hi;
                last.hi_edge = s.hi_edge;
            }
            return;
        }
    }
    list.push(s);
}

/// `a ∪ b`.
pub fn union(a: &[Span], b: &[Span]) -> Vec<Span> {
    let mut out = Vec::with_capacity(a.len() + b.len());
    let (mut i, mut j) = (0, 0);
    while i < a.len() || j < b.len() {
        let s = if j == b.len() || (i < a.len() && a[i].lo <= b[j].lo) {
            i += 1;
            a[i - 1]
        } else {
            j += 1;
            b[j - 1]
        };
        push_merged(&mut out, s);
    }
    out
}

/// `a ∩ b` (spans that shrink to a point are dropped).
pub fn intersect(a: &[Span], b: &[Span]) -> Vec<Span> {
    let mut out = Vec::new();
    let (mut i, mut j) = (0, 0);
    while i < a.len() && j < b.len() {
        let (x, y) = (&a[i], &b[j]);
        let (lo, lo_edge) = if x.lo >= y.lo {
            (x.lo, x.lo_edge)
        } else {
            (y.lo, y.lo_edge)
        };
        let (hi, hi_edge) = if x.hi <= y.hi {
            (x.hi, x.hi_edge)
        } else {
            (y.hi, y.hi_edge)
        };
        if lo < hi {
            out.push(Span {
                lo,
                hi,
                lo_edge,
                hi_edge,
            });
        }
        if x.hi <= y.hi {
            i += 1;
        } else {
            j += 1;
        }
    }
    out
}

/// The closure of the complement of `a` in `[tmin, tmax]`; surface ends flip to negated.
pub fn complement(a: &[Span], tmin: f64, tmax: f64) -> Vec<Span> {
    let mut out = Vec::with_capacity(a.len() + 1);
    let mut lo = tmin;
    let mut lo_edge = Edge::Bound;
    for s in a {
        if s.lo > lo {
            out.push(Span {
                lo,
                hi: s.lo,
                lo_edge,
                hi_edge: s.lo_edge.negate(),
            });
        }
        lo = s.hi;
        lo_edge = s.hi_edge.negate();
    }
    if tmax > lo {
        out.push(Span {
            lo,
            hi: tmax,
            lo_edge,
            hi_edge: Edge::Bound,
        });
    }
    out
}

/// `a \ b`, the set where `min(f_a, -f_b) >= 0`.
pub fn difference(a: &[Span], b: &[Span], tmin: f64, tmax: f64) -> Vec<Span> {
    intersect(a, &complement(b, tmin, tmax))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn s(lo: f64, hi: f64, o: u32) -> Span {
        let e = Edge::Surface {
            object: o,
            negated: false,
        };
        Span {
            lo,
            hi,
            lo_edge: e,
            hi_edge: e,
        }
    }

    #[test]
    fn operations() {
        let a = vec![s(0.1, 0.5, 0), s(0.8, 1.2, 0)];
        let b = vec![s(0.4, 0.9, 1)];
        let u = union(&a, &b);
        assert_eq!(u.len(), 1);
        assert_eq!((u[0].lo, u[0].hi), (0.1, 1.2));
        let i = intersect(&a, &b);
        assert_eq!(i.len(), 2);
        assert_eq!((i[0].lo, i[0].hi, i[1].lo, i[1].hi), (0.4, 0.5, 0.8, 0.9));
        assert_eq!(
            i[0].lo_edge,
            Edge::Surface {
                object: 1,
                negated: false
            }
        );
        let d = difference(&a, &b, 0.0, 2.0);
        assert_eq!(d.len(), 2);
        assert_eq!((d[0].lo, d[0].hi, d[1].lo, d[1].hi), (0.1, 0.4, 0.9, 1.2));
        assert_eq!(
            d[0].hi_edge,
            Edge::Surface {
                object: 1,
                negated: true
            }
        );
        assert_eq!(
            d[1].lo_edge,
            Edge::Surface {
                object: 1,
                negated: true
            }
        );
        let c = complement(&[], 0.0, 2.0);
        assert_eq!(c.len(), 1);
        assert_eq!(c[0].lo_edge, Edge::Bound);
    }
}
