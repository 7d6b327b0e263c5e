//! The backend registry: every backend fbs knows, one line each in [`ALL`].
//!
//! `fbs backends`, `fbs render --backend`, `fbs animate`, `fbs view` and every fbs-bench study
//! list and open backends through this table and nowhere else. An entry says what the backend
//! is, which options it takes, how to open it and which device it would use. A backend whose
//! crate is an optional dependency (cargo features `wgpu`, `vulkan`, `peers`) stays listed when
//! it is not built, and opening it says which feature builds it.
//!
//! To add a backend: one [`Backend`] line in [`ALL`] (with its open and device functions), and
//! its crate as a dependency of fbs-cli (docs/BACKENDS.md).

use fbs_core::RayCaster;

/// What a backend is for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Role {
    /// One of fbs's own backends: `fbs render --backend`, `fbs animate`, `fbs view` and
    /// `fbs backends` offer it, and the studies run it.
    Backend,
    /// A fixed configuration of a backend that the studies measure others against (the
    /// single-threaded CPU baseline of the speedups).
    Baseline,
    /// Another project's renderer, run by the studies through the same loops and reference.
    Peer,
}

/// Where a backend computes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Device {
    /// On the CPU.
    Cpu,
    /// On a GPU (or a software implementation of one).
    Gpu,
}

/// The options a backend is opened with; a backend refuses an option it does not take
/// ([`Backend::takes`]).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Options {
    /// Worker threads (None: all logical CPUs).
    pub threads: Option<usize>,
    /// The CPU ray solver.
    pub method: fbs_cpu::Method,
    /// CPU ray packets at most this wide (None: the widest the CPU runs).
    pub packets: Option<fbs_cpu::Packets>,
}

impl Options {
    /// Only the options `b` takes (the others left at their defaults): what a study that
    /// gives every backend the same thread count opens each with.
    pub fn taken_by(&self, b: &Backend) -> Options {
        Options {
            threads: self.threads.filter(|_| b.takes.threads),
            method: if b.takes.method {
                self.method
            } else {
                fbs_cpu::Method::Taylor
            },
            packets: self.packets.filter(|_| b.takes.packets),
        }
    }
}

/// Which [`Options`] a backend takes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Takes {
    /// `threads`.
    pub threads: bool,
    /// `method` other than the paper's (Taylor).
    pub method: bool,
    /// `packets`.
    pub packets: bool,
}

/// Why a backend did not open.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum OpenError {
    /// No backend of that name.
    #[error("unknown backend `{name}`; valid: {valid}")]
    Unknown {
        /// The name asked for.
        name: String,
        /// The names there are (of the role asked for), comma-separated.
        valid: String,
    },
    /// An option the backend does not take, or a bad value of one it takes (bad usage).
    #[error("{0}")]
    Options(String),
    /// Its crate is not built into this binary.
    #[error("`{name}` is not built into this binary (cargo feature `{feature}`)")]
    NotBuilt {
        /// The backend.
        name: &'static str,
        /// The cargo feature that builds it.
        feature: &'static str,
    },
    /// It cannot start on this machine (no adapter, no driver, ...).
    #[error("{0}")]
    Start(String),
}

impl OpenError {
    /// Whether the error is bad usage (a name or an option), not the machine.
    pub fn is_usage(&self) -> bool {
        matches!(self, OpenError::Unknown { .. } | OpenError::Options(_))
    }
}

/// A function that opens a backend with options it takes.
pub type OpenFn = fn(&Options) -> Result<Box<dyn RayCaster>, OpenError>;

/// One entry of the registry.
#[derive(Clone, Copy, Debug)]
pub struct Backend {
    /// The name (`--backend`, `--backends`, the CSV files and the charts).
    pub name: &'static str,
    /// What it is, in words.
    pub about: &'static str,
    /// What it is for.
    pub role: Role,
    /// Where it computes.
    pub device: Device,
    /// The options it takes.
    pub takes: Takes,
    /// The cargo feature of fbs-cli that builds it (None: always built).
    pub feature: Option<&'static str>,
    /// Whether it is built into this binary.
    pub built: bool,
    open: OpenFn,
    describe: fn() -> Result<String, String>,
}

impl Backend {
    /// Open it with `o`, refusing options it does not take.
    pub fn open(&self, o: &Options) -> Result<Box<dyn RayCaster>, OpenError> {
        self.check(o)?;
        if !self.built {
            return Err(self.not_built());
        }
        (self.open)(o)
    }

    /// The device it would run on, in words, or why it cannot run here (without rendering).
    pub fn describe(&self) -> Result<String, String> {
        if !self.built {
            return Err(self.not_built().to_string());
        }
        (self.describe)()
    }

    /// Refuse the options it does not take (what [`Backend::open`] checks first).
    pub fn check(&self, o: &Options) -> Result<(), OpenError> {
        let refuse = |flag: &str, taken: fn(&Takes) -> bool| {
            OpenError::Options(format!(
                "{flag} applies to the {} backend, not `{}`",
                names_taking(taken),
                self.name
            ))
        };
        if o.threads.is_some() && !self.takes.threads {
            return Err(refuse("--threads", |t| t.threads));
        }
        if o.packets.is_some() && !self.takes.packets {
            return Err(refuse("--packets", |t| t.packets));
        }
        if o.method != fbs_cpu::Method::Taylor && !self.takes.method {
            return Err(OpenError::Options(format!(
                "--method {} runs on the {} backend only; `{}` runs the paper's method",
                o.method.name(),
                names_taking(|t| t.method),
                self.name
            )));
        }
        Ok(())
    }

    fn not_built(&self) -> OpenError {
        OpenError::NotBuilt {
            name: self.name,
            feature: self.feature.unwrap_or("?"),
        }
    }
}

/// The backends of [`Role::Backend`] that take an option, as text ("cpu").
fn names_taking(taken: fn(&Takes) -> bool) -> String {
    of_role(Role::Backend)
        .filter(|b| taken(&b.takes))
        .map(|b| b.name)
        .collect::<Vec<_>>()
        .join(", ")
}

const CPU_OPTIONS: Takes = Takes {
    threads: true,
    method: true,
    packets: true,
};
const NO_OPTIONS: Takes = Takes {
    threads: false,
    method: false,
    packets: false,
};

/// The registry, in the order backends are listed, run and drawn.
pub static ALL: &[Backend] = &[
    Backend {
        name: "cpu1",
        about: "fbs-cpu on one thread: the baseline of the speedups, like the paper's E8400",
        role: Role::Baseline,
        device: Device::Cpu,
        takes: Takes {
            threads: false,
            ..CPU_OPTIONS
        },
        feature: None,
        built: true,
        open: |o| {
            open_cpu(Options {
                threads: Some(1),
                ..*o
            })
        },
        describe: || describe_cpu(Some(1)),
    },
    Backend {
        name: "cpu",
        about: "fbs-cpu: the paper's method on all logical CPUs (rayon)",
        role: Role::Backend,
        device: Device::Cpu,
        takes: CPU_OPTIONS,
        feature: None,
        built: true,
        open: |o| open_cpu(*o),
        describe: || describe_cpu(None),
    },
    Backend {
        name: "wgpu",
        about:
            "fbs-wgpu: wgpu compute shaders on any adapter wgpu supports (Vulkan, Metal or DX12)",
        role: Role::Backend,
        device: Device::Gpu,
        takes: NO_OPTIONS,
        feature: Some("wgpu"),
        built: cfg!(feature = "wgpu"),
        open: open_wgpu,
        describe: describe_wgpu,
    },
    Backend {
        name: "vulkan",
        about: "fbs-vulkan: the same kernel on raw Vulkan (ash)",
        role: Role::Backend,
        device: Device::Gpu,
        takes: NO_OPTIONS,
        feature: Some("vulkan"),
        built: cfg!(feature = "vulkan"),
        open: open_vulkan,
        describe: describe_vulkan,
    },
    Backend {
        name: "fidget",
        about: "peer: fidget 0.5 (JIT, voxel renderer), sign flipped (fbs_cli::peers)",
        role: Role::Peer,
        device: Device::Cpu,
        takes: Takes {
            threads: true,
            ..NO_OPTIONS
        },
        feature: Some("peers"),
        built: cfg!(feature = "peers"),
        open: open_fidget,
        describe: describe_fidget,
    },
];

/// The entry of a name.
pub fn get(name: &str) -> Option<&'static Backend> {
    ALL.iter().find(|b| b.name == name)
}

/// The entries of one role, in registry order.
pub fn of_role(role: Role) -> impl Iterator<Item = &'static Backend> {
    ALL.iter().filter(move |b| b.role == role)
}

/// Every name, in registry order.
pub fn names() -> Vec<&'static str> {
    ALL.iter().map(|b| b.name).collect()
}

/// The names of one role, in registry order.
pub fn names_of(role: Role) -> Vec<&'static str> {
    of_role(role).map(|b| b.name).collect()
}

/// The single-threaded baseline the speedups divide by.
pub fn baseline() -> &'static Backend {
    of_role(Role::Baseline)
        .next()
        .expect("the registry has a baseline")
}

/// The entry of `name` among the backends of `role`, or the error naming those there are.
pub fn get_as(name: &str, role: Role) -> Result<&'static Backend, OpenError> {
    get(name)
        .filter(|b| b.role == role)
        .ok_or_else(|| OpenError::Unknown {
            name: name.to_string(),
            valid: names_of(role).join(", "),
        })
}

/// Open the backend `name` of [`Role::Backend`] (what `--backend` accepts) with `o`.
pub fn open(name: &str, o: &Options) -> Result<Box<dyn RayCaster>, OpenError> {
    get_as(name, Role::Backend)?.open(o)
}

fn open_cpu(o: Options) -> Result<Box<dyn RayCaster>, OpenError> {
    let mut b = fbs_cpu::CpuCaster::with_method(o.threads, o.method)
        .map_err(|e| OpenError::Options(e.to_string()))?;
    if let Some(p) = o.packets {
        b.set_packets(p);
    }
    Ok(Box::new(b))
}

fn describe_cpu(threads: Option<usize>) -> Result<String, String> {
    fbs_cpu::CpuCaster::new(threads)
        .map(|b| b.device())
        .map_err(|e| e.to_string())
}

fn open_wgpu(_: &Options) -> Result<Box<dyn RayCaster>, OpenError> {
    #[cfg(feature = "wgpu")]
    return fbs_wgpu::WgpuCaster::new()
        .map(|c| Box::new(c) as Box<dyn RayCaster>)
        .map_err(|e| OpenError::Start(e.to_string()));
    #[cfg(not(feature = "wgpu"))]
    unreachable!("only built backends are opened")
}

fn describe_wgpu() -> Result<String, String> {
    #[cfg(feature = "wgpu")]
    return fbs_wgpu::describe().map_err(|e| e.to_string());
    #[cfg(not(feature = "wgpu"))]
    unreachable!("only built backends are described")
}

fn open_vulkan(_: &Options) -> Result<Box<dyn RayCaster>, OpenError> {
    #[cfg(feature = "vulkan")]
    return fbs_vulkan::VulkanCaster::new()
        .map(|c| Box::new(c) as Box<dyn RayCaster>)
        .map_err(|e| OpenError::Start(e.to_string()));
    #[cfg(not(feature = "vulkan"))]
    unreachable!("only built backends are opened")
}

fn describe_vulkan() -> Result<String, String> {
    #[cfg(feature = "vulkan")]
    return fbs_vulkan::describe().map_err(|e| e.to_string());
    #[cfg(not(feature = "vulkan"))]
    unreachable!("only built backends are described")
}

fn open_fidget(o: &Options) -> Result<Box<dyn RayCaster>, OpenError> {
    #[cfg(feature = "peers")]
    return crate::peers::FidgetCaster::new(o.threads)
        .map(|c| Box::new(c) as Box<dyn RayCaster>)
        .map_err(|e| OpenError::Start(e.to_string()));
    #[cfg(not(feature = "peers"))]
    {
        let _ = o;
        unreachable!("only built backends are opened")
    }
}

fn describe_fidget() -> Result<String, String> {
    #[cfg(feature = "peers")]
    return crate::peers::FidgetCaster::new(None)
        .map(|c| c.device())
        .map_err(|e| e.to_string());
    #[cfg(not(feature = "peers"))]
    unreachable!("only built backends are described")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_are_unique_and_there_is_one_baseline() {
        let mut n = names();
        let all = n.len();
        n.sort_unstable();
        n.dedup();
        assert_eq!(n.len(), all);
        assert_eq!(of_role(Role::Baseline).count(), 1);
        assert_eq!(baseline().name, "cpu1");
    }

    #[test]
    fn options_a_backend_does_not_take_are_refused() {
        let wgpu = get("wgpu").unwrap();
        let e = wgpu
            .check(&Options {
                threads: Some(2),
                ..Options::default()
            })
            .unwrap_err();
        assert!(e.is_usage());
        assert_eq!(
            e.to_string(),
            "--threads applies to the cpu backend, not `wgpu`"
        );
        let e = get("cpu1")
            .unwrap()
            .check(&Options {
                threads: Some(2),
                ..Options::default()
            })
            .unwrap_err();
        assert!(e.to_string().contains("not `cpu1`"), "{e}");
        let o = Options {
            threads: Some(3),
            method: fbs_cpu::Method::Interval,
            packets: Some(fbs_cpu::Packets::Off),
        };
        assert_eq!(o.taken_by(wgpu), Options::default());
        assert_eq!(o.taken_by(get("cpu").unwrap()), o);
        assert_eq!(
            o.taken_by(get("fidget").unwrap()),
            Options {
                threads: Some(3),
                ..Options::default()
            }
        );
    }

    #[test]
    fn only_role_backend_names_open_by_name() {
        assert!(matches!(
            open("cpu1", &Options::default()),
            Err(OpenError::Unknown { .. })
        ));
        let e = open("nope", &Options::default()).err().unwrap();
        assert_eq!(
            e.to_string(),
            "unknown backend `nope`; valid: cpu, wgpu, vulkan"
        );
        let c = open("cpu", &Options::default()).unwrap();
        assert_eq!(c.name(), "cpu");
        let c = get("cpu1").unwrap().open(&Options::default()).unwrap();
        assert!(c.device().contains("1 thread"), "{}", c.device());
    }
}
