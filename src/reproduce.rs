//! `crossanchor reproduce`: runs the paper's sweeps (shipped in `sweeps/`, embedded in the
//! binary), reports each one, and writes `results/README.md`, which sets each claim of the paper
//! next to what we measured. Sweeps already complete in the output folder are skipped.

use crate::error::{Error, Result};
use crate::report::{f64s, strs};
use crate::schema;
use crate::sweep::{Options, is_complete, plan::Shard, run_sweep};
use polars::prelude::*;
use std::fmt::Write as _;
use std::path::Path;

/// The sweeps `reproduce` runs, in order, as shipped in `sweeps/`.
pub const SWEEPS: [(&str, &str); 7] = [
    ("paper-1d", include_str!("../sweeps/paper-1d.toml")),
    ("paper-1d-12x6", include_str!("../sweeps/paper-1d-12x6.toml")),
    ("paper-2d", include_str!("../sweeps/paper-2d.toml")),
    ("success-1d", include_str!("../sweeps/success-1d.toml")),
    ("success-2d", include_str!("../sweeps/success-2d.toml")),
    ("rules", include_str!("../sweeps/rules.toml")),
    ("rules-2d", include_str!("../sweeps/rules-2d.toml")),
];

fn read(dir: &Path, table: &str) -> Result<DataFrame> {
    let p = dir.join(schema::table_file(table));
    let f = std::fs::File::open(&p).map_err(|e| Error::file(&p, e))?;
    ParquetReader::new(f).finish().map_err(|e| Error::polars(format!("reading {}", p.display()), e))
}

fn pct(x: Option<f64>) -> String {
    x.map_or("-".into(), |v| format!("{:.0}%", 100.0 * v))
}

fn count(x: Option<f64>) -> String {
    x.map_or("-".into(), |v| format!("{v:.0}"))
}

fn num(x: Option<f64>) -> String {
    x.map_or("-".into(), |v| if v.abs() >= 100.0 { format!("{v:.0}") } else { format!("{v:.2}") })
}

/// One point's headline: success rate with its interval, median settle trial.
fn point_line(points: &DataFrame, row: usize) -> Result<String> {
    let g = |n: &str| f64s(points, n).map(|v| v[row]);
    Ok(format!(
        "{} converged of {} runs ({} to {}, Wilson 95%), median settle trial {}",
        pct(g("success_rate")?),
        count(g("runs")?),
        pct(g("success_lo")?),
        pct(g("success_hi")?),
        num(g("settle_trial_p50")?)
    ))
}

/// Final mean error of point 0 from `curve_summary`.
fn final_error(dir: &Path) -> Result<(f64, f64, f64)> {
    let cs = read(dir, schema::CURVE_SUMMARY)?;
    let (p, t, m, sd) = (f64s(&cs, "point")?, f64s(&cs, "trial")?, f64s(&cs, "mean")?, f64s(&cs, "sd")?);
    let k =
        (0..cs.height()).filter(|&k| p[k] == Some(0.0)).max_by(|&a, &b| t[a].partial_cmp(&t[b]).unwrap()).unwrap_or(0);
    Ok((t[k].unwrap_or(0.0), m[k].unwrap_or(f64::NAN), sd[k].unwrap_or(0.0)))
}

/// Median binding trial of the true pairs of point 0, per t-node, or per grid column of t-nodes
/// when `cols` is given.
fn propagation(dir: &Path, cols: Option<usize>) -> Result<String> {
    let b = read(dir, schema::BINDINGS)?;
    let (i, t) = (f64s(&b, "i")?, f64s(&b, "binding_trial")?);
    let p = f64s(&b, "point")?;
    let nodes = i.iter().flatten().fold(0.0f64, |a, &x| a.max(x)) as usize + 1;
    let group = |i: usize| cols.map_or(i, |c| i % c);
    let n = cols.unwrap_or(nodes);
    let mut per: Vec<Vec<f64>> = vec![Vec::new(); n];
    for k in 0..b.height() {
        if let (Some(0.0), Some(i), Some(t)) = (p[k], i[k], t[k]) {
            per[group(i as usize)].push(t);
        }
    }
    let med = |v: &mut Vec<f64>| {
        v.sort_by(|a, b| a.partial_cmp(b).unwrap());
        if v.is_empty() { f64::NAN } else { v[v.len() / 2] }
    };
    let meds: Vec<String> =
        per.iter_mut().map(|v| if v.is_empty() { "-".into() } else { format!("{:.0}", med(v)) }).collect();
    let what = if cols.is_some() { "grid column (0 = shoulder side)" } else { "t-node" };
    Ok(format!("median binding trial per {what} 0..{}: {}", n - 1, meds.join(", ")))
}

fn nearest(points: &DataFrame, sigma: f64, eta: f64) -> Result<Option<usize>> {
    let (Ok(s), Ok(e)) = (f64s(points, "learner.sigma"), f64s(points, "learner.eta")) else { return Ok(None) };
    let d = |k: usize| (s[k].unwrap_or(0.0).ln() - sigma.ln()).powi(2) + (e[k].unwrap_or(0.0).ln() - eta.ln()).powi(2);
    Ok((0..points.height()).min_by(|&a, &b| d(a).partial_cmp(&d(b)).unwrap()))
}

fn success_summary(dir: &Path, paper: (f64, f64)) -> Result<String> {
    let p = read(dir, schema::POINTS)?;
    let (sr, s, e) = (f64s(&p, "success_rate")?, f64s(&p, "learner.sigma")?, f64s(&p, "learner.eta")?);
    let good = sr.iter().filter(|v| v.unwrap_or(0.0) >= 0.5).count();
    let best = (0..p.height()).max_by(|&a, &b| sr[a].partial_cmp(&sr[b]).unwrap()).unwrap_or(0);
    let mut out = format!(
        "{good} of {} grid points bind in at least half the runs; best sigma = {:.3}, eta = {:.3}: {}",
        p.height(),
        s[best].unwrap_or(0.0),
        e[best].unwrap_or(0.0),
        point_line(&p, best)?
    );
    if let Some(k) = nearest(&p, paper.0, paper.1)? {
        let _ = write!(
            out,
            "; nearest point to the paper's sigma = {}, eta = {} (sigma = {:.3}, eta = {:.3}): {}",
            paper.0,
            paper.1,
            s[k].unwrap_or(0.0),
            e[k].unwrap_or(0.0),
            point_line(&p, k)?
        );
    }
    Ok(out)
}

fn rules_summary(dir: &Path) -> Result<String> {
    let p = read(dir, schema::POINTS)?;
    let rules = strs(&p, "learner.rule")?;
    let (div, runs) = (f64s(&p, "diverged")?, f64s(&p, "runs")?);
    let mut parts = Vec::new();
    for (k, r) in rules.iter().enumerate() {
        parts.push(format!("{r}: {}, {} of {} diverged", point_line(&p, k)?, count(div[k]), count(runs[k])));
    }
    Ok(parts.join("; "))
}

/// Runs every paper sweep into `out` and writes `out/README.md`.
pub fn reproduce(out: &Path, progress: bool) -> Result<String> {
    std::fs::create_dir_all(out).map_err(|e| Error::file(out, e))?;
    let start = std::time::Instant::now();
    for (name, text) in SWEEPS {
        let path = Path::new("sweeps").join(format!("{name}.toml"));
        let sweep = crate::spec::parse(text, &path, &[], crate::spec::DEFAULT_MAX_RUNS)?;
        let dir = out.join(name);
        if is_complete(&dir, &sweep) {
            eprintln!("{name}: complete in {}, skipped", dir.display());
        } else {
            eprintln!("{name}: {} runs", sweep.runs());
            run_sweep(&sweep, &dir, Options { shard: Shard::ALL, resume: true, progress })?;
        }
        crate::commands::report::report_command(&dir)?;
    }
    let secs = start.elapsed().as_secs_f64();
    let mut s = String::new();
    let d = |n: &str| out.join(n);
    let p1 = read(&d("paper-1d"), schema::POINTS)?;
    let p2 = read(&d("paper-1d-12x6"), schema::POINTS)?;
    let p3 = read(&d("paper-2d"), schema::POINTS)?;
    let (t3, m3, sd3) = final_error(&d("paper-2d"))?;
    let _ = writeln!(s, "| paper claim | what we measured |\n|---|---|");
    let _ = writeln!(s, "| Fig. 7a: one-to-one binding of slide1d 10x10 at 4,000 trials | {} |", point_line(&p1, 0)?);
    let _ = writeln!(s, "| Fig. 7b: one-to-many binding, 12x6 | {} |", point_line(&p2, 0)?);
    let _ = writeln!(
        s,
        "| Fig. 9, 10: arm2d 25x25, 100-run average error near 0 at 100,000 trials | mean error {m3:.2} (sd {sd3:.2}) of 625 connections at trial {t3:.0}; {} |",
        point_line(&p3, 0)?
    );
    let _ = writeln!(
        s,
        "| §5.1: binding propagates from the cue nodes at the ends | slide1d 10x10, {}; arm2d 25x25, {} |",
        propagation(&d("paper-1d"), None)?,
        propagation(&d("paper-2d"), Some(5))?
    );
    let _ = writeln!(
        s,
        "| (not in the paper) success region over sigma x eta, slide1d | {} |",
        success_summary(&d("success-1d"), (1.0, 0.1))?
    );
    let _ = writeln!(
        s,
        "| (not in the paper) success region over sigma x eta, arm2d | {} |",
        success_summary(&d("success-2d"), (3.0, 0.1))?
    );
    let _ = writeln!(s, "| (not in the paper) rules on slide1d | {} |", rules_summary(&d("rules"))?);
    let _ = writeln!(s, "| (not in the paper) rules on arm2d | {} |", rules_summary(&d("rules-2d"))?);
    let _ = writeln!(s, "\nAll sweeps ran (or were found complete) in {secs:.1} s.");
    let doc = format!(
        "# Measured claims\n\nGenerated by `crossanchor reproduce` from the tables in this folder; do not edit. \
         Each sweep's own `REPORT.md` has its figures and numbers.\n\n{s}"
    );
    crate::fsutil::write_atomic(&out.join("SUMMARY.md"), |w| w.write_all(doc.as_bytes()))?;
    Ok(s)
}
