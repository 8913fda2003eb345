//! Property tests of the incremental learner and the incremental matching error.
//!
//! The `Learner` keeps row and column sums incrementally (re-summing exactly every
//! `RESUM_INTERVAL` steps), mirrors W into its transpose and evaluates the anchoring rates with its
//! own exp; this file checks it against a naive reference that follows the rule text literally
//! (plain `Vec<Vec<f64>>`, every row and column sum recomputed from scratch at the start of every
//! step, `f64::exp`) on random event streams, sizes, parameters and all three rules, with
//! interleaved `decay` calls.
//!
//! Two comparisons:
//! * per step, over the whole parameter range: before every operation the reference takes the
//!   learner's current weights, so each step is checked against the rule text on its own (the
//!   running sums, re-summation and mirroring still carry over from step to step);
//! * whole trajectories, reference and learner each on their own from the start, for self-decay and
//!   hebbian in the bounded regime (eta <= 0.5, eta_t, eta_o <= 2, sigma >= 0.5). Outside it (and
//!   for winner-delta) the map is chaotic or runs away, and any two correct implementations whose
//!   sums round differently drift apart by far more than 1e-9 within a few hundred steps, so only
//!   the per-step comparison is meaningful there.

use crossanchor::body::{EventTable, Truth};
use crossanchor::learner::{DIVERGENCE_BOUND, Init, Learner, LearnerParams, RESUM_INTERVAL, Rule};
use crossanchor::metrics::{Matching, Thresholds};
use crossanchor::simd::Isa;
use crossanchor::support::Support;
use proptest::prelude::*;
use rand::{RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use std::sync::Arc;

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
        Naive { p: *l.params(), w: weights(l) }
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
        for k in (0..nt).filter(|&k| k != i) {
            self.w[k][j] = match p.rule {
                Rule::SelfDecay | Rule::Hebbian => old[k][j] * (1.0 - p.eta * p.eta_t * (1.0 - td[k])),
                Rule::WinnerDelta => old[k][j] - p.eta_t * (1.0 - td[k]) * delta,
            };
        }
        for l in (0..no).filter(|&l| l != j) {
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

fn weights(l: &Learner) -> Vec<Vec<f64>> {
    (0..l.nt()).map(|i| (0..l.no()).map(|j| l.weight(i, j)).collect()).collect()
}

fn apply(l: &mut Learner, op: Op) {
    match op {
        Op::Step(i, j) => l.step(i, j),
        Op::Decay(i) => l.decay(i),
    }
}

fn peak_of(l: &Learner) -> f64 {
    (0..l.nt()).map(|i| l.row(i).iter().fold(0.0, |m: f64, w| m.max(w.abs()))).fold(0.0, f64::max)
}

/// Checks the running row and column sums against sums recomputed from the weights, to
/// 1e-12·(1 + |sum| + peak). `peak` is the largest |weight| seen so far in the run: a running sum
/// carries the rounding of every value that passed through it since the last exact re-sum, so once
/// runaway weights have been large, a sum that has since cancelled (say, a row zeroed by `decay`
/// with eta = 1) is only exact to ~1e-16·peak per update. While the weights stay within [-1, 1] the
/// bound is 1e-12·(1 + |sum|) up to a factor 2.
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

/// Compares every weight with the reference (`tol(want)` each) and checks that the row and column
/// views mirror W bit for bit.
fn check_weights(l: &Learner, naive: &Naive, what: &str, tol: impl Fn(f64) -> f64) -> Result<(), TestCaseError> {
    for i in 0..l.nt() {
        for j in 0..l.no() {
            let (got, want) = (l.weight(i, j), naive.w[i][j]);
            prop_assert!((got - want).abs() <= tol(want), "{what}: w[{i},{j}] = {got:e}, reference {want:e}");
            prop_assert_eq!(l.row(i)[j].to_bits(), got.to_bits(), "{}: row({})[{}] differs from W", what, i, j);
            prop_assert_eq!(l.col(j)[i].to_bits(), got.to_bits(), "{}: col({})[{}] differs from W", what, j, i);
        }
    }
    Ok(())
}

fn rule() -> impl Strategy<Value = Rule> {
    prop_oneof![Just(Rule::SelfDecay), Just(Rule::WinnerDelta), Just(Rule::Hebbian)]
}

fn init() -> impl Strategy<Value = Init> {
    prop_oneof![3 => Just(Init::Zero), 1 => (1e-3..=1.0f64).prop_map(Init::Uniform)]
}

/// Parameters over the whole valid range: eta in (0, 1], eta_t, eta_o in [0, 3], sigma in
/// [0.2, 3], with the edges drawn on purpose now and then.
fn params() -> impl Strategy<Value = LearnerParams> {
    let eta = prop_oneof![1 => Just(1.0), 8 => 1e-6..=1.0f64];
    let coef = || prop_oneof![1 => Just(0.0), 1 => Just(3.0), 8 => 0.0..=3.0f64];
    let sigma = || prop_oneof![1 => Just(0.2), 8 => 0.2..=3.0f64];
    (rule(), eta, coef(), coef(), sigma(), sigma(), init()).prop_map(
        |(rule, eta, eta_t, eta_o, sigma_t, sigma_o, init)| {
            LearnerParams { rule, eta, eta_t, eta_o, sigma_t, sigma_o, init, ..Default::default() }
                .validate()
                .expect("strategy yields valid parameters")
        },
    )
}

/// Self-decay or hebbian in the bounded regime, where whole trajectories are comparable.
fn bounded_params() -> impl Strategy<Value = LearnerParams> {
    let rule = prop_oneof![3 => Just(Rule::SelfDecay), 1 => Just(Rule::Hebbian)];
    (rule, 1e-6..=0.5f64, 0.0..=2.0f64, 0.0..=2.0f64, 0.5..=3.0f64, 0.5..=3.0f64, init()).prop_map(
        |(rule, eta, eta_t, eta_o, sigma_t, sigma_o, init)| {
            LearnerParams { rule, eta, eta_t, eta_o, sigma_t, sigma_o, init, ..Default::default() }
                .validate()
                .expect("strategy yields valid parameters")
        },
    )
}

/// Stream lengths: mostly short, sometimes past the re-summation interval (up to three times).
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

/// A random case: sizes (1..12 x 1..12), parameters, an init seed and an operation stream.
fn case_with(
    params: impl Strategy<Value = LearnerParams>,
) -> impl Strategy<Value = (usize, usize, LearnerParams, u64, Vec<Op>)> {
    (1..=12usize, 1..=12usize, params, any::<u64>(), stream_len(), 0..4u32)
        .prop_flat_map(|(nt, no, p, seed, len, dw)| (Just(nt), Just(no), Just(p), Just(seed), ops(nt, no, len, dw)))
}

fn rng_seed() -> proptest::test_runner::RngSeed {
    let seed = std::env::var("PROPTEST_RNG_SEED").ok().and_then(|s| s.parse().ok()).unwrap_or(2004);
    proptest::test_runner::RngSeed::Fixed(seed)
}

fn cases(default: u32) -> u32 {
    std::env::var("PROPTEST_CASES").ok().and_then(|v| v.parse().ok()).unwrap_or(default)
}

fn new_learner(nt: usize, no: usize, p: LearnerParams, seed: u64) -> Learner {
    Learner::with_init(nt, no, p, &mut Xoshiro256PlusPlus::seed_from_u64(seed))
}

/// Runs a stream through the learner and the reference, re-basing the reference on the learner's
/// weights before every operation. Weights must agree to 1e-9 (relative above 1) plus 1e-13·peak²,
/// where peak is the largest |weight| of the run so far. That second term is below 1e-13 while the
/// weights stay within [-1, 1] and only matters for runaway weights: the learner's running sums then
/// carry ~1e-16·peak of rounding per update since the last re-sum, which reaches a loser through
/// (1 - rate)·delta with |delta| up to ~peak and d(rate)/d(sum) = rate/sigma² (sigma² >= 0.04); a
/// loser next to a winner of 1.5e4 was seen off by 1e-6 that way. When the reference step leaves
/// ±DIVERGENCE_BOUND, the learner must report `is_sane() == false`.
fn per_step(nt: usize, no: usize, p: LearnerParams, seed: u64, ops: &[Op]) -> Result<(), TestCaseError> {
    let mut l = new_learner(nt, no, p, seed);
    prop_assert_eq!((l.nt(), l.no()), (nt, no));
    let mut peak = peak_of(&l);
    check_sums(&l, 0, peak)?;
    for (n, &op) in ops.iter().enumerate() {
        let mut naive = Naive::from_learner(&l);
        apply(&mut l, op);
        naive.apply(op);
        if !naive.in_bounds() {
            prop_assert!(
                !l.is_sane(),
                "step {} ({op:?}): the rule text leaves ±{DIVERGENCE_BOUND:e} but is_sane()",
                n + 1
            );
            return Ok(());
        }
        prop_assert!(l.is_sane(), "step {} ({op:?}): is_sane() is false while the rule text stays in bounds", n + 1);
        peak = peak.max(peak_of(&l));
        let what = format!("step {} ({op:?}, rule {}, peak {peak:e})", n + 1, p.rule.name());
        check_weights(&l, &naive, &what, |want| 1e-9 * want.abs().max(1.0) + 1e-13 * peak * peak)?;
        check_sums(&l, n + 1, peak)?;
    }
    Ok(())
}

/// The truth of `truth_bits` (bit i * 12 + j: (i, j) is true) and an event table whose support
/// is the pairs the stream steps at, less one of them (picked by `drop`) where given.
fn stream_table(nt: usize, no: usize, ops: &[Op], truth_bits: &[bool], drop: Option<u64>) -> (Truth, EventTable) {
    let truth = Truth::from_pairs(
        nt,
        no,
        (0..nt).flat_map(|i| (0..no).map(move |j| (i, j))).filter(|&(i, j)| truth_bits[i * 12 + j]),
    );
    let mut pairs: Vec<(usize, usize)> = ops
        .iter()
        .filter_map(|op| match *op {
            Op::Step(i, j) => Some((i, j)),
            _ => None,
        })
        .collect();
    pairs.sort_unstable();
    pairs.dedup();
    if let Some(seed) = drop.filter(|_| pairs.len() > 1) {
        pairs.remove(seed as usize % pairs.len());
    }
    let p = (0..nt * no).map(|k| if pairs.binary_search(&(k / no, k % no)).is_ok() { 1.0 } else { 0.0 }).collect();
    (truth, EventTable { nt, no, p, p_none: vec![0.0; nt] })
}

/// The matching error by its definition, entry by entry.
fn naive_count(l: &Learner, truth: &Truth, th: Thresholds) -> u64 {
    let mut e = 0;
    for i in 0..l.nt() {
        for j in 0..l.no() {
            // Mismatched unless the weight reaches its level; NaN is always mismatched.
            let w = l.weight(i, j);
            let fine = if truth.is_true(i, j) { w >= th.matched } else { w <= th.wrong };
            e += (!fine) as u64;
        }
    }
    e
}

proptest! {
    // 1024 cases by default; PROPTEST_CASES overrides it (for longer soak runs). A fixed seed
    // keeps CI reproducible; PROPTEST_RNG_SEED picks another one.
    #![proptest_config(ProptestConfig {
        cases: cases(1024),
        rng_seed: rng_seed(),
        failure_persistence: None,
        ..ProptestConfig::default()
    })]

    /// Every step of the incremental learner is the rule text applied to the weights it stands on,
    /// over the whole parameter range and all three rules; the running row and column sums equal
    /// recomputed sums; divergence is reported exactly when the rule text leaves the bound.
    #[test]
    fn every_step_equals_rule_text((nt, no, p, seed, ops) in case_with(params())) {
        per_step(nt, no, p, seed, &ops)?;
    }

    /// Whole trajectories: learner and reference each run the stream from the same initial weights
    /// and stay within 1e-9 of each other over streams past the re-summation interval.
    #[test]
    fn trajectory_equals_naive_reference((nt, no, p, seed, ops) in case_with(bounded_params())) {
        let mut l = new_learner(nt, no, p, seed);
        let mut naive = Naive::from_learner(&l);
        for (n, &op) in ops.iter().enumerate() {
            apply(&mut l, op);
            naive.apply(op);
            prop_assert!(naive.in_bounds() && l.is_sane(), "step {}: the bounded regime left the bound", n + 1);
            let what = format!("step {} ({op:?}, rule {})", n + 1, p.rule.name());
            check_weights(&l, &naive, &what, |want| 1e-9 * want.abs().max(1.0))?;
            check_sums(&l, n + 1, 1.0)?;
        }
    }

    /// Skipping zero losers (self-decay with eta eta_t, eta eta_o <= 1) changes no bit, whether
    /// the step visits the marked blocks or each line's window of a support: a learner with the
    /// skips and one without them stay identical in every weight and sum, and count the same
    /// change of the matching error, for every rule and parameter (the skips act only where they
    /// are exact). Half the streams keep to a band (at most three columns a row, so the support's
    /// windows are one block); the support holds the stream's pairs, or all but one (then a step
    /// lands outside it and the learner must fall back to the marked blocks). A third learner,
    /// the first's twin on another instruction set (baseline, AVX2 or AVX-512, where the processor
    /// has it; `set_isa` fails exactly where it has not), stays identical too.
    #[test]
    fn zero_skip_changes_no_bit(
        (nt, no, p, seed, ops) in case_with(params()),
        band in prop_oneof![Just(None), (0..3usize).prop_map(Some)],
        drop_one in any::<bool>(),
        truth_bits in proptest::collection::vec(prop_oneof![2 => Just(false), 1 => Just(true)], 144),
        th in (0.0..0.5f64, 0.5..1.0f64).prop_map(|(wrong, matched)| Thresholds { wrong, matched }),
        isa in prop_oneof![Just(Isa::Baseline), Just(Isa::Avx2), Just(Isa::Avx512)],
    ) {
        let ops: Vec<Op> = ops
            .into_iter()
            .map(|op| match (op, band) {
                (Op::Step(i, j), Some(w)) => Op::Step(i, (i + j % (w + 1)) % no),
                (op, _) => op,
            })
            .collect();
        let (truth, table) = stream_table(nt, no, &ops, &truth_bits, drop_one.then_some(seed));
        let mut a = new_learner(nt, no, p, seed);
        let mut b = a.clone();
        b.set_zero_skip(false);
        a.set_support(Arc::new(Support::new(&table, &truth)));
        a.set_watch(th.wrong, th.matched, &truth);
        b.set_watch(th.wrong, th.matched, &truth);
        let mut c = a.clone();
        prop_assert_eq!(c.set_isa(isa).is_ok(), isa.available(), "set_isa({})", isa.name());
        let bits = |l: &Learner| -> Vec<u64> {
            let w = (0..nt).flat_map(|i| l.row(i).to_vec());
            w.chain(l.row_sums().iter().copied()).chain(l.col_sums().iter().copied()).map(f64::to_bits).collect()
        };
        let counts = |l: &Learner| l.last_step().map(|s| (s.i, s.j, s.change(), s.crossed));
        for (n, &op) in ops.iter().enumerate() {
            apply(&mut a, op);
            apply(&mut b, op);
            apply(&mut c, op);
            prop_assert_eq!(bits(&a), bits(&b), "step {} ({:?}): skipping zeros changed a bit", n + 1, op);
            prop_assert_eq!(counts(&a), counts(&b), "step {} ({:?})", n + 1, op);
            prop_assert_eq!(bits(&a), bits(&c), "step {} ({:?}): the {} kernels changed a bit", n + 1, op, c.isa().name());
            prop_assert_eq!(counts(&a), counts(&c), "step {} ({:?}), {} kernels", n + 1, op, c.isa().name());
        }
    }

    /// `Learner::step_pair` (two learners' steps side by side) leaves both learners exactly as
    /// two plain steps do, in every weight, sum and count: on the same support's windows (the
    /// side-by-side kernel), or with one learner pushed off its support (each alone).
    #[test]
    fn step_pair_equals_two_steps(
        (nt, no, p, seed, ops) in case_with(bounded_params()),
        shift in 1..50usize,
        drop_one in any::<bool>(),
        truth_bits in proptest::collection::vec(prop_oneof![2 => Just(false), 1 => Just(true)], 144),
    ) {
        let other: Vec<Op> = (0..ops.len()).map(|n| ops[(n + shift) % ops.len()]).collect();
        let (truth, table) = stream_table(nt, no, &ops, &truth_bits, drop_one.then_some(seed));
        let support = Arc::new(Support::new(&table, &truth));
        let setup = |seed: u64| {
            let mut l = new_learner(nt, no, p, seed);
            l.set_support(support.clone());
            l.set_watch(0.1, 0.8, &truth);
            l
        };
        let (mut a, mut b) = (setup(seed), setup(seed ^ 1));
        let (mut a2, mut b2) = (a.clone(), b.clone());
        // Every weight's and sum's bits, and the last step's counts.
        let state = |l: &Learner| {
            let w = (0..nt).flat_map(|i| l.row(i).to_vec());
            let bits = w.chain(l.row_sums().iter().copied()).chain(l.col_sums().iter().copied()).map(f64::to_bits);
            (bits.collect::<Vec<u64>>(), l.last_step())
        };
        for (n, (&x, &y)) in ops.iter().zip(&other).enumerate() {
            match (x, y) {
                (Op::Step(i, j), Op::Step(k, l)) => Learner::step_pair(&mut a, (i, j), &mut b, (k, l)),
                _ => {
                    apply(&mut a, x);
                    apply(&mut b, y);
                }
            }
            apply(&mut a2, x);
            apply(&mut b2, y);
            prop_assert_eq!(state(&a), state(&a2), "step {} ({:?} beside {:?}): the first learner differs", n + 1, x, y);
            prop_assert_eq!(state(&b), state(&b2), "step {} ({:?} beside {:?}): the second learner differs", n + 1, x, y);
        }
    }

    /// A reset learner (the runner reuses learners between runs) is a new one: after any stream,
    /// even one that diverged, `reset` with other parameters, given the same support and watch,
    /// or `restart`, which keeps them, steps to the same bits and counts as `Learner::new`.
    #[test]
    fn reset_learner_equals_new(
        (nt, no, p, seed, ops) in case_with(params()),
        p2 in bounded_params(),
        restart in any::<bool>(),
        truth_bits in proptest::collection::vec(prop_oneof![2 => Just(false), 1 => Just(true)], 144),
    ) {
        let (truth, table) = stream_table(nt, no, &ops, &truth_bits, None);
        let support = Arc::new(Support::new(&table, &truth));
        let setup = |l: &mut Learner| {
            l.set_support(support.clone());
            l.set_watch(0.1, 0.8, &truth);
        };
        let mut used = new_learner(nt, no, p, seed);
        setup(&mut used);
        ops.iter().for_each(|&op| apply(&mut used, op));
        let p2 = LearnerParams { init: Init::Zero, ..p2 };
        if restart {
            used.restart(p2);
            prop_assert!(used.has_support(Some(&support)));
        } else {
            used.reset(p2);
            prop_assert!(used.has_support(None) && used.watch().is_none());
            setup(&mut used);
        }
        let mut fresh = Learner::new(nt, no, p2);
        setup(&mut fresh);
        let state = |l: &Learner| {
            let w = (0..nt).flat_map(|i| l.row(i).to_vec()).chain((0..no).flat_map(|j| l.col(j).to_vec()));
            let bits = w.chain(l.row_sums().iter().copied()).chain(l.col_sums().iter().copied()).map(f64::to_bits);
            (bits.collect::<Vec<u64>>(), l.last_step(), l.is_sane(), l.uses_support(), *l.params())
        };
        prop_assert_eq!(state(&used), state(&fresh), "right after the reset");
        for (n, &op) in ops.iter().enumerate() {
            apply(&mut used, op);
            apply(&mut fresh, op);
            prop_assert_eq!(state(&used), state(&fresh), "step {} ({:?}) after the reset", n + 1, op);
        }
    }

    /// The matching error kept incrementally around each step always equals a full recount, and
    /// each true pair's binding trial is the first trial its weight reached `matched`.
    #[test]
    fn matching_error_equals_count_all(
        (nt, no, p, seed, ops) in case_with(params()),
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
        // Half the cases use the step's own counts, half the full rescans.
        if seed % 2 == 0 {
            m.attach(&mut l);
        }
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
            prop_assert_eq!(m.count_all(&l), naive_count(&l, &truth, th), "count_all after step {}", trial);
            for (b, &(i, j)) in binding.iter_mut().zip(truth.pairs()) {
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

/// A fixed long stream under the paper's parameters (near-diagonal events, some decays) crosses the
/// re-summation interval five times and stays within 1e-9 of the reference trajectory.
#[test]
fn long_stream_crosses_resum_interval() {
    let p = LearnerParams { eta_t: 2.0, eta_o: 2.0, sigma_t: 0.5, sigma_o: 0.5, ..Default::default() };
    let (nt, no) = (10, 10);
    let mut l = Learner::new(nt, no, p);
    let mut naive = Naive::from_learner(&l);
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(42);
    let steps = 5 * RESUM_INTERVAL as usize + 17;
    for n in 0..steps {
        let i = rng.random_range(0..nt);
        let j = (i + rng.random_range(0..2usize)).min(no - 1);
        let op = if rng.random_range(0..10) == 0 { Op::Decay(i) } else { Op::Step(i, j) };
        apply(&mut l, op);
        naive.apply(op);
        check_weights(&l, &naive, &format!("step {}", n + 1), |_| 1e-9).unwrap();
        check_sums(&l, n + 1, 1.0).unwrap();
    }
    assert!(l.is_sane());
    // The paper's parameters learn the diagonal from these events.
    for i in 0..nt {
        assert!(l.weight(i, i) > 0.5, "w[{i},{i}] = {}", l.weight(i, i));
    }
}

/// A rate whose exponent underflows must act as exp does: as (nearly) 0. Found by
/// `every_step_equals_rule_text`: at the last step below, td of the winner's row is
/// exp(-(R_2 - W[2,4]) / sigma_t²) with an exponent below -745, i.e. 0, so delta = 0 and nothing
/// moves; a loser in the same column has td ~ 7e302, so a winner delta of even 1e-308 (what
/// exp(-708) would give) moves that loser by ~2e-5.
#[test]
fn underflowing_rate_is_zero() {
    let p = LearnerParams {
        rule: Rule::WinnerDelta,
        eta: 0.4437189709265264,
        eta_t: 1.8154560114510325,
        eta_o: 0.9789472909760213,
        sigma_t: 0.39388133387045576,
        sigma_o: 0.8498585397576197,
        ..Default::default()
    };
    let events = [(0, 2), (2, 2), (0, 3), (2, 7), (0, 7), (0, 3), (1, 6), (0, 2), (2, 4)];
    let mut l = Learner::new(3, 8, p);
    for (n, &(i, j)) in events.iter().enumerate() {
        let mut naive = Naive::from_learner(&l);
        l.step(i, j);
        naive.step(i, j);
        assert!(naive.in_bounds() && l.is_sane());
        check_weights(&l, &naive, &format!("step {} ({i}, {j})", n + 1), |want| 1e-9 * want.abs().max(1.0)).unwrap();
    }
}

/// Asking for kernels this processor cannot run is an error naming them, and the learner keeps
/// its own; every instruction set it can run is taken.
#[test]
fn set_isa_refuses_what_the_processor_lacks() {
    let mut l = Learner::new(10, 10, LearnerParams::default());
    let native = l.isa();
    for isa in Isa::ALL {
        match l.set_isa(isa) {
            Ok(()) => assert!(isa.available() && l.isa() == isa, "{}", isa.name()),
            Err(e) => {
                assert!(!isa.available(), "{}: {e}", isa.name());
                assert_eq!(l.isa(), native, "a refused set_isa keeps the kernels");
                assert!(e.to_string().contains(&format!("cannot run the {} kernels", isa.name())), "{e}");
            }
        }
        l.set_isa(native).unwrap();
        assert_eq!(l.isa(), native);
    }
    assert!(Isa::Baseline.available(), "every processor runs the baseline kernels");
}
