//! `fbs render` and `fbs check`.

use std::path::PathBuf;

use clap::Args;
use fbs_core::{FlatScene, Frame, Scene, View};

use crate::camera::{Placement, ViewCamera};
use crate::choose::{self, Choice};
use crate::CliError;

/// Largest image side accepted.
pub const MAX_SIDE: u32 = 16384;
/// Largest `--repeat`.
pub const MAX_REPEAT: usize = 100_000;
/// Most `--threads` (each is an OS thread started before the first frame).
pub const MAX_THREADS: usize = 1024;

#[derive(Args, Debug)]
pub struct RenderArgs {
    /// Scene file (.toml) or built-in scene name (see `fbs scenes`).
    pub scene: String,
    /// Output PNG (default: <scene name>.png in the current directory).
    #[arg(short = 'o', long = "output", value_name = "OUT.png")]
    pub output: Option<PathBuf>,
    /// Backend: cpu, wgpu or vulkan.
    #[arg(long, default_value = "cpu")]
    pub backend: String,
    /// CPU worker threads (1 = the single-threaded baseline; default: all cores).
    #[arg(long, value_name = "N")]
    pub threads: Option<usize>,
    /// Image size, overriding the scene's [render] width and height.
    #[arg(long, value_name = "WxH")]
    pub size: Option<String>,
    /// Write the depth map (the ray parameter of the first hit, NaN on misses), by the file's
    /// extension: FILE.npy (NumPy <f4, shape (H, W)) or FILE.exr (OpenEXR, one 32-bit float
    /// channel Z).
    #[arg(long, value_name = "FILE")]
    pub depth: Option<PathBuf>,
    /// Write the unit outward normals (NaN on misses), by the file's extension: FILE.npy (NumPy
    /// <f4, shape (H, W, 3)) or FILE.exr (OpenEXR, 32-bit float channels R, G, B = x, y, z).
    #[arg(long, value_name = "FILE")]
    pub normals: Option<PathBuf>,
    /// Write timing and work statistics as JSON.
    #[arg(long, value_name = "FILE.json")]
    pub stats: Option<PathBuf>,
    /// Depth precision in scene units (overrides the scene's [render] epsilon).
    #[arg(long, value_name = "E", allow_negative_numbers = true)]
    pub epsilon: Option<f64>,
    /// Render K frames and report their median time (all K in the stats file).
    #[arg(long, value_name = "K", default_value_t = 1)]
    pub repeat: usize,
    /// CPU ray solver: taylor (the paper's subdivision with the Taylor bound, default), interval
    /// (same subdivision, plain interval arithmetic), march (fixed steps, see --steps), sphere
    /// (sphere tracing, see --lipschitz and --steps), analytic (exact, plain quadrics only).
    #[arg(long, value_name = "M", default_value = "taylor")]
    pub method: String,
    /// march: samples per ray (default 256); sphere: step limit per ray (default 512).
    #[arg(long, value_name = "N")]
    pub steps: Option<u32>,
    /// sphere: factor applied to the Lipschitz bound derived from the scene (default 1).
    #[arg(long, value_name = "K", allow_negative_numbers = true)]
    pub lipschitz: Option<f64>,
    /// Render the scene at time T of its animation (docs/scene-format.md, "Animation"; default 0).
    #[arg(long, value_name = "T", allow_negative_numbers = true)]
    pub frame: Option<f64>,
    /// Replace the scene's camera with the [camera] table of FILE (as `fbs view` saves it).
    #[arg(long, value_name = "FILE")]
    pub camera: Option<PathBuf>,
    /// CPU ray packets, at most this wide: avx512 (8 rays), avx2 (4), off (every pixel
    /// scalar). Default: the widest the CPU runs. The images are the same bit for bit.
    #[arg(long, value_name = "W")]
    pub packets: Option<String>,
}

fn load(arg: &str) -> Result<Scene, CliError> {
    fbs_core::load_scene(arg).map_err(CliError::input)
}

pub fn parse_size(s: &str) -> Result<(u32, u32), CliError> {
    let bad = || {
        CliError::input(format!(
            "--size `{s}`: expected WxH with integers from 1 to {MAX_SIDE}, e.g. 1024x768"
        ))
    };
    let (w, h) = s.split_once(['x', 'X']).ok_or_else(bad)?;
    let w: u32 = w.trim().parse().map_err(|_| bad())?;
    let h: u32 = h.trim().parse().map_err(|_| bad())?;
    if w == 0 || h == 0 || w > MAX_SIDE || h > MAX_SIDE {
        return Err(bad());
    }
    Ok((w, h))
}

fn median(v: &[f64]) -> f64 {
    let mut s = v.to_vec();
    s.sort_by(|a, b| a.total_cmp(b));
    let n = s.len();
    if n == 0 {
        f64::NAN
    } else if n % 2 == 1 {
        s[n / 2]
    } else {
        0.5 * (s[n / 2 - 1] + s[n / 2])
    }
}

/// `--threads`: from 1 to [`MAX_THREADS`] (each is an OS thread started before the first frame).
pub fn check_threads(threads: Option<usize>) -> Result<(), CliError> {
    if threads.is_some_and(|t| t == 0 || t > MAX_THREADS) {
        return Err(CliError::input(format!(
            "--threads must be from 1 to {MAX_THREADS}"
        )));
    }
    Ok(())
}

/// The CPU method of `--method`, `--steps` and `--lipschitz`.
pub fn parse_method(
    m: &str,
    steps: Option<u32>,
    lipschitz: Option<f64>,
) -> Result<fbs_cpu::Method, CliError> {
    let max_steps = fbs_core::limits::MAX_STEPS;
    if steps.is_some_and(|n| n == 0 || n > max_steps) {
        return Err(CliError::input(format!(
            "--steps must be from 1 to {max_steps}"
        )));
    }
    if let Some(k) = lipschitz {
        if !(k > 0.0 && k.is_finite()) {
            return Err(CliError::input(format!(
                "--lipschitz {k}: must be a positive finite number"
            )));
        }
    }
    if steps.is_some() && !matches!(m, "march" | "sphere") {
        return Err(CliError::input(
            "--steps applies to --method march and sphere only",
        ));
    }
    if lipschitz.is_some() && m != "sphere" {
        return Err(CliError::input(
            "--lipschitz applies to --method sphere only",
        ));
    }
    Ok(match m {
        "taylor" => fbs_cpu::Method::Taylor,
        "interval" => fbs_cpu::Method::Interval,
        "march" => fbs_cpu::Method::March {
            steps: steps.unwrap_or(256),
        },
        "sphere" => fbs_cpu::Method::Sphere {
            factor: lipschitz.unwrap_or(1.0),
            max_steps: steps.unwrap_or(512),
        },
        "analytic" => fbs_cpu::Method::Analytic,
        m => {
            return Err(CliError::input(format!(
                "unknown --method `{m}`; valid: taylor, interval, march, sphere, analytic"
            )))
        }
    })
}

/// `fbs render`.
pub fn render(a: RenderArgs) -> Result<(), CliError> {
    let method = parse_method(&a.method, a.steps, a.lipschitz)?;
    check_threads(a.threads)?;
    if a.repeat == 0 || a.repeat > MAX_REPEAT {
        return Err(CliError::input(format!(
            "--repeat must be from 1 to {MAX_REPEAT}"
        )));
    }
    if let Some(e) = a.epsilon {
        if !(e > 0.0 && e.is_finite()) {
            return Err(CliError::input(format!(
                "--epsilon {e}: must be a positive finite number"
            )));
        }
    }
    // the float outputs' formats are known before the first frame is rendered
    for (what, path) in [("--depth", &a.depth), ("--normals", &a.normals)] {
        if let Some(p) = path {
            fbs_core::output::FloatFormat::of(p, what).map_err(CliError::input)?;
        }
    }
    let size = a.size.as_deref().map(parse_size).transpose()?;
    let camera = a.camera.as_deref().map(ViewCamera::load).transpose()?;
    let mut scene = crate::animate::load_at(&a.scene, a.frame.unwrap_or(0.0))?;
    let placement = camera.map_or(Placement::IDENTITY, |c| c.place(&mut scene));
    let (width, height) = size.unwrap_or((scene.render.width, scene.render.height));
    let view = View {
        width,
        height,
        camera: scene.camera,
        epsilon: placement.epsilon(a.epsilon.unwrap_or(scene.render.epsilon)),
    };
    fbs_core::RayGen::new(&view.camera, width, height, scene.bounds).map_err(CliError::input)?;
    let flat = FlatScene::lower(&scene).map_err(CliError::input)?;
    fbs_core::limits::check(&flat, &view).map_err(CliError::input)?;
    let choice = Choice {
        backend: a.backend.clone(),
        threads: a.threads,
        method,
        packets: a
            .packets
            .as_deref()
            .map(choose::parse_packets)
            .transpose()?,
    };
    let mut backend = choose::create(&choice)?;
    // Depth and normals only where a file takes them (the GPU backends then read back the
    // image alone).
    backend.set_geometry(a.depth.is_some() || a.normals.is_some());
    let mut frames_ms = Vec::with_capacity(a.repeat);
    let mut gpu_ms = Vec::new();
    let mut pass_ms: Vec<[f64; 2]> = Vec::new();
    // The repeats through the backend's pipeline (a GPU backend submits the next frames
    // before it reads one back), each frame's buffers written over by the next; the last
    // frame is kept. The first frame's time is its own; each later one's is the mean interval
    // from the first frame's hand-over to the last's: pipelined frames' own times overlap, and
    // they can come back in bursts, so single intervals would mislead.
    let mut frame = Frame::default();
    let input = (std::sync::Arc::new(flat), view);
    let mut first_back = None;
    let rendered = backend.render_frames(
        &mut |i| (i < a.repeat).then(|| input.clone()),
        &mut |i, f| {
            if i == 0 {
                first_back = Some(std::time::Instant::now());
                frames_ms.push(f.stats.frame_ms);
            } else if let Some(t0) = first_back {
                let mean = t0.elapsed().as_secs_f64() * 1e3 / i as f64;
                frames_ms.truncate(1);
                frames_ms.extend(std::iter::repeat_n(mean, i));
            }
            if let Some(g) = f.stats.gpu_ms {
                gpu_ms.push(g);
            }
            if let Some(p) = f.stats.gpu_pass_ms {
                pass_ms.push(p);
            }
            if i + 1 == a.repeat {
                std::mem::swap(&mut frame, f);
            }
            true
        },
    );
    let n = rendered.map_err(|e| match e {
        fbs_core::RenderError::View(v) => CliError::input(v),
        fbs_core::RenderError::Limit(l) => CliError::input(format!("limit exceeded: {l}")),
        fbs_core::RenderError::Unavailable { backend, reason } if backend.contains("--method") => {
            CliError::input(format!("{backend}: {reason}"))
        }
        other => CliError::failure(other),
    })?;
    if n != a.repeat {
        return Err(CliError::failure(format!(
            "the backend rendered {n} of {} frames",
            a.repeat
        )));
    }
    placement.to_scene(&mut frame);
    let out = a
        .output
        .clone()
        .unwrap_or_else(|| PathBuf::from(format!("{}.png", scene.name)));
    let io = |e: fbs_core::output::OutputError| CliError::failure(e);
    fbs_core::output::write_png(&out, &frame).map_err(io)?;
    if let Some(p) = &a.depth {
        fbs_core::output::write_depth(p, &frame).map_err(io)?;
    }
    if let Some(p) = &a.normals {
        fbs_core::output::write_normals(p, &frame).map_err(io)?;
    }
    let threads = choice.threads_used();
    let med = median(&frames_ms);
    if let Some(p) = &a.stats {
        let pixels = view.pixels() as f64;
        let stats = crate::stats::RenderStats {
            scene: &scene.name,
            backend: backend.name(),
            method: method.name(),
            device: &backend.device(),
            width,
            height,
            threads,
            epsilon: view.epsilon,
            perturbations: scene.perturbation_count(),
            frame_ms: med,
            frame_ms_all: &frames_ms,
            gpu_ms: (!gpu_ms.is_empty()).then(|| median(&gpu_ms)),
            gpu_ms_all: &gpu_ms,
            gpu_pass_ms: (!pass_ms.is_empty()).then(|| {
                fbs_core::gpu::ENTRY_POINTS
                    .iter()
                    .enumerate()
                    .map(|(k, name)| {
                        let all: Vec<f64> = pass_ms.iter().map(|p| p[k]).collect();
                        (*name, median(&all))
                    })
                    .collect()
            }),
            hit_pixels: frame.stats.hit_pixels,
            cell_tests: frame.stats.cell_tests,
            terms_evaluated: frame.stats.terms_evaluated,
            cell_tests_per_pixel: frame.stats.cell_tests as f64 / pixels,
            terms_per_pixel: frame.stats.terms_evaluated as f64 / pixels,
            image_hash: format!("{:016x}", frame.image_hash()),
        };
        crate::stats::write(p, &stats)?;
    }
    eprintln!(
        "{}: {}x{} on {} ({}), {} frame{}, median {:.2} ms, {} hit pixels, {} cell tests -> {}",
        scene.name,
        width,
        height,
        backend.name(),
        backend.device(),
        a.repeat,
        if a.repeat == 1 { "" } else { "s" },
        med,
        frame.stats.hit_pixels,
        frame.stats.cell_tests,
        out.display()
    );
    Ok(())
}

/// `fbs check`.
pub fn check(arg: &str) -> Result<(), CliError> {
    let scene = load(arg)?;
    let flat = FlatScene::lower(&scene).map_err(CliError::input)?;
    let r = &scene.render;
    let view = View {
        width: r.width,
        height: r.height,
        camera: scene.camera,
        epsilon: r.epsilon,
    };
    fbs_core::limits::check(&flat, &view).map_err(CliError::input)?;
    println!("scene: {}", scene.name);
    println!(
        "size: {}x{}, epsilon {}",
        scene.render.width, scene.render.height, scene.render.epsilon
    );
    match scene.camera.projection {
        fbs_core::Projection::Orthographic => println!("camera: orthographic"),
        fbs_core::Projection::Perspective {
            eye,
            target,
            up,
            fov_y,
        } => {
            println!(
                "camera: perspective, eye {eye:?}, target {target:?}, up {up:?}, fov_y {fov_y}"
            )
        }
    }
    println!("lights: {}", scene.lights.len());
    println!("objects: {}", scene.objects.len());
    for (i, o) in scene.objects.iter().enumerate() {
        println!(
            "  #{i} {}: {} perturbation{}",
            o.name.as_deref().unwrap_or("(unnamed)"),
            o.form.perturbations.len(),
            if o.form.perturbations.len() == 1 {
                ""
            } else {
                "s"
            }
        );
    }
    println!("perturbations: {}", scene.perturbation_count());
    println!(
        "set operations: {} (program of {} ops)",
        flat.program
            .iter()
            .filter(|o| !matches!(o, fbs_core::Op::Push(_)))
            .count(),
        flat.program.len()
    );
    println!("size in bytes: {}", flat.size_bytes());
    Ok(())
}
