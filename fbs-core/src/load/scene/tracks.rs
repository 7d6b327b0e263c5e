//! The animation part of the walker (docs/scene-format.md, "Animation"): tracks in place of
//! numbers, `morph` and `offset` on objects, `[scene] clip`.

use std::ops::Range;

use toml_edit::Value;

use super::{list, Ctx, Node, Tab, MAX_PERTURBATIONS, R};
use crate::anim::{Clip, ClipShape, Ease, Track};
use crate::model::{Aabb, Object};
use glam::{DAffine3, DVec3};

/// Most keys in one keyframe track.
pub const MAX_KEYS: usize = 100_000;

const TRACK_HINT: &str =
    "a track is { keys = [[t0, v0], [t1, v1], ...], ease = \"linear\" | \"smooth\" } \
or { sin = { amplitude = A, period = P, phase = 0, offset = 0 } }";

/// What values a track at some place must have.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Want {
    Number,
    Vector,
    /// `scale`: a number (uniform) or 3 numbers.
    Either,
}

/// A clip, with the path and location of its plane normal (for a zero normal).
pub(super) type ClipAt = (Clip, String, Option<Range<usize>>);

/// A `morph` object waiting for its sources.
pub(super) struct MorphSpec<'a> {
    from: (String, Node<'a>),
    to: (String, Node<'a>),
    s: f64,
    color_given: bool,
    transform: Option<(DAffine3, Option<Range<usize>>, String)>,
    offset: Option<f64>,
    /// Where the `morph` value is, and its path.
    at: Option<Range<usize>>,
    path: String,
}

impl<'a> Ctx<'a> {
    /// A track at a place that takes a number.
    pub(super) fn scalar_track(&self, n: Node<'a>, path: &str) -> R<f64> {
        match self.track(n, path, Want::Number)? {
            Parsed::Number(t) => Ok(t.eval(self.time)),
            _ => unreachable!("a number track"),
        }
    }

    /// A track at a place that takes 3 numbers.
    pub(super) fn vector_track(&self, n: Node<'a>, path: &str) -> R<DVec3> {
        match self.track(n, path, Want::Vector)? {
            Parsed::Vector(t) => Ok(t.eval(self.time)),
            _ => unreachable!("a vector track"),
        }
    }

    /// A track for `scale`: numbers scale uniformly.
    pub(super) fn scale_track(&self, n: Node<'a>, path: &str) -> R<DVec3> {
        Ok(match self.track(n, path, Want::Either)? {
            Parsed::Number(t) => DVec3::splat(t.eval(self.time)),
            Parsed::Vector(t) => t.eval(self.time),
        })
    }

    /// 3 numbers written as numbers (no tracks inside tracks).
    fn vec3_lit(&self, n: Node, path: &str) -> R<DVec3> {
        let Some(a) = n.array().filter(|_| n.value().is_some()) else {
            return Err(self.wrong_type(n, path, "an array of 3 numbers, like [0.0, 1.0, 0.0]"));
        };
        if a.len() != 3 {
            return Err(self.err(
                n.span(),
                path,
                format!(
                    "expected an array of 3 numbers, found {} element(s)",
                    a.len()
                ),
            ));
        }
        let mut v = DVec3::ZERO;
        for (i, e) in a.iter().enumerate() {
            v[i] = self.num_lit(*e, &format!("{path}[{i}]"))?;
        }
        Ok(v)
    }

    fn is_number(n: Node) -> bool {
        matches!(n.value(), Some(Value::Integer(_) | Value::Float(_)))
    }

    /// A value inside a track: a number or 3 numbers, as `want` allows.
    fn track_value(&self, n: Node, path: &str, want: Want, what: &str) -> R<Val> {
        match want {
            Want::Number => {
                if n.array().is_some() && n.value().is_some() {
                    return Err(self
                        .wrong_type(n, path, &format!("a number ({what} of a track of numbers)"))
                        .with_hint(
                            "this place takes one number, so its track's values are numbers",
                        ));
                }
                if n.table().is_some() {
                    return Err(self.err(
                        n.span(),
                        path,
                        "a track's values are numbers, not tracks",
                    ));
                }
                Ok(Val::N(self.num_lit(n, path)?))
            }
            Want::Vector if Self::is_number(n) => Err(self
                .wrong_type(
                    n,
                    path,
                    &format!("an array of 3 numbers ({what} of a track of 3-vectors)"),
                )
                .with_hint(
                    "this place takes 3 numbers, so its track's values are arrays like [0, 1, 0]",
                )),
            _ if Self::is_number(n) => Ok(Val::N(self.num_lit(n, path)?)),
            _ => {
                if n.table().is_some() {
                    return Err(self.err(
                        n.span(),
                        path,
                        "a track's values are numbers, not tracks",
                    ));
                }
                Ok(Val::V(self.vec3_lit(n, path)?))
            }
        }
    }

    fn track(&self, n: Node<'a>, path: &str, want: Want) -> R<Parsed> {
        let t = self.table(n, path, None)?;
        self.check_keys(&t, &["keys", "ease", "sin"])
            .map_err(|mut e| {
                let hint = e
                    .hint
                    .take()
                    .map_or(TRACK_HINT.to_string(), |h| format!("{h}; {TRACK_HINT}"));
                e.with_hint(hint)
            })?;
        let has = |k: &str| t.get(k).is_some();
        let parsed = if has("sin") {
            if let Some(k) = ["keys", "ease"].into_iter().find(|k| has(k)) {
                return Err(self
                    .err(
                        t.key_span(k),
                        &t.child(k),
                        format!("a `sin` track takes no `{k}`"),
                    )
                    .with_hint(TRACK_HINT));
            }
            self.sine(&t, want)?
        } else if has("keys") {
            self.keyframes(&t, want)?
        } else {
            return Err(self
                .err(
                    t.span.clone(),
                    path,
                    "expected a number or a track, found a table without `keys` or `sin`",
                )
                .with_hint(TRACK_HINT));
        };
        let d = match &parsed {
            Parsed::Number(t) => t.duration(),
            Parsed::Vector(t) => t.duration(),
        };
        self.tracks.set(self.tracks.get() + 1);
        self.duration.set(self.duration.get().max(d));
        Ok(parsed)
    }

    fn keyframes(&self, t: &Tab<'a>, want: Want) -> R<Parsed> {
        let ease = match t.get("ease") {
            None => Ease::Linear,
            Some(n) => match self.string(n, &t.child("ease"))? {
                "linear" => Ease::Linear,
                "smooth" => Ease::Smooth,
                other => {
                    return Err(self
                        .err(
                            n.span(),
                            &t.child("ease"),
                            format!("unknown ease `{other}`"),
                        )
                        .with_hint("valid: \"linear\", \"smooth\""))
                }
            },
        };
        let kn = t.get("keys").expect("present");
        let path = t.child("keys");
        let Some(elems) = kn.array().filter(|_| kn.value().is_some()) else {
            return Err(self
                .wrong_type(kn, &path, "an array of [time, value] pairs")
                .with_hint(TRACK_HINT));
        };
        if elems.is_empty() {
            return Err(self
                .err(kn.span(), &path, "a track needs at least one key")
                .with_hint(TRACK_HINT));
        }
        if elems.len() > MAX_KEYS {
            return Err(self.err(
                kn.span(),
                &path,
                format!("too many keys: {} (at most {MAX_KEYS})", elems.len()),
            ));
        }
        let mut keys: Vec<(f64, Val)> = Vec::with_capacity(elems.len());
        for (i, e) in elems.iter().enumerate() {
            let kp = format!("{path}[{i}]");
            let pair = e
                .array()
                .filter(|a| a.len() == 2 && e.value().is_some())
                .ok_or_else(|| {
                    self.wrong_type(*e, &kp, "a key [time, value]")
                        .with_hint(TRACK_HINT)
                })?;
            let time = self.num_lit(pair[0], &format!("{kp}[0]"))?;
            if let Some((prev, _)) = keys.last() {
                if time <= *prev {
                    return Err(self
                        .err(
                            pair[0].span(),
                            &format!("{kp}[0]"),
                            format!("key times must increase: {time} is not after {prev}"),
                        )
                        .with_hint("list the keys in order of time, each time once"));
                }
            }
            let v = self.track_value(pair[1], &format!("{kp}[1]"), want, "a key value")?;
            if let Some((_, first)) = keys.first() {
                if std::mem::discriminant(first) != std::mem::discriminant(&v) {
                    return Err(self.err(
                        pair[1].span(),
                        &format!("{kp}[1]"),
                        "the keys of one track must all be numbers or all be arrays of 3 numbers",
                    ));
                }
            }
            keys.push((time, v));
        }
        Ok(match keys[0].1 {
            Val::N(_) => Parsed::Number(Track::Keys {
                keys: keys.iter().map(|(t, v)| (*t, v.n())).collect(),
                ease,
            }),
            Val::V(_) => Parsed::Vector(Track::Keys {
                keys: keys.iter().map(|(t, v)| (*t, v.v())).collect(),
                ease,
            }),
        })
    }

    fn sine(&self, t: &Tab<'a>, want: Want) -> R<Parsed> {
        let s = self.sub(t, "sin")?.expect("present");
        self.check_keys(&s, &["amplitude", "period", "phase", "offset"])?;
        // numbers are fine in a vector track's amplitude and offset: the same for x, y and z
        let vwant = if want == Want::Vector {
            Want::Either
        } else {
            want
        };
        let value = |k: &str| -> R<Option<Val>> {
            s.get(k)
                .map(|n| self.track_value(n, &s.child(k), vwant, &format!("the {k}")))
                .transpose()
        };
        let amplitude = value("amplitude")?.ok_or_else(|| {
            self.missing(&s, "amplitude", "a sin track needs its amplitude")
                .with_hint(TRACK_HINT)
        })?;
        let offset = value("offset")?.unwrap_or(Val::N(0.0));
        let period = self.opt_num_lit(&s, "period")?.ok_or_else(|| {
            self.missing(&s, "period", "a sin track needs its period (> 0)")
                .with_hint(TRACK_HINT)
        })?;
        if period <= 0.0 {
            return Err(self.err(
                s.get("period").and_then(|n| n.span()),
                &s.child("period"),
                format!("the period must be > 0, found {period}"),
            ));
        }
        let phase = self.opt_num_lit(&s, "phase")?.unwrap_or(0.0);
        let vector =
            want == Want::Vector || matches!((amplitude, offset), (Val::V(_), _) | (_, Val::V(_)));
        Ok(if vector {
            Parsed::Vector(Track::Sin {
                amplitude: amplitude.v(),
                period,
                phase,
                offset: offset.v(),
            })
        } else {
            Parsed::Number(Track::Sin {
                amplitude: amplitude.n(),
                period,
                phase,
                offset: offset.n(),
            })
        })
    }

    fn opt_num_lit(&self, t: &Tab<'a>, k: &str) -> R<Option<f64>> {
        match t.get(k) {
            None => Ok(None),
            Some(n) if n.table().is_some() => Err(self.err(
                n.span(),
                &t.child(k),
                format!("`{k}` of a track is a number, not a track"),
            )),
            Some(n) => self.num_lit(n, &t.child(k)).map(Some),
        }
    }

    /// An object with `morph = { from, to, s }`.
    pub(super) fn morph_spec(&self, t: &Tab<'a>, color_given: bool) -> R<MorphSpec<'a>> {
        for k in ["base", "perturbation"] {
            if t.get(k).is_some() {
                return Err(self
                    .err(t.key_span(k), &t.child(k), format!("a morph object takes no `{k}`"))
                    .with_hint("its form is the blend of the objects named by `from` and `to`; give `base` and perturbations to those"));
            }
        }
        let mn = t.get("morph").expect("present");
        let m = self.table(mn, &t.child("morph"), t.key_span("morph"))?;
        self.check_keys(&m, &["from", "to", "s"])?;
        let hint = "morph = { from = \"a\", to = \"b\", s = 0.5 } blends the objects named a and b: (1 - s) F_a + s F_b";
        let name = |k: &str| -> R<(String, Node<'a>)> {
            let n = m.get(k).ok_or_else(|| {
                self.missing(&m, k, "a morph names two objects")
                    .with_hint(hint)
            })?;
            Ok((self.string(n, &m.child(k))?.to_string(), n))
        };
        let (from, to) = (name("from")?, name("to")?);
        let sn = m.get("s").ok_or_else(|| {
            self.missing(&m, "s", "a morph needs its blend factor s")
                .with_hint(hint)
        })?;
        let s = self.num(sn, &m.child("s"))?;
        let transform = match self.sub(t, "transform")? {
            None => None,
            Some(tt) => Some((self.transform(&tt)?, tt.span.clone(), tt.path.clone())),
        };
        let offset = self.opt_num(t, "offset")?;
        Ok(MorphSpec {
            from,
            to,
            s,
            color_given,
            transform,
            offset,
            at: mn.span().or(t.key_span("morph")),
            path: m.path.clone(),
        })
    }

    /// Build the morph objects in the order their sources allow; which objects are sources.
    pub(super) fn resolve_morphs(
        &self,
        objects: &mut [Object],
        morphs: Vec<(usize, MorphSpec<'a>)>,
    ) -> R<Vec<bool>> {
        let mut sources = vec![false; objects.len()];
        if morphs.is_empty() {
            return Ok(sources);
        }
        let names: Vec<&str> = objects.iter().filter_map(|o| o.name.as_deref()).collect();
        let mut refs = Vec::with_capacity(morphs.len());
        for (i, m) in &morphs {
            let mut r = [0usize; 2];
            for (j, (name, node)) in [&m.from, &m.to].into_iter().enumerate() {
                let k = if j == 0 { "from" } else { "to" };
                let path = format!("{}.{k}", m.path);
                let Some(idx) = objects
                    .iter()
                    .position(|o| o.name.as_deref() == Some(name.as_str()))
                else {
                    return Err(self
                        .err(node.span(), &path, format!("unknown object `{name}`"))
                        .with_hint(if names.is_empty() {
                            "no object has a name; give the objects to blend a `name`".to_string()
                        } else {
                            format!("valid names: {}", list(&names))
                        }));
                };
                if idx == *i {
                    return Err(self.err(
                        node.span(),
                        &path,
                        format!("object `{name}` cannot morph into itself"),
                    ));
                }
                sources[idx] = true;
                r[j] = idx;
            }
            refs.push(r);
        }
        let mut done = vec![true; objects.len()];
        for (i, _) in &morphs {
            done[*i] = false;
        }
        let mut left = morphs.len();
        while left > 0 {
            let before = left;
            for ((i, m), r) in morphs.iter().zip(&refs) {
                if done[*i] || !done[r[0]] || !done[r[1]] {
                    continue;
                }
                let (a, b) = (&objects[r[0]], &objects[r[1]]);
                let mut form = a.form.morph(&b.form, m.s);
                let color = if m.color_given {
                    objects[*i].color
                } else {
                    ((1.0 - m.s) * a.color + m.s * b.color).map(|v| v.clamp(0.0, 1.0))
                };
                if let Some((t, span, path)) = &m.transform {
                    form = form.transformed(t);
                    if !(form.base.is_finite()
                        && form.perturbations.iter().all(|p| p.quadric.is_finite()))
                    {
                        return Err(self.err(
                            span.clone(),
                            path,
                            "the transformed quadrics overflow (not finite)",
                        ));
                    }
                }
                if let Some(c) = m.offset {
                    form = form.offset(c);
                }
                if !form.base.is_finite() {
                    return Err(self.err(
                        m.at.clone(),
                        &m.path,
                        "the blended quadrics overflow (not finite)",
                    ));
                }
                let total: usize = objects
                    .iter()
                    .map(|o| o.form.perturbations.len())
                    .sum::<usize>()
                    + form.perturbations.len();
                if total > MAX_PERTURBATIONS {
                    return Err(self.err(
                        m.at.clone(),
                        &m.path,
                        format!("too many perturbations with this morph's (at most {MAX_PERTURBATIONS} per scene)"),
                    ));
                }
                objects[*i].form = form;
                objects[*i].color = color;
                done[*i] = true;
                left -= 1;
            }
            if left == before {
                let (_, m) = morphs.iter().find(|(i, _)| !done[*i]).expect("one is left");
                return Err(self
                    .err(
                        m.from.1.span(),
                        &format!("{}.from", m.path),
                        "these morphs refer to each other in a cycle",
                    )
                    .with_hint("a morph may blend other morphs, but not itself through them"));
            }
        }
        Ok(sources)
    }

    /// `[scene] clip`, with its path and location for later errors.
    pub(super) fn clip(&self, root: &Tab<'a>) -> R<Option<ClipAt>> {
        let Some(st) = self.sub(root, "scene")? else {
            return Ok(None);
        };
        let Some(c) = self.sub(&st, "clip")? else {
            return Ok(None);
        };
        const SHAPES: [&str; 2] = ["plane", "box"];
        let hint = "clip = { plane = { normal = [0, 0, 1], offset = 0 } } or clip = { box = { min = [x, y, z], max = [x, y, z] } }";
        self.check_keys(&c, &["plane", "box", "keep", "color"])?;
        let (kind, other) = (
            SHAPES.iter().find(|k| c.get(k).is_some()),
            SHAPES.iter().rfind(|k| c.get(k).is_some()),
        );
        let kind = match (kind, other) {
            (Some(a), Some(b)) if a != b => {
                return Err(self
                    .err(
                        c.key_span(b),
                        &c.child(b),
                        "a clip is a plane or a box, not both",
                    )
                    .with_hint(hint))
            }
            (Some(a), _) => *a,
            _ => {
                return Err(self
                    .missing(&c, "plane", "a clip needs a `plane` or a `box`")
                    .with_hint(hint))
            }
        };
        let s = self.sub(&c, kind)?.expect("present");
        let shape = if kind == "plane" {
            self.check_keys(&s, &["normal", "offset"])?;
            let normal = self.req_vec3(
                &s,
                "normal",
                "a clip plane needs its normal, like [0, 0, 1]",
            )?;
            let offset = self.opt_num(&s, "offset")?.unwrap_or(0.0);
            ClipShape::Plane { normal, offset }
        } else {
            self.check_keys(&s, &["min", "max"])?;
            let min = self.req_vec3(
                &s,
                "min",
                "a clip box needs its lower corner min = [x, y, z]",
            )?;
            let max = self.req_vec3(
                &s,
                "max",
                "a clip box needs its upper corner max = [x, y, z]",
            )?;
            if let Some(i) = (0..3).find(|&i| min[i] >= max[i]) {
                return Err(self.err(
                    s.get("max").and_then(|n| n.span()),
                    &s.child("max"),
                    format!(
                        "the clip box is empty along {}: min {} >= max {}",
                        ["x", "y", "z"][i],
                        min[i],
                        max[i]
                    ),
                ));
            }
            ClipShape::Box(Aabb { min, max })
        };
        let keep_outside = match c.get("keep") {
            None => false,
            Some(n) => match self.string(n, &c.child("keep"))? {
                "inside" => false,
                "outside" => true,
                other => {
                    return Err(self
                        .err(n.span(), &c.child("keep"), format!("unknown keep `{other}`"))
                        .with_hint("valid: \"inside\" (keep what is inside the clip solid, the default), \"outside\""))
                }
            },
        };
        let color = self.color(&c, "color")?;
        let normal_at = s.get("normal").and_then(|n| n.span()).or(s.span.clone());
        Ok(Some((
            Clip {
                shape,
                keep_outside,
                color,
            },
            s.child("normal"),
            normal_at,
        )))
    }
}

#[derive(Clone, Copy)]
enum Val {
    N(f64),
    V(DVec3),
}

impl Val {
    fn n(self) -> f64 {
        match self {
            Val::N(v) => v,
            Val::V(v) => v[0],
        }
    }
    fn v(self) -> DVec3 {
        match self {
            Val::N(v) => DVec3::splat(v),
            Val::V(v) => v,
        }
    }
}

enum Parsed {
    Number(Track<f64>),
    Vector(Track<DVec3>),
}
