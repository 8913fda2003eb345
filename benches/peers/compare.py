"""Runs a sweep spec's single point on the engine and on the peers, side by side, and compares
their mean final matching error (within standard errors) and their times. The engine writes the
body's event table and truth (`crossanchor body table`), runs the sweep (`crossanchor sweep`),
and the peers run on that table with the spec's learner parameters.

    python3 benches/peers/compare.py --engine target/release/crossanchor \
        --spec sweeps/paper-2d.toml --runs 100 --out /tmp/peer-compare [--trials 20000] \
        [--peers numpy,jax,jax-all-trials] [--jax-devices 2]

It prints one JSON line per side (the engine's: wall time of the sweep command, the runs' time
from its summary line, mean and se of final_errors) and a Markdown table (wall: the process's
wall time, measured here); a peer's mean more than 4 combined standard errors from the engine's fails.
"""

import argparse
import json
import math
import os
import re
import shlex
import subprocess
import sys
import time
import tomllib

HERE = os.path.dirname(os.path.abspath(__file__))
PEERS = {
    "numpy": ["numpy_peer.py"],
    "numpy-all-trials": ["numpy_peer.py", "--all-trials"],
    "jax": ["jax_peer.py"],
    "jax-all-trials": ["jax_peer.py", "--all-trials"],
}


def run(cmd, **kw):
    """Runs cmd, returning (stdout, stderr, wall seconds); a failure names the command and its
    stderr."""
    t0 = time.perf_counter()
    res = subprocess.run(cmd, capture_output=True, text=True, **kw)
    wall = time.perf_counter() - t0
    if res.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed ({res.returncode}):\n{res.stderr.strip()}")
    return res.stdout, res.stderr, wall


def engine_runs(path):
    """final_errors and events of a sweep's runs.parquet."""
    try:
        import pyarrow.parquet as pq
    except ImportError:
        raise SystemExit("reading runs.parquet needs pyarrow: pip install pyarrow") from None
    t = pq.read_table(path, columns=["final_errors", "events"])
    return [float(x) for x in t["final_errors"].to_pylist()], [float(x) for x in t["events"].to_pylist()]


def mean_se(x):
    n = len(x)
    m = sum(x) / n
    v = sum((a - m) ** 2 for a in x) / (n - 1) if n > 1 else float("nan")
    return m, math.sqrt(v / n)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--engine", required=True, help="the crossanchor binary")
    ap.add_argument("--spec", required=True, help="a sweep spec with one grid point (e.g. sweeps/paper-2d.toml)")
    ap.add_argument("--runs", type=int, help="replicates [default: the spec's]")
    ap.add_argument("--trials", type=int, help="trials per run [default: the spec's]")
    ap.add_argument("--out", required=True, help="a new folder for the table, the sweep and the results")
    ap.add_argument("--peers", default="numpy,jax", help=f"comma-separated, of {', '.join(PEERS)}")
    ap.add_argument("--jax-devices", type=int, default=1, help="--devices of the JAX peers")
    ap.add_argument("--seed", type=int, default=1, help="seed of the peers' runs")
    ap.add_argument("--peer-args", default="", help="more flags for every peer, e.g. '--lines full'")
    ap.add_argument("--threads", type=int, help="--threads of the engine's sweep [default: all cores]")
    args = ap.parse_args()
    with open(args.spec, "rb") as f:
        spec = tomllib.load(f)
    if spec.get("grid"):
        raise SystemExit(f"{args.spec}: has a grid; compare.py takes a spec with one point")
    body, learner, plan = spec["body"], spec.get("learner", {}), spec.get("run", {})
    runs = args.runs or spec.get("replicates", 1)
    trials = args.trials or plan["trials"]
    if learner.get("no_occlusion", "skip") != "skip" or learner.get("init", "zero") != "zero":
        raise SystemExit(f'{args.spec}: the peers take no_occlusion = "skip" and init = "zero" only')
    os.makedirs(args.out, exist_ok=False)
    table, truth = os.path.join(args.out, "table.csv"), os.path.join(args.out, "truth.csv")
    cmd = [args.engine, "body", "table", body["kind"], "--out", table, "--truth", truth]
    for k, v in body.items():
        if k in ("nt", "no"):
            cmd += [f"--{k}", str(v)]
        elif k != "kind":
            cmd += ["--set", f"{k}={v}"]
    run(cmd)

    sweep_dir = os.path.join(args.out, "engine")
    cmd = [args.engine, "sweep", args.spec, "--out", sweep_dir, "--set", f"replicates={runs}"]
    if args.trials:
        # Observers past the shorter run would be refused: keep the curve's end and trial 0.
        cmd += ["--set", f"run.trials={trials}", "--set", f"run.curve_every={trials}", "--set", "run.snapshots=[0]"]
    if args.threads:
        cmd += ["--threads", str(args.threads)]
    out, err, wall = run(cmd)
    # The sweep's summary line: "100 runs, 10000000 trials in 0.142 s (...)", the runs alone.
    found = re.search(r"runs, \d+ trials in ([0-9.]+) s", out + err)
    runs_only = float(found.group(1)) if found else float("nan")
    errors, events = engine_runs(os.path.join(sweep_dir, "runs.parquet"))
    m, se = mean_se(errors)
    rows = [
        {
            "peer": "engine",
            "runs": len(errors),
            "trials": trials,
            "events_mean": sum(events) / len(events),
            "seconds_end_to_end": wall,
            "seconds_runs_only": runs_only,
            "final_errors_mean": m,
            "final_errors_se": se,
            "command": " ".join(cmd),
        }
    ]
    sigma = learner.get("sigma")
    params = [
        "--table", table, "--truth", truth, "--runs", str(runs), "--trials", str(trials),
        "--rule", learner.get("rule", "self-decay"), "--eta", str(learner.get("eta", 0.1)),
        "--eta-t", str(learner.get("eta_t", 0.5)), "--eta-o", str(learner.get("eta_o", 0.5)),
        "--sigma-t", str(learner.get("sigma_t", sigma if sigma is not None else 1.0)),
        "--sigma-o", str(learner.get("sigma_o", sigma if sigma is not None else 1.0)),
        "--seed", str(args.seed),
    ]  # fmt: skip
    failed = []
    for name in args.peers.split(","):
        if name not in PEERS:
            raise SystemExit(f"--peers: unknown peer {name!r}; expected some of {', '.join(PEERS)}")
        script, *flags = PEERS[name]
        cmd = [sys.executable, os.path.join(HERE, script), *params, *flags, *shlex.split(args.peer_args)]
        if script == "jax_peer.py" and args.jax_devices != 1:
            cmd += ["--devices", str(args.jax_devices)]
        out, _, wall = run(cmd)
        row = json.loads(out.strip().splitlines()[-1])
        row["seconds_wall"] = wall
        row["command"] = " ".join(cmd)
        z = (
            (row["final_errors_mean"] - m) / math.hypot(row["final_errors_se"], se)
            if (se or row["final_errors_se"])
            else 0.0
        )
        row["z_vs_engine"] = z
        if abs(z) > 4:
            failed.append(name)
        rows.append(row)
    with open(os.path.join(args.out, "compare.jsonl"), "w") as f:
        for r in rows:
            f.write(json.dumps(r) + "\n")
            print(json.dumps(r))
    print()
    print("| side | runs | trials | events/run | final errors (mean ± se) | z | wall s | runs-only s | compile s |")
    print("|---|---:|---:|---:|---|---:|---:|---:|---:|")
    for r in rows:
        wall = r.get("seconds_wall", r["seconds_end_to_end"])
        print(
            f"| {r['peer']} | {r['runs']} | {r['trials']} | {r['events_mean']:.0f} | "
            f"{r['final_errors_mean']:.3f} ± {r['final_errors_se']:.3f} | {r.get('z_vs_engine', 0.0):+.2f} | "
            f"{wall:.2f} | {r.get('seconds_runs_only', float('nan')):.3f} | {r.get('seconds_compile', 0.0):.2f} |"
        )
    if failed:
        raise SystemExit(f"peers off the engine's mean by more than 4 standard errors: {failed}")


if __name__ == "__main__":
    main()
