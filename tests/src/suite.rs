//! The conformance cases: scenes built in code with the fbs-core model API, each with a view.
//!
//! Every case is small enough for CI on two cores (most 64×64 to 160×120, a few bigger). The
//! list is also spelled out in [`crate::backend_suite!`], which makes one `#[test]` per case;
//! a unit test keeps the two lists equal.

use fbs_core::builtin;
use fbs_core::glam::{DAffine3, DVec3};
use fbs_core::{
    Aabb, Camera, Csg, FreeForm, Light, Object, Perturbation, Projection, Quadric, Scene, View,
};

/// One conformance case.
#[derive(Clone, Copy)]
pub struct Case {
    /// Name (a Rust identifier: it names the generated `#[test]`).
    pub name: &'static str,
    /// What it exercises.
    pub about: &'static str,
    /// Builds the scene and the view.
    pub build: fn() -> (Scene, View),
}

impl std::fmt::Debug for Case {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Case")
            .field("name", &self.name)
            .field("about", &self.about)
            .finish()
    }
}

/// Depth precision of most cases: half the f64 depth tolerance, so a backend exact to within
/// the view's epsilon passes with room to spare.
pub const CASE_EPSILON: f64 = 5e-6;

/// All cases, in the order of the macro's list.
pub fn cases() -> &'static [Case] {
    CASES
}

/// The case of this name (of [`cases`] or [`term_color_cases`]).
pub fn case(name: &str) -> Option<&'static Case> {
    CASES
        .iter()
        .chain(TERM_COLOR_CASES)
        .find(|c| c.name == name)
}

/// The cases with per-term colours ([`fbs_core::paint`]), for the backends that draw them:
/// the CPU backend (its own test file) and the GPU backends (the `gpu` suite lines of
/// [`crate::backend_suite!`]). They are not in [`cases`] nor in the macro's main list.
pub fn term_color_cases() -> &'static [Case] {
    TERM_COLOR_CASES
}

/// Where Debian's `pymol-data` puts the peptide of [`term_color_cases`]' `pept_cpk`.
pub const PEPT_PDB: &str = "/usr/share/pymol/data/demo/pept.pdb";

static TERM_COLOR_CASES: &[Case] = &[
    Case {
        name: "colored_bumps",
        about: "a sphere with bumps and dents of their own colours: the base's share and the terms' blend",
        build: colored_bumps,
    },
    Case {
        name: "pept_cpk",
        about: "the 107-atom peptide of pymol-data, one term per atom, CPK colours by element",
        build: pept_cpk,
    },
    Case {
        name: "three_chains",
        about: "3al1 of pymol-data: three chains (a union of three objects on the base -c), colours by residue",
        build: three_chains,
    },
];

/// Where Debian's `pymol-data` puts the three-chain structure of `three_chains`.
pub const THREE_CHAINS_PDB: &str = "/usr/share/pymol/test/dat/3al1.pdb";

fn colored_bumps() -> (Scene, View) {
    let (mut s, v) = bumps_and_dents();
    let n = s.objects[0].form.perturbations.len();
    let palette = [[0.9, 0.1, 0.1], [0.1, 0.8, 0.2], [0.1, 0.2, 0.9]];
    s.objects[0].form.colors = Some(
        (0..n)
            .map(|k| fbs_core::glam::DVec3::from_array(palette[k % 3]))
            .collect(),
    );
    s.name = "colored_bumps".into();
    (s, v)
}

fn three_chains() -> (Scene, View) {
    let scene = fbs_core::molecule::load(
        std::path::Path::new(THREE_CHAINS_PDB),
        &fbs_core::molecule::Options {
            color: fbs_core::molecule::ColorBy::Residue,
            ..Default::default()
        },
    )
    .unwrap_or_else(|e| panic!("{e} (install Debian's pymol-data: .ci/test does)"));
    (scene, view(128, 128))
}

fn pept_cpk() -> (Scene, View) {
    let scene = fbs_core::molecule::load(
        std::path::Path::new(PEPT_PDB),
        &fbs_core::molecule::Options::default(),
    )
    .unwrap_or_else(|e| panic!("{e} (install Debian's pymol-data: .ci/test does)"));
    (scene, view(128, 128))
}

macro_rules! cases {
    ($($name:ident: $about:literal => $build:expr;)*) => {
        static CASES: &[Case] = &[$(Case { name: stringify!($name), about: $about, build: $build }),*];
    };
}

cases! {
    sphere: "the built-in sphere, orthographic" => || (builtin::sphere(), view(64, 64));
    ellipsoid: "an off-centre ellipsoid" => || (single("ellipsoid", ellipsoid_q()), view(80, 64));
    cylinder: "an oblique infinite cylinder, cut by the side faces" => || (single("cylinder", cylinder_q()), view(96, 64));
    plane: "a tilted half-space" => || (single("plane", Quadric::plane(DVec3::new(0.25, 0.4, 1.0), -0.1).unwrap()), view(64, 48));
    cone: "a double cone (raw coefficients)" => || (single("cone", cone_q()), view(72, 72));
    paraboloid: "an elliptic paraboloid leaving through the far face (raw coefficients)" => || (single("paraboloid", paraboloid_q()), view(80, 60));
    hyperboloid_one_sheet: "a hyperboloid of one sheet (raw coefficients)" => || (single("hyp1", hyperboloid1_q()), view(64, 64));
    hyperboloid_two_sheets: "a hyperboloid of two sheets, both cut by the front face (raw coefficients)" => || (single("hyp2", hyperboloid2_q()), view(80, 64));
    sphere_cut_face: "a sphere of radius 1.2: rays start inside, the cut face" => || (single("big", Quadric::sphere(DVec3::ZERO, 1.2)), view(64, 64));
    ellipsoid_srt: "a bumpy ellipsoid scaled, rotated and translated" => || ellipsoid_srt();
    cylinder_rotated: "a rotated, translated cylinder with bumps" => || cylinder_rotated();
    cone_transformed: "a cone scaled, rotated and translated" => || cone_transformed();
    bumps_and_dents: "a sphere with separate bumps and dents" => || bumps_and_dents();
    overlapping_perturbations: "bumps and dents on top of each other" => || overlapping();
    straddle_midlines: "perturbations centred on the image mid-lines x = 0 and y = 0" => || straddle_midlines();
    straddle_quadtree: "small perturbations centred on quadtree tile corners of a 128x128 image" => || straddle_quadtree();
    union: "two overlapping spheres" => || csg2("union", Csg::Union);
    intersection: "sphere and cylinder intersected" => || intersection();
    difference: "a bite out of a sphere: the subtrahend's inside shows" => || difference();
    difference_perturbed: "a bumpy sphere drilled by a bumpy cylinder" => || difference_perturbed();
    nested_csg: "((A | B) - C) & D with perturbations" => || (nested_scene(), view(112, 96));
    halfspace_cut: "an ellipsoid cut by a tilted half-space, with a sphere added" => || halfspace_cut();
    default_union: "three objects without a combine tree" => || default_union();
    perspective_bumps: "perspective camera on bumps-16" => || perspective_bumps();
    perspective_csg: "perspective camera, oblique, on the nested set operations" => || perspective_csg();
    perspective_eye_in_bounds: "perspective camera with the eye inside the bounds" => || perspective_eye_in_bounds();
    perspective_cut_face: "perspective camera, a solid cut open by the bounds" => || perspective_cut_face();
    tiny_7x3: "a 7x3 image (odd, non-square; the middle row is y = 0)" => || (builtin::paper(16), view(7, 3));
    one_pixel: "a 1x1 image" => || (builtin::paper(64), view(1, 1));
    odd_101x67: "an odd-sized image of a drilled bumpy sphere" => || { let (s, _) = difference_perturbed(); (s, view(101, 67)) };
    vga_640x480: "paper-64 at 640x480" => || (builtin::paper(64), view(640, 480));
    paper_0: "paper-0: the bare ellipsoid" => || (builtin::paper(0), view(96, 96));
    paper_16: "paper-16" => || (builtin::paper(16), view(128, 96));
    paper_256: "paper-256" => || (builtin::paper(256), view(128, 128));
    paper_1000: "paper-1000" => || (builtin::paper(1000), view(160, 120));
    bumps_16: "bumps-16" => || (builtin::bumps(16), view(96, 96));
    bumps_1000: "bumps-1000: 1000 overlapping perturbations" => || (builtin::bumps(1000), view(96, 96));
    coarse_epsilon: "bumps-64 with epsilon = 1e-3" => || (builtin::bumps(64), View { epsilon: 1e-3, ..view(80, 80) });
    explicit_bounds: "a bumpy sphere cut open by explicit bounds on several sides" => || explicit_bounds();
    lights_and_background: "two lights and a coloured background" => || lights_and_background();
    plane_terrain: "a tilted plane with bumps and dents" => || plane_terrain();
    quadric_perturbations: "perturbing quadrics that are ellipsoids, cylinders and half-spaces" => || quadric_perturbations();
}

// ---------------------------------------------------------------------------------------------
// Helpers.

fn view(width: u32, height: u32) -> View {
    View {
        epsilon: CASE_EPSILON,
        ..View::new(width, height)
    }
}

fn perspective(eye: DVec3, target: DVec3, fov_y: f64) -> Camera {
    Camera {
        projection: Projection::Perspective {
            eye,
            target,
            up: DVec3::new(0.0, 1.0, 0.0),
            fov_y,
        },
    }
}

fn object(form: FreeForm, color: DVec3) -> Object {
    Object {
        name: None,
        color,
        form,
    }
}

fn single(name: &str, q: Quadric) -> Scene {
    Scene::new(name, vec![Object::new(FreeForm::new(q))])
}

/// A bump (height > 0) or dent (height < 0) of about `height` scene units on a surface whose
/// gradient has magnitude `grad` at `center`: `f = height · grad / r⁶` with `Q = r² - |X - c|²`.
fn bump(center: DVec3, radius: f64, height: f64, grad: f64) -> Perturbation {
    Perturbation {
        quadric: Quadric::sphere(center, radius),
        form_factor: height * grad / radius.powi(6),
    }
}

/// A bump on the sphere of radius `r` about the origin, centred on its front surface above the
/// image point (x, y).
fn sphere_bump(r: f64, x: f64, y: f64, radius: f64, height: f64) -> Perturbation {
    let z = (r * r - x * x - y * y).max(0.0).sqrt();
    bump(DVec3::new(x, y, z), radius, height, 2.0 * r)
}

fn csg(op: fn(Box<Csg>, Box<Csg>) -> Csg, a: Csg, b: Csg) -> Csg {
    op(Box::new(a), Box::new(b))
}

const ORANGE: DVec3 = DVec3::new(0.8, 0.55, 0.35);
const BLUE: DVec3 = DVec3::new(0.35, 0.5, 0.85);
const GREEN: DVec3 = DVec3::new(0.4, 0.75, 0.35);
const GREY: DVec3 = DVec3::new(0.7, 0.7, 0.7);

// ---------------------------------------------------------------------------------------------
// Plain quadrics.

fn ellipsoid_q() -> Quadric {
    Quadric::ellipsoid(DVec3::new(0.1, -0.05, 0.05), DVec3::new(0.75, 0.45, 0.3))
}

fn cylinder_q() -> Quadric {
    Quadric::cylinder(DVec3::new(0.0, 0.1, -0.2), DVec3::new(1.0, 0.35, 0.25), 0.3).unwrap()
}

/// `0.3 (y - 0.05)² - (x - 0.1)² - (z + 0.1)²`: a double cone along y, apex (0.1, 0.05, -0.1).
fn cone_q() -> Quadric {
    Quadric::new([-1.0, 0.3, -1.0, 0.0, 0.0, 0.0, 0.2, -0.03, -0.2, -0.019_25])
}

/// `0.2 - z - 1.5 x² - y² + 0.3 xy + 0.1 y`: the solid below a dome that leaves through z = -1.
fn paraboloid_q() -> Quadric {
    Quadric::new([-1.5, -1.0, 0.0, 0.3, 0.0, 0.0, 0.0, 0.1, -1.0, 0.2])
}

/// `0.09 + 0.5 x² - y² - z² + 0.2 yz`: a waisted tube along x.
fn hyperboloid1_q() -> Quadric {
    Quadric::new([0.5, -1.0, -1.0, 0.0, 0.0, 0.2, 0.0, 0.0, 0.0, 0.09])
}

/// `x² - 0.5 y² - 0.6 z² + 0.1 xy - 0.04`: two solids around the x axis.
fn hyperboloid2_q() -> Quadric {
    Quadric::new([1.0, -0.5, -0.6, 0.1, 0.0, 0.0, 0.0, 0.0, 0.0, -0.04])
}

// ---------------------------------------------------------------------------------------------
// Transforms.

fn ellipsoid_srt() -> (Scene, View) {
    let r = [0.6, 0.35, 0.25];
    let base = Quadric::ellipsoid(DVec3::ZERO, DVec3::from_array(r));
    let mut form = FreeForm::new(base);
    for (c, rad, h) in [
        ([0.0, 0.0, 0.25], 0.12, 0.05),
        ([0.35, 0.15, 0.18], 0.1, -0.03),
        ([-0.3, -0.1, 0.2], 0.15, 0.06),
        ([0.6, 0.0, 0.0], 0.12, 0.04),
    ] {
        let g = base.grad(DVec3::from_array(c)).length();
        form.perturbations
            .push(bump(DVec3::from_array(c), rad, h, g));
    }
    let m = fbs_core::affine_from_srt(
        DVec3::new(1.2, 0.8, 1.0),
        DVec3::new(30.0, -20.0, 50.0),
        DVec3::new(0.1, -0.1, 0.05),
    );
    let s = Scene::new("ellipsoid_srt", vec![object(form.transformed(&m), ORANGE)]);
    (s, view(96, 96))
}

fn cylinder_rotated() -> (Scene, View) {
    let mut form =
        FreeForm::new(Quadric::cylinder(DVec3::ZERO, DVec3::new(0.0, 0.0, 1.0), 0.25).unwrap());
    form.perturbations
        .push(bump(DVec3::new(0.25, 0.0, 0.3), 0.1, 0.04, 0.5));
    form.perturbations
        .push(bump(DVec3::new(0.0, 0.25, -0.2), 0.12, -0.03, 0.5));
    let m = fbs_core::affine_from_srt(
        DVec3::new(1.0, 1.3, 1.0),
        DVec3::new(60.0, 20.0, 10.0),
        DVec3::new(0.1, 0.05, 0.0),
    );
    (
        Scene::new(
            "cylinder_rotated",
            vec![object(form.transformed(&m), GREEN)],
        ),
        view(80, 80),
    )
}

fn cone_transformed() -> (Scene, View) {
    let m = fbs_core::affine_from_srt(
        DVec3::new(1.0, 1.5, 0.8),
        DVec3::new(20.0, 0.0, 35.0),
        DVec3::new(0.05, -0.1, 0.0),
    );
    let form = FreeForm::new(cone_q()).transformed(&m);
    (
        Scene::new("cone_transformed", vec![object(form, BLUE)]),
        view(72, 72),
    )
}

// ---------------------------------------------------------------------------------------------
// Perturbations.

fn bumps_and_dents() -> (Scene, View) {
    let r = 0.7;
    let mut form = FreeForm::new(Quadric::sphere(DVec3::ZERO, r));
    for (x, y, rad, h) in [
        (0.3, 0.3, 0.2, 0.08),
        (-0.35, 0.25, 0.18, -0.05),
        (0.0, -0.4, 0.25, 0.1),
        (-0.3, -0.3, 0.15, -0.04),
        (0.45, -0.2, 0.12, 0.05),
        (0.62, 0.25, 0.15, 0.06),
    ] {
        form.perturbations.push(sphere_bump(r, x, y, rad, h));
    }
    (
        Scene::new("bumps_and_dents", vec![object(form, ORANGE)]),
        view(96, 96),
    )
}

fn overlapping() -> (Scene, View) {
    let r = 0.65;
    let mut form = FreeForm::new(Quadric::sphere(DVec3::ZERO, r));
    for (x, y, rad, h) in [
        (0.0, 0.0, 0.3, 0.1),
        (0.05, 0.02, 0.2, -0.08),
        (0.12, -0.05, 0.25, 0.07),
        (-0.1, 0.1, 0.22, 0.05),
        (0.0, 0.0, 0.1, -0.04),
        (0.3, 0.3, 0.3, -0.05),
        (0.35, 0.25, 0.15, 0.06),
    ] {
        form.perturbations.push(sphere_bump(r, x, y, rad, h));
    }
    (
        Scene::new("overlapping", vec![object(form, BLUE)]),
        view(96, 96),
    )
}

fn straddle_midlines() -> (Scene, View) {
    let r = 0.8;
    let mut form = FreeForm::new(Quadric::sphere(DVec3::ZERO, r));
    for (x, y, rad, h) in [
        (0.0, 0.0, 0.15, 0.05),
        (0.0, 0.45, 0.12, -0.03),
        (0.45, 0.0, 0.12, 0.04),
        (0.0, -0.4, 0.1, 0.03),
        (-0.5, 0.0, 0.14, -0.04),
        (0.0, 0.8, 0.1, 0.04),
    ] {
        form.perturbations.push(sphere_bump(r, x, y, rad, h));
    }
    (
        Scene::new("straddle_midlines", vec![object(form, ORANGE)]),
        view(64, 64),
    )
}

fn straddle_quadtree() -> (Scene, View) {
    // 128x128: 16-pixel tiles are 0.25 scene units wide, so tile corners lie on multiples of 0.25.
    let r = 0.85;
    let mut form = FreeForm::new(Quadric::sphere(DVec3::ZERO, r));
    for (i, (x, y)) in [
        (0.25, 0.25),
        (-0.5, 0.25),
        (0.5, -0.5),
        (-0.25, -0.75),
        (0.75, 0.0),
        (-0.25, 0.5),
        (0.125, -0.125),
    ]
    .into_iter()
    .enumerate()
    {
        let h = if i % 2 == 0 { 0.02 } else { -0.015 };
        form.perturbations.push(sphere_bump(r, x, y, 0.06, h));
    }
    (
        Scene::new("straddle_quadtree", vec![object(form, GREY)]),
        view(128, 128),
    )
}

fn plane_terrain() -> (Scene, View) {
    let base = Quadric::plane(DVec3::new(0.1, -0.6, 1.0), -0.1).unwrap();
    let mut form = FreeForm::new(base);
    let g = base.grad(DVec3::ZERO).length();
    for (i, (x, y)) in [
        (-0.6, -0.3),
        (0.0, 0.0),
        (0.5, 0.4),
        (0.7, -0.5),
        (-0.3, 0.6),
        (0.2, -0.7),
    ]
    .into_iter()
    .enumerate()
    {
        // the plane's point above (x, y): 0.1 x - 0.6 y + z = -0.1
        let z = -0.1 - 0.1 * x + 0.6 * y;
        let h = if i % 2 == 0 { 0.1 } else { -0.08 };
        form.perturbations
            .push(bump(DVec3::new(x, y, z), 0.25, h, g));
    }
    (
        Scene::new("plane_terrain", vec![object(form, GREEN)]),
        view(96, 72),
    )
}

fn quadric_perturbations() -> (Scene, View) {
    let r = 0.7;
    let base = Quadric::sphere(DVec3::ZERO, r);
    let mut form = FreeForm::new(base);
    // an ellipsoidal bump, a cylinder-shaped groove (bounded by the sphere's extent) and a
    // half-space swelling of the lower part; centres on the sphere's surface
    let c = [0.2, 0.3, 0.6];
    let e = Quadric::ellipsoid(DVec3::from_array(c), DVec3::new(0.25, 0.1, 0.15));
    form.perturbations.push(Perturbation {
        quadric: e,
        form_factor: 0.1 * 1.4 / e.eval(DVec3::from_array(c)).powi(3),
    });
    form.perturbations.push(Perturbation {
        quadric: Quadric::cylinder(DVec3::new(-0.2, 0.0, 0.67), DVec3::new(0.3, 1.0, 0.0), 0.07)
            .unwrap(),
        form_factor: -0.04 * 1.4 / 0.07f64.powi(6),
    });
    form.perturbations.push(Perturbation {
        quadric: Quadric::plane(DVec3::new(0.0, 1.0, 0.0), -0.3).unwrap(),
        form_factor: 2.0,
    });
    (
        Scene::new("quadric_perturbations", vec![object(form, ORANGE)]),
        view(96, 96),
    )
}

// ---------------------------------------------------------------------------------------------
// Set operations.

fn csg2(name: &str, op: fn(Box<Csg>, Box<Csg>) -> Csg) -> (Scene, View) {
    let a = object(
        FreeForm::new(Quadric::sphere(DVec3::new(-0.25, 0.05, 0.0), 0.55)),
        ORANGE,
    );
    let b = object(
        FreeForm::new(Quadric::sphere(DVec3::new(0.3, -0.1, 0.15), 0.45)),
        BLUE,
    );
    let mut s = Scene::new(name, vec![a, b]);
    s.combine = Some(csg(op, Csg::Object(0), Csg::Object(1)));
    (s, view(96, 72))
}

fn intersection() -> (Scene, View) {
    let a = object(FreeForm::new(Quadric::sphere(DVec3::ZERO, 0.75)), ORANGE);
    let b = object(
        FreeForm::new(
            Quadric::cylinder(DVec3::new(0.05, 0.0, 0.0), DVec3::new(0.1, 1.0, 0.2), 0.5).unwrap(),
        ),
        BLUE,
    );
    let mut s = Scene::new("intersection", vec![a, b]);
    s.combine = Some(csg(Csg::Intersection, Csg::Object(0), Csg::Object(1)));
    (s, view(80, 80))
}

fn difference() -> (Scene, View) {
    let a = object(FreeForm::new(Quadric::sphere(DVec3::ZERO, 0.7)), ORANGE);
    let b = object(
        FreeForm::new(Quadric::sphere(DVec3::new(0.35, 0.3, 0.45), 0.4)),
        BLUE,
    );
    let mut s = Scene::new("difference", vec![a, b]);
    s.combine = Some(csg(Csg::Difference, Csg::Object(0), Csg::Object(1)));
    (s, view(80, 80))
}

fn difference_perturbed() -> (Scene, View) {
    let r = 0.7;
    let mut body = FreeForm::new(Quadric::sphere(DVec3::ZERO, r));
    body.perturbations
        .push(sphere_bump(r, 0.35, 0.3, 0.2, 0.06));
    body.perturbations
        .push(sphere_bump(r, -0.4, -0.2, 0.2, -0.05));
    let mut drill =
        FreeForm::new(Quadric::cylinder(DVec3::ZERO, DVec3::new(0.3, 0.2, 1.0), 0.22).unwrap());
    drill
        .perturbations
        .push(bump(DVec3::new(0.08, 0.05, 0.4), 0.12, 0.03, 0.44));
    drill
        .perturbations
        .push(bump(DVec3::new(-0.15, 0.1, 0.6), 0.1, -0.02, 0.44));
    let mut s = Scene::new(
        "difference_perturbed",
        vec![object(body, ORANGE), object(drill, BLUE)],
    );
    s.combine = Some(csg(Csg::Difference, Csg::Object(0), Csg::Object(1)));
    (s, view(96, 96))
}

/// `((A | B) - C) & D`: A a bumpy sphere, B an ellipsoid, C a cylinder, D a half-space.
fn nested_scene() -> Scene {
    let mut a = FreeForm::new(Quadric::sphere(DVec3::new(-0.2, 0.1, 0.0), 0.55));
    a.perturbations
        .push(bump(DVec3::new(-0.2, 0.45, 0.42), 0.15, 0.05, 1.1));
    a.perturbations
        .push(bump(DVec3::new(-0.55, 0.1, 0.3), 0.15, -0.04, 1.1));
    let b = FreeForm::new(Quadric::ellipsoid(
        DVec3::new(0.35, -0.15, 0.0),
        DVec3::new(0.45, 0.3, 0.35),
    ));
    let c = FreeForm::new(
        Quadric::cylinder(DVec3::new(0.1, 0.0, 0.0), DVec3::new(0.2, -0.3, 1.0), 0.18).unwrap(),
    );
    let d = FreeForm::new(Quadric::plane(DVec3::new(0.4, 1.0, 0.3), 0.35).unwrap());
    let mut s = Scene::new(
        "nested_csg",
        vec![
            object(a, ORANGE),
            object(b, BLUE),
            object(c, GREEN),
            object(d, GREY),
        ],
    );
    let ab = csg(Csg::Union, Csg::Object(0), Csg::Object(1));
    let abc = csg(Csg::Difference, ab, Csg::Object(2));
    s.combine = Some(csg(Csg::Intersection, abc, Csg::Object(3)));
    s
}

fn halfspace_cut() -> (Scene, View) {
    let e = object(
        FreeForm::new(Quadric::ellipsoid(DVec3::ZERO, DVec3::new(0.7, 0.5, 0.45))),
        ORANGE,
    );
    let h = object(
        FreeForm::new(Quadric::plane(DVec3::new(0.3, 0.5, 0.8), 0.1).unwrap()),
        GREY,
    );
    let s2 = object(
        FreeForm::new(Quadric::sphere(DVec3::new(0.45, 0.35, 0.0), 0.25)),
        BLUE,
    );
    let mut s = Scene::new("halfspace_cut", vec![e, h, s2]);
    s.combine = Some(csg(
        Csg::Union,
        csg(Csg::Intersection, Csg::Object(0), Csg::Object(1)),
        Csg::Object(2),
    ));
    (s, view(80, 64))
}

fn default_union() -> (Scene, View) {
    let mut a = FreeForm::new(Quadric::sphere(DVec3::new(-0.5, 0.0, 0.0), 0.4));
    a.perturbations.push(
        sphere_bump(0.4, 0.0, 0.1, 0.15, 0.04)
            .transformed(&DAffine3::from_translation(DVec3::new(-0.5, 0.0, 0.0))),
    );
    let b = FreeForm::new(Quadric::ellipsoid(
        DVec3::new(0.2, 0.1, -0.1),
        DVec3::new(0.35, 0.5, 0.3),
    ));
    let c = FreeForm::new(Quadric::sphere(DVec3::new(0.75, -0.3, 0.2), 0.3));
    let s = Scene::new(
        "default_union",
        vec![object(a, ORANGE), object(b, BLUE), object(c, GREEN)],
    );
    (s, view(96, 64))
}

// ---------------------------------------------------------------------------------------------
// Cameras, bounds, lights.

fn perspective_bumps() -> (Scene, View) {
    let v = View {
        camera: perspective(DVec3::new(0.3, 0.4, 3.0), DVec3::ZERO, 40.0),
        ..view(80, 60)
    };
    (builtin::bumps(16), v)
}

fn perspective_csg() -> (Scene, View) {
    let v = View {
        camera: perspective(DVec3::new(2.2, 1.5, 2.0), DVec3::new(0.0, 0.0, 0.0), 45.0),
        ..view(96, 72)
    };
    (nested_scene(), v)
}

fn perspective_eye_in_bounds() -> (Scene, View) {
    let r = 0.45;
    let mut form = FreeForm::new(Quadric::sphere(DVec3::ZERO, r));
    form.perturbations
        .push(sphere_bump(r, 0.1, 0.1, 0.12, 0.04));
    form.perturbations
        .push(sphere_bump(r, -0.2, 0.0, 0.1, -0.03));
    let v = View {
        camera: perspective(DVec3::new(0.2, 0.1, 0.95), DVec3::ZERO, 70.0),
        ..view(64, 64)
    };
    (Scene::new("eye_in_bounds", vec![object(form, ORANGE)]), v)
}

fn perspective_cut_face() -> (Scene, View) {
    let mut form = FreeForm::new(Quadric::sphere(DVec3::new(0.3, 0.2, 0.3), 1.0));
    form.perturbations
        .push(bump(DVec3::new(0.3, 0.2, 1.0), 0.3, 0.05, 2.0));
    let v = View {
        camera: perspective(DVec3::new(2.0, 1.2, 3.0), DVec3::ZERO, 50.0),
        ..view(80, 64)
    };
    (
        Scene::new("perspective_cut_face", vec![object(form, GREEN)]),
        v,
    )
}

fn explicit_bounds() -> (Scene, View) {
    let r = 0.8;
    let mut form = FreeForm::new(Quadric::sphere(DVec3::ZERO, r));
    form.perturbations.push(sphere_bump(r, 0.2, 0.2, 0.2, 0.06));
    form.perturbations
        .push(sphere_bump(r, -0.2, -0.3, 0.2, -0.05));
    let mut s = Scene::new("explicit_bounds", vec![object(form, ORANGE)]);
    s.bounds = Some(Aabb {
        min: DVec3::new(-0.6, -0.5, -0.4),
        max: DVec3::new(0.7, 0.6, 0.45),
    });
    (s, view(80, 80))
}

fn lights_and_background() -> (Scene, View) {
    let (mut s, v) = csg2("lights_and_background", Csg::Union);
    s.lights = vec![
        Light::new(DVec3::new(-0.4, 0.5, 1.0), 0.7).unwrap(),
        Light::new(DVec3::new(0.8, -0.2, 0.5), 0.5).unwrap(),
    ];
    s.render.background = DVec3::new(0.1, 0.15, 0.2);
    (s, v)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_are_unique_identifiers() {
        let mut names: Vec<&str> = CASES.iter().map(|c| c.name).collect();
        assert!(names.len() >= 30);
        for n in &names {
            assert!(
                n.chars().all(|c| c.is_ascii_alphanumeric() || c == '_'),
                "{n}"
            );
        }
        names.sort();
        names.dedup();
        assert_eq!(names.len(), CASES.len());
    }

    #[test]
    fn every_case_lowers() {
        for c in CASES {
            let (s, v) = (c.build)();
            fbs_core::FlatScene::lower(&s).unwrap_or_else(|e| panic!("{}: {e}", c.name));
            assert!(v.width >= 1 && v.height >= 1 && v.epsilon > 0.0);
        }
    }
}
