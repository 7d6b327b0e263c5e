//! Glue between `fbs_core::gpu`'s plan and wgpu: the adapter's limits as plain numbers.

use fbs_core::gpu::plan::Limits;

/// The adapter's limits that a frame is checked against ([`fbs_core::gpu::plan::FramePlan::check`]).
pub(crate) fn limits(l: &wgpu::Limits) -> Limits {
    let bind = l.max_storage_buffer_binding_size;
    let buf = l.max_buffer_size;
    let groups = l.max_compute_workgroups_per_dimension;
    Limits {
        device: "adapter",
        max_storage: bind.min(buf),
        storage_names: format!("max_storage_buffer_binding_size = {bind}, max_buffer_size = {buf}"),
        max_uniform: l.max_uniform_buffer_binding_size.min(buf),
        uniform_name: "max_uniform_buffer_binding_size",
        max_groups: [groups, groups],
        groups_name: "max_compute_workgroups_per_dimension",
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_adapter_limits_name_wgpu_fields() {
        let l = wgpu::Limits {
            max_storage_buffer_binding_size: 1 << 27,
            max_buffer_size: 1 << 28,
            ..wgpu::Limits::default()
        };
        let n = limits(&l);
        assert_eq!(n.max_storage, 1 << 27);
        let m = n
            .check_storage("the image", 1 << 29)
            .unwrap_err()
            .to_string();
        assert!(
            m.contains("this adapter allows at most 134217728 bytes")
                && m.contains("max_buffer_size = 268435456"),
            "{m}"
        );
        let m = n
            .check_dispatch([70000, 1], [8, 8])
            .unwrap_err()
            .to_string();
        assert!(m.contains("max_compute_workgroups_per_dimension"), "{m}");
    }
}
