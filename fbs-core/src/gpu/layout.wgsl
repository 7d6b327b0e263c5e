// Buffers of the fbs ray-casting kernel. Mirrored in Rust by fbs_core::gpu::pack
// (GpuParams, GpuObject, GpuPert, GpuPixel; the tile, image, group and colour buffers are
// plain words); the constants come from the generated header, the binding numbers too
// (fbs_core::gpu::plan::binding).

struct Params {
    eye: vec4<f32>,      // perspective eye; w unused
    fwd: vec4<f32>,      // forward; w = tan(fov_y / 2) * aspect
    right: vec4<f32>,    // right; w = tan(fov_y / 2)
    up: vec4<f32>,       // up; w = aspect (orthographic half-width)
    bmin: vec4<f32>,     // clip bounds, lower corner; w = epsilon
    bmax: vec4<f32>,     // clip bounds, upper corner
    size: vec4<u32>,     // width, height, projection, number of lights
    counts: vec4<u32>,   // objects, perturbations, program words, background RGBA8
    coarse: vec4<u32>,   // coarse tiles across, down, list capacity, words per tile record
    outputs: vec4<u32>,  // x: write depth and normals (1) or not (0); y: 2, the trip count
                         // of the loop-cap check; z: per-term colours in term_colors (1) or
                         // not (0); w unused
    lights: array<vec4<f32>, MAX_LIGHTS>,  // direction towards the light, intensity
    // The first CLOSED_OBJECTS objects (the buffer's, word for word; zero past the scene's),
    // which the closed-form kernel (K_CLOSED) reads instead of the object buffer.
    objs: array<Object, CLOSED_OBJECTS>,
}

// Quadric coefficients, in the order xx yy zz xy xz yz x y z c, about the pivot, in whole
// vectors (fbs_core::gpu::GpuObject and GpuPert word for word), so that reading one costs
// a few vector loads: a driver that runs invocations as SIMD lanes reads a buffer at an
// index that varies by lane one lane at a time for each load.
struct Object {
    qa: vec4<f32>,   // xx yy zz xy
    qb: vec4<f32>,   // xz yz x y
    qc: vec4<u32>,   // z, c (as f32 bits), first perturbation, number of perturbations
    pc: vec4<f32>,   // pivot xyz, red
    cp: vec4<f32>,   // green, blue, padding
}

struct Pert {
    qa: vec4<f32>,   // xx yy zz xy
    qb: vec4<f32>,   // xz yz x y
    qc: vec4<f32>,   // z, c, form factor, object (as bits)
    pv: vec4<f32>,   // pivot xyz, padding
    lo: vec4<f32>,   // support box's lower corner (scene coordinates); w: 1 bounded, 0 not
    hi: vec4<f32>,   // support box's upper corner
}

// Depth and normal of one pixel (written only when params.outputs.x is 1).
struct Pixel {
    depth: f32,
    normal: array<f32, 3>,
}

@group(0) @binding(BINDING_PARAMS) var<uniform> params: Params;
@group(0) @binding(BINDING_OBJECTS) var<storage, read> objects: array<Object>;
@group(0) @binding(BINDING_PERTS) var<storage, read> perts: array<Pert>;
@group(0) @binding(BINDING_PROGRAM) var<storage, read> program: array<u32>;
@group(0) @binding(BINDING_PIXELS) var<storage, read_write> pixels: array<Pixel>;
// Written by the cull pass, read by the pixel pass: per coarse tile (row-major), a record of
// params.coarse.w words, COARSE_HEADER words of header (see fbs_core::gpu::COARSE_HEADER:
// counts, flags, and where the frame splits its tiles the mask of its 8x8 tiles that some
// perturbation of the list can reach) then up to params.coarse.z perturbation indices
// (unordered).
@group(0) @binding(BINDING_TILES) var<storage, read_write> tiles: array<u32>;
// The image: one sRGB RGBA8 word per pixel (red in the low byte), row-major.
@group(0) @binding(BINDING_IMAGE) var<storage, read_write> image: array<u32>;
// Per pixel-pass workgroup (row-major over the dispatch), GROUP_WORDS words: the counters of
// its pixels summed (see fbs_core::gpu::GROUP_WORDS).
@group(0) @binding(BINDING_GROUPS) var<storage, read_write> groups: array<u32>;
// Per-term colours (fbs_core::paint), when params.outputs.z is 1: one linear RGB colour per
// perturbation (w unused); else one unused entry.
@group(0) @binding(BINDING_TERM_COLORS) var<storage, read> term_colors: array<vec4<f32>>;
// Written by the split pass (compact) where the frame splits its tiles (K_SPLIT), read by
// both pixel passes: QUEUE_HEADER words of header (the general pass's indirect dispatch
// arguments at QUEUE_GENERAL, the closed-form pass's at QUEUE_CLOSED: QUEUE_ROW workgroups
// across, enough rows for the list, 1; then the list's length), then one word an 8x8 tile of
// the image: the general list from the front, the closed-form list from the back (row-major
// tile indices, unordered).
@group(0) @binding(BINDING_TILE_QUEUE) var<storage, read_write> tile_queue: array<u32>;
