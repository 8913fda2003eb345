//! A map's final tables, merged over its rounds and written atomically, then sealed in
//! `tables.sha256`: `runs` (every run, its finest point and replicate, and its `round`),
//! `points` (one row per measured point: the sweep's `points` columns at the map's confidence,
//! with `round` first measured and `decided`), `map` (one row per finest-grid point: measured or
//! interpolated rate, and class) and `boundary` (the finest cells the contour crosses).

use super::manifest::MapManifest;
use super::plan::{Cell, Class, Count, Grid, Rule, State, product};
use crate::error::{Error, Result};
use crate::schema::{self, BOUNDARY, MAP, POINTS, RUNS, col};
use crate::spec::{Sweep, Value};
use polars::prelude::*;
use std::collections::BTreeMap;
use std::path::Path;

fn pl(ctx: &'static str) -> impl Fn(PolarsError) -> Error {
    move |e| Error::polars(ctx, e)
}

/// The files of a map's final tables.
pub(crate) fn map_tables() -> Vec<String> {
    [RUNS, POINTS, MAP, BOUNDARY].iter().map(|t| schema::table_file(t)).collect()
}

/// Writes the four tables of the map in `dir` from its merged rounds (`state` and `rounds` as
/// [`super::rounds::replay`] gives them), and seals them.
pub(crate) fn write_all(
    dir: &Path,
    mm: &MapManifest,
    sweep: &Sweep,
    state: &State,
    rounds: &[super::rounds::RoundData],
) -> Result<()> {
    let m = super::rounds::map_of(sweep)?;
    let (grid, rule) = (m.grid(), super::rounds::rule(m));
    let mut runs = merged_runs(dir, rounds)?;
    let mut points = points_frame(&runs, &rule, rounds, &state.counts)?;
    let view = MapView::new(&grid, &rule, state);
    let values = axis_values(sweep);
    let mut map = view.map_frame(&values, &sweep.axis_paths())?;
    let mut boundary = view.boundary_frame(&values, &sweep.axis_paths())?;
    for (t, df) in [(RUNS, &mut runs), (POINTS, &mut points), (MAP, &mut map), (BOUNDARY, &mut boundary)] {
        crate::store::parquet::write_final(&dir.join(schema::table_file(t)), df, &mm.spec_hash, Some(&mm.spec))?;
    }
    crate::store::seal::write_table_sums(dir, &map_tables())
}

/// Every round's runs, with `point` its finest index, `replicate` counted over rounds, and
/// `round`; sorted by point and replicate.
fn merged_runs(dir: &Path, rounds: &[super::rounds::RoundData]) -> Result<DataFrame> {
    let mut all: Option<DataFrame> = None;
    for r in rounds {
        let path = super::rounds::round_dir(dir, r.number).join(schema::table_file(RUNS));
        let mut df = r.runs.clone();
        let bad = |e: PolarsError| Error::file(&path, crate::store::parquet::one_line(&e));
        let local = df.column(col::POINT).map_err(bad)?.u32().map_err(bad)?.clone();
        let rep = df.column(col::REPLICATE).map_err(bad)?.u32().map_err(bad)?.clone();
        let origin = |p: Option<u32>| p.and_then(|p| r.origins.get(p as usize)).copied().unwrap_or_default();
        let point: Vec<u32> = local.iter().map(|p| origin(p).0 as u32).collect();
        let replicate: Vec<u32> =
            local.iter().zip(rep.iter()).map(|(p, k)| (origin(p).1 + k.unwrap_or(0) as u64) as u32).collect();
        df.with_column(Column::new(col::POINT.into(), point)).map_err(bad)?;
        df.with_column(Column::new(col::REPLICATE.into(), replicate)).map_err(bad)?;
        df.with_column(Column::new(col::ROUND.into(), vec![r.number as u32; df.height()])).map_err(bad)?;
        match all.as_mut() {
            None => all = Some(df),
            Some(a) => {
                a.vstack_mut(&df).map_err(pl("merging the rounds' runs"))?;
            }
        }
    }
    let all = all.ok_or_else(|| Error::file(dir, "the map has no merged round"))?;
    all.sort([col::POINT, col::REPLICATE], SortMultipleOptions::default()).map_err(pl("sorting the map's runs"))
}

/// The sweep's `points` columns over the merged runs (intervals at the map's confidence), with
/// the round each point was first measured in and whether it is decided (from `counts`, the
/// points' counts over the rounds).
fn points_frame(
    runs: &DataFrame,
    rule: &Rule,
    rounds: &[super::rounds::RoundData],
    counts: &BTreeMap<u64, Count>,
) -> Result<DataFrame> {
    let params = crate::sweep::merge::param_columns(runs).map_err(|e| Error::file("runs", e))?;
    let mut agg = crate::sweep::aggregate::PointsAgg::new(params).with_z(rule.z);
    agg.push(runs)?;
    let mut df = agg.take(true)?.ok_or_else(|| Error::file("runs", "no runs"))?;
    let mut first: BTreeMap<u64, u32> = BTreeMap::new();
    for r in rounds {
        for &f in r.counts.keys() {
            first.entry(f).or_insert(r.number as u32);
        }
    }
    let ids: Vec<u64> =
        df.column(col::POINT).map_err(pl(CTX))?.u32().map_err(pl(CTX))?.iter().map(|p| p.unwrap_or(0) as u64).collect();
    let round: Vec<u32> = ids.iter().map(|f| first[f]).collect();
    let decided: Vec<bool> = ids.iter().map(|f| rule.class(counts[f]) != Class::Undecided).collect();
    df.with_column(Column::new(col::ROUND.into(), round)).map_err(pl(CTX))?;
    df.with_column(Column::new(col::DECIDED.into(), decided)).map_err(pl(CTX))?;
    Ok(df)
}

const CTX: &str = "building the map's tables";

/// Each axis's finest values, as numbers.
fn axis_values(sweep: &Sweep) -> Vec<Vec<f64>> {
    sweep
        .dims
        .iter()
        .map(|d| d.axes()[0].values.iter().map(|v| if let Value::Num(x) = v { *x } else { f64::NAN }).collect())
        .collect()
}

/// The finest grid seen through the measured points and the leaf cells.
pub(crate) struct MapView<'a> {
    grid: &'a Grid,
    rule: &'a Rule,
    counts: &'a BTreeMap<u64, Count>,
    /// The rate and class of every finest point (measured, or from its leaf cell).
    pub(crate) rate: Vec<f64>,
    pub(crate) class: Vec<Class>,
}

impl<'a> MapView<'a> {
    /// Rates and classes: a measured point's own; an unmeasured point's from the first leaf cell
    /// (in cell order) holding it: the multilinear interpolation of the corners' rates, and the
    /// corners' class when they all agree and are decided, else `undecided`.
    pub(crate) fn new(grid: &'a Grid, rule: &'a Rule, state: &'a State) -> MapView<'a> {
        let n = grid.len() as usize;
        let (mut rate, mut class) = (vec![f64::NAN; n], vec![Class::Undecided; n]);
        let mut seen = vec![false; n];
        for (&f, &c) in &state.counts {
            rate[f as usize] = rule.interval(c).0;
            class[f as usize] = rule.class(c);
            seen[f as usize] = true;
        }
        for cell in &state.cells {
            let corners: Vec<(Vec<u64>, Count)> = cell
                .corners()
                .into_iter()
                .map(|c| {
                    let k = state.counts.get(&grid.index(&c)).copied().unwrap_or_default();
                    (c, k)
                })
                .collect();
            let classes: Vec<Class> = corners.iter().map(|(_, k)| rule.class(*k)).collect();
            let agreed = if classes.iter().all(|&c| c == classes[0]) { classes[0] } else { Class::Undecided };
            let span: Vec<Vec<u64>> = cell.lo.iter().zip(&cell.hi).map(|(&l, &h)| (l..=h).collect()).collect();
            for x in product(&span) {
                let f = grid.index(&x) as usize;
                if seen[f] {
                    continue;
                }
                seen[f] = true;
                rate[f] = interpolate(cell, &x, &corners, rule);
                class[f] = agreed;
            }
        }
        MapView { grid, rule, counts: &state.counts, rate, class }
    }

    /// `map.parquet`: one row per finest point.
    fn map_frame(&self, values: &[Vec<f64>], axes: &[String]) -> Result<DataFrame> {
        let n = self.grid.len();
        let coords: Vec<Vec<u64>> = (0..n).map(|f| self.grid.coords(f)).collect();
        let mut cols = vec![Column::new(col::POINT.into(), (0..n).map(|f| f as u32).collect::<Vec<u32>>())];
        for (d, a) in axes.iter().enumerate() {
            cols.push(Column::new(a.into(), coords.iter().map(|c| values[d][c[d] as usize]).collect::<Vec<f64>>()));
        }
        let runs: Vec<u32> = (0..n).map(|f| self.counts.get(&f).map_or(0, |c| c.runs as u32)).collect();
        cols.push(Column::new(col::MEASURED.into(), runs.iter().map(|&r| r > 0).collect::<Vec<bool>>()));
        cols.push(Column::new(col::RUNS.into(), runs));
        cols.push(Column::new(col::SUCCESS_RATE.into(), self.rate.clone()));
        cols.push(Column::new(col::CLASS.into(), self.class.iter().map(|c| c.name()).collect::<Vec<&str>>()));
        DataFrame::new(n as usize, cols).map_err(pl(CTX))
    }

    /// The finest cells on the contour: those whose corners are not all above nor all below.
    /// Returns each with its index (first axis slowest over `res - 1` cells an axis), low
    /// corner, whether both classes meet in it, and the pooled counts of its measured corners
    /// above and below.
    pub(crate) fn boundary_cells(&self) -> Vec<(u64, Vec<u64>, bool, Count, Count)> {
        let d = self.grid.dims();
        let lows: Vec<Vec<u64>> = (0..d).map(|_| (0..self.grid.res - 1).collect()).collect();
        let mut out = Vec::new();
        for (k, lo) in product(&lows).into_iter().enumerate() {
            let cell = Cell { hi: lo.iter().map(|x| x + 1).collect(), lo: lo.clone() };
            let (mut above, mut below, mut undecided) = (Count::default(), Count::default(), false);
            let (mut n_above, mut n_below) = (0, 0);
            for c in cell.corners() {
                let f = self.grid.index(&c);
                let side = match self.class[f as usize] {
                    Class::Above => {
                        n_above += 1;
                        &mut above
                    }
                    Class::Below => {
                        n_below += 1;
                        &mut below
                    }
                    Class::Undecided => {
                        undecided = true;
                        continue;
                    }
                };
                if let Some(m) = self.counts.get(&f) {
                    side.runs += m.runs;
                    side.converged += m.converged;
                }
            }
            let pure = !undecided && (n_above == 0 || n_below == 0);
            if !pure {
                out.push((k as u64, lo, n_above > 0 && n_below > 0, above, below));
            }
        }
        out
    }

    fn boundary_frame(&self, values: &[Vec<f64>], axes: &[String]) -> Result<DataFrame> {
        let cells = self.boundary_cells();
        let mut cols = vec![Column::new(col::CELL.into(), cells.iter().map(|c| c.0 as u32).collect::<Vec<u32>>())];
        for (d, a) in axes.iter().enumerate() {
            for (end, off) in [(col::LO, 0), (col::HI, 1)] {
                let v: Vec<f64> = cells.iter().map(|c| values[d][(c.1[d] + off) as usize]).collect();
                cols.push(Column::new(col::bound(a, end).into(), v));
            }
        }
        cols.push(Column::new(col::CROSSING.into(), cells.iter().map(|c| c.2).collect::<Vec<bool>>()));
        let side = |c: Count| (c.runs > 0).then(|| self.rule.interval(c));
        for (names, pick) in [([col::ABOVE_LO, col::ABOVE_HI], 3usize), ([col::BELOW_LO, col::BELOW_HI], 4)] {
            let iv: Vec<Option<(f64, f64, f64)>> =
                cells.iter().map(|c| side(if pick == 3 { c.3 } else { c.4 })).collect();
            cols.push(Column::new(names[0].into(), iv.iter().map(|x| x.map(|x| x.1)).collect::<Vec<Option<f64>>>()));
            cols.push(Column::new(names[1].into(), iv.iter().map(|x| x.map(|x| x.2)).collect::<Vec<Option<f64>>>()));
        }
        DataFrame::new(cells.len(), cols).map_err(pl(CTX))
    }
}

/// The multilinear interpolation at `x` of the corners' rates of `cell`.
fn interpolate(cell: &Cell, x: &[u64], corners: &[(Vec<u64>, Count)], rule: &Rule) -> f64 {
    corners
        .iter()
        .map(|(c, k)| {
            let w: f64 = (0..x.len())
                .map(|d| {
                    let span = (cell.hi[d] - cell.lo[d]) as f64;
                    let t = (x[d] - cell.lo[d]) as f64 / span;
                    if c[d] == cell.hi[d] { t } else { 1.0 - t }
                })
                .product();
            w * rule.interval(*k).0
        })
        .sum()
}
