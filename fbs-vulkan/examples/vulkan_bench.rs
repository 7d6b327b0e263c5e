//! Frame times of the Vulkan backend (and, with `--wgpu`, of the wgpu backend in the same run,
//! alternating scene by scene) on built-in scenes:
//!
//! ```text
//! cargo run --release -p fbs-vulkan --example vulkan_bench -- [--wgpu] [SIZE] [N] [SCENE...]
//! ```
//!
//! Defaults: 1024 x 1024, N = 10, paper-0 paper-16 paper-256 paper-1024. Prints the median
//! wall time (and GPU time where timestamps exist) of N frames after one warm-up frame.

use fbs_core::{load_scene, FlatScene, RayCaster, View};

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    v[v.len() / 2]
}

fn bench(
    c: &mut dyn RayCaster,
    flat: &FlatScene,
    view: &View,
    n: usize,
) -> Result<(f64, Option<f64>, u64), String> {
    let warm = c.render(flat, view).map_err(|e| e.to_string())?;
    let mut t = Vec::new();
    let mut g = Vec::new();
    for _ in 0..n {
        let f = c.render(flat, view).map_err(|e| e.to_string())?;
        t.push(f.stats.frame_ms);
        if let Some(x) = f.stats.gpu_ms {
            g.push(x);
        }
    }
    let gpu = (!g.is_empty()).then(|| median(g));
    Ok((median(t), gpu, warm.image_hash()))
}

fn main() {
    let mut args: Vec<String> = std::env::args().skip(1).collect();
    let with_wgpu = args.iter().any(|a| a == "--wgpu");
    args.retain(|a| a != "--wgpu");
    let size: u32 = args.first().and_then(|s| s.parse().ok()).unwrap_or(1024);
    let n: usize = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(10);
    let scenes: Vec<String> = if args.len() > 2 {
        args[2..].to_vec()
    } else {
        ["paper-0", "paper-16", "paper-256", "paper-1024"]
            .map(String::from)
            .to_vec()
    };
    let mut vk = fbs_vulkan::VulkanCaster::new().expect("vulkan");
    println!("vulkan: {}", vk.device());
    let mut wg = with_wgpu.then(|| fbs_wgpu::WgpuCaster::new().expect("wgpu"));
    if let Some(w) = &wg {
        println!("wgpu: {}", w.device());
    }
    let view = View::new(size, size);
    for s in &scenes {
        let flat = FlatScene::lower(&load_scene(s).expect("scene")).expect("lower");
        let mut casters: Vec<&mut dyn RayCaster> = vec![&mut vk];
        if let Some(w) = wg.as_mut() {
            casters.push(w);
        }
        for c in casters {
            let name = c.name().to_string();
            match bench(c, &flat, &view, n) {
                Ok((ms, gpu, hash)) => println!(
                    "{name} {s} {size}x{size}: median {ms:.1} ms (gpu {}) over {n} frames, image {hash:016x}",
                    gpu.map_or("-".into(), |g| format!("{g:.1} ms"))
                ),
                Err(e) => println!("{name} {s}: error: {e}"),
            }
        }
    }
}
