//! The viewer's event loop: input to camera, time and backend; frames from the worker to the
//! window; reloads; the script.
//!
//! Scheduling: every change (camera, time, scene, backend, window size) posts a job for what is
//! now current. While the camera has moved within the last [`REFINE_AFTER`], or the animation
//! plays, the job is at the reduced resolution of [`Detail`]; once it rests, the full
//! resolution follows. The event loop never waits for the worker: it shows the newest frame
//! that came back.

use std::borrow::Cow;
use std::collections::VecDeque;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::{Duration, Instant};

use fbs_core::Frame;
use winit::application::ApplicationHandler;
use winit::event::{ElementState, MouseButton, MouseScrollDelta, WindowEvent};
use winit::event_loop::{ActiveEventLoop, ControlFlow};
use winit::keyboard::{Key as WKey, NamedKey};
use winit::window::{Window, WindowId};

use super::detail::Detail;
use super::orbit::{Orbit, Proj};
use super::overlay;
use super::present::Presenter;
use super::reload::Reload;
use super::runner::{Control, Runner};
use super::script::Key;
use super::worker::{self, Finished, Loaded, Rendered, Report, Worker};
use crate::camera::ViewCamera;
use crate::choose::{self, Choice};
use crate::CliError;

/// How long the camera must rest (after its last move and the newest frame) before the
/// full-resolution frame is rendered. It trades
/// responsiveness when a drag pauses (a full frame in flight delays the next moving frame)
/// against the delay before the sharp image.
pub const REFINE_AFTER: Duration = Duration::from_millis(60);
/// Time step of the left and right keys, seconds.
pub const TIME_STEP: f64 = 1.0 / 24.0;

/// What other threads tell the event loop.
pub enum UserEvent {
    /// The worker has reports waiting.
    Worker,
    /// The scene file was saved and read again.
    Reload(Reload),
}

/// What the viewer starts with.
pub struct Start {
    /// The scene file to watch (None for a built-in scene).
    pub path: Option<PathBuf>,
    /// The scene.
    pub scene: fbs_core::AnimatedScene,
    /// The first camera (the scene's or `--camera`'s).
    pub camera: ViewCamera,
    /// Initial window size.
    pub size: (u32, u32),
    /// The backend options (`--threads` applies to cpu).
    pub choice: Choice,
    /// The script (empty: none).
    pub script: Vec<super::script::Line>,
    /// The worker (its first backend is made once the window is open).
    pub worker: Worker,
}

struct Shown {
    key: worker::Key,
    size: (u32, u32),
    /// The frame; its pixels are in `texture` where that is there.
    frame: Frame,
    /// The frame's image on the window's device.
    texture: Option<wgpu::Texture>,
}

#[derive(Default)]
struct Mouse {
    orbit: bool,
    pan: bool,
    at: Option<(f64, f64)>,
}

/// The viewer.
pub struct App {
    path: Option<PathBuf>,
    loaded: Arc<Loaded>,
    scene_camera: ViewCamera,
    orbit: Orbit,
    time: f64,
    playing: Option<(Instant, f64)>,
    size: (u32, u32),
    choice: Choice,
    backend: (String, String),
    /// Whether the first backend was made (its report came).
    started_backend: bool,
    backend_serial: u64,
    backend_index: usize,
    /// A backend switch asked for and not yet reported.
    switching: bool,
    /// Counts backend switches asked for (their serials).
    switches: u64,
    worker: Worker,
    watch: Option<super::reload::Watch>,
    window: Option<Arc<Window>>,
    presenter: Option<Presenter>,
    egui_ctx: egui::Context,
    egui_state: Option<egui_winit::State>,
    detail: Detail,
    /// Why the last save of the scene file was refused (cleared by a good save).
    refused: Option<String>,
    /// Why the last frame or backend switch failed (cleared by a good frame).
    failure: Option<String>,
    shown: Option<Shown>,
    new_frame: bool,
    posted: Option<(worker::Key, (u32, u32))>,
    failed: Option<(worker::Key, (u32, u32))>,
    last_motion: Option<Instant>,
    /// When the first frame of the camera as it is since its last motion was presented.
    motion_shown: Option<Instant>,
    refine_pending: bool,
    changed_at: Instant,
    presents: VecDeque<Instant>,
    frames_presented: u64,
    /// Presents counted by the script's `wait`: new frames, and redraws at rest.
    script_presents: u64,
    refine_ms: Option<f64>,
    overlay: bool,
    runner: Runner,
    reloads: u64,
    mouse: Mouse,
    started: Instant,
    quit: bool,
    /// How the run ends.
    pub exit: Result<(), CliError>,
    proxy: winit::event_loop::EventLoopProxy<UserEvent>,
}

impl App {
    /// A viewer for `start`; the window opens when the event loop resumes.
    pub fn new(start: Start, proxy: winit::event_loop::EventLoopProxy<UserEvent>) -> Self {
        let worker = start.worker;
        let name = start.choice.backend.clone();
        let backend_index = choose::names().iter().position(|n| *n == name).unwrap_or(0);
        let playing = (!start.scene.is_static()).then(|| (Instant::now(), 0.0));
        App {
            path: start.path,
            scene_camera: ViewCamera::from_scene(&start.scene.first().camera),
            loaded: Arc::new(Loaded {
                generation: 0,
                scene: start.scene,
            }),
            orbit: Orbit::new(start.camera),
            time: 0.0,
            playing,
            size: start.size,
            choice: start.choice,
            backend: (name, String::new()),
            started_backend: false,
            backend_serial: 0,
            backend_index,
            // The first backend is on its way.
            switching: true,
            switches: 0,
            worker,
            watch: None,
            window: None,
            presenter: None,
            egui_ctx: egui::Context::default(),
            egui_state: None,
            detail: Detail::default(),
            refused: None,
            failure: None,
            shown: None,
            new_frame: false,
            posted: None,
            failed: None,
            last_motion: None,
            motion_shown: None,
            refine_pending: false,
            changed_at: Instant::now(),
            presents: VecDeque::new(),
            frames_presented: 0,
            script_presents: 0,
            refine_ms: None,
            overlay: true,
            runner: Runner::new(start.script),
            reloads: 0,
            mouse: Mouse::default(),
            started: Instant::now(),
            quit: false,
            exit: Ok(()),
            proxy,
        }
    }

    fn key_now(&self) -> worker::Key {
        worker::Key {
            generation: self.loaded.generation,
            time: self.time,
            camera: self.orbit.camera(),
            size: self.size,
            backend: self.backend_serial,
        }
    }

    fn moving(&self) -> bool {
        self.playing.is_some() || self.refine_pending
    }

    fn error(&self) -> Option<&str> {
        self.refused.as_deref().or(self.failure.as_deref())
    }

    /// Something that changes the frame happened now.
    fn changed(&mut self) {
        self.changed_at = Instant::now();
        self.schedule();
    }

    fn animation_time(&self) -> f64 {
        let Some((origin, t0)) = self.playing else {
            return self.time;
        };
        let d = self.loaded.scene.duration();
        let t = t0 + origin.elapsed().as_secs_f64();
        if d > 0.0 {
            t.rem_euclid(d)
        } else {
            t
        }
    }

    /// Post the job for what is current, unless it is on screen or on its way.
    fn schedule(&mut self) {
        if self.playing.is_some() {
            self.time = self.animation_time();
        }
        let key = self.key_now();
        // A screenshot of a playing animation takes the full-resolution frame of the time
        // it is rendered at.
        let shot = self.runner.waits_for_screenshot() && !self.refine_pending;
        let size = if self.moving() && !shot {
            self.detail.moving_size(self.size)
        } else {
            self.size
        };
        if let Some(s) = &self.shown {
            if s.key == key && (s.size == size || s.size == key.size) {
                return;
            }
        }
        if self.posted == Some((key, size)) || self.failed == Some((key, size)) {
            return;
        }
        self.posted = Some((key, size));
        self.worker.post(worker::Job {
            key,
            scene: self.loaded.clone(),
            size,
            epsilon: None,
            since: self.changed_at,
        });
    }

    fn moved(&mut self) {
        self.last_motion = Some(Instant::now());
        self.motion_shown = None;
        self.refine_pending = true;
        self.changed();
    }

    fn pause_at(&mut self, t: f64) {
        self.playing = None;
        self.time = t;
        self.changed();
    }

    fn press(&mut self, key: Key) {
        match key {
            Key::Space => {
                if self.playing.is_some() {
                    let t = self.animation_time();
                    self.pause_at(t);
                } else if !self.loaded.scene.is_static() {
                    self.playing = Some((Instant::now(), self.time));
                    self.changed();
                }
            }
            Key::Reset => {
                self.orbit.reset();
                self.moved();
            }
            Key::PrintCamera => print!("{}", self.orbit.camera().to_toml()),
            Key::Projection => {
                self.orbit.toggle_projection();
                self.moved();
            }
            Key::Backend => {
                let names = choose::names();
                self.backend_index = (self.backend_index + 1) % names.len();
                let name = names[self.backend_index];
                let takes_threads = fbs_cli::backends::get(name).is_some_and(|b| b.takes.threads);
                let choice = Choice {
                    backend: name.to_string(),
                    threads: self.choice.threads.filter(|_| takes_threads),
                    ..self.choice.clone()
                };
                self.switching = true;
                self.switches += 1;
                self.worker.switch(self.switches, choice);
            }
            Key::Overlay => {
                self.overlay = !self.overlay;
                self.redraw();
            }
            Key::Left | Key::Right => {
                let t = self.animation_time();
                let step = if key == Key::Left {
                    -TIME_STEP
                } else {
                    TIME_STEP
                };
                let d = self.loaded.scene.duration();
                let t = if d > 0.0 {
                    (t + step).clamp(0.0, d)
                } else {
                    t + step
                };
                self.pause_at(t);
            }
            Key::Quit => self.quit = true,
        }
    }

    fn redraw(&self) {
        if let Some(w) = &self.window {
            w.request_redraw();
        }
    }

    /// Take the worker's reports: keep the newest frame, follow backend switches.
    fn take_reports(&mut self) {
        let mut newest: Option<Finished> = None;
        for r in self.worker.reports() {
            match r {
                Report::Backend { serial, outcome } => {
                    self.switching = false;
                    self.switched(serial, outcome);
                }
                Report::Frame(f) => {
                    if let Some(old) = newest.replace(f) {
                        if self.posted == Some((old.key, old.size)) {
                            self.posted = None;
                        }
                        if let Ok(r) = old.result {
                            self.worker.recycle(r);
                        }
                    }
                }
            }
        }
        if let Some(f) = newest {
            self.finished(f);
        }
    }

    fn switched(&mut self, serial: u64, outcome: worker::Switched) {
        if !self.started_backend {
            if let Err(e) = &outcome {
                // No backend to go back to.
                self.exit = Err(CliError::failure(e.clone()));
                self.quit = true;
                return;
            }
            self.started_backend = true;
        }
        match outcome {
            Ok((name, device)) => {
                self.backend = (name, device);
                self.backend_serial = serial;
                self.detail.forget();
                self.failure = None;
                self.changed();
            }
            Err(e) => {
                // The old backend stays; go back to its place in the cycle.
                self.backend_index = choose::names()
                    .iter()
                    .position(|n| *n == self.backend.0)
                    .unwrap_or(0);
                self.failure = Some(format!("cannot switch backend: {e}"));
                self.redraw();
            }
        }
    }

    fn finished(&mut self, f: Finished) {
        if self.posted == Some((f.key, f.size)) {
            self.posted = None;
        }
        let full = f.is_full();
        match f.result {
            Err(e) => {
                self.failed = Some((f.key, f.size));
                self.failure = Some(e);
                self.redraw();
            }
            Ok(Rendered { frame, texture }) => {
                self.detail
                    .learn(f.size.0 as u64 * f.size.1 as u64, frame.stats.frame_ms);
                if full && f.key == self.key_now() {
                    self.refine_ms = Some(f.since.elapsed().as_secs_f64() * 1e3);
                }
                if let Some(p) = &mut self.presenter {
                    match &texture {
                        Some(t) => p.show_texture(t.clone()),
                        None => p.upload(&frame),
                    }
                }
                if let Some(old) = self.shown.replace(Shown {
                    key: f.key,
                    size: f.size,
                    frame,
                    texture,
                }) {
                    self.worker.recycle(Rendered {
                        frame: old.frame,
                        texture: old.texture,
                    });
                }
                self.failure = None;
                self.new_frame = true;
                self.redraw();
            }
        }
    }

    fn reloaded(&mut self, r: Reload) {
        self.reloads += 1;
        match r {
            Reload::Refused(e) => {
                self.refused = Some(e);
                self.redraw();
            }
            Reload::Loaded(scene) => {
                let cam = ViewCamera::from_scene(&scene.first().camera);
                if cam != self.scene_camera {
                    self.scene_camera = cam;
                    self.orbit = Orbit::new(cam);
                }
                if scene.is_static() {
                    self.playing = None;
                } else if self.loaded.scene.is_static() {
                    self.playing = Some((Instant::now(), 0.0));
                }
                self.loaded = Arc::new(Loaded {
                    generation: self.loaded.generation + 1,
                    scene,
                });
                self.refused = None;
                self.failed = None;
                self.detail.forget();
                self.changed();
                self.redraw();
            }
        }
    }

    /// New frames presented in the second up to the newest one (at rest: the rate the last
    /// motion reached).
    fn fps(&self) -> f64 {
        let Some(&last) = self.presents.back() else {
            return 0.0;
        };
        self.presents
            .iter()
            .filter(|t| last.duration_since(**t) < Duration::from_secs(1))
            .count() as f64
    }

    /// Whether nothing new is on its way: the frame on screen is the current full frame.
    fn at_rest(&self) -> bool {
        !self.switching
            && self.posted.is_none()
            && !self.moving()
            && self
                .shown
                .as_ref()
                .is_some_and(|s| s.key == self.key_now() && s.size == s.key.size)
    }

    fn draw(&mut self) {
        let fps = self.fps();
        let at_rest = self.at_rest();
        let present = self.present().unwrap_or("none");
        let error = self.error().map(str::to_string);
        let (Some(window), Some(presenter), Some(state)) =
            (&self.window, &mut self.presenter, &mut self.egui_state)
        else {
            return;
        };
        let input = state.take_egui_input(window);
        let scene_name = self.loaded.scene.name().to_string();
        let proj = match self.orbit.proj {
            Proj::Orthographic => "orthographic",
            Proj::Perspective => "perspective",
        };
        let (res, full, ms, cells) = self.shown.as_ref().map_or(((0, 0), false, 0.0, 0), |s| {
            (
                s.size,
                s.size == s.key.size,
                s.frame.stats.frame_ms,
                s.frame.stats.cell_tests,
            )
        });
        let info = overlay::Info {
            present,
            visible: self.overlay,
            scene: &scene_name,
            time: self.time,
            duration: self.loaded.scene.duration(),
            playing: self.playing.is_some(),
            backend: &self.backend.0,
            device: &self.backend.1,
            frame_ms: ms,
            fps,
            resolution: res,
            full,
            cell_tests: cells,
            projection: proj,
            error: error.as_deref(),
        };
        let texture = presenter.frame_texture().map(|(id, _)| id);
        let mut actions = overlay::Actions::default();
        let output = self.egui_ctx.run_pass(input, |ctx| {
            actions = overlay::ui(ctx, texture, &info);
        });
        let repaint = output
            .viewport_output
            .get(&egui::ViewportId::ROOT)
            .map(|v| v.repaint_delay);
        state.handle_platform_output(window, output.platform_output.clone());
        let ppp = output.pixels_per_point;
        match presenter.draw(&self.egui_ctx, output, ppp) {
            Ok(true) => {
                if self.new_frame || at_rest {
                    self.script_presents += 1;
                }
                if self.new_frame {
                    self.new_frame = false;
                    self.frames_presented += 1;
                    let now = Instant::now();
                    let camera = self.orbit.camera();
                    if self.motion_shown.is_none()
                        && self.shown.as_ref().is_some_and(|s| s.key.camera == camera)
                    {
                        self.motion_shown = Some(now);
                    }
                    self.presents.push_back(now);
                    while self.presents.len() > 240 {
                        self.presents.pop_front();
                    }
                }
            }
            Ok(false) => window.request_redraw(),
            Err(e) => {
                self.exit = Err(CliError::failure(e));
                self.quit = true;
            }
        }
        if repaint == Some(Duration::ZERO) {
            window.request_redraw();
        }
        if let Some(t) = actions.scrub {
            self.pause_at(t);
        }
    }

    fn step_script(&mut self) {
        let mut runner = std::mem::replace(&mut self.runner, Runner::new(Vec::new()));
        if let Err(e) = runner.step(self) {
            self.exit = Err(CliError::failure(e));
            self.quit = true;
        }
        self.runner = runner;
    }

    fn mouse_event(&mut self, event: &WindowEvent) {
        match *event {
            WindowEvent::MouseInput { state, button, .. } => {
                let down = state == ElementState::Pressed;
                match button {
                    MouseButton::Left => self.mouse.orbit = down,
                    MouseButton::Right | MouseButton::Middle => self.mouse.pan = down,
                    _ => {}
                }
            }
            WindowEvent::CursorMoved { position, .. } => {
                let p = (position.x, position.y);
                if let Some(q) = self.mouse.at {
                    let (dx, dy) = (p.0 - q.0, p.1 - q.1);
                    if self.mouse.orbit {
                        self.drag(dx, dy);
                    } else if self.mouse.pan {
                        self.pan(dx, dy);
                    }
                }
                self.mouse.at = Some(p);
            }
            WindowEvent::CursorLeft { .. } => self.mouse.at = None,
            WindowEvent::MouseWheel { delta, .. } => {
                let steps = match delta {
                    MouseScrollDelta::LineDelta(_, y) => y as f64,
                    MouseScrollDelta::PixelDelta(p) => p.y / 40.0,
                };
                self.wheel(steps);
            }
            _ => {}
        }
    }

    fn key_event(&mut self, event: &winit::event::KeyEvent) {
        if event.state != ElementState::Pressed {
            return;
        }
        let key = match &event.logical_key {
            WKey::Named(NamedKey::Space) => Some(Key::Space),
            WKey::Named(NamedKey::ArrowLeft) => Some(Key::Left),
            WKey::Named(NamedKey::ArrowRight) => Some(Key::Right),
            WKey::Named(NamedKey::Escape) => Some(Key::Quit),
            WKey::Character(c) => Key::from_name(c.as_str()).filter(|k| *k != Key::Space),
            _ => None,
        };
        if let Some(k) = key {
            self.press(k);
        }
    }

    /// How the frame shown reached the window: "device" (a texture the backend rendered on
    /// the window's device), "copied" (CPU pixels copied into the surface) or "uploaded" (CPU
    /// pixels uploaded into a texture that is drawn).
    fn present(&self) -> Option<&'static str> {
        let s = self.shown.as_ref()?;
        Some(if s.texture.is_some() {
            "device"
        } else if self.presenter.as_ref().is_some_and(|p| p.copies()) {
            "copied"
        } else {
            "uploaded"
        })
    }

    fn status(&self) -> serde_json::Value {
        let shown = self.shown.as_ref();
        serde_json::json!({
            "scene": self.loaded.scene.name(),
            "backend": self.backend.0,
            "device": self.backend.1,
            "frame_ms": shown.map(|s| s.frame.stats.frame_ms),
            "fps": self.fps(),
            "time": self.time,
            "duration": self.loaded.scene.duration(),
            "playing": self.playing.is_some(),
            "error": self.error(),
            "resolution": shown.map(|s| [s.size.0, s.size.1]),
            "full_resolution": shown.is_some_and(|s| s.size == s.key.size),
            "window": [self.size.0, self.size.1],
            "cell_tests": shown.map(|s| s.frame.stats.cell_tests),
            "frames_presented": self.frames_presented,
            "elapsed_s": self.started.elapsed().as_secs_f64(),
            "refine_ms": self.refine_ms,
            "projection": match self.orbit.proj {
                Proj::Orthographic => "orthographic",
                Proj::Perspective => "perspective",
            },
            "presenter": self.presenter.as_ref().map(|p| p.adapter().to_string()),
            "present": self.present(),
            "reloads": self.reloads,
            "scene_generation": self.loaded.generation,
        })
    }

    fn open(&mut self, event_loop: &ActiveEventLoop) -> Result<(), String> {
        let attrs = Window::default_attributes()
            .with_title(format!("fbs view — {}", self.loaded.scene.name()))
            .with_inner_size(winit::dpi::PhysicalSize::new(self.size.0, self.size.1));
        let window = Arc::new(
            event_loop
                .create_window(attrs)
                .map_err(|e| format!("cannot open a window: {e}"))?,
        );
        let inner = window.inner_size();
        if inner.width > 0 && inner.height > 0 {
            self.size = (inner.width, inner.height);
        }
        let presenter = Presenter::new(window.clone(), event_loop.owned_display_handle())?;
        self.egui_state = Some(egui_winit::State::new(
            self.egui_ctx.clone(),
            egui::ViewportId::ROOT,
            &window,
            Some(window.scale_factor() as f32),
            None,
            Some(4096),
        ));
        if let Some(path) = &self.path {
            let proxy = self.proxy.clone();
            self.watch = Some(super::reload::watch(path, move |r| {
                let _ = proxy.send_event(UserEvent::Reload(r));
            })?);
        }
        self.worker.attach(Some(presenter.shared()));
        self.presenter = Some(presenter);
        self.window = Some(window);
        self.schedule();
        self.step_script();
        Ok(())
    }

    fn after_event(&mut self, event_loop: &ActiveEventLoop) {
        if self.quit {
            event_loop.exit();
            return;
        }
        let mut wake: Option<Instant> = self.runner.deadline();
        if let (true, Some(t)) = (self.refine_pending, self.last_motion) {
            // Whether the screen shows the camera as it is now (or its frame failed).
            let camera = self.orbit.camera();
            let current = (!self.new_frame
                && self.shown.as_ref().is_some_and(|s| s.key.camera == camera))
                || self.failed.is_some_and(|(k, _)| k.camera == camera);
            match refine_at(t, self.motion_shown, current) {
                // The frame on its way wakes the loop when it comes.
                None => {}
                Some(refine) if refine > Instant::now() => {
                    wake = Some(wake.map_or(refine, |w| w.min(refine)));
                }
                Some(_) => {
                    self.refine_pending = false;
                    self.schedule();
                }
            }
        }
        if self.runner.waits_for_frames() && self.at_rest() {
            self.redraw();
        }
        event_loop.set_control_flow(match wake {
            Some(t) => ControlFlow::WaitUntil(t),
            None => ControlFlow::Wait,
        });
    }
}

/// When the camera, last moved at `motion`, counts as resting, so that the full-resolution
/// frame follows: [`REFINE_AFTER`] after the first frame showing the camera as it is was
/// presented (`shown`), so that input that waits for each frame (a script) is not taken for a
/// pause; never while that frame is still rendering or not yet presented (None), since a
/// frame that takes longer than [`REFINE_AFTER`] is no pause either. Frames presented after it
/// (an animation playing) do not put it off. Where the screen showed that camera already
/// (`current` without `shown`: a motion that left the camera as it was, or a frame that
/// failed), after the motion.
fn refine_at(motion: Instant, shown: Option<Instant>, current: bool) -> Option<Instant> {
    match (shown, current) {
        (Some(p), _) => Some(motion.max(p) + REFINE_AFTER),
        (None, true) => Some(motion + REFINE_AFTER),
        (None, false) => None,
    }
}

impl Control for App {
    fn drag(&mut self, dx: f64, dy: f64) {
        self.orbit.orbit(dx, dy);
        self.moved();
    }
    fn pan(&mut self, dx: f64, dy: f64) {
        self.orbit.pan(dx, dy, self.size.1);
        self.moved();
    }
    fn wheel(&mut self, steps: f64) {
        self.orbit.wheel(steps);
        self.moved();
    }
    fn key(&mut self, key: Key) {
        self.press(key);
    }
    fn set_time(&mut self, t: f64) {
        self.pause_at(t);
    }
    fn frames_presented(&self) -> u64 {
        self.script_presents
    }
    fn reloads(&self) -> u64 {
        self.reloads
    }
    fn current_full_frame(&self) -> Option<Result<Cow<'_, Frame>, String>> {
        let s = self.shown.as_ref()?;
        let now = self.key_now();
        let now = match self.playing {
            Some(_) => worker::Key {
                time: s.key.time,
                ..now
            },
            None => now,
        };
        let current = s.key == now && s.size == s.key.size && !self.new_frame && !self.switching;
        if !current {
            return None;
        }
        Some(match (&s.texture, &self.presenter) {
            (None, _) => Ok(Cow::Borrowed(&s.frame)),
            // What the window draws, read back.
            (Some(_), Some(p)) => p.read_shown().map(Cow::Owned),
            (Some(_), None) => Err("no window to read the frame from".into()),
        })
    }
    fn camera_toml(&self) -> String {
        self.orbit.camera().to_toml()
    }
    fn status_json(&self) -> String {
        serde_json::to_string_pretty(&self.status()).unwrap_or_default() + "\n"
    }
    fn quit(&mut self) {
        self.quit = true;
    }
}

impl ApplicationHandler<UserEvent> for App {
    fn resumed(&mut self, event_loop: &ActiveEventLoop) {
        if self.window.is_some() {
            return;
        }
        if let Err(e) = self.open(event_loop) {
            self.exit = Err(CliError::failure(e));
            event_loop.exit();
        }
    }

    fn user_event(&mut self, event_loop: &ActiveEventLoop, event: UserEvent) {
        match event {
            UserEvent::Worker => self.take_reports(),
            UserEvent::Reload(r) => self.reloaded(r),
        }
        if self.playing.is_some() {
            self.schedule();
        }
        self.step_script();
        self.after_event(event_loop);
    }

    fn window_event(&mut self, event_loop: &ActiveEventLoop, _id: WindowId, event: WindowEvent) {
        let consumed = match (&mut self.egui_state, &self.window) {
            (Some(s), Some(w)) => {
                let r = s.on_window_event(w, &event);
                if r.repaint {
                    w.request_redraw();
                }
                r.consumed
            }
            _ => false,
        };
        match &event {
            WindowEvent::CloseRequested => self.quit = true,
            WindowEvent::Resized(s) => {
                if s.width > 0 && s.height > 0 {
                    self.size = (s.width, s.height);
                    if let Some(p) = &mut self.presenter {
                        p.resize(s.width, s.height);
                        p.refilter();
                        if let (true, Some(shown)) = (p.stale(), &self.shown) {
                            if shown.texture.is_none() {
                                p.upload(&shown.frame);
                            }
                        }
                    }
                    self.changed();
                    self.redraw();
                }
            }
            WindowEvent::RedrawRequested => {
                self.draw();
                self.step_script();
            }
            WindowEvent::KeyboardInput { event: k, .. } if !consumed => self.key_event(k),
            WindowEvent::MouseInput { .. }
            | WindowEvent::CursorMoved { .. }
            | WindowEvent::CursorLeft { .. }
            | WindowEvent::MouseWheel { .. } => {
                if consumed {
                    self.mouse.orbit = false;
                    self.mouse.pan = false;
                }
                self.mouse_event(&event);
            }
            _ => {}
        }
        self.after_event(event_loop);
    }

    fn about_to_wait(&mut self, event_loop: &ActiveEventLoop) {
        self.after_event(event_loop);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_full_frame_waits_for_the_moving_frame_in_flight() {
        let t0 = Instant::now();
        let later = t0 + Duration::from_millis(500);
        // The moving frame of the last motion still rendering (or not yet presented), long
        // after the motion: no rest yet.
        assert_eq!(refine_at(t0, None, false), None);
        // Presented: REFINE_AFTER after that (or after the motion, if later).
        assert_eq!(refine_at(t0, Some(later), true), Some(later + REFINE_AFTER));
        assert_eq!(
            refine_at(t0, Some(later), false),
            Some(later + REFINE_AFTER)
        );
        assert_eq!(refine_at(later, Some(t0), true), Some(later + REFINE_AFTER));
        // The screen showed the camera already: after the motion.
        assert_eq!(refine_at(t0, None, true), Some(t0 + REFINE_AFTER));
    }
}
