//! Starting backends for a study, through the registry of fbs-cli
//! ([`fbs_cli::backends`]: every backend by name, what it is, how it opens, which device it
//! uses). A backend that is not built into this binary (cargo features `wgpu`, `vulkan`,
//! `peers`), or cannot start on this machine, is skipped with a message and listed in the
//! run's README.

use std::panic::AssertUnwindSafe;

pub use fbs_cli::backends::{baseline, get, names, of_role, Backend, Device, Options, Role, ALL};
use fbs_core::{FlatScene, Frame, RayCaster, View};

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

    /// Render `frames` frames of `scene` one after the other through
    /// `RayCaster::render_frames` (a GPU backend keeps several in flight), the last one into
    /// [`Running::frame`]; `each` gets every frame as it is handed over. A panic is an error.
    pub fn render_frames(
        &mut self,
        scene: &FlatScene,
        view: &View,
        frames: usize,
        each: &mut dyn FnMut(&Frame),
    ) -> Result<(), String> {
        let input = (std::sync::Arc::new(scene.clone()), *view);
        let (caster, kept) = (&mut self.caster, &mut self.frame);
        let run = || {
            caster.render_frames(&mut |i| (i < frames).then(|| input.clone()), &mut |i, f| {
                each(f);
                if i + 1 == frames {
                    std::mem::swap(kept, f);
                }
                true
            })
        };
        match std::panic::catch_unwind(AssertUnwindSafe(run)) {
            Ok(Ok(n)) if n == frames => Ok(()),
            Ok(Ok(n)) => Err(format!("rendered {n} of {frames} frames")),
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

/// Start the named backends in order, each with the options of `o` it takes (a study gives
/// every backend the same thread count); those that cannot run are returned as skipped.
pub fn start_with(names: &[String], o: &Options) -> (Vec<Running>, Vec<Skipped>) {
    let mut running = Vec::new();
    let mut skipped = Vec::new();
    for name in names {
        let Some(b) = get(name) else {
            skipped.push(Skipped {
                name: name.clone(),
                reason: "unknown backend".into(),
            });
            continue;
        };
        if !b.built {
            skipped.push(Skipped {
                name: name.clone(),
                reason: format!(
                    "not built into this binary (cargo feature `{}`)",
                    b.feature.unwrap_or("?")
                ),
            });
            continue;
        }
        // A backend may panic while starting (a driver, a bug): that is a backend that
        // cannot run here, not a crash of the whole run.
        match std::panic::catch_unwind(|| b.open(&o.taken_by(b))) {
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

/// Start the named backends in order with their defaults (`cpu1` on one thread, `cpu` on all).
pub fn start(names: &[String]) -> (Vec<Running>, Vec<Skipped>) {
    start_with(names, &Options::default())
}

/// Start every peer renderer of the registry ([`Role::Peer`]) on `threads` threads, the same
/// count the CPU methods of a study use; one not built into this binary is skipped.
pub fn start_peers(threads: usize) -> (Vec<Running>, Vec<Skipped>) {
    let names: Vec<String> = of_role(Role::Peer).map(|b| b.name.to_string()).collect();
    start_with(
        &names,
        &Options {
            threads: Some(threads),
            ..Options::default()
        },
    )
}

/// The registry's CPU backend (`cpu`): the one of [`Role::Backend`] on [`Device::Cpu`].
pub fn cpu() -> &'static Backend {
    of_role(Role::Backend)
        .find(|b| b.device == Device::Cpu)
        .expect("the registry has a CPU backend")
}

/// The name of [`cpu`].
pub fn cpu_name() -> &'static str {
    cpu().name
}

/// Open the CPU backend ([`cpu`]) on `threads` threads with `method`.
pub fn open_cpu(threads: usize, method: fbs_cpu::Method) -> Result<Box<dyn RayCaster>, String> {
    cpu()
        .open(&Options {
            threads: Some(threads),
            method,
            packets: None,
        })
        .map_err(|e| e.to_string())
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
    fn threads_go_to_the_backends_that_take_them() {
        let (r, s) = start_with(
            &["cpu".into(), "cpu1".into(), "nope".into()],
            &Options {
                threads: Some(3),
                ..Options::default()
            },
        );
        assert_eq!(s.len(), 1, "{s:?}");
        assert_eq!(s[0].reason, "unknown backend");
        assert!(r[0].device.contains("3 threads"), "{}", r[0].device);
        assert!(r[1].device.contains("1 thread"), "{}", r[1].device);
    }
}
