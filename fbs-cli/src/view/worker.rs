//! The render worker: one thread that owns the backend and renders the newest requested frame,
//! so that the event loop never waits for a frame.
//!
//! The event loop posts a [`Job`] into a one-slot mailbox (a newer job replaces one not yet
//! started) and is woken by a [`Wake`] callback when a [`Finished`] frame is waiting. The
//! worker also switches backends on request: the new backend is made on the worker thread (so
//! it need not be `Send`), and the old one stays in use when that fails.

use std::sync::mpsc;
use std::sync::{Arc, Condvar, Mutex};
use std::time::Instant;

use fbs_core::{AnimatedScene, FlatScene, Frame, View};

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

/// A finished frame, or why there is none.
pub struct Finished {
    /// What it shows.
    pub key: Key,
    /// Render size.
    pub size: (u32, u32),
    /// When the change it shows was made.
    pub since: Instant,
    /// The frame (pixels in the camera's view, counters, timings).
    pub result: Result<Frame, String>,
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
    quit: bool,
}

/// The event loop's handle on the worker thread.
pub struct Worker {
    shared: Arc<(Mutex<Mailbox>, Condvar)>,
    reports: mpsc::Receiver<Report>,
    recycle: mpsc::Sender<Frame>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Worker {
    /// Start the worker with a first backend; returns it with that backend's name and device,
    /// or the error that made the backend.
    pub fn start(first: Choice, wake: Wake) -> Result<(Worker, String, String), String> {
        let shared = Arc::new((Mutex::new(Mailbox::default()), Condvar::new()));
        let (report_tx, reports) = mpsc::channel();
        let (recycle, recycled) = mpsc::channel();
        let (ready_tx, ready_rx) = mpsc::channel();
        let s = shared.clone();
        let thread = std::thread::Builder::new()
            .name("fbs-view-render".into())
            .spawn(move || {
                let backend = match choose::create(&first) {
                    Ok(b) => {
                        let _ = ready_tx.send(Ok((b.name().to_string(), b.device())));
                        b
                    }
                    Err(e) => {
                        let _ = ready_tx.send(Err(error_text(e)));
                        return;
                    }
                };
                run(backend, &s, &report_tx, &recycled, &wake);
            })
            .map_err(|e| format!("cannot start the render thread: {e}"))?;
        let (name, device) = ready_rx
            .recv()
            .map_err(|_| "the render thread stopped".to_string())??;
        Ok((
            Worker {
                shared,
                reports,
                recycle,
                thread: Some(thread),
            },
            name,
            device,
        ))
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

    /// Give a frame's buffers back for a later frame.
    pub fn recycle(&self, frame: Frame) {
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

fn run(
    mut backend: Box<dyn fbs_core::RayCaster>,
    shared: &(Mutex<Mailbox>, Condvar),
    reports: &mpsc::Sender<Report>,
    recycled: &mpsc::Receiver<Frame>,
    wake: &Wake,
) {
    let mut prepared: Option<Prepared> = None;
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
            let outcome = match choose::create(&choice) {
                Ok(b) => {
                    backend = b;
                    Ok((backend.name().to_string(), backend.device()))
                }
                Err(e) => Err(error_text(e)),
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
            let mut frame = recycled.try_iter().last().unwrap_or_default();
            let t0 = Instant::now();
            backend
                .render_into(&p.flat, &view, &mut frame)
                .map_err(|e| e.to_string())?;
            if frame.stats.frame_ms == 0.0 {
                frame.stats.frame_ms = t0.elapsed().as_secs_f64() * 1e3;
            }
            Ok(frame)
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
