//! `crossanchor report`: runs the smoke sweep, reports on it, and checks the figures and the
//! numbers in REPORT.md against the tables.

use assert_cmd::cargo::cargo_bin_cmd;
use crossanchor::commands::report::fmt_rate;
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

#[test]
fn report_on_the_smoke_sweep() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("smoke");
    let spec = Path::new(env!("CARGO_MANIFEST_DIR")).join("sweeps/smoke.toml");
    cargo_bin_cmd!("crossanchor").arg("sweep").arg(&spec).arg("--out").arg(&dir).arg("--quiet").assert().success();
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
    for (f, size) in expected {
        assert_eq!(png_size(&figures.join(f)), size, "{f}");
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
    let (rate, lo, hi) =
        (column_f64(&points, "success_rate"), column_f64(&points, "success_lo"), column_f64(&points, "success_hi"));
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
