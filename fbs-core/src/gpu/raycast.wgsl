// The entry points: the cull pass (one workgroup per coarse tile) and the pixel pass (one
// invocation per pixel, one workgroup per tile). See fbs_core::gpu.

struct Ray {
    o: vec3<f32>,
    d: vec3<f32>,
    tmin: f32,
    tmax: f32,
    en: vec3<f32>,   // outward normal of the face where the ray enters the bounds
}

// The tile's cell (bounding box of its rays' clipped segments) as order-preserving bits:
// min x, y, z, then max x, y, z.
var<workgroup> wg_box: array<atomic<u32>, 6>;
var<workgroup> wg_count: atomic<u32>;
var<workgroup> wg_terms: atomic<u32>;
var<workgroup> wg_flags: atomic<u32>;
var<workgroup> wg_n: u32;
// The workgroup's counters, summed over its pixels (GROUP_* word positions of its record).
var<workgroup> wg_sum: array<atomic<u32>, GROUP_WORDS>;

// Words of a coarse tile record's header (COARSE_HEADER of them).
const TILE_COUNT: u32 = 0u;   // perturbations that passed (> capacity: overflow)
const TILE_TERMS: u32 = 1u;   // perturbations tested
const TILE_FLAGS: u32 = 2u;   // FLAG_* bits of the cull
const TILE_CELLS: u32 = 3u;   // cells enclosed (1, or 0 when no ray meets the bounds)

fn order_bits(x: f32) -> u32 {
    let b = bitcast<u32>(x);
    return select(b | 0x80000000u, ~b, (b & 0x80000000u) != 0u);
}

fn unorder_bits(u: u32) -> f32 {
    return bitcast<f32>(select(~u, u & 0x7fffffffu, (u & 0x80000000u) != 0u));
}

// camera::clip: the slab method, recording the entry face.
fn clip(o: vec3<f32>, d: vec3<f32>) -> Ray {
    var tmin = 0.0;
    var tmax = 3.0e38;
    var en = -d;
    for (var i = 0; i < 3; i += 1) {
        let di = d[i];
        let oi = o[i];
        let lo = params.bmin[i];
        let hi = params.bmax[i];
        if (di == 0.0) {
            if (oi < lo || oi > hi) {
                tmax = -1.0;
            }
        } else {
            let inv = 1.0 / di;
            var t0 = (hi - oi) * inv;
            var t1 = (lo - oi) * inv;
            if (inv > 0.0) {
                t0 = (lo - oi) * inv;
                t1 = (hi - oi) * inv;
            }
            let face = select(1.0, -1.0, di > 0.0);
            if (t0 > tmin) {
                tmin = t0;
                en = vec3<f32>(0.0);
                en[i] = face;
            } else if (t0 == tmin && tmin == 0.0 && (oi == lo || oi == hi)) {
                en = vec3<f32>(0.0);
                en[i] = face;
            }
            tmax = min(tmax, t1);
        }
    }
    return Ray(o, d, tmin, tmax, en);
}

// RayGen::ray: the ray through the centre of pixel (row, col), clipped to the bounds.
fn make_ray(col: u32, row: u32) -> Ray {
    let w = f32(params.size.x);
    let h = f32(params.size.y);
    let nx = -1.0 + 2.0 * (f32(col) + 0.5) / w;
    let ny = 1.0 - 2.0 * (f32(row) + 0.5) / h;
    if (params.size.z == PROJ_ORTHOGRAPHIC) {
        return clip(vec3<f32>(params.up.w * nx, ny, 1.0), vec3<f32>(0.0, 0.0, -1.0));
    }
    let fwd = params.fwd.xyz;
    let dd = fwd + (nx * params.fwd.w) * params.right.xyz + (ny * params.right.w) * params.up.xyz;
    let len = length(dd);
    var d = fwd;
    if (len > 0.0) {
        d = dd / len;
    }
    return clip(params.eye.xyz, d);
}

fn reset_box(lid: u32) {
    if (lid == 0u) {
        for (var k = 0u; k < 3u; k += 1u) {
            atomicStore(&wg_box[k], 0xffffffffu);
            atomicStore(&wg_box[k + 3u], 0u);
        }
        atomicStore(&wg_count, 0u);
        atomicStore(&wg_terms, 0u);
        atomicStore(&wg_flags, 0u);
        for (var k = 0u; k < GROUP_WORDS; k += 1u) {
            atomicStore(&wg_sum[k], 0u);
        }
    }
}

// Add v to the 64-bit counter at words k (low) and k + 1 (high) of wg_sum.
fn wg_add64(k: u32, v: u32) {
    let old = atomicAdd(&wg_sum[k], v);
    if (old > 0xffffffffu - v) {
        atomicAdd(&wg_sum[k + 1u], 1u);
    }
}

// Add a live ray's clipped segment to the workgroup's box.
fn grow_box(ray: Ray) {
    let a = ray.o + ray.tmin * ray.d;
    let b = ray.o + ray.tmax * ray.d;
    let lo = min(a, b);
    let hi = max(a, b);
    for (var k = 0u; k < 3u; k += 1u) {
        atomicMin(&wg_box[k], order_bits(lo[k]));
        atomicMax(&wg_box[k + 3u], order_bits(hi[k]));
    }
}

fn box_lo() -> vec3<f32> {
    return vec3<f32>(unorder_bits(atomicLoad(&wg_box[0])), unorder_bits(atomicLoad(&wg_box[1])),
                     unorder_bits(atomicLoad(&wg_box[2])));
}

fn box_hi() -> vec3<f32> {
    return vec3<f32>(unorder_bits(atomicLoad(&wg_box[3])), unorder_bits(atomicLoad(&wg_box[4])),
                     unorder_bits(atomicLoad(&wg_box[5])));
}

// The cull pass: one workgroup per coarse tile of COARSE_X x COARSE_Y pixels. Its cell is the
// bounding box of the clipped segments of all its pixels' rays (the same rays, built by the
// same code, as the pixel pass's tiles inside it), widened twice as much as a tile's; every
// perturbation whose Q can be positive over it (q_box, as the pixel pass's tile cull) goes
// to the tile's list, in no particular order. A tile with more than the capacity records the
// true count, and the pixel pass then scans every perturbation (exact, slower).
@compute @workgroup_size(WG_SIZE, 1, 1)
fn cull(@builtin(workgroup_id) wid: vec3<u32>,
        @builtin(local_invocation_index) lid: u32) {
    reset_box(lid);
    workgroupBarrier();

    let x0 = wid.x * COARSE_X;
    let y0 = wid.y * COARSE_Y;
    for (var k = lid; k < COARSE_X * COARSE_Y; k += WG_SIZE) {
        let col = x0 + k % COARSE_X;
        let row = y0 + k / COARSE_X;
        if (col < params.size.x && row < params.size.y) {
            let ray = make_ray(col, row);
            if (ray.tmin <= ray.tmax) {
                grow_box(ray);
            }
        }
    }
    workgroupBarrier();

    let any_live = atomicLoad(&wg_box[0]) != 0xffffffffu;
    let cap = params.coarse.z;
    let base = (wid.y * params.coarse.x + wid.x) * params.coarse.w;
    if (any_live) {
        let bmin = box_lo();
        let bmax = box_hi();
        let c = 0.5 * (bmin + bmax);
        let h = 0.5 * (bmax - bmin) + vec3<f32>(2.0e-6) + 2.0e-6 * max(abs(bmin), abs(bmax));
        let n_perts = params.counts.y;
        var tested = 0u;
        for (var i = lid; i < n_perts; i += WG_SIZE) {
            tested += 1u;
            if (q_box(pert_quad(i), c, h).y > 0.0) {
                let slot = atomicAdd(&wg_count, 1u);
                if (slot < cap) {
                    tiles[base + COARSE_HEADER + slot] = i;
                }
            }
        }
        atomicAdd(&wg_terms, tested);
        if (tested > LOOP_BUDGET) {
            atomicOr(&wg_flags, FLAG_LOOP_BUDGET);
        }
    }
    workgroupBarrier();
    if (lid == 0u) {
        tiles[base + TILE_COUNT] = atomicLoad(&wg_count);
        tiles[base + TILE_TERMS] = atomicLoad(&wg_terms);
        tiles[base + TILE_FLAGS] = atomicLoad(&wg_flags);
        tiles[base + TILE_CELLS] = select(0u, 1u, any_live);
    }
}

fn value_at(ray: Ray, t: f32) -> f32 {
    return scene_point(ray.o + t * ray.d).value;
}

// Root of F on [ta, tb] with F(ta) < 0 <= F(tb): regula falsi with the Illinois weights,
// keeping the bracket, bisecting every eighth step; done when the bracket or the step is
// below the tolerance (a fraction of epsilon, or a few f32 ulps of t).
fn refine(ray: Ray, ta: f32, tb: f32, fa0: f32, fb0: f32) -> f32 {
    var a = ta;
    var b = tb;
    var fa = fa0;
    var fb = fb0;
    var side = 0;
    var m = b;
    var prev = a;
    let tol = max(0.01 * params.bmin.w, 2.5e-7 * max(1.0, abs(tb)));
    for (var it = 0u; it < REFINE_ITERS && b - a > tol && abs(m - prev) > 0.25 * tol; it += 1u) {
        g_iters += 1u;
        prev = m;
        m = 0.5 * (a + b);
        if ((it & 7u) != 7u && fb != fa) {
            let s = b - fb * (b - a) / (fb - fa);
            if (s > a && s < b) {
                m = s;
            }
        }
        let fm = value_at(ray, m);
        if (fm >= 0.0) {
            b = m;
            fb = fm;
            if (side == 1) {
                fa *= 0.5;
            }
            side = 1;
        } else {
            a = m;
            fa = fm;
            if (side == -1) {
                fb *= 0.5;
            }
            side = -1;
        }
    }
    return clamp(m, a, b);
}

struct Hit {
    t: f32,      // < 0: no hit
    id: u32,     // active operand (Sample::id)
    cut: bool,   // on the cut face (the ray starts inside)
}

// The segment stack (module scope, like the program's stacks).
var<private> lo_t: array<f32, SEGMENT_STACK>;
var<private> hi_t: array<f32, SEGMENT_STACK>;

// The first hit along the ray: cut face, then segments front to back. One exit, no early
// returns (drivers that lower returns to loops then count the whole trace as one loop nest).
fn trace(ray: Ray) -> Hit {
    let s0 = scene_point(ray.o + ray.tmin * ray.d);
    var hit = Hit(-1.0, 0u, false);
    if (s0.value >= 0.0) {
        hit = Hit(ray.tmin, s0.id, true);
    } else {
        lo_t[0] = ray.tmin;
        hi_t[0] = ray.tmax;
        var sp = 1u;
        let leaf = max(params.bmin.w, 4.0e-7 * max(1.0, abs(ray.tmax)));
        var t_hit = -1.0;
        // Invariant: F < 0 on [tmin, t0] of the popped segment (everything before it was
        // rejected or passed over), so F(t0) <= 0.
        while (sp > 0u && t_hit < 0.0) {
            g_iters += 1u;
            sp -= 1u;
            let t0 = lo_t[sp];
            let t1 = hi_t[sp];
            let w = 0.5 * (t1 - t0);
            let tc = t0 + w;
            let e = scene_seg(ray.o + tc * ray.d, ray.d, w);
            let full = sp + 2u > SEGMENT_STACK;
            if (e.y < 0.0) {
                // All outside.
            } else if (e.x > 0.0) {
                t_hit = t0;            // all inside: the crossing is at t0 (to rounding)
            } else if (e.w < 0.0) {
                // Decreasing from F(t0) <= 0: no root.
            } else if (e.z > 0.0 || 2.0 * w <= leaf || full) {
                // Increasing (at most one root), or a leaf: refine a sign change, if any.
                if (full && e.z <= 0.0 && 2.0 * w > leaf) {
                    g_flags |= FLAG_STACK_FULL;
                }
                let f1 = value_at(ray, t1);
                if (f1 >= 0.0) {
                    let f0 = value_at(ray, t0);
                    if (f0 >= 0.0) {
                        t_hit = t0;
                    } else {
                        t_hit = refine(ray, t0, t1, f0, f1);
                    }
                }
            } else {
                lo_t[sp] = tc;
                hi_t[sp] = t1;
                lo_t[sp + 1u] = t0;
                hi_t[sp + 1u] = tc;
                sp += 2u;
            }
        }
        if (t_hit >= 0.0) {
            hit = Hit(t_hit, scene_point(ray.o + t_hit * ray.d).id, false);
        }
    }
    return hit;
}

// Whether a loop cap of the driver has ended loops early in this invocation: a loop that
// must run params.outputs.y (2) iterations ran fewer. Mesa's llvmpipe counts the iterations of
// every loop an invocation group runs, together, and once 65535 have run, every loop stops
// after its first iteration; called after every other loop of the pixel pass, this sees it.
fn loop_cap_hit() -> bool {
    var n = 0u;
    loop {
        n += 1u;
        if (n >= params.outputs.y) {
            break;
        }
    }
    return n < params.outputs.y;
}

// shade::shade: ambient + Lambert + Blinn-Phong, clamped to [0, 1].
fn shade(albedo: vec3<f32>, n: vec3<f32>, v: vec3<f32>) -> vec3<f32> {
    var diffuse = AMBIENT;
    var spec = 0.0;
    let nl = min(params.size.w, MAX_LIGHTS);
    for (var i = 0u; i < nl; i += 1u) {
        let l = params.lights[i];
        let ndl = dot(n, l.xyz);
        if (ndl > 0.0) {
            diffuse += l.w * ndl;
            let hv = l.xyz + v;
            let hl = length(hv);
            if (hl > 0.0) {
                let ndh = max(dot(n, hv / hl), 0.0);
                if (ndh > 0.0) {
                    spec += l.w * SPECULAR * pow(ndh, SHININESS);
                }
            }
        }
    }
    return clamp(albedo * diffuse + vec3<f32>(spec), vec3<f32>(0.0), vec3<f32>(1.0));
}

// shade::to_srgb8.
fn srgb8(x: f32) -> u32 {
    let v = clamp(x, 0.0, 1.0);
    var s = 12.92 * v;
    if (v > 0.0031308) {
        s = 1.055 * pow(v, 1.0 / 2.4) - 0.055;
    }
    return u32(clamp(floor(s * 255.0 + 0.5), 0.0, 255.0));
}

@compute @workgroup_size(WG_X, WG_Y, 1)
fn raycast(@builtin(global_invocation_id) gid: vec3<u32>,
           @builtin(workgroup_id) wid: vec3<u32>,
           @builtin(num_workgroups) nwg: vec3<u32>,
           @builtin(local_invocation_index) lid: u32) {
    reset_box(lid);
    workgroupBarrier();

    // 1. This pixel's ray; the tile's cell is the bounding box of the clipped segments.
    let width = params.size.x;
    let inside = gid.x < width && gid.y < params.size.y;
    let ray = make_ray(gid.x, gid.y);
    let live = inside && ray.tmin <= ray.tmax;
    if (live) {
        grow_box(ray);
    }
    workgroupBarrier();

    // 2. Cull the coarse tile's list (or, when it overflowed, every perturbation) against
    //    the cell (Taylor bound about its centre).
    let per_x = COARSE_X / WG_X;
    let per_y = COARSE_Y / WG_Y;
    let cbase = ((wid.y / per_y) * params.coarse.x + wid.x / per_x) * params.coarse.w;
    let c_count = tiles[cbase + TILE_COUNT];
    let c_over = c_count > params.coarse.z;
    let any_live = atomicLoad(&wg_box[0]) != 0xffffffffu;
    var cull_iters = 0u;
    if (any_live) {
        let bmin = box_lo();
        let bmax = box_hi();
        let c = 0.5 * (bmin + bmax);
        // Widened by a little more than the rounding of the points evaluated later.
        let h = 0.5 * (bmax - bmin) + vec3<f32>(1.0e-6) + 1.0e-6 * max(abs(bmin), abs(bmax));
        let n_scan = select(c_count, params.counts.y, c_over);
        for (var k = lid; k < n_scan; k += WG_SIZE) {
            cull_iters += 1u;
            var i = k;
            if (!c_over) {
                i = tiles[cbase + COARSE_HEADER + k];
            }
            if (q_box(pert_quad(i), c, h).y > 0.0) {
                let slot = atomicAdd(&wg_count, 1u);
                if (slot < TILE_LIST_MAX) {
                    tile_list[slot] = i;
                }
            }
        }
        atomicAdd(&wg_terms, cull_iters);
    }
    workgroupBarrier();
    if (lid == 0u) {
        wg_n = atomicLoad(&wg_count);
    }
    let n = workgroupUniformLoad(&wg_n);
    let overflow = n > TILE_LIST_MAX;

    // 3. Sort the tile list (bitonic, padded to a power of two) so that each object's
    //    perturbations are contiguous.
    var p = 1u;
    if (!overflow) {
        while (p < n) {
            p = p << 1u;
        }
    }
    for (var i = n + lid; i < p; i += WG_SIZE) {
        tile_list[i] = 0xffffffffu;
    }
    workgroupBarrier();
    for (var k = 2u; k <= p; k = k << 1u) {
        for (var j = k >> 1u; j > 0u; j = j >> 1u) {
            for (var i = lid; i < p; i += WG_SIZE) {
                let l = i ^ j;
                if (l > i) {
                    let x = tile_list[i];
                    let y = tile_list[l];
                    if ((x > y) == ((i & k) == 0u)) {
                        tile_list[i] = y;
                        tile_list[l] = x;
                    }
                }
            }
            workgroupBarrier();
        }
    }

    // 4. Where each object's perturbations lie in the sorted list.
    g_overflow = overflow;
    g_len = min(n, TILE_LIST_MAX);
    let n_obj = min(params.counts.x, TILE_OBJECTS);
    if (!overflow) {
        for (var o = lid; o < n_obj; o += WG_SIZE) {
            let first = objects[o].first;
            tile_ranges[o] = vec2<u32>(lower_bound(first), lower_bound(first + objects[o].count));
        }
    }
    workgroupBarrier();

    g_cells = 0u;
    g_terms = 0u;
    g_flags = 0u;
    if (lid == 0u && any_live) {
        g_cells = 1u;
        g_terms = atomicLoad(&wg_terms);
    }
    // The coarse tile's cull is counted once, on the first pixel of its first tile.
    if (lid == 0u && wid.x % per_x == 0u && wid.y % per_y == 0u) {
        g_cells += tiles[cbase + TILE_CELLS];
        g_terms += tiles[cbase + TILE_TERMS];
        g_flags |= tiles[cbase + TILE_FLAGS];
    }
    if (overflow) {
        g_flags |= FLAG_TILE_OVERFLOW;
    }
    if (c_over) {
        g_flags |= FLAG_COARSE_OVERFLOW;
    }
    if (cull_iters > LOOP_BUDGET) {
        g_flags |= FLAG_LOOP_BUDGET;
    }
    // 5. This ray's own cull: which listed perturbations can be positive on its segment.
    // (ray_mask starts zeroed, as every private variable does.)
    if (live && !overflow) {
        let w = 0.5 * (ray.tmax - ray.tmin);
        let xc = ray.o + (ray.tmin + w) * ray.d;
        for (var k = 0u; k < g_len; k += 1u) {
            if (reaches_ray(tile_list[k], xc, ray.d, w)) {
                ray_mask[k >> 5u] |= 1u << (k & 31u);
            }
        }
        g_cells += 1u;
        g_terms += g_len;
    }

    // 6. Trace, shade, write.
    if (inside) {
        var nan_bits = 0x7fc00000u;
        let nan = bitcast<f32>(nan_bits);
        var depth = nan;
        var normal = vec3<f32>(nan);
        var rgba = params.counts.w;
        var hit_px = false;
        if (live) {
            g_iters = 0u;
            let hit = trace(ray);
            if (g_iters > TRACE_BUDGET) {
                g_flags |= FLAG_LOOP_BUDGET;
            }
            if (hit.t >= 0.0) {
                let obj = hit.id & ~NEGATED;
                let x = ray.o + hit.t * ray.d;
                var nrm = ray.en;
                var shading_n = ray.en;
                if (!hit.cut) {
                    let g = object_grad(obj, x);
                    let gl = length(g);
                    if (gl > 0.0) {
                        nrm = select(-g, g, (hit.id & NEGATED) != 0u) / gl;
                        shading_n = nrm;
                    } else {
                        nrm = vec3<f32>(nan);
                        shading_n = vec3<f32>(0.0);
                    }
                }
                let c = shade(paint_albedo(hit.id, x), shading_n, -ray.d);
                depth = hit.t;
                hit_px = true;
                normal = nrm;
                rgba = srgb8(c.x) | (srgb8(c.y) << 8u) | (srgb8(c.z) << 16u) | (255u << 24u);
            }
        }
        // After the last loop of the pass that could need many iterations.
        if (loop_cap_hit()) {
            g_flags |= FLAG_LOOP_CAP;
        }
        let idx = gid.y * width + gid.x;
        image[idx] = rgba;
        if (params.outputs.x != 0u) {
            pixels[idx].depth = depth;
            pixels[idx].normal[0] = normal.x;
            pixels[idx].normal[1] = normal.y;
            pixels[idx].normal[2] = normal.z;
        }
        wg_add64(GROUP_CELLS, g_cells);
        wg_add64(GROUP_TERMS, g_terms);
        if (hit_px) {
            atomicAdd(&wg_sum[GROUP_HITS], 1u);
        }
        atomicOr(&wg_sum[GROUP_FLAGS], g_flags);
    }

    // 7. The workgroup's record: its pixels' counters summed (no loop: it must be written
    //    whole even where a loop cap has cut loops short).
    workgroupBarrier();
    if (lid == 0u) {
        let gbase = (wid.y * nwg.x + wid.x) * GROUP_WORDS;
        groups[gbase] = atomicLoad(&wg_sum[0]);
        groups[gbase + 1u] = atomicLoad(&wg_sum[1]);
        groups[gbase + 2u] = atomicLoad(&wg_sum[2]);
        groups[gbase + 3u] = atomicLoad(&wg_sum[3]);
        groups[gbase + 4u] = atomicLoad(&wg_sum[4]);
        groups[gbase + 5u] = atomicLoad(&wg_sum[5]);
        groups[gbase + 6u] = atomicLoad(&wg_sum[6]);
        groups[gbase + 7u] = atomicLoad(&wg_sum[7]);
    }
}
