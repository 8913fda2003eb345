//! A map folder's manifest (`DIR/manifest.toml`): the map's effective spec and hash, its
//! `[map]` values, whether it is done, and one `[[rounds]]` entry per planned round (its number,
//! points, runs and status); its first line is the checksum of the rest, as a sweep's.

use crate::error::{Error, Result};
use crate::fsutil::write_atomic;
use crate::spec::Sweep;
use crate::store::layout::MANIFEST;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// What marks a manifest as a map's (`kind = "map"`).
pub(crate) const KIND: &str = "map";

/// A round planned (its folder's manifest written), or merged (its tables counted in the map).
pub(crate) const PLANNED: &str = "planned";
pub(crate) const MERGED: &str = "merged";

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RoundEntry {
    pub(crate) number: u64,
    pub(crate) points: u64,
    pub(crate) runs: u64,
    pub(crate) status: String,
}

/// The `[map]` values that planned the rounds numbered below `rounds` (and above any earlier
/// stage's): what the map was before an extension (`sweep SPEC --out DIR --extend`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct Stage {
    pub(crate) rounds: u64,
    pub(crate) map: crate::spec::map::Settings,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct MapManifest {
    pub(crate) kind: String,
    pub(crate) name: String,
    pub(crate) description: String,
    pub(crate) spec_hash: String,
    pub(crate) engine_version: String,
    pub(crate) git_commit: String,
    pub(crate) axes: Vec<String>,
    /// No round is left to plan, and the final tables are written.
    pub(crate) done: bool,
    pub(crate) spec: String,
    /// The `[map]` values, defaults filled in.
    pub(crate) map: crate::spec::map::Settings,
    pub(crate) rounds: Vec<RoundEntry>,
    /// The earlier `[map]` values of an extended map, oldest first (none if never extended).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub(crate) extended: Vec<Stage>,
}

impl MapManifest {
    /// The manifest of a new map folder `dir` for `sweep` (a spec with `[map]`).
    pub(crate) fn new(sweep: &Sweep, dir: &Path) -> MapManifest {
        let m = sweep.map.as_ref().expect("a map spec");
        MapManifest {
            kind: KIND.into(),
            name: sweep.name.clone(),
            description: sweep.description.clone(),
            spec_hash: sweep.hash.clone(),
            engine_version: crate::store::manifest::ENGINE_VERSION.into(),
            git_commit: crate::store::manifest::git_commit().into(),
            axes: sweep.axis_paths(),
            done: false,
            spec: sweep.recorded(dir),
            map: m.settings.clone(),
            rounds: Vec::new(),
            extended: Vec::new(),
        }
    }

    /// The map manifest of `dir`, `None` when it has none or holds a plain sweep.
    pub(crate) fn read(dir: &Path) -> Result<Option<MapManifest>> {
        let p = dir.join(MANIFEST);
        let Some((s, _)) = crate::store::manifest::read_checked(&p)? else { return Ok(None) };
        let is_map = toml::from_str::<toml::Table>(&s)
            .ok()
            .is_some_and(|t| t.get("kind").and_then(|k| k.as_str()) == Some(KIND));
        if !is_map {
            return Ok(None);
        }
        toml::from_str(&s).map(Some).map_err(|e| Error::file(&p, format!("not a map manifest: {}", e.message())))
    }

    pub(crate) fn write(&self, dir: &Path) -> Result<()> {
        let p = dir.join(MANIFEST);
        let s = toml::to_string(self).map_err(|e| Error::file(&p, e))?;
        write_atomic(&p, |w| w.write_all(crate::store::manifest::with_checksum(&s).as_bytes()))
    }

    /// The map's spec, parsed again (no caps: it was checked when the map started).
    pub(crate) fn sweep(&self, dir: &Path) -> Result<Sweep> {
        crate::spec::parse_with(&self.spec, &dir.join(MANIFEST), &[], &crate::spec::Limits::NONE)
    }

    /// The `[map]` values that planned round `number`: its stage's, or the map's own.
    pub(crate) fn settings_for(&self, number: u64) -> &crate::spec::map::Settings {
        self.extended.iter().find(|s| number < s.rounds).map_or(&self.map, |s| &s.map)
    }

    /// Runs spent over the rounds planned.
    pub(crate) fn runs(&self) -> u64 {
        self.rounds.iter().map(|r| r.runs).sum()
    }
}
