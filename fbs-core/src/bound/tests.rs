use super::*;
use crate::flat::FlatScene;
use crate::model::{Csg, FreeForm, Object, Perturbation, Scene};
use crate::quadric::{coef, Isotropic, Quadric, RayQuadratic};
use glam::DVec3;
use std::ops::{Add, Mul};

/// `nonneg_mul` is `mul` for a non-negative left factor, value for value (zero ends, zero
/// widths and mixed signs on the right included).
#[test]
fn nonneg_mul_is_mul() {
    let mut g = Rng(31);
    for case in 0..20_000 {
        let pick = |g: &mut Rng, k: u32| match (case + k) % 5 {
            0 => 0.0,
            _ => g.range(-3.0, 3.0),
        };
        let (a, b) = (pick(&mut g, 0).abs(), pick(&mut g, 1).abs());
        let x = Interval::new(a.min(b), a.max(b));
        let (c, d) = (pick(&mut g, 2), pick(&mut g, 3));
        let y = Interval::new(c.min(d), c.max(d));
        let (m, n) = (x.mul(y), x.nonneg_mul(y));
        assert!(
            m.lo == n.lo && m.hi == n.hi,
            "{x:?} * {y:?}: {m:?} vs {n:?}"
        );
    }
}

/// A ray function of the Taylor method's 1D search: a base quadratic and perturbations
/// `f max(Q, 0)³`, some positive over the segment, some ending inside it, some absent.
fn segment_case(g: &mut Rng) -> (RayQuadratic, Vec<(RayQuadratic, f64)>, f64, f64) {
    let base = RayQuadratic {
        a: g.range(-2.0, 2.0),
        b: g.range(-3.0, 3.0),
        c: g.range(-1.0, 1.0),
    };
    let (tc, w) = (g.range(-1.0, 1.0), g.range(1e-4, 0.3));
    let perts = (0..g.range(1.0, 9.0) as usize)
        .map(|_| {
            // A support of radius r about a point near the segment: Q = r² - (t - m)².
            let (m, r) = (tc + g.range(-0.5, 0.5), g.range(0.05, 0.6));
            let k = g.range(0.5, 2.0);
            let q = RayQuadratic {
                a: -k,
                b: 2.0 * k * m,
                c: k * (r * r - m * m),
            };
            let f =
                g.range(0.2, 3.0) / (r * r * r).powi(2) * if g.next() < 0.5 { 1.0 } else { -1.0 };
            (q, f)
        })
        .collect();
    (base, perts, tc, w)
}

fn segment_eval(base: &RayQuadratic, perts: &[(RayQuadratic, f64)], t: f64) -> (f64, f64) {
    let (mut v, mut d) = (base.eval(t), base.deriv(t));
    for (q, f) in perts {
        let x = q.eval(t);
        if x > 0.0 {
            v += f * x * x * x;
            d += 3.0 * f * x * x * q.deriv(t);
        }
    }
    (v, d)
}

/// The polynomial of [`SegmentPoly`] is the sum it stands for: value and derivative at
/// any s equal the terms' own to rounding.
#[test]
fn segment_poly_is_the_sum_of_its_cubes() {
    let mut g = Rng(41);
    for _ in 0..2000 {
        let (base, perts, tc, w) = segment_case(&mut g);
        let mut poly = SegmentPoly::quadratic(&base, tc);
        for (q, f) in &perts {
            poly.add_cube(*f, q.a, q.deriv(tc), q.eval(tc));
        }
        for k in 0..=8 {
            let s = w * (k as f64 / 4.0 - 1.0);
            let (mut v, mut d) = (base.eval(tc + s), base.deriv(tc + s));
            let mut size = 1.0 + v.abs();
            for (q, f) in &perts {
                let x = q.eval(tc + s);
                v += f * x * x * x;
                d += 3.0 * f * x * x * q.deriv(tc + s);
                size += (f * x * x * x).abs() + (3.0 * f * x * x * q.deriv(tc + s)).abs();
            }
            let p = &poly.p;
            let pv = p.iter().rev().fold(0.0, |acc, c| acc * s + c);
            let pd = (1..7).rev().fold(0.0, |acc, j| acc * s + j as f64 * p[j]);
            assert!((pv - v).abs() <= 1e-9 * size, "value at {s}: {pv} vs {v}");
            assert!(
                (pd - d).abs() <= 1e-9 * size / w.min(1.0),
                "slope at {s}: {pd} vs {d}"
            );
        }
    }
}

/// [`SegmentSum`] encloses value and derivative of `F + Σ f max(Q, 0)³` over its segment
/// with both methods, and with the Taylor method a bump and the dent that cancels it
/// leave only the base's range (one by one, their ranges would add up).
#[test]
fn segment_sum_encloses_the_ray_function() {
    fn check<B: QuadricBound>(g: &mut Rng) {
        let (base, perts, tc, w) = segment_case(g);
        let mut sum = SegmentSum::new::<B>(&base, tc, w);
        for (q, f) in &perts {
            sum.add::<B>(q, *f, tc, w);
        }
        let (v, d) = sum.finish::<B>(w);
        for k in 0..=64 {
            let t = tc + w * (k as f64 / 32.0 - 1.0);
            let (x, dx) = segment_eval(&base, &perts, t);
            let tol = 1e-9 * (1.0 + x.abs() + v.width());
            assert!(
                v.lo - tol <= x && x <= v.hi + tol,
                "value {x} outside {v:?}"
            );
            let tol = 1e-9 * (1.0 + dx.abs() + d.width());
            assert!(
                d.lo - tol <= dx && dx <= d.hi + tol,
                "slope {dx} outside {d:?}"
            );
        }
    }
    let mut g = Rng(43);
    for _ in 0..3000 {
        check::<TaylorMethod>(&mut g);
        check::<IntervalMethod>(&mut g);
    }
    // A bump and its opposite dent, positive over the whole segment.
    let base = RayQuadratic {
        a: -1.0,
        b: 0.5,
        c: 0.1,
    };
    let q = RayQuadratic {
        a: -1.0,
        b: 0.0,
        c: 1.0,
    };
    let (tc, w) = (0.0, 0.25);
    let mut sum = SegmentSum::new::<TaylorMethod>(&base, tc, w);
    sum.add::<TaylorMethod>(&q, 5.0, tc, w);
    sum.add::<TaylorMethod>(&q, -5.0, tc, w);
    let (v, d) = sum.finish::<TaylorMethod>(w);
    let (bv, bd) = (
        quadratic_taylor(&base, tc, w),
        quadratic_deriv_range(&base, tc, w),
    );
    assert!(
        (v.lo - bv.lo).abs() < 1e-12 && (v.hi - bv.hi).abs() < 1e-12,
        "{v:?} vs {bv:?}"
    );
    assert!(
        (d.lo - bd.lo).abs() < 1e-12 && (d.hi - bd.hi).abs() < 1e-12,
        "{d:?} vs {bd:?}"
    );
    let mut apart = SegmentSum::new::<IntervalMethod>(&base, tc, w);
    apart.add::<IntervalMethod>(&q, 5.0, tc, w);
    apart.add::<IntervalMethod>(&q, -5.0, tc, w);
    assert!(apart.finish::<IntervalMethod>(w).0.width() > v.width() + 1.0);
}

/// A small box, a base quadric and sphere-shaped perturbations of both signs about it
/// (covering it, cutting it or missing it), for the [`CellSum`] tests.
fn box_case(g: &mut Rng) -> (Quadric, Cell, Vec<(Isotropic, f64)>) {
    let base = g.quadric();
    let mut cell = g.cell();
    cell.half *= 0.2;
    let perts = (0..1 + (g.next() * 6.0) as usize)
        .map(|_| {
            let c = DVec3::from_array(std::array::from_fn(|i| cell.center[i] + g.range(-0.3, 0.3)));
            let s = Quadric::sphere(c, g.range(0.05, 0.6)).isotropic().unwrap();
            let f = g.range(0.5, 20.0) * if g.next() < 0.5 { 1.0 } else { -1.0 };
            (s, f)
        })
        .collect();
    (base, cell, perts)
}

/// `v` at every point of a 7 × 7 × 7 grid of the box (its corners, faces and inside) lies
/// in `e`, up to rounding.
fn assert_encloses(cell: &Cell, e: Interval, v: impl Fn(DVec3) -> f64) {
    for k in 0..343 {
        let t = [k % 7, k / 7 % 7, k / 49].map(|j| j as f64 / 3.0 - 1.0);
        let v = v(DVec3::from_array(std::array::from_fn(|i| {
            cell.center[i] + t[i] * cell.half[i]
        })));
        let tol = 1e-9 * (1.0 + v.abs() + e.width());
        assert!(e.lo - tol <= v && v <= e.hi + tol, "{v} outside {e:?}");
    }
}

/// [`CellSum`] encloses `F + Σ f max(Q, 0)³` over a box: values sampled on a grid of
/// the box (corners, faces, inside) lie in it, for sphere-shaped perturbations that cover
/// the box, cut it, or miss it, of both signs; and where a bump and a dent lean against
/// each other it is far tighter than the sum of their ranges.
#[test]
fn cell_sum_encloses_the_free_form() {
    let mut g = Rng(47);
    let mut tighter = 0;
    for _ in 0..1500 {
        let (base, cell, perts) = box_case(&mut g);
        let mut sum = CellSum::new(&cell);
        let mut apart = quadric_taylor(&base, &cell);
        for (s, f) in &perts {
            let q = isotropic_range(s, &cell);
            sum.add_isotropic(s, *f, q, &cell);
            apart = apart.add(q.clamped_cube_times(*f));
        }
        let e = sum.finish(&base, &cell);
        assert_encloses(&cell, e, |x| {
            perts.iter().fold(base.eval(x), |v, (s, f)| {
                let q = s.eval(x).max(0.0);
                v + f * q * q * q
            })
        });
        tighter += (e.width() < 0.8 * apart.width()) as usize;
    }
    assert!(
        tighter > 200,
        "only {tighter} of 1500 widths under 0.8 of the sum's"
    );
    // A bump and a dent of the same support: their linear parts cancel, and what is left
    // of them (their second-order bounds) is a fraction of their ranges.
    let base = Quadric::sphere(DVec3::ZERO, 0.8);
    let s = Quadric::sphere(DVec3::new(0.1, 0.0, 0.0), 0.5)
        .isotropic()
        .unwrap();
    let cell = Cell {
        center: DVec3::new(0.2, 0.1, 0.0),
        half: DVec3::splat(0.02),
    };
    let q = isotropic_range(&s, &cell);
    let mut sum = CellSum::new(&cell);
    sum.add_isotropic(&s, 40.0, q, &cell);
    sum.add_isotropic(&s, -40.0, q, &cell);
    let (e, b) = (sum.finish(&base, &cell), quadric_taylor(&base, &cell));
    let apart = q.clamped_cube_times(40.0).add(q.clamped_cube_times(-40.0));
    assert!(
        e.width() < b.width() + 0.25 * apart.width(),
        "{e:?} vs {b:?}, {apart:?}"
    );
}

/// [`CellSlopeSum`] encloses the slope along `(0, 0, -1)` of `F + Σ f max(Q, 0)³` over a
/// box (sampled on a grid of it), for perturbations that cover the box, cut it, or miss
/// it; and it is often far tighter than the sum of the terms' slope ranges.
#[test]
fn cell_slope_sum_encloses_the_slope() {
    let mut g = Rng(53);
    let mut tighter = 0;
    for _ in 0..1500 {
        let (base, cell, perts) = box_case(&mut g);
        let mut sum = CellSlopeSum::new(&cell);
        let mut apart = quadric_slope_minus_z(&base, &cell);
        for (s, f) in &perts {
            let q = isotropic_range(s, &cell);
            let (l, h) = (q.lo.max(0.0), q.hi.max(0.0));
            let d = Interval::new(l * l, h * h)
                .nonneg_mul(isotropic_slope_minus_z(s, &cell))
                .scale(3.0 * f);
            if q.lo > 0.0 {
                sum.add_isotropic(s, *f, q, &cell);
            } else if q.hi > 0.0 {
                sum.add_apart(d);
            }
            if q.hi > 0.0 {
                apart = apart.add(d);
            }
        }
        let e = sum.finish(&base, &cell);
        assert_encloses(&cell, e, |x| {
            perts.iter().fold(-base.grad(x)[2], |v, (s, f)| {
                let q = s.eval(x).max(0.0);
                v - 3.0 * f * q * q * s.grad(x)[2]
            })
        });
        tighter += (e.width() < 0.8 * apart.width()) as usize;
    }
    assert!(
        tighter > 200,
        "only {tighter} of 1500 widths under 0.8 of the sum's"
    );
}

/// [`box_case`] with turned ellipsoids (radii about 0.05 to 0.6, up to 2.7 times one
/// another, any rotation) instead of spheres: the quadric and its ellipsoidal form.
fn ellipsoid_box_case(g: &mut Rng) -> (Quadric, Cell, Vec<(Quadric, crate::Ellipsoidal, f64)>) {
    let base = g.quadric();
    let mut cell = g.cell();
    cell.half *= 0.2;
    let perts = (0..1 + (g.next() * 6.0) as usize)
        .map(|_| {
            let c = DVec3::from_array(std::array::from_fn(|i| cell.center[i] + g.range(-0.3, 0.3)));
            let r0 = g.range(0.05, 0.6);
            let r = DVec3::from_array(std::array::from_fn(|_| r0 * g.range(0.6, 1.6)));
            let rot = DVec3::from_array(std::array::from_fn(|_| g.range(0.0, 360.0)));
            let aff = crate::affine_from_srt(DVec3::ONE, rot, c);
            let q = Quadric::ellipsoid(DVec3::ZERO, r).transformed(&aff);
            let f = g.range(0.5, 20.0) * if g.next() < 0.5 { 1.0 } else { -1.0 };
            (q, q.ellipsoidal().unwrap(), f)
        })
        .collect();
    (base, cell, perts)
}

/// [`CellSum::add_quadric`] and [`CellSlopeSum::add_quadric`] enclose the value and the
/// slope along `(0, 0, -1)` of `F + Σ f max(Q, 0)³` for turned ellipsoids (sampled on a
/// grid of the box), often far tighter than the sums of the terms' ranges; and of a
/// sphere they are [`CellSum::add_isotropic`]'s and [`CellSlopeSum::add_isotropic`]'s
/// forms, the same widths up to rounding.
#[test]
fn cell_sums_of_ellipsoids_enclose_the_free_form() {
    let mut g = Rng(59);
    let (mut tighter, mut tighter_slope) = (0, 0);
    for _ in 0..1500 {
        let (base, cell, perts) = ellipsoid_box_case(&mut g);
        let mut sum = CellSum::new(&cell);
        let mut slope = CellSlopeSum::new(&cell);
        let mut apart = quadric_taylor(&base, &cell);
        let mut apart_slope = quadric_slope_minus_z(&base, &cell);
        for (q, e, f) in &perts {
            let r = quadric_taylor(q, &cell);
            sum.add_quadric(q, e.max_k, *f, r, &cell);
            apart = apart.add(r.clamped_cube_times(*f));
            let (l, h) = (r.lo.max(0.0), r.hi.max(0.0));
            let d = Interval::new(l * l, h * h)
                .nonneg_mul(quadric_slope_minus_z(q, &cell))
                .scale(3.0 * f);
            if r.lo > 0.0 {
                slope.add_quadric(q, e.max_k, *f, r, &cell);
            } else if r.hi > 0.0 {
                slope.add_apart(d);
            }
            if r.hi > 0.0 {
                apart_slope = apart_slope.add(d);
            }
        }
        let e = sum.finish(&base, &cell);
        assert_encloses(&cell, e, |x| {
            perts.iter().fold(base.eval(x), |v, (q, _, f)| {
                let u = q.eval(x).max(0.0);
                v + f * u * u * u
            })
        });
        let d = slope.finish(&base, &cell);
        assert_encloses(&cell, d, |x| {
            perts.iter().fold(-base.grad(x)[2], |v, (q, _, f)| {
                let u = q.eval(x).max(0.0);
                v - 3.0 * f * u * u * q.grad(x)[2]
            })
        });
        tighter += (e.width() < 0.8 * apart.width()) as usize;
        tighter_slope += (d.width() < 0.8 * apart_slope.width()) as usize;
    }
    assert!(
        tighter > 200,
        "only {tighter} of 1500 value widths under 0.8"
    );
    assert!(
        tighter_slope > 200,
        "only {tighter_slope} of 1500 slope widths under 0.8"
    );
    for _ in 0..300 {
        let (base, cell, perts) = box_case(&mut g);
        let (mut a, mut b) = (CellSum::new(&cell), CellSum::new(&cell));
        let (mut sa, mut sb) = (CellSlopeSum::new(&cell), CellSlopeSum::new(&cell));
        for (s, f) in &perts {
            let q = Quadric::new([
                -s.k,
                -s.k,
                -s.k,
                0.0,
                0.0,
                0.0,
                2.0 * s.k * s.m[0],
                2.0 * s.k * s.m[1],
                2.0 * s.k * s.m[2],
                s.w - s.k * s.m.length_squared(),
            ]);
            let max_k = q.ellipsoidal().unwrap().max_k;
            let r = isotropic_range(s, &cell);
            a.add_isotropic(s, *f, r, &cell);
            b.add_quadric(&q, max_k, *f, r, &cell);
            if r.lo > 0.0 {
                sa.add_isotropic(s, *f, r, &cell);
                sb.add_quadric(&q, max_k, *f, r, &cell);
            }
        }
        let close = |x: Interval, y: Interval| {
            (x.width() - y.width()).abs() <= 1e-6 * (1.0 + x.width().abs())
        };
        let (ea, eb) = (a.finish(&base, &cell), b.finish(&base, &cell));
        assert!(close(ea, eb), "{ea:?} vs {eb:?}");
        let (da, db) = (sa.finish(&base, &cell), sb.finish(&base, &cell));
        assert!(close(da, db), "{da:?} vs {db:?}");
    }
}

#[test]
fn cube_slope_bound_holds_along_lines() {
    let mut g = Rng(9);
    let mut tighter = 0;
    for case in 0..20_000 {
        // A quadratic with a < 0 along a line and a segment of it.
        let a = -g.range(0.01, 50.0);
        let (b, c) = (g.range(-5.0, 5.0), g.range(-1.0, 1.0));
        let q = RayQuadratic { a, b, c };
        let (t0, t1) = {
            let u = g.range(-2.0, 2.0);
            (u, u + g.range(1e-4, 1.0))
        };
        let e = quadratic_taylor(&q, 0.5 * (t0 + t1), 0.5 * (t1 - t0));
        if e.hi <= 0.0 {
            continue;
        }
        let (l, h) = (e.lo.max(0.0), e.hi.max(0.0));
        let top = c - b * b / (4.0 * a);
        let m = cube_slope_bound(l, h, top, -a);
        let d = quadratic_deriv_range(&q, 0.5 * (t0 + t1), 0.5 * (t1 - t0));
        if m < 0.5 * h * h * d.lo.abs().max(d.hi.abs()) {
            tighter += 1;
        }
        for k in 0..=400 {
            let t = t0 + (t1 - t0) * k as f64 / 400.0;
            let v = q.eval(t);
            if v > 0.0 {
                let s = v * v * q.deriv(t).abs();
                assert!(s <= m * (1.0 + 1e-9), "case {case}: q²|q'| = {s} > {m}");
            }
        }
    }
    assert!(
        tighter > 1000,
        "tighter than the product in only {tighter} cases"
    );
}

#[test]
fn minus_z_slope_is_the_general_slope() {
    let dir = [
        Interval::point(0.0),
        Interval::point(0.0),
        Interval::point(-1.0),
    ];
    assert!(is_minus_z(&dir));
    assert!(!is_minus_z(&[
        Interval::point(0.0),
        Interval::point(0.0),
        Interval::point(1.0)
    ]));
    let mut g = Rng(5);
    for _ in 0..100_000 {
        let (q, cell) = (g.quadric(), g.cell());
        let a = quadric_slope(&q, &cell, &dir);
        let b = quadric_slope_minus_z(&q, &cell);
        // Equal as numbers (a zero bound may differ in sign only).
        assert!(a.lo == b.lo && a.hi == b.hi, "{a:?} vs {b:?}");
    }
}

/// The direct isotropic forms are the Taylor bounds of the same quadric, up to rounding:
/// the value range, its line maximum along z and the slope along -z.
#[test]
fn isotropic_forms_are_the_taylor_bounds() {
    let mut g = Rng(13);
    let mut vertex_inside = 0;
    for case in 0..50_000 {
        let r = g.range(0.005, 0.5);
        let m = [g.range(-1.0, 1.0), g.range(-1.0, 1.0), g.range(-1.0, 1.0)];
        let k = if case % 2 == 0 {
            1.0
        } else {
            g.range(0.05, 40.0)
        };
        let q = Quadric::sphere(DVec3::from_array(m), r).scaled(k);
        let s = q.isotropic().expect("a scaled sphere is isotropic");
        let cell = g.cell();
        let (a, b) = (quadric_taylor(&q, &cell), isotropic_range(&s, &cell));
        let tol = 1e-12 * (1.0 + q.c.iter().fold(0.0f64, |x, v| x.max(v.abs())));
        assert!(
            (a.lo - b.lo).abs() <= tol && (a.hi - b.hi).abs() <= tol,
            "case {case}: taylor {a:?} direct {b:?}"
        );
        let (sa, sb) = (
            quadric_slope_minus_z(&q, &cell),
            isotropic_slope_minus_z(&s, &cell),
        );
        assert!(
            (sa.lo - sb.lo).abs() <= tol && (sa.hi - sb.hi).abs() <= tol,
            "case {case}: slope {sa:?} direct {sb:?}"
        );
        // The line maximum: Q at the cell's x-y point nearest m, at z = m_z.
        let near =
            |i: usize| m[i].clamp(cell.center[i] - cell.half[i], cell.center[i] + cell.half[i]);
        let w = q.eval(DVec3::new(near(0), near(1), m[2]));
        assert!((w - isotropic_line_max_z(&s, &cell)).abs() <= tol);
        if (0..3).all(|i| (cell.center[i] - m[i]).abs() < cell.half[i]) {
            vertex_inside += 1;
            assert!(
                (b.hi - q.eval(DVec3::from_array(m))).abs() <= tol,
                "the centre is the maximum"
            );
        }
    }
    assert!(vertex_inside > 100, "{vertex_inside} cells held the centre");
}

#[test]
fn isotropic_detection() {
    let q = Quadric::sphere(DVec3::new(0.1, -0.2, 0.3), 0.25);
    let s = q.isotropic().unwrap();
    assert!((s.k - 1.0).abs() < 1e-15 && (s.w - 0.0625).abs() < 1e-15);
    for p in [[0.0, 0.0, 0.0], [0.3, 0.1, -0.4]] {
        assert!((s.eval(DVec3::from_array(p)) - q.eval(DVec3::from_array(p))).abs() < 1e-15);
        let (a, b) = (s.grad(DVec3::from_array(p)), q.grad(DVec3::from_array(p)));
        assert!(
            (0..3).all(|i| (a[i] - b[i]).abs() < 1e-15),
            "{a:?} vs {b:?}"
        );
    }
    // Not isotropic: an ellipsoid, a cross term, an inside-out sphere.
    assert!(Quadric::ellipsoid(DVec3::ZERO, DVec3::new(0.1, 0.2, 0.3))
        .isotropic()
        .is_none());
    let mut c = q;
    c.c[coef::XY] = 1e-9;
    assert!(c.isotropic().is_none());
    assert!(q.scaled(-1.0).isotropic().is_none());
    // Lowering marks the built-in perturbations.
    let flat = FlatScene::lower(&crate::builtin::paper(16)).unwrap();
    assert!(flat.perts.iter().all(|p| p.iso.is_some()));
}

/// Small deterministic generator for the property tests.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    }
    fn range(&mut self, a: f64, b: f64) -> f64 {
        a + (b - a) * self.next()
    }
    fn quadric(&mut self) -> Quadric {
        let mut c = [0.0; 10];
        for v in c.iter_mut() {
            *v = self.range(-2.0, 2.0);
        }
        Quadric::new(c)
    }
    fn cell(&mut self) -> Cell {
        let h = self.range(0.001, 0.5);
        Cell {
            center: DVec3::new(
                self.range(-1.0, 1.0),
                self.range(-1.0, 1.0),
                self.range(-1.0, 1.0),
            ),
            half: DVec3::new(
                h * self.range(0.1, 1.0),
                h * self.range(0.1, 1.0),
                h * self.range(0.1, 1.0),
            ),
        }
    }
    fn point_in(&mut self, c: &Cell) -> DVec3 {
        DVec3::new(
            c.center[0] + c.half[0] * self.range(-1.0, 1.0),
            c.center[1] + c.half[1] * self.range(-1.0, 1.0),
            c.center[2] + c.half[2] * self.range(-1.0, 1.0),
        )
    }
}

fn random_scene(rng: &mut Rng) -> FlatScene {
    let mut objects = Vec::new();
    for _ in 0..3 {
        let mut f = FreeForm::new(rng.quadric());
        for _ in 0..4 {
            let r = rng.range(0.1, 0.6);
            f.perturbations.push(Perturbation {
                quadric: Quadric::sphere(
                    DVec3::new(
                        rng.range(-1.0, 1.0),
                        rng.range(-1.0, 1.0),
                        rng.range(-1.0, 1.0),
                    ),
                    r,
                ),
                form_factor: rng.range(-3.0, 3.0) / (r * r * r * r * r * r),
            });
        }
        objects.push(Object::new(f));
    }
    let mut s = Scene::new("r", objects);
    s.combine = Some(Csg::Difference(
        Box::new(Csg::Union(
            Box::new(Csg::Object(0)),
            Box::new(Csg::Object(1)),
        )),
        Box::new(Csg::Object(2)),
    ));
    FlatScene::lower(&s).unwrap()
}

#[test]
fn quadric_enclosures_hold_samples() {
    let mut rng = Rng(1);
    for _ in 0..2000 {
        let q = rng.quadric();
        let c = rng.cell();
        let t = quadric_taylor(&q, &c);
        let tp = quadric_taylor_paper(&q, &c);
        assert!(
            tp.lo <= t.lo + 1e-12 && t.hi <= tp.hi + 1e-12,
            "never looser than the paper's form"
        );
        let i = quadric_interval(&q, &c);
        for _ in 0..50 {
            let v = q.eval(rng.point_in(&c));
            assert!(
                t.lo - 1e-12 <= v && v <= t.hi + 1e-12,
                "taylor {t:?} misses {v}"
            );
            assert!(
                i.lo - 1e-12 <= v && v <= i.hi + 1e-12,
                "interval {i:?} misses {v}"
            );
        }
        // corners too (extremes of the linear part)
        for k in 0..8 {
            let p = [
                c.center[0] + if k & 1 == 0 { -c.half[0] } else { c.half[0] },
                c.center[1] + if k & 2 == 0 { -c.half[1] } else { c.half[1] },
                c.center[2] + if k & 4 == 0 { -c.half[2] } else { c.half[2] },
            ];
            let v = q.eval(DVec3::from_array(p));
            assert!(t.contains(v) || (v - t.lo).abs() < 1e-12 || (v - t.hi).abs() < 1e-12);
        }
    }
}

#[test]
fn scene_enclosures_hold_samples() {
    let mut rng = Rng(7);
    for _ in 0..300 {
        let s = random_scene(&mut rng);
        for _ in 0..20 {
            let c = rng.cell();
            let e = enclose_scene::<TaylorMethod>(&s, &c);
            let e2 = enclose_scene::<IntervalMethod>(&s, &c);
            for _ in 0..40 {
                let v = s.eval(rng.point_in(&c));
                let tol = 1e-9 * (1.0 + v.abs());
                assert!(
                    e.lo - tol <= v && v <= e.hi + tol,
                    "taylor {e:?} misses {v}"
                );
                assert!(
                    e2.lo - tol <= v && v <= e2.hi + tol,
                    "interval {e2:?} misses {v}"
                );
            }
        }
    }
}

#[test]
fn ray_quadratic_enclosures_hold_samples() {
    let mut rng = Rng(3);
    for _ in 0..2000 {
        let q = RayQuadratic {
            a: rng.range(-3.0, 3.0),
            b: rng.range(-3.0, 3.0),
            c: rng.range(-3.0, 3.0),
        };
        let tc = rng.range(-1.0, 1.0);
        let w = rng.range(0.0, 0.5);
        let e = quadratic_taylor(&q, tc, w);
        let d = quadratic_deriv_range(&q, tc, w);
        for _ in 0..30 {
            let t = tc + w * rng.range(-1.0, 1.0);
            assert!(e.lo - 1e-12 <= q.eval(t) && q.eval(t) <= e.hi + 1e-12);
            assert!(d.lo - 1e-12 <= q.deriv(t) && q.deriv(t) <= d.hi + 1e-12);
        }
    }
}

#[test]
fn slope_enclosures_hold_samples() {
    let mut rng = Rng(11);
    for _ in 0..200 {
        let s = random_scene(&mut rng);
        for _ in 0..10 {
            let c = rng.cell();
            let d = [
                rng.range(-1.0, 1.0),
                rng.range(-1.0, 1.0),
                rng.range(-1.0, 1.0),
            ];
            let dir = [
                Interval::point(d[0]),
                Interval::point(d[1]),
                Interval::point(d[2]),
            ];
            let all: Vec<u32> = (0..s.perts.len() as u32).collect();
            let (mut slopes, mut cn) = (Vec::new(), Counters::default());
            slope_objects::<TaylorMethod>(&s, &c, &dir, &all, &mut slopes, &mut cn);
            let mut objs = Vec::new();
            let mut out = Vec::new();
            enclose_objects::<TaylorMethod>(&s, &c, &all, &mut out, &mut objs, &mut cn);
            let mut pairs = Vec::new();
            let (_, total) = enclose_program_with_slope(&s.program, &objs, &slopes, &mut pairs);
            for _ in 0..20 {
                let p = rng.point_in(&c);
                // The scene function's slope (active operand's) lies in the program enclosure.
                let smp = s.sample(p);
                let g = s.grad_object(smp.object, p);
                let k = if smp.negated { -1.0 } else { 1.0 };
                let v = k * (g[0] * d[0] + g[1] * d[1] + g[2] * d[2]);
                let tol = 1e-9 * (1.0 + v.abs());
                assert!(
                    total.lo - tol <= v && v <= total.hi + tol,
                    "program slope {total:?} misses {v}"
                );
                for o in 0..s.objects.len() as u32 {
                    let g = s.grad_object(o, p);
                    let v = g[0] * d[0] + g[1] * d[1] + g[2] * d[2];
                    let e = slopes[o as usize];
                    let tol = 1e-9 * (1.0 + v.abs());
                    assert!(e.lo - tol <= v && v <= e.hi + tol, "slope {e:?} misses {v}");
                }
            }
        }
    }
}

#[test]
fn hull_holds_both() {
    let h = Interval::new(0.0, 5.0).hull(Interval::new(1.0, 2.0));
    assert_eq!(h, Interval::new(0.0, 5.0));
    let h = Interval::new(1.0, 2.0).hull(Interval::new(-3.0, 0.5));
    assert_eq!(h, Interval::new(-3.0, 2.0));
}

#[test]
fn dead_perturbations_drop_out() {
    let mut f = FreeForm::new(Quadric::sphere(DVec3::ZERO, 0.5));
    f.perturbations.push(Perturbation {
        quadric: Quadric::sphere(DVec3::new(0.9, 0.0, 0.0), 0.05),
        form_factor: 1e6,
    });
    f.perturbations.push(Perturbation {
        quadric: Quadric::sphere(DVec3::new(-0.5, 0.0, 0.0), 0.1),
        form_factor: 1e4,
    });
    let s = FlatScene::lower(&Scene::new("d", vec![Object::new(f)])).unwrap();
    let cell = Cell {
        center: DVec3::new(-0.5, 0.0, 0.0),
        half: DVec3::splat(0.05),
    };
    let (mut out, mut objs, mut c) = (Vec::new(), Vec::new(), Counters::default());
    enclose_objects::<TaylorMethod>(&s, &cell, &[0, 1], &mut out, &mut objs, &mut c);
    assert_eq!(out, vec![1]);
    assert_eq!(c.terms, 3);
}

/// The Taylor bound of a constant quadric (a molecule's base, also negated, coefficients of
/// either zero sign) is the expansion's, bit for bit, over random cells.
#[test]
fn constant_taylor_bound_is_the_expansion() {
    let mut g = Rng(47);
    for case in 0..20_000 {
        let k = match case % 4 {
            0 => -0.05,
            1 => g.range(-3.0, 3.0),
            2 => 0.0,
            _ => -0.0,
        };
        let mut q = Quadric::constant(k);
        if case % 3 == 0 {
            q = q.scaled(-1.0);
        }
        if case % 5 == 0 {
            q.c[(case / 5) % coef::C] = -0.0;
        }
        let cell = g.cell();
        let (a, b) = (
            quadric_taylor(&q, &cell),
            quadric::taylor_expansion(&q, &cell),
        );
        assert!(
            a.lo.to_bits() == b.lo.to_bits() && a.hi.to_bits() == b.hi.to_bits(),
            "{q:?} over {cell:?}: {a:?} vs {b:?}"
        );
    }
}
