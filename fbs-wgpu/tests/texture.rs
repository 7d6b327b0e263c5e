//! Frames that stay on the device: `WgpuCaster::on_device` on a device opened here, and
//! `render_to_texture` giving, in the texture, exactly the bytes `render` reads back, with the
//! same counters, at widths whose rows are and are not a multiple of 256 bytes. Needs an
//! adapter (lavapipe will do): without one these tests fail, they do not skip.

use fbs_core::{builtin, FlatScene, RayCaster, View};
use fbs_wgpu::WgpuCaster;

fn open() -> (wgpu::Device, wgpu::Queue, wgpu::AdapterInfo) {
    let instance =
        wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle().with_env());
    let adapter = pollster::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions {
        power_preference: wgpu::PowerPreference::HighPerformance,
        force_fallback_adapter: false,
        compatible_surface: None,
        apply_limit_buckets: false,
    }))
    .expect("an adapter (install Mesa's lavapipe)");
    let mut required_features = wgpu::Features::empty();
    if adapter.features().contains(wgpu::Features::TIMESTAMP_QUERY) {
        required_features |= wgpu::Features::TIMESTAMP_QUERY;
    }
    let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
        label: Some("test device"),
        required_features,
        required_limits: adapter.limits(),
        ..Default::default()
    }))
    .expect("a device");
    (device, queue, adapter.get_info())
}

fn target(device: &wgpu::Device, w: u32, h: u32) -> wgpu::Texture {
    device.create_texture(&wgpu::TextureDescriptor {
        label: Some("target"),
        size: wgpu::Extent3d {
            width: w,
            height: h,
            depth_or_array_layers: 1,
        },
        mip_level_count: 1,
        sample_count: 1,
        dimension: wgpu::TextureDimension::D2,
        format: wgpu::TextureFormat::Rgba8Unorm,
        usage: wgpu::TextureUsages::COPY_DST | wgpu::TextureUsages::COPY_SRC,
        view_formats: &[],
    })
}

/// The texture's texels, row by row (through a buffer with rows padded to 256 bytes).
fn read(device: &wgpu::Device, queue: &wgpu::Queue, t: &wgpu::Texture) -> Vec<[u8; 4]> {
    let (w, h) = (t.width(), t.height());
    let pitch = (4 * w).next_multiple_of(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT);
    let buf = device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("read"),
        size: pitch as u64 * h as u64,
        usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
        mapped_at_creation: false,
    });
    let mut enc = device.create_command_encoder(&Default::default());
    enc.copy_texture_to_buffer(
        t.as_image_copy(),
        wgpu::TexelCopyBufferInfo {
            buffer: &buf,
            layout: wgpu::TexelCopyBufferLayout {
                offset: 0,
                bytes_per_row: Some(pitch),
                rows_per_image: None,
            },
        },
        t.size(),
    );
    queue.submit([enc.finish()]);
    buf.map_async(wgpu::MapMode::Read, .., |r| r.expect("mapped"));
    device
        .poll(wgpu::PollType::wait_indefinitely())
        .expect("polled");
    let v = buf.slice(..).get_mapped_range().expect("mapped range");
    v.chunks(pitch as usize)
        .flat_map(|row| row[..4 * w as usize].chunks_exact(4))
        .map(|c| [c[0], c[1], c[2], c[3]])
        .collect()
}

#[test]
fn the_texture_holds_the_frame_render_reads_back() {
    let (device, queue, info) = open();
    let mut caster = WgpuCaster::on_device(device.clone(), queue.clone(), info).unwrap();
    let scene = FlatScene::lower(&builtin::paper(16)).unwrap();
    // 64 pixels a row: one copy; 100 and 37: a copy a row.
    for (w, h) in [(64, 40), (100, 37), (37, 100)] {
        let view = View::new(w, h);
        let t = target(&device, w, h);
        let stats = caster.render_to_texture(&scene, &view, &t).unwrap();
        let frame = caster.render(&scene, &view).unwrap();
        let texels = read(&device, &queue, &t);
        let differ = texels
            .iter()
            .zip(&frame.rgba)
            .filter(|(a, b)| a != b)
            .count();
        assert_eq!(texels.len(), frame.rgba.len());
        assert_eq!(
            differ, 0,
            "{w}x{h}: {differ} texels differ from render's pixels"
        );
        assert!(frame.stats.hit_pixels > 0, "{w}x{h}: nothing hit");
        assert_eq!(stats.hit_pixels, frame.stats.hit_pixels, "{w}x{h}");
        assert_eq!(stats.cell_tests, frame.stats.cell_tests, "{w}x{h}");
        assert_eq!(
            stats.terms_evaluated, frame.stats.terms_evaluated,
            "{w}x{h}"
        );
        assert!(stats.frame_ms > 0.0);
        // render still reads depth and normals back after a frame that stayed on the device.
        assert_eq!(frame.depth.len(), (w * h) as usize);
    }
}

#[test]
fn a_target_that_does_not_fit_the_view_is_an_error() {
    let (device, queue, info) = open();
    let mut caster = WgpuCaster::on_device(device.clone(), queue, info).unwrap();
    let scene = FlatScene::lower(&builtin::sphere()).unwrap();
    let e = caster
        .render_to_texture(&scene, &View::new(32, 32), &target(&device, 32, 31))
        .unwrap_err()
        .to_string();
    assert!(e.contains("32x31x1"), "{e}");
    let wrong = device.create_texture(&wgpu::TextureDescriptor {
        label: Some("sampled only"),
        size: wgpu::Extent3d {
            width: 8,
            height: 8,
            depth_or_array_layers: 1,
        },
        mip_level_count: 1,
        sample_count: 1,
        dimension: wgpu::TextureDimension::D2,
        format: wgpu::TextureFormat::Rgba8Unorm,
        usage: wgpu::TextureUsages::TEXTURE_BINDING,
        view_formats: &[],
    });
    let e = caster
        .render_to_texture(&scene, &View::new(8, 8), &wrong)
        .unwrap_err()
        .to_string();
    assert!(e.contains("COPY_DST"), "{e}");
    // The caster still renders.
    let t = target(&device, 8, 8);
    caster
        .render_to_texture(&scene, &View::new(8, 8), &t)
        .unwrap();
}
