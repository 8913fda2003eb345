//! `crossanchor bench`: measured throughput of the engine on this machine, as a table: learner
//! steps at several sizes, whole runs of both bodies, a sweep end to end with Parquet, and the
//! speed-up from 1 to 2 threads. Numbers are printed, never asserted.

use crate::body::{BodyKind, BodySpec};
use crate::error::{Error, Result};
use crate::learner::{Learner, LearnerParams};
use crate::metrics::Thresholds;
use crate::run::{RunPlan, event_rng, run, run_seed};
use crate::sampler::{EventSource, TableSampler};
use rand::RngExt;
use rayon::prelude::*;
use std::fmt::Write as _;
use std::time::Instant;

/// One measured workload.
#[derive(Debug, Clone)]
pub struct Row {
    pub workload: String,
    pub size: String,
    pub runs: u64,
    pub trials: u64,
    pub events: u64,
    pub seconds: f64,
    pub threads: usize,
    /// Time with 1 thread over time with 2 threads, where measured.
    pub speedup: Option<f64>,
}

impl Row {
    fn run_trials_per_s(&self) -> f64 {
        self.trials as f64 / self.seconds
    }
    fn events_per_s_core(&self) -> f64 {
        self.events as f64 / self.seconds / self.threads as f64
    }
}

fn pool(threads: usize) -> Result<rayon::ThreadPool> {
    rayon::ThreadPoolBuilder::new().num_threads(threads).build().map_err(|e| Error::config("--threads", e.to_string()))
}

fn params() -> LearnerParams {
    LearnerParams { eta_t: 2.0, eta_o: 2.0, sigma_t: 0.5, sigma_o: 0.5, ..Default::default() }
}

/// Learner steps alone on random events, one thread.
fn steps(n: usize, count: u64) -> Row {
    let mut l = Learner::new(n, n, params());
    let mut rng = event_rng(n as u64);
    let ev: Vec<(usize, usize)> = (0..4096).map(|_| (rng.random_range(0..n), rng.random_range(0..n))).collect();
    let t = Instant::now();
    for k in 0..count as usize {
        let (i, j) = ev[k & 4095];
        l.step(i, j);
    }
    let seconds = t.elapsed().as_secs_f64();
    std::hint::black_box(l.weight(0, 0));
    Row {
        workload: "learner step".into(),
        size: format!("{n}x{n}"),
        runs: 0,
        trials: 0,
        events: count,
        seconds,
        threads: 1,
        speedup: None,
    }
}

/// Whole runs of `body` (paper parameters of our sweeps), timed with `threads` threads.
fn runs(kind: BodyKind, n: usize, trials: u64, count: u64, threads: usize) -> Result<Row> {
    let mut spec = BodySpec::new(kind);
    spec.set("nt", n as f64)?;
    spec.set("no", n as f64)?;
    let body = spec.build()?;
    let src = EventSource::Table(TableSampler::new(&body.table()));
    let truth = body.truth();
    let plan = RunPlan { trials, early_stop: None, thresholds: Thresholds::default() };
    let p = LearnerParams { eta: if kind == BodyKind::Slide1d { 0.2 } else { 0.1 }, ..params() };
    let t = Instant::now();
    let events: u64 = pool(threads)?.install(|| {
        (0..count).into_par_iter().map(|r| run(&src, &truth, p, &plan, run_seed(1, 0, r), &mut []).events).sum()
    });
    Ok(Row {
        workload: format!("run {kind}"),
        size: format!("{n}x{n}"),
        runs: count,
        trials: count * trials,
        events,
        seconds: t.elapsed().as_secs_f64(),
        threads,
        speedup: None,
    })
}

/// A shipped sweep end to end (runs, Parquet parts, merge) into a temporary folder.
fn sweep(name: &str, threads: usize) -> Result<Row> {
    let text = crate::reproduce::SWEEPS.iter().find(|s| s.0 == name).expect("shipped sweep").1;
    let sw = crate::spec::parse(text, std::path::Path::new(name), &[], u64::MAX)?;
    let dir = std::env::temp_dir().join(format!("crossanchor-bench-{}-{name}-{threads}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let t = Instant::now();
    let opts = crate::sweep::Options { shard: crate::sweep::plan::Shard::ALL, resume: false, progress: false };
    let s = pool(threads)?.install(|| crate::sweep::run_sweep(&sw, &dir, opts))?;
    let seconds = t.elapsed().as_secs_f64();
    let events = read_events(&dir)?;
    let _ = std::fs::remove_dir_all(&dir);
    Ok(Row {
        workload: format!("sweep {name} (with Parquet)"),
        size: String::new(),
        runs: s.runs_run,
        trials: s.trials_run,
        events,
        seconds,
        threads,
        speedup: None,
    })
}

fn read_events(dir: &std::path::Path) -> Result<u64> {
    use polars::prelude::*;
    let p = dir.join("runs.parquet");
    let f = std::fs::File::open(&p).map_err(|e| Error::file(&p, e))?;
    let df = ParquetReader::new(f).finish().map_err(|e| Error::polars("bench", e))?;
    let s = df.column("events").map_err(|e| Error::polars("bench", e))?.as_materialized_series().sum::<u64>();
    s.map_err(|e| Error::polars("bench", e))
}

/// Measures `f` with 1 and 2 threads and returns the 2-thread row with its speed-up.
fn scaled(f: impl Fn(usize) -> Result<Row>) -> Result<Row> {
    let one = f(1)?;
    let mut two = f(2)?;
    two.speedup = Some(one.seconds / two.seconds);
    Ok(two)
}

/// Runs the benchmark; `quick` keeps it well under a minute on 2 cores.
pub fn bench(quick: bool) -> Result<Vec<Row>> {
    let k = if quick { 1 } else { 10 };
    let mut rows = Vec::new();
    for n in [10, 25, 50, 100] {
        rows.push(steps(n, 2_000_000 * k / (n as u64 / 10).max(1)));
    }
    rows.push(scaled(|t| runs(BodyKind::Slide1d, 10, 4_000, 2_000 * k, t))?);
    rows.push(scaled(|t| runs(BodyKind::Arm2d, 25, 100_000, 400 * k, t))?);
    // Cost per event against the network size, and total time against runs x trials.
    for n in [10, 25, 50, 100] {
        rows.push(runs(BodyKind::Arm2d, n, 100_000, 80 * k, 2)?);
    }
    for r in [100, 200, 400] {
        rows.push(runs(BodyKind::Arm2d, 25, 100_000 * k, r, 2)?);
    }
    rows.push(scaled(|t| sweep("paper-2d", t))?);
    rows.push(scaled(|t| sweep("paper-1d", t))?);
    if !quick {
        rows.push(scaled(|t| sweep("success-1d", t))?);
    }
    Ok(rows)
}

/// The machine the numbers come from.
pub fn machine() -> String {
    let cpu = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .map(|l| l.split(':').nth(1).unwrap_or("").trim().to_string())
        })
        .unwrap_or_else(|| "unknown CPU".into());
    let cores = std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1);
    format!("{cpu}, {cores} cores, exp kernel {:?}, crossanchor {}", crate::fastexp::isa(), env!("CARGO_PKG_VERSION"))
}

/// The rows as a Markdown table.
pub fn table(rows: &[Row]) -> String {
    let mut s = String::from(
        "| workload | N_t x N_o | runs | trials | events | seconds | threads | run-trials/s | events/s per core | ns per event | speed-up 1 -> 2 threads |\n|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n",
    );
    for r in rows {
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {} | {:.3} | {} | {} | {:.3e} | {:.0} | {} |",
            r.workload,
            r.size,
            if r.runs > 0 { r.runs.to_string() } else { "-".into() },
            if r.trials > 0 { r.trials.to_string() } else { "-".into() },
            r.events,
            r.seconds,
            r.threads,
            if r.trials > 0 { format!("{:.3e}", r.run_trials_per_s()) } else { "-".into() },
            r.events_per_s_core(),
            1e9 / r.events_per_s_core(),
            r.speedup.map_or("-".into(), |x| format!("{x:.2}x")),
        );
    }
    s
}
