//! Unions of objects on negative constant bases (molecules: one object per chain on the base
//! `-c`), rendered tile by tile as the one object whose terms reach the tile.
//!
//! Where none of an object's perturbations can be non-zero (the tile's active list holds none
//! of them), such an object is the constant `c_j < 0` there. If every object but `o` is so
//! in a tile, the union `max(F_o, c_j, ...)` has the sign of `F_o` everywhere in it: the same
//! solid, the same first hits, and at the surface (`F_o = 0 > c_j`) the same active operand.
//! Such a tile is rendered with the scene of object `o` alone ([`Solos::pick`]), which takes
//! the one-object paths (exact sphere enclosures, packets) instead of the set-operation
//! program's.

use fbs_core::quadric::coef;
use fbs_core::{FlatObject, FlatScene, Op};

use crate::plan::Tile;

/// Per object, the scene of that object alone; `None` where the scene is not such a union.
pub(crate) struct Solos {
    scenes: Vec<FlatScene>,
}

/// Whether a base quadric is a negative constant.
fn negative_constant(o: &FlatObject) -> bool {
    o.base
        .c
        .iter()
        .enumerate()
        .all(|(k, &v)| if k == coef::C { v < 0.0 } else { v == 0.0 })
}

impl Solos {
    /// The one-object scenes of a union (every object pushed once, only `Union` ops, at least
    /// two objects) of objects on negative constant bases; `None` for any other scene.
    pub fn new(scene: &FlatScene) -> Option<Solos> {
        let n = scene.objects.len();
        if n < 2 || !scene.objects.iter().all(negative_constant) {
            return None;
        }
        let mut pushed = vec![false; n];
        for op in &scene.program {
            match *op {
                Op::Push(o) if !std::mem::replace(&mut pushed[o as usize], true) => {}
                Op::Union => {}
                _ => return None,
            }
        }
        if !pushed.iter().all(|&p| p) {
            return None;
        }
        let scenes = (0..n as u32)
            .map(|o| {
                let obj = &scene.objects[o as usize];
                let range = obj.first as usize..(obj.first + obj.count) as usize;
                FlatScene {
                    objects: vec![FlatObject { first: 0, ..*obj }],
                    perts: scene.perts[range.clone()]
                        .iter()
                        .map(|p| fbs_core::FlatPert { object: 0, ..*p })
                        .collect(),
                    program: vec![Op::Push(0)],
                    stack_depth: 1,
                    lights: scene.lights.clone(),
                    background: scene.background,
                    bounds: scene.bounds,
                    term_colors: scene.term_colors.as_ref().map(|c| c[range].to_vec()),
                }
            })
            .collect();
        Some(Solos { scenes })
    }

    /// The scene and tile to render `tile` with: object `o`'s scene and the tile with its
    /// active perturbations renumbered, when they are all `o`'s (and there is at least one).
    pub fn pick(&self, scene: &FlatScene, tile: &Tile) -> Option<(&FlatScene, Tile)> {
        let first = *tile.active.first()?;
        let o = scene.perts[first as usize].object;
        let obj = &scene.objects[o as usize];
        let (lo, hi) = (obj.first, obj.first + obj.count);
        if !tile.active.iter().all(|&i| (lo..hi).contains(&i)) {
            return None;
        }
        Some((
            &self.scenes[o as usize],
            Tile {
                active: tile.active.iter().map(|&i| i - lo).collect(),
                ..tile.clone()
            },
        ))
    }
}
