//! The event table a body compiles: the per-trial probability of each (t-node, o-node)
//! detection and of each touch without occlusion, plus the ground truth and the cue analysis
//! that the morphological constraint of §3.2 is stated in.

/// Per-trial event probabilities. `p[i * no + j]` is the probability that a trial touches
/// t-node `i` and detects an occlusion at o-node `j`; `p_none[i]` that it touches `i` and
/// detects no occlusion. All entries sum to 1.
#[derive(Debug, Clone, PartialEq)]
pub struct EventTable {
    pub nt: usize,
    pub no: usize,
    pub p: Vec<f64>,
    pub p_none: Vec<f64>,
}

impl EventTable {
    pub fn get(&self, i: usize, j: usize) -> f64 {
        self.p[i * self.no + j]
    }

    /// Probability that a trial produces an event (a touch with a detected occlusion).
    pub fn event_probability(&self) -> f64 {
        self.p.iter().sum()
    }

    /// Largest absolute difference between two tables of the same shape.
    pub fn max_abs_diff(&self, other: &EventTable) -> f64 {
        assert_eq!((self.nt, self.no), (other.nt, other.no));
        self.p
            .iter()
            .zip(&other.p)
            .chain(self.p_none.iter().zip(&other.p_none))
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max)
    }

    /// Candidate partners of t-node `i`: the o-nodes it co-occurs with at a probability of at
    /// least `threshold` times its strongest co-occurrence (`threshold = 0` counts every
    /// non-zero entry).
    pub fn t_candidates(&self, i: usize, threshold: f64) -> Vec<usize> {
        let row: Vec<f64> = (0..self.no).map(|j| self.get(i, j)).collect();
        candidates(&row, threshold)
    }

    /// Candidate partners of o-node `j`, as [`EventTable::t_candidates`] for a column.
    pub fn o_candidates(&self, j: usize, threshold: f64) -> Vec<usize> {
        let col: Vec<f64> = (0..self.nt).map(|i| self.get(i, j)).collect();
        candidates(&col, threshold)
    }

    /// Cue nodes of both layers: nodes with exactly one candidate partner.
    pub fn cues(&self, threshold: f64) -> Cues {
        Cues {
            threshold,
            t: (0..self.nt).filter(|&i| self.t_candidates(i, threshold).len() == 1).collect(),
            o: (0..self.no).filter(|&j| self.o_candidates(j, threshold).len() == 1).collect(),
        }
    }
}

fn candidates(values: &[f64], threshold: f64) -> Vec<usize> {
    let max = values.iter().copied().fold(0.0, f64::max);
    if max <= 0.0 {
        return Vec::new();
    }
    let cut = (threshold * max).max(f64::MIN_POSITIVE);
    (0..values.len()).filter(|&k| values[k] >= cut).collect()
}

/// The cue nodes of a table at a given candidate threshold.
#[derive(Debug, Clone, PartialEq)]
pub struct Cues {
    pub threshold: f64,
    pub t: Vec<usize>,
    pub o: Vec<usize>,
}

/// Default candidate threshold for the cue analysis: a co-occurrence below 15% of a node's
/// strongest one is not a candidate: a round end-effector with volume always leaks a few percent across node boundaries, so no node is strictly unique (see README).
pub const CUE_THRESHOLD: f64 = 0.15;

/// The true pairing, known to the experimenter only.
#[derive(Debug, Clone, PartialEq)]
pub struct Truth {
    pub nt: usize,
    pub no: usize,
    mask: Vec<bool>,
}

impl Truth {
    pub fn from_pairs(nt: usize, no: usize, pairs: impl IntoIterator<Item = (usize, usize)>) -> Self {
        let mut mask = vec![false; nt * no];
        for (i, j) in pairs {
            mask[i * no + j] = true;
        }
        Self { nt, no, mask }
    }

    #[inline]
    pub fn is_true(&self, i: usize, j: usize) -> bool {
        self.mask[i * self.no + j]
    }

    pub fn pairs(&self) -> Vec<(usize, usize)> {
        (0..self.nt).flat_map(|i| (0..self.no).map(move |j| (i, j))).filter(|&(i, j)| self.is_true(i, j)).collect()
    }

    /// True o-nodes of t-node `i`.
    pub fn of_t(&self, i: usize) -> impl Iterator<Item = usize> + '_ {
        (0..self.no).filter(move |&j| self.is_true(i, j))
    }

    /// True t-nodes of o-node `j`.
    pub fn of_o(&self, j: usize) -> impl Iterator<Item = usize> + '_ {
        (0..self.nt).filter(move |&i| self.is_true(i, j))
    }
}

/// Index of the bin of `x` among `n` equal bins of `[lo, hi]` (the upper edge belongs to the
/// last bin).
#[inline]
pub fn bin(x: f64, lo: f64, hi: f64, n: usize) -> usize {
    let k = ((x - lo) / (hi - lo) * n as f64).floor();
    (k.max(0.0) as usize).min(n - 1)
}

/// Splits `n` nodes into a `cols x rows` grid, as square as `n` allows (`rows <= cols`).
pub fn grid_dims(n: usize) -> (usize, usize) {
    let mut rows = (n as f64).sqrt().floor() as usize;
    while rows > 1 && !n.is_multiple_of(rows) {
        rows -= 1;
    }
    let rows = rows.max(1);
    (n / rows, rows)
}
