//! The support of a body's event table: the pairs (i, j) that can ever be an event. Under
//! self-decay from zero weights only a step's winner can leave 0, so every non-zero weight lies
//! in the support, and a step at (i, j) need only visit the support's entries of column j and
//! row i (about 3 of 10 at slide1d 10x10, 6 of 25 at arm2d 25x25). For each pair with few
//! enough, this lays those entries out once, column then row, as the 8-lane block the learner's
//! step gathers, or builds from two loads and a permute where each line's entries are close.

use crate::body::{EventTable, Truth};

/// One pair's lanes, one block of 8: `lanes[start..start + nc]` are the rows k of column j in
/// the support (ascending, the winner i among them at `start + wc`), then `nr` columns l of row
/// i (ascending, the winner j at `start + nc + wr`), padded to 8.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct PairPlan {
    pub start: u32,
    pub nc: u32,
    pub nr: u32,
    pub wc: u32,
    pub wr: u32,
    /// When the column's entries lie within the 8 indices from `c0` and the row's within the 8
    /// from `r0` (both windows inside the padded lines): lane k is lane `perm[k]` of the column's
    /// window (< 8) or `perm[k] - 8` of the row's, so two loads and a permute replace a gather.
    pub windows: Option<Windows>,
}

/// See [`PairPlan::windows`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct Windows {
    pub c0: u32,
    pub r0: u32,
    pub perm: [u8; 8],
}

/// The windows of a pair whose column entries are `c` (of a column of `nt`) and row entries `r`
/// (of a row of `no`), if each fits in 8 consecutive indices.
fn windows(c: &[usize], r: &[usize], nt: usize, no: usize) -> Option<Windows> {
    let start = |v: &[usize], n: usize| {
        let (lo, hi) = (*v.first()?, *v.last()?);
        (hi - lo < 8).then(|| lo.min(n.next_multiple_of(8) - 8))
    };
    let (c0, r0) = (start(c, nt)?, start(r, no)?);
    let mut perm = [0u8; 8];
    for (p, &k) in perm.iter_mut().zip(c) {
        *p = (k - c0) as u8;
    }
    for (p, &l) in perm[c.len()..].iter_mut().zip(r) {
        *p = 8 + (l - r0) as u8;
    }
    Some(Windows { c0: c0 as u32, r0: r0 as u32, perm })
}

/// A pair's entry in [`Support::pair`]: [`Lookup`] with indices into the plan tables.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Entry {
    Outside,
    Whole,
    Plan(u32),
}

/// Where a step at a pair may go.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Lookup {
    /// Not an event of this table: a step there makes a weight outside the support non-zero.
    Outside,
    /// In the support, with more entries than pay to gather: the step visits the whole lines'
    /// blocks (those that may hold a non-zero weight).
    Whole,
    /// In the support: gather these lanes.
    Plan(PairPlan),
}

/// Pairs with at most this many support entries in their two lines gather them (one block);
/// larger ones visit whole blocks: each gathered lane costs its own scalar writes, which
/// outweigh the blocks they save beyond one block (measured in instructions per event).
const GATHER_LANES: usize = 8;
// The learner's gathered kernel and the windows' permutation hold one block.
const _: () = assert!(GATHER_LANES <= 8);

/// The support's per-pair lane plans, with the truth of every lane (for the matching error the
/// step counts as it goes).
#[derive(Debug, Clone)]
pub struct Support {
    nt: usize,
    no: usize,
    /// Per (i, j), row-major.
    pair: Vec<Entry>,
    plans: Vec<PairPlan>,
    /// Per lane: the entry's index in its line; 0 in padding lanes.
    lanes: Vec<i32>,
    /// Per block of 8 lanes: bit k set when lane k is a true pair.
    truth_bits: Vec<u8>,
    truth: Truth,
}

impl Support {
    /// The support of `table`, its lanes' truth taken from `truth`.
    pub fn new(table: &EventTable, truth: &Truth) -> Self {
        let (nt, no) = (table.nt, table.no);
        assert!((truth.nt, truth.no) == (nt, no), "truth and table of different sizes");
        let inside = |i: usize, j: usize| table.get(i, j) > 0.0;
        let col: Vec<Vec<usize>> = (0..no).map(|j| (0..nt).filter(|&k| inside(k, j)).collect()).collect();
        let row: Vec<Vec<usize>> = (0..nt).map(|i| (0..no).filter(|&l| inside(i, l)).collect()).collect();
        let mut s = Support {
            nt,
            no,
            pair: vec![Entry::Outside; nt * no],
            plans: Vec::new(),
            lanes: Vec::new(),
            truth_bits: Vec::new(),
            truth: truth.clone(),
        };
        for (i, r) in row.iter().enumerate() {
            for (j, c) in col.iter().enumerate() {
                if !inside(i, j) {
                    continue;
                }
                if c.len() + r.len() > GATHER_LANES {
                    s.pair[i * no + j] = Entry::Whole;
                    continue;
                }
                let at = |v: &[usize], x| v.iter().position(|&y| y == x).expect("the winner is in its lines") as u32;
                let plan = PairPlan {
                    start: s.lanes.len() as u32,
                    nc: c.len() as u32,
                    nr: r.len() as u32,
                    wc: at(c, i),
                    wr: at(r, j),
                    windows: windows(c, r, nt, no),
                };
                s.pair[i * no + j] = Entry::Plan(s.plans.len() as u32);
                s.plans.push(plan);
                let lane_truth = c.iter().map(|&k| truth.is_true(k, j)).chain(r.iter().map(|&l| truth.is_true(i, l)));
                let mut truths: Vec<bool> = lane_truth.collect();
                s.lanes.extend(c.iter().chain(r).map(|&x| x as i32));
                s.lanes.resize(s.lanes.len().next_multiple_of(8), 0);
                truths.resize(truths.len().next_multiple_of(8), false);
                s.truth_bits
                    .extend(truths.chunks(8).map(|b| b.iter().enumerate().fold(0u8, |m, (k, &t)| m | (t as u8) << k)));
            }
        }
        s
    }

    pub fn nodes(&self) -> (usize, usize) {
        (self.nt, self.no)
    }

    /// The truth the lanes' truth bits were taken from.
    pub fn truth(&self) -> &Truth {
        &self.truth
    }

    #[inline]
    pub(crate) fn lookup(&self, i: usize, j: usize) -> Lookup {
        match self.pair[i * self.no + j] {
            Entry::Outside => Lookup::Outside,
            Entry::Whole => Lookup::Whole,
            Entry::Plan(p) => Lookup::Plan(self.plans[p as usize]),
        }
    }

    /// The 8 lanes of block `b` (counted from lane 0 of the support).
    #[inline(always)]
    pub(crate) fn block(&self, b: usize) -> (&[i32; 8], u8) {
        (self.lanes[8 * b..8 * b + 8].try_into().expect("8 lanes"), self.truth_bits[b])
    }
}
