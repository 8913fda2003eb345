//! The command line: raw clap arguments, turned into validated, typed configurations before any
//! work starts.

use crate::body::{BodyKind, BodySpec, params::parse_assignment};
use crate::error::{Error, Result};
use crate::learner::LearnerParams;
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
    pub command: Command,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Inspect a robot body: its co-occurrence structure, ground truth, cue nodes and event table.
    #[command(subcommand)]
    Body(BodyCommand),
    /// Run the learner on a logged event CSV (trial,t_node,o_node) from a real robot.
    Learn(LearnArgs),
    /// One seeded simulated run, configured by flags or by a spec file.
    Run(RunArgs),
    /// Run a sweep spec (grid points x replicates) in parallel into Parquet tables.
    Sweep(SweepArgs),
    /// Write a Slurm job array (sweep.sbatch), its merge job and submit.sh for a sweep.
    Slurm(SlurmArgs),
    /// Reproduce the paper: run every sweep of sweeps/ into DIR (skipping complete ones), report
    /// each, and write DIR/SUMMARY.md with each claim of the paper next to what we measured.
    Reproduce {
        /// Output folder.
        #[arg(long, default_value = "results")]
        out: PathBuf,
        /// No progress bars.
        #[arg(long)]
        quiet: bool,
    },
    /// Measure the engine's throughput on this machine and print it as a table.
    Bench {
        /// A short version, well under a minute on 2 cores.
        #[arg(long)]
        quick: bool,
        /// Also write the table, with the machine it ran on, to this Markdown file.
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Build the final tables of a sweep folder from its chunk parts.
    Merge {
        /// The sweep folder.
        dir: PathBuf,
    },
    /// Write PNG figures and REPORT.md for a sweep folder.
    Report {
        /// The sweep folder.
        dir: PathBuf,
    },
}

#[derive(Debug, Args)]
pub struct SweepArgs {
    /// The sweep spec (TOML), for example sweeps/paper-1d.toml.
    pub spec: PathBuf,
    /// Output folder: new, empty, or holding this same sweep.
    #[arg(long)]
    pub out: PathBuf,
    /// Override a spec value, KEY=VALUE with a dotted key (repeatable), e.g. --set replicates=10
    /// or --set 'grid."learner.sigma"=[0.3,0.5]'.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// Continue an interrupted sweep: run only the missing chunks.
    #[arg(long)]
    pub resume: bool,
    /// Run only shard K of N (K/N, K from 0 to N-1), or `auto` to read it from Slurm's
    /// SLURM_ARRAY_TASK_ID and SLURM_ARRAY_TASK_COUNT.
    #[arg(long)]
    pub shard: Option<String>,
    /// Worker threads [default: all cores; SLURM_CPUS_PER_TASK with --shard auto].
    #[arg(long)]
    pub threads: Option<usize>,
    /// Refuse grids with more runs (points x replicates) than this.
    #[arg(long, default_value_t = crate::spec::DEFAULT_MAX_RUNS)]
    pub max_runs: u64,
    /// No progress bar or summary line.
    #[arg(long)]
    pub quiet: bool,
}

#[derive(Debug, Args)]
pub struct SlurmArgs {
    /// The sweep spec (TOML), for example sweeps/paper-1d.toml.
    pub spec: PathBuf,
    /// Shards of the sweep, one array task each (several per task beyond --max-array-size).
    #[arg(long)]
    pub tasks: u64,
    /// Sweep folder, on a filesystem every node sees: new, empty, or holding this same sweep.
    #[arg(long)]
    pub out: PathBuf,
    /// Slurm partition of the jobs [default: the site's].
    #[arg(long)]
    pub partition: Option<String>,
    /// Time limit of each job, in sbatch's format (e.g. 30, 2:00:00, 1-00:00:00) [default: the
    /// partition's].
    #[arg(long)]
    pub time: Option<String>,
    /// CPUs of each task, which is also its number of worker threads [default: 1].
    #[arg(long)]
    pub cpus_per_task: Option<u64>,
    /// Run at most K array tasks at once (`--array=0-(N-1)%K`) [default: no limit].
    #[arg(long, value_name = "K")]
    pub max_parallel: Option<u64>,
    /// The site's MaxArraySize (`scontrol show config | grep MaxArraySize`): array indices stay
    /// below it, and with more tasks each array task runs several shards.
    #[arg(long, value_name = "M", default_value_t = crate::slurm::DEFAULT_MAX_ARRAY_SIZE)]
    pub max_array_size: u64,
    /// The crossanchor binary the jobs run [default: this one].
    #[arg(long)]
    pub bin: Option<PathBuf>,
    /// Override a spec value, KEY=VALUE with a dotted key (repeatable), as for `sweep`; the
    /// jobs run DIR/spec.toml, the spec with the overrides applied.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// Refuse grids with more runs (points x replicates) than this.
    #[arg(long, default_value_t = crate::spec::DEFAULT_MAX_RUNS)]
    pub max_runs: u64,
}

#[derive(Debug, Subcommand)]
pub enum BodyCommand {
    /// Print the co-occurrence structure, the ground truth and the cue nodes.
    Show(BodyArgs),
    /// Write the event table as CSV `i,j,p` (j = -1: a touch without occlusion).
    Table {
        #[command(flatten)]
        body: BodyArgs,
        /// Output CSV file.
        #[arg(long)]
        out: PathBuf,
        /// Also write the ground truth as CSV `t_node,o_node`.
        #[arg(long)]
        truth: Option<PathBuf>,
        /// Replace existing output files.
        #[arg(long)]
        force: bool,
    },
}

/// Which body, its node counts and its geometry.
#[derive(Debug, Args, Clone)]
pub struct BodyArgs {
    /// Body: slide1d (§5.1) or arm2d (§5.2).
    #[arg(value_name = "BODY")]
    pub body: String,
    /// Double-touching nodes N_t [default: 10 for slide1d, 25 for arm2d].
    #[arg(long, allow_negative_numbers = true)]
    pub nt: Option<f64>,
    /// Self-occlusion nodes N_o [default: as N_t's default].
    #[arg(long, allow_negative_numbers = true)]
    pub no: Option<f64>,
    /// Set a geometry parameter, KEY=VALUE (repeatable); `crossanchor body show BODY` lists them.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// Candidate threshold of the cue analysis: a co-occurrence counts as a candidate when at
    /// least this share of the node's strongest one.
    #[arg(long, default_value_t = crate::body::CUE_THRESHOLD)]
    pub cue_threshold: f64,
}

impl BodyArgs {
    pub fn spec(&self) -> Result<BodySpec> {
        body_spec(&self.body, self.nt, self.no, &self.set)
    }
}

/// Builds a body spec from a name, node counts and `KEY=VALUE` overrides.
pub fn body_spec(name: &str, nt: Option<f64>, no: Option<f64>, set: &[String]) -> Result<BodySpec> {
    let kind: BodyKind = name.parse()?;
    let mut spec = BodySpec::new(kind);
    if let Some(n) = nt {
        spec.set("nt", n)?;
    }
    if let Some(n) = no {
        spec.set("no", n)?;
    }
    for s in set {
        let (k, v) = parse_assignment(s)?;
        let x: f64 =
            v.parse().map_err(|_| Error::config(format!("body.{k}"), format!("expected a number, got {v:?}")))?;
        spec.set(&k, x)?;
    }
    Ok(spec)
}

/// Learner options; unset options keep the paper's §5.1 defaults.
#[derive(Debug, Args, Clone, Default)]
pub struct LearnerArgs {
    /// Learning rule: self-decay, winner-delta or hebbian [default: self-decay].
    #[arg(long)]
    pub rule: Option<String>,
    /// Learning rate eta (eq. 3) [default: 0.1].
    #[arg(long, allow_negative_numbers = true)]
    pub eta: Option<f64>,
    /// Competition coefficient eta_t of the double-touching layer (eq. 5) [default: 0.5].
    #[arg(long, allow_negative_numbers = true)]
    pub eta_t: Option<f64>,
    /// Competition coefficient eta_o of the self-occlusion layer (eq. 5) [default: 0.5].
    #[arg(long, allow_negative_numbers = true)]
    pub eta_o: Option<f64>,
    /// Anchoring width sigma, sets both sigma_t and sigma_o (eq. 4) [default: 1.0].
    #[arg(long, allow_negative_numbers = true)]
    pub sigma: Option<f64>,
    /// Anchoring width sigma_t [default: 1.0].
    #[arg(long, allow_negative_numbers = true)]
    pub sigma_t: Option<f64>,
    /// Anchoring width sigma_o [default: 1.0].
    #[arg(long, allow_negative_numbers = true)]
    pub sigma_o: Option<f64>,
    /// Touches without a detected occlusion: skip (no update) or decay (row moves by -eta w)
    /// [default: skip].
    #[arg(long)]
    pub no_occlusion: Option<String>,
    /// Initial weights: zero, or uniform:SCALE for uniform random weights in [0, SCALE) from the
    /// run's own init stream [default: zero].
    #[arg(long)]
    pub init: Option<String>,
}

impl LearnerArgs {
    /// Applies the set options onto `base` and validates the result.
    pub fn apply(&self, mut p: LearnerParams) -> Result<LearnerParams> {
        if let Some(r) = &self.rule {
            p.rule = r.parse()?;
        }
        if let Some(v) = self.eta {
            p.eta = v;
        }
        if let Some(v) = self.eta_t {
            p.eta_t = v;
        }
        if let Some(v) = self.eta_o {
            p.eta_o = v;
        }
        if let Some(v) = self.sigma {
            if !(v > 0.0) {
                return Err(Error::config("learner.sigma", format!("must be a finite number > 0 (got {v})")));
            }
            p.sigma_t = v;
            p.sigma_o = v;
        }
        if let Some(v) = self.sigma_t {
            p.sigma_t = v;
        }
        if let Some(v) = self.sigma_o {
            p.sigma_o = v;
        }
        if let Some(v) = &self.no_occlusion {
            p.no_occlusion = v.parse()?;
        }
        if let Some(v) = &self.init {
            p.init = v.parse()?;
        }
        p.validate()
    }
}

#[derive(Debug, Args)]
pub struct LearnArgs {
    /// Event log, CSV with header trial,t_node,o_node (o_node empty: no occlusion detected).
    #[arg(long)]
    pub events: PathBuf,
    /// Double-touching nodes N_t of the log.
    #[arg(long, allow_negative_numbers = true)]
    pub nt: f64,
    /// Self-occlusion nodes N_o of the log.
    #[arg(long, allow_negative_numbers = true)]
    pub no: f64,
    #[command(flatten)]
    pub learner: LearnerArgs,
    /// Ground truth, CSV t_node,o_node; needed for the error curve.
    #[arg(long)]
    pub truth: Option<PathBuf>,
    /// Write weights.csv (and curve.csv with --truth) into this new or empty folder instead of
    /// printing the weights.
    #[arg(long)]
    pub out: Option<PathBuf>,
}

#[derive(Debug, Args)]
pub struct RunArgs {
    /// Body: slide1d or arm2d [default: slide1d].
    #[arg(long)]
    pub body: Option<String>,
    /// Double-touching nodes N_t [default: the body's paper size].
    #[arg(long, allow_negative_numbers = true)]
    pub nt: Option<f64>,
    /// Self-occlusion nodes N_o [default: the body's paper size].
    #[arg(long, allow_negative_numbers = true)]
    pub no: Option<f64>,
    /// Set a geometry parameter KEY=VALUE (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// Double-touching trials [default: 4000].
    #[arg(long)]
    pub trials: Option<u64>,
    /// Seed of the run [default: 1].
    #[arg(long)]
    pub seed: Option<u64>,
    #[command(flatten)]
    pub learner: LearnerArgs,
    /// Evaluate the geometry on every trial (direct mode) instead of sampling the event table.
    #[arg(long)]
    pub direct: bool,
    /// Take body, learner and run length from a sweep spec (TOML) instead of flags: grid point
    /// `--point` and replicate `--replicate` of that sweep, with the sweep's own seed for it.
    #[arg(long, conflicts_with_all = ["body", "nt", "no", "set", "trials"])]
    pub spec: Option<PathBuf>,
    /// Grid point of `--spec` to run.
    #[arg(long, default_value_t = 0, requires = "spec")]
    pub point: u64,
    /// Replicate of `--spec` to run.
    #[arg(long, default_value_t = 0, requires = "spec")]
    pub replicate: u64,
}
