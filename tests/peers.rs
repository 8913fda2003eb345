//! The Python peers of benches/peers learn what the engine learns: compare.py runs paper-2d
//! (shortened to 20,000 trials, where the final error is mid-way and so a sharp test) on the
//! engine and on the NumPy (events only and trial by trial) and JAX events-only peers, and fails when a peer's mean final error
//! is more than 4 combined standard errors from the engine's. Skipped, with the reason printed,
//! where python3 with numpy, jax and pyarrow is missing (CI need not install them).

use crossanchor::commands::bench::peers;

#[test]
fn the_peers_agree_with_the_engine_statistically() {
    if let Some(why) = peers::unavailable() {
        eprintln!("skipped: {why}");
        return;
    }
    // compare.py runs the binary under test.
    let sides = peers::compare_with(
        env!("CARGO_BIN_EXE_crossanchor").as_ref(),
        200,
        Some(20_000),
        "numpy,numpy-all-trials,jax",
    )
    .unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(
        sides.iter().map(|s| s.peer.as_str()).collect::<Vec<_>>(),
        ["engine", "numpy", "numpy-all-trials", "jax-events"]
    );
    let engine = &sides[0];
    assert!(engine.mean > 1.0 && engine.se > 0.0, "at 20,000 trials the runs are mid-way: {engine:?}");
    for s in &sides[1..] {
        assert!(s.z.abs() <= 4.0, "{} is off the engine: {s:?} against {engine:?}", s.peer);
    }
}
