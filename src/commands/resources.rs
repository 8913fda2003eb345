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

/// Sets the size of rayon's global pool (once per process): at most this machine's CPUs
/// unless `force`.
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
        rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build_global()
            .map_err(|e| Error::config("--threads", e.to_string()))?;
    }
    Ok(())
}
