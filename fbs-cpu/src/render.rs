//! One frame: phase 1's plan, then phase 2's tiles and the rejected rectangles' misses as one
//! parallel list in image order, written straight into the frame's buffers.

use std::time::Instant;

use fbs_core::bound::QuadricBound;
use fbs_core::{FlatScene, Frame, RayGen, RenderError, View, ViewError};
use rayon::prelude::*;

use crate::frame::{FrameBufs, FrameWriter, Output};
use crate::methods::{self, Method};
use crate::packet::Packets;
use crate::plan::{self, Rect, Tile};
use crate::roots::depth_step;
use crate::shade::Shader;
use crate::tile::{self, Scratch, TileWork};

/// Render `scene` under `view` into `frame` on `pool` with the given method and packets.
pub(crate) fn render<B: QuadricBound>(
    pool: &rayon::ThreadPool,
    method: Method,
    packets: Packets,
    scene: &FlatScene,
    view: &View,
    frame: &mut Frame,
) -> Result<(), RenderError> {
    if !(view.epsilon > 0.0 && view.epsilon.is_finite()) {
        return Err(ViewError::BadEpsilon(view.epsilon).into());
    }
    let per_ray = match method {
        Method::March { .. } => true,
        Method::Sphere { factor, .. } => {
            if !(factor > 0.0 && factor.is_finite()) {
                return Err(RenderError::Backend(format!(
                    "sphere tracing: factor {factor} must be positive"
                )));
            }
            true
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
            true
        }
        Method::Taylor | Method::Interval => false,
    };
    let start = Instant::now();
    let rays = RayGen::new(&view.camera, view.width, view.height, scene.bounds)?;
    // The depth precision, raised where f64 cannot resolve it at the frame's far end (so
    // every bisection along the rays ends: `crate::roots`).
    let eps = depth_step(view.epsilon, rays.t_range().1);
    let background = fbs_core::shade::to_rgba8(scene.background);
    let (tiles, gaps, top) = pool.install(|| plan::plan::<B>(scene, &rays));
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
    let mut bufs = FrameBufs::take(frame, n);
    let fixed_view = rays.is_orthographic().then(|| {
        let d = rays.ray_at(0.5, 0.5).1;
        [-d[0], -d[1], -d[2]]
    });
    let sink = Output {
        out: FrameWriter::new(&mut bufs, view.width, background),
        shader: Shader::new(&scene.lights, fixed_view),
        scene,
    };
    let jobs = Task::in_image_order(&tiles, &gaps);
    let work = pool.install(|| {
        jobs.par_iter()
            .map_init(
                || Scratch::new(scene),
                |scratch, job| {
                    let tile = match job {
                        Task::Misses(r) => {
                            sink.misses(r);
                            return TileWork::default();
                        }
                        Task::Tile(t) => *t,
                    };
                    // The tile's output lines are fetched while its rays are solved.
                    sink.prefetch(&tile.rect);
                    if per_ray {
                        methods::render_tile::<B>(
                            scene, &rays, eps, tile, scratch, method, &sink, packets,
                        )
                    } else {
                        tile::render_tile::<B>(scene, &rays, eps, tile, scratch, &sink, packets)
                    }
                },
            )
            .reduce(TileWork::default, |a, b| TileWork {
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

/// One job of a frame's second phase: a tile to ray cast, or rows of a rectangle that phase 1
/// rejected, whose misses are written.
enum Task<'t> {
    Tile(&'t Tile),
    Misses(Rect),
}

impl<'t> Task<'t> {
    /// Rows of a rejected rectangle per job.
    const MISS_ROWS: u32 = 16;

    /// The tiles and the rejected rectangles (cut into [`Self::MISS_ROWS`]-row pieces) as one
    /// list in image order (by first row, then first column). So each worker writes misses
    /// between its tiles — memory-bound writes beside ray casting, instead of both workers
    /// writing misses at once and then both casting — with one join for the frame.
    fn in_image_order(tiles: &'t [Tile], gaps: &[Rect]) -> Vec<Task<'t>> {
        let mut jobs: Vec<Task> = tiles.iter().map(Task::Tile).collect();
        for g in gaps {
            let mut r0 = g.r0;
            while r0 <= g.r1 {
                let r1 = g.r1.min(r0 + (Self::MISS_ROWS - 1));
                jobs.push(Task::Misses(Rect { r0, r1, ..*g }));
                r0 = r1 + 1;
            }
        }
        jobs.sort_unstable_by_key(|j| {
            let r = match j {
                Task::Tile(t) => &t.rect,
                Task::Misses(r) => r,
            };
            (r.r0, r.c0)
        });
        jobs
    }
}
