//! Deliberately broken backends: the suite must catch each of them on the cases that exercise
//! what they get wrong, and still pass them where their mistake does not show. They are added
//! through the same suite line as every backend (`backend_suite!`, listing the cases they fail).

use fbs_core::glam::DVec3;
use fbs_core::{Aabb, FlatScene, Frame, RayCaster, RenderError, View};
use fbs_tests::{run_case, Comparison, Precision, ReferenceCaster};

/// Renders a copy of the scene with every perturbation removed.
struct NoPerturbations<B>(B);

impl<B: RayCaster> RayCaster for NoPerturbations<B> {
    fn name(&self) -> &str {
        "broken-no-perturbations"
    }
    fn device(&self) -> String {
        self.0.device()
    }
    fn render(&mut self, scene: &FlatScene, view: &View) -> Result<Frame, RenderError> {
        let mut s = scene.clone();
        s.perts.clear();
        for o in &mut s.objects {
            o.first = 0;
            o.count = 0;
        }
        self.0.render(&s, view)
    }
}

/// Stops the depth search early: reports every hit 10 epsilon too late.
struct LateHits<B>(B);

impl<B: RayCaster> RayCaster for LateHits<B> {
    fn name(&self) -> &str {
        "broken-late-hits"
    }
    fn device(&self) -> String {
        self.0.device()
    }
    fn render(&mut self, scene: &FlatScene, view: &View) -> Result<Frame, RenderError> {
        let mut f = self.0.render(scene, view)?;
        for d in f.depth.iter_mut().filter(|d| !d.is_nan()) {
            *d += (10.0 * view.epsilon) as f32;
        }
        Ok(f)
    }
}

/// Gives up on the depth search at z = -0.2 (orthographic views): clamps the rays' range.
struct ShortRange<B>(B);

impl<B: RayCaster> RayCaster for ShortRange<B> {
    fn name(&self) -> &str {
        "broken-short-range"
    }
    fn device(&self) -> String {
        self.0.device()
    }
    fn render(&mut self, scene: &FlatScene, view: &View) -> Result<Frame, RenderError> {
        let mut s = scene.clone();
        let clamp = Aabb {
            min: DVec3::new(-1e3, -1e3, -0.2),
            max: DVec3::splat(1e3),
        };
        s.bounds = Some(s.bounds.map_or(clamp, |b| b.intersect(&clamp)));
        self.0.render(&s, view)
    }
}

/// Normals tilted by 1° about the x axis.
struct WrongNormals<B>(B);

impl<B: RayCaster> RayCaster for WrongNormals<B> {
    fn name(&self) -> &str {
        "broken-wrong-normals"
    }
    fn device(&self) -> String {
        self.0.device()
    }
    fn render(&mut self, scene: &FlatScene, view: &View) -> Result<Frame, RenderError> {
        let mut f = self.0.render(scene, view)?;
        let (s, c) = 1f32.to_radians().sin_cos();
        for n in &mut f.normals {
            *n = [n[0], c * n[1] - s * n[2], s * n[1] + c * n[2]];
        }
        Ok(f)
    }
}

// Each broken backend is added as any backend is: its suite line, with the cases it must
// fail listed (every other case must still pass). The tests below check what kind of
// failure the suite reports.
fbs_tests::backend_suite!(
    broken_no_perturbations, Precision::F64, || NoPerturbations(ReferenceCaster), fails [
        animation bumps_1000 bumps_16 bumps_and_dents coarse_epsilon cylinder_rotated
        default_union difference_perturbed ellipsoid_srt nested_csg odd_101x67 one_pixel
        overlapping_perturbations paper_1000 paper_16 paper_256 perspective_bumps
        perspective_eye_in_bounds plane_terrain quadric_perturbations straddle_midlines
        straddle_quadtree tiny_7x3 vga_640x480
    ];
    broken_late_hits, Precision::F64, || LateHits(ReferenceCaster), fails [all];
    broken_short_range, Precision::F64, || ShortRange(ReferenceCaster), fails [
        animation bumps_1000 coarse_epsilon cone_transformed cylinder cylinder_rotated
        difference_perturbed halfspace_cut nested_csg odd_101x67 paraboloid perspective_csg
        perspective_cut_face plane plane_terrain
    ];
    broken_wrong_normals, Precision::F32, || WrongNormals(ReferenceCaster), fails [all];
    broken_misses_silhouette_band, Precision::F64, || MissesSilhouetteBand(Precision::F64),
        fails [coarse_epsilon];
);

/// Misses a band of silhouette pixels: the exact reference's frame with every hit that lies on
/// the near-tangent band (as [`fbs_tests::Reference::near_tangent`] sees it at the suite's δ)
/// turned into a miss. Each of those differences taken alone is one the near-tangent excuse
/// covers; only the cap on excused pixels catches them together.
struct MissesSilhouetteBand(Precision);

impl RayCaster for MissesSilhouetteBand {
    fn name(&self) -> &str {
        "broken-misses-silhouette-band"
    }
    fn device(&self) -> String {
        "the exact reference".into()
    }
    fn render(&mut self, scene: &FlatScene, view: &View) -> Result<Frame, RenderError> {
        let r = fbs_tests::Reference::render(scene, view).map_err(RenderError::View)?;
        let delta = fbs_tests::Tolerances::new(self.0, view.epsilon).tangent_delta;
        let mut f = r.frame.clone();
        let miss = f
            .rgba
            .iter()
            .zip(&r.pixels)
            .find(|(_, p)| p.is_none())
            .map(|(c, _)| *c);
        for (i, band) in r.tangent_mask(delta).into_iter().enumerate() {
            if band && r.pixels[i].is_some() {
                f.depth[i] = f32::NAN;
                f.normals[i] = [f32::NAN; 3];
                if let Some(c) = miss {
                    f.rgba[i] = c;
                }
            }
        }
        f.stats.hit_pixels = f.count_hits();
        Ok(f)
    }
}

fn must_fail<R: RayCaster>(backend: &mut R, case: &str, precision: Precision) -> Comparison {
    match run_case(backend, case, precision) {
        Ok(r) => panic!(
            "`{}` passed `{case}`: {}",
            backend.name(),
            r.comparison.summary()
        ),
        Err(e) => {
            assert!(
                e.message.contains(case) && e.message.contains("images:"),
                "{}",
                e.message
            );
            *e.comparison
                .expect("the backend rendered, so there is a comparison")
        }
    }
}

fn must_pass<R: RayCaster>(backend: &mut R, case: &str, precision: Precision) {
    if let Err(e) = run_case(backend, case, precision) {
        panic!("`{}` should pass `{case}`:\n{e}", backend.name());
    }
}

#[test]
fn ignoring_perturbations_is_caught() {
    let mut b = NoPerturbations(ReferenceCaster);
    for case in [
        "bumps_and_dents",
        "overlapping_perturbations",
        "straddle_quadtree",
        "quadric_perturbations",
        "paper_16",
    ] {
        let c = must_fail(&mut b, case, Precision::F64);
        assert!(
            !c.depth.is_empty() || !c.mask.is_empty(),
            "{case}: {}",
            c.summary()
        );
    }
    for case in ["sphere", "union", "cone", "paper_0"] {
        must_pass(&mut b, case, Precision::F64);
    }
    // the same mistake on top of a real backend
    let mut cpu = NoPerturbations(fbs_cpu::CpuCaster::new(Some(1)).unwrap());
    must_fail(&mut cpu, "bumps_16", Precision::F64);
}

#[test]
fn late_hits_are_caught() {
    let mut b = LateHits(ReferenceCaster);
    for case in ["sphere", "difference", "perspective_bumps", "plane"] {
        let c = must_fail(&mut b, case, Precision::F64);
        assert!(
            c.mask.is_empty() && !c.depth.is_empty(),
            "{case}: {}",
            c.summary()
        );
    }
    // 10 epsilon = 5e-5 is within the f32 depth tolerance of 1e-4
    must_pass(&mut b, "sphere", Precision::F32);
}

#[test]
fn a_short_depth_range_is_caught() {
    let mut b = ShortRange(ReferenceCaster);
    for case in ["paraboloid", "plane_terrain", "cylinder"] {
        let c = must_fail(&mut b, case, Precision::F64);
        assert!(!c.mask.is_empty(), "{case}: {}", c.summary());
    }
    for case in ["sphere", "bumps_and_dents"] {
        must_pass(&mut b, case, Precision::F64);
    }
}

#[test]
fn wrong_normals_are_caught() {
    let mut b = WrongNormals(ReferenceCaster);
    for case in ["sphere", "nested_csg", "paper_16", "sphere_cut_face"] {
        for precision in [Precision::F32, Precision::F64] {
            let c = must_fail(&mut b, case, precision);
            assert!(
                c.mask.is_empty() && c.depth.is_empty() && !c.normal.is_empty(),
                "{case}: {}",
                c.summary()
            );
        }
    }
}

#[test]
fn a_missed_band_of_silhouette_pixels_is_caught_by_the_cap() {
    for precision in [Precision::F64, Precision::F32] {
        let mut b = MissesSilhouetteBand(precision);
        let c = must_fail(&mut b, "coarse_epsilon", precision);
        // every difference is excused on its own: the cap alone fails the case
        assert!(
            c.mask.is_empty() && c.depth.is_empty() && c.normal.is_empty(),
            "{}",
            c.summary()
        );
        assert!(c.excused_tangent > c.tangent_cap, "{}", c.summary());
        // where the band holds fewer pixels than the cap, the same backend passes, excused
        let r = run_case(&mut b, "bumps_and_dents", precision)
            .unwrap_or_else(|e| panic!("a narrow band should pass:\n{e}"));
        let c = &r.comparison;
        assert!(
            c.excused_tangent > 0 && c.excused_tangent <= c.tangent_cap,
            "{}",
            c.summary()
        );
    }
}

#[test]
fn failures_leave_images_and_name_pixels() {
    let mut b = NoPerturbations(ReferenceCaster);
    let e = run_case(&mut b, "straddle_midlines", Precision::F64).unwrap_err();
    let dir = fbs_tests::check::failure_dir("broken-no-perturbations", "straddle_midlines");
    for f in ["backend.png", "reference.png", "diff.png"] {
        let p = dir.join(f);
        assert!(p.is_file(), "{} missing", p.display());
        assert!(
            e.message.contains(&p.display().to_string()),
            "{}",
            e.message
        );
    }
    assert!(
        e.message.contains("worst depth errors") && e.message.contains("(row "),
        "{}",
        e.message
    );
}

#[test]
#[should_panic(expected = "conformance case `sphere` failed for backend `broken-wrong-normals`")]
fn expect_pass_panics_on_failure() {
    fbs_tests::expect_pass(
        "broken-wrong-normals",
        &mut WrongNormals(ReferenceCaster),
        "sphere",
        Precision::F64,
    );
}

struct Failing(RenderError);

impl RayCaster for Failing {
    fn name(&self) -> &str {
        "failing"
    }
    fn device(&self) -> String {
        "none".into()
    }
    fn render(&mut self, _: &FlatScene, _: &View) -> Result<Frame, RenderError> {
        Err(match &self.0 {
            RenderError::Unavailable { backend, reason } => RenderError::Unavailable {
                backend: backend.clone(),
                reason: reason.clone(),
            },
            e => RenderError::Backend(e.to_string()),
        })
    }
}

#[test]
fn unknown_cases_and_render_errors_fail() {
    assert!(run_case(&mut ReferenceCaster, "no_such_case", Precision::F64).is_err());
    let e = run_case(
        &mut Failing(RenderError::Backend("out of memory".into())),
        "sphere",
        Precision::F32,
    )
    .unwrap_err();
    assert!(
        e.message.contains("out of memory") && !e.unavailable,
        "{}",
        e.message
    );
    let e = run_case(
        &mut Failing(RenderError::Unavailable {
            backend: "gpu".into(),
            reason: "no adapter".into(),
        }),
        "sphere",
        Precision::F32,
    )
    .unwrap_err();
    assert!(
        e.unavailable && e.message.contains("no adapter"),
        "{}",
        e.message
    );
}

#[test]
#[should_panic(expected = "out of memory")]
fn render_errors_panic() {
    fbs_tests::expect_pass(
        "failing",
        &mut Failing(RenderError::Backend("out of memory".into())),
        "sphere",
        Precision::F64,
    );
}
