//! The sweep folder on disk, below the engine: its layout, manifest, chunk plan, chunk parts and
//! their seals, the folder and shard locks, repair before work, the one Parquet writer, and the
//! one verifying reader of final tables that the merge, the map, the report and the benchmark
//! use. It knows files, not runs.

pub(crate) mod layout;
pub(crate) mod lock;
pub mod manifest;
pub mod parquet;
pub(crate) mod parts;
pub mod plan;
pub(crate) mod repair;
pub mod seal;
pub(crate) mod tables;
