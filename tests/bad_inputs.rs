//! Bad input of every kind (specs, `--set` values, flags, event logs, folders), each refused
//! before any work with a non-zero exit and one line naming the key, file or line, writing
//! nothing; and a property test that mutated specs and event logs never panic nor hang.

use proptest::prelude::*;
use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::time::Duration;

const SPEC: &str = r#"name = "bad"
seed = 3
replicates = 2

[body]
kind = "slide1d"
nt = 6
no = 6

[learner]
eta = 0.1
sigma = 0.5

[run]
trials = 500
curve_every = 50
snapshots = [0, 250]

[grid]
"learner.eta" = [0.1, 0.2]
"#;

/// A map spec: [`SPEC`] without `replicates`, a 5 x 5 range grid and a `[map]` section (9 points
/// an axis, 5 to 20 replicates) ending with `extra`.
fn map_spec(extra: &str) -> String {
    edit("replicates = 2\n", "").replace(
        "\"learner.eta\" = [0.1, 0.2]\n",
        &format!(
            "\"learner.eta\" = {{ from = 0.05, to = 0.2, steps = 5 }}\n\"learner.sigma\" = {{ from = 0.3, to = 1.0, steps = 5 }}\n[map]\nresolution = 9\nmin_replicates = 5\nmax_replicates = 20\n{extra}"
        ),
    )
}

/// The spec with `from` replaced by `to` (which must be there).
fn edit(from: &str, to: &str) -> String {
    assert!(SPEC.contains(from), "{from:?}");
    SPEC.replacen(from, to, 1)
}

/// One bad input: what to write, the command line (`{spec}`, `{out}`, `{log}` are replaced), and
/// what its one error line must say.
struct Case {
    spec: Option<String>,
    log: Option<&'static str>,
    args: &'static str,
    needles: &'static [&'static str],
}

fn spec_case(spec: String, needles: &'static [&'static str]) -> Case {
    Case { spec: Some(spec), log: None, args: "sweep {spec} --out {out} --quiet", needles }
}

fn set_case(set: &'static str, needles: &'static [&'static str]) -> Case {
    Case { spec: Some(SPEC.into()), log: None, args: set, needles }
}

fn cli_case(args: &'static str, needles: &'static [&'static str]) -> Case {
    Case { spec: Some(SPEC.into()), log: None, args, needles }
}

fn log_case(log: &'static str, needles: &'static [&'static str]) -> Case {
    Case { spec: None, log: Some(log), args: "learn --events {log} --nt 3 --no 3 --out {out}", needles }
}

fn cases() -> Vec<Case> {
    let axis = |a: &str| edit("\"learner.eta\" = [0.1, 0.2]", a);
    vec![
        // Specs: runaway sizes, refused before anything is allocated.
        spec_case(edit("trials = 500", "trials = 1000000000000000"), &["run.trials", "--max-trials"]),
        spec_case(edit("trials = 500", "trials = 1e15"), &["spec.toml:", "trials"]),
        spec_case(edit("no = 6\n", "no = 6\nresolution = 1e12\n"), &["body.resolution", "--max-quadrature"]),
        spec_case(
            axis("\"learner.eta\" = { from = 0.1, to = 0.2, steps = 1000000000 }"),
            &["grid.learner.eta", "--max-runs"],
        ),
        spec_case(
            edit("nt = 6\nno = 6", "nt = 4096\nno = 4096").replace("[0, 250]", "[0, 100, 250]"),
            &["run.snapshots", "GB", "--max-table-bytes"],
        ),
        // The estimated peak memory beyond --max-memory (issue 28): refused before any work,
        // naming the largest buffer's key.
        cli_case("sweep {spec} --out {out} --quiet --max-memory 1000000", &["run.curve_every", "MB", "--max-memory"]),
        cli_case("sweep {spec} --out {out} --quiet --max-memory 0", &["--max-memory", ">= 1"]),
        // ... and of one run: its weights. (Its event log, `run --out`, is written trial by
        // trial; only its size on disk is bounded.)
        cli_case("run --body arm2d --nt 4096 --no 4096 --max-memory 100000000", &["body.nt", "MB", "--max-memory"]),
        cli_case("run --trials 100000000 --out {out}", &["--out", "100000000 trials", "lower --trials"]),
        cli_case("sweep {spec} --out {out} --quiet --max-quadrature 18446744073709551615", &["--max-quadrature", "ceiling"]),
        spec_case(axis("\"run.trials\" = [100, 2000000000]"), &["grid.run.trials", "--max-trials"]),
        spec_case(axis("\"body.resolution\" = [8, 1e13]"), &["grid.body.resolution", "--max-quadrature"]),
        // Specs: values out of range.
        spec_case(edit("sigma = 0.5", "sigma = 1e-160"), &["learner.sigma_t", "square"]),
        spec_case(edit("sigma = 0.5", "sigma = 0.5\nsigma_o = 1e-200"), &["learner.sigma_o"]),
        spec_case(axis("\"learner.sigma\" = [0.5, 1e-170]"), &["grid.learner.sigma"]),
        spec_case(edit("sigma = 0.5", "sigma = 0.5\nadapt = \"bogus\""), &["learner.adapt", "topographic"]),
        spec_case(axis("\"learner.adapt\" = [\"none\", \"bogus\"]"), &["learner.adapt", "topographic"]),
        spec_case(edit("replicates = 2", "replicates = 0"), &["replicates"]),
        spec_case(edit("trials = 500", "trials = 0"), &["run.trials"]),
        spec_case(edit("name = \"bad\"", "name = \"\""), &["name"]),
        spec_case(edit("seed = 3", "seed = 3\ncolour = 1"), &["spec.toml:", "colour"]),
        spec_case(edit("kind = \"slide1d\"", "kind = \"cube\""), &["body.kind"]),
        spec_case(edit("eta = 0.1", "eta = 1.5"), &["learner.eta"]),
        spec_case(edit("curve_every = 50", "curve_every = 0"), &["run.curve_every"]),
        spec_case(edit("curve_every = 50", "curve_every = 50\nearly_stop = 0"), &["run.early_stop"]),
        spec_case(edit("curve_every = 50", "curve_every = 50\nchunk_runs = 0"), &["run.chunk_runs"]),
        spec_case(edit("[0, 250]", "[0, 99999]"), &["run.snapshots"]),
        spec_case(axis("\"learner.eta\" = []"), &["grid.learner.eta"]),
        spec_case(axis("\"learner.eta\" = { from = 0.1, to = 0.2, steps = 0 }"), &["grid.learner.eta"]),
        spec_case(
            axis("\"learner.eta\" = { from = 0.0, to = 0.2, steps = 3, scale = \"log\" }"),
            &["grid.learner.eta"],
        ),
        spec_case(axis("\"body.kind\" = [\"arm2d\"]"), &["grid.body.kind"]),
        spec_case(axis("\"foo.bar\" = [1]"), &["grid.foo.bar"]),
        spec_case(edit("nt = 6", "nt = 0"), &["body.nt"]),
        spec_case(edit("nt = 6", "nt = 5000"), &["body.nt"]),
        spec_case("this is [not toml".into(), &["spec.toml:"]),
        // A missing section or key names itself, not the first line (issue 26).
        spec_case(edit("[run]\ntrials = 500\ncurve_every = 50\nsnapshots = [0, 250]\n", ""), &["missing section [run]"]),
        spec_case(edit("trials = 500\n", ""), &["[run]: missing key `trials`"]),
        spec_case(edit("name = \"bad\"\n", ""), &["missing top-level key `name`"]),
        // A range axis's wrong scale or key: the values allowed, at the axis's own line.
        spec_case(
            axis("\"learner.eta\" = { from = 0.1, to = 0.2, steps = 3, scale = \"lg\" }"),
            &["spec.toml:20:", "grid.\"learner.eta\"", "`lg`", "`linear` or `log`"],
        ),
        spec_case(axis("\"learner.eta\" = { from = 0.1, to = 0.2, step = 3 }"), &["spec.toml:20:", "`step`", "`steps`"]),
        spec_case(axis("\"learner.eta\" = 0.1"), &["spec.toml:20:", "grid.\"learner.eta\"", "a list of values or a range"]),
        spec_case(edit("sigma = 0.5", "sigma = 0.5\n[metrics]\nwrong_threshold = -1.0"), &["metrics.wrong_threshold"]),
        // Interference rates outside [0, 1], a hand radius <= 0.
        spec_case(edit("no = 6\n", "no = 6\nfalse_touch_rate = -0.1\n"), &["body.false_touch_rate", "[0, 1]"]),
        spec_case(edit("no = 6\n", "no = 6\nmissed_occlusion_rate = 1.5\n"), &["body.missed_occlusion_rate", "[0, 1]"]),
        spec_case(axis("\"body.false_occlusion_rate\" = [0.1, 2]"), &["body.false_occlusion_rate", "[0, 1]"]),
        spec_case(edit("no = 6\n", "no = 6\nexternal_occluder_radius = 0\n"), &["body.external_occluder_radius"]),
        // Table bodies (more in tests/table_body.rs): no path, a path to nothing, a geometry key.
        spec_case(edit("kind = \"slide1d\"\nnt = 6\nno = 6", "kind = \"table\""), &["body.path", "missing"]),
        spec_case(edit("kind = \"slide1d\"\nnt = 6\nno = 6", "kind = \"table\"\npath = \"nowhere\""), &["nowhere", "cannot read"]),
        spec_case(edit("nt = 6\nno = 6", "path = \"b\""), &["body.path", "kind = \"table\""]),
        // [map] sections (a two-axis range grid with replicates removed; see `map_spec`).
        spec_case(map_spec("level = 1.5\n"), &["map.level"]),
        spec_case(map_spec("level = 0.0\n"), &["map.level"]),
        spec_case(map_spec("confidence = 1.0\n"), &["map.confidence"]),
        spec_case(map_spec("").replace("resolution = 9", "resolution = 3"), &["map.resolution", "steps"]),
        spec_case(map_spec("").replace("resolution = 9", "resolution = 8"), &["map.resolution", "multiple", "use 9"]),
        spec_case(map_spec("").replace("min_replicates = 5", "min_replicates = 30"), &["map.min_replicates"]),
        spec_case(map_spec("").replace("max_replicates = 20", "max_replicates = 12"), &["map.max_replicates"]),
        spec_case(map_spec("").replace("\"learner.sigma\" = { from = 0.3, to = 1.0, steps = 5 }\n", ""), &["map", "2 or 3"]),
        spec_case(
            map_spec("").replace("[map]", "\"learner.eta_t\" = { from = 1.0, to = 2.0, steps = 5 }\n\"learner.eta_o\" = { from = 1.0, to = 2.0, steps = 5 }\n[map]"),
            &["map", "2 or 3"],
        ),
        spec_case(map_spec("").replace("{ from = 0.3, to = 1.0, steps = 5 }", "[0.3, 0.6, 1.0]"), &["grid.learner.sigma", "range"]),
        spec_case(
            map_spec("").replace("\"learner.sigma\" = { from = 0.3, to = 1.0, steps = 5 }\n", "").replace("[map]", "[[grid.zip]]\n\"learner.sigma\" = { from = 0.3, to = 1.0, steps = 5 }\n\"learner.eta_t\" = { from = 1.0, to = 2.0, steps = 5 }\n[map]"),
            &["grid.", "zipped"],
        ),
        spec_case(map_spec("").replace("seed = 3", "seed = 3\nreplicates = 2"), &["replicates", "map.min_replicates"]),
        spec_case(map_spec("max_runs = 10\n"), &["map.max_runs", "round 0"]),
        spec_case(map_spec("colour = 1\n"), &["spec.toml:", "colour"]),
        // --set overrides.
        set_case("sweep {spec} --out {out} --set replicates=0", &["replicates"]),
        set_case("sweep {spec} --out {out} --set run.trials=-5", &["--set"]),
        set_case("sweep {spec} --out {out} --set novalue", &["--set", "KEY=VALUE"]),
        // An unknown key quotes the --set argument that made it, not a rewritten file's lines.
        set_case("sweep {spec} --out {out} --set run.trials=400 --set foo=1", &["--set foo=1: unknown field `foo`"]),
        set_case("sweep {spec} --out {out} --set run.trialz=5", &["--set run.trialz=5:", "`trials`"]),
        set_case("sweep {spec} --out {out} --set learner.sigma=1e-300", &["learner.sigma"]),
        set_case("sweep {spec} --out {out} --set run.trials=5000000000", &["run.trials", "--max-trials"]),
        set_case("sweep {spec} --out {out} --set body.resolution=1e12", &["body.resolution", "--max-quadrature"]),
        set_case(
            "sweep {spec} --out {out} --set grid.\"learner.eta\"={from=0.1,to=0.2,steps=1000000000}",
            &["grid.learner.eta", "--max-runs"],
        ),
        // Flags.
        cli_case("run --trials 18446744073709551615", &["--trials", "--max-trials"]),
        cli_case("run --trials 0", &["--trials"]),
        cli_case("run --trials -1", &["--trials", "whole number"]),
        cli_case("run --seed -1", &["--seed", "whole number"]),
        cli_case("run --sigma 1e-160", &["learner.sigma_t"]),
        cli_case("run --sigma -1", &["learner.sigma"]),
        cli_case("run --adapt bogus", &["learner.adapt", "topographic"]),
        cli_case("learn --events {spec} --nt 3 --no 3 --adapt bogus", &["learner.adapt", "topographic"]),
        cli_case("run --set resolution=1e12", &["body.resolution", "--max-quadrature"]),
        cli_case("run --spec {spec} --point 99", &["--point"]),
        cli_case("body show slide1d --cue-threshold nan", &["--cue-threshold"]),
        cli_case("body show slide1d --cue-threshold -1", &["--cue-threshold"]),
        cli_case("body show slide1d --nt -1", &["--nt"]),
        cli_case("body show slide1d --set external_occluder_rate=-0.2", &["body.external_occluder_rate", "[0, 1]"]),
        cli_case("body show arm2d --set false_touch_rate=1.01", &["body.false_touch_rate", "[0, 1]"]),
        cli_case("body show arm2d --set external_occluder_radius=-0.01", &["body.external_occluder_radius"]),
        cli_case("sweep {spec} --out {out} --threads 100000", &["--threads", "--force-threads"]),
        cli_case("sweep {spec} --out {out} --threads 0", &["--threads"]),
        cli_case("sweep {spec} --out {out} --threads -2", &["--threads"]),
        cli_case("sweep {spec} --out {out} --max-runs -1", &["--max-runs"]),
        cli_case("sweep {spec} --out {out} --max-runs 3", &["--max-runs"]),
        cli_case("sweep {spec} --out {out} --shard 3/2", &["--shard"]),
        cli_case("sweep {spec} --out {out} --max-trials 100", &["run.trials", "--max-trials"]),
        cli_case("sweep missing.toml --out {out}", &["missing.toml"]),
        cli_case("merge {out}", &["manifest"]),
        cli_case("slurm {spec} --out {out} --tasks -4", &["--tasks", "whole number"]),
        cli_case("slurm {spec} --out {out} --tasks 4 --cpus-per-task -1", &["--cpus-per-task"]),
        // Caps that hold (issue 28): the default quadrature cap bounds the table build to minutes,
        // the thread ceiling holds with --force-threads, a huge axis is an error (not an abort),
        // a description is capped before the manifest records it, and special files are refused.
        set_case("sweep {spec} --out {out} --set body.resolution=1e9", &["body.resolution", "--max-quadrature"]),
        cli_case("sweep {spec} --out {out} --threads 100000 --force-threads", &["--threads", "ceiling"]),
        set_case(
            "sweep {spec} --out {out} --max-runs 18446744073709551615 --set grid.\"learner.eta\"={from=0.1,to=0.2,steps=1000000000}",
            &["grid.learner.eta", "GB"],
        ),
        spec_case(edit("name = \"bad\"\n", &format!("name = \"bad\"\ndescription = \"{}\"\n", "x".repeat(100_000))), &["description", "shorten"]),
        cli_case("sweep /dev/zero --out {out}", &["/dev/zero", "not a regular file"]),
        // Event logs (line numbers count blank lines).
        log_case("trial,t,o\n1,0,0\n", &["log.csv:1", "header"]),
        log_case("trial,t_node,o_node\n\n1,0,0\n\n2,7,0\n", &["log.csv:5", "t_node"]),
        log_case("trial,t_node,o_node\n5,0,0\n2,0,0\n", &["log.csv:3", "trial order"]),
        log_case("trial,t_node,o_node\n1,zero,0\n", &["log.csv:2", "t_node"]),
        log_case("trial,t_node,o_node\n1,0\n", &["log.csv:2"]),
        // The line counts the blank lines; no second, different line number from the CSV reader.
        log_case("trial,t_node,o_node\n\n1,0,0\n\n2,0,0,7\n", &["log.csv:5: expected 3 fields, found 4"]),
        log_case("trial,t_node,o_node\n-1,0,0\n", &["log.csv:2", "trial"]),
        log_case("trial,t_node,o_node\n1,0,3\n", &["log.csv:2", "o_node"]),
    ]
}

fn listing(dir: &Path) -> BTreeSet<PathBuf> {
    let mut out = BTreeSet::new();
    for e in std::fs::read_dir(dir).unwrap().flatten() {
        out.insert(e.path());
        if e.path().is_dir() {
            out.extend(listing(&e.path()));
        }
    }
    out
}

#[test]
fn bad_inputs_are_refused_with_one_line_and_write_nothing() {
    let cases = cases();
    assert!(cases.len() >= 40, "only {} cases", cases.len());
    let mut failures = Vec::new();
    for (k, c) in cases.iter().enumerate() {
        let tmp = tempfile::tempdir().unwrap();
        let (spec, out, log) = (tmp.path().join("spec.toml"), tmp.path().join("out"), tmp.path().join("log.csv"));
        if let Some(s) = &c.spec {
            std::fs::write(&spec, s).unwrap();
        }
        if let Some(l) = c.log {
            std::fs::write(&log, l).unwrap();
        }
        let before = listing(tmp.path());
        // Split on spaces; `{...}` placeholders become paths.
        let args: Vec<String> = c
            .args
            .split(' ')
            .map(|a| {
                a.replace("{spec}", &spec.display().to_string())
                    .replace("{out}", &out.display().to_string())
                    .replace("{log}", &log.display().to_string())
            })
            .collect();
        let o = std::process::Command::new(env!("CARGO_BIN_EXE_crossanchor"))
            .args(&args)
            .current_dir(tmp.path())
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        let what = format!("case {k}: `{}`", c.args);
        let lines: Vec<&str> = err.lines().collect();
        let wrong = if o.status.success() {
            Some("was accepted".to_string())
        } else if o.status.code() == Some(101) {
            Some("panicked".into())
        } else if lines.len() != 1 || !lines[0].starts_with("error: ") {
            Some("not one error line".into())
        } else if let Some(n) = c.needles.iter().find(|n| !lines[0].contains(*n)) {
            Some(format!("does not mention {n:?}"))
        } else if listing(tmp.path()) != before {
            Some("wrote something".into())
        } else {
            None
        };
        if let Some(w) = wrong {
            failures.push(format!("{what} {w}:\n{err}"));
        }
    }
    assert!(failures.is_empty(), "{} of {} bad inputs failed:\n{}", failures.len(), cases.len(), failures.join("\n"));
    eprintln!("{} bad inputs refused", cases.len());
}

/// A 100 kB key (or value) in an error is cut to a readable length: the line stays short and
/// says how long the key was.
#[test]
fn a_long_key_is_cut_in_its_error() {
    let tmp = tempfile::tempdir().unwrap();
    let spec = tmp.path().join("spec.toml");
    std::fs::write(&spec, SPEC).unwrap();
    let key = "k".repeat(100_000);
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_crossanchor"))
        .args(["sweep", spec.to_str().unwrap(), "--out", tmp.path().join("out").to_str().unwrap(), "--set"])
        .arg(format!("learner.{key}=1"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(err.len() < 3000, "a {} byte error line", err.len());
    assert!(err.contains("bytes in all"), "{}", &err[..err.len().min(400)]);
}

/// Runs `f` on its own thread: it must return within the timeout and must not panic.
fn neither_panics_nor_hangs<T: Send + 'static>(what: String, f: impl FnOnce() -> T + Send + 'static) {
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(f));
        let _ = tx.send(r.is_ok());
    });
    match rx.recv_timeout(Duration::from_secs(30)) {
        Ok(true) => {}
        Ok(false) => panic!("panicked on {what}"),
        Err(_) => panic!("no answer within 30 s on {what}"),
    }
}

/// Mutates `text` at seeded places: replaced, inserted and deleted bytes, and digits swapped
/// for large or negative numbers.
fn mutate(text: &str, edits: &[(usize, u8, u8)]) -> String {
    let mut b = text.as_bytes().to_vec();
    for &(at, kind, byte) in edits {
        let at = at % (b.len() + 1);
        match kind % 4 {
            0 if at < b.len() => b[at] = byte,
            1 => b.insert(at, byte),
            2 if at < b.len() => {
                b.remove(at);
            }
            _ => {
                let s = ["9999999999", "-1", "1e300", "0", "nan", "\"", "[", "\n"][byte as usize % 8];
                b.splice(at.min(b.len())..at.min(b.len()), s.bytes());
            }
        }
    }
    String::from_utf8_lossy(&b).into_owned()
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, failure_persistence: None, ..ProptestConfig::default() })]

    #[test]
    fn mutated_specs_never_panic_nor_hang(edits in prop::collection::vec((0usize..400, 0u8..4, 0u8..128), 1..6)) {
        let text = mutate(SPEC, &edits);
        neither_panics_nor_hangs(format!("the spec {text:?}"), move || {
            let _ = crossanchor::spec::parse(&text, Path::new("m.toml"), &[], crossanchor::spec::DEFAULT_MAX_RUNS);
        });
    }

    #[test]
    fn mutated_event_logs_never_panic_nor_hang(edits in prop::collection::vec((0usize..200, 0u8..4, 0u8..128), 1..6)) {
        let log = "trial,t_node,o_node\n1,0,0\n2,1,\n2,2,1\n\n5,0,2\n9,1,1\n";
        let text = mutate(log, &edits);
        let tmp = tempfile::tempdir().unwrap();
        let path = tmp.path().join("log.csv");
        std::fs::write(&path, &text).unwrap();
        neither_panics_nor_hangs(format!("the log {text:?}"), move || {
            if let Ok(events) = crossanchor::eventlog::read_events(&path, 3, 3) {
                let p = crossanchor::learner::LearnerParams::default();
                let _ = crossanchor::commands::learn::replay(&events, None, ((3, 1), (3, 1)), p);
            }
        });
    }
}
