"""NumPy peer of the crossanchor engine: the cross-anchoring rule (src/learner.rs, eq. 3-5)
vectorised over a batch of runs. The weights are one R x Nt x No array and each step updates
row i and column j of every run at once; the runs are sorted by their event count, so the runs
still learning at step t are a prefix of the batch and no step is masked.

    python3 benches/peers/numpy_peer.py --table table.csv --truth truth.csv --runs 100 \
        --trials 100000 --eta 0.1 --eta-t 2 --eta-o 2 --sigma 0.5 --seed 1
"""

import time

T_START = time.perf_counter()  # end to end counts from here: the imports below included

import os  # noqa: E402
import sys  # noqa: E402

import numpy as np  # noqa: E402

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import common  # noqa: E402


class Batch:
    """The state of R runs: weights W (R, Nt, No) and their row and column sums."""

    def __init__(self, runs, nt, no, p):
        self.w = np.zeros((runs, nt, no))
        self.rs = np.zeros((runs, nt))
        self.cs = np.zeros((runs, no))
        self.p = p
        self.ist = 1.0 / (p["sigma_t"] * p["sigma_t"])
        self.iso = 1.0 / (p["sigma_o"] * p["sigma_o"])
        self.ct = p["eta"] * p["eta_t"]
        self.co = p["eta"] * p["eta_o"]
        self.ar = np.arange(runs)

    def resum(self):
        self.rs = self.w.sum(axis=2)
        self.cs = self.w.sum(axis=1)

    def step(self, ii, jj):
        """One step of the runs 0..m (m = len(ii)), run r at the event (ii[r], jj[r]). Every
        quantity comes from W as it stands at the start of the step."""
        m = len(ii)
        ar = self.ar[:m]
        w, rs, cs = self.w[:m], self.rs[:m], self.cs[:m]
        col = w[ar, :, jj]  # (m, Nt): column j of each run
        row = w[ar, ii, :]  # (m, No): row i of each run
        wij = col[ar, ii]
        rule = self.p["rule"]
        if rule == "hebbian":
            delta = self.p["eta"] * (1.0 - wij)
            newcol, newrow = col, row
        else:
            # Anchoring rates (eq. 4): td_k = exp(-(R_k - W[k,j]) / sigma_t^2),
            # od_l = exp(-(C_l - W[i,l]) / sigma_o^2); the winner's own from the same formula.
            td = np.exp((col - rs) * self.ist)
            od = np.exp((row - cs) * self.iso)
            delta = self.p["eta"] * (td[ar, ii] * od[ar, jj] - wij)
            if rule == "self-decay":
                newcol = col * (1.0 - self.ct * (1.0 - td))
                newrow = row * (1.0 - self.co * (1.0 - od))
            else:  # winner-delta: the literal eq. 5 with the winner's delta
                newcol = col - self.p["eta_t"] * (1.0 - td) * delta[:, None]
                newrow = row - self.p["eta_o"] * (1.0 - od) * delta[:, None]
        dc = newcol - col
        dr = newrow - row
        dc[ar, ii] = 0.0
        dr[ar, jj] = 0.0
        neww = wij + delta
        newcol[ar, ii] = neww
        newrow[ar, jj] = neww
        w[ar, :, jj] = newcol
        w[ar, ii, :] = newrow
        rs += dc
        cs += dr
        rs[ar, ii] += dr.sum(axis=1) + delta
        cs[ar, jj] += dc.sum(axis=1) + delta


def learn(table, events, counts, p):
    """Final weights (R, Nt, No) of runs with these events (see common.sample_events)."""
    runs = len(counts)
    order = np.argsort(-counts, kind="stable")
    sorted_counts = counts[order]
    ev_t = np.ascontiguousarray(events[order].T)  # (L, R): step t of every run, contiguous
    # Runs still learning at step t: those with count > t, a prefix of the sorted batch.
    active = np.searchsorted(-sorted_counts, -np.arange(ev_t.shape[0]), side="left")
    b = Batch(runs, table.nt, table.no, p)
    ev_i, ev_j = table.ev_i.astype(np.intp), table.ev_j.astype(np.intp)
    for t in range(ev_t.shape[0]):
        m = active[t]
        e = ev_t[t, :m]
        b.step(ev_i[e], ev_j[e])
        if (t + 1) % common.RESUM_INTERVAL == 0:
            b.resum()
    w = np.empty_like(b.w)
    w[order] = b.w
    return w


def main():
    args = common.parser(__doc__.splitlines()[0]).parse_args()
    p = common.params(args)
    table = common.Table(args.table)
    truth = common.load_truth(args.truth, table.nt, table.no)
    t0 = time.perf_counter()
    events, counts = common.sample_events(table, args.trials, args.runs, args.seed)
    t1 = time.perf_counter()
    w = learn(table, events, counts, p)
    t2 = time.perf_counter()
    errors = common.matching_errors(w, truth)
    common.report(
        "numpy",
        args,
        T_START,
        counts,
        errors,
        seconds_runs_only=t2 - t0,
        seconds_compile=0.0,
        versions={},
        seconds_sampling=t1 - t0,
        seconds_learning=t2 - t1,
        end_to_end_from="first line of the script (imports included, interpreter start not)",
    )


if __name__ == "__main__":
    main()
