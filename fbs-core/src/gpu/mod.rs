//! What every GPU backend shares: the one WGSL kernel and the byte packing of its buffers.
//!
//! The kernel is single-sourced here so that every GPU backend (`fbs-wgpu` today, a raw
//! Vulkan backend on ash later, through naga's SPIR-V output) runs the same code on the same
//! data. Nothing here needs a GPU or a GPU crate: the sources are strings and the packing is
//! plain words, so backends never depend on each other.
//!
//! - [`kernel_source`]: the complete WGSL module, the generated constant header
//!   ([`constants_wgsl`]) followed by [`SOURCES`] in order (layout, evaluation, entry point).
//!   The constants (workgroup size, stack sizes, limits, op codes, shading constants) exist only
//!   as the Rust `const`s below; the WGSL files use them but never define them, so they cannot
//!   drift.
//! - [`pack`]: `#[repr(C)]` mirrors of the WGSL structs ([`GpuParams`], [`GpuObject`],
//!   [`GpuPert`], [`GpuPixel`]), the conversion from a [`FlatScene`](crate::FlatScene) and a
//!   [`View`](crate::View) (f64 to f32, quadrics re-expanded about a pivot for f32 accuracy),
//!   the checked limits ([`PackError`]) and the decoding of the output buffer into a
//!   [`Frame`](crate::Frame).
//!
//! # The kernel
//!
//! One invocation per pixel, workgroups of [`WORKGROUP_X`] × [`WORKGROUP_Y`] pixels (a tile).
//!
//! 1. *Tile cull (the 3D cell of the paper).* Each invocation builds its camera ray exactly as
//!    [`RayGen`](crate::RayGen) does and clips it to the bounds; the tile's cell is the bounding
//!    box of its rays' clipped segments. The workgroup encloses every perturbing quadric over
//!    that box, expanded about the box centre as [`bound::quadric_taylor`] does but with each
//!    axis' `g_i u + a_ii u²` given its exact range (a tile's cell is a tall column, where the
//!    plain first-order bound keeps far too much), and keeps those whose `Q` can be positive,
//!    sorted by index (so grouped by object) in workgroup memory ([`TILE_LIST_MAX`] entries; a
//!    tile with more falls back to every perturbation of each object, slower but exact).
//! 2. *Ray cull.* Each invocation marks, in a private bit mask over the tile list, the
//!    perturbations whose `Q` reaches a positive maximum on its own clipped segment (exact for
//!    a quadratic in t); every later evaluation visits only those.
//! 3. *Cut face.* If `F >= 0` where the ray enters the bounds, the hit is there, with the
//!    entry face's normal.
//! 4. *Segments, front to back.* `[tmin, tmax]` is split in halves on an explicit stack of
//!    [`SEGMENT_STACK`] entries. A segment `[tc - w, tc + w]` is enclosed term by term, each
//!    quadric expanded about the point `X(tc)` in 3D (value, directional derivative and the
//!    exact second-order term `a w²`, as [`bound::quadratic_taylor`]); a perturbation through
//!    the monotonicity of `max(Q, 0)³`; objects are summed and the postfix program applies
//!    `max`, `min`, `min(a, -b)` to the interval ends (stack of [`MAX_PROGRAM_STACK`]). The
//!    same pass encloses the derivative along the ray. A segment is rejected when its value
//!    enclosure excludes zero or when `F` is provably decreasing on it (`F <= 0` at its start,
//!    as everything before it was rejected); when `F` is provably increasing it holds at most
//!    one root, found by refinement if `F(t1) >= 0`; otherwise it is split, down to the view's
//!    epsilon, where a sign change is refined and anything else (a graze thinner than epsilon)
//!    is passed over.
//! 5. *Refinement.* Regula falsi with the Illinois weights on the bracket `F(a) < 0 <= F(b)`,
//!    bisecting every eighth step, until the bracket or the step is below a hundredth of
//!    epsilon (or a few f32 ulps of t).
//! 6. *Normal and shading.* `-∇F/|∇F|` of the active operand (`+∇` for a difference's
//!    subtrahend); ambient + Lambert + Blinn-Phong with the constants of [`shade`](crate::shade),
//!    then sRGB 8-bit. Misses write NaN depth and normals (as a bit pattern) and the background.
//!
//! Every invocation also writes its work counters (segments enclosed, terms evaluated; the
//! ray cull counts as one cell, the tile's cull once, on the tile's first pixel) and flags
//! (tile list overflow, a full segment stack, more loop iterations than [`LOOP_BUDGET`]).
//! The kernel has no early returns and no recursion; it needs no extension (plain f32, no
//! subgroups), so any WebGPU/Vulkan/Metal/DX12 device runs it.
//!
//! [`bound::quadric_taylor`]: crate::bound::quadric_taylor
//! [`bound::quadratic_taylor`]: crate::bound::quadratic_taylor

pub mod pack;

pub use pack::{
    pack_params, unpack_frame, GpuObject, GpuParams, GpuPert, GpuPixel, GpuScene, PackError,
};

use std::fmt::Write as _;

/// Workgroup width in pixels.
pub const WORKGROUP_X: u32 = 8;
/// Workgroup height in pixels.
pub const WORKGROUP_Y: u32 = 8;
/// Invocations per workgroup.
pub const WORKGROUP_SIZE: u32 = WORKGROUP_X * WORKGROUP_Y;
/// Most lights a scene may have on the GPU.
pub const MAX_LIGHTS: usize = 8;
/// Deepest set-operation value stack the kernel supports ([`FlatScene::stack_depth`]).
///
/// [`FlatScene::stack_depth`]: crate::FlatScene::stack_depth
pub const MAX_PROGRAM_STACK: usize = 16;
/// Entries of the per-ray segment stack (enough for 2^30 subdivisions of a ray).
pub const SEGMENT_STACK: usize = 32;
/// Perturbations a tile keeps in workgroup memory (a power of two, for the bitonic sort).
pub const TILE_LIST_MAX: usize = 1024;
/// Objects whose perturbation ranges a tile precomputes (more objects search the list).
pub const TILE_OBJECTS: usize = 64;
/// Words of the per-ray mask over the tile list.
pub const MASK_WORDS: usize = TILE_LIST_MAX / 32;
/// Loop iterations a trace may take before the pixel is flagged [`FLAG_LOOP_BUDGET`]: Mesa's
/// llvmpipe/lavapipe ends any loop nest after 65535 iterations in all, silently, so a pixel
/// over this budget may be wrong there (other drivers have no such limit).
pub const LOOP_BUDGET: u32 = 60_000;
/// Most iterations of the root refinement.
pub const REFINE_ITERS: u32 = 48;
/// Most objects (object indices share a program word with a 2-bit op code).
pub const MAX_OBJECTS: usize = 1 << 30;

/// Program op code: push the value of object `word >> 2`.
pub const OP_PUSH: u32 = 0;
/// Program op code: pop b, a; push max(a, b).
pub const OP_UNION: u32 = 1;
/// Program op code: pop b, a; push min(a, b).
pub const OP_INTERSECT: u32 = 2;
/// Program op code: pop b, a; push min(a, -b).
pub const OP_DIFF: u32 = 3;

/// `GpuParams::size[2]` for the orthographic camera.
pub const PROJ_ORTHOGRAPHIC: u32 = 0;
/// `GpuParams::size[2]` for the perspective camera.
pub const PROJ_PERSPECTIVE: u32 = 1;

/// `GpuPixel::flags` bit: the tile's perturbation list overflowed (every perturbation was used).
pub const FLAG_TILE_OVERFLOW: u32 = 1;
/// `GpuPixel::flags` bit: the segment stack was full and a segment was treated as a leaf.
pub const FLAG_STACK_FULL: u32 = 2;

/// `GpuPixel::flags` bit: the trace took more than [`LOOP_BUDGET`] loop iterations.
pub const FLAG_LOOP_BUDGET: u32 = 4;

/// The WGSL files of the kernel, in the order [`kernel_source`] concatenates them.
pub const SOURCES: &[(&str, &str)] = &[
    ("layout.wgsl", include_str!("layout.wgsl")),
    ("eval.wgsl", include_str!("eval.wgsl")),
    ("raycast.wgsl", include_str!("raycast.wgsl")),
];

/// Name of the kernel's entry point.
pub const ENTRY_POINT: &str = "raycast";

/// A constant the kernel sees: its WGSL name and value.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Const {
    /// A `u32` constant.
    U32(&'static str, u32),
    /// An `f32` constant.
    F32(&'static str, f32),
}

/// Every constant of the generated WGSL header, from the Rust constants.
pub fn constants() -> Vec<Const> {
    use crate::shade::{AMBIENT, SHININESS, SPECULAR};
    vec![
        Const::U32("WG_X", WORKGROUP_X),
        Const::U32("WG_Y", WORKGROUP_Y),
        Const::U32("WG_SIZE", WORKGROUP_SIZE),
        Const::U32("MAX_LIGHTS", MAX_LIGHTS as u32),
        Const::U32("MAX_PROGRAM_STACK", MAX_PROGRAM_STACK as u32),
        Const::U32("SEGMENT_STACK", SEGMENT_STACK as u32),
        Const::U32("TILE_LIST_MAX", TILE_LIST_MAX as u32),
        Const::U32("TILE_OBJECTS", TILE_OBJECTS as u32),
        Const::U32("MASK_WORDS", MASK_WORDS as u32),
        Const::U32("LOOP_BUDGET", LOOP_BUDGET),
        Const::U32("REFINE_ITERS", REFINE_ITERS),
        Const::U32("OP_PUSH", OP_PUSH),
        Const::U32("OP_UNION", OP_UNION),
        Const::U32("OP_INTERSECT", OP_INTERSECT),
        Const::U32("OP_DIFF", OP_DIFF),
        Const::U32("PROJ_ORTHOGRAPHIC", PROJ_ORTHOGRAPHIC),
        Const::U32("PROJ_PERSPECTIVE", PROJ_PERSPECTIVE),
        Const::U32("FLAG_TILE_OVERFLOW", FLAG_TILE_OVERFLOW),
        Const::U32("FLAG_STACK_FULL", FLAG_STACK_FULL),
        Const::U32("FLAG_LOOP_BUDGET", FLAG_LOOP_BUDGET),
        Const::F32("AMBIENT", AMBIENT as f32),
        Const::F32("SPECULAR", SPECULAR as f32),
        Const::F32("SHININESS", SHININESS as f32),
    ]
}

/// The generated WGSL constant header (prepended to the kernel by [`kernel_source`]).
pub fn constants_wgsl() -> String {
    let mut s = String::from("// Generated by fbs_core::gpu::constants_wgsl(); do not edit.\n");
    for c in constants() {
        match c {
            Const::U32(n, v) => writeln!(s, "const {n}: u32 = {v}u;"),
            // `{:?}` prints the shortest round-tripping decimal, with a `.0` for integers.
            Const::F32(n, v) => writeln!(s, "const {n}: f32 = {v:?};"),
        }
        .expect("writing to a String");
    }
    s
}

/// The complete WGSL module of the kernel: the constant header, then [`SOURCES`].
pub fn kernel_source() -> String {
    let mut s = constants_wgsl();
    for (name, src) in SOURCES {
        writeln!(s, "\n// ---- {name} ----").expect("writing to a String");
        s.push_str(src);
    }
    s
}

/// The layout part alone (header and `layout.wgsl`), for layout checks.
pub fn layout_source() -> String {
    let mut s = constants_wgsl();
    s.push_str(SOURCES[0].1);
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sources_use_but_never_define_the_constants() {
        for (name, src) in SOURCES {
            for c in constants() {
                let n = match c {
                    Const::U32(n, _) | Const::F32(n, _) => n,
                };
                assert!(
                    !src.contains(&format!("const {n}:")) && !src.contains(&format!("const {n} ")),
                    "{name} defines {n}, which belongs to the generated header"
                );
            }
        }
        let k = kernel_source();
        assert!(k.contains("const AMBIENT: f32 = 0.12;"));
        assert!(k.contains(&format!("fn {ENTRY_POINT}(")));
    }

    #[test]
    fn tile_list_is_a_power_of_two() {
        assert!(TILE_LIST_MAX.is_power_of_two());
        assert!(TILE_LIST_MAX >= WORKGROUP_SIZE as usize);
    }
}
