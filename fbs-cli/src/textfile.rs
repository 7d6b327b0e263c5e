//! Reading small text files given on the command line (`--camera`, `--script`) through
//! [`fbs_core::load::read_text_file`]: regular files only, at most a limit, so that a FIFO,
//! `/dev/zero` or a huge file is an error (exit 2), never a hang or an exhausted memory.

use std::path::Path;

use crate::CliError;

/// Read `path` as UTF-8 text of at most `limit` bytes. `what` names the file in messages
/// ("camera file", "script"). Missing, unreadable, non-regular, oversized or non-UTF-8 files
/// are input errors (exit 2).
pub fn read_bounded(path: &Path, limit: u64, what: &str) -> Result<String, CliError> {
    fbs_core::load::read_text_file(path, what, limit).map_err(CliError::input)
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
