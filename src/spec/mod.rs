//! Sweep specs: the raw TOML (parsed with serde, unknown keys rejected), `--set` overrides, and
//! the validated, typed sweep the engine runs. Every grid point is validated before any work
//! starts.

pub(crate) mod map;

use crate::body::{BodyKind, BodySpec};
use crate::error::{Error, Result};
use crate::learner::LearnerParams;
use crate::learner::params::{self, LearnerOptions, num};
use crate::metrics::Thresholds;
use crate::plan::{self, CurveSchedule, RunPlan};
use serde::Deserialize;
use sha2::{Digest, Sha256};
use std::collections::BTreeMap;
use std::path::Path;

/// Spacing of a range axis (stored by name in the manifest, which defines it).
pub(crate) use crate::store::manifest::Scale;

/// Default cap on the number of runs (points x replicates) of one sweep.
pub const DEFAULT_MAX_RUNS: u64 = 10_000_000;
/// Default cap on the trials of one run.
pub(crate) const DEFAULT_MAX_TRIALS: u64 = 1_000_000_000;
/// Default cap on the estimated bytes of a sweep's snapshot and curve tables (in memory).
pub(crate) const DEFAULT_MAX_TABLE_BYTES: u64 = 1 << 30;
/// Default cap on the quadrature evaluations that build one body's event table: about two
/// minutes on 2 cores (10^11, the cap before, took 23 minutes).
pub(crate) const DEFAULT_MAX_QUADRATURE: u64 = 10_000_000_000;

/// Caps checked before anything is allocated or written; each names the flag that raises it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct Limits {
    /// Runs (points x replicates) of a sweep: `--max-runs`.
    pub(crate) max_runs: u64,
    /// Trials of one run: `--max-trials`.
    pub(crate) max_trials: u64,
    /// Estimated bytes of the snapshot and curve tables: `--max-table-bytes`.
    pub(crate) max_table_bytes: u64,
    /// Quadrature evaluations of one body's event table (its `resolution`): `--max-quadrature`.
    pub(crate) max_quadrature: u64,
}

impl Limits {
    /// The defaults.
    pub(crate) const DEFAULT: Limits = Limits {
        max_runs: DEFAULT_MAX_RUNS,
        max_trials: DEFAULT_MAX_TRIALS,
        max_table_bytes: DEFAULT_MAX_TABLE_BYTES,
        max_quadrature: DEFAULT_MAX_QUADRATURE,
    };
    /// No caps (for a spec already run, read back from its manifest).
    pub(crate) const NONE: Limits =
        Limits { max_runs: u64::MAX, max_trials: u64::MAX, max_table_bytes: u64::MAX, max_quadrature: u64::MAX };

    /// The defaults with another run cap.
    pub(crate) fn with_runs(max_runs: u64) -> Limits {
        Limits { max_runs, ..Limits::DEFAULT }
    }
}

/// Fails unless a run of `trials` trials is within `--max-trials`.
pub(crate) fn check_trials(key: &str, trials: u64, limits: &Limits) -> Result<()> {
    if trials > limits.max_trials {
        return Err(Error::config(
            key,
            format!("{trials} trials per run exceeds the cap of {}; lower it or raise --max-trials", limits.max_trials),
        ));
    }
    Ok(())
}

/// What the learner `p` (and `direct` mode) asks of its body beyond the event table.
pub(crate) fn body_needs(p: &LearnerParams, direct: bool) -> crate::body::Needs {
    use crate::learner::NoOcclusion;
    let per_trial = if direct { Some("--direct") } else { None }
        .or((p.no_occlusion == NoOcclusion::Decay).then_some("learner.no_occlusion"));
    crate::body::Needs { grid_layers: p.adapt.reads_grids(), per_trial }
}

/// Fails unless building `body`'s event table is within `--max-quadrature` evaluations (its
/// `resolution` quadrature points per node, per axis for arm2d, against every o-node; for arm2d
/// beyond the cap, against the o-cells of each posture's shadow box).
pub(crate) fn check_quadrature(key: &str, body: &BodySpec, limits: &Limits) -> Result<()> {
    if body.kind == BodyKind::Table {
        // Its table is read, not integrated.
        return Ok(());
    }
    let res = body.params.get("resolution")?.max(1.0);
    let (nt, no) = (body.nt as f64, body.no as f64);
    let mut evals = match body.kind {
        BodyKind::Slide1d => nt * res * no,
        BodyKind::Arm2d => nt * res * res * no * res * res,
        BodyKind::Table => 0.0,
    };
    let cap = limits.max_quadrature as f64;
    if body.kind == BodyKind::Arm2d && !(evals <= cap) {
        // Every focus against every o-node is only a bound: the quadrature tests the o-cells of
        // each posture's shadow box (a large body's box is a small share of its o-nodes).
        if let Some(e) = body.build()?.quadrature_evaluations(res) {
            evals = e;
        }
    }
    if !(evals <= cap) {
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
    /// Keys of [`params::PARAMS`], checked by them.
    #[serde(default)]
    learner: BTreeMap<String, toml::Value>,
    run: RawRun,
    #[serde(default)]
    metrics: RawMetrics,
    #[serde(default)]
    grid: RawGrid,
    /// An adaptive success map instead of the full grid (see [`crate::map`]).
    map: Option<crate::spec::map::RawMap>,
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

#[derive(Debug, Default)]
struct RawGrid {
    zip: Vec<BTreeMap<String, RawAxis>>,
    axes: BTreeMap<String, RawAxis>,
}

/// A grid axis: a list of values, or a range table.
#[derive(Debug)]
enum RawAxis {
    List(Vec<toml::Value>),
    Range(RawRange),
}

/// `[grid]` read key by key (not with `#[serde(untagged)]`), so that a wrong range key or scale
/// is reported with the axis it belongs to.
impl<'de> Deserialize<'de> for RawGrid {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        use serde::de::Error as _;
        let mut grid = RawGrid::default();
        for (key, v) in toml::Table::deserialize(d)? {
            if key != "zip" {
                grid.axes.insert(key.clone(), raw_axis(&key, v).map_err(D::Error::custom)?);
                continue;
            }
            let toml::Value::Array(groups) = v else {
                return Err(D::Error::custom("grid.zip: expected a list of tables [[grid.zip]]"));
            };
            for g in groups {
                let toml::Value::Table(g) = g else {
                    return Err(D::Error::custom("grid.zip: expected a list of tables [[grid.zip]]"));
                };
                let axes = g
                    .into_iter()
                    .map(|(k, v)| Ok((k.clone(), raw_axis(&k, v)?)))
                    .collect::<std::result::Result<_, String>>();
                grid.zip.push(axes.map_err(D::Error::custom)?);
            }
        }
        Ok(grid)
    }
}

fn raw_axis(key: &str, v: toml::Value) -> std::result::Result<RawAxis, String> {
    match v {
        toml::Value::Array(v) => Ok(RawAxis::List(v)),
        toml::Value::Table(t) => t.try_into().map(RawAxis::Range).map_err(|e: toml::de::Error| {
            format!(
                "grid.\"{key}\": {} (a range is {{ from, to, steps, scale = \"linear\" or \"log\" }})",
                one_line(e.message())
            )
        }),
        other => Err(format!(
            "grid.\"{key}\": expected a list of values or a range {{ from, to, steps, scale }}, got {}",
            other.type_str()
        )),
    }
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

/// One grid value.
pub(crate) use crate::learner::params::Value;

/// A swept parameter: its dotted path, values and spacing.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Axis {
    pub(crate) path: String,
    pub(crate) values: Vec<Value>,
    pub(crate) scale: Scale,
}

/// The swept dimensions: independent axes, and groups of axes that move together.
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum Dim {
    Single(Axis),
    Zip(Vec<Axis>),
}

impl Dim {
    pub(crate) fn len(&self) -> usize {
        match self {
            Dim::Single(a) => a.values.len(),
            Dim::Zip(v) => v[0].values.len(),
        }
    }
    pub(crate) fn axes(&self) -> &[Axis] {
        match self {
            Dim::Single(a) => std::slice::from_ref(a),
            Dim::Zip(v) => v,
        }
    }
}

/// The run section of a spec.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct RunSection {
    pub(crate) trials: u64,
    pub(crate) curve_every: u64,
    pub(crate) snapshots: Vec<u64>,
    pub(crate) snapshot_replicates: u64,
    pub(crate) early_stop: Option<u64>,
    /// Runs per chunk (a part written at once); `None` picks it from the sweep's size.
    pub(crate) chunk_runs: Option<u64>,
}

/// Everything one grid point runs with.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct PointConfig {
    pub(crate) body: BodySpec,
    pub(crate) learner: LearnerParams,
    pub(crate) plan: RunPlan,
    /// The swept values of this point, by path.
    pub(crate) values: Vec<(String, Value)>,
}

impl PointConfig {
    /// The point's identity for its seeds: [`crate::plan::point_key`] of its swept values.
    pub(crate) fn key(&self) -> u64 {
        crate::plan::point_key(self.values.iter().map(|(p, v)| {
            let v = match v {
                Value::Num(x) => crate::plan::Swept::Num(*x),
                Value::Str(s) => crate::plan::Swept::Str(s),
            };
            (p.as_str(), v)
        }))
    }
}

/// A validated sweep.
#[derive(Debug, Clone)]
pub struct Sweep {
    pub(crate) name: String,
    pub(crate) description: String,
    pub(crate) seed: u64,
    pub replicates: u64,
    /// The body every point runs (its kind cannot be swept).
    pub(crate) body: BodyKind,
    pub(crate) run: RunSection,
    pub(crate) dims: Vec<Dim>,
    pub(crate) points: Vec<PointConfig>,
    /// The effective spec (overrides applied), canonical TOML; a table body's `path` absolute
    /// (a folder records it relative to itself, see [`Sweep::recorded`]).
    pub(crate) canonical: String,
    /// SHA-256 of `canonical`, hex, but for a table body's `path`: its files' SHA-256s identify
    /// it, so the hash does not depend on where the checkout lives.
    pub hash: String,
    /// The `[map]` section of an adaptive map, whose `points` are then some of its finest grid's.
    pub(crate) map: Option<crate::spec::map::MapSpec>,
    /// The `--set` overrides applied to the spec file (already in `canonical`; a folder records
    /// them to say how its spec came about).
    pub(crate) overrides: Vec<String>,
}

impl Sweep {
    /// The effective spec as a file in folder `dir` records it (a sweep's manifest, a Slurm
    /// job's spec): [`Sweep::canonical`] with a table body's `path` relative to `dir`, so that
    /// parsing it as a file in `dir` finds the body wherever `dir` and the body move together.
    pub(crate) fn recorded(&self, dir: &Path) -> String {
        if self.body != BodyKind::Table {
            return self.canonical.clone();
        }
        let mut table: toml::Table = toml::from_str(&self.canonical).expect("the canonical spec is TOML");
        let body = table.get_mut("body").and_then(toml::Value::as_table_mut).expect("a table body's [body]");
        let path = body.get("path").and_then(toml::Value::as_str).expect("a table body's path");
        let rel = crate::fsutil::relative_to(Path::new(path), dir);
        body.insert("path".into(), toml::Value::String(rel.to_string_lossy().into_owned()));
        toml::to_string(&table).expect("the canonical spec serialises")
    }

    /// The seed of `replicate` of point `point` (of `points`): `run_seed(seed, point_key(the
    /// point's swept values), replicate)`, for a map's point counting from its first replicate.
    /// It follows the point's values, not its index, so that a grown grid keeps its runs.
    pub(crate) fn seed_of(&self, point: u64, replicate: u64) -> u64 {
        let first = self.map.as_ref().map_or(0, |m| m.origin(point as usize).1);
        crate::plan::run_seed(self.seed, self.points[point as usize].key(), first + replicate)
    }

    pub(crate) fn runs(&self) -> u64 {
        self.points.len() as u64 * self.replicates
    }

    /// The swept parameter paths in column order.
    pub(crate) fn axis_paths(&self) -> Vec<String> {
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

/// The longest description a spec may have (the manifest records it).
const MAX_DESCRIPTION: usize = 64 << 10;

/// The longest spec file read (the specs shipped are a few kB).
const SPEC_LIMIT: u64 = 1 << 20;

/// Reads, overrides and validates a sweep spec file within `limits`.
pub(crate) fn load_with(path: &Path, sets: &[String], limits: &Limits) -> Result<Sweep> {
    let src = crate::fsutil::read_regular_text(path, SPEC_LIMIT)?;
    parse_with(&src, path, sets, limits)
}

/// Parses and validates a sweep spec given as text (`file` names it in errors), with the
/// default caps but `max_runs`.
pub fn parse(src: &str, file: &Path, sets: &[String], max_runs: u64) -> Result<Sweep> {
    parse_with(src, file, sets, &Limits::with_runs(max_runs))
}

/// [`parse`] within `limits`.
pub(crate) fn parse_with(src: &str, file: &Path, sets: &[String], limits: &Limits) -> Result<Sweep> {
    let mut table: toml::Table = toml::from_str(src).map_err(|e| toml_error(file, src, e))?;
    apply_overrides(&mut table, sets)?;
    let table_body = resolve_table_body(&mut table, file).map_err(|e| at(src, file, e))?;
    let canonical = toml::to_string(&table).map_err(|e| Error::file(file, format!("cannot serialise spec: {e}")))?;
    let raw: RawSpec = toml::from_str(&canonical).map_err(|e| {
        // Report against the user's own text where possible.
        match toml::from_str::<RawSpec>(src) {
            Err(e2) if sets.is_empty() => toml_error(file, src, e2),
            _ => set_error(src, file, sets, e),
        }
    })?;
    let hash = spec_hash(&table, &canonical, table_body.is_some())?;
    let mut sweep = validate(raw, canonical, hash, limits, table_body).map_err(|e| at(src, file, e))?;
    sweep.overrides = sets.to_vec();
    Ok(sweep)
}

/// `, differing in KEY (OLD recorded, NEW given), ...` for a folder's refusal of another spec
/// (see [`differing_keys`]), or nothing when no key differs.
pub(crate) fn differences(recorded: &str, given: &str) -> String {
    let keys = differing_keys(recorded, given);
    if keys.is_empty() { String::new() } else { format!(", differing in {}", keys.join(", ")) }
}

/// The dotted keys whose values differ between two effective specs (canonical TOML, as a folder
/// records them), each as `key (OLD recorded, NEW given)`, in key order; a key only one side has
/// shows `none` on the other. Empty when they are the same spec.
fn differing_keys(recorded: &str, given: &str) -> Vec<String> {
    changed_keys(recorded, given)
        .into_iter()
        .map(|(k, old, new)| format!("{k} ({old} recorded, {new} given)"))
        .collect()
}

/// [`differing_keys`] as `(key, old value, new value)`; a grid axis is the key `grid."PATH"`.
pub(crate) fn changed_keys(recorded: &str, given: &str) -> Vec<(String, String, String)> {
    fn flatten(prefix: &str, v: &toml::Value, out: &mut BTreeMap<String, String>) {
        match v.as_table() {
            // (A grid axis, a range's table too, is one value.)
            Some(t) if !t.is_empty() && !prefix.starts_with("grid.") => {
                for (k, v) in t {
                    let key = match prefix {
                        "" => k.clone(),
                        // A grid axis is a quoted dotted key of [grid], as --set spells it.
                        "grid" => format!("grid.\"{k}\""),
                        _ => format!("{prefix}.{k}"),
                    };
                    flatten(&key, v, out);
                }
            }
            _ => {
                out.insert(prefix.to_string(), v.to_string());
            }
        }
    }
    let keys = |s: &str| {
        let mut out = BTreeMap::new();
        if let Ok(t) = toml::from_str::<toml::Table>(s) {
            flatten("", &toml::Value::Table(t), &mut out);
        }
        out
    };
    let (old, new) = (keys(recorded), keys(given));
    let names: std::collections::BTreeSet<&String> = old.keys().chain(new.keys()).collect();
    let none = String::from("none");
    names
        .into_iter()
        .filter(|k| old.get(*k) != new.get(*k))
        .map(|k| (k.clone(), old.get(k).unwrap_or(&none).clone(), new.get(k).unwrap_or(&none).clone()))
        .collect()
}

/// SHA-256 (hex) of the effective spec `canonical` (the text of `table`); for a table body, of
/// it without `body.path` (its `body.sha256` pins the files, wherever they are).
fn spec_hash(table: &toml::Table, canonical: &str, table_body: bool) -> Result<String> {
    let text = if table_body {
        let mut t = table.clone();
        if let Some(b) = t.get_mut("body").and_then(toml::Value::as_table_mut) {
            b.remove("path");
        }
        toml::to_string(&t).map_err(|e| Error::config("body", format!("cannot serialise spec: {e}")))?
    } else {
        canonical.to_string()
    };
    Ok(Sha256::digest(text.as_bytes()).iter().map(|b| format!("{b:02x}")).collect())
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

/// An error that the `--set` overrides made: names the first `--set` argument after which the
/// spec no longer reads, and the problem without the positions of the rewritten text.
fn set_error(src: &str, file: &Path, sets: &[String], e: toml::de::Error) -> Error {
    let reads = |n: usize| -> bool {
        let Ok(mut t) = toml::from_str::<toml::Table>(src) else { return false };
        apply_overrides(&mut t, &sets[..n]).is_ok()
            && toml::to_string(&t).is_ok_and(|c| toml::from_str::<RawSpec>(&c).is_ok())
    };
    let culprit = (1..=sets.len()).find(|&n| !reads(n)).map_or(sets.len(), |n| n) - 1;
    Error::file(file, format!("--set {}: {}", sets[culprit], one_line(e.message())))
}

/// `missing field `x`` as the spec's reader means it: a missing section, or a key missing
/// from the section whose header starts at `at`.
fn missing_what(src: &str, at: usize, msg: &str) -> Option<String> {
    let field = msg.strip_prefix("missing field `")?.split('`').next()?;
    let line = src[at.min(src.len())..].lines().next().unwrap_or("").trim();
    Some(match line.strip_prefix('[').and_then(|l| l.split(']').next()) {
        Some(section) if at > 0 => format!("[{section}]: missing key `{field}`"),
        _ if ["run", "body"].contains(&field) => {
            format!("missing section [{field}] (every spec needs one; see README, Sweep specs)")
        }
        _ => format!("missing top-level key `{field}`"),
    })
}

fn toml_error(file: &Path, src: &str, e: toml::de::Error) -> Error {
    let msg = one_line(e.message());
    if let Some(what) = e.span().and_then(|s| missing_what(src, s.start, &msg)) {
        return Error::file(file, what);
    }
    match e.span() {
        Some(span) => {
            // A grid axis's error points at its table; point at the axis's own line.
            let axis_line = msg.strip_prefix("grid.\"").and_then(|m| m.split('"').next()).and_then(|key| {
                let from = span.start.min(src.len());
                let quoted = format!("\"{key}\"");
                src[from..].match_indices('\n').map(|(i, _)| from + i + 1).find(|&i| {
                    let l = src[i..].trim_start();
                    l.starts_with(&quoted) || l.strip_prefix(key).is_some_and(|r| r.trim_start().starts_with('='))
                })
            });
            let start = axis_line.unwrap_or(span.start);
            let before = &src[..start.min(src.len())];
            let line = before.matches('\n').count() + 1;
            let col = start - before.rfind('\n').map_or(0, |p| p + 1) + 1;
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

/// An empty vector with room for `n` items, or an error naming `key` when they would take more
/// than half the memory this machine has available, or the allocation fails (never an abort).
fn reserve<T>(key: &str, n: u64, what: &str) -> Result<Vec<T>> {
    let bytes = n as f64 * std::mem::size_of::<T>() as f64;
    let refuse = || {
        Error::config(
            key,
            format!("{n} {what} need {:.1} GB, more than this machine can give; shrink the grid", bytes / 1e9),
        )
    };
    if crate::machine::available().is_some_and(|m| bytes > m as f64 / 2.0) {
        return Err(refuse());
    }
    let mut v = Vec::new();
    v.try_reserve_exact(usize::try_from(n).unwrap_or(usize::MAX)).map_err(|_| refuse())?;
    Ok(v)
}

fn value_of(path: &str, v: &toml::Value) -> Result<Value> {
    match v {
        toml::Value::Integer(i) => Ok(Value::Num(*i as f64)),
        toml::Value::Float(x) => Ok(Value::Num(*x)),
        toml::Value::String(s) => Ok(Value::Str(s.clone())),
        other => Err(Error::config(path, format!("expected a number or a string, got {}", other.type_str()))),
    }
}

/// `x` rounded to 12 significant digits (the nearest double of its 12-digit decimal).
fn round_sig(x: f64) -> f64 {
    format!("{x:.11e}").parse().unwrap_or(x)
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
            // The ends are the numbers the spec gives; inner values are rounded to 12
            // significant digits, so that `4.0` in a spec is 4.0 in the tables (not
            // 4.000000000000001) and a value can be selected by the number a reader writes.
            let mut vals = reserve(&key, n, "values")?;
            vals.extend((0..n).map(|k| {
                if k == 0 || k == n - 1 {
                    return Value::Num(if k == 0 { r.from } else { r.to });
                }
                let u = k as f64 / (n - 1) as f64;
                Value::Num(round_sig(match r.scale {
                    Scale::Linear => r.from + u * (r.to - r.from),
                    Scale::Log => (r.from.ln() + u * (r.to.ln() - r.from.ln())).exp(),
                }))
            }));
            (vals, r.scale)
        }
    };
    if values.is_empty() {
        return Err(Error::config(key, "the axis is empty: give at least one value"));
    }
    Ok(Axis { path: path.to_string(), values, scale })
}

fn whole(path: &str, v: f64) -> Result<u64> {
    if v.fract() != 0.0 || v < 0.0 {
        return Err(Error::config(path, format!("must be a whole number >= 0 (got {v})")));
    }
    Ok(v as u64)
}

/// The learner option a value of `learner.<k>` sets (`key` names it in errors).
fn learner_option(key: &str, k: &str, v: &Value) -> Result<LearnerOptions> {
    let mut o = LearnerOptions::default();
    params::find(key, k)?.set(&mut o, key, v)?;
    Ok(o)
}

/// Applies one assignment to a point's config.
fn assign(cfg: &mut PointConfig, run: &mut RunSection, path: &str, v: &Value) -> Result<()> {
    let key = path;
    if path == plan::TRIALS {
        run.trials = whole(key, num(key, v)?)?;
        return Ok(());
    }
    if path == plan::EARLY_STOP {
        run.early_stop = Some(whole(key, num(key, v)?)?);
        return Ok(());
    }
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
        _ => Err(Error::config(
            key,
            format!(
                "unknown parameter path; sweepable: body.<parameter>, body.nt, body.no, learner.<key>, {}, {}",
                plan::TRIALS,
                plan::EARLY_STOP
            ),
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
            let m = crate::spec::map::check(m, &map_axes(&raw.grid))?;
            (m.replicates(), Some(m))
        }
    };
    if replicates == 0 {
        return Err(Error::config("replicates", "must be >= 1"));
    }
    let body = body_section(&raw.body, table_body)?;
    // The same options as the command line's, laid over the defaults the same way.
    let learner = learner_section(&raw.learner)?.apply(LearnerParams::default())?;
    let run = run_section(raw.run)?;
    check_trials(plan::TRIALS, run.trials, limits)?;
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
        None => {
            let n = check_size(&dims, replicates, limits.max_runs)?;
            let mut ids = reserve("grid", n, "grid points")?;
            ids.extend(0..n);
            ids
        }
        Some(m) => m.check_runs(limits.max_runs)?,
    };
    let base = PointConfig {
        body,
        learner,
        plan: RunPlan { trials: run.trials, early_stop: run.early_stop, thresholds },
        values: Vec::new(),
    };
    // Expand and validate every point (first axis slowest).
    let mut points = reserve("grid", ids.len() as u64, "grid points")?;
    for &idx in &ids {
        points.push(grid_point(&dims, &base, &run, idx, limits)?);
    }
    let max_trials = points.iter().map(|p| p.plan.trials).max().unwrap_or(run.trials);
    if let Some(&t) = run.snapshots.iter().find(|&&t| t > max_trials) {
        return Err(Error::config("run.snapshots", format!("trial {t} is beyond {} = {max_trials}", plan::TRIALS)));
    }
    check_table_bytes(&points, replicates, &run, limits)?;
    if raw.description.len() > MAX_DESCRIPTION {
        return Err(Error::config(
            "description",
            format!(
                "is {} bytes, more than the {MAX_DESCRIPTION} a manifest records; shorten it",
                raw.description.len()
            ),
        ));
    }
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
        overrides: Vec::new(),
    })
}

/// What a `[map]` section needs of each grid axis: its path and, for a range, its steps.
fn map_axes(grid: &RawGrid) -> crate::spec::map::GridShape {
    crate::spec::map::GridShape {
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
/// `steps - 1`, checked by [`crate::spec::map::check`]).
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

/// The options of the `[learner]` section, each key checked and parsed by its parameter.
fn learner_section(raw: &BTreeMap<String, toml::Value>) -> Result<LearnerOptions> {
    let mut o = LearnerOptions::default();
    for (k, v) in raw {
        let path = format!("learner.{k}");
        params::find(&path, k)?.set(&mut o, &path, &value_of(&path, v)?)?;
    }
    Ok(o)
}

/// The `[run]` section, checked.
fn run_section(rr: RawRun) -> Result<RunSection> {
    if rr.trials == 0 {
        return Err(Error::config(plan::TRIALS, "must be >= 1"));
    }
    let curve_every = rr.curve_every.unwrap_or(plan::default_curve_every(rr.trials));
    if curve_every == 0 {
        return Err(Error::config("run.curve_every", "must be >= 1"));
    }
    if rr.early_stop == Some(0) {
        return Err(Error::config(plan::EARLY_STOP, "must be >= 1 trial (or leave it out)"));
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
        curve_bytes += replicates as f64 * CurveSchedule::new(run.curve_every, p.plan.trials).points() as f64 * 24.0;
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
        return Err(Error::config(plan::TRIALS, "must be >= 1"));
    }
    let swept_key = |p: &str| if cfg.values.iter().any(|(v, _)| v == p) { format!("grid.{p}") } else { p.to_string() };
    check_trials(&swept_key(plan::TRIALS), cfg.plan.trials, limits)?;
    check_quadrature(&swept_key("body.resolution"), &cfg.body, limits)?;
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
        Error::Config { key, msg } if key.starts_with(params::SIGMA.path) => {
            let from = [key.as_str(), params::SIGMA.path].into_iter().find(|k| cfg.values.iter().any(|(p, _)| p == k));
            Error::config(from.map_or(key.clone(), |k| format!("grid.{k}")), msg)
        }
        e => e,
    };
    cfg.learner = params::check_widths(cfg.learner.validate().map_err(swept)?).map_err(width)?;
    cfg.body.check_needs(body_needs(&cfg.learner, false)).map_err(swept)?;
    cfg.body.build().map_err(swept)?;
    Ok(cfg)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::learner::{Adapt, Rule};

    /// A small valid spec: a 2 x 2 grid over eta and sigma on slide1d.
    const SPEC: &str = r#"name = "t"
seed = 7
replicates = 3

[body]
kind = "slide1d"
nt = 6
no = 6

[learner]
rule = "hebbian"
eta = 0.2
eta_t = 2.0

[run]
trials = 500
curve_every = 50
snapshots = [0, 500]

[grid]
"learner.eta" = [0.1, 0.3]
"learner.sigma" = { from = 0.5, to = 2.0, steps = 2, scale = "log" }
"#;

    fn parse_spec(src: &str, sets: &[&str]) -> Result<Sweep> {
        let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
        parse(src, Path::new("t.toml"), &sets, DEFAULT_MAX_RUNS)
    }

    /// The error of `src` with `sets`, which must fail.
    fn err(src: &str, sets: &[&str]) -> String {
        match parse_spec(src, sets) {
            Ok(_) => panic!("accepted:\n{src}\nwith {sets:?}"),
            Err(e) => e.to_string(),
        }
    }

    /// `SPEC` with `from` replaced by `to` (which must be in it).
    fn edit(from: &str, to: &str) -> String {
        assert!(SPEC.contains(from), "{from}");
        SPEC.replace(from, to)
    }

    /// Asserts that the error names every needle, on one line.
    fn names(e: &str, needles: &[&str]) {
        assert!(!e.contains('\n'), "more than one line: {e}");
        for n in needles {
            assert!(e.contains(n), "{e:?} does not name {n:?}");
        }
    }

    /// Two effective specs differ in exactly the keys whose values differ (a grid axis as --set
    /// spells it, a key only one side has as `none`); a spec has no differences with itself.
    #[test]
    fn differing_keys_name_each_changed_value() {
        let a = parse_spec(SPEC, &[]).unwrap().canonical;
        assert!(differing_keys(&a, &a).is_empty());
        assert_eq!(differences(&a, &a), "");
        let b = parse_spec(SPEC, &["replicates=9", "run.early_stop=50", r#"grid."learner.sigma"=[0.1]"#]).unwrap();
        let keys = differing_keys(&a, &b.canonical);
        assert_eq!(keys.len(), 3, "{keys:?}");
        assert!(keys.contains(&"replicates (3 recorded, 9 given)".to_string()), "{keys:?}");
        assert!(keys.iter().any(|k| k.starts_with(r#"grid."learner.sigma" ("#)), "{keys:?}");
        assert!(keys.contains(&"run.early_stop (none recorded, 50 given)".to_string()), "{keys:?}");
    }

    /// A valid spec gives its points in grid order (first axis slowest) with the fixed values
    /// beneath the swept ones, its run section, its seeds, and a hash of its canonical text that
    /// is the hash of the same spec parsed again from that text.
    #[test]
    fn a_valid_spec_parses_and_round_trips() {
        let s = parse_spec(SPEC, &[]).unwrap();
        assert_eq!((s.name.as_str(), s.seed, s.replicates, s.body, s.runs()), ("t", 7, 3, BodyKind::Slide1d, 12));
        assert_eq!(s.axis_paths(), ["learner.eta", "learner.sigma"]);
        assert_eq!(
            s.run,
            RunSection {
                trials: 500,
                curve_every: 50,
                snapshots: vec![0, 500],
                snapshot_replicates: 1,
                early_stop: None,
                chunk_runs: None
            }
        );
        let got: Vec<(f64, f64, f64)> =
            s.points.iter().map(|p| (p.learner.eta, p.learner.sigma_t, p.learner.sigma_o)).collect();
        assert_eq!(got, [(0.1, 0.5, 0.5), (0.1, 2.0, 2.0), (0.3, 0.5, 0.5), (0.3, 2.0, 2.0)]);
        for p in &s.points {
            assert_eq!((p.learner.rule, p.learner.eta_t, p.learner.eta_o), (Rule::Hebbian, 2.0, 0.5));
            assert_eq!((p.body.nt, p.body.no, p.plan.trials), (6, 6, 500));
        }
        assert_eq!(
            s.points[1].values,
            [("learner.eta".into(), Value::Num(0.1)), ("learner.sigma".into(), Value::Num(2.0))]
        );
        assert_eq!(s.seed_of(2, 1), crate::plan::run_seed(7, s.points[2].key(), 1));
        assert_eq!(s.hash.len(), 64);
        let again = parse_spec(&s.canonical, &[]).unwrap();
        assert_eq!((again.canonical, again.hash, again.points), (s.canonical.clone(), s.hash.clone(), s.points));
        // curve_every defaults to a hundredth of the trials.
        assert_eq!(parse_spec(&edit("curve_every = 50\n", ""), &[]).unwrap().run.curve_every, 5);
    }

    /// A range axis's ends are the spec's own numbers and its inner values have 12 significant
    /// digits, on both scales (the log ends were 4.000000000000001 before).
    #[test]
    fn range_values_are_the_numbers_a_reader_writes() {
        let grid = |range: &str| {
            let s =
                parse_spec(&edit("\"learner.eta\" = [0.1, 0.3]", &format!("\"learner.eta\" = {range}")), &[]).unwrap();
            // eta is the first (slowest) of two axes; sigma has two values.
            s.points.iter().step_by(2).map(|p| p.learner.eta).collect::<Vec<f64>>()
        };
        let log = grid("{ from = 0.01, to = 0.4, steps = 7, scale = \"log\" }");
        assert_eq!((log[0], log[6]), (0.01, 0.4));
        let sig = |x: f64| format!("{x:.11e}").parse::<f64>().unwrap();
        assert!(log.iter().all(|&x| x == sig(x)), "{log:?}");
        assert_eq!(grid("{ from = 0.1, to = 0.7, steps = 7 }"), [0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7]);
        assert_eq!(grid("{ from = 0.25, to = 0.25, steps = 1 }"), [0.25]);
    }

    /// `--set` overrides change the spec (and so its hash) as if written in it: a fixed value,
    /// a new learner key, a grid axis by its quoted path.
    #[test]
    fn overrides_apply_as_if_written() {
        let base = parse_spec(SPEC, &[]).unwrap();
        let s = parse_spec(SPEC, &["replicates=5", "learner.adapt=anneal", "grid.\"learner.eta\"=[0.2]"]).unwrap();
        assert_eq!((s.replicates, s.points.len()), (5, 2));
        assert!(s.points.iter().all(|p| p.learner.adapt == Adapt::Anneal && p.learner.eta == 0.2));
        assert_ne!(s.hash, base.hash);
        let written = edit("eta_t = 2.0\n", "eta_t = 2.0\nadapt = \"anneal\"\n")
            .replace("replicates = 3", "replicates = 5")
            .replace("\"learner.eta\" = [0.1, 0.3]", "\"learner.eta\" = [0.2]");
        assert_eq!(parse_spec(&written, &[]).unwrap().hash, s.hash);
        names(&err(SPEC, &["replicates"]), &["--set", "KEY=VALUE"]);
    }

    /// Each class of bad value is refused with a one-line error naming its key (and, where the
    /// key is in the file, its line).
    #[test]
    fn bad_values_name_their_key() {
        let cases: Vec<(String, Vec<&str>)> = vec![
            // Learner bounds, from [learner] and from a grid axis.
            (edit("eta = 0.2", "eta = 1.5"), vec!["t.toml:12:", "learner.eta", "<= 1"]),
            (edit("eta_t = 2.0", "eta_t = -1"), vec!["learner.eta_t", ">= 0"]),
            (edit("eta = 0.2", "eta = 0.2\nsigma = 0"), vec!["learner.sigma", "> 0"]),
            (edit("eta = 0.2", "eta = 0.2\nsigma_o = 1e-200"), vec!["learner.sigma_o", "square"]),
            (edit("[0.1, 0.3]", "[0.1, -0.3]"), vec!["t.toml:21:", "grid.learner.eta", "got -0.3"]),
            (edit("from = 0.5", "from = 1e-170"), vec!["grid.learner.sigma", "square"]),
            // Types and names.
            (edit("eta = 0.2", "eta = \"fast\""), vec!["learner.eta", "expected a number"]),
            (edit("rule = \"hebbian\"", "rule = \"oja\""), vec!["learner.rule", "self-decay"]),
            (edit("rule = \"hebbian\"", "rule = 3"), vec!["learner.rule", "expected a string"]),
            (edit("eta_t = 2.0", "eta_t = 2.0\ninit = \"uniform:2\""), vec!["learner.init", "uniform:SCALE"]),
            (edit("[0.1, 0.3]", "[\"a\"]"), vec!["grid.learner.eta", "expected a number"]),
            // The body and the run.
            (edit("kind = \"slide1d\"", "kind = \"slide3d\""), vec!["body.kind", "slide3d"]),
            (edit("nt = 6", "nt = 0"), vec!["body.nt"]),
            (edit("trials = 500", "trials = 0"), vec!["run.trials", ">= 1"]),
            (edit("curve_every = 50", "curve_every = 0"), vec!["run.curve_every"]),
            (edit("snapshots = [0, 500]", "snapshots = [0, 600]"), vec!["run.snapshots", "600"]),
            (edit("[run]", "[run]\nearly_stop = 0"), vec!["run.early_stop"]),
            (edit("replicates = 3", "replicates = 0"), vec!["replicates", ">= 1"]),
            (edit("name = \"t\"", "name = \" \""), vec!["name", "empty"]),
            (edit("[body]", "[metrics]\nwrong_threshold = -1.0\n\n[body]"), vec!["metrics.wrong_threshold"]),
            // Malformed TOML: its line and column.
            (edit("seed = 7", "seed = = 7"), vec!["t.toml:2:"]),
        ];
        for (src, needles) in cases {
            names(&err(&src, &[]), &needles);
        }
        names(&err(SPEC, &["learner.sigma=-1"]), &["learner.sigma", "-1"]);
    }

    /// Unknown keys are refused, naming the key and (in the file) its line: in `[learner]`, at
    /// the top level, as a grid path, as an override.
    #[test]
    fn unknown_keys_are_refused() {
        let e = err(&edit("eta_t = 2.0", "eta_t = 2.0\nsigmaa = 1"), &[]);
        names(&e, &["t.toml:14:", "learner.sigmaa", "unknown learner key", "sigma_t"]);
        names(&err(&edit("seed = 7", "seed = 7\nsead = 8"), &[]), &["t.toml", "sead"]);
        names(&err(&edit("\"learner.eta\"", "\"learner.etaa\""), &[]), &["grid.learner.etaa", "unknown learner key"]);
        names(&err(&edit("\"learner.eta\"", "\"lerner.eta\""), &[]), &["grid.lerner.eta", "sweepable"]);
        names(&err(&edit("\"learner.eta\"", "\"body.kind\""), &[]), &["body.kind", "cannot be swept"]);
        names(&err(SPEC, &["learner.sigmaa=1"]), &["sigmaa"]);
    }

    /// An empty grid axis or zip group is refused, and a grid with no axes is one point.
    #[test]
    fn empty_grids() {
        names(&err(&edit("[0.1, 0.3]", "[]"), &[]), &["grid.learner.eta", "empty"]);
        names(&err(&edit("steps = 2", "steps = 0"), &[]), &["grid.learner.sigma", "steps"]);
        let zip = edit("[grid]", "[[grid.zip]]\n\n[grid]");
        names(&err(&zip, &[]), &["grid.zip[0]", "empty"]);
        let unequal = edit(
            "[grid]\n\"learner.eta\" = [0.1, 0.3]\n",
            "[[grid.zip]]\n\"learner.eta\" = [0.1, 0.3]\n\"learner.eta_o\" = [1.0]\n\n[grid]\n",
        );
        names(&err(&unequal, &[]), &["grid.zip[0]", "equal lengths"]);
        let twice = edit("[grid]\n", "[[grid.zip]]\n\"learner.eta\" = [0.5]\n\n[grid]\n");
        names(&err(&twice, &[]), &["grid.learner.eta", "twice"]);
        let none = SPEC[..SPEC.find("[grid]").unwrap()].to_string();
        let s = parse_spec(&none, &[]).unwrap();
        assert_eq!((s.points.len(), s.dims.len(), s.points[0].learner.eta), (1, 0, 0.2));
    }

    /// Grids beyond the caps are refused before any point is built: too many runs (as points x
    /// replicates, or one axis's steps), too many trials, too large tables or event tables.
    #[test]
    fn too_large_grids_are_refused() {
        let e = parse(SPEC, Path::new("t.toml"), &[], 11).unwrap_err().to_string();
        names(&e, &["grid", "2 x 2 = 4 points x 3 replicates = 12 runs", "cap of 11", "--max-runs"]);
        let huge = edit("steps = 2", "steps = 100000000000");
        names(&err(&huge, &[]), &["grid.learner.sigma", "--max-runs"]);
        let limits = |f: fn(&mut Limits)| {
            let mut l = Limits::DEFAULT;
            f(&mut l);
            l
        };
        let with = |l: Limits| parse_with(SPEC, Path::new("t.toml"), &[], &l).unwrap_err().to_string();
        names(&with(limits(|l| l.max_trials = 499)), &["run.trials", "--max-trials"]);
        names(&with(limits(|l| l.max_table_bytes = 100)), &["run.snapshots", "GB", "--max-table-bytes"]);
        names(&with(limits(|l| l.max_quadrature = 1000)), &["body.resolution", "--max-quadrature"]);
        let swept = edit("[grid]\n", "[grid]\n\"run.trials\" = [500, 1000]\n");
        let l = limits(|l| l.max_trials = 700);
        let e = parse_with(&swept.replace("[0, 500]", "[0]"), Path::new("t.toml"), &[], &l).unwrap_err().to_string();
        names(&e, &["grid.run.trials", "--max-trials"]);
        assert!(parse_with(SPEC, Path::new("t.toml"), &[], &Limits::with_runs(12)).is_ok());
    }

    /// A skin-scale arm2d (4,096 nodes a layer, default resolution; its table integrates in about
    /// 30 s of CPU) passes the default quadrature cap on its shadow-box estimate, though every
    /// focus against every o-node is 7x the cap; twice the resolution (16x the work) is refused.
    #[test]
    fn the_quadrature_cap_counts_the_shadow_boxes() {
        let mut body = BodySpec::new(BodyKind::Arm2d);
        body.set("nt", 4096.0).unwrap();
        body.set("no", 4096.0).unwrap();
        let coarse = 4096f64.powi(2) * 8f64.powi(4);
        assert!(coarse > DEFAULT_MAX_QUADRATURE as f64);
        check_quadrature("body.resolution", &body, &Limits::DEFAULT).expect("within the cap");
        let e = body.build().unwrap().quadrature_evaluations(8.0).unwrap();
        assert!(e < coarse / 10.0 && e > 1e9, "{e:e}");
        body.set("resolution", 16.0).unwrap();
        let err = check_quadrature("body.resolution", &body, &Limits::DEFAULT).unwrap_err().to_string();
        assert!(err.contains("body.resolution") && err.contains("--max-quadrature"), "{err}");
    }
}
