//! The suite run against the reference itself: it must pass trivially, and the macro's case list
//! must match the suite's.

use fbs_tests::Precision;

fbs_tests::backend_suite!(reference, Precision::F64, || fbs_tests::ReferenceCaster);

#[test]
fn macro_lists_every_case() {
    let suite: Vec<&str> = fbs_tests::cases().iter().map(|c| c.name).collect();
    assert_eq!(conformance::reference::CASES, suite.as_slice());
}

/// Writes every case's reference image to `target/conformance/preview/<case>.png`, to look at:
/// `cargo test -p fbs-tests --test reference_suite -- --ignored preview`.
#[test]
#[ignore]
fn preview() {
    let dir = fbs_tests::check::target_dir()
        .join("conformance")
        .join("preview");
    std::fs::create_dir_all(&dir).unwrap();
    // a contact sheet of every case, each scaled into a 160x128 cell
    let (cw, ch, cols) = (160usize, 128usize, 7usize);
    let rows = fbs_tests::cases().len().div_ceil(cols);
    let (sw, sh) = (cw * cols, ch * rows);
    let mut sheet = vec![[40u8, 40, 40, 255]; sw * sh];
    for (k, c) in fbs_tests::cases().iter().enumerate() {
        let (scene, view) = (c.build)();
        let flat = fbs_core::FlatScene::lower(&scene).unwrap();
        let t = std::time::Instant::now();
        let r = fbs_tests::Reference::render(&flat, &view).unwrap();
        let ms = t.elapsed().as_secs_f64() * 1e3;
        fbs_core::output::write_png(&dir.join(format!("{}.png", c.name)), &r.frame).unwrap();
        let (w, h) = (view.width as usize, view.height as usize);
        let scale = (cw as f64 / w as f64).min(ch as f64 / h as f64);
        let (x0, y0) = ((k % cols) * cw, (k / cols) * ch);
        for y in 0..((h as f64 * scale) as usize).min(ch) {
            for x in 0..((w as f64 * scale) as usize).min(cw) {
                let (sx, sy) = (
                    ((x as f64 / scale) as usize).min(w - 1),
                    ((y as f64 / scale) as usize).min(h - 1),
                );
                sheet[(y0 + y) * sw + x0 + x] = r.frame.rgba[sy * w + sx];
            }
        }
        println!(
            "{:2} {:28} {:4}x{:<4} hits {:6}  {:8.1} ms",
            k,
            c.name,
            view.width,
            view.height,
            r.frame.count_hits(),
            ms
        );
    }
    let png = fbs_core::output::encode_png(sw as u32, sh as u32, &sheet).unwrap();
    fbs_core::output::write_atomic(&dir.join("sheet.png"), &png).unwrap();
}
