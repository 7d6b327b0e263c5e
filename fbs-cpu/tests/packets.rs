//! Ray packets (four rays at a time with AVX2, `src/packet.rs`) against the scalar path: the
//! same frames bit for bit — depth, normals, colours and the work counters — on the
//! conformance scenes and the benchmark families, where packets apply (one-object scenes under
//! the orthographic camera) and where they do not.

use fbs_core::{builtin, FlatScene, Frame, RayCaster, Scene, View};
use fbs_cpu::CpuCaster;

fn render(scene: &Scene, view: &View, packets: bool) -> Frame {
    let flat = FlatScene::lower(scene).unwrap();
    let mut c = CpuCaster::new(Some(2)).unwrap();
    c.set_packets(packets);
    assert!(!c.packets() || packets);
    c.render(&flat, view).unwrap()
}

fn bits(v: &[f32]) -> Vec<u32> {
    v.iter().map(|x| x.to_bits()).collect()
}

fn assert_same(name: &str, scene: &Scene, view: &View) {
    let a = render(scene, view, true);
    let b = render(scene, view, false);
    assert_eq!(a.rgba, b.rgba, "{name}: colours");
    assert_eq!(bits(&a.depth), bits(&b.depth), "{name}: depth");
    let n = |f: &Frame| bits(&f.normals.iter().flatten().copied().collect::<Vec<_>>());
    assert_eq!(n(&a), n(&b), "{name}: normals");
    assert_eq!(a.stats.cell_tests, b.stats.cell_tests, "{name}: cells");
    assert_eq!(
        a.stats.terms_evaluated, b.stats.terms_evaluated,
        "{name}: terms"
    );
    assert_eq!(a.stats.hit_pixels, b.stats.hit_pixels, "{name}: hits");
}

#[test]
fn packets_are_on_where_the_cpu_has_avx2() {
    let c = CpuCaster::new(Some(1)).unwrap();
    #[cfg(target_arch = "x86_64")]
    assert_eq!(c.packets(), std::arch::is_x86_feature_detected!("avx2"));
    #[cfg(not(target_arch = "x86_64"))]
    assert!(!c.packets());
}

#[test]
fn benchmark_families_render_the_same_bits_with_and_without_packets() {
    let scenes = [
        builtin::sphere(),
        builtin::paper(0),
        builtin::paper(16),
        builtin::paper(256),
        builtin::bumps(16),
        builtin::bumps(64),
    ];
    for s in &scenes {
        for (w, h) in [(160, 120), (97, 61)] {
            assert_same(&format!("{} {w}x{h}", s.name), s, &View::new(w, h));
        }
    }
}

#[test]
fn conformance_scenes_render_the_same_bits_with_and_without_packets() {
    for case in fbs_tests::suite::cases() {
        let (scene, view) = (case.build)();
        assert_same(case.name, &scene, &view);
    }
}
