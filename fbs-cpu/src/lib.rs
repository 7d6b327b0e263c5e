//! # fbs-cpu: the paper's recursive-subdivision ray caster on the CPU
//!
//! [`CpuCaster`] implements [`fbs_core::RayCaster`] with the method of Vyatkin et al.: the view
//! volume is subdivided recursively — a quadtree over the image, binary subdivision along
//! depth — and every cell is tested with the Taylor-bound enclosure of [`fbs_core::bound`].
//! A cell whose enclosure excludes zero holds no surface and is rejected; a cell that is
//! entirely inside resolves all its rays at its front face; the others are split, front to back.
//!
//! The subdivision runs in two phases:
//!
//! 1. **Tiles** ([`subdivide`]): a quadtree over the whole image down to 16 × 16 tiles, each
//!    node enclosing the scene over its rays' whole depth range. Empty tiles are dropped, and
//!    each cell keeps only the perturbations that can be non-zero in it (its *active list*),
//!    so a tile carries a short list of terms. With the Taylor method the nodes above the
//!    tiles use a coarser, cheaper bound for sphere-shaped perturbations (the box of the
//!    support, the term's range over all space); the tiles enclose exactly.
//! 2. **Cells in a tile** (in parallel over tiles, on a rayon pool): the 3D recursion splits
//!    the tile or its depth range, whichever is longer in scene units, until single pixels
//!    (or cells of at most [`subdivide::SEARCH_PIXELS`] pixels whose rays are not proven
//!    monotone, [`subdivide::SEARCH_PIXELS_PACKETS`] where the searches run in packets, twice that
//!    with at most [`subdivide::SEARCH_FEW_TERMS`] perturbations); then each ray's segment is subdivided in 1D ([`ray`]), where every quadric is an exact
//!    quadratic in t. Once a segment is proven to hold a single simple root (a sign change and
//!    a derivative enclosure that excludes zero) a safeguarded Newton iteration finishes it to
//!    far below the scene's epsilon.
//!    Small cells (against the bumps, [`subdivide::COMBINED_CELLS`]) of a one-object scene
//!    whose enclosure holds zero are enclosed once more as one first-order Taylor form of the
//!    whole sum ([`fbs_core::bound::CellSum`], [`fbs_core::bound::CellSlopeSum`]): there the
//!    terms' linear parts dominate, and those of overlapping bumps and dents cancel; the 1D
//!    search sums its segments' polynomial terms the same way
//!    ([`fbs_core::bound::SegmentSum`]).
//!
//! The normal is `-∇F/|∇F|` of the active operand at the hit, the colour the shading of
//! [`fbs_core::shade`]. `threads = 1` is the single-threaded baseline of the speedup charts.
//!
//! **Ray packets.** Under the orthographic camera with a one-object program, the cells solved
//! per ray without further subdivision — no active perturbation (closed-form root), F
//! proven monotone along every ray (Newton), or, with the Taylor method, each ray's 1D search
//! (the rays of a packet going down one tree of segments together, each in its own order;
//! a ray still undecided at epsilon goes on alone) — and whole tiles with no active
//! perturbation resolve their rays 8 at a time with AVX-512 or 4 with AVX2, picked at run time
//! ([`Packets`], [`CpuCaster::set_packets`], `fbs render --packets`). Every lane repeats the
//! scalar path's operations in order, so the frames are the same bit for bit at every width.
#![warn(missing_docs)]

mod coarse;
mod isocells;

/// Whether this CPU has AVX-512 (F, DQ, VL, BW) and AVX2: the code paths compiled for them
/// (phase 1's coarse filter, the cells' slopes) give the same results as the portable ones.
pub(crate) fn has_avx512() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::is_x86_feature_detected as has;
        has!("avx512f") && has!("avx512dq") && has!("avx512vl") && has!("avx512bw") && has!("avx2")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}
pub mod methods;
mod out;
#[cfg(target_arch = "x86_64")]
mod packet;
pub mod ray;
pub mod subdivide;

use std::time::Instant;

use fbs_core::bound::{IntervalMethod, QuadricBound, TaylorMethod};
use fbs_core::{FlatScene, Frame, RayCaster, RayGen, RenderError, View, ViewError};
use rayon::prelude::*;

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

/// How rays are solved (`fbs render --method`).
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub enum Method {
    /// The paper's recursive subdivision with the Taylor bound about the cell centre (default).
    #[default]
    Taylor,
    /// The same subdivision with plain interval arithmetic on the monomials.
    Interval,
    /// Fixed-step ray marching with sign test and bisection ([`methods`]).
    March {
        /// Samples per ray.
        steps: u32,
    },
    /// Sphere tracing with a Lipschitz bound derived per tile, times `factor` ([`methods`]).
    Sphere {
        /// Override factor of the derived bound (1 = as derived).
        factor: f64,
        /// Step limit per ray.
        max_steps: u32,
    },
    /// Exact ray–quadric intersection, for scenes without perturbations ([`methods`]).
    Analytic,
}

impl Method {
    /// Short name (`taylor`, `interval`, `march`, `sphere`, `analytic`).
    pub fn name(&self) -> &'static str {
        match self {
            Method::Taylor => "taylor",
            Method::Interval => "interval",
            Method::March { .. } => "march",
            Method::Sphere { .. } => "sphere",
            Method::Analytic => "analytic",
        }
    }
}

/// How the CPU backend uses ray packets ([`CpuCaster::set_packets`]): the cells of one-object
/// scenes under the orthographic camera resolve several rays at a time with vector
/// instructions, with the same results bit for bit as the scalar path.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum Packets {
    /// Every pixel takes the scalar path.
    Off,
    /// Four rays per packet (x86-64 AVX2).
    Avx2,
    /// Eight rays per packet (x86-64 AVX-512F).
    Avx512,
}

impl Packets {
    /// Rays per packet (0 when off).
    pub fn lanes(self) -> usize {
        match self {
            Packets::Off => 0,
            Packets::Avx2 => 4,
            Packets::Avx512 => 8,
        }
    }

    /// The widest packets this CPU runs.
    pub fn best() -> Packets {
        #[cfg(target_arch = "x86_64")]
        {
            packet::best()
        }
        #[cfg(not(target_arch = "x86_64"))]
        {
            Packets::Off
        }
    }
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
    /// path); a width the CPU lacks falls back to the widest it has. Returns the width now in
    /// use. The frames are the same bit for bit at every width (`tests/packets.rs`); this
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
        if !(view.epsilon > 0.0 && view.epsilon.is_finite()) {
            return Err(ViewError::BadEpsilon(view.epsilon).into());
        }
        let solver = match self.method {
            Method::March { steps } => Some(methods::Solver::March { steps }),
            Method::Sphere { factor, max_steps } => {
                if !(factor > 0.0 && factor.is_finite()) {
                    return Err(RenderError::Backend(format!(
                        "sphere tracing: factor {factor} must be positive"
                    )));
                }
                Some(methods::Solver::Sphere { factor, max_steps })
            }
            Method::Analytic => {
                if !scene.perts.is_empty() {
                    return Err(RenderError::Unavailable {
                        backend: "cpu --method analytic".into(),
                        reason: format!(
                            "the analytic method solves plain quadrics only; this scene has {} perturbations",
                            scene.perts.len()
                        ),
                    });
                }
                Some(methods::Solver::Analytic)
            }
            Method::Taylor | Method::Interval => None,
        };
        let start = Instant::now();
        let rays = RayGen::new(&view.camera, view.width, view.height, scene.bounds)?;
        let background = fbs_core::shade::to_rgba8(scene.background);
        let (tiles, gaps, top) = self.pool.install(|| subdivide::plan::<B>(scene, &rays));
        // Every pixel is written by exactly one job below (a tile or a gap of phase 1: the
        // quadtree's leaves partition the image), so the buffers start uninitialised — no
        // serial fill or zeroing — and are taken as initialised once every job is done.
        let n = view.pixels();
        let covered: usize = tiles
            .iter()
            .map(|t| &t.rect)
            .chain(&gaps)
            .map(|r| r.cols() as usize * r.rows() as usize)
            .sum();
        assert_eq!(covered, n, "phase 1 must partition the image");
        let mut bufs = out::FrameBufs::take(frame, n);
        let fixed_view = rays.is_orthographic().then(|| {
            let d = rays.ray_at(0.5, 0.5).1;
            [-d[0], -d[1], -d[2]]
        });
        let sink = out::Sink {
            out: out::FrameOut::new(&mut bufs, view.width, background),
            shader: out::Shader::new(&scene.lights, fixed_view),
            scene,
            packets: self.packets,
        };
        let jobs = Job::in_image_order(&tiles, &gaps);
        let work = self.pool.install(|| {
            jobs.par_iter()
                .map_init(
                    || subdivide::Scratch::new(scene),
                    |scratch, job| {
                        let tile = match job {
                            Job::Misses(r) => {
                                sink.misses(r);
                                return subdivide::TileWork::default();
                            }
                            Job::Tile(t) => *t,
                        };
                        // The tile's output lines are fetched while its rays are solved.
                        sink.prefetch(&tile.rect);
                        match solver {
                            None => subdivide::render_tile::<B>(
                                scene,
                                &rays,
                                view.epsilon,
                                tile,
                                scratch,
                                &sink,
                            ),
                            Some(s) => methods::render_tile::<B>(
                                scene,
                                &rays,
                                view.epsilon,
                                tile,
                                scratch,
                                s,
                                &sink,
                            ),
                        }
                    },
                )
                .reduce(subdivide::TileWork::default, |a, b| subdivide::TileWork {
                    counters: fbs_core::bound::Counters {
                        cells: a.counters.cells + b.counters.cells,
                        terms: a.counters.terms + b.counters.terms,
                    },
                    hits: a.hits + b.hits,
                })
        });
        drop(sink);
        // SAFETY: every pixel was written (the jobs cover the image, asserted above, and each
        // writes all of its pixels).
        let (depth, normals, rgba) = unsafe { bufs.assume_init() };
        *frame = Frame {
            width: view.width,
            height: view.height,
            depth,
            normals,
            rgba,
            stats: Default::default(),
        };
        let mut stats = top;
        stats.cell_tests += work.counters.cells;
        stats.terms_evaluated += work.counters.terms;
        stats.hit_pixels = work.hits;
        stats.frame_ms = start.elapsed().as_secs_f64() * 1e3;
        frame.stats = stats;
        Ok(())
    }
}

/// One job of a frame's second phase: a tile to ray cast, or rows of a rectangle that phase 1
/// rejected, whose misses are written.
enum Job<'t> {
    Tile(&'t subdivide::Tile),
    Misses(subdivide::Rect),
}

impl<'t> Job<'t> {
    /// Rows of a rejected rectangle per job.
    const MISS_ROWS: u32 = 16;

    /// The tiles and the rejected rectangles (cut into [`Self::MISS_ROWS`]-row pieces) as one
    /// list in image order (by first row, then first column). So each worker writes misses
    /// between its tiles — memory-bound writes beside ray casting, instead of both workers
    /// writing misses at once and then both casting — with one join for the frame (measured in
    /// docs/BENCHMARKS.md: 1–9 % off the frames).
    fn in_image_order(tiles: &'t [subdivide::Tile], gaps: &[subdivide::Rect]) -> Vec<Job<'t>> {
        let mut jobs: Vec<Job> = tiles.iter().map(Job::Tile).collect();
        for g in gaps {
            let mut r0 = g.r0;
            while r0 <= g.r1 {
                let r1 = g.r1.min(r0 + (Self::MISS_ROWS - 1));
                jobs.push(Job::Misses(subdivide::Rect { r0, r1, ..*g }));
                r0 = r1 + 1;
            }
        }
        jobs.sort_unstable_by_key(|j| {
            let r = match j {
                Job::Tile(t) => &t.rect,
                Job::Misses(r) => r,
            };
            (r.r0, r.c0)
        });
        jobs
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

/// The CPU model name from /proc/cpuinfo (or the architecture where that is unavailable).
pub fn cpu_model() -> String {
    std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split(':').nth(1))
                .map(|m| m.trim().to_string())
        })
        .unwrap_or_else(|| std::env::consts::ARCH.to_string())
}
