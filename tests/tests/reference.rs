//! Tests of the reference itself: against closed forms, against brute-force dense sampling, and
//! the narrowness of its near-tangent test.

use fbs_core::glam::DVec3;
use fbs_core::{
    builtin, Camera, Csg, FlatScene, FreeForm, Object, Projection, Quadric, Ray, Scene, View,
};
use fbs_tests::Reference;

fn lower(objects: Vec<Quadric>, combine: Option<Csg>) -> FlatScene {
    let mut s = Scene::new(
        "t",
        objects
            .into_iter()
            .map(|q| Object::new(FreeForm::new(q)))
            .collect(),
    );
    s.combine = combine;
    FlatScene::lower(&s).unwrap()
}

/// Entry and exit of a ray through the ellipsoid `Σ ((X - c)_i / r_i)² <= 1` (scaled to the unit
/// sphere), with the outward normals there.
fn ellipsoid_span(ray: &Ray, c: DVec3, r: DVec3) -> Option<(f64, f64)> {
    let o = (ray.origin - c) / r;
    let d = ray.dir / r;
    let (a, b, k) = (d.dot(d), 2.0 * o.dot(d), o.dot(o) - 1.0);
    let disc = b * b - 4.0 * a * k;
    if disc < 0.0 {
        return None;
    }
    let s = disc.sqrt();
    Some(((-b - s) / (2.0 * a), (-b + s) / (2.0 * a)))
}

fn ellipsoid_normal(p: DVec3, c: DVec3, r: DVec3) -> DVec3 {
    ((p - c) / (r * r)).normalize()
}

/// The first point of `[lo, hi]` inside `[tmin, tmax]`, if any.
fn first_in(lo: f64, hi: f64, ray: &Ray) -> Option<f64> {
    let lo = lo.max(ray.tmin);
    (lo <= hi.min(ray.tmax)).then_some(lo)
}

/// Compare every pixel with a closed form; pixels whose closed form is within `1e-7` (in t) of a
/// tangency are skipped (returns how many were compared).
fn against_closed_form(
    flat: &FlatScene,
    view: &View,
    closed: impl Fn(&Ray) -> (Option<(f64, DVec3)>, bool),
) -> usize {
    let r = Reference::render(flat, view).unwrap();
    let mut compared = 0;
    for row in 0..view.height {
        for col in 0..view.width {
            let ray = r.ray(row, col);
            let (want, delicate) = closed(&ray);
            if delicate {
                continue;
            }
            compared += 1;
            match (want, r.hit(row, col)) {
                (None, None) => {}
                (Some((t, n)), Some(h)) => {
                    assert!(
                        (h.t - t).abs() < 1e-11,
                        "({row}, {col}): t {} vs closed form {t}",
                        h.t
                    );
                    for i in 0..3 {
                        assert!(
                            (h.normal[i] - n[i]).abs() < 1e-8,
                            "({row}, {col}): n {:?} vs {n:?}",
                            h.normal
                        );
                    }
                }
                (w, h) => panic!("({row}, {col}): closed form {w:?}, reference {h:?}"),
            }
        }
    }
    compared
}

fn ellipsoid_closed(c: DVec3, r: DVec3) -> impl Fn(&Ray) -> (Option<(f64, DVec3)>, bool) {
    move |ray| match ellipsoid_span(ray, c, r) {
        None => (None, false),
        Some((t0, t1)) => {
            let delicate =
                (t1 - t0) < 1e-6 || (t0 - ray.tmin).abs() < 1e-9 || (t1 - ray.tmax).abs() < 1e-9;
            let hit = first_in(t0, t1, ray).map(|t| {
                let n = if t == ray.tmin && t > t0 {
                    ray.entry_normal
                } else {
                    ellipsoid_normal(ray.at(t), c, r)
                };
                (t, n)
            });
            (hit, delicate)
        }
    }
}

#[test]
fn sphere_and_ellipsoid_match_closed_forms() {
    let (c, r) = (DVec3::new(0.1, -0.2, 0.05), DVec3::splat(0.6));
    let flat = lower(vec![Quadric::sphere(c, 0.6)], None);
    assert!(against_closed_form(&flat, &View::new(61, 47), ellipsoid_closed(c, r)) > 2800);

    let (c, r) = (DVec3::new(-0.1, 0.15, 0.2), DVec3::new(0.8, 0.35, 0.5));
    let flat = lower(vec![Quadric::ellipsoid(c, r)], None);
    assert!(against_closed_form(&flat, &View::new(64, 64), ellipsoid_closed(c, r)) > 4000);

    // perspective
    let persp = Camera {
        projection: Projection::Perspective {
            eye: DVec3::new(0.5, 0.8, 3.0),
            target: DVec3::ZERO,
            up: DVec3::new(0.0, 1.0, 0.0),
            fov_y: 35.0,
        },
    };
    let view = View {
        camera: persp,
        ..View::new(50, 40)
    };
    assert!(against_closed_form(&flat, &view, ellipsoid_closed(c, r)) > 1900);

    // the cut face: a sphere of radius 1.2 contains the front face's centre
    let (c, r) = (DVec3::ZERO, DVec3::splat(1.2));
    let flat = lower(vec![Quadric::sphere(c, 1.2)], None);
    assert!(against_closed_form(&flat, &View::new(40, 40), ellipsoid_closed(c, r)) > 1500);
    let rf = Reference::render(&flat, &View::new(40, 40)).unwrap();
    let h = rf.hit(20, 20).unwrap();
    assert_eq!((h.t, h.normal, h.surface), (0.0, DVec3::Z, None));
}

#[test]
fn plane_and_cylinder_match_closed_forms() {
    let n = DVec3::new(0.3, -0.2, 1.0).normalize();
    let offset = 0.15;
    let flat = lower(vec![Quadric::plane(n, offset).unwrap()], None);
    let closed = |ray: &Ray| {
        // inside where n·X <= offset
        let (no, nd) = (n.dot(ray.origin), n.dot(ray.dir));
        let t = (offset - no) / nd;
        let inside_at = |t: f64| n.dot(ray.at(t)) <= offset;
        if inside_at(ray.tmin) {
            return (
                Some((ray.tmin, ray.entry_normal)),
                (t - ray.tmin).abs() < 1e-9,
            );
        }
        (
            first_in(t, t, ray).map(|t| (t, n)),
            (t - ray.tmax).abs() < 1e-9,
        )
    };
    assert_eq!(
        against_closed_form(&flat, &View::new(48, 32), closed),
        48 * 32
    );

    let (c, axis, rad) = (
        DVec3::new(0.1, 0.0, -0.1),
        DVec3::new(1.0, 0.4, 0.3).normalize(),
        0.35,
    );
    let flat = lower(vec![Quadric::cylinder(c, axis, rad).unwrap()], None);
    let closed = |ray: &Ray| {
        let perp = |v: DVec3| v - v.dot(axis) * axis;
        let (o, d) = (perp(ray.origin - c), perp(ray.dir));
        let (a, b, k) = (d.dot(d), 2.0 * o.dot(d), o.dot(o) - rad * rad);
        let disc = b * b - 4.0 * a * k;
        if disc < 0.0 {
            return (None, false);
        }
        let (t0, t1) = (
            (-b - disc.sqrt()) / (2.0 * a),
            (-b + disc.sqrt()) / (2.0 * a),
        );
        let delicate =
            t1 - t0 < 1e-6 || (t0 - ray.tmin).abs() < 1e-9 || (t1 - ray.tmax).abs() < 1e-9;
        let hit = first_in(t0, t1, ray).map(|t| {
            if t == ray.tmin && t > t0 {
                (t, ray.entry_normal)
            } else {
                (t, perp(ray.at(t) - c).normalize())
            }
        });
        (hit, delicate)
    };
    assert!(against_closed_form(&flat, &View::new(64, 48), closed) > 3000);
}

#[test]
fn set_operations_match_closed_forms() {
    let (ca, ra, cb, rb) = ([-0.2, 0.0, 0.0], 0.55, [0.25, 0.1, 0.3], 0.45);
    let qa = Quadric::sphere(DVec3::from_array(ca), ra);
    let qb = Quadric::sphere(DVec3::from_array(cb), rb);
    type Op = fn(Box<Csg>, Box<Csg>) -> Csg;
    let ops: [(Op, &str); 3] = [
        (Csg::Union, "union"),
        (Csg::Intersection, "intersection"),
        (Csg::Difference, "difference"),
    ];
    for (op, what) in ops {
        let flat = lower(
            vec![qa, qb],
            Some(op(Box::new(Csg::Object(0)), Box::new(Csg::Object(1)))),
        );
        let closed = |ray: &Ray| {
            let a = ellipsoid_span(ray, DVec3::from_array(ca), DVec3::splat(ra));
            let b = ellipsoid_span(ray, DVec3::from_array(cb), DVec3::splat(rb));
            let near = |x: f64, y: f64| (x - y).abs() < 1e-7;
            let mut delicate = false;
            for s in [a, b].into_iter().flatten() {
                delicate |= s.1 - s.0 < 1e-6;
            }
            if let (Some(a), Some(b)) = (a, b) {
                delicate |= near(a.0, b.0) || near(a.0, b.1) || near(a.1, b.0) || near(a.1, b.1);
            }
            let na = |t: f64| ellipsoid_normal(ray.at(t), DVec3::from_array(ca), DVec3::splat(ra));
            let nb = |t: f64| ellipsoid_normal(ray.at(t), DVec3::from_array(cb), DVec3::splat(rb));
            let hit = match (what, a, b) {
                (_, None, None) => None,
                ("union", Some(a), None) | ("difference", Some(a), None) => Some((a.0, na(a.0))),
                ("union", None, Some(b)) => Some((b.0, nb(b.0))),
                ("union", Some(a), Some(b)) => Some(if a.0 <= b.0 {
                    (a.0, na(a.0))
                } else {
                    (b.0, nb(b.0))
                }),
                ("intersection", Some(a), Some(b)) => {
                    let (lo, hi) = (a.0.max(b.0), a.1.min(b.1));
                    (lo <= hi).then(|| {
                        if a.0 >= b.0 {
                            (lo, na(lo))
                        } else {
                            (lo, nb(lo))
                        }
                    })
                }
                ("difference", Some(a), Some(b)) => {
                    if a.0 < b.0 || a.0 > b.1 {
                        Some((a.0, na(a.0)))
                    } else if b.1 < a.1 {
                        // the inside of b, seen from inside a: b's normal, reversed
                        Some((b.1, nb(b.1).map(|v| -v)))
                    } else {
                        None
                    }
                }
                _ => None,
            };
            (hit, delicate)
        };
        let n = against_closed_form(&flat, &View::new(64, 48), closed);
        assert!(n > 3000, "{what}: only {n} pixels compared");
    }
}

/// The first `t` where the scene is solid, by dense sampling of `flat.eval` at `steps + 1` points
/// and bisection of the first sign change.
fn brute_force(flat: &FlatScene, ray: &Ray, steps: usize) -> Option<f64> {
    if ray.tmin > ray.tmax {
        return None;
    }
    let f = |t: f64| flat.eval(ray.at(t));
    if f(ray.tmin) >= 0.0 {
        return Some(ray.tmin);
    }
    let dt = (ray.tmax - ray.tmin) / steps as f64;
    let mut prev = ray.tmin;
    for i in 1..=steps {
        let t = if i == steps {
            ray.tmax
        } else {
            ray.tmin + i as f64 * dt
        };
        if f(t) >= 0.0 {
            let (mut a, mut b) = (prev, t);
            while b - a > 1e-14 {
                let m = 0.5 * (a + b);
                if f(m) >= 0.0 {
                    b = m;
                } else {
                    a = m;
                }
            }
            return Some(b);
        }
        prev = t;
    }
    None
}

/// Compare with brute force on a grid of pixels; disagreements must be near-tangent at 1e-6
/// (a span thinner than the sampling step), and rare.
fn against_brute_force(scene: Scene, view: View, stride: u32) {
    let flat = FlatScene::lower(&scene).unwrap();
    let r = Reference::render(&flat, &view).unwrap();
    let (mut compared, mut hits, mut excused) = (0, 0, 0);
    for row in (stride / 2..view.height).step_by(stride as usize) {
        for col in (stride / 3..view.width).step_by(stride as usize) {
            let ray = r.ray(row, col);
            let bf = brute_force(&flat, &ray, 100_000);
            let rh = r.hit(row, col).map(|h| h.t);
            compared += 1;
            hits += rh.is_some() as usize;
            let agree = match (bf, rh) {
                (None, None) => true,
                (Some(a), Some(b)) => (a - b).abs() < 1e-9,
                _ => false,
            };
            if !agree {
                assert!(
                    r.near_tangent(row, col, 1e-6),
                    "{}: ({row}, {col}): brute force {bf:?}, reference {rh:?}",
                    scene.name
                );
                excused += 1;
            }
        }
    }
    assert!(
        hits > compared / 10,
        "{}: too few hits ({hits} of {compared})",
        scene.name
    );
    assert!(
        excused <= 1,
        "{}: {excused} near-tangent disagreements",
        scene.name
    );
}

#[test]
fn perturbed_scenes_match_brute_force() {
    against_brute_force(builtin::bumps(40), View::new(64, 64), 6);
    against_brute_force(builtin::paper(120), View::new(64, 48), 8);
    for name in [
        "difference_perturbed",
        "nested_csg",
        "quadric_perturbations",
        "perspective_csg",
        "perspective_eye_in_bounds",
        "explicit_bounds",
        "plane_terrain",
    ] {
        let (scene, view) = (fbs_tests::case(name).unwrap().build)();
        against_brute_force(scene, view, 9);
    }
}

#[test]
fn visible_normals_face_the_viewer() {
    for c in fbs_tests::cases() {
        let (scene, view) = (c.build)();
        let flat = FlatScene::lower(&scene).unwrap();
        let r = Reference::render(&flat, &view).unwrap();
        for row in 0..view.height {
            for col in 0..view.width {
                if let Some(h) = r.hit(row, col) {
                    let d = h.normal.dot(r.ray(row, col).dir);
                    assert!(
                        d <= 1e-6,
                        "{}: ({row}, {col}) normal {:?} faces away ({d})",
                        c.name,
                        h.normal
                    );
                    assert!((h.normal.length() - 1.0).abs() < 1e-12);
                }
            }
        }
    }
}

#[test]
fn near_tangent_flags_silhouettes_only() {
    // a 1x1 image: the one ray runs along the z axis; a sphere of radius 0.5 about (0.5 + s, 0, 0)
    // passes at distance s from it
    let one = |s: f64| {
        let flat = lower(
            vec![Quadric::sphere(DVec3::new(0.5 + s, 0.0, 0.0), 0.5)],
            None,
        );
        let r = Reference::render(&flat, &View::new(1, 1)).unwrap();
        (r.hit(0, 0).is_some(), r.near_tangent(0, 0, 1e-5))
    };
    assert_eq!(one(1e-7), (false, true));
    assert_eq!(one(-1e-7), (true, true));
    assert_eq!(one(2e-5), (false, false));
    assert_eq!(one(-0.3), (true, false));

    // over whole images: a band about 2δ wide along the silhouettes
    for (name, limit) in [
        ("sphere", 4),
        ("bumps_and_dents", 24),
        ("difference", 6),
        ("sphere_cut_face", 4),
        ("nested_csg", 8),
        ("paper_256", 12),
        ("bumps_16", 12),
    ] {
        let (scene, view) = (fbs_tests::case(name).unwrap().build)();
        let flat = FlatScene::lower(&scene).unwrap();
        let r = Reference::render(&flat, &view).unwrap();
        let n = r.tangent_mask(1e-4).iter().filter(|&&b| b).count();
        println!(
            "{name}: {n} near-tangent pixels at δ = 1e-4 of {}",
            view.pixels()
        );
        assert!(n <= limit, "{name}: {n} near-tangent pixels");
    }
}
