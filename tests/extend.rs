//! `crossanchor sweep SPEC --out DIR --extend` (issue 25): a folder grown into a larger grid
//! (more replicates; an axis with new values below, between and above its old ones) computes only
//! the missing runs and ends with the tables of a fresh sweep of the larger spec, byte for byte,
//! whole or in shards, from a finished or a partial folder; any other change is refused naming
//! its key, and leaves the folder as it was.

mod common;
use common::{crossanchor, ok, one_line_error, read_parquet};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Output;

const TABLES: [&str; 6] = ["runs", "points", "curves", "curve_summary", "snapshots", "bindings"];

/// slide1d 10x10 over `sigma` x eta [0.1, 0.3], `replicates` each, 1500 trials, snapshots of
/// replicate 0, 3 runs a chunk (so that old chunks straddle the larger grid's).
fn spec(replicates: u64, sigma: &str, trials: u64) -> String {
    format!(
        r#"name = "grow"
seed = 5
replicates = {replicates}

[body]
kind = "slide1d"
nt = 10
no = 10

[learner]
rule = "self-decay"
eta = 0.1
eta_t = 2.0
eta_o = 2.0
sigma = 0.5

[run]
trials = {trials}
curve_every = 100
snapshots = [0, 1000]
snapshot_replicates = 1
chunk_runs = 3

[grid]
"learner.sigma" = {sigma}
"learner.eta" = [0.1, 0.3]
"#
    )
}

const SMALL_SIGMA: &str = "[0.5, 1.0]";
/// Below, between and above the small grid's values.
const LARGE_SIGMA: &str = "[0.3, 0.5, 0.7, 1.0, 1.5]";

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

fn sweep(spec: &Path, out: &Path, extra: &[&str]) -> Output {
    let mut args: Vec<std::ffi::OsString> = vec!["sweep".into(), spec.into(), "--out".into(), out.into()];
    args.extend(extra.iter().map(|s| s.into()));
    crossanchor(args)
}

/// The runs `this call ran`, from a sweep's summary line.
fn runs_ran(out: &Output) -> u64 {
    let err = String::from_utf8_lossy(&out.stderr);
    let at = err.find("this call ran ").unwrap_or_else(|| panic!("no summary line in {err}"));
    err[at + 14..].split(' ').next().unwrap().parse().unwrap()
}

/// The two folders hold the same six tables: the same bytes (the same binary writes the same
/// metadata), hence the same columns, rows and values.
fn assert_same_tables(a: &Path, b: &Path) {
    for t in TABLES {
        let f = format!("{t}.parquet");
        let (x, y) = (read_parquet(&a.join(&f)), read_parquet(&b.join(&f)));
        assert!(x.equals_missing(&y), "{f} differs between {} and {}:\n{x}\n{y}", a.display(), b.display());
        assert!(std::fs::read(a.join(&f)).unwrap() == std::fs::read(b.join(&f)).unwrap(), "{f}: bytes differ");
    }
}

/// Every file under `dir` with its bytes.
fn snapshot(dir: &Path) -> BTreeMap<PathBuf, Vec<u8>> {
    let mut m = BTreeMap::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                m.insert(p.strip_prefix(dir).unwrap().to_path_buf(), std::fs::read(&p).unwrap());
            }
        }
    }
    m
}

/// A fresh sweep of the larger spec, to compare with.
fn fresh(tmp: &Path, large: &Path) -> PathBuf {
    let d = tmp.join("fresh");
    ok(sweep(large, &d, &["--quiet"]));
    d
}

#[test]
fn an_extended_sweep_equals_a_fresh_sweep_of_the_larger_spec() {
    let tmp = tempfile::tempdir().unwrap();
    let small = write(tmp.path(), "small.toml", &spec(2, SMALL_SIGMA, 1500));
    let large = write(tmp.path(), "large.toml", &spec(4, LARGE_SIGMA, 1500));
    let want = fresh(tmp.path(), &large);

    // More replicates and more axis values at both ends and between, in one step: 8 runs there,
    // 40 wanted, 32 computed.
    let dir = tmp.path().join("grown");
    ok(sweep(&small, &dir, &["--quiet"]));
    // Without --extend the larger spec is another sweep, and the refusal says how to grow it.
    one_line_error(
        sweep(&large, &dir, &["--resume", "--quiet"]),
        &["replicates (2 recorded, 4 given)", "add --extend"],
    );
    let out = ok(sweep(&large, &dir, &["--extend"]));
    assert_eq!(runs_ran(&out), 32, "only the missing runs are computed");
    assert_same_tables(&dir, &want);
    assert!(!dir.join("extend-from").exists(), "the earlier sweep is removed once merged");
    let m = std::fs::read_to_string(dir.join("manifest.toml")).unwrap();
    assert!(m.contains("replicates = 4"), "the manifest records the larger spec:\n{m}");
    // The folder now holds the larger sweep: done, and a resume from it changes nothing.
    ok(crossanchor(["sweep".as_ref(), "--resume".as_ref(), dir.as_os_str(), "--quiet".as_ref()]));
    assert_same_tables(&dir, &want);

    // Replicates alone, then the axis alone: two extensions in a row.
    let dir = tmp.path().join("steps");
    let middle = write(tmp.path(), "middle.toml", &spec(4, SMALL_SIGMA, 1500));
    ok(sweep(&small, &dir, &["--quiet"]));
    assert_eq!(runs_ran(&ok(sweep(&middle, &dir, &["--extend"]))), 8);
    assert_eq!(runs_ran(&ok(sweep(&large, &dir, &["--extend"]))), 24);
    assert_same_tables(&dir, &want);
}

#[test]
fn an_extension_runs_in_shards_and_from_a_partial_folder() {
    let tmp = tempfile::tempdir().unwrap();
    let small = write(tmp.path(), "small.toml", &spec(2, SMALL_SIGMA, 1500));
    let large = write(tmp.path(), "large.toml", &spec(4, LARGE_SIGMA, 1500));
    let want = fresh(tmp.path(), &large);

    // A finished folder extended by two shards, then merged.
    let dir = tmp.path().join("sharded");
    ok(sweep(&small, &dir, &["--quiet"]));
    ok(sweep(&large, &dir, &["--extend", "--shard", "0/2", "--quiet"]));
    ok(sweep(&large, &dir, &["--extend", "--shard", "1/2", "--quiet"]));
    ok(crossanchor(["merge".as_ref(), dir.as_os_str()]));
    assert_same_tables(&dir, &want);
    assert!(!dir.join("extend-from").exists());

    // A partial folder (one shard of two ran), extended: its finished chunks are carried, the
    // rest computed.
    let dir = tmp.path().join("partial");
    ok(sweep(&small, &dir, &["--shard", "0/2", "--quiet"]));
    ok(sweep(&large, &dir, &["--extend", "--quiet"]));
    assert_same_tables(&dir, &want);

    // An extension stopped halfway (one shard of two) is finished by `--resume DIR` alone.
    let dir = tmp.path().join("halfway");
    ok(sweep(&small, &dir, &["--quiet"]));
    ok(sweep(&large, &dir, &["--extend", "--shard", "1/2", "--quiet"]));
    assert!(dir.join("extend-from").exists(), "the earlier sweep is kept until the merge");
    ok(crossanchor(["sweep".as_ref(), "--resume".as_ref(), dir.as_os_str(), "--quiet".as_ref()]));
    assert_same_tables(&dir, &want);
}

#[test]
fn a_refused_extension_names_the_key_and_changes_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    let small = write(tmp.path(), "small.toml", &spec(2, SMALL_SIGMA, 1500));
    let dir = tmp.path().join("s");
    ok(sweep(&small, &dir, &["--quiet"]));
    let before = snapshot(&dir);
    let cases = [
        (spec(4, LARGE_SIGMA, 2000), vec!["run.trials", "1500 recorded", "2000 given", "--extend"]),
        (spec(4, "[0.5, 0.7]", 1500), vec!["grid.\"learner.sigma\"", "1 is not among the given values"]),
        (spec(1, SMALL_SIGMA, 1500), vec!["replicates", "fewer than the 2 recorded"]),
        (spec(2, SMALL_SIGMA, 1500).replace("eta_o = 2.0", "eta_o = 1.0"), vec!["learner.eta_o"]),
        (spec(2, SMALL_SIGMA, 1500).replace("seed = 5", "seed = 6"), vec!["seed"]),
    ];
    for (k, (text, needles)) in cases.iter().enumerate() {
        let s = write(tmp.path(), &format!("bad{k}.toml"), text);
        one_line_error(sweep(&s, &dir, &["--extend", "--quiet"]), needles);
        assert!(snapshot(&dir) == before, "a refused extension ({needles:?}) changed the folder");
    }
}

/// `crossanchor slurm SPEC --extend` writes the chunks the folder already has and submits only
/// the array tasks with chunks left; those tasks and the merge give the fresh sweep's tables.
#[test]
fn slurm_of_an_extension_submits_only_the_missing_chunks() {
    let tmp = tempfile::tempdir().unwrap();
    // Two runs a chunk and two replicates more: of each point's four runs, the first chunk is
    // the recorded runs and the second the new, so shard 0 of 2 has nothing left to compute.
    let two = |r, sigma| spec(r, sigma, 1500).replace("chunk_runs = 3", "chunk_runs = 2");
    let small = write(tmp.path(), "small.toml", &two(2, SMALL_SIGMA));
    let large = write(tmp.path(), "large.toml", &two(4, SMALL_SIGMA));
    let want = fresh(tmp.path(), &large);
    let dir = tmp.path().join("cluster");
    ok(sweep(&small, &dir, &["--quiet"]));
    let out = ok(crossanchor([
        "slurm".as_ref(),
        large.as_os_str(),
        "--tasks".as_ref(),
        "2".as_ref(),
        "--out".as_ref(),
        dir.as_os_str(),
        "--extend".as_ref(),
    ]));
    let printed = String::from_utf8_lossy(&out.stdout);
    assert!(printed.contains("sbatch --parsable --array=1 "), "only task 1 is submitted: {printed}");
    let submit = std::fs::read_to_string(dir.join("submit.sh")).unwrap();
    assert!(submit.contains("--array=1 "), "submit.sh submits only task 1:\n{submit}");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("4 chunks carried from the earlier sweep, 4 of 8 left to run"), "{err}");
    // The array task of shard 1 as its script runs it, then the merge job.
    let spec_copy = std::fs::read_dir(&dir)
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .find(|p| p.extension().is_some_and(|x| x == "toml") && p.file_name().unwrap() != "manifest.toml")
        .expect("the job's copy of the spec");
    ok(sweep(&spec_copy, &dir, &["--resume", "--shard", "1/2", "--quiet"]));
    ok(crossanchor(["merge".as_ref(), dir.as_os_str()]));
    assert_same_tables(&dir, &want);
}

/// Kills the process group of `child` (it leads its own group) and reaps it.
fn kill(child: &mut std::process::Child) {
    // SAFETY: kill(2) takes plain integers and touches no memory of ours; the child leads its own
    // process group (process_group(0)), so -pid signals that group and nothing else.
    unsafe { libc::kill(-(child.id() as i32), libc::SIGKILL) };
    let _ = child.wait();
}

/// An extension killed at any moment (while the folder is taken over, or between chunks) leaves a
/// folder that the same `--extend` command finishes, and, once the larger spec is recorded,
/// `sweep --resume DIR` alone; either way with the fresh sweep's tables.
#[test]
fn a_killed_extension_is_finished_by_resuming() {
    use std::os::unix::process::CommandExt;
    let tmp = tempfile::tempdir().unwrap();
    let small = write(tmp.path(), "small.toml", &spec(2, SMALL_SIGMA, 20000));
    let large = write(tmp.path(), "large.toml", &spec(4, LARGE_SIGMA, 20000));
    let want = fresh(tmp.path(), &large);
    for (k, delay_us) in [0u64, 300, 1000, 3000, 10_000, u64::MAX].into_iter().enumerate() {
        let dir = tmp.path().join(format!("killed-{k}"));
        ok(sweep(&small, &dir, &["--quiet"]));
        let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_crossanchor"))
            .args(["sweep".as_ref(), large.as_os_str(), "--out".as_ref(), dir.as_os_str()])
            .args(["--extend", "--quiet", "--threads", "1"])
            .process_group(0)
            .stderr(std::process::Stdio::null())
            .spawn()
            .unwrap();
        if delay_us == u64::MAX {
            // Between chunks of the larger sweep: its manifest written and a new chunk in place.
            let start = std::time::Instant::now();
            let grown =
                || std::fs::read_to_string(dir.join("manifest.toml")).is_ok_and(|m| m.contains("replicates = 4"));
            while !(grown() && dir.join("parts").read_dir().is_ok_and(|mut r| r.next().is_some())) {
                assert!(start.elapsed() < std::time::Duration::from_secs(60), "no chunk of the extension appeared");
                std::thread::sleep(std::time::Duration::from_millis(1));
            }
        } else {
            std::thread::sleep(std::time::Duration::from_micros(delay_us));
        }
        kill(&mut child);
        let recorded = std::fs::read_to_string(dir.join("manifest.toml")).unwrap_or_default();
        if recorded.contains("replicates = 4") {
            ok(crossanchor(["sweep".as_ref(), "--resume".as_ref(), dir.as_os_str(), "--quiet".as_ref()]));
        } else {
            ok(sweep(&large, &dir, &["--extend", "--quiet"]));
        }
        assert_same_tables(&dir, &want);
        assert!(!dir.join("extend-from").exists(), "killed-{k}: extend-from/ left after the merge");
    }
}
