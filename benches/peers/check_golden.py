"""Checks that the peers implement the engine's rule: applies the golden trace's 60 events
(tests/data/rule-trace.csv, the repo's copy of the golden trace, N_t = 4, N_o = 3, eta = 0.1, eta_t = 0.5, eta_o = 0.25,
sigma_t = 0.7, sigma_o = 1.3, zero initial weights) with the step of each peer, and asserts
that the weights after every step match the trace to 1e-9, under each rule it holds.

    python3 benches/peers/check_golden.py [--trace rule-trace.csv] [--peer numpy|jax|all]
"""

import argparse
import csv
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import common  # noqa: E402

NT, NO = 4, 3
PARAMS = dict(eta=0.1, eta_t=0.5, eta_o=0.25, sigma_t=0.7, sigma_o=1.3)
TOL = 1e-9
DEFAULT_TRACE = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "tests", "data", "rule-trace.csv")


def read_trace(path):
    """{rule: (events (n, 2), weights after each step (n, NT, NO))}."""
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    out = {}
    for rule in dict.fromkeys(r["rule"] for r in rows):
        rs = sorted((r for r in rows if r["rule"] == rule), key=lambda r: int(r["step"]))
        ev = np.array([[int(r["i"]), int(r["j"])] for r in rs])
        w = np.array([[[float(r[f"w_{a}_{b}"]) for b in range(NO)] for a in range(NT)] for r in rs])
        out[rule] = (ev, w)
    return out


def lanes_of(rule, ev, lines):
    return common.Lanes.for_rule(NT, NO, ev[:, 0], ev[:, 1], dict(PARAMS, rule=rule), lines)


def numpy_trace(rule, ev, lines):
    """The weights after each event, stepped by the NumPy peer (a batch of one run)."""
    import numpy_peer

    lanes = lanes_of(rule, ev, lines)
    b = numpy_peer.Batch(1, lanes, dict(PARAMS, rule=rule))
    ws = []
    for e in range(len(ev)):
        b.step(np.array([e]))
        ws.append(b.weights()[0].copy())
    return np.array(ws)


def jax_trace(rule, ev, lines):
    """The weights after each event, stepped by the JAX peer's step in a jit-compiled scan."""
    import jax

    jax.config.update("jax_enable_x64", True)
    import jax.numpy as jnp
    from jax import lax

    import jax_peer

    p = dict(PARAMS, rule=rule)
    step = jax_peer.make_step(p, common.Windows.for_rule(NT, NO, ev[:, 0], ev[:, 1], p, lines))

    def body(state, x):
        state, _ = step(state, x)
        return state, state[0]

    @jax.jit
    def run(e, live):
        init = (jnp.zeros((NT, NO)), jnp.zeros(NT), jnp.zeros(NO))
        return lax.scan(body, init, (e, live))[1]

    return np.asarray(run(jnp.arange(len(ev), dtype=jnp.int32), jnp.ones(len(ev), dtype=bool)))


class _Table:
    """A banded table-like network for the batch check: column j holds events at rows j and
    j + 1, so that the support lines leave lanes out and the windows start past 0."""

    nt, no = NT, NO
    ev_i = np.array([0, 1, 1, 2, 2, 3])
    ev_j = np.array([0, 0, 1, 1, 2, 2])
    events = 6


def batch_check(peers):
    """The batched programs (runs of different lengths, padded and masked, sums re-summed every
    common.RESUM_INTERVAL steps) give each run the weights of its events applied one by one.
    Returns {peer: max |difference|}."""
    rng = np.random.default_rng(7)
    counts = np.array([0, 1, 700, 1024, 1500, 2600])
    events = np.zeros((len(counts), counts.max()), dtype=np.int16)
    for r, n in enumerate(counts):
        events[r, :n] = rng.integers(0, _Table.events, n)
    p = dict(PARAMS, rule="self-decay")
    want = []
    for r, n in enumerate(counts):
        ev = np.stack([_Table.ev_i[events[r, :n]], _Table.ev_j[events[r, :n]]], axis=1)
        want.append(numpy_trace("self-decay", ev, "full")[-1] if n else np.zeros((NT, NO)))
    want = np.array(want)
    out = {}
    for lines in ("support", "full"):
        lanes = common.Lanes.for_rule(NT, NO, _Table.ev_i, _Table.ev_j, p, lines)
        if "numpy" in peers:
            import numpy_peer

            out[f"numpy-{lines}"] = float(np.abs(numpy_peer.learn(lanes, events, counts, p) - want).max())
            # The all-trials program's steps: any subset of the runs (here, unsorted), by index.
            b = numpy_peer.Batch(len(counts), lanes, p)
            for t in range(counts.max()):
                act = np.flatnonzero(counts > t)[::-1]
                b.step(events[act, t], act)
                if (t + 1) % common.RESUM_INTERVAL == 0:
                    b.resum()
            out[f"numpy-{lines}-by-index"] = float(np.abs(b.weights() - want).max())
        if "jax" in peers:
            import jax
            import jax.numpy as jnp

            jax.config.update("jax_enable_x64", True)
            import jax_peer

            win = common.Windows.for_rule(NT, NO, _Table.ev_i, _Table.ev_j, p, lines)
            # Chunks of the engine's 1,024 steps, and the shorter ones jax_peer takes.
            for chunk, length in [(jax_peer.CHUNK, 3 * jax_peer.CHUNK), jax_peer.chunking(events.shape[1])]:
                padded = np.zeros((len(counts), length), dtype=np.int16)
                padded[:, : events.shape[1]] = events
                w = jax_peer.events_program(p, win, chunk)(jnp.asarray(padded), jnp.asarray(counts))
                out[f"jax-{lines}-chunk{chunk}"] = float(np.abs(np.asarray(w) - want).max())
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trace", default=DEFAULT_TRACE)
    ap.add_argument("--peer", choices=["numpy", "jax", "all"], default="all")
    args = ap.parse_args()
    trace = read_trace(args.trace)
    if "self-decay" not in trace:
        raise SystemExit(f"{args.trace}: no self-decay rows")
    failed = []
    for rule, (ev, want) in trace.items():
        if rule not in common.RULES:
            raise SystemExit(f"{args.trace}: unknown rule {rule!r}")
        got = {}
        for lines in ("support", "full"):
            if args.peer in ("numpy", "all"):
                got[f"numpy-{lines}"] = numpy_trace(rule, ev, lines)
            if args.peer in ("jax", "all"):
                got[f"jax-{lines}"] = jax_trace(rule, ev, lines)
        for peer, w in got.items():
            err = np.abs(w - want)
            worst = float(err.max())
            step = int(err.reshape(len(ev), -1).max(axis=1).argmax()) + 1
            ok = worst <= TOL
            print(
                f"{rule:13s} {peer:12s} {len(ev)} steps  max |w - trace| = {worst:.3e} (step {step})  "
                f"{'ok' if ok else 'FAIL'}"
            )
            if not ok:
                failed.append((rule, peer))
    peers = ["numpy", "jax"] if args.peer == "all" else [args.peer]
    for peer, worst in batch_check(peers).items():
        ok = worst <= TOL
        print(
            f"batch: runs of 0 to 2,600 events, padded  {peer:17s} max |w - one by one| = {worst:.3e}  "
            f"{'ok' if ok else 'FAIL'}"
        )
        if not ok:
            failed.append(("self-decay", peer))
    if failed:
        raise SystemExit(f"golden trace mismatch beyond {TOL}: {failed}")
    print(f"all peers match {args.trace} to {TOL}")


if __name__ == "__main__":
    main()
