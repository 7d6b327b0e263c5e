//! The closed form of a set-operation program of several operands along one ray, where no
//! perturbation is active: every operand is its object's base quadric, an exact quadratic in
//! t, so F changes sign only at those quadratics' roots. The first point of a segment
//! `[s0, s1]` with F >= 0 is `s0` if F is >= 0 there, else the first root r in the segment
//! after which F is >= 0: F's sign is constant between two consecutive roots (of any
//! operands), so it is read at the midpoint between r and the next root (or `s1`). A ray of
//! `n` operands has at most `2n` roots.
//!
//! The packets ([`crate::packet`]'s `csg.rs`) do these operations lane by lane, in this order,
//! so the frames are the same bits with and without them.

use fbs_core::glam::DVec3;
use fbs_core::{FlatScene, Op, Ray, RayQuadratic};

use super::terms::select_op;
use crate::hit::Hit;

/// The most operands (pushes of the program) a program solved in closed form has; a longer
/// program takes the cell recursion's general path.
pub const CLOSED_OPERANDS: usize = 16;

/// The operands of a program of several operands short enough for the closed form: the
/// object of each push of the program, in program order (an object pushed twice is two
/// operands).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct Operands {
    pub objects: [u32; CLOSED_OPERANDS],
    pub n: usize,
}

impl Operands {
    /// The operands of `program`; `None` for a one-object program or one of more than
    /// [`CLOSED_OPERANDS`] operands.
    pub fn of(program: &[Op]) -> Option<Self> {
        if program.len() < 2 {
            return None;
        }
        let mut out = Operands {
            objects: [0; CLOSED_OPERANDS],
            n: 0,
        };
        for op in program {
            if let Op::Push(o) = *op {
                if out.n == CLOSED_OPERANDS {
                    return None;
                }
                out.objects[out.n] = o;
                out.n += 1;
            }
        }
        Some(out)
    }

    /// The objects of the operands.
    #[inline]
    pub fn objects(&self) -> &[u32] {
        &self.objects[..self.n]
    }
}

/// The rays solved in closed form, by operand count (the unit tests' proof that a frame took
/// this path).
#[cfg(test)]
pub(crate) static SOLVED: [std::sync::atomic::AtomicU64; CLOSED_OPERANDS + 1] =
    [const { std::sync::atomic::AtomicU64::new(0) }; CLOSED_OPERANDS + 1];

/// Count `rays` rays of `ops` solved in closed form (in the unit tests only).
#[inline(always)]
pub(crate) fn note_solved(ops: &Operands, rays: u64) {
    #[cfg(test)]
    SOLVED[ops.n].fetch_add(rays, std::sync::atomic::Ordering::Relaxed);
    let _ = (ops, rays);
}

/// The roots of `a t² + b t + c` in increasing order, `+∞` for each it lacks: the
/// quadratic's two (a double root twice), or the one of a linear function
/// ([`crate::roots::first_nonnegative`]'s test of degeneracy and its stable formula).
#[inline(always)]
pub(crate) fn roots(a: f64, b: f64, c: f64) -> (f64, f64) {
    let inf = f64::INFINITY;
    let (aa, ab, ac) = (a.abs(), b.abs(), c.abs());
    let m = if ab > aa { ab } else { aa };
    let scale = if ac > m { ac } else { m };
    if aa <= 1e-14 * scale {
        return if b != 0.0 { (-c / b, inf) } else { (inf, inf) };
    }
    let disc = b * b - 4.0 * a * c;
    // Negative or NaN: no real root.
    if disc.is_nan() || disc < 0.0 {
        return (inf, inf);
    }
    let sq = disc.sqrt();
    let q = -0.5 * (b + if b >= 0.0 { sq } else { -sq });
    let (r0, r1) = if q != 0.0 { (q / a, c / q) } else { (0.0, 0.0) };
    if r0 > r1 {
        (r1, r0)
    } else {
        (r0, r1)
    }
}

/// The program's value from its operands' values (`v(k)`: operand k's, in push order): the
/// selections of [`FlatScene::run_program`].
#[inline(always)]
pub(crate) fn value(program: &[Op], mut v: impl FnMut(usize) -> f64) -> f64 {
    run(program, |k| (v(k), ()), |()| ()).0
}

/// The active operand of the program (its index in push order) and whether it enters
/// negated, from the operands' values: the selections of [`FlatScene::run_program`].
#[inline(always)]
pub(crate) fn active(program: &[Op], mut v: impl FnMut(usize) -> f64) -> (usize, bool) {
    run(program, |k| (v(k), (k, false)), |(k, n)| (k, !n)).1
}

/// The program run on its operands' values, each with what it carries (`v(k)`: operand
/// k's, in push order; `neg`: what a difference's subtrahend carries negated): the value and
/// what the selected operand carries ([`select_op`]).
#[inline(always)]
fn run<T: Copy + Default>(
    program: &[Op],
    mut v: impl FnMut(usize) -> (f64, T),
    neg: impl Fn(T) -> T,
) -> (f64, T) {
    let mut stack = [(0.0, T::default()); CLOSED_OPERANDS];
    let (mut sp, mut k) = (0, 0);
    for op in program {
        if let Op::Push(_) = op {
            stack[sp] = v(k);
            sp += 1;
            k += 1;
            continue;
        }
        sp -= 1;
        stack[sp - 1] = select_op(*op, stack[sp - 1], stack[sp], &neg);
    }
    stack[0]
}

/// `(a t + b) t + c`.
#[inline(always)]
fn at(q: &RayQuadratic, t: f64) -> f64 {
    (q.a * t + q.b) * t + q.c
}

/// The first root in `roots` after `cur` (`+∞` if none).
#[inline(always)]
fn next_after(roots: &[(f64, f64)], cur: f64) -> f64 {
    let mut best = f64::INFINITY;
    for &(r0, r1) in roots {
        if r0 > cur && r0 < best {
            best = r0;
        }
        if r1 > cur && r1 < best {
            best = r1;
        }
    }
    best
}

/// The first t in `[s0, s1]` with F >= 0, F the program of operands whose quadratics along the
/// ray are `q` (push order); `None` where F < 0 on the whole segment (see the module notes).
pub(crate) fn first_hit(program: &[Op], q: &[RayQuadratic], s0: f64, s1: f64) -> Option<f64> {
    if value(program, |k| at(&q[k], s0)) >= 0.0 {
        return Some(s0);
    }
    let mut rs = [(0.0, 0.0); CLOSED_OPERANDS];
    for (r, k) in rs.iter_mut().zip(q) {
        *r = roots(k.a, k.b, k.c);
    }
    let rs = &rs[..q.len()];
    let mut next = next_after(rs, s0);
    for _ in 0..2 * q.len() {
        if next.is_nan() || s1.is_nan() || next > s1 {
            return None;
        }
        let after = next_after(rs, next);
        let m = 0.5 * (next + if after < s1 { after } else { s1 });
        if value(program, |k| at(&q[k], m)) >= 0.0 {
            return Some(next);
        }
        next = after;
    }
    None
}

/// The quadratics of the operands' base quadrics along `ray` (`ortho`: the orthographic
/// direction -z, [`crate::ray::along_ortho`]), into `out`.
#[inline]
pub(crate) fn along(
    scene: &FlatScene,
    ops: &Operands,
    ray: &Ray,
    ortho: bool,
    out: &mut [RayQuadratic; CLOSED_OPERANDS],
) {
    for (k, &o) in ops.objects().iter().enumerate() {
        let b = &scene.objects[o as usize].base;
        out[k] = if ortho {
            super::along_ortho(b, ray.origin)
        } else {
            b.along(ray.origin, ray.dir)
        };
    }
}

/// The hit record at `t` on `ray` ([`crate::hit::hit_at`]'s, with the active operand from the
/// quadratics' values at t): the normal of the active operand's base quadric (outward for the
/// program, so flipped for a negated operand), or the entry face at the ray's entry, and that
/// object's albedo.
pub(crate) fn hit(scene: &FlatScene, ops: &Operands, q: &[RayQuadratic], ray: &Ray, t: f64) -> Hit {
    let (k, negated) = active(&scene.program, |k| at(&q[k], t));
    let object = ops.objects[k];
    let p: DVec3 = ray.at(t);
    let albedo = crate::hit::albedo(scene, object, p, &[]);
    if t <= ray.tmin {
        return Hit {
            t,
            normal: ray.entry_normal,
            object,
            albedo,
        };
    }
    let g = scene.objects[object as usize].base.grad(p);
    let sign = if negated { 1.0 } else { -1.0 };
    let len = g.length();
    let normal = if len > 0.0 && len.is_finite() {
        g * (sign / len)
    } else {
        -ray.dir
    };
    Hit {
        t,
        normal,
        object,
        albedo,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use fbs_core::builtin::SplitMix64;

    /// The program's sign by brute force: F sampled finely along the segment, the first
    /// sample with F >= 0.
    fn sampled(program: &[Op], q: &[RayQuadratic], s0: f64, s1: f64) -> Option<f64> {
        let n = 200_000;
        (0..=n)
            .map(|i| s0 + (s1 - s0) * i as f64 / n as f64)
            .find(|&t| value(program, |k| at(&q[k], t)) >= 0.0)
    }

    /// Random programs of up to four operands (difference, union, intersection) of random
    /// quadratics: the closed form's first hit is within a sample step of the first sampled
    /// point inside, and a miss where no sample is inside.
    #[test]
    fn first_hit_is_the_first_point_inside() {
        let programs: [&[Op]; 4] = [
            &[Op::Push(0), Op::Push(1), Op::Diff],
            &[Op::Push(0), Op::Push(1), Op::Diff, Op::Push(2), Op::Union],
            &[
                Op::Push(0),
                Op::Push(1),
                Op::Intersect,
                Op::Push(2),
                Op::Diff,
            ],
            &[
                Op::Push(0),
                Op::Push(1),
                Op::Union,
                Op::Push(2),
                Op::Push(3),
                Op::Intersect,
                Op::Diff,
            ],
        ];
        let mut g = SplitMix64(7);
        let (mut hits, mut misses) = (0, 0);
        for _ in 0..300 {
            for p in programs {
                let n = p.iter().filter(|o| matches!(o, Op::Push(_))).count();
                let q: Vec<RayQuadratic> = (0..n)
                    .map(|_| RayQuadratic {
                        a: -g.range(0.2, 4.0),
                        b: g.range(-2.0, 2.0),
                        c: g.range(-1.0, 0.5),
                    })
                    .collect();
                let (s0, s1) = (-1.0, 1.5);
                let want = sampled(p, &q, s0, s1);
                let got = first_hit(p, &q, s0, s1);
                match (want, got) {
                    (Some(w), Some(t)) => {
                        assert!(t <= w && w - t <= 2e-5, "{p:?} {q:?}: {t} against {w}");
                        hits += 1;
                    }
                    (None, None) => misses += 1,
                    _ => panic!("{p:?} {q:?}: {got:?} against {want:?}"),
                }
            }
        }
        assert!(hits > 100 && misses > 100, "{hits} hits, {misses} misses");
    }

    #[test]
    fn roots_are_in_order_and_linear_ones_single() {
        let (r0, r1) = roots(1.0, -3.0, 2.0);
        assert_eq!((r0, r1), (1.0, 2.0));
        assert_eq!(roots(0.0, 2.0, -1.0), (0.5, f64::INFINITY));
        assert_eq!(roots(0.0, 0.0, -1.0), (f64::INFINITY, f64::INFINITY));
        assert_eq!(roots(1.0, 0.0, 1.0), (f64::INFINITY, f64::INFINITY));
    }

    #[test]
    fn operands_are_the_pushes_up_to_the_limit() {
        assert_eq!(Operands::of(&[Op::Push(3)]), None);
        let o = Operands::of(&[Op::Push(2), Op::Push(0), Op::Diff]).unwrap();
        assert_eq!(o.objects(), &[2, 0]);
        let mut long = vec![Op::Push(0)];
        for i in 1..=CLOSED_OPERANDS as u32 {
            long.extend([Op::Push(i), Op::Union]);
        }
        assert_eq!(Operands::of(&long), None);
        long.truncate(long.len() - 2);
        assert_eq!(Operands::of(&long).unwrap().n, CLOSED_OPERANDS);
    }
}
