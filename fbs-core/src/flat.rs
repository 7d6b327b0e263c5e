//! The flat, backend-neutral form of a scene.
//!
//! [`FlatScene::lower`] turns a [`Scene`] into plain arrays that every backend consumes: the CPU
//! backend directly, the GPU backends as storage buffers:
//!
//! - [`FlatObject`]s: the base quadric of each object, its colour and the range of its
//!   perturbations in `perts` (perturbations of one object are contiguous);
//! - [`FlatPert`]s: perturbing quadric and form factor;
//! - a postfix `program` of [`Op`]s for the set operations (`Push(object)`, `Union`, ...),
//!   evaluated with a value stack.
//!
//! - `term_colors`: a colour per perturbation when some object has per-term colours
//!   ([`crate::paint`] blends them at a hit), `None` otherwise.
//!
//! A *term* is an object's base or one perturbation. Subdivision keeps, per cell, the list of
//! perturbation indices still active (see [`crate::bound`]), so a cell evaluates only the terms
//! that can reach it.

use crate::model::{Aabb, Csg, Light, Scene};
use glam::DVec3;

use crate::quadric::{Ellipsoidal, Isotropic, Quadric};

/// One object in flat form.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FlatObject {
    /// The base quadric F.
    pub base: Quadric,
    /// First perturbation (index into [`FlatScene::perts`]).
    pub first: u32,
    /// Number of perturbations.
    pub count: u32,
    /// Linear RGB albedo.
    pub color: DVec3,
}

/// One perturbation in flat form.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FlatPert {
    /// The perturbing quadric Q.
    pub q: Quadric,
    /// The form factor f.
    pub f: f64,
    /// The object it belongs to.
    pub object: u32,
    /// Q as `w - k |X - m|²` when it is sphere-shaped ([`Quadric::isotropic`]): its
    /// enclosures then take the direct exact form.
    pub iso: Option<Isotropic>,
    /// Q as an ellipsoid ([`Quadric::ellipsoidal`]) when it is one but not sphere-shaped:
    /// its support box and the bounds of its slopes along z.
    pub ell: Option<Ellipsoidal>,
}

/// One instruction of the postfix set-operation program.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Op {
    /// Push the value of an object.
    Push(u32),
    /// Pop b, a; push max(a, b).
    Union,
    /// Pop b, a; push min(a, b).
    Intersect,
    /// Pop b, a; push min(a, -b).
    Diff,
}

/// The lowered scene.
#[derive(Clone, Debug, PartialEq)]
pub struct FlatScene {
    /// Objects.
    pub objects: Vec<FlatObject>,
    /// Perturbations, grouped by object.
    pub perts: Vec<FlatPert>,
    /// Postfix set-operation program (never empty).
    pub program: Vec<Op>,
    /// Maximum value-stack depth the program needs.
    pub stack_depth: usize,
    /// Lights.
    pub lights: Vec<Light>,
    /// Linear RGB background.
    pub background: DVec3,
    /// Explicit scene bounds, if the scene gave any.
    pub bounds: Option<Aabb>,
    /// One linear RGB colour per perturbation (index of [`Self::perts`]) when some object has
    /// per-term colours ([`crate::FreeForm::colors`]; the perturbations of the others get
    /// their object's colour), `None` when every object has one colour.
    pub term_colors: Option<Vec<DVec3>>,
}

/// What the set-operation program says at a point: the value, and which operand is active.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sample {
    /// The scene function's value.
    pub value: f64,
    /// The object whose function is active (decides the value) at the point.
    pub object: u32,
    /// Whether the active object enters negated (the subtrahend of a difference).
    pub negated: bool,
}

/// Errors of lowering.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum LowerError {
    /// The scene has no objects.
    #[error("the scene has no objects")]
    Empty,
    /// A `combine` tree names an object that does not exist.
    #[error("combine refers to object #{0}, but the scene has only {1} objects")]
    BadObject(usize, usize),
}

impl FlatScene {
    /// Lower a scene into flat form.
    pub fn lower(scene: &Scene) -> Result<FlatScene, LowerError> {
        let csg = scene.csg().ok_or(LowerError::Empty)?;
        let mut objects = Vec::with_capacity(scene.objects.len());
        let mut perts = Vec::with_capacity(scene.perturbation_count());
        for (i, o) in scene.objects.iter().enumerate() {
            objects.push(FlatObject {
                base: o.form.base,
                first: perts.len() as u32,
                count: o.form.perturbations.len() as u32,
                color: o.color,
            });
            perts.extend(o.form.perturbations.iter().map(|p| FlatPert {
                q: p.quadric,
                f: p.form_factor,
                object: i as u32,
                iso: p.quadric.isotropic(),
                ell: match p.quadric.isotropic() {
                    Some(_) => None,
                    None => p.quadric.ellipsoidal(),
                },
            }));
        }
        let term_colors = scene
            .objects
            .iter()
            .any(|o| o.form.colors.is_some())
            .then(|| {
                scene
                    .objects
                    .iter()
                    .flat_map(|o| {
                        let n = o.form.perturbations.len();
                        (0..n).map(move |k| match &o.form.colors {
                            Some(c) => c.get(k).copied().unwrap_or(o.color),
                            None => o.color,
                        })
                    })
                    .collect()
            });
        let mut program = Vec::new();
        emit(&csg, objects.len(), &mut program)?;
        let stack_depth = stack_depth(&program);
        Ok(FlatScene {
            objects,
            perts,
            program,
            stack_depth,
            lights: scene.lights.clone(),
            background: scene.render.background,
            bounds: scene.bounds,
            term_colors,
        })
    }

    /// Value of one object's free form at a point.
    #[inline]
    pub fn eval_object(&self, obj: u32, p: DVec3) -> f64 {
        let o = &self.objects[obj as usize];
        let mut v = o.base.eval(p);
        for r in self.object_perts(obj) {
            let q = r.q.eval(p);
            if q > 0.0 {
                v += r.f * q * q * q;
            }
        }
        v
    }

    /// Gradient of one object's free form at a point.
    pub fn grad_object(&self, obj: u32, p: DVec3) -> DVec3 {
        let o = &self.objects[obj as usize];
        let mut g = o.base.grad(p);
        for r in self.object_perts(obj) {
            let q = r.q.eval(p);
            if q > 0.0 {
                let k = 3.0 * r.f * q * q;
                g += k * r.q.grad(p);
            }
        }
        g
    }

    /// The index in [`Self::perts`] of a perturbation borrowed from it (the CPU's packets hold
    /// their active perturbations as references).
    #[inline]
    pub fn pert_index(&self, p: &FlatPert) -> usize {
        let i = (p as *const FlatPert as usize - self.perts.as_ptr() as usize)
            / std::mem::size_of::<FlatPert>();
        debug_assert!(std::ptr::eq(&self.perts[i], p));
        i
    }

    /// The albedo of a hit on object `obj` at `p`: its colour, or with per-term colours the
    /// blend of [`crate::paint`] over all of the object's terms.
    pub fn albedo(&self, obj: u32, p: DVec3) -> DVec3 {
        let o = &self.objects[obj as usize];
        match &self.term_colors {
            None => o.color,
            Some(colors) => {
                let mut paint = crate::paint::Paint::new(o.base.eval(p), o.color);
                let first = o.first as usize;
                for (k, r) in self.object_perts(obj).iter().enumerate() {
                    paint.add_q(r.f, r.q.eval(p), colors[first + k]);
                }
                paint.albedo(o.color)
            }
        }
    }

    /// The perturbations of one object.
    pub fn object_perts(&self, obj: u32) -> &[FlatPert] {
        let o = &self.objects[obj as usize];
        &self.perts[o.first as usize..(o.first + o.count) as usize]
    }

    /// The scene function (set operations applied) at a point, with its active operand.
    pub fn sample(&self, p: DVec3) -> Sample {
        self.run_program(|obj| self.eval_object(obj, p))
    }

    /// The scene function's value at a point.
    pub fn eval(&self, p: DVec3) -> f64 {
        self.sample(p).value
    }

    /// Unit outward normal `-∇F/|∇F|` of the active operand at a point (NaN if the gradient
    /// vanishes).
    pub fn normal(&self, p: DVec3) -> DVec3 {
        let s = self.sample(p);
        let g = self.grad_object(s.object, p);
        let k = if s.negated { 1.0 } else { -1.0 };
        let n = g.length();
        if n > 0.0 && n.is_finite() {
            k * g / n
        } else {
            DVec3::NAN
        }
    }

    /// Run the postfix program with a per-object value function.
    pub fn run_program(&self, mut value: impl FnMut(u32) -> f64) -> Sample {
        let mut stack: Vec<Sample> = Vec::with_capacity(self.stack_depth);
        for op in &self.program {
            match *op {
                Op::Push(o) => stack.push(Sample {
                    value: value(o),
                    object: o,
                    negated: false,
                }),
                op => {
                    let b = stack.pop().expect("well-formed program");
                    let a = stack.pop().expect("well-formed program");
                    stack.push(match op {
                        Op::Union => {
                            if b.value > a.value {
                                b
                            } else {
                                a
                            }
                        }
                        Op::Intersect => {
                            if b.value < a.value {
                                b
                            } else {
                                a
                            }
                        }
                        _ => {
                            let nb = Sample {
                                value: -b.value,
                                object: b.object,
                                negated: !b.negated,
                            };
                            if nb.value < a.value {
                                nb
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

    /// Size of the flat data in bytes, as the GPU backends store it (f32 coefficients).
    pub fn size_bytes(&self) -> usize {
        self.objects.len() * std::mem::size_of::<[f32; 16]>()
            + self.perts.len() * std::mem::size_of::<[f32; 12]>()
            + self.program.len() * 4
    }
}

fn emit(c: &Csg, n: usize, out: &mut Vec<Op>) -> Result<(), LowerError> {
    match c {
        Csg::Object(i) => {
            if *i >= n {
                return Err(LowerError::BadObject(*i, n));
            }
            out.push(Op::Push(*i as u32));
        }
        Csg::Union(a, b) | Csg::Intersection(a, b) | Csg::Difference(a, b) => {
            emit(a, n, out)?;
            emit(b, n, out)?;
            out.push(match c {
                Csg::Union(..) => Op::Union,
                Csg::Intersection(..) => Op::Intersect,
                _ => Op::Diff,
            });
        }
    }
    Ok(())
}

fn stack_depth(program: &[Op]) -> usize {
    let (mut d, mut m) = (0usize, 0usize);
    for op in program {
        match op {
            Op::Push(_) => {
                d += 1;
                m = m.max(d);
            }
            _ => d -= 1,
        }
    }
    m
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{FreeForm, Object, Perturbation};

    fn scene() -> Scene {
        let mut a = FreeForm::new(Quadric::sphere(DVec3::ZERO, 0.5));
        a.perturbations.push(Perturbation {
            quadric: Quadric::sphere(DVec3::new(0.5, 0.0, 0.0), 0.2),
            form_factor: 100.0,
        });
        let b = FreeForm::new(Quadric::sphere(DVec3::new(0.4, 0.0, 0.0), 0.3));
        let mut s = Scene::new("t", vec![Object::new(a), Object::new(b)]);
        s.combine = Some(Csg::Difference(
            Box::new(Csg::Object(0)),
            Box::new(Csg::Object(1)),
        ));
        s
    }

    #[test]
    fn lower_and_eval() {
        let s = scene();
        let f = FlatScene::lower(&s).unwrap();
        assert_eq!(f.program, vec![Op::Push(0), Op::Push(1), Op::Diff]);
        assert_eq!(f.stack_depth, 2);
        for p in [
            [0.0, 0.0, 0.0],
            [0.3, 0.1, 0.0],
            [-0.4, 0.0, 0.1],
            [0.55, 0.0, 0.0],
        ] {
            let a = s.objects[0].form.eval(DVec3::from_array(p));
            let b = s.objects[1].form.eval(DVec3::from_array(p));
            assert_eq!(f.eval(DVec3::from_array(p)), a.min(-b));
        }
        let smp = f.sample(DVec3::new(0.4, 0.0, 0.0));
        assert!(smp.negated && smp.object == 1);
    }

    #[test]
    fn empty_scene_is_an_error() {
        let s = Scene::new("e", vec![]);
        assert_eq!(FlatScene::lower(&s), Err(LowerError::Empty));
    }
}
