//! Table bodies (`[body] kind = "table"`, issue 23): a built-in body written as a table body
//! folder runs bit for bit as the body itself (run and sweep, one-to-one and one-to-many, slide1d
//! and arm2d); bad folders are refused with one line naming the file; `body import` makes a body
//! of a log; `--resume` refuses a changed file; a sweep folder moved with its body is the same
//! sweep there.

use polars::prelude::*;
use std::path::{Path, PathBuf};
use std::process::Output;

fn crossanchor<S: AsRef<std::ffi::OsStr>>(args: &[S]) -> Output {
    std::process::Command::new(env!("CARGO_BIN_EXE_crossanchor"))
        .args(args)
        .env("CROSSANCHOR_CACHE", "off")
        .output()
        .expect("the binary runs")
}

fn ok(out: Output) -> String {
    assert!(out.status.success(), "failed: {}", String::from_utf8_lossy(&out.stderr));
    String::from_utf8(out.stdout).unwrap()
}

/// The one line of a refused command, which must name every needle.
fn refused(out: Output, needles: &[&str]) -> String {
    assert!(!out.status.success(), "succeeded: {}", String::from_utf8_lossy(&out.stdout));
    let err = String::from_utf8_lossy(&out.stderr).trim().to_string();
    assert_eq!(err.lines().count(), 1, "not one line: {err}");
    for n in needles {
        assert!(err.contains(n), "{n:?} not in {err:?}");
    }
    err
}

/// `body table BODY --folder DIR` with `args`.
fn export(dir: &Path, body: &str, args: &[&str]) {
    let mut a = vec!["body", "table", body, "--folder", dir.to_str().unwrap()];
    a.extend(args);
    crossanchor(&a).status.success().then_some(()).expect("export");
}

fn read_parquet(path: &Path) -> DataFrame {
    ParquetReader::new(std::fs::File::open(path).unwrap()).finish().unwrap()
}

/// A small sweep spec of `body` (a `[body]` section's lines) over two etas and, with `adapt`,
/// topographic adaptation.
fn spec(body: &str, adapt: bool) -> String {
    let adapt = if adapt { "adapt = \"topographic\"\n" } else { "" };
    format!(
        "name = \"tb\"\nseed = 5\nreplicates = 3\n\n[body]\n{body}\n\n[learner]\neta = 0.1\neta_t = 2.0\neta_o = 2.0\nsigma = 0.5\n{adapt}\n[run]\ntrials = 3000\ncurve_every = 500\nsnapshots = [0, 3000]\n\n[grid]\n\"learner.eta\" = [0.1, 0.2]\n"
    )
}

/// The runs table of a sweep of `text` (written as `name`.toml into `dir`), without the body
/// kind column (the only one that names the body).
fn swept(dir: &Path, name: &str, text: &str) -> DataFrame {
    let path = dir.join(format!("{name}.toml"));
    std::fs::write(&path, text).unwrap();
    let out = dir.join(name);
    ok(crossanchor(&["sweep", path.to_str().unwrap(), "--out", out.to_str().unwrap(), "--quiet"]));
    let df = read_parquet(&out.join("runs.parquet"));
    // A built-in body's geometry parameters are columns; a table body has none: compare the rest.
    let body: Vec<String> = df
        .get_column_names()
        .iter()
        .map(|n| n.to_string())
        .filter(|n| n.starts_with("body.") && n != "body.nt" && n != "body.no")
        .collect();
    df.drop_many(body)
}

#[test]
fn a_table_body_made_from_a_built_in_body_runs_as_it_bit_for_bit() {
    let tmp = tempfile::tempdir().unwrap();
    // One-to-one and one-to-many, on a line and on grids.
    let bodies = [
        ("slide1d", 10, 10, ""),
        ("slide1d", 12, 6, ""),
        ("arm2d", 9, 9, "resolution = 6"),
        ("arm2d", 16, 4, "resolution = 6"),
    ];
    for (k, (kind, nt, no, extra)) in bodies.into_iter().enumerate() {
        let folder = tmp.path().join(format!("body{k}"));
        let (nt_s, no_s) = (nt.to_string(), no.to_string());
        let mut args = vec!["--nt", &nt_s, "--no", &no_s];
        let set = extra.replace(" = ", "=");
        if !extra.is_empty() {
            args.extend(["--set", &set]);
        }
        export(&folder, kind, &args);
        for adapt in [false, true] {
            let built = format!("kind = \"{kind}\"\nnt = {nt}\nno = {no}\n{extra}");
            let table = format!("kind = \"table\"\npath = \"body{k}\"");
            let a = swept(tmp.path(), &format!("b{k}{adapt}"), &spec(&built, adapt));
            let b = swept(tmp.path(), &format!("t{k}{adapt}"), &spec(&table, adapt));
            assert_eq!(a.height(), 6);
            assert!(a.equals_missing(&b), "{kind} {nt}x{no} adapt {adapt}: the runs differ\n{a}\n{b}");
        }
        // One run by flags: the same output but for the body's name.
        let run = |body: &[&str]| {
            let mut a =
                vec!["run", "--trials", "2000", "--seed", "3", "--sigma", "0.5", "--eta-t", "2", "--eta-o", "2"];
            a.extend(body);
            let out = ok(crossanchor(&a));
            out.lines().skip(1).collect::<Vec<_>>().join("\n")
        };
        let mut built = vec!["--body", kind, "--nt", &nt_s, "--no", &no_s];
        if !extra.is_empty() {
            built.extend(["--set", &set]);
        }
        let table = ["--body", "table", "--body-path", folder.to_str().unwrap()];
        assert_eq!(run(&built), run(&table), "{kind} {nt}x{no}: run differs");
    }
}

/// A good table body folder: 3 t-nodes on a line, 3 o-nodes, one-to-one truth, `events` its
/// events CSV.
fn folder(dir: &Path, manifest_extra: &str, events: &str, truth: &str) -> PathBuf {
    std::fs::create_dir_all(dir).unwrap();
    let manifest = format!(
        "format = \"crossanchor-table-body/1\"\nname = \"tiny\"\nnt = 3\nno = 3\nevents = \"events.csv\"\ntruth = \"truth.csv\"\n{manifest_extra}\n[topology]\nt = {{ grid = [1, 3] }}\no = {{ grid = [1, 3] }}\n\n[provenance]\nseed = 1\n"
    );
    std::fs::write(dir.join("body.toml"), manifest).unwrap();
    std::fs::write(dir.join("events.csv"), events).unwrap();
    std::fs::write(dir.join("truth.csv"), truth).unwrap();
    dir.to_path_buf()
}

const EVENTS: &str = "i,j,p\n0,0,0.2\n0,1,0.05\n0,-1,0.1\n1,1,0.2\n1,-1,0.1\n2,2,0.2\n2,1,0.05\n2,-1,0.1\n";
const TRUTH: &str = "t_node,o_node\n0,0\n1,1\n2,2\n";

fn show(dir: &Path) -> Output {
    crossanchor(&["body", "show", "table", "--body-path", dir.to_str().unwrap()])
}

#[test]
fn body_show_prints_a_table_body() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = folder(&tmp.path().join("b"), "description = \"a tiny body\"", EVENTS, TRUTH);
    let out = ok(show(&dir));
    for needle in [
        "body table  N_t = 3  N_o = 3",
        "table body \"tiny\"",
        "a tiny body",
        "sha256 ",
        "events.csv",
        "provenance:",
        "seed = 1",
        "event probability per trial: 0.700000 of 1.000000",
        "ground truth (t_node -> o_node): 0->0 1->1 2->2",
        // (t0 and t2 also see o1 at 25% of their strongest.)
        "double-touching layer: [1]",
        "self-occlusion layer:  [0, 2]",
    ] {
        assert!(out.contains(needle), "{needle:?} not in\n{out}");
    }
}

#[test]
fn each_bad_folder_is_refused_with_one_line_naming_its_file() {
    let tmp = tempfile::tempdir().unwrap();
    let cases: Vec<(&str, String, String, String, Vec<&str>)> = vec![
        (
            "p above 1",
            String::new(),
            EVENTS.replace("0,0,0.2", "0,0,1.2"),
            TRUTH.into(),
            vec!["events.csv", "line 2", "[0, 1]"],
        ),
        (
            "p below 0",
            String::new(),
            EVENTS.replace("0,0,0.2", "0,0,-0.2"),
            TRUTH.into(),
            vec!["events.csv", "line 2", "[0, 1]"],
        ),
        (
            "p not a number",
            String::new(),
            EVENTS.replace("0,0,0.2", "0,0,x"),
            TRUTH.into(),
            vec!["events.csv:2", "p must be a number"],
        ),
        (
            "sum above 1",
            String::new(),
            EVENTS.replace("0,-1,0.1", "0,-1,0.4"),
            TRUTH.into(),
            vec!["events.csv", "sum to", "above 1"],
        ),
        (
            "t-node out of range",
            String::new(),
            format!("{EVENTS}3,0,0.0\n"),
            TRUTH.into(),
            vec!["events.csv", "line 10", "i = 3", "nt = 3"],
        ),
        (
            "o-node out of range",
            String::new(),
            format!("{EVENTS}1,3,0.0\n"),
            TRUTH.into(),
            vec!["events.csv", "j = 3", "no = 3"],
        ),
        ("j below -1", String::new(), format!("{EVENTS}1,-2,0.0\n"), TRUTH.into(), vec!["events.csv", "j = -2"]),
        (
            "duplicate row",
            String::new(),
            format!("{EVENTS}1,1,0.0\n"),
            TRUTH.into(),
            vec!["events.csv", "line 10", "duplicate", "line 5"],
        ),
        ("bad header", String::new(), EVENTS.replace("i,j,p", "i,j,q"), TRUTH.into(), vec!["events.csv:1", "header"]),
        (
            "truth node without events",
            String::new(),
            EVENTS.replace("2,2,0.2\n2,1,0.05\n", "2,1,0.05\n"),
            TRUTH.into(),
            vec!["truth.csv:4", "o-node 2", "no co-occurrence"],
        ),
        ("truth out of range", String::new(), EVENTS.into(), format!("{TRUTH}3,0\n"), vec!["truth.csv:5", "t_node 3"]),
        (
            "duplicate truth",
            String::new(),
            EVENTS.into(),
            format!("{TRUTH}1,1\n"),
            vec!["truth.csv:5", "duplicate pair 1,1", "line 3"],
        ),
        (
            "nt/no mismatch",
            String::new(),
            EVENTS.replace("2,2,0.2\n2,1,0.05\n2,-1,0.1\n", "1,0,0.2\n"),
            "t_node,o_node\n0,0\n1,1\n".into(),
            vec!["body.toml", "nt = 3", "node 2"],
        ),
        ("unknown key", "colour = 1".into(), EVENTS.into(), TRUTH.into(), vec!["body.toml:7", "colour"]),
        ("wrong format", String::new(), EVENTS.into(), TRUTH.into(), vec!["body.toml", "format"]),
    ];
    for (what, extra, events, truth, needles) in cases {
        let dir = folder(&tmp.path().join(what.replace([' ', '/'], "_")), &extra, &events, &truth);
        if what == "wrong format" {
            let m = std::fs::read_to_string(dir.join("body.toml")).unwrap();
            std::fs::write(dir.join("body.toml"), m.replace("table-body/1", "table-body/9")).unwrap();
        }
        eprintln!("case: {what}");
        refused(show(&dir), &needles);
    }
    // A layer's topology: a grid of the wrong size, both kinds, a neighbour list that is not
    // symmetric.
    let edit = |name: &str, from: &str, to: &str| {
        let dir = folder(&tmp.path().join(name), "", EVENTS, TRUTH);
        let m = std::fs::read_to_string(dir.join("body.toml")).unwrap();
        std::fs::write(dir.join("body.toml"), m.replace(from, to)).unwrap();
        dir
    };
    refused(
        show(&edit("grid", "t = { grid = [1, 3] }", "t = { grid = [2, 2] }")),
        &["body.toml", "topology.t", "3 nodes"],
    );
    let both = edit("both", "t = { grid = [1, 3] }", "t = { grid = [1, 3], neighbours = \"n.csv\" }");
    refused(show(&both), &["topology.t", "exactly one"]);
    let nb = edit("nb", "o = { grid = [1, 3] }", "o = { neighbours = \"n.csv\" }");
    std::fs::write(nb.join("n.csv"), "node,neighbour\n0,1\n1,0\n1,2\n").unwrap();
    refused(show(&nb), &["n.csv:4", "1,2 has no row 2,1"]);
    std::fs::write(nb.join("n.csv"), "node,neighbour\n0,1\n1,0\n1,2\n2,1\n").unwrap();
    assert!(ok(show(&nb)).contains("o-layer: a neighbour list (2 pairs"));
    // Missing, a folder, a FIFO: refused without blocking.
    let gone = folder(&tmp.path().join("gone"), "", EVENTS, TRUTH);
    std::fs::remove_file(gone.join("truth.csv")).unwrap();
    refused(show(&gone), &["truth.csv", "cannot read"]);
    std::fs::create_dir(gone.join("truth.csv")).unwrap();
    refused(show(&gone), &["truth.csv", "not a regular file"]);
    std::fs::remove_dir(gone.join("truth.csv")).unwrap();
    let made = std::process::Command::new("mkfifo").arg(gone.join("truth.csv")).status();
    if made.is_ok_and(|s| s.success()) {
        refused(show(&gone), &["truth.csv", "not a regular file"]);
    }
    refused(show(&tmp.path().join("nowhere")), &["nowhere", "cannot read"]);
}

#[test]
fn a_parquet_event_table_reads_as_its_csv() {
    let tmp = tempfile::tempdir().unwrap();
    let csv = folder(&tmp.path().join("csv"), "", EVENTS, TRUTH);
    let pq = folder(&tmp.path().join("pq"), "", EVENTS, TRUTH);
    let m = std::fs::read_to_string(pq.join("body.toml")).unwrap();
    std::fs::write(pq.join("body.toml"), m.replace("events.csv", "events.parquet")).unwrap();
    let rows: Vec<(i32, i64, f64)> = EVENTS
        .lines()
        .skip(1)
        .map(|l| l.split(',').collect::<Vec<_>>())
        .map(|f| (f[0].parse().unwrap(), f[1].parse().unwrap(), f[2].parse().unwrap()))
        .collect();
    let write = |rows: &[(i32, i64, f64)], p_name: &str| {
        let mut df = DataFrame::new(
            rows.len(),
            vec![
                Column::new("i".into(), rows.iter().map(|r| r.0).collect::<Vec<_>>()),
                Column::new("j".into(), rows.iter().map(|r| r.1).collect::<Vec<_>>()),
                Column::new(p_name.into(), rows.iter().map(|r| r.2).collect::<Vec<_>>()),
            ],
        )
        .unwrap();
        ParquetWriter::new(std::fs::File::create(pq.join("events.parquet")).unwrap()).finish(&mut df).unwrap();
    };
    write(&rows, "p");
    let strip = |s: String| {
        s.lines().filter(|l| !l.contains("sha256") && !l.contains("table body")).collect::<Vec<_>>().join("\n")
    };
    assert_eq!(strip(ok(show(&csv))), strip(ok(show(&pq))));
    let mut bad = rows.clone();
    bad[3].2 = 1.5;
    write(&bad, "p");
    refused(show(&pq), &["events.parquet", "row 3", "[0, 1]"]);
    write(&rows, "prob");
    refused(show(&pq), &["events.parquet", "no column \"p\""]);
}

/// A sweep spec of the table body at `path` (relative to the spec).
fn table_spec(path: &str, learner: &str, body_extra: &str) -> String {
    spec(&format!("kind = \"table\"\npath = \"{path}\"\n{body_extra}"), false)
        .replace("sigma = 0.5\n", &format!("sigma = 0.5\n{learner}"))
}

#[test]
fn a_spec_refuses_what_a_table_body_cannot_take() {
    let tmp = tempfile::tempdir().unwrap();
    let short = EVENTS.replace("0,-1,0.1", "0,-1,0.05");
    folder(&tmp.path().join("b"), "", &short, TRUTH);
    let nb = folder(&tmp.path().join("nb"), "", EVENTS, TRUTH);
    let m = std::fs::read_to_string(nb.join("body.toml")).unwrap();
    std::fs::write(nb.join("body.toml"), m.replace("t = { grid = [1, 3] }", "t = { neighbours = \"n.csv\" }")).unwrap();
    std::fs::write(nb.join("n.csv"), "node,neighbour\n0,1\n1,0\n").unwrap();
    let cases: Vec<(String, Vec<&str>)> = vec![
        (table_spec("b", "", "false_touch_rate = 0.1"), vec!["body.false_touch_rate", "interference"]),
        (table_spec("b", "", "nt = 3"), vec!["body.nt", "body.toml"]),
        (table_spec("b", "no_occlusion = \"decay\"\n", ""), vec!["learner.no_occlusion", "sums to 0.95"]),
        (table_spec("nb", "adapt = \"topographic\"\n", ""), vec!["learner.adapt", "neighbour list"]),
        (table_spec("missing", "", ""), vec!["missing", "cannot read"]),
        (spec("kind = \"table\"", false), vec!["body.path", "missing"]),
        (spec("kind = \"slide1d\"\npath = \"b\"", false), vec!["body.path", "table"]),
        (table_spec("b", "", "").replace("\"learner.eta\" = [0.1, 0.2]", "\"body.nt\" = [3, 4]"), vec!["grid.body.nt"]),
    ];
    for (k, (text, needles)) in cases.into_iter().enumerate() {
        let path = tmp.path().join(format!("s{k}.toml"));
        std::fs::write(&path, text).unwrap();
        let out = tmp.path().join(format!("o{k}"));
        refused(crossanchor(&["sweep", path.to_str().unwrap(), "--out", out.to_str().unwrap(), "--quiet"]), &needles);
        assert!(!out.exists(), "case {k} wrote its folder");
    }
    // With skip (the default), a table summing below 1 sweeps; `run --direct` refuses it.
    let path = tmp.path().join("good.toml");
    std::fs::write(&path, table_spec("b", "", "")).unwrap();
    let out = tmp.path().join("good");
    ok(crossanchor(&["sweep", path.to_str().unwrap(), "--out", out.to_str().unwrap(), "--quiet"]));
    let b = tmp.path().join("b");
    refused(
        crossanchor(&["run", "--body", "table", "--body-path", b.to_str().unwrap(), "--direct"]),
        &["--direct", "sums to"],
    );
    let direct = ok(crossanchor(&["run", "--body", "table", "--body-path", nb.to_str().unwrap(), "--direct"]));
    assert!(direct.contains("(direct mode)"));
}

#[test]
fn resume_report_and_map_refuse_a_changed_file_naming_it() {
    let tmp = tempfile::tempdir().unwrap();
    let b = folder(&tmp.path().join("b"), "", EVENTS, TRUTH);
    let path = tmp.path().join("s.toml");
    std::fs::write(&path, table_spec("b", "", "")).unwrap();
    let out = tmp.path().join("out");
    let sweep = |extra: &[&str]| {
        let mut a = vec!["sweep", path.to_str().unwrap(), "--out", out.to_str().unwrap(), "--quiet"];
        a.extend(extra);
        crossanchor(&a)
    };
    ok(sweep(&[]));
    let manifest = std::fs::read_to_string(out.join("manifest.toml")).unwrap();
    assert!(manifest.contains("[body.sha256]") || manifest.contains("sha256"), "{manifest}");
    let events_sha = crossanchor::store::seal::digest(&b.join("events.csv")).unwrap();
    assert!(manifest.contains(&events_sha), "the manifest lacks the events' SHA-256:\n{manifest}");
    // The same files: resume is a no-op, and the report reads the body again.
    ok(sweep(&["--resume"]));
    ok(crossanchor(&["report", out.to_str().unwrap()]));
    assert!(out.join("REPORT.md").exists());
    std::fs::write(b.join("events.csv"), EVENTS.replace("0,1,0.05", "0,1,0.04")).unwrap();
    refused(sweep(&["--resume"]), &["events.csv", "changed since the sweep recorded it"]);
    refused(crossanchor(&["report", out.to_str().unwrap()]), &["events.csv", "changed"]);
    // Restored, it is the same sweep again.
    std::fs::write(b.join("events.csv"), EVENTS).unwrap();
    ok(sweep(&["--resume"]));
}

#[test]
fn a_sweep_folder_moved_with_its_body_is_the_same_sweep_there() {
    let tmp = tempfile::tempdir().unwrap();
    let (a, moved) = (tmp.path().join("a"), tmp.path().join("moved"));
    folder(&a.join("bodies").join("b"), "", EVENTS, TRUTH);
    std::fs::create_dir_all(a.join("sweeps")).unwrap();
    std::fs::write(a.join("sweeps").join("s.toml"), table_spec("../bodies/b", "", "")).unwrap();
    let sweep = |root: &Path, extra: &[&str]| {
        let (spec, out) = (root.join("sweeps").join("s.toml"), root.join("results").join("out"));
        let mut args = vec!["sweep", spec.to_str().unwrap(), "--out", out.to_str().unwrap()];
        args.extend(extra);
        crossanchor(&args)
    };
    ok(sweep(&a, &["--quiet"]));
    let out = |root: &Path| root.join("results").join("out");
    let manifest = std::fs::read_to_string(out(&a).join("manifest.toml")).unwrap();
    // The recorded spec names the body relative to the sweep folder, and nothing of `a`.
    assert!(manifest.contains("path = \"../../bodies/b/body.toml\""), "{manifest}");
    assert!(!manifest.contains(a.to_str().unwrap()), "the manifest names the checkout:\n{manifest}");
    let runs = std::fs::read(out(&a).join("runs.parquet")).unwrap();
    std::fs::rename(&a, &moved).unwrap();
    // There, the spec is the same sweep: complete, resumable, mergeable and reported.
    let again = sweep(&moved, &[]);
    assert!(String::from_utf8_lossy(&again.stderr).contains("already complete"), "{again:?}");
    ok(sweep(&moved, &["--resume", "--quiet"]));
    ok(crossanchor(&["merge", out(&moved).to_str().unwrap()]));
    ok(crossanchor(&["report", out(&moved).to_str().unwrap()]));
    assert!(out(&moved).join("REPORT.md").exists());
    assert_eq!(std::fs::read(out(&moved).join("runs.parquet")).unwrap(), runs, "the runs table changed");
    assert_eq!(std::fs::read_to_string(out(&moved).join("manifest.toml")).unwrap(), manifest);
    // A changed file is still named, at its new place.
    std::fs::write(moved.join("bodies").join("b").join("events.csv"), EVENTS.replace("0,1,0.05", "0,1,0.04")).unwrap();
    let err = refused(sweep(&moved, &["--resume", "--quiet"]), &["events.csv", "changed since the sweep recorded it"]);
    assert!(err.contains(moved.to_str().unwrap()), "{err}");
}

#[test]
fn import_makes_a_table_body_of_a_log() {
    let tmp = tempfile::tempdir().unwrap();
    let log = tmp.path().join("log.csv");
    // 8 logged touches over 10 trials on 2 x 2 nodes.
    std::fs::write(&log, "trial,t_node,o_node\n0,0,0\n1,0,0\n2,0,\n4,1,1\n5,1,1\n6,1,0\n8,1,\n9,0,0\n").unwrap();
    let truth = tmp.path().join("truth.csv");
    std::fs::write(&truth, "t_node,o_node\n0,0\n1,1\n").unwrap();
    let out = tmp.path().join("robot");
    let import = |extra: &[&str], out: &Path| {
        let mut a =
            vec!["body", "import", log.to_str().unwrap(), "--nt", "2", "--no", "2", "--out", out.to_str().unwrap()];
        a.extend(extra);
        crossanchor(&a)
    };
    refused(import(&[], &out), &["--trials", "missing", "8 rows"]);
    refused(import(&["--trials", "7"], &out), &["--trials", "fewer", "8 rows"]);
    let bad_truth = tmp.path().join("bad_truth.csv");
    std::fs::write(&bad_truth, "t_node,o_node\n0,0\n1,2\n").unwrap();
    let (l, t, o) = (log.to_str().unwrap(), bad_truth.to_str().unwrap(), out.to_str().unwrap());
    let three = ["body", "import", l, "--nt", "2", "--no", "3", "--trials", "10", "--truth", t, "--out", o];
    refused(crossanchor(&three), &["bad_truth.csv", "o-node 2", "no occlusion event"]);
    assert!(!out.exists());
    ok(import(&["--trials", "10", "--truth", truth.to_str().unwrap()], &out));
    let events = std::fs::read_to_string(out.join("events.csv")).unwrap();
    for row in ["0,0,3e-1", "0,-1,1e-1", "1,0,1e-1", "1,1,2e-1", "1,-1,1e-1"] {
        assert!(events.lines().any(|l| l == row), "{row} not in\n{events}");
    }
    // A pair that never occurred is left out (p = 0 where a table body has no row).
    assert!(!events.lines().any(|l| l.starts_with("0,1,")), "a zero pair is written:\n{events}");
    let m = std::fs::read_to_string(out.join("body.toml")).unwrap();
    for needle in ["trials = 10", "rows = 8", "log_sha256", "grid = [1, 2]"] {
        assert!(m.contains(needle), "{needle} not in\n{m}");
    }
    let shown = ok(show(&out));
    assert!(shown.contains("ground truth (t_node -> o_node): 0->0 1->1"), "{shown}");
    assert!(shown.contains("event probability per trial: 0.600000 of 0.800000"), "{shown}");
    // Swept, sampling from the empirical table (and its 20% of trials that touch nothing).
    let path = tmp.path().join("s.toml");
    std::fs::write(&path, table_spec("robot", "", "")).unwrap();
    let swept = tmp.path().join("swept");
    ok(crossanchor(&["sweep", path.to_str().unwrap(), "--out", swept.to_str().unwrap(), "--quiet"]));
    let runs = read_parquet(&swept.join("runs.parquet"));
    let events: u64 = runs.column("events").unwrap().as_materialized_series().sum().unwrap();
    // 6 runs of 3,000 trials at 0.6 events a trial.
    let expect = 6.0 * 3000.0 * 0.6;
    assert!((events as f64 - expect).abs() < 0.05 * expect, "{events} events, expected about {expect}");
    // Without --truth the folder has an empty truth and still loads.
    let bare = tmp.path().join("bare");
    ok(import(&["--trials", "8", "--layout", "arm2d"], &bare));
    assert!(ok(show(&bare)).contains("ground truth (t_node -> o_node):\n"));
}
