"""The robot's own stop when the controller's references run out (a cut link, a dead controller).

Holding the last reference pose falls 0.6-2 s later at every phase of a walk: the CoM keeps the
momentum that the plan's next step would have caught. The halt plans that step and the stop itself
from the last reference sample, and appends it to the reference the low-level controller tracks:

1. **DCM plan (LIPM).** ``xi = c + c'/omega``; with the ZMP ``p`` held over 1 ms,
   ``xi(t) = p + (xi0 - p) e^(omega t)`` and ``c(t) = p + (c0 - p) e^(-omega t) +
   (xi0 - p) sinh(omega t)``. The ZMP is ``p = xi + (xi - g) / (omega tau)`` (the DCM converges
   to ``g`` in ``tau``), projected into the support: the stance sole (less ``margin``) until
   touchdown, ``g`` its centre; then both soles, ``g`` their midpoint.
2. **Capturing step.** A foot in the air lands where the DCM predicted at touchdown is the
   midpoint of the two soles (``landing = 2 xi(T) - stance``), projected into a step's reach
   (``reach``, in the stance sole's frame), at the swing sole's yaw within ``yaw_max`` of the
   stance's. The touchdown time ``T`` is the earliest on the 5 ms grid within ``swing_time`` at
   which the swing gets there within ``swing_speed`` and ``swing_acceleration`` and the DCM lies
   inside the two soles (else the one that leaves it least outside: ``capture_miss``). The swing
   is a quintic from the sole's reference position and velocity to rest on the ground, lifted to
   ``clearance`` if it starts lower. A landing whose IK fails or passes a leg joint's range is
   moved back towards the nominal stance.
3. **Whole-body IK** at the reference's 5 ms: both soles' poses, the CoM (at the last sample's
   height, which gives way first where a stretched leg cannot keep it), the base orientation of
   the last sample; the upper body keeps its joints. 18 unknowns (base and legs), damped
   Gauss-Newton steps warm-started from the previous sample.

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
    margin: float = 0.01  # m, the ZMP's distance inside the sole edges
    # The swing's peak speed and acceleration, m/s and m/s^2: within the controller's own late
    # landing limits (config/hrp2.toml [swing]: 2.0 m/s, 20 m/s^2; its nominal swing 1.07, 4.7).
    swing_speed: float = 1.5
    swing_acceleration: float = 15.0
    swing_time: tuple[float, float] = (0.15, 0.6)  # s, touchdown time bounds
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
        if self.tau <= 0 or self.swing_speed <= 0 or self.swing_acceleration <= 0 or self.ik_iterations < 1:
            raise ValueError("halt tau, swing_speed, swing_acceleration > 0 and ik_iterations >= 1")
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
    shrinks: int = 0  # times the landing was moved back towards the nominal stance (IK, joint ranges)
    capture_miss: float = 0.0  # m: the DCM at touchdown outside the soles (0: captured by one step)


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
    been held since).

    A landing whose whole-body IK does not reach its targets (``IK_TOLERANCE``) or takes a leg
    joint past its range (by more than the reference itself at ``k``, plus ``LIMIT_SLACK``) is
    moved a quarter of the way back towards the nominal stance, at most ``SHRINKS`` times and while
    that helps; the best plan is kept: one that captures the DCM, then one whose IK converged,
    then the least past the joints' ranges."""
    s = settings or HaltSettings()
    s.validate()
    ref = ctl.ref
    dt = float(ref.t[k] - ref.t[k - 1]) if k > 0 else 0.005
    pos, Rs = ctl.sole_pos[k], ctl.sole_R[k]
    yaw = [math.atan2(R[1, 0], R[0, 0]) for R in Rs]
    up = [float(pos[i, 2]) > 1e-3 for i in range(2)]
    swing = None if not any(up) else (0 if up[0] else 1)
    ik = _Ik(ctl, k)
    allowed = ik.limit_excess(ref.qpos[k : k + 1]) + LIMIT_SLACK
    shrink, best, last = 1.0, None, None
    for attempt in range(SHRINKS + 1):
        T, landing, dcm, com_path, miss = _step(ctl, k, s, swing, yaw, dt, shrink)
        feet_xy = [pos[0, :2].copy(), pos[1, :2].copy()]
        yaw_end = list(yaw)
        if swing is not None:
            feet_xy[swing], yaw_end[swing] = landing[:2], landing[2]
        mid = _stand(ctl, s, dcm, com_path, feet_xy, yaw_end)
        per = max(1, int(round(dt / _H)))
        com = np.array(com_path[per - 1 :: per])
        targets, rot_t = _sole_targets(ctl, k, s, swing, landing, T, dt, len(com))
        qpos, ik_error = ik.solve(com, targets, rot_t, s.ik_iterations)
        score = (miss > 0.0, not ik_error < IK_TOLERANCE, max(0.0, ik.limit_excess(qpos) - allowed))
        if best is None or score < best[0]:
            best = (score, attempt, T, landing, dcm.xi - mid, qpos, ik_error, miss)
        if swing is None or score == (False, False, 0.0) or (last is not None and score >= last):
            break
        last = score
        shrink *= 0.75
    _, attempt, T, landing, dcm_end, qpos, ik_error, miss = best
    m = ctl.robot.model
    # At rest at the end: a few still samples, so that the reference's accelerations (differences
    # of these velocities) end at zero and the held last sample has the ZMP under the CoM.
    qpos = np.concatenate([qpos, np.repeat(qpos[-1:], _STILL, axis=0)])
    t0 = float(ref.t[k]) if start is None else max(float(start), float(ref.t[k]))
    times = t0 + dt * np.arange(1, len(qpos) + 1)
    qvel = np.zeros((len(qpos), m.nv))
    prev = ref.qpos[k]
    for j in range(len(qpos) - _STILL):
        mujoco.mj_differentiatePos(m, qvel[j], dt, prev, qpos[j])
        prev = qpos[j]
    return Halt(t=times, qpos=qpos, qvel=qvel, swing=None if swing is None else SOLES[swing], touchdown=T,
                landing=landing, dcm_end=dcm_end, ik_error=ik_error, shrinks=attempt, capture_miss=miss)


_H = 0.001  # s, the DCM plan's integration step
IK_TOLERANCE = 1e-6  # m or rad: a halt sample's IK reached its targets
LIMIT_SLACK = 0.01  # rad past a leg joint's range beyond what the reference itself had
SHRINKS = 3  # landings moved back towards the nominal stance, at most
CONVERGED = 1e-10  # m or rad: the IK of a sample needs no further step


def _center(ctl, xy: np.ndarray, yaw: float) -> np.ndarray:
    """The centre of a sole's box for the sole frame at ``xy`` turned by ``yaw``."""
    return xy[:2] + geometry.rot2(yaw) @ ctl.foot_center[:2]


def _corners(ctl, s: HaltSettings) -> np.ndarray:
    return geometry.sole_corners(ctl.foot_center, ctl.foot_size - 2 * s.margin)


def _step(ctl, k: int, s: HaltSettings, swing: int | None, yaw: list, dt: float, shrink: float):
    """The single support until touchdown: its duration, the landing ``(x, y, yaw)``, the DCM plan
    at touchdown and the CoM every 1 ms, and how far (m) the DCM at touchdown is outside the two
    soles' support (0: capturable by standing). ``shrink``: the share of the capturing landing's
    offset from the nominal stance that is kept.

    Each touchdown time on the 5 ms grid within ``swing_time`` is tried: the landing for the DCM
    predicted then, reachable, and the swing to it within ``swing_speed`` and
    ``swing_acceleration`` (a quintic's peaks ``1.875 d / T`` and ``5.77 d / T^2``); the earliest
    that captures the DCM is taken, else the one that leaves it least outside."""
    pos = ctl.sole_pos[k]
    c0, cv0 = ctl.com_mb[k][:2].copy(), ctl.comvel_mb[k][:2].copy()
    if swing is None:
        return 0.0, None, _Dcm(c0, cv0, ctl.omega, _H), [], 0.0
    st = 1 - swing
    R2 = geometry.rot2(yaw[st])
    stance_c = _center(ctl, pos[st], yaw[st])
    corners = _corners(ctl, s)
    poly = geometry.place(corners, pos[st, :2], R2)
    mirror = np.array([1.0, -1.0 if swing == 0 else 1.0])  # the left sole lands to the stance's left
    reach = geometry.convex_hull(np.asarray(s.reach, dtype=float))
    nominal = mirror * np.array([0.0, -0.2])
    land_yaw = yaw[st] + geometry.clip(math.remainder(yaw[swing] - yaw[st], math.tau), -s.yaw_max, s.yaw_max)
    to_center = geometry.rot2(land_yaw) @ ctl.foot_center[:2]  # a sole's origin to its box's centre
    # The single support's DCM plan up to the latest touchdown, kept at each sample.
    per = max(1, int(round(dt / _H)))
    n_max = int(round(s.swing_time[1] / dt))
    dcm, cs, at = _Dcm(c0, cv0, ctl.omega, _H), [], []
    for i in range(n_max * per):
        dcm.step(geometry.project(poly, dcm.xi + (dcm.xi - stance_c) / (ctl.omega * s.tau)))
        cs.append(dcm.c.copy())
        if (i + 1) % per == 0:
            at.append((dcm.c.copy(), dcm.xi.copy()))
    best = None
    for n in range(max(1, int(math.ceil(s.swing_time[0] / dt - 1e-9))), n_max + 1):
        T = n * dt
        xi = at[n - 1][1]
        # The landing sole's box centre puts the soles' midpoint on the DCM; its origin reachable.
        local = R2.T @ (2 * xi - stance_c - to_center - pos[st, :2])
        local = mirror * geometry.project(reach, mirror * local)
        local = nominal + shrink * (local - nominal)
        land_xy = pos[st, :2] + R2 @ local
        d = float(np.linalg.norm(land_xy - pos[swing, :2]))
        if 1.875 * d / T > s.swing_speed or 5.77 * d / T**2 > s.swing_acceleration:
            continue
        hull = geometry.convex_hull(np.concatenate([poly, geometry.place(corners, land_xy, geometry.rot2(land_yaw))]))
        miss = float(np.linalg.norm(geometry.project(hull, xi) - xi))
        if best is None or miss < best[0] - 1e-9:
            best = (miss, n, land_xy)
        if miss == 0.0:
            break
    if best is None:  # no touchdown time lets the swing get there: the latest, at full reach
        best = (math.inf, n_max, land_xy)
    miss, n, land_xy = best
    c, xi = at[n - 1]
    end = _Dcm(c, np.zeros(2), ctl.omega, _H)
    end.xi = xi.copy()
    return n * dt, np.array([land_xy[0], land_xy[1], land_yaw]), end, cs[: n * per], miss


def _stand(ctl, s: HaltSettings, dcm: _Dcm, com_path: list, feet_xy: list, yaw_end: list) -> np.ndarray:
    """Double support after touchdown: the DCM to the soles' midpoint (returned), ``com_path``
    extended every 1 ms."""
    corners = _corners(ctl, s)
    poly = geometry.convex_hull(np.concatenate(
        [geometry.place(corners, feet_xy[i], geometry.rot2(yaw_end[i])) for i in range(2)]))
    mid = 0.5 * (_center(ctl, feet_xy[0], yaw_end[0]) + _center(ctl, feet_xy[1], yaw_end[1]))
    for _ in range(int(round(s.duration / _H))):
        dcm.step(geometry.project(poly, dcm.xi + (dcm.xi - mid) / (ctl.omega * s.tau)))
        com_path.append(dcm.c.copy())
    return mid


def _sole_targets(ctl, k: int, s: HaltSettings, swing: int | None, landing, T: float, dt: float, n: int):
    """Both soles' positions and rotations at each of the ``n`` samples."""
    pos, Rs = ctl.sole_pos[k], ctl.sole_R[k]
    targets = np.repeat(pos[None], n, axis=0)
    rot_t = np.repeat(Rs[None], n, axis=0)
    if swing is None:
        return targets, rot_t
    prev = ctl.sole_pos[k - 1] if k > 0 else pos
    v0 = (pos[swing] - prev[swing]) / dt
    ns = int(round(T / dt))
    u = np.arange(1, ns + 1) / ns
    for a in range(2):
        targets[:ns, swing, a] = _quintic(pos[swing, a], v0[a], landing[a], T, u)
    z = np.maximum(_quintic(pos[swing, 2], v0[2], 0.0, T, u), 0.0)
    lift = max(0.0, s.clearance - float(pos[swing, 2]))
    targets[:ns, swing, 2] = z + lift * 64 * u**3 * (1 - u) ** 3
    targets[ns:, swing, :2] = landing[:2]
    targets[ns:, swing, 2] = 0.0
    yaw0 = math.atan2(Rs[swing][1, 0], Rs[swing][0, 0])
    yaws = _quintic(yaw0, 0.0, landing[2], T, u)
    for j in range(n):
        rot_t[j, swing] = _rz(float(yaws[min(j, ns - 1)]))
    return targets, rot_t


class _Ik:
    """Whole-body IK of the halt: both soles (6 each), the CoM (3, at sample ``k``'s height) and the
    base orientation of sample ``k`` (3); unknowns the base (6) and the legs (12). Gauss-Newton
    steps of the weighted, damped least squares ``(J' W J + lambda I) x = J' W e``, each limited to
    ``STEP_MAX`` per unknown, warm-started from the previous sample. The CoM's height and the base
    orientation weigh less (``W_HEIGHT``, ``W_BASE``): where a stretched stance leg cannot keep
    the CoM's height they give way, not the soles. ``solve``'s error is that of the soles and the
    CoM's ground position."""

    STEP_MAX = 0.2
    W_HEIGHT, W_BASE, DAMPING = 0.01, 0.1, 1e-8

    def __init__(self, ctl, k: int):
        self.robot, self.m = ctl.robot, ctl.robot.model
        m = self.m
        self.d = mujoco.MjData(m)
        self.q0 = ctl.ref.qpos[k].copy()
        self.d.qpos[:] = self.q0
        mujoco.mj_kinematics(m, self.d)
        self.R_base = self.d.xmat[self.robot.root_body].reshape(3, 3).copy()
        self.z_com = float(ctl.com_mb[k][2])
        legs = np.concatenate([ctl.leg_dofs["l_sole"], ctl.leg_dofs["r_sole"]])
        self.cols = np.concatenate([np.arange(6), legs])
        # Leg hinge joints with a range: qpos address, low, high.
        self.ranges = [(int(m.jnt_qposadr[j]), *m.jnt_range[j]) for j in range(m.njnt)
                       if m.jnt_limited[j] and m.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE and int(m.jnt_dofadr[j]) in legs]

    def limit_excess(self, qpos: np.ndarray) -> float:
        """The largest excursion (rad) of a leg joint past its range over ``qpos`` (0 if none)."""
        return max([0.0] + [max(lo - float(qpos[:, a].min()), float(qpos[:, a].max()) - hi) for a, lo, hi in self.ranges])

    def solve(self, com: np.ndarray, targets: np.ndarray, rot_t: np.ndarray, iterations: int):
        m, d, r = self.m, self.d, self.robot
        jacp, jacr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
        J, e, dq = np.zeros((18, 18)), np.zeros(18), np.zeros(m.nv)
        w = np.ones(18)
        w[14], w[15:18] = self.W_HEIGHT, self.W_BASE
        damping = self.DAMPING * np.eye(18)
        q = self.q0.copy()
        qpos, worst = np.zeros((len(com), m.nq)), 0.0
        for j in range(len(com)):
            target_com = np.array([com[j, 0], com[j, 1], self.z_com])
            for it in range(iterations + 1):
                d.qpos[:] = q
                mujoco.mj_kinematics(m, d)
                mujoco.mj_comPos(m, d)
                for i, sole in enumerate(SOLES):
                    sid = r.sole_site[sole]
                    e[6 * i : 6 * i + 3] = targets[j, i] - d.site_xpos[sid]
                    e[6 * i + 3 : 6 * i + 6] = _rot_error(rot_t[j, i], d.site_xmat[sid].reshape(3, 3))
                e[12:15] = target_com - d.subtree_com[r.root_body]
                e[15:18] = _rot_error(self.R_base, d.xmat[r.root_body].reshape(3, 3))
                err = float(np.abs(e[:14]).max())
                if it == iterations or err < CONVERGED:
                    worst = max(worst, err if math.isfinite(err) else math.inf)
                    break
                for i, sole in enumerate(SOLES):
                    mujoco.mj_jacSite(m, d, jacp, jacr, r.sole_site[sole])
                    J[6 * i : 6 * i + 3] = jacp[:, self.cols]
                    J[6 * i + 3 : 6 * i + 6] = jacr[:, self.cols]
                mujoco.mj_jacSubtreeCom(m, d, jacp, r.root_body)
                J[12:15] = jacp[:, self.cols]
                mujoco.mj_jacBody(m, d, None, jacr, r.root_body)
                J[15:18] = jacr[:, self.cols]
                JW = J.T * w
                x = np.linalg.solve(JW @ J + damping, JW @ e)
                big = float(np.abs(x).max())
                if not math.isfinite(big):
                    break
                if big > self.STEP_MAX:
                    x *= self.STEP_MAX / big
                dq[:] = 0.0
                dq[self.cols] = x
                mujoco.mj_integratePos(m, q, dq, 1.0)
            qpos[j] = q
        return qpos, worst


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
