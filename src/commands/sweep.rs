//! `crossanchor sweep` and `crossanchor merge`.

use super::resources::{set_threads, slurm_shard};
use crate::cli::SweepArgs;
use crate::error::Result;
use crate::store::plan::{Shard, ShardChoice};
use crate::sweep::stop::StopFlag;
use crate::sweep::{Options, merge_locked, run_sweep_until};
use std::path::Path;

pub(crate) fn sweep(a: &SweepArgs) -> Result<()> {
    let sweep = crate::spec::load_with(&a.spec, &a.set, &a.limits.limits(a.max_runs))?;
    if sweep.map.is_some() {
        return crate::commands::map::sweep_map(&sweep, a);
    }
    let (shard, slurm_threads) = match a.shard {
        None => (Shard::ALL, None),
        Some(ShardChoice::Auto) => slurm_shard(|k| std::env::var(k).ok())?,
        Some(ShardChoice::Only(s)) => (s, None),
    };
    // Slurm's CPUs per task are the task's own: only an explicit --threads is checked.
    set_threads(a.threads.or(slurm_threads), a.force_threads || a.threads.is_none())?;
    let stop = StopFlag::on_signals()?;
    crate::sweep::stop::continue_with(format!(
        "crossanchor sweep {} --out {} --resume",
        a.spec.display(),
        a.out.display()
    ));
    let opts = Options { shard, resume: a.resume, progress: !a.quiet };
    let s = run_sweep_until(&sweep, &a.out, opts, &stop).map_err(|e| {
        e.with_resume(format!("crossanchor sweep {} --out {} --resume", a.spec.display(), a.out.display()))
    })?;
    if a.quiet {
        return Ok(());
    }
    if s.already_complete {
        eprintln!("{}: already complete in {} (nothing to do)", sweep.name, a.out.display());
    } else if let Some(m) = &s.merged {
        eprintln!(
            "{}: {} runs, {} converged, {} diverged; tables in {} (this call ran {} runs, {} trials, in {:.1} s)",
            sweep.name,
            m.runs,
            m.converged,
            m.diverged,
            a.out.display(),
            s.runs_run,
            s.trials_run,
            s.seconds
        );
    } else {
        eprintln!(
            "{}: shard {shard} ran {} of {} chunks; run `crossanchor merge {}` once every shard is done",
            sweep.name,
            s.chunks_run,
            s.chunks_total,
            a.out.display()
        );
        if s.chunks_total < shard.count {
            eprintln!(
                "note: the sweep has only {} chunks for {} shards, so some shards have nothing to do; split it finer with --set run.chunk_runs=R",
                s.chunks_total, shard.count
            );
        }
    }
    Ok(())
}

pub(crate) fn merge(dir: &Path) -> Result<()> {
    // The missing-chunks error also names the Slurm array tasks to resubmit, where the folder
    // was prepared by `crossanchor slurm`.
    let m = merge_locked(dir, &crate::slurm::rerun_hint)?;
    eprintln!("merged {} runs ({} converged, {} diverged) into {}", m.runs, m.converged, m.diverged, dir.display());
    Ok(())
}
