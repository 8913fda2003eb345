//! Growing a map in its folder (`sweep SPEC --out DIR --extend`): a spec that only raises
//! `map.max_replicates`, `map.max_runs` or `map.confidence` keeps every round run so far (each
//! replayed with the `[map]` values that planned it, recorded as a [`Stage`]) and plans the next
//! rounds with the new values, so only new runs are computed.

use super::manifest::{MapManifest, Stage};
use crate::error::{Error, Result};
use crate::spec::Sweep;
use std::path::Path;

/// The `[map]` keys an extension may raise.
const GROWABLE: [&str; 3] = ["map.max_replicates", "map.max_runs", "map.confidence"];

/// Checks that `new` grows the map recorded in `mm` (the folder `dir`): the same spec but for
/// the [`GROWABLE`] keys, none of them lower. Any other change is refused naming its key.
fn check(mm: &MapManifest, new: &Sweep, dir: &Path) -> Result<()> {
    let refuse = |key: &str, why: String| {
        Error::file(
            dir,
            format!(
                "cannot extend its map: {key}: {why}; --extend only raises map.max_replicates, map.max_runs and map.confidence (start another --out for another map)"
            ),
        )
    };
    for (key, was, now) in crate::spec::changed_keys(&mm.spec, &new.recorded(dir)) {
        if !GROWABLE.contains(&key.as_str()) {
            return Err(refuse(&key, format!("changed ({was} recorded, {now} given)")));
        }
    }
    let (old, now) = (&mm.map, &super::rounds::map_of(new)?.settings);
    let lower = [
        ("map.max_replicates", old.max_replicates as f64, now.max_replicates as f64),
        ("map.max_runs", old.max_runs as f64, now.max_runs as f64),
        ("map.confidence", old.confidence, now.confidence),
    ];
    if let Some((key, was, given)) = lower.into_iter().find(|(_, was, given)| given < was) {
        return Err(refuse(key, format!("{given} given, below the {was} recorded: an extension keeps every round")));
    }
    Ok(())
}

/// Extends the map in `dir` to `new` (or resumes it if it holds `new` already): records the
/// values that planned its rounds so far as a [`Stage`], takes `new`'s spec and values, and
/// marks it not done, so that the next `plan` goes on from its rounds. Holds the folder's lock.
pub(crate) fn extend(dir: &Path, new: &Sweep) -> Result<MapManifest> {
    let mm = MapManifest::read(dir)?.ok_or_else(|| {
        Error::file(dir, "holds no map to extend; start it with `crossanchor sweep SPEC --out DIR` (no --extend)")
    })?;
    if mm.spec_hash == new.hash {
        return Ok(mm);
    }
    check(&mm, new, dir)?;
    let _lock = crate::store::lock::acquire(dir, crate::store::lock::Scope::Folder)?;
    let mut mm = super::open(dir)?;
    check(&mm, new, dir)?;
    let (old, done) = (mm.map.clone(), mm.rounds.len() as u64);
    mm.extended.push(Stage { rounds: done, map: old });
    mm.map = super::rounds::map_of(new)?.settings.clone();
    mm.spec = new.recorded(dir);
    mm.spec_hash = new.hash.clone();
    mm.done = false;
    mm.write(dir)?;
    Ok(mm)
}
