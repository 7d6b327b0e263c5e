//! Test support shared by the tile tests: one scene rendered at every packet width this CPU
//! runs, each frame against the exact reference and all of them the same bits.

use crate::{CpuCaster, Packets};
use fbs_core::{FlatScene, Frame, RayCaster, View};
use fbs_tests::{compare, Precision, Reference, Tolerances};

/// Renders `flat` under `view` at every packet width this CPU runs (two threads): each frame
/// within the conformance suite's tolerances of the exact reference, with more than
/// `min_hits` hit pixels, and every width's depth, colours, cell and term counters the same
/// bits as the first's. `count` is read around each render and must grow by at least
/// `min_count` (the path under test was taken); `what` names it in messages, `label` the case.
pub(super) fn same_at_every_width(
    flat: &FlatScene,
    view: &View,
    min_hits: u64,
    count: impl Fn() -> u64,
    min_count: u64,
    what: &str,
    label: &str,
) {
    let reference = Reference::render(flat, view).unwrap();
    let tol = Tolerances::new(Precision::F64, view.epsilon);
    let mut first: Option<Frame> = None;
    for w in [Packets::Off, Packets::Avx2, Packets::Avx512] {
        if w > Packets::best() {
            continue;
        }
        let before = count();
        let mut c = CpuCaster::new(Some(2)).unwrap();
        c.set_packets(w);
        let f = c.render(flat, view).unwrap();
        let counted = count() - before;
        let name = format!("{label} {w:?}");
        assert!(counted >= min_count, "{name}: {counted} {what}");
        let cmp = compare(&reference, &f, &tol);
        assert!(!cmp.failed(), "{name}: {}", cmp.summary());
        assert!(
            f.stats.hit_pixels > min_hits,
            "{name}: {} hits",
            f.stats.hit_pixels
        );
        if let Some(b) = &first {
            let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&f.depth), bits(&b.depth), "{name}: depth");
            assert_eq!(f.rgba, b.rgba, "{name}: colours");
            assert_eq!(f.stats.cell_tests, b.stats.cell_tests, "{name}: cells");
            assert_eq!(
                f.stats.terms_evaluated, b.stats.terms_evaluated,
                "{name}: terms"
            );
        }
        first = Some(f);
    }
}
