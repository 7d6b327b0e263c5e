//! Sharing the CPU backend between threads (docs/RELIABILITY.md, "Send and Sync").
//!
//! `CpuCaster` owns a rayon pool and plain settings, so it is `Send` (move it to another
//! thread) and `Sync` (`&CpuCaster` from many threads: `threads()`, `device()`, `method()`).
//! `RayCaster::render` takes `&mut self`, so two threads render with one caster through a
//! `Mutex` (frames in turn, each using the whole pool) or with one caster each.

use std::sync::{Arc, Mutex};

use fbs_core::{builtin, FlatScene, Frame, RayCaster, View};
use fbs_cpu::CpuCaster;

fn assert_send<T: Send>() {}
fn assert_sync<T: Sync>() {}

#[test]
fn the_cpu_backend_and_what_it_works_on_are_send_and_sync() {
    assert_send::<CpuCaster>();
    assert_sync::<CpuCaster>();
    assert_send::<Box<dyn RayCaster + Send>>();
    assert_send::<FlatScene>();
    assert_sync::<FlatScene>();
    assert_send::<View>();
    assert_sync::<View>();
    assert_send::<Frame>();
    assert_sync::<Frame>();
    assert_send::<fbs_core::RenderError>();
    assert_sync::<fbs_core::RenderError>();
    assert_send::<fbs_core::limits::LimitError>();
    assert_sync::<fbs_core::limits::LimitError>();
}

#[test]
fn one_caster_behind_a_mutex_renders_the_same_bits_from_many_threads() {
    let scene = Arc::new(FlatScene::lower(&builtin::bumps(32)).unwrap());
    let view = View::new(48, 40);
    let alone = CpuCaster::new(Some(1))
        .unwrap()
        .render(&scene, &view)
        .unwrap();
    let shared = Arc::new(Mutex::new(CpuCaster::new(Some(2)).unwrap()));
    let handles: Vec<_> = (0..4)
        .map(|_| {
            let (shared, scene) = (Arc::clone(&shared), Arc::clone(&scene));
            std::thread::spawn(move || shared.lock().unwrap().render(&scene, &view).unwrap())
        })
        .collect();
    for h in handles {
        let f = h.join().unwrap();
        assert_eq!(f.rgba, alone.rgba);
        assert_eq!(
            f.depth.iter().map(|d| d.to_bits()).collect::<Vec<_>>(),
            alone.depth.iter().map(|d| d.to_bits()).collect::<Vec<_>>()
        );
    }
    // A caster moved into another thread and used there.
    let mut moved = CpuCaster::new(Some(2)).unwrap();
    let s = Arc::clone(&scene);
    let f = std::thread::spawn(move || moved.render(&s, &view).unwrap())
        .join()
        .unwrap();
    assert_eq!(f.image_hash(), alone.image_hash());
}
