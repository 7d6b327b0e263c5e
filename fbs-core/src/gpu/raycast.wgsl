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
const TILE_CELLS: u32 = 3u;   // cells enclosed (the coarse tile's and its tested 8x8 tiles')
const TILE_REACHED: u32 = 4u; // two words: the 8x8 tiles some listed perturbation can reach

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

// (Each word by its own invocation: a driver that runs invocations as SIMD lanes makes a
// workgroup store one lane at a time, and runs the code of `lid == 0u` in every SIMD group.)
fn reset_box(lid: u32) {
    if (lid < 6u) {
        atomicStore(&wg_box[lid], select(0u, 0xffffffffu, lid < 3u));
    } else if (lid == 6u) {
        atomicStore(&wg_count, 0u);
    } else if (lid == 7u) {
        atomicStore(&wg_terms, 0u);
    } else if (lid == 8u) {
        atomicStore(&wg_flags, 0u);
    }
    reset_sum(lid);
}

// Zero the workgroup's counters (wg_sum), a word an invocation.
fn reset_sum(lid: u32) {
    if (lid < GROUP_WORDS) {
        atomicStore(&wg_sum[lid], 0u);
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

// The rays of the perspective camera through a rectangle of pixel centres (columns c.x to
// c.y, rows r.x to r.y) widened by a pixel, as a cone: its axis (xyz, a unit vector) and
// half-angle (w), the largest angle between the axis and a corner ray (the cone of that
// half-angle about the axis is convex and holds the corners, so all rays between them; past
// one radian, 4, more than any angle).
fn tile_cone(c: vec2<f32>, r: vec2<f32>) -> vec4<f32> {
    let w = f32(params.size.x);
    let h = f32(params.size.y);
    var d: array<vec3<f32>, 4>;
    var sum = vec3<f32>(0.0);
    for (var k = 0u; k < 4u; k += 1u) {
        let col = select(c.x - 1.0, c.y + 1.0, (k & 1u) != 0u);
        let row = select(r.x - 1.0, r.y + 1.0, (k & 2u) != 0u);
        let nx = -1.0 + 2.0 * (col + 0.5) / w;
        let ny = 1.0 - 2.0 * (row + 0.5) / h;
        d[k] = normalize(params.fwd.xyz + (nx * params.fwd.w) * params.right.xyz
                         + (ny * params.right.w) * params.up.xyz);
        sum += d[k];
    }
    let axis = normalize(sum);
    var half = 0.0;
    for (var k = 0u; k < 4u; k += 1u) {
        half = max(half, atan2(length(cross(d[k], axis)), dot(d[k], axis)));
    }
    if (half > 1.0) {
        // A wide rectangle's rays between its corners may lie farther from the axis than
        // the corners do: a half-angle that every direction is within.
        half = 4.0;
    }
    return vec4<f32>(axis, half);
}

// Whether perturbation i's support can meet a ray through a pixel centre of the rectangle of
// columns c.x to c.y and rows r.x to r.y (cone: that rectangle's tile_cone under the
// perspective camera). Its box (lo, hi) widened against the rounding of the rays' points
// must meet the rays: the box's image on the image plane must meet the rectangle widened by
// a pixel (and by the rounding of the rays' directions): under the orthographic camera its x
// and y, under the perspective one the bounding rectangle of its corners' images (true where
// a corner is not in front of the eye). Where the support is sphere-shaped, its ball (centre
// the box's, radius hi.w) must too: under the orthographic camera its distance from the
// rectangle's rays, under the perspective one the angle between its centre and the cone's
// axis against its angular radius plus the cone's half-angle. True where the support is
// unbounded.
fn support_meets(i: u32, c: vec2<f32>, r: vec2<f32>, cone: vec4<f32>) -> bool {
    let lo = perts[i].lo;
    let hi = perts[i].hi;
    if (lo.w == 0.0) {
        return true;
    }
    let w = f32(params.size.x);
    let h = f32(params.size.y);
    // The rectangle's image-plane coordinates (as make_ray's nx and ny), a pixel wider.
    var mx = 0.0;
    var my = 0.0;
    var e = 0.0;
    if (K_PERSPECTIVE) {
        // A ray's points in f32 lie within e of the ray of its f32 direction, which is within
        // 1e-6 radians of the pixel centre's.
        let big = max(max(abs(params.eye.x), abs(params.eye.y)), abs(params.eye.z));
        let far = max(max(max(abs(lo.x), abs(lo.y)), max(abs(lo.z), abs(hi.x))),
                      max(abs(hi.y), abs(hi.z)));
        e = 4.0e-6 * (2.0 * big + far + 1.0);
        mx = 1.0e-6 * (1.0 + params.fwd.w) / params.fwd.w;
        my = 1.0e-6 * (1.0 + params.right.w) / params.right.w;
    }
    let nx0 = -1.0 + 2.0 * (c.x - 0.5) / w - mx;
    let nx1 = -1.0 + 2.0 * (c.y + 1.5) / w + mx;
    let ny0 = 1.0 - 2.0 * (r.y + 1.5) / h - my;
    let ny1 = 1.0 - 2.0 * (r.x - 0.5) / h + my;
    let blo = lo.xyz - vec3<f32>(e);
    let bhi = hi.xyz + vec3<f32>(e);
    var bx = vec2<f32>(blo.x / params.up.w, bhi.x / params.up.w);
    var by = vec2<f32>(blo.y, bhi.y);
    if (K_PERSPECTIVE) {
        bx = vec2<f32>(3.0e38, -3.0e38);
        by = bx;
        for (var k = 0u; k < 8u; k += 1u) {
            let x = vec3<f32>(select(blo.x, bhi.x, (k & 1u) != 0u),
                              select(blo.y, bhi.y, (k & 2u) != 0u),
                              select(blo.z, bhi.z, (k & 4u) != 0u));
            let p = x - params.eye.xyz;
            let zf = dot(p, params.fwd.xyz);
            if (!(zf > 0.0)) {
                return true;
            }
            let u = dot(p, params.right.xyz) / (zf * params.fwd.w);
            let v = dot(p, params.up.xyz) / (zf * params.right.w);
            bx = vec2<f32>(min(bx.x, u), max(bx.y, u));
            by = vec2<f32>(min(by.x, v), max(by.y, v));
        }
    }
    if (!(bx.x <= nx1 && bx.y >= nx0 && by.x <= ny1 && by.y >= ny0)) {
        return false;
    }
    if (hi.w == 0.0) {
        return true;
    }
    let m = 0.5 * (lo.xyz + hi.xyz);
    let rad = hi.w + e;
    if (K_PERSPECTIVE) {
        let v = m - params.eye.xyz;
        let dist = length(v);
        if (!(dist > rad)) {
            return true;
        }
        let a = atan2(length(cross(v, cone.xyz)), dot(v, cone.xyz));
        return a <= asin(rad / dist) + cone.w + 1.0e-5;
    }
    // The rectangle's rays' x and y (as make_ray's origins).
    let dx = max(max(params.up.w * nx0 - m.x, m.x - params.up.w * nx1), 0.0);
    let dy = max(max(ny0 - m.y, m.y - ny1), 0.0);
    return dx * dx + dy * dy <= rad * rad;
}

var<workgroup> wg_reached: array<atomic<u32>, 2>;
var<workgroup> wg_sub_cells: atomic<u32>;

// The cull pass: one workgroup per coarse tile of COARSE_X x COARSE_Y pixels. Its cell is the
// bounding box of the clipped segments of all its pixels' rays (the same rays, built by the
// same code, as the pixel pass's tiles inside it), widened twice as much as a tile's; every
// perturbation whose Q can be positive over it (q_box, as the pixel pass's tile cull) goes
// to the tile's list, in no particular order. A tile with more than the capacity records the
// true count, and the pixel pass then scans every perturbation (exact, slower). Each
// invocation builds the rays of one 8x8 tile; where the frame splits its tiles (K_SPLIT), it
// then tests them against the list: the tile is reached when some listed perturbation's Q
// can be positive over the tile's cell (as the pixel pass's tile cull) and its support box
// can meet the tile's rays (support_meets); where the list overflowed, every perturbation
// that passes the coarse tile's cull is a candidate, so the same tiles are reached. The mask
// of reached tiles goes to the header.
@compute @workgroup_size(WG_SIZE, 1, 1)
fn cull(@builtin(workgroup_id) wid: vec3<u32>,
        @builtin(local_invocation_index) lid: u32) {
    reset_box(lid);
    if (lid < 2u) {
        atomicStore(&wg_reached[lid], 0u);
    }
    if (lid == 0u) {
        atomicStore(&wg_sub_cells, 0u);
    }
    workgroupBarrier();

    // This invocation's 8x8 tile (row-major in the coarse tile) and its cell's bounds as
    // order-preserving bits (as grow_box; all ones / zero: no live ray).
    let tx = wid.x * COARSE_X + (lid % (COARSE_X / WG_X)) * WG_X;
    let ty = wid.y * COARSE_Y + (lid / (COARSE_X / WG_X)) * WG_Y;
    var tlo = vec3<u32>(0xffffffffu);
    var thi = vec3<u32>(0u);
    for (var k = 0u; k < WG_X * WG_Y; k += 1u) {
        let col = tx + k % WG_X;
        let row = ty + k / WG_X;
        if (col < params.size.x && row < params.size.y) {
            let ray = make_ray(col, row);
            if (ray.tmin <= ray.tmax) {
                let a = ray.o + ray.tmin * ray.d;
                let b = ray.o + ray.tmax * ray.d;
                let lo = min(a, b);
                let hi = max(a, b);
                for (var j = 0u; j < 3u; j += 1u) {
                    tlo[j] = min(tlo[j], order_bits(lo[j]));
                    thi[j] = max(thi[j], order_bits(hi[j]));
                }
            }
        }
    }
    let tile_live = tlo.x != 0xffffffffu;
    if (tile_live) {
        for (var j = 0u; j < 3u; j += 1u) {
            atomicMin(&wg_box[j], tlo[j]);
            atomicMax(&wg_box[j + 3u], thi[j]);
        }
    }
    workgroupBarrier();

    let any_live = atomicLoad(&wg_box[0]) != 0xffffffffu;
    let cap = params.coarse.z;
    let base = (wid.y * params.coarse.x + wid.x) * params.coarse.w;
    var tested = 0u;
    // The coarse tile's cell.
    let bmin = box_lo();
    let bmax = box_hi();
    let c = 0.5 * (bmin + bmax);
    let h = 0.5 * (bmax - bmin) + vec3<f32>(2.0e-6) + 2.0e-6 * max(abs(bmin), abs(bmax));
    let n_perts = params.counts.y;
    if (any_live) {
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
    }
    // (The list's entries, written above by every invocation, are read below.)
    storageBarrier();

    let count = atomicLoad(&wg_count);
    if (K_SPLIT && tile_live && count > 0u) {
        // The tile's cell as the pixel pass's tile cull has it.
        let tmin = vec3<f32>(unorder_bits(tlo.x), unorder_bits(tlo.y), unorder_bits(tlo.z));
        let tmax = vec3<f32>(unorder_bits(thi.x), unorder_bits(thi.y), unorder_bits(thi.z));
        let tc = 0.5 * (tmin + tmax);
        let th = 0.5 * (tmax - tmin) + vec3<f32>(1.0e-6) + 1.0e-6 * max(abs(tmin), abs(tmax));
        let cols = vec2<f32>(f32(tx), f32(tx + WG_X - 1u));
        let rows = vec2<f32>(f32(ty), f32(ty + WG_Y - 1u));
        var cone = vec4<f32>(0.0);
        if (K_PERSPECTIVE) {
            cone = tile_cone(cols, rows);
        }
        var reached = false;
        var sub = 0u;
        if (count <= cap) {
            // Every entry (the list's order varies, so no early exit: the counters do not).
            for (var s = 0u; s < count; s += 1u) {
                sub += 1u;
                let i = tiles[base + COARSE_HEADER + s];
                if (q_box(pert_quad(i), tc, th).y > 0.0 && support_meets(i, cols, rows, cone)) {
                    reached = true;
                }
            }
        } else {
            // The list overflowed: every perturbation that passes the coarse tile's cull (the
            // same tiles are reached as with the list).
            for (var i = 0u; i < n_perts; i += 1u) {
                sub += 1u;
                let q = pert_quad(i);
                if (q_box(q, c, h).y > 0.0 && q_box(q, tc, th).y > 0.0
                    && support_meets(i, cols, rows, cone)) {
                    reached = true;
                }
            }
        }
        tested += sub;
        atomicAdd(&wg_terms, sub);
        atomicAdd(&wg_sub_cells, 1u);
        if (reached) {
            atomicOr(&wg_reached[lid / 32u], 1u << (lid % 32u));
        }
    }
    if (tested + WG_X * WG_Y > LOOP_BUDGET) {
        atomicOr(&wg_flags, FLAG_LOOP_BUDGET);
    }
    // After the last loop that could need many iterations: a driver's loop cap would have
    // cut the tests short (the frame is then refused).
    if (loop_cap_hit()) {
        atomicOr(&wg_flags, FLAG_LOOP_CAP);
    }
    workgroupBarrier();
    if (lid == 0u) {
        tiles[base + TILE_COUNT] = atomicLoad(&wg_count);
        tiles[base + TILE_TERMS] = atomicLoad(&wg_terms);
        tiles[base + TILE_FLAGS] = atomicLoad(&wg_flags);
        tiles[base + TILE_CELLS] = select(0u, 1u, any_live) + atomicLoad(&wg_sub_cells);
        tiles[base + TILE_REACHED] = atomicLoad(&wg_reached[0]);
        tiles[base + TILE_REACHED + 1u] = atomicLoad(&wg_reached[1]);
    }
}

var<workgroup> wg_closed: atomic<u32>;
var<workgroup> wg_general: atomic<u32>;

// The split of a frame's 8x8 tiles (K_SPLIT), after the cull pass: one workgroup, an
// invocation a coarse tile at a time. A tile of the image that its coarse tile's cull found
// no perturbation to reach (its bit of the header's mask is clear: every perturbation's Q is
// zero on its rays' segments, so F is the objects' base quadrics there) goes to the
// closed-form pass's list, every other one to the general pass's; then both passes' indirect
// dispatch arguments and the lists' lengths.
@compute @workgroup_size(WG_SIZE, 1, 1)
fn compact(@builtin(local_invocation_index) lid: u32) {
    if (lid == 0u) {
        atomicStore(&wg_closed, 0u);
        atomicStore(&wg_general, 0u);
    }
    workgroupBarrier();
    let n = params.coarse.x * params.coarse.y;
    let per_x = COARSE_X / WG_X;
    let per_y = COARSE_Y / WG_Y;
    let tiles_x = (params.size.x + WG_X - 1u) / WG_X;
    let tiles_y = (params.size.y + WG_Y - 1u) / WG_Y;
    let n_tiles = tiles_x * tiles_y;
    for (var c = lid; c < n; c += WG_SIZE) {
        let rec = c * params.coarse.w;
        let cx = (c % params.coarse.x) * per_x;
        let cy = (c / params.coarse.x) * per_y;
        // The coarse tile's tiles inside the image: a row's bits, then the rows'.
        let nx = min(per_x, tiles_x - cx);
        let ny = min(per_y, tiles_y - cy);
        let row = (1u << nx) - 1u;
        var m = vec2<u32>(0u);
        for (var y = 0u; y < 4u; y += 1u) {
            m.x |= select(0u, row << (8u * y), y < ny);
            m.y |= select(0u, row << (8u * y), y + 4u < ny);
        }
        let r = vec2<u32>(tiles[rec + TILE_REACHED], tiles[rec + TILE_REACHED + 1u]) & m;
        let k = m & ~r;
        var g_at = atomicAdd(&wg_general, countOneBits(r.x) + countOneBits(r.y));
        var k_at = atomicAdd(&wg_closed, countOneBits(k.x) + countOneBits(k.y));
        // One iteration a tile inside the image.
        while (m.x != 0u || m.y != 0u) {
            let second = m.x == 0u;
            let word = select(m.x, m.y, second);
            let b = firstTrailingBit(word) + select(0u, 32u, second);
            if (second) {
                m.y &= m.y - 1u;
            } else {
                m.x &= m.x - 1u;
            }
            let t = (cy + b / per_x) * tiles_x + cx + b % per_x;
            let hit = (select(r.x, r.y, second) >> (b % 32u)) & 1u;
            if (hit != 0u) {
                tile_queue[QUEUE_HEADER + g_at] = t;
                g_at += 1u;
            } else {
                tile_queue[QUEUE_HEADER + n_tiles - 1u - k_at] = t;
                k_at += 1u;
            }
        }
    }
    workgroupBarrier();
    if (lid == 0u) {
        let g = atomicLoad(&wg_general);
        let k = atomicLoad(&wg_closed);
        tile_queue[QUEUE_GENERAL] = QUEUE_ROW;
        tile_queue[QUEUE_GENERAL + 1u] = (g + QUEUE_ROW - 1u) / QUEUE_ROW;
        tile_queue[QUEUE_GENERAL + 2u] = 1u;
        tile_queue[QUEUE_GENERAL + QUEUE_LEN] = g;
        tile_queue[QUEUE_CLOSED] = QUEUE_ROW;
        tile_queue[QUEUE_CLOSED + 1u] = (k + QUEUE_ROW - 1u) / QUEUE_ROW;
        tile_queue[QUEUE_CLOSED + 2u] = 1u;
        tile_queue[QUEUE_CLOSED + QUEUE_LEN] = k;
    }
}

var<workgroup> wg_tile: vec3<u32>;
// The closed-form pass's test of its tile (closed_tile_test), made by invocation 0.
var<workgroup> wg_closed_test: u32;

// The 8x8 tile (across, down) of a pixel-pass workgroup and whether it has one (z: 1 or 0,
// the same for the whole workgroup): where the frame splits its tiles (K_SPLIT), entry
// QUEUE_ROW wid.y + wid.x of the general (closed: false) or the closed-form list (closed:
// true) names it, and a workgroup past its list's end has none; else the workgroup's own.
// Invocation 0 also makes the closed-form pass's test of a listed tile (wg_closed_test).
// Called by every invocation of the workgroup (it has a barrier). (one: the program's object
// where K_SINGLE, for the test.)
fn pixel_tile(wid: vec3<u32>, lid: u32, closed: bool, one: Single) -> vec3<u32> {
    if (!K_SPLIT) {
        return vec3<u32>(wid.xy, 1u);
    }
    if (lid == 0u) {
        let tiles_x = (params.size.x + WG_X - 1u) / WG_X;
        let n_tiles = tiles_x * ((params.size.y + WG_Y - 1u) / WG_Y);
        let i = wid.y * QUEUE_ROW + wid.x;
        let len = tile_queue[select(QUEUE_GENERAL, QUEUE_CLOSED, closed) + QUEUE_LEN];
        var t = vec3<u32>(0u);
        if (i < len) {
            let e = tile_queue[select(QUEUE_HEADER + i, QUEUE_HEADER + n_tiles - 1u - i, closed)];
            t = vec3<u32>(e % tiles_x, e / tiles_x, 1u);
            if (closed) {
                wg_closed_test = closed_tile_test(t.xy, one);
            }
        }
        wg_tile = t;
    }
    return workgroupUniformLoad(&wg_tile);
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

// The first root of F on [ta, tb], given F < 0 on [tmin, ta] (everything before was
// rejected or passed over); -1 if none. The segment holding it is found first and refined
// after the walk's loop, not inside it. The segments are the binary subdivision of [ta, tb]
// (segment j of level k), walked depth first and front to back without a stack: after a
// segment that is not split comes its right sibling, or that of its nearest ancestor that is
// a left child. Each segment is enclosed term by term (scene_seg) and rejected when its value
// enclosure excludes zero or F is provably decreasing on it (F(t0) <= 0); where F is provably
// increasing it holds at most one root, refined if F(t1) >= 0; otherwise it is split, down to
// the view's epsilon (or SEGMENT_DEPTH levels), where a sign change is refined and anything
// else (a graze thinner than epsilon) is passed over. Objects of one sign over the first
// segment, [ta, tb], are constants after it (ray_obj_fixed).
fn search(ray: Ray, ta: f32, tb: f32) -> f32 {
    var k = 0u;
    var j = 0u;
    var t_hit = -1.0;
    // The segment [b0, b1] holding the root, F(b1) = f1 >= 0, once found.
    var found = false;
    var b0 = 0.0;
    var b1 = 0.0;
    var f1 = 0.0;
    var more = true;
    let span = tb - ta;
    let leaf = max(params.bmin.w, 4.0e-7 * max(1.0, abs(ray.tmax)));
    // The first segment (the whole range) records the objects of one sign over it.
    g_ray_pass = 1u;
    while (more && t_hit < 0.0 && !found) {
        g_iters += 1u;
        // Both ends from (j, k) alone, so that neighbours share their ends exactly.
        let n = f32(1u << k);
        let t0 = ta + span * (f32(j) / n);
        var t1 = tb;
        if (j + 1u < (1u << k)) {
            t1 = ta + span * (f32(j + 1u) / n);
        }
        let w = 0.5 * (t1 - t0);
        let tc = t0 + w;
        let e = scene_seg(ray.o + tc * ray.d, ray.d, w);
        g_ray_pass = 2u;
        let full = k >= SEGMENT_DEPTH;
        var split = false;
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
            let v1 = value_at(ray, t1);
            if (v1 >= 0.0) {
                found = true;
                b0 = t0;
                b1 = t1;
                f1 = v1;
            }
        } else {
            split = true;
        }
        if (split) {
            k += 1u;
            j = j << 1u;
        } else {
            let up = min(countTrailingZeros(j + 1u), k);
            j = (j + 1u) >> up;
            k -= up;
            more = k > 0u;
        }
    }
    if (found) {
        let f0 = value_at(ray, b0);
        if (f0 >= 0.0) {
            t_hit = b0;
        } else {
            t_hit = refine(ray, b0, b1, f0, f1);
        }
    }
    return t_hit;
}

// The first hit along the ray within [ta, tb] (F < 0 proven on [tmin, ta] when ta > tmin):
// the cut face where the search starts at tmin, then the search. One exit, no early returns
// (drivers that lower returns to loops then count the whole trace as one loop nest).
fn trace(ray: Ray, ta: f32, tb: f32) -> Hit {
    var hit = Hit(-1.0, 0u, false);
    var t_from = ta;
    var go = true;
    if (ta <= ray.tmin) {
        t_from = ray.tmin;
        let s0 = scene_point(ray.o + ray.tmin * ray.d);
        if (s0.value >= 0.0) {
            hit = Hit(ray.tmin, s0.id, true);
            go = false;
        }
    }
    if (go) {
        let t_hit = search(ray, t_from, tb);
        g_ray_pass = 0u;
        if (t_hit >= 0.0) {
            hit = Hit(t_hit, scene_point(ray.o + t_hit * ray.d).id, false);
        }
    }
    return hit;
}

// The closed form (K_CLOSED: no perturbation, at most CLOSED_OBJECTS objects). F's operands
// are the objects' quadrics, so F's sign changes only at their roots along the ray and is
// constant between two consecutive ones: the hit is the first root after which F is >= 0,
// the crossing the general search converges to.
const NO_ROOT: f32 = 3.0e38;

// The roots of object o's quadric along the ray as ray parameters, sorted (NO_ROOT where
// there are fewer than two): the quadratic in s = t - tc about X(tc), solved with the pair
// h / a, c / h that has no cancellation.
fn object_roots(o: u32, ray: Ray, tc: f32) -> vec2<f32> {
    return quad_roots(object_quad(o), ray, tc);
}

// object_roots of the quadric q.
fn quad_roots(q: Quad, ray: Ray, tc: f32) -> vec2<f32> {
    let y = ray.o + tc * ray.d - q.p;
    let a = q_dad(q, ray.d);
    let b = dot(q_grad(q, y), ray.d);
    let c = q_eval(q, y);
    var r = vec2<f32>(NO_ROOT);
    if (a == 0.0) {
        if (b != 0.0) {
            r.x = tc - c / b;
        }
    } else {
        let disc = b * b - 4.0 * a * c;
        if (disc >= 0.0) {
            let h = -0.5 * (b + select(-1.0, 1.0, b >= 0.0) * sqrt(disc));
            var s0 = 0.0;
            var s1 = 0.0;
            if (h != 0.0) {
                s0 = h / a;
                s1 = c / h;
            }
            r = vec2<f32>(tc + min(s0, s1), tc + max(s0, s1));
        }
    }
    return r;
}

// The first root after t of any object of the program (NO_ROOT: none).
fn next_root(ray: Ray, tc: f32, t: f32) -> f32 {
    var best = NO_ROOT;
    let n = select(params.counts.z, 1u, K_SINGLE);
    for (var i = 0u; i < n; i += 1u) {
        let op = program[i];
        if ((op & 3u) == OP_PUSH) {
            let r = object_roots(op >> 2u, ray, tc);
            if (r.x > t) {
                best = min(best, r.x);
            } else if (r.y > t) {
                best = min(best, r.y);
            }
        }
    }
    return best;
}

// F at x from the objects' base quadrics alone, and its active operand (scene_point of a
// scene without perturbations).
fn base_point(x: vec3<f32>) -> Sample {
    let n = select(params.counts.z, 1u, K_SINGLE);
    var sp = 0u;
    for (var i = 0u; i < n; i += 1u) {
        let op = program[i];
        let code = select(op & 3u, OP_PUSH, K_SINGLE);
        if (code == OP_PUSH) {
            let o = op >> 2u;
            let b = object_quad(o);
            val_stack[sp] = q_eval(b, x - b.p);
            id_stack[sp] = o;
            sp += 1u;
        } else {
            sp = combine_top(code, sp);
        }
    }
    return Sample(val_stack[0], id_stack[0]);
}

// The object of a one-object program (K_SINGLE) as the closed-form pass reads it once, at
// the start of its entry point: a driver that runs invocations as SIMD lanes reads a buffer
// one lane and one word at a time inside any branch, so the pass's branches take it from
// here (unused, and so not read, in a kernel without K_SINGLE).
struct Single {
    o: u32,
    q: Quad,
    albedo: vec3<f32>,
}

fn single_object() -> Single {
    let o = program[0] >> 2u;
    return Single(o, object_quad(o), object_albedo(o));
}

// The first hit on the ray's clipped segment in closed form: the cut face where F >= 0 at
// tmin, else the first root r with F >= 0 between r and the next root (or tmax). Counts one
// cell and one term an object (counted by closed_record). (one: the program's object where
// K_SINGLE.)
fn closed_trace(ray: Ray, one: Single) -> Hit {
    var hit = Hit(-1.0, 0u, false);
    let x0 = ray.o + ray.tmin * ray.d;
    var s0 = Sample(q_eval(one.q, x0 - one.q.p), one.o);
    if (!K_SINGLE) {
        s0 = base_point(x0);
    }
    if (s0.value >= 0.0) {
        hit = Hit(ray.tmin, s0.id, true);
    } else if (K_SINGLE) {
        // One quadric: its roots after tmin, in order, each the hit where the quadric is
        // >= 0 after it.
        let o = one.o;
        let q = one.q;
        let rr = quad_roots(q, ray, 0.5 * (ray.tmin + ray.tmax));
        var c0 = rr.x;
        var c1 = rr.y;
        if (!(c0 > ray.tmin)) {
            c0 = rr.y;
            c1 = NO_ROOT;
        }
        if (c0 <= ray.tmax) {
            let m0 = 0.5 * (c0 + min(c1, ray.tmax));
            if (q_eval(q, ray.o + m0 * ray.d - q.p) >= 0.0) {
                hit = Hit(c0, o, false);
            } else if (c1 <= ray.tmax) {
                let m1 = 0.5 * (c1 + ray.tmax);
                if (q_eval(q, ray.o + m1 * ray.d - q.p) >= 0.0) {
                    hit = Hit(c1, o, false);
                }
            }
        }
    } else {
        let tc = 0.5 * (ray.tmin + ray.tmax);
        var r = next_root(ray, tc, ray.tmin);
        for (var k = 0u; k <= 2u * CLOSED_OBJECTS && r <= ray.tmax; k += 1u) {
            let r2 = next_root(ray, tc, r);
            let m = 0.5 * (r + min(r2, ray.tmax));
            if (base_point(ray.o + m * ray.d).value >= 0.0) {
                hit = Hit(r, base_point(ray.o + r * ray.d).id, false);
                r = NO_ROOT;
            } else {
                r = r2;
            }
        }
    }
    return hit;
}

// Object o's base quadric enclosed over the box (centre c, half-widths h), widened by a
// thousandth of its magnitude against rounding (at either end: a difference's subtrahend
// enters negated).
fn base_box(o: u32, c: vec3<f32>, h: vec3<f32>) -> vec2<f32> {
    return quad_box(object_quad(o), c, h);
}

// base_box of the quadric q.
fn quad_box(q: Quad, c: vec3<f32>, h: vec3<f32>) -> vec2<f32> {
    let e = q_box(q, c, h);
    let m = 1.0e-3 * (abs(e.x) + abs(e.y));
    return vec2<f32>(e.x - m, e.y + m);
}

// The objects' program enclosed over the box lo to hi (from each base quadric's q_box),
// widened against the rounding of the points in it (one: the program's object where
// K_SINGLE).
fn program_box(lo: vec3<f32>, hi: vec3<f32>, one: Single) -> vec2<f32> {
    let c = 0.5 * (lo + hi);
    let hw = 0.5 * (hi - lo) + vec3<f32>(1.0e-6) + 1.0e-6 * max(abs(lo), abs(hi));
    if (K_SINGLE) {
        return quad_box(one.q, c, hw);
    }
    var sp = 0u;
    for (var i = 0u; i < params.counts.z; i += 1u) {
        let op = program[i];
        let code = op & 3u;
        if (code == OP_PUSH) {
            box_stack[sp] = base_box(op >> 2u, c, hw);
            sp += 1u;
        } else {
            sp = box_combine_top(code, sp);
        }
    }
    return box_stack[0];
}

// The span along the perspective camera's fwd of the box lo to hi (linear: its corners'),
// widened by e and by 1e-5 of itself, from the eye on.
fn fwd_span(lo: vec3<f32>, hi: vec3<f32>, e: f32) -> vec2<f32> {
    var s0 = 3.0e38;
    var s1 = -3.0e38;
    for (var k = 0u; k < 8u; k += 1u) {
        let x = vec3<f32>(select(lo.x, hi.x, (k & 1u) != 0u), select(lo.y, hi.y, (k & 2u) != 0u),
                          select(lo.z, hi.z, (k & 4u) != 0u));
        let s = dot(x - params.eye.xyz, params.fwd.xyz);
        s0 = min(s0, s);
        s1 = max(s1, s);
    }
    return vec2<f32>(max(0.0, s0 - 1.0e-5 * abs(s0) - e), s1 + 1.0e-5 * abs(s1) + e);
}

// The box of the frustum slice between distances s.x and s.y along fwd of the perspective
// camera's rays through the image-plane rectangle n (nx from n.x to n.y, ny from n.z to
// n.w), widened by e: its 8 corners' box (the slice is convex: the image of a box under
// (s, s nx, s ny) -> eye + s fwd + s nx right' + s ny up').
fn frustum_box(s: vec2<f32>, n: vec4<f32>, e: f32) -> array<vec3<f32>, 2> {
    var lo = vec3<f32>(3.0e38);
    var hi = vec3<f32>(-3.0e38);
    for (var k = 0u; k < 8u; k += 1u) {
        let nx = select(n.x, n.y, (k & 1u) != 0u);
        let ny = select(n.z, n.w, (k & 2u) != 0u);
        let d = select(s.x, s.y, (k & 4u) != 0u);
        let p = params.eye.xyz + d * (params.fwd.xyz + (nx * params.fwd.w) * params.right.xyz
                                      + (ny * params.right.w) * params.up.xyz);
        lo = min(lo, p);
        hi = max(hi, p);
    }
    return array<vec3<f32>, 2>(lo - vec3<f32>(e), hi + vec3<f32>(e));
}

// What the closed-form pass can know of the 8x8 tile `tile` before tracing (bits 0-1): 0,
// no live ray (the box of their clipped segments is empty); 1, no ray hits (the objects'
// program, enclosed over that box, is negative there); 2, some ray may hit. Bits 2 on: the
// boxes enclosed. Every point closed_trace evaluates lies in the boxes. Under the
// orthographic camera one box: the tile's pixel centres, as make_ray places them, within the
// bounds across, times the bounds' depth span. Under the perspective one: a ray's points are
// eye + s (fwd + nx right' + ny up') (make_ray's direction before its normalisation, s the
// distance along fwd), so the tile's rays' points at s0 to s1 lie in the frustum slice
// between its corner pixel centres' rays (frustum_box). The bounds' span along fwd is cut
// into TILE_SLABS slices; each slice's box, within the bounds, is refined once from its own
// span along fwd; the tile misses where every non-empty slice's enclosure is negative (the
// slices are enclosed in order up to the first that is not). Both cameras' boxes are widened
// against the rounding of the rays' directions and points.
const TILE_SLABS: u32 = 4u;

fn closed_tile_test(tile: vec2<u32>, one: Single) -> u32 {
    let w = f32(params.size.x);
    let h = f32(params.size.y);
    let c0 = tile.x * WG_X;
    let c1 = min(c0 + WG_X - 1u, params.size.x - 1u);
    let r0 = tile.y * WG_Y;
    let r1 = min(r0 + WG_Y - 1u, params.size.y - 1u);
    // (One exit: no early returns.)
    var test = 0u;
    var boxes = 0u;
    if (K_PERSPECTIVE) {
        // The rectangle's image-plane coordinates (as make_ray's nx and ny), widened by the
        // rounding of the directions (as support_meets); a ray's points in f32 lie within e
        // of its exact ones.
        let mx = 1.0e-6 * (1.0 + params.fwd.w) / params.fwd.w;
        let my = 1.0e-6 * (1.0 + params.right.w) / params.right.w;
        let n = vec4<f32>(-1.0 + 2.0 * (f32(c0) + 0.5) / w - mx,
                          -1.0 + 2.0 * (f32(c1) + 0.5) / w + mx,
                          1.0 - 2.0 * (f32(r1) + 0.5) / h - my,
                          1.0 - 2.0 * (f32(r0) + 0.5) / h + my);
        let eye = params.eye.xyz;
        let big = max(max(abs(eye.x), abs(eye.y)), abs(eye.z));
        let blo = params.bmin.xyz;
        let bhi = params.bmax.xyz;
        let far = max(max(max(abs(blo.x), abs(blo.y)), max(abs(blo.z), abs(bhi.x))),
                      max(abs(bhi.y), abs(bhi.z)));
        let e = 4.0e-6 * (2.0 * big + far + 1.0);
        let glo = blo - vec3<f32>(e);
        let ghi = bhi + vec3<f32>(e);
        // The tile's span along fwd: the bounds', then that of its slice's box.
        var span = fwd_span(glo, ghi, e);
        if (span.x <= span.y) {
            let f = frustum_box(span, n, e);
            let lo = max(glo, f[0]);
            let hi = min(ghi, f[1]);
            if (all(lo <= hi)) {
                let s = fwd_span(lo, hi, e);
                span = vec2<f32>(max(span.x, s.x), min(span.y, s.y));
            } else {
                span = vec2<f32>(1.0, 0.0);
            }
        }
        if (span.x <= span.y) {
            let step = (span.y - span.x) / f32(TILE_SLABS);
            for (var j = 0u; j < TILE_SLABS; j += 1u) {
                // Adjacent slices share their end exactly (the same expression).
                let a = select(span.x + step * f32(j), span.x, j == 0u);
                let b = select(span.x + step * f32(j + 1u), span.y, j + 1u == TILE_SLABS);
                let f = frustum_box(vec2<f32>(a, b), n, e);
                var lo = max(glo, f[0]);
                var hi = min(ghi, f[1]);
                if (all(lo <= hi)) {
                    let s = fwd_span(lo, hi, e);
                    let r = vec2<f32>(max(a, s.x), min(b, s.y));
                    if (r.x <= r.y) {
                        let g = frustum_box(r, n, e);
                        lo = max(lo, g[0]);
                        hi = min(hi, g[1]);
                    }
                }
                if (all(lo <= hi)) {
                    boxes += 1u;
                    let v = program_box(lo, hi, one);
                    test = max(test, select(2u, 1u, v.y < 0.0));
                    if (test == 2u) {
                        break;
                    }
                }
            }
        }
    } else {
        let xa = params.up.w * (-1.0 + 2.0 * (f32(c0) + 0.5) / w);
        let xb = params.up.w * (-1.0 + 2.0 * (f32(c1) + 0.5) / w);
        let ya = 1.0 - 2.0 * (f32(r0) + 0.5) / h;
        let yb = 1.0 - 2.0 * (f32(r1) + 0.5) / h;
        // The depth slab as clip() finds it for the direction (0, 0, -1) from z = 1.
        let tmin = max(0.0, (params.bmax.z - 1.0) * -1.0);
        let tmax = min(3.0e38, (params.bmin.z - 1.0) * -1.0);
        let lo = vec3<f32>(max(min(xa, xb), params.bmin.x), max(min(ya, yb), params.bmin.y),
                           1.0 + tmax * -1.0);
        let hi = vec3<f32>(min(max(xa, xb), params.bmax.x), min(max(ya, yb), params.bmax.y),
                           1.0 + tmin * -1.0);
        if (lo.x <= hi.x && lo.y <= hi.y && tmin <= tmax) {
            boxes = 1u;
            let v = program_box(lo, hi, one);
            test = select(2u, 1u, v.y < 0.0);
        }
    }
    return test | (boxes << 2u);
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

// The pixel pass's breadth-first subdivision of its tile (see fbs_core::gpu). Sub-tiles of
// level L (0: the tile, 1: 4 x 4 pixels, 2: 2 x 2 pixels) are numbered level by level
// (BF_SUBTILES in all; sub_index); each has the ranges of its live rays (wg_geo, BF_GEO
// vectors a sub-tile: origin min and min tmin, origin max and max tmax, direction min and
// max tmin, direction max; NaN where no ray of it is live) and a depth bound (wg_bound: the
// end of its nearest slab proven inside that every ray of it enters before, as
// order-preserving bits; all ones: none). The cells of level L are its sub-tiles times
// BF_SLABS << L depth slabs of the tile's depth range; the queue (wg_q, four cells a vector,
// level L from bf_queue_at(L)) holds a level's cells as slab | sub-tile << 8; before the
// levels, it holds the rays (two vectors an invocation) from which wg_geo is made. The
// finest sub-tiles' surviving slabs are bit masks, BF_MASK_WORDS words each: ambiguous
// (wg_fine from 0), inside (from FINE_INSIDE). Workgroup memory is kept to few elements and
// vectors: a device without zero-initialised workgroup memory zeroes each element.
var<workgroup> wg_geo: array<vec4<f32>, BF_SUBTILES * BF_GEO>;
var<workgroup> wg_bound: array<atomic<u32>, BF_SUBTILES>;
// Per sub-tile: the entries of its ray list (level 0: unused), and its traced rays' depth
// ranges (min start, max end, as order-preserving bits; none: min all ones).
var<workgroup> wg_ray_n: array<atomic<u32>, BF_SUBTILES>;
var<workgroup> wg_trange: array<atomic<u32>, 2u * BF_SUBTILES>;
var<workgroup> wg_q: array<vec4<u32>, BF_QUEUE / 4u>;
var<workgroup> wg_qn: array<atomic<u32>, BF_LEVELS>;
var<workgroup> wg_fine: array<atomic<u32>, 2u * BF_SUBTILES_FINE * BF_MASK_WORDS>;
var<workgroup> wg_m: u32;

const CELL_EMPTY: u32 = 0u;
const CELL_AMBIGUOUS: u32 = 1u;
const CELL_INSIDE: u32 = 2u;
const FINE_INSIDE: u32 = BF_SUBTILES_FINE * BF_MASK_WORDS;

// The tile's depth range (the level-0 sub-tile's min tmin and max tmax), read once.
var<private> bf_t0: f32;
var<private> bf_t1: f32;

// Sub-tile (sx, sy) of level L, numbered level by level.
fn sub_index(l: u32, sx: u32, sy: u32) -> u32 {
    return ((1u << (2u * l)) - 1u) / 3u + sy * (1u << l) + sx;
}

// Where level L's cells start in wg_q (in cells, a multiple of 8), and how many it holds.
fn bf_queue_at(l: u32) -> u32 {
    return select(0u, BF_SLABS, l >= 1u) + select(0u, BF_QUEUE1, l >= 2u);
}

fn bf_queue_cap(l: u32) -> u32 {
    return select(select(BF_QUEUE2, BF_QUEUE1, l == 1u), BF_SLABS, l == 0u);
}

fn bf_cell(q: u32) -> u32 {
    return wg_q[q >> 2u][q & 3u];
}

// Start of slab k of n (a power of two times BF_SLABS) of the tile's depth range; the same
// value at every level for the same depth (k / n is exact), the range's end for k = n.
fn slab_t(k: u32, n: u32) -> f32 {
    var t = bf_t1;
    if (k < n) {
        t = bf_t0 + (bf_t1 - bf_t0) * (f32(k) / f32(n));
    }
    return t;
}

fn bf_reset(lid: u32) {
    for (var k = lid; k < BF_SUBTILES; k += WG_SIZE) {
        atomicStore(&wg_bound[k], 0xffffffffu);
        atomicStore(&wg_ray_n[k], 0u);
        atomicStore(&wg_trange[2u * k], 0xffffffffu);
        atomicStore(&wg_trange[2u * k + 1u], 0u);
    }
    for (var k = lid; k < (BF_SUBTILES - BF_SUBTILES_FINE) * BF_PARTS * SUB_LIST_WORDS;
         k += WG_SIZE) {
        atomicStore(&cell_lists[k], 0u);
    }
    for (var k = lid; k < (BF_SUBTILES - BF_SUBTILES_FINE) * BF_PARTS * OBJ_WORDS; k += WG_SIZE) {
        atomicStore(&cell_objs[k], 0u);
    }
    for (var k = lid; k < 2u * BF_SUBTILES_FINE * BF_MASK_WORDS; k += WG_SIZE) {
        atomicStore(&wg_fine[k], 0u);
    }
    if (lid < BF_LEVELS) {
        atomicStore(&wg_qn[lid], 0u);
    }
}

// Invocation lid < BF_SUBTILES: sub-tile lid's ranges, from the rays of its pixels (in wg_q,
// a dead ray with tmin > tmax).
fn geo_combine(lid: u32) {
    var l = 2u;
    if (lid == 0u) {
        l = 0u;
    } else if (lid < 5u) {
        l = 1u;
    }
    let s = lid - sub_index(l, 0u, 0u);
    let side = WG_X >> l;
    let x0 = (s % (1u << l)) * side;
    let y0 = (s >> l) * side;
    var lo = vec4<f32>(3.0e38);
    var hi = vec4<f32>(-3.0e38);
    var dlo = vec3<f32>(3.0e38);
    var dhi = vec3<f32>(-3.0e38);
    var tminmax = -3.0e38;
    var live = false;
    for (var p = 0u; p < side * side; p += 1u) {
        let i = (y0 + p / side) * WG_X + x0 + p % side;
        let a = bitcast<vec4<f32>>(wg_q[2u * i]);       // origin, tmin
        let b = bitcast<vec4<f32>>(wg_q[2u * i + 1u]);  // direction, tmax
        if (a.w <= b.w) {
            live = true;
            lo = min(lo, a);
            hi = max(hi, vec4<f32>(a.xyz, b.w));
            dlo = min(dlo, b.xyz);
            dhi = max(dhi, b.xyz);
            tminmax = max(tminmax, a.w);
        }
    }
    let nan = bitcast<f32>(0x7fc00000u);
    let g = lid * BF_GEO;
    if (live) {
        wg_geo[g] = lo;
        wg_geo[g + 1u] = hi;
        wg_geo[g + 2u] = vec4<f32>(dlo, tminmax);
        wg_geo[g + 3u] = vec4<f32>(dhi, 0.0);
    } else {
        wg_geo[g] = vec4<f32>(nan);
        wg_geo[g + 1u] = vec4<f32>(nan);
        wg_geo[g + 2u] = vec4<f32>(nan);
        wg_geo[g + 3u] = vec4<f32>(nan);
    }
}

// Mark the finest sub-tiles' slabs under cell (level l, sub-tile s, slab k) in the mask at
// word offset at (0: ambiguous, FINE_INSIDE: inside).
fn mark_fine(l: u32, s: u32, k: u32, at: u32) {
    let m = 1u << (BF_LEVELS - 1u - l);
    let sx = s % (1u << l);
    let sy = s >> l;
    let k0 = k * m;
    let bits = ((1u << m) - 1u) << (k0 & 31u);
    let word = k0 >> 5u;
    let across = 1u << (BF_LEVELS - 1u);
    for (var c = 0u; c < m * m; c += 1u) {
        let f = (sy * m + c / m) * across + sx * m + c % m;
        atomicOr(&wg_fine[at + f * BF_MASK_WORDS + word], bits);
    }
}

// The box holding the points o + t d of sub-tile g's live rays with t in [ta, tb] (within
// the rays' own segments), as centre and half-widths, widened by a little more than the
// rounding of the points evaluated later. The box of a depth range inside another is inside
// the other's (the same monotone operations on narrower ranges).
struct Box {
    c: vec3<f32>,
    h: vec3<f32>,
}

fn geo_box(g: u32, ta: f32, tb: f32) -> Box {
    let olo = wg_geo[g * BF_GEO];
    let ohi = wg_geo[g * BF_GEO + 1u];
    let dmin = wg_geo[g * BF_GEO + 2u].xyz;
    let dmax = wg_geo[g * BF_GEO + 3u].xyz;
    let u0 = max(ta, olo.w);
    let u1 = min(tb, ohi.w);
    let p0 = min(u0 * dmin, u0 * dmax);
    let p1 = min(u1 * dmin, u1 * dmax);
    let q0 = max(u0 * dmin, u0 * dmax);
    let q1 = max(u1 * dmin, u1 * dmax);
    let lo = olo.xyz + min(p0, p1);
    let hi = ohi.xyz + max(q0, q1);
    return Box(0.5 * (lo + hi),
               0.5 * (hi - lo) + vec3<f32>(1.0e-6) + 1.0e-6 * max(abs(lo), abs(hi)));
}

// Whether a cell of level l, sub-tile (sx, sy), starting at depth bits ta, lies behind a
// depth bound of its sub-tile or of one above it.
fn bf_behind(l: u32, sx: u32, sy: u32, ta: u32) -> bool {
    var behind = false;
    for (var u = 0u; u <= l; u += 1u) {
        let g = sub_index(u, sx >> (l - u), sy >> (l - u));
        behind = behind || ta > atomicLoad(&wg_bound[g]);
    }
    return behind;
}

// The part of the tile's depth range (0 to BF_PARTS - 1) holding slab k of level l.
fn bf_part(l: u32, k: u32) -> u32 {
    return k / ((BF_SLABS / BF_PARTS) << l);
}

// The class of cell q of level l (one cell test where any of its sub-tile's rays reach its
// slab): empty, inside (recording the sub-tile's depth bound) or ambiguous. Its enclosure
// takes the terms of its part's box list at level 0, of its parent sub-tile's cell list of
// its part below (and the objects' fixed signs there); above the finest level, an ambiguous
// cell not behind a depth bound (as far as they are known yet) adds the terms that reach it
// and its objects' signs to its sub-tile's cell list of its part.
fn bf_classify(l: u32, q: u32) -> u32 {
    let e = bf_cell(bf_queue_at(l) + q);
    let k = e & 0xffu;
    let s = (e >> 8u) & 0xffu;
    let sx = s % (1u << l);
    let sy = s >> l;
    let g = sub_index(l, sx, sy);
    let n = BF_SLABS << l;
    let ta = slab_t(k, n);
    let tb = slab_t(k + 1u, n);
    var cls = CELL_EMPTY;
    let tlo = wg_geo[g * BF_GEO].w;
    let thi = wg_geo[g * BF_GEO + 1u].w;
    // (No live ray: the ranges are NaN, and every comparison is false.)
    if (tlo <= thi && ta <= thi && tb >= tlo) {
        let b = geo_box(g, ta, tb);
        let part = bf_part(l, k);
        var lst = BOX_LIST + part;
        if (l > 0u) {
            lst = sub_index(l - 1u, sx >> 1u, sy >> 1u) * BF_PARTS + part;
        }
        g_collect = l + 1u < BF_LEVELS && g_sub;
        let r = scene_box(b.c, b.h, lst);
        if (r.y < 0.0) {
            cls = CELL_EMPTY;
        } else if (r.x > 0.0) {
            cls = CELL_INSIDE;
            if (tb >= wg_geo[g * BF_GEO + 2u].w) {
                atomicMin(&wg_bound[g], order_bits(tb));
            }
        } else {
            cls = CELL_AMBIGUOUS;
        }
        if (g_collect) {
            let keep = cls == CELL_AMBIGUOUS && !bf_behind(l, sx, sy, order_bits(ta));
            let at = (g * BF_PARTS + part) * SUB_LIST_WORDS;
            let nw = (g_len + 31u) >> 5u;
            for (var w = 0u; w < nw; w += 1u) {
                if (keep && cell_bits[w] != 0u) {
                    atomicOr(&cell_lists[at + w], cell_bits[w]);
                }
                cell_bits[w] = 0u;
            }
            let ao = (g * BF_PARTS + part) * OBJ_WORDS;
            for (var w = 0u; w < OBJ_WORDS; w += 1u) {
                if (keep && obj_bits[w] != 0u) {
                    atomicOr(&cell_objs[ao + w], obj_bits[w]);
                }
                obj_bits[w] = 0u;
            }
            g_collect = false;
        }
    }
    return cls;
}

// Word w of sub-tile g's ray list (g >= 1).
fn ray_word(g: u32, w: u32) -> u32 {
    let v = (BF_PARTS + g - 1u) * SUB_LIST_WORDS + w;
    return box_lists[v >> 2u][v & 3u];
}

// Box lists, one word of one list a task: l = 0, the level-0 parts' lists (each position of
// the tile list whose perturbation can be positive over the tile's rays' points in the part,
// q_box over geo_box); l = 1 or 2, the ray lists of that level's sub-tiles (each position of
// the parent's ray list, the tile list at level 1, whose perturbation can be positive over
// the box of the sub-tile's traced rays' depth ranges, wg_trange). A list whose box holds no
// ray keeps nothing. Counts the terms tested, and one cell per list with a box and a
// non-empty parent list (on the invocation of its first word). One loop iteration a position
// tested or a task.
fn box_lists_at(lid: u32, l: u32) {
    let nw = (g_len + 31u) >> 5u;
    var ns = BF_PARTS;
    if (l > 0u) {
        ns = 1u << (2u * l);
    }
    let n_tasks = ns * nw;
    var t = lid;
    var bits = 0u;
    var kept = 0u;
    var box = Box(vec3<f32>(0.0), vec3<f32>(0.0));
    var started = false;
    while (t < n_tasks) {
        g_iters += 1u;
        let s = t % ns;
        let w = t / ns;
        // The list: part s, or sub-tile g's ray list.
        var g = 0u;
        var at = s;
        if (l > 0u) {
            g = sub_index(l, s % (1u << l), s >> l);
            at = BF_PARTS + g - 1u;
        }
        if (!started) {
            // The task's parent word and the list's box.
            started = true;
            kept = 0u;
            bits = 0u;
            var ta = 0.0;
            var tb = -1.0;
            if (l == 0u) {
                // (No live ray: NaN, and the comparisons below are false.)
                let tlo = wg_geo[BF_GEO].w;
                let thi = wg_geo[BF_GEO + 1u].w;
                let u0 = slab_t(s * (BF_SLABS / BF_PARTS), BF_SLABS);
                let u1 = slab_t((s + 1u) * (BF_SLABS / BF_PARTS), BF_SLABS);
                if (u0 <= thi && u1 >= tlo) {
                    ta = u0;
                    tb = u1;
                }
            } else {
                let a = atomicLoad(&wg_trange[2u * g]);
                let b = atomicLoad(&wg_trange[2u * g + 1u]);
                if (a <= b) {
                    ta = unorder_bits(a);
                    tb = unorder_bits(b);
                }
            }
            if (ta <= tb) {
                var parent_n = g_len;
                if (l < 2u) {
                    bits = select(0xffffffffu, (1u << (g_len - 32u * w)) - 1u,
                                  g_len - 32u * w < 32u);
                } else {
                    let p = sub_index(1u, (s % 4u) >> 1u, s >> 3u);
                    bits = ray_word(p, w);
                    parent_n = atomicLoad(&wg_ray_n[p]);
                }
                box = geo_box(g, ta, tb);
                if (w == 0u && parent_n > 0u) {
                    g_cells += 1u;
                }
            }
        }
        if (bits != 0u) {
            let b = firstTrailingBit(bits);
            bits &= bits - 1u;
            g_terms += 1u;
            if (q_box(pert_quad(tile_list[w * 32u + b]), box.c, box.h).y > 0.0) {
                kept |= 1u << b;
            }
        } else {
            let v = at * SUB_LIST_WORDS + w;
            box_lists[v >> 2u][v & 3u] = kept;
            if (kept != 0u && l > 0u) {
                atomicAdd(&wg_ray_n[g], countOneBits(kept));
            }
            t += WG_SIZE;
            started = false;
        }
    }
}

// After a level's classification (cls, of cell q): an inside cell marks its finest slabs
// inside; an ambiguous cell not behind a depth bound of its sub-tile or of one above it goes
// to the next level as its 2 x 2 sub-tiles times 2 depth halves, or, at the finest level or
// when the next level's queue is full, marks its finest slabs ambiguous.
fn bf_split(l: u32, q: u32, cls: u32) {
    let e = bf_cell(bf_queue_at(l) + q);
    let k = e & 0xffu;
    let s = (e >> 8u) & 0xffu;
    let sx = s % (1u << l);
    let sy = s >> l;
    if (cls == CELL_INSIDE) {
        mark_fine(l, s, k, FINE_INSIDE);
    } else if (cls == CELL_AMBIGUOUS) {
        if (!bf_behind(l, sx, sy, order_bits(slab_t(k, BF_SLABS << l)))) {
            var queued = false;
            if (l + 1u < BF_LEVELS) {
                let slot = atomicAdd(&wg_qn[l + 1u], 8u);
                if (slot + 8u <= bf_queue_cap(l + 1u)) {
                    // Children c = 0..7: x half c & 1, y half (c >> 1) & 1, depth half c >> 2.
                    let side = 2u << l;
                    let r0 = (2u * sy) * side + 2u * sx;
                    let r1 = r0 + side;
                    let k0 = 2u * k;
                    let v = (bf_queue_at(l + 1u) + slot) >> 2u;
                    wg_q[v] = vec4<u32>(k0 | (r0 << 8u), k0 | ((r0 + 1u) << 8u), k0 | (r1 << 8u),
                                        k0 | ((r1 + 1u) << 8u));
                    wg_q[v + 1u] = vec4<u32>((k0 + 1u) | (r0 << 8u), (k0 + 1u) | ((r0 + 1u) << 8u),
                                             (k0 + 1u) | (r1 << 8u), (k0 + 1u) | ((r1 + 1u) << 8u));
                    queued = true;
                }
            }
            if (!queued) {
                mark_fine(l, s, k, 0u);
            }
        }
    }
}

// The ray cull's step: the next position of word `word`'s bits, if any, as its bit in the
// ray mask where its perturbation can be positive on the ray's segment.
fn ray_take(bits: ptr<function, u32>, word: u32, xc: vec3<f32>, d: vec3<f32>, w: f32) -> u32 {
    var r = 0u;
    if (*bits != 0u) {
        let b = firstTrailingBit(*bits);
        *bits &= *bits - 1u;
        if (reaches_ray(tile_list[word * 32u + b], xc, d, w)) {
            r = 1u << b;
        }
    }
    return r;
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

// The general path of the pixel pass (steps 1 to 8 of fbs_core::gpu): the tile's cull, the
// breadth-first cells, this ray's depth range and its cull (the ray mask). Returns the ray's
// depth range (start > end: not traced). Called by every invocation of the workgroup (it has
// barriers).
fn general_range(wid: vec2<u32>, lid: u32, ray: Ray, live: bool) -> vec2<f32> {
    // 1. The tile's cell is the bounding box of its rays' clipped segments, and each
    //    sub-tile holding the pixel has the ranges of its rays.
    let lx = lid % WG_X;
    let ly = lid / WG_X;
    // (The rays wait in the cells' queue, which is free until the levels start.)
    if (live) {
        grow_box(ray);
        wg_q[2u * lid] = bitcast<vec4<u32>>(vec4<f32>(ray.o, ray.tmin));
        wg_q[2u * lid + 1u] = bitcast<vec4<u32>>(vec4<f32>(ray.d, ray.tmax));
    } else {
        wg_q[2u * lid] = bitcast<vec4<u32>>(vec4<f32>(0.0, 0.0, 0.0, 1.0));
        wg_q[2u * lid + 1u] = bitcast<vec4<u32>>(vec4<f32>(0.0, 0.0, 0.0, -1.0));
    }
    workgroupBarrier();
    if (lid < BF_SUBTILES) {
        geo_combine(lid);
    }

    // 2. Cull the coarse tile's list (or, when it overflowed, every perturbation) against
    //    the cell (Taylor bound about its centre).
    let per_x = COARSE_X / WG_X;
    let per_y = COARSE_Y / WG_Y;
    let cbase = ((wid.y / per_y) * params.coarse.x + wid.x / per_x) * params.coarse.w;
    var c_count = 0u;
    if (K_PERTS) {
        c_count = tiles[cbase + TILE_COUNT];
    }
    let c_over = c_count > params.coarse.z;
    let any_live = atomicLoad(&wg_box[0]) != 0xffffffffu;
    var cull_iters = 0u;
    if (K_PERTS && any_live) {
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
    if (K_PERTS && !overflow) {
        while (p < n) {
            p = p << 1u;
        }
    }
    if (K_PERTS) {
        for (var i = n + lid; i < p; i += WG_SIZE) {
            tile_list[i] = 0xffffffffu;
        }
    }
    workgroupBarrier();
    for (var k = 2u; K_PERTS && k <= p; k = k << 1u) {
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
    if (K_PERTS && !overflow) {
        for (var o = lid; o < n_obj; o += WG_SIZE) {
            let fc = object_perts(o);
            tile_ranges[o] = vec2<u32>(lower_bound(fc.x), lower_bound(fc.x + fc.y));
        }
    }
    workgroupBarrier();

    if (lid == 0u && any_live) {
        g_cells += 1u;
        g_terms += atomicLoad(&wg_terms);
    }
    coarse_counts(wid, lid);
    if (overflow) {
        g_flags |= FLAG_TILE_OVERFLOW;
    }
    if (c_over) {
        g_flags |= FLAG_COARSE_OVERFLOW;
    }
    if (cull_iters > LOOP_BUDGET) {
        g_flags |= FLAG_LOOP_BUDGET;
    }

    // 5. Breadth first over the tile's cells, one level at a time, every invocation taking
    //    one cell a round: level 0 is the tile times BF_SLABS depth slabs of its rays' depth
    //    range; each cell is enclosed over the box of its sub-tile's rays in its slab
    //    (scene_box, the terms of its sub-tile's list) and dropped when empty, marked inside (a depth
    //    bound for its sub-tile: cells behind it are dropped) or, when ambiguous, split into
    //    its 2 x 2 sub-tiles times 2 depth halves for the next level; the finest level's
    //    surviving slabs are the rays' masks.
    if (lid == 0u) {
        wg_m = select(0u, BF_SLABS, any_live);
    }
    if (lid < BF_SLABS / 4u) {
        wg_q[lid] = vec4<u32>(4u * lid) + vec4<u32>(0u, 1u, 2u, 3u);
    }
    bf_t0 = wg_geo[0].w;
    bf_t1 = wg_geo[1].w;
    // The level-0 cells' lists, one per part of the depth range (where the tile list is short
    // enough for sub-lists).
    let sub = K_PERTS && !overflow && g_len <= SUB_LIST_MAX;
    g_sub = sub;
    g_iters = 0u;
    // (The level loop's first workgroupUniformLoad is the barrier after them.)
    if (sub) {
        box_lists_at(lid, 0u);
    }
    if (g_iters > LOOP_BUDGET) {
        g_flags |= FLAG_LOOP_BUDGET;
    }
    g_iters = 0u;
    for (var l = 0u; l < BF_LEVELS; l += 1u) {
        let n_cells = workgroupUniformLoad(&wg_m);
        // The classes of this invocation's cells, two bits a round (at most 8 rounds).
        var classes = 0u;
        var round = 0u;
        for (var base = 0u; base < n_cells; base += WG_SIZE) {
            g_iters += 1u;
            if (base + lid < n_cells) {
                classes |= bf_classify(l, base + lid) << (2u * round);
            }
            round += 1u;
        }
        workgroupBarrier();
        round = 0u;
        for (var base = 0u; base < n_cells; base += WG_SIZE) {
            if (base + lid < n_cells) {
                bf_split(l, base + lid, (classes >> (2u * round)) & 3u);
            }
            round += 1u;
        }
        workgroupBarrier();
        if (lid == 0u && l + 1u < BF_LEVELS) {
            wg_m = min(atomicLoad(&wg_qn[l + 1u]), bf_queue_cap(l + 1u));
        }
    }
    if (g_iters > LOOP_BUDGET) {
        g_flags |= FLAG_LOOP_BUDGET;
    }

    // 6. This ray's depth range: from the first surviving slab of its finest sub-tile that
    //    its segment can reach to the first inside one that it enters (the crossing is there
    //    at the latest), else to the last surviving one. Everything before it is proven
    //    outside.
    var ta = 0.0;
    var tb = -1.0;
    if (live) {
        let nf = BF_SLABS << (BF_LEVELS - 1u);
        let fs = (ly >> 1u) * (1u << (BF_LEVELS - 1u)) + (lx >> 1u);
        let span = bf_t1 - bf_t0;
        var kmin = 0u;
        var kin = 0u;
        var kmax = nf - 1u;
        if (span > 0.0) {
            // One slab of margin either side against rounding; an inside slab must hold tmin
            // or lie behind it (checked below).
            let a = floor((ray.tmin - bf_t0) / span * f32(nf));
            let b = floor((ray.tmax - bf_t0) / span * f32(nf)) + 1.0;
            kmin = u32(clamp(a - 1.0, 0.0, f32(nf - 1u)));
            kin = u32(clamp(a, 0.0, f32(nf - 1u)));
            kmax = u32(clamp(b, 0.0, f32(nf - 1u)));
        }
        var first = NONE;
        var last = NONE;
        var first_in = NONE;
        for (var w = 0u; w < BF_MASK_WORDS; w += 1u) {
            let lo = w * 32u;
            var m = 0xffffffffu;
            if (kmin > lo) {
                m &= select(0u, 0xffffffffu << (kmin - lo), kmin - lo < 32u);
            }
            if (kmax < lo + 31u) {
                m &= select(0u, 0xffffffffu >> (lo + 31u - kmax), kmax >= lo);
            }
            let amb = atomicLoad(&wg_fine[fs * BF_MASK_WORDS + w]) & m;
            let ins = atomicLoad(&wg_fine[FINE_INSIDE + fs * BF_MASK_WORDS + w]) & m;
            let any = amb | ins;
            var m_in = m;
            if (kin > lo) {
                m_in &= select(0u, 0xffffffffu << (kin - lo), kin - lo < 32u);
            }
            if (first == NONE && any != 0u) {
                first = lo + firstTrailingBit(any);
            }
            if (any != 0u) {
                last = lo + firstLeadingBit(any);
            }
            if (first_in == NONE && (ins & m_in) != 0u) {
                first_in = lo + firstTrailingBit(ins & m_in);
            }
        }
        if (first_in != NONE && slab_t(first_in + 1u, nf) < ray.tmin) {
            first_in = NONE;     // rounding put it before the ray's entry
        }
        if (first != NONE) {
            let end = select(last, first_in, first_in != NONE);
            ta = max(ray.tmin, slab_t(first, nf));
            tb = min(ray.tmax, slab_t(end + 1u, nf));
        }
    }
    let traced = live && ta <= tb;

    // 7. The ray lists (where the tile list is short enough for sub-lists): each sub-tile of
    //    levels 1 and 2 culls its parent's list (level 1: the tile list) against the box of
    //    its traced rays' depth ranges.
    g_iters = 0u;
    if (sub && g_len > 0u) {
        if (traced) {
            for (var u = 1u; u < BF_LEVELS; u += 1u) {
                let g = sub_index(u, lx >> (BF_LEVELS - u), ly >> (BF_LEVELS - u));
                atomicMin(&wg_trange[2u * g], order_bits(ta));
                atomicMax(&wg_trange[2u * g + 1u], order_bits(tb));
            }
        }
        workgroupBarrier();
        box_lists_at(lid, 1u);
        workgroupBarrier();
        box_lists_at(lid, 2u);
        workgroupBarrier();
    }
    if (g_iters > LOOP_BUDGET) {
        g_flags |= FLAG_LOOP_BUDGET;
    }

    // 8. This ray's own cull: which perturbations of its finest sub-tile's ray list (or of
    //    the tile list, where it is too long for sub-lists) can be positive on its depth
    //    range (one loop iteration a listed term or a word).
    // (ray_mask starts zeroed, as every private variable does.)
    if (K_PERTS && traced && !overflow && g_len > 0u) {
        let g = sub_index(BF_LEVELS - 1u, lx >> 1u, ly >> 1u);
        let w = 0.5 * (tb - ta);
        let xc = ray.o + (ta + w) * ray.d;
        let nw = (g_len + 31u) >> 5u;
        var word = 0u;
        var bits = select(0xffffffffu, (1u << g_len) - 1u, g_len < 32u);
        if (sub) {
            bits = ray_word(g, 0u);
        }
        while (bits != 0u || word + 1u < nw) {
            if (bits != 0u) {
                // Four positions an iteration (see pert_take).
                var kept = ray_take(&bits, word, xc, ray.d, w);
                kept |= ray_take(&bits, word, xc, ray.d, w);
                kept |= ray_take(&bits, word, xc, ray.d, w);
                kept |= ray_take(&bits, word, xc, ray.d, w);
                ray_mask[word] |= kept;
            } else {
                word += 1u;
                let left = g_len - 32u * word;
                bits = select(0xffffffffu, (1u << left) - 1u, left < 32u);
                if (sub) {
                    bits = ray_word(g, word);
                }
            }
        }
        var listed = g_len;
        if (sub) {
            listed = atomicLoad(&wg_ray_n[g]);
        }
        if (listed > 0u) {
            g_cells += 1u;
            g_terms += listed;
        }
    }
    return vec2<f32>(ta, tb);
}

// The coarse tile's cull is counted once, on the first pixel of its first tile (tile: the
// workgroup's 8x8 tile).
fn coarse_counts(tile: vec2<u32>, lid: u32) {
    let per_x = COARSE_X / WG_X;
    let per_y = COARSE_Y / WG_Y;
    if (K_PERTS && lid == 0u && tile.x % per_x == 0u && tile.y % per_y == 0u) {
        let cbase = ((tile.y / per_y) * params.coarse.x + tile.x / per_x) * params.coarse.w;
        g_cells += tiles[cbase + TILE_CELLS];
        g_terms += tiles[cbase + TILE_TERMS];
        g_flags |= tiles[cbase + TILE_FLAGS];
        // The true count of the coarse tile's list (beyond the capacity where it overflowed),
        // for the host to size the lists of the next frame.
        atomicMax(&wg_sum[GROUP_COARSE], tiles[cbase + TILE_COUNT]);
    }
}

@compute @workgroup_size(WG_X, WG_Y, 1)
fn raycast(@builtin(workgroup_id) wid: vec3<u32>,
           @builtin(local_invocation_index) lid: u32) {
    reset_box(lid);
    bf_reset(lid);
    workgroupBarrier();
    // (No closed-form test here: the object is not read.)
    let at = pixel_tile(wid, lid, false, Single());
    if (at.z != 0u) {
        raycast_tile(at.xy, lid);
    }
}

// An invocation's pixel of the 8x8 tile `tile` (across, down), whether it lies inside the
// image, and its ray; the invocation's counters and flags start from zero.
struct TileRay {
    px: vec2<u32>,
    inside: bool,
    ray: Ray,
}

fn tile_ray(tile: vec2<u32>, lid: u32) -> TileRay {
    let px = tile * vec2<u32>(WG_X, WG_Y) + vec2<u32>(lid % WG_X, lid / WG_X);
    g_cells = 0u;
    g_terms = 0u;
    g_flags = 0u;
    return TileRay(px, px.x < params.size.x && px.y < params.size.y, make_ray(px.x, px.y));
}

// The general pixel pass over the 8x8 tile `tile` (across, down). Called by every invocation
// of the workgroup (it has barriers).
fn raycast_tile(tile: vec2<u32>, lid: u32) {
    let tr = tile_ray(tile, lid);
    let px = tr.px;
    let inside = tr.inside;
    let ray = tr.ray;
    let live = inside && ray.tmin <= ray.tmax;
    let r = general_range(tile, lid, ray, live);
    var hit = Hit(-1.0, 0u, false);
    var g = vec3<f32>(0.0);
    var albedo = vec3<f32>(0.0);
    if (live && r.x <= r.y) {
        g_iters = 0u;
        hit = trace(ray, r.x, r.y);
        if (g_iters > TRACE_BUDGET) {
            g_flags |= FLAG_LOOP_BUDGET;
        }
        if (hit.t >= 0.0) {
            let x = ray.o + hit.t * ray.d;
            if (!hit.cut) {
                g = object_grad(hit.id & ~NEGATED, x);
            }
            albedo = paint_albedo(hit.id, x);
        }
    }
    general_record(tile, lid, inside, pixel_out(px, ray, inside, hit, g, albedo));
}

// The pixel pass in closed form: each ray's whole clipped segment solved from its quadrics'
// roots (closed_trace); no tile, cells or lists, so none of their workgroup memory. A frame
// without perturbations runs it on every tile; one that splits its tiles (K_SPLIT), on the
// 8x8 tiles that the cull pass found no perturbation to reach.
@compute @workgroup_size(WG_X, WG_Y, 1)
fn raycast_closed(@builtin(workgroup_id) wid: vec3<u32>,
                  @builtin(local_invocation_index) lid: u32) {
    let one = single_object();
    if (lid == 0u) {
        atomicStore(&wg_closed_sum, 0u);
        if (!K_SPLIT) {
            wg_closed_test = closed_tile_test(wid.xy, one);
        }
    }
    workgroupBarrier();
    let at = pixel_tile(wid, lid, true, one);
    if (at.z != 0u) {
        closed_tile(at.xy, lid, one);
    }
}

// The closed-form pixel pass over the 8x8 tile `tile` (across, down). Called by every
// invocation of the workgroup (it has a barrier). (one: the program's object where K_SINGLE.)
fn closed_tile(tile: vec2<u32>, lid: u32, one: Single) {
    let tr = tile_ray(tile, lid);
    let px = tr.px;
    let inside = tr.inside;
    let ray = tr.ray;
    let live = inside && ray.tmin <= ray.tmax;
    // The tile's test (closed_tile_test, by invocation 0 before the pass's barrier).
    let misses = (wg_closed_test & 3u) < 2u;
    var hit = Hit(-1.0, 0u, false);
    var g = vec3<f32>(0.0);
    var albedo = vec3<f32>(0.0);
    let traced = live && !misses;
    if (traced) {
        hit = closed_trace(ray, one);
        if (hit.t >= 0.0) {
            // (Under K_SINGLE the hit's operand is the program's object.)
            let o = hit.id & ~NEGATED;
            var b = one.q;
            albedo = one.albedo;
            if (!K_SINGLE) {
                b = object_quad(o);
                albedo = object_albedo(o);
            }
            g = q_grad(b, ray.o + hit.t * ray.d - b.p);
            if (K_PAINTED) {
                // paint_albedo's blend where no term reaches the ray (on a tile that splits
                // off, none does): the base quadric's own colour alone, rounded as there.
                var acc = vec4<f32>(0.0);
                paint_add(&acc, q_eval(b, ray.o + hit.t * ray.d - b.p), albedo);
                if (acc.w > 0.0 && acc.w <= 3.40282347e38) {
                    albedo = acc.xyz * (1.0 / acc.w);
                }
            }
        }
    }
    closed_record(tile, lid, inside, traced, pixel_out(px, ray, inside, hit, g, albedo));
}

// The closed-form pass's per-pixel counts, summed in one word (closed_record).
var<workgroup> wg_closed_sum: atomic<u32>;

// The 64-bit counter v (low, high) plus a.
fn add64(v: vec2<u32>, a: u32) -> vec2<u32> {
    let lo = v.x + a;
    return vec2<u32>(lo, v.y + select(0u, 1u, lo < a));
}

// Step 10 of the closed-form pixel pass: the workgroup's record. Each pixel inside the image
// adds one word: bit 0 whether it traced its ray, bit 10 whether it hit, bit 20 whether a
// loop cap cut its loops (up to 64 pixels: ten bits a count). The rest of the record is
// known to every invocation: a traced ray is one cell and one term an object, as the CPU
// backend counts a ray it solves in closed form; the tile's test, one cell and one term an
// object for each box it enclosed (none where the tile has no live ray); the coarse tile's
// cull, on the coarse tile's first tile (as coarse_counts). So invocation k writes word k,
// with no workgroup sums of 64-bit counters. Called by every invocation of the workgroup
// (it has a barrier).
fn closed_record(tile: vec2<u32>, lid: u32, inside: bool, traced: bool, hit_px: bool) {
    if (inside) {
        let capped = (g_flags & FLAG_LOOP_CAP) != 0u;
        atomicAdd(&wg_closed_sum, select(0u, 1u, traced) | select(0u, 1u << 10u, hit_px)
                                  | select(0u, 1u << 20u, capped));
    }
    // (No loop: the record must be written whole even where a loop cap has cut loops short.)
    workgroupBarrier();
    let tiles_x = (params.size.x + WG_X - 1u) / WG_X;
    let tiles_y = (params.size.y + WG_Y - 1u) / WG_Y;
    if (lid < GROUP_WORDS && tile.x < tiles_x && tile.y < tiles_y) {
        let sum = atomicLoad(&wg_closed_sum);
        // (At most WG_SIZE + TILE_SLABS cells of at most CLOSED_OBJECTS terms: no overflow.)
        let n = (sum & 1023u) + (wg_closed_test >> 2u);
        var cells = vec2<u32>(n, 0u);
        var terms = vec2<u32>(n * params.counts.x, 0u);
        var flags = select(0u, FLAG_LOOP_CAP, (sum >> 20u) != 0u);
        var coarse = 0u;
        let per_x = COARSE_X / WG_X;
        let per_y = COARSE_Y / WG_Y;
        if (K_PERTS && tile.x % per_x == 0u && tile.y % per_y == 0u) {
            let cbase = ((tile.y / per_y) * params.coarse.x + tile.x / per_x) * params.coarse.w;
            cells = add64(cells, tiles[cbase + TILE_CELLS]);
            terms = add64(terms, tiles[cbase + TILE_TERMS]);
            flags |= tiles[cbase + TILE_FLAGS];
            coarse = tiles[cbase + TILE_COUNT];
        }
        var word = 0u;
        word = select(word, cells.x, lid == GROUP_CELLS);
        word = select(word, cells.y, lid == GROUP_CELLS + 1u);
        word = select(word, terms.x, lid == GROUP_TERMS);
        word = select(word, terms.y, lid == GROUP_TERMS + 1u);
        word = select(word, (sum >> 10u) & 1023u, lid == GROUP_HITS);
        word = select(word, flags, lid == GROUP_FLAGS);
        word = select(word, coarse, lid == GROUP_COARSE);
        groups[(tile.y * tiles_x + tile.x) * GROUP_WORDS + lid] = word;
    }
}

// Step 9 of either pixel pass, after the trace: shade the hit (the gradient g of its
// operand, unless on the cut face, and its albedo) and write the pixel. Returns whether the
// pixel is a hit.
fn pixel_out(px: vec2<u32>, ray: Ray, inside: bool, hit: Hit, g: vec3<f32>,
             albedo: vec3<f32>) -> bool {
    let width = params.size.x;
    var hit_px = false;
    if (inside) {
        var nan_bits = 0x7fc00000u;
        let nan = bitcast<f32>(nan_bits);
        var depth = nan;
        var normal = vec3<f32>(nan);
        var rgba = params.counts.w;
        if (hit.t >= 0.0) {
            var nrm = ray.en;
            var shading_n = ray.en;
            if (!hit.cut) {
                let gl = length(g);
                if (gl > 0.0) {
                    nrm = select(-g, g, (hit.id & NEGATED) != 0u) / gl;
                    shading_n = nrm;
                } else {
                    nrm = vec3<f32>(nan);
                    shading_n = vec3<f32>(0.0);
                }
            }
            let c = shade(albedo, shading_n, -ray.d);
            depth = hit.t;
            hit_px = true;
            normal = nrm;
            rgba = srgb8(c.x) | (srgb8(c.y) << 8u) | (srgb8(c.z) << 16u) | (255u << 24u);
        }
        // After the last loop of the pass that could need many iterations.
        if (loop_cap_hit()) {
            g_flags |= FLAG_LOOP_CAP;
        }
        let idx = px.y * width + px.x;
        image[idx] = rgba;
        if (K_GEOMETRY) {
            pixels[idx].depth = depth;
            pixels[idx].normal[0] = normal.x;
            pixels[idx].normal[1] = normal.y;
            pixels[idx].normal[2] = normal.z;
        }
    }
    return hit_px;
}

// Step 10 of the general pixel pass: the workgroup's record, its pixels' counters summed.
// Called by every invocation of the workgroup (it has a barrier).
fn general_record(tile: vec2<u32>, lid: u32, inside: bool, hit_px: bool) {
    if (inside) {
        wg_add64(GROUP_CELLS, g_cells);
        wg_add64(GROUP_TERMS, g_terms);
        if (hit_px) {
            atomicAdd(&wg_sum[GROUP_HITS], 1u);
        }
        atomicOr(&wg_sum[GROUP_FLAGS], g_flags);
    }
    // (No loop: the record must be written whole even where a loop cap has cut loops short.)
    workgroupBarrier();
    // (At the tile's own index, whichever pass and list ran it; a tile of a coarse tile at
    // the image's edge that lies outside the image has none.)
    let tiles_x = (params.size.x + WG_X - 1u) / WG_X;
    let tiles_y = (params.size.y + WG_Y - 1u) / WG_Y;
    // (A word an invocation, as reset_sum.)
    if (lid < GROUP_WORDS && tile.x < tiles_x && tile.y < tiles_y) {
        groups[(tile.y * tiles_x + tile.x) * GROUP_WORDS + lid] = atomicLoad(&wg_sum[lid]);
    }
}
