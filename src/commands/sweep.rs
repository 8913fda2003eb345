//! `crossanchor sweep` and `crossanchor merge`.

use super::resources::{set_threads, slurm_shard};
use crate::cli::SweepArgs;
use crate::error::{Error, Result};
use crate::spec::Sweep;
use crate::store::plan::{Shard, ShardChoice};
use crate::sweep::stop::StopFlag;
use crate::sweep::{Options, merge_locked, resume_command, run_sweep_until};
use std::path::{Path, PathBuf};

/// What `crossanchor sweep` is asked to run: the sweep, its folder, and whether to resume.
pub(crate) struct Target {
    pub(crate) sweep: Sweep,
    pub(crate) out: PathBuf,
    pub(crate) resume: bool,
}

/// The sweep and folder of `a`: the spec file with its overrides, or with `--resume DIR` and no
/// spec, the effective spec the folder recorded. A spec given with `--resume` must be the
/// recorded one (the run refuses another, naming the keys that differ).
pub(crate) fn target(a: &SweepArgs) -> Result<Target> {
    let out = match (&a.resume, &a.out) {
        (Some(Some(d)), Some(o)) if d != o => {
            return Err(Error::config(
                "--resume",
                format!("names {} but --out names {}; give the folder once", d.display(), o.display()),
            ));
        }
        (Some(Some(d)), _) => d.clone(),
        (_, Some(o)) => o.clone(),
        (_, None) => {
            return Err(Error::config(
                "--out",
                "missing: give the output folder, or --resume DIR to continue the sweep in DIR",
            ));
        }
    };
    if a.extend && a.spec.is_none() {
        return Err(Error::config(
            "--extend",
            "needs the spec file of the larger sweep: `sweep SPEC --out DIR --extend`",
        ));
    }
    let resume = a.resume.is_some() || a.extend;
    let sweep = match &a.spec {
        Some(spec) => crate::spec::load_with(spec, &a.set, &a.limits.limits(a.max_runs))?,
        None if !resume => {
            return Err(Error::config(
                "SPEC",
                "missing: give the spec file, or --resume DIR to continue the sweep DIR recorded",
            ));
        }
        None if !a.set.is_empty() => {
            return Err(Error::config(
                "--set",
                "needs the spec file: `--resume DIR` alone runs the spec the folder recorded, overrides and all",
            ));
        }
        None => recorded_sweep(&out)?,
    };
    Ok(Target { sweep, out, resume })
}

/// The sweep folder's (or map folder's) recorded effective spec, parsed as a file of the folder
/// (a table body's path is relative to it).
fn recorded_sweep(dir: &Path) -> Result<Sweep> {
    let path = dir.join(crate::store::layout::MANIFEST);
    if !path.exists() {
        return Err(Error::file(
            dir,
            "holds no sweep to resume (no manifest.toml); start one with `crossanchor sweep SPEC --out DIR`",
        ));
    }
    let text = std::fs::read_to_string(&path).map_err(|e| Error::file(&path, format!("cannot read: {e}")))?;
    let spec = toml::from_str::<toml::Table>(&text)
        .ok()
        .and_then(|t| t.get("spec").and_then(toml::Value::as_str).map(str::to_string))
        .ok_or_else(|| {
            Error::file(&path, "records no spec; continue it with `crossanchor sweep SPEC --out DIR --resume`")
        })?;
    crate::spec::parse_with(&spec, &path, &[], &crate::spec::Limits::NONE)
}

pub(crate) fn sweep(a: &SweepArgs) -> Result<()> {
    let t = target(a)?;
    let (sweep, out) = (&t.sweep, &t.out);
    if sweep.map.is_some() {
        return crate::commands::map::sweep_map(sweep, out, t.resume, a);
    }
    let (shard, slurm_threads) = match a.shard {
        None => (Shard::ALL, None),
        Some(ShardChoice::Auto) => slurm_shard(|k| std::env::var(k).ok())?,
        Some(ShardChoice::Only(s)) => (s, None),
    };
    // Slurm's CPUs per task are the task's own: only an explicit --threads is checked. Without
    // a thread count, a sweep whose buffers would not fit the memory cap on every CPU runs on
    // fewer (its tables do not depend on the threads; its chunk plan, part of the folder, stays).
    let requested = a.threads.or(slurm_threads);
    let cpus = std::thread::available_parallelism().map_or(1, |c| c.get());
    let fitted = if requested.is_none() { a.limits.threads_within_cap(sweep, cpus) } else { None };
    set_threads(requested.or(fitted.map(|f| f.threads)), a.force_threads || a.threads.is_none())?;
    if let Some(f) = fitted
        && !a.quiet
    {
        eprintln!("{f}");
    }
    let estimated = a.limits.check_memory(sweep)?;
    let stop = StopFlag::on_signals()?;
    // What a signal that ends the process at once says to continue (the engine's own stop
    // names the shard the same way).
    crate::sweep::stop::continue_with(match a.shard {
        Some(ShardChoice::Auto) => format!("{} --shard auto", resume_command(out, Shard::ALL)),
        _ => resume_command(out, shard),
    });
    let opts = Options { shard, resume: t.resume, extend: a.extend, progress: !a.quiet };
    // The engine's hint names the shard; `--shard auto` stays `auto` (a resubmitted array task
    // reads its own).
    let s = run_sweep_until(sweep, out, opts, &stop).map_err(|e| match a.shard {
        Some(ShardChoice::Auto) => e.with_resume(format!("{} --shard auto", resume_command(out, Shard::ALL))),
        _ => e,
    })?;
    if a.quiet {
        return Ok(());
    }
    if s.already_complete {
        eprintln!("{}: already complete in {} (nothing to do)", sweep.name, out.display());
    } else if let Some(m) = &s.merged {
        eprintln!(
            "{}: {} runs, {} converged, {} diverged; tables in {} (this call ran {} runs, {} trials, in {:.1} s{})",
            sweep.name,
            m.runs,
            m.converged,
            m.diverged,
            out.display(),
            s.runs_run,
            s.trials_run,
            s.seconds,
            super::output::memory_note(estimated).map_or(String::new(), |n| format!(", {n}"))
        );
    } else {
        eprintln!(
            "{}: shard {shard} ran {} of {} chunks; run `crossanchor merge {}` once every shard is done",
            sweep.name,
            s.chunks_run,
            s.chunks_total,
            out.display()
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
