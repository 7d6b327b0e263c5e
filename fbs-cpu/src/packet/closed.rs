//! The closed-form packets: no perturbation active, so each ray's first point with F >= 0 is
//! the first root of the base quadric's quadratic ([`crate::roots::first_nonnegative`], lane
//! by lane).

use super::hits::{finish, shade};
use super::lanes::{Packet, Resolved, Shared, MAX_LANES};
use super::terms::{along, lanes, ray_lanes, Along, PV};
use super::v4::V4;
use super::v8::V8;
use super::wide::Wide;

/// [`crate::roots::first_nonnegative`] lane by lane: the hit mask and root; lanes where the
/// quadratic is degenerate (linear) are flagged for the scalar function.
#[inline(always)]
pub(super) fn first_nonnegative<W: Wide>(t: &Along<W>, p: &PV<W>) -> (W::M, W, W::M) {
    let zero = W::splat(0.0);
    let (a, b, c, t0, t1) = (t.a, t.b, t.c, p.s0, p.s1);
    let inside = ((a * t0 + b) * t0 + c).ge(zero);
    // scale = max(|a|, |b|, |c|) (no NaN here: the inputs are finite).
    let (aa, ab, ac) = (a.abs(), b.abs(), c.abs());
    let m = W::select(ab.gt(aa), ab, aa);
    let scale = W::select(ac.gt(m), ac, m);
    let linear = !inside & aa.le(W::splat(1e-14) * scale);
    let disc = b * b - W::splat(4.0) * a * c;
    let sq = disc.sqrt();
    let q = W::splat(-0.5) * (b + W::select(b.ge(zero), sq, sq.neg()));
    let nz = q.ne(zero);
    let r0 = W::select(nz, q / a, zero);
    let r1 = W::select(nz, c / q, zero);
    let swap = r0.gt(r1);
    let lo = W::select(swap, r1, r0);
    let hi = W::select(swap, r0, r1);
    let after_lo = lo.gt(t0);
    let r = W::select(after_lo, lo, hi);
    let found = disc.ge(zero) & (after_lo | hi.gt(t0)) & r.le(t1);
    // The root is after t0, so `root.max(t0)` is the root.
    (inside | found, W::select(inside, t0, r), linear)
}

/// The closed-form solve: no perturbation active (`shared.perts` empty).
#[inline(always)]
pub(super) fn plain_body<W: Wide, const P: bool>(shared: &Shared, p: &Packet, out: &mut Resolved) {
    let pv = lanes::<W, P>(shared, p);
    let rl = ray_lanes::<W, P>(shared, p);
    let terms = along(shared.base, &pv, P.then(|| (&rl.d, &shared.eye[0])));
    let (mut hit, mut t, linear) = first_nonnegative(&terms, &pv);
    let linear = W::bits(linear);
    if linear != 0 {
        let (a, b, c) = (terms.a.to_lanes(), terms.b.to_lanes(), terms.c.to_lanes());
        let (s0, s1) = if P {
            (pv.s0.to_lanes(), pv.s1.to_lanes())
        } else {
            ([p.s0; MAX_LANES], [p.s1; MAX_LANES])
        };
        let mut h = W::bits(hit);
        let mut ts = t.to_lanes();
        for k in 0..W::N {
            if linear >> k & 1 == 1 {
                match crate::roots::first_nonnegative(a[k], b[k], c[k], s0[k], s1[k]) {
                    Some(r) => {
                        h |= 1 << k;
                        ts[k] = r;
                    }
                    None => h &= !(1 << k),
                }
            }
        }
        hit = W::from_bits(h);
        t = W::from_lanes(&ts);
    }
    let nl = finish(shared, &pv, &rl, hit, t, out);
    if P {
        // The view differs per ray: the hits are shaded where they are written.
        return;
    }
    // Closed-form packets are mostly hits: shaded here.
    let albedo = shared.albedo.map(W::splat);
    shade(shared.shader, &albedo, &nl, &mut out.rgba);
}

#[target_feature(enable = "avx2")]
pub(super) fn plain_avx2<const P: bool>(shared: &Shared, p: &Packet, out: &mut Resolved) {
    plain_body::<V4, P>(shared, p, out)
}

#[target_feature(enable = "avx512f,avx2")]
pub(super) fn plain_avx512<const P: bool>(shared: &Shared, p: &Packet, out: &mut Resolved) {
    plain_body::<V8, P>(shared, p, out)
}
