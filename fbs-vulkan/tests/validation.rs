//! The Vulkan backend under the Khronos validation layer, and its error paths. These tests
//! need a Vulkan driver (lavapipe will do) and `VK_LAYER_KHRONOS_validation` (Debian:
//! vulkan-validationlayers); without them they fail, they do not skip.

use std::time::Duration;

use fbs_core::{builtin, FlatScene, RayCaster, RenderError, Scene, View};
use fbs_vulkan::{BufferChecks, VulkanCaster, VulkanError, VulkanOptions, WorkgroupInit};

fn validated() -> VulkanCaster {
    let c = VulkanCaster::new_validated()
        .expect("a Vulkan device with VK_LAYER_KHRONOS_validation (install lavapipe and vulkan-validationlayers)");
    assert!(c.validation_enabled());
    c
}

fn assert_clean(c: &VulkanCaster) {
    let m = c.validation_messages();
    assert!(
        m.is_empty(),
        "validation reported {} messages:\n{}",
        m.len(),
        m.join("\n")
    );
}

/// Close the caster and check that nothing was reported, destruction included.
fn close_clean(c: VulkanCaster) {
    let m = c.close();
    assert!(
        m.is_empty(),
        "validation reported {} messages:\n{}",
        m.len(),
        m.join("\n")
    );
}

fn flat(s: &Scene) -> FlatScene {
    FlatScene::lower(s).unwrap()
}

/// Scenes of every kind (plain, perturbed, set operations, perspective, tiny and odd sizes,
/// an overflowing tile list), a scene rendered twice (no re-upload), buffers that grow and a
/// view that shrinks: the layer reports nothing at all, not even a warning.
#[test]
fn frames_raise_no_validation_messages() {
    let mut c = validated();
    let mut frames = 0;
    let mut render = |c: &mut VulkanCaster, s: &FlatScene, v: View| {
        let f = c.render(s, &v).unwrap_or_else(|e| panic!("render: {e}"));
        assert_eq!(f.depth.len(), v.pixels());
        frames += 1;
        f
    };
    let sphere = flat(&builtin::sphere());
    let f = render(&mut c, &sphere, View::new(64, 64));
    assert!(f.stats.hit_pixels > 0);
    render(&mut c, &sphere, View::new(64, 64));
    render(&mut c, &flat(&builtin::paper(16)), View::new(96, 80));
    render(&mut c, &flat(&builtin::paper(1000)), View::new(48, 48));
    // a tile list that overflows (more active perturbations than TILE_LIST_MAX on one tile)
    let overflowing = fbs_tests::gpu::overlapping_tile(fbs_core::gpu::TILE_LIST_MAX + 76);
    let f = render(&mut c, &overflowing, View::new(8, 8));
    assert!(c.last_frame_overflowed(), "the tile list should overflow");
    fbs_tests::gpu::assert_near_reference(&overflowing, &View::new(8, 8), &f, "overflowed");
    render(&mut c, &flat(&builtin::bumps(64)), View::new(200, 150));
    for name in [
        "nested_csg",
        "perspective_bumps",
        "tiny_7x3",
        "one_pixel",
        "explicit_bounds",
    ] {
        let case = fbs_tests::case(name).unwrap();
        let (s, v) = (case.build)();
        render(&mut c, &flat(&s), v);
    }
    render(&mut c, &sphere, View::new(17, 5));
    assert_eq!(frames, 12);
    assert_clean(&c);
    close_clean(c);
}

/// Errors are values: an image larger than a storage buffer may be, more workgroups than a
/// dispatch may have (the kernel's own limits are in the backend suite,
/// `conformance::vulkan::gpu_kernel_limits`). None panics, and the caster renders fine
/// afterwards, the layer reporting nothing.
#[test]
fn device_limits_are_errors_and_the_caster_survives() {
    let mut c = validated();
    let sphere = flat(&builtin::sphere());
    match c.render(&sphere, &View::new(100_000, 100_000)) {
        Err(RenderError::Limit(m)) => {
            assert!(
                m.contains("100000x100000") && m.contains("maxStorageBufferRange"),
                "{m}"
            )
        }
        other => panic!("expected a limit error, got {other:?}"),
    }
    // 2^20 x 1 pixels is 32 MiB of output (fits) but 131072 workgroups along x.
    match c.render(&sphere, &View::new(1 << 20, 1)) {
        Err(RenderError::Limit(m)) => assert!(m.contains("maxComputeWorkGroupCount"), "{m}"),
        Ok(_) => {} // a device that dispatches 2^17 workgroups per dimension renders it
        Err(e) => panic!("expected a limit error, got {e}"),
    }
    let f = c
        .render(&sphere, &View::new(32, 32))
        .expect("renders after the errors");
    assert!(f.stats.hit_pixels > 0);
    assert!(!c.is_lost());
    close_clean(c);
}

/// A frame that outlives the fence timeout is a lost device, and the caster stays lost; it
/// still drops cleanly (waiting for the device first).
#[test]
fn fence_timeout_is_device_lost() {
    let mut c = VulkanCaster::with_options(VulkanOptions {
        validation: true,
        fence_timeout: Some(Duration::from_nanos(1)),
        ..VulkanOptions::default()
    })
    .unwrap();
    let scene = flat(&builtin::paper(256));
    match c.render(&scene, &View::new(512, 512)) {
        Err(RenderError::DeviceLost(m)) => assert!(m.contains("fence timeout"), "{m}"),
        other => panic!("expected a lost device, got {:?}", other.map(|f| f.stats)),
    }
    assert!(c.is_lost());
    assert!(matches!(
        c.render(&scene, &View::new(8, 8)),
        Err(RenderError::DeviceLost(_))
    ));
    close_clean(c);
}

#[test]
fn unknown_device_names_the_devices_there_are() {
    let e = VulkanCaster::with_options(VulkanOptions {
        device: Some("no-such-gpu-3000".into()),
        ..VulkanOptions::default()
    })
    .err()
    .expect("no device is called that");
    let describe = fbs_vulkan::describe().unwrap();
    match &e {
        VulkanError::DeviceNotFound { wanted, available } => {
            assert_eq!(wanted, "no-such-gpu-3000");
            let name = describe.split(" (").next().unwrap();
            assert!(available.contains(name), "{available} vs {describe}");
        }
        other => panic!("{other:?}"),
    }
    assert!(e.to_string().contains("FBS_VULKAN_DEVICE"));
    assert!(matches!(
        RenderError::from(e),
        RenderError::Unavailable { .. }
    ));
}

/// `describe` names the device the caster opens; GPU times come with timestamp queries.
#[test]
fn describe_and_timestamps() {
    let d = fbs_vulkan::describe().unwrap();
    assert!(d.contains("Vulkan 1."), "{d}");
    let mut c = validated();
    assert!(c.device().starts_with(&d), "{} vs {d}", c.device());
    assert_eq!(c.name(), "vulkan");
    let f = c
        .render(&flat(&builtin::paper(16)), &View::new(64, 64))
        .unwrap();
    println!(
        "{d}: {:.2} ms frame, gpu {:?} ms, workgroup memory zeroed by {:?}, buffer checks by {:?}",
        f.stats.frame_ms,
        f.stats.gpu_ms,
        c.workgroup_init(),
        c.buffer_checks()
    );
    if d.contains("llvmpipe") {
        // Lavapipe offers robustBufferAccess2, so the kernel runs without its own checks.
        assert_eq!(c.buffer_checks(), BufferChecks::Driver);
    }
    assert_eq!(f.stats.gpu_ms.is_some(), c.has_timestamps());
    if let Some(g) = f.stats.gpu_ms {
        assert!(
            g > 0.0 && g <= f.stats.frame_ms,
            "gpu {g} ms, frame {} ms",
            f.stats.frame_ms
        );
    }
    assert!(f.stats.cell_tests > 0 && f.stats.terms_evaluated > 0);
    close_clean(c);
}

/// Casters open and close repeatedly without leaks the layer would report (every object is
/// destroyed before the device, the device before the instance).
#[test]
fn open_render_drop_repeatedly() {
    for _ in 0..3 {
        let mut c = validated();
        c.render(&flat(&builtin::sphere()), &View::new(16, 16))
            .unwrap();
        assert_clean(&c);
        close_clean(c);
    }
}

/// The polyfilled workgroup zero-init (for devices without the feature) renders the same bits
/// as the driver's, under validation.
#[test]
fn polyfilled_workgroup_init_renders_the_same() {
    let mut poly = VulkanCaster::with_options(VulkanOptions {
        validation: true,
        workgroup_init: Some(WorkgroupInit::Polyfill),
        ..VulkanOptions::default()
    })
    .unwrap();
    assert_eq!(poly.workgroup_init(), WorkgroupInit::Polyfill);
    let mut default = validated();
    for (scene, size) in [(builtin::paper(64), 64), (builtin::bumps(300), 48)] {
        let s = flat(&scene);
        let v = View::new(size, size);
        let a = poly.render(&s, &v).unwrap();
        let b = default.render(&s, &v).unwrap();
        assert_eq!(a.image_hash(), b.image_hash());
        let bits = |f: &fbs_core::Frame| f.depth.iter().map(|d| d.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&a), bits(&b));
    }
    close_clean(poly);
    close_clean(default);
}

/// The kernel's own buffer bounds checks (for devices without `robustBufferAccess2`) render
/// the same bits as the driver's, under validation, on scenes that run every pass.
#[test]
fn kernel_buffer_checks_render_the_same() {
    let mut checked = VulkanCaster::with_options(VulkanOptions {
        validation: true,
        buffer_checks: Some(BufferChecks::Kernel),
        ..VulkanOptions::default()
    })
    .unwrap();
    assert_eq!(checked.buffer_checks(), BufferChecks::Kernel);
    let mut default = validated();
    for (scene, size) in [
        (builtin::sphere(), 40),
        (builtin::paper(64), 64),
        (builtin::bumps(300), 48),
    ] {
        let s = flat(&scene);
        let v = View::new(size, size);
        let a = checked.render(&s, &v).unwrap();
        let b = default.render(&s, &v).unwrap();
        assert_eq!(a.image_hash(), b.image_hash());
        let bits = |f: &fbs_core::Frame| f.depth.iter().map(|d| d.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&a), bits(&b));
        assert_eq!(a.stats.cell_tests, b.stats.cell_tests);
        assert_eq!(a.stats.terms_evaluated, b.stats.terms_evaluated);
    }
    close_clean(checked);
    close_clean(default);
}

/// The discrete-GPU path (device buffers reached through staging buffers and copies, with
/// their barriers) gives the same bits as direct mapping, with validation (synchronisation
/// validation included) reporting nothing; also across scene changes and buffer growth.
#[test]
fn staging_path_renders_the_same() {
    let mut staged = VulkanCaster::with_options(VulkanOptions {
        validation: true,
        force_staging: true,
        ..VulkanOptions::default()
    })
    .unwrap();
    let mut direct = validated();
    let sphere = flat(&builtin::sphere());
    let views = [
        View::new(32, 24),
        View::new(32, 24),
        View::new(80, 80),
        View::new(9, 5),
    ];
    let scenes = [
        sphere.clone(),
        sphere,
        flat(&builtin::paper(256)),
        flat(&builtin::bumps(40)),
    ];
    for (s, v) in scenes.iter().zip(views) {
        let a = staged.render(s, &v).unwrap();
        let b = direct.render(s, &v).unwrap();
        assert_eq!(a.image_hash(), b.image_hash());
        let bits = |f: &fbs_core::Frame| {
            f.depth
                .iter()
                .chain(f.normals.iter().flatten())
                .map(|d| d.to_bits())
                .collect::<Vec<_>>()
        };
        assert_eq!(bits(&a), bits(&b));
        assert_eq!(a.stats.cell_tests, b.stats.cell_tests);
    }
    close_clean(staged);
    close_clean(direct);
}
