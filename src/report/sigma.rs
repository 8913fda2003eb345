//! `sigma.png`: the anchoring widths of an adapting sweep (`learner.adapt`) against the trial,
//! one small panel per adapting point (mean σ_t and its p10–p90 band over the replicates, mean
//! σ_o), all on one scale, each captioned with its success rate and final error. Drawn only when
//! `curve_summary.parquet` carries the widths (see `schema`); other sweeps' reports do not
//! mention it.

use super::curves::{Curve, draw_curve, summary_curves, trial_builder, trial_mesh};
use super::frame::{self, Swatch};
use super::*;
use std::collections::BTreeMap;

/// `sigma.png`.
pub(crate) const SIGMA: FnPlot = FnPlot { file: "sigma.png", title: "Anchoring widths", draw: sigma };

/// Columns of the small multiples.
const COLS: usize = 4;
/// The size of one panel of a full row (fewer panels share the same width).
const PANEL: (u32, u32) = (400, 320);
/// The most panels drawn; a sweep with more adapting points shows this many, spread evenly
/// from its best to its worst by success rate (`sigma.csv` holds every point's widths).
const MAX_PANELS: usize = 24;

/// The width `which` (`sigma_t` or `sigma_o`) per point: mean, p10 and p90 at each curve trial.
fn width_curves(s: &Sweep, which: &str) -> Result<BTreeMap<u64, Curve>> {
    let d = &s.curve_summary;
    let (p, t, r) = (d.u64s(col::POINT)?, d.f64s(col::TRIAL)?, d.u64s(col::RUNS)?);
    let stat = |q: &str| d.f64s(&col::summary(which, q));
    let (m, p10, p90) = (stat(col::MEAN)?, stat(col::P10)?, stat(col::P90)?);
    let mut out: BTreeMap<u64, Curve> = BTreeMap::new();
    for k in 0..d.height() {
        let (Some(p), Some(t), Some(m)) = (p[k], t[k], m[k]) else { continue };
        let (lo, hi) = (p10[k].unwrap_or(m), p90[k].unwrap_or(m));
        out.entry(p).or_default().push(t, r[k].unwrap_or(0), m, 0.0, lo, hi);
    }
    Ok(out)
}

/// The rows of `points` drawn: every adapting one (all when none is marked).
fn chosen(s: &Sweep) -> Result<Vec<usize>> {
    let all: Vec<usize> = (0..s.points.height()).collect();
    if !s.points.has(col::LEARNER_ADAPT) {
        return Ok(all);
    }
    let a = s.points.strs(col::LEARNER_ADAPT)?;
    Ok(all.into_iter().filter(|&k| a[k] != crate::learner::Adapt::None.name()).collect())
}

/// One panel: a point's widths, and its caption.
struct Panel {
    point: u64,
    caption: String,
    t: Curve,
    o: Curve,
}

fn sigma(s: &Sweep, path: &Path) -> Result<Drawn> {
    if !s.curve_summary.has(&col::summary(col::SIGMA_T, col::MEAN)) {
        // A sweep that does not adapt: its report stays as it was.
        return Ok(Drawn::NotApplicable);
    }
    let ids = s.points.u64s(col::POINT)?;
    let rate = s.points.f64s(col::SUCCESS_RATE)?;
    let (errors, st, so) = (summary_curves(s)?, width_curves(s, col::SIGMA_T)?, width_curves(s, col::SIGMA_O)?);
    let rows = chosen(s)?;
    let (mut panels, mut notes) = (Vec::new(), Vec::new());
    let mut by_rate = rows.clone();
    by_rate.sort_by(|&a, &b| rate[b].unwrap_or(0.0).total_cmp(&rate[a].unwrap_or(0.0)).then(a.cmp(&b)));
    let drawn: Vec<usize> = if rows.len() > MAX_PANELS {
        (0..MAX_PANELS).map(|j| by_rate[j * (rows.len() - 1) / (MAX_PANELS - 1)]).collect()
    } else {
        rows.clone()
    };
    for &k in &rows {
        let Some(p) = ids[k] else { continue };
        let (Some(t), Some(o)) = (st.get(&p), so.get(&p)) else { continue };
        let fe = errors.get(&p).and_then(Curve::last_mean);
        let name = s.point_name(p);
        notes.push(format!(
            "{name}: final mean σ_t {}, σ_o {}; {} bind, final mean error {}",
            t.last_mean().map(num).unwrap_or("-".into()),
            o.last_mean().map(num).unwrap_or("-".into()),
            Style::Percent.or_dash(rate[k]),
            Style::Compact.or_dash(fe)
        ));
        let values = s.point_values(p);
        let caption =
            format!("{p}: {values} — {} bind, error {}", Style::Percent.or_dash(rate[k]), Style::Compact.or_dash(fe));
        panels.push((drawn.contains(&k), Panel { point: p, caption, t: t.clone(), o: o.clone() }));
    }
    let others = s.points.height() - rows.len();
    let adapting = if others > 0 {
        format!("adapting points of {} (the other {others} do not adapt)", s.points.height())
    } else {
        "points".to_string()
    };
    let of = if rows.len() > MAX_PANELS {
        format!(
            "{MAX_PANELS} of the {} {adapting}, spread evenly from the best to the worst by success rate (sigma.csv has every one)",
            rows.len()
        )
    } else {
        format!("all {} {adapting}", rows.len())
    };
    let all = panels;
    let panels: Vec<&Panel> = all.iter().filter(|p| p.0).map(|p| &p.1).collect();
    let cols = panels.len().clamp(1, COLS);
    let nrows = panels.len().div_ceil(cols).max(1);
    let entries = vec![
        (Swatch::Line(frame::look(0)), "σ_t, mean over the replicates".to_string()),
        (Swatch::Band(frame::look(0).colour, 0.2), "σ_t, p10–p90 band".to_string()),
        (Swatch::Line(frame::look(1)), "σ_o, mean over the replicates".to_string()),
    ];
    let width = (PANEL.0 * COLS as u32 / cols as u32) * cols as u32;
    let legend = frame::Legend::new(entries, width);
    let body = (width, PANEL.1 * nrows as u32 + legend.height());
    let title = s.title("Anchoring widths σ_t, σ_o against the trial");
    let sub = format!(
        "{of}, one panel each, captioned \"point: its swept values — success rate, final mean error\"\n{}",
        s.params(None)
    );
    let (root, area) = frame::framed(path, body, &title, &sub)?;
    let area = legend.below(&area, path)?;
    let range = width_range(&panels);
    for (&p, a) in panels.iter().zip(area.split_evenly((nrows, cols)).iter()) {
        draw_panel(a, p, range, path)?;
    }
    root.present().map_err(de(path))?;
    let mut d = frame::Data::new(&[
        "point",
        "trial",
        "runs",
        "sigma_t_mean",
        "sigma_t_p10",
        "sigma_t_p90",
        "sigma_o_mean",
        "sigma_o_p10",
        "sigma_o_p90",
    ]);
    for (_, p) in &all {
        for k in 0..p.t.trial.len() {
            let o = |v: &[f64]| frame::cell(v.get(k).copied());
            d.row(vec![
                p.point.to_string(),
                frame::cell(Some(p.t.trial[k])),
                p.t.runs[k].to_string(),
                frame::cell(Some(p.t.mean[k])),
                frame::cell(Some(p.t.p10[k])),
                frame::cell(Some(p.t.p90[k])),
                o(&p.o.mean),
                o(&p.o.p10),
                o(&p.o.p90),
            ]);
        }
    }
    d.write(path)?;
    notes.insert(0, format!("One panel for each of {of}; σ on a log scale shared by every panel."));
    Ok(Drawn::Figure(notes))
}

/// The σ range every panel shares, and the trials' end.
fn width_range(panels: &[&Panel]) -> (f64, f64, f64) {
    let vals = panels.iter().flat_map(|p| p.t.p10.iter().chain(&p.t.p90).chain(&p.o.mean)).copied();
    let (lo, hi) =
        vals.filter(|v| v.is_finite() && *v > 0.0).fold((f64::INFINITY, 0.0f64), |a, v| (a.0.min(v), a.1.max(v)));
    let (lo, hi) = if lo <= hi { (lo / 1.2, hi * 1.2) } else { (0.1, 10.0) };
    let xmax = panels.iter().flat_map(|p| p.t.trial.iter().copied()).fold(1.0f64, f64::max);
    (lo, hi, xmax)
}

/// σ_t (mean line and p10–p90 band) and σ_o (mean line) of one point, on a log axis.
fn draw_panel(area: &Area, p: &Panel, (lo, hi, xmax): (f64, f64, f64), path: &Path) -> Result<()> {
    let mut chart = trial_builder(area, Some(&p.caption), xmax)
        .build_cartesian_2d(0f64..xmax, (lo..hi).log_scale())
        .map_err(de(path))?;
    trial_mesh(&mut chart, xmax, ("trial", "σ"), path)?;
    let c = &p.t;
    let mut band: Vec<(f64, f64)> = c.trial.iter().copied().zip(c.p90.iter().copied()).collect();
    band.extend(c.trial.iter().copied().zip(c.p10.iter().copied()).rev());
    let t = frame::look(0);
    chart.draw_series(std::iter::once(Polygon::new(band, t.colour.mix(0.2).filled()))).map_err(de(path))?;
    draw_curve(&mut chart, &c.trial, &c.mean, t, 0, path)?;
    draw_curve(&mut chart, &p.o.trial, &p.o.mean, frame::look(1), 1, path)
}
