// Per-term colours at a hit: fbs_core::paint in f32. The albedo blends the colours of the hit
// object's terms by each term's positive part at the hit, Σ w_t c_t / Σ w_t with
// w_t = max(term_t(X), 0): the base F with the object's colour, each perturbation f max(Q, 0)³
// with its own (term_colors); where no term is positive, the object's colour. Only the
// perturbations in the ray's mask are visited: the others are not positive anywhere on the
// ray's depth range (which holds the hit), so they add nothing at the hit.

// Paint::add: a positive, finite term value adds its weight and its weighted colour.
fn paint_add(acc: ptr<function, vec4<f32>>, v: f32, c: vec3<f32>) {
    if (v > 0.0 && v <= 3.40282347e38) {
        *acc += vec4<f32>(v * c, v);
    }
}

// One term of paint_albedo's sum, if the iteration has one in its current word.
fn paint_term(it: ptr<function, PertIter>, acc: ptr<function, vec4<f32>>, x: vec3<f32>) {
    let i = pert_take(it);
    if (i != NONE) {
        let q = pert_quad(i);
        let s = q_eval(q, x - q.p);
        if (s > 0.0) {
            paint_add(acc, pert_f(i) * s * s * s, term_colors[i].xyz);
        }
    }
}

// The albedo of a hit at x whose active operand is `id` (Sample::id; a difference's
// subtrahend is blended with its terms' own signs, as the CPU backend does): the object's
// colour, or with per-term colours (K_PAINTED) the blend. One loop over the object's
// terms that reach the ray, one iteration a term.
fn paint_albedo(id: u32, x: vec3<f32>) -> vec3<f32> {
    let o = id & ~NEGATED;
    let own = object_albedo(o);
    var albedo = own;
    if (K_PAINTED) {
        let b = object_quad(o);
        var acc = vec4<f32>(0.0);
        paint_add(&acc, q_eval(b, x - b.p), own);
        var it = pert_iter(o);
        var more = true;
        while (more) {
            g_iters += 1u;
            paint_term(&it, &acc, x);
            more = pert_more(&it);
        }
        if (acc.w > 0.0 && acc.w <= 3.40282347e38) {
            let k = 1.0 / acc.w;
            albedo = acc.xyz * k;
        }
    }
    return albedo;
}
