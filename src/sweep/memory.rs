//! The memory a sweep holds at its peak, estimated from its spec and thread count before it
//! starts, buffer by buffer (event tables, each thread's weights, the curves and snapshots of the
//! chunks in flight, the curve summary the merge builds), and checked against `--max-memory`.
//! The per-item sizes are measured (see results/bench.md, "Memory"), not derived.

use crate::error::{Error, Result};
use crate::plan::CurveSchedule;
use crate::spec::{PointConfig, Sweep};
use crate::store::plan::ChunkPlan;

/// What the process holds before any sweep buffer: the binary, the thread pools, polars.
const BASE: f64 = 48e6;
/// A body's event table and its sampler, a (t-node, o-node) cell: the probabilities (8 B) and
/// the sampler's buckets of the cells that can occur.
const TABLE_PER_CELL: f64 = 16.0;
/// A run's learner, a cell: W and its copy (beyond 512 nodes a side W is the only copy until a
/// step leaves the support, as interference may make it do: counted as two either way).
const LEARNER_PER_CELL: f64 = 16.0;
/// A run's recorded curve point ([`crate::run::CurvePoint`], reserved exactly).
const CURVE_RECORD: f64 = 48.0;
/// A curve point of the chunk being written (its columns and their Parquet encoding) and of
/// the chunk being merged (read back), together.
const CURVE_WRITE: f64 = 144.0;
/// A recorded weight of a snapshot (its matrix, 8 B), and a weight of the chunks being written
/// and merged.
const SNAPSHOT_RECORD: f64 = 8.0;
const SNAPSHOT_WRITE: f64 = 192.0;
/// The curve summary the merge keeps, a (point, curve trial): its error histogram and entry,
/// and the summary's rows built from them at the end.
const SUMMARY_PER_TRIAL: f64 = 600.0;
/// ... and, in an adapting sweep, each run's two widths at that trial.
const SUMMARY_WIDTHS_PER_RUN: f64 = 32.0;
/// A trial of the event log `run --out` draws before writing it (measured: 10 million slide1d
/// trials peaked at 127 MB, 48 MB of it the process).
const LOG_RECORD: f64 = 12.0;
/// Chunks whose runs are finished but not yet written: the writer's queue and the one it
/// writes.
const QUEUED_CHUNKS: f64 = 3.0;

/// A sweep's estimated peak memory, by buffer.
#[derive(Debug, Clone)]
pub(crate) struct Estimate {
    /// What is estimated: "sweep" or "run".
    pub(crate) of: &'static str,
    /// (what, the spec key that makes it large, bytes).
    pub(crate) parts: Vec<(&'static str, &'static str, f64)>,
}

impl Estimate {
    pub(crate) fn total(&self) -> f64 {
        BASE + self.parts.iter().map(|p| p.2).sum::<f64>()
    }

    /// Fails with the largest buffers named when the total is beyond `cap` bytes (`source`
    /// says where the cap comes from).
    pub(crate) fn check(&self, cap: u64, source: &str) -> Result<()> {
        if self.total() <= cap as f64 {
            return Ok(());
        }
        let mut parts = self.parts.clone();
        parts.sort_by(|a, b| b.2.total_cmp(&a.2));
        let largest: Vec<String> =
            parts.iter().take(2).map(|(what, key, b)| format!("{what} {} ({key})", gb(*b))).collect();
        let key = parts.first().map_or("run", |p| p.1);
        let fix = match key {
            "body.nt" => "use fewer nodes (a sweep: or fewer threads, --threads)",
            "--trials" => "log fewer trials (--trials) or leave out --out",
            "run.snapshots" => {
                "take fewer snapshots (run.snapshots, run.snapshot_replicates) or fewer runs a chunk (run.chunk_runs)"
            }
            _ => "record the curve less often (run.curve_every) or run fewer runs a chunk (run.chunk_runs)",
        };
        Err(Error::config(
            key,
            format!(
                "the {} would hold about {} of memory at its peak ({}), beyond the cap of {} ({source}); {fix}, or raise --max-memory",
                self.of,
                gb(self.total()),
                largest.join(", "),
                gb(cap as f64)
            ),
        ))
    }
}

fn gb(bytes: f64) -> String {
    if bytes >= 1e9 { format!("{:.2} GB", bytes / 1e9) } else { format!("{:.0} MB", bytes / 1e6) }
}

/// The peak memory of sweep `s` run on `threads` threads: every buffer of [`Estimate`], with
/// the chunks in flight at their largest (the computing ones, one a thread, and the queued).
pub(crate) fn estimate(s: &Sweep, threads: usize) -> Estimate {
    let threads = threads.max(1) as f64;
    let cells = |p: &PointConfig| p.body.nt as f64 * p.body.no as f64;
    let mut bodies: Vec<&crate::body::BodySpec> = Vec::new();
    for p in &s.points {
        if !bodies.contains(&&p.body) {
            bodies.push(&p.body);
        }
    }
    let tables: f64 = bodies.iter().map(|b| b.nt as f64 * b.no as f64 * TABLE_PER_CELL).sum();
    let max_cells = s.points.iter().map(cells).fold(0.0, f64::max);
    let trials = s.points.iter().map(|p| p.plan.trials).max().unwrap_or(1);
    let chunk = ChunkPlan::new(s.runs(), trials, s.run.chunk_runs).chunk_runs as f64;
    let in_flight = (threads + QUEUED_CHUNKS).min(s.runs().max(1) as f64 / chunk).max(1.0);
    let run_points = |p: &PointConfig| CurveSchedule::new(s.run.curve_every, p.plan.trials).points() as f64;
    let max_points = s.points.iter().map(run_points).fold(0.0, f64::max);
    let mut snaps = s.run.snapshots.clone();
    snaps.sort_unstable();
    snaps.dedup();
    let snap_runs = chunk.min(s.points.len() as f64 * s.run.snapshot_replicates.min(s.replicates) as f64);
    let snapshot_weights = snap_runs * snaps.len() as f64 * max_cells;
    let adapting = s.points.iter().any(|p| p.learner.adapt != crate::learner::Adapt::None);
    let summary: f64 = s
        .points
        .iter()
        .map(|p| {
            let widths = if adapting { SUMMARY_WIDTHS_PER_RUN * s.replicates as f64 } else { 0.0 };
            run_points(p) * (SUMMARY_PER_TRIAL + widths)
        })
        .sum();
    let learners = threads * crate::run::runs_side_by_side() as f64;
    Estimate {
        of: "sweep",
        parts: vec![
            ("event tables", "body.nt", tables),
            ("learners", "body.nt", learners * max_cells * LEARNER_PER_CELL),
            ("curves in flight", "run.curve_every", chunk * max_points * (in_flight * CURVE_RECORD + CURVE_WRITE)),
            ("snapshots in flight", "run.snapshots", snapshot_weights * (in_flight * SNAPSHOT_RECORD + SNAPSHOT_WRITE)),
            ("curve summary", "run.curve_every", summary),
        ],
    }
}

/// The peak memory of one `crossanchor run` of an `nt` x `no` body: its event table, one
/// learner, its curve of `curve_points` and, when it writes the event log (`run --out`), a
/// record of each of its `trials` ([`LOG_RECORD`]).
pub(crate) fn estimate_run(nt: usize, no: usize, curve_points: u64, logged_trials: Option<u64>) -> Estimate {
    let cells = nt as f64 * no as f64;
    Estimate {
        of: "run",
        parts: vec![
            ("the event table", "body.nt", cells * TABLE_PER_CELL),
            ("the learner", "body.nt", cells * LEARNER_PER_CELL),
            ("the curve", "run.curve_every", curve_points as f64 * CURVE_RECORD),
            ("the event log", "--trials", logged_trials.map_or(0.0, |t| t as f64 * LOG_RECORD)),
        ],
    }
}

/// The cap `--max-memory` gives, or else 90% of the memory this machine has available (no cap
/// where that is unknown), with where it comes from.
pub(crate) fn cap(max_memory: Option<u64>) -> Option<(u64, &'static str)> {
    match max_memory {
        Some(b) => Some((b, "--max-memory")),
        None => {
            crate::machine::available().map(|m| ((m as f64 * 0.9) as u64, "90% of this machine's available memory"))
        }
    }
}
