"""Shared parts of the Python peers of the crossanchor engine: the event table and truth CSVs,
each run's event sequence (only the trials with an event, as the engine draws them), the
matching error of final weights, the command line and the one-line JSON result.

The peers learn what the engine learns statistically, not bit for bit: each run has its own
NumPy generator (seeded by the run's seed and index), the number of events in `trials` trials
is binomial in the per-trial event probability (the sum of the geometric gaps the engine draws),
and each event is drawn from the table's normalised event probabilities.
"""

import argparse
import json
import platform
import sys
import time

import numpy as np

# Thresholds of a mismatched connection (src/metrics.rs, Thresholds::default, Fig. 10).
WRONG = 0.1
MATCHED = 0.8

# Steps between exact re-summations of the row and column sums (src/learner.rs, RESUM_INTERVAL).
RESUM_INTERVAL = 1024

RULES = ("self-decay", "winner-delta", "hebbian")


def alias_table(weights):
    """Walker's alias table of `weights` by Vose's method: bucket k keeps itself with
    probability keep[k], else gives alias[k] (see `draw`)."""
    n = len(weights)
    keep = np.asarray(weights, dtype=float) * n / float(np.sum(weights))
    alias = np.arange(n)
    small = [k for k in range(n) if keep[k] < 1.0]
    large = [k for k in range(n) if keep[k] >= 1.0]
    while small and large:
        s, big = small.pop(), large[-1]
        alias[s] = big
        keep[big] -= 1.0 - keep[s]
        if keep[big] < 1.0:
            large.pop()
            small.append(big)
    for k in small + large:  # full, up to rounding
        keep[k], alias[k] = 1.0, k
    return keep, alias


def draw(rng, keep, alias, n):
    """n indices drawn from an alias table, one uniform each: its integer part times the
    table's size picks the bucket, the fraction decides between the bucket and its alias."""
    u = rng.random(n) * len(keep)
    k = np.minimum(u.astype(np.intp), len(keep) - 1)
    return np.where(u - k < keep[k], k, alias[k])


class Table:
    """An event table (`crossanchor body table`): CSV `i,j,p`, j = -1 for a touch without
    occlusion. Under `no_occlusion = "skip"` only the events (j >= 0) update the weights."""

    def __init__(self, path):
        data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
        if data.shape[1] != 3:
            raise SystemExit(f"{path}: expected 3 columns i,j,p; write it with `crossanchor body table`")
        i, j, p = data[:, 0].astype(np.int64), data[:, 1].astype(np.int64), data[:, 2]
        if np.any(p < 0) or not np.all(np.isfinite(p)):
            raise SystemExit(f"{path}: probabilities must be finite and >= 0")
        self.nt = int(i.max()) + 1
        self.no = int(j.max()) + 1
        ev = (j >= 0) & (p > 0)
        self.ev_i = i[ev].astype(np.int32)
        self.ev_j = j[ev].astype(np.int32)
        self.ev_p = p[ev]
        # The per-trial probability of an event, and of each event given one.
        self.p_event = float(self.ev_p.sum())
        if not self.p_event > 0:
            raise SystemExit(f"{path}: the table has no events (no row with j >= 0 and p > 0)")
        self.alias_keep, self.alias = alias_table(self.ev_p)
        # Every trial's outcome, for the peers that draw each trial: the events first, then the
        # touches without occlusion and (if the table's mass is below 1) the trials with nothing.
        none = p[j < 0]
        rest = max(0.0, 1.0 - float(p.sum()))
        trial_p = np.concatenate([self.ev_p, none, [rest]])
        self.trial_cdf = np.cumsum(trial_p / trial_p.sum())
        self.trial_cdf[-1] = 1.0
        self.events = len(self.ev_p)


class _Spans:
    """What Lanes and Windows share: the lanes of a column (kc) and of a row (kr) a step touches."""

    @property
    def width(self):
        return self.kc + self.kr

    @property
    def support(self):
        return self.width < self.nt + self.no


class Lanes(_Spans):
    """What a step at each event reads and writes, as flat indices: the lanes of column j (one
    per k) then those of row i (one per l), in W flattened row-major with one more, always-zero,
    sink entry at nt * no, and in the sums S = [R (nt), C (no), sink] (a column lane reads R_k,
    a row lane C_l). The winner (i, j) has a lane in both parts (`pos_i`, `pos_j`).

    With `support`, a line keeps only the entries that can be non-zero: from zero weights only
    winners become non-zero, and self-decay and Hebbian losers are multiplied, so an entry that is
    never an event stays exactly 0 and adds nothing (the engine skips them too). Lines are padded
    to the widest with sink lanes (weight 0, which stays 0). Without it, every lane is kept."""

    def __init__(self, nt, no, ev_i, ev_j, p, support):
        ev_i, ev_j = np.asarray(ev_i, dtype=np.int64), np.asarray(ev_j, dtype=np.int64)
        self.nt, self.no = nt, no
        self.sink_w, self.sink_s = nt * no, nt + no
        if support:
            possible = np.zeros((nt, no), dtype=bool)
            possible[ev_i, ev_j] = True
        else:
            possible = np.ones((nt, no), dtype=bool)
        col_of = [np.flatnonzero(possible[:, j]) for j in range(no)]  # the k of column j
        row_of = [np.flatnonzero(possible[i, :]) for i in range(nt)]  # the l of row i
        self.kc = max(len(c) for c in col_of)
        self.kr = max(len(r) for r in row_of)
        n = len(ev_i)
        k = self.kc + self.kr
        self.widx = np.full((n, k), self.sink_w, dtype=np.int64)
        self.sidx = np.full((n, k), self.sink_s, dtype=np.int64)
        self.pos_i = np.empty(n, dtype=np.int64)
        self.pos_j = np.empty(n, dtype=np.int64)
        for e, (i, j) in enumerate(zip(ev_i, ev_j, strict=True)):
            ks, ls = col_of[j], row_of[i]
            self.widx[e, : len(ks)] = ks * no + j
            self.sidx[e, : len(ks)] = ks
            self.widx[e, self.kc : self.kc + len(ls)] = i * no + ls
            self.sidx[e, self.kc : self.kc + len(ls)] = nt + ls
            self.pos_i[e] = np.flatnonzero(ks == i)[0]
            self.pos_j[e] = self.kc + np.flatnonzero(ls == j)[0]
        self.ev_i, self.ev_j = ev_i, ev_j
        # Per lane: 1 / sigma^2, the loser coefficient (eta eta_x for self-decay, eta_x for
        # winner-delta), of its layer.
        lane_t = np.arange(k) < self.kc
        self.scale = np.where(lane_t, 1.0 / (p["sigma_t"] * p["sigma_t"]), 1.0 / (p["sigma_o"] * p["sigma_o"]))
        if p["rule"] == "winner-delta":
            self.coef = np.where(lane_t, p["eta_t"], p["eta_o"])
        else:
            self.coef = np.where(lane_t, p["eta"] * p["eta_t"], p["eta"] * p["eta_o"])

    @staticmethod
    def for_rule(nt, no, ev_i, ev_j, p, lines):
        """`lines`: "support" (where the rule keeps zeros zero: not winner-delta) or "full"."""
        support = lines == "support" and p["rule"] != "winner-delta"
        return Lanes(nt, no, ev_i, ev_j, p, support)


class Windows(_Spans):
    """Each line's window, for the JAX peer's slices: column j's lanes are rows
    col_start[j] .. col_start[j] + kc, row i's are columns row_start[i] .. row_start[i] + kr, every
    window of one width a layer, and holding every entry of its line that can be non-zero (see
    Lanes). Entries inside a window that cannot be non-zero are 0 and stay 0. Full lines: one
    window of the whole line."""

    def __init__(self, nt, no, ev_i, ev_j, support):
        self.nt, self.no = nt, no
        self.ev_i, self.ev_j = np.asarray(ev_i, dtype=np.int32), np.asarray(ev_j, dtype=np.int32)
        if not support:
            self.kc, self.kr = nt, no
            self.col_start, self.row_start = np.zeros(no, np.int32), np.zeros(nt, np.int32)
            return
        possible = np.zeros((nt, no), dtype=bool)
        possible[self.ev_i, self.ev_j] = True

        def spans(m):
            lo = np.array([np.flatnonzero(r)[0] if r.any() else 0 for r in m])
            hi = np.array([np.flatnonzero(r)[-1] if r.any() else 0 for r in m])
            return lo, int((hi - lo).max()) + 1

        lo_c, self.kc = spans(possible.T)
        lo_r, self.kr = spans(possible)
        self.col_start = np.minimum(lo_c, nt - self.kc).astype(np.int32)
        self.row_start = np.minimum(lo_r, no - self.kr).astype(np.int32)

    @staticmethod
    def for_rule(nt, no, ev_i, ev_j, p, lines):
        return Windows(nt, no, ev_i, ev_j, lines == "support" and p["rule"] != "winner-delta")


def load_truth(path, nt, no):
    """The ground truth (CSV `t_node,o_node`) as an nt x no boolean matrix."""
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2).astype(np.int64)
    if data.size and (data[:, 0].max() >= nt or data[:, 1].max() >= no):
        raise SystemExit(f"{path}: a pair lies outside the table's {nt} x {no} network")
    truth = np.zeros((nt, no), dtype=bool)
    truth[data[:, 0], data[:, 1]] = True
    return truth


def run_seed(seed, run):
    """The generator of run `run` of a batch seeded `seed`."""
    return np.random.default_rng(np.random.SeedSequence([seed, run]))


def sample_events(table, trials, runs, seed):
    """Each run's events in `trials` trials: an (runs, L) int16 (int32 past 32,767 events) array of event indices into
    table.ev_i / ev_j (padded with 0 past each run's count), and the counts (runs,). The count
    is binomial(trials, p_event), as the sum of the engine's geometric gaps up to `trials`; the
    events are independent draws from the table's normalised event probabilities."""
    counts = np.empty(runs, dtype=np.int64)
    dtype = np.int16 if table.events <= np.iinfo(np.int16).max else np.int32
    seqs = []
    for r in range(runs):
        rng = run_seed(seed, r)
        n = rng.binomial(trials, table.p_event)
        counts[r] = n
        seqs.append(draw(rng, table.alias_keep, table.alias, n).astype(dtype))
    length = int(counts.max()) if runs else 0
    out = np.zeros((runs, length), dtype=dtype)
    for r, s in enumerate(seqs):
        out[r, : len(s)] = s
    return out, counts


def matching_errors(w, truth):
    """Mismatched connections of weights w (..., nt, no): a true pair below MATCHED, another
    above WRONG (comparisons as in src/metrics.rs, so NaN counts as mismatched)."""
    mism = np.where(truth, ~(w >= MATCHED), ~(w <= WRONG))
    return mism.reshape(mism.shape[:-2] + (-1,)).sum(axis=-1)


def mean_se(x):
    x = np.asarray(x, dtype=float)
    if len(x) < 2:
        return float(x.mean()) if len(x) else float("nan"), float("nan")
    return float(x.mean()), float(x.std(ddof=1) / np.sqrt(len(x)))


def parser(description):
    p = argparse.ArgumentParser(description=description)
    p.add_argument("--table", required=True, help="event table CSV i,j,p (crossanchor body table ... --out)")
    p.add_argument("--truth", required=True, help="ground truth CSV t_node,o_node (crossanchor body table ... --truth)")
    p.add_argument("--runs", type=int, default=100)
    p.add_argument("--trials", type=int, default=100_000)
    p.add_argument("--rule", choices=RULES, default="self-decay")
    p.add_argument("--eta", type=float, default=0.1)
    p.add_argument("--eta-t", type=float, default=2.0)
    p.add_argument("--eta-o", type=float, default=2.0)
    p.add_argument("--sigma", type=float, default=0.5, help="sigma_t = sigma_o unless given apart")
    p.add_argument("--sigma-t", type=float, default=None)
    p.add_argument("--sigma-o", type=float, default=None)
    p.add_argument("--seed", type=int, default=1)
    p.add_argument(
        "--lines",
        choices=["support", "full"],
        default="support",
        help="step only the entries of row i and column j that can be non-zero (default; not for "
        "winner-delta, which always takes full lines), or every entry",
    )
    return p


def params(args):
    """The learner parameters of the command line, as the step functions take them."""
    st = args.sigma if args.sigma_t is None else args.sigma_t
    so = args.sigma if args.sigma_o is None else args.sigma_o
    for key, v in [("--eta", args.eta), ("--sigma-t", st), ("--sigma-o", so)]:
        if not (np.isfinite(v) and v > 0):
            raise SystemExit(f"{key} must be a finite number > 0 (got {v})")
    if args.eta > 1:
        raise SystemExit(f"--eta must be <= 1 (got {args.eta})")
    if args.runs < 1 or args.trials < 0:
        raise SystemExit("--runs must be >= 1 and --trials >= 0")
    return dict(rule=args.rule, eta=args.eta, eta_t=args.eta_t, eta_o=args.eta_o, sigma_t=st, sigma_o=so)


def report(peer, args, t_start, counts, errors, seconds_runs_only, seconds_compile, versions, **extra):
    """Prints the one JSON line of a peer's result."""
    mean, se = mean_se(errors)
    out = {
        "peer": peer,
        "runs": args.runs,
        "trials": args.trials,
        "events_mean": float(np.mean(counts)),
        "seconds_end_to_end": time.perf_counter() - t_start,
        "seconds_runs_only": seconds_runs_only,
        "seconds_compile": seconds_compile,
        "final_errors_mean": mean,
        "final_errors_se": se,
        "versions": dict(python=platform.python_version(), numpy=np.__version__, **versions),
    }
    out.update(extra)
    json.dump(out, sys.stdout)
    sys.stdout.write("\n")
    sys.stdout.flush()
