//! The sweep folder on disk, below the engine: its layout, manifest, chunk plan, chunk parts and
//! their seals, the folder and shard locks, repair before work, and the one Parquet writer and
//! reader that the sweep, the merge, the map and the report use. It knows files, not runs.

pub(crate) mod layout;
pub(crate) mod lock;
pub mod manifest;
pub mod parquet;
pub(crate) mod parts;
pub mod plan;
pub(crate) mod repair;
pub mod seal;
