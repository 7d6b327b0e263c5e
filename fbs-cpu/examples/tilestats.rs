//! Phase-1 statistics: how many perturbations each 16 × 16 tile carries.
//! `cargo run --release -p fbs-cpu --example tilestats -- paper-16384 1024`
use fbs_core::bound::TaylorMethod;
use fbs_core::{FlatScene, RayGen, View};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let scene =
        fbs_core::load_scene(args.get(1).map(|s| s.as_str()).unwrap_or("paper-1024")).unwrap();
    let n: u32 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(1024);
    let flat = FlatScene::lower(&scene).unwrap();
    let view = View::new(n, n);
    let rays = RayGen::new(&view.camera, n, n, flat.bounds).unwrap();
    let (tiles, stats) = fbs_cpu::plan::tiles::<TaylorMethod>(&flat, &rays);
    let lens: Vec<usize> = tiles.iter().map(|t| t.active.len()).collect();
    let total: usize = lens.iter().sum();
    let max = lens.iter().max().copied().unwrap_or(0);
    println!(
        "{} tiles, mean active {:.1}, max {}, phase-1 cells {}, terms {}",
        tiles.len(),
        total as f64 / tiles.len().max(1) as f64,
        max,
        stats.cell_tests,
        stats.terms_evaluated
    );
}
