//! `crossanchor learn`: the learner on a real robot's event log, run by the same loop as a
//! simulated run (`run::run`), with the log as its source of events.

use crate::adapt::Layers;
use crate::body::Truth;
use crate::cli::LearnArgs;
use crate::error::{Error, Result};
use crate::eventlog::{LoggedTrial, read_events, read_truth};
use crate::fsutil::write_atomic;
use crate::learner::{Init, Learner, LearnerParams};
use crate::metrics::Thresholds;
use crate::run::{CurveObserver, CurvePoint, Job, Outcome, RunPlan, Termination, run_with_learner};
use crate::sampler::{EventSource, Trial};
use std::io::Write;
use std::path::Path;

/// Fails unless `dir` is missing or an empty folder; creates it.
pub(crate) fn prepare_empty_dir(dir: &Path) -> Result<()> {
    if dir.exists() {
        let mut entries = std::fs::read_dir(dir).map_err(|e| Error::file(dir, format!("cannot read folder: {e}")))?;
        if entries.next().is_some() {
            return Err(Error::file(dir, "folder is not empty; choose a new or empty --out folder"));
        }
    } else {
        std::fs::create_dir_all(dir).map_err(|e| Error::file(dir, format!("cannot create folder: {e}")))?;
    }
    Ok(())
}

pub(crate) fn write_weights(w: &mut dyn Write, l: &Learner) -> std::io::Result<()> {
    writeln!(w, "i,j,w")?;
    for i in 0..l.nt() {
        for j in 0..l.no() {
            writeln!(w, "{i},{j},{}", l.weight(i, j))?;
        }
    }
    Ok(())
}

/// A log's replay: the final weights, the widths after each logged row (with the row's logged
/// trial), and, with a truth, the matching error after each row.
pub struct Replay {
    pub(crate) learner: Learner,
    /// The run's outcome (its matching error and status mean something only with a truth).
    pub(crate) outcome: Outcome,
    pub(crate) curve: Option<Vec<(u64, u64)>>,
    pub(crate) sigmas: Vec<CurvePoint>,
}

/// Runs a learner of the layers `layers` (grids of N_t and N_o nodes, see
/// [`crate::body::layer_grids`]) from zero weights through the logged events, one trial of the
/// run per logged row (the rows' own trial numbers label the curve; they may repeat or skip).
/// Without a truth the run's matching error follows no pairs and is not reported. Fails if the
/// weights diverge, naming the logged trial.
pub fn replay(events: &[LoggedTrial], truth: Option<&Truth>, layers: Layers, params: LearnerParams) -> Result<Replay> {
    let ((tc, tr), (oc, or)) = layers;
    let none = Truth::from_pairs(tc * tr, oc * or, []);
    let source = EventSource::Log(events.iter().map(|e| Trial { t: e.t as u32, o: e.o.map(|j| j as u32) }).collect());
    let plan = RunPlan { trials: events.len() as u64, early_stop: None, thresholds: Thresholds::default() };
    // Every row (and row 0, before the first).
    let mut curve = CurveObserver::new(1, plan.trials);
    let truth_or_none = truth.unwrap_or(&none);
    let rule = params.rule;
    let job = Job {
        source: &source,
        truth: truth_or_none,
        layers,
        params,
        plan: &plan,
        seed: 0,
        observers: &mut [&mut curve],
    };
    let (outcome, learner) = run_with_learner(job);
    // Run trial k (from 1) is the log's row k - 1.
    let logged = |k: u64| k.checked_sub(1).and_then(|r| events.get(r as usize)).map_or(k, |e| e.trial);
    if let Termination::Diverged(k) = outcome.termination {
        // What to try depends on the rule that diverged: another rule, or smaller rates.
        let advice = match rule {
            crate::learner::Rule::SelfDecay => "lower --eta, --eta-t or --eta-o",
            _ => "try --rule self-decay, or lower the learning rates",
        };
        return Err(Error::config(
            "learner.rule",
            format!("weights diverged at trial {} under {}; {advice}", logged(k), rule.name()),
        ));
    }
    let rows = || curve.points.iter().skip(1);
    let sigmas = rows().map(|c: &CurvePoint| CurvePoint { trial: logged(c.trial), ..*c }).collect();
    let errors = truth.map(|_| rows().map(|c| (logged(c.trial), c.errors)).collect());
    Ok(Replay { learner, outcome, curve: errors, sigmas })
}

pub(crate) fn learn(a: &LearnArgs) -> Result<()> {
    let (nt, no) = (a.nt, a.no);
    let kind = a.body.unwrap_or(crate::body::BodyKind::Slide1d);
    if kind == crate::body::BodyKind::Table {
        return Err(Error::config(
            "--body",
            "learn takes the layers of a built-in body (slide1d or arm2d); to run a table body, sweep it or `run --body table --body-path DIR`",
        ));
    }
    let params = a.learner.apply(LearnerParams::default())?;
    let layers = crate::body::layer_grids(kind, nt, no);
    if !matches!(params.init, Init::Zero) {
        return Err(Error::config("--init", "learn starts from zero weights; random init is for simulated runs"));
    }
    let events = read_events(&a.events, nt, no)?;
    let truth = a.truth.as_deref().map(|t| read_truth(t, nt, no)).transpose()?;
    if let Some(out) = &a.out {
        prepare_empty_dir(out)?;
    }
    let Replay { learner: l, outcome, curve, sigmas } = replay(&events, truth.as_ref(), layers, params)?;
    let rows = events.len();
    let occluded = events.iter().filter(|e| e.o.is_some()).count();
    let counts = format!("{rows} logged trials, {occluded} with an occlusion (events: the updates of W)");
    match &a.out {
        None => super::output::emit_with(|w| write_weights(w, &l))?,
        Some(out) => {
            write_atomic(&out.join("weights.csv"), |w| write_weights(w, &l))?;
            if let Some(curve) = &curve {
                write_atomic(&out.join("curve.csv"), |w| {
                    writeln!(w, "trial,errors")?;
                    for (t, e) in curve {
                        writeln!(w, "{t},{e}")?;
                    }
                    Ok(())
                })?;
            }
            if params.adapt != crate::learner::Adapt::None {
                let rates = params.adapt.steers_competition();
                write_atomic(&out.join("sigma.csv"), |w| {
                    writeln!(w, "trial,sigma_t,sigma_o{}", if rates { ",eta_t,eta_o" } else { "" })?;
                    for c in &sigmas {
                        write!(w, "{},{},{}", c.trial, c.sigma_t, c.sigma_o)?;
                        if rates {
                            write!(w, ",{},{}", c.eta_t, c.eta_o)?;
                        }
                        writeln!(w)?;
                    }
                    Ok(())
                })?;
            }
            eprintln!("wrote {} ({counts})", out.display());
        }
    }
    if truth.is_some() {
        // On stderr: stdout may hold the weights' CSV.
        eprint!("{}", super::run::outcome_lines(&outcome, params.adapt));
    } else if a.out.is_none() {
        eprintln!("{counts}");
    }
    Ok(())
}
