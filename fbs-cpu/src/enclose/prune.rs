//! The set-operation program pruned over a cell: which operands cannot decide the sign of F
//! there, so that a cell only one object reaches is solved as that object alone.
//!
//! F's sign is a function of its operands' signs alone: `sign(max(a, b)) = max(sign a, sign b)`,
//! `sign(min(a, b)) = min(sign a, sign b)` and `sign(-a) = -sign a` (the sign is monotone).
//! So over a cell where an operand of a union is negative everywhere (`a.hi < 0`), the union
//! has the sign of its other operand at every point, and likewise an intersection with an
//! operand positive everywhere (`a.lo > 0`). Where these rules leave the whole program as one
//! object `o`, F and `o`'s free form have the same sign at every point of the cell: the same
//! first point with F >= 0 along every ray through it, and `o` is the active operand there
//! (the other operands are strictly below or above it). The cell and every cell inside it are
//! then solved as a one-object scene of `o` (its closed-form, monotone and packet paths).
//! Where they leave `-o` (the subtrahend of a difference, inside the other operand), the
//! same holds for `o` negated: the cells are solved in [`negated`], the scene with every
//! free form negated, as its object `o`.

use fbs_core::bound::Interval;
use fbs_core::{FlatScene, Op};
use std::ops::Neg;

/// What a sub-program has the sign of, over the cell.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum Form {
    /// The sign of object `o`'s free form.
    Obj(u32),
    /// The sign of its negation.
    Neg(u32),
    /// No single operand.
    Mixed,
}

impl Form {
    fn neg(self) -> Form {
        match self {
            Form::Obj(o) => Form::Neg(o),
            Form::Neg(o) => Form::Obj(o),
            Form::Mixed => Form::Mixed,
        }
    }
}

/// The one object whose free form (`false`) or its negation (`true`) has the sign of the
/// program at every point of a cell where object `o`'s free form lies in `objs[o]`, if the
/// rules of the module notes find one. `stack` is scratch space (the program's depth).
pub(crate) fn single_operand(
    program: &[Op],
    objs: &[Interval],
    stack: &mut Vec<(Interval, Form)>,
) -> Option<(u32, bool)> {
    stack.clear();
    for op in program {
        let v = match *op {
            Op::Push(o) => (objs[o as usize], Form::Obj(o)),
            op => {
                let (b, fb) = stack.pop()?;
                let (a, fa) = stack.pop()?;
                match op {
                    Op::Union => (
                        a.max(b),
                        if a.hi < 0.0 {
                            fb
                        } else if b.hi < 0.0 {
                            fa
                        } else {
                            Form::Mixed
                        },
                    ),
                    _ => {
                        let (b, fb) = if op == Op::Diff {
                            (b.neg(), fb.neg())
                        } else {
                            (b, fb)
                        };
                        (
                            a.min(b),
                            if a.lo > 0.0 {
                                fb
                            } else if b.lo > 0.0 {
                                fa
                            } else {
                                Form::Mixed
                            },
                        )
                    }
                }
            }
        };
        stack.push(v);
    }
    match stack.pop() {
        Some((_, Form::Obj(o))) if stack.is_empty() => Some((o, false)),
        Some((_, Form::Neg(o))) if stack.is_empty() => Some((o, true)),
        _ => None,
    }
}

/// `scene` with every object's free form negated (its base quadric and its perturbations'
/// form factors; exactly, so every value along a ray is the negation of `scene`'s, bit for
/// bit): its object `o` is the `-o` of a difference.
pub(crate) fn negated(scene: &FlatScene) -> FlatScene {
    let mut n = scene.clone();
    for o in &mut n.objects {
        o.base = o.base.scaled(-1.0);
    }
    for p in &mut n.perts {
        p.f = -p.f;
    }
    n
}

#[cfg(test)]
mod tests {
    use super::*;
    use fbs_core::builtin::SplitMix64;

    fn uniform(g: &mut SplitMix64) -> f64 {
        (g.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }

    /// A random program over `n` objects (postfix, every operation and nesting).
    fn program(g: &mut SplitMix64, n: u32, depth: u32, out: &mut Vec<Op>) {
        if depth == 0 || g.next_u64().is_multiple_of(4) {
            out.push(Op::Push((g.next_u64() % n as u64) as u32));
            return;
        }
        program(g, n, depth - 1, out);
        program(g, n, depth - 1, out);
        out.push(match g.next_u64() % 3 {
            0 => Op::Union,
            1 => Op::Intersect,
            _ => Op::Diff,
        });
    }

    fn run(program: &[Op], v: &[f64]) -> f64 {
        let mut s = Vec::new();
        for op in program {
            match *op {
                Op::Push(o) => s.push(v[o as usize]),
                op => {
                    let b = s.pop().unwrap();
                    let a = s.pop().unwrap();
                    s.push(match op {
                        Op::Union => a.max(b),
                        Op::Intersect => a.min(b),
                        _ => a.min(-b),
                    });
                }
            }
        }
        s.pop().unwrap()
    }

    fn sign(x: f64) -> i32 {
        (x > 0.0) as i32 - (x < 0.0) as i32
    }

    /// Wherever the pruned program is one object (or its negation), the full program has that
    /// object's sign (or the opposite) at
    /// every point whose operands lie in their ranges (the ranges' ends, zero and random values
    /// inside), on random programs of up to five objects and random ranges, many of them of
    /// one sign; and the pruning does find single objects, and negated ones.
    #[test]
    fn single_operand_has_the_programs_sign() {
        let mut g = SplitMix64(11);
        let (mut found, mut negs, mut stack, mut prog) = (0, 0, Vec::new(), Vec::new());
        for case in 0..20000 {
            let n = 1 + (case % 5) as u32;
            prog.clear();
            program(&mut g, n, 4, &mut prog);
            let objs: Vec<Interval> = (0..n)
                .map(|_| {
                    let c = 4.0 * uniform(&mut g) - 2.0;
                    let w = match g.next_u64() % 3 {
                        0 => 0.0,
                        _ => uniform(&mut g),
                    };
                    Interval::new(c - w, c + w)
                })
                .collect();
            let Some((o, neg)) = single_operand(&prog, &objs, &mut stack) else {
                continue;
            };
            let s = if neg { -1.0 } else { 1.0 };
            found += 1;
            negs += neg as usize;
            for k in 0..16 {
                let v: Vec<f64> = objs
                    .iter()
                    .map(|r| match k {
                        0 => r.lo,
                        1 => r.hi,
                        2 if r.lo <= 0.0 && r.hi >= 0.0 => 0.0,
                        _ => r.lo + (r.hi - r.lo) * uniform(&mut g),
                    })
                    .collect();
                assert_eq!(
                    sign(run(&prog, &v)),
                    sign(s * v[o as usize]),
                    "{prog:?} over {objs:?} pruned to {o} (negated: {neg}), values {v:?}"
                );
            }
        }
        assert!(found > 2000, "only {found} cases pruned to one object");
        assert!(negs > 200, "only {negs} cases pruned to a negated object");
    }

    /// The rules on the target CSG, ball minus a hole, union a slab: where only the ball
    /// straddles zero (outside the hole, away from the slab) it is the ball, where only the
    /// hole does inside the ball the negated hole; where two straddle zero, no single object.
    #[test]
    fn the_ball_alone_away_from_hole_and_slab() {
        let prog = [Op::Push(0), Op::Push(1), Op::Diff, Op::Push(2), Op::Union];
        let mut stack = Vec::new();
        let ball = Interval::new(-0.5, 0.5);
        let outside = Interval::new(-2.0, -0.1);
        let near = Interval::new(-0.2, 0.3);
        assert_eq!(
            single_operand(&prog, &[ball, outside, outside], &mut stack),
            Some((0, false))
        );
        // The hole's wall inside the ball: the hole negated.
        let inside = Interval::new(0.1, 2.0);
        assert_eq!(
            single_operand(&prog, &[inside, near, outside], &mut stack),
            Some((1, true))
        );
        assert_eq!(
            single_operand(&prog, &[ball, near, outside], &mut stack),
            None
        );
        assert_eq!(
            single_operand(&prog, &[ball, outside, near], &mut stack),
            None
        );
        // The slab alone where the ball is inside the hole (the difference negative).
        assert_eq!(
            single_operand(&prog, &[ball, inside, near], &mut stack),
            Some((2, false))
        );
    }
}
