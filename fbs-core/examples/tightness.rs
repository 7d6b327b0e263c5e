//! How tight are the enclosures? For cells of several sizes centred near the surfaces of a few
//! scenes, compare the width of the Taylor enclosure and of plain interval arithmetic with the
//! true range of the scene function over the cell (estimated from below by dense sampling, so the
//! ratios printed are upper bounds of the over-estimation).
//!
//! `cargo run --release -p fbs-core --example tightness`

use fbs_core::bound::{enclose_scene, Cell, IntervalMethod, PaperTaylorMethod, TaylorMethod};
use fbs_core::builtin::SplitMix64;
use fbs_core::glam::DVec3;
use fbs_core::{affine_from_srt, FlatScene, FreeForm, Object, Quadric, Scene};

fn sampled_range(s: &FlatScene, c: &Cell, rng: &mut SplitMix64) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    let n = 12;
    for i in 0..=n {
        for j in 0..=n {
            for k in 0..=n {
                let f = |a: usize| -1.0 + 2.0 * a as f64 / n as f64;
                let p = [
                    c.center[0] + c.half[0] * f(i),
                    c.center[1] + c.half[1] * f(j),
                    c.center[2] + c.half[2] * f(k),
                ];
                let v = s.eval(DVec3::from_array(p));
                lo = lo.min(v);
                hi = hi.max(v);
            }
        }
    }
    for _ in 0..500 {
        let p = [
            c.center[0] + c.half[0] * rng.range(-1.0, 1.0),
            c.center[1] + c.half[1] * rng.range(-1.0, 1.0),
            c.center[2] + c.half[2] * rng.range(-1.0, 1.0),
        ];
        let v = s.eval(DVec3::from_array(p));
        lo = lo.min(v);
        hi = hi.max(v);
    }
    (lo, hi)
}

fn main() {
    let rotated = {
        let q = Quadric::ellipsoid(DVec3::ZERO, DVec3::new(0.8, 0.3, 0.5)).transformed(
            &affine_from_srt(DVec3::ONE, DVec3::new(30.0, 45.0, 20.0), DVec3::ZERO),
        );
        Scene::new("rotated-ellipsoid", vec![Object::new(FreeForm::new(q))])
    };
    let scenes = [
        fbs_core::builtin::sphere(),
        rotated,
        fbs_core::builtin::paper(64),
        fbs_core::builtin::bumps(64),
    ];
    println!("| scene | cell half-width | Taylor (fbs) / true range | paper's form / true range | interval / true range |");
    println!("|---|---|---|---|---|");
    for scene in &scenes {
        let flat = FlatScene::lower(scene).unwrap();
        for h in [0.2, 0.05, 0.01, 0.002] {
            let mut rng = SplitMix64(42);
            let (mut rt, mut rp, mut ri, mut n) = (0.0, 0.0, 0.0, 0);
            let mut tries = 0;
            while n < 200 && tries < 200_000 {
                tries += 1;
                // A cell centred near the surface: a random point on a ray, kept if F is small.
                let c = [
                    rng.range(-0.9, 0.9),
                    rng.range(-0.9, 0.9),
                    rng.range(-0.9, 0.9),
                ];
                if flat.eval(DVec3::from_array(c)).abs() > 4.0 * h {
                    continue;
                }
                let cell = Cell {
                    center: DVec3::from_array(c),
                    half: DVec3::splat(h),
                };
                let (lo, hi) = sampled_range(&flat, &cell, &mut rng);
                if hi - lo <= 0.0 {
                    continue;
                }
                let t = enclose_scene::<TaylorMethod>(&flat, &cell);
                let i = enclose_scene::<IntervalMethod>(&flat, &cell);
                let pf = enclose_scene::<PaperTaylorMethod>(&flat, &cell);
                rp += pf.width() / (hi - lo);
                rt += t.width() / (hi - lo);
                ri += i.width() / (hi - lo);
                n += 1;
            }
            let (rt, rp, ri) = (rt / n as f64, rp / n as f64, ri / n as f64);
            println!("| {} | {h} | {rt:.2} | {rp:.2} | {ri:.2} |", scene.name);
        }
    }
}
