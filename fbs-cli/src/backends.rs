//! Backend selection: `--backend cpu|wgpu|vulkan` and `fbs backends`.

use fbs_core::RayCaster;

use crate::CliError;

/// The backends this build knows, in the order `fbs backends` lists them.
pub const NAMES: &[&str] = &["cpu", "wgpu", "vulkan"];

/// Options that select and configure a backend.
#[derive(Clone, Debug)]
pub struct Choice {
    /// Backend name.
    pub backend: String,
    /// CPU threads (None: all).
    pub threads: Option<usize>,
    /// CPU enclosure method.
    pub method: fbs_cpu::Method,
}

/// Create the chosen backend.
pub fn create(c: &Choice) -> Result<Box<dyn RayCaster>, CliError> {
    match c.backend.as_str() {
        "cpu" => {
            let b = fbs_cpu::CpuCaster::with_method(c.threads, c.method)
                .map_err(|e| CliError::input(e))?;
            Ok(Box::new(b))
        }
        "wgpu" => {
            cpu_only_flags(c)?;
            let b = fbs_wgpu::WgpuCaster::new().map_err(CliError::failure)?;
            Ok(Box::new(b))
        }
        "vulkan" => {
            cpu_only_flags(c)?;
            let b = fbs_vulkan::VulkanCaster::new().map_err(CliError::failure)?;
            Ok(Box::new(b))
        }
        other => Err(CliError::input(format!(
            "unknown backend `{other}`; valid: {}",
            NAMES.join(", ")
        ))),
    }
}

/// `--threads` and `--method` configure the CPU backend only.
fn cpu_only_flags(c: &Choice) -> Result<(), CliError> {
    if c.threads.is_some() {
        return Err(CliError::input(format!(
            "--threads applies to the cpu backend, not `{}`",
            c.backend
        )));
    }
    if c.method != fbs_cpu::Method::Taylor {
        return Err(CliError::input(format!(
            "--method {} runs on the cpu backend only; `{}` runs the paper's method",
            c.method.name(),
            c.backend
        )));
    }
    Ok(())
}

/// `fbs backends`.
pub fn list() -> Result<(), CliError> {
    let cpu = fbs_cpu::CpuCaster::new(None)
        .map(|b| b.device())
        .map_err(|e| e.to_string());
    let wgpu = fbs_wgpu::describe().map_err(|e| e.to_string());
    let vulkan = fbs_vulkan::describe().map_err(|e| e.to_string());
    for (name, r) in [("cpu", cpu), ("wgpu", wgpu), ("vulkan", vulkan)] {
        match r {
            Ok(d) => println!("{name:<7} available    {d}"),
            Err(e) => println!("{name:<7} unavailable  {e}"),
        }
    }
    Ok(())
}
