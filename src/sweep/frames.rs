//! The per-run tables of a chunk, built from its finished runs: `runs`, `curves`, `snapshots`
//! and `bindings` (their columns are in [`crate::schema`]), which [`crate::store::parts`] writes
//! as the chunk's parts.

use super::columns::{ParamCol, adapting, build, steering};
use crate::run::{CurvePoint, Outcome};
use crate::schema::{BINDINGS, CURVES, RUNS, SNAPSHOTS, col};
use crate::spec::PointConfig;
use polars::prelude::*;

/// One finished run, with what its observers recorded.
#[derive(Debug, Clone)]
pub(crate) struct RunRecord {
    pub(crate) point: u32,
    pub(crate) replicate: u32,
    pub(crate) seed: u64,
    pub(crate) outcome: Outcome,
    pub(crate) curve: Vec<CurvePoint>,
    pub(crate) snapshots: Vec<(u64, faer::Mat<f64>)>,
}

/// The four per-run tables of a chunk.
pub(crate) fn chunk_frames(
    records: &[RunRecord],
    params: &[ParamCol],
    configs: &[PointConfig],
) -> PolarsResult<Vec<(&'static str, DataFrame)>> {
    let recorded = Recorded { widths: adapting(configs), rates: steering(configs) };
    Ok(vec![
        (RUNS, runs_frame(records, params, configs, recorded)?),
        (CURVES, curves_frame(records, recorded)?),
        (SNAPSHOTS, snapshots_frame(records)?),
        (BINDINGS, bindings_frame(records)?),
    ])
}

/// Which adapted values the per-run tables carry: the widths (an adapting sweep) and the
/// competition coefficients (a sweep where some point steers them).
#[derive(Debug, Clone, Copy)]
struct Recorded {
    widths: bool,
    rates: bool,
}

/// One row per run: its keys, parameters and outcome (and its final widths and rates, as
/// `recorded` says).
fn runs_frame(
    records: &[RunRecord],
    params: &[ParamCol],
    configs: &[PointConfig],
    recorded: Recorded,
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
    let f = |f: fn(&Outcome) -> f64| records.iter().map(|r| f(&r.outcome)).collect::<Vec<f64>>();
    if recorded.widths {
        cols.push(Column::new(col::FINAL_SIGMA_T.into(), f(|o| o.sigma_t)));
        cols.push(Column::new(col::FINAL_SIGMA_O.into(), f(|o| o.sigma_o)));
    }
    if recorded.rates {
        cols.push(Column::new(col::FINAL_ETA_T.into(), f(|o| o.eta_t)));
        cols.push(Column::new(col::FINAL_ETA_O.into(), f(|o| o.eta_o)));
    }
    frame(cols)
}

/// One row per curve point of each run (with its widths and rates, as `recorded` says).
fn curves_frame(records: &[RunRecord], recorded: Recorded) -> PolarsResult<DataFrame> {
    let (mut cp, mut cr, mut ct, mut ce) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let (mut st, mut so, mut et, mut eo) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for r in records {
        for c in &r.curve {
            cp.push(r.point);
            cr.push(r.replicate);
            ct.push(c.trial);
            ce.push(c.errors as u32);
            if recorded.widths {
                st.push(c.sigma_t);
                so.push(c.sigma_o);
            }
            if recorded.rates {
                et.push(c.eta_t);
                eo.push(c.eta_o);
            }
        }
    }
    let mut cols = vec![
        Column::new(col::POINT.into(), cp),
        Column::new(col::REPLICATE.into(), cr),
        Column::new(col::TRIAL.into(), ct),
        Column::new(col::ERRORS.into(), ce),
    ];
    if recorded.widths {
        cols.push(Column::new(col::SIGMA_T.into(), st));
        cols.push(Column::new(col::SIGMA_O.into(), so));
    }
    if recorded.rates {
        cols.push(Column::new(col::ETA_T.into(), et));
        cols.push(Column::new(col::ETA_O.into(), eo));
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

fn frame(columns: Vec<Column>) -> PolarsResult<DataFrame> {
    let height = columns.first().map_or(0, |c| c.len());
    DataFrame::new(height, columns)
}
