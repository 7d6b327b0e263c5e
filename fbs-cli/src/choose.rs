//! `--backend`, `--threads`, `--method` and `--packets` as a registry entry and its options
//! ([`fbs_cli::backends`]), and `fbs backends`.

use fbs_cli::backends::{self, OpenError, Options, Role};
use fbs_core::RayCaster;

use crate::CliError;

/// The backends `--backend` accepts and `fbs view` cycles through, in registry order.
pub fn names() -> Vec<&'static str> {
    backends::names_of(Role::Backend)
}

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

impl Choice {
    fn options(&self) -> Options {
        Options {
            threads: self.threads,
            method: self.method,
            packets: self.packets,
        }
    }

    /// The registry entry, with the options checked against it (without opening it).
    pub fn check(&self) -> Result<&'static backends::Backend, CliError> {
        let b = backends::get_as(&self.backend, Role::Backend).map_err(open_error)?;
        b.check(&self.options()).map_err(open_error)?;
        Ok(b)
    }

    /// The threads the backend runs on, for the stats files (0 where it takes no thread count).
    pub fn threads_used(&self) -> usize {
        match backends::get(&self.backend) {
            Some(b) if b.takes.threads => self.threads.unwrap_or_else(|| {
                std::thread::available_parallelism()
                    .map(|n| n.get())
                    .unwrap_or(1)
            }),
            _ => 0,
        }
    }
}

/// Bad usage is exit 2; a backend that cannot run here is exit 1.
fn open_error(e: OpenError) -> CliError {
    if e.is_usage() {
        CliError::input(e)
    } else {
        CliError::failure(e)
    }
}

/// Open the chosen backend.
pub fn create(c: &Choice) -> Result<Box<dyn RayCaster>, CliError> {
    c.check()?.open(&c.options()).map_err(open_error)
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

/// `fbs backends`.
pub fn list() -> Result<(), CliError> {
    for b in backends::of_role(Role::Backend) {
        match b.describe() {
            Ok(d) => println!("{:<7} available    {d}", b.name),
            Err(e) => println!("{:<7} unavailable  {e}", b.name),
        }
    }
    Ok(())
}
