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
        let bad = || Error::config("learner.init", format!("expected \"zero\" or \"uniform:SCALE\" with 0 < SCALE <= 1, got {s:?}"));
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
            if v.is_finite() && v > 0.0 { Ok(()) } else { Err(Error::config(key, format!("must be a finite number > 0 (got {v})"))) }
        };
        let nonneg = |key: &str, v: f64| {
            if v.is_finite() && v >= 0.0 { Ok(()) } else { Err(Error::config(key, format!("must be a finite number >= 0 (got {v})"))) }
        };
        positive("learner.eta", self.eta)?;
        if self.eta > 1.0 {
            return Err(Error::config("learner.eta", format!("must be <= 1 (got {}); eq. 3 overshoots beyond", self.eta)));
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

/// The learner's state: W (N_t x N_o, column-major, so column j is contiguous) and its transpose
/// Wt (so row i is contiguous), the row and column sums, and scratch for the anchoring rates.
#[derive(Debug, Clone)]
pub struct Learner {
    p: LearnerParams,
    w: Mat<f64>,
    wt: Mat<f64>,
    rows: Vec<f64>,
    cols: Vec<f64>,
    td: Vec<f64>,
    od: Vec<f64>,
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
            td: vec![0.0; nt],
            od: vec![0.0; no],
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
    /// is computed from W as it stands at the start of the step.
    pub fn step(&mut self, i: usize, j: usize) {
        let p = self.p;
        let (nt, no) = (self.nt(), self.no());
        let wij = self.w[(i, j)];
        let hebbian = p.rule == Rule::Hebbian;
        // Anchoring rates (eq. 4).
        if hebbian {
            self.td.fill(1.0);
            self.od.fill(1.0);
        } else {
            let (ist, iso) = (1.0 / (p.sigma_t * p.sigma_t), 1.0 / (p.sigma_o * p.sigma_o));
            let col = self.w.col_as_slice(j);
            for k in 0..nt {
                self.td[k] = (-(self.rows[k] - col[k]) * ist).exp();
            }
            let row = self.wt.col_as_slice(i);
            for l in 0..no {
                self.od[l] = (-(self.cols[l] - row[l]) * iso).exp();
            }
        }
        // Winner's update (eq. 3).
        let delta = p.eta * (self.td[i] * self.od[j] - wij);
        let mut bound: f64 = 0.0;
        // Column losers k != i.
        let mut col_change = 0.0;
        {
            let col = self.w.col_as_slice_mut(j);
            for k in 0..nt {
                if k == i {
                    continue;
                }
                let old = col[k];
                let new = match p.rule {
                    Rule::SelfDecay | Rule::Hebbian => old * (1.0 - p.eta * p.eta_t * (1.0 - self.td[k])),
                    Rule::WinnerDelta => old - p.eta_t * (1.0 - self.td[k]) * delta,
                };
                col[k] = new;
                self.rows[k] += new - old;
                col_change += new - old;
                bound = bound.max(new.abs());
            }
        }
        // Row losers l != j.
        let mut row_change = 0.0;
        {
            let row = self.wt.col_as_slice_mut(i);
            for l in 0..no {
                if l == j {
                    continue;
                }
                let old = row[l];
                let new = match p.rule {
                    Rule::SelfDecay | Rule::Hebbian => old * (1.0 - p.eta * p.eta_o * (1.0 - self.od[l])),
                    Rule::WinnerDelta => old - p.eta_o * (1.0 - self.od[l]) * delta,
                };
                row[l] = new;
                self.cols[l] += new - old;
                row_change += new - old;
                bound = bound.max(new.abs());
            }
            row[j] = wij + delta;
        }
        // Mirror the column into Wt and the row into W.
        for k in 0..nt {
            if k != i {
                self.wt[(j, k)] = self.w[(k, j)];
            }
        }
        for l in 0..no {
            self.w[(i, l)] = self.wt[(l, i)];
        }
        self.cols[j] += col_change + delta;
        self.rows[i] += row_change + delta;
        bound = bound.max((wij + delta).abs());
        if !(bound <= DIVERGENCE_BOUND) {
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
