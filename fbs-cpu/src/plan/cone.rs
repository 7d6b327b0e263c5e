//! Under the perspective camera, phase 1's nodes also drop the perturbations whose support
//! misses the node's rays by angle.
//!
//! The box of a node's rays over the whole depth range (`crate::plan::cell_of`) is far wider
//! than the rays where they fan out obliquely, so the box test of `coarse.rs` keeps many
//! supports that no ray of the node meets. The rays through a rectangle of pixel centres lie
//! in the circular cone from the eye about the mean of its corners' unit directions, whose
//! half-angle is the corners' largest angle from that axis (the cone is convex and holds the
//! corners, so it holds every direction between them). A ball around a support, seen from
//! the eye, is the cap of directions within its angular radius of its centre's direction; the
//! ball meets the cone only where the angle between the two axes is at most the sum of the two
//! half-angles. Both are kept as cosines and sines, so the test is a dot product and two
//! products against a threshold, made in `f32` by the coarse filter (`coarse.rs`) with a slack
//! far above the rounding of either side.

use fbs_core::TileFrustum;

use super::coarse::NodeCone;

/// A support's ball as seen from the eye: the unit direction of its centre and the cosine and
/// sine of its angular radius (a ball around the eye has the zero direction and the radius of
/// a right angle, which every cone meets).
#[derive(Clone, Copy, Debug)]
pub(crate) struct Cap {
    dir: [f64; 3],
    cos: f64,
    sin: f64,
}

impl Cap {
    /// The cap of the ball of `radius` about `centre` seen from `eye`, the radius inflated
    /// against rounding.
    pub(crate) fn of_ball(eye: [f64; 3], centre: [f64; 3], radius: f64) -> Cap {
        let w: [f64; 3] = std::array::from_fn(|i| centre[i] - eye[i]);
        let dist = (w[0] * w[0] + w[1] * w[1] + w[2] * w[2]).sqrt();
        let r = radius * (1.0 + 1e-9) + 1e-12 * (1.0 + dist);
        if dist.partial_cmp(&r) != Some(std::cmp::Ordering::Greater) {
            // The eye in the ball (or a non-finite input): every direction.
            return Cap {
                dir: [0.0; 3],
                cos: 0.0,
                sin: 1.0,
            };
        }
        let sin = r / dist;
        Cap {
            dir: w.map(|c| c / dist),
            cos: (1.0 - sin * sin).max(0.0).sqrt(),
            sin,
        }
    }

    /// Its values as [`super::coarse::Supports::push`] takes them: the direction's x, y and
    /// z, the cosine and the sine.
    pub(crate) fn values(&self) -> [f64; 5] {
        [self.dir[0], self.dir[1], self.dir[2], self.cos, self.sin]
    }

    /// The cap of a ball around the box `[min, max]` (its half-diagonal about its centre).
    pub(crate) fn of_box(eye: [f64; 3], min: [f64; 3], max: [f64; 3]) -> Cap {
        let c: [f64; 3] = std::array::from_fn(|i| 0.5 * (min[i] + max[i]));
        let h: [f64; 3] = std::array::from_fn(|i| 0.5 * (max[i] - min[i]));
        Cap::of_ball(eye, c, (h[0] * h[0] + h[1] * h[1] + h[2] * h[2]).sqrt())
    }
}

/// The cone from the eye holding the rays of a rectangle of pixel centres.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Cone {
    eye: [f64; 3],
    axis: [f64; 3],
    cos: f64,
    sin: f64,
}

impl Cone {
    /// The cone of [`fbs_core::RayGen::tile_frustum`]'s rays; `None` for parallel rays.
    pub(crate) fn of(f: &TileFrustum) -> Option<Cone> {
        let TileFrustum::Persp { eye, corners, .. } = f else {
            return None;
        };
        let unit = corners.map(|d| {
            let n = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
            d.map(|c| c / n)
        });
        let s: [f64; 3] = std::array::from_fn(|i| unit.iter().map(|u| u[i]).sum());
        let n = (s[0] * s[0] + s[1] * s[1] + s[2] * s[2]).sqrt();
        let axis = s.map(|c| c / n);
        let cos = unit
            .iter()
            .map(|u| u[0] * axis[0] + u[1] * axis[1] + u[2] * axis[2])
            .fold(1.0f64, f64::min)
            .clamp(-1.0, 1.0);
        Some(Cone {
            eye: *eye,
            axis,
            cos,
            sin: (1.0 - cos * cos).max(0.0).sqrt(),
        })
    }

    /// A lower bound on the distance of the point `m` from the cone (its points from the eye
    /// on: those of the rays): 0 within it, else `|m - eye| sin(γ - α)` where the angle γ of
    /// `m` from the axis exceeds the half-angle α by less than a right angle, and
    /// `|m - eye|` (the eye's distance) beyond; lessened against rounding.
    pub(crate) fn least_distance(&self, m: [f64; 3]) -> f64 {
        let v: [f64; 3] = std::array::from_fn(|i| m[i] - self.eye[i]);
        let len = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
        if len.partial_cmp(&0.0) != Some(std::cmp::Ordering::Greater) {
            return 0.0;
        }
        let a = &self.axis;
        let cos_g = ((v[0] * a[0] + v[1] * a[1] + v[2] * a[2]) / len).clamp(-1.0, 1.0);
        let sin_g = (1.0 - cos_g * cos_g).max(0.0).sqrt();
        // cos and sin of γ - α.
        let cos_d = cos_g * self.cos + sin_g * self.sin;
        let sin_d = sin_g * self.cos - cos_g * self.sin;
        let d = if cos_d <= 0.0 {
            len
        } else {
            len * sin_d.max(0.0)
        };
        (d - 1e-9 * (1.0 + len)).max(0.0)
    }

    /// The cone in `f32` for the coarse filter (rounded to nearest; its test's slack covers
    /// that).
    pub(crate) fn in_f32(&self) -> NodeCone {
        NodeCone {
            axis: self.axis.map(|c| c as f32),
            cos: self.cos as f32,
            sin: self.sin as f32,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::coarse::cone_meets;
    use super::*;
    use fbs_core::builtin::SplitMix64;
    use fbs_core::glam::DVec3;
    use fbs_core::{Camera, RayGen};

    /// A ball that some ray of a rectangle meets (by the ray's distance from its centre) is
    /// kept by the rectangle's cone, and many that none meets are dropped; the cone's least
    /// distance of a point is at most that of every ray, and mostly near it; under
    /// cameras looking along an axis and obliquely, rectangles from one pixel to the image.
    #[test]
    fn cones_keep_every_ball_a_ray_meets() {
        let mut g = SplitMix64(5);
        let (w, h) = (64, 48);
        let mut met = 0;
        let mut dropped = 0;
        let mut near_bound = 0;
        for (eye, fov) in [
            (DVec3::new(0.0, 0.0, 3.0), 38.0),
            (DVec3::new(0.7, -1.2, 2.1), 70.0),
            (DVec3::new(0.1, 0.2, 0.3), 100.0),
        ] {
            let cam = Camera::perspective(eye, DVec3::ZERO, DVec3::Y, fov);
            let rays = RayGen::new(&cam, w, h, None).unwrap();
            for _ in 0..60 {
                let (c0, r0) = ((g.unit() * w as f64) as u32, (g.unit() * h as f64) as u32);
                let c1 = (c0 + (g.unit() * 20.0) as u32).min(w - 1);
                let r1 = (r0 + (g.unit() * 20.0) as u32).min(h - 1);
                let exact = Cone::of(&rays.tile_frustum(c0, c1, r0, r1)).unwrap();
                let cone = exact.in_f32();
                for _ in 0..40 {
                    let m: [f64; 3] = std::array::from_fn(|_| g.range(-1.5, 1.5));
                    let rho = 0.02 + 0.4 * g.unit();
                    let v = Cap::of_ball(eye.to_array(), m, rho)
                        .values()
                        .map(|x| x as f32);
                    let meets = cone_meets(&cone, [v[0], v[1], v[2]], v[3], v[4]);
                    // The least distance of the centre from a ray of the rectangle (t >= 0).
                    let mut least = f64::INFINITY;
                    for r in r0..=r1 {
                        for c in c0..=c1 {
                            let (o, d) = rays.ray_at(c as f64 + 0.5, r as f64 + 0.5);
                            let v = DVec3::from_array(m) - o;
                            let t = v.dot(d).max(0.0);
                            least = least.min((v - t * d).length());
                        }
                    }
                    // No ray of the rectangle comes nearer the centre than the cone's bound.
                    let bound = exact.least_distance(m);
                    assert!(
                        bound <= least,
                        "{eye} ({c0}..{c1}, {r0}..{r1}) {m:?}: {bound} > {least}"
                    );
                    near_bound += (bound > 0.5 * least) as usize;
                    if least <= rho {
                        met += 1;
                        assert!(meets, "{eye} ({c0}..{c1}, {r0}..{r1}) {m:?} {rho}");
                    } else if !meets {
                        dropped += 1;
                    }
                }
            }
        }
        assert!(met > 100 && dropped > 100, "met {met}, dropped {dropped}");
        assert!(
            near_bound > 1000,
            "{near_bound} bounds within half the least distance"
        );
    }
}
