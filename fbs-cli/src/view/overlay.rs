//! What the window draws with egui: the frame filling the window, and over it the overlay
//! (time, backend, device, frame time, fps, how the frame reached the window, resolution, cell
//! tests), the error of a refused
//! save, and the time slider of an animated scene.

use egui::{Align2, Color32, Pos2, Rect, RichText};

/// What the overlay shows.
pub struct Info<'a> {
    /// Whether the overlay is shown (key `h`).
    pub visible: bool,
    /// Scene name.
    pub scene: &'a str,
    /// Animation time and duration (0: a static scene).
    pub time: f64,
    /// Longest track, seconds (0 for a static scene).
    pub duration: f64,
    /// Whether the animation plays.
    pub playing: bool,
    /// Backend name and device.
    pub backend: &'a str,
    /// The backend's device, in words.
    pub device: &'a str,
    /// How the frame shown reached the window, in words (the status's `present`).
    pub present: &'a str,
    /// Render time of the frame shown, ms.
    pub frame_ms: f64,
    /// Presented frames per second.
    pub fps: f64,
    /// Size of the frame shown, and whether it is the full resolution.
    pub resolution: (u32, u32),
    /// Whether the frame shown is at full resolution.
    pub full: bool,
    /// Cell tests of the frame shown.
    pub cell_tests: u64,
    /// Camera projection, in words.
    pub projection: &'a str,
    /// The error to show, if any.
    pub error: Option<&'a str>,
}

/// What the user did in the overlay.
#[derive(Default)]
pub struct Actions {
    /// A time picked on the slider.
    pub scrub: Option<f64>,
}

/// The keys and buttons, as the overlay's last line shows them.
pub const CONTROLS: &str = "drag: orbit · right/middle drag: pan · wheel: zoom · r: reset · \
p: projection · b: backend · space: play/pause · left/right: step · c: print camera · h: overlay";

/// Lay out one egui pass: the frame (texture `frame`) under the overlay.
pub fn ui(ctx: &egui::Context, frame: Option<egui::TextureId>, info: &Info) -> Actions {
    let mut actions = Actions::default();
    let screen = ctx.content_rect();
    if let Some(id) = frame {
        ctx.layer_painter(egui::LayerId::background()).image(
            id,
            screen,
            Rect::from_min_max(Pos2::ZERO, Pos2::new(1.0, 1.0)),
            Color32::WHITE,
        );
    }
    let panel = egui::Frame::new()
        .fill(Color32::from_black_alpha(170))
        .corner_radius(4.0)
        .inner_margin(8.0);
    if info.visible {
        egui::Area::new(egui::Id::unique("fbs-info"))
            .anchor(Align2::LEFT_TOP, [8.0, 8.0])
            .interactable(false)
            .show(ctx, |ui| {
                panel.show(ui, |ui| {
                    let line = |ui: &mut egui::Ui, s: String| {
                        ui.label(RichText::new(s).monospace().color(Color32::WHITE));
                    };
                    line(ui, format!("{}  ({})", info.scene, info.projection));
                    if info.duration > 0.0 {
                        line(
                            ui,
                            format!(
                                "time {:.3} s of {:.3} s{}",
                                info.time,
                                info.duration,
                                if info.playing {
                                    "  playing"
                                } else {
                                    "  paused"
                                }
                            ),
                        );
                    } else {
                        line(ui, format!("time {:.3} s (static scene)", info.time));
                    }
                    line(ui, format!("backend {}  on {}", info.backend, info.device));
                    line(
                        ui,
                        format!(
                            "frame {:.1} ms  {:.1} fps  present: {}",
                            info.frame_ms, info.fps, info.present
                        ),
                    );
                    line(
                        ui,
                        format!(
                            "{}x{}{}  {} cell tests",
                            info.resolution.0,
                            info.resolution.1,
                            if info.full { "" } else { " (moving)" },
                            info.cell_tests
                        ),
                    );
                });
            });
        egui::Area::new(egui::Id::unique("fbs-controls"))
            .anchor(Align2::LEFT_BOTTOM, [8.0, -8.0])
            .interactable(false)
            .show(ctx, |ui| {
                panel.show(ui, |ui| {
                    ui.add(
                        egui::Label::new(
                            RichText::new(CONTROLS).small().color(Color32::LIGHT_GRAY),
                        )
                        .wrap_mode(egui::TextWrapMode::Extend),
                    );
                });
            });
    }
    if let Some(e) = info.error {
        egui::Area::new(egui::Id::unique("fbs-error"))
            .anchor(Align2::CENTER_TOP, [0.0, 8.0])
            .interactable(false)
            .show(ctx, |ui| {
                egui::Frame::new()
                    .fill(Color32::from_rgba_unmultiplied(120, 0, 0, 220))
                    .corner_radius(4.0)
                    .inner_margin(8.0)
                    .show(ui, |ui| {
                        ui.set_max_width(screen.width() * 0.8);
                        ui.label(RichText::new(e).monospace().color(Color32::WHITE));
                        ui.label(
                            RichText::new("the last good scene stays on screen")
                                .small()
                                .color(Color32::LIGHT_GRAY),
                        );
                    });
            });
    }
    if info.visible && info.duration > 0.0 {
        egui::Area::new(egui::Id::unique("fbs-time"))
            .anchor(Align2::RIGHT_BOTTOM, [-8.0, -8.0])
            .show(ctx, |ui| {
                panel.show(ui, |ui| {
                    let mut t = info.time;
                    ui.spacing_mut().slider_width = (screen.width() * 0.3).max(80.0);
                    let r = ui.add(
                        egui::Slider::new(&mut t, 0.0..=info.duration)
                            .text(RichText::new("time").color(Color32::WHITE)),
                    );
                    if r.changed() {
                        actions.scrub = Some(t);
                    }
                });
            });
    }
    actions
}
