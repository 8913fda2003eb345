//! The command line as a user meets it: `body show`, `body table`, `run` and `learn`, their
//! outputs, and one-line errors for bad input. (`sweep` and `merge` are in tests/sweep.rs.)

mod common;
use assert_cmd::cargo::cargo_bin_cmd;
use std::path::Path;

fn ca() -> assert_cmd::Command {
    cargo_bin_cmd!("crossanchor")
}

/// Runs the command and returns its stdout; fails unless it succeeds.
fn ok(cmd: &mut assert_cmd::Command) -> String {
    let out = cmd.output().unwrap();
    assert!(out.status.success(), "command failed ({}): {}", out.status, String::from_utf8_lossy(&out.stderr));
    String::from_utf8(out.stdout).unwrap()
}

/// Runs the command, which must fail as [`common::one_line_error`] says.
fn one_line_error(cmd: &mut assert_cmd::Command, needles: &[&str]) -> String {
    common::one_line_error(cmd.output().unwrap(), needles)
}

/// The list printed after `label` on the line that starts with it, e.g. "  double-touching layer: [0, 3]".
fn listed(text: &str, label: &str) -> Vec<usize> {
    let line = text
        .lines()
        .find(|l| l.trim_start().starts_with(label))
        .unwrap_or_else(|| panic!("no line {label:?} in:\n{text}"));
    let inner = line.split_once('[').and_then(|(_, r)| r.split_once(']')).map(|(l, _)| l).unwrap();
    inner.split(',').map(str::trim).filter(|s| !s.is_empty()).map(|s| s.parse().unwrap()).collect()
}

#[test]
fn body_show_prints_cues_and_ground_truth() {
    let out = ok(ca().args(["body", "show", "slide1d"]));
    assert!(out.starts_with("body slide1d  N_t = 10  N_o = 10"), "{out}");
    let truth: String = (0..10).map(|i| format!(" {i}->{i}")).collect();
    assert!(out.contains(&format!("ground truth (t_node -> o_node):{truth}\n")), "{out}");
    assert!(out.contains("cue nodes"), "{out}");
    let t = listed(&out, "double-touching layer:");
    let o = listed(&out, "self-occlusion layer:");
    assert!(t.contains(&0), "t-node 0 should be listed as a cue: {t:?}");
    assert!(o.contains(&9), "o-node 9 should be listed as a cue: {o:?}");
    // Every geometry parameter is listed with its value.
    for key in ["trunk_length", "camera_distance", "shoulder_x", "resolution"] {
        assert!(out.lines().any(|l| l.trim_start().starts_with(key)), "parameter {key} not listed:\n{out}");
    }
    // Node counts and geometry from flags.
    let out = ok(ca().args(["body", "show", "slide1d", "--nt", "12", "--no", "6", "--set", "camera_distance=0.6"]));
    assert!(out.starts_with("body slide1d  N_t = 12  N_o = 6"), "{out}");
    assert!(out.contains(" 10->5 11->5\n"), "{out}");
    assert!(out.lines().any(|l| l.trim_start().starts_with("camera_distance") && l.contains("0.6")), "{out}");
}

#[test]
fn body_show_arm2d_prints_the_grid_layout() {
    let out = ok(ca().args(["body", "show", "arm2d"]));
    assert!(out.starts_with("body arm2d  N_t = 25  N_o = 25"), "{out}");
    assert!(out.contains("t-nodes on a 5 x 5 grid"), "{out}");
    assert!(out.contains(" 24->24\n"), "{out}");
}

/// Rows of a three-column CSV with the given header, parsed.
fn read_csv3<A: std::str::FromStr, B: std::str::FromStr>(text: &str, header: &str) -> Vec<(A, B, f64)>
where
    A::Err: std::fmt::Debug,
    B::Err: std::fmt::Debug,
{
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some(header), "header:\n{text}");
    lines
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            assert_eq!(f.len(), 3, "row {l:?}");
            (f[0].parse().unwrap(), f[1].parse().unwrap(), f[2].parse().unwrap())
        })
        .collect()
}

fn read_table(path: &Path) -> Vec<(usize, i64, f64)> {
    read_csv3(&std::fs::read_to_string(path).unwrap(), "i,j,p")
}

#[test]
fn body_table_writes_table_and_truth() {
    let tmp = tempfile::tempdir().unwrap();
    let (table, truth) = (tmp.path().join("F.csv"), tmp.path().join("T.csv"));
    let out = ok(ca().args(["body", "table", "slide1d", "--out"]).arg(&table).arg("--truth").arg(&truth));
    assert!(out.is_empty(), "body table prints nothing on stdout: {out:?}");
    let rows = read_table(&table);
    // One row per (i, j) plus one (i, -1) per t-node.
    assert_eq!(rows.len(), 10 * 11);
    for i in 0..10 {
        let js: Vec<i64> = rows.iter().filter(|r| r.0 == i).map(|r| r.1).collect();
        let mut want: Vec<i64> = (0..10).collect();
        want.push(-1);
        assert_eq!(js, want, "rows of t-node {i}");
    }
    assert!(rows.iter().all(|r| r.2 >= 0.0 && r.2.is_finite()), "negative or non-finite p");
    let total: f64 = rows.iter().map(|r| r.2).sum();
    assert!((total - 1.0).abs() < 1e-9, "p sums to {total}");
    let none: f64 = rows.iter().filter(|r| r.1 == -1).map(|r| r.2).sum();
    assert!(none > 0.0 && none < 1.0, "touches without occlusion: {none}");
    // The ground truth.
    let t = std::fs::read_to_string(&truth).unwrap();
    let want: String = std::iter::once("t_node,o_node".to_string())
        .chain((0..10).map(|i| format!("{i},{i}")))
        .map(|l| l + "\n")
        .collect();
    assert_eq!(t, want);

    // Existing files are kept unless --force.
    let before = std::fs::read(&table).unwrap();
    one_line_error(
        ca().args(["body", "table", "slide1d", "--nt", "12", "--no", "6", "--out"]).arg(&table),
        &["F.csv", "--force"],
    );
    assert_eq!(std::fs::read(&table).unwrap(), before, "a refused write changed the file");
    // An existing --truth file refuses the whole command: the new table is not written either.
    let other = tmp.path().join("G.csv");
    one_line_error(ca().args(["body", "table", "slide1d", "--out"]).arg(&other).arg("--truth").arg(&truth), &["T.csv"]);
    assert!(!other.exists(), "the table was written although the truth file was refused");
    // With --force both are replaced.
    ok(ca()
        .args(["body", "table", "slide1d", "--nt", "12", "--no", "6", "--force", "--out"])
        .arg(&table)
        .arg("--truth")
        .arg(&truth));
    assert_eq!(read_table(&table).len(), 12 * 7);
    let t = std::fs::read_to_string(&truth).unwrap();
    assert!(t.starts_with("t_node,o_node\n0,0\n1,0\n2,1\n"), "{t}");
    assert_eq!(t.lines().count(), 13);
}

const RUN: [&str; 17] = [
    "run", "--body", "slide1d", "--nt", "10", "--no", "10", "--trials", "4000", "--sigma", "0.5", "--eta-t", "2",
    "--eta-o", "2", "--seed", "1",
];

#[test]
fn run_converges_and_is_deterministic() {
    let a = ok(ca().args(RUN));
    assert!(
        a.lines().any(|l| l.starts_with("final matching error: 0 ")),
        "the paper's 1-D run should end with no mismatched connection:\n{a}"
    );
    assert!(a.lines().any(|l| l.starts_with("status: converged (bound")), "{a}");
    assert!(a.lines().any(|l| l.starts_with("mapping accuracy: 1.000 ")), "{a}");
    let b = ok(ca().args(RUN));
    assert_eq!(a, b, "the same seed printed different output");
    // Another seed explores differently.
    let mut args = RUN.to_vec();
    *args.last_mut().unwrap() = "2";
    let c = ok(ca().args(&args));
    assert_ne!(a, c, "seeds 1 and 2 printed the same run");
}

fn write(path: &Path, text: &str) {
    std::fs::write(path, text).unwrap();
}

const EVENTS: &str = "trial,t_node,o_node\n1,0,0\n2,1,1\n3,2,\n4,2,2\n5,0,0\n";

fn read_weights(text: &str) -> Vec<(usize, usize, f64)> {
    read_csv3(text, "i,j,w")
}

#[test]
fn learn_prints_weights_csv() {
    let tmp = tempfile::tempdir().unwrap();
    let events = tmp.path().join("E.csv");
    write(&events, EVENTS);
    let out = ok(ca().args(["learn", "--events"]).arg(&events).args(["--nt", "3", "--no", "3"]));
    let w = read_weights(&out);
    let cells: Vec<(usize, usize)> = w.iter().map(|r| (r.0, r.1)).collect();
    assert_eq!(cells, (0..3).flat_map(|i| (0..3).map(move |j| (i, j))).collect::<Vec<_>>());
    // The diagonal events strengthened the diagonal, nothing else moved off zero.
    for &(i, j, v) in &w {
        if i == j {
            assert!(v > 0.0 && v < 1.0, "w[{i},{j}] = {v}");
        } else {
            assert_eq!(v, 0.0, "w[{i},{j}]");
        }
    }
    // The first event on zero weights moves its winner by eta (0.1): td = od = 1.
    let once = tmp.path().join("one.csv");
    write(&once, "trial,t_node,o_node\n7,1,2\n");
    let w = read_weights(&ok(ca().args(["learn", "--events"]).arg(&once).args(["--nt", "3", "--no", "3"])));
    assert_eq!(w.iter().find(|r| (r.0, r.1) == (1, 2)).unwrap().2, 0.1);
    // Learner flags apply.
    let w2 = read_weights(&ok(ca()
        .args(["learn", "--events"])
        .arg(&once)
        .args(["--nt", "3", "--no", "3", "--eta", "0.25"])));
    assert_eq!(w2.iter().find(|r| (r.0, r.1) == (1, 2)).unwrap().2, 0.25);
}

#[test]
fn learn_with_truth_writes_weights_and_curve() {
    let tmp = tempfile::tempdir().unwrap();
    let (events, truth, dir) = (tmp.path().join("E.csv"), tmp.path().join("T.csv"), tmp.path().join("out"));
    write(&events, EVENTS);
    write(&truth, "t_node,o_node\n0,0\n1,1\n2,2\n");
    let printed = ok(ca().args(["learn", "--events"]).arg(&events).args(["--nt", "3", "--no", "3"]));
    let out = ok(ca()
        .args(["learn", "--events"])
        .arg(&events)
        .args(["--nt", "3", "--no", "3", "--truth"])
        .arg(&truth)
        .arg("--out")
        .arg(&dir));
    assert!(out.is_empty(), "with --out the weights go to the folder, not stdout: {out:?}");
    assert_eq!(std::fs::read_to_string(dir.join("weights.csv")).unwrap(), printed);
    let curve = std::fs::read_to_string(dir.join("curve.csv")).unwrap();
    let mut lines = curve.lines();
    assert_eq!(lines.next(), Some("trial,errors"));
    let rows: Vec<(u64, u64)> = lines
        .map(|l| {
            let (t, e) = l.split_once(',').unwrap();
            (t.parse().unwrap(), e.parse().unwrap())
        })
        .collect();
    assert_eq!(rows.iter().map(|r| r.0).collect::<Vec<_>>(), vec![1, 2, 3, 4, 5], "one curve point per logged trial");
    // Zero weights: the three true pairs are below `matched`; after five small steps still are.
    assert!(rows.iter().all(|r| r.1 == 3), "{rows:?}");
    // The folder must be new or empty.
    one_line_error(
        ca().args(["learn", "--events"]).arg(&events).args(["--nt", "3", "--no", "3", "--out"]).arg(&dir),
        &["out", "empty"],
    );
}

#[test]
fn bad_flags_give_one_line_errors() {
    one_line_error(ca().args(["run", "--body", "foo"]), &["foo", "slide1d"]);
    one_line_error(ca().args(["run", "--nt", "0"]), &["--nt", "1 to 4096"]);
    one_line_error(ca().args(["run", "--no", "2.5"]), &["--no", "2.5"]);
    one_line_error(ca().args(["run", "--nt", "-1"]), &["--nt", "whole number", "-1"]);
    one_line_error(ca().args(["run", "--set", "nt=0"]), &["body.nt"]);
    one_line_error(ca().args(["run", "--sigma", "0"]), &["learner.sigma"]);
    one_line_error(ca().args(["run", "--sigma", "-1"]), &["learner.sigma", "-1"]);
    one_line_error(ca().args(["run", "--eta", "0"]), &["learner.eta"]);
    one_line_error(ca().args(["run", "--eta", "1.5"]), &["learner.eta"]);
    one_line_error(ca().args(["run", "--eta-t", "-0.5"]), &["learner.eta_t"]);
    one_line_error(ca().args(["run", "--rule", "oja"]), &["learner.rule", "self-decay"]);
    one_line_error(ca().args(["run", "--set", "foo=1"]), &["body.foo"]);
    one_line_error(ca().args(["run", "--set", "camera_distance=abc"]), &["body.camera_distance"]);
    one_line_error(ca().args(["run", "--set", "shoulder_x=0.2"]), &["body.shoulder_x"]);
    one_line_error(ca().args(["body", "show", "arm2d", "--set", "shoulder_x=0.1"]), &["body.shoulder_x"]);
    one_line_error(ca().args(["body", "show", "slide1d", "--nt", "-3"]), &["--nt", "-3"]);
    one_line_error(ca().args(["body", "show", "cube"]), &["body", "cube", "arm2d"]);
    // Typed flags: the value's own error, as one line.
    one_line_error(ca().args(["run", "--no-occlusion", "maybe"]), &["learner.no_occlusion", "skip, decay"]);
    one_line_error(ca().args(["run", "--init", "uniform:2"]), &["learner.init", "uniform:SCALE"]);
    one_line_error(ca().args(["run", "--trials", "many"]), &["--trials", "whole number"]);
    one_line_error(ca().args(["sweep", "x.toml", "--out", "o", "--shard", "4/2"]), &["--shard", "K/N"]);
    one_line_error(ca().args(["sweep", "x.toml", "--out", "o", "--shard", "autox"]), &["--shard", "auto"]);
}

#[test]
fn bad_event_logs_give_one_line_errors() {
    let tmp = tempfile::tempdir().unwrap();
    let learn = |path: &Path| {
        let mut c = ca();
        c.args(["learn", "--events"]).arg(path).args(["--nt", "3", "--no", "3"]);
        c
    };
    let bad = tmp.path().join("bad.csv");
    write(&bad, "trial,t_node,o_node\n1,0,0\n2,1,x\n3,2,2\n");
    one_line_error(&mut learn(&bad), &["bad.csv:3", "o_node"]);
    let bad_trial = tmp.path().join("bad_trial.csv");
    write(&bad_trial, "trial,t_node,o_node\n1,0,0\n2.5,1,1\n");
    one_line_error(&mut learn(&bad_trial), &["bad_trial.csv:3", "trial"]);
    let range = tmp.path().join("range.csv");
    write(&range, "trial,t_node,o_node\n1,0,0\n2,1,1\n3,5,1\n");
    one_line_error(&mut learn(&range), &["range.csv:4", "t_node", "5"]);
    let orange = tmp.path().join("orange.csv");
    write(&orange, "trial,t_node,o_node\n1,0,3\n");
    one_line_error(&mut learn(&orange), &["orange.csv:2", "o_node"]);
    let header = tmp.path().join("header.csv");
    write(&header, "t,i,j\n1,0,0\n");
    one_line_error(&mut learn(&header), &["header.csv:1"]);
    let order = tmp.path().join("order.csv");
    write(&order, "trial,t_node,o_node\n5,0,0\n4,1,1\n");
    one_line_error(&mut learn(&order), &["order.csv:3"]);
    let missing = tmp.path().join("missing.csv");
    one_line_error(&mut learn(&missing), &["missing.csv"]);
    // A truth file with a node out of range.
    let events = tmp.path().join("E.csv");
    write(&events, EVENTS);
    let truth = tmp.path().join("T.csv");
    write(&truth, "t_node,o_node\n0,0\n1,7\n");
    one_line_error(learn(&events).arg("--truth").arg(&truth), &["T.csv:3", "o_node"]);
    one_line_error(ca().args(["learn", "--events"]).arg(&events).args(["--nt", "0", "--no", "3"]), &["--nt"]);
}

#[test]
fn learn_with_truth_prints_the_outcome_like_run() {
    let tmp = tempfile::tempdir().unwrap();
    let (events, truth) = (tmp.path().join("E.csv"), tmp.path().join("T.csv"));
    write(&events, EVENTS);
    write(&truth, "t_node,o_node\n0,0\n1,1\n2,2\n");
    let out = ca()
        .args(["learn", "--events"])
        .arg(&events)
        .args(["--nt", "3", "--no", "3", "--truth"])
        .arg(&truth)
        .output()
        .unwrap();
    assert!(out.status.success());
    let err = String::from_utf8(out.stderr).unwrap();
    // Zero weights after five small steps: the three true pairs are not yet bound.
    for needle in ["status: not_converged (not bound", "final matching error: 3", "mapping accuracy:", "events: "] {
        assert!(err.contains(needle), "{needle:?} missing from learn's stderr:\n{err}");
    }
    assert!(String::from_utf8(out.stdout).unwrap().starts_with("i,j,w\n"), "stdout keeps only the weights' CSV");
}

/// A reader that closes the pipe after the first line (`crossanchor ... | head -1`) ends the
/// output quietly with exit 0, as CLIs do.
#[test]
fn a_closed_pipe_ends_quietly() {
    use std::io::{BufRead, BufReader};
    use std::process::{Command, Stdio};
    let tmp = tempfile::tempdir().unwrap();
    let events = tmp.path().join("E.csv");
    // Enough rows that the weights of 60 x 60 nodes overflow the pipe's buffer.
    let mut log = String::from("trial,t_node,o_node\n");
    for k in 1..=200 {
        log += &format!("{k},{},{}\n", k % 60, k % 60);
    }
    write(&events, &log);
    let bin = assert_cmd::cargo::cargo_bin!("crossanchor");
    let runs: [Vec<std::ffi::OsString>; 2] = [
        vec![
            "learn".into(),
            "--events".into(),
            events.clone().into(),
            "--nt".into(),
            "60".into(),
            "--no".into(),
            "60".into(),
        ],
        vec!["completions".into(), "bash".into()],
    ];
    for args in runs {
        let mut child = Command::new(bin).args(&args).stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().unwrap();
        let mut first = String::new();
        BufReader::new(child.stdout.take().unwrap()).read_line(&mut first).unwrap();
        // The reader is dropped here: the pipe is closed with the output half written.
        let out = child.wait_with_output().unwrap();
        assert_eq!(out.status.code(), Some(0), "{args:?} on a closed pipe: {}", String::from_utf8_lossy(&out.stderr));
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!err.contains("error") && !err.contains("panicked"), "{args:?}: no error on a closed pipe, got {err}");
    }
}

#[test]
fn completions_cover_every_subcommand() {
    for shell in ["bash", "zsh", "fish"] {
        let script = ok(ca().args(["completions", shell]));
        for sub in ["body", "learn", "run", "sweep", "slurm", "reproduce", "bench", "merge", "map", "report"] {
            assert!(script.contains(sub), "{shell} completions lack {sub}");
        }
    }
}

/// Every subcommand's --help ends with an example of it.
#[test]
fn every_help_has_an_example() {
    let subs: &[&[&str]] = &[
        &["body", "show"],
        &["body", "table"],
        &["body", "import"],
        &["learn"],
        &["run"],
        &["sweep"],
        &["slurm"],
        &["reproduce"],
        &["bench"],
        &["merge"],
        &["map", "plan"],
        &["map", "run"],
        &["map", "finish"],
        &["map", "compare"],
        &["report"],
        &["completions"],
    ];
    for s in subs {
        let help = ok(ca().args(*s).arg("--help"));
        let example =
            help.split_once("Example:").map(|(_, e)| e).unwrap_or_else(|| panic!("{s:?} --help has no example"));
        assert!(
            example.contains(&format!("crossanchor {}", s.join(" "))),
            "{s:?}'s example runs another command: {example}"
        );
    }
}

/// `crossanchor schema` lists every column of every table an adapting sweep writes, under its
/// table (a `name_[a,b]` row stands for `name_a` and `name_b`), and nothing the tables lack.
#[test]
fn schema_lists_every_column_of_every_table() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("smoke");
    let spec = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("sweeps/smoke.toml");
    cargo_bin_cmd!("crossanchor")
        .arg("sweep")
        .arg(&spec)
        .args(["--set", "learner.adapt=\"anneal\"", "--quiet", "--out"])
        .arg(&dir)
        .assert()
        .success();
    let out = cargo_bin_cmd!("crossanchor").arg("schema").output().unwrap();
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).unwrap();
    let mut listed: Vec<(String, String)> = Vec::new();
    for line in text.lines().filter(|l| l.starts_with("| ") && l.contains('`')) {
        let cells: Vec<&str> = line.split('|').map(str::trim).collect();
        let (table, name) = (cells[1].to_string(), cells[2].trim_matches('`').to_string());
        match name.split_once("_[") {
            Some((base, stats)) => {
                for s in stats.trim_end_matches(']').split(',') {
                    listed.push((table.clone(), format!("{base}_{s}")));
                }
            }
            None => listed.push((table, name)),
        }
    }
    for table in ["runs", "points", "curves", "curve_summary", "snapshots", "bindings"] {
        let df = common::read_parquet(&dir.join(format!("{table}.parquet")));
        for c in df.get_column_names() {
            assert!(listed.contains(&(table.to_string(), c.to_string())), "{table}.{c} is not in `crossanchor schema`");
        }
    }
}

/// A skin-scale arm2d run says what it held at its peak and what was estimated before it
/// started: the estimate (W alone) covers the peak, and is not so loose that `--max-memory`
/// refuses runs that would fit (at most 2x: it counts the sampler as if its support were
/// slide1d's, wider than arm2d's).
#[test]
fn a_skin_scale_run_is_estimated_within_its_peak_and_twice_it() {
    for n in ["1024", "2048"] {
        let out = ca()
            .env("CROSSANCHOR_CACHE", "off")
            .args(["run", "--body", "arm2d", "--nt", n, "--no", n, "--trials", "200000", "--eta", "0.1"])
            .args(["--eta-t", "2", "--eta-o", "2", "--sigma", "0.5"])
            .output()
            .unwrap();
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        let stderr = String::from_utf8_lossy(&out.stderr);
        let num = |after: &str| -> f64 {
            let at = stderr.find(after).unwrap_or_else(|| panic!("no {after:?} in {stderr}")) + after.len();
            stderr[at..].split_whitespace().next().unwrap().parse().unwrap()
        };
        let (peak, est) = (num("peak memory "), num("estimated "));
        eprintln!("arm2d {n}: peak {peak} MB, estimated {est} MB");
        assert!(peak <= est, "arm2d {n}: peak {peak} MB beyond the estimate {est} MB");
        assert!(est <= 2.0 * peak, "arm2d {n}: estimate {est} MB more than 2x the peak {peak} MB");
    }
}

/// `run --out` writes its event log trial by trial: a log of 5 million trials (60 MB, were it
/// held) keeps the run within its estimate, which counts no log, and the log holds every trial.
#[test]
fn a_long_event_log_is_written_without_being_held() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("run");
    let out = ca().args(["run", "--trials", "5000000", "--out"]).arg(&dir).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("(5000000 trials)"), "{stderr}");
    let num = |after: &str| -> f64 {
        let at = stderr.find(after).unwrap_or_else(|| panic!("no {after:?} in {stderr}")) + after.len();
        stderr[at..].split_whitespace().next().unwrap().parse().unwrap()
    };
    let (peak, est) = (num("peak memory "), num("estimated "));
    assert!(peak <= est, "peak {peak} MB beyond the estimate {est} MB");
    let log = std::fs::read_to_string(dir.join("events.csv")).unwrap();
    let last = log.lines().last().unwrap();
    assert_eq!(log.lines().count(), 5_000_001, "a header and a row a trial");
    assert!(last.starts_with("5000000,"), "the last row is the last trial: {last}");
}
