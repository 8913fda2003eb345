//! The one Parquet writer and reader of the engine: codecs (LZ4 for chunk parts, zstd for final
//! tables), row groups, the key-value metadata every file carries, and reading back. Every error
//! names the file, and a damaged file never panics: polars' decoder can panic on bytes it does
//! not expect, so decoding runs behind `catch_unwind` and a panic becomes an error that names
//! the file.

use super::manifest::{ENGINE_VERSION, git_commit};
use crate::error::{Error, Result};
use crate::schema::{self, col};
use polars::prelude::*;
use std::path::{Path, PathBuf};

/// How a table is compressed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Codec {
    /// Chunk parts: LZ4, cheap to write and read back.
    Part,
    /// Final tables: zstd.
    Final,
}

impl Codec {
    fn compression(self) -> ParquetCompression {
        match self {
            Codec::Part => ParquetCompression::Lz4Raw,
            Codec::Final => ParquetCompression::Zstd(None),
        }
    }
}

/// The buffer between a writer and its file: the writer emits many small pieces (page and
/// thrift headers), and the footer's flush reports any write error.
const WRITE_BUFFER: usize = 1 << 20;

/// The metadata every Parquet file carries, as (key, value): the spec hash, engine version, git
/// commit and RNG, and the spec's text where the writer knows it (final tables of a folder).
fn entries(spec_hash: &str, spec: Option<&str>) -> Vec<(String, String)> {
    let mut kv = vec![
        (schema::META_SPEC_HASH.to_string(), spec_hash.to_string()),
        (schema::META_ENGINE.to_string(), ENGINE_VERSION.to_string()),
        (schema::META_COMMIT.to_string(), git_commit().to_string()),
        (schema::META_RNG.to_string(), schema::RNG_NAME.to_string()),
    ];
    if let Some(text) = spec {
        kv.push((schema::META_SPEC.to_string(), text.to_string()));
    }
    kv
}

/// The file's key-value metadata: [`entries`], and the Arrow schema of `df` (`ARROW:schema`,
/// which polars would write without them) carrying the same entries as the schema's own
/// metadata, which is what `pyarrow.parquet.read_schema(f).metadata` and polars show.
pub(crate) fn metadata(df: &DataFrame, spec_hash: &str, spec: Option<&str>) -> KeyValueMetadata {
    use base64::Engine as _;
    use polars_arrow::io::ipc::write::{default_ipc_fields, schema_to_bytes};
    let kv = entries(spec_hash, spec);
    let arrow = df.schema().to_arrow(CompatLevel::newest());
    let meta: polars_arrow::datatypes::Metadata =
        kv.iter().map(|(k, v)| (k.as_str().into(), v.as_str().into())).collect();
    let bytes = schema_to_bytes(&arrow, &default_ipc_fields(arrow.iter_values()), Some(&meta));
    // The legacy IPC framing arrow readers expect: a continuation marker and the length.
    let mut framed = Vec::with_capacity(bytes.len() + 8);
    framed.extend_from_slice(&[255u8; 4]);
    framed.extend_from_slice(&(bytes.len() as u32).to_le_bytes());
    framed.extend_from_slice(&bytes);
    let mut all = vec![(ARROW_SCHEMA.to_string(), base64::engine::general_purpose::STANDARD.encode(&framed))];
    all.extend(kv);
    KeyValueMetadata::from_static(all)
}

/// The key of the Arrow schema in a Parquet file's key-value metadata.
const ARROW_SCHEMA: &str = "ARROW:schema";

/// A writer of `df` with `codec` and the metadata of the sweep of `spec_hash` (and `spec`).
fn writer<W: std::io::Write>(
    w: W,
    codec: Codec,
    df: &DataFrame,
    spec_hash: &str,
    spec: Option<&str>,
) -> ParquetWriter<W> {
    ParquetWriter::new(w)
        .with_compression(codec.compression())
        .with_key_value_metadata(Some(metadata(df, spec_hash, spec)))
}

fn pl(ctx: &str) -> impl FnOnce(PolarsError) -> Error + '_ {
    move |e| Error::polars(ctx.to_string(), e)
}

/// Writes a chunk part at `path` (LZ4, one row group), not yet fsynced (see
/// [`super::parts::WrittenChunk::commit`]).
pub fn write_part(path: &Path, df: &mut DataFrame, spec_hash: &str) -> Result<()> {
    let res = (|| -> PolarsResult<()> {
        let f = std::fs::File::create(path)?;
        let w = writer(std::io::BufWriter::with_capacity(WRITE_BUFFER, &f), Codec::Part, df, spec_hash, None);
        w.finish(df)?;
        Ok(())
    })();
    res.map_err(|e| Error::polars(format!("writing {}", path.display()), e))
}

/// Writes a final table at `path` in one go (zstd), atomically and durably; `spec` is the
/// spec's text its metadata records.
pub(crate) fn write_final(path: &Path, df: &mut DataFrame, spec_hash: &str, spec: Option<&str>) -> Result<()> {
    df.rechunk_mut();
    crate::fsutil::write_atomic(path, |w| {
        let wr = writer(w, Codec::Final, df, spec_hash, spec);
        wr.finish(df).map(|_| ()).map_err(|e| std::io::Error::other(one_line(&e)))
    })
}

/// Writes and reads back a tiny Parquet table in memory, once a process, on a thread of its own:
/// Polars' first write sets up its thread pool and codecs (about 6.5 ms here: 8 of the 10 ms of
/// a 100-run chunk's first write), which would otherwise hold up the first chunk after its
/// runs. Started before the sweep's own set-up, it runs beside it. It touches no file.
pub(crate) fn warm_up_in_background() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        // Best effort: where no thread can be started, the first chunk pays for it as before.
        let _ = std::thread::Builder::new().name("parquet-warm-up".into()).spawn(|| {
            let Ok(mut df) = DataFrame::new(2, vec![Column::new(col::SEED.into(), &[0u64, 1])]) else { return };
            let mut buf = Vec::new();
            if ParquetWriter::new(&mut buf).with_compression(Codec::Part.compression()).finish(&mut df).is_ok() {
                let _ = ParquetReader::new(std::io::Cursor::new(buf)).finish();
            }
        });
    });
}

/// A final table written in batches: they go to a temporary file beside it that is fsynced
/// ([`TableWriter::seal`]) and renamed into place ([`TableWriter::place`]) only when the whole
/// table is written; dropped before, the temporary file is removed.
pub(crate) struct TableWriter {
    tmp: PathBuf,
    out: PathBuf,
    file: std::fs::File,
    writer: Option<polars::io::parquet::write::BatchedWriter<std::io::BufWriter<std::fs::File>>>,
    /// Rows waiting for their row group: parts are small, and the writer keeps metadata per
    /// row group until the footer, so one row group per part would grow with the sweep.
    queued: Option<DataFrame>,
    hash: String,
    /// The folder's recorded spec text, for the table's metadata.
    spec: Option<String>,
}

/// The size of a merged table's row groups in memory (about 8 MB).
const ROW_GROUP_BYTES: usize = 8 << 20;

impl TableWriter {
    /// A writer of table `table` of the folder `dir`, for the sweep of `spec_hash`.
    pub(crate) fn new(dir: &Path, table: &str, spec_hash: &str) -> Result<Self> {
        let out = dir.join(schema::table_file(table));
        let tmp = dir.join(format!(".{}.tmp{}", schema::table_file(table), std::process::id()));
        crate::fsutil::track(&tmp);
        let file = std::fs::File::create(&tmp).map_err(|e| Error::file(&tmp, e))?;
        // The folder's manifest holds the spec as recorded; its checks are the merge's.
        let spec = super::manifest::Manifest::read(dir).ok().flatten().map(|m| m.spec);
        Ok(Self { tmp, out, file, writer: None, queued: None, hash: spec_hash.to_string(), spec })
    }

    /// Queues `df`; a row group is written once the queue holds [`ROW_GROUP_BYTES`].
    pub(crate) fn write(&mut self, df: &DataFrame) -> Result<()> {
        match self.queued.as_mut() {
            None => self.queued = Some(df.clone()),
            Some(q) => {
                q.vstack_mut(df).map_err(pl("queueing a row group"))?;
            }
        }
        if self.queued.as_ref().is_some_and(|q| q.estimated_size() >= ROW_GROUP_BYTES) {
            self.flush()?;
        }
        Ok(())
    }

    /// Writes the queued rows as one row group (starting the file with their schema).
    fn flush(&mut self) -> Result<()> {
        let Some(mut q) = self.queued.take() else { return Ok(()) };
        if self.writer.is_none() {
            let f = self.file.try_clone().map_err(|e| Error::file(&self.tmp, e))?;
            self.writer = Some(
                writer(
                    std::io::BufWriter::with_capacity(WRITE_BUFFER, f),
                    Codec::Final,
                    &q,
                    &self.hash,
                    self.spec.as_deref(),
                )
                .batched(q.schema())
                .map_err(pl("starting a merged table"))?,
            );
        }
        if q.height() > 0 {
            q.rechunk_mut();
            self.writer.as_mut().expect("writer").write_batch(&q).map_err(pl("writing a merged table"))?;
        }
        Ok(())
    }

    /// Writes the footer and makes the temporary file durable.
    pub(crate) fn seal(&mut self) -> Result<()> {
        self.flush()?;
        let w = self.writer.take().ok_or_else(|| Error::file(&self.out, "nothing to write"))?;
        w.finish().map_err(pl("finishing a merged table"))?;
        self.file.sync_all().map_err(|e| Error::file(&self.tmp, e))
    }

    /// Moves the sealed file into place.
    pub(crate) fn place(self) -> Result<()> {
        std::fs::rename(&self.tmp, &self.out).map_err(|e| Error::file(&self.out, e))
    }
}

impl Drop for TableWriter {
    fn drop(&mut self) {
        // Gone after a successful rename; removes the temporary file of a failed write.
        let _ = std::fs::remove_file(&self.tmp);
        crate::fsutil::untrack(&self.tmp);
    }
}

/// Reads the whole Parquet file at `path`, a regular file (see [`crate::fsutil::read_regular`]),
/// unverified: a chunk's part once its seal is checked. A folder's final tables are read through
/// [`super::tables::Sealed`], which checks them.
pub(crate) fn read(path: &Path) -> Result<DataFrame> {
    decode(path, crate::fsutil::read_regular(path, super::seal::FILE_LIMIT)?)
}

/// Decodes the Parquet file `bytes`, read from `path`.
pub(crate) fn decode(path: &Path, bytes: Vec<u8>) -> Result<DataFrame> {
    let bytes = std::io::Cursor::new(bytes);
    let decoded = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| ParquetReader::new(bytes).finish()));
    match decoded {
        Ok(Ok(df)) => Ok(df),
        Ok(Err(e)) => Err(Error::file(path, format!("not a readable Parquet table ({})", one_line(&e)))),
        Err(_) => Err(Error::file(path, "damaged Parquet table (the decoder failed on it)")),
    }
}

/// The spec hash a Parquet file's metadata records, if it is a readable regular file with one.
pub(crate) fn spec_hash_of(path: &Path) -> Option<String> {
    let (f, _) = crate::fsutil::open_regular(path, super::seal::FILE_LIMIT).ok()?;
    let md = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| ParquetReader::new(f).get_metadata().cloned()));
    let md = md.ok()?.ok()?;
    let kv = md.key_value_metadata().iter().flatten().find(|k| k.key == schema::META_SPEC_HASH)?;
    kv.value.clone()
}

/// A polars error on one line, for messages.
pub(crate) fn one_line(e: &PolarsError) -> String {
    e.to_string().lines().map(str::trim).filter(|l| !l.is_empty()).collect::<Vec<_>>().join(" ")
}

/// A table of a sweep folder and the file it came from, which every error about it names.
pub(crate) struct Table {
    pub(crate) path: PathBuf,
    pub(crate) df: DataFrame,
}

impl std::ops::Deref for Table {
    type Target = DataFrame;
    fn deref(&self) -> &DataFrame {
        &self.df
    }
}

impl Table {
    /// The column `name` cast to `to`; an error naming the file and the column otherwise.
    fn cast(&self, name: &str, to: &DataType) -> Result<Column> {
        let bad = |why: String| {
            Error::file(
                &self.path,
                format!(
                    "column `{name}` {why}; the table is damaged or from another engine version: run its sweep again into a fresh folder"
                ),
            )
        };
        let c = self.df.column(name).map_err(|_| bad("is missing".into()))?;
        c.cast(to).map_err(|_| bad(format!("is not readable as {to}")))
    }

    /// A column as f64 values (nulls as None).
    pub(crate) fn f64s(&self, name: &str) -> Result<Vec<Option<f64>>> {
        let c = self.cast(name, &DataType::Float64)?;
        Ok(c.f64().map_err(|e| Error::polars(name, e))?.iter().collect())
    }

    /// A column as u64 values (nulls, and values that are no u64, as None).
    pub(crate) fn u64s(&self, name: &str) -> Result<Vec<Option<u64>>> {
        let c = self.cast(name, &DataType::UInt64)?;
        Ok(c.u64().map_err(|e| Error::polars(name, e))?.iter().collect())
    }

    /// A column as strings (nulls as "").
    pub(crate) fn strs(&self, name: &str) -> Result<Vec<String>> {
        let c = self.cast(name, &DataType::String)?;
        Ok(c.str().map_err(|e| Error::polars(name, e))?.iter().map(|s| s.unwrap_or("").to_string()).collect())
    }

    pub(crate) fn has(&self, name: &str) -> bool {
        self.df.get_column_names().iter().any(|n| n.as_str() == name)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame(seeds: &[u64]) -> DataFrame {
        DataFrame::new(seeds.len(), vec![Column::new(col::SEED.into(), seeds)]).unwrap()
    }

    /// A part, a final table written at once and one written in batches read back as written,
    /// each with the sweep's spec hash in its metadata.
    #[test]
    fn every_writer_reads_back_with_its_metadata() {
        let d = tempfile::tempdir().unwrap();
        let part = d.path().join("part.parquet");
        write_part(&part, &mut frame(&[1, 2, 3]), "h1").unwrap();
        assert!(read(&part).unwrap().equals(&frame(&[1, 2, 3])));
        assert_eq!(spec_hash_of(&part).as_deref(), Some("h1"));

        let fin = d.path().join("final.parquet");
        write_final(&fin, &mut frame(&[4]), "h2", Some("name = \"t\"")).unwrap();
        assert!(read(&fin).unwrap().equals(&frame(&[4])));
        assert_eq!(spec_hash_of(&fin).as_deref(), Some("h2"));
        // The Arrow schema readers build the table's schema from carries the metadata too.
        let f = std::fs::File::open(&fin).unwrap();
        let md = ParquetReader::new(f).get_metadata().cloned().unwrap();
        let kv = md.key_value_metadata().clone().unwrap_or_default();
        let arrow = kv.iter().filter(|k| k.key == ARROW_SCHEMA).filter_map(|k| k.value.clone()).collect::<Vec<_>>();
        assert_eq!(arrow.len(), 1, "one Arrow schema in {:?}", kv.iter().map(|k| &k.key).collect::<Vec<_>>());
        use base64::Engine as _;
        let bytes = base64::engine::general_purpose::STANDARD.decode(&arrow[0]).unwrap();
        let (schema, _, meta) = polars_arrow::io::ipc::read::deserialize_schema(&bytes[8..]).unwrap();
        assert!(schema.get(col::SEED).is_some());
        let meta = meta.expect("the Arrow schema's own metadata");
        let get = |k: &str| meta.get(k).map(|v| v.to_string());
        assert_eq!(get(schema::META_SPEC_HASH).as_deref(), Some("h2"));
        assert_eq!(get(schema::META_SPEC).as_deref(), Some("name = \"t\""));
        assert_eq!(get(schema::META_COMMIT).as_deref(), Some(git_commit()));

        let mut w = TableWriter::new(d.path(), schema::RUNS, "h3").unwrap();
        w.write(&frame(&[5, 6])).unwrap();
        w.write(&frame(&[7])).unwrap();
        w.seal().unwrap();
        w.place().unwrap();
        let path = d.path().join(schema::table_file(schema::RUNS));
        let t = Table { df: read(&path).unwrap(), path };
        assert!(t.equals(&frame(&[5, 6, 7])));
        assert_eq!(t.u64s(col::SEED).unwrap(), vec![Some(5), Some(6), Some(7)]);
        assert_eq!(spec_hash_of(&t.path).as_deref(), Some("h3"));
    }

    /// A batched table dropped before it is placed leaves no file, not even its temporary.
    #[test]
    fn an_unplaced_table_leaves_nothing() {
        let d = tempfile::tempdir().unwrap();
        let mut w = TableWriter::new(d.path(), schema::POINTS, "h").unwrap();
        w.write(&frame(&[1])).unwrap();
        drop(w);
        assert_eq!(std::fs::read_dir(d.path()).unwrap().count(), 0);
    }

    /// A file that is no Parquet is an error naming it, not a panic.
    #[test]
    fn a_damaged_table_is_an_error_naming_the_file() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("runs.parquet");
        std::fs::write(&p, b"PAR1 not really PAR1").unwrap();
        let e = read(&p).unwrap_err().to_string();
        assert!(e.starts_with(&p.display().to_string()), "{e}");
    }
}
