//! Real event logs: CSV files of `trial,t_node,o_node` recorded on a robot (an empty `o_node`
//! means a touch without a detected occlusion), and truth files of `t_node,o_node`.

use crate::body::Truth;
use crate::error::{Error, Result};
use std::path::Path;

/// One logged trial.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LoggedTrial {
    pub(crate) trial: u64,
    pub(crate) t: usize,
    pub(crate) o: Option<usize>,
}

/// The longest event log or truth file read (10^8 events of a few bytes each).
const LOG_LIMIT: u64 = 4 << 30;

/// The rows of the CSV file at `path`, each with its line number, once the header is `header`
/// and each row has as many fields.
fn rows(path: &Path, header: &[&str]) -> Result<impl Iterator<Item = Result<(usize, csv::StringRecord)>>> {
    let bytes = crate::fsutil::read_regular(path, LOG_LIMIT)?;
    csv_rows(path, bytes, header)
}

/// [`rows`] of a CSV file's `bytes` already read (`path` names it in errors).
pub(crate) fn csv_rows(
    path: &Path,
    bytes: Vec<u8>,
    header: &[&str],
) -> Result<impl Iterator<Item = Result<(usize, csv::StringRecord)>> + use<>> {
    // The newlines before each record's first byte give its line (the reader skips blank lines).
    let newlines: Vec<usize> = bytes.iter().enumerate().filter(|(_, b)| **b == b'\n').map(|(i, _)| i).collect();
    // (A record's position is where the reader started looking for it, before the blank lines it
    // skipped: those are skipped here too.)
    let first_byte = {
        let b = bytes.clone();
        move |at: u64| (at as usize..b.len()).find(|&i| b[i] != b'\n' && b[i] != b'\r').unwrap_or(b.len())
    };
    let mut r = csv::ReaderBuilder::new().trim(csv::Trim::All).from_reader(std::io::Cursor::new(bytes));
    let h = r.headers().map_err(|e| Error::file(path, e))?;
    let got: Vec<&str> = h.iter().collect();
    if got != header {
        return Err(Error::Line {
            path: path.into(),
            line: 1,
            msg: format!("expected header {:?}, found {:?}", header.join(","), got.join(",")),
        });
    }
    let (path, n) = (path.to_path_buf(), header.len());
    Ok(r.into_records().enumerate().map(move |(k, rec)| {
        // The row's own line in the file (blank lines are skipped, so not k + 2).
        let at = |p: Option<&csv::Position>| {
            p.map_or(k + 2, |p| newlines.partition_point(|&i| i < first_byte(p.byte())) + 1)
        };
        let line = match &rec {
            Ok(r) => at(r.position()),
            Err(e) => at(e.position()),
        };
        let bad = |msg: String| Error::Line { path: path.clone(), line, msg };
        // The csv crate's own message counts lines without the blank ones: say it ourselves.
        let rec = rec.map_err(|e| match e.kind() {
            csv::ErrorKind::UnequalLengths { len, .. } => bad(format!("expected {n} fields, found {len}")),
            csv::ErrorKind::Utf8 { .. } => bad("malformed row: not UTF-8 text".into()),
            _ => bad(format!("malformed row: {}", one_line(&e.to_string()))),
        })?;
        if rec.len() != n {
            return Err(bad(format!("expected {n} fields, found {}", rec.len())));
        }
        Ok((line, rec))
    }))
}

fn one_line(s: &str) -> String {
    s.split_whitespace().collect::<Vec<_>>().join(" ")
}

fn field<T>(path: &Path, line: usize, name: &str, s: &str, limit: Option<usize>) -> Result<T>
where
    T: std::str::FromStr + Copy + Into<u64>,
{
    let bad = |msg: String| Error::Line { path: path.into(), line, msg };
    let v: T = s.parse().map_err(|_| bad(format!("{name} must be a non-negative integer, got {s:?}")))?;
    if let Some(n) = limit.filter(|&n| v.into() >= n as u64) {
        return Err(bad(format!("{name} {s} is out of range: the layer has {n} nodes (0..{})", n - 1)));
    }
    Ok(v)
}

/// A node index field of a layer of `n` nodes.
fn node(path: &Path, line: usize, name: &str, s: &str, n: usize) -> Result<usize> {
    Ok(field::<u32>(path, line, name, s, Some(n))? as usize)
}

/// Reads an event log for a network of `nt x no` nodes. Trials must not decrease.
pub fn read_events(path: &Path, nt: usize, no: usize) -> Result<Vec<LoggedTrial>> {
    let mut out = Vec::new();
    let mut last = 0u64;
    for row in rows(path, &["trial", "t_node", "o_node"])? {
        let (line, rec) = row?;
        let trial: u64 = field(path, line, "trial", &rec[0], None)?;
        if trial < last {
            return Err(Error::Line {
                path: path.into(),
                line,
                msg: format!("trial {trial} comes after trial {last}: rows must be in trial order"),
            });
        }
        last = trial;
        let t = node(path, line, "t_node", &rec[1], nt)?;
        let o = if rec[2].is_empty() { None } else { Some(node(path, line, "o_node", &rec[2], no)?) };
        out.push(LoggedTrial { trial, t, o });
    }
    Ok(out)
}

/// Reads a truth file `t_node,o_node`, one row per true pair.
pub(crate) fn read_truth(path: &Path, nt: usize, no: usize) -> Result<Truth> {
    let bytes = crate::fsutil::read_regular(path, LOG_LIMIT)?;
    let pairs = truth_rows(path, bytes, nt, no)?;
    Ok(Truth::from_pairs(nt, no, pairs.into_iter().map(|(_, p)| p)))
}

/// The pairs of a truth file's `bytes` (`path` names it in errors), each with its line.
pub(crate) fn truth_rows(path: &Path, bytes: Vec<u8>, nt: usize, no: usize) -> Result<Vec<(usize, (usize, usize))>> {
    let mut pairs = Vec::new();
    for row in csv_rows(path, bytes, &["t_node", "o_node"])? {
        let (line, rec) = row?;
        pairs.push((line, (node(path, line, "t_node", &rec[0], nt)?, node(path, line, "o_node", &rec[1], no)?)));
    }
    Ok(pairs)
}

/// Writes a truth file.
pub(crate) fn write_truth(path: &Path, truth: &Truth) -> Result<()> {
    let mut w = csv::Writer::from_path(path).map_err(|e| Error::file(path, e))?;
    let res: std::result::Result<(), csv::Error> = (|| {
        w.write_record(["t_node", "o_node"])?;
        for (i, j) in truth.pairs() {
            w.write_record([i.to_string(), j.to_string()])?;
        }
        w.flush()?;
        Ok(())
    })();
    res.map_err(|e| Error::file(path, e))
}
