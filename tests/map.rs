//! Adaptive success maps end to end (`crossanchor sweep` of a `[map]` spec, `crossanchor map
//! plan|run|finish`, `report`): the same tables on 1 or 2 threads, in shards, and after a
//! SIGKILL and `--resume`; a point's runs are the dense grid's runs of the same finest index;
//! and the map's classes against a dense reference, at a fraction of its run-trials.

mod common;
use common::read_parquet as read;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

const MAP_TABLES: [&str; 5] = ["runs.parquet", "points.parquet", "map.parquet", "boundary.parquet", "tables.sha256"];
/// No command of these tests takes this long unless it hangs.
const TIMEOUT: Duration = Duration::from_secs(120);

/// slide1d 10x10, log-spaced sigma x eta (the axes of sweeps/success-1d.toml), `steps` coarse
/// points per axis; with `map` a `[map]` section, else `replicates` and the grid as given.
fn spec(steps: u64, trials: u64, tail: &str) -> String {
    // Small chunks for the small maps, so that rounds have several chunks to share and kill.
    let chunks = if steps <= 5 { "chunk_runs = 16" } else { "" };
    format!(
        r#"name = "map-test"
seed = 11
{head}
[body]
kind = "slide1d"
nt = 10
no = 10

[learner]
rule = "self-decay"
eta_t = 2.0
eta_o = 2.0

[run]
trials = {trials}
curve_every = {trials}
{chunks}

[grid]
"learner.sigma" = {{ from = 0.1, to = 3.0, steps = {steps}, scale = "log" }}
"learner.eta" = {{ from = 0.02, to = 0.5, steps = {steps}, scale = "log" }}
{map}"#,
        head = if tail.starts_with("replicates") { tail } else { "" },
        map = if tail.starts_with("replicates") { "" } else { tail },
    )
}

/// The small map of the determinism tests: 5 x 5 coarse, 9 x 9 finest, 10 to 30 replicates.
const SMALL: &str = "[map]\nresolution = 9\nmin_replicates = 10\nmax_replicates = 30\n";

fn bin() -> &'static Path {
    Path::new(env!("CARGO_BIN_EXE_crossanchor"))
}

fn write_spec(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

/// Runs crossanchor to its end; its exit code, stdout and stderr.
fn run(args: &[&str]) -> (Option<i32>, String, String) {
    let out = Command::new(bin()).args(args).output().unwrap();
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn ok(args: &[&str]) -> String {
    let (code, out, err) = run(args);
    assert_eq!(code, Some(0), "crossanchor {args:?} failed: {err}");
    out
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

fn tables(dir: &Path) -> Vec<Vec<u8>> {
    MAP_TABLES
        .iter()
        .map(|t| std::fs::read(dir.join(t)).unwrap_or_else(|e| panic!("{}: {e}", dir.join(t).display())))
        .collect()
}

#[test]
fn the_same_tables_on_one_or_two_threads_and_in_shards() {
    let tmp = tempfile::tempdir().unwrap();
    let sp = write_spec(tmp.path(), "map.toml", &spec(5, 2000, SMALL));
    let (one, two, sharded) = (tmp.path().join("one"), tmp.path().join("two"), tmp.path().join("sharded"));
    ok(&["sweep", s(&sp), "--out", s(&one), "--threads", "1", "--quiet"]);
    ok(&["sweep", s(&sp), "--out", s(&two), "--threads", "2", "--quiet"]);
    assert!(tables(&one) == tables(&two), "1 and 2 threads gave different map tables");

    // The same map in rounds of two shards each, planned and merged by `map plan`.
    let mut line = ok(&["map", "plan", s(&sharded), "--spec", s(&sp)]);
    let mut rounds = 0;
    while let Some(rest) = line.strip_prefix("round ") {
        let n = rest.split(':').next().unwrap().to_string();
        assert_eq!(ok(&["map", "plan", s(&sharded)]), line, "plan is not idempotent");
        for shard in ["0/2", "1/2"] {
            ok(&["map", "run", s(&sharded), "--round", &n, "--shard", shard, "--threads", "1", "--quiet"]);
        }
        line = ok(&["map", "plan", s(&sharded)]);
        rounds += 1;
    }
    assert!(line.starts_with("done: "), "{line}");
    assert!(rounds >= 2, "only {rounds} rounds: the test map should refine");
    assert!(tables(&one) == tables(&sharded), "the sharded rounds gave different map tables");
    assert_eq!(ok(&["map", "plan", s(&sharded)]), line);

    // A finished map says so and does nothing.
    let before = std::fs::metadata(one.join("map.parquet")).unwrap().modified().unwrap();
    let (code, _, err) = run(&["sweep", s(&sp), "--out", s(&one)]);
    assert_eq!(code, Some(0), "{err}");
    assert!(err.contains("already complete"), "{err}");
    assert_eq!(std::fs::metadata(one.join("map.parquet")).unwrap().modified().unwrap(), before);

    // `map finish` writes the same tables again; `report` gives the runs spent.
    ok(&["map", "finish", s(&one)]);
    assert!(tables(&one) == tables(&two));
    let report = ok(&["report", s(&one)]);
    assert!(report.contains("of the full grid's 2430"), "{report}");
    assert!(report.contains("undecided"), "{report}");
}

/// A child in its own process group, so that a kill reaches every thread and child of it.
fn spawn(args: &[&str]) -> std::process::Child {
    Command::new(bin()).args(args).process_group(0).stdout(Stdio::null()).stderr(Stdio::null()).spawn().unwrap()
}

#[cfg(target_os = "linux")]
fn kill_group(child: &std::process::Child) {
    // SAFETY: kill(2) takes plain integers; the child leads its own process group.
    unsafe { libc::kill(-(child.id() as i32), libc::SIGKILL) };
}

/// Elsewhere (no `libc`) through kill(1).
#[cfg(not(target_os = "linux"))]
fn kill_group(child: &std::process::Child) {
    let _ = Command::new("kill").args(["-KILL", "--", &format!("-{}", child.id())]).status();
}

/// Waits for `child`, killing its group after [`TIMEOUT`]; whether it exited by itself.
fn wait(mut child: std::process::Child) -> bool {
    let start = Instant::now();
    loop {
        if let Some(st) = child.try_wait().unwrap() {
            return st.code().is_some();
        }
        if start.elapsed() > TIMEOUT {
            kill_group(&child);
            let _ = child.wait();
            panic!("a crossanchor command hung for {TIMEOUT:?}");
        }
        std::thread::sleep(Duration::from_millis(2));
    }
}

#[test]
fn a_killed_map_resumes_to_the_same_tables() {
    let tmp = tempfile::tempdir().unwrap();
    let sp = write_spec(tmp.path(), "map.toml", &spec(5, 8000, SMALL));
    let reference = tmp.path().join("reference");
    let t = Instant::now();
    ok(&["sweep", s(&sp), "--out", s(&reference), "--quiet"]);
    let life = t.elapsed().as_secs_f64();
    let want = tables(&reference);
    let mut mid = 0;
    for k in 0..8 {
        let dir = tmp.path().join(format!("kill-{k}"));
        let child = spawn(&["sweep", s(&sp), "--out", s(&dir), "--quiet"]);
        std::thread::sleep(Duration::from_secs_f64(life * (k as f64 + 0.5) / 8.0));
        kill_group(&child);
        mid += usize::from(!wait(child));
        if dir.join("manifest.toml").exists() {
            let (code, _, err) = run(&["sweep", s(&sp), "--out", s(&dir)]);
            let unfinished = code != Some(0) && err.contains("--resume");
            assert!(code == Some(0) || unfinished, "kill {k}: without --resume: {err}");
        }
        ok(&["sweep", s(&sp), "--out", s(&dir), "--resume", "--quiet"]);
        assert!(
            tables(&dir) == want,
            "kill {k} after {:.2} s: the resumed map's tables differ",
            life * (k as f64 + 0.5) / 8.0
        );
    }
    assert!(mid >= 4, "only {mid} of 8 kills landed before the map ended");
}

/// Per finest point of a dense folder (`points.parquet`): its runs, converged and class.
fn dense_classes(dir: &Path, level: f64) -> Vec<Option<&'static str>> {
    let p = read(&dir.join("points.parquet"));
    let lo: Vec<f64> = p.column("success_lo").unwrap().f64().unwrap().into_no_null_iter().collect();
    let hi: Vec<f64> = p.column("success_hi").unwrap().f64().unwrap().into_no_null_iter().collect();
    lo.iter()
        .zip(&hi)
        .map(|(&l, &h)| {
            if l > level {
                Some("above")
            } else if h < level {
                Some("below")
            } else {
                None
            }
        })
        .collect()
}

/// Each run of a folder's `runs.parquet` by (point, replicate): its seed, status and trials.
fn runs_by_key(dir: &Path) -> std::collections::BTreeMap<(u32, u32), (u64, String, u64)> {
    let r = read(&dir.join("runs.parquet"));
    let u32s = |c: &str| r.column(c).unwrap().u32().unwrap().into_no_null_iter().collect::<Vec<u32>>();
    let u64s = |c: &str| r.column(c).unwrap().u64().unwrap().into_no_null_iter().collect::<Vec<u64>>();
    let status: Vec<String> =
        r.column("status").unwrap().str().unwrap().iter().map(|c| c.unwrap().to_string()).collect();
    let (p, rep, seed, t) = (u32s("point"), u32s("replicate"), u64s("seed"), u64s("trials"));
    (0..r.height()).map(|k| ((p[k], rep[k]), (seed[k], status[k].clone(), t[k]))).collect()
}

fn trials(dir: &Path) -> u64 {
    read(&dir.join("runs.parquet")).column("trials").unwrap().u64().unwrap().into_no_null_iter().sum()
}

/// The map of sweeps/success-1d.toml's axes at 33 x 33 (9 x 9 coarse), 10 to 50 replicates,
/// against the dense 33 x 33 grid at 50 replicates: the map's runs are the dense grid's runs of
/// the same points (seeds and outcomes), it classifies at most 2% of the points the dense
/// interval decides differently, and it spends well under half the dense run-trials.
#[test]
fn the_map_matches_a_dense_reference_at_a_fraction_of_its_trials() {
    let tmp = tempfile::tempdir().unwrap();
    let map_spec = "[map]\nresolution = 33\nmin_replicates = 10\nmax_replicates = 50\n";
    let sp = write_spec(tmp.path(), "map.toml", &spec(9, 4000, map_spec));
    let dp = write_spec(tmp.path(), "dense.toml", &spec(33, 4000, "replicates = 50\n"));
    let (md, dd) = (tmp.path().join("map"), tmp.path().join("dense"));
    ok(&["sweep", s(&sp), "--out", s(&md), "--quiet"]);
    ok(&["sweep", s(&dp), "--out", s(&dd), "--quiet"]);

    // The map's runs are the dense grid's, by (point, replicate).
    let (mr, dr) = (runs_by_key(&md), runs_by_key(&dd));
    for (k, v) in &mr {
        assert_eq!(dr.get(k), Some(v), "map run {k:?} differs from the dense grid's");
    }

    let dense = dense_classes(&dd, 0.5);
    let map = read(&md.join("map.parquet"));
    let class: Vec<&str> = map.column("class").unwrap().str().unwrap().iter().map(|c| c.unwrap()).collect();
    assert_eq!(class.len(), dense.len());
    let decided = dense.iter().filter(|c| c.is_some()).count();
    let wrong = dense.iter().zip(&class).filter(|(d, m)| d.is_some_and(|d| d != **m)).count();
    let (tm, td) = (trials(&md), trials(&dd));
    eprintln!(
        "map: {} runs, {tm} run-trials; dense: {} runs, {td} run-trials; {wrong} of {decided} decided points misclassified",
        mr.len(),
        dr.len()
    );
    assert!(decided > dense.len() / 2, "the dense grid decides only {decided} points");
    assert!(wrong as f64 <= 0.02 * decided as f64, "{wrong} of {decided} decided points misclassified");
    assert!((tm as f64) < 0.5 * td as f64, "the map spent {tm} run-trials against the dense grid's {td}");
}

/// `crossanchor run --spec MAPSPEC --point P --replicate R` is run R of the map's coarse point P,
/// as the map ran it: the seed of P's finest index, so the same outcome as its row of runs.parquet.
#[test]
fn run_of_a_map_point_is_the_maps_run() {
    let d = tempfile::tempdir().unwrap();
    let text = spec(3, 1000, "[map]\nresolution = 9\nmin_replicates = 4\nmax_replicates = 8\n");
    let path = write_spec(d.path(), "map.toml", &text);
    let out = d.path().join("map");
    ok(&["sweep", s(&path), "--out", s(&out), "--quiet"]);
    let runs = read(&out.join("runs.parquet"));
    let col = |name: &str| runs.column(name).unwrap().as_materialized_series().clone();
    let (round, seed, events) = (col("round"), col("seed"), col("events"));
    let (sigma, eta, replicate) = (col("learner.sigma"), col("learner.eta"), col("replicate"));
    let (round, seed, events, replicate) =
        (round.u32().unwrap(), seed.u64().unwrap(), events.u64().unwrap(), replicate.u32().unwrap());
    let (sigma, eta) = (sigma.f64().unwrap(), eta.f64().unwrap());
    // Coarse point 4 of round 0 (the middle of 3 x 3), whose finest index is not 4.
    for (point, rep) in [(4u64, 2u32), (1, 0)] {
        let printed = ok(&["run", "--spec", s(&path), "--point", &point.to_string(), "--replicate", &rep.to_string()]);
        let head = printed.lines().next().unwrap();
        let got: u64 = head.split("seed ").nth(1).unwrap().trim().parse().unwrap();
        let ev: u64 = printed
            .lines()
            .find_map(|l| l.strip_prefix("events: "))
            .unwrap()
            .split_whitespace()
            .next()
            .unwrap()
            .parse()
            .unwrap();
        let num = |key: &str| -> f64 {
            head.split(&format!(" {key} ")).nth(1).unwrap().split_whitespace().next().unwrap().parse().unwrap()
        };
        let (sg, et) = (num("sigma_t"), num("eta"));
        let row = (0..runs.height())
            .find(|&k| {
                round.get(k) == Some(0)
                    && replicate.get(k) == Some(rep)
                    && sigma.get(k) == Some(sg)
                    && eta.get(k) == Some(et)
            })
            .unwrap_or_else(|| panic!("no round-0 run at sigma {sg}, eta {et}, replicate {rep}"));
        assert_eq!((got, ev), (seed.get(row).unwrap(), events.get(row).unwrap()), "point {point} replicate {rep}");
    }
}
