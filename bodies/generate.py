#!/usr/bin/env python3
"""Generates a table body (CONTRACT-table-body.md) from a robot model: the touching postures come
from a reaching model (a target on the visible skin of the touched surface, an approach
direction, inverse kinematics, feasibility), occlusion and the truth from rays on the triangles.

    python bodies/generate.py icub|humanoid --out bodies/NAME [--param KEY=VALUE ...] --seed S --samples N
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import os
import pathlib
import sys
import time
from decimal import Decimal

import numpy as np

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))

GENERATOR = "bodies/generate.py 1.0"

# name: (default, unit, why) -- common to both robots; the README reasons every default.
COMMON = {
    "t_grid": ("5x5", "rows x cols", "t-node grid over the gaze box (view grid: the gaze posture that looks at the touched point)"),
    "o_grid": ("5x5", "rows x cols", "o-node grid over the gaze box"),
    "gaze_points": (8, "per cell and axis", "midpoint quadrature of the gaze posture per o-cell"),
    "gaze_box": ("seen", "seen or limits", "o-nodes cover the box of gaze postures that see the surface, or the whole joint limits"),
    "touching_arm": ("right", "right or left", "the arm that touches"),
    "surface": ("forearm", "forearm or trunk", "the touched surface: the other forearm held in front, or the trunk"),
    "approach_cone": (30.0, "deg", "approach direction: uniform in a cone of this half-angle about the surface's inward normal"),
    "approach_tol": (30.0, "deg", "largest accepted angle between the probe's axis and the approach direction"),
    "touch_tol": (0.001, "m", "largest accepted distance of the probe sphere's centre from its touching position"),
    "ik_iters": (30, "", "damped least-squares iterations per reach"),
    "ik_damping": (0.02, "", "damping of the least-squares step"),
    "ik_axis_weight": (0.1, "m/rad", "weight of the probe axis' error against the position error"),
    "ik_restarts": (6, "", "seed postures tried per target"),
    "ik_seed_radius": (0.05, "m", "seeds whose probe is farther from the target are not tried (the target counts as unreachable)"),
    "ik_bank": (40000, "postures", "arm postures uniform over the joint limits: the prior the IK seeds come from"),
    "pen_tol": (0.002, "m", "depth by which the touching arm's surface may enter the touched surface"),
    "tip_exclusion": (0.012, "m", "the probe's own finger within this distance of the probe centre is exempt from the penetration test"),
    "voxel": (0.002, "m", "voxel size of the touched surface's inside map (mesh surfaces)"),
    "clearance_tol": (0.01, "m", "hull penetration allowed between the touching arm and the rest of the body (hulls bulge)"),
    "unseen": ("drop", "drop", "touches of skin no gaze can see are not in the table (their share is reported)"),
    "truth": ("centre", "centre", "true o-node: the o-cell that contains the t-cell's centre (gaze coordinates)"),
    "occlusion_of": ("surface", "surface", "an occlusion is the touching arm on the line of sight to the surface's focus"),
    "vis_tol": (0.015, "m", "a touched point can be seen if a gaze within the limits (1-degree grid) sees a point this close and the line of sight to it is free"),
    "visible_share_samples": (0.2, "fraction of --samples", "reaches to uniform skin targets to measure the visible share of touches"),
    "chunk": (100, "postures", "postures per deterministic work unit (own seed)"),
    "processes": (2, "", "worker processes"),
}

ROBOT_PARAMS = {
    "icub": {
        "icub_model": ("iCubGazeboV2_5", "", "icub-models robot (the v2.5 arms, one hand mesh with fingers)"),
        "index_z": (0.0, "m", "the index finger's band on the hand mesh (hand frame z); the thumb is at low z"),
        "tip_radius": (0.007, "m", "probe sphere radius: the index fingertip's half width (about 14 mm)"),
        "held_shoulder_pitch": (-65.0, "deg", "held arm posture"),
        "held_shoulder_roll": (50.0, "deg", "held arm posture"),
        "held_shoulder_yaw": (25.0, "deg", "held arm posture"),
        "held_elbow": (70.0, "deg", "held arm posture"),
        "held_wrist_prosup": (50.0, "deg", "held arm posture"),
        "gaze_joints": ("neck", "neck or eyes", "o-nodes over neck yaw x pitch (eyes fixed) or eye version x tilt (neck fixed)"),
        "eye_version": (20.0, "deg", "eye version when the neck gazes (positive: left; the held forearm is to the left)"),
        "eye_tilt": (-25.0, "deg", "eye tilt when the neck gazes (negative: down)"),
        "eye_version_limit": (50.0, "deg", "iKin eye version limit"),
        "eye_tilt_min": (-35.0, "deg", "iKin eye tilt limit"),
        "eye_tilt_max": (15.0, "deg", "iKin eye tilt limit"),
        "neck_yaw": (0.0, "deg", "neck yaw when the eyes gaze"),
        "neck_pitch": (-30.0, "deg", "neck pitch when the eyes gaze"),
    },
    "humanoid": {
        "held_shoulder1": (-20.0, "deg", "held arm posture"),
        "held_shoulder2": (-60.0, "deg", "held arm posture"),
        "held_elbow": (-70.0, "deg", "held arm posture"),
        "eye_forward": (0.09, "m", "eye point ahead of the head sphere's centre (its front surface)"),
        "eye_up": (0.0, "m", "eye point above the head sphere's centre"),
        "eye_version_limit": (50.0, "deg", "gaze version limit (human-like)"),
        "eye_tilt_min": (-60.0, "deg", "gaze tilt limit, down"),
        "eye_tilt_max": (30.0, "deg", "gaze tilt limit, up"),
    },
}
ROBOT_OVERRIDES = {"humanoid": {"clearance_tol": 0.0, "approach_cone": 30.0}}


def defaults(robot: str) -> dict:
    p = {k: v[0] for k, v in COMMON.items()}
    p.update({k: v[0] for k, v in ROBOT_PARAMS[robot].items()})
    p.update(ROBOT_OVERRIDES.get(robot, {}))
    return p


def parse_params(robot: str, items: list[str]) -> dict:
    p = defaults(robot)
    for it in items:
        if "=" not in it:
            sys.exit(f"error: --param {it!r}: expected KEY=VALUE")
        k, v = it.split("=", 1)
        if k not in p:
            sys.exit(f"error: --param {k}: unknown for {robot}; known: {', '.join(sorted(p))}")
        d = p[k]
        try:
            p[k] = type(d)(v) if not isinstance(d, bool) else v in ("1", "true")
        except ValueError:
            sys.exit(f"error: --param {k}={v}: expected a {type(d).__name__}")
    for k in ("t_grid", "o_grid"):
        try:
            r, c = (int(x) for x in str(p[k]).split("x"))
            assert r > 0 and c > 0
        except (ValueError, AssertionError):
            sys.exit(f"error: --param {k}={p[k]}: expected ROWSxCOLS, e.g. 5x5")
    return p


def grid(s: str) -> tuple[int, int]:
    r, c = (int(x) for x in s.split("x"))
    return r, c


def rust_e(x: float) -> str:
    """Formats like Rust's `{:e}` for f64: shortest round-trip mantissa, e.g. 1.5e-3, 0e0."""
    if x == 0.0:
        return "0e0"
    sign, digits, exp = Decimal(repr(float(x))).normalize().as_tuple()
    ds = "".join(map(str, digits))
    e = exp + len(ds) - 1
    m = ds[0] + ("." + ds[1:] if len(ds) > 1 else "")
    return ("-" if sign else "") + m + "e" + str(e)


# ---------------------------------------------------------------- geometry

class Scene:
    """A robot with its gaze quadrature, seen foci and the touched surface's inside map."""

    def __init__(self, robot_name: str, p: dict):
        import mujoco

        from robots import G_BLOCKER, G_OCCLUDER, G_SURFACE, ROBOTS, mask

        self.mj = mujoco
        self.p = p
        self.r = ROBOTS[robot_name](p)
        self.m, self.d = self.r.model, self.r.data
        self.m_view = mask(G_SURFACE, G_BLOCKER)
        self.m_occ = mask(G_OCCLUDER)
        self.g_surface = set(self.r.surface_geoms)
        lo, hi = self.r.gaze_lo, self.r.gaze_hi
        # Which gazes within the limits see the surface (a 1-degree grid).
        n = [max(8, int(np.ceil(np.rad2deg(hi[a] - lo[a])))) + 1 for a in range(2)]
        ga = np.stack(np.meshgrid(np.linspace(lo[0], hi[0], n[0]), np.linspace(lo[1], hi[1], n[1]), indexing="xy"), -1).reshape(-1, 2)
        o, u = self.r.gaze_rays(ga)
        ds, _ = self.view(o, u)
        seen = ds > 0
        self.limits_gazes = len(ga)
        self.limits_seen = int(seen.sum())
        self.dense_foci = (o + u * ds[:, None])[seen]
        self.dense_o = o[seen]
        if p["gaze_box"] == "limits" or not seen.any():
            self.box = (lo.copy(), hi.copy())
        else:
            step = (hi - lo) / (np.array(n) - 1)
            b0 = np.maximum(ga[seen].min(0) - step, lo)
            b1 = np.minimum(ga[seen].max(0) + step, hi)
            self.box = (b0, b1)
        # The o-cells' midpoint quadrature.
        orow, ocol = grid(p["o_grid"])
        k = p["gaze_points"]
        nx, ny = ocol * k, orow * k
        b0, b1 = self.box
        xs = b0[0] + (b1[0] - b0[0]) * (np.arange(nx) + 0.5) / nx
        ys = b0[1] + (b1[1] - b0[1]) * (np.arange(ny) + 0.5) / ny
        gq = np.stack(np.meshgrid(xs, ys, indexing="xy"), -1).reshape(-1, 2)
        self.q_gaze = gq
        self.q_cell = self.cell(gq, p["o_grid"])
        qo, qu = self.r.gaze_rays(gq)
        qd, _ = self.view(qo, qu)
        s = qd > 0
        self.q_total = len(gq)
        self.q_o, self.q_u, self.q_d, self.q_j = qo[s], qu[s], qd[s], self.q_cell[s]
        self.q_seen = int(s.sum())
        self.occ_rbound = self.m.geom_rbound[self.r.occluder_geoms]
        self.voxels = self.inside_map() if self.r.pen_points else None
        # A bank of arm postures uniform over the joint limits: the reaching model's prior and
        # the inverse kinematics' seeds.
        brng = np.random.default_rng([int(p.get("bank_seed", 0)), 7])
        self.bank_q = brng.uniform(self.r.arm_lo, self.r.arm_hi, size=(p["ik_bank"], len(self.r.arm_lo)))
        self.bank_p = np.empty((p["ik_bank"], 3))
        self.bank_a = None if self.r.tip_axis_local is None else np.empty((p["ik_bank"], 3))
        for k, q in enumerate(self.bank_q):
            self.r.set_arm(q)
            tp, ta = self.r.tip()
            self.bank_p[k] = tp
            if ta is not None:
                self.bank_a[k] = ta

    def cell(self, g: np.ndarray, spec: str) -> np.ndarray:
        rows, cols = grid(spec)
        b0, b1 = self.box
        f = (g - b0) / (b1 - b0)
        c = np.clip((f[:, 0] * cols).astype(int), 0, cols - 1)
        r = np.clip((f[:, 1] * rows).astype(int), 0, rows - 1)
        return r * cols + c

    def view(self, o: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Distance to the surface along each ray (-1: the ray misses it or sees a blocker first)
        and the surface normal there."""
        mj, m, d = self.mj, self.m, self.d
        gid = np.zeros(1, np.int32)
        nrm = np.zeros(3)
        ds = np.full(len(o), -1.0)
        ns = np.zeros((len(o), 3))
        for k in range(len(o)):
            x = mj.mj_ray(m, d, o[k], u[k], self.m_view, 1, -1, gid, nrm)
            if x >= 0 and gid[0] in self.g_surface:
                ds[k] = x
                # Mesh normals follow the triangles' winding: face them towards the eye.
                ns[k] = -nrm if nrm @ u[k] > 0 else nrm
        return ds, ns

    def inside_map(self):
        """Voxels of the touched surface deeper than pen_tol inside it: a voxel centre is inside
        when the segment to the surface's core (its principal axis) crosses no triangle."""
        mj, m, d = self.mj, self.m, self.d
        a, b = self.r.core
        vs = []
        for g in self.r.surface_geoms:
            mid = m.geom_dataid[g]
            v = m.mesh_vert[m.mesh_vertadr[mid] : m.mesh_vertadr[mid] + m.mesh_vertnum[mid]].astype(float)
            vs.append(v @ d.geom_xmat[g].reshape(3, 3).T + d.geom_xpos[g])
        v = np.concatenate(vs)
        h = self.p["voxel"]
        lo, hi = v.min(0) - 2 * h, v.max(0) + 2 * h
        shape = np.ceil((hi - lo) / h).astype(int)
        idx = np.stack(np.meshgrid(*[np.arange(s) for s in shape], indexing="ij"), -1).reshape(-1, 3)
        c = lo + (idx + 0.5) * h
        ab = b - a
        t = np.clip(((c - a) @ ab) / (ab @ ab), 0, 1)
        core = a + t[:, None] * ab
        off = c - core
        dist = np.linalg.norm(off, axis=1)
        rmax = np.linalg.norm(v - (a + np.clip(((v - a) @ ab) / (ab @ ab), 0, 1)[:, None] * ab), axis=1).max()
        deep = np.zeros(len(c), bool)
        gid = np.zeros(1, np.int32)
        msk = np.zeros(6, np.uint8)
        msk[1] = 1
        tol = self.p["pen_tol"]
        for k in np.nonzero(dist < rmax - tol)[0]:
            if dist[k] < 1e-9:
                deep[k] = True
                continue
            w = off[k] / dist[k]
            q = c[k] + w * tol  # the point pushed out by the tolerance must still be inside
            x = mj.mj_ray(m, d, q, -w, msk, 1, -1, gid, None)
            deep[k] = x < 0 or x > dist[k] + tol
        return lo, h, shape, deep.reshape(shape)

    # ------------------------------------------------------------ reaching

    def solve(self, target: np.ndarray, approach: np.ndarray | None, rng) -> np.ndarray | None:
        mj, m, d, r, p = self.mj, self.m, self.d, self.r, self.p
        jacp = np.zeros((3, m.nv))
        jacr = np.zeros((3, m.nv))
        lam2 = p["ik_damping"] ** 2
        cos_tol = np.cos(np.deg2rad(p["approach_tol"]))
        # Seeds: the bank postures (uniform over the joint limits) whose probe is nearest the
        # target with its axis within approach_tol of the approach direction.
        dist = np.linalg.norm(self.bank_p - target, axis=1)
        if approach is not None and self.bank_a is not None:
            dist[self.bank_a @ approach < cos_tol] = np.inf
        kk = min(p["ik_restarts"], len(dist) - 1)
        seeds = np.argpartition(dist, kk)[:kk]
        seeds = seeds[np.argsort(dist[seeds])]
        for s_ in seeds:
            if not dist[s_] < p["ik_seed_radius"]:
                break
            q = self.bank_q[s_].copy()
            for it in range(p["ik_iters"]):
                r.set_arm(q)
                mj.mj_comPos(m, d)
                pos, ax = r.tip()
                e = target - pos
                mj.mj_jac(m, d, jacp, jacr, pos, r.tip_body)
                J = jacp[:, r.arm_dofadr]
                ok = np.linalg.norm(e) < p["touch_tol"]
                if ax is not None:
                    ok = ok and ax @ approach > cos_tol
                    er = np.cross(ax, approach)
                    if ax @ approach < 0:
                        er = er / max(np.linalg.norm(er), 1e-9)
                    w = p["ik_axis_weight"]
                    J = np.vstack([J, w * jacr[:, r.arm_dofadr]])
                    e = np.concatenate([e, w * er])
                if ok:
                    return q
                if it == 10 and np.linalg.norm(e[:3]) > 0.02:
                    break  # a seed that is not converging: the next one
                dq = J.T @ np.linalg.solve(J @ J.T + lam2 * np.eye(len(e)), e)
                step = np.abs(dq).max()
                if step > 0.3:
                    dq *= 0.3 / step
                q = np.clip(q + dq, r.arm_lo, r.arm_hi)
        return None

    def feasible(self) -> bool:
        """The posture set last: no hull penetration beyond clearance_tol against the body, no
        touching-arm surface point deeper than pen_tol inside the touched surface."""
        mj, m, d, r, p = self.mj, self.m, self.d, self.r, self.p
        for a, b in r.clearance_geoms:
            if mj.mj_geomDistance(m, d, a, b, 0.05, None) < -p["clearance_tol"]:
                return False
        if self.voxels is None:
            return True
        lo, h, shape, deep = self.voxels
        tip, _ = r.tip()
        for body, pts in r.pen_points:
            w = pts @ d.xmat[body].reshape(3, 3).T + d.xpos[body]
            w = w[np.linalg.norm(w - tip, axis=1) > p["tip_exclusion"]]
            ix = np.floor((w - lo) / h).astype(int)
            inb = np.all((ix >= 0) & (ix < shape), axis=1)
            ix = ix[inb]
            if deep[ix[:, 0], ix[:, 1], ix[:, 2]].any():
                return False
        return True

    def visible(self, x: np.ndarray) -> bool:
        """Can a gaze within the limits see skin point x? From the eye point of the gaze whose
        focus is nearest (within vis_tol), the line of sight to x must reach x unblocked."""
        if not len(self.dense_foci):
            return False
        k = int(np.argmin(np.linalg.norm(self.dense_foci - x, axis=1)))
        if np.linalg.norm(self.dense_foci[k] - x) > self.p["vis_tol"]:
            return False
        o = self.dense_o[k]
        v = x - o
        dist = np.linalg.norm(v)
        ds, _ = self.view(o[None, :], (v / dist)[None, :])
        return bool(ds[0] > 0 and abs(ds[0] - dist) < 0.002)

    def approach(self, n: np.ndarray, rng) -> np.ndarray:
        """A direction into the surface, uniform in the cone of approach_cone about -n."""
        c = np.cos(np.deg2rad(self.p["approach_cone"]))
        z = rng.uniform(c, 1.0)
        phi = rng.uniform(0, 2 * np.pi)
        a = -n / np.linalg.norm(n)
        t1 = np.cross(a, [1.0, 0, 0] if abs(a[0]) < 0.9 else [0, 1.0, 0])
        t1 /= np.linalg.norm(t1)
        t2 = np.cross(a, t1)
        s = np.sqrt(1 - z * z)
        return z * a + s * (np.cos(phi) * t1 + np.sin(phi) * t2)

    def reach(self, target: np.ndarray, normal: np.ndarray, rng) -> np.ndarray | None:
        a = self.approach(normal, rng)
        goal = target + self.r.tip_radius * normal / np.linalg.norm(normal)
        q = self.solve(goal, a if self.r.tip_axis_local is not None else None, rng)
        if q is None:
            return None
        self.r.set_arm(q)
        return q if self.feasible() else None

    def occlusions(self) -> np.ndarray:
        """Per quadrature gaze that sees the surface: does the touching arm (posture set last)
        cut the line of sight before the surface? Bounding spheres cull, mj_ray decides."""
        mj, m, d = self.mj, self.m, self.d
        c = d.geom_xpos[self.r.occluder_geoms]
        rel = c[None, :, :] - self.q_o[:, None, :]
        t = np.einsum("mgk,mk->mg", rel, self.q_u)
        perp2 = np.einsum("mgk,mgk->mg", rel, rel) - t * t
        near = (perp2 < self.occ_rbound[None, :] ** 2) & (t > -self.occ_rbound) & (t < self.q_d[:, None] + self.occ_rbound)
        cand = np.nonzero(near.any(1))[0]
        occ = np.zeros(len(self.q_o), bool)
        gid = np.zeros(1, np.int32)
        for k in cand:
            x = mj.mj_ray(m, d, self.q_o[k], self.q_u[k], self.m_occ, 1, -1, gid, None)
            occ[k] = 0 <= x < self.q_d[k]
        return occ


# ---------------------------------------------------------------- work units

_SCENE: Scene | None = None


def _init(robot: str, p: dict) -> None:
    global _SCENE
    if _SCENE is None:
        _SCENE = Scene(robot, p)


def table_chunk(args):
    """`count` touching postures from the reaching model with seed (seed, chunk): per posture its
    t-cell and the occluded o-cells' quadrature counts."""
    seed, k, count = args
    s = _SCENE
    p = s.p
    nt = np.prod(grid(p["t_grid"]))
    no = np.prod(grid(p["o_grid"]))
    rng = np.random.default_rng([seed, k])
    touches = np.zeros(nt)
    occ = np.zeros((nt, no))
    attempts = misses = 0
    b0, b1 = s.box
    done = 0
    while done < count:
        attempts += 1
        if attempts > 200 * count + 1000:
            raise RuntimeError("reaching model: fewer than 1 in 200 targets gives a feasible touch; check the surface posture")
        g = rng.uniform(b0, b1)[None, :]
        o, u = s.r.gaze_rays(g)
        ds, ns = s.view(o, u)
        if ds[0] < 0:
            misses += 1
            continue
        target = o[0] + u[0] * ds[0]
        q = s.reach(target, ns[0], rng)
        if q is None:
            continue
        i = s.cell(g, p["t_grid"])[0]
        touches[i] += 1
        hit = s.occlusions()
        np.add.at(occ[i], s.q_j[hit], 1)
        done += 1
    return touches, occ, attempts, misses


def visible_chunk(args):
    """Reaches to targets spread over the whole touched skin (rays onto the core from around
    it); returns (feasible touches, visible ones)."""
    seed, k, count = args
    s = _SCENE
    rng = np.random.default_rng([seed, 1_000_000 + k])
    a, b = s.r.core
    ax = (b - a) / np.linalg.norm(b - a)
    feas = vis = 0
    gid = np.zeros(1, np.int32)
    nrm = np.zeros(3)
    msk = np.zeros(6, np.uint8)
    msk[1] = 1
    for _ in range(count):
        c = a + rng.uniform() * (b - a)
        w = rng.normal(size=3)
        w -= (w @ ax) * ax
        w /= np.linalg.norm(w)
        x = s.mj.mj_ray(s.m, s.d, c + 0.3 * w, -w, msk, 1, -1, gid, nrm)
        if x < 0:
            continue
        target = c + 0.3 * w - w * x
        n = -nrm if nrm @ w < 0 else nrm.copy()  # outward: towards where the ray came from
        if s.reach(target, n, rng) is None:
            continue
        feas += 1
        vis += s.visible(target)
    return feas, vis


def run_pool(fn, robot, p, units):
    if p["processes"] <= 1:
        _init(robot, p)
        return [fn(u) for u in units]
    _init(robot, p)  # built once, inherited by the forked workers
    ctx = mp.get_context("fork")
    with ctx.Pool(p["processes"]) as pool:
        return pool.map(fn, units, chunksize=1)


def compose(p, touches, occ, q_total):
    nt, no = occ.shape
    n = touches.sum()
    pij = occ / (n * q_total)
    pnone = touches / n - pij.sum(1)
    return pij, pnone


def truth_pairs(scene: Scene, p: dict) -> list[tuple[int, int]]:
    tr, tc = grid(p["t_grid"])
    b0, b1 = scene.box
    pairs = []
    for i in range(tr * tc):
        r, c = divmod(i, tc)
        g = b0 + (b1 - b0) * np.array([(c + 0.5) / tc, (r + 0.5) / tr])
        pairs.append((i, int(scene.cell(g[None, :], p["o_grid"])[0])))
    return pairs


def toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        return repr(float(v))
    if isinstance(v, dict):
        return "{ " + ", ".join(f'"{k}" = {toml_value(x)}' for k, x in v.items()) + " }"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    return '"' + str(v).replace("\\", "\\\\").replace('"', '\\"') + '"'


def check(robot: str, wanted: int = 3) -> int:
    """Invariants of accepted touches: the probe sphere's centre sits at the touched point plus
    its radius along the outward normal, and the line of sight to the touched point is occluded
    by the touching arm (a touch the eye looks at is an occlusion)."""
    p = defaults(robot)
    p["ik_bank"] = 10000
    s = Scene(robot, p)
    rng = np.random.default_rng(11)
    gid = np.zeros(1, np.int32)
    found = 0
    for _ in range(4000):
        g = rng.uniform(*s.box)[None, :]
        o, u = s.r.gaze_rays(g)
        ds, ns = s.view(o, u)
        if ds[0] < 0:
            continue
        x = o[0] + u[0] * ds[0]
        if s.reach(x, ns[0], rng) is None:
            continue
        c, _ = s.r.tip()
        off = np.linalg.norm(c - (x + s.r.tip_radius * ns[0]))
        hit = s.mj.mj_ray(s.m, s.d, o[0], u[0], s.m_occ, 1, -1, gid, None)
        if off > p["touch_tol"] + 1e-9 or not (0 <= hit < ds[0]):
            print(f"{robot}: check failed: probe centre off by {off:.4f} m, line of sight hit at {hit:.4f} (surface {ds[0]:.4f})")
            return 1
        found += 1
        if found == wanted:
            print(f"{robot}: check ok ({wanted} touches)")
            return 0
    print(f"{robot}: check failed: fewer than {wanted} feasible touches in 4000 targets")
    return 1


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    if argv is None:
        argv = sys.argv[1:]
    if argv[:1] == ["--list-params"]:
        for robot in ("icub", "humanoid"):
            d = defaults(robot)
            print(f"\n{robot}:\n\n| parameter | default | unit | what |\n| --- | --- | --- | --- |")
            for k, (v, unit, why) in {**COMMON, **ROBOT_PARAMS[robot]}.items():
                print(f"| `{k}` | {d[k]} | {unit} | {why} |")
        return 0
    if argv[:1] == ["--check"] and len(argv) == 2:
        return check(argv[1])
    ap.add_argument("robot", choices=["icub", "humanoid"])
    ap.add_argument("--out", required=True, type=pathlib.Path)
    ap.add_argument("--param", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--seed", type=int, required=True)
    ap.add_argument("--samples", type=int, required=True, help="touching postures (Monte Carlo samples)")
    ap.add_argument("--name", default=None)
    a = ap.parse_args(argv)
    p = parse_params(a.robot, a.param)
    t0 = time.time()
    _init(a.robot, p)
    s = _SCENE
    name = a.name or a.out.name
    print(f"{name}: {s.limits_seen} of {s.limits_gazes} gazes within the limits see the {p['surface']}; "
          f"{s.q_seen} of {s.q_total} quadrature gazes in the box", file=sys.stderr)
    if s.limits_seen == 0:
        print(f"error: no gaze within the {a.robot}'s limits sees its {p['surface']}: the surface is unseeable, "
              "no o-node can ever fire; no table written", file=sys.stderr)
        return 2
    ch = p["chunk"]
    units = [(a.seed, k, min(ch, a.samples - k * ch)) for k in range((a.samples + ch - 1) // ch)]
    res = run_pool(table_chunk, a.robot, p, units)
    touches = np.array([r[0] for r in res])
    occ = np.array([r[1] for r in res])
    attempts = sum(r[2] for r in res)
    misses = sum(r[3] for r in res)
    t_table = time.time() - t0
    pij, pnone = compose(p, touches.sum(0), occ.sum(0), s.q_total)
    half = (len(units) + 1) // 2
    hij, hnone = compose(p, touches[:half].sum(0), occ[:half].sum(0), s.q_total)
    tol = float(max(np.abs(pij - hij).max(), np.abs(pnone - hnone).max()))
    nv = int(p["visible_share_samples"] * a.samples)
    vunits = [(a.seed, k, min(ch, nv - k * ch)) for k in range((nv + ch - 1) // ch)] if nv > 0 else []
    vres = run_pool(visible_chunk, a.robot, p, vunits) if vunits else []
    vfeas = sum(r[0] for r in vres)
    vvis = sum(r[1] for r in vres)
    elapsed = time.time() - t0
    out = a.out
    out.mkdir(parents=True, exist_ok=True)
    nt, no = pij.shape
    with open(out / "events.csv", "w") as f:
        f.write("i,j,p\n")
        for i in range(nt):
            for j in range(no):
                f.write(f"{i},{j},{rust_e(pij[i, j])}\n")
            f.write(f"{i},-1,{rust_e(max(pnone[i], 0.0))}\n")
    pairs = truth_pairs(s, p)
    # The engine refuses a true pair whose t- or o-node never co-occurs; truth.csv keeps the
    # pairs it can use, truth_geometric.csv every pair the geometry gives (bodies/stats.py).
    usable = [(i, j) for i, j in pairs if pij[i].sum() > 0 and pij[:, j].sum() > 0]
    for fname, rows in [("truth.csv", usable), ("truth_geometric.csv", pairs)]:
        with open(out / fname, "w") as f:
            f.write("t_node,o_node\n")
            for i, j in rows:
                f.write(f"{i},{j}\n")
    tr, tc = grid(p["t_grid"])
    orr, oc = grid(p["o_grid"])
    occ_rate = float(pij.sum())
    prov = {
        "generator": GENERATOR,
        "robot": a.robot,
        "packages": s.r.packages,
        "model_file": str(s.r.model_file.relative_to(s.r.model_file.parents[2])) if a.robot == "icub" else "gymnasium/envs/mujoco/assets/humanoid.xml",
        "model_sha256": __import__("robots").sha256(s.r.model_file),
        "seed": a.seed,
        "samples": a.samples,
        "tolerance": tol,
        "tolerance_rule": "max |p(all samples) - p(first half of the work units)| over all entries",
        "seconds": round(elapsed, 1),
        "seconds_table": round(t_table, 1),
        "processes": p["processes"],
        "reach_attempts": attempts,
        "reach_target_misses": misses,
        "reach_acceptance": round(a.samples / max(attempts - misses, 1), 4),
        "gaze_names": s.r.gaze_names,
        "gaze_box_deg": [list(np.round(np.rad2deg(s.box[0]), 3)), list(np.round(np.rad2deg(s.box[1]), 3))],
        "gaze_limits_deg": [list(np.round(np.rad2deg(s.r.gaze_lo), 3)), list(np.round(np.rad2deg(s.r.gaze_hi), 3))],
        "gazes_within_limits": s.limits_gazes,
        "gazes_within_limits_seeing_surface": s.limits_seen,
        "quadrature_gazes": s.q_total,
        "quadrature_gazes_seeing_surface": s.q_seen,
        "occlusion_rate": occ_rate,
        "truth_geometric": "truth_geometric.csv",
        "truth_pairs_geometric": len(pairs),
        "truth_pairs_usable": len(usable),
        "t_nodes_touched": int((touches.sum(0) > 0).sum()),
        "visible_share_reaches": vfeas,
        "visible_share": (vvis / vfeas) if vfeas else -1.0,
        "params": {k: v for k, v in sorted(p.items())},
    }
    desc = (f"{a.robot} touching its {p['surface']}: {nt} t-nodes ({p['t_grid']} view grid), {no} o-nodes "
            f"({p['o_grid']} over {'/'.join(s.r.gaze_names)}), reaching model, {a.samples} postures, seed {a.seed}")
    lines = [
        'format = "crossanchor-table-body/1"',
        f"name = {toml_value(name)}",
        f"nt = {nt}",
        f"no = {no}",
        'events = "events.csv"',
        'truth = "truth.csv"',
        f"description = {toml_value(desc)}",
        "",
        "[topology]",
        f"t = {{ grid = [{tr}, {tc}] }}",
        f"o = {{ grid = [{orr}, {oc}] }}",
        "",
        "[provenance]",
    ]
    for k, v in prov.items():
        if k != "params":
            lines.append(f"{k} = {toml_value(v)}")
    lines += ["", "[provenance.params]"]
    for k, v in prov["params"].items():
        lines.append(f"{k} = {toml_value(v)}")
    (out / "body.toml").write_text("\n".join(lines) + "\n")
    print(f"{name}: {a.samples} postures in {elapsed:.1f} s ({attempts} reaches, {misses} target misses), "
          f"occlusion rate {occ_rate:.4f}, visible share {prov['visible_share']:.3f}, tolerance {tol:.2e}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
