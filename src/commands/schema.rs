//! `crossanchor schema`: every column of every table of a sweep folder, with its type, unit and
//! meaning, from `crate::schema::COLUMNS` and the parameters' own definitions (learner, body,
//! run), so the list cannot drift from what the tables hold.

use crate::body::BodyKind;
use crate::learner::params::PARAMS;
use crate::schema::{self, COLUMNS, ColumnDoc, PARAMS_AFTER, col};
use std::fmt::Write as _;

/// The parameter columns of `runs` and `points`, as rows of the list.
fn param_rows() -> Vec<(String, &'static str, String, String)> {
    let mut rows = vec![
        (col::BODY_KIND.to_string(), "str", String::new(), "the body: slide1d, arm2d or table".to_string()),
        (col::BODY_NT.to_string(), "i64", "nodes".to_string(), "double-touching nodes N_t".to_string()),
        (col::BODY_NO.to_string(), "i64", "nodes".to_string(), "self-occlusion nodes N_o".to_string()),
    ];
    let mut seen = std::collections::BTreeSet::new();
    for kind in [BodyKind::Slide1d, BodyKind::Arm2d] {
        for d in kind.params().iter().filter(|d| seen.insert(d.name)) {
            rows.push((
                format!("body.{}", d.name),
                "f64",
                d.unit.to_string(),
                format!("{} (crossanchor body show)", d.doc),
            ));
        }
    }
    for p in PARAMS.iter() {
        let ty = if p.is_number() { "f64" } else { "str" };
        let when = if p.path == crate::learner::params::SIGMA.path { " (a column only when swept)" } else { "" };
        rows.push((p.path.to_string(), ty, String::new(), format!("{}{when}", p.help)));
    }
    rows.push((col::RUN_TRIALS.to_string(), "i64", "trials".to_string(), "trials a run is given".to_string()));
    rows.push((
        col::RUN_EARLY_STOP.to_string(),
        "i64",
        "trials".to_string(),
        "stop once the error stayed 0 this long (a column only when swept)".to_string(),
    ));
    rows
}

/// The list as a markdown table.
pub(crate) fn text() -> String {
    let mut out = String::from(
        "Columns of a sweep folder's tables (every file's metadata, and its Arrow schema's, also names \
         crossanchor.spec_hash, .engine_version, .git_commit, .rng and, in final tables, .spec).\n\n\
         | table | column | type | unit | meaning |\n|---|---|---|---|---|\n",
    );
    let row = |out: &mut String, t: &str, name: &str, ty: &str, unit: &str, meaning: &str| {
        let _ = writeln!(out, "| {t} | `{name}` | {ty} | {unit} | {meaning} |");
    };
    for table in
        [schema::RUNS, schema::POINTS, schema::CURVES, schema::CURVE_SUMMARY, schema::SNAPSHOTS, schema::BINDINGS]
    {
        let mine: Vec<&ColumnDoc> = COLUMNS.iter().filter(|c| c.table == table).collect();
        for c in &mine {
            row(&mut out, table, c.name, c.ty, c.unit, c.meaning);
            if PARAMS_AFTER.contains(&(table, c.name)) {
                for (name, ty, unit, meaning) in param_rows() {
                    row(&mut out, table, &name, ty, &unit, &meaning);
                }
            }
        }
    }
    out
}
