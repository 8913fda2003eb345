//! Benchmarks of the engine's hot paths: a learner step at several sizes, event sampling, one
//! whole run, a pair of runs side by side, a sweep chunk, and Parquet writing. `cargo bench`
//! runs them all.

use crossanchor::body::{BodyKind, BodySpec, layer_grids};
use crossanchor::learner::{Learner, LearnerParams};
use crossanchor::metrics::Thresholds;
use crossanchor::run::{Job, RunPlan, event_rng, run, run_pair};
use crossanchor::sampler::{EventSource, TableSampler};
use crossanchor::schema::col;
use divan::Bencher;
use rand::RngExt;

fn main() {
    divan::main();
}

fn params() -> LearnerParams {
    LearnerParams { eta_t: 2.0, eta_o: 2.0, sigma_t: 0.5, sigma_o: 0.5, ..Default::default() }
}

/// A step on uniformly random events, once they have filled the weights in (the steady, dense
/// case: from zero weights the first steps skip most blocks).
#[divan::bench(args = [10, 25, 50, 100], sample_size = 1024)]
fn learner_step(b: Bencher, n: usize) {
    let mut l = Learner::new(n, n, params());
    let mut rng = event_rng(1);
    let events: Vec<(usize, usize)> = (0..4096).map(|_| (rng.random_range(0..n), rng.random_range(0..n))).collect();
    for &(i, j) in events.iter().cycle().take(4 * n * n) {
        l.step(i, j);
    }
    let mut k = 0;
    b.bench_local(|| {
        let (i, j) = events[k & 4095];
        k += 1;
        l.step(i, j);
    });
}

// (A fixed sample size: left to itself, divan timed single draws here, below its timer's precision.)
#[divan::bench(args = ["slide1d", "arm2d"], sample_size = 4096)]
fn event_sampling(b: Bencher, body: &str) {
    let body = BodySpec::new(body.parse::<BodyKind>().unwrap()).build().unwrap();
    let s = TableSampler::new(&body.table(), &body.truth());
    let mut rng = event_rng(2);
    // As a run draws: the gap and the event together where the table has a joint table
    // (slide1d), else the gap and then the event (arm2d).
    b.bench_local(|| s.next_event(&mut rng));
}

/// A body's table, truth and the plan of its paper sweep's length (4,000 trials at slide1d,
/// 100,000 at arm2d).
fn whole_run(body: &str) -> (EventSource, crossanchor::body::Truth, RunPlan) {
    let trials = if body == "slide1d" { 4_000 } else { 100_000 };
    let body = BodySpec::new(body.parse::<BodyKind>().unwrap()).build().unwrap();
    let plan = RunPlan { trials, early_stop: None, thresholds: Thresholds::default() };
    let truth = body.truth();
    (EventSource::Table(TableSampler::new(&body.table(), &truth)), truth, plan)
}

#[divan::bench(args = ["slide1d", "arm2d"], sample_count = 20)]
fn one_run(b: Bencher, body: &str) {
    let (src, truth, plan) = whole_run(body);
    let mut seed = 0;
    b.bench_local(|| {
        seed += 1;
        run(&src, &truth, layer_grids(body.parse().unwrap(), truth.nt, truth.no), params(), &plan, seed, &mut [])
    });
}

/// Two runs side by side, as a sweep runs them (`run_pair`): compare with twice `one_run`.
#[divan::bench(args = ["slide1d", "arm2d"], sample_count = 20)]
fn pair_of_runs(b: Bencher, body: &str) {
    let (src, truth, plan) = whole_run(body);
    let mut seed = 0;
    let layers = layer_grids(body.parse().unwrap(), truth.nt, truth.no);
    b.bench_local(|| {
        seed += 2;
        let job =
            |seed| Job { source: &src, truth: &truth, layers, params: params(), plan: &plan, seed, observers: &mut [] };
        run_pair(job(seed), job(seed + 1))
    });
}

#[divan::bench(sample_count = 10)]
fn sweep_chunk(b: Bencher) {
    let text = include_str!("../sweeps/smoke.toml");
    let sweep = crossanchor::spec::parse(text, std::path::Path::new("smoke.toml"), &[], u64::MAX).unwrap();
    b.bench_local(|| {
        let dir = tempfile::tempdir().unwrap();
        let opts = crossanchor::sweep::Options {
            shard: crossanchor::store::plan::Shard::ALL,
            resume: false,
            extend: false,
            progress: false,
        };
        crossanchor::sweep::run_sweep(&sweep, &dir.path().join("s"), opts).unwrap()
    });
}

#[divan::bench(sample_count = 10)]
fn parquet_write(b: Bencher) {
    use polars::prelude::*;
    let n = 100_000usize;
    let df = DataFrame::new(
        n,
        vec![
            Column::new(col::POINT.into(), (0..n as u32).collect::<Vec<u32>>()),
            Column::new(col::TRIAL.into(), (0..n as u64).collect::<Vec<u64>>()),
            Column::new(col::ERRORS.into(), (0..n as u32).map(|x| x % 7).collect::<Vec<u32>>()),
        ],
    )
    .unwrap();
    b.bench_local(|| {
        let dir = tempfile::tempdir().unwrap();
        let mut d = df.clone();
        crossanchor::store::parquet::write_part(&dir.path().join("t.parquet"), &mut d, "bench").unwrap()
    });
}
