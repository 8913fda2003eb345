//! Helpers shared by the integration tests: reading a Parquet table and checking that a
//! command failed the way a user relies on (one line on stderr, `error: ...`, no panic).

// Each test binary includes this module and uses only some of it.
#![allow(dead_code)]

use polars::prelude::{DataFrame, ParquetReader, SerReader};
use std::path::Path;
use std::process::Output;

/// Runs the crossanchor binary of this build with `args`, to its end.
pub fn crossanchor<I, S>(args: I) -> Output
where
    I: IntoIterator<Item = S>,
    S: AsRef<std::ffi::OsStr>,
{
    std::process::Command::new(env!("CARGO_BIN_EXE_crossanchor")).args(args).output().unwrap()
}

/// `out`, after asserting that it succeeded (else the stderr is shown).
pub fn ok(out: Output) -> Output {
    assert!(out.status.success(), "crossanchor failed ({}):\n{}", out.status, String::from_utf8_lossy(&out.stderr));
    out
}

/// The whole table at `path`; panics with the path on any failure.
pub fn read_parquet(path: &Path) -> DataFrame {
    let f = std::fs::File::open(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    ParquetReader::new(f).finish().unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// A failure as a user relies on: exit code 1 (not 101, a panic), exactly one stderr line
/// `error: ...` that contains each needle, and nothing on stdout. Returns that line.
pub fn one_line_error(out: Output, needles: &[&str]) -> String {
    let stderr = String::from_utf8(out.stderr).unwrap();
    assert!(!out.status.success(), "expected a failure; stderr:\n{stderr}");
    assert_eq!(out.status.code(), Some(1), "an error exits with 1 (101 is a panic); stderr:\n{stderr}");
    let lines: Vec<&str> = stderr.lines().collect();
    assert_eq!(lines.len(), 1, "stderr must be one line, got:\n{stderr}");
    assert!(lines[0].starts_with("error: "), "stderr must start with 'error: ': {:?}", lines[0]);
    for n in needles {
        assert!(lines[0].contains(n), "error {:?} should mention {n:?}", lines[0]);
    }
    assert!(out.stdout.is_empty(), "nothing on stdout on error, got {:?}", String::from_utf8_lossy(&out.stdout));
    lines[0].to_string()
}
