//! `crossanchor run`: one seeded simulated run, printed with a terminal heatmap of W.

use crate::body::BodyKind;
use crate::body::Truth;
use crate::cli::RunArgs;
use crate::error::Result;
use crate::learner::{Adapt, Learner, LearnerParams};
use crate::metrics::Thresholds;
use crate::run::{Job, Outcome, RunPlan, Termination, run_with_learner};
use crate::sampler::{EventSource, TableSampler};
use std::fmt::Write as _;

pub(crate) fn run(a: &RunArgs) -> Result<()> {
    let (spec, params, plan, seed) = match &a.spec {
        Some(path) => {
            let limits =
                crate::spec::Limits { max_runs: u64::MAX, max_trials: a.max_trials, ..crate::spec::Limits::DEFAULT };
            let sweep = crate::spec::load_with(path, &[], &limits)?;
            let cfg = sweep.points.get(a.point as usize).ok_or_else(|| {
                crate::Error::config(
                    "--point",
                    format!("the sweep has {} grid points (0..{})", sweep.points.len(), sweep.points.len() - 1),
                )
            })?;
            if a.replicate >= sweep.replicates {
                return Err(crate::Error::config(
                    "--replicate",
                    format!("the sweep has {} replicates", sweep.replicates),
                ));
            }
            // The sweep's own seed of that run (for a map, of the point's finest index).
            let seed = a.seed.unwrap_or_else(|| sweep.seed_of(a.point, a.replicate));
            (cfg.body.clone(), a.learner.apply(cfg.learner)?, cfg.plan.clone(), seed)
        }
        None => {
            let trials = a.trials.unwrap_or(crate::plan::DEFAULT_TRIALS);
            let limits = crate::spec::Limits { max_trials: a.max_trials, ..crate::spec::Limits::DEFAULT };
            crate::spec::check_trials("--trials", trials, &limits)?;
            let spec = a.geometry.spec(a.body.unwrap_or(BodyKind::Slide1d))?;
            let plan = RunPlan { trials, early_stop: None, thresholds: Thresholds::default() };
            (spec, a.learner.apply(LearnerParams::default())?, plan, a.seed.unwrap_or(1))
        }
    };
    spec.check_needs(crate::spec::body_needs(&params, a.direct))?;
    let body = spec.build()?;
    let truth = body.truth();
    let source = if a.direct {
        EventSource::Direct(body.clone())
    } else {
        EventSource::Table(TableSampler::new(&crate::body::cache::table(&spec, &body, None), &truth))
    };
    let (res, learner) = run_with_learner(Job {
        source: &source,
        truth: &truth,
        layers: spec.layers().grids(spec.nt, spec.no),
        params,
        plan: &plan,
        seed,
        observers: &mut [],
    });
    let mut out = String::new();
    let _ = writeln!(
        out,
        "body {} {}x{}  rule {}  eta {} eta_t {} eta_o {} sigma_t {} sigma_o {}  trials {}  seed {seed}{}",
        spec.kind,
        spec.nt,
        spec.no,
        params.rule.name(),
        params.eta,
        params.eta_t,
        params.eta_o,
        params.sigma_t,
        params.sigma_o,
        plan.trials,
        if a.direct { "  (direct mode)" } else { "" }
    );
    out += &outcome_lines(&res, params.adapt);
    if !matches!(res.termination, Termination::Diverged(_)) {
        let _ = write!(out, "{}", heatmap(&learner, &truth));
    }
    super::output::emit(&out)
}

/// A run's outcome as `run` prints it (and `learn --truth`): status, the final matching error,
/// the mapping accuracy, the first-zero and settle trials, the events, the final widths.
pub(crate) fn outcome_lines(res: &Outcome, adapt: Adapt) -> String {
    let mut out = String::new();
    let opt = |v: Option<u64>| v.map_or("-".to_string(), |v| v.to_string());
    let _ = writeln!(out, "status: {}", res.status.name());
    if let Termination::Diverged(t) = res.termination {
        let _ = writeln!(out, "diverged at trial {t}: weights left [-1e6, 1e6]");
        return out;
    }
    let _ = writeln!(out, "final error: {} (mismatched connections at the last trial)", opt(res.final_errors));
    let _ = writeln!(
        out,
        "mapping accuracy: {:.3} (share of t-nodes whose strongest connection is the true one)",
        res.mapping_accuracy.unwrap_or(0.0)
    );
    let _ = writeln!(out, "first zero trial: {}", opt(res.first_zero_trial));
    let _ = writeln!(out, "settle trial: {}", opt(res.settle_trial));
    let _ = writeln!(out, "events: {} (trials with a detected occlusion: the updates of W)", res.events);
    if adapt != Adapt::None {
        let _ = writeln!(out, "adapt {}: final sigma_t {:.4} sigma_o {:.4}", adapt.name(), res.sigma_t, res.sigma_o);
    }
    out
}

/// W as a terminal heatmap: rows are t-nodes, columns o-nodes; shades from 0 to 1, with the
/// true pairs in brackets.
pub(crate) fn heatmap(l: &Learner, truth: &Truth) -> String {
    const SHADES: [char; 5] = [' ', '░', '▒', '▓', '█'];
    let mut s = String::from(
        "W (rows: double-touching nodes, columns: self-occlusion nodes; [ ] = true pair; shade 0 ' ' .. 1 '█'):\n",
    );
    for i in 0..l.nt() {
        s += &format!("{i:>4} ");
        for j in 0..l.no() {
            let w = l.weight(i, j).clamp(0.0, 1.0);
            let c = SHADES[((w * 4.0).round() as usize).min(4)];
            if truth.is_true(i, j) {
                s += &format!("[{c}{c}]");
            } else {
                s += &format!(" {c}{c} ");
            }
        }
        s += "\n";
    }
    s
}
