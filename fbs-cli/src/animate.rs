//! `fbs animate`: render a scene at a sequence of times to a GIF, a PNG sequence or an MP4
//! (docs/scene-format.md, "Animation").

use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::Arc;
use std::time::Instant;

use clap::Args;
use fbs_core::{AnimatedScene, FlatScene, Frame, Scene, View};

use crate::camera::{Placement, ViewCamera};
use crate::choose::{self, Choice};
use crate::CliError;

/// Most frames of one animation.
pub const MAX_FRAMES: usize = 10_000;
/// Highest `--fps`.
pub const MAX_FPS: f64 = 1000.0;
/// Most pixels of a GIF, over all its frames (2^30). The GIF is encoded into memory before it is
/// written (so that a failure leaves no partial file), at up to a byte a pixel.
pub const MAX_GIF_PIXELS: u64 = 1 << 30;
/// The time range used for a static scene (no tracks), which has no duration of its own.
pub const STATIC_DURATION: f64 = 1.0;

#[derive(Args, Debug)]
pub struct AnimateArgs {
    /// Scene file (.toml) or built-in scene name (see `fbs scenes`).
    pub scene: String,
    /// Output: OUT.gif, a directory for a PNG sequence (OUT/frame-0000.png, ...), or OUT.mp4
    /// (needs ffmpeg on the PATH). Default: <scene name>.gif in the current directory.
    #[arg(short = 'o', long = "output", value_name = "OUT")]
    pub output: Option<PathBuf>,
    /// Number of frames (default: the time range times --fps, at least 1).
    #[arg(long, value_name = "K")]
    pub frames: Option<usize>,
    /// Playback rate in frames per second (the GIF frame delay, the MP4 frame rate).
    #[arg(long, value_name = "R", default_value_t = 24.0)]
    pub fps: f64,
    /// Start time T0 (default 0).
    #[arg(long = "from", value_name = "T0", allow_negative_numbers = true)]
    pub from: Option<f64>,
    /// End time T1 (default: the scene's duration, its longest track; 1 for a static scene).
    /// Frames sample [T0, T1) evenly, so a periodic animation loops seamlessly.
    #[arg(long = "to", value_name = "T1", allow_negative_numbers = true)]
    pub to: Option<f64>,
    /// Backend: cpu, wgpu or vulkan.
    #[arg(long, default_value = "cpu")]
    pub backend: String,
    /// CPU worker threads (1 = the single-threaded baseline; default: all cores).
    #[arg(long, value_name = "N")]
    pub threads: Option<usize>,
    /// Image size, overriding the scene's [render] width and height.
    #[arg(long, value_name = "WxH")]
    pub size: Option<String>,
    /// Depth precision in scene units (overrides the scene's [render] epsilon).
    #[arg(long, value_name = "E", allow_negative_numbers = true)]
    pub epsilon: Option<f64>,
    /// Replace the scene's camera with the [camera] table of FILE (as `fbs view` saves it).
    #[arg(long, value_name = "FILE")]
    pub camera: Option<PathBuf>,
    /// Write timing statistics as JSON (per-frame render times, frames per second).
    #[arg(long, value_name = "FILE.json")]
    pub stats: Option<PathBuf>,
}

/// Load SCENE and evaluate it at time t (`fbs render --frame`).
pub fn load_at(arg: &str, t: f64) -> Result<Scene, CliError> {
    if !t.is_finite() {
        return Err(CliError::input(format!(
            "--frame {t}: must be a finite number"
        )));
    }
    let a = fbs_core::load_animated(arg).map_err(CliError::input)?;
    a.at(t).map_err(CliError::input)
}

/// Where the frames go.
enum Output {
    Gif(PathBuf),
    Pngs(PathBuf),
    Mp4(PathBuf),
}

const OUTPUTS: &str =
    "OUT.gif, a directory for a PNG sequence (OUT/frame-0000.png, ...), or OUT.mp4 (with ffmpeg)";

fn output_kind(p: &Path) -> Result<Output, CliError> {
    let ext = p
        .extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase());
    match ext.as_deref() {
        _ if p.is_dir() => Ok(Output::Pngs(p.to_path_buf())),
        Some("gif") => Ok(Output::Gif(p.to_path_buf())),
        Some("mp4") => Ok(Output::Mp4(p.to_path_buf())),
        Some("png" | "apng") => Err(CliError::input(format!(
            "-o {}: one PNG cannot hold an animation; for a PNG sequence give a directory (e.g. -o frames/); valid outputs: {OUTPUTS}",
            p.display()
        ))),
        None => Ok(Output::Pngs(p.to_path_buf())),
        Some(other) => Err(CliError::input(format!(
            "-o {}: unknown output type `.{other}`; valid outputs: {OUTPUTS}",
            p.display()
        ))),
    }
}

fn ffmpeg_available() -> bool {
    Command::new("ffmpeg")
        .arg("-version")
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success())
}

fn render_error(e: fbs_core::RenderError) -> CliError {
    match e {
        fbs_core::RenderError::View(v) => CliError::input(v),
        fbs_core::RenderError::Limit(l) => CliError::input(format!("limit exceeded: {l}")),
        other => CliError::failure(other),
    }
}

/// The scene at time t, lowered, with the view of that frame.
fn frame_input(
    anim: &AnimatedScene,
    t: f64,
    size: (u32, u32),
    epsilon: Option<f64>,
    camera: Option<&ViewCamera>,
) -> Result<(Scene, FlatScene, View), CliError> {
    let mut scene = anim.at(t).map_err(CliError::input)?;
    let placement = camera.map_or(Placement::IDENTITY, |c| c.place(&mut scene));
    let view = View {
        width: size.0,
        height: size.1,
        camera: scene.camera,
        epsilon: placement.epsilon(epsilon.unwrap_or(scene.render.epsilon)),
    };
    fbs_core::RayGen::new(&view.camera, size.0, size.1, scene.bounds)
        .map_err(|e| CliError::input(format!("at t = {t}: {e}")))?;
    let flat = FlatScene::lower(&scene).map_err(|e| CliError::input(format!("at t = {t}: {e}")))?;
    fbs_core::limits::check(&flat, &view)
        .map_err(|e| CliError::input(format!("at t = {t}: {e}")))?;
    Ok((scene, flat, view))
}

/// A byte buffer that a GIF encoder writes into and that stays readable beside it: `image`'s
/// `GifEncoder` owns its writer and finishes the file (its trailer) only when dropped.
#[derive(Clone, Default)]
struct SharedBuf(std::rc::Rc<std::cell::RefCell<Vec<u8>>>);

impl std::io::Write for SharedBuf {
    fn write(&mut self, b: &[u8]) -> std::io::Result<usize> {
        self.0.borrow_mut().extend_from_slice(b);
        Ok(b.len())
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

/// An animated GIF being encoded: the encoder, its buffer and the frame delay.
struct GifSink {
    encoder: image::codecs::gif::GifEncoder<SharedBuf>,
    bytes: SharedBuf,
    delay: image::Delay,
}

/// The frames' encoder.
enum Sink {
    Gif(Box<GifSink>),
    Pngs(PathBuf),
    Mp4 {
        child: std::process::Child,
        tmp: PathBuf,
    },
}

impl Sink {
    fn open(out: &Output, size: (u32, u32), fps: f64) -> Result<Sink, CliError> {
        match out {
            Output::Gif(p) => {
                if size.0 > u16::MAX as u32 || size.1 > u16::MAX as u32 {
                    return Err(CliError::input(format!(
                        "{}: a GIF is at most 65535 pixels on a side",
                        p.display()
                    )));
                }
                let bytes = SharedBuf::default();
                // speed 10 of 1..=30: the colour quantiser's sampling (1 = best, slowest)
                let mut encoder = image::codecs::gif::GifEncoder::new_with_speed(bytes.clone(), 10);
                encoder
                    .set_repeat(image::codecs::gif::Repeat::Infinite)
                    .map_err(|e| {
                        CliError::failure(format!("cannot encode {}: {e}", p.display()))
                    })?;
                // GIF delays are in hundredths of a second
                let cs = (100.0 / fps).round().clamp(1.0, u16::MAX as f64) as u32;
                Ok(Sink::Gif(Box::new(GifSink {
                    encoder,
                    bytes,
                    delay: image::Delay::from_numer_denom_ms(cs * 10, 1),
                })))
            }
            Output::Pngs(d) => {
                std::fs::create_dir_all(d).map_err(|e| {
                    CliError::failure(format!("cannot create the directory {}: {e}", d.display()))
                })?;
                Ok(Sink::Pngs(d.clone()))
            }
            Output::Mp4(p) => {
                if !ffmpeg_available() {
                    return Err(CliError::failure(format!(
                        "{}: ffmpeg is not installed (not found on the PATH); MP4 output pipes the frames to ffmpeg. \
                         Without it, write a GIF (-o OUT.gif) or a PNG sequence (-o OUT_DIR/)",
                        p.display()
                    )));
                }
                let dir = match p.parent() {
                    Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
                    _ => PathBuf::from("."),
                };
                let name = p
                    .file_name()
                    .map(|n| n.to_string_lossy().into_owned())
                    .unwrap_or_default();
                let tmp = dir.join(format!(".{name}.{}.tmp", std::process::id()));
                let child = Command::new("ffmpeg")
                    .args([
                        "-hide_banner",
                        "-loglevel",
                        "error",
                        "-y",
                        "-f",
                        "image2pipe",
                        "-c:v",
                        "png",
                        "-framerate",
                    ])
                    .arg(format!("{fps}"))
                    .args([
                        "-i",
                        "-",
                        "-c:v",
                        "libx264",
                        "-pix_fmt",
                        "yuv420p",
                        "-vf",
                        "pad=ceil(iw/2)*2:ceil(ih/2)*2",
                        "-f",
                        "mp4",
                    ])
                    .arg(&tmp)
                    .stdin(Stdio::piped())
                    .stdout(Stdio::null())
                    .stderr(Stdio::piped())
                    .spawn()
                    .map_err(|e| CliError::failure(format!("cannot start ffmpeg: {e}")))?;
                Ok(Sink::Mp4 { child, tmp })
            }
        }
    }

    fn push(&mut self, i: usize, frame: &Frame) -> Result<(), CliError> {
        match self {
            Sink::Gif(g) => {
                let rgba: Vec<u8> = frame
                    .rgba
                    .iter()
                    .flat_map(|p| [p[0], p[1], p[2], 255])
                    .collect();
                let buffer = image::RgbaImage::from_raw(frame.width, frame.height, rgba)
                    .ok_or_else(|| CliError::failure("a frame's pixels do not fill its size"))?;
                g.encoder
                    .encode_frame(image::Frame::from_parts(buffer, 0, 0, g.delay))
                    .map_err(|e| CliError::failure(format!("cannot encode the GIF: {e}")))
            }
            Sink::Pngs(d) => {
                let p = d.join(format!("frame-{i:04}.png"));
                fbs_core::output::write_png(&p, frame).map_err(CliError::failure)
            }
            Sink::Mp4 { child, .. } => {
                let png = fbs_core::output::encode_png(frame.width, frame.height, &frame.rgba)
                    .map_err(|e| CliError::failure(format!("cannot encode a frame: {e}")))?;
                let stdin = child.stdin.as_mut().expect("piped");
                stdin
                    .write_all(&png)
                    .map_err(|e| CliError::failure(format!("ffmpeg stopped reading frames: {e}")))
            }
        }
    }

    fn finish(self, out: &Output) -> Result<(), CliError> {
        match (self, out) {
            (Sink::Gif(g), Output::Gif(p)) => {
                let GifSink { encoder, bytes, .. } = *g;
                // dropping the encoder writes the GIF trailer into the buffer
                drop(encoder);
                let bytes = bytes.0.take();
                fbs_core::output::write_atomic(p, &bytes).map_err(CliError::failure)
            }
            (Sink::Pngs(_), _) => Ok(()),
            (Sink::Mp4 { mut child, tmp }, Output::Mp4(p)) => {
                drop(child.stdin.take());
                let o = child
                    .wait_with_output()
                    .map_err(|e| CliError::failure(format!("ffmpeg: {e}")))?;
                if !o.status.success() {
                    let _ = std::fs::remove_file(&tmp);
                    let msg = String::from_utf8_lossy(&o.stderr);
                    return Err(CliError::failure(format!(
                        "ffmpeg failed ({}): {}",
                        o.status,
                        msg.trim()
                    )));
                }
                std::fs::rename(&tmp, p).map_err(|e| {
                    let _ = std::fs::remove_file(&tmp);
                    CliError::failure(format!("cannot write {}: {e}", p.display()))
                })
            }
            _ => unreachable!("the sink matches its output"),
        }
    }

    /// Give up: remove what a failed run would leave half-written.
    fn abandon(self) {
        if let Sink::Mp4 { mut child, tmp } = self {
            drop(child.stdin.take());
            let _ = child.kill();
            let _ = child.wait();
            let _ = std::fs::remove_file(&tmp);
        }
    }
}

fn progress(frames: usize) -> indicatif::ProgressBar {
    let pb = indicatif::ProgressBar::with_draw_target(
        Some(frames as u64),
        indicatif::ProgressDrawTarget::stderr(),
    );
    if let Ok(style) = indicatif::ProgressStyle::with_template(
        "{bar:32} {pos}/{len} frames  {per_sec:.2}  elapsed {elapsed}  eta {eta}",
    ) {
        pb.set_style(style);
    }
    pb
}

fn median(v: &[f64]) -> f64 {
    let mut s = v.to_vec();
    s.sort_by(|a, b| a.total_cmp(b));
    match s.len() {
        0 => f64::NAN,
        n if n % 2 == 1 => s[n / 2],
        n => 0.5 * (s[n / 2 - 1] + s[n / 2]),
    }
}

/// `fbs animate`.
pub fn animate(a: AnimateArgs) -> Result<(), CliError> {
    crate::render::check_threads(a.threads)?;
    if let Some(e) = a.epsilon {
        if !(e > 0.0 && e.is_finite()) {
            return Err(CliError::input(format!(
                "--epsilon {e}: must be a positive finite number"
            )));
        }
    }
    if !(a.fps > 0.0 && a.fps <= MAX_FPS) {
        return Err(CliError::input(format!(
            "--fps {}: must be > 0 and at most {MAX_FPS}",
            a.fps
        )));
    }
    if a.frames.is_some_and(|k| k == 0 || k > MAX_FRAMES) {
        return Err(CliError::input(format!(
            "--frames must be from 1 to {MAX_FRAMES}"
        )));
    }
    for (flag, v) in [("--from", a.from), ("--to", a.to)] {
        if v.is_some_and(|v| !v.is_finite()) {
            return Err(CliError::input(format!("{flag}: must be a finite number")));
        }
    }
    let size = a
        .size
        .as_deref()
        .map(crate::render::parse_size)
        .transpose()?;
    let camera = a.camera.as_deref().map(ViewCamera::load).transpose()?;
    let anim = fbs_core::load_animated(&a.scene).map_err(CliError::input)?;
    let t0 = a.from.unwrap_or(0.0);
    let t1 = a.to.unwrap_or_else(|| {
        let d = if anim.duration() > 0.0 {
            anim.duration()
        } else {
            STATIC_DURATION
        };
        if a.from.is_some() && t0 >= d {
            t0 + d
        } else {
            d
        }
    });
    if t1 <= t0 {
        return Err(CliError::input(format!(
            "--to {t1} must be after --from {t0}"
        )));
    }
    let frames = match a.frames {
        Some(k) => k,
        None => {
            let k = ((t1 - t0) * a.fps).round().max(1.0);
            if k > MAX_FRAMES as f64 {
                return Err(CliError::input(format!(
                    "{} frames ({}s at {} frames per second) is too many (at most {MAX_FRAMES}); give --frames, --fps or --to",
                    k, t1 - t0, a.fps
                )));
            }
            k as usize
        }
    };
    let times: Vec<f64> = (0..frames)
        .map(|i| t0 + (t1 - t0) * i as f64 / frames as f64)
        .collect();
    let first = anim.first();
    let size = size.unwrap_or((first.render.width, first.render.height));
    let out_path = a
        .output
        .clone()
        .unwrap_or_else(|| PathBuf::from(format!("{}.gif", anim.name())));
    let out = output_kind(&out_path)?;
    let gif_pixels = size.0 as u64 * size.1 as u64 * frames as u64;
    if matches!(out, Output::Gif(_)) && gif_pixels > MAX_GIF_PIXELS {
        return Err(CliError::input(format!(
            "{}: {frames} frames of {}x{} are {gif_pixels} pixels; a GIF holds at most {MAX_GIF_PIXELS} pixels over all frames \
             (fewer --frames, a smaller --size, or a PNG sequence: -o OUT_DIR/)",
            out_path.display(),
            size.0,
            size.1
        )));
    }
    // Every frame's scene is checked before the first is rendered, so that bad input is
    // reported at once (exit 2) and never after minutes of rendering.
    if anim.is_static() {
        frame_input(&anim, t0, size, a.epsilon, camera.as_ref())?;
    } else {
        for &t in &times {
            frame_input(&anim, t, size, a.epsilon, camera.as_ref())?;
        }
    }
    let choice = Choice {
        backend: a.backend.clone(),
        threads: a.threads,
        method: fbs_cpu::Method::Taylor,
        packets: None,
    };
    let mut backend = choose::create(&choice)?;
    // Only the images are written: no depth and normals read back.
    backend.set_geometry(false);
    let mut sink = Sink::open(&out, size, a.fps)?;
    let pb = progress(frames);
    let start = Instant::now();
    let mut render_ms = Vec::with_capacity(frames);
    let mut scene_ms = Vec::with_capacity(frames);
    let mut hits = 0u64;
    let mut cells = 0u64;
    // Time spent encoding the frames (outside the backend, as evaluating the scenes is).
    let mut sink_s = 0.0;
    let mut run = || -> Result<(), CliError> {
        let mut cached: Option<(Arc<FlatScene>, View)> = None;
        let (mut input_error, mut output_error) = (None, None);
        // The frames in order through the backend's pipeline (a GPU backend submits the next
        // frames before it reads one back); the scene of a frame is evaluated when the
        // backend asks for it.
        let mut next = |i: usize| -> Option<(Arc<FlatScene>, View)> {
            let &t = times.get(i)?;
            let s0 = Instant::now();
            if cached.is_none() || !anim.is_static() {
                match frame_input(&anim, t, size, a.epsilon, camera.as_ref()) {
                    Ok((_, flat, view)) => cached = Some((Arc::new(flat), view)),
                    Err(e) => {
                        input_error = Some(e);
                        return None;
                    }
                }
            }
            scene_ms.push(s0.elapsed().as_secs_f64() * 1e3);
            cached.clone()
        };
        let mut done = |i: usize, f: &mut Frame| -> bool {
            let s0 = Instant::now();
            render_ms.push(f.stats.frame_ms);
            hits += f.stats.hit_pixels;
            cells += f.stats.cell_tests;
            let pushed = sink.push(i, f);
            pb.inc(1);
            sink_s += s0.elapsed().as_secs_f64();
            match pushed {
                Ok(()) => true,
                Err(e) => {
                    output_error = Some(e);
                    false
                }
            }
        };
        let rendered = backend.render_frames(&mut next, &mut done);
        if let Some(e) = input_error.or(output_error) {
            return Err(e);
        }
        let n = rendered.map_err(render_error)?;
        if n != frames {
            return Err(CliError::failure(format!(
                "the backend rendered {n} of {frames} frames"
            )));
        }
        Ok(())
    };
    let result = run();
    let run_s = start.elapsed().as_secs_f64();
    pb.finish_and_clear();
    if let Err(e) = result {
        sink.abandon();
        return Err(e);
    }
    sink.finish(&out)?;
    let wall_s = start.elapsed().as_secs_f64();
    // The backend's time: the whole run less evaluating scenes and encoding frames (where
    // frames are pipelined their own times overlap and do not add up).
    let scene_s = scene_ms.iter().sum::<f64>() / 1e3;
    let total_render_s = (run_s - scene_s - sink_s).max(0.0);
    let fps_render = frames as f64 / total_render_s.max(1e-9);
    let fps_wall = frames as f64 / wall_s.max(1e-9);
    let threads = choice.threads_used();
    if let Some(p) = &a.stats {
        let stats = crate::stats::AnimateStats {
            scene: anim.name(),
            backend: backend.name(),
            device: &backend.device(),
            width: size.0,
            height: size.1,
            threads,
            frames,
            from: t0,
            to: t1,
            fps_playback: a.fps,
            frame_ms: median(&render_ms),
            frame_ms_all: &render_ms,
            scene_ms_all: &scene_ms,
            fps_render,
            fps_wall,
            wall_s,
            hit_pixels: hits,
            cell_tests: cells,
        };
        crate::stats::write(p, &stats)?;
    }
    eprintln!(
        "{}: {} frame{} of {}x{}, t = {}..{}, on {} ({}): {:.2} frames/s rendering (median {:.1} ms), {:.2} frames/s in all -> {}",
        anim.name(),
        frames,
        if frames == 1 { "" } else { "s" },
        size.0,
        size.1,
        t0,
        t1,
        backend.name(),
        backend.device(),
        fps_render,
        median(&render_ms),
        fps_wall,
        out_path.display()
    );
    Ok(())
}
