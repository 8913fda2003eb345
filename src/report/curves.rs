//! `error_curve.png` (mean matching error over replicates vs trial, with ±1 sd and p10–p90
//! bands) and `rules.png` (error curves per learning rule; diverged runs left out and counted).

use super::*;
use crate::stats::quantile_sorted;
use std::collections::{BTreeMap, HashSet};

/// A short name of an axis path for legends: a learner parameter's label (`learner.sigma` →
/// `σ`), else the path's last part.
pub(crate) fn axis_short(path: &str) -> String {
    match crate::learner::params::by_path(path) {
        Some(p) => p.label.into(),
        None => path.rsplit('.').next().unwrap_or(path).to_string(),
    }
}

/// The per-point values of the swept axes, as "σ=0.4, η=0.1".
pub(crate) fn point_labels(s: &Sweep, skip: &[&str]) -> Result<Vec<String>> {
    let n = s.points.height();
    let mut labels = vec![Vec::<String>::new(); n];
    for a in &s.axes {
        if skip.contains(&a.as_str()) || !s.points.has(a) {
            continue;
        }
        let vals: Vec<String> = match s.points.column(a).map(|c| c.dtype().is_numeric()) {
            Ok(true) => s.points.f64s(a)?.into_iter().map(|v| v.map(num).unwrap_or_default()).collect(),
            _ => s.points.strs(a)?,
        };
        for (l, v) in labels.iter_mut().zip(vals) {
            l.push(format!("{}={v}", axis_short(a)));
        }
    }
    Ok(labels.into_iter().map(|l| l.join(", ")).collect())
}

/// One curve: trial → (runs, mean, sd, p10, p90).
#[derive(Debug, Clone, Default)]
pub(crate) struct Curve {
    pub(crate) trial: Vec<f64>,
    pub(crate) runs: Vec<u64>,
    pub(crate) mean: Vec<f64>,
    pub(crate) sd: Vec<f64>,
    pub(crate) p10: Vec<f64>,
    pub(crate) p90: Vec<f64>,
}

impl Curve {
    pub(crate) fn push(&mut self, t: f64, runs: u64, mean: f64, sd: f64, p10: f64, p90: f64) {
        if !(t.is_finite() && mean.is_finite()) {
            return;
        }
        self.trial.push(t);
        self.runs.push(runs);
        self.mean.push(mean);
        self.sd.push(if sd.is_finite() { sd } else { 0.0 });
        self.p10.push(if p10.is_finite() { p10 } else { mean });
        self.p90.push(if p90.is_finite() { p90 } else { mean });
    }
    pub(crate) fn max_runs(&self) -> u64 {
        self.runs.iter().copied().max().unwrap_or(0)
    }
    pub(crate) fn last_mean(&self) -> Option<f64> {
        self.mean.last().copied()
    }
}

/// Curves per point from `curve_summary.parquet`.
pub(crate) fn summary_curves(s: &Sweep) -> Result<BTreeMap<u64, Curve>> {
    let d = &s.curve_summary;
    let (p, t, r, m, sd, p10, p90) = (
        d.u64s(col::POINT)?,
        d.f64s(col::TRIAL)?,
        d.u64s(col::RUNS)?,
        d.f64s(col::MEAN)?,
        d.f64s(col::SD)?,
        d.f64s(col::P10)?,
        d.f64s(col::P90)?,
    );
    let mut out: BTreeMap<u64, Curve> = BTreeMap::new();
    for k in 0..d.height() {
        let (Some(p), Some(t), Some(m)) = (p[k], t[k], m[k]) else {
            continue;
        };
        out.entry(p).or_default().push(
            t,
            r[k].unwrap_or(0),
            m,
            sd[k].unwrap_or(f64::NAN),
            p10[k].unwrap_or(f64::NAN),
            p90[k].unwrap_or(f64::NAN),
        );
    }
    Ok(out)
}

/// Curves per point from `curves.parquet`, leaving out diverged runs.
fn curves_without_diverged(s: &Sweep) -> Result<Option<BTreeMap<u64, Curve>>> {
    let Some(c) = &s.curves else { return Ok(None) };
    let (rp, rr, st) = (s.runs.u64s(col::POINT)?, s.runs.u64s(col::REPLICATE)?, s.runs.strs(col::STATUS)?);
    let diverged: HashSet<(u64, u64)> = (0..s.runs.height())
        .filter(|&k| st[k] == crate::run::Status::Diverged.name())
        .filter_map(|k| Some((rp[k]?, rr[k]?)))
        .collect();
    let (p, r, t, e) = (c.u64s(col::POINT)?, c.u64s(col::REPLICATE)?, c.u64s(col::TRIAL)?, c.f64s(col::ERRORS)?);
    let mut groups: BTreeMap<(u64, u64), Vec<f64>> = BTreeMap::new();
    for k in 0..c.height() {
        let (Some(p), Some(r), Some(t), Some(e)) = (p[k], r[k], t[k], e[k]) else {
            continue;
        };
        if diverged.contains(&(p, r)) || !e.is_finite() {
            continue;
        }
        groups.entry((p, t)).or_default().push(e);
    }
    let mut out: BTreeMap<u64, Curve> = BTreeMap::new();
    for ((p, t), mut v) in groups {
        v.sort_by(f64::total_cmp);
        let n = v.len() as f64;
        let mean = v.iter().sum::<f64>() / n;
        let sd = if v.len() > 1 { (v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt() } else { 0.0 };
        out.entry(p).or_default().push(
            t as f64,
            v.len() as u64,
            mean,
            sd,
            quantile_sorted(&v, 0.1),
            quantile_sorted(&v, 0.9),
        );
    }
    Ok(Some(out))
}

/// The best and worst points by success rate (ties: lower / higher final error).
pub(crate) fn best_worst(s: &Sweep) -> Result<(u64, u64)> {
    let ids = s.points.u64s(col::POINT)?;
    let rate = s.points.f64s(col::SUCCESS_RATE)?;
    let fe = s.points.f64s(&col::summary(col::FINAL_ERRORS, col::MEAN))?;
    let key = |k: usize| (rate[k].unwrap_or(0.0), -fe[k].unwrap_or(f64::INFINITY));
    let cmp = |a: &usize, b: &usize| {
        let (x, y) = (key(*a), key(*b));
        x.0.total_cmp(&y.0).then(x.1.total_cmp(&y.1))
    };
    let idx: Vec<usize> = (0..s.points.height()).collect();
    let best = idx.iter().copied().max_by(cmp).unwrap_or(0);
    let worst = idx.iter().copied().min_by(cmp).unwrap_or(0);
    Ok((ids[best].unwrap_or(0), ids[worst].unwrap_or(0)))
}

/// The mesh of a chart against the trial: a light grid, `y_desc` on its y axis.
pub(super) fn trial_mesh<'a, DB, Y>(
    chart: &mut ChartContext<'a, DB, Cartesian2d<RangedCoordf64, Y>>,
    y_desc: &str,
    path: &Path,
) -> Result<()>
where
    DB: DrawingBackend + 'a,
    Y: Ranged<ValueType = f64> + plotters::coord::ranged1d::ValueFormatter<f64>,
{
    chart
        .configure_mesh()
        .light_line_style(WHITE)
        .bold_line_style(RGBColor(225, 225, 225))
        .x_desc("trial (double-touching trials)")
        .y_desc(y_desc)
        .x_label_style(font(TICK_PX))
        .y_label_style(font(TICK_PX))
        .axis_desc_style(font(LABEL_PX))
        .x_label_formatter(&|v| num(*v))
        .y_label_formatter(&|v| num(*v))
        .draw()
        .map_err(de(path))
}

/// A labelled curve of a figure.
pub(super) struct Line {
    pub(crate) label: String,
    pub(crate) curve: Curve,
    pub(crate) colour: RGBColor,
}

/// Draws `lines` (mean, and with `bands` the ±1 sd and p10–p90 bands) of mismatched connections
/// against the trial into `area`.
pub(super) fn draw_lines<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    caption: Option<&str>,
    lines: &[Line],
    bands: bool,
    path: &Path,
) -> Result<()> {
    let xmax = lines.iter().flat_map(|l| l.curve.trial.iter().copied()).fold(1.0f64, f64::max);
    let ymax = lines
        .iter()
        .flat_map(|l| l.curve.mean.iter().zip(&l.curve.sd).map(|(m, s)| m + s).chain(l.curve.p90.iter().copied()))
        .filter(|v| v.is_finite())
        .fold(1.0f64, f64::max)
        * (1.05 + 0.085 * (lines.len() + if bands { 2 } else { 0 }) as f64);
    let mut b = ChartBuilder::on(area);
    b.margin(12).margin_right(28).x_label_area_size(70).y_label_area_size(90);
    if let Some(c) = caption {
        b.caption(c, font(LABEL_PX));
    }
    let mut chart = b.build_cartesian_2d(0f64..xmax, 0f64..ymax).map_err(de(path))?;
    trial_mesh(&mut chart, "mismatched connections", path)?;
    for l in lines {
        let c = &l.curve;
        if bands && c.trial.len() > 1 {
            let band = |lo: Vec<f64>, hi: Vec<f64>| -> Vec<(f64, f64)> {
                let mut pts: Vec<(f64, f64)> = c.trial.iter().copied().zip(hi).collect();
                pts.extend(c.trial.iter().copied().zip(lo).rev());
                pts
            };
            let outer = band(c.p10.clone(), c.p90.clone());
            chart.draw_series(std::iter::once(Polygon::new(outer, l.colour.mix(0.10).filled()))).map_err(de(path))?;
            let inner = band(
                c.mean.iter().zip(&c.sd).map(|(m, s)| (m - s).max(0.0)).collect(),
                c.mean.iter().zip(&c.sd).map(|(m, s)| m + s).collect(),
            );
            chart.draw_series(std::iter::once(Polygon::new(inner, l.colour.mix(0.22).filled()))).map_err(de(path))?;
        }
    }
    for l in lines {
        let colour = l.colour;
        chart
            .draw_series(LineSeries::new(
                l.curve.trial.iter().copied().zip(l.curve.mean.iter().copied()),
                colour.stroke_width(3),
            ))
            .map_err(de(path))?
            .label(l.label.clone())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], colour.stroke_width(3)));
    }
    if bands {
        let grey = RGBColor(90, 90, 90);
        chart
            .draw_series(std::iter::empty::<Rectangle<(f64, f64)>>())
            .map_err(de(path))?
            .label("±1 sd band")
            .legend(move |(x, y)| Rectangle::new([(x, y - 7), (x + 24, y + 7)], grey.mix(0.40).filled()));
        chart
            .draw_series(std::iter::empty::<Rectangle<(f64, f64)>>())
            .map_err(de(path))?
            .label("p10–p90 band")
            .legend(move |(x, y)| Rectangle::new([(x, y - 7), (x + 24, y + 7)], grey.mix(0.15).filled()));
    }
    draw_legend(&mut chart, path)
}

/// `error_curve.png`.
pub(crate) const ERROR_CURVE: FnPlot =
    FnPlot { file: "error_curve.png", title: "Matching error curve", draw: error_curve };

/// `rules.png`.
pub(crate) const RULES: FnPlot = FnPlot { file: "rules.png", title: "Learning rules", draw: rules };

fn error_curve(s: &Sweep, path: &Path) -> Result<Drawn> {
    let curves = summary_curves(s)?;
    if curves.is_empty() {
        return Ok(Drawn::Skipped("curve_summary.parquet is empty (run.curve_every = 0?)".into()));
    }
    let ids = s.points.u64s(col::POINT)?;
    let labels = point_labels(s, &[])?;
    let label_of = |p: u64| ids.iter().position(|&q| q == Some(p)).map(|k| labels[k].clone()).unwrap_or_default();
    let (chosen, what): (Vec<(u64, &str)>, &str) = if curves.len() <= 6 {
        (curves.keys().map(|&p| (p, "")).collect(), "")
    } else {
        let (b, w) = best_worst(s)?;
        (vec![(b, "best"), (w, "worst")], ", best and worst point by success rate")
    };
    let mut lines = Vec::new();
    let mut notes = Vec::new();
    for (k, (p, tag)) in chosen.iter().enumerate() {
        let Some(c) = curves.get(p) else { continue };
        let mut label = if tag.is_empty() { format!("point {p}") } else { format!("{tag}: point {p}") };
        let pl = label_of(*p);
        if !pl.is_empty() {
            label += &format!(" ({pl})");
        }
        label += &format!(", {} runs", c.max_runs());
        notes.push(format!(
            "{label}: final mean error {} at trial {}",
            c.last_mean().map(num).unwrap_or("-".into()),
            c.trial.last().map(|t| num(*t)).unwrap_or_default()
        ));
        lines.push(Line { label, curve: c.clone(), colour: palette(k) });
    }
    let root = canvas(path, WIDE)?;
    let area = root
        .titled(&s.title(&format!("Mean matching error over replicates{what}")), font(TITLE_PX))
        .map_err(de(path))?;
    draw_lines(&area, None, &lines, true, path)?;
    root.present().map_err(de(path))?;
    Ok(Drawn::Figure(notes))
}

fn rules(s: &Sweep, path: &Path) -> Result<Drawn> {
    if !s.axes.iter().any(|a| a == col::LEARNER_RULE) {
        return Ok(Drawn::Skipped(format!("{} is not a swept axis", col::LEARNER_RULE)));
    }
    let curves = match curves_without_diverged(s)? {
        Some(c) => c,
        None => summary_curves(s)?,
    };
    let ids = s.points.u64s(col::POINT)?;
    let runs = s.points.u64s(col::RUNS)?;
    let div = s.points.u64s(col::DIVERGED)?;
    let body_axes: Vec<&str> = s.axes.iter().map(String::as_str).filter(|a| a.starts_with("body.")).collect();
    let mut skip = body_axes.clone();
    skip.push(col::LEARNER_RULE);
    let other = point_labels(s, &skip)?;
    let body_labels =
        point_labels(s, &s.axes.iter().map(String::as_str).filter(|a| !a.starts_with("body.")).collect::<Vec<_>>())?;
    let rule = if s.points.has(col::RULE) { s.points.strs(col::RULE)? } else { s.points.strs(col::LEARNER_RULE)? };
    let mut panels: BTreeMap<String, Vec<usize>> = BTreeMap::new();
    for (k, label) in body_labels.iter().enumerate() {
        panels.entry(label.clone()).or_default().push(k);
    }
    let panels: Vec<(String, Vec<usize>)> = panels.into_iter().take(4).collect();
    let root = canvas(path, WIDE)?;
    let area = root
        .titled(&s.title("Matching error per learning rule (diverged runs left out)"), font(TITLE_PX))
        .map_err(de(path))?;
    let areas = area.split_evenly((1, panels.len()));
    let mut notes = Vec::new();
    for ((name, members), a) in panels.iter().zip(&areas) {
        let mut lines = Vec::new();
        for (c, &k) in members.iter().enumerate() {
            let p = ids[k].unwrap_or(0);
            let (n, d) = (runs[k].unwrap_or(0), div[k].unwrap_or(0));
            let mut label = rule[k].clone();
            if !other[k].is_empty() {
                label += &format!(" ({})", other[k]);
            }
            label += &format!(": {d} of {n} diverged");
            let curve = curves.get(&p).cloned().unwrap_or_default();
            notes.push(format!(
                "point {p}: {label}{}",
                curve
                    .last_mean()
                    .map(|m| format!(
                        ", final mean error {} over the {} runs that did not diverge",
                        num(m),
                        curve.runs.last().copied().unwrap_or(0)
                    ))
                    .unwrap_or_else(|| ", no curve (every run diverged)".into())
            ));
            if curve.trial.is_empty() {
                label += " (no curve)";
            }
            lines.push(Line { label, curve, colour: palette(c) });
        }
        let cap = if panels.len() > 1 { Some(name.as_str()) } else { None };
        draw_lines(a, cap, &lines, lines.len() <= 3, path)?;
    }
    root.present().map_err(de(path))?;
    Ok(Drawn::Figure(notes))
}
