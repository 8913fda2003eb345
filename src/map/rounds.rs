//! A map's rounds: each an ordinary sweep folder `DIR/rounds/NNN/` whose spec adds
//! `[map.round]`, read back into counts per finest index, and replayed in order to check that
//! each round is what the rounds before it plan.

use super::manifest::{MERGED, MapManifest};
use super::plan::{self, Count, Planned, Rule, State};
use crate::error::{Error, Result};
use crate::spec::Sweep;
use crate::spec::map as spec;
use crate::store::manifest::Manifest;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// The rounds' folder of a map folder.
pub(crate) const ROUNDS_DIR: &str = "rounds";

/// The folder of round `n`.
pub(crate) fn round_dir(dir: &Path, n: u64) -> PathBuf {
    dir.join(ROUNDS_DIR).join(format!("{n:03}"))
}

/// The decision rule of a map spec.
pub(crate) fn rule(m: &spec::Settings) -> Rule {
    Rule {
        level: m.level,
        z: crate::sweep::aggregate::z_for(m.confidence),
        min_replicates: m.min_replicates,
        max_replicates: m.max_replicates,
    }
}

pub(crate) fn map_of(sweep: &Sweep) -> Result<&spec::MapSpec> {
    sweep.map.as_ref().ok_or_else(|| Error::config("map", "the spec has no [map] section"))
}

/// The sweep of round `number` of the map `sweep`: its spec with `[map.round]` listing each
/// point's finest index and first replicate.
pub(crate) fn round_sweep(sweep: &Sweep, number: u64, points: &[(u64, u64)]) -> Result<Sweep> {
    let ctx = |e: String| Error::file("map round spec", e);
    let mut table: toml::Table = toml::from_str(&sweep.canonical).map_err(|e| ctx(e.to_string()))?;
    let map = table.get_mut("map").and_then(|m| m.as_table_mut()).ok_or_else(|| ctx("no [map] table".into()))?;
    let list = |f: &dyn Fn(&(u64, u64)) -> u64| {
        toml::Value::Array(points.iter().map(|p| toml::Value::Integer(f(p) as i64)).collect())
    };
    let mut round = toml::Table::new();
    round.insert("number".into(), toml::Value::Integer(number as i64));
    round.insert("points".into(), list(&|p| p.0));
    round.insert("first".into(), list(&|p| p.1));
    map.insert("round".into(), toml::Value::Table(round));
    let text = toml::to_string(&table).map_err(|e| ctx(e.to_string()))?;
    crate::spec::parse_with(&text, Path::new("map round spec"), &[], &crate::spec::Limits::NONE)
}

/// The sweep of the round folder `rd`, read from its manifest.
pub(crate) fn load_round(rd: &Path) -> Result<Sweep> {
    let m = Manifest::read(rd)?.ok_or_else(|| {
        Error::file(rd, "is not a planned round (no manifest.toml); run `crossanchor map plan` first")
    })?;
    crate::spec::parse_with(&m.spec, &Manifest::path(rd), &[], &crate::spec::Limits::NONE)
}

/// One merged round: per finest index, its counts; its runs table's rows mapped to finest
/// indices and replicates (see [`tables`]); and its runs table as read.
pub(crate) struct RoundData {
    pub(crate) number: u64,
    pub(crate) counts: BTreeMap<u64, Count>,
    pub(crate) origins: Vec<(u64, u64)>,
    pub(crate) runs: polars::prelude::DataFrame,
}

/// Reads round `number`'s merged runs into counts per finest index.
pub(crate) fn round_data(dir: &Path, number: u64) -> Result<RoundData> {
    let rd = round_dir(dir, number);
    let rs = load_round(&rd)?;
    let origins: Vec<(u64, u64)> =
        (0..rs.points.len()).map(|k| map_of(&rs).map(|m| m.origin(k))).collect::<Result<_>>()?;
    let crate::store::parquet::Table { path, df } = crate::store::parquet::Table::read(&rd, crate::schema::RUNS)?;
    let bad = |e: polars::prelude::PolarsError| Error::file(&path, crate::store::parquet::one_line(&e));
    let point = df.column(crate::schema::col::POINT).map_err(bad)?.u32().map_err(bad)?.clone();
    let status = df.column(crate::schema::col::STATUS).map_err(bad)?.str().map_err(bad)?.clone();
    let mut counts: BTreeMap<u64, Count> = BTreeMap::new();
    for (p, s) in point.iter().zip(status.iter()) {
        let f = p
            .and_then(|p| origins.get(p as usize))
            .ok_or_else(|| Error::file(&path, "a run of no point of the round"))?
            .0;
        let c = counts.entry(f).or_default();
        c.runs += 1;
        c.converged += u64::from(s == Some(crate::run::Status::Converged.name()));
    }
    Ok(RoundData { number, counts, origins, runs: df })
}

/// Replays the merged rounds of `mm`: the state after them, and each round's data. Fails when a
/// round is not what the rounds before it plan (a changed folder or engine).
pub(crate) fn replay(dir: &Path, mm: &MapManifest, sweep: &Sweep) -> Result<(State, Vec<RoundData>)> {
    let grid = map_of(sweep)?.grid();
    let mut state = State::start(&grid);
    let mut rounds = Vec::new();
    for e in mm.rounds.iter().filter(|r| r.status == MERGED) {
        let data = round_data(dir, e.number)?;
        // (Each round as the map's values of its time planned it: an extension keeps its past.)
        let m = mm.settings_for(e.number);
        let want: Vec<(u64, u64)> = if e.number == 0 {
            grid.coarse_points().into_iter().map(|f| (f, 0)).collect()
        } else {
            let next =
                plan::next_round(&grid, &rule(m), &state.cells, &state.counts, m.max_runs.saturating_sub(state.spent));
            let next = next.unwrap_or(Planned { points: Vec::new(), cells: state.cells.clone() });
            state.cells = next.cells;
            next.points
        };
        if want != data.origins {
            return Err(Error::file(
                round_dir(dir, e.number),
                "is not the round its earlier rounds plan (the folder or the engine changed); start the map in a new folder",
            ));
        }
        state.add(&data.counts);
        rounds.push(data);
    }
    Ok((state, rounds))
}
