//! The event table a body compiles: the per-trial probability of each (t-node, o-node)
//! detection and of each touch without occlusion, plus the ground truth and the cue analysis
//! that the morphological constraint of §3.2 is stated in.

use std::sync::Arc;

/// Largest node count per layer that the dense learner accepts.
pub const MAX_NODES: usize = 4096;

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
    pub(crate) fn max_abs_diff(&self, other: &EventTable) -> f64 {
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
    pub(crate) threshold: f64,
    pub t: Vec<usize>,
    pub o: Vec<usize>,
}

/// Default candidate threshold for the cue analysis: a co-occurrence below 15% of a node's
/// strongest one is not a candidate: a round end-effector with volume always leaks a few percent across node boundaries, so no node is strictly unique (see README).
pub const CUE_THRESHOLD: f64 = 0.15;

/// The true pairing, known to the experimenter only. Cheap to clone (shared), with the lookups
/// every run needs built once: the pairs in order, each node's pairs, and each line's truth as
/// bits for the learner's blocks of 8.
#[derive(Debug, Clone, PartialEq)]
pub struct Truth {
    pub nt: usize,
    pub no: usize,
    data: Arc<TruthData>,
}

/// (`Eq`, so that comparing two handles of the same data is a pointer comparison.)
#[derive(Debug, PartialEq, Eq)]
struct TruthData {
    mask: Vec<bool>,
    pairs: Vec<(usize, usize)>,
    /// `(o-node, index in pairs)` of t-node i's pairs at `by_t[t_start[i]..t_start[i + 1]]`.
    t_start: Vec<usize>,
    by_t: Vec<(usize, usize)>,
    /// `(t-node, index in pairs)` of o-node j's pairs, likewise.
    o_start: Vec<usize>,
    by_o: Vec<(usize, usize)>,
    /// Bit i % 8 of byte `j * nt.div_ceil(8) + i / 8`: whether (i, j) is true (the columns);
    /// bit j % 8 of byte `i * no.div_ceil(8) + j / 8` likewise (the rows).
    col_bits: Arc<[u8]>,
    row_bits: Arc<[u8]>,
}

/// Each node's `(other node, index in pairs)`, grouped by node (`node` maps a pair to
/// `(node, other node)`): the start of every node's group, and the groups.
fn group(
    n: usize,
    pairs: &[(usize, usize)],
    node: impl Fn(usize, usize) -> (usize, usize),
) -> (Vec<usize>, Vec<(usize, usize)>) {
    let mut start = vec![0; n + 1];
    for &(i, j) in pairs {
        start[node(i, j).0 + 1] += 1;
    }
    for k in 0..n {
        start[k + 1] += start[k];
    }
    let mut next = start.clone();
    let mut by = vec![(0, 0); pairs.len()];
    for (k, &(i, j)) in pairs.iter().enumerate() {
        let (at, other) = node(i, j);
        by[next[at]] = (other, k);
        next[at] += 1;
    }
    (start, by)
}

impl Truth {
    pub fn from_pairs(nt: usize, no: usize, pairs: impl IntoIterator<Item = (usize, usize)>) -> Self {
        let mut mask = vec![false; nt * no];
        for (i, j) in pairs {
            mask[i * no + j] = true;
        }
        let pairs: Vec<(usize, usize)> =
            (0..nt).flat_map(|i| (0..no).map(move |j| (i, j))).filter(|&(i, j)| mask[i * no + j]).collect();
        let (t_start, by_t) = group(nt, &pairs, |i, j| (i, j));
        let (o_start, by_o) = group(no, &pairs, |i, j| (j, i));
        let (ntb, nob) = (nt.div_ceil(8), no.div_ceil(8));
        let (mut col_bits, mut row_bits) = (vec![0u8; no * ntb], vec![0u8; nt * nob]);
        for &(i, j) in &pairs {
            col_bits[j * ntb + i / 8] |= 1 << (i % 8);
            row_bits[i * nob + j / 8] |= 1 << (j % 8);
        }
        let (col_bits, row_bits) = (col_bits.into(), row_bits.into());
        let data = TruthData { mask, pairs, t_start, by_t, o_start, by_o, col_bits, row_bits };
        Self { nt, no, data: Arc::new(data) }
    }

    #[inline]
    pub fn is_true(&self, i: usize, j: usize) -> bool {
        self.data.mask[i * self.no + j]
    }

    /// The true pairs in row order (i, then j).
    pub fn pairs(&self) -> &[(usize, usize)] {
        &self.data.pairs
    }

    /// `(o-node, index in pairs())` of t-node `i`'s true pairs.
    #[inline]
    pub(crate) fn pairs_of_t(&self, i: usize) -> &[(usize, usize)] {
        &self.data.by_t[self.data.t_start[i]..self.data.t_start[i + 1]]
    }

    /// `(t-node, index in pairs())` of o-node `j`'s true pairs.
    #[inline]
    pub(crate) fn pairs_of_o(&self, j: usize) -> &[(usize, usize)] {
        &self.data.by_o[self.data.o_start[j]..self.data.o_start[j + 1]]
    }

    /// Whether `other` is this truth (the same shared data, not only equal).
    pub(crate) fn is(&self, other: &Truth) -> bool {
        Arc::ptr_eq(&self.data, &other.data)
    }

    /// The columns' and the rows' truth as bits (see `TruthData`), shared.
    pub(crate) fn line_bits(&self) -> (Arc<[u8]>, Arc<[u8]>) {
        (self.data.col_bits.clone(), self.data.row_bits.clone())
    }

    /// True o-nodes of t-node `i`.
    pub fn of_t(&self, i: usize) -> impl Iterator<Item = usize> + '_ {
        self.pairs_of_t(i).iter().map(|&(j, _)| j)
    }

    /// True t-nodes of o-node `j`.
    pub fn of_o(&self, j: usize) -> impl Iterator<Item = usize> + '_ {
        self.pairs_of_o(j).iter().map(|&(i, _)| i)
    }
}

/// Index of the bin of `x` among `n` equal bins of `[lo, hi]` (the upper edge belongs to the
/// last bin).
#[inline]
pub(crate) fn bin(x: f64, lo: f64, hi: f64, n: usize) -> usize {
    let k = ((x - lo) / (hi - lo) * n as f64).floor();
    (k.max(0.0) as usize).min(n - 1)
}

/// Splits `n` nodes into a `cols x rows` grid, as square as `n` allows (`rows <= cols`).
pub(crate) fn grid_dims(n: usize) -> (usize, usize) {
    let mut rows = (n as f64).sqrt().floor() as usize;
    while rows > 1 && !n.is_multiple_of(rows) {
        rows -= 1;
    }
    let rows = rows.max(1);
    (n / rows, rows)
}

/// Whether a table row's non-zero entries span more than `lanes` nodes, first to last.
pub(crate) fn spans_beyond(row: &[f64], lanes: usize) -> bool {
    let first = row.iter().position(|&v| v > 0.0);
    let last = row.iter().rposition(|&v| v > 0.0);
    first.zip(last).is_some_and(|(f, l)| l - f + 1 > lanes)
}
