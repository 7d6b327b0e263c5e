//! The scene function along one ray: every quadric restricted to a ray is an exact quadratic
//! in t ([`RayTerms`] with the set-operation program, [`OneObject`] for one object on the
//! stack), enclosed over segments for the 1D search and evaluated at points.

use fbs_core::bound::{pick_max, pick_min, Interval, QuadricBound, SegmentSum};
use fbs_core::{FlatScene, Op, Ray, RayQuadratic};
use glam::DVec3;
use std::ops::Neg;

/// The terms of one ray: base quadrics of every object and the active perturbations, as
/// quadratics in t.
pub struct RayTerms {
    base: Vec<RayQuadratic>,
    perts: Vec<(RayQuadratic, f64, u32)>,
    sums: Vec<SegmentSum>,
    v: Vec<(Interval, Interval)>,
    stack: Vec<(Interval, Interval)>,
    pstack: Vec<(f64, f64)>,
    pvals: Vec<(f64, f64)>,
    vals: Vec<f64>,
}

impl RayTerms {
    /// Scratch for [`crate::hit::hit_at`].
    pub fn vals(&mut self) -> &mut Vec<f64> {
        &mut self.vals
    }

    /// Empty terms for a scene.
    pub fn new(scene: &FlatScene) -> Self {
        RayTerms {
            base: Vec::with_capacity(scene.objects.len()),
            perts: Vec::new(),
            sums: Vec::with_capacity(scene.objects.len()),
            v: Vec::with_capacity(scene.objects.len()),
            stack: Vec::with_capacity(scene.stack_depth),
            pstack: Vec::with_capacity(scene.stack_depth),
            pvals: Vec::with_capacity(scene.objects.len()),
            vals: Vec::with_capacity(scene.objects.len()),
        }
    }

    /// Restrict the scene's terms to a ray (only the active perturbations).
    pub fn load(&mut self, scene: &FlatScene, ray: &Ray, active: &[u32]) {
        let along = |q: &fbs_core::Quadric| along(q, ray);
        self.base.clear();
        self.base
            .extend(scene.objects.iter().map(|o| along(&o.base)));
        self.perts.clear();
        self.perts.extend(active.iter().map(|&i| {
            let p = &scene.perts[i as usize];
            (along_pert(p, ray), p.f, p.object)
        }));
    }

    /// Number of terms loaded (base quadrics and active perturbations).
    pub fn count(&self) -> u64 {
        (self.base.len() + self.perts.len()) as u64
    }

    /// Enclosures of value and derivative over `[tc - w, tc + w]`.
    fn enclose<B: QuadricBound>(
        &mut self,
        program: &[Op],
        tc: f64,
        w: f64,
    ) -> (Interval, Interval) {
        self.sums.clear();
        self.sums
            .extend(self.base.iter().map(|q| SegmentSum::new::<B>(q, tc, w)));
        for (q, f, o) in &self.perts {
            self.sums[*o as usize].add::<B>(q, *f, tc, w);
        }
        self.v.clear();
        self.v.extend(self.sums.iter().map(|s| s.finish::<B>(w)));
        let stack = &mut self.stack;
        stack.clear();
        for op in program {
            match *op {
                Op::Push(o) => stack.push(self.v[o as usize]),
                op => {
                    let b = stack.pop().expect("well-formed program");
                    let a = stack.pop().expect("well-formed program");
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
        stack.pop().expect("non-empty program")
    }

    /// Value and derivative (along the ray) at t.
    pub fn eval(&mut self, program: &[Op], t: f64) -> (f64, f64) {
        if let [Op::Push(o)] = program {
            // One object: no set operations, no per-object buffer. Other objects (not in the
            // program) may still have active perturbations: they are not this object's.
            let q = &self.base[*o as usize];
            let (mut v, mut d) = (q.eval(t), q.deriv(t));
            for (q, f, _) in self.perts.iter().filter(|p| p.2 == *o) {
                let x = q.eval(t);
                if x > 0.0 {
                    v += f * x * x * x;
                    d += 3.0 * f * x * x * q.deriv(t);
                }
            }
            return (v, d);
        }
        if self.base.len() <= SMALL && program.len() < 2 * SMALL {
            return self.eval_small(program, t);
        }
        let vals = &mut self.pvals;
        vals.clear();
        vals.extend(self.base.iter().map(|q| (q.eval(t), q.deriv(t))));
        for (q, f, o) in &self.perts {
            let v = q.eval(t);
            if v > 0.0 {
                let s = &mut vals[*o as usize];
                s.0 += f * v * v * v;
                s.1 += 3.0 * f * v * v * q.deriv(t);
            }
        }
        let stack = &mut self.pstack;
        stack.clear();
        for op in program {
            match *op {
                Op::Push(o) => stack.push(vals[o as usize]),
                op => {
                    let b = stack.pop().expect("well-formed program");
                    let a = stack.pop().expect("well-formed program");
                    stack.push(apply(op, a, b));
                }
            }
        }
        stack.pop().expect("non-empty program")
    }

    /// [`Self::eval`] of a program of at most [`SMALL`] objects and fewer than `2 SMALL`
    /// operations (a stack of at most [`SMALL`] values): the same operations in the same order,
    /// the values and the stack in arrays instead of the buffers.
    fn eval_small(&self, program: &[Op], t: f64) -> (f64, f64) {
        let mut vals = [(0.0, 0.0); SMALL];
        for (v, q) in vals.iter_mut().zip(&self.base) {
            *v = (q.eval(t), q.deriv(t));
        }
        for (q, f, o) in &self.perts {
            let v = q.eval(t);
            if v > 0.0 {
                let s = &mut vals[*o as usize];
                s.0 += f * v * v * v;
                s.1 += 3.0 * f * v * v * q.deriv(t);
            }
        }
        let mut stack = [(0.0, 0.0); SMALL];
        let mut n = 0;
        for op in program {
            match *op {
                Op::Push(o) => {
                    stack[n] = vals[o as usize];
                    n += 1;
                }
                op => {
                    let (a, b) = (stack[n - 2], stack[n - 1]);
                    n -= 1;
                    stack[n - 1] = apply(op, a, b);
                }
            }
        }
        stack[0]
    }
}

/// The most objects (and stack values) of [`RayTerms::eval`]'s array path.
const SMALL: usize = 8;

/// `q.along(origin, [0, 0, -1])` for the orthographic rays, without the terms that vanish:
/// `a = q_zz`, `b = -∂q/∂z(origin)`, `c = q(origin)` (the same values, since the dropped
/// products are exact zeros).
#[inline(always)]
pub fn along_ortho(q: &fbs_core::Quadric, origin: DVec3) -> RayQuadratic {
    let c = &q.c;
    let [x, y, z] = origin.to_array();
    RayQuadratic {
        a: c[2],
        b: -(2.0 * c[2] * z + c[4] * x + c[5] * y + c[8]),
        c: q.eval(origin),
    }
}

/// `q.along(ray.origin, ray.dir)`, through [`along_ortho`] for the orthographic direction -z.
#[inline(always)]
pub fn along(q: &fbs_core::Quadric, ray: &Ray) -> RayQuadratic {
    if ray.dir == DVec3::NEG_Z {
        along_ortho(q, ray.origin)
    } else {
        q.along(ray.origin, ray.dir)
    }
}

/// [`along_ortho`] of a sphere-shaped `w - k |X - m|²`, from the distances to the centre:
/// `a = -k`, `b = 2k (z - m_z)`, `c = w - k |origin - m|²` (the same quadratic up to rounding,
/// in fewer operations; the packets use the same operations).
#[inline(always)]
pub fn along_iso(s: &fbs_core::Isotropic, origin: DVec3) -> RayQuadratic {
    let (dx, dy, dz) = (origin[0] - s.m[0], origin[1] - s.m[1], origin[2] - s.m[2]);
    RayQuadratic {
        a: -s.k,
        b: (2.0 * s.k) * dz,
        c: s.w - s.k * (dx * dx + dy * dy + dz * dz),
    }
}

/// A perturbation's quadratic along a ray: [`along_iso`] for a sphere-shaped one under the
/// orthographic direction -z, else [`along`].
#[inline(always)]
pub fn along_pert(p: &fbs_core::FlatPert, ray: &Ray) -> RayQuadratic {
    match &p.iso {
        Some(s) if ray.dir == DVec3::NEG_Z => along_iso(s, ray.origin),
        _ => along(&p.q, ray),
    }
}

/// Most perturbations of [`OneObject`].
pub const ONE_OBJECT_MAX: usize = 32;

/// The terms of a one-object program along one ray, held on the stack: the object's base and
/// its active perturbations (at most [`ONE_OBJECT_MAX`]). [`OneObject::eval`] is the
/// one-object path of [`RayTerms::eval`], operation for operation, without the buffers.
#[derive(Clone)]
pub struct OneObject {
    base: RayQuadratic,
    perts: [(RayQuadratic, f64); ONE_OBJECT_MAX],
    n: usize,
}

impl Default for OneObject {
    fn default() -> Self {
        Self::new()
    }
}

impl OneObject {
    /// No terms (load them with [`OneObject::load`]).
    pub fn new() -> Self {
        OneObject {
            base: RayQuadratic::default(),
            perts: [(RayQuadratic::default(), 0.0); ONE_OBJECT_MAX],
            n: 0,
        }
    }

    /// Load the terms of object `o` on `ray` with the perturbations of `active` that are its
    /// own; false when it has more than [`ONE_OBJECT_MAX`] of them.
    #[inline]
    pub fn load(&mut self, scene: &FlatScene, o: u32, ray: &Ray, active: &[u32]) -> bool {
        self.base = along(&scene.objects[o as usize].base, ray);
        self.n = 0;
        for &i in active {
            let p = &scene.perts[i as usize];
            if p.object != o {
                continue;
            }
            if self.n == ONE_OBJECT_MAX {
                return false;
            }
            self.perts[self.n] = (along_pert(p, ray), p.f);
            self.n += 1;
        }
        true
    }

    /// Terms loaded (the base and the perturbations).
    #[inline]
    pub fn count(&self) -> u64 {
        1 + self.n as u64
    }

    /// The base's quadratic and the perturbations' quadratics with their form factors.
    #[inline]
    pub fn terms(&self) -> (&RayQuadratic, &[(RayQuadratic, f64)]) {
        (&self.base, &self.perts[..self.n])
    }

    /// Value and derivative along the ray at t.
    #[inline]
    pub fn eval(&self, t: f64) -> (f64, f64) {
        let q = &self.base;
        let (mut v, mut d) = (q.eval(t), q.deriv(t));
        for (q, f) in &self.perts[..self.n] {
            let x = q.eval(t);
            if x > 0.0 {
                v += f * x * x * x;
                d += 3.0 * f * x * x * q.deriv(t);
            }
        }
        (v, d)
    }

    /// The first root in `[s0, s1]` of a segment along which F is monotone: `s0` where F is
    /// already ≥ 0 there, none where F is still < 0 at `s1`, else the sign change refined to
    /// `eps` ([`crate::roots::refine_with`]).
    #[inline]
    pub fn monotone_root(&self, s0: f64, s1: f64, eps: f64) -> Option<f64> {
        let fa = self.eval(s0).0;
        if fa >= 0.0 {
            return Some(s0);
        }
        let fb = self.eval(s1).0;
        if fb < 0.0 {
            return None;
        }
        Some(crate::roots::refine_with(
            |t| self.eval(t),
            s0,
            s1,
            fa,
            fb,
            eps,
        ))
    }
}

/// The scene function along one ray, as the 1D search uses it: enclosures of value and
/// derivative over a segment, and point values. [`RayTerms`] with the scene's program is the
/// general form; [`OneObject`] the one-object form on the stack (the same numbers).
pub trait RayFn {
    /// Terms loaded (counted once per segment enclosed).
    fn count(&self) -> u64;
    /// Enclosures of value and derivative over `[tc - w, tc + w]`.
    fn enclose<B: QuadricBound>(&mut self, tc: f64, w: f64) -> (Interval, Interval);
    /// Value and derivative at t.
    fn eval(&mut self, t: f64) -> (f64, f64);
}

/// [`RayTerms`] with the set-operation program they are combined by.
pub struct WithProgram<'a> {
    /// The terms along the ray.
    pub terms: &'a mut RayTerms,
    /// The scene's program.
    pub program: &'a [Op],
}

impl RayFn for WithProgram<'_> {
    #[inline]
    fn count(&self) -> u64 {
        self.terms.count()
    }
    #[inline]
    fn enclose<B: QuadricBound>(&mut self, tc: f64, w: f64) -> (Interval, Interval) {
        self.terms.enclose::<B>(self.program, tc, w)
    }
    #[inline]
    fn eval(&mut self, t: f64) -> (f64, f64) {
        self.terms.eval(self.program, t)
    }
}

impl RayFn for OneObject {
    #[inline]
    fn count(&self) -> u64 {
        OneObject::count(self)
    }
    /// `RayTerms::enclose` of a one-object program, operation for operation.
    #[inline]
    fn enclose<B: QuadricBound>(&mut self, tc: f64, w: f64) -> (Interval, Interval) {
        let mut sum = SegmentSum::new::<B>(&self.base, tc, w);
        for (q, f) in &self.perts[..self.n] {
            sum.add::<B>(q, *f, tc, w);
        }
        sum.finish::<B>(w)
    }
    #[inline]
    fn eval(&mut self, t: f64) -> (f64, f64) {
        OneObject::eval(self, t)
    }
}

/// A ray's terms in either form, for one call of [`super::search_segments`].
pub enum AnyTerms<'a> {
    /// One object's terms on the stack.
    One(&'a mut OneObject),
    /// The general form.
    Program(WithProgram<'a>),
}

impl RayFn for AnyTerms<'_> {
    #[inline]
    fn count(&self) -> u64 {
        match self {
            AnyTerms::One(t) => RayFn::count(&**t),
            AnyTerms::Program(t) => t.count(),
        }
    }
    #[inline]
    fn enclose<B: QuadricBound>(&mut self, tc: f64, w: f64) -> (Interval, Interval) {
        match self {
            AnyTerms::One(t) => RayFn::enclose::<B>(&mut **t, tc, w),
            AnyTerms::Program(t) => t.enclose::<B>(tc, w),
        }
    }
    #[inline]
    fn eval(&mut self, t: f64) -> (f64, f64) {
        match self {
            AnyTerms::One(o) => RayFn::eval(&mut **o, t),
            AnyTerms::Program(p) => p.eval(t),
        }
    }
}

/// One set operation on two (value, derivative) pairs ([`select_op`]). [`RayTerms::eval`] and
/// its small-program form share it, so both do the same comparisons.
#[inline(always)]
fn apply(op: Op, a: (f64, f64), b: (f64, f64)) -> (f64, f64) {
    select_op(op, a, b, |d| -d)
}

/// One set operation on two values, each with what it carries: the larger for a union, the
/// smaller for an intersection, `a` or the negated `b` for a difference (`neg` negates what
/// `b` carries). The ray functions and the closed form of [`super::csg`] share it, so they
/// do the same comparisons.
#[inline(always)]
pub(crate) fn select_op<T>(op: Op, a: (f64, T), b: (f64, T), neg: impl FnOnce(T) -> T) -> (f64, T) {
    match op {
        Op::Union => {
            if b.0 > a.0 {
                b
            } else {
                a
            }
        }
        Op::Intersect => {
            if b.0 < a.0 {
                b
            } else {
                a
            }
        }
        _ => {
            if -b.0 < a.0 {
                (-b.0, neg(b.1))
            } else {
                a
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use fbs_core::builtin::SplitMix64;
    use fbs_core::Quadric;

    /// The one-object form on the stack encloses a segment exactly as the general form does
    /// (the same operations), with both methods, on rays through many overlapping supports;
    /// and the Taylor method's combined enclosure is far tighter than the sum of the terms'
    /// exact ranges more often than it is wider (it can be: the polynomial's bound over a
    /// long segment).
    #[test]
    fn one_object_encloses_as_the_program() {
        use fbs_core::bound::{IntervalMethod, TaylorMethod};
        let scene = FlatScene::lower(&fbs_core::builtin::bumps(64)).unwrap();
        let rays =
            fbs_core::RayGen::new(&fbs_core::Camera::default(), 64, 64, scene.bounds).unwrap();
        let mut g = SplitMix64(7);
        let (mut terms, mut one) = (RayTerms::new(&scene), OneObject::new());
        let (mut tighter, mut wider) = (0, 0);
        for _ in 0..400 {
            let ray = rays.ray(g.range(0.0, 64.0) as u32, g.range(0.0, 64.0) as u32);
            if !ray.is_live() {
                continue;
            }
            let active: Vec<u32> = (0..scene.perts.len() as u32)
                .filter(|_| g.unit() < 0.5)
                .take(ONE_OBJECT_MAX)
                .collect();
            terms.load(&scene, &ray, &active);
            assert!(one.load(&scene, 0, &ray, &active));
            for k in 1..12 {
                let w = (ray.tmax - ray.tmin) * 0.5f64.powi(k);
                let tc = g.range(ray.tmin + w, ray.tmax - w);
                let t = terms.enclose::<TaylorMethod>(&scene.program, tc, w);
                assert_eq!(t, RayFn::enclose::<TaylorMethod>(&mut one, tc, w));
                let i = terms.enclose::<IntervalMethod>(&scene.program, tc, w);
                assert_eq!(i, RayFn::enclose::<IntervalMethod>(&mut one, tc, w));
                // The terms one by one, each by its exact range (what the search added
                // before the combined enclosure).
                let apart = one.perts[..one.n].iter().fold(
                    fbs_core::bound::quadratic_taylor(&one.base, tc, w),
                    |v, (q, f)| {
                        let e = fbs_core::bound::quadratic_taylor(q, tc, w);
                        let (l, h) = (e.lo.max(0.0), e.hi.max(0.0));
                        v + Interval::new(l * l * l, h * h * h).scale(*f)
                    },
                );
                tighter += (t.0.width() < 0.5 * apart.width()) as usize;
                wider += (t.0.width() > 1.1 * apart.width()) as usize;
            }
        }
        assert!(
            tighter > 40 && tighter > 2 * wider,
            "the combined enclosure halved {tighter} widths and widened {wider} by 10 %"
        );
    }

    /// The direct form of a sphere-shaped perturbation along -z is the quadric's ray
    /// quadratic up to rounding.
    #[test]
    fn along_iso_is_the_ray_quadratic() {
        let mut g = SplitMix64(5);
        for _ in 0..1000 {
            let c = [g.range(-1.0, 1.0), g.range(-1.0, 1.0), g.range(-1.0, 1.0)];
            let q =
                Quadric::sphere(DVec3::from_array(c), g.range(0.01, 0.5)).scaled(g.range(0.5, 1e6));
            let s = q.isotropic().expect("a sphere is isotropic");
            let o = [g.range(-1.0, 1.0), g.range(-1.0, 1.0), g.range(1.0, 2.0)];
            let (a, b) = (
                along_iso(&s, DVec3::from_array(o)),
                along_ortho(&q, DVec3::from_array(o)),
            );
            let size = q.c.iter().fold(0.0f64, |m, v| m.max(v.abs())) * 16.0;
            for (x, y) in [(a.a, b.a), (a.b, b.b), (a.c, b.c)] {
                assert!((x - y).abs() <= 1e-13 * size, "{a:?} vs {b:?}");
            }
        }
    }
}
