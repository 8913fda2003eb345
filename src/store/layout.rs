//! Where things go in a sweep folder: the manifest, the chunk folders `parts/cNNNNNN` and their
//! temporaries, the final tables and their checksums, the shard records `shards/of-N`, the locks,
//! `damaged/`, and an extension's `extend-from/`. Every path of the folder is made here (the table files are named by
//! [`crate::schema::table_file`]).

use crate::error::{Error, Result};
use crate::schema::{self, CURVE_SUMMARY, PART_TABLES, POINTS};
use std::path::{Path, PathBuf};

pub(crate) use crate::schema::{CHUNK_STAMP, MANIFEST, PARTS_DIR, SHARDS_DIR};

/// The checksums of a sweep folder's final tables.
pub(crate) const TABLE_SUMS: &str = "tables.sha256";
/// Where an extension keeps the folder's earlier sweep (its manifest, chunk parts, final tables
/// and shard records) until the larger sweep is merged.
pub(crate) const EXTEND_DIR: &str = "extend-from";
/// Where damaged chunk folders go.
pub(crate) const DAMAGED_DIR: &str = "damaged";
/// The folder lock's file name.
pub(crate) const FOLDER_LOCK: &str = "lock";
/// The folder of the shard locks.
pub(crate) const SHARD_LOCKS: &str = "locks";

/// The folder of finished chunk `chunk`.
pub(crate) fn chunk_dir(dir: &Path, chunk: u64) -> PathBuf {
    dir.join(PARTS_DIR).join(format!("c{chunk:06}"))
}

/// The folder chunk `chunk` is written into before it is renamed into place.
pub(crate) fn chunk_temp_dir(dir: &Path, chunk: u64) -> PathBuf {
    dir.join(PARTS_DIR).join(format!(".tmp-c{chunk:06}-{}", std::process::id()))
}

/// The part file of table `table` of chunk `chunk`.
pub(crate) fn part_file(dir: &Path, chunk: u64, table: &str) -> PathBuf {
    chunk_dir(dir, chunk).join(schema::table_file(table))
}

/// The chunk id of a part folder name, if it is one.
pub(crate) fn parse_chunk_name(name: &str) -> Option<u64> {
    name.strip_prefix('c').filter(|s| s.len() == 6).and_then(|s| s.parse().ok())
}

/// The PID a temporary's name carries: `.tmp-cNNNNNN-PID` (a chunk in flight) or
/// `.NAME.tmpPID` (a file written atomically).
pub(crate) fn temp_pid(name: &str) -> Option<u32> {
    if let Some(rest) = name.strip_prefix(".tmp-c") {
        return rest.rsplit_once('-')?.1.parse().ok();
    }
    if name.starts_with('.') {
        return name.rsplit_once(".tmp")?.1.parse().ok();
    }
    None
}

/// The file names of a sweep's six final tables.
pub(crate) fn final_tables() -> Vec<String> {
    PART_TABLES.iter().chain(&[POINTS, CURVE_SUMMARY]).map(|t| schema::table_file(t)).collect()
}

/// The chunks already finished in `dir` (folders named as chunks; see
/// [`super::parts::verify_chunk`]).
pub(crate) fn finished_chunks(dir: &Path) -> Vec<u64> {
    let mut v: Vec<u64> = std::fs::read_dir(dir.join(PARTS_DIR))
        .into_iter()
        .flatten()
        .flatten()
        .filter_map(|e| parse_chunk_name(e.file_name().to_str()?))
        .collect();
    v.sort_unstable();
    v
}

/// Records that the sweep in `dir` is split into `count` shards (see [`shard_counts`]).
pub(crate) fn record_split(dir: &Path, count: u64) -> Result<()> {
    let d = dir.join(SHARDS_DIR);
    std::fs::create_dir_all(&d).map_err(|e| Error::file(&d, format!("cannot create: {e}")))?;
    crate::fsutil::write_atomic(&d.join(format!("of-{count}")), |_| Ok(()))
}

/// Shard counts this folder has been split into (recorded by `sweep --shard` and `slurm`).
pub(crate) fn shard_counts(dir: &Path) -> Vec<u64> {
    let mut v: Vec<u64> = std::fs::read_dir(dir.join(SHARDS_DIR))
        .into_iter()
        .flatten()
        .flatten()
        .filter_map(|e| e.file_name().to_str()?.strip_prefix("of-")?.parse().ok())
        .collect();
    v.sort_unstable();
    v
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn temporaries_name_their_pid() {
        assert_eq!(temp_pid(".tmp-c000012-4242"), Some(4242));
        assert_eq!(temp_pid(".runs.parquet.tmp77"), Some(77));
        assert_eq!(temp_pid(".manifest.toml.tmp9"), Some(9));
        assert_eq!(temp_pid("c000012"), None);
        assert_eq!(temp_pid("runs.parquet"), None);
        assert_eq!(temp_pid(".stale-12"), None);
    }

    #[test]
    fn chunk_folders_are_named_and_parsed_back() {
        let d = Path::new("/s");
        assert_eq!(chunk_dir(d, 12), Path::new("/s/parts/c000012"));
        assert_eq!(parse_chunk_name("c000012"), Some(12));
        assert_eq!(parse_chunk_name("c12"), None);
        let tmp = chunk_temp_dir(d, 12);
        assert_eq!(temp_pid(&tmp.file_name().unwrap().to_string_lossy()), Some(std::process::id()));
    }
}
