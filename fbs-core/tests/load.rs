//! Tests of the scene loader: every error path, the shorthands, the expression expander, the
//! combine parser and the example scenes.

use fbs_core::glam::DVec3;
use fbs_core::load::{load_scene, parse_combine, parse_quadric_expr, parse_scene, SceneError};
use fbs_core::model::{Csg, Projection, DEFAULT_COLOR};
use fbs_core::{FlatScene, Light, Quadric, Scene};

const OBJ: &str = "[[object]]\nbase = \"0.64 - x^2 - y^2 - z^2\"\n";

fn ok(text: &str) -> Scene {
    parse_scene(text, "t.toml", "t").unwrap_or_else(|e| panic!("unexpected error: {e}\n{text}"))
}

fn err(text: &str) -> SceneError {
    match parse_scene(text, "t.toml", "t") {
        Ok(_) => panic!("expected an error for:\n{text}"),
        Err(e) => {
            assert_eq!(e.file.as_deref(), Some("t.toml"));
            e
        }
    }
}

/// Assert line, column and key of an error.
#[track_caller]
fn at(e: &SceneError, line: usize, col: usize, key: Option<&str>) {
    assert_eq!(
        (e.line, e.column, e.key.as_deref()),
        (Some(line), Some(col), key),
        "{e}"
    );
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-12 * (1.0 + a.abs().max(b.abs()))
}

const PTS: [[f64; 3]; 5] = [
    [0.0, 0.0, 0.0],
    [0.3, -0.2, 0.5],
    [-0.7, 0.4, 0.1],
    [1.2, 0.9, -0.6],
    [0.05, 0.6, -0.3],
];

// ---------------------------------------------------------------- TOML syntax and structure

#[test]
fn toml_syntax_error_is_located() {
    let e = err("[render]\nwidth = 5\nheight = = 3\n");
    assert_eq!(e.line, Some(3));
    assert!(e.column.is_some());
    assert!(e.message.starts_with("invalid TOML"), "{e}");
    let e = err("[render\n");
    assert_eq!((e.line, e.column), (Some(1), Some(8)));
    let e = err("[render]\nwidth = 1\nwidth = 2\n");
    assert_eq!(e.line, Some(3));
    assert!(e.message.contains("duplicate key"), "{e}");
}

#[test]
fn unknown_keys_everywhere() {
    let e = err(&format!("colour = 1\n{OBJ}"));
    at(&e, 1, 1, Some("colour"));
    assert!(
        e.hint
            .as_deref()
            .unwrap()
            .contains("render, camera, light, object, scene"),
        "{e}"
    );

    let e = err(&format!("[render]\nwidht = 5\n{OBJ}"));
    at(&e, 2, 1, Some("render.widht"));
    let hint = e.hint.unwrap();
    assert!(hint.contains("did you mean `width`?"), "{hint}");
    assert!(
        hint.contains("width, height, background, epsilon"),
        "{hint}"
    );

    let e = err("[[object]]\nbase = \"1\"\n  colour = [1, 0, 0]\n");
    at(&e, 3, 3, Some("object[0].colour"));
    assert!(e
        .hint
        .unwrap()
        .contains("name, color, base, transform, perturbation"));

    let e = err(&format!(
        "{OBJ}[[object.perturbation]]\nquadric = \"1\"\nform_factor = 1\nf = 2\n"
    ));
    at(&e, 6, 1, Some("object[0].perturbation[0].f"));

    let e = err("[[object]]\nbase = { sphere = { center = [0, 0, 0], radius = 1, r = 2 } }\n");
    at(&e, 2, 53, Some("object[0].base.sphere.r"));

    let e = err("[[object]]\nbase = { cone = { } }\n");
    at(&e, 2, 10, Some("object[0].base.cone"));
    assert!(e
        .hint
        .unwrap()
        .contains("sphere, ellipsoid, cylinder, plane, coefficients"));

    let e = err(&format!("[camera]\nprojection = \"perspective\"\neye = [0, 0, 3]\ntarget = [0, 0, 0]\nfov = 30\n{OBJ}"));
    at(&e, 5, 1, Some("camera.fov"));
    assert!(e.hint.unwrap().contains("did you mean `fov_y`?"));

    let e = err(&format!("[[light]]\ndir = [1, 0, 0]\n{OBJ}"));
    at(&e, 2, 1, Some("light[0].dir"));

    let e = err(&format!("{OBJ}transform = {{ move = [0, 0, 0] }}\n"));
    at(&e, 3, 15, Some("object[0].transform.move"));

    let e = err(&format!("{OBJ}[scene]\ncombin = \"a\"\n"));
    at(&e, 4, 1, Some("scene.combin"));
}

#[test]
fn wrong_types() {
    let e = err(&format!("[render]\nwidth = \"big\"\n{OBJ}"));
    at(&e, 2, 9, Some("render.width"));
    assert!(e.message.contains("expected an integer"), "{e}");
    assert!(e.message.contains("\"big\""), "{e}");

    let e = err(&format!("[render]\nwidth = 512.5\n{OBJ}"));
    at(&e, 2, 9, Some("render.width"));

    let e = err(&format!("[render]\nepsilon = \"small\"\n{OBJ}"));
    at(&e, 2, 11, Some("render.epsilon"));
    assert!(e.message.contains("expected a number"), "{e}");

    let e = err(&format!("render = 3\n{OBJ}"));
    at(&e, 1, 10, Some("render"));
    assert!(e.message.contains("expected a table"), "{e}");

    let e = err("object = 3\n");
    at(&e, 1, 10, Some("object"));
    assert!(e.message.contains("array of tables"), "{e}");

    let e = err("[[object]]\nbase = 3\n");
    at(&e, 2, 8, Some("object[0].base"));
    assert!(e.message.contains("expression string or a table"), "{e}");

    let e = err("[[object]]\nbase = \"1\"\nname = 7\n");
    at(&e, 3, 8, Some("object[0].name"));

    let e = err(&format!("{OBJ}color = [1, \"x\", 0]\n"));
    at(&e, 3, 13, Some("object[0].color[1]"));

    let e = err(&format!("[camera]\nprojection = 3\n{OBJ}"));
    at(&e, 2, 14, Some("camera.projection"));

    let e = err(&format!("{OBJ}transform = {{ scale = \"big\" }}\n"));
    at(&e, 3, 23, Some("object[0].transform.scale"));
    assert!(
        e.message.contains("a number or an array of 3 numbers"),
        "{e}"
    );
}

#[test]
fn integers_are_accepted_where_floats_are_expected() {
    let s = ok("[render]\nwidth = 512\nepsilon = 1\nbackground = [0, 1, 0]\n\
                [[object]]\nbase = { sphere = { center = [0, 0, 0.5], radius = 1 } }\n\
                [[object.perturbation]]\nquadric = { sphere = { center = [0, 0, 1], radius = 0.1 } }\nform_factor = 200000\n");
    assert_eq!(s.render.width, 512);
    assert_eq!(s.render.epsilon, 1.0);
    assert_eq!(s.render.background, DVec3::new(0.0, 1.0, 0.0));
    assert_eq!(s.objects[0].form.perturbations[0].form_factor, 200000.0);
    assert!(close(
        s.objects[0].form.base.eval(DVec3::new(0.0, 0.0, 0.5)),
        1.0
    ));
}

#[test]
fn non_finite_numbers_are_rejected() {
    let e = err(&format!("[render]\nepsilon = nan\n{OBJ}"));
    at(&e, 2, 11, Some("render.epsilon"));
    assert!(e.message.contains("finite"), "{e}");

    let e = err(&format!(
        "{OBJ}[[object.perturbation]]\nquadric = \"1\"\nform_factor = inf\n"
    ));
    at(&e, 5, 15, Some("object[0].perturbation[0].form_factor"));

    let e = err("[[object]]\nbase = { sphere = { center = [0, -inf, 0], radius = 1 } }\n");
    at(&e, 2, 34, Some("object[0].base.sphere.center[1]"));

    let e = err(&format!("{OBJ}transform = {{ rotate = [0, +nan, 0] }}\n"));
    at(&e, 3, 28, Some("object[0].transform.rotate[1]"));

    // an overflowing expression number
    let e = err("[[object]]\nbase = \"1e400 - x^2\"\n");
    at(&e, 2, 9, Some("object[0].base"));
}

#[test]
fn image_sizes() {
    for (v, col) in [("0", 9), ("-5", 9)] {
        let e = err(&format!("[render]\nwidth = {v}\n{OBJ}"));
        at(&e, 2, col, Some("render.width"));
        assert!(e.message.contains("at least 1"), "{e}");
    }
    let e = err(&format!("[render]\nheight = 0\n{OBJ}"));
    at(&e, 2, 10, Some("render.height"));
    let e = err(&format!("[render]\nwidth = 16385\n{OBJ}"));
    at(&e, 2, 9, Some("render.width"));
    assert!(e.message.contains("16384"), "{e}");
    let s = ok(&format!("[render]\nwidth = 16384\nheight = 1\n{OBJ}"));
    assert_eq!((s.render.width, s.render.height), (16384, 1));
}

#[test]
fn epsilon_must_be_positive() {
    for v in ["0", "-1e-5", "0.0", "2"] {
        let e = err(&format!("[render]\nepsilon = {v}\n{OBJ}"));
        at(&e, 2, 11, Some("render.epsilon"));
    }
    assert_eq!(
        ok(&format!("[render]\nepsilon = 1e-3\n{OBJ}"))
            .render
            .epsilon,
        1e-3
    );
}

#[test]
fn colours() {
    let e = err(&format!("{OBJ}color = [1.5, 0, 0]\n"));
    at(&e, 3, 10, Some("object[0].color[0]"));
    assert!(e.message.contains("outside [0, 1]"), "{e}");
    let e = err(&format!("{OBJ}color = [0.5, 0.5, -0.1]\n"));
    at(&e, 3, 20, Some("object[0].color[2]"));
    let e = err(&format!("{OBJ}color = [0.5, 0.5]\n"));
    at(&e, 3, 9, Some("object[0].color"));
    assert!(e.message.contains("3 numbers"), "{e}");
    let e = err(&format!("{OBJ}color = \"red\"\n"));
    at(&e, 3, 9, Some("object[0].color"));
    let e = err(&format!("[render]\nbackground = [0, 0, 0, 1]\n{OBJ}"));
    at(&e, 2, 14, Some("render.background"));
    let s = ok(OBJ);
    assert_eq!(s.objects[0].color, DEFAULT_COLOR);
}

// ---------------------------------------------------------------- expressions in scene files

#[test]
fn degree_above_two_names_the_term() {
    let e = err("[[object]]\nbase = \"1 - x^2*y\"\n");
    // the string starts at column 8; the term `- x^2*y` ... its product starts at offset 4
    at(&e, 2, 13, Some("object[0].base"));
    assert!(e.message.contains("`x^2*y`"), "{e}");
    let e = err(&format!(
        "{OBJ}[[object.perturbation]]\nquadric = \"x*y*z\"\nform_factor = 1\n"
    ));
    at(&e, 4, 12, Some("object[0].perturbation[0].quadric"));
    assert!(e.message.contains("`x*y*z`"), "{e}");
}

#[test]
fn expression_syntax_errors_point_into_the_string() {
    // basic string on one line: column of the string start + 1 + offset
    let e = err("[[object]]\nbase = \"1 - x^2 + \"\n");
    at(&e, 2, 19, Some("object[0].base"));
    assert!(e.message.contains("expected a number, x, y, z"), "{e}");
    let e = err("[[object]]\nbase = \"0.5 - w^2\"\n");
    at(&e, 2, 15, Some("object[0].base"));
    assert!(e.message.contains("unknown name `w`"), "{e}");
    // literal strings have no escapes either
    let e = err("[[object]]\nbase = '1 - (x'\n");
    at(&e, 2, 15, Some("object[0].base"));
    // escapes or several lines: the string's start, with the offset in the message
    let e = err("[[object]]\nbase = \"1 \\u002D x ^ y\"\n");
    at(&e, 2, 8, Some("object[0].base"));
    assert!(e.message.contains("offset"), "{e}");
    let e = err("[[object]]\nbase = \"\"\"\n1 - x^2 +\n\"\"\"\n");
    at(&e, 2, 8, Some("object[0].base"));
    // non-integer exponent
    let e = err("[[object]]\nbase = \"1 - x^2.5\"\n");
    at(&e, 2, 15, Some("object[0].base"));
    assert!(e.message.contains("non-negative integer"), "{e}");
    let e = err("[[object]]\nbase = \"1 - x^-2\"\n");
    at(&e, 2, 15, Some("object[0].base"));
    assert!(e.message.contains("non-negative integer"), "{e}");
    // too long
    let long = format!("[[object]]\nbase = \"{}1\"\n", "0 + ".repeat(2600));
    let e = err(&long);
    at(&e, 2, 8, Some("object[0].base"));
    assert!(e.message.contains("too long"), "{e}");
}

// ---------------------------------------------------------------- objects and combine

#[test]
fn object_names() {
    let e = err("[[object]]\nname = \"a\"\nbase = \"1\"\n[[object]]\nname = \"a\"\nbase = \"1\"\n");
    at(&e, 5, 8, Some("object[1].name"));
    assert!(e.message.contains("duplicate object name `a`"), "{e}");
    assert!(e.hint.unwrap().contains("object[0]"));
    let e = err("[[object]]\nname = \"my body\"\nbase = \"1\"\n");
    at(&e, 2, 8, Some("object[0].name"));
}

#[test]
fn combine_errors() {
    let two =
        "[[object]]\nname = \"body\"\nbase = \"1\"\n[[object]]\nname = \"hole\"\nbase = \"1\"\n";
    let e = err(&format!("{two}[scene]\ncombine = \"body - hol\"\n"));
    at(&e, 8, 19, Some("scene.combine"));
    assert!(e.message.contains("unknown object `hol`"), "{e}");
    assert!(e.message.contains("body, hole"), "{e}");
    let e = err(&format!("{two}[scene]\ncombine = \"body - \"\n"));
    at(&e, 8, 19, Some("scene.combine"));
    let e = err(&format!("{two}[scene]\ncombine = \"(body | hole\"\n"));
    at(&e, 8, 24, Some("scene.combine"));
    let e = err(&format!("{two}[scene]\ncombine = \"body + hole\"\n"));
    at(&e, 8, 17, Some("scene.combine"));
    let e = err(&format!("{OBJ}[scene]\ncombine = \"a\"\n"));
    assert!(e.message.contains("no object has a `name`"), "{e}");
}

#[test]
fn combine_with_unnamed_objects_renders_only_the_named_ones() {
    let s = ok("[[object]]\nname = \"a\"\nbase = \"1\"\n[[object]]\nbase = \"1\"\n[[object]]\nname = \"b\"\nbase = \"1\"\n\
                [scene]\ncombine = \"b - a\"\n");
    assert_eq!(s.objects.len(), 3);
    assert_eq!(
        s.combine,
        Some(Csg::Difference(
            Box::new(Csg::Object(2)),
            Box::new(Csg::Object(0))
        ))
    );
    // without combine: the union of all objects
    let s = ok(&format!("{OBJ}{OBJ}"));
    assert_eq!(s.combine, None);
    assert_eq!(s.csg(), Csg::union_of(2));
}

#[test]
fn empty_scene() {
    let e = err("");
    assert_eq!((e.line, e.key.as_deref()), (None, None));
    assert!(e.message.contains("no objects"), "{e}");
    let e = err("[render]\nwidth = 5\n");
    assert!(e.message.contains("no objects"), "{e}");
    let e = err("object = []\n");
    at(&e, 1, 10, Some("object"));
}

#[test]
fn missing_base_and_perturbation_parts() {
    let e = err("[render]\nwidth = 4\n[[object]]\nname = \"a\"\n");
    at(&e, 3, 1, Some("object[0].base"));
    assert!(e.message.contains("missing `base`"), "{e}");
    let e = err(&format!("{OBJ}[[object.perturbation]]\nform_factor = 1\n"));
    at(&e, 3, 1, Some("object[0].perturbation[0].quadric"));
    let e = err(&format!("{OBJ}[[object.perturbation]]\nquadric = \"1\"\n"));
    at(&e, 3, 1, Some("object[0].perturbation[0].form_factor"));
}

// ---------------------------------------------------------------- transforms and shorthands

#[test]
fn zero_scale() {
    let e = err(&format!("{OBJ}transform = {{ scale = 0 }}\n"));
    at(&e, 3, 23, Some("object[0].transform.scale"));
    assert!(e.message.contains("zero"), "{e}");
    let e = err(&format!("{OBJ}transform = {{ scale = [1, 0.0, 1] }}\n"));
    at(&e, 3, 23, Some("object[0].transform.scale"));
    assert!(e.message.contains("along y"), "{e}");
    let e = err(&format!("{OBJ}transform = {{ scale = [1, 1] }}\n"));
    at(&e, 3, 23, Some("object[0].transform.scale"));
}

#[test]
fn transform_moves_base_and_perturbations() {
    let s = ok("[[object]]\nbase = { sphere = { center = [0, 0, 0], radius = 1 } }\n\
                transform = { scale = [0.5, 0.25, 0.5], rotate = [0, 0, 90], translate = [0.1, 0.2, 0.3] }\n\
                [[object.perturbation]]\nquadric = { sphere = { center = [1, 0, 0], radius = 0.5 } }\nform_factor = 3\n");
    let f = &s.objects[0].form;
    let m = fbs_core::affine_from_srt(
        DVec3::new(0.5, 0.25, 0.5),
        DVec3::new(0.0, 0.0, 90.0),
        DVec3::new(0.1, 0.2, 0.3),
    );
    let base = Quadric::sphere(DVec3::ZERO, 1.0);
    let pert = Quadric::sphere(DVec3::new(1.0, 0.0, 0.0), 0.5);
    for p in PTS {
        let w = m.transform_point3(DVec3::from_array(p));
        assert!(close(f.base.eval(w), base.eval(DVec3::from_array(p))));
        assert!(close(
            f.perturbations[0].quadric.eval(w),
            pert.eval(DVec3::from_array(p))
        ));
    }
    // scale = 0.3 is uniform
    let s = ok(&format!("{OBJ}transform = {{ scale = 0.3 }}\n"));
    assert!(close(
        s.objects[0].form.base.eval(DVec3::new(0.24, 0.0, 0.0)),
        0.0
    ));
}

#[test]
fn shorthands_match_their_closed_forms() {
    let q = |table: &str| {
        ok(&format!("[[object]]\nbase = {table}\n")).objects[0]
            .form
            .base
    };

    let s = q("{ sphere = { center = [0.1, -0.2, 0.3], radius = 0.5 } }");
    for p in PTS {
        let d2 = (p[0] - 0.1).powi(2) + (p[1] + 0.2).powi(2) + (p[2] - 0.3).powi(2);
        assert!(close(s.eval(DVec3::from_array(p)), 0.25 - d2));
    }
    assert_eq!(
        q("{ sphere = { radius = 2 } }"),
        Quadric::sphere(DVec3::ZERO, 2.0)
    );

    let (c, r): ([f64; 3], [f64; 3]) = ([0.2, 0.0, -0.1], [0.5, 0.25, 0.8]);
    let e = q("{ ellipsoid = { center = [0.2, 0, -0.1], radii = [0.5, 0.25, 0.8] } }");
    let k = (r[0] * r[1] * r[2]).powf(2.0 / 3.0);
    for p in PTS {
        let v: f64 = (0..3).map(|i| ((p[i] - c[i]) / r[i]).powi(2)).sum();
        assert!(
            close(e.eval(DVec3::from_array(p)), k * (1.0 - v)),
            "{} vs {}",
            e.eval(DVec3::from_array(p)),
            k * (1.0 - v)
        );
    }

    let cy = q("{ cylinder = { center = [0.1, 0.2, 0], axis = [0, 0, 3], radius = 0.4 } }");
    for p in PTS {
        let d2 = (p[0] - 0.1).powi(2) + (p[1] - 0.2).powi(2);
        assert!(close(cy.eval(DVec3::from_array(p)), 0.16 - d2));
    }
    let cy = q("{ cylinder = { axis = [1, 1, 0], radius = 0.5 } }");
    for p in PTS {
        let along = (p[0] + p[1]) / 2f64.sqrt();
        let d2 = p[0] * p[0] + p[1] * p[1] + p[2] * p[2] - along * along;
        assert!(close(cy.eval(DVec3::from_array(p)), 0.25 - d2));
    }

    let pl = q("{ plane = { normal = [0, 2, 0], offset = 0.5 } }");
    for p in PTS {
        // inside where normal . X <= offset; the value is a signed distance to y = 0.25
        assert!(close(pl.eval(DVec3::from_array(p)), 0.25 - p[1]));
    }

    let co = q("{ coefficients = { xx = 1, yy = 2, zz = 3, xy = 4, xz = 5, yz = 6, x = 7, y = 8, z = 9, c = 10 } }");
    assert_eq!(
        co,
        Quadric::new([1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0, 10.0])
    );
    for p in PTS {
        let [x, y, z] = p;
        let v = x * x
            + 2.0 * y * y
            + 3.0 * z * z
            + 4.0 * x * y
            + 5.0 * x * z
            + 6.0 * y * z
            + 7.0 * x
            + 8.0 * y
            + 9.0 * z
            + 10.0;
        assert!(close(co.eval(DVec3::from_array(p)), v));
    }
    assert_eq!(
        q("{ coefficients = { c = 1, zz = -1 } }"),
        Quadric::new([0.0, 0.0, -1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0])
    );
}

#[test]
fn shorthand_errors() {
    let e = err("[[object]]\nbase = { sphere = { center = [0, 0, 0], radius = 0 } }\n");
    at(&e, 2, 50, Some("object[0].base.sphere.radius"));
    let e = err("[[object]]\nbase = { sphere = { center = [0, 0, 0], radius = -1 } }\n");
    at(&e, 2, 50, Some("object[0].base.sphere.radius"));
    let e = err("[[object]]\nbase = { sphere = { center = [0, 0, 0] } }\n");
    at(&e, 2, 19, Some("object[0].base.sphere.radius"));
    assert!(e.message.contains("missing `radius`"), "{e}");
    let e = err("[[object]]\nbase = { ellipsoid = { radii = [1, 0, 1] } }\n");
    at(&e, 2, 36, Some("object[0].base.ellipsoid.radii[1]"));
    let e = err("[[object]]\nbase = { cylinder = { axis = [0, 0, 0], radius = 1 } }\n");
    at(&e, 2, 30, Some("object[0].base.cylinder.axis"));
    assert!(e.message.contains("zero vector"), "{e}");
    let e = err("[[object]]\nbase = { cylinder = { axis = [0, 0, 1], radius = -0.5 } }\n");
    at(&e, 2, 50, Some("object[0].base.cylinder.radius"));
    let e = err("[[object]]\nbase = { plane = { normal = [0, 0, 0], offset = 1 } }\n");
    at(&e, 2, 29, Some("object[0].base.plane.normal"));
    assert!(e.message.contains("zero vector"), "{e}");
    let e = err("[[object]]\nbase = { sphere = { radius = 1 }, plane = { normal = [0, 1, 0] } }\n");
    at(&e, 2, 35, Some("object[0].base.plane"));
    assert!(e.message.contains("exactly one"), "{e}");
    let e = err("[[object]]\nbase = {}\n");
    at(&e, 2, 8, Some("object[0].base"));
    let e = err("[[object]]\nbase = { coefficients = { xxx = 1 } }\n");
    at(&e, 2, 27, Some("object[0].base.coefficients.xxx"));
}

// ---------------------------------------------------------------- camera, lights, bounds

#[test]
fn camera() {
    let e = err(&format!("[camera]\nprojection = \"fisheye\"\n{OBJ}"));
    at(&e, 2, 14, Some("camera.projection"));
    assert!(e
        .hint
        .unwrap()
        .contains("\"orthographic\", \"perspective\""));

    let e = err(&format!(
        "[camera]\nprojection = \"perspective\"\ntarget = [0, 0, 0]\n{OBJ}"
    ));
    at(&e, 1, 1, Some("camera.eye"));
    assert!(e.message.contains("missing `eye`"), "{e}");
    let e = err(&format!(
        "[camera]\nprojection = \"perspective\"\neye = [0, 0, 3]\n{OBJ}"
    ));
    at(&e, 1, 1, Some("camera.target"));

    let s = ok(&format!(
        "[camera]\nprojection = \"perspective\"\neye = [0, 0, 3]\ntarget = [0, 0, 0]\n{OBJ}"
    ));
    assert_eq!(
        s.camera.projection,
        Projection::Perspective {
            eye: DVec3::new(0.0, 0.0, 3.0),
            target: DVec3::ZERO,
            up: DVec3::new(0.0, 1.0, 0.0),
            fov_y: 45.0
        }
    );

    for v in ["0", "180", "-10", "200"] {
        let e = err(&format!(
            "[camera]\nprojection = \"perspective\"\neye = [0, 0, 3]\ntarget = [0, 0, 0]\nfov_y = {v}\n{OBJ}"
        ));
        at(&e, 5, 9, Some("camera.fov_y"));
    }
    let e = err(&format!(
        "[camera]\nprojection = \"perspective\"\neye = [0, 0, 3]\ntarget = [0, 0, 3]\n{OBJ}"
    ));
    at(&e, 4, 10, Some("camera.target"));
    let e = err(&format!(
        "[camera]\nprojection = \"perspective\"\neye = [0, 3, 0]\ntarget = [0, 0, 0]\n{OBJ}"
    ));
    // up defaults to [0, 1, 0], parallel to this view direction: located at the table
    at(&e, 1, 1, Some("camera.up"));
    let e = err(&format!(
        "[camera]\nprojection = \"perspective\"\neye = [0, 0, 3]\ntarget = [0, 0, 0]\nup = [0, 0, 0]\n{OBJ}"
    ));
    at(&e, 5, 6, Some("camera.up"));

    // perspective keys on the orthographic camera
    let e = err(&format!("[camera]\neye = [0, 0, 3]\n{OBJ}"));
    at(&e, 2, 1, Some("camera.eye"));
    assert!(e.hint.unwrap().contains("perspective"));
    assert_eq!(
        ok(&format!("[camera]\nprojection = \"orthographic\"\n{OBJ}"))
            .camera
            .projection,
        Projection::Orthographic
    );
}

#[test]
fn lights() {
    let e = err(&format!("[[light]]\ndirection = [0, 0, 0]\n{OBJ}"));
    at(&e, 2, 13, Some("light[0].direction"));
    assert!(e.message.contains("zero vector"), "{e}");
    let e = err(&format!(
        "[[light]]\ndirection = [0, 0, 1]\n[[light]]\nintensity = -1\n{OBJ}"
    ));
    at(&e, 4, 13, Some("light[1].intensity"));
    let s = ok(&format!("[[light]]\ndirection = [0, 0, 2]\nintensity = 0.5\n[[light]]\ndirection = [3, 0, 4]\n{OBJ}"));
    assert_eq!(
        s.lights[0],
        Light {
            direction: DVec3::new(0.0, 0.0, 1.0),
            intensity: 0.5
        }
    );
    assert!(close(s.lights[1].direction[0], 0.6) && close(s.lights[1].direction[2], 0.8));
    assert_eq!(s.lights[1].intensity, 1.0);
    assert_eq!(ok(OBJ).lights, vec![Light::default()]);
}

#[test]
fn bounds() {
    let e = err(&format!(
        "{OBJ}[scene]\nbounds = [[-1, 1, -1], [1, 1, 1]]\n"
    ));
    at(&e, 4, 10, Some("scene.bounds"));
    assert!(e.message.contains("along y"), "{e}");
    let e = err(&format!(
        "{OBJ}[scene]\nbounds = [[1, -1, -1], [-1, 1, 1]]\n"
    ));
    at(&e, 4, 10, Some("scene.bounds"));
    let e = err(&format!("{OBJ}[scene]\nbounds = [[-1, -1, -1]]\n"));
    at(&e, 4, 10, Some("scene.bounds"));
    let e = err(&format!("{OBJ}[scene]\nbounds = [[-1, -1], [1, 1, 1]]\n"));
    at(&e, 4, 11, Some("scene.bounds[0]"));
    let s = ok(&format!(
        "{OBJ}[scene]\nbounds = [[-1, -0.5, -1], [1, 0.5, 1.5]]\n"
    ));
    assert_eq!(s.bounds.unwrap().max, DVec3::new(1.0, 0.5, 1.5));
}

// ---------------------------------------------------------------- limits

#[test]
fn perturbation_limit() {
    let mut text = String::from("[[object]]\nbase = \"1\"\nperturbation = [\n");
    for _ in 0..100_001 {
        text.push_str("{quadric=\"1\",form_factor=1},\n");
    }
    text.push_str("]\n");
    let e = err(&text);
    assert_eq!(e.line, Some(100_004));
    assert_eq!(e.key.as_deref(), Some("object[0].perturbation[100000]"));
    assert!(e.message.contains("100000"), "{e}");
}

#[test]
fn nesting_does_not_overflow() {
    let deep = format!("{}x{}", "(".repeat(4000), ")".repeat(4000));
    let e = parse_quadric_expr(&deep).unwrap_err();
    assert!(e.message.contains("nests too deeply"), "{e}");
    let e = parse_quadric_expr(&"-".repeat(9000)).unwrap_err();
    assert!(e.message.contains("nests too deeply"), "{e}");
    let names = [Some("a".to_string())];
    let e = parse_combine(
        &format!("{}a{}", "(".repeat(4000), ")".repeat(4000)),
        &names,
    )
    .unwrap_err();
    assert!(e.message.contains("too deeply"), "{e}");
    let e = parse_combine(&vec!["a"; 3000].join("|"), &names).unwrap_err();
    assert!(e.message.contains("too deep"), "{e}");
    assert_eq!(
        parse_combine(&vec!["a"; 256].join("|"), &names)
            .unwrap()
            .depth(),
        256
    );
    assert!(parse_combine(&vec!["a"; 257].join("|"), &names).is_err());
}

// ---------------------------------------------------------------- the expression expander

#[test]
fn expander_is_exact() {
    // (x-1)^2 + 2(y+z)(y-z) - 3 = x^2 - 2x + 1 + 2y^2 - 2z^2 - 3
    let q = parse_quadric_expr("(x-1)^2 + 2*(y+z)*(y-z) - 3").unwrap();
    assert_eq!(
        q,
        Quadric::new([1.0, 2.0, -2.0, 0.0, 0.0, 0.0, -2.0, 0.0, 0.0, -2.0])
    );
    let q = parse_quadric_expr("(x+1)^2 - x^2").unwrap();
    assert_eq!(q.degree(), 1);
    assert_eq!(
        q,
        Quadric::new([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 2.0, 0.0, 0.0, 1.0])
    );
    let q = parse_quadric_expr("x^3 - x^3 + (x*y)/2 - -z/.5 + 1e-3 + 2^3 + 4/2/2").unwrap();
    assert_eq!(
        q,
        Quadric::new([
            0.0,
            0.0,
            0.0,
            0.5,
            0.0,
            0.0,
            0.0,
            0.0,
            2.0,
            1e-3 + 8.0 + 1.0
        ])
    );
    let q = parse_quadric_expr(" -x^2 ").unwrap();
    assert_eq!(q.c[0], -1.0);
    assert_eq!(parse_quadric_expr("(x)^0").unwrap(), Quadric::constant(1.0));
    assert_eq!(parse_quadric_expr("5.").unwrap(), Quadric::constant(5.0));
    assert_eq!(parse_quadric_expr("x/(1+1)").unwrap().c[6], 0.5);
    // cancellation up to rounding (docs/scene-format.md)
    let q = parse_quadric_expr("(x + 0.1)^3 - x^3 - 0.3*x^2 - 0.03*x").unwrap();
    assert_eq!(q.degree(), 0);
    assert!(close(q.c[9], 0.001));
    // the closed form at some points
    let q = parse_quadric_expr("(x + 2*y - 0.5)*(3*z - x) + y/4").unwrap();
    for [x, y, z] in PTS {
        assert!(close(
            q.eval(DVec3::new(x, y, z)),
            (x + 2.0 * y - 0.5) * (3.0 * z - x) + y / 4.0
        ));
    }
}

#[test]
fn expander_errors() {
    let e = parse_quadric_expr("x*y*z").unwrap_err();
    assert!(e.message.contains("`x*y*z`"), "{e}");
    let e = parse_quadric_expr("1 + x^2*y + z^3").unwrap_err();
    assert!(e.message.contains("`x^2*y`"), "{e}");
    assert_eq!(e.offset, 4);
    let t = std::time::Instant::now();
    let e = parse_quadric_expr("(x+y+z)^1000000").unwrap_err();
    assert_eq!(e.offset, 8);
    assert!(e.message.contains("at most 64"), "{e}");
    let e = parse_quadric_expr("(x+y+z)^64").unwrap_err();
    assert!(e.message.contains("degree too high"), "{e}");
    let e = parse_quadric_expr("((x+y+z)^6)^6").unwrap_err();
    assert!(e.message.contains("degree too high"), "{e}");
    assert!(t.elapsed().as_secs_f64() < 1.0);
    let cases: &[(&str, usize, &str)] = &[
        ("", 0, "empty"),
        ("x^2.5", 2, "non-negative integer"),
        ("x^-1", 2, "non-negative integer"),
        ("x^y", 2, "exponent"),
        ("x^2^2", 3, "does not chain"),
        ("1/x", 2, "only by a number"),
        ("1/(x-x+0)", 2, "division by zero"),
        ("2x", 1, "`2*x`"),
        ("xy", 0, "`x*y`"),
        ("x ** 2", 3, "`^`"),
        ("(x + 1", 6, "`)`"),
        ("x + 1)", 5, "unmatched"),
        ("x + # 1", 4, "unexpected character"),
        ("1e", 1, "exponent"),
        ("x + .", 4, "number"),
        ("1e999", 0, "out of range"),
        ("x * * y", 4, "`^`"),
        ("* x", 0, "expected a number"),
    ];
    for (src, off, what) in cases {
        let e = parse_quadric_expr(src).unwrap_err();
        assert_eq!(e.offset, *off, "{src}: {e}");
        assert!(e.message.contains(what), "{src}: {e}");
    }
}

// ---------------------------------------------------------------- combine

#[test]
fn combine_precedence() {
    let names: Vec<Option<String>> = ["a", "b", "c", "d"]
        .iter()
        .map(|s| Some(s.to_string()))
        .collect();
    let o = |i| Box::new(Csg::Object(i));
    let c = parse_combine("a | b & c - d", &names).unwrap();
    assert_eq!(
        c,
        Csg::Difference(
            Box::new(Csg::Union(o(0), Box::new(Csg::Intersection(o(1), o(2))))),
            o(3)
        )
    );
    let c = parse_combine("a - b - c", &names).unwrap();
    assert_eq!(
        c,
        Csg::Difference(Box::new(Csg::Difference(o(0), o(1))), o(2))
    );
    let c = parse_combine("a - (b | c)", &names).unwrap();
    assert_eq!(c, Csg::Difference(o(0), Box::new(Csg::Union(o(1), o(2)))));
    let c = parse_combine("a&b&c", &names).unwrap();
    assert_eq!(
        c,
        Csg::Intersection(Box::new(Csg::Intersection(o(0), o(1))), o(2))
    );
    let c = parse_combine("  ((d))  ", &names).unwrap();
    assert_eq!(c, Csg::Object(3));
    let e = parse_combine("a | e", &names).unwrap_err();
    assert_eq!(e.offset, 4);
    assert!(
        e.message.contains("unknown object `e`") && e.message.contains("a, b, c, d"),
        "{e}"
    );
    let e = parse_combine("", &names).unwrap_err();
    assert_eq!(e.offset, 0);
    let e = parse_combine("a b", &names).unwrap_err();
    assert_eq!(e.offset, 2);
}

// ---------------------------------------------------------------- load_scene, display

#[test]
fn load_scene_arguments() {
    assert_eq!(load_scene("sphere").unwrap(), fbs_core::builtin::sphere());
    assert_eq!(load_scene("paper-3").unwrap().perturbation_count(), 3);
    let e = load_scene("spere").unwrap_err();
    assert!(e.message.contains("unknown scene `spere`"), "{e}");
    assert!(
        e.hint
            .as_deref()
            .unwrap()
            .contains("sphere, paper-N, bumps-N"),
        "{e}"
    );
    let e = load_scene("paper-x").unwrap_err();
    assert!(e.hint.as_deref().unwrap().contains("0 to 100000"), "{e}");
    let e = load_scene("paper-100001").unwrap_err();
    assert!(e.hint.as_deref().unwrap().contains("0 to 100000"), "{e}");
    let e = load_scene("/nonexistent/dir/scene.toml").unwrap_err();
    assert_eq!(e.file.as_deref(), Some("/nonexistent/dir/scene.toml"));
    assert!(
        e.to_string().starts_with("/nonexistent/dir/scene.toml: "),
        "{e}"
    );
    assert!(e.message.contains("no such"), "{e}");

    // a real file: the scene is named after the stem, errors name the path
    let dir = std::env::temp_dir().join(format!("fbs-load-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let good = dir.join("my-ball.toml");
    std::fs::write(&good, OBJ).unwrap();
    let s = load_scene(good.to_str().unwrap()).unwrap();
    assert_eq!(s.name, "my-ball");
    let bad = dir.join("bad.toml");
    std::fs::write(&bad, "[[object]]\nbase = \"x^3\"\n").unwrap();
    let e = load_scene(bad.to_str().unwrap()).unwrap_err();
    assert_eq!(e.file.as_deref(), bad.to_str());
    assert_eq!((e.line, e.column), (Some(2), Some(9)));
    let binary = dir.join("binary.toml");
    std::fs::write(&binary, b"[render]\nwidth = \xff\n").unwrap();
    let e = load_scene(binary.to_str().unwrap()).unwrap_err();
    assert_eq!((e.line, e.column), (Some(2), Some(9)));
    assert!(e.message.contains("UTF-8"), "{e}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn display_format() {
    let e = err("[[object]]\nbase = \"x^3\"\n");
    assert_eq!(
        e.to_string(),
        "t.toml:2:9: at `object[0].base`: the expanded expression has degree 3: term `x^3` (coefficient 1); \
         a quadric has degree at most 2 (a polynomial of degree <= 2 in x, y, z, like \"0.64 - x^2 - y^2 - z^2\")"
    );
    assert_eq!(SceneError::new("boom").to_string(), "boom");
    assert_eq!(
        SceneError::new("boom").with_file("f").to_string(),
        "f: boom"
    );
    assert_eq!(
        SceneError::new("boom")
            .with_hint("h")
            .with_key("k")
            .to_string(),
        "at `k`: boom (h)"
    );
    assert_eq!(
        SceneError::new("boom").with_file("f").at(3, 4).to_string(),
        "f:3:4: boom"
    );
}

// ---------------------------------------------------------------- the examples

fn examples() -> Vec<std::path::PathBuf> {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples");
    let mut v: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    v.sort();
    v
}

#[test]
fn every_example_loads_and_stays_inside_its_bounds() {
    let files = examples();
    assert!(files.len() >= 4, "{files:?}");
    for f in files {
        let s = load_scene(f.to_str().unwrap()).unwrap_or_else(|e| panic!("{e}"));
        let flat = FlatScene::lower(&s).unwrap();
        // the box rays are clipped to (docs/conventions.md)
        let a = s.render.width as f64 / s.render.height as f64;
        let view = match s.camera.projection {
            Projection::Orthographic => fbs_core::Aabb {
                min: DVec3::new(-a, -1.0, -1.0),
                max: DVec3::new(a, 1.0, 1.0),
            },
            _ => fbs_core::Aabb::CUBE,
        };
        let b = s.bounds.map_or(view, |b| view.intersect(&b));
        // no solid is cut open by the bounds: the scene function is negative on every face
        let n = 40;
        for axis in 0..3 {
            for side in [b.min[axis], b.max[axis]] {
                for i in 0..=n {
                    for j in 0..=n {
                        let (u, v) = ((axis + 1) % 3, (axis + 2) % 3);
                        let mut p = [0.0; 3];
                        p[axis] = side;
                        p[u] = b.min[u] + (b.max[u] - b.min[u]) * i as f64 / n as f64;
                        p[v] = b.min[v] + (b.max[v] - b.min[v]) * j as f64 / n as f64;
                        assert!(
                            flat.eval(DVec3::from_array(p)) < 0.0,
                            "{}: solid at the bounds at {p:?}",
                            f.display()
                        );
                    }
                }
            }
        }
        // and something is there: the scene function is positive somewhere inside
        let mut inside = false;
        for i in 0..=n {
            for j in 0..=n {
                for k in 0..=n {
                    let t =
                        |c: usize, s: usize| b.min[c] + (b.max[c] - b.min[c]) * s as f64 / n as f64;
                    inside |= flat.eval(DVec3::new(t(0, i), t(1, j), t(2, k))) > 0.0;
                }
            }
        }
        assert!(inside, "{}: empty scene", f.display());
    }
}
