//! `crossanchor report`: runs the smoke sweep, reports on it, and checks the figures and the
//! numbers in REPORT.md against the tables; damaged copies of the folder give a sane report or a
//! one-line error, never a panic.

mod common;
use assert_cmd::cargo::cargo_bin_cmd;
use common::read_parquet;
use crossanchor::report::document::fmt_rate;
use crossanchor::schema::col;
use polars::prelude::*;
use std::path::Path;

/// Width and height from a PNG's IHDR chunk.
fn png_size(p: &Path) -> (u32, u32) {
    let b = std::fs::read(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
    assert!(b.len() > 100, "{} is too small to be a figure", p.display());
    assert_eq!(&b[..8], b"\x89PNG\r\n\x1a\n", "{} is not a PNG", p.display());
    assert_eq!(&b[12..16], b"IHDR");
    let be = |s: &[u8]| u32::from_be_bytes([s[0], s[1], s[2], s[3]]);
    (be(&b[16..20]), be(&b[20..24]))
}

fn column_f64(df: &DataFrame, name: &str) -> Vec<Option<f64>> {
    df.column(name).unwrap().cast(&DataType::Float64).unwrap().f64().unwrap().iter().collect()
}

/// Runs the smoke sweep into `tmp/smoke`.
fn smoke_sweep(tmp: &Path) -> std::path::PathBuf {
    let dir = tmp.join("smoke");
    let spec = Path::new(env!("CARGO_MANIFEST_DIR")).join("sweeps/smoke.toml");
    cargo_bin_cmd!("crossanchor").arg("sweep").arg(&spec).arg("--out").arg(&dir).arg("--quiet").assert().success();
    dir
}

#[test]
fn report_on_the_smoke_sweep() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = smoke_sweep(tmp.path());
    cargo_bin_cmd!("crossanchor").arg("report").arg(&dir).assert().success();

    let figures = dir.join("figures");
    // smoke: 4 snapshots of a 10 x 10 weight matrix.
    let expected = [
        ("weights.png", crossanchor::report::weights::size(4, 10, 10)),
        ("error_curve.png", crossanchor::report::WIDE),
        ("binding_order.png", crossanchor::report::WIDE),
        ("success_map.png", crossanchor::report::MAP),
        ("settle_map.png", crossanchor::report::MAP),
    ];
    // Each figure is its body's width, and taller by its title, subtitle and legend.
    for (f, size) in expected {
        let got = png_size(&figures.join(f));
        assert!(got.0 == size.0 && got.1 > size.1 && got.1 < size.1 + 300, "{f}: {got:?} for a body of {size:?}");
        let csv = std::fs::read_to_string(figures.join(f).with_extension("csv")).unwrap();
        assert!(csv.lines().count() > 1, "{f}: its data is not beside it:\n{csv}");
    }
    assert!(!figures.join("rules.png").exists(), "smoke does not sweep learner.rule");

    let md = std::fs::read_to_string(dir.join("REPORT.md")).unwrap();
    for (f, _) in expected {
        assert!(md.contains(&format!("](figures/{f})")), "REPORT.md does not embed {f}");
    }
    let runs = ParquetReader::new(std::fs::File::open(dir.join("runs.parquet")).unwrap()).finish().unwrap();
    assert!(md.contains(&format!("- runs: **{}**", runs.height())), "run count missing:\n{md}");
    let points = ParquetReader::new(std::fs::File::open(dir.join("points.parquet")).unwrap()).finish().unwrap();
    assert_eq!(points.height(), 4);
    let (rate, lo, hi) = (
        column_f64(&points, col::SUCCESS_RATE),
        column_f64(&points, col::SUCCESS_LO),
        column_f64(&points, col::SUCCESS_HI),
    );
    for k in 0..points.height() {
        let s = fmt_rate(rate[k], lo[k], hi[k]);
        assert!(s.starts_with(&format!("{:.3} [", rate[k].unwrap())));
        let row = md
            .lines()
            .find(|l| l.starts_with(&format!("| {k} |")))
            .unwrap_or_else(|| panic!("no row for point {k}:\n{md}"));
        assert!(row.contains(&s), "point {k}: {s} not in {row}");
    }
}

fn write_parquet(p: &Path, mut df: DataFrame) {
    ParquetWriter::new(std::fs::File::create(p).unwrap()).finish(&mut df).unwrap();
}

/// A copy of the sweep folder `from` (its top-level files) at `to`, as a folder merged before
/// seals existed (no checksum line in its manifest, no `tables.sha256`), so that hand-made
/// tables and manifest values reach the report's decoding instead of its seal checks.
fn copy_sweep(from: &Path, to: &Path) -> std::path::PathBuf {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        if e.file_type().unwrap().is_file() && e.file_name() != "tables.sha256" {
            std::fs::copy(e.path(), to.join(e.file_name())).unwrap();
        }
    }
    let m = std::fs::read_to_string(to.join("manifest.toml")).unwrap();
    let body = m.strip_prefix("# sha256 ").map(|r| r.split_once('\n').unwrap().1.to_string()).unwrap_or(m);
    std::fs::write(to.join("manifest.toml"), body).unwrap();
    to.to_path_buf()
}

/// `crossanchor report DIR` fails with one line on stderr that contains every one of `words`.
fn fails_with_one_line(dir: &Path, words: &[&str]) {
    let out = cargo_bin_cmd!("crossanchor").arg("report").arg(dir).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "expected an error, not a panic or success:\n{err}");
    assert_eq!(err.trim_end().lines().count(), 1, "not one line:\n{err}");
    for w in words {
        assert!(err.contains(w), "{w:?} not in {err}");
    }
}

#[test]
fn report_on_hostile_files() {
    let tmp = tempfile::tempdir().unwrap();
    let good = smoke_sweep(tmp.path());

    // A short spec hash in the manifest.
    let dir = copy_sweep(&good, &tmp.path().join("short-hash"));
    let m = std::fs::read_to_string(dir.join("manifest.toml")).unwrap();
    let m: String = m
        .lines()
        .map(|l| if l.starts_with("spec_hash") { "spec_hash = \"ab\"".to_string() } else { l.to_string() })
        .collect::<Vec<_>>()
        .join("\n");
    std::fs::write(dir.join("manifest.toml"), m).unwrap();
    cargo_bin_cmd!("crossanchor").arg("report").arg(&dir).assert().success();
    let md = std::fs::read_to_string(dir.join("REPORT.md")).unwrap();
    assert!(md.contains("spec hash `ab`"), "{md}");

    // NaNs in the points table: the report draws, with "-" for what is not a number.
    let dir = copy_sweep(&good, &tmp.path().join("nan"));
    let mut points = read_parquet(&dir.join("points.parquet"));
    let h = points.height();
    for c in [col::SUCCESS_RATE.to_string(), col::SUCCESS_LO.to_string(), col::summary(col::SETTLE_TRIAL, col::P50)] {
        points.with_column(Column::new(c.as_str().into(), vec![f64::NAN; h])).unwrap();
    }
    write_parquet(&dir.join("points.parquet"), points);
    cargo_bin_cmd!("crossanchor").arg("report").arg(&dir).assert().success();
    let md = std::fs::read_to_string(dir.join("REPORT.md")).unwrap();
    let row = md.lines().find(|l| l.starts_with("| 0 |")).unwrap_or_else(|| panic!("no row of point 0:\n{md}"));
    assert!(row.contains("| - | - |"), "rate and settle trial should read \"-\": {row}");
    assert!(dir.join("figures/success_map.png").exists());

    // A missing column, a file that is not Parquet, a manifest whose spec does not parse.
    let dir = copy_sweep(&good, &tmp.path().join("no-status"));
    let runs = read_parquet(&dir.join("runs.parquet")).drop(col::STATUS).unwrap();
    write_parquet(&dir.join("runs.parquet"), runs);
    fails_with_one_line(&dir, &["runs.parquet", "`status`"]);

    let dir = copy_sweep(&good, &tmp.path().join("garbage"));
    std::fs::write(dir.join("curve_summary.parquet"), b"PAR1 this is no table").unwrap();
    fails_with_one_line(&dir, &["curve_summary.parquet"]);

    let dir = copy_sweep(&good, &tmp.path().join("bad-spec"));
    let m = std::fs::read_to_string(dir.join("manifest.toml")).unwrap();
    let m = m.replace("kind = \"slide1d\"", "kind = \"tentacle\"");
    assert!(m.contains("tentacle"), "the manifest's spec names no body kind:\n{m}");
    std::fs::write(dir.join("manifest.toml"), m).unwrap();
    fails_with_one_line(&dir, &["manifest.toml", "tentacle"]);
}

/// The (point, replicate) pairs of a figure's CSV (its first two columns).
fn csv_runs(p: &Path) -> std::collections::BTreeSet<(u64, u64)> {
    let text = std::fs::read_to_string(p).unwrap();
    text.lines()
        .skip(1)
        .map(|l| {
            let mut c = l.split(',').map(|v| v.parse::<u64>().unwrap());
            (c.next().unwrap(), c.next().unwrap())
        })
        .collect()
}

/// `report --point P --replicate R` draws that run's weights; without `--replicate` the point's
/// median run by settle trial among those with snapshots; a point or replicate the sweep lacks
/// is a one-line error naming the flag, and nothing is drawn.
#[test]
fn report_picks_the_run_of_the_per_run_figures() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("smoke");
    let spec = Path::new(env!("CARGO_MANIFEST_DIR")).join("sweeps/smoke.toml");
    cargo_bin_cmd!("crossanchor")
        .arg("sweep")
        .arg(&spec)
        .args(["--set", "run.snapshot_replicates=4", "--out"])
        .arg(&dir)
        .arg("--quiet")
        .assert()
        .success();
    let weights = dir.join("figures/weights.csv");
    let report = |args: &[&str]| cargo_bin_cmd!("crossanchor").arg("report").arg(&dir).args(args).output().unwrap();
    assert!(report(&["--point", "1", "--replicate", "3"]).status.success());
    assert_eq!(csv_runs(&weights), [(1, 3)].into());
    let md = std::fs::read_to_string(dir.join("REPORT.md")).unwrap();
    assert!(md.contains("replicate 3: as --replicate asked"), "{md}");
    let order = std::fs::read_to_string(dir.join("figures/binding_order.csv")).unwrap();
    assert!(order.lines().skip(1).all(|l| l.starts_with("1,")), "{order}");

    // The median run of point 2 by settle trial (never settled counts as last).
    assert!(report(&["--point", "2"]).status.success());
    let runs = read_parquet(&dir.join("runs.parquet"));
    let (p, r) = (column_f64(&runs, col::POINT), column_f64(&runs, "replicate"));
    let settle = column_f64(&runs, col::SETTLE_TRIAL);
    let mut mine: Vec<(f64, u64)> = (0..runs.height())
        .filter(|&k| p[k] == Some(2.0))
        .map(|k| (settle[k].unwrap_or(f64::INFINITY), r[k].unwrap() as u64))
        .collect();
    mine.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    assert_eq!(mine.len(), 4);
    assert_eq!(csv_runs(&weights), [(2, mine[1].1)].into());
    let md = std::fs::read_to_string(dir.join("REPORT.md")).unwrap();
    assert!(md.contains("the median by settle trial of the 4 runs with weight snapshots"), "{md}");

    for (args, flag) in [(&["--point", "9"][..], "--point"), (&["--point", "0", "--replicate", "4"][..], "--replicate")]
    {
        std::fs::remove_file(&weights).unwrap_or(());
        let out = report(args);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{args:?}: {err}");
        assert_eq!(err.trim_end().lines().count(), 1, "{err}");
        assert!(err.contains(flag), "{err}");
        assert!(!weights.exists(), "{args:?} drew weights.png's data");
    }
}
