//! The paper's metrics (Fig. 10): the matching error kept incrementally after every step, the
//! per-pair binding trials, and the mapping accuracy.

use crate::body::Truth;
use crate::error::{Error, Result};
use crate::learner::Learner;

/// Thresholds of a mismatched connection: a wrong pair above `wrong`, or a true pair below
/// `matched`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Thresholds {
    pub wrong: f64,
    pub matched: f64,
}

impl Default for Thresholds {
    /// The paper's Fig. 10 values: 0.1 and 0.8.
    fn default() -> Self {
        Self { wrong: 0.1, matched: 0.8 }
    }
}

impl Thresholds {
    pub(crate) fn validate(self) -> Result<Self> {
        if !(self.wrong.is_finite() && self.matched.is_finite() && self.wrong >= 0.0 && self.wrong < self.matched) {
            return Err(Error::config(
                "metrics.wrong_threshold",
                format!("need 0 <= wrong < matched (got wrong = {}, matched = {})", self.wrong, self.matched),
            ));
        }
        Ok(self)
    }

    #[inline]
    pub(crate) fn mismatched(&self, is_true: bool, w: f64) -> bool {
        if is_true { !(w >= self.matched) } else { !(w <= self.wrong) }
    }
}

/// The matching error and binding trials, updated from the row and column a step changes.
#[derive(Debug, Clone)]
pub struct Matching {
    th: Thresholds,
    truth: Truth,
    errors: u64,
    /// Trial at which each true pair first passed `matched`, indexed as `truth.pairs()`.
    binding: Vec<Option<u64>>,
    /// Whether the learner counts for this metric (see [`Matching::attach`]).
    attached: bool,
}

impl Matching {
    pub fn new(truth: Truth, th: Thresholds, learner: &Learner) -> Self {
        let mut m = Self { th, binding: vec![None; truth.pairs().len()], truth, errors: 0, attached: false };
        m.restart(learner);
        m
    }

    /// Starts over on `learner` (as [`Matching::new`] with this truth and these thresholds, and
    /// still attached if it was).
    pub(crate) fn restart(&mut self, learner: &Learner) {
        self.errors = self.count_all(learner);
        let Self { truth, binding, th, .. } = self;
        for (b, &(i, j)) in binding.iter_mut().zip(truth.pairs()) {
            *b = (learner.weight(i, j) >= th.matched).then_some(0);
        }
    }

    pub(crate) fn truth(&self) -> &Truth {
        &self.truth
    }

    pub(crate) fn thresholds(&self) -> Thresholds {
        self.th
    }

    /// The current number of mismatched connections.
    #[inline]
    pub fn errors(&self) -> u64 {
        self.errors
    }

    /// Binding trial of each true pair, in the order of `truth().pairs()`.
    pub fn binding_trials(&self) -> &[Option<u64>] {
        &self.binding
    }

    /// The error recomputed from scratch (O(N_t N_o)).
    pub fn count_all(&self, l: &Learner) -> u64 {
        (0..l.no()).map(|j| self.count_line(l.col(j), self.truth.pairs_of_o(j))).sum()
    }

    /// Mismatched connections among `values` (a row or column) whose true entries are `trues`.
    #[inline]
    fn count_line(&self, values: &[f64], trues: &[(usize, usize)]) -> u64 {
        let wrong = self.th.wrong;
        let mut e = values.iter().filter(|&&w| !(w <= wrong)).count() as u64;
        for &(k, _) in trues {
            e -= !(values[k] <= wrong) as u64;
            e += self.th.mismatched(true, values[k]) as u64;
        }
        e
    }

    fn count_cross(&self, l: &Learner, i: usize, j: Option<usize>) -> u64 {
        let mut e = self.count_line(&l.row(i), self.truth.pairs_of_t(i));
        if let Some(j) = j {
            // Column j without its entry in row i, which the row already counted.
            e += self.count_line(l.col(j), self.truth.pairs_of_o(j));
            e -= self.th.mismatched(self.truth.is_true(i, j), l.weight(i, j)) as u64;
        }
        e
    }

    /// Makes `l` count this metric's mismatched connections as it steps (see
    /// [`Learner::set_watch`]): then [`Matching::before`] and [`Matching::after`] of a step read
    /// no weights, except, when a true pair reached `matched`, the true pairs of its row and
    /// column. Only for the learner this metric follows.
    pub fn attach(&mut self, l: &mut Learner) {
        l.set_watch(self.th.wrong, self.th.matched, &self.truth);
        self.attached = true;
    }

    /// Whether `l` counts this metric's mismatched connections as it steps (see
    /// [`Matching::attach`]), so that [`Matching::after_step`] may follow its steps.
    #[inline]
    pub(crate) fn fused(&self, l: &Learner) -> bool {
        self.attached && l.watch() == Some((self.th.wrong, self.th.matched))
    }

    /// [`Matching::after`] of a step of a [`Matching::fused`] learner, from the counts it kept
    /// (`s`, its [`Learner::last_step`]), at trial `trial`.
    #[inline]
    pub(crate) fn after_step(&mut self, l: &Learner, s: crate::learner::StepCounts, trial: u64) {
        self.errors = (self.errors as i64 + s.change()) as u64;
        if s.crossed {
            self.mark_lines(l, s.i, Some(s.j), trial);
        }
    }

    /// Call before a step that changes row `i` and (when given) column `j`.
    #[inline]
    pub fn before(&mut self, l: &Learner, i: usize, j: Option<usize>) {
        if !(j.is_some() && self.fused(l)) {
            self.errors -= self.count_cross(l, i, j);
        }
    }

    /// Records the true pairs of row `i` and column `j` that reach `matched` at `trial`.
    fn mark_lines(&mut self, l: &Learner, i: usize, j: Option<usize>, trial: u64) {
        let Self { truth, binding, th, .. } = self;
        let mut mark = |pair: usize, w: f64| {
            if binding[pair].is_none() && w >= th.matched {
                binding[pair] = Some(trial);
            }
        };
        for &(c, pair) in truth.pairs_of_t(i) {
            mark(pair, l.weight(i, c));
        }
        if let Some(j) = j {
            for &(r, pair) in truth.pairs_of_o(j) {
                mark(pair, l.weight(r, j));
            }
        }
    }

    /// Call after that step, at trial `trial`.
    #[inline]
    pub fn after(&mut self, l: &Learner, i: usize, j: Option<usize>, trial: u64) {
        match j {
            Some(j) if self.fused(l) => {
                let s = l
                    .last_step()
                    .filter(|s| (s.i, s.j) == (i, j))
                    .expect("Matching::after follows Learner::step(i, j)");
                self.after_step(l, s, trial);
            }
            _ => {
                self.errors += self.count_cross(l, i, j);
                self.mark_lines(l, i, j, trial);
            }
        }
    }
}

/// Share of t-nodes (with a true partner) whose strongest connection goes to a true o-node: can
/// the robot look at the part it touches?
pub(crate) fn mapping_accuracy(l: &Learner, truth: &Truth) -> f64 {
    let mut hits = 0usize;
    let mut nodes = 0usize;
    for i in 0..l.nt() {
        if truth.pairs_of_t(i).is_empty() {
            continue;
        }
        nodes += 1;
        let row = l.row(i);
        // The first strongest connection (as a fold over indices, with no bounds checks).
        let (best, w) =
            row.iter().enumerate().fold((0, row[0]), |(b, wb), (c, &w)| if w > wb { (c, w) } else { (b, wb) });
        if w > 0.0 && truth.is_true(i, best) {
            hits += 1;
        }
    }
    if nodes == 0 { 0.0 } else { hits as f64 / nodes as f64 }
}
