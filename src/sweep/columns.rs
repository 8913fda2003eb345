//! The parameter columns of `runs` and `points`: the swept paths, then every other parameter of
//! a point (the body's kind, nodes and geometry, the learner's, the run's length), constants
//! too, with their Parquet types (see `schema`).

use crate::learner::params::{PARAMS, Param, Recorded, by_path};
use crate::schema::col;
use crate::spec::{PointConfig, Sweep, Value};
use polars::prelude::*;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Kind {
    Float,
    Int,
    Str,
}

/// One parameter column.
#[derive(Debug, Clone)]
pub(crate) struct ParamCol {
    pub(crate) name: String,
    kind: Kind,
}

/// The fixed parameter columns: the body's kind, nodes and geometry parameters
/// (`body.<name>`), the learner parameters recorded always (see [`Recorded`]), the run's length.
fn fixed(sweep: &Sweep) -> Vec<(String, Kind)> {
    let body = [(col::BODY_KIND, Kind::Str), (col::BODY_NT, Kind::Int), (col::BODY_NO, Kind::Int)];
    let geometry = sweep.points.first().map_or(&[][..], |p| p.body.params.defs());
    let learner = PARAMS.iter().filter(|p| p.recorded == Recorded::Always).map(|p| (p.path, learner_kind(p)));
    body.into_iter()
        .map(|(n, k)| (n.to_string(), k))
        .chain(geometry.iter().map(|d| (format!("{BODY_PREFIX}{}", d.name), Kind::Float)))
        .chain(learner.map(|(n, k)| (n.to_string(), k)))
        .chain([(col::RUN_TRIALS.to_string(), Kind::Int)])
        .collect()
}

/// The prefix of a body parameter's column.
const BODY_PREFIX: &str = "body.";

fn learner_kind(p: &Param) -> Kind {
    if p.is_number() { Kind::Float } else { Kind::Str }
}

/// The parameter columns of a sweep: swept paths first, then the fixed ones.
pub(crate) fn param_columns(sweep: &Sweep) -> Vec<ParamCol> {
    let fixed = fixed(sweep);
    let mut cols: Vec<ParamCol> = Vec::new();
    for path in sweep.axis_paths() {
        let kind = fixed.iter().find(|f| f.0 == path).map(|f| f.1).unwrap_or(match by_path(&path) {
            Some(p) => learner_kind(p),
            None if path == col::RUN_EARLY_STOP => Kind::Int,
            None => Kind::Float,
        });
        cols.push(ParamCol { name: path, kind });
    }
    for (name, kind) in fixed {
        if !cols.iter().any(|c| c.name == name) {
            cols.push(ParamCol { name, kind });
        }
    }
    cols
}

/// Whether some point steers its competition coefficients: then the tables carry them too
/// (see `schema`).
pub(crate) fn steering(configs: &[PointConfig]) -> bool {
    configs.iter().any(|c| c.learner.adapt.steers_competition())
}

/// Whether some point adapts its widths: then the tables carry the widths (see `schema`).
pub(crate) fn adapting(configs: &[PointConfig]) -> bool {
    configs.iter().any(|c| c.learner.adapt != crate::learner::Adapt::None)
}

fn value(cfg: &PointConfig, name: &str) -> Value {
    if let Some((_, v)) = cfg.values.iter().find(|(p, _)| p == name) {
        return v.clone();
    }
    if let Some(v) = by_path(name).and_then(|p| p.get(&cfg.learner)) {
        return v;
    }
    match name {
        col::BODY_KIND => Value::Str(cfg.body.kind.name().into()),
        col::BODY_NT => Value::Num(cfg.body.nt as f64),
        col::BODY_NO => Value::Num(cfg.body.no as f64),
        col::RUN_TRIALS => Value::Num(cfg.plan.trials as f64),
        _ => match name.strip_prefix(BODY_PREFIX).map(|n| cfg.body.params.get(n)) {
            Some(Ok(v)) => Value::Num(v),
            _ => Value::Str(String::new()),
        },
    }
}

/// Builds the parameter columns for rows whose grid points are `points`.
pub(crate) fn build(cols: &[ParamCol], configs: &[PointConfig], points: &[u32]) -> Vec<Column> {
    cols.iter()
        .map(|c| {
            let vals = points.iter().map(|&p| value(&configs[p as usize], &c.name));
            let name = PlSmallStr::from(c.name.as_str());
            match c.kind {
                Kind::Float => Column::new(
                    name,
                    vals.map(|v| if let Value::Num(x) = v { x } else { f64::NAN }).collect::<Vec<f64>>(),
                ),
                Kind::Int => Column::new(
                    name,
                    vals.map(|v| if let Value::Num(x) = v { x as i64 } else { 0 }).collect::<Vec<i64>>(),
                ),
                Kind::Str => Column::new(name, vals.map(|v| v.to_string()).collect::<Vec<String>>()),
            }
        })
        .collect()
}
