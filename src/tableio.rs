//! Reading a Parquet table: the one reader behind every table the engine reads (chunk parts,
//! merged tables, the bench's). Every error names the file, and a damaged file never panics:
//! polars' decoder can panic on bytes it does not expect, so decoding runs behind
//! `catch_unwind` and a panic becomes an error that names the file.

use crate::error::{Error, Result};
use polars::prelude::*;
use std::path::Path;

/// Reads the whole Parquet file at `path`.
pub(crate) fn read(path: &Path) -> Result<DataFrame> {
    let f = std::fs::File::open(path).map_err(|e| Error::file(path, format!("cannot open: {e}")))?;
    let decoded = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| ParquetReader::new(f).finish()));
    match decoded {
        Ok(Ok(df)) => Ok(df),
        Ok(Err(e)) => Err(Error::file(path, format!("not a readable Parquet table ({}); {}", one_line(&e), REBUILD))),
        Err(_) => Err(Error::file(path, format!("damaged Parquet table (the decoder failed on it); {REBUILD}"))),
    }
}

/// Reads `path` if it exists.
pub(crate) fn read_if_exists(path: &Path) -> Result<Option<DataFrame>> {
    if !path.exists() {
        return Ok(None);
    }
    read(path).map(Some)
}

const REBUILD: &str = "move it aside and rerun the command that wrote it";

pub(crate) fn one_line(e: &PolarsError) -> String {
    e.to_string().lines().map(str::trim).filter(|l| !l.is_empty()).collect::<Vec<_>>().join(" ")
}

/// The first `n` characters of a hash read from disk (all of it when it is shorter), for
/// messages: a short or non-ASCII hash in a damaged manifest must not panic a slice.
pub(crate) fn short_hash(hash: &str, n: usize) -> &str {
    match hash.char_indices().nth(n) {
        Some((at, _)) => &hash[..at],
        None => hash,
    }
}
