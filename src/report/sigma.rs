//! `sigma.png`: the anchoring widths of an adapting sweep (`learner.adapt`) against the trial,
//! mean and p10–p90 band over the replicates of each point, beside the same points' error
//! curves. Drawn only when `curve_summary.parquet` carries the widths (see `schema`); other
//! sweeps' reports do not mention it.

use super::curves::{Curve, Line, draw_lines, point_labels, summary_curves, trial_mesh};
use super::*;
use std::collections::BTreeMap;

/// `sigma.png`.
pub(crate) const SIGMA: FnPlot = FnPlot { file: "sigma.png", title: "Anchoring widths", draw: sigma };

/// The most points drawn.
const MAX_POINTS: usize = 8;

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

/// The points drawn: the adapting ones (all when none is marked), at most [`MAX_POINTS`].
fn chosen(s: &Sweep) -> Result<Vec<usize>> {
    let all: Vec<usize> = (0..s.points.height()).collect();
    let adapting: Vec<usize> = if s.points.has(col::LEARNER_ADAPT) {
        let a = s.points.strs(col::LEARNER_ADAPT)?;
        all.iter().copied().filter(|&k| a[k] != crate::learner::Adapt::None.name()).collect()
    } else {
        all
    };
    Ok(adapting.into_iter().take(MAX_POINTS).collect())
}

fn sigma(s: &Sweep, path: &Path) -> Result<Drawn> {
    if !s.curve_summary.has(&col::summary(col::SIGMA_T, col::MEAN)) {
        // A sweep that does not adapt: its report stays as it was.
        return Ok(Drawn::NotApplicable);
    }
    let (ids, labels) = (s.points.u64s(col::POINT)?, point_labels(s, &[])?);
    let (errors, st, so) = (summary_curves(s)?, width_curves(s, col::SIGMA_T)?, width_curves(s, col::SIGMA_O)?);
    let (mut err_lines, mut width_lines, mut notes) = (Vec::new(), Vec::new(), Vec::new());
    for (c, k) in chosen(s)?.into_iter().enumerate() {
        let Some(p) = ids[k] else { continue };
        let label = format!("point {p} ({})", labels[k]);
        let (Some(t), Some(o)) = (st.get(&p), so.get(&p)) else { continue };
        notes.push(format!(
            "{label}: final mean σ_t {}, σ_o {}",
            t.last_mean().map(num).unwrap_or("-".into()),
            o.last_mean().map(num).unwrap_or("-".into())
        ));
        if let Some(e) = errors.get(&p) {
            err_lines.push(Line { label: label.clone(), curve: e.clone(), colour: palette(c) });
        }
        width_lines.push((Line { label, curve: t.clone(), colour: palette(c) }, o.clone()));
    }
    let root = canvas(path, (WIDE.0, WIDE.1 + 100))?;
    let area = root.titled(&s.title("Anchoring widths and matching error"), font(TITLE_PX)).map_err(de(path))?;
    let halves = area.split_evenly((1, 2));
    draw_widths(&halves[0], &width_lines, path)?;
    draw_lines(&halves[1], Some("matching error"), &err_lines, false, path)?;
    root.present().map_err(de(path))?;
    Ok(Drawn::Figure(notes))
}

/// σ_t (mean line and p10–p90 band) and σ_o (thin line) per point, on a log axis.
fn draw_widths(area: &Area, lines: &[(Line, Curve)], path: &Path) -> Result<()> {
    let vals = lines.iter().flat_map(|(l, o)| l.curve.p10.iter().chain(&l.curve.p90).chain(&o.mean)).copied();
    let (lo, hi) =
        vals.filter(|v| v.is_finite() && *v > 0.0).fold((f64::INFINITY, 0.0f64), |a, v| (a.0.min(v), a.1.max(v)));
    let (lo, hi) = if lo <= hi { (lo / 1.3, hi * 1.3 * (1.0 + 0.3 * lines.len() as f64)) } else { (0.1, 10.0) };
    let xmax = lines.iter().flat_map(|(l, _)| l.curve.trial.iter().copied()).fold(1.0f64, f64::max);
    let mut chart = ChartBuilder::on(area)
        .margin(12)
        .margin_right(28)
        .x_label_area_size(70)
        .y_label_area_size(90)
        .caption("σ_t (line and p10–p90 band), σ_o (thin)", font(LABEL_PX))
        .build_cartesian_2d(0f64..xmax, (lo..hi).log_scale())
        .map_err(de(path))?;
    trial_mesh(&mut chart, "anchoring width σ", path)?;
    for (l, o) in lines {
        let c = &l.curve;
        let mut band: Vec<(f64, f64)> = c.trial.iter().copied().zip(c.p90.iter().copied()).collect();
        band.extend(c.trial.iter().copied().zip(c.p10.iter().copied()).rev());
        chart.draw_series(std::iter::once(Polygon::new(band, l.colour.mix(0.15).filled()))).map_err(de(path))?;
        let colour = l.colour;
        chart
            .draw_series(LineSeries::new(c.trial.iter().copied().zip(c.mean.iter().copied()), colour.stroke_width(3)))
            .map_err(de(path))?
            .label(l.label.clone())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], colour.stroke_width(3)));
        chart
            .draw_series(LineSeries::new(o.trial.iter().copied().zip(o.mean.iter().copied()), colour.stroke_width(1)))
            .map_err(de(path))?;
    }
    draw_legend(&mut chart, path)
}
