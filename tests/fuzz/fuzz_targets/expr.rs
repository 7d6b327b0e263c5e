//! The quadric expression parser on arbitrary text: never a panic or a hang; an accepted
//! expression expands to finite coefficients; an error's offset lies inside the text.
#![no_main]

use fbs_core::load::parse_quadric_expr;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    match parse_quadric_expr(text) {
        Ok(q) => assert!(q.is_finite(), "{text:?} -> {q:?}"),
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
