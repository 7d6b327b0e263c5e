//! Reading small text files given on the command line (`--camera`, `--script`) with a bound on
//! their size, so that a FIFO, `/dev/zero` or a huge file is an error, never a hang or an
//! exhausted memory.

use std::io::Read as _;
use std::path::Path;

use crate::CliError;

/// Read `path` as UTF-8 text of at most `limit` bytes. `what` names the file in messages
/// ("camera file", "script"). Missing, unreadable, non-regular, oversized or non-UTF-8 files
/// are input errors (exit 2).
pub fn read_bounded(path: &Path, limit: u64, what: &str) -> Result<String, CliError> {
    let shown = path.display();
    let meta = std::fs::metadata(path)
        .map_err(|e| CliError::input(format!("{shown}: cannot read the {what}: {e}")))?;
    if !meta.is_file() {
        return Err(CliError::input(format!(
            "{shown}: the {what} is not a regular file"
        )));
    }
    let file = std::fs::File::open(path)
        .map_err(|e| CliError::input(format!("{shown}: cannot read the {what}: {e}")))?;
    let mut bytes = Vec::new();
    file.take(limit + 1)
        .read_to_end(&mut bytes)
        .map_err(|e| CliError::input(format!("{shown}: cannot read the {what}: {e}")))?;
    if bytes.len() as u64 > limit {
        return Err(CliError::input(format!(
            "{shown}: the {what} is too large (at most {limit} bytes)"
        )));
    }
    String::from_utf8(bytes)
        .map_err(|_| CliError::input(format!("{shown}: the {what} is not valid UTF-8 text")))
}

/// 1-based line and column (in characters) of a byte offset of `text`.
pub fn line_col(text: &str, pos: usize) -> (usize, usize) {
    let mut pos = pos.min(text.len());
    while !text.is_char_boundary(pos) {
        pos -= 1;
    }
    let before = &text[..pos];
    let line = before.matches('\n').count() + 1;
    let start = before.rfind('\n').map_or(0, |i| i + 1);
    (line, before[start..].chars().count() + 1)
}
