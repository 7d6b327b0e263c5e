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
    /// CPU ray packets at most this wide (None: the widest the CPU runs).
    pub packets: Option<fbs_cpu::Packets>,
}

/// Create the chosen backend.
pub fn create(c: &Choice) -> Result<Box<dyn RayCaster>, CliError> {
    match c.backend.as_str() {
        "cpu" => {
            let mut b = fbs_cpu::CpuCaster::with_method(c.threads, c.method)
                .map_err(|e| CliError::input(e))?;
            if let Some(p) = c.packets {
                b.set_packets(p);
            }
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

/// `--packets`: `off`, `avx2`, `avx512` (at most that wide; a width the CPU lacks falls back
/// to the widest it has).
pub fn parse_packets(s: &str) -> Result<fbs_cpu::Packets, CliError> {
    match s {
        "off" => Ok(fbs_cpu::Packets::Off),
        "avx2" => Ok(fbs_cpu::Packets::Avx2),
        "avx512" => Ok(fbs_cpu::Packets::Avx512),
        other => Err(CliError::input(format!(
            "unknown --packets `{other}`; valid: off, avx2, avx512"
        ))),
    }
}

/// `--threads`, `--method` and `--packets` configure the CPU backend only.
fn cpu_only_flags(c: &Choice) -> Result<(), CliError> {
    if c.threads.is_some() {
        return Err(CliError::input(format!(
            "--threads applies to the cpu backend, not `{}`",
            c.backend
        )));
    }
    if c.packets.is_some() {
        return Err(CliError::input(format!(
            "--packets applies to the cpu backend, not `{}`",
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
