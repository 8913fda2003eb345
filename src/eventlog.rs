//! Real event logs: CSV files of `trial,t_node,o_node` recorded on a robot (an empty `o_node`
//! means a touch without a detected occlusion), and truth files of `t_node,o_node`.

use crate::body::Truth;
use crate::error::{Error, Result};
use std::path::Path;

/// One logged trial.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LoggedTrial {
    pub trial: u64,
    pub t: usize,
    pub o: Option<usize>,
}

fn reader(path: &Path) -> Result<csv::Reader<std::fs::File>> {
    csv::ReaderBuilder::new()
        .trim(csv::Trim::All)
        .from_path(path)
        .map_err(|e| Error::file(path, format!("cannot open: {e}")))
}

fn check_header(path: &Path, r: &mut csv::Reader<std::fs::File>, want: &[&str]) -> Result<()> {
    let h = r.headers().map_err(|e| Error::file(path, e))?;
    let got: Vec<&str> = h.iter().collect();
    if got != want {
        return Err(Error::Line {
            path: path.into(),
            line: 1,
            msg: format!("expected header {:?}, found {:?}", want.join(","), got.join(",")),
        });
    }
    Ok(())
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

/// Reads an event log for a network of `nt x no` nodes. Trials must not decrease.
pub fn read_events(path: &Path, nt: usize, no: usize) -> Result<Vec<LoggedTrial>> {
    let mut r = reader(path)?;
    check_header(path, &mut r, &["trial", "t_node", "o_node"])?;
    let mut out = Vec::new();
    let mut last = 0u64;
    for (k, rec) in r.records().enumerate() {
        let line = k + 2;
        let rec = rec.map_err(|e| Error::Line { path: path.into(), line, msg: format!("malformed row: {e}") })?;
        if rec.len() != 3 {
            return Err(Error::Line {
                path: path.into(),
                line,
                msg: format!("expected 3 fields, found {}", rec.len()),
            });
        }
        let trial: u64 = field(path, line, "trial", &rec[0], None)?;
        if trial < last {
            return Err(Error::Line {
                path: path.into(),
                line,
                msg: format!("trial {trial} comes after trial {last}: rows must be in trial order"),
            });
        }
        last = trial;
        let t = field::<u32>(path, line, "t_node", &rec[1], Some(nt))? as usize;
        let o = if rec[2].is_empty() {
            None
        } else {
            Some(field::<u32>(path, line, "o_node", &rec[2], Some(no))? as usize)
        };
        out.push(LoggedTrial { trial, t, o });
    }
    Ok(out)
}

/// Reads a truth file `t_node,o_node`, one row per true pair.
pub fn read_truth(path: &Path, nt: usize, no: usize) -> Result<Truth> {
    let mut r = reader(path)?;
    check_header(path, &mut r, &["t_node", "o_node"])?;
    let mut pairs = Vec::new();
    for (k, rec) in r.records().enumerate() {
        let line = k + 2;
        let rec = rec.map_err(|e| Error::Line { path: path.into(), line, msg: format!("malformed row: {e}") })?;
        if rec.len() != 2 {
            return Err(Error::Line {
                path: path.into(),
                line,
                msg: format!("expected 2 fields, found {}", rec.len()),
            });
        }
        let t = field::<u32>(path, line, "t_node", &rec[0], Some(nt))? as usize;
        let o = field::<u32>(path, line, "o_node", &rec[1], Some(no))? as usize;
        pairs.push((t, o));
    }
    Ok(Truth::from_pairs(nt, no, pairs))
}

/// Writes a truth file.
pub fn write_truth(path: &Path, truth: &Truth) -> Result<()> {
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
