//! Live reload: the scene file is watched, and every save is loaded again off the event loop.
//!
//! The directory is watched rather than the file, so that editors that save by writing a new
//! file and renaming it over the old one are seen too. Events are gathered until the file has
//! been quiet for [`SETTLE`], so that a save written in several steps is read once, whole. A save
//! that leaves the text as it was is not reported.

use std::path::{Path, PathBuf};
use std::sync::mpsc;
use std::time::Duration;

use fbs_core::AnimatedScene;
use notify::{EventKind, RecursiveMode, Watcher as _};

/// How long the file must stay unchanged before it is read.
pub const SETTLE: Duration = Duration::from_millis(60);

/// The outcome of reading a saved scene file.
pub enum Reload {
    /// The new scene.
    Loaded(AnimatedScene),
    /// Why the save was refused (file, line and column where known).
    Refused(String),
}

/// Watches one scene file while it lives.
pub struct Watch {
    _watcher: notify::RecommendedWatcher,
}

/// Load a scene file and check that it renders at t = 0 (lowering and limits), as
/// `fbs render` would before its first frame.
pub fn load(path: &Path) -> Reload {
    let arg = path.to_string_lossy();
    let checked = fbs_core::load_animated(&arg)
        .map_err(|e| e.to_string())
        .and_then(|a| {
            let s = a.at(0.0).map_err(|e| e.to_string())?;
            fbs_core::FlatScene::lower(&s).map_err(|e| e.to_string())?;
            Ok(a)
        });
    match checked {
        Ok(a) => Reload::Loaded(a),
        Err(e) => Reload::Refused(e),
    }
}

/// The file's bytes to compare saves with; `None` for what is not a regular file of at most
/// the scene size limit (the loader then says what is wrong with it).
fn snapshot(path: &Path) -> Option<Vec<u8>> {
    let limit = fbs_core::load::MAX_FILE_BYTES as u64;
    fbs_core::load::read_file_bytes(path, "scene file", limit).ok()
}

/// Watch `path`; `deliver` gets every reload, on the watcher's thread.
pub fn watch(path: &Path, deliver: impl Fn(Reload) + Send + 'static) -> Result<Watch, String> {
    let file = path.to_path_buf();
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    };
    let name = path.file_name().map(|n| n.to_os_string());
    let (tx, rx) = mpsc::channel::<()>();
    let mut watcher = notify::recommended_watcher(move |ev: notify::Result<notify::Event>| {
        let Ok(ev) = ev else { return };
        if matches!(ev.kind, EventKind::Access(_)) {
            return;
        }
        if ev.paths.iter().any(|p| p.file_name() == name.as_deref()) {
            let _ = tx.send(());
        }
    })
    .map_err(|e| format!("cannot watch {}: {e}", path.display()))?;
    watcher
        .watch(&dir, RecursiveMode::NonRecursive)
        .map_err(|e| format!("cannot watch {}: {e}", dir.display()))?;
    let mut last = snapshot(&file);
    std::thread::Builder::new()
        .name("fbs-view-reload".into())
        .spawn(move || {
            // Ends when the watcher, and so the sender, is dropped.
            while rx.recv().is_ok() {
                while rx.recv_timeout(SETTLE).is_ok() {}
                let now = snapshot(&file);
                if now.is_some() && now == last {
                    continue;
                }
                last = now;
                deliver(load(&file));
            }
        })
        .map_err(|e| format!("cannot start the reload thread: {e}"))?;
    Ok(Watch { _watcher: watcher })
}
