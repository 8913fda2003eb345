//! `crossanchor compare A B`: a sweep compared with itself finds no significant difference; two
//! sweeps that differ by design (the trials a run has) are found to differ where the design
//! says, with the differing parameter named; bad input is refused in one line, writing nothing.

mod common;
use common::{crossanchor, ok, one_line_error, read_parquet};
use std::path::{Path, PathBuf};
use std::process::Output;

/// slide1d 10x10 at sigma 0.5 and 1.0 (eta 0.2), 30 replicates of `trials` trials.
fn spec(trials: u64) -> String {
    format!(
        r#"name = "cmp"
seed = 3
replicates = 30

[body]
kind = "slide1d"
nt = 10
no = 10

[learner]
rule = "self-decay"
eta = 0.2
eta_t = 2.0
eta_o = 2.0
sigma = 0.5

[run]
trials = {trials}
curve_every = 100

[grid]
"learner.sigma" = [0.5, 1.0]
"#
    )
}

fn swept(tmp: &Path, trials: u64) -> PathBuf {
    let s = tmp.join(format!("s{trials}.toml"));
    std::fs::write(&s, spec(trials)).unwrap();
    let d = tmp.join(format!("d{trials}"));
    ok(crossanchor(["sweep".as_ref(), s.as_os_str(), "--out".as_ref(), d.as_os_str(), "--quiet".as_ref()]));
    d
}

fn compare(a: &Path, b: &Path, out: &Path) -> Output {
    crossanchor(["compare".as_ref(), a.as_os_str(), b.as_os_str(), "--out".as_ref(), out.as_os_str()])
}

fn significant(out: &Path) -> Vec<bool> {
    let t = read_parquet(&out.join("compare.parquet"));
    t.column("significant").unwrap().bool().unwrap().iter().map(|b| b.unwrap()).collect()
}

#[test]
fn a_sweep_compared_with_itself_finds_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    let d = swept(tmp.path(), 4000);
    let out = tmp.path().join("self");
    ok(compare(&d, &d, &out));
    assert_eq!(significant(&out), [false, false]);
    let doc = std::fs::read_to_string(out.join("COMPARE.md")).unwrap();
    assert!(doc.contains("**0 of 2 pairs differ significantly**"), "{doc}");
    assert!(doc.contains("They differ in: nothing"), "{doc}");
    assert!(out.join("difference.png").metadata().unwrap().len() > 1000);
}

#[test]
fn a_designed_difference_is_found_and_named() {
    let tmp = tempfile::tempdir().unwrap();
    let (short, long) = (swept(tmp.path(), 300), swept(tmp.path(), 4000));
    let out = tmp.path().join("trials");
    ok(compare(&short, &long, &out));
    let doc = std::fs::read_to_string(out.join("COMPARE.md")).unwrap();
    assert!(doc.contains("They differ in: run.trials (300 in A, 4000 in B)"), "{doc}");
    // At 300 trials no run binds; at 4000 most do at sigma 0.5 (paper-1d's setting).
    let t = read_parquet(&out.join("compare.parquet"));
    let a: Vec<f64> = t.column("a_success_rate").unwrap().f64().unwrap().iter().map(|x| x.unwrap()).collect();
    assert_eq!(a, [0.0, 0.0], "no run binds in 300 trials");
    assert!(significant(&out)[0], "sigma 0.5 binds at 4000 trials, significantly more:\n{doc}");
    // The printed summary is the document; `--out` refuses an existing folder, changing nothing.
    let printed = ok(crossanchor(["compare".as_ref(), short.as_os_str(), long.as_os_str()]));
    assert_eq!(String::from_utf8_lossy(&printed.stdout), doc);
    one_line_error(compare(&short, &long, &out), &["exists", "--out"]);
    assert_eq!(std::fs::read_to_string(out.join("COMPARE.md")).unwrap(), doc);
    let bad = crossanchor([
        "compare".as_ref(),
        short.as_os_str(),
        long.as_os_str(),
        "--select-a".as_ref(),
        "learner.adapt=anneal".as_ref(),
    ]);
    one_line_error(bad, &["--select-a", "learner.adapt"]);
}
