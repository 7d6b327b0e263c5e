//! The hit records and colours of a packet's lanes ([`crate::hit::hit_at`] and
//! [`crate::shade::Shader::rgba`], lane by lane), and the queue that shades the hits of any
//! path in full packets.

use fbs_core::shade::{AMBIENT, SPECULAR};

use super::lanes::{Resolved, Shared, L, MAX_LANES};
use super::terms::{q_eval, q_grad, RayLanes, PV};
use super::v4::V4;
use super::v8::V8;
use super::wide::Wide;
use super::width::{Kind, Simd};
use crate::frame::FrameWriter;
use crate::shade::{powi_shininess, Shader};

/// Hits waiting for their colour: the shading runs over full packets of hits (any path's,
/// in any order) instead of over each solve's packet, whose lanes are often half empty (rays
/// without a hit in the cell's depth range). Each lane's colour is the scalar shader's, bit
/// for bit, so the frames do not depend on the grouping. Under the perspective camera (a
/// shader without fixed half-vectors) each hit keeps its ray's direction, and the lights'
/// half-vectors are formed per lane.
pub(crate) struct ShadeQueue {
    n: usize,
    cap: usize,
    simd: Simd,
    /// The view differs per ray (the perspective camera).
    per_ray: bool,
    fi: [usize; MAX_LANES],
    normal: [L; 3],
    albedo: [L; 3],
    dir: [L; 3],
}

impl ShadeQueue {
    /// An empty queue for packets of `simd`, for `shader`'s view.
    pub fn new(simd: Simd, shader: &Shader) -> Self {
        ShadeQueue {
            n: 0,
            cap: simd.lanes(),
            simd,
            per_ray: !shader.fixed(),
            fi: [0; MAX_LANES],
            normal: [[0.0; MAX_LANES]; 3],
            albedo: [[0.0; MAX_LANES]; 3],
            dir: [[0.0; MAX_LANES]; 3],
        }
    }

    /// Whether the hits' ray directions are used (the view differs per ray).
    #[inline]
    pub fn per_ray(&self) -> bool {
        self.per_ray
    }

    /// Queue frame pixel `fi` (its depth and normal already written) with its unit normal,
    /// albedo and ray direction; a full queue is shaded into `out` first.
    #[inline]
    pub fn push(
        &mut self,
        fi: usize,
        normal: [f64; 3],
        albedo: [f64; 3],
        dir: [f64; 3],
        shader: &Shader,
        out: &FrameWriter,
    ) {
        let k = self.n;
        self.fi[k] = fi;
        for j in 0..3 {
            self.normal[j][k] = normal[j];
            self.albedo[j][k] = albedo[j];
        }
        if self.per_ray {
            for (col, d) in self.dir.iter_mut().zip(dir) {
                col[k] = d;
            }
        }
        self.n += 1;
        if self.n == self.cap {
            self.flush(shader, out);
        }
    }

    /// Shade the queued pixels and write their colours.
    pub fn flush(&mut self, shader: &Shader, out: &FrameWriter) {
        if self.n == 0 {
            return;
        }
        debug_assert_eq!(shader.fixed(), !self.per_ray);
        for k in self.n..MAX_LANES {
            for j in 0..3 {
                self.normal[j][k] = self.normal[j][0];
                self.albedo[j][k] = self.albedo[j][0];
            }
        }
        if self.per_ray {
            for k in self.n..MAX_LANES {
                for j in 0..3 {
                    self.dir[j][k] = self.dir[j][0];
                }
            }
        }
        let mut rgba = [[0u8; 4]; MAX_LANES];
        let dir = self.per_ray.then_some(&self.dir);
        // SAFETY: a `Simd` is made only for a width the CPU runs (`Simd::new`).
        unsafe {
            match self.simd.kind() {
                Kind::Avx512 => shade_avx512(shader, &self.normal, &self.albedo, dir, &mut rgba),
                Kind::Avx2 => shade_avx2(shader, &self.normal, &self.albedo, dir, &mut rgba),
            }
        }
        for (&fi, &c) in self.fi.iter().zip(&rgba).take(self.n) {
            out.color(fi, c);
        }
        self.n = 0;
    }
}

/// [`shade`] of lanes given as columns (`dir`: the rays' directions where the view differs per
/// ray, [`shade_per_ray`]).
#[inline(always)]
pub(super) fn shade_columns<W: Wide>(
    shader: &Shader,
    n: &[L; 3],
    albedo: &[L; 3],
    dir: Option<&[L; 3]>,
    out: &mut [[u8; 4]; MAX_LANES],
) {
    let n = n.each_ref().map(W::from_lanes);
    let a = albedo.each_ref().map(W::from_lanes);
    match dir {
        None => shade(shader, &a, &n, out),
        Some(d) => shade_per_ray(shader, &a, &n, &d.each_ref().map(W::from_lanes), out),
    }
}

#[target_feature(enable = "avx2")]
pub(super) fn shade_avx2(
    shader: &Shader,
    n: &[L; 3],
    albedo: &[L; 3],
    dir: Option<&[L; 3]>,
    out: &mut [[u8; 4]; MAX_LANES],
) {
    shade_columns::<V4>(shader, n, albedo, dir, out)
}

#[target_feature(enable = "avx512f,avx2")]
pub(super) fn shade_avx512(
    shader: &Shader,
    n: &[L; 3],
    albedo: &[L; 3],
    dir: Option<&[L; 3]>,
    out: &mut [[u8; 4]; MAX_LANES],
) {
    shade_columns::<V8>(shader, n, albedo, dir, out)
}

/// [`fbs_core::paint::Paint`]'s running blend, lane by lane: the weights' sum and the
/// weighted colours.
struct Blend<W: Wide> {
    weight: W,
    rgb: [W; 3],
}

impl<W: Wide> Blend<W> {
    /// `Paint::add`: a term of value `value` and colour `c`, where the value is positive and
    /// finite.
    #[inline(always)]
    fn add(&mut self, take: W::M, value: W, c: [f64; 3]) {
        let take = take & value.gt(W::splat(0.0)) & value.lt(W::splat(f64::INFINITY));
        self.weight = W::select(take, self.weight + value, self.weight);
        for (a, c) in self.rgb.iter_mut().zip(c) {
            *a = W::select(take, *a + value * W::splat(c), *a);
        }
    }

    /// `Paint::albedo` into `out` (and returned): the blend, or `fallback` where no term is
    /// positive.
    #[inline(always)]
    fn albedo(&self, fallback: [f64; 3], out: &mut [L; 3]) -> [W; 3] {
        let ok = self.weight.gt(W::splat(0.0)) & self.weight.lt(W::splat(f64::INFINITY));
        let k = W::splat(1.0) / self.weight;
        let mut a = [k; 3];
        for j in 0..3 {
            a[j] = W::select(ok, self.rgb[j] * k, W::splat(fallback[j]));
            out[j] = a[j].to_lanes();
        }
        a
    }
}

/// Hit records of the lanes at depths `t` ([`crate::hit::hit_at`]): the normal of the base
/// quadric plus the surface's perturbations that are positive at the hit, or the entry face's
/// normal at the entry; with per-term colours ([`Shared::paint`]) the albedo of
/// [`fbs_core::paint`] from the same values of the terms (the scalar blend's operations, in
/// its order). Where at least half the lanes hit under the fixed (orthographic) view the
/// colours are formed here too ([`Resolved::shaded`]; under the perspective camera by
/// [`finish_p`]); the other hits take theirs from a [`ShadeQueue`].
#[inline(always)]
pub(super) fn finish<W: Wide>(
    shared: &Shared,
    p: &PV<W>,
    r: &RayLanes<W>,
    hit: W::M,
    t: W,
    out: &mut Resolved,
) -> [W; 3] {
    record::<W, false, false>(shared, p, r, hit, t, out)
}

/// [`finish`] of the monotone and searched packets, `P` their camera's (as their kernels'):
/// under the perspective camera (`P = true`) the hits of a packet of which at least half the
/// lanes hit shaded here too, each lane on its own ray's view ([`shade_per_ray`], the
/// queue's operations on the directions it would take, so the same colours).
#[inline(always)]
pub(super) fn finish_p<W: Wide, const P: bool>(
    shared: &Shared,
    p: &PV<W>,
    r: &RayLanes<W>,
    hit: W::M,
    t: W,
    out: &mut Resolved,
) -> [W; 3] {
    record::<W, P, true>(shared, p, r, hit, t, out)
}

/// [`finish_p`]; `C`: whether the base may be constant (a molecule's, in the monotone and
/// searched packets; the closed-form packets' base is a quadric with a surface of its own).
#[inline(always)]
fn record<W: Wide, const P: bool, const C: bool>(
    shared: &Shared,
    p: &PV<W>,
    r: &RayLanes<W>,
    hit: W::M,
    t: W,
    out: &mut Resolved,
) -> [W; 3] {
    let zero = W::splat(0.0);
    let px = p.x + t * r.d[0];
    let py = p.y + t * r.d[1];
    let pz = p.z + t * r.d[2];
    let mut g = q_grad(shared.base, px, py, pz);
    let mut blend = Blend {
        weight: zero,
        rgb: [zero; 3],
    };
    let every = zero.le(zero);
    // A constant base that is not positive (a molecule's `-c`: every coefficient but the
    // constant one zero) adds nothing to the blend (`Paint::add` takes positive values only;
    // each product of its value is ±0 at a finite point, NaN at another): left out.
    let c = &shared.base.c;
    if shared.paint.is_some() && (!C || c[9] > 0.0 || c[..9].iter().any(|&c| c != 0.0)) {
        blend.add(every, q_eval(shared.base, px, py, pz), shared.albedo);
    }
    for pt in shared.perts {
        let (v, h) = match &pt.iso {
            Some(s) => {
                let d = [
                    px - W::splat(s.m[0]),
                    py - W::splat(s.m[1]),
                    pz - W::splat(s.m[2]),
                ];
                let m2k = W::splat(-2.0 * s.k);
                (
                    W::splat(s.w) - W::splat(s.k) * (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]),
                    [m2k * d[0], m2k * d[1], m2k * d[2]],
                )
            }
            None => (q_eval(&pt.q, px, py, pz), q_grad(&pt.q, px, py, pz)),
        };
        let pos = v.gt(zero);
        // A term positive in no lane adds nothing to any lane's normal or colour (every
        // select below keeps the sum): left out, the same values.
        if W::bits(pos) == 0 {
            continue;
        }
        let k = W::splat(3.0 * pt.f) * v * v;
        for j in 0..3 {
            g[j] = W::select(pos, g[j] + k * h[j], g[j]);
        }
        if let Some(colors) = &shared.paint {
            // `Paint::add_q`: f Q³ where Q > 0.
            let value = W::splat(pt.f) * v * v * v;
            blend.add(pos, value, colors.color(pt).to_array());
        }
    }
    let albedo = if shared.paint.is_some() {
        blend.albedo(shared.albedo, &mut out.albedo)
    } else {
        shared.albedo.map(W::splat)
    };
    let len = (g[0] * g[0] + g[1] * g[1] + g[2] * g[2]).sqrt();
    let ok = len.gt(zero) & len.lt(W::splat(f64::INFINITY));
    let entry = t.le(r.tmin);
    let k = W::splat(-1.0) / len;
    let mut nl = [zero; 3];
    for j in 0..3 {
        let nv = g[j] * k;
        let fallback = W::select(entry, r.entry[j], r.d[j].neg());
        nl[j] = W::select(ok & !entry, nv, fallback);
        out.n[j] = nl[j].to_lanes();
    }
    out.hit = W::bits(hit);
    out.t = t.to_lanes();
    // At least half the lanes hit under the fixed view: the colours here, from the packet's
    // own registers (the queue's operations on these lanes, so the same colours); a packet of
    // fewer hits costs less through the queue, which shades full packets only.
    let half = 2 * out.hit.count_ones() as usize >= W::N;
    if P {
        debug_assert!(shared.rays.is_some() && !shared.shader.fixed());
        out.shaded = half;
        if half {
            shade_per_ray(shared.shader, &albedo, &nl, &r.d, &mut out.rgba);
        }
        return nl;
    }
    out.shaded = shared.rays.is_none() && shared.shader.fixed() && half;
    if out.shaded {
        shade(shared.shader, &albedo, &nl, &mut out.rgba);
    }
    nl
}

/// [`crate::shade::Shader::rgba`] of the lanes' normals under the fixed orthographic view: the
/// operations of the scalar shader, lane by lane, and the sRGB table by gathers.
#[inline(always)]
pub(super) fn shade<W: Wide>(
    shader: &Shader,
    albedo: &[W; 3],
    n: &[W; 3],
    out: &mut [[u8; 4]; MAX_LANES],
) {
    debug_assert!(shader.fixed());
    let zero = W::splat(0.0);
    let mut diffuse = W::splat(AMBIENT);
    let mut spec = zero;
    for l in shader.lamps() {
        let d = l.direction.map(W::splat);
        let i = W::splat(l.intensity);
        let ndl = n[0] * d[0] + n[1] * d[1] + n[2] * d[2];
        let lit = ndl.gt(zero);
        diffuse = W::select(lit, diffuse + i * ndl, diffuse);
        if let Some(h) = l.half {
            let h = h.map(W::splat);
            let ndh = (n[0] * h[0] + n[1] * h[1] + n[2] * h[2]).max0();
            let s = spec + W::splat(l.intensity * SPECULAR) * powi_shininess(ndh, W::splat(1.0));
            spec = W::select(lit, s, spec);
        }
    }
    write_rgba(shader, albedo, diffuse, spec, out);
}

/// [`crate::shade::Shader::rgba`] of the lanes' normals on rays of directions `dir` (the view
/// `-dir` differs per ray: each light's half-vector `unit(l + view)` formed lane by lane, where
/// it exists: a positive, finite length, as `fbs_core::unit`).
#[inline(always)]
pub(super) fn shade_per_ray<W: Wide>(
    shader: &Shader,
    albedo: &[W; 3],
    n: &[W; 3],
    dir: &[W; 3],
    out: &mut [[u8; 4]; MAX_LANES],
) {
    debug_assert!(!shader.fixed());
    let zero = W::splat(0.0);
    let mut diffuse = W::splat(AMBIENT);
    let mut spec = zero;
    for l in shader.lamps() {
        let d = l.direction.map(W::splat);
        let i = W::splat(l.intensity);
        let ndl = n[0] * d[0] + n[1] * d[1] + n[2] * d[2];
        let lit = ndl.gt(zero);
        diffuse = W::select(lit, diffuse + i * ndl, diffuse);
        let s = [
            d[0] + dir[0].neg(),
            d[1] + dir[1].neg(),
            d[2] + dir[2].neg(),
        ];
        let len = (s[0] * s[0] + s[1] * s[1] + s[2] * s[2]).sqrt();
        let has = lit & len.gt(zero) & len.lt(W::splat(f64::INFINITY));
        let h = [s[0] / len, s[1] / len, s[2] / len];
        let ndh = (n[0] * h[0] + n[1] * h[1] + n[2] * h[2]).max0();
        let s = spec + W::splat(l.intensity * SPECULAR) * powi_shininess(ndh, W::splat(1.0));
        spec = W::select(has, s, spec);
    }
    write_rgba(shader, albedo, diffuse, spec, out);
}

/// The colours `albedo · diffuse + spec` through the sRGB table (which clamps them as
/// `to_rgba8` does).
#[inline(always)]
fn write_rgba<W: Wide>(
    shader: &Shader,
    albedo: &[W; 3],
    diffuse: W,
    spec: W,
    out: &mut [[u8; 4]; MAX_LANES],
) {
    let c = [
        albedo[0] * diffuse + spec,
        albedo[1] * diffuse + spec,
        albedo[2] * diffuse + spec,
    ];
    *out = W::rgba8(c, shader.srgb_table());
}

#[cfg(test)]
mod tests {
    use super::*;
    use fbs_core::builtin::SplitMix64;
    use fbs_core::shade::{srgb_to_linear, to_srgb8};

    /// Values around everything the sRGB table tells apart: both sides of every step and of
    /// every bucket's low end, the clamps, NaN and the infinities, and random values.
    fn values() -> Vec<f64> {
        let mut v = vec![
            f64::NAN,
            -f64::NAN,
            -0.0,
            0.0,
            5e-324,
            f64::MIN_POSITIVE,
            1e-300,
            1.0,
            1.0f64.next_down(),
            1.0f64.next_up(),
            2.0,
            -1.0,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::MAX,
        ];
        for k in 0..255 {
            let s = srgb_to_linear((k as f64 + 0.5) / 255.0);
            v.extend([s, s.next_down(), s.next_up()]);
        }
        for b in 0..=crate::shade::SRGB_ENTRIES as u64 {
            let lo = f64::from_bits(
                crate::shade::SRGB_LOW_BITS + (b << crate::shade::SRGB_BUCKET_SHIFT),
            );
            v.extend([lo, lo.next_down(), lo.next_up()]);
        }
        let mut g = SplitMix64(5);
        v.extend((0..100_000).map(|_| g.range(-0.1, 1.1)));
        v
    }

    /// The lanes' colours of `values` (as red, green and blue in turn) against `to_srgb8`.
    #[inline(always)]
    fn check<W: Wide>(table: &crate::shade::SrgbTable, values: &[f64]) {
        let n = values.len();
        for i in (0..n).step_by(W::N) {
            let mut c = [[0.0; MAX_LANES]; 3];
            for k in 0..W::N {
                for (j, cj) in c.iter_mut().enumerate() {
                    cj[k] = values[(i + k + 7 * j) % n];
                }
            }
            let got = W::rgba8(c.each_ref().map(W::from_lanes), table);
            for k in 0..W::N {
                let want = c.map(|cj| to_srgb8(cj[k]));
                assert_eq!(
                    got[k],
                    [want[0], want[1], want[2], 255],
                    "{:?}",
                    c.map(|cj| cj[k])
                );
            }
        }
    }

    #[target_feature(enable = "avx2")]
    fn check_avx2(table: &crate::shade::SrgbTable, values: &[f64]) {
        check::<V4>(table, values)
    }

    #[target_feature(enable = "avx512f,avx2")]
    fn check_avx512(table: &crate::shade::SrgbTable, values: &[f64]) {
        check::<V8>(table, values)
    }

    /// Per-term colours on a constant base (a molecule's `-c`, whose value the blend leaves
    /// out) and on a ball whose constant coefficient is negative too but whose value is
    /// positive at the hits in a dent (the blend takes it there): every packet width gives the
    /// scalar path's colours, depths and normals bit for bit.
    #[test]
    fn constant_bases_blend_as_the_scalar_path() {
        use crate::{CpuCaster, Packets};
        use fbs_core::glam::DVec3;
        use fbs_core::{
            FlatScene, FreeForm, Object, Perturbation, Quadric, RayCaster, Scene, View,
        };
        let widths: Vec<Packets> = [Packets::Off, Packets::Avx2, Packets::Avx512]
            .into_iter()
            .filter(|&w| w <= Packets::best())
            .collect();
        let atoms = [
            (
                DVec3::new(-0.3, 0.0, 0.0),
                0.45,
                500.0,
                DVec3::new(0.9, 0.2, 0.1),
            ),
            (
                DVec3::new(0.25, 0.1, 0.05),
                0.45,
                500.0,
                DVec3::new(0.1, 0.3, 0.9),
            ),
            (
                DVec3::new(0.0, -0.3, 0.1),
                0.45,
                500.0,
                DVec3::new(0.2, 0.8, 0.3),
            ),
            (
                DVec3::new(0.55, 0.3, 0.45),
                0.2,
                -2e4,
                DVec3::new(0.9, 0.9, 0.1),
            ),
        ];
        let ball = Quadric::sphere(DVec3::new(0.6, 0.3, 0.0), 0.5);
        assert!(ball.c[9] < 0.0);
        for base in [Quadric::constant(-0.5), ball] {
            let mut form = FreeForm::new(base);
            for &(m, r, f, _) in &atoms {
                form.perturbations.push(Perturbation {
                    quadric: Quadric::sphere(m, r),
                    form_factor: f,
                });
            }
            form.colors = Some(atoms.iter().map(|a| a.3).collect());
            let mut o = Object::new(form);
            o.color = DVec3::new(0.7, 0.6, 0.5);
            let flat = FlatScene::lower(&Scene::new("atoms", vec![o])).unwrap();
            let view = View::new(96, 80);
            let mut first: Option<fbs_core::Frame> = None;
            for &w in &widths {
                let mut cpu = CpuCaster::new(Some(1)).unwrap();
                cpu.set_packets(w);
                let f = cpu.render(&flat, &view).unwrap();
                let name = format!("base {:?}, {w:?}", base.c);
                assert!(
                    f.stats.hit_pixels > 1000,
                    "{name}: {} hits",
                    f.stats.hit_pixels
                );
                if let Some(b) = &first {
                    let differ = |same: &dyn Fn(usize) -> bool| {
                        (0..f.rgba.len()).filter(|&i| !same(i)).count()
                    };
                    let depth = differ(&|i| f.depth[i].to_bits() == b.depth[i].to_bits());
                    let colours = differ(&|i| f.rgba[i] == b.rgba[i]);
                    let normals = differ(&|i| {
                        f.normals[i].map(f32::to_bits) == b.normals[i].map(f32::to_bits)
                    });
                    assert_eq!(
                        (depth, colours, normals),
                        (0, 0, 0),
                        "{name}: pixels of other depths, colours, normals"
                    );
                }
                first = Some(f);
            }
        }
    }

    #[test]
    fn packet_srgb_is_to_srgb8() {
        use std::arch::is_x86_feature_detected as has;
        let shader = Shader::new(&[], Some(fbs_core::glam::DVec3::Z));
        let v = values();
        if has!("avx2") {
            // SAFETY: the CPU has AVX2.
            unsafe { check_avx2(shader.srgb_table(), &v) };
        }
        if has!("avx512f") && has!("avx2") {
            // SAFETY: the CPU has AVX-512F and AVX2.
            unsafe { check_avx512(shader.srgb_table(), &v) };
        }
    }
}
