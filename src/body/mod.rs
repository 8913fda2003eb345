//! Robot bodies: physical geometry with named parameters, from which touch, occlusion, the
//! event table, the ground truth and the cue nodes follow. Nothing here hand-writes a table.

pub mod arm2d;
pub mod cache;
pub mod interference;
pub mod params;
pub mod slide1d;
pub mod table;

pub use params::{ParamDef, ParamValues};
pub use table::{CUE_THRESHOLD, Cues, EventTable, Truth};

use crate::error::{Error, Result};
use rand::Rng;

/// Largest node count per layer that the dense learner accepts.
pub const MAX_NODES: usize = 4096;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BodyKind {
    Slide1d,
    Arm2d,
}

impl BodyKind {
    pub const ALL: [BodyKind; 2] = [BodyKind::Slide1d, BodyKind::Arm2d];

    pub fn name(self) -> &'static str {
        match self {
            BodyKind::Slide1d => "slide1d",
            BodyKind::Arm2d => "arm2d",
        }
    }

    pub fn params(self) -> &'static [ParamDef] {
        match self {
            BodyKind::Slide1d => slide1d::PARAMS,
            BodyKind::Arm2d => arm2d::PARAMS,
        }
    }

    /// The paper's network size for this body (§5.1, §5.2).
    pub fn default_nodes(self) -> (usize, usize) {
        match self {
            BodyKind::Slide1d => (10, 10),
            BodyKind::Arm2d => (25, 25),
        }
    }
}

impl std::str::FromStr for BodyKind {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        BodyKind::ALL
            .into_iter()
            .find(|k| k.name() == s)
            .ok_or_else(|| Error::config("body", format!("unknown body {s:?}; known bodies: slide1d, arm2d")))
    }
}

impl std::fmt::Display for BodyKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Grid shapes `(cols, rows)` of a `kind` body's double-touching and self-occlusion layers of
/// `nt` and `no` nodes: which nodes are neighbours (slide1d: a line; arm2d: [`table::grid_dims`],
/// as [`arm2d::Arm2d::grids`] quantises them).
pub fn layer_grids(kind: BodyKind, nt: usize, no: usize) -> ((usize, usize), (usize, usize)) {
    match kind {
        BodyKind::Slide1d => ((nt, 1), (no, 1)),
        BodyKind::Arm2d => (table::grid_dims(nt), table::grid_dims(no)),
    }
}

/// A body's unvalidated description: its kind, node counts and parameter values.
#[derive(Debug, Clone, PartialEq)]
pub struct BodySpec {
    pub kind: BodyKind,
    pub nt: usize,
    pub no: usize,
    pub params: ParamValues,
}

impl BodySpec {
    pub fn new(kind: BodyKind) -> Self {
        let (nt, no) = kind.default_nodes();
        Self { kind, nt, no, params: ParamValues::defaults(kind.params()) }
    }

    /// Sets `nt`, `no` or a geometry parameter by name.
    pub fn set(&mut self, key: &str, value: f64) -> Result<()> {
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
        })
    }
}

/// Checks a node count: a whole number from 1 to [`MAX_NODES`].
pub fn node_count(key: &str, value: f64) -> Result<usize> {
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
}

impl Body {
    pub fn kind(&self) -> BodyKind {
        match self {
            Body::Slide1d(_) => BodyKind::Slide1d,
            Body::Arm2d(_) => BodyKind::Arm2d,
        }
    }

    pub fn nodes(&self) -> (usize, usize) {
        match self {
            Body::Slide1d(b) => b.nodes(),
            Body::Arm2d(b) => b.nodes(),
        }
    }

    /// The event table by deterministic numerical integration, at the body's `resolution`.
    pub fn table(&self) -> EventTable {
        self.table_at(self.resolution())
    }

    /// Estimated absolute integration error of [`Body::table`]: its difference from the table at
    /// half the resolution (midpoint quadrature of a continuous, piecewise smooth integrand).
    pub fn table_tolerance(&self) -> f64 {
        self.table().max_abs_diff(&self.table_at((self.resolution() / 2).max(1)))
    }

    /// The event table with `points` quadrature points (per node, and per axis for a grid).
    pub fn table_at(&self, points: usize) -> EventTable {
        match self {
            Body::Slide1d(b) => b.table_at(points),
            Body::Arm2d(b) => b.table_at(points),
        }
    }

    /// The quadrature points of [`Body::table`].
    pub fn resolution(&self) -> usize {
        match self {
            Body::Slide1d(b) => b.resolution(),
            Body::Arm2d(b) => b.resolution(),
        }
    }

    pub fn truth(&self) -> Truth {
        match self {
            Body::Slide1d(b) => b.truth(),
            Body::Arm2d(b) => b.truth(),
        }
    }

    /// One trial in direct mode: `(t-node, Some(o-node))` when an occlusion is detected.
    pub fn sample_trial<R: Rng + ?Sized>(&self, rng: &mut R) -> (usize, Option<usize>) {
        match self {
            Body::Slide1d(b) => b.sample_trial(rng),
            Body::Arm2d(b) => b.sample_trial(rng),
        }
    }

    /// Layout of each layer for figures: `None` for a line of nodes, `Some((cols, rows))` for a
    /// grid.
    pub fn grids(&self) -> Option<((usize, usize), (usize, usize))> {
        match self {
            Body::Slide1d(_) => None,
            Body::Arm2d(b) => Some(b.grids()),
        }
    }
}
