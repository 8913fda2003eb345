//! Chunk parts: the per-run tables of one chunk, written as Parquet files into a temporary
//! folder that is fsynced and renamed into `parts/cNNNNNN` when complete, so a crash keeps every
//! finished chunk and never leaves a half-written one.

use super::columns::{ParamCol, adapting, build};
use super::integrity::ChunkStamp;
use crate::error::{Error, Result};
use crate::run::{CurvePoint, Outcome};
use crate::schema::{self, BINDINGS, CHUNK_STAMP, CURVES, PARTS_DIR, RUNS, SNAPSHOTS, col};
use crate::spec::PointConfig;
use polars::prelude::*;
use std::path::{Path, PathBuf};

/// One finished run, with what its observers recorded.
#[derive(Debug, Clone)]
pub struct RunRecord {
    pub point: u32,
    pub replicate: u32,
    pub seed: u64,
    pub rule: &'static str,
    pub outcome: Outcome,
    pub curve: Vec<CurvePoint>,
    pub snapshots: Vec<(u64, faer::Mat<f64>)>,
}

pub fn chunk_dir(dir: &Path, chunk: u64) -> PathBuf {
    dir.join(PARTS_DIR).join(format!("c{chunk:06}"))
}

/// The chunk id of a part folder name, if it is one.
pub fn parse_chunk_name(name: &str) -> Option<u64> {
    name.strip_prefix('c').filter(|s| s.len() == 6).and_then(|s| s.parse().ok())
}

/// Metadata every Parquet file carries.
pub fn metadata(spec_hash: &str) -> KeyValueMetadata {
    KeyValueMetadata::from_static(vec![
        (schema::META_SPEC_HASH.into(), spec_hash.into()),
        (schema::META_ENGINE.into(), super::manifest::ENGINE_VERSION.into()),
        (schema::META_COMMIT.into(), super::manifest::git_commit().into()),
        (schema::META_RNG.into(), schema::RNG_NAME.into()),
    ])
}

/// Writes a part as LZ4 Parquet (cheap to write and read back; the merged tables are zstd) with
/// the sweep's metadata, not yet fsynced (see [`WrittenChunk::commit`]).
pub fn write_parquet(path: &Path, df: &mut DataFrame, spec_hash: &str) -> Result<()> {
    let res = (|| -> PolarsResult<()> {
        let f = std::fs::File::create(path)?;
        // Buffered: the writer emits many small pieces (page and thrift headers), and the
        // footer's flush reports any write error.
        ParquetWriter::new(std::io::BufWriter::with_capacity(1 << 20, &f))
            .with_compression(ParquetCompression::Lz4Raw)
            .with_key_value_metadata(Some(metadata(spec_hash)))
            .finish(df)?;
        Ok(())
    })();
    res.map_err(|e| Error::polars(format!("writing {}", path.display()), e))
}

/// Writes and reads back a tiny Parquet table in memory, once a process, on a thread of its own:
/// Polars' first write sets up its thread pool and codecs (about 6.5 ms here: 8 of the 10 ms of
/// a 100-run chunk's first write), which would otherwise hold up the first chunk after its
/// runs. Started before the sweep's own set-up, it runs beside it. It touches no file.
pub fn warm_up_in_background() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        // Best effort: where no thread can be started, the first chunk pays for it as before.
        let _ = std::thread::Builder::new().name("parquet-warm-up".into()).spawn(|| {
            let Ok(mut df) = frame(vec![Column::new(col::SEED.into(), &[0u64, 1])]) else { return };
            let mut buf = Vec::new();
            if ParquetWriter::new(&mut buf).with_compression(ParquetCompression::Lz4Raw).finish(&mut df).is_ok() {
                let _ = ParquetReader::new(std::io::Cursor::new(buf)).finish();
            }
        });
    });
}

fn frame(columns: Vec<Column>) -> PolarsResult<DataFrame> {
    let height = columns.first().map_or(0, |c| c.len());
    DataFrame::new(height, columns)
}

/// The four per-run tables of a chunk.
pub fn chunk_frames(
    records: &[RunRecord],
    params: &[ParamCol],
    configs: &[PointConfig],
) -> PolarsResult<Vec<(&'static str, DataFrame)>> {
    let widths = adapting(configs);
    Ok(vec![
        (RUNS, runs_frame(records, params, configs, widths)?),
        (CURVES, curves_frame(records, widths)?),
        (SNAPSHOTS, snapshots_frame(records)?),
        (BINDINGS, bindings_frame(records)?),
    ])
}

/// One row per run: its keys, parameters and outcome (and its final widths with `widths`).
fn runs_frame(
    records: &[RunRecord],
    params: &[ParamCol],
    configs: &[PointConfig],
    widths: bool,
) -> PolarsResult<DataFrame> {
    let points: Vec<u32> = records.iter().map(|r| r.point).collect();
    let mut cols = vec![
        Column::new(col::POINT.into(), &points),
        Column::new(col::REPLICATE.into(), records.iter().map(|r| r.replicate).collect::<Vec<u32>>()),
        Column::new(col::SEED.into(), records.iter().map(|r| r.seed).collect::<Vec<u64>>()),
    ];
    cols.extend(build(params, configs, &points));
    let o = |f: fn(&Outcome) -> Option<u64>| records.iter().map(|r| f(&r.outcome)).collect::<Vec<Option<u64>>>();
    cols.extend([
        Column::new(col::RULE.into(), records.iter().map(|r| r.rule).collect::<Vec<&str>>()),
        Column::new(col::STATUS.into(), records.iter().map(|r| r.outcome.status.name()).collect::<Vec<&str>>()),
        Column::new(
            col::FINAL_ERRORS.into(),
            records.iter().map(|r| r.outcome.final_errors.map(|e| e as u32)).collect::<Vec<Option<u32>>>(),
        ),
        Column::new(col::FIRST_ZERO_TRIAL.into(), o(|x| x.first_zero_trial)),
        Column::new(col::SETTLE_TRIAL.into(), o(|x| x.settle_trial)),
        Column::new(
            col::MAPPING_ACCURACY.into(),
            records.iter().map(|r| r.outcome.mapping_accuracy).collect::<Vec<Option<f64>>>(),
        ),
        Column::new(col::TRIALS.into(), records.iter().map(|r| r.outcome.trials).collect::<Vec<u64>>()),
        Column::new(col::EVENTS.into(), records.iter().map(|r| r.outcome.events).collect::<Vec<u64>>()),
    ]);
    if widths {
        let f = |f: fn(&Outcome) -> f64| records.iter().map(|r| f(&r.outcome)).collect::<Vec<f64>>();
        cols.push(Column::new(col::FINAL_SIGMA_T.into(), f(|o| o.sigma_t)));
        cols.push(Column::new(col::FINAL_SIGMA_O.into(), f(|o| o.sigma_o)));
    }
    frame(cols)
}

/// One row per curve point of each run (with its widths with `widths`).
fn curves_frame(records: &[RunRecord], widths: bool) -> PolarsResult<DataFrame> {
    let (mut cp, mut cr, mut ct, mut ce) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let (mut st, mut so) = (Vec::new(), Vec::new());
    for r in records {
        for c in &r.curve {
            cp.push(r.point);
            cr.push(r.replicate);
            ct.push(c.trial);
            ce.push(c.errors as u32);
            if widths {
                st.push(c.sigma_t);
                so.push(c.sigma_o);
            }
        }
    }
    let mut cols = vec![
        Column::new(col::POINT.into(), cp),
        Column::new(col::REPLICATE.into(), cr),
        Column::new(col::TRIAL.into(), ct),
        Column::new(col::ERRORS.into(), ce),
    ];
    if widths {
        cols.push(Column::new(col::SIGMA_T.into(), st));
        cols.push(Column::new(col::SIGMA_O.into(), so));
    }
    frame(cols)
}

/// One row per weight of each snapshot.
fn snapshots_frame(records: &[RunRecord]) -> PolarsResult<DataFrame> {
    let (mut sp, mut sr, mut st, mut si, mut sj, mut sw) = (vec![], vec![], vec![], vec![], vec![], vec![]);
    for r in records {
        for (t, w) in &r.snapshots {
            for i in 0..w.nrows() {
                for j in 0..w.ncols() {
                    sp.push(r.point);
                    sr.push(r.replicate);
                    st.push(*t);
                    si.push(i as u32);
                    sj.push(j as u32);
                    sw.push(w[(i, j)]);
                }
            }
        }
    }
    frame(vec![
        Column::new(col::POINT.into(), sp),
        Column::new(col::REPLICATE.into(), sr),
        Column::new(col::TRIAL.into(), st),
        Column::new(col::I.into(), si),
        Column::new(col::J.into(), sj),
        Column::new(col::W.into(), sw),
    ])
}

/// One row per true pair of each run, with its binding trial.
fn bindings_frame(records: &[RunRecord]) -> PolarsResult<DataFrame> {
    let (mut bp, mut br, mut bi, mut bj, mut bt) = (vec![], vec![], vec![], vec![], vec![]);
    for r in records {
        for &(i, j, t) in &r.outcome.bindings {
            bp.push(r.point);
            br.push(r.replicate);
            bi.push(i as u32);
            bj.push(j as u32);
            bt.push(t);
        }
    }
    frame(vec![
        Column::new(col::POINT.into(), bp),
        Column::new(col::REPLICATE.into(), br),
        Column::new(col::I.into(), bi),
        Column::new(col::J.into(), bj),
        Column::new(col::BINDING_TRIAL.into(), bt),
    ])
}

/// A chunk's parts written into their temporary folder, not yet durable nor in place.
#[derive(Debug)]
pub struct WrittenChunk {
    tmp: PathBuf,
    final_dir: PathBuf,
    files: Vec<PathBuf>,
}

/// Writes a chunk's part files and its `chunk.toml` into a temporary folder beside its place;
/// [`WrittenChunk::commit`] then makes them durable and moves them into place. The two steps
/// are apart so that the fsyncs, which take most of a chunk's writing time, can wait on another
/// thread while the next chunk is encoded.
pub fn write_chunk_files(
    dir: &Path,
    chunk: u64,
    spec_hash: &str,
    frames: Vec<(&'static str, DataFrame)>,
) -> Result<WrittenChunk> {
    let final_dir = chunk_dir(dir, chunk);
    let tmp = dir.join(PARTS_DIR).join(format!(".tmp-c{chunk:06}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&tmp);
    std::fs::create_dir_all(&tmp).map_err(|e| Error::file(&tmp, format!("cannot create: {e}")))?;
    let mut files = Vec::new();
    for (name, mut df) in frames {
        let path = tmp.join(schema::table_file(name));
        write_parquet(&path, &mut df, spec_hash)?;
        files.push(path);
    }
    // The seal: every part's SHA-256, so that a changed byte is found before it is merged.
    let stamp = tmp.join(CHUNK_STAMP);
    let sealed = ChunkStamp::seal(spec_hash, chunk, &files)?.render();
    std::fs::write(&stamp, sealed).map_err(|e| Error::file(&stamp, format!("cannot write: {e}")))?;
    files.push(stamp);
    Ok(WrittenChunk { tmp, final_dir, files })
}

impl WrittenChunk {
    /// Fsyncs the chunk's files and folder, then renames the folder into place (and fsyncs
    /// `parts/`): a crash at any point leaves either no chunk or a whole one.
    pub fn commit(self) -> Result<()> {
        for f in &self.files {
            std::fs::File::open(f)
                .and_then(|f| f.sync_all())
                .map_err(|e| Error::file(f, format!("cannot sync: {e}")))?;
        }
        if let Ok(d) = std::fs::File::open(&self.tmp) {
            let _ = d.sync_all();
        }
        std::fs::rename(&self.tmp, &self.final_dir).map_err(|e| {
            let _ = std::fs::remove_dir_all(&self.tmp);
            Error::file(&self.final_dir, format!("cannot move the finished chunk into place: {e}"))
        })?;
        if let Some(parts) = self.final_dir.parent()
            && let Ok(d) = std::fs::File::open(parts)
        {
            let _ = d.sync_all();
        }
        Ok(())
    }
}

/// The spec hash recorded in a chunk folder.
pub fn chunk_hash(path: &Path) -> Option<String> {
    ChunkStamp::read(path).ok().map(|s| s.spec_hash)
}

/// Why chunk folder `path` (chunk `chunk` of the sweep of `spec_hash`) cannot be merged: its
/// seal is missing or damaged, belongs to another spec or chunk, or a part is missing or changed.
/// `Err` names the file. Chunks sealed before checksums (no `sha256` table) are checked for
/// their parts' presence only.
pub fn verify_chunk(path: &Path, spec_hash: &str, chunk: u64) -> std::result::Result<(), (PathBuf, String)> {
    let stamp_path = path.join(CHUNK_STAMP);
    let stamp =
        ChunkStamp::read(path).map_err(|why| (stamp_path.clone(), format!("incomplete chunk folder: {why}")))?;
    if stamp.spec_hash != spec_hash {
        let (got, want) = (crate::tableio::short_hash(&stamp.spec_hash, 12), crate::tableio::short_hash(spec_hash, 12));
        return Err((stamp_path, format!("belongs to another spec (hash {got}), not {want}")));
    }
    if stamp.chunk != chunk {
        return Err((stamp_path, format!("is sealed as chunk {}, not {chunk} (a copied chunk folder)", stamp.chunk)));
    }
    let names: Vec<String> = schema::PART_TABLES.iter().map(|t| schema::table_file(t)).collect();
    if stamp.sha256.is_empty() {
        return match names.iter().map(|n| path.join(n)).find(|f| !f.exists()) {
            Some(f) => Err((f, "missing part file".into())),
            None => Ok(()),
        };
    }
    stamp.verify(path, &names)
}
