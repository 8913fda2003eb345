//! The event-table cache from the command line: a sweep stores its bodies' tables in its own
//! folder and in the user cache folder (`CROSSANCHOR_CACHE`, here a temporary one), a corrupted
//! entry is detected and rebuilt, and the results do not depend on where the table came from.

use assert_cmd::Command;
use polars::prelude::SerReader;
use std::path::Path;

fn sweep(out: &Path, cache: &Path) {
    let spec = Path::new(env!("CARGO_MANIFEST_DIR")).join("sweeps/smoke.toml");
    Command::cargo_bin("crossanchor")
        .unwrap()
        .env("CROSSANCHOR_CACHE", cache)
        .arg("sweep")
        .arg(&spec)
        .arg("--out")
        .arg(out)
        .arg("--quiet")
        .assert()
        .success();
}

fn entries(dir: &Path) -> Vec<std::path::PathBuf> {
    let mut v: Vec<_> = std::fs::read_dir(dir).unwrap().map(|e| e.unwrap().path()).collect();
    v.sort();
    v
}

#[test]
fn sweeps_share_verified_tables_and_rebuild_a_corrupted_one() {
    let tmp = tempfile::tempdir().unwrap();
    let cache = tmp.path().join("cache");
    sweep(&tmp.path().join("a"), &cache);
    let (user, own) = (entries(&cache), entries(&tmp.path().join("a/tables")));
    assert_eq!(user.len(), 1, "one body, one entry: {user:?}");
    assert_eq!(own.iter().map(|p| p.file_name()).collect::<Vec<_>>(), [user[0].file_name()]);
    let good = std::fs::read(&user[0]).unwrap();
    assert_eq!(std::fs::read(&own[0]).unwrap(), good, "the sweep folder's entry is the user cache's");

    // A flipped bit in the user cache: detected, the table built again, the entry rewritten.
    let mut bad = good.clone();
    let at = bad.len() - 5;
    bad[at] ^= 1;
    std::fs::write(&user[0], &bad).unwrap();
    sweep(&tmp.path().join("b"), &cache);
    assert_eq!(std::fs::read(&user[0]).unwrap(), good, "the corrupted entry was not rebuilt");
    let runs = |d: &str| {
        let f = std::fs::File::open(tmp.path().join(d).join("runs.parquet")).unwrap();
        polars::prelude::ParquetReader::new(f).finish().unwrap()
    };
    assert!(runs("a").equals_missing(&runs("b")), "the rebuilt table gave other runs");

    // `off` leaves the user cache alone; the sweep folder still gets its entry.
    let off = tmp.path().join("off");
    sweep(&tmp.path().join("c"), Path::new("off"));
    assert!(!off.exists() && entries(&tmp.path().join("c/tables")).len() == 1);
}
