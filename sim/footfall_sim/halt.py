"""The robot's own stop when the controller's references run out (a cut link, a dead controller).

Holding the last reference pose falls 0.6-2 s later at every phase of a walk: the CoM keeps the
momentum that the plan's next step would have caught. The halt plans that step and the stop itself
from the last reference sample, and appends it to the reference the low-level controller tracks:

1. **DCM plan (LIPM).** ``xi = c + c'/omega``; with the ZMP ``p`` held over 1 ms,
   ``xi(t) = p + (xi0 - p) e^(omega t)`` and ``c(t) = p + (c0 - p) e^(-omega t) +
   (xi0 - p) sinh(omega t)``. The ZMP is ``p = xi + (xi - g) / (omega tau)`` (the DCM converges
   to ``g`` in ``tau``), projected into the support: the stance sole (less ``margin``) until
   touchdown, ``g`` its centre; then both soles, ``g`` their midpoint.
2. **Capturing step.** A foot in the air lands in ``T`` where the predicted DCM at touchdown is
   the midpoint of the two soles (``landing = 2 xi(T) - stance``), projected into a step's reach
   (``reach``, in the stance sole's frame) and at the swing sole's yaw (within ``yaw_max`` of the
   stance's). ``T`` follows from the distance at ``swing_speed`` (quintic peak
   speed ``1.875 d / T``), within ``swing_time``. The swing is a quintic from the sole's reference
   position and velocity to rest on the ground, lifted to ``clearance`` if it starts lower.
3. **Whole-body IK** at the reference's 5 ms: both soles' poses, the CoM (at the last sample's
   height), the base orientation of the last sample; the upper body keeps its joints. 18 unknowns
   (base and legs), Newton steps warm-started from the previous sample.

The plan ends with the robot standing still; the robot node holds its last sample until the
controller's references agree with where the feet are (``node.py``). The halt knows no obstacles.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields

import mujoco
import numpy as np

from . import geometry
from .model import SOLES

G = 9.81
_STILL = 4  # samples at rest that end a halt


@dataclass
class HaltSettings:
    """The halt's parameters; ``validate`` checks them."""

    tau: float = 0.25  # s, DCM convergence time constant
    duration: float = 1.5  # s of standing still after touchdown (about 6 tau)
    margin: float = 0.015  # m, the ZMP's distance inside the sole edges
    swing_speed: float = 0.8  # m/s, the swing's peak horizontal speed
    swing_time: tuple[float, float] = (0.3, 0.6)  # s, touchdown time bounds
    clearance: float = 0.03  # m, swing height for a sole that starts lower
    # Where the right sole may land in the frame of the left one (mirrored for the left), m: the
    # NMPC's reachable polygon (config/hrp2.toml [reachability]) cut at 0.35 m to the side, where
    # the legs' roll limits end (the dynamic filter's IK refuses most of `sideways`' 0.35-0.4 m steps).
    reach: tuple = ((-0.28, -0.2), (-0.2, -0.3), (-0.1, -0.35), (0.1, -0.35), (0.2, -0.3), (0.28, -0.2))
    yaw_max: float = 0.17  # rad, landing yaw against the stance's (config/hrp2.toml theta_max)
    ik_iterations: int = 3

    def validate(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if f.name == "reach":
                continue
            vals = v if isinstance(v, tuple) else (v,)
            if not all(math.isfinite(x) and x >= 0 for x in vals):
                raise ValueError(f"halt {f.name} = {v}: must be finite and >= 0")
        if self.tau <= 0 or self.swing_speed <= 0 or self.ik_iterations < 1:
            raise ValueError("halt tau, swing_speed > 0 and ik_iterations >= 1")
        lo, hi = self.swing_time
        if not lo < hi:
            raise ValueError(f"halt swing_time = {(lo, hi)}: lower bound below the upper")
        pts = np.asarray(self.reach, dtype=float)
        if pts.ndim != 2 or pts.shape[1] != 2 or len(geometry.convex_hull(pts)) < 3 or not np.isfinite(pts).all():
            raise ValueError(f"halt reach = {self.reach}: a convex polygon of at least 3 (x, y) vertices")
        if not (pts[:, 1] < 0).all():
            raise ValueError("halt reach: the right sole's landings, to the left sole's right (y < 0)")

    def as_dict(self) -> dict:
        return asdict(self)


@dataclass
class Halt:
    """A halt plan: samples after the last reference one, and what it decided."""

    t: np.ndarray  # (n,)
    qpos: np.ndarray  # (n, nq)
    qvel: np.ndarray  # (n, nv)
    swing: str | None  # the sole that lands ("l_sole"/"r_sole"), None from double support
    touchdown: float  # s after the last reference sample (0 from double support)
    landing: np.ndarray | None  # world x, y, yaw of the landing sole
    dcm_end: np.ndarray  # the planned DCM at the end, against the soles' midpoint (m)
    ik_error: float  # largest task error of the IK over the plan (m or rad)


def _quintic(x0: float, v0: float, x1: float, T: float, s: np.ndarray) -> np.ndarray:
    """Positions at ``s * T`` of the quintic from ``(x0, v0, 0)`` to ``(x1, 0, 0)`` in ``T``."""
    d, vT = x1 - x0, v0 * T
    return x0 + vT * s + (10 * d - 6 * vT) * s**3 + (-15 * d + 8 * vT) * s**4 + (6 * d - 3 * vT) * s**5


def _rot_error(R_target: np.ndarray, R: np.ndarray) -> np.ndarray:
    """World-frame rotation taking ``R`` to ``R_target`` (small-angle vector)."""
    E = R_target @ R.T
    return 0.5 * np.array([E[2, 1] - E[1, 2], E[0, 2] - E[2, 0], E[1, 0] - E[0, 1]])


def _rz(yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


class _Dcm:
    """The LIPM's CoM and DCM under a ZMP held over each step ``h`` (exact)."""

    def __init__(self, c: np.ndarray, cv: np.ndarray, omega: float, h: float):
        self.c, self.xi, self.w, self.h = c.copy(), c + cv / omega, omega, h
        self.e, self.ei = math.exp(omega * h), math.exp(-omega * h)

    def step(self, p: np.ndarray) -> None:
        xi0 = self.xi - p
        self.c = p + (self.c - p) * self.ei + xi0 * (self.e - self.ei) / 2
        self.xi = p + xi0 * self.e


def plan(ctl, k: int, settings: HaltSettings | None = None, start: float | None = None) -> Halt:
    """The halt from reference sample ``k`` of ``ctl`` (a ``controller.Controller``); its first
    sample one period after ``start`` (default: sample ``k``'s time; later when the reference has
    been held since)."""
    s = settings or HaltSettings()
    s.validate()
    ref, robot = ctl.ref, ctl.robot
    m = robot.model
    dt = float(ref.t[k] - ref.t[k - 1]) if k > 0 else 0.005
    omega = ctl.omega
    pos, Rs = ctl.sole_pos[k], ctl.sole_R[k]
    prev = ctl.sole_pos[k - 1] if k > 0 else pos
    yaw = [math.atan2(R[1, 0], R[0, 0]) for R in Rs]
    corners = geometry.sole_corners(ctl.foot_center, ctl.foot_size - 2 * s.margin)
    center = lambda xy, a: xy[:2] + geometry.rot2(a) @ ctl.foot_center[:2]  # noqa: E731  the sole box's centre
    up = [float(pos[i, 2]) > 1e-3 for i in range(2)]
    swing = None if not any(up) else (0 if up[0] else 1)
    c0, cv0 = ctl.com_mb[k][:2].copy(), ctl.comvel_mb[k][:2].copy()
    h_int = 0.001
    per_sample = max(1, int(round(dt / h_int)))

    def stance_only(T: float) -> tuple[_Dcm, list]:
        """The DCM plan over the single support until ``T``; the CoM at each 1 ms."""
        st = 1 - swing
        poly = geometry.place(corners, pos[st, :2], geometry.rot2(yaw[st]))
        g = center(pos[st], yaw[st])
        dcm, cs = _Dcm(c0, cv0, omega, h_int), []
        for _ in range(int(round(T / h_int))):
            dcm.step(geometry.project(poly, dcm.xi + (dcm.xi - g) / (omega * s.tau)))
            cs.append(dcm.c.copy())
        return dcm, cs

    T, landing, com_path = 0.0, None, []
    feet_xy = [pos[0, :2].copy(), pos[1, :2].copy()]
    if swing is not None:
        st = 1 - swing
        R2 = geometry.rot2(yaw[st])
        stance_c = center(pos[st], yaw[st])
        mirror = np.array([1.0, -1.0 if swing == 0 else 1.0])  # the left sole lands to the stance's left
        reach = geometry.convex_hull(np.asarray(s.reach, dtype=float))
        land_yaw = yaw[st] + geometry.clip(math.remainder(yaw[swing] - yaw[st], math.tau), -s.yaw_max, s.yaw_max)
        to_center = geometry.rot2(land_yaw) @ ctl.foot_center[:2]  # a sole's origin to its box's centre
        T = s.swing_time[0]
        for _ in range(3):  # the landing and its duration depend on each other
            dcm, com_path = stance_only(T)
            # The landing sole's box centre puts the soles' midpoint on the DCM; its origin reachable.
            local = R2.T @ (2 * dcm.xi - stance_c - to_center - pos[st, :2])
            local = mirror * geometry.project(reach, mirror * local)
            land_xy = pos[st, :2] + R2 @ local
            dist = float(np.linalg.norm(land_xy - pos[swing, :2]))
            T_new = geometry.clip(1.875 * dist / s.swing_speed, *s.swing_time)
            T_new = math.ceil(T_new / dt - 1e-9) * dt
            if abs(T_new - T) < 1e-9:
                break
            T = T_new
        dcm, com_path = stance_only(T)
        landing = np.array([land_xy[0], land_xy[1], land_yaw])
        feet_xy[swing] = land_xy
        yaw_end = list(yaw)
        yaw_end[swing] = land_yaw
    else:
        dcm = _Dcm(c0, cv0, omega, h_int)
        yaw_end = list(yaw)
    # Double support: both soles, the DCM to their midpoint.
    poly = geometry.convex_hull(np.concatenate(
        [geometry.place(corners, feet_xy[i], geometry.rot2(yaw_end[i])) for i in range(2)]))
    mid = 0.5 * (center(feet_xy[0], yaw_end[0]) + center(feet_xy[1], yaw_end[1]))
    for _ in range(int(round(s.duration / h_int))):
        dcm.step(geometry.project(poly, dcm.xi + (dcm.xi - mid) / (omega * s.tau)))
        com_path.append(dcm.c.copy())
    com = np.array(com_path[per_sample - 1 :: per_sample])
    n = len(com)

    # Sole targets per sample.
    targets = np.repeat(pos[None], n, axis=0)
    rot_t = np.repeat(Rs[None], n, axis=0)
    if swing is not None:
        v0 = (pos[swing] - prev[swing]) / dt
        ns = int(round(T / dt))
        u = np.arange(1, ns + 1) / ns
        for a in range(2):
            targets[:ns, swing, a] = _quintic(pos[swing, a], v0[a], landing[a], T, u)
        z = np.maximum(_quintic(pos[swing, 2], v0[2], 0.0, T, u), 0.0)
        lift = max(0.0, s.clearance - float(pos[swing, 2]))
        z += lift * 64 * u**3 * (1 - u) ** 3
        targets[:ns, swing, 2] = z
        targets[ns:, swing, :2] = landing[:2]
        targets[ns:, swing, 2] = 0.0
        yaws = _quintic(yaw[swing], 0.0, landing[2], T, u)
        for j in range(n):
            rot_t[j, swing] = _rz(float(yaws[min(j, ns - 1)]))

    # Whole-body IK.
    d = mujoco.MjData(m)
    q = ref.qpos[k].copy()
    d.qpos[:] = q
    mujoco.mj_kinematics(m, d)
    R_base = d.xmat[robot.root_body].reshape(3, 3).copy()
    z_com = float(ctl.com_mb[k][2])
    cols = np.concatenate([np.arange(6), ctl.leg_dofs["l_sole"], ctl.leg_dofs["r_sole"]])
    jacp, jacr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
    J, e = np.zeros((18, 18)), np.zeros(18)
    dq = np.zeros(m.nv)
    qpos, ik_error = np.zeros((n, m.nq)), 0.0
    for j in range(n):
        target_com = np.array([com[j, 0], com[j, 1], z_com])
        for it in range(s.ik_iterations + 1):
            d.qpos[:] = q
            mujoco.mj_kinematics(m, d)
            mujoco.mj_comPos(m, d)
            for i, sole in enumerate(SOLES):
                sid = robot.sole_site[sole]
                e[6 * i : 6 * i + 3] = targets[j, i] - d.site_xpos[sid]
                e[6 * i + 3 : 6 * i + 6] = _rot_error(rot_t[j, i], d.site_xmat[sid].reshape(3, 3))
            e[12:15] = target_com - d.subtree_com[robot.root_body]
            e[15:18] = _rot_error(R_base, d.xmat[robot.root_body].reshape(3, 3))
            if it == s.ik_iterations:
                ik_error = max(ik_error, float(np.abs(e).max()))
                break
            for i, sole in enumerate(SOLES):
                mujoco.mj_jacSite(m, d, jacp, jacr, robot.sole_site[sole])
                J[6 * i : 6 * i + 3] = jacp[:, cols]
                J[6 * i + 3 : 6 * i + 6] = jacr[:, cols]
            mujoco.mj_jacSubtreeCom(m, d, jacp, robot.root_body)
            J[12:15] = jacp[:, cols]
            mujoco.mj_jacBody(m, d, None, jacr, robot.root_body)
            J[15:18] = jacr[:, cols]
            try:
                x = np.linalg.solve(J, e)
            except np.linalg.LinAlgError:
                x = np.linalg.lstsq(J, e, rcond=None)[0]
            dq[:] = 0.0
            dq[cols] = x
            mujoco.mj_integratePos(m, q, dq, 1.0)
        qpos[j] = q
    # At rest at the end: a few still samples, so that the reference's accelerations (differences
    # of these velocities) end at zero and the held last sample has the ZMP under the CoM.
    qpos = np.concatenate([qpos, np.repeat(qpos[-1:], _STILL, axis=0)])
    t0 = float(ref.t[k]) if start is None else max(float(start), float(ref.t[k]))
    times = t0 + dt * np.arange(1, len(qpos) + 1)
    qvel = np.zeros((len(qpos), m.nv))
    last = ref.qpos[k]
    for j in range(n):
        mujoco.mj_differentiatePos(m, qvel[j], dt, last, qpos[j])
        last = qpos[j]
    return Halt(t=times, qpos=qpos, qvel=qvel, swing=None if swing is None else SOLES[swing], touchdown=T,
                landing=landing, dcm_end=dcm.xi - mid, ik_error=ik_error)


def sole_poses(robot, d: mujoco.MjData, qpos: np.ndarray) -> np.ndarray:
    """Both soles' ``x, y, z, yaw`` (left, right) for ``qpos``; ``d``: scratch data of ``robot``."""
    d.qpos[:] = qpos
    mujoco.mj_kinematics(robot.model, d)
    out = np.zeros((2, 4))
    for i, sole in enumerate(SOLES):
        sid = robot.sole_site[sole]
        R = d.site_xmat[sid]
        out[i, :3] = d.site_xpos[sid]
        out[i, 3] = math.atan2(R[3], R[0])
    return out


def disagreement(soles: np.ndarray, standing: np.ndarray, tol_xy: float = 0.02, tol_yaw: float = 0.05) -> str | None:
    """Why a reference with ``soles`` cannot take over from a robot standing on ``standing`` (both
    ``sole_poses``), or None: both soles on the ground, each within ``tol_xy`` m and ``tol_yaw``
    rad of where it stands."""
    if soles[:, 2].max() > 1e-3:
        return f"a sole {soles[:, 2].max():.3f} m above the ground"
    dxy = max(float(np.linalg.norm(soles[i, :2] - standing[i, :2])) for i in range(2))
    dyaw = max(abs(math.remainder(float(soles[i, 3] - standing[i, 3]), math.tau)) for i in range(2))
    if dxy > tol_xy or dyaw > tol_yaw:
        return f"its soles {dxy:.3f} m and {dyaw:.3f} rad from where the robot stands"
    return None


class Blend:
    """Joins resumed references to the pose the robot holds: each sample is moved by the share of
    the difference at the first one that is left, ``1 - (t - t0) / duration``, its velocity by the
    rate of that fade."""

    def __init__(self, model: mujoco.MjModel, q_hold: np.ndarray, q_first: np.ndarray, t0: float, duration: float):
        self.m, self.t0, self.T = model, t0, duration
        self.off = np.zeros(model.nv)
        mujoco.mj_differentiatePos(model, self.off, 1.0, q_first, q_hold)

    def apply(self, t: np.ndarray, qpos: np.ndarray, qvel: np.ndarray) -> bool:
        """Moves the samples (in place); True once past the fade."""
        for j in range(len(t)):
            left = 1.0 - (float(t[j]) - self.t0) / self.T
            if left <= 0.0:
                continue
            mujoco.mj_integratePos(self.m, qpos[j], self.off, left)
            qvel[j] -= self.off / self.T
        return float(t[-1]) - self.t0 >= self.T if len(t) else False
