//! `fbs view`: an interactive window on a scene, on any backend, with live reload.
//!
//! - [`app`]: the event loop (input, scheduling, the newest frame on screen);
//! - [`worker`]: the render thread that owns the backend;
//! - [`detail`]: the reduced resolution while the camera moves;
//! - [`orbit`]: orbit, pan, zoom and reset of both cameras;
//! - [`present`]: the window's wgpu surface and frame texture;
//! - [`overlay`]: what egui draws over the frame;
//! - [`reload`]: watching the scene file;
//! - [`script`] and [`runner`]: `--script`, the headless test and measuring mode.
//!
//! The window shows what `fbs render --camera` renders with the same camera: the frame's
//! pixels are drawn one texel per pixel, unchanged. The wgpu backend renders on the window's
//! own device and its frames are drawn from there; the other backends' pixels are uploaded.

mod app;
mod detail;
mod orbit;
mod overlay;
mod present;
mod reload;
mod runner;
mod script;
mod worker;

use std::path::PathBuf;

use clap::Args;

use crate::camera::ViewCamera;
use crate::choose::Choice;
use crate::render::parse_size;
use crate::CliError;

#[derive(Args, Debug)]
pub struct ViewArgs {
    /// Scene file (.toml, watched and reloaded on every save) or built-in scene name.
    pub scene: String,
    /// Backend to start with: cpu, wgpu or vulkan (key `b` switches while running).
    #[arg(long, default_value = "cpu")]
    pub backend: String,
    /// Window size in pixels (default: the scene's [render] width and height).
    #[arg(long, value_name = "WxH")]
    pub size: Option<String>,
    /// CPU worker threads (default: all cores).
    #[arg(long, value_name = "N")]
    pub threads: Option<usize>,
    /// Replay the commands of FILE, one per line (docs/viewer.md).
    #[arg(long, value_name = "FILE")]
    pub script: Option<PathBuf>,
    /// Start with the [camera] table of FILE (as key `c` prints it) instead of the scene's.
    #[arg(long, value_name = "FILE")]
    pub camera: Option<PathBuf>,
}

/// `fbs view`.
pub fn view(a: ViewArgs) -> Result<(), CliError> {
    crate::render::check_threads(a.threads)?;
    Choice {
        backend: a.backend.clone(),
        threads: a.threads,
        method: fbs_cpu::Method::Taylor,
        packets: None,
    }
    .check()?;
    let size = a.size.as_deref().map(parse_size).transpose()?;
    let script = match &a.script {
        Some(p) => script::load(p)?,
        None => Vec::new(),
    };
    let camera = a.camera.as_deref().map(ViewCamera::load).transpose()?;
    let path = PathBuf::from(&a.scene);
    let is_file = path.is_file() || a.scene.ends_with(".toml");
    let scene = match is_file {
        true => match reload::load(&path) {
            reload::Reload::Loaded(s) => s,
            reload::Reload::Refused(e) => return Err(CliError::input(e)),
        },
        false => fbs_core::load_animated(&a.scene).map_err(CliError::input)?,
    };
    let first = scene.first();
    let size = size.unwrap_or((first.render.width, first.render.height));
    let camera = camera.unwrap_or_else(|| ViewCamera::from_scene(&first.camera));
    let choice = Choice {
        backend: a.backend.clone(),
        threads: a.threads,
        method: fbs_cpu::Method::Taylor,
        packets: None,
    };
    let no_display = ["DISPLAY", "WAYLAND_DISPLAY", "WAYLAND_SOCKET"]
        .iter()
        .all(|v| std::env::var_os(v).is_none_or(|s| s.is_empty()));
    if no_display {
        return Err(CliError::failure(
            "cannot open a window: no display (neither DISPLAY nor WAYLAND_DISPLAY is set); \
             headless, run it under a virtual X server: xvfb-run -a fbs view ...",
        ));
    }
    let event_loop = winit::event_loop::EventLoop::<app::UserEvent>::with_user_event()
        .build()
        .map_err(|e| CliError::failure(format!("cannot open a window: {e}")))?;
    let proxy = event_loop.create_proxy();
    let wake_proxy = proxy.clone();
    let worker = worker::Worker::start(
        choice.clone(),
        Box::new(move || {
            let _ = wake_proxy.send_event(app::UserEvent::Worker);
        }),
    )
    .map_err(CliError::failure)?;
    let mut app = app::App::new(
        app::Start {
            path: is_file.then_some(path),
            scene,
            camera,
            size,
            choice,
            script,
            worker,
        },
        proxy,
    );
    event_loop
        .run_app(&mut app)
        .map_err(|e| CliError::failure(format!("the window's event loop failed: {e}")))?;
    std::mem::replace(&mut app.exit, Ok(()))
}
