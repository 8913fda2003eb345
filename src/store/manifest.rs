//! The sweep folder's manifest: a copy of the effective spec, its hash, the engine version, the
//! git commit where known, and the chunk plan, under a first line that holds the SHA-256 of the
//! rest (any edit is found). Resume, shards and merge check it; readers learn from it whether the
//! folder was written before seals existed.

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
    /// Written by an engine that seals its tables (its manifest carries its own checksum): then a
    /// missing `tables.sha256` or `[sha256]` section of a chunk is damage, never an old folder.
    #[serde(skip)]
    pub(crate) sealed: bool,
}

/// How a manifest's first line starts: then the SHA-256 of the lines below it.
const SELF_SUM: &str = "# sha256 ";

/// The longest manifest read (a spec is capped far below it).
pub(crate) const MANIFEST_LIMIT: u64 = 16 << 20;

/// `body` under its checksum line, as a manifest is written.
pub(crate) fn with_checksum(body: &str) -> String {
    format!(
        "{SELF_SUM}{} of the lines below: an edit is damage (`--resume` with the same spec rewrites it)\n{body}",
        super::seal::digest_bytes(body.as_bytes())
    )
}

/// The text of the manifest at `path` below its checksum line, which it must match, and whether
/// it had one (`false`: written before seals existed, whose first line is a key). `None` when
/// there is no file. A mismatch, a damaged checksum line or a file that is not a regular one is
/// an error naming the file.
pub(crate) fn read_checked(path: &Path) -> Result<Option<(String, bool)>> {
    if std::fs::symlink_metadata(path).is_err() {
        return Ok(None);
    }
    let text = crate::fsutil::read_regular_text(path, MANIFEST_LIMIT).map_err(|e| match e {
        Error::File { path, msg } => damaged(&path, msg),
        e => e,
    })?;
    // Written before seals: the first line is its first key's (a sweep's name, a map's kind).
    if text.starts_with("name = ") || text.starts_with("kind = ") {
        return Ok(Some((text, false)));
    }
    let (first, body) = text.split_once('\n').unwrap_or((&text, ""));
    let sum = first.strip_prefix(SELF_SUM).and_then(|r| r.get(..64));
    match sum {
        Some(sum) if sum == super::seal::digest_bytes(body.as_bytes()) => Ok(Some((body.to_string(), true))),
        Some(_) => Err(damaged(path, "its checksum does not match its text (it was edited or damaged)")),
        None => Err(damaged(path, "its first line, the checksum, is damaged or missing")),
    }
}

/// A damaged manifest, and what repairs it.
fn damaged(path: &Path, why: impl std::fmt::Display) -> Error {
    Error::file(path, format!("{why}; {REWRITE}"))
}

/// What rewrites a damaged manifest.
pub(crate) const REWRITE: &str =
    "`crossanchor sweep SPEC --out DIR --resume` with the spec that made the folder rewrites it";

impl Manifest {
    pub(crate) fn path(dir: &Path) -> std::path::PathBuf {
        dir.join(MANIFEST)
    }

    pub fn read(dir: &Path) -> Result<Option<Manifest>> {
        let p = Self::path(dir);
        let Some((s, sealed)) = read_checked(&p)? else { return Ok(None) };
        let m: Manifest =
            toml::from_str(&s).map_err(|e| damaged(&p, format!("not a crossanchor manifest: {}", e.message())))?;
        Ok(Some(Manifest { sealed, ..m }))
    }

    pub(crate) fn write(&self, dir: &Path) -> Result<()> {
        let s = toml::to_string(self).map_err(|e| Error::file(Self::path(dir), e))?;
        write_atomic(&Self::path(dir), |w| w.write_all(with_checksum(&s).as_bytes()))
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
            let text =
                if m.sealed { with_checksum(&toml::to_string(&m).unwrap()) } else { toml::to_string(&m).unwrap() };
            assert_eq!(text, std::fs::read_to_string(Manifest::path(&dir)).unwrap(), "{}", dir.display());
            seen += 1;
        }
        assert!(seen >= 5, "only {seen} manifests under results/");
    }

    /// A manifest carries its own checksum: it reads back as written, and any changed byte, a
    /// cut or a damaged checksum line is an error naming the file and what rewrites it; a
    /// manifest written before seals (no checksum line) reads as such.
    #[test]
    fn an_edited_manifest_is_found() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join(MANIFEST);
        std::fs::write(&p, with_checksum("name = \"x\"\neta = 0.1\n")).unwrap();
        assert_eq!(read_checked(&p).unwrap(), Some(("name = \"x\"\neta = 0.1\n".to_string(), true)));
        let good = std::fs::read(&p).unwrap();
        for at in [0, 5, 20, good.len() - 3] {
            let mut bad = good.clone();
            bad[at] ^= 1;
            std::fs::write(&p, &bad).unwrap();
            let e = read_checked(&p).map(|_| ()).unwrap_err().to_string();
            assert!(e.starts_with(&p.display().to_string()) && e.contains("--resume"), "{at}: {e}");
        }
        std::fs::write(&p, &good[..good.len() - 4]).unwrap();
        assert!(read_checked(&p).is_err());
        std::fs::write(&p, "name = \"old\"\n").unwrap();
        assert_eq!(read_checked(&p).unwrap(), Some(("name = \"old\"\n".to_string(), false)));
        std::fs::remove_file(&p).unwrap();
        assert_eq!(read_checked(&p).unwrap(), None);
    }
}
