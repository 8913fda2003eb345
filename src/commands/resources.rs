//! What a command may use of the machine: the size of rayon's pool (`--threads`), and the shard
//! and CPUs of a Slurm array task (`--shard auto`).

use crate::error::{Error, Result};
use crate::store::plan::Shard;

/// The shard and thread count of `--shard auto`, from Slurm's environment.
pub(crate) fn slurm_shard(env: impl Fn(&str) -> Option<String>) -> Result<(Shard, Option<usize>)> {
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

/// Threads per CPU that `--force-threads` allows at most.
const FORCED_PER_CPU: usize = 8;
/// ... and at least this many, on any machine.
const FORCED_MIN: usize = 16;

/// The most threads a command runs, even with `--force-threads`: spawning more only costs
/// memory and time (100,000 were still being spawned after 8 s).
fn ceiling(cpus: usize) -> usize {
    (cpus * FORCED_PER_CPU).max(FORCED_MIN)
}

/// Sets the size of rayon's global pool (once per process): at most this machine's CPUs
/// unless `force`, and never beyond [`ceiling`].
pub(crate) fn set_threads(n: Option<usize>, force: bool) -> Result<()> {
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
        let ceiling = ceiling(cpus);
        if n > ceiling {
            return Err(Error::config(
                "--threads",
                format!(
                    "{n} is beyond the ceiling of {ceiling} threads ({FORCED_PER_CPU} per CPU, at least {FORCED_MIN}), which --force-threads does not lift"
                ),
            ));
        }
        rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build_global()
            .map_err(|e| Error::config("--threads", e.to_string()))?;
    }
    Ok(())
}
