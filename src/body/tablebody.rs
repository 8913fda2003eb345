//! A body given as files (`[body] kind = "table"`, the contract of issue 23): a `body.toml`
//! naming its event table (CSV or Parquet `i,j,p`), its truth, each layer's topology and a
//! provenance record, read once, validated with one-line errors, and hashed (SHA-256 per file).
//!
//! **A sum below 1.** The table's probabilities are per double-touching trial; where they sum
//! to less than 1, the remaining share of trials touch nothing and so produce nothing: the event
//! table path counts them as trials without an event. The per-trial paths (`no_occlusion =
//! "decay"`, `run --direct`) draw touches only, so they refuse such a table
//! ([`TableBody::check_needs`]).

use super::table::MAX_NODES;
use super::table::{EventTable, Truth};
use crate::error::{Error, Result};
use rand::{Rng, RngExt};
use serde::Deserialize;
use sha2::{Digest, Sha256};
use std::collections::{BTreeMap, HashMap};
use std::io::Read;
use std::path::{Path, PathBuf};

/// The `format` of a table body's `body.toml`.
pub(crate) const FORMAT: &str = "crossanchor-table-body/1";
/// The manifest's file name in a body folder.
pub(crate) const MANIFEST: &str = "body.toml";
/// The largest file a table body may name, in bytes (a 4096 x 4096 table as CSV is about 0.5 GB).
pub(crate) const MAX_FILE_BYTES: u64 = 1 << 30;
/// A table may sum above 1 by at most this (rounding in the writer).
pub(crate) const SUM_TOLERANCE: f64 = 1e-9;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawManifest {
    format: String,
    name: String,
    nt: i64,
    no: i64,
    events: String,
    truth: String,
    #[serde(default)]
    description: String,
    topology: RawTopology,
    #[serde(default)]
    provenance: toml::Table,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawTopology {
    t: RawLayer,
    o: RawLayer,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawLayer {
    grid: Option<Vec<i64>>,
    neighbours: Option<String>,
}

/// Which nodes of a layer are neighbours.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) enum Layout {
    /// `rows x cols` nodes in row-major order (node = row * cols + col).
    Grid { rows: usize, cols: usize },
    /// Each node's neighbours (symmetric), from a `node,neighbour` file.
    Neighbours(Vec<Vec<usize>>),
}

impl Layout {
    /// The grid shape `(cols, rows)`, for a grid.
    pub(crate) fn grid(&self) -> Option<(usize, usize)> {
        match self {
            Layout::Grid { rows, cols } => Some((*cols, *rows)),
            Layout::Neighbours(_) => None,
        }
    }
}

/// A validated table body.
#[derive(Debug, Clone)]
pub struct TableBody {
    /// Its `body.toml`, absolute.
    pub(crate) manifest: PathBuf,
    pub(crate) name: String,
    pub(crate) description: String,
    pub(crate) table: EventTable,
    pub(crate) truth: Truth,
    /// The double-touching and self-occlusion layers' topology.
    pub(crate) layouts: (Layout, Layout),
    pub(crate) provenance: toml::Table,
    /// Each file's SHA-256 (hex), by its name in `body.toml` (and `body.toml` by its own name).
    pub(crate) sha256: BTreeMap<String, String>,
    /// The cumulative probabilities of the trial outcomes `outcomes`, for direct-mode draws.
    cdf: Vec<f64>,
    outcomes: Vec<(usize, Option<usize>)>,
}

impl PartialEq for TableBody {
    /// The same files (by path and content).
    fn eq(&self, other: &Self) -> bool {
        self.manifest == other.manifest && self.sha256 == other.sha256
    }
}

impl TableBody {
    pub(crate) fn nodes(&self) -> (usize, usize) {
        (self.table.nt, self.table.no)
    }

    /// Both layers' grids `(cols, rows)` for the topographic adapter, unless a layer is a
    /// neighbour list.
    pub(crate) fn grids(&self) -> Option<((usize, usize), (usize, usize))> {
        Some((self.layouts.0.grid()?, self.layouts.1.grid()?))
    }

    /// The share of trials with a touch: the sum of the table.
    pub(crate) fn touch_probability(&self) -> f64 {
        self.table.p.iter().chain(&self.table.p_none).sum()
    }

    /// Fails when a run needs what this table does not give: `topographic` adaptation needs
    /// grid layers, and the per-trial paths (`no_occlusion = "decay"`, `direct`) a table that
    /// sums to 1.
    pub(crate) fn check_needs(&self, needs: Needs) -> Result<()> {
        if needs.grid_layers && self.grids().is_none() {
            return Err(Error::config(
                "learner.adapt",
                format!(
                    "topographic adaptation reads grid layers, and the table body {} gives a neighbour list; give its layers a grid, or use adapt = \"anneal\" or \"none\"",
                    self.manifest.display()
                ),
            ));
        }
        let sum = self.touch_probability();
        if let Some(key) = needs.per_trial.filter(|_| sum < 1.0 - SUM_TOLERANCE) {
            return Err(Error::config(
                key,
                format!(
                    "the table of {} sums to {sum}: its other {:.3e} of trials touch nothing, which trial-by-trial runs (no_occlusion = \"decay\", --direct) cannot draw; use no_occlusion = \"skip\" without --direct, or a table that sums to 1",
                    self.manifest.display(),
                    1.0 - sum
                ),
            ));
        }
        Ok(())
    }

    /// One trial drawn from the table (direct mode): `(t-node, Some(o-node))` with an occlusion.
    pub(crate) fn sample_trial<R: Rng + ?Sized>(&self, rng: &mut R) -> (usize, Option<usize>) {
        let total = *self.cdf.last().expect("a table body has a touch");
        let u = rng.random::<f64>() * total;
        let k = self.cdf.partition_point(|&c| c <= u).min(self.outcomes.len() - 1);
        self.outcomes[k]
    }
}

/// What a run asks of its body beyond the event table (a table body may not give it).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct Needs {
    /// Grid layers (what `adapt = "topographic"` reads).
    pub(crate) grid_layers: bool,
    /// The key of a trial-by-trial path (`--direct`, `learner.no_occlusion = "decay"`), which
    /// needs a table that sums to 1.
    pub(crate) per_trial: Option<&'static str>,
}

/// The hex digits of `bytes`.
pub(crate) fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

/// The bytes of the regular file `path` (symbolic links followed), at most `limit` of them.
/// A FIFO, a device or a folder is refused before it is opened.
pub(crate) fn read_regular(path: &Path, limit: u64) -> Result<Vec<u8>> {
    let not_regular = || Error::file(path, "is not a regular file; a table body names regular files only");
    let meta = std::fs::metadata(path).map_err(|e| Error::file(path, format!("cannot read: {e}")))?;
    if !meta.is_file() {
        return Err(not_regular());
    }
    let f = std::fs::File::open(path).map_err(|e| Error::file(path, format!("cannot open: {e}")))?;
    let meta = f.metadata().map_err(|e| Error::file(path, format!("cannot read: {e}")))?;
    let too_big =
        |n: u64| Error::file(path, format!("is {n} bytes, beyond the limit of {limit} bytes of a table body's file"));
    if !meta.is_file() {
        return Err(not_regular());
    }
    if meta.len() > limit {
        return Err(too_big(meta.len()));
    }
    let mut bytes = Vec::with_capacity(meta.len() as usize);
    f.take(limit + 1).read_to_end(&mut bytes).map_err(|e| Error::file(path, format!("cannot read: {e}")))?;
    if bytes.len() as u64 > limit {
        return Err(too_big(bytes.len() as u64));
    }
    Ok(bytes)
}

/// The `body.toml` of `path`: `path` itself, or `path/body.toml` for a folder.
pub(crate) fn manifest_of(path: &Path) -> PathBuf {
    if path.is_dir() { path.join(MANIFEST) } else { path.to_path_buf() }
}

/// A `body.toml` parse error as one line with its line number.
fn toml_error(path: &Path, src: &str, e: &toml::de::Error) -> Error {
    let msg = e.message().split_whitespace().collect::<Vec<_>>().join(" ");
    match e.span() {
        Some(span) => {
            let line = src[..span.start.min(src.len())].matches('\n').count() + 1;
            Error::Line { path: path.into(), line, msg }
        }
        None => Error::file(path, msg),
    }
}

/// A node count of `body.toml`.
fn count(path: &Path, key: &str, v: i64) -> Result<usize> {
    if !(1..=MAX_NODES as i64).contains(&v) {
        return Err(Error::file(path, format!("{key} must be a whole number from 1 to {MAX_NODES} (got {v})")));
    }
    Ok(v as usize)
}

/// One row of an event table: its place and `(i, j, p)` (32 bytes: a 4,096-node table has
/// 16.8 million rows where it lists every pair).
struct Row {
    at: Place,
    i: i64,
    j: i64,
    p: f64,
}

/// Where a row of an event table stands: a line of a CSV, or a row of a Parquet table.
#[derive(Debug, Clone, Copy)]
enum Place {
    Line(usize),
    Row(usize),
}

impl std::fmt::Display for Place {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Place::Line(k) => write!(f, "line {k}"),
            Place::Row(k) => write!(f, "row {k}"),
        }
    }
}

/// The rows of an events CSV `i,j,p`.
fn csv_events(path: &Path, bytes: Vec<u8>) -> Result<Vec<Row>> {
    let mut out = Vec::new();
    for row in crate::eventlog::csv_rows(path, bytes, &["i", "j", "p"])? {
        let (line, rec) = row?;
        let bad = |msg: String| Error::Line { path: path.into(), line, msg };
        let int =
            |name: &str, s: &str| s.parse::<i64>().map_err(|_| bad(format!("{name} must be an integer, got {s:?}")));
        let p = rec[2].parse::<f64>().map_err(|_| bad(format!("p must be a number, got {:?}", &rec[2])))?;
        out.push(Row { at: Place::Line(line), i: int("i", &rec[0])?, j: int("j", &rec[1])?, p });
    }
    Ok(out)
}

/// The rows of an events Parquet table with columns `i`, `j` (integers) and `p` (a float).
fn parquet_events(path: &Path, bytes: Vec<u8>) -> Result<Vec<Row>> {
    use polars::prelude::*;
    let read = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        ParquetReader::new(std::io::Cursor::new(bytes)).finish()
    }));
    let df = match read {
        Ok(Ok(df)) => df,
        Ok(Err(e)) => {
            return Err(Error::file(path, format!("not a readable Parquet table: {}", one_line(&e.to_string()))));
        }
        Err(_) => return Err(Error::file(path, "damaged Parquet table (the decoder failed on it)")),
    };
    let column = |name: &str, dtype: DataType| -> Result<Series> {
        let c = df.column(name).map_err(|_| {
            Error::file(path, format!("has no column {name:?}; an event table has columns i, j (integers) and p"))
        })?;
        let s = c.as_materialized_series();
        if s.null_count() > 0 {
            return Err(Error::file(path, format!("column {name:?} has empty values")));
        }
        let ok = if dtype == DataType::Float64 { s.dtype().is_primitive_numeric() } else { s.dtype().is_integer() };
        if !ok {
            return Err(Error::file(path, format!("column {name:?} is {}, expected {}", s.dtype(), dtype)));
        }
        s.cast(&dtype).map_err(|e| Error::polars(format!("reading {}", path.display()), e))
    };
    let (i, j, p) = (column("i", DataType::Int64)?, column("j", DataType::Int64)?, column("p", DataType::Float64)?);
    let pl = |e| Error::polars(format!("reading {}", path.display()), e);
    let (i, j, p) = (i.i64().map_err(pl)?, j.i64().map_err(pl)?, p.f64().map_err(pl)?);
    Ok((i.into_no_null_iter().zip(j.into_no_null_iter()).zip(p.into_no_null_iter()))
        .enumerate()
        .map(|(k, ((i, j), p))| Row { at: Place::Row(k), i, j, p })
        .collect())
}

fn one_line(s: &str) -> String {
    s.split_whitespace().collect::<Vec<_>>().join(" ")
}

/// The event table of `rows`, checked: nodes in range, each p in [0, 1], no pair twice, a sum of
/// at most 1 (+ [`SUM_TOLERANCE`]).
fn event_table(path: &Path, rows: &[Row], nt: usize, no: usize) -> Result<EventTable> {
    let mut p = vec![0.0; nt * no];
    let mut p_none = vec![0.0; nt];
    // One bit a (t-node, o-node or none) pair: whether a row gave it already (a map of the
    // pairs took 700 MB at 4,096 nodes a layer).
    let mut seen = vec![0u64; (nt * (no + 1)).div_ceil(64)];
    let mut sum = 0.0;
    for (k, r) in rows.iter().enumerate() {
        let bad = |msg: String| Error::file(path, format!("{}: {msg}", r.at));
        if !(0..nt as i64).contains(&r.i) {
            return Err(bad(format!("i = {} is out of range: body.toml has nt = {nt} (0..{})", r.i, nt - 1)));
        }
        if !(-1..no as i64).contains(&r.j) {
            return Err(bad(format!(
                "j = {} is out of range: body.toml has no = {no} (0..{}, or -1 for no occlusion)",
                r.j,
                no - 1
            )));
        }
        if !(r.p >= 0.0 && r.p <= 1.0) {
            return Err(bad(format!("p = {} is outside [0, 1]", r.p)));
        }
        let cell = r.i as usize * (no + 1) + (r.j + 1) as usize;
        if seen[cell / 64] >> (cell % 64) & 1 == 1 {
            let first = rows[..k].iter().find(|q| (q.i, q.j) == (r.i, r.j)).map_or(r.at, |q| q.at);
            return Err(bad(format!("duplicate row for (i, j) = ({}, {}), first at {first}", r.i, r.j)));
        }
        seen[cell / 64] |= 1 << (cell % 64);
        let i = r.i as usize;
        if r.j < 0 {
            p_none[i] = r.p
        } else {
            p[i * no + r.j as usize] = r.p
        }
        sum += r.p;
    }
    if sum > 1.0 + SUM_TOLERANCE {
        return Err(Error::file(
            path,
            format!(
                "the probabilities sum to {sum}, above 1: they are per trial (a touch with or without an occlusion), so at most 1"
            ),
        ));
    }
    if sum <= 0.0 {
        return Err(Error::file(path, "has no trial with a touch (every p is 0 or there are no rows)"));
    }
    Ok(EventTable { nt, no, p, p_none })
}

/// A neighbour list `node,neighbour` of a layer of `n` nodes, checked: nodes in range, no
/// self-neighbour, no pair twice, symmetric.
fn neighbours(path: &Path, bytes: Vec<u8>, n: usize) -> Result<Vec<Vec<usize>>> {
    let mut list = vec![Vec::new(); n];
    let mut lines: HashMap<(usize, usize), usize> = HashMap::new();
    for row in crate::eventlog::csv_rows(path, bytes, &["node", "neighbour"])? {
        let (line, rec) = row?;
        let bad = |msg: String| Error::Line { path: path.into(), line, msg };
        let node = |name: &str, s: &str| match s.parse::<usize>() {
            Ok(k) if k < n => Ok(k),
            _ => Err(bad(format!("{name} {s:?} is not a node of this layer of {n} nodes (0..{})", n - 1))),
        };
        let (a, b) = (node("node", &rec[0])?, node("neighbour", &rec[1])?);
        if a == b {
            return Err(bad(format!("node {a} is listed as its own neighbour")));
        }
        if let Some(first) = lines.insert((a, b), line) {
            return Err(bad(format!("duplicate row {a},{b}, first at line {first}")));
        }
        list[a].push(b);
    }
    let one_way = lines.iter().filter(|e| !lines.contains_key(&(e.0.1, e.0.0)));
    if let Some((&(a, b), &line)) = one_way.min_by_key(|e| *e.1) {
        return Err(Error::Line {
            path: path.into(),
            line,
            msg: format!("{a},{b} has no row {b},{a}: neighbours are symmetric, list both"),
        });
    }
    Ok(list)
}

/// The files a body is read from, with their SHA-256 as read.
struct Reader {
    dir: PathBuf,
    sha256: BTreeMap<String, String>,
}

impl Reader {
    fn read(&mut self, name: &str) -> Result<(PathBuf, Vec<u8>)> {
        let path = self.dir.join(name);
        let bytes = read_regular(&path, MAX_FILE_BYTES)?;
        self.sha256.insert(name.to_string(), hex(&Sha256::digest(&bytes)));
        Ok((path, bytes))
    }
}

/// Reads and validates the table body of `path` (its `body.toml`, or the folder holding it).
pub(crate) fn load(path: &Path) -> Result<TableBody> {
    let manifest =
        std::path::absolute(manifest_of(path)).map_err(|e| Error::file(path, format!("cannot resolve: {e}")))?;
    let name = manifest.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_else(|| MANIFEST.into());
    let dir = manifest.parent().map(Path::to_path_buf).unwrap_or_default();
    let mut files = Reader { dir, sha256: BTreeMap::new() };
    let (_, bytes) = files.read(&name)?;
    let src = String::from_utf8(bytes).map_err(|_| Error::file(&manifest, "is not UTF-8 text"))?;
    let raw: RawManifest = toml::from_str(&src).map_err(|e| toml_error(&manifest, &src, &e))?;
    let m = &manifest;
    if raw.format != FORMAT {
        return Err(Error::file(m, format!("format = {:?}: this engine reads format = {FORMAT:?}", raw.format)));
    }
    if raw.name.trim().is_empty() {
        return Err(Error::file(m, "name must not be empty"));
    }
    let (nt, no) = (count(m, "nt", raw.nt)?, count(m, "no", raw.no)?);
    let (events_path, bytes) = files.read(&raw.events)?;
    let rows = match events_path.extension().and_then(|e| e.to_str()) {
        Some("csv") => csv_events(&events_path, bytes)?,
        Some("parquet") => parquet_events(&events_path, bytes)?,
        _ => return Err(Error::file(m, format!("events = {:?}: expected a .csv or a .parquet file", raw.events))),
    };
    let table = event_table(&events_path, &rows, nt, no)?;
    let (truth_path, bytes) = files.read(&raw.truth)?;
    let pairs = crate::eventlog::truth_rows(&truth_path, bytes, nt, no)?;
    let mut first: HashMap<(usize, usize), usize> = HashMap::new();
    for &(line, (i, j)) in &pairs {
        let bad = |msg: String| Error::Line { path: truth_path.clone(), line, msg };
        if let Some(f) = first.insert((i, j), line) {
            return Err(bad(format!("duplicate pair {i},{j}, first at line {f}")));
        }
        let t_events: f64 = (0..no).map(|k| table.get(i, k)).sum();
        let o_events: f64 = (0..nt).map(|k| table.get(k, j)).sum();
        let node = if t_events <= 0.0 { Some(("t", i)) } else { (o_events <= 0.0).then_some(("o", j)) };
        if let Some((layer, k)) = node {
            return Err(bad(format!(
                "{layer}-node {k} is paired but has no co-occurrence events in {} (p = 0 for all its pairs)",
                raw.events
            )));
        }
    }
    let truth = Truth::from_pairs(nt, no, pairs.iter().map(|&(_, p)| p));
    let mut layout = |key: &str, raw: &RawLayer, n: usize| -> Result<Layout> {
        match (&raw.grid, &raw.neighbours) {
            (Some(g), None) => match g[..] {
                [rows, cols] if rows >= 1 && cols >= 1 && rows.checked_mul(cols) == Some(n as i64) => {
                    Ok(Layout::Grid { rows: rows as usize, cols: cols as usize })
                }
                _ => Err(Error::file(
                    m,
                    format!(
                        "topology.{key}: grid = {g:?} must be [rows, cols] of {n} nodes in all (the layer's node count)"
                    ),
                )),
            },
            (None, Some(f)) => {
                let (p, bytes) = files.read(f)?;
                Ok(Layout::Neighbours(neighbours(&p, bytes, n)?))
            }
            _ => Err(Error::file(
                m,
                format!("topology.{key}: give exactly one of grid = [rows, cols] or neighbours = \"FILE.csv\""),
            )),
        }
    };
    let layouts = (layout("t", &raw.topology.t, nt)?, layout("o", &raw.topology.o, no)?);
    check_counts(m, &rows, &truth, (&raw.events, &raw.truth))?;
    let mut outcomes = Vec::new();
    let mut cdf = Vec::new();
    let mut acc = 0.0;
    for i in 0..nt {
        let row = (0..no).map(|j| (Some(j), table.get(i, j))).chain([(None, table.p_none[i])]);
        for (j, p) in row.filter(|&(_, p)| p > 0.0) {
            acc += p;
            outcomes.push((i, j));
            cdf.push(acc);
        }
    }
    Ok(TableBody {
        manifest: manifest.clone(),
        name: raw.name,
        description: raw.description,
        table,
        truth,
        layouts,
        provenance: raw.provenance,
        sha256: files.sha256,
        cdf,
        outcomes,
    })
}

/// Fails when neither the events nor the truth name the last node of a layer: a table written
/// for fewer nodes than `body.toml` declares (a node that is never touched needs a row, with
/// p = 0, or a truth pair).
fn check_counts(m: &Path, rows: &[Row], truth: &Truth, (events, truth_file): (&str, &str)) -> Result<()> {
    let (nt, no) = (truth.nt, truth.no);
    let t_seen = rows.iter().any(|r| r.i == nt as i64 - 1) || !truth.pairs_of_t(nt - 1).is_empty();
    let o_seen = rows.iter().any(|r| r.j == no as i64 - 1) || !truth.pairs_of_o(no - 1).is_empty();
    for (seen, key, n) in [(t_seen, "nt", nt), (o_seen, "no", no)] {
        if !seen {
            return Err(Error::file(
                m,
                format!(
                    "{key} = {n}, but neither {events} nor {truth_file} names node {}: fix {key}, or write its rows (p = 0 where it has no events)",
                    n - 1
                ),
            ));
        }
    }
    Ok(())
}

/// Why the files of the body at `manifest` do not match the SHA-256s a spec `recorded`
/// (`now`: as read), naming the first file that differs; `None` when they match.
pub(crate) fn changed(manifest: &Path, recorded: &toml::Table, now: &toml::Table) -> Option<Error> {
    let dir = manifest.parent().unwrap_or(Path::new(""));
    let names: std::collections::BTreeSet<&String> = recorded.keys().chain(now.keys()).collect();
    let short = |v: Option<&toml::Value>| match v.and_then(toml::Value::as_str) {
        Some(s) => s.get(..12).unwrap_or(s).to_string(),
        None => "none".to_string(),
    };
    let name = names.into_iter().find(|n| recorded.get(*n) != now.get(*n))?;
    Some(Error::file(
        dir.join(name),
        format!(
            "changed since the sweep recorded it (SHA-256 {} recorded, {} now); restore the file, or start a new sweep folder",
            short(recorded.get(name)),
            short(now.get(name))
        ),
    ))
}

/// Why a sweep of the effective spec `new` cannot continue the one recorded as `old` (both
/// canonical TOML as folder `dir` records them, a relative `path` relative to `dir`): a file of
/// its table body changed. `None` when they are no table body's, or its files are unchanged.
pub(crate) fn changed_between(old: &str, new: &str, dir: &Path) -> Option<Error> {
    let body = |s: &str| toml::from_str::<toml::Table>(s).ok()?.get("body")?.as_table().cloned();
    let (old, new) = (body(old)?, body(new)?);
    let path = old.get("path")?.as_str()?;
    if new.get("path")?.as_str()? != path {
        return None;
    }
    changed(&dir.join(path), old.get("sha256")?.as_table()?, new.get("sha256")?.as_table()?)
}
