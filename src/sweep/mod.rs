//! The sweep engine: every (grid point x replicate) of a validated spec, run in parallel with
//! rayon in chunks; each finished chunk is written at once as Parquet parts, and the final
//! tables are merged from the parts (as each chunk is committed, when the sweep is not sharded).
//! Results depend only on the spec and each run's seed.

pub(crate) mod aggregate;
pub(crate) mod columns;
pub(crate) mod extend;
pub(crate) mod frames;
pub(crate) mod keys;
pub(crate) mod memory;
pub(crate) mod merge;
pub(crate) mod progress;
pub(crate) mod stop;

use crate::body::BodySpec;
use crate::error::{Error, Result};
use crate::run::{CurveObserver, Job, Observer, SnapshotObserver, run_group, runs_side_by_side};
use crate::sampler::{EventSource, TableSampler};
use crate::spec::Sweep;
use crate::store::layout::{self, FOLDER_LOCK, PARTS_DIR, SHARD_LOCKS};
use crate::store::manifest::{self, Manifest};
use crate::store::plan::{ChunkPlan, Shard};
use crate::store::seal::short_hash;
use crate::store::tables::final_tables_state;
use crate::store::{lock, parquet, parts, repair};
use frames::RunRecord;
use rayon::prelude::*;
use std::collections::HashMap;
use std::path::Path;
use std::sync::Arc;

/// How to run a sweep.
#[derive(Debug, Clone, Copy)]
pub struct Options {
    pub shard: Shard,
    pub resume: bool,
    /// Take over a folder whose sweep the given one grows (see [`extend`]); implies `resume`.
    pub extend: bool,
    /// Show a progress bar (on a terminal) or print a summary line.
    pub progress: bool,
}

/// What a call to [`run_sweep`] did.
#[derive(Debug, Clone)]
pub struct Summary {
    pub(crate) chunks_run: u64,
    pub(crate) chunks_total: u64,
    pub(crate) runs_run: u64,
    pub(crate) trials_run: u64,
    pub(crate) seconds: f64,
    pub(crate) merged: Option<merge::MergeSummary>,
    pub(crate) already_complete: bool,
}

/// The manifest sweep folder `dir` gets (its spec as `dir` records it, see [`Sweep::recorded`]).
pub(crate) fn manifest_for(sweep: &Sweep, dir: &Path) -> Manifest {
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
        spec: sweep.recorded(dir),
        overrides: sweep.overrides.clone(),
        sealed: true,
    }
}

/// Whether `dir` holds the merged tables of exactly this sweep, intact (see
/// [`final_tables_state`]).
pub(crate) fn is_complete(dir: &Path, sweep: &Sweep) -> bool {
    let want = manifest_for(sweep, dir);
    match Manifest::read(dir) {
        Ok(Some(m)) if m.same_sweep(&want) => final_tables_state(dir, &m).is_ok(),
        _ => false,
    }
}

/// Whether an entry of a sweep folder without a manifest is only a leftover of a start that was
/// killed (or of a lock): the lock files, temporaries, and a `parts/` with nothing finished.
fn is_leftover(e: &std::fs::DirEntry) -> bool {
    let name = e.file_name().to_string_lossy().into_owned();
    if name == FOLDER_LOCK || name == SHARD_LOCKS || layout::temp_pid(&name).is_some() {
        return true;
    }
    name == PARTS_DIR
        && std::fs::read_dir(e.path())
            .map(|rd| rd.flatten().all(|p| p.file_name().to_string_lossy().starts_with(".tmp-")))
            .unwrap_or(false)
}

/// Whether `dir` holds the sweep `want` describes; fails unless it is new, empty (but for the
/// leftovers of a killed start, see [`is_leftover`]), or holds it.
pub(crate) fn holds_sweep(dir: &Path, want: &Manifest) -> Result<bool> {
    if !dir.exists() {
        return Ok(false);
    }
    if !dir.is_dir() {
        return Err(Error::file(dir, "exists and is not a folder; choose another --out"));
    }
    match Manifest::read(dir)? {
        Some(m) if m.same_sweep(want) => Ok(true),
        Some(m) => {
            if let Some(e) = crate::body::tablebody::changed_between(&m.spec, &want.spec, dir) {
                return Err(e);
            }
            let why = if m.spec_hash != want.spec_hash {
                let keys = crate::spec::differences(&m.spec, &want.spec);
                format!("holds another sweep ({:?}, spec hash {}{keys})", m.name, short_hash(&m.spec_hash, 12))
            } else {
                format!("holds this sweep from engine {} with another chunk plan", m.engine_version)
            };
            if extend::check(dir, want).unwrap_or(false) {
                return Err(Error::file(
                    dir,
                    format!("{why}, which the given spec grows; add --extend to compute only the missing runs"),
                ));
            }
            Err(Error::file(dir, format!("{why}; choose another --out folder")))
        }
        None => {
            let rd = std::fs::read_dir(dir).map_err(|e| Error::file(dir, e))?;
            if let Some(e) = rd.flatten().find(|e| !is_leftover(e)) {
                return Err(Error::file(
                    dir,
                    format!(
                        "is not empty and holds no sweep (it has {:?}); choose a new or empty --out folder",
                        e.file_name()
                    ),
                ));
            }
            Ok(false)
        }
    }
}

/// Checks the output folder before any work (see [`holds_sweep`]) and starts it if new: the
/// manifest first, written atomically, then `parts/`, so that a kill at any moment leaves a
/// folder that is either empty of work or holds the manifest. An unfinished run of this sweep
/// needs `--resume` (unless sharded, where other shards fill it).
fn prepare(dir: &Path, want: &Manifest, opts: &Options) -> Result<()> {
    if !check_folder(dir, want, opts)? {
        let missing = std::fs::symlink_metadata(Manifest::path(dir)).is_err();
        let work =
            layout::final_tables().iter().any(|t| dir.join(t).exists()) || !layout::finished_chunks(dir).is_empty();
        if opts.resume && missing && work {
            eprintln!("note: {} was missing; wrote it again from the spec", Manifest::path(dir).display());
        }
        want.write(dir)?;
    } else if Manifest::read(dir).is_err() {
        want.write(dir)?;
        eprintln!("note: {} was damaged; rewrote it from the spec", Manifest::path(dir).display());
    }
    let parts = dir.join(PARTS_DIR);
    std::fs::create_dir_all(&parts).map_err(|e| Error::file(&parts, format!("cannot create: {e}")))?;
    crate::fsutil::check_inside(dir, &parts)
}

/// The read-only part of [`prepare`]: whether `dir` already holds this sweep, or why it cannot
/// take it. Checked once before the lock is taken (a refused command changes nothing) and
/// again under it.
fn check_folder(dir: &Path, want: &Manifest, opts: &Options) -> Result<bool> {
    if let Err(e) = Manifest::read(dir) {
        // A damaged manifest: `--resume` with the spec that made the folder rewrites it, unless
        // the folder shows another sweep's work.
        if !opts.resume {
            return Err(e);
        }
        if let Some(f) = repair::other_sweep_in(dir, &want.spec_hash) {
            return Err(Error::file(
                dir,
                format!(
                    "its manifest is damaged and {} belongs to another sweep than spec hash {}; give the spec that made the folder, or choose another --out",
                    f.display(),
                    short_hash(&want.spec_hash, 12)
                ),
            ));
        }
        return Ok(true);
    }
    // A missing manifest: `--resume` writes it again where the folder holds this sweep's work
    // only (returning `false`, so that `prepare` writes it).
    if opts.resume
        && dir.is_dir()
        && std::fs::symlink_metadata(Manifest::path(dir)).is_err()
        && repair::only_this_sweep_in(dir, &want.spec_hash)
    {
        return Ok(false);
    }
    if holds_sweep(dir, want)? {
        let sharded = opts.shard.count > 1;
        if !opts.resume && !sharded && !layout::finished_chunks(dir).is_empty() {
            let why = match final_tables_state(dir, want) {
                Err((p, why)) if finished(dir, &want.plan) == want.plan.chunks => {
                    format!("holds this sweep with a damaged final table ({}: {why})", p.display())
                }
                _ => "holds an unfinished run of this sweep".to_string(),
            };
            return Err(Error::file(dir, format!("{why}; pass --resume to continue it")));
        }
        return Ok(true);
    }
    Ok(false)
}

/// The finished chunks of `dir` that belong to `plan`.
pub(crate) fn finished(dir: &Path, plan: &ChunkPlan) -> u64 {
    layout::finished_chunks(dir).into_iter().filter(|&c| c < plan.chunks).count() as u64
}

/// Takes the lock a run of `shard` needs in `dir` (created if missing): the folder's, or when
/// sharded the shard's own.
fn lock_for(dir: &Path, shard: Shard) -> Result<lock::Lock> {
    if dir.exists() && !dir.is_dir() {
        return Err(Error::file(dir, "exists and is not a folder; choose another --out"));
    }
    std::fs::create_dir_all(dir).map_err(|e| Error::file(dir, format!("cannot create: {e}")))?;
    let scope = if shard.count > 1 {
        lock::Scope::Shard { index: shard.index, count: shard.count }
    } else {
        lock::Scope::Folder
    };
    lock::acquire(dir, scope)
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
    run_sweep_until(sweep, dir, opts, &stop::StopFlag::never())
}

/// [`run_sweep`], which stops taking chunks once `stop` is set: the chunks in flight are
/// finished and sealed, and it fails with [`Error::Stopped`].
///
/// It holds the folder's lock (a shard: its own) throughout, removes the temporaries of dead
/// processes, and moves damaged or stray chunk folders aside to compute them again.
pub(crate) fn run_sweep_until(sweep: &Sweep, dir: &Path, opts: Options, stop: &stop::StopFlag) -> Result<Summary> {
    parquet::warm_up_in_background();
    let want = manifest_for(sweep, dir);
    let mut opts = opts;
    if opts.extend {
        extend_folder(dir, &want)?;
        opts.resume = true;
    }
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
    check_folder(dir, &want, &opts)?;
    let _lock = lock_for(dir, opts.shard)?;
    let whole = opts.shard.count == 1;
    if whole {
        repair::remove_dead_temporaries(dir);
    }
    prepare(dir, &want, &opts)?;
    repair::set_aside_damaged(dir, &want, opts.shard, whole)?;
    let plan = want.plan;
    if opts.shard.count > 1 {
        layout::record_split(dir, opts.shard.count)?;
    }
    let done: std::collections::HashSet<u64> = layout::finished_chunks(dir).into_iter().collect();
    let todo: Vec<u64> = (0..plan.chunks).filter(|&c| opts.shard.owns(c) && !done.contains(&c)).collect();
    let keys: Vec<BodyKey> = sweep.points.iter().map(|p| BodyKey::of(&p.body)).collect();
    let sources = event_sources(sweep, dir, &plan, &todo, &keys)?;
    // An extended folder carries the runs it already has into the chunks of the larger plan.
    let carry = extend::Carry::open(dir, sweep)?;
    let computed = |r: &u64| !carry.as_ref().is_some_and(|k| k.has(*r, sweep.replicates));
    let total_runs: u64 = todo.iter().map(|&c| plan.range(c).filter(computed).count() as u64).sum();
    let bar = progress::Progress::new(total_runs, opts.progress);
    let start = std::time::Instant::now();
    // An unsharded sweep merges its chunks while the runs go on: those already on disk first.
    let merger = if whole { Some(Merging::new(dir, done.iter().copied())?) } else { None };
    // From here the chunks check `stop` often: a first signal lets those in flight be sealed.
    let checking = stop.checking();
    let source = |point| &sources[&keys[point as usize]];
    let (trials, merger) = run_chunks(sweep, dir, &plan, &todo, &source, carry.as_ref(), &bar, stop, merger)?;
    drop(checking);
    let seconds = start.elapsed().as_secs_f64();
    bar.finish(seconds);
    if let Some(signal) = stop.signal() {
        return Err(Error::Stopped { signal, resume: resume_command(dir, opts.shard) });
    }
    let complete = finished(dir, &plan) == plan.chunks;
    let merged = match merger {
        Some(m) if complete => Some(m.finish(dir)?),
        _ => None, // a dropped merger removes its temporary files
    };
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

/// Takes folder `dir` over for the sweep `want` grows, if it holds a smaller one (see
/// [`extend::take_over`]): checked before the folder's lock is taken (a refused extension changes
/// nothing) and again under it.
pub(crate) fn extend_folder(dir: &Path, want: &Manifest) -> Result<()> {
    if extend::check(dir, want)? {
        let _lock = lock_for(dir, Shard::ALL)?;
        if extend::check(dir, want)? {
            extend::take_over(dir, want)?;
        }
    }
    Ok(())
}

/// The chunks of `plan` not yet finished in `dir`.
pub(crate) fn missing_chunks(dir: &Path, plan: &ChunkPlan) -> Vec<u64> {
    let done: std::collections::HashSet<u64> = layout::finished_chunks(dir).into_iter().collect();
    (0..plan.chunks).filter(|c| !done.contains(c)).collect()
}

/// Writes the chunks of extended folder `dir` whose runs are all carried (none to compute), under
/// the folder's lock, so that a job scheduler is left only the chunks with runs to compute.
/// Returns how many it wrote.
pub(crate) fn carry_whole_chunks(sweep: &Sweep, dir: &Path) -> Result<u64> {
    let want = manifest_for(sweep, dir);
    let _lock = lock_for(dir, Shard::ALL)?;
    let Some(carry) = extend::Carry::open(dir, sweep)? else { return Ok(0) };
    let plan = want.plan;
    let todo: Vec<u64> = missing_chunks(dir, &plan)
        .into_iter()
        .filter(|&c| plan.range(c).all(|r| carry.has(r, sweep.replicates)))
        .collect();
    let none = |_| -> &(Arc<EventSource>, crate::body::Truth) { unreachable!("a carried chunk computes no run") };
    let bar = progress::Progress::new(0, false);
    run_chunks(sweep, dir, &plan, &todo, &none, Some(&carry), &bar, &stop::StopFlag::never(), None)?;
    Ok(todo.len() as u64)
}

/// The command that continues the sweep in `dir` (of `shard`) with the spec the folder recorded,
/// shell-quoted: `crossanchor sweep --resume DIR [--shard K/N]`.
pub(crate) fn resume_command(dir: &Path, shard: Shard) -> String {
    let mut c = format!("crossanchor sweep --resume {}", crate::slurm::sh(dir));
    if shard.count > 1 {
        c.push_str(&format!(" --shard {shard}"));
    }
    c
}

/// `crossanchor merge`: [`merge::merge_with`] under the folder's lock, after removing the
/// temporaries of dead processes.
pub(crate) fn merge_locked(dir: &Path, hint: merge::RerunHint) -> Result<merge::MergeSummary> {
    if !Manifest::path(dir).exists() {
        return merge::merge_with(dir, hint); // its error: not a sweep folder
    }
    // Missing or damaged chunks are refused before the lock is taken, changing nothing.
    if let Some(m) = Manifest::read(dir)? {
        merge::check_parts(dir, &m, hint)?;
    }
    let _lock = lock::acquire(dir, lock::Scope::Folder)?;
    repair::remove_dead_temporaries(dir);
    merge::merge_with(dir, hint)
}

/// The merge of an unsharded sweep while its chunks are committed: [`merge::Merger`] takes
/// chunks strictly in chunk order, so the indices of committed chunks wait here until every
/// earlier chunk is merged.
struct Merging {
    merger: merge::Merger,
    waiting: std::collections::BTreeSet<u64>,
}

impl Merging {
    /// Starts the merge of `dir`, whose chunks `present` are already on disk.
    fn new(dir: &Path, present: impl IntoIterator<Item = u64>) -> Result<Self> {
        Ok(Merging { merger: merge::Merger::new(dir)?, waiting: present.into_iter().collect() })
    }

    /// Takes committed chunk `c` (if any) and merges every chunk now next in order.
    fn take(&mut self, c: Option<u64>) -> Result<()> {
        self.waiting.extend(c);
        while self.waiting.remove(&self.merger.next()) {
            self.merger.push(self.merger.next())?;
        }
        Ok(())
    }

    /// Merges what still waits, then seals and places the final tables.
    fn finish(mut self, dir: &Path) -> Result<merge::MergeSummary> {
        self.take(None)?;
        if let Some(c) = self.waiting.first() {
            return Err(Error::file(dir, format!("chunk {c} committed but not merged; rerun with --resume")));
        }
        self.merger.finish()
    }
}

/// Lowers the calling thread's scheduling priority, so that the merger yields the cores to the
/// runs and takes what they leave (best effort: a refusal changes nothing else). Linux only
/// (the `libc` dependency is); elsewhere the thread keeps its priority.
#[cfg(target_os = "linux")]
fn lower_priority() {
    // SAFETY: plain system calls on the calling thread's own id; no memory is shared.
    unsafe {
        let tid = libc::syscall(libc::SYS_gettid) as libc::id_t;
        let _ = libc::setpriority(libc::PRIO_PROCESS, tid, 10);
    }
}

#[cfg(not(target_os = "linux"))]
fn lower_priority() {}

/// Runs the chunks `todo` and writes each as its parts; returns the trials simulated and
/// `merging`, which has merged every chunk committed in order. `source` gives a point's event
/// source and truth.
///
/// Rayon computes the chunks; one writer thread, outside rayon's pool, turns each finished
/// chunk into Parquet parts as soon as it arrives (polars' own thread pool must not be entered
/// from a rayon worker, which would nest chunk jobs on that worker's stack). The bounded channel
/// keeps at most a few finished chunks in memory. A third thread makes each written chunk
/// durable and moves it into place (fsync takes most of a chunk's writing time, and would hold
/// up the writer and so the runs). Once `stop` is set no chunk is started; those in flight are
/// written and sealed. With `merging`, a fourth thread merges each committed chunk as soon as
/// all earlier chunks are merged, so that after the last one only the sealing remains.
#[allow(clippy::too_many_arguments)]
fn run_chunks<'s>(
    sweep: &Sweep,
    dir: &Path,
    plan: &ChunkPlan,
    todo: &[u64],
    source: &SourceOf<'s>,
    carry: Option<&extend::Carry>,
    bar: &progress::Progress,
    stop: &stop::StopFlag,
    merging: Option<Merging>,
) -> Result<(u64, Option<Merging>)> {
    let params = columns::param_columns(sweep);
    // Unbounded: only chunk indices, and the syncer must never wait for the merger.
    let (merge_tx, merge_rx) = std::sync::mpsc::channel::<u64>();
    let (tx, rx) = std::sync::mpsc::sync_channel::<(u64, Vec<RunRecord>)>(2);
    // Bounded too: at most a few written chunks wait for their fsync (a kill loses only those).
    let (sync_tx, sync_rx) = std::sync::mpsc::sync_channel::<(u64, parts::WrittenChunk)>(2);
    std::thread::scope(|scope| -> Result<(u64, Option<Merging>)> {
        let merger = scope.spawn(move || -> Result<Option<Merging>> {
            let Some(mut merging) = merging else { return Ok(None) };
            lower_priority();
            merging.take(None)?;
            for c in merge_rx {
                merging.take(Some(c))?;
            }
            Ok(Some(merging))
        });
        let syncer = scope.spawn(move || -> Result<()> {
            for (c, written) in sync_rx {
                written.commit()?;
                // A closed channel means the merger stopped on an error, which it reports; the
                // chunks stay committed for a resume.
                let _ = merge_tx.send(c);
            }
            Ok(())
        });
        let writer = scope.spawn(move || -> Result<u64> {
            let mut trials = 0;
            for (c, records) in rx {
                trials += records.iter().map(|r| r.outcome.trials).sum::<u64>();
                let frames = frames::chunk_frames(&records, &params, &sweep.points)
                    .map_err(|e| Error::polars("building chunk tables", e))?;
                let frames = match carry {
                    Some(k) => k.complete(plan.range(c), sweep, frames)?,
                    None => frames,
                };
                let written = parts::write_chunk_files(dir, c, &sweep.hash, frames)?;
                // A closed channel means the syncer stopped on an error, which it reports.
                if sync_tx.send((c, written)).is_err() {
                    break;
                }
            }
            Ok(trials)
        });
        let computed = todo.par_iter().try_for_each_with(tx, |tx, &c| -> Result<()> {
            if stop.signal().is_some() {
                return Ok(()); // asked to stop: take no more chunks
            }
            let records = run_chunk(sweep, plan, c, carry, source, bar);
            // A closed channel means the writer stopped on an error, which it reports.
            tx.send((c, records)).map_err(|_| Error::file(dir, "the part writer stopped"))
        });
        let written = writer.join().unwrap_or_else(|p| std::panic::resume_unwind(p));
        let synced = syncer.join().unwrap_or_else(|p| std::panic::resume_unwind(p));
        let merged = merger.join().unwrap_or_else(|p| std::panic::resume_unwind(p));
        // The writer's and the syncer's own errors explain a stop better than a closed channel.
        synced?;
        let trials = written?;
        computed?;
        Ok((trials, merged?))
    })
}

/// The runs of chunk `c` (but those `carry` has), in pairs where they pay (`run_pair`: two runs' steps overlap in the
/// processor; see [`runs_side_by_side`]), else one by one; each run's result is the same as alone.
fn run_chunk<'s>(
    sweep: &Sweep,
    plan: &ChunkPlan,
    c: u64,
    carry: Option<&extend::Carry>,
    source: &SourceOf<'s>,
    bar: &progress::Progress,
) -> Vec<RunRecord> {
    let ids: Vec<u64> = plan.range(c).filter(|&r| !carry.is_some_and(|k| k.has(r, sweep.replicates))).collect();
    ids.par_chunks(runs_side_by_side())
        .flat_map_iter(|group| {
            let mut runs: Vec<Pending> = group.iter().map(|&r| Pending::new(sweep, r)).collect();
            let keys: Vec<(u64, u64)> = runs.iter().map(|p| (p.point, p.seed)).collect();
            let mut observers: Vec<[&mut dyn Observer; 2]> = runs.iter_mut().map(Pending::observers).collect();
            let jobs = keys.into_iter().zip(&mut observers).map(|((point, seed), o)| {
                let cfg = &sweep.points[point as usize];
                let (source, truth) = source(point);
                let layers = cfg.body.layers().grids(cfg.body.nt, cfg.body.no);
                Job { source, truth, layers, params: cfg.learner, plan: &cfg.plan, seed, observers: &mut o[..] }
            });
            let outcomes = run_group(jobs.collect());
            drop(observers);
            runs.into_iter().zip(outcomes).map(|(p, outcome)| {
                bar.run_done(outcome.trials);
                p.record(outcome)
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
            seed: sweep.seed_of(point, replicate),
            curve: CurveObserver::new(sweep.run.curve_every, cfg.plan.trials),
            snap: SnapshotObserver::new(snaps),
        }
    }

    fn observers(&mut self) -> [&mut dyn Observer; 2] {
        [&mut self.curve, &mut self.snap]
    }

    fn record(self, outcome: crate::run::Outcome) -> RunRecord {
        RunRecord {
            point: self.point as u32,
            replicate: self.replicate as u32,
            seed: self.seed,
            outcome,
            curve: self.curve.points,
            snapshots: self.snap.snapshots,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// slide1d 10x10, 2 grid points x 3 replicates, one run a chunk.
    const SPEC: &str = r#"name = "overlap"
seed = 11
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
trials = 1000
curve_every = 100
snapshots = [0, 500]
snapshot_replicates = 1
chunk_runs = 1

[grid]
"learner.sigma" = [0.5, 1.0]
"#;

    fn tables(dir: &Path) -> Vec<Vec<u8>> {
        layout::final_tables().iter().map(|t| std::fs::read(dir.join(t)).unwrap()).collect()
    }

    /// The merger takes chunks committed in any order, merges them in chunk order, and gives the
    /// same bytes as the sweep's own overlapped merge and as `crossanchor merge`.
    #[test]
    fn chunks_committed_out_of_order_merge_to_the_same_tables() {
        let sweep = crate::spec::parse_with(SPEC, Path::new("overlap.toml"), &[], &crate::spec::Limits::NONE).unwrap();
        let d = tempfile::tempdir().unwrap();
        let opts = Options { shard: Shard { index: 0, count: 1 }, resume: false, extend: false, progress: false };
        let s = run_sweep(&sweep, d.path(), opts).unwrap();
        assert_eq!(s.merged.unwrap().runs, 6);
        let chunks = manifest_for(&sweep, Path::new(".")).plan.chunks;
        assert!(chunks >= 3, "the test needs several chunks, not {chunks}");
        let swept = tables(d.path());

        let mut m = Merging::new(d.path(), []).unwrap();
        for c in (1..chunks).rev() {
            m.take(Some(c)).unwrap();
            assert_eq!(m.merger.next(), 0, "chunk {c} merged before chunk 0");
        }
        m.take(Some(0)).unwrap();
        assert_eq!(m.merger.next(), chunks);
        m.finish(d.path()).unwrap();
        assert!(swept == tables(d.path()), "out-of-order commits changed the merged tables");

        merge::merge_with(d.path(), &merge::no_hint).unwrap();
        assert!(swept == tables(d.path()), "`crossanchor merge` differs from the overlapped merge");
        let left: Vec<_> = std::fs::read_dir(d.path())
            .unwrap()
            .flatten()
            .filter(|e| e.file_name().to_string_lossy().contains(".tmp"))
            .collect();
        assert!(left.is_empty(), "temporaries left: {left:?}");
    }

    /// A merger dropped unfinished (a stop, an error) places nothing and leaves no temporary.
    #[test]
    fn an_unfinished_merge_places_nothing() {
        let sweep = crate::spec::parse_with(SPEC, Path::new("overlap.toml"), &[], &crate::spec::Limits::NONE).unwrap();
        let d = tempfile::tempdir().unwrap();
        let opts = Options { shard: Shard { index: 0, count: 1 }, resume: false, extend: false, progress: false };
        run_sweep(&sweep, d.path(), opts).unwrap();
        for t in layout::final_tables() {
            std::fs::remove_file(d.path().join(t)).unwrap();
        }
        let mut m = Merging::new(d.path(), [0, 1]).unwrap();
        m.take(None).unwrap();
        assert_eq!(m.merger.next(), 2);
        drop(m);
        let names: Vec<String> = std::fs::read_dir(d.path())
            .unwrap()
            .flatten()
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .collect();
        assert!(!names.iter().any(|n| n.ends_with(".parquet") || n.contains(".tmp")), "left: {names:?}");
    }
}
