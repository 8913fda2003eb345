//! `crossanchor map compare`: a finished map against the dense sweep of its finest grid (the
//! smoke map, 9 x 9 at 8 replicates), with the counts it prints checked against the tables;
//! and the map figure drawn from the map folder.

use std::path::Path;
use std::process::Command;

fn crossanchor(args: &[&str]) -> (bool, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_crossanchor")).args(args).output().unwrap();
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// The number after `key` in `text`.
fn after(text: &str, key: &str) -> u64 {
    let rest = &text[text.find(key).unwrap_or_else(|| panic!("no {key:?} in {text}")) + key.len()..];
    rest.trim_start().split(|c: char| !c.is_ascii_digit()).next().unwrap().parse().unwrap()
}

#[test]
fn compare_counts_the_map_against_its_dense_grid() {
    let tmp = tempfile::tempdir().unwrap();
    let t = tmp.path();
    let map_spec = Path::new(env!("CARGO_MANIFEST_DIR")).join("sweeps/smoke-map.toml");
    let text = std::fs::read_to_string(&map_spec).unwrap();
    // The dense sweep: the finest grid (9 steps an axis) at max_replicates, the same seed.
    let dense = text.split("[map]").next().unwrap().replace("steps = 3", "steps = 9").replacen(
        "\n[body]",
        "\nreplicates = 8\n\n[body]",
        1,
    );
    std::fs::write(t.join("dense.toml"), dense).unwrap();
    let (m, d) = (t.join("map"), t.join("dense"));
    let s = |p: &Path| p.to_str().unwrap().to_string();
    let (ok, _, err) = crossanchor(&["map", "compare", &s(&m), &s(&d)]);
    assert!(!ok && err.contains("not a map folder"), "{err}");
    for (spec, out) in [(s(&map_spec), s(&m)), (s(&t.join("dense.toml")), s(&d))] {
        let (ok, _, err) = crossanchor(&["sweep", &spec, "--out", &out, "--quiet"]);
        assert!(ok, "{err}");
    }
    let (ok, out, err) = crossanchor(&["map", "compare", &s(&m), &s(&d)]);
    assert!(ok, "{err}");
    assert_eq!(after(&out, "points:"), 81, "{out}");
    assert_eq!(after(&out, "/ dense"), 648, "the dense grid: 81 points x 8 replicates\n{out}");
    let map_runs = std::fs::read_to_string(m.join("manifest.toml"))
        .unwrap()
        .lines()
        .filter_map(|l| l.strip_prefix("runs = ")?.parse::<u64>().ok())
        .sum::<u64>();
    assert_eq!(after(&out, "runs: map"), map_runs, "{out}");
    let (left_out, differ) = (after(&out, "left out"), after(&out, "differently:"));
    assert_eq!(after(&out, &format!("differently: {differ} of")), 81 - left_out, "{out}");
    assert!(left_out < 81 && differ <= 81 - left_out, "{out}");
    // The map figure of the map folder: a PNG, with the notes the report shows.
    let png = t.join("adaptive_map.png");
    match crossanchor::report::adaptive_map::draw(&m, &png).unwrap() {
        crossanchor::report::Drawn::Figure(notes) => assert!(notes[0].contains("81-point finest grid"), "{notes:?}"),
        other => panic!("no figure: {other:?}"),
    }
    assert!(std::fs::read(&png).unwrap().starts_with(b"\x89PNG"));
    let skipped = crossanchor::report::adaptive_map::draw(&d, &t.join("none.png")).unwrap();
    assert!(matches!(skipped, crossanchor::report::Drawn::Skipped(_)) && !t.join("none.png").exists());
    // Against itself as the dense grid (a sweep folder is needed): refused: it lacks the unmeasured points.
    let (ok, _, err) = crossanchor(&["map", "compare", &s(&m), &s(&m)]);
    assert!(!ok && err.contains("has no point"), "{err}");
}
