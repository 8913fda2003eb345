//! What each part of a chunk must hold: rows of exactly the chunk's runs, in run order, at the
//! trials the spec schedules (curves every `curve_every`, snapshots at `run.snapshots` for the
//! snapshot replicates, weights and bindings inside the layers). Merge checks every part against
//! it, so a part copied from another chunk, or changed in place, is refused instead of merged.

use crate::error::Result;
use crate::plan::CurveSchedule;
use crate::schema::{BINDINGS, CURVES, RUNS, SNAPSHOTS, col};
use crate::store::manifest::Manifest;
use polars::prelude::*;
use std::ops::Range;

/// Per point: its planned trials and its layers' node counts.
#[derive(Debug, Clone, Copy)]
struct PointShape {
    trials: u64,
    nt: u64,
    no: u64,
}

/// The rows a sweep's parts must hold.
#[derive(Debug, Clone)]
pub(crate) struct Expect {
    replicates: u64,
    curve_every: u64,
    snapshots: Vec<u64>,
    snapshot_replicates: u64,
    points: Vec<PointShape>,
}

impl Expect {
    /// The expectations of the sweep `m` of folder `dir` records (its spec, parsed again).
    pub(crate) fn of(m: &Manifest, dir: &std::path::Path) -> Result<Expect> {
        let file = dir.join(crate::store::layout::MANIFEST);
        let sweep = crate::spec::parse_with(&m.spec, &file, &[], &crate::spec::Limits::NONE)?;
        let mut snapshots = sweep.run.snapshots.clone();
        snapshots.sort_unstable();
        snapshots.dedup();
        Ok(Expect {
            replicates: sweep.replicates.max(1),
            curve_every: sweep.run.curve_every,
            snapshots,
            snapshot_replicates: sweep.run.snapshot_replicates,
            points: sweep
                .points
                .iter()
                .map(|p| PointShape { trials: p.plan.trials, nt: p.body.nt as u64, no: p.body.no as u64 })
                .collect(),
        })
    }

    /// Checks the part of table `t` of the chunk of runs `range`; `Err` says what is wrong.
    /// `diverged` tells, per run of the chunk, whether it diverged (its curve and snapshots end
    /// early); the others must hold their whole curve and every snapshot. `None` for the runs
    /// part, whose `status` column it is.
    pub(crate) fn check(
        &self,
        t: &str,
        range: Range<u64>,
        df: &DataFrame,
        diverged: Option<&[bool]>,
    ) -> std::result::Result<(), String> {
        let whole = |k: usize| !diverged.is_some_and(|d| d.get(k).copied().unwrap_or(true));
        let runs = self.run_ids(df, &range)?;
        match t {
            RUNS => {
                if runs.len() as u64 != range.end - range.start || runs.iter().zip(range.clone()).any(|(a, b)| *a != b)
                {
                    return Err(foreign("runs that are not this chunk's"));
                }
                Ok(())
            }
            CURVES => self.check_curves(&runs, range, &u64s(df, col::TRIAL)?, &whole),
            SNAPSHOTS => {
                let (trial, i, j) = (u64s(df, col::TRIAL)?, u32s(df, col::I)?, u32s(df, col::J)?);
                self.check_snapshots(&runs, range, (&trial, &i, &j), &whole)
            }
            BINDINGS => {
                let (i, j) = (u32s(df, col::I)?, u32s(df, col::J)?);
                for (k, &run) in runs.iter().enumerate() {
                    let s = self.shape(run);
                    if u64::from(i[k]) >= s.nt || u64::from(j[k]) >= s.no {
                        return Err(foreign(&format!(
                            "a binding ({}, {}) outside the {}x{} layers",
                            i[k], j[k], s.nt, s.no
                        )));
                    }
                }
                Ok(())
            }
            _ => Ok(()),
        }
    }

    fn shape(&self, run: u64) -> PointShape {
        self.points[(run / self.replicates) as usize]
    }

    /// The run of each row (from its point and replicate): inside `range`, never decreasing.
    fn run_ids(&self, df: &DataFrame, range: &Range<u64>) -> std::result::Result<Vec<u64>, String> {
        let (p, r) = (u32s(df, col::POINT)?, u32s(df, col::REPLICATE)?);
        let mut out = Vec::with_capacity(p.len());
        let mut last = range.start;
        for (k, (&p, &r)) in p.iter().zip(&r).enumerate() {
            let run = u64::from(p) * self.replicates + u64::from(r);
            if u64::from(r) >= self.replicates || !range.contains(&run) || run < last {
                return Err(foreign(&format!(
                    "row {k} (point {p}, replicate {r}) is not a run of this chunk in order"
                )));
            }
            last = run;
            out.push(run);
        }
        Ok(out)
    }

    /// Every run of the chunk has a prefix of its [`CurveSchedule`] (a diverged run's curve ends
    /// early).
    fn check_curves(
        &self,
        runs: &[u64],
        range: Range<u64>,
        trial: &[u64],
        whole: &dyn Fn(usize) -> bool,
    ) -> std::result::Result<(), String> {
        let mut k = 0;
        for (r, run) in range.enumerate() {
            let schedule = CurveSchedule::new(self.curve_every, self.shape(run).trials);
            let mut n = 0u64;
            while k < runs.len() && runs[k] == run {
                match schedule.nth(n) {
                    Some(want) if want == trial[k] => {}
                    Some(want) => {
                        return Err(foreign(&format!(
                            "row {k}: curve trial {} where the schedule has {want}",
                            trial[k]
                        )));
                    }
                    None => {
                        return Err(foreign(&format!("row {k}: curve trial {} after the schedule's end", trial[k])));
                    }
                }
                n += 1;
                k += 1;
            }
            let full = schedule.points();
            if n == 0 || (whole(r) && n != full) {
                return Err(foreign(&format!("{n} curve points of run {run}, not {full}")));
            }
        }
        Ok(())
    }

    /// Each snapshot replicate's runs hold whole snapshots (`nt x no` weights, row-major) at a
    /// prefix of `run.snapshots` (all of those within its trials unless it diverged); other runs
    /// hold none.
    fn check_snapshots(
        &self,
        runs: &[u64],
        range: Range<u64>,
        (trial, i, j): (&[u64], &[u32], &[u32]),
        whole: &dyn Fn(usize) -> bool,
    ) -> std::result::Result<(), String> {
        let mut k = 0;
        for (r, run) in range.enumerate() {
            let s = self.shape(run);
            let cells = s.nt * s.no;
            let due = if run % self.replicates < self.snapshot_replicates {
                self.snapshots.iter().filter(|&&t| t <= s.trials).count() as u64
            } else {
                0
            };
            let mut n = 0u64;
            while k < runs.len() && runs[k] == run {
                let (block, cell) = (n / cells, n % cells);
                let want = self.snapshots.get(block as usize).filter(|_| block < due);
                if want != Some(&trial[k]) || u64::from(i[k]) != cell / s.no || u64::from(j[k]) != cell % s.no {
                    return Err(foreign(&format!("row {k}: snapshot trial {} weight ({}, {})", trial[k], i[k], j[k])));
                }
                n += 1;
                k += 1;
            }
            if !n.is_multiple_of(cells) || (whole(r) && n != due * cells) {
                return Err(foreign(&format!("{} snapshot weights of run {run}, not {}", n, due * cells)));
            }
        }
        Ok(())
    }
}

fn foreign(what: &str) -> String {
    format!("holds {what} (a part from another chunk, or damaged)")
}

fn u32s(df: &DataFrame, name: &str) -> std::result::Result<Vec<u32>, String> {
    let c = df.column(name).map_err(|_| format!("has no {name:?} column"))?;
    let ca = c.u32().map_err(|_| format!("has a {name:?} column of type {}, not u32", c.dtype()))?;
    ca.iter().map(|v| v.ok_or_else(|| format!("has a null in its {name:?} column"))).collect()
}

fn u64s(df: &DataFrame, name: &str) -> std::result::Result<Vec<u64>, String> {
    let c = df.column(name).map_err(|_| format!("has no {name:?} column"))?;
    let ca = c.u64().map_err(|_| format!("has a {name:?} column of type {}, not u64", c.dtype()))?;
    ca.iter().map(|v| v.ok_or_else(|| format!("has a null in its {name:?} column"))).collect()
}
