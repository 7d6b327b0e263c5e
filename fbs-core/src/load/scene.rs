//! The TOML walker: every table and value of a scene file, checked and located.

use std::ops::Range;

use toml_edit::{ImDocument, Item, Table, TableLike, Value};

use super::combine::{is_valid_name, parse_combine};
use super::expr::{parse_quadric_expr, ExprError, MAX_EXPR_LEN};
use super::SceneError;
use crate::anim::AnimatedScene;
use crate::model::{
    Aabb, Camera, Csg, FreeForm, Light, Object, Perturbation, Projection, RenderSettings, Scene,
    DEFAULT_COLOR, DEFAULT_LIGHT,
};
use glam::{DAffine3, DVec3};

use crate::quadric::{affine_from_srt, affine_inverse, coef, unit, Quadric};

/// Largest image width or height accepted from a scene file.
pub const MAX_IMAGE_SIDE: i64 = 16_384;
/// Largest `epsilon` accepted (scene units).
pub const MAX_EPSILON: f64 = 1.0;
/// Most perturbations in one scene (all objects together).
pub const MAX_PERTURBATIONS: usize = 100_000;
/// Most objects in one scene.
pub const MAX_OBJECTS: usize = 1024;
/// Largest scene file accepted, in bytes.
pub const MAX_FILE_BYTES: usize = 64 << 20;

mod molecule;
mod tracks;

/// 1-based line and column (in characters) of a byte offset.
pub(crate) fn line_col(src: &str, pos: usize) -> (usize, usize) {
    let mut pos = pos.min(src.len());
    while !src.is_char_boundary(pos) {
        pos -= 1;
    }
    let before = &src[..pos];
    let line = before.matches('\n').count() + 1;
    let start = before.rfind('\n').map_or(0, |i| i + 1);
    (line, before[start..].chars().count() + 1)
}

/// A place in the document: an item, an array element or an array-of-tables element.
#[derive(Clone, Copy)]
enum Node<'a> {
    Item(&'a Item),
    Value(&'a Value),
    Table(&'a Table),
}

impl<'a> Node<'a> {
    fn span(&self) -> Option<Range<usize>> {
        match self {
            Node::Item(i) => i.span(),
            Node::Value(v) => v.span(),
            Node::Table(t) => t.span(),
        }
    }

    fn value(&self) -> Option<&'a Value> {
        match *self {
            Node::Item(Item::Value(v)) | Node::Value(v) => Some(v),
            _ => None,
        }
    }

    fn table(&self) -> Option<&'a dyn TableLike> {
        match *self {
            Node::Item(Item::Table(t)) | Node::Table(t) => Some(t),
            Node::Item(Item::Value(Value::InlineTable(t))) | Node::Value(Value::InlineTable(t)) => {
                Some(t)
            }
            _ => None,
        }
    }

    fn array(&self) -> Option<Vec<Node<'a>>> {
        match *self {
            Node::Item(Item::ArrayOfTables(a)) => Some(a.iter().map(Node::Table).collect()),
            Node::Item(Item::Value(Value::Array(a))) | Node::Value(Value::Array(a)) => {
                Some(a.iter().map(Node::Value).collect())
            }
            _ => None,
        }
    }

    fn type_name(&self) -> &'static str {
        match *self {
            Node::Item(Item::Value(v)) | Node::Value(v) => match v {
                Value::String(_) => "a string",
                Value::Integer(_) => "an integer",
                Value::Float(_) => "a float",
                Value::Boolean(_) => "a boolean",
                Value::Datetime(_) => "a date-time",
                Value::Array(_) => "an array",
                Value::InlineTable(_) => "an inline table",
            },
            Node::Item(Item::Table(_)) | Node::Table(_) => "a table",
            Node::Item(Item::ArrayOfTables(_)) => "an array of tables",
            Node::Item(Item::None) => "nothing",
        }
    }
}

/// A table with its dotted path and location.
struct Tab<'a> {
    t: &'a dyn TableLike,
    span: Option<Range<usize>>,
    path: String,
}

impl<'a> Tab<'a> {
    fn get(&self, k: &str) -> Option<Node<'a>> {
        match self.t.get(k) {
            None | Some(Item::None) => None,
            Some(i) => Some(Node::Item(i)),
        }
    }

    fn key_span(&self, k: &str) -> Option<Range<usize>> {
        self.t.key(k).and_then(|k| k.span())
    }

    fn child(&self, k: &str) -> String {
        if self.path.is_empty() {
            k.to_string()
        } else {
            format!("{}.{k}", self.path)
        }
    }

    /// The keys present, in document order.
    fn keys(&self) -> Vec<&'a str> {
        self.t
            .iter()
            .filter(|(_, i)| !i.is_none())
            .map(|(k, _)| k)
            .collect()
    }
}

struct Ctx<'a> {
    src: &'a str,
    file: &'a str,
    perturbations: usize,
    /// The time tracks are evaluated at (see `tracks.rs`).
    time: f64,
    /// Tracks met so far.
    tracks: std::cell::Cell<usize>,
    /// The longest track duration met so far.
    duration: std::cell::Cell<f64>,
}

type R<T> = Result<T, SceneError>;

fn list(v: &[&str]) -> String {
    v.join(", ")
}

/// Levenshtein distance, for "did you mean" hints.
fn distance(a: &str, b: &str) -> usize {
    let b: Vec<char> = b.chars().collect();
    let mut prev: Vec<usize> = (0..=b.len()).collect();
    for (i, ca) in a.chars().enumerate() {
        let mut cur = vec![i + 1; b.len() + 1];
        for (j, cb) in b.iter().enumerate() {
            cur[j + 1] = (prev[j] + usize::from(ca != *cb))
                .min(prev[j + 1] + 1)
                .min(cur[j] + 1);
        }
        prev = cur;
    }
    prev[b.len()]
}

impl<'a> Ctx<'a> {
    /// An error at a byte offset of the file (or at no location).
    fn err_pos(&self, pos: Option<usize>, key: &str, msg: impl Into<String>) -> SceneError {
        let mut e = SceneError::new(msg).with_file(self.file);
        if let Some(p) = pos {
            let (l, c) = line_col(self.src, p);
            e = e.at(l, c);
        }
        if !key.is_empty() {
            e = e.with_key(key);
        }
        e
    }

    fn err(&self, span: Option<Range<usize>>, key: &str, msg: impl Into<String>) -> SceneError {
        self.err_pos(span.map(|s| s.start), key, msg)
    }

    /// The source text of a node, shortened, for messages.
    fn snippet(&self, n: Node) -> String {
        let Some(s) = n.span() else {
            return String::new();
        };
        let text = self.src.get(s).unwrap_or("").trim();
        let one_line = text.lines().next().unwrap_or("");
        let mut out: String = one_line.chars().take(40).collect();
        if out.len() < text.len() {
            out.push('…');
        }
        format!(" `{out}`")
    }

    fn wrong_type(&self, n: Node, path: &str, expected: &str) -> SceneError {
        self.err(
            n.span(),
            path,
            format!(
                "expected {expected}, found {}{}",
                n.type_name(),
                self.snippet(n)
            ),
        )
    }

    /// Reject keys not in `valid`.
    fn check_keys(&self, t: &Tab, valid: &[&str]) -> R<()> {
        for k in t.keys() {
            if !valid.contains(&k) {
                let mut hint = format!("valid keys here: {}", list(valid));
                if let Some(best) = valid.iter().min_by_key(|v| distance(k, v)) {
                    if distance(k, best) <= 2 {
                        hint = format!("did you mean `{best}`? {hint}");
                    }
                }
                return Err(self
                    .err(t.key_span(k), &t.child(k), format!("unknown key `{k}`"))
                    .with_hint(hint));
            }
        }
        Ok(())
    }

    fn table(&self, n: Node<'a>, path: &str, fallback: Option<Range<usize>>) -> R<Tab<'a>> {
        match n.table() {
            Some(t) => Ok(Tab {
                t,
                span: n.span().or(fallback),
                path: path.to_string(),
            }),
            None => Err(self.wrong_type(n, path, "a table")),
        }
    }

    /// The sub-table `k` of `t`, if present.
    fn sub(&self, t: &Tab<'a>, k: &str) -> R<Option<Tab<'a>>> {
        match t.get(k) {
            None => Ok(None),
            Some(n) => self.table(n, &t.child(k), t.key_span(k)).map(Some),
        }
    }

    fn missing(&self, t: &Tab, k: &str, what: &str) -> SceneError {
        self.err(
            t.span.clone(),
            &t.child(k),
            format!("missing `{k}`: {what}"),
        )
    }

    fn num(&self, n: Node<'a>, path: &str) -> R<f64> {
        if n.table().is_some() {
            return self.scalar_track(n, path);
        }
        self.num_lit(n, path)
    }

    /// A number written as a number (not a track).
    fn num_lit(&self, n: Node, path: &str) -> R<f64> {
        let v = match n.value() {
            Some(Value::Integer(i)) => *i.value() as f64,
            Some(Value::Float(f)) => *f.value(),
            _ => return Err(self.wrong_type(n, path, "a number")),
        };
        if !v.is_finite() {
            return Err(self.err(
                n.span(),
                path,
                format!("expected a finite number, found {}", self.snippet(n).trim()),
            ));
        }
        Ok(v)
    }

    fn int(&self, n: Node, path: &str) -> R<i64> {
        match n.value() {
            Some(Value::Integer(i)) => Ok(*i.value()),
            _ => Err(self.wrong_type(n, path, "an integer")),
        }
    }

    fn string(&self, n: Node<'a>, path: &str) -> R<&'a str> {
        match n.value() {
            Some(Value::String(s)) => Ok(s.value().as_str()),
            _ => Err(self.wrong_type(n, path, "a string")),
        }
    }

    fn vec3(&self, n: Node<'a>, path: &str) -> R<DVec3> {
        if n.table().is_some() {
            return self.vector_track(n, path);
        }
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
            v[i] = self.num(*e, &format!("{path}[{i}]"))?;
        }
        Ok(v)
    }

    fn opt_num(&self, t: &Tab<'a>, k: &str) -> R<Option<f64>> {
        t.get(k).map(|n| self.num(n, &t.child(k))).transpose()
    }

    fn opt_vec3(&self, t: &Tab<'a>, k: &str) -> R<Option<DVec3>> {
        t.get(k).map(|n| self.vec3(n, &t.child(k))).transpose()
    }

    fn req_num(&self, t: &Tab<'a>, k: &str, what: &str) -> R<f64> {
        self.opt_num(t, k)?.ok_or_else(|| self.missing(t, k, what))
    }

    fn req_vec3(&self, t: &Tab<'a>, k: &str, what: &str) -> R<DVec3> {
        self.opt_vec3(t, k)?.ok_or_else(|| self.missing(t, k, what))
    }

    fn color(&self, t: &Tab<'a>, k: &str) -> R<Option<DVec3>> {
        let Some(n) = t.get(k) else { return Ok(None) };
        let path = t.child(k);
        let c = self.vec3(n, &path)?;
        for (i, v) in c.to_array().iter().enumerate() {
            if !(0.0..=1.0).contains(v) {
                let at = n.array().and_then(|a| a[i].span()).or(n.span());
                return Err(self
                    .err(
                        at,
                        &format!("{path}[{i}]"),
                        format!("colour component {v} is outside [0, 1]"),
                    )
                    .with_hint("colours are linear RGB, three numbers from 0 to 1"));
            }
        }
        Ok(Some(c))
    }

    /// The location of byte `offset` of a string value's contents (its start when the string
    /// has escapes or spans lines), and whether it is exact.
    fn string_pos(&self, n: Node, offset: usize) -> (Option<usize>, bool) {
        let Some(span) = n.span() else {
            return (None, false);
        };
        let raw = self.src.get(span.clone()).unwrap_or("");
        let basic = raw.starts_with('"') && !raw.starts_with("\"\"\"") && !raw.contains('\\');
        let literal = raw.starts_with('\'') && !raw.starts_with("'''");
        if (basic || literal) && !raw.contains('\n') {
            (Some(span.start + 1 + offset), true)
        } else {
            (Some(span.start), false)
        }
    }

    fn expr_err(&self, n: Node, path: &str, e: ExprError) -> SceneError {
        let (pos, exact) = self.string_pos(n, e.offset);
        let msg = if exact {
            e.message
        } else {
            format!("{} (at offset {} of the string)", e.message, e.offset)
        };
        self.err_pos(pos, path, msg)
    }

    fn quadric(&self, n: Node<'a>, path: &str, fallback: Option<Range<usize>>) -> R<Quadric> {
        if let Some(Value::String(s)) = n.value() {
            let s = s.value();
            let len = s.chars().count();
            if len > MAX_EXPR_LEN {
                return Err(self.err(
                    n.span(),
                    path,
                    format!(
                        "the expression is too long: {len} characters (at most {MAX_EXPR_LEN})"
                    ),
                ));
            }
            return parse_quadric_expr(s).map_err(|e| {
                self.expr_err(n, path, e).with_hint(
                    "a polynomial of degree <= 2 in x, y, z, like \"0.64 - x^2 - y^2 - z^2\"",
                )
            });
        }
        const KINDS: [&str; 5] = ["sphere", "ellipsoid", "cylinder", "plane", "coefficients"];
        if n.table().is_none() {
            return Err(self.wrong_type(
                n,
                path,
                "a quadric: an expression string or a table { sphere | ellipsoid | cylinder | plane | coefficients = { ... } }",
            ));
        }
        let t = self.table(n, path, fallback)?;
        self.check_keys(&t, &KINDS)?;
        let keys = t.keys();
        let kind = match keys.as_slice() {
            [k] => *k,
            [] => {
                return Err(self
                    .err(t.span.clone(), path, "empty quadric table")
                    .with_hint(format!("give exactly one of {}", list(&KINDS))))
            }
            [a, b, ..] => {
                return Err(self
                    .err(
                        t.key_span(b),
                        &t.child(b),
                        format!(
                            "a quadric table holds exactly one shape, found both `{a}` and `{b}`"
                        ),
                    )
                    .with_hint("combine shapes with several objects and [scene] combine"))
            }
        };
        let s = self.sub(&t, kind)?.expect("the key is present");
        let center = |c: &Ctx| -> R<DVec3> { Ok(c.opt_vec3(&s, "center")?.unwrap_or(DVec3::ZERO)) };
        let positive = |c: &Ctx, k: &str, v: f64| -> R<()> {
            if v > 0.0 {
                Ok(())
            } else {
                let at = s.get(k).and_then(|n| n.span());
                Err(c.err(at, &s.child(k), format!("{k} must be positive, found {v}")))
            }
        };
        let q = match kind {
            "sphere" => {
                self.check_keys(&s, &["center", "radius"])?;
                let c = center(self)?;
                let r = self.req_num(&s, "radius", "a sphere needs a radius > 0")?;
                positive(self, "radius", r)?;
                Quadric::sphere(c, r)
            }
            "ellipsoid" => {
                self.check_keys(&s, &["center", "radii"])?;
                let c = center(self)?;
                let r = self.req_vec3(
                    &s,
                    "radii",
                    "an ellipsoid needs radii = [rx, ry, rz], all > 0",
                )?;
                for (i, v) in r.to_array().iter().enumerate() {
                    if *v <= 0.0 {
                        let at = s
                            .get("radii")
                            .and_then(|n| n.array())
                            .and_then(|a| a[i].span())
                            .or_else(|| s.get("radii").and_then(|n| n.span()));
                        return Err(self.err(
                            at,
                            &format!("{}[{i}]", s.child("radii")),
                            format!("radii must be positive, found {v}"),
                        ));
                    }
                }
                Quadric::ellipsoid(c, r)
            }
            "cylinder" => {
                self.check_keys(&s, &["center", "axis", "radius"])?;
                let c = center(self)?;
                let axis = self.req_vec3(
                    &s,
                    "axis",
                    "a cylinder needs an axis direction, like [0, 0, 1]",
                )?;
                let r = self.req_num(&s, "radius", "a cylinder needs a radius > 0")?;
                positive(self, "radius", r)?;
                Quadric::cylinder(c, axis, r).ok_or_else(|| {
                    self.err(
                        s.get("axis").and_then(|n| n.span()),
                        &s.child("axis"),
                        "the axis must not be the zero vector",
                    )
                })?
            }
            "plane" => {
                self.check_keys(&s, &["normal", "offset"])?;
                let normal =
                    self.req_vec3(&s, "normal", "a plane needs a normal, like [0, 1, 0]")?;
                let offset = self.opt_num(&s, "offset")?.unwrap_or(0.0);
                Quadric::plane(normal, offset).ok_or_else(|| {
                    self.err(
                        s.get("normal").and_then(|n| n.span()),
                        &s.child("normal"),
                        "the normal must not be the zero vector",
                    )
                })?
            }
            _ => {
                self.check_keys(&s, &coef::NAMES)?;
                let mut q = Quadric::default();
                for (i, k) in coef::NAMES.iter().enumerate() {
                    q.c[i] = self.opt_num(&s, k)?.unwrap_or(0.0);
                }
                q
            }
        };
        if !q.is_finite() {
            return Err(self.err(
                n.span(),
                path,
                "the quadric's coefficients overflow (not finite)",
            ));
        }
        Ok(q)
    }

    fn render(&self, root: &Tab<'a>) -> R<RenderSettings> {
        let mut r = RenderSettings::default();
        let Some(t) = self.sub(root, "render")? else {
            return Ok(r);
        };
        self.check_keys(&t, &["width", "height", "background", "epsilon"])?;
        for (k, slot) in [("width", &mut r.width), ("height", &mut r.height)] {
            if let Some(n) = t.get(k) {
                let v = self.int(n, &t.child(k))?;
                if v < 1 {
                    return Err(self.err(
                        n.span(),
                        &t.child(k),
                        format!("{k} must be at least 1, found {v}"),
                    ));
                }
                if v > MAX_IMAGE_SIDE {
                    return Err(self.err(
                        n.span(),
                        &t.child(k),
                        format!("{k} {v} is too large (at most {MAX_IMAGE_SIDE})"),
                    ));
                }
                *slot = v as u32;
            }
        }
        if let Some(c) = self.color(&t, "background")? {
            r.background = c;
        }
        if let Some(e) = self.opt_num(&t, "epsilon")? {
            if !(e > 0.0 && e <= MAX_EPSILON) {
                return Err(self.err(
                    t.get("epsilon").and_then(|n| n.span()),
                    &t.child("epsilon"),
                    format!("epsilon must be > 0 and <= {MAX_EPSILON} (scene units), found {e}"),
                ));
            }
            r.epsilon = e;
        }
        Ok(r)
    }

    fn camera(&self, root: &Tab<'a>) -> R<Camera> {
        let Some(t) = self.sub(root, "camera")? else {
            return Ok(Camera::default());
        };
        const PERSP: [&str; 4] = ["eye", "target", "up", "fov_y"];
        self.check_keys(&t, &["projection", "eye", "target", "up", "fov_y"])?;
        let proj = match t.get("projection") {
            None => "orthographic",
            Some(n) => self.string(n, &t.child("projection"))?,
        };
        match proj {
            "orthographic" => {
                if let Some(k) = PERSP.iter().find(|k| t.get(k).is_some()) {
                    return Err(self
                        .err(
                            t.key_span(k),
                            &t.child(k),
                            format!("`{k}` only applies to the perspective camera"),
                        )
                        .with_hint("set projection = \"perspective\", or remove it"));
                }
                Ok(Camera::default())
            }
            "perspective" => {
                let eye =
                    self.req_vec3(&t, "eye", "the perspective camera needs eye = [x, y, z]")?;
                let target = self.req_vec3(
                    &t,
                    "target",
                    "the perspective camera needs target = [x, y, z]",
                )?;
                let up = self.opt_vec3(&t, "up")?.unwrap_or(DVec3::Y);
                let fov_y = self.opt_num(&t, "fov_y")?.unwrap_or(45.0);
                let at = |k: &str| t.get(k).and_then(|n| n.span()).or(t.span.clone());
                if !(fov_y > 0.0 && fov_y < 180.0) {
                    return Err(self.err(
                        at("fov_y"),
                        &t.child("fov_y"),
                        format!(
                            "fov_y must be between 0 and 180 degrees (exclusive), found {fov_y}"
                        ),
                    ));
                }
                let fwd = unit(target - eye).ok_or_else(|| {
                    self.err(
                        at("target"),
                        &t.child("target"),
                        "target must differ from eye",
                    )
                })?;
                if unit(fwd.cross(up)).is_none() {
                    return Err(self.err(
                        at("up"),
                        &t.child("up"),
                        format!(
                            "up {:?} is zero or parallel to the view direction",
                            up.to_array()
                        ),
                    ));
                }
                Ok(Camera {
                    projection: Projection::Perspective {
                        eye,
                        target,
                        up,
                        fov_y,
                    },
                })
            }
            other => {
                let n = t.get("projection").expect("present");
                Err(self
                    .err(
                        n.span(),
                        &t.child("projection"),
                        format!("unknown projection `{other}`"),
                    )
                    .with_hint("valid projections: \"orthographic\", \"perspective\""))
            }
        }
    }

    /// The elements of an array of tables (`[[k]]` or `k = [{...}, ...]`), with their paths.
    fn tables(&self, t: &Tab<'a>, k: &str) -> R<Option<Vec<Tab<'a>>>> {
        let Some(n) = t.get(k) else { return Ok(None) };
        let path = t.child(k);
        let Some(elems) = n.array() else {
            return Err(self.wrong_type(n, &path, &format!("an array of tables ([[{path}]])")));
        };
        let mut out = Vec::with_capacity(elems.len());
        for (i, e) in elems.into_iter().enumerate() {
            out.push(self.table(e, &format!("{path}[{i}]"), n.span())?);
        }
        Ok(Some(out))
    }

    fn lights(&self, root: &Tab<'a>) -> R<Vec<Light>> {
        let Some(ts) = self.tables(root, "light")? else {
            return Ok(vec![Light::default()]);
        };
        if ts.is_empty() {
            return Ok(vec![Light::default()]);
        }
        let mut out = Vec::new();
        for t in &ts {
            self.check_keys(t, &["direction", "intensity"])?;
            let d = self.opt_vec3(t, "direction")?.unwrap_or(DEFAULT_LIGHT);
            let i = self.opt_num(t, "intensity")?.unwrap_or(1.0);
            if i < 0.0 {
                return Err(self.err(
                    t.get("intensity").and_then(|n| n.span()),
                    &t.child("intensity"),
                    format!("intensity must be >= 0, found {i}"),
                ));
            }
            out.push(Light::new(d, i).ok_or_else(|| {
                self.err(
                    t.get("direction").and_then(|n| n.span()),
                    &t.child("direction"),
                    "the light direction must not be the zero vector",
                )
            })?);
        }
        Ok(out)
    }

    fn transform(&self, t: &Tab<'a>) -> R<DAffine3> {
        self.check_keys(t, &["scale", "rotate", "translate"])?;
        let scale = match t.get("scale") {
            None => DVec3::ONE,
            Some(n) if n.table().is_some() => self.scale_track(n, &t.child("scale"))?,
            Some(n) if matches!(n.value(), Some(Value::Integer(_) | Value::Float(_))) => {
                DVec3::splat(self.num(n, &t.child("scale"))?)
            }
            Some(n) => {
                if n.value().and_then(Value::as_array).is_none() {
                    return Err(self.wrong_type(
                        n,
                        &t.child("scale"),
                        "a number or an array of 3 numbers",
                    ));
                }
                self.vec3(n, &t.child("scale"))?
            }
        };
        if let Some(i) = scale.to_array().iter().position(|s| *s == 0.0) {
            return Err(self
                .err(
                    t.get("scale").and_then(|n| n.span()),
                    &t.child("scale"),
                    format!("scale is zero along {}", ["x", "y", "z"][i]),
                )
                .with_hint("scale factors must be non-zero"));
        }
        let rotate = self.opt_vec3(t, "rotate")?.unwrap_or(DVec3::ZERO);
        let translate = self.opt_vec3(t, "translate")?.unwrap_or(DVec3::ZERO);
        let m = affine_from_srt(scale, rotate, translate);
        match affine_inverse(&m) {
            Some(inv) if inv.is_finite() => Ok(m),
            _ => Err(self.err(
                t.span.clone(),
                &t.path,
                "the transform is not invertible (scale too small or too large)",
            )),
        }
    }

    fn object(&mut self, t: &Tab<'a>) -> R<(Object, Option<tracks::MorphSpec<'a>>)> {
        self.check_keys(
            t,
            &[
                "name",
                "color",
                "base",
                "transform",
                "perturbation",
                "morph",
                "offset",
            ],
        )?;
        let name = match t.get("name") {
            None => None,
            Some(n) => {
                let s = self.string(n, &t.child("name"))?;
                if !is_valid_name(s) {
                    return Err(self
                        .err(n.span(), &t.child("name"), format!("invalid object name `{s}`"))
                        .with_hint("names are one or more letters, digits or `_`, so that `combine` can use them"));
                }
                Some(s.to_string())
            }
        };
        let color = self.color(t, "color")?;
        if t.get("morph").is_some() {
            let spec = self.morph_spec(t, color.is_some())?;
            let color = color.unwrap_or(DEFAULT_COLOR);
            return Ok((
                Object {
                    name,
                    color,
                    form: FreeForm::default(),
                },
                Some(spec),
            ));
        }
        let color = color.unwrap_or(DEFAULT_COLOR);
        let base_n = t
            .get("base")
            .ok_or_else(|| self.missing(t, "base", "every object needs a base quadric").with_hint(
                "base = \"0.64 - x^2 - y^2 - z^2\" or base = { sphere = { center = [0, 0, 0], radius = 0.8 } }",
            ))?;
        let base = self.quadric(base_n, &t.child("base"), t.key_span("base"))?;
        let mut form = FreeForm::new(base);
        if let Some(ps) = self.tables(t, "perturbation")? {
            for p in &ps {
                if self.perturbations >= MAX_PERTURBATIONS {
                    return Err(self.err(
                        p.span.clone(),
                        &p.path,
                        format!("too many perturbations (at most {MAX_PERTURBATIONS} per scene)"),
                    ));
                }
                self.perturbations += 1;
                self.check_keys(p, &["quadric", "form_factor", "color"])?;
                let qn = p.get("quadric").ok_or_else(|| {
                    self.missing(p, "quadric", "a perturbation needs its quadric Q")
                })?;
                let quadric = self.quadric(qn, &p.child("quadric"), p.key_span("quadric"))?;
                let form_factor =
                    self.req_num(p, "form_factor", "a perturbation needs its form factor f")?;
                if let Some(c) = self.color(p, "color")? {
                    // Perturbations before the first coloured one have the object's colour.
                    let n = form.perturbations.len();
                    form.colors.get_or_insert_with(|| vec![color; n]).push(c);
                } else if let Some(cs) = &mut form.colors {
                    cs.push(color);
                }
                form.perturbations.push(Perturbation {
                    quadric,
                    form_factor,
                });
            }
        }
        if let Some(tt) = self.sub(t, "transform")? {
            let m = self.transform(&tt)?;
            form = form.transformed(&m);
            let finite =
                form.base.is_finite() && form.perturbations.iter().all(|p| p.quadric.is_finite());
            if !finite {
                return Err(self.err(
                    tt.span.clone(),
                    &tt.path,
                    "the transformed quadrics overflow (not finite)",
                ));
            }
        }
        if let Some(c) = self.opt_num(t, "offset")? {
            form = form.offset(c);
        }
        Ok((Object { name, color, form }, None))
    }

    /// The objects, and which of them are only morph sources (not rendered by default).
    fn objects(&mut self, root: &Tab<'a>) -> R<(Vec<Object>, Vec<bool>)> {
        let hint = "add an [[object]] table with a `base`, like base = \"0.64 - x^2 - y^2 - z^2\"";
        let Some(ts) = self.tables(root, "object")? else {
            return Err(self
                .err(None, "", "the scene has no objects")
                .with_hint(hint));
        };
        if ts.is_empty() {
            let n = root.get("object").expect("present");
            return Err(self
                .err(n.span(), "object", "the scene has no objects")
                .with_hint(hint));
        }
        if ts.len() > MAX_OBJECTS {
            return Err(self.err(
                ts[MAX_OBJECTS].span.clone(),
                &ts[MAX_OBJECTS].path,
                format!("too many objects (at most {MAX_OBJECTS})"),
            ));
        }
        let mut out: Vec<Object> = Vec::with_capacity(ts.len());
        let mut morphs = Vec::new();
        for t in &ts {
            let (o, morph) = self.object(t)?;
            morphs.extend(morph.map(|m| (out.len(), m)));
            if let Some(name) = &o.name {
                if let Some(j) = out.iter().position(|p| p.name.as_ref() == Some(name)) {
                    let n = t.get("name").expect("named");
                    return Err(self
                        .err(
                            n.span(),
                            &t.child("name"),
                            format!("duplicate object name `{name}`"),
                        )
                        .with_hint(format!(
                            "object[{j}] is already named `{name}`; names must be unique"
                        )));
                }
            }
            out.push(o);
        }
        let sources = self.resolve_morphs(&mut out, morphs)?;
        Ok((out, sources))
    }

    fn scene_table(
        &self,
        root: &Tab<'a>,
        objects: &[Object],
    ) -> R<(Option<crate::model::Csg>, Option<Aabb>)> {
        let Some(t) = self.sub(root, "scene")? else {
            return Ok((None, None));
        };
        self.check_keys(&t, &["combine", "bounds", "clip"])?;
        let combine = match t.get("combine") {
            None => None,
            Some(n) => {
                let s = self.string(n, &t.child("combine"))?;
                let names: Vec<Option<String>> = objects.iter().map(|o| o.name.clone()).collect();
                Some(parse_combine(s, &names).map_err(|e| {
                    let lists_names = e.message.contains("valid names") || e.message.contains("no object has");
                    let err = self.expr_err(n, &t.child("combine"), e);
                    if lists_names {
                        err
                    } else {
                        err.with_hint("object names with | (union), & (intersection), - (difference) and parentheses")
                    }
                })?)
            }
        };
        let bounds = match t.get("bounds") {
            None => None,
            Some(n) => {
                let path = t.child("bounds");
                let shape = "bounds = [[xmin, ymin, zmin], [xmax, ymax, zmax]]";
                let a = n
                    .array()
                    .filter(|_| n.value().is_some())
                    .ok_or_else(|| self.wrong_type(n, &path, &format!("two corners: {shape}")))?;
                if a.len() != 2 {
                    return Err(self.err(
                        n.span(),
                        &path,
                        format!(
                            "expected two corners ({shape}), found {} element(s)",
                            a.len()
                        ),
                    ));
                }
                let min = self.vec3(a[0], &format!("{path}[0]"))?;
                let max = self.vec3(a[1], &format!("{path}[1]"))?;
                if let Some(i) = (0..3).find(|&i| min[i] >= max[i]) {
                    return Err(self
                        .err(
                            n.span(),
                            &path,
                            format!(
                                "bounds are empty along {}: min {} >= max {}",
                                ["x", "y", "z"][i],
                                min[i],
                                max[i]
                            ),
                        )
                        .with_hint(format!("{shape} with min < max on every axis")));
                }
                Some(Aabb { min, max })
            }
        };
        Ok((combine, bounds))
    }
}

/// Parse the text of a scene file. `file` names it in messages; `name` becomes the scene's name.
/// Tracks (docs/scene-format.md, "Animation") are evaluated at t = 0.
pub fn parse_scene(text: &str, file: &str, name: &str) -> Result<Scene, SceneError> {
    let doc = ImDocument::parse(text).map_err(|e| toml_error(e, text, file))?;
    Ok(walk(doc.as_table(), text, file, name, 0.0)?.0)
}

/// Parse the text of a scene file that may hold tracks: every track is checked, and the scene
/// at t = 0 built, here; [`AnimatedScene::at`] gives the scene at other times.
pub fn parse_animated(text: &str, file: &str, name: &str) -> Result<AnimatedScene, SceneError> {
    let doc = ImDocument::parse(text.to_string()).map_err(|e| toml_error(e, text, file))?;
    let (first, tracks, duration) = walk(doc.as_table(), doc.raw(), file, name, 0.0)?;
    Ok(AnimatedScene::from_document(
        doc, file, first, tracks, duration,
    ))
}

/// The scene of a document parsed by [`parse_animated`] at time t.
pub(crate) fn scene_at(
    doc: &ImDocument<String>,
    file: &str,
    name: &str,
    time: f64,
) -> Result<Scene, SceneError> {
    Ok(walk(doc.as_table(), doc.raw(), file, name, time)?.0)
}

fn toml_error(e: toml_edit::TomlError, text: &str, file: &str) -> SceneError {
    let msg = e.message().trim().replace('\n', "; ");
    let mut err = SceneError::new(format!("invalid TOML: {msg}")).with_file(file);
    if let Some(s) = e.span() {
        let (l, c) = line_col(text, s.start);
        err = err.at(l, c);
    }
    err
}

/// Walk a parsed document at time `time`: the scene, the number of tracks and their longest
/// duration.
fn walk(
    table: &Table,
    text: &str,
    file: &str,
    name: &str,
    time: f64,
) -> Result<(Scene, usize, f64), SceneError> {
    let mut ctx = Ctx {
        src: text,
        file,
        perturbations: 0,
        time,
        tracks: std::cell::Cell::new(0),
        duration: std::cell::Cell::new(0.0),
    };
    let root = Tab {
        t: table,
        span: None,
        path: String::new(),
    };
    ctx.check_keys(
        &root,
        &["render", "camera", "light", "object", "scene", "molecule"],
    )?;
    let render = ctx.render(&root)?;
    let camera = ctx.camera(&root)?;
    let lights = ctx.lights(&root)?;
    let molecule = ctx.molecule(&root)?;
    let (mut objects, mut sources) = match (&molecule, root.get("object")) {
        (Some(_), None) => (Vec::new(), Vec::new()),
        _ => ctx.objects(&root)?,
    };
    if let Some(m) = molecule {
        ctx.add_molecule(m, &mut objects, &mut sources)?;
    }
    let (mut combine, bounds) = ctx.scene_table(&root, &objects)?;
    if combine.is_none() && sources.contains(&true) {
        // morph sources take no part in the default union
        combine = (0..objects.len())
            .filter(|&i| !sources[i])
            .map(Csg::Object)
            .reduce(|a, b| Csg::Union(Box::new(a), Box::new(b)));
    }
    let clip = ctx.clip(&root)?;
    let mut scene = Scene {
        name: name.to_string(),
        render,
        camera,
        lights,
        objects,
        combine,
        bounds,
    };
    if let Some((clip, path, span)) = clip {
        clip.apply(&mut scene).ok_or_else(|| {
            ctx.err(
                span,
                &path,
                "the clip plane's normal must not be the zero vector",
            )
        })?;
    }
    Ok((scene, ctx.tracks.get(), ctx.duration.get()))
}
