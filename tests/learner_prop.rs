//! Property tests of the incremental learner and the incremental matching error.
//!
//! The `Learner` keeps row and column sums incrementally (re-summing exactly every
//! `RESUM_INTERVAL` steps) and mirrors W into its transpose; this file checks it against a naive
//! reference that follows the rule text literally, recomputing every sum from scratch at the start
//! of every step, on random event streams, sizes, parameters and rules.

use crossanchor::body::Truth;
use crossanchor::learner::{DIVERGENCE_BOUND, Init, Learner, LearnerParams, RESUM_INTERVAL, Rule};
use crossanchor::metrics::{Matching, Thresholds};
use proptest::prelude::*;
use rand::SeedableRng;
use rand_xoshiro::Xoshiro256PlusPlus;

/// One operation of a stream: a learning step for the event (i, j), or a decay of row i.
#[derive(Debug, Clone, Copy)]
enum Op {
    Step(usize, usize),
    Decay(usize),
}

/// The rule text, literally: every quantity from W at the start of the step.
struct Naive {
    p: LearnerParams,
    w: Vec<Vec<f64>>,
}

impl Naive {
    fn from_learner(l: &Learner) -> Self {
        let w = (0..l.nt()).map(|i| (0..l.no()).map(|j| l.weight(i, j)).collect()).collect();
        Naive { p: *l.params(), w }
    }

    fn nt(&self) -> usize {
        self.w.len()
    }

    fn no(&self) -> usize {
        self.w[0].len()
    }

    fn step(&mut self, i: usize, j: usize) {
        let (nt, no) = (self.nt(), self.no());
        let p = self.p;
        let old = self.w.clone();
        // R_k = sum_l W[k,l], C_l = sum_k W[k,l], from scratch.
        let r: Vec<f64> = (0..nt).map(|k| (0..no).map(|l| old[k][l]).sum()).collect();
        let c: Vec<f64> = (0..no).map(|l| (0..nt).map(|k| old[k][l]).sum()).collect();
        let (td, od): (Vec<f64>, Vec<f64>) = if p.rule == Rule::Hebbian {
            (vec![1.0; nt], vec![1.0; no])
        } else {
            let st2 = p.sigma_t * p.sigma_t;
            let so2 = p.sigma_o * p.sigma_o;
            (
                (0..nt).map(|k| (-(r[k] - old[k][j]) / st2).exp()).collect(),
                (0..no).map(|l| (-(c[l] - old[i][l]) / so2).exp()).collect(),
            )
        };
        let delta = p.eta * (td[i] * od[j] - old[i][j]);
        for k in 0..nt {
            if k == i {
                continue;
            }
            self.w[k][j] = match p.rule {
                Rule::SelfDecay | Rule::Hebbian => old[k][j] * (1.0 - p.eta * p.eta_t * (1.0 - td[k])),
                Rule::WinnerDelta => old[k][j] - p.eta_t * (1.0 - td[k]) * delta,
            };
        }
        for l in 0..no {
            if l == j {
                continue;
            }
            self.w[i][l] = match p.rule {
                Rule::SelfDecay | Rule::Hebbian => old[i][l] * (1.0 - p.eta * p.eta_o * (1.0 - od[l])),
                Rule::WinnerDelta => old[i][l] - p.eta_o * (1.0 - od[l]) * delta,
            };
        }
        self.w[i][j] = old[i][j] + delta;
    }

    fn decay(&mut self, i: usize) {
        let eta = self.p.eta;
        for w in &mut self.w[i] {
            *w -= eta * *w;
        }
    }

    fn apply(&mut self, op: Op) {
        match op {
            Op::Step(i, j) => self.step(i, j),
            Op::Decay(i) => self.decay(i),
        }
    }

    /// Whether every weight is finite and within the divergence bound.
    fn in_bounds(&self) -> bool {
        self.w.iter().flatten().all(|w| w.abs() <= DIVERGENCE_BOUND)
    }
}

fn apply(l: &mut Learner, op: Op) {
    match op {
        Op::Step(i, j) => l.step(i, j),
        Op::Decay(i) => l.decay(i),
    }
}

fn rule() -> impl Strategy<Value = Rule> {
    prop_oneof![Just(Rule::SelfDecay), Just(Rule::WinnerDelta), Just(Rule::Hebbian)]
}

fn params() -> impl Strategy<Value = LearnerParams> {
    let eta = prop_oneof![1 => Just(1.0), 8 => 1e-6..=1.0f64];
    let coef = || prop_oneof![1 => Just(0.0), 1 => Just(3.0), 8 => 0.0..=3.0f64];
    let sigma = || prop_oneof![1 => Just(0.2), 8 => 0.2..=3.0f64];
    let init = prop_oneof![3 => Just(Init::Zero), 1 => (1e-3..=1.0f64).prop_map(Init::Uniform)];
    (rule(), eta, coef(), coef(), sigma(), sigma(), init).prop_map(
        |(rule, eta, eta_t, eta_o, sigma_t, sigma_o, init)| {
            LearnerParams { rule, eta, eta_t, eta_o, sigma_t, sigma_o, init, ..Default::default() }
                .validate()
                .expect("strategy yields valid parameters")
        },
    )
}

/// Stream lengths: mostly short, sometimes past the re-summation interval (several times).
fn stream_len() -> impl Strategy<Value = usize> {
    let r = RESUM_INTERVAL as usize;
    prop_oneof![3 => 0..200usize, 1 => (r + 1)..(3 * r + 100)]
}

fn ops(nt: usize, no: usize, len: usize, decay_weight: u32) -> impl Strategy<Value = Vec<Op>> {
    let op = prop_oneof![
        10 => (0..nt, 0..no).prop_map(|(i, j)| Op::Step(i, j)),
        decay_weight => (0..nt).prop_map(Op::Decay),
    ];
    proptest::collection::vec(op, len)
}

/// A random case: sizes, parameters, an init seed and an operation stream.
fn case() -> impl Strategy<Value = (usize, usize, LearnerParams, u64, Vec<Op>)> {
    (1..=12usize, 1..=12usize, params(), any::<u64>(), stream_len(), 0..4u32)
        .prop_flat_map(|(nt, no, p, seed, len, dw)| (Just(nt), Just(no), Just(p), Just(seed), ops(nt, no, len, dw)))
}

fn new_learner(nt: usize, no: usize, p: LearnerParams, seed: u64) -> Learner {
    Learner::with_init(nt, no, p, &mut Xoshiro256PlusPlus::seed_from_u64(seed))
}

/// Checks the running row and column sums against sums recomputed from the weights, to
/// 1e-12·(1 + |sum| + peak). `peak` is the largest |weight| seen so far in the run: a running sum
/// carries the rounding of every value that passed through it since the last exact re-sum, so once
/// diverging winner-delta weights have been large, a sum that has since cancelled to ~0 is only
/// exact to ~1e-16·peak per update (up to RESUM_INTERVAL updates). For weights that stay within
/// [-1, 1] the bound is the plain 1e-12·(1 + |sum|) up to a factor 2.
fn check_sums(l: &Learner, step: usize, peak: f64) -> Result<(), TestCaseError> {
    for (k, &r) in l.row_sums().iter().enumerate() {
        let want: f64 = l.row(k).iter().sum();
        let tol = 1e-12 * (1.0 + want.abs() + peak);
        prop_assert!(
            (r - want).abs() <= tol,
            "step {step}: row_sums()[{k}] = {r:e}, recomputed {want:e} (peak {peak:e})"
        );
    }
    for (c, &s) in l.col_sums().iter().enumerate() {
        let want: f64 = l.col(c).iter().sum();
        let tol = 1e-12 * (1.0 + want.abs() + peak);
        prop_assert!(
            (s - want).abs() <= tol,
            "step {step}: col_sums()[{c}] = {s:e}, recomputed {want:e} (peak {peak:e})"
        );
    }
    Ok(())
}

/// Tolerance of a weight against the reference: 1e-9, relative for large values, plus a term for
/// the scale of the run. In a winner-delta step the losers move by eta_t (1 - td) delta; the
/// learner's td comes from running sums that carry ~1e-16·peak of rounding (see [`check_sums`]),
/// so a loser whose reference td is exactly 1 (say, a row just zeroed by `decay` with eta = 1) can
/// move by ~eta_t·|delta|·1e-16·peak/sigma² <= ~1e-14·peak². That term is below 1e-13 while the
/// weights stay within [-1, 1] (self-decay, hebbian, early winner-delta), so there the check is
/// 1e-9 absolute.
fn weight_tolerance(want: f64, peak: f64) -> f64 {
    1e-9 * want.abs().max(1.0) + 1e-14 * peak * peak
}

fn peak_of(l: &Learner) -> f64 {
    (0..l.nt()).flat_map(|i| l.row(i).iter().map(|w| w.abs())).fold(0.0, f64::max)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, ..ProptestConfig::default() })]

    /// The incremental learner equals the naive rule text step by step, and its running row and
    /// column sums equal recomputed sums.
    #[test]
    fn learner_equals_naive_reference((nt, no, p, seed, ops) in case()) {
        let mut l = new_learner(nt, no, p, seed);
        let mut naive = Naive::from_learner(&l);
        prop_assert_eq!((l.nt(), l.no()), (nt, no));
        let mut peak = peak_of(&l);
        check_sums(&l, 0, peak)?;
        for (n, &op) in ops.iter().enumerate() {
            apply(&mut l, op);
            naive.apply(op);
            if !naive.in_bounds() {
                // The reference left the sane range: the learner must say it diverged.
                prop_assert!(!l.is_sane(), "step {}: naive weights left ±{DIVERGENCE_BOUND:e} but is_sane() is true", n + 1);
                return Ok(());
            }
            prop_assert!(l.is_sane(), "step {} ({op:?}): is_sane() is false while the naive weights are within bounds", n + 1);
            peak = peak.max(peak_of(&l));
            for i in 0..nt {
                for j in 0..no {
                    let (got, want) = (l.weight(i, j), naive.w[i][j]);
                    let tol = weight_tolerance(want, peak);
                    prop_assert!(
                        (got - want).abs() <= tol,
                        "step {} ({:?}, rule {}): w[{},{}] = {:e}, naive {:e} (peak {:e})", n + 1, op, p.rule.name(), i, j, got, want, peak
                    );
                    // Row and column views mirror W.
                    prop_assert_eq!(l.row(i)[j].to_bits(), got.to_bits());
                    prop_assert_eq!(l.col(j)[i].to_bits(), got.to_bits());
                }
            }
            check_sums(&l, n + 1, peak)?;
        }
    }

    /// The matching error kept incrementally around each step always equals a full recount, and
    /// each true pair's binding trial is the first trial its weight reached `matched`.
    #[test]
    fn matching_error_equals_count_all(
        (nt, no, p, seed, ops) in case(),
        truth_bits in proptest::collection::vec(prop_oneof![2 => Just(false), 1 => Just(true)], 144),
        th in prop_oneof![
            3 => Just(Thresholds::default()),
            1 => (0.0..0.5f64, 0.5..1.0f64).prop_map(|(wrong, matched)| Thresholds { wrong, matched }),
        ],
    ) {
        let mut l = new_learner(nt, no, p, seed);
        let pairs: Vec<(usize, usize)> =
            (0..nt).flat_map(|i| (0..no).map(move |j| (i, j))).filter(|&(i, j)| truth_bits[i * 12 + j]).collect();
        let truth = Truth::from_pairs(nt, no, pairs.iter().copied());
        let mut m = Matching::new(truth.clone(), th, &l);
        prop_assert_eq!(m.errors(), m.count_all(&l));
        // Reference binding trials, in the order of truth.pairs().
        let mut binding: Vec<Option<u64>> =
            truth.pairs().iter().map(|&(i, j)| (l.weight(i, j) >= th.matched).then_some(0)).collect();
        prop_assert_eq!(m.binding_trials(), &binding[..]);
        for (n, &op) in ops.iter().enumerate() {
            let trial = n as u64 + 1;
            match op {
                Op::Step(i, j) => {
                    m.before(&l, i, Some(j));
                    l.step(i, j);
                    m.after(&l, i, Some(j), trial);
                }
                Op::Decay(i) => {
                    m.before(&l, i, None);
                    l.decay(i);
                    m.after(&l, i, None, trial);
                }
            }
            prop_assert_eq!(m.errors(), m.count_all(&l), "after step {} ({:?})", trial, op);
            for (b, &(i, j)) in binding.iter_mut().zip(&truth.pairs()) {
                if b.is_none() && l.weight(i, j) >= th.matched {
                    *b = Some(trial);
                }
            }
            prop_assert_eq!(m.binding_trials(), &binding[..], "binding trials after step {}", trial);
            if !l.is_sane() {
                // Runs stop at divergence; the invariant held up to here.
                break;
            }
        }
    }
}

/// A fixed long stream under the paper's parameters crosses the re-summation interval several
/// times and still matches the reference tightly (a deterministic companion to the proptest).
#[test]
fn long_stream_crosses_resum_interval() {
    let p = LearnerParams { eta_t: 2.0, eta_o: 2.0, sigma_t: 0.5, sigma_o: 0.5, ..Default::default() };
    let (nt, no) = (10, 10);
    let mut l = Learner::new(nt, no, p);
    let mut naive = Naive::from_learner(&l);
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(42);
    use rand::RngExt;
    let steps = 5 * RESUM_INTERVAL as usize + 17;
    for n in 0..steps {
        let i = rng.random_range(0..nt);
        let j = (i + rng.random_range(0..2usize)).min(no - 1);
        let op = if rng.random_range(0..10) == 0 { Op::Decay(i) } else { Op::Step(i, j) };
        apply(&mut l, op);
        naive.apply(op);
        for a in 0..nt {
            for b in 0..no {
                assert!((l.weight(a, b) - naive.w[a][b]).abs() <= 1e-9, "step {}: w[{a},{b}]", n + 1);
            }
        }
        check_sums(&l, n + 1, 1.0).unwrap();
    }
    assert!(l.is_sane());
}
