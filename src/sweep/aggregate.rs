//! The per-point aggregates of a merge (`points` and `curve_summary`), streamed: runs arrive in
//! point-major order, each point is summed into histograms of its integer values while it is
//! read, and is written out as soon as its last run has passed. Memory holds one point, whatever
//! the size of the sweep. Quantiles are exact (linear interpolation between order statistics,
//! polars' `QuantileMethod::Linear`), read off the histograms.

use crate::error::{Error, Result};
use crate::run::Status;
use crate::schema::col;
use polars::prelude::*;
use std::collections::BTreeMap;

/// Counts of the values of one integer column (nulls left out).
#[derive(Debug, Clone, Default)]
pub(crate) struct Histogram {
    counts: BTreeMap<u64, u64>,
    n: u64,
    sum: u128,
}

impl Histogram {
    pub(crate) fn add(&mut self, v: u64) {
        *self.counts.entry(v).or_default() += 1;
        self.n += 1;
        self.sum += v as u128;
    }

    pub(crate) fn len(&self) -> u64 {
        self.n
    }

    /// The mean, `None` without values.
    pub(crate) fn mean(&self) -> Option<f64> {
        (self.n > 0).then(|| self.sum as f64 / self.n as f64)
    }

    /// The sample standard deviation (n - 1 in the denominator), `None` below 2 values.
    pub(crate) fn sd(&self) -> Option<f64> {
        let mean = self.mean()?;
        if self.n < 2 {
            return None;
        }
        let ss: f64 = self.counts.iter().map(|(&v, &c)| c as f64 * (v as f64 - mean) * (v as f64 - mean)).sum();
        Some((ss / (self.n - 1) as f64).sqrt())
    }

    pub(crate) fn min(&self) -> Option<f64> {
        self.counts.keys().next().map(|&v| v as f64)
    }

    pub(crate) fn max(&self) -> Option<f64> {
        self.counts.keys().next_back().map(|&v| v as f64)
    }

    /// The `k`-th smallest value (0-based), k < n.
    fn order_stat(&self, k: u64) -> f64 {
        let mut seen = 0;
        for (&v, &c) in &self.counts {
            seen += c;
            if k < seen {
                return v as f64;
            }
        }
        unreachable!("k < n")
    }

    /// The `q` quantile with linear interpolation ([`crate::stats::quantile`]).
    pub(crate) fn quantile(&self, q: f64) -> Option<f64> {
        crate::stats::quantile(self.n, q, |k| self.order_stat(k))
    }
}

/// The Wilson score interval's z for 95%.
const Z95: f64 = 1.959963984540054;

/// The Wilson 95% interval of `converged` successes in `n` runs, kept within [0, p] and [p, 1]
/// (at p = 0 or 1 the bound equals p exactly, but the formula rounds a few ulp past it).
#[cfg(test)]
pub(crate) fn wilson(converged: u32, n: u32) -> (f64, f64, f64) {
    wilson_z(converged, n, Z95)
}

/// [`wilson`] at the normal quantile `z` (see [`z_for`]).
pub(crate) fn wilson_z(converged: u32, n: u32, z: f64) -> (f64, f64, f64) {
    let n = n as f64;
    let p = converged as f64 / n;
    let z2 = z * z;
    let denom = 1.0 + z2 / n;
    let centre = (p + z2 / 2.0 / n) / denom;
    let half = z * (p * (1.0 - p) / n + z2 / 4.0 / (n * n)).sqrt() / denom;
    (p, (centre - half).clamp(0.0, p), (centre + half).clamp(p, 1.0))
}

/// The z of a two-sided interval at `confidence` (in (0, 1)): the standard normal quantile at
/// (1 + confidence) / 2. At 0.95 it is the 95% constant the sweeps use, exactly; elsewhere
/// Acklam's rational approximation (relative error below 1.2e-9; no crate needed).
pub(crate) fn z_for(confidence: f64) -> f64 {
    if confidence == 0.95 {
        return Z95;
    }
    acklam((1.0 + confidence) / 2.0)
}

/// Acklam's approximation of the standard normal quantile at `p` in (0, 1).
fn acklam(p: f64) -> f64 {
    const A: [f64; 6] = [
        -39.69683028665376,
        220.9460984245205,
        -275.9285104469687,
        138.357751867269,
        -30.66479806614716,
        2.506628277459239,
    ];
    const B: [f64; 5] =
        [-54.47609879822406, 161.5858368580409, -155.6989798598866, 66.80131188771972, -13.28068155288572];
    const C: [f64; 6] = [
        -0.007784894002430293,
        -0.3223964580411365,
        -2.400758277161838,
        -2.549732539343734,
        4.374664141464968,
        2.938163982698783,
    ];
    const D: [f64; 4] = [0.007784695709041462, 0.3224671290700398, 2.445134137142996, 3.754408661907416];
    let tail = |q: f64| {
        (((((C[0] * q + C[1]) * q + C[2]) * q + C[3]) * q + C[4]) * q + C[5])
            / ((((D[0] * q + D[1]) * q + D[2]) * q + D[3]) * q + 1.0)
    };
    if p < 0.02425 {
        tail((-2.0 * p.ln()).sqrt())
    } else if p > 1.0 - 0.02425 {
        -tail((-2.0 * (1.0 - p).ln()).sqrt())
    } else {
        let q = p - 0.5;
        let r = q * q;
        (((((A[0] * r + A[1]) * r + A[2]) * r + A[3]) * r + A[4]) * r + A[5]) * q
            / (((((B[0] * r + B[1]) * r + B[2]) * r + B[3]) * r + B[4]) * r + 1.0)
    }
}

/// One grid point's runs, as read so far.
#[derive(Debug, Default)]
struct PointAcc {
    runs: u32,
    converged: u32,
    diverged: u32,
    settle: Histogram,
    final_errors: Histogram,
    mapping_sum: f64,
    mapping_n: u64,
}

impl PointAcc {
    /// The final errors' histogram, or the settle trials'.
    fn hist(&self, errors: bool) -> &Histogram {
        if errors { &self.final_errors } else { &self.settle }
    }
}

/// Builds `points.parquet` from the runs, a part at a time.
pub(crate) struct PointsAgg {
    params: Vec<String>,
    /// The Wilson interval's z (95% unless [`PointsAgg::with_z`]).
    z: f64,
    current: Option<(u32, PointAcc)>,
    /// The finished points not yet written, and the parameter columns of their first runs.
    done: Vec<(u32, PointAcc)>,
    first_rows: Option<DataFrame>,
    pub(crate) converged: u64,
    pub(crate) diverged: u64,
}

fn pl(ctx: &'static str) -> impl FnOnce(PolarsError) -> Error {
    move |e| Error::polars(ctx, e)
}

const CTX: &str = "aggregating points";

impl PointsAgg {
    /// `params`: the parameter columns (and `rule`), copied from each point's first run.
    pub(crate) fn new(params: Vec<String>) -> Self {
        Self { params, z: Z95, current: None, done: Vec::new(), first_rows: None, converged: 0, diverged: 0 }
    }

    /// The same with Wilson intervals at `z` (a map's confidence, see [`z_for`]).
    pub(crate) fn with_z(self, z: f64) -> Self {
        Self { z, ..self }
    }

    /// Adds a part of the runs table (rows in point-major order, following the previous part).
    pub(crate) fn push(&mut self, runs: &DataFrame) -> Result<()> {
        let point = runs.column(col::POINT).map_err(pl(CTX))?.u32().map_err(pl(CTX))?.clone();
        let status = runs.column(col::STATUS).map_err(pl(CTX))?.str().map_err(pl(CTX))?.clone();
        let settle = runs.column(col::SETTLE_TRIAL).map_err(pl(CTX))?.u64().map_err(pl(CTX))?.clone();
        let errors = runs.column(col::FINAL_ERRORS).map_err(pl(CTX))?.u32().map_err(pl(CTX))?.clone();
        let mapping = runs.column(col::MAPPING_ACCURACY).map_err(pl(CTX))?.f64().map_err(pl(CTX))?.clone();
        let firsts = runs.select(self.params.iter().map(|s| s.as_str())).map_err(pl(CTX))?;
        for (row, ((((p, st), s), e), m)) in
            point.iter().zip(status.iter()).zip(settle.iter()).zip(errors.iter()).zip(mapping.iter()).enumerate()
        {
            let p = p.ok_or_else(|| Error::polars(CTX, PolarsError::NoData("null point".into())))?;
            if self.current.as_ref().is_none_or(|c| c.0 != p) {
                if let Some(c) = self.current.take() {
                    self.done.push(c);
                }
                self.current = Some((p, PointAcc::default()));
                let first = firsts.slice(row as i64, 1);
                match self.first_rows.as_mut() {
                    None => self.first_rows = Some(first),
                    Some(df) => {
                        df.vstack_mut(&first).map_err(pl(CTX))?;
                    }
                }
            }
            let acc = &mut self.current.as_mut().expect("current point").1;
            acc.runs += 1;
            match st {
                Some(x) if x == Status::Converged.name() => acc.converged += 1,
                Some(x) if x == Status::Diverged.name() => acc.diverged += 1,
                _ => {}
            }
            if let Some(s) = s {
                acc.settle.add(s);
            }
            if let Some(e) = e {
                acc.final_errors.add(e as u64);
            }
            if let Some(m) = m {
                acc.mapping_sum += m;
                acc.mapping_n += 1;
            }
        }
        Ok(())
    }

    /// The finished points, as a frame in the `points` schema; with `all`, the last point too.
    pub(crate) fn take(&mut self, all: bool) -> Result<Option<DataFrame>> {
        if all && let Some(c) = self.current.take() {
            self.done.push(c);
        }
        if self.done.is_empty() {
            return Ok(None);
        }
        let done = std::mem::take(&mut self.done);
        // One first row per point started: the finished points', then the current point's.
        let firsts = self.first_rows.take().expect("first rows of the points");
        let rest = firsts.height() - done.len();
        self.first_rows = (rest > 0).then(|| firsts.slice(done.len() as i64, rest));
        let mut firsts = firsts.slice(0, done.len());
        // One chunk per column, as the other columns have (the Parquet writer needs aligned chunks).
        firsts.rechunk_mut();
        let q = |h: &Histogram, q: f64| h.quantile(q);
        let f = |name: &str, v: Vec<Option<f64>>| Column::new(name.into(), v);
        let mut cols = vec![Column::new(col::POINT.into(), done.iter().map(|d| d.0).collect::<Vec<u32>>())];
        cols.extend(firsts.columns().iter().cloned());
        cols.push(Column::new(col::RUNS.into(), done.iter().map(|d| d.1.runs).collect::<Vec<u32>>()));
        cols.push(Column::new(col::CONVERGED.into(), done.iter().map(|d| d.1.converged).collect::<Vec<u32>>()));
        cols.push(Column::new(col::DIVERGED.into(), done.iter().map(|d| d.1.diverged).collect::<Vec<u32>>()));
        for (metric, errors) in [(col::SETTLE_TRIAL, false), (col::FINAL_ERRORS, true)] {
            cols.push(f(&col::summary(metric, col::MEAN), done.iter().map(|d| d.1.hist(errors).mean()).collect()));
            for (stat, p) in [(col::P10, 0.1), (col::P50, 0.5), (col::P90, 0.9)] {
                cols.push(f(&col::summary(metric, stat), done.iter().map(|d| q(d.1.hist(errors), p)).collect()));
            }
        }
        cols.push(f(
            col::MEAN_MAPPING_ACCURACY,
            done.iter().map(|d| (d.1.mapping_n > 0).then(|| d.1.mapping_sum / d.1.mapping_n as f64)).collect(),
        ));
        let w: Vec<(f64, f64, f64)> = done.iter().map(|d| wilson_z(d.1.converged, d.1.runs, self.z)).collect();
        cols.push(Column::new(col::SUCCESS_RATE.into(), w.iter().map(|x| x.0).collect::<Vec<f64>>()));
        cols.push(Column::new(col::SUCCESS_LO.into(), w.iter().map(|x| x.1).collect::<Vec<f64>>()));
        cols.push(Column::new(col::SUCCESS_HI.into(), w.iter().map(|x| x.2).collect::<Vec<f64>>()));
        self.converged += done.iter().map(|d| d.1.converged as u64).sum::<u64>();
        self.diverged += done.iter().map(|d| d.1.diverged as u64).sum::<u64>();
        Ok(Some(DataFrame::new(done.len(), cols).map_err(pl(CTX))?))
    }

    /// Finished points waiting to be written.
    pub(crate) fn pending(&self) -> usize {
        self.done.len()
    }
}

/// One curve trial of a point: its errors' histogram and, in an adapting sweep, its widths.
#[derive(Debug, Clone, Default)]
struct TrialAcc {
    errors: Histogram,
    sigma_t: Vec<f64>,
    sigma_o: Vec<f64>,
}

/// The mean of `v` and its `q`-quantile (linear interpolation, as the histograms').
fn float_stat(v: &[f64], q: Option<f64>) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    match q {
        None => Some(v.iter().sum::<f64>() / v.len() as f64),
        Some(q) => {
            let mut s = v.to_vec();
            s.sort_by(f64::total_cmp);
            Some(crate::stats::quantile_sorted(&s, q))
        }
    }
}

/// Builds `curve_summary.parquet` from the curves, a part at a time.
#[derive(Default)]
pub(crate) struct CurvesAgg {
    current: Option<(u32, BTreeMap<u64, TrialAcc>)>,
    done: Vec<(u32, BTreeMap<u64, TrialAcc>)>,
    /// Whether the curves carry widths (an adapting sweep's): the summary then does too.
    widths: bool,
}

impl CurvesAgg {
    /// Adds a part of the curves table (rows in point-major order, following the previous part).
    pub(crate) fn push(&mut self, curves: &DataFrame) -> Result<()> {
        const C: &str = "aggregating curves";
        let point = curves.column(col::POINT).map_err(pl(C))?.u32().map_err(pl(C))?.clone();
        let trial = curves.column(col::TRIAL).map_err(pl(C))?.u64().map_err(pl(C))?.clone();
        let errors = curves.column(col::ERRORS).map_err(pl(C))?.u32().map_err(pl(C))?.clone();
        let width = |name: &str| -> Result<Option<Vec<Option<f64>>>> {
            let Ok(c) = curves.column(name) else { return Ok(None) };
            Ok(Some(c.f64().map_err(pl(C))?.iter().collect()))
        };
        let (st, so) = (width(col::SIGMA_T)?, width(col::SIGMA_O)?);
        self.widths |= st.is_some();
        for (row, ((p, t), e)) in point.iter().zip(trial.iter()).zip(errors.iter()).enumerate() {
            let (Some(p), Some(t), Some(e)) = (p, t, e) else { continue };
            if self.current.as_ref().is_none_or(|c| c.0 != p) {
                if let Some(c) = self.current.take() {
                    self.done.push(c);
                }
                self.current = Some((p, BTreeMap::new()));
            }
            let acc = self.current.as_mut().expect("current point").1.entry(t).or_default();
            acc.errors.add(e as u64);
            if let (Some(st), Some(so)) = (&st, &so) {
                acc.sigma_t.extend(st[row]);
                acc.sigma_o.extend(so[row]);
            }
        }
        Ok(())
    }

    /// The finished points' rows in the `curve_summary` schema; with `all`, the last point's too.
    pub(crate) fn take(&mut self, all: bool) -> Result<DataFrame> {
        if all && let Some(c) = self.current.take() {
            self.done.push(c);
        }
        let done = std::mem::take(&mut self.done);
        let rows: Vec<(u32, u64, &TrialAcc)> =
            done.iter().flat_map(|(p, m)| m.iter().map(move |(t, h)| (*p, *t, h))).collect();
        let f = |name: &str, g: &dyn Fn(&Histogram) -> Option<f64>| {
            Column::new(name.into(), rows.iter().map(|r| g(&r.2.errors)).collect::<Vec<Option<f64>>>())
        };
        let mut cols = vec![
            Column::new(col::POINT.into(), rows.iter().map(|r| r.0).collect::<Vec<u32>>()),
            Column::new(col::TRIAL.into(), rows.iter().map(|r| r.1).collect::<Vec<u64>>()),
            Column::new(col::RUNS.into(), rows.iter().map(|r| r.2.errors.len() as u32).collect::<Vec<u32>>()),
            f(&col::summary(col::ERROR, col::MEAN), &Histogram::mean),
            f(&col::summary(col::ERROR, col::SD), &Histogram::sd),
            f(&col::summary(col::ERROR, col::MIN), &Histogram::min),
            f(&col::summary(col::ERROR, col::P10), &|h| h.quantile(0.1)),
            f(&col::summary(col::ERROR, col::P50), &|h| h.quantile(0.5)),
            f(&col::summary(col::ERROR, col::P90), &|h| h.quantile(0.9)),
            f(&col::summary(col::ERROR, col::MAX), &Histogram::max),
        ];
        if self.widths {
            for (name, of) in [
                (col::SIGMA_T, (|a: &TrialAcc| &a.sigma_t) as fn(&TrialAcc) -> &Vec<f64>),
                (col::SIGMA_O, |a| &a.sigma_o),
            ] {
                for (stat, q) in
                    [(col::MEAN, None), (col::P10, Some(0.1)), (col::P50, Some(0.5)), (col::P90, Some(0.9))]
                {
                    let v: Vec<Option<f64>> = rows.iter().map(|r| float_stat(of(r.2), q)).collect();
                    cols.push(Column::new(col::summary(name, stat).into(), v));
                }
            }
        }
        DataFrame::new(rows.len(), cols).map_err(pl("aggregating curves"))
    }

    /// Finished points waiting to be written.
    pub(crate) fn pending(&self) -> usize {
        self.done.len()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The histogram's statistics equal polars' on the same values.
    #[test]
    fn histogram_statistics_equal_polars() {
        let mut rng = crate::run::event_rng(3);
        for n in [1usize, 2, 3, 10, 57, 400] {
            let vals: Vec<u64> = (0..n).map(|_| rand::RngExt::random_range(&mut rng, 0..40u64)).collect();
            let mut h = Histogram::default();
            vals.iter().for_each(|&v| h.add(v));
            let s = Series::new("v".into(), vals.iter().map(|&v| v as f64).collect::<Vec<f64>>());
            for q in [0.1, 0.5, 0.9] {
                let want = s.quantile_reduce(q, QuantileMethod::Linear).unwrap().value().extract::<f64>();
                assert_eq!(h.quantile(q), want, "n = {n}, q = {q}");
            }
            assert_eq!(h.mean(), s.mean());
            let sd = s.std(1);
            match (h.sd(), sd) {
                (Some(a), Some(b)) => assert!((a - b).abs() <= 1e-12 * b.max(1.0), "n = {n}: sd {a} vs {b}"),
                (a, b) => assert_eq!(a.is_none(), b.is_none_or(f64::is_nan), "n = {n}: sd {a:?} vs {b:?}"),
            }
            assert_eq!(h.min(), s.min::<f64>().unwrap());
            assert_eq!(h.max(), s.max::<f64>().unwrap());
        }
    }

    #[test]
    fn wilson_interval_holds_the_rate() {
        for (c, n) in [(0, 10), (10, 10), (3, 7), (1, 1)] {
            let (p, lo, hi) = wilson(c, n);
            assert!(lo <= p && p <= hi && lo >= 0.0 && hi <= 1.0, "{c}/{n}: {lo} {p} {hi}");
        }
        let (_, lo, hi) = wilson(5, 10);
        assert!((lo - 0.2366).abs() < 1e-4 && (hi - 0.7634).abs() < 1e-4);
    }

    /// The normal quantiles of common confidences, to 1e-8.
    #[test]
    fn z_of_confidence_matches_the_normal_quantile() {
        assert_eq!(z_for(0.95), Z95);
        for (c, z) in [
            (0.9, 1.6448536269514722),
            (0.99, 2.5758293035489004),
            (0.5, 0.6744897501960817),
            (0.999, 3.2905267314918945),
        ] {
            assert!((z_for(c) - z).abs() < 1e-8 * z, "{c}: {} vs {z}", z_for(c));
        }
    }
}
