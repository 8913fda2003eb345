//! Sweep specs: the raw TOML (parsed with serde, unknown keys rejected), `--set` overrides, and
//! the validated, typed sweep the engine runs. Every grid point is validated before any work
//! starts.

use crate::body::{BodyKind, BodySpec};
use crate::config::LearnerOptions;
use crate::error::{Error, Result};
use crate::learner::LearnerParams;
use crate::metrics::Thresholds;
use crate::run::RunPlan;
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use std::collections::BTreeMap;
use std::path::Path;

/// Default cap on the number of runs (points x replicates) of one sweep.
pub const DEFAULT_MAX_RUNS: u64 = 10_000_000;
/// Default cap on the trials of one run.
pub const DEFAULT_MAX_TRIALS: u64 = 1_000_000_000;
/// Default cap on the estimated bytes of a sweep's snapshot and curve tables (in memory).
pub const DEFAULT_MAX_TABLE_BYTES: u64 = 1 << 30;
/// Default cap on the quadrature evaluations that build one body's event table.
pub const DEFAULT_MAX_QUADRATURE: u64 = 100_000_000_000;

/// Caps checked before anything is allocated or written; each names the flag that raises it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Limits {
    /// Runs (points x replicates) of a sweep: `--max-runs`.
    pub max_runs: u64,
    /// Trials of one run: `--max-trials`.
    pub max_trials: u64,
    /// Estimated bytes of the snapshot and curve tables: `--max-table-bytes`.
    pub max_table_bytes: u64,
    /// Quadrature evaluations of one body's event table (its `resolution`): `--max-quadrature`.
    pub max_quadrature: u64,
}

impl Limits {
    /// The defaults.
    pub const DEFAULT: Limits = Limits {
        max_runs: DEFAULT_MAX_RUNS,
        max_trials: DEFAULT_MAX_TRIALS,
        max_table_bytes: DEFAULT_MAX_TABLE_BYTES,
        max_quadrature: DEFAULT_MAX_QUADRATURE,
    };
    /// No caps (for a spec already run, read back from its manifest).
    pub const NONE: Limits =
        Limits { max_runs: u64::MAX, max_trials: u64::MAX, max_table_bytes: u64::MAX, max_quadrature: u64::MAX };

    /// The defaults with another run cap.
    pub fn with_runs(max_runs: u64) -> Limits {
        Limits { max_runs, ..Limits::DEFAULT }
    }
}

/// Fails unless a run of `trials` trials is within `--max-trials`.
pub fn check_trials(key: &str, trials: u64, limits: &Limits) -> Result<()> {
    if trials > limits.max_trials {
        return Err(Error::config(
            key,
            format!("{trials} trials per run exceeds the cap of {}; lower it or raise --max-trials", limits.max_trials),
        ));
    }
    Ok(())
}

/// Fails unless building `body`'s event table is within `--max-quadrature` evaluations (its
/// `resolution` quadrature points per node, per axis for arm2d, against every o-node).
pub fn check_quadrature(key: &str, body: &BodySpec, limits: &Limits) -> Result<()> {
    if body.kind == BodyKind::Table {
        // Its table is read, not integrated.
        return Ok(());
    }
    let res = body.params.get("resolution").max(1.0);
    let (nt, no) = (body.nt as f64, body.no as f64);
    let evals = match body.kind {
        BodyKind::Slide1d => nt * res * no,
        BodyKind::Arm2d => nt * res * res * no * res * res,
        BodyKind::Table => 0.0,
    };
    if !(evals <= limits.max_quadrature as f64) {
        return Err(Error::config(
            key,
            format!(
                "resolution {res} needs about {evals:.1e} quadrature evaluations for a {}x{} event table, beyond the cap of {:.1e}; lower it or raise --max-quadrature",
                body.nt, body.no, limits.max_quadrature as f64
            ),
        ));
    }
    Ok(())
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSpec {
    name: String,
    #[serde(default)]
    description: String,
    seed: u64,
    /// Required unless a `[map]` section sets the replicates (see [`crate::map::spec`]).
    replicates: Option<u64>,
    body: BTreeMap<String, toml::Value>,
    #[serde(default)]
    learner: RawLearner,
    run: RawRun,
    #[serde(default)]
    metrics: RawMetrics,
    #[serde(default)]
    grid: RawGrid,
    /// An adaptive success map instead of the full grid (see [`crate::map`]).
    map: Option<crate::map::spec::RawMap>,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawLearner {
    rule: Option<String>,
    eta: Option<f64>,
    eta_t: Option<f64>,
    eta_o: Option<f64>,
    sigma: Option<f64>,
    sigma_t: Option<f64>,
    sigma_o: Option<f64>,
    no_occlusion: Option<String>,
    init: Option<String>,
    adapt: Option<String>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawRun {
    trials: u64,
    curve_every: Option<u64>,
    #[serde(default)]
    snapshots: Vec<u64>,
    #[serde(default = "one")]
    snapshot_replicates: u64,
    early_stop: Option<u64>,
    chunk_runs: Option<u64>,
}

fn one() -> u64 {
    1
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawMetrics {
    wrong_threshold: Option<f64>,
    matched_threshold: Option<f64>,
}

#[derive(Debug, Default, Deserialize)]
struct RawGrid {
    #[serde(default)]
    zip: Vec<BTreeMap<String, RawAxis>>,
    #[serde(flatten)]
    axes: BTreeMap<String, RawAxis>,
}

#[derive(Debug, Deserialize)]
#[serde(untagged)]
enum RawAxis {
    List(Vec<toml::Value>),
    Range(RawRange),
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawRange {
    from: f64,
    to: f64,
    steps: u64,
    #[serde(default)]
    scale: Scale,
}

/// Spacing of a range axis (a list axis is `linear`); stored by name in the manifest.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Scale {
    #[default]
    Linear,
    Log,
}

impl Scale {
    pub fn name(self) -> &'static str {
        match self {
            Scale::Linear => "linear",
            Scale::Log => "log",
        }
    }
}

impl std::fmt::Display for Scale {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// One grid value.
#[derive(Debug, Clone, PartialEq)]
pub enum Value {
    Num(f64),
    Str(String),
}

impl std::fmt::Display for Value {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Value::Num(x) => write!(f, "{x}"),
            Value::Str(s) => f.write_str(s),
        }
    }
}

/// A swept parameter: its dotted path, values and spacing.
#[derive(Debug, Clone, PartialEq)]
pub struct Axis {
    pub path: String,
    pub values: Vec<Value>,
    pub scale: Scale,
}

/// The swept dimensions: independent axes, and groups of axes that move together.
#[derive(Debug, Clone, PartialEq)]
pub enum Dim {
    Single(Axis),
    Zip(Vec<Axis>),
}

impl Dim {
    pub fn len(&self) -> usize {
        match self {
            Dim::Single(a) => a.values.len(),
            Dim::Zip(v) => v[0].values.len(),
        }
    }
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
    pub fn axes(&self) -> &[Axis] {
        match self {
            Dim::Single(a) => std::slice::from_ref(a),
            Dim::Zip(v) => v,
        }
    }
}

/// The run section of a spec.
#[derive(Debug, Clone, PartialEq)]
pub struct RunSection {
    pub trials: u64,
    pub curve_every: u64,
    pub snapshots: Vec<u64>,
    pub snapshot_replicates: u64,
    pub early_stop: Option<u64>,
    /// Runs per chunk (a part written at once); `None` picks it from the sweep's size.
    pub chunk_runs: Option<u64>,
}

/// Everything one grid point runs with.
#[derive(Debug, Clone, PartialEq)]
pub struct PointConfig {
    pub body: BodySpec,
    pub learner: LearnerParams,
    pub plan: RunPlan,
    /// The swept values of this point, by path.
    pub values: Vec<(String, Value)>,
}

/// A validated sweep.
#[derive(Debug, Clone)]
pub struct Sweep {
    pub name: String,
    pub description: String,
    pub seed: u64,
    pub replicates: u64,
    /// The body every point runs (its kind cannot be swept).
    pub body: BodyKind,
    pub run: RunSection,
    pub dims: Vec<Dim>,
    pub points: Vec<PointConfig>,
    /// The effective spec (overrides applied), canonical TOML.
    pub canonical: String,
    /// SHA-256 of `canonical`, hex.
    pub hash: String,
    /// The `[map]` section of an adaptive map, whose `points` are then some of its finest grid's.
    pub map: Option<crate::map::spec::MapSpec>,
}

impl Sweep {
    /// The seed of `replicate` of point `point` (of `points`): `run_seed(seed, point,
    /// replicate)`, or for a map's points, of its finest index and first replicate.
    pub fn seed_of(&self, point: u64, replicate: u64) -> u64 {
        let (f, first) = self.map.as_ref().map_or((point, 0), |m| m.origin(point as usize));
        crate::run::run_seed(self.seed, f, first + replicate)
    }

    pub fn runs(&self) -> u64 {
        self.points.len() as u64 * self.replicates
    }

    /// The swept parameter paths in column order.
    pub fn axis_paths(&self) -> Vec<String> {
        self.dims.iter().flat_map(|d| d.axes().iter().map(|a| a.path.clone())).collect()
    }
}

/// Finds the line and column of a dotted key in the spec source, for error messages.
fn locate(src: &str, path: &str) -> Option<(usize, usize)> {
    // Grid axes are quoted dotted keys of [grid]: `grid.learner.eta` is `"learner.eta"` there.
    let (table, key) = match (path.strip_prefix("grid."), path.rsplit_once('.')) {
        (Some(axis), _) => (Some("grid"), axis),
        (None, Some((t, k))) => (Some(t), k),
        (None, None) => (None, path),
    };
    let mut current: Option<String> = None;
    for (n, line) in src.lines().enumerate() {
        let t = line.trim();
        if t.starts_with('[') {
            current = Some(t.trim_matches(|c| c == '[' || c == ']').trim().to_string());
            continue;
        }
        let in_table = match (table, &current) {
            (None, None) => true,
            (Some(tb), Some(c)) => tb == c,
            _ => false,
        };
        if in_table {
            let k = t.split('=').next().unwrap_or("").trim().trim_matches('"');
            if k == key && t.contains('=') {
                return Some((n + 1, line.find(key).unwrap_or(0) + 1));
            }
        }
    }
    None
}

/// Re-labels a config error with the line and column of its key in the spec file.
fn at(src: &str, file: &Path, e: Error) -> Error {
    match e {
        Error::Config { key, msg } => match locate(src, &key) {
            Some((l, c)) => Error::Config { key: format!("{}:{l}:{c}: {key}", file.display()), msg },
            None => Error::Config { key: format!("{}: {key}", file.display()), msg },
        },
        e => e,
    }
}

/// Parses a `--set` value as a TOML value (a number, a string, a list, an inline table), or as
/// a bare string.
fn parse_override_value(v: &str) -> toml::Value {
    match toml::from_str::<toml::Table>(&format!("v = {v}")) {
        Ok(mut t) => t.remove("v").unwrap_or_else(|| toml::Value::String(v.to_string())),
        Err(_) => toml::Value::String(v.to_string()),
    }
}

/// Applies `KEY=VALUE` overrides (dotted keys; a quoted last part for grid axes, as in
/// `grid."learner.sigma"=[0.5, 1.0]`).
fn apply_overrides(table: &mut toml::Table, sets: &[String]) -> Result<()> {
    for s in sets {
        let (k, v) = crate::body::params::parse_assignment(s)?;
        let parts: Vec<String> = if let Some(rest) = k.strip_prefix("grid.") {
            vec!["grid".into(), rest.trim_matches('"').to_string()]
        } else {
            k.split('.').map(str::to_string).collect()
        };
        let mut t = &mut *table;
        for p in &parts[..parts.len() - 1] {
            let entry = t.entry(p.clone()).or_insert_with(|| toml::Value::Table(toml::Table::new()));
            t = entry
                .as_table_mut()
                .ok_or_else(|| Error::config(format!("--set {k}"), format!("{p} is not a table")))?;
        }
        t.insert(parts.last().expect("non-empty key").clone(), parse_override_value(&v));
    }
    Ok(())
}

/// Reads, overrides and validates a sweep spec file, with the default caps but `max_runs`.
pub fn load(path: &Path, sets: &[String], max_runs: u64) -> Result<Sweep> {
    load_with(path, sets, &Limits::with_runs(max_runs))
}

/// Reads, overrides and validates a sweep spec file within `limits`.
pub fn load_with(path: &Path, sets: &[String], limits: &Limits) -> Result<Sweep> {
    let src = std::fs::read_to_string(path).map_err(|e| Error::file(path, format!("cannot read spec: {e}")))?;
    parse_with(&src, path, sets, limits)
}

/// Parses and validates a sweep spec given as text (`file` names it in errors), with the
/// default caps but `max_runs`.
pub fn parse(src: &str, file: &Path, sets: &[String], max_runs: u64) -> Result<Sweep> {
    parse_with(src, file, sets, &Limits::with_runs(max_runs))
}

/// [`parse`] within `limits`.
pub fn parse_with(src: &str, file: &Path, sets: &[String], limits: &Limits) -> Result<Sweep> {
    let mut table: toml::Table = toml::from_str(src).map_err(|e| toml_error(file, src, e))?;
    apply_overrides(&mut table, sets)?;
    let table_body = resolve_table_body(&mut table, file).map_err(|e| at(src, file, e))?;
    let canonical = toml::to_string(&table).map_err(|e| Error::file(file, format!("cannot serialise spec: {e}")))?;
    let raw: RawSpec = toml::from_str(&canonical).map_err(|e| {
        // Report against the user's own text where possible.
        match toml::from_str::<RawSpec>(src) {
            Err(e2) if sets.is_empty() => toml_error(file, src, e2),
            _ => Error::file(file, format!("after --set overrides: {}", one_line(&e.to_string()))),
        }
    })?;
    let hash: String = Sha256::digest(canonical.as_bytes()).iter().map(|b| format!("{b:02x}")).collect();
    validate(raw, canonical, hash, limits, table_body).map_err(|e| at(src, file, e))
}

/// A table body's `[body]` (`kind = "table"`): reads and validates its files, with `path`
/// relative to the spec `file`, then writes into the spec its absolute `path` and each file's
/// `sha256`, so that the effective spec (the manifest's copy, its hash) pins the files. A spec
/// that already records `sha256` (a manifest's) must match the files as they are now.
fn resolve_table_body(spec: &mut toml::Table, file: &Path) -> Result<Option<crate::body::tablebody::TableBody>> {
    let Some(body) = spec.get_mut("body").and_then(toml::Value::as_table_mut) else { return Ok(None) };
    if body.get("kind").and_then(toml::Value::as_str) != Some(BodyKind::Table.name()) {
        if let Some(k) = ["path", "sha256"].into_iter().find(|k| body.contains_key(*k)) {
            return Err(Error::config(format!("body.{k}"), "only a table body (kind = \"table\") is given by files"));
        }
        return Ok(None);
    }
    let rel = match body.get("path") {
        Some(toml::Value::String(p)) if !p.is_empty() => std::path::PathBuf::from(p),
        _ => {
            return Err(Error::config(
                "body.path",
                "missing: a table body needs path = \"DIR/body.toml\" (relative to the spec file)",
            ));
        }
    };
    let path = if rel.is_absolute() { rel } else { file.parent().unwrap_or(Path::new("")).join(rel) };
    let tb = crate::body::tablebody::load(&path)?;
    let now: toml::Table = tb.sha256.iter().map(|(k, v)| (k.clone(), toml::Value::String(v.clone()))).collect();
    if let Some(recorded) = body.get("sha256") {
        let recorded = recorded.as_table().ok_or_else(|| {
            Error::config("body.sha256", "must be a table of file name = \"hex SHA-256\" (or leave it out)")
        })?;
        if let Some(why) = crate::body::tablebody::changed(&tb.manifest, recorded, &now) {
            return Err(why);
        }
    }
    body.insert("path".into(), toml::Value::String(tb.manifest.to_string_lossy().into_owned()));
    body.insert("sha256".into(), toml::Value::Table(now));
    Ok(Some(tb))
}

fn one_line(s: &str) -> String {
    s.lines().map(str::trim).filter(|l| !l.is_empty() && !l.starts_with('|')).collect::<Vec<_>>().join(" ")
}

fn toml_error(file: &Path, src: &str, e: toml::de::Error) -> Error {
    let msg = one_line(e.message());
    match e.span() {
        Some(span) => {
            let before = &src[..span.start.min(src.len())];
            let line = before.matches('\n').count() + 1;
            let col = span.start - before.rfind('\n').map_or(0, |p| p + 1) + 1;
            // The key of that line, when it has one (`trials = 1e15`: "trials: invalid type ...").
            let key = src.lines().nth(line - 1).and_then(|l| l.split_once('=')).map(|(k, _)| k.trim());
            let msg = match key {
                Some(k) if !k.is_empty() && !k.starts_with('[') && !msg.contains(k) => format!("{k}: {msg}"),
                _ => msg,
            };
            Error::file(format!("{}:{line}:{col}", file.display()), msg)
        }
        None => Error::file(file, msg),
    }
}

fn value_of(path: &str, v: &toml::Value) -> Result<Value> {
    match v {
        toml::Value::Integer(i) => Ok(Value::Num(*i as f64)),
        toml::Value::Float(x) => Ok(Value::Num(*x)),
        toml::Value::String(s) => Ok(Value::Str(s.clone())),
        other => Err(Error::config(path, format!("expected a number or a string, got {}", other.type_str()))),
    }
}

fn axis(path: &str, raw: &RawAxis, max_runs: u64) -> Result<Axis> {
    let key = format!("grid.{path}");
    let (values, scale) = match raw {
        RawAxis::List(vs) => (vs.iter().map(|v| value_of(&key, v)).collect::<Result<Vec<_>>>()?, Scale::Linear),
        RawAxis::Range(r) => {
            if r.steps == 0 {
                return Err(Error::config(key, "steps must be >= 1"));
            }
            // Checked before the values are generated: each step is at least one run.
            if r.steps > max_runs {
                return Err(Error::config(
                    key,
                    format!(
                        "steps = {} exceeds the cap of {max_runs} runs; shrink the axis or raise --max-runs",
                        r.steps
                    ),
                ));
            }
            if !(r.from.is_finite() && r.to.is_finite()) {
                return Err(Error::config(key, "from and to must be finite"));
            }
            if r.scale == Scale::Log && !(r.from > 0.0 && r.to > 0.0) {
                return Err(Error::config(key, "a log-spaced axis needs from > 0 and to > 0"));
            }
            let n = r.steps;
            let vals = (0..n)
                .map(|k| {
                    let u = if n == 1 { 0.0 } else { k as f64 / (n - 1) as f64 };
                    Value::Num(match r.scale {
                        Scale::Linear => r.from + u * (r.to - r.from),
                        Scale::Log => (r.from.ln() + u * (r.to.ln() - r.from.ln())).exp(),
                    })
                })
                .collect();
            (vals, r.scale)
        }
    };
    if values.is_empty() {
        return Err(Error::config(key, "the axis is empty: give at least one value"));
    }
    Ok(Axis { path: path.to_string(), values, scale })
}

/// Keys a grid axis may sweep, besides the body's geometry parameters.
const LEARNER_KEYS: [&str; 10] =
    ["rule", "eta", "eta_t", "eta_o", "sigma", "sigma_t", "sigma_o", "no_occlusion", "init", "adapt"];

fn num(path: &str, v: &Value) -> Result<f64> {
    match v {
        Value::Num(x) => Ok(*x),
        Value::Str(s) => Err(Error::config(path, format!("expected a number, got {s:?}"))),
    }
}

fn text(path: &str, v: &Value) -> Result<String> {
    match v {
        Value::Str(s) => Ok(s.clone()),
        Value::Num(x) => Err(Error::config(path, format!("expected a string, got {x}"))),
    }
}

fn whole(path: &str, v: f64) -> Result<u64> {
    if v.fract() != 0.0 || v < 0.0 {
        return Err(Error::config(path, format!("must be a whole number >= 0 (got {v})")));
    }
    Ok(v as u64)
}

/// The learner option a grid value of `learner.<k>` sets.
fn learner_option(key: &str, k: &str, v: &Value) -> Result<LearnerOptions> {
    let mut o = LearnerOptions::default();
    match k {
        "rule" => o.rule = Some(text(key, v)?.parse()?),
        "no_occlusion" => o.no_occlusion = Some(text(key, v)?.parse()?),
        "init" => o.init = Some(text(key, v)?.parse()?),
        "adapt" => o.adapt = Some(text(key, v)?.parse()?),
        "eta" => o.eta = Some(num(key, v)?),
        "eta_t" => o.eta_t = Some(num(key, v)?),
        "eta_o" => o.eta_o = Some(num(key, v)?),
        "sigma" => o.sigma = Some(num(key, v)?),
        "sigma_t" => o.sigma_t = Some(num(key, v)?),
        "sigma_o" => o.sigma_o = Some(num(key, v)?),
        _ => return Err(Error::config(key, format!("unknown learner key; known: {}", LEARNER_KEYS.join(", ")))),
    }
    Ok(o)
}

/// Applies one assignment to a point's config.
fn assign(cfg: &mut PointConfig, run: &mut RunSection, path: &str, v: &Value) -> Result<()> {
    let key = path;
    match path.split_once('.') {
        Some(("body", k)) => {
            if k == "kind" {
                return Err(Error::config(key, "the body kind cannot be swept; write one sweep per body"));
            }
            cfg.body.set(k, num(key, v)?)
        }
        Some(("learner", k)) => {
            cfg.learner = learner_option(key, k, v)?.overlay(cfg.learner)?;
            Ok(())
        }
        Some(("run", "trials")) => {
            run.trials = whole(key, num(key, v)?)?;
            Ok(())
        }
        Some(("run", "early_stop")) => {
            run.early_stop = Some(whole(key, num(key, v)?)?);
            Ok(())
        }
        _ => Err(Error::config(
            key,
            "unknown parameter path; sweepable: body.<parameter>, body.nt, body.no, learner.<key>, run.trials, run.early_stop",
        )),
    }
}

fn validate(
    raw: RawSpec,
    canonical: String,
    hash: String,
    limits: &Limits,
    table_body: Option<crate::body::tablebody::TableBody>,
) -> Result<Sweep> {
    if raw.name.trim().is_empty() {
        return Err(Error::config("name", "must not be empty"));
    }
    let (replicates, map) = match &raw.map {
        None => (raw.replicates.ok_or_else(|| Error::config("replicates", "missing: set replicates = N"))?, None),
        Some(m) => {
            if raw.replicates.is_some() {
                return Err(Error::config(
                    "replicates",
                    "a [map] spec sets map.min_replicates and map.max_replicates instead: remove replicates",
                ));
            }
            let m = crate::map::spec::check(m, &map_axes(&raw.grid))?;
            (m.replicates(), Some(m))
        }
    };
    if replicates == 0 {
        return Err(Error::config("replicates", "must be >= 1"));
    }
    let body = body_section(&raw.body, table_body)?;
    // The same options as the command line's, laid over the defaults the same way.
    let mut learner = raw.learner.options()?.apply(LearnerParams::default())?;
    // The robot's layers are its body's (the kind is not sweepable).
    learner.layers = body.layers();
    let run = run_section(raw.run)?;
    check_trials("run.trials", run.trials, limits)?;
    let thresholds = Thresholds {
        wrong: raw.metrics.wrong_threshold.unwrap_or(Thresholds::default().wrong),
        matched: raw.metrics.matched_threshold.unwrap_or(Thresholds::default().matched),
    }
    .validate()?;
    let dims = match &map {
        None => grid_dims(&raw.grid, limits.max_runs)?,
        Some(m) => finest_dims(&raw.grid, m.resolution, limits.max_runs)?,
    };
    let ids: Vec<u64> = match &map {
        None => (0..check_size(&dims, replicates, limits.max_runs)?).collect(),
        Some(m) => m.check_runs(limits.max_runs)?,
    };
    let base = PointConfig {
        body,
        learner,
        plan: RunPlan { trials: run.trials, early_stop: run.early_stop, thresholds },
        values: Vec::new(),
    };
    // Expand and validate every point (first axis slowest).
    let points = ids.iter().map(|&idx| grid_point(&dims, &base, &run, idx, limits)).collect::<Result<Vec<_>>>()?;
    let max_trials = points.iter().map(|p| p.plan.trials).max().unwrap_or(run.trials);
    if let Some(&t) = run.snapshots.iter().find(|&&t| t > max_trials) {
        return Err(Error::config("run.snapshots", format!("trial {t} is beyond run.trials = {max_trials}")));
    }
    check_table_bytes(&points, replicates, &run, limits)?;
    Ok(Sweep {
        name: raw.name,
        description: raw.description,
        seed: raw.seed,
        replicates,
        body: base.body.kind,
        run,
        dims,
        points,
        canonical,
        hash,
        map,
    })
}

/// What a `[map]` section needs of each grid axis: its path and, for a range, its steps.
fn map_axes(grid: &RawGrid) -> crate::map::spec::GridShape {
    crate::map::spec::GridShape {
        axes: grid
            .axes
            .iter()
            .map(|(p, a)| (p.clone(), if let RawAxis::Range(r) = a { Some(r.steps) } else { None }))
            .collect(),
        zipped: grid.zip.iter().flat_map(|g| g.keys().cloned()).collect(),
    }
}

/// The finest grid of a map: each range axis of `[grid]` with `resolution` steps, the same
/// ends and scale (the coarse values are among them: `resolution - 1` is a multiple of
/// `steps - 1`, checked by [`crate::map::spec::check`]).
fn finest_dims(grid: &RawGrid, resolution: u64, max_runs: u64) -> Result<Vec<Dim>> {
    let mut dims = Vec::new();
    for (path, a) in &grid.axes {
        let RawAxis::Range(r) = a else {
            return Err(Error::config(format!("grid.{path}"), "a map axis must be a range"));
        };
        let fine = RawRange { from: r.from, to: r.to, steps: resolution, scale: r.scale };
        dims.push(Dim::Single(axis(path, &RawAxis::Range(fine), max_runs)?));
    }
    Ok(dims)
}

/// The `[body]` section: its kind, then its node counts and geometry parameters (a table
/// body's files are read already, see [`resolve_table_body`]).
fn body_section(
    raw: &BTreeMap<String, toml::Value>,
    table_body: Option<crate::body::tablebody::TableBody>,
) -> Result<BodySpec> {
    let kind: BodyKind = match raw.get("kind") {
        Some(toml::Value::String(s)) => s.parse().map_err(|e: Error| match e {
            Error::Config { msg, .. } => Error::config("body.kind", msg),
            e => e,
        })?,
        _ => return Err(Error::config("body.kind", "missing: set kind = \"slide1d\" or \"arm2d\"")),
    };
    if let Some(tb) = table_body {
        match raw.keys().find(|k| !["kind", "path", "sha256"].contains(&k.as_str())) {
            Some(k) => return Err(crate::body::table_key(k)),
            None => return Ok(BodySpec::from_table(tb)),
        }
    }
    let mut body = BodySpec::new(kind);
    for (k, v) in raw {
        if k == "kind" {
            continue;
        }
        let path = format!("body.{k}");
        body.set(k, num(&path, &value_of(&path, v)?)?)?;
    }
    Ok(body)
}

impl RawLearner {
    /// The options of the `[learner]` section, parsed into their types.
    fn options(self) -> Result<LearnerOptions> {
        Ok(LearnerOptions {
            rule: self.rule.as_deref().map(str::parse).transpose()?,
            eta: self.eta,
            eta_t: self.eta_t,
            eta_o: self.eta_o,
            sigma: self.sigma,
            sigma_t: self.sigma_t,
            sigma_o: self.sigma_o,
            no_occlusion: self.no_occlusion.as_deref().map(str::parse).transpose()?,
            init: self.init.as_deref().map(str::parse).transpose()?,
            adapt: self.adapt.as_deref().map(str::parse).transpose()?,
        })
    }
}

/// The `[run]` section, checked.
fn run_section(rr: RawRun) -> Result<RunSection> {
    if rr.trials == 0 {
        return Err(Error::config("run.trials", "must be >= 1"));
    }
    let curve_every = rr.curve_every.unwrap_or((rr.trials / 100).max(1));
    if curve_every == 0 {
        return Err(Error::config("run.curve_every", "must be >= 1"));
    }
    if rr.early_stop == Some(0) {
        return Err(Error::config("run.early_stop", "must be >= 1 trial (or leave it out)"));
    }
    if rr.chunk_runs == Some(0) {
        return Err(Error::config("run.chunk_runs", "must be >= 1 (or leave it out)"));
    }
    Ok(RunSection {
        trials: rr.trials,
        curve_every,
        snapshots: rr.snapshots,
        snapshot_replicates: rr.snapshot_replicates,
        early_stop: rr.early_stop,
        chunk_runs: rr.chunk_runs,
    })
}

/// The `[grid]` section's dimensions: its single axes, then its zipped groups; no path twice.
fn grid_dims(grid: &RawGrid, max_runs: u64) -> Result<Vec<Dim>> {
    let mut dims = Vec::new();
    for (path, a) in &grid.axes {
        dims.push(Dim::Single(axis(path, a, max_runs)?));
    }
    for (z, group) in grid.zip.iter().enumerate() {
        let axes: Vec<Axis> = group.iter().map(|(p, a)| axis(p, a, max_runs)).collect::<Result<_>>()?;
        if axes.is_empty() {
            return Err(Error::config(format!("grid.zip[{z}]"), "an empty [[grid.zip]] group: list at least one axis"));
        }
        if axes.iter().any(|a| a.values.len() != axes[0].values.len()) {
            let sizes: Vec<String> = axes.iter().map(|a| format!("{} has {}", a.path, a.values.len())).collect();
            return Err(Error::config(
                format!("grid.zip[{z}]"),
                format!("zipped axes must have equal lengths ({})", sizes.join(", ")),
            ));
        }
        dims.push(Dim::Zip(axes));
    }
    let mut seen = std::collections::BTreeSet::new();
    for a in dims.iter().flat_map(|d| d.axes()) {
        if !seen.insert(a.path.clone()) {
            return Err(Error::config(format!("grid.{}", a.path), "swept twice; list each path once"));
        }
    }
    Ok(dims)
}

/// The number of grid points, unless the runs (points x replicates) exceed `max_runs`.
fn check_size(dims: &[Dim], replicates: u64, max_runs: u64) -> Result<u64> {
    let sizes: Vec<usize> = dims.iter().map(Dim::len).collect();
    let n_points = sizes.iter().try_fold(1u64, |acc, &s| acc.checked_mul(s as u64)).unwrap_or(u64::MAX);
    let n_runs = n_points.saturating_mul(replicates);
    if n_runs > max_runs {
        let prod = if sizes.is_empty() {
            "1".to_string()
        } else {
            sizes.iter().map(|s| s.to_string()).collect::<Vec<_>>().join(" x ")
        };
        return Err(Error::config(
            "grid",
            format!(
                "{prod} = {n_points} points x {replicates} replicates = {n_runs} runs exceeds the cap of {max_runs}; shrink the grid or raise --max-runs"
            ),
        ));
    }
    Ok(n_points)
}

/// Fails unless the estimated in-memory bytes of the snapshot tables (32 bytes a weight) and the
/// curve tables (24 bytes a curve point) are within `--max-table-bytes`.
fn check_table_bytes(points: &[PointConfig], replicates: u64, run: &RunSection, limits: &Limits) -> Result<()> {
    let mut snaps = run.snapshots.clone();
    snaps.sort_unstable();
    snaps.dedup();
    let (mut snap_bytes, mut curve_bytes) = (0f64, 0f64);
    for p in points {
        let cells = p.body.nt as f64 * p.body.no as f64;
        snap_bytes += run.snapshot_replicates.min(replicates) as f64 * snaps.len() as f64 * cells * 32.0;
        curve_bytes += replicates as f64 * ((p.plan.trials / run.curve_every) as f64 + 2.0) * 24.0;
    }
    for (key, bytes) in [("run.snapshots", snap_bytes), ("run.curve_every", curve_bytes)] {
        if bytes > limits.max_table_bytes as f64 {
            return Err(Error::config(
                key,
                format!(
                    "the {} table would take about {:.2} GB, beyond the cap of {:.2} GB; record less or raise --max-table-bytes",
                    if key == "run.snapshots" { "snapshots" } else { "curves" },
                    bytes / 1e9,
                    limits.max_table_bytes as f64 / 1e9
                ),
            ));
        }
    }
    Ok(())
}

/// Grid point `idx` (first axis slowest): the fixed config with its swept values, validated.
fn grid_point(dims: &[Dim], base: &PointConfig, run: &RunSection, idx: u64, limits: &Limits) -> Result<PointConfig> {
    let mut rem = idx;
    let mut picks = vec![0usize; dims.len()];
    for (d, dim) in dims.iter().enumerate().rev() {
        let s = dim.len() as u64;
        picks[d] = (rem % s) as usize;
        rem /= s;
    }
    let mut cfg = base.clone();
    let mut prun = run.clone();
    for (d, &k) in dims.iter().zip(&picks) {
        for a in d.axes() {
            let key = format!("grid.{}", a.path);
            assign(&mut cfg, &mut prun, &a.path, &a.values[k]).map_err(|e| match e {
                Error::Config { msg, .. } => Error::config(key.clone(), format!("value {}: {msg}", a.values[k])),
                e => e,
            })?;
            cfg.values.push((a.path.clone(), a.values[k].clone()));
        }
    }
    cfg.plan.trials = prun.trials;
    cfg.plan.early_stop = prun.early_stop;
    if cfg.plan.trials == 0 {
        return Err(Error::config("run.trials", "must be >= 1"));
    }
    let swept_key = |k: &str| {
        let p = format!("{}.{k}", if k == "trials" { "run" } else { "body" });
        if cfg.values.iter().any(|(v, _)| *v == p) { format!("grid.{p}") } else { p }
    };
    check_trials(&swept_key("trials"), cfg.plan.trials, limits)?;
    check_quadrature(&swept_key("resolution"), &cfg.body, limits)?;
    // A key that only fails at this point got its value from the grid: name the axis, not
    // the fixed key (whose line the error would otherwise point at).
    let swept = |e: Error| match e {
        Error::Config { key, msg } if cfg.values.iter().any(|(p, _)| *p == key) => {
            Error::config(format!("grid.{key}"), msg)
        }
        e => e,
    };
    // A width refused for its square names the swept `learner.sigma` when it set it.
    let width = |e: Error| match e {
        Error::Config { key, msg } if key.starts_with("learner.sigma") => {
            let from = [key.as_str(), "learner.sigma"].into_iter().find(|k| cfg.values.iter().any(|(p, _)| p == k));
            Error::config(from.map_or(key.clone(), |k| format!("grid.{k}")), msg)
        }
        e => e,
    };
    cfg.learner = crate::config::check_widths(cfg.learner.validate().map_err(swept)?).map_err(width)?;
    cfg.body.check_learner(&cfg.learner, false).map_err(swept)?;
    cfg.body.build().map_err(swept)?;
    Ok(cfg)
}
