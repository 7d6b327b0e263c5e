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

use fbs_core::bound::{pick_max, pick_min, Counters, Interval, QuadricBound, SegmentSum};
use fbs_core::{FlatScene, Op, Ray, RayQuadratic, Vec3};

/// A resolved pixel.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hit {
    /// Ray parameter of the hit.
    pub t: f64,
    /// Unit outward normal.
    pub normal: Vec3,
    /// The active object (for its colour).
    pub object: u32,
}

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
    /// Scratch for [`hit_at`].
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
                    stack.push(match op {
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
                                (-b.0, -b.1)
                            } else {
                                a
                            }
                        }
                    });
                }
            }
        }
        stack.pop().expect("non-empty program")
    }
}

/// `q.along(origin, [0, 0, -1])` for the orthographic rays, without the terms that vanish:
/// `a = q_zz`, `b = -∂q/∂z(origin)`, `c = q(origin)` (the same values, since the dropped
/// products are exact zeros).
#[inline(always)]
pub fn along_ortho(q: &fbs_core::Quadric, origin: Vec3) -> RayQuadratic {
    let c = &q.c;
    let [x, y, z] = origin;
    RayQuadratic {
        a: c[2],
        b: -(2.0 * c[2] * z + c[4] * x + c[5] * y + c[8]),
        c: q.eval(origin),
    }
}

/// `q.along(ray.origin, ray.dir)`, through [`along_ortho`] for the orthographic direction -z.
#[inline(always)]
pub fn along(q: &fbs_core::Quadric, ray: &Ray) -> RayQuadratic {
    if ray.dir == [0.0, 0.0, -1.0] {
        along_ortho(q, ray.origin)
    } else {
        q.along(ray.origin, ray.dir)
    }
}

/// [`along_ortho`] of a sphere-shaped `w - k |X - m|²`, from the distances to the centre:
/// `a = -k`, `b = 2k (z - m_z)`, `c = w - k |origin - m|²` (the same quadratic up to rounding,
/// in fewer operations; the packets use the same operations).
#[inline(always)]
pub fn along_iso(s: &fbs_core::Isotropic, origin: Vec3) -> RayQuadratic {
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
        Some(s) if ray.dir == [0.0, 0.0, -1.0] => along_iso(s, ray.origin),
        _ => along(&p.q, ray),
    }
}

/// A perturbation's Q at a point ([`fbs_core::Isotropic::eval`] for a sphere-shaped one, as
/// the packets evaluate it).
#[inline(always)]
fn pert_value(p: &fbs_core::FlatPert, x: Vec3) -> f64 {
    match &p.iso {
        Some(s) => s.eval(x),
        None => p.q.eval(x),
    }
}

/// A perturbation's ∇Q at a point ([`fbs_core::Isotropic::grad`] for a sphere-shaped one).
#[inline(always)]
fn pert_grad(p: &fbs_core::FlatPert, x: Vec3) -> Vec3 {
    match &p.iso {
        Some(s) => s.grad(x),
        None => p.q.grad(x),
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

/// A ray's terms in either form, for one call of [`search`].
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

/// Reused buffers of [`search`].
#[derive(Default)]
pub struct SearchScratch {
    stack: Vec<(f64, f64)>,
    vals: Vec<f64>,
}

/// Search `[s0, s1]` of a ray (terms already loaded) for its first hit.
#[allow(clippy::too_many_arguments)]
pub fn search<B: QuadricBound, T: RayFn>(
    scene: &FlatScene,
    ray: &Ray,
    terms: &mut T,
    active: &[u32],
    s0: f64,
    s1: f64,
    eps: f64,
    counters: &mut Counters,
    scratch: &mut SearchScratch,
) -> Option<Hit> {
    search_segments::<B, T>(
        scene,
        ray,
        terms,
        active,
        &[(s0, s1)],
        eps,
        counters,
        scratch,
    )
}

/// [`search`] going on from a point of its own: `segs` are the ray's pending segments, the
/// last to be searched first (as [`search`] keeps them), none of them enclosed yet.
#[allow(clippy::too_many_arguments)]
pub fn search_segments<B: QuadricBound, T: RayFn>(
    scene: &FlatScene,
    ray: &Ray,
    terms: &mut T,
    active: &[u32],
    segs: &[(f64, f64)],
    eps: f64,
    counters: &mut Counters,
    scratch: &mut SearchScratch,
) -> Option<Hit> {
    let SearchScratch { stack, vals } = scratch;
    stack.clear();
    stack.extend_from_slice(segs);
    let per = terms.count();
    while let Some((a, b)) = stack.pop() {
        counters.cells += 1;
        counters.terms += per;
        let tc = 0.5 * (a + b);
        let w = 0.5 * (b - a);
        let (v, d) = terms.enclose::<B>(tc, w);
        if v.hi < 0.0 {
            continue;
        }
        if v.lo > 0.0 {
            return Some(hit_at(scene, ray, a, active, vals));
        }
        if d.lo > 0.0 || d.hi < 0.0 {
            let fa = terms.eval(a);
            if fa.0 >= 0.0 {
                return Some(hit_at(scene, ray, a, active, vals));
            }
            let fb = terms.eval(b);
            if fb.0 < 0.0 {
                continue;
            }
            let t = refine_with(|t| terms.eval(t), a, b, fa.0, fb.0, eps);
            return Some(hit_at(scene, ray, t, active, vals));
        }
        if b - a <= eps {
            let fa = terms.eval(a);
            if fa.0 >= 0.0 {
                return Some(hit_at(scene, ray, a, active, vals));
            }
            let fm = terms.eval(tc);
            if fm.0 >= 0.0 {
                let t = refine_with(|t| terms.eval(t), a, tc, fa.0, fm.0, eps);
                return Some(hit_at(scene, ray, t, active, vals));
            }
            let fb = terms.eval(b);
            if fb.0 >= 0.0 {
                let t = refine_with(|t| terms.eval(t), tc, b, fm.0, fb.0, eps);
                return Some(hit_at(scene, ray, t, active, vals));
            }
            // Possible surface: ambiguous at the finest level without a sign change. A hit only
            // if the surface comes within epsilon of the ray (a tangency); otherwise the
            // enclosure was merely loose here and the search goes on.
            let (t, v) = if fa.0 >= fm.0 && fa.0 >= fb.0 {
                (a, fa.0)
            } else if fm.0 >= fb.0 {
                (tc, fm.0)
            } else {
                (b, fb.0)
            };
            let peak = fa.1 >= 0.0 && fb.1 <= 0.0;
            // No root if the mean-value bound from the samples and the derivative enclosure
            // proves F < 0 on both halves (a ray that passes near a surface without meeting it).
            let margin = 64.0 * f64::EPSILON * (1.0 + fa.0.abs().max(fm.0.abs()).max(fb.0.abs()));
            if mean_value_max(a, tc, fa.0, fm.0, d) < -margin
                && mean_value_max(tc, b, fm.0, fb.0, d) < -margin
            {
                continue;
            }
            if peak && within(scene, ray, t, v, active, vals, eps) {
                return Some(hit_at(scene, ray, t, active, vals));
            }
            continue;
        }
        stack.push((tc, b));
        stack.push((a, tc));
    }
    None
}

/// Safeguarded Newton on a bracket with `f(a) < 0 <= f(b)`; returns the root.
pub fn refine(
    terms: &mut RayTerms,
    program: &[Op],
    a: f64,
    b: f64,
    fa: f64,
    fb: f64,
    eps: f64,
) -> f64 {
    refine_with(|t| terms.eval(program, t), a, b, fa, fb, eps)
}

/// [`refine`] with any evaluation of value and derivative at t.
#[inline]
pub fn refine_with(
    mut eval: impl FnMut(f64) -> (f64, f64),
    a: f64,
    b: f64,
    fa: f64,
    fb: f64,
    eps: f64,
) -> f64 {
    let (mut lo, mut hi) = (a, b);
    let mut t = if fb > fa {
        a - fa * (b - a) / (fb - fa)
    } else {
        0.5 * (a + b)
    };
    // Far below the depth precision, and never below what f64 resolves.
    let tol = (eps * 1e-3).max(1e-13 * (1.0 + b.abs()));
    for _ in 0..100 {
        let (f, df) = eval(t);
        if f >= 0.0 {
            hi = t;
        } else {
            lo = t;
        }
        if f == 0.0 || hi - lo <= tol {
            return hi;
        }
        let step = if df != 0.0 { f / df } else { f64::INFINITY };
        let tn = t - step;
        if tn > lo && tn < hi {
            if step.abs() <= tol {
                return tn;
            }
            t = tn;
        } else {
            t = 0.5 * (lo + hi);
        }
    }
    hi
}

/// The hit record at parameter t: normal of the active operand (perturbations restricted to
/// `active`, the ones that can be non-zero here), or the entry face at the ray's entry.
#[inline]
pub fn hit_at(scene: &FlatScene, ray: &Ray, t: f64, active: &[u32], vals: &mut Vec<f64>) -> Hit {
    let p = ray.at(t);
    let (s, g) = match (&scene.program[..], active) {
        // One object, no perturbation: the gradient of its base (what `active_gradient` gives).
        ([Op::Push(o)], []) => (
            fbs_core::Sample {
                value: f64::NAN,
                object: *o,
                negated: false,
            },
            scene.objects[*o as usize].base.grad(p),
        ),
        _ => active_gradient(scene, p, active, vals),
    };
    if t <= ray.tmin {
        return Hit {
            t,
            normal: ray.entry_normal,
            object: s.object,
        };
    }
    let sign = if s.negated { 1.0 } else { -1.0 };
    let len = fbs_core::quadric::norm(g);
    let normal = if len > 0.0 && len.is_finite() {
        // One division (the packets' hit records divide once per lane, too).
        let k = sign / len;
        [g[0] * k, g[1] * k, g[2] * k]
    } else {
        [-ray.dir[0], -ray.dir[1], -ray.dir[2]]
    };
    Hit {
        t,
        normal,
        object: s.object,
    }
}

/// The active operand of the set-operation program at `p` (its value in `Sample::value`, up
/// to sign) and the gradient of that operand's free form, with perturbations restricted to
/// `active`.
fn active_gradient(
    scene: &FlatScene,
    p: Vec3,
    active: &[u32],
    vals: &mut Vec<f64>,
) -> (fbs_core::Sample, Vec3) {
    let s = if let [Op::Push(o)] = scene.program[..] {
        fbs_core::Sample {
            value: f64::NAN,
            object: o,
            negated: false,
        }
    } else {
        vals.clear();
        vals.extend(scene.objects.iter().map(|o| o.base.eval(p)));
        for &i in active {
            let r = &scene.perts[i as usize];
            let q = pert_value(r, p);
            if q > 0.0 {
                vals[r.object as usize] += r.f * q * q * q;
            }
        }
        scene.run_program(|o| vals[o as usize])
    };
    let o = &scene.objects[s.object as usize];
    let mut g = o.base.grad(p);
    for &i in active {
        let r = &scene.perts[i as usize];
        if r.object != s.object {
            continue;
        }
        let q = pert_value(r, p);
        if q > 0.0 {
            let k = 3.0 * r.f * q * q;
            let h = pert_grad(r, p);
            for j in 0..3 {
                g[j] += k * h[j];
            }
        }
    }
    (s, g)
}

/// An upper bound of F on `[a, b]` from its values at the ends and an enclosure `d` of F' over
/// the segment (mean value theorem): `F(t) <= min(F(a) + d.hi (t - a), F(b) + d.lo (t - b))`,
/// maximised over t.
fn mean_value_max(a: f64, b: f64, fa: f64, fb: f64, d: Interval) -> f64 {
    let up = |t: f64| (fa + d.hi * (t - a)).min(fb + d.lo * (t - b));
    let slope = d.hi - d.lo;
    let t = if slope > 0.0 {
        ((fb - fa + d.hi * a - d.lo * b) / slope).clamp(a, b)
    } else {
        a
    };
    up(t).max(up(a)).max(up(b))
}

/// Whether the surface comes within `eps` of the ray near parameter t, where F(t) = `value`
/// < 0: the first-order distance estimate `|F| / |∇F|` of the active operand.
fn within(
    scene: &FlatScene,
    ray: &Ray,
    t: f64,
    value: f64,
    active: &[u32],
    vals: &mut Vec<f64>,
    eps: f64,
) -> bool {
    let (_, g) = active_gradient(scene, ray.at(t), active, vals);
    let len = fbs_core::quadric::norm(g);
    value.abs() <= eps * len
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
                        v.add(Interval::new(l * l * l, h * h * h).scale(*f))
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
            let q = Quadric::sphere(c, g.range(0.01, 0.5)).scaled(g.range(0.5, 1e6));
            let s = q.isotropic().expect("a sphere is isotropic");
            let o = [g.range(-1.0, 1.0), g.range(-1.0, 1.0), g.range(1.0, 2.0)];
            let (a, b) = (along_iso(&s, o), along_ortho(&q, o));
            let size = q.c.iter().fold(0.0f64, |m, v| m.max(v.abs())) * 16.0;
            for (x, y) in [(a.a, b.a), (a.b, b.b), (a.c, b.c)] {
                assert!((x - y).abs() <= 1e-13 * size, "{a:?} vs {b:?}");
            }
        }
    }
}
