//! The data of a packet: its rays (pixels and origins), what its lanes share, and what it
//! resolved.

use std::mem::MaybeUninit;

use fbs_core::bound::Counters;
use fbs_core::glam::DVec3;
use fbs_core::{FlatPert, FlatScene, Quadric, Ray};

use super::width::Simd;
use crate::ray::ONE_OBJECT_MAX;
use crate::shade::Shader;

/// Most rays per packet (the AVX-512 width).
pub const MAX_LANES: usize = 8;

pub(super) type L = [f64; MAX_LANES];

/// The rays of a packet: their pixels and the x and y of their origins (lanes `n..` repeat
/// lane 0). The origins' z and the segment `[s0, s1]` are the same for every ray of a cell
/// (parallel rays entering the bounds through the same face), given with the packet. Under
/// the perspective camera ([`Shared::rays`]) every origin is the eye, each lane's direction,
/// entry and exit come from its ray, and `[s0, s1]` is the cell's depth range, which each
/// lane clips to its ray's segment.
#[derive(Clone, Copy)]
pub(crate) struct Packet {
    pub n: usize,
    /// Lanes of the packet's width.
    pub cap: usize,
    /// Pixel index in the tile.
    pub idx: [u32; MAX_LANES],
    /// Pixel index in the frame.
    pub fi: [usize; MAX_LANES],
    pub x: L,
    pub y: L,
    /// The common origin z and segment of the rays.
    pub z: f64,
    pub s0: f64,
    pub s1: f64,
}

impl Packet {
    pub fn new(simd: Simd, z: f64, s0: f64, s1: f64) -> Self {
        Packet {
            n: 0,
            cap: simd.lanes(),
            idx: [0; MAX_LANES],
            fi: [0; MAX_LANES],
            x: [0.0; MAX_LANES],
            y: [0.0; MAX_LANES],
            z,
            s0,
            s1,
        }
    }

    /// Add a ray; true when the packet is full.
    #[inline(always)]
    pub fn push(&mut self, idx: u32, fi: usize, x: f64, y: f64) -> bool {
        let k = self.n;
        self.idx[k] = idx;
        self.fi[k] = fi;
        self.x[k] = x;
        self.y[k] = y;
        self.n += 1;
        self.n == self.cap
    }

    /// Fill the unused lanes with lane 0 (their results are ignored).
    #[inline]
    pub(super) fn pad(&mut self) {
        for k in self.n..MAX_LANES {
            self.x[k] = self.x[0];
            self.y[k] = self.y[0];
        }
    }
}

/// What a packet resolved: per lane, whether it hit (bit k of `hit`), and the hit's depth,
/// normal and colour.
pub(crate) struct Resolved {
    pub hit: u32,
    pub t: L,
    pub n: [L; 3],
    /// The albedo of the hits, where the scene has per-term colours ([`Shared::paint`]):
    /// [`fbs_core::paint::Paint`]'s blend at the hit, lane by lane.
    pub albedo: [L; 3],
    /// The colours of the hits, where `shaded`.
    pub rgba: [[u8; 4]; MAX_LANES],
    /// Whether `rgba` holds the hits' colours: the orthographic closed-form packets, and the
    /// other packets of which at least half the lanes hit ([`super::hits::finish`]; under the
    /// perspective camera the monotone and searched ones, [`super::hits::finish_p`]); the
    /// other hits are shaded through a [`super::ShadeQueue`].
    pub shaded: bool,
}

/// The constant data of a packet solve: the object, its perturbations active in the cell, the
/// rays (the orthographic -z and their common entry face, or the perspective camera's rays)
/// and the shading.
pub(crate) struct Shared<'a> {
    /// The object's base quadric.
    pub base: &'a Quadric,
    /// The active perturbations of the object.
    pub perts: &'a [&'a fbs_core::FlatPert],
    /// Albedo of the object.
    pub albedo: [f64; 3],
    /// The scene's per-term colours (`None`: it has none, every hit takes `albedo`); with
    /// them the packets blend each hit's albedo ([`Resolved::albedo`]).
    pub paint: Option<TermColors<'a>>,
    /// Entry parameter of the rays into the bounds (the same for every orthographic ray).
    pub tmin: f64,
    /// Outward normal of the entry face.
    pub entry_normal: [f64; 3],
    /// The perspective camera's rays of the tile, by pixel index in the tile (`Packet::idx`):
    /// the lanes' directions, segments and entry faces (`tmin` and `entry_normal` unused);
    /// `None` for the orthographic rays along -z.
    pub rays: Option<&'a [Ray]>,
    /// Under the perspective camera, the base quadric and then each of `perts` at the eye
    /// (every ray's origin); empty for the orthographic rays.
    pub eye: &'a [super::terms::AtEye],
    /// Depth precision (Newton's tolerance is far below it).
    pub eps: f64,
    pub shader: &'a Shader,
    /// The packets' width.
    pub simd: Simd,
    /// Whether a search starts at the two halves of its segment (`Policy::split_root` of `crate::tile`).
    pub split_root: bool,
}

/// The per-term colours of a scene ([`FlatScene::term_colors`]), looked up by perturbation.
#[derive(Clone, Copy)]
pub(crate) struct TermColors<'a> {
    scene: &'a FlatScene,
    colors: &'a [DVec3],
}

impl<'a> TermColors<'a> {
    /// The scene's colours, `None` where it has none.
    pub fn of(scene: &'a FlatScene) -> Option<Self> {
        let colors = scene.term_colors.as_deref()?;
        Some(TermColors { scene, colors })
    }

    /// The colour of perturbation `p` (one of the scene's).
    #[inline(always)]
    pub fn color(&self, p: &FlatPert) -> DVec3 {
        self.colors[self.scene.pert_index(p)]
    }
}

impl Resolved {
    pub fn new() -> Self {
        Resolved {
            hit: 0,
            t: [0.0; MAX_LANES],
            n: [[0.0; MAX_LANES]; 3],
            albedo: [[0.0; MAX_LANES]; 3],
            rgba: [[0; 4]; MAX_LANES],
            shaded: false,
        }
    }
}

/// Count a packet's work like the scalar path: one cell and the surface's terms per ray.
#[inline]
pub(crate) fn count(shared: &Shared, p: &Packet, counters: &mut Counters) {
    counters.cells += p.n as u64;
    counters.terms += p.n as u64 * (1 + shared.perts.len() as u64);
}

/// The perturbations of `active` that belong to object `o` (in the order of `active`),
/// written into `out` (no slot is written twice, none initialised in
/// vain); `None` when they are more than [`ONE_OBJECT_MAX`] (the scalar path then takes the
/// cell).
pub(crate) fn perts_of<'a, 'b>(
    scene: &'a FlatScene,
    o: u32,
    active: &[u32],
    out: &'b mut [MaybeUninit<&'a fbs_core::FlatPert>; ONE_OBJECT_MAX],
) -> Option<&'b [&'a fbs_core::FlatPert]> {
    let mut n = 0;
    for &i in active {
        let p = &scene.perts[i as usize];
        if p.object != o {
            continue;
        }
        if n == ONE_OBJECT_MAX {
            return None;
        }
        out[n].write(p);
        n += 1;
    }
    // SAFETY: the first n slots were written just above.
    Some(unsafe { std::slice::from_raw_parts(out.as_ptr().cast(), n) })
}
