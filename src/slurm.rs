//! Slurm job arrays for a sweep: the `sweep.sbatch` array script, the `merge.sbatch` job that
//! follows it, and `submit.sh`, which submits both with the merge depending on the array.
//!
//! A sweep split into `N` shards runs as an array of `A = min(N, M)` tasks, `M` being the site's
//! array limit (`MaxArraySize`: indices must stay below it). Array task `i` runs the shards
//! `i, i + A, i + 2A, ...` below `N`. The shard count is written into the script, so a single
//! task resubmitted alone (`sbatch --array=7 DIR/sweep.sbatch`) still runs shard 7 of `N`.
//!
//! A map (a spec with `[map]`) runs as a job chain instead: `round.sbatch ROUND` is the same
//! array over one round's shards (`crossanchor map run`), and `plan.sbatch` the merge-and-plan
//! job that merges the round, plans the next and submits its array and itself after it
//! (`--dependency=afterany`, so a failed round is written down, not left pending), until the
//! map is done; see [`Job::plan_script`].

use crate::error::{Error, Result};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// The array script, beside the sweep's parts.
pub(crate) const SWEEP_SCRIPT: &str = "sweep.sbatch";
/// The merge job's script.
pub(crate) const MERGE_SCRIPT: &str = "merge.sbatch";
/// Submits the array, then the merge job with `--dependency=afterok` on it.
pub(crate) const SUBMIT_SCRIPT: &str = "submit.sh";
/// The copy of the effective spec (overrides applied) that the jobs run.
pub(crate) const SPEC_COPY: &str = "spec.toml";
/// Slurm's output files: `%A_%a.out` for array tasks, `merge_%j.out` for the merge job.
pub(crate) const LOGS_DIR: &str = "logs";
/// A map's round array script; its one argument is the round number.
pub(crate) const ROUND_SCRIPT: &str = "round.sbatch";
/// A map's merge-and-plan job script; its optional argument is the round it follows.
pub(crate) const PLAN_SCRIPT: &str = "plan.sbatch";
/// Written by the last plan job of a map's chain: the `done: ...` line of `map plan`.
pub const CHAIN_DONE: &str = "chain.done";
/// Written by a plan job that stopped the chain: what failed and how to continue.
pub const CHAIN_FAILED: &str = "chain.failed";
/// One line per submission of a map's chain; the last word of the last line is the newest
/// plan job.
pub const CHAIN_JOBS: &str = "chain.jobs";
/// `submit.sh`'s sbatch arguments, one a line, for every later submission of the chain.
pub const CHAIN_ARGS: &str = "sbatch.args";
/// Slurm's default `MaxArraySize`: array indices run from 0 to 1000.
pub(crate) const DEFAULT_MAX_ARRAY_SIZE: u64 = 1001;

/// The first line after the shebang of every generated array script; `merge` reads it to name
/// the array tasks of missing shards.
const MARKER: &str = "# crossanchor-slurm:";

/// Everything the generated scripts need, with absolute paths.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Job {
    /// The sweep's name, for job names.
    pub(crate) name: String,
    /// The binary the jobs call.
    pub(crate) bin: PathBuf,
    /// The sweep folder.
    pub(crate) dir: PathBuf,
    /// Shards of the sweep (`--tasks`).
    pub shards: u64,
    /// Array tasks: `min(shards, max_array_size)`.
    pub array: u64,
    /// At most this many array tasks at once (`%K`).
    pub(crate) max_parallel: Option<u64>,
    pub(crate) partition: Option<String>,
    pub(crate) time: Option<String>,
    pub(crate) cpus_per_task: u64,
    /// Passed on as `--max-runs` when the sweep needed it.
    pub(crate) max_runs: Option<u64>,
    /// The array tasks to submit when only some shards have chunks left (see
    /// [`Job::only_tasks`]); `None`: all.
    pub(crate) only: Option<Vec<u64>>,
}

/// Options of [`Job::new`] besides the paths.
#[derive(Debug, Clone, Default)]
pub struct JobOptions {
    pub tasks: u64,
    pub max_parallel: Option<u64>,
    pub max_array_size: Option<u64>,
    pub partition: Option<String>,
    pub time: Option<String>,
    pub cpus_per_task: Option<u64>,
    pub max_runs: Option<u64>,
}

/// A value for an `#SBATCH` line: one word, nothing sbatch or the shell would read differently.
fn sbatch_word(key: &str, v: &str) -> Result<()> {
    if v.is_empty() || v.chars().any(|c| c.is_whitespace() || c.is_control() || "'\"\\`$%#;".contains(c)) {
        return Err(Error::config(key, format!("{v:?} is not a plain word for an #SBATCH line")));
    }
    Ok(())
}

impl Job {
    /// Checks the options and sizes the array. `bin` and `dir` must be absolute.
    pub fn new(name: &str, bin: &Path, dir: &Path, o: &JobOptions) -> Result<Job> {
        for (what, p) in [("--bin", bin), ("--out", dir)] {
            if !p.is_absolute() {
                return Err(Error::config(what, format!("{} is not an absolute path", p.display())));
            }
            if p.to_str().is_none_or(|s| s.chars().any(|c| c.is_control())) {
                return Err(Error::config(what, format!("{} is not a printable UTF-8 path", p.display())));
            }
        }
        // The folder appears in `#SBATCH --output=`, where sbatch splits on blanks and `%` is a
        // pattern.
        let d = dir.to_string_lossy();
        if d.chars().any(|c| c.is_whitespace() || "'\"\\%#".contains(c)) {
            return Err(Error::config(
                "--out",
                format!(
                    "{d:?}: Slurm output paths cannot hold blanks, quotes, backslashes, '%' or '#'; choose another folder"
                ),
            ));
        }
        if o.tasks == 0 {
            return Err(Error::config("--tasks", "must be >= 1"));
        }
        if o.max_parallel == Some(0) {
            return Err(Error::config("--max-parallel", "must be >= 1"));
        }
        let limit = o.max_array_size.unwrap_or(DEFAULT_MAX_ARRAY_SIZE);
        if limit == 0 {
            return Err(Error::config("--max-array-size", "must be >= 1"));
        }
        let cpus = o.cpus_per_task.unwrap_or(1);
        if cpus == 0 {
            return Err(Error::config("--cpus-per-task", "must be >= 1"));
        }
        if let Some(p) = &o.partition {
            sbatch_word("--partition", p)?;
        }
        if let Some(t) = &o.time {
            sbatch_word("--time", t)?;
        }
        Ok(Job {
            name: name.chars().map(|c| if c.is_ascii_alphanumeric() || "-_.".contains(c) { c } else { '_' }).collect(),
            bin: bin.to_path_buf(),
            dir: dir.to_path_buf(),
            shards: o.tasks,
            array: o.tasks.min(limit),
            max_parallel: o.max_parallel,
            partition: o.partition.clone(),
            time: o.time.clone(),
            cpus_per_task: cpus,
            max_runs: o.max_runs,
            only: None,
        })
    }

    /// Submits only the array tasks that run some of `shards` (those with chunks left), unless
    /// that is all of them.
    pub(crate) fn only_tasks(&mut self, shards: &[u64]) {
        let mut tasks: Vec<u64> = shards.iter().map(|&k| self.task_of(k)).collect();
        tasks.sort_unstable();
        tasks.dedup();
        self.only = (tasks.len() < self.array as usize).then_some(tasks);
    }

    /// `--array=LIST ` of the tasks to submit, or nothing when all are.
    fn array_arg(&self) -> String {
        match &self.only {
            Some(t) => format!("--array={} ", t.iter().map(|t| t.to_string()).collect::<Vec<_>>().join(",")),
            None => String::new(),
        }
    }

    /// The array task that runs `shard`.
    pub fn task_of(&self, shard: u64) -> u64 {
        shard % self.array
    }

    /// The shards array task `task` runs.
    pub fn shards_of(&self, task: u64) -> Vec<u64> {
        (task..self.shards).step_by(self.array as usize).collect()
    }

    pub fn sweep_script_path(&self) -> PathBuf {
        self.dir.join(SWEEP_SCRIPT)
    }

    pub(crate) fn merge_script_path(&self) -> PathBuf {
        self.dir.join(MERGE_SCRIPT)
    }

    pub fn submit_script_path(&self) -> PathBuf {
        self.dir.join(SUBMIT_SCRIPT)
    }

    pub(crate) fn round_script_path(&self) -> PathBuf {
        self.dir.join(ROUND_SCRIPT)
    }

    pub fn plan_script_path(&self) -> PathBuf {
        self.dir.join(PLAN_SCRIPT)
    }

    pub(crate) fn spec_path(&self) -> PathBuf {
        self.dir.join(SPEC_COPY)
    }

    fn common_lines(&self, s: &mut String) {
        let _ = writeln!(s, "#SBATCH --cpus-per-task={}", self.cpus_per_task);
        if let Some(p) = &self.partition {
            let _ = writeln!(s, "#SBATCH --partition={p}");
        }
        if let Some(t) = &self.time {
            let _ = writeln!(s, "#SBATCH --time={t}");
        }
    }

    /// `BIN sweep DIR/spec.toml --out DIR` and the options every shard takes, shell-quoted.
    fn sweep_command(&self) -> String {
        let mut c = format!("{} sweep {} --out {} --resume", sh(&self.bin), sh(&self.spec_path()), sh(&self.dir));
        if let Some(m) = self.max_runs {
            let _ = write!(c, " --max-runs {m}");
        }
        c
    }

    /// The array job script.
    pub fn sweep_script(&self) -> String {
        let resubmit = format!("sbatch --array=0 {}", self.sweep_script_path().display());
        let intro = format!("for the sweep in {}", self.dir.display());
        self.array_script(&self.name, &intro, &resubmit, "", &self.sweep_command())
    }

    /// `BIN map run DIR --round "$round" --resume`: one round of a map's shards.
    fn round_command(&self) -> String {
        format!("{} map run {} --round \"$round\" --resume", sh(&self.bin), sh(&self.dir))
    }

    /// A map's round array script: `sbatch --array=0-(A-1) DIR/round.sbatch ROUND` runs round
    /// ROUND's shards as [`Job::sweep_script`] runs a sweep's.
    pub fn round_script(&self) -> String {
        let resubmit = format!("sbatch --array=0 {} ROUND", self.round_script_path().display());
        let intro = format!("for the rounds of the map in {}", self.dir.display());
        let prelude = "round=${1:?give the round number: sbatch --array=... round.sbatch ROUND}\n";
        self.array_script(&format!("{}-round", self.name), &intro, &resubmit, prelude, &self.round_command())
    }

    /// An array script that runs `command` (which takes `--shard`) over this job's shards.
    fn array_script(&self, name: &str, intro: &str, resubmit: &str, prelude: &str, command: &str) -> String {
        let (n, a) = (self.shards, self.array);
        let mut s = String::from("#!/bin/bash\n");
        let _ = writeln!(s, "{MARKER} shards={n} array={a}");
        let _ = writeln!(s, "#SBATCH --job-name=crossanchor-{name}");
        let throttle = self.max_parallel.map(|k| format!("%{k}")).unwrap_or_default();
        let _ = writeln!(s, "#SBATCH --array=0-{}{throttle}", a - 1);
        let _ = writeln!(s, "#SBATCH --output={}/{LOGS_DIR}/%A_%a.out", self.dir.display());
        self.common_lines(&mut s);
        let _ = writeln!(s, "#");
        let _ = writeln!(s, "# Written by `crossanchor slurm` (crossanchor {}) {intro}.", env!("CARGO_PKG_VERSION"));
        if a == n {
            let _ = writeln!(s, "# Array task K runs shard K of {n}.");
        } else {
            let _ = writeln!(
                s,
                "# {n} shards in {a} array tasks: task K runs the shards K, K+{a}, K+{}, ... below {n}.",
                2 * a
            );
        }
        let _ = writeln!(s, "# A failed task can be resubmitted alone, for example task 0:");
        let _ = writeln!(s, "#   {resubmit}");
        let _ = writeln!(s, "# It runs only the chunks of its own shards that are still missing.");
        s.push_str("set -euo pipefail\n");
        s.push_str(prelude);
        let _ = writeln!(s, "task=${{SLURM_ARRAY_TASK_ID:?submit this script with sbatch, it is an array job}}");
        let _ = writeln!(s, "if (( task >= {a} )); then");
        let _ = writeln!(s, "  echo \"array task $task is outside this array (0-{})\" >&2", a - 1);
        let _ = writeln!(s, "  exit 2");
        let _ = writeln!(s, "fi");
        if a == n {
            // `sbatch --array=7` alone runs with SLURM_ARRAY_TASK_COUNT=1: pin the shard count
            // so that `--shard auto` still means shard 7 of N.
            let _ = writeln!(s, "export SLURM_ARRAY_TASK_COUNT={n}");
            let _ = writeln!(s, "exec {command} --shard auto");
        } else {
            let _ = writeln!(s, "status=0");
            let _ = writeln!(s, "for ((k = task; k < {n}; k += {a})); do");
            let _ = writeln!(
                s,
                "  {command} --shard \"$k/{n}\" --threads \"${{SLURM_CPUS_PER_TASK:-{}}}\" || status=$?",
                self.cpus_per_task
            );
            let _ = writeln!(s, "done");
            let _ = writeln!(s, "exit \"$status\"");
        }
        s
    }

    /// The merge job script.
    pub(crate) fn merge_script(&self) -> String {
        let mut s = String::from("#!/bin/bash\n");
        let _ = writeln!(s, "#SBATCH --job-name=crossanchor-{}-merge", self.name);
        let _ = writeln!(s, "#SBATCH --output={}/{LOGS_DIR}/merge_%j.out", self.dir.display());
        self.common_lines(&mut s);
        let _ = writeln!(s, "#");
        let _ = writeln!(
            s,
            "# Builds the final tables once every shard of {} is done.",
            self.sweep_script_path().display()
        );
        s.push_str("set -euo pipefail\n");
        let _ = writeln!(s, "exec {} merge {}", sh(&self.bin), sh(&self.dir));
        s
    }

    /// The helper that submits the array and the merge job after it; its arguments go to both
    /// `sbatch` calls.
    pub(crate) fn submit_script(&self) -> String {
        let mut s = String::from("#!/bin/bash\n");
        let _ =
            writeln!(s, "# Submits the sweep array, then the merge job, which starts once every array task succeeded.");
        let _ = writeln!(
            s,
            "# Arguments go to both sbatch calls, e.g. `{} --account=ACCOUNT` (or `--wait`).",
            self.submit_script_path().display()
        );
        s.push_str("set -euo pipefail\n");
        let _ = writeln!(s, "jid=$(sbatch --parsable {}\"$@\" {})", self.array_arg(), sh(&self.sweep_script_path()));
        s.push_str("jid=${jid%%;*}\n");
        s.push_str("echo \"sweep array: job $jid\"\n");
        let _ = writeln!(
            s,
            "mid=$(sbatch --parsable --dependency=afterok:\"$jid\" \"$@\" {})",
            sh(&self.merge_script_path())
        );
        s.push_str("echo \"merge: job ${mid%%;*} (after $jid)\"\n");
        s
    }

    /// A map's merge-and-plan job: runs `crossanchor map plan DIR`; on `round N: ...` it
    /// submits round N's array (`round.sbatch N`, at most one task per chunk) and itself after
    /// it with `--dependency=afterany` and argument N; on `done: ...` it runs `map finish` and
    /// writes [`CHAIN_DONE`]. It writes [`CHAIN_FAILED`] and stops the chain when `map plan`
    /// fails (a round with missing chunks) or when the round it follows finished no chunk.
    pub fn plan_script(&self) -> String {
        let mut head = String::from("#!/bin/bash\n");
        let _ = writeln!(head, "#SBATCH --job-name=crossanchor-{}-plan", self.name);
        let _ = writeln!(head, "#SBATCH --output={}/{LOGS_DIR}/plan_%j.out", self.dir.display());
        self.common_lines(&mut head);
        let throttle = self.max_parallel.map(|k| format!("%{k}")).unwrap_or_default();
        let fill = |t: &str| {
            t.replace("@VERSION@", env!("CARGO_PKG_VERSION"))
                .replace("@BIN@", &sh(&self.bin))
                .replace("@DIR@", &sh(&self.dir))
                .replace("@NAME@", &self.name)
                .replace("@ARRAY@", &self.array.to_string())
                .replace("@THROTTLE@", &throttle)
        };
        head + &fill(PLAN_BODY)
    }

    /// A map's `submit.sh`: submits the first plan job (which plans round 0 and goes on from
    /// there); `--wait` waits until the chain ends. Running it again continues a stopped chain.
    pub fn chain_submit_script(&self) -> String {
        CHAIN_SUBMIT.replace("@DIR@", &sh(&self.dir))
    }

    /// The one-line submission a user can paste.
    pub(crate) fn submit_command(&self) -> String {
        format!(
            "jid=$(sbatch --parsable {}{}) && sbatch --dependency=afterok:${{jid%%;*}} {}",
            self.array_arg(),
            sh(&self.sweep_script_path()),
            sh(&self.merge_script_path())
        )
    }
}

/// The body of [`Job::plan_script`], after its `#SBATCH` lines.
const PLAN_BODY: &str = r#"#
# Written by `crossanchor slurm` (crossanchor @VERSION@): the merge-and-plan job of the map in
# @DIR@. It merges the round it follows (its argument; none for the first job), plans
# the next round and submits that round's array (round.sbatch N) and then itself again, until
# the map is done; then it writes the final tables and chain.done. When it cannot go on it
# writes why to chain.failed (and `submit.sh` continues the chain once that is fixed).
set -euo pipefail
bin=@BIN@
dir=@DIR@
after=${1:-}
args=()
if [ -s "$dir/sbatch.args" ]; then mapfile -t args <"$dir/sbatch.args"; fi
mark() { # FILE LINES...: writes the lines to FILE atomically, and to the log
  local f=$1
  shift
  printf '%s\n' "$@" >"$dir/$f.tmp"
  mv -f "$dir/$f.tmp" "$dir/$f"
  printf '%s\n' "$@"
}
err=$(mktemp)
trap 'rm -f "$err"' EXIT
if ! step=$("$bin" map plan "$dir" 2>"$err"); then
  cat "$err" >&2
  mark chain.failed "the chain stopped: crossanchor map plan failed: $(tail -n 1 "$err")" \
    "rerun the round's failed array tasks (sbatch --array=K $dir/round.sbatch ROUND: they run only the missing chunks), then $dir/submit.sh"
  exit 1
fi
echo "$step"
case $step in
  done:*)
    "$bin" map finish "$dir"
    mark chain.done "$step"
    exit 0
    ;;
  "round "*) ;;
  *)
    mark chain.failed "the chain stopped: unexpected output of crossanchor map plan: $step"
    exit 1
    ;;
esac
round=${step#round }
round=${round%%:*}
tag=$(printf 'round-%03d' "$round")
if [ "$round" = "$after" ]; then
  mark chain.failed "the chain stopped: round $round's array finished no chunk (see $dir/logs/${tag}_*.out)" \
    "fix the cause, then $dir/submit.sh"
  exit 1
fi
# At most one array task per chunk of the round.
chunks=$(sed -n 's/^chunks = \([0-9][0-9]*\)$/\1/p' "$dir/rounds/${tag#round-}/manifest.toml" | head -n 1)
tasks=@ARRAY@
if [ -n "$chunks" ] && ((chunks >= 1 && chunks < tasks)); then tasks=$chunks; fi
jid=$(sbatch --parsable "${args[@]}" --array="0-$((tasks - 1))@THROTTLE@" --job-name="crossanchor-@NAME@-$tag" \
  --output="$dir/logs/${tag}_%A_%a.out" "$dir/round.sbatch" "$round")
jid=${jid%%;*}
pid=$(sbatch --parsable "${args[@]}" --dependency="afterany:$jid" "$dir/plan.sbatch" "$round")
pid=${pid%%;*}
echo "round $round: array $jid ($tasks tasks), plan $pid" >>"$dir/chain.jobs"
echo "submitted round $round: array job $jid ($tasks tasks), then plan job $pid"
"#;

/// [`Job::chain_submit_script`].
const CHAIN_SUBMIT: &str = r#"#!/bin/bash
# Starts (or continues) the job chain of the map in @DIR@: the first merge-and-plan job
# (plan.sbatch), which plans round 0, submits its array and the next plan job, and so on until
# the map is done. Arguments go to every sbatch call of the chain, e.g. `submit.sh
# --account=ACCOUNT`; `--wait` (kept here) waits until the chain ends, and fails if it stopped.
# The chain's jobs are listed in chain.jobs; its end is chain.done or chain.failed.
set -euo pipefail
dir=@DIR@
wait=0
args=()
for a in "$@"; do
  if [ "$a" = --wait ]; then wait=1; else args+=("$a"); fi
done
if [ -f "$dir/chain.done" ]; then
  echo "the map in $dir is done: $(cat "$dir/chain.done")"
  exit 0
fi
rm -f "$dir/chain.failed"
: >"$dir/sbatch.args"
for a in "${args[@]}"; do printf '%s\n' "$a" >>"$dir/sbatch.args"; done
pid=$(sbatch --parsable "${args[@]}" "$dir/plan.sbatch")
pid=${pid%%;*}
echo "start: plan $pid" >>"$dir/chain.jobs"
echo "map chain: plan job $pid (each plan job submits a round's array and the next plan job; see $dir/chain.jobs)"
if ((wait == 0)); then exit 0; fi
newest() { tail -n 1 "$dir/chain.jobs" | awk '{ print $NF }'; }
while :; do
  if [ -f "$dir/chain.done" ]; then
    echo "map chain done: $(cat "$dir/chain.done")"
    exit 0
  fi
  if [ -f "$dir/chain.failed" ]; then
    cat "$dir/chain.failed" >&2
    exit 1
  fi
  last=$(newest)
  state=$(squeue -h -j "$last" -o %T 2>/dev/null || true)
  if ! grep -qE '^(PENDING|CONFIGURING|RUNNING|COMPLETING|SUSPENDED|REQUEUE|RESIZING)' <<<"$state"; then
    # The newest plan job has ended: it must have submitted the next one or ended the chain.
    sleep 2
    if [ ! -f "$dir/chain.done" ] && [ ! -f "$dir/chain.failed" ] && [ "$(newest)" = "$last" ]; then
      echo "the chain stopped: plan job $last left the queue without a successor (see $dir/logs/plan_$last.out); $dir/submit.sh continues it" >&2
      exit 1
    fi
  fi
  sleep 1
done
"#;

/// Quotes a path for bash when it needs it.
pub(crate) fn sh(p: &Path) -> String {
    let s = p.to_string_lossy();
    if s.chars().all(|c| c.is_ascii_alphanumeric() || "/._-+,=:@".contains(c)) {
        s.into_owned()
    } else {
        format!("'{}'", s.replace('\'', r"'\''"))
    }
}

/// The shard and array counts written in an array script by [`Job::sweep_script`].
pub fn parse_marker(script: &str) -> Option<(u64, u64)> {
    let line = script.lines().take(3).find_map(|l| l.strip_prefix(MARKER))?;
    let mut shards = None;
    let mut array = None;
    for w in line.split_whitespace() {
        match w.split_once('=') {
            Some(("shards", v)) => shards = v.parse().ok(),
            Some(("array", v)) => array = v.parse().ok(),
            _ => {}
        }
    }
    let (n, a) = (shards?, array?);
    (a >= 1 && a <= n).then_some((n, a))
}

/// For `merge`: the `sbatch` command that reruns the missing shards (of a split into `count`)
/// when `dir` holds an array script for that split; `None` when it holds none or one for
/// another split. A hand-written script without the marker is taken as one task per shard.
pub fn rerun_hint(dir: &Path, count: u64, missing_shards: &[u64]) -> Option<String> {
    let path = dir.join(SWEEP_SCRIPT);
    let script = crate::fsutil::read_regular_text(&path, 1 << 20).ok()?;
    let mut tasks: Vec<u64> = match parse_marker(&script) {
        Some((n, a)) if n == count => missing_shards.iter().map(|k| k % a).collect(),
        Some(_) => return None,
        None => missing_shards.to_vec(),
    };
    tasks.sort_unstable();
    tasks.dedup();
    let list = tasks.iter().map(|t| t.to_string()).collect::<Vec<_>>().join(",");
    Some(format!("sbatch --array={list} {}", path.display()))
}
