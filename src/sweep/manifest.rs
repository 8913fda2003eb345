//! The sweep folder's manifest: a copy of the effective spec, its hash, the engine version, the
//! git commit where known, and the chunk plan. Resume, shards and merge check it.

use super::plan::ChunkPlan;
use crate::error::{Error, Result};
use crate::fsutil::write_atomic;
use crate::schema::MANIFEST;
use serde::{Deserialize, Serialize};
use std::path::Path;

pub const ENGINE_VERSION: &str = env!("CARGO_PKG_VERSION");

/// The git commit the binary was built from, when the build saw a git checkout.
pub fn git_commit() -> &'static str {
    option_env!("CROSSANCHOR_GIT_COMMIT").unwrap_or("unknown")
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Manifest {
    pub name: String,
    pub description: String,
    pub spec_hash: String,
    pub engine_version: String,
    pub git_commit: String,
    pub body: String,
    pub points: u64,
    pub replicates: u64,
    pub axes: Vec<String>,
    /// `"log"` or `"linear"` for each of `axes`.
    pub scales: Vec<String>,
    pub plan: ChunkPlan,
    pub spec: String,
}

impl Manifest {
    pub fn path(dir: &Path) -> std::path::PathBuf {
        dir.join(MANIFEST)
    }

    pub fn read(dir: &Path) -> Result<Option<Manifest>> {
        let p = Self::path(dir);
        if !p.exists() {
            return Ok(None);
        }
        let s = std::fs::read_to_string(&p).map_err(|e| Error::file(&p, format!("cannot read: {e}")))?;
        toml::from_str(&s)
            .map(Some)
            .map_err(|e| Error::file(&p, format!("not a crossanchor manifest: {}", e.message())))
    }

    pub fn write(&self, dir: &Path) -> Result<()> {
        let s = toml::to_string(self).map_err(|e| Error::file(Self::path(dir), e))?;
        write_atomic(&Self::path(dir), |w| w.write_all(s.as_bytes()))
    }

    /// Whether `other` describes the same sweep (spec, engine and chunk plan; the commit may
    /// differ).
    pub fn same_sweep(&self, other: &Manifest) -> bool {
        self.spec_hash == other.spec_hash && self.engine_version == other.engine_version && self.plan == other.plan
    }
}
