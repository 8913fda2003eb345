//! The command line: raw clap arguments, turned into validated, typed configurations before any
//! work starts.

use crate::body::{BodyKind, BodySpec, MAX_NODES, params::parse_assignment};
use crate::error::{Error, Result};
use crate::learner::LearnerParams;
use crate::learner::params::{LearnerOptions, PARAMS, Param, Value};
use crate::store::plan::ShardChoice;
use clap::error::{ContextKind, ContextValue, ErrorKind};
use clap::{Args, Parser, Subcommand};
use std::path::PathBuf;

#[derive(Debug, Parser)]
#[command(
    name = "crossanchor",
    version,
    about = "Cross-anchoring Hebbian learning of visuo-tactile binding (Yoshikawa, Hosoda & Asada 2004)"
)]
pub struct Cli {
    #[command(subcommand)]
    pub(crate) command: Command,
}

impl Cli {
    /// Parses the process's arguments. A flag whose value does not parse into its type gives
    /// the one-line error of that type (naming its key, or else the flag); clap's other errors,
    /// `--help` and `--version` are clap's own (printed, and the process exits).
    pub fn parse_args() -> Result<Cli> {
        Cli::try_parse().map_err(|e| value_error(&e).unwrap_or_else(|| e.exit()))
    }
}

/// The one-line error of a flag value that did not parse, if `e` is one.
fn value_error(e: &clap::Error) -> Option<Error> {
    if e.kind() != ErrorKind::ValueValidation {
        return None;
    }
    let source = std::error::Error::source(e)?;
    if let Some(Error::Config { key, msg }) = source.downcast_ref::<Error>() {
        return Some(Error::config(key.clone(), msg.clone()));
    }
    let flag = match e.get(ContextKind::InvalidArg) {
        Some(ContextValue::String(s)) => s.split_whitespace().next().unwrap_or(s).to_string(),
        _ => "argument".to_string(),
    };
    Some(Error::config(flag, source.to_string()))
}

#[derive(Debug, Subcommand)]
pub(crate) enum Command {
    /// Inspect a robot body: its co-occurrence structure, ground truth, cue nodes and event table.
    #[command(subcommand)]
    Body(BodyCommand),
    /// Run the learner on a logged event CSV (trial,t_node,o_node) from a real robot.
    #[command(
        after_help = "Example:\n  crossanchor learn --events log.csv --nt 10 --no 10 --truth truth.csv --out learned/"
    )]
    Learn(LearnArgs),
    /// One seeded simulated run, configured by flags or by a spec file.
    #[command(
        after_help = "Example:\n  crossanchor run --body arm2d --sigma 0.5 --eta-t 2 --eta-o 2 --trials 100000\n  crossanchor run --spec sweeps/paper-1d.toml --point 0 --replicate 3"
    )]
    Run(RunArgs),
    /// Run a sweep spec (grid points x replicates) in parallel into Parquet tables.
    #[command(
        after_help = "Example:\n  crossanchor sweep sweeps/paper-1d.toml --out runs/paper-1d --set replicates=10"
    )]
    Sweep(SweepArgs),
    /// Write a Slurm job array (sweep.sbatch), its merge job and submit.sh for a sweep.
    #[command(after_help = "Example:\n  crossanchor slurm sweeps/success-2d.toml --out /scratch/success-2d --tasks 16")]
    Slurm(SlurmArgs),
    /// Reproduce the paper: run the sweeps listed in src/sweeps.rs into DIR (skipping complete
    /// ones), report each, and write DIR/SUMMARY.md with each claim of the paper next to what we
    /// measured; then it rewrites the generated numbers (`gen:` comments) of DIR/README.md and,
    /// when DIR is the checkout's results/, of README.md from the tables. Inside a checkout the
    /// specs are read from its sweeps/ (an edited spec runs, and is refused if DIR holds the
    /// tables of the spec as it was: give a new --out); elsewhere the copies compiled into the
    /// binary run.
    #[command(
        after_help = "Example:\n  crossanchor reproduce                 # into results/, skipping complete sweeps\n  crossanchor reproduce --out /tmp/fresh   # everything from scratch\n  crossanchor reproduce --all           # also the scaling-law sweeps (about 6 minutes on 2 cores)"
    )]
    Reproduce {
        /// Output folder.
        #[arg(long, default_value = "results")]
        out: PathBuf,
        /// Also run the scaling-law sweeps of src/sweeps.rs (`SCALE_SWEEPS`: bodies of up to
        /// 1,024 nodes a layer, about 6 minutes on 2 cores from scratch).
        #[arg(long)]
        all: bool,
        /// No progress bars.
        #[arg(long)]
        quiet: bool,
    },
    /// Measure the engine's throughput on this machine and print it as a table.
    #[command(after_help = "Example:\n  crossanchor bench --quick --compare results/bench.json")]
    Bench {
        /// A short version, well under a minute on 2 cores.
        #[arg(long)]
        quick: bool,
        /// Also write the table, with the machine it ran on, to this Markdown file.
        #[arg(long)]
        out: Option<PathBuf>,
        /// Print each row's normalised figures against a baseline (e.g. results/bench.json),
        /// flagging rows more than 25% worse; never fails.
        #[arg(long)]
        compare: Option<PathBuf>,
        /// Also run the Python peers of benches/peers side by side (needs numpy, jax, pyarrow).
        #[arg(long)]
        peers: bool,
    },
    /// Compare two finished sweeps point by point: each side's success rate, the difference
    /// B - A with its interval, and the differences significant after Holm's correction.
    #[command(
        after_help = "Example:\n  crossanchor compare results/adaptive-1d results/adaptive-1d --select-a learner.adapt=none --select-b learner.adapt=topographic --out /tmp/cmp"
    )]
    Compare {
        /// The first sweep folder (A).
        a: PathBuf,
        /// The second sweep folder (B); differences are B - A.
        b: PathBuf,
        /// Keep only A's points with this parameter value, KEY=VALUE (repeatable).
        #[arg(long = "select-a", value_name = "KEY=VALUE")]
        select_a: Vec<String>,
        /// Keep only B's points with this parameter value, KEY=VALUE (repeatable).
        #[arg(long = "select-b", value_name = "KEY=VALUE")]
        select_b: Vec<String>,
        /// Write COMPARE.md, compare.parquet and difference.png into this new folder (else print
        /// the summary).
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Build the final tables of a sweep folder from its chunk parts.
    #[command(after_help = "Example:\n  crossanchor merge /scratch/success-2d")]
    Merge {
        /// The sweep folder.
        dir: PathBuf,
    },
    /// Adaptive success maps (a spec with [map]): plan, run and finish a map folder's rounds.
    #[command(subcommand)]
    Map(MapCommand),
    /// Write PNG figures and REPORT.md for a sweep folder.
    #[command(after_help = "Example:\n  crossanchor report results/paper-1d --point 0 --replicate 3")]
    Report {
        /// The sweep folder.
        dir: PathBuf,
        /// The grid point the per-point and per-run figures (weights.png, binding_order.png)
        /// show [default: the best point by success rate].
        #[arg(long)]
        point: Option<u64>,
        /// The replicate weights.png shows [default: the point's median run by settle trial
        /// among those with weight snapshots].
        #[arg(long)]
        replicate: Option<u64>,
    },
    /// List every column of every table of a sweep folder: type, unit and meaning.
    #[command(after_help = "Example:\n  crossanchor schema | grep points")]
    Schema,
    /// Print a shell completion script for crossanchor.
    #[command(
        after_help = "Example:\n  crossanchor completions bash > ~/.local/share/bash-completion/completions/crossanchor\n  crossanchor completions zsh > ~/.zfunc/_crossanchor\n  crossanchor completions fish > ~/.config/fish/completions/crossanchor.fish"
    )]
    Completions {
        /// The shell: bash, zsh, fish, elvish or powershell.
        shell: clap_complete::Shell,
    },
}

/// `crossanchor map ...`: the steps `crossanchor sweep` takes for a map, one at a time (for a
/// job scheduler).
#[derive(Debug, Subcommand)]
pub(crate) enum MapCommand {
    /// Merge the last round if its chunks are all there, then plan the next round and print
    /// `round N: P points, R runs`, or write the final tables and print `done: ...`.
    /// Idempotent.
    #[command(after_help = "Example:\n  crossanchor map plan /scratch/map-1d --spec sweeps/map-1d.toml")]
    Plan {
        /// The map folder.
        dir: PathBuf,
        /// Start the map folder from this spec (needed once, for a new folder).
        #[arg(long)]
        spec: Option<PathBuf>,
        /// Override a spec value of --spec, KEY=VALUE (repeatable), as for `sweep`.
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        /// Refuse rounds of more runs than this.
        #[arg(long, default_value_t = crate::spec::DEFAULT_MAX_RUNS, allow_negative_numbers = true, value_parser = positive_arg::<u64>)]
        max_runs: u64,
    },
    /// Run round N of a map folder, or one shard of it.
    #[command(after_help = "Example:\n  crossanchor map run /scratch/map-1d --round 0 --shard 0/4")]
    Run {
        /// The map folder.
        dir: PathBuf,
        /// The round (as `map plan` printed it).
        #[arg(long, allow_negative_numbers = true, value_parser = whole_arg)]
        round: u64,
        /// Run only shard K of N, or `auto` (Slurm's array task), as for `sweep`.
        #[arg(long)]
        shard: Option<ShardChoice>,
        /// Worker threads, at most the CPUs [default: all cores].
        #[arg(long, allow_negative_numbers = true, value_parser = positive_arg::<usize>)]
        threads: Option<usize>,
        /// Continue an interrupted run of the round.
        #[arg(long)]
        resume: bool,
        /// No progress bar or summary line.
        #[arg(long)]
        quiet: bool,
    },
    /// Write the map's final tables from its merged rounds (`plan` does it when the map is done).
    #[command(after_help = "Example:\n  crossanchor map finish /scratch/map-1d")]
    Finish {
        /// The map folder.
        dir: PathBuf,
    },
    /// Compare a finished map with a dense sweep of its finest grid: the points classified
    /// differently (where the dense interval excludes the level), and the runs and run-trials.
    #[command(after_help = "Example:\n  crossanchor map compare results/map-1d /scratch/dense-1d")]
    Compare {
        /// The map folder.
        map: PathBuf,
        /// The dense sweep's folder (the map's axes at `resolution` steps, `max_replicates`).
        dense: PathBuf,
    },
}

#[derive(Debug, Args)]
pub(crate) struct SweepArgs {
    /// The sweep spec (TOML), for example sweeps/paper-1d.toml; left out with `--resume DIR`,
    /// which takes the spec the folder recorded.
    pub(crate) spec: Option<PathBuf>,
    /// Output folder: new, empty, or holding this same sweep.
    #[arg(long)]
    pub(crate) out: Option<PathBuf>,
    /// Override a spec value, KEY=VALUE with a dotted key (repeatable), e.g. --set replicates=10
    /// or --set 'grid."learner.sigma"=[0.3,0.5]'.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub(crate) set: Vec<String>,
    /// Continue an interrupted sweep: run only the missing chunks. `--resume DIR` alone
    /// continues the sweep folder DIR with the spec (its --set overrides applied) it recorded.
    #[arg(long, value_name = "DIR", num_args = 0..=1)]
    pub(crate) resume: Option<Option<PathBuf>>,
    /// Grow the sweep in --out into SPEC's, whose grid holds it (more replicates, more values
    /// on an axis): only the missing runs are computed; any other change is refused.
    #[arg(long)]
    pub(crate) extend: bool,
    /// Run only shard K of N (K/N, K from 0 to N-1), or `auto` to read it from Slurm's
    /// SLURM_ARRAY_TASK_ID and SLURM_ARRAY_TASK_COUNT.
    #[arg(long)]
    pub(crate) shard: Option<ShardChoice>,
    /// Worker threads, at most the CPUs [default: all cores; SLURM_CPUS_PER_TASK with --shard
    /// auto].
    #[arg(long, allow_negative_numbers = true, value_parser = positive_arg::<usize>)]
    pub(crate) threads: Option<usize>,
    /// Allow more --threads than this machine has CPUs.
    #[arg(long)]
    pub(crate) force_threads: bool,
    /// Refuse grids with more runs (points x replicates) than this.
    #[arg(long, default_value_t = crate::spec::DEFAULT_MAX_RUNS, allow_negative_numbers = true, value_parser = positive_arg::<u64>)]
    pub(crate) max_runs: u64,
    #[command(flatten)]
    pub(crate) limits: LimitArgs,
    /// No progress bar or summary line.
    #[arg(long)]
    pub(crate) quiet: bool,
}

/// Fewer threads than CPUs, so that a sweep's estimated peak memory stays within the cap.
#[derive(Debug, Clone, Copy)]
pub(crate) struct ThreadsFitted {
    pub(crate) threads: usize,
    pub(crate) cpus: usize,
    /// The estimated peak on `cpus` threads, bytes.
    pub(crate) at_cpus: f64,
    pub(crate) cap: u64,
    pub(crate) source: &'static str,
}

impl std::fmt::Display for ThreadsFitted {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "memory: running on {} of {} CPUs: on all of them the sweep would hold about {:.0} MB at its peak, beyond the cap of {:.0} MB ({}); --threads or --max-memory choose otherwise",
            self.threads,
            self.cpus,
            self.at_cpus / 1e6,
            self.cap as f64 / 1e6,
            self.source
        )
    }
}

/// Caps on a sweep's size beyond its runs, checked before anything is allocated or written.
#[derive(Debug, Args, Clone)]
pub(crate) struct LimitArgs {
    /// Refuse runs of more trials than this.
    #[arg(long, default_value_t = crate::spec::DEFAULT_MAX_TRIALS, allow_negative_numbers = true, value_parser = positive_arg::<u64>)]
    pub(crate) max_trials: u64,
    /// Refuse sweeps whose snapshot or curve table would take more bytes than this (estimated).
    #[arg(long, default_value_t = crate::spec::DEFAULT_MAX_TABLE_BYTES, allow_negative_numbers = true, value_parser = positive_arg::<u64>)]
    pub(crate) max_table_bytes: u64,
    /// Refuse bodies whose event table needs more quadrature evaluations than this (see the
    /// body's `resolution`); at most 10^13 (about 1.5 days on 2 cores).
    #[arg(long, default_value_t = crate::spec::DEFAULT_MAX_QUADRATURE, allow_negative_numbers = true, value_parser = quadrature_arg)]
    pub(crate) max_quadrature: u64,
    /// Refuse sweeps whose estimated peak memory (every buffer: event tables, each thread's
    /// weights, the curves and snapshots of the chunks in flight, the curve summary) is beyond
    /// this many bytes [default: 90% of the memory the machine has available].
    #[arg(long, allow_negative_numbers = true, value_parser = positive_arg::<u64>)]
    pub(crate) max_memory: Option<u64>,
}

impl LimitArgs {
    /// The bytes sweep `s` would hold at its peak, run on this process's threads; fails when
    /// that is more than the cap allows (see [`crate::sweep::memory`]).
    pub(crate) fn check_memory(&self, s: &crate::spec::Sweep) -> crate::error::Result<f64> {
        let estimate = crate::sweep::memory::estimate(s, rayon::current_num_threads());
        if let Some((cap, source)) = crate::sweep::memory::cap(self.max_memory) {
            estimate.check(cap, source)?;
        }
        Ok(estimate.total())
    }

    /// The threads to run sweep `s` on when `--threads` is not given, if fewer than the `cpus`
    /// this process may use: the most whose estimated peak (each thread's learners and chunks in
    /// flight grow with the threads; the tables do not depend on them) stays within the memory
    /// cap. `None` when every CPU fits, when no cap is known, or when not even one thread fits
    /// (then [`LimitArgs::check_memory`] refuses the sweep).
    pub(crate) fn threads_within_cap(&self, s: &crate::spec::Sweep, cpus: usize) -> Option<ThreadsFitted> {
        let (cap, source) = crate::sweep::memory::cap(self.max_memory)?;
        let total = |t: usize| crate::sweep::memory::estimate(s, t).total();
        if total(cpus) <= cap as f64 {
            return None;
        }
        let threads = (1..cpus).rev().find(|&t| total(t) <= cap as f64)?;
        Some(ThreadsFitted { threads, cpus, at_cpus: total(cpus), cap, source })
    }

    /// These caps with the run cap `max_runs`.
    pub(crate) fn limits(&self, max_runs: u64) -> crate::spec::Limits {
        crate::spec::Limits {
            max_runs,
            max_trials: self.max_trials,
            max_table_bytes: self.max_table_bytes,
            max_quadrature: self.max_quadrature,
        }
    }
}

/// The most quadrature evaluations `--max-quadrature` allows: about 1.5 days of table build on
/// 2 cores (the default, 10^10, is about two minutes); beyond, a build would run for weeks with
/// nothing to show.
const QUADRATURE_CEILING: u64 = 10_000_000_000_000;

/// [`positive_arg`] at most [`QUADRATURE_CEILING`].
fn quadrature_arg(s: &str) -> std::result::Result<u64, String> {
    match positive_arg::<u64>(s)? {
        n if n > QUADRATURE_CEILING => {
            Err(format!("{s} is beyond the ceiling of 1e13 evaluations (about 1.5 days of table build on 2 cores)"))
        }
        n => Ok(n),
    }
}

/// A whole number >= 1 (negative ones and 0 get this message, not clap's "unexpected
/// argument").
fn positive_arg<T: std::str::FromStr + TryFrom<u64>>(s: &str) -> std::result::Result<T, String> {
    match s.trim().parse::<u64>() {
        Ok(n) if n >= 1 => T::try_from(n).map_err(|_| format!("{s} is too large")),
        _ => Err(format!("must be a whole number >= 1 (got {s})")),
    }
}

/// A whole number >= 0 (negative ones get this message, not clap's "unexpected argument").
fn whole_arg(s: &str) -> std::result::Result<u64, String> {
    s.trim().parse::<u64>().map_err(|_| format!("must be a whole number from 0 to {} (got {s})", u64::MAX))
}

/// A share: a finite number above 0 and at most 1.
fn share_arg(s: &str) -> std::result::Result<f64, String> {
    match s.trim().parse::<f64>() {
        Ok(x) if x > 0.0 && x <= 1.0 => Ok(x),
        _ => Err(format!("must be a number above 0 and at most 1 (got {s})")),
    }
}

#[derive(Debug, Args)]
pub(crate) struct SlurmArgs {
    /// The sweep spec (TOML), for example sweeps/paper-1d.toml.
    pub(crate) spec: PathBuf,
    /// Grow the sweep in --out into SPEC's (as `sweep --extend`): the chunks whose runs the
    /// folder has are written now, and the array runs only the shards with chunks left. A map
    /// grows as `sweep --extend` grows it (its rounds kept), and submit.sh runs its chain on.
    #[arg(long)]
    pub(crate) extend: bool,
    /// Shards of the sweep, one array task each (several per task beyond --max-array-size).
    #[arg(long, allow_negative_numbers = true, value_parser = whole_arg)]
    pub(crate) tasks: u64,
    /// Sweep folder, on a filesystem every node sees: new, empty, or holding this same sweep.
    #[arg(long)]
    pub(crate) out: PathBuf,
    /// Slurm partition of the jobs [default: the site's].
    #[arg(long)]
    pub(crate) partition: Option<String>,
    /// Time limit of each job, in sbatch's format (e.g. 30, 2:00:00, 1-00:00:00) [default: the
    /// partition's].
    #[arg(long)]
    pub(crate) time: Option<String>,
    /// CPUs of each task, which is also its number of worker threads [default: 1].
    #[arg(long, allow_negative_numbers = true, value_parser = whole_arg)]
    pub(crate) cpus_per_task: Option<u64>,
    /// Run at most K array tasks at once (`--array=0-(N-1)%K`) [default: no limit].
    #[arg(long, value_name = "K", allow_negative_numbers = true, value_parser = whole_arg)]
    pub(crate) max_parallel: Option<u64>,
    /// The site's MaxArraySize (`scontrol show config | grep MaxArraySize`): array indices stay
    /// below it, and with more tasks each array task runs several shards.
    #[arg(long, value_name = "M", default_value_t = crate::slurm::DEFAULT_MAX_ARRAY_SIZE, allow_negative_numbers = true, value_parser = whole_arg)]
    pub(crate) max_array_size: u64,
    /// The crossanchor binary the jobs run [default: this one].
    #[arg(long)]
    pub(crate) bin: Option<PathBuf>,
    /// Override a spec value, KEY=VALUE with a dotted key (repeatable), as for `sweep`; the
    /// jobs run DIR/spec.toml, the spec with the overrides applied.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub(crate) set: Vec<String>,
    /// Refuse grids with more runs (points x replicates) than this.
    #[arg(long, default_value_t = crate::spec::DEFAULT_MAX_RUNS, allow_negative_numbers = true, value_parser = positive_arg::<u64>)]
    pub(crate) max_runs: u64,
}

#[derive(Debug, Subcommand)]
pub(crate) enum BodyCommand {
    /// Print the co-occurrence structure, the ground truth and the cue nodes.
    #[command(after_help = "Example:\n  crossanchor body show arm2d --set link_radius=0.02")]
    Show(BodyArgs),
    /// Write the event table as CSV `i,j,p` (j = -1: a touch without occlusion), or with
    /// --folder a whole table body (body.toml, events.csv, truth.csv) that runs as this body.
    #[command(
        after_help = "Example:\n  crossanchor body table slide1d --out table.csv --truth truth.csv\n  crossanchor body table arm2d --folder bodies/my-arm2d"
    )]
    Table {
        #[command(flatten)]
        body: BodyArgs,
        /// Output CSV file.
        #[arg(long, required_unless_present = "folder")]
        out: Option<PathBuf>,
        /// Also write the ground truth as CSV `t_node,o_node`.
        #[arg(long)]
        truth: Option<PathBuf>,
        /// Write a table body folder (new or empty) instead: `[body] kind = "table"` with its
        /// path gives the same runs as this body.
        #[arg(long, conflicts_with_all = ["out", "truth"])]
        folder: Option<PathBuf>,
        /// Replace existing output files.
        #[arg(long)]
        force: bool,
    },
    /// Make a table body from a recorded event log (the `learn` format): p(i, j) = the rows of
    /// touches at i with an occlusion at j (j = -1: none) over the trials the log covers.
    #[command(
        after_help = "Example:\n  crossanchor body import log.csv --nt 10 --no 10 --trials 4000 --out bodies/from-log"
    )]
    Import(ImportArgs),
}

/// `crossanchor body import`.
#[derive(Debug, Args)]
pub(crate) struct ImportArgs {
    /// Event log, CSV with header trial,t_node,o_node (as for `learn`).
    pub(crate) log: PathBuf,
    /// The double-touching trials the log covers (its rows and the trials without a logged
    /// touch); the log's trial column numbers only the logged ones, so it cannot tell.
    #[arg(long, allow_negative_numbers = true, value_parser = positive_arg::<u64>)]
    pub(crate) trials: Option<u64>,
    /// Double-touching nodes N_t of the log.
    #[arg(long, allow_negative_numbers = true, value_parser = node_count_arg)]
    pub(crate) nt: usize,
    /// Self-occlusion nodes N_o of the log.
    #[arg(long, allow_negative_numbers = true, value_parser = node_count_arg)]
    pub(crate) no: usize,
    /// Ground truth, CSV t_node,o_node [default: none, an empty truth file: the runs then
    /// measure no binding].
    #[arg(long)]
    pub(crate) truth: Option<PathBuf>,
    /// The built-in body whose layer grids the folder records as its topology [default:
    /// slide1d, a line of nodes per layer].
    #[arg(long)]
    pub(crate) layout: Option<BodyKind>,
    /// The body's name [default: the log's file name].
    #[arg(long)]
    pub(crate) name: Option<String>,
    /// Output folder (new or empty).
    #[arg(long)]
    pub(crate) out: PathBuf,
}

/// Which body, its node counts and its geometry.
#[derive(Debug, Args, Clone)]
pub(crate) struct BodyArgs {
    /// Body: slide1d (§5.1), arm2d (§5.2), or table (with --body-path).
    #[arg(value_name = "BODY")]
    pub(crate) body: BodyKind,
    #[command(flatten)]
    pub(crate) geometry: GeometryArgs,
    /// Candidate threshold of the cue analysis: a co-occurrence counts as a candidate when at
    /// least this share of the node's strongest one.
    #[arg(long, default_value_t = crate::body::CUE_THRESHOLD, allow_negative_numbers = true, value_parser = share_arg)]
    pub(crate) cue_threshold: f64,
}

impl BodyArgs {
    pub(crate) fn spec(&self) -> Result<BodySpec> {
        self.geometry.spec(self.body)
    }
}

/// A body's node counts and geometry parameters, shared by `body` and `run`.
#[derive(Debug, Args, Clone)]
pub(crate) struct GeometryArgs {
    /// Double-touching nodes N_t [default: the body's paper size, 10 for slide1d, 25 for arm2d].
    #[arg(long, allow_negative_numbers = true, value_parser = node_count_arg)]
    pub(crate) nt: Option<usize>,
    /// Self-occlusion nodes N_o [default: the body's paper size, as N_t's].
    #[arg(long, allow_negative_numbers = true, value_parser = node_count_arg)]
    pub(crate) no: Option<usize>,
    /// Set a geometry parameter, KEY=VALUE (repeatable); `crossanchor body show BODY` lists them.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub(crate) set: Vec<String>,
    /// Refuse bodies whose event table needs more quadrature evaluations than this (see the
    /// body's `resolution`); at most 10^13 (about 1.5 days on 2 cores).
    #[arg(long, default_value_t = crate::spec::DEFAULT_MAX_QUADRATURE, allow_negative_numbers = true, value_parser = quadrature_arg)]
    pub(crate) max_quadrature: u64,
    /// A table body's folder or body.toml (with body `table`).
    #[arg(long, value_name = "PATH")]
    pub(crate) body_path: Option<PathBuf>,
}

impl GeometryArgs {
    /// The spec of a `kind` body with these node counts and parameters (a table body: read
    /// from --body-path).
    pub(crate) fn spec(&self, kind: BodyKind) -> Result<BodySpec> {
        match (&self.body_path, kind) {
            (Some(p), BodyKind::Table) => {
                if let Some(key) = [(self.nt.is_some(), "nt"), (self.no.is_some(), "no")].iter().find(|f| f.0) {
                    return Err(crate::body::table_key(key.1));
                }
                if let Some(s) = self.set.first() {
                    return Err(crate::body::table_key(&parse_assignment(s)?.0));
                }
                return Ok(BodySpec::from_table(crate::body::tablebody::load(p)?));
            }
            (None, BodyKind::Table) => {
                return Err(Error::config("--body-path", "missing: a table body is read from --body-path DIR"));
            }
            (Some(_), _) => {
                return Err(Error::config("--body-path", format!("only a table body is read from files, not {kind}")));
            }
            (None, _) => {}
        }
        let mut spec = BodySpec::new(kind);
        if let Some(n) = self.nt {
            spec.nt = n;
        }
        if let Some(n) = self.no {
            spec.no = n;
        }
        for s in &self.set {
            let (k, v) = parse_assignment(s)?;
            let x: f64 =
                v.parse().map_err(|_| Error::config(format!("body.{k}"), format!("expected a number, got {v:?}")))?;
            spec.set(&k, x)?;
        }
        let limits = crate::spec::Limits { max_quadrature: self.max_quadrature, ..crate::spec::Limits::DEFAULT };
        crate::spec::check_quadrature("body.resolution", &spec, &limits)?;
        Ok(spec)
    }
}

/// A node count flag: a whole number from 1 to [`MAX_NODES`] (negative ones get this message,
/// not clap's "unexpected argument").
fn node_count_arg(s: &str) -> std::result::Result<usize, String> {
    match s.trim().parse::<i64>() {
        Ok(n) if (1..=MAX_NODES as i64).contains(&n) => Ok(n as usize),
        _ => Err(format!("must be a whole number from 1 to {MAX_NODES} (got {s})")),
    }
}

/// Learner options; unset options keep the paper's §5.1 defaults. One flag per parameter of
/// [`crate::learner::params::PARAMS`], with its help and default from there.
#[derive(Debug, Clone, Default)]
pub(crate) struct LearnerArgs {
    options: LearnerOptions,
}

impl LearnerArgs {
    /// Applies the set options onto `base` and validates the result.
    pub(crate) fn apply(&self, base: LearnerParams) -> Result<LearnerParams> {
        self.options.apply(base)
    }
}

/// A learner flag's value: a number, or a name its parameter parses (else that parameter's
/// one-line error).
fn learner_value(p: &'static Param, s: &str) -> std::result::Result<Value, Box<dyn std::error::Error + Send + Sync>> {
    let v = if p.is_number() { Value::Num(s.trim().parse::<f64>()?) } else { Value::Str(s.to_string()) };
    p.set(&mut LearnerOptions::default(), p.path, &v)?;
    Ok(v)
}

impl clap::Args for LearnerArgs {
    fn augment_args(cmd: clap::Command) -> clap::Command {
        PARAMS.iter().fold(cmd, |cmd, p| {
            cmd.arg(
                clap::Arg::new(p.key)
                    .long(p.flag)
                    .help(p.help_with_default())
                    .allow_negative_numbers(p.is_number())
                    .value_parser(move |s: &str| learner_value(p, s)),
            )
        })
    }

    fn augment_args_for_update(cmd: clap::Command) -> clap::Command {
        Self::augment_args(cmd)
    }
}

impl clap::FromArgMatches for LearnerArgs {
    fn from_arg_matches(m: &clap::ArgMatches) -> std::result::Result<Self, clap::Error> {
        let mut a = LearnerArgs::default();
        a.update_from_arg_matches(m)?;
        Ok(a)
    }

    fn update_from_arg_matches(&mut self, m: &clap::ArgMatches) -> std::result::Result<(), clap::Error> {
        for p in &PARAMS {
            if let Some(v) = m.get_one::<Value>(p.key) {
                // The value parser took it already, so it sets.
                p.set(&mut self.options, p.path, v)
                    .map_err(|e| clap::Error::raw(ErrorKind::ValueValidation, format!("{e}\n")))?;
            }
        }
        Ok(())
    }
}

#[derive(Debug, Args)]
pub(crate) struct LearnArgs {
    /// Event log, CSV with header trial,t_node,o_node (o_node empty: no occlusion detected).
    #[arg(long)]
    pub(crate) events: PathBuf,
    /// Double-touching nodes N_t of the log.
    #[arg(long, allow_negative_numbers = true, value_parser = node_count_arg)]
    pub(crate) nt: usize,
    /// Self-occlusion nodes N_o of the log.
    #[arg(long, allow_negative_numbers = true, value_parser = node_count_arg)]
    pub(crate) no: usize,
    #[command(flatten)]
    pub(crate) learner: LearnerArgs,
    /// Body whose posture quantisation gives each layer's neighbours (for --adapt topographic);
    /// the events still come from the log [default: slide1d].
    #[arg(long)]
    pub(crate) body: Option<BodyKind>,
    /// Ground truth, CSV t_node,o_node; needed for the error curve.
    #[arg(long)]
    pub(crate) truth: Option<PathBuf>,
    /// Write weights.csv (and curve.csv with --truth, sigma.csv with --adapt) into this new or
    /// empty folder instead of printing the weights.
    #[arg(long)]
    pub(crate) out: Option<PathBuf>,
}

#[derive(Debug, Args)]
pub(crate) struct RunArgs {
    /// Body: slide1d, arm2d, or table (with --body-path) [default: slide1d].
    #[arg(long)]
    pub(crate) body: Option<BodyKind>,
    #[command(flatten)]
    pub(crate) geometry: GeometryArgs,
    #[arg(long, allow_negative_numbers = true, value_parser = positive_arg::<u64>,
        help = format!("Double-touching trials [default: {}].", crate::plan::DEFAULT_TRIALS))]
    pub(crate) trials: Option<u64>,
    /// Refuse runs of more trials than this.
    #[arg(long, default_value_t = crate::spec::DEFAULT_MAX_TRIALS, allow_negative_numbers = true, value_parser = positive_arg::<u64>)]
    pub(crate) max_trials: u64,
    /// Refuse a run whose estimated peak memory (its event table, W and its copy, or W alone where
    /// a skin-scale arm2d run keeps one, and the curve; --out writes its event log trial by trial)
    /// is beyond this many bytes [default: 90% of the memory the machine has available].
    #[arg(long, allow_negative_numbers = true, value_parser = positive_arg::<u64>)]
    pub(crate) max_memory: Option<u64>,
    /// Seed of the run [default: 1].
    #[arg(long, allow_negative_numbers = true, value_parser = whole_arg)]
    pub(crate) seed: Option<u64>,
    #[command(flatten)]
    pub(crate) learner: LearnerArgs,
    /// Evaluate the geometry on every trial (direct mode) instead of sampling the event table.
    #[arg(long)]
    pub(crate) direct: bool,
    /// Take body, learner and run length from a sweep spec (TOML) instead of the body and trial
    /// flags: grid point `--point` and replicate `--replicate` of that sweep, with the sweep's
    /// own seed for it (of an adaptive map, a point of its coarse grid, run as the map's round 0
    /// ran it). Learner flags (--sigma, --eta, ...) and --seed given with it override the
    /// point's values; the first line printed shows the values run.
    #[arg(long, conflicts_with_all = ["body", "nt", "no", "set", "trials", "body_path"])]
    pub(crate) spec: Option<PathBuf>,
    /// Grid point of `--spec` to run.
    #[arg(long, default_value_t = 0, requires = "spec", allow_negative_numbers = true, value_parser = whole_arg)]
    pub(crate) point: u64,
    /// Replicate of `--spec` to run.
    #[arg(long, default_value_t = 0, requires = "spec", allow_negative_numbers = true, value_parser = whole_arg)]
    pub(crate) replicate: u64,
    /// Also write the run into this new or empty folder: curve.csv, weights.csv (final W),
    /// truth.csv, events.csv (every trial it ran, the `learn` format) and replay.sh, the `learn`
    /// command that replays events.csv into the same weights.
    #[arg(long)]
    pub(crate) out: Option<PathBuf>,
}
