//! Enclosures of the whole scene over a cell: per-object sums with the active perturbations,
//! the set-operation program, and the same with slopes.

use super::interval::{Cell, Interval};
use super::quadric::*;
use crate::flat::{FlatScene, Op};
use std::ops::{Add, Neg};

/// Work counters of enclosure evaluations.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Counters {
    /// Cells enclosed.
    pub cells: u64,
    /// Terms (base quadrics and perturbations) evaluated.
    pub terms: u64,
}

/// The perturbations still active in a cell: global indices into [`FlatScene::perts`],
/// sorted, grouped by object. A child cell's list is a subset of its parent's.
pub type ActiveList = Vec<u32>;

/// The enclosure of every object's free form over a cell, restricted to the active
/// perturbations `active`; the perturbations that can be non-zero in the cell are written to
/// `out` (the child list). Per-object enclosures go to `objs` (indexed by object).
pub fn enclose_objects<B: QuadricBound>(
    scene: &FlatScene,
    cell: &Cell,
    active: &[u32],
    out: &mut ActiveList,
    objs: &mut Vec<Interval>,
    counters: &mut Counters,
) {
    out.clear();
    objs.clear();
    counters.cells += 1;
    counters.terms += (scene.objects.len() + active.len()) as u64;
    for o in &scene.objects {
        objs.push(B::enclose(&o.base, cell));
    }
    let mut sums = ObjectSums::new(objs);
    for &i in active {
        let p = &scene.perts[i as usize];
        let q = B::enclose_pert(p, cell);
        if q.hi > 0.0 {
            out.push(i);
            sums.add(p.object, q.clamped_cube_times(p.f));
        }
    }
}

/// Adds perturbations' enclosures to their objects' (`objs[object]`), keeping a one-object
/// scene's sum in a register until dropped (the same additions in the same order: the same
/// intervals as adding in place).
pub struct ObjectSums<'a> {
    objs: &'a mut [Interval],
    single: bool,
    sum: Interval,
}

impl<'a> ObjectSums<'a> {
    /// Sums starting from the objects' current enclosures.
    #[inline]
    pub fn new(objs: &'a mut [Interval]) -> Self {
        let single = objs.len() == 1;
        let sum = objs.first().copied().unwrap_or(Interval::point(0.0));
        ObjectSums { objs, single, sum }
    }
    /// Add `e` to object `object`'s enclosure.
    #[inline]
    pub fn add(&mut self, object: u32, e: Interval) {
        if self.single {
            self.sum = self.sum.add(e);
        } else {
            let r = &mut self.objs[object as usize];
            *r = r.add(e);
        }
    }
}

impl Drop for ObjectSums<'_> {
    #[inline]
    fn drop(&mut self) {
        if self.single {
            self.objs[0] = self.sum;
        }
    }
}

/// Apply the set-operation program to per-object enclosures.
pub fn enclose_program(program: &[Op], objs: &[Interval], stack: &mut Vec<Interval>) -> Interval {
    stack.clear();
    for op in program {
        match *op {
            Op::Push(o) => stack.push(objs[o as usize]),
            op => {
                let b = stack.pop().unwrap_or(Interval::point(f64::NAN));
                let a = stack.pop().unwrap_or(Interval::point(f64::NAN));
                stack.push(match op {
                    Op::Union => a.max(b),
                    Op::Intersect => a.min(b),
                    _ => a.min(b.neg()),
                });
            }
        }
    }
    stack.pop().unwrap_or(Interval::point(f64::NAN))
}

/// Per-object enclosures of the directional derivative along `dir` over a cell, with the
/// active perturbations (`d/dt f max(Q,0)³ = 3 f max(Q,0)² ∇Q·d`).
pub fn slope_objects<B: QuadricBound>(
    scene: &FlatScene,
    cell: &Cell,
    dir: &[Interval; 3],
    active: &[u32],
    slopes: &mut Vec<Interval>,
    counters: &mut Counters,
) {
    slopes.clear();
    counters.terms += (scene.objects.len() + active.len()) as u64;
    for o in &scene.objects {
        slopes.push(quadric_slope(&o.base, cell, dir));
    }
    for &i in active {
        let p = &scene.perts[i as usize];
        let q = B::enclose_pert(p, cell);
        if q.hi > 0.0 {
            let (l, h) = (q.lo.max(0.0), q.hi.max(0.0));
            let d = Interval::new(l * l, h * h)
                .nonneg_mul(quadric_slope(&p.q, cell, dir))
                .scale(3.0 * p.f);
            let r = &mut slopes[p.object as usize];
            *r = r.add(d);
        }
    }
}

/// The set-operation program on (value, slope) enclosure pairs: a branch that cannot win in the
/// cell contributes nothing; where either may win, the slope is the hull of both.
pub fn enclose_program_with_slope(
    program: &[Op],
    objs: &[Interval],
    slopes: &[Interval],
    stack: &mut Vec<(Interval, Interval)>,
) -> (Interval, Interval) {
    stack.clear();
    let nan = (Interval::point(f64::NAN), Interval::point(f64::NAN));
    for op in program {
        match *op {
            Op::Push(o) => stack.push((objs[o as usize], slopes[o as usize])),
            op => {
                let b = stack.pop().unwrap_or(nan);
                let a = stack.pop().unwrap_or(nan);
                let b = if op == Op::Diff {
                    (b.0.neg(), b.1.neg())
                } else {
                    b
                };
                stack.push(if op == Op::Union {
                    pick_max(a, b)
                } else {
                    pick_min(a, b)
                });
            }
        }
    }
    stack.pop().unwrap_or(nan)
}

/// `max` of two (value, slope) pairs.
#[inline]
pub fn pick_max(a: (Interval, Interval), b: (Interval, Interval)) -> (Interval, Interval) {
    if a.0.lo > b.0.hi {
        a
    } else if b.0.lo > a.0.hi {
        b
    } else {
        (a.0.max(b.0), a.1.hull(b.1))
    }
}

/// `min` of two (value, slope) pairs.
#[inline]
pub fn pick_min(a: (Interval, Interval), b: (Interval, Interval)) -> (Interval, Interval) {
    if a.0.hi < b.0.lo {
        a
    } else if b.0.hi < a.0.lo {
        b
    } else {
        (a.0.min(b.0), a.1.hull(b.1))
    }
}

/// Enclosure of the whole scene function over a cell with every perturbation active
/// (convenience for tests and tools; the ray casters keep active lists).
pub fn enclose_scene<B: QuadricBound>(scene: &FlatScene, cell: &Cell) -> Interval {
    let all: Vec<u32> = (0..scene.perts.len() as u32).collect();
    let mut out = Vec::new();
    let mut objs = Vec::new();
    let mut stack = Vec::new();
    let mut c = Counters::default();
    enclose_objects::<B>(scene, cell, &all, &mut out, &mut objs, &mut c);
    enclose_program(&scene.program, &objs, &mut stack)
}
