//! `crossanchor bench`: measured throughput of the engine on this machine, as tables: learner
//! steps at several sizes, whole runs of both bodies, sweeps end to end with Parquet (each its
//! own process, on 1 and on 2 cores), the speed-up from 1 to 2 threads, and peak memory against
//! sweep size. Every timing is the best of 5 (3 with `--quick`). Numbers are printed, never asserted.

#![warn(clippy::undocumented_unsafe_blocks, clippy::missing_safety_doc)]

use crate::body::{BodyKind, BodySpec, Truth, layer_grids};
use crate::error::{Error, Result};
use crate::learner::{Adapt, Learner, LearnerParams};
use crate::metrics::Thresholds;
use crate::run::{Job, RunPlan, event_rng, run_group, run_seed, runs_side_by_side};
use crate::sampler::{EventSource, TableSampler};
use crate::schema::col;
use crate::simd::{Arch, Isa};
use crate::support::Support;
use rand::RngExt;
use rayon::prelude::*;
use std::fmt::Write as _;
use std::sync::Arc;
use std::time::Instant;

pub mod peers;
pub(crate) mod record;

pub(crate) use record::read_field;

/// One measured workload.
#[derive(Debug, Clone)]
pub(crate) struct Row {
    pub(crate) workload: String,
    pub(crate) size: String,
    pub(crate) runs: u64,
    pub(crate) trials: u64,
    pub(crate) events: u64,
    pub(crate) seconds: f64,
    pub(crate) threads: usize,
    /// Time with 1 thread over time with 2 threads, where measured.
    pub(crate) speedup: Option<f64>,
    /// Events/s per core over those of the plain scalar reference step at this size, measured
    /// in the same run (kernel and run rows).
    pub(crate) vs_scalar: Option<f64>,
    /// Events/s per core over the exp roofline: the exp kernel's lanes/s alone (same run, same
    /// instruction set, 2N lanes) divided by the exp lanes one step computes (kernel and run
    /// rows).
    pub(crate) roofline: Option<f64>,
    /// The exp lanes one step computes on average (the support's entries of its column and row;
    /// 2N without a support), where known (kernel and run rows).
    pub(crate) lanes: Option<f64>,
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
fn steps(n: usize, count: u64) -> Result<Row> {
    let mut rng = event_rng(n as u64);
    let ev: Vec<(usize, usize)> = (0..4096).map(|_| (rng.random_range(0..n), rng.random_range(0..n))).collect();
    let diagonal = Truth::from_pairs(n, n, (0..n).map(|k| (k, k)));
    timed_steps(
        &|_| "learner step (random events)".into(),
        params(),
        &diagonal,
        None,
        &ev,
        count,
        (None, Visit::Chosen),
    )
}

/// A body's events for the step rows: its truth, its sampler (with the support) and a ring of
/// 2^16 of its events, replayed (the table's distribution without its memory traffic).
struct BodyEvents {
    kind: BodyKind,
    /// Whether the arm is scaled with the node spacing (see [`BodyEvents::scaled`]).
    scaled: bool,
    truth: Truth,
    sampler: TableSampler,
    ev: Vec<(usize, usize)>,
}

impl BodyEvents {
    fn new(kind: BodyKind, n: usize) -> Result<Self> {
        Self::of(kind, n, false)
    }

    /// arm2d with the arm's radius and reach scaled with the node spacing, as in
    /// sweeps/scale-2d.toml, so that a touch covers as many nodes at every N: the same work an
    /// event at every size.
    fn scaled(n: usize) -> Result<Self> {
        Self::of(BodyKind::Arm2d, n, true)
    }

    fn of(kind: BodyKind, n: usize, scaled: bool) -> Result<Self> {
        let mut spec = BodySpec::new(kind);
        spec.set("nt", n as f64)?;
        spec.set("no", n as f64)?;
        if scaled {
            let spacing = (25.0 / n as f64).sqrt();
            spec.set("link_radius", 0.03 * spacing)?;
            spec.set("link_reach", 0.04 * spacing)?;
        }
        let body = spec.build()?;
        let truth = body.truth();
        // (Through the table cache: a 4,096-node table takes half a minute to integrate.)
        let sampler = TableSampler::new(&crate::body::cache::table(&spec, &body, None), &truth);
        let mut rng = event_rng(n as u64);
        let ev = (0..1 << 16).map(|_| sampler.event(&mut rng)).collect();
        Ok(BodyEvents { kind, scaled, truth, sampler, ev })
    }

    /// The exp lanes per event (see [`lanes_per_event`]).
    fn lanes(&self) -> f64 {
        lanes_per_event(self.truth.nt, Some(self.sampler.support()), &self.ev[..4096])
    }
}

/// Which lanes a step row's learner visits (see [`Learner::lanes_visited`]): what the engine
/// chooses, or the alternatives it would otherwise take, for measuring them side by side.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Visit {
    Chosen,
    /// The support's block lists.
    Lists,
    /// The block lists with both copies of W (see [`Learner::set_one_copy`]).
    TwoCopies,
    /// Every lane of both lines.
    Lines,
}

/// Learner steps alone on events drawn from `body`'s own event table (so with its sparsity),
/// one thread: the step's share of a run's time per event; on the kernels of `isa` where given
/// (else the dispatched ones), visiting the lanes `visit` says.
fn table_steps(body: &BodyEvents, count: u64, isa: Option<Isa>, visit: Visit) -> Result<Row> {
    let kind = body.kind;
    let p = LearnerParams { eta: if kind == BodyKind::Slide1d { 0.2 } else { 0.1 }, ..params() };
    // The label names the lanes the learner visits where they are not the small bodies' windows.
    let label = |l: &Learner| {
        let arm = if body.scaled { ", arm scaled" } else { "" };
        let mut label = match isa {
            Some(isa) => format!("learner step ({kind} events{arm}, {} kernels", isa.name()),
            None => format!("learner step ({kind} events{arm}"),
        };
        if visit != Visit::Chosen || body.truth.nt > 100 {
            let _ = write!(label, ", {}", l.lanes_visited());
            if l.lanes_visited() == "block lists" {
                label += if l.has_one_copy() { ", one copy of W" } else { ", two copies" };
            }
        }
        label + ")"
    };
    timed_steps(&label, p, &body.truth, Some(body.sampler.support()), &body.ev, count, (isa, visit))
}

fn apply_visit(l: &mut Learner, visit: Visit) {
    match visit {
        Visit::Chosen => {}
        Visit::Lists => l.set_block_lists(Some(true)),
        Visit::TwoCopies => {
            l.set_block_lists(Some(true));
            l.set_one_copy(Some(false));
        }
        Visit::Lines => l.set_zero_skip(false),
    }
}

/// `count` steps over the events `ev`, counting the matching error of `truth` as runs do, with
/// the support where given; the row's workload named by `workload` of the learner as set up.
fn timed_steps(
    workload: &dyn Fn(&Learner) -> String,
    p: LearnerParams,
    truth: &Truth,
    support: Option<&Arc<Support>>,
    ev: &[(usize, usize)],
    count: u64,
    (isa, visit): (Option<Isa>, Visit),
) -> Result<Row> {
    let n = truth.nt;
    let mut l = Learner::new(n, truth.no, p);
    if let Some(isa) = isa {
        l.set_isa(isa)?;
    }
    if let Some(s) = support {
        l.set_support(s.clone());
    }
    apply_visit(&mut l, visit);
    let workload = workload(&l);
    let th = Thresholds::default();
    l.set_watch(th.wrong, th.matched, truth);
    let t = Instant::now();
    for k in 0..count as usize {
        let (i, j) = ev[k % ev.len()];
        l.step(i, j);
    }
    let seconds = t.elapsed().as_secs_f64();
    std::hint::black_box(l.weight(0, 0));
    Ok(Row {
        workload,
        size: format!("{n}x{n}"),
        runs: 0,
        trials: 0,
        events: count,
        seconds,
        threads: 1,
        speedup: None,
        vs_scalar: None,
        roofline: None,
        lanes: None,
    })
}

/// The plain scalar reference step: the rule as a straightforward loop over a dense `nt x no`
/// matrix, row and column sums kept incrementally, `f64::exp` (what a careful researcher writes
/// first; tests/learner_prop.rs checks the engine against the same rule).
struct ScalarStep {
    p: LearnerParams,
    no: usize,
    w: Vec<f64>,
    r: Vec<f64>,
    c: Vec<f64>,
    td: Vec<f64>,
    od: Vec<f64>,
}

impl ScalarStep {
    fn new(nt: usize, no: usize, p: LearnerParams) -> Self {
        let z = |n| vec![0.0; n];
        Self { p, no, w: z(nt * no), r: z(nt), c: z(no), td: z(nt), od: z(no) }
    }

    fn step(&mut self, i: usize, j: usize) {
        let (nt, no, p) = (self.r.len(), self.no, self.p);
        let (st2, so2) = (p.sigma_t * p.sigma_t, p.sigma_o * p.sigma_o);
        for k in 0..nt {
            self.td[k] = (-(self.r[k] - self.w[k * no + j]) / st2).exp();
        }
        for l in 0..no {
            self.od[l] = (-(self.c[l] - self.w[i * no + l]) / so2).exp();
        }
        let delta = p.eta * (self.td[i] * self.od[j] - self.w[i * no + j]);
        for k in (0..nt).filter(|&k| k != i) {
            let old = self.w[k * no + j];
            let new = old * (1.0 - p.eta * p.eta_t * (1.0 - self.td[k]));
            self.w[k * no + j] = new;
            self.r[k] += new - old;
            self.c[j] += new - old;
        }
        for l in (0..no).filter(|&l| l != j) {
            let old = self.w[i * no + l];
            let new = old * (1.0 - p.eta * p.eta_o * (1.0 - self.od[l]));
            self.w[i * no + l] = new;
            self.r[i] += new - old;
            self.c[l] += new - old;
        }
        self.w[i * no + j] += delta;
        self.r[i] += delta;
        self.c[j] += delta;
    }
}

/// Events/s of the scalar reference step at `n x n` on random events, one thread.
fn scalar_rate(n: usize, count: u64) -> f64 {
    let mut rng = event_rng(n as u64);
    let ev: Vec<(usize, usize)> = (0..4096).map(|_| (rng.random_range(0..n), rng.random_range(0..n))).collect();
    let mut s = ScalarStep::new(n, n, params());
    let t = Instant::now();
    for k in 0..count as usize {
        let (i, j) = ev[k % ev.len()];
        s.step(i, j);
    }
    let seconds = t.elapsed().as_secs_f64();
    std::hint::black_box(&s.w);
    count as f64 / seconds
}

/// `reps` sweeps of exp over `x` (its length a multiple of 16), two vectors at a time as the
/// learner's kernels run them, on the instruction set [`crate::simd::Arch::vectorize`] is given;
/// returns a checksum so that nothing is left out.
struct ExpSweeps<'a> {
    x: &'a mut [f64],
    reps: usize,
}

impl crate::simd::WithSimd for ExpSweeps<'_> {
    type Output = f64;
    #[inline(always)]
    fn with_simd<S: crate::simd::Simd>(self, s: S) -> f64 {
        let mut acc = s.splat(0.0);
        for _ in 0..self.reps {
            let x = std::hint::black_box(&mut *self.x);
            for c in x.chunks_exact(16) {
                // SAFETY: each half of a chunk of 16 holds 8 values.
                let (a, b) = unsafe { (s.load(c.as_ptr()), s.load(c.as_ptr().add(8))) };
                let (ea, eb) = s.exp2(a, b);
                acc = s.add(s.add(acc, ea), eb);
            }
        }
        s.tree(acc)
    }
}

/// Exp lanes/s of the learner's exp kernel alone on `lanes` lanes (padded to 16), one thread,
/// on the kernels of `arch`: the roofline a step's exps set.
fn exp_rate(arch: Arch, lanes: usize, count: u64) -> f64 {
    let n = lanes.div_ceil(16) * 16;
    let mut x: Vec<f64> = (0..n).map(|k| -4.0 * k as f64 / n as f64).collect();
    let reps = (count as usize / n).max(1);
    let t = Instant::now();
    let sum = arch.vectorize(ExpSweeps { x: &mut x, reps });
    let seconds = t.elapsed().as_secs_f64();
    std::hint::black_box(sum);
    (reps * n) as f64 / seconds
}

/// The exp lanes a step at event (i, j) computes, on average over `ev`: the support's entries
/// of column j and row i (every lane of both without a support).
fn lanes_per_event(n: usize, support: Option<&Support>, ev: &[(usize, usize)]) -> f64 {
    let Some(s) = support else { return 2.0 * n as f64 };
    let line = |i: usize, j: usize| s.col_entries(j).len() + s.row_entries(i).len();
    ev.iter().map(|&(i, j)| line(i, j)).sum::<usize>() as f64 / ev.len() as f64
}

/// The exp lanes per event of `kind`'s own events at `n x n`.
fn body_lanes(kind: BodyKind, n: usize) -> Result<f64> {
    let mut spec = BodySpec::new(kind);
    spec.set("nt", n as f64)?;
    spec.set("no", n as f64)?;
    let body = spec.build()?;
    let s = TableSampler::new(&body.table(), &body.truth());
    let mut rng = event_rng(n as u64);
    let ev: Vec<(usize, usize)> = (0..4096).map(|_| s.event(&mut rng)).collect();
    Ok(lanes_per_event(n, Some(s.support()), &ev))
}

/// The same run's references: the scalar step's events/s and the exp kernel's lanes/s, by size
/// (and instruction set), each the best of `reps`.
struct References {
    reps: usize,
    k: u64,
    scalar: std::collections::HashMap<usize, f64>,
    exp: std::collections::HashMap<(&'static str, usize), f64>,
}

impl References {
    fn scalar(&mut self, n: usize) -> f64 {
        let (reps, count) = (self.reps, 200_000 * self.k / (n as u64 / 10).max(1));
        *self.scalar.entry(n).or_insert_with(|| (0..reps).map(|_| scalar_rate(n, count)).fold(0.0, f64::max))
    }

    fn exp(&mut self, arch: Arch, n: usize) -> f64 {
        let (reps, count) = (self.reps, 20_000_000 * self.k);
        *self
            .exp
            .entry((arch.isa().name(), n))
            .or_insert_with(|| (0..reps).map(|_| exp_rate(arch, 2 * n, count)).fold(0.0, f64::max))
    }

    /// The references as a Markdown table.
    fn table(&self) -> String {
        let mut s = String::from(
            "| reference (one thread, this run) | N_t x N_o | per second | ns each |\n|---|---|---:|---:|\n",
        );
        let mut scalar: Vec<_> = self.scalar.iter().collect();
        scalar.sort_by_key(|e| *e.0);
        for (n, r) in scalar {
            let _ = writeln!(s, "| scalar reference step, events | {n}x{n} | {r:.3e} | {:.0} |", 1e9 / r);
        }
        let mut exp: Vec<_> = self.exp.iter().collect();
        exp.sort_by_key(|e| (e.0.0, e.0.1));
        for ((isa, n), r) in exp {
            let _ = writeln!(
                s,
                "| exp kernel alone ({isa}), lanes on {} lanes | {n}x{n} | {r:.3e} | {:.2} |",
                2 * n,
                1e9 / r
            );
        }
        s
    }

    /// Fills a kernel or run row's figures: at `n x n`, on `arch`'s kernels, `lanes` exp lanes
    /// per event.
    fn normalise(&mut self, mut row: Row, n: usize, arch: Arch, lanes: f64) -> Row {
        let rate = row.events_per_s_core();
        row.vs_scalar = Some(rate / self.scalar(n));
        row.roofline = Some(rate / (self.exp(arch, n) / lanes));
        row.lanes = Some(lanes);
        row
    }
}

/// Whole runs of `body` (paper parameters of our sweeps), timed with `threads` threads, their
/// widths adapted by `adapt`.
fn runs(kind: BodyKind, n: usize, trials: u64, count: u64, threads: usize, adapt: Adapt) -> Result<Row> {
    let mut spec = BodySpec::new(kind);
    spec.set("nt", n as f64)?;
    spec.set("no", n as f64)?;
    let body = spec.build()?;
    let truth = body.truth();
    let src = EventSource::Table(TableSampler::new(&body.table(), &truth));
    let plan = RunPlan { trials, early_stop: None, thresholds: Thresholds::default() };
    let p = LearnerParams { eta: if kind == BodyKind::Slide1d { 0.2 } else { 0.1 }, adapt, ..params() };
    let t = Instant::now();
    // One by one or in pairs, as a sweep runs them on this processor (see `runs_side_by_side`).
    let job = |r: u64| Job {
        source: &src,
        truth: &truth,
        layers: layer_grids(kind, n, n),
        params: p,
        plan: &plan,
        seed: run_seed(1, 0, r),
        observers: &mut [],
    };
    let ids: Vec<u64> = (0..count).collect();
    let events: u64 = pool(threads)?.install(|| {
        ids.par_chunks(runs_side_by_side())
            .map(|group| run_group(group.iter().map(|&r| job(r)).collect()).iter().map(|o| o.events).sum::<u64>())
            .sum()
    });
    Ok(Row {
        workload: match adapt {
            Adapt::None => format!("run {kind}"),
            _ => format!("run {kind} {}", adapt.name()),
        },
        size: format!("{n}x{n}"),
        runs: count,
        trials: count * trials,
        events,
        seconds: t.elapsed().as_secs_f64(),
        threads,
        speedup: None,
        vs_scalar: None,
        roofline: None,
        lanes: None,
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
    let df = crate::store::parquet::Table::read(dir, crate::schema::RUNS)?.df;
    let sum = |c: &str| -> Result<u64> {
        let s = df.column(c).map_err(|e| Error::polars("bench", e))?.as_materialized_series().sum::<u64>();
        s.map_err(|e| Error::polars("bench", e))
    };
    Ok((df.height() as u64, sum(col::TRIALS)?, sum(col::EVENTS)?))
}

/// A shipped sweep end to end (runs, Parquet parts, merge) as its own process on `cores` CPUs,
/// into a temporary folder, with `sets` overrides. Returns the row and the peak memory.
fn sweep_on(name: &str, cores: usize, sets: &[&str]) -> Result<(Row, f64)> {
    sweep_as(name, cores, sets, false)
}

/// [`sweep_on`], with its body given as a table body (`body table --folder` of the spec's
/// body, the same runs) when `table`.
fn sweep_as(name: &str, cores: usize, sets: &[&str], table: bool) -> Result<(Row, f64)> {
    let smoke = [("smoke", include_str!("../../sweeps/smoke.toml"))];
    let text = crate::sweeps::SWEEPS.iter().chain(&smoke).find(|s| s.0 == name).expect("shipped sweep").1;
    let tmp = std::env::temp_dir().join(format!("crossanchor-bench-{}-{name}-{cores}", std::process::id()));
    let _ = std::fs::remove_dir_all(&tmp);
    std::fs::create_dir_all(&tmp).map_err(|e| Error::file(&tmp, e))?;
    let (spec, out) = (tmp.join(format!("{name}.toml")), tmp.join("out"));
    let text = if table { as_table_body(text, &spec, &tmp.join("body"))? } else { text.to_string() };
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
    let body = if table { " as a table body" } else { "" };
    Ok((
        Row {
            workload: format!("sweep {name}{body} (with Parquet{label})"),
            size: String::new(),
            runs,
            trials,
            events,
            seconds: run.seconds,
            threads: cores,
            speedup: None,
            vs_scalar: None,
            roofline: None,
            lanes: None,
        },
        run.peak_mb,
    ))
}

/// The spec `text` (at `path`) with its body written as a table body folder `dir` and its
/// `[body]` pointing there.
fn as_table_body(text: &str, path: &std::path::Path, dir: &std::path::Path) -> Result<String> {
    let sweep = crate::spec::parse(text, path, &[], u64::MAX)?;
    crate::commands::body::export(&sweep.points[0].body, dir, false)?;
    let mut t: toml::Table = toml::from_str(text).map_err(|e| Error::file(path, e))?;
    let body = [("kind", "table"), ("path", "body")].map(|(k, v)| (k.to_string(), toml::Value::from(v)));
    t.insert("body".into(), toml::Value::Table(body.into_iter().collect()));
    toml::to_string(&t).map_err(|e| Error::file(path, e))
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
pub(crate) struct MemoryRow {
    pub(crate) runs: u64,
    pub(crate) seconds: f64,
    pub(crate) peak_mb: f64,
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
pub(crate) fn bench(quick: bool) -> Result<(Vec<Row>, Vec<MemoryRow>, String)> {
    let k = if quick { 1 } else { 10 };
    let reps = if quick { 3 } else { 5 };
    let mut refs = References { reps, k, scalar: Default::default(), exp: Default::default() };
    let native = Arch::detect();
    let lanes = |kind, n| body_lanes(kind, n);
    let mut rows = Vec::new();
    for n in [10, 25, 50, 100] {
        let row = best_of(reps, || steps(n, 2_000_000 * k / (n as u64 / 10).max(1)), |r| r.seconds)?;
        rows.push(refs.normalise(row, n, native, 2.0 * n as f64));
    }
    let bodies = [BodyEvents::new(BodyKind::Slide1d, 10)?, BodyEvents::new(BodyKind::Arm2d, 25)?];
    for body in &bodies {
        let row = best_of(reps, || table_steps(body, 1_000_000 * k, None, Visit::Chosen), |r| r.seconds)?;
        rows.push(refs.normalise(row, body.truth.nt, native, body.lanes()));
    }
    // The narrower kernels this processor also runs (a cluster's nodes may have only those).
    for arch in [Isa::Avx2, Isa::Baseline].into_iter().filter_map(Arch::new).filter(|&a| a != native) {
        for body in &bodies {
            let row = best_of(reps, || table_steps(body, 300_000 * k, Some(arch.isa()), Visit::Chosen), |r| r.seconds)?;
            rows.push(refs.normalise(row, body.truth.nt, arch, body.lanes()));
        }
    }
    // Skin-scale bodies: the chosen lanes against the alternatives, per event and per lane.
    // (4,096 only in the full bench: its table takes half a minute to integrate where no cache has it.)
    let sizes: &[usize] = if quick { &[100, 400, 1024] } else { &[100, 400, 1024, 4096] };
    for &n in sizes {
        let body = BodyEvents::new(BodyKind::Arm2d, n)?;
        let lanes = body.lanes();
        for visit in [Visit::Chosen, Visit::Lists, Visit::TwoCopies, Visit::Lines] {
            // (The block lists are the engine's choice beyond 512 nodes, where no masks exist.)
            let skip = match visit {
                Visit::Chosen => false,
                Visit::Lists => !(100 < n && n <= 512),
                Visit::TwoCopies => n <= 100,
                Visit::Lines => n > 1024,
            };
            if skip {
                continue;
            }
            let count = match visit {
                Visit::Lines => 20_000 * k * 100 / n as u64,
                _ => 200_000 * k * 400 / n.max(400) as u64,
            };
            let row = best_of(reps, || table_steps(&body, count, None, visit), |r| r.seconds)?;
            let whole = if visit == Visit::Lines { 2.0 * n as f64 } else { lanes };
            rows.push(refs.normalise(row, n, native, whole));
        }
    }
    // The same work an event at every size: the arm scaled with the node spacing.
    for &n in sizes.iter().filter(|&&n| n <= 1024) {
        let body = BodyEvents::scaled(n)?;
        let row = best_of(reps, || table_steps(&body, 200_000 * k, None, Visit::Chosen), |r| r.seconds)?;
        rows.push(refs.normalise(row, n, native, body.lanes()));
    }
    for two in [
        scaled(reps, |t| runs(BodyKind::Slide1d, 10, 4_000, 2_000 * k, t, Adapt::None))?,
        scaled(reps, |t| runs(BodyKind::Arm2d, 25, 100_000, 400 * k, t, Adapt::None))?,
    ] {
        for row in two {
            let (kind, n) =
                if row.workload.contains("slide1d") { (BodyKind::Slide1d, 10) } else { (BodyKind::Arm2d, 25) };
            rows.push(refs.normalise(row, n, native, lanes(kind, n)?));
        }
    }
    // Adaptation's own cost: the same slide1d runs with `topographic` on (2 threads).
    let row = best_of(reps, || runs(BodyKind::Slide1d, 10, 4_000, 2_000 * k, 2, Adapt::Topographic), |r| r.seconds)?;
    rows.push(refs.normalise(row, 10, native, lanes(BodyKind::Slide1d, 10)?));
    // Cost per event against the network size, and total time against runs x trials.
    for n in [10, 25, 50, 100] {
        let row = best_of(reps, || runs(BodyKind::Arm2d, n, 100_000, 80 * k, 2, Adapt::None), |r| r.seconds)?;
        rows.push(refs.normalise(row, n, native, lanes(BodyKind::Arm2d, n)?));
    }
    for r in [100, 200, 400] {
        let row = best_of(reps, || runs(BodyKind::Arm2d, 25, 100_000 * k, r, 2, Adapt::None), |r| r.seconds)?;
        rows.push(refs.normalise(row, 25, native, lanes(BodyKind::Arm2d, 25)?));
    }
    rows.push(sweep_scaled("paper-2d", reps)?);
    // The same sweep with its body given as files: the aim is the same time.
    rows.push(best_of(reps, || sweep_as("paper-2d", 2, &[], true), |r| r.0.seconds)?.0);
    rows.push(sweep_scaled("paper-1d", reps)?);
    rows.push(sweep_scaled("success-1d", reps)?);
    if !quick {
        rows.push(sweep_scaled("success-2d", reps)?);
    }
    let sizes: &[u64] = if quick { &[10_000, 100_000] } else { &[10_000, 100_000, 1_000_000] };
    let memory = sizes.iter().map(|&n| memory(n)).collect::<Result<Vec<_>>>()?;
    Ok((rows, memory, refs.table()))
}

/// The machine the numbers come from.
pub(crate) fn machine() -> String {
    let cpu = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .map(|l| l.split(':').nth(1).unwrap_or("").trim().to_string())
        })
        .unwrap_or_else(|| "unknown CPU".into());
    let cores = std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1);
    format!("{cpu}, {cores} cores, exp kernel {:?}, crossanchor {}", crate::simd::isa(), env!("CARGO_PKG_VERSION"))
}

/// The rows as a Markdown table.
pub(crate) fn table(rows: &[Row]) -> String {
    let mut s = String::from(
        "| workload | N_t x N_o | runs | trials | events | seconds | threads | run-trials/s | events/s per core | ns per event | exp lanes per event | ns per lane | speed-up 1 -> 2 threads | x scalar step | of exp roofline |\n|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n",
    );
    for r in rows {
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {} | {:.3} | {} | {} | {:.3e} | {:.0} | {} | {} | {} | {} | {} |",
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
            r.lanes.map_or("-".into(), |x| format!("{x:.1}")),
            r.lanes.map_or("-".into(), |x| format!("{:.2}", 1e9 / r.events_per_s_core() / x)),
            r.speedup.map_or("-".into(), |x| format!("{x:.2}x")),
            r.vs_scalar.map_or("-".into(), |x| format!("{x:.2}x")),
            r.roofline.map_or("-".into(), |x| format!("{:.0}%", 100.0 * x)),
        );
    }
    s
}

/// The memory rows as a Markdown table.
pub(crate) fn memory_table(rows: &[MemoryRow]) -> String {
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

/// Each row's key for `--compare`: workload, size and threads, numbered among equal ones (the
/// quick and the full run measure the same rows in the same order, at other counts).
fn keys(rows: &[Row]) -> Vec<String> {
    let mut seen: std::collections::HashMap<String, usize> = Default::default();
    rows.iter()
        .map(|r| {
            let base = format!("{} {} t{}", r.workload, r.size, r.threads).replace('"', "'");
            let k = seen.entry(base.clone()).or_insert(0);
            *k += 1;
            format!("{base} #{k}")
        })
        .collect()
}

fn json_num(x: Option<f64>) -> String {
    match x {
        Some(v) if v.is_finite() => format!("{v:.6}"),
        _ => "null".into(),
    }
}

/// The rows as JSON: the machine, then one row a line with its normalised figures.
pub(crate) fn json(rows: &[Row], machine: &str, command: &str) -> String {
    let esc = |s: &str| s.replace('\\', "\\\\").replace('"', "'");
    let mut s =
        format!("{{\n  \"machine\": \"{}\",\n  \"command\": \"{}\",\n  \"rows\": [\n", esc(machine), esc(command));
    let keys = keys(rows);
    for (n, (r, key)) in rows.iter().zip(&keys).enumerate() {
        let _ = writeln!(
            s,
            "    {{\"key\": \"{key}\", \"workload\": \"{}\", \"size\": \"{}\", \"threads\": {}, \"runs\": {}, \"events\": {}, \"seconds\": {:.6}, \"ns_per_event\": {:.3}, \"vs_scalar\": {}, \"roofline\": {}}}{}",
            esc(&r.workload),
            r.size,
            r.threads,
            r.runs,
            r.events,
            r.seconds,
            1e9 / r.events_per_s_core(),
            json_num(r.vs_scalar),
            json_num(r.roofline),
            if n + 1 < rows.len() { "," } else { "" }
        );
    }
    s + "  ]\n}\n"
}

/// `(key, vs_scalar, roofline)` of each row of a file [`json`] wrote (one row a line).
pub(crate) fn read_baseline(text: &str) -> Vec<(String, Option<f64>, Option<f64>)> {
    let field = read_field;
    text.lines()
        .filter_map(|l| {
            let num = |n| field(l, n).and_then(|v| v.parse::<f64>().ok());
            Some((field(l, "key")?, num("vs_scalar"), num("roofline")))
        })
        .collect()
}

/// Each normalised row against the baseline's: the lines `--compare` prints, rows more than
/// 25% worse flagged.
pub(crate) fn compare(rows: &[Row], baseline: &[(String, Option<f64>, Option<f64>)]) -> String {
    let mut s = String::from(
        "| row | x scalar step: baseline -> now | of exp roofline: baseline -> now | |\n|---|---:|---:|---|\n",
    );
    let (mut worse, mut compared) = (0, 0);
    for (r, key) in rows.iter().zip(keys(rows)) {
        let Some(now) = r.vs_scalar else { continue };
        let Some((_, base, base_roof)) = baseline.iter().find(|b| b.0 == key) else {
            let _ = writeln!(s, "| {key} | (not in the baseline) -> {now:.2}x | | |");
            continue;
        };
        compared += 1;
        let flag = match base {
            Some(b) if now < 0.75 * b => {
                worse += 1;
                "**more than 25% worse**"
            }
            _ => "",
        };
        let pct = |x: Option<f64>| x.map_or("-".into(), |v| format!("{:.0}%", 100.0 * v));
        let _ = writeln!(
            s,
            "| {key} | {} -> {now:.2}x | {} -> {} | {flag} |",
            base.map_or("-".into(), |b| format!("{b:.2}x")),
            pct(*base_roof),
            pct(r.roofline)
        );
    }
    let _ = writeln!(
        s,
        "\n{compared} rows compared, {worse} more than 25% worse than the baseline (never a failure). The 2-thread rows \
         divide a per-core rate by a 1-thread reference: on a shared host, or in the short runs of --quick, they drop \
         with the other core's load."
    );
    s
}

/// `crossanchor bench`: runs it, prints it, and writes `out` (Markdown) with `out`'s `.json`
/// beside it; `compare` prints the normalised rows against a baseline JSON; `peers` runs the
/// Python peers of benches/peers side by side.
pub(crate) fn command(
    quick: bool,
    out: Option<&std::path::Path>,
    compare_to: Option<&std::path::Path>,
    peers: bool,
) -> Result<()> {
    let t = Instant::now();
    let baseline = match compare_to {
        Some(p) => Some(read_baseline(&crate::fsutil::read_regular_text(p, 16 << 20)?)),
        None => None,
    };
    let (rows, memory, refs) = bench(quick)?;
    let name = if quick { "crossanchor bench --quick" } else { "crossanchor bench" };
    let mut text = format!(
        "Machine: {}\n\n{}\nThe same run's references (`x scalar step`: events/s per core over the scalar step's at that size; `of exp roofline`: over the exp kernel's lanes/s divided by the exp lanes a step computes, the support's entries of its row and column):\n\n{}\nPeak memory against sweep size (each sweep its own process, 2 cores):\n\n{}\n",
        machine(),
        table(&rows),
        refs,
        memory_table(&memory),
    );
    if peers {
        text += &peers::section()?;
    }
    text += &format!("Total benchmark time {:.1} s ({name}).\n", t.elapsed().as_secs_f64());
    crate::commands::output::emit(&text)?;
    if let Some(b) = &baseline {
        crate::commands::output::emit(&format!(
            "\nAgainst the baseline {}:\n\n{}",
            compare_to.expect("given").display(),
            compare(&rows, b)
        ))?;
    }
    if let Some(p) = out {
        crate::fsutil::write_atomic(p, |w| w.write_all(text.as_bytes()))?;
        let j = p.with_extension("json");
        let body = json(&rows, &machine(), name);
        crate::fsutil::write_atomic(&j, |w| w.write_all(body.as_bytes()))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(workload: &str, threads: usize, seconds: f64, vs: f64) -> Row {
        Row {
            workload: workload.into(),
            size: "25x25".into(),
            runs: 1,
            trials: 10,
            events: 1000,
            seconds,
            threads,
            speedup: None,
            vs_scalar: Some(vs),
            roofline: Some(vs / 10.0),
            lanes: None,
        }
    }

    #[test]
    fn the_json_baseline_round_trips_and_flags_rows_more_than_25_percent_worse() {
        let base = vec![row("run arm2d", 2, 1.0, 4.0), row("run arm2d", 2, 1.0, 2.0), row("learner step", 1, 1.0, 3.0)];
        let parsed = read_baseline(&json(&base, "test \"machine\"", "crossanchor bench"));
        assert_eq!(parsed.len(), 3);
        assert_eq!(parsed[1], ("run arm2d 25x25 t2 #2".to_string(), Some(2.0), Some(0.2)));
        let now = vec![row("run arm2d", 2, 1.0, 2.9), row("run arm2d", 2, 1.0, 1.6), row("learner step", 1, 1.0, 3.3)];
        let text = compare(&now, &parsed);
        assert_eq!(text.matches("more than 25% worse**").count(), 1, "{text}");
        assert!(text.contains("| run arm2d 25x25 t2 #1 | 4.00x -> 2.90x"), "{text}");
        assert!(text.contains("3 rows compared, 1 more than 25% worse"), "{text}");
    }

    #[test]
    fn the_scalar_reference_step_is_the_engines_rule() {
        let p = params();
        let (mut l, mut s) = (Learner::new(5, 4, p), ScalarStep::new(5, 4, p));
        let mut rng = event_rng(3);
        for _ in 0..500 {
            let (i, j) = (rng.random_range(0..5), rng.random_range(0..4));
            l.step(i, j);
            s.step(i, j);
        }
        for i in 0..5 {
            for j in 0..4 {
                let (a, b) = (l.weight(i, j), s.w[i * 4 + j]);
                assert!((a - b).abs() <= 1e-9 * a.abs().max(1.0), "W[{i},{j}]: engine {a}, scalar {b}");
            }
        }
    }
}
