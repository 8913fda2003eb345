//! The generated parts of README.md and results/README.md: every number there that comes from a
//! table of results/ stands between `<!-- gen:NAME -->` and `<!-- /gen -->`, and NAME says how
//! to compute it from the tables (the grammar is [`value`]'s). `reproduce` rewrites them from the
//! tables it just wrote; [`check`] (tests/docs.rs) names every one that differs.

use super::future;
use super::readout::Readout;
use crate::error::{Error, Result};
use crate::report::lines::{self, BINDS, Fit};
use crate::report::{Style, Sweep, Table, scaling};
use crate::schema::{self, col};
use std::cell::RefCell;
use std::collections::{BTreeMap, HashMap};
use std::path::Path;
use std::rc::Rc;

const OPEN: &str = "<!-- gen:";
const OPEN_END: &str = " -->";
const CLOSE: &str = "<!-- /gen -->";

/// A generated part of a document whose text differs from what the tables give.
#[derive(Debug, Clone, PartialEq)]
pub struct Drift {
    /// The line of the part's opening marker (from 1).
    pub line: usize,
    pub name: String,
    /// The first number (or word) that differs: as written, and as the tables give it.
    pub written: String,
    pub tables: String,
}

impl std::fmt::Display for Drift {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "line {}: `{}` says {:?} where the tables give {:?}", self.line, self.name, self.written, self.tables)
    }
}

/// One marked part of a document.
struct Part {
    line: usize,
    name: String,
    /// Byte range of the text between the markers.
    text: std::ops::Range<usize>,
    /// Whether the opening marker ends its line (the part is a block of lines).
    block: bool,
}

/// The marked parts of `doc` (`what` names it in errors).
fn parts(doc: &str, what: &Path) -> Result<Vec<Part>> {
    let mut out = Vec::new();
    let mut at = 0;
    let line_of = |i: usize| doc[..i].matches('\n').count() + 1;
    while let Some(k) = doc[at..].find(OPEN) {
        let open = at + k;
        let bad = |why: &str| Error::file(what, format!("line {}: {why}", line_of(open)));
        let name_end =
            doc[open..].find(OPEN_END).map(|e| open + e).ok_or_else(|| bad("`<!-- gen:` without its ` -->`"))?;
        let name = doc[open + OPEN.len()..name_end].trim().to_string();
        let start = name_end + OPEN_END.len();
        let close = doc[start..]
            .find(CLOSE)
            .map(|e| start + e)
            .ok_or_else(|| bad(&format!("`{name}` has no closing `{CLOSE}`")))?;
        if doc[start..close].contains(OPEN) {
            return Err(bad(&format!("`{name}` holds another `<!-- gen:` before its `{CLOSE}`")));
        }
        out.push(Part { line: line_of(open), name, text: start..close, block: doc[start..].starts_with('\n') });
        at = close + CLOSE.len();
    }
    Ok(out)
}

/// The text of part `p` as the tables give it.
fn render(ctx: &Ctx, p: &Part, what: &Path) -> Result<String> {
    let v = value(ctx, &p.name).map_err(|e| Error::file(what, format!("line {}: `{}`: {}", p.line, p.name, e)))?;
    Ok(if p.block { format!("\n{v}\n") } else { v })
}

/// `doc` with every marked part rewritten from the tables in `results`.
pub fn refresh(doc: &str, what: &Path, results: &Path) -> Result<String> {
    let ctx = Ctx::new(results);
    let mut out = String::with_capacity(doc.len());
    let mut at = 0;
    for p in parts(doc, what)? {
        out.push_str(&doc[at..p.text.start]);
        out.push_str(&render(&ctx, &p, what)?);
        at = p.text.end;
    }
    out.push_str(&doc[at..]);
    Ok(out)
}

/// Every marked part of `doc` whose text differs from what the tables in `results` give.
pub fn check(doc: &str, what: &Path, results: &Path) -> Result<Vec<Drift>> {
    let ctx = Ctx::new(results);
    let mut out = Vec::new();
    for p in parts(doc, what)? {
        let want = render(&ctx, &p, what)?;
        let have = &doc[p.text.clone()];
        if have != want {
            let (written, tables) = first_difference(have, &want);
            out.push(Drift { line: p.line, name: p.name, written, tables });
        }
    }
    Ok(out)
}

/// Rewrites the marked parts of the file `path` from the tables in `results` (atomically, and
/// only if one changed); whether it changed.
pub(crate) fn refresh_file(path: &Path, results: &Path) -> Result<bool> {
    let doc = std::fs::read_to_string(path).map_err(|e| Error::file(path, format!("cannot read: {e}")))?;
    let new = refresh(&doc, path, results)?;
    if new == doc {
        return Ok(false);
    }
    crate::fsutil::write_atomic(path, |w| w.write_all(new.as_bytes()))?;
    Ok(true)
}

/// The first word (a number, usually) where `a` and `b` differ, each as it stands in its text.
fn first_difference(a: &str, b: &str) -> (String, String) {
    let words = |s: &str| s.split(|c: char| c.is_whitespace() || "|(),;/".contains(c)).map(str::to_string).collect();
    let (wa, wb): (Vec<String>, Vec<String>) = (words(a), words(b));
    let k = wa.iter().zip(&wb).position(|(x, y)| x != y).unwrap_or(wa.len().min(wb.len()));
    let at = |w: &[String]| w.get(k).cloned().unwrap_or_else(|| "(the end)".into());
    (at(&wa), at(&wb))
}

/// The tables of `results`, each read (and checked against its seal) once.
struct Ctx<'a> {
    results: &'a Path,
    tables: RefCell<HashMap<(String, &'static str), Rc<Table>>>,
    readouts: RefCell<HashMap<String, Rc<Readout>>>,
}

impl<'a> Ctx<'a> {
    fn new(results: &'a Path) -> Self {
        Ctx { results, tables: RefCell::default(), readouts: RefCell::default() }
    }

    /// The folder of the sweep `name` in results/.
    fn dir(&self, name: &str) -> Result<std::path::PathBuf> {
        if name.is_empty() || !name.chars().all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_') {
            return Err(Error::config("gen", format!("{name:?} is no sweep folder name")));
        }
        let dir = self.results.join(name);
        if !dir.is_dir() {
            return Err(Error::file(
                &dir,
                "missing: the sweep (run `crossanchor reproduce`) or its folder name is wrong",
            ));
        }
        Ok(dir)
    }

    fn table(&self, sweep: &str, name: &'static str) -> Result<Rc<Table>> {
        let key = (sweep.to_string(), name);
        if let Some(t) = self.tables.borrow().get(&key) {
            return Ok(t.clone());
        }
        let t = Rc::new(Table::read(&self.dir(sweep)?, name)?);
        self.tables.borrow_mut().insert(key, t.clone());
        Ok(t)
    }

    fn readout(&self, sweep: &str) -> Result<Rc<Readout>> {
        if let Some(r) = self.readouts.borrow().get(sweep) {
            return Ok(r.clone());
        }
        let r = Rc::new(Readout::read(&self.dir(sweep)?)?);
        self.readouts.borrow_mut().insert(sweep.to_string(), r.clone());
        Ok(r)
    }
}

/// The value of a part named `name`:
/// - a block: `interference-table`, `bindings-hold-table`, `adaptive-start-table`, `scaling-table`,
///   `scaling-why-table`;
/// - `SWEEP[SEL].QUANTITY[:FORMAT]`: SWEEP a folder of results/, SEL (optional) comma-separated
///   parameter values that pick its grid points (`topographic,40000`, or `KEY=VALUE` with KEY a
///   parameter column or its last part, numbers equal within 0.5%; `KEY~VALUE`: the point nearest on log axes), QUANTITY one of [`quantity`]'s.
///   FORMAT overrides the quantity's own: `int`, `pct`, `pct1`, `pct2`, `c` (three digits), `signed` or a number of
///   decimals.
fn value(ctx: &Ctx, name: &str) -> Result<String> {
    match name {
        "interference-table" => return interference_table(ctx),
        "bindings-hold-table" => return bindings_hold_table(ctx),
        "adaptive-start-table" => return adaptive_start_table(ctx),
        "scaling-table" => return scaling_table(ctx),
        "scaling-why-table" => return scaling_why_table(ctx),
        _ => {}
    }
    let bad = |why: &str| Error::config("gen", why.to_string());
    let (name, format) = match name.rsplit_once(':') {
        Some((n, f)) if !f.contains(')') => (n, Some(f)),
        _ => (name, None),
    };
    let sweep_end = name.find(['[', '.']).ok_or_else(|| bad("no `.QUANTITY`"))?;
    let sweep = &name[..sweep_end];
    let (sel, rest) = if name[sweep_end..].starts_with('[') {
        let close = name.find(']').ok_or_else(|| bad("`[` without `]`"))?;
        (&name[sweep_end + 1..close], &name[close + 1..])
    } else {
        ("", &name[sweep_end..])
    };
    let q = rest.strip_prefix('.').ok_or_else(|| bad("no `.QUANTITY` after the sweep"))?;
    let v = quantity(ctx, sweep, sel, q)?;
    Ok(match format {
        None => v.text(),
        Some(f) => v.formatted(f)?,
    })
}

/// A computed value and its own format.
enum V {
    /// A count or a trial: an integer with thousands separators.
    Int(f64),
    /// A share as a percentage.
    Pct(f64),
    /// A number with three significant digits.
    Num(f64),
    /// A number with `d` decimals.
    Fixed(f64, usize),
    Text(String),
}

impl V {
    fn text(&self) -> String {
        match *self {
            V::Int(x) => int(x),
            V::Pct(x) => Style::Percent.or_dash(Some(x)),
            V::Num(x) => Style::Compact.or_dash(Some(x)),
            V::Fixed(x, d) => Style::Fixed(d).or_dash(Some(x)),
            V::Text(ref s) => s.clone(),
        }
    }

    fn formatted(&self, f: &str) -> Result<String> {
        let x = match *self {
            V::Int(x) | V::Pct(x) | V::Num(x) | V::Fixed(x, _) => x,
            V::Text(_) => return Err(Error::config("gen", format!("a text has no format `{f}`"))),
        };
        Ok(match f {
            "int" => int(x),
            "pct" => Style::Percent.or_dash(Some(x)),
            "pct1" => format!("{:.1}%", x * 100.0),
            "pct2" => format!("{:.2}%", x * 100.0),
            "c" => Style::Compact.or_dash(Some(x)),
            "signed" => format!("{x:+.2}"),
            d => Style::Fixed(d.parse().map_err(|_| {
                Error::config("gen", format!("unknown format `{d}` (int, pct, pct1, pct2, c, signed or decimals)"))
            })?)
            .or_dash(Some(x)),
        })
    }
}

/// `x` rounded, with thousands separators: `78,028`; "-" when not finite.
fn int(x: f64) -> String {
    if !x.is_finite() {
        return "-".into();
    }
    let digits = format!("{:.0}", x.abs());
    let mut out = String::new();
    for (k, c) in digits.chars().enumerate() {
        if k > 0 && (digits.len() - k) % 3 == 0 {
            out.push(',');
        }
        out.push(c);
    }
    if x.round() < 0.0 { format!("-{out}") } else { out }
}

/// A share's Wilson interval as "lo–hi%".
fn ci(lo: Option<f64>, hi: Option<f64>) -> String {
    let p = |x: Option<f64>| x.filter(|x| x.is_finite()).map_or("-".into(), |x| format!("{:.0}", x * 100.0));
    format!("{}–{}%", p(lo), p(hi))
}

/// The rows of `points` that every term of `sel` matches.
fn select(points: &Table, sel: &str) -> Result<Vec<usize>> {
    let names: Vec<String> = points.get_column_names().iter().map(|n| n.to_string()).collect();
    let params: Vec<&String> =
        match (names.iter().position(|n| n == col::POINT), names.iter().position(|n| n == col::RUNS)) {
            (Some(lo), Some(hi)) if lo < hi => names[lo + 1..hi].iter().collect(),
            _ => return Err(Error::file(&points.path, "has no parameter columns between `point` and `runs`")),
        };
    let named = |k: &str| -> Result<&String> {
        let c: Vec<&String> = params.iter().copied().filter(|n| *n == k || n.rsplit('.').next() == Some(k)).collect();
        match c.as_slice() {
            [c] => Ok(*c),
            _ => Err(Error::file(&points.path, format!("`{k}` names {} parameter columns, not one", c.len()))),
        }
    };
    let mut rows: Vec<usize> = (0..points.height()).collect();
    // `KEY~VALUE` terms: the rows nearest to all of them on log axes.
    let mut near: Vec<(Vec<Option<f64>>, f64)> = Vec::new();
    for term in sel.split(',').map(str::trim).filter(|t| !t.is_empty()) {
        if let Some((k, v)) = term.split_once('~') {
            let v: f64 = v.trim().parse().map_err(|_| Error::config("gen", format!("`{term}`: not a number")))?;
            near.push((points.f64s(named(k.trim())?)?, v.ln()));
            continue;
        }
        let (key, want) = match term.split_once('=') {
            Some((k, v)) => (Some(k.trim()), v.trim()),
            None => (None, term),
        };
        let cols: Vec<&String> = match key {
            Some(k) => vec![named(k)?],
            None => params.clone(),
        };
        let mut hit = vec![false; points.height()];
        for c in cols {
            let column = points.column(c).map_err(|e| Error::polars(c.as_str(), e))?;
            if column.dtype().is_string() {
                for (h, s) in hit.iter_mut().zip(points.strs(c)?) {
                    *h |= s == want;
                }
            } else if let Ok(w) = want.parse::<f64>() {
                for (h, x) in hit.iter_mut().zip(points.f64s(c)?) {
                    *h |= x.is_some_and(|x| (x - w).abs() <= 5e-3 * w.abs().max(x.abs()));
                }
            }
        }
        rows.retain(|&r| hit[r]);
    }
    if !near.is_empty() {
        let d = |r: usize| near.iter().map(|(c, v)| (c[r].unwrap_or(f64::NAN).ln() - v).powi(2)).sum::<f64>();
        let best = rows.iter().map(|&r| d(r)).filter(|d| !d.is_nan()).fold(f64::INFINITY, f64::min);
        rows.retain(|&r| d(r) == best);
    }
    if rows.is_empty() {
        return Err(Error::file(&points.path, format!("no grid point has [{sel}]")));
    }
    Ok(rows)
}

/// The one row `rows` holds, or an error saying that `q` needs one point.
fn one(rows: &[usize], points: &Table, q: &str) -> Result<usize> {
    match rows {
        [r] => Ok(*r),
        _ => Err(Error::file(
            &points.path,
            format!("`{q}` is a point's and [..] picks {} points: name more parameter values", rows.len()),
        )),
    }
}

/// The quantities a part can name, of the grid points `sel` picks in `sweep`:
/// - of one point: `runs`, `bound` (converged runs), `unbound`, `diverged`, `rate` (success
///   rate), `ci` (its Wilson 95% interval), `settle` (median settle trial), `t90` (the first
///   curve trial with 90% of the runs bound), `readout` (runs with every t-node's strongest
///   connection true), `readout_rate`, `readout_ci`, `accuracy` (mean mapping accuracy),
///   `col.COLUMN` (any column of points.parquet), `curve.COLUMN[@TRIAL]` (a curve_summary column
///   at the last curve trial or at TRIAL), `first.COLUMN` (at the first curve trial);
/// - of any number of points: `points`, `bind50` and `bind90` (points binding in at least 50% or
///   90% of their runs), `bind50.min.PARAM` and `.max.PARAM` (over those points), `readout50`,
///   `runs_all`, `max_bound` (the most converged runs of a point), `readout_max`, `readout_min`, `worst` (the most mismatched connections a run ends with), `reach_zero` (runs whose error was 0 at some step), `left_zero` (of those, runs
///   with an error after it: settle trial later than the first zero, or none), `lost` (of those,
///   runs that end unbound);
/// - of t-nodes (bindings.parquet, point 0): `binding.node.I` (median binding trial of t-node
///   I's true pairs), `binding.columns.C` (medians per grid column of C columns, "a / b / ..."),
///   `binding.min`, `binding.max` (of the per-t-node medians), `binding.never` and
///   `binding.pairs` (pair-runs that never bind, and all), `binding.bound` (that bind);
/// - of a sweep: `band.MODE.count|decades|worse|eta|ratio` (the starting-σ band of an
///   adaptive sweep, ratio against `none`), `band.of`, `band.fixed90`;
///   `compare(SEL_A;SEL_B).higher|lower|pairs|mean` (`crossanchor compare` of the sweep with
///   itself, A and B picked by SEL_A and SEL_B); `map.runs|rounds|dense|share|measured|undecided`
///   (an adaptive map).
fn quantity(ctx: &Ctx, sweep: &str, sel: &str, q: &str) -> Result<V> {
    if let Some(r) = q.strip_prefix("band.") {
        return band(ctx, sweep, r);
    }
    if let Some(r) = q.strip_prefix("compare(") {
        return compare(ctx, sweep, r);
    }
    if let Some(r) = q.strip_prefix("map.") {
        return map(ctx, sweep, r);
    }
    if let Some(r) = q.strip_prefix("binding.") {
        return binding(ctx, sweep, r);
    }
    let points = ctx.table(sweep, schema::POINTS)?;
    let rows = select(&points, sel)?;
    let ids = super::readout::ids(&points)?;
    let f = |name: &str, r: usize| -> Result<f64> { Ok(points.f64s(name)?[r].unwrap_or(f64::NAN)) };
    let rate = |r: usize| f(col::SUCCESS_RATE, r);
    let param = |r: &str| -> Result<String> {
        let names: Vec<String> = points.get_column_names().iter().map(|n| n.to_string()).collect();
        names
            .into_iter()
            .find(|n| n == r || n.rsplit('.').next() == Some(r))
            .ok_or_else(|| Error::file(&points.path, format!("has no parameter `{r}`")))
    };
    // Quantities of a set of points.
    let at_least = |level: f64| -> Result<Vec<usize>> {
        let mut v = Vec::new();
        for &r in &rows {
            if rate(r)? >= level {
                v.push(r);
            }
        }
        Ok(v)
    };
    let level = |w: &str| match w {
        "bind50" => Some(0.5),
        "bind90" => Some(BINDS),
        _ => None,
    };
    let words: Vec<&str> = q.split('.').collect();
    match words.as_slice() {
        ["points"] => return Ok(V::Int(rows.len() as f64)),
        [w] if level(w).is_some() => return Ok(V::Int(at_least(level(w).unwrap_or(0.5))?.len() as f64)),
        [w, mm @ ("min" | "max"), p] if level(w).is_some() => {
            let good = at_least(level(w).unwrap_or(0.5))?;
            let vals = points.f64s(&param(p)?)?;
            let xs = good.iter().filter_map(|&r| vals[r]);
            let x = if *mm == "min" { xs.fold(f64::INFINITY, f64::min) } else { xs.fold(f64::NEG_INFINITY, f64::max) };
            return Ok(V::Num(x));
        }
        ["readout50"] => {
            let r = ctx.readout(sweep)?;
            return Ok(V::Int(rows.iter().filter(|&&k| r.share(ids[k]).is_some_and(|s| s >= 0.5)).count() as f64));
        }
        ["runs_all"] => return Ok(V::Int(rows.iter().map(|&r| f(col::RUNS, r)).sum::<Result<f64>>()?)),
        [w @ ("reach_zero" | "left_zero" | "lost")] => return zero_counts(ctx, sweep, &rows, &ids, w),
        [w @ ("max_bound" | "readout_max" | "readout_min")] => {
            let r = ctx.readout(sweep)?;
            let per = rows.iter().map(|&k| -> Result<f64> {
                Ok(if *w == "max_bound" { f(col::CONVERGED, k)? } else { f64::from(r.counts(ids[k]).0) })
            });
            let per: Vec<f64> = per.collect::<Result<_>>()?;
            let (lo, hi) = per.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| (a.min(x), b.max(x)));
            return Ok(V::Int(if *w == "readout_min" { lo } else { hi }));
        }
        ["worst"] => {
            let runs = ctx.table(sweep, schema::RUNS)?;
            let keep: std::collections::HashSet<u64> = rows.iter().map(|&r| ids[r]).collect();
            let (point, errors) = (runs.u64s(col::POINT)?, runs.u64s(col::FINAL_ERRORS)?);
            let worst = point.iter().zip(&errors).filter(|(p, _)| p.is_some_and(|p| keep.contains(&p)));
            return Ok(V::Int(worst.filter_map(|(_, e)| *e).max().unwrap_or(0) as f64));
        }
        _ => {}
    }
    // Quantities of one point.
    let r = one(&rows, &points, q)?;
    let id = ids[r];
    Ok(match words.as_slice() {
        ["runs"] => V::Int(f(col::RUNS, r)?),
        ["bound"] => V::Int(f(col::CONVERGED, r)?),
        ["unbound"] => V::Int(f(col::RUNS, r)? - f(col::CONVERGED, r)?),
        ["diverged"] => V::Int(f(col::DIVERGED, r)?),
        ["rate"] => V::Pct(rate(r)?),
        ["ci"] => V::Text(ci(points.f64s(col::SUCCESS_LO)?[r], points.f64s(col::SUCCESS_HI)?[r])),
        ["settle"] => V::Int(f(&col::summary(col::SETTLE_TRIAL, col::P50), r)?),
        ["t90"] => match future::trials_to_bind(&ctx.dir(sweep)?)?.get(&id) {
            Some(Some(t)) => V::Int(*t as f64),
            _ => V::Text("not reached".into()),
        },
        ["readout"] => V::Int(f64::from(ctx.readout(sweep)?.counts(id).0)),
        ["readout_rate"] => V::Pct(ctx.readout(sweep)?.share(id).unwrap_or(f64::NAN)),
        ["readout_ci"] => {
            let (ok, n) = ctx.readout(sweep)?.counts(id);
            let (_, lo, hi) = crate::sweep::aggregate::wilson_z(ok, n.max(1), crate::sweep::aggregate::z_for(0.95));
            V::Text(ci(Some(lo), Some(hi)))
        }
        ["accuracy"] => V::Pct(ctx.readout(sweep)?.mean(id).unwrap_or(f64::NAN)),
        ["col", name @ ..] => V::Num(f(&name.join("."), r)?),
        ["curve" | "first", ..] => {
            let rest = q.split_once('.').map_or("", |x| x.1);
            let (column, at) = match rest.split_once('@') {
                Some((c, t)) => {
                    (c, Some(t.parse::<u64>().map_err(|_| Error::config("gen", format!("`@{t}` is no trial")))?))
                }
                None => (rest, None),
            };
            V::Num(curve_value(ctx, sweep, id, column, at, words[0] == "first")?)
        }
        _ => return Err(Error::config("gen", format!("unknown quantity `{q}`"))),
    })
}

/// `column` of curve_summary at point `id`'s last curve trial (its first with `first`, or
/// `at`).
fn curve_value(ctx: &Ctx, sweep: &str, id: u64, column: &str, at: Option<u64>, first: bool) -> Result<f64> {
    let cs = ctx.table(sweep, schema::CURVE_SUMMARY)?;
    let (p, t, v) = (cs.u64s(col::POINT)?, cs.u64s(col::TRIAL)?, cs.f64s(column)?);
    let mut rows: Vec<(u64, f64)> = (0..cs.height())
        .filter(|&k| p[k] == Some(id))
        .filter_map(|k| Some((t[k]?, v[k].unwrap_or(f64::NAN))))
        .collect();
    rows.sort_by_key(|r| r.0);
    let row = match at {
        Some(at) => rows.iter().find(|r| r.0 == at),
        None if first => rows.first(),
        None => rows.last(),
    };
    row.map(|r| r.1).ok_or_else(|| Error::file(&cs.path, format!("has no curve trial {at:?} of point {id}")))
}

/// Runs of the points `rows` that reached zero error, then had errors again, or ended unbound.
fn zero_counts(ctx: &Ctx, sweep: &str, rows: &[usize], ids: &[u64], which: &str) -> Result<V> {
    let runs = ctx.table(sweep, schema::RUNS)?;
    let (point, first, settle, status) = (
        runs.u64s(col::POINT)?,
        runs.u64s(col::FIRST_ZERO_TRIAL)?,
        runs.u64s(col::SETTLE_TRIAL)?,
        runs.strs(col::STATUS)?,
    );
    let keep: std::collections::HashSet<u64> = rows.iter().map(|&r| ids[r]).collect();
    let mut n = 0u64;
    for k in 0..runs.height() {
        let (Some(p), Some(f)) = (point[k], first[k]) else { continue };
        if !keep.contains(&p) {
            continue;
        }
        n += u64::from(match which {
            "reach_zero" => true,
            "left_zero" => settle[k].is_none_or(|s| s > f),
            _ => status[k] != "converged",
        });
    }
    Ok(V::Int(n as f64))
}

fn band(ctx: &Ctx, sweep: &str, q: &str) -> Result<V> {
    let b = future::band(&ctx.dir(sweep)?)?;
    let mode = |m: &str| {
        b.modes.get(m).ok_or_else(|| Error::config("gen", format!("{sweep} has no `learner.adapt` value {m:?}")))
    };
    Ok(match q.split('.').collect::<Vec<_>>().as_slice() {
        ["of"] => V::Int(b.of as f64),
        ["fixed90"] => V::Int(b.fixed90 as f64),
        [m, "count"] => V::Int(f64::from(mode(m)?.count)),
        [m, "decades"] => V::Fixed(b.decades(mode(m)?), 2),
        [m, "worse"] => V::Int(f64::from(mode(m)?.worse)),
        [m, "eta"] => V::Num(mode(m)?.eta),
        [m, "ratio"] => V::Num(b.decades(mode(m)?) / b.decades(mode("none")?)),
        _ => return Err(Error::config("gen", format!("unknown quantity `band.{q}`"))),
    })
}

fn compare(ctx: &Ctx, sweep: &str, q: &str) -> Result<V> {
    let bad = || Error::config("gen", format!("`compare({q}`: want compare(KEY=VALUE;KEY=VALUE).STAT"));
    let (sides, stat) = q.split_once(").").ok_or_else(bad)?;
    let (sa, sb) = sides.split_once(';').ok_or_else(bad)?;
    let pairs = |s: &str| -> Result<Vec<(String, String)>> {
        s.split(',').map(|t| t.split_once('=').map(|(k, v)| (k.to_string(), v.to_string())).ok_or_else(bad)).collect()
    };
    let dir = ctx.dir(sweep)?;
    let a = crate::compare::Side::read(&dir, &pairs(sa)?, "--select-a")?;
    let b = crate::compare::Side::read(&dir, &pairs(sb)?, "--select-b")?;
    let c = crate::compare::compare(a, b)?;
    let sig = |up: bool| c.pairs.iter().filter(|p| p.significant() && (p.diff > 0.0) == up).count() as f64;
    Ok(match stat {
        "higher" => V::Int(sig(true)),
        "lower" => V::Int(sig(false)),
        "pairs" => V::Int(c.pairs.len() as f64),
        "mean" => V::Fixed(c.pairs.iter().map(|p| p.diff).sum::<f64>() / c.pairs.len().max(1) as f64, 2),
        _ => return Err(bad()),
    })
}

fn map(ctx: &Ctx, sweep: &str, q: &str) -> Result<V> {
    let s = crate::map::spent(&ctx.dir(sweep)?)?;
    Ok(match q {
        "runs" => V::Int(s.runs as f64),
        "rounds" => V::Int(s.rounds as f64),
        "dense" => V::Int(s.dense_runs as f64),
        "share" => V::Pct(s.runs as f64 / (s.dense_runs as f64).max(1.0)),
        "measured" => V::Int(s.measured as f64),
        "undecided" => V::Int(s.undecided as f64),
        _ => return Err(Error::config("gen", format!("unknown quantity `map.{q}`"))),
    })
}

/// Median binding trials of point 0's true pairs, per t-node.
fn binding(ctx: &Ctx, sweep: &str, q: &str) -> Result<V> {
    let b = ctx.table(sweep, schema::BINDINGS)?;
    let (p, i, t) = (b.u64s(col::POINT)?, b.u64s(col::I)?, b.f64s(col::BINDING_TRIAL)?);
    let mut per: BTreeMap<u64, Vec<f64>> = BTreeMap::new();
    let (mut pairs, mut never) = (0u64, 0u64);
    for k in 0..b.height() {
        let (Some(0), Some(i)) = (p[k], i[k]) else { continue };
        pairs += 1;
        match t[k].filter(|t| t.is_finite()) {
            Some(t) => per.entry(i).or_default().push(t),
            None => never += 1,
        }
    }
    // The upper middle order statistic, as SUMMARY.md's medians.
    let median = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
    };
    let medians: BTreeMap<u64, f64> = per.iter_mut().map(|(i, v)| (*i, median(v))).collect();
    Ok(match q.split('.').collect::<Vec<_>>().as_slice() {
        ["pairs"] => V::Int(pairs as f64),
        ["never"] => V::Int(never as f64),
        ["bound"] => V::Int((pairs - never) as f64),
        ["min"] => V::Int(medians.values().copied().fold(f64::INFINITY, f64::min)),
        ["max"] => V::Int(medians.values().copied().fold(f64::NEG_INFINITY, f64::max)),
        ["node", n] => {
            let n: u64 = n.parse().map_err(|_| Error::config("gen", format!("`{n}` is no t-node")))?;
            V::Int(medians.get(&n).copied().unwrap_or(f64::NAN))
        }
        ["columns", c] => {
            let c: u64 =
                c.parse().ok().filter(|&c| c > 0).ok_or_else(|| Error::config("gen", "want a column count"))?;
            let mut cols: BTreeMap<u64, Vec<f64>> = BTreeMap::new();
            for (i, v) in &per {
                cols.entry(i % c).or_default().extend(v);
            }
            V::Text(cols.values_mut().map(|v| int(median(v))).collect::<Vec<_>>().join(" / "))
        }
        _ => return Err(Error::config("gen", format!("unknown quantity `binding.{q}`"))),
    })
}

/// The sweeps and their labels in the interference table.
const INTERFERENCE: [(&str, &str); 4] = [
    ("external_occluder_rate", "another agent's hand occludes"),
    ("false_touch_rate", "touches by another agent"),
    ("missed_occlusion_rate", "missed occlusions"),
    ("false_occlusion_rate", "false occlusions"),
];

/// Per interference kind (row) and body x `adapt` (column), the largest rate at which at least
/// 90% of the runs bind.
fn interference_table(ctx: &Ctx) -> Result<String> {
    let mut cells: BTreeMap<(String, String), String> = BTreeMap::new();
    let mut header = vec!["interference".to_string()];
    for (sweep, body) in [("interference-1d", "slide1d"), ("interference-2d", "arm2d")] {
        let Fit::Lines { panels, .. } = lines::panels(&Sweep::load(&ctx.dir(sweep)?)?)? else {
            return Err(Error::file(ctx.dir(sweep)?, "its grid is not one rate at a time"));
        };
        let mut first = true;
        for panel in &panels {
            for s in &panel.series {
                let column = format!("{body} {}", s.value);
                if first {
                    header.push(column.clone());
                }
                let x = s.largest_at_least(BINDS).map_or("none".to_string(), |p| crate::report::num(p.x));
                cells.insert((panel.path.rsplit('.').next().unwrap_or("").to_string(), column), x);
            }
            first = false;
        }
    }
    let mut out = format!("| {} |\n|{}", header.join(" | "), "---|".repeat(header.len()));
    for (kind, label) in INTERFERENCE {
        out += &format!("\n| {label} (`{kind}`) |");
        for h in &header[1..] {
            out += &format!(" {} |", cells.get(&(kind.to_string(), h.clone())).map_or("-", String::as_str));
        }
    }
    Ok(out)
}

/// The sweeps whose runs adapt σ, in the order of the bindings table.
const ADAPTIVE: [&str; 8] = [
    "paper-exact-12x6",
    "paper-exact-1d",
    "paper-exact-2d",
    "paper-sigma-1d",
    "adaptive-1d",
    "adaptive-2d",
    "interference-1d",
    "interference-2d",
];

/// Per adaptive sweep, `adapt` value and run length: the runs that reach zero error, leave it
/// again, and end unbound (rows where some run reached zero).
fn bindings_hold_table(ctx: &Ctx) -> Result<String> {
    let mut out = String::from(
        "| sweep, adapt, trials | runs | reach zero | leave it again | end unbound |\n|---|---:|---:|---:|---:|",
    );
    for sweep in ADAPTIVE {
        let points = ctx.table(sweep, schema::POINTS)?;
        let adapt = points.strs(col::LEARNER_ADAPT)?;
        let trials = points.u64s(col::RUN_TRIALS)?;
        let mut groups: BTreeMap<(String, u64), Vec<usize>> = BTreeMap::new();
        for k in 0..points.height() {
            groups.entry((adapt[k].clone(), trials[k].unwrap_or(0))).or_default().push(k);
        }
        let ids = super::readout::ids(&points)?;
        for ((a, t), rows) in groups {
            let count = |w: &str| -> Result<String> { Ok(zero_counts(ctx, sweep, &rows, &ids, w)?.text()) };
            let reach = count("reach_zero")?;
            if reach == "0" {
                continue;
            }
            let runs: f64 =
                rows.iter().map(|&r| points.f64s(col::RUNS).map(|v| v[r].unwrap_or(0.0))).sum::<Result<_>>()?;
            out += &format!(
                "\n| {sweep}, {a}, {} | {} | {reach} | {} | {} |",
                int(t as f64),
                int(runs),
                count("left_zero")?,
                count("lost")?
            );
        }
    }
    Ok(out)
}

/// adaptive-1d's success rate at five starting σs (0.1 to 10) per `adapt` value, at the η of
/// its grid nearest 0.2.
fn adaptive_start_table(ctx: &Ctx) -> Result<String> {
    let points = ctx.table("adaptive-1d", schema::POINTS)?;
    let (adapt, sigma, eta, rate) = (
        points.strs(col::LEARNER_ADAPT)?,
        points.f64s(col::LEARNER_SIGMA)?,
        points.f64s(col::LEARNER_ETA)?,
        points.f64s(col::SUCCESS_RATE)?,
    );
    let nearest = |values: &[Option<f64>], to: f64| {
        values.iter().flatten().copied().min_by(|a, b| (a.ln() - to.ln()).abs().total_cmp(&(b.ln() - to.ln()).abs()))
    };
    let e = nearest(&eta, 0.2).ok_or_else(|| Error::file(&points.path, "has no η"))?;
    let sigmas: Vec<f64> = [0.1, 0.3, 1.0, 3.0, 10.0].iter().filter_map(|&s| nearest(&sigma, s)).collect();
    let mut out = format!("| start σ (η = {}) |", crate::report::num(e));
    for s in &sigmas {
        out += &format!(" {} |", crate::report::num(*s));
    }
    out += &format!("\n|---|{}", "---|".repeat(sigmas.len()));
    let mut modes: Vec<&String> = adapt.iter().collect();
    modes.dedup();
    modes.sort_by_key(|m| ["none", "anneal", "topographic"].iter().position(|x| x == m));
    modes.dedup();
    for m in modes {
        out += &format!("\n| {m} |");
        for s in &sigmas {
            let k = (0..points.height()).find(|&k| &adapt[k] == m && sigma[k] == Some(*s) && eta[k] == Some(e));
            out += &format!(" {} |", Style::Percent.or_dash(k.and_then(|k| rate[k])));
        }
    }
    Ok(out)
}

/// The scaling-law sweeps, in the order the tables show them.
const SCALING: [&str; 4] = ["scale-1d", "scale-1d-paper-arm", "scale-2d", "scale-2d-paper-arm"];
/// The scaling sweeps at the paper's arm, whose bodies' tables say where binding stops.
const SCALING_PAPER_ARM: [&str; 2] = ["scale-1d-paper-arm", "scale-2d-paper-arm"];

fn scaling_of(ctx: &Ctx, sweep: &str) -> Result<(Sweep, Vec<scaling::Summary>)> {
    let s = Sweep::load(&ctx.dir(sweep)?)?;
    let sums = scaling::summarise(&s)?
        .ok_or_else(|| Error::file(&s.dir, "is not a sweep over at least three values of body.nt"))?;
    Ok((s, sums))
}

/// Per scaling sweep and series: the N at which 90% of the runs bind, the fitted exponents of
/// trials and events with their bootstrap intervals, and the first N where it fails.
fn scaling_table(ctx: &Ctx) -> Result<String> {
    let mut out = String::from(
        "| sweep | anchoring | N where 90% bind | trials to bind | events to bind | first N that does not |\n|---|---|---|---|---|---:|",
    );
    for sweep in SCALING {
        let (_, sums) = scaling_of(ctx, sweep)?;
        for x in sums {
            let bound: Vec<String> = x.at.iter().filter(|a| a.trials.is_some()).map(|a| a.n.to_string()).collect();
            let fails =
                x.at.iter()
                    .find(|a| a.trials.is_none())
                    .map_or("-".to_string(), |a| format!("{} ({} bound)", a.n, Style::Percent.of(a.bound)));
            let law = |l: &Option<scaling::Law>| match l {
                Some(l) if l.lo.is_finite() => format!("N^{:.2} [{:.2}, {:.2}]", l.exponent, l.lo, l.hi),
                Some(l) => format!("N^{:.2}", l.exponent),
                None => "-".to_string(),
            };
            out += &format!(
                "\n| {sweep} | {} | {} | {} | {} | {fails} |",
                x.name,
                bound.join(", "),
                law(&x.trials),
                law(&x.events)
            );
        }
    }
    Ok(out)
}

/// Per N of the paper-arm scaling sweeps: the share of runs bound at the end (best fixed σ, and
/// each adapting series) beside what the body's event table says.
fn scaling_why_table(ctx: &Ctx) -> Result<String> {
    let mut out = String::from(
        "| sweep | N | bound at the end | true partner's share | true / strongest wrong | o-nodes a touch occludes | cue t-nodes | farthest from a cue |\n|---|---:|---|---:|---:|---:|---:|---:|",
    );
    for sweep in SCALING_PAPER_ARM {
        let (s, sums) = scaling_of(ctx, sweep)?;
        let stats = scaling::body_stats(&s)?;
        for (n, st) in &stats {
            let bound: Vec<String> = sums
                .iter()
                .filter_map(|x| {
                    let a = x.at.iter().find(|a| a.n == *n)?;
                    let label = if x.fixed {
                        format!("fixed σ {}", crate::report::num(a.sigma))
                    } else {
                        x.name.split(' ').next().unwrap_or("").to_string()
                    };
                    Some(format!("{label}: {}", Style::Percent.of(a.bound)))
                })
                .collect();
            out += &format!(
                "\n| {sweep} | {n} | {} | {:.3} | {:.2} | {} | {} | {} |",
                bound.join("; "),
                st.share,
                st.ratio,
                crate::report::num(st.support),
                st.cues,
                st.cue_distance.map_or("-".into(), |d| d.to_string())
            );
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn formats_and_differences() {
        assert_eq!(int(78028.0), "78,028");
        assert_eq!(int(100.0), "100");
        assert_eq!(int(1000.0), "1,000");
        assert_eq!(int(f64::NAN), "-");
        assert_eq!(ci(Some(0.93), Some(0.994)), "93–99%");
        assert_eq!(first_difference("98 of 100 runs", "97 of 100 runs"), ("98".into(), "97".into()));
        assert_eq!(first_difference("| a | 5 |", "| a | 6 |"), ("5".into(), "6".into()));
    }

    #[test]
    fn markers_are_parsed_or_refused_with_their_line() {
        let p = Path::new("README.md");
        let doc = "a <!-- gen:x.runs -->5<!-- /gen --> b\n<!-- gen:y -->\nT\n<!-- /gen -->\n";
        let ps = parts(doc, p).unwrap();
        assert_eq!(ps.len(), 2);
        assert_eq!((ps[0].line, ps[0].name.as_str(), &doc[ps[0].text.clone()], ps[0].block), (1, "x.runs", "5", false));
        assert_eq!((ps[1].line, ps[1].name.as_str(), &doc[ps[1].text.clone()], ps[1].block), (2, "y", "\nT\n", true));
        let e = parts("x\n<!-- gen:a.runs -->5", p).err().unwrap().to_string();
        assert!(e.contains("README.md") && e.contains("line 2") && e.contains("no closing"), "{e}");
        let e = parts("<!-- gen:a.runs -->5<!-- gen:b.runs --><!-- /gen -->", p).err().unwrap().to_string();
        assert!(e.contains("line 1") && e.contains("another"), "{e}");
    }
}
