//! The viewer's camera controller: orbit (turntable about the scene's up), pan, zoom and reset,
//! for the orthographic and the perspective camera, kept as a target, an orientation and a
//! distance (perspective) or a zoom (orthographic), and handed out as a [`ViewCamera`].

use glam::{DMat3, DQuat, DVec3};

use crate::camera::{basis, Ortho, ViewCamera};

/// Orbit angle per pixel of drag, radians (a drag across a 512-pixel window turns ~150°).
pub const ORBIT_PER_PIXEL: f64 = 0.005;
/// Zoom factor per wheel step.
pub const ZOOM_PER_STEP: f64 = 1.1;
/// The field of view given to an orthographic scene switched to perspective, degrees.
pub const DEFAULT_FOV: f64 = 45.0;
/// Closest the camera may come to the pole of the turntable (degrees of elevation from 90).
const POLE_MARGIN_DEG: f64 = 1.0;

/// Which projection the controller hands out.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Proj {
    /// SPEC.md's orthographic camera, turned, moved and zoomed.
    Orthographic,
    /// The pinhole camera.
    Perspective,
}

/// A camera being moved by the user.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Orbit {
    /// The projection.
    pub proj: Proj,
    /// The point orbited about and looked at.
    pub target: DVec3,
    /// Camera-to-scene rotation: camera x right, y up, z back (towards the viewer).
    pub rotation: DQuat,
    /// The turntable axis (the scene camera's up).
    pub pole: DVec3,
    /// Eye distance from the target (perspective).
    pub distance: f64,
    /// Vertical field of view, degrees (perspective).
    pub fov_y: f64,
    /// Magnification (orthographic): the view volume's half-height is 1 / zoom.
    pub zoom: f64,
    /// The camera to go back to on reset.
    home: ViewCamera,
}

impl Orbit {
    /// A controller starting at (and resetting to) `home`.
    pub fn new(home: ViewCamera) -> Self {
        let (proj, target, forward, up, distance, fov_y, zoom) = match home {
            ViewCamera::Orthographic(o) => {
                let half = (DEFAULT_FOV.to_radians() * 0.5).tan();
                (
                    Proj::Orthographic,
                    o.target,
                    o.forward,
                    o.up,
                    1.0 / (o.zoom * half),
                    DEFAULT_FOV,
                    o.zoom,
                )
            }
            ViewCamera::Perspective {
                eye,
                target,
                up,
                fov_y,
            } => {
                let d = (target - eye).length();
                let half = (fov_y.to_radians() * 0.5).tan();
                (
                    Proj::Perspective,
                    target,
                    target - eye,
                    up,
                    d,
                    fov_y,
                    1.0 / (d * half),
                )
            }
        };
        let m = basis(forward, up).unwrap_or(DMat3::IDENTITY);
        Orbit {
            proj,
            target,
            rotation: DQuat::from_mat3(&m).normalize(),
            pole: up.try_normalize().unwrap_or(DVec3::Y),
            distance,
            fov_y,
            zoom,
            home,
        }
    }

    /// Back to the starting camera.
    pub fn reset(&mut self) {
        *self = Orbit::new(self.home);
    }

    fn axes(&self) -> (DVec3, DVec3, DVec3) {
        (
            self.rotation * DVec3::X,
            self.rotation * DVec3::Y,
            self.rotation * DVec3::Z,
        )
    }

    /// Orbit by a drag of (dx, dy) pixels: right turns the scene right (the camera about the
    /// pole), down tilts the top of the scene towards the viewer; the elevation stays short of
    /// the pole.
    pub fn orbit(&mut self, dx: f64, dy: f64) {
        let yaw = DQuat::from_axis_angle(self.pole, -dx * ORBIT_PER_PIXEL);
        let turned = (yaw * self.rotation).normalize();
        let pitch = DQuat::from_axis_angle(DVec3::X, -dy * ORBIT_PER_PIXEL);
        let tilted = (turned * pitch).normalize();
        let limit = (90.0 - POLE_MARGIN_DEG).to_radians().sin();
        let back = tilted * DVec3::Z;
        self.rotation = if back.dot(self.pole).abs() <= limit || dy == 0.0 {
            tilted
        } else {
            turned
        };
    }

    /// Scene units per pixel at the target, for a window `height` pixels high.
    fn units_per_pixel(&self, height: u32) -> f64 {
        let half = match self.proj {
            Proj::Orthographic => 1.0 / self.zoom,
            Proj::Perspective => self.distance * (self.fov_y.to_radians() * 0.5).tan(),
        };
        2.0 * half / height.max(1) as f64
    }

    /// Pan by a drag of (dx, dy) pixels: the scene follows the pointer.
    pub fn pan(&mut self, dx: f64, dy: f64, height: u32) {
        let (r, u, _) = self.axes();
        let k = self.units_per_pixel(height);
        self.target += (-dx * k) * r + (dy * k) * u;
    }

    /// Zoom by `steps` wheel steps (positive: closer).
    pub fn wheel(&mut self, steps: f64) {
        let f = ZOOM_PER_STEP.powf(steps);
        match self.proj {
            Proj::Orthographic => self.zoom = (self.zoom * f).clamp(1e-6, 1e6),
            Proj::Perspective => self.distance = (self.distance / f).clamp(1e-6, 1e6),
        }
    }

    /// Switch projection, keeping the size of the scene at the target on screen.
    pub fn toggle_projection(&mut self) {
        let half = (self.fov_y.to_radians() * 0.5).tan();
        match self.proj {
            Proj::Orthographic => {
                self.proj = Proj::Perspective;
                self.distance = 1.0 / (self.zoom * half);
            }
            Proj::Perspective => {
                self.proj = Proj::Orthographic;
                self.zoom = 1.0 / (self.distance * half);
            }
        }
    }

    /// The camera to render with (the starting camera itself, bit for bit, until it moves).
    pub fn camera(&self) -> ViewCamera {
        if *self == Orbit::new(self.home) {
            return self.home;
        }
        let (_, up, back) = self.axes();
        match self.proj {
            Proj::Orthographic => ViewCamera::Orthographic(Ortho {
                target: self.target,
                forward: -back,
                up,
                zoom: self.zoom,
            }),
            Proj::Perspective => ViewCamera::Perspective {
                eye: self.target + back * self.distance,
                target: self.target,
                up,
                fov_y: self.fov_y,
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_home_camera_comes_back_unchanged() {
        let o = Orbit::new(ViewCamera::Orthographic(Ortho::DEFAULT));
        assert_eq!(o.camera(), ViewCamera::Orthographic(Ortho::DEFAULT));
        let p = ViewCamera::Perspective {
            eye: DVec3::new(0.0, 0.0, 3.0),
            target: DVec3::ZERO,
            up: DVec3::Y,
            fov_y: 40.0,
        };
        let ViewCamera::Perspective { eye, .. } = Orbit::new(p).camera() else {
            panic!("perspective")
        };
        assert!((eye - DVec3::new(0.0, 0.0, 3.0)).length() < 1e-12);
    }

    #[test]
    fn orbit_pan_and_zoom_move_the_camera_and_reset_undoes_them() {
        let mut o = Orbit::new(ViewCamera::Orthographic(Ortho::DEFAULT));
        o.orbit(100.0, 40.0);
        o.pan(10.0, 0.0, 512);
        o.wheel(2.0);
        let ViewCamera::Orthographic(c) = o.camera() else {
            panic!("orthographic")
        };
        assert!(c.forward.z > -0.99 && c.forward.x.abs() > 0.1);
        assert!((c.zoom - 1.21).abs() < 1e-12);
        assert!(c.target.length() > 0.0);
        assert!(c.rotation().is_some());
        o.reset();
        assert_eq!(o.camera(), ViewCamera::Orthographic(Ortho::DEFAULT));
    }

    #[test]
    fn the_elevation_stops_short_of_the_pole() {
        let mut o = Orbit::new(ViewCamera::Orthographic(Ortho::DEFAULT));
        for _ in 0..1000 {
            o.orbit(0.0, 50.0);
        }
        let ViewCamera::Orthographic(c) = o.camera() else {
            panic!("orthographic")
        };
        assert!(c.forward.normalize().dot(DVec3::Y).abs() < 1.0 - 1e-6);
        assert!(c.rotation().is_some());
    }

    #[test]
    fn switching_projection_keeps_the_scale() {
        let mut o = Orbit::new(ViewCamera::Orthographic(Ortho::DEFAULT));
        o.toggle_projection();
        o.toggle_projection();
        assert!((o.zoom - 1.0).abs() < 1e-12);
    }
}
