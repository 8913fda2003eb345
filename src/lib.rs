//! crossanchor: the cross-anchoring Hebbian model of visuo-tactile binding (Yoshikawa, Hosoda &
//! Asada, 2004) as a data-parallel engine: robot bodies, the learner, its metrics, and sweeps of
//! seeded runs over parameter grids.
//!
//! # Public surface
//! Everything is `pub(crate)` unless `main.rs`, the tests or the benches use it (the
//! `unreachable_pub` lint below keeps it so). What they use:
//! - [`cli::Cli::parse_args`] and [`commands::dispatch`]: the binary (`main.rs`) is these two calls;
//!   [`Error::exit_status`] maps an [`Error`] to the exit code.
//! - [`body`]: the bodies ([`body::BodySpec`], [`body::Body`], [`body::BodyKind`]), their event
//!   tables ([`body::EventTable`], cues, [`body::Truth`]) and the table cache.
//! - [`learner`]: the rule on dense weights ([`learner::Learner`]) and its parameter types
//!   ([`learner::LearnerParams`] and its enums), for the property tests against a plain-loop reference.
//! - [`run`], [`sampler`], [`metrics`], [`support`], [`simd`]: one run's loop, its event source,
//!   its metrics, the support a body's table allows, and the ISA choice (benches and tests).
//! - [`spec`], [`sweep`], [`sweeps`], [`store`], [`schema`], [`slurm`], [`eventlog`], [`report`]:
//!   load a spec, run a sweep, the shipped specs, the sweep folder's files, the Parquet tables'
//!   names, Slurm scripts, event logs, and the figures' sizes (integration tests).
//!
//! The insides (`adapt`, `compare`, `map`, `plan`, `fastexp`, `fsutil`, `machine`, `stats`, and every item not listed
//! in the modules above) are crate-private.

// Negated float comparisons (`!(x <= bound)`) are deliberate throughout: they treat NaN as out
// of bounds.
#![allow(clippy::neg_cmp_op_on_partial_ord)]
#![warn(unreachable_pub)]

pub(crate) mod adapt;
pub mod body;
pub mod cli;
pub mod commands;
pub(crate) mod compare;
pub(crate) mod error;
pub mod eventlog;
pub(crate) mod fastexp;
pub(crate) mod fsutil;
pub mod learner;
pub mod machine;
pub(crate) mod map;
pub mod metrics;
pub(crate) mod plan;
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
