// Evaluation of the scene function: point values, gradients, and the Taylor enclosures of
// fbs_core::bound over box cells and ray segments, in f32.

// A quadric about its pivot p: q(Y) with Y = X - p.
struct Quad {
    sq: vec3<f32>,   // xx, yy, zz
    cr: vec3<f32>,   // xy, xz, yz
    ln: vec3<f32>,   // x, y, z
    c: f32,
    p: vec3<f32>,
}

// The perturbations of the current tile (sorted global indices), shared by the workgroup,
// and where each of the first TILE_OBJECTS objects' perturbations lie in it.
var<workgroup> tile_list: array<u32, TILE_LIST_MAX>;
var<workgroup> tile_ranges: array<vec2<u32>, TILE_OBJECTS>;
// Sub-lists of the tile list, one bit a position, SUB_LIST_WORDS words a list; only where
// the tile list did not overflow and holds at most SUB_LIST_MAX entries (g_sub).
// cell_lists: for each part p (BF_PARTS of the tile's depth range) of each sub-tile g of the
// levels above the finest (list g * BF_PARTS + p), the terms that reach any of its ambiguous
// cells there (the union of their boxes): the list of those cells' children. box_lists:
// lists culled against a box (four words a vector): the first BF_PARTS the level-0 cells'
// (each part of the tile's depth range), then for each sub-tile g > 0 (at BF_PARTS + g - 1)
// its ray list, the terms that can be positive over the box of its rays' depth ranges, from
// its parent's ray list; the finest ones are the rays'.
var<workgroup> cell_lists: array<atomic<u32>, (BF_SUBTILES - BF_SUBTILES_FINE) * BF_PARTS * SUB_LIST_WORDS>;
var<workgroup> box_lists: array<vec4<u32>, (BF_PARTS + BF_SUBTILES - 1u) * SUB_LIST_WORDS / 4u>;
// cell_objs: for each cell list, OBJ_WORDS words over the first TILE_OBJECTS objects: which
// of them can be >= 0 (from word 0, bit o) and which can be <= 0 (from word OBJ_NEG) in the
// union's cells. An object that cannot be >= 0 there is negative over every child cell, one
// that cannot be <= 0 positive: the children take that sign without enclosing it (the
// set-operation program's result on the interval ends has the same signs).
const OBJ_NEG: u32 = TILE_OBJECTS / 32u;
const OBJ_WORDS: u32 = 2u * OBJ_NEG;
var<workgroup> cell_objs: array<atomic<u32>, (BF_SUBTILES - BF_SUBTILES_FINE) * BF_PARTS * OBJ_WORDS>;
// Per invocation, while a cell is enclosed: whether its terms' reach is recorded, the
// positions of the terms that reach it, and its objects' signs (as cell_objs).
var<private> g_sub: bool;
var<private> g_collect: bool;
var<private> cell_bits: array<u32, SUB_LIST_WORDS>;
var<private> obj_bits: array<u32, OBJ_WORDS>;
// Per invocation: whether the tile list overflowed, its length, which of its entries can
// reach this ray (one bit per list position), and the work counters. g_iters counts loop
// iterations inside the trace (see LOOP_BUDGET).
var<private> g_overflow: bool;
var<private> g_len: u32;
var<private> ray_mask: array<u32, MASK_WORDS>;
var<private> g_cells: u32;
var<private> g_terms: u32;
var<private> g_flags: u32;
var<private> g_iters: u32;
// Value stacks of the set-operation program (module scope: zeroed once per invocation, not
// at every evaluation).
var<private> seg_stack: array<vec4<f32>, MAX_PROGRAM_STACK>;
var<private> val_stack: array<f32, MAX_PROGRAM_STACK>;
var<private> id_stack: array<u32, MAX_PROGRAM_STACK>;

// Object o's base quadric. In the closed-form kernel (K_CLOSED: no perturbations, at most
// CLOSED_OBJECTS objects) the uniform block's copy (params.objs) is read instead of the
// object buffer: a driver that runs invocations as SIMD lanes reads a storage buffer one lane
// and one word at a time where the index varies or the read sits in a branch, and a uniform
// block with fewer instructions. (Not in the general pass: there the object varies by lane,
// and such a driver reads a uniform block at a varying index more slowly still.)
fn object_quad(o: u32) -> Quad {
    if (K_CLOSED) {
        return quad_of(params.objs[o].qa, params.objs[o].qb, params.objs[o].qc.xy,
                       params.objs[o].pc);
    }
    return quad_of(objects[o].qa, objects[o].qb, objects[o].qc.xy, objects[o].pc);
}

// The Quad of an Object's qa, qb, qc.xy and pc.
fn quad_of(a: vec4<f32>, b: vec4<f32>, cb: vec2<u32>, p: vec4<f32>) -> Quad {
    let c = bitcast<vec2<f32>>(cb);
    return Quad(a.xyz, vec3<f32>(a.w, b.x, b.y), vec3<f32>(b.z, b.w, c.x), c.y, p.xyz);
}

// Object o's perturbations: the first one's index and how many (from params.objs where
// K_CLOSED, as object_quad).
fn object_perts(o: u32) -> vec2<u32> {
    if (K_CLOSED) {
        return params.objs[o].qc.zw;
    }
    return objects[o].qc.zw;
}

// Object o's linear RGB albedo (from params.objs where K_CLOSED, as object_quad).
fn object_albedo(o: u32) -> vec3<f32> {
    if (K_CLOSED) {
        return vec3<f32>(params.objs[o].pc.w, params.objs[o].cp.xy);
    }
    return vec3<f32>(objects[o].pc.w, objects[o].cp.xy);
}

fn pert_quad(i: u32) -> Quad {
    let a = perts[i].qa;
    let b = perts[i].qb;
    let c = perts[i].qc;
    let p = perts[i].pv;
    return Quad(a.xyz, vec3<f32>(a.w, b.x, b.y), vec3<f32>(b.z, b.w, c.x), c.y, p.xyz);
}

// Perturbation i's form factor.
fn pert_f(i: u32) -> f32 {
    return perts[i].qc.z;
}

// Value at Y (relative to the pivot), in the nesting of Quadric::eval.
fn q_eval(q: Quad, y: vec3<f32>) -> f32 {
    return y.x * (q.sq.x * y.x + q.cr.x * y.y + q.cr.y * y.z + q.ln.x)
         + y.y * (q.sq.y * y.y + q.cr.z * y.z + q.ln.y)
         + y.z * (q.sq.z * y.z + q.ln.z)
         + q.c;
}

fn q_grad(q: Quad, y: vec3<f32>) -> vec3<f32> {
    return vec3<f32>(
        2.0 * q.sq.x * y.x + q.cr.x * y.y + q.cr.y * y.z + q.ln.x,
        2.0 * q.sq.y * y.y + q.cr.x * y.x + q.cr.z * y.z + q.ln.y,
        2.0 * q.sq.z * y.z + q.cr.y * y.x + q.cr.z * y.y + q.ln.z);
}

// Second-order coefficient along direction d: d^T A d.
fn q_dad(q: Quad, d: vec3<f32>) -> f32 {
    return dot(q.sq, d * d) + q.cr.x * d.x * d.y + q.cr.y * d.x * d.z + q.cr.z * d.y * d.z;
}

// Enclosure over the box with centre c and half-widths h: the Taylor expansion about the
// centre (bound::quadric_taylor), except that each axis' part g_i u + a_ii u^2 gets its exact
// range over |u| <= h_i (the vertex where it lies inside), so that a tall cell (a tile's
// column) keeps only the perturbations that reach it.
fn axis_range(g: f32, a: f32, h: f32) -> vec2<f32> {
    let e = a * h * h;
    let l = abs(g) * h;
    var r = vec2<f32>(e - l, e + l);
    if (a != 0.0) {
        let u = -g / (2.0 * a);
        if (abs(u) <= h) {
            let v = -g * g / (4.0 * a);
            r = vec2<f32>(min(r.x, v), max(r.y, v));
        }
    }
    return r;
}

fn q_box(q: Quad, c: vec3<f32>, h: vec3<f32>) -> vec2<f32> {
    let y = c - q.p;
    let f0 = q_eval(q, y);
    let g = q_grad(q, y);
    let rx = axis_range(g.x, q.sq.x, h.x);
    let ry = axis_range(g.y, q.sq.y, h.y);
    let rz = axis_range(g.z, q.sq.z, h.z);
    let cross = abs(q.cr.x) * h.x * h.y + abs(q.cr.y) * h.x * h.z + abs(q.cr.z) * h.y * h.z;
    return vec2<f32>(f0 + rx.x + ry.x + rz.x - cross, f0 + rx.y + ry.y + rz.y + cross);
}

// Enclosure over the segment X(tc) + s d, s in [-w, w], expanded about X(tc) = x
// (bound::quadratic_taylor): (value lo, value hi, derivative lo, derivative hi).
fn q_seg(q: Quad, x: vec3<f32>, d: vec3<f32>, w: f32) -> vec4<f32> {
    let y = x - q.p;
    let f0 = q_eval(q, y);
    let f1 = dot(q_grad(q, y), d);
    let a = q_dad(q, d);
    let s = a * w * w;
    let lin = abs(f1) * w;
    let k = abs(2.0 * a * w);
    return vec4<f32>(f0 - lin + min(s, 0.0), f0 + lin + max(s, 0.0), f1 - k, f1 + k);
}

// f max(Q, 0)^3 over a segment, through the monotonicity of s -> max(s, 0)^3; its
// derivative 3 f max(Q, 0)^2 Q' by interval products.
fn pert_seg(i: u32, x: vec3<f32>, d: vec3<f32>, w: f32) -> vec4<f32> {
    let e = q_seg(pert_quad(i), x, d, w);
    if (e.y <= 0.0) {
        return vec4<f32>(0.0);
    }
    let f = pert_f(i);
    let l = max(e.x, 0.0);
    let h = e.y;
    let v = vec2<f32>(l * l * l, h * h * h) * f;
    let l2 = l * l;
    let h2 = h * h;
    let dlo = select(h2 * e.z, l2 * e.z, e.z >= 0.0);
    let dhi = select(l2 * e.w, h2 * e.w, e.w >= 0.0);
    let dv = vec2<f32>(dlo, dhi) * (3.0 * f);
    return vec4<f32>(min(v.x, v.y), max(v.x, v.y), min(dv.x, dv.y), max(dv.x, dv.y));
}

// First position in the sorted tile list holding a value >= key.
fn lower_bound(key: u32) -> u32 {
    var lo = 0u;
    var hi = g_len;
    while (lo < hi) {
        g_iters += 1u;
        let mid = (lo + hi) >> 1u;
        if (tile_list[mid] < key) {
            lo = mid + 1u;
        } else {
            hi = mid;
        }
    }
    return lo;
}

// Where object o's perturbations lie: positions in the tile list, or (when the tile list
// overflowed) global indices.
// (One exit, no early returns, as everywhere in the kernel.)
fn obj_range(o: u32) -> vec2<u32> {
    let fc = object_perts(o);
    let first = fc.x;
    let end = fc.x + fc.y;
    var r = vec2<u32>(first, end);
    if (!g_overflow) {
        if (o < TILE_OBJECTS) {
            r = tile_ranges[o];
        } else {
            r = vec2<u32>(lower_bound(first), lower_bound(end));
        }
    }
    return r;
}

// Word w of the ray mask, restricted to positions [lo, hi) (w within them).
fn masked_word(w: u32, lo: u32, hi: u32) -> u32 {
    var bits = ray_mask[w];
    let base = w * 32u;
    if (lo > base) {
        bits &= 0xffffffffu << (lo - base);
    }
    if (hi < base + 32u) {
        bits &= (1u << (hi - base)) - 1u;
    }
    return bits;
}

// Iteration over the perturbations of one object that can reach this ray.
struct PertIter {
    lo: u32,     // positions [lo, hi) (global indices when the tile list overflowed)
    hi: u32,
    word: u32,   // current mask word, the last one, and its remaining bits
    last: u32,
    bits: u32,
}

const NONE: u32 = 0xffffffffu;

fn pert_iter(o: u32) -> PertIter {
    // (Without perturbations, an empty range: no code of the kernel visits them.)
    var r = vec2<u32>(0u);
    if (K_PERTS) {
        r = obj_range(o);
    }
    if (g_overflow || r.x >= r.y) {
        return PertIter(r.x, r.y, 1u, 0u, 0u);
    }
    let w = r.x >> 5u;
    return PertIter(r.x, r.y, w, (r.y - 1u) >> 5u, masked_word(w, r.x, r.y));
}

// The iteration without a loop of its own, in two steps that a caller's loop repeats: take a
// perturbation (pert_take: the next of the current mask word or, when the tile list
// overflowed, of the index range; NONE when the word is spent), and go on (pert_more: to the
// next word when the current one is spent; false when none is left). A sum takes one or
// several terms an iteration, a trade between two costs on a driver that runs invocations as
// SIMD lanes and caps loop iterations (see fbs_core::gpu::FLAG_LOOP_CAP): the body's code
// runs for every lane whether it has a term or not, and is inlined at every call site of the
// sum, so more terms an iteration cost more code where lists are short; fewer cost more
// iterations where they are long. The point sums (object_point), called at the most sites
// (the trace's start, each refinement step, the hit) and on the shortest lists (one ray's),
// and the box sums (object_box, the cells' enclosures) take one; the segment sums
// (object_seg) four.
fn pert_take(it: ptr<function, PertIter>) -> u32 {
    var r = NONE;
    if (g_overflow) {
        if ((*it).lo < (*it).hi) {
            r = (*it).lo;
            (*it).lo += 1u;
        }
    } else if ((*it).bits != 0u) {
        let b = firstTrailingBit((*it).bits);
        (*it).bits &= (*it).bits - 1u;
        r = tile_list[(*it).word * 32u + b];
    }
    return r;
}

fn pert_more(it: ptr<function, PertIter>) -> bool {
    var more = true;
    if (g_overflow) {
        more = (*it).lo < (*it).hi;
    } else if ((*it).bits == 0u) {
        if ((*it).word < (*it).last) {
            (*it).word += 1u;
            (*it).bits = masked_word((*it).word, (*it).lo, (*it).hi);
        } else {
            more = false;
        }
    }
    return more;
}

// One term of object_seg's sum, if the iteration has one in its current word.
fn seg_term(it: ptr<function, PertIter>, e: ptr<function, vec4<f32>>, x: vec3<f32>,
            d: vec3<f32>, w: f32) {
    let i = pert_take(it);
    if (i != NONE) {
        g_terms += 1u;
        *e += pert_seg(i, x, d, w);
    }
}

fn object_seg(o: u32, x: vec3<f32>, d: vec3<f32>, w: f32) -> vec4<f32> {
    var e = q_seg(object_quad(o), x, d, w);
    g_terms += 1u;
    var it = pert_iter(o);
    var more = K_PERTS;
    while (K_PERTS && more) {
        g_iters += 1u;
        // Four terms an iteration (see pert_take).
        seg_term(&it, &e, x, d, w);
        seg_term(&it, &e, x, d, w);
        seg_term(&it, &e, x, d, w);
        seg_term(&it, &e, x, d, w);
        more = pert_more(&it);
    }
    return e;
}

// Set operations on (value, derivative) enclosures. The value ends are monotone; the
// derivative is the active operand's where the value enclosures separate, else the hull
// (max and min of functions increasing on the segment still increase).
fn seg_max(a: vec4<f32>, b: vec4<f32>) -> vec4<f32> {
    var dv = vec2<f32>(min(a.z, b.z), max(a.w, b.w));
    if (a.x > b.y) {
        dv = a.zw;
    } else if (b.x > a.y) {
        dv = b.zw;
    }
    return vec4<f32>(max(a.x, b.x), max(a.y, b.y), dv);
}

fn seg_min(a: vec4<f32>, b: vec4<f32>) -> vec4<f32> {
    var dv = vec2<f32>(min(a.z, b.z), max(a.w, b.w));
    if (a.y < b.x) {
        dv = a.zw;
    } else if (b.y < a.x) {
        dv = b.zw;
    }
    return vec4<f32>(min(a.x, b.x), min(a.y, b.y), dv);
}

// Enclosure of the scene function and its derivative over a segment (counts one cell).
// During a ray's search (g_ray_pass 2), the objects of the first TILE_OBJECTS that have one
// sign over its whole depth range, recorded from the enclosures of its first segment, the
// whole range (g_ray_pass 1): negative from word 0 of ray_fixed, positive from word OBJ_NEG.
// The search and its refinement take them as the constant -1 or 1 without evaluating them:
// F's sign at every point of the range is a function of its operands' signs (max, min and
// negation), so the roots are the same. Off (0) for the cut face and the hit's operand.
var<private> g_ray_pass: u32;
var<private> ray_fixed: array<u32, OBJ_WORDS>;

// Object o's sign over the ray's range while the search uses it: 0 unknown, 1 negative,
// 2 positive.
fn ray_obj_fixed(o: u32) -> u32 {
    var r = 0u;
    if (g_ray_pass == 2u && o < TILE_OBJECTS) {
        let bit = 1u << (o & 31u);
        if ((ray_fixed[o >> 5u] & bit) != 0u) {
            r = 1u;
        } else if ((ray_fixed[OBJ_NEG + (o >> 5u)] & bit) != 0u) {
            r = 2u;
        }
    }
    return r;
}

fn scene_seg(x: vec3<f32>, d: vec3<f32>, w: f32) -> vec4<f32> {
    g_cells += 1u;
    // (One object, K_SINGLE: one push, and no code for the operations.)
    let n = select(params.counts.z, 1u, K_SINGLE);
    var sp = 0u;
    for (var i = 0u; i < n; i += 1u) {
        g_iters += 1u;
        let op = program[i];
        let code = select(op & 3u, OP_PUSH, K_SINGLE);
        if (code == OP_PUSH) {
            let o = op >> 2u;
            let fixed = ray_obj_fixed(o);
            var e = vec4<f32>(-1.0, -1.0, 0.0, 0.0);
            if (fixed == 0u) {
                e = object_seg(o, x, d, w);
                if (g_ray_pass == 1u && o < TILE_OBJECTS) {
                    let bit = 1u << (o & 31u);
                    if (e.y < 0.0) {
                        ray_fixed[o >> 5u] |= bit;
                    } else if (e.x > 0.0) {
                        ray_fixed[OBJ_NEG + (o >> 5u)] |= bit;
                    }
                }
            } else if (fixed == 2u) {
                e = vec4<f32>(1.0, 1.0, 0.0, 0.0);
            }
            seg_stack[sp] = e;
            sp += 1u;
        } else {
            let b = seg_stack[sp - 1u];
            let a = seg_stack[sp - 2u];
            sp -= 1u;
            if (code == OP_UNION) {
                seg_stack[sp - 1u] = seg_max(a, b);
            } else if (code == OP_INTERSECT) {
                seg_stack[sp - 1u] = seg_min(a, b);
            } else {
                seg_stack[sp - 1u] = seg_min(a, vec4<f32>(-b.y, -b.x, -b.w, -b.z));
            }
        }
    }
    return seg_stack[0];
}

// One term of object_point's sum, if the iteration has one in its current word.
fn point_term(it: ptr<function, PertIter>, v: ptr<function, f32>, x: vec3<f32>) {
    let i = pert_take(it);
    if (i != NONE) {
        let q = pert_quad(i);
        let s = q_eval(q, x - q.p);
        if (s > 0.0) {
            *v += pert_f(i) * s * s * s;
        }
    }
}

fn object_point(o: u32, x: vec3<f32>) -> f32 {
    let b = object_quad(o);
    var v = q_eval(b, x - b.p);
    var it = pert_iter(o);
    var more = K_PERTS;
    while (K_PERTS && more) {
        g_iters += 1u;
        // One term an iteration (see pert_take).
        point_term(&it, &v, x);
        more = pert_more(&it);
    }
    return v;
}

// The scene function at a point and its active operand (FlatScene::sample):
// id = object index, bit 31 set when it enters negated (a difference's subtrahend).
struct Sample {
    value: f32,
    id: u32,
}

const NEGATED: u32 = 0x80000000u;

// The set operation `code` (union, intersection, difference) of the program stack's samples
// `a` (below) and `b` (on top): the operand that wins, `b` negated by a difference.
fn combine_op(code: u32, a: Sample, b: Sample) -> Sample {
    var w = b;
    var take_b = false;
    if (code == OP_UNION) {
        take_b = b.value > a.value;
    } else if (code == OP_INTERSECT) {
        take_b = b.value < a.value;
    } else {
        w = Sample(-b.value, b.id ^ NEGATED);
        take_b = w.value < a.value;
    }
    if (take_b) {
        return w;
    }
    return a;
}

// One set-operation step of a point program on the value and id stacks: the two top entries
// (of `sp`) replaced by combine_op's; returns the new stack height.
fn combine_top(code: u32, sp: u32) -> u32 {
    let top = sp - 1u;
    let s = combine_op(code, Sample(val_stack[top - 1u], id_stack[top - 1u]),
                       Sample(val_stack[top], id_stack[top]));
    val_stack[top - 1u] = s.value;
    id_stack[top - 1u] = s.id;
    return top;
}

fn scene_point(x: vec3<f32>) -> Sample {
    // (One object, K_SINGLE: one push, and no code for the operations.)
    let n = select(params.counts.z, 1u, K_SINGLE);
    var sp = 0u;
    for (var i = 0u; i < n; i += 1u) {
        g_iters += 1u;
        let op = program[i];
        let code = select(op & 3u, OP_PUSH, K_SINGLE);
        if (code == OP_PUSH) {
            let o = op >> 2u;
            let fixed = ray_obj_fixed(o);
            var v = -1.0;
            if (fixed == 0u) {
                v = object_point(o, x);
            } else if (fixed == 2u) {
                v = 1.0;
            }
            val_stack[sp] = v;
            id_stack[sp] = o;
            sp += 1u;
        } else {
            sp = combine_top(code, sp);
        }
    }
    return Sample(val_stack[0], id_stack[0]);
}

// One term of object_grad's sum, if the iteration has one in its current word.
fn grad_term(it: ptr<function, PertIter>, g: ptr<function, vec3<f32>>, x: vec3<f32>) {
    let i = pert_take(it);
    if (i != NONE) {
        let q = pert_quad(i);
        let y = x - q.p;
        let s = q_eval(q, y);
        if (s > 0.0) {
            *g += (3.0 * pert_f(i) * s * s) * q_grad(q, y);
        }
    }
}

// Gradient of object o's free form at x.
fn object_grad(o: u32, x: vec3<f32>) -> vec3<f32> {
    let b = object_quad(o);
    var g = q_grad(b, x - b.p);
    var it = pert_iter(o);
    var more = K_PERTS;
    while (K_PERTS && more) {
        g_iters += 1u;
        grad_term(&it, &g, x);
        more = pert_more(&it);
    }
    return g;
}

// Whether perturbation i can be positive on the ray's segment: the exact maximum of the
// quadratic Q(X(tc) + u d), |u| <= w.
fn reaches_ray(i: u32, x: vec3<f32>, d: vec3<f32>, w: f32) -> bool {
    let q = pert_quad(i);
    let y = x - q.p;
    let r = axis_range(dot(q_grad(q, y), d), q_dad(q, d), w);
    return q_eval(q, y) + r.y > 0.0;
}

// Word w of sub-list g (below BOX_LIST: cell list g; from BOX_LIST: box list g - BOX_LIST),
// or for g = NONE (and without sub-lists) every position, restricted to positions [lo, hi)
// (w within them).
const BOX_LIST: u32 = 0x10000u;

fn list_word(g: u32, w: u32, lo: u32, hi: u32) -> u32 {
    var bits = 0xffffffffu;
    if (g != NONE && g_sub) {
        if (g < BOX_LIST) {
            bits = atomicLoad(&cell_lists[g * SUB_LIST_WORDS + w]);
        } else {
            let v = (g - BOX_LIST) * SUB_LIST_WORDS + w;
            bits = box_lists[v >> 2u][v & 3u];
        }
    }
    let base = w * 32u;
    if (lo > base) {
        bits &= 0xffffffffu << (lo - base);
    }
    if (hi < base + 32u) {
        bits &= (1u << (hi - base)) - 1u;
    }
    return bits;
}

// One term of object_box's sum: the next position of word w's bits, if any.
fn box_term(bits: ptr<function, u32>, w: u32, e: ptr<function, vec2<f32>>, c: vec3<f32>,
            h: vec3<f32>) {
    if (*bits != 0u) {
        let b = firstTrailingBit(*bits);
        *bits &= *bits - 1u;
        var i = w * 32u + b;
        if (!g_overflow) {
            i = tile_list[i];
        }
        g_terms += 1u;
        let q = q_box(pert_quad(i), c, h);
        if (q.y > 0.0) {
            let f = pert_f(i);
            let l = max(q.x, 0.0);
            let v = vec2<f32>(l * l * l, q.y * q.y * q.y) * f;
            *e += vec2<f32>(min(v.x, v.y), max(v.x, v.y));
            if (g_collect) {
                cell_bits[w] |= 1u << b;
            }
        }
    }
}

// Enclosure of object o's free form over the box with centre c and half-widths h: the
// quadric's q_box plus, for each perturbation of sub-list g (list_word; the tile list for
// g = NONE, every perturbation of the object where it overflowed) whose Q can be positive there,
// f max(Q, 0)^3 through the monotonicity of s -> max(s, 0)^3, recorded in cell_bits when
// g_collect. One loop iteration a listed term or a word of the list; counts its terms.
fn object_box(o: u32, c: vec3<f32>, h: vec3<f32>, g: u32) -> vec2<f32> {
    var e = q_box(object_quad(o), c, h);
    g_terms += 1u;
    var r = vec2<u32>(0u);
    if (K_PERTS) {
        r = obj_range(o);
    }
    var w = r.x >> 5u;
    var last = 0u;
    var bits = 0u;
    if (r.x < r.y) {
        last = (r.y - 1u) >> 5u;
        bits = list_word(g, w, r.x, r.y);
    }
    var more = K_PERTS;
    while (K_PERTS && more) {
        g_iters += 1u;
        // One term an iteration (see pert_take).
        box_term(&bits, w, &e, c, h);
        if (bits == 0u) {
            if (w < last) {
                w += 1u;
                bits = list_word(g, w, r.x, r.y);
            } else {
                more = false;
            }
        }
    }
    return e;
}

// Enclosure of the scene function over a box, with the terms of sub-list g (object_box; an
// object of one sign over cell list g's cells as -1 or 1, not enclosed; the box analogue of
// scene_seg; counts one cell): the objects' enclosures combined by the set-operation program
// on interval ends.
var<private> box_stack: array<vec2<f32>, MAX_PROGRAM_STACK>;

// One set-operation step of a box program on box_stack: the two top interval enclosures (of
// `sp`) replaced by their union, intersection or difference; returns the new stack height.
fn box_combine_top(code: u32, sp: u32) -> u32 {
    let top = sp - 1u;
    let b = box_stack[top];
    let a = box_stack[top - 1u];
    if (code == OP_UNION) {
        box_stack[top - 1u] = max(a, b);
    } else if (code == OP_INTERSECT) {
        box_stack[top - 1u] = min(a, b);
    } else {
        box_stack[top - 1u] = min(a, vec2<f32>(-b.y, -b.x));
    }
    return top;
}

// Whether object o has one sign over every cell of cell list g: 0 no (or unknown: not a
// cell list, no sub-lists, an object past TILE_OBJECTS), 1 negative, 2 positive.
fn obj_fixed(g: u32, o: u32) -> u32 {
    var r = 0u;
    if (g < BOX_LIST && g_sub && o < TILE_OBJECTS) {
        let at = g * OBJ_WORDS + (o >> 5u);
        let bit = 1u << (o & 31u);
        if ((atomicLoad(&cell_objs[at]) & bit) == 0u) {
            r = 1u;
        } else if ((atomicLoad(&cell_objs[at + OBJ_NEG]) & bit) == 0u) {
            r = 2u;
        }
    }
    return r;
}

fn scene_box(c: vec3<f32>, h: vec3<f32>, g: u32) -> vec2<f32> {
    g_cells += 1u;
    // (One object, K_SINGLE: one push, and no code for the operations.)
    let n = select(params.counts.z, 1u, K_SINGLE);
    var sp = 0u;
    for (var i = 0u; i < n; i += 1u) {
        g_iters += 1u;
        let op = program[i];
        let code = select(op & 3u, OP_PUSH, K_SINGLE);
        if (code == OP_PUSH) {
            let o = op >> 2u;
            let fixed = obj_fixed(g, o);
            var e = vec2<f32>(-1.0);
            if (fixed == 0u) {
                e = object_box(o, c, h, g);
            } else if (fixed == 2u) {
                e = vec2<f32>(1.0);
            }
            if (g_collect && o < TILE_OBJECTS) {
                let w = o >> 5u;
                let bit = 1u << (o & 31u);
                if (!(e.y < 0.0)) {
                    obj_bits[w] |= bit;
                }
                if (!(e.x > 0.0)) {
                    obj_bits[OBJ_NEG + w] |= bit;
                }
            }
            box_stack[sp] = e;
            sp += 1u;
        } else {
            sp = box_combine_top(code, sp);
        }
    }
    return box_stack[0];
}
