//! What the GPU backends (fbs-wgpu, fbs-vulkan) share beyond the conformance cases: their
//! kernel (`fbs_core::gpu`) keeps per-coarse-tile and per-tile lists of perturbations with
//! fixed capacities, flags frames whose lists overflowed, and refuses what it cannot do as
//! errors. [`backend_suite!`](crate::backend_suite) with `gpu` runs every check of this
//! module; a backend crate may call them on other configurations too (the Vulkan backend's
//! staging path).
//!
//! The capacity, the flags, the count of scene uploads, whether there are timestamps and the
//! sizing of the coarse lists are inherent methods of each GPU caster (`set_coarse_capacity`,
//! `last_frame_overflowed`, `last_frame_coarse_overflowed`, `scene_uploads`,
//! `has_timestamps`, `coarse_sizing`, `reset_coarse_sizing`);
//! [`gpu_probe!`](crate::gpu_probe) bundles a caster with them as a [`Gpu`].

use fbs_core::glam::DVec3;
use fbs_core::gpu::plan::{CoarseSizing, COARSE_START, SIZING_FRAMES};
use fbs_core::gpu::COARSE_LIST_MAX;
use fbs_core::model::{Camera, Projection};
use fbs_core::model::{Csg, FreeForm, Light, Object, Perturbation};
use fbs_core::{builtin, FlatScene, Frame, Quadric, RayCaster, RenderError, Scene, View};

use crate::{compare, Precision, Reference, Tolerances};

/// The inherent methods of a GPU caster that its checks call.
pub struct Methods<B> {
    /// `set_coarse_capacity`.
    pub set_capacity: fn(&mut B, Option<u32>),
    /// `last_frame_overflowed`.
    pub overflowed: fn(&B) -> bool,
    /// `last_frame_coarse_overflowed`.
    pub coarse_overflowed: fn(&B) -> bool,
    /// `scene_uploads`.
    pub scene_uploads: fn(&B) -> u64,
    /// `has_timestamps`.
    pub has_timestamps: fn(&B) -> bool,
    /// `coarse_sizing`.
    pub sizing: fn(&B) -> CoarseSizing,
    /// `reset_coarse_sizing`.
    pub reset_sizing: fn(&mut B, u32),
}

/// A GPU caster with its list capacity, overflow flags, scene uploads and timestamps.
pub struct Gpu<B> {
    /// The caster.
    pub caster: B,
    methods: Methods<B>,
}

impl<B: RayCaster> Gpu<B> {
    /// A caster and its methods (what [`gpu_probe!`](crate::gpu_probe) passes).
    pub fn new(caster: B, methods: Methods<B>) -> Self {
        Gpu { caster, methods }
    }

    fn render(&mut self, s: &FlatScene, v: &View, what: &str) -> Frame {
        self.caster
            .render(s, v)
            .unwrap_or_else(|e| panic!("{what}: render: {e}"))
    }

    fn capacity(&mut self, max: Option<u32>) {
        (self.methods.set_capacity)(&mut self.caster, max)
    }

    fn tile_overflowed(&self) -> bool {
        (self.methods.overflowed)(&self.caster)
    }

    fn coarse_overflowed(&self) -> bool {
        (self.methods.coarse_overflowed)(&self.caster)
    }

    fn uploads(&self) -> u64 {
        (self.methods.scene_uploads)(&self.caster)
    }

    fn sizing(&self) -> CoarseSizing {
        (self.methods.sizing)(&self.caster)
    }

    fn reset_sizing(&mut self, floor: u32) {
        (self.methods.reset_sizing)(&mut self.caster, floor)
    }
}

/// `gpu_probe!(caster)`: the caster as a [`Gpu`], with its own inherent
/// `set_coarse_capacity`, `last_frame_overflowed`, `last_frame_coarse_overflowed`,
/// `scene_uploads`, `has_timestamps`, `coarse_sizing` and `reset_coarse_sizing`.
#[macro_export]
macro_rules! gpu_probe {
    ($caster:expr) => {
        $crate::gpu::Gpu::new(
            $caster,
            $crate::gpu::Methods {
                set_capacity: |c, max| c.set_coarse_capacity(max),
                overflowed: |c| c.last_frame_overflowed(),
                coarse_overflowed: |c| c.last_frame_coarse_overflowed(),
                scene_uploads: |c| c.scene_uploads(),
                has_timestamps: |c| c.has_timestamps(),
                sizing: |c| c.coarse_sizing().clone(),
                reset_sizing: |c, floor| c.reset_coarse_sizing(floor),
            },
        )
    };
}

/// A frame's depths and normals as bits (equal bits: the same values, NaN misses included).
fn geometry_bits(f: &Frame) -> Vec<u32> {
    f.depth
        .iter()
        .copied()
        .chain(f.normals.iter().flatten().copied())
        .map(f32::to_bits)
        .collect()
}

/// Panic unless two frames are the same bit for bit (colours, depths, normals, hits, cells).
pub fn assert_same_image(a: &Frame, b: &Frame, what: &str) {
    assert_eq!(a.rgba, b.rgba, "{what}: colours");
    assert!(
        geometry_bits(a) == geometry_bits(b),
        "{what}: depth or normals differ"
    );
    assert_eq!(a.stats.hit_pixels, b.stats.hit_pixels, "{what}: hits");
    assert_eq!(a.stats.cell_tests, b.stats.cell_tests, "{what}: cells");
}

/// Panic unless the frame agrees with the exact reference within the f32 conformance
/// tolerances.
pub fn assert_near_reference(s: &FlatScene, view: &View, f: &Frame, what: &str) {
    let r = Reference::render(s, view).expect("reference");
    let c = compare(&r, f, &Tolerances::new(Precision::F32, view.epsilon));
    assert!(
        !c.failed(),
        "{what}: against the reference: {}",
        c.summary()
    );
}

/// Panic unless the frame hits where the exact reference hits (the near-tangent pixels the
/// conformance suite excuses aside), whatever its depths.
pub fn assert_same_hits(s: &FlatScene, view: &View, f: &Frame, what: &str) {
    let r = Reference::render(s, view).expect("reference");
    let c = compare(&r, f, &Tolerances::new(Precision::F32, view.epsilon));
    assert!(
        c.mask.is_empty(),
        "{what}: hits differ from the reference's: {}",
        c.summary()
    );
}

/// Render with the default capacity, with capacity 0 (every coarse tile overflows) and with
/// `mixed` (some do); the three images are the same. Returns the frames' terms.
fn lists_against_capacities<B: RayCaster>(
    g: &mut Gpu<B>,
    scene: &Scene,
    view: View,
    mixed: u32,
) -> [u64; 3] {
    let s = FlatScene::lower(scene).unwrap();
    let name = &scene.name;
    g.capacity(None);
    let listed = g.render(&s, &view, name);
    assert!(!g.coarse_overflowed(), "{name}: default capacity");
    g.capacity(Some(0));
    let all = g.render(&s, &view, name);
    assert!(g.coarse_overflowed(), "{name}: capacity 0");
    g.capacity(Some(mixed));
    let some = g.render(&s, &view, name);
    assert!(g.coarse_overflowed(), "{name}: capacity {mixed}");
    g.capacity(None);
    assert_same_image(
        &listed,
        &all,
        &format!("{name}: lists vs every perturbation"),
    );
    assert_same_image(
        &listed,
        &some,
        &format!("{name}: lists vs capacity {mixed}"),
    );
    [listed, some, all].map(|f| f.stats.terms_evaluated)
}

/// The cull pass's per-coarse-tile lists are exact: a frame rendered with them is bit for bit
/// the frame rendered with every coarse tile overflowing (capacity 0: each tile scans every
/// perturbation), also when only some coarse tiles overflow; only the scans, and so the terms,
/// change. Perturbations spread over the whole body on an image of partial coarse tiles, and
/// perspective rays.
pub fn check_coarse_lists<B: RayCaster>(g: &mut Gpu<B>) {
    // 4 x 3 coarse tiles, the last column and row cut; at capacity 64 some overflow and some
    // do not (the terms lie strictly between).
    let t = lists_against_capacities(g, &builtin::paper(2048), View::new(250, 170), 64);
    assert!(t[0] < t[1] && t[1] < t[2], "paper-2048: terms {t:?}");
    let case = crate::case("perspective_bumps").unwrap();
    let (s, v) = (case.build)();
    let t = lists_against_capacities(g, &s, v, 1);
    assert!(t[0] < t[2], "perspective_bumps: terms {t:?}");
}

/// Every frame that comes back is the frame of the full coarse capacity, however small the
/// capacity it was sized with: a frame whose coarse lists overflowed a capacity that can grow
/// is rendered again with the lists' length, and gives the same image, depths, normals,
/// cells and terms as a frame that started with the largest capacity (terms that an
/// overflowed frame, scanning every perturbation, would not give). The next frame is sized
/// from it and not rendered again; after a spike, [`SIZING_FRAMES`] frames of short lists
/// shrink the capacity and the buffer back.
pub fn check_coarse_regrow<B: RayCaster>(g: &mut Gpu<B>) {
    let paper = FlatScene::lower(&builtin::paper(2048)).unwrap();
    let case = crate::case("perspective_bumps").unwrap();
    let (bumps, bumps_view) = (case.build)();
    let bumps = FlatScene::lower(&bumps).unwrap();
    for (s, view, name) in [
        (&paper, View::new(250, 170), "paper-2048"),
        (&bumps, bumps_view, "perspective_bumps"),
    ] {
        g.reset_sizing(COARSE_LIST_MAX);
        let full = g.render(s, &view, name);
        assert!(!g.coarse_overflowed(), "{name}: full capacity");
        let longest = g.sizing().last().coarse;
        assert!(longest > 1, "{name}: coarse lists of {longest}");
        for floor in [0, 1, longest / 2] {
            let what = format!("{name}, sized from {floor} entries");
            g.reset_sizing(floor);
            let before = g.sizing().regrows();
            let f = g.render(s, &view, &what);
            let sized = g.sizing();
            assert_eq!(sized.regrows(), before + 1, "{what}: rendered again");
            assert!(!g.coarse_overflowed(), "{what}: overflowed");
            assert_same_image(&full, &f, &what);
            assert_eq!(f.image_hash(), full.image_hash(), "{what}: image hash");
            assert_eq!(
                f.stats.terms_evaluated, full.stats.terms_evaluated,
                "{what}: terms"
            );
            assert_eq!(sized.last().coarse, longest, "{what}: longest list");
            assert!(sized.last().coarse_capacity >= longest, "{what}");
            let next = g.render(s, &view, &what);
            assert_eq!(g.sizing().regrows(), before + 1, "{what}: next frame");
            assert_same_image(&full, &next, &format!("{what}, next frame"));
        }
    }
    // A spike of long lists, then short ones: the capacity and the buffer follow them down.
    g.reset_sizing(COARSE_START);
    let view = View::new(96, 64);
    g.render(&paper, &view, "paper-2048");
    let spike = g.sizing().last();
    // The same perturbations within bounds that only a corner of the image's rays meet: far
    // shorter lists.
    let mut short = paper.clone();
    short.bounds = Some(fbs_core::model::Aabb {
        min: DVec3::new(0.9, 0.9, -1.0),
        max: DVec3::new(1.0, 1.0, 1.0),
    });
    for _ in 0..SIZING_FRAMES {
        g.render(&short, &view, "paper-2048 in a corner");
    }
    let kept = spike.coarse_capacity.min(short.perts.len() as u32);
    assert!(kept > COARSE_START, "{spike:?}");
    assert_eq!(
        g.sizing().last().coarse_capacity,
        kept,
        "within the spike's frames"
    );
    let f = g.render(&short, &view, "paper-2048 in a corner");
    let after = g.sizing().last();
    assert!(
        after.coarse_capacity < kept && after.coarse_bytes < spike.coarse_bytes,
        "after the spike {spike:?}: {after:?}"
    );
    assert_near_reference(&short, &view, &f, "paper-2048 in a corner after the spike");
}

/// A sequence of frames through [`RayCaster::render_frames`] (the GPU backends keep several
/// in flight, each read back into its own buffer) gives each frame as a `render` of it alone
/// does, in order: scenes and sizes changing from frame to frame, the same scene again,
/// coarse lists sized from one entry (frames rendered again while later ones are in
/// flight), with and without depth and normals; `done` returning false stops the sequence
/// there.
pub fn check_render_frames<B: RayCaster>(g: &mut Gpu<B>) {
    use std::sync::Arc;
    let case = crate::case("perspective_bumps").unwrap();
    let (bumps, bumps_view) = (case.build)();
    let inputs: Vec<(Arc<FlatScene>, View)> = vec![
        (
            Arc::new(FlatScene::lower(&builtin::paper(64)).unwrap()),
            View::new(130, 70),
        ),
        (
            Arc::new(FlatScene::lower(&builtin::paper(2048)).unwrap()),
            View::new(96, 64),
        ),
        (Arc::new(FlatScene::lower(&bumps).unwrap()), bumps_view),
        (
            Arc::new(FlatScene::lower(&builtin::bumps(16)).unwrap()),
            View::new(70, 90),
        ),
    ];
    // Each twice, the second time right after the first.
    let inputs: Vec<_> = inputs.iter().flat_map(|i| [i.clone(), i.clone()]).collect();
    for geometry in [true, false] {
        g.caster.set_geometry(geometry);
        let alone: Vec<Frame> = inputs
            .iter()
            .map(|(s, v)| g.render(s, v, "a frame alone"))
            .collect();
        g.reset_sizing(1);
        let mut got: Vec<Frame> = Vec::new();
        // Frames asked for before frame 0 was handed over: the pipeline's depth.
        let mut ahead = None;
        let asked = std::cell::Cell::new(0);
        let n = g
            .caster
            .render_frames(
                &mut |i| {
                    asked.set(i + 1);
                    inputs.get(i).cloned()
                },
                &mut |i, f| {
                    assert_eq!(i, got.len(), "frames in order");
                    ahead.get_or_insert(asked.get());
                    got.push(std::mem::take(f));
                    true
                },
            )
            .unwrap_or_else(|e| panic!("render_frames: {e}"));
        assert_eq!(
            ahead,
            Some(fbs_core::gpu::plan::RING),
            "frames submitted before the first was read back"
        );
        assert_eq!(n, inputs.len());
        assert_eq!(got.len(), inputs.len());
        for (k, (a, b)) in alone.iter().zip(&got).enumerate() {
            let what = format!("frame {k} of the sequence (geometry {geometry})");
            assert_same_image(a, b, &what);
            assert_eq!(a.depth.is_empty(), !geometry, "{what}: depth");
            assert_eq!(a.stats.terms_evaluated, b.stats.terms_evaluated, "{what}");
        }
        // Stopped after the third frame: three handed over, and the caster goes on.
        let mut handed = 0;
        let n = g
            .caster
            .render_frames(&mut |i| inputs.get(i).cloned(), &mut |_, _| {
                handed += 1;
                handed < 3
            })
            .unwrap();
        assert_eq!((n, handed), (3, 3));
        let (s, v) = &inputs[5];
        assert_same_image(&alone[5], &g.render(s, v, "after a stop"), "after a stop");
    }
    g.caster.set_geometry(true);
    g.reset_sizing(COARSE_START);
}

/// A coarse tile with more perturbations passing its cull than the default capacity falls
/// back to every perturbation exactly: one coarse tile over a 32 x 32 image of paper-6000
/// (each 8 x 8 tile's own list still fits), flagged, the same image as capacity 0, and right.
pub fn check_coarse_overflow<B: RayCaster>(g: &mut Gpu<B>) {
    let s = FlatScene::lower(&builtin::paper(6000)).unwrap();
    let view = View::new(32, 32);
    g.capacity(None);
    let f = g.render(&s, &view, "paper-6000");
    assert!(g.coarse_overflowed(), "paper-6000 at 32x32: coarse list");
    assert!(!g.tile_overflowed(), "paper-6000 at 32x32: tile lists");
    g.capacity(Some(0));
    let all = g.render(&s, &view, "paper-6000, capacity 0");
    g.capacity(None);
    assert_same_image(&f, &all, "overflowed vs capacity 0");
    assert_eq!(f.stats.terms_evaluated, all.stats.terms_evaluated);
    assert_near_reference(&s, &view, &f, "paper-6000 at 32x32");
}

/// A sphere under `n` sphere-shaped perturbations that all overlap one another: every ray
/// of a small image meets all of them along its whole segment; each moves the surface by
/// less than 1e-7.
pub fn overlapping(n: usize) -> FlatScene {
    overlapping_by(n, 1e-6)
}

/// [`overlapping`] with each perturbation's form factor `f`.
pub fn overlapping_by(n: usize, f: f64) -> FlatScene {
    let mut form = FreeForm::new(Quadric::sphere(DVec3::ZERO, 0.8));
    for i in 0..n {
        form.perturbations.push(Perturbation {
            quadric: Quadric::sphere(DVec3::new(1e-4 * i as f64, 0.0, 0.0), 0.9),
            form_factor: f,
        });
    }
    FlatScene::lower(&Scene::new("overlap", vec![Object::new(form)])).unwrap()
}

/// The scene of [`check_tile_overflow`]: `n` overlapping perturbations of form factor 0.001.
pub fn overlapping_tile(n: usize) -> FlatScene {
    overlapping_by(n, 1e-3)
}

/// A tile with more active perturbations than its workgroup list holds
/// ([`fbs_core::gpu::TILE_LIST_MAX`]) falls back to all of them: the frame says so
/// (`last_frame_overflowed`) and is still right; a frame whose lists fit says so too. The
/// perturbations are large enough (on the side of the sphere their centres lean to, each
/// moves the surface by up to about 2e-5) that a tile which dropped the ones its list has no
/// room for would be off by more than the depth tolerance there.
pub fn check_tile_overflow<B: RayCaster>(g: &mut Gpu<B>) {
    let view = View::new(8, 8);
    let n = fbs_core::gpu::TILE_LIST_MAX + 76;
    let s = overlapping_tile(n);
    let f = g.render(&s, &view, "overlapping perturbations");
    assert!(
        g.tile_overflowed(),
        "{n} overlapping perturbations on one 8x8 tile: the tile list should overflow"
    );
    assert!(f.stats.hit_pixels > 0);
    assert_near_reference(&s, &view, &f, "an overflowing tile list");
    let fits = overlapping_tile(fbs_core::gpu::TILE_LIST_MAX / 2);
    let f = g.render(&fits, &view, "half the tile list");
    assert!(!g.tile_overflowed(), "half the tile list: no overflow");
    assert_near_reference(&fits, &view, &f, "a tile list that fits");
}

/// What the kernel cannot do is an error value, and the caster renders fine afterwards: too
/// many lights, a set-operation program deeper than the kernel's stack, an empty image; a
/// second frame of the same scene (no re-upload) is the same image, and buffers are replaced
/// and grown for another scene and a bigger image.
pub fn check_kernel_limits<B: RayCaster + ?Sized>(c: &mut B) {
    let mut lit = builtin::sphere();
    lit.lights = vec![Light::default(); fbs_core::gpu::MAX_LIGHTS + 1];
    let e = c
        .render(&FlatScene::lower(&lit).unwrap(), &View::new(8, 8))
        .unwrap_err();
    assert!(matches!(e, RenderError::Limit(_)), "{e}");
    assert!(e.to_string().contains("lights"), "{e}");

    let objs: Vec<Object> = (0..2)
        .map(|i| {
            Object::new(FreeForm::new(Quadric::sphere(
                DVec3::new(0.1 * i as f64, 0.0, 0.0),
                0.5,
            )))
        })
        .collect();
    let mut deep = Scene::new("deep", objs);
    let mut t = Csg::Object(0);
    for _ in 0..fbs_core::gpu::MAX_PROGRAM_STACK {
        t = Csg::Union(Box::new(Csg::Object(1)), Box::new(t));
    }
    deep.combine = Some(t);
    let e = c
        .render(&FlatScene::lower(&deep).unwrap(), &View::new(8, 8))
        .unwrap_err();
    assert!(matches!(e, RenderError::Limit(_)), "{e}");

    let e = c
        .render(
            &FlatScene::lower(&builtin::sphere()).unwrap(),
            &View::new(0, 4),
        )
        .unwrap_err();
    assert!(matches!(e, RenderError::View(_)), "{e}");

    let s = FlatScene::lower(&builtin::paper(16)).unwrap();
    let a = c.render(&s, &View::new(40, 30)).unwrap();
    let b = c.render(&s, &View::new(40, 30)).unwrap();
    assert_eq!(a.image_hash(), b.image_hash());
    assert!(a.stats.hit_pixels > 0 && a.stats.cell_tests > 0 && a.stats.terms_evaluated > 0);
    let s2 = FlatScene::lower(&builtin::bumps(32)).unwrap();
    let d = c.render(&s2, &View::new(64, 48)).unwrap();
    assert_eq!(d.depth.len(), 64 * 48);
    assert_ne!(d.image_hash(), a.image_hash());
}

/// A trace that needs more loop iterations than the kernel's budget is never a wrong image.
/// On every GPU, 1000 overlapping perturbations on an 8 x 8 image render the reference's hits,
/// and 2000 either render them or are a [`RenderError::Limit`] naming the cap (llvmpipe, which
/// ends every loop early without a word once a SIMD group has run 65535 iterations; the kernel
/// sees exactly when that happened). (Hits, not depths: what a cut-short loop loses is hit
/// pixels.)
pub fn check_loop_budget<B: RayCaster + ?Sized>(c: &mut B) {
    let view = View::new(8, 8);
    let ok = overlapping(1000);
    let f = c
        .render(&ok, &view)
        .expect("1000 overlapping perturbations");
    assert_same_hits(&ok, &view, &f, "1000 overlapping perturbations");
    let heavy = overlapping(2000);
    match c.render(&heavy, &view) {
        Ok(f) => assert_same_hits(&heavy, &view, &f, "2000 overlapping perturbations"),
        Err(e) => {
            assert!(matches!(e, RenderError::Limit(_)), "{e}");
            assert!(e.to_string().contains("65535"), "{e}");
        }
    }
    // and the caster renders right afterwards
    let f = c.render(&ok, &view).expect("after the refused frame");
    assert_same_hits(&ok, &view, &f, "after the refused frame");
}

/// A sphere with `n` bumps and dents of alternating sign, all centred on one surface point
/// (the construction of fbs-bench's stability scenes).
pub fn many_on_one_spot(n: usize) -> FlatScene {
    let r = 0.6;
    let c = fbs_core::glam::DVec3::new(0.1, 0.1, (r * r - 0.02f64).sqrt());
    let mut form = FreeForm::new(Quadric::sphere(fbs_core::glam::DVec3::ZERO, r));
    for k in 0..n {
        let rad = 0.1 + 0.15 * (k as f64 / n as f64);
        let height = if k % 2 == 0 { 0.02 } else { -0.0199 };
        form.perturbations.push(Perturbation {
            quadric: Quadric::sphere(c, rad),
            form_factor: height * 2.0 * r / rad.powi(6),
        });
    }
    let mut o = Object::new(form);
    o.color = fbs_core::glam::DVec3::new(0.8, 0.55, 0.35);
    FlatScene::lower(&Scene::new("many-on-one-spot", vec![o])).unwrap()
}

/// Against the exact reference, with the conformance suite's f32 tolerances.
fn near_reference_hitting(s: &FlatScene, view: &View, f: &Frame, what: &str) {
    let r = crate::Reference::render(s, view).expect("reference");
    let tol = crate::Tolerances::new(crate::Precision::F32, view.epsilon);
    let cmp = crate::compare(&r, f, &tol);
    eprintln!("{what}: {}", cmp.summary());
    assert!(!cmp.failed(), "{what}: {}", cmp.summary());
    assert!(
        f.stats.hit_pixels as usize > view.pixels() / 4,
        "{what}: hits"
    );
}

/// The stability study's many perturbations on one spot (1000 and 4000), and 1000 to 4000 that
/// all overlap: each frame is right (the exact reference, f32 tolerances) or, on a driver that
/// caps loop iterations (llvmpipe), refused with a limit error; never a wrong image.
pub fn check_many_on_one_spot<B: RayCaster + ?Sized>(c: &mut B) {
    let capped = c.device().to_lowercase().contains("llvmpipe");
    let spots = [1000, 4000].map(|n| (format!("{n} on one spot"), many_on_one_spot(n), 64));
    let overlaps = [1000, 2000, 4000].map(|n| (format!("{n} overlapping"), overlapping(n), 8));
    for (name, s, size) in spots.into_iter().chain(overlaps) {
        let view = View::new(size, size);
        let what = format!("{name}, {} ({})", c.name(), c.device());
        match c.render(&s, &view) {
            Ok(f) => near_reference_hitting(&s, &view, &f, &what),
            Err(RenderError::Limit(m)) if capped && m.contains("65535") => {
                eprintln!("{what}: refused: {m}")
            }
            Err(e) => panic!("{what}: {e}"),
        }
    }
}

fn output_views() -> Vec<View> {
    // Sizes that are not multiples of a workgroup (8) or a coarse tile (64).
    let mut persp = View::new(77, 45);
    persp.camera = Camera {
        projection: Projection::Perspective {
            eye: fbs_core::glam::DVec3::new(1.6, 0.9, 2.4),
            target: fbs_core::glam::DVec3::ZERO,
            up: fbs_core::glam::DVec3::Y,
            fov_y: 40.0,
        },
    };
    vec![View::new(70, 9), persp]
}

/// What a frame reads back: with depth and normals (the default) and with the image alone
/// (`RayCaster::set_geometry(false)`), the same image and the same counters (summed on the GPU
/// per workgroup); into the same frame again with depth and normals, those are back bit for bit.
pub fn check_image_only<B: RayCaster + ?Sized>(c: &mut B) {
    for (scene, view) in [builtin::paper(64), builtin::bumps(16)]
        .into_iter()
        .flat_map(|s| output_views().into_iter().map(move |v| (s.clone(), v)))
    {
        let s = FlatScene::lower(&scene).unwrap();
        let what = format!("{} {}x{}", scene.name, view.width, view.height);
        c.set_geometry(true);
        let full = c.render(&s, &view).unwrap();
        let n = view.pixels();
        assert_eq!((full.depth.len(), full.normals.len()), (n, n), "{what}");
        // The hits summed by the workgroups are the pixels with a depth.
        assert_eq!(full.stats.hit_pixels, full.count_hits(), "{what}: hits");
        assert!(full.stats.hit_pixels > 0, "{what}: no hits");
        assert!(full.stats.cell_tests >= n as u64, "{what}: cells");
        c.set_geometry(false);
        let mut image = Frame::default();
        c.render_into(&s, &view, &mut image).unwrap();
        assert!(image.depth.is_empty() && image.normals.is_empty(), "{what}");
        assert_eq!(image.rgba, full.rgba, "{what}: image");
        assert_eq!(
            (
                image.stats.hit_pixels,
                image.stats.cell_tests,
                image.stats.terms_evaluated
            ),
            (
                full.stats.hit_pixels,
                full.stats.cell_tests,
                full.stats.terms_evaluated
            ),
            "{what}: counters"
        );
        // Into the same frame again, with depth and normals: they are back, bit for bit.
        c.set_geometry(true);
        c.render_into(&s, &view, &mut image).unwrap();
        assert!(
            geometry_bits(&image) == geometry_bits(&full),
            "{what}: depth and normals"
        );
    }
}

/// The scene buffers are written when a frame's scene differs from the one they hold, and only
/// then: the same scene again, an equal copy, or one whose lights and background alone changed
/// (they go to the uniform block, written every frame) is not uploaded again; the same scene
/// changed in place is, and gives the frame a fresh upload of it gives.
pub fn check_scene_uploads<B: RayCaster>(g: &mut Gpu<B>) {
    let mut s = FlatScene::lower(&builtin::bumps(16)).unwrap();
    let v = View::new(64, 64);
    let u0 = g.uploads();
    let first = g.render(&s, &v, "first frame");
    assert_eq!(g.uploads(), u0 + 1, "the first frame uploads its scene");
    let again = g.render(&s, &v, "the same scene");
    assert_same_image(&first, &again, "the same scene");
    g.render(&s.clone(), &v, "an equal copy");
    let mut lit = s.clone();
    lit.background = DVec3::new(0.9, 0.1, 0.1);
    let lit_frame = g.render(&lit, &v, "another background");
    assert_ne!(lit_frame.rgba, first.rgba, "the background is drawn");
    assert_eq!(g.uploads(), u0 + 1, "nothing of the scene buffers changed");
    // Every bump a dent, in place (the same scene at the same address).
    for p in &mut s.perts {
        p.f = -p.f;
    }
    let changed = g.render(&s, &v, "changed in place");
    assert_eq!(g.uploads(), u0 + 2, "a scene changed in place is uploaded");
    assert_ne!(changed.depth, first.depth, "the dents are drawn");
    // The same frame as after another scene forced the upload.
    g.render(
        &FlatScene::lower(&builtin::sphere()).unwrap(),
        &v,
        "another scene",
    );
    let fresh = g.render(&s, &v, "uploaded afresh");
    assert_eq!(g.uploads(), u0 + 4);
    assert_same_image(&changed, &fresh, "changed in place vs uploaded afresh");
}

/// The GPU time of each pass, where the device has timestamp queries (`has_timestamps`, the
/// caster's own method): every pass timed, their sum within the frame's GPU time.
pub fn check_pass_times<B: RayCaster>(g: &mut Gpu<B>) {
    let has_timestamps = (g.methods.has_timestamps)(&g.caster);
    let c = &mut g.caster;
    let s = FlatScene::lower(&builtin::paper(64)).unwrap();
    let f = c.render(&s, &View::new(64, 64)).unwrap();
    if !has_timestamps {
        assert!(f.stats.gpu_pass_ms.is_none());
        eprintln!("no timestamp queries on {}", c.device());
        return;
    }
    let total = f.stats.gpu_ms.expect("GPU time");
    let [cull, pixel] = f.stats.gpu_pass_ms.expect("GPU time per pass");
    eprintln!(
        "{}: gpu {total:.3} ms, cull {cull:.3} ms, pixel {pixel:.3} ms",
        c.device()
    );
    assert!(cull >= 0.0 && pixel > 0.0, "{cull} {pixel}");
    assert!(
        cull + pixel <= total * (1.0 + 1e-9),
        "{cull} + {pixel} > {total}"
    );
}

/// The kernel's specialisations ([`fbs_core::gpu::KernelKey`]) one after the other on one
/// caster (each key's pipelines made on first use, then kept): a scene without perturbations
/// of more objects than the closed form takes ([`fbs_core::gpu::CLOSED_OBJECTS`]: the general
/// kernel without a cull pass), of a few objects and of one (the closed form), and a
/// perturbed scene before and after them (its cull pass dispatched again), each against the
/// exact reference; the perturbed scene again after the others gives the same image, and so
/// does the scene of many objects.
pub fn check_kernel_keys<B: RayCaster>(g: &mut Gpu<B>) {
    let spheres = |n: usize| {
        let objects = (0..n)
            .map(|i| {
                let a = i as f64 * 0.7;
                let c = DVec3::new(0.6 * a.cos(), 0.6 * a.sin(), 0.05 * i as f64 - 0.5);
                Object::new(FreeForm::new(Quadric::sphere(c, 0.22)))
            })
            .collect();
        FlatScene::lower(&Scene::new("spheres", objects)).unwrap()
    };
    let many = spheres(fbs_core::gpu::CLOSED_OBJECTS as usize + 4);
    let few = spheres(3);
    let one = spheres(1);
    let bumps = FlatScene::lower(&builtin::bumps(16)).unwrap();
    let v = View::new(48, 48);
    let first = g.render(&bumps, &v, "bumps-16");
    assert_near_reference(&bumps, &v, &first, "bumps-16");
    let many_frame = g.render(&many, &v, "many spheres");
    assert_near_reference(&many, &v, &many_frame, "many spheres");
    for (s, what) in [(&few, "three spheres"), (&one, "one sphere")] {
        let f = g.render(s, &v, what);
        assert_near_reference(s, &v, &f, what);
        assert!(f.stats.hit_pixels > 0, "{what}");
    }
    let again = g.render(&bumps, &v, "bumps-16 again");
    assert_same_image(&first, &again, "bumps-16 again");
    let many_again = g.render(&many, &v, "many spheres again");
    assert_same_image(&many_frame, &many_again, "many spheres again");
}

/// The closed-form pass's tile test under either camera: on small spheres (one object, and
/// two as a union) most 8 x 8 tiles cannot hit, so their rays are not traced or
/// counted (each tile counts one cell and one term an object), and the frame is right
/// against the exact reference all the same.
pub fn check_closed_tiles<B: RayCaster>(g: &mut Gpu<B>) {
    let ball = |x: f64| {
        Object::new(FreeForm::new(Quadric::sphere(
            DVec3::new(x, 0.1, 0.0),
            0.25,
        )))
    };
    let ortho = View::new(64, 64);
    // The perspective camera: the tile test's box is the frustum slice's between the tile's
    // corner rays (a sphere seen from off its axis, the image wider than tall).
    let mut persp = View::new(96, 64);
    persp.camera = Camera::perspective(
        DVec3::new(1.4, 1.1, 2.6),
        DVec3::new(0.0, 0.1, 0.0),
        DVec3::Y,
        40.0,
    );
    for (objects, what, v) in [
        (vec![ball(-0.3)], "one small sphere", &ortho),
        (vec![ball(-0.5), ball(0.45)], "two small spheres", &ortho),
        (vec![ball(-0.3)], "one small sphere in perspective", &persp),
        (
            vec![ball(-0.5), ball(0.45)],
            "two small spheres in perspective",
            &persp,
        ),
    ] {
        let v = *v;
        let px = (v.width * v.height) as u64;
        let n = objects.len() as u64;
        let s = FlatScene::lower(&Scene::new(what, objects)).unwrap();
        let f = g.render(&s, &v, what);
        assert_near_reference(&s, &v, &f, what);
        let st = &f.stats;
        assert!(st.hit_pixels > 0, "{what}: hits");
        assert_eq!(
            st.terms_evaluated,
            n * st.cell_tests,
            "{what}: one term an object"
        );
        // Every hit pixel's ray is traced; far fewer than all of them.
        assert!(
            st.cell_tests >= st.hit_pixels && st.cell_tests < px / 2,
            "{what}: {} cells for {} hit pixels of {px}",
            st.cell_tests,
            st.hit_pixels
        );
    }
}

/// A frame that splits its coarse tiles between the pixel passes
/// ([`fbs_core::gpu::KernelKey::split`]): two spheres, one with a small bump in the image's
/// top left corner, on an image of 3 x 3 coarse tiles (the last row cut, so its tiles below
/// the image have no pixels): the coarse tiles the bump's Q cannot reach take the closed-form
/// pass, the others the general one. Right against the exact reference, with depths and
/// normals, and the same again (the lists' order may differ from frame to frame).
pub fn check_split_tiles<B: RayCaster>(g: &mut Gpu<B>) {
    let mut form = FreeForm::new(Quadric::sphere(DVec3::new(-0.35, 0.1, 0.0), 0.6));
    let (x, y, r) = (-0.75, 0.55, 0.6f64);
    let (cx, cy) = (x + 0.35, y - 0.1);
    let z = (r * r - cx * cx - cy * cy).max(0.0).sqrt();
    let radius = 0.12f64;
    form.perturbations.push(Perturbation {
        quadric: Quadric::sphere(DVec3::new(x, y, z), radius),
        form_factor: 0.05 * 2.0 * r / radius.powi(6),
    });
    let objects = vec![
        Object::new(form),
        Object::new(FreeForm::new(Quadric::sphere(
            DVec3::new(0.5, -0.3, 0.0),
            0.45,
        ))),
    ];
    let s = FlatScene::lower(&Scene::new("split", objects.clone())).unwrap();
    let v = View::new(192, 160);
    let f = g.render(&s, &v, "split tiles");
    assert_near_reference(&s, &v, &f, "split tiles");
    assert!(f.stats.hit_pixels > 0, "split tiles: hits");
    let again = g.render(&s, &v, "split tiles again");
    assert_same_image(&f, &again, "split tiles again");
    let counts = |f: &Frame| {
        (
            f.stats.cell_tests,
            f.stats.terms_evaluated,
            f.stats.hit_pixels,
        )
    };
    assert_eq!(counts(&f), counts(&again), "split tiles again: counters");

    // The bump lies inside the first coarse tile (pixels 0 to 63 both ways), whose list is
    // therefore not empty; its 8 x 8 tiles that the bump's rays cannot reach go to the
    // closed-form pass all the same, and give the bits of the scene without the bump (solved
    // by that pass everywhere), while the tiles it reaches differ.
    let mut plain = objects.clone();
    plain[0].form.perturbations.clear();
    let plain = FlatScene::lower(&Scene::new("split plain", plain)).unwrap();
    let p = g.render(&plain, &v, "split tiles without the bump");
    assert_near_reference(&plain, &v, &p, "split tiles without the bump");
    let (mut same, mut differ) = (0, 0);
    for ty in 0..8 {
        for tx in 0..8 {
            let px: Vec<usize> = (0..64)
                .map(|k| (ty * 8 + k / 8) * v.width as usize + tx * 8 + k % 8)
                .collect();
            if !px.iter().any(|&i| f.depth[i].is_finite()) {
                continue;
            }
            let equal = px.iter().all(|&i| {
                f.rgba[i] == p.rgba[i]
                    && f.depth[i].to_bits() == p.depth[i].to_bits()
                    && f.normals[i].map(f32::to_bits) == p.normals[i].map(f32::to_bits)
            });
            if equal {
                same += 1;
            } else {
                differ += 1;
            }
        }
    }
    assert!(
        differ >= 1 && same >= 12,
        "split tiles: of the first coarse tile's 8 x 8 tiles with hits, {same} have the frame \
         of the scene without the bump (closed form) and {differ} not"
    );
}
