//! The SPIR-V the pipeline is built from passes the Khronos validator: the kernel is written
//! to a temporary file and checked with `spirv-val --target-env vulkan1.1` (the portable
//! variant: the polyfilled zero-init and the kernel's own buffer checks) and `--target-env
//! vulkan1.3` (native workgroup zero-init, and the driver's buffer checks).
//! `spirv-val` comes with spirv-tools (Debian: `apt-get install spirv-tools`, which `.ci/test`
//! installs); without it this test fails rather than skips.

use std::process::Command;

use fbs_core::gpu::KernelKey;
use fbs_vulkan::{BufferChecks, WorkgroupInit};

fn spirv_val(init: WorkgroupInit, checks: BufferChecks, env: &str) {
    for key in KernelKey::all() {
        spirv_val_key(init, checks, env, key);
    }
}

fn spirv_val_key(init: WorkgroupInit, checks: BufferChecks, env: &str, key: KernelKey) {
    let words = fbs_vulkan::kernel_spirv(init, checks, key).expect("the kernel compiles to SPIR-V");
    assert_eq!(words[0], 0x0723_0203, "SPIR-V magic number");
    let bytes: Vec<u8> = words.iter().flat_map(|w| w.to_le_bytes()).collect();
    let path = std::env::temp_dir().join(format!(
        "fbs-vulkan-kernel-{}-{init:?}-{checks:?}.spv",
        std::process::id()
    ));
    std::fs::write(&path, &bytes).expect("writing the SPIR-V to a temporary file");
    let out = Command::new("spirv-val")
        .arg("--target-env")
        .arg(env)
        .arg(&path)
        .output();
    let _ = std::fs::remove_file(&path);
    let out = out.unwrap_or_else(|e| {
        panic!(
            "spirv-val could not be run ({e}); install spirv-tools (apt-get install spirv-tools)"
        )
    });
    assert!(
        out.status.success(),
        "spirv-val --target-env {env} rejected the {init:?} {checks:?} kernel of {key:?} ({} words):\n{}{}",
        words.len(),
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn portable_kernel_passes_spirv_val_for_vulkan_1_1() {
    spirv_val(WorkgroupInit::Polyfill, BufferChecks::Kernel, "vulkan1.1");
}

#[test]
fn native_zero_init_kernel_passes_spirv_val_for_vulkan_1_3() {
    spirv_val(WorkgroupInit::Native, BufferChecks::Driver, "vulkan1.3");
}

#[test]
fn kernel_spirv_is_deterministic() {
    for init in [WorkgroupInit::Polyfill, WorkgroupInit::Native] {
        for checks in [BufferChecks::Kernel, BufferChecks::Driver] {
            let a = fbs_vulkan::kernel_spirv(init, checks, KernelKey::GENERAL).unwrap();
            assert_eq!(
                a,
                fbs_vulkan::kernel_spirv(init, checks, KernelKey::GENERAL).unwrap()
            );
        }
    }
}
