//! Output files: PNG images, and depth and normals as NumPy `.npy` arrays or OpenEXR float
//! images (the format chosen by the file's extension, [`FloatFormat`]), each written beside the
//! target and renamed so that no file is ever left half-written.
//!
//! Pictures are encoded by the `image` crate (PNG) and the `exr` crate (OpenEXR: `image` writes
//! EXR only as RGB or RGBA, and depth is one channel). An `.exr` holds the same `f32` values as
//! the `.npy` of the same frame, bit for bit, NaN on misses included: depth as one `FLOAT`
//! channel `Z` (OpenEXR's name for depth), normals as three `FLOAT` channels `R`, `G`, `B`
//! holding x, y, z; uncompressed, like the `.npy`.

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
    /// Encoder failure.
    #[error("cannot encode {path}: {message}")]
    Encode {
        /// The target path.
        path: PathBuf,
        /// What the encoder said.
        message: String,
    },
    /// A depth or normals file whose extension names no format fbs writes (bad input).
    #[error(
        "{what} {path}: unknown file type {found}; valid: FILE.npy (NumPy) or FILE.exr (OpenEXR)"
    )]
    UnknownFormat {
        /// The path given.
        path: PathBuf,
        /// What the file is for (`--depth`, `--normals`).
        what: String,
        /// The extension found, quoted, or `(no extension)`.
        found: String,
    },
}

/// The file formats of the float outputs (depth, normals).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FloatFormat {
    /// NumPy `.npy` (format 1.0), `<f4`, C order.
    Npy,
    /// OpenEXR, 32-bit float channels.
    Exr,
}

impl FloatFormat {
    /// The format of `path` by its extension (`.npy` or `.exr`, any case); `what` names the
    /// file in the error (`--depth`).
    pub fn of(path: &Path, what: &str) -> Result<FloatFormat, OutputError> {
        let ext = path
            .extension()
            .map(|e| e.to_string_lossy().to_ascii_lowercase());
        match ext.as_deref() {
            Some("npy") => Ok(FloatFormat::Npy),
            Some("exr") => Ok(FloatFormat::Exr),
            other => Err(OutputError::UnknownFormat {
                path: path.to_path_buf(),
                what: what.to_string(),
                found: other.map_or_else(|| "(no extension)".into(), |e| format!("`.{e}`")),
            }),
        }
    }
}

/// Write `bytes` to `path` atomically: a temporary file beside it, flushed, then renamed.
///
/// A target that exists and is not a regular file (`/dev/null`, `/dev/stdout`, a FIFO, or a
/// symbolic link to one of them) is written to directly instead: renaming over it would replace
/// the device or the pipe with a regular file. Such a target is a stream, for which "half
/// written" has no meaning.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), OutputError> {
    let io = |source| OutputError::Io {
        path: path.to_path_buf(),
        source,
    };
    if std::fs::metadata(path).is_ok_and(|m| !m.is_file()) {
        return (|| {
            let mut f = std::fs::OpenOptions::new().write(true).open(path)?;
            f.write_all(bytes)?;
            f.flush()
        })()
        .map_err(io);
    }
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
    let rgb: Vec<u8> = rgba.iter().flat_map(|p| [p[0], p[1], p[2]]).collect();
    encode_png_rgb(width, height, &rgb)
}

/// Encode packed RGB8 pixels (3 bytes a pixel, rows from the top) as an 8-bit sRGB PNG.
pub fn encode_png_rgb(width: u32, height: u32, rgb: &[u8]) -> Result<Vec<u8>, String> {
    use image::ImageEncoder as _;
    let expected = width as u64 * height as u64 * 3;
    if rgb.len() as u64 != expected {
        return Err(format!(
            "{} bytes for a {width}x{height} RGB image (expected {expected})",
            rgb.len()
        ));
    }
    let mut buf = Vec::new();
    image::codecs::png::PngEncoder::new(&mut buf)
        .write_image(rgb, width, height, image::ExtendedColorType::Rgb8)
        .map_err(|e| e.to_string())?;
    Ok(with_srgb_chunk(buf))
}

/// Insert an `sRGB` chunk (rendering intent perceptual) right after the `IHDR` chunk: the
/// pixels are sRGB, and `image`'s PNG encoder writes no colour-space chunk of its own.
fn with_srgb_chunk(png: Vec<u8>) -> Vec<u8> {
    // signature (8), then IHDR: length (4), type (4), data (13), CRC (4)
    const AFTER_IHDR: usize = 8 + 4 + 4 + 13 + 4;
    debug_assert_eq!(&png[12..16], b"IHDR");
    let chunk = [b's', b'R', b'G', b'B', 0];
    let mut out = Vec::with_capacity(png.len() + 13);
    out.extend_from_slice(&png[..AFTER_IHDR]);
    out.extend_from_slice(&1u32.to_be_bytes());
    out.extend_from_slice(&chunk);
    out.extend_from_slice(&crc32fast::hash(&chunk).to_be_bytes());
    out.extend_from_slice(&png[AFTER_IHDR..]);
    out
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

/// Encode an OpenEXR image of one layer of `FLOAT` channels, each `(name, samples)` with
/// `width * height` samples in rows from the top, uncompressed scan lines: every OpenEXR
/// reader opens them, and they write as fast as a `.npy`, where the lossless compressions
/// (ZIP, PIZ) would shrink float normals and depths 3-4 times but take many times a frame's
/// render time to write.
pub fn encode_exr_f32(
    width: u32,
    height: u32,
    channels: Vec<(&str, Vec<f32>)>,
) -> Result<Vec<u8>, String> {
    use exr::prelude::*;
    if width == 0 || height == 0 {
        return Err(format!("an OpenEXR image cannot be {width}x{height}"));
    }
    let pixels = width as usize * height as usize;
    if let Some((name, v)) = channels.iter().find(|(_, v)| v.len() != pixels) {
        return Err(format!(
            "channel {name}: {} samples for {width}x{height} pixels",
            v.len()
        ));
    }
    let list: SmallVec<[AnyChannel<FlatSamples>; 4]> = channels
        .into_iter()
        .map(|(name, v)| AnyChannel::new(name, FlatSamples::F32(v)))
        .collect();
    let layer = Layer::new(
        (width as usize, height as usize),
        LayerAttributes::default(),
        Encoding::UNCOMPRESSED,
        AnyChannels::sort(list),
    );
    let mut out = std::io::Cursor::new(Vec::new());
    Image::from_layer(layer)
        .write()
        .to_buffered(&mut out)
        .map_err(|e| e.to_string())?;
    Ok(out.into_inner())
}

fn write_exr(
    path: &Path,
    frame: &Frame,
    channels: Vec<(&str, Vec<f32>)>,
) -> Result<(), OutputError> {
    let bytes = encode_exr_f32(frame.width, frame.height, channels).map_err(|message| {
        OutputError::Encode {
            path: path.to_path_buf(),
            message,
        }
    })?;
    write_atomic(path, &bytes)
}

/// Write the frame's depth as OpenEXR: one `FLOAT` channel `Z`, NaN on misses.
pub fn write_depth_exr(path: &Path, frame: &Frame) -> Result<(), OutputError> {
    write_exr(path, frame, vec![("Z", frame.depth.clone())])
}

/// Write the frame's normals as OpenEXR: `FLOAT` channels `R`, `G`, `B` holding x, y, z, NaN
/// on misses.
pub fn write_normals_exr(path: &Path, frame: &Frame) -> Result<(), OutputError> {
    let axis = |k: usize| frame.normals.iter().map(|n| n[k]).collect::<Vec<f32>>();
    write_exr(
        path,
        frame,
        vec![("R", axis(0)), ("G", axis(1)), ("B", axis(2))],
    )
}

/// Write the frame's depth in the format of the file's extension ([`FloatFormat::of`]).
pub fn write_depth(path: &Path, frame: &Frame) -> Result<(), OutputError> {
    match FloatFormat::of(path, "--depth")? {
        FloatFormat::Npy => write_depth_npy(path, frame),
        FloatFormat::Exr => write_depth_exr(path, frame),
    }
}

/// Write the frame's normals in the format of the file's extension ([`FloatFormat::of`]).
pub fn write_normals(path: &Path, frame: &Frame) -> Result<(), OutputError> {
    match FloatFormat::of(path, "--normals")? {
        FloatFormat::Npy => write_normals_npy(path, frame),
        FloatFormat::Exr => write_normals_exr(path, frame),
    }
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
    fn png_decodes_to_the_pixels_and_says_srgb() {
        let px: Vec<[u8; 4]> = (0..6u8).map(|i| [10 * i, 20 + i, 255 - i, 255]).collect();
        let b = encode_png(3, 2, &px).unwrap();
        assert_eq!(&b[1..4], b"PNG");
        assert_eq!(&b[37..41], b"sRGB");
        let img = image::load_from_memory_with_format(&b, image::ImageFormat::Png)
            .unwrap()
            .into_rgb8();
        assert_eq!(img.dimensions(), (3, 2));
        let want: Vec<u8> = px.iter().flat_map(|p| [p[0], p[1], p[2]]).collect();
        assert_eq!(img.into_raw(), want);
        assert!(encode_png_rgb(3, 2, &[0; 17]).is_err());
    }

    #[test]
    fn float_format_by_extension() {
        assert_eq!(
            FloatFormat::of(Path::new("a/d.npy"), "--depth").unwrap(),
            FloatFormat::Npy
        );
        assert_eq!(
            FloatFormat::of(Path::new("D.EXR"), "--depth").unwrap(),
            FloatFormat::Exr
        );
        for bad in ["d.png", "d", "d.npy.tmp"] {
            let e = FloatFormat::of(Path::new(bad), "--normals").unwrap_err();
            let msg = e.to_string();
            assert!(msg.contains("--normals") && msg.contains(".exr"), "{msg}");
        }
    }
    #[test]
    fn exr_reads_back_bit_for_bit() {
        use exr::prelude::*;
        let (w, h) = (5u32, 3u32);
        let z: Vec<f32> = (0..15)
            .map(|i| {
                if i % 4 == 0 {
                    f32::NAN
                } else {
                    0.1 * i as f32 - 0.7
                }
            })
            .collect();
        let g: Vec<f32> = z.iter().map(|v| -v).collect();
        let bytes = encode_exr_f32(w, h, vec![("Z", z.clone()), ("G", g.clone())]).unwrap();
        let image = read()
            .no_deep_data()
            .largest_resolution_level()
            .all_channels()
            .first_valid_layer()
            .all_attributes()
            .from_buffered(std::io::Cursor::new(bytes))
            .unwrap();
        let layer = &image.layer_data;
        assert_eq!(layer.size, Vec2(5, 3));
        let got = |name: &str| -> Vec<u32> {
            let c = layer
                .channel_data
                .list
                .iter()
                .find(|c| c.name == *name)
                .unwrap();
            match &c.sample_data {
                FlatSamples::F32(v) => v.iter().map(|x| x.to_bits()).collect(),
                other => panic!("{name}: not FLOAT: {other:?}"),
            }
        };
        let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<u32>>();
        assert_eq!(got("Z"), bits(&z));
        assert_eq!(got("G"), bits(&g));
        assert!(encode_exr_f32(w, h, vec![("Z", vec![0.0; 14])]).is_err());
    }
}
