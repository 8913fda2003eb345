//! The runner: it owns the trial loop of one seeded run, applies one learning step per event,
//! keeps the metrics, calls observers (curves, snapshots) at their trials, and ends with an
//! explicit termination reason. Its events come from an [`EventSource`]: the body's event table,
//! its geometry, or a recorded log. [`run_pair`] runs two seeded runs side by side, each with the
//! same result as alone.

use crate::adapt::{Adapter, Layers};
use crate::body::Truth;
use crate::learner::{Learner, LearnerParams, NoOcclusion};
use crate::metrics::{Matching, Thresholds, mapping_accuracy};
pub use crate::plan::{CurveSchedule, RunPlan, Swept, mix, point_key, run_seed};
use crate::sampler::EventSource;
use rand::SeedableRng;
use rand_xoshiro::Xoshiro256PlusPlus;

/// The event stream's RNG of a run.
pub fn event_rng(seed: u64) -> Xoshiro256PlusPlus {
    Xoshiro256PlusPlus::seed_from_u64(seed)
}

/// The initial-weight RNG of a run: its own stream, so `init` never shifts the events.
pub(crate) fn init_rng(seed: u64) -> Xoshiro256PlusPlus {
    Xoshiro256PlusPlus::seed_from_u64(mix(seed ^ 0x1417_1A11_5EED_0001))
}

/// The stream that fills in a written log's trials without an event (see [`logged_trials`]):
/// its own, so writing the log never shifts the run's events.
fn idle_rng(seed: u64) -> Xoshiro256PlusPlus {
    Xoshiro256PlusPlus::seed_from_u64(mix(seed ^ 0x1D1E_7A11_5EED_0002))
}

/// Whether a run of `params` on `source` draws its trials one by one, rather than the gaps
/// between events.
fn draws_per_trial(params: &LearnerParams, source: &EventSource) -> bool {
    params.no_occlusion == NoOcclusion::Decay || source.per_trial()
}

/// Trials 1..=`last` of the run of `params` on `source` with `seed`, as its loop draws them from
/// its event stream ([`event_rng`]), for a log that `crossanchor learn` replays into the same
/// weights. A run that draws per trial (direct mode, `no_occlusion = "decay"`) gives each whole;
/// from the event table, the trials with an event and their trials are the run's own, and the
/// trials between them, which the run never draws (nothing happens on them), get a touch drawn
/// given no event from a stream of their own ([`TableSampler::idle_trial`]).
///
/// [`TableSampler::idle_trial`]: crate::sampler::TableSampler::idle_trial
pub(crate) fn logged_trials<'a>(
    source: &'a EventSource,
    params: &LearnerParams,
    seed: u64,
    last: u64,
) -> Box<dyn Iterator<Item = crate::sampler::Trial> + 'a> {
    let mut rng = event_rng(seed);
    if draws_per_trial(params, source) {
        return Box::new((0..last).map_while(move |t| source.trial(t, &mut rng)));
    }
    let EventSource::Table(s) = source else { unreachable!("only a table's runs draw gaps") };
    // One trial at a time, so that a log of millions of trials is written without being held:
    // the next event and its trial (gaps are at least 1), and between events an idle touch.
    let mut next = s.next_event(&mut rng);
    let mut idle = idle_rng(seed);
    Box::new((1..=last).map(move |t| match next {
        Some((at, (i, j))) if at == t => {
            next = s.next_event(&mut rng).map(|(g, e)| (at.saturating_add(g), e));
            crate::sampler::Trial { t: i as u32, o: Some(j as u32) }
        }
        _ => s.idle_trial(&mut idle).expect("a trial without an event has a touch"),
    }))
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Status {
    Converged,
    NotConverged,
    Diverged,
}

impl Status {
    pub(crate) fn name(self) -> &'static str {
        match self {
            Status::Converged => "converged",
            Status::NotConverged => "not_converged",
            Status::Diverged => "diverged",
        }
    }
}

/// Why the loop ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Termination {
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
    pub(crate) status: Status,
    pub(crate) termination: Termination,
    /// Trials simulated.
    pub(crate) trials: u64,
    /// Learning steps applied (events, plus decays under `no_occlusion = "decay"`).
    pub(crate) events: u64,
    pub(crate) final_errors: Option<u64>,
    pub(crate) first_zero_trial: Option<u64>,
    pub(crate) settle_trial: Option<u64>,
    pub(crate) mapping_accuracy: Option<f64>,
    /// Binding trial of each true pair `(i, j, trial)`.
    pub(crate) bindings: Vec<(usize, usize, Option<u64>)>,
    /// The anchoring widths at the end (the set ones unless `adapt` moved them).
    pub sigma_t: f64,
    pub sigma_o: f64,
    /// The competition coefficients at the end (the set ones unless `adapt` moved them).
    pub eta_t: f64,
    pub eta_o: f64,
}

/// The run's state as observers see it.
pub struct State<'a> {
    pub(crate) learner: &'a Learner,
    pub(crate) matching: &'a Matching,
}

/// A side effect of a run with its own schedule (a curve, snapshots, ...). The runner calls
/// `observe` for every trial `next_due` names, with the state after that trial.
pub trait Observer {
    fn next_due(&self) -> Option<u64>;
    fn observe(&mut self, trial: u64, state: &State);
}

/// A point of a run's curve: the matching error, the anchoring widths and the competition
/// coefficients after `trial`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct CurvePoint {
    pub(crate) trial: u64,
    pub(crate) errors: u64,
    pub(crate) sigma_t: f64,
    pub(crate) sigma_o: f64,
    pub(crate) eta_t: f64,
    pub(crate) eta_o: f64,
}

/// Records the matching error (and the widths) every `every` trials (trial 0 included) and at
/// the last trial.
#[derive(Debug, Clone)]
pub(crate) struct CurveObserver {
    schedule: CurveSchedule,
    next: Option<u64>,
    pub(crate) points: Vec<CurvePoint>,
}

impl CurveObserver {
    /// Records the curve every `every` trials of a run of `trials` (see [`CurveSchedule`]).
    pub(crate) fn new(every: u64, trials: u64) -> Self {
        let schedule = CurveSchedule::new(every, trials);
        // Room for every point of a run, so that a run does not regrow it (the sweep's memory
        // estimate counts them exactly); a run whose curve does not fit grows it as it goes.
        let mut points = Vec::new();
        if points.try_reserve_exact(usize::try_from(schedule.points()).unwrap_or(usize::MAX)).is_err() {
            points.reserve(4096);
        }
        Self { schedule, next: schedule.nth(0), points }
    }
}

impl Observer for CurveObserver {
    fn next_due(&self) -> Option<u64> {
        self.next
    }
    fn observe(&mut self, trial: u64, state: &State) {
        let p = state.learner.params();
        let (sigma_t, sigma_o, eta_t, eta_o) = (p.sigma_t, p.sigma_o, p.eta_t, p.eta_o);
        self.points.push(CurvePoint { trial, errors: state.matching.errors(), sigma_t, sigma_o, eta_t, eta_o });
        self.next = self.schedule.nth(self.points.len() as u64);
    }
}

/// Copies W at a list of trials.
#[derive(Debug, Clone)]
pub(crate) struct SnapshotObserver {
    trials: Vec<u64>,
    k: usize,
    pub(crate) snapshots: Vec<(u64, faer::Mat<f64>)>,
}

impl SnapshotObserver {
    pub(crate) fn new(mut trials: Vec<u64>) -> Self {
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

/// One run's inputs (see [`run`]).
pub struct Job<'a, 'o> {
    pub source: &'a EventSource,
    pub truth: &'a Truth,
    /// The grids of the body's layers, which `adapt = "topographic"` reads (see
    /// [`crate::body::layer_grids`]).
    pub layers: Layers,
    pub params: LearnerParams,
    pub plan: &'a RunPlan,
    pub seed: u64,
    pub observers: &'a mut [&'o mut dyn Observer],
}

/// What a run does at its next trial with anything to do.
#[derive(Debug, Clone, Copy)]
enum Next {
    /// A learning step at (i, j).
    Step(usize, usize),
    /// A touch at `i` with no occlusion, decayed (`no_occlusion = "decay"`).
    Decay(usize),
    /// A touch at `i` with no occlusion and nothing to learn.
    Idle,
    /// The run is over.
    End(Termination),
}

/// The state of one run between its trials: [`RunLoop::next`] finds the next trial with work,
/// the learner does that work, and [`RunLoop::after`] keeps the metrics. [`run`] drives one
/// run; [`run_pair`] drives two side by side, stepping their learners together.
struct RunLoop<'a, 'o> {
    source: &'a EventSource,
    truth: &'a Truth,
    params: LearnerParams,
    plan: &'a RunPlan,
    observers: &'a mut [&'o mut dyn Observer],
    learner: Learner,
    matching: Matching,
    /// Moves the widths (`adapt`); `None` leaves the loop as it is.
    adapter: Option<Box<Adapter>>,
    rng: Xoshiro256PlusPlus,
    zero: ZeroTracker,
    events: u64,
    per_trial: bool,
    /// The trial of the last work.
    t: u64,
    /// The earliest trial an observer waits for.
    due: u64,
}

impl<'a, 'o> RunLoop<'a, 'o> {
    fn new(job: Job<'a, 'o>) -> Self {
        let Job { source, truth, layers, params, plan, seed, observers } = job;
        let (learner, matching) = start(source, truth, params, plan.thresholds, seed);
        let mut zero = ZeroTracker { first: None, since: None };
        zero.update(matching.errors(), 0);
        let per_trial = draws_per_trial(&params, source);
        let due = next_due(observers);
        // The learner counts the matching error as it steps (see `start`), so `after` takes a
        // step's counts from it.
        debug_assert!(matching.fused(&learner));
        let adapter = Adapter::new(&params, layers, plan.trials, plan.thresholds).map(Box::new);
        RunLoop {
            source,
            truth,
            params,
            plan,
            observers,
            learner,
            matching,
            adapter,
            rng: event_rng(seed),
            zero,
            events: 0,
            per_trial,
            t: 0,
            due,
        }
    }

    /// Draws the next trial with a learning step (or, trial by trial, the next trial), and does
    /// what comes before it: an early stop, the end of the run, the observers due until then.
    #[inline(always)]
    fn next(&mut self) -> Next {
        let plan = self.plan;
        let (next, step) = if self.per_trial {
            match self.source.trial(self.t, &mut self.rng) {
                Some(tr) => (self.t + 1, Some(tr)),
                // The end of a log: no more events.
                None => (u64::MAX, None),
            }
        } else {
            let EventSource::Table(s) = self.source else { unreachable!() };
            match s.next_event(&mut self.rng) {
                Some((g, (i, j))) => {
                    let next = self.t.saturating_add(g);
                    (next, Some(crate::sampler::Trial { t: i as u32, o: Some(j as u32) }))
                }
                None => (u64::MAX, None),
            }
        };
        if let (Some(stop), Some(z)) = (plan.early_stop, self.zero.since) {
            let at = z.saturating_add(stop);
            if at < next.min(plan.trials.saturating_add(1)) && at <= plan.trials {
                flush(self.observers, at, &State { learner: &self.learner, matching: &self.matching });
                return Next::End(Termination::EarlyStop(at));
            }
        }
        if next > plan.trials {
            return Next::End(Termination::TrialsDone);
        }
        if next > self.due {
            flush(self.observers, next - 1, &State { learner: &self.learner, matching: &self.matching });
            self.due = next_due(self.observers);
        }
        self.t = next;
        let Some(tr) = step else { unreachable!() };
        match tr.o {
            Some(j) => Next::Step(tr.t as usize, j as usize),
            None if self.params.no_occlusion == NoOcclusion::Decay => Next::Decay(tr.t as usize),
            None => Next::Idle,
        }
    }

    /// Call before the learner's work of `n`.
    #[inline(always)]
    fn before(&mut self, n: Next) {
        // (A step needs nothing: the learner counts as it steps.)
        if let Next::Decay(i) = n {
            self.matching.before(&self.learner, i, None);
        }
    }

    /// Call after the learner's work of `n`: keeps the metrics, and ends the run if it diverged.
    #[inline(always)]
    fn after(&mut self, n: Next) -> Option<Termination> {
        let t = self.t;
        match n {
            Next::Step(i, j) => {
                if !self.learner.is_sane() {
                    return Some(Termination::Diverged(t));
                }
                let s = self.learner.last_step().expect("a step leaves its counts");
                self.matching.after_step(&self.learner, s, t);
                self.events += 1;
                if let Some(a) = &mut self.adapter
                    && a.event(i, j)
                {
                    // The adapter sees the learner only: never the truth or the metric.
                    let steer = a.update(t, &self.learner);
                    self.learner.set_widths(steer.sigma.0, steer.sigma.1);
                    if let Some((et, eo)) = steer.eta {
                        self.learner.set_competition(et, eo);
                    }
                }
            }
            Next::Decay(i) => {
                self.matching.after(&self.learner, i, None, t);
                self.events += 1;
            }
            Next::Idle => {}
            Next::End(termination) => return Some(termination),
        }
        self.zero.update(self.matching.errors(), t);
        None
    }

    /// `n` done alone: the work and what comes around it.
    #[inline(always)]
    fn work(&mut self, n: Next) -> Option<Termination> {
        self.before(n);
        match n {
            Next::Step(i, j) => self.learner.step(i, j),
            Next::Decay(i) => self.learner.decay(i),
            Next::Idle | Next::End(_) => {}
        }
        self.after(n)
    }

    /// The run's outcome, once it ended by `termination`.
    fn outcome(self, termination: Termination) -> Outcome {
        let (outcome, l, m) = self.outcome_parts(termination);
        // The learner and the metric go back to this thread's spares.
        keep_spare(l, m);
        outcome
    }

    /// [`RunLoop::outcome`], with the run's learner and metric as they ended.
    fn outcome_parts(self, termination: Termination) -> (Outcome, Learner, Matching) {
        let RunLoop { truth, plan, observers, learner: l, matching: m, zero, events, .. } = self;
        let (learner, matching) = (&l, &m);
        let (sigma_t, sigma_o, eta_t, eta_o) =
            (l.params().sigma_t, l.params().sigma_o, l.params().eta_t, l.params().eta_o);
        let bindings =
            |m: &Matching| truth.pairs().iter().zip(m.binding_trials()).map(|(&(i, j), b)| (i, j, *b)).collect();
        let outcome = match termination {
            Termination::Diverged(at) => Outcome {
                status: crate::run::Status::Diverged,
                termination,
                trials: at,
                events,
                final_errors: None,
                first_zero_trial: zero.first,
                settle_trial: None,
                mapping_accuracy: None,
                bindings: bindings(matching),
                sigma_t,
                sigma_o,
                eta_t,
                eta_o,
            },
            _ => {
                // An early-stopped run is taken to stay converged: observers see its final state
                // up to the planned length.
                flush(observers, plan.trials, &State { learner, matching });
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
                    mapping_accuracy: Some(mapping_accuracy(learner, truth)),
                    bindings: bindings(matching),
                    sigma_t,
                    sigma_o,
                    eta_t,
                    eta_o,
                }
            }
        };
        (outcome, l, m)
    }

    /// Works through the rest of the run alone.
    fn finish(self, ended: Option<Termination>) -> Outcome {
        let (ended, rest) = self.until_end(ended);
        rest.outcome(ended)
    }

    /// Works through the rest of the run alone, up to its end.
    #[inline(always)]
    fn until_end(mut self, mut ended: Option<Termination>) -> (Termination, Self) {
        loop {
            if let Some(termination) = ended {
                return (termination, self);
            }
            let n = self.next();
            ended = self.work(n);
        }
    }
}

thread_local! {
    /// The learners and metrics of this thread's finished runs, for its next runs to reuse: a
    /// slide1d run of 4,000 trials costs about 18 us, and allocating its learner would add 1-2%
    /// to that. Reused for a run of the same support, truth and thresholds, they also leave the
    /// reference counts of those shared tables alone, which two threads would contend for.
    static SPARES: std::cell::RefCell<Vec<(Learner, Matching)>> = const { std::cell::RefCell::new(Vec::new()) };
}

/// A run's learner, as [`Learner::with_init`] with `params` and the run's init stream gives it,
/// stepping on the source's support, and its matching error, attached: from this thread's spares
/// where one has the size (and, to be kept whole, the same support, truth and thresholds).
fn start(source: &EventSource, truth: &Truth, params: LearnerParams, th: Thresholds, seed: u64) -> (Learner, Matching) {
    let support = match source {
        EventSource::Table(s) => Some(s.support()),
        EventSource::Direct(_) | EventSource::Log(_) => None,
    };
    let fits = |l: &Learner| (l.nt(), l.no()) == (truth.nt, truth.no);
    let spare = SPARES.with_borrow_mut(|s| s.iter().position(|(l, _)| fits(l)).map(|k| s.swap_remove(k)));
    let random = matches!(params.init, crate::learner::Init::Uniform(_));
    let mut learner = match spare {
        Some((mut l, mut m)) if !random => {
            if l.has_support(support) && m.truth().is(truth) && m.thresholds() == th && m.fused(&l) {
                l.restart(params);
                m.restart(&l);
                return (l, m);
            }
            l.reset(params);
            l
        }
        // (Only random weights need the init stream, whose seeding costs as much as an event.)
        _ if random => Learner::with_init(truth.nt, truth.no, params, &mut init_rng(seed)),
        _ => Learner::new(truth.nt, truth.no, params),
    };
    if let Some(s) = support {
        learner.set_support(s.clone());
    }
    let mut matching = Matching::new(truth.clone(), th, &learner);
    // The step counts the mismatched connections as it updates them.
    matching.attach(&mut learner);
    (learner, matching)
}

/// The most weights (N_t x N_o) of a spare learner: W and Wt of up to 4 MB each, glibc's mmap
/// threshold ([`crate::machine::fix_mmap_threshold`]). Below it the matrices come from the heap,
/// and a new learner for every run left the heap growing by about a matrix a run (the aligned
/// blocks did not reuse the holes the last runs left): arm2d 20 x 20, 1,000 short runs, peaked
/// at 1,359 MB with a limit of 512 KB a matrix, 75 MB with this one. Above it each matrix is its
/// own mapping, returned when freed.
pub(crate) const SPARE_MAX_WEIGHTS: usize = 1 << 19;

/// Puts a finished run's learner and metric among this thread's spares (two, for a pair) if its
/// matrices come from the heap (see [`SPARE_MAX_WEIGHTS`]): a larger network's run costs far
/// more than its allocation, and a thread should not hold on to 2 x 2 x N_t x N_o weights
/// after its sweep.
fn keep_spare(learner: Learner, matching: Matching) {
    if learner.nt() * learner.no() <= SPARE_MAX_WEIGHTS {
        SPARES.with_borrow_mut(|s| {
            if s.len() < 2 {
                s.push((learner, matching))
            }
        });
    }
}

/// Runs one seeded exploration of `plan.trials` trials.
pub fn run(
    source: &EventSource,
    truth: &Truth,
    layers: Layers,
    params: LearnerParams,
    plan: &RunPlan,
    seed: u64,
    observers: &mut [&mut dyn Observer],
) -> Outcome {
    run_job(Job { source, truth, layers, params, plan, seed, observers })
}

/// [`run`] of a [`Job`]. Never inlined: inlined into [`run_group`] beside [`run_pair`], its run
/// loop was compiled worse (a sweep on one pinned core took 25% longer: 608 against 485 ms).
#[inline(never)]
pub(crate) fn run_job(job: Job) -> Outcome {
    RunLoop::new(job).finish(None)
}

/// How many runs a sweep drives side by side on this processor: 2 ([`run_pair`]) where the
/// kernels are AVX-512's, whose 32 vector registers hold the four lines of two steps, else 1.
/// On AVX2 (16 registers) a pair's step spills, and pairs were slower in whole runs: slide1d
/// 10x10 99 against 81 ns per event alone, arm2d 25x25 167 against 139 (results/bench.md). Either
/// way every run's result is the same bits.
pub(crate) fn runs_side_by_side() -> usize {
    if crate::simd::isa() == crate::simd::Isa::Avx512 { 2 } else { 1 }
}

/// Runs `jobs` two by two side by side ([`run_pair`]), an odd last one alone, their outcomes in
/// the jobs' order (none for none). A sweep hands it groups of [`runs_side_by_side`] jobs.
pub(crate) fn run_group(jobs: Vec<Job>) -> Vec<Outcome> {
    let mut out = Vec::with_capacity(jobs.len());
    let mut jobs = jobs.into_iter();
    while let Some(a) = jobs.next() {
        match jobs.next() {
            Some(b) => {
                let (x, y) = run_pair(a, b);
                out.extend([x, y]);
            }
            None => out.push(run_job(a)),
        }
    }
    out
}

/// Runs two seeded explorations side by side: the same outcomes (and observations) as [`run`]
/// of each, but while both have a learning step to do, their learners step together
/// ([`Learner::step_pair`]), so that the two steps overlap in the processor.
pub fn run_pair(a: Job, b: Job) -> (Outcome, Outcome) {
    let (mut x, mut y) = (RunLoop::new(a), RunLoop::new(b));
    let (mut ex, mut ey) = (None, None);
    while ex.is_none() && ey.is_none() {
        let (nx, ny) = (x.next(), y.next());
        if let (Next::Step(i, j), Next::Step(k, l)) = (nx, ny) {
            x.before(nx);
            y.before(ny);
            Learner::step_pair(&mut x.learner, (i, j), &mut y.learner, (k, l));
            (ex, ey) = (x.after(nx), y.after(ny));
        } else {
            (ex, ey) = (x.work(nx), y.work(ny));
        }
    }
    (x.finish(ex), y.finish(ey))
}

/// [`run_job`], also returning the final learner.
pub(crate) fn run_with_learner(job: Job) -> (Outcome, Learner) {
    let (termination, rest) = RunLoop::new(job).until_end(None);
    let (nt, no, params) = (rest.truth.nt, rest.truth.no, rest.params);
    let (out, learner, _) = rest.outcome_parts(termination);
    // A diverged run's weights are not a result (its observers never see them either).
    let learner = if matches!(termination, Termination::Diverged(_)) { Learner::new(nt, no, params) } else { learner };
    (out, learner)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::body::{BodyKind, BodySpec, layer_grids};
    use crate::learner::Adapt;
    use crate::sampler::{TableSampler, Trial};

    /// With `adapt = "none"` a run is the rule alone: the same weights and event count as a
    /// learner stepped by hand through the same table draws, and its widths stay as set.
    #[test]
    fn adapt_none_is_the_rule_alone() {
        let body = BodySpec::new(BodyKind::Slide1d).build().unwrap();
        let truth = body.truth();
        let src = EventSource::Table(TableSampler::new(&body.table(), &truth));
        let EventSource::Table(s) = &src else { unreachable!() };
        let p = LearnerParams { eta: 0.2, eta_t: 2.0, eta_o: 2.0, sigma_t: 0.7, sigma_o: 0.6, ..Default::default() };
        assert_eq!(p.adapt, Adapt::None, "the default");
        let plan = RunPlan { trials: 4000, early_stop: None, thresholds: Thresholds::default() };
        for seed in [1, 2, 3] {
            let (mut rng, mut want, mut t, mut n) = (event_rng(seed), Learner::new(10, 10, p), 0u64, 0u64);
            while let Some((g, (i, j))) = s.next_event(&mut rng) {
                t = t.saturating_add(g);
                if t > plan.trials {
                    break;
                }
                want.step(i, j);
                n += 1;
            }
            let job = Job {
                source: &src,
                truth: &truth,
                layers: layer_grids(BodyKind::Slide1d, 10, 10),
                params: p,
                plan: &plan,
                seed,
                observers: &mut [],
            };
            let (out, l) = run_with_learner(job);
            assert_eq!((out.events, out.sigma_t, out.sigma_o), (n, 0.7, 0.6), "seed {seed}");
            for (i, j) in (0..10).flat_map(|i| (0..10).map(move |j| (i, j))) {
                assert_eq!(l.weight(i, j).to_bits(), want.weight(i, j).to_bits(), "seed {seed}: w[{i},{j}]");
            }
        }
    }

    /// A log as the source: its trials in order, one per trial of the run, decayed or stepped
    /// as a plain replay would; a plan longer than the log has no events after it.
    #[test]
    fn a_log_source_replays_its_trials_in_order() {
        let log: Vec<(u32, Option<u32>)> =
            vec![(0, Some(0)), (1, Some(1)), (2, None), (2, Some(2)), (0, Some(1)), (1, None)];
        let trials: Vec<Trial> = log.iter().map(|&(t, o)| Trial { t, o }).collect();
        let truth = Truth::from_pairs(3, 3, [(0, 0), (1, 1), (2, 2)]);
        let p = LearnerParams { eta: 0.3, no_occlusion: NoOcclusion::Decay, ..Default::default() };
        let plan = RunPlan { trials: 10, early_stop: None, thresholds: Thresholds::default() };
        let mut curve = CurveObserver::new(1, plan.trials);
        let source = EventSource::Log(trials);
        let job = Job {
            source: &source,
            truth: &truth,
            layers: layer_grids(BodyKind::Slide1d, 3, 3),
            params: p,
            plan: &plan,
            seed: 3,
            observers: &mut [&mut curve],
        };
        let (out, l) = run_with_learner(job);
        let mut want = Learner::new(3, 3, p);
        for &(t, o) in &log {
            match o {
                Some(j) => want.step(t as usize, j as usize),
                None => want.decay(t as usize),
            }
        }
        assert_eq!((out.termination, out.trials, out.events), (Termination::TrialsDone, 10, 6));
        for (i, j) in (0..3).flat_map(|i| (0..3).map(move |j| (i, j))) {
            assert_eq!(l.weight(i, j), want.weight(i, j), "w[{i},{j}]");
        }
        assert_eq!(curve.points.iter().map(|p| p.trial).collect::<Vec<_>>(), (0..=10).collect::<Vec<_>>());
        assert!(
            curve.points[6..].iter().all(|p| p.errors == curve.points[6].errors),
            "no events after the log: {:?}",
            curve.points
        );
    }

    /// Two runs side by side give each the outcome and the curve it has alone: on both bodies
    /// (one- and two-block windows), with runs of different lengths, an early stop, and a run
    /// that decays beside one that skips (so the pair steps together only part of the time).
    #[test]
    fn run_pair_equals_two_runs() {
        let plan = |trials, early_stop| RunPlan { trials, early_stop, thresholds: Thresholds::default() };
        let p = LearnerParams { eta: 0.2, eta_t: 2.0, eta_o: 2.0, sigma_t: 0.5, sigma_o: 0.5, ..Default::default() };
        let decay = LearnerParams { no_occlusion: NoOcclusion::Decay, ..p };
        for kind in [BodyKind::Slide1d, BodyKind::Arm2d] {
            let body = BodySpec::new(kind).build().unwrap();
            let truth = body.truth();
            let src = EventSource::Table(TableSampler::new(&body.table(), &truth));
            // An adapting run beside a fixed one, and two adapting ones.
            let topo = LearnerParams { adapt: Adapt::Topographic, sigma_t: 3.0, sigma_o: 3.0, ..p };
            let layers = layer_grids(kind, truth.nt, truth.no);
            let anneal = LearnerParams { adapt: Adapt::Anneal, sigma_t: 1.0, sigma_o: 1.0, ..p };
            let cases = [
                ((p, plan(4000, None)), (p, plan(4000, None))),
                ((topo, plan(4000, None)), (p, plan(5000, None))),
                ((anneal, plan(3000, None)), (topo, plan(3000, Some(300)))),
                ((p, plan(2500, None)), (p, plan(6000, None))),
                ((p, plan(8000, Some(300))), (p, plan(3000, None))),
                ((decay, plan(3000, None)), (p, plan(3000, None))),
            ];
            for (n, ((pa, plan_a), (pb, plan_b))) in cases.into_iter().enumerate() {
                let seeds = (run_seed(7, n as u64, 0), run_seed(7, n as u64, 1));
                let curve = |plan: &RunPlan| CurveObserver::new(50, plan.trials);
                let (mut ca, mut cb) = (curve(&plan_a), curve(&plan_b));
                let (a, b) = run_pair(
                    Job {
                        source: &src,
                        truth: &truth,
                        layers,
                        params: pa,
                        plan: &plan_a,
                        seed: seeds.0,
                        observers: &mut [&mut ca],
                    },
                    Job {
                        source: &src,
                        truth: &truth,
                        layers,
                        params: pb,
                        plan: &plan_b,
                        seed: seeds.1,
                        observers: &mut [&mut cb],
                    },
                );
                let (mut ca1, mut cb1) = (curve(&plan_a), curve(&plan_b));
                let a1 = run(&src, &truth, layers, pa, &plan_a, seeds.0, &mut [&mut ca1]);
                let b1 = run(&src, &truth, layers, pb, &plan_b, seeds.1, &mut [&mut cb1]);
                assert!(a1.events > 0 && b1.events > 0, "{kind} case {n}: runs without events test nothing");
                assert_eq!((a, ca.points), (a1, ca1.points), "{kind} case {n}: the first run differs");
                assert_eq!((b, cb.points), (b1, cb1.points), "{kind} case {n}: the second run differs");
            }
        }
        // Two bodies of different sizes side by side (as at a sweep's point boundary), both
        // with one-block windows.
        let bodies: Vec<_> = [(10.0, 10.0), (12.0, 6.0)]
            .into_iter()
            .map(|(nt, no)| {
                let mut spec = BodySpec::new(BodyKind::Slide1d);
                spec.set("nt", nt).unwrap();
                spec.set("no", no).unwrap();
                let body = spec.build().unwrap();
                let truth = body.truth();
                (EventSource::Table(TableSampler::new(&body.table(), &truth)), truth)
            })
            .collect();
        let plan = plan(4000, None);
        let ((sa, ta), (sb, tb)) = (&bodies[0], &bodies[1]);
        let (a, b) = run_pair(
            Job {
                source: sa,
                truth: ta,
                layers: layer_grids(BodyKind::Slide1d, 10, 10),
                params: p,
                plan: &plan,
                seed: 11,
                observers: &mut [],
            },
            Job {
                source: sb,
                truth: tb,
                layers: layer_grids(BodyKind::Slide1d, 12, 6),
                params: p,
                plan: &plan,
                seed: 12,
                observers: &mut [],
            },
        );
        assert_eq!(a, run(sa, ta, layer_grids(BodyKind::Slide1d, 10, 10), p, &plan, 11, &mut []), "10x10 beside 12x6");
        assert_eq!(b, run(sb, tb, layer_grids(BodyKind::Slide1d, 12, 6), p, &plan, 12, &mut []), "12x6 beside 10x10");
    }

    /// A group of any size gives each job's own outcome, in order (none for no jobs).
    #[test]
    fn run_group_of_any_size_equals_each_run_alone() {
        let body = BodySpec::new(BodyKind::Slide1d).build().unwrap();
        let truth = body.truth();
        let src = EventSource::Table(TableSampler::new(&body.table(), &truth));
        let p = LearnerParams { eta: 0.2, eta_t: 2.0, eta_o: 2.0, sigma_t: 0.5, sigma_o: 0.5, ..Default::default() };
        let plan = RunPlan { trials: 3000, early_stop: None, thresholds: Thresholds::default() };
        let layers = layer_grids(BodyKind::Slide1d, 10, 10);
        let alone: Vec<Outcome> = (0..3).map(|seed| run(&src, &truth, layers, p, &plan, seed, &mut [])).collect();
        for n in 0..=3 {
            let jobs = (0..n).map(|seed| Job {
                source: &src,
                truth: &truth,
                layers,
                params: p,
                plan: &plan,
                seed,
                observers: &mut [],
            });
            assert_eq!(run_group(jobs.collect()), alone[..n as usize], "a group of {n}");
        }
    }
}
