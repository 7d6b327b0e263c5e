//! The wgpu backend against the f64 CPU backend on built-in scenes: same hit mask (away from
//! silhouettes), depth within 1e-4, normals within 0.5°. Needs an adapter (lavapipe will do):
//! without one these tests fail, they do not skip.
//!
//! `cargo test --release -p fbs-wgpu --test against_cpu -- --nocapture` prints the measured
//! differences (the numbers quoted in the crate docs).

use fbs_core::{builtin, FlatScene, Frame, RayCaster, Scene, View};

struct Diff {
    both: usize,
    mask: usize,
    max_depth: f64,
    median_depth: f64,
    depth_over: usize,
    max_angle_deg: f64,
    angle_over: usize,
}

fn compare(a: &Frame, b: &Frame) -> Diff {
    let mut depths = Vec::new();
    let (mut mask, mut angle_over, mut depth_over) = (0, 0, 0);
    let mut max_angle: f64 = 0.0;
    for i in 0..a.depth.len() {
        let (da, db) = (a.depth[i], b.depth[i]);
        if da.is_nan() != db.is_nan() {
            mask += 1;
            continue;
        }
        if da.is_nan() {
            continue;
        }
        let e = (da as f64 - db as f64).abs();
        if e > 1e-4 {
            depth_over += 1;
        }
        depths.push(e);
        let (na, nb) = (a.normals[i], b.normals[i]);
        let dot: f64 = (0..3).map(|k| na[k] as f64 * nb[k] as f64).sum();
        let ang = dot.clamp(-1.0, 1.0).acos().to_degrees();
        if ang > 0.5 {
            angle_over += 1;
        }
        max_angle = max_angle.max(ang);
    }
    depths.sort_by(|x, y| x.partial_cmp(y).unwrap());
    Diff {
        both: depths.len(),
        mask,
        max_depth: depths.last().copied().unwrap_or(0.0),
        median_depth: depths.get(depths.len() / 2).copied().unwrap_or(0.0),
        depth_over,
        max_angle_deg: max_angle,
        angle_over,
    }
}

fn run(name: &str, scene: Scene, size: u32) -> Diff {
    let flat = FlatScene::lower(&scene).unwrap();
    let view = View::new(size, size);
    let mut gpu = fbs_wgpu::WgpuCaster::new().expect("a wgpu adapter (install lavapipe)");
    let mut cpu = fbs_cpu::CpuCaster::new(None).unwrap();
    let g = gpu.render(&flat, &view).expect("wgpu render");
    let c = cpu.render(&flat, &view).expect("cpu render");
    let d = compare(&g, &c);
    println!(
        "{name} {size}x{size}: {} hits in both, mask differs on {}; depth max {:.2e} median {:.2e} \
         (> 1e-4 on {}); normals max {:.3}° (> 0.5° on {}); wgpu {:.1} ms, cpu {:.1} ms",
        d.both,
        d.mask,
        d.max_depth,
        d.median_depth,
        d.depth_over,
        d.max_angle_deg,
        d.angle_over,
        g.stats.frame_ms,
        c.stats.frame_ms
    );
    d
}

fn check(d: &Diff, pixels: usize) {
    // Silhouette pixels may legitimately flip (grazing rays); allow a handful per image.
    assert!(
        d.mask <= pixels / 2000 + 2,
        "hit masks differ on {} pixels",
        d.mask
    );
    assert!(
        d.depth_over <= d.mask + 2,
        "{} depths differ by more than 1e-4",
        d.depth_over
    );
    assert!(
        d.angle_over <= d.mask + 4,
        "{} normals differ by more than 0.5°",
        d.angle_over
    );
}

#[test]
fn sphere_matches_cpu() {
    let d = run("sphere", builtin::sphere(), 128);
    check(&d, 128 * 128);
    assert!(d.max_depth < 1e-5);
}

#[test]
fn paper_64_matches_cpu() {
    let d = run("paper-64", builtin::paper(64), 512);
    check(&d, 512 * 512);
}

#[test]
fn paper_1000_matches_cpu() {
    let d = run("paper-1000", builtin::paper(1000), 160);
    check(&d, 160 * 160);
}

#[test]
fn bumps_matches_cpu() {
    let d = run("bumps-64", builtin::bumps(64), 128);
    check(&d, 128 * 128);
}

#[test]
fn long_tile_lists_match_cpu() {
    // Tiles of 8 x 8 pixels over a 24 x 24 image: each tile keeps hundreds of perturbations.
    for n in [300, 1000, 3000] {
        let d = run(&format!("paper-{n}"), builtin::paper(n), 24);
        check(&d, 24 * 24);
    }
}
