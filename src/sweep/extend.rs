//! Growing a sweep in its folder (`sweep SPEC --out DIR --extend`): a spec whose grid holds the
//! folder's (more replicates, more values on an axis) takes the folder over. The earlier sweep
//! moves to `DIR/extend-from/`; each chunk of the larger grid's plan carries the runs it already
//! has from there (points renumbered; seeds follow the values, see [`crate::plan::point_key`]),
//! computes only the others, and the merge gives the tables of a fresh sweep of the larger spec.

use crate::error::{Error, Result};
use crate::schema::{self, col};
use crate::spec::Sweep;
use crate::store::layout::{self, EXTEND_DIR, MANIFEST, PARTS_DIR, SHARDS_DIR, TABLE_SUMS};
use crate::store::manifest::Manifest;
use crate::store::parquet;
use crate::store::parts::verify_chunk;
use polars::prelude::*;
use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

/// Keys an extension may change besides the grid's axes: the replicates (only up) and the runs
/// per chunk (the larger plan is made afresh either way).
const GROWABLE: [&str; 2] = ["replicates", "run.chunk_runs"];

/// The point of `old` each point of `new` is (matched by swept values), after checking that
/// `new` only grows `old`: the same spec but for more replicates and axes whose value lists
/// hold the old ones. Any other change is refused naming its key.
pub(crate) fn grown_points(old: &Sweep, new: &Sweep) -> Result<Vec<Option<u32>>> {
    if old.map.is_some() || new.map.is_some() {
        return Err(Error::config(
            "map",
            "an adaptive map is not a sweep's grid to grow: `crossanchor sweep SPEC --out DIR --extend` extends a map by its own rules",
        ));
    }
    let refuse = |key: &str, why: String| {
        Error::config(
            key,
            format!("{why}; --extend only adds replicates and grid values (start another --out for another sweep)"),
        )
    };
    for (key, was, now) in crate::spec::changed_keys(&old.canonical, &new.canonical) {
        if key.starts_with("grid.") || GROWABLE.contains(&key.as_str()) {
            continue;
        }
        return Err(refuse(&key, format!("changed ({was} recorded, {now} given)")));
    }
    if new.replicates < old.replicates {
        return Err(refuse(
            "replicates",
            format!(
                "{} given, fewer than the {} recorded: an extension keeps every run",
                new.replicates, old.replicates
            ),
        ));
    }
    let (paths_old, paths_new) = (old.axis_paths(), new.axis_paths());
    if let Some(p) = paths_new.iter().chain(&paths_old).find(|p| !(paths_old.contains(p) && paths_new.contains(p))) {
        return Err(refuse(&format!("grid.\"{p}\""), "an axis added or removed".into()));
    }
    if paths_old != paths_new {
        return Err(refuse("grid", "its axes are zipped or ordered otherwise than recorded".into()));
    }
    if super::columns::adapting(&old.points) != super::columns::adapting(&new.points) {
        return Err(refuse(
            "grid.\"learner.adapt\"",
            "the first adapting value adds the width columns, which the recorded runs lack".into(),
        ));
    }
    let by_key: HashMap<u64, usize> = new.points.iter().enumerate().map(|(k, p)| (p.key(), k)).collect();
    let mut old_of_new = vec![None; new.points.len()];
    for (k, p) in old.points.iter().enumerate() {
        let Some(&n) = by_key.get(&p.key()).filter(|&&n| new.points[n].values == p.values) else {
            let axes = new.dims.iter().flat_map(|d| d.axes());
            let lost = p.values.iter().find(|(path, v)| axes.clone().any(|a| a.path == *path && !a.values.contains(v)));
            return Err(match lost {
                Some((path, v)) => {
                    refuse(&format!("grid.\"{path}\""), format!("its recorded value {v} is not among the given values"))
                }
                None => {
                    refuse("grid", format!("the recorded point {k} ({}) is not in the given grid", show(&p.values)))
                }
            });
        };
        if (&new.points[n].body, &new.points[n].learner, &new.points[n].plan) != (&p.body, &p.learner, &p.plan) {
            return Err(refuse("grid", format!("the point {} runs otherwise than recorded", show(&p.values))));
        }
        old_of_new[n] = Some(k as u32);
    }
    Ok(old_of_new)
}

fn show(values: &[(String, crate::spec::Value)]) -> String {
    values.iter().map(|(p, v)| format!("{p} = {v}")).collect::<Vec<_>>().join(", ")
}

/// The sweep the manifest `m` of folder `dir` records.
fn recorded(m: &Manifest, dir: &Path) -> Result<Sweep> {
    crate::spec::parse_with(&m.spec, &dir.join(MANIFEST), &[], &crate::spec::Limits::NONE)
}

/// Checks, before any lock or write, that `dir` can take `new` as an extension: it holds `new`
/// already (an extension started before, or a plain resume), or a sweep that `new` grows and no
/// unfinished extension. Returns whether the folder still has to be taken over.
pub(crate) fn check(dir: &Path, new: &Manifest) -> Result<bool> {
    let Some(m) = Manifest::read(dir)? else {
        return Ok(false); // a new folder: the sweep starts there as usual
    };
    if m.same_sweep(new) {
        return Ok(false);
    }
    let from = dir.join(EXTEND_DIR);
    if Manifest::read(&from).ok().flatten().is_some_and(|e| e.spec_hash != m.spec_hash) {
        return Err(Error::file(
            dir,
            format!(
                "holds an unfinished extension; finish it first with `{}`",
                super::resume_command(dir, crate::store::plan::Shard::ALL)
            ),
        ));
    }
    let sweep_new = crate::spec::parse_with(&new.spec, &dir.join(MANIFEST), &[], &crate::spec::Limits::NONE)?;
    grown_points(&recorded(&m, dir)?, &sweep_new).map_err(|e| match e {
        Error::Config { key, msg } => Error::file(dir, format!("cannot extend its sweep: {key}: {msg}")),
        e => e,
    })?;
    Ok(true)
}

/// Takes `dir` over for the larger sweep `new` (the caller holds the folder's lock): the earlier
/// sweep's manifest is copied into `extend-from/` first, then its parts, final tables and shard
/// records are moved there, and only then is `new`'s manifest written. Each step is a rename, so
/// a kill anywhere leaves a folder that this does again from where it stopped.
pub(crate) fn take_over(dir: &Path, new: &Manifest) -> Result<()> {
    let from = dir.join(EXTEND_DIR);
    if !from.exists() {
        let tmp = dir.join(format!(".{EXTEND_DIR}.tmp{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&tmp);
        std::fs::create_dir_all(&tmp).map_err(|e| Error::file(&tmp, format!("cannot create: {e}")))?;
        let copy = std::fs::copy(dir.join(MANIFEST), tmp.join(MANIFEST)).and_then(|_| std::fs::rename(&tmp, &from));
        if let Err(e) = copy {
            let _ = std::fs::remove_dir_all(&tmp);
            return Err(Error::file(&from, format!("cannot keep the earlier manifest: {e}")));
        }
    }
    let moved = layout::final_tables().into_iter().chain([TABLE_SUMS.to_string(), PARTS_DIR.into(), SHARDS_DIR.into()]);
    for name in moved {
        let (src, dst) = (dir.join(&name), from.join(&name));
        if std::fs::symlink_metadata(&src).is_ok() {
            if dst.exists() {
                return Err(Error::file(&src, format!("is also in {}; remove one of them", from.display())));
            }
            std::fs::rename(&src, &dst)
                .map_err(|e| Error::file(&src, format!("cannot move into {}: {e}", from.display())))?;
        }
    }
    new.write(dir)
}

/// Removes what an extension kept, once the larger sweep's tables are merged and sealed.
pub(crate) fn finished(dir: &Path) -> Result<()> {
    let from = dir.join(EXTEND_DIR);
    if std::fs::symlink_metadata(&from).is_err() {
        return Ok(());
    }
    std::fs::remove_dir_all(&from).map_err(|e| Error::file(&from, format!("cannot remove after the merge: {e}")))
}

/// The runs an extended folder already has, in `extend-from/`: where each run of the larger
/// sweep is among the earlier sweep's finished chunks.
pub(crate) struct Carry {
    from: PathBuf,
    spec_hash: String,
    sealed: bool,
    replicates: u64,
    plan: crate::store::plan::ChunkPlan,
    old_of_new: Vec<Option<u32>>,
    present: Vec<bool>,
}

/// A carried run: its earlier chunk, point and replicate, and its point in the larger sweep.
#[derive(Debug, Clone, Copy)]
struct Carried {
    chunk: u64,
    old_point: u32,
    replicate: u32,
    point: u32,
}

impl Carry {
    /// The carry of folder `dir` for `sweep`, if it is an extension in progress.
    pub(crate) fn open(dir: &Path, sweep: &Sweep) -> Result<Option<Carry>> {
        let from = dir.join(EXTEND_DIR);
        let Some(m) = Manifest::read(&from)? else { return Ok(None) };
        let old_of_new = grown_points(&recorded(&m, dir)?, sweep)?;
        let mut present = vec![false; m.plan.chunks as usize];
        for c in layout::finished_chunks(&from) {
            if c < m.plan.chunks && verify_chunk(&layout::chunk_dir(&from, c), &m.spec_hash, c, m.sealed).is_ok() {
                present[c as usize] = true;
            }
        }
        Ok(Some(Carry {
            from,
            spec_hash: m.spec_hash,
            sealed: m.sealed,
            replicates: m.replicates,
            plan: m.plan,
            old_of_new,
            present,
        }))
    }

    /// Where run `run` of the larger sweep (of `replicates` a point) is carried from, if it is.
    fn source(&self, run: u64, replicates: u64) -> Option<Carried> {
        let (point, replicate) = (run / replicates, run % replicates);
        let old_point = self.old_of_new[point as usize]?;
        if replicate >= self.replicates {
            return None;
        }
        let chunk = (old_point as u64 * self.replicates + replicate) / self.plan.chunk_runs;
        self.present[chunk as usize].then_some(Carried {
            chunk,
            old_point,
            replicate: replicate as u32,
            point: point as u32,
        })
    }

    /// Whether run `run` is carried (and so not computed).
    pub(crate) fn has(&self, run: u64, replicates: u64) -> bool {
        self.source(run, replicates).is_some()
    }

    /// Chunk `range`'s tables: `computed`, the frames of its computed runs, with the carried
    /// runs' rows added, in run order (point-major), as a fresh sweep writes them. The carried
    /// runs' seeds must be the larger sweep's (`seed_of`).
    pub(crate) fn complete(
        &self,
        range: std::ops::Range<u64>,
        sweep: &Sweep,
        computed: Vec<(&'static str, DataFrame)>,
    ) -> Result<Vec<(&'static str, DataFrame)>> {
        let mut by_chunk: BTreeMap<u64, HashMap<(u32, u32), u32>> = BTreeMap::new();
        for s in range.filter_map(|r| self.source(r, sweep.replicates)) {
            by_chunk.entry(s.chunk).or_default().insert((s.old_point, s.replicate), s.point);
        }
        if by_chunk.is_empty() {
            return Ok(computed);
        }
        let mut out = Vec::new();
        for (t, mut df) in computed {
            for (&c, runs) in &by_chunk {
                let rows = self.rows(c, t, runs, sweep)?;
                df.vstack_mut_owned(rows).map_err(|e| Error::polars("carrying the recorded runs", e))?;
            }
            let sorted = df
                .sort([col::POINT, col::REPLICATE], SortMultipleOptions::default().with_maintain_order(true))
                .map_err(|e| Error::polars("ordering a chunk's runs", e));
            let mut sorted = sorted?;
            sorted.rechunk_mut();
            out.push((t, sorted));
        }
        Ok(out)
    }

    /// The rows of table `t` of the earlier chunk `c` for the runs `runs` ((old point,
    /// replicate) to new point), renumbered to the larger grid's points.
    fn rows(&self, c: u64, t: &str, runs: &HashMap<(u32, u32), u32>, sweep: &Sweep) -> Result<DataFrame> {
        let dir = layout::chunk_dir(&self.from, c);
        // Checked again as it is read: nothing changed since the carry was opened.
        verify_chunk(&dir, &self.spec_hash, c, self.sealed).map_err(|(f, why)| Error::file(f, why))?;
        let path = dir.join(schema::table_file(t));
        let df = parquet::read(&path)?;
        let bad = |e: PolarsError| Error::file(&path, format!("cannot carry its rows: {}", parquet::one_line(&e)));
        let points = df.column(col::POINT).map_err(bad)?.u32().map_err(bad)?.clone();
        let reps = df.column(col::REPLICATE).map_err(bad)?.u32().map_err(bad)?.clone();
        let mut keep = Vec::with_capacity(df.height());
        let mut renumbered = Vec::new();
        for (p, r) in points.iter().zip(reps.iter()) {
            let to = p.zip(r).and_then(|k| runs.get(&k));
            keep.push(to.is_some());
            renumbered.extend(to.copied());
        }
        let mut rows = df.filter(&BooleanChunked::from_slice("keep".into(), &keep)).map_err(bad)?;
        rows.replace(col::POINT, Column::new(col::POINT.into(), &renumbered)).map_err(bad)?;
        if t == schema::RUNS {
            let seeds = rows.column(col::SEED).map_err(bad)?.u64().map_err(bad)?;
            let reps = rows.column(col::REPLICATE).map_err(bad)?.u32().map_err(bad)?;
            for ((s, r), p) in seeds.iter().zip(reps.iter()).zip(&renumbered) {
                if s != r.map(|r| sweep.seed_of(*p as u64, r as u64)) {
                    return Err(Error::file(
                        &path,
                        "its runs were seeded otherwise (by an engine that seeded runs by point index); \
                         such a folder cannot be extended: start another --out",
                    ));
                }
            }
        }
        Ok(rows)
    }
}
