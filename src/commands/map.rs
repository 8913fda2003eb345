//! `crossanchor map plan|run|finish`, and `crossanchor sweep` of a spec with `[map]`, which
//! runs every round here with the same functions.

use crate::cli::{MapCommand, SweepArgs};
use crate::commands::resources::{set_threads, slurm_shard};
use crate::error::{Error, Result};
use crate::map::{self, Step};
use crate::spec::Sweep;
use crate::store::plan::{Shard, ShardChoice};
use crate::sweep::stop::StopFlag;
use std::path::Path;

/// `crossanchor sweep SPEC --out DIR` of a map spec: all rounds, here.
/// `sweep` into map folder `out` (continuing it with `resume`), with `a`'s other options.
pub(crate) fn sweep_map(sweep: &Sweep, out: &Path, resume: bool, a: &SweepArgs) -> Result<()> {
    if a.shard.is_some() {
        return Err(Error::config(
            "--shard",
            "a map runs its rounds' shards with `crossanchor map run DIR --round N --shard K/M`; leave --shard out to run it here",
        ));
    }
    set_threads(a.threads, a.force_threads)?;
    a.limits.check_memory(sweep)?;
    let stop = StopFlag::on_signals()?;
    let mm = if a.extend { map::extend::extend(out, sweep)? } else { map::init(out, sweep, resume)? };
    if mm.done && !a.quiet {
        eprintln!("{}: map already complete in {} (nothing to do)", sweep.name, out.display());
    }
    if mm.done {
        return Ok(());
    }
    let step = map::run_local(out, !a.quiet, &stop)
        .map_err(|e| e.with_resume(crate::sweep::resume_command(out, Shard::ALL)))?;
    if !a.quiet {
        let dense = sweep.map.as_ref().map_or(0, |m| m.dense_runs());
        eprintln!(
            "{}: map {step} (the full grid at max_replicates: {dense} runs); tables in {}",
            sweep.name,
            out.display()
        );
    }
    Ok(())
}

pub(crate) fn command(c: MapCommand) -> Result<()> {
    match c {
        MapCommand::Plan { dir, spec, set, max_runs } => plan(&dir, spec.as_deref(), &set, max_runs),
        MapCommand::Run { dir, round, shard, threads, resume, quiet } => {
            let (shard, slurm_threads) = match shard {
                None => (Shard::ALL, None),
                Some(ShardChoice::Auto) => slurm_shard(|k| std::env::var(k).ok())?,
                Some(ShardChoice::Only(s)) => (s, None),
            };
            set_threads(threads.or(slurm_threads), threads.is_none())?;
            let stop = StopFlag::on_signals()?;
            let opts = crate::sweep::Options { shard, resume, extend: false, progress: !quiet };
            let s = map::run_round(&dir, round, opts, &stop).map_err(|e| {
                e.with_resume(format!("crossanchor map run {} --round {round} --resume", dir.display()))
            })?;
            if !quiet {
                let what = if s.merged.is_some() {
                    "merged"
                } else {
                    "run; `crossanchor map plan` merges it once every shard is done"
                };
                eprintln!("round {round}: shard {shard} ran {} of {} chunks ({what})", s.chunks_run, s.chunks_total);
            }
            Ok(())
        }
        MapCommand::Compare { map, dense } => {
            crate::commands::output::emit(&map::compare::render(&map::compare::compare(&map, &dense)?))
        }
        MapCommand::Finish { dir } => {
            let done = map::finish(&dir)?;
            let note = if done { "" } else { " (the map is not done: the tables hold its merged rounds so far)" };
            eprintln!("wrote the map's tables in {}{note}", dir.display());
            Ok(())
        }
    }
}

/// `crossanchor map plan DIR [--spec SPEC]`.
fn plan(dir: &Path, spec: Option<&Path>, set: &[String], max_runs: u64) -> Result<()> {
    if let Some(spec) = spec {
        let sweep = crate::spec::load(spec, set, max_runs)?;
        map::init(dir, &sweep, true)?;
    }
    let step = map::plan(dir)?;
    if let Step::Round { number, started: true, .. } = step {
        return Err(Error::file(
            map::rounds::round_dir(dir, number),
            format!(
                "round {number} is not finished: run its missing shards with `crossanchor map run {} --round {number} --shard K/N`, then plan again",
                dir.display()
            ),
        ));
    }
    crate::commands::output::emit(&format!("{step}\n"))
}
