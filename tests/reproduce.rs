//! `crossanchor reproduce` into a fresh folder regenerates exactly the tables committed in
//! `results/` (their contents; the files' metadata names the git commit and may differ) and
//! `SUMMARY.md` (which holds no timing, so a rerun leaves the checkout clean), and reports every
//! sweep.

mod common;
use assert_cmd::Command;
use common::read_parquet as read;
use crossanchor::schema;
use std::path::Path;

#[test]
fn reproduce_regenerates_the_committed_results() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("results");
    Command::cargo_bin("crossanchor").unwrap().args(["reproduce", "--quiet", "--out"]).arg(&out).assert().success();
    for (name, _) in crossanchor::sweeps::SWEEPS {
        assert!(out.join(name).join("REPORT.md").exists(), "{name} has no REPORT.md");
        // A sweep's six tables, a map's four (runs, points, map, boundary): whatever is committed.
        let committed = root.join("results").join(name);
        let tables = |dir: &Path| -> Vec<String> {
            let mut v: Vec<String> = std::fs::read_dir(dir)
                .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
                .filter_map(|e| e.ok()?.file_name().into_string().ok())
                .filter(|f| f.ends_with(".parquet"))
                .collect();
            v.sort();
            v
        };
        let files = tables(&committed);
        assert_eq!(tables(&out.join(name)), files, "results/{name} holds other tables than a fresh reproduce");
        assert!(files.contains(&schema::table_file(schema::RUNS)), "results/{name} has no runs table");
        for file in files {
            let (fresh, committed) =
                (read(&out.join(name).join(&file)), read(&root.join("results").join(name).join(&file)));
            assert!(
                fresh.equals_missing(&committed),
                "results/{name}/{file} differs from a fresh reproduce: rerun `crossanchor reproduce --out /tmp/r` and commit its tables"
            );
        }
    }
    let summary = |dir: &Path| std::fs::read_to_string(dir.join("SUMMARY.md")).unwrap();
    assert_eq!(
        summary(&out),
        summary(&root.join("results")),
        "results/SUMMARY.md differs from a fresh reproduce: rerun `crossanchor reproduce` and commit it"
    );
}
