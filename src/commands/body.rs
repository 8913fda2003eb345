//! `crossanchor body show|table`: the body's co-occurrence structure and its event table.

use crate::body::interference::Interference;
use crate::body::{Body, BodySpec, EventTable};
use crate::cli::BodyArgs;
use crate::error::{Error, Result};
use crate::fsutil::{refuse_overwrite, write_atomic};
use std::io::Write;
use std::path::Path;

pub fn show(args: &BodyArgs) -> Result<()> {
    let spec = args.spec()?;
    let body = spec.build()?;
    let table = crate::body::cache::table(&spec, &body, None);
    let tol = body.table_tolerance();
    super::output::emit(&describe(&spec, &body, &table, tol, args.cue_threshold))
}

/// The text `body show` prints.
pub fn describe(spec: &BodySpec, body: &Body, table: &EventTable, tol: f64, threshold: f64) -> String {
    let mut s = String::new();
    let (nt, no) = body.nodes();
    s += &format!("body {}  N_t = {nt}  N_o = {no}\n", spec.kind);
    if let Some(((tc, tr), (oc, or))) = body.grids() {
        s += &format!(
            "layout: t-nodes on a {tc} x {tr} grid, o-nodes on a {oc} x {or} grid (index = row * cols + col)\n"
        );
    }
    s += "parameters:\n";
    let width = spec.params.defs().iter().map(|d| d.name.len()).max().unwrap_or(0);
    for (d, (_, v)) in spec.params.defs().iter().zip(spec.params.iter()) {
        s += &format!("  {:<width$} = {:<10} {:<7} {}\n", d.name, v, d.unit, d.doc);
    }
    s += &format!(
        "event probability per trial: {:.6}  (integration tolerance ~ {:.1e}, the change from half resolution)\n",
        table.event_probability(),
        tol
    );
    s += &interference_shares(spec, body, table);
    let max = table.p.iter().copied().fold(0.0, f64::max);
    let truth = body.truth();
    s += "co-occurrence P(t-node i, o-node j), per mille of the largest entry ('*' = true pair, '.' = 0):\n";
    s += "      ";
    for j in 0..no {
        s += &format!("{j:>5}");
    }
    s += "\n";
    for i in 0..nt {
        s += &format!("  {i:>3} ");
        for j in 0..no {
            let v = table.get(i, j) / max * 1000.0;
            let mark = if truth.is_true(i, j) { "*" } else { " " };
            if table.get(i, j) > 0.0 {
                s += &format!("{:>4}{mark}", v.round() as i64);
            } else {
                s += &format!("{:>4}{mark}", ".");
            }
        }
        s += "\n";
    }
    s += "ground truth (t_node -> o_node):";
    for (i, j) in truth.pairs() {
        s += &format!(" {i}->{j}");
    }
    s += "\n";
    let cues = table.cues(threshold);
    let strict = table.cues(0.0);
    s += &format!(
        "cue nodes (exactly one candidate partner; candidate = at least {threshold} of the node's strongest co-occurrence):\n"
    );
    s += &format!("  double-touching layer: {:?}\n", cues.t);
    s += &format!("  self-occlusion layer:  {:?}\n", cues.o);
    s += &format!("  strict (any non-zero co-occurrence): t {:?}, o {:?}\n", strict.t, strict.o);
    s += "candidates per node:\n";
    for i in 0..nt {
        s += &format!("  t{i}: {:?}\n", table.t_candidates(i, threshold));
    }
    for j in 0..no {
        s += &format!("  o{j}: {:?}\n", table.o_candidates(j, threshold));
    }
    s
}

/// What `body show` prints of the interference, when a rate is non-zero: the event probability's
/// clean and interference parts, and each node's interference share (see
/// [`crate::body::interference`]).
fn interference_shares(spec: &BodySpec, body: &Body, table: &EventTable) -> String {
    let q = match Interference::from_params(&spec.params) {
        Ok(q) => q,
        Err(e) => return format!("interference: {e}\n"),
    };
    if q.is_off() {
        return String::new();
    }
    let parts = match body {
        Body::Slide1d(b) => b.parts_at(b.resolution(), true),
        Body::Arm2d(b) => b.parts_at(b.resolution(), true),
    };
    let clean = (1.0 - q.false_touch) * (1.0 - q.missed) * parts.clean.event_probability();
    let total = table.event_probability();
    let extra = (total - clean).max(0.0);
    let mut s = format!(
        "interference: {extra:.6} of the {total:.6} events per trial ({:.1}%); the rest is (1 - false_touch_rate)(1 - missed_occlusion_rate) x the clean table's {:.6}\n",
        100.0 * extra / total,
        parts.clean.event_probability()
    );
    s += "interference share of each node's event probability (events other than a detected arm occlusion at a true self-touch):\n";
    let (t, o) = parts.shares(table, &q);
    for (layer, shares) in [("t", t), ("o", o)] {
        for (k, chunk) in shares.chunks(10).enumerate() {
            let cells: Vec<String> =
                chunk.iter().enumerate().map(|(m, v)| format!("{layer}{}={:.3}", 10 * k + m, v)).collect();
            s += &format!("  {}\n", cells.join(" "));
        }
    }
    s
}

/// Writes the event table as CSV `i,j,p`.
pub fn write_table(path: &Path, table: &EventTable) -> Result<()> {
    write_atomic(path, |w: &mut dyn Write| {
        writeln!(w, "i,j,p")?;
        for i in 0..table.nt {
            for j in 0..table.no {
                writeln!(w, "{i},{j},{:e}", table.get(i, j))?;
            }
            writeln!(w, "{i},-1,{:e}", table.p_none[i])?;
        }
        Ok(())
    })
}

pub fn table(args: &BodyArgs, out: &Path, truth: Option<&Path>, force: bool) -> Result<()> {
    let spec = args.spec()?;
    let body = spec.build()?;
    refuse_overwrite(out, force)?;
    if let Some(t) = truth {
        refuse_overwrite(t, force)?;
        if t == out {
            return Err(Error::file(t, "--truth must differ from --out"));
        }
    }
    let table = crate::body::cache::table(&spec, &body, None);
    write_table(out, &table)?;
    if let Some(t) = truth {
        crate::eventlog::write_truth(t, &body.truth())?;
    }
    Ok(())
}
