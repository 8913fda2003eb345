//! What `crossanchor report DIR` writes: PNG figures in `DIR/figures/` and `DIR/REPORT.md`,
//! which embeds them and gives the key numbers of the sweep's tables (for a sweep of success
//! against one swept value, the largest value at which 90% of the runs still bind).

use crate::error::Result;
use crate::report::curves::{axis_short, best_worst, summary_curves};
use crate::report::lines::{self, BINDS, Fit};
use crate::report::{self, Drawing, Figures, Style, Sweep, num, scale_name};
use crate::run::Status;
use crate::schema::col;
use crate::stats::quantile_sorted;
use std::fmt::Write as _;
use std::path::Path;

/// How a success rate and its Wilson interval appear in REPORT.md.
pub fn fmt_rate(rate: Option<f64>, lo: Option<f64>, hi: Option<f64>) -> String {
    let f = |v| Style::Fixed(3).of(v);
    let finite = |v: Option<f64>| v.filter(|v| v.is_finite());
    match (finite(rate), finite(lo), finite(hi)) {
        (Some(r), Some(l), Some(h)) => format!("{} [{}, {}]", f(r), f(l), f(h)),
        (Some(r), _, _) => f(r),
        _ => "-".into(),
    }
}

fn opt(v: Option<f64>) -> String {
    Style::Compact.or_dash(v)
}

/// The swept axes' columns of `points`, each as its cells in the table.
fn axis_cells(s: &Sweep) -> Result<Vec<(String, Vec<String>)>> {
    let p = &s.points;
    let mut axes = Vec::new();
    for a in &s.axes {
        if !p.has(a) {
            continue;
        }
        let v = if p.column(a).map(|c| c.dtype().is_numeric()).unwrap_or(false) {
            p.f64s(a)?.into_iter().map(opt).collect()
        } else {
            p.strs(a)?
        };
        axes.push((a.clone(), v));
    }
    Ok(axes)
}

/// The markdown table of the given point rows.
fn points_table(s: &Sweep, rows: &[usize]) -> Result<String> {
    let p = &s.points;
    let ids = p.u64s(col::POINT)?;
    let runs = p.u64s(col::RUNS)?;
    let conv = p.u64s(col::CONVERGED)?;
    let div = p.u64s(col::DIVERGED)?;
    let (rate, lo, hi) = (p.f64s(col::SUCCESS_RATE)?, p.f64s(col::SUCCESS_LO)?, p.f64s(col::SUCCESS_HI)?);
    let settle = p.f64s(&col::summary(col::SETTLE_TRIAL, col::P50))?;
    let curves = summary_curves(s)?;
    let axes = axis_cells(s)?;
    let mut t = String::from("| point |");
    for (a, _) in &axes {
        let _ = write!(t, " {} (`{a}`) |", axis_short(a));
    }
    t += " runs | converged | diverged | success rate [95% Wilson] | median settle trial | final mean error |\n|---:|";
    for _ in &axes {
        t += "---:|";
    }
    t += "---:|---:|---:|---|---:|---:|\n";
    for &k in rows {
        let id = ids[k].unwrap_or(0);
        let _ = write!(t, "| {id} |");
        for (_, v) in &axes {
            let _ = write!(t, " {} |", v[k]);
        }
        let fe = curves.get(&id).and_then(|c| c.last_mean());
        let _ = writeln!(
            t,
            " {} | {} | {} | {} | {} | {} |",
            runs[k].unwrap_or(0),
            conv[k].unwrap_or(0),
            div[k].unwrap_or(0),
            fmt_rate(rate[k], lo[k], hi[k]),
            opt(settle[k]),
            opt(fe)
        );
    }
    Ok(t)
}

/// REPORT.md's opening list: the sweep, its runs, the overall numbers, where it came from.
fn overview(s: &Sweep) -> Result<String> {
    let m = &s.manifest;
    let status = s.runs.strs(col::STATUS)?;
    let n = status.len();
    let count = |w: Status| status.iter().filter(|s| s.as_str() == w.name()).count();
    let (conv, div) = (count(Status::Converged), count(Status::Diverged));
    let mut settle: Vec<f64> =
        s.runs.f64s(col::SETTLE_TRIAL)?.into_iter().flatten().filter(|v| v.is_finite()).collect();
    settle.sort_by(f64::total_cmp);
    let mut r = String::new();
    let _ = writeln!(r, "# Sweep report: {}\n", m.name);
    if !m.description.is_empty() {
        let _ = writeln!(r, "{}\n", m.description);
    }
    let _ = writeln!(r, "- body: **{}**", s.body);
    let axes = if s.axes.is_empty() {
        "none".to_string()
    } else {
        s.axes
            .iter()
            .map(|a| {
                let numeric = s.axis(a).is_some_and(|(_, ax)| crate::report::maps::nums(ax).is_some());
                if numeric { format!("`{a}` ({})", scale_name(s.scale(a))) } else { format!("`{a}` (values)") }
            })
            .collect::<Vec<_>>()
            .join(", ")
    };
    let (points, reps) = (s.spec.points.len(), s.spec.replicates);
    let _ = writeln!(r, "- grid points: **{points}** (swept axes: {axes}), replicates per point: **{reps}**");
    let _ = writeln!(
        r,
        "- runs: **{n}**; converged: **{conv}**, not converged: **{}**, diverged: **{div}**",
        n - conv - div
    );
    let overall = (n > 0).then(|| conv as f64 / n as f64);
    let _ = writeln!(r, "- overall success rate: **{}**", Style::Fixed(3).or_dash(overall));
    if !settle.is_empty() {
        let _ = writeln!(
            r,
            "- median settle trial over the {} converged runs: **{}** (p10 {}, p90 {})",
            settle.len(),
            num(quantile_sorted(&settle, 0.5)),
            num(quantile_sorted(&settle, 0.1)),
            num(quantile_sorted(&settle, 0.9))
        );
    }
    let hash = crate::store::seal::short_hash(&m.spec_hash, 16);
    let _ = writeln!(r, "- engine {}, git commit `{}`, spec hash `{hash}`\n", m.engine_version, m.git_commit);
    Ok(r)
}

/// REPORT.md's points section: every point, or the best and worst 5 of a large grid.
fn points_section(s: &Sweep) -> Result<String> {
    let np = s.points.height();
    if np <= 20 {
        return Ok(format!("## Points\n\n{}", points_table(s, &(0..np).collect::<Vec<_>>())?));
    }
    let rate = s.points.f64s(col::SUCCESS_RATE)?;
    let mut idx: Vec<usize> = (0..np).collect();
    idx.sort_by(|&a, &b| rate[b].unwrap_or(0.0).total_cmp(&rate[a].unwrap_or(0.0)).then(a.cmp(&b)));
    let (b, w) = best_worst(s)?;
    let mut r =
        format!("## Points\n\n{np} points; best point by success rate: {b}, worst: {w}.\n\n### Best 5 points\n\n");
    r += &points_table(s, &idx[..5])?;
    r += "\n### Worst 5 points\n\n";
    let worst: Vec<usize> = idx[np - 5..].iter().rev().copied().collect();
    r += &points_table(s, &worst)?;
    r += "\nEvery point is in `points.parquet`.\n";
    Ok(r)
}

/// REPORT.md's section for a sweep of success against one swept value (see
/// [`lines::panels`]): per panel and string value, the largest value at which at least 90% of the
/// runs converged. Empty for sweeps of other shapes.
fn rate_section(s: &Sweep) -> Result<String> {
    let Fit::Lines { group, panels } = lines::panels(s)? else { return Ok(String::new()) };
    let head =
        group.as_deref().map_or_else(|| "T".to_string(), |g| format!("For each value of {} (`{g}`): t", axis_short(g)));
    let mut r = format!(
        "## Largest value with at least {} success\n\n{head}he largest swept value at which at \
         least {} of the runs converged, with its success rate and Wilson 95% interval (\"none\" when no value reaches \
         it), and the success rate at the largest value swept.\n\n",
        Style::Percent.of(BINDS),
        Style::Percent.of(BINDS)
    );
    for p in &panels {
        let _ = writeln!(r, "### {} (`{}`)\n", axis_short(&p.path), p.path);
        let _ = writeln!(
            r,
            "| {} | largest value with >= {} success | its success rate [95% Wilson] | success rate at the largest value swept |\n|---|---:|---|---|",
            group.as_deref().map_or("series".to_string(), axis_short),
            Style::Percent.of(BINDS)
        );
        for series in &p.series {
            let name = if series.value.is_empty() { "all runs" } else { series.value.as_str() };
            let (at, rate) = match series.largest_at_least(BINDS) {
                Some(q) => (num(q.x), fmt_rate(q.rate, q.lo, q.hi)),
                None => ("none".to_string(), "-".to_string()),
            };
            let last = series
                .pts
                .last()
                .map_or("-".to_string(), |q| format!("{} at {}", fmt_rate(q.rate, q.lo, q.hi), num(q.x)));
            let _ = writeln!(r, "| {name} | {at} | {rate} | {last} |");
        }
        r += "\n";
    }
    Ok(r)
}

pub(crate) fn build_report(s: &Sweep, drawing: &Drawing) -> Result<String> {
    let mut r = overview(s)?;
    r += "Words as in the README: a run is *bound* (status `converged`) when its matching error, the number of mismatched connections (a wrong pair above `metrics.wrong_threshold`, default 0.1, or a true pair below `metrics.matched_threshold`, default 0.8: Fig. 10's criterion), is 0 at its last trial. Success rate: the share of a point's runs that are bound, with its Wilson 95% interval. Settle trial: the trial from which the matching error stays 0 to the end (bound runs only). Mapping accuracy: the share of the t-nodes with a true partner whose strongest connection is true. Final mean error: the mean matching error over the replicates at the last curve trial (`curve_summary.parquet`).\n\n";
    r += &points_section(s)?;
    let rates = rate_section(s)?;
    if !rates.is_empty() {
        r += "\n";
        r += rates.trim_end();
        r += "\n";
    }
    r += "\n## Figures\n\n";
    for f in &drawing.figures {
        let _ = writeln!(r, "### {}\n\n![{}]({}/{})\n", f.title, f.title, report::FIGURES_DIR, f.file);
        for n in &f.notes {
            let _ = writeln!(r, "- {n}");
        }
        if !f.notes.is_empty() {
            r += "\n";
        }
    }
    if !drawing.skipped.is_empty() {
        r += "Not drawn (the sweep lacks the data):\n\n";
        for s in &drawing.skipped {
            let _ = writeln!(r, "- {s}");
        }
    }
    Ok(r)
}

/// Draws the figures of the sweep or map folder `dir` and writes its REPORT.md; returns what
/// `crossanchor report` prints.
pub(crate) fn report(dir: &Path, pick: report::Pick) -> Result<String> {
    if crate::map::manifest::MapManifest::read(dir)?.is_some() {
        if pick != report::Pick::default() {
            return Err(crate::error::Error::config(
                "--point",
                "a map folder has no per-run figures; --point and --replicate are for a sweep folder",
            ));
        }
        return map_report(dir);
    }
    let s = Sweep::load_picking(dir, pick)?;
    let drawing = Figures::default().draw_all(&s)?;
    let md = build_report(&s, &drawing)?;
    let out = dir.join("REPORT.md");
    crate::fsutil::write_atomic(&out, |w| w.write_all(md.as_bytes()))?;
    Ok(format!(
        "wrote {} and {} figures in {}\n",
        out.display(),
        drawing.figures.len(),
        dir.join(report::FIGURES_DIR).display()
    ))
}

/// `report DIR` of a map folder: REPORT.md with the runs and run-trials the map spent against
/// the full grid at the same resolution and `max_replicates`, and its points by class; printed
/// too, and the map figure (`figures/adaptive_map.png`).
fn map_report(dir: &Path) -> Result<String> {
    let spent = crate::map::spent(dir)?;
    let mut md = format!("# Map report: {}\n\n", spent.name);
    let pct = |a: f64, b: f64| if b > 0.0 { format!("{:.1}%", 100.0 * a / b) } else { "-".into() };
    let _ = writeln!(md, "- rounds: **{}** ({})", spent.rounds, if spent.done { "done" } else { "not done" });
    let _ = writeln!(
        md,
        "- runs: **{}** of the full grid's {} at max_replicates ({})",
        spent.runs,
        spent.dense_runs,
        pct(spent.runs as f64, spent.dense_runs as f64)
    );
    let _ = writeln!(
        md,
        "- run-trials: **{}** simulated; planned {} against the full grid's {} ({}; planned = runs x run.trials, early stops simulate fewer)",
        spent.trials,
        spent.runs as f64 * spent.trials_per_run as f64,
        spent.dense_runs as f64 * spent.trials_per_run as f64,
        pct(spent.runs as f64, spent.dense_runs as f64)
    );
    let _ = writeln!(
        md,
        "- finest-grid points ({} in all): above **{}**, below **{}**, undecided **{}**; measured {}",
        spent.above + spent.below + spent.undecided,
        spent.above,
        spent.below,
        spent.undecided,
        spent.measured
    );
    let _ = writeln!(
        md,
        "- contour cells (finest cells whose corners are not all above nor all below): **{}**",
        spent.boundary
    );
    let figs = dir.join(report::FIGURES_DIR);
    std::fs::create_dir_all(&figs).map_err(|e| crate::error::Error::file(&figs, e))?;
    let file = report::adaptive_map::FILE;
    match report::adaptive_map::draw(dir, &figs.join(file))? {
        report::Drawn::Figure(notes) => {
            let _ = writeln!(md, "\n![The adaptive map]({}/{file})\n", report::FIGURES_DIR);
            for n in notes {
                let _ = writeln!(md, "- {n}");
            }
        }
        report::Drawn::Skipped(why) => {
            let _ = writeln!(md, "\nNot drawn: {file}: {why}");
        }
        report::Drawn::NotApplicable => {}
    }
    let out = dir.join("REPORT.md");
    crate::fsutil::write_atomic(&out, |w| w.write_all(md.as_bytes()))?;
    Ok(md)
}
