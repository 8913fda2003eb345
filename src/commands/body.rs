//! `crossanchor body show|table|import`: the body's co-occurrence structure, its event table,
//! and table body folders (written from a built-in body, or imported from an event log).

use crate::body::interference::Interference;
use crate::body::tablebody::{self, TableBody};
use crate::body::{Body, BodyKind, BodySpec, EventTable, Truth};
use crate::cli::{BodyArgs, ImportArgs};
use crate::error::{Error, Result};
use crate::fsutil::{refuse_overwrite, write_atomic};
use std::io::Write;
use std::path::Path;

pub(crate) fn show(args: &BodyArgs) -> Result<()> {
    let spec = args.spec()?;
    let body = spec.build()?;
    let table = crate::body::cache::table(&spec, &body, None);
    let tol = body.table_tolerance();
    super::output::emit(&describe(&spec, &body, &table, tol, args.cue_threshold))
}

/// The text `body show` prints.
pub(crate) fn describe(spec: &BodySpec, body: &Body, table: &EventTable, tol: f64, threshold: f64) -> String {
    let mut s = String::new();
    let (nt, no) = body.nodes();
    s += &format!("body {}  N_t = {nt}  N_o = {no}\n", spec.kind);
    if let Some(((tc, tr), (oc, or))) = body.grids() {
        s += &format!(
            "layout: t-nodes on a {tc} x {tr} grid, o-nodes on a {oc} x {or} grid (index = row * cols + col)\n"
        );
    }
    if let Body::Table(b) = body {
        s += &describe_files(b);
        s += &format!(
            "event probability per trial: {:.6} of {:.6} trials with a touch  (tolerance {tol:.1e}, as its provenance states; 0 if none)\n",
            table.event_probability(),
            b.touch_probability()
        );
    } else {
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
    }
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
    if spec.kind == BodyKind::Table {
        // (Its table is given whole; a generator may record its interference in the provenance.)
        return String::new();
    }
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
        Body::Table(_) => return String::new(),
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

/// Writes `table` as CSV `i,j,p`, every pair (`body table --out`, what the peers read), or with
/// `sparse` only the pairs with p > 0 and each t-node's touch without occlusion (a table body's
/// `events.csv`, where a missing pair is 0: arm2d 4,096 x 4,096 has 16.8 million pairs, about
/// 3% of them non-zero).
pub(crate) fn write_table(path: &Path, table: &EventTable, sparse: bool) -> Result<()> {
    write_atomic(path, |w: &mut dyn Write| {
        writeln!(w, "i,j,p")?;
        for i in 0..table.nt {
            for j in 0..table.no {
                let p = table.get(i, j);
                if !sparse || p > 0.0 {
                    writeln!(w, "{i},{j},{p:e}")?;
                }
            }
            writeln!(w, "{i},-1,{:e}", table.p_none[i])?;
        }
        Ok(())
    })
}

pub(crate) fn table(args: &BodyArgs, out: &Path, truth: Option<&Path>, force: bool) -> Result<()> {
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
    write_table(out, &table, false)?;
    if let Some(t) = truth {
        crate::eventlog::write_truth(t, &body.truth())?;
    }
    Ok(())
}

/// What `body show` prints of a table body's files: its name, folder, topology, each file's
/// SHA-256 and its provenance.
fn describe_files(b: &TableBody) -> String {
    let mut s = format!("table body {:?}: {}\n", b.name, b.manifest.display());
    if !b.description.is_empty() {
        s += &format!("  {}\n", b.description);
    }
    for (layer, l) in [("t", &b.layouts.0), ("o", &b.layouts.1)] {
        s += &match l {
            tablebody::Layout::Grid { rows, cols } => format!("  {layer}-layer: a grid of {rows} rows x {cols} cols\n"),
            tablebody::Layout::Neighbours(n) => format!(
                "  {layer}-layer: a neighbour list ({} pairs; no topographic adaptation)\n",
                n.iter().map(Vec::len).sum::<usize>() / 2
            ),
        };
    }
    for (name, sha) in &b.sha256 {
        s += &format!("  sha256 {sha}  {name}\n");
    }
    if !b.provenance.is_empty() {
        s += "provenance:\n";
        for line in toml::to_string(&b.provenance).unwrap_or_default().lines().filter(|l| !l.is_empty()) {
            s += &format!("  {line}\n");
        }
    }
    s
}

/// The `[topology]` of layers of `nt` and `no` nodes on `kind`'s grids (`grid = [rows, cols]`).
fn topology(kind: BodyKind, nt: usize, no: usize) -> toml::Table {
    let (t, o) = crate::body::layer_grids(kind, nt, no);
    let grid = |(cols, rows): (usize, usize)| {
        let shape = toml::Value::Array(vec![(rows as i64).into(), (cols as i64).into()]);
        toml::Value::Table([("grid".to_string(), shape)].into_iter().collect())
    };
    [("t".to_string(), grid(t)), ("o".to_string(), grid(o))].into_iter().collect()
}

/// Writes a table body folder `dir` (new or empty; with `force`, its files are replaced):
/// `body.toml` (with `topology` and `provenance`), `events.csv` and `truth.csv`, then reads it
/// back as the engine will (so what was written is a valid body).
fn write_body_folder(
    dir: &Path,
    force: bool,
    (name, description): (&str, &str),
    (table, truth): (&EventTable, &Truth),
    topology: toml::Table,
    provenance: toml::Table,
) -> Result<TableBody> {
    if force {
        std::fs::create_dir_all(dir).map_err(|e| Error::file(dir, format!("cannot create folder: {e}")))?;
    } else {
        super::learn::prepare_empty_dir(dir)?;
    }
    let (events, truth_file) = ("events.csv", "truth.csv");
    let mut m = toml::Table::new();
    m.insert("format".into(), tablebody::FORMAT.into());
    m.insert("name".into(), name.into());
    m.insert("nt".into(), (table.nt as i64).into());
    m.insert("no".into(), (table.no as i64).into());
    m.insert("events".into(), events.into());
    m.insert("truth".into(), truth_file.into());
    m.insert("description".into(), description.into());
    m.insert("topology".into(), topology.into());
    m.insert("provenance".into(), provenance.into());
    let text = toml::to_string(&m).map_err(|e| Error::file(dir.join(tablebody::MANIFEST), e))?;
    write_table(&dir.join(events), table, true)?;
    crate::eventlog::write_truth(&dir.join(truth_file), truth)?;
    write_atomic(&dir.join(tablebody::MANIFEST), |w| w.write_all(text.as_bytes()))?;
    tablebody::load(dir)
}

/// `body table BODY --folder DIR`: the body as a table body folder, whose runs are this body's
/// bit for bit (its provenance records every parameter).
pub(crate) fn folder(args: &BodyArgs, dir: &Path, force: bool) -> Result<()> {
    let tb = export(&args.spec()?, dir, force)?;
    eprintln!("wrote {} ({}, {} files)", dir.display(), tb.name, tb.sha256.len());
    Ok(())
}

/// Writes the built-in body `spec` as a table body folder `dir` (see [`folder`]).
pub(crate) fn export(spec: &BodySpec, dir: &Path, force: bool) -> Result<TableBody> {
    if spec.kind == BodyKind::Table {
        return Err(Error::config("BODY", "is a table body already; copy its folder instead"));
    }
    let body = spec.build()?;
    let table = crate::body::cache::table(spec, &body, None);
    let mut prov = toml::Table::new();
    prov.insert("generator".into(), format!("crossanchor {} body table", env!("CARGO_PKG_VERSION")).into());
    prov.insert("body".into(), spec.kind.name().into());
    prov.insert("tolerance".into(), body.table_tolerance().into());
    for (k, v) in spec.params.iter() {
        prov.insert(k.into(), v.into());
    }
    let (nt, no) = (spec.nt, spec.no);
    let name = format!("{}-{nt}x{no}", spec.kind);
    let description = format!("the built-in body {} with {nt} x {no} nodes, by `crossanchor body table`", spec.kind);
    write_body_folder(dir, force, (&name, &description), (&table, &body.truth()), topology(spec.kind, nt, no), prov)
}

/// `body import LOG.csv --trials N`: the log's empirical event table, p = rows / N.
pub(crate) fn import(a: &ImportArgs) -> Result<()> {
    let (nt, no) = (a.nt, a.no);
    let events = crate::eventlog::read_events(&a.log, nt, no)?;
    let rows = events.len() as u64;
    let trials = a.trials.ok_or_else(|| {
        Error::config(
            "--trials",
            format!(
                "missing: the log format does not record how many trials it covers (its trial column numbers the logged rows only); give --trials N, at least its {rows} rows (N = {rows} when every trial touched)"
            ),
        )
    })?;
    if rows == 0 {
        return Err(Error::file(&a.log, "has no rows: nothing to make an event table of"));
    }
    if trials < rows {
        return Err(Error::config(
            "--trials",
            format!("{trials} is fewer than the log's {rows} rows (each row is one trial with a touch)"),
        ));
    }
    let mut counts = vec![0u64; nt * no];
    let mut none = vec![0u64; nt];
    for e in &events {
        match e.o {
            Some(j) => counts[e.t * no + j] += 1,
            None => none[e.t] += 1,
        }
    }
    let n = trials as f64;
    let table = EventTable {
        nt,
        no,
        p: counts.iter().map(|&c| c as f64 / n).collect(),
        p_none: none.iter().map(|&c| c as f64 / n).collect(),
    };
    let truth = match &a.truth {
        Some(t) => {
            let truth = crate::eventlog::read_truth(t, nt, no)?;
            let quiet = |layer: &str, k: usize| {
                Error::file(t, format!("{layer}-node {k} is paired but the log has no occlusion event at it"))
            };
            for &(i, j) in truth.pairs() {
                if (0..no).all(|k| counts[i * no + k] == 0) {
                    return Err(quiet("t", i));
                }
                if (0..nt).all(|k| counts[k * no + j] == 0) {
                    return Err(quiet("o", j));
                }
            }
            truth
        }
        None => Truth::from_pairs(nt, no, []),
    };
    let log = std::path::absolute(&a.log).unwrap_or_else(|_| a.log.clone());
    let sha = crate::store::seal::digest(&a.log)?;
    let mut prov = toml::Table::new();
    prov.insert("generator".into(), format!("crossanchor {} body import", env!("CARGO_PKG_VERSION")).into());
    prov.insert("log".into(), log.to_string_lossy().into_owned().into());
    prov.insert("log_sha256".into(), sha.into());
    prov.insert("rows".into(), (rows as i64).into());
    prov.insert("trials".into(), (trials as i64).into());
    if let Some(t) = &a.truth {
        prov.insert(
            "truth".into(),
            std::path::absolute(t).unwrap_or_else(|_| t.clone()).to_string_lossy().into_owned().into(),
        );
    }
    let layout = a.layout.unwrap_or(BodyKind::Slide1d);
    if layout == BodyKind::Table {
        return Err(Error::config("--layout", "give a built-in body's layout (slide1d or arm2d)"));
    }
    let name = a.name.clone().unwrap_or_else(|| {
        a.log.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "imported".into())
    });
    let description = format!("the empirical event table of {rows} logged touches over {trials} trials");
    let tb = write_body_folder(&a.out, false, (&name, &description), (&table, &truth), topology(layout, nt, no), prov)?;
    eprintln!(
        "wrote {} ({rows} rows over {trials} trials; event probability {:.6})",
        a.out.display(),
        tb.table.event_probability()
    );
    Ok(())
}
