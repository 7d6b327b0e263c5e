//! Tests of the animation part of the loader (docs/scene-format.md, "Animation"): tracks,
//! morphs, offsets and cut-aways, their errors, and the example scenes that use them.

use fbs_core::glam::{DAffine3, DVec3};
use fbs_core::load::{parse_animated, parse_scene, SceneError};
use fbs_core::model::Csg;
use fbs_core::{AnimatedScene, FlatScene, Quadric, Scene};

fn anim(text: &str) -> AnimatedScene {
    parse_animated(text, "a.toml", "a").unwrap_or_else(|e| panic!("unexpected error: {e}\n{text}"))
}

fn at(text: &str, t: f64) -> Scene {
    anim(text)
        .at(t)
        .unwrap_or_else(|e| panic!("unexpected error at {t}: {e}\n{text}"))
}

fn err(text: &str) -> SceneError {
    match parse_animated(text, "a.toml", "a") {
        Ok(_) => panic!("expected an error for:\n{text}"),
        Err(e) => {
            assert_eq!(e.file.as_deref(), Some("a.toml"));
            e
        }
    }
}

#[track_caller]
fn located(e: &SceneError, line: usize, col: usize, key: &str) {
    assert_eq!(
        (e.line, e.column, e.key.as_deref()),
        (Some(line), Some(col), Some(key)),
        "{e}"
    );
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-12 * (1.0 + a.abs().max(b.abs()))
}

const SPHERE: &str = "[[object]]\nname = \"a\"\nbase = { sphere = { radius = 0.5 } }\n";

// ---------------------------------------------------------------- tracks

#[test]
fn keyframes_in_a_form_factor() {
    let text = "[[object]]\nbase = \"0.36 - x^2 - y^2 - z^2\"\n[[object.perturbation]]\n\
                quadric = { sphere = { center = [0, 0.6, 0], radius = 0.2 } }\n\
                form_factor = { keys = [[0, 0], [1, 2000], [3, -1000]] }\n";
    let a = anim(text);
    assert!(!a.is_static());
    assert_eq!(a.track_count(), 1);
    assert_eq!(a.duration(), 3.0);
    let f = |t: f64| a.at(t).unwrap().objects[0].form.perturbations[0].form_factor;
    assert_eq!(f(0.0), 0.0);
    assert_eq!(f(1.0), 2000.0);
    assert_eq!(f(3.0), -1000.0);
    assert_eq!(f(0.25), 500.0);
    assert_eq!(f(2.0), 500.0);
    assert_eq!(f(-1.0), 0.0);
    assert_eq!(f(10.0), -1000.0);
    // parse_scene and load_scene give t = 0
    let s = parse_scene(text, "a.toml", "a").unwrap();
    assert_eq!(s, a.at(0.0).unwrap());
}

#[test]
fn smooth_and_periodic_tracks() {
    let text = "[[object]]\nbase = { sphere = { radius = { keys = [[0, 0.2], [2, 0.6]], ease = \"smooth\" } } }\n\
                [[object]]\nbase = { sphere = { radius = { sin = { amplitude = 0.1, period = 4, offset = 0.5 } } } }\n";
    let a = anim(text);
    assert_eq!(a.track_count(), 2);
    assert_eq!(a.duration(), 4.0);
    let r = |t: f64, i: usize| {
        let q = a.at(t).unwrap().objects[i].form.base;
        q.eval(DVec3::ZERO).sqrt()
    };
    assert!(close(r(0.0, 0), 0.2));
    assert!(close(r(1.0, 0), 0.4));
    assert!(close(r(0.5, 0), 0.2 + 0.4 * 0.15625));
    assert!(close(r(2.0, 0), 0.6));
    assert!(close(r(0.0, 1), 0.5));
    assert!(close(r(1.0, 1), 0.6));
    assert!(close(r(3.0, 1), 0.4));
    let b = anim("[[object]]\nbase = { sphere = { radius = { sin = { amplitude = 0.1, period = 1, phase = 1.5707963267948966, offset = 0.5 } } } }\n");
    assert!(close(
        b.at(0.0).unwrap().objects[0].form.base.eval(DVec3::ZERO),
        0.36
    ));
}

#[test]
fn vector_and_component_tracks() {
    let text = "[[object]]\ncolor = { keys = [[0, [1, 0, 0]], [1, [0, 0, 1]]] }\n\
                base = { sphere = { center = { keys = [[0, [0, 0, 0]], [2, [0.2, 0.4, 0]]] }, radius = 0.3 } }\n\
                transform = { translate = [0, { sin = { amplitude = 0.1, period = 2 } }, 0], scale = { keys = [[0, 1], [1, 2]] }, rotate = { sin = { amplitude = [0, 90, 0], period = 8 } } }\n\
                [[light]]\ndirection = { keys = [[0, [0, 0, 1]], [1, [1, 0, 0]]] }\nintensity = { keys = [[0, 1], [1, 0.5]] }\n";
    let a = anim(text);
    assert_eq!(a.track_count(), 7);
    assert_eq!(a.duration(), 8.0);
    let s = a.at(0.5).unwrap();
    assert_eq!(s.objects[0].color, DVec3::new(0.5, 0.0, 0.5));
    assert_eq!(s.lights[0].intensity, 0.75);
    let d = s.lights[0].direction;
    assert!(close(d[0], d[2]) && close(d[0], 0.5f64.sqrt()));
    let s = a.at(0.0).unwrap();
    assert_eq!(s.objects[0].form.base, Quadric::sphere(DVec3::ZERO, 0.3));
    // t = 2: centre (0.2, 0.4, 0), radius 0.3; scaled by 2: centre (0.4, 0.8, 0), radius 0.6;
    // rotated 90 degrees about y (x, z) -> (z, -x): centre (0, 0.8, -0.4); translated by ~0
    let s = a.at(2.0).unwrap();
    let q = s.objects[0].form.base;
    let c = [0.0, 0.8, -0.4];
    assert!(
        (q.eval(DVec3::from_array(c)) - 0.09).abs() < 1e-9
            && q.eval(DVec3::new(c[0] + 0.6, c[1], c[2])).abs() < 1e-9,
        "{q:?}"
    );
}

#[test]
fn static_file_is_static() {
    let a = anim(SPHERE);
    assert!(a.is_static());
    assert_eq!(a.duration(), 0.0);
    assert_eq!(a.at(5.0).unwrap(), a.at(0.0).unwrap());
}

#[test]
fn track_errors_are_located() {
    let e = err("[[object]]\nbase = { sphere = { radius = { keys = [[0, 0.2], [0, 0.3]] } } }\n");
    located(&e, 2, 51, "object[0].base.sphere.radius.keys[1][0]");
    assert!(e.message.contains("key times must increase"), "{e}");

    let e = err(
        "[[object]]\nbase = { sphere = { radius = { sin = { amplitude = 0.1, period = 0 } } } }\n",
    );
    located(&e, 2, 66, "object[0].base.sphere.radius.sin.period");
    assert!(e.message.contains("period must be > 0"), "{e}");

    let e = err(
        "[[object]]\nbase = { sphere = { radius = { keys = [[0, 0.2]], ease = \"cubic\" } } }\n",
    );
    located(&e, 2, 58, "object[0].base.sphere.radius.ease");
    assert!(e.hint.as_deref().unwrap().contains("smooth"), "{e}");

    let e = err("[[object]]\nbase = { sphere = { radius = { key = [[0, 0.2]] } } }\n");
    located(&e, 2, 32, "object[0].base.sphere.radius.key");
    assert!(
        e.hint.as_deref().unwrap().contains("did you mean `keys`"),
        "{e}"
    );

    let e = err("[[object]]\nbase = { sphere = { radius = { keys = [] } } }\n");
    assert!(e.message.contains("at least one key"), "{e}");
    assert_eq!(e.line, Some(2));

    let e = err("[[object]]\nbase = { sphere = { radius = { keys = [[0, 0.2, 1]] } } }\n");
    located(&e, 2, 40, "object[0].base.sphere.radius.keys[0]");
    assert!(e.message.contains("[time, value]"), "{e}");

    let e = err("[[object]]\nbase = { sphere = { radius = { } } }\n");
    assert!(e.message.contains("without `keys` or `sin`"), "{e}");

    let e = err("[[object]]\nbase = { sphere = { radius = { keys = [[0, [1, 2, 3]]] } } }\n");
    located(&e, 2, 44, "object[0].base.sphere.radius.keys[0][1]");
    assert!(e.message.contains("expected a number"), "{e}");

    let e = err("[[object]]\nbase = { sphere = { center = { keys = [[0, 1]] }, radius = 0.2 } }\n");
    located(&e, 2, 44, "object[0].base.sphere.center.keys[0][1]");
    assert!(e.message.contains("3 numbers"), "{e}");

    let e =
        err("[[object]]\nbase = { sphere = { radius = { keys = [[0, { keys = [[0, 1]] }]] } } }\n");
    assert!(e.message.contains("not tracks"), "{e}");

    let e = err("[[object]]\nbase = { sphere = { radius = { sin = { amplitude = 0.1, period = 1 }, keys = [[0, 1]] } } }\n");
    assert!(e.message.contains("takes no `keys`"), "{e}");

    let e = err("[[object]]\nbase = { sphere = { radius = { sin = { period = 1 } } } }\n");
    assert!(e.message.contains("amplitude"), "{e}");

    let e = err("[[object]]\nbase = { sphere = { radius = { keys = [[0, 1], [\"a\", 2]] } } }\n");
    located(&e, 2, 49, "object[0].base.sphere.radius.keys[1][0]");
}

#[test]
fn values_are_checked_at_each_time() {
    let a = anim("[[object]]\nbase = { sphere = { radius = { keys = [[0, 0.5], [1, -0.5]] } } }\n");
    assert!(a.at(0.25).is_ok());
    let e = a.at(0.75).unwrap_err();
    located(&e, 2, 30, "object[0].base.sphere.radius");
    assert!(
        e.message
            .starts_with("when t = 0.75: radius must be positive"),
        "{e}"
    );
    let a = anim("[[object]]\ncolor = { sin = { amplitude = [0.6, 0, 0], offset = 0.5, period = 1 } }\nbase = \"1 - x^2\"\n");
    let e = a.at(0.25).unwrap_err();
    assert!(e.message.contains("outside [0, 1]"), "{e}");
    assert_eq!(e.line, Some(2));
}

// ---------------------------------------------------------------- morph and offset

const MORPH: &str = "\
[[object]]
name = \"a\"
color = [1, 0, 0]
base = { sphere = { radius = 0.6 } }
[[object.perturbation]]
quadric = { sphere = { center = [0, 0.6, 0], radius = 0.2 } }
form_factor = 1875

[[object]]
name = \"b\"
color = [0, 0, 1]
base = { ellipsoid = { radii = [0.8, 0.4, 0.5] } }
[[object.perturbation]]
quadric = { sphere = { center = [0.8, 0, 0], radius = 0.25 } }
form_factor = -900

[[object]]
name = \"m\"
morph = { from = \"a\", to = \"b\", s = { keys = [[0, 0], [1, 1]] } }
";

#[test]
fn morph_blends_and_hides_its_sources() {
    let a = anim(MORPH);
    for (t, src) in [(0.0, 0), (1.0, 1)] {
        let s = a.at(t).unwrap();
        assert_eq!(s.combine, Some(Csg::Object(2)));
        assert_eq!(s.objects[2].form, s.objects[src].form);
        assert_eq!(s.objects[2].color, s.objects[src].color);
    }
    let s = a.at(0.25).unwrap();
    assert_eq!(s.objects[2].color, DVec3::new(0.75, 0.0, 0.25));
    assert_eq!(s.objects[2].form.perturbations.len(), 2);
    let flat = FlatScene::lower(&s).unwrap();
    for p in [[0.0, 0.0, 0.0], [0.1, 0.55, 0.0], [0.7, 0.1, 0.1]] {
        let want = 0.75 * s.objects[0].form.eval(DVec3::from_array(p))
            + 0.25 * s.objects[1].form.eval(DVec3::from_array(p));
        assert!(close(flat.eval(DVec3::from_array(p)), want));
    }
    // with combine, the sources can be rendered too
    let s = at(&format!("{MORPH}[scene]\ncombine = \"m | a\"\n"), 0.5);
    assert_eq!(
        s.combine,
        Some(Csg::Union(
            Box::new(Csg::Object(2)),
            Box::new(Csg::Object(0))
        ))
    );
    // an explicit colour, a transform and an offset on the morph; a morph of a morph
    let s = at(
        &format!("{MORPH}color = [0, 1, 0]\ntransform = {{ translate = [0.1, 0, 0] }}\noffset = 0.01\n[[object]]\nname = \"n\"\nmorph = {{ from = \"m\", to = \"a\", s = 0.5 }}\n"),
        0.0,
    );
    assert_eq!(s.objects[2].color, DVec3::new(0.0, 1.0, 0.0));
    assert_eq!(s.combine, Some(Csg::Object(3)));
    let want = s.objects[0]
        .form
        .transformed(&DAffine3::from_translation(DVec3::new(0.1, 0.0, 0.0)))
        .offset(0.01);
    assert_eq!(s.objects[2].form, want);
    assert_eq!(s.objects[3].color, DVec3::new(0.5, 0.5, 0.0));
    // the morph may come before its sources
    let s = at("[[object]]\nmorph = { from = \"a\", to = \"b\", s = 1 }\n[[object]]\nname = \"a\"\nbase = \"1 - x^2\"\n[[object]]\nname = \"b\"\nbase = \"1 - y^2\"\n", 0.0);
    assert_eq!(s.objects[0].form, s.objects[2].form);
    assert_eq!(s.combine, Some(Csg::Object(0)));
}

#[test]
fn morph_errors_are_located() {
    let e = err(&MORPH.replace("to = \"b\"", "to = \"c\""));
    located(&e, 19, 28, "object[2].morph.to");
    assert!(
        e.hint.as_deref().unwrap().contains("valid names: a, b, m"),
        "{e}"
    );

    let e = err("[[object]]\nname = \"a\"\nmorph = { from = \"a\", to = \"a\", s = 0 }\n");
    located(&e, 3, 18, "object[0].morph.from");

    let e = err("[[object]]\nname = \"a\"\nmorph = { from = \"b\", to = \"b\", s = 0 }\n[[object]]\nname = \"b\"\nmorph = { from = \"a\", to = \"a\", s = 0 }\n");
    assert!(e.message.contains("cycle"), "{e}");

    let e = err(&format!("{MORPH}base = \"1 - x^2\"\n"));
    located(&e, 20, 1, "object[2].base");

    let e = err("[[object]]\nname = \"a\"\nbase = \"1 - x^2\"\n[[object]]\nmorph = { from = \"a\", to = \"a\" }\n");
    located(&e, 5, 9, "object[1].morph.s");

    let e = err("[[object]]\nname = \"a\"\nbase = \"1 - x^2\"\n[[object]]\nmorph = { from = \"a\", to = \"a\", t = 1 }\n");
    located(&e, 5, 33, "object[1].morph.t");
}

#[test]
fn offset_moves_the_constant_term() {
    let s = at("[[object]]\nbase = { sphere = { radius = 0.8 } }\noffset = { keys = [[0, 0.15], [1, -0.17]] }\n", 0.0);
    let q = s.objects[0].form.base;
    assert!(close(q.eval(DVec3::ZERO), 0.49));
    let s = at("[[object]]\nbase = { sphere = { radius = 0.8 } }\noffset = { keys = [[0, 0.15], [1, -0.17]] }\n", 1.0);
    assert!(close(s.objects[0].form.base.eval(DVec3::ZERO), 0.81));
}

// ---------------------------------------------------------------- clip

#[test]
fn clip_plane_and_box() {
    let s = at(&format!("{SPHERE}[scene]\nclip = {{ plane = {{ normal = [0, 0, 2], offset = {{ keys = [[0, 0.2], [1, -0.2]] }} }} }}\n"), 1.0);
    assert_eq!(s.objects.len(), 2);
    let f = FlatScene::lower(&s).unwrap();
    assert!(f.eval(DVec3::new(0.0, 0.0, -0.15)) > 0.0);
    assert!(f.eval(DVec3::new(0.0, 0.0, -0.05)) < 0.0);
    let n = f.normal(DVec3::new(0.0, 0.0, -0.1));
    assert!(close(n[2], 1.0), "{n:?}");
    assert_eq!(
        f.objects[f.sample(DVec3::new(0.0, 0.0, -0.1)).object as usize].color,
        s.objects[0].color
    );

    let s = at(&format!("{SPHERE}[scene]\nclip = {{ box = {{ min = [0, 0, 0], max = [1, 1, 1] }}, keep = \"outside\", color = [0.1, 0.2, 0.3] }}\n"), 0.0);
    assert_eq!(s.objects.len(), 7);
    let f = FlatScene::lower(&s).unwrap();
    assert!(f.eval(DVec3::new(0.1, 0.1, 0.1)) < 0.0);
    assert!(f.eval(DVec3::new(-0.1, 0.1, 0.1)) > 0.0);
    let p = [0.1, 0.2, 0.0];
    assert!(f.eval(DVec3::from_array(p)).abs() < 1e-12);
    assert_eq!(
        f.objects[f.sample(DVec3::from_array(p)).object as usize].color,
        DVec3::new(0.1, 0.2, 0.3)
    );
    // the outward normal of the cut face points into the removed box
    let n = f.normal(DVec3::from_array(p));
    assert!(close(n[2], 1.0), "{n:?}");
}

#[test]
fn clip_errors_are_located() {
    let e = err(&format!("{SPHERE}[scene]\nclip = {{ }}\n"));
    located(&e, 5, 8, "scene.clip.plane");
    let e = err(&format!("{SPHERE}[scene]\nclip = {{ plane = {{ normal = [0, 0, 1] }}, box = {{ min = [0, 0, 0], max = [1, 1, 1] }} }}\n"));
    located(&e, 5, 42, "scene.clip.box");
    let e = err(&format!(
        "{SPHERE}[scene]\nclip = {{ plane = {{ normal = [0, 0, 0] }} }}\n"
    ));
    located(&e, 5, 29, "scene.clip.plane.normal");
    let e = err(&format!(
        "{SPHERE}[scene]\nclip = {{ box = {{ min = [0, 0, 0], max = [1, 0, 1] }} }}\n"
    ));
    located(&e, 5, 41, "scene.clip.box.max");
    assert!(e.message.contains("empty along y"), "{e}");
    let e = err(&format!(
        "{SPHERE}[scene]\nclip = {{ plane = {{ normal = [0, 0, 1] }}, keep = \"above\" }}\n"
    ));
    located(&e, 5, 49, "scene.clip.keep");
    let e = err(&format!(
        "{SPHERE}[scene]\nclip = {{ plane = {{ normal = [0, 0, 1], ofset = 1 }} }}\n"
    ));
    located(&e, 5, 40, "scene.clip.plane.ofset");
}

// ---------------------------------------------------------------- the animated examples

#[test]
fn animated_examples_load_at_every_frame() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples");
    for name in ["breathing-blob", "morph", "cutaway"] {
        let path = dir.join(format!("{name}.toml"));
        let a = fbs_core::load_animated(path.to_str().unwrap()).unwrap_or_else(|e| panic!("{e}"));
        assert!(!a.is_static(), "{name}");
        assert!(a.duration() > 0.0, "{name}");
        for i in 0..=48 {
            let s = a
                .at(a.duration() * i as f64 / 48.0)
                .unwrap_or_else(|e| panic!("{e}"));
            FlatScene::lower(&s).unwrap();
        }
    }
}

#[test]
fn the_documented_animation_examples_hold() {
    let doc = std::fs::read_to_string(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../docs/scene-format.md"),
    )
    .unwrap();
    let sec = doc.split("\n## Animation\n").nth(1).unwrap();
    let sec = sec.split("\n## ").next().unwrap();
    let blocks: Vec<&str> = sec
        .split("```toml\n")
        .skip(1)
        .map(|b| b.split("```").next().unwrap())
        .collect();
    assert_eq!(blocks.len(), 3);
    // the overview: a complete scene
    let a = anim(blocks[0]);
    assert_eq!(a.duration(), 4.0);
    for t in [0.0, 0.5, 1.0, 2.5, 4.0] {
        a.at(t).unwrap();
    }
    // the morph object, with its sources
    let text = format!(
        "[[object]]\nname = \"crown\"\nbase = \"0.3 - x^2 - y^2 - z^2\"\n\
         [[object]]\nname = \"pebble\"\ncolor = [0, 0, 1]\nbase = \"0.2 - x^2 - 2*y^2 - z^2\"\n{}",
        blocks[1]
    );
    let s = at(&text, 1.0);
    assert_eq!(s.objects[2].color, DVec3::new(0.6, 0.5, 0.5));
    assert_eq!(s.combine, Some(Csg::Object(2)));
    // the clip, and its alternative
    let s = at(&format!("{SPHERE}{}", blocks[2]), 3.0);
    assert_eq!(s.objects.len(), 2);
    let alt = blocks[2]
        .replace("clip = { plane", "# clip = { plane")
        .replace("# or: ", "");
    let s = at(&format!("{SPHERE}{alt}"), 0.0);
    assert_eq!(s.objects.len(), 7);
    // the error quoted in the text
    let e = anim("[[object]]\nbase = { sphere = { radius = { keys = [[0, 0.5], [1, -0.5]] } } }\n")
        .at(0.75)
        .unwrap_err();
    assert!(
        sec.contains(&format!("at `{}`: {}", e.key.unwrap(), e.message)),
        "{}",
        e.message
    );
}
