//! The runner: it owns the trial loop of one seeded run, applies one learning step per event,
//! keeps the metrics, calls observers (curves, snapshots) at their trials, and ends with an
//! explicit termination reason.

use crate::body::Truth;
use crate::learner::{Learner, LearnerParams, NoOcclusion};
use crate::metrics::{Matching, Thresholds, mapping_accuracy};
use crate::sampler::EventSource;
use rand::SeedableRng;
use rand_xoshiro::Xoshiro256PlusPlus;

/// The documented seed hash: SplitMix64's finaliser, applied as
/// `seed = mix(mix(mix(spec_seed) ^ point) ^ replicate)`.
pub fn mix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// A run's seed from the spec seed, the grid point index and the replicate.
pub fn run_seed(spec_seed: u64, point: u64, replicate: u64) -> u64 {
    mix(mix(mix(spec_seed) ^ point) ^ replicate)
}

/// The event stream's RNG of a run.
pub fn event_rng(seed: u64) -> Xoshiro256PlusPlus {
    Xoshiro256PlusPlus::seed_from_u64(seed)
}

/// The initial-weight RNG of a run: its own stream, so `init` never shifts the events.
pub fn init_rng(seed: u64) -> Xoshiro256PlusPlus {
    Xoshiro256PlusPlus::seed_from_u64(mix(seed ^ 0x1417_1A11_5EED_0001))
}

/// What a run does: its length and its stopping rule.
#[derive(Debug, Clone, PartialEq)]
pub struct RunPlan {
    pub trials: u64,
    /// Stop once the error has stayed 0 for this many trials.
    pub early_stop: Option<u64>,
    pub thresholds: Thresholds,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Status {
    Converged,
    NotConverged,
    Diverged,
}

impl Status {
    pub fn name(self) -> &'static str {
        match self {
            Status::Converged => "converged",
            Status::NotConverged => "not_converged",
            Status::Diverged => "diverged",
        }
    }
}

/// Why the loop ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Termination {
    /// All planned trials ran.
    TrialsDone,
    /// The error stayed 0 for `early_stop` trials; the run stopped at this trial.
    EarlyStop(u64),
    /// The weights became non-finite or left the sane bound at this trial.
    Diverged(u64),
}

/// A run's result.
#[derive(Debug, Clone, PartialEq)]
pub struct Outcome {
    pub status: Status,
    pub termination: Termination,
    /// Trials simulated.
    pub trials: u64,
    /// Learning steps applied (events, plus decays under `no_occlusion = "decay"`).
    pub events: u64,
    pub final_errors: Option<u64>,
    pub first_zero_trial: Option<u64>,
    pub settle_trial: Option<u64>,
    pub mapping_accuracy: Option<f64>,
    /// Binding trial of each true pair `(i, j, trial)`.
    pub bindings: Vec<(usize, usize, Option<u64>)>,
}

/// The run's state as observers see it.
pub struct State<'a> {
    pub learner: &'a Learner,
    pub matching: &'a Matching,
}

/// A side effect of a run with its own schedule (a curve, snapshots, ...). The runner calls
/// `observe` for every trial `next_due` names, with the state after that trial.
pub trait Observer {
    fn next_due(&self) -> Option<u64>;
    fn observe(&mut self, trial: u64, state: &State);
}

/// Records the matching error every `every` trials (trial 0 included) and at the last trial.
#[derive(Debug, Clone)]
pub struct CurveObserver {
    every: u64,
    last: u64,
    next: Option<u64>,
    pub points: Vec<(u64, u64)>,
}

impl CurveObserver {
    pub fn new(every: u64, trials: u64) -> Self {
        // Room for every point of a run (up to a bound), so that a run does not regrow it.
        let points = Vec::with_capacity((trials / every.max(1) + 2).min(4096) as usize);
        Self { every: every.max(1), last: trials, next: Some(0), points }
    }
}

impl Observer for CurveObserver {
    fn next_due(&self) -> Option<u64> {
        self.next
    }
    fn observe(&mut self, trial: u64, state: &State) {
        self.points.push((trial, state.matching.errors()));
        let n = trial + self.every - trial % self.every;
        self.next = if trial >= self.last { None } else { Some(n.min(self.last)) };
    }
}

/// Copies W at a list of trials.
#[derive(Debug, Clone)]
pub struct SnapshotObserver {
    trials: Vec<u64>,
    k: usize,
    pub snapshots: Vec<(u64, faer::Mat<f64>)>,
}

impl SnapshotObserver {
    pub fn new(mut trials: Vec<u64>) -> Self {
        trials.sort_unstable();
        trials.dedup();
        Self { trials, k: 0, snapshots: Vec::new() }
    }
}

impl Observer for SnapshotObserver {
    fn next_due(&self) -> Option<u64> {
        self.trials.get(self.k).copied()
    }
    fn observe(&mut self, trial: u64, state: &State) {
        self.snapshots.push((trial, state.learner.weights().clone()));
        self.k += 1;
    }
}

fn flush(observers: &mut [&mut dyn Observer], upto: u64, state: &State) {
    for o in observers.iter_mut() {
        while let Some(t) = o.next_due() {
            if t > upto {
                break;
            }
            o.observe(t, state);
        }
    }
}

fn next_due(observers: &[&mut dyn Observer]) -> u64 {
    observers.iter().filter_map(|o| o.next_due()).min().unwrap_or(u64::MAX)
}

/// Tracks when the error reached 0 and whether it stayed there.
struct ZeroTracker {
    first: Option<u64>,
    since: Option<u64>,
}

impl ZeroTracker {
    fn update(&mut self, errors: u64, trial: u64) {
        if errors == 0 {
            self.first.get_or_insert(trial);
            self.since.get_or_insert(trial);
        } else {
            self.since = None;
        }
    }
}

/// Runs one seeded exploration of `plan.trials` trials.
pub fn run(
    source: &EventSource,
    truth: &Truth,
    params: LearnerParams,
    plan: &RunPlan,
    seed: u64,
    observers: &mut [&mut dyn Observer],
) -> Outcome {
    let (nt, no) = (truth.nt, truth.no);
    let mut learner = Learner::with_init(nt, no, params, &mut init_rng(seed));
    if let EventSource::Table(s) = source {
        learner.set_support(s.support().clone());
    }
    let mut matching = Matching::new(truth.clone(), plan.thresholds, &learner);
    // The step counts the mismatched connections as it updates them.
    matching.attach(&mut learner);
    let mut rng = event_rng(seed);
    let mut zero = ZeroTracker { first: None, since: None };
    zero.update(matching.errors(), 0);
    let mut events = 0u64;
    let per_trial = params.no_occlusion == NoOcclusion::Decay || matches!(source, EventSource::Direct(_));
    let mut t = 0u64;
    // The earliest trial an observer waits for.
    let mut due = next_due(observers);
    let termination = loop {
        // The trial of the next learning step, and the step itself.
        let (next, step) = if per_trial {
            let tr = source.trial(&mut rng);
            (t + 1, Some(tr))
        } else {
            let EventSource::Table(s) = source else { unreachable!() };
            match s.next_gap(&mut rng) {
                Some(g) => {
                    let next = t.saturating_add(g);
                    if next > plan.trials {
                        (next, None)
                    } else {
                        let (i, j) = s.event(&mut rng);
                        (next, Some(crate::sampler::Trial { t: i as u32, o: Some(j as u32) }))
                    }
                }
                None => (u64::MAX, None),
            }
        };
        if let (Some(stop), Some(z)) = (plan.early_stop, zero.since) {
            let at = z.saturating_add(stop);
            if at < next.min(plan.trials.saturating_add(1)) && at <= plan.trials {
                flush(observers, at, &State { learner: &learner, matching: &matching });
                break Termination::EarlyStop(at);
            }
        }
        if next > plan.trials {
            break Termination::TrialsDone;
        }
        if next > due {
            flush(observers, next - 1, &State { learner: &learner, matching: &matching });
            due = next_due(observers);
        }
        t = next;
        let Some(tr) = step else { unreachable!() };
        let i = tr.t as usize;
        match tr.o {
            Some(j) => {
                let j = j as usize;
                matching.before(&learner, i, Some(j));
                learner.step(i, j);
                if !learner.is_sane() {
                    break Termination::Diverged(t);
                }
                matching.after(&learner, i, Some(j), t);
            }
            None if params.no_occlusion == NoOcclusion::Decay => {
                matching.before(&learner, i, None);
                learner.decay(i);
                matching.after(&learner, i, None, t);
            }
            None => {}
        }
        if tr.o.is_some() || params.no_occlusion == NoOcclusion::Decay {
            events += 1;
        }
        zero.update(matching.errors(), t);
    };
    let state = State { learner: &learner, matching: &matching };
    let bindings = |m: &Matching| truth.pairs().iter().zip(m.binding_trials()).map(|(&(i, j), b)| (i, j, *b)).collect();
    match termination {
        Termination::Diverged(at) => Outcome {
            status: crate::run::Status::Diverged,
            termination,
            trials: at,
            events,
            final_errors: None,
            first_zero_trial: zero.first,
            settle_trial: None,
            mapping_accuracy: None,
            bindings: bindings(&matching),
        },
        _ => {
            // An early-stopped run is taken to stay converged: observers see its final state
            // up to the planned length.
            flush(observers, plan.trials, &state);
            let errors = matching.errors();
            let trials = match termination {
                Termination::EarlyStop(at) => at,
                _ => plan.trials,
            };
            Outcome {
                status: if errors == 0 { Status::Converged } else { Status::NotConverged },
                termination,
                trials,
                events,
                final_errors: Some(errors),
                first_zero_trial: zero.first,
                settle_trial: if errors == 0 { zero.since } else { None },
                mapping_accuracy: Some(mapping_accuracy(&learner, truth)),
                bindings: bindings(&matching),
            }
        }
    }
}

/// Runs one seeded exploration and also returns the final learner.
pub fn run_with_learner(
    source: &EventSource,
    truth: &Truth,
    params: LearnerParams,
    plan: &RunPlan,
    seed: u64,
) -> (Outcome, Learner) {
    struct Last(Option<Learner>, u64);
    impl Observer for Last {
        fn next_due(&self) -> Option<u64> {
            self.0.is_none().then_some(self.1)
        }
        fn observe(&mut self, _: u64, s: &State) {
            self.0 = Some(s.learner.clone());
        }
    }
    let mut last = Last(None, plan.trials);
    let out = run(source, truth, params, plan, seed, &mut [&mut last]);
    let learner = last.0.unwrap_or_else(|| Learner::new(truth.nt, truth.no, params));
    (out, learner)
}
