//! The CPU backend against closed-form depths (plain quadrics, solved exactly per ray) and
//! against a dense f64 search along each ray (perturbed surfaces).

use fbs_core::glam::DVec3;
use fbs_core::{
    affine_from_srt, Camera, Csg, FlatScene, FreeForm, Object, Perturbation, Projection, Quadric,
    RayCaster, RayGen, Scene, View,
};
use fbs_cpu::CpuCaster;

/// The set {t in [t0, t1] : q(t) >= 0} of a ray quadratic, as sorted disjoint intervals.
fn quadric_set(a: f64, b: f64, c: f64, t0: f64, t1: f64) -> Vec<(f64, f64)> {
    let clip = |v: Vec<(f64, f64)>| -> Vec<(f64, f64)> {
        v.into_iter()
            .map(|(l, h)| (l.max(t0), h.min(t1)))
            .filter(|(l, h)| l <= h)
            .collect()
    };
    if a.abs() < 1e-300 {
        if b.abs() < 1e-300 {
            return if c >= 0.0 { vec![(t0, t1)] } else { vec![] };
        }
        let r = -c / b;
        return clip(if b > 0.0 {
            vec![(r, f64::INFINITY)]
        } else {
            vec![(f64::NEG_INFINITY, r)]
        });
    }
    let disc = b * b - 4.0 * a * c;
    if disc < 0.0 {
        return if a > 0.0 { vec![(t0, t1)] } else { vec![] };
    }
    let sq = disc.sqrt();
    let q = -0.5 * (b + b.signum() * sq);
    let (mut r0, mut r1) = (q / a, c / q);
    if r0 > r1 {
        std::mem::swap(&mut r0, &mut r1);
    }
    clip(if a < 0.0 {
        vec![(r0, r1)]
    } else {
        vec![(f64::NEG_INFINITY, r0), (r1, f64::INFINITY)]
    })
}

fn intersect(a: &[(f64, f64)], b: &[(f64, f64)]) -> Vec<(f64, f64)> {
    let mut out = Vec::new();
    for &(l0, h0) in a {
        for &(l1, h1) in b {
            let (l, h) = (l0.max(l1), h0.min(h1));
            if l <= h {
                out.push((l, h));
            }
        }
    }
    out.sort_by(|x, y| x.0.total_cmp(&y.0));
    out
}

/// Closed-form first hit of the intersection of plain quadrics; also how close the ray is to a
/// tangency (smallest |discriminant| scaled), to excuse silhouette pixels.
fn closed_form(quadrics: &[Quadric], g: &RayGen, row: u32, col: u32) -> (Option<f64>, f64) {
    let ray = g.ray(row, col);
    if !ray.is_live() {
        return (None, f64::INFINITY);
    }
    let mut set = vec![(ray.tmin, ray.tmax)];
    let mut margin = f64::INFINITY;
    for q in quadrics {
        let r = q.along(ray.origin, ray.dir);
        let disc = r.b * r.b - 4.0 * r.a * r.c;
        if r.a.abs() > 1e-12 {
            margin = margin.min(disc.abs() / (4.0 * r.a.abs()));
        }
        set = intersect(&set, &quadric_set(r.a, r.b, r.c, ray.tmin, ray.tmax));
    }
    (set.first().map(|s| s.0), margin)
}

fn check_against_closed_form(scene: Scene, quadrics: &[Quadric], view: View) {
    check_method(scene.clone(), quadrics, view, fbs_cpu::Method::Taylor);
    check_method(scene, quadrics, view, fbs_cpu::Method::Analytic);
}

fn check_method(scene: Scene, quadrics: &[Quadric], view: View, method: fbs_cpu::Method) {
    let flat = FlatScene::lower(&scene).unwrap();
    let g = RayGen::new(&view.camera, view.width, view.height, scene.bounds).unwrap();
    for threads in [1, 2] {
        let mut cpu = CpuCaster::with_method(Some(threads), method).unwrap();
        let frame = cpu.render(&flat, &view).unwrap();
        let (mut max_err, mut mask_diff, mut hits) = (0.0f64, 0, 0);
        for row in 0..view.height {
            for col in 0..view.width {
                let (exact, margin) = closed_form(quadrics, &g, row, col);
                let got = frame.depth[(row * view.width + col) as usize];
                // Silhouette pixels: the ray is within 1e-9 of a tangency.
                let near_tangent = margin < 1e-9;
                match (exact, got.is_nan()) {
                    (Some(t), false) => {
                        hits += 1;
                        if !near_tangent {
                            max_err = max_err.max((t - got as f64).abs());
                        }
                    }
                    (None, true) => {}
                    _ if near_tangent => {}
                    _ => {
                        if mask_diff < 5 {
                            eprintln!(
                                "pixel ({row}, {col}): exact {exact:?}, got {got}, margin {margin}"
                            );
                        }
                        mask_diff += 1
                    }
                }
            }
        }
        let m = method.name();
        assert!(hits > 0, "{} ({m}): nothing hit", scene.name);
        assert_eq!(
            mask_diff, 0,
            "{} ({m}): hit masks differ on {mask_diff} pixels",
            scene.name
        );
        assert!(
            max_err <= 1e-5,
            "{} ({m}): max depth error {max_err}",
            scene.name
        );
    }
}

fn single(name: &str, q: Quadric) -> Scene {
    Scene::new(name, vec![Object::new(FreeForm::new(q))])
}

#[test]
fn sphere_depth_is_exact() {
    let q = Quadric::sphere(DVec3::ZERO, 0.8);
    check_against_closed_form(single("sphere", q), &[q], View::new(200, 160));
}

#[test]
fn ellipsoid_depth_is_exact() {
    let q = Quadric::ellipsoid(DVec3::new(0.1, -0.05, 0.0), DVec3::new(0.7, 0.4, 0.55));
    check_against_closed_form(single("ellipsoid", q), &[q], View::new(173, 131));
}

#[test]
fn transformed_cylinder_section_is_exact() {
    // A finite cylinder: the infinite cylinder cut by two planes, rotated and moved.
    let m = affine_from_srt(
        DVec3::ONE,
        DVec3::new(35.0, -20.0, 15.0),
        DVec3::new(0.05, 0.1, -0.1),
    );
    let cyl = Quadric::cylinder(DVec3::ZERO, DVec3::new(0.0, 1.0, 0.0), 0.35)
        .unwrap()
        .transformed(&m);
    let top = Quadric::plane(DVec3::new(0.0, 1.0, 0.0), 0.5)
        .unwrap()
        .transformed(&m);
    let bottom = Quadric::plane(DVec3::new(0.0, -1.0, 0.0), 0.5)
        .unwrap()
        .transformed(&m);
    let objs = [cyl, top, bottom]
        .map(|q| Object::new(FreeForm::new(q)))
        .to_vec();
    let mut scene = Scene::new("cylinder-section", objs);
    scene.combine = Some(Csg::Intersection(
        Box::new(Csg::Intersection(
            Box::new(Csg::Object(0)),
            Box::new(Csg::Object(1)),
        )),
        Box::new(Csg::Object(2)),
    ));
    check_against_closed_form(scene, &[cyl, top, bottom], View::new(160, 160));
}

#[test]
fn perspective_sphere_is_exact() {
    let q = Quadric::sphere(DVec3::new(0.1, 0.0, 0.0), 0.6);
    let mut view = View::new(120, 90);
    view.camera = Camera {
        projection: Projection::Perspective {
            eye: DVec3::new(0.5, 0.8, 3.0),
            target: DVec3::ZERO,
            up: DVec3::new(0.0, 1.0, 0.0),
            fov_y: 35.0,
        },
    };
    check_against_closed_form(single("persp", q), &[q], view);
}

/// First t with F >= 0 by dense sampling and bisection, and whether it is a clean crossing.
fn dense_first_hit(
    flat: &FlatScene,
    g: &RayGen,
    row: u32,
    col: u32,
    samples: usize,
) -> (Option<f64>, bool) {
    let ray = g.ray(row, col);
    if !ray.is_live() {
        return (None, true);
    }
    let f = |t: f64| flat.eval(ray.at(t));
    let mut prev = f(ray.tmin);
    if prev >= 0.0 {
        return (Some(ray.tmin), true);
    }
    let dt = (ray.tmax - ray.tmin) / samples as f64;
    let mut best = prev;
    for k in 1..=samples {
        let t = ray.tmin + dt * k as f64;
        let v = f(t);
        best = best.max(v);
        if v >= 0.0 {
            let (mut lo, mut hi) = (t - dt, t);
            for _ in 0..60 {
                let m = 0.5 * (lo + hi);
                if f(m) >= 0.0 {
                    hi = m;
                } else {
                    lo = m;
                }
            }
            // A grazing crossing: the slope is tiny relative to the gradient.
            let p = ray.at(hi);
            let n = flat.normal(p);
            let clean = (n[0] * ray.dir[0] + n[1] * ray.dir[1] + n[2] * ray.dir[2]).abs() > 0.05;
            return (Some(hi), clean);
        }
        prev = v;
    }
    let _ = prev;
    // Missed: clean unless it came close to zero (a near tangency).
    (None, best < -1e-3)
}

#[test]
fn perturbed_surfaces_match_dense_search() {
    let mut form = FreeForm::new(Quadric::sphere(DVec3::ZERO, 0.6));
    for (i, c) in [
        [0.0, 0.0, 0.6],
        [0.35, 0.3, 0.4],
        [-0.4, -0.2, 0.4],
        [0.1, -0.45, 0.35],
    ]
    .iter()
    .enumerate()
    {
        let r: f64 = 0.22;
        let f = if i % 2 == 0 { 0.12 } else { -0.1 } / r.powi(6);
        form.perturbations.push(Perturbation {
            quadric: Quadric::sphere(DVec3::from_array(*c), r),
            form_factor: f,
        });
    }
    let mut scenes = vec![
        Scene::new("blob", vec![Object::new(form)]),
        fbs_core::builtin::paper(64),
    ];
    scenes.push(fbs_core::builtin::bumps(16));
    for scene in scenes {
        let flat = FlatScene::lower(&scene).unwrap();
        let view = View::new(64, 48);
        let g = RayGen::new(&view.camera, view.width, view.height, None).unwrap();
        let frame = CpuCaster::new(Some(2))
            .unwrap()
            .render(&flat, &view)
            .unwrap();
        let mut max_err = 0.0f64;
        let mut checked = 0;
        for row in 0..view.height {
            for col in 0..view.width {
                let (exact, clean) = dense_first_hit(&flat, &g, row, col, 20_000);
                if !clean {
                    continue;
                }
                let got = frame.depth[(row * view.width + col) as usize];
                match exact {
                    Some(t) => {
                        assert!(
                            !got.is_nan(),
                            "{}: missed hit at ({row}, {col}), t = {t}",
                            scene.name
                        );
                        max_err = max_err.max((t - got as f64).abs());
                        checked += 1;
                    }
                    None => assert!(
                        got.is_nan(),
                        "{}: false hit at ({row}, {col}): {got}",
                        scene.name
                    ),
                }
            }
        }
        assert!(checked > 100);
        assert!(max_err <= 1e-5, "{}: max depth error {max_err}", scene.name);
    }
}

#[test]
fn any_thread_count_gives_the_same_bits() {
    let flat = FlatScene::lower(&fbs_core::builtin::paper(256)).unwrap();
    let view = View::new(96, 80);
    let reference = CpuCaster::new(Some(1))
        .unwrap()
        .render(&flat, &view)
        .unwrap();
    for threads in [2, 3, 7] {
        let f = CpuCaster::new(Some(threads))
            .unwrap()
            .render(&flat, &view)
            .unwrap();
        assert_eq!(f.rgba, reference.rgba);
        assert_eq!(
            f.depth.iter().map(|d| d.to_bits()).collect::<Vec<_>>(),
            reference
                .depth
                .iter()
                .map(|d| d.to_bits())
                .collect::<Vec<_>>()
        );
        assert_eq!(f.stats.cell_tests, reference.stats.cell_tests);
    }
}

#[test]
fn zero_threads_is_an_error() {
    assert!(CpuCaster::new(Some(0)).is_err());
}

#[test]
fn tiny_field_of_view_terminates() {
    // A pixel footprint far below the depth precision: depth splits must stop at epsilon.
    let q = Quadric::sphere(DVec3::ZERO, 0.5);
    let flat = FlatScene::lower(&single("tiny-fov", q)).unwrap();
    let mut view = View::new(8, 6);
    view.camera = Camera {
        projection: Projection::Perspective {
            eye: DVec3::new(0.0, 0.0, 3.0),
            target: DVec3::ZERO,
            up: DVec3::new(0.0, 1.0, 0.0),
            fov_y: 1e-20,
        },
    };
    let frame = CpuCaster::new(Some(1))
        .unwrap()
        .render(&flat, &view)
        .unwrap();
    for d in &frame.depth {
        assert!((*d as f64 - 2.5).abs() < 1e-5, "{d}");
    }
}
