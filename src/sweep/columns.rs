//! The parameter columns of `runs` and `points`: the swept paths plus the main fixed
//! parameters, with their Parquet types (see `schema`).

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
    ("body.kind", Kind::Str),
    ("body.nt", Kind::Int),
    ("body.no", Kind::Int),
    ("learner.eta", Kind::Float),
    ("learner.eta_t", Kind::Float),
    ("learner.eta_o", Kind::Float),
    ("learner.sigma_t", Kind::Float),
    ("learner.sigma_o", Kind::Float),
    ("learner.no_occlusion", Kind::Str),
    ("learner.init", Kind::Str),
    ("run.trials", Kind::Int),
];

/// The parameter columns of a sweep: swept paths first, then the fixed ones.
pub fn param_columns(sweep: &Sweep) -> Vec<ParamCol> {
    let mut cols: Vec<ParamCol> = Vec::new();
    for path in sweep.axis_paths() {
        let kind = FIXED.iter().find(|f| f.0 == path).map(|f| f.1).unwrap_or(match path.as_str() {
            "learner.rule" | "learner.no_occlusion" | "learner.init" => Kind::Str,
            "run.early_stop" => Kind::Int,
            _ => Kind::Float,
        });
        cols.push(ParamCol { name: path, kind });
    }
    for (name, kind) in FIXED {
        if !cols.iter().any(|c| c.name == name) {
            cols.push(ParamCol { name: name.to_string(), kind });
        }
    }
    cols
}

fn value(cfg: &PointConfig, name: &str) -> Value {
    if let Some((_, v)) = cfg.values.iter().find(|(p, _)| p == name) {
        return v.clone();
    }
    let l = &cfg.learner;
    match name {
        "body.kind" => Value::Str(cfg.body.kind.name().into()),
        "body.nt" => Value::Num(cfg.body.nt as f64),
        "body.no" => Value::Num(cfg.body.no as f64),
        "learner.eta" => Value::Num(l.eta),
        "learner.eta_t" => Value::Num(l.eta_t),
        "learner.eta_o" => Value::Num(l.eta_o),
        "learner.sigma_t" => Value::Num(l.sigma_t),
        "learner.sigma_o" => Value::Num(l.sigma_o),
        "learner.no_occlusion" => Value::Str(l.no_occlusion.name().into()),
        "learner.init" => Value::Str(l.init.label()),
        "run.trials" => Value::Num(cfg.plan.trials as f64),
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
