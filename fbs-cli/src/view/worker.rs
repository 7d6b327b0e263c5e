//! The render worker: one thread that owns the backend and renders the newest requested frame,
//! so that the event loop never waits for a frame.
//!
//! The event loop posts a [`Job`] into a one-slot mailbox (a newer job replaces one not yet
//! started) and is woken by a [`Wake`] callback when a [`Finished`] frame is waiting. The
//! worker also switches backends on request: the new backend is made on the worker thread (so
//! it need not be `Send`), and the old one stays in use when that fails.
//!
//! The first backend is made once the window is open ([`Worker::attach`]), because the wgpu
//! backend renders on the window's own device: its frames are textures there
//! ([`Rendered::texture`]) that the window draws as they are, with no read back. Every other
//! backend (and wgpu where `FBS_WGPU_ADAPTER` names another adapter than the window's) gives
//! CPU pixels.

use std::sync::mpsc;
use std::sync::{Arc, Condvar, Mutex};
use std::time::Instant;

use fbs_core::{AnimatedScene, FlatScene, Frame, View};

use super::present::{Shared, FRAME_FORMAT};
use crate::camera::ViewCamera;
use crate::choose::{self, Choice};

/// A scene as loaded, with a generation number that changes on every reload.
pub struct Loaded {
    /// Counts loads from 0.
    pub generation: u64,
    /// The scene.
    pub scene: AnimatedScene,
}

/// What a frame shows; two frames with equal keys have equal pixels.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Key {
    /// The scene's generation.
    pub generation: u64,
    /// Animation time.
    pub time: f64,
    /// The camera.
    pub camera: ViewCamera,
    /// Full-resolution image size.
    pub size: (u32, u32),
    /// Counts backend switches.
    pub backend: u64,
}

/// One frame to render.
pub struct Job {
    /// What it shows.
    pub key: Key,
    /// The scene (its generation is `key.generation`).
    pub scene: Arc<Loaded>,
    /// Render size: `key.size` or a reduced size while the camera moves.
    pub size: (u32, u32),
    /// Depth precision override (`None`: the scene's).
    pub epsilon: Option<f64>,
    /// When the change it shows was made (for the refine latency).
    pub since: Instant,
}

/// A rendered frame: CPU pixels, or a texture of the window's device.
pub struct Rendered {
    /// The frame: size, counters and timings, and the pixels unless `texture` holds them
    /// (then `rgba` is empty).
    pub frame: Frame,
    /// The image on the window's device ([`FRAME_FORMAT`], the render size).
    pub texture: Option<wgpu::Texture>,
}

/// A finished frame, or why there is none.
pub struct Finished {
    /// What it shows.
    pub key: Key,
    /// Render size.
    pub size: (u32, u32),
    /// When the change it shows was made.
    pub since: Instant,
    /// The frame (pixels in the camera's view, counters, timings).
    pub result: Result<Rendered, String>,
}

impl Finished {
    /// Whether it is the full-resolution frame of its key.
    pub fn is_full(&self) -> bool {
        self.size == self.key.size
    }
}

/// The outcome of a backend switch: (name, device) or the error.
pub type Switched = Result<(String, String), String>;

/// What the worker tells the event loop.
pub enum Report {
    /// A frame is done.
    Frame(Finished),
    /// A backend switch is done (or failed; the old backend stays).
    Backend {
        /// Counts backend switches (the new `Key::backend`).
        serial: u64,
        /// The outcome.
        outcome: Switched,
    },
}

/// Wakes the event loop after a report was sent.
pub type Wake = Box<dyn Fn() + Send>;

#[derive(Default)]
struct Mailbox {
    job: Option<Job>,
    backend: Option<(u64, Choice)>,
    /// The window's device (inner None: none to share), once the window is open.
    attach: Option<Option<Shared>>,
    quit: bool,
}

/// The event loop's handle on the worker thread.
pub struct Worker {
    shared: Arc<(Mutex<Mailbox>, Condvar)>,
    reports: mpsc::Receiver<Report>,
    recycle: mpsc::Sender<Rendered>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Worker {
    /// Start the worker thread. Its first backend, `first`, is made once the window's device
    /// is given ([`Worker::attach`]), and reported as the switch of serial 0.
    pub fn start(first: Choice, wake: Wake) -> Result<Worker, String> {
        let shared = Arc::new((Mutex::new(Mailbox::default()), Condvar::new()));
        let (report_tx, reports) = mpsc::channel();
        let (recycle, recycled) = mpsc::channel();
        let s = shared.clone();
        let thread = std::thread::Builder::new()
            .name("fbs-view-render".into())
            .spawn(move || {
                let window = {
                    let (m, cv) = &*s;
                    let mut g = m.lock().expect("worker mailbox");
                    while g.attach.is_none() && !g.quit {
                        g = cv.wait(g).expect("worker mailbox");
                    }
                    if g.quit {
                        return;
                    }
                    g.attach.take().flatten()
                };
                let backend = match make(&first, window.as_ref()) {
                    Ok(b) => {
                        let outcome = Ok((b.name().to_string(), b.device()));
                        let _ = report_tx.send(Report::Backend { serial: 0, outcome });
                        wake();
                        b
                    }
                    Err(e) => {
                        let _ = report_tx.send(Report::Backend {
                            serial: 0,
                            outcome: Err(e),
                        });
                        wake();
                        return;
                    }
                };
                run(backend, window, &s, &report_tx, &recycled, &wake);
            })
            .map_err(|e| format!("cannot start the render thread: {e}"))?;
        Ok(Worker {
            shared,
            reports,
            recycle,
            thread: Some(thread),
        })
    }

    /// Give the window's device (None: none to share); the first backend is made then.
    pub fn attach(&self, window: Option<Shared>) {
        let (m, cv) = &*self.shared;
        m.lock().expect("worker mailbox").attach = Some(window);
        cv.notify_one();
    }

    /// Render `job` next, replacing a job not yet started.
    pub fn post(&self, job: Job) {
        let (m, cv) = &*self.shared;
        m.lock().expect("worker mailbox").job = Some(job);
        cv.notify_one();
    }

    /// Switch to another backend; `serial` identifies the switch in its report.
    pub fn switch(&self, serial: u64, choice: Choice) {
        let (m, cv) = &*self.shared;
        m.lock().expect("worker mailbox").backend = Some((serial, choice));
        cv.notify_one();
    }

    /// The reports waiting, oldest first.
    pub fn reports(&self) -> Vec<Report> {
        self.reports.try_iter().collect()
    }

    /// Give a frame's buffers (and texture) back for a later frame.
    pub fn recycle(&self, frame: Rendered) {
        let _ = self.recycle.send(frame);
    }
}

impl Drop for Worker {
    fn drop(&mut self) {
        let (m, cv) = &*self.shared;
        if let Ok(mut g) = m.lock() {
            g.quit = true;
        }
        cv.notify_one();
        // A frame in flight is finished first; the backend is dropped on its own thread.
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

fn error_text(e: crate::CliError) -> String {
    match e {
        crate::CliError::Input(e) | crate::CliError::Failure(e) => format!("{e:#}"),
    }
}

/// The lowered scene of the last job, reused while scene, time and camera stay.
struct Prepared {
    generation: u64,
    time: f64,
    camera: ViewCamera,
    flat: FlatScene,
    view_camera: fbs_core::Camera,
    epsilon: f64,
}

fn prepare(job: &Job, key: &Key) -> Result<Prepared, String> {
    let mut scene = job.scene.scene.at(key.time).map_err(|e| e.to_string())?;
    let placement = key.camera.place(&mut scene);
    let flat = FlatScene::lower(&scene).map_err(|e| e.to_string())?;
    let epsilon = placement.epsilon(job.epsilon.unwrap_or(scene.render.epsilon));
    Ok(Prepared {
        generation: key.generation,
        time: key.time,
        camera: key.camera,
        flat,
        view_camera: scene.camera,
        epsilon,
    })
}

/// The backend the worker renders with.
enum Backend {
    /// Frames as CPU pixels (computed there or read back from a device).
    Pixels(Box<dyn fbs_core::RayCaster>),
    /// The wgpu backend on the window's device: frames stay there as textures.
    #[cfg(feature = "wgpu")]
    Window(Box<fbs_wgpu::WgpuCaster>),
}

impl Backend {
    fn caster(&self) -> &dyn fbs_core::RayCaster {
        match self {
            Backend::Pixels(b) => b.as_ref(),
            #[cfg(feature = "wgpu")]
            Backend::Window(c) => c.as_ref(),
        }
    }

    fn name(&self) -> &str {
        self.caster().name()
    }

    fn device(&self) -> String {
        self.caster().device()
    }
}

/// Whether the window's adapter is the one the wgpu backend would pick: any, unless
/// `FBS_WGPU_ADAPTER` names another.
#[cfg(feature = "wgpu")]
fn wgpu_would_pick(info: &wgpu::AdapterInfo) -> bool {
    std::env::var(fbs_wgpu::ADAPTER_ENV)
        .ok()
        .map(|w| w.trim().to_lowercase())
        .filter(|w| !w.is_empty())
        .is_none_or(|w| info.name.to_lowercase().contains(&w))
}

/// Make the backend of `choice`: wgpu on the window's device where there is one to share
/// (and it would pick that adapter), else as `fbs render` makes it, reading back the image
/// only.
fn make(choice: &Choice, window: Option<&Shared>) -> Result<Backend, String> {
    #[cfg(feature = "wgpu")]
    if choice.backend == "wgpu" {
        if let Some(w) = window.filter(|w| wgpu_would_pick(&w.info)) {
            let caster =
                fbs_wgpu::WgpuCaster::on_device(w.device.clone(), w.queue.clone(), w.info.clone())
                    .map_err(|e| {
                        format!("backend `wgpu` cannot run on the window's device: {e}")
                    })?;
            return Ok(Backend::Window(Box::new(caster)));
        }
    }
    #[cfg(not(feature = "wgpu"))]
    let _ = window;
    let mut b = choose::create(choice).map_err(error_text)?;
    // The viewer shows the image only: no depth and normals read back.
    b.set_geometry(false);
    Ok(Backend::Pixels(b))
}

/// Frame buffers and textures given back, for the next frames.
#[derive(Default)]
struct Spare {
    frame: Option<Frame>,
    textures: Vec<wgpu::Texture>,
}

impl Spare {
    fn take_back(&mut self, recycled: &mpsc::Receiver<Rendered>) {
        for r in recycled.try_iter() {
            self.frame = Some(r.frame);
            if let Some(t) = r.texture {
                self.textures.push(t);
            }
        }
        // A frame on screen and one in flight: a few spares are enough.
        let keep = self.textures.len().saturating_sub(3);
        self.textures.drain(..keep);
    }

    /// A texture of `size` on `device`, given back or new.
    #[cfg(feature = "wgpu")]
    fn texture(&mut self, device: &wgpu::Device, size: (u32, u32)) -> wgpu::Texture {
        if let Some(i) = self
            .textures
            .iter()
            .position(|t| (t.width(), t.height()) == size)
        {
            return self.textures.swap_remove(i);
        }
        device.create_texture(&wgpu::TextureDescriptor {
            label: Some("frame"),
            size: wgpu::Extent3d {
                width: size.0,
                height: size.1,
                depth_or_array_layers: 1,
            },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: FRAME_FORMAT,
            usage: wgpu::TextureUsages::COPY_DST
                | wgpu::TextureUsages::TEXTURE_BINDING
                | wgpu::TextureUsages::COPY_SRC,
            view_formats: &[],
        })
    }
}

fn run(
    mut backend: Backend,
    window: Option<Shared>,
    shared: &(Mutex<Mailbox>, Condvar),
    reports: &mpsc::Sender<Report>,
    recycled: &mpsc::Receiver<Rendered>,
    wake: &Wake,
) {
    let mut prepared: Option<Prepared> = None;
    let mut spare = Spare::default();
    loop {
        let (job, switch) = {
            let (m, cv) = shared;
            let mut g = m.lock().expect("worker mailbox");
            while g.job.is_none() && g.backend.is_none() && !g.quit {
                g = cv.wait(g).expect("worker mailbox");
            }
            if g.quit {
                return;
            }
            (g.job.take(), g.backend.take())
        };
        if let Some((serial, choice)) = switch {
            let outcome = match make(&choice, window.as_ref()) {
                Ok(b) => {
                    backend = b;
                    spare.textures.clear();
                    Ok((backend.name().to_string(), backend.device()))
                }
                Err(e) => Err(e),
            };
            let _ = reports.send(Report::Backend { serial, outcome });
            wake();
        }
        let Some(job) = job else { continue };
        let key = job.key;
        let fresh = prepared.as_ref().is_none_or(|p| {
            p.generation != key.generation || p.time != key.time || p.camera != key.camera
        });
        let result = (|| {
            if fresh {
                prepared = None;
                prepared = Some(prepare(&job, &key)?);
            }
            let p = prepared.as_ref().expect("prepared above");
            let view = View {
                width: job.size.0,
                height: job.size.1,
                camera: p.view_camera,
                epsilon: p.epsilon,
            };
            fbs_core::RayGen::new(&view.camera, view.width, view.height, p.flat.bounds)
                .map_err(|e| e.to_string())?;
            fbs_core::limits::check(&p.flat, &view).map_err(|e| e.to_string())?;
            spare.take_back(recycled);
            let mut frame = spare.frame.take().unwrap_or_default();
            let t0 = Instant::now();
            let texture = match &mut backend {
                Backend::Pixels(b) => {
                    b.render_into(&p.flat, &view, &mut frame)
                        .map_err(|e| e.to_string())?;
                    None
                }
                #[cfg(feature = "wgpu")]
                Backend::Window(c) => {
                    let t = spare.texture(c.wgpu_device(), job.size);
                    frame.stats = c
                        .render_to_texture(&p.flat, &view, &t)
                        .map_err(|e| e.to_string())?;
                    frame.width = view.width;
                    frame.height = view.height;
                    frame.rgba.clear();
                    frame.depth.clear();
                    frame.normals.clear();
                    Some(t)
                }
            };
            if frame.stats.frame_ms == 0.0 {
                frame.stats.frame_ms = t0.elapsed().as_secs_f64() * 1e3;
            }
            Ok(Rendered { frame, texture })
        })();
        let _ = reports.send(Report::Frame(Finished {
            key,
            size: job.size,
            since: job.since,
            result,
        }));
        wake();
    }
}
