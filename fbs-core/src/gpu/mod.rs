//! What every GPU backend shares: the one WGSL kernel, the byte packing of its buffers and
//! the host's plan of a frame.
//!
//! The kernel is single-sourced here so that every GPU backend (`fbs-wgpu`, and `fbs-vulkan`
//! through naga's SPIR-V output) runs the same code on the same data. Nothing here needs a GPU
//! or a GPU crate: the sources are strings, the packing is plain words and the plan plain
//! numbers, so backends never depend on each other.
//!
//! - [`kernel_source`]: the complete WGSL module specialised for a [`KernelKey`], the
//!   generated constant header ([`constants_wgsl`]) followed by [`SOURCES`] in order (layout,
//!   evaluation, per-term colours, entry points).
//!   The constants (workgroup size, stack sizes, limits, op codes, shading constants) exist only
//!   as the Rust `const`s below; the WGSL files use them but never define them, so they cannot
//!   drift. The key's features (perturbations, one object, the camera, depth and normals,
//!   per-term colours) are `bool` constants of the header that guard the code needing them, so
//!   the shader compiler removes what a frame does not need; a backend keeps one pipeline per
//!   key ([`plan::FramePlan::key`]).
//! - [`pack`]: `#[repr(C)]` mirrors of the WGSL structs ([`GpuParams`], [`GpuObject`],
//!   [`GpuPert`], [`GpuPixel`]; the per-term colours ([`GpuScene::color_words`]) and the
//!   coarse tile, image and group buffers are plain words, the last three sized
//!   by [`GpuParams::tile_bytes`], [`GpuParams::image_bytes`] and [`GpuParams::group_bytes`]), the conversion from a [`FlatScene`](crate::FlatScene) and a
//!   [`View`](crate::View) (f64 to f32, quadrics re-expanded about a pivot for f32 accuracy),
//!   the checked limits ([`PackError`]) and the decoding of the output buffer into a
//!   [`Frame`](crate::Frame).
//! - [`plan`]: the host side of a frame, free of any GPU API: the bindings
//!   ([`plan::BINDINGS`]; their numbers are `plan::binding::*`, in the header as `BINDING_*`),
//!   the buffer and dispatch sizes of a frame ([`plan::FramePlan`]) checked against a
//!   device's limits as plain numbers ([`plan::Limits`]), the scene buffers' contents and
//!   whether they must be written again ([`plan::SceneStamp`]), and the per-frame state a
//!   backend keeps ([`plan::Host`]: options, flags, the loop-cap error).
//!
//! # The kernel
//!
//! A frame of a scene without perturbations and at most [`CLOSED_OBJECTS`] objects
//! ([`KernelKey::closed`]) runs one pass, the *closed-form pixel pass*
//! ([`CLOSED_ENTRY_POINT`]): one invocation per pixel builds its ray as below; if `F >= 0`
//! where it enters the bounds the hit is there (the cut face), else the objects' quadrics'
//! roots on the ray's clipped segment are taken in order (each quadric's at most two, from
//! the quadratic about the segment's middle), and the hit is the first root after which `F`
//! is `>= 0` (its sign is constant between consecutive roots; evaluated half-way to the next
//! root): the crossing the general search converges to. A ray counts one cell and one term
//! an object. The pass reads the objects from the uniform block's copy of them
//! ([`GpuParams::objects`]) instead of the object buffer; where the program is one object
//! ([`KernelKey::single`]) the entry point reads that object once, at its start, for all its
//! uses. The workgroup's first invocation
//! tests its 8 × 8 tile first: boxes of its
//! rays' clipped segments (orthographic camera: one, the tile's pixel centres within the
//! bounds across, the bounds' depth span; perspective camera: those of 4 frustum slices
//! between the tile's corner rays, splitting the bounds' span along the view direction, each
//! within the bounds and refined once from its own span) and, where not empty, the objects'
//! program over each from each base quadric's enclosure (as the tile cull below encloses a
//! perturbation, widened by a thousandth of its magnitude against rounding); where that is
//! negative over all of them no ray of the tile is traced. The test counts one cell and one
//! term an object a box enclosed, its rays nothing more where it rejects. Shading and the
//! outputs are those of step 8 below.
//!
//! Every other frame runs two entry points, dispatched in this order with a barrier between
//! them ([`ENTRY_POINTS`]; the cull pass is not dispatched where the scene has no
//! perturbations):
//!
//! - *Cull pass* ([`CULL_ENTRY_POINT`]): one workgroup of [`WORKGROUP_SIZE`] invocations per
//!   coarse tile of [`COARSE_X`] × [`COARSE_Y`] pixels. Its cell is the bounding box of the
//!   clipped segments of all the tile's rays (built by the same code as the pixel pass's, and
//!   widened twice as much as a tile's cell, so that it holds every cell of the tiles inside
//!   it); every perturbation whose `Q` can be positive over that box (the same enclosure as
//!   the tile cull below) goes into the tile's list. The tile buffer (binding 5) holds one
//!   record per coarse tile, row-major, of `GpuParams::coarse[3]` words: a header of
//!   [`COARSE_HEADER`] words (how many passed, how many were tested, the cull's flags, the
//!   cells enclosed, and the mask of the 8 × 8 tiles that the list reaches, below), then up to `GpuParams::coarse[2]` indices
//!   (the capacity, `GpuParams::coarse[2]`: the host's choice, at most the smaller of
//!   [`COARSE_LIST_MAX`] and the number of perturbations; see [`plan::CoarseSizing`]), in no
//!   particular order. A tile where more pass keeps the true count: *overflow*, after which
//!   the pixel pass's tiles inside it scan every perturbation instead (exact, as slow as a
//!   single pass) and flag [`FLAG_COARSE_OVERFLOW`].
//! - *Pixel pass* ([`ENTRY_POINT`]): one invocation per pixel, workgroups of [`WORKGROUP_X`] ×
//!   [`WORKGROUP_Y`] pixels (a tile), each inside exactly one coarse tile.
//!
//! Where the scene has perturbations and at most [`CLOSED_OBJECTS`] objects
//! ([`KernelKey::split`]), the cull pass also tests each of its coarse tile's 8 × 8 tiles
//! (one invocation a tile, which built that tile's rays) against the list: the tile is
//! *reached* when some listed perturbation's `Q` can be positive over the tile's cell (the
//! box of its rays' clipped segments, as the pixel pass's tile cull below encloses it) and the
//! perturbation's support can meet the tile's rays: its box ([`GpuPert::lo`],
//! [`GpuPert::hi`]; unbounded supports always pass), widened against the rounding of the
//! rays' points, by its image on the image plane, which must meet the tile's pixel centres
//! widened by a pixel (under the perspective camera the bounding rectangle of its corners'
//! images; a corner not in front of the eye passes), and a sphere-shaped support's ball by
//! its distance from the tile's rays (under the perspective camera: the angle between its
//! centre and the axis of the cone holding the tile's rays at most its angular radius plus
//! the cone's half-angle). Where the list overflowed, the
//! candidates are every perturbation that passes the coarse tile's cull, so the same tiles
//! are reached. A tile whose
//! rays all miss the bounds is not reached. The header's mask of reached tiles ([`COARSE_HEADER`])
//! is read by the *split pass* ([`SPLIT_ENTRY_POINT`], one workgroup, after the cull pass in
//! its timed pass): it sorts the image's 8 × 8 tiles into two lists in the tile queue (binding
//! 9, [`QUEUE_HEADER`] words then one a tile), those not reached (no perturbation's `Q` can be
//! positive on any of their rays' segments, so `F` is the objects' base quadrics there) and
//! the others, and writes an indirect dispatch's arguments for each ([`QUEUE_GENERAL`],
//! [`QUEUE_CLOSED`]: [`QUEUE_ROW`] workgroups across, as many rows as the list needs, and
//! the list's length at [`QUEUE_LEN`]). The pixel pass is then two indirect dispatches:
//! [`ENTRY_POINT`] over the reached tiles and [`CLOSED_ENTRY_POINT`] over the others (on a
//! driver that runs both sides of every branch, a workgroup only avoids the general path's
//! cost if it never runs it). Workgroup `QUEUE_ROW · y + x` takes its tile from that entry
//! of its list (one past the list's end does nothing) and writes its counter record at that
//! tile's own place, so the counters mean what they mean in one dispatch (a ray of the
//! closed-form pass counts as such a ray does; the coarse tile's cull, with its tiles' tests
//! as one cell each where the list is not empty, is counted on its first tile by either pass).
//!
//! The pixel pass:
//!
//! 1. *Tile cull (the 3D cell of the paper).* Each invocation builds its camera ray exactly as
//!    [`RayGen`](crate::RayGen) does and clips it to the bounds; the tile's cell is the bounding
//!    box of its rays' clipped segments. The workgroup encloses every perturbing quadric of its
//!    coarse tile's list (every perturbation, where that list overflowed) over that box,
//!    expanded about the box centre as [`bound::quadric_taylor`] does but with each
//!    axis' `g_i u + a_ii u²` given its exact range (a tile's cell is a tall column, where the
//!    plain first-order bound keeps far too much), and keeps those whose `Q` can be positive,
//!    sorted by index (so grouped by object) in workgroup memory ([`TILE_LIST_MAX`] entries; a
//!    tile with more falls back to every perturbation of each object, slower but exact).
//! 2. *Breadth-first cells.* The tile is subdivided level by level in workgroup memory,
//!    every invocation classifying one cell a round in loops whose trip counts are the same
//!    for the whole workgroup. A level-`l` cell is a sub-tile of [`WORKGROUP_X`] >> `l`
//!    pixels across (down to 2 × 2 pixels, [`BF_LEVELS`] levels) times one of
//!    [`BF_SLABS`] << `l` depth slabs of the tile's rays' depth range; its box holds the
//!    points of the sub-tile's rays in the slab (the ranges of the rays' origins, directions
//!    and depths over the sub-tile, from the rays each invocation left in workgroup memory).
//!    Its enclosure is
//!    the box analogue of the segments' below: each term of the cell's list enclosed over the
//!    box as in the tile cull, a perturbation through the monotonicity of `max(Q, 0)³`, the
//!    set-operation program on the interval ends. The lists are bit masks over the tile list
//!    (where it holds at most [`SUB_LIST_MAX`] entries; a longer one is every cell's list): a
//!    level-0 cell takes the list of its part of the depth range ([`BF_PARTS`] parts, each
//!    list the tile list culled against the box of the tile's rays in the part); a cell below
//!    takes the terms that reach (`Q` can be positive over the box) any ambiguous cell of its
//!    parent sub-tile in its part, recorded while those were enclosed (a child's box lies in
//!    its parent's, so the others are zero over it); an object (of the first
//!    [`TILE_OBJECTS`]) that had one sign over all of those cells is the constant -1 or 1
//!    there, not enclosed (the program's result has the same signs). A cell whose enclosure
//!    is below zero is dropped; one above zero is *inside*: every ray of the sub-tile that enters the bounds
//!    before the slab's end crosses the surface by then, so the slab's end is a depth bound
//!    of the sub-tile, and ambiguous cells of it (or of sub-tiles inside it) starting behind
//!    a bound are dropped. Other ambiguous cells are split into their 2 × 2 sub-tiles times
//!    2 depth halves and compacted with an atomic counter into the next level's queue
//!    ([`BF_QUEUE1`], [`BF_QUEUE2`] cells); at the finest level (or when the next queue is
//!    full) they, and every inside cell, mark their finest slabs in per-sub-tile bit masks.
//! 3. *A ray's depth range.* From the first surviving finest slab of its 2 × 2 sub-tile
//!    that its segment can reach to the first inside one (the crossing is there at the
//!    latest), else to the last surviving one; everything before it was proven outside. A
//!    ray without one misses without evaluating anything.
//! 4. *Ray cull.* Each sub-tile of 4 × 4 and then of 2 × 2 pixels culls its parent's list
//!    (the tile list for the larger ones) against the box of its rays' depth ranges; each
//!    invocation then marks, in a private bit mask over the tile list, the perturbations of
//!    its 2 × 2 sub-tile's list (the whole tile list where that is longer than
//!    [`SUB_LIST_MAX`]) whose `Q` reaches a positive maximum on its depth range (exact for a
//!    quadratic in t); every later evaluation visits only those.
//! 5. *Cut face.* If the depth range starts where the ray enters the bounds and `F >= 0`
//!    there, the hit is there, with the entry face's normal.
//! 6. *Segments, front to back.* The depth range is split in halves, walked depth first
//!    without a stack (segment `j` of level `k`, down to [`SEGMENT_DEPTH`] levels). A segment
//!    `[tc - w, tc + w]` is enclosed term by term, each
//!    quadric expanded about the point `X(tc)` in 3D (value, directional derivative and the
//!    exact second-order term `a w²`, as [`bound::quadratic_taylor`]); a perturbation through
//!    the monotonicity of `max(Q, 0)³`; objects are summed and the postfix program applies
//!    `max`, `min`, `min(a, -b)` to the interval ends (stack of [`MAX_PROGRAM_STACK`]). The
//!    same pass encloses the derivative along the ray. A segment is rejected when its value
//!    enclosure excludes zero or when `F` is provably decreasing on it (`F <= 0` at its start,
//!    as everything before it was rejected); when `F` is provably increasing it holds at most
//!    one root, found by refinement if `F(t1) >= 0`; otherwise it is split, down to the view's
//!    epsilon, where a sign change is refined and anything else (a graze thinner than epsilon)
//!    is passed over. An object (of the first [`TILE_OBJECTS`]) whose value enclosure over the
//!    first segment, the whole range, has one sign is the constant -1 or 1 for the rest of
//!    the search and the refinement, not evaluated: `F`'s sign at a point is a function of its
//!    operands' signs, so its roots are the same.
//! 7. *Refinement.* Regula falsi with the Illinois weights on the bracket `F(a) < 0 <= F(b)`,
//!    bisecting every eighth step, until the bracket or the step is below a hundredth of
//!    epsilon (or a few f32 ulps of t).
//! 8. *Normal and shading.* `-∇F/|∇F|` of the active operand (`+∇` for a difference's
//!    subtrahend); the albedo the active operand's colour or, when the scene has per-term
//!    colours ([`GpuParams::painted`]; the colour buffer, binding 8, one RGB per
//!    perturbation), the blend of [`paint`](crate::paint) over that object's terms in the
//!    ray's mask (`paint.wgsl`, one loop iteration a term); ambient + Lambert + Blinn-Phong
//!    with the constants of [`shade`](crate::shade), then sRGB 8-bit. Misses write NaN depth and normals (as a bit pattern) and the background.
//!
//! Every invocation writes its pixel's colour to the image buffer (binding 6, one RGBA8 word
//! a pixel) and, when [`GpuParams::geometry`] asks for them, its depth and normal to the pixel
//! buffer (binding 4, [`GpuPixel`]); a host that wants only the image reads back 4 bytes a
//! pixel. Its work counters (segments and breadth-first cells enclosed, each cell on the
//! invocation that classified it, and terms evaluated; the ray cull counts as one cell where
//! its list is not empty, each list culled against a box (a part's, a sub-tile's) as one cell
//! on the invocation that culled its first word, the tile's cull once, on the tile's first pixel, and the
//! coarse tile's cull once, on the first pixel of its first tile, from the record's header),
//! whether it hit, and its flags (tile or coarse list overflow, a subdivision at
//! [`SEGMENT_DEPTH`], more loop iterations than [`TRACE_BUDGET`] in the trace or
//! [`LOOP_BUDGET`] in either cull loop, the lists' culls or the breadth-first levels, and whether a
//! driver's loop cap cut its loops short, [`FLAG_LOOP_CAP`]) are summed over the
//! workgroup in workgroup memory (64-bit sums) and written as one record of [`GROUP_WORDS`]
//! words per workgroup to the group buffer (binding 7), which the host adds up. The
//! closed-form pass's pixels add one word each instead (whether it traced its ray, hit, and
//! met the loop cap), from which, with the tile's test and the coarse tile's header, the
//! record's counts follow. Each word of the record is written by its own invocation, as the
//! workgroup's sums are zeroed: a driver that runs a workgroup's invocations as SIMD lanes
//! (llvmpipe) makes each workgroup or buffer access at a lane-varying address one lane at a
//! time and runs the code of a branch taken by a single invocation in every SIMD group.
//! The kernel has no early returns and no recursion; it needs no extension (plain f32, no
//! subgroups), so any WebGPU/Vulkan/Metal/DX12 device runs it.
//!
//! [`bound::quadric_taylor`]: crate::bound::quadric_taylor
//! [`bound::quadratic_taylor`]: crate::bound::quadratic_taylor

pub mod pack;
pub mod plan;

pub use pack::{
    pack_params, unpack_counters, unpack_frame, unpack_frame_into, GpuObject, GpuOutput, GpuParams,
    GpuPert, GpuPixel, GpuScene, PackError,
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
/// Deepest level of a ray's segment subdivision (2^30 segments; a leaf is reached well
/// before in f32).
pub const SEGMENT_DEPTH: u32 = 30;
/// Levels of the pixel pass's breadth-first subdivision of a tile: sub-tiles of
/// [`WORKGROUP_X`] >> l pixels across at level l, down to 2 × 2 pixels.
pub const BF_LEVELS: u32 = 3;
/// Depth slabs of the tile's depth range at level 0 (twice as many at each level below).
pub const BF_SLABS: u32 = 32;
/// Cells the queue of level 1 holds (the children of every level-0 cell).
pub const BF_QUEUE1: u32 = 8 * BF_SLABS;
/// Cells the queue of level 2 holds (an ambiguous level-1 cell finding it full keeps its
/// finest slabs whole).
pub const BF_QUEUE2: u32 = 512;
/// Sub-tiles of all levels together (1 + 4 + 16).
pub const BF_SUBTILES: u32 = (4u32.pow(BF_LEVELS) - 1) / 3;
/// Sub-tiles of the finest level.
pub const BF_SUBTILES_FINE: u32 = 4u32.pow(BF_LEVELS - 1);
/// Vectors of a sub-tile's ray ranges (origin, direction, depths).
pub const BF_GEO: u32 = 4;
/// Words of a finest sub-tile's slab mask.
pub const BF_MASK_WORDS: u32 = (BF_SLABS << (BF_LEVELS - 1)) / 32;
/// Perturbations a tile keeps in workgroup memory (a power of two, for the bitonic sort).
pub const TILE_LIST_MAX: usize = 1024;
/// Longest tile list whose positions the sub-lists of the breadth-first cells and of the rays
/// can hold (bit masks over the tile list's first positions; a tile with a longer list
/// encloses every cell with the whole tile list and culls each ray from it).
pub const SUB_LIST_MAX: u32 = 256;
/// Words of one sub-list (one bit a position of the tile list).
pub const SUB_LIST_WORDS: u32 = SUB_LIST_MAX / 32;
/// Depth parts of the tile's depth range: the level-0 cells of one part share a term list
/// culled against the part's box, and the cells of each sub-tile's part share the list of the
/// terms that reach its ambiguous cells, for their children.
pub const BF_PARTS: u32 = 8;
/// Objects whose perturbation ranges a tile precomputes (more objects search the list).
pub const TILE_OBJECTS: usize = 64;
/// Width in pixels of a coarse tile, the cell of the cull pass (a multiple of [`WORKGROUP_X`]).
pub const COARSE_X: u32 = 64;
/// Height in pixels of a coarse tile (a multiple of [`WORKGROUP_Y`]).
pub const COARSE_Y: u32 = 64;
/// Words at the start of each coarse tile's record in the tile buffer: the number of
/// perturbations that passed (may exceed the capacity: overflow), the perturbations tested,
/// the `FLAG_*` bits of the cull, the cells enclosed (the coarse tile's, 1 or 0 when no ray
/// of it meets the bounds, plus one an 8 × 8 tile whose rays were tested against a non-empty
/// list), and two words of the mask of its 8 × 8 tiles (bit `8 y + x` for the tile `x`
/// across and `y` down, bits 32 and up in the second word) that a perturbation of the list
/// can reach ([`KernelKey::split`]; all ones where the list overflowed).
pub const COARSE_HEADER: u32 = 6;
/// Most entries of a coarse tile's list (the capacity is the smaller of this and the number
/// of perturbations; a tile with more passing falls back to every perturbation, exactly).
pub const COARSE_LIST_MAX: u32 = 4096;
/// Words of the per-ray mask over the tile list.
pub const MASK_WORDS: usize = TILE_LIST_MAX / 32;
/// Loop iterations a cull loop may take before the pixel is flagged [`FLAG_LOOP_BUDGET`]: Mesa's
/// llvmpipe/lavapipe ends loops early, silently, once an invocation group has run 65535 loop
/// iterations in all (see [`FLAG_LOOP_CAP`], which sees that exactly and is what a frame is
/// refused on).
pub const LOOP_BUDGET: u32 = 60_000;
/// Loop iterations one pixel's trace may take before it is flagged [`FLAG_LOOP_BUDGET`]: half
/// of [`LOOP_BUDGET`]. A segment enclosure's sum takes up to four terms an iteration, a
/// point's one (a word of a term list with fewer left costs one). A diagnostic: whether
/// llvmpipe's cap was reached is [`FLAG_LOOP_CAP`].
pub const TRACE_BUDGET: u32 = LOOP_BUDGET / 2;

/// The error of a frame in which the kernel saw a driver's loop cap end loops early
/// ([`FLAG_LOOP_CAP`]; `device`: the adapter's name): the image would be wrong there.
pub fn loop_cap_error(device: &str) -> crate::RenderError {
    crate::RenderError::Limit(format!(
        "some pixels need more loop iterations than this device ({device}) runs: it silently \
         ends loops after 65535 iterations of a SIMD group, and the image would be wrong. Use \
         a hardware GPU, the cpu backend, or fewer overlapping perturbations"
    ))
}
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
/// `GpuPixel::flags` bit: a ray's subdivision reached [`SEGMENT_DEPTH`] and a segment was
/// treated as a leaf.
pub const FLAG_STACK_FULL: u32 = 2;

/// `GpuPixel::flags` bit: the trace took more than [`TRACE_BUDGET`] loop iterations, or a cull
/// loop more than [`LOOP_BUDGET`].
pub const FLAG_LOOP_BUDGET: u32 = 4;

/// `GpuPixel::flags` bit: the coarse tile's list overflowed (its tiles scanned every
/// perturbation).
pub const FLAG_COARSE_OVERFLOW: u32 = 8;

/// Flag bit (of the group records' flags word): a loop cap of the driver ended loops of the
/// pixel pass early, so the pixel may be wrong. Seen exactly, by a last loop that must run
/// [`LOOP_CHECK_TRIPS`] iterations and ran fewer: Mesa's llvmpipe counts every loop
/// iteration of an invocation group (8 invocations on 256-bit SIMD) together and, past 65535,
/// ends every loop after its first iteration. Drivers without a cap never set it.
pub const FLAG_LOOP_CAP: u32 = 16;

/// Trip count of the pixel pass's loop-cap check ([`FLAG_LOOP_CAP`]), given as a uniform.
pub const LOOP_CHECK_TRIPS: u32 = 2;

/// Words of each pixel-pass workgroup's record in the group buffer: its pixels' counters
/// summed (64-bit cells and terms as low and high words, hit pixels, the OR of their flags,
/// the length of the coarse tile's list in its first workgroup).
pub const GROUP_WORDS: u32 = 8;
/// Word of a group record where the cells enclosed start (low word, then high word).
pub const GROUP_CELLS: u32 = 0;
/// Word of a group record where the terms evaluated start (low word, then high word).
pub const GROUP_TERMS: u32 = 2;
/// Word of a group record holding its hit pixels.
pub const GROUP_HITS: u32 = 4;
/// Word of a group record holding the OR of its pixels' `FLAG_*` bits.
pub const GROUP_FLAGS: u32 = 5;
/// Word of a group record holding, in the first workgroup of each coarse tile, how many
/// perturbations passed that coarse tile's cull (its list's true length, which may exceed the
/// capacity); 0 in the other workgroups.
pub const GROUP_COARSE: u32 = 6;

/// The WGSL files of the kernel, in the order [`kernel_source`] concatenates them.
pub const SOURCES: &[(&str, &str)] = &[
    ("layout.wgsl", include_str!("layout.wgsl")),
    ("eval.wgsl", include_str!("eval.wgsl")),
    ("paint.wgsl", include_str!("paint.wgsl")),
    ("raycast.wgsl", include_str!("raycast.wgsl")),
];

/// Words of the tile queue's header (binding [`plan::binding::QUEUE`]): the two indirect
/// dispatches' arguments, then the coarse tile lists.
pub const QUEUE_HEADER: u32 = 8;
/// Word of the tile queue where the general pixel pass's indirect dispatch arguments start
/// (workgroups across, down, deep).
pub const QUEUE_GENERAL: u32 = 0;
/// Word of the tile queue where the closed-form pixel pass's indirect dispatch arguments
/// start.
pub const QUEUE_CLOSED: u32 = 4;
/// Workgroups across of an indirect pixel dispatch (as many rows as the pass's list needs;
/// workgroup `QUEUE_ROW · y + x` takes the list's entry of that index, and those past the
/// list's end do nothing). Also the number of 8 × 8 tiles of a coarse tile.
pub const QUEUE_ROW: u32 = (COARSE_X / WORKGROUP_X) * (COARSE_Y / WORKGROUP_Y);
/// Word of each indirect dispatch's arguments in the tile queue (after the three arguments)
/// holding its list's length.
pub const QUEUE_LEN: u32 = 3;

/// Name of the pixel pass's entry point (one invocation per pixel).
pub const ENTRY_POINT: &str = "raycast";
/// Name of the cull pass's entry point (one workgroup of [`WORKGROUP_SIZE`] invocations per
/// coarse tile), dispatched before [`ENTRY_POINT`], with a barrier between them.
pub const CULL_ENTRY_POINT: &str = "cull";
/// Name of the pixel pass's entry point in closed form ([`KernelKey::closed`]).
pub const CLOSED_ENTRY_POINT: &str = "raycast_closed";
/// Name of the split pass's entry point (one workgroup, after the cull pass, in its timed
/// pass) of a frame that splits its tiles ([`KernelKey::split`]).
pub const SPLIT_ENTRY_POINT: &str = "compact";
/// The two passes in dispatch order, by the names of their general entry points (the names
/// of the pass times, [`FrameStats::gpu_pass_ms`](crate::FrameStats::gpu_pass_ms); a
/// closed-form frame's pixel pass is [`CLOSED_ENTRY_POINT`]).
pub const ENTRY_POINTS: [&str; 2] = [CULL_ENTRY_POINT, ENTRY_POINT];
/// Every entry point of the module: the cull pass, the two pixel passes, the split pass.
pub const ALL_ENTRY_POINTS: [&str; 4] = [
    CULL_ENTRY_POINT,
    ENTRY_POINT,
    CLOSED_ENTRY_POINT,
    SPLIT_ENTRY_POINT,
];

/// A constant the kernel sees: its WGSL name and value.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Const {
    /// A `u32` constant.
    U32(&'static str, u32),
    /// An `f32` constant.
    F32(&'static str, f32),
    /// A `bool` constant (the kernel's features, [`KernelKey`]).
    Bool(&'static str, bool),
}

/// Most objects of a scene without perturbations that the kernel solves in closed form
/// ([`KernelKey::closed`]); a scene with more takes the general kernel.
pub const CLOSED_OBJECTS: u32 = 16;

/// The features of a frame that the kernel is specialised for: each is a `bool` constant of
/// the generated header ([`KernelKey::constants`]), and the code a frame does not need sits
/// behind a constant that is false, so the shader compiler removes it. A backend builds one
/// pipeline per key and keeps it.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct KernelKey {
    /// `K_PERTS`: the scene has perturbations (else the cull pass is not dispatched and no
    /// code of the kernel visits perturbations).
    pub perturbed: bool,
    /// No perturbation and at most [`CLOSED_OBJECTS`] objects: the pixel pass is
    /// [`CLOSED_ENTRY_POINT`], which solves every ray exactly from its quadrics' roots,
    /// without the tile's cells, lists or search.
    pub closed: bool,
    /// `K_SINGLE`: the set-operation program is one object.
    pub single: bool,
    /// `K_PERSPECTIVE`: the perspective camera (else the orthographic).
    pub perspective: bool,
    /// `K_GEOMETRY`: depth and normals are written.
    pub geometry: bool,
    /// `K_PAINTED`: per-term colours (only with perturbations).
    pub painted: bool,
    /// `K_SPLIT`: perturbations and at most [`CLOSED_OBJECTS`] objects: the cull pass sorts
    /// the coarse tiles into two lists (binding [`plan::binding::QUEUE`]), those whose list of
    /// perturbations is empty for [`CLOSED_ENTRY_POINT`], the others for [`ENTRY_POINT`], and
    /// both pixel passes are dispatched indirectly, one row of workgroups a coarse tile.
    pub split: bool,
}

impl KernelKey {
    /// The key of a frame's uniform block (the scene's counts, the projection, the outputs).
    pub fn of(p: &GpuParams) -> KernelKey {
        let perturbed = p.counts[1] > 0;
        KernelKey {
            perturbed,
            closed: !perturbed && p.counts[0] <= CLOSED_OBJECTS,
            single: p.counts[2] == 1,
            perspective: p.size[2] == PROJ_PERSPECTIVE,
            geometry: p.geometry(),
            painted: perturbed && p.painted(),
            split: perturbed && p.counts[0] <= CLOSED_OBJECTS,
        }
    }

    /// Every key [`KernelKey::of`] can give.
    pub fn all() -> Vec<KernelKey> {
        let mut out = Vec::new();
        for bits in 0u32..128 {
            let b = |i: u32| bits & (1 << i) != 0;
            let k = KernelKey {
                perturbed: b(0),
                closed: b(1),
                single: b(2),
                perspective: b(3),
                geometry: b(4),
                painted: b(5),
                split: b(6),
            };
            // Closed form only without perturbations, per-term colours and the split only
            // with them.
            if !(k.closed && k.perturbed) && (k.perturbed || !(k.painted || k.split)) {
                out.push(k);
            }
        }
        out
    }

    /// The key's constants of the generated header ([`KernelKey::closed`] picks the entry
    /// point instead; `K_CLOSED` is `closed` too: the kernel reads the objects from the uniform block's
    /// copy, [`GpuParams::objects`], instead of the object buffer).
    pub fn constants(&self) -> [Const; 7] {
        [
            Const::Bool("K_PERTS", self.perturbed),
            Const::Bool("K_CLOSED", self.closed),
            Const::Bool("K_SINGLE", self.single),
            Const::Bool("K_PERSPECTIVE", self.perspective),
            Const::Bool("K_GEOMETRY", self.geometry),
            Const::Bool("K_PAINTED", self.painted),
            Const::Bool("K_SPLIT", self.split),
        ]
    }

    /// The entry points a frame of this key dispatches, in order: the cull pass, then the
    /// pixel pass ([`ENTRY_POINT`], or [`CLOSED_ENTRY_POINT`] in closed form).
    pub fn entry_points(&self) -> [&'static str; 2] {
        [
            CULL_ENTRY_POINT,
            if self.closed {
                CLOSED_ENTRY_POINT
            } else {
                ENTRY_POINT
            },
        ]
    }

    /// Whether the frame dispatches the cull pass (only a scene with perturbations has
    /// lists to cull).
    pub fn culls(&self) -> bool {
        self.perturbed
    }

    /// The general kernel with every feature (perturbations, per-term colours, depth and
    /// normals, the orthographic camera).
    pub const GENERAL: KernelKey = KernelKey {
        perturbed: true,
        closed: false,
        single: false,
        perspective: false,
        geometry: true,
        painted: true,
        split: false,
    };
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
        Const::U32("SEGMENT_DEPTH", SEGMENT_DEPTH),
        Const::U32("BF_LEVELS", BF_LEVELS),
        Const::U32("BF_SLABS", BF_SLABS),
        Const::U32("BF_QUEUE1", BF_QUEUE1),
        Const::U32("BF_QUEUE2", BF_QUEUE2),
        Const::U32("BF_QUEUE", BF_SLABS + BF_QUEUE1 + BF_QUEUE2),
        Const::U32("BF_SUBTILES", BF_SUBTILES),
        Const::U32("BF_SUBTILES_FINE", BF_SUBTILES_FINE),
        Const::U32("BF_GEO", BF_GEO),
        Const::U32("BF_MASK_WORDS", BF_MASK_WORDS),
        Const::U32("TILE_LIST_MAX", TILE_LIST_MAX as u32),
        Const::U32("SUB_LIST_MAX", SUB_LIST_MAX),
        Const::U32("SUB_LIST_WORDS", SUB_LIST_WORDS),
        Const::U32("BF_PARTS", BF_PARTS),
        Const::U32("TILE_OBJECTS", TILE_OBJECTS as u32),
        Const::U32("CLOSED_OBJECTS", CLOSED_OBJECTS),
        Const::U32("MASK_WORDS", MASK_WORDS as u32),
        Const::U32("COARSE_X", COARSE_X),
        Const::U32("COARSE_Y", COARSE_Y),
        Const::U32("COARSE_HEADER", COARSE_HEADER),
        Const::U32("LOOP_BUDGET", LOOP_BUDGET),
        Const::U32("TRACE_BUDGET", TRACE_BUDGET),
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
        Const::U32("FLAG_COARSE_OVERFLOW", FLAG_COARSE_OVERFLOW),
        Const::U32("FLAG_LOOP_CAP", FLAG_LOOP_CAP),
        Const::U32("GROUP_WORDS", GROUP_WORDS),
        Const::U32("GROUP_CELLS", GROUP_CELLS),
        Const::U32("GROUP_TERMS", GROUP_TERMS),
        Const::U32("GROUP_HITS", GROUP_HITS),
        Const::U32("GROUP_FLAGS", GROUP_FLAGS),
        Const::U32("GROUP_COARSE", GROUP_COARSE),
        Const::U32("BINDING_PARAMS", plan::binding::PARAMS),
        Const::U32("BINDING_OBJECTS", plan::binding::OBJECTS),
        Const::U32("BINDING_PERTS", plan::binding::PERTS),
        Const::U32("BINDING_PROGRAM", plan::binding::PROGRAM),
        Const::U32("BINDING_PIXELS", plan::binding::PIXELS),
        Const::U32("BINDING_TILES", plan::binding::TILES),
        Const::U32("BINDING_IMAGE", plan::binding::IMAGE),
        Const::U32("BINDING_GROUPS", plan::binding::GROUPS),
        Const::U32("BINDING_TERM_COLORS", plan::binding::COLORS),
        Const::U32("BINDING_TILE_QUEUE", plan::binding::QUEUE),
        Const::U32("QUEUE_HEADER", QUEUE_HEADER),
        Const::U32("QUEUE_GENERAL", QUEUE_GENERAL),
        Const::U32("QUEUE_CLOSED", QUEUE_CLOSED),
        Const::U32("QUEUE_ROW", QUEUE_ROW),
        Const::U32("QUEUE_LEN", QUEUE_LEN),
        Const::F32("AMBIENT", AMBIENT as f32),
        Const::F32("SPECULAR", SPECULAR as f32),
        Const::F32("SHININESS", SHININESS as f32),
    ]
}

/// The generated WGSL constant header of the kernel specialised for `key` (prepended to the
/// kernel by [`kernel_source`]).
pub fn constants_wgsl(key: KernelKey) -> String {
    let mut s = String::from("// Generated by fbs_core::gpu::constants_wgsl(); do not edit.\n");
    for c in constants().into_iter().chain(key.constants()) {
        match c {
            Const::U32(n, v) => writeln!(s, "const {n}: u32 = {v}u;"),
            // `{:?}` prints the shortest round-tripping decimal, with a `.0` for integers.
            Const::F32(n, v) => writeln!(s, "const {n}: f32 = {v:?};"),
            Const::Bool(n, v) => writeln!(s, "const {n}: bool = {v};"),
        }
        .expect("writing to a String");
    }
    s
}

/// The complete WGSL module of the kernel specialised for `key`: the constant header, then
/// [`SOURCES`].
pub fn kernel_source(key: KernelKey) -> String {
    let mut s = constants_wgsl(key);
    for (name, src) in SOURCES {
        writeln!(s, "\n// ---- {name} ----").expect("writing to a String");
        s.push_str(src);
    }
    s
}

/// The layout part alone (header and `layout.wgsl`), for layout checks.
pub fn layout_source() -> String {
    let mut s = constants_wgsl(KernelKey::GENERAL);
    s.push_str(SOURCES[0].1);
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sources_use_but_never_define_the_constants() {
        for (name, src) in SOURCES {
            for c in constants()
                .into_iter()
                .chain(KernelKey::GENERAL.constants())
            {
                let n = match c {
                    Const::U32(n, _) | Const::F32(n, _) | Const::Bool(n, _) => n,
                };
                assert!(
                    !src.contains(&format!("const {n}:")) && !src.contains(&format!("const {n} ")),
                    "{name} defines {n}, which belongs to the generated header"
                );
            }
        }
        let k = kernel_source(KernelKey::GENERAL);
        assert!(k.contains("const AMBIENT: f32 = 0.12;"));
        assert!(k.contains("const K_PERTS: bool = true;"));
        for ep in ALL_ENTRY_POINTS {
            assert!(k.contains(&format!("fn {ep}(")), "{ep}");
        }
    }

    #[test]
    fn breadth_first_shapes() {
        // The finest sub-tile is 2 x 2 pixels; slab and sub-tile indices fit their fields of a
        // queue entry (8 bits each); every level-0 cell's children fit level 1's queue, and
        // the queues hold whole sets of 8 children.
        const {
            assert!(WORKGROUP_X == 1 << BF_LEVELS && WORKGROUP_Y == 1 << BF_LEVELS);
            assert!(BF_SLABS << (BF_LEVELS - 1) <= 256 && BF_SUBTILES_FINE <= 256);
            assert!(BF_SLABS <= WORKGROUP_SIZE && BF_SLABS.is_power_of_two());
            assert!(BF_QUEUE1 == 8 * BF_SLABS && BF_QUEUE2.is_multiple_of(8));
            // The cells' classes of one level fit two bits a round in one word; the queue
            // holds the rays (two vectors, eight words, a pixel) before the levels start.
            assert!(
                BF_QUEUE1.div_ceil(WORKGROUP_SIZE) <= 16
                    && BF_QUEUE2.div_ceil(WORKGROUP_SIZE) <= 16
            );
            assert!(BF_SLABS + BF_QUEUE1 + BF_QUEUE2 >= 8 * WORKGROUP_SIZE);
            assert!(BF_MASK_WORDS * 32 == BF_SLABS << (BF_LEVELS - 1));
            assert!(BF_LEVELS == 3);
            // Sub-lists are whole words within the tile list; a part holds whole level-0
            // slabs.
            assert!(SUB_LIST_MAX.is_multiple_of(32) && SUB_LIST_MAX as usize <= TILE_LIST_MAX);
            assert!(BF_PARTS.is_power_of_two() && BF_SLABS.is_multiple_of(BF_PARTS));
        }
        assert_eq!(BF_SUBTILES, 21);
        assert_eq!(BF_SUBTILES_FINE, 16);
    }

    #[test]
    fn the_split_pass_stays_under_a_driver_loop_cap() {
        // The split pass (one workgroup) takes the coarse tiles an invocation at a time, each
        // with a loop of 4 and one of an iteration an 8 x 8 tile inside the image; Mesa's
        // llvmpipe ends loops silently after 65535 iterations of an invocation group (see
        // FLAG_LOOP_CAP), and the pass has no check of its own, so the largest frame must
        // stay below that.
        use crate::limits::{FRAME_BYTES_PER_PIXEL, MAX_FRAME_BYTES, MAX_SIDE};
        let pixels = MAX_FRAME_BYTES / FRAME_BYTES_PER_PIXEL;
        let side = MAX_SIDE as u64;
        let coarse = pixels / (COARSE_X * COARSE_Y) as u64
            + 2 * side.div_ceil(COARSE_X.min(COARSE_Y) as u64)
            + 1;
        let per_invocation = coarse.div_ceil(WORKGROUP_SIZE as u64);
        let iterations = per_invocation * (1 + 4 + QUEUE_ROW as u64);
        assert!(iterations < 65_535, "{iterations}");
    }

    #[test]
    fn a_workgroup_writes_its_record_a_word_an_invocation() {
        // reset_box and reset_sum zero, and the pixel passes write, the record's words and
        // the tile's box and counts one an invocation (nine words before the record's).
        const {
            assert!(GROUP_WORDS <= WORKGROUP_SIZE && WORKGROUP_SIZE >= 9);
            assert!(GROUP_CELLS + 1 < GROUP_WORDS && GROUP_TERMS + 1 < GROUP_WORDS);
            assert!(GROUP_HITS < GROUP_WORDS && GROUP_FLAGS < GROUP_WORDS);
            assert!(GROUP_COARSE < GROUP_WORDS);
        }
        // The closed-form pass's record sums ten-bit counts of its pixels.
        const { assert!(WORKGROUP_SIZE < 1024) }
    }

    #[test]
    fn tile_list_is_a_power_of_two() {
        assert!(TILE_LIST_MAX.is_power_of_two());
        assert!(TILE_LIST_MAX >= WORKGROUP_SIZE as usize);
    }

    #[test]
    fn coarse_tiles_hold_whole_workgroup_tiles() {
        // A pixel workgroup lies in exactly one coarse tile, and the coarse tile's first
        // workgroup (which reports the cull's counters) exists whenever the coarse tile does.
        const {
            assert!(COARSE_X.is_multiple_of(WORKGROUP_X) && COARSE_Y.is_multiple_of(WORKGROUP_Y));
            assert!(COARSE_X > WORKGROUP_X && COARSE_Y > WORKGROUP_Y);
            assert!(COARSE_LIST_MAX as usize >= TILE_LIST_MAX);
            // The cull pass takes one 8 x 8 tile an invocation, and their mask is two words.
            assert!(QUEUE_ROW == WORKGROUP_SIZE && QUEUE_ROW == 64);
            assert!(COARSE_X / WORKGROUP_X == 8 && WORKGROUP_X * WORKGROUP_Y == 64);
            assert!(
                QUEUE_LEN < QUEUE_CLOSED - QUEUE_GENERAL && QUEUE_CLOSED + QUEUE_LEN < QUEUE_HEADER
            );
        }
        let flags = [
            FLAG_TILE_OVERFLOW,
            FLAG_STACK_FULL,
            FLAG_LOOP_BUDGET,
            FLAG_COARSE_OVERFLOW,
            FLAG_LOOP_CAP,
        ];
        assert_eq!(flags.iter().fold(0, |a, f| a | f).count_ones(), 5);
    }
}
