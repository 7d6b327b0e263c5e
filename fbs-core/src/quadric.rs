//! Quadrics: ten f64 coefficients, shorthand constructors and exact affine transforms.

use std::fmt;

use glam::{DAffine3, DMat3, DVec3};

/// Indices of the ten coefficients, in the order of the scene format's `coefficients` table:
/// `xx, yy, zz, xy, xz, yz, x, y, z, c`.
pub mod coef {
    /// Coefficient of x².
    pub const XX: usize = 0;
    /// Coefficient of y².
    pub const YY: usize = 1;
    /// Coefficient of z².
    pub const ZZ: usize = 2;
    /// Coefficient of xy.
    pub const XY: usize = 3;
    /// Coefficient of xz.
    pub const XZ: usize = 4;
    /// Coefficient of yz.
    pub const YZ: usize = 5;
    /// Coefficient of x.
    pub const X: usize = 6;
    /// Coefficient of y.
    pub const Y: usize = 7;
    /// Coefficient of z.
    pub const Z: usize = 8;
    /// Constant term.
    pub const C: usize = 9;
    /// Names used in scene files (`coefficients = { xx, ... }`), in index order.
    pub const NAMES: [&str; 10] = ["xx", "yy", "zz", "xy", "xz", "yz", "x", "y", "z", "c"];
}

/// A quadric `q(x,y,z) = xx x² + yy y² + zz z² + xy xy + xz xz + yz yz + x x + y y + z z + c`.
///
/// Solids are where `q >= 0`. Every shorthand constructor is positive inside.
#[derive(Clone, Copy, PartialEq, Default)]
pub struct Quadric {
    /// The coefficients in the order of [`coef`].
    pub c: [f64; 10],
}

impl fmt::Debug for Quadric {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "Quadric(")?;
        let mut first = true;
        for (i, name) in coef::NAMES.iter().enumerate() {
            if self.c[i] != 0.0 {
                if !first {
                    write!(f, ", ")?;
                }
                write!(f, "{name}={}", self.c[i])?;
                first = false;
            }
        }
        write!(f, ")")
    }
}

/// Along a ray `o + t d` a quadric is the quadratic `a t² + b t + c`.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct RayQuadratic {
    /// t² coefficient.
    pub a: f64,
    /// t coefficient.
    pub b: f64,
    /// Constant coefficient (the value at t = 0).
    pub c: f64,
}

impl RayQuadratic {
    /// Value at t.
    #[inline]
    pub fn eval(&self, t: f64) -> f64 {
        (self.a * t + self.b) * t + self.c
    }
    /// Derivative at t.
    #[inline]
    pub fn deriv(&self, t: f64) -> f64 {
        2.0 * self.a * t + self.b
    }
}

/// A quadric of the form `w - k |X - m|²` with `k > 0`: sphere-shaped (isotropic), as every
/// perturbation of the built-in families. Its range over a box is exact and cheap from the
/// distances between the box and the centre m ([`crate::bound::isotropic_range`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Isotropic {
    /// The centre m (where Q is largest).
    pub m: DVec3,
    /// The curvature k > 0.
    pub k: f64,
    /// The value at the centre, `Q(m)`.
    pub w: f64,
    /// `√k` (for [`crate::bound::cube_slope_bound_root`]).
    pub root_k: f64,
}

impl Isotropic {
    /// Value at a point.
    #[inline]
    pub fn eval(&self, p: DVec3) -> f64 {
        let d = p - self.m;
        self.w - self.k * d.dot(d)
    }

    /// Gradient at a point, `-2k (X - m)`.
    #[inline]
    pub fn grad(&self, p: DVec3) -> DVec3 {
        -2.0 * self.k * (p - self.m)
    }
}

/// A quadric whose quadratic part is negative definite (an ellipsoid,
/// `Q = w - (X - m)ᵀ A (X - m)` with A positive definite) in the forms its enclosures use:
/// the box around its support `{Q > 0}`, its largest value, and what bounds its largest value
/// on the lines parallel to z ([`crate::bound::cube_slope_bound`]'s `w` and `k`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ellipsoidal {
    /// The centre m (where Q is largest).
    pub m: DVec3,
    /// At least the largest value of Q, `Q(m)`, rounded up.
    pub top: f64,
    /// The support box's lower corner: Q is positive only inside the box.
    pub min: DVec3,
    /// Its upper corner.
    pub max: DVec3,
    /// At most the smallest eigenvalue of the x-y part of A with z eliminated (its Schur
    /// complement), rounded down: the largest value of Q on the line parallel to z through
    /// `(x, y)` is at most `top - lateral_k · |(x, y) - (m_x, m_y)|²`.
    pub lateral_k: f64,
    /// `√A_zz`: Q's leading coefficient along z is `-A_zz`.
    pub root_kz: f64,
    /// At least the largest eigenvalue of A, rounded up: `Q(X + d) - Q(X) - ∇Q(X)·d` lies in
    /// `[-max_k |d|², 0]`, and the support's smallest semi-axis is `√(top / max_k)` or more.
    pub max_k: f64,
}

impl Quadric {
    /// This quadric as `w - k |X - m|²` when its quadratic part is `-k |X|²` with `k > 0` (equal
    /// squared coefficients, no cross terms), else `None`. The centre is `∇`'s zero, the linear
    /// coefficients over `2k`, and `w` the value there.
    pub fn isotropic(&self) -> Option<Isotropic> {
        let c = &self.c;
        let k = -c[coef::XX];
        let finite = c.iter().all(|v| v.is_finite());
        if !(finite
            && k > 0.0
            && c[coef::YY] == c[coef::XX]
            && c[coef::ZZ] == c[coef::XX]
            && c[coef::XY] == 0.0
            && c[coef::XZ] == 0.0
            && c[coef::YZ] == 0.0)
        {
            return None;
        }
        let inv = 0.5 / k;
        let m = DVec3::new(c[coef::X], c[coef::Y], c[coef::Z]) * inv;
        let w = self.eval(m);
        (m.is_finite() && w.is_finite()).then_some(Isotropic {
            m,
            k,
            w,
            root_k: k.sqrt(),
        })
    }

    /// This quadric as an [`Ellipsoidal`] when its quadratic part is negative definite (an
    /// ellipsoid, sphere-shaped or not), else `None` (also for a support that is empty, or an
    /// ellipsoid so thin that its bounds could not be trusted). With `A` the negated matrix
    /// of the quadratic part, the centre is `m = A⁻¹ b / 2` (b the linear coefficients), the
    /// top `w = Q(m)`, and the support's extent along axis i is exactly `√(w (A⁻¹)ᵢᵢ)` (the
    /// largest `eᵢ · d` over `dᵀ A d <= w`); the box is that, widened against rounding (a
    /// relative 10⁻⁶ and a tiny absolute margin), `top` w rounded up likewise.
    pub fn ellipsoidal(&self) -> Option<Ellipsoidal> {
        let c = &self.c;
        if !c.iter().all(|v| v.is_finite()) {
            return None;
        }
        // A = [[a, d, e], [d, b, f], [e, f, g]].
        let (a, b, g) = (-c[coef::XX], -c[coef::YY], -c[coef::ZZ]);
        let (d, e, f) = (-0.5 * c[coef::XY], -0.5 * c[coef::XZ], -0.5 * c[coef::YZ]);
        // Cofactors (A is symmetric, so is its adjugate).
        let c00 = b * g - f * f;
        let c11 = a * g - e * e;
        let c22 = a * b - d * d;
        let c01 = e * f - d * g;
        let c02 = d * f - b * e;
        let c12 = d * e - a * f;
        let det = a * c00 + d * c01 + e * c02;
        // Positive definite (Sylvester), and not nearly degenerate: det / (a b g) lies in
        // (0, 1] for a positive definite A (Hadamard) and is tiny only for a thin one, whose
        // inverse rounding could spoil.
        if !(a > 0.0 && c22 > 0.0 && det > 0.0 && det >= 1e-6 * a * b * g) {
            return None;
        }
        let inv = 1.0 / det;
        let lin = DVec3::new(c[coef::X], c[coef::Y], c[coef::Z]);
        let m = 0.5
            * inv
            * DVec3::new(
                c00 * lin[0] + c01 * lin[1] + c02 * lin[2],
                c01 * lin[0] + c11 * lin[1] + c12 * lin[2],
                c02 * lin[0] + c12 * lin[1] + c22 * lin[2],
            );
        let w = self.eval(m);
        // The rounding of w: its terms' magnitudes at m.
        let scale = c[coef::C].abs() + lin.dot(m).abs();
        let top = w + 1e-12 * (scale + w.abs());
        if !(m.is_finite() && top.is_finite() && top > 0.0) {
            return None;
        }
        let diag = DVec3::new(c00, c11, c22) * inv;
        let half = DVec3::new(
            (top * diag[0]).sqrt(),
            (top * diag[1]).sqrt(),
            (top * diag[2]).sqrt(),
        ) * (1.0 + 1e-6);
        let pad = |x: f64| 1e-12 * (1.0 + x.abs());
        let padv = DVec3::new(pad(m[0]), pad(m[1]), pad(m[2]));
        // z eliminated: S = [[a, d], [d, b]] - [e, f]ᵀ [e, f] / g, its smaller eigenvalue.
        let (s11, s12, s22) = (a - e * e / g, d - e * f / g, b - f * f / g);
        let mean = 0.5 * (s11 + s22);
        let half_gap = (0.25 * (s11 - s22) * (s11 - s22) + s12 * s12).sqrt();
        let lateral_k = ((mean - half_gap) * (1.0 - 1e-6) - 1e-12 * mean.abs()).max(0.0);
        // A's largest eigenvalue (the trigonometric form of the cubic's roots), rounded up,
        // and at most the trace (every eigenvalue is positive).
        let tr = a + b + g;
        let off = d * d + e * e + f * f;
        let mean3 = tr / 3.0;
        let spread =
            ((a - mean3).powi(2) + (b - mean3).powi(2) + (g - mean3).powi(2) + 2.0 * off) / 6.0;
        let largest = if spread > 0.0 {
            let p = spread.sqrt();
            let (ba, bb, bg) = ((a - mean3) / p, (b - mean3) / p, (g - mean3) / p);
            let (bd, be, bf) = (d / p, e / p, f / p);
            let det_b =
                ba * (bb * bg - bf * bf) - bd * (bd * bg - bf * be) + be * (bd * bf - bb * be);
            let phi = (0.5 * det_b).clamp(-1.0, 1.0).acos() / 3.0;
            mean3 + 2.0 * p * phi.cos()
        } else {
            mean3
        };
        let max_k = (largest + 1e-9 * tr).min(tr);
        Some(Ellipsoidal {
            m,
            top,
            min: m - half - padv,
            max: m + half + padv,
            lateral_k,
            root_kz: g.sqrt(),
            max_k,
        })
    }

    /// A quadric from its ten coefficients (order of [`coef`]).
    pub const fn new(c: [f64; 10]) -> Self {
        Quadric { c }
    }

    /// The constant quadric `c`.
    pub fn constant(c: f64) -> Self {
        let mut q = Quadric::default();
        q.c[coef::C] = c;
        q
    }

    /// Sphere `r² - |X - centre|²`.
    pub fn sphere(center: DVec3, radius: f64) -> Self {
        Self::ellipsoid(center, DVec3::splat(radius))
    }

    /// Ellipsoid `1 - Σ ((X_i - c_i) / r_i)²`, scaled by the squared mean radius so that its
    /// gradient has the magnitude of a sphere's of similar size (the shape is unchanged).
    pub fn ellipsoid(center: DVec3, radii: DVec3) -> Self {
        let mut q = Quadric::default();
        let mut c = 0.0;
        let s = (radii[0] * radii[1] * radii[2]).abs().powf(2.0 / 3.0);
        for i in 0..3 {
            let k = s / (radii[i] * radii[i]);
            q.c[coef::XX + i] = -k;
            q.c[coef::X + i] = 2.0 * k * center[i];
            c -= k * center[i] * center[i];
        }
        q.c[coef::C] = c + s;
        q
    }

    /// Infinite cylinder of the given radius around the line through `center` along `axis`:
    /// `r² - |P|²` with P the component of `X - centre` orthogonal to the axis.
    /// Returns `None` when the axis is the zero vector.
    pub fn cylinder(center: DVec3, axis: DVec3, radius: f64) -> Option<Self> {
        let u = unit(axis)?;
        // |P|² = |D|² - (u·D)², D = X - centre: matrix I - u uᵀ.
        let mut m = [[0.0; 3]; 3];
        for (i, row) in m.iter_mut().enumerate() {
            for (j, v) in row.iter_mut().enumerate() {
                *v = -(if i == j { 1.0 } else { 0.0 } - u[i] * u[j]);
            }
        }
        let mut q =
            Quadric::from_matrix(DMat3::from_cols_array_2d(&m), DVec3::ZERO, radius * radius);
        q = q.translated(center);
        Some(q)
    }

    /// Half-space `offset - normal · X` (inside where `normal · X <= offset`), with the normal
    /// normalised so that the value is a signed distance. Returns `None` for a zero normal.
    pub fn plane(normal: DVec3, offset: f64) -> Option<Self> {
        let n = normal.length();
        if n <= 0.0 || !n.is_finite() {
            return None;
        }
        let mut q = Quadric::default();
        for i in 0..3 {
            q.c[coef::X + i] = -normal[i] / n;
        }
        q.c[coef::C] = offset / n;
        Some(q)
    }

    /// From the matrix form `Xᵀ A X + b·X + c` (A need not be symmetric).
    pub fn from_matrix(a: DMat3, b: DVec3, c: f64) -> Self {
        let a = a.transpose().to_cols_array_2d(); // rows: a[i][j] is row i, column j
        Quadric::new([
            a[0][0],
            a[1][1],
            a[2][2],
            a[0][1] + a[1][0],
            a[0][2] + a[2][0],
            a[1][2] + a[2][1],
            b[0],
            b[1],
            b[2],
            c,
        ])
    }

    /// The symmetric matrix form `(A, b, c)` with `q = Xᵀ A X + b·X + c`.
    pub fn to_matrix(&self) -> (DMat3, DVec3, f64) {
        let c = &self.c;
        let a = DMat3::from_cols_array_2d(&[
            [c[coef::XX], 0.5 * c[coef::XY], 0.5 * c[coef::XZ]],
            [0.5 * c[coef::XY], c[coef::YY], 0.5 * c[coef::YZ]],
            [0.5 * c[coef::XZ], 0.5 * c[coef::YZ], c[coef::ZZ]],
        ]);
        (
            a,
            DVec3::new(c[coef::X], c[coef::Y], c[coef::Z]),
            c[coef::C],
        )
    }

    /// Value at a point.
    #[inline]
    pub fn eval(&self, p: DVec3) -> f64 {
        let c = &self.c;
        let [x, y, z] = p.to_array();
        x * (c[0] * x + c[3] * y + c[4] * z + c[6])
            + y * (c[1] * y + c[5] * z + c[7])
            + z * (c[2] * z + c[8])
            + c[9]
    }

    /// Gradient at a point.
    #[inline]
    pub fn grad(&self, p: DVec3) -> DVec3 {
        let c = &self.c;
        let [x, y, z] = p.to_array();
        DVec3::new(
            2.0 * c[0] * x + c[3] * y + c[4] * z + c[6],
            2.0 * c[1] * y + c[3] * x + c[5] * z + c[7],
            2.0 * c[2] * z + c[4] * x + c[5] * y + c[8],
        )
    }

    /// The restriction to the ray `o + t d`: a quadratic in t.
    #[inline]
    pub fn along(&self, o: DVec3, d: DVec3) -> RayQuadratic {
        let c = &self.c;
        let a = c[0] * d[0] * d[0]
            + c[1] * d[1] * d[1]
            + c[2] * d[2] * d[2]
            + c[3] * d[0] * d[1]
            + c[4] * d[0] * d[2]
            + c[5] * d[1] * d[2];
        let g = self.grad(o);
        RayQuadratic {
            a,
            b: g.dot(d),
            c: self.eval(o),
        }
    }

    /// Whether every coefficient is finite.
    pub fn is_finite(&self) -> bool {
        self.c.iter().all(|v| v.is_finite())
    }

    /// `self * k`.
    pub fn scaled(&self, k: f64) -> Self {
        let mut q = *self;
        q.c.iter_mut().for_each(|v| *v *= k);
        q
    }

    /// `self + other`.
    pub fn plus(&self, other: &Quadric) -> Self {
        let mut q = *self;
        for i in 0..10 {
            q.c[i] += other.c[i];
        }
        q
    }

    /// The quadric moved by `t`: `q'(X) = q(X - t)`.
    pub fn translated(&self, t: DVec3) -> Self {
        self.transformed(&DAffine3::from_translation(t))
    }

    /// The quadric carried by the affine map `m`: `q'(X) = q(m⁻¹(X))`, so that the solid
    /// moves with the map. Exact (a transformed quadric is still a quadric).
    /// The map must be invertible ([`affine_inverse`] succeeds).
    pub fn transformed(&self, m: &DAffine3) -> Self {
        let inv = affine_inverse(m).expect("Quadric::transformed needs an invertible map");
        self.pulled_back(&inv)
    }

    /// `q'(X) = q(n X + k)` for the affine map `X -> n X + k` (the pull-back).
    pub fn pulled_back(&self, m: &DAffine3) -> Self {
        let (a, b, _) = self.to_matrix();
        let n = m.matrix3;
        let k = m.translation;
        // A' = nᵀ A n, b' = nᵀ (2 A k + b), c' = q(k)
        let a2 = n.transpose() * (a * n);
        let b2 = n.transpose() * (2.0 * (a * k) + b);
        Quadric::from_matrix(a2, b2, self.eval(k))
    }

    /// The polynomial degree of the quadric (0, 1 or 2).
    pub fn degree(&self) -> u32 {
        if self.c[..6].iter().any(|&v| v != 0.0) {
            2
        } else if self.c[6..9].iter().any(|&v| v != 0.0) {
            1
        } else {
            0
        }
    }
}

/// The scene format's object transform: scale, then rotate about x, y, z (degrees), then
/// translate.
pub fn affine_from_srt(scale: DVec3, rotate_deg: DVec3, translate: DVec3) -> DAffine3 {
    DAffine3::from_translation(translate)
        * DAffine3::from_rotation_z(rotate_deg.z.to_radians())
        * DAffine3::from_rotation_y(rotate_deg.y.to_radians())
        * DAffine3::from_rotation_x(rotate_deg.x.to_radians())
        * DAffine3::from_scale(scale)
}

/// The inverse map, or `None` when the linear part is singular (or not finite).
///
/// The cofactors are divided by the determinant, expanded along the first row (glam's
/// `DAffine3::inverse` multiplies by the determinant's reciprocal, which rounds differently and
/// asserts instead of failing): every transformed quadric of a scene goes through here.
pub fn affine_inverse(a: &DAffine3) -> Option<DAffine3> {
    let m = a.matrix3.transpose().to_cols_array_2d(); // rows
    let d = m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
        - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
        + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0]);
    if !(d != 0.0) || !d.is_finite() {
        return None;
    }
    let inv = DMat3::from_cols_array_2d(&[
        [
            (m[1][1] * m[2][2] - m[1][2] * m[2][1]) / d,
            (m[0][2] * m[2][1] - m[0][1] * m[2][2]) / d,
            (m[0][1] * m[1][2] - m[0][2] * m[1][1]) / d,
        ],
        [
            (m[1][2] * m[2][0] - m[1][0] * m[2][2]) / d,
            (m[0][0] * m[2][2] - m[0][2] * m[2][0]) / d,
            (m[0][2] * m[1][0] - m[0][0] * m[1][2]) / d,
        ],
        [
            (m[1][0] * m[2][1] - m[1][1] * m[2][0]) / d,
            (m[0][1] * m[2][0] - m[0][0] * m[2][1]) / d,
            (m[0][0] * m[1][1] - m[0][1] * m[1][0]) / d,
        ],
    ])
    .transpose();
    // `0 + …` keeps a zero translation's sign as it has always been (+0 before the negation).
    Some(DAffine3::from_mat3_translation(
        inv,
        -(DVec3::ZERO + inv * a.translation),
    ))
}

/// `v / |v|`, or `None` for a zero or non-finite vector.
///
/// Divides by the length, where glam's `try_normalize` multiplies by its reciprocal (which
/// rounds differently): the rays, light directions and half-vectors of every frame are defined
/// by this division.
#[inline]
pub fn unit(v: DVec3) -> Option<DVec3> {
    let n = v.length();
    if n > 0.0 && n.is_finite() {
        Some(v / n)
    } else {
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() <= 1e-12 * (1.0 + a.abs().max(b.abs()))
    }

    #[test]
    fn sphere_values() {
        let q = Quadric::sphere(DVec3::new(0.1, 0.2, 0.3), 0.5);
        assert!(close(q.eval(DVec3::new(0.1, 0.2, 0.3)), 0.25));
        assert!(close(q.eval(DVec3::new(0.6, 0.2, 0.3)), 0.0));
        assert!(q.eval(DVec3::new(2.0, 0.0, 0.0)) < 0.0);
    }

    #[test]
    fn transform_moves_the_solid() {
        let q = Quadric::ellipsoid(DVec3::ZERO, DVec3::new(0.5, 0.2, 0.3));
        let m = affine_from_srt(
            DVec3::new(1.0, 2.0, 0.5),
            DVec3::new(10.0, 35.0, -70.0),
            DVec3::new(0.1, -0.2, 0.3),
        );
        let t = q.transformed(&m);
        for p in [
            [0.1, 0.05, 0.0],
            [0.3, -0.1, 0.2],
            [0.49, 0.0, 0.0],
            [0.0, 0.0, 0.29],
        ]
        .map(DVec3::from_array)
        {
            let w = m.transform_point3(p);
            // same sign, value scaled only by the ellipsoid's constant factor (1: pull-back)
            assert!(
                close(t.eval(w), q.eval(p)),
                "{} vs {}",
                t.eval(w),
                q.eval(p)
            );
        }
    }

    #[test]
    fn inverse_roundtrip() {
        let m = affine_from_srt(
            DVec3::new(1.5, 0.7, 2.0),
            DVec3::new(20.0, -40.0, 77.0),
            DVec3::new(1.0, 2.0, 3.0),
        );
        let inv = affine_inverse(&m).unwrap();
        let p = DVec3::new(0.3, -0.7, 0.11);
        let r = inv.transform_point3(m.transform_point3(p));
        for i in 0..3 {
            assert!(close(r[i], p[i]));
        }
    }

    #[test]
    fn cylinder_and_plane() {
        let c = Quadric::cylinder(DVec3::ZERO, DVec3::new(0.0, 0.0, 2.0), 0.5).unwrap();
        assert!(close(c.eval(DVec3::new(0.5, 0.0, 7.0)), 0.0));
        assert!(c.eval(DVec3::new(0.0, 0.0, 100.0)) > 0.0);
        let p = Quadric::plane(DVec3::new(0.0, 2.0, 0.0), 0.5).unwrap();
        assert!(p.eval(DVec3::ZERO) > 0.0);
        assert!(close(p.eval(DVec3::new(0.0, 0.25, 0.0)), 0.0));
        assert!(Quadric::plane(DVec3::ZERO, 1.0).is_none());
    }

    /// The ellipsoidal form of turned ellipsoids (`Quadric::ellipsoid` carried by random
    /// rotations, scalings and moves): the box is the exact extent along each axis (from the
    /// radii and the rotation, not from A's inverse), widened by at most a relative 10⁻⁵;
    /// sampled points where Q > 0 lie in it and Q is at most `top` there; the line maxima along
    /// z are at most `top - lateral_k r²`, and `lateral_k` is within 10% of the smallest
    /// `(top - line max) / r²` of the samples; and
    /// quadrics that are not ellipsoids, or whose support is empty, have none.
    #[test]
    fn ellipsoidal_form_of_turned_ellipsoids() {
        let mut g = crate::builtin::SplitMix64(17);
        for case in 0..300 {
            let r = DVec3::new(g.range(0.05, 0.5), g.range(0.05, 0.5), g.range(0.05, 0.5));
            let rot = DVec3::new(
                g.range(0.0, 360.0),
                g.range(0.0, 360.0),
                g.range(0.0, 360.0),
            );
            let t = DVec3::new(g.range(-1.0, 1.0), g.range(-1.0, 1.0), g.range(-1.0, 1.0));
            let aff = affine_from_srt(DVec3::ONE, rot, t);
            let scale = g.range(0.2, 5.0);
            let q = Quadric::ellipsoid(DVec3::ZERO, r)
                .transformed(&aff)
                .scaled(scale);
            let e = q
                .ellipsoidal()
                .unwrap_or_else(|| panic!("case {case}: no form"));
            let s = (r[0] * r[1] * r[2]).powf(2.0 / 3.0) * scale;
            assert!(
                e.top >= q.eval(e.m) && (e.top - s).abs() <= 1e-7 * s,
                "case {case}: top {} at m {}, {s}",
                e.top,
                q.eval(e.m)
            );
            let m3 = aff.matrix3;
            for i in 0..3 {
                // The extent along axis i: the length of row i of R diag(r).
                let ext = (0..3)
                    .map(|k| (m3.col(k)[i] * r[k]).powi(2))
                    .sum::<f64>()
                    .sqrt();
                let (lo, hi) = (t[i] - ext, t[i] + ext);
                assert!(e.min[i] <= lo && e.max[i] >= hi, "case {case}: axis {i}");
                let slack = 1e-5 * ext + 1e-9;
                assert!(
                    lo - e.min[i] <= slack && e.max[i] - hi <= slack,
                    "case {case}"
                );
            }
            let mut ratio = f64::INFINITY;
            for _ in 0..200 {
                let u = DVec3::new(g.range(-1.0, 1.0), g.range(-1.0, 1.0), g.range(-1.0, 1.0));
                let p = aff.transform_point3(u * r * 1.2);
                let v = q.eval(p);
                assert!(v <= e.top, "case {case}");
                if v > 0.0 {
                    assert!(
                        (0..3).all(|i| e.min[i] <= p[i] && p[i] <= e.max[i]),
                        "case {case}"
                    );
                }
                // The line through p along z: Q is a quadratic in z, its largest value.
                let (a2, a1) = (q.c[coef::ZZ], q.grad(p)[2]);
                let line_max = v - a1 * a1 / (4.0 * a2);
                let d2 = (p[0] - e.m[0]).powi(2) + (p[1] - e.m[1]).powi(2);
                let bound = e.top - e.lateral_k * d2;
                assert!(
                    line_max <= bound + 1e-12 * s,
                    "case {case}: {line_max} > {bound}"
                );
                if d2 > 1e-6 {
                    ratio = ratio.min((e.top - line_max) / d2);
                }
            }
            assert!(e.root_kz == (-q.c[coef::ZZ]).sqrt());
            // max_k: at least dᵀ A d / |d|² for every d, and about A's largest eigenvalue,
            // s / r_min² (from the radii).
            let kmax = s / r.min_element().powi(2);
            assert!(
                e.max_k >= kmax * (1.0 - 1e-9) && e.max_k <= kmax * (1.0 + 1e-6),
                "case {case}"
            );
            for _ in 0..50 {
                let d = DVec3::new(g.range(-1.0, 1.0), g.range(-1.0, 1.0), g.range(-1.0, 1.0));
                let p = e.m;
                // Q(p + d) - Q(p) - ∇Q(p)·d = -dᵀ A d.
                let quad = q.eval(p) + q.grad(p).dot(d) - q.eval(p + d);
                assert!(
                    quad <= e.max_k * d.length_squared() * (1.0 + 1e-9),
                    "case {case}"
                );
            }
            // The lines reach the bound nearly (lateral_k is about the smallest ratio, not
            // merely small).
            assert!(
                e.lateral_k >= 0.9 * ratio,
                "case {case}: {} < {ratio}",
                e.lateral_k
            );
        }
        let unit_ball = Quadric::sphere(DVec3::ZERO, 1.0);
        let e = unit_ball.ellipsoidal().unwrap();
        assert!((e.max[0] - 1.0).abs() < 1e-5 && (e.lateral_k - 1.0).abs() < 1e-5);
        let cyl = Quadric::cylinder(DVec3::ZERO, DVec3::new(0.3, 0.1, 1.0), 0.5).unwrap();
        let hyperboloid = Quadric::new([-1.0, -1.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]);
        let outside = unit_ball.scaled(-1.0);
        let empty = Quadric::new([-1.0, -1.0, -1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, -0.5]);
        let plane = Quadric::plane(DVec3::X, 0.2).unwrap();
        for q in [cyl, hyperboloid, outside, empty, plane] {
            assert!(q.ellipsoidal().is_none(), "{q:?}");
        }
    }

    #[test]
    fn along_matches_eval() {
        let q = Quadric::new([1.0, -2.0, 0.5, 0.3, -0.7, 0.2, 0.1, -0.4, 0.9, 0.25]);
        let o = DVec3::new(0.3, 0.1, -0.2);
        let d = DVec3::new(0.2, -0.5, 0.8);
        let r = q.along(o, d);
        for t in [-1.0, 0.0, 0.37, 2.0] {
            let p = o + t * d;
            assert!(close(r.eval(t), q.eval(p)));
        }
    }
}
