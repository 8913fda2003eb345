//! The sweep engine: every (grid point x replicate) of a validated spec, run in parallel with
//! rayon in chunks; each finished chunk is written at once as Parquet parts, and the final
//! tables are merged from the parts. Results depend only on the spec and each run's seed.

pub mod aggregate;
pub mod columns;
pub mod integrity;
pub mod lock;
pub mod manifest;
pub mod merge;
pub mod parts;
pub mod plan;
pub mod progress;
pub mod stop;

use crate::body::BodySpec;
use crate::error::{Error, Result};
use crate::run::{CurveObserver, Job, Observer, SnapshotObserver, run_job, run_pair, run_seed};
use crate::sampler::{EventSource, TableSampler};
use crate::spec::Sweep;
use crate::tableio::short_hash;
use manifest::Manifest;
use parts::RunRecord;
use plan::{ChunkPlan, Shard};
use rayon::prelude::*;
use std::collections::HashMap;
use std::path::Path;
use std::sync::Arc;

/// How to run a sweep.
#[derive(Debug, Clone, Copy)]
pub struct Options {
    pub shard: Shard,
    pub resume: bool,
    /// Show a progress bar (on a terminal) or print a summary line.
    pub progress: bool,
}

/// What a call to [`run_sweep`] did.
#[derive(Debug, Clone)]
pub struct Summary {
    pub chunks_run: u64,
    pub chunks_total: u64,
    pub runs_run: u64,
    pub trials_run: u64,
    pub seconds: f64,
    pub merged: Option<merge::MergeSummary>,
    pub already_complete: bool,
}

/// The manifest a sweep folder gets.
pub fn manifest_for(sweep: &Sweep) -> Manifest {
    Manifest {
        name: sweep.name.clone(),
        description: sweep.description.clone(),
        spec_hash: sweep.hash.clone(),
        engine_version: manifest::ENGINE_VERSION.into(),
        git_commit: manifest::git_commit().into(),
        body: sweep.body,
        points: sweep.points.len() as u64,
        replicates: sweep.replicates,
        axes: sweep.axis_paths(),
        scales: sweep.dims.iter().flat_map(|d| d.axes().iter().map(|a| a.scale)).collect(),
        plan: ChunkPlan::new(
            sweep.runs(),
            sweep.points.iter().map(|p| p.plan.trials).max().unwrap_or(1),
            sweep.run.chunk_runs,
        ),
        spec: sweep.canonical.clone(),
    }
}

/// Whether `dir` holds the merged tables of exactly this sweep.
pub fn is_complete(dir: &Path, sweep: &Sweep) -> bool {
    let want = manifest_for(sweep);
    match Manifest::read(dir) {
        Ok(Some(m)) if m.same_sweep(&want) => crate::schema::PART_TABLES
            .iter()
            .chain(&[crate::schema::POINTS, crate::schema::CURVE_SUMMARY])
            .all(|t| dir.join(crate::schema::table_file(t)).exists()),
        _ => false,
    }
}

/// Whether `dir` holds the sweep `want` describes; fails unless it is new, empty, or holds it.
pub fn holds_sweep(dir: &Path, want: &Manifest) -> Result<bool> {
    if !dir.exists() {
        return Ok(false);
    }
    if !dir.is_dir() {
        return Err(Error::file(dir, "exists and is not a folder; choose another --out"));
    }
    match Manifest::read(dir)? {
        Some(m) if m.same_sweep(want) => Ok(true),
        Some(m) => {
            let why = if m.spec_hash != want.spec_hash {
                format!("holds another sweep ({:?}, spec hash {})", m.name, short_hash(&m.spec_hash, 12))
            } else {
                format!("holds this sweep from engine {} with another chunk plan", m.engine_version)
            };
            Err(Error::file(dir, format!("{why}; choose another --out folder")))
        }
        None => {
            if std::fs::read_dir(dir).map_err(|e| Error::file(dir, e))?.next().is_some() {
                return Err(Error::file(dir, "is not empty and holds no sweep; choose a new or empty --out folder"));
            }
            Ok(false)
        }
    }
}

/// Checks the output folder before any work (see [`holds_sweep`]) and starts it if new: an
/// unfinished run of this sweep needs `--resume` (unless sharded, where other shards fill it).
fn prepare(dir: &Path, want: &Manifest, opts: &Options) -> Result<()> {
    if holds_sweep(dir, want)? {
        let sharded = opts.shard.count > 1;
        if !opts.resume && !sharded && !merge::finished_chunks(dir).is_empty() {
            return Err(Error::file(dir, "holds an unfinished run of this sweep; pass --resume to continue it"));
        }
        return Ok(());
    }
    std::fs::create_dir_all(dir.join(crate::schema::PARTS_DIR))
        .map_err(|e| Error::file(dir, format!("cannot create: {e}")))?;
    want.write(dir)
}

/// What a body's event table and truth depend on: its kind, node counts and parameter values
/// (by their bits), so that points of equal bodies share one compiled source.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
struct BodyKey {
    kind: &'static str,
    nodes: (usize, usize),
    params: Vec<u64>,
}

impl BodyKey {
    fn of(b: &BodySpec) -> Self {
        BodyKey {
            kind: b.kind.name(),
            nodes: (b.nt, b.no),
            params: b.params.iter().map(|(_, v)| v.to_bits()).collect(),
        }
    }
}

/// The event source and truth of each distinct body, by [`BodyKey`].
type Sources<'k> = HashMap<&'k BodyKey, (Arc<EventSource>, crate::body::Truth)>;

/// A point's event source and truth.
type SourceOf<'s> = dyn Fn(u64) -> &'s (Arc<EventSource>, crate::body::Truth) + Sync + 's;

/// Compiles the event tables and truths of the bodies that `todo`'s chunks need, once per
/// distinct body, through the table cache (`dir`'s and the user's); `keys` are the points' bodies.
fn event_sources<'k>(
    sweep: &Sweep,
    dir: &Path,
    plan: &ChunkPlan,
    todo: &[u64],
    keys: &'k [BodyKey],
) -> Result<Sources<'k>> {
    let mut sources: Sources = HashMap::new();
    let points = todo.iter().flat_map(|&c| {
        let r = plan.range(c);
        r.start / sweep.replicates..=(r.end - 1) / sweep.replicates
    });
    for p in points {
        if let std::collections::hash_map::Entry::Vacant(e) = sources.entry(&keys[p as usize]) {
            let spec = &sweep.points[p as usize].body;
            let body = spec.build()?;
            let table = crate::body::cache::table(spec, &body, Some(dir));
            let truth = body.truth();
            e.insert((Arc::new(EventSource::Table(TableSampler::new(&table, &truth))), truth));
        }
    }
    Ok(sources)
}

/// Runs the missing chunks of `opts.shard` into `dir`, then merges when the sweep is complete
/// and not sharded.
pub fn run_sweep(sweep: &Sweep, dir: &Path, opts: Options) -> Result<Summary> {
    let want = manifest_for(sweep);
    if is_complete(dir, sweep) && !opts.resume {
        return Ok(Summary {
            chunks_run: 0,
            chunks_total: want.plan.chunks,
            runs_run: 0,
            trials_run: 0,
            seconds: 0.0,
            merged: None,
            already_complete: true,
        });
    }
    prepare(dir, &want, &opts)?;
    let plan = want.plan;
    if opts.shard.count > 1 {
        merge::record_split(dir, opts.shard.count)?;
    }
    let done: std::collections::HashSet<u64> = merge::finished_chunks(dir).into_iter().collect();
    let todo: Vec<u64> = (0..plan.chunks).filter(|&c| opts.shard.owns(c) && !done.contains(&c)).collect();
    let keys: Vec<BodyKey> = sweep.points.iter().map(|p| BodyKey::of(&p.body)).collect();
    let sources = event_sources(sweep, dir, &plan, &todo, &keys)?;
    let total_runs: u64 = todo.iter().map(|&c| plan.range(c).count() as u64).sum();
    let bar = progress::Progress::new(total_runs, opts.progress);
    let start = std::time::Instant::now();
    let trials = run_chunks(sweep, dir, &plan, &todo, &|point| &sources[&keys[point as usize]], &bar)?;
    let seconds = start.elapsed().as_secs_f64();
    bar.finish(seconds);
    let complete = merge::finished_chunks(dir).len() as u64 == plan.chunks;
    let merged = if complete && opts.shard.count == 1 { Some(merge::merge(dir)?) } else { None };
    Ok(Summary {
        chunks_run: todo.len() as u64,
        chunks_total: plan.chunks,
        runs_run: total_runs,
        trials_run: trials,
        seconds,
        merged,
        already_complete: false,
    })
}

/// Runs the chunks `todo` and writes each as its parts; returns the trials simulated. `source`
/// gives a point's event source and truth.
///
/// Rayon computes the chunks; one writer thread, outside rayon's pool, turns each finished
/// chunk into Parquet parts as soon as it arrives (polars' own thread pool must not be entered
/// from a rayon worker, which would nest chunk jobs on that worker's stack). The bounded channel
/// keeps at most a few finished chunks in memory. A third thread makes each written chunk
/// durable and moves it into place (fsync takes most of a chunk's writing time, and would hold
/// up the writer and so the runs).
fn run_chunks<'s>(
    sweep: &Sweep,
    dir: &Path,
    plan: &ChunkPlan,
    todo: &[u64],
    source: &SourceOf<'s>,
    bar: &progress::Progress,
) -> Result<u64> {
    let params = columns::param_columns(sweep);
    let (tx, rx) = std::sync::mpsc::sync_channel::<(u64, Vec<RunRecord>)>(2);
    let (sync_tx, sync_rx) = std::sync::mpsc::channel::<parts::WrittenChunk>();
    std::thread::scope(|scope| -> Result<u64> {
        let syncer =
            scope.spawn(move || -> Result<()> { sync_rx.into_iter().try_for_each(parts::WrittenChunk::commit) });
        let writer = scope.spawn(move || -> Result<u64> {
            let mut trials = 0;
            for (c, records) in rx {
                trials += records.iter().map(|r| r.outcome.trials).sum::<u64>();
                let frames = parts::chunk_frames(&records, &params, &sweep.points)
                    .map_err(|e| Error::polars("building chunk tables", e))?;
                let written = parts::write_chunk_files(dir, c, &sweep.hash, frames)?;
                // A closed channel means the syncer stopped on an error, which it reports.
                if sync_tx.send(written).is_err() {
                    break;
                }
            }
            Ok(trials)
        });
        let computed = todo.par_iter().try_for_each_with(tx, |tx, &c| -> Result<()> {
            let records = run_chunk(sweep, plan, c, source, bar);
            // A closed channel means the writer stopped on an error, which it reports.
            tx.send((c, records)).map_err(|_| Error::file(dir, "the part writer stopped"))
        });
        let written = writer.join().unwrap_or_else(|p| std::panic::resume_unwind(p));
        let synced = syncer.join().unwrap_or_else(|p| std::panic::resume_unwind(p));
        // The writer's and the syncer's own errors explain a stop better than a closed channel.
        synced?;
        let trials = written?;
        computed.map(|()| trials)
    })
}

/// The runs of chunk `c`, in pairs (`run_pair`: two runs' steps overlap in the processor); each
/// run's result is the same as alone.
fn run_chunk<'s>(
    sweep: &Sweep,
    plan: &ChunkPlan,
    c: u64,
    source: &SourceOf<'s>,
    bar: &progress::Progress,
) -> Vec<RunRecord> {
    let ids: Vec<u64> = plan.range(c).collect();
    ids.par_chunks(2)
        .flat_map_iter(|pair| {
            let mut runs: Vec<Pending> = pair.iter().map(|&r| Pending::new(sweep, r)).collect();
            let job = |(point, seed): (u64, u64), observers| {
                let cfg = &sweep.points[point as usize];
                let (source, truth) = source(point);
                Job { source, truth, params: cfg.learner, plan: &cfg.plan, seed, observers }
            };
            let outcomes = match runs.as_mut_slice() {
                [a, b] => {
                    let (ka, kb) = ((a.point, a.seed), (b.point, b.seed));
                    let (mut oa, mut ob) = (a.observers(), b.observers());
                    let (x, y) = run_pair(job(ka, &mut oa[..]), job(kb, &mut ob[..]));
                    vec![x, y]
                }
                [a] => {
                    let ka = (a.point, a.seed);
                    let mut oa = a.observers();
                    vec![run_job(job(ka, &mut oa[..]))]
                }
                _ => unreachable!("chunks of two"),
            };
            runs.into_iter().zip(outcomes).map(|(p, outcome)| {
                bar.run_done(outcome.trials);
                p.record(sweep, outcome)
            })
        })
        .collect()
}

/// A run of a sweep before it runs: its place, seed and observers.
struct Pending {
    point: u64,
    replicate: u64,
    seed: u64,
    curve: CurveObserver,
    snap: SnapshotObserver,
}

impl Pending {
    fn new(sweep: &Sweep, r: u64) -> Self {
        let (point, replicate) = (r / sweep.replicates, r % sweep.replicates);
        let cfg = &sweep.points[point as usize];
        let snaps = if replicate < sweep.run.snapshot_replicates { sweep.run.snapshots.clone() } else { Vec::new() };
        Pending {
            point,
            replicate,
            seed: run_seed(sweep.seed, point, replicate),
            curve: CurveObserver::new(sweep.run.curve_every, cfg.plan.trials),
            snap: SnapshotObserver::new(snaps),
        }
    }

    fn observers(&mut self) -> [&mut dyn Observer; 2] {
        [&mut self.curve, &mut self.snap]
    }

    fn record(self, sweep: &Sweep, outcome: crate::run::Outcome) -> RunRecord {
        RunRecord {
            point: self.point as u32,
            replicate: self.replicate as u32,
            seed: self.seed,
            rule: sweep.points[self.point as usize].learner.rule.name(),
            outcome,
            curve: self.curve.points,
            snapshots: self.snap.snapshots,
        }
    }
}
