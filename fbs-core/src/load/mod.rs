//! Scene loading: TOML scene files (see `docs/scene-format.md`) and built-in scene names.
//!
//! - [`load_scene`] takes the CLI's SCENE argument: a path to a `.toml` file or a built-in name.
//! - [`parse_scene`] parses the text of a scene file.
//! - [`load_animated`] and [`parse_animated`] do the same for scenes that change with time
//!   (tracks, docs/scene-format.md "Animation"), giving an [`AnimatedScene`]; [`load_scene`]
//!   and [`parse_scene`] give such a scene at t = 0.
//! - [`parse_quadric_expr`] expands a polynomial expression into a [`Quadric`](crate::Quadric).
//! - [`parse_combine`] parses a `combine` set-operation expression.
//!
//! Every error is a [`SceneError`] naming the file, line and column, the key (a dotted path such
//! as `object[2].perturbation[0].form_factor`, indices from 0) and what would be valid.

#![allow(clippy::result_large_err)] // SceneError's public fields are the contract; errors are cold

mod combine;
mod expr;
mod file;
mod scene;

use std::fmt::Write as _;
use std::path::Path;

pub use combine::{is_valid_name, parse_combine, MAX_CSG_DEPTH};
pub use expr::{
    parse_quadric_expr, ExprError, MAX_EXPONENT, MAX_EXPR_LEN, MAX_INTERMEDIATE_DEGREE, MAX_NESTING,
};
pub use file::{read_file_bytes, read_text_file, ReadError};
pub(crate) use scene::scene_at;
pub use scene::{
    parse_animated, parse_scene, MAX_EPSILON, MAX_FILE_BYTES, MAX_IMAGE_SIDE, MAX_OBJECTS,
    MAX_PERTURBATIONS,
};

use crate::anim::AnimatedScene;
use crate::model::Scene;

/// An error in a scene file or scene name, located where possible.
///
/// Displays as `FILE:LINE:COL: at `KEY`: MESSAGE (HINT)`, leaving out the parts that are absent
/// (no leading `error:`; the CLI adds it).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{}", display(.file, .line, .column, .key, .message, .hint))]
pub struct SceneError {
    /// The scene file, as given.
    pub file: Option<String>,
    /// 1-based line.
    pub line: Option<usize>,
    /// 1-based column (in characters).
    pub column: Option<usize>,
    /// The offending key, a dotted path like `object[2].perturbation[0].form_factor`.
    pub key: Option<String>,
    /// What went wrong.
    pub message: String,
    /// What would be valid.
    pub hint: Option<String>,
}

fn display(
    file: &Option<String>,
    line: &Option<usize>,
    column: &Option<usize>,
    key: &Option<String>,
    message: &str,
    hint: &Option<String>,
) -> String {
    let mut s = String::new();
    let mut loc = Vec::new();
    if let Some(f) = file {
        loc.push(f.clone());
    }
    if let Some(l) = line {
        loc.push(l.to_string());
        if let Some(c) = column {
            loc.push(c.to_string());
        }
    }
    if !loc.is_empty() {
        let _ = write!(s, "{}: ", loc.join(":"));
    }
    if let Some(k) = key {
        let _ = write!(s, "at `{k}`: ");
    }
    s.push_str(message);
    if let Some(h) = hint {
        let _ = write!(s, " ({h})");
    }
    s
}

impl SceneError {
    /// An error with only a message (no file, location, key or hint).
    pub fn new(message: impl Into<String>) -> Self {
        SceneError {
            file: None,
            line: None,
            column: None,
            key: None,
            message: message.into(),
            hint: None,
        }
    }

    /// The same error, naming a file.
    pub fn with_file(mut self, file: impl Into<String>) -> Self {
        self.file = Some(file.into());
        self
    }

    /// The same error, at a 1-based line and column.
    pub fn at(mut self, line: usize, column: usize) -> Self {
        self.line = Some(line);
        self.column = Some(column);
        self
    }

    /// The same error, naming the offending key.
    pub fn with_key(mut self, key: impl Into<String>) -> Self {
        self.key = Some(key.into());
        self
    }

    /// The same error, saying what would be valid.
    pub fn with_hint(mut self, hint: impl Into<String>) -> Self {
        self.hint = Some(hint.into());
        self
    }
}

/// The built-in scenes, for messages: `sphere, paper-N, bumps-N`.
fn builtin_names() -> String {
    crate::builtin::LIST
        .iter()
        .map(|(n, _)| *n)
        .collect::<Vec<_>>()
        .join(", ")
}

/// Load a scene from the CLI's SCENE argument: a path to an existing file, or any path ending
/// in `.toml`, is read as a scene file (the scene is named after the file stem); anything else
/// is looked up among the built-in scenes (`sphere`, `paper-N`, `bumps-N`).
pub fn load_scene(arg: &str) -> Result<Scene, SceneError> {
    let path = Path::new(arg);
    if path.is_file() || arg.ends_with(".toml") {
        return load_scene_file(path);
    }
    if let Some(s) = crate::builtin::by_name(arg) {
        return Ok(s);
    }
    Err(unknown_scene(arg))
}

/// Load a scene that may change with time from the CLI's SCENE argument (as [`load_scene`]);
/// built-in scenes are static.
pub fn load_animated(arg: &str) -> Result<AnimatedScene, SceneError> {
    let path = Path::new(arg);
    if path.is_file() || arg.ends_with(".toml") {
        let (text, file, name) = read_scene_file(path)?;
        return parse_animated(&text, &file, &name);
    }
    if let Some(s) = crate::builtin::by_name(arg) {
        return Ok(AnimatedScene::from_scene(s));
    }
    Err(unknown_scene(arg))
}

fn unknown_scene(arg: &str) -> SceneError {
    let hint = crate::builtin::family_hint(arg).unwrap_or_else(|| {
        format!(
            "SCENE is a path to a .toml file or a built-in scene: {} (N from 0 to {})",
            builtin_names(),
            crate::builtin::MAX_N
        )
    });
    let message = if arg.contains('/') || arg.contains('\\') || arg.contains('.') {
        format!("unknown scene `{arg}`: no such file, and not a built-in scene")
    } else {
        format!("unknown scene `{arg}`")
    };
    SceneError::new(message).with_hint(hint)
}

/// Read and parse a scene file (the scene is named after the file stem).
pub fn load_scene_file(path: &Path) -> Result<Scene, SceneError> {
    let (text, file, name) = read_scene_file(path)?;
    parse_scene(&text, &file, &name)
}

/// The text of a scene file, the file as named in messages, and the scene name (the stem).
fn read_scene_file(path: &Path) -> Result<(String, String, String), SceneError> {
    let file = path.display().to_string();
    let fail = |m: String| SceneError::new(m).with_file(file.clone());
    let text = read_text_file(path, "scene file", MAX_FILE_BYTES as u64).map_err(|e| match e {
        ReadError::NotFound { .. } => fail("no such scene file".into()).with_hint(
            "SCENE is a path to a .toml file or a built-in scene: sphere, paper-N, bumps-N",
        ),
        ReadError::NotRegular { kind, .. } => {
            fail(format!("the scene file is {kind}, not a regular file"))
        }
        ReadError::TooLarge { max_bytes, .. } => fail(format!(
            "the scene file is too large: more than {max_bytes} bytes (at most {max_bytes})"
        )),
        ReadError::NotUtf8 { line, column, .. } => {
            fail("the scene file is not valid UTF-8".into()).at(line, column)
        }
        ReadError::Io { reason, .. } => fail(format!("cannot read the scene file: {reason}")),
    })?;
    let name = path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .filter(|s| !s.is_empty())
        .unwrap_or_else(|| "scene".into());
    Ok((text, file, name))
}
