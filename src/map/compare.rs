//! `crossanchor map compare MAPDIR DENSEDIR`: a finished map's classes against a dense sweep of
//! the same finest grid (every point at `max_replicates`), on the points where the dense
//! interval excludes the level, and the runs and run-trials each spent.

use crate::error::{Error, Result};
use crate::map::plan::{Class, Count};
use crate::schema::{self, col};
use crate::store::parquet::Table;
use std::collections::HashMap;
use std::path::Path;

/// What [`compare`] found.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Comparison {
    pub(crate) level: f64,
    pub(crate) confidence: f64,
    /// Points of the finest grid (each must be in the dense sweep).
    pub(crate) points: u64,
    /// Points where the dense interval contains the level (left out).
    pub(crate) left_out: u64,
    /// Points where the map's class differs from the dense one (an undecided map point counts).
    pub(crate) differ: u64,
    /// Of [`Comparison::differ`], the map's undecided points.
    pub(crate) undecided: u64,
    /// Of [`Comparison::undecided`], those the map measured (the others are interpolated).
    pub(crate) undecided_measured: u64,
    /// Points whose map rate (measured or interpolated) is on the other side of the level.
    pub(crate) differ_by_rate: u64,
    pub(crate) map_runs: u64,
    pub(crate) map_trials: u64,
    pub(crate) dense_runs: u64,
    pub(crate) dense_trials: u64,
}

impl Comparison {
    /// Points compared: the grid's less those left out.
    pub(crate) fn compared(&self) -> u64 {
        self.points - self.left_out
    }
}

/// The axis values of a row as a key (bit patterns: both tables hold the values the spec's
/// ranges give, computed the same way).
fn keys(t: &Table, axes: &[String]) -> Result<Vec<Vec<u64>>> {
    let cols: Vec<Vec<Option<f64>>> = axes.iter().map(|a| t.f64s(a)).collect::<Result<_>>()?;
    Ok((0..t.height()).map(|r| cols.iter().map(|c| c[r].unwrap_or(f64::NAN).to_bits()).collect()).collect())
}

/// Runs and trials of a folder's `runs` table.
fn spent(dir: &Path) -> Result<(u64, u64)> {
    let runs = Table::read(dir, schema::RUNS)?;
    let trials: u64 = runs.u64s(col::TRIALS)?.into_iter().flatten().sum();
    Ok((runs.height() as u64, trials))
}

/// Compares the finished map in `map_dir` with the dense sweep in `dense_dir`; the dense
/// classes use the map's level and confidence.
pub(crate) fn compare(map_dir: &Path, dense_dir: &Path) -> Result<Comparison> {
    let mm = super::open(map_dir)?;
    if !mm.done {
        return Err(Error::file(
            map_dir,
            format!("the map is not done; finish it (`crossanchor sweep --resume {}`)", crate::slurm::sh(map_dir)),
        ));
    }
    let rule = super::rounds::rule(&mm.map);
    let map = Table::read(map_dir, schema::MAP)?;
    let dense = Table::read(dense_dir, schema::POINTS)?;
    let dense_class: HashMap<Vec<u64>, Class> = {
        let (runs, conv) = (dense.u64s(col::RUNS)?, dense.u64s(col::CONVERGED)?);
        let count = |r: usize| Count { runs: runs[r].unwrap_or(0), converged: conv[r].unwrap_or(0) };
        keys(&dense, &mm.axes)?.into_iter().enumerate().map(|(r, k)| (k, rule.class(count(r)))).collect()
    };
    let (class, rate, runs) = (map.strs(col::CLASS)?, map.f64s(col::SUCCESS_RATE)?, map.u64s(col::RUNS)?);
    let mut c = Comparison {
        level: mm.map.level,
        confidence: mm.map.confidence,
        points: map.height() as u64,
        left_out: 0,
        differ: 0,
        undecided: 0,
        undecided_measured: 0,
        differ_by_rate: 0,
        map_runs: 0,
        map_trials: 0,
        dense_runs: 0,
        dense_trials: 0,
    };
    for (r, k) in keys(&map, &mm.axes)?.into_iter().enumerate() {
        let want = *dense_class.get(&k).ok_or_else(|| {
            Error::file(
                dense_dir,
                format!("has no point at the map's row {r}: run the dense sweep of the map's finest grid (its axes at resolution steps)"),
            )
        })?;
        if want == Class::Undecided {
            c.left_out += 1;
            continue;
        }
        if class[r] != want.name() {
            c.differ += 1;
            let undecided = class[r] == Class::Undecided.name();
            c.undecided += u64::from(undecided);
            c.undecided_measured += u64::from(undecided && runs[r].unwrap_or(0) > 0);
        }
        let side = if rate[r].unwrap_or(f64::NAN) >= mm.map.level { Class::Above } else { Class::Below };
        c.differ_by_rate += u64::from(side != want);
    }
    (c.map_runs, c.map_trials) = spent(map_dir)?;
    (c.dense_runs, c.dense_trials) = spent(dense_dir)?;
    Ok(c)
}

fn pct(a: u64, b: u64) -> String {
    if b == 0 { "-".into() } else { format!("{:.2}%", 100.0 * a as f64 / b as f64) }
}

/// The comparison as the lines `map compare` prints.
pub(crate) fn render(c: &Comparison) -> String {
    format!(
        "points: {} of the finest grid; left out {} where the dense interval ({}%) contains the level {}\n\
         classified differently: {} of {} ({}), of them {} undecided by the map ({} measured, {} interpolated)\n\
         by the map's rate (measured or interpolated) against the level: {} of {} ({})\n\
         runs: map {} / dense {} ({})\n\
         run-trials: map {} / dense {} ({})\n",
        c.points,
        c.left_out,
        100.0 * c.confidence,
        c.level,
        c.differ,
        c.compared(),
        pct(c.differ, c.compared()),
        c.undecided,
        c.undecided_measured,
        c.undecided - c.undecided_measured,
        c.differ_by_rate,
        c.compared(),
        pct(c.differ_by_rate, c.compared()),
        c.map_runs,
        c.dense_runs,
        pct(c.map_runs, c.dense_runs),
        c.map_trials,
        c.dense_trials,
        pct(c.map_trials, c.dense_trials),
    )
}
