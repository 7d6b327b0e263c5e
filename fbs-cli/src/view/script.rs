//! `fbs view --script FILE`: one command per line, read and checked before the window opens.
//!
//! Commands (SPEC.md section 4): `drag DX DY` (orbit, pixels), `pan DX DY` (pixels), `wheel N`
//! (zoom, wheel steps), `key NAME`, `time T` (seconds), `wait N` (presented frames),
//! `wait-reload`, `screenshot PATH`, `camera PATH`, `status PATH`, `quit`. Blank lines and lines
//! starting with `#` are skipped. A bad line is an input error (exit 2) naming the file and line.

use std::path::{Path, PathBuf};

use crate::textfile::read_bounded;
use crate::CliError;

/// Largest script accepted, in bytes.
pub const MAX_SCRIPT_BYTES: u64 = 16 << 20;
/// Largest `wait N`.
pub const MAX_WAIT_FRAMES: u64 = 1_000_000;
/// Largest magnitude of a `drag`, `pan` or `wheel` argument.
pub const MAX_MOVE: f64 = 1e6;

/// The keys of `key NAME` and of the keyboard (docs/viewer.md).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Key {
    /// `space`: play or pause the animation.
    Space,
    /// `r`: reset the camera to the scene's.
    Reset,
    /// `c`: print the camera as a `[camera]` table.
    PrintCamera,
    /// `p`: switch between the orthographic and the perspective camera.
    Projection,
    /// `b`: the next backend.
    Backend,
    /// `h`: show or hide the overlay.
    Overlay,
    /// `left`: one step back in time (pauses).
    Left,
    /// `right`: one step forward in time (pauses).
    Right,
    /// `escape` or `q`: close the window.
    Quit,
}

impl Key {
    /// Every key name with its key, in the order the docs list them.
    pub const NAMES: &'static [(&'static str, Key)] = &[
        ("space", Key::Space),
        ("r", Key::Reset),
        ("c", Key::PrintCamera),
        ("p", Key::Projection),
        ("b", Key::Backend),
        ("h", Key::Overlay),
        ("left", Key::Left),
        ("right", Key::Right),
        ("escape", Key::Quit),
        ("q", Key::Quit),
    ];

    /// The key of a name (`key NAME`).
    pub fn from_name(name: &str) -> Option<Key> {
        Key::NAMES
            .iter()
            .find(|(n, _)| n.eq_ignore_ascii_case(name))
            .map(|&(_, k)| k)
    }
}

/// One script command.
#[derive(Clone, Debug, PartialEq)]
pub enum Command {
    /// Orbit as a left drag by (dx, dy) pixels.
    Drag(f64, f64),
    /// Pan as a right drag by (dx, dy) pixels.
    Pan(f64, f64),
    /// Zoom by n wheel steps (positive: closer).
    Wheel(f64),
    /// Press a key.
    Key(Key),
    /// Go to time t (pauses).
    Time(f64),
    /// Wait for n more presented frames.
    Wait(u64),
    /// Wait until the scene file changed and was reloaded or refused (10 s at most).
    WaitReload,
    /// Write the current full-resolution frame, without the overlay, as PNG.
    Screenshot(PathBuf),
    /// Write the camera as a `[camera]` table.
    Camera(PathBuf),
    /// Write the status JSON.
    Status(PathBuf),
    /// Close the window.
    Quit,
}

/// A command and its 1-based line.
#[derive(Clone, Debug, PartialEq)]
pub struct Line {
    /// 1-based line number.
    pub line: usize,
    /// The command.
    pub command: Command,
}

/// Read and check a script file.
pub fn load(path: &Path) -> Result<Vec<Line>, CliError> {
    let text = read_bounded(path, MAX_SCRIPT_BYTES, "script")?;
    parse(&text).map_err(|(line, msg)| CliError::input(format!("{}:{line}: {msg}", path.display())))
}

const USAGE: &str = "commands: drag DX DY, pan DX DY, wheel N, key NAME, time T, wait N, \
wait-reload, screenshot PATH, camera PATH, status PATH, quit";

/// Parse a script's text; an error is (line, message).
pub fn parse(text: &str) -> Result<Vec<Line>, (usize, String)> {
    let mut out = Vec::new();
    for (i, raw) in text.lines().enumerate() {
        let line = i + 1;
        let s = raw.trim();
        if s.is_empty() || s.starts_with('#') {
            continue;
        }
        let (word, rest) = s.split_once(char::is_whitespace).unwrap_or((s, ""));
        let rest = rest.trim();
        let args: Vec<&str> = rest.split_whitespace().collect();
        let command = parse_command(word, rest, &args).map_err(|m| (line, m))?;
        out.push(Line { line, command });
    }
    Ok(out)
}

fn parse_command(word: &str, rest: &str, args: &[&str]) -> Result<Command, String> {
    let count = |n: usize, form: &str| {
        if args.len() == n {
            Ok(())
        } else {
            Err(format!(
                "`{word}` takes {n} argument{}: {form}",
                if n == 1 { "" } else { "s" }
            ))
        }
    };
    let num = |s: &str, what: &str| -> Result<f64, String> {
        match s.parse::<f64>() {
            Ok(v) if v.is_finite() && v.abs() <= MAX_MOVE => Ok(v),
            _ => Err(format!(
                "`{word}`: {what} `{s}` is not a finite number of magnitude at most {MAX_MOVE}"
            )),
        }
    };
    let path = |form: &str| -> Result<PathBuf, String> {
        if rest.is_empty() {
            Err(format!("`{word}` takes a path: {form}"))
        } else {
            Ok(PathBuf::from(rest))
        }
    };
    Ok(match word {
        "drag" | "pan" => {
            count(2, &format!("{word} DX DY"))?;
            let (dx, dy) = (num(args[0], "DX")?, num(args[1], "DY")?);
            if word == "drag" {
                Command::Drag(dx, dy)
            } else {
                Command::Pan(dx, dy)
            }
        }
        "wheel" => {
            count(1, "wheel N")?;
            Command::Wheel(num(args[0], "N")?)
        }
        "key" => {
            count(1, "key NAME")?;
            let k = Key::from_name(args[0]).ok_or_else(|| {
                let names: Vec<&str> = Key::NAMES.iter().map(|(n, _)| *n).collect();
                format!("unknown key `{}`; valid: {}", args[0], names.join(", "))
            })?;
            Command::Key(k)
        }
        "time" => {
            count(1, "time T")?;
            match args[0].parse::<f64>() {
                Ok(t) if t.is_finite() => Command::Time(t),
                _ => return Err(format!("`time`: `{}` is not a finite number", args[0])),
            }
        }
        "wait" => {
            count(1, "wait N")?;
            match args[0].parse::<u64>() {
                Ok(n) if n <= MAX_WAIT_FRAMES => Command::Wait(n),
                _ => {
                    return Err(format!(
                        "`wait`: `{}` is not a frame count from 0 to {MAX_WAIT_FRAMES}",
                        args[0]
                    ))
                }
            }
        }
        "wait-reload" => {
            count(0, "wait-reload")?;
            Command::WaitReload
        }
        "screenshot" => Command::Screenshot(path("screenshot PATH")?),
        "camera" => Command::Camera(path("camera PATH")?),
        "status" => Command::Status(path("status PATH")?),
        "quit" => {
            count(0, "quit")?;
            Command::Quit
        }
        other => return Err(format!("unknown command `{other}`; {USAGE}")),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_command_parses() {
        let s = "# orbit\n\ndrag 10 -5\npan 1.5 2\nwheel -3\nkey space\ntime 0.25\nwait 3\n\
                 wait-reload\nscreenshot out dir/a.png\ncamera c.toml\nstatus s.json\nquit\n";
        let l = parse(s).unwrap();
        assert_eq!(l.len(), 11);
        assert_eq!(
            l[0],
            Line {
                line: 3,
                command: Command::Drag(10.0, -5.0)
            }
        );
        assert_eq!(l[4].command, Command::Time(0.25));
        assert_eq!(l[7].command, Command::Screenshot("out dir/a.png".into()));
        assert_eq!(l[10].command, Command::Quit);
    }

    #[test]
    fn bad_lines_name_their_line() {
        for (s, line) in [
            ("wait 1\nfly 3\n", 2),
            ("drag 1\n", 1),
            ("\n\nwheel x\n", 3),
            ("key f13\n", 1),
            ("time nan\n", 1),
            ("wait -1\n", 1),
            ("screenshot\n", 1),
            ("quit now\n", 1),
            ("drag 1e400 0\n", 1),
        ] {
            assert_eq!(parse(s).unwrap_err().0, line, "{s:?}");
        }
    }
}
