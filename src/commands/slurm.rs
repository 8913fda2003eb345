//! `crossanchor slurm`: prepares a sweep folder for a Slurm job array and writes its scripts;
//! for a map (a spec with `[map]`), a map folder and the scripts of its job chain.

use crate::cli::SlurmArgs;
use crate::error::{Error, Result};
use crate::slurm::{CHAIN_DONE, Job, JobOptions, LOGS_DIR};
use crate::spec::Sweep;
use crate::sweep::manifest_for;
use std::path::{Path, PathBuf};

fn absolute(p: &Path, what: &str) -> Result<PathBuf> {
    std::path::absolute(p).map_err(|e| Error::config(what, format!("{}: {e}", p.display())))
}

fn write_file(path: &Path, text: &str, mode: u32) -> Result<()> {
    crate::fsutil::write_atomic(path, |w| w.write_all(text.as_bytes()))?;
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(path, std::fs::Permissions::from_mode(mode)).map_err(|e| Error::file(path, e))?;
    }
    #[cfg(not(unix))]
    let _ = mode;
    Ok(())
}

fn mkdir(p: &Path) -> Result<()> {
    std::fs::create_dir_all(p).map_err(|e| Error::file(p, format!("cannot create: {e}")))
}

fn count(n: u64, what: &str) -> String {
    format!("{n} {what}{}", if n == 1 { "" } else { "s" })
}

/// The job of `a`'s flags for `sweep`, in the folder `dir`.
fn job(a: &SlurmArgs, sweep: &Sweep, dir: &Path) -> Result<Job> {
    let bin = match &a.bin {
        Some(b) => {
            let b = absolute(b, "--bin")?;
            if !b.is_file() {
                return Err(Error::config("--bin", format!("{} is not a file", b.display())));
            }
            b
        }
        None => std::env::current_exe()
            .map_err(|e| Error::config("--bin", format!("cannot find this binary's path ({e}); pass --bin PATH")))?,
    };
    let max_runs = (a.max_runs != crate::spec::DEFAULT_MAX_RUNS).then_some(a.max_runs);
    let opts = JobOptions {
        tasks: a.tasks,
        max_parallel: a.max_parallel,
        max_array_size: Some(a.max_array_size),
        partition: a.partition.clone(),
        time: a.time.clone(),
        cpus_per_task: a.cpus_per_task,
        max_runs,
    };
    Job::new(&sweep.name, &bin, dir, &opts)
}

pub(crate) fn slurm(a: &SlurmArgs) -> Result<()> {
    let sweep = crate::spec::load(&a.spec, &a.set, a.max_runs)?;
    let dir = absolute(&a.out, "--out")?;
    let job = job(a, &sweep, &dir)?;
    let want = manifest_for(&sweep, &dir);
    // The jobs run the copy of the effective spec; it must be this same sweep.
    let spec_dir = job.spec_path().parent().map(Path::to_path_buf).unwrap_or_default();
    let recorded = sweep.recorded(&spec_dir);
    let copy = crate::spec::parse(&recorded, &job.spec_path(), &[], a.max_runs)?;
    if copy.hash != sweep.hash {
        return Err(Error::file(
            job.spec_path(),
            "the effective spec does not read back as the same sweep (a bug); please report it",
        ));
    }
    if sweep.map.is_some() {
        return slurm_map(&sweep, &job, &recorded, a.extend);
    }
    if a.extend {
        crate::sweep::extend_folder(&dir, &want)?;
    }
    // The folder must be new, empty, or hold this same sweep (as `crossanchor sweep --out`).
    let has_manifest = crate::sweep::holds_sweep(&dir, &want)?;
    for d in [dir.join(crate::store::layout::PARTS_DIR), dir.join(LOGS_DIR)] {
        mkdir(&d)?;
    }
    if !has_manifest {
        want.write(&dir)?;
    }
    // Record the split now, so that `merge` names missing shards even if no task ever started.
    crate::store::layout::record_split(&dir, job.shards)?;
    let mut job = job;
    if a.extend {
        // The chunks that only carry runs are written here; the array computes the others.
        let carried = crate::sweep::carry_whole_chunks(&sweep, &dir)?;
        let left = crate::sweep::missing_chunks(&dir, &want.plan);
        let mut shards: Vec<u64> = left.iter().map(|&c| crate::store::plan::Shard::of(c, job.shards)).collect();
        shards.dedup();
        job.only_tasks(&shards);
        eprintln!(
            "{}: extended; {carried} chunks carried from the earlier sweep, {} of {} left to run",
            sweep.name,
            left.len(),
            want.plan.chunks
        );
    }
    write_file(&job.spec_path(), &recorded, 0o644)?;
    write_file(&job.sweep_script_path(), &job.sweep_script(), 0o755)?;
    write_file(&job.merge_script_path(), &job.merge_script(), 0o755)?;
    write_file(&job.submit_script_path(), &job.submit_script(), 0o755)?;
    report(&sweep, &job, want.plan.chunks);
    println!("{}", job.submit_command());
    Ok(())
}

/// What `slurm` prepared, on stderr.
fn report(sweep: &Sweep, job: &Job, chunks: u64) {
    let per_task = if job.array == job.shards {
        String::new()
    } else {
        format!(" (up to {} shards per task)", job.shards.div_ceil(job.array))
    };
    eprintln!(
        "{}: {} runs in {}; {} as an array of {}{per_task}, {} each",
        sweep.name,
        sweep.runs(),
        count(chunks, "chunk"),
        count(job.shards, "shard"),
        count(job.array, "task"),
        count(job.cpus_per_task, "CPU")
    );
    if job.shards > chunks {
        eprintln!(
            "warning: only {} to share, so {} will have nothing to do; --tasks {chunks} is enough",
            count(chunks, "chunk"),
            count(job.shards - chunks, "shard")
        );
    }
    eprintln!(
        "wrote {}, {} and {}",
        job.sweep_script_path().display(),
        job.merge_script_path().display(),
        job.submit_script_path().display()
    );
    eprintln!("submit the array and the merge job after it with `{}` or:", job.submit_script_path().display());
}

/// `slurm` of a map spec: starts (or checks) the map folder and writes the chain's scripts.
/// With `extend`, the folder's map grows into `sweep` first (as `sweep SPEC --out DIR
/// --extend`: every round kept, the next ones planned with the new `[map]` values), and the
/// earlier chain's [`CHAIN_DONE`] goes, so that `submit.sh` runs the chain on from its rounds.
fn slurm_map(sweep: &Sweep, job: &Job, recorded: &str, extend: bool) -> Result<()> {
    // The folder must be new, empty, or hold this same map (as `crossanchor sweep --out`).
    let mm = if extend {
        let mm = crate::map::extend::extend(&job.dir, sweep)?;
        let done = job.dir.join(CHAIN_DONE);
        if !mm.done && done.exists() {
            let was = std::fs::read_to_string(&done).unwrap_or_default();
            std::fs::remove_file(&done).map_err(|e| Error::file(&done, format!("cannot remove: {e}")))?;
            eprintln!(
                "{}: extended; the earlier chain ended with {:?}, the next one goes on from its {}",
                sweep.name,
                was.trim(),
                count(mm.rounds.len() as u64, "round")
            );
        }
        mm
    } else {
        crate::map::init(&job.dir, sweep, true)?
    };
    mkdir(&job.dir.join(LOGS_DIR))?;
    write_file(&job.spec_path(), recorded, 0o644)?;
    write_file(&job.round_script_path(), &job.round_script(), 0o755)?;
    write_file(&job.plan_script_path(), &job.plan_script(), 0o755)?;
    write_file(&job.submit_script_path(), &job.chain_submit_script(), 0o755)?;
    let m = sweep.map.as_ref().expect("a map spec");
    let state = if mm.done {
        "done".to_string()
    } else if mm.rounds.is_empty() {
        format!("round 0: {}", count(sweep.points.len() as u64, "point"))
    } else {
        format!("{} planned so far", count(mm.rounds.len() as u64, "round"))
    };
    eprintln!(
        "{}: a map of {} finest points ({state}; the full grid at max_replicates is {} runs); each round runs as an array of up to {} ({} shards), {} each, then a merge-and-plan job",
        sweep.name,
        m.grid().len(),
        m.dense_runs(),
        count(job.array, "task"),
        job.shards,
        count(job.cpus_per_task, "CPU")
    );
    eprintln!(
        "wrote {}, {} and {}",
        job.round_script_path().display(),
        job.plan_script_path().display(),
        job.submit_script_path().display()
    );
    eprintln!("start the chain with (add --wait to wait for the map):");
    println!("{}", job.submit_script_path().display());
    Ok(())
}
