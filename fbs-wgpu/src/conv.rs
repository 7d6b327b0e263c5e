//! Glue between `fbs_core::gpu`'s packing and wgpu: error conversion and the adapter's limits.

use fbs_core::gpu::PackError;
use fbs_core::RenderError;

/// A packing error as the `RenderError` the trait reports.
pub(crate) fn pack_error(e: PackError) -> RenderError {
    match e {
        PackError::View(v) => RenderError::View(v),
        PackError::TooManyLights(_)
        | PackError::ProgramTooDeep(_)
        | PackError::TooMany { .. }
        | PackError::NotFinite(_) => RenderError::Limit(e.to_string()),
        PackError::ShortOutput { .. } => RenderError::Backend(e.to_string()),
    }
}

/// Check that a storage buffer of `bytes` bytes can be created and bound on this device.
pub(crate) fn check_storage(
    what: &str,
    bytes: u64,
    limits: &wgpu::Limits,
) -> Result<(), RenderError> {
    let bind = limits.max_storage_buffer_binding_size;
    let buf = limits.max_buffer_size;
    if bytes > bind || bytes > buf {
        return Err(RenderError::Limit(format!(
            "{what} needs {bytes} bytes, but this adapter allows at most {} bytes per storage \
             buffer (max_storage_buffer_binding_size = {bind}, max_buffer_size = {buf})",
            bind.min(buf)
        )));
    }
    Ok(())
}

/// Check the dispatch size for a `width` × `height` image.
pub(crate) fn check_dispatch(gx: u32, gy: u32, limits: &wgpu::Limits) -> Result<(), RenderError> {
    let m = limits.max_compute_workgroups_per_dimension;
    if gx > m || gy > m {
        return Err(RenderError::Limit(format!(
            "the image needs {gx} x {gy} workgroups of {} x {} pixels; this adapter dispatches at \
             most {m} per dimension",
            fbs_core::gpu::WORKGROUP_X,
            fbs_core::gpu::WORKGROUP_Y
        )));
    }
    Ok(())
}

/// Little-endian bytes of words.
pub(crate) fn bytes(words: &[u32]) -> Vec<u8> {
    fbs_core::gpu::pack::words_to_bytes(words)
}
