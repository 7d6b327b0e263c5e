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
            let b = fbs_cpu::CpuCaster::with_method(c.threads, c.method).map_err(|e| CliError::input(e))?;
            Ok(Box::new(b))
        }
        "wgpu" | "vulkan" => Err(CliError::failure(format!(
            "backend `{}` is not part of this build yet; available: cpu",
            c.backend
        ))),
        other => Err(CliError::input(format!(
            "unknown backend `{other}`; valid: {}",
            NAMES.join(", ")
        ))),
    }
}

/// `fbs backends`.
pub fn list() -> Result<(), CliError> {
    for name in NAMES {
        let c = Choice { backend: name.to_string(), threads: None, method: fbs_cpu::Method::Taylor };
        match create(&c) {
            Ok(b) => println!("{name:<7} available    {}", b.device()),
            Err(CliError::Input(e)) | Err(CliError::Failure(e)) => println!("{name:<7} unavailable  {e:#}"),
        }
    }
    Ok(())
}
