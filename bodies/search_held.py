#!/usr/bin/env python3
"""The search that chose the iCub's default held-forearm posture: for candidate postures of the
held arm (a grid over shoulder pitch, roll, yaw, elbow and wrist pronosupination), the score is
(gazes within the limits that see the forearm) x (share of K visible targets that the touching
index reaches by the generator's inverse kinematics). Prints the best candidates.

    python bodies/search_held.py [--candidates N] [--targets K] [--max-yaw DEG] [--param KEY=VALUE ...]
"""

from __future__ import annotations

import argparse
import itertools
import pathlib
import sys

import numpy as np

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))

import generate as G  # noqa: E402

GRID = {
    "shoulder_pitch": [-95, -85, -75, -65, -55, -45],
    "shoulder_roll": [10, 25, 40, 50, 55, 70],
    "shoulder_yaw": [0, 20, 25, 40, 60, 80],
    "elbow": [20, 40, 60, 70, 80, 100],
    "wrist_prosup": [-50, 0, 50],
}


def main(argv=None) -> int:
    import mujoco

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--candidates", type=int, default=300, help="random candidates of the grid")
    ap.add_argument("--targets", type=int, default=25)
    ap.add_argument("--max-yaw", type=float, default=90.0, help="keep candidates seen within this gaze yaw (deg) of straight ahead")
    ap.add_argument("--seed", type=int, default=5)
    ap.add_argument("--param", action="append", default=[])
    a = ap.parse_args(argv)
    p = G.parse_params("icub", a.param)
    s = G.Scene("icub", p)
    r, m, d = s.r, s.m, s.d
    other = "l" if p["touching_arm"] == "right" else "r"
    adr = [m.jnt_qposadr[m.joint(f"{other}_{n}").id] for n in GRID]
    lo, hi = r.gaze_lo, r.gaze_hi
    ga = np.stack(np.meshgrid(np.linspace(lo[0], hi[0], 30), np.linspace(lo[1], hi[1], 30)), -1).reshape(-1, 2)
    o, u = r.gaze_rays(ga)
    base = r.qpos0.copy()
    cands = list(itertools.product(*GRID.values()))
    pick = np.random.default_rng(a.seed).choice(len(cands), min(a.candidates, len(cands)), replace=False)
    res = []
    for ci in pick:
        c = cands[ci]
        q0 = base.copy()
        q0[adr] = np.deg2rad(c)
        r.qpos0 = q0
        d.qpos[:] = q0
        mujoco.mj_kinematics(m, d)
        ds, ns = s.view(o, u)
        seen = np.nonzero(ds > 0)[0]
        if len(seen) < 10:
            continue
        yaw = np.rad2deg(ga[seen, 0].mean())
        if abs(yaw) > a.max_yaw:
            continue
        rng = np.random.default_rng(1)
        ok = 0
        for k in rng.choice(seen, a.targets):
            tgt = o[k] + u[k] * ds[k] + r.tip_radius * ns[k]
            ok += s.solve(tgt, s.approach(ns[k], rng), rng) is not None
        res.append((len(seen) * ok / a.targets, len(seen), ok, c, round(yaw, 1)))
    res.sort(reverse=True)
    print("score  seen  reached  (pitch, roll, yaw, elbow, prosup)  mean gaze yaw")
    for x in res[:12]:
        print(f"{x[0]:6.2f} {x[1]:5d} {x[2]:3d}/{a.targets}  {x[3]}  {x[4]}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
