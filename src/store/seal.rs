//! Checksums of what a sweep writes. A chunk's `chunk.toml` records the SHA-256 of each of its
//! part files when the chunk is sealed; the merge writes `tables.sha256` (the format of
//! `sha256sum`, so `sha256sum -c tables.sha256` checks it too) beside the final tables. Merge
//! and resume verify both, so a changed byte is found and named instead of merged.

use super::layout::{CHUNK_STAMP, TABLE_SUMS};
use crate::error::{Error, Result};
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use std::collections::BTreeMap;
use std::io::Read;
use std::path::{Path, PathBuf};

/// The longest file a sweep folder may hold (a part, a table): beyond it, damage.
pub(crate) const FILE_LIMIT: u64 = 1 << 40;

/// The longest seal (`chunk.toml`, `tables.sha256`): a few lines.
pub(crate) const SEAL_LIMIT: u64 = 64 << 10;

/// The SHA-256 of a regular file (see [`crate::fsutil::open_regular`]), hex.
pub fn digest(path: &Path) -> Result<String> {
    let (mut f, _) = crate::fsutil::open_regular(path, FILE_LIMIT)?;
    let mut h = Sha256::new();
    let mut buf = vec![0u8; 1 << 16];
    loop {
        let n = f.read(&mut buf).map_err(|e| Error::file(path, format!("cannot read: {e}")))?;
        if n == 0 {
            break;
        }
        h.update(&buf[..n]);
    }
    Ok(hex(&h.finalize()))
}

/// The SHA-256 of `bytes`, hex.
pub(crate) fn digest_bytes(bytes: &[u8]) -> String {
    hex(&Sha256::digest(bytes))
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

/// A chunk's seal: its sweep, its number, and the checksum of each part file by name.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct ChunkStamp {
    pub(crate) spec_hash: String,
    pub(crate) chunk: u64,
    /// File name (`runs.parquet`, ...) to SHA-256. Empty in chunks written before checksums.
    #[serde(default)]
    pub(crate) sha256: BTreeMap<String, String>,
}

impl ChunkStamp {
    /// The stamp of the chunk folder `dir` holding `files` (hashed now).
    pub(crate) fn seal(spec_hash: &str, chunk: u64, files: &[PathBuf]) -> Result<ChunkStamp> {
        let mut sha256 = BTreeMap::new();
        for f in files {
            let name = f.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
            sha256.insert(name, digest(f)?);
        }
        Ok(ChunkStamp { spec_hash: spec_hash.to_string(), chunk, sha256 })
    }

    pub(crate) fn render(&self) -> String {
        toml::to_string(self).unwrap_or_default()
    }

    /// The stamp of a chunk folder, or why it has none that can be read.
    pub(crate) fn read(chunk_dir: &Path) -> std::result::Result<ChunkStamp, String> {
        let p = chunk_dir.join(CHUNK_STAMP);
        let s = crate::fsutil::read_regular_text(&p, SEAL_LIMIT).map_err(|e| match e {
            Error::File { msg, .. } => format!("no readable {CHUNK_STAMP} (it {msg})"),
            e => format!("no readable {CHUNK_STAMP} ({e})"),
        })?;
        toml::from_str(&s).map_err(|e| format!("a damaged {CHUNK_STAMP} ({})", e.message()))
    }

    /// Checks every part of `chunk_dir` against the stamp: `Err` names the first file that is
    /// missing or whose bytes changed.
    pub(crate) fn verify(&self, chunk_dir: &Path, parts: &[String]) -> std::result::Result<(), (PathBuf, String)> {
        for name in parts {
            let f = chunk_dir.join(name);
            let Some(want) = self.sha256.get(name) else {
                return Err((f, format!("has no checksum in {CHUNK_STAMP}")));
            };
            match digest(&f) {
                Err(_) if std::fs::symlink_metadata(&f).is_err() => return Err((f, "missing part file".into())),
                Err(Error::File { msg, .. }) => return Err((f, msg)),
                Err(e) => return Err((f, e.to_string())),
                Ok(got) if &got != want => {
                    return Err((f, format!("checksum mismatch (SHA-256 {}, sealed as {})", &got[..12], short(want))));
                }
                Ok(_) => {}
            }
        }
        Ok(())
    }
}

fn short(h: &str) -> &str {
    short_hash(h, 12)
}

/// The first `n` characters of a hash read from disk (all of it when it is shorter), for
/// messages: a short or non-ASCII hash in a damaged manifest must not panic a slice.
pub(crate) fn short_hash(hash: &str, n: usize) -> &str {
    match hash.char_indices().nth(n) {
        Some((at, _)) => &hash[..at],
        None => hash,
    }
}

/// Writes `tables.sha256` for the given final table files of `dir`, atomically.
pub(crate) fn write_table_sums(dir: &Path, files: &[String]) -> Result<()> {
    let mut text = String::new();
    for name in files {
        text += &format!("{}  {name}\n", digest(&dir.join(name))?);
    }
    crate::fsutil::write_atomic(&dir.join(TABLE_SUMS), |w| w.write_all(text.as_bytes()))
}

/// The checksums of a folder's final tables, by file name, as `tables.sha256` lists them.
pub(crate) fn read_table_sums(dir: &Path) -> std::result::Result<BTreeMap<String, String>, (PathBuf, String)> {
    let p = dir.join(TABLE_SUMS);
    let text = crate::fsutil::read_regular_text(&p, SEAL_LIMIT).map_err(|e| match e {
        Error::File { msg, .. } if !p.exists() => (p.clone(), format!("missing ({msg})")),
        Error::File { msg, .. } => (p.clone(), msg),
        e => (p.clone(), e.to_string()),
    })?;
    let mut sums = BTreeMap::new();
    for (k, l) in text.lines().enumerate() {
        let Some((h, n)) = l.split_once("  ").filter(|(h, _)| h.len() == 64) else {
            return Err((p.clone(), format!("line {} is not `SHA256  FILE`", k + 1)));
        };
        sums.insert(n.to_string(), h.to_string());
    }
    Ok(sums)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_changed_byte_is_found_and_named() {
        let d = tempfile::tempdir().unwrap();
        let f = d.path().join("runs.parquet");
        std::fs::write(&f, b"PAR1 some bytes PAR1").unwrap();
        let stamp = ChunkStamp::seal("abc", 3, std::slice::from_ref(&f)).unwrap();
        let back: ChunkStamp = toml::from_str(&stamp.render()).unwrap();
        assert_eq!(back, stamp);
        let names = vec!["runs.parquet".to_string()];
        assert!(stamp.verify(d.path(), &names).is_ok());
        std::fs::write(&f, b"PAR1 some bytez PAR1").unwrap();
        let (path, why) = stamp.verify(d.path(), &names).unwrap_err();
        assert_eq!(path, f);
        assert!(why.contains("checksum mismatch"), "{why}");
        std::fs::remove_file(&f).unwrap();
        assert!(stamp.verify(d.path(), &names).unwrap_err().1.contains("missing"));
    }

    #[test]
    fn table_sums_read_back_and_a_cut_is_found() {
        let d = tempfile::tempdir().unwrap();
        let names = vec!["runs.parquet".to_string(), "points.parquet".to_string()];
        assert!(read_table_sums(d.path()).unwrap_err().1.contains("missing"));
        for n in &names {
            std::fs::write(d.path().join(n), n.repeat(100)).unwrap();
        }
        write_table_sums(d.path(), &names).unwrap();
        let sums = read_table_sums(d.path()).unwrap();
        assert_eq!(sums["points.parquet"], digest(&d.path().join("points.parquet")).unwrap());
        // The format is sha256sum's.
        let line = std::fs::read_to_string(d.path().join(TABLE_SUMS)).unwrap().lines().next().unwrap().to_string();
        assert_eq!(line, format!("{}  runs.parquet", digest(&d.path().join("runs.parquet")).unwrap()));
        let f = d.path().join(TABLE_SUMS);
        std::fs::write(&f, &std::fs::read(&f).unwrap()[..10]).unwrap();
        assert!(read_table_sums(d.path()).unwrap_err().1.contains("line 1"));
    }
}
