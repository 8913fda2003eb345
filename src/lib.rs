//! crossanchor: the cross-anchoring Hebbian model of visuo-tactile binding (Yoshikawa, Hosoda &
//! Asada, 2004) as a data-parallel engine: robot bodies, the learner, its metrics, and sweeps of
//! seeded runs over parameter grids.

// Negated float comparisons (`!(x <= bound)`) are deliberate throughout: they treat NaN as out
// of bounds.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub mod adapt;
pub mod body;
pub mod cli;
pub mod commands;
pub mod error;
pub mod eventlog;
pub mod fastexp;
pub(crate) mod fsutil;
pub mod learner;
pub mod map;
pub mod metrics;
pub mod plan;
pub mod report;
pub mod run;
pub mod sampler;
pub mod schema;
pub mod simd;
pub mod slurm;
pub mod spec;
pub(crate) mod stats;
pub mod store;
pub mod support;
pub mod sweep;
pub mod sweeps;

pub use error::{Error, Result};
