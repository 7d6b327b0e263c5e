//! The cull pass's per-coarse-tile lists are exact: a frame rendered with them is bit for bit
//! the frame rendered with every coarse tile overflowing (capacity 0: each tile scans every
//! perturbation, as the single-pass kernel did), also when only some coarse tiles overflow,
//! and agrees with the f64 CPU backend; a coarse tile that overflows the default capacity
//! falls back exactly. Cells are counted the same either way (the cull pass's own included);
//! only the scans, and so the terms, change. Needs an adapter (lavapipe will do).

use fbs_core::{builtin, FlatScene, Frame, RayCaster, Scene, View};
use fbs_wgpu::WgpuCaster;

fn same_image(a: &Frame, b: &Frame, what: &str) {
    assert_eq!(a.rgba, b.rgba, "{what}: colours");
    let bits = |f: &Frame| -> Vec<u32> {
        f.depth
            .iter()
            .copied()
            .chain(f.normals.iter().flatten().copied())
            .map(f32::to_bits)
            .collect()
    };
    assert!(bits(a) == bits(b), "{what}: depth or normals differ");
    assert_eq!(a.stats.hit_pixels, b.stats.hit_pixels, "{what}: hits");
    assert_eq!(a.stats.cell_tests, b.stats.cell_tests, "{what}: cells");
}

/// Against the f64 CPU backend: hit masks differ on a few silhouette pixels at most, depths
/// within 1e-4 elsewhere.
fn near_reference(s: &FlatScene, view: &View, f: &Frame, what: &str) {
    let mut cpu = fbs_cpu::CpuCaster::new(None).unwrap();
    let r = cpu.render(s, view).expect("cpu render");
    let mut mask = 0;
    let mut far = 0;
    for (a, b) in f.depth.iter().zip(&r.depth) {
        if a.is_nan() != b.is_nan() {
            mask += 1;
        } else if !a.is_nan() && (*a as f64 - *b as f64).abs() > 1e-4 {
            far += 1;
        }
    }
    assert!(
        mask <= view.pixels() / 2000 + 2,
        "{what}: masks differ on {mask}"
    );
    assert!(far <= 2, "{what}: {far} depths differ by more than 1e-4");
}

/// Render with the default capacity, with capacity 0 (every coarse tile overflows) and with
/// `mixed` (some do); all three images are the same. Returns the frames' terms.
fn check(c: &mut WgpuCaster, scene: &Scene, view: View, mixed: u32) -> [u64; 3] {
    let s = FlatScene::lower(scene).unwrap();
    let name = &scene.name;
    c.set_coarse_capacity(None);
    let listed = c.render(&s, &view).unwrap();
    assert!(
        !c.last_frame_coarse_overflowed(),
        "{name}: default capacity"
    );
    c.set_coarse_capacity(Some(0));
    let all = c.render(&s, &view).unwrap();
    assert!(c.last_frame_coarse_overflowed(), "{name}: capacity 0");
    c.set_coarse_capacity(Some(mixed));
    let some = c.render(&s, &view).unwrap();
    assert!(c.last_frame_coarse_overflowed(), "{name}: capacity {mixed}");
    c.set_coarse_capacity(None);
    same_image(
        &listed,
        &all,
        &format!("{name}: lists vs every perturbation"),
    );
    same_image(
        &listed,
        &some,
        &format!("{name}: lists vs capacity {mixed}"),
    );
    near_reference(&s, &view, &listed, name);
    let t = [listed, some, all].map(|f| f.stats.terms_evaluated);
    eprintln!("{name}: terms with lists, capacity {mixed}, capacity 0: {t:?}");
    t
}

#[test]
fn coarse_lists_render_what_every_perturbation_renders() {
    let mut c = WgpuCaster::new().expect("a wgpu adapter (lavapipe will do)");
    // Perturbations spread over the whole body, an image of partial coarse tiles (4 x 3, the
    // last column and row cut); at capacity 64 some coarse tiles overflow and some do not
    // (the terms lie strictly between).
    let t = check(&mut c, &builtin::paper(2048), View::new(250, 170), 64);
    assert!(t[0] < t[1] && t[1] < t[2], "terms {t:?}");
    // Perspective rays.
    let case = fbs_tests::case("perspective_bumps").unwrap();
    let (s, v) = (case.build)();
    let t = check(&mut c, &s, v, 1);
    assert!(t[0] < t[2], "terms {t:?}");
}

#[test]
fn a_coarse_tile_over_the_default_capacity_falls_back_exactly() {
    let mut c = WgpuCaster::new().expect("a wgpu adapter (lavapipe will do)");
    // One coarse tile covers the whole 32 x 32 image: more than COARSE_LIST_MAX of the 6000
    // perturbations pass its cull, while each 8 x 8 tile's own list still fits.
    let s = FlatScene::lower(&builtin::paper(6000)).unwrap();
    let view = View::new(32, 32);
    let f = c.render(&s, &view).unwrap();
    assert!(c.last_frame_coarse_overflowed());
    assert!(!c.last_frame_overflowed());
    near_reference(&s, &view, &f, "paper-6000 at 32x32");
    c.set_coarse_capacity(Some(0));
    let all = c.render(&s, &view).unwrap();
    same_image(&f, &all, "overflowed vs capacity 0");
    assert_eq!(f.stats.terms_evaluated, all.stats.terms_evaluated);
}
