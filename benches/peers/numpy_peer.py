"""NumPy peer of the crossanchor engine: the cross-anchoring rule (src/learner.rs, eq. 3-5)
vectorised over a batch of runs. The weights are one R x Nt x No array and each step updates
row i and column j of every run at once; the runs are sorted by their event count, so the runs
still learning at step t are a prefix of the batch and no step is masked. `--all-trials` steps
trial by trial instead, as the plain vectorised program does: every trial draws every run's
outcome from the whole table, and the runs with an event in it step together.

    python3 benches/peers/numpy_peer.py --table table.csv --truth truth.csv --runs 100 \
        --trials 100000 --eta 0.1 --eta-t 2 --eta-o 2 --sigma 0.5 --seed 1 [--all-trials]
"""

import time

T_START = time.perf_counter()  # end to end counts from here: the imports below included

import os  # noqa: E402
import sys  # noqa: E402

import numpy as np  # noqa: E402

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import common  # noqa: E402


class Batch:
    """The state of R runs: weights W (R, Nt No + 1: row-major, then the sink of
    common.Lanes) and sums S (R, Nt + No + 1: row sums, column sums, sink)."""

    def __init__(self, runs, lanes, p):
        self.lanes, self.p = lanes, p
        nt, no = lanes.nt, lanes.no
        self.w = np.zeros((runs, nt * no + 1))
        self.s = np.zeros((runs, nt + no + 1))
        self.wbase = (np.arange(runs) * self.w.shape[1])[:, None]
        self.sbase = (np.arange(runs) * self.s.shape[1])[:, None]
        self.ar = np.arange(runs)

    def weights(self):
        """W as (R, Nt, No)."""
        return self.w[:, :-1].reshape(-1, self.lanes.nt, self.lanes.no)

    def resum(self):
        w = self.weights()
        nt = self.lanes.nt
        self.s[:, :nt] = w.sum(axis=2)
        self.s[:, nt : nt + self.lanes.no] = w.sum(axis=1)

    def step(self, e, runs=None):
        """One step of the runs 0..m (m = len(e)), or of the runs `runs` where given, the k-th
        at event e[k] (an index into the lanes' events). Every quantity comes from W as it
        stands at the start of the step."""
        m, ln, rule, eta = len(e), self.lanes, self.p["rule"], self.p["eta"]
        ar = self.ar[:m]
        rows = ar if runs is None else runs
        wf, sf = self.w.reshape(-1), self.s.reshape(-1)
        wi = ln.widx[e] + self.wbase[rows]  # (m, K) lanes of column j, then of row i
        si = ln.sidx[e] + self.sbase[rows]
        pi, pj = ln.pos_i[e], ln.pos_j[e]
        x = wf[wi]
        wij = x[ar, pi]
        if rule == "hebbian":
            delta = eta * (1.0 - wij)
            new = x.copy()
        else:
            # Anchoring rates (eq. 4): td_k = exp(-(R_k - W[k,j]) / sigma_t^2) on the column's
            # lanes, od_l = exp(-(C_l - W[i,l]) / sigma_o^2) on the row's; the winner's own from
            # the same formula.
            d = np.exp((x - sf[si]) * ln.scale)
            delta = eta * (d[ar, pi] * d[ar, pj] - wij)
            if rule == "self-decay":
                new = x * (1.0 - ln.coef * (1.0 - d))
            else:  # winner-delta: the literal eq. 5 with the winner's delta
                new = x - ln.coef * (1.0 - d) * delta[:, None]
        dx = new - x
        dx[ar, pi] = 0.0
        dx[ar, pj] = 0.0
        neww = wij + delta
        new[ar, pi] = neww
        new[ar, pj] = neww
        wf[wi] = new
        # The sums: each loser's change to its own line's sum, and the winner's row and column
        # by their other losers' changes and delta.
        sf[si] += dx
        base = self.sbase[rows, 0]
        sf[base + ln.ev_i[e]] += dx[:, ln.kc :].sum(axis=1) + delta
        sf[base + ln.nt + ln.ev_j[e]] += dx[:, : ln.kc].sum(axis=1) + delta


def learn(lanes, events, counts, p):
    """Final weights (R, Nt, No) of runs with these events (see common.sample_events)."""
    runs = len(counts)
    order = np.argsort(-counts, kind="stable")
    sorted_counts = counts[order]
    ev_t = np.ascontiguousarray(events[order].T)  # (L, R): step t of every run, contiguous
    # Runs still learning at step t: those with count > t, a prefix of the sorted batch.
    active = np.searchsorted(-sorted_counts, -np.arange(ev_t.shape[0]), side="left")
    b = Batch(runs, lanes, p)
    for t in range(ev_t.shape[0]):
        b.step(ev_t[t, : active[t]])
        if (t + 1) % common.RESUM_INTERVAL == 0:
            b.resum()
    w = np.empty((runs, lanes.nt, lanes.no))
    w[order] = b.weights()
    return w


def learn_all_trials(lanes, table, trials, runs, seed, p):
    """Final weights (R, Nt, No) and event counts (R,) of runs that step trial by trial: each
    trial's outcome of every run drawn from the whole table (events, touches without
    occlusion, nothing), a block of trials at a time; the runs with an event step together.
    The sums are re-summed every RESUM_INTERVAL trials, as the JAX all-trials peer does."""
    rng = common.run_seed(seed, runs)
    b = Batch(runs, lanes, p)
    counts = np.zeros(runs, dtype=np.int64)
    for start in range(0, trials, common.RESUM_INTERVAL):
        n = min(common.RESUM_INTERVAL, trials - start)
        outcomes = np.searchsorted(table.trial_cdf, rng.random((n, runs)), side="right")
        has = outcomes < table.events
        counts += has.sum(axis=0)
        for t in range(n):
            act = np.flatnonzero(has[t])
            if act.size:
                b.step(outcomes[t, act], act)
        b.resum()
    return b.weights().copy(), counts


def main():
    ap = common.parser(__doc__.splitlines()[0])
    ap.add_argument("--all-trials", action="store_true", help="step trial by trial, not only the events")
    args = ap.parse_args()
    p = common.params(args)
    table = common.Table(args.table)
    truth = common.load_truth(args.truth, table.nt, table.no)
    t0 = time.perf_counter()
    lanes = common.Lanes.for_rule(table.nt, table.no, table.ev_i, table.ev_j, p, args.lines)
    if args.all_trials:
        w, counts = learn_all_trials(lanes, table, args.trials, args.runs, args.seed, p)
        sampling = 0.0  # the draws are inside the trial loop
    else:
        ts = time.perf_counter()
        events, counts = common.sample_events(table, args.trials, args.runs, args.seed)
        sampling = time.perf_counter() - ts
        w = learn(lanes, events, counts, p)
    t2 = time.perf_counter()
    errors = common.matching_errors(w, truth)
    common.report(
        "numpy-all-trials" if args.all_trials else "numpy",
        args,
        T_START,
        counts,
        errors,
        seconds_runs_only=t2 - t0,
        seconds_compile=0.0,
        versions={},
        lines="support" if lanes.support else "full",
        lanes=lanes.width,
        seconds_sampling=sampling,
        seconds_learning=t2 - t0 - sampling,
        end_to_end_from="first line of the script (imports included, interpreter start not)",
    )


if __name__ == "__main__":
    main()
