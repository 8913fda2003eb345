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


def _devices(argv):
    """The --devices N of the command line, read before jax is imported (XLA takes its host
    device count from XLA_FLAGS at import)."""
    for k, a in enumerate(argv):
        if a == "--devices" and k + 1 < len(argv):
            return argv[k + 1]
        if a.startswith("--devices="):
            return a.split("=", 1)[1]
    return "1"


if _devices(sys.argv) != "1":
    os.environ["XLA_FLAGS"] = (
        os.environ.get("XLA_FLAGS", "") + f" --xla_force_host_platform_device_count={_devices(sys.argv)}"
    )
import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp  # noqa: E402
from jax import lax  # noqa: E402

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import common  # noqa: E402

CHUNK = common.RESUM_INTERVAL


def make_step(p, win):
    """The step of one run, (W, R, C), (event index, live) -> (W, R, C), on the windows of
    common.Windows: it slices the event's window of column j and of row i (and of their sums),
    and writes them back, O(kc + kr) a step; a dead (padding) step changes nothing."""
    rule, eta = p["rule"], p["eta"]
    ist = 1.0 / (p["sigma_t"] * p["sigma_t"])
    iso = 1.0 / (p["sigma_o"] * p["sigma_o"])
    if rule == "winner-delta":
        ct, co = p["eta_t"], p["eta_o"]
    else:
        ct, co = eta * p["eta_t"], eta * p["eta_o"]
    ev_i, ev_j = jnp.asarray(win.ev_i), jnp.asarray(win.ev_j)
    col_start, row_start = jnp.asarray(win.col_start), jnp.asarray(win.row_start)
    kc, kr = win.kc, win.kr
    lane_c, lane_r = jnp.arange(kc), jnp.arange(kr)

    def step(state, x):
        w, rs, cs = state
        e, live = x
        i, j = ev_i[e], ev_j[e]
        c0, r0 = col_start[j], row_start[i]
        col = lax.dynamic_slice(w, (c0, j), (kc, 1))[:, 0]  # W[c0 .. c0 + kc, j]
        row = lax.dynamic_slice(w, (i, r0), (1, kr))[0]  # W[i, r0 .. r0 + kr]
        rsw = lax.dynamic_slice(rs, (c0,), (kc,))
        csw = lax.dynamic_slice(cs, (r0,), (kr,))
        pi, pj = i - c0, j - r0
        wij = col[pi]
        if rule == "hebbian":
            delta = eta * (1.0 - wij)
            newcol, newrow = col, row
        else:
            # Anchoring rates (eq. 4): td_k = exp(-(R_k - W[k,j]) / sigma_t^2) on the column,
            # od_l = exp(-(C_l - W[i,l]) / sigma_o^2) on the row; the winner's own from the same.
            td = jnp.exp((col - rsw) * ist)
            od = jnp.exp((row - csw) * iso)
            delta = eta * (td[pi] * od[pj] - wij)
            if rule == "self-decay":
                newcol, newrow = col * (1.0 - ct * (1.0 - td)), row * (1.0 - co * (1.0 - od))
            else:  # winner-delta: the literal eq. 5 with the winner's delta
                newcol, newrow = col - ct * (1.0 - td) * delta, row - co * (1.0 - od) * delta
        wc, wr = lane_c == pi, lane_r == pj
        # Loser changes only: the winner's lane moves by delta, once.
        dc = jnp.where(wc | ~live, 0.0, newcol - col)
        dr = jnp.where(wr | ~live, 0.0, newrow - row)
        delta = jnp.where(live, delta, 0.0)
        newcol = jnp.where(live, jnp.where(wc, wij + delta, newcol), col)
        newrow = jnp.where(live, jnp.where(wr, wij + delta, newrow), row)
        w = lax.dynamic_update_slice(w, newcol[:, None], (c0, j))
        w = lax.dynamic_update_slice(w, newrow[None, :], (i, r0))
        rs = lax.dynamic_update_slice(rs, rsw + dc, (c0,)).at[i].add(dr.sum() + delta)
        cs = lax.dynamic_update_slice(cs, csw + dr, (r0,)).at[j].add(dc.sum() + delta)
        return (w, rs, cs), None

    return step


def chunking(longest):
    """(chunk, padded length) for runs of at most `longest` events: the fewest chunks of at most
    CHUNK events, of one length (a multiple of 8) that wastes least padding. The sums are
    re-summed before each chunk: as often as the engine's every CHUNK steps, or more often,
    which only makes them more exact."""
    n = max(1, -(-longest // CHUNK))
    chunk = -(-max(1, -(-longest // n)) // 8) * 8
    return chunk, n * chunk


def events_program(p, win, chunk=CHUNK):
    """Runs (R, L) of padded events with their counts (R,) -> final W (R, Nt, No): `vmap` over
    runs of a scan over chunks of `chunk` events (L a multiple of it), each a scan over its
    events, with R and C re-summed exactly before each chunk."""
    step = make_step(p, win)

    def run(events, count):
        chunks = events.reshape(-1, chunk)
        t = jnp.arange(events.shape[0]).reshape(-1, chunk)

        def part(w, xs):
            e, tt = xs
            (w, _, _), _ = lax.scan(step, (w, w.sum(axis=1), w.sum(axis=0)), (e.astype(jnp.int32), tt < count))
            return w, None

        w, _ = lax.scan(part, jnp.zeros((win.nt, win.no)), (chunks, t))
        return w

    return jax.jit(jax.vmap(run))


def all_trials_program(p, table, win, trials):
    """Runs (R keys) -> (final W (R, Nt, No), events (R,)): every trial scanned, its outcome
    drawn inside the scan from the whole table (events, touches without occlusion, nothing);
    only the events update the weights."""
    step = make_step(p, win)
    events = table.events
    cdf = jnp.asarray(table.trial_cdf)
    n_chunks = -(-trials // CHUNK)

    def run(key):
        def chunk(w, xs):
            c, k = xs
            u = jax.random.uniform(k, (CHUNK,), dtype=jnp.float64)
            o = jnp.searchsorted(cdf, u, side="right")
            live = (o < events) & (c * CHUNK + jnp.arange(CHUNK) < trials)
            xs = (jnp.minimum(o, events - 1).astype(jnp.int32), live)
            (w, _, _), _ = lax.scan(step, (w, w.sum(axis=1), w.sum(axis=0)), xs)
            return w, live.sum()

        keys = jax.random.split(key, n_chunks)
        w, n = lax.scan(chunk, jnp.zeros((win.nt, win.no)), (jnp.arange(n_chunks), keys))
        return w, n.sum()

    return jax.jit(jax.vmap(run))


def main():
    ap = common.parser(__doc__.splitlines()[0])
    ap.add_argument("--all-trials", action="store_true", help="scan every trial, not only the events")
    ap.add_argument(
        "--devices",
        type=int,
        default=1,
        help="split the runs over this many XLA host devices (one thread each; default 1)",
    )
    args = ap.parse_args()
    if args.devices < 1 or args.devices > len(jax.devices()):
        raise SystemExit(f"--devices must be between 1 and {len(jax.devices())} (got {args.devices})")
    # The runs, padded to whole devices (the extra runs have no events and are dropped), and
    # where each array lives: split along the runs over the devices.
    runs = -(-args.runs // args.devices) * args.devices
    mesh = jax.sharding.Mesh(np.array(jax.devices()[: args.devices]), ("runs",))
    split = jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec("runs"))

    def spec(shape, dtype):
        return jax.ShapeDtypeStruct(shape, dtype, sharding=split)

    p = common.params(args)
    table = common.Table(args.table)
    truth = common.load_truth(args.truth, table.nt, table.no)
    win = common.Windows.for_rule(table.nt, table.no, table.ev_i, table.ev_j, p, args.lines)
    import jaxlib

    versions = {"jax": jax.__version__, "jaxlib": jaxlib.__version__}
    extra = {
        "lines": "support" if win.support else "full",
        "lanes": win.width,
        "devices": args.devices,
        "end_to_end_from": "first line of the script (imports and compile included, interpreter start not)",
    }
    if args.all_trials:
        prog = all_trials_program(p, table, win, args.trials)
        keys = jax.device_put(jax.random.split(jax.random.key(args.seed), runs), split)
        t0 = time.perf_counter()
        compiled = prog.lower(keys).compile()
        t1 = time.perf_counter()
        w, counts = compiled(keys)
        w = np.asarray(jax.block_until_ready(w))[: args.runs]
        counts = np.asarray(counts)[: args.runs]
        t2 = time.perf_counter()
        peer, runs_only, compile_s = "jax-all-trials", t2 - t1, t1 - t0
        extra["seconds_learning"] = t2 - t1
    else:
        ts = time.perf_counter()
        events, counts = common.sample_events(table, args.trials, args.runs, args.seed)
        chunk, length = chunking(events.shape[1])
        padded = np.zeros((runs, length), dtype=events.dtype)
        padded[: args.runs, : events.shape[1]] = events
        padded_counts = np.zeros(runs, dtype=np.int64)
        padded_counts[: args.runs] = counts
        t_sampled = time.perf_counter()
        prog = events_program(p, win, chunk)
        t0 = time.perf_counter()
        compiled = prog.lower(spec(padded.shape, padded.dtype), spec(padded_counts.shape, np.int64)).compile()
        t1 = time.perf_counter()
        inputs = jax.device_put(padded, split), jax.device_put(padded_counts, split)
        w = np.asarray(jax.block_until_ready(compiled(*inputs)))[: args.runs]
        t2 = time.perf_counter()
        peer, compile_s = "jax-events", t1 - t0
        runs_only = (t_sampled - ts) + (t2 - t1)
        extra.update(seconds_sampling=t_sampled - ts, seconds_learning=t2 - t1, padded_events=length, chunk=chunk)
    errors = common.matching_errors(w, truth)
    common.report(peer, args, T_START, counts, errors, runs_only, compile_s, versions, **extra)


if __name__ == "__main__":
    main()
