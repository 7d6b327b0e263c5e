//! The two GPU backends run the same WGSL kernel (fbs-wgpu through wgpu, this one through
//! naga's SPIR-V on raw Vulkan), so on the same scenes they must give the same frames within
//! the conformance suite's F32 tolerances: every conformance case and a few built-in scenes,
//! on the same device. Needs a Vulkan driver (lavapipe will do); fails without one.
//!
//! `cargo test --release -p fbs-vulkan --test against_wgpu -- --nocapture` prints per scene
//! how many pixels are bit-identical.

use fbs_core::{builtin, FlatScene, Frame, RayCaster, View};
use fbs_tests::{Precision, Tolerances};

#[derive(Debug, Default)]
struct Diff {
    pixels: usize,
    identical: usize,
    mask: usize,
    depth_over: usize,
    max_depth: f64,
    angle_over: usize,
    max_angle_deg: f64,
    colour_over: usize,
}

fn compare(a: &Frame, b: &Frame, tol: &Tolerances) -> Diff {
    let mut d = Diff {
        pixels: a.depth.len(),
        ..Diff::default()
    };
    assert_eq!(a.depth.len(), b.depth.len());
    for i in 0..a.depth.len() {
        let (da, db) = (a.depth[i], b.depth[i]);
        let same_bits = da.to_bits() == db.to_bits()
            && (0..3).all(|k| a.normals[i][k].to_bits() == b.normals[i][k].to_bits())
            && a.rgba[i] == b.rgba[i];
        if same_bits {
            d.identical += 1;
        }
        let step = (0..4)
            .map(|k| a.rgba[i][k].abs_diff(b.rgba[i][k]))
            .max()
            .unwrap_or(0);
        if step > tol.colour_step {
            d.colour_over += 1;
        }
        if da.is_nan() != db.is_nan() {
            d.mask += 1;
            continue;
        }
        if da.is_nan() {
            assert!(
                a.normals[i][0].is_nan() && b.normals[i][0].is_nan(),
                "pixel {i}: miss with a normal"
            );
            continue;
        }
        let e = (da as f64 - db as f64).abs();
        d.max_depth = d.max_depth.max(e);
        if e > tol.depth {
            d.depth_over += 1;
        }
        let (na, nb) = (a.normals[i], b.normals[i]);
        let dot: f64 = (0..3).map(|k| na[k] as f64 * nb[k] as f64).sum();
        let ang = dot.clamp(-1.0, 1.0).acos().to_degrees();
        if ang > tol.normal_deg {
            d.angle_over += 1;
        }
        if ang.is_finite() {
            d.max_angle_deg = d.max_angle_deg.max(ang);
        }
    }
    d
}

fn check(
    name: &str,
    vk: &mut fbs_vulkan::VulkanCaster,
    wg: &mut fbs_wgpu::WgpuCaster,
    flat: &FlatScene,
    view: &View,
) {
    let a = vk
        .render(flat, view)
        .unwrap_or_else(|e| panic!("{name}: vulkan: {e}"));
    let b = wg
        .render(flat, view)
        .unwrap_or_else(|e| panic!("{name}: wgpu: {e}"));
    let tol = Tolerances::new(Precision::F32, view.epsilon);
    let d = compare(&a, &b, &tol);
    println!(
        "{name} {}x{}: {}/{} pixels bit-identical; mask differs on {}, depth max {:.2e} (> tol on {}), \
         normals max {:.3}° (> 0.5° on {}), colours > 2/255 on {}; vulkan {:.1} ms, wgpu {:.1} ms",
        view.width,
        view.height,
        d.identical,
        d.pixels,
        d.mask,
        d.max_depth,
        d.depth_over,
        d.max_angle_deg,
        d.angle_over,
        d.colour_over,
        a.stats.frame_ms,
        b.stats.frame_ms
    );
    // The same kernel on the same device: a silhouette pixel may flip where the two shader
    // compilers round differently, nothing more.
    let slack = d.pixels / 2000 + 2;
    assert!(
        d.mask <= slack,
        "{name}: hit masks differ on {} pixels",
        d.mask
    );
    assert!(
        d.depth_over <= slack,
        "{name}: {} depths differ by more than {}",
        d.depth_over,
        tol.depth
    );
    assert!(
        d.angle_over <= slack,
        "{name}: {} normals differ by more than 0.5°",
        d.angle_over
    );
    let allowed = (d.pixels as f64 * (1.0 - tol.colour_fraction)).floor() as usize + d.mask;
    assert!(
        d.colour_over <= allowed,
        "{name}: {} colours differ by more than 2/255",
        d.colour_over
    );
    assert_eq!(a.stats.hit_pixels, a.count_hits());
}

fn backends() -> (fbs_vulkan::VulkanCaster, fbs_wgpu::WgpuCaster) {
    let vk =
        fbs_vulkan::VulkanCaster::new_validated().expect("a Vulkan device with validation layers");
    let wg = fbs_wgpu::WgpuCaster::new().expect("a wgpu adapter (install lavapipe)");
    println!("vulkan: {}\nwgpu: {}", vk.device(), wg.device());
    (vk, wg)
}

#[test]
fn every_conformance_case_matches_wgpu() {
    let (mut vk, mut wg) = backends();
    for case in fbs_tests::cases() {
        let (scene, view) = (case.build)();
        let flat = FlatScene::lower(&scene).unwrap();
        check(case.name, &mut vk, &mut wg, &flat, &view);
    }
    let m = vk.close();
    assert!(m.is_empty(), "validation: {m:?}");
}

#[test]
fn built_in_scenes_match_wgpu() {
    let (mut vk, mut wg) = backends();
    for (name, scene, size) in [
        ("paper-64", builtin::paper(64), 256),
        ("paper-1000", builtin::paper(1000), 160),
        ("bumps-256", builtin::bumps(256), 128),
    ] {
        let flat = FlatScene::lower(&scene).unwrap();
        check(name, &mut vk, &mut wg, &flat, &View::new(size, size));
    }
    let m = vk.close();
    assert!(m.is_empty(), "validation: {m:?}");
}
