//! The cross-anchoring Hebbian learner (§4, eq. 1-5): dense weights on faer matrices and one
//! learning step per event. The step only touches row `i` and column `j`, so it costs
//! O(N_t + N_o); row and column sums are kept incrementally and re-summed exactly at a fixed
//! interval. The step runs 8 lanes at a time on [`crate::simd`], the same bits on every
//! instruction set, skips zero losers where that is exact (marked blocks, or each line's window
//! of a [`Support`]), and counts the matching error's mismatched weights as it updates them.
//! [`Learner::step_pair`] steps two learners at once, so that their independent steps overlap.
//! W and its transpose are both kept, so that row and column are each contiguous, except on
//! skin-scale bodies, where W is the only copy ([`Learner::set_one_copy`]).
//! This file holds the rule and the learner's state; the step's kernels are in `kernel.rs`.

#![warn(clippy::undocumented_unsafe_blocks, clippy::missing_safety_doc)]

mod kernel;
pub(crate) mod params;

pub use params::{Adapt, Init, LearnerParams, NoOcclusion, Rule};

use crate::body::Truth;
use crate::error::{Error, Result};
use crate::simd::{Arch, Isa};
use crate::support::Support;
use faer::Mat;
use rand::{Rng, RngExt};
use std::borrow::Cow;
use std::sync::Arc;

/// Weights outside [-BOUND, BOUND] (or non-finite) mean the run diverged.
pub const DIVERGENCE_BOUND: f64 = 1e6;

/// Steps between exact re-summations of the row and column sums, for networks of up to 1,024
/// nodes a side (see [`resum_interval`]).
pub const RESUM_INTERVAL: u32 = 1024;

/// Steps between exact re-summations of a network's row and column sums: [`RESUM_INTERVAL`] up
/// to 1,024 nodes a side, and in proportion to the larger side beyond, so that a re-summation's
/// share of the steps' time stays what it is at 1,024 (a re-summation reads every support entry,
/// about N x the support of a line, and a step about two lines: at 4,096 nodes, every 1,024 steps,
/// it took 27% of a run's time).
pub fn resum_interval(nt: usize, no: usize) -> u32 {
    let n = nt.max(no).div_ceil(1024).max(1) as u32;
    RESUM_INTERVAL.saturating_mul(n)
}

/// How many weights of the last step's row and column (each weight once) were mismatched in
/// the sense of [`Learner::set_watch`] before and after the step, among those it visited (the
/// others did not change), and whether a true pair reached `matched`: a metric such as the
/// matching error is kept from these without reading the weights again.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StepCounts {
    pub i: usize,
    pub j: usize,
    pub(crate) before: u32,
    pub(crate) after: u32,
    pub crossed: bool,
}

impl StepCounts {
    /// The change of the mismatched count.
    pub fn change(&self) -> i64 {
        self.after as i64 - self.before as i64
    }
}

impl Clone for Learner {
    fn clone(&self) -> Self {
        let copy = |m: &Mat<f64>| {
            let mut c = padded_zeros(m.nrows(), m.ncols());
            c.copy_from(m);
            c
        };
        Self {
            w: copy(&self.w),
            wt: copy(&self.wt),
            scratch: self.scratch.clone(),
            rows: self.rows.clone(),
            cols: self.cols.clone(),
            watch: self.watch.clone(),
            support: self.support.clone(),
            col_blocks: self.col_blocks.clone(),
            row_blocks: self.row_blocks.clone(),
            ..*self
        }
    }
}

/// A zero matrix whose column padding (faer pads columns to whole 64-byte lines) is zero too:
/// the step reads whole 8-lane blocks, and zeros keep the padding lanes' exp arguments at 0.
/// Where whole blocks would make the column stride a multiple of 1 KB, each column gets one
/// more (never read): a step's strided accesses (one a column: the mirrors, or the gathered row)
/// would otherwise fall into few cache sets, and at 1,024 nodes a side (8 KB) into one L1 set.
fn padded_zeros(nrows: usize, ncols: usize) -> Mat<f64> {
    let mut m = Mat::<f64>::with_capacity(padded_rows(nrows), ncols);
    m.resize_with(nrows, ncols, |_, _| 0.0);
    let stride = m.col_stride() as usize;
    assert!(stride >= nrows.next_multiple_of(8), "faer pads columns to whole 8-lane blocks");
    let p = m.as_ptr_mut();
    for c in 0..ncols {
        for k in nrows..nrows.next_multiple_of(8) {
            // SAFETY: within column c's padded storage (stride >= the padded length).
            unsafe { *p.add(c * stride + k) = 0.0 };
        }
    }
    m
}

/// The levels of [`Learner::set_watch`] and the truth bits of every line, one byte per block of
/// 8: column j's at `col[j * nt.div_ceil(8)..]`, row i's at `row[i * no.div_ceil(8)..]`.
#[derive(Debug, Clone)]
struct Watch {
    wrong: f64,
    matched: f64,
    /// Whether levels were set (else only non-finite weights count).
    set: bool,
    /// Blocks of a column.
    ntb: usize,
    /// The truth's bits (see [`Truth`]): shared, so a run's watch costs no copy.
    col: Arc<[u8]>,
    row: Arc<[u8]>,
}

impl Watch {
    /// No levels: only non-finite weights count.
    fn none(nt: usize, no: usize) -> Self {
        let (ntb, nob) = (nt.div_ceil(8), no.div_ceil(8));
        Watch {
            wrong: f64::INFINITY,
            matched: f64::INFINITY,
            set: false,
            ntb,
            col: vec![0; no * ntb].into(),
            row: vec![0; nt * nob].into(),
        }
    }

    fn new(wrong: f64, matched: f64, truth: &Truth) -> Self {
        let (col, row) = truth.line_bits();
        Watch { wrong, matched, set: true, ntb: truth.nt.div_ceil(8), col, row }
    }

    fn is_true(&self, i: usize, j: usize) -> bool {
        self.col[j * self.ntb + i / 8] >> (i % 8) & 1 == 1
    }

    /// Whether `w` is mismatched at a pair of this truth.
    fn mismatched(&self, is_true: bool, w: f64) -> bool {
        if is_true { !(w >= self.matched) } else { !(w <= self.wrong) }
    }
}

/// [`Learner::windowed`](Learner) while the steps take the support's block lists.
const LISTED: u8 = u8::MAX;

/// Whether a network has per-line block masks: at most 64 blocks of 8 a line.
fn masks_fit(nt: usize, no: usize) -> bool {
    nt <= 512 && no <= 512
}

/// Whether the steps of a learner of `nt` x `no` take the support's block lists by default where
/// its support has no windows (see [`Learner::set_block_lists`]): where the networks have no
/// block masks. W is then its only copy unless told otherwise ([`Learner::set_one_copy`]).
pub(crate) fn lists_by_default(nt: usize, no: usize) -> bool {
    !masks_fit(nt, no)
}

/// The rows a column of `nrows` weights takes in [`padded_zeros`]: whole 8-lane blocks, and one
/// block more where that would make the stride a multiple of 1 KB.
fn padded_rows(nrows: usize) -> usize {
    let blocks = nrows.next_multiple_of(8);
    if blocks.is_multiple_of(128) { blocks + 8 } else { blocks }
}

/// The bytes of the weights a learner of `nt` x `no` with `p` holds at its peak: W, padded as
/// [`padded_zeros`] pads it, and its transpose, or, where its steps take the block lists by
/// default and never leave the support (a support known to have no windows, `windowless`, zero
/// initial weights and zero losers that stay zero), W alone and the row it gathers. A learner
/// that steps outside its support (or has none) rebuilds Wt, so that counts two copies.
pub(crate) fn weight_bytes(nt: usize, no: usize, p: &LearnerParams, windowless: bool) -> f64 {
    let padded = |rows: usize| padded_rows(rows) as f64;
    let listed = windowless && lists_by_default(nt, no) && Consts::new(p).zeros_stay && p.init == Init::Zero;
    let (w, wt) = (padded(nt) * no as f64, padded(no) * nt as f64);
    8.0 * if listed { w + no.next_multiple_of(8) as f64 } else { w + wt }
}

/// What every step uses of the parameters, computed once (the same operations as in the step,
/// so the same bits).
#[derive(Debug, Clone, Copy)]
struct Consts {
    /// 1 / sigma_t^2 and 1 / sigma_o^2.
    ist: f64,
    iso: f64,
    /// eta eta_t and eta eta_o.
    ct: f64,
    co: f64,
    /// Whether zero losers stay exactly zero (see [`Learner::skips_zeros`]).
    zeros_stay: bool,
}

impl Consts {
    fn new(p: &LearnerParams) -> Self {
        let (ct, co) = (p.eta * p.eta_t, p.eta * p.eta_o);
        Consts {
            ist: 1.0 / (p.sigma_t * p.sigma_t),
            iso: 1.0 / (p.sigma_o * p.sigma_o),
            ct,
            co,
            zeros_stay: p.rule == Rule::SelfDecay && ct <= 1.0 && co <= 1.0,
        }
    }
}

/// The learner's state: W (N_t x N_o, column-major, so column j is contiguous) and its transpose
/// Wt (so row i is contiguous), and the row and column sums (padded to whole 8-lane blocks).
/// While the steps take the support's block lists, W is the only copy (see
/// [`Learner::set_one_copy`]): Wt is empty, and a step gathers its row's support lanes.
///
/// The padding of W's and Wt's columns and of the sums is zero, and every step keeps it so
/// (a padding lane has weight 0 and rate exp(0) = 1, so it moves by exactly +0); `Clone` is
/// written out because faer's need not copy the padding.
#[derive(Debug)]
pub struct Learner {
    p: LearnerParams,
    k: Consts,
    w: Mat<f64>,
    /// W's transpose, or empty (0 x 0) where W is the only copy (see [`Learner::transposed`]).
    wt: Mat<f64>,
    /// See [`Learner::set_one_copy`].
    one_copy: Option<bool>,
    /// A row's values while W is the only copy (N_o padded to whole blocks), else empty: a
    /// listed step gathers its row's support lanes here, updates them, and scatters them back.
    scratch: Vec<f64>,
    rows: Vec<f64>,
    cols: Vec<f64>,
    since_resum: u32,
    /// See [`resum_interval`].
    resum_every: u32,
    steps: u64,
    sane: bool,
    watch: Watch,
    last: Option<StepCounts>,
    /// See [`Learner::set_support`].
    support: Option<Arc<Support>>,
    /// Whether every non-zero weight lies in the support: true from zero weights until a step
    /// at a pair outside it.
    within_support: bool,
    /// See [`Learner::skips_zeros`].
    zero_skip: bool,
    /// See [`Learner::set_block_lists`].
    lists: Option<bool>,
    /// The blocks of the support's windows while the steps use them, [`LISTED`] while they use
    /// the support's block lists (no windows fit), else 0 (see [`Learner::uses_support`]): the
    /// step's kernel choice in one byte.
    windowed: u8,
    /// The instruction set of the kernels, with its proof (see [`crate::simd::isa`]).
    arch: Arch,
    /// Bit b of `col_blocks[j]` (`row_blocks[i]`): block b of column j (row i) may hold a
    /// non-zero weight. A zero weight only becomes non-zero as a winner, so every step marks
    /// its winner; networks of more than 512 nodes a side have none (see [`Learner::skips_zeros`]).
    col_blocks: Vec<u64>,
    row_blocks: Vec<u64>,
}

impl Learner {
    /// A learner with all weights 0. Beyond 512 nodes a side it starts with W as the only copy
    /// (the block lists' layout, see [`Learner::set_one_copy`]): a step that needs Wt builds it
    /// first, and a skin-scale run never holds both.
    pub fn new(nt: usize, no: usize, p: LearnerParams) -> Self {
        let one = lists_by_default(nt, no);
        Self {
            p,
            k: Consts::new(&p),
            w: padded_zeros(nt, no),
            wt: if one { Mat::zeros(0, 0) } else { padded_zeros(no, nt) },
            one_copy: None,
            scratch: if one { vec![0.0; no.next_multiple_of(8)] } else { Vec::new() },
            rows: vec![0.0; nt.next_multiple_of(8)],
            cols: vec![0.0; no.next_multiple_of(8)],
            since_resum: 0,
            resum_every: resum_interval(nt, no),
            steps: 0,
            sane: true,
            watch: Watch::none(nt, no),
            last: None,
            support: None,
            within_support: true,
            zero_skip: true,
            lists: None,
            windowed: 0,
            arch: Arch::detect(),
            col_blocks: if masks_fit(nt, no) { vec![0; no] } else { Vec::new() },
            row_blocks: if masks_fit(nt, no) { vec![0; nt] } else { Vec::new() },
        }
    }

    /// Makes this learner what [`Learner::new`] of its size with `p` gives, keeping its storage
    /// (the runner reuses learners between runs: zeroing W and Wt costs less than allocating them).
    pub fn reset(&mut self, p: LearnerParams) {
        self.clear(p);
        if self.watch.set {
            self.watch = Watch::none(self.nt(), self.no());
        }
        self.support = None;
        self.windowed = 0;
    }

    /// [`Learner::reset`] that keeps the support and the watch: what `reset(p)` followed by
    /// [`Learner::set_support`] and [`Learner::set_watch`] of the same gives, with no reference
    /// count touched (the runner's runs share one support and truth, across threads).
    pub fn restart(&mut self, p: LearnerParams) {
        self.clear(p);
        self.refresh_windowed();
    }

    /// Whether the steps use `support` (the same one, not only an equal one).
    pub fn has_support(&self, support: Option<&Arc<Support>>) -> bool {
        match (&self.support, support) {
            (Some(a), Some(b)) => Arc::ptr_eq(a, b),
            (a, b) => a.is_none() && b.is_none(),
        }
    }

    /// All weights, sums and marks 0, parameters `p`, no steps; the support and watch as they are.
    fn clear(&mut self, p: LearnerParams) {
        // The whole padded storage, padding included (a diverged run may have left NaN there).
        for m in [&mut self.w, &mut self.wt] {
            let (stride, padded) = (m.col_stride() as usize, m.nrows().next_multiple_of(8));
            for c in 0..m.ncols() {
                // SAFETY: column c's padded values, within its storage (as in `padded_zeros`).
                unsafe { std::ptr::write_bytes(m.as_ptr_mut().add(c * stride), 0, padded) };
            }
        }
        self.rows.fill(0.0);
        self.cols.fill(0.0);
        self.col_blocks.fill(0);
        self.row_blocks.fill(0);
        self.p = p;
        self.k = Consts::new(&p);
        self.since_resum = 0;
        self.steps = 0;
        self.sane = true;
        self.last = None;
        self.within_support = true;
        self.zero_skip = true;
        self.lists = None;
        self.one_copy = None;
        self.arch = Arch::detect();
    }

    /// A learner with the initial weights of `p.init`, drawn from `rng` when random.
    pub fn with_init<R: Rng + ?Sized>(nt: usize, no: usize, p: LearnerParams, rng: &mut R) -> Self {
        let mut l = Self::new(nt, no, p);
        l.fit_copies();
        if let Init::Uniform(scale) = p.init {
            for j in 0..no {
                for i in 0..nt {
                    let v = rng.random::<f64>() * scale;
                    l.w[(i, j)] = v;
                    l.wt[(j, i)] = v;
                }
            }
            l.within_support = false;
            l.refresh_windowed();
            l.col_blocks.fill(u64::MAX >> (64 - nt.div_ceil(8).clamp(1, 64)));
            l.row_blocks.fill(u64::MAX >> (64 - no.div_ceil(8).clamp(1, 64)));
            l.resum();
        }
        l
    }

    pub fn params(&self) -> &LearnerParams {
        &self.p
    }

    /// Sets the anchoring widths for the next steps (as a learner made with them would step;
    /// the rates' other constants do not depend on them). For [`crate::adapt`].
    pub(crate) fn set_widths(&mut self, sigma_t: f64, sigma_o: f64) {
        self.p.sigma_t = sigma_t;
        self.p.sigma_o = sigma_o;
        let k = Consts::new(&self.p);
        (self.k.ist, self.k.iso) = (k.ist, k.iso);
    }

    /// Sets the competition coefficients eta_t and eta_o for the next steps (as a learner made
    /// with them would step). For [`crate::adapt`]; it keeps eta eta_t and eta eta_o at most 1,
    /// so that zero losers stay zero, as they did ([`Learner::skips_zeros`]).
    pub(crate) fn set_competition(&mut self, eta_t: f64, eta_o: f64) {
        self.p.eta_t = eta_t;
        self.p.eta_o = eta_o;
        let k = Consts::new(&self.p);
        debug_assert_eq!(k.zeros_stay, self.k.zeros_stay, "the adapter keeps eta eta_x on its side of 1");
        (self.k.ct, self.k.co) = (k.ct, k.co);
    }

    pub fn nt(&self) -> usize {
        self.w.nrows()
    }

    pub fn no(&self) -> usize {
        self.w.ncols()
    }

    #[inline]
    pub fn weight(&self, i: usize, j: usize) -> f64 {
        self.w[(i, j)]
    }

    /// The weight matrix.
    pub(crate) fn weights(&self) -> &Mat<f64> {
        &self.w
    }

    /// Column `j` of W, contiguous.
    #[inline]
    pub fn col(&self, j: usize) -> &[f64] {
        self.w.col_as_slice(j)
    }

    /// Row `i` of W, contiguous: borrowed from Wt, or gathered from W where W is the only copy
    /// (see [`Learner::set_one_copy`]).
    #[inline]
    pub fn row(&self, i: usize) -> Cow<'_, [f64]> {
        if self.transposed() {
            Cow::Borrowed(self.wt.col_as_slice(i))
        } else {
            Cow::Owned((0..self.no()).map(|l| self.w[(i, l)]).collect())
        }
    }

    /// The instruction set of the kernels: [`crate::simd::isa`] unless set.
    pub fn isa(&self) -> Isa {
        self.arch.isa()
    }

    /// Runs the kernels on `isa` until the next [`Learner::reset`] (every instruction set gives
    /// the same bits; this is for comparing their speed and their results within one process).
    /// An error, and the kernels unchanged, if this processor lacks `isa`.
    pub fn set_isa(&mut self, isa: Isa) -> Result<()> {
        self.arch = Arch::new(isa).ok_or_else(|| {
            let runs: Vec<&str> = Isa::ALL.into_iter().filter(|i| i.available()).map(Isa::name).collect();
            Error::config(
                "isa",
                format!("this processor cannot run the {} kernels; it runs {}", isa.name(), runs.join(", ")),
            )
        })?;
        Ok(())
    }

    /// Whether a step may skip zero losers. Under self-decay with eta eta_t <= 1 and
    /// eta eta_o <= 1 (and initial weights >= 0, as every `init` gives) all weights stay >= 0,
    /// so every rate lies in [0, 1], every loser's factor 1 - eta eta_x (1 - rate) is >= 0, and
    /// a zero loser stays exactly zero, adding nothing to its sum or the counts: skipping it
    /// changes no bit. The step then visits only the blocks its per-line masks mark (a zero
    /// weight becomes non-zero only as a winner), or, with a [`Support`], each line's window
    /// of the entries that can be non-zero at all. Most weights are zero (pairs that never co-occur
    /// keep weight 0), so this halves the work and more.
    pub(crate) fn skips_zeros(&self) -> bool {
        self.zero_skip && self.k.zeros_stay
    }

    /// Turns every zero skip off (for testing that it changes nothing).
    pub fn set_zero_skip(&mut self, on: bool) {
        self.zero_skip = on;
        self.refresh_windowed();
    }

    /// Lets the steps visit only each line's window of `support`'s entries (see [`Support`])
    /// where [`Learner::skips_zeros`]: from zero weights only winners become
    /// non-zero, so as long as every event lies in the support, every other weight is zero. A
    /// step outside it (or random initial weights) turns this off for good. Call before the
    /// first step and before [`Learner::set_watch`], which checks that both have the same truth.
    pub fn set_support(&mut self, support: Arc<Support>) {
        assert_eq!(support.nodes(), (self.nt(), self.no()), "support of another network size");
        assert_eq!(self.steps, 0, "set_support before the first step");
        assert!(!self.watch.set, "set_support before set_watch");
        self.support = Some(support);
        self.refresh_windowed();
    }

    /// Sets [`Learner::windowed`](Self) from the support, its windows and the zero skip.
    fn refresh_windowed(&mut self) {
        let windows = self.support.as_deref().map(Support::windows);
        self.windowed = match windows {
            Some(Some(w)) if self.uses_support() => w.blocks as u8,
            Some(None) if self.uses_support() && self.lists.unwrap_or(lists_by_default(self.nt(), self.no())) => LISTED,
            _ => 0,
        };
        self.fit_copies();
    }

    /// Whether W is the only copy of the weights: by default while the steps take the support's
    /// block lists (the skin-scale bodies), `Some(on)` to say (for comparing their speed, and for
    /// testing that they change no bit; a learner that does not take the lists keeps both
    /// copies whatever this says). With two copies a step updates its column in W and its row in
    /// Wt, each contiguous, and writes each changed weight into the other copy too, one cache
    /// line a lane; with one copy it gathers its row's support lanes from W, updates them, and
    /// writes them back to the lines it read, so about half the cache lines a step, in half the
    /// memory (measured in results/bench.md, "Skin-scale bodies").
    pub fn set_one_copy(&mut self, on: Option<bool>) {
        self.one_copy = on;
        self.fit_copies();
    }

    /// Whether W is the only copy of the weights (see [`Learner::set_one_copy`]).
    pub fn has_one_copy(&self) -> bool {
        !self.transposed()
    }

    /// Whether Wt holds W's transpose (else it is empty, and W is the only copy).
    #[inline(always)]
    fn transposed(&self) -> bool {
        self.wt.ncols() == self.nt()
    }

    /// Drops or rebuilds Wt as [`Learner::set_one_copy`] says: W holds every weight either way.
    /// (Also where a step or a re-summation needs Wt of a learner that starts with one copy.)
    fn fit_copies(&mut self) {
        let one = self.windowed == LISTED && self.one_copy.unwrap_or(true);
        if one && self.transposed() {
            self.wt = Mat::zeros(0, 0);
            self.scratch = vec![0.0; self.no().next_multiple_of(8)];
        } else if !one && !self.transposed() {
            let (nt, no) = (self.nt(), self.no());
            let mut wt = padded_zeros(no, nt);
            for j in 0..no {
                for (i, &v) in self.w.col_as_slice(j).iter().enumerate() {
                    wt[(j, i)] = v;
                }
            }
            self.wt = wt;
            self.scratch = Vec::new();
        }
    }

    /// The support while every weight outside it is +0 and the steps rely on that (see
    /// [`Learner::set_support`]): a reader may then visit only its entries.
    pub(crate) fn support_in_use(&self) -> Option<&Support> {
        if self.uses_support() { self.support.as_deref() } else { None }
    }

    /// Whether the steps use the support's block lists where no windows fit: `None` (the
    /// default) where the networks have no block masks (more than 512 nodes a side; measured,
    /// the masks are faster where they exist: 510-600 against 570-660 ns an event at arm2d 20 x
    /// 20 on one core), `Some(on)` to say (for comparing their speed, and for testing that they
    /// change no bit).
    pub fn set_block_lists(&mut self, on: Option<bool>) {
        self.lists = on;
        self.refresh_windowed();
    }

    /// Which lanes a step inside the support visits: "windows" (each line's window of the
    /// support), "block lists" (each line's list of support blocks, where no window fits), "masks"
    /// (the blocks that may hold a non-zero weight) or "lines" (every lane).
    pub fn lanes_visited(&self) -> &'static str {
        match self.windowed {
            LISTED => "block lists",
            0 if self.skips_zeros() && !self.col_blocks.is_empty() => "masks",
            0 => "lines",
            _ => "windows",
        }
    }

    /// Whether the next step may use the support's windows (see [`Learner::set_support`]).
    pub fn uses_support(&self) -> bool {
        self.support.is_some() && self.within_support && self.skips_zeros()
    }

    /// Makes each step count, among the weights it visits, the mismatched ones of the matching
    /// error (Fig. 10): a true pair's weight below `matched`, another's above `wrong` (see
    /// [`StepCounts`]).
    pub fn set_watch(&mut self, wrong: f64, matched: f64, truth: &Truth) {
        assert_eq!((truth.nt, truth.no), (self.nt(), self.no()), "truth of another network size");
        if let Some(s) = &self.support {
            assert!(s.truth() == truth, "support and watch of different truths");
        }
        self.watch = Watch::new(wrong, matched, truth);
    }

    /// The levels `(wrong, matched)` the steps count against, if set.
    #[inline]
    pub fn watch(&self) -> Option<(f64, f64)> {
        self.watch.set.then_some((self.watch.wrong, self.watch.matched))
    }

    /// The counts of the last [`Learner::step`] (`None` after a decay).
    #[inline]
    pub fn last_step(&self) -> Option<StepCounts> {
        self.last
    }

    /// Whether all weights stayed finite and within [`DIVERGENCE_BOUND`].
    #[inline]
    pub fn is_sane(&self) -> bool {
        self.sane
    }

    /// Row sums R_k.
    pub fn row_sums(&self) -> &[f64] {
        &self.rows[..self.nt()]
    }

    /// Column sums C_l.
    pub fn col_sums(&self) -> &[f64] {
        &self.cols[..self.no()]
    }

    fn resum(&mut self) {
        let (nt, no) = (self.nt(), self.no());
        if self.uses_support() {
            // Every weight outside the support is +0 (and none is -0: weights stay >= 0 and an
            // update that reaches 0 gives +0), so summing the support's entries in the same
            // ascending order from +0 gives the whole line's sum, bit for bit.
            // Row i's sum gets its entries column by column, so in ascending order too: one pass
            // over W's contiguous columns gives both (and needs no Wt).
            let s = self.support.as_deref().expect("uses_support");
            self.rows[..nt].fill(0.0);
            for (j, c) in self.cols[..no].iter_mut().enumerate() {
                let col = self.w.col_as_slice(j);
                *c = s.col_entries(j).iter().fold(0.0, |a, &k| {
                    let w = col[k as usize];
                    self.rows[k as usize] += w;
                    a + w
                });
            }
            self.since_resum = 0;
            return;
        }
        self.fit_copies();
        for (j, c) in self.cols[..no].iter_mut().enumerate() {
            *c = self.w.col_as_slice(j).iter().sum();
        }
        for (i, r) in self.rows[..nt].iter_mut().enumerate() {
            *r = self.wt.col_as_slice(i).iter().sum();
        }
        self.since_resum = 0;
    }

    fn after_update(&mut self) {
        self.steps += 1;
        self.since_resum += 1;
        if self.since_resum >= self.resum_every {
            self.resum();
        }
    }

    /// One learning step for the event (double-touch at `i`, occlusion at `j`). Every quantity
    /// is computed from W as it stands at the start of the step. Column `j` of W and row `i`
    /// (column `i` of Wt) are contiguous; the other copy of each is mirrored afterwards.
    #[inline]
    pub fn step(&mut self, i: usize, j: usize) {
        let (nt, no) = (self.nt(), self.no());
        assert!(i < nt && j < no, "event ({i}, {j}) outside a {nt} x {no} network");
        let kernel = self.kernel(i, j);
        self.step_with(i, j, kernel);
    }

    /// Steps two learners, `a` at (i, j) and then `b` at (k, l): the same bits as `a.step(i, j)`
    /// followed by `b.step(k, l)`. Where both steps take windows of the same width on the same
    /// instruction set, the four lines' blocks run side by side, so that the two steps' chains of
    /// dependent operations overlap in the processor.
    pub fn step_pair(a: &mut Learner, (i, j): (usize, usize), b: &mut Learner, (k, l): (usize, usize)) {
        assert!(i < a.nt() && j < a.no(), "event ({i}, {j}) outside a {} x {} network", a.nt(), a.no());
        assert!(k < b.nt() && l < b.no(), "event ({k}, {l}) outside a {} x {} network", b.nt(), b.no());
        let (ka, kb) = (a.kernel(i, j), b.kernel(k, l));
        Learner::pair_with(a, (i, j), ka, b, (k, l), kb);
    }

    /// A touch at `i` with no detected occlusion under `no_occlusion = "decay"`: every weight of
    /// row `i` moves by -eta w.
    pub fn decay(&mut self, i: usize) {
        let (eta, both) = (self.p.eta, self.transposed());
        let mut change = 0.0;
        for l in 0..self.w.ncols() {
            let w = &mut self.w[(i, l)];
            let d = -eta * *w;
            *w += d;
            self.cols[l] += d;
            change += d;
            if both {
                self.wt[(l, i)] = self.w[(i, l)];
            }
        }
        self.rows[i] += change;
        self.last = None;
        self.after_update();
    }
}
