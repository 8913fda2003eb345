//! `bench --peers`: the Python peers of benches/peers (NumPy vectorised over runs, JAX scanning
//! only the events, JAX scanning every trial) side by side with the engine in the same run, at
//! 100 and 2,000 runs of paper-2d, through benches/peers/compare.py; skipped, in one line, when
//! python3 with numpy, jax and pyarrow is missing.

use super::record::read_field as field;
use crate::error::{Error, Result};
use std::fmt::Write as _;
use std::path::PathBuf;

/// The folder of the peers' scripts: `$CROSSANCHOR_PEERS`, else the source tree's.
pub(crate) fn peers_dir() -> PathBuf {
    std::env::var_os("CROSSANCHOR_PEERS")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/benches/peers")))
}

/// Why the peers cannot run here, if they cannot.
pub fn unavailable() -> Option<String> {
    if !peers_dir().join("compare.py").exists() {
        return Some(format!("{} holds no compare.py (set CROSSANCHOR_PEERS)", peers_dir().display()));
    }
    let ok = std::process::Command::new("python3")
        .args(["-c", "import numpy, jax, pyarrow"])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .status()
        .is_ok_and(|s| s.success());
    (!ok).then(|| "python3 with numpy, jax and pyarrow is not available (pip install numpy jax pyarrow)".into())
}

/// One side of a comparison: compare.py's JSON line.
#[derive(Debug, Clone)]
pub struct Side {
    pub peer: String,
    pub mean: f64,
    pub se: f64,
    pub z: f64,
    pub(crate) wall: f64,
    pub(crate) runs_only: f64,
}

/// Runs compare.py on paper-2d with `runs` runs (and `trials` trials where given) against
/// `peers`; returns the engine's side first, then the peers'. Fails when a peer is more than 4
/// combined standard errors off the engine's mean (compare.py's check).
pub(crate) fn compare(runs: u64, trials: Option<u64>, peers: &str) -> Result<Vec<Side>> {
    let exe = std::env::current_exe().map_err(|e| Error::file("crossanchor", e))?;
    compare_with(&exe, runs, trials, peers)
}

/// [`compare`] with the engine binary `exe`.
pub fn compare_with(exe: &std::path::Path, runs: u64, trials: Option<u64>, peers: &str) -> Result<Vec<Side>> {
    let tmp = std::env::temp_dir().join(format!("crossanchor-peers-{}-{runs}-{peers}", std::process::id()));
    let _ = std::fs::remove_dir_all(&tmp);
    std::fs::create_dir_all(&tmp).map_err(|e| Error::file(&tmp, e))?;
    let spec = tmp.join("paper-2d.toml");
    let text = crate::sweeps::SWEEPS.iter().find(|s| s.0 == "paper-2d").expect("shipped sweep").1;
    std::fs::write(&spec, text).map_err(|e| Error::file(&spec, e))?;
    let out = tmp.join("cmp");
    let mut cmd = std::process::Command::new("python3");
    cmd.arg(peers_dir().join("compare.py")).arg("--engine").arg(exe).arg("--spec").arg(&spec);
    cmd.args(["--runs", &runs.to_string(), "--peers", peers]).arg("--out").arg(&out);
    if let Some(t) = trials {
        cmd.args(["--trials", &t.to_string()]);
    }
    let res = cmd.output().map_err(|e| Error::file("python3", e));
    let lines = std::fs::read_to_string(out.join("compare.jsonl")).unwrap_or_default();
    let _ = std::fs::remove_dir_all(&tmp);
    let res = res?;
    if !res.status.success() {
        let err = String::from_utf8_lossy(&res.stderr);
        let last = err.trim().lines().last().unwrap_or("").to_string();
        return Err(Error::file(peers_dir().join("compare.py"), format!("failed at {runs} runs: {last}")));
    }
    let num = |l: &str, n: &str| field(l, n).and_then(|v| v.parse::<f64>().ok()).unwrap_or(f64::NAN);
    Ok(lines
        .lines()
        .filter_map(|l| {
            let peer = field(l, "peer")?;
            let wall = if peer == "engine" { num(l, "seconds_end_to_end") } else { num(l, "seconds_wall") };
            let z = if peer == "engine" { 0.0 } else { num(l, "z_vs_engine") };
            let (mean, se, runs_only) =
                (num(l, "final_errors_mean"), num(l, "final_errors_se"), num(l, "seconds_runs_only"));
            Some(Side { peer, mean, se, z, wall, runs_only })
        })
        .collect())
}

/// The `--peers` section of `bench`: a table a run count, the ratios peer : engine.
pub(crate) fn section() -> Result<String> {
    if let Some(why) = unavailable() {
        return Ok(format!("Peers: skipped: {why}.\n\n"));
    }
    let mut s = String::from(
        "Peers (benches/peers, through compare.py; paper-2d: arm2d 25 x 25, 100,000 trials; end to end: each side's whole process, the engine's with its table cache; runs only: drawing the events and learning, no imports, compile or table):\n\n",
    );
    for (runs, peers) in [(100, "numpy,numpy-all-trials,jax,jax-all-trials"), (2000, "numpy,jax")] {
        let sides = compare(runs, None, peers)?;
        let Some(engine) = sides.first().cloned() else { continue };
        let _ = writeln!(
            s,
            "| {runs} runs | final errors (mean ± se) | z | end to end s | runs only s | peer : engine, end to end | peer : engine, runs only |\n|---|---|---:|---:|---:|---:|---:|"
        );
        for x in &sides {
            let ratio = |a: f64, b: f64| if x.peer == "engine" { "-".to_string() } else { format!("{:.1}x", a / b) };
            let _ = writeln!(
                s,
                "| {} | {:.3} ± {:.3} | {:+.2} | {:.3} | {:.3} | {} | {} |",
                x.peer,
                x.mean,
                x.se,
                x.z,
                x.wall,
                x.runs_only,
                ratio(x.wall, engine.wall),
                ratio(x.runs_only, engine.runs_only)
            );
        }
        let _ = writeln!(
            s,
            "\nengine at {runs} runs: end to end {:.3} s = {:.2}x its runs-only time {:.3} s.\n",
            engine.wall,
            engine.wall / engine.runs_only,
            engine.runs_only
        );
    }
    Ok(s)
}
