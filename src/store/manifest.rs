//! The sweep folder's manifest: a copy of the effective spec, its hash, the engine version, the
//! git commit where known, and the chunk plan. Resume, shards and merge check it.

use super::layout::MANIFEST;
use super::plan::ChunkPlan;
use crate::body::BodyKind;
use crate::error::{Error, Result};
use crate::fsutil::write_atomic;
use serde::{Deserialize, Serialize};
use std::path::Path;

pub(crate) const ENGINE_VERSION: &str = env!("CARGO_PKG_VERSION");

/// The git commit the binary was built from, when the build saw a git checkout.
pub(crate) fn git_commit() -> &'static str {
    option_env!("CROSSANCHOR_GIT_COMMIT").unwrap_or("unknown")
}

/// Spacing of a range axis (a list axis is `linear`); stored by name in the manifest.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub(crate) enum Scale {
    #[default]
    Linear,
    Log,
}

impl Scale {
    pub(crate) fn name(self) -> &'static str {
        match self {
            Scale::Linear => "linear",
            Scale::Log => "log",
        }
    }
}

impl std::fmt::Display for Scale {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Manifest {
    pub(crate) name: String,
    pub(crate) description: String,
    pub spec_hash: String,
    pub(crate) engine_version: String,
    pub(crate) git_commit: String,
    /// Stored by name (`"slide1d"`, `"arm2d"`).
    #[serde(with = "body_name")]
    pub(crate) body: BodyKind,
    pub(crate) points: u64,
    pub(crate) replicates: u64,
    pub(crate) axes: Vec<String>,
    /// The spacing of each of `axes` (`"log"` or `"linear"`).
    pub(crate) scales: Vec<Scale>,
    pub plan: ChunkPlan,
    /// The effective spec, as run: the spec file with its `--set` overrides applied (`sweep
    /// --resume DIR` runs it).
    pub(crate) spec: String,
    /// The `--set` overrides the spec file was run with (already applied in `spec`).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub(crate) overrides: Vec<String>,
}

impl Manifest {
    pub(crate) fn path(dir: &Path) -> std::path::PathBuf {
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

    pub(crate) fn write(&self, dir: &Path) -> Result<()> {
        let s = toml::to_string(self).map_err(|e| Error::file(Self::path(dir), e))?;
        write_atomic(&Self::path(dir), |w| w.write_all(s.as_bytes()))
    }

    /// Whether `other` describes the same sweep (spec, engine and chunk plan; the commit may
    /// differ).
    pub(crate) fn same_sweep(&self, other: &Manifest) -> bool {
        self.spec_hash == other.spec_hash && self.engine_version == other.engine_version && self.plan == other.plan
    }
}

/// A body kind as its name, the form the manifest stores.
mod body_name {
    use crate::body::BodyKind;
    use serde::{Deserialize, Deserializer, Serializer};

    pub(crate) fn serialize<S: Serializer>(kind: &BodyKind, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(kind.name())
    }

    pub(crate) fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<BodyKind, D::Error> {
        let name = String::deserialize(d)?;
        name.parse().map_err(|e: crate::error::Error| serde::de::Error::custom(e.to_string()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every committed sweep manifest (a map's rounds' too) parses into its typed fields and
    /// writes back as the same text.
    #[test]
    fn committed_manifests_round_trip_unchanged() {
        let results = Path::new(env!("CARGO_MANIFEST_DIR")).join("results");
        let mut seen = 0;
        let mut dirs: Vec<std::path::PathBuf> =
            std::fs::read_dir(&results).unwrap().map(|e| e.unwrap().path()).collect();
        // A map folder's own manifest is a map's; its rounds are sweep folders.
        let maps: Vec<_> = dirs.iter().filter(|d| d.join("rounds").is_dir()).cloned().collect();
        dirs.retain(|d| !d.join("rounds").is_dir());
        for m in maps {
            dirs.extend(std::fs::read_dir(m.join("rounds")).unwrap().map(|e| e.unwrap().path()));
        }
        for dir in dirs {
            let Some(m) = Manifest::read(&dir).unwrap() else { continue };
            let text = std::fs::read_to_string(Manifest::path(&dir)).unwrap();
            assert_eq!(toml::to_string(&m).unwrap(), text, "{}", dir.display());
            seen += 1;
        }
        assert!(seen >= 5, "only {seen} manifests under results/");
    }
}
