//! The host side of a frame that every GPU backend shares, free of any GPU API: which buffer
//! sits at which binding and how the host uses it ([`BINDINGS`]), what a frame needs (buffer
//! sizes, dispatch sizes: [`FramePlan`]) checked against a device's limits given as plain
//! numbers ([`Limits`]), the scene buffers' contents and when they must be written again
//! ([`ScenePlan`], [`SceneStamp`]), and what the read-back output says ([`Host::finish`]:
//! the flags, the loop-cap error; [`pass_times`]: the timestamps).
//!
//! A backend keeps one [`Host`] with its per-frame state and adds only its API's glue:
//! creating and binding buffers of the sizes the plan gives, writing the scene when
//! [`Host::scene_to_upload`] says so, recording the dispatches of [`FramePlan::dispatches`],
//! waiting and mapping what it reads back.

use super::pack::{GpuOutput, GpuParams, GpuScene, GpuStruct, PackError};
use super::{KernelKey, FLAG_LOOP_CAP, GROUP_COARSE, GROUP_WORDS, WORKGROUP_X, WORKGROUP_Y};
use crate::flat::{FlatScene, Op};
use crate::raycaster::{Frame, RenderError, View};

/// Binding numbers of the kernel's buffers (all in group 0), as `layout.wgsl` declares them
/// (the generated header names them `BINDING_*`).
pub mod binding {
    /// The uniform block ([`GpuParams`](super::GpuParams)).
    pub const PARAMS: u32 = 0;
    /// The objects.
    pub const OBJECTS: u32 = 1;
    /// The perturbations.
    pub const PERTS: u32 = 2;
    /// The set-operation program.
    pub const PROGRAM: u32 = 3;
    /// Depth and normals, one record a pixel when asked for.
    pub const PIXELS: u32 = 4;
    /// The coarse tiles' lists (written by the cull pass, read by the pixel pass).
    pub const TILES: u32 = 5;
    /// The RGBA8 image.
    pub const IMAGE: u32 = 6;
    /// The pixel-pass workgroups' counter records.
    pub const GROUPS: u32 = 7;
    /// The per-term colours.
    pub const COLORS: u32 = 8;
    /// The tile queue of a frame that splits its tiles between the pixel passes
    /// ([`KernelKey::split`](super::super::KernelKey::split)): the two passes' indirect
    /// dispatch arguments and coarse tile lists.
    pub const QUEUE: u32 = 9;
    /// Bindings in all (numbered from 0, none skipped).
    pub const COUNT: usize = 10;
}

/// How the kernel accesses a buffer.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Access {
    /// A uniform block.
    Uniform,
    /// A read-only storage buffer.
    Read,
    /// A read-write storage buffer.
    ReadWrite,
}

/// How the host uses a buffer.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Flow {
    /// Written by the host when the scene changes ([`ScenePlan`]).
    Scene,
    /// Written by the host every frame (the uniform block).
    Frame,
    /// Written by the kernel and read back by the host.
    Readback,
    /// Written and read by the kernel alone (never mapped).
    Device,
    /// Written and read by the kernel, and read as indirect dispatch arguments (the tile
    /// queue).
    Indirect,
}

/// One buffer of the kernel's bind group.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Binding {
    /// Its binding number (group 0).
    pub binding: u32,
    /// The variable's name in `layout.wgsl`.
    pub wgsl: &'static str,
    /// What it holds, in words for messages.
    pub what: &'static str,
    /// How the kernel accesses it.
    pub access: Access,
    /// How the host uses it.
    pub flow: Flow,
}

/// Every buffer of the bind group, in binding order (`BINDINGS[b].binding == b`).
pub const BINDINGS: [Binding; binding::COUNT] = {
    use Access::*;
    use Flow::*;
    const fn b(
        binding: u32,
        wgsl: &'static str,
        what: &'static str,
        a: Access,
        f: Flow,
    ) -> Binding {
        Binding {
            binding,
            wgsl,
            what,
            access: a,
            flow: f,
        }
    }
    [
        b(
            binding::PARAMS,
            "params",
            "the parameter block",
            Uniform,
            Frame,
        ),
        b(
            binding::OBJECTS,
            "objects",
            "the object buffer",
            Read,
            Scene,
        ),
        b(
            binding::PERTS,
            "perts",
            "the perturbation buffer",
            Read,
            Scene,
        ),
        b(
            binding::PROGRAM,
            "program",
            "the set-operation program",
            Read,
            Scene,
        ),
        b(
            binding::PIXELS,
            "pixels",
            "the depth and normals",
            ReadWrite,
            Readback,
        ),
        b(
            binding::TILES,
            "tiles",
            "the coarse tile lists",
            ReadWrite,
            Device,
        ),
        b(binding::IMAGE, "image", "the image", ReadWrite, Readback),
        b(
            binding::GROUPS,
            "groups",
            "the workgroups' counters",
            ReadWrite,
            Readback,
        ),
        b(
            binding::COLORS,
            "term_colors",
            "the per-term colours",
            Read,
            Scene,
        ),
        b(
            binding::QUEUE,
            "tile_queue",
            "the tile queue",
            ReadWrite,
            Indirect,
        ),
    ]
};

/// The bytes a buffer holding `bytes` bytes is made with: at least 16, a multiple of 16 (a
/// binding is never empty, and every size is a multiple of the copy alignments).
pub fn buffer_size(bytes: u64) -> u64 {
    bytes.max(16).next_multiple_of(16)
}

/// Whether a buffer of binding `b` made with `cap` bytes can hold a frame's `bytes`: it is
/// large enough, and, for a buffer only the kernel uses (the coarse tile lists, sized from
/// recent frames' counts: [`CoarseSizing`]), not more than [`SHRINK_RATIO`] times too large,
/// so that its memory goes back once a spike of long lists has passed. The other buffers
/// only grow (their sizes follow the image, which a viewer changes back and forth).
pub fn keep_buffer(b: &Binding, cap: u64, bytes: u64) -> bool {
    let size = buffer_size(bytes);
    cap >= size && (b.flow != Flow::Device || cap <= SHRINK_RATIO * size)
}

/// How many times larger than a frame needs the coarse tile buffer may stay ([`keep_buffer`]).
pub const SHRINK_RATIO: u64 = 4;

impl From<PackError> for RenderError {
    /// The error a backend reports for a scene or view the kernel cannot take.
    fn from(e: PackError) -> Self {
        match e {
            PackError::View(v) => RenderError::View(v),
            PackError::TooManyLights(_)
            | PackError::ProgramTooDeep(_)
            | PackError::TooMany { .. }
            | PackError::NotFinite(_) => RenderError::Limit(e.to_string()),
            PackError::ShortOutput { .. } => RenderError::Backend(e.to_string()),
        }
    }
}

/// A device's limits that a frame is checked against, as plain numbers, with the device's own
/// names of them for messages.
#[derive(Clone, Debug, PartialEq)]
pub struct Limits {
    /// What the device is called in messages ("adapter", "device").
    pub device: &'static str,
    /// Largest storage buffer that can be made and bound, in bytes.
    pub max_storage: u64,
    /// The device's limits behind `max_storage`, as "name = value" (for messages).
    pub storage_names: String,
    /// Largest uniform block, in bytes.
    pub max_uniform: u64,
    /// The device's name of `max_uniform`.
    pub uniform_name: &'static str,
    /// Most workgroups a dispatch may have across and down.
    pub max_groups: [u32; 2],
    /// The device's name of `max_groups`.
    pub groups_name: &'static str,
}

impl Limits {
    /// Check that a storage buffer of `bytes` bytes ([`buffer_size`] applied) fits.
    pub fn check_storage(&self, what: &str, bytes: u64) -> Result<(), RenderError> {
        let bytes = buffer_size(bytes);
        if bytes > self.max_storage {
            return Err(RenderError::Limit(format!(
                "{what} needs {bytes} bytes, but this {} allows at most {} bytes per storage \
                 buffer ({})",
                self.device, self.max_storage, self.storage_names
            )));
        }
        Ok(())
    }

    /// Check that the uniform block fits.
    pub fn check_uniform(&self, bytes: u64) -> Result<(), RenderError> {
        if bytes > self.max_uniform {
            return Err(RenderError::Limit(format!(
                "the parameter block needs {bytes} bytes; {} is {}",
                self.uniform_name, self.max_uniform
            )));
        }
        Ok(())
    }

    /// Check a dispatch of `groups` workgroups of `pixels` pixels each (across, down).
    pub fn check_dispatch(&self, groups: [u32; 2], pixels: [u32; 2]) -> Result<(), RenderError> {
        let [mx, my] = self.max_groups;
        if groups[0] > mx || groups[1] > my {
            return Err(RenderError::Limit(format!(
                "the image needs {} x {} workgroups of {} x {} pixels; this {} dispatches at \
                 most {mx} x {my} ({})",
                groups[0], groups[1], pixels[0], pixels[1], self.device, self.groups_name
            )));
        }
        Ok(())
    }
}

/// What identifies the contents of the scene buffers: the lengths and a 64-bit hash of the
/// bits of every field they are packed from (objects, perturbations, program, per-term
/// colours; lights, background and bounds go to the uniform block, written every frame).
/// One pass over the scene and no copy of it: a backend keeps the stamp of what it uploaded
/// and uploads again when a frame's scene has another (a scene changed in place included).
/// Bits, not values, are compared: `-0.0` and `0.0` differ, and a NaN equals itself.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SceneStamp {
    lens: [usize; 4],
    stack_depth: usize,
    hash: u64,
}

/// The hash of a stamp: each record's pairs of words folded into four lanes in turn (the
/// 128-bit product of the pair, the first word mixed with its lane, folded to 64 bits: the
/// bulk loop of wyhash and foldhash), the lanes folded together at the end. Four independent lanes keep one pass
/// over the scene cheaper than comparing it with a copy.
struct Fold {
    lanes: [u64; 4],
    pairs: u64,
}

/// The lanes' seeds and the pair's second-word key (digits of pi).
const FOLD_SEEDS: [u64; 5] = [
    0x243f_6a88_85a3_08d3,
    0x1319_8a2e_0370_7344,
    0xa409_3822_299f_31d0,
    0x082e_fa98_ec4e_6c89,
    0x4528_21e6_38d0_1377,
];

fn fold(a: u64, b: u64) -> u64 {
    let p = a as u128 * b as u128;
    p as u64 ^ (p >> 64) as u64
}

impl Fold {
    fn new() -> Self {
        Fold {
            lanes: [FOLD_SEEDS[0], FOLD_SEEDS[1], FOLD_SEEDS[2], FOLD_SEEDS[3]],
            pairs: 0,
        }
    }

    /// Fold a record of words (an even number of them: pad with 0).
    fn words<const N: usize>(&mut self, w: [u64; N]) {
        const { assert!(N.is_multiple_of(2)) };
        for (i, pair) in w.chunks_exact(2).enumerate() {
            let l = &mut self.lanes[i % 4];
            *l = fold(pair[0] ^ *l, pair[1] ^ FOLD_SEEDS[4]);
        }
        self.pairs += N as u64 / 2;
    }

    fn finish(self) -> u64 {
        let [a, b, c, d] = self.lanes;
        let h =
            fold(a ^ FOLD_SEEDS[2], b ^ FOLD_SEEDS[3]) ^ fold(c ^ FOLD_SEEDS[0], d ^ self.pairs);
        fold(h ^ FOLD_SEEDS[1], FOLD_SEEDS[4])
    }
}

impl SceneStamp {
    /// The stamp of `scene`'s scene-buffer contents.
    pub fn of(scene: &FlatScene) -> SceneStamp {
        let mut h = Fold::new();
        let bits = |x: &[f64; 10]| x.map(f64::to_bits);
        for o in &scene.objects {
            let [q0, q1, q2, q3, q4, q5, q6, q7, q8, q9] = bits(&o.base.c);
            let [r, g, b] = o.color.to_array().map(f64::to_bits);
            let range = u64::from(o.first) | u64::from(o.count) << 32;
            h.words([q0, q1, q2, q3, q4, q5, q6, q7, q8, q9, r, g, b, range]);
        }
        for p in &scene.perts {
            let [q0, q1, q2, q3, q4, q5, q6, q7, q8, q9] = bits(&p.q.c);
            h.words([
                q0,
                q1,
                q2,
                q3,
                q4,
                q5,
                q6,
                q7,
                q8,
                q9,
                p.f.to_bits(),
                u64::from(p.object),
            ]);
        }
        for op in &scene.program {
            h.words(match *op {
                Op::Push(o) => [0, u64::from(o)],
                Op::Union => [1, 0],
                Op::Intersect => [2, 0],
                Op::Diff => [3, 0],
            });
        }
        for c in scene.term_colors.as_deref().unwrap_or(&[]) {
            let [r, g, b] = c.to_array().map(f64::to_bits);
            h.words([r, g, b, 0]);
        }
        SceneStamp {
            lens: [
                scene.objects.len(),
                scene.perts.len(),
                scene.program.len(),
                scene.term_colors.as_ref().map_or(usize::MAX, Vec::len),
            ],
            stack_depth: scene.stack_depth,
            hash: h.finish(),
        }
    }
}

/// The scene buffers' contents, packed and checked: what a backend writes when the scene
/// changed.
#[derive(Clone, Debug)]
pub struct ScenePlan {
    /// The stamp of the scene they come from.
    pub stamp: SceneStamp,
    /// The bytes of each scene buffer ([`Flow::Scene`]), by binding.
    pub buffers: [(Binding, Vec<u8>); 4],
}

impl ScenePlan {
    /// Pack `scene` (its stamp given) and check every buffer against `limits`.
    pub fn new(
        scene: &FlatScene,
        stamp: SceneStamp,
        limits: &Limits,
    ) -> Result<ScenePlan, RenderError> {
        let packed = GpuScene::pack(scene)?;
        let bytes = super::pack::words_to_bytes;
        let buffers = [
            (
                BINDINGS[binding::OBJECTS as usize],
                bytes(&packed.object_words()),
            ),
            (
                BINDINGS[binding::PERTS as usize],
                bytes(&packed.pert_words()),
            ),
            (
                BINDINGS[binding::PROGRAM as usize],
                bytes(&packed.program_words()),
            ),
            (
                BINDINGS[binding::COLORS as usize],
                bytes(&packed.color_words()),
            ),
        ];
        for (b, data) in &buffers {
            let what = if b.binding == binding::PERTS {
                format!("{} ({} perturbations)", b.what, packed.perts.len())
            } else {
                b.what.to_string()
            };
            limits.check_storage(&what, data.len() as u64)?;
        }
        Ok(ScenePlan { stamp, buffers })
    }
}

/// What one frame needs: the uniform block, the size of every per-frame buffer, the dispatch
/// of each pass, and whether depth and normals come back.
#[derive(Clone, Debug)]
pub struct FramePlan {
    /// The uniform block.
    pub params: GpuParams,
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// Whether the pixel pass writes depth and normals and the host reads them back.
    pub geometry: bool,
    /// Whether the image comes back to the host (else it stays on the device).
    pub image_to_host: bool,
    /// The kernel this frame runs ([`KernelKey::of`] its uniform block): the pipelines to
    /// bind, and whether the cull pass is dispatched ([`KernelKey::culls`]).
    pub key: KernelKey,
}

impl FramePlan {
    /// The plan of a frame of `scene` for `view`: `coarse_capacity` limits the coarse tiles'
    /// lists (None: the default), `geometry` asks for depth and normals, `image_to_host`
    /// says whether the image is read back (without it no depth and normals either).
    pub fn new(
        scene: &FlatScene,
        view: &View,
        coarse_capacity: Option<u32>,
        geometry: bool,
        image_to_host: bool,
    ) -> Result<FramePlan, RenderError> {
        let mut params = super::pack_params(scene, view)?;
        if let Some(cap) = coarse_capacity {
            params.limit_coarse_capacity(cap);
        }
        let geometry = geometry && image_to_host;
        params.set_geometry(geometry);
        Ok(FramePlan {
            key: KernelKey::of(&params),
            params,
            width: view.width,
            height: view.height,
            geometry,
            image_to_host,
        })
    }

    /// Bytes the frame's contents of a per-frame buffer take (before [`buffer_size`]); None
    /// for the scene buffers ([`ScenePlan`]).
    pub fn bytes(&self, b: u32) -> Option<u64> {
        let p = &self.params;
        Some(match b {
            binding::PARAMS => GpuParams::SIZE as u64,
            binding::PIXELS => p.pixel_bytes(),
            binding::TILES => p.tile_bytes(),
            binding::IMAGE => p.image_bytes(),
            binding::GROUPS => p.group_bytes(),
            binding::QUEUE => p.queue_bytes(),
            _ => return None,
        })
    }

    /// The per-frame buffers and their bytes, in binding order.
    pub fn buffers(&self) -> impl Iterator<Item = (Binding, u64)> + '_ {
        BINDINGS
            .iter()
            .filter_map(|b| self.bytes(b.binding).map(|n| (*b, n)))
    }

    /// What the host reads back, in this order: the image (where it comes to the host), the
    /// counters, depth and normals (where asked for); with their bytes.
    pub fn reads(&self) -> impl Iterator<Item = (Binding, u64)> + '_ {
        let want = [
            (binding::IMAGE, self.image_to_host),
            (binding::GROUPS, true),
            (binding::PIXELS, self.geometry),
        ];
        want.into_iter().filter(|w| w.1).map(|(b, _)| {
            (
                BINDINGS[b as usize],
                self.bytes(b).expect("a per-frame buffer"),
            )
        })
    }

    /// The dispatches, in order: (entry point, workgroups across and down, pixels a
    /// workgroup covers).
    /// The cull pass is in the list even where it is not dispatched ([`KernelKey::culls`]).
    pub fn dispatches(&self) -> [(&'static str, [u32; 2], [u32; 2]); 2] {
        let (cx, cy) = self.params.coarse_tiles();
        let (gx, gy) = self.params.pixel_groups();
        let [cull, pixel] = self.key.entry_points();
        [
            (cull, [cx, cy], [super::COARSE_X, super::COARSE_Y]),
            (pixel, [gx, gy], [WORKGROUP_X, WORKGROUP_Y]),
        ]
    }

    /// Check every per-frame buffer and dispatch against `limits`.
    pub fn check(&self, limits: &Limits) -> Result<(), RenderError> {
        for (b, bytes) in self.buffers() {
            match b.access {
                Access::Uniform => limits.check_uniform(bytes)?,
                _ if b.binding == binding::TILES => limits.check_storage(
                    &format!(
                        "{} of a {}x{} image ({} entries a coarse tile)",
                        b.what, self.width, self.height, self.params.coarse[2]
                    ),
                    bytes,
                )?,
                _ => limits.check_storage(
                    &format!("{} of a {}x{} image", b.what, self.width, self.height),
                    bytes,
                )?,
            }
        }
        for (_, groups, pixels) in self.dispatches() {
            limits.check_dispatch(groups, pixels)?;
        }
        if self.key.split {
            // The indirect dispatches: rows of QUEUE_ROW workgroups, every tile in one of
            // them at most.
            let (gx, gy) = self.params.pixel_groups();
            let rows = (gx as u64 * gy as u64).div_ceil(super::QUEUE_ROW as u64);
            limits.check_dispatch(
                [super::QUEUE_ROW, u32::try_from(rows).unwrap_or(u32::MAX)],
                [WORKGROUP_X, WORKGROUP_Y],
            )?;
        }
        Ok(())
    }

    /// The uniform block's bytes.
    pub fn params_bytes(&self) -> Vec<u8> {
        super::pack::words_to_bytes(&self.params.to_words())
    }

    /// The coarse tiles' list capacity of this frame (entries a coarse tile).
    pub fn coarse_capacity(&self) -> u32 {
        self.params.coarse[2]
    }

    /// The largest coarse capacity the kernel takes for this frame's scene: one entry a
    /// perturbation, at most [`super::COARSE_LIST_MAX`].
    pub fn largest_coarse(&self) -> u32 {
        self.params.counts[1].min(super::COARSE_LIST_MAX)
    }

    /// Decode what the kernel wrote into `out`: with the image come back ([`GpuOutput`]), the
    /// whole frame; else (`output.image` ignored) the size and counters, pixels, depth and
    /// normals left empty. Returns the frame's flags and list lengths, for [`Host::finish`].
    pub fn decode(&self, output: GpuOutput<'_>, out: &mut Frame) -> Result<Counts, RenderError> {
        let (w, h) = (self.width, self.height);
        let coarse = output
            .groups
            .chunks_exact(GROUP_WORDS as usize * 4)
            .map(|r| {
                let at = GROUP_COARSE as usize * 4;
                u32::from_le_bytes(r[at..at + 4].try_into().expect("4 bytes"))
            })
            .max()
            .unwrap_or(0);
        let flags = if self.image_to_host {
            let output = GpuOutput {
                geometry: output.geometry.filter(|_| self.geometry),
                ..output
            };
            super::unpack_frame_into(output, w, h, out)?
        } else {
            let (stats, flags) = super::unpack_counters(output.groups, w, h)?;
            out.width = w;
            out.height = h;
            out.rgba.clear();
            out.depth.clear();
            out.normals.clear();
            out.stats = stats;
            flags
        };
        Ok(Counts {
            flags,
            coarse,
            coarse_capacity: self.coarse_capacity(),
            coarse_bytes: self.params.tile_bytes(),
        })
    }
}

/// The frame's GPU time and each pass's, in ms, from the four timestamps (start and end of
/// the cull pass, then of the pixel pass) in ticks of `period_ns` nanoseconds, counters of
/// the bits in `mask` (they may wrap); `None` where they are missing (a first one of zero) or
/// out of order.
pub fn pass_times(t: [u64; 4], period_ns: f64, mask: u64) -> Option<(f64, [f64; 2])> {
    let span = |a: u64, b: u64| b.wrapping_sub(a) & mask;
    let [a0, a1, b0, b1] = t;
    let parts = [span(a0, a1), span(a1, b0), span(b0, b1)];
    let total = span(a0, b1);
    let ordered = parts
        .iter()
        .try_fold(0u64, |s, &p| s.checked_add(p))
        .is_some_and(|s| s == total);
    let ms = |d: u64| d as f64 * period_ns / 1e6;
    (a0 != 0 && ordered).then(|| (ms(total), [ms(parts[0]), ms(parts[2])]))
}

/// What a decoded frame says about itself beyond the [`Frame`]: its flags and how long its
/// capacity-limited lists were ([`FramePlan::decode`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Counts {
    /// OR of the pixels' `FLAG_*` bits.
    pub flags: u32,
    /// The longest coarse tile list: how many perturbations passed the cull of the coarse tile
    /// where most did (beyond the capacity where that tile overflowed).
    pub coarse: u32,
    /// The coarse lists' capacity the frame ran with (entries a coarse tile).
    pub coarse_capacity: u32,
    /// Bytes of the coarse tile buffer the frame needed.
    pub coarse_bytes: u64,
}

/// Entries a coarse tile's list starts with before any frame has said how long the lists
/// are (1 KiB a coarse tile), and the least it shrinks to.
pub const COARSE_START: u32 = 256;

/// Frames whose longest coarse list sizes the next frame's capacity: a spike of long lists
/// keeps its capacity for this many frames, then the capacity follows the shorter lists.
pub const SIZING_FRAMES: usize = 16;

/// The capacity of the coarse tiles' lists (the one buffer of a frame whose size is not fixed
/// by the image and the scene): sized from the longest list of the last [`SIZING_FRAMES`]
/// frames with a quarter of headroom (a multiple of 64 entries), never below the floor
/// ([`COARSE_START`] unless [`reset`](Self::reset)), never above the largest the kernel takes
/// (the number of perturbations, [`super::COARSE_LIST_MAX`], and the
/// [`limit`](Self::limit)). A frame in which a coarse tile overflowed a capacity below that
/// largest one is rendered again with the list's length ([`Host::finish`]), so every frame
/// that comes back is the one of the full capacity.
#[derive(Clone, Debug)]
pub struct CoarseSizing {
    /// Largest capacity (None: [`super::COARSE_LIST_MAX`]). Below the lists' lengths, coarse
    /// tiles overflow and their tiles scan every perturbation (exact, slower), and no frame is
    /// rendered again: tests use it to exercise that path.
    pub limit: Option<u32>,
    floor: u32,
    recent: [u32; SIZING_FRAMES],
    at: usize,
    regrows: u64,
    last: Counts,
}

impl Default for CoarseSizing {
    fn default() -> Self {
        CoarseSizing {
            limit: None,
            floor: COARSE_START,
            recent: [0; SIZING_FRAMES],
            at: 0,
            regrows: 0,
            last: Counts::default(),
        }
    }
}

/// The capacity the sizing gives for lists of `n` entries: a quarter more, a multiple of 64.
fn with_headroom(n: u32) -> u32 {
    n.saturating_add(n / 4).saturating_add(63) / 64 * 64
}

impl CoarseSizing {
    /// The capacity of the next frame (the largest its scene allows given: `largest`).
    pub fn capacity(&self, largest: u32) -> u32 {
        let longest = self.recent.iter().copied().max().unwrap_or(0);
        let largest = self.limit.map_or(largest, |l| largest.min(l));
        self.floor.max(with_headroom(longest)).min(largest)
    }

    /// Forget the lengths of earlier frames and start again from `floor` entries, the least
    /// capacity from then on (tests use a tiny one to make frames overflow and be rendered
    /// again).
    pub fn reset(&mut self, floor: u32) {
        self.floor = floor;
        self.recent = [0; SIZING_FRAMES];
    }

    /// Record a decoded frame; true when it must be rendered again: a coarse tile overflowed
    /// a capacity that was below the largest (`largest`, the scene's). A frame rendered again
    /// counts once among the recent frames.
    fn record(&mut self, c: Counts, largest: u32) -> bool {
        self.last = c;
        self.recent[self.at] = c.coarse;
        let largest = self.limit.map_or(largest, |l| largest.min(l));
        let again = c.coarse > c.coarse_capacity && c.coarse_capacity < largest;
        if again {
            self.regrows += 1;
        } else {
            self.at = (self.at + 1) % SIZING_FRAMES;
        }
        again
    }

    /// The last frame's lists: its capacity, its longest list and its buffer's bytes.
    pub fn last(&self) -> Counts {
        self.last
    }

    /// How many frames were rendered again because a coarse list overflowed.
    pub fn regrows(&self) -> u64 {
        self.regrows
    }
}

/// The per-frame state of a GPU backend that is not its API's: the options of later frames,
/// the sizing of the coarse lists, the last frame's flags, and the stamp of the scene in the
/// scene buffers.
#[derive(Clone, Debug)]
pub struct Host {
    /// The coarse tiles' list capacity, from recent frames (and its limit).
    pub coarse: CoarseSizing,
    /// Whether frames read back depth and normals (else only the image and the counters).
    pub geometry: bool,
    /// OR of the pixels' `FLAG_*` bits of the last frame.
    pub last_flags: u32,
    uploaded: Option<SceneStamp>,
    uploads: u64,
}

impl Default for Host {
    fn default() -> Self {
        Host {
            coarse: CoarseSizing::default(),
            geometry: true,
            last_flags: 0,
            uploaded: None,
            uploads: 0,
        }
    }
}

impl Host {
    /// The plan of a frame (see [`FramePlan::new`]), checked against `limits`.
    pub fn plan(
        &self,
        scene: &FlatScene,
        view: &View,
        image_to_host: bool,
        limits: &Limits,
    ) -> Result<FramePlan, RenderError> {
        let mut plan = FramePlan::new(scene, view, None, self.geometry, image_to_host)?;
        let largest = plan.coarse_capacity();
        plan.params
            .limit_coarse_capacity(self.coarse.capacity(largest));
        plan.check(limits)?;
        Ok(plan)
    }

    /// What to write to the scene buffers for `scene`: None when they hold it already.
    /// Forgets what they held (a failed write leaves them unknown); the backend calls
    /// [`uploaded`](Self::uploaded) once the write has reached the device.
    pub fn scene_to_upload(
        &mut self,
        scene: &FlatScene,
        limits: &Limits,
    ) -> Result<Option<ScenePlan>, RenderError> {
        let stamp = SceneStamp::of(scene);
        if self.uploaded == Some(stamp) {
            return Ok(None);
        }
        self.uploaded = None;
        ScenePlan::new(scene, stamp, limits).map(Some)
    }

    /// The scene buffers hold the scene of `stamp`.
    pub fn uploaded(&mut self, stamp: SceneStamp) {
        self.uploaded = Some(stamp);
        self.uploads += 1;
    }

    /// The scene buffers hold nothing known (they were lost or made anew).
    pub fn forget_scene(&mut self) {
        self.uploaded = None;
    }

    /// How many times the scene buffers were written.
    pub fn scene_uploads(&self) -> u64 {
        self.uploads
    }

    /// The end of a frame of `plan` whose output was decoded as `counts`: the flags kept for
    /// [`tile_overflowed`](Self::tile_overflowed) and
    /// [`coarse_overflowed`](Self::coarse_overflowed), the lists' lengths for the next frames'
    /// capacity. Returns true when the frame must be rendered again (planned anew: a coarse
    /// list overflowed a capacity that can grow; the next plan holds it). A frame where a
    /// driver's loop cap ended loops early ([`FLAG_LOOP_CAP`]) is an error (`device`: its
    /// name).
    pub fn finish(
        &mut self,
        plan: &FramePlan,
        counts: Counts,
        device: &str,
    ) -> Result<bool, RenderError> {
        self.last_flags = counts.flags;
        let again = self.coarse.record(counts, plan.largest_coarse());
        if counts.flags & FLAG_LOOP_CAP != 0 && !again {
            return Err(super::loop_cap_error(device));
        }
        Ok(again)
    }

    /// Whether a tile of the last frame overflowed its perturbation list.
    pub fn tile_overflowed(&self) -> bool {
        super::pack::tile_overflowed(self.last_flags)
    }

    /// Whether a coarse tile of the last frame overflowed its list.
    pub fn coarse_overflowed(&self) -> bool {
        super::pack::coarse_overflowed(self.last_flags)
    }
}

/// Most renders of one frame: the first, and one again with the capacity its lists needed
/// (which holds them: the same frame gives the same lists); more only where the lists'
/// lengths change from one render of a frame to the next, which they do not.
pub const RENDERS_PER_FRAME: u32 = 3;

/// Render a frame with `render` (true: render it again, [`Host::finish`]) until it is the
/// frame of the full capacity; an error if it is not after [`RENDERS_PER_FRAME`] renders.
pub fn render_full(
    mut render: impl FnMut() -> Result<bool, RenderError>,
) -> Result<(), RenderError> {
    for _ in 0..RENDERS_PER_FRAME {
        if !render()? {
            return Ok(());
        }
    }
    Err(RenderError::Backend(format!(
        "the coarse tile lists still overflowed after {RENDERS_PER_FRAME} renders of the frame"
    )))
}

/// Frames a GPU backend keeps in flight in a sequence ([`render_frames`]): each has its own
/// read-back buffers (a ring of them), so the next frames are submitted before a frame is
/// waited for and mapped.
pub const RING: usize = 3;

/// What a GPU backend's frame state does for [`render_one`] and [`render_frames`]: the API's
/// calls of a frame, split where the host would wait for the device.
pub trait Pipelined {
    /// A submitted frame, until it is collected or abandoned.
    type Submitted;

    /// Plan the frame of `scene` and `view`, upload what changed, record and submit it with
    /// the read-back buffers of ring slot `slot` (`< RING`; no other submitted frame holds
    /// it), without waiting for it.
    fn submit(
        &mut self,
        scene: &FlatScene,
        view: &View,
        slot: usize,
    ) -> Result<Self::Submitted, RenderError>;

    /// Wait for a submitted frame, read it back and decode it into `out` (timings from
    /// `start`); true when it must be rendered again ([`Host::finish`]).
    fn collect(
        &mut self,
        frame: Self::Submitted,
        out: &mut Frame,
        start: std::time::Instant,
    ) -> Result<bool, RenderError>;

    /// Wait for submitted frames that will not be collected (after an error, or when the
    /// sequence stops), so that their slots are free again.
    fn abandon(&mut self, frames: Vec<Self::Submitted>);
}

/// One frame: submitted in slot 0, collected, rendered again while its coarse lists
/// overflowed a capacity that can grow ([`render_full`]).
pub fn render_one<P: Pipelined>(
    p: &mut P,
    scene: &FlatScene,
    view: &View,
    out: &mut Frame,
) -> Result<(), RenderError> {
    let start = std::time::Instant::now();
    render_full(|| {
        let f = p.submit(scene, view, 0)?;
        p.collect(f, out, start)
    })
}

/// The frames of [`RayCaster::render_frames`](crate::RayCaster::render_frames), `depth`
/// (1 to [`RING`]) in flight: the next frames are submitted before the oldest is collected
/// and handed to `done`. A frame that must be rendered again is, at once, in its own slot
/// (the frames submitted after it are collected after it). Each frame's `frame_ms` runs from
/// its submission to its decoding, so it includes the time it waited behind the frames
/// before it.
pub fn render_frames<P: Pipelined>(
    p: &mut P,
    depth: usize,
    next: &mut dyn FnMut(usize) -> Option<(std::sync::Arc<FlatScene>, View)>,
    done: &mut dyn FnMut(usize, &mut Frame) -> bool,
) -> Result<usize, RenderError> {
    use std::collections::VecDeque;
    type InFlight<S> = (
        usize,
        std::sync::Arc<FlatScene>,
        View,
        std::time::Instant,
        S,
    );
    let depth = depth.clamp(1, RING);
    let mut flight: VecDeque<InFlight<P::Submitted>> = VecDeque::with_capacity(depth);
    let mut frame = Frame::default();
    let (mut asked, mut ended, mut handed) = (0, false, 0);
    let result = 'frames: loop {
        while !ended && flight.len() < depth {
            let Some((scene, view)) = next(asked) else {
                ended = true;
                break;
            };
            let start = std::time::Instant::now();
            match p.submit(&scene, &view, asked % depth) {
                Ok(f) => flight.push_back((asked, scene, view, start, f)),
                Err(e) => break 'frames Err(e),
            }
            asked += 1;
        }
        let Some((i, scene, view, start, f)) = flight.pop_front() else {
            break Ok(());
        };
        let full = match p.collect(f, &mut frame, start) {
            Ok(true) => render_full(|| {
                let f = p.submit(&scene, &view, i % depth)?;
                p.collect(f, &mut frame, start)
            }),
            Ok(false) => Ok(()),
            Err(e) => Err(e),
        };
        if let Err(e) = full {
            break Err(e);
        }
        handed += 1;
        if !done(i, &mut frame) {
            break Ok(());
        }
    };
    p.abandon(flight.into_iter().map(|f| f.4).collect());
    result.map(|()| handed)
}

/// Fill in a frame's timings: the GPU's (frame and passes, from [`pass_times`]) and the
/// whole frame's since `start`.
pub fn set_times(out: &mut Frame, times: Option<(f64, [f64; 2])>, start: std::time::Instant) {
    out.stats.gpu_ms = times.map(|t| t.0);
    out.stats.gpu_pass_ms = times.map(|t| t.1);
    out.stats.frame_ms = start.elapsed().as_secs_f64() * 1e3;
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::builtin;

    fn limits() -> Limits {
        Limits {
            device: "device",
            max_storage: 1 << 27,
            storage_names: "maxStorageBufferRange = 134217728".into(),
            max_uniform: 1 << 16,
            uniform_name: "maxUniformBufferRange",
            max_groups: [65535, 65535],
            groups_name: "maxComputeWorkGroupCount",
        }
    }

    #[test]
    fn bindings_are_numbered_in_order_and_named_as_in_the_wgsl() {
        let layout = super::super::layout_source();
        for (i, b) in BINDINGS.iter().enumerate() {
            assert_eq!(b.binding as usize, i);
            let decl = layout
                .lines()
                .find(|l| l.contains(&format!(" {}: ", b.wgsl)) && l.contains("@binding"))
                .unwrap_or_else(|| panic!("{} is not declared", b.wgsl));
            let name = format!("BINDING_{}", b.wgsl.to_uppercase());
            assert!(decl.contains(&format!("@binding({name})")), "{decl}");
            let access = match b.access {
                Access::Uniform => "var<uniform>",
                Access::Read => "var<storage, read>",
                Access::ReadWrite => "var<storage, read_write>",
            };
            assert!(decl.contains(access), "{decl}");
        }
        assert_eq!(layout.matches("@binding(").count(), BINDINGS.len());
    }

    #[test]
    fn limits_are_errors_with_numbers() {
        let l = limits();
        assert!(l.check_storage("x", 1 << 27).is_ok());
        // Checked as made: rounded up to 16 bytes.
        assert!(l.check_storage("x", (1 << 27) - 3).is_ok());
        assert!(l.check_storage("x", (1 << 27) + 1).is_err());
        let e = l
            .check_storage("the output of a 8192x8192 image", 1 << 31)
            .unwrap_err();
        let m = e.to_string();
        assert!(matches!(e, RenderError::Limit(_)));
        assert!(
            m.contains("2147483648") && m.contains("maxStorageBufferRange = 134217728"),
            "{m}"
        );
        assert!(l.check_dispatch([65535, 1], [8, 8]).is_ok());
        let m = l
            .check_dispatch([65536, 1], [8, 8])
            .unwrap_err()
            .to_string();
        assert!(
            m.contains("65536 x 1") && m.contains("maxComputeWorkGroupCount"),
            "{m}"
        );
        assert!(l.check_uniform(256).is_ok());
        assert!(l.check_uniform(1 << 17).is_err());
    }

    #[test]
    fn a_frame_plan_sizes_its_buffers_and_dispatches() {
        let s = FlatScene::lower(&builtin::paper(64)).unwrap();
        let v = View::new(130, 70);
        let p = FramePlan::new(&s, &v, None, true, true).unwrap();
        assert_eq!(p.bytes(binding::IMAGE), Some(130 * 70 * 4));
        assert_eq!(p.bytes(binding::PIXELS), Some(130 * 70 * 16));
        assert_eq!(p.bytes(binding::GROUPS), Some(17 * 9 * 8 * 4));
        assert_eq!(p.bytes(binding::OBJECTS), None);
        let d = p.dispatches();
        // In dispatch order, the order of the backends' pipelines.
        use super::super::{CLOSED_ENTRY_POINT, ENTRY_POINT};
        assert_eq!(d.map(|d| d.0), super::super::ENTRY_POINTS);
        assert_eq!(d[0].1, [3, 2]);
        assert_eq!(d[1], (ENTRY_POINT, [17, 9], [8, 8]));
        assert!(p.key.perturbed && p.key.culls() && !p.key.closed && p.key.geometry);
        // Perturbations on one object: the 8 x 8 tiles split between the pixel passes, the
        // tile queue a header and a word a tile.
        assert!(p.key.split);
        assert_eq!(p.bytes(binding::QUEUE), Some((8 + 17 * 9) * 4));
        // A scene without perturbations: the closed-form pixel pass, no cull pass.
        let sphere = FlatScene::lower(&builtin::sphere()).unwrap();
        let c = FramePlan::new(&sphere, &v, None, false, true).unwrap();
        assert!(c.key.closed && c.key.single && !c.key.culls() && !c.key.geometry && !c.key.split);
        assert_eq!(c.dispatches()[1].0, CLOSED_ENTRY_POINT);
        let reads: Vec<u32> = p.reads().map(|r| r.0.binding).collect();
        assert_eq!(reads, [binding::IMAGE, binding::GROUPS, binding::PIXELS]);
        // Image only: one pixel record bound, not read back.
        let q = FramePlan::new(&s, &v, None, false, true).unwrap();
        assert_eq!(q.bytes(binding::PIXELS), Some(16));
        assert_eq!(
            q.reads().map(|r| r.0.binding).collect::<Vec<_>>(),
            [binding::IMAGE, binding::GROUPS]
        );
        // The image kept on the device: the counters alone, never depth and normals.
        let t = FramePlan::new(&s, &v, None, true, false).unwrap();
        assert!(!t.geometry && !t.params.geometry());
        assert_eq!(
            t.reads().map(|r| r.0.binding).collect::<Vec<_>>(),
            [binding::GROUPS]
        );
        assert!(p.check(&limits()).is_ok());
        let big = FramePlan::new(&s, &View::new(8192, 8192), None, true, true).unwrap();
        let m = big.check(&limits()).unwrap_err().to_string();
        assert!(
            m.contains("the depth and normals of a 8192x8192 image"),
            "{m}"
        );
        // Packing errors keep their kinds.
        let mut lit = s.clone();
        lit.lights = vec![Default::default(); super::super::MAX_LIGHTS + 1];
        assert!(matches!(
            FramePlan::new(&lit, &v, None, true, true),
            Err(RenderError::Limit(_))
        ));
        assert!(matches!(
            FramePlan::new(&s, &View::new(0, 4), None, true, true),
            Err(RenderError::View(_))
        ));
    }

    #[test]
    fn the_stamp_sees_every_change_of_the_scene_buffers() {
        let s = FlatScene::lower(&builtin::bumps(16)).unwrap();
        let a = SceneStamp::of(&s);
        assert_eq!(a, SceneStamp::of(&s.clone()));
        // What goes to the uniform block does not change the stamp.
        let mut lit = s.clone();
        lit.lights.pop();
        lit.background.x += 0.5;
        assert_eq!(SceneStamp::of(&lit), a);
        type Change = (&'static str, fn(&mut FlatScene));
        let changes: [Change; 9] = [
            ("a form factor", |s| s.perts[7].f *= 1.5),
            ("a perturbation's last coefficient", |s| {
                s.perts[15].q.c[9] += 1e-12
            }),
            ("a perturbation's object", |s| s.perts[3].object = 1),
            ("a base coefficient's sign of zero", |s| {
                let c = &mut s.objects[0].base.c;
                let z = c.iter().position(|x| *x == 0.0).expect("a zero");
                c[z] = -c[z];
            }),
            ("an object's colour", |s| s.objects[0].color.y += 0.25),
            ("an object's range", |s| s.objects[0].count -= 1),
            ("the program", |s| s.program.push(Op::Union)),
            ("per-term colours", |s| {
                s.term_colors = Some(vec![Default::default(); s.perts.len()])
            }),
            ("a perturbation less", |s| {
                s.perts.pop();
            }),
        ];
        for (what, change) in changes {
            let mut t = s.clone();
            change(&mut t);
            assert_ne!(SceneStamp::of(&t), a, "{what}");
        }
    }

    #[test]
    fn the_host_uploads_a_scene_once_until_it_changes() {
        let l = limits();
        let mut s = FlatScene::lower(&builtin::bumps(16)).unwrap();
        let mut h = Host::default();
        let first = h.scene_to_upload(&s, &l).unwrap().expect("first frame");
        assert_eq!(first.buffers.map(|b| b.0.binding), [1, 2, 3, 8]);
        // Not written yet: asked again.
        assert!(h.scene_to_upload(&s, &l).unwrap().is_some());
        h.uploaded(first.stamp);
        assert!(h.scene_to_upload(&s, &l).unwrap().is_none());
        s.perts[0].f = -s.perts[0].f;
        let again = h
            .scene_to_upload(&s, &l)
            .unwrap()
            .expect("changed in place");
        h.uploaded(again.stamp);
        assert!(h.scene_to_upload(&s, &l).unwrap().is_none());
        h.forget_scene();
        assert!(h.scene_to_upload(&s, &l).unwrap().is_some());
        assert_eq!(h.scene_uploads(), 2);
    }

    #[test]
    fn pass_times_need_ordered_stamps() {
        let t = pass_times([100, 300, 400, 1000], 1e6, u64::MAX).unwrap();
        assert_eq!(t, (900.0, [200.0, 600.0]));
        assert!(pass_times([0, 300, 400, 1000], 1.0, u64::MAX).is_none());
        assert!(pass_times([100, 300, 200, 1000], 1.0, u64::MAX).is_none());
        // A counter of 8 bits wrapping between the passes.
        let w = pass_times([250, 254, 2, 10], 1.0, 0xff).unwrap();
        assert_eq!(w.1, [4e-6, 8e-6]);
    }

    fn counts(flags: u32, coarse: u32, coarse_capacity: u32) -> Counts {
        Counts {
            flags,
            coarse,
            coarse_capacity,
            coarse_bytes: 0,
        }
    }

    #[test]
    fn the_loop_cap_flag_is_an_error() {
        let s = FlatScene::lower(&builtin::paper(64)).unwrap();
        let p = FramePlan::new(&s, &View::new(64, 64), None, true, true).unwrap();
        let mut h = Host::default();
        let tile = counts(super::super::FLAG_TILE_OVERFLOW, 3, 64);
        assert!(!h.finish(&p, tile, "x").unwrap());
        assert!(h.tile_overflowed() && !h.coarse_overflowed());
        let e = h.finish(&p, counts(FLAG_LOOP_CAP, 3, 64), "llvmpipe");
        let e = e.unwrap_err();
        assert!(
            matches!(&e, RenderError::Limit(m) if m.contains("llvmpipe")),
            "{e}"
        );
        // A frame that overflowed a capacity that can grow is rendered again, loop cap or not.
        let over = super::super::FLAG_COARSE_OVERFLOW | FLAG_LOOP_CAP;
        assert!(h.finish(&p, counts(over, 40, 32), "llvmpipe").unwrap());
    }

    #[test]
    fn coarse_lists_are_sized_from_recent_frames() {
        let s = FlatScene::lower(&builtin::paper(2048)).unwrap();
        let v = View::new(250, 170);
        let l = limits();
        let mut h = Host::default();
        let plan = |h: &Host| h.plan(&s, &v, true, &l).unwrap();
        let p = plan(&h);
        assert_eq!(p.coarse_capacity(), COARSE_START);
        assert_eq!(p.largest_coarse(), 2048);
        // Lists shorter than the capacity: done, and the capacity stays at the floor.
        assert!(!h
            .finish(&p, counts(0, 200, p.coarse_capacity()), "x")
            .unwrap());
        assert_eq!(plan(&h).coarse_capacity(), COARSE_START);
        // A longer list overflowed: rendered again with a quarter of headroom.
        let over = super::super::FLAG_COARSE_OVERFLOW;
        assert!(h
            .finish(&p, counts(over, 1000, p.coarse_capacity()), "x")
            .unwrap());
        let q = plan(&h);
        assert_eq!(q.coarse_capacity(), 1280);
        assert!(q.bytes(binding::TILES) > p.bytes(binding::TILES));
        assert!(!h.finish(&q, counts(0, 1000, 1280), "x").unwrap());
        assert_eq!(h.coarse.regrows(), 1);
        // Lists longer than the largest capacity the kernel takes: that one, no render again.
        assert!(h.finish(&q, counts(over, 3000, 1280), "x").unwrap());
        let r = plan(&h);
        assert_eq!(r.coarse_capacity(), 2048);
        assert!(!h.finish(&r, counts(over, 3000, 2048), "x").unwrap());
        // A limit below the lists: overflow, exact, and no render again.
        h.coarse.limit = Some(8);
        assert_eq!(plan(&h).coarse_capacity(), 8);
        assert!(!h.finish(&r, counts(over, 3000, 8), "x").unwrap());
        h.coarse.limit = None;
        // The spike is forgotten after SIZING_FRAMES frames of short lists.
        for k in 0..SIZING_FRAMES {
            assert_eq!(plan(&h).coarse_capacity(), 2048, "frame {k}");
            assert!(!h.finish(&r, counts(0, 100, 2048), "x").unwrap());
        }
        assert_eq!(plan(&h).coarse_capacity(), COARSE_START);
        // A tiny floor.
        h.coarse.reset(1);
        assert_eq!(plan(&h).coarse_capacity(), 1);
        assert!(h.finish(&r, counts(over, 100, 1), "x").unwrap());
        assert_eq!(plan(&h).coarse_capacity(), 128);
    }

    #[test]
    fn the_tile_buffer_shrinks_and_the_others_only_grow() {
        let tiles = BINDINGS[binding::TILES as usize];
        let image = BINDINGS[binding::IMAGE as usize];
        assert!(keep_buffer(&tiles, 4096, 4096) && keep_buffer(&tiles, 4096, 1024));
        assert!(!keep_buffer(&tiles, 4096, 4097) && !keep_buffer(&tiles, 4096, 1000));
        assert!(keep_buffer(&image, 1 << 20, 16) && !keep_buffer(&image, 16, 17));
    }

    #[test]
    fn a_capacity_beyond_the_device_is_a_located_error() {
        let s = FlatScene::lower(&builtin::paper(2048)).unwrap();
        // Four coarse tiles, three of them one pixel wide or high: their lists take more
        // than the image.
        let v = View::new(65, 65);
        let l = Limits {
            max_storage: 20_000,
            ..limits()
        };
        let mut h = Host::default();
        let p = h.plan(&s, &v, false, &l).unwrap();
        let over = counts(
            super::super::FLAG_COARSE_OVERFLOW,
            2000,
            p.coarse_capacity(),
        );
        assert!(h.finish(&p, over, "x").unwrap());
        let e = h.plan(&s, &v, false, &l).unwrap_err();
        let m = e.to_string();
        assert!(matches!(e, RenderError::Limit(_)), "{m}");
        assert!(
            m.contains("the coarse tile lists of a 65x65 image (2048 entries a coarse tile)")
                && m.contains("needs 32864 bytes")
                && m.contains("at most 20000 bytes"),
            "{m}"
        );
    }
}
