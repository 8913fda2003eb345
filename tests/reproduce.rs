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

/// Inside a checkout `reproduce` runs the specs of its sweeps/, so an edited spec is what runs;
/// it refuses to run it into a folder that holds the tables of the spec as it was, and changes
/// nothing there.
#[test]
fn an_edited_spec_is_refused_beside_the_old_tables() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let tmp = tempfile::tempdir().unwrap();
    let sweeps = tmp.path().join("sweeps");
    std::fs::create_dir_all(&sweeps).unwrap();
    for (name, _) in crossanchor::sweeps::SWEEPS {
        let f = format!("{name}.toml");
        std::fs::copy(root.join("sweeps").join(&f), sweeps.join(&f)).unwrap();
    }
    let spec = sweeps.join("paper-1d.toml");
    let text = std::fs::read_to_string(&spec).unwrap();
    let edited =
        text.lines().map(|l| if l.starts_with("replicates") { "replicates = 7" } else { l }).collect::<Vec<_>>();
    assert_ne!(edited.join("\n") + "\n", text, "paper-1d.toml has a replicates line");
    std::fs::write(&spec, edited.join("\n") + "\n").unwrap();
    let old = tmp.path().join("results").join("paper-1d");
    std::fs::create_dir_all(&old).unwrap();
    for e in std::fs::read_dir(root.join("results").join("paper-1d")).unwrap() {
        let e = e.unwrap();
        if e.file_type().unwrap().is_file() {
            std::fs::copy(e.path(), old.join(e.file_name())).unwrap();
        }
    }
    let before: Vec<_> = std::fs::read_dir(&old).unwrap().map(|e| e.unwrap().file_name()).collect();
    let out = Command::cargo_bin("crossanchor")
        .unwrap()
        .current_dir(tmp.path())
        .args(["reproduce", "--quiet"])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    let err = stderr.lines().last().unwrap();
    for needle in ["sweeps/paper-1d.toml", "results/paper-1d", "holds another sweep", "--out"] {
        assert!(err.contains(needle), "{needle:?} missing from {err:?}");
    }
    assert!(stderr.contains("specs from this checkout's sweeps/"), "says where the specs came from: {stderr}");
    let after: Vec<_> = std::fs::read_dir(&old).unwrap().map(|e| e.unwrap().file_name()).collect();
    assert_eq!(before, after, "the old tables' folder changed");
}

/// The README counts the sweeps `reproduce` runs from the list itself.
#[test]
fn the_readme_counts_the_sweeps_of_the_list() {
    let readme = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("README.md")).unwrap();
    let n = crossanchor::sweeps::SWEEPS.len();
    assert!(
        readme.contains(&format!("runs the {n} sweeps listed in `src/sweeps.rs`")),
        "README's reproduce section miscounts the {n} sweeps"
    );
    assert!(readme.contains(&format!("({n} sweeps,")), "README's reproduce timing miscounts the {n} sweeps");
}
