//! Two promises at the edges of the engine. The merge reads what is on disk, and a damaged
//! folder (a manifest with a short hash, a part without its seed column, a file that is not
//! Parquet) gives a one-line error naming the file, never a panic. And `crossanchor learn` is a
//! plain replay of the log: its weights and its curve are those of stepping a learner through
//! the logged events one by one.

mod common;
use common::{crossanchor, ok, one_line_error, read_parquet};
use crossanchor::body::Truth;
use crossanchor::learner::{Learner, LearnerParams, NoOcclusion};
use crossanchor::metrics::{Matching, Thresholds};
use polars::prelude::*;
use std::path::{Path, PathBuf};
use std::process::Output;

const SPEC: &str = r#"name = "hostile"
seed = 5
replicates = 2

[body]
kind = "slide1d"

[run]
trials = 500
curve_every = 100
chunk_runs = 2

[grid]
"learner.sigma" = [0.5, 1.0]
"#;

/// A finished sweep of 4 runs in 2 chunks, in `tmp/s`.
fn finished_sweep(tmp: &Path) -> (PathBuf, PathBuf) {
    let spec = tmp.join("spec.toml");
    std::fs::write(&spec, SPEC).unwrap();
    let dir = tmp.join("s");
    ok(crossanchor(["sweep".as_ref(), spec.as_os_str(), "--out".as_ref(), dir.as_os_str(), "--quiet".as_ref()]));
    (spec, dir)
}

fn merge(dir: &Path) -> Output {
    crossanchor(["merge".as_ref(), dir.as_os_str()])
}

/// Sets the manifest's spec hash, and seals the manifest again (its first line is the SHA-256
/// of the rest), as if the engine had written it so.
fn set_manifest_hash(dir: &Path, hash: &str) {
    use sha2::Digest;
    let path = dir.join("manifest.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    let body = text.split_once('\n').unwrap().1;
    let line = body.lines().find(|l| l.starts_with("spec_hash = ")).unwrap().to_string();
    let body = body.replace(&line, &format!("spec_hash = \"{hash}\""));
    let sum: String = sha2::Sha256::digest(body.as_bytes()).iter().map(|b| format!("{b:02x}")).collect();
    std::fs::write(&path, format!("# sha256 {sum}\n{body}")).unwrap();
}

/// A manifest whose spec hash is shorter than the 12 characters messages quote, or has a
/// multi-byte character where they cut it: the merge and a new sweep into the folder name the
/// file and the hash.
#[test]
fn a_short_or_odd_manifest_hash_is_an_error_not_a_panic() {
    let tmp = tempfile::tempdir().unwrap();
    let (spec, dir) = finished_sweep(tmp.path());
    for hash in ["abc", "abcdefghijk\u{2713}xyz"] {
        set_manifest_hash(&dir, hash);
        // Every chunk now belongs to another spec than the manifest's.
        one_line_error(merge(&dir), &["parts/c00000", "belongs to another spec", &hash[..3]]);
        // A sweep into the folder sees another sweep there.
        let out =
            crossanchor(["sweep".as_ref(), spec.as_os_str(), "--out".as_ref(), dir.as_os_str(), "--quiet".as_ref()]);
        one_line_error(out, &["s:", "holds another sweep", &hash[..3]]);
    }
}

fn write_parquet(path: &Path, mut df: DataFrame) {
    ParquetWriter::new(std::fs::File::create(path).unwrap()).finish(&mut df).unwrap();
}

/// A runs part rewritten without its `seed` column, first or later in the merge, and a part that
/// is not Parquet at all: each error names the part's file.
#[test]
fn a_damaged_part_is_named_in_a_one_line_error() {
    let tmp = tempfile::tempdir().unwrap();
    let (_, dir) = finished_sweep(tmp.path());
    let part = |c: u32, t: &str| dir.join("parts").join(format!("c{c:06}")).join(format!("{t}.parquet"));
    for c in [0, 1] {
        let path = part(c, "runs");
        let original = std::fs::read(&path).unwrap();
        write_parquet(&path, read_parquet(&path).drop("seed").unwrap());
        let line = one_line_error(merge(&dir), &[&format!("c{c:06}"), "runs.parquet"]);
        // The seal's checksum finds the change before the missing column is read.
        assert!(line.contains("checksum mismatch"), "{line}");
        std::fs::write(&path, original).unwrap();
    }
    // Not Parquet: a truncated curves part, and one of garbage.
    let path = part(1, "curves");
    let bytes = std::fs::read(&path).unwrap();
    std::fs::write(&path, &bytes[..bytes.len() / 2]).unwrap();
    one_line_error(merge(&dir), &["c000001", "curves.parquet"]);
    std::fs::write(&path, b"PAR1 not a table PAR1").unwrap();
    one_line_error(merge(&dir), &["c000001", "curves.parquet"]);
    // Put back, the folder merges again.
    std::fs::write(&path, bytes).unwrap();
    ok(merge(&dir));
}

/// A log with touches with and without occlusion, repeated and skipped trial numbers.
fn log(nt: usize, no: usize, rows: usize, seed: u64) -> Vec<(u64, usize, Option<usize>)> {
    let mut x = seed;
    let mut next = |n: u64| {
        x = x.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (x >> 33) % n
    };
    let mut trial = 0;
    (0..rows)
        .map(|_| {
            trial += next(3);
            let i = next(nt as u64) as usize;
            // Mostly near the diagonal, so that weights grow and compete.
            let o = (next(5) > 0).then(|| (i * no / nt + next(2) as usize).min(no - 1));
            (trial, i, o)
        })
        .collect()
}

fn write_log(path: &Path, rows: &[(u64, usize, Option<usize>)]) {
    let mut s = String::from("trial,t_node,o_node\n");
    for (t, i, o) in rows {
        s += &format!("{t},{i},{}\n", o.map(|o| o.to_string()).unwrap_or_default());
    }
    std::fs::write(path, s).unwrap();
}

fn weights(text: &str) -> Vec<(usize, usize, f64)> {
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some("i,j,w"));
    lines
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            (f[0].parse().unwrap(), f[1].parse().unwrap(), f[2].parse().unwrap())
        })
        .collect()
}

/// `learn`'s weights are bit for bit those of a learner stepped through the log's events (and
/// decayed on touches without occlusion under `--no-occlusion decay`), and its curve is the
/// matching error after each row, labelled with the row's trial.
#[test]
fn learn_equals_a_plain_replay_of_the_log() {
    let tmp = tempfile::tempdir().unwrap();
    let (nt, no) = (8, 6);
    let rows = log(nt, no, 400, 11);
    let events = tmp.path().join("log.csv");
    write_log(&events, &rows);
    let truth_path = tmp.path().join("truth.csv");
    let pairs: Vec<(usize, usize)> = (0..nt).map(|i| (i, i * no / nt)).collect();
    let mut t = String::from("t_node,o_node\n");
    pairs.iter().for_each(|(i, j)| t += &format!("{i},{j}\n"));
    std::fs::write(&truth_path, t).unwrap();
    let truth = Truth::from_pairs(nt, no, pairs);
    for (k, decay) in [false, true].into_iter().enumerate() {
        let params = LearnerParams {
            eta: 0.2,
            eta_t: 2.0,
            eta_o: 2.0,
            sigma_t: 0.5,
            sigma_o: 0.5,
            no_occlusion: if decay { NoOcclusion::Decay } else { NoOcclusion::Skip },
            ..Default::default()
        };
        let mut l = Learner::new(nt, no, params);
        let mut curve = Vec::new();
        for &(trial, i, o) in &rows {
            match o {
                Some(j) => l.step(i, j),
                None if decay => l.decay(i),
                None => {}
            }
            curve.push((trial, Matching::new(truth.clone(), Thresholds::default(), &l).count_all(&l)));
        }
        let flags = ["--nt", "8", "--no", "6", "--eta", "0.2", "--eta-t", "2", "--eta-o", "2", "--sigma", "0.5"];
        let occlusion = if decay { "decay" } else { "skip" };
        let learn = |extra: &[&std::ffi::OsStr]| {
            let mut args: Vec<std::ffi::OsString> = vec!["learn".into(), "--events".into(), events.clone().into()];
            args.extend(flags.iter().map(|&f| f.into()));
            args.extend(["--no-occlusion".into(), occlusion.into()]);
            args.extend(extra.iter().map(|&e| e.to_owned()));
            ok(crossanchor(args))
        };
        let printed = weights(&String::from_utf8(learn(&[]).stdout).unwrap());
        let want: Vec<(usize, usize, f64)> =
            (0..nt).flat_map(|i| (0..no).map(move |j| (i, j))).map(|(i, j)| (i, j, l.weight(i, j))).collect();
        assert_eq!(printed, want, "no_occlusion = {occlusion}: learn's weights differ from the replay");
        assert!(want.iter().filter(|w| w.2 > 0.0).count() > nt, "the log should move many weights");
        // With a truth, the same weights and one curve point per row.
        let out = tmp.path().join(format!("out{k}"));
        learn(&["--truth".as_ref(), truth_path.as_os_str(), "--out".as_ref(), out.as_os_str()]);
        let w = weights(&std::fs::read_to_string(out.join("weights.csv")).unwrap());
        assert_eq!(w, want, "no_occlusion = {occlusion}: weights with --truth");
        let text = std::fs::read_to_string(out.join("curve.csv")).unwrap();
        let got: Vec<(u64, u64)> = text
            .lines()
            .skip(1)
            .map(|l| {
                let (t, e) = l.split_once(',').unwrap();
                (t.parse().unwrap(), e.parse().unwrap())
            })
            .collect();
        assert_eq!(got, curve, "no_occlusion = {occlusion}: learn's curve differs from the replay's errors");
    }
}

/// `run --out` writes the run's trials as a `learn` log and the command that replays it:
/// run as written (the binary for `crossanchor`), `learn` gives the run's final weights byte for
/// byte, with fixed widths, annealed widths, topographic widths on arm2d, decay (drawn trial by
/// trial), and a run of a sweep spec's point; the run prints the same as without `--out`.
#[test]
fn run_out_writes_a_log_that_learn_replays_bit_for_bit() {
    let tmp = tempfile::tempdir().unwrap();
    let spec = tmp.path().join("s.toml");
    std::fs::write(&spec, SPEC).unwrap();
    let cases: [&[&str]; 5] = [
        &["--trials", "2500", "--seed", "3"],
        &["--trials", "2500", "--seed", "4", "--adapt", "anneal", "--sigma", "2.0"],
        &["--body", "arm2d", "--nt", "16", "--no", "16", "--trials", "3000", "--adapt", "topographic"],
        &["--trials", "2000", "--no-occlusion", "decay", "--rule", "hebbian"],
        &["--spec", spec.to_str().unwrap(), "--point", "1", "--replicate", "1"],
    ];
    for (k, args) in cases.iter().enumerate() {
        let dir = tmp.path().join(format!("run-{k}"));
        let plain = ok(crossanchor(["run"].iter().chain(args.iter())));
        let with_out =
            ok(crossanchor(["run"].iter().chain(args.iter()).copied().chain(["--out", dir.to_str().unwrap()])));
        assert_eq!(plain.stdout, with_out.stdout, "{args:?}: --out changed the run");
        let script = std::fs::read_to_string(dir.join("replay.sh")).unwrap();
        let cmd = script.lines().last().unwrap();
        let mut argv: Vec<&str> = cmd.split_whitespace().collect();
        assert_eq!((argv[0], argv.pop()), ("crossanchor", Some("\"$@\"")), "{script}");
        let replay = tmp.path().join(format!("replay-{k}"));
        ok(crossanchor(argv[1..].iter().copied().chain(["--out", replay.to_str().unwrap()])));
        let (a, b) = (dir.join("weights.csv"), replay.join("weights.csv"));
        assert_eq!(std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap(), "{args:?}: the replay's weights differ");
        let events = std::fs::read_to_string(dir.join("events.csv")).unwrap();
        assert!(events.starts_with("trial,t_node,o_node\n1,"), "{args:?}");
        assert!(
            std::fs::read_to_string(dir.join("curve.csv")).unwrap().starts_with("trial,errors,sigma_t,sigma_o\n0,")
        );
    }
    // A folder that is not empty is refused before the run, and keeps what it holds.
    let dir = tmp.path().join("run-0");
    let before = std::fs::read(dir.join("weights.csv")).unwrap();
    let out = crossanchor(["run", "--trials", "100", "--out", dir.to_str().unwrap()]);
    one_line_error(out, &[dir.to_str().unwrap(), "not empty"]);
    assert_eq!(std::fs::read(dir.join("weights.csv")).unwrap(), before);
}
