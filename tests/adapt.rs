//! Adaptive anchoring (`learner.adapt`): an adapter never reads the truth (`learn` with and
//! without `--truth` gives the same weights and widths), `topographic` moves sigma the way the
//! failure asks, adapting sweeps do not depend on the thread count, and they record the widths
//! where other sweeps' tables stay as they were.

mod common;
use common::read_parquet as read;
use crossanchor::body::{BodyKind, BodySpec, layer_grids};
use crossanchor::learner::{Adapt, LearnerParams};
use crossanchor::metrics::Thresholds;
use crossanchor::run::{RunPlan, event_rng, run, run_seed};
use crossanchor::sampler::{EventSource, TableSampler};
use std::path::Path;

fn bin() -> &'static Path {
    Path::new(env!("CARGO_BIN_EXE_crossanchor"))
}

fn ok(args: &[&str]) -> String {
    let o = std::process::Command::new(bin()).args(args).output().unwrap();
    assert!(o.status.success(), "{args:?} failed:\n{}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8(o.stdout).unwrap()
}

/// A slide1d 10x10 log of `trials` trials drawn from the body's geometry, and its truth file.
fn write_log(dir: &Path, trials: u64) -> (String, String) {
    let body = BodySpec::new(BodyKind::Slide1d).build().unwrap();
    let mut rng = event_rng(5);
    let mut log = String::from("trial,t_node,o_node\n");
    for t in 1..=trials {
        let (i, o) = body.sample_trial(&mut rng);
        log += &format!("{t},{i},{}\n", o.map(|j| j.to_string()).unwrap_or_default());
    }
    let mut truth = String::from("t_node,o_node\n");
    for (i, j) in body.truth().pairs() {
        truth += &format!("{i},{j}\n");
    }
    let (l, t) = (dir.join("log.csv"), dir.join("truth.csv"));
    std::fs::write(&l, log).unwrap();
    std::fs::write(&t, truth).unwrap();
    (l.display().to_string(), t.display().to_string())
}

/// The weights and the trajectory of the widths (and, under `competitive`, of the rates) of
/// `learn` on a log are bit-identical with and without the truth (which only adds the error
/// curve), and the widths (and rates) did move.
#[test]
fn learn_adapts_without_reading_the_truth() {
    for mode in ["topographic", "competitive"] {
        learns_without_the_truth(mode);
    }
}

fn learns_without_the_truth(mode: &str) {
    let tmp = tempfile::tempdir().unwrap();
    let (log, truth) = write_log(tmp.path(), 4000);
    let out = |name: &str| tmp.path().join(name).display().to_string();
    let common = [
        "learn", "--events", &log, "--nt", "10", "--no", "10", "--body", "slide1d", "--adapt", mode, "--sigma", "3",
        "--eta", "0.2", "--eta-t", "2", "--eta-o", "2",
    ];
    let (with, without) = (out("with"), out("without"));
    ok(&[&common[..], &["--truth", &truth, "--out", &with]].concat());
    ok(&[&common[..], &["--out", &without]].concat());
    for file in ["weights.csv", "sigma.csv"] {
        let a = std::fs::read(Path::new(&with).join(file)).unwrap();
        let b = std::fs::read(Path::new(&without).join(file)).unwrap();
        assert!(a == b, "{mode}: {file} depends on --truth");
    }
    assert!(Path::new(&with).join("curve.csv").exists() && !Path::new(&without).join("curve.csv").exists());
    let sigma = std::fs::read_to_string(Path::new(&with).join("sigma.csv")).unwrap();
    let last: Vec<f64> = sigma.lines().last().unwrap().split(',').skip(1).map(|v| v.parse().unwrap()).collect();
    assert_eq!(sigma.lines().count(), 4001, "one row per logged trial");
    assert!(last[0] < 3.0 && last[1] < 3.0, "{mode}: the widths did not move: {last:?}");
    let header = sigma.lines().next().unwrap();
    if mode == "competitive" {
        assert_eq!(header, "trial,sigma_t,sigma_o,eta_t,eta_o");
        // From sigma = 3 every line is ambiguous: the competition grows.
        assert!(last[2] > 2.0 && last[3] > 2.0, "{mode}: the rates did not move: {last:?}");
    } else {
        assert_eq!(header, "trial,sigma_t,sigma_o");
    }
}

/// Final widths of `seeds` topographic runs on slide1d 10x10 from `sigma` (eta 0.2,
/// eta_t = eta_o = 2, 4,000 trials).
fn final_widths(sigma: f64, seeds: u64) -> Vec<(f64, f64)> {
    let body = BodySpec::new(BodyKind::Slide1d).build().unwrap();
    let truth = body.truth();
    let src = EventSource::Table(TableSampler::new(&body.table(), &truth));
    let p = LearnerParams {
        eta: 0.2,
        eta_t: 2.0,
        eta_o: 2.0,
        sigma_t: sigma,
        sigma_o: sigma,
        adapt: Adapt::Topographic,
        ..Default::default()
    };
    let plan = RunPlan { trials: 4000, early_stop: None, thresholds: Thresholds::default() };
    (0..seeds)
        .map(|r| {
            let o = run(&src, &truth, layer_grids(BodyKind::Slide1d, 10, 10), p, &plan, run_seed(16, 0, r), &mut []);
            (o.sigma_t, o.sigma_o)
        })
        .collect()
}

/// From a width far too large (3: every line ambiguous) topographic ends every run smaller;
/// from one far too small (0.05: early pairs lock in) it ends larger wherever the lock-in broke
/// the mapping, and on average.
#[test]
fn topographic_moves_sigma_the_way_the_failure_asks() {
    for (st, so) in final_widths(3.0, 10) {
        assert!(st < 3.0 && so < 3.0, "from 3: ended at ({st}, {so})");
    }
    let small = final_widths(0.05, 10);
    assert!(small.iter().all(|&(st, so)| st >= 0.05 && so >= 0.05), "from 0.05 it shrank: {small:?}");
    let mean = small.iter().map(|w| w.0 + w.1).sum::<f64>() / 20.0;
    assert!(mean > 0.1, "from 0.05 the widths stayed small on average: {small:?}");
}

const SPEC: &str = r#"name = "adapting"
seed = 9
replicates = 3

[body]
kind = "slide1d"
nt = 10
no = 10

[learner]
eta = 0.2
eta_t = 2.0
eta_o = 2.0

[run]
trials = 2000
curve_every = 100
chunk_runs = 2

[grid]
"learner.adapt" = ["none", "anneal", "topographic", "competitive"]
"learner.sigma" = [0.3, 3.0]
"#;

/// An adapting sweep gives the same tables on 1 and 2 threads, and records the widths: the
/// final ones per run, the trajectory per curve point and its summary. A sweep that does not
/// adapt has none of those columns.
#[test]
fn adapting_sweeps_record_widths_and_do_not_depend_on_threads() {
    let tmp = tempfile::tempdir().unwrap();
    let spec = tmp.path().join("spec.toml");
    std::fs::write(&spec, SPEC).unwrap();
    let (one, two) = (tmp.path().join("t1"), tmp.path().join("t2"));
    for (dir, threads) in [(&one, "1"), (&two, "2")] {
        ok(&["sweep", &spec.display().to_string(), "--out", &dir.display().to_string(), "--threads", threads]);
    }
    for t in ["runs", "curves", "curve_summary", "points", "bindings"] {
        let f = format!("{t}.parquet");
        assert!(read(&one.join(&f)).equals_missing(&read(&two.join(&f))), "{t} depends on the thread count");
    }
    let runs = read(&one.join("runs.parquet"));
    let curves = read(&one.join("curves.parquet"));
    let summary = read(&one.join("curve_summary.parquet"));
    for (df, c) in [
        (&runs, "final_sigma_t"),
        (&runs, "final_sigma_o"),
        (&curves, "sigma_t"),
        (&curves, "sigma_o"),
        (&runs, "final_eta_t"),
        (&runs, "final_eta_o"),
        (&curves, "eta_t"),
        (&curves, "eta_o"),
    ] {
        assert!(df.column(c).is_ok(), "no column {c}");
    }
    for c in ["sigma_t_mean", "sigma_t_p10", "sigma_t_p50", "sigma_t_p90", "sigma_o_mean", "sigma_o_p90"] {
        assert!(summary.column(c).is_ok(), "curve_summary has no column {c}");
    }
    // Fixed runs end where they began; annealed ones always move (a fixed schedule), and
    // topographic ones move where their signals ask (a run that binds before any signal keeps
    // its width, so only some must move).
    let adapt = runs.column("learner.adapt").unwrap().str().unwrap().clone();
    let sigma = runs.column("learner.sigma").unwrap().f64().unwrap().clone();
    let fin = runs.column("final_sigma_t").unwrap().f64().unwrap().clone();
    let eta_t = runs.column("final_eta_t").unwrap().f64().unwrap().clone();
    let (mut topographic_moved, mut rates_moved) = (0, 0);
    for k in 0..runs.height() {
        let (a, s, f) = (adapt.get(k).unwrap(), sigma.get(k).unwrap(), fin.get(k).unwrap());
        let e = eta_t.get(k).unwrap();
        match a {
            "none" => assert_eq!(f, s, "run {k}: a fixed width moved"),
            "anneal" => assert_ne!(f, s, "run {k} (anneal): the width did not move"),
            "competitive" => rates_moved += usize::from(e != 2.0),
            _ => topographic_moved += usize::from(f != s),
        }
        if a != "competitive" {
            assert_eq!(e, 2.0, "run {k} ({a}): eta_t moved");
        }
    }
    assert!(topographic_moved > 0, "no topographic run moved its width");
    assert!(rates_moved > 0, "no competitive run moved its rates");
    // Without adaptation: no width columns; learner.adapt is a parameter column like every
    // other, constant "none".
    let fixed = tmp.path().join("fixed.toml");
    std::fs::write(
        &fixed,
        SPEC.replace("\"learner.adapt\" = [\"none\", \"anneal\", \"topographic\", \"competitive\"]\n", ""),
    )
    .unwrap();
    let f = tmp.path().join("f");
    ok(&["sweep", &fixed.display().to_string(), "--out", &f.display().to_string()]);
    let names = |t: &str| -> Vec<String> {
        read(&f.join(format!("{t}.parquet"))).get_column_names().iter().map(|n| n.to_string()).collect()
    };
    for t in ["runs", "curves", "curve_summary", "points"] {
        let adapted = |n: &String| (n.contains("sigma_") || n.contains("eta_")) && !n.starts_with("learner.");
        assert!(!names(t).iter().any(adapted), "{t}: {:?}", names(t));
        assert_eq!(names(t).iter().any(|n| n == "learner.adapt"), t == "runs" || t == "points", "{t}: {:?}", names(t));
    }
    let runs = read(&f.join("runs.parquet"));
    let adapt = runs.column("learner.adapt").unwrap().str().unwrap().clone();
    assert!(adapt.iter().all(|a| a == Some("none")));
    // Adapting without steering the rates: the widths' columns, not the rates'.
    let widths = tmp.path().join("widths.toml");
    let spec = SPEC.replace("[\"none\", \"anneal\", \"topographic\", \"competitive\"]", "[\"topographic\"]");
    std::fs::write(&widths, spec).unwrap();
    let w = tmp.path().join("w");
    ok(&["sweep", &widths.display().to_string(), "--out", &w.display().to_string()]);
    for (t, c) in [("runs", "final_eta_t"), ("curves", "eta_t")] {
        assert!(read(&w.join(format!("{t}.parquet"))).column(c).is_err(), "{t} has {c} without competitive");
    }
    assert!(read(&w.join("runs.parquet")).column("final_sigma_t").is_ok());
}
