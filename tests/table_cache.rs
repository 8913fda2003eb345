//! The event-table cache from the command line: a sweep stores its bodies' tables in its own
//! folder and in the user cache folder (`CROSSANCHOR_CACHE`, here a temporary one), a corrupted
//! entry is detected and rebuilt, and the results do not depend on where the table came from; a
//! table with interference never reuses a clean table's entry (nor one of other rates).

use assert_cmd::Command;
use crossanchor::body::{BodyKind, BodySpec, cache};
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

/// Each interference parameter gets its own entry: from a folder that already holds the clean
/// table (and the other rates' tables), the table of a body with interference is its own fresh
/// one, bit for bit, not the clean one.
#[test]
fn a_table_with_interference_never_reuses_a_clean_entry() {
    let tmp = tempfile::tempdir().unwrap();
    let dirs = vec![tmp.path().to_path_buf()];
    for kind in BodyKind::ALL {
        let mut base = BodySpec::new(kind);
        base.set("resolution", 4.0).unwrap();
        let clean = cache::table_in(&base, &base.build().unwrap(), &dirs);
        let cases: [&[(&str, f64)]; 5] = [
            &[("external_occluder_rate", 0.3)],
            &[("external_occluder_rate", 0.3), ("external_occluder_radius", 0.05)],
            &[("false_touch_rate", 0.2)],
            &[("missed_occlusion_rate", 0.2)],
            &[("false_occlusion_rate", 0.01)],
        ];
        let mut seen = vec![clean];
        for sets in cases {
            let mut spec = base.clone();
            for &(k, v) in sets {
                spec.set(k, v).unwrap();
            }
            let body = spec.build().unwrap();
            let t = cache::table_in(&spec, &body, &dirs);
            let bits = |t: &crossanchor::body::EventTable| t.p.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&t), bits(&body.table()), "{kind} {sets:?}: not the fresh table");
            assert!(seen.iter().all(|s| bits(s) != bits(&t)), "{kind} {sets:?}: the table of another body");
            assert_eq!(bits(&cache::table_in(&spec, &body, &dirs)), bits(&t), "{kind} {sets:?}: the cached entry");
            seen.push(t);
        }
    }
    assert_eq!(entries(tmp.path()).len(), 12, "one entry per body and rates");
}

/// From the command line too: `body table` with a rate after the clean one writes another table.
#[test]
fn body_table_with_a_rate_is_not_the_cached_clean_one() {
    let tmp = tempfile::tempdir().unwrap();
    let table = |out: &str, set: &[&str]| {
        let mut cmd = Command::cargo_bin("crossanchor").unwrap();
        cmd.env("CROSSANCHOR_CACHE", tmp.path().join("cache")).args(["body", "table", "slide1d", "--out"]);
        cmd.arg(tmp.path().join(out));
        for s in set {
            cmd.args(["--set", s]);
        }
        cmd.assert().success();
        std::fs::read_to_string(tmp.path().join(out)).unwrap()
    };
    let clean = table("clean.csv", &[]);
    let with = table("with.csv", &["false_occlusion_rate=0.05"]);
    assert_ne!(clean, with, "the table with a false-occlusion rate is the clean one");
    assert_eq!(table("again.csv", &["false_occlusion_rate=0.05"]), with);
    assert_eq!(entries(&tmp.path().join("cache")).len(), 2);
}
