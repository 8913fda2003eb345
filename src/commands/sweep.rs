//! `crossanchor sweep` and `crossanchor merge`.

use crate::cli::SweepArgs;
use crate::error::{Error, Result};
use crate::sweep::plan::{Shard, ShardChoice};
use crate::sweep::stop::StopFlag;
use crate::sweep::{Options, merge_locked, run_sweep_until};
use std::path::Path;

/// The shard and thread count of `--shard auto`, from Slurm's environment.
pub fn slurm_shard(env: impl Fn(&str) -> Option<String>) -> Result<(Shard, Option<usize>)> {
    let get = |k: &str| -> Result<u64> {
        let v = env(k).ok_or_else(|| {
            Error::config(
                "--shard auto",
                format!("{k} is not set: --shard auto only works inside a Slurm array job; use --shard K/N elsewhere"),
            )
        })?;
        v.trim().parse().map_err(|_| Error::config("--shard auto", format!("{k}={v:?} is not a whole number")))
    };
    let index = get("SLURM_ARRAY_TASK_ID")?;
    let count = get("SLURM_ARRAY_TASK_COUNT")?;
    if index >= count {
        return Err(Error::config(
            "--shard auto",
            format!("SLURM_ARRAY_TASK_ID={index} is not below SLURM_ARRAY_TASK_COUNT={count}"),
        ));
    }
    let threads = env("SLURM_CPUS_PER_TASK").and_then(|v| v.trim().parse().ok());
    Ok((Shard { index, count }, threads))
}

/// Sets the size of rayon's global pool (once per process): at most this machine's CPUs
/// unless `force`.
pub fn set_threads(n: Option<usize>, force: bool) -> Result<()> {
    if let Some(n) = n {
        if n == 0 {
            return Err(Error::config("--threads", "must be >= 1"));
        }
        let cpus = std::thread::available_parallelism().map_or(1, |c| c.get());
        if n > cpus && !force {
            return Err(Error::config(
                "--threads",
                format!("{n} is more than the {cpus} CPUs this process may use; pass --force-threads to run that many"),
            ));
        }
        rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build_global()
            .map_err(|e| Error::config("--threads", e.to_string()))?;
    }
    Ok(())
}

pub fn sweep(a: &SweepArgs) -> Result<()> {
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
            "{}: {} runs, {} converged, {} diverged; tables in {}",
            sweep.name,
            m.runs,
            m.converged,
            m.diverged,
            a.out.display()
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

pub fn merge(dir: &Path) -> Result<()> {
    // The missing-chunks error also names the Slurm array tasks to resubmit, where the folder
    // was prepared by `crossanchor slurm`.
    let m = merge_locked(dir, &crate::slurm::rerun_hint)?;
    eprintln!("merged {} runs ({} converged, {} diverged) into {}", m.runs, m.converged, m.diverged, dir.display());
    Ok(())
}
