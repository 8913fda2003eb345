"""Checks that the peers implement the engine's rule: applies the golden trace's 60 events
(/work/shared/golden/rule-trace.csv, N_t = 4, N_o = 3, eta = 0.1, eta_t = 0.5, eta_o = 0.25,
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
DEFAULT_TRACE = "/work/shared/golden/rule-trace.csv"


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


def numpy_trace(rule, ev):
    import numpy_peer

    b = numpy_peer.Batch(1, NT, NO, dict(PARAMS, rule=rule))
    ws = []
    for i, j in ev:
        b.step(np.array([i]), np.array([j]))
        ws.append(b.w[0].copy())
    return np.array(ws)


def jax_trace(rule, ev):
    import jax

    jax.config.update("jax_enable_x64", True)
    import jax.numpy as jnp
    from jax import lax

    import jax_peer

    out = {}
    for kernel in ("gather", "onehot"):
        step = jax_peer.make_step(dict(PARAMS, rule=rule), ev[:, 0], ev[:, 1], kernel)

        def body(state, x):
            state, _ = step(state, x)
            return state, state[0]

        @jax.jit
        def run(e, live):
            init = (jnp.zeros((NT, NO)), jnp.zeros(NT), jnp.zeros(NO))
            return lax.scan(body, init, (e, live))[1]

        out[kernel] = np.asarray(run(jnp.arange(len(ev), dtype=jnp.int32), jnp.ones(len(ev), dtype=bool)))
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
        if args.peer in ("numpy", "all"):
            got["numpy"] = numpy_trace(rule, ev)
        if args.peer in ("jax", "all"):
            got.update({f"jax-{k}": v for k, v in jax_trace(rule, ev).items()})
        for peer, w in got.items():
            err = np.abs(w - want)
            worst = float(err.max())
            step = int(err.reshape(len(ev), -1).max(axis=1).argmax()) + 1
            ok = worst <= TOL
            print(f"{rule:13s} {peer:11s} {len(ev)} steps  max |w - trace| = {worst:.3e} (step {step})  "
                  f"{'ok' if ok else 'FAIL'}")
            if not ok:
                failed.append((rule, peer))
    if failed:
        raise SystemExit(f"golden trace mismatch beyond {TOL}: {failed}")
    print(f"all peers match {args.trace} to {TOL}")


if __name__ == "__main__":
    main()
