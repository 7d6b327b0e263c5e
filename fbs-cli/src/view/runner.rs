//! Replaying a `--script`: runs commands in order until one has to wait (for frames, a
//! reload or the full-resolution frame), then picks up again when the viewer calls back.

use std::borrow::Cow;
use std::path::Path;
use std::time::{Duration, Instant};

use fbs_core::Frame;

use super::script::{Command, Key, Line};

/// How long `wait-reload` waits at most.
pub const RELOAD_TIMEOUT: Duration = Duration::from_secs(10);
/// How long `screenshot` waits at most for the full-resolution frame.
pub const SCREENSHOT_TIMEOUT: Duration = Duration::from_secs(300);

/// What a script drives: the viewer, seen through the commands it can give.
pub trait Control {
    /// Orbit as a left drag.
    fn drag(&mut self, dx: f64, dy: f64);
    /// Pan as a right drag.
    fn pan(&mut self, dx: f64, dy: f64);
    /// Zoom by wheel steps.
    fn wheel(&mut self, steps: f64);
    /// Press a key.
    fn key(&mut self, key: Key);
    /// Go to a time (pauses).
    fn set_time(&mut self, t: f64);
    /// Frames presented so far: each new rendered frame once, and while nothing new is on its
    /// way, every redraw (so that a wait ends at rest too).
    fn frames_presented(&self) -> u64;
    /// Saves of the scene file handled so far (loaded or refused).
    fn reloads(&self) -> u64;
    /// The full-resolution frame of what is current now, once it is on screen.
    /// (Its pixels, read back where the frame is a texture on the window's device.)
    fn current_full_frame(&self) -> Option<Result<Cow<'_, Frame>, String>>;
    /// The camera as a `[camera]` table.
    fn camera_toml(&self) -> String;
    /// The status JSON.
    fn status_json(&self) -> String;
    /// Close the window.
    fn quit(&mut self);
}

enum Wait {
    None,
    Frames(u64),
    Reload { seen: u64, until: Instant },
    Screenshot { until: Instant },
}

/// A script being replayed.
pub struct Runner {
    lines: Vec<Line>,
    next: usize,
    wait: Wait,
}

fn write(path: &Path, bytes: &[u8]) -> Result<(), String> {
    fbs_core::output::write_atomic(path, bytes).map_err(|e| e.to_string())
}

impl Runner {
    /// A runner for checked script lines (none: no script).
    pub fn new(lines: Vec<Line>) -> Self {
        Runner {
            lines,
            next: 0,
            wait: Wait::None,
        }
    }

    /// Whether the script waits for a screenshot's full-resolution frame.
    pub fn waits_for_screenshot(&self) -> bool {
        matches!(self.wait, Wait::Screenshot { .. })
    }

    /// Whether the script waits for presented frames.
    pub fn waits_for_frames(&self) -> bool {
        matches!(self.wait, Wait::Frames(_))
    }

    /// When to call [`Runner::step`] again at the latest, while waiting with a deadline.
    pub fn deadline(&self) -> Option<Instant> {
        match self.wait {
            Wait::Reload { until, .. } | Wait::Screenshot { until } => Some(until),
            _ => None,
        }
    }

    /// Run commands until one waits or the script ends. An error (a file that cannot be
    /// written, a frame that never came) names the script line.
    pub fn step(&mut self, c: &mut dyn Control) -> Result<(), String> {
        loop {
            if !self.waited(c)? {
                return Ok(());
            }
            let Some(line) = self.lines.get(self.next).cloned() else {
                return Ok(());
            };
            self.next += 1;
            let at = |e: String| format!("script line {}: {e}", line.line);
            match line.command {
                Command::Drag(dx, dy) => c.drag(dx, dy),
                Command::Pan(dx, dy) => c.pan(dx, dy),
                Command::Wheel(n) => c.wheel(n),
                Command::Key(k) => c.key(k),
                Command::Time(t) => c.set_time(t),
                Command::Wait(n) => {
                    self.wait = Wait::Frames(c.frames_presented() + n);
                }
                Command::WaitReload => {
                    self.wait = Wait::Reload {
                        seen: c.reloads(),
                        until: Instant::now() + RELOAD_TIMEOUT,
                    };
                }
                Command::Screenshot(p) => {
                    self.next -= 1;
                    match c.current_full_frame() {
                        Some(f) => {
                            let f = f.map_err(|e| at(format!("screenshot: {e}")))?;
                            fbs_core::output::write_png(&p, &f)
                                .map_err(|e| at(format!("screenshot: {e}")))?;
                            self.next += 1;
                            self.wait = Wait::None;
                        }
                        None => {
                            if !matches!(self.wait, Wait::Screenshot { .. }) {
                                self.wait = Wait::Screenshot {
                                    until: Instant::now() + SCREENSHOT_TIMEOUT,
                                };
                            }
                            return Ok(());
                        }
                    }
                }
                Command::Camera(p) => {
                    write(&p, c.camera_toml().as_bytes()).map_err(|e| at(format!("camera: {e}")))?
                }
                Command::Status(p) => {
                    write(&p, c.status_json().as_bytes()).map_err(|e| at(format!("status: {e}")))?
                }
                Command::Quit => {
                    c.quit();
                    self.next = self.lines.len();
                    return Ok(());
                }
            }
        }
    }

    /// Whether the current wait is over (clearing it).
    fn waited(&mut self, c: &mut dyn Control) -> Result<bool, String> {
        let over = match self.wait {
            Wait::None => true,
            Wait::Frames(n) => c.frames_presented() >= n,
            Wait::Reload { seen, until } => {
                if c.reloads() > seen {
                    true
                } else if Instant::now() >= until {
                    let line = self.lines[self.next - 1].line;
                    eprintln!(
                        "warning: script line {line}: wait-reload: the scene file did not change within {} s",
                        RELOAD_TIMEOUT.as_secs()
                    );
                    true
                } else {
                    false
                }
            }
            Wait::Screenshot { until } => {
                if Instant::now() >= until {
                    let line = self.lines[self.next].line;
                    return Err(format!(
                        "script line {line}: screenshot: no full-resolution frame within {} s",
                        SCREENSHOT_TIMEOUT.as_secs()
                    ));
                }
                // The screenshot command itself checks for the frame.
                true
            }
        };
        if over && !matches!(self.wait, Wait::Screenshot { .. }) {
            self.wait = Wait::None;
        }
        Ok(over)
    }
}
