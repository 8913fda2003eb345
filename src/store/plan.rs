//! The chunk plan: runs are numbered point-major (`run = point * replicates + replicate`) and cut
//! into equal chunks; a shard `K/N` owns the chunks `c` with `c % N == K`.

use crate::error::{Error, Result};
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct ChunkPlan {
    pub(crate) runs: u64,
    pub(crate) chunk_runs: u64,
    pub chunks: u64,
}

impl ChunkPlan {
    /// The default plan: chunks of at least `runs / 64` runs (so a sweep has at most 64 chunks
    /// to share among threads and shards) and at least 5 * 10^7 / `trials` runs (so that short
    /// runs are not dominated by writing and merging parts: each chunk costs a few ms), at most
    /// 1024 runs each (memory stays bounded by one chunk per thread). `chunk_runs` overrides it.
    pub(crate) fn new(runs: u64, trials: u64, chunk_runs: Option<u64>) -> Self {
        let auto = runs.div_ceil(64).max(50_000_000u64.div_ceil(trials.max(1))).min(1024);
        let chunk_runs = chunk_runs.unwrap_or(auto).clamp(1, runs.max(1));
        Self { runs, chunk_runs, chunks: runs.div_ceil(chunk_runs) }
    }

    /// The runs of chunk `c`.
    pub(crate) fn range(&self, c: u64) -> std::ops::Range<u64> {
        let lo = c * self.chunk_runs;
        lo..(lo + self.chunk_runs).min(self.runs)
    }
}

/// Which chunks a process runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    pub(crate) index: u64,
    pub(crate) count: u64,
}

impl Shard {
    pub const ALL: Shard = Shard { index: 0, count: 1 };

    pub(crate) fn owns(&self, chunk: u64) -> bool {
        chunk % self.count == self.index
    }

    /// The shard that owns `chunk` when the sweep is split `count` ways.
    pub(crate) fn of(chunk: u64, count: u64) -> u64 {
        chunk % count
    }
}

impl std::str::FromStr for Shard {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        let bad =
            || Error::config("--shard", format!("expected K/N with 0 <= K < N (for example 0/4) or auto, got {s:?}"));
        let (k, n) = s.split_once('/').ok_or_else(bad)?;
        let (index, count): (u64, u64) = (k.trim().parse().map_err(|_| bad())?, n.trim().parse().map_err(|_| bad())?);
        if count == 0 || index >= count {
            return Err(bad());
        }
        Ok(Shard { index, count })
    }
}

/// What `--shard` asks for: one shard `K/N`, or `auto`, Slurm's array task.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum ShardChoice {
    Only(Shard),
    Auto,
}

impl std::str::FromStr for ShardChoice {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        if s == "auto" { Ok(ShardChoice::Auto) } else { s.parse().map(ShardChoice::Only) }
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}
