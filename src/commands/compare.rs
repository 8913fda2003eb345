//! `crossanchor compare A B [--out DIR]`: prints the comparison's summary, and with `--out`
//! writes `COMPARE.md`, `compare.parquet` and `difference.png` into a new folder, all at once.

use crate::compare::{ALPHA, Comparison, Side, Val, compare, figure};
use crate::error::{Error, Result};
use polars::prelude::*;
use std::fmt::Write as _;
use std::path::Path;

/// The comparison's table file.
const TABLE: &str = "compare.parquet";
/// Its figure.
const FIGURE: &str = "difference.png";
/// Its document.
const DOC: &str = "COMPARE.md";

/// `KEY=VALUE` of a `--select-a`/`--select-b` flag.
fn selection(flag: &str, v: &[String]) -> Result<Vec<(String, String)>> {
    v.iter()
        .map(|s| {
            s.split_once('=')
                .map(|(k, v)| (k.trim().to_string(), v.trim().to_string()))
                .ok_or_else(|| Error::config(flag, format!("expected KEY=VALUE (e.g. learner.adapt=none), got {s:?}")))
        })
        .collect()
}

pub(crate) fn run(a: &Path, b: &Path, select_a: &[String], select_b: &[String], out: Option<&Path>) -> Result<()> {
    if let Some(o) = out
        && std::fs::symlink_metadata(o).is_ok()
    {
        return Err(Error::file(o, "exists; choose a new --out folder for the comparison"));
    }
    let (sa, sb) = (selection("--select-a", select_a)?, selection("--select-b", select_b)?);
    let c = compare(Side::read(a, &sa, "--select-a")?, Side::read(b, &sb, "--select-b")?)?;
    let doc = document(&c, &sa, &sb);
    let Some(out) = out else {
        print!("{doc}");
        return Ok(());
    };
    // Everything into a temporary folder beside `out`, renamed into place once complete.
    let parent = out.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
    std::fs::create_dir_all(parent).map_err(|e| Error::file(parent, format!("cannot create: {e}")))?;
    let name = out.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let tmp = parent.join(format!(".{name}.tmp{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&tmp);
    crate::fsutil::track(&tmp);
    let written = (|| -> Result<()> {
        std::fs::create_dir_all(&tmp).map_err(|e| Error::file(&tmp, format!("cannot create: {e}")))?;
        let mut df = table(&c).map_err(|e| Error::polars("building the comparison table", e))?;
        crate::store::parquet::write_final(
            &tmp.join(TABLE),
            &mut df,
            &format!("{}+{}", c.a.spec_hash, c.b.spec_hash),
            None,
        )?;
        figure::draw(&c, &tmp.join(FIGURE))?;
        crate::fsutil::write_atomic(&tmp.join(DOC), |w| w.write_all(doc.as_bytes()))?;
        std::fs::rename(&tmp, out).map_err(|e| Error::file(out, format!("cannot move the comparison into place: {e}")))
    })();
    crate::fsutil::untrack(&tmp);
    if written.is_err() {
        let _ = std::fs::remove_dir_all(&tmp);
    }
    written?;
    eprintln!("wrote {}, {TABLE} and {FIGURE} in {}", DOC, out.display());
    Ok(())
}

fn pct(x: f64) -> String {
    format!("{:.0}%", 100.0 * x)
}

fn sel(s: &[(String, String)]) -> String {
    if s.is_empty() {
        String::new()
    } else {
        format!(" ({})", s.iter().map(|(k, v)| format!("{k} = {v}")).collect::<Vec<_>>().join(", "))
    }
}

/// COMPARE.md: what was compared, the verdict, and the significant pairs (all pairs in the table).
fn document(c: &Comparison, sa: &[(String, String)], sb: &[(String, String)]) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "# {} against {}\n", c.label_b(), c.label_a());
    let _ = writeln!(s, "- A: `{}`{} ({:?})", c.a.dir.display(), sel(sa), c.a.name);
    let _ = writeln!(s, "- B: `{}`{} ({:?})", c.b.dir.display(), sel(sb), c.b.name);
    let differs = if c.differs.is_empty() {
        "nothing (the same parameters)".to_string()
    } else {
        c.differs.iter().map(|(n, x, y)| format!("{n} ({x} in A, {y} in B)")).collect::<Vec<_>>().join("; ")
    };
    let _ = writeln!(s, "- They differ in: {differs}");
    let key = if c.key.is_empty() { "(one point each)".to_string() } else { c.key.join(", ") };
    let _ = writeln!(
        s,
        "- Paired on: {key}; {} pairs ({} points of A and {} of B without a partner)",
        c.pairs.len(),
        c.unpaired.0,
        c.unpaired.1
    );
    let sig: Vec<_> = c.pairs.iter().filter(|p| p.significant()).collect();
    let (up, down) = (sig.iter().filter(|p| p.diff > 0.0).count(), sig.iter().filter(|p| p.diff < 0.0).count());
    let mean = c.pairs.iter().map(|p| p.diff).sum::<f64>() / c.pairs.len() as f64;
    let _ = writeln!(
        s,
        "\n**{} of {} pairs differ significantly** (two-sided pooled z-test, Holm-adjusted over all pairs, familywise error {}): B higher at {up}, lower at {down}; the mean difference B - A is {:+.3}.\n",
        sig.len(),
        c.pairs.len(),
        pct(ALPHA),
        mean
    );
    let _ = writeln!(
        s,
        "Each side's rate has its Wilson 95% interval; the difference B - A has Newcombe's hybrid score 95% interval (unadjusted). Holm rather than Benjamini-Hochberg because a listed pair is a claim about that point: Holm bounds the chance of any false one at 5%, under any dependence between the points. Every pair is in `{TABLE}`; `{FIGURE}` maps the differences (rings: significant).\n"
    );
    if sig.is_empty() {
        return s;
    }
    let head: Vec<String> =
        c.key.iter().cloned().chain(["A".into(), "B".into(), "B - A".into(), "p (Holm)".into()]).collect();
    let _ = writeln!(s, "| {} |", head.join(" | "));
    let _ = writeln!(s, "|{}", "---|".repeat(head.len()));
    let rate = |r: &crate::compare::Rate| format!("{} of {} ({} to {})", r.converged, r.runs, pct(r.lo), pct(r.hi));
    for p in sig.iter().take(100) {
        let key: Vec<String> = p
            .key
            .iter()
            .map(|v| match v {
                Val::Num(x) => crate::report::format::num(*x),
                Val::Str(s) => s.clone(),
            })
            .collect();
        let _ = writeln!(
            s,
            "| {} | {} | {} | {:+.2} ({:+.2} to {:+.2}) | {:.2e} |",
            key.join(" | "),
            rate(&p.a),
            rate(&p.b),
            p.diff,
            p.diff_lo,
            p.diff_hi,
            p.p_holm
        );
    }
    if sig.len() > 100 {
        let _ = writeln!(s, "\n(the first 100 of {} significant pairs; all are in `{TABLE}`)", sig.len());
    }
    s
}

/// compare.parquet: one row a pair.
fn table(c: &Comparison) -> PolarsResult<DataFrame> {
    let mut cols = Vec::new();
    for (k, name) in c.key.iter().enumerate() {
        let vals: Vec<&Val> = c.pairs.iter().map(|p| &p.key[k]).collect();
        cols.push(if vals.iter().all(|v| matches!(v, Val::Num(_))) {
            let x: Vec<f64> = vals.iter().map(|v| if let Val::Num(x) = v { *x } else { f64::NAN }).collect();
            Column::new(name.as_str().into(), x)
        } else {
            Column::new(name.as_str().into(), vals.iter().map(|v| v.to_string()).collect::<Vec<_>>())
        });
    }
    let f = |g: fn(&crate::compare::Pair) -> f64| c.pairs.iter().map(g).collect::<Vec<f64>>();
    let u = |g: fn(&crate::compare::Pair) -> u64| c.pairs.iter().map(g).collect::<Vec<u64>>();
    cols.extend([
        Column::new("a_point".into(), u(|p| p.a_point)),
        Column::new("a_runs".into(), u(|p| p.a.runs)),
        Column::new("a_converged".into(), u(|p| p.a.converged)),
        Column::new("a_success_rate".into(), f(|p| p.a.p)),
        Column::new("a_success_lo".into(), f(|p| p.a.lo)),
        Column::new("a_success_hi".into(), f(|p| p.a.hi)),
        Column::new("b_point".into(), u(|p| p.b_point)),
        Column::new("b_runs".into(), u(|p| p.b.runs)),
        Column::new("b_converged".into(), u(|p| p.b.converged)),
        Column::new("b_success_rate".into(), f(|p| p.b.p)),
        Column::new("b_success_lo".into(), f(|p| p.b.lo)),
        Column::new("b_success_hi".into(), f(|p| p.b.hi)),
        Column::new("diff".into(), f(|p| p.diff)),
        Column::new("diff_lo".into(), f(|p| p.diff_lo)),
        Column::new("diff_hi".into(), f(|p| p.diff_hi)),
        Column::new("p_value".into(), f(|p| p.p_value)),
        Column::new("p_holm".into(), f(|p| p.p_holm)),
        Column::new("significant".into(), c.pairs.iter().map(|p| p.significant()).collect::<Vec<bool>>()),
    ]);
    DataFrame::new(c.pairs.len(), cols)
}
