"""JAX peer of the crossanchor engine: `jax.vmap` over runs of a `jax.jit`-compiled `lax.scan`
over each run's events only (the engine's event skipping), in float64, with the rule of
src/learner.rs (eq. 3-5). The program is compiled ahead of the runs (`lower().compile()`), and
its compile time is reported apart from the runs. `--all-trials` scans every trial instead,
drawing each trial's outcome inside the scan (the weaker peer of issue 18).

    python3 benches/peers/jax_peer.py --table table.csv --truth truth.csv --runs 100 \
        --trials 100000 --eta 0.1 --eta-t 2 --eta-o 2 --sigma 0.5 --seed 1
"""

import time

T_START = time.perf_counter()  # end to end counts from here: the imports below included

import os  # noqa: E402
import sys  # noqa: E402

import numpy as np  # noqa: E402

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp  # noqa: E402
from jax import lax  # noqa: E402

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import common  # noqa: E402

CHUNK = common.RESUM_INTERVAL


def make_step(p, ev_i, ev_j, kernel="gather"):
    """The step of one run, (W, R, C), (event index, live) -> (W, R, C): a dead (padding) step
    changes nothing. `kernel`: "gather" reads and writes column j and row i by index (O(Nt + No)
    a step), "onehot" by one-hot products over the whole matrix (O(Nt No), no scatter)."""
    rule, eta = p["rule"], p["eta"]
    ist = 1.0 / (p["sigma_t"] * p["sigma_t"])
    iso = 1.0 / (p["sigma_o"] * p["sigma_o"])
    ct, co = eta * p["eta_t"], eta * p["eta_o"]
    ev_i, ev_j = jnp.asarray(ev_i), jnp.asarray(ev_j)

    def lines(col, row, rs, cs, i, j):
        wij = col[i]
        if rule == "hebbian":
            delta = eta * (1.0 - wij)
            return col, row, delta
        td = jnp.exp((col - rs) * ist)
        od = jnp.exp((row - cs) * iso)
        delta = eta * (td[i] * od[j] - wij)
        if rule == "self-decay":
            return col * (1.0 - ct * (1.0 - td)), row * (1.0 - co * (1.0 - od)), delta
        return col - p["eta_t"] * (1.0 - td) * delta, row - p["eta_o"] * (1.0 - od) * delta, delta

    def step(state, x):
        w, rs, cs = state
        e, live = x
        i, j = ev_i[e], ev_j[e]
        nt, no = w.shape
        if kernel == "onehot":
            oi = (jnp.arange(nt) == i).astype(w.dtype)
            oj = (jnp.arange(no) == j).astype(w.dtype)
            col, row = w @ oj, oi @ w
        else:
            col, row = w[:, j], w[i, :]
        wij = col[i]
        newcol, newrow, delta = lines(col, row, rs, cs, i, j)
        # Loser changes only: the winner's lane moves by delta, once.
        dc = jnp.where(jnp.arange(nt) == i, 0.0, newcol - col)
        dr = jnp.where(jnp.arange(no) == j, 0.0, newrow - row)
        dc, dr, delta = jnp.where(live, dc, 0.0), jnp.where(live, dr, 0.0), jnp.where(live, delta, 0.0)
        rs = (rs + dc).at[i].add(dr.sum() + delta)
        cs = (cs + dr).at[j].add(dc.sum() + delta)
        if kernel == "onehot":
            w = w + jnp.outer(dc, oj) + jnp.outer(oi, dr) + delta * jnp.outer(oi, oj)
        else:
            w = w.at[:, j].set(jnp.where(live, jnp.where(jnp.arange(nt) == i, wij + delta, newcol), col))
            w = w.at[i, :].set(jnp.where(live, jnp.where(jnp.arange(no) == j, wij + delta, newrow), row))
        return (w, rs, cs), None

    return step


def resum(w):
    return w.sum(axis=1), w.sum(axis=0)


def events_program(p, table, kernel):
    """One run over its padded events (L,) with its count: the final W. Scans chunks of CHUNK
    events and re-sums R and C exactly after each, as the engine does."""
    step = make_step(p, table.ev_i, table.ev_j, kernel)
    nt, no = table.nt, table.no

    def run(events, count):
        chunks = events.reshape(-1, CHUNK)
        t = jnp.arange(events.shape[0]).reshape(-1, CHUNK)

        def chunk(w, xs):
            e, tt = xs
            rs, cs = resum(w)
            (w, _, _), _ = lax.scan(step, (w, rs, cs), (e.astype(jnp.int32), tt < count))
            return w, None

        w, _ = lax.scan(chunk, jnp.zeros((nt, no)), (chunks, t))
        return w

    return jax.jit(jax.vmap(run))


def all_trials_program(p, table, trials, kernel):
    """One run scanning every trial, its outcome drawn inside the scan from the whole table
    (events, touches without occlusion, nothing); only the events update the weights."""
    step = make_step(p, table.ev_i, table.ev_j, kernel)
    nt, no, events = table.nt, table.no, table.events
    cdf = jnp.asarray(table.trial_cdf)
    n_chunks = -(-trials // CHUNK)

    def run(key):
        def chunk(w, xs):
            c, k = xs
            u = jax.random.uniform(k, (CHUNK,), dtype=jnp.float64)
            o = jnp.searchsorted(cdf, u, side="right")
            live = (o < events) & (c * CHUNK + jnp.arange(CHUNK) < trials)
            rs, cs = resum(w)
            (w, _, _), _ = lax.scan(step, (w, rs, cs), (jnp.minimum(o, events - 1).astype(jnp.int32), live))
            return w, live.sum()

        keys = jax.random.split(key, n_chunks)
        w, n = lax.scan(chunk, jnp.zeros((nt, no)), (jnp.arange(n_chunks), keys))
        return w, n.sum()

    return jax.jit(jax.vmap(run))


def main():
    ap = common.parser(__doc__.splitlines()[0])
    ap.add_argument("--all-trials", action="store_true", help="scan every trial, not only the events")
    ap.add_argument("--kernel", choices=["gather", "onehot"], default="gather")
    args = ap.parse_args()
    p = common.params(args)
    table = common.Table(args.table)
    truth = common.load_truth(args.truth, table.nt, table.no)
    versions = {"jax": jax.__version__, "jaxlib": jax.lib.__version__ if hasattr(jax.lib, "__version__") else ""}
    try:
        import jaxlib

        versions["jaxlib"] = jaxlib.__version__
    except (ImportError, AttributeError):
        pass
    extra = {"kernel": args.kernel, "device": str(jax.devices()[0]),
             "end_to_end_from": "first line of the script (imports and compile included, interpreter start not)"}
    if args.all_trials:
        prog = all_trials_program(p, table, args.trials, args.kernel)
        keys = jax.random.split(jax.random.key(args.seed), args.runs)
        t0 = time.perf_counter()
        compiled = prog.lower(keys).compile()
        t1 = time.perf_counter()
        w, counts = compiled(keys)
        w = np.asarray(jax.block_until_ready(w))
        counts = np.asarray(counts)
        t2 = time.perf_counter()
        peer, runs_only, compile_s = "jax-all-trials", t2 - t1, t1 - t0
        extra["seconds_learning"] = t2 - t1
    else:
        ts = time.perf_counter()
        events, counts = common.sample_events(table, args.trials, args.runs, args.seed)
        length = max(CHUNK, -(-events.shape[1] // CHUNK) * CHUNK)
        padded = np.zeros((args.runs, length), dtype=np.int16)
        padded[:, : events.shape[1]] = events
        t_sampled = time.perf_counter()
        prog = events_program(p, table, args.kernel)
        t0 = time.perf_counter()
        compiled = prog.lower(
            jax.ShapeDtypeStruct(padded.shape, jnp.int16), jax.ShapeDtypeStruct(counts.shape, jnp.int64)
        ).compile()
        t1 = time.perf_counter()
        w = np.asarray(jax.block_until_ready(compiled(jnp.asarray(padded), jnp.asarray(counts))))
        t2 = time.perf_counter()
        peer, compile_s = "jax-events", t1 - t0
        runs_only = (t_sampled - ts) + (t2 - t1)
        extra.update(seconds_sampling=t_sampled - ts, seconds_learning=t2 - t1, padded_events=length)
    errors = common.matching_errors(w, truth)
    common.report(peer, args, T_START, counts, errors, runs_only, compile_s, versions, **extra)


if __name__ == "__main__":
    main()
