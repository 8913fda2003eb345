//! `error_curve.png` (mean matching error over replicates vs trial, with ±1 sd and p10–p90
//! bands) and `rules.png` (error curves per learning rule; diverged runs left out and counted).

use super::*;
use crate::stats::quantile_sorted;
use std::collections::{BTreeMap, HashSet};

pub(crate) use super::{axis_short, best_worst};

/// Each point's value of the swept axis `a` as the labels write it (`None`: not a column).
pub(crate) fn axis_values(s: &Sweep, a: &str) -> Result<Option<Vec<String>>> {
    if !s.points.has(a) {
        return Ok(None);
    }
    Ok(Some(match s.points.column(a).map(|c| c.dtype().is_numeric()) {
        Ok(true) => s.points.f64s(a)?.into_iter().map(|v| v.map(num).unwrap_or_default()).collect(),
        _ => s.points.strs(a)?,
    }))
}

/// The per-point values of the swept axes, as "σ=0.4, η=0.1".
pub(crate) fn point_labels(s: &Sweep, skip: &[&str]) -> Result<Vec<String>> {
    let n = s.points.height();
    let mut labels = vec![Vec::<String>::new(); n];
    for a in &s.axes {
        if skip.contains(&a.as_str()) {
            continue;
        }
        let Some(vals) = axis_values(s, a)? else { continue };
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
        d.f64s(&col::summary(col::ERROR, col::MEAN))?,
        d.f64s(&col::summary(col::ERROR, col::SD))?,
        d.f64s(&col::summary(col::ERROR, col::P10))?,
        d.f64s(&col::summary(col::ERROR, col::P90))?,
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

/// The x axis' title of a chart against the trial.
pub(super) const TRIAL_DESC: &str = "trial (double-touching trials)";

/// The mesh of a chart against the trial: a light grid, `y_desc` on its y axis, as many x
/// ticks as fit the chart's width up to `xmax`.
pub(super) fn trial_mesh<'a, DB, Y>(
    chart: &mut ChartContext<'a, DB, Cartesian2d<RangedCoordf64, Y>>,
    xmax: f64,
    (x_desc, y_desc): (&str, &str),
    path: &Path,
) -> Result<()>
where
    DB: DrawingBackend + 'a,
    Y: Ranged<ValueType = f64> + plotters::coord::ranged1d::ValueFormatter<f64>,
{
    let avail = chart.plotting_area().dim_in_pixel().0;
    let xticks = frame::tick_count(avail, frame::widest([num(xmax), num(xmax / 3.0)]));
    chart
        .configure_mesh()
        .light_line_style(WHITE)
        .bold_line_style(RGBColor(225, 225, 225))
        .x_labels(xticks)
        .y_labels(8)
        .x_desc(x_desc)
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
#[derive(Clone)]
pub(super) struct Line {
    pub(crate) label: String,
    pub(crate) curve: Curve,
    pub(crate) look: frame::Look,
}

/// The chart builder of a chart against the trial up to `xmax` in `area`: margins that keep
/// the last tick label inside, and the caption fitted to the width.
pub(super) fn trial_builder<'a, 'b, DB: DrawingBackend>(
    area: &'a DrawingArea<DB, plotters::coord::Shift>,
    caption: Option<&str>,
    xmax: f64,
) -> ChartBuilder<'a, 'b, DB> {
    let mut b = ChartBuilder::on(area);
    let right = frame::right_margin(frame::widest([num(xmax)]));
    b.margin(12).margin_right(right).x_label_area_size(70).y_label_area_size(90);
    if let Some(c) = caption {
        let px = frame::fit_px(c, LABEL_PX, area.dim_in_pixel().0);
        b.caption(c, font(px));
    }
    b
}

/// The legend of `lines` (and with `bands` their bands) across a figure `width` pixels wide.
pub(super) fn curve_legend(lines: &[Line], bands: bool, width: u32) -> frame::Legend {
    let mut entries: Vec<frame::Entry> = lines.iter().map(|l| (frame::Swatch::Line(l.look), l.label.clone())).collect();
    if bands {
        let c = lines.first().map_or(RGBColor(90, 90, 90), |l| l.look.colour);
        let each = if lines.len() > 1 { " (in each line's colour)" } else { "" };
        entries.push((frame::Swatch::Band(c, 0.32), format!("±1 sd band{each}")));
        entries.push((frame::Swatch::Band(c, 0.12), format!("p10–p90 band{each}")));
    }
    frame::Legend::new(entries, width)
}

/// Draws `lines` (mean, and with `bands` the ±1 sd and p10–p90 bands) of mismatched connections
/// against the trial into `area` (their legend is the caller's: [`curve_legend`]).
pub(super) fn draw_lines(area: &Area, caption: Option<&str>, lines: &[Line], bands: bool, path: &Path) -> Result<()> {
    let xmax = lines.iter().flat_map(|l| l.curve.trial.iter().copied()).fold(1.0f64, f64::max);
    let ymax = lines
        .iter()
        .flat_map(|l| l.curve.mean.iter().zip(&l.curve.sd).map(|(m, s)| m + s).chain(l.curve.p90.iter().copied()))
        .filter(|v| v.is_finite())
        .fold(1.0f64, f64::max)
        * 1.05;
    let mut chart = trial_builder(area, caption, xmax).build_cartesian_2d(0f64..xmax, 0f64..ymax).map_err(de(path))?;
    trial_mesh(&mut chart, xmax, (TRIAL_DESC, "mismatched connections"), path)?;
    for l in lines {
        let c = &l.curve;
        if bands && c.trial.len() > 1 {
            let band = |lo: Vec<f64>, hi: Vec<f64>| -> Vec<(f64, f64)> {
                let mut pts: Vec<(f64, f64)> = c.trial.iter().copied().zip(hi).collect();
                pts.extend(c.trial.iter().copied().zip(lo).rev());
                pts
            };
            let colour = l.look.colour;
            let outer = band(c.p10.clone(), c.p90.clone());
            chart.draw_series(std::iter::once(Polygon::new(outer, colour.mix(0.10).filled()))).map_err(de(path))?;
            let inner = band(
                c.mean.iter().zip(&c.sd).map(|(m, s)| (m - s).max(0.0)).collect(),
                c.mean.iter().zip(&c.sd).map(|(m, s)| m + s).collect(),
            );
            chart.draw_series(std::iter::once(Polygon::new(inner, colour.mix(0.22).filled()))).map_err(de(path))?;
        }
    }
    for (k, l) in lines.iter().enumerate() {
        draw_curve(&mut chart, &l.curve.trial, &l.curve.mean, l.look, k, path)?;
    }
    Ok(())
}

/// One series: its line and, at about 8 places (offset by its index `k` so that lines on top of
/// each other show all their markers), its marker.
pub(super) fn draw_curve<'a, DB, Y>(
    chart: &mut ChartContext<'a, DB, Cartesian2d<RangedCoordf64, Y>>,
    xs: &[f64],
    ys: &[f64],
    look: frame::Look,
    k: usize,
    path: &Path,
) -> Result<()>
where
    DB: DrawingBackend + 'a,
    Y: Ranged<ValueType = f64>,
{
    let pts: Vec<(f64, f64)> = xs.iter().copied().zip(ys.iter().copied()).collect();
    chart.draw_series(LineSeries::new(pts.iter().copied(), look.colour.stroke_width(3))).map_err(de(path))?;
    let at = frame::marker_indices(pts.len(), 8, k * 3);
    for i in at {
        chart.plotting_area().draw(&look.marker(pts[i], 6)).map_err(de(path))?;
    }
    Ok(())
}

/// Writes the curves of `lines` beside the figure at `path`: a row per (line, trial).
pub(super) fn write_curves(lines: &[(u64, &Line)], path: &Path) -> Result<()> {
    let mut d =
        frame::Data::new(&["point", "series", "trial", "runs", "error_mean", "error_sd", "error_p10", "error_p90"]);
    for (p, l) in lines {
        let c = &l.curve;
        for k in 0..c.trial.len() {
            d.row(vec![
                p.to_string(),
                l.label.clone(),
                frame::cell(Some(c.trial[k])),
                c.runs[k].to_string(),
                frame::cell(Some(c.mean[k])),
                frame::cell(Some(c.sd[k])),
                frame::cell(Some(c.p10[k])),
                frame::cell(Some(c.p90[k])),
            ]);
        }
    }
    d.write(path)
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
        lines.push(Line { label, curve: c.clone(), look: frame::look(k) });
    }
    let title = s.title(&format!("Mean matching error over replicates{what}"));
    let sub = match chosen.as_slice() {
        [(p, _)] => s.params(Some(*p)),
        _ => s.params(None),
    };
    let legend = curve_legend(&lines, true, WIDE.0);
    let (root, area) = frame::framed(path, (WIDE.0, WIDE.1 + legend.height()), &title, &sub)?;
    let area = legend.below(&area, path)?;
    draw_lines(&area, None, &lines, true, path)?;
    root.present().map_err(de(path))?;
    let shown: Vec<(u64, &Line)> = chosen.iter().map(|c| c.0).zip(&lines).collect();
    write_curves(&shown, path)?;
    Ok(Drawn::Figure(notes))
}

/// The most panels `rules.png` draws (one per combination of the other swept values).
const MAX_RULE_PANELS: usize = 12;

fn rules(s: &Sweep, path: &Path) -> Result<Drawn> {
    let Some((_, rule_axis)) = s.axis(col::LEARNER_RULE) else {
        return Ok(Drawn::Skipped(format!("{} is not a swept axis", col::LEARNER_RULE)));
    };
    let rule_names: Vec<String> = rule_axis.values.iter().map(ToString::to_string).collect();
    let curves = match curves_without_diverged(s)? {
        Some(c) => c,
        None => summary_curves(s)?,
    };
    let ids = s.points.u64s(col::POINT)?;
    let runs = s.points.u64s(col::RUNS)?;
    let div = s.points.u64s(col::DIVERGED)?;
    // A panel per combination of the other swept values, in the grid's order; a line per rule.
    let other = point_labels(s, &[col::LEARNER_RULE])?;
    let rule = s.points.strs(col::LEARNER_RULE)?;
    let mut groups: Vec<(String, Vec<usize>)> = Vec::new();
    for (k, label) in other.iter().enumerate() {
        match groups.iter_mut().find(|g| &g.0 == label) {
            Some(g) => g.1.push(k),
            None => groups.push((label.clone(), vec![k])),
        }
    }
    let all_groups = groups.len();
    groups.truncate(MAX_RULE_PANELS);
    let single = groups.len() <= 1;
    let (mut notes, mut shown, mut panels) = (Vec::new(), Vec::new(), Vec::new());
    for (name, members) in &groups {
        let (mut lines, mut diverged) = (Vec::new(), Vec::new());
        for &k in members {
            let p = ids[k].unwrap_or(0);
            let (n, d) = (runs[k].unwrap_or(0), div[k].unwrap_or(0));
            let look = frame::look(rule_names.iter().position(|r| *r == rule[k]).unwrap_or(0));
            let curve = curves.get(&p).cloned().unwrap_or_default();
            let mut label = format!("{}: {d} of {n} diverged", rule[k]);
            notes.push(format!(
                "{}: {label}{}",
                s.point_name(p),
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
            if d > 0 {
                diverged.push(format!("{} {d}/{n}", rule[k]));
            }
            lines.push((p, Line { label: if single { label } else { rule[k].clone() }, curve, look }));
        }
        let mut caption = name.clone();
        if !diverged.is_empty() {
            caption += &format!("; diverged: {}", diverged.join(", "));
        }
        panels.push((caption, lines));
    }
    let bands = panels.iter().all(|p| p.1.len() <= 3);
    let legend_lines: Vec<Line> = if single {
        panels.first().map(|p| p.1.iter().map(|l| l.1.clone()).collect()).unwrap_or_default()
    } else {
        rule_names
            .iter()
            .enumerate()
            .map(|(k, r)| Line { label: r.clone(), curve: Curve::default(), look: frame::look(k) })
            .collect()
    };
    let cols = panels.len().clamp(1, 3);
    let rows = panels.len().div_ceil(cols).max(1);
    let width = if single { WIDE.0 } else { cols as u32 * 560 };
    let legend = curve_legend(&legend_lines, bands, width);
    let body = (width, if single { WIDE.1 } else { rows as u32 * 400 } + legend.height());
    let title = s.title("Matching error per learning rule (diverged runs left out)");
    let mut sub = s.params(None);
    if all_groups > groups.len() {
        sub += &format!(
            "\nthe first {} of {all_groups} combinations of the other swept values (rules.csv has those drawn)",
            groups.len()
        );
    }
    let (root, area) = frame::framed(path, body, &title, &sub)?;
    let area = legend.below(&area, path)?;
    for ((caption, lines), a) in panels.iter().zip(area.split_evenly((rows, cols)).iter()) {
        let cap = if single { None } else { Some(caption.as_str()) };
        let drawn: Vec<Line> = lines.iter().map(|(_, l)| l.clone()).collect();
        draw_lines(a, cap, &drawn, bands, path)?;
        shown.extend(lines.iter().map(|(p, l)| (*p, l.clone())));
    }
    root.present().map_err(de(path))?;
    write_curves(&shown.iter().map(|(p, l)| (*p, l)).collect::<Vec<_>>(), path)?;
    Ok(Drawn::Figure(notes))
}
