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
    // quadtree's leaves partition the image, checked here because the frame's raw writes rest
    // on it), so the buffers start uninitialised — no serial fill or zeroing — and are taken
    // as initialised once every job is done.
    let n = view.pixels();
    let parts = tiles.iter().map(|t| &t.rect).chain(&gaps);
    if let Err(e) = plan::check_partition(view.width, view.height, parts) {
        panic!("phase 1 does not partition the image: {e}");
    }
    let mut bufs = FrameBufs::take(frame, n);
    let fixed_view = rays.is_orthographic().then(|| -rays.ray_at(0.5, 0.5).1);
    let sink = Output {
        out: FrameWriter::new(&mut bufs, view.width, background),
        shader: Shader::new(&scene.lights, fixed_view),
    };
    // The cells where a difference reduces to its subtrahend alone are solved in the scene
    // with every free form negated (`crate::enclose::prune`); not with per-term colours, whose
    // blend weighs the terms' values with their own signs (`fbs_core::paint`).
    let negated =
        (!per_ray && scene.program.contains(&fbs_core::Op::Diff) && scene.term_colors.is_none())
            .then(|| crate::enclose::prune::negated(scene));
    let jobs = Task::in_image_order(&tiles, &gaps);
    let work = pool.install(|| {
        jobs.par_iter()
            .enumerate()
            .map_init(
                || Scratch::new(scene),
                |scratch, (id, job)| {
                    let _claim = sink.out.claim(id, job.rect());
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
                        tile::render_tile::<B>(
                            scene,
                            negated.as_ref(),
                            &rays,
                            eps,
                            tile,
                            scratch,
                            &sink,
                            packets,
                        )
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
    sink.out.check_complete();
    drop(sink);
    // SAFETY: every element was written: the jobs' rectangles partition the image (checked
    // above) and each job writes each of its pixels whole (checked in debug builds and the
    // crate's tests; `crate::frame`).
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
    /// The job's pixels.
    fn rect(&self) -> Rect {
        match self {
            Task::Tile(t) => t.rect,
            Task::Misses(r) => *r,
        }
    }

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

#[cfg(test)]
mod tests {
    //! The frame's raw writes (`crate::frame`) under the ownership checks of `crate::owners`,
    //! which the crate's tests compile in: on every built-in family, every example, the
    //! benchmark's scene files and random scenes, cameras and sizes, with every method and
    //! packet width, no job writes a pixel it does not own or another job wrote, and every
    //! pixel is written whole (each check panics otherwise).

    use fbs_core::builtin::SplitMix64;
    use fbs_core::glam::DVec3;
    use fbs_core::{
        Aabb, Camera, Csg, FlatScene, FreeForm, Object, Perturbation, Projection, Quadric,
        RayCaster, Scene, View,
    };

    use crate::{CpuCaster, Method, Packets};

    fn frames(scene: &Scene, view: &View) -> usize {
        let flat = FlatScene::lower(scene).unwrap();
        let mut methods = vec![
            Method::Taylor,
            Method::Interval,
            Method::March { steps: 64 },
            Method::Sphere {
                factor: 1.0,
                max_steps: 256,
            },
        ];
        if flat.perts.is_empty() {
            methods.push(Method::Analytic);
        }
        let mut n = 0;
        for m in methods {
            let widths: &[Packets] = if m == Method::Taylor {
                &[Packets::Off, Packets::Avx2, Packets::Avx512]
            } else {
                &[Packets::Avx512]
            };
            for &w in widths {
                let mut cpu = CpuCaster::with_method(Some(2), m).unwrap();
                cpu.set_packets(w);
                let f = cpu.render(&flat, view).unwrap();
                assert_eq!(f.depth.len(), view.pixels());
                n += 1;
            }
        }
        n
    }

    fn file(path: &std::path::Path) -> Scene {
        let text = std::fs::read_to_string(path).unwrap();
        let name = path.file_stem().unwrap().to_string_lossy().to_string();
        fbs_core::load::parse_scene(&text, &path.to_string_lossy(), &name).unwrap()
    }

    fn toml_files(dir: &str) -> Vec<std::path::PathBuf> {
        let dir = format!("{}/../{dir}", env!("CARGO_MANIFEST_DIR"));
        let mut v: Vec<_> = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().path())
            .filter(|p| p.extension().is_some_and(|e| e == "toml"))
            .collect();
        v.sort();
        v
    }

    fn random_quadric(g: &mut SplitMix64) -> Quadric {
        let c = [g.range(-0.5, 0.5), g.range(-0.5, 0.5), g.range(-0.5, 0.5)];
        match g.next_u64() % 5 {
            0 => Quadric::sphere(DVec3::from_array(c), g.range(0.2, 0.9)),
            1 => Quadric::ellipsoid(
                DVec3::from_array(c),
                DVec3::new(g.range(0.1, 0.9), g.range(0.1, 0.9), g.range(0.1, 0.9)),
            ),
            2 => Quadric::cylinder(DVec3::from_array(c), g.direction(), g.range(0.1, 0.5)).unwrap(),
            3 => Quadric::plane(g.direction(), g.range(-0.5, 0.5)).unwrap(),
            _ => Quadric::new(std::array::from_fn(|_| g.range(-1.0, 1.0))),
        }
    }

    fn random_scene(g: &mut SplitMix64, k: usize) -> (Scene, View) {
        let objects: Vec<Object> = (0..1 + g.next_u64() % 3)
            .map(|_| {
                let mut form = FreeForm::new(random_quadric(g));
                for _ in 0..g.next_u64() % 12 {
                    let c = [g.range(-0.9, 0.9), g.range(-0.9, 0.9), g.range(-0.9, 0.9)];
                    let r = g.range(0.05, 0.4);
                    let quadric = if g.unit() < 0.5 {
                        Quadric::sphere(DVec3::from_array(c), r)
                    } else {
                        Quadric::ellipsoid(
                            DVec3::from_array(c),
                            DVec3::new(r, r * g.range(0.3, 2.0), r * g.range(0.3, 2.0)),
                        )
                    };
                    let form_factor = g.range(-0.2, 0.2) / r.powi(6);
                    form.perturbations.push(Perturbation {
                        quadric,
                        form_factor,
                    });
                }
                Object::new(form)
            })
            .collect();
        let n = objects.len();
        let mut scene = Scene::new(format!("random-{k}"), objects);
        let mut csg = Csg::Object(0);
        for o in 1..n {
            let b = Box::new(Csg::Object(o));
            csg = match g.next_u64() % 3 {
                0 => Csg::Union(Box::new(csg), b),
                1 => Csg::Intersection(Box::new(csg), b),
                _ => Csg::Difference(Box::new(csg), b),
            };
        }
        scene.combine = Some(csg);
        if g.unit() < 0.3 {
            let lo = [g.range(-1.0, 0.0), g.range(-1.0, 0.0), g.range(-1.0, 0.0)];
            scene.bounds = Some(Aabb {
                min: DVec3::from_array(lo),
                max: DVec3::from_array(lo.map(|v| v + g.range(0.3, 1.5))),
            });
        }
        let sizes = [1, 2, 7, 16, 17, 33, 64, 100, 150];
        let mut view = View::new(
            sizes[g.next_u64() as usize % sizes.len()],
            sizes[g.next_u64() as usize % sizes.len()],
        );
        if g.unit() < 0.5 {
            let d = g.direction();
            let r = g.range(2.0, 4.0);
            view.camera = Camera {
                projection: Projection::Perspective {
                    eye: d.map(|v| v * r),
                    target: DVec3::ZERO,
                    up: if d[1].abs() > 0.9 {
                        DVec3::new(1.0, 0.0, 0.0)
                    } else {
                        DVec3::new(0.0, 1.0, 0.0)
                    },
                    fov_y: g.range(15.0, 70.0),
                },
            };
        }
        (scene, view)
    }

    #[test]
    fn every_pixel_is_written_once_and_whole_by_its_own_job() {
        let mut n = 0;
        for name in [
            "sphere",
            "paper-0",
            "paper-16",
            "paper-256",
            "paper-4096",
            "bumps-16",
            "bumps-256",
        ] {
            let scene = fbs_core::builtin::by_name(name).unwrap();
            for (w, h) in [(64, 64), (97, 61), (300, 200)] {
                n += frames(&scene, &View::new(w, h));
            }
        }
        for path in toml_files("examples")
            .into_iter()
            .chain(toml_files("fbs-bench/scenes"))
        {
            let scene = file(&path);
            for (w, h) in [(64, 64), (131, 77)] {
                let mut view = View::new(w, h);
                view.camera = scene.camera;
                n += frames(&scene, &view);
            }
        }
        let mut g = SplitMix64(0x5eed);
        for k in 0..40 {
            let (scene, view) = random_scene(&mut g, k);
            n += frames(&scene, &view);
        }
        assert!(n > 500, "only {n} frames");
    }
}
