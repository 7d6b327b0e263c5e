//! Without a Vulkan driver the backend gives a clear error, never a panic: the test re-runs
//! itself in a child process whose Vulkan loader is pointed at a driver manifest that does not
//! exist (`VK_ICD_FILENAMES`, `VK_DRIVER_FILES`), so the loader finds no driver at all.

use std::process::Command;

use fbs_core::RenderError;
use fbs_vulkan::{VulkanCaster, VulkanError};

const CHILD: &str = "FBS_VULKAN_NO_DRIVER_CHILD";

#[test]
fn no_driver_is_a_clear_error() {
    if std::env::var_os(CHILD).is_some() {
        let e = fbs_vulkan::describe().expect_err("no driver, no device");
        assert!(matches!(e, VulkanError::NoDevice(_)), "{e:?}");
        assert!(e.to_string().contains("mesa-vulkan-drivers"), "{e}");
        let e = VulkanCaster::new().err().expect("no driver, no caster");
        let r = RenderError::from(e);
        assert!(matches!(r, RenderError::Unavailable { .. }), "{r:?}");
        println!("CHILD-OK: {r}");
        return;
    }
    let exe = std::env::current_exe().unwrap();
    let missing = "/nonexistent/fbs-no-such-icd.json";
    let out = Command::new(exe)
        .args([
            "--exact",
            "no_driver_is_a_clear_error",
            "--nocapture",
            "--test-threads=1",
        ])
        .env(CHILD, "1")
        .env("VK_ICD_FILENAMES", missing)
        .env("VK_DRIVER_FILES", missing)
        .output()
        .expect("running the test binary again");
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        out.status.success() && stdout.contains("CHILD-OK"),
        "child failed:\n{stdout}\n{stderr}"
    );
    let line = stdout.lines().find(|l| l.contains("CHILD-OK")).unwrap();
    println!("{line}");
    assert!(line.contains("backend `vulkan` cannot run here"), "{line}");
}
