//! `crossanchor sweep` and `crossanchor merge` end to end, on small specs written into temporary
//! folders: results independent of thread count, chunking and sharding; resume after a kill;
//! bad input refused with one-line errors that leave the output folder as it was; and the
//! documented table schema.

mod common;
use common::{one_line_error, read_parquet};
use crossanchor::run::run_seed;
use crossanchor::store::manifest::Manifest;
use polars::prelude::*;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Output;
use std::time::{Duration, Instant};

const TABLES: [&str; 6] = ["runs", "points", "curves", "curve_summary", "snapshots", "bindings"];

/// The small spec of these tests: slide1d 10x10, a 2 x 2 grid over learner.sigma and learner.eta,
/// 3 replicates of 2000 trials, curves every 100 trials, snapshots at 0 and 1000 of replicate 0.
/// `chunk_runs = 2` cuts its 12 runs into 6 chunks, so that chunks run in parallel and three
/// shards get two chunks each (the default plan would put these short runs into a single chunk).
fn spec(seed: u64, extra_run: &str) -> String {
    format!(
        r#"name = "small"
description = "crossanchor integration test"
seed = {seed}
replicates = 3

[body]
kind = "slide1d"
nt = 10
no = 10

[learner]
rule = "self-decay"
eta = 0.1
eta_t = 2.0
eta_o = 2.0
sigma = 0.5

[run]
trials = 2000
curve_every = 100
snapshots = [0, 1000]
snapshot_replicates = 1
{extra_run}

[grid]
"learner.sigma" = [0.5, 1.0]
"learner.eta" = [0.1, 0.3]
"#
    )
}

fn small_spec() -> String {
    spec(7, "chunk_runs = 2")
}

fn bin() -> &'static Path {
    Path::new(env!("CARGO_BIN_EXE_crossanchor"))
}

fn crossanchor<I, S>(args: I) -> Output
where
    I: IntoIterator<Item = S>,
    S: AsRef<std::ffi::OsStr>,
{
    std::process::Command::new(bin()).args(args).output().unwrap()
}

fn ok(out: Output) -> Output {
    assert!(out.status.success(), "crossanchor failed ({}):\n{}", out.status, String::from_utf8_lossy(&out.stderr));
    out
}

fn write_spec(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

fn sweep(spec: &Path, out: &Path, extra: &[&str]) -> Output {
    let mut args: Vec<std::ffi::OsString> =
        vec!["sweep".into(), spec.into(), "--out".into(), out.into(), "--quiet".into()];
    args.extend(extra.iter().map(|s| s.into()));
    crossanchor(args)
}

fn tables(dir: &Path) -> Vec<(&'static str, DataFrame)> {
    TABLES.iter().map(|&t| (t, read_parquet(&dir.join(format!("{t}.parquet"))))).collect()
}

/// The two folders hold tables with the same contents (column names, types, rows, values and
/// nulls, in the same order).
fn assert_same_tables(a: &Path, b: &Path) {
    for ((name, x), (_, y)) in tables(a).into_iter().zip(tables(b)) {
        assert_eq!(x.shape(), y.shape(), "{name}: shapes differ between {} and {}", a.display(), b.display());
        assert_eq!(x.schema(), y.schema(), "{name}: schemas differ");
        assert!(x.equals_missing(&y), "{name}.parquet differs between {} and {}:\n{x}\n{y}", a.display(), b.display());
    }
}

/// Every file under `dir` with its bytes.
fn snapshot(dir: &Path) -> BTreeMap<PathBuf, Vec<u8>> {
    let mut m = BTreeMap::new();
    if !dir.exists() {
        return m;
    }
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                m.insert(p.strip_prefix(dir).unwrap().join(""), Vec::new());
                stack.push(p);
            } else {
                m.insert(p.strip_prefix(dir).unwrap().to_path_buf(), std::fs::read(&p).unwrap());
            }
        }
    }
    m
}

fn chunk_folders(dir: &Path) -> usize {
    std::fs::read_dir(dir.join("parts"))
        .map(|rd| {
            rd.flatten()
                .filter(|e| {
                    let n = e.file_name().to_string_lossy().into_owned();
                    n.len() == 7 && n.starts_with('c') && e.path().is_dir()
                })
                .count()
        })
        .unwrap_or(0)
}

#[test]
fn results_do_not_depend_on_threads_or_chunking() {
    let tmp = tempfile::tempdir().unwrap();
    let s = write_spec(tmp.path(), "spec.toml", &small_spec());
    let (one, two) = (tmp.path().join("t1"), tmp.path().join("t2"));
    ok(sweep(&s, &one, &["--threads", "1"]));
    ok(sweep(&s, &two, &["--threads", "2"]));
    assert_same_tables(&one, &two);
    // The default chunk plan (a single chunk here) gives the same tables.
    let d = write_spec(tmp.path(), "default.toml", &spec(7, ""));
    let dflt = tmp.path().join("default");
    ok(sweep(&d, &dflt, &["--threads", "2"]));
    assert_eq!(Manifest::read(&dflt).unwrap().unwrap().plan.chunks, 1);
    assert_eq!(Manifest::read(&one).unwrap().unwrap().plan.chunks, 6);
    assert_same_tables(&one, &dflt);
    // A finished folder is left alone by a second identical call.
    let before = snapshot(&one);
    ok(sweep(&s, &one, &["--threads", "1"]));
    assert_eq!(snapshot(&one), before, "rerunning a complete sweep changed its folder");
    // Another seed gives other runs.
    let other = write_spec(tmp.path(), "seed8.toml", &spec(8, "chunk_runs = 2"));
    let o = tmp.path().join("seed8");
    ok(sweep(&other, &o, &[]));
    assert!(!read_parquet(&o.join("curves.parquet")).equals_missing(&read_parquet(&one.join("curves.parquet"))));
}

#[test]
fn shards_merge_into_the_unsharded_tables() {
    let tmp = tempfile::tempdir().unwrap();
    let s = write_spec(tmp.path(), "spec.toml", &small_spec());
    let (whole, sharded) = (tmp.path().join("whole"), tmp.path().join("sharded"));
    ok(sweep(&s, &whole, &[]));
    ok(sweep(&s, &sharded, &["--shard", "0/3"]));
    ok(sweep(&s, &sharded, &["--shard", "1/3"]));
    // A sharded run does not merge by itself.
    assert!(!sharded.join("runs.parquet").exists(), "a shard merged the tables before every shard was done");
    assert_eq!(chunk_folders(&sharded), 4);
    // Merging early fails, lists what is missing, and leaves the parts alone.
    let before = snapshot(&sharded);
    let msg = one_line_error(crossanchor([std::ffi::OsStr::new("merge"), sharded.as_os_str()]), &["missing", "2,5"]);
    assert!(msg.contains("missing shards 2 of 3"), "the error should name the missing shard: {msg}");
    assert!(msg.contains("--shard K/3"), "the error should say how to rerun it: {msg}");
    assert_eq!(snapshot(&sharded), before, "a failed merge changed the folder");
    ok(sweep(&s, &sharded, &["--shard", "2/3"]));
    ok(crossanchor([std::ffi::OsStr::new("merge"), sharded.as_os_str()]));
    assert_same_tables(&whole, &sharded);
    // Rerunning a shard of a complete folder is harmless: nothing to do.
    ok(sweep(&s, &sharded, &["--shard", "1/3"]));
    assert_same_tables(&whole, &sharded);
}

#[test]
fn resume_after_kill_equals_an_uninterrupted_sweep() {
    let tmp = tempfile::tempdir().unwrap();
    // 4 points x 64 replicates of 20,000 trials with a decay on every touch without occlusion (the
    // per-trial path): 256 runs in 64 chunks, a few seconds of work.
    let text = small_spec()
        .replace("replicates = 3", "replicates = 64")
        .replace("trials = 2000", "trials = 20000")
        .replace("chunk_runs = 2", "chunk_runs = 4")
        + "";
    let text = text.replace("sigma = 0.5\n", "sigma = 0.5\nno_occlusion = \"decay\"\n");
    let s = write_spec(tmp.path(), "big.toml", &text);
    let (killed, whole) = (tmp.path().join("killed"), tmp.path().join("whole"));

    let start = Instant::now();
    let mut child = std::process::Command::new(bin())
        .args([
            "sweep".as_ref(),
            s.as_os_str(),
            "--out".as_ref(),
            killed.as_os_str(),
            "--quiet".as_ref(),
            "--threads".as_ref(),
            "1".as_ref(),
        ])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    // Kill it after about a second, once at least one chunk is on disk (sooner on a machine fast
    // enough to finish a quarter of the chunks before that).
    loop {
        let done = chunk_folders(&killed);
        if done >= 1 && (start.elapsed() >= Duration::from_secs(1) || done >= 16) {
            break;
        }
        assert!(child.try_wait().unwrap().is_none(), "the sweep ended before it could be interrupted");
        assert!(start.elapsed() < Duration::from_secs(60), "no chunk finished within a minute");
        std::thread::sleep(Duration::from_millis(10));
    }
    assert!(child.try_wait().unwrap().is_none(), "the sweep ended before it could be interrupted");
    child.kill().unwrap();
    child.wait().unwrap();
    let finished = chunk_folders(&killed);
    eprintln!("killed after {:.2} s with {finished} of 64 chunks on disk", start.elapsed().as_secs_f64());
    assert!((1..64).contains(&finished), "{finished} of 64 chunks finished before the kill");
    assert!(!killed.join("runs.parquet").exists(), "the killed sweep merged its tables");

    // Without --resume the unfinished folder is refused, untouched.
    let before = snapshot(&killed);
    one_line_error(sweep(&s, &killed, &[]), &["--resume"]);
    assert_eq!(snapshot(&killed), before);
    // A merge of the unfinished folder says how to finish it.
    one_line_error(crossanchor([std::ffi::OsStr::new("merge"), killed.as_os_str()]), &["missing", "--resume"]);

    ok(sweep(&s, &killed, &["--resume", "--threads", "2"]));
    ok(sweep(&s, &whole, &["--threads", "2"]));
    assert_same_tables(&whole, &killed);
    assert_eq!(read_parquet(&killed.join("runs.parquet")).height(), 256);
}

#[test]
fn bad_input_is_refused_and_leaves_the_folder_as_it_was() {
    let tmp = tempfile::tempdir().unwrap();
    let good = write_spec(tmp.path(), "spec.toml", &small_spec());
    let a = tmp.path().join("a");
    ok(sweep(&good, &a, &[]));
    let a_before = snapshot(&a);
    let fresh = tmp.path().join("fresh");

    // Each bad spec against a new folder (must not be created) and against sweep A's folder.
    let check = |text: &str, extra: &[&str], needles: &[&str]| {
        let p = write_spec(tmp.path(), "bad.toml", text);
        let out = sweep(&p, &fresh, extra);
        assert!(!out.status.success(), "accepted: {extra:?} with spec\n{text}");
        let msg = one_line_error(out, needles);
        assert!(!fresh.exists(), "{msg}: the output folder was created");
        one_line_error(sweep(&p, &a, extra), needles);
        assert_eq!(snapshot(&a), a_before, "{msg}: sweep A's folder changed");
    };
    let base = small_spec();
    // Malformed TOML: the error names line and column.
    check(&base.replace("replicates = 3", "replicates = = 3"), &[], &["bad.toml:4:"]);
    // An unknown key in [learner].
    let line = base.lines().position(|l| l == "sigma = 0.5").unwrap() + 2;
    check(&base.replace("sigma = 0.5", "sigma = 0.5\nsigmaa = 1"), &[], &["bad.toml", "sigmaa", &format!(":{line}:")]);
    // Out-of-range values name their key.
    check(&base.replace("sigma = 0.5", "sigma = 0"), &[], &["learner.sigma"]);
    check(&base.replace("eta_t = 2.0", "eta_t = -1.0"), &[], &["learner.eta_t"]);
    check(&base.replace("nt = 10", "nt = 0"), &[], &["body.nt"]);
    check(&base.replace("kind = \"slide1d\"", "kind = \"slide3d\""), &[], &["body.kind", "slide3d"]);
    check(&base.replace("snapshots = [0, 1000]", "snapshots = [0, 5000]"), &[], &["run.snapshots"]);
    // An empty grid axis, an unknown grid path, a bad grid value.
    check(&base.replace("\"learner.eta\" = [0.1, 0.3]", "\"learner.eta\" = []"), &[], &["grid.learner.eta", "empty"]);
    check(&base.replace("\"learner.eta\" = [0.1, 0.3]", "\"learner.etaa\" = [0.1]"), &[], &["learner.etaa"]);
    check(
        &base.replace("\"learner.eta\" = [0.1, 0.3]", "\"learner.eta\" = [0.1, -0.3]"),
        &[],
        &["grid.learner.eta", "-0.3"],
    );
    check(
        &base.replace("\"learner.eta\" = [0.1, 0.3]", "\"body.camera_distance\" = [0.5, 0.001]"),
        &[],
        &["grid.body.camera_distance"],
    );
    // A grid too large for --max-runs.
    check(&base, &["--max-runs", "10"], &["grid", "12 runs", "10"]);
    // Bad flags.
    check(&base, &["--shard", "3/3"], &["--shard"]);
    check(&base, &["--threads", "0"], &["--threads"]);
    check(&base, &["--set", "learner.sigmaa=1"], &["sigmaa"]);

    // A missing spec file.
    let missing = tmp.path().join("missing.toml");
    one_line_error(sweep(&missing, &fresh, &[]), &["missing.toml"]);
    assert!(!fresh.exists());

    // A folder that holds another sweep: B (another seed) fails and A is unchanged.
    let b = write_spec(tmp.path(), "b.toml", &spec(8, "chunk_runs = 2"));
    one_line_error(sweep(&b, &a, &[]), &["another sweep"]);
    assert_eq!(snapshot(&a), a_before, "sweep B changed sweep A's folder");
    // The same via --set.
    one_line_error(sweep(&good, &a, &["--set", "seed=9"]), &["another sweep"]);
    assert_eq!(snapshot(&a), a_before);

    // A non-empty folder without a manifest.
    let junk = tmp.path().join("junk");
    std::fs::create_dir(&junk).unwrap();
    std::fs::write(junk.join("notes.txt"), "mine").unwrap();
    let junk_before = snapshot(&junk);
    one_line_error(sweep(&good, &junk, &[]), &["junk", "not empty"]);
    assert_eq!(snapshot(&junk), junk_before);
    one_line_error(crossanchor([std::ffi::OsStr::new("merge"), junk.as_os_str()]), &["junk", "manifest"]);
    assert_eq!(snapshot(&junk), junk_before);
    // --out naming a file.
    let file = tmp.path().join("file.txt");
    std::fs::write(&file, "x").unwrap();
    one_line_error(sweep(&good, &file, &[]), &["file.txt"]);
    assert_eq!(std::fs::read(&file).unwrap(), b"x");
}

fn schema_of(df: &DataFrame) -> Vec<(String, DataType)> {
    df.schema().iter().map(|(n, t)| (n.to_string(), t.clone())).collect()
}

fn cols(spec: &[(&str, DataType)]) -> Vec<(String, DataType)> {
    spec.iter().map(|(n, t)| (n.to_string(), t.clone())).collect()
}

fn f64s(df: &DataFrame, name: &str) -> Vec<Option<f64>> {
    df.column(name).unwrap().cast(&DataType::Float64).unwrap().f64().unwrap().iter().collect()
}

fn u64s(df: &DataFrame, name: &str) -> Vec<Option<u64>> {
    df.column(name).unwrap().cast(&DataType::UInt64).unwrap().u64().unwrap().iter().collect()
}

fn strs(df: &DataFrame, name: &str) -> Vec<String> {
    df.column(name).unwrap().str().unwrap().iter().map(|s| s.unwrap().to_string()).collect()
}

#[test]
fn tables_have_the_documented_schema() {
    use DataType::{Float64 as F, Int64 as I, String as S, UInt32 as U32, UInt64 as U64};
    let tmp = tempfile::tempdir().unwrap();
    let s = write_spec(tmp.path(), "spec.toml", &small_spec());
    let dir = tmp.path().join("out");
    ok(sweep(&s, &dir, &[]));

    // Parameter columns: the swept paths (in spec order: grid axes sorted by path), then every
    // other parameter of a point, constants too: the body's (kind, nodes, geometry), the
    // learner's, the run's length.
    let geometry = [
        "trunk_length",
        "camera_distance",
        "camera_x",
        "link_depth",
        "link_thickness",
        "effector_radius",
        "link_reach",
        "shoulder_x",
        "resolution",
        "external_occluder_rate",
        "external_occluder_radius",
        "false_touch_rate",
        "missed_occlusion_rate",
        "false_occlusion_rate",
    ]
    .map(|g| format!("body.{g}"));
    let mut params: Vec<(&str, DataType)> =
        vec![("learner.eta", F), ("learner.sigma", F), ("body.kind", S), ("body.nt", I), ("body.no", I)];
    params.extend(geometry.iter().map(|g| (g.as_str(), F)));
    params.extend([
        ("learner.rule", S),
        ("learner.eta_t", F),
        ("learner.eta_o", F),
        ("learner.sigma_t", F),
        ("learner.sigma_o", F),
        ("learner.no_occlusion", S),
        ("learner.init", S),
        ("learner.adapt", S),
        ("run.trials", I),
    ]);
    let mut runs_cols = vec![("point", U32), ("replicate", U32), ("seed", U64)];
    runs_cols.extend(params.iter().cloned());
    runs_cols.extend([
        ("status", S),
        ("final_errors", U32),
        ("first_zero_trial", U64),
        ("settle_trial", U64),
        ("mapping_accuracy", F),
        ("trials", U64),
        ("events", U64),
    ]);
    let runs = read_parquet(&dir.join("runs.parquet"));
    assert_eq!(schema_of(&runs), cols(&runs_cols), "runs.parquet");
    assert_eq!(runs.height(), 12);

    let points = read_parquet(&dir.join("points.parquet"));
    let mut want: Vec<(String, DataType)> = cols(&[("point", U32)]);
    want.extend(cols(&params));
    want.extend(cols(&[
        ("runs", U32),
        ("converged", U32),
        ("diverged", U32),
        ("success_rate", F),
        ("success_lo", F),
        ("success_hi", F),
        ("settle_trial_mean", F),
        ("settle_trial_p10", F),
        ("settle_trial_p50", F),
        ("settle_trial_p90", F),
        ("final_errors_mean", F),
        ("final_errors_p10", F),
        ("final_errors_p50", F),
        ("final_errors_p90", F),
        ("mapping_accuracy_mean", F),
    ]));
    let got = schema_of(&points);
    assert_eq!(got[0], want[0], "points.parquet starts with point");
    // The documented columns, with their types (in any order after `point`), and no other.
    let mut g: Vec<_> = got.clone();
    let mut w = want.clone();
    g.sort_by(|a, b| a.0.cmp(&b.0));
    w.sort_by(|a, b| a.0.cmp(&b.0));
    assert_eq!(g, w, "points.parquet columns");
    assert_eq!(points.height(), 4);

    let curves = read_parquet(&dir.join("curves.parquet"));
    assert_eq!(schema_of(&curves), cols(&[("point", U32), ("replicate", U32), ("trial", U64), ("errors", U32)]));
    assert_eq!(curves.height(), 12 * 21, "21 curve points (0, 100, ..., 2000) per run");

    let summary = read_parquet(&dir.join("curve_summary.parquet"));
    let mut want = cols(&[("point", U32), ("trial", U64), ("runs", U32)]);
    want.extend(["mean", "sd", "min", "p10", "p50", "p90", "max"].iter().map(|n| (format!("error_{n}"), F)));
    assert_eq!(schema_of(&summary), want, "curve_summary.parquet");
    assert_eq!(summary.height(), 4 * 21);
    assert!(u64s(&summary, "runs").iter().all(|&r| r == Some(3)));

    let snaps = read_parquet(&dir.join("snapshots.parquet"));
    assert_eq!(
        schema_of(&snaps),
        cols(&[("point", U32), ("replicate", U32), ("trial", U64), ("i", U32), ("j", U32), ("w", F)])
    );
    assert_eq!(snaps.height(), 4 * 2 * 100, "replicate 0 of each point, trials 0 and 1000, 10 x 10 weights");
    assert!(u64s(&snaps, "replicate").iter().all(|&r| r == Some(0)));
    let trials: std::collections::BTreeSet<_> = u64s(&snaps, "trial").into_iter().collect();
    assert_eq!(trials, [Some(0), Some(1000)].into_iter().collect());
    // Trial 0 is the initial (zero) weights.
    let t0: Vec<_> = u64s(&snaps, "trial").into_iter().zip(f64s(&snaps, "w")).filter(|(t, _)| *t == Some(0)).collect();
    assert!(t0.iter().all(|(_, w)| *w == Some(0.0)));

    let bindings = read_parquet(&dir.join("bindings.parquet"));
    assert_eq!(
        schema_of(&bindings),
        cols(&[("point", U32), ("replicate", U32), ("i", U32), ("j", U32), ("binding_trial", U64)])
    );
    assert_eq!(bindings.height(), 12 * 10, "one row per true pair per run");

    // Values: seeds follow the documented derivation, grid points the spec (first axis slowest),
    // statuses the final errors.
    // The point key is SHA-256 of the point's sorted `path=f64:BITS` lines (README, "Run seeds").
    let key = |eta: f64, sigma: f64| {
        use sha2::Digest;
        let text = format!("learner.eta=f64:{:016x}\nlearner.sigma=f64:{:016x}\n", eta.to_bits(), sigma.to_bits());
        u64::from_le_bytes(sha2::Sha256::digest(text.as_bytes())[..8].try_into().unwrap())
    };
    let keys = [key(0.1, 0.5), key(0.1, 1.0), key(0.3, 0.5), key(0.3, 1.0)];
    let (pt, rep, seed) = (u64s(&runs, "point"), u64s(&runs, "replicate"), u64s(&runs, "seed"));
    for k in 0..12 {
        let (p, r) = (pt[k].unwrap(), rep[k].unwrap());
        assert_eq!((p, r), (k as u64 / 3, k as u64 % 3), "runs are in point-major order");
        assert_eq!(seed[k], Some(run_seed(7, keys[p as usize], r)), "seed of point {p} replicate {r}");
    }
    let eta = f64s(&points, "learner.eta");
    let sigma = f64s(&points, "learner.sigma");
    let grid: Vec<(f64, f64)> = eta.iter().zip(&sigma).map(|(e, s)| (e.unwrap(), s.unwrap())).collect();
    assert_eq!(grid, vec![(0.1, 0.5), (0.1, 1.0), (0.3, 0.5), (0.3, 1.0)]);
    assert_eq!(f64s(&points, "learner.sigma_t"), sigma, "sigma sets sigma_t");
    let status = strs(&runs, "status");
    for (st, fe) in status.iter().zip(u64s(&runs, "final_errors")) {
        assert_eq!(st == "converged", fe == Some(0), "status {st} with final errors {fe:?}");
    }
    assert!(strs(&runs, "learner.rule").iter().all(|r| r == "self-decay"));
    assert!(u64s(&runs, "trials").iter().all(|&t| t == Some(2000)));
    // points: counts and the Wilson interval around the success rate.
    let (n, conv) = (u64s(&points, "runs"), u64s(&points, "converged"));
    let (rate, lo, hi) = (f64s(&points, "success_rate"), f64s(&points, "success_lo"), f64s(&points, "success_hi"));
    for p in 0..4 {
        assert_eq!(n[p], Some(3));
        let c = status[p * 3..p * 3 + 3].iter().filter(|s| *s == "converged").count() as u64;
        assert_eq!(conv[p], Some(c), "point {p}: converged count");
        let (r, l, h) = (rate[p].unwrap(), lo[p].unwrap(), hi[p].unwrap());
        assert!((r - c as f64 / 3.0).abs() < 1e-12, "point {p}: success_rate {r}");
        assert!((0.0..=1.0).contains(&l) && (0.0..=1.0).contains(&h), "point {p}: [{l}, {h}]");
        assert!(l <= r && r <= h && l < h, "point {p}: success_rate {r} outside [{l}, {h}]");
    }

    // Every file carries the spec hash of the manifest in its key-value metadata.
    let hash = Manifest::read(&dir).unwrap().unwrap().spec_hash;
    assert_eq!(hash.len(), 64);
    for t in TABLES {
        let path = dir.join(format!("{t}.parquet"));
        let mut r = ParquetReader::new(std::fs::File::open(&path).unwrap());
        let md = r.get_metadata().unwrap();
        let kv: BTreeMap<String, Option<String>> =
            md.key_value_metadata().iter().flatten().map(|k| (k.key.clone(), k.value.clone())).collect();
        assert_eq!(kv.get("crossanchor.spec_hash"), Some(&Some(hash.clone())), "{t}.parquet metadata: {kv:?}");
        for key in ["crossanchor.engine_version", "crossanchor.git_commit", "crossanchor.rng"] {
            assert!(kv.contains_key(key), "{t}.parquet metadata lacks {key}: {kv:?}");
        }
    }
}

/// The peak memory a finished sweep reports on its summary line, and its estimate (MB).
fn peak_and_estimate(stderr: &str) -> (f64, f64) {
    let num = |after: &str| -> f64 {
        let rest = &stderr[stderr.find(after).unwrap_or_else(|| panic!("no {after:?} in {stderr}")) + after.len()..];
        rest.split_whitespace().next().unwrap().parse().unwrap()
    };
    (num("peak memory "), num("estimated "))
}

/// The memory estimate that `--max-memory` checks covers what a sweep really holds at its peak
/// (curve-heavy, snapshot-heavy and many-chunk sweeps, where the buffers dominate), and is not
/// so loose that it refuses sweeps that would fit (at most 3x).
#[test]
fn memory_estimate_covers_the_measured_peak() {
    let dir = tempfile::tempdir().unwrap();
    let base = spec(5, "");
    let cases = [
        ("curves", base.replace("trials = 2000", "trials = 300000").replace("curve_every = 100", "curve_every = 1")),
        (
            "chunks",
            base.replace("trials = 2000", "trials = 100000")
                .replace("curve_every = 100", "curve_every = 1\nchunk_runs = 1"),
        ),
        (
            "snapshots",
            base.replace("nt = 10\nno = 10", "nt = 60\nno = 60")
                .replace(
                    "snapshots = [0, 1000]",
                    &format!(
                        "snapshots = [{}]",
                        (0..=2000).step_by(10).map(|t| t.to_string()).collect::<Vec<_>>().join(", ")
                    ),
                )
                .replace("snapshot_replicates = 1", "snapshot_replicates = 3"),
        ),
        // A skin-scale body, where each thread's weights dominate: 32 MB matrices, at glibc's
        // largest dynamic mmap threshold (machine::fix_mmap_threshold).
        ("weights", skin_spec(&base)),
        // Many short runs of a large body, where the binding trials dominate: 4,000 runs of
        // 1,000 true pairs each, 4 million rows, about 1,000 runs a chunk.
        (
            "bindings",
            base.replace("nt = 10\nno = 10", "nt = 1000\nno = 1000")
                .replace("replicates = 3", "replicates = 1000")
                .replace("trials = 2000", "trials = 100")
                .replace("snapshots = [0, 1000]", "snapshots = []"),
        ),
    ];
    for (name, text) in cases {
        let s = write_spec(dir.path(), &format!("{name}.toml"), &text);
        let out = ok(crossanchor([
            "sweep".as_ref(),
            s.as_os_str(),
            "--out".as_ref(),
            dir.path().join(name).as_os_str(),
            "--threads".as_ref(),
            "2".as_ref(),
            "--max-table-bytes".as_ref(),
            "100000000000".as_ref(),
        ]));
        let stderr = String::from_utf8_lossy(&out.stderr);
        let (peak, est) = peak_and_estimate(&stderr);
        eprintln!("{name}: peak {peak} MB, estimated {est} MB");
        assert!(peak > 100.0, "{name}: the buffers should dominate ({peak} MB)");
        assert!(peak <= est, "{name}: peak {peak} MB beyond the estimate {est} MB");
        assert!(est <= 3.0 * peak, "{name}: estimate {est} MB more than 3x the peak {peak} MB");
    }
}

/// slide1d 2,000 x 2,000 (two 32 MB matrices a learner), short runs, no snapshots.
/// Many short runs of a body whose learners come from the heap (arm2d 20 x 20: matrices of
/// 1.3 MB, below glibc's mmap threshold) stay within the estimate: each thread reuses its
/// learner. (A new learner a run grew the heap by about a matrix a run: 1,359 MB for 1,000 runs.)
#[test]
fn many_runs_of_a_mid_sized_body_stay_within_the_estimate() {
    let dir = tempfile::tempdir().unwrap();
    let text = spec(5, "")
        .replace("kind = \"slide1d\"\nnt = 10\nno = 10", "kind = \"arm2d\"\nnt = 400\nno = 400")
        .replace("replicates = 3", "replicates = 250")
        .replace("snapshots = [0, 1000]", "snapshots = []");
    assert!(text.contains("arm2d"), "the spec's body was replaced");
    let s = write_spec(dir.path(), "mid.toml", &text);
    let out = ok(crossanchor(["sweep".as_ref(), s.as_os_str(), "--out".as_ref(), dir.path().join("mid").as_os_str()]));
    let (peak, est) = peak_and_estimate(&String::from_utf8_lossy(&out.stderr));
    eprintln!("arm2d 20 x 20, 1,000 runs: peak {peak} MB, estimated {est} MB");
    assert!(peak <= est, "peak {peak} MB beyond the estimate {est} MB");
}

fn skin_spec(base: &str) -> String {
    base.replace("nt = 10\nno = 10", "nt = 2000\nno = 2000")
        .replace("snapshots = [0, 1000]", "snapshots = []")
        .replace("curve_every = 100", "curve_every = 1000")
}

/// Without `--threads`, a sweep whose buffers would not fit the memory cap on every CPU runs on
/// fewer, says so, and gives the tables of a run on all of them; with `--threads` it is refused.
#[test]
fn a_memory_cap_picks_fewer_threads() {
    if std::thread::available_parallelism().map_or(1, |c| c.get()) != 2 {
        eprintln!("skipped: the test sets a cap between the estimates on one and two threads of a 2-CPU machine");
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let s = write_spec(dir.path(), "skin.toml", &skin_spec(&spec(5, "")));
    let run = |out: &str, extra: &[&str]| {
        let mut args: Vec<std::ffi::OsString> =
            vec!["sweep".into(), s.clone().into(), "--out".into(), dir.path().join(out).into()];
        args.extend(extra.iter().map(|a| a.into()));
        crossanchor(args)
    };
    let estimate = |threads: &str| {
        let out = ok(run(&format!("est{threads}"), &["--threads", threads]));
        peak_and_estimate(&String::from_utf8_lossy(&out.stderr)).1
    };
    let (one, two) = (estimate("1"), estimate("2"));
    assert!(two > one + 30.0, "a second thread's learner adds its weights: {one} MB, {two} MB");
    let cap = format!("{}", ((one + two) / 2.0 * 1e6) as u64);
    let out = ok(run("fitted", &["--max-memory", &cap]));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("memory: running on 1 of 2 CPUs"), "{stderr}");
    for t in ["runs", "points", "curves"] {
        let f = format!("{t}.parquet");
        let (a, b) =
            (read_parquet(&dir.path().join("fitted").join(&f)), read_parquet(&dir.path().join("est2").join(&f)));
        assert!(a.equals_missing(&b), "{f} differs between 1 thread (fitted) and 2");
    }
    one_line_error(run("forced", &["--max-memory", &cap, "--threads", "2"]), &["body.nt", "--max-memory"]);
    assert!(!dir.path().join("forced").join("runs.parquet").exists());
}
