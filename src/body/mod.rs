//! Robot bodies: physical geometry with named parameters, from which touch, occlusion, the
//! event table, the ground truth and the cue nodes follow. Nothing here hand-writes a table.

pub(crate) mod arm2d;
pub mod cache;
pub(crate) mod interference;
pub(crate) mod params;
pub(crate) mod slide1d;
pub(crate) mod table;
pub(crate) mod tablebody;

pub(crate) use params::{ParamDef, ParamValues};
pub use table::{CUE_THRESHOLD, Cues, EventTable, MAX_NODES, Truth};
pub(crate) use tablebody::Needs;

use crate::error::{Error, Result};
use rand::Rng;
use std::sync::Arc;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BodyKind {
    Slide1d,
    Arm2d,
    /// A body given as files ([`tablebody`]).
    Table,
}

impl BodyKind {
    /// The built-in bodies (those with a geometry).
    pub const ALL: [BodyKind; 2] = [BodyKind::Slide1d, BodyKind::Arm2d];

    pub fn name(self) -> &'static str {
        match self {
            BodyKind::Slide1d => "slide1d",
            BodyKind::Arm2d => "arm2d",
            BodyKind::Table => "table",
        }
    }

    /// The geometry parameters (a table body has none: its table is given).
    pub(crate) fn params(self) -> &'static [ParamDef] {
        match self {
            BodyKind::Slide1d => slide1d::PARAMS,
            BodyKind::Arm2d => arm2d::PARAMS,
            BodyKind::Table => &[],
        }
    }

    /// The paper's network size for this body (§5.1, §5.2); a table body's are its files', so
    /// this is only a placeholder (1, 1) for it.
    pub fn default_nodes(self) -> (usize, usize) {
        match self {
            BodyKind::Slide1d => (10, 10),
            BodyKind::Arm2d => (25, 25),
            BodyKind::Table => (1, 1),
        }
    }
}

impl std::str::FromStr for BodyKind {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        BodyKind::ALL.into_iter().chain([BodyKind::Table]).find(|k| k.name() == s).ok_or_else(|| {
            Error::config("body", format!("unknown body {s:?}; known bodies: slide1d, arm2d, table (with a path)"))
        })
    }
}

impl std::fmt::Display for BodyKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Grid shapes `(cols, rows)` of a `kind` body's double-touching and self-occlusion layers of
/// `nt` and `no` nodes: which nodes are neighbours (slide1d: a line; arm2d: [`table::grid_dims`],
/// as [`arm2d::Arm2d::grids`] quantises them). A table body's grids are its files'
/// ([`Layers::Grids`]): it gets lines here.
pub fn layer_grids(kind: BodyKind, nt: usize, no: usize) -> ((usize, usize), (usize, usize)) {
    match kind {
        BodyKind::Slide1d | BodyKind::Table => ((nt, 1), (no, 1)),
        BodyKind::Arm2d => (table::grid_dims(nt), table::grid_dims(no)),
    }
}

/// Which nodes of a robot's layers are neighbours, as the topographic adapter reads them.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Layers {
    /// A built-in body's posture quantisation ([`layer_grids`]).
    Of(BodyKind),
    /// Grid shapes `(cols, rows)` of the double-touching and the self-occlusion layer.
    Grids((usize, usize), (usize, usize)),
    /// Neighbour lists (a table body's), which the adapter does not read: a spec refuses
    /// `adapt = "topographic"` on them ([`tablebody::TableBody::check_needs`]).
    Neighbours,
}

impl From<BodyKind> for Layers {
    fn from(kind: BodyKind) -> Self {
        Layers::Of(kind)
    }
}

impl Layers {
    /// The grid shapes of `nt` and `no` nodes; lines for [`Layers::Neighbours`] (never read, see
    /// there).
    pub(crate) fn grids(self, nt: usize, no: usize) -> ((usize, usize), (usize, usize)) {
        match self {
            Layers::Of(kind) => layer_grids(kind, nt, no),
            Layers::Grids(t, o) => (t, o),
            Layers::Neighbours => ((nt, 1), (no, 1)),
        }
    }
}

/// A body's unvalidated description: its kind, node counts and parameter values; a table
/// body's files, read and validated.
#[derive(Debug, Clone, PartialEq)]
pub struct BodySpec {
    pub(crate) kind: BodyKind,
    pub(crate) nt: usize,
    pub(crate) no: usize,
    pub(crate) params: ParamValues,
    /// The files of a `table` body (`None` for the built-in bodies).
    pub(crate) table: Option<Arc<tablebody::TableBody>>,
}

impl BodySpec {
    /// A built-in body with its defaults (a table body needs its files: [`BodySpec::from_table`]).
    pub fn new(kind: BodyKind) -> Self {
        let (nt, no) = kind.default_nodes();
        Self { kind, nt, no, params: ParamValues::defaults(kind.params()), table: None }
    }

    /// The spec of a table body.
    pub(crate) fn from_table(body: tablebody::TableBody) -> Self {
        let (nt, no) = body.nodes();
        Self { kind: BodyKind::Table, nt, no, params: ParamValues::defaults(&[]), table: Some(Arc::new(body)) }
    }

    /// The topology the topographic adapter reads.
    pub(crate) fn layers(&self) -> Layers {
        match &self.table {
            Some(t) => t.grids().map_or(Layers::Neighbours, |(g_t, g_o)| Layers::Grids(g_t, g_o)),
            None => self.kind.into(),
        }
    }

    /// Fails when the learner `p` (and `direct` mode) needs what this body cannot give (see
    /// [`tablebody::TableBody::check_needs`]).
    pub(crate) fn check_needs(&self, needs: Needs) -> Result<()> {
        self.table.as_ref().map_or(Ok(()), |t| t.check_needs(needs))
    }

    /// Sets `nt`, `no` or a geometry parameter by name.
    pub fn set(&mut self, key: &str, value: f64) -> Result<()> {
        if self.kind == BodyKind::Table {
            return Err(table_key(key));
        }
        match key {
            "nt" | "no" => {
                let n = node_count(&format!("body.{key}"), value)?;
                if key == "nt" {
                    self.nt = n
                } else {
                    self.no = n
                }
                Ok(())
            }
            _ => self.params.set(self.kind.name(), key, value),
        }
    }

    /// Validates the geometry and builds the body.
    pub fn build(&self) -> Result<Body> {
        Ok(match self.kind {
            BodyKind::Slide1d => Body::Slide1d(slide1d::Slide1d::new(self.nt, self.no, &self.params)?),
            BodyKind::Arm2d => Body::Arm2d(arm2d::Arm2d::new(self.nt, self.no, &self.params)?),
            BodyKind::Table => {
                Body::Table(self.table.clone().ok_or_else(|| {
                    Error::config("body.path", "missing: a table body needs path = \"DIR/body.toml\"")
                })?)
            }
        })
    }
}

/// Why `body.<key>` cannot be set on a table body.
pub(crate) fn table_key(key: &str) -> Error {
    let why = match key {
        "nt" | "no" => "a table body's node counts are its body.toml's; remove it".to_string(),
        _ if interference::PARAM_NAMES.contains(&key) => "interference cannot be laid over a table body: it is composed from a geometry's quadrature (the camera's focus distribution, the hand's footprint), which a table does not have; put it into the table when generating it (e.g. `crossanchor body table BODY --set KEY=VALUE --folder DIR`), or remove it".to_string(),
        _ => "a table body has no parameters besides kind, path and sha256 (its table is given); remove it".to_string(),
    };
    Error::config(format!("body.{key}"), why)
}

/// Checks a node count: a whole number from 1 to [`MAX_NODES`].
pub(crate) fn node_count(key: &str, value: f64) -> Result<usize> {
    if value.fract() != 0.0 || value < 1.0 || value > MAX_NODES as f64 {
        return Err(Error::config(key, format!("must be a whole number from 1 to {MAX_NODES} (got {value})")));
    }
    Ok(value as usize)
}

/// A validated body.
#[derive(Debug, Clone)]
pub enum Body {
    Slide1d(slide1d::Slide1d),
    Arm2d(arm2d::Arm2d),
    Table(Arc<tablebody::TableBody>),
}

impl Body {
    pub fn kind(&self) -> BodyKind {
        match self {
            Body::Slide1d(_) => BodyKind::Slide1d,
            Body::Arm2d(_) => BodyKind::Arm2d,
            Body::Table(_) => BodyKind::Table,
        }
    }

    pub fn nodes(&self) -> (usize, usize) {
        match self {
            Body::Slide1d(b) => b.nodes(),
            Body::Arm2d(b) => b.nodes(),
            Body::Table(b) => b.nodes(),
        }
    }

    /// The event table by deterministic numerical integration, at the body's `resolution` (a
    /// table body's own).
    pub fn table(&self) -> EventTable {
        match self {
            Body::Table(b) => b.table.clone(),
            _ => self.table_at(self.resolution()),
        }
    }

    /// Estimated absolute integration error of [`Body::table`]: its difference from the table at
    /// half the resolution (midpoint quadrature of a continuous, piecewise smooth integrand); a
    /// table body's `provenance.tolerance` where it states one, else 0.
    pub(crate) fn table_tolerance(&self) -> f64 {
        match self {
            Body::Table(b) => b.provenance.get("tolerance").and_then(|v| v.as_float()).unwrap_or(0.0),
            _ => self.table().max_abs_diff(&self.table_at((self.resolution() / 2).max(1))),
        }
    }

    /// The event table with `points` quadrature points (per node, and per axis for a grid); a
    /// table body's own at any `points`.
    pub fn table_at(&self, points: usize) -> EventTable {
        match self {
            Body::Slide1d(b) => b.table_at(points),
            Body::Arm2d(b) => b.table_at(points),
            Body::Table(b) => b.table.clone(),
        }
    }

    /// About how many occlusion tests building an arm2d's table at `points` quadrature points a
    /// node and axis takes (see `Arm2d::quadrature_evaluations`); `None` for other bodies.
    pub(crate) fn quadrature_evaluations(&self, points: f64) -> Option<f64> {
        match self {
            Body::Arm2d(b) => Some(b.quadrature_evaluations(points)),
            _ => None,
        }
    }

    /// Whether some line of the support of [`Body::table`] (the pairs of non-zero probability)
    /// surely spans more than `lanes` nodes: known from a few rows of a clean arm2d's or slide1d's
    /// table, computed as the table computes them; `false` (not known) for a table body.
    pub(crate) fn a_line_spans_beyond(&self, lanes: usize) -> bool {
        match self {
            Body::Arm2d(b) => b.a_row_spans_beyond(lanes),
            Body::Slide1d(b) => b.a_row_spans_beyond(lanes),
            Body::Table(_) => false,
        }
    }

    /// The quadrature points of [`Body::table`] (1 for a table body).
    pub(crate) fn resolution(&self) -> usize {
        match self {
            Body::Slide1d(b) => b.resolution(),
            Body::Arm2d(b) => b.resolution(),
            Body::Table(_) => 1,
        }
    }

    pub fn truth(&self) -> Truth {
        match self {
            Body::Slide1d(b) => b.truth(),
            Body::Arm2d(b) => b.truth(),
            Body::Table(b) => b.truth.clone(),
        }
    }

    /// One trial in direct mode: `(t-node, Some(o-node))` when an occlusion is detected.
    pub fn sample_trial<R: Rng + ?Sized>(&self, rng: &mut R) -> (usize, Option<usize>) {
        match self {
            Body::Slide1d(b) => b.sample_trial(rng),
            Body::Arm2d(b) => b.sample_trial(rng),
            Body::Table(b) => b.sample_trial(rng),
        }
    }

    /// Layout of each layer for figures: `None` for a line of nodes, `Some((cols, rows))` for a
    /// grid.
    pub fn grids(&self) -> Option<((usize, usize), (usize, usize))> {
        match self {
            Body::Slide1d(_) => None,
            Body::Arm2d(b) => Some(b.grids()),
            // A grid of one row is a line; a neighbour list is drawn as a line.
            Body::Table(b) => match (b.layouts.0.grid(), b.layouts.1.grid()) {
                (Some(t), Some(o)) if t.1 > 1 || o.1 > 1 => Some((t, o)),
                _ => None,
            },
        }
    }
}
