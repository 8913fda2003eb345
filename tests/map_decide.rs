//! Maps that decide (issue 25, item 5): a map spends what is left of `max_runs` on its undecided
//! points and stops with an undecided point below `max_replicates` only when the budget is
//! spent; at `max_replicates` a point is undecided exactly when its rate is within the score
//! interval of the level (its Wilson interval holds the level); and `sweep SPEC --out DIR
//! --extend` grows a finished map (a higher max_replicates or max_runs) without recomputing a
//! run, refusing any other change by its key; `crossanchor slurm SPEC --out DIR --extend` grows
//! it the same way for its job chain.

mod common;
use common::{crossanchor, ok, one_line_error, read_parquet};
use polars::prelude::DataFrame;
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

const Z95: f64 = 1.959963984540054;

/// slide1d 10x10 over success-1d's axes, 5 x 5 coarse points refined to 9 x 9, 4,000 trials,
/// with `map` appended to its `[map]` section.
fn spec(dir: &Path, map: &str) -> PathBuf {
    let text = format!(
        r#"name = "map-decide"
seed = 23

[body]
kind = "slide1d"
nt = 10
no = 10

[learner]
rule = "self-decay"
eta_t = 2.0
eta_o = 2.0

[run]
trials = 4000
curve_every = 4000

[grid]
"learner.sigma" = {{ from = 0.1, to = 3.0, steps = 5, scale = "log" }}
"learner.eta" = {{ from = 0.02, to = 0.5, steps = 5, scale = "log" }}

[map]
resolution = 9
min_replicates = 6
{map}"#
    );
    let p = dir.join("map.toml");
    std::fs::write(&p, text).unwrap();
    p
}

fn u64s(df: &DataFrame, name: &str) -> Vec<u64> {
    let c = df.column(name).unwrap().cast(&polars::prelude::DataType::UInt64).unwrap();
    c.u64().unwrap().iter().map(|v| v.unwrap()).collect()
}

fn bools(df: &DataFrame, name: &str) -> Vec<bool> {
    df.column(name).unwrap().bool().unwrap().iter().map(|v| v.unwrap()).collect()
}

/// Each measured point of the map in `dir`: finest index -> (runs, converged, decided).
fn points(dir: &Path) -> BTreeMap<u64, (u64, u64, bool)> {
    let df = read_parquet(&dir.join("points.parquet"));
    let (p, r, c, d) = (u64s(&df, "point"), u64s(&df, "runs"), u64s(&df, "converged"), bools(&df, "decided"));
    (0..df.height()).map(|k| (p[k], (r[k], c[k], d[k]))).collect()
}

/// The runs of the map in `dir` as (point, replicate, seed, status).
fn runs(dir: &Path) -> BTreeSet<(u64, u64, u64, String)> {
    let df = read_parquet(&dir.join("runs.parquet"));
    let (p, r, s) = (u64s(&df, "point"), u64s(&df, "replicate"), u64s(&df, "seed"));
    let st: Vec<String> = df.column("status").unwrap().str().unwrap().iter().map(|v| v.unwrap().into()).collect();
    (0..df.height()).map(|k| (p[k], r[k], s[k], st[k].clone())).collect()
}

fn sweep(spec: &Path, out: &Path, extra: &[&str]) -> std::process::Output {
    let mut args = vec!["sweep", spec.to_str().unwrap(), "--out", out.to_str().unwrap(), "--quiet"];
    args.extend_from_slice(extra);
    crossanchor(args)
}

/// Every file under `dir` with its bytes.
fn files(dir: &Path) -> BTreeMap<PathBuf, Vec<u8>> {
    let mut out = BTreeMap::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap().flatten() {
            let p = e.path();
            if p.is_dir() {
                stack.push(p);
            } else {
                out.insert(p.strip_prefix(dir).unwrap().to_path_buf(), std::fs::read(&p).unwrap());
            }
        }
    }
    out
}

/// Without a budget the map ends only when every undecided point is at max_replicates; each
/// point's class is the score test of the level on its counts, and at max_replicates points
/// clearly away from the level are classified.
#[test]
fn an_unbounded_map_takes_every_undecided_point_to_max_replicates() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("m");
    ok(sweep(&spec(tmp.path(), "max_replicates = 36\n"), &out, &[]));
    let pts = points(&out);
    let (mut at_max_decided, mut at_max_undecided) = (0, 0);
    for (&f, &(n, k, decided)) in &pts {
        let p = k as f64 / n as f64;
        let within = (p - 0.5).abs() <= Z95 * (0.25 / n as f64).sqrt();
        assert_eq!(decided, !within, "point {f}: {k} of {n} converged");
        if !decided {
            assert_eq!(n, 36, "point {f} is undecided below max_replicates ({k} of {n})");
            at_max_undecided += 1;
        } else if n == 36 && k > 0 && k < n {
            at_max_decided += 1;
        }
    }
    assert!(at_max_undecided > 0, "the map should hold contour points: {pts:?}");
    assert!(at_max_decided > 0, "some point at max_replicates with a rate strictly inside (0, 1) is decided: {pts:?}");
}

/// With a budget, a map stops with an undecided point below max_replicates only when what is
/// left of the budget cannot pay another round of it.
#[test]
fn a_bounded_map_spends_its_budget_before_it_stops() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("m");
    let budget = 520;
    ok(sweep(&spec(tmp.path(), &format!("max_replicates = 36\nmax_runs = {budget}\n")), &out, &[]));
    let pts = points(&out);
    let spent: u64 = pts.values().map(|p| p.0).sum();
    assert_eq!(spent, runs(&out).len() as u64);
    assert!(spent <= budget, "spent {spent} of {budget}");
    let below_max = pts.values().filter(|&&(n, _, d)| !d && n < 36).count();
    assert!(below_max > 0, "the budget should bind on this map: {pts:?}");
    assert!(budget - spent < 6, "stopped with {} runs left and {below_max} undecided points below max", budget - spent);
}

/// An extension keeps every round folder byte for byte and every run, computes only new runs,
/// and leaves the map decided at least as well; any other change is refused by its key, with
/// the folder untouched.
#[test]
fn an_extended_map_keeps_its_runs_and_decides_at_least_as_well() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("m");
    let small = spec(tmp.path(), "max_replicates = 18\nmax_runs = 400\n");
    ok(sweep(&small, &out, &[]));
    let (rounds0, runs0, pts0) = (files(&out.join("rounds")), runs(&out), points(&out));
    // A refused change leaves the folder as it was.
    let manifest = std::fs::read(out.join("manifest.toml")).unwrap();
    for (set, key) in [
        ("map.level=0.4", "map.level"),
        ("map.min_replicates=3", "map.min_replicates"),
        ("map.max_replicates=12", "map.max_replicates"),
        ("map.max_runs=300", "map.max_runs"),
        ("run.trials=2000", "run.trials"),
    ] {
        one_line_error(sweep(&small, &out, &["--set", set, "--extend"]), &[key, "cannot extend its map"]);
        assert_eq!(std::fs::read(out.join("manifest.toml")).unwrap(), manifest, "{set} changed the folder");
    }
    for grown in [&["--set", "map.max_runs=900"][..], &["--set", "map.max_runs=900", "--set", "map.max_replicates=36"]]
    {
        let before = (files(&out.join("rounds")), runs(&out), points(&out));
        let mut args = grown.to_vec();
        args.push("--extend");
        ok(sweep(&small, &out, &args));
        let now = files(&out.join("rounds"));
        for (p, bytes) in &before.0 {
            assert_eq!(now.get(p), Some(bytes), "{} changed", p.display());
        }
        let all = runs(&out);
        assert!(before.1.is_subset(&all), "an earlier run is missing or recomputed otherwise");
        assert!(all.len() > before.1.len(), "{grown:?} added no run");
        let pts = points(&out);
        for (f, &(n, k, d)) in &before.2 {
            let (n2, k2, d2) = pts[f];
            assert!(n2 >= n && k2 >= k, "point {f} lost runs");
            if d {
                assert!(d2 && (n2, k2) == (n, k), "point {f}, decided, changed or got runs");
            }
        }
        let undecided = |p: &BTreeMap<u64, (u64, u64, bool)>| p.values().filter(|v| !v.2).count();
        assert!(undecided(&pts) <= undecided(&before.2) + pts.len() - before.2.len());
        // Running the extended spec again is a no-op.
        ok(sweep(&small, &out, &args));
        assert_eq!(runs(&out), all);
    }
    assert!(rounds0.len() < files(&out.join("rounds")).len() && runs0.len() < runs(&out).len() && !pts0.is_empty());
}

/// Runs the map chain's steps in `dir` as its plan job calls them (`map plan`, each round's
/// `map run` in shards 0/2 and 1/2, then `map finish` and chain.done), without Slurm.
fn run_chain_here(dir: &Path) {
    let d = dir.to_str().unwrap();
    loop {
        let step = String::from_utf8(ok(crossanchor(["map", "plan", d])).stdout).unwrap();
        if step.starts_with("done:") {
            ok(crossanchor(["map", "finish", d]));
            std::fs::write(dir.join("chain.done"), &step).unwrap();
            return;
        }
        let round = step.strip_prefix("round ").and_then(|s| s.split(':').next()).expect(&step).to_string();
        for shard in ["0/2", "1/2"] {
            ok(crossanchor(["map", "run", d, "--round", &round, "--shard", shard, "--resume", "--quiet"]));
        }
    }
}

/// `crossanchor slurm SPEC --out DIR --extend` grows a map as `sweep --extend` does: the chain
/// it rewrites (its done marker gone) runs the new rounds into the tables of a local extension,
/// byte for byte; a change the extension refuses is refused here too, naming the key, and a
/// folder with no map is refused.
#[test]
fn slurm_extends_a_map_as_sweep_extend_does() {
    let tmp = tempfile::tempdir().unwrap();
    let small = spec(tmp.path(), "max_replicates = 12\nmax_runs = 400\n");
    let s = small.to_str().unwrap();
    let (local, chain) = (tmp.path().join("local"), tmp.path().join("chain"));
    let c = chain.to_str().unwrap();
    ok(sweep(&small, &local, &[]));
    let grow = ["--set", "map.max_runs=900", "--set", "map.max_replicates=24"];
    ok(sweep(&small, &local, &[&grow[..], &["--extend"]].concat()));

    ok(crossanchor(["slurm", s, "--tasks", "2", "--out", c]));
    run_chain_here(&chain);
    let before = files(&chain.join("rounds"));
    let manifest = std::fs::read(chain.join("manifest.toml")).unwrap();
    one_line_error(
        crossanchor(["slurm", s, "--tasks", "2", "--out", c, "--set", "map.level=0.4", "--extend"]),
        &["map.level", "cannot extend its map"],
    );
    assert_eq!(std::fs::read(chain.join("manifest.toml")).unwrap(), manifest, "a refused extension changed the folder");
    assert!(chain.join("chain.done").exists());

    let out = ok(crossanchor([&["slurm", s, "--tasks", "2", "--out", c][..], &grow[..], &["--extend"]].concat()));
    assert_eq!(String::from_utf8(out.stdout).unwrap().trim(), format!("{c}/submit.sh"));
    assert!(!chain.join("chain.done").exists(), "the earlier chain's done marker would stop submit.sh");
    let recorded = std::fs::read_to_string(chain.join("spec.toml")).unwrap();
    assert!(recorded.contains("max_replicates = 24"), "{recorded}");
    assert!(std::fs::read_to_string(chain.join("manifest.toml")).unwrap().contains("[[extended]]"));
    run_chain_here(&chain);
    let now = files(&chain.join("rounds"));
    assert!(now.len() > before.len(), "the extension ran no round");
    for (p, bytes) in &before {
        assert_eq!(now.get(p), Some(bytes), "{} changed", p.display());
    }
    for t in ["runs", "points", "map", "boundary"] {
        let f = format!("{t}.parquet");
        assert_eq!(std::fs::read(chain.join(&f)).unwrap(), std::fs::read(local.join(&f)).unwrap(), "{f} differs");
    }
    // Again: the map holds that spec and is done, so its chain stays done.
    ok(crossanchor([&["slurm", s, "--tasks", "2", "--out", c][..], &grow[..], &["--extend"]].concat()));
    assert!(chain.join("chain.done").exists());
    let empty = tmp.path().join("empty");
    one_line_error(
        crossanchor(["slurm", s, "--tasks", "2", "--out", empty.to_str().unwrap(), "--extend"]),
        &["holds no map to extend"],
    );
}
