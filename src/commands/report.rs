//! `crossanchor report DIR`: PNG figures in `DIR/figures/` and `DIR/REPORT.md`, which embeds
//! them and gives the key numbers of the sweep's tables.

use crate::error::Result;
use crate::report::curves::{axis_short, best_worst, summary_curves};
use crate::report::{self, Sweep, f64s, num, strs, u64s};
use std::fmt::Write as _;
use std::path::Path;

/// How a success rate and its Wilson interval appear in REPORT.md.
pub fn fmt_rate(rate: Option<f64>, lo: Option<f64>, hi: Option<f64>) -> String {
    match (rate, lo, hi) {
        (Some(r), Some(l), Some(h)) => format!("{r:.3} [{l:.3}, {h:.3}]"),
        (Some(r), _, _) => format!("{r:.3}"),
        _ => "-".into(),
    }
}

fn opt(v: Option<f64>) -> String {
    v.filter(|v| v.is_finite()).map(num).unwrap_or_else(|| "-".into())
}

/// The markdown table of the given point rows.
fn points_table(s: &Sweep, rows: &[usize]) -> Result<String> {
    let p = &s.points;
    let ids = u64s(p, "point")?;
    let runs = u64s(p, "runs")?;
    let conv = u64s(p, "converged")?;
    let div = u64s(p, "diverged")?;
    let (rate, lo, hi) = (f64s(p, "success_rate")?, f64s(p, "success_lo")?, f64s(p, "success_hi")?);
    let settle = f64s(p, "settle_trial_p50")?;
    let curves = summary_curves(s)?;
    let mut axes: Vec<(String, Vec<String>)> = Vec::new();
    for a in &s.manifest.axes {
        if !report::has_column(p, a) {
            continue;
        }
        let v = if p.column(a).map(|c| c.dtype().is_numeric()).unwrap_or(false) {
            f64s(p, a)?.into_iter().map(opt).collect()
        } else {
            strs(p, a)?
        };
        axes.push((a.clone(), v));
    }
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

pub fn build_report(s: &Sweep, figs: &[report::Figure], skipped: &[String]) -> Result<String> {
    let m = &s.manifest;
    let status = strs(&s.runs, "status")?;
    let n = status.len();
    let count = |w: &str| status.iter().filter(|s| s.as_str() == w).count();
    let (conv, div) = (count("converged"), count("diverged"));
    let mut settle: Vec<f64> = f64s(&s.runs, "settle_trial")?.into_iter().flatten().filter(|v| v.is_finite()).collect();
    settle.sort_by(f64::total_cmp);
    let mut r = String::new();
    let _ = writeln!(r, "# Sweep report: {}\n", m.name);
    if !m.description.is_empty() {
        let _ = writeln!(r, "{}\n", m.description);
    }
    let _ = writeln!(r, "- body: **{}**", m.body);
    let axes = if m.axes.is_empty() {
        "none".to_string()
    } else {
        m.axes.iter().zip(&m.scales).map(|(a, sc)| format!("`{a}` ({sc})")).collect::<Vec<_>>().join(", ")
    };
    let _ =
        writeln!(r, "- grid points: **{}** (swept axes: {axes}), replicates per point: **{}**", m.points, m.replicates);
    let _ = writeln!(
        r,
        "- runs: **{n}**; converged: **{conv}**, not converged: **{}**, diverged: **{div}**",
        n - conv - div
    );
    let _ = writeln!(
        r,
        "- overall success rate: **{}**",
        if n > 0 { format!("{:.3}", conv as f64 / n as f64) } else { "-".into() }
    );
    if !settle.is_empty() {
        let _ = writeln!(
            r,
            "- median settle trial over the {} converged runs: **{}** (p10 {}, p90 {})",
            settle.len(),
            num(report::quantile(&settle, 0.5)),
            num(report::quantile(&settle, 0.1)),
            num(report::quantile(&settle, 0.9))
        );
    }
    let _ = writeln!(
        r,
        "- engine {}, git commit `{}`, spec hash `{}`\n",
        m.engine_version,
        m.git_commit,
        &m.spec_hash[..m.spec_hash.len().min(16)]
    );
    r += "Success rate: share of runs that converged, with its Wilson 95% interval. Settle trial: the trial after which the matching error stayed 0. Final mean error: mean number of mismatched connections over the replicates at the last curve trial (`curve_summary.parquet`).\n\n";
    let np = s.points.height();
    if np <= 20 {
        r += "## Points\n\n";
        r += &points_table(s, &(0..np).collect::<Vec<_>>())?;
    } else {
        let rate = f64s(&s.points, "success_rate")?;
        let mut idx: Vec<usize> = (0..np).collect();
        idx.sort_by(|&a, &b| rate[b].unwrap_or(0.0).total_cmp(&rate[a].unwrap_or(0.0)).then(a.cmp(&b)));
        let (b, w) = best_worst(s)?;
        let _ = writeln!(
            r,
            "## Points\n\n{np} points; best point by success rate: {b}, worst: {w}.\n\n### Best 5 points\n"
        );
        r += &points_table(s, &idx[..5])?;
        r += "\n### Worst 5 points\n\n";
        let worst: Vec<usize> = idx[np - 5..].iter().rev().copied().collect();
        r += &points_table(s, &worst)?;
        r += "\nEvery point is in `points.parquet`.\n";
    }
    r += "\n## Figures\n\n";
    for f in figs {
        let _ = writeln!(r, "### {}\n\n![{}]({}/{})\n", f.title, f.title, report::FIGURES_DIR, f.file);
        for n in &f.notes {
            let _ = writeln!(r, "- {n}");
        }
        if !f.notes.is_empty() {
            r += "\n";
        }
    }
    if !skipped.is_empty() {
        r += "Not drawn (the sweep lacks the data):\n\n";
        for s in skipped {
            let _ = writeln!(r, "- {s}");
        }
    }
    Ok(r)
}

pub fn report_command(dir: &Path) -> Result<()> {
    let s = Sweep::load(dir)?;
    let (figs, skipped) = report::draw_all(&s)?;
    let md = build_report(&s, &figs, &skipped)?;
    let out = dir.join("REPORT.md");
    crate::fsutil::write_atomic(&out, |w| w.write_all(md.as_bytes()))?;
    println!("wrote {} and {} figures in {}", out.display(), figs.len(), dir.join(report::FIGURES_DIR).display());
    Ok(())
}
