//! `merge`: checks that every chunk of the plan is present exactly once and belongs to this
//! spec, concatenates the parts into the final per-run tables, and aggregates `points` and
//! `curve_summary` with polars lazy scans.

use super::manifest::Manifest;
use super::parts::{chunk_dir, chunk_hash, parse_chunk_name, write_parquet};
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

/// Concatenates one table's parts, in chunk order (which is point-major run order), into one
/// file, one part in memory at a time.
fn concat_table(dir: &Path, m: &Manifest, table: &str) -> Result<u64> {
    let out = dir.join(schema::table_file(table));
    let tmp = dir.join(format!(".{}.tmp{}", schema::table_file(table), std::process::id()));
    let mut rows = 0u64;
    let res = (|| -> Result<()> {
        let f = std::fs::File::create(&tmp).map_err(|e| Error::file(&tmp, e))?;
        let mut writer: Option<polars::io::parquet::write::BatchedWriter<&std::fs::File>> = None;
        for c in 0..m.plan.chunks {
            let df = read_part(&chunk_dir(dir, c).join(schema::table_file(table)))?;
            rows += df.height() as u64;
            if writer.is_none() {
                writer = Some(
                    ParquetWriter::new(&f)
                        .with_compression(ParquetCompression::Zstd(None))
                        .with_key_value_metadata(Some(super::parts::metadata(&m.spec_hash)))
                        .batched(df.schema())
                        .map_err(pl("starting a merged table"))?,
                );
            }
            if df.height() > 0 {
                writer.as_mut().expect("writer").write_batch(&df).map_err(pl("writing a merged table"))?;
            }
        }
        writer.expect("a plan has at least one chunk").finish().map_err(pl("finishing a merged table"))?;
        f.sync_all().map_err(|e| Error::file(&tmp, e))?;
        std::fs::rename(&tmp, &out).map_err(|e| Error::file(&out, e))
    })();
    if res.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    res.map(|_| rows)
}

fn scan(path: PathBuf) -> Result<LazyFrame> {
    LazyFrame::scan_parquet(PlRefPath::new(path.to_string_lossy().as_ref()), ScanArgsParquet::default())
        .map_err(pl("scanning"))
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

/// Runs `query` on a merged per-run table a block of grid points at a time (about one chunk of
/// runs each) and stacks the results. The table holds one row group per chunk in point order, so
/// each filtered scan reads only its own row groups: memory stays bounded by the block, not by
/// the sweep.
fn in_blocks(
    dir: &Path,
    table: &str,
    m: &Manifest,
    ctx: &str,
    query: impl Fn(LazyFrame) -> LazyFrame,
) -> Result<DataFrame> {
    let block = (m.plan.chunk_runs / m.replicates.max(1)).max(1);
    let mut out: Option<DataFrame> = None;
    for lo in (0..m.points).step_by(block as usize) {
        let hi = (lo + block).min(m.points);
        let part = query(
            scan(dir.join(schema::table_file(table)))?
                .filter(col("point").gt_eq(lit(lo as u32)).and(col("point").lt(lit(hi as u32)))),
        )
        .collect()
        .map_err(pl(ctx))?;
        match out.as_mut() {
            None => out = Some(part),
            Some(df) => {
                df.vstack_mut(&part).map_err(pl(ctx))?;
            }
        }
    }
    let mut df = out.ok_or_else(|| Error::file(dir, "the sweep has no grid points"))?;
    df.rechunk_mut();
    Ok(df)
}

/// The Wilson score interval's z for 95%.
const Z95: f64 = 1.959963984540054;

fn write_frame(dir: &Path, table: &str, mut df: DataFrame, hash: &str) -> Result<()> {
    let out = dir.join(schema::table_file(table));
    let tmp = dir.join(format!(".{}.tmp{}", schema::table_file(table), std::process::id()));
    write_parquet(&tmp, &mut df, hash)?;
    std::fs::rename(&tmp, &out).map_err(|e| Error::file(&out, e))
}

/// What a merge produced.
#[derive(Debug, Clone)]
pub struct MergeSummary {
    pub runs: u64,
    pub converged: u64,
    pub diverged: u64,
}

/// Builds the final tables of `dir` from its parts.
pub fn merge(dir: &Path) -> Result<MergeSummary> {
    let m = Manifest::read(dir)?.ok_or_else(|| {
        Error::file(dir, "not a sweep folder (no manifest.toml); run `crossanchor sweep SPEC --out DIR` first")
    })?;
    check_parts(dir, &m)?;
    for t in PART_TABLES {
        let rows = concat_table(dir, &m, t)?;
        if t == RUNS && rows != m.plan.runs {
            return Err(Error::file(
                dir.join("parts"),
                format!("parts hold {rows} runs, the plan has {}: duplicated or foreign parts", m.plan.runs),
            ));
        }
    }
    let runs = scan(dir.join(schema::table_file(RUNS)))?;
    let keys = in_blocks(dir, RUNS, &m, "checking run keys", |lf| {
        lf.select([col("point"), col("replicate")]).unique(None, UniqueKeepStrategy::Any)
    })?;
    if keys.height() as u64 != m.plan.runs {
        return Err(Error::file(
            dir.join("parts"),
            "duplicated runs (the same point and replicate twice): remove the duplicated chunk folders",
        ));
    }
    // Parameter columns are every runs column between `seed` and `rule`.
    let names: Vec<String> =
        runs.clone().collect_schema().map_err(pl("reading schema"))?.iter_names().map(|n| n.to_string()).collect();
    let lo = names.iter().position(|n| n == "seed").expect("seed column") + 1;
    let hi = names.iter().position(|n| n == "rule").expect("rule column");
    let mut aggs: Vec<Expr> = names[lo..hi].iter().map(|n| col(n.as_str()).first()).collect();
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
    let points = in_blocks(dir, RUNS, &m, "aggregating points", |lf| {
        lf.group_by([col("point")])
            .agg(aggs.clone())
            .with_columns([
                p().alias("success_rate"),
                clamp(centre() - half(), lit(0.0), p()).alias("success_lo"),
                clamp(centre() + half(), p(), lit(1.0)).alias("success_hi"),
            ])
            .sort(["point"], Default::default())
    })?;
    let converged: f64 =
        points.column("converged").map_err(pl("points"))?.as_materialized_series().sum::<f64>().unwrap_or(0.0);
    let diverged: f64 =
        points.column("diverged").map_err(pl("points"))?.as_materialized_series().sum::<f64>().unwrap_or(0.0);
    write_frame(dir, POINTS, points, &m.spec_hash)?;
    let e = || col("errors").cast(DataType::Float64);
    let summary = in_blocks(dir, crate::schema::CURVES, &m, "aggregating curves", |lf| {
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
    })?;
    write_frame(dir, CURVE_SUMMARY, summary, &m.spec_hash)?;
    Ok(MergeSummary { runs: m.plan.runs, converged: converged as u64, diverged: diverged as u64 })
}
