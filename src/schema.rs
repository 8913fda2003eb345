//! The sweep folder's layout and the Parquet schema of every table, in one place. Parameter
//! columns are named by their dotted spec path (`learner.sigma`, `body.nt`, ...).
//!
//! A sweep folder holds `manifest.toml`, the merged tables below (`<table>.parquet`), and, until
//! and after the merge, `parts/`: one folder `parts/cNNNNNN` per finished chunk (NNNNNN its
//! number, six digits), holding that chunk's rows of the four per-run tables as
//! `<table>.parquet` and a `chunk.toml` with the spec hash and the chunk number. A chunk is
//! written into `parts/.tmp-cNNNNNN-<pid>` and renamed into place when complete. `shards/of-N`
//! records that the sweep was split into `N` shards.
//!
//! | file | one row per | columns |
//! |---|---|---|
//! | `runs.parquet` | run | `point` u32, `replicate` u32, `seed` u64, parameter columns, `status` str (`converged`/`not_converged`/`diverged`), `final_errors` u32?, `first_zero_trial` u64?, `settle_trial` u64?, `mapping_accuracy` f64?, `trials` u64, `events` u64 |
//! | `points.parquet` | grid point | `point`, parameter columns, `runs` u32, `converged` u32, `diverged` u32, `success_rate`, `success_lo`, `success_hi` (Wilson 95%), `settle_trial_{mean,p10,p50,p90}` f64?, `final_errors_{mean,p10,p50,p90}` f64?, `mapping_accuracy_mean` f64? |
//! | `curves.parquet` | (run, curve trial) | `point`, `replicate`, `trial` u64, `errors` u32 |
//! | `curve_summary.parquet` | (point, trial) | `point`, `trial`, `runs` u32, `error_{mean,sd,min,p10,p50,p90,max}` (f64) |
//! | `snapshots.parquet` | weight | `point`, `replicate`, `trial`, `i` u32, `j` u32, `w` f64 |
//! | `bindings.parquet` | true pair | `point`, `replicate`, `i` u32, `j` u32, `binding_trial` u64? |
//!
//! The parameter columns are every parameter of a point, swept or not: the swept paths first,
//! then `body.kind`, `body.nt`, `body.no`, the body's geometry `body.<name>`, every learner
//! parameter `learner.<key>` (`learner.sigma` only when swept: it is `learner.sigma_t` and
//! `learner.sigma_o`), `run.trials`. `crossanchor schema` lists every column with its unit.
//!
//! A sweep where some point adapts its widths (`learner.adapt` other than `none`, in
//! `[learner]` or as an axis) records them too: `runs` gains `final_sigma_t`, `final_sigma_o`
//! f64 after `events`;
//! `curves` gains `sigma_t`, `sigma_o` f64 (each layer's width after that trial), and
//! `curve_summary` gains `sigma_t_{mean,p10,p50,p90}`, `sigma_o_{...}` (f64). Other sweeps' tables
//! have none of these columns, exactly as before adaptation existed. Where some point also
//! steers its competition coefficients (`learner.adapt = "competitive"`), `runs` gains
//! `final_eta_t`, `final_eta_o` after the widths and `curves` `eta_t`, `eta_o` after its widths.
//!
//! A map folder (see `crate::map`) holds `manifest.toml` (`kind = "map"`), `rounds/NNN/` (one
//! sweep folder per round, its `point` the round's own index) and these tables:
//!
//! | file | one row per | columns |
//! |---|---|---|
//! | `runs.parquet` | run | as a sweep's, `point` the finest-grid index and `replicate` over all rounds, then `round` u32 |
//! | `points.parquet` | measured point | as a sweep's (interval at the map's confidence), then `round` u32 (first measured), `decided` bool |
//! | `map.parquet` | finest-grid point | `point`, axis columns, `measured` bool, `runs` u32, `success_rate` (measured, or interpolated in its cell), `class` str (`above`/`below`/`undecided`) |
//! | `boundary.parquet` | finest cell on the contour | `cell` u32, `<axis>_lo`, `<axis>_hi` per axis, `crossing` bool, `above_lo`, `above_hi`, `below_lo`, `below_hi` f64? |
//!
//! Parameter columns are Float64, except `body.nt`, `body.no`, `run.trials` and `run.early_stop` (Int64) and
//! `body.kind`, `learner.rule`, `learner.no_occlusion`, `learner.init` (String). Every file
//! carries metadata: `crossanchor.spec_hash`, `crossanchor.engine_version`,
//! `crossanchor.git_commit`, `crossanchor.rng`, and a folder's final tables `crossanchor.spec`
//! (the spec's text), both in the file's key-value metadata and as the Arrow schema's own (what
//! `pyarrow.parquet.read_schema(f).metadata` and polars show). No run date: a resumed or
//! repaired folder must write its tables byte for byte as the first run did.

/// The manifest of a sweep folder (TOML).
pub(crate) const MANIFEST: &str = "manifest.toml";
/// Chunk parts: `parts/cNNNNNN/<table>.parquet` and `parts/cNNNNNN/chunk.toml`.
pub(crate) const PARTS_DIR: &str = "parts";
/// A chunk folder's stamp: its spec hash and chunk number (TOML).
pub(crate) const CHUNK_STAMP: &str = "chunk.toml";
/// The shard counts a sweep was split into, as empty files `shards/of-N`.
pub(crate) const SHARDS_DIR: &str = "shards";

pub const RUNS: &str = "runs";
pub const POINTS: &str = "points";
pub const CURVES: &str = "curves";
pub const CURVE_SUMMARY: &str = "curve_summary";
pub const SNAPSHOTS: &str = "snapshots";
pub const BINDINGS: &str = "bindings";
/// A map's tables (see `crate::map::tables`).
pub(crate) const MAP: &str = "map";
pub(crate) const BOUNDARY: &str = "boundary";

/// The per-run tables written as chunk parts; `points` and `curve_summary` are aggregated from
/// them at merge.
pub(crate) const PART_TABLES: [&str; 4] = [RUNS, CURVES, SNAPSHOTS, BINDINGS];

pub(crate) const META_SPEC_HASH: &str = "crossanchor.spec_hash";
pub(crate) const META_ENGINE: &str = "crossanchor.engine_version";
pub(crate) const META_COMMIT: &str = "crossanchor.git_commit";
pub(crate) const META_RNG: &str = "crossanchor.rng";
/// The spec's text (the recorded, canonical one), in the final tables of a folder.
pub(crate) const META_SPEC: &str = "crossanchor.spec";
pub(crate) const RNG_NAME: &str = "Xoshiro256PlusPlus; run seed = mix(mix(mix(spec_seed) ^ point_key) ^ replicate), mix = SplitMix64 finaliser, point_key = first 8 bytes (LE) of SHA-256 of the point's sorted `path=f64:BITS` / `path=str:TEXT` lines";

/// Column names, used by every writer and reader of the tables (never as literals elsewhere).
pub mod col {
    pub const POINT: &str = "point";
    pub(crate) const REPLICATE: &str = "replicate";
    pub(crate) const SEED: &str = "seed";
    pub const STATUS: &str = "status";
    pub const FINAL_ERRORS: &str = "final_errors";
    pub const FIRST_ZERO_TRIAL: &str = "first_zero_trial";
    pub const SETTLE_TRIAL: &str = "settle_trial";
    pub(crate) const MAPPING_ACCURACY: &str = "mapping_accuracy";
    pub const TRIALS: &str = "trials";
    pub(crate) const EVENTS: &str = "events";
    pub(crate) const RUNS: &str = "runs";
    pub(crate) const CONVERGED: &str = "converged";
    pub(crate) const DIVERGED: &str = "diverged";
    pub const SUCCESS_RATE: &str = "success_rate";
    pub const SUCCESS_LO: &str = "success_lo";
    pub const SUCCESS_HI: &str = "success_hi";
    pub(crate) const MEAN_MAPPING_ACCURACY: &str = "mapping_accuracy_mean";
    pub const TRIAL: &str = "trial";
    pub const ERRORS: &str = "errors";
    /// The prefix of `curve_summary`'s statistics of the matching error: `error_mean`, ...
    pub(crate) const ERROR: &str = "error";
    pub(crate) const MEAN: &str = "mean";
    pub(crate) const SD: &str = "sd";
    pub(crate) const MIN: &str = "min";
    pub(crate) const P10: &str = "p10";
    pub const P50: &str = "p50";
    pub(crate) const P90: &str = "p90";
    pub(crate) const MAX: &str = "max";
    pub(crate) const I: &str = "i";
    pub(crate) const J: &str = "j";
    pub(crate) const W: &str = "w";
    pub(crate) const BINDING_TRIAL: &str = "binding_trial";
    pub(crate) const SIGMA_T: &str = "sigma_t";
    pub(crate) const SIGMA_O: &str = "sigma_o";
    pub(crate) const FINAL_SIGMA_T: &str = "final_sigma_t";
    pub(crate) const FINAL_SIGMA_O: &str = "final_sigma_o";
    pub(crate) const ETA_T: &str = "eta_t";
    pub(crate) const ETA_O: &str = "eta_o";
    pub(crate) const FINAL_ETA_T: &str = "final_eta_t";
    pub(crate) const FINAL_ETA_O: &str = "final_eta_o";
    // A map's columns.
    pub(crate) const ROUND: &str = "round";
    pub(crate) const DECIDED: &str = "decided";
    pub(crate) const MEASURED: &str = "measured";
    pub(crate) const CLASS: &str = "class";
    pub(crate) const CELL: &str = "cell";
    pub(crate) const CROSSING: &str = "crossing";
    pub(crate) const LO: &str = "lo";
    pub(crate) const HI: &str = "hi";
    pub(crate) const ABOVE_LO: &str = "above_lo";
    pub(crate) const ABOVE_HI: &str = "above_hi";
    pub(crate) const BELOW_LO: &str = "below_lo";
    pub(crate) const BELOW_HI: &str = "below_hi";

    /// A boundary cell's end on an axis: `learner.sigma_lo`, `learner.eta_hi`.
    pub(crate) fn bound(axis: &str, end: &str) -> String {
        format!("{axis}_{end}")
    }

    // Parameter columns, named by their spec path; a swept path is a column too. The learner's
    // are its parameters' (`crate::learner::params`).
    use crate::learner::params as P;
    pub(crate) const BODY_KIND: &str = "body.kind";
    pub(crate) const BODY_NT: &str = "body.nt";
    pub(crate) const BODY_NO: &str = "body.no";
    pub(crate) const LEARNER_RULE: &str = P::RULE.path;
    pub(crate) const LEARNER_ETA: &str = P::ETA.path;
    pub(crate) const LEARNER_SIGMA: &str = P::SIGMA.path;
    pub(crate) const LEARNER_ADAPT: &str = P::ADAPT.path;
    pub(crate) const RUN_TRIALS: &str = "run.trials";
    pub(crate) const RUN_EARLY_STOP: &str = "run.early_stop";

    /// A summary column of `points`: `settle_trial_p50`, `final_errors_mean`, ...
    pub fn summary(metric: &str, stat: &str) -> String {
        format!("{metric}_{stat}")
    }
}

/// The file of a merged table in a sweep folder.
pub fn table_file(table: &str) -> String {
    format!("{table}.parquet")
}

/// One column of a table, for `crossanchor schema`: its table, name, Parquet type, unit and
/// meaning. The parameter columns (`body.*`, `learner.*`, `run.trials`) are listed by the
/// command from the parameters' own definitions.
#[derive(Debug, Clone, Copy)]
pub(crate) struct ColumnDoc {
    pub(crate) table: &'static str,
    pub(crate) name: &'static str,
    pub(crate) ty: &'static str,
    pub(crate) unit: &'static str,
    pub(crate) meaning: &'static str,
}

const fn c(
    table: &'static str,
    name: &'static str,
    ty: &'static str,
    unit: &'static str,
    meaning: &'static str,
) -> ColumnDoc {
    ColumnDoc { table, name, ty, unit, meaning }
}

/// Where a table's parameter columns go among its [`COLUMNS`]: after this column.
pub(crate) const PARAMS_AFTER: [(&str, &str); 2] = [(RUNS, col::SEED), (POINTS, col::POINT)];

/// Every column of every table but the parameter columns, in table order. `[...]` in a name
/// stands for the statistics that follow the same rule (`<metric>_<stat>`).
pub(crate) const COLUMNS: &[ColumnDoc] = &[
    c(RUNS, "point", "u32", "", "grid point, in the spec's order (first axis slowest)"),
    c(RUNS, "replicate", "u32", "", "replicate of the point, 0.."),
    c(RUNS, "seed", "u64", "", "the run's RNG seed (see crossanchor.rng in the metadata)"),
    c(
        RUNS,
        "status",
        "str",
        "",
        "converged (bound: no mismatched connection at the last trial), not_converged or diverged",
    ),
    c(RUNS, "final_errors", "u32?", "connections", "mismatched connections at the last trial (null when diverged)"),
    c(RUNS, "first_zero_trial", "u64?", "trials", "first trial with no mismatched connection"),
    c(
        RUNS,
        "settle_trial",
        "u64?",
        "trials",
        "trial after which the error stayed 0 to the end (null unless converged)",
    ),
    c(
        RUNS,
        "mapping_accuracy",
        "f64?",
        "share",
        "share of t-nodes whose strongest connection is a true one, at the last trial",
    ),
    c(RUNS, "trials", "u64", "trials", "trials run (fewer than run.trials after an early stop)"),
    c(RUNS, "events", "u64", "events", "occlusions the run's trials detected"),
    c(RUNS, "final_sigma_t", "f64", "", "σ_t at the last trial (adapting sweeps only)"),
    c(RUNS, "final_sigma_o", "f64", "", "σ_o at the last trial (adapting sweeps only)"),
    c(RUNS, "final_eta_t", "f64", "", "η_t at the last trial (sweeps with learner.adapt = competitive only)"),
    c(RUNS, "final_eta_o", "f64", "", "η_o at the last trial (sweeps with learner.adapt = competitive only)"),
    c(POINTS, "point", "u32", "", "grid point"),
    c(POINTS, "runs", "u32", "runs", "runs of the point"),
    c(POINTS, "converged", "u32", "runs", "runs that bound (status converged)"),
    c(POINTS, "diverged", "u32", "runs", "runs whose weights diverged"),
    c(POINTS, "settle_trial_[mean,p10,p50,p90]", "f64?", "trials", "settle trial over the converged runs"),
    c(
        POINTS,
        "final_errors_[mean,p10,p50,p90]",
        "f64?",
        "connections",
        "final_errors over the runs that did not diverge",
    ),
    c(POINTS, "mapping_accuracy_mean", "f64?", "share", "mean mapping_accuracy over the runs"),
    c(POINTS, "success_rate", "f64", "share", "converged / runs"),
    c(
        POINTS,
        "success_lo",
        "f64",
        "share",
        "Wilson 95% interval of success_rate, lower end (a map: at its confidence)",
    ),
    c(POINTS, "success_hi", "f64", "share", "Wilson 95% interval of success_rate, upper end"),
    c(CURVES, "point", "u32", "", "grid point"),
    c(CURVES, "replicate", "u32", "", "replicate"),
    c(CURVES, "trial", "u64", "trials", "curve trial (0, run.curve_every, ..., the last)"),
    c(CURVES, "errors", "u32", "connections", "mismatched connections after that trial"),
    c(CURVES, "sigma_t", "f64", "", "σ_t after that trial (adapting sweeps only)"),
    c(CURVES, "sigma_o", "f64", "", "σ_o after that trial (adapting sweeps only)"),
    c(CURVES, "eta_t", "f64", "", "η_t after that trial (sweeps with learner.adapt = competitive only)"),
    c(CURVES, "eta_o", "f64", "", "η_o after that trial (sweeps with learner.adapt = competitive only)"),
    c(CURVE_SUMMARY, "point", "u32", "", "grid point"),
    c(CURVE_SUMMARY, "trial", "u64", "trials", "curve trial"),
    c(CURVE_SUMMARY, "runs", "u32", "runs", "runs with a curve value at that trial"),
    c(
        CURVE_SUMMARY,
        "error_[mean,sd,min,p10,p50,p90,max]",
        "f64",
        "connections",
        "mismatched connections over the point's runs at that trial",
    ),
    c(CURVE_SUMMARY, "sigma_t_[mean,p10,p50,p90]", "f64", "", "σ_t over the runs (adapting sweeps only)"),
    c(CURVE_SUMMARY, "sigma_o_[mean,p10,p50,p90]", "f64", "", "σ_o over the runs (adapting sweeps only)"),
    c(SNAPSHOTS, "point", "u32", "", "grid point"),
    c(SNAPSHOTS, "replicate", "u32", "", "replicate (0..run.snapshot_replicates)"),
    c(SNAPSHOTS, "trial", "u64", "trials", "snapshot trial (run.snapshots)"),
    c(SNAPSHOTS, "i", "u32", "", "double-touching node (t-node)"),
    c(SNAPSHOTS, "j", "u32", "", "self-occlusion node (o-node)"),
    c(SNAPSHOTS, "w", "f64", "", "weight W(i, j) after that trial"),
    c(BINDINGS, "point", "u32", "", "grid point"),
    c(BINDINGS, "replicate", "u32", "", "replicate"),
    c(BINDINGS, "i", "u32", "", "t-node of a true pair"),
    c(BINDINGS, "j", "u32", "", "o-node of the pair"),
    c(BINDINGS, "binding_trial", "u64?", "trials", "first trial after which the pair stayed matched (null: never)"),
];
