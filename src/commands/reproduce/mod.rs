//! `crossanchor reproduce`: runs the paper's sweeps (shipped in `sweeps/`, embedded in the
//! binary), reports each one, and writes `SUMMARY.md`, the table that sets each claim of the
//! paper next to what we measured. Sweeps already complete in the output folder are skipped, so
//! on a clean checkout of `results/` it rewrites every file as it was.

use crate::error::{Error, Result};
use crate::report::{self, Style, Table};
use crate::schema::{self, col};
use crate::store::plan::Shard;
use crate::sweep::{Options, is_complete, run_sweep};
use std::fmt::Write as _;
use std::path::Path;

pub mod docs;
mod future;
mod readout;

fn pct(x: Option<f64>) -> String {
    Style::Percent.or_dash(x)
}

fn num(x: Option<f64>) -> String {
    Style::Compact.or_dash(x)
}

fn fixed(d: usize, x: Option<f64>) -> String {
    Style::Fixed(d).or_dash(x)
}

/// An order key of a value read from a table: NaN and missing values rank lowest.
fn rank(v: Option<f64>) -> f64 {
    v.filter(|v| !v.is_nan()).unwrap_or(f64::NEG_INFINITY)
}

/// One point's headline: success rate with its interval, median settle trial.
fn point_line(points: &Table, row: usize) -> Result<String> {
    let g = |n: &str| points.f64s(n).map(|v| v.get(row).copied().flatten());
    Ok(format!(
        "{} converged of {} runs ({} to {}, Wilson 95%), median settle trial {}",
        pct(g(col::SUCCESS_RATE)?),
        num(g(col::RUNS)?),
        pct(g(col::SUCCESS_LO)?),
        pct(g(col::SUCCESS_HI)?),
        num(g(&col::summary(col::SETTLE_TRIAL, col::P50))?)
    ))
}

/// Trial, mean and sd of point 0's last curve trial in `curve_summary`.
fn final_error(dir: &Path) -> Result<(Option<f64>, Option<f64>, Option<f64>)> {
    let cs = Table::read(dir, schema::CURVE_SUMMARY)?;
    let (p, t, m, sd) = (
        cs.u64s(col::POINT)?,
        cs.f64s(col::TRIAL)?,
        cs.f64s(&col::summary(col::ERROR, col::MEAN))?,
        cs.f64s(&col::summary(col::ERROR, col::SD))?,
    );
    let last = (0..cs.height()).filter(|&k| p[k] == Some(0)).max_by(|&a, &b| rank(t[a]).total_cmp(&rank(t[b])));
    let k = last.ok_or_else(|| Error::file(&cs.path, "holds no curve of point 0; run the sweep again"))?;
    Ok((t[k], m[k], sd[k]))
}

/// Median binding trial of the true pairs of point 0, per t-node, or per grid column of t-nodes
/// when `cols` is given. The median is the upper middle order statistic.
fn propagation(dir: &Path, cols: Option<usize>) -> Result<String> {
    let b = Table::read(dir, schema::BINDINGS)?;
    let (p, i, t) = (b.u64s(col::POINT)?, b.u64s(col::I)?, b.f64s(col::BINDING_TRIAL)?);
    let top = i.iter().flatten().copied().max().unwrap_or(0);
    if top >= crate::body::MAX_NODES as u64 {
        return Err(Error::file(&b.path, format!("t-node {top} is beyond the largest network; run the sweep again")));
    }
    let nodes = top as usize + 1;
    let group = |i: usize| cols.map_or(i, |c| i % c);
    let n = cols.unwrap_or(nodes);
    let mut per: Vec<Vec<f64>> = vec![Vec::new(); n];
    for k in 0..b.height() {
        if let (Some(0), Some(i), Some(t)) = (p[k], i[k], t[k].filter(|t| t.is_finite())) {
            per[group(i as usize)].push(t);
        }
    }
    let meds: Vec<String> = per
        .iter_mut()
        .map(|v| {
            v.sort_by(f64::total_cmp);
            fixed(0, v.get(v.len() / 2).copied())
        })
        .collect();
    let what = if cols.is_some() { "grid column (0 = shoulder side)" } else { "t-node" };
    Ok(format!("median binding trial per {what} 0..{}: {}", n - 1, meds.join(", ")))
}

/// The point nearest to (sigma, eta) on log axes.
fn nearest(points: &Table, sigma: f64, eta: f64) -> Result<Option<usize>> {
    let (Ok(s), Ok(e)) = (points.f64s("learner.sigma"), points.f64s("learner.eta")) else { return Ok(None) };
    let d = |k: usize| (s[k].unwrap_or(0.0).ln() - sigma.ln()).powi(2) + (e[k].unwrap_or(0.0).ln() - eta.ln()).powi(2);
    Ok((0..points.height()).filter(|&k| !d(k).is_nan()).min_by(|&a, &b| d(a).total_cmp(&d(b))))
}

fn success_summary(dir: &Path, paper: (f64, f64)) -> Result<String> {
    let p = Table::read(dir, schema::POINTS)?;
    let (sr, s, e) = (p.f64s(col::SUCCESS_RATE)?, p.f64s("learner.sigma")?, p.f64s("learner.eta")?);
    let good = sr.iter().filter(|v| v.unwrap_or(0.0) >= 0.5).count();
    let best = (0..p.height()).max_by(|&a, &b| rank(sr[a]).total_cmp(&rank(sr[b])));
    let best = best.ok_or_else(|| Error::file(&p.path, "holds no grid point; run the sweep again"))?;
    let mut out = format!(
        "{good} of {} grid points bind in at least half the runs; best sigma = {}, eta = {}: {}",
        p.height(),
        fixed(3, s[best]),
        fixed(3, e[best]),
        point_line(&p, best)?
    );
    if let Some(k) = nearest(&p, paper.0, paper.1)? {
        let _ = write!(
            out,
            "; nearest point to the paper's sigma = {}, eta = {} (sigma = {}, eta = {}): {}",
            report::num(paper.0),
            report::num(paper.1),
            fixed(3, s[k]),
            fixed(3, e[k]),
            point_line(&p, k)?
        );
    }
    Ok(out)
}

/// A map's rounds and runs against the full grid at its resolution and `max_replicates` (a map
/// of fixed-length runs spends run-trials in the same share), and its finest points by class.
fn map_line(dir: &Path) -> Result<String> {
    let s = crate::map::spent(dir)?;
    let share = |a: f64, b: f64| pct((b > 0.0).then(|| a / b));
    let (runs, dense) = (s.runs as f64, s.dense_runs as f64);
    Ok(format!(
        "{} rounds, {} runs of {} trials ({} of the full grid's {} at max_replicates); of its finest points {} measured, {} above the level, {} below, {} undecided, {} on the contour",
        s.rounds,
        s.runs,
        s.trials_per_run,
        share(runs, dense),
        s.dense_runs,
        s.measured,
        s.above,
        s.below,
        s.undecided,
        s.boundary
    ))
}

fn rules_summary(dir: &Path) -> Result<String> {
    let p = Table::read(dir, schema::POINTS)?;
    let rules = p.strs("learner.rule")?;
    let (div, runs) = (p.f64s(col::DIVERGED)?, p.f64s(col::RUNS)?);
    let mut parts = Vec::new();
    for (k, r) in rules.iter().enumerate() {
        parts.push(format!("{r}: {}, {} of {} diverged", point_line(&p, k)?, num(div[k]), num(runs[k])));
    }
    Ok(parts.join("; "))
}

/// Where `reproduce` reads its specs: the checkout's `sweeps/` when it runs inside one (so an
/// edited spec is what runs), the copies compiled into the binary otherwise.
fn specs_from_checkout() -> bool {
    Path::new("sweeps").join(format!("{}.toml", crate::sweeps::SWEEPS[0].0)).is_file()
}

/// Runs every paper sweep into `out` (and with `all` the scaling-law sweeps), reports each, and
/// writes `out/SUMMARY.md`. Returns the summary table and how long it all took (which stays out
/// of the committed file).
pub(crate) fn reproduce(out: &Path, progress: bool, all: bool) -> Result<String> {
    let checkout = specs_from_checkout();
    let scale: &[(&str, &str)] = if all { &crate::sweeps::SCALE_SWEEPS } else { &[] };
    eprintln!(
        "reproduce: the {} sweeps of src/sweeps.rs{}, specs from {}",
        crate::sweeps::SWEEPS.len() + scale.len(),
        if all { " (with the scaling-law sweeps)" } else { "" },
        if checkout { "this checkout's sweeps/" } else { "the copies in the binary (no sweeps/ here)" }
    );
    std::fs::create_dir_all(out).map_err(|e| Error::file(out, e))?;
    let start = std::time::Instant::now();
    for &(name, embedded) in crate::sweeps::SWEEPS.iter().chain(scale) {
        let path = Path::new("sweeps").join(format!("{name}.toml"));
        let text = if checkout {
            std::fs::read_to_string(&path).map_err(|e| Error::file(&path, format!("cannot read spec: {e}")))?
        } else {
            embedded.to_string()
        };
        let sweep = crate::spec::parse(&text, &path, &[], crate::spec::DEFAULT_MAX_RUNS)?;
        let dir = out.join(name);
        if sweep.map.is_none() {
            // An edited spec does not overwrite or mix with the tables of the one recorded.
            crate::sweep::holds_sweep(&dir, &crate::sweep::manifest_for(&sweep, &dir))
                .map_err(|e| Error::file(&path, format!("{e} (reproduce --out NEW_DIR runs this spec apart)")))?;
        }
        if sweep.map.is_some() {
            run_map(&sweep, &dir, progress)?;
        } else if is_complete(&dir, &sweep) {
            eprintln!("{name}: complete in {}, skipped", dir.display());
        } else {
            eprintln!("{name}: {} runs", sweep.runs());
            run_sweep(&sweep, &dir, Options { shard: Shard::ALL, resume: true, extend: false, progress })?;
        }
        crate::commands::output::emit(&crate::report::document::report(&dir, crate::report::Pick::default())?)?;
    }
    let secs = start.elapsed().as_secs_f64();
    let table = summary(out)?;
    let doc = format!(
        "# Measured claims\n\nGenerated by `crossanchor reproduce` from the tables in this folder; do not edit. \
         Each sweep's own `REPORT.md` has its figures and numbers.\n\n{table}"
    );
    crate::fsutil::write_atomic(&out.join("SUMMARY.md"), |w| w.write_all(doc.as_bytes()))?;
    for readme in readmes(out) {
        if docs::refresh_file(&readme, out)? {
            eprintln!("reproduce: rewrote the generated numbers of {}", readme.display());
        }
    }
    Ok(format!("{table}\nAll sweeps ran (or were found complete) in {secs:.1} s.\n"))
}

/// The documents whose generated numbers come from the tables in `out`: `out/README.md`, and
/// the checkout's README.md when `out` is the checkout's `results/`.
fn readmes(out: &Path) -> Vec<std::path::PathBuf> {
    let mut v = vec![out.join("README.md")];
    let same = |a: &Path, b: &Path| matches!((a.canonicalize(), b.canonicalize()), (Ok(a), Ok(b)) if a == b);
    if same(out, Path::new("results")) {
        v.push("README.md".into());
    }
    v.retain(|p| p.is_file());
    v
}

/// Runs (or resumes) the adaptive map of `sweep` in `dir`; a finished map is left as it is.
fn run_map(sweep: &crate::spec::Sweep, dir: &Path, progress: bool) -> Result<()> {
    let mm = crate::map::init(dir, sweep, true)?;
    if mm.done {
        eprintln!("{}: map complete in {}, skipped", sweep.name, dir.display());
        return Ok(());
    }
    eprintln!("{}: adaptive map", sweep.name);
    crate::map::run_local(dir, progress, &crate::sweep::stop::StopFlag::never())?;
    Ok(())
}

/// The markdown table of SUMMARY.md: each claim of the paper and what the sweeps in `out` show,
/// by Fig. 10's criterion (`converged`: no mismatched connection) and by the robot's readout
/// (`mapping_accuracy = 1`: the strongest connection of every t-node is a true one).
fn summary(out: &Path) -> Result<String> {
    let mut s = String::new();
    let d = |n: &str| out.join(n);
    let mut row = |claim: &str, fig10: String, read: String| {
        let _ = writeln!(s, "| {claim} | {fig10} | {read} |");
    };
    let p1 = Table::read(&d("paper-1d"), schema::POINTS)?;
    let p2 = Table::read(&d("paper-1d-12x6"), schema::POINTS)?;
    row(
        "paper claim",
        "what we measured: Fig. 10's criterion (no mismatched connection)".into(),
        "the readout right (every t-node's strongest connection true)".into(),
    );
    row("---", "---".into(), "---".into());
    row(
        "Fig. 7a: one-to-one binding of slide1d 10x10 at 4,000 trials",
        point_line(&p1, 0)?,
        readout::point_line(&d("paper-1d"), 0)?,
    );
    row("Fig. 7b: one-to-many binding, 12x6", point_line(&p2, 0)?, readout::point_line(&d("paper-1d-12x6"), 0)?);
    for (name, what) in [
        ("paper-2d", "Fig. 9, 10: arm2d 25x25, 100-run average error near 0 at 100,000 trials"),
        ("paper-icub", "(not in the paper) Fig. 9, 10's setting on the iCub (bodies/icub-forearm), 100,000 trials"),
        (
            "paper-humanoid",
            "(not in the paper) Fig. 9, 10's setting on the MuJoCo humanoid (bodies/humanoid-forearm), 100,000 trials",
        ),
    ] {
        let (t, m, sd) = final_error(&d(name))?;
        let pts = Table::read(&d(name), schema::POINTS)?;
        row(
            what,
            format!(
                "mean error {} (sd {}) of 625 connections at trial {}; {}",
                fixed(2, m),
                fixed(2, sd),
                fixed(0, t),
                point_line(&pts, 0)?
            ),
            readout::point_line(&d(name), 0)?,
        );
    }
    row(
        "§5.1: binding propagates from the cue nodes at the ends",
        format!(
            "slide1d 10x10, {}; arm2d 25x25, {}",
            propagation(&d("paper-1d"), None)?,
            propagation(&d("paper-2d"), Some(5))?
        ),
        "(the binding order; see the rows above)".into(),
    );
    for (name, what, paper) in [
        ("success-1d", "slide1d", (1.0, 0.1)),
        ("success-2d", "arm2d", (3.0, 0.1)),
        ("success-icub", "the iCub", (3.0, 0.1)),
        ("success-humanoid", "the MuJoCo humanoid", (3.0, 0.1)),
    ] {
        row(
            &format!("(not in the paper) success region over sigma x eta, {what}"),
            success_summary(&d(name), paper)?,
            readout::grid_line(&d(name))?,
        );
    }
    let rule = |p: &Table, k: usize| -> Result<String> { Ok(p.strs("learner.rule")?[k].clone()) };
    row("(not in the paper) rules on slide1d", rules_summary(&d("rules"))?, readout::per_row(&d("rules"), rule)?);
    row("(not in the paper) rules on arm2d", rules_summary(&d("rules-2d"))?, readout::per_row(&d("rules-2d"), rule)?);
    for (name, what) in [
        ("paper-sigma-1d", "slide1d 10x10 from the paper's sigma = 1.0 (eta = 0.2, eta_t = eta_o = 2)"),
        ("paper-exact-1d", "slide1d 10x10 at the paper's exact parameters"),
        ("paper-exact-12x6", "slide1d 12x6 at the paper's exact parameters"),
        ("paper-exact-2d", "arm2d 25x25 at the paper's exact parameters"),
        ("paper-exact-icub", "the iCub at arm2d's exact parameters (sigma = 3 at the start)"),
        ("paper-exact-humanoid", "the MuJoCo humanoid at arm2d's exact parameters (sigma = 3 at the start)"),
    ] {
        row(
            &format!("§6 future work: adaptive anchoring, {what}"),
            future::exact_line(&d(name))?,
            readout::per_row(&d(name), future::point_label)?,
        );
    }
    for (name, what) in [("adaptive-1d", "slide1d"), ("adaptive-2d", "arm2d")] {
        row(
            &format!("§6 future work: band of starting sigma (0.1 to 10) where half the runs bind, {what}"),
            future::band_line(&d(name))?,
            readout::band_line(&d(name))?,
        );
    }
    for (name, what) in [
        ("map-1d", "slide1d sigma x eta"),
        ("map-2d", "arm2d sigma x eta"),
        ("map-12x6", "slide1d 12x6 sigma_t x sigma_o x eta"),
    ] {
        row(
            &format!("(not in the paper) adaptive success map, {what}"),
            map_line(&d(name))?,
            readout::map_line(&d(name))?,
        );
    }
    for (name, what) in [("interference-1d", "slide1d"), ("interference-2d", "arm2d")] {
        row(
            &format!("§6 future work: largest interference rate with >= 90% binding, {what}"),
            future::interference_line(&d(name))?,
            readout::interference_line(&d(name))?,
        );
    }
    Ok(s)
}

#[cfg(test)]
mod tests {
    use super::*;
    use polars::prelude::*;

    fn write(dir: &Path, table: &str, cols: Vec<Column>) {
        let height = cols.first().map_or(0, |c| c.len());
        let mut df = DataFrame::new(height, cols).unwrap();
        let f = std::fs::File::create(dir.join(schema::table_file(table))).unwrap();
        ParquetWriter::new(f).finish(&mut df).unwrap();
    }

    fn f64col(name: &str, v: &[f64]) -> Column {
        Column::new(name.into(), v.to_vec())
    }

    /// Tables with NaNs, missing columns, no rows or absurd indices give a sane line or a
    /// one-line error naming the file, never a panic.
    #[test]
    fn hostile_tables_do_not_panic() {
        let tmp = tempfile::tempdir().unwrap();
        // A folder merged before seals: its tables are read unverified.
        std::fs::write(tmp.path().join(schema::MANIFEST), "name = \"old\"\n").unwrap();
        let dir = tmp.path();
        let nan = f64::NAN;
        let point_cols = |sr: &[f64]| {
            let n = sr.len();
            vec![
                Column::new(col::POINT.into(), (0..n as u32).collect::<Vec<u32>>()),
                f64col("learner.sigma", &[nan, 1.0, 0.0][..n]),
                f64col("learner.eta", &[0.1, nan, 0.1][..n]),
                f64col(col::SUCCESS_RATE, sr),
                f64col(col::SUCCESS_LO, &vec![nan; n]),
                f64col(col::SUCCESS_HI, &vec![1.0; n]),
                f64col(col::RUNS, &vec![10.0; n]),
                f64col(&col::summary(col::SETTLE_TRIAL, col::P50), &vec![nan; n]),
            ]
        };
        write(dir, schema::POINTS, point_cols(&[nan, 0.5, nan]));
        let line = success_summary(dir, (1.0, 0.1)).unwrap();
        assert!(line.starts_with("1 of 3 grid points"), "{line}");
        assert!(line.contains("best sigma = 1.000, eta = -: 50% converged of 10 runs (- to 100%"), "{line}");

        write(dir, schema::POINTS, point_cols(&[]));
        let e = success_summary(dir, (1.0, 0.1)).unwrap_err().to_string();
        assert!(e.contains("points.parquet") && e.contains("no grid point") && !e.contains('\n'), "{e}");

        // A curve summary without point 0, and one without its `error_mean` column.
        let cs = |with_mean: bool| {
            let mut c = vec![
                Column::new(col::POINT.into(), vec![1u32, 2]),
                Column::new(col::TRIAL.into(), vec![10u64, 20]),
                f64col(&col::summary(col::ERROR, col::SD), &[0.0, nan]),
            ];
            if with_mean {
                c.push(f64col(&col::summary(col::ERROR, col::MEAN), &[nan, 1.0]));
            }
            c
        };
        write(dir, schema::CURVE_SUMMARY, cs(true));
        let e = final_error(dir).unwrap_err().to_string();
        assert!(e.contains("curve_summary.parquet") && e.contains("point 0") && !e.contains('\n'), "{e}");
        write(dir, schema::CURVE_SUMMARY, cs(false));
        let e = final_error(dir).unwrap_err().to_string();
        assert!(e.contains("curve_summary.parquet") && e.contains("`error_mean`") && !e.contains('\n'), "{e}");

        // Bindings with a NaN trial, and with a t-node index no network has.
        let b = |i: u32| {
            vec![
                Column::new(col::POINT.into(), vec![0u32, 0]),
                Column::new(col::I.into(), vec![0u32, i]),
                f64col(col::BINDING_TRIAL, &[nan, 7.0]),
            ]
        };
        write(dir, schema::BINDINGS, b(1));
        assert_eq!(propagation(dir, None).unwrap(), "median binding trial per t-node 0..1: -, 7");
        write(dir, schema::BINDINGS, b(u32::MAX));
        let e = propagation(dir, None).unwrap_err().to_string();
        assert!(e.contains("bindings.parquet") && !e.contains('\n'), "{e}");

        // Not a Parquet file at all.
        std::fs::write(dir.join(schema::table_file(schema::POINTS)), b"PAR1 not really").unwrap();
        let e = rules_summary(dir).unwrap_err().to_string();
        assert!(e.contains("points.parquet") && !e.contains('\n'), "{e}");
    }
}
