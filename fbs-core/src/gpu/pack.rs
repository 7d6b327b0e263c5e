//! The buffers of the kernel: `#[repr(C)]` mirrors of the WGSL structs in `layout.wgsl`, the
//! packing of a [`FlatScene`] and a [`View`] into them, and the decoding of the output.
//!
//! Everything is packed into little-endian 32-bit words by hand (no `unsafe`, no GPU crate).
//! Each struct states its field offsets ([`GpuObject::LAYOUT`], ...) with `offset_of!`; a test
//! here checks that `to_words` puts every field at its offset, and `fbs-wgpu`'s tests check the
//! offsets and sizes against naga's layout of the WGSL structs.
//!
//! Coordinates are converted from f64 to f32 here. To keep f32 evaluation accurate, every
//! quadric is re-expanded about a *pivot* (its centre where it has one, see [`pivot`]): the
//! kernel evaluates `q'(X - p)` with `q'(Y) = q(Y + p)` computed exactly in f64. A small
//! perturbing sphere far from the origin then has a constant term `ρ²` instead of the
//! difference of two numbers of size `|c|²`, which f32 could not resolve.

use std::mem::{offset_of, size_of};

use super::{
    CLOSED_OBJECTS, COARSE_HEADER, COARSE_LIST_MAX, COARSE_X, COARSE_Y, FLAG_COARSE_OVERFLOW,
    FLAG_TILE_OVERFLOW, GROUP_CELLS, GROUP_FLAGS, GROUP_HITS, GROUP_TERMS, GROUP_WORDS,
    LOOP_CHECK_TRIPS, MAX_LIGHTS, MAX_OBJECTS, MAX_PROGRAM_STACK, OP_DIFF, OP_INTERSECT, OP_PUSH,
    OP_UNION, PROJ_ORTHOGRAPHIC, PROJ_PERSPECTIVE, WORKGROUP_X, WORKGROUP_Y,
};
use crate::camera::{RayGen, ViewError};
use crate::flat::{FlatObject, FlatScene, Op};
use crate::model::Projection;
use glam::{DAffine3, DMat3, DVec3};

use crate::quadric::{unit, Quadric};
use crate::raycaster::{Frame, FrameStats, View};
use crate::shade::to_rgba8;

/// Why a scene or view cannot go to the GPU kernel.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum PackError {
    /// The view is invalid.
    #[error(transparent)]
    View(#[from] ViewError),
    /// More lights than the kernel's fixed array holds.
    #[error("the scene has {0} lights; the GPU kernel supports at most {max}", max = MAX_LIGHTS)]
    TooManyLights(usize),
    /// A set-operation program deeper than the kernel's value stack.
    #[error(
        "the set operations nest {0} deep (value stack); the GPU kernel supports at most {max}",
        max = MAX_PROGRAM_STACK
    )]
    ProgramTooDeep(usize),
    /// More objects or perturbations than 32-bit indices allow.
    #[error("the scene has {count} {what}; the GPU kernel supports at most {max}")]
    TooMany {
        /// What there are too many of.
        what: &'static str,
        /// How many there are.
        count: usize,
        /// The most the kernel supports.
        max: usize,
    },
    /// A coefficient that is not finite in f32.
    #[error("{0} is not finite in single precision (|value| > 3.4e38 or NaN)")]
    NotFinite(String),
    /// The output buffer is shorter than the image.
    #[error("output buffer holds {got} bytes, the image needs {need}")]
    ShortOutput {
        /// Bytes present.
        got: usize,
        /// Bytes needed.
        need: usize,
    },
}

/// Words of a `#[repr(C)]` GPU struct.
pub trait GpuStruct: Sized {
    /// Name of the WGSL struct it mirrors.
    const WGSL_NAME: &'static str;
    /// Member names (as in WGSL) and their byte offsets in the Rust struct.
    const LAYOUT: &'static [(&'static str, usize)];
    /// Size in bytes (`size_of::<Self>()`, the WGSL struct's size and array stride).
    const SIZE: usize = size_of::<Self>();
    /// Append the struct's words (little-endian order of fields, as laid out in memory).
    fn write_words(&self, out: &mut Vec<u32>);
}

/// Little-endian bytes of words, as the GPU buffers hold them.
pub fn words_to_bytes(words: &[u32]) -> Vec<u8> {
    let mut b = Vec::with_capacity(words.len() * 4);
    for w in words {
        b.extend_from_slice(&w.to_le_bytes());
    }
    b
}

/// The words of a slice of structs; one zeroed struct if the slice is empty (GPU bindings
/// cannot be empty).
pub fn struct_words<T: GpuStruct>(items: &[T]) -> Vec<u32> {
    let mut out = Vec::with_capacity(items.len().max(1) * T::SIZE / 4);
    for it in items {
        it.write_words(&mut out);
    }
    if out.is_empty() {
        out.resize(T::SIZE / 4, 0);
    }
    out
}

fn f32s(out: &mut Vec<u32>, v: &[f32]) {
    out.extend(v.iter().map(|x| x.to_bits()));
}

/// The uniform block of the kernel (`Params` in `layout.wgsl`).
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct GpuParams {
    /// Eye (perspective), unused for the orthographic camera; w unused.
    pub eye: [f32; 4],
    /// Forward unit vector; w = tan(fov_y / 2) · aspect (perspective).
    pub fwd: [f32; 4],
    /// Right unit vector; w = tan(fov_y / 2) (perspective).
    pub right: [f32; 4],
    /// Up unit vector; w = aspect = width / height.
    pub up: [f32; 4],
    /// Lower corner of the bounds rays are clipped to; w = epsilon.
    pub bmin: [f32; 4],
    /// Upper corner of the bounds; w unused.
    pub bmax: [f32; 4],
    /// Width, height, projection (`PROJ_*`), number of lights.
    pub size: [u32; 4],
    /// Number of objects, of perturbations, of program words; the background as RGBA8.
    pub counts: [u32; 4],
    /// The coarse tiles of the cull pass: tiles across, tiles down, list capacity per tile,
    /// words per tile record ([`COARSE_HEADER`] + capacity).
    pub coarse: [u32; 4],
    /// What the pixel pass writes besides the image and the counters: x = 1 for depth and
    /// normals (the pixel buffer), 0 for none; y = [`LOOP_CHECK_TRIPS`], the trip count of
    /// the loop-cap check (a uniform, so that no compiler can unroll that loop); z = 1 when
    /// the scene has per-term colours (the kernel blends them at each hit, see
    /// [`GpuParams::painted`]), else 0; w unused.
    pub outputs: [u32; 4],
    /// Lights: xyz the unit direction towards the light, w the intensity.
    pub lights: [[f32; 4]; MAX_LIGHTS],
    /// The scene's first [`CLOSED_OBJECTS`] objects, as the object buffer holds them (zero
    /// past the scene's): the closed-form pass ([`KernelKey::closed`](super::KernelKey))
    /// reads them from here, uniform loads, instead of the object buffer.
    pub objects: [GpuObject; CLOSED_OBJECTS as usize],
}

impl GpuStruct for GpuParams {
    const WGSL_NAME: &'static str = "Params";
    const LAYOUT: &'static [(&'static str, usize)] = &[
        ("eye", offset_of!(GpuParams, eye)),
        ("fwd", offset_of!(GpuParams, fwd)),
        ("right", offset_of!(GpuParams, right)),
        ("up", offset_of!(GpuParams, up)),
        ("bmin", offset_of!(GpuParams, bmin)),
        ("bmax", offset_of!(GpuParams, bmax)),
        ("size", offset_of!(GpuParams, size)),
        ("counts", offset_of!(GpuParams, counts)),
        ("coarse", offset_of!(GpuParams, coarse)),
        ("outputs", offset_of!(GpuParams, outputs)),
        ("lights", offset_of!(GpuParams, lights)),
        ("objs", offset_of!(GpuParams, objects)),
    ];
    fn write_words(&self, out: &mut Vec<u32>) {
        for v in [
            &self.eye,
            &self.fwd,
            &self.right,
            &self.up,
            &self.bmin,
            &self.bmax,
        ] {
            f32s(out, v);
        }
        out.extend_from_slice(&self.size);
        out.extend_from_slice(&self.counts);
        out.extend_from_slice(&self.coarse);
        out.extend_from_slice(&self.outputs);
        for l in &self.lights {
            f32s(out, l);
        }
        for o in &self.objects {
            o.write_words(out);
        }
    }
}

impl GpuParams {
    /// The words of the uniform block.
    pub fn to_words(&self) -> Vec<u32> {
        let mut w = Vec::with_capacity(Self::SIZE / 4);
        self.write_words(&mut w);
        w
    }

    /// Limit the coarse tiles' list capacity to `max` entries (at most [`COARSE_LIST_MAX`],
    /// never more than the number of perturbations). [`pack_params`] sets the largest; a
    /// smaller one only makes more tiles overflow (exact, slower): tests use it to exercise
    /// that path.
    pub fn limit_coarse_capacity(&mut self, max: u32) {
        let cap = self.counts[1].min(COARSE_LIST_MAX).min(max);
        self.coarse[2] = cap;
        self.coarse[3] = COARSE_HEADER + cap;
    }

    /// Workgroups of the cull pass (one per coarse tile): across and down.
    pub fn coarse_tiles(&self) -> (u32, u32) {
        (self.coarse[0], self.coarse[1])
    }

    /// Bytes of the tile queue ([`QUEUE_HEADER`](super::QUEUE_HEADER) words, then one an
    /// 8 × 8 tile of the image: each tile is in one of the pixel passes' lists).
    pub fn queue_bytes(&self) -> u64 {
        let (gx, gy) = self.pixel_groups();
        (super::QUEUE_HEADER as u64 + gx as u64 * gy as u64) * 4
    }

    /// Bytes of the tile buffer the cull pass writes.
    pub fn tile_bytes(&self) -> u64 {
        self.coarse[0] as u64 * self.coarse[1] as u64 * self.coarse[3] as u64 * 4
    }

    /// Ask for depth and normals (the pixel buffer) or not; [`pack_params`] asks for them.
    pub fn set_geometry(&mut self, wanted: bool) {
        self.outputs[0] = u32::from(wanted);
    }

    /// Whether the pixel pass writes depth and normals.
    pub fn geometry(&self) -> bool {
        self.outputs[0] != 0
    }

    /// Whether the kernel blends per-term colours at each hit (the colour buffer holds one
    /// per perturbation, [`GpuScene::colors`]); [`pack_params`] sets it from
    /// [`FlatScene::term_colors`].
    pub fn painted(&self) -> bool {
        self.outputs[2] != 0
    }

    /// Workgroups of the pixel pass: across and down.
    pub fn pixel_groups(&self) -> (u32, u32) {
        (
            self.size[0].div_ceil(WORKGROUP_X),
            self.size[1].div_ceil(WORKGROUP_Y),
        )
    }

    /// Bytes of the image buffer (4 a pixel).
    pub fn image_bytes(&self) -> u64 {
        self.size[0] as u64 * self.size[1] as u64 * 4
    }

    /// Bytes of the pixel buffer (depth and normals, [`GpuPixel::SIZE`] a pixel) when they
    /// are asked for, else one pixel's (a binding is never empty).
    pub fn pixel_bytes(&self) -> u64 {
        let n = if self.geometry() {
            self.size[0] as u64 * self.size[1] as u64
        } else {
            1
        };
        n * GpuPixel::SIZE as u64
    }

    /// Bytes of the group buffer ([`GROUP_WORDS`] words per pixel-pass workgroup).
    pub fn group_bytes(&self) -> u64 {
        let (gx, gy) = self.pixel_groups();
        gx as u64 * gy as u64 * GROUP_WORDS as u64 * 4
    }
}

/// One object (`Object` in `layout.wgsl`): base quadric about its pivot, perturbation range
/// and colour.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct GpuObject {
    /// Coefficients of the base quadric re-expanded about `pivot` (order of
    /// [`coef`](crate::quadric::coef)).
    pub q: [f32; 10],
    /// First perturbation (index into the perturbation buffer).
    pub first: u32,
    /// Number of perturbations.
    pub count: u32,
    /// The pivot p: the kernel evaluates `q(X - p)`.
    pub pivot: [f32; 3],
    /// Linear RGB albedo.
    pub color: [f32; 3],
    /// Padding to a multiple of 16 bytes.
    pub pad: [u32; 2],
}

impl GpuObject {
    /// Object #`i` of a flat scene (its base quadric about its pivot).
    pub fn pack(i: usize, o: &FlatObject) -> Result<GpuObject, PackError> {
        let (q, pivot) = pivoted(&o.base, || format!("object #{i}'s base quadric"))?;
        Ok(GpuObject {
            q,
            first: o.first,
            count: o.count,
            pivot,
            color: rgb32(o.color),
            pad: [0; 2],
        })
    }
}

impl GpuStruct for GpuObject {
    const WGSL_NAME: &'static str = "Object";
    const LAYOUT: &'static [(&'static str, usize)] = &[
        ("qa", offset_of!(GpuObject, q)),
        ("qb", offset_of!(GpuObject, q) + 16),
        ("qc", offset_of!(GpuObject, q) + 32),
        ("pc", offset_of!(GpuObject, pivot)),
        ("cp", offset_of!(GpuObject, color) + 4),
    ];
    fn write_words(&self, out: &mut Vec<u32>) {
        f32s(out, &self.q);
        out.push(self.first);
        out.push(self.count);
        f32s(out, &self.pivot);
        f32s(out, &self.color);
        out.extend_from_slice(&self.pad);
    }
}

/// One perturbation (`Pert` in `layout.wgsl`).
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct GpuPert {
    /// Coefficients of the perturbing quadric re-expanded about `pivot`.
    pub q: [f32; 10],
    /// Form factor.
    pub f: f32,
    /// The object it belongs to.
    pub object: u32,
    /// The pivot.
    pub pivot: [f32; 3],
    /// Padding to 64 bytes.
    pub pad: u32,
    /// The lower corner of a box holding the support `{Q > 0}` (scene coordinates, rounded
    /// outwards), then 1.0 where the support is bounded (an ellipsoid) and 0.0 where it is not
    /// (the box is then unused).
    pub lo: [f32; 4],
    /// The box's upper corner, then the radius of a ball about the box's centre (as the
    /// kernel computes it in f32, `0.5 * (lo + hi)`) that holds the support where the
    /// quadric is sphere-shaped, rounded up; 0.0 where it is not (the ball is then unused).
    pub hi: [f32; 4],
}

impl GpuPert {
    /// The support box of a perturbing quadric in f32, rounded outwards ([`GpuPert::lo`],
    /// [`GpuPert::hi`]): [`Quadric::ellipsoidal`]'s box, every corner moved out by a
    /// relative 10⁻⁵ and an absolute 10⁻⁶ more; unbounded (zeros) for any other quadric. A
    /// sphere-shaped quadric ([`Quadric::isotropic`]) also gets its ball: the support's radius
    /// plus the distance of its centre from the box's f32 centre, widened likewise.
    pub fn support_box(q: &Quadric) -> ([f32; 4], [f32; 4]) {
        let (lo, mut hi) = Self::support_box_only(q);
        if lo[3] == 1.0 {
            if let Some(iso) = q.isotropic().filter(|i| i.w > 0.0) {
                let c32: [f32; 3] = std::array::from_fn(|k| 0.5f32 * (lo[k] + hi[k]));
                let c = DVec3::new(c32[0] as f64, c32[1] as f64, c32[2] as f64);
                let r = (iso.w / iso.k).sqrt() + (iso.m - c).length();
                let r = r * (1.0 + 1e-5) + 1e-6 * (1.0 + c.abs().max_element());
                let r32 = r as f32;
                let r32 = if (r32 as f64) < r { r32.next_up() } else { r32 };
                if r32.is_finite() {
                    hi[3] = r32;
                }
            }
        }
        (lo, hi)
    }

    fn support_box_only(q: &Quadric) -> ([f32; 4], [f32; 4]) {
        match q.ellipsoidal() {
            Some(e) if e.min.is_finite() && e.max.is_finite() => {
                let out = |v: f64, dir: f64| {
                    let w = v + dir * (1e-5 * v.abs() + 1e-6);
                    let f = w as f32;
                    // Round outwards: f32 rounding may have moved it back in.
                    if (f as f64) * dir < w * dir {
                        if dir > 0.0 {
                            f.next_up()
                        } else {
                            f.next_down()
                        }
                    } else {
                        f
                    }
                };
                let lo = [
                    out(e.min.x, -1.0),
                    out(e.min.y, -1.0),
                    out(e.min.z, -1.0),
                    1.0,
                ];
                let hi = [out(e.max.x, 1.0), out(e.max.y, 1.0), out(e.max.z, 1.0), 0.0];
                if lo.iter().chain(&hi).all(|v| v.is_finite()) {
                    (lo, hi)
                } else {
                    ([0.0; 4], [0.0; 4])
                }
            }
            _ => ([0.0; 4], [0.0; 4]),
        }
    }
}

impl GpuStruct for GpuPert {
    const WGSL_NAME: &'static str = "Pert";
    const LAYOUT: &'static [(&'static str, usize)] = &[
        ("qa", offset_of!(GpuPert, q)),
        ("qb", offset_of!(GpuPert, q) + 16),
        ("qc", offset_of!(GpuPert, q) + 32),
        ("pv", offset_of!(GpuPert, pivot)),
        ("lo", offset_of!(GpuPert, lo)),
        ("hi", offset_of!(GpuPert, hi)),
    ];
    fn write_words(&self, out: &mut Vec<u32>) {
        f32s(out, &self.q);
        out.push(self.f.to_bits());
        out.push(self.object);
        f32s(out, &self.pivot);
        out.push(self.pad);
        f32s(out, &self.lo);
        f32s(out, &self.hi);
    }
}

/// Depth and normal of one pixel (`Pixel` in `layout.wgsl`), written by the kernel when
/// [`GpuParams::geometry`] asks for them.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct GpuPixel {
    /// Depth, NaN on a miss.
    pub depth: f32,
    /// Unit outward normal, NaN on a miss.
    pub normal: [f32; 3],
}

impl GpuStruct for GpuPixel {
    const WGSL_NAME: &'static str = "Pixel";
    const LAYOUT: &'static [(&'static str, usize)] = &[
        ("depth", offset_of!(GpuPixel, depth)),
        ("normal", offset_of!(GpuPixel, normal)),
    ];
    fn write_words(&self, out: &mut Vec<u32>) {
        out.push(self.depth.to_bits());
        f32s(out, &self.normal);
    }
}

impl GpuPixel {
    /// Decode one pixel from its words.
    pub fn from_words(w: &[u32; 4]) -> Self {
        GpuPixel {
            depth: f32::from_bits(w[0]),
            normal: [
                f32::from_bits(w[1]),
                f32::from_bits(w[2]),
                f32::from_bits(w[3]),
            ],
        }
    }
}

/// The scene buffers of the kernel.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct GpuScene {
    /// Objects.
    pub objects: Vec<GpuObject>,
    /// Perturbations, grouped by object.
    pub perts: Vec<GpuPert>,
    /// The postfix program: `(object << 2) | OP_PUSH`, or an `OP_*` set operation.
    pub program: Vec<u32>,
    /// One linear RGB colour per perturbation (w unused) when the scene has per-term colours
    /// ([`FlatScene::term_colors`]), else empty (the buffer then holds one unused entry and
    /// [`GpuParams::painted`] is false).
    pub colors: Vec<[f32; 4]>,
}

/// The point a quadric is re-expanded about: its centre `-A⁻¹ b / 2` when the quadratic
/// part is well-conditioned and the centre lies within 16 units of the origin, else the
/// origin (planes, cylinders, paraboloids).
pub fn pivot(q: &Quadric) -> DVec3 {
    let (a, b, _) = q.to_matrix();
    let scale = a.abs().to_cols_array().into_iter().fold(0.0f64, f64::max);
    let usable = scale > 0.0 && scale.is_finite();
    if !usable {
        return DVec3::ZERO;
    }
    let d = a.determinant();
    let regular = d.abs() > 1e-9 * scale * scale * scale; // false for NaN too
    if !regular {
        return DVec3::ZERO;
    }
    // 2 A p = -b, by Cramer's rule.
    let rhs = -0.5 * b;
    let p = DVec3::new(
        DMat3::from_cols(rhs, a.y_axis, a.z_axis).determinant(),
        DMat3::from_cols(a.x_axis, rhs, a.z_axis).determinant(),
        DMat3::from_cols(a.x_axis, a.y_axis, rhs).determinant(),
    ) / d;
    if p.is_finite() && p.length() <= 16.0 {
        p
    } else {
        DVec3::ZERO
    }
}

/// A quadric about its pivot, in f32: the coefficients of `q(Y + p)` and p.
fn pivoted(q: &Quadric, what: impl Fn() -> String) -> Result<([f32; 10], [f32; 3]), PackError> {
    let p = pivot(q);
    let p32 = p.as_vec3();
    // Re-expand about the f32 pivot exactly (in f64), so that the kernel's `X - p32` is
    // consistent with the coefficients.
    let qp = q.pulled_back(&DAffine3::from_translation(p32.as_dvec3()));
    let c = qp.c.map(|v| v as f32);
    if c.iter().any(|v| !v.is_finite()) {
        return Err(PackError::NotFinite(what()));
    }
    Ok((c, p32.to_array()))
}

fn rgb32(c: DVec3) -> [f32; 3] {
    c.as_vec3().to_array()
}

impl GpuScene {
    /// Pack a flat scene (objects, perturbations and program; lights and background go to
    /// [`pack_params`]).
    pub fn pack(scene: &FlatScene) -> Result<GpuScene, PackError> {
        if scene.stack_depth > MAX_PROGRAM_STACK {
            return Err(PackError::ProgramTooDeep(scene.stack_depth));
        }
        if scene.objects.len() > MAX_OBJECTS {
            return Err(PackError::TooMany {
                what: "objects",
                count: scene.objects.len(),
                max: MAX_OBJECTS,
            });
        }
        if scene.perts.len() > u32::MAX as usize {
            return Err(PackError::TooMany {
                what: "perturbations",
                count: scene.perts.len(),
                max: u32::MAX as usize,
            });
        }
        let mut objects = Vec::with_capacity(scene.objects.len());
        for (i, o) in scene.objects.iter().enumerate() {
            objects.push(GpuObject::pack(i, o)?);
        }
        let mut perts = Vec::with_capacity(scene.perts.len());
        for (i, p) in scene.perts.iter().enumerate() {
            let (q, pivot) = pivoted(&p.q, || format!("perturbation #{i}'s quadric"))?;
            let f = p.f as f32;
            if !f.is_finite() {
                return Err(PackError::NotFinite(format!(
                    "perturbation #{i}'s form factor {}",
                    p.f
                )));
            }
            let (lo, hi) = GpuPert::support_box(&p.q);
            perts.push(GpuPert {
                q,
                f,
                object: p.object,
                pivot,
                pad: 0,
                lo,
                hi,
            });
        }
        let program = scene
            .program
            .iter()
            .map(|op| match *op {
                Op::Push(o) => (o << 2) | OP_PUSH,
                Op::Union => OP_UNION,
                Op::Intersect => OP_INTERSECT,
                Op::Diff => OP_DIFF,
            })
            .collect();
        let mut colors = Vec::new();
        if let Some(tc) = &scene.term_colors {
            colors.reserve(tc.len());
            for (i, c) in tc.iter().enumerate() {
                let c = c.as_vec3();
                if !c.is_finite() {
                    return Err(PackError::NotFinite(format!("perturbation #{i}'s colour")));
                }
                colors.push(c.extend(0.0).to_array());
            }
        }
        Ok(GpuScene {
            objects,
            perts,
            program,
            colors,
        })
    }

    /// Words of the object buffer (never empty).
    pub fn object_words(&self) -> Vec<u32> {
        struct_words(&self.objects)
    }

    /// Words of the perturbation buffer (never empty).
    pub fn pert_words(&self) -> Vec<u32> {
        struct_words(&self.perts)
    }

    /// Words of the program buffer (never empty).
    pub fn program_words(&self) -> Vec<u32> {
        if self.program.is_empty() {
            vec![0]
        } else {
            self.program.clone()
        }
    }

    /// Words of the per-term colour buffer: four a perturbation (RGB and an unused word)
    /// when the scene has per-term colours, else one unused entry (a binding is never empty).
    pub fn color_words(&self) -> Vec<u32> {
        let mut out = Vec::with_capacity(self.colors.len().max(1) * 4);
        for c in &self.colors {
            f32s(&mut out, c);
        }
        if out.is_empty() {
            out.resize(4, 0);
        }
        out
    }

    /// Bytes the four scene buffers take on the GPU.
    pub fn size_bytes(&self) -> usize {
        self.objects.len().max(1) * GpuObject::SIZE
            + self.perts.len().max(1) * GpuPert::SIZE
            + self.program.len().max(1) * 4
            + self.colors.len().max(1) * 16
    }
}

/// Pack the uniform block for a scene and a view: camera basis exactly as
/// [`RayGen`] builds it, clipping bounds, epsilon, lights and background.
pub fn pack_params(scene: &FlatScene, view: &View) -> Result<GpuParams, PackError> {
    let gen = RayGen::new(&view.camera, view.width, view.height, scene.bounds)?;
    if !(view.epsilon > 0.0 && view.epsilon.is_finite()) {
        return Err(PackError::View(ViewError::BadEpsilon(view.epsilon)));
    }
    if scene.lights.len() > MAX_LIGHTS {
        return Err(PackError::TooManyLights(scene.lights.len()));
    }
    let aspect = view.width as f64 / view.height as f64;
    let mut p = GpuParams::default();
    let v4 = |v: DVec3, w: f64| v.as_vec3().extend(w as f32).to_array();
    let proj = match view.camera.projection {
        Projection::Orthographic => {
            p.eye = [0.0; 4];
            p.fwd = [0.0, 0.0, -1.0, 0.0];
            p.right = [1.0, 0.0, 0.0, 0.0];
            p.up = v4(DVec3::Y, aspect);
            PROJ_ORTHOGRAPHIC
        }
        Projection::Perspective {
            eye,
            target,
            up,
            fov_y,
        } => {
            // The same construction as RayGen::new (which has validated it already).
            let bad = || PackError::View(ViewError::BadCamera("degenerate camera basis"));
            let fwd = unit(target - eye).ok_or_else(bad)?;
            let right = unit(fwd.cross(up)).ok_or_else(bad)?;
            let up = right.cross(fwd);
            let ty = (fov_y.to_radians() * 0.5).tan();
            p.eye = v4(eye, 0.0);
            p.fwd = v4(fwd, ty * aspect);
            p.right = v4(right, ty);
            p.up = v4(up, aspect);
            PROJ_PERSPECTIVE
        }
    };
    let b = gen.bounds();
    p.bmin = v4(b.min, view.epsilon);
    p.bmax = v4(b.max, 0.0);
    p.size = [view.width, view.height, proj, scene.lights.len() as u32];
    let bg = to_rgba8(scene.background);
    p.counts = [
        scene.objects.len() as u32,
        scene.perts.len() as u32,
        scene.program.len() as u32,
        u32::from_le_bytes(bg),
    ];
    p.coarse = [
        view.width.div_ceil(COARSE_X),
        view.height.div_ceil(COARSE_Y),
        0,
        0,
    ];
    p.limit_coarse_capacity(COARSE_LIST_MAX);
    p.set_geometry(true);
    p.outputs[1] = LOOP_CHECK_TRIPS;
    p.outputs[2] = u32::from(scene.term_colors.is_some());
    for (slot, l) in p.lights.iter_mut().zip(&scene.lights) {
        *slot = v4(l.direction, l.intensity);
    }
    for (i, (slot, o)) in p.objects.iter_mut().zip(&scene.objects).enumerate() {
        *slot = GpuObject::pack(i, o)?;
    }
    for v in p
        .eye
        .iter()
        .chain(&p.fwd)
        .chain(&p.right)
        .chain(&p.up)
        .chain(&p.bmin)
        .chain(&p.bmax)
    {
        if !v.is_finite() {
            return Err(PackError::NotFinite("a camera or bounds coordinate".into()));
        }
    }
    Ok(p)
}

/// What the kernel wrote for one frame, as the host reads it back (little-endian bytes).
#[derive(Clone, Copy, Debug)]
pub struct GpuOutput<'a> {
    /// The image buffer: one RGBA8 word per pixel ([`GpuParams::image_bytes`]).
    pub image: &'a [u8],
    /// The pixel buffer ([`GpuPixel`]s, depth and normals), where they were asked for.
    pub geometry: Option<&'a [u8]>,
    /// The group buffer: [`GROUP_WORDS`] words per pixel-pass workgroup
    /// ([`GpuParams::group_bytes`]).
    pub groups: &'a [u8],
}

fn word(b: &[u8], i: usize) -> u32 {
    u32::from_le_bytes([b[4 * i], b[4 * i + 1], b[4 * i + 2], b[4 * i + 3]])
}

fn need(got: &[u8], need: usize) -> Result<(), PackError> {
    if got.len() < need {
        return Err(PackError::ShortOutput {
            got: got.len(),
            need,
        });
    }
    Ok(())
}

/// Pixels below which depth and normals are decoded on the calling thread alone.
const PARALLEL_DECODE: usize = 1 << 16;

/// Decode depth and normals, split over the machine's threads for large images.
fn decode_geometry(bytes: &[u8], depth: &mut [f32], normals: &mut [[f32; 3]]) {
    let n = depth.len();
    let threads = if n < PARALLEL_DECODE {
        1
    } else {
        std::thread::available_parallelism().map_or(1, |t| t.get().min(16))
    };
    let chunk = n.div_ceil(threads.max(1)).max(1);
    let one = |bytes: &[u8], depth: &mut [f32], normals: &mut [[f32; 3]]| {
        for ((d, nrm), px) in depth
            .iter_mut()
            .zip(normals.iter_mut())
            .zip(bytes.chunks_exact(GpuPixel::SIZE))
        {
            *d = f32::from_bits(word(px, 0));
            *nrm = [
                f32::from_bits(word(px, 1)),
                f32::from_bits(word(px, 2)),
                f32::from_bits(word(px, 3)),
            ];
        }
    };
    if threads <= 1 {
        one(bytes, depth, normals);
        return;
    }
    std::thread::scope(|s| {
        for ((d, nrm), b) in depth
            .chunks_mut(chunk)
            .zip(normals.chunks_mut(chunk))
            .zip(bytes.chunks(chunk * GpuPixel::SIZE))
        {
            s.spawn(move || one(b, d, nrm));
        }
    });
}

/// Decode the kernel's output into a new [`Frame`]; also returns the OR of every pixel's
/// `FLAG_*` bits. See [`unpack_frame_into`].
pub fn unpack_frame(
    out: GpuOutput<'_>,
    width: u32,
    height: u32,
) -> Result<(Frame, u32), PackError> {
    let mut frame = Frame::default();
    let flags = unpack_frame_into(out, width, height, &mut frame)?;
    Ok((frame, flags))
}

/// Decode the kernel's output into `frame`, reusing its buffers' allocations (what a
/// backend's `RayCaster::render_into` does): the image, depth and normals where `out` has them
/// (else `frame.depth` and `frame.normals` are left empty), and the counters summed over the
/// workgroups' records. Returns the OR of every pixel's `FLAG_*` bits. Timings are left at
/// zero for the backend to fill in. On an error `frame` is unchanged.
pub fn unpack_frame_into(
    out: GpuOutput<'_>,
    width: u32,
    height: u32,
    frame: &mut Frame,
) -> Result<u32, PackError> {
    let n = width as usize * height as usize;
    let groups = width.div_ceil(WORKGROUP_X) as usize * height.div_ceil(WORKGROUP_Y) as usize;
    let group_bytes = groups * GROUP_WORDS as usize * 4;
    need(out.image, n * 4)?;
    need(out.groups, group_bytes)?;
    if let Some(g) = out.geometry {
        need(g, n * GpuPixel::SIZE)?;
    }
    frame.rgba.clear();
    frame.rgba.extend(
        out.image[..n * 4]
            .chunks_exact(4)
            .map(|c| [c[0], c[1], c[2], c[3]]),
    );
    match out.geometry {
        Some(g) => {
            frame.depth.resize(n, 0.0);
            frame.normals.resize(n, [0.0; 3]);
            decode_geometry(
                &g[..n * GpuPixel::SIZE],
                &mut frame.depth,
                &mut frame.normals,
            );
        }
        None => {
            frame.depth.clear();
            frame.normals.clear();
        }
    }
    let (stats, flags) = unpack_counters(out.groups, width, height)?;
    frame.width = width;
    frame.height = height;
    frame.stats = stats;
    Ok(flags)
}

/// Sum the workgroups' counter records of a `width` x `height` frame (the group buffer
/// alone, for a backend whose image stays on the device); also returns the OR of every
/// pixel's `FLAG_*` bits. Timings are left at zero.
pub fn unpack_counters(
    groups: &[u8],
    width: u32,
    height: u32,
) -> Result<(FrameStats, u32), PackError> {
    let n = width.div_ceil(WORKGROUP_X) as usize * height.div_ceil(WORKGROUP_Y) as usize;
    let group_bytes = n * GROUP_WORDS as usize * 4;
    need(groups, group_bytes)?;
    let mut stats = FrameStats::default();
    let mut flags = 0u32;
    let w64 =
        |r: &[u8], k: u32| word(r, k as usize) as u64 | (word(r, k as usize + 1) as u64) << 32;
    for r in groups[..group_bytes].chunks_exact(GROUP_WORDS as usize * 4) {
        stats.cell_tests += w64(r, GROUP_CELLS);
        stats.terms_evaluated += w64(r, GROUP_TERMS);
        stats.hit_pixels += word(r, GROUP_HITS as usize) as u64;
        flags |= word(r, GROUP_FLAGS as usize);
    }
    Ok((stats, flags))
}

/// Whether any pixel's tile overflowed its perturbation list (from [`unpack_frame`]'s flags).
pub fn tile_overflowed(flags: u32) -> bool {
    flags & FLAG_TILE_OVERFLOW != 0
}

/// Whether any coarse tile overflowed its list (from [`unpack_frame`]'s flags).
pub fn coarse_overflowed(flags: u32) -> bool {
    flags & FLAG_COARSE_OVERFLOW != 0
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::builtin;
    use crate::model::{Camera, Csg, FreeForm, Light, Object, Perturbation, Scene};

    /// Fill every word with a distinct marker through the struct's fields, then check that
    /// `write_words` put each field's first word at the field's `offset_of!`.
    fn check_layout<T: GpuStruct>(value: &T, expect_first: &[u32]) {
        let mut w = Vec::new();
        value.write_words(&mut w);
        assert_eq!(w.len() * 4, T::SIZE, "{}: words vs size_of", T::WGSL_NAME);
        assert_eq!(
            T::SIZE % 16,
            0,
            "{}: size not a multiple of 16",
            T::WGSL_NAME
        );
        for ((name, off), first) in T::LAYOUT.iter().zip(expect_first) {
            assert_eq!(w[off / 4], *first, "{}.{name}", T::WGSL_NAME);
        }
    }

    fn m(i: u32) -> f32 {
        f32::from_bits(0x4000_0000 + i)
    }

    #[test]
    fn words_follow_offsets() {
        let o = GpuObject {
            q: std::array::from_fn(|i| m(i as u32)),
            first: 100,
            count: 101,
            pivot: [m(20), m(21), m(22)],
            color: [m(30), m(31), m(32)],
            pad: [7, 8],
        };
        check_layout(
            &o,
            &[
                m(0).to_bits(),
                m(4).to_bits(),
                m(8).to_bits(),
                m(20).to_bits(),
                m(31).to_bits(),
            ],
        );
        let p = GpuPert {
            q: std::array::from_fn(|i| m(i as u32)),
            f: m(50),
            object: 51,
            pivot: [m(60), m(61), m(62)],
            pad: 9,
            lo: [m(70), m(71), m(72), m(73)],
            hi: [m(80), m(81), m(82), m(83)],
        };
        check_layout(
            &p,
            &[
                m(0).to_bits(),
                m(4).to_bits(),
                m(8).to_bits(),
                m(60).to_bits(),
                m(70).to_bits(),
                m(80).to_bits(),
            ],
        );
        let x = GpuPixel {
            depth: m(1),
            normal: [m(2), m(3), m(4)],
        };
        check_layout(&x, &[m(1).to_bits(), m(2).to_bits()]);
        let mut w = Vec::new();
        x.write_words(&mut w);
        assert_eq!(GpuPixel::from_words(&w.try_into().unwrap()), x);
        let pr = GpuParams {
            eye: [m(0); 4],
            fwd: [m(1); 4],
            right: [m(2); 4],
            up: [m(3); 4],
            bmin: [m(4); 4],
            bmax: [m(5); 4],
            size: [6; 4],
            counts: [7; 4],
            coarse: [8; 4],
            outputs: [10; 4],
            lights: [[m(9); 4]; MAX_LIGHTS],
            objects: [GpuObject { first: 11, ..o }; CLOSED_OBJECTS as usize],
        };
        let e: Vec<u32> = (0..6)
            .map(|i| m(i).to_bits())
            .chain([6, 7, 8, 10, m(9).to_bits(), m(0).to_bits()])
            .collect();
        check_layout(&pr, &e);
        // The uniform block's objects are the object buffer's words.
        let mut w = Vec::new();
        pr.write_words(&mut w);
        let at = offset_of!(GpuParams, objects) / 4;
        assert_eq!(
            w[at..],
            struct_words(&pr.objects)[..],
            "Params.objs vs the object buffer"
        );
    }

    #[test]
    fn pivot_is_the_centre_and_exact() {
        let q = Quadric::sphere(DVec3::new(0.61, -0.33, 0.47), 0.01);
        let p = pivot(&q);
        for i in 0..3 {
            assert!((p[i] - [0.61, -0.33, 0.47][i]).abs() < 1e-12);
        }
        let (c, p32) = pivoted(&q, String::new).unwrap();
        // constant term is r² (no cancellation), linear terms vanish to f32 rounding
        assert!((c[9] as f64 - 1e-4).abs() < 1e-9, "{}", c[9]);
        for (i, &ci) in c.iter().enumerate().skip(6).take(3) {
            assert!(ci.abs() < 1e-6, "linear {i} = {ci}");
        }
        // value at a point agrees with the f64 quadric
        let x = [0.615, -0.331, 0.468];
        let y = [
            (x[0] - p32[0] as f64) as f32,
            (x[1] - p32[1] as f64) as f32,
            (x[2] - p32[2] as f64) as f32,
        ];
        let v = c[0] * y[0] * y[0] + c[1] * y[1] * y[1] + c[2] * y[2] * y[2] + c[9];
        assert!((v as f64 - q.eval(DVec3::from_array(x))).abs() < 1e-9);
        // planes and cylinders keep the origin
        assert_eq!(
            pivot(&Quadric::plane(DVec3::new(0.0, 1.0, 0.0), 0.3).unwrap()),
            DVec3::ZERO
        );
        let cyl =
            Quadric::cylinder(DVec3::new(0.2, 0.0, 0.0), DVec3::new(0.0, 0.0, 1.0), 0.1).unwrap();
        assert_eq!(pivot(&cyl), DVec3::ZERO);
    }

    #[test]
    fn program_and_limits() {
        let s = Scene::new(
            "t",
            vec![
                Object::new(FreeForm::new(Quadric::sphere(DVec3::ZERO, 0.5))),
                Object::new(FreeForm::new(Quadric::sphere(
                    DVec3::new(0.3, 0.0, 0.0),
                    0.3,
                ))),
            ],
        );
        let mut s2 = s.clone();
        s2.combine = Some(Csg::Difference(
            Box::new(Csg::Object(0)),
            Box::new(Csg::Object(1)),
        ));
        let f2 = FlatScene::lower(&s2).unwrap();
        let g = GpuScene::pack(&f2).unwrap();
        assert_eq!(g.program, vec![OP_PUSH, (1 << 2) | OP_PUSH, OP_DIFF]);
        assert!(g.perts.is_empty() && g.pert_words().len() == GpuPert::SIZE / 4);
        // The uniform block's copy of the objects is the object buffer's, zero after it.
        let p2 = pack_params(&f2, &View::new(4, 4)).unwrap();
        assert_eq!(p2.objects[..2], g.objects[..]);
        assert!(p2.objects[2..].iter().all(|o| *o == GpuObject::default()));

        let mut deep = s.clone();
        let mut c = Csg::Object(0);
        for _ in 0..MAX_PROGRAM_STACK {
            c = Csg::Union(Box::new(Csg::Object(1)), Box::new(c));
        }
        deep.combine = Some(c);
        let f = FlatScene::lower(&deep).unwrap();
        assert_eq!(
            GpuScene::pack(&f),
            Err(PackError::ProgramTooDeep(MAX_PROGRAM_STACK + 1))
        );

        let mut lit = s;
        lit.lights = vec![Light::default(); MAX_LIGHTS + 1];
        let f = FlatScene::lower(&lit).unwrap();
        let e = pack_params(&f, &View::new(4, 4)).unwrap_err();
        assert_eq!(e, PackError::TooManyLights(MAX_LIGHTS + 1));
        assert!(e.to_string().contains("at most 8"));
    }

    /// Per-term colours go to the GPU only when the scene has them: one RGB per perturbation
    /// (an object without colours of its own lends its colour to its perturbations) and the
    /// flag of the uniform block; otherwise one unused entry and no flag.
    #[test]
    fn term_colours_only_when_the_scene_has_them() {
        let bump = |x: f64| Perturbation {
            quadric: Quadric::sphere(DVec3::new(x, 0.0, 0.5), 0.2),
            form_factor: 1.0,
        };
        let mut a = FreeForm::new(Quadric::sphere(DVec3::ZERO, 0.5));
        a.perturbations = vec![bump(-0.1), bump(0.1)];
        let mut b = Object::new(FreeForm::new(Quadric::sphere(DVec3::X, 0.3)));
        b.form.perturbations = vec![bump(0.9)];
        b.color = DVec3::new(0.25, 0.5, 0.75);
        let plain = Scene::new("t", vec![Object::new(a.clone()), b.clone()]);
        let f = FlatScene::lower(&plain).unwrap();
        let g = GpuScene::pack(&f).unwrap();
        assert!(g.colors.is_empty());
        assert_eq!(g.color_words(), vec![0; 4]);
        assert!(!pack_params(&f, &View::new(4, 4)).unwrap().painted());

        a.colors = Some(vec![DVec3::new(1.0, 0.0, 0.0), DVec3::new(0.0, 0.5, 1.0)]);
        let painted = Scene::new("t", vec![Object::new(a), b]);
        let f = FlatScene::lower(&painted).unwrap();
        let g = GpuScene::pack(&f).unwrap();
        assert_eq!(
            g.colors,
            vec![
                [1.0, 0.0, 0.0, 0.0],
                [0.0, 0.5, 1.0, 0.0],
                [0.25, 0.5, 0.75, 0.0]
            ]
        );
        let w = g.color_words();
        assert_eq!(w.len(), 12);
        assert_eq!(f32::from_bits(w[5]), 0.5);
        assert_eq!(f32::from_bits(w[10]), 0.75);
        assert!(pack_params(&f, &View::new(4, 4)).unwrap().painted());
    }

    #[test]
    fn coarse_grid_and_capacity() {
        let few = FlatScene::lower(&builtin::paper(10)).unwrap();
        let mut p = pack_params(&few, &View::new(130, 64)).unwrap();
        assert_eq!(p.coarse, [3, 1, 10, COARSE_HEADER + 10]);
        assert_eq!(p.coarse_tiles(), (3, 1));
        assert_eq!(p.tile_bytes(), 3 * (COARSE_HEADER as u64 + 10) * 4);
        p.limit_coarse_capacity(4);
        assert_eq!(p.coarse, [3, 1, 4, COARSE_HEADER + 4]);
        p.limit_coarse_capacity(0);
        assert_eq!(p.coarse[2..], [0, COARSE_HEADER]);
        let many = FlatScene::lower(&builtin::paper(5000)).unwrap();
        let p = pack_params(&many, &View::new(64, 65)).unwrap();
        assert_eq!(
            p.coarse,
            [1, 2, COARSE_LIST_MAX, COARSE_HEADER + COARSE_LIST_MAX]
        );
        let none = FlatScene::lower(&builtin::sphere()).unwrap();
        let p = pack_params(&none, &View::new(8, 8)).unwrap();
        assert_eq!(p.coarse, [1, 1, 0, COARSE_HEADER]);
    }

    #[test]
    fn huge_form_factor_is_an_error() {
        let mut f = FreeForm::new(Quadric::sphere(DVec3::ZERO, 0.5));
        f.perturbations.push(Perturbation {
            quadric: Quadric::sphere(DVec3::new(0.5, 0.0, 0.0), 0.1),
            form_factor: 1e40,
        });
        let s = FlatScene::lower(&Scene::new("h", vec![Object::new(f)])).unwrap();
        assert!(matches!(GpuScene::pack(&s), Err(PackError::NotFinite(_))));
    }

    /// The kernel's ray construction (`make_ray` in raycast.wgsl), replayed in f64 from the
    /// packed f32 parameters, gives RayGen's rays.
    #[test]
    fn packed_camera_gives_raygen_rays() {
        let scene = FlatScene::lower(&builtin::sphere()).unwrap();
        let cams = [
            Camera::default(),
            Camera {
                projection: Projection::Perspective {
                    eye: DVec3::new(1.5, 0.7, 2.5),
                    target: DVec3::new(0.0, 0.1, 0.0),
                    up: DVec3::new(0.0, 1.0, 0.0),
                    fov_y: 35.0,
                },
            },
        ];
        for cam in cams {
            let mut view = View::new(37, 23);
            view.camera = cam;
            let p = pack_params(&scene, &view).unwrap();
            let gen = RayGen::new(&cam, 37, 23, scene.bounds).unwrap();
            for (row, col) in [(0, 0), (11, 18), (22, 36), (5, 30)] {
                let r = gen.ray(row, col);
                let nx = -1.0 + 2.0 * (col as f64 + 0.5) / 37.0;
                let ny = 1.0 - 2.0 * (row as f64 + 0.5) / 23.0;
                let g = |v: [f32; 4], i: usize| v[i] as f64;
                let (o, d) = if p.size[2] == PROJ_ORTHOGRAPHIC {
                    (DVec3::new(g(p.up, 3) * nx, ny, 1.0), DVec3::NEG_Z)
                } else {
                    let d = DVec3::from_array(std::array::from_fn(|i| {
                        g(p.fwd, i)
                            + nx * g(p.fwd, 3) * g(p.right, i)
                            + ny * g(p.right, 3) * g(p.up, i)
                    }));
                    (
                        DVec3::new(g(p.eye, 0), g(p.eye, 1), g(p.eye, 2)),
                        d.normalize(),
                    )
                };
                for i in 0..3 {
                    assert!((o[i] - r.origin[i]).abs() < 1e-6);
                    assert!((d[i] - r.dir[i]).abs() < 1e-6);
                }
                let b = gen.bounds();
                for i in 0..3 {
                    assert_eq!(p.bmin[i], b.min[i] as f32);
                    assert_eq!(p.bmax[i], b.max[i] as f32);
                }
            }
        }
    }

    #[test]
    fn unpack_decodes_and_sums() {
        // A 9 x 1 image: two workgroups of the pixel pass.
        let (w, h) = (9u32, 1u32);
        let image: Vec<u32> = (0..9).map(|i| u32::from_le_bytes([i, 2, 3, 255])).collect();
        let px: Vec<GpuPixel> = (0..9)
            .map(|i| GpuPixel {
                depth: if i == 4 { f32::NAN } else { i as f32 * 0.25 },
                normal: [0.0, i as f32, 1.0],
            })
            .collect();
        let mut groups = vec![0u32; 2 * GROUP_WORDS as usize];
        let g = GROUP_WORDS as usize;
        // cells: 10 + (2^32 + 3); terms: (2^32 - 1) + 5, hits 8 + 0.
        groups[GROUP_CELLS as usize] = 10;
        groups[g + GROUP_CELLS as usize] = 3;
        groups[g + GROUP_CELLS as usize + 1] = 1;
        groups[GROUP_TERMS as usize] = u32::MAX;
        groups[g + GROUP_TERMS as usize] = 5;
        groups[GROUP_HITS as usize] = 8;
        groups[GROUP_FLAGS as usize] = FLAG_TILE_OVERFLOW;
        let (ib, pb, gb) = (
            words_to_bytes(&image),
            words_to_bytes(&struct_words(&px)),
            words_to_bytes(&groups),
        );
        let out = GpuOutput {
            image: &ib,
            geometry: Some(&pb),
            groups: &gb,
        };
        let (f, flags) = unpack_frame(out, w, h).unwrap();
        assert_eq!(f.rgba[7], [7, 2, 3, 255]);
        assert_eq!(f.depth[3], 0.75);
        assert!(f.depth[4].is_nan());
        assert_eq!(f.normals[8], [0.0, 8.0, 1.0]);
        assert_eq!(f.stats.hit_pixels, 8);
        assert_eq!(f.stats.cell_tests, 13 + (1 << 32));
        assert_eq!(f.stats.terms_evaluated, u32::MAX as u64 + 5);
        assert!(tile_overflowed(flags));
        assert!(!coarse_overflowed(flags));
        assert!(coarse_overflowed(FLAG_COARSE_OVERFLOW));
        // The image alone: depth and normals left empty, the same image and counters.
        let mut g2 = f.clone();
        let flags2 = unpack_frame_into(
            GpuOutput {
                geometry: None,
                ..out
            },
            w,
            h,
            &mut g2,
        )
        .unwrap();
        assert_eq!(flags2, flags);
        assert!(g2.depth.is_empty() && g2.normals.is_empty());
        assert_eq!((g2.rgba.clone(), g2.stats), (f.rgba.clone(), f.stats));
        assert!(matches!(
            unpack_frame(out, 10, 1),
            Err(PackError::ShortOutput { .. })
        ));
        // 17 x 1 needs three workgroups' records.
        let ib17 = words_to_bytes(&[0u32; 17]);
        let short = GpuOutput {
            image: &ib17,
            geometry: None,
            groups: &gb,
        };
        assert!(matches!(
            unpack_frame(short, 17, 1),
            Err(PackError::ShortOutput { .. })
        ));
    }

    /// Depth and normals of a large image (decoded on several threads) land on their pixels.
    #[test]
    fn parallel_geometry_decode_keeps_pixel_order() {
        let (w, h) = (700u32, 300u32);
        let n = (w * h) as usize;
        let px: Vec<GpuPixel> = (0..n)
            .map(|i| GpuPixel {
                depth: i as f32,
                normal: [i as f32, -(i as f32), 0.5],
            })
            .collect();
        let ib = vec![0u8; n * 4];
        let pb = words_to_bytes(&struct_words(&px));
        let (gx, gy) = (w.div_ceil(WORKGROUP_X), h.div_ceil(WORKGROUP_Y));
        let gb = vec![0u8; (gx * gy * GROUP_WORDS * 4) as usize];
        let out = GpuOutput {
            image: &ib,
            geometry: Some(&pb),
            groups: &gb,
        };
        let (f, _) = unpack_frame(out, w, h).unwrap();
        for i in (0..n).step_by(997).chain([n - 1]) {
            assert_eq!(f.depth[i], i as f32, "pixel {i}");
            assert_eq!(f.normals[i], [i as f32, -(i as f32), 0.5]);
        }
    }
}
