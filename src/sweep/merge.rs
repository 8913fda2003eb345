//! `merge`: checks that every chunk of the plan is present exactly once, belongs to this spec
//! and matches its seal (every part's SHA-256), checks every part's rows against the chunk's
//! runs (see [`super::keys`]), concatenates the parts into the final per-run tables, aggregates
//! `points` and `curve_summary` (see [`super::aggregate`]) in the same pass, and seals the six
//! final tables in `tables.sha256`. The per-chunk work is [`Merger::push`], which an unsharded
//! sweep calls as each chunk is committed, and `crossanchor merge` over all chunks at once.

use super::aggregate::{CurvesAgg, PointsAgg};
use super::keys::Expect;
use crate::error::{Error, Result};
use crate::schema::{BINDINGS, CURVE_SUMMARY, CURVES, POINTS, RUNS, SNAPSHOTS, col};
use crate::store::layout::{PARTS_DIR, TABLE_SUMS, chunk_dir, final_tables, parse_chunk_name, part_file, shard_counts};
use crate::store::manifest::Manifest;
use crate::store::parquet::{self, TableWriter};
use crate::store::parts::verify_chunk;
use crate::store::plan::Shard;
use crate::store::seal::write_table_sums;
use polars::prelude::*;
use std::path::{Path, PathBuf};

/// Fails unless every chunk of the plan is present, belongs to this spec, and nothing else is in
/// `parts/`.
pub(crate) fn check_parts(dir: &Path, m: &Manifest, hint: RerunHint) -> Result<()> {
    let parts = dir.join(PARTS_DIR);
    crate::fsutil::check_inside(dir, &parts)?;
    let mut present = vec![false; m.plan.chunks as usize];
    for e in std::fs::read_dir(&parts)
        .map_err(|e| Error::file(&parts, format!("no parts to merge ({e}); run the sweep first")))?
    {
        let e = e.map_err(|e| Error::file(&parts, e))?;
        let name = e.file_name().to_string_lossy().into_owned();
        if name.starts_with(".tmp-") {
            continue; // a chunk in flight or left by a killed process; never merged
        }
        let Some(c) = parse_chunk_name(&name).filter(|&c| c < m.plan.chunks) else {
            return Err(Error::file(
                e.path(),
                "unexpected entry in parts/: not a chunk of this sweep's plan; remove it",
            ));
        };
        if let Err((f, why)) = verify_chunk(&e.path(), &m.spec_hash, c, m.sealed) {
            return Err(Error::file(f, format!("{why}; {RERUN_CHUNK}")));
        }
        present[c as usize] = true;
    }
    let missing: Vec<u64> = (0..m.plan.chunks).filter(|&c| !present[c as usize]).collect();
    if missing.is_empty() {
        return Ok(());
    }
    Err(missing_error(dir, m, &missing, hint))
}

/// Another way to rerun the missing shards of a split, if the folder knows one (a job
/// scheduler's command, for example): given the folder, the shard count and the missing shards.
pub(crate) type RerunHint<'h> = &'h dyn Fn(&Path, u64, &[u64]) -> Option<String>;

/// No other way than `crossanchor sweep` itself.
pub(crate) fn no_hint(_: &Path, _: u64, _: &[u64]) -> Option<String> {
    None
}

fn missing_error(dir: &Path, m: &Manifest, missing: &[u64], hint: RerunHint) -> Error {
    let list = |v: &[u64]| v.iter().map(|c| c.to_string()).collect::<Vec<_>>().join(",");
    let mut msg = format!("{} of {} chunks missing (chunks {})", missing.len(), m.plan.chunks, list(missing));
    for n in shard_counts(dir) {
        let mut shards: Vec<u64> = missing.iter().map(|&c| Shard::of(c, n)).collect();
        shards.sort_unstable();
        shards.dedup();
        msg += &format!(
            "; missing shards {} of {n}: rerun each with `crossanchor sweep --resume {} --shard K/{n}`",
            list(&shards),
            crate::slurm::sh(dir)
        );
        if let Some(cmd) = hint(dir, n, &shards) {
            msg += &format!(" or `{cmd}`");
        }
    }
    if shard_counts(dir).is_empty() {
        msg += &format!("; rerun `crossanchor sweep --resume {}`", crate::slurm::sh(dir));
    }
    Error::file(dir, msg)
}

/// What to do about a damaged part.
const RERUN_CHUNK: &str = "rerun with --resume, which moves the chunk aside and computes it again";

/// Whether each run of chunk `c` diverged, from its runs part.
fn diverged_runs(dir: &Path, c: u64) -> Result<Vec<bool>> {
    let path = part_file(dir, c, RUNS);
    let df = parquet::read(&path)?;
    let bad = |e: PolarsError| {
        Error::file(&path, format!("its {:?} column: {}; {RERUN_CHUNK}", col::STATUS, parquet::one_line(&e)))
    };
    let status = df.column(col::STATUS).map_err(bad)?.str().map_err(bad)?;
    Ok(status.iter().map(|s| s == Some(crate::run::Status::Diverged.name())).collect())
}

/// Reads a part, checks its rows against the chunk's runs (see [`Expect`]), and names it in the
/// errors of `then`'s work on it.
fn with_part<T>(
    dir: &Path,
    m: &Manifest,
    x: &Expect,
    c: u64,
    t: &str,
    then: impl FnOnce(DataFrame) -> Result<T>,
) -> Result<T> {
    let path = part_file(dir, c, t);
    let df = parquet::read(&path)?;
    // Curves and snapshots are complete unless their run diverged, which its runs part says.
    let diverged = match t {
        CURVES | SNAPSHOTS => Some(diverged_runs(dir, c)?),
        _ => None,
    };
    x.check(t, m.plan.range(c), &df, diverged.as_deref())
        .map_err(|why| Error::file(&path, format!("{why}; {RERUN_CHUNK}")))?;
    then(df).map_err(|e| match e {
        Error::Polars { context, source } => {
            Error::file(&path, format!("{context}: {}; {RERUN_CHUNK}", parquet::one_line(&source)))
        }
        e => e,
    })
}

/// The runs parts merged so far into `runs`, with `points` aggregated as they pass.
struct RunsMerge {
    out: TableWriter,
    points_out: TableWriter,
    points: Option<PointsAgg>,
}

impl RunsMerge {
    fn new(dir: &Path, m: &Manifest) -> Result<Self> {
        let (out, points_out) =
            (TableWriter::new(dir, RUNS, &m.spec_hash)?, TableWriter::new(dir, POINTS, &m.spec_hash)?);
        Ok(Self { out, points_out, points: None })
    }

    /// Appends chunk `c`'s runs part and aggregates its runs.
    fn push(&mut self, dir: &Path, m: &Manifest, x: &Expect, c: u64) -> Result<()> {
        let (out, points) = (&mut self.out, &mut self.points);
        with_part(dir, m, x, c, RUNS, |df| {
            out.write(&df)?;
            let agg = match points {
                Some(agg) => agg,
                None => {
                    let params = param_columns(&df).map_err(|msg| Error::file(part_file(dir, c, RUNS), msg))?;
                    points.insert(PointsAgg::new(params))
                }
            };
            agg.push(&df)
        })?;
        let agg = self.points.as_mut().ok_or_else(|| Error::file(dir, "no runs part was read"))?;
        let last = c + 1 == m.plan.chunks;
        if (last || agg.pending() >= BLOCK_POINTS)
            && let Some(df) = agg.take(last)?
        {
            self.points_out.write(&df)?;
        }
        Ok(())
    }

    /// Both tables, and the converged and diverged counts.
    fn finish(self, dir: &Path) -> Result<(TableWriter, TableWriter, u64, u64)> {
        let agg = self.points.ok_or_else(|| Error::file(dir, "the sweep has no grid points"))?;
        Ok((self.out, self.points_out, agg.converged, agg.diverged))
    }
}

/// The curves parts merged so far into `curves`, with `curve_summary` aggregated as they pass.
struct CurvesMerge {
    out: TableWriter,
    summary_out: TableWriter,
    agg: CurvesAgg,
}

impl CurvesMerge {
    fn new(dir: &Path, m: &Manifest) -> Result<Self> {
        let (out, summary_out) =
            (TableWriter::new(dir, CURVES, &m.spec_hash)?, TableWriter::new(dir, CURVE_SUMMARY, &m.spec_hash)?);
        Ok(Self { out, summary_out, agg: CurvesAgg::default() })
    }

    /// Appends chunk `c`'s curves part and aggregates its curves.
    fn push(&mut self, dir: &Path, m: &Manifest, x: &Expect, c: u64) -> Result<()> {
        let (out, agg) = (&mut self.out, &mut self.agg);
        with_part(dir, m, x, c, CURVES, |df| {
            out.write(&df)?;
            agg.push(&df)
        })?;
        let last = c + 1 == m.plan.chunks;
        if last || self.agg.pending() >= BLOCK_POINTS {
            self.summary_out.write(&self.agg.take(last)?)?;
        }
        Ok(())
    }
}

/// An incremental merge of a sweep's parts into its six final tables: chunks are pushed in
/// chunk order ([`Merger::push`]), each appended to its merged tables and streamed through the
/// per-point aggregates; [`Merger::finish`] seals the tables and puts them in place. Dropped
/// unfinished (an error, a stop), it removes its temporary files and places nothing.
pub(crate) struct Merger {
    dir: PathBuf,
    m: Manifest,
    x: Expect,
    next: u64,
    /// Whether a chunk's four tables are merged on four threads (`crossanchor merge`), or on
    /// the caller's alone (beside a sweep's runs, which keep the cores; its last chunk, after
    /// them, on four again).
    side_by_side: bool,
    runs: RunsMerge,
    curves: CurvesMerge,
    snapshots: TableWriter,
    bindings: TableWriter,
}

fn join<T>(h: std::thread::ScopedJoinHandle<'_, T>) -> T {
    h.join().unwrap_or_else(|p| std::panic::resume_unwind(p))
}

impl Merger {
    /// Starts the merge of sweep folder `dir` (its manifest is read here), on the caller's
    /// thread alone.
    pub(crate) fn new(dir: &Path) -> Result<Self> {
        Ok(Self { side_by_side: false, ..Self::of(dir, read_manifest(dir)?)? })
    }

    fn of(dir: &Path, m: Manifest) -> Result<Self> {
        Ok(Self {
            dir: dir.to_path_buf(),
            x: Expect::of(&m, dir)?,
            next: 0,
            side_by_side: true,
            runs: RunsMerge::new(dir, &m)?,
            curves: CurvesMerge::new(dir, &m)?,
            snapshots: TableWriter::new(dir, SNAPSHOTS, &m.spec_hash)?,
            bindings: TableWriter::new(dir, BINDINGS, &m.spec_hash)?,
            m,
        })
    }

    /// The next chunk [`Merger::push`] takes.
    pub(crate) fn next(&self) -> u64 {
        self.next
    }

    /// Merges chunk `c`, which must be [`Merger::next`]: checks its seal (see [`verify_chunk`])
    /// and its parts' rows, appends them and aggregates them.
    pub(crate) fn push(&mut self, c: u64) -> Result<()> {
        if let Err((f, why)) = verify_chunk(&chunk_dir(&self.dir, c), &self.m.spec_hash, c, self.m.sealed) {
            return Err(Error::file(f, format!("{why}; {RERUN_CHUNK}")));
        }
        self.push_verified(c)
    }

    /// [`Merger::push`] of a chunk whose seal was already checked.
    fn push_verified(&mut self, c: u64) -> Result<()> {
        if c != self.next || c >= self.m.plan.chunks {
            return Err(Error::file(chunk_dir(&self.dir, c), format!("merged out of order (next: {})", self.next)));
        }
        let (dir, m, x) = (self.dir.as_path(), &self.m, &self.x);
        let (runs, curves, snapshots, bindings) =
            (&mut self.runs, &mut self.curves, &mut self.snapshots, &mut self.bindings);
        let plain = |t, out: &mut TableWriter| with_part(dir, m, x, c, t, |df| out.write(&df));
        // The last chunk comes after every run (chunks merge in order): the cores are free.
        if !self.side_by_side && c + 1 < self.m.plan.chunks {
            runs.push(dir, m, x, c)?;
            curves.push(dir, m, x, c)?;
            plain(SNAPSHOTS, snapshots)?;
            plain(BINDINGS, bindings)?;
            self.next += 1;
            return Ok(());
        }
        std::thread::scope(|s| {
            let r = s.spawn(|| runs.push(dir, m, x, c));
            let cu = s.spawn(|| curves.push(dir, m, x, c));
            let sn = s.spawn(|| plain(SNAPSHOTS, snapshots));
            let b = plain(BINDINGS, bindings);
            let (r, cu, sn) = (join(r), join(cu), join(sn));
            r.and(cu).and(sn).and(b)
        })?;
        self.next += 1;
        Ok(())
    }

    /// Seals the six tables once every chunk is merged, puts them in place and writes
    /// `tables.sha256`.
    pub(crate) fn finish(self) -> Result<MergeSummary> {
        let Merger { dir, m, next, runs, curves, snapshots, bindings, .. } = self;
        if next != m.plan.chunks {
            return Err(Error::file(&dir, format!("merge unfinished: {next} of {} chunks merged", m.plan.chunks)));
        }
        let (runs_out, points_out, converged, diverged) = runs.finish(&dir)?;
        // All six sealed side by side (each ends with an fsync), then, only if all succeeded,
        // put in place.
        let mut outs = [runs_out, curves.out, snapshots, bindings, points_out, curves.summary_out];
        std::thread::scope(|s| {
            let sealing: Vec<_> = outs.iter_mut().map(|o| s.spawn(move || o.seal())).collect();
            sealing.into_iter().try_for_each(join)
        })?;
        // Stale sums must never vouch for new tables: removed first, written again once all six
        // are in place (a crash in between leaves an unsealed folder, whose tables are decoded
        // instead).
        let sums = dir.join(TABLE_SUMS);
        std::fs::remove_file(&sums)
            .or_else(|e| if sums.exists() { Err(e) } else { Ok(()) })
            .map_err(|e| Error::file(&sums, e))?;
        for out in outs {
            out.place()?;
        }
        write_table_sums(&dir, &final_tables())?;
        // An extension's earlier sweep is now carried into the sealed tables.
        super::extend::finished(&dir)?;
        Ok(MergeSummary { runs: m.plan.runs, converged, diverged })
    }
}

/// The columns `points` copies from each point's first run: the parameter columns, which are
/// every runs column after `seed` and before `status`.
pub(crate) fn param_columns(runs: &DataFrame) -> std::result::Result<Vec<String>, String> {
    let names: Vec<String> = runs.get_column_names().iter().map(|n| n.to_string()).collect();
    let at = |c: &str| {
        names.iter().position(|n| n == c).ok_or_else(|| format!("a runs part without its {c:?} column; {RERUN_CHUNK}"))
    };
    let (lo, hi) = (at(col::SEED)? + 1, at(col::STATUS)?);
    if hi < lo {
        return Err(format!("a runs part with {:?} before {:?}; {RERUN_CHUNK}", col::STATUS, col::SEED));
    }
    Ok(names[lo..hi].to_vec())
}

/// What a merge produced.
#[derive(Debug, Clone)]
pub(crate) struct MergeSummary {
    pub(crate) runs: u64,
    pub(crate) converged: u64,
    pub(crate) diverged: u64,
}

/// Points aggregated before they are written out.
const BLOCK_POINTS: usize = 4096;

/// Builds the final tables of `dir` from its parts in one pass over the chunks, in chunk order
/// (point-major run order): each part is appended to its merged table and streamed through the
/// per-point aggregates, so memory holds a chunk and a block of finished points, whatever the
/// size of the sweep. The error for missing chunks also offers `hint`'s way to rerun them.
pub(crate) fn merge_with(dir: &Path, hint: RerunHint) -> Result<MergeSummary> {
    let m = read_manifest(dir)?;
    check_parts(dir, &m, hint)?;
    let mut merger = Merger::of(dir, m)?;
    // A signal stops the merge between chunks (its temporaries dropped); while it seals, the
    // handler ends the process at once, removing them.
    let stop = super::stop::StopFlag::handled();
    let checking = stop.checking();
    for c in 0..merger.m.plan.chunks {
        stop.check(|| format!("crossanchor merge {}", dir.display()))?;
        merger.push_verified(c)?;
    }
    drop(checking);
    merger.finish()
}

/// The manifest of sweep folder `dir`.
fn read_manifest(dir: &Path) -> Result<Manifest> {
    Manifest::read(dir)?.ok_or_else(|| {
        Error::file(dir, "not a sweep folder (no manifest.toml); run `crossanchor sweep SPEC --out DIR` first")
    })
}
