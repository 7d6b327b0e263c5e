//! Ray packets (four rays at a time with AVX2, eight with AVX-512, `src/packet/`) against
//! the scalar path: the same frames bit for bit — depth, normals, colours and the work
//! counters — on the conformance scenes and the benchmark families, where packets apply
//! (the cells of one object, under either camera) and where they do not, at every width
//! this CPU runs. Each test says on the terminal which widths it ran; where the CPU lacks
//! AVX-512 it says that the eight-lane packets were not run, and with `FBS_REQUIRE_AVX512`
//! set it fails there (so a run on hardware with AVX-512 proves they ran).

use fbs_core::{builtin, FlatScene, Frame, RayCaster, Scene, View};
use fbs_cpu::{CpuCaster, Packets};

fn render(scene: &Scene, view: &View, packets: Packets) -> Frame {
    let flat = FlatScene::lower(scene).unwrap();
    let mut c = CpuCaster::new(Some(2)).unwrap();
    assert_eq!(
        c.set_packets(packets),
        packets,
        "asked only for widths the CPU has"
    );
    c.render(&flat, view).unwrap()
}

/// The widths this CPU runs, narrowest first (always `Off`), told on the terminal (past the
/// test harness's capture) for the test `test`.
fn widths(test: &str) -> Vec<Packets> {
    use std::io::Write;
    let run: Vec<Packets> = [Packets::Off, Packets::Avx2, Packets::Avx512]
        .into_iter()
        .filter(|&w| w <= Packets::best())
        .collect();
    let required = std::env::var_os("FBS_REQUIRE_AVX512").is_some();
    let missing = !run.contains(&Packets::Avx512);
    let _ = writeln!(
        std::io::stderr(),
        "NOTE {test}: packet widths run: {run:?}{}",
        if missing {
            "; AVX-512 (8 lanes) NOT run: this CPU lacks it"
        } else {
            ""
        }
    );
    assert!(
        !(missing && required),
        "{test}: FBS_REQUIRE_AVX512 is set, but this CPU lacks AVX-512"
    );
    run
}

fn bits(v: &[f32]) -> Vec<u32> {
    v.iter().map(|x| x.to_bits()).collect()
}

fn assert_same(widths: &[Packets], name: &str, scene: &Scene, view: &View) {
    let b = render(scene, view, Packets::Off);
    for &w in widths.iter().skip(1) {
        let a = render(scene, view, w);
        assert_eq!(a.rgba, b.rgba, "{name} {w:?}: colours");
        assert_eq!(bits(&a.depth), bits(&b.depth), "{name} {w:?}: depth");
        let n = |f: &Frame| bits(&f.normals.iter().flatten().copied().collect::<Vec<_>>());
        assert_eq!(n(&a), n(&b), "{name} {w:?}: normals");
        assert_eq!(
            a.stats.cell_tests, b.stats.cell_tests,
            "{name} {w:?}: cells"
        );
        assert_eq!(
            a.stats.terms_evaluated, b.stats.terms_evaluated,
            "{name} {w:?}: terms"
        );
        assert_eq!(a.stats.hit_pixels, b.stats.hit_pixels, "{name} {w:?}: hits");
    }
}

#[test]
fn packets_default_to_the_widest_the_cpu_runs() {
    let mut c = CpuCaster::new(Some(1)).unwrap();
    #[cfg(target_arch = "x86_64")]
    {
        let want = if std::arch::is_x86_feature_detected!("avx512f") {
            Packets::Avx512
        } else if std::arch::is_x86_feature_detected!("avx2") {
            Packets::Avx2
        } else {
            Packets::Off
        };
        assert_eq!(c.packets(), want);
    }
    #[cfg(not(target_arch = "x86_64"))]
    assert_eq!(c.packets(), Packets::Off);
    assert_eq!(c.set_packets(Packets::Off), Packets::Off);
    assert_eq!(c.set_packets(Packets::Avx512), Packets::best());
    assert_eq!(Packets::best().lanes() % 4, 0);
}

#[test]
fn benchmark_families_render_the_same_bits_with_and_without_packets() {
    let scenes = [
        builtin::sphere(),
        builtin::paper(0),
        builtin::paper(16),
        builtin::paper(256),
        // small bumps: many cells of a few pixels go to the 1D search, whose first step runs
        // in packets
        builtin::paper(4096),
        builtin::bumps(16),
        builtin::bumps(64),
    ];
    let widths = widths("benchmark_families_render_the_same_bits_with_and_without_packets");
    for s in &scenes {
        for (w, h) in [(160, 120), (97, 61)] {
            assert_same(&widths, &format!("{} {w}x{h}", s.name), s, &View::new(w, h));
        }
    }
}

/// The ellipsoidal bumps of the targets study, alone and mixed with sphere-shaped ones: their
/// cells' column enclosures and combined forms run at the packets' width (AVX-512, AVX2, or
/// portable with the packets off), so this compares those forms too, through whole frames.
#[test]
fn ellipsoid_bumps_render_the_same_bits_with_and_without_packets() {
    let widths = widths("ellipsoid_bumps_render_the_same_bits_with_and_without_packets");
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../fbs-bench/scenes");
    for name in [
        "ellipsoid-bumps-64",
        "ellipsoid-bumps-256",
        "mixed-bumps-256",
    ] {
        let path = format!("{dir}/{name}.toml");
        let text = std::fs::read_to_string(&path).unwrap();
        let scene = fbs_core::load::parse_scene(&text, &path, name).unwrap();
        for (w, h) in [(160, 120), (97, 61)] {
            assert_same(
                &widths,
                &format!("{name} {w}x{h}"),
                &scene,
                &View::new(w, h),
            );
        }
    }
}

/// Coarse depth precisions: the 1D searches of small cells reach epsilon, where the packets
/// hand their undecided rays to the scalar search with the segments still pending.
#[test]
fn coarse_epsilons_render_the_same_bits_with_and_without_packets() {
    let widths = widths("coarse_epsilons_render_the_same_bits_with_and_without_packets");
    for s in [
        builtin::paper(256),
        builtin::paper(4096),
        builtin::bumps(64),
    ] {
        for eps in [1e-2, 3e-3, 1e-3] {
            let view = View {
                epsilon: eps,
                ..View::new(160, 120)
            };
            assert_same(&widths, &format!("{} eps {eps}", s.name), &s, &view);
        }
    }
}

/// A monotone cell whose child list is empty (no perturbation active there) is solved in
/// closed form, with and without packets: here rays whose root lies within rounding of the
/// start of their segment (F = -1e-16 there), where safeguarded Newton and the closed form
/// give different depths.
#[test]
fn monotone_cells_without_perturbations_render_the_same_bits_with_and_without_packets() {
    let widths = widths(
        "monotone_cells_without_perturbations_render_the_same_bits_with_and_without_packets",
    );
    let text = r#"
[[object]]
name = "blob"
base = "0.36 - x^1 - y^1 - z^2"

[[object.perturbation]]
quadric = { sphere = { center = [0.0, 0.6, 0.0], radius = 1.2 } }
form_factor = 1875

[[object.perturbation]]
quadric = { sphere = { center = [0.35, 0.2, 0.45], radius = 0.25 } }
form_factor = 800

[[object.perturbation]]
quadric = { sphere = { center = [0.5, 40.3, 0.1], radius = 0.2 } }
form_factor = -1000
"#;
    let scene = fbs_core::load::parse_scene(text, "inline.toml", "blob").unwrap();
    let view = View {
        epsilon: 1e-3,
        ..View::new(300, 200)
    };
    assert_same(&widths, "blob eps 1e-3", &scene, &view);
}

#[test]
fn conformance_scenes_render_the_same_bits_with_and_without_packets() {
    let widths = widths("conformance_scenes_render_the_same_bits_with_and_without_packets");
    for case in fbs_tests::suite::cases() {
        let (scene, view) = (case.build)();
        assert_same(&widths, case.name, &scene, &view);
    }
}

/// The perspective camera's packets (each lane its own direction, segment and entry face):
/// the closed-form, monotone and searched cells of one object, the searches' rays that enter
/// or leave the bounds inside a cell (searched alone), eyes inside and outside the bounds,
/// and coarse depth precisions, where the searches hand rays to the scalar search.
#[test]
fn perspective_cells_render_the_same_bits_with_and_without_packets() {
    use fbs_core::glam::DVec3;
    use fbs_core::Camera;
    let widths = widths("perspective_cells_render_the_same_bits_with_and_without_packets");
    let cams = [
        Camera::perspective(DVec3::new(0.0, 0.0, 3.0), DVec3::ZERO, DVec3::Y, 38.1),
        Camera::perspective(DVec3::new(1.2, 0.9, 1.6), DVec3::ZERO, DVec3::Y, 60.0),
        // The eye inside the bounds: the rays start there.
        Camera::perspective(DVec3::new(0.1, 0.2, 0.95), DVec3::ZERO, DVec3::Y, 70.0),
    ];
    // A bumpy ball cut open by explicit bounds: rays that hit at their entry (the cut face)
    // and segments that end inside a cell.
    let mut cut = builtin::bumps(64);
    cut.name = "bumps-64 cut open".into();
    cut.bounds = Some(fbs_core::Aabb {
        min: DVec3::new(-0.7, -0.6, -0.5),
        max: DVec3::new(0.65, 0.7, 0.55),
    });
    for s in [
        builtin::sphere(),
        builtin::paper(16),
        builtin::paper(256),
        builtin::bumps(16),
        builtin::bumps(64),
        cut,
    ] {
        for (k, cam) in cams.iter().enumerate() {
            for eps in [1e-5, 3e-3] {
                let view = View {
                    camera: *cam,
                    epsilon: eps,
                    ..View::new(120, 90)
                };
                assert_same(
                    &widths,
                    &format!("{} camera {k} eps {eps}", s.name),
                    &s,
                    &view,
                );
            }
        }
    }
}

/// Per-term colours (each hit's albedo the blend of its terms' colours, which the packets
/// form lane by lane from the terms' values at the hit): the conformance cases with them,
/// under their own orthographic view and a perspective camera.
#[test]
fn term_colours_render_the_same_bits_with_and_without_packets() {
    use fbs_core::glam::DVec3;
    use fbs_core::Camera;
    let widths = widths("term_colours_render_the_same_bits_with_and_without_packets");
    let cam = Camera::perspective(DVec3::new(1.2, 0.9, 1.6), DVec3::ZERO, DVec3::Y, 60.0);
    for case in fbs_tests::suite::term_color_cases() {
        let (scene, view) = (case.build)();
        assert_same(&widths, case.name, &scene, &view);
        let persp = View {
            camera: cam,
            ..View::new(160, 120)
        };
        assert_same(
            &widths,
            &format!("{} perspective", case.name),
            &scene,
            &persp,
        );
    }
}
