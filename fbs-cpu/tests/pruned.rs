//! Cells that only one object of a set-operation program reaches are solved as that object
//! alone (the program pruned per cell): away from the other objects, a scene of several
//! objects renders the pixels of a one-object scene bit for bit — depth, normals and colour —
//! with any packet width, under both cameras.

use fbs_core::glam::DVec3;
use fbs_core::{Camera, Csg, FlatScene, Frame, FreeForm, Object, Quadric, RayCaster, Scene, View};
use fbs_cpu::{CpuCaster, Packets};

fn render(scene: &Scene, view: &View, packets: Packets) -> Frame {
    let flat = FlatScene::lower(scene).unwrap();
    let mut c = CpuCaster::new(Some(1)).unwrap();
    c.set_packets(packets);
    c.render(&flat, view).unwrap()
}

fn object(q: Quadric, color: DVec3) -> Object {
    let mut o = Object::new(FreeForm::new(q));
    o.color = color;
    o
}

/// The pixels at least `margin` pixels from the image rectangle `[c0, c1] x [r0, r1]`
/// (where a second object is seen) agree bit for bit between `a` and `b`; returns how many
/// were hits.
fn same_away(a: &Frame, b: &Frame, w: usize, keep_out: [usize; 4], what: &str) -> usize {
    let [c0, c1, r0, r1] = keep_out;
    let mut hits = 0;
    for (i, (da, db)) in a.depth.iter().zip(&b.depth).enumerate() {
        let (r, c) = (i / w, i % w);
        if c + 1 >= c0 && c <= c1 + 1 && r + 1 >= r0 && r <= r1 + 1 {
            continue;
        }
        assert_eq!(
            da.to_bits(),
            db.to_bits(),
            "{what}: depth of pixel {c}, {r}"
        );
        assert_eq!(a.rgba[i], b.rgba[i], "{what}: colour of pixel {c}, {r}");
        let (na, nb) = (a.normals[i], b.normals[i]);
        assert_eq!(
            na.map(f32::to_bits),
            nb.map(f32::to_bits),
            "{what}: normal of {c}, {r}"
        );
        hits += da.is_finite() as usize;
    }
    hits
}

/// A ball with a small sphere beside it, united with it, subtracted from it (the small
/// sphere outside the ball: the difference is the ball) and intersected with a sphere holding
/// both: away from the small sphere, every pixel is the ball alone's.
#[test]
fn cells_one_object_reaches_are_the_one_object_scenes() {
    let ball = object(
        Quadric::ellipsoid(DVec3::new(0.0, 0.0, 0.0), DVec3::new(0.7, 0.6, 0.65)),
        DVec3::new(0.4, 0.6, 0.8),
    );
    let small = object(
        Quadric::sphere(DVec3::new(0.85, 0.8, 0.0), 0.12),
        DVec3::new(0.9, 0.3, 0.2),
    );
    let big = object(
        Quadric::sphere(DVec3::new(0.0, 0.0, 0.0), 2.0),
        DVec3::new(0.2, 0.9, 0.3),
    );
    let cameras = [
        ("orthographic", Camera::default()),
        (
            "perspective",
            Camera::perspective(
                DVec3::new(0.0, 0.0, 3.0),
                DVec3::new(0.0, 0.0, 0.0),
                DVec3::new(0.0, 1.0, 0.0),
                45.0,
            ),
        ),
    ];
    let (w, h) = (96usize, 80usize);
    for (cam, camera) in cameras {
        let mut view = View::new(w as u32, h as u32);
        view.camera = camera;
        let alone = Scene::new("ball", vec![ball.clone()]);
        // Where the small sphere is seen: its centre's pixel, a generous square around it.
        let rays = fbs_core::RayGen::new(&view.camera, w as u32, h as u32, None).unwrap();
        let (mut c0, mut r0, mut c1, mut r1) = (w, h, 0, 0);
        for r in 0..h {
            for c in 0..w {
                let ray = rays.ray(r as u32, c as u32);
                // Rays that pass within 0.3 of the small sphere's centre.
                let m = [0.85, 0.8, 0.0];
                let v = [
                    m[0] - ray.origin[0],
                    m[1] - ray.origin[1],
                    m[2] - ray.origin[2],
                ];
                let t = v[0] * ray.dir[0] + v[1] * ray.dir[1] + v[2] * ray.dir[2];
                let d2 = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]) - t * t;
                if d2 < 0.3 * 0.3 {
                    (c0, c1, r0, r1) = (c0.min(c), c1.max(c), r0.min(r), r1.max(r));
                }
            }
        }
        assert!(c0 <= c1, "{cam}: the small sphere is in view");
        let programs = [
            (
                "union",
                Csg::Union(Box::new(Csg::Object(0)), Box::new(Csg::Object(1))),
            ),
            (
                "difference",
                Csg::Difference(Box::new(Csg::Object(0)), Box::new(Csg::Object(1))),
            ),
            (
                "intersection",
                Csg::Intersection(
                    Box::new(Csg::Union(
                        Box::new(Csg::Object(0)),
                        Box::new(Csg::Object(1)),
                    )),
                    Box::new(Csg::Object(2)),
                ),
            ),
        ];
        for (name, combine) in programs {
            let mut s = Scene::new(name, vec![ball.clone(), small.clone(), big.clone()]);
            s.combine = Some(combine);
            for packets in [Packets::Off, Packets::best()] {
                let a = render(&alone, &view, packets);
                let b = render(&s, &view, packets);
                let what = format!("{cam} {name} {packets:?}");
                let hits = same_away(&a, &b, w, [c0, c1, r0, r1], &what);
                assert!(hits > w * h / 10, "{what}: only {hits} hits compared");
                // And at about the one-object scene's cost: the cells away from the small
                // sphere evaluate the ball's terms alone (not the three objects').
                let (ta, tb) = (a.stats.terms_evaluated, b.stats.terms_evaluated);
                eprintln!("{what}: terms {ta} alone, {tb} with the others");
                assert!(
                    tb * 2 < ta * 3,
                    "{what}: {tb} terms evaluated, the ball alone {ta}"
                );
            }
        }
    }
}
