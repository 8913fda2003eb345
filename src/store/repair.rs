//! Putting a sweep folder right before work on it: temporaries of dead processes are removed,
//! and chunk folders that fail their seal (damaged, unsealed, copied from another chunk) or are
//! not chunks of the plan are moved aside into `DIR/damaged/` (never deleted), so that a resume
//! recomputes them. Nothing outside the folder is touched: a `parts/` or `damaged/` that is a
//! symlink leading out of it is refused.

use super::layout::{DAMAGED_DIR, PARTS_DIR, SHARD_LOCKS, SHARDS_DIR, parse_chunk_name, temp_pid};
use super::manifest::Manifest;
use super::parts::verify_chunk;
use super::plan::Shard;
use crate::error::{Error, Result};
use std::path::{Path, PathBuf};

/// Removes the temporaries of processes that are no longer running on this host from `dir` and
/// its `parts/`, `shards/` and `locks/`. Call it only while holding the folder lock (a
/// temporary of a live writer on another host may carry a PID that is dead here).
pub(crate) fn remove_dead_temporaries(dir: &Path) {
    let mine = std::process::id();
    for d in [dir.to_path_buf(), dir.join(PARTS_DIR), dir.join(SHARDS_DIR), dir.join(SHARD_LOCKS)] {
        if crate::fsutil::check_inside(dir, &d).is_err() {
            continue; // another folder's: never touched
        }
        for e in std::fs::read_dir(&d).into_iter().flatten().flatten() {
            let name = e.file_name().to_string_lossy().into_owned();
            if !temp_pid(&name).is_some_and(|p| p != mine && super::lock::pid_is_dead(p)) {
                continue;
            }
            let p = e.path();
            let _ = if p.is_dir() { std::fs::remove_dir_all(&p) } else { std::fs::remove_file(&p) };
        }
    }
}

/// When the manifest of `dir` is damaged: the first file of the folder that shows it holds
/// another sweep than the one of `spec_hash` (a chunk sealed for another spec, a final table of
/// another spec), so that its manifest must not be rewritten for this one; `None` when every
/// chunk seal and table that can be read is this sweep's.
pub(crate) fn other_sweep_in(dir: &Path, spec_hash: &str) -> Option<PathBuf> {
    let chunks = std::fs::read_dir(dir.join(PARTS_DIR)).into_iter().flatten().flatten();
    for e in chunks.filter(|e| parse_chunk_name(&e.file_name().to_string_lossy()).is_some()) {
        if let Ok(stamp) = super::seal::ChunkStamp::read(&e.path())
            && stamp.spec_hash != spec_hash
        {
            return Some(e.path().join(super::layout::CHUNK_STAMP));
        }
    }
    super::layout::final_tables()
        .into_iter()
        .map(|t| dir.join(t))
        .find(|t| super::parquet::spec_hash_of(t).is_some_and(|h| h != spec_hash))
}

/// Whether `dir` shows work of the sweep of `spec_hash` (a chunk sealed for it, or a final table
/// of it) and none of another: then `--resume` may write its missing manifest again.
pub(crate) fn only_this_sweep_in(dir: &Path, spec_hash: &str) -> bool {
    if other_sweep_in(dir, spec_hash).is_some() {
        return false;
    }
    let chunks = std::fs::read_dir(dir.join(PARTS_DIR)).into_iter().flatten().flatten();
    let sealed = chunks
        .filter(|e| parse_chunk_name(&e.file_name().to_string_lossy()).is_some())
        .any(|e| super::seal::ChunkStamp::read(&e.path()).is_ok_and(|s| s.spec_hash == spec_hash));
    sealed
        || super::layout::final_tables()
            .into_iter()
            .any(|t| super::parquet::spec_hash_of(&dir.join(t)).is_some_and(|h| h == spec_hash))
}

/// Moves `path` into `DIR/damaged/` under its own name (with `.1`, `.2`, ... if taken).
fn move_aside(dir: &Path, path: &Path) -> Result<PathBuf> {
    let to = dir.join(DAMAGED_DIR);
    std::fs::create_dir_all(&to).map_err(|e| Error::file(&to, format!("cannot create: {e}")))?;
    crate::fsutil::check_inside(dir, &to)?;
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let mut k = 0;
    loop {
        let aside = if k == 0 { to.join(&name) } else { to.join(format!("{name}.{k}")) };
        if !aside.exists() {
            std::fs::rename(path, &aside)
                .map_err(|e| Error::file(path, format!("cannot move aside into {}: {e}", to.display())))?;
            return Ok(aside);
        }
        k += 1;
    }
}

/// Verifies every finished chunk of `shard` in `dir` against its seal and moves each that fails
/// aside, with a note naming the file and the reason; with `strays`, also every entry of `parts/`
/// that is not a chunk of the plan (only while holding the folder lock). Returns the chunks
/// moved aside.
pub(crate) fn set_aside_damaged(dir: &Path, m: &Manifest, shard: Shard, strays: bool) -> Result<Vec<PathBuf>> {
    crate::fsutil::check_inside(dir, &dir.join(PARTS_DIR))?;
    let mut moved = Vec::new();
    for e in std::fs::read_dir(dir.join(PARTS_DIR)).into_iter().flatten().flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        if name.starts_with(".tmp-") {
            continue;
        }
        let why = match parse_chunk_name(&name).filter(|&c| c < m.plan.chunks) {
            Some(c) if !shard.owns(c) => continue,
            Some(c) => match verify_chunk(&e.path(), &m.spec_hash, c, m.sealed) {
                Ok(()) => continue,
                Err((f, why)) => format!("{}: {why}", f.display()),
            },
            None if strays => format!("{}: not a chunk of this sweep's plan", e.path().display()),
            None => continue,
        };
        let aside = move_aside(dir, &e.path())?;
        eprintln!("note: {why}; moved it aside to {}", aside.display());
        moved.push(aside);
    }
    Ok(moved)
}
