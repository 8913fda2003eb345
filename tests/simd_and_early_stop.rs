//! Results do not depend on the instruction set: a sweep run with the learner's kernels forced to
//! the baseline x86-64 path (`CROSSANCHOR_SIMD=baseline`) or to AVX2 (`CROSSANCHOR_SIMD=avx2`)
//! gives the same tables as the dispatched path (AVX-512 where the processor has it). And early
//! stopping keeps each run's status and settle trial.

mod common;
use assert_cmd::Command;
use crossanchor::schema::{self, col};
use polars::prelude::*;
use std::path::Path;

/// A final table of the sweep folder `dir`.
fn read(dir: &Path, table: &str) -> DataFrame {
    common::read_parquet(&dir.join(schema::table_file(table)))
}

fn sweep(spec: &str, out: &Path, env: Option<(&str, &str)>, sets: &[&str]) {
    let mut c = Command::cargo_bin("crossanchor").unwrap();
    c.args(["sweep", spec, "--out"]).arg(out).arg("--quiet");
    for s in sets {
        c.args(["--set", s]);
    }
    if let Some((k, v)) = env {
        c.env(k, v);
    }
    c.current_dir(env!("CARGO_MANIFEST_DIR")).assert().success();
}

#[test]
fn every_instruction_set_gives_identical_tables() {
    let tmp = tempfile::tempdir().unwrap();
    for (spec, sets) in [
        ("sweeps/smoke.toml", vec![]),
        (
            "sweeps/paper-2d.toml",
            vec!["replicates=6", "run.trials=30000", "run.curve_every=1000", "run.snapshots=[0, 30000]"],
        ),
    ] {
        let a = tmp.path().join("dispatched");
        let _ = std::fs::remove_dir_all(&a);
        sweep(spec, &a, None, &sets);
        for isa in ["baseline", "avx2"] {
            let b = tmp.path().join(isa);
            let _ = std::fs::remove_dir_all(&b);
            sweep(spec, &b, Some(("CROSSANCHOR_SIMD", isa)), &sets);
            for t in [
                schema::RUNS,
                schema::POINTS,
                schema::CURVES,
                schema::CURVE_SUMMARY,
                schema::SNAPSHOTS,
                schema::BINDINGS,
            ] {
                let (x, y) = (read(&a, t), read(&b, t));
                assert!(x.height() > 0 || t == schema::SNAPSHOTS, "{spec} {t} is empty");
                assert!(
                    x.equals_missing(&y),
                    "{spec}: {t}.parquet differs between the dispatched and the {isa} kernels"
                );
            }
        }
    }
}

#[test]
fn early_stop_keeps_status_and_settle_trial() {
    let tmp = tempfile::tempdir().unwrap();
    let (full, early) = (tmp.path().join("full"), tmp.path().join("early"));
    let sets = ["replicates=30", "learner.eta=0.2"];
    sweep("sweeps/paper-1d.toml", &full, None, &sets);
    let mut with_stop = sets.to_vec();
    with_stop.push("run.early_stop=500");
    sweep("sweeps/paper-1d.toml", &early, None, &with_stop);
    let (a, b) = (read(&full, schema::RUNS), read(&early, schema::RUNS));
    for c in [col::STATUS, col::SETTLE_TRIAL, col::FIRST_ZERO_TRIAL, col::FINAL_ERRORS] {
        assert!(
            a.column(c).unwrap().as_materialized_series().equals_missing(b.column(c).unwrap().as_materialized_series()),
            "{c} differs with early stop"
        );
    }
    // Early stop must actually shorten converged runs.
    let trials = |df: &DataFrame| df.column(col::TRIALS).unwrap().as_materialized_series().sum::<u64>().unwrap();
    assert!(trials(&b) < trials(&a), "early stop simulated {} trials, the full sweep {}", trials(&b), trials(&a));
}
