//! Users' own scene files as benchmark points (`fbs-bench scaling --scenes a.toml,b.toml`,
//! `fbs-bench accuracy --scenes sphere,my.toml`), structure files (`1tii.pdb`) among them.
//!
//! A file is one scene, loaded as `fbs render` loads it ([`fbs_core::load_scene`]) and
//! named by its file stem; it is rendered with its own camera (orthographic or perspective)
//! and its own depth precision, at the run's image size. Built-in scenes keep the default view
//! ([`View::new`]), which is what their `[render]` and camera are. A file that does not load,
//! lower, or pass the limits of `fbs render` is bad input (exit 2), reported before anything
//! is timed.

use std::path::{Path, PathBuf};

use fbs_core::{FlatScene, Scene, View};

use crate::BenchError;

/// Whether a `--scenes` entry names a scene file rather than a built-in: it ends in `.toml`
/// or in a structure file's extension (`.pdb`, `.cif`, ...), or is a path to an existing file.
pub fn is_file(entry: &str) -> bool {
    entry.ends_with(".toml")
        || fbs_core::molecule::Format::of_path(entry).is_some()
        || Path::new(entry).is_file()
}

/// A scene file, loaded and checked.
#[derive(Clone, Debug)]
pub struct SceneFile {
    /// The file as given.
    pub path: PathBuf,
    /// The scene (named by the file stem).
    pub scene: Scene,
    /// Its flat form.
    pub flat: FlatScene,
}

impl SceneFile {
    /// Load `path` and check it renders at `width` x `height` (camera, bounds, limits).
    pub fn load(path: &Path, width: u32, height: u32) -> Result<SceneFile, BenchError> {
        let scene = fbs_core::load_scene(&path.to_string_lossy())
            .map_err(|e| BenchError::Usage(e.to_string()))?;
        let in_file =
            |e: &dyn std::fmt::Display| BenchError::Usage(format!("{}: {e}", path.display()));
        let flat = FlatScene::lower(&scene).map_err(|e| in_file(&e))?;
        let view = view_of(&scene, width, height);
        fbs_core::RayGen::new(&view.camera, width, height, scene.bounds)
            .map_err(|e| in_file(&e))?;
        fbs_core::limits::check(&flat, &view).map_err(|e| in_file(&e))?;
        Ok(SceneFile {
            path: path.to_path_buf(),
            scene,
            flat,
        })
    }

    /// The scene's name: the file stem.
    pub fn name(&self) -> &str {
        &self.scene.name
    }

    /// The view it is rendered with at `width` x `height`.
    pub fn view(&self, width: u32, height: u32) -> View {
        view_of(&self.scene, width, height)
    }
}

/// The view of a scene file: its camera and depth precision at the run's size.
pub fn view_of(scene: &Scene, width: u32, height: u32) -> View {
    View {
        camera: scene.camera,
        epsilon: scene.render.epsilon,
        ..View::new(width, height)
    }
}

/// The family of a scene file's row in `scaling.csv`: its name without a trailing `-N`
/// (`persp-16` is of family `persp`, like `paper-16` of `paper`), so that the ratios to N = 0
/// pair `persp-16` with `persp-0`; the whole name where it has no such tail.
pub fn family(name: &str) -> String {
    match name.rsplit_once('-') {
        Some((head, n))
            if !head.is_empty() && !n.is_empty() && n.bytes().all(|b| b.is_ascii_digit()) =>
        {
            head.to_string()
        }
        _ => name.to_string(),
    }
}

/// Load every file of `entries` that [`is_file`], checking that no two share a name with each
/// other or with `builtins`.
pub fn load_all(
    entries: &[String],
    builtins: &[String],
    width: u32,
    height: u32,
) -> Result<Vec<SceneFile>, BenchError> {
    let mut out: Vec<SceneFile> = Vec::new();
    for e in entries.iter().filter(|e| is_file(e)) {
        let f = SceneFile::load(Path::new(e), width, height)?;
        if let Some(other) = out.iter().find(|o| o.name() == f.name()) {
            return Err(BenchError::Usage(format!(
                "{} and {} are both scene `{}` (a file is named by its stem): rename one",
                other.path.display(),
                f.path.display(),
                f.name()
            )));
        }
        if builtins.iter().any(|b| b == f.name()) {
            return Err(BenchError::Usage(format!(
                "{} is named `{}` like a built-in scene of the run: rename it",
                f.path.display(),
                f.name()
            )));
        }
        out.push(f);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn families() {
        assert_eq!(family("persp-16"), "persp");
        assert_eq!(family("csg-hole"), "csg-hole");
        assert_eq!(family("my-scene-0"), "my-scene");
        assert_eq!(family("blob"), "blob");
        assert_eq!(family("-4"), "-4");
    }

    #[test]
    fn builtins_have_the_default_view() {
        for name in ["sphere", "paper-16", "bumps-4"] {
            let s = fbs_core::builtin::by_name(name).unwrap();
            assert_eq!(view_of(&s, 64, 48), View::new(64, 48), "{name}");
        }
    }
}
