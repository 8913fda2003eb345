//! `crossanchor run`: one seeded simulated run, printed with a terminal heatmap of W.

use crate::body::BodyKind;
use crate::body::Truth;
use crate::cli::RunArgs;
use crate::error::{Error, Result};
use crate::eventlog::write_truth;
use crate::fsutil::write_atomic;
use crate::learner::{Adapt, Learner, LearnerParams};
use crate::metrics::Thresholds;
use crate::run::{CurveObserver, Job, Outcome, RunPlan, Termination, logged_trials, run_with_learner};
use crate::sampler::{EventSource, TableSampler, Trial};
use crate::slurm::sh;
use std::fmt::Write as _;
use std::path::Path;

pub(crate) fn run(a: &RunArgs) -> Result<()> {
    let (spec, params, plan, seed, curve_every) = match &a.spec {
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
            (cfg.body.clone(), a.learner.apply(cfg.learner)?, cfg.plan.clone(), seed, sweep.run.curve_every)
        }
        None => {
            let trials = a.trials.unwrap_or(crate::plan::DEFAULT_TRIALS);
            let limits = crate::spec::Limits { max_trials: a.max_trials, ..crate::spec::Limits::DEFAULT };
            crate::spec::check_trials("--trials", trials, &limits)?;
            let spec = a.geometry.spec(a.body.unwrap_or(BodyKind::Slide1d))?;
            let plan = RunPlan { trials, early_stop: None, thresholds: Thresholds::default() };
            let every = crate::plan::default_curve_every(trials);
            (spec, a.learner.apply(LearnerParams::default())?, plan, a.seed.unwrap_or(1), every)
        }
    };
    spec.check_needs(crate::spec::body_needs(&params, a.direct))?;
    let points = crate::plan::CurveSchedule::new(curve_every, plan.trials).points();
    let estimate = crate::sweep::memory::estimate_run(&spec, &params, a.direct, points);
    if let Some((cap, source)) = crate::sweep::memory::cap(a.max_memory) {
        estimate.check(cap, source)?;
    }
    let body = spec.build()?;
    let truth = body.truth();
    let source = if a.direct {
        EventSource::Direct(body.clone())
    } else {
        EventSource::Table(TableSampler::new(&crate::body::cache::table(&spec, &body, None), &truth))
    };
    if let Some(out) = &a.out {
        check_log(&spec, &params, &plan)?;
        super::learn::prepare_empty_dir(out)?;
    }
    let mut curve = CurveObserver::new(curve_every, plan.trials);
    let (res, learner) = run_with_learner(Job {
        source: &source,
        truth: &truth,
        layers: spec.layers().grids(spec.nt, spec.no),
        params,
        plan: &plan,
        seed,
        observers: &mut [&mut curve],
    });
    if let Some(out) = &a.out {
        let trials = logged_trials(&source, &params, seed, res.trials);
        write_run(out, &spec, &params, &learner, &truth, &curve, trials)?;
    }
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
    super::output::emit(&out)?;
    if let Some(note) = super::output::memory_note(estimate.total()) {
        eprintln!("run: {note}");
    }
    Ok(())
}

/// A run's outcome as `run` prints it (and `learn --truth`): status, the final matching error,
/// the mapping accuracy, the first-zero and settle trials, the events, the final widths.
pub(crate) fn outcome_lines(res: &Outcome, adapt: Adapt) -> String {
    let mut out = String::new();
    let opt = |v: Option<u64>| v.map_or("-".to_string(), |v| v.to_string());
    let what = match res.status {
        crate::run::Status::Converged => "bound: no mismatched connection at the last trial",
        crate::run::Status::NotConverged => "not bound: a mismatched connection at the last trial",
        crate::run::Status::Diverged => "the weights diverged",
    };
    let _ = writeln!(out, "status: {} ({what})", res.status.name());
    if let Termination::Diverged(t) = res.termination {
        let _ = writeln!(out, "diverged at trial {t}: weights left [-1e6, 1e6]");
        return out;
    }
    let _ = writeln!(out, "final matching error: {} (mismatched connections at the last trial)", opt(res.final_errors));
    let _ = writeln!(
        out,
        "mapping accuracy: {:.3} (share of the t-nodes with a true partner whose strongest connection is true)",
        res.mapping_accuracy.unwrap_or(0.0)
    );
    let _ = writeln!(out, "first zero trial: {} (the first with matching error 0)", opt(res.first_zero_trial));
    let _ =
        writeln!(out, "settle trial: {} (from it the matching error stays 0; bound runs only)", opt(res.settle_trial));
    let _ = writeln!(out, "events: {} (trials with a detected occlusion: the updates of W)", res.events);
    if adapt != Adapt::None {
        let _ = write!(out, "adapt {}: final sigma_t {:.4} sigma_o {:.4}", adapt.name(), res.sigma_t, res.sigma_o);
        if adapt.steers_competition() {
            let _ = write!(out, " eta_t {:.4} eta_o {:.4}", res.eta_t, res.eta_o);
        }
        let _ = writeln!(out);
    }
    out
}

/// The most trials a written log of a run holds (one CSV row each).
const MAX_LOGGED_TRIALS: u64 = 10_000_000;

/// Fails unless `learn` can replay a run of `params` on `body` from its written log: a built-in
/// body (learn knows their layers), zero initial weights, and at most [`MAX_LOGGED_TRIALS`].
fn check_log(body: &crate::body::BodySpec, params: &LearnerParams, plan: &RunPlan) -> Result<()> {
    if body.kind == BodyKind::Table {
        return Err(Error::config(
            "--out",
            "learn replays the logs of built-in bodies only (slide1d, arm2d); run without --out",
        ));
    }
    if !matches!(params.init, crate::learner::Init::Zero) {
        return Err(Error::config(
            "--out",
            "learn starts from zero weights, so it cannot replay a run of --init uniform; use --init zero",
        ));
    }
    if plan.trials > MAX_LOGGED_TRIALS {
        return Err(Error::config(
            "--out",
            format!(
                "a log of {} trials is too large to write (at most {MAX_LOGGED_TRIALS}); lower --trials",
                plan.trials
            ),
        ));
    }
    Ok(())
}

/// Writes run `learner` (of `params` on `body`, with `truth`) into folder `out`: its curve, final
/// weights, truth, the trials it ran as an event log, and `replay.sh`, the `learn` command that
/// replays the log (the learner's parameters as flags, each number written exactly).
#[allow(clippy::too_many_arguments)]
fn write_run(
    out: &Path,
    body: &crate::body::BodySpec,
    params: &LearnerParams,
    learner: &Learner,
    truth: &Truth,
    curve: &CurveObserver,
    trials: impl Iterator<Item = Trial>,
) -> Result<()> {
    write_atomic(&out.join("curve.csv"), |w| {
        writeln!(w, "trial,errors,sigma_t,sigma_o")?;
        for c in &curve.points {
            writeln!(w, "{},{},{},{}", c.trial, c.errors, c.sigma_t, c.sigma_o)?;
        }
        Ok(())
    })?;
    write_atomic(&out.join("weights.csv"), |w| super::learn::write_weights(w, learner))?;
    write_truth(&out.join("truth.csv"), truth)?;
    let mut logged = 0;
    write_atomic(&out.join("events.csv"), |w| {
        writeln!(w, "trial,t_node,o_node")?;
        for (k, tr) in trials.enumerate() {
            logged = k + 1;
            match tr.o {
                Some(j) => writeln!(w, "{},{},{j}", k + 1, tr.t)?,
                None => writeln!(w, "{},{},", k + 1, tr.t)?,
            }
        }
        Ok(())
    })?;
    let mut cmd = format!(
        "crossanchor learn --events {} --truth {} --nt {} --no {} --body {}",
        sh(&out.join("events.csv")),
        sh(&out.join("truth.csv")),
        body.nt,
        body.no,
        body.kind
    );
    for p in crate::learner::params::PARAMS.iter() {
        if let Some(v) = p.get(params) {
            cmd.push_str(&format!(" --{} {v}", p.flag));
        }
    }
    write_atomic(&out.join("replay.sh"), |w| writeln!(w, "#!/bin/sh\n{cmd} \"$@\""))?;
    eprintln!(
        "wrote {} ({} trials); `sh {} --out DIR` replays it into DIR",
        out.display(),
        logged,
        sh(&out.join("replay.sh"))
    );
    Ok(())
}

/// W as a terminal heatmap: rows are t-nodes, columns o-nodes; shades from 0 to 1, with the
/// true pairs in brackets.
pub(crate) fn heatmap(l: &Learner, truth: &Truth) -> String {
    const SHADES: [char; 5] = [' ', '░', '▒', '▓', '█'];
    /// The most rows and columns printed: larger networks are shown in blocks of nodes.
    const MOST: usize = 64;
    let (bt, bo) = (l.nt().div_ceil(MOST), l.no().div_ceil(MOST));
    let mut s = String::from(
        "W (rows: double-touching nodes, columns: self-occlusion nodes; [ ] = true pair; shade 0 ' ' .. 1 '█'):\n",
    );
    if bt * bo > 1 {
        let _ = writeln!(
            s,
            "(in blocks of {bt} x {bo} nodes: each cell the largest weight of its block, [ ] a block holding a true pair)"
        );
    }
    for r in 0..l.nt().div_ceil(bt) {
        let rows = r * bt..((r + 1) * bt).min(l.nt());
        let _ = write!(s, "{:>4} ", rows.start);
        for c in 0..l.no().div_ceil(bo) {
            let cols = c * bo..((c + 1) * bo).min(l.no());
            let cells = || rows.clone().flat_map(|i| cols.clone().map(move |j| (i, j)));
            let w = cells().map(|(i, j)| l.weight(i, j).clamp(0.0, 1.0)).fold(0.0, f64::max);
            let ch = SHADES[((w * 4.0).round() as usize).min(4)];
            if cells().any(|(i, j)| truth.is_true(i, j)) {
                let _ = write!(s, "[{ch}{ch}]");
            } else {
                let _ = write!(s, " {ch}{ch} ");
            }
        }
        s += "\n";
    }
    s
}
