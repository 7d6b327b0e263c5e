//! The cells of the tiles of [`Columns::Mixed`](super::state::Columns::Mixed): a one-object
//! tile whose perturbations are ellipsoids, some sphere-shaped and some not. Each list of the
//! tile's levels holds its sphere-shaped terms first (`Scratch::split` says how many), each
//! part with its own columns, enclosed by [`crate::enclose::mixed`].

use fbs_core::bound::{quadric_slope_minus_z, Cell, QuadricBound};
use fbs_core::FlatScene;

use super::state::{Scratch, TileRender};
use crate::enclose::ellipsoids::MIN_COLUMN_TERMS;
use crate::enclose::mixed::{self, Parts, PartsOut};
use crate::enclose::width::ColWidth;

/// The tile's list (`sc.levels[0]`) in two parts, the sphere-shaped terms first, and the
/// columns of each part (the others' where `width` reads columns and they are enough).
pub(super) fn load(scene: &FlatScene, sc: &mut Scratch, width: ColWidth) {
    let split = mixed::partition(scene, &mut sc.levels[0]);
    if sc.split.is_empty() {
        sc.split.push(0);
    }
    sc.split[0] = split;
    if sc.spheres.is_empty() {
        sc.spheres.push(Default::default());
    }
    sc.spheres[0].load(scene, &sc.levels[0][..split]);
    if width.columns() && sc.levels[0].len() - split >= MIN_COLUMN_TERMS {
        if sc.ellipsoids.is_empty() {
            sc.ellipsoids.push(Default::default());
        }
        sc.ellipsoids[0].load(scene, &sc.levels[0][split..]);
    }
}

impl<B: QuadricBound> TileRender<'_, '_, B> {
    /// `enclose_columns` in a tile of two-part lists: the terms `active` of level `level`
    /// from both parts' columns ([`mixed::enclose`]), the child list's parts, split and
    /// columns into level `level + 1`'s.
    pub(super) fn enclose_mixed(
        &mut self,
        cell: &Cell,
        active: &[u32],
        child: &mut Vec<u32>,
        level: usize,
        combine: bool,
    ) {
        let scene = self.scene;
        let sc = &mut *self.scratch;
        self.counters.cells += 1;
        self.counters.terms += (scene.objects.len() + active.len()) as u64;
        let base = B::enclose(&scene.objects[0].base, cell);
        let width = self.policy.width;
        while sc.spheres.len() <= level + 1 {
            sc.spheres.push(Default::default());
        }
        while sc.ellipsoids.len() <= level + 1 {
            sc.ellipsoids.push(Default::default());
        }
        while sc.split.len() <= level + 1 {
            sc.split.push(0);
        }
        let (sp, sb) = sc.spheres.split_at_mut(level + 1);
        let (ep, eb) = sc.ellipsoids.split_at_mut(level + 1);
        let cols = Parts {
            spheres: &sp[level],
            ellipsoids: &ep[level],
        };
        let out = PartsOut {
            spheres: &mut sb[0],
            ellipsoids: &mut eb[0],
        };
        let (sum, split) = mixed::enclose(
            width,
            scene,
            cell,
            active,
            sc.split[level],
            cols,
            child,
            out,
            &mut sc.kept,
            &mut sc.rest,
        );
        sc.split[level + 1] = split;
        sc.objs.clear();
        sc.objs.push(base.add(sum));
        if combine && sc.objs[0].straddles_zero() {
            let (cols, e) = (&sc.ellipsoids[level + 1], &mut sc.objs[0]);
            mixed::combine_cell(width, scene, cell, child, split, cols, &sc.kept, e);
        }
    }

    /// `slope_columns` in a tile of two-part lists: the kept terms of level `level` from both
    /// parts' columns ([`mixed::slope_minus_z`]).
    pub(super) fn slope_mixed(&mut self, cell: &Cell, level: usize, combine: bool) {
        let scene = self.scene;
        let sc = &mut *self.scratch;
        let child = &sc.levels[level];
        self.counters.terms += (scene.objects.len() + child.len()) as u64;
        let base = quadric_slope_minus_z(&scene.objects[0].base, cell);
        let width = self.policy.width;
        let split = sc.split[level];
        let cols = Parts {
            spheres: &sc.spheres[level],
            ellipsoids: &sc.ellipsoids[level],
        };
        let sum = mixed::slope_minus_z(width, scene, cell, child, split, cols, &sc.kept);
        sc.slopes.clear();
        sc.slopes.push(base.add(sum));
        if combine && sc.slopes[0].straddles_zero() {
            let (cols, e) = (&sc.ellipsoids[level], &mut sc.slopes[0]);
            mixed::combine_slope(width, scene, cell, child, split, cols, &sc.kept, e);
        }
    }
}
