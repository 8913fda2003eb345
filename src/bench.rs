//! `crossanchor bench`: measured throughput of the engine on this machine, as tables: learner
//! steps at several sizes, whole runs of both bodies, sweeps end to end with Parquet (each its
//! own process, on 1 and on 2 cores), the speed-up from 1 to 2 threads, and peak memory against
//! sweep size. Every timing is the best of 5 (3 with `--quick`). Numbers are printed, never asserted.

#![warn(clippy::undocumented_unsafe_blocks, clippy::missing_safety_doc)]

use crate::body::{BodyKind, BodySpec, Truth};
use crate::error::{Error, Result};
use crate::fastexp::Isa;
use crate::learner::{Learner, LearnerParams};
use crate::metrics::Thresholds;
use crate::run::{Job, RunPlan, event_rng, run_job, run_pair, run_seed};
use crate::sampler::{EventSource, TableSampler};
use crate::schema::col;
use crate::support::Support;
use rand::RngExt;
use rayon::prelude::*;
use std::fmt::Write as _;
use std::sync::Arc;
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

/// Learner steps alone on random events (every weight soon non-zero: the dense worst case), one
/// thread.
fn steps(n: usize, count: u64) -> Row {
    let mut rng = event_rng(n as u64);
    let ev: Vec<(usize, usize)> = (0..4096).map(|_| (rng.random_range(0..n), rng.random_range(0..n))).collect();
    let diagonal = Truth::from_pairs(n, n, (0..n).map(|k| (k, k)));
    timed_steps("learner step (random events)", params(), &diagonal, None, &ev, count, None)
}

/// Learner steps alone on events drawn from `body`'s own event table (so with its sparsity),
/// one thread: the step's share of a run's time per event; on the kernels of `isa` where given
/// (else the dispatched ones).
fn table_steps(kind: BodyKind, n: usize, count: u64, isa: Option<Isa>) -> Result<Row> {
    let mut spec = BodySpec::new(kind);
    spec.set("nt", n as f64)?;
    spec.set("no", n as f64)?;
    let body = spec.build()?;
    let truth = body.truth();
    let s = TableSampler::new(&body.table(), &truth);
    let mut rng = event_rng(n as u64);
    // A ring of 2^16 events, replayed: the table's distribution without its memory traffic.
    let ev: Vec<(usize, usize)> = (0..1 << 16).map(|_| s.event(&mut rng)).collect();
    let p = LearnerParams { eta: if kind == BodyKind::Slide1d { 0.2 } else { 0.1 }, ..params() };
    let label = match isa {
        Some(isa) => format!("learner step ({kind} events, {} kernels)", isa.name()),
        None => format!("learner step ({kind} events)"),
    };
    Ok(timed_steps(&label, p, &truth, Some(s.support()), &ev, count, isa))
}

/// `count` steps over the events `ev`, counting the matching error of `truth` as runs do, with
/// the support where given.
fn timed_steps(
    workload: &str,
    p: LearnerParams,
    truth: &Truth,
    support: Option<&Arc<Support>>,
    ev: &[(usize, usize)],
    count: u64,
    isa: Option<Isa>,
) -> Row {
    let n = truth.nt;
    let mut l = Learner::new(n, truth.no, p);
    if let Some(isa) = isa {
        l.set_isa(isa);
    }
    if let Some(s) = support {
        l.set_support(s.clone());
    }
    let th = Thresholds::default();
    l.set_watch(th.wrong, th.matched, truth);
    let t = Instant::now();
    for k in 0..count as usize {
        let (i, j) = ev[k % ev.len()];
        l.step(i, j);
    }
    let seconds = t.elapsed().as_secs_f64();
    std::hint::black_box(l.weight(0, 0));
    Row {
        workload: workload.into(),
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
    let truth = body.truth();
    let src = EventSource::Table(TableSampler::new(&body.table(), &truth));
    let plan = RunPlan { trials, early_stop: None, thresholds: Thresholds::default() };
    let p = LearnerParams { eta: if kind == BodyKind::Slide1d { 0.2 } else { 0.1 }, ..params() };
    let t = Instant::now();
    // In pairs, as a sweep runs them (see `run_pair`).
    let job = |r: u64| Job {
        source: &src,
        truth: &truth,
        params: p,
        plan: &plan,
        seed: run_seed(1, 0, r),
        observers: &mut [],
    };
    let ids: Vec<u64> = (0..count).collect();
    let events: u64 = pool(threads)?.install(|| {
        ids.par_chunks(2)
            .map(|pair| match *pair {
                [a, b] => {
                    let (x, y) = run_pair(job(a), job(b));
                    x.events + y.events
                }
                _ => pair.iter().map(|&r| run_job(job(r)).events).sum(),
            })
            .sum()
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

/// A finished child process's wall time and peak resident memory.
struct ChildRun {
    seconds: f64,
    peak_mb: f64,
}

/// Runs this executable with `args` as a child process, on the first `cores` CPUs it may use
/// (all of them with `None`), and measures it.
#[cfg(target_os = "linux")]
fn child(args: &[&std::ffi::OsStr], cores: Option<usize>) -> Result<ChildRun> {
    use std::os::unix::process::CommandExt;
    let exe = std::env::current_exe().map_err(|e| Error::file("crossanchor", e))?;
    let mut cmd = std::process::Command::new(&exe);
    cmd.args(args).stdout(std::process::Stdio::null());
    if let Some(n) = cores {
        // SAFETY: only async-signal-safe libc calls between fork and exec.
        unsafe {
            cmd.pre_exec(move || {
                let mut set: libc::cpu_set_t = std::mem::zeroed();
                if libc::sched_getaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &mut set) != 0 {
                    return Err(std::io::Error::last_os_error());
                }
                let mut keep: libc::cpu_set_t = std::mem::zeroed();
                let mut kept = 0;
                for cpu in 0..libc::CPU_SETSIZE as usize {
                    if kept < n && libc::CPU_ISSET(cpu, &set) {
                        libc::CPU_SET(cpu, &mut keep);
                        kept += 1;
                    }
                }
                if libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &keep) != 0 {
                    return Err(std::io::Error::last_os_error());
                }
                Ok(())
            });
        }
    }
    let t = Instant::now();
    let c = cmd.spawn().map_err(|e| Error::file(&exe, e))?;
    let mut status: libc::c_int = 0;
    // SAFETY: `rusage` is a C struct of integers (and `timeval`s of integers), for which all-zero
    // bytes are a valid value.
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    // SAFETY: waits for our own child; `usage` is that child's alone.
    let pid = unsafe { libc::wait4(c.id() as libc::pid_t, &mut status, 0, &mut usage) };
    let seconds = t.elapsed().as_secs_f64();
    if pid < 0 || !libc::WIFEXITED(status) || libc::WEXITSTATUS(status) != 0 {
        return Err(Error::file(&exe, format!("benchmark child {args:?} failed (status {status})")));
    }
    // ru_maxrss is in KiB on Linux.
    Ok(ChildRun { seconds, peak_mb: usage.ru_maxrss as f64 / 1024.0 })
}

/// Elsewhere the child runs on all CPUs (its `--threads` still limits the workers) and its peak
/// memory is not measured.
#[cfg(not(target_os = "linux"))]
fn child(args: &[&std::ffi::OsStr], _cores: Option<usize>) -> Result<ChildRun> {
    let exe = std::env::current_exe().map_err(|e| Error::file("crossanchor", e))?;
    let t = Instant::now();
    let status = std::process::Command::new(&exe)
        .args(args)
        .stdout(std::process::Stdio::null())
        .status()
        .map_err(|e| Error::file(&exe, e))?;
    if !status.success() {
        return Err(Error::file(&exe, format!("benchmark child {args:?} failed ({status})")));
    }
    Ok(ChildRun { seconds: t.elapsed().as_secs_f64(), peak_mb: f64::NAN })
}

/// Runs, trials and events of a merged sweep folder.
fn read_totals(dir: &std::path::Path) -> Result<(u64, u64, u64)> {
    let df = crate::tableio::read(&dir.join(crate::schema::table_file(crate::schema::RUNS)))?;
    let sum = |c: &str| -> Result<u64> {
        let s = df.column(c).map_err(|e| Error::polars("bench", e))?.as_materialized_series().sum::<u64>();
        s.map_err(|e| Error::polars("bench", e))
    };
    Ok((df.height() as u64, sum(col::TRIALS)?, sum(col::EVENTS)?))
}

/// A shipped sweep end to end (runs, Parquet parts, merge) as its own process on `cores` CPUs,
/// into a temporary folder, with `sets` overrides. Returns the row and the peak memory.
fn sweep_on(name: &str, cores: usize, sets: &[&str]) -> Result<(Row, f64)> {
    let smoke = [("smoke", include_str!("../sweeps/smoke.toml"))];
    let text = crate::reproduce::SWEEPS.iter().chain(&smoke).find(|s| s.0 == name).expect("shipped sweep").1;
    let tmp = std::env::temp_dir().join(format!("crossanchor-bench-{}-{name}-{cores}", std::process::id()));
    let _ = std::fs::remove_dir_all(&tmp);
    std::fs::create_dir_all(&tmp).map_err(|e| Error::file(&tmp, e))?;
    let (spec, out) = (tmp.join(format!("{name}.toml")), tmp.join("out"));
    std::fs::write(&spec, text).map_err(|e| Error::file(&spec, e))?;
    let threads = cores.to_string();
    let mut args: Vec<&std::ffi::OsStr> =
        vec!["sweep".as_ref(), spec.as_os_str(), "--out".as_ref(), out.as_os_str(), "--quiet".as_ref()];
    args.extend(["--threads".as_ref(), threads.as_ref() as &std::ffi::OsStr]);
    for s in sets {
        args.extend(["--set".as_ref(), s.as_ref() as &std::ffi::OsStr]);
    }
    let run = child(&args, Some(cores));
    let totals = run.as_ref().ok().map(|_| read_totals(&out));
    let _ = std::fs::remove_dir_all(&tmp);
    let run = run?;
    let (runs, trials, events) = totals.expect("measured")?;
    let label = if sets.is_empty() { String::new() } else { format!(", {}", sets.join(" ")) };
    Ok((
        Row {
            workload: format!("sweep {name} (with Parquet{label})"),
            size: String::new(),
            runs,
            trials,
            events,
            seconds: run.seconds,
            threads: cores,
            speedup: None,
        },
        run.peak_mb,
    ))
}

/// The best (shortest) of `reps` measurements: the machine's noise only ever adds time.
fn best_of<T>(reps: usize, f: impl Fn() -> Result<T>, seconds: impl Fn(&T) -> f64) -> Result<T> {
    let mut best = f()?;
    for _ in 1..reps {
        let r = f()?;
        if seconds(&r) < seconds(&best) {
            best = r;
        }
    }
    Ok(best)
}

/// A sweep on 1 core and on 2 cores (each its own process, best of `reps`): the 2-core row
/// with its speed-up.
fn sweep_scaled(name: &str, reps: usize) -> Result<Row> {
    let one = best_of(reps, || sweep_on(name, 1, &[]), |r| r.0.seconds)?.0;
    let mut two = best_of(reps, || sweep_on(name, 2, &[]), |r| r.0.seconds)?.0;
    two.speedup = Some(one.seconds / two.seconds);
    Ok(two)
}

/// Peak memory of a sweep against its size.
#[derive(Debug, Clone)]
pub struct MemoryRow {
    pub runs: u64,
    pub seconds: f64,
    pub peak_mb: f64,
}

/// The smoke sweep (slide1d 10x10, 2,000 trials) grown to `runs` runs in chunks of 1,024.
fn memory(runs: u64) -> Result<MemoryRow> {
    let reps = format!("replicates={}", runs / 4);
    let (row, peak_mb) = sweep_on("smoke", 2, &[reps.as_str(), "run.chunk_runs=1024"])?;
    Ok(MemoryRow { runs: row.runs, seconds: row.seconds, peak_mb })
}

/// Measures `f` with 1 and 2 threads (best of `reps` each) and returns both rows, the 2-thread
/// one with its speed-up: a core's throughput alone, and with the other core busy too.
fn scaled(reps: usize, f: impl Fn(usize) -> Result<Row>) -> Result<[Row; 2]> {
    let one = best_of(reps, || f(1), |r| r.seconds)?;
    let mut two = best_of(reps, || f(2), |r| r.seconds)?;
    two.speedup = Some(one.seconds / two.seconds);
    Ok([one, two])
}

/// Runs the benchmark; `quick` keeps it well under a minute on 2 cores. Every timing is the best
/// of 3 (of 5 in the full run: on a shared host, other tenants only ever add time).
pub fn bench(quick: bool) -> Result<(Vec<Row>, Vec<MemoryRow>)> {
    let k = if quick { 1 } else { 10 };
    let reps = if quick { 3 } else { 5 };
    let mut rows = Vec::new();
    for n in [10, 25, 50, 100] {
        rows.push(best_of(reps, || Ok(steps(n, 2_000_000 * k / (n as u64 / 10).max(1))), |r| r.seconds)?);
    }
    rows.push(best_of(reps, || table_steps(BodyKind::Slide1d, 10, 1_000_000 * k, None), |r| r.seconds)?);
    rows.push(best_of(reps, || table_steps(BodyKind::Arm2d, 25, 1_000_000 * k, None), |r| r.seconds)?);
    // The narrower kernels this processor also runs (a cluster's nodes may have only those).
    for isa in [Isa::Avx2, Isa::Baseline].into_iter().filter(|&i| i.available() && i != crate::fastexp::isa()) {
        for (kind, n) in [(BodyKind::Slide1d, 10), (BodyKind::Arm2d, 25)] {
            rows.push(best_of(reps, || table_steps(kind, n, 300_000 * k, Some(isa)), |r| r.seconds)?);
        }
    }
    rows.extend(scaled(reps, |t| runs(BodyKind::Slide1d, 10, 4_000, 2_000 * k, t))?);
    rows.extend(scaled(reps, |t| runs(BodyKind::Arm2d, 25, 100_000, 400 * k, t))?);
    // Cost per event against the network size, and total time against runs x trials.
    for n in [10, 25, 50, 100] {
        rows.push(best_of(reps, || runs(BodyKind::Arm2d, n, 100_000, 80 * k, 2), |r| r.seconds)?);
    }
    for r in [100, 200, 400] {
        rows.push(best_of(reps, || runs(BodyKind::Arm2d, 25, 100_000 * k, r, 2), |r| r.seconds)?);
    }
    rows.push(sweep_scaled("paper-2d", reps)?);
    rows.push(sweep_scaled("paper-1d", reps)?);
    rows.push(sweep_scaled("success-1d", reps)?);
    if !quick {
        rows.push(sweep_scaled("success-2d", reps)?);
    }
    let sizes: &[u64] = if quick { &[10_000, 100_000] } else { &[10_000, 100_000, 1_000_000] };
    let memory = sizes.iter().map(|&n| memory(n)).collect::<Result<Vec<_>>>()?;
    Ok((rows, memory))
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

/// The memory rows as a Markdown table.
pub fn memory_table(rows: &[MemoryRow]) -> String {
    let mut s = String::from("| sweep | runs | seconds | peak memory (MB) |\n|---|---:|---:|---:|\n");
    for r in rows {
        let _ = writeln!(
            s,
            "| smoke, replicates={}, run.chunk_runs=1024 | {} | {:.2} | {} |",
            r.runs / 4,
            r.runs,
            r.seconds,
            if r.peak_mb.is_nan() { "-".to_string() } else { format!("{:.0}", r.peak_mb) }
        );
    }
    s
}
