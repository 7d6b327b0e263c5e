//! The SPIR-V the pipeline is built from passes the Khronos validator: the kernel is written
//! to a temporary file and checked with `spirv-val --target-env vulkan1.1`. `spirv-val` comes
//! with spirv-tools (Debian: `apt-get install spirv-tools`, which `.ci/test` installs); without
//! it this test fails rather than skips.

use std::process::Command;

#[test]
fn kernel_spirv_passes_spirv_val() {
    let words = fbs_vulkan::kernel_spirv().expect("the kernel compiles to SPIR-V");
    assert_eq!(words[0], 0x0723_0203, "SPIR-V magic number");
    let bytes: Vec<u8> = words.iter().flat_map(|w| w.to_le_bytes()).collect();
    let path = std::env::temp_dir().join(format!("fbs-vulkan-kernel-{}.spv", std::process::id()));
    std::fs::write(&path, &bytes).expect("writing the SPIR-V to a temporary file");
    let out = Command::new("spirv-val")
        .arg("--target-env")
        .arg("vulkan1.1")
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
        "spirv-val rejected the kernel ({} words):\n{}{}",
        words.len(),
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn kernel_spirv_is_deterministic() {
    assert_eq!(
        fbs_vulkan::kernel_spirv().unwrap(),
        fbs_vulkan::kernel_spirv().unwrap()
    );
}
