//! The hit record of a ray: its depth, the unit outward normal of the set-operation program's
//! active operand there (or the bounds' entry face at the ray's entry), and that operand's
//! object for the colour.

use fbs_core::{FlatScene, Op, Ray};
use glam::DVec3;

/// A resolved pixel.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hit {
    /// Ray parameter of the hit.
    pub t: f64,
    /// Unit outward normal.
    pub normal: DVec3,
    /// The active object.
    pub object: u32,
    /// The albedo: the object's colour, or with per-term colours their blend at the hit
    /// ([`fbs_core::paint`]).
    pub albedo: DVec3,
}

/// A perturbation's Q at a point ([`fbs_core::Isotropic::eval`] for a sphere-shaped one, as
/// the packets evaluate it).
#[inline(always)]
pub(crate) fn pert_value(p: &fbs_core::FlatPert, x: DVec3) -> f64 {
    match &p.iso {
        Some(s) => s.eval(x),
        None => p.q.eval(x),
    }
}

/// A perturbation's ∇Q at a point ([`fbs_core::Isotropic::grad`] for a sphere-shaped one).
#[inline(always)]
pub(crate) fn pert_grad(p: &fbs_core::FlatPert, x: DVec3) -> DVec3 {
    match &p.iso {
        Some(s) => s.grad(x),
        None => p.q.grad(x),
    }
}

/// The hit record at parameter t: normal of the active operand of `program` (the scene's, or
/// the one object it reduces to in a cell: [`crate::enclose::prune`]; perturbations
/// restricted to `active`, the ones that can be non-zero here), or the entry face at the ray's
/// entry.
#[inline]
pub fn hit_at(
    scene: &FlatScene,
    program: &[Op],
    ray: &Ray,
    t: f64,
    active: &[u32],
    vals: &mut Vec<f64>,
) -> Hit {
    let p = ray.at(t);
    let (s, g) = match (program, active) {
        // One object, no perturbation: the gradient of its base (what `active_gradient` gives).
        ([Op::Push(o)], []) => (
            fbs_core::Sample {
                value: f64::NAN,
                object: *o,
                negated: false,
            },
            scene.objects[*o as usize].base.grad(p),
        ),
        _ => active_gradient(scene, program, p, active, vals),
    };
    let albedo = albedo(scene, s.object, p, active);
    if t <= ray.tmin {
        return Hit {
            t,
            normal: ray.entry_normal,
            object: s.object,
            albedo,
        };
    }
    let sign = if s.negated { 1.0 } else { -1.0 };
    let len = g.length();
    let normal = if len > 0.0 && len.is_finite() {
        // One division (the packets' hit records divide once per lane, too).
        g * (sign / len)
    } else {
        -ray.dir
    };
    Hit {
        t,
        normal,
        object: s.object,
        albedo,
    }
}

/// The albedo of a hit on object `obj` at `p`, the perturbations restricted to `active`
/// (the others are zero there, so the blend is [`FlatScene::albedo`]'s).
#[inline]
pub(crate) fn albedo(scene: &FlatScene, obj: u32, p: DVec3, active: &[u32]) -> DVec3 {
    let o = &scene.objects[obj as usize];
    let Some(colors) = &scene.term_colors else {
        return o.color;
    };
    let mut paint = fbs_core::paint::Paint::new(o.base.eval(p), o.color);
    for &i in active {
        let r = &scene.perts[i as usize];
        if r.object == obj {
            paint.add_q(r.f, pert_value(r, p), colors[i as usize]);
        }
    }
    paint.albedo(o.color)
}

/// The active operand of the set-operation program `program` (of `scene`'s objects) at `p`
/// (its value in `Sample::value`, up to sign) and the gradient of that operand's free form,
/// with perturbations restricted to `active`.
pub(crate) fn active_gradient(
    scene: &FlatScene,
    program: &[Op],
    p: DVec3,
    active: &[u32],
    vals: &mut Vec<f64>,
) -> (fbs_core::Sample, DVec3) {
    let s = if let [Op::Push(o)] = program[..] {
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
        // A program of several operands is the scene's (a pruned one is a single object).
        debug_assert_eq!(program, &scene.program[..]);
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
