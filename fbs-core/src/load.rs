//! Scene loading (being written): TOML scene files and built-in scene names.

use crate::model::Scene;

/// An error in a scene file or scene name, located where possible.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{message}")]
pub struct SceneError {
    /// The message.
    pub message: String,
}

/// Load a scene from a path to a `.toml` file or the name of a built-in scene.
pub fn load_scene(arg: &str) -> Result<Scene, SceneError> {
    crate::builtin::by_name(arg).ok_or_else(|| SceneError { message: format!("unknown scene `{arg}`") })
}
