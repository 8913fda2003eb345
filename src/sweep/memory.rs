//! The memory a sweep holds at its peak, estimated from its spec and thread count before it
//! starts, buffer by buffer (event tables, each thread's weights, the curves, snapshots and
//! bindings of the chunks in flight, the curve summary the merge builds), and checked against
//! `--max-memory`.
//! The per-item sizes are measured (see results/bench.md, "Memory"), not derived, except a
//! learner's weights, which [`crate::learner::weight_bytes`] counts as the learner lays them out.

use crate::body::BodySpec;
use crate::error::{Error, Result};
use crate::learner::LearnerParams;
use crate::plan::CurveSchedule;
use crate::spec::{PointConfig, Sweep};
use crate::store::plan::ChunkPlan;

/// What the process holds before any sweep buffer: the binary, the thread pools, polars.
const BASE: f64 = 48e6;
/// ... before any buffer of a `crossanchor run`: measured, 9.7 MB at the peak of a slide1d 10 x
/// 10 run (with or without `--out`), and an arm2d 4,096 run integrating its table holds 11 MB
/// beyond its buffers (its quadrature points).
const RUN_BASE: f64 = 24e6;
/// A body's event table and its sampler, a (t-node, o-node) cell: the probabilities (8 B) and
/// the sampler's buckets of the cells that can occur. (A run drops the probabilities once the
/// sampler is built, but the sampler alone can take as much: slide1d 4,096 x 4,096, whose touch
/// covers about 400 nodes, held 360 MB at its peak, 134 MB of it W and some 216 MB the sampler.)
const TABLE_PER_CELL: f64 = 16.0;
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
/// A run's binding trial of one true pair: its record in the run's outcome (32 B), and its row of
/// the chunk being written and merged. Measured (results/bench.md, "Memory"): a slide1d 1,000 x
/// 1,000 sweep of 8,000 short runs, 8 million binding rows, peaked 114 MB above its estimate
/// without them, about 22 B a row of the 5 chunks in flight; these constants bound it by 1.4x.
const BINDING_RECORD: f64 = 32.0;
const BINDING_WRITE: f64 = 32.0;
/// Chunks whose runs are finished but not yet written: the writer's queue and the one it
/// writes.
const QUEUED_CHUNKS: f64 = 3.0;

/// A sweep's estimated peak memory, by buffer.
#[derive(Debug, Clone)]
pub(crate) struct Estimate {
    /// What is estimated: "sweep" or "run".
    pub(crate) of: &'static str,
    /// What the process holds before any of the parts ([`BASE`], [`RUN_BASE`]).
    base: f64,
    /// (what, the spec key that makes it large, bytes).
    pub(crate) parts: Vec<(&'static str, &'static str, f64)>,
}

impl Estimate {
    pub(crate) fn total(&self) -> f64 {
        self.base + self.parts.iter().map(|p| p.2).sum::<f64>()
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
    let windowless: Vec<bool> = bodies.iter().map(|b| windowless(b)).collect();
    let weights = |p: &PointConfig| {
        let on_windowless =
            windowless[bodies.iter().position(|b| *b == &p.body).expect("every point's body is listed")];
        crate::learner::weight_bytes(p.body.nt, p.body.no, &p.learner, on_windowless)
    };
    let max_weights = s.points.iter().map(weights).fold(0.0, f64::max);
    // A thread keeps up to two finished learners whose matrices come from the heap, for its
    // next runs (`run::keep_spare`): beside the one it runs, of another point's size.
    let spare = |p: &&PointConfig| p.body.nt * p.body.no <= crate::run::SPARE_MAX_WEIGHTS;
    let max_spare = s.points.iter().filter(spare).map(weights).fold(0.0, f64::max);
    let max_cells = s.points.iter().map(cells).fold(0.0, f64::max);
    let trials = s.points.iter().map(|p| p.plan.trials).max().unwrap_or(1);
    let chunk = ChunkPlan::new(s.runs(), trials, s.run.chunk_runs).chunk_runs as f64;
    let in_flight = (threads + QUEUED_CHUNKS).min(s.runs().max(1) as f64 / chunk).max(1.0);
    let run_points = |p: &PointConfig| CurveSchedule::new(s.run.curve_every, p.plan.trials).points() as f64;
    let max_points = s.points.iter().map(run_points).fold(0.0, f64::max);
    // A run has a binding trial for each true pair: at most one for each node of the larger
    // layer on the built-in bodies (one-to-one, or one-to-many either way).
    let max_pairs = s.points.iter().map(|p| p.body.nt.max(p.body.no) as f64).fold(0.0, f64::max);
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
        base: BASE,
        parts: vec![
            ("event tables", "body.nt", tables),
            ("learners", "body.nt", learners * max_weights),
            ("spare learners", "body.nt", threads * 2.0 * max_spare),
            ("curves in flight", "run.curve_every", chunk * max_points * (in_flight * CURVE_RECORD + CURVE_WRITE)),
            ("snapshots in flight", "run.snapshots", snapshot_weights * (in_flight * SNAPSHOT_RECORD + SNAPSHOT_WRITE)),
            ("bindings in flight", "body.nt", chunk * max_pairs * (in_flight * BINDING_RECORD + BINDING_WRITE)),
            ("curve summary", "run.curve_every", summary),
        ],
    }
}

/// The peak memory of one `crossanchor run` of body `spec` with learner `p`: its event table
/// and sampler, one learner (stepping on the table's support unless `direct`) and its curve of
/// `curve_points` (the event log of `run --out` is written trial by trial, not held).
pub(crate) fn estimate_run(spec: &BodySpec, p: &LearnerParams, direct: bool, curve_points: u64) -> Estimate {
    let cells = spec.nt as f64 * spec.no as f64;
    let weights = crate::learner::weight_bytes(spec.nt, spec.no, p, !direct && windowless(spec));
    Estimate {
        of: "run",
        base: RUN_BASE,
        parts: vec![
            ("the event table", "body.nt", cells * TABLE_PER_CELL),
            ("the learner", "body.nt", weights),
            ("the curve", "run.curve_every", curve_points as f64 * CURVE_RECORD),
        ],
    }
}

/// Whether the support of `spec`'s table surely has no windows (a line spans more than a
/// window's lanes), so that a learner beyond 512 nodes a side steps on the block lists with one
/// copy of W (see [`crate::learner::weight_bytes`]). Judged only where that could be (the rows
/// it computes cost a few rows of the table, not nothing: the table may take minutes).
fn windowless(spec: &BodySpec) -> bool {
    crate::learner::lists_by_default(spec.nt, spec.no)
        && spec.build().is_ok_and(|b| b.a_line_spans_beyond(8 * crate::support::MAX_WINDOW_BLOCKS))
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::body::BodyKind;
    use crate::learner::{Init, Learner};
    use crate::sampler::TableSampler;

    fn arm(n: f64, sets: &[(&str, f64)]) -> BodySpec {
        let mut b = BodySpec::new(BodyKind::Arm2d);
        for (k, v) in [("nt", n), ("no", n), ("resolution", 4.0)].iter().chain(sets) {
            b.set(k, *v).unwrap();
        }
        b
    }

    fn params(init: Init) -> LearnerParams {
        LearnerParams { eta: 0.1, eta_t: 2.0, eta_o: 2.0, sigma_t: 0.5, sigma_o: 0.5, init, ..LearnerParams::default() }
    }

    /// The learner's weights as the estimate counts them cover what a learner on the body's own
    /// support really holds (one copy of W or two), and are that where it takes one copy.
    #[test]
    fn the_estimate_counts_the_copies_the_learner_keeps() {
        let slide = |sets: &[(&str, f64)]| {
            let mut b = BodySpec::new(BodyKind::Slide1d);
            for (k, v) in [("nt", 600.0), ("no", 600.0)].iter().chain(sets) {
                b.set(k, *v).unwrap();
            }
            b
        };
        // scale-1d's arm at 1,000 nodes: a touch covers a few nodes, and the windows fit.
        let small =
            [("effector_radius", 0.00015), ("link_thickness", 0.0001), ("link_depth", 0.0001), ("link_reach", 0.0003)];
        let cases = [
            ("arm2d 24 x 24", arm(576.0, &[]), params(Init::Zero), Some(1)),
            ("arm2d 24 x 24, random init", arm(576.0, &[]), params(Init::Uniform(0.01)), Some(2)),
            // Interference changes the table: its windows are not judged, and two copies counted.
            ("arm2d, interference", arm(576.0, &[("false_touch_rate", 0.01)]), params(Init::Zero), None),
            ("arm2d 20 x 20 (block masks)", arm(400.0, &[]), params(Init::Zero), Some(2)),
            // An arm far thinner than a node: its support may have windows, so two are counted.
            (
                "arm2d, a thin arm",
                arm(576.0, &[("link_radius", 0.0005), ("link_reach", 0.0)]),
                params(Init::Zero),
                None,
            ),
            ("slide1d 600", slide(&[]), params(Init::Zero), Some(1)),
            ("slide1d 600, a scaled arm (windows)", slide(&small), params(Init::Zero), Some(2)),
        ];
        for (name, spec, p, copies) in cases {
            let body = spec.build().unwrap();
            let (truth, table) = (body.truth(), body.table());
            let sampler = TableSampler::new(&table, &truth);
            let mut l = Learner::with_init(spec.nt, spec.no, p, &mut rand::rng());
            l.set_support(sampler.support().clone());
            let held = if l.has_one_copy() { 1.0 } else { 2.0 } * 8.0 * (spec.nt * spec.no) as f64;
            let run = estimate_run(&spec, &p, false, 1);
            let counted = run.parts.iter().find(|x| x.0 == "the learner").unwrap().2;
            assert!(counted >= held, "{name}: counted {counted} bytes, the learner holds {held}");
            let two = 2.0 * 8.0 * (spec.nt * spec.no) as f64;
            assert!(
                counted < 1.01 * held || counted < 1.01 * two && copies.is_none(),
                "{name}: counted {counted} bytes for {held}"
            );
            if let Some(c) = copies {
                assert_eq!(held, c as f64 * 8.0 * (spec.nt * spec.no) as f64, "{name}: copies of W");
            }
            let direct = estimate_run(&spec, &p, true, 1);
            assert!(direct.parts[1].2 >= 2.0 * 8.0 * (spec.nt * spec.no) as f64, "{name}: direct mode has no support");
        }
    }

    /// At a cap between the estimates of one and two copies of W on two threads, a sweep whose
    /// learners take one copy runs on both threads, where two copies would run on one.
    #[test]
    fn one_copy_lets_more_threads_fit_the_cap() {
        let text = |init: &str| {
            format!(
                "name = \"skin\"\nseed = 1\nreplicates = 4\n[body]\nkind = \"arm2d\"\nnt = 1024\nno = 1024\n[learner]\n\
                 eta = 0.1\neta_t = 2.0\neta_o = 2.0\nsigma = 0.5\ninit = \"{init}\"\n[run]\ntrials = 1000\n\
                 curve_every = 1000\nsnapshots = []\n"
            )
        };
        let sweep = |init: &str| {
            crate::spec::parse_with(&text(init), std::path::Path::new("skin.toml"), &[], &crate::spec::Limits::NONE)
                .unwrap()
        };
        let (one, two) = (sweep("zero"), sweep("uniform:0.01"));
        let (e1, e2) = (estimate(&one, 2).total(), estimate(&two, 2).total());
        let per_copy = 2.0 * crate::run::runs_side_by_side() as f64 * 8.0 * 1024.0 * 1024.0;
        assert!(e2 - e1 >= per_copy, "the second copy of each thread's learners: {e1} against {e2}");
        let limits = |cap: f64| crate::cli::LimitArgs {
            max_trials: u64::MAX,
            max_table_bytes: u64::MAX,
            max_quadrature: u64::MAX,
            max_memory: Some(cap as u64),
        };
        let cap = limits((e1 + e2) / 2.0);
        assert!(cap.threads_within_cap(&one, 2).is_none(), "one copy: both threads fit");
        assert_eq!(cap.threads_within_cap(&two, 2).map(|f| f.threads), Some(1), "two copies: one thread fits");
    }
}
