//! Reading text inputs (scene files, camera files, scripts) with a bound, from regular files
//! only.
//!
//! A path given by a user may name a FIFO, a device such as `/dev/zero`, a directory, or a
//! symbolic link to any of them. Opening a FIFO for reading blocks until a writer appears, and
//! reading `/dev/zero` never ends; a size check made with `stat` before opening does not help,
//! because the path can be replaced between the check and the open. So the file is opened
//! without blocking (`O_NONBLOCK`, which changes nothing for regular files), its type is checked
//! with `fstat` on the opened descriptor, and at most `max_bytes + 1` bytes are read whatever
//! the file says its size is.

use std::fs::File;
use std::io::Read as _;
use std::path::Path;

/// Why a text input could not be read. Each message names the file and what it was for.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ReadError {
    /// The path does not exist (or is a dangling symbolic link).
    #[error("{path}: no such {what}")]
    NotFound {
        /// The path, as given.
        path: String,
        /// What the file is for ("scene file", "camera file", "script").
        what: String,
    },
    /// The path exists but is not a regular file.
    #[error("{path}: the {what} is {kind}, not a regular file")]
    NotRegular {
        /// The path, as given.
        path: String,
        /// What the file is for.
        what: String,
        /// What it is instead: "a directory", "a FIFO (named pipe)", "a character device", ...
        kind: &'static str,
    },
    /// The file holds more than the limit.
    #[error("{path}: the {what} is too large: more than {max_bytes} bytes (at most {max_bytes})")]
    TooLarge {
        /// The path, as given.
        path: String,
        /// What the file is for.
        what: String,
        /// The limit.
        max_bytes: u64,
    },
    /// The bytes are not UTF-8.
    #[error("{path}:{line}:{column}: the {what} is not valid UTF-8 text")]
    NotUtf8 {
        /// The path, as given.
        path: String,
        /// What the file is for.
        what: String,
        /// 1-based line of the first invalid byte.
        line: usize,
        /// 1-based column (in characters) of the first invalid byte.
        column: usize,
    },
    /// Opening or reading failed (permissions, I/O errors).
    #[error("{path}: cannot read the {what}: {reason}")]
    Io {
        /// The path, as given.
        path: String,
        /// What the file is for.
        what: String,
        /// What the operating system said.
        reason: String,
    },
}

/// The kind of a file that is not a regular file, for messages.
fn kind_of(t: std::fs::FileType) -> &'static str {
    #[cfg(unix)]
    {
        use std::os::unix::fs::FileTypeExt as _;
        if t.is_fifo() {
            return "a FIFO (named pipe)";
        }
        if t.is_char_device() {
            return "a character device";
        }
        if t.is_block_device() {
            return "a block device";
        }
        if t.is_socket() {
            return "a socket";
        }
    }
    if t.is_dir() {
        "a directory"
    } else if t.is_symlink() {
        "a symbolic link"
    } else {
        "not a plain file"
    }
}

/// Open `path` for reading without blocking, following symbolic links.
fn open_nonblocking(path: &Path) -> std::io::Result<File> {
    let mut o = std::fs::OpenOptions::new();
    o.read(true);
    #[cfg(unix)]
    {
        use std::os::unix::fs::OpenOptionsExt as _;
        o.custom_flags(libc::O_NONBLOCK);
    }
    o.open(path)
}

/// The bytes of the regular file `path`, at most `max_bytes` of them. `what` names the file in
/// messages. A missing file, anything that is not a regular file (checked on the opened file),
/// and a file of more than `max_bytes` bytes are errors; nothing beyond `max_bytes + 1` bytes is
/// ever read.
pub fn read_file_bytes(path: &Path, what: &str, max_bytes: u64) -> Result<Vec<u8>, ReadError> {
    let shown = path.display().to_string();
    let io = |e: std::io::Error| {
        if e.kind() == std::io::ErrorKind::NotFound {
            ReadError::NotFound {
                path: shown.clone(),
                what: what.into(),
            }
        } else {
            ReadError::Io {
                path: shown.clone(),
                what: what.into(),
                reason: e.to_string(),
            }
        }
    };
    let file = open_nonblocking(path).map_err(io)?;
    // fstat on the descriptor: the type of what was opened, not of what the path names now
    let meta = file.metadata().map_err(io)?;
    if !meta.file_type().is_file() {
        return Err(ReadError::NotRegular {
            path: shown,
            what: what.into(),
            kind: kind_of(meta.file_type()),
        });
    }
    // refused before reading when the file says it is too large; the bounded read below
    // catches files that grow or report no size
    if meta.len() > max_bytes {
        return Err(ReadError::TooLarge {
            path: shown,
            what: what.into(),
            max_bytes,
        });
    }
    let mut bytes = Vec::with_capacity(meta.len().min(max_bytes.saturating_add(1)) as usize);
    file.take(max_bytes.saturating_add(1))
        .read_to_end(&mut bytes)
        .map_err(io)?;
    if bytes.len() as u64 > max_bytes {
        return Err(ReadError::TooLarge {
            path: shown,
            what: what.into(),
            max_bytes,
        });
    }
    Ok(bytes)
}

/// The text of the regular file `path`, at most `max_bytes` bytes of UTF-8 (as
/// [`read_file_bytes`], and then [`ReadError::NotUtf8`] locating the first invalid byte).
pub fn read_text_file(path: &Path, what: &str, max_bytes: u64) -> Result<String, ReadError> {
    let bytes = read_file_bytes(path, what, max_bytes)?;
    String::from_utf8(bytes).map_err(|e| {
        let good = e.utf8_error().valid_up_to();
        let prefix = std::str::from_utf8(&e.as_bytes()[..good]).unwrap_or("");
        let (line, column) = super::scene::line_col(prefix, good);
        ReadError::NotUtf8 {
            path: path.display().to_string(),
            what: what.into(),
            line,
            column,
        }
    })
}
