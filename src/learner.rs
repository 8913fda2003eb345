//! The cross-anchoring Hebbian learner (§4, eq. 1-5): dense weights on faer matrices and one
//! learning step per event. The step only touches row `i` and column `j`, so it costs
//! O(N_t + N_o); row and column sums are kept incrementally and re-summed exactly at a fixed
//! interval. The step runs 8 lanes at a time on [`crate::simd`], the same bits on every
//! instruction set, and skips blocks of zero losers where that is exact.

use crate::error::{Error, Result};
use crate::simd::{F64x8, Scalar};
use faer::Mat;
use rand::{Rng, RngExt};

/// Which reading of eq. 5 updates the losers.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Rule {
    /// Losers decay by their own Hebbian term: w <- w (1 - eta eta_t (1 - td)).
    SelfDecay,
    /// The literal reading: w <- w - eta_t (1 - td) delta, with the winner's delta. Can diverge.
    WinnerDelta,
    /// Anchoring rates fixed at 1 (sigma -> infinity): plain Hebbian learning, the baseline.
    Hebbian,
}

impl Rule {
    pub const ALL: [Rule; 3] = [Rule::SelfDecay, Rule::WinnerDelta, Rule::Hebbian];
    pub fn name(self) -> &'static str {
        match self {
            Rule::SelfDecay => "self-decay",
            Rule::WinnerDelta => "winner-delta",
            Rule::Hebbian => "hebbian",
        }
    }
}

/// What a trial with a touch but no detected occlusion does.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NoOcclusion {
    /// No update.
    Skip,
    /// Every weight of the touch's row moves by -eta w.
    Decay,
}

impl NoOcclusion {
    pub fn name(self) -> &'static str {
        match self {
            NoOcclusion::Skip => "skip",
            NoOcclusion::Decay => "decay",
        }
    }
}

/// The initial weights.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Init {
    Zero,
    /// Independent uniform weights in [0, scale), from the run's own init stream.
    Uniform(f64),
}

impl Init {
    pub fn label(self) -> String {
        match self {
            Init::Zero => "zero".into(),
            Init::Uniform(s) => format!("uniform:{s}"),
        }
    }
}

macro_rules! parse_enum {
    ($ty:ty, $key:literal, $($name:literal => $v:expr),+) => {
        impl std::str::FromStr for $ty {
            type Err = Error;
            fn from_str(s: &str) -> Result<Self> {
                match s {
                    $($name => Ok($v),)+
                    _ => Err(Error::config($key, format!(
                        "unknown value {s:?}; expected one of: {}", [$($name),+].join(", ")))),
                }
            }
        }
    };
}
parse_enum!(Rule, "learner.rule", "self-decay" => Rule::SelfDecay, "winner-delta" => Rule::WinnerDelta, "hebbian" => Rule::Hebbian);
parse_enum!(NoOcclusion, "learner.no_occlusion", "skip" => NoOcclusion::Skip, "decay" => NoOcclusion::Decay);

impl std::str::FromStr for Init {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        let bad = || {
            Error::config(
                "learner.init",
                format!("expected \"zero\" or \"uniform:SCALE\" with 0 < SCALE <= 1, got {s:?}"),
            )
        };
        if s == "zero" {
            return Ok(Init::Zero);
        }
        let scale: f64 = s.strip_prefix("uniform:").ok_or_else(bad)?.parse().map_err(|_| bad())?;
        if !(scale > 0.0 && scale <= 1.0) {
            return Err(bad());
        }
        Ok(Init::Uniform(scale))
    }
}

/// Validated learner parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LearnerParams {
    pub rule: Rule,
    pub eta: f64,
    pub eta_t: f64,
    pub eta_o: f64,
    pub sigma_t: f64,
    pub sigma_o: f64,
    pub no_occlusion: NoOcclusion,
    pub init: Init,
}

impl Default for LearnerParams {
    /// The paper's §5.1 values: eta = 0.1, eta_t = eta_o = 0.5, sigma = 1.0.
    fn default() -> Self {
        Self {
            rule: Rule::SelfDecay,
            eta: 0.1,
            eta_t: 0.5,
            eta_o: 0.5,
            sigma_t: 1.0,
            sigma_o: 1.0,
            no_occlusion: NoOcclusion::Skip,
            init: Init::Zero,
        }
    }
}

impl LearnerParams {
    /// Checks every value's range; the error names the key.
    pub fn validate(self) -> Result<Self> {
        let positive = |key: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(Error::config(key, format!("must be a finite number > 0 (got {v})")))
            }
        };
        let nonneg = |key: &str, v: f64| {
            if v.is_finite() && v >= 0.0 {
                Ok(())
            } else {
                Err(Error::config(key, format!("must be a finite number >= 0 (got {v})")))
            }
        };
        positive("learner.eta", self.eta)?;
        if self.eta > 1.0 {
            return Err(Error::config(
                "learner.eta",
                format!("must be <= 1 (got {}); eq. 3 overshoots beyond", self.eta),
            ));
        }
        nonneg("learner.eta_t", self.eta_t)?;
        nonneg("learner.eta_o", self.eta_o)?;
        positive("learner.sigma_t", self.sigma_t)?;
        positive("learner.sigma_o", self.sigma_o)?;
        Ok(self)
    }
}

/// Weights outside [-BOUND, BOUND] (or non-finite) mean the run diverged.
pub const DIVERGENCE_BOUND: f64 = 1e6;

/// Steps between exact re-summations of the row and column sums.
pub const RESUM_INTERVAL: u32 = 1024;

/// What [`update_lines`] saw of one row or column.
#[derive(Debug, Clone, Copy, Default)]
struct LineUpdate {
    /// The total change (accumulated in 8 lanes in a fixed order, so the same on every
    /// instruction set).
    change: f64,
    /// Whether a weight left the sane bound.
    bad: bool,
    /// Weights above the watch level before and after.
    above_before: u32,
    above_after: u32,
    /// The rate the winner's lane computed (td_i or od_j).
    winner_rate: f64,
}

/// The loser rules of [`update_lines`], as const parameters.
const DECAY: u8 = 0;
const HEBBIAN: u8 = 1;
const DELTA: u8 = 2;

/// One row or column in [`update_lines`]: where it is, how its losers move, and what its blocks
/// have added up so far.
struct Line<V: F64x8> {
    v: *mut f64,
    sums: *mut f64,
    n: usize,
    winner: usize,
    scale: V,
    c: V,
    delta: V,
    watch: V,
    acc: V,
    bad: V::Mask,
    out: LineUpdate,
}

impl<V: F64x8> Line<V> {
    /// A line at `v` with its sums at `sums`; [`Line::block`] needs both to be valid for
    /// `n.next_multiple_of(8)` values and not to overlap.
    #[inline(always)]
    #[allow(clippy::too_many_arguments)] // a plain list of the line's fields
    fn new(v: *mut f64, sums: *mut f64, n: usize, winner: usize, scale: f64, c: f64, delta: f64, watch: f64) -> Self {
        let s = V::splat;
        Line {
            v,
            sums,
            n,
            winner,
            scale: s(scale),
            c: s(c),
            delta: s(delta),
            watch: s(watch),
            acc: s(0.0),
            bad: V::first(0),
            out: LineUpdate::default(),
        }
    }

    /// The block of lanes `b..b + 8`.
    ///
    /// # Safety
    /// As for [`Line::new`], and `b < n`.
    #[inline(always)]
    unsafe fn block<const RULE: u8>(&mut self, b: usize) {
        let one = V::splat(1.0);
        let live = V::first(self.n - b);
        // SAFETY: the block is within the n.next_multiple_of(8) values the caller guarantees.
        let (old, s) = unsafe { (V::load(self.v.add(b)), V::load(self.sums.add(b))) };
        let has_winner = (b..b + 8).contains(&self.winner);
        let mut d = if RULE == HEBBIAN { one } else { crate::simd::exp(old.sub(s).mul(self.scale)) };
        if has_winner {
            // The winner's own rate, for its update (eq. 3); 1 for the loop.
            self.out.winner_rate = d.to_array()[self.winner - b];
            d = V::select(V::and_not(V::first(self.winner - b + 1), V::first(self.winner - b)), one, d);
        }
        let new = if RULE == DELTA {
            old.sub(self.c.mul(one.sub(d)).mul(self.delta))
        } else {
            old.mul(one.sub(self.c.mul(one.sub(d))))
        };
        let change = new.sub(old);
        // SAFETY: as above.
        unsafe {
            new.store(self.v.add(b));
            s.add(change).store(self.sums.add(b));
        }
        self.acc = self.acc.add(change);
        self.bad = V::or(self.bad, V::and_not(live, new.abs().le(V::splat(DIVERGENCE_BOUND))));
        self.out.above_before += V::count(V::and_not(live, old.le(self.watch)));
        self.out.above_after += V::count(V::and_not(live, new.le(self.watch)));
    }

    #[inline(always)]
    fn finish(mut self) -> LineUpdate {
        self.out.bad = V::count(self.bad) > 0;
        let a = self.acc.to_array();
        self.out.change = ((a[0] + a[1]) + (a[2] + a[3])) + ((a[4] + a[5]) + (a[6] + a[7]));
        self.out
    }
}

/// Moves the losers of a column and a row (in each, the lane `winner` keeps its weight: its rate
/// is taken as 1) and adds each change to the matching sum, 8 lanes at a time, the two lines'
/// blocks interleaved so that their independent work overlaps. `RULE`: DECAY
/// w (1 - c (1 - d)), HEBBIAN the same with d = 1, DELTA w - c (1 - d) delta, with the rates
/// d = exp((w - sum) * scale) computed in registers. The lanes past `n` of the last block are
/// padding: zero weights with zero sums, which move by exactly +0 (so they stay zero and add
/// nothing), and they are counted for nothing.
///
/// # Safety
/// As for [`Line::new`], for both lines, which must not overlap each other.
#[inline(always)]
unsafe fn update_lines<V: F64x8, const RULE: u8>(mut a: Line<V>, mut b: Line<V>) -> (LineUpdate, LineUpdate) {
    for k in (0..a.n.max(b.n)).step_by(8) {
        // SAFETY: k < n for each line it is applied to.
        unsafe {
            if k < a.n {
                a.block::<RULE>(k);
            }
            if k < b.n {
                b.block::<RULE>(k);
            }
        }
    }
    (a.finish(), b.finish())
}

/// [`update_lines`] over only the blocks that `a_blocks` and `b_blocks` mark (bit k: lanes
/// 8k..8k + 8), which must include every block holding a non-zero weight and the winner's: the
/// others are zero losers, which stay exactly zero (see [`Learner::skips_zeros`]).
///
/// # Safety
/// As for [`update_lines`].
#[inline(always)]
unsafe fn update_marked<V: F64x8, const RULE: u8>(
    mut a: Line<V>,
    a_blocks: u64,
    mut b: Line<V>,
    b_blocks: u64,
) -> (LineUpdate, LineUpdate) {
    for (line, blocks) in [(&mut a, a_blocks), (&mut b, b_blocks)] {
        let mut m = blocks;
        while m != 0 {
            let k = m.trailing_zeros() as usize * 8;
            m &= m - 1;
            // SAFETY: a marked block lies below n.
            unsafe { line.block::<RULE>(k) };
        }
    }
    (a.finish(), b.finish())
}

/// How many weights of the last step's row and column (the winner counted once) lay above the
/// learner's watch level before and after the step, so that a metric such as the matching error
/// is kept without reading them again.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StepCounts {
    pub i: usize,
    pub j: usize,
    pub above_before: u32,
    pub above_after: u32,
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
            rows: self.rows.clone(),
            cols: self.cols.clone(),
            col_blocks: self.col_blocks.clone(),
            row_blocks: self.row_blocks.clone(),
            ..*self
        }
    }
}

/// A zero matrix whose column padding (faer pads columns to whole 64-byte lines) is zero too:
/// the step reads whole 8-lane blocks, and zeros keep the padding lanes' exp arguments at 0.
fn padded_zeros(nrows: usize, ncols: usize) -> Mat<f64> {
    let mut m = Mat::<f64>::zeros(nrows, ncols);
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

/// The learner's state: W (N_t x N_o, column-major, so column j is contiguous) and its transpose
/// Wt (so row i is contiguous), and the row and column sums (padded to whole 8-lane blocks).
///
/// The padding of W's and Wt's columns and of the sums is zero, and every step keeps it so
/// (a padding lane has weight 0 and rate exp(0) = 1, so it moves by exactly +0); `Clone` is
/// written out because faer's need not copy the padding.
#[derive(Debug)]
pub struct Learner {
    p: LearnerParams,
    w: Mat<f64>,
    wt: Mat<f64>,
    rows: Vec<f64>,
    cols: Vec<f64>,
    since_resum: u32,
    sane: bool,
    /// The watch level of [`StepCounts`] (`+inf` counts only non-finite weights).
    watch: f64,
    last: Option<StepCounts>,
    /// See [`Learner::skips_zeros`].
    zero_skip: bool,
    /// Bit b of `col_blocks[j]` (`row_blocks[i]`): block b of column j (row i) may hold a
    /// non-zero weight. A zero weight only becomes non-zero as a winner, so the step keeps these
    /// up to date; networks of more than 512 nodes a side have none and do not skip.
    col_blocks: Vec<u64>,
    row_blocks: Vec<u64>,
}

impl Learner {
    /// A learner with all weights 0.
    pub fn new(nt: usize, no: usize, p: LearnerParams) -> Self {
        Self {
            p,
            w: padded_zeros(nt, no),
            wt: padded_zeros(no, nt),
            rows: vec![0.0; nt.next_multiple_of(8)],
            cols: vec![0.0; no.next_multiple_of(8)],
            since_resum: 0,
            sane: true,
            watch: f64::INFINITY,
            last: None,
            zero_skip: true,
            col_blocks: vec![0; no],
            row_blocks: vec![0; nt],
        }
    }

    /// A learner with the initial weights of `p.init`, drawn from `rng` when random.
    pub fn with_init<R: Rng + ?Sized>(nt: usize, no: usize, p: LearnerParams, rng: &mut R) -> Self {
        let mut l = Self::new(nt, no, p);
        if let Init::Uniform(scale) = p.init {
            for j in 0..no {
                for i in 0..nt {
                    let v = rng.random::<f64>() * scale;
                    l.w[(i, j)] = v;
                    l.wt[(j, i)] = v;
                }
            }
            l.col_blocks.fill(u64::MAX >> (64 - nt.div_ceil(8).clamp(1, 64)));
            l.row_blocks.fill(u64::MAX >> (64 - no.div_ceil(8).clamp(1, 64)));
            l.resum();
        }
        l
    }

    pub fn params(&self) -> &LearnerParams {
        &self.p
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
    pub fn weights(&self) -> &Mat<f64> {
        &self.w
    }

    /// Column `j` of W, contiguous.
    #[inline]
    pub fn col(&self, j: usize) -> &[f64] {
        self.w.col_as_slice(j)
    }

    /// Row `i` of W, contiguous.
    #[inline]
    pub fn row(&self, i: usize) -> &[f64] {
        self.wt.col_as_slice(i)
    }

    /// Whether a step may skip blocks of eight zero losers. Under self-decay with
    /// eta eta_t <= 1 and eta eta_o <= 1 (and initial weights >= 0, as every `init` gives) all
    /// weights stay >= 0, so every rate lies in [0, 1], every loser's factor
    /// 1 - eta eta_x (1 - rate) is >= 0, and a zero loser stays exactly zero, adding nothing to its
    /// sum and (with a watch level >= 0) nothing to the counts: skipping it changes no bit. Most
    /// blocks are zero (pairs that never co-occur keep weight 0), so this halves the work. The
    /// step then visits only the blocks its per-line masks mark (a zero weight becomes non-zero
    /// only as a winner), without reading the others; so it needs the masks.
    pub fn skips_zeros(&self) -> bool {
        let p = &self.p;
        self.zero_skip
            && self.has_masks()
            && p.rule == Rule::SelfDecay
            && p.eta * p.eta_t <= 1.0
            && p.eta * p.eta_o <= 1.0
            && self.watch >= 0.0
    }

    /// Whether the network is small enough for the block masks: at most 64 blocks of 8 a line.
    fn has_masks(&self) -> bool {
        self.nt() <= 512 && self.no() <= 512
    }

    /// Turns the zero-block skip off (for testing that it changes nothing).
    pub fn set_zero_skip(&mut self, on: bool) {
        self.zero_skip = on;
    }

    /// Sets the level above which each step counts the weights it touches (see [`StepCounts`]).
    pub fn set_watch(&mut self, level: f64) {
        self.watch = level;
    }

    /// The watch level.
    pub fn watch(&self) -> f64 {
        self.watch
    }

    /// The counts of the last [`Learner::step`] (`None` after a decay).
    pub fn last_step(&self) -> Option<StepCounts> {
        self.last
    }

    /// Whether all weights stayed finite and within [`DIVERGENCE_BOUND`].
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
        for (j, c) in self.cols[..no].iter_mut().enumerate() {
            *c = self.w.col_as_slice(j).iter().sum();
        }
        for (i, r) in self.rows[..nt].iter_mut().enumerate() {
            *r = self.wt.col_as_slice(i).iter().sum();
        }
        self.since_resum = 0;
    }

    fn after_update(&mut self) {
        self.since_resum += 1;
        if self.since_resum >= RESUM_INTERVAL {
            self.resum();
        }
    }

    /// One learning step for the event (double-touch at `i`, occlusion at `j`). Every quantity
    /// is computed from W as it stands at the start of the step. Column `j` of W and row `i`
    /// (column `i` of Wt) are contiguous; the other copy of each is mirrored afterwards.
    pub fn step(&mut self, i: usize, j: usize) {
        use crate::fastexp::{Isa, isa};
        match isa() {
            #[cfg(target_arch = "x86_64")]
            // SAFETY: the feature was detected at run time.
            Isa::Avx512 => unsafe { self.step_avx512(i, j) },
            #[cfg(target_arch = "x86_64")]
            // SAFETY: the feature was detected at run time.
            Isa::Avx2 => unsafe { self.step_avx2(i, j) },
            _ => self.step_generic(i, j),
        }
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f,popcnt")]
    unsafe fn step_avx512(&mut self, i: usize, j: usize) {
        self.step_lanes::<crate::simd::Avx512>(i, j)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,popcnt")]
    unsafe fn step_avx2(&mut self, i: usize, j: usize) {
        self.step_lanes::<crate::simd::Avx2>(i, j)
    }

    fn step_generic(&mut self, i: usize, j: usize) {
        self.step_lanes::<Scalar>(i, j)
    }

    /// The step, written once over 8-lane vectors: the same IEEE operations in the same order on
    /// every instruction set. Whole blocks of 8 are read past the end of a row or column: faer
    /// pads every column to a multiple of 8, and the sums are padded too.
    #[inline(always)]
    fn step_lanes<V: F64x8>(&mut self, i: usize, j: usize) {
        let p = self.p;
        let (nt, no) = (self.nt(), self.no());
        assert!(i < nt && j < no, "event ({i}, {j}) outside a {nt} x {no} network");
        let (cs_w, cs_t) = (self.w.col_stride() as usize, self.wt.col_stride() as usize);
        let (ntp, nop) = (nt.next_multiple_of(8), no.next_multiple_of(8));
        assert!(cs_w >= ntp && cs_t >= nop, "faer columns padded to whole 8-lane blocks");
        let (wp, tp) = (self.w.as_ptr_mut(), self.wt.as_ptr_mut());
        assert!(self.rows.len() >= ntp && self.cols.len() >= nop, "sums padded to whole 8-lane blocks");
        // SAFETY: column j of W and column i of Wt hold ntp and nop values (checked above);
        // they are in two distinct allocations, apart from the sums.
        let (col, row) = unsafe { (wp.add(j * cs_w), tp.add(i * cs_t)) };
        let (rows, cols) = (self.rows.as_mut_ptr(), self.cols.as_mut_ptr());
        // SAFETY: i < nt.
        let wij = unsafe { *col.add(i) };
        // Anchoring rates (eq. 4): td_k = exp(-(R_k - W[k,j]) / sigma_t^2) and
        // od_l = exp(-(C_l - W[i,l]) / sigma_o^2); 1 under the Hebbian baseline. The winner's
        // two (for its update, eq. 3) are computed first, with the same operations as the lanes.
        let (ist, iso) = (1.0 / (p.sigma_t * p.sigma_t), 1.0 / (p.sigma_o * p.sigma_o));
        let watch = self.watch;
        // Losers (eq. 5) of column j (k != i) and of row i (l != j), their rates computed block by
        // block in registers. Self-decay and Hebbian losers do not depend on the winner's delta,
        // so the winner's own rates come out of the same pass; winner-delta needs them first.
        let (ct, co) = (p.eta * p.eta_t, p.eta * p.eta_o);
        macro_rules! lines {
            ($rule:expr, $delta:expr) => {
                // SAFETY: col and rows hold ntp values, row and cols nop values; the column is
                // not the row (different matrices), and neither overlaps the sums.
                unsafe {
                    update_lines::<V, { $rule }>(
                        Line::new(col, rows, nt, i, ist, ct, $delta, watch),
                        Line::new(row, cols, no, j, iso, co, $delta, watch),
                    )
                }
            };
        }
        let (c, r, delta) = match p.rule {
            Rule::SelfDecay | Rule::Hebbian => {
                let (c, r) = match (p.rule, self.skips_zeros()) {
                    (Rule::Hebbian, _) => lines!(HEBBIAN, 0.0),
                    (_, true) => {
                        let (cb, rb) = (self.col_blocks[j] | 1 << (i / 8), self.row_blocks[i] | 1 << (j / 8));
                        // SAFETY: as in `lines!`; the marked blocks hold every non-zero weight.
                        unsafe {
                            update_marked::<V, DECAY>(
                                Line::new(col, rows, nt, i, ist, ct, 0.0, watch),
                                cb,
                                Line::new(row, cols, no, j, iso, co, 0.0, watch),
                                rb,
                            )
                        }
                    }
                    (_, false) => lines!(DECAY, 0.0),
                };
                let delta = p.eta * (c.winner_rate * r.winner_rate - wij);
                (c, r, delta)
            }
            Rule::WinnerDelta => {
                let tdi = crate::fastexp::exp((wij - self.rows[i]) * ist);
                let odj = crate::fastexp::exp((wij - self.cols[j]) * iso);
                let delta = p.eta * (tdi * odj - wij);
                let (ct, co) = (p.eta_t, p.eta_o);
                // SAFETY: as above.
                let (c, r) = unsafe {
                    update_lines::<V, DELTA>(
                        Line::new(col, rows, nt, i, ist, ct, delta, watch),
                        Line::new(row, cols, no, j, iso, co, delta, watch),
                    )
                };
                (c, r, delta)
            }
        };
        let new = wij + delta;
        let bad = c.bad | r.bad | !(new.abs() <= DIVERGENCE_BOUND);
        // Both lines counted the winner at the value their loop left (its own, unless delta is
        // not finite), which is now replaced by the winner's update.
        let above = |x: f64| !(x <= watch) as u32;
        // SAFETY: i < nt, j < no; then the mirrors stay within W (nt x no) and Wt (no x nt).
        unsafe {
            let (left_c, left_r) = (above(*col.add(i)), above(*row.add(j)));
            *col.add(i) = new;
            *row.add(j) = new;
            self.last = Some(StepCounts {
                i,
                j,
                above_before: c.above_before + r.above_before - above(wij),
                above_after: c.above_after + r.above_after - left_c - left_r + above(new),
            });
            // Mirror column j into row j of Wt, and row i into row i of W.
            for k in 0..nt {
                *tp.add(k * cs_t + j) = *col.add(k);
            }
            for l in 0..no {
                *wp.add(l * cs_w + i) = *row.add(l);
            }
        }
        self.cols[j] += c.change + delta;
        self.rows[i] += r.change + delta;
        if self.has_masks() {
            // The winner may have become non-zero.
            self.col_blocks[j] |= 1 << (i / 8);
            self.row_blocks[i] |= 1 << (j / 8);
        }
        if bad {
            self.sane = false;
        }
        self.after_update();
    }

    /// A touch at `i` with no detected occlusion under `no_occlusion = "decay"`: every weight of
    /// row `i` moves by -eta w.
    pub fn decay(&mut self, i: usize) {
        let eta = self.p.eta;
        let row = self.wt.col_as_slice_mut(i);
        let mut change = 0.0;
        for (l, w) in row.iter_mut().enumerate() {
            let d = -eta * *w;
            *w += d;
            self.cols[l] += d;
            change += d;
        }
        for l in 0..self.w.ncols() {
            self.w[(i, l)] = self.wt[(l, i)];
        }
        self.rows[i] += change;
        self.last = None;
        self.after_update();
    }
}
