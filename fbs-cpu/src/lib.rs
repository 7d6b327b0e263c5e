//! # fbs-cpu: the paper's recursive-subdivision ray caster on the CPU
//!
//! [`CpuCaster`] implements [`fbs_core::RayCaster`] with the method of Vyatkin et al.: the view
//! volume is subdivided recursively — a quadtree over the image, binary subdivision along
//! depth — and every cell is tested with the Taylor-bound enclosure of [`fbs_core::bound`].
//! A cell whose enclosure excludes zero holds no surface and is rejected; a cell that is
//! entirely inside resolves all its rays at its front face; the others are split, front to back.
//!
//! A frame runs in two phases:
//!
//! 1. **Plan** ([`plan`]): a quadtree over the whole image down to 16 × 16 tiles, each node
//!    enclosing the scene over its rays' whole depth range. Empty nodes are dropped, and each
//!    tile keeps only the perturbations that can be non-zero in it (its *active list*).
//! 2. **Tiles** (in parallel, on a rayon pool): the 3D recursion of each tile splits its
//!    rectangle or its depth range until a cell is rejected, filled, proven monotone along its
//!    rays (each ray then solved directly by safeguarded Newton) or small enough for each ray's
//!    1D search along its segment, where every quadric is an exact quadratic in t.
//!
//! The normal is `-∇F/|∇F|` of the active operand at the hit, the colour the shading of
//! [`fbs_core::shade`]. `threads = 1` is the single-threaded baseline of the speedup charts.
//!
//! **Set operations.** Where the set-operation program has the sign of one object over a cell
//! (the other operands cannot change it there), that cell and the cells inside it are solved
//! as that object alone, by every one-object path below.
//!
//! **Ray packets.** Under the orthographic camera, where the program is one object, the rays
//! of a cell solved without further subdivision go through packets of 8 (AVX-512) or 4 (AVX2)
//! lanes, picked at run time ([`Packets`], [`CpuCaster::set_packets`], `fbs render
//! --packets`); under the perspective camera the closed-form cells do. Every lane repeats the
//! scalar path's operations in order, so the frames are the same bit for bit at every width.
//!
//! **Where things are.** `render.rs`: one frame, phase 1 then the tiles and misses in
//! parallel. `plan/`: phase 1 (`coarse.rs`: its columns of sphere-shaped supports). `tile/`:
//! phase 2 (`cells.rs` the recursion, `search.rs` the small cells' searches, `packets.rs` the
//! cells in packets, `rays.rs` a tile's rays). `enclose/`: a cell's enclosures and slopes
//! (`spheres.rs`: sphere-shaped terms as columns; `prune.rs`: the program pruned per cell).
//! `ray/`: one ray's terms and 1D search. `roots.rs`: closed-form roots and Newton. `hit.rs`: hit records. `shade.rs`: shading.
//! `frame.rs`: the frame's buffers and pixel writes. `packet/`: the packets (`wide.rs` the
//! vector layer, `v4.rs`/`v8.rs` its AVX2 and AVX-512 forms, a file per kernel). `methods.rs`:
//! [`Method`] and the other solvers (march, sphere tracing, analytic).
#![warn(missing_docs)]

mod enclose;
mod features;
mod frame;
mod hit;
mod methods;
#[cfg(any(debug_assertions, test))]
mod owners;
mod packet;
mod partial;
pub mod plan;
mod ray;
mod render;
mod roots;
mod shade;
mod tile;

pub use features::cpu_model;
pub use methods::Method;
pub use packet::Packets;

use fbs_core::bound::{IntervalMethod, QuadricBound, TaylorMethod};
use fbs_core::{FlatScene, Frame, RayCaster, RenderError, View};

/// Errors creating a CPU backend.
#[derive(Debug, thiserror::Error)]
pub enum CpuError {
    /// Zero threads requested.
    #[error("--threads must be at least 1")]
    ZeroThreads,
    /// The thread pool could not start.
    #[error("cannot start a pool of {threads} threads: {reason}")]
    Pool {
        /// Threads requested.
        threads: usize,
        /// What rayon said.
        reason: String,
    },
}

/// The CPU backend.
pub struct CpuCaster {
    pool: rayon::ThreadPool,
    threads: usize,
    method: Method,
    packets: Packets,
}

impl CpuCaster {
    /// A backend with `threads` worker threads (`None`: one per logical CPU).
    pub fn new(threads: Option<usize>) -> Result<Self, CpuError> {
        Self::with_method(threads, Method::Taylor)
    }

    /// A backend using the given enclosure method.
    pub fn with_method(threads: Option<usize>, method: Method) -> Result<Self, CpuError> {
        let threads = match threads {
            Some(0) => return Err(CpuError::ZeroThreads),
            Some(n) => n,
            None => std::thread::available_parallelism()
                .map(|n| n.get())
                .unwrap_or(1),
        };
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .thread_name(|i| format!("fbs-cpu-{i}"))
            .build()
            .map_err(|e| CpuError::Pool {
                threads,
                reason: e.to_string(),
            })?;
        Ok(CpuCaster {
            pool,
            threads,
            method,
            packets: Packets::best(),
        })
    }

    /// Number of worker threads.
    pub fn threads(&self) -> usize {
        self.threads
    }

    /// The enclosure method.
    pub fn method(&self) -> Method {
        self.method
    }

    /// The ray packets in use (by default the widest the CPU runs: [`Packets::best`]).
    pub fn packets(&self) -> Packets {
        self.packets
    }

    /// Use packets of at most this width (`Packets::Off`: every pixel takes the scalar
    /// path); a width the CPU lacks falls back to the widest it has. The cells' enclosures of
    /// the perturbations in columns take the same width (AVX-512 forms with `Avx512`, the AVX2
    /// forms with `Avx2`, the portable code with `Off`). Returns the width now in use. The frames are the same bit for bit at every width (`tests/packets.rs`); this
    /// exists to show that and to measure the difference.
    pub fn set_packets(&mut self, at_most: Packets) -> Packets {
        self.packets = at_most.min(Packets::best());
        self.packets
    }

    fn render_with<B: QuadricBound>(
        &self,
        scene: &FlatScene,
        view: &View,
        frame: &mut Frame,
    ) -> Result<(), RenderError> {
        render::render::<B>(&self.pool, self.method, self.packets, scene, view, frame)
    }
}

impl RayCaster for CpuCaster {
    fn name(&self) -> &str {
        "cpu"
    }

    fn device(&self) -> String {
        let packets = match self.packets {
            Packets::Off => "",
            Packets::Avx2 => ", AVX2 packets",
            Packets::Avx512 => ", AVX-512 packets",
        };
        format!(
            "{} ({} thread{}{packets})",
            cpu_model(),
            self.threads,
            if self.threads == 1 { "" } else { "s" }
        )
    }

    fn render(&mut self, scene: &FlatScene, view: &View) -> Result<Frame, RenderError> {
        fbs_core::render_new(self, scene, view)
    }

    /// Writes into `frame`'s own allocations (grown where they are too small).
    fn render_into(
        &mut self,
        scene: &FlatScene,
        view: &View,
        frame: &mut Frame,
    ) -> Result<(), RenderError> {
        match self.method {
            Method::Interval => self.render_with::<IntervalMethod>(scene, view, frame),
            _ => self.render_with::<TaylorMethod>(scene, view, frame),
        }
    }
}
