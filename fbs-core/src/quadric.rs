//! Quadrics: ten f64 coefficients, shorthand constructors and exact affine transforms.

use std::fmt;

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

/// A point or vector in scene space.
pub type Vec3 = [f64; 3];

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
    pub m: Vec3,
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
    pub fn eval(&self, p: Vec3) -> f64 {
        let d = [p[0] - self.m[0], p[1] - self.m[1], p[2] - self.m[2]];
        self.w - self.k * (d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
    }

    /// Gradient at a point, `-2k (X - m)`.
    #[inline]
    pub fn grad(&self, p: Vec3) -> Vec3 {
        let m2k = -2.0 * self.k;
        [
            m2k * (p[0] - self.m[0]),
            m2k * (p[1] - self.m[1]),
            m2k * (p[2] - self.m[2]),
        ]
    }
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
        let m = [c[coef::X] * inv, c[coef::Y] * inv, c[coef::Z] * inv];
        let w = self.eval(m);
        (m.iter().all(|v| v.is_finite()) && w.is_finite()).then_some(Isotropic {
            m,
            k,
            w,
            root_k: k.sqrt(),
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
    pub fn sphere(center: Vec3, radius: f64) -> Self {
        Self::ellipsoid(center, [radius; 3])
    }

    /// Ellipsoid `1 - Σ ((X_i - c_i) / r_i)²`, scaled by the squared mean radius so that its
    /// gradient has the magnitude of a sphere's of similar size (the shape is unchanged).
    pub fn ellipsoid(center: Vec3, radii: Vec3) -> Self {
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
    pub fn cylinder(center: Vec3, axis: Vec3, radius: f64) -> Option<Self> {
        let n = norm(axis);
        if !(n > 0.0) || !n.is_finite() {
            return None;
        }
        let u = [axis[0] / n, axis[1] / n, axis[2] / n];
        // |P|² = |D|² - (u·D)², D = X - centre: matrix I - u uᵀ.
        let mut m = [[0.0; 3]; 3];
        for (i, row) in m.iter_mut().enumerate() {
            for (j, v) in row.iter_mut().enumerate() {
                *v = -(if i == j { 1.0 } else { 0.0 } - u[i] * u[j]);
            }
        }
        let mut q = Quadric::from_matrix(m, [0.0; 3], radius * radius);
        q = q.translated(center);
        Some(q)
    }

    /// Half-space `offset - normal · X` (inside where `normal · X <= offset`), with the normal
    /// normalised so that the value is a signed distance. Returns `None` for a zero normal.
    pub fn plane(normal: Vec3, offset: f64) -> Option<Self> {
        let n = norm(normal);
        if !(n > 0.0) || !n.is_finite() {
            return None;
        }
        let mut q = Quadric::default();
        for i in 0..3 {
            q.c[coef::X + i] = -normal[i] / n;
        }
        q.c[coef::C] = offset / n;
        Some(q)
    }

    /// From the symmetric matrix form `Xᵀ A X + b·X + c`.
    pub fn from_matrix(a: [[f64; 3]; 3], b: Vec3, c: f64) -> Self {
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
    pub fn to_matrix(&self) -> ([[f64; 3]; 3], Vec3, f64) {
        let c = &self.c;
        let a = [
            [c[coef::XX], 0.5 * c[coef::XY], 0.5 * c[coef::XZ]],
            [0.5 * c[coef::XY], c[coef::YY], 0.5 * c[coef::YZ]],
            [0.5 * c[coef::XZ], 0.5 * c[coef::YZ], c[coef::ZZ]],
        ];
        (a, [c[coef::X], c[coef::Y], c[coef::Z]], c[coef::C])
    }

    /// Value at a point.
    #[inline]
    pub fn eval(&self, p: Vec3) -> f64 {
        let c = &self.c;
        let [x, y, z] = p;
        x * (c[0] * x + c[3] * y + c[4] * z + c[6])
            + y * (c[1] * y + c[5] * z + c[7])
            + z * (c[2] * z + c[8])
            + c[9]
    }

    /// Gradient at a point.
    #[inline]
    pub fn grad(&self, p: Vec3) -> Vec3 {
        let c = &self.c;
        let [x, y, z] = p;
        [
            2.0 * c[0] * x + c[3] * y + c[4] * z + c[6],
            2.0 * c[1] * y + c[3] * x + c[5] * z + c[7],
            2.0 * c[2] * z + c[4] * x + c[5] * y + c[8],
        ]
    }

    /// The restriction to the ray `o + t d`: a quadratic in t.
    #[inline]
    pub fn along(&self, o: Vec3, d: Vec3) -> RayQuadratic {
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
            b: g[0] * d[0] + g[1] * d[1] + g[2] * d[2],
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
    pub fn translated(&self, t: Vec3) -> Self {
        self.transformed(&Affine::translation(t))
    }

    /// The quadric carried by the affine map `m`: `q'(X) = q(m⁻¹(X))`, so that the solid
    /// moves with the map. Exact (a transformed quadric is still a quadric).
    /// The map must be invertible ([`Affine::inverse`] succeeds).
    pub fn transformed(&self, m: &Affine) -> Self {
        let inv = m
            .inverse()
            .expect("Quadric::transformed needs an invertible map");
        self.pulled_back(&inv)
    }

    /// `q'(X) = q(n X + k)` for the affine map `(n, k)` (the pull-back).
    pub fn pulled_back(&self, m: &Affine) -> Self {
        let (a, b, _) = self.to_matrix();
        let n = &m.m;
        let k = m.t;
        // A' = nᵀ A n
        let mut an = [[0.0; 3]; 3];
        for i in 0..3 {
            for j in 0..3 {
                an[i][j] = (0..3).map(|l| a[i][l] * n[l][j]).sum();
            }
        }
        let mut a2 = [[0.0; 3]; 3];
        for i in 0..3 {
            for j in 0..3 {
                a2[i][j] = (0..3).map(|l| n[l][i] * an[l][j]).sum();
            }
        }
        // b' = nᵀ (2 A k + b)
        let mut w = [0.0; 3];
        for (i, wi) in w.iter_mut().enumerate() {
            *wi = 2.0 * (0..3).map(|l| a[i][l] * k[l]).sum::<f64>() + b[i];
        }
        let mut b2 = [0.0; 3];
        for (j, bj) in b2.iter_mut().enumerate() {
            *bj = (0..3).map(|i| n[i][j] * w[i]).sum();
        }
        let c2 = self.eval(k);
        Quadric::from_matrix(a2, b2, c2)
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

/// An affine map `X -> m X + t`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Affine {
    /// The linear part, row-major.
    pub m: [[f64; 3]; 3],
    /// The translation.
    pub t: Vec3,
}

impl Default for Affine {
    fn default() -> Self {
        Affine::IDENTITY
    }
}

impl Affine {
    /// The identity map.
    pub const IDENTITY: Affine = Affine {
        m: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
        t: [0.0; 3],
    };

    /// Translation by `t`.
    pub fn translation(t: Vec3) -> Self {
        Affine {
            t,
            ..Affine::IDENTITY
        }
    }

    /// Scale by `s` per axis.
    pub fn scale(s: Vec3) -> Self {
        let mut m = Affine::IDENTITY;
        for (i, si) in s.iter().enumerate() {
            m.m[i][i] = *si;
        }
        m
    }

    /// Right-handed rotation by `deg` degrees about axis 0 (x), 1 (y) or 2 (z).
    pub fn rotation(axis: usize, deg: f64) -> Self {
        let (s, c) = deg.to_radians().sin_cos();
        let (i, j) = match axis {
            0 => (1, 2),
            1 => (2, 0),
            _ => (0, 1),
        };
        let mut m = Affine::IDENTITY;
        m.m[i][i] = c;
        m.m[i][j] = -s;
        m.m[j][i] = s;
        m.m[j][j] = c;
        m
    }

    /// The scene format's object transform: scale, then rotate about x, y, z (degrees), then
    /// translate.
    pub fn from_srt(scale: Vec3, rotate_deg: Vec3, translate: Vec3) -> Self {
        Affine::translation(translate)
            .then_after(&Affine::rotation(2, rotate_deg[2]))
            .then_after(&Affine::rotation(1, rotate_deg[1]))
            .then_after(&Affine::rotation(0, rotate_deg[0]))
            .then_after(&Affine::scale(scale))
    }

    /// The composition `self ∘ other` (apply `other` first).
    pub fn then_after(&self, other: &Affine) -> Affine {
        let mut m = [[0.0; 3]; 3];
        for (i, row) in m.iter_mut().enumerate() {
            for (j, v) in row.iter_mut().enumerate() {
                *v = (0..3).map(|l| self.m[i][l] * other.m[l][j]).sum();
            }
        }
        Affine {
            m,
            t: self.apply(other.t),
        }
    }

    /// Apply to a point.
    pub fn apply(&self, p: Vec3) -> Vec3 {
        let mut r = self.t;
        for (i, ri) in r.iter_mut().enumerate() {
            *ri += (0..3).map(|j| self.m[i][j] * p[j]).sum::<f64>();
        }
        r
    }

    /// Determinant of the linear part.
    pub fn det(&self) -> f64 {
        let m = &self.m;
        m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
            - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
            + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0])
    }

    /// The inverse map, or `None` when the linear part is singular (or not finite).
    pub fn inverse(&self) -> Option<Affine> {
        let d = self.det();
        if !(d != 0.0) || !d.is_finite() {
            return None;
        }
        let m = &self.m;
        let inv = [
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
        ];
        let lin = Affine {
            m: inv,
            t: [0.0; 3],
        };
        let t = lin.apply(self.t);
        Some(Affine {
            m: inv,
            t: [-t[0], -t[1], -t[2]],
        })
    }
}

/// Euclidean norm.
#[inline]
pub fn norm(v: Vec3) -> f64 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

/// Dot product.
#[inline]
pub fn dot(a: Vec3, b: Vec3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// Cross product.
#[inline]
pub fn cross(a: Vec3, b: Vec3) -> Vec3 {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

/// `v / |v|`, or `None` for a zero or non-finite vector.
#[inline]
pub fn normalize(v: Vec3) -> Option<Vec3> {
    let n = norm(v);
    if n > 0.0 && n.is_finite() {
        Some([v[0] / n, v[1] / n, v[2] / n])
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
        let q = Quadric::sphere([0.1, 0.2, 0.3], 0.5);
        assert!(close(q.eval([0.1, 0.2, 0.3]), 0.25));
        assert!(close(q.eval([0.6, 0.2, 0.3]), 0.0));
        assert!(q.eval([2.0, 0.0, 0.0]) < 0.0);
    }

    #[test]
    fn transform_moves_the_solid() {
        let q = Quadric::ellipsoid([0.0; 3], [0.5, 0.2, 0.3]);
        let m = Affine::from_srt([1.0, 2.0, 0.5], [10.0, 35.0, -70.0], [0.1, -0.2, 0.3]);
        let t = q.transformed(&m);
        for p in [
            [0.1, 0.05, 0.0],
            [0.3, -0.1, 0.2],
            [0.49, 0.0, 0.0],
            [0.0, 0.0, 0.29],
        ] {
            let w = m.apply(p);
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
        let m = Affine::from_srt([1.5, 0.7, 2.0], [20.0, -40.0, 77.0], [1.0, 2.0, 3.0]);
        let inv = m.inverse().unwrap();
        let p = [0.3, -0.7, 0.11];
        let r = inv.apply(m.apply(p));
        for i in 0..3 {
            assert!(close(r[i], p[i]));
        }
    }

    #[test]
    fn cylinder_and_plane() {
        let c = Quadric::cylinder([0.0; 3], [0.0, 0.0, 2.0], 0.5).unwrap();
        assert!(close(c.eval([0.5, 0.0, 7.0]), 0.0));
        assert!(c.eval([0.0, 0.0, 100.0]) > 0.0);
        let p = Quadric::plane([0.0, 2.0, 0.0], 0.5).unwrap();
        assert!(p.eval([0.0, 0.0, 0.0]) > 0.0);
        assert!(close(p.eval([0.0, 0.25, 0.0]), 0.0));
        assert!(Quadric::plane([0.0; 3], 1.0).is_none());
    }

    #[test]
    fn along_matches_eval() {
        let q = Quadric::new([1.0, -2.0, 0.5, 0.3, -0.7, 0.2, 0.1, -0.4, 0.9, 0.25]);
        let o = [0.3, 0.1, -0.2];
        let d = [0.2, -0.5, 0.8];
        let r = q.along(o, d);
        for t in [-1.0, 0.0, 0.37, 2.0] {
            let p = [o[0] + t * d[0], o[1] + t * d[1], o[2] + t * d[2]];
            assert!(close(r.eval(t), q.eval(p)));
        }
    }
}
