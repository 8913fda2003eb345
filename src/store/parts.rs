//! Chunk parts: the per-run tables of one chunk, written as Parquet files into a temporary
//! folder that is fsynced and renamed into `parts/cNNNNNN` when complete, so a crash keeps every
//! finished chunk and never leaves a half-written one; and the check of a chunk against its seal.

use super::layout::{CHUNK_STAMP, chunk_dir, chunk_temp_dir};
use super::parquet;
use super::seal::{ChunkStamp, short_hash};
use crate::error::{Error, Result};
use crate::schema;
use polars::prelude::DataFrame;
use std::path::{Path, PathBuf};

/// A chunk's parts written into their temporary folder, not yet durable nor in place.
#[derive(Debug)]
pub(crate) struct WrittenChunk {
    tmp: PathBuf,
    final_dir: PathBuf,
    files: Vec<PathBuf>,
}

/// Writes a chunk's part files and its `chunk.toml` into a temporary folder beside its place;
/// [`WrittenChunk::commit`] then makes them durable and moves them into place. The two steps
/// are apart so that the fsyncs, which take most of a chunk's writing time, can wait on another
/// thread while the next chunk is encoded.
pub(crate) fn write_chunk_files(
    dir: &Path,
    chunk: u64,
    spec_hash: &str,
    frames: Vec<(&'static str, DataFrame)>,
) -> Result<WrittenChunk> {
    let final_dir = chunk_dir(dir, chunk);
    let tmp = chunk_temp_dir(dir, chunk);
    let _ = std::fs::remove_dir_all(&tmp);
    crate::fsutil::track(&tmp);
    std::fs::create_dir_all(&tmp).map_err(|e| Error::file(&tmp, format!("cannot create: {e}")))?;
    let mut files = Vec::new();
    for (name, mut df) in frames {
        let path = tmp.join(schema::table_file(name));
        parquet::write_part(&path, &mut df, spec_hash)?;
        files.push(path);
    }
    // The seal: every part's SHA-256, so that a changed byte is found before it is merged.
    let stamp = tmp.join(CHUNK_STAMP);
    let sealed = ChunkStamp::seal(spec_hash, chunk, &files)?.render();
    std::fs::write(&stamp, sealed).map_err(|e| Error::file(&stamp, format!("cannot write: {e}")))?;
    files.push(stamp);
    Ok(WrittenChunk { tmp, final_dir, files })
}

impl WrittenChunk {
    /// Fsyncs the chunk's files and folder, then renames the folder into place (and fsyncs
    /// `parts/`): a crash at any point leaves either no chunk or a whole one.
    pub(crate) fn commit(self) -> Result<()> {
        for f in &self.files {
            std::fs::File::open(f)
                .and_then(|f| f.sync_all())
                .map_err(|e| Error::file(f, format!("cannot sync: {e}")))?;
        }
        if let Ok(d) = std::fs::File::open(&self.tmp) {
            let _ = d.sync_all();
        }
        let moved = std::fs::rename(&self.tmp, &self.final_dir).map_err(|e| {
            let _ = std::fs::remove_dir_all(&self.tmp);
            Error::file(&self.final_dir, format!("cannot move the finished chunk into place: {e}"))
        });
        crate::fsutil::untrack(&self.tmp);
        moved?;
        if let Some(parts) = self.final_dir.parent()
            && let Ok(d) = std::fs::File::open(parts)
        {
            let _ = d.sync_all();
        }
        Ok(())
    }
}

/// Why chunk folder `path` (chunk `chunk` of the sweep of `spec_hash`) cannot be merged: its
/// seal is missing or damaged, belongs to another spec or chunk, or a part is missing, changed,
/// or a symlink. `Err` names the file. Only in a folder written before seals (`sealed` false)
/// may a chunk be sealed without checksums (no `sha256` table), checked for its parts' presence.
pub(crate) fn verify_chunk(
    path: &Path,
    spec_hash: &str,
    chunk: u64,
    sealed: bool,
) -> std::result::Result<(), (PathBuf, String)> {
    let stamp_path = path.join(CHUNK_STAMP);
    let names: Vec<String> = schema::PART_TABLES.iter().map(|t| schema::table_file(t)).collect();
    for f in
        std::iter::once(path.to_path_buf()).chain(names.iter().chain([&CHUNK_STAMP.to_string()]).map(|n| path.join(n)))
    {
        if std::fs::symlink_metadata(&f).is_ok_and(|m| m.file_type().is_symlink()) {
            return Err((f, "is a symlink; a chunk's files must be in its folder".into()));
        }
    }
    let stamp =
        ChunkStamp::read(path).map_err(|why| (stamp_path.clone(), format!("incomplete chunk folder: {why}")))?;
    if stamp.spec_hash != spec_hash {
        let (got, want) = (short_hash(&stamp.spec_hash, 12), short_hash(spec_hash, 12));
        return Err((stamp_path, format!("belongs to another spec (hash {got}), not {want}")));
    }
    if stamp.chunk != chunk {
        return Err((stamp_path, format!("is sealed as chunk {}, not {chunk} (a copied chunk folder)", stamp.chunk)));
    }
    if stamp.sha256.is_empty() && sealed {
        return Err((stamp_path, format!("incomplete chunk folder: {CHUNK_STAMP} has no [sha256] section")));
    }
    if stamp.sha256.is_empty() {
        return match names.iter().map(|n| path.join(n)).find(|f| !f.exists()) {
            Some(f) => Err((f, "missing part file".into())),
            None => Ok(()),
        };
    }
    stamp.verify(path, &names)
}
