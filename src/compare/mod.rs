//! `crossanchor compare A B`: two finished sweeps point by point. Points are paired on the axes
//! that vary (a parameter fixed at different values on the two sides, such as `learner.adapt`,
//! is the difference being compared); each pair gets both success rates with Wilson 95%
//! intervals, the difference B - A with Newcombe's hybrid score interval, and a two-sided pooled
//! z-test whose p-values are Holm-adjusted over all pairs (familywise error 5%).

pub(crate) mod figure;

use crate::error::{Error, Result};
use crate::schema::{POINTS, col};
use crate::store::manifest::Manifest;
use crate::store::parquet::Table;
use std::collections::HashMap;
use std::path::{Path, PathBuf};

/// The familywise error rate of the Holm-adjusted tests.
pub(crate) const ALPHA: f64 = 0.05;

/// The z of the 95% intervals.
const Z95: f64 = 1.959963984540054;

/// One value of a parameter column.
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum Val {
    Num(f64),
    Str(String),
}

impl Val {
    /// A hashable identity: a number's bits, a string's text.
    fn id(&self) -> String {
        match self {
            Val::Num(x) => format!("f{:016x}", x.to_bits()),
            Val::Str(s) => format!("s{s}"),
        }
    }
}

impl std::fmt::Display for Val {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Val::Num(x) => write!(f, "{x}"),
            Val::Str(s) => f.write_str(s),
        }
    }
}

/// One side of a comparison: a sweep folder's points (those `select` keeps).
pub(crate) struct Side {
    pub(crate) dir: PathBuf,
    pub(crate) name: String,
    pub(crate) spec_hash: String,
    axes: Vec<String>,
    /// Parameter columns by name, one value a kept point.
    params: Vec<(String, Vec<Val>)>,
    point: Vec<u64>,
    runs: Vec<u64>,
    converged: Vec<u64>,
}

/// `KEY=VALUE` selections of one side's points.
pub(crate) type Select = [(String, String)];

impl Side {
    /// The points of the sweep folder `dir` through the sealed reader, those matching every
    /// `select` (`flag` names the selection in errors).
    pub(crate) fn read(dir: &Path, select: &Select, flag: &str) -> Result<Side> {
        let m = Manifest::read(dir)?.ok_or_else(|| {
            Error::file(dir, "not a sweep folder (no manifest.toml); give two finished sweep folders")
        })?;
        let t = Table::read(dir, POINTS)?;
        let names: Vec<String> = t.get_column_names().iter().map(|n| n.to_string()).collect();
        let (lo, hi) = match (names.iter().position(|n| n == col::POINT), names.iter().position(|n| n == col::RUNS)) {
            (Some(lo), Some(hi)) if lo + 1 < hi => (lo + 1, hi),
            _ => return Err(Error::file(&t.path, "has no parameter columns between `point` and `runs`")),
        };
        let mut params = Vec::new();
        for n in &names[lo..hi] {
            let vals = if t.column(n).map_err(|e| Error::polars(n.as_str(), e))?.dtype().is_string() {
                t.strs(n)?.into_iter().map(Val::Str).collect()
            } else {
                t.f64s(n)?.into_iter().map(|v| Val::Num(v.unwrap_or(f64::NAN))).collect()
            };
            params.push((n.clone(), vals));
        }
        let whole = |c: &str| -> Result<Vec<u64>> { Ok(t.u64s(c)?.into_iter().map(|v| v.unwrap_or(0)).collect()) };
        let mut side = Side {
            dir: dir.to_path_buf(),
            name: m.name.clone(),
            spec_hash: m.spec_hash.clone(),
            axes: m.axes.clone(),
            params,
            point: whole(col::POINT)?,
            runs: whole(col::RUNS)?,
            converged: whole(col::CONVERGED)?,
        };
        for (key, want) in select {
            let Some((_, vals)) = side.params.iter().find(|(n, _)| n == key) else {
                return Err(Error::config(flag, format!("{key}: no such parameter column in {}", dir.display())));
            };
            let keep: Vec<bool> = vals
                .iter()
                .map(|v| match v {
                    Val::Num(x) => want.parse::<f64>().is_ok_and(|w| w == *x),
                    Val::Str(s) => s == want,
                })
                .collect();
            if !keep.contains(&true) {
                return Err(Error::config(flag, format!("{key}={want}: no point of {} has it", dir.display())));
            }
            side.keep(&keep);
        }
        Ok(side)
    }

    fn keep(&mut self, keep: &[bool]) {
        fn filter<T: Clone>(v: &[T], keep: &[bool]) -> Vec<T> {
            v.iter().zip(keep).filter(|(_, k)| **k).map(|(x, _)| x.clone()).collect()
        }
        for (_, vals) in &mut self.params {
            *vals = filter(vals, keep);
        }
        self.point = filter(&self.point, keep);
        self.runs = filter(&self.runs, keep);
        self.converged = filter(&self.converged, keep);
    }

    fn column(&self, name: &str) -> Option<&[Val]> {
        self.params.iter().find(|(n, _)| n == name).map(|(_, v)| v.as_slice())
    }

    /// The distinct values of column `name`, in first-seen order.
    fn distinct(&self, name: &str) -> Vec<Val> {
        let mut out: Vec<Val> = Vec::new();
        for v in self.column(name).unwrap_or(&[]) {
            if !out.contains(v) {
                out.push(v.clone());
            }
        }
        out
    }
}

/// A rate with its Wilson 95% interval.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Rate {
    pub(crate) runs: u64,
    pub(crate) converged: u64,
    pub(crate) p: f64,
    pub(crate) lo: f64,
    pub(crate) hi: f64,
}

impl Rate {
    pub(crate) fn of(converged: u64, runs: u64) -> Rate {
        let (p, lo, hi) = crate::sweep::aggregate::wilson_z(converged as u32, runs.max(1) as u32, Z95);
        Rate { runs, converged, p, lo, hi }
    }
}

/// One paired point.
#[derive(Debug, Clone)]
pub(crate) struct Pair {
    /// The key axes' values.
    pub(crate) key: Vec<Val>,
    pub(crate) a_point: u64,
    pub(crate) b_point: u64,
    pub(crate) a: Rate,
    pub(crate) b: Rate,
    /// B - A and Newcombe's hybrid score 95% interval.
    pub(crate) diff: f64,
    pub(crate) diff_lo: f64,
    pub(crate) diff_hi: f64,
    pub(crate) p_value: f64,
    pub(crate) p_holm: f64,
}

impl Pair {
    pub(crate) fn significant(&self) -> bool {
        self.p_holm <= ALPHA
    }
}

/// A comparison of two sides.
pub(crate) struct Comparison {
    pub(crate) a: Side,
    pub(crate) b: Side,
    /// The axes points are paired on.
    pub(crate) key: Vec<String>,
    /// Parameters fixed at different values on the two sides: (name, A's, B's).
    pub(crate) differs: Vec<(String, Val, Val)>,
    pub(crate) pairs: Vec<Pair>,
    /// Points of A, and of B, without a partner.
    pub(crate) unpaired: (usize, usize),
}

impl Comparison {
    /// What tells side A apart in a title: its values of the differing parameters, else its
    /// sweep's name (or `A`, when both sides have the same name).
    pub(crate) fn label_a(&self) -> String {
        self.label(|d| &d.1, &self.a, "A")
    }

    /// [`Comparison::label_a`] of side B.
    pub(crate) fn label_b(&self) -> String {
        self.label(|d| &d.2, &self.b, "B")
    }

    fn label(&self, of: impl Fn(&(String, Val, Val)) -> &Val, side: &Side, letter: &str) -> String {
        if !self.differs.is_empty() {
            return self.differs.iter().map(|d| of(d).to_string()).collect::<Vec<_>>().join(", ");
        }
        if self.a.name == self.b.name { letter.to_string() } else { side.name.clone() }
    }
}

/// Newcombe's hybrid score interval (his method 10) of `b.p - a.p` from the two Wilson intervals.
pub(crate) fn newcombe(a: &Rate, b: &Rate) -> (f64, f64) {
    let d = b.p - a.p;
    let lo = d - ((b.p - b.lo).powi(2) + (a.hi - a.p).powi(2)).sqrt();
    let hi = d + ((b.hi - b.p).powi(2) + (a.p - a.lo).powi(2)).sqrt();
    (lo.max(-1.0), hi.min(1.0))
}

/// The two-sided p-value of the pooled two-proportion z-test; 1 when both rates are 0 or both 1
/// (no variance: nothing to tell apart).
pub(crate) fn z_test(a: &Rate, b: &Rate) -> f64 {
    let (na, nb) = (a.runs as f64, b.runs as f64);
    let pooled = (a.converged + b.converged) as f64 / (na + nb);
    let se = (pooled * (1.0 - pooled) * (1.0 / na + 1.0 / nb)).sqrt();
    if !(se > 0.0) {
        return 1.0;
    }
    let z = (b.p - a.p) / se;
    libm::erfc(z.abs() / std::f64::consts::SQRT_2).min(1.0)
}

/// Holm's step-down adjustment of `p` (same order): the i-th smallest becomes
/// `max over j <= i of min(1, (m - j) p_(j))`, j from 0.
pub(crate) fn holm(p: &[f64]) -> Vec<f64> {
    let m = p.len();
    let mut order: Vec<usize> = (0..m).collect();
    order.sort_by(|&x, &y| p[x].total_cmp(&p[y]));
    let mut out = vec![1.0; m];
    let mut running: f64 = 0.0;
    for (j, &i) in order.iter().enumerate() {
        running = running.max(((m - j) as f64 * p[i]).min(1.0));
        out[i] = running;
    }
    out
}

/// Pairs the points of `a` and `b`: on every axis of either sweep that both tables have, but
/// those fixed at one different value on each side (the compared difference).
pub(crate) fn compare(a: Side, b: Side) -> Result<Comparison> {
    let mut axes: Vec<String> = a.axes.clone();
    axes.extend(b.axes.iter().filter(|x| !a.axes.contains(x)).cloned());
    let mut key = Vec::new();
    let mut differs = Vec::new();
    for x in axes.iter().filter(|x| a.column(x).is_some() && b.column(x).is_some()) {
        let (da, db) = (a.distinct(x), b.distinct(x));
        if da.len() == 1 && db.len() == 1 && da != db {
            differs.push((x.clone(), da[0].clone(), db[0].clone()));
        } else {
            key.push(x.clone());
        }
    }
    for (n, _) in &a.params {
        if key.contains(n) || differs.iter().any(|d| &d.0 == n) || b.column(n).is_none() {
            continue;
        }
        let (da, db) = (a.distinct(n), b.distinct(n));
        if da.len() == 1 && db.len() == 1 && da != db {
            differs.push((n.clone(), da[0].clone(), db[0].clone()));
        }
    }
    let keys = |s: &Side, flag: &str| -> Result<HashMap<String, usize>> {
        let mut m = HashMap::new();
        for k in 0..s.point.len() {
            let id: String = key.iter().map(|x| s.column(x).map_or(String::new(), |c| c[k].id())).collect();
            if m.insert(id, k).is_some() {
                let varying = s.params.iter().find(|(n, _)| !key.contains(n) && s.distinct(n).len() > 1);
                let hint = varying
                    .map_or(String::new(), |(n, _)| format!(" (they differ in {n}: pick one with {flag} {n}=VALUE)"));
                return Err(Error::file(&s.dir, format!("has several points for one value of the paired axes{hint}")));
            }
        }
        Ok(m)
    };
    let (ka, kb) = (keys(&a, "--select-a")?, keys(&b, "--select-b")?);
    let mut pairs = Vec::new();
    for i in 0..a.point.len() {
        let id: String = key.iter().map(|x| a.column(x).map_or(String::new(), |c| c[i].id())).collect();
        let Some(&j) = kb.get(&id) else { continue };
        let (ra, rb) = (Rate::of(a.converged[i], a.runs[i]), Rate::of(b.converged[j], b.runs[j]));
        let (diff_lo, diff_hi) = newcombe(&ra, &rb);
        pairs.push(Pair {
            key: key.iter().map(|x| a.column(x).map_or(Val::Str(String::new()), |c| c[i].clone())).collect(),
            a_point: a.point[i],
            b_point: b.point[j],
            a: ra,
            b: rb,
            diff: rb.p - ra.p,
            diff_lo,
            diff_hi,
            p_value: z_test(&ra, &rb),
            p_holm: 1.0,
        });
    }
    if pairs.is_empty() {
        return Err(Error::file(
            &b.dir,
            format!(
                "has no point with the values of a point of {} on the paired axes ({})",
                a.dir.display(),
                key.join(", ")
            ),
        ));
    }
    let adjusted = holm(&pairs.iter().map(|p| p.p_value).collect::<Vec<_>>());
    for (p, h) in pairs.iter_mut().zip(adjusted) {
        p.p_holm = h;
    }
    let unpaired = (ka.len() - pairs.len(), kb.len() - pairs.len());
    Ok(Comparison { a, b, key, differs, pairs, unpaired })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Newcombe's worked example (Statistics in Medicine 1998, 17: 873-890, table II, example
    /// (a): 56/70 against 48/80): the difference 0.2 has the interval 0.0524 to 0.3339.
    #[test]
    fn newcombe_interval_matches_the_published_example() {
        let (a, b) = (Rate::of(48, 80), Rate::of(56, 70));
        let (lo, hi) = newcombe(&a, &b);
        assert!((b.p - a.p - 0.2).abs() < 1e-12);
        assert!((lo - 0.0524).abs() < 5e-4 && (hi - 0.3339).abs() < 5e-4, "{lo} {hi}");
    }

    /// Holm's adjustment of a textbook set, and a z-test that finds no difference in equal rates.
    #[test]
    fn holm_and_the_z_test() {
        let adj = holm(&[0.01, 0.04, 0.03, 0.005]);
        let want = [0.03, 0.06, 0.06, 0.02];
        for (x, w) in adj.iter().zip(want) {
            assert!((x - w).abs() < 1e-12, "{adj:?}");
        }
        assert_eq!(z_test(&Rate::of(30, 50), &Rate::of(30, 50)), 1.0);
        assert_eq!(z_test(&Rate::of(0, 50), &Rate::of(0, 50)), 1.0);
        let p = z_test(&Rate::of(10, 100), &Rate::of(30, 100));
        assert!(p > 0.0003 && p < 0.0006, "{p}"); // z = 3.54
    }
}
