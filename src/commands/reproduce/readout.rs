//! SUMMARY.md's second criterion: the readout the paper's robot uses (the strongest connection
//! of every t-node is a true one, `mapping_accuracy = 1`), as the share of runs per grid point,
//! read from a sweep's `runs.parquet` beside the table's Fig. 10 criterion (`converged`).

use crate::error::{Error, Result};
use crate::report::lines::BINDS;
use crate::report::{Style, Sweep, Table};
use crate::schema::{self, col};
use std::collections::BTreeMap;
use std::path::Path;

/// Per grid point: (runs whose readout is right, runs, the sum of the runs' `mapping_accuracy`).
pub(crate) struct Readout(BTreeMap<u64, (u32, u32, f64)>);

impl Readout {
    pub(crate) fn read(dir: &Path) -> Result<Readout> {
        let runs = Table::read(dir, schema::RUNS)?;
        let (point, acc) = (runs.u64s(col::POINT)?, runs.f64s(col::MAPPING_ACCURACY)?);
        let mut per: BTreeMap<u64, (u32, u32, f64)> = BTreeMap::new();
        for (p, a) in point.iter().zip(&acc) {
            let Some(p) = p else { continue };
            let e = per.entry(*p).or_default();
            e.0 += u32::from(*a == Some(1.0));
            e.1 += 1;
            e.2 += a.filter(|a| a.is_finite()).unwrap_or(0.0);
        }
        if per.is_empty() {
            return Err(Error::file(&runs.path, "holds no run; run the sweep again"));
        }
        Ok(Readout(per))
    }

    /// The share of point `p`'s runs whose readout is right (`None`: no runs).
    pub(crate) fn share(&self, p: u64) -> Option<f64> {
        self.0.get(&p).filter(|(_, n, _)| *n > 0).map(|&(ok, n, _)| f64::from(ok) / f64::from(n))
    }

    /// "S of N runs (lo to hi, Wilson 95%)" for point `p`.
    pub(crate) fn line(&self, p: u64) -> String {
        match self.0.get(&p) {
            Some(&(ok, n, _)) if n > 0 => {
                let (r, lo, hi) = crate::sweep::aggregate::wilson_z(ok, n, crate::sweep::aggregate::z_for(0.95));
                let pct = |x: f64| Style::Percent.or_dash(Some(x));
                format!("{} of {n} runs ({} to {}, Wilson 95%)", pct(r), pct(lo), pct(hi))
            }
            _ => "-".to_string(),
        }
    }

    /// Point `p`'s runs whose readout is right, and its runs.
    pub(crate) fn counts(&self, p: u64) -> (u32, u32) {
        self.0.get(&p).map_or((0, 0), |&(ok, n, _)| (ok, n))
    }

    /// The mean share of point `p`'s t-nodes whose strongest connection is true.
    pub(crate) fn mean(&self, p: u64) -> Option<f64> {
        self.0.get(&p).filter(|(_, n, _)| *n > 0).map(|&(_, n, sum)| sum / f64::from(n))
    }

    /// [`Readout::line`] and the mean share of t-nodes whose strongest connection is true.
    pub(crate) fn line_with_mean(&self, p: u64) -> String {
        format!("{}; t-nodes read out right: {} on average", self.line(p), Style::Percent.or_dash(self.mean(p)))
    }

    /// How many points have the readout right in at least `level` of their runs, of all points.
    pub(crate) fn points_at_least(&self, level: f64) -> (usize, usize) {
        let n = self.0.keys().filter(|&&p| self.share(p).is_some_and(|s| s >= level)).count();
        (n, self.0.len())
    }
}

/// The point ids of `points.parquet`'s rows, in row order.
pub(crate) fn ids(points: &Table) -> Result<Vec<u64>> {
    let ids = points.u64s(col::POINT)?;
    ids.into_iter().map(|p| p.ok_or_else(|| Error::file(&points.path, "has a row without a point id"))).collect()
}

/// The readout at the row `row` of `points.parquet` in `dir` (a one-point sweep: row 0).
pub(crate) fn point_line(dir: &Path, row: usize) -> Result<String> {
    let p = Table::read(dir, schema::POINTS)?;
    let id =
        ids(&p)?.get(row).copied().ok_or_else(|| Error::file(&p.path, "holds no grid point; run the sweep again"))?;
    Ok(Readout::read(dir)?.line_with_mean(id))
}

/// A grid's readout: how many points read out right in at least half the runs, and the point
/// where it is most often right.
pub(crate) fn grid_line(dir: &Path) -> Result<String> {
    let p = Table::read(dir, schema::POINTS)?;
    let r = Readout::read(dir)?;
    let (good, all) = r.points_at_least(0.5);
    let ids = ids(&p)?;
    let rank = |k: usize| r.share(ids[k]).unwrap_or(f64::NEG_INFINITY);
    let best = (0..p.height()).max_by(|&a, &b| rank(a).total_cmp(&rank(b)));
    let best = best.ok_or_else(|| Error::file(&p.path, "holds no grid point; run the sweep again"))?;
    let at = |name: &str| -> Result<String> { Ok(Style::Fixed(3).or_dash(p.f64s(name)?[best])) };
    Ok(format!(
        "{good} of {all} grid points read out right in at least half the runs; most often at sigma = {}, eta = {}: {}",
        at(col::LEARNER_SIGMA)?,
        at(col::LEARNER_ETA)?,
        r.line(ids[best])
    ))
}

/// Per row of `points.parquet`: the readout at its point
/// ("label: S of N runs"), labelled by `label` (the words of the left column).
pub(crate) fn per_row(dir: &Path, label: impl Fn(&Table, usize) -> Result<String>) -> Result<String> {
    let p = Table::read(dir, schema::POINTS)?;
    let r = Readout::read(dir)?;
    let ids = ids(&p)?;
    let parts: Result<Vec<String>> =
        (0..p.height()).map(|k| Ok(format!("{}: {}", label(&p, k)?, r.line(ids[k])))).collect();
    Ok(parts?.join("; "))
}

/// Per `adapt` value, how many grid points read out right in at least half the runs.
pub(crate) fn band_line(dir: &Path) -> Result<String> {
    let p = Table::read(dir, schema::POINTS)?;
    let r = Readout::read(dir)?;
    let (ids, adapt) = (ids(&p)?, p.strs(col::LEARNER_ADAPT)?);
    let mut per: BTreeMap<&str, (u32, u32)> = BTreeMap::new();
    for (id, a) in ids.iter().zip(&adapt) {
        let e = per.entry(a).or_default();
        e.0 += u32::from(r.share(*id).is_some_and(|s| s >= 0.5));
        e.1 += 1;
    }
    let parts: Vec<String> = per.iter().map(|(a, (n, all))| format!("{a}: {n} of {all} (sigma, eta) points")).collect();
    Ok(format!("read out right in at least half the runs at {}", parts.join("; ")))
}

/// A map's readout: its measured points that read out right in at least half the runs.
pub(crate) fn map_line(dir: &Path) -> Result<String> {
    let (good, all) = Readout::read(dir)?.points_at_least(0.5);
    Ok(format!("{good} of {all} measured points read out right in at least half the runs"))
}

/// Per interference kind, the largest rate at which at least 90% of the runs read out right.
pub(crate) fn interference_line(dir: &Path) -> Result<String> {
    let r = Readout::read(dir)?;
    super::future::interference_line_by(&Sweep::load(dir)?, |series| {
        let ok = series.pts.iter().filter(|q| r.share(q.point).is_some_and(|s| s >= BINDS));
        ok.map(|q| q.x).max_by(f64::total_cmp)
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use polars::prelude::*;

    /// Only runs with mapping_accuracy exactly 1 count as read out right; a missing or NaN
    /// accuracy counts as wrong, and a table without runs is a one-line error naming the file.
    #[test]
    fn readout_counts_only_fully_right_runs() {
        let tmp = tempfile::tempdir().unwrap();
        // A folder merged before seals: its tables are read unverified.
        std::fs::write(tmp.path().join(schema::MANIFEST), "name = \"old\"\n").unwrap();
        let write = |points: Vec<u32>, acc: Vec<Option<f64>>| {
            let n = points.len();
            let cols = vec![Column::new(col::POINT.into(), points), Column::new(col::MAPPING_ACCURACY.into(), acc)];
            let mut df = DataFrame::new(n, cols).unwrap();
            let f = std::fs::File::create(tmp.path().join(schema::table_file(schema::RUNS))).unwrap();
            ParquetWriter::new(f).finish(&mut df).unwrap();
        };
        write(vec![0, 0, 0, 0, 1], vec![Some(1.0), Some(0.96), None, Some(f64::NAN), Some(1.0)]);
        let r = Readout::read(tmp.path()).unwrap();
        assert_eq!(r.share(0), Some(0.25));
        assert_eq!(r.share(1), Some(1.0));
        assert_eq!(r.share(2), None);
        assert_eq!(r.points_at_least(0.5), (1, 2));
        assert!(r.line(0).starts_with("25% of 4 runs ("), "{}", r.line(0));
        assert!(r.line_with_mean(0).ends_with("t-nodes read out right: 49% on average"), "{}", r.line_with_mean(0));
        write(vec![], vec![]);
        let e = Readout::read(tmp.path()).err().unwrap().to_string();
        assert!(e.contains("runs.parquet") && e.contains("no run") && !e.contains('\n'), "{e}");
    }
}
