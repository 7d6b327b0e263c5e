// Buffers of the fbs ray-casting kernel. Mirrored in Rust by fbs_core::gpu::pack
// (GpuParams, GpuObject, GpuPert, GpuPixel; the tile buffer is plain words); the constants come from the generated header.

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
    lights: array<vec4<f32>, MAX_LIGHTS>,  // direction towards the light, intensity
}

// Quadric coefficients, in the order xx yy zz xy xz yz x y z c, about the pivot.
struct Object {
    q: array<f32, 10>,
    first: u32,
    count: u32,
    pivot: array<f32, 3>,
    color: array<f32, 3>,
    pad: array<u32, 2>,
}

struct Pert {
    q: array<f32, 10>,
    f: f32,
    object: u32,
    pivot: array<f32, 3>,
    pad: u32,
}

struct Pixel {
    depth: f32,
    normal: array<f32, 3>,
    rgba: u32,
    cells: u32,
    terms: u32,
    flags: u32,
}

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> objects: array<Object>;
@group(0) @binding(2) var<storage, read> perts: array<Pert>;
@group(0) @binding(3) var<storage, read> program: array<u32>;
@group(0) @binding(4) var<storage, read_write> pixels: array<Pixel>;
// Written by the cull pass, read by the pixel pass: per coarse tile (row-major), a record of
// params.coarse.w words, COARSE_HEADER words of header (see fbs_core::gpu::COARSE_HEADER)
// then up to params.coarse.z perturbation indices (unordered).
@group(0) @binding(5) var<storage, read_write> tiles: array<u32>;
