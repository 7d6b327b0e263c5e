//! `fbs-bench stability`: scenes where ray solvers are known to fail, each with the reason.
//!
//! Every scene is built in code for the requested image size (some place a feature exactly on
//! one pixel's ray) and rendered with each method of [`stability_methods`] plus the GPU
//! backends that start here; each frame is compared with the exact reference
//! ([`crate::accuracy::errors`]). Rows go to `DIR/stability.csv` (same columns as
//! `accuracy.csv`), the chart to `stability.svg`/`.png`, and for every scene where some method
//! differs from the reference, the worst one's image beside the reference's and a mask
//! difference (red: missed, blue: false hit, yellow: depth off by more than 1e-3) to
//! `worst-<scene>-<method>.png`.

use std::path::{Path, PathBuf};

use fbs_core::glam::DVec3;
use fbs_core::{
    Camera, Csg, FlatScene, Frame, FreeForm, Object, Perturbation, Projection, Quadric, Scene, View,
};
use fbs_cpu::Method;
use fbs_tests::Reference;

use crate::accuracy::{errors, format_rows, timed, ErrRow, Errors, MethodRun};
use crate::BenchError;

/// One stability scene.
#[derive(Clone, Copy)]
pub struct StabilityScene {
    /// Name (file-name safe).
    pub name: &'static str,
    /// Why a method may fail here, in one sentence.
    pub why: &'static str,
    /// Builds the scene and view for an image size.
    pub build: fn(u32, u32) -> (Scene, View),
}

impl std::fmt::Debug for StabilityScene {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("StabilityScene")
            .field("name", &self.name)
            .finish()
    }
}

/// The CPU methods of the stability study.
pub fn stability_methods() -> Vec<MethodRun> {
    vec![
        MethodRun {
            method: Method::Taylor,
            epsilon: 1e-5,
        },
        MethodRun {
            method: Method::Interval,
            epsilon: 1e-5,
        },
        MethodRun {
            method: Method::March { steps: 256 },
            epsilon: 1e-5,
        },
        MethodRun {
            method: Method::Sphere {
                factor: 1.0,
                max_steps: 512,
            },
            epsilon: 1e-5,
        },
        MethodRun {
            method: Method::Sphere {
                factor: 0.5,
                max_steps: 512,
            },
            epsilon: 1e-5,
        },
    ]
}

/// The stability scenes.
pub fn scenes() -> &'static [StabilityScene] {
    SCENES
}

static SCENES: &[StabilityScene] = &[
    StabilityScene {
        name: "thin-plate",
        why: "a disk 0.002 thick (|n.X| <= 0.001, tilted 20 degrees), thinner than a 256-step march step of 2/256: fixed-step marching can step over it without a sign change",
        build: thin_plate,
    },
    StabilityScene {
        name: "sub-pixel-spike",
        why: "a bump of radius 0.002 and height 0.05 on a sphere, narrower than a pixel and centred on one pixel's ray: its form factor (~1e14) makes every Lipschitz bound of its tile huge, so sphere tracing crawls there",
        build: sub_pixel_spike,
    },
    StabilityScene {
        name: "grazing-plane",
        why: "a half-space tilted 89 degrees away from facing the viewer: rays meet it at 1 degree incidence, F changes slowly along them and the hit depth jumps by about 57 pixel widths per pixel",
        build: grazing_plane,
    },
    StabilityScene {
        name: "silhouette",
        why: "a perspective close-up (fov 1 degree) of a sphere's rim: near-tangent rays have a sign change over a very short segment and a tiny |F| over a long one",
        build: silhouette,
    },
    StabilityScene {
        name: "steep-form-factor",
        why: "a sphere with a bump of form factor 4e4 on a small quadric: a steep, narrow ridge whose gradient is hundreds of times the base's, so a global Lipschitz bound is loose and a halved one overshoots",
        build: steep_form_factor,
    },
    StabilityScene {
        name: "tangent-ray",
        why: "a sphere placed so that one pixel's ray touches it exactly (a double root: F <= 0 on both sides, no sign change), and its neighbours pass within a pixel",
        build: tangent_ray,
    },
    StabilityScene {
        name: "rotated-quadric",
        why: "a long thin ellipsoid rotated about two axes: the cross terms make interval arithmetic on the monomials over-estimate much more than the Taylor form about the cell centre",
        build: rotated_quadric,
    },
    StabilityScene {
        name: "far-sphere",
        why: "a sphere of radius 1000 centred at (0, 0, -1000.5), only its cap in view: coefficients of 2e3 and 1e3 cancel to values of 1e-3, beyond f32 (GPU) precision",
        build: far_sphere,
    },
    StabilityScene {
        name: "cone-apex",
        why: "a double cone seen from the side with its apex on one pixel's ray: the gradient vanishes at the apex, so Newton steps and distance estimates |F|/|grad F| break down",
        build: cone_apex,
    },
    StabilityScene {
        name: "hyperboloid-neck",
        why: "a hyperboloid of one sheet with a neck of radius 0.002: near the neck the gradient is tiny (2e-3) and the two sheets nearly touch",
        build: hyperboloid_neck,
    },
    StabilityScene {
        name: "thousand-on-one-spot",
        why: "a sphere with 1000 bumps and dents all centred on one surface point: enclosures sum 1000 terms of alternating sign, so they are loose and the subdivision goes deep",
        build: thousand_on_one_spot,
    },
    StabilityScene {
        name: "four-thousand-on-one-spot",
        why: "the same with 4000 bumps and dents: more terms than a GPU tile's list holds, so every ray there sums all 4000 on every segment",
        build: four_thousand_on_one_spot,
    },
];

fn obj(form: FreeForm, color: DVec3) -> Object {
    Object {
        name: None,
        color,
        form,
    }
}

fn single(name: &str, form: FreeForm, w: u32, h: u32) -> (Scene, View) {
    (
        Scene::new(name, vec![obj(form, DVec3::new(0.8, 0.55, 0.35))]),
        View::new(w, h),
    )
}

/// The x of column c and y of row r of the orthographic camera (docs/conventions.md).
fn pixel_xy(w: u32, h: u32, c: u32, r: u32) -> (f64, f64) {
    let a = w as f64 / h as f64;
    (
        a * (-1.0 + (2.0 * c as f64 + 1.0) / w as f64),
        1.0 - (2.0 * r as f64 + 1.0) / h as f64,
    )
}

fn thin_plate(w: u32, h: u32) -> (Scene, View) {
    // slab t^2 - (n.X)^2 >= 0 with n tilted 20 degrees about x, intersected with a sphere.
    let th = 0.001f64;
    let (s, c) = 20f64.to_radians().sin_cos();
    let n = [0.0, s, c];
    let slab = Quadric::new([
        -n[0] * n[0],
        -n[1] * n[1],
        -n[2] * n[2],
        -2.0 * n[0] * n[1],
        -2.0 * n[0] * n[2],
        -2.0 * n[1] * n[2],
        0.0,
        0.0,
        0.0,
        th * th,
    ]);
    let disk = Quadric::sphere(DVec3::new(0.0, 0.0, 0.0), 0.7);
    let mut scene = Scene::new(
        "thin-plate",
        vec![
            obj(FreeForm::new(slab), DVec3::new(0.8, 0.55, 0.35)),
            obj(FreeForm::new(disk), DVec3::new(0.8, 0.55, 0.35)),
        ],
    );
    scene.combine = Some(Csg::Intersection(
        Box::new(Csg::Object(0)),
        Box::new(Csg::Object(1)),
    ));
    (scene, View::new(w, h))
}

fn bump(center: DVec3, radius: f64, height: f64, grad: f64) -> Perturbation {
    Perturbation {
        quadric: Quadric::sphere(center, radius),
        form_factor: height * grad / radius.powi(6),
    }
}

fn sub_pixel_spike(w: u32, h: u32) -> (Scene, View) {
    let r = 0.6;
    let (x, y) = pixel_xy(w, h, w / 2 + w / 8, h / 2 - h / 8);
    let z = (r * r - x * x - y * y).sqrt();
    let mut form = FreeForm::new(Quadric::sphere(DVec3::ZERO, r));
    form.perturbations
        .push(bump(DVec3::new(x, y, z), 0.002, 0.05, 2.0 * r));
    single("sub-pixel-spike", form, w, h)
}

fn grazing_plane(w: u32, h: u32) -> (Scene, View) {
    // normal 1 degree away from the image plane: n = (cos 1, 0, sin 1), F = -(n.X) + 0.0
    let (s, c) = 1f64.to_radians().sin_cos();
    let q = Quadric::plane(DVec3::new(c, 0.0, s), 0.1).expect("non-zero normal");
    single("grazing-plane", FreeForm::new(q), w, h)
}

fn silhouette(w: u32, h: u32) -> (Scene, View) {
    let r = 0.6;
    let (scene, _) = single(
        "silhouette",
        FreeForm::new(Quadric::sphere(DVec3::ZERO, r)),
        w,
        h,
    );
    let camera = Camera {
        projection: Projection::Perspective {
            eye: DVec3::new(r, 0.0, 3.0),
            target: DVec3::new(r, 0.0, 0.0),
            up: DVec3::new(0.0, 1.0, 0.0),
            fov_y: 1.0,
        },
    };
    let scene = Scene {
        camera,
        bounds: Some(fbs_core::Aabb::CUBE),
        ..scene
    };
    (
        scene,
        View {
            camera,
            ..View::new(w, h)
        },
    )
}

fn steep_form_factor(w: u32, h: u32) -> (Scene, View) {
    let r = 0.5;
    let mut form = FreeForm::new(Quadric::sphere(DVec3::ZERO, r));
    form.perturbations.push(Perturbation {
        quadric: Quadric::sphere(DVec3::new(0.15, 0.1, r), 0.15),
        form_factor: 4e4,
    });
    single("steep-form-factor", form, w, h)
}

fn tangent_ray(w: u32, h: u32) -> (Scene, View) {
    let r = 0.5;
    let (x, y) = pixel_xy(w, h, (3 * w) / 4, h / 2);
    let form = FreeForm::new(Quadric::sphere(DVec3::new(x - r, y, 0.0), r));
    single("tangent-ray", form, w, h)
}

fn rotated_quadric(w: u32, h: u32) -> (Scene, View) {
    let m = fbs_core::affine_from_srt(DVec3::ONE, DVec3::new(35.0, 45.0, 25.0), DVec3::ZERO);
    let form =
        FreeForm::new(Quadric::ellipsoid(DVec3::ZERO, DVec3::new(0.9, 0.06, 0.04))).transformed(&m);
    single("rotated-quadric", form, w, h)
}

fn far_sphere(w: u32, h: u32) -> (Scene, View) {
    single(
        "far-sphere",
        FreeForm::new(Quadric::sphere(DVec3::new(0.0, 0.0, -1000.5), 1000.0)),
        w,
        h,
    )
}

fn cone_apex(w: u32, h: u32) -> (Scene, View) {
    // 0.25 (x - x0)^2 - (y - y0)^2 - z^2: a double cone along x, apex on a pixel ray.
    let (x0, y0) = pixel_xy(w, h, w / 2, h / 2);
    let q = Quadric::new([0.25, -1.0, -1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
        .translated(DVec3::new(x0, y0, 0.0));
    single("cone-apex", FreeForm::new(q), w, h)
}

fn hyperboloid_neck(w: u32, h: u32) -> (Scene, View) {
    // n^2 + 0.25 x^2 - y^2 - z^2: a waisted tube along x, neck radius n = 0.002.
    let n = 0.002f64;
    let q = Quadric::new([0.25, -1.0, -1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, n * n]);
    single("hyperboloid-neck", FreeForm::new(q), w, h)
}

/// A sphere with `n` bumps and dents of alternating sign, all centred on one surface point.
fn many_on_one_spot(name: &str, n: usize, w: u32, h: u32) -> (Scene, View) {
    let r = 0.6;
    let c = [0.1, 0.1, (r * r - 0.02f64).sqrt()];
    let mut form = FreeForm::new(Quadric::sphere(DVec3::ZERO, r));
    for k in 0..n {
        let rad = 0.1 + 0.15 * (k as f64 / n as f64);
        let height = if k % 2 == 0 { 0.02 } else { -0.0199 };
        form.perturbations
            .push(bump(DVec3::from_array(c), rad, height, 2.0 * r));
    }
    single(name, form, w, h)
}

fn thousand_on_one_spot(w: u32, h: u32) -> (Scene, View) {
    many_on_one_spot("thousand-on-one-spot", 1000, w, h)
}

fn four_thousand_on_one_spot(w: u32, h: u32) -> (Scene, View) {
    many_on_one_spot("four-thousand-on-one-spot", 4000, w, h)
}

/// Options of a stability run.
#[derive(Clone, Debug)]
pub struct StabilityOptions {
    /// Image size.
    pub size: (u32, u32),
    /// Output folder.
    pub out: PathBuf,
    /// Timed frames per point.
    pub frames: u32,
    /// CPU threads.
    pub threads: usize,
    /// GPU backends to try (registry names).
    pub gpu: Vec<String>,
    /// Only these scenes (empty: all).
    pub only: Vec<String>,
    /// The command line, for the README.
    pub command: String,
}

/// Run the stability suite; rows are also written to `DIR/stability.csv`.
pub fn run(o: &StabilityOptions) -> Result<Vec<ErrRow>, BenchError> {
    std::fs::create_dir_all(&o.out).map_err(|e| BenchError::io(&o.out, e))?;
    let (mut gpus, mut skipped) = crate::backends::start(&o.gpu);
    // Peer renderers (cargo feature `peers`) run on the same threads as the CPU methods.
    let (peers, peers_skipped) = crate::backends::start_peers(o.threads);
    gpus.extend(peers);
    skipped.extend(peers_skipped);
    for s in &skipped {
        eprintln!("stability: backend {} skipped: {}", s.name, s.reason);
    }
    let mut rows = Vec::new();
    let mut worst_files = Vec::new();
    for sc in scenes() {
        if !o.only.is_empty() && !o.only.iter().any(|n| n == sc.name) {
            continue;
        }
        let (scene, view) = (sc.build)(o.size.0, o.size.1);
        let flat = FlatScene::lower(&scene)?;
        let reference =
            Reference::render(&flat, &view).map_err(|e| BenchError::Usage(e.to_string()))?;
        let mut frames: Vec<(String, Frame)> = Vec::new();
        let mut push = |rows: &mut Vec<ErrRow>,
                        method: String,
                        param: String,
                        backend: String,
                        res: Result<(Frame, f64), String>| {
            let mut row = ErrRow {
                scene: sc.name.into(),
                method: method.clone(),
                param,
                series: method.clone(),
                backend,
                width: o.size.0,
                height: o.size.1,
                ms: f64::NAN,
                errors: Errors::default(),
                note: String::new(),
            };
            match res {
                Ok((f, ms)) => {
                    row.ms = ms;
                    row.errors = errors(&reference, &f);
                    frames.push((method, f));
                }
                Err(e) => row.note = e,
            }
            eprintln!(
                "{:<20} {:<15} {:>9.2} ms  missed {:>5}  false {:>5}  max depth {:.2e} {}",
                row.scene,
                row.method,
                row.ms,
                row.errors.missed,
                row.errors.false_hits,
                row.errors.max_depth_error,
                row.note
            );
            rows.push(row);
        };
        for m in stability_methods() {
            let view = View {
                epsilon: m.epsilon,
                ..view
            };
            let res = crate::backends::open_cpu(o.threads, m.method)
                .and_then(|mut c| timed(c.as_mut(), &flat, &view, o.frames));
            push(
                &mut rows,
                m.label(),
                m.param(),
                format!("{}{}", crate::backends::cpu_name(), o.threads),
                res,
            );
        }
        for g in gpus.iter_mut() {
            let res = match std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                timed(g.caster.as_mut(), &flat, &view, o.frames)
            })) {
                Ok(r) => r,
                Err(p) => Err(format!("panicked: {}", crate::backends::panic_message(&p))),
            };
            // a peer renders a voxel grid of the image's size and its height in depth
            let peer = crate::backends::get(&g.name)
                .is_some_and(|b| b.role == crate::backends::Role::Peer);
            let param = if peer {
                format!("voxels={}x{}x{}", view.width, view.height, view.height)
            } else {
                "eps=1e-5".into()
            };
            push(&mut rows, g.name.clone(), param, g.name.clone(), res);
        }
        // The worst method of this scene, if any differs from the reference.
        let scene_rows: Vec<&ErrRow> = rows
            .iter()
            .filter(|r| r.scene == sc.name && r.note.is_empty())
            .collect();
        if let Some(worst) = scene_rows
            .iter()
            .filter(|r| r.errors.mask_errors() > 0 || r.errors.max_depth_error > 1e-3)
            .max_by(|a, b| {
                (a.errors.mask_errors(), a.errors.max_depth_error)
                    .partial_cmp(&(b.errors.mask_errors(), b.errors.max_depth_error))
                    .unwrap_or(std::cmp::Ordering::Equal)
            })
        {
            if let Some((_, f)) = frames.iter().find(|(m, _)| *m == worst.method) {
                let path = o
                    .out
                    .join(format!("worst-{}-{}.png", sc.name, worst.method));
                write_triptych(&path, &reference, f)?;
                worst_files.push(path);
            }
        }
        crate::write_atomic(&o.out.join("stability.csv"), format_rows(&rows)?.as_bytes())?;
    }
    crate::write_atomic(&o.out.join("stability.csv"), format_rows(&rows)?.as_bytes())?;
    write_readme(&o.out, o, &rows, &skipped)?;
    Ok(rows)
}

/// `[backend | reference | difference]` side by side: in the difference, red where the backend
/// misses, blue where it hits and the reference does not, yellow where the depths differ by
/// more than 1e-3, grey where both hit and agree.
pub fn write_triptych(path: &Path, reference: &Reference, frame: &Frame) -> Result<(), BenchError> {
    let (w, h) = (frame.width as usize, frame.height as usize);
    let gap = 4usize;
    let tw = 3 * w + 2 * gap;
    let mut rgba = vec![[255u8, 255, 255, 255]; tw * h];
    for r in 0..h {
        for c in 0..w {
            let i = r * w + c;
            rgba[r * tw + c] = frame.rgba[i];
            rgba[r * tw + w + gap + c] = reference.frame.rgba[i];
            let d = frame.depth[i];
            let diff = match (&reference.pixels[i], d.is_nan()) {
                (Some(_), true) => [230, 30, 30, 255],
                (None, false) => [40, 90, 240, 255],
                (Some(hit), false) if (d as f64 - hit.t).abs() > 1e-3 => [240, 200, 20, 255],
                (Some(_), false) => [110, 110, 110, 255],
                (None, true) => [0, 0, 0, 255],
            };
            rgba[r * tw + 2 * (w + gap) + c] = diff;
        }
    }
    let png = fbs_core::output::encode_png(tw as u32, h as u32, &rgba).map_err(|msg| {
        BenchError::Plot {
            path: path.into(),
            msg,
        }
    })?;
    crate::write_atomic(path, &png)
}

fn write_readme(
    dir: &Path,
    o: &StabilityOptions,
    rows: &[ErrRow],
    skipped: &[crate::backends::Skipped],
) -> Result<(), BenchError> {
    let rev = crate::meta::git_revision()
        .map(|r| r.to_string())
        .unwrap_or_else(|| "unknown".into());
    let mut s = format!(
        "# fbs-bench stability\n\n- command: `{}`\n- git revision: {rev}\n- machine: {} ({}, {} logical CPUs), load average {}\n- date (UTC): {}\n- image: {}x{}, CPU threads: {}, timed frames: {} (median, after one warm-up)\n",
        o.command,
        crate::meta::hostname(),
        fbs_cpu::cpu_model(),
        crate::meta::threads(),
        crate::meta::load_average().unwrap_or_else(|| "unknown".into()),
        crate::meta::UtcTime::now().iso(),
        o.size.0,
        o.size.1,
        o.threads,
        o.frames
    );
    for sk in skipped {
        s.push_str(&format!("- backend `{}` not run: {}\n", sk.name, sk.reason));
    }
    s.push_str("\n## Scenes\n\n");
    for sc in scenes() {
        s.push_str(&format!("- **{}**: {}.\n", sc.name, sc.why));
    }
    s.push_str("\nImages `worst-<scene>-<method>.png`: the method's frame, the reference, and the difference (red missed, blue false hit, yellow depth off by > 1e-3).\n\n");
    s.push_str(&crate::accuracy::table(rows));
    crate::write_atomic(&dir.join("README.md"), s.as_bytes())
}

/// `fbs-bench stability`: run, then chart.
pub fn cli(a: &crate::args::StabilityArgs, command: String) -> Result<(), BenchError> {
    let out = a.out.clone().unwrap_or_else(|| {
        PathBuf::from(format!(
            "results/stability-{}",
            crate::meta::UtcTime::now().date()
        ))
    });
    for s in &a.scenes {
        if !scenes().iter().any(|sc| sc.name == s) {
            let names: Vec<&str> = scenes().iter().map(|s| s.name).collect();
            return Err(BenchError::Usage(format!(
                "unknown stability scene `{s}`: expected one of {}",
                names.join(", ")
            )));
        }
    }
    let gpu: Vec<String> = a
        .gpu
        .iter()
        .filter(|g| !g.trim().is_empty())
        .cloned()
        .collect();
    let o = StabilityOptions {
        size: (a.size.width, a.size.height),
        out: out.clone(),
        frames: a.frames,
        threads: a.threads as usize,
        gpu,
        only: a.scenes.clone(),
        command,
    };
    let rows = run(&o)?;
    println!("{}", crate::accuracy::table(&rows));
    println!("wrote {}", out.join("stability.csv").display());
    if !a.no_plot {
        for f in crate::accplot::plot_dir(&out)? {
            println!("wrote {}", f.display());
        }
    }
    Ok(())
}
