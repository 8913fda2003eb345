//! Adaptive success maps (issue 17): a sweep with a `[map]` section runs in rounds, each an
//! ordinary sweep folder `DIR/rounds/NNN/`, planned only from the merged tables of the rounds
//! before it, so that runs go where the success rate is near the level.
//!
//! Method. A point's identity is its index on the finest grid (`resolution` points per axis,
//! first axis slowest) and its runs' seeds are `run_seed(spec seed, point_key(its values),
//! replicate)` (see [`crate::plan::point_key`]), whichever round runs them. Round 0 is the coarse grid (each axis's `steps`, nested in the
//! finest grid) at `min_replicates`; its cells are the boxes between neighbouring coarse points.
//! A measured point is `above` (`below`) when its Wilson interval at `confidence` lies above
//! (below) `level`, else `undecided`. Each later round, computed by [`plan::next_round`] from
//! the cells and counts so far, gives every undecided point `min_replicates` more runs until it
//! reaches `max_replicates` or its chance of being decided there falls below a threshold (the
//! curtailment of a sequential test by predictive probability, under a prior at its
//! neighbours' pooled rate: [`plan::Rule::settled`], [`plan::neighbour_priors`]), and splits at
//! its integer midpoints every cell wider than one finest step whose corners are not all of one
//! decided class (python-adaptive's local refinement with an isoline criterion); the new points
//! get `min_replicates`. When the round would pass `max_runs`, its replicates are taken first
//! (likeliest decided first), then its splits (nearest the level first), while they fit, and
//! what remains goes to the curtailed undecided points nearest a decision ([`plan::next_round`]).
//! The map is done when nothing is left. The cells are not stored: they are replayed from the
//! rounds' tables (each round is checked to be what its predecessors plan), so the same spec
//! always gives the same rounds and tables, on any threads, shards or resumes.
//!
//! Folder: `manifest.toml` (a [`manifest::MapManifest`]: `kind = "map"`, the spec, the `[map]`
//! values, `[[rounds]]`), `rounds/NNN/` (sweep folders whose spec adds `[map.round]`), and once
//! done the tables of [`tables`]: `runs`, `points`, `map`, `boundary` (no curve summary: each
//! round folder keeps its own curves, snapshots and bindings).

pub(crate) mod compare;
pub(crate) mod extend;
pub(crate) mod manifest;
pub(crate) mod plan;
pub(crate) mod rounds;
pub(crate) mod tables;

use crate::error::{Error, Result};
use crate::spec::Sweep;
use manifest::{MERGED, MapManifest, PLANNED, RoundEntry};
use plan::{Planned, State};
use rounds::{RoundData, load_round, map_of, replay, round_dir, round_sweep, rule};
use std::path::Path;

/// Checks `dir` for the map `sweep` and starts it if new; returns its manifest. A map with
/// rounds that is not done needs `resume`.
pub(crate) fn init(dir: &Path, sweep: &Sweep, resume: bool) -> Result<MapManifest> {
    map_of(sweep)?;
    match MapManifest::read(dir)? {
        Some(m) if m.spec_hash == sweep.hash => {
            if !m.done && !m.rounds.is_empty() && !resume {
                return Err(Error::file(dir, "holds an unfinished run of this map; pass --resume to continue it"));
            }
            Ok(m)
        }
        // (A table body's changed file is named.)
        Some(m) => {
            let given = sweep.recorded(dir);
            Err(crate::body::tablebody::changed_between(&m.spec, &given, dir).unwrap_or_else(|| {
                let keys = crate::spec::differences(&m.spec, &given);
                Error::file(
                    dir,
                    format!(
                        "holds another map ({:?}, spec hash {}{keys}); choose another --out folder",
                        m.name,
                        crate::store::seal::short_hash(&m.spec_hash, 12)
                    ),
                )
            }))
        }
        None => {
            if dir.exists() {
                let rd = std::fs::read_dir(dir).map_err(|e| Error::file(dir, e))?;
                if let Some(e) = rd.flatten().next() {
                    return Err(Error::file(
                        dir,
                        format!(
                            "is not empty and holds no map (it has {:?}); choose a new or empty --out folder",
                            e.file_name()
                        ),
                    ));
                }
            }
            std::fs::create_dir_all(dir).map_err(|e| Error::file(dir, format!("cannot create: {e}")))?;
            let m = MapManifest::new(sweep, dir);
            m.write(dir)?;
            Ok(m)
        }
    }
}

/// The map manifest of `dir`, or an error saying how to start one.
pub(crate) fn open(dir: &Path) -> Result<MapManifest> {
    MapManifest::read(dir)?.ok_or_else(|| {
        Error::file(dir, "is not a map folder; start one with `crossanchor sweep SPEC --out DIR` (a spec with [map]) or `crossanchor map plan DIR --spec SPEC`")
    })
}

/// What [`plan`] found or did.
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum Step {
    /// Round `number` is planned and waits for its runs (`started`: some chunks are done).
    Round { number: u64, points: u64, runs: u64, started: bool },
    /// The map is done: its rounds and runs.
    Done { rounds: u64, runs: u64 },
}

impl std::fmt::Display for Step {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Step::Round { number, points, runs, .. } => write!(f, "round {number}: {points} points, {runs} runs"),
            Step::Done { rounds, runs } => write!(f, "done: {rounds} rounds, {runs} runs"),
        }
    }
}

/// Merges the last round if all its chunks are there, then plans the next round (writing its
/// folder's manifest), or when nothing is left writes the final tables. Idempotent: a planned
/// round that is not finished is returned again. Holds the map folder's lock.
pub(crate) fn plan(dir: &Path) -> Result<Step> {
    open(dir)?;
    let _lock = crate::store::lock::acquire(dir, crate::store::lock::Scope::Folder)?;
    let mut mm = open(dir)?;
    crate::store::repair::remove_dead_temporaries(dir);
    let sweep = mm.sweep(dir)?;
    let m = map_of(&sweep)?;
    if mm.done {
        return Ok(Step::Done { rounds: mm.rounds.len() as u64, runs: mm.runs() });
    }
    if let Some(last) = mm.rounds.last().filter(|r| r.status == PLANNED).cloned() {
        let rd = round_dir(dir, last.number);
        let rs = load_round(&rd)?;
        if !crate::sweep::is_complete(&rd, &rs) {
            let want = crate::sweep::manifest_for(&rs, &rd);
            let done = crate::sweep::finished(&rd, &want.plan);
            if done < want.plan.chunks {
                return Ok(Step::Round {
                    number: last.number,
                    points: last.points,
                    runs: last.runs,
                    started: done > 0,
                });
            }
            crate::sweep::merge_locked(&rd, &crate::sweep::merge::no_hint)?;
        }
        mm.rounds.last_mut().expect("a last round").status = MERGED.into();
        mm.write(dir)?;
    }
    let (state, rounds) = replay(dir, &mm, &sweep)?;
    let next = if mm.rounds.is_empty() {
        let grid = m.grid();
        Some(Planned { points: grid.coarse_points().into_iter().map(|f| (f, 0)).collect(), cells: grid.coarse_cells() })
    } else {
        plan::next_round(&m.grid(), &rule(m), &state.cells, &state.counts, m.max_runs.saturating_sub(state.spent))
    };
    let Some(next) = next else {
        tables::write_all(dir, &mm, &sweep, &state, &rounds)?;
        mm.done = true;
        mm.write(dir)?;
        return Ok(Step::Done { rounds: mm.rounds.len() as u64, runs: mm.runs() });
    };
    let number = mm.rounds.len() as u64;
    let rs = round_sweep(&sweep, number, &next.points)?;
    let rd = round_dir(dir, number);
    std::fs::create_dir_all(&rd).map_err(|e| Error::file(&rd, format!("cannot create: {e}")))?;
    crate::sweep::manifest_for(&rs, &rd).write(&rd)?;
    let (points, runs) = (rs.points.len() as u64, rs.runs());
    mm.rounds.push(RoundEntry { number, points, runs, status: PLANNED.into() });
    mm.write(dir)?;
    Ok(Step::Round { number, points, runs, started: false })
}

/// The state of a map folder's merged rounds (for the tables and the report).
pub(crate) fn state(dir: &Path) -> Result<(MapManifest, Sweep, State, Vec<RoundData>)> {
    let mm = open(dir)?;
    let sweep = mm.sweep(dir)?;
    let (st, rounds) = replay(dir, &mm, &sweep)?;
    Ok((mm, sweep, st, rounds))
}

/// Runs (its shard of) round `number` of the map in `dir` into its folder, as a sweep; an
/// unsharded run merges it. Fails unless the round is planned and not yet merged.
pub(crate) fn run_round(
    dir: &Path,
    number: u64,
    opts: crate::sweep::Options,
    stop: &crate::sweep::stop::StopFlag,
) -> Result<crate::sweep::Summary> {
    let mm = open(dir)?;
    match mm.rounds.iter().find(|r| r.number == number) {
        None => {
            return Err(Error::config(
                "--round",
                format!(
                    "round {number} is not planned (the map has {} rounds); run `crossanchor map plan` first",
                    mm.rounds.len()
                ),
            ));
        }
        Some(r) if r.status == MERGED => {
            return Err(Error::config(
                "--round",
                format!("round {number} is already merged; run `crossanchor map plan`"),
            ));
        }
        Some(_) => {}
    }
    let rd = round_dir(dir, number);
    crate::sweep::run_sweep_until(&load_round(&rd)?, &rd, opts, stop)
}

/// Runs every round of the map in `dir` here (planning, running, merging) until it is done.
/// `stop` stops it between chunks; it then resumes where it stopped.
pub(crate) fn run_local(dir: &Path, progress: bool, stop: &crate::sweep::stop::StopFlag) -> Result<Step> {
    loop {
        match plan(dir)? {
            done @ Step::Done { .. } => return Ok(done),
            Step::Round { number, .. } => {
                let opts = crate::sweep::Options {
                    shard: crate::store::plan::Shard::ALL,
                    resume: true,
                    extend: false,
                    progress,
                };
                run_round(dir, number, opts, stop)?;
            }
        }
    }
}

/// Writes the final tables of the merged rounds of `dir` (under its lock); whether the map is
/// done.
pub(crate) fn finish(dir: &Path) -> Result<bool> {
    open(dir)?;
    let _lock = crate::store::lock::acquire(dir, crate::store::lock::Scope::Folder)?;
    let mm = open(dir)?;
    let sweep = mm.sweep(dir)?;
    let (state, rounds) = replay(dir, &mm, &sweep)?;
    tables::write_all(dir, &mm, &sweep, &state, &rounds)?;
    Ok(mm.done)
}

/// What a map has spent and found, for `report`.
#[derive(Debug, Clone)]
pub(crate) struct Spent {
    pub(crate) name: String,
    pub(crate) rounds: u64,
    pub(crate) done: bool,
    pub(crate) runs: u64,
    /// Trials simulated over the merged rounds' runs.
    pub(crate) trials: u64,
    /// `run.trials` of the spec (the planned trials of a run).
    pub(crate) trials_per_run: u64,
    /// Runs of the full grid at `max_replicates`.
    pub(crate) dense_runs: u64,
    pub(crate) measured: u64,
    pub(crate) above: u64,
    pub(crate) below: u64,
    pub(crate) undecided: u64,
    pub(crate) boundary: u64,
}

/// The runs and trials of the merged rounds of `dir`, and the finest points by class.
pub(crate) fn spent(dir: &Path) -> Result<Spent> {
    let (mm, sweep, state, rounds) = state(dir)?;
    let m = map_of(&sweep)?;
    let mut trials = 0;
    for r in &rounds {
        let col = r.runs.column(crate::schema::col::TRIALS).map_err(|e| Error::polars("reading trials", e))?;
        trials += col.u64().map_err(|e| Error::polars("reading trials", e))?.iter().flatten().sum::<u64>();
    }
    let (grid, rule) = (m.grid(), rule(m));
    let view = tables::MapView::new(&grid, &rule, &state);
    let count = |c: plan::Class| view.class.iter().filter(|&&k| k == c).count() as u64;
    Ok(Spent {
        name: mm.name.clone(),
        rounds: rounds.len() as u64,
        done: mm.done,
        runs: state.spent,
        trials,
        trials_per_run: sweep.run.trials,
        dense_runs: m.dense_runs(),
        measured: state.counts.len() as u64,
        above: count(plan::Class::Above),
        below: count(plan::Class::Below),
        undecided: count(plan::Class::Undecided),
        boundary: view.boundary_cells().len() as u64,
    })
}
