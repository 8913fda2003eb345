//! The parameter columns of `runs` and `points`: the swept paths plus the main fixed
//! parameters, with their Parquet types (see `schema`).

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
pub struct ParamCol {
    pub name: String,
    kind: Kind,
}

const FIXED: [(&str, Kind); 11] = [
    (col::BODY_KIND, Kind::Str),
    (col::BODY_NT, Kind::Int),
    (col::BODY_NO, Kind::Int),
    (col::LEARNER_ETA, Kind::Float),
    (col::LEARNER_ETA_T, Kind::Float),
    (col::LEARNER_ETA_O, Kind::Float),
    (col::LEARNER_SIGMA_T, Kind::Float),
    (col::LEARNER_SIGMA_O, Kind::Float),
    (col::LEARNER_NO_OCCLUSION, Kind::Str),
    (col::LEARNER_INIT, Kind::Str),
    (col::RUN_TRIALS, Kind::Int),
];

/// The parameter columns of a sweep: swept paths first, then the fixed ones.
pub fn param_columns(sweep: &Sweep) -> Vec<ParamCol> {
    let mut cols: Vec<ParamCol> = Vec::new();
    for path in sweep.axis_paths() {
        let kind = FIXED.iter().find(|f| f.0 == path).map(|f| f.1).unwrap_or(match path.as_str() {
            col::LEARNER_RULE | col::LEARNER_NO_OCCLUSION | col::LEARNER_INIT | col::LEARNER_ADAPT => Kind::Str,
            col::RUN_EARLY_STOP => Kind::Int,
            _ => Kind::Float,
        });
        cols.push(ParamCol { name: path, kind });
    }
    for (name, kind) in FIXED {
        if !cols.iter().any(|c| c.name == name) {
            cols.push(ParamCol { name: name.to_string(), kind });
        }
    }
    if adapting(&sweep.points) && !cols.iter().any(|c| c.name == col::LEARNER_ADAPT) {
        cols.push(ParamCol { name: col::LEARNER_ADAPT.to_string(), kind: Kind::Str });
    }
    cols
}

/// Whether some point adapts its widths: then the tables carry the widths (see `schema`).
pub fn adapting(configs: &[PointConfig]) -> bool {
    configs.iter().any(|c| c.learner.adapt != crate::learner::Adapt::None)
}

fn value(cfg: &PointConfig, name: &str) -> Value {
    if let Some((_, v)) = cfg.values.iter().find(|(p, _)| p == name) {
        return v.clone();
    }
    let l = &cfg.learner;
    match name {
        col::BODY_KIND => Value::Str(cfg.body.kind.name().into()),
        col::BODY_NT => Value::Num(cfg.body.nt as f64),
        col::BODY_NO => Value::Num(cfg.body.no as f64),
        col::LEARNER_ETA => Value::Num(l.eta),
        col::LEARNER_ETA_T => Value::Num(l.eta_t),
        col::LEARNER_ETA_O => Value::Num(l.eta_o),
        col::LEARNER_SIGMA_T => Value::Num(l.sigma_t),
        col::LEARNER_SIGMA_O => Value::Num(l.sigma_o),
        col::LEARNER_NO_OCCLUSION => Value::Str(l.no_occlusion.name().into()),
        col::LEARNER_INIT => Value::Str(l.init.label()),
        col::LEARNER_ADAPT => Value::Str(l.adapt.name().into()),
        col::RUN_TRIALS => Value::Num(cfg.plan.trials as f64),
        _ => Value::Str(String::new()),
    }
}

/// Builds the parameter columns for rows whose grid points are `points`.
pub fn build(cols: &[ParamCol], configs: &[PointConfig], points: &[u32]) -> Vec<Column> {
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
