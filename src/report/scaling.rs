//! `scaling.png`: the scaling law of binding in a sweep over the node count (`body.nt`, at least
//! three values): the trials and the events until 90% of a point's runs are bound, against N,
//! log-log, one series per way of anchoring (the best fixed σ at each N; each adapting mode), with
//! the fitted exponent and its bootstrap 95% interval. REPORT.md gets the numbers behind it and,
//! per N, what the body's event table says about where binding stops and why.

use super::frame::{self, Swatch};
use super::*;
use crate::body::{Body, EventTable, Truth};
use crate::learner::Adapt;
use rand::{RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use std::collections::BTreeMap;
use std::fmt::Write as _;

/// `scaling.png`.
pub(crate) const SCALING: FnPlot = FnPlot { file: "scaling.png", title: "Scaling law of binding", draw };

/// The share of a point's runs that must be bound: the trial at which it is reached is the
/// point's "trials to bind".
pub(crate) const LEVEL: f64 = 0.9;
/// Bootstrap resamples of the exponent's interval.
const RESAMPLES: usize = 2000;
/// The fewest node counts with a value that a fit needs.
const MIN_FIT: usize = 3;

/// One grid point's runs, as the law reads them.
#[derive(Debug, Clone)]
struct Runs {
    point: u64,
    n: usize,
    sigma: f64,
    budget: u64,
    /// Settle trials of the runs, `None` for a run that is not bound at its end.
    settle: Vec<Option<u64>>,
    /// Events per trial over the point's runs (events / trials run).
    events_per_trial: f64,
}

/// The trial by which `LEVEL` of the runs are bound (bound from then on to their end): the
/// ceil(LEVEL n)-th smallest settle trial, `None` when fewer runs are bound.
pub(crate) fn trials_to_level(settle: &[Option<u64>]) -> Option<u64> {
    let need = ((LEVEL * settle.len() as f64) - 1e-9).ceil().max(1.0) as usize;
    let mut s: Vec<u64> = settle.iter().flatten().copied().collect();
    if s.len() < need {
        return None;
    }
    s.sort_unstable();
    Some(s[need - 1])
}

/// Least squares of ln y on ln x: (slope, intercept).
pub(crate) fn loglog_fit(pts: &[(f64, f64)]) -> Option<(f64, f64)> {
    if pts.len() < 2 {
        return None;
    }
    let m = pts.len() as f64;
    let (lx, ly): (Vec<f64>, Vec<f64>) = pts.iter().map(|&(x, y)| (x.ln(), y.ln())).unzip();
    let (mx, my) = (lx.iter().sum::<f64>() / m, ly.iter().sum::<f64>() / m);
    let sxx: f64 = lx.iter().map(|x| (x - mx) * (x - mx)).sum();
    if sxx <= 0.0 {
        return None;
    }
    let sxy: f64 = lx.iter().zip(&ly).map(|(x, y)| (x - mx) * (y - my)).sum();
    let b = sxy / sxx;
    Some((b, my - b * mx))
}

/// One series of the figure at one N: the point it takes (the best σ for fixed σ), its trials
/// and events to bind, or the share bound when it does not get there.
#[derive(Debug, Clone)]
pub(crate) struct At {
    pub(crate) n: usize,
    point: u64,
    pub(crate) sigma: f64,
    pub(crate) budget: u64,
    pub(crate) bound: f64,
    runs: usize,
    pub(crate) trials: Option<u64>,
    pub(crate) events: Option<f64>,
    /// Events per trial of the point.
    rate: f64,
}

/// The point of `cands` (one N) that binds soonest; if none gets to the level, the one with the
/// most runs bound (ties: the smaller σ).
fn best(cands: &[&Runs], settle: impl Fn(&Runs) -> Vec<Option<u64>>) -> Option<At> {
    cands
        .iter()
        .map(|r| {
            let s = settle(r);
            let t = trials_to_level(&s);
            let bound = s.iter().flatten().count() as f64 / s.len().max(1) as f64;
            At {
                n: r.n,
                point: r.point,
                sigma: r.sigma,
                budget: r.budget,
                bound,
                runs: s.len(),
                trials: t,
                events: t.map(|t| t as f64 * r.events_per_trial),
                rate: r.events_per_trial,
            }
        })
        .min_by(|a, b| {
            let key = |x: &At| (x.trials.unwrap_or(u64::MAX), -x.bound);
            key(a).partial_cmp(&key(b)).unwrap_or(std::cmp::Ordering::Equal).then(a.sigma.total_cmp(&b.sigma))
        })
}

/// A series: its name and, per N ascending, the group of points it chooses from.
struct Series {
    name: String,
    /// Whether this is the fixed-σ series (the best σ at each N).
    fixed: bool,
    groups: BTreeMap<usize, Vec<Runs>>,
}

impl Series {
    fn pick(&self, settle: impl Fn(&Runs) -> Vec<Option<u64>> + Copy) -> Vec<At> {
        self.groups.values().filter_map(|g| best(&g.iter().collect::<Vec<_>>(), settle)).collect()
    }
}

/// The exponent of trials (or events, `events`) against N over the N's that bind, with a
/// percentile bootstrap 95% interval: each point's runs resampled with replacement (the best σ
/// chosen again in each resample), from a generator seeded with the sweep's seed.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Law {
    pub(crate) exponent: f64,
    intercept: f64,
    pub(crate) lo: f64,
    pub(crate) hi: f64,
    pub(crate) fitted: usize,
}

fn law(series: &Series, seed: u64, events: bool) -> Option<Law> {
    let value = |a: &At| if events { a.events } else { a.trials.map(|t| t as f64) };
    let pts = |ats: &[At]| -> Vec<(f64, f64)> {
        ats.iter().filter_map(|a| Some((a.n as f64, value(a)?))).filter(|p| p.1 > 0.0).collect()
    };
    let base = pts(&series.pick(|r| r.settle.clone()));
    if base.len() < MIN_FIT {
        return None;
    }
    let (exponent, intercept) = loglog_fit(&base)?;
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed ^ if events { 0xe5 } else { 0x75 });
    let mut slopes = Vec::with_capacity(RESAMPLES);
    for _ in 0..RESAMPLES {
        // One draw of indices per point, in the series' order, so the resample is reproducible.
        let mut draws: BTreeMap<u64, Vec<Option<u64>>> = BTreeMap::new();
        for r in series.groups.values().flatten() {
            let k = r.settle.len();
            draws.insert(r.point, (0..k).map(|_| r.settle[rng.random_range(0..k)]).collect());
        }
        let p = pts(&series.pick(|r| draws[&r.point].clone()));
        if p.len() >= MIN_FIT
            && let Some((b, _)) = loglog_fit(&p)
        {
            slopes.push(b);
        }
    }
    if slopes.len() < RESAMPLES / 2 {
        return Some(Law { exponent, intercept, lo: f64::NAN, hi: f64::NAN, fitted: base.len() });
    }
    slopes.sort_by(f64::total_cmp);
    let q = |p: f64| crate::stats::quantile_sorted(&slopes, p);
    Some(Law { exponent, intercept, lo: q(0.025), hi: q(0.975), fitted: base.len() })
}

/// The series of a sweep over `body.nt`: the fixed-σ points (`learner.adapt = none`, or no
/// adapt axis) as one series taking the best σ at each N, and one series per adapting mode
/// and starting σ. `None` when the sweep is not over at least three node counts.
fn series_of(s: &Sweep) -> Result<Option<Vec<Series>>> {
    let Some((dim, _)) = s.axis(col::BODY_NT) else { return Ok(None) };
    if s.spec.dims[dim].len() < 3 {
        return Ok(None);
    }
    let (rp, st, tr, ev) = (
        s.runs.u64s(col::POINT)?,
        s.runs.u64s(col::SETTLE_TRIAL)?,
        s.runs.u64s(col::TRIALS)?,
        s.runs.u64s(col::EVENTS)?,
    );
    let mut by_point: BTreeMap<u64, (Vec<Option<u64>>, u64, u64)> = BTreeMap::new();
    for k in 0..s.runs.height() {
        let Some(p) = rp[k] else { continue };
        let e = by_point.entry(p).or_default();
        e.0.push(st[k]);
        e.1 += tr[k].unwrap_or(0);
        e.2 += ev[k].unwrap_or(0);
    }
    let mut fixed = Series { name: String::new(), fixed: true, groups: BTreeMap::new() };
    let mut adapting: BTreeMap<(String, u64), Series> = BTreeMap::new();
    let mut sigmas: Vec<f64> = Vec::new();
    for (p, cfg) in s.spec.points.iter().enumerate() {
        let Some((settle, trials, events)) = by_point.remove(&(p as u64)) else { continue };
        let l = &cfg.learner;
        let r = Runs {
            point: p as u64,
            n: cfg.body.nt,
            sigma: l.sigma_t,
            budget: cfg.plan.trials,
            settle,
            events_per_trial: if trials > 0 { events as f64 / trials as f64 } else { 0.0 },
        };
        if l.adapt == Adapt::None {
            if !sigmas.contains(&l.sigma_t) {
                sigmas.push(l.sigma_t);
            }
            fixed.groups.entry(r.n).or_default().push(r);
        } else {
            let name = format!("{} from σ = {}", l.adapt.name(), num(l.sigma_t));
            let key = (l.adapt.name().to_string(), l.sigma_t.to_bits());
            adapting
                .entry(key)
                .or_insert_with(|| Series { name, fixed: false, groups: BTreeMap::new() })
                .groups
                .entry(r.n)
                .or_default()
                .push(r);
        }
    }
    sigmas.sort_by(f64::total_cmp);
    let mut out = Vec::new();
    if !fixed.groups.is_empty() {
        fixed.name = if sigmas.len() > 1 {
            format!("fixed σ, best of {} at each N", sigmas.iter().map(|&x| num(x)).collect::<Vec<_>>().join(", "))
        } else {
            format!("fixed σ = {}", sigmas.first().map_or(String::new(), |&x| num(x)))
        };
        out.push(fixed);
    }
    out.extend(adapting.into_values());
    Ok(Some(out))
}

/// What the event table says at one N: the true partner's share of a t-node's occlusions, its
/// ratio to the strongest wrong one, the nodes a touch can occlude, and how far binding must
/// spread from the cue nodes. Medians over the t-nodes with a true partner.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct TableStats {
    pub(crate) share: f64,
    pub(crate) ratio: f64,
    pub(crate) support: f64,
    pub(crate) events_per_trial: f64,
    pub(crate) cues: usize,
    /// The largest grid distance (steps between neighbouring nodes, 8-neighbourhood in 2-D) of
    /// a t-node from the nearest cue t-node; `None` without cues.
    pub(crate) cue_distance: Option<usize>,
}

pub(crate) fn table_stats(table: &EventTable, truth: &Truth, grid: (usize, usize)) -> TableStats {
    let (mut share, mut ratio, mut support) = (Vec::new(), Vec::new(), Vec::new());
    for i in 0..table.nt {
        let row: Vec<f64> = (0..table.no).map(|j| table.get(i, j)).collect();
        let total: f64 = row.iter().sum();
        let partners: Vec<usize> = truth.of_t(i).collect();
        if partners.is_empty() || total <= 0.0 {
            continue;
        }
        let true_p: f64 = partners.iter().map(|&j| row[j]).sum();
        let wrong = (0..table.no).filter(|j| !partners.contains(j)).map(|j| row[j]).fold(0.0, f64::max);
        share.push(true_p / total);
        ratio.push(if wrong > 0.0 { true_p / partners.len() as f64 / wrong } else { f64::INFINITY });
        support.push(row.iter().filter(|&&p| p > 0.0).count() as f64);
    }
    let median = |mut v: Vec<f64>| {
        v.sort_by(f64::total_cmp);
        if v.is_empty() { f64::NAN } else { crate::stats::quantile_sorted(&v, 0.5) }
    };
    let cues = table.cues(crate::body::CUE_THRESHOLD).t;
    let (rows, cols) = grid;
    let at = |k: usize| (k / cols.max(1), k % cols.max(1));
    let cue_distance = (!cues.is_empty() && rows * cols == table.nt).then(|| {
        (0..table.nt)
            .map(|k| {
                let (r, c) = at(k);
                cues.iter()
                    .map(|&q| {
                        let (qr, qc) = at(q);
                        r.abs_diff(qr).max(c.abs_diff(qc))
                    })
                    .min()
                    .unwrap_or(0)
            })
            .max()
            .unwrap_or(0)
    });
    TableStats {
        share: median(share),
        ratio: median(ratio),
        support: median(support),
        events_per_trial: table.event_probability(),
        cues: cues.len(),
        cue_distance,
    }
}

/// [`table_stats`] of each node count's body (the first point at that N), from the table cache.
pub(crate) fn body_stats(s: &Sweep) -> Result<BTreeMap<usize, TableStats>> {
    let mut out = BTreeMap::new();
    for cfg in &s.spec.points {
        if out.contains_key(&cfg.body.nt) {
            continue;
        }
        let body: Body = cfg.body.build()?;
        let table = crate::body::cache::table(&cfg.body, &body, None);
        let grid = body.grids().map_or((1, cfg.body.nt), |g| g.0);
        out.insert(cfg.body.nt, table_stats(&table, &body.truth(), grid));
    }
    Ok(out)
}

/// One series of a sweep over N, summarised: its choice at each N and the fitted laws of
/// trials and of events.
pub(crate) struct Summary {
    pub(crate) name: String,
    /// Whether this is the fixed-σ series (the best σ at each N).
    pub(crate) fixed: bool,
    pub(crate) at: Vec<At>,
    pub(crate) trials: Option<Law>,
    pub(crate) events: Option<Law>,
}

/// The series of a sweep over at least three node counts, summarised (`None` for another
/// shape of sweep).
pub(crate) fn summarise(s: &Sweep) -> Result<Option<Vec<Summary>>> {
    let Some(series) = series_of(s)? else { return Ok(None) };
    Ok(Some(
        series
            .iter()
            .map(|x| Summary {
                name: x.name.clone(),
                fixed: x.fixed,
                at: x.pick(|r| r.settle.clone()),
                trials: law(x, s.spec.seed, false),
                events: law(x, s.spec.seed, true),
            })
            .collect(),
    ))
}

fn draw(s: &Sweep, path: &Path) -> Result<Drawn> {
    let Some(sums) = summarise(s)? else { return Ok(Drawn::NotApplicable) };
    if sums.is_empty() {
        return Ok(Drawn::Skipped("scaling.png: no runs in runs.parquet".into()));
    }
    let picks: Vec<Vec<At>> = sums.iter().map(|x| x.at.clone()).collect();
    let laws: Vec<[Option<Law>; 2]> = sums.iter().map(|x| [x.trials, x.events]).collect();
    let series = &sums;
    let title = s.title(&format!("Trials and events until {} of the runs are bound", Style::Percent.of(LEVEL)));
    let legend = frame::Legend::new(legend(series, &laws), 1400);
    let (root, area) = frame::framed(path, (1400, 560 + legend.height()), &title, &s.params(None))?;
    let main = legend.below(&area, path)?;
    let panels = main.split_evenly((1, 2));
    for (which, a) in panels.iter().enumerate() {
        panel(a, &picks, &laws, which == 1, path)?;
    }
    root.present().map_err(de(path))?;
    let mut d = frame::Data::new(&[
        "series",
        "n",
        "point",
        "sigma",
        "runs",
        "bound_share",
        "budget",
        "trials_to_90",
        "events_to_90",
    ]);
    for (x, ats) in series.iter().zip(&picks) {
        for a in ats {
            d.row(vec![
                x.name.clone(),
                a.n.to_string(),
                a.point.to_string(),
                num(a.sigma),
                a.runs.to_string(),
                frame::cell(Some(a.bound)),
                a.budget.to_string(),
                frame::cell(a.trials.map(|t| t as f64)),
                frame::cell(a.events),
            ]);
        }
    }
    d.write(path)?;
    Ok(Drawn::Figure(notes(s, series, &picks, &laws)?))
}

pub(crate) fn law_text(l: &Option<Law>, what: &str) -> String {
    match l {
        Some(l) if l.lo.is_finite() => {
            format!("{what} ∝ N^{:.2} [{:.2}, {:.2}] ({} N)", l.exponent, l.lo, l.hi, l.fitted)
        }
        Some(l) => format!("{what} ∝ N^{:.2} ({} N; too few resamples bind for an interval)", l.exponent, l.fitted),
        None => format!("{what}: fewer than {MIN_FIT} N bind, no fit"),
    }
}

fn legend(series: &[Summary], laws: &[[Option<Law>; 2]]) -> Vec<frame::Entry> {
    let mut e: Vec<frame::Entry> = series
        .iter()
        .zip(laws)
        .enumerate()
        .map(|(k, (x, l))| {
            (
                Swatch::Line(frame::look(k)),
                format!("{}: {}; {}", x.name, law_text(&l[0], "trials"), law_text(&l[1], "events")),
            )
        })
        .collect();
    if series.iter().flat_map(|x| &x.at).any(|a| a.trials.is_none()) {
        let what = format!("fewer than {} bound within the budget (drawn at the budget)", Style::Percent.of(LEVEL));
        e.push((Swatch::Ring(RGBColor(90, 90, 90)), what));
    }
    e
}

fn panel(area: &Area, picks: &[Vec<At>], laws: &[[Option<Law>; 2]], events: bool, path: &Path) -> Result<()> {
    let value = |a: &At| if events { a.events } else { a.trials.map(|t| t as f64) };
    // A point that does not bind is drawn at its budget (in events: the budget times its rate).
    let censored = |a: &At| a.trials.is_none().then_some(a.budget as f64 * if events { a.rate } else { 1.0 });
    let xs: Vec<f64> = picks.iter().flatten().map(|a| a.n as f64).collect();
    let ys: Vec<f64> =
        picks.iter().flatten().filter_map(|a| value(a).or_else(|| censored(a))).filter(|&y| y > 0.0).collect();
    if xs.is_empty() || ys.is_empty() {
        return Ok(());
    }
    let (x0, x1) = span(&xs);
    let (y0, y1) = span(&ys);
    let mut chart = ChartBuilder::on(area)
        .margin(16)
        .margin_right(30)
        .x_label_area_size(70)
        .y_label_area_size(110)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(de(path))?;
    chart
        .configure_mesh()
        .light_line_style(WHITE)
        .bold_line_style(RGBColor(225, 225, 225))
        .x_labels(0)
        .y_labels(0)
        .x_desc("N (nodes a layer), log")
        .y_desc(if events { "events until 90% bound, log" } else { "trials until 90% bound, log" })
        .axis_desc_style(font(LABEL_PX))
        .draw()
        .map_err(de(path))?;
    decade_ticks(&mut chart, area, (x0, x1), (y0, y1), &xs, path)?;
    for (k, (ats, l)) in picks.iter().zip(laws).enumerate() {
        let look = frame::look(k);
        if let Some(l) = l[events as usize] {
            let fx: Vec<f64> = ats.iter().filter(|a| value(a).is_some()).map(|a| a.n as f64).collect();
            let (a, b) = span_raw(&fx);
            let line = [a, b].map(|x| (x.ln(), l.intercept + l.exponent * x.ln()));
            chart
                .draw_series(std::iter::once(PathElement::new(line.to_vec(), look.colour.stroke_width(2))))
                .map_err(de(path))?;
        }
        for a in ats {
            if let Some(y) = value(a) {
                chart.plotting_area().draw(&look.marker(((a.n as f64).ln(), y.ln()), 7)).map_err(de(path))?;
            } else if let Some(y) = censored(a).filter(|&y| y > 0.0) {
                let at = ((a.n as f64).ln(), y.ln());
                chart
                    .plotting_area()
                    .draw(&(EmptyElement::at(at) + Circle::new((0, 0), 7 + 3 * k as i32, look.colour.stroke_width(3))))
                    .map_err(de(path))?;
            }
        }
    }
    Ok(())
}

/// A log axis range (in ln) around `v` with a margin.
fn span(v: &[f64]) -> (f64, f64) {
    let (a, b) = span_raw(v);
    let pad = ((b / a).ln() * 0.08).max(0.15);
    (a.ln() - pad, b.ln() + pad)
}

fn span_raw(v: &[f64]) -> (f64, f64) {
    let a = v.iter().copied().fold(f64::INFINITY, f64::min);
    let b = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    (a, b)
}

/// Ticks of both log axes: x at the swept N, y at the powers of ten (and 2 and 5 times them
/// when the range spans fewer than three decades), with their grid lines.
fn decade_ticks(
    chart: &mut Chart,
    area: &Area,
    (x0, x1): (f64, f64),
    (y0, y1): (f64, f64),
    xs: &[f64],
    path: &Path,
) -> Result<()> {
    use plotters::style::text_anchor::{HPos, Pos, VPos};
    let grid = RGBColor(225, 225, 225);
    let mut ns: Vec<f64> = xs.to_vec();
    ns.sort_by(f64::total_cmp);
    ns.dedup();
    let mut ys = Vec::new();
    let (lo, hi) = (y0.exp().log10().floor() as i32, y1.exp().log10().ceil() as i32);
    let steps: &[f64] = if hi - lo < 4 { &[1.0, 2.0, 5.0] } else { &[1.0] };
    for d in lo..=hi {
        for &m in steps {
            let y = m * 10f64.powi(d);
            if y.ln() >= y0 && y.ln() <= y1 {
                ys.push(y);
            }
        }
    }
    let vertical = ns.iter().map(|&n| PathElement::new(vec![(n.ln(), y0), (n.ln(), y1)], grid.stroke_width(1)));
    chart.draw_series(vertical).map_err(de(path))?;
    let horizontal = ys.iter().map(|&y| PathElement::new(vec![(x0, y.ln()), (x1, y.ln())], grid.stroke_width(1)));
    chart.draw_series(horizontal).map_err(de(path))?;
    let (bx, by) = area.get_base_pixel();
    let below = font(TICK_PX).pos(Pos::new(HPos::Center, VPos::Top));
    for &n in &ns {
        let (px, py) = chart.backend_coord(&(n.ln(), y0));
        let (tx, ty) = (px - bx, py - by);
        area.draw(&PathElement::new(vec![(tx, ty), (tx, ty + 5)], BLACK.stroke_width(1))).map_err(de(path))?;
        area.draw(&Text::new(num(n), (tx, ty + 8), below.clone())).map_err(de(path))?;
    }
    let left = font(TICK_PX).pos(Pos::new(HPos::Right, VPos::Center));
    for &y in &ys {
        let (px, py) = chart.backend_coord(&(x0, y.ln()));
        let (tx, ty) = (px - bx, py - by);
        area.draw(&PathElement::new(vec![(tx - 5, ty), (tx, ty)], BLACK.stroke_width(1))).map_err(de(path))?;
        area.draw(&Text::new(power_label(y), (tx - 8, ty), left.clone())).map_err(de(path))?;
    }
    Ok(())
}

/// A tick label of a log axis: 10⁴, 2×10⁴, 5×10⁴ (below 1,000 the number itself).
fn power_label(y: f64) -> String {
    if y < 1000.0 {
        return num(y);
    }
    let d = y.log10().floor() as i32;
    let m = (y / 10f64.powi(d)).round() as i64;
    const SUP: [char; 10] = ['⁰', '¹', '²', '³', '⁴', '⁵', '⁶', '⁷', '⁸', '⁹'];
    let exp: String = d.to_string().chars().map(|c| SUP[c.to_digit(10).unwrap_or(0) as usize]).collect();
    if m == 1 { format!("10{exp}") } else { format!("{m}×10{exp}") }
}

/// REPORT.md's notes: how the figure is read, the fitted laws, a table per series, and the
/// bodies' statistics per N.
fn notes(s: &Sweep, series: &[Summary], picks: &[Vec<At>], laws: &[[Option<Law>; 2]]) -> Result<Vec<String>> {
    let mut n = vec![format!(
        "A point's trials to bind: the trial from which {} of its runs stay bound to their end (the ceil(0.9 x runs)-th smallest settle trial); events to bind: those trials times the point's measured events per trial. Fixed σ takes, at each N, the σ that binds soonest (or, where none gets to {}, the one with the most runs bound). A hollow circle: fewer than {} bound within the budget, drawn at the budget. The exponent is the least-squares slope of ln(trials) on ln N over the N that bind; its interval the 2.5-97.5 percentiles of {RESAMPLES} bootstrap resamples of each point's runs (the best σ chosen again in each).",
        Style::Percent.of(LEVEL),
        Style::Percent.of(LEVEL),
        Style::Percent.of(LEVEL)
    )];
    for (x, l) in series.iter().zip(laws) {
        n.push(format!("{}: {}; {}.", x.name, law_text(&l[0], "trials"), law_text(&l[1], "events")));
    }
    let stats = body_stats(s)?;
    for (x, ats) in series.iter().zip(picks) {
        let mut t = format!(
            "{}:\n\n  | N | σ | runs | bound at the end | trials to bind | events to bind | events a node | budget |\n  |---:|---:|---:|---:|---:|---:|---:|---:|\n",
            x.name
        );
        for a in ats {
            let _ = writeln!(
                t,
                "  | {} | {} | {} | {} | {} | {} | {} | {} |",
                a.n,
                num(a.sigma),
                a.runs,
                Style::Percent.of(a.bound),
                a.trials.map_or("-".into(), |v| num(v as f64)),
                a.events.map_or("-".into(), |v| num(v.round())),
                a.events.map_or("-".into(), |v| num((v / a.n as f64).round())),
                num(a.budget as f64)
            );
        }
        n.push(t.trim_end().to_string());
    }
    let mut t = "The bodies' event tables (medians over the t-nodes): the true partner's share of a t-node's occlusions, its ratio to the strongest wrong o-node, the o-nodes a touch can occlude, events per trial, cue t-nodes (one candidate partner) and the largest distance in nodes from a t-node to the nearest cue:\n\n  | N | true share | true / strongest wrong | o-nodes a touch occludes | events per trial | cue t-nodes | farthest from a cue |\n  |---:|---:|---:|---:|---:|---:|---:|\n".to_string();
    for (nn, st) in &stats {
        let _ = writeln!(
            t,
            "  | {nn} | {:.3} | {:.2} | {} | {:.5} | {} | {} |",
            st.share,
            st.ratio,
            num(st.support),
            st.events_per_trial,
            st.cues,
            st.cue_distance.map_or("-".into(), |d| d.to_string())
        );
    }
    n.push(t.trim_end().to_string());
    Ok(n)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn trials_to_level_takes_the_ninetieth_percent_run() {
        let mut s: Vec<Option<u64>> = (1..=10).map(Some).collect();
        assert_eq!(trials_to_level(&s), Some(9));
        s[9] = None;
        assert_eq!(trials_to_level(&s), Some(9), "9 of 10 bound is 90%");
        s[0] = None;
        assert_eq!(trials_to_level(&s), None, "8 of 10 is not");
        let fifty: Vec<Option<u64>> = (1..=50).map(Some).collect();
        assert_eq!(trials_to_level(&fifty), Some(45));
    }

    #[test]
    fn the_fit_recovers_a_power_law() {
        let pts: Vec<(f64, f64)> = [25.0, 49.0, 100.0, 400.0].iter().map(|&n: &f64| (n, 3.0 * n.powf(2.2))).collect();
        let (b, a) = loglog_fit(&pts).unwrap();
        assert!((b - 2.2).abs() < 1e-12 && (a - 3f64.ln()).abs() < 1e-9, "{b} {a}");
        assert!(loglog_fit(&pts[..1]).is_none());
    }

    #[test]
    fn power_labels() {
        assert_eq!(power_label(1e8), "10⁸");
        assert_eq!(power_label(2e4), "2×10⁴");
        assert_eq!(power_label(500.0), "500");
    }
}
