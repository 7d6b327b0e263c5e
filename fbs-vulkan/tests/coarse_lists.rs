//! The cull pass's per-coarse-tile lists are exact on the Vulkan backend too: a frame rendered
//! with them is bit for bit the frame rendered with every coarse tile overflowing (capacity 0:
//! each tile scans every perturbation, as the single-pass kernel did), also when only some
//! coarse tiles overflow or one overflows the default capacity; the cull → pixel pass barrier
//! satisfies synchronisation validation, with and without staging buffers. Needs a Vulkan
//! driver (lavapipe will do) and `VK_LAYER_KHRONOS_validation`.

use fbs_core::{builtin, FlatScene, Frame, RayCaster, Scene, View};
use fbs_vulkan::{VulkanCaster, VulkanOptions};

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

/// Default capacity, capacity 0 and `mixed`: the same image; returns the frames' terms.
fn check(c: &mut VulkanCaster, scene: &Scene, view: View, mixed: u32) -> [u64; 3] {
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
    [listed, some, all].map(|f| f.stats.terms_evaluated)
}

#[test]
fn coarse_lists_are_exact_and_validate_clean() {
    for force_staging in [false, true] {
        let mut c = VulkanCaster::with_options(VulkanOptions {
            validation: true,
            force_staging,
            ..VulkanOptions::from_env()
        })
        .expect("a Vulkan device with VK_LAYER_KHRONOS_validation");
        let t = check(&mut c, &builtin::paper(2048), View::new(250, 170), 64);
        assert!(t[0] < t[1] && t[1] < t[2], "terms {t:?}");
        // One coarse tile over the whole image, over the default capacity.
        let s = FlatScene::lower(&builtin::paper(6000)).unwrap();
        let view = View::new(32, 32);
        let f = c.render(&s, &view).unwrap();
        assert!(c.last_frame_coarse_overflowed() && !c.last_frame_overflowed());
        c.set_coarse_capacity(Some(0));
        let all = c.render(&s, &view).unwrap();
        c.set_coarse_capacity(None);
        same_image(&f, &all, "overflowed vs capacity 0");
        let m = c.close();
        assert!(
            m.is_empty(),
            "validation (staging {force_staging}):\n{}",
            m.join("\n")
        );
    }
}
