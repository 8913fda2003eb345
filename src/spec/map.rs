//! The `[map]` section of a sweep spec: its raw TOML form, its checks (each error names
//! `map.<key>`), and the validated [`MapSpec`] a sweep carries. A round's spec (written by the
//! engine into `rounds/NNN/manifest.toml`) adds `[map.round]`: the finest indices of its points
//! and the first replicate each point runs.

use crate::error::{Error, Result};
use serde::{Deserialize, Serialize};

/// The `[map]` table as written.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawMap {
    level: Option<f64>,
    resolution: u64,
    min_replicates: u64,
    max_replicates: u64,
    confidence: Option<f64>,
    max_runs: Option<u64>,
    round: Option<RawRound>,
}

/// `[map.round]`: what one round runs (written by the engine, not by hand).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawRound {
    number: u64,
    points: Vec<u64>,
    first: Vec<u64>,
}

/// What the map checks need of the `[grid]` section: each single axis's path and its steps
/// (`None` for a list axis), and the paths of zipped axes.
#[derive(Debug, Clone)]
pub(crate) struct GridShape {
    pub(crate) axes: Vec<(String, Option<u64>)>,
    pub(crate) zipped: Vec<String>,
}

/// The values of a `[map]` section, defaults filled in (as the map's manifest records them).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct Settings {
    pub(crate) level: f64,
    pub(crate) resolution: u64,
    pub(crate) min_replicates: u64,
    pub(crate) max_replicates: u64,
    pub(crate) confidence: f64,
    pub(crate) max_runs: u64,
}

/// A validated `[map]` section: its [`Settings`] (reached through `Deref`), the coarse steps,
/// and the points the sweep runs.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct MapSpec {
    pub(crate) settings: Settings,
    /// Each axis's coarse `steps` (the grid's axes in column order).
    pub(crate) steps: Vec<u64>,
    /// The number of the round this spec runs; `None` for the map itself, whose points are
    /// round 0's.
    pub(crate) round: Option<u64>,
    /// The finest index and first replicate of each of the sweep's points.
    origins: Vec<(u64, u64)>,
}

impl std::ops::Deref for MapSpec {
    type Target = Settings;
    fn deref(&self) -> &Settings {
        &self.settings
    }
}

/// The finest grid: `res` points per axis, whose coarse grid has `steps[d]` points on axis `d`.
/// Points are indexed first axis slowest, as a sweep's grid.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) struct Grid {
    pub(crate) res: u64,
    pub(crate) steps: Vec<u64>,
}

impl Grid {
    pub(crate) fn dims(&self) -> usize {
        self.steps.len()
    }

    /// Points of the finest grid.
    pub(crate) fn len(&self) -> u64 {
        self.res.pow(self.dims() as u32)
    }

    /// The finest index of coordinates `c`.
    pub(crate) fn index(&self, c: &[u64]) -> u64 {
        c.iter().fold(0, |acc, &x| acc * self.res + x)
    }

    /// The coordinates of finest index `f`.
    pub(crate) fn coords(&self, mut f: u64) -> Vec<u64> {
        let mut c = vec![0; self.dims()];
        for d in (0..self.dims()).rev() {
            c[d] = f % self.res;
            f /= self.res;
        }
        c
    }

    /// The finest-grid spacing of the coarse grid on axis `d`.
    pub(crate) fn stride(&self, d: usize) -> u64 {
        (self.res - 1) / (self.steps[d] - 1)
    }

    /// The coarse grid's points (round 0), as finest indices in increasing order.
    pub(crate) fn coarse_points(&self) -> Vec<u64> {
        let boxes: Vec<Vec<u64>> =
            (0..self.dims()).map(|d| (0..self.steps[d]).map(|k| k * self.stride(d)).collect()).collect();
        let mut v: Vec<u64> = product(&boxes).iter().map(|c| self.index(c)).collect();
        v.sort_unstable();
        v
    }
}

/// Every combination of one value per axis, first axis slowest.
pub(crate) fn product(axes: &[Vec<u64>]) -> Vec<Vec<u64>> {
    axes.iter().fold(vec![Vec::new()], |acc, vals| {
        acc.iter()
            .flat_map(|p| {
                vals.iter().map(move |&v| {
                    let mut q = p.clone();
                    q.push(v);
                    q
                })
            })
            .collect()
    })
}

impl MapSpec {
    /// The replicates each point of the sweep runs: a round adds `min_replicates`.
    pub(crate) fn replicates(&self) -> u64 {
        self.min_replicates
    }

    /// The finest grid's shape.
    pub(crate) fn grid(&self) -> Grid {
        Grid { res: self.resolution, steps: self.steps.clone() }
    }

    /// The finest indices of the sweep's points: its round's, or the coarse grid's (round 0).
    pub(crate) fn point_ids(&self) -> Vec<u64> {
        self.origins.iter().map(|o| o.0).collect()
    }

    /// The finest index and first replicate of the sweep's point `k`.
    pub(crate) fn origin(&self, k: usize) -> (u64, u64) {
        self.origins[k]
    }

    /// The sweep's points, unless they exceed the budget or the `--max-runs` cap.
    pub(crate) fn check_runs(&self, cap: u64) -> Result<Vec<u64>> {
        let ids = self.point_ids();
        let runs = ids.len() as u64 * self.min_replicates;
        if self.round.is_none() && runs > self.max_runs {
            return Err(Error::config(
                "map.max_runs",
                format!("{} is below the {runs} runs of round 0 (the coarse grid); raise it", self.max_runs),
            ));
        }
        if runs > cap {
            return Err(Error::config("grid", format!("{runs} runs exceed the cap of {cap}; raise --max-runs")));
        }
        Ok(ids)
    }

    /// The full grid at the same resolution and `max_replicates`: its runs.
    pub(crate) fn dense_runs(&self) -> u64 {
        self.resolution.saturating_pow(self.steps.len() as u32).saturating_mul(self.max_replicates)
    }
}

fn unit_interval(key: &str, v: f64) -> Result<f64> {
    if !(v > 0.0 && v < 1.0) {
        return Err(Error::config(key, format!("must be strictly between 0 and 1 (got {v})")));
    }
    Ok(v)
}

/// The map's axes: 2 or 3 range axes of `[grid]`, none zipped; their coarse steps.
fn axis_steps(grid: &GridShape) -> Result<Vec<u64>> {
    if let Some(z) = grid.zipped.first() {
        return Err(Error::config(format!("grid.{z}"), "a map cannot have zipped axes: make each a range axis"));
    }
    let n = grid.axes.len();
    if !(2..=3).contains(&n) {
        return Err(Error::config("map", format!("a map needs 2 or 3 grid axes, the spec has {n}")));
    }
    let mut steps = Vec::new();
    for (path, s) in &grid.axes {
        match s {
            None => {
                return Err(Error::config(
                    format!("grid.{path}"),
                    "a map axis must be a range { from, to, steps }, not a list",
                ));
            }
            Some(s) if *s < 2 => return Err(Error::config(format!("grid.{path}"), "a map axis needs steps >= 2")),
            Some(s) => steps.push(*s),
        }
    }
    Ok(steps)
}

/// Fails unless the finest grid nests every axis's coarse grid.
fn check_resolution(resolution: u64, grid: &GridShape, steps: &[u64]) -> Result<()> {
    for ((path, _), &s) in grid.axes.iter().zip(steps) {
        if resolution < s {
            return Err(Error::config(
                "map.resolution",
                format!("{resolution} is below the {s} steps of grid.{path}; use at least {s}"),
            ));
        }
        if !(resolution - 1).is_multiple_of(s - 1) {
            let up = (resolution - 1).div_ceil(s - 1) * (s - 1) + 1;
            return Err(Error::config(
                "map.resolution",
                format!(
                    "resolution - 1 = {} is not a multiple of steps - 1 = {} of grid.{path}, so its coarse grid does not nest; use {up}",
                    resolution - 1,
                    s - 1
                ),
            ));
        }
    }
    Ok(())
}

/// Validates the `[map]` section against the grid.
pub(crate) fn check(raw: &RawMap, grid: &GridShape) -> Result<MapSpec> {
    let level = unit_interval("map.level", raw.level.unwrap_or(0.5))?;
    let confidence = unit_interval("map.confidence", raw.confidence.unwrap_or(0.95))?;
    let steps = axis_steps(grid)?;
    check_resolution(raw.resolution, grid, &steps)?;
    if raw.min_replicates == 0 {
        return Err(Error::config("map.min_replicates", "must be >= 1"));
    }
    if raw.min_replicates > raw.max_replicates {
        return Err(Error::config(
            "map.min_replicates",
            format!("{} is above map.max_replicates = {}", raw.min_replicates, raw.max_replicates),
        ));
    }
    if !raw.max_replicates.is_multiple_of(raw.min_replicates) {
        let up = raw.max_replicates.div_ceil(raw.min_replicates) * raw.min_replicates;
        return Err(Error::config(
            "map.max_replicates",
            format!(
                "must be a multiple of map.min_replicates = {} (a round adds that many); use {up}",
                raw.min_replicates
            ),
        ));
    }
    let mut m = MapSpec {
        settings: Settings {
            level,
            resolution: raw.resolution,
            min_replicates: raw.min_replicates,
            max_replicates: raw.max_replicates,
            confidence,
            max_runs: 0,
        },
        steps,
        round: None,
        origins: Vec::new(),
    };
    m.settings.max_runs = raw.max_runs.unwrap_or_else(|| m.dense_runs());
    m.origins = match &raw.round {
        Some(r) => {
            check_round(r, &m)?;
            m.round = Some(r.number);
            r.points.iter().copied().zip(r.first.iter().copied()).collect()
        }
        None => m.grid().coarse_points().into_iter().map(|f| (f, 0)).collect(),
    };
    Ok(m)
}

fn check_round(r: &RawRound, m: &MapSpec) -> Result<()> {
    let n = m.grid().len();
    let bad = |msg: String| Error::config("map.round", msg);
    if r.points.len() != r.first.len() || r.points.is_empty() {
        return Err(bad("points and first must be non-empty lists of equal length".into()));
    }
    if r.points.windows(2).any(|w| w[0] >= w[1]) || r.points.last().is_some_and(|&p| p >= n) {
        return Err(bad(format!("points must be increasing finest indices below {n}")));
    }
    if r.first.iter().any(|&f| !f.is_multiple_of(m.min_replicates) || f + m.min_replicates > m.max_replicates) {
        return Err(bad("a first replicate is not a round's start below map.max_replicates".into()));
    }
    Ok(())
}
