//! The first pass of the perspective cells' slope (`crate::tile::pslope`) over a cell's
//! sphere-shaped terms, four terms at a time with AVX2 or eight with AVX-512, read from the
//! tile's columns ([`SphereCols`]): each lane does the scalar pass's operations on its term,
//! and the terms' slopes and deviations are then added one after the other in the list's
//! order, as the scalar pass adds them, so the sums are the same bits at every width.

use fbs_core::bound::Interval;

use super::lanes::MAX_LANES;
use super::v4::V4;
use super::v8::V8;
use super::wide::Wide;
use crate::enclose::spheres::{SphereCols, F, K, M, ROOT_K, W};
use crate::enclose::width::ColWidth;

/// What every term's slope along the centre direction `a` of a cell's fan of rays takes from
/// the cell (`crate::tile::pslope`'s names): its centre `c` and half-sizes `h`, `a`, its unit
/// vector and length, the range `±hza` of `(X - c)·a`, the cell's half-diagonal, the radii
/// `rad` of the directions about `a`, and the relative slack on bounds formed from rounded
/// operations.
pub(crate) struct Fan {
    pub c: [f64; 3],
    pub h: [f64; 3],
    pub a: [f64; 3],
    pub unit_a: [f64; 3],
    pub norm_a: f64,
    pub hza: f64,
    pub half_diag: f64,
    pub rad: [f64; 3],
    pub slack: f64,
}

/// Add to `along` and `dev` the slopes along `fan.a` and the deviation bounds of the terms
/// `cols` whose ranges over the cell (`kept`, the list's order) can be positive, with the
/// vector instructions of `width`; `false` (nothing added) for the portable width, whose
/// caller runs the scalar pass.
pub(crate) fn fan_terms(
    width: ColWidth,
    fan: &Fan,
    cols: &SphereCols,
    kept: &[(Interval, f64)],
    along: &mut Interval,
    dev: &mut f64,
) -> bool {
    assert_eq!(
        cols.len(),
        kept.len(),
        "fan_terms: columns and ranges of one list"
    );
    match width {
        // SAFETY: an `Avx512` is made only where the CPU has the features (`Avx512::detect`).
        ColWidth::Avx512(_) => unsafe { fan_avx512(fan, cols, kept, along, dev) },
        // SAFETY: an `Avx2` is made only where the CPU has AVX2 (`Avx2::detect`).
        ColWidth::Avx2(_) => unsafe { fan_avx2(fan, cols, kept, along, dev) },
        ColWidth::Portable => return false,
    }
    true
}

#[target_feature(enable = "avx2")]
fn fan_avx2(
    fan: &Fan,
    cols: &SphereCols,
    kept: &[(Interval, f64)],
    along: &mut Interval,
    dev: &mut f64,
) {
    fan_body::<V4>(fan, cols, kept, along, dev)
}

#[target_feature(enable = "avx512f,avx2")]
fn fan_avx512(
    fan: &Fan,
    cols: &SphereCols,
    kept: &[(Interval, f64)],
    along: &mut Interval,
    dev: &mut f64,
) {
    fan_body::<V8>(fan, cols, kept, along, dev)
}

/// `a.max(b)` of `f64` lane by lane (the other operand where one is NaN).
#[inline(always)]
fn max<X: Wide>(a: X, b: X) -> X {
    X::select(a.lt(b) | a.ne(a), b, a)
}

/// `a.min(b)` of `f64` lane by lane (the other operand where one is NaN).
#[inline(always)]
fn min<X: Wide>(a: X, b: X) -> X {
    X::select(b.lt(a) | a.ne(a), b, a)
}

/// One lane's term: its range over the cell, the cell's centre less its centre `m`, its
/// curvature, top value, form factor and `√k`.
struct Term<X: Wide> {
    qlo: X,
    qhi: X,
    e: [X; 3],
    k: X,
    w: X,
    f: X,
    rk: X,
}

/// [`Fan`] as lanes.
struct Geo<X: Wide> {
    c: [X; 3],
    h: [X; 3],
    a: [X; 3],
    u: [X; 3],
    rad: [X; 3],
    hza: X,
    half_diag: X,
    norm_a: X,
    shrink: X,
    inflate: X,
}

impl<X: Wide> Geo<X> {
    #[inline(always)]
    fn of(fan: &Fan) -> Self {
        let s = X::splat;
        Geo {
            c: fan.c.map(s),
            h: fan.h.map(s),
            a: fan.a.map(s),
            u: fan.unit_a.map(s),
            rad: fan.rad.map(s),
            hza: s(fan.hza),
            half_diag: s(fan.half_diag),
            norm_a: s(fan.norm_a),
            shrink: s(1.0 - fan.slack),
            inflate: s(1.0 + fan.slack),
        }
    }
}

/// The terms `j..j + X::N` of the list (`left` of them real): ranges element by element (the
/// lanes past the list get none, `q.hi = 0`, and are skipped), the rest from the columns,
/// which are padded to a multiple of 8 entries, so the loads stay inside them.
#[inline(always)]
fn load_terms<X: Wide>(
    g: &Geo<X>,
    cols: &SphereCols,
    kept: &[(Interval, f64)],
    j: usize,
    left: usize,
) -> (Term<X>, [f64; MAX_LANES], [f64; MAX_LANES]) {
    let (mut ql, mut qh) = ([0.0; MAX_LANES], [0.0; MAX_LANES]);
    for (k, (q, _)) in kept[j..j + left].iter().enumerate() {
        ql[k] = q.lo;
        qh[k] = q.hi;
    }
    let col = |k: usize| X::load(&cols.column(k)[j..]);
    let t = Term {
        qlo: X::from_lanes(&ql),
        qhi: X::from_lanes(&qh),
        e: [g.c[0] - col(M), g.c[1] - col(M + 1), g.c[2] - col(M + 2)],
        k: col(K),
        w: col(W),
        f: col(F),
        rk: col(ROOT_K),
    };
    (t, ql, qh)
}

/// `crate::tile::pslope`'s `term_slope` lane by lane: the product form `6 f k Q² ζ` narrowed
/// by the shape bound on the line maxima along `a`.
#[inline(always)]
fn term_slope<X: Wide>(g: &Geo<X>, t: &Term<X>) -> (X, X) {
    let s = X::splat;
    let zero = s(0.0);
    let (e, a, u) = (&t.e, &g.a, &g.u);
    let (k, w, f, rk) = (t.k, t.w, t.f, t.rk);
    let (hza, half_diag, norm_a, shrink, inflate) =
        (g.hza, g.half_diag, g.norm_a, g.shrink, g.inflate);
    let (qlo, qhi) = (t.qlo, t.qhi);
    // The product form 6 f k Q² ζ.
    let (l, hq) = (qlo.max0(), qhi.max0());
    let z0 = (e[0] * a[0] + e[1] * a[1] + e[2] * a[2]).neg();
    let (zlo, zhi) = (z0 - hza, z0 + hza);
    let (ll, hh) = (l * l, hq * hq);
    let dlo = X::select(zlo.lt(zero), hh, ll) * zlo;
    let dhi = X::select(zhi.gt(zero), hh, ll) * zhi;
    let cf = s(6.0) * f * k;
    let (x, y) = (cf * dlo, cf * dhi);
    let neg = cf.lt(zero);
    let (slo, shi) = (X::select(neg, y, x), X::select(neg, x, y));
    // The shape bound on the line maxima along a.
    let along_e = e[0] * u[0] + e[1] * u[1] + e[2] * u[2];
    let perp2 = (e[0] * e[0] + e[1] * e[1] + e[2] * e[2] - along_e * along_e).max0();
    let near = ((perp2.sqrt() - half_diag) * shrink).max0();
    let wl = w - k * near * near;
    // `cube_slope_bound_root(l, hq, wl, rk |a|)`.
    let rkn = rk * norm_a;
    let wm = max(wl, hq);
    let qq = min(max(s(0.8) * wm, l), hq);
    let m = s(2.0) * rkn * qq * qq * (wm - qq).max0().sqrt();
    let m = m * s(1.0 + 1e-9) + s(f64::MIN_POSITIVE);
    // `narrow_symmetric(d, 3 |f| m (1 + slack))`.
    let big = s(3.0) * f.abs() * m * inflate;
    let (nlo, nhi) = (max(slo, big.neg()), min(shi, big));
    let ok = nlo.le(nhi);
    let (rlo, rhi) = (X::select(ok, nlo, slo), X::select(ok, nhi, shi));
    (rlo, rhi)
}

/// [`fan_terms`]'s loop: per term `crate::tile::pslope`'s `term_slope` and the deviation
/// bound `6 |f| k q.hi² Σ rad_i (|e_i| + h_i)`, the same operations in the same order.
#[inline(always)]
fn fan_body<X: Wide>(
    fan: &Fan,
    cols: &SphereCols,
    kept: &[(Interval, f64)],
    along: &mut Interval,
    dev: &mut f64,
) {
    let s = X::splat;
    let g = Geo::<X>::of(fan);
    let n = kept.len();
    let mut j = 0;
    while j < n {
        let left = (n - j).min(X::N);
        let (t, _, qh) = load_terms(&g, cols, kept, j, left);
        let (rlo, rhi) = term_slope(&g, &t);
        // |∂_i f Q³| = 3 |f| Q² 2k |X_i - m_i|.
        let (e, h, rad) = (&t.e, &g.h, &g.rad);
        let gd = s(6.0) * t.f.abs() * t.k * t.qhi * t.qhi;
        let dv = gd
            * (rad[0] * (e[0].abs() + h[0])
                + rad[1] * (e[1].abs() + h[1])
                + rad[2] * (e[2].abs() + h[2]));
        let (rlo, rhi, dv) = (rlo.to_lanes(), rhi.to_lanes(), dv.to_lanes());
        for k in 0..left {
            if qh[k] > 0.0 {
                along.lo += rlo[k];
                along.hi += rhi[k];
                *dev += dv[k];
            }
        }
        j += X::N;
    }
}

/// The first-order form of the summed slopes along `a` (`crate::tile::pslope`'s `AlongSum`):
/// the slope `c0` and its gradient `g` at the cell's centre, and the bound `rest` of what
/// they leave out.
pub(crate) struct FanSum {
    pub c0: f64,
    pub g: [f64; 3],
    pub rest: Interval,
}

/// Add to `sum` the terms `cols` whose ranges `kept` can be positive (the list's order), as
/// `AlongSum` adds them one by one: a term positive over the cell by its linear part about
/// the centre and the bound on the rest (`d2` the cell's squared half-diagonal), another by
/// its own slope; `false` (nothing added) for the portable width.
pub(crate) fn fan_sum(
    width: ColWidth,
    fan: &Fan,
    d2: f64,
    cols: &SphereCols,
    kept: &[(Interval, f64)],
    sum: &mut FanSum,
) -> bool {
    assert_eq!(
        cols.len(),
        kept.len(),
        "fan_sum: columns and ranges of one list"
    );
    match width {
        // SAFETY: an `Avx512` is made only where the CPU has the features (`Avx512::detect`).
        ColWidth::Avx512(_) => unsafe { sum_avx512(fan, d2, cols, kept, sum) },
        // SAFETY: an `Avx2` is made only where the CPU has AVX2 (`Avx2::detect`).
        ColWidth::Avx2(_) => unsafe { sum_avx2(fan, d2, cols, kept, sum) },
        ColWidth::Portable => return false,
    }
    true
}

#[target_feature(enable = "avx2")]
fn sum_avx2(fan: &Fan, d2: f64, cols: &SphereCols, kept: &[(Interval, f64)], sum: &mut FanSum) {
    sum_body::<V4>(fan, d2, cols, kept, sum)
}

#[target_feature(enable = "avx512f,avx2")]
fn sum_avx512(fan: &Fan, d2: f64, cols: &SphereCols, kept: &[(Interval, f64)], sum: &mut FanSum) {
    sum_body::<V8>(fan, d2, cols, kept, sum)
}

/// [`fan_sum`]'s loop: `AlongSum::add_isotropic` (with `isotropic_slope_rest`) where the range
/// is positive, `term_slope` where it straddles zero, lane by lane in their operations' order;
/// then each term's parts added to the sums in the list's order.
#[inline(always)]
fn sum_body<X: Wide>(
    fan: &Fan,
    d2: f64,
    cols: &SphereCols,
    kept: &[(Interval, f64)],
    sum: &mut FanSum,
) {
    let s = X::splat;
    let zero = s(0.0);
    let g = Geo::<X>::of(fan);
    let d2 = s(d2);
    let n = kept.len();
    let mut j = 0;
    while j < n {
        let left = (n - j).min(X::N);
        let (t, ql, qh) = load_terms(&g, cols, kept, j, left);
        let (tlo, thi) = term_slope(&g, &t);
        let (e, a, k) = (&t.e, &g.a, t.k);
        let z0 = (e[0] * a[0] + e[1] * a[1] + e[2] * a[2]).neg();
        let q0 = t.w - k * (e[0] * e[0] + e[1] * e[1] + e[2] * e[2]);
        let c = s(6.0) * t.f * k;
        // isotropic_slope_rest(k, q0, z0, hza, d2, q).
        let hz = g.hza;
        let (ul, uh) = (t.qlo - q0, t.qhi - q0);
        let (zlo, zhi) = (z0 - hz, z0 + hz);
        let (ula, uha) = (ul.abs(), uh.abs());
        let um = max(ula, uha);
        let mn = min(ula, uha);
        let u2lo = X::select(ul.le(zero) & uh.ge(zero), zero, mn * mn);
        let u2hi = um * um;
        let t1 = s(-2.0) * q0 * z0 * k;
        let (alo, ahi) = (min(t1, zero) * d2, max(t1, zero) * d2);
        let (blo, bhi) = (s(-2.0) * q0 * um * hz, s(2.0) * q0 * um * hz);
        let (pa, pb, pc, pd) = (u2lo * zlo, u2lo * zhi, u2hi * zlo, u2hi * zhi);
        let clo = min(min(min(pa, pb), pc), pd);
        let chi = max(max(max(pa, pb), pc), pd);
        let (rlo, rhi) = (alo + blo + clo, ahi + bhi + chi);
        // .scale(c).
        let (x, y) = (c * rlo, c * rhi);
        let neg = c.lt(zero);
        let (rlo, rhi) = (X::select(neg, y, x), X::select(neg, x, y));
        let c0 = c * q0 * q0 * z0;
        // ∇Q = -2k e.
        let m = s(-4.0) * c * q0 * z0 * k;
        let cq = c * q0 * q0;
        let gi: [X; 3] = std::array::from_fn(|i| m * e[i] - cq * a[i]);
        let (tlo, thi) = (tlo.to_lanes(), thi.to_lanes());
        let (rlo, rhi, c0) = (rlo.to_lanes(), rhi.to_lanes(), c0.to_lanes());
        let gi = gi.map(X::to_lanes);
        for k in 0..left {
            if qh[k] <= 0.0 {
                continue;
            }
            if ql[k] > 0.0 {
                sum.rest.lo += rlo[k];
                sum.rest.hi += rhi[k];
                sum.c0 += c0[k];
                for (g, gi) in sum.g.iter_mut().zip(&gi) {
                    *g += gi[k];
                }
            } else {
                sum.rest.lo += tlo[k];
                sum.rest.hi += thi[k];
            }
        }
        j += X::N;
    }
}
