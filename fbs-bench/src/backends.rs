//! The backend registry: every backend fbs-bench knows, one line each.
//!
//! A backend is built into the binary by its cargo feature (GPU crates are optional
//! dependencies); one that is not built, or cannot start on this machine, is skipped with a
//! message and listed in the run's README. To add a backend, add one line to [`REGISTRY`] with
//! [`starter!`] (and the optional dependency and feature in `Cargo.toml`).

use std::panic::AssertUnwindSafe;

use fbs_core::{FlatScene, Frame, RayCaster, View};

/// A function that starts a backend, or says why it cannot run here.
pub type StartFn = fn() -> Result<Box<dyn RayCaster>, String>;

/// One entry of the registry.
#[derive(Clone, Copy, Debug)]
pub struct Backend {
    /// The name used by `--backends`, in the CSV and in the charts.
    pub name: &'static str,
    /// What it is, in words.
    pub about: &'static str,
    /// Starts it; `None` where it is not built into this binary.
    pub start: Option<StartFn>,
    /// Why it is not built, where it is not (the cargo feature to enable, or the crate missing).
    pub not_built: &'static str,
}

/// `starter!("feature", expr)`: `Some(start function)` when the cargo feature is on, else
/// `None`. `expr` is a `Result<impl RayCaster, impl Display>`; it is compiled only with the
/// feature, so it may name an optional dependency.
#[macro_export]
macro_rules! starter {
    ($feature:literal, $make:expr) => {{
        #[cfg(feature = $feature)]
        let s: Option<$crate::backends::StartFn> = Some(|| match $make {
            Ok(c) => Ok(Box::new(c) as Box<dyn fbs_core::RayCaster>),
            Err(e) => Err(e.to_string()),
        });
        #[cfg(not(feature = $feature))]
        let s: Option<$crate::backends::StartFn> = None;
        s
    }};
}

fn cpu(threads: Option<usize>) -> Result<Box<dyn RayCaster>, String> {
    fbs_cpu::CpuCaster::new(threads)
        .map(|c| Box::new(c) as Box<dyn RayCaster>)
        .map_err(|e| e.to_string())
}

/// The registry, in the order backends run and appear in tables and legends.
pub fn registry() -> Vec<Backend> {
    vec![
        Backend {
            name: "cpu1",
            about: "fbs-cpu on one thread: the baseline of the speedups, like the paper's E8400",
            start: Some(|| cpu(Some(1))),
            not_built: "",
        },
        Backend {
            name: "cpu",
            about: "fbs-cpu on all logical CPUs (rayon)",
            start: Some(|| cpu(None)),
            not_built: "",
        },
        Backend {
            name: "wgpu",
            about: "fbs-wgpu: one WGSL compute dispatch (Vulkan, Metal or DX12)",
            start: starter!("wgpu", fbs_wgpu::WgpuCaster::new()),
            not_built: "not built into this binary (cargo feature `wgpu`)",
        },
        Backend {
            name: "vulkan",
            about: "fbs-vulkan: the same kernel on raw Vulkan (ash)",
            start: starter!("vulkan", fbs_vulkan::VulkanCaster::new()),
            not_built: "not built into this binary (cargo feature `vulkan`)",
        },
        Backend {
            name: "fidget",
            about: "peer: fidget 0.5 (JIT, voxel renderer) on all logical CPUs, sign flipped (crate::peers)",
            start: starter!("peers", crate::peers::FidgetCaster::new(None)),
            not_built: "not built into this binary (cargo feature `peers`)",
        },
    ]
}

/// The names `--backends` accepts, in registry order.
pub const KNOWN: &[&str] = &["cpu1", "cpu", "wgpu", "vulkan", "fidget"];

/// The registry entry of a name.
pub fn lookup(name: &str) -> Option<Backend> {
    registry().into_iter().find(|b| b.name == name)
}

/// A started backend.
pub struct Running {
    /// Registry name.
    pub name: String,
    /// `RayCaster::device()`.
    pub device: String,
    /// The backend.
    pub caster: Box<dyn RayCaster>,
    /// The last frame it rendered; [`Running::render`] writes every frame into these buffers
    /// (`RayCaster::render_into`), so a run does not take fresh memory for every frame.
    pub frame: Frame,
}

impl Running {
    /// A started backend under its registry name.
    pub fn new(name: impl Into<String>, caster: Box<dyn RayCaster>) -> Self {
        Running {
            name: name.into(),
            device: caster.device(),
            caster,
            frame: Frame::default(),
        }
    }

    /// Render one frame into [`Running::frame`], turning a panic into an error.
    pub fn render(&mut self, scene: &FlatScene, view: &View) -> Result<(), String> {
        let (caster, frame) = (&mut self.caster, &mut self.frame);
        match std::panic::catch_unwind(AssertUnwindSafe(|| caster.render_into(scene, view, frame)))
        {
            Ok(Ok(())) => Ok(()),
            Ok(Err(e)) => Err(e.to_string()),
            Err(p) => Err(format!("panicked: {}", panic_message(&p))),
        }
    }
}

/// A backend that was asked for but does not run.
#[derive(Clone, Debug, PartialEq)]
pub struct Skipped {
    /// Registry name.
    pub name: String,
    /// Why.
    pub reason: String,
}

/// Start the named backends in order; those that cannot run are returned as skipped.
pub fn start(names: &[String]) -> (Vec<Running>, Vec<Skipped>) {
    let mut running = Vec::new();
    let mut skipped = Vec::new();
    for name in names {
        let Some(b) = lookup(name) else {
            skipped.push(Skipped {
                name: name.clone(),
                reason: "unknown backend".into(),
            });
            continue;
        };
        let Some(start) = b.start else {
            skipped.push(Skipped {
                name: name.clone(),
                reason: b.not_built.into(),
            });
            continue;
        };
        // A backend may panic while starting (a driver, a bug): that is a backend that
        // cannot run here, not a crash of the whole run.
        match std::panic::catch_unwind(start) {
            Ok(Ok(caster)) => running.push(Running::new(name.clone(), caster)),
            Ok(Err(reason)) => skipped.push(Skipped {
                name: name.clone(),
                reason: format!("cannot start: {reason}"),
            }),
            Err(p) => skipped.push(Skipped {
                name: name.clone(),
                reason: format!("panicked while starting: {}", panic_message(&p)),
            }),
        }
    }
    (running, skipped)
}

/// Start every peer renderer built into this binary (cargo feature `peers`: fidget) on
/// `threads` threads, the same count the CPU methods of a study use. Without the feature the
/// list is empty.
pub fn start_peers(threads: usize) -> (Vec<Running>, Vec<Skipped>) {
    #[allow(unused_mut)]
    let mut running = Vec::new();
    #[allow(unused_mut)]
    let mut skipped = Vec::new();
    #[cfg(feature = "peers")]
    match crate::peers::FidgetCaster::new(Some(threads)) {
        Ok(c) => running.push(Running::new("fidget", Box::new(c))),
        Err(e) => skipped.push(Skipped {
            name: "fidget".into(),
            reason: format!("cannot start: {e}"),
        }),
    }
    #[cfg(not(feature = "peers"))]
    let _ = threads;
    (running, skipped)
}

/// The text of a panic payload.
pub fn panic_message(p: &Box<dyn std::any::Any + Send>) -> String {
    if let Some(s) = p.downcast_ref::<&str>() {
        s.to_string()
    } else if let Some(s) = p.downcast_ref::<String>() {
        s.clone()
    } else {
        "unknown panic".into()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn known_matches_registry() {
        let names: Vec<&str> = registry().iter().map(|b| b.name).collect();
        assert_eq!(names, KNOWN);
    }
}
