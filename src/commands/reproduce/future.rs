//! SUMMARY.md's rows for the paper's future work (§6): the paper's exact parameters under each
//! way of adapting the anchoring, the band of starting σ in which binding succeeds, and the
//! largest interference rate at which 90% of the runs still bind. Each row is read from the
//! sweep's own `points.parquet`; nothing here knows what the numbers should be.

use crate::error::{Error, Result};
use crate::report::curves::axis_short;
use crate::report::lines::{self, BINDS, Fit};
use crate::report::{Style, Sweep, Table};
use crate::schema::{self, col};
use crate::store::manifest::Manifest;
use std::collections::BTreeMap;
use std::path::Path;

use col::{LEARNER_ADAPT as ADAPT, LEARNER_ETA as ETA, LEARNER_SIGMA as SIGMA, RUN_TRIALS as TRIALS};

/// "adapt at T trials: rate (lo to hi)" for every point of a `paper-exact-*` sweep.
pub(crate) fn exact_line(dir: &Path) -> Result<String> {
    let p = Table::read(dir, schema::POINTS)?;
    let (r, lo, hi) = (p.f64s(col::SUCCESS_RATE)?, p.f64s(col::SUCCESS_LO)?, p.f64s(col::SUCCESS_HI)?);
    let ids = p.u64s(col::POINT)?;
    let t90 = trials_to_bind(dir)?;
    let parts: Vec<String> = (0..p.height())
        .map(|k| {
            let by = match ids[k].and_then(|id| t90.get(&id)) {
                Some(Some(t)) => format!(", 90% by trial {}", Style::Fixed(0).or_dash(Some(*t as f64))),
                Some(None) => ", 90% not reached".to_string(),
                None => String::new(),
            };
            Ok(format!(
                "{}: {} ({} to {}){by}",
                point_label(&p, k)?,
                Style::Percent.or_dash(r[k]),
                Style::Percent.or_dash(lo[k]),
                Style::Percent.or_dash(hi[k])
            ))
        })
        .collect::<Result<_>>()?;
    Ok(parts.join("; "))
}

/// "adapt at T trials" for row `k` of a `paper-exact-*` sweep's `points.parquet`.
pub(crate) fn point_label(p: &Table, k: usize) -> Result<String> {
    let adapt = p.strs(ADAPT)?;
    let trials = if p.has(TRIALS) { p.u64s(TRIALS)? } else { vec![None; p.height()] };
    let at = trials[k].map_or(String::new(), |t| format!(" at {} trials", Style::Fixed(0).or_dash(Some(t as f64))));
    Ok(format!("{}{at}", adapt[k]))
}

/// Per point, the first curve trial at which at least 90% of its runs have no mismatched
/// connection (`None`: never within the run), from `curves.parquet`.
pub(crate) fn trials_to_bind(dir: &Path) -> Result<BTreeMap<u64, Option<u64>>> {
    // point -> trial -> (runs, runs with no error)
    let at = crate::report::zero_share::zero_counts(&Table::read(dir, schema::CURVES)?)?;
    Ok(at
        .into_iter()
        .map(|(p, per)| {
            let first =
                per.into_iter().find(|(_, (n, z))| *n > 0 && f64::from(*z) >= BINDS * f64::from(*n)).map(|(t, _)| t);
            (p, first)
        })
        .collect())
}

/// The band of starting σ where at least half the runs bind, per `adapt` value (see [`band`]).
pub(crate) struct Band {
    /// The grid's starting σs.
    pub(crate) of: usize,
    /// Per `adapt` value: the starting σs that bind at the η where they are most, that η, and
    /// (for an adapting value) the points it does worse at than fixed σ.
    pub(crate) modes: BTreeMap<String, Mode>,
    /// The points where fixed σ (`adapt = none`) binds in at least 90% of the runs.
    pub(crate) fixed90: usize,
    /// The grid's span in decades.
    span: f64,
}

/// One `adapt` value's band.
pub(crate) struct Mode {
    pub(crate) count: u32,
    pub(crate) eta: f64,
    pub(crate) worse: u32,
}

impl Band {
    /// The band's width in decades: the share of the grid's starting σs that bind, times the
    /// grid's span in decades.
    pub(crate) fn decades(&self, m: &Mode) -> f64 {
        self.span * f64::from(m.count) / self.of as f64
    }
}

/// The band of starting σ where at least half the runs bind, per `adapt` value: its width in
/// decades at the η where it is widest, and how many points that bind in >= 90% of runs without
/// adaptation an adaptive mode does worse at (Wilson intervals that do not overlap).
pub(crate) fn band(dir: &Path) -> Result<Band> {
    let s = Sweep::load(dir)?;
    let p = &s.points;
    let no_axis = || Error::file(Manifest::path(&s.dir), format!("the sweep does not sweep {SIGMA} on a log axis"));
    let (_, ax) = s.axis(SIGMA).ok_or_else(no_axis)?;
    let vals = crate::report::maps::nums(ax).unwrap_or_default();

    if vals.len() < 2 || vals[0] <= 0.0 {
        return Err(no_axis());
    }
    let span = (vals[vals.len() - 1] / vals[0]).log10();
    let (adapt, eta, sigma) = (p.strs(ADAPT)?, p.f64s(ETA)?, p.f64s(SIGMA)?);
    let (r, lo, hi) = (p.f64s(col::SUCCESS_RATE)?, p.f64s(col::SUCCESS_LO)?, p.f64s(col::SUCCESS_HI)?);
    // (adapt, eta) -> binding points; (eta, sigma) -> the lower bound of the fixed width's rate.
    let mut bands: BTreeMap<(String, u64), u32> = BTreeMap::new();
    let mut fixed_at: BTreeMap<(u64, u64), f64> = BTreeMap::new();
    let key = |v: Option<f64>| v.unwrap_or(f64::NAN).to_bits();
    for k in 0..p.height() {
        let e = bands.entry((adapt[k].clone(), key(eta[k]))).or_default();
        if r[k].is_some_and(|r| r >= 0.5) {
            *e += 1;
        }
        if adapt[k] == "none" && r[k].is_some_and(|r| r >= BINDS) {
            fixed_at.insert((key(eta[k]), key(sigma[k])), lo[k].unwrap_or(0.0));
        }
    }
    let mut worse: BTreeMap<String, u32> = BTreeMap::new();
    for k in 0..p.height() {
        if let Some(&flo) = fixed_at.get(&(key(eta[k]), key(sigma[k]))) {
            let w = worse.entry(adapt[k].clone()).or_default();
            if hi[k].is_some_and(|h| h < flo) {
                *w += 1;
            }
        }
    }
    let mut modes: BTreeMap<String, Mode> = BTreeMap::new();
    for ((a, e), n) in bands {
        let w = worse.get(&a).copied().unwrap_or(0);
        let best = modes.entry(a).or_insert(Mode { count: 0, eta: f64::from_bits(e), worse: w });
        if n > best.count {
            (best.count, best.eta) = (n, f64::from_bits(e));
        }
    }
    Ok(Band { of: vals.len(), modes, fixed90: fixed_at.len(), span })
}

/// SUMMARY.md's line of [`band`].
pub(crate) fn band_line(dir: &Path) -> Result<String> {
    let b = band(dir)?;
    let mut parts = Vec::new();
    for (a, m) in &b.modes {
        let mut line = format!(
            "{a}: {} of {} starting sigmas, about {} decades (eta = {})",
            m.count,
            b.of,
            Style::Fixed(2).or_dash(Some(b.decades(m))),
            Style::Fixed(3).or_dash(Some(m.eta))
        );
        if a != "none" {
            line += &format!(", worse than fixed sigma at {} of its {} points with >= 90%", m.worse, b.fixed90);
        }
        parts.push(line);
    }
    Ok(parts.join("; "))
}

/// Per interference kind, the largest rate at which at least 90% of the runs bind, per `adapt`.
pub(crate) fn interference_line(dir: &Path) -> Result<String> {
    interference_line_by(&Sweep::load(dir)?, |series| series.largest_at_least(BINDS).map(|q| q.x))
}

/// Per interference kind and `adapt` value, the rate `at` picks of its series ("none" where it
/// picks none): the line of SUMMARY.md's interference rows, for either criterion.
pub(crate) fn interference_line_by(s: &Sweep, at: impl Fn(&lines::Series) -> Option<f64>) -> Result<String> {
    let Fit::Lines { panels, .. } = lines::panels(s)? else {
        return Err(Error::file(
            Manifest::path(&s.dir),
            "its grid is not one rate at a time; run the shipped spec again",
        ));
    };
    let parts: Vec<String> = panels
        .iter()
        .map(|panel| {
            let per: Vec<String> = panel
                .series
                .iter()
                .map(|series| {
                    let x = at(series).map_or("none".to_string(), crate::report::num);
                    format!("{} {x}", series.value)
                })
                .collect();
            format!("{}: {}", axis_short(&panel.path), per.join(", "))
        })
        .collect();
    Ok(parts.join("; "))
}
