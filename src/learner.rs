//! The cross-anchoring Hebbian learner (§4, eq. 1-5): dense weights on faer matrices and one
//! learning step per event. The step only touches row `i` and column `j`, so it costs
//! O(N_t + N_o); row and column sums are kept incrementally and re-summed exactly at a fixed
//! interval.

use crate::error::{Error, Result};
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

/// Applies `w <- f(w, rate)` to every weight of a row or column, adds each change to the
/// matching sum in `sums`, and returns the total change (accumulated in 8 lanes in a fixed
/// order, so the same on every instruction set) and whether a weight left the sane bound.
#[inline(always)]
fn update_losers(v: &mut [f64], rates: &[f64], sums: &mut [f64], f: impl Fn(f64, f64) -> f64) -> (f64, bool) {
    const L: usize = 8;
    let mut acc = [0.0f64; L];
    let mut bad = false;
    let n = v.len();
    let split = n - n % L;
    let (vh, vt) = v.split_at_mut(split);
    let (rh, rt) = rates[..n].split_at(split);
    let (sh, st) = sums[..n].split_at_mut(split);
    for ((vc, rc), sc) in vh.chunks_exact_mut(L).zip(rh.chunks_exact(L)).zip(sh.chunks_exact_mut(L)) {
        let vc: &mut [f64; L] = vc.try_into().expect("chunk of L");
        let rc: &[f64; L] = rc.try_into().expect("chunk of L");
        let sc: &mut [f64; L] = sc.try_into().expect("chunk of L");
        let old = *vc;
        let new: [f64; L] = std::array::from_fn(|k| f(old[k], rc[k]));
        let d: [f64; L] = std::array::from_fn(|k| new[k] - old[k]);
        *vc = new;
        *sc = std::array::from_fn(|k| sc[k] + d[k]);
        acc = std::array::from_fn(|k| acc[k] + d[k]);
        bad |= new.iter().fold(false, |b, x| b | !(x.abs() <= DIVERGENCE_BOUND));
    }
    for k in 0..vt.len() {
        let old = vt[k];
        let new = f(old, rt[k]);
        vt[k] = new;
        st[k] += new - old;
        acc[k] += new - old;
        bad |= !(new.abs() <= DIVERGENCE_BOUND);
    }
    let total = ((acc[0] + acc[1]) + (acc[2] + acc[3])) + ((acc[4] + acc[5]) + (acc[6] + acc[7]));
    (total, bad)
}

/// The learner's state: W (N_t x N_o, column-major, so column j is contiguous) and its transpose
/// Wt (so row i is contiguous), the row and column sums, and scratch for the anchoring rates.
#[derive(Debug, Clone)]
pub struct Learner {
    p: LearnerParams,
    w: Mat<f64>,
    wt: Mat<f64>,
    rows: Vec<f64>,
    cols: Vec<f64>,
    /// Scratch for the anchoring rates: td in `[0, nt)`, od in `[od_at, od_at + no)`.
    rates: Vec<f64>,
    od_at: usize,
    since_resum: u32,
    sane: bool,
}

impl Learner {
    /// A learner with all weights 0.
    pub fn new(nt: usize, no: usize, p: LearnerParams) -> Self {
        Self {
            p,
            w: Mat::zeros(nt, no),
            wt: Mat::zeros(no, nt),
            rows: vec![0.0; nt],
            cols: vec![0.0; no],
            rates: vec![0.0; (nt + no).next_multiple_of(8)],
            od_at: nt,
            since_resum: 0,
            sane: true,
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

    /// Whether all weights stayed finite and within [`DIVERGENCE_BOUND`].
    pub fn is_sane(&self) -> bool {
        self.sane
    }

    /// Row sums R_k.
    pub fn row_sums(&self) -> &[f64] {
        &self.rows
    }

    /// Column sums C_l.
    pub fn col_sums(&self) -> &[f64] {
        &self.cols
    }

    fn resum(&mut self) {
        for (j, c) in self.cols.iter_mut().enumerate() {
            *c = self.w.col_as_slice(j).iter().sum();
        }
        for (i, r) in self.rows.iter_mut().enumerate() {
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
    #[target_feature(enable = "avx512f")]
    unsafe fn step_avx512(&mut self, i: usize, j: usize) {
        self.step_generic(i, j)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn step_avx2(&mut self, i: usize, j: usize) {
        self.step_generic(i, j)
    }

    /// The step, compiled once per instruction set: the same IEEE operations in the same order.
    #[inline(always)]
    fn step_generic(&mut self, i: usize, j: usize) {
        let p = self.p;
        let (nt, no) = (self.nt(), self.no());
        assert!(i < nt && j < no, "event ({i}, {j}) outside a {nt} x {no} network");
        let (cs_w, cs_t) = (self.w.col_stride() as usize, self.wt.col_stride() as usize);
        let (wp, tp) = (self.w.as_ptr_mut(), self.wt.as_ptr_mut());
        // SAFETY: column j of W and column i of Wt are in bounds and in two distinct
        // allocations, so the two slices never alias.
        let (col, row) = unsafe {
            (std::slice::from_raw_parts_mut(wp.add(j * cs_w), nt), std::slice::from_raw_parts_mut(tp.add(i * cs_t), no))
        };
        let wij = col[i];
        // Anchoring rates (eq. 4): exp(-(R_k - W[k,j]) / sigma_t^2), exp(-(C_l - W[i,l]) / sigma_o^2),
        // both in one scratch buffer (td at 0, od right after it, padded to whole vectors) for a
        // single pass of the exp kernel.
        let oa = self.od_at;
        if p.rule == Rule::Hebbian {
            self.rates.fill(1.0);
        } else {
            let (ist, iso) = (1.0 / (p.sigma_t * p.sigma_t), 1.0 / (p.sigma_o * p.sigma_o));
            for ((t, &w), &r) in self.rates[..nt].iter_mut().zip(col.iter()).zip(&self.rows) {
                *t = (w - r) * ist;
            }
            for ((o, &w), &c) in self.rates[oa..oa + no].iter_mut().zip(row.iter()).zip(&self.cols) {
                *o = (w - c) * iso;
            }
            crate::fastexp::exp_generic(&mut self.rates);
        }
        let (td, od) = self.rates.split_at_mut(oa);
        let (td, od) = (&mut td[..nt], &mut od[..no]);
        // Winner's update (eq. 3).
        let delta = p.eta * (td[i] * od[j] - wij);
        // Losers (eq. 5) of column j (k != i) and of row i (l != j). The winner's own rate is
        // set to 1 for these loops, which leaves its weight exactly unchanged, so the loops run
        // over whole slices without a branch.
        let (ct, co) = (p.eta * p.eta_t, p.eta * p.eta_o);
        td[i] = 1.0;
        od[j] = 1.0;
        let (col_change, bad_col) = match p.rule {
            Rule::SelfDecay | Rule::Hebbian => {
                update_losers(col, td, &mut self.rows, |w, d| w * (1.0 - ct * (1.0 - d)))
            }
            Rule::WinnerDelta => update_losers(col, td, &mut self.rows, |w, d| w - p.eta_t * (1.0 - d) * delta),
        };
        let (row_change, bad_row) = match p.rule {
            Rule::SelfDecay | Rule::Hebbian => {
                update_losers(row, od, &mut self.cols, |w, d| w * (1.0 - co * (1.0 - d)))
            }
            Rule::WinnerDelta => update_losers(row, od, &mut self.cols, |w, d| w - p.eta_o * (1.0 - d) * delta),
        };
        let bad = bad_col | bad_row | !((wij + delta).abs() <= DIVERGENCE_BOUND);
        col[i] = wij + delta;
        row[j] = wij + delta;
        // Mirror column j into row j of Wt, and row i into row i of W.
        for (k, &v) in col.iter().enumerate() {
            // SAFETY: (j, k) is in bounds of Wt (no x nt).
            unsafe { *tp.add(k * cs_t + j) = v };
        }
        for (l, &v) in row.iter().enumerate() {
            // SAFETY: (i, l) is in bounds of W (nt x no).
            unsafe { *wp.add(l * cs_w + i) = v };
        }
        self.cols[j] += col_change + delta;
        self.rows[i] += row_change + delta;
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
        self.after_update();
    }
}
