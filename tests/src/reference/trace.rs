//! The exact set of ray parameters where the scene is solid, ray by ray.
//!
//! For one object along the ray `o + t d`, `t ∈ [tmin, tmax]`: the base quadric is the quadratic
//! `F(t)` and each perturbing quadric the quadratic `Q_i(t)` ([`fbs_core::Quadric::along`]). The
//! real roots of the `Q_i` cut the range into pieces on each of which the set of perturbations
//! with `Q_i > 0` is fixed, so `F'(t) = F(t) + Σ_{Q_i > 0} f_i Q_i(t)³` is one polynomial of
//! degree <= 6 there. Each piece's polynomial is expanded about the piece's midpoint (for
//! conditioning) and its roots isolated by [`Poly::roots_in`]; the sign between roots gives the
//! spans where `F' >= 0`. Objects then combine by the span operations of [`super::spans`],
//! following the scene's postfix program.

use fbs_core::{FlatScene, Op, Ray, RayQuadratic};

use super::poly::{Poly, MAX_DEGREE};
use super::spans::{self, Edge, Span};

/// The first point of the solid along a ray.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hit {
    /// Ray parameter.
    pub t: f64,
    /// What the solid's first span starts at: the bounds (the ray starts inside: the cut face)
    /// or an object's surface.
    pub edge: Edge,
}

#[derive(Clone, Copy, Debug)]
struct Support {
    lo: f64,
    hi: f64,
    q: RayQuadratic,
    f: f64,
}

/// Traces rays through one scene; holds scratch buffers only.
pub struct Tracer<'a> {
    scene: &'a FlatScene,
    supports: Vec<Support>,
    breaks: Vec<f64>,
}

/// The quadratic re-expanded about `m`: coefficients of `s` with `t = m + s`.
#[inline]
fn recentre(q: &RayQuadratic, m: f64) -> (f64, f64, f64) {
    (q.a, 2.0 * q.a * m + q.b, q.eval(m))
}

/// Call `emit(lo, hi)` for each open interval of `[tmin, tmax]` where `q(t) > 0`.
fn positive_parts(q: &RayQuadratic, tmin: f64, tmax: f64, mut emit: impl FnMut(f64, f64)) {
    let mut put = |lo: f64, hi: f64| {
        let (lo, hi) = (lo.max(tmin), hi.min(tmax));
        if lo < hi {
            emit(lo, hi);
        }
    };
    let (a, b, c) = (q.a, q.b, q.c);
    if a == 0.0 {
        if b == 0.0 {
            if c > 0.0 {
                put(tmin, tmax);
            }
        } else if b > 0.0 {
            put(-c / b, tmax);
        } else {
            put(tmin, -c / b);
        }
        return;
    }
    let disc = b * b - 4.0 * a * c;
    if disc <= 0.0 {
        if a > 0.0 {
            put(tmin, tmax);
        }
        return;
    }
    let k = -0.5 * (b + b.signum() * disc.sqrt());
    let (mut r1, mut r2) = (k / a, c / k);
    if r1 > r2 {
        std::mem::swap(&mut r1, &mut r2);
    }
    if a < 0.0 {
        put(r1, r2);
    } else {
        put(tmin, r1);
        put(r2, tmax);
    }
}

impl<'a> Tracer<'a> {
    /// A tracer for a scene.
    pub fn new(scene: &'a FlatScene) -> Self {
        Tracer {
            scene,
            supports: Vec::new(),
            breaks: Vec::new(),
        }
    }

    /// The scene.
    pub fn scene(&self) -> &'a FlatScene {
        self.scene
    }

    /// The spans of `[ray.tmin, ray.tmax]` where object `obj`'s free form is `>= 0`.
    pub fn object_spans(&mut self, obj: u32, ray: &Ray) -> Vec<Span> {
        let mut out = Vec::new();
        let (tmin, tmax) = (ray.tmin, ray.tmax);
        if tmin >= tmax || tmin.is_nan() || tmax.is_nan() {
            return out;
        }
        let scene = self.scene;
        let base = scene.objects[obj as usize].base.along(ray.origin, ray.dir);
        self.supports.clear();
        self.breaks.clear();
        self.breaks.push(tmin);
        self.breaks.push(tmax);
        for p in scene.object_perts(obj) {
            let q = p.q.along(ray.origin, ray.dir);
            let (supports, breaks) = (&mut self.supports, &mut self.breaks);
            positive_parts(&q, tmin, tmax, |lo, hi| {
                supports.push(Support { lo, hi, q, f: p.f });
                breaks.push(lo);
                breaks.push(hi);
            });
        }
        self.breaks.sort_unstable_by(|a, b| a.total_cmp(b));
        self.breaks.dedup();
        let surface = Edge::Surface {
            object: obj,
            negated: false,
        };
        let mut roots = [0.0; MAX_DEGREE + 2];
        for w in self.breaks.windows(2) {
            let (a, b) = (w[0], w[1]);
            let m = 0.5 * (a + b);
            let h = 0.5 * (b - a);
            let (qa, qb, qc) = recentre(&base, m);
            let mut p = Poly::quadratic(qa, qb, qc);
            for s in &self.supports {
                if s.lo <= a && b <= s.hi {
                    let (qa, qb, qc) = recentre(&s.q, m);
                    p.add_cube(s.f, qa, qb, qc);
                }
            }
            let edge_at = |t: f64| {
                if t == tmin || t == tmax {
                    Edge::Bound
                } else {
                    surface
                }
            };
            let c0 = p.c[0];
            let var = p.variation_bound(h);
            if c0 > var {
                spans::push_merged(
                    &mut out,
                    Span {
                        lo: a,
                        hi: b,
                        lo_edge: edge_at(a),
                        hi_edge: edge_at(b),
                    },
                );
                continue;
            }
            if c0 < -var {
                continue;
            }
            let n = p.roots_in(-h, h, &mut roots);
            let mut x0 = -h;
            for x1 in roots[..n].iter().copied().chain(std::iter::once(h)) {
                if x1 > x0 && p.eval(0.5 * (x0 + x1)) > 0.0 {
                    let (lo, lo_edge) = if x0 == -h {
                        (a, edge_at(a))
                    } else {
                        ((m + x0).clamp(a, b), surface)
                    };
                    let (hi, hi_edge) = if x1 == h {
                        (b, edge_at(b))
                    } else {
                        ((m + x1).clamp(a, b), surface)
                    };
                    if lo < hi {
                        spans::push_merged(
                            &mut out,
                            Span {
                                lo,
                                hi,
                                lo_edge,
                                hi_edge,
                            },
                        );
                    }
                }
                x0 = x0.max(x1);
            }
        }
        out
    }

    /// The spans of the ray's range where the scene (set operations applied) is solid.
    pub fn scene_spans(&mut self, ray: &Ray) -> Vec<Span> {
        let mut stack: Vec<Vec<Span>> = Vec::with_capacity(self.scene.stack_depth);
        for op in &self.scene.program {
            if let Op::Push(o) = *op {
                let s = self.object_spans(o, ray);
                stack.push(s);
                continue;
            }
            let b = stack.pop().expect("well-formed program");
            let a = stack.pop().expect("well-formed program");
            stack.push(match op {
                Op::Union => spans::union(&a, &b),
                Op::Intersect => spans::intersect(&a, &b),
                _ => spans::difference(&a, &b, ray.tmin, ray.tmax),
            });
        }
        stack.pop().unwrap_or_default()
    }

    /// The first hit along the ray, if any.
    pub fn first_hit(&mut self, ray: &Ray) -> Option<Hit> {
        self.scene_spans(ray).first().map(|s| Hit {
            t: s.lo,
            edge: s.lo_edge,
        })
    }
}
