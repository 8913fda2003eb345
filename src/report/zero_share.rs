//! `zero_share.png`: the share of an adapting sweep's runs at zero matching error (Fig. 10's
//! criterion: no mismatched connection) against the trial, a line per point, from
//! `curves.parquet`: whether bindings, once found, hold (a line that falls lost some); where
//! `run.trials` is swept, the points of the longest runs. Drawn only for adapting sweeps whose
//! curves have at least three trials; other reports do not mention it.

use super::curves::{
    Curve, Line, TRIAL_DESC, axis_values, curve_legend, draw_curve, point_labels, trial_builder, trial_mesh,
};
use super::*;
use std::collections::BTreeMap;

/// `zero_share.png`.
pub(crate) const ZERO_SHARE: FnPlot = FnPlot { file: "zero_share.png", title: "Runs at zero error", draw: zero_share };

/// The most points drawn (a line each).
const MAX_LINES: usize = 12;

/// Per point, per curve trial: (runs with a value, runs with no mismatched connection).
pub(crate) type ZeroCounts = BTreeMap<u64, BTreeMap<u64, (u32, u32)>>;

/// The [`ZeroCounts`] of `curves.parquet`.
pub(crate) fn zero_counts(curves: &Table) -> Result<ZeroCounts> {
    let (point, trial, errors) = (curves.u64s(col::POINT)?, curves.u64s(col::TRIAL)?, curves.u64s(col::ERRORS)?);
    let mut at = ZeroCounts::new();
    for k in 0..curves.height() {
        let (Some(p), Some(t)) = (point[k], trial[k]) else { continue };
        let e = at.entry(p).or_default().entry(t).or_default();
        e.0 += 1;
        e.1 += u32::from(errors[k] == Some(0));
    }
    Ok(at)
}

fn zero_share(s: &Sweep, path: &Path) -> Result<Drawn> {
    let Some(curves) = &s.curves else { return Ok(Drawn::NotApplicable) };
    if !s.curve_summary.has(&col::summary(col::SIGMA_T, col::MEAN)) {
        // A sweep that does not adapt: its report stays as it was.
        return Ok(Drawn::NotApplicable);
    }
    let mut counts = zero_counts(curves)?;
    let ids = s.points.u64s(col::POINT)?;
    // Where the run length is swept, the longest runs: a shorter point's curve is the start of
    // the same kind of run, and would hide under the longer one.
    let mut what = "";
    if s.axis(col::RUN_TRIALS).is_some() && s.points.has(col::RUN_TRIALS) {
        let trials = s.points.u64s(col::RUN_TRIALS)?;
        let longest = trials.iter().flatten().copied().max();
        counts.retain(|p, _| ids.iter().zip(&trials).any(|(q, t)| *q == Some(*p) && *t == longest));
        what = ", the longest runs";
    }
    if counts.len() > MAX_LINES || counts.values().all(|per| per.len() < 3) {
        return Ok(Drawn::NotApplicable);
    }
    // The legend names what differs between the lines drawn; what they share goes to the notes.
    let drawn: Vec<usize> = (0..ids.len()).filter(|&r| ids[r].is_some_and(|p| counts.contains_key(&p))).collect();
    let mut shared: Vec<&str> = Vec::new();
    for a in &s.axes {
        if drawn.len() > 1
            && let Some(v) = axis_values(s, a)?
            && drawn.windows(2).all(|w| v[w[0]] == v[w[1]])
        {
            shared.push(a.as_str());
        }
    }
    let labels = point_labels(s, &shared)?;
    let mut lines = Vec::new();
    let mut notes = Vec::new();
    if !shared.is_empty()
        && let Some(&r) = drawn.first()
    {
        let same =
            point_labels(s, &s.axes.iter().map(String::as_str).filter(|a| !shared.contains(a)).collect::<Vec<_>>())?;
        notes.push(format!("Every line drawn has {}.", same[r]));
    }
    let mut data = frame::Data::new(&["point", "series", "trial", "runs", "at_zero", "share"]);
    for (k, (&p, per)) in counts.iter().enumerate() {
        let mut label = format!("point {p}");
        if let Some(l) = ids.iter().position(|&q| q == Some(p)).map(|r| &labels[r]).filter(|l| !l.is_empty()) {
            label += &format!(" ({l})");
        }
        let mut c = Curve::default();
        for (&t, &(n, z)) in per {
            let share = if n > 0 { f64::from(z) / f64::from(n) } else { f64::NAN };
            c.push(t as f64, u64::from(n), share, 0.0, share, share);
            data.row(vec![
                p.to_string(),
                label.clone(),
                t.to_string(),
                n.to_string(),
                z.to_string(),
                frame::cell(Some(share)),
            ]);
        }
        let peak =
            c.mean.iter().zip(&c.trial).fold((f64::NEG_INFINITY, 0.0), |b, (&m, &t)| if m > b.0 { (m, t) } else { b });
        notes.push(format!(
            "{label}: {} at zero error at trial {}, at most {} (trial {})",
            Style::Percent.or_dash(c.last_mean()),
            c.trial.last().map(|t| num(*t)).unwrap_or_default(),
            Style::Percent.or_dash(Some(peak.0)),
            num(peak.1)
        ));
        lines.push(Line { label, curve: c, look: frame::look(k) });
    }
    let title = s.title(&format!("Share of the runs at zero matching error{what}"));
    let legend = curve_legend(&lines, false, WIDE.0);
    let (root, area) = frame::framed(path, (WIDE.0, WIDE.1 + legend.height()), &title, &s.params(None))?;
    let area = legend.below(&area, path)?;
    let xmax = lines.iter().flat_map(|l| l.curve.trial.iter().copied()).fold(1.0f64, f64::max);
    let mut chart = trial_builder(&area, None, xmax).build_cartesian_2d(0f64..xmax, 0f64..1.02).map_err(de(path))?;
    trial_mesh(&mut chart, xmax, (TRIAL_DESC, "share of runs with no mismatched connection"), path)?;
    for (k, l) in lines.iter().enumerate() {
        draw_curve(&mut chart, &l.curve.trial, &l.curve.mean, l.look, k, path)?;
    }
    root.present().map_err(de(path))?;
    data.write(path)?;
    Ok(Drawn::Figure(notes))
}
