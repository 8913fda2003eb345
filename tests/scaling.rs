//! The scaling-law sweeps (`reproduce --all`, too long to rerun whole in CI): each shipped spec,
//! run with one replicate, gives exactly the committed runs of replicate 0 (run seeds come from
//! the point's values and the replicate, so a smaller sweep is a subset of the larger), and its
//! report draws `scaling.png` with the fitted laws in REPORT.md.

mod common;
use common::{crossanchor, ok, read_parquet as read};
use polars::prelude::*;
use std::path::Path;

fn replicate_zero(df: &DataFrame) -> DataFrame {
    let mask = df.column("replicate").unwrap().u32().unwrap().equal(0);
    df.filter(&mask).unwrap()
}

#[test]
fn one_replicate_of_each_scale_sweep_gives_the_committed_runs() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let tmp = tempfile::tempdir().unwrap();
    for (name, _) in crossanchor::sweeps::SCALE_SWEEPS {
        let out = tmp.path().join(name);
        let spec = root.join("sweeps").join(format!("{name}.toml"));
        ok(crossanchor([
            "sweep".as_ref(),
            spec.as_os_str(),
            "--set".as_ref(),
            "replicates=1".as_ref(),
            "--quiet".as_ref(),
            "--out".as_ref(),
            out.as_os_str(),
        ]));
        let fresh = read(&out.join("runs.parquet"));
        let committed = replicate_zero(&read(&root.join("results").join(name).join("runs.parquet")));
        assert!(committed.height() > 0, "results/{name} has no runs of replicate 0");
        assert!(
            fresh.equals_missing(&committed),
            "results/{name}: replicate 0 differs from a fresh run of sweeps/{name}.toml: rerun `crossanchor reproduce --all --out /tmp/r` and commit its tables\nfresh:\n{fresh}\ncommitted:\n{committed}"
        );
        ok(crossanchor(["report".as_ref(), out.as_os_str()]));
        assert!(out.join("figures").join("scaling.png").is_file(), "{name}: no scaling.png");
        let md = std::fs::read_to_string(out.join("REPORT.md")).unwrap();
        assert!(md.contains("### Scaling law of binding"), "{name}: REPORT.md has no scaling section");
        assert!(md.contains("true / strongest wrong"), "{name}: REPORT.md lacks the bodies' table");
    }
}

/// The committed scale-1d and scale-2d bind at every size and its fitted exponent of events is what
/// results/README.md says in words: a little above 1 (the figure's data, `scaling.csv`).
#[test]
fn the_committed_scale_sweeps_bind_at_every_size_with_the_arm_scaled() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    for name in ["scale-1d", "scale-2d"] {
        let csv = std::fs::read_to_string(root.join("results").join(name).join("figures").join("scaling.csv")).unwrap();
        let mut lines = csv.lines();
        let header: Vec<&str> = lines.next().unwrap().split(',').collect();
        let col = |h: &str| header.iter().position(|c| *c == h).unwrap_or_else(|| panic!("{name}: no column {h}"));
        let (n, trials, events) = (col("n"), col("trials_to_90"), col("events_to_90"));
        // The series' name (first) may hold commas: split from the right.
        let rows: Vec<Vec<String>> = lines
            .map(|l| {
                let mut r: Vec<String> = l.rsplitn(header.len(), ',').map(str::to_string).collect();
                r.reverse();
                r
            })
            .collect();
        assert!(rows.len() >= 2 * 6, "{name}: {} rows", rows.len());
        for r in &rows {
            assert!(!r[trials].is_empty(), "{name}: N = {} does not bind: {r:?}", r[n]);
        }
        // Events per node grow slowly: from the smallest to the largest N, by less than 3x over
        // two decades of N.
        let per_node = |r: &Vec<String>| r[events].parse::<f64>().unwrap() / r[n].parse::<f64>().unwrap();
        let (first, last) = (&rows[0], &rows[rows.len() / 2 - 1]);
        let growth = per_node(last) / per_node(first);
        assert!(growth > 1.0 && growth < 3.0, "{name}: events a node grow {growth:.2}x from {first:?} to {last:?}");
    }
}
