//! The Slurm script generator: array sizing, the shards each array task runs (by running the
//! generated script under bash with a stand-in binary), the rerun hint of `merge`, and the
//! `crossanchor slurm` command's folder rules. The real cluster test is tests/slurm/run.sh.

use crossanchor::slurm::{self, Job, JobOptions};
use std::path::{Path, PathBuf};
use std::process::Command;

fn job(tasks: u64, max_array_size: Option<u64>) -> Job {
    let o = JobOptions { tasks, max_array_size, max_parallel: Some(3), cpus_per_task: Some(2), ..Default::default() };
    Job::new("smoke", Path::new("/opt/crossanchor"), Path::new("/scratch/sweep"), &o).unwrap()
}

#[test]
fn array_is_capped_by_the_site_limit() {
    let j = job(4, None);
    assert_eq!((j.shards, j.array), (4, 4));
    let s = j.sweep_script();
    assert!(s.contains("#SBATCH --array=0-3%3\n"), "{s}");
    assert!(s.contains("#SBATCH --output=/scratch/sweep/logs/%A_%a.out\n"));
    assert!(s.contains("#SBATCH --cpus-per-task=2\n"));
    assert!(s.contains("export SLURM_ARRAY_TASK_COUNT=4\n"), "a task resubmitted alone must still see 4 shards");
    assert!(
        s.contains("exec /opt/crossanchor sweep /scratch/sweep/spec.toml --out /scratch/sweep --resume --shard auto\n"),
        "{s}"
    );
    assert_eq!(slurm::parse_marker(&s), Some((4, 4)));

    // MaxArraySize 4 means indices 0..=3.
    let j = job(10, Some(4));
    assert_eq!((j.shards, j.array), (10, 4));
    assert!(j.sweep_script().contains("#SBATCH --array=0-3%3\n"));
    assert_eq!(slurm::parse_marker(&j.sweep_script()), Some((10, 4)));
    assert_eq!(j.shards_of(1), vec![1, 5, 9]);
    assert_eq!(j.shards_of(3), vec![3, 7]);
    assert_eq!(j.task_of(9), 1);
}

#[test]
fn every_shard_is_run_by_exactly_one_task() {
    for (n, m) in [(1, 1001), (4, 1001), (10, 4), (7, 7), (7, 6), (64, 10), (3, 1)] {
        let j = job(n, Some(m));
        assert!(j.array <= m && j.array <= n);
        let mut seen: Vec<u64> = (0..j.array).flat_map(|t| j.shards_of(t)).collect();
        seen.sort_unstable();
        assert_eq!(seen, (0..n).collect::<Vec<_>>(), "N={n} M={m}");
        assert!((0..n).all(|k| j.shards_of(j.task_of(k)).contains(&k)));
    }
}

#[test]
fn options_are_checked() {
    let bad =
        |o: JobOptions, dir: &str| Job::new("s", Path::new("/bin/x"), Path::new(dir), &o).unwrap_err().to_string();
    let ok = JobOptions { tasks: 2, ..Default::default() };
    assert!(bad(JobOptions { tasks: 0, ..ok.clone() }, "/d").contains("--tasks"));
    assert!(bad(JobOptions { max_parallel: Some(0), ..ok.clone() }, "/d").contains("--max-parallel"));
    assert!(bad(JobOptions { max_array_size: Some(0), ..ok.clone() }, "/d").contains("--max-array-size"));
    assert!(bad(JobOptions { cpus_per_task: Some(0), ..ok.clone() }, "/d").contains("--cpus-per-task"));
    assert!(bad(JobOptions { time: Some("1:00 x".into()), ..ok.clone() }, "/d").contains("--time"));
    assert!(bad(ok.clone(), "relative").contains("absolute"));
    assert!(bad(ok.clone(), "/my sweep").contains("--out"));
    assert!(bad(ok.clone(), "/a%b").contains("--out"));
}

/// Runs a generated array script as Slurm would, with a stand-in binary that records its
/// arguments, and returns them.
fn run_task(script: &str, env: &[(&str, &str)], tmp: &Path) -> (bool, String) {
    let log = tmp.join("args.log");
    let _ = std::fs::remove_file(&log);
    let fake = tmp.join("crossanchor");
    std::fs::write(
        &fake,
        format!(
            "#!/bin/sh\necho \"$* threads=${{SLURM_CPUS_PER_TASK:-}} count=$SLURM_ARRAY_TASK_COUNT\" >> {}\n",
            log.display()
        ),
    )
    .unwrap();
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(&fake, std::fs::Permissions::from_mode(0o755)).unwrap();
    }
    let script = script.replace("/opt/crossanchor", &fake.to_string_lossy());
    let path = tmp.join("sweep.sbatch");
    std::fs::write(&path, script).unwrap();
    let mut c = Command::new("bash");
    c.arg(&path);
    for (k, _) in std::env::vars().filter(|(k, _)| k.starts_with("SLURM_")) {
        c.env_remove(k);
    }
    c.envs(env.iter().copied());
    let ok = c.status().unwrap().success();
    (ok, std::fs::read_to_string(&log).unwrap_or_default())
}

#[test]
fn generated_script_runs_each_tasks_shards() {
    let tmp = tempfile::tempdir().unwrap();
    // 10 shards in 4 tasks: task 1 runs 1, 5 and 9, with explicit K/N.
    let j = job(10, Some(4));
    let (ok, log) = run_task(
        &j.sweep_script(),
        &[("SLURM_ARRAY_TASK_ID", "1"), ("SLURM_ARRAY_TASK_COUNT", "4"), ("SLURM_CPUS_PER_TASK", "2")],
        tmp.path(),
    );
    assert!(ok);
    let shards: Vec<&str> =
        log.lines().map(|l| l.split("--shard ").nth(1).unwrap().split(' ').next().unwrap()).collect();
    assert_eq!(shards, ["1/10", "5/10", "9/10"], "{log}");
    assert!(log.lines().all(|l| l.contains("--threads 2") && l.contains("--resume")), "{log}");
    // Resubmitted alone (`sbatch --array=3`): Slurm says count 1, the task still runs 3 and 7.
    let (ok, log) =
        run_task(&j.sweep_script(), &[("SLURM_ARRAY_TASK_ID", "3"), ("SLURM_ARRAY_TASK_COUNT", "1")], tmp.path());
    assert!(ok);
    assert_eq!(log.lines().count(), 2);
    assert!(log.contains("--shard 3/10 --threads 2") && log.contains("--shard 7/10"), "{log}");
    // An index outside the array is refused, not mapped onto other tasks' shards.
    let (ok, log) =
        run_task(&j.sweep_script(), &[("SLURM_ARRAY_TASK_ID", "4"), ("SLURM_ARRAY_TASK_COUNT", "1")], tmp.path());
    assert!(!ok && log.is_empty());
    // Outside Slurm the script refuses to run.
    let (ok, _) = run_task(&j.sweep_script(), &[], tmp.path());
    assert!(!ok);

    // One task per shard: `--shard auto` with the sweep's own shard count, also alone.
    let j = job(4, None);
    let (ok, log) = run_task(
        &j.sweep_script(),
        &[("SLURM_ARRAY_TASK_ID", "2"), ("SLURM_ARRAY_TASK_COUNT", "1"), ("SLURM_CPUS_PER_TASK", "2")],
        tmp.path(),
    );
    assert!(ok);
    assert!(log.contains("--shard auto threads=2 count=4"), "{log}");
}

#[test]
fn merge_hint_names_array_tasks() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    assert_eq!(slurm::rerun_hint(d, 4, &[2]), None, "no script, no hint");
    let o = JobOptions { tasks: 10, max_array_size: Some(4), ..Default::default() };
    let j = Job::new("s", Path::new("/bin/x"), d, &o).unwrap();
    std::fs::write(j.sweep_script_path(), j.sweep_script()).unwrap();
    let script = j.sweep_script_path().display().to_string();
    assert_eq!(slurm::rerun_hint(d, 10, &[5, 9, 2]), Some(format!("sbatch --array=1,2 {script}")));
    assert_eq!(slurm::rerun_hint(d, 4, &[2]), None, "the script is for another split");
    // A hand-written script without the marker: one task per shard.
    std::fs::write(j.sweep_script_path(), "#!/bin/bash\n#SBATCH --array=0-3\n").unwrap();
    assert_eq!(slurm::rerun_hint(d, 4, &[3, 1]), Some(format!("sbatch --array=1,3 {script}")));
}

fn spec() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("sweeps/smoke.toml")
}

fn crossanchor(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_crossanchor")).args(args).output().unwrap()
}

#[test]
fn slurm_command_prepares_the_folder() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("sweep");
    let o = out.to_str().unwrap();
    let spec = spec();
    let r = crossanchor(&[
        "slurm",
        spec.to_str().unwrap(),
        "--tasks",
        "3",
        "--out",
        o,
        "--set",
        "replicates=2",
        "--partition",
        "short",
        "--time",
        "10",
    ]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let printed = String::from_utf8(r.stdout).unwrap();
    assert!(
        printed.contains(&format!("sbatch --parsable {o}/sweep.sbatch")) && printed.contains("--dependency=afterok:"),
        "{printed}"
    );
    for f in ["sweep.sbatch", "merge.sbatch", "submit.sh", "spec.toml", "manifest.toml", "shards/of-3"] {
        assert!(out.join(f).exists(), "{f}");
    }
    assert!(out.join("logs").is_dir() && out.join("parts").is_dir());
    let script = std::fs::read_to_string(out.join("sweep.sbatch")).unwrap();
    assert!(script.contains("#SBATCH --partition=short\n") && script.contains("#SBATCH --time=10\n"));
    assert!(
        script.contains(&format!(
            "{} sweep {o}/spec.toml --out {o}",
            std::fs::canonicalize(env!("CARGO_BIN_EXE_crossanchor")).unwrap().display()
        )),
        "{script}"
    );
    let merge = std::fs::read_to_string(out.join("merge.sbatch")).unwrap();
    assert!(merge.contains(&format!("merge {o}\n")));
    // The copy is the effective spec: the same sweep as the original with the override.
    let want = crossanchor::spec::load(&spec, &["replicates=2".into()], crossanchor::spec::DEFAULT_MAX_RUNS).unwrap();
    let copy = crossanchor::spec::load(&out.join("spec.toml"), &[], crossanchor::spec::DEFAULT_MAX_RUNS).unwrap();
    assert_eq!((copy.hash, copy.replicates), (want.hash, 2));
    // Generating again for the same sweep is fine (new scripts); another sweep is refused.
    assert!(
        crossanchor(&["slurm", spec.to_str().unwrap(), "--tasks", "2", "--out", o, "--set", "replicates=2"])
            .status
            .success()
    );
    let r = crossanchor(&["slurm", spec.to_str().unwrap(), "--tasks", "2", "--out", o]);
    assert!(!r.status.success());
    assert!(String::from_utf8_lossy(&r.stderr).contains("holds another sweep"));
    // So is a folder with other files, and a bad spec before anything is written.
    let other = tmp.path().join("other");
    std::fs::create_dir(&other).unwrap();
    std::fs::write(other.join("notes.txt"), "x").unwrap();
    let r = crossanchor(&["slurm", spec.to_str().unwrap(), "--tasks", "2", "--out", other.to_str().unwrap()]);
    assert!(!r.status.success() && String::from_utf8_lossy(&r.stderr).contains("not empty"));
    let fresh = tmp.path().join("fresh");
    let r = crossanchor(&[
        "slurm",
        spec.to_str().unwrap(),
        "--tasks",
        "2",
        "--out",
        fresh.to_str().unwrap(),
        "--set",
        "replicates=0",
    ]);
    assert!(!r.status.success() && !fresh.exists());
}

#[test]
fn merge_lists_missing_shards_with_the_array_task() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("sweep");
    let o = out.to_str().unwrap();
    let spec = spec();
    assert!(
        crossanchor(&["slurm", spec.to_str().unwrap(), "--tasks", "6", "--max-array-size", "4", "--out", o])
            .status
            .success()
    );
    // Nothing ran yet: every shard is missing, and the hint names the 4 array tasks.
    let r = crossanchor(&["merge", o]);
    assert!(!r.status.success());
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(
        err.contains("missing shards 0,1,2,3,4,5 of 6")
            && err.contains(&format!("sbatch --array=0,1,2,3 {o}/sweep.sbatch")),
        "{err}"
    );
    // Every shard but 5 done (as array task 1 would, after failing on its second shard).
    for k in 0..5 {
        let r = crossanchor(&[
            "sweep",
            &format!("{o}/spec.toml"),
            "--out",
            o,
            "--resume",
            "--shard",
            &format!("{k}/6"),
            "--threads",
            "1",
            "--quiet",
        ]);
        assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    }
    let err = String::from_utf8_lossy(&crossanchor(&["merge", o]).stderr).into_owned();
    assert!(
        err.contains("missing shards 5 of 6") && err.contains(&format!("sbatch --array=1 {o}/sweep.sbatch")),
        "{err}"
    );
}

// --- the job chain of a map -------------------------------------------------------------------

fn chmod_x(p: &Path) {
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(p, std::fs::Permissions::from_mode(0o755)).unwrap();
}

/// A map job in `dir` whose binary is a stand-in at `dir/bin/crossanchor`.
fn map_job(dir: &Path, tasks: u64) -> Job {
    let o = JobOptions { tasks, max_parallel: Some(3), ..Default::default() };
    Job::new("smoke-map", &dir.join("bin/crossanchor"), dir, &o).unwrap()
}

/// Stand-ins for crossanchor (`map plan` prints `$PLAN_OUT` and exits `$PLAN_RC`; every call is
/// logged), sbatch (logs its arguments, prints job ids 100, 101, ..., and writes `$MARK_TEXT` into
/// the file `$MARK` when set, as the chain's last job would) and squeue (prints
/// `$SQUEUE_STATE`), in `dir/bin`.
fn stand_ins(dir: &Path) {
    let bin = dir.join("bin");
    std::fs::create_dir_all(&bin).unwrap();
    let log = dir.join("calls.log");
    let scripts = [
        (
            "crossanchor",
            format!(
                "#!/bin/bash\necho \"crossanchor $*\" >> {l}\nif [ \"$1 $2\" = \"map plan\" ]; then echo \"$PLAN_OUT\"; [ -z \"${{PLAN_ERR:-}}\" ] || echo \"$PLAN_ERR\" >&2; exit \"${{PLAN_RC:-0}}\"; fi\n",
                l = log.display()
            ),
        ),
        (
            "sbatch",
            format!(
                "#!/bin/bash\necho \"sbatch $*\" >> {l}\nn=$(grep -c '^sbatch' {l})\n[ -z \"${{MARK:-}}\" ] || echo \"$MARK_TEXT\" > \"$MARK\"\necho $((99 + n))\n",
                l = log.display()
            ),
        ),
        ("squeue", "#!/bin/bash\necho \"${SQUEUE_STATE:-}\"\n".to_string()),
    ];
    for (name, text) in scripts {
        std::fs::write(bin.join(name), text).unwrap();
        chmod_x(&bin.join(name));
    }
}

/// Runs a generated script with the stand-ins first on PATH; its success, stderr and the calls.
fn run_chain(script: &Path, args: &[&str], env: &[(&str, &str)], dir: &Path) -> (bool, String, String) {
    let _ = std::fs::remove_file(dir.join("calls.log"));
    // A wait that never ends fails the test instead of hanging it.
    let mut c = Command::new("timeout");
    c.args(["30", "bash"]).arg(script).args(args);
    for (k, _) in std::env::vars().filter(|(k, _)| k.starts_with("SLURM_")) {
        c.env_remove(k);
    }
    let path = format!("{}:{}", dir.join("bin").display(), std::env::var("PATH").unwrap_or_default());
    c.env("PATH", path).envs(env.iter().copied());
    let out = c.output().unwrap();
    let calls = std::fs::read_to_string(dir.join("calls.log")).unwrap_or_default();
    (out.status.success(), String::from_utf8_lossy(&out.stderr).into_owned(), calls)
}

fn write_script(path: PathBuf, text: &str) -> PathBuf {
    std::fs::write(&path, text).unwrap();
    chmod_x(&path);
    path
}

#[test]
fn round_script_runs_the_rounds_shards() {
    let tmp = tempfile::tempdir().unwrap();
    let j = map_job(Path::new("/scratch/map"), 4);
    let s = j.round_script();
    assert!(s.contains("#SBATCH --array=0-3%3\n") && s.contains("export SLURM_ARRAY_TASK_COUNT=4\n"), "{s}");
    assert!(
        s.contains("exec /scratch/map/bin/crossanchor map run /scratch/map --round \"$round\" --resume --shard auto\n"),
        "{s}"
    );
    let s = s.replace("/scratch/map/bin/crossanchor", "/opt/crossanchor");
    let (ok, log) = run_task(
        &s.replace("set -euo pipefail\n", "set -euo pipefail\nset -- 3\n"),
        &[("SLURM_ARRAY_TASK_ID", "1"), ("SLURM_ARRAY_TASK_COUNT", "2")],
        tmp.path(),
    );
    assert!(ok);
    assert!(log.contains("map run /scratch/map --round 3 --resume --shard auto threads= count=4"), "{log}");
    // Without its round argument it refuses to run.
    let (ok, log) = run_task(&s, &[("SLURM_ARRAY_TASK_ID", "1"), ("SLURM_ARRAY_TASK_COUNT", "2")], tmp.path());
    assert!(!ok && log.is_empty());
    // More shards than array tasks: explicit K/N per shard, as a sweep's.
    let o = JobOptions { tasks: 5, max_array_size: Some(2), ..Default::default() };
    let j = Job::new("m", Path::new("/opt/crossanchor"), Path::new("/scratch/map"), &o).unwrap();
    let s = j.round_script().replace("set -euo pipefail\n", "set -euo pipefail\nset -- 0\n");
    let (ok, log) = run_task(&s, &[("SLURM_ARRAY_TASK_ID", "0"), ("SLURM_ARRAY_TASK_COUNT", "2")], tmp.path());
    assert!(ok);
    let shards: Vec<&str> =
        log.lines().map(|l| l.split("--shard ").nth(1).unwrap().split(' ').next().unwrap()).collect();
    assert_eq!(shards, ["0/5", "2/5", "4/5"], "{log}");
}

#[test]
fn plan_job_submits_the_next_round_or_ends_the_chain() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    stand_ins(d);
    let j = map_job(d, 4);
    let plan = write_script(j.plan_script_path(), &j.plan_script());
    std::fs::create_dir_all(d.join("rounds/002")).unwrap();
    std::fs::write(d.join("rounds/002/manifest.toml"), "[plan]\nruns = 20\nchunk_runs = 8\nchunks = 3\n").unwrap();
    std::fs::write(d.join("sbatch.args"), "--account=lab\n").unwrap();
    // After round 1: round 2 has 3 chunks, so a 3-task array, and this job again after it.
    let (ok, err, calls) = run_chain(&plan, &["1"], &[("PLAN_OUT", "round 2: 5 points, 20 runs")], d);
    assert!(ok, "{err}");
    let dir = d.display();
    let lines: Vec<&str> = calls.lines().collect();
    assert_eq!(lines[0], format!("crossanchor map plan {dir}"));
    assert_eq!(
        lines[1],
        format!(
            "sbatch --parsable --account=lab --array=0-2%3 --job-name=crossanchor-smoke-map-round-002 --output={dir}/logs/round-002_%A_%a.out {dir}/round.sbatch 2"
        )
    );
    assert_eq!(lines[2], format!("sbatch --parsable --account=lab --dependency=afterany:100 {dir}/plan.sbatch 2"));
    let jobs = std::fs::read_to_string(d.join(slurm::CHAIN_JOBS)).unwrap();
    assert_eq!(jobs, "round 2: array 100 (3 tasks), plan 101\n");
    // The same round again after its array: it finished no chunk, so the chain stops.
    let (ok, _, calls) = run_chain(&plan, &["2"], &[("PLAN_OUT", "round 2: 5 points, 20 runs")], d);
    assert!(!ok && !calls.contains("sbatch"));
    assert!(
        std::fs::read_to_string(d.join(slurm::CHAIN_FAILED)).unwrap().contains("round 2's array finished no chunk")
    );
    // `map plan` fails (a round with missing chunks): the chain stops and says how to go on.
    let env = [("PLAN_OUT", ""), ("PLAN_RC", "1"), ("PLAN_ERR", "error: round 2 is not finished")];
    let (ok, _, calls) = run_chain(&plan, &["2"], &env, d);
    assert!(!ok && !calls.contains("sbatch"));
    let failed = std::fs::read_to_string(d.join(slurm::CHAIN_FAILED)).unwrap();
    assert!(failed.contains("error: round 2 is not finished") && failed.contains("submit.sh"), "{failed}");
    // Done: the final tables, and the marker the waiting submit.sh looks for.
    let (ok, err, calls) = run_chain(&plan, &["3"], &[("PLAN_OUT", "done: 4 rounds, 144 runs")], d);
    assert!(ok, "{err}");
    assert!(calls.contains(&format!("crossanchor map finish {dir}")) && !calls.contains("sbatch"), "{calls}");
    assert_eq!(std::fs::read_to_string(d.join(slurm::CHAIN_DONE)).unwrap(), "done: 4 rounds, 144 runs\n");
}

#[test]
fn submit_starts_the_chain_and_waits_for_its_end() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    stand_ins(d);
    let j = map_job(d, 2);
    let submit = write_script(j.submit_script_path(), &j.chain_submit_script());
    let dir = d.display();
    // Without --wait: the first plan job, with the arguments kept for the chain's later jobs.
    let (ok, err, calls) = run_chain(&submit, &["--account=lab"], &[], d);
    assert!(ok, "{err}");
    assert_eq!(calls, format!("sbatch --parsable --account=lab {dir}/plan.sbatch\n"));
    assert_eq!(std::fs::read_to_string(d.join(slurm::CHAIN_ARGS)).unwrap(), "--account=lab\n");
    // --wait: the chain's failure marker ends the wait with an error...
    let failed = d.join(slurm::CHAIN_FAILED);
    let env =
        [("SQUEUE_STATE", "RUNNING"), ("MARK", failed.to_str().unwrap()), ("MARK_TEXT", "the chain stopped: test")];
    let (ok, err, _) = run_chain(&submit, &["--wait"], &env, d);
    assert!(!ok && err.contains("the chain stopped: test"), "{err}");
    // ... and the next submit clears it; its done marker ends the wait with success.
    let done = d.join(slurm::CHAIN_DONE);
    let env = [("SQUEUE_STATE", "RUNNING"), ("MARK", done.to_str().unwrap()), ("MARK_TEXT", "done: 2 rounds, 40 runs")];
    let (ok, err, _) = run_chain(&submit, &["--wait"], &env, d);
    assert!(ok && !failed.exists(), "{err}");
    std::fs::remove_file(&done).unwrap();
    // The newest plan job ended without a successor nor a marker: the wait ends with an error.
    let (ok, err, _) = run_chain(&submit, &["--wait"], &[("SQUEUE_STATE", "")], d);
    assert!(!ok && err.contains("left the queue without a successor"), "{err}");
    assert_eq!(std::fs::read_to_string(d.join(slurm::CHAIN_ARGS)).unwrap(), "", "--wait is not passed on");
    // A done map: nothing is submitted.
    std::fs::write(d.join(slurm::CHAIN_DONE), "done: 2 rounds, 40 runs\n").unwrap();
    let (ok, _, calls) = run_chain(&submit, &["--wait"], &[], d);
    assert!(ok && calls.is_empty());
}

#[test]
fn slurm_command_prepares_a_map_folder() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("map");
    let o = out.to_str().unwrap();
    let spec = Path::new(env!("CARGO_MANIFEST_DIR")).join("sweeps/smoke-map.toml");
    let spec = spec.to_str().unwrap();
    let r = crossanchor(&["slurm", spec, "--tasks", "2", "--out", o, "--time", "10"]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    assert_eq!(String::from_utf8(r.stdout).unwrap().trim(), format!("{o}/submit.sh"));
    for f in ["round.sbatch", "plan.sbatch", "submit.sh", "spec.toml", "manifest.toml"] {
        assert!(out.join(f).exists(), "{f}");
    }
    assert!(!out.join("sweep.sbatch").exists() && out.join("logs").is_dir());
    let manifest = std::fs::read_to_string(out.join("manifest.toml")).unwrap();
    assert!(manifest.contains("kind = \"map\""), "{manifest}");
    let plan = std::fs::read_to_string(out.join("plan.sbatch")).unwrap();
    assert!(plan.contains("#SBATCH --time=10\n") && plan.contains(" map plan \"$dir\""), "{plan}");
    // Again for the same map is fine; a plain sweep's folder is refused.
    assert!(crossanchor(&["slurm", spec, "--tasks", "3", "--out", o]).status.success());
    let sweep = tmp.path().join("sweep");
    let smoke = self::spec();
    assert!(
        crossanchor(&["slurm", smoke.to_str().unwrap(), "--tasks", "2", "--out", sweep.to_str().unwrap()])
            .status
            .success()
    );
    let r = crossanchor(&["slurm", spec, "--tasks", "2", "--out", sweep.to_str().unwrap()]);
    assert!(
        !r.status.success() && String::from_utf8_lossy(&r.stderr).contains("holds no map"),
        "{}",
        String::from_utf8_lossy(&r.stderr)
    );
}
