//! The report's figures for the future-work sweeps: success maps faceted by a swept string axis
//! (one panel per value, one colour scale), `success_lines.png` for success against one swept
//! value or a one-at-a-time zip, and REPORT.md's table of the largest value with 90% success,
//! checked against `points.parquet`. The committed maps of today's sweeps redraw byte for byte.

mod common;
use assert_cmd::cargo::cargo_bin_cmd;
use common::read_parquet;
use crossanchor::report::document::fmt_rate;
use crossanchor::report::lines::{self, BINDS};
use crossanchor::report::{maps, num};
use crossanchor::schema::col;
use polars::prelude::*;
use std::path::{Path, PathBuf};

/// Width and height from a PNG's IHDR chunk.
fn png_size(p: &Path) -> (u32, u32) {
    let b = std::fs::read(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
    assert!(b.len() > 1000, "{} is too small to be a figure", p.display());
    assert_eq!(&b[..8], b"\x89PNG\r\n\x1a\n", "{} is not a PNG", p.display());
    let be = |s: &[u8]| u32::from_be_bytes([s[0], s[1], s[2], s[3]]);
    (be(&b[16..20]), be(&b[20..24]))
}

fn f64s(df: &DataFrame, name: &str) -> Vec<f64> {
    let c = df.column(name).unwrap_or_else(|_| panic!("no column {name}"));
    c.cast(&DataType::Float64).unwrap().f64().unwrap().iter().map(|v| v.unwrap_or(f64::NAN)).collect()
}

fn strs(df: &DataFrame, name: &str) -> Vec<String> {
    let c = df.column(name).unwrap_or_else(|_| panic!("no column {name}"));
    c.str().unwrap().iter().map(|v| v.unwrap_or("").to_string()).collect()
}

/// slide1d 10 x 10 at eta_t = eta_o = 2, 4 replicates of 4,000 trials (a fraction of a second a
/// sweep), with the given grid.
fn spec(name: &str, grid: &str) -> String {
    format!(
        "name = \"{name}\"\nseed = 5\nreplicates = 4\n\n[body]\nkind = \"slide1d\"\nnt = 10\nno = 10\n\n\
         [learner]\nrule = \"self-decay\"\neta = 0.2\neta_t = 2.0\neta_o = 2.0\nsigma = 0.5\n\n\
         [run]\ntrials = 4000\ncurve_every = 200\n\n{grid}"
    )
}

/// Writes the spec into `tmp`, runs its sweep and reports it; the sweep folder.
fn sweep_and_report(tmp: &Path, name: &str, grid: &str) -> PathBuf {
    let file = tmp.join(format!("{name}.toml"));
    std::fs::write(&file, spec(name, grid)).unwrap();
    let dir = tmp.join(name);
    cargo_bin_cmd!("crossanchor").arg("sweep").arg(&file).arg("--out").arg(&dir).arg("--quiet").assert().success();
    cargo_bin_cmd!("crossanchor").arg("report").arg(&dir).assert().success();
    dir
}

const RULES: [&str; 2] = ["self-decay", "hebbian"];

#[test]
fn a_string_axis_facets_the_maps() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = sweep_and_report(
        tmp.path(),
        "facets",
        "[grid]\n\"learner.sigma\" = { from = 0.3, to = 1.2, steps = 3, scale = \"log\" }\n\
         \"learner.eta\" = [0.1, 0.2, 0.4]\n\"learner.rule\" = [\"self-decay\", \"hebbian\"]\n",
    );
    let figures = dir.join("figures");
    assert_eq!(maps::facet_size(2).0, 2 * 600 + 160);
    for f in ["success_map.png", "settle_map.png"] {
        let (got, body) = (png_size(&figures.join(f)), maps::facet_size(2));
        assert!(got.0 == body.0 && got.1 > body.1, "{f}: {got:?} for panels of {body:?}");
    }
    assert!(!figures.join("success_lines.png").exists(), "two numeric axes draw no lines");
    let md = std::fs::read_to_string(dir.join("REPORT.md")).unwrap();
    assert!(!md.contains("success_lines"), "a figure of another shape is not mentioned:\n{md}");
    assert!(!md.contains("## Largest value"), "no rate table for a map sweep:\n{md}");

    // Each panel's note counts its own rule's cells, as points.parquet has them.
    let points = read_parquet(&dir.join("points.parquet"));
    assert_eq!(points.height(), 18);
    let (rule, rate) = (strs(&points, "learner.rule"), f64s(&points, col::SUCCESS_RATE));
    let mut panels = Vec::new();
    for r in RULES {
        let mut rates: Vec<f64> = (0..rule.len()).filter(|&k| rule[k] == r).map(|k| rate[k]).collect();
        assert_eq!(rates.len(), 9, "{r}");
        let good = rates.iter().filter(|&&v| v >= 0.5).count();
        let best = rates.iter().copied().fold(0.0, f64::max);
        let note =
            format!("- rule = {r}: {good} of 9 cells bind in at least half the runs; best cell {:.0}%.", best * 100.0);
        assert!(md.contains(&note), "{note:?} not in:\n{md}");
        rates.sort_by(f64::total_cmp);
        panels.push(rates);
    }
    assert_ne!(panels[0], panels[1], "the two rules' panels show the same cells");
}

/// The largest x of `rows` whose success rate is >= BINDS, formatted as REPORT.md has it.
fn largest(rows: &[(f64, usize)], points: &DataFrame) -> (String, String) {
    let (rate, lo, hi) =
        (f64s(points, col::SUCCESS_RATE), f64s(points, col::SUCCESS_LO), f64s(points, col::SUCCESS_HI));
    let best = rows.iter().filter(|r| rate[r.1] >= BINDS).max_by(|a, b| a.0.total_cmp(&b.0));
    match best {
        Some(&(x, k)) => (num(x), fmt_rate(Some(rate[k]), Some(lo[k]), Some(hi[k]))),
        None => ("none".into(), "-".into()),
    }
}

/// The table row of `value` under REPORT.md's heading `### {heading}`.
/// Writes the checksum of the final table `name` of `dir` into `tables.sha256` again, as the
/// merge would have (the report reads only tables that match their seal).
fn reseal_table(dir: &Path, name: &str) {
    use sha2::Digest;
    let sums = dir.join("tables.sha256");
    let sum: String =
        sha2::Sha256::digest(std::fs::read(dir.join(name)).unwrap()).iter().map(|b| format!("{b:02x}")).collect();
    let text: String = std::fs::read_to_string(&sums)
        .unwrap()
        .lines()
        .map(|l| if l.ends_with(&format!("  {name}")) { format!("{sum}  {name}\n") } else { format!("{l}\n") })
        .collect();
    std::fs::write(&sums, text).unwrap();
}

fn table_row<'a>(md: &'a str, heading: &str, value: &str) -> &'a str {
    let at = md.find(&format!("### {heading}")).unwrap_or_else(|| panic!("no heading {heading}:\n{md}"));
    md[at..].lines().find(|l| l.starts_with(&format!("| {value} |"))).unwrap_or_else(|| panic!("no row {value}"))
}

#[test]
fn a_one_at_a_time_zip_draws_a_panel_per_axis() {
    let tmp = tempfile::tempdir().unwrap();
    let zip = [
        ("body.link_thickness", [0.0, 0.005, 0.01, 0.02, 0.0, 0.0]),
        ("body.camera_x", [0.0, 0.0, 0.0, 0.0, 0.1, 0.4]),
    ];
    let list = |v: &[f64]| v.iter().map(|x| x.to_string()).collect::<Vec<_>>().join(", ");
    let dir = sweep_and_report(
        tmp.path(),
        "rates",
        &format!(
            "[grid]\n\"learner.rule\" = [\"self-decay\", \"hebbian\"]\n\n[[grid.zip]]\n\"{}\" = [{}]\n\"{}\" = [{}]\n",
            zip[0].0,
            list(&zip[0].1),
            zip[1].0,
            list(&zip[1].1)
        ),
    );
    assert_lines_size(&dir, lines::size(2, 2));
    assert!(!dir.join("figures/success_map.png").exists());
    let md = std::fs::read_to_string(dir.join("REPORT.md")).unwrap();
    assert!(md.contains("](figures/success_lines.png)"), "{md}");
    assert!(md.contains("## Largest value with at least 90% success"), "{md}");

    let points = read_parquet(&dir.join("points.parquet"));
    assert_eq!(points.height(), 12);
    let rule = strs(&points, "learner.rule");
    let vals: Vec<Vec<f64>> = zip.iter().map(|(p, _)| f64s(&points, p)).collect();
    let mut found_any = false;
    for (a, (path, _)) in zip.iter().enumerate() {
        let short = path.trim_start_matches("body.");
        for r in RULES {
            // This axis' non-zero rows and the all-zero row, as (x, points row).
            let rows: Vec<(f64, usize)> = (0..points.height())
                .filter(|&k| rule[k] == r && vals.iter().enumerate().all(|(b, v)| b == a || v[k] == 0.0))
                .map(|k| (vals[a][k], k))
                .collect();
            assert_eq!(rows.len(), 1 + zip[a].1.iter().filter(|&&x| x != 0.0).count(), "{path} {r}");
            let (at, rate) = largest(&rows, &points);
            found_any |= at != "none";
            let row = table_row(&md, &format!("{short} (`{path}`)"), r);
            assert!(row.starts_with(&format!("| {r} | {at} | {rate} |")), "{path}, {r}: want {at}, {rate} in {row}");
        }
    }
    assert!(found_any, "no rule binds in 90% of runs anywhere: the test checks only \"none\"");

    // Success rates that are not numbers: the figure still draws, and no value binds.
    let mut points = points;
    let h = points.height();
    for c in [col::SUCCESS_RATE, col::SUCCESS_LO, col::SUCCESS_HI] {
        points.with_column(Column::new(c.into(), vec![f64::NAN; h])).unwrap();
    }
    ParquetWriter::new(std::fs::File::create(dir.join("points.parquet")).unwrap()).finish(&mut points).unwrap();
    reseal_table(&dir, "points.parquet");
    std::fs::remove_file(dir.join("figures/success_lines.png")).unwrap();
    cargo_bin_cmd!("crossanchor").arg("report").arg(&dir).assert().success();
    assert_lines_size(&dir, lines::size(2, 2));
    let md = std::fs::read_to_string(dir.join("REPORT.md")).unwrap();
    assert!(
        table_row(&md, "camera_x (`body.camera_x`)", "self-decay").starts_with("| self-decay | none | - |"),
        "{md}"
    );
}

/// `success_lines.png` is as wide as its panels and legend, and taller by its title.
fn assert_lines_size(dir: &Path, body: (u32, u32)) {
    let got = png_size(&dir.join("figures/success_lines.png"));
    assert!(got.0 == body.0 && got.1 > body.1 && got.1 < body.1 + 200, "{got:?} for panels of {body:?}");
}

#[test]
fn one_numeric_axis_draws_one_panel() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = sweep_and_report(
        tmp.path(),
        "eta",
        "[grid]\n\"learner.eta\" = { from = 0.05, to = 0.4, steps = 4, scale = \"log\" }\n",
    );
    assert_lines_size(&dir, lines::size(1, 1));
    let md = std::fs::read_to_string(dir.join("REPORT.md")).unwrap();
    let points = read_parquet(&dir.join("points.parquet"));
    let eta = f64s(&points, "learner.eta");
    let rows: Vec<(f64, usize)> = eta.iter().copied().zip(0..).collect();
    let (at, rate) = largest(&rows, &points);
    let row = table_row(&md, "η (`learner.eta`)", "all runs");
    assert!(row.starts_with(&format!("| all runs | {at} | {rate} |")), "want {at}, {rate} in {row}");
}

/// A sweep with two numeric axes and no string axis draws its maps as before: the committed
/// figures of `results/success-1d` redraw byte for byte from its committed tables.
#[test]
fn the_committed_maps_redraw_unchanged() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("results/success-1d");
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("success-1d");
    std::fs::create_dir_all(&dir).unwrap();
    for e in std::fs::read_dir(&root).unwrap() {
        let e = e.unwrap();
        if e.file_type().unwrap().is_file() {
            std::fs::copy(e.path(), dir.join(e.file_name())).unwrap();
        }
    }
    cargo_bin_cmd!("crossanchor").arg("report").arg(&dir).assert().success();
    for f in ["success_map.png", "settle_map.png"] {
        let (fresh, committed) =
            (std::fs::read(dir.join("figures").join(f)).unwrap(), std::fs::read(root.join("figures").join(f)).unwrap());
        assert!(fresh == committed, "results/success-1d/figures/{f} no longer redraws byte for byte");
    }
    let md = |d: &Path| std::fs::read_to_string(d.join("REPORT.md")).unwrap();
    assert_eq!(md(&dir), md(&root), "results/success-1d/REPORT.md no longer regenerates as committed");
}
