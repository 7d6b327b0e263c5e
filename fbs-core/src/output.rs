//! Output files: PNG images and NumPy `.npy` arrays, written beside the target and renamed so
//! that no file is ever left half-written.

use std::io::Write;
use std::path::{Path, PathBuf};

use crate::raycaster::Frame;

/// Errors writing output files.
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    /// I/O failure, with the path.
    #[error("cannot write {path}: {source}")]
    Io {
        /// The target path.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// PNG encoder failure.
    #[error("cannot encode {path}: {message}")]
    Encode {
        /// The target path.
        path: PathBuf,
        /// What the encoder said.
        message: String,
    },
}

/// Write `bytes` to `path` atomically: a temporary file beside it, flushed, then renamed.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), OutputError> {
    let io = |source| OutputError::Io {
        path: path.to_path_buf(),
        source,
    };
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    };
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let tmp = dir.join(format!(".{name}.{}.tmp", std::process::id()));
    let result = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        drop(f);
        std::fs::rename(&tmp, path)
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    } else {
        remove_stale_temps(&dir, &name);
    }
    result.map_err(io)
}

/// Remove the temporary files `.NAME.PID.tmp` of the same target left by runs that were killed
/// before they could rename them (a killed process cannot clean up), after a successful write.
/// Only those whose process no longer exists (no `/proc/PID`) go, never a live run's; where
/// there is no `/proc` nothing is removed.
fn remove_stale_temps(dir: &Path, name: &str) {
    if !Path::new("/proc/self").exists() {
        return;
    }
    let prefix = format!(".{name}.");
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for e in entries.flatten() {
        let file = e.file_name();
        let Some(pid) = file
            .to_str()
            .and_then(|f| f.strip_prefix(&prefix)?.strip_suffix(".tmp"))
        else {
            continue;
        };
        let Ok(pid) = pid.parse::<u32>() else {
            continue;
        };
        if pid != std::process::id() && !Path::new(&format!("/proc/{pid}")).exists() {
            let _ = std::fs::remove_file(e.path());
        }
    }
}

/// Encode RGBA8 pixels as an 8-bit sRGB PNG (RGB, opaque).
pub fn encode_png(width: u32, height: u32, rgba: &[[u8; 4]]) -> Result<Vec<u8>, String> {
    let mut buf = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut buf, width, height);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        enc.set_source_srgb(png::SrgbRenderingIntent::Perceptual);
        let mut w = enc.write_header().map_err(|e| e.to_string())?;
        let rgb: Vec<u8> = rgba.iter().flat_map(|p| [p[0], p[1], p[2]]).collect();
        w.write_image_data(&rgb).map_err(|e| e.to_string())?;
        w.finish().map_err(|e| e.to_string())?;
    }
    Ok(buf)
}

/// Encode a `<f4` C-order NumPy array (format 1.0) of the given shape.
pub fn encode_npy_f32(shape: &[usize], data: &[f32]) -> Vec<u8> {
    let dims: Vec<String> = shape.iter().map(|d| d.to_string()).collect();
    let shape_s = if dims.len() == 1 {
        format!("({},)", dims[0])
    } else {
        format!("({})", dims.join(", "))
    };
    let mut header = format!("{{'descr': '<f4', 'fortran_order': False, 'shape': {shape_s}, }}");
    // magic (6) + version (2) + header length (2) + header + '\n', padded to 64 bytes.
    let total = 10 + header.len() + 1;
    let pad = (64 - total % 64) % 64;
    header.extend(std::iter::repeat_n(' ', pad));
    header.push('\n');
    let mut out = Vec::with_capacity(10 + header.len() + data.len() * 4);
    out.extend_from_slice(b"\x93NUMPY\x01\x00");
    out.extend_from_slice(&(header.len() as u16).to_le_bytes());
    out.extend_from_slice(header.as_bytes());
    for v in data {
        out.extend_from_slice(&v.to_le_bytes());
    }
    out
}

/// Write the frame's image as PNG.
pub fn write_png(path: &Path, frame: &Frame) -> Result<(), OutputError> {
    let bytes = encode_png(frame.width, frame.height, &frame.rgba).map_err(|message| {
        OutputError::Encode {
            path: path.to_path_buf(),
            message,
        }
    })?;
    write_atomic(path, &bytes)
}

/// Write the frame's depth as `.npy`, shape (H, W).
pub fn write_depth_npy(path: &Path, frame: &Frame) -> Result<(), OutputError> {
    let bytes = encode_npy_f32(&[frame.height as usize, frame.width as usize], &frame.depth);
    write_atomic(path, &bytes)
}

/// Write the frame's normals as `.npy`, shape (H, W, 3).
pub fn write_normals_npy(path: &Path, frame: &Frame) -> Result<(), OutputError> {
    let flat: Vec<f32> = frame.normals.iter().flatten().copied().collect();
    let bytes = encode_npy_f32(&[frame.height as usize, frame.width as usize, 3], &flat);
    write_atomic(path, &bytes)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn npy_header_is_aligned() {
        let b = encode_npy_f32(&[3, 2], &[0.0; 6]);
        assert_eq!(&b[..8], b"\x93NUMPY\x01\x00");
        let hl = u16::from_le_bytes([b[8], b[9]]) as usize;
        assert_eq!((10 + hl) % 64, 0);
        assert_eq!(b.len(), 10 + hl + 24);
        let h = std::str::from_utf8(&b[10..10 + hl]).unwrap();
        assert!(h.contains("'shape': (3, 2)") && h.ends_with('\n'));
    }

    #[test]
    fn png_roundtrip_size() {
        let px = vec![[10u8, 20, 30, 255]; 6];
        let b = encode_png(3, 2, &px).unwrap();
        assert_eq!(&b[1..4], b"PNG");
    }
}
