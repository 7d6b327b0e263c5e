//! A cell list's perturbations as columns, one per quantity, in the list's order: what the
//! enclosures that take eight terms at a time read ([`super::spheres`], [`super::ellipsoids`]).

/// `C` quantities per term, each a column of `stride` entries.
#[derive(Default)]
pub(crate) struct Cols<const C: usize> {
    pub(super) n: usize,
    /// Entries per column (a multiple of 8, at least `n`).
    pub(super) stride: usize,
    pub(super) data: Vec<f64>,
}

impl<const C: usize> Cols<C> {
    /// Empty, with room for `n` entries.
    pub(super) fn reset(&mut self, n: usize) {
        self.n = 0;
        self.stride = n.div_ceil(8) * 8;
        let need = C * self.stride;
        if self.data.len() < need {
            self.data.resize(need, 0.0);
        }
    }

    /// The `n` entries `vals(0)`, …, `vals(n - 1)`.
    pub(super) fn fill(&mut self, n: usize, mut vals: impl FnMut(usize) -> [f64; C]) {
        self.reset(n);
        let s = self.stride;
        for j in 0..n {
            for (k, v) in vals(j).into_iter().enumerate() {
                self.data[k * s + j] = v;
            }
        }
        self.n = n;
    }
}
