//! criterion benches of the pieces behind the paper's charts: `cargo bench -p fbs-bench`.
//!
//! Groups are named after what they sweep:
//! - `taylor_bound/cell`: one enclosure of a cell on the `paper-N` surface: the base quadric
//!   by the Taylor bound and by plain interval arithmetic, and the whole scene
//!   (`enclose_scene`, every perturbation active) for N = 16 and 256;
//! - `ray/paper`: one ray (a 1 × 1 view, the default orthographic camera, through the centre);
//! - `tile/paper`: a 16 × 16 view, a perspective camera with a 1° field of view on the
//!   surface's centre (about one 16 × 16 tile of a 1024 × 768 frame);
//! - `frame/cpu`: one 256 × 192 frame on `cpu1` and `cpu`, N = 0, 64, 1024.
//!
//! GPU groups join once the GPU backends are registered in fbs-bench.

use std::hint::black_box;
use std::time::Duration;

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use fbs_core::bound::{enclose_scene, quadric_interval, quadric_taylor, Cell, TaylorMethod};
use fbs_core::glam::DVec3;
use fbs_core::{builtin, Camera, FlatScene, Projection, RayCaster, View};

fn flat(n: usize) -> FlatScene {
    FlatScene::lower(&builtin::paper(n)).expect("paper-N lowers")
}

/// A cell of side 0.1 straddling the ellipsoid's surface on the +x axis.
fn surface_cell() -> Cell {
    let r = builtin::PAPER_RADII[0];
    Cell::from_corners(
        DVec3::new(r - 0.05, -0.05, -0.05),
        DVec3::new(r + 0.05, 0.05, 0.05),
    )
}

fn taylor_bound(c: &mut Criterion) {
    let mut g = c.benchmark_group("taylor_bound/cell");
    g.warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(2));
    let cell = surface_cell();
    let base = builtin::paper(0).objects[0].form.base;
    g.bench_function("quadric_taylor", |b| {
        b.iter(|| quadric_taylor(black_box(&base), black_box(&cell)))
    });
    g.bench_function("quadric_interval", |b| {
        b.iter(|| quadric_interval(black_box(&base), black_box(&cell)))
    });
    for n in [16, 256] {
        let scene = flat(n);
        g.bench_with_input(BenchmarkId::new("enclose_scene", n), &scene, |b, s| {
            b.iter(|| enclose_scene::<TaylorMethod>(black_box(s), black_box(&cell)))
        });
    }
    g.finish();
}

fn render_group(c: &mut Criterion, name: &str, view: View, counts: &[usize], backends: &[&str]) {
    let mut g = c.benchmark_group(name);
    g.warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(2))
        .sample_size(20);
    for label in backends {
        let mut caster = fbs_bench::backends::get(label)
            .expect("a registry name")
            .open(&Default::default())
            .expect("the backend starts");
        for &n in counts {
            let scene = flat(n);
            g.bench_with_input(BenchmarkId::new(*label, n), &scene, |b, s| {
                b.iter(|| {
                    caster
                        .render(black_box(s), black_box(&view))
                        .expect("renders")
                })
            });
        }
    }
    g.finish();
}

fn ray(c: &mut Criterion) {
    render_group(c, "ray/paper", View::new(1, 1), &[0, 64, 1024], &["cpu1"]);
}

fn tile(c: &mut Criterion) {
    let mut view = View::new(16, 16);
    view.camera = Camera {
        projection: Projection::Perspective {
            eye: DVec3::new(0.0, 0.0, 3.0),
            target: DVec3::new(0.0, 0.0, 0.0),
            up: DVec3::new(0.0, 1.0, 0.0),
            fov_y: 1.0,
        },
    };
    render_group(c, "tile/paper", view, &[0, 64, 1024], &["cpu1"]);
}

fn frame(c: &mut Criterion) {
    render_group(
        c,
        "frame/cpu",
        View::new(256, 192),
        &[0, 64, 1024],
        &["cpu1", "cpu"],
    );
}

criterion_group!(benches, taylor_bound, ray, tile, frame);
criterion_main!(benches);
