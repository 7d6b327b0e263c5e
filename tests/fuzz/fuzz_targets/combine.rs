//! The combine parser on arbitrary text: never a panic or a hang; an accepted expression
//! names only existing, named objects and stays within the depth limit. The first byte picks
//! how many of a fixed set of object names exist (some objects unnamed).
#![no_main]

use fbs_core::load::{parse_combine, MAX_CSG_DEPTH};
use fbs_core::Csg;
use libfuzzer_sys::fuzz_target;

const NAMES: [Option<&str>; 8] = [
    Some("a"),
    Some("b"),
    None,
    Some("body"),
    Some("hole"),
    Some("x_1"),
    None,
    Some("é"),
];

fn objects_ok(c: &Csg, names: &[Option<String>]) -> bool {
    match c {
        Csg::Object(i) => names.get(*i).is_some_and(|n| n.is_some()),
        Csg::Union(a, b) | Csg::Intersection(a, b) | Csg::Difference(a, b) => {
            objects_ok(a, names) && objects_ok(b, names)
        }
    }
}

fuzz_target!(|data: &[u8]| {
    let Some((&n, rest)) = data.split_first() else {
        return;
    };
    let Ok(text) = std::str::from_utf8(rest) else {
        return;
    };
    let names: Vec<Option<String>> = NAMES[..(n as usize % (NAMES.len() + 1))]
        .iter()
        .map(|n| n.map(String::from))
        .collect();
    match parse_combine(text, &names) {
        Ok(c) => {
            assert!(c.depth() <= MAX_CSG_DEPTH);
            assert!(objects_ok(&c, &names), "{text:?} -> {c:?}");
        }
        Err(e) => {
            assert!(
                e.offset <= text.len(),
                "offset {} of {}: {e}",
                e.offset,
                text.len()
            );
            assert!(!e.message.is_empty());
        }
    }
});
