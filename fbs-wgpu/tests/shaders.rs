//! Checks that need no GPU: the WGSL kernel parses and validates with naga, the Rust mirrors
//! of its structs have naga's layout, and the generated constants are what Rust says.

use fbs_core::gpu::pack::GpuStruct;
use fbs_core::gpu::{self, Const, GpuObject, GpuParams, GpuPert, GpuPixel, KernelKey};
use naga::valid::{Capabilities, ValidationFlags, Validator};

fn parse(name: &str, src: &str) -> naga::Module {
    naga::front::wgsl::parse_str(src)
        .unwrap_or_else(|e| panic!("{name} does not parse:\n{}", e.emit_to_string(src)))
}

fn validate(name: &str, src: &str) -> (naga::Module, naga::valid::ModuleInfo) {
    let module = parse(name, src);
    let info = Validator::new(ValidationFlags::all(), Capabilities::empty())
        .validate(&module)
        .unwrap_or_else(|e| panic!("{name} does not validate:\n{}", e.emit_to_string(src)));
    (module, info)
}

#[test]
fn kernel_parses_and_validates() {
    let (module, _) = validate("kernel", &gpu::kernel_source(KernelKey::GENERAL));
    let ep = module
        .entry_points
        .iter()
        .find(|e| e.name == gpu::ENTRY_POINT)
        .expect("entry point");
    assert_eq!(ep.stage, naga::ShaderStage::Compute);
    assert_eq!(ep.workgroup_size, [gpu::WORKGROUP_X, gpu::WORKGROUP_Y, 1]);
    let cull = module
        .entry_points
        .iter()
        .find(|e| e.name == gpu::CULL_ENTRY_POINT)
        .expect("cull entry point");
    assert_eq!(cull.stage, naga::ShaderStage::Compute);
    assert_eq!(cull.workgroup_size, [gpu::WORKGROUP_SIZE, 1, 1]);
    let names: Vec<&str> = module
        .entry_points
        .iter()
        .map(|e| e.name.as_str())
        .collect();
    assert_eq!(names.len(), gpu::ALL_ENTRY_POINTS.len(), "{names:?}");
    for ep in gpu::ALL_ENTRY_POINTS {
        assert!(names.contains(&ep), "{ep} missing from {names:?}");
    }
}

/// Every specialisation of the kernel ([`KernelKey::all`]) validates with every entry point,
/// each entry point binds what it needs, and the cull pass never touches the pixels (it runs
/// before them); the split pass reads the coarse tiles and writes only the tile queue; the
/// closed-form pixel pass reads neither the perturbations nor the per-term colours and uses
/// none of the tile's workgroup memory (it reads a coarse tile's header only where the frame
/// splits its tiles, behind the constants that the shader compiler removes elsewhere).
#[test]
fn each_kernel_and_entry_point_validates_and_binds_what_it_needs() {
    let keys = KernelKey::all();
    assert_eq!(keys.len(), 48);
    for key in keys {
        let src = gpu::kernel_source(key);
        let (module, info) = validate(&format!("kernel {key:?}"), &src);
        let global = |name: &str| {
            module
                .global_variables
                .iter()
                .find(|(_, g)| g.name.as_deref() == Some(name))
                .unwrap_or_else(|| panic!("global {name}"))
                .0
        };
        let names: Vec<&str> = module
            .entry_points
            .iter()
            .map(|e| e.name.as_str())
            .collect();
        for ep in key.entry_points() {
            assert!(names.contains(&ep), "{key:?}: {ep} missing from {names:?}");
        }
        for (i, ep) in module.entry_points.iter().enumerate() {
            let ep_info = info.get_entry_point(i);
            let uses = |name: &str| !ep_info[global(name)].is_empty();
            assert!(uses("params"), "{key:?} {}", ep.name);
            if ep.name == gpu::CULL_ENTRY_POINT {
                assert!(uses("perts") && uses("tiles"), "{key:?}");
                assert!(
                    !uses("pixels") && !uses("program"),
                    "the cull pass writes only tiles"
                );
                assert!(ep_info[global("tiles")].contains(naga::valid::GlobalUse::WRITE));
            } else if ep.name == gpu::SPLIT_ENTRY_POINT {
                assert!(uses("tiles") && uses("tile_queue"), "{key:?}");
                for g in ["pixels", "image", "groups", "perts", "objects"] {
                    assert!(!uses(g), "{key:?}: the split pass touches {g}");
                }
                assert!(ep_info[global("tile_queue")].contains(naga::valid::GlobalUse::WRITE));
                assert!(!ep_info[global("tiles")].contains(naga::valid::GlobalUse::WRITE));
            } else {
                assert!(
                    uses("objects") && uses("program") && uses("image"),
                    "{key:?}"
                );
                let closed = ep.name == gpu::CLOSED_ENTRY_POINT;
                for g in ["perts", "term_colors", "tile_list", "wg_q", "wg_box"] {
                    assert_eq!(uses(g), !closed, "{key:?} {}: {g}", ep.name);
                }
                assert!(uses("tiles") && uses("tile_queue"), "{key:?} {}", ep.name);
                assert!(!ep_info[global("tile_queue")].contains(naga::valid::GlobalUse::WRITE));
            }
        }
    }
}

#[test]
fn layout_part_validates_alone() {
    validate("layout", &gpu::layout_source());
}

#[test]
fn kernel_translates_to_spirv_capabilities_of_plain_vulkan() {
    // Nothing beyond the default capabilities (no f64, no subgroups): the kernel is f32.
    let src = gpu::kernel_source(KernelKey::GENERAL);
    assert!(
        !src.contains("enable "),
        "the kernel must not need extensions"
    );
    assert!(!src.contains("f64"), "the kernel is single precision");
}

fn check_struct<T: GpuStruct>(module: &naga::Module, layouter: &naga::proc::Layouter) {
    let (handle, ty) = module
        .types
        .iter()
        .find(|(_, t)| t.name.as_deref() == Some(T::WGSL_NAME))
        .unwrap_or_else(|| panic!("WGSL struct {} not found", T::WGSL_NAME));
    let naga::TypeInner::Struct { members, span } = &ty.inner else {
        panic!("{} is not a struct", T::WGSL_NAME)
    };
    assert_eq!(*span as usize, T::SIZE, "size of {}", T::WGSL_NAME);
    assert_eq!(layouter[handle].size as usize, T::SIZE);
    assert_eq!(
        members.len(),
        T::LAYOUT.len(),
        "{}: member count differs between WGSL and Rust",
        T::WGSL_NAME
    );
    for (m, (name, off)) in members.iter().zip(T::LAYOUT) {
        assert_eq!(
            m.name.as_deref(),
            Some(*name),
            "{}: member order",
            T::WGSL_NAME
        );
        assert_eq!(m.offset as usize, *off, "{}.{name}: offset", T::WGSL_NAME);
    }
    // Runtime-sized arrays of the struct have a stride equal to its size.
    for (_, t) in module.types.iter() {
        if let naga::TypeInner::Array { base, stride, .. } = t.inner {
            if base == handle {
                assert_eq!(stride as usize, T::SIZE, "array stride of {}", T::WGSL_NAME);
            }
        }
    }
}

#[test]
fn rust_structs_match_wgsl_layouts() {
    let module = parse("layout", &gpu::layout_source());
    let mut layouter = naga::proc::Layouter::default();
    layouter.update(module.to_ctx()).expect("layout");
    check_struct::<GpuParams>(&module, &layouter);
    check_struct::<GpuObject>(&module, &layouter);
    check_struct::<GpuPert>(&module, &layouter);
    check_struct::<GpuPixel>(&module, &layouter);
}

#[test]
fn shared_constants_agree() {
    let key = KernelKey {
        closed: true,
        perturbed: false,
        painted: false,
        ..KernelKey::GENERAL
    };
    let module = parse("kernel", &gpu::kernel_source(key));
    let consts = gpu::constants();
    for c in consts.iter().chain(&key.constants()) {
        let (name, want) = match *c {
            Const::U32(n, v) => (n, naga::Literal::U32(v)),
            Const::F32(n, v) => (n, naga::Literal::F32(v)),
            Const::Bool(n, v) => (n, naga::Literal::Bool(v)),
        };
        let k = module
            .constants
            .iter()
            .find(|(_, k)| k.name.as_deref() == Some(name))
            .unwrap_or_else(|| panic!("constant {name} missing from the kernel"))
            .1;
        match module.global_expressions[k.init] {
            naga::Expression::Literal(l) => assert_eq!(l, want, "constant {name}"),
            ref e => panic!("constant {name} is not a literal: {e:?}"),
        }
    }
    // And the Rust side is the one the CPU backend shades with.
    use fbs_core::shade;
    let f = |n: &str| match consts
        .iter()
        .find(|c| matches!(c, Const::F32(m, _) if *m == n))
    {
        Some(Const::F32(_, v)) => *v,
        _ => panic!("{n}"),
    };
    assert_eq!(f("AMBIENT"), shade::AMBIENT as f32);
    assert_eq!(f("SPECULAR"), shade::SPECULAR as f32);
    assert_eq!(f("SHININESS"), shade::SHININESS as f32);
    assert_eq!(gpu::MAX_LIGHTS, 8);
}
