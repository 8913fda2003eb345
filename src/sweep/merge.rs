//! `merge`: checks that every chunk of the plan is present exactly once and belongs to this
//! spec, concatenates the parts into the final per-run tables, and aggregates `points` and
//! `curve_summary` with polars, block by block of complete grid points, in the same pass.

use super::manifest::Manifest;
use super::parts::{chunk_dir, chunk_hash, parse_chunk_name};
use super::plan::Shard;
use crate::error::{Error, Result};
use crate::schema::{self, CURVE_SUMMARY, PART_TABLES, PARTS_DIR, POINTS, RUNS};
use polars::prelude::*;
use std::path::{Path, PathBuf};

/// Shard counts this folder has been split into (recorded by `sweep --shard`).
pub fn shard_counts(dir: &Path) -> Vec<u64> {
    let mut v: Vec<u64> = std::fs::read_dir(dir.join("shards"))
        .into_iter()
        .flatten()
        .flatten()
        .filter_map(|e| e.file_name().to_str()?.strip_prefix("of-")?.parse().ok())
        .collect();
    v.sort_unstable();
    v
}

/// The chunks already finished in `dir`.
pub fn finished_chunks(dir: &Path) -> Vec<u64> {
    let mut v: Vec<u64> = std::fs::read_dir(dir.join(PARTS_DIR))
        .into_iter()
        .flatten()
        .flatten()
        .filter_map(|e| parse_chunk_name(e.file_name().to_str()?))
        .collect();
    v.sort_unstable();
    v
}

/// Fails unless every chunk of the plan is present, belongs to this spec, and nothing else is in
/// `parts/`.
pub fn check_parts(dir: &Path, m: &Manifest) -> Result<()> {
    let parts = dir.join(PARTS_DIR);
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
        match chunk_hash(&e.path()) {
            Some(h) if h == m.spec_hash => {}
            Some(h) => {
                return Err(Error::file(
                    e.path(),
                    format!(
                        "belongs to another spec (hash {}), not {}; remove it and rerun its chunk",
                        &h[..12.min(h.len())],
                        &m.spec_hash[..12]
                    ),
                ));
            }
            None => {
                return Err(Error::file(
                    e.path(),
                    "incomplete chunk folder (no chunk.toml); remove it and rerun with --resume",
                ));
            }
        }
        for t in PART_TABLES {
            let f = e.path().join(schema::table_file(t));
            if !f.exists() {
                return Err(Error::file(f, "missing part file; remove the chunk folder and rerun with --resume"));
            }
        }
        present[c as usize] = true;
    }
    let missing: Vec<u64> = (0..m.plan.chunks).filter(|&c| !present[c as usize]).collect();
    if missing.is_empty() {
        return Ok(());
    }
    Err(missing_error(dir, m, &missing))
}

fn missing_error(dir: &Path, m: &Manifest, missing: &[u64]) -> Error {
    let list = |v: &[u64]| v.iter().map(|c| c.to_string()).collect::<Vec<_>>().join(",");
    let mut msg = format!("{} of {} chunks missing (chunks {})", missing.len(), m.plan.chunks, list(missing));
    for n in shard_counts(dir) {
        let mut shards: Vec<u64> = missing.iter().map(|&c| Shard::of(c, n)).collect();
        shards.sort_unstable();
        shards.dedup();
        msg += &format!(
            "; missing shards {} of {n}: rerun each with `crossanchor sweep SPEC --out {} --shard K/{n}`",
            list(&shards),
            dir.display()
        );
        if let Some(cmd) = crate::slurm::rerun_hint(dir, n, &shards) {
            msg += &format!(" or `{cmd}`");
        }
    }
    if shard_counts(dir).is_empty() {
        msg += &format!("; rerun `crossanchor sweep SPEC --out {} --resume`", dir.display());
    }
    Error::file(dir, msg)
}

fn pl(ctx: &str) -> impl FnOnce(PolarsError) -> Error + '_ {
    move |e| Error::polars(ctx.to_string(), e)
}

fn read_part(path: &Path) -> Result<DataFrame> {
    let f = std::fs::File::open(path).map_err(|e| Error::file(path, e))?;
    ParquetReader::new(f).finish().map_err(pl("reading a part"))
}

/// One merged table being written: batches go to a temporary file that is fsynced and renamed
/// into place only when the whole merge succeeded.
struct TableOut {
    tmp: PathBuf,
    out: PathBuf,
    file: std::fs::File,
    writer: Option<polars::io::parquet::write::BatchedWriter<std::io::BufWriter<std::fs::File>>>,
    hash: String,
}

impl TableOut {
    fn new(dir: &Path, table: &str, hash: &str) -> Result<Self> {
        let out = dir.join(schema::table_file(table));
        let tmp = dir.join(format!(".{}.tmp{}", schema::table_file(table), std::process::id()));
        let file = std::fs::File::create(&tmp).map_err(|e| Error::file(&tmp, e))?;
        Ok(Self { tmp, out, file, writer: None, hash: hash.to_string() })
    }

    fn write(&mut self, df: &DataFrame) -> Result<()> {
        if self.writer.is_none() {
            let f = self.file.try_clone().map_err(|e| Error::file(&self.tmp, e))?;
            self.writer = Some(
                ParquetWriter::new(std::io::BufWriter::with_capacity(1 << 20, f))
                    .with_compression(ParquetCompression::Zstd(None))
                    .with_key_value_metadata(Some(super::parts::metadata(&self.hash)))
                    .batched(df.schema())
                    .map_err(pl("starting a merged table"))?,
            );
        }
        if df.height() > 0 {
            self.writer.as_mut().expect("writer").write_batch(df).map_err(pl("writing a merged table"))?;
        }
        Ok(())
    }

    fn finish(mut self) -> Result<()> {
        let w = self.writer.take().ok_or_else(|| Error::file(&self.out, "nothing to write"))?;
        w.finish().map_err(pl("finishing a merged table"))?;
        self.file.sync_all().map_err(|e| Error::file(&self.tmp, e))?;
        std::fs::rename(&self.tmp, &self.out).map_err(|e| Error::file(&self.out, e))
    }
}

impl Drop for TableOut {
    fn drop(&mut self) {
        // Gone after a successful rename; removes the temporary file of a failed merge.
        let _ = std::fs::remove_file(&self.tmp);
    }
}

/// Rows of a per-run table (sorted by point) whose points are not yet all read: they wait
/// until their point is complete, so every aggregate sees all replicates of its point.
struct Pending {
    df: Option<DataFrame>,
}

/// Aggregate once this many rows of complete points are waiting (bounds memory by the block,
/// not by the sweep).
const BLOCK_ROWS: usize = 1 << 17;

impl Pending {
    fn push(&mut self, part: &DataFrame, ctx: &str) -> Result<()> {
        match self.df.as_mut() {
            None => self.df = Some(part.clone()),
            Some(df) => {
                df.vstack_mut(part).map_err(pl(ctx))?;
            }
        }
        Ok(())
    }

    /// Takes the rows with `point < upto` once there are at least `min_rows` of them.
    fn take_complete(&mut self, upto: u64, min_rows: usize, ctx: &str) -> Result<Option<DataFrame>> {
        let Some(df) = self.df.as_ref() else { return Ok(None) };
        let points = df.column("point").map_err(pl(ctx))?.u32().map_err(pl(ctx))?;
        let n = points.iter().take_while(|p| p.is_some_and(|p| (p as u64) < upto)).count();
        if n == 0 || n < min_rows {
            return Ok(None);
        }
        let (head, tail) = df.split_at(n as i64);
        self.df = (tail.height() > 0).then_some(tail);
        let mut head = head;
        head.rechunk_mut();
        Ok(Some(head))
    }
}

fn quantiles(name: &str, prefix: &str) -> Vec<Expr> {
    let c = || col(name).cast(DataType::Float64);
    vec![
        c().mean().alias(format!("{prefix}_mean")),
        c().quantile(lit(0.1), QuantileMethod::Linear).alias(format!("{prefix}_p10")),
        c().quantile(lit(0.5), QuantileMethod::Linear).alias(format!("{prefix}_p50")),
        c().quantile(lit(0.9), QuantileMethod::Linear).alias(format!("{prefix}_p90")),
    ]
}

/// The Wilson score interval's z for 95%.
const Z95: f64 = 1.959963984540054;

/// The `points` aggregation of a block of complete points of `runs`.
fn points_query(lf: LazyFrame, param_names: &[String]) -> LazyFrame {
    let mut aggs: Vec<Expr> = param_names.iter().map(|n| col(n.as_str()).first()).collect();
    aggs.push(col("rule").first());
    aggs.push(len().cast(DataType::UInt32).alias("runs"));
    aggs.push(col("status").eq(lit("converged")).sum().cast(DataType::UInt32).alias("converged"));
    aggs.push(col("status").eq(lit("diverged")).sum().cast(DataType::UInt32).alias("diverged"));
    aggs.extend(quantiles("settle_trial", "settle_trial"));
    aggs.extend(quantiles("final_errors", "final_errors"));
    aggs.push(col("mapping_accuracy").mean().alias("mean_mapping_accuracy"));
    let n = || col("runs").cast(DataType::Float64);
    let p = || col("converged").cast(DataType::Float64) / n();
    let z2 = Z95 * Z95;
    let denom = || lit(1.0) + lit(z2) / n();
    let centre = || (p() + lit(z2 / 2.0) / n()) / denom();
    let half = || lit(Z95) * (p() * (lit(1.0) - p()) / n() + lit(z2 / 4.0) / (n() * n())).sqrt() / denom();
    // At p = 0 (or 1) the bound equals p exactly, but centre - half rounds to 5e-17 above 0 (and
    // centre + half may round below 1): keep the bounds in [0, p] and [p, 1] so that the rate
    // always lies in its own interval.
    let clamp = |x: Expr, lo: Expr, hi: Expr| {
        when(x.clone().lt(lo.clone())).then(lo).otherwise(when(x.clone().gt(hi.clone())).then(hi).otherwise(x))
    };
    lf.group_by([col("point")])
        .agg(aggs)
        .with_columns([
            p().alias("success_rate"),
            clamp(centre() - half(), lit(0.0), p()).alias("success_lo"),
            clamp(centre() + half(), p(), lit(1.0)).alias("success_hi"),
        ])
        .sort(["point"], Default::default())
}

/// The `curve_summary` aggregation of a block of complete points of `curves`.
fn curves_query(lf: LazyFrame) -> LazyFrame {
    let e = || col("errors").cast(DataType::Float64);
    lf.group_by([col("point"), col("trial")])
        .agg([
            len().cast(DataType::UInt32).alias("runs"),
            e().mean().alias("mean"),
            e().std(1).alias("sd"),
            e().min().alias("min"),
            e().quantile(lit(0.1), QuantileMethod::Linear).alias("p10"),
            e().quantile(lit(0.5), QuantileMethod::Linear).alias("p50"),
            e().quantile(lit(0.9), QuantileMethod::Linear).alias("p90"),
            e().max().alias("max"),
        ])
        .sort(["point", "trial"], Default::default())
}

/// Fails unless the runs part of chunk `c` holds exactly the chunk's runs, in order.
fn check_run_keys(dir: &Path, m: &Manifest, c: u64, runs: &DataFrame) -> Result<()> {
    let bad = || {
        Error::file(
            chunk_dir(dir, c),
            "holds runs that are not this chunk's (a duplicated or foreign part); remove it and rerun with --resume",
        )
    };
    let range = m.plan.range(c);
    if runs.height() as u64 != range.end - range.start {
        return Err(bad());
    }
    let ctx = "checking run keys";
    let points = runs.column("point").map_err(pl(ctx))?.u32().map_err(pl(ctx))?;
    let reps = runs.column("replicate").map_err(pl(ctx))?.u32().map_err(pl(ctx))?;
    for ((p, r), run) in points.iter().zip(reps.iter()).zip(range) {
        let want = (run / m.replicates, run % m.replicates);
        if p.map(u64::from) != Some(want.0) || r.map(u64::from) != Some(want.1) {
            return Err(bad());
        }
    }
    Ok(())
}

/// What a merge produced.
#[derive(Debug, Clone)]
pub struct MergeSummary {
    pub runs: u64,
    pub converged: u64,
    pub diverged: u64,
}

/// Builds the final tables of `dir` from its parts in one pass over the chunks, in chunk order
/// (point-major run order): each part is appended to its merged table, and each block of
/// complete points is aggregated into `points` and `curve_summary` as soon as it is read, so
/// memory is bounded by a chunk and a block, whatever the size of the sweep.
pub fn merge(dir: &Path) -> Result<MergeSummary> {
    let m = Manifest::read(dir)?.ok_or_else(|| {
        Error::file(dir, "not a sweep folder (no manifest.toml); run `crossanchor sweep SPEC --out DIR` first")
    })?;
    check_parts(dir, &m)?;
    let mut outs = Vec::new();
    for t in PART_TABLES {
        outs.push(TableOut::new(dir, t, &m.spec_hash)?);
    }
    let mut points_out = TableOut::new(dir, POINTS, &m.spec_hash)?;
    let mut summary_out = TableOut::new(dir, CURVE_SUMMARY, &m.spec_hash)?;
    let (mut runs, mut curves) = (Pending { df: None }, Pending { df: None });
    let mut param_names: Option<Vec<String>> = None;
    let (mut converged, mut diverged) = (0u64, 0u64);
    for c in 0..m.plan.chunks {
        for (t, out) in PART_TABLES.iter().zip(outs.iter_mut()) {
            let df = read_part(&chunk_dir(dir, c).join(schema::table_file(t)))?;
            out.write(&df)?;
            if *t == RUNS {
                check_run_keys(dir, &m, c, &df)?;
                if param_names.is_none() {
                    // Parameter columns are every runs column between `seed` and `rule`.
                    let names: Vec<String> = df.get_column_names().iter().map(|n| n.to_string()).collect();
                    let lo = names.iter().position(|n| n == "seed").expect("seed column") + 1;
                    let hi = names.iter().position(|n| n == "rule").expect("rule column");
                    param_names = Some(names[lo..hi].to_vec());
                }
                runs.push(&df, "aggregating points")?;
            } else if *t == crate::schema::CURVES {
                curves.push(&df, "aggregating curves")?;
            }
        }
        let last = c + 1 == m.plan.chunks;
        // Points below `upto` have all their runs read.
        let upto = if last { u64::MAX } else { m.plan.range(c).end / m.replicates.max(1) };
        let min_rows = if last { 1 } else { BLOCK_ROWS };
        if let Some(block) = runs.take_complete(upto, min_rows, "aggregating points")? {
            let ctx = "aggregating points";
            let names = param_names.as_deref().expect("runs read");
            let agg = points_query(block.lazy(), names).collect().map_err(pl(ctx))?;
            let sum = |name: &str| -> Result<u64> {
                Ok(agg.column(name).map_err(pl(ctx))?.as_materialized_series().sum::<f64>().unwrap_or(0.0) as u64)
            };
            converged += sum("converged")?;
            diverged += sum("diverged")?;
            points_out.write(&agg)?;
        }
        if let Some(block) = curves.take_complete(upto, min_rows, "aggregating curves")? {
            summary_out.write(&curves_query(block.lazy()).collect().map_err(pl("aggregating curves"))?)?;
        }
    }
    if points_out.writer.is_none() {
        return Err(Error::file(dir, "the sweep has no grid points"));
    }
    if summary_out.writer.is_none() {
        // No run recorded a curve point: an empty table with the summary's schema.
        let empty = curves.df.take().unwrap_or_default();
        summary_out.write(&curves_query(empty.lazy()).collect().map_err(pl("aggregating curves"))?)?;
    }
    for out in outs.into_iter().chain([points_out, summary_out]) {
        out.finish()?;
    }
    Ok(MergeSummary { runs: m.plan.runs, converged, diverged })
}
