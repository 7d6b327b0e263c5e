//! Frame times of the Vulkan backend (and, with `--wgpu`, of the wgpu backend in the same run)
//! on built-in scenes:
//!
//! ```text
//! cargo run --release -p fbs-vulkan --example vulkan_bench -- [--wgpu] [SIZE] [N] [SCENE...]
//! ```
//!
//! Defaults: 1024 x 1024, N = 10, paper-0 paper-16 paper-256 paper-1024. Per scene every
//! backend renders one warm-up frame, then N rounds of one frame each, the backends taking
//! turns, so that both see the same machine load. Prints the median and the minimum of the N
//! wall times (and the median GPU time where timestamps exist) and a hash of the image.

use fbs_core::{load_scene, FlatScene, RayCaster, View};

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

struct Runs {
    frame: Vec<f64>,
    gpu: Vec<f64>,
    hash: u64,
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
    let src = fbs_core::gpu::kernel_source(fbs_core::gpu::KernelKey::GENERAL);
    let kernel = src.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
        (h ^ b as u64).wrapping_mul(0x0000_0100_0000_01b3)
    });
    println!("kernel: {} bytes of WGSL, FNV-1a {kernel:016x}", src.len());
    let mut casters: Vec<Box<dyn RayCaster>> =
        vec![Box::new(fbs_vulkan::VulkanCaster::new().expect("vulkan"))];
    if with_wgpu {
        casters.push(Box::new(fbs_wgpu::WgpuCaster::new().expect("wgpu")));
    }
    for c in &casters {
        println!("{}: {}", c.name(), c.device());
    }
    let view = View::new(size, size);
    for s in &scenes {
        let flat = FlatScene::lower(&load_scene(s).expect("scene")).expect("lower");
        let mut runs: Vec<Runs> = Vec::new();
        for c in casters.iter_mut() {
            let f = c.render(&flat, &view).expect("warm-up frame");
            runs.push(Runs {
                frame: Vec::new(),
                gpu: Vec::new(),
                hash: f.image_hash(),
            });
        }
        for round in 0..n {
            for k in 0..casters.len() {
                // Alternate which backend goes first.
                let k = if round % 2 == 0 {
                    k
                } else {
                    casters.len() - 1 - k
                };
                let f = casters[k].render(&flat, &view).expect("frame");
                runs[k].frame.push(f.stats.frame_ms);
                runs[k].gpu.extend(f.stats.gpu_ms);
                assert_eq!(f.image_hash(), runs[k].hash, "frames differ between runs");
            }
        }
        for (c, r) in casters.iter().zip(runs) {
            let min = r.frame.iter().copied().fold(f64::INFINITY, f64::min);
            let gpu = (!r.gpu.is_empty()).then(|| median(r.gpu.clone()));
            println!(
                "{} {s} {size}x{size}: median {:.1} ms, min {min:.1} ms (gpu median {}) over {n} \
                 frames, image {:016x}",
                c.name(),
                median(r.frame),
                gpu.map_or("-".into(), |g| format!("{g:.1} ms")),
                r.hash
            );
        }
    }
}
