//! # fbs-tests: the exact reference and the conformance suite every fbs backend must pass
//!
//! - [`reference`](mod@reference): an exact ray caster, independent of the subdivision and the enclosures the
//!   backends use. Along a ray every quadric is a quadratic in t, so each free form
//!   `F' = F + Σ f_i max(Q_i, 0)³` is a piecewise polynomial of degree <= 6 with breakpoints at
//!   the real roots of the `Q_i`; the reference isolates its real roots piece by piece in f64
//!   (to about 1e-14), takes the spans where `F' >= 0` and combines objects by span set
//!   operations following the scene's postfix program.
//! - [`suite`]: the named cases (scenes built in code, with a view each).
//! - [`check`]: the comparison of a backend's [`Frame`](fbs_core::Frame) with the reference, the
//!   tolerances, and the failure report (message and PNGs).
//! - [`backend_suite!`]: the one test line per backend: one `#[test]` per case, `render_into`,
//!   the animated examples, `Send + Sync`, and for GPU backends the kernel's checks ([`gpu`](mod@gpu)).
//!
//! ## What is checked (see docs/BACKENDS.md)
//!
//! For every case: the hit mask equals the reference's; on hits the depth is within 1e-4 (F32)
//! or 1e-5 (F64) (or the view's epsilon if larger, plus the f32 rounding of the stored depth),
//! the normal is a unit vector within 0.5° of the reference's; on misses depth and normal are
//! NaN; and the colour of at least 99.5 % of the pixels is within 2/255 per channel.
//!
//! ## What is excused, and why it stays narrow
//!
//! - **Near-tangent pixels** (mask, depth and normal differences): [`Reference::near_tangent`]
//!   shifts the pixel's ray sideways by δ in 8 directions (δ = max(10 ε, 1e-6) for F64,
//!   max(10 ε, 1e-4) for F32). The pixel is near-tangent if a shifted ray changes hit status,
//!   or its first hit moves by more than δ / 0.02 (a smooth surface moves by δ tan θ, so this
//!   flags occlusion boundaries and incidence within ~1.1° of grazing). Only rays passing within
//!   about δ of a silhouette qualify: a band of width ~2δ along silhouette curves, a handful of
//!   pixels per image, and the test runs only where a backend actually differs. Every case
//!   caps the pixels excused this way ([`check::tangent_cap`]): at most 8, or 10 % of the
//!   reference's silhouette pixels, whichever is more, so a backend cannot pass by missing a
//!   band of silhouette pixels each of which would be excused alone.
//! - **Ill-defined normals** (normal differences only): a hit within `2 × depth tolerance` of a
//!   place where the operand deciding the normal changes: another object's surface (distance
//!   estimate `|F_j| / |∇F_j|` at the hit: a CSG edge), or the cut face (`t - tmin` for a surface
//!   hit; for a cut-face hit, the distance from the entry point to any object's surface).
//! - **Colours**: pixels excused above do not count; of the others at most
//!   `floor(0.5 % · pixels)` may differ by more than 2/255.
//!
//! A render error, `RenderError::Unavailable` included, fails the case: backends are never
//! skipped silently.
//!
//! [`Reference::near_tangent`]: reference::Reference::near_tangent
#![warn(missing_docs)]

pub mod animation;
pub mod check;
pub mod gpu;
pub mod reference;
pub mod suite;

use std::time::Instant;

use fbs_core::{FlatScene, RayCaster, RenderError};

pub use check::{compare, Comparison, Precision, Tolerances};
pub use reference::{RefHit, Reference, ReferenceCaster};
pub use suite::{case, cases, Case};

/// A passed case.
#[derive(Clone, Debug)]
pub struct CaseReport {
    /// The case.
    pub case: &'static str,
    /// The backend's name.
    pub backend: String,
    /// The comparison (with the excused counts).
    pub comparison: Comparison,
    /// Time to build the reference, ms.
    pub reference_ms: f64,
    /// Time the backend took for the frame, ms (wall time around `render`).
    pub backend_ms: f64,
}

/// A failed case: the message says what differed and where the images are.
#[derive(Clone, Debug)]
pub struct CaseFailure {
    /// The case.
    pub case: String,
    /// The full message.
    pub message: String,
    /// The comparison, when the backend produced a frame.
    pub comparison: Option<Box<Comparison>>,
    /// Whether the backend said it cannot run here ([`RenderError::Unavailable`]).
    pub unavailable: bool,
}

impl std::fmt::Display for CaseFailure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.message)
    }
}

impl std::error::Error for CaseFailure {}

/// Run one case against a backend. On failure the backend's, the reference's and a difference
/// image are written to [`check::failure_dir`]`(backend.name(), name)` and the error says so.
pub fn run_case<R: RayCaster + ?Sized>(
    backend: &mut R,
    name: &str,
    precision: Precision,
) -> Result<CaseReport, CaseFailure> {
    let label = backend.name().to_string();
    run_case_as(&label, backend, name, precision)
}

/// [`run_case`], with failure images under the directory `label` instead of the backend's name
/// (the macro passes its backend identifier, so two configurations of one backend keep apart).
pub fn run_case_as<R: RayCaster + ?Sized>(
    label: &str,
    backend: &mut R,
    name: &str,
    precision: Precision,
) -> Result<CaseReport, CaseFailure> {
    let fail = |message: String| CaseFailure {
        case: name.to_string(),
        message,
        comparison: None,
        unavailable: false,
    };
    let case =
        suite::case(name).ok_or_else(|| fail(format!("no conformance case named `{name}`")))?;
    let (scene, view) = (case.build)();
    let flat = FlatScene::lower(&scene).map_err(|e| fail(format!("case `{name}`: {e}")))?;
    let t0 = Instant::now();
    let frame = backend.render(&flat, &view).map_err(|e| CaseFailure {
        unavailable: matches!(e, RenderError::Unavailable { .. }),
        ..fail(format!(
            "case `{name}`: backend `{}` failed to render: {e}",
            backend.name()
        ))
    })?;
    let backend_ms = t0.elapsed().as_secs_f64() * 1e3;
    let t1 = Instant::now();
    let reference =
        Reference::render(&flat, &view).map_err(|e| fail(format!("case `{name}`: {e}")))?;
    let reference_ms = t1.elapsed().as_secs_f64() * 1e3;
    let tol = Tolerances::new(precision, view.epsilon);
    let comparison = compare(&reference, &frame, &tol);
    if comparison.failed() {
        let dir = check::failure_dir(label, name);
        let images = match check::write_failure_images(&dir, &reference, &frame, &comparison) {
            Ok(()) => format!(
                "{0}/backend.png, {0}/reference.png, {0}/diff.png",
                dir.display()
            ),
            Err(e) => format!("could not be written: {e}"),
        };
        let message = check::failure_message(name, label, &comparison, &tol, &images);
        return Err(CaseFailure {
            case: name.to_string(),
            message,
            comparison: Some(Box::new(comparison)),
            unavailable: false,
        });
    }
    Ok(CaseReport {
        case: case.name,
        backend: backend.name().to_string(),
        comparison,
        reference_ms,
        backend_ms,
    })
}

/// [`run_case_as`], panicking with the failure message (what the generated tests call).
pub fn expect_pass<R: RayCaster + ?Sized>(
    label: &str,
    backend: &mut R,
    name: &str,
    precision: Precision,
) {
    match run_case_as(label, backend, name, precision) {
        Ok(r) => println!(
            "{name}: ok ({}) reference {:.1} ms, backend {:.1} ms",
            r.comparison.summary(),
            r.reference_ms,
            r.backend_ms
        ),
        Err(e) => panic!("{e}"),
    }
}

/// The cases [`check_render_into`] renders, in order: the same size again (what `--repeat`
/// does), then sizes that shrink and grow.
pub const RENDER_INTO_CASES: &[&str] =
    &["paper_16", "paper_16", "tiny_7x3", "odd_101x67", "paper_16"];

/// `RayCaster::render_into` gives what `render` gives: the cases of [`RENDER_INTO_CASES`]
/// are rendered into one reused [`Frame`](fbs_core::Frame) — at first one whose buffers do
/// not even agree in length, and before each render filled with a hit's values — and each
/// must equal, bit for bit and counter for
/// counter, a frame `render` returns for the same case (a backend is compared with itself:
/// the reference checks the pixels in the cases' own tests).
pub fn check_render_into<R: RayCaster + ?Sized>(backend: &mut R) -> Result<(), String> {
    let mut reused = fbs_core::Frame {
        width: 3,
        height: 2,
        depth: vec![0.25; 7],
        normals: vec![[1.0, 0.0, 0.0]; 2],
        rgba: vec![[1, 2, 3, 4]; 100],
        stats: Default::default(),
    };
    for name in RENDER_INTO_CASES {
        let case = suite::case(name).ok_or_else(|| format!("no case `{name}`"))?;
        let (scene, view) = (case.build)();
        let flat = FlatScene::lower(&scene).map_err(|e| format!("{name}: {e}"))?;
        let fresh = backend
            .render(&flat, &view)
            .map_err(|e| format!("{name}: render: {e}"))?;
        // Whatever the buffers held, hits included, must be written over.
        reused.depth.fill(0.25);
        reused.normals.fill([1.0, 0.0, 0.0]);
        reused.rgba.fill([1, 2, 3, 4]);
        backend
            .render_into(&flat, &view, &mut reused)
            .map_err(|e| format!("{name}: render_into: {e}"))?;
        let bits = |f: &fbs_core::Frame| {
            let d: Vec<u32> = f.depth.iter().map(|v| v.to_bits()).collect();
            let n: Vec<[u32; 3]> = f.normals.iter().map(|v| v.map(f32::to_bits)).collect();
            (f.width, f.height, d, n)
        };
        if bits(&fresh) != bits(&reused) || fresh.rgba != reused.rgba {
            return Err(format!(
                "{name}: the frame rendered into a reused frame differs from `render`'s \
                 ({}x{} with {}/{}/{} depth/normal/colour values against {}x{})",
                reused.width,
                reused.height,
                reused.depth.len(),
                reused.normals.len(),
                reused.rgba.len(),
                fresh.width,
                fresh.height
            ));
        }
        let counts = |f: &fbs_core::Frame| {
            (
                f.stats.cell_tests,
                f.stats.terms_evaluated,
                f.stats.hit_pixels,
            )
        };
        if counts(&fresh) != counts(&reused) {
            return Err(format!(
                "{name}: counters (cells, terms, hits) {:?} from render_into, {:?} from render",
                counts(&reused),
                counts(&fresh)
            ));
        }
    }
    Ok(())
}

/// A broken backend's suite line: panic unless the case fails (`fails`), with a comparison
/// (the backend rendered, and the suite found what it got wrong), or passes (the others).
pub fn expect_outcome<R: RayCaster + ?Sized>(
    label: &str,
    backend: &mut R,
    name: &str,
    precision: Precision,
    fails: &[&str],
) {
    if !fails_case(fails, name) {
        return expect_pass(label, backend, name, precision);
    }
    match run_case_as(label, backend, name, precision) {
        Ok(r) => panic!(
            "`{label}` is listed to fail `{name}` but passed it: {}",
            r.comparison.summary()
        ),
        Err(e) => assert!(
            e.comparison.is_some(),
            "`{label}` should fail `{name}` by its frame, not by an error: {e}"
        ),
    }
}

/// Whether a suite line's `fails` list names the case (or `animation`); `all` names every one.
pub fn fails_case(fails: &[&str], name: &str) -> bool {
    fails == ["all"] || fails.contains(&name)
}

/// Panic unless every name a suite line lists as failing is a case (or `animation`, or the
/// list is just `all`).
pub fn check_fails_list(fails: &[&str]) {
    if fails == ["all"] {
        return;
    }
    for f in fails {
        assert!(
            *f == "animation" || suite::case(f).is_some(),
            "`{f}` is listed to fail but is no conformance case"
        );
    }
}

/// Compile-time check that a backend made by `_factory` may move to another thread and be
/// shared behind a `Mutex` (and read through `&` from many: `Sync`).
pub fn assert_send_sync<B: RayCaster + Send + Sync, F: FnOnce() -> B>(_factory: &F) {}

/// A backend moved into another thread renders there the frame it renders here.
pub fn check_moved_to_a_thread<B: RayCaster + Send + 'static>(mut backend: B) {
    let scene = FlatScene::lower(&fbs_core::builtin::bumps(16)).expect("bumps-16 lowers");
    let view = fbs_core::View::new(24, 20);
    let here = backend.render(&scene, &view).expect("renders here");
    let there = std::thread::spawn(move || backend.render(&scene, &view).expect("renders there"))
        .join()
        .expect("the thread ends");
    assert_eq!(here.image_hash(), there.image_hash());
}

/// The test line of a backend: every check the suite has for it.
///
/// ```ignore
/// use fbs_tests::Precision;
/// fbs_tests::backend_suite!(cpu, Precision::F64, || fbs_cpu::CpuCaster::new(None).unwrap());
/// fbs_tests::backend_suite!(wgpu, Precision::F32, || fbs_wgpu::WgpuCaster::new().unwrap(), gpu);
/// ```
///
/// The first argument names the test module, the second selects the tolerances, the third
/// makes a fresh backend (called once per test). It expands to
/// `mod conformance { pub(crate) mod cpu { ... } }` with these tests:
///
/// - `conformance::cpu::<case>`: one per conformance case ([`run_case_as`]);
/// - `conformance::cpu::render_into`: [`check_render_into`];
/// - `conformance::cpu::animation`: the animated examples
///   ([`animation::check_animated_examples`]);
/// - `conformance::cpu::send_sync`: the backend is `Send + Sync` and renders the same frame
///   after moving to another thread;
/// - with `gpu`, the checks of the GPU kernel's lists, flags and limits
///   (`conformance::wgpu::gpu_coarse_lists`, `gpu_coarse_regrow`, `gpu_render_frames`, `gpu_coarse_overflow`, `gpu_tile_overflow`,
///   `gpu_kernel_limits`, `gpu_loop_budget`, `gpu_many_on_one_spot`, `gpu_image_only`,
///   `gpu_scene_uploads`, `gpu_pass_times`; see [`gpu`](mod@gpu)), which call the backend's
///   `set_coarse_capacity`, `last_frame_overflowed`, `last_frame_coarse_overflowed`,
///   `scene_uploads`, `has_timestamps`, `coarse_sizing` and `reset_coarse_sizing`, and the cases with per-term colours ([`suite::term_color_cases`]: `conformance::wgpu::pept_cpk`,
///   ...).
///
/// A deliberately broken backend lists the cases it must fail (`animation` for the animated
/// examples, `all` for every case and the animated examples); every other case must still
/// pass:
///
/// ```ignore
/// fbs_tests::backend_suite!(late_hits, Precision::F64, || LateHits(ReferenceCaster), fails [sphere plane]);
/// ```
///
/// Several lines may share one invocation, separated by `;` (one `mod conformance` per file).
/// The items of the invoking file's root are in scope for the precision and factory
/// expressions; `conformance::<backend>::CASES` lists the case names.
#[macro_export]
macro_rules! backend_suite {
    ($($backend:ident, $precision:expr, $factory:expr $(, $kind:ident $([$($fail:ident)*])?)?);+ $(;)?) => {
        mod conformance {
            $(
                pub(crate) mod $backend {
                    #[allow(unused_imports)]
                    use super::super::*;
                    $crate::__backend_tests! {
                        (stringify!($backend), $precision, $factory, $($kind $([$($fail)*])?)?)
                        sphere ellipsoid cylinder plane cone paraboloid hyperboloid_one_sheet
                        hyperboloid_two_sheets sphere_cut_face ellipsoid_srt cylinder_rotated
                        cone_transformed bumps_and_dents overlapping_perturbations straddle_midlines
                        straddle_quadtree union intersection difference difference_perturbed
                        nested_csg halfspace_cut default_union perspective_bumps perspective_csg
                        perspective_eye_in_bounds perspective_cut_face tiny_7x3 one_pixel
                        odd_101x67 vga_640x480 paper_0 paper_16 paper_256 paper_1000 bumps_16
                        bumps_1000 coarse_epsilon explicit_bounds lights_and_background
                        plane_terrain quadric_perturbations
                    }
                }
            )+
        }
    };
}

/// The cases with per-term colours ([`suite::term_color_cases`]) as tests of a backend that
/// draws them (the `gpu` suite lines; the CPU backend's own test file has its own).
#[doc(hidden)]
#[macro_export]
macro_rules! __term_color_tests {
    (($label:expr, $precision:expr, $factory:expr) $($case:ident)*) => {
        /// The cases with per-term colours, in order.
        pub(crate) const TERM_COLOR_CASES: &[&str] = &[$(stringify!($case)),*];
        $(
            #[test]
            fn $case() {
                $crate::expect_pass($label, &mut ($factory)(), stringify!($case), $precision);
            }
        )*
        #[test]
        fn term_color_cases_listed() {
            let names: Vec<&str> = $crate::suite::term_color_cases()
                .iter()
                .map(|c| c.name)
                .collect();
            assert_eq!(TERM_COLOR_CASES, names.as_slice());
        }
    };
}

#[doc(hidden)]
#[macro_export]
macro_rules! __backend_tests {
    // a working backend
    (($label:expr, $precision:expr, $factory:expr,) $($case:ident)*) => {
        $crate::__backend_tests! { ($label, $precision, $factory, fails []) $($case)* }
    };
    // a GPU backend: everything a backend gets, and the kernel's checks
    (($label:expr, $precision:expr, $factory:expr, gpu) $($case:ident)*) => {
        $crate::__backend_tests! { ($label, $precision, $factory, fails []) $($case)* }
        #[test]
        fn gpu_coarse_lists() {
            $crate::gpu::check_coarse_lists(&mut $crate::gpu_probe!(($factory)()));
        }
        #[test]
        fn gpu_coarse_regrow() {
            $crate::gpu::check_coarse_regrow(&mut $crate::gpu_probe!(($factory)()));
        }
        #[test]
        fn gpu_render_frames() {
            $crate::gpu::check_render_frames(&mut $crate::gpu_probe!(($factory)()));
        }
        #[test]
        fn gpu_coarse_overflow() {
            $crate::gpu::check_coarse_overflow(&mut $crate::gpu_probe!(($factory)()));
        }
        #[test]
        fn gpu_tile_overflow() {
            $crate::gpu::check_tile_overflow(&mut $crate::gpu_probe!(($factory)()));
        }
        #[test]
        fn gpu_kernel_limits() {
            $crate::gpu::check_kernel_limits(&mut ($factory)());
        }
        #[test]
        fn gpu_loop_budget() {
            $crate::gpu::check_loop_budget(&mut ($factory)());
        }
        #[test]
        fn gpu_many_on_one_spot() {
            $crate::gpu::check_many_on_one_spot(&mut ($factory)());
        }
        #[test]
        fn gpu_image_only() {
            $crate::gpu::check_image_only(&mut ($factory)());
        }
        #[test]
        fn gpu_scene_uploads() {
            $crate::gpu::check_scene_uploads(&mut $crate::gpu_probe!(($factory)()));
        }
        #[test]
        fn gpu_pass_times() {
            $crate::gpu::check_pass_times(&mut $crate::gpu_probe!(($factory)()));
        }
        #[test]
        fn gpu_kernel_keys() {
            $crate::gpu::check_kernel_keys(&mut $crate::gpu_probe!(($factory)()));
        }
        #[test]
        fn gpu_closed_tiles() {
            $crate::gpu::check_closed_tiles(&mut $crate::gpu_probe!(($factory)()));
        }
        #[test]
        fn gpu_split_tiles() {
            $crate::gpu::check_split_tiles(&mut $crate::gpu_probe!(($factory)()));
        }
        $crate::__term_color_tests! {
            ($label, $precision, $factory) colored_bumps pept_cpk three_chains
        }
    };
    (($label:expr, $precision:expr, $factory:expr, fails [$($fail:ident)*]) $($case:ident)*) => {
        /// The case names, in order.
        #[allow(dead_code)]
        pub(crate) const CASES: &[&str] = &[$(stringify!($case)),*];
        /// The cases (and `animation`) this backend must fail.
        const FAILS: &[&str] = &[$(stringify!($fail)),*];
        $(
            #[test]
            fn $case() {
                $crate::expect_outcome(
                    $label,
                    &mut ($factory)(),
                    stringify!($case),
                    $precision,
                    FAILS,
                );
            }
        )*
        #[test]
        fn fails_list() {
            $crate::check_fails_list(FAILS);
        }
        #[test]
        fn render_into() {
            if let Err(e) = $crate::check_render_into(&mut ($factory)()) {
                panic!("{}: {e}", $label);
            }
        }
        #[test]
        fn animation() {
            let failed = std::panic::catch_unwind(|| {
                $crate::animation::check_animated_examples(&mut ($factory)(), $precision)
            });
            match (failed, $crate::fails_case(FAILS, "animation")) {
                (Ok(()), false) | (Err(_), true) => {}
                (Ok(()), true) => panic!("{} is listed to fail the animated examples but passed them", $label),
                (Err(p), false) => std::panic::resume_unwind(p),
            }
        }
        #[test]
        fn send_sync() {
            let factory = $factory;
            $crate::assert_send_sync(&factory);
            $crate::check_moved_to_a_thread(factory());
        }
    };
}
