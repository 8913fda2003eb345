"""The two robot models of the table-body generator: the iCub (icub-models URDF) and the MuJoCo
humanoid (gymnasium's humanoid.xml asset), both read from the installed packages, each set up
as a touched surface held in a fixed posture, a touching arm with a probe, and a gaze."""

from __future__ import annotations

import hashlib
import importlib.metadata as md
import pathlib

import mujoco
import numpy as np

# Geom groups used for ray casting (mj_ray's geomgroup mask).
G_SURFACE, G_BLOCKER, G_OCCLUDER, G_OTHER = 1, 2, 3, 5


def mask(*groups: int) -> np.ndarray:
    m = np.zeros(6, dtype=np.uint8)
    for g in groups:
        m[g] = 1
    return m


def sha256(path: pathlib.Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def rot(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rotation matrix about a unit axis (Rodrigues)."""
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    k = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * (k @ k)


class Robot:
    """A compiled model with the roles the generator needs. Subclasses fill the fields."""

    name: str
    model: mujoco.MjModel
    data: mujoco.MjData
    model_file: pathlib.Path
    packages: dict
    arm_joints: list[str]
    gaze_names: list[str]
    gaze_lo: np.ndarray
    gaze_hi: np.ndarray
    tip_body: int
    tip_local: np.ndarray  # centre of the probe sphere in the tip body's frame
    tip_radius: float
    tip_axis_local: np.ndarray | None  # pointing direction of the probe (None: no orientation)
    surface_geoms: list[int]
    occluder_geoms: list[int]
    clearance_geoms: list[tuple[int, int]]  # (touching-arm geom, other body geom) hull checks
    pen_points: list[tuple[int, np.ndarray]]  # (body, local points) of the touching arm's surface
    core: tuple[np.ndarray, np.ndarray]  # segment inside the touched surface (star centre)

    def _finish(self) -> None:
        m = self.model
        m.geom_group[:] = G_OTHER
        m.geom_rgba[:, 3] = 1.0  # mj_ray skips invisible geoms
        for g in self.surface_geoms:
            m.geom_group[g] = G_SURFACE
        for g in self.occluder_geoms:
            m.geom_group[g] = G_OCCLUDER
        for g in self.blocker_geoms:
            m.geom_group[g] = G_BLOCKER
        ids = [m.joint(n).id for n in self.arm_joints]
        self.arm_qadr = np.array([m.jnt_qposadr[j] for j in ids])
        self.arm_dofadr = np.array([m.jnt_dofadr[j] for j in ids])
        self.arm_lo = np.array([m.jnt_range[j][0] for j in ids])
        self.arm_hi = np.array([m.jnt_range[j][1] for j in ids])
        self.qpos0 = self.data.qpos.copy()
        mujoco.mj_kinematics(m, self.data)

    def set_arm(self, q: np.ndarray) -> None:
        self.data.qpos[:] = self.qpos0
        self.data.qpos[self.arm_qadr] = q
        mujoco.mj_kinematics(self.model, self.data)

    def tip(self) -> tuple[np.ndarray, np.ndarray | None]:
        d = self.data
        r = d.xmat[self.tip_body].reshape(3, 3)
        p = d.xpos[self.tip_body] + r @ self.tip_local
        a = None if self.tip_axis_local is None else r @ self.tip_axis_local
        return p, a

    def gaze_rays(self, g: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        raise NotImplementedError


def _mesh_points(m: mujoco.MjModel, d: mujoco.MjData, geom: int) -> np.ndarray:
    """A mesh geom's vertices in its body's frame."""
    mid = m.geom_dataid[geom]
    v = m.mesh_vert[m.mesh_vertadr[mid] : m.mesh_vertadr[mid] + m.mesh_vertnum[mid]].astype(float)
    rg = d.geom_xmat[geom].reshape(3, 3)
    w = v @ rg.T + d.geom_xpos[geom]
    b = m.geom_bodyid[geom]
    rb = d.xmat[b].reshape(3, 3)
    return (w - d.xpos[b]) @ rb


def _geoms_of(m: mujoco.MjModel, bodies: list[str]) -> list[int]:
    ids = {m.body(b).id for b in bodies}
    return [g for g in range(m.ngeom) if m.geom_bodyid[g] in ids]


# ---------------------------------------------------------------- iCub

# The cyclopean eye point of the iCub v2 head (iKin iCubHeadCenter: the iCubEye v2 chain with the
# eyes' lateral offset set to 0) at zero torso and neck angles, in the root frame (x backward,
# y right, z up); the eyes look along -x there. Published in icub-main, iKinFwd.cpp.
ICUB_EYE_ROOT = np.array([-0.0564, 0.0, 0.3468])
ICUB_EYE_DIR_ROOT = np.array([-1.0, 0.0, 0.0])


class ICub(Robot):
    def __init__(self, p: dict):
        import icub_models

        self.name = "icub"
        self.model_file = icub_models.get_model_file(p["icub_model"])
        share = icub_models.get_models_path().parent
        txt = self.model_file.read_text().replace("package://iCub/", str(share) + "/")
        spec = mujoco.MjSpec.from_string(txt)
        side, other = ("r", "l") if p["touching_arm"] == "right" else ("l", "r")
        # The probe: a sphere at the index fingertip, added to the hand through MjSpec.
        m0 = spec.compile()
        d0 = mujoco.MjData(m0)
        mujoco.mj_kinematics(m0, d0)
        hand_geom = _geoms_of(m0, [f"{side}_hand"])[0]
        hv = _mesh_points(m0, d0, hand_geom)
        # Fingers extend along the hand frame's -x; the index finger is the one beside the thumb
        # (the thumb sticks out along +y at low z): tip = the most distal vertex in its z band.
        band = hv[np.abs(hv[:, 2] - p["index_z"]) < 0.006]
        tipv = band[np.argmin(band[:, 0])]
        mid_y = 0.5 * (band[:, 1].min() + band[:, 1].max())
        r = p["tip_radius"]
        axis = np.array([-1.0, 0.0, 0.0])
        centre = np.array([tipv[0] + r, mid_y, tipv[2]])
        hb = spec.body(f"{side}_hand")
        hb.add_geom(
            name="index_tip", type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[r, 0, 0], pos=centre,
            contype=0, conaffinity=1,  # contype = conaffinity = 0 would be discarded as visual by the URDF compiler
        )
        self.model = spec.compile()
        self.data = mujoco.MjData(self.model)
        m, d = self.model, self.data
        if self.model.ngeom != m0.ngeom + 1:
            raise RuntimeError("the index_tip probe sphere was not added to the model")
        self.packages = {
            "mujoco": mujoco.__version__,
            "icub-models": md.version("icub-models"),
            "numpy": np.__version__,
        }
        # The held (touched) arm's posture.
        held = {
            f"{other}_shoulder_pitch": p["held_shoulder_pitch"],
            f"{other}_shoulder_roll": p["held_shoulder_roll"],
            f"{other}_shoulder_yaw": p["held_shoulder_yaw"],
            f"{other}_elbow": p["held_elbow"],
            f"{other}_wrist_prosup": p["held_wrist_prosup"],
        }
        for n, v in held.items():
            d.qpos[m.jnt_qposadr[m.joint(n).id]] = np.deg2rad(v)
        self.arm_joints = [
            f"{side}_{n}"
            for n in ["shoulder_pitch", "shoulder_roll", "shoulder_yaw", "elbow", "wrist_prosup", "wrist_pitch", "wrist_yaw"]
        ]
        self.tip_body = m.body(f"{side}_hand").id
        self.tip_local = centre
        self.tip_radius = r
        self.tip_axis_local = axis
        arm_bodies = [f"{side}_{b}" for b in ["shoulder_3", "elbow_1", "forearm", "wrist_1", "hand"]]
        self.occluder_geoms = _geoms_of(m, arm_bodies)
        if p["surface"] == "forearm":
            self.surface_geoms = _geoms_of(m, [f"{other}_forearm"])
            self.blocker_geoms = _geoms_of(m, [f"{other}_{b}" for b in ["shoulder_3", "elbow_1", "wrist_1", "hand"]])
        else:  # trunk
            self.surface_geoms = _geoms_of(m, ["chest"])
            self.blocker_geoms = _geoms_of(m, [f"{other}_{b}" for b in ["shoulder_3", "elbow_1", "forearm", "wrist_1", "hand"]])
        # Hull checks of the touching hand and forearm against the rest of the body.
        others = _geoms_of(m, ["chest", "head", "neck_1", "neck_2", "torso_1", "torso_2"])
        if p["surface"] == "trunk":
            others = [g for g in others if g not in self.surface_geoms]
        mine = _geoms_of(m, [f"{side}_forearm", f"{side}_hand"])
        mine = [g for g in mine if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_MESH]
        self.clearance_geoms = [(a, b) for a in mine for b in others]
        mujoco.mj_kinematics(m, d)
        self.pen_points = [
            (m.geom_bodyid[g], _mesh_points(m, d, g))
            for g in _geoms_of(m, [f"{side}_forearm", f"{side}_wrist_1", f"{side}_hand"])
            if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_MESH
        ]
        # Gaze: the eye point and direction in the head frame.
        self.gaze_mode = p["gaze_joints"]
        self.head = m.body("head").id
        rh = d.xmat[self.head].reshape(3, 3)
        self.eye_head = rh.T @ (ICUB_EYE_ROOT - d.xpos[self.head])
        self.fwd_head = rh.T @ ICUB_EYE_DIR_ROOT
        self.up_head = rh.T @ np.array([0.0, 0.0, 1.0])
        self.lat_head = rh.T @ np.array([0.0, 1.0, 0.0])
        self.neck_qadr = [m.jnt_qposadr[m.joint(n).id] for n in ["neck_yaw", "neck_pitch"]]
        if self.gaze_mode == "neck":
            self.gaze_names = ["neck_yaw", "neck_pitch"]
            lo = [m.jnt_range[m.joint(n).id][0] for n in self.gaze_names]
            hi = [m.jnt_range[m.joint(n).id][1] for n in self.gaze_names]
            self.fixed = (np.deg2rad(p["eye_version"]), np.deg2rad(p["eye_tilt"]))
        else:
            self.gaze_names = ["eye_version", "eye_tilt"]
            lo = np.deg2rad([-p["eye_version_limit"], p["eye_tilt_min"]])
            hi = np.deg2rad([p["eye_version_limit"], p["eye_tilt_max"]])
            self.fixed = (np.deg2rad(p["neck_yaw"]), np.deg2rad(p["neck_pitch"]))
        self.gaze_lo, self.gaze_hi = np.array(lo, float), np.array(hi, float)
        sv = np.concatenate([v for g in self.surface_geoms for v in [self._world_vertices(g)]])
        self.core = _core_segment(sv)
        self._finish()

    def _world_vertices(self, g: int) -> np.ndarray:
        m, d = self.model, self.data
        mujoco.mj_kinematics(m, d)
        mid = m.geom_dataid[g]
        v = m.mesh_vert[m.mesh_vertadr[mid] : m.mesh_vertadr[mid] + m.mesh_vertnum[mid]].astype(float)
        return v @ d.geom_xmat[g].reshape(3, 3).T + d.geom_xpos[g]

    def gaze_rays(self, g: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        m, d = self.model, self.data
        n = len(g)
        o, u = np.empty((n, 3)), np.empty((n, 3))
        q = self.qpos0.copy()
        for k in range(n):
            if self.gaze_mode == "neck":
                yaw, pitch = g[k]
                ver, tilt = self.fixed
            else:
                ver, tilt = g[k]
                yaw, pitch = self.fixed
            q[self.neck_qadr[0]], q[self.neck_qadr[1]] = yaw, pitch
            d.qpos[:] = q
            mujoco.mj_kinematics(m, d)
            rh = d.xmat[self.head].reshape(3, 3)
            # Eye tilt about the head's lateral axis (positive up), then version about its vertical.
            e = rot(self.up_head, ver) @ rot(np.cross(self.fwd_head, self.up_head), tilt) @ self.fwd_head
            o[k] = d.xpos[self.head] + rh @ self.eye_head
            u[k] = rh @ e
        d.qpos[:] = self.qpos0
        mujoco.mj_kinematics(m, d)
        return o, u


def _core_segment(v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The principal axis of a limb's vertices, shortened by 15% at each end: the segment the
    inside test casts towards (a forearm is star-shaped about it)."""
    c = v.mean(0)
    _, _, vt = np.linalg.svd(v - c, full_matrices=False)
    ax = vt[0]
    t = (v - c) @ ax
    lo, hi = t.min(), t.max()
    span = hi - lo
    return c + ax * (lo + 0.15 * span), c + ax * (hi - 0.15 * span)


# ---------------------------------------------------------------- MuJoCo humanoid


class Humanoid(Robot):
    def __init__(self, p: dict):
        import importlib.util

        spec_g = importlib.util.find_spec("gymnasium")
        root = pathlib.Path(spec_g.origin).parent
        self.name = "humanoid"
        self.model_file = root / "envs" / "mujoco" / "assets" / "humanoid.xml"
        spec = mujoco.MjSpec.from_file(str(self.model_file))
        self.model = spec.compile()
        self.data = mujoco.MjData(self.model)
        m, d = self.model, self.data
        self.packages = {"mujoco": mujoco.__version__, "gymnasium": md.version("gymnasium"), "numpy": np.__version__}
        # Standing still: the free joint at its default, the held arm posed.
        side, other = ("right", "left") if p["touching_arm"] == "right" else ("left", "right")
        held = {
            f"{other}_shoulder1": p["held_shoulder1"],
            f"{other}_shoulder2": p["held_shoulder2"],
            f"{other}_elbow": p["held_elbow"],
        }
        for n, v in held.items():
            d.qpos[m.jnt_qposadr[m.joint(n).id]] = np.deg2rad(v)
        self.arm_joints = [f"{side}_shoulder1", f"{side}_shoulder2", f"{side}_elbow"]
        # The probe: the hand sphere itself (the model has no fingers).
        hg = m.geom(f"{side}_hand").id
        self.tip_body = m.geom_bodyid[hg]
        self.tip_local = m.geom_pos[hg].copy()
        self.tip_radius = float(m.geom_size[hg][0])
        self.tip_axis_local = None
        self.occluder_geoms = _geoms_of(m, [f"{side}_upper_arm", f"{side}_lower_arm"])
        if p["surface"] == "forearm":
            self.surface_geoms = [m.geom(f"{other}_larm").id]
            self.blocker_geoms = [m.geom(f"{other}_hand").id, m.geom(f"{other}_uarm1").id]
        else:
            self.surface_geoms = [m.geom("torso1").id, m.geom("uwaist").id]
            self.blocker_geoms = [m.geom(f"{other}_hand").id, m.geom(f"{other}_uarm1").id, m.geom(f"{other}_larm").id]
        # Primitive geoms: the hull distance is the exact distance, so penetration is judged by it.
        mine = [m.geom(f"{side}_larm").id, m.geom(f"{side}_uarm1").id]
        others = [m.geom(n).id for n in ["torso1", "head", "uwaist", "lwaist"]] + self.surface_geoms + self.blocker_geoms
        self.clearance_geoms = [(a, b) for a in mine for b in sorted(set(others))]
        self.clearance_geoms += [(hg, b) for b in sorted(set(others) - set(self.surface_geoms))]
        self.pen_points = []
        mujoco.mj_kinematics(m, d)
        self.head = m.body("torso").id
        hgeo = m.geom("head").id
        rh = d.xmat[self.head].reshape(3, 3)
        # The eye point: forward (+x) from the head sphere's centre by eye_forward.
        centre = d.geom_xpos[hgeo]
        eye = centre + np.array([p["eye_forward"], 0.0, p["eye_up"]])
        self.eye = eye
        self.fwd = rh @ np.array([1.0, 0.0, 0.0])
        self.up = rh @ np.array([0.0, 0.0, 1.0])
        self.lat = rh @ np.array([0.0, 1.0, 0.0])
        self.gaze_names = ["eye_version", "eye_tilt"]
        self.gaze_lo = np.deg2rad([-p["eye_version_limit"], p["eye_tilt_min"]])
        self.gaze_hi = np.deg2rad([p["eye_version_limit"], p["eye_tilt_max"]])
        g = self.surface_geoms[0]
        a = d.geom_xpos[g] + d.geom_xmat[g].reshape(3, 3) @ np.array([0, 0, m.geom_size[g][1]])
        b = d.geom_xpos[g] - d.geom_xmat[g].reshape(3, 3) @ np.array([0, 0, m.geom_size[g][1]])
        self.core = (a, b)
        self._finish()

    def gaze_rays(self, g: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        n = len(g)
        o = np.repeat(self.eye[None, :], n, 0)
        u = np.empty((n, 3))
        for k in range(n):
            ver, tilt = g[k]
            # y is the humanoid's left: positive version turns left, positive tilt looks up.
            u[k] = rot(self.up, ver) @ rot(np.cross(self.fwd, self.up), tilt) @ self.fwd
        return o, u


ROBOTS = {"icub": ICub, "humanoid": Humanoid}
