//! Frame times of the wgpu backend on built-in scenes.
//!
//! `cargo run --release -p fbs-wgpu --example wgpu_bench -- [SIZE] [REPEAT] SCENE...`
//! (defaults: 1024, 5, paper-0 paper-16 paper-256 paper-1024). Prints, per scene, the median
//! wall time of `render` (upload, dispatch, read back, decode), the median GPU time from
//! timestamp queries, and the work counters. The first frame of each scene (upload, and the
//! driver's compilation on first use) is reported separately and left out of the medians.

use fbs_core::{builtin, FlatScene, RayCaster, View};

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.partial_cmp(b).unwrap());
    v[v.len() / 2]
}

fn main() {
    let mut args: Vec<String> = std::env::args().skip(1).collect();
    let mut nums = Vec::new();
    while let Some(a) = args.first() {
        match a.parse::<u32>() {
            Ok(n) => {
                nums.push(n);
                args.remove(0);
            }
            Err(_) => break,
        }
    }
    let size = nums.first().copied().unwrap_or(1024);
    let repeat = nums.get(1).copied().unwrap_or(5).max(1);
    if args.is_empty() {
        args = ["paper-0", "paper-16", "paper-256", "paper-1024"]
            .map(String::from)
            .to_vec();
    }
    let mut caster = match fbs_wgpu::WgpuCaster::new() {
        Ok(c) => c,
        Err(e) => {
            eprintln!("error: {e}");
            std::process::exit(1);
        }
    };
    println!("device: {}", caster.device());
    println!("{size}x{size}, median of {repeat} frames after the first");
    for name in &args {
        let Some(scene) = builtin::by_name(name) else {
            eprintln!("error: no built-in scene `{name}`");
            std::process::exit(2);
        };
        let flat = FlatScene::lower(&scene).expect("built-in scenes lower");
        let view = View::new(size, size);
        let first = match caster.render(&flat, &view) {
            Ok(f) => f,
            Err(e) => {
                println!("{name}: error: {e}");
                continue;
            }
        };
        let (mut wall, mut gpu) = (Vec::new(), Vec::new());
        let mut last = first.clone();
        for _ in 0..repeat {
            let f = caster.render(&flat, &view).expect("render");
            wall.push(f.stats.frame_ms);
            if let Some(g) = f.stats.gpu_ms {
                gpu.push(g);
            }
            last = f;
        }
        let gpu_s = if gpu.is_empty() {
            "n/a".to_string()
        } else {
            format!("{:.1} ms", median(gpu))
        };
        println!(
            "{name}: frame {:.1} ms (gpu {gpu_s}); first frame {:.1} ms; hits {}, cells {}, terms {}{}",
            median(wall),
            first.stats.frame_ms,
            last.stats.hit_pixels,
            last.stats.cell_tests,
            last.stats.terms_evaluated,
            if caster.last_frame_overflowed() { "; some tiles overflowed" } else { "" }
        );
    }
}
