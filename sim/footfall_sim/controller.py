"""The robot-side low-level controller: joint PD + inverse-dynamics feed-forward + stabiliser.

Every simulation step (1 ms) the controller gets the reference at time ``t`` (interpolated from the
5 ms ``joints.csv``) and the measured state, and returns joint torques:

``tau = tau_ff(t) + kp (q_ref + dq_stab - q) + kd (qdot_ref - qdot)``, clamped to the limits.

* **Feed-forward** ``tau_ff``: floating-base inverse dynamics (``mj_rne``) of the reference motion,
  less the reference contact wrench mapped through the sole Jacobians. The total contact wrench is
  the base rows of the inverse dynamics (what the ground must supply for the reference motion); it
  is split between the soles by where its ZMP lies on the segment between them (all on the stance
  sole in single support), each sole getting a CoP clamped into its rectangle. Computed once per
  5 ms reference sample and interpolated.
* **Stabiliser** (Kajita et al. 2010 style, on top of the stiff joint loop):
  1. DCM feedback: ``p_d = p_ref + k_dcm (xi - xi_ref)`` (``dcm_gain``, 2.5) with ``xi = c + c'/omega`` (measured
     CoM of the multi-body model against the reference posture's CoM), clamped into the support
     polygon of the soles in contact;
  2. CoM admittance on the measured ZMP (from the sole force/torque sensors):
     ``dc' = A (p_meas - p_d) - dc / T_c``; the base is moved by ``dc`` relative to the feet by
     the legs' joint offsets ``dq = J_leg^-1 [-dc, 0]``;
  3. foot damping in each sole's frame: the sole's roll/pitch reference is offset by
     ``dtheta' = D (tau_meas - tau_des) - dtheta / T_f`` (``tau_des`` from the sole's share of
     ``p_d``), also through ``J_leg^-1``;
  4. swing tracking: an unloaded sole's leg is corrected so that, with the measured base pose, the
     sole is at its world reference (pose error of the reference joints under the measured base,
     through ``J_leg^-1``); once loaded the correction decays in ``landing_leak`` (the base drifts
     back over the landed foot). Without it, open-loop playback accumulates ~0.5-1.5 mm of landing
     error per step (74 mm after experiment A's 49 steps). A swing whose DCM error passes
     ``swing_tracking_gate`` (a push) is released until it lands: held at the planned landing
     against a body pushed towards the stance foot, the sole made lateral pushes fall at 122 N;
     moving with the body, as the joint references put it, it lands under the pushed robot;
  5. CoM bias: the mean of ``p_meas - p_ref`` while standing on the soles (low-pass
     ``com_bias_time``) is taken as an error of the controller's CoM and added to the measured DCM
     (a trunk CoM 2 cm off: CoP-ZMP RMS 15.4 -> 6.6 mm on ``forward``).

All gains are in :class:`ControllerSettings`.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields

import mujoco
import numpy as np

from . import geometry
from .model import SOLES, Robot, foot_box
from .reference import Reference

G = 9.81


@dataclass
class ControllerSettings:
    """Gains of the low-level controller (units in the comments). ``validate`` checks ranges."""

    kp_leg: float = 3000.0  # N m/rad, leg joints
    kd_leg: float = 60.0  # N m s/rad
    kp_upper: float = 1000.0  # N m/rad, trunk, head, arms
    kd_upper: float = 30.0
    feedforward: bool = True  # inverse dynamics with the split reference contact wrench
    stabiliser: bool = True
    dcm_gain: float = 2.5  # desired ZMP = ref + dcm_gain * DCM error (with the swing gate, 1.5 -> 2.5: 145 -> 160 N)
    zmp_admittance: float = 10.0  # m/s of CoM offset per m of ZMP error
    com_leak: float = 0.5  # s, time constant pulling the CoM offset back to 0
    com_offset_max: float = 0.05  # m
    foot_damping: float = 0.005  # rad/s per N m of sole torque error
    foot_leak: float = 0.1  # s
    foot_angle_max: float = 0.1  # rad
    com_bias_time: float = 1.0  # s: low-pass of the CoM bias estimate from the ZMP error (0: off)
    com_bias_gate: float = 0.02  # m: ZMP errors beyond this (pushes, impacts) do not update the bias
    com_bias_max: float = 0.02  # m
    swing_tracking: bool = True  # the unloaded sole follows its reference in the world frame
    landing_leak: float = 1.0  # s: a landed sole's world correction decays with this time constant
    # m: a swing whose measured DCM error exceeds this (a push) stops tracking its world reference
    # until it lands (its correction fades in ``swing_release``): the sole then moves with the
    # body, as the joint references put it, instead of holding the planned landing against it
    # (lateral pushes towards the stance foot: 122 -> 145 N). 0: always track.
    swing_tracking_gate: float = 0.02
    swing_release: float = 0.02  # s
    contact_force: float = 30.0  # N: a sole carries load above this
    torque_limit: float | None = None  # N m: clamp below the URDF effort (None: the URDF's)
    com_height: float | None = None  # m, for omega = sqrt(g / h) (None: the robot's, RobotSpec.com_height)

    def validate(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, bool) or v is None:
                continue
            if not np.isfinite(v) or v < 0:
                raise ValueError(f"{f.name} = {v}: must be finite and >= 0")
        if self.kp_leg <= 0 or self.kp_upper <= 0:
            raise ValueError("kp gains must be > 0")
        if self.zmp_admittance > 30:
            raise ValueError(f"zmp_admittance {self.zmp_admittance} > 30 (40 blows up)")
        if self.com_leak <= 0 or self.foot_leak <= 0 or self.swing_release <= 0:
            raise ValueError("leak time constants must be > 0")
        if self.torque_limit is not None and self.torque_limit <= 0:
            raise ValueError("torque_limit must be > 0")
        if self.com_height is not None and self.com_height <= 0:
            raise ValueError("com_height must be > 0")

    def as_dict(self) -> dict:
        return asdict(self)


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``np.cross`` of two 3-vectors, the same operations (each product rounded, then subtracted)."""
    a0, a1, a2 = a.tolist()
    b0, b1, b2 = b.tolist()
    return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])


def sole_wrenches(robot: Robot, d: mujoco.MjData, sensordata: np.ndarray | None = None) -> dict[str, dict]:
    """Contact wrench of the ground on each sole from its F/T sensors.

    The sensors measure the wrench of the foot link on the massless sole body, in the sole frame;
    the ground's wrench on the sole is its opposite. Returns per sole: ``force``/``torque`` (sole
    frame, torque about the sole origin), ``fz`` (N, world vertical), ``cop`` (world x, y; NaN when
    unloaded).
    """
    out = {}
    sd = d.sensordata if sensordata is None else sensordata
    xmat, xpos = d.site_xmat, d.site_xpos
    for s, fa, ta, site in robot.sole_sensors:
        f = -sd[fa : fa + 3]
        tq = -sd[ta : ta + 3]
        R = xmat[site].reshape(3, 3)
        pos = xpos[site]
        fw = R @ f
        fz = float(f[2])
        if fz > 1e-6:
            local = np.array([-float(tq[1]) / fz, float(tq[0]) / fz, 0.0])
            cop = (pos + R @ local)[:2]
        else:
            cop = np.array([np.nan, np.nan])
        out[s] = dict(force=f, torque=tq, fz=float(fw[2]), force_world=fw, cop=cop, pos=pos.copy(), R=R)
    return out


def total_cop(w: dict[str, dict], min_force: float = 1e-6) -> tuple[np.ndarray, float]:
    """The ZMP of both soles' wrenches (world x, y) and the total vertical force."""
    loads = [(w[s]["cop"], max(w[s]["fz"], 0.0)) for s in SOLES]
    fz = sum(f for _, f in loads)
    if fz < min_force:
        return np.array([np.nan, np.nan]), fz
    p = sum(c * f for c, f in loads if f > 0)
    return p / fz, fz


def _as_slice(idx: np.ndarray) -> slice | np.ndarray:
    """``idx`` as a slice when its indices are consecutive (a view instead of a copy), else ``idx``."""
    if len(idx) and np.array_equal(idx, np.arange(idx[0], idx[0] + len(idx))):
        return slice(int(idx[0]), int(idx[0]) + len(idx))
    return idx


class _Rows:
    """An array's rows, appended at the end and dropped at the front (the robot node's stream of
    references) without copying the kept rows at every call: a copy only when the spare room runs
    out, into a buffer twice the size needed (amortised: about one row copied per row appended)."""

    def __init__(self, a: np.ndarray):
        self.buf, self.lo, self.hi = a, 0, len(a)

    def view(self) -> np.ndarray:
        return self.buf[self.lo : self.hi]

    def append(self, rows: np.ndarray) -> None:
        n = len(rows)
        if self.hi + n > len(self.buf):
            keep = self.hi - self.lo
            buf = np.empty((max(2 * (keep + n), 64),) + self.buf.shape[1:], dtype=np.result_type(self.buf, rows))
            buf[:keep] = self.buf[self.lo : self.hi]
            self.buf, self.lo, self.hi = buf, 0, keep
        self.buf[self.hi : self.hi + n] = rows
        self.hi += n

    def drop(self, n: int) -> None:
        self.lo = min(self.lo + n, self.hi)

    def drop_last(self, n: int) -> None:
        self.hi = max(self.hi - n, self.lo)


class Controller:
    """Joint PD + feed-forward + stabiliser on one :class:`Robot` following one :class:`Reference`."""

    def __init__(self, robot: Robot, ref: Reference, settings: ControllerSettings | None = None):
        self.robot, self.ref = robot, ref
        self.s = settings or ControllerSettings()
        self.s.validate()
        m = robot.model
        self.com_height = self.s.com_height or robot.spec.com_height
        self.omega = np.sqrt(G / self.com_height)
        box = foot_box(robot.spec.name)
        self.foot_size, self.foot_center = box.size, box.center
        self.corners = geometry.sole_corners(self.foot_center, self.foot_size)
        half = self.foot_size[:2] / 2 - 0.005
        self.cop_box = list(zip((self.foot_center[:2] - half).tolist(), (self.foot_center[:2] + half).tolist()))
        leg = np.array([robot.spec.is_leg(n) for n in robot.joint_names])
        self.kp = np.where(leg, self.s.kp_leg, self.s.kp_upper)
        self.kd = np.where(leg, self.s.kd_leg, self.s.kd_upper)
        lim = robot.effort.copy()
        if self.s.torque_limit is not None:
            lim = np.minimum(lim, self.s.torque_limit)
        self.limit, self.neg_limit = lim, -lim
        # Leg dofs (indices into qvel) and actuator indices, per sole.
        self.leg_act = {s: np.array([i for i, n in enumerate(robot.joint_names) if n.startswith(p)])
                        for s, p in robot.spec.leg_prefix.items()}
        self.leg_dofs = {s: robot.vadr[a] for s, a in self.leg_act.items()}
        self.qadr, self.vadr = _as_slice(robot.qadr), _as_slice(robot.vadr)
        self.dk = mujoco.MjData(m)  # the controller's own kinematics of the measured state
        self.dp = mujoco.MjData(m)  # measured base pose with the reference joints (swing tracking)
        self.jac = np.zeros((6, m.nv))
        self.jacp, self.jacr = self.jac[:3], self.jac[3:]  # views: mj_jacSite fills both halves of jac
        self._precompute()
        self.reset()

    # ------------------------------------------------------------------ reference side
    def _precompute(self) -> None:
        """Feed-forward torques, reference multi-body CoM and ZMP at every reference sample."""
        r, m = self.robot, self.robot.model
        self._d_ref = mujoco.MjData(m)
        ref = self.ref
        self._rows = {name: _Rows(getattr(ref, name)) for name in self._REF}
        self._rows.update(
            tau_ff=_Rows(np.zeros((0, r.nu))),
            com_mb=_Rows(np.zeros((0, 3))),
            comvel_mb=_Rows(np.zeros((0, 3))),
            zmp_mb=_Rows(np.zeros((0, 2))),
            sole_share=_Rows(np.zeros((0, 2))),  # left, right fraction of the vertical force
            sole_cop=_Rows(np.zeros((0, 2, 2))),  # planned CoP of each sole (world x, y)
            base_residual=_Rows(np.zeros(0)),
            sole_pos=_Rows(np.zeros((0, 2, 3))),  # reference sole frames (world)
            sole_R=_Rows(np.zeros((0, 2, 3, 3))),
        )
        self._views()
        self._precompute_from(0)

    def extend(self, t: np.ndarray, qpos: np.ndarray, qvel: np.ndarray) -> None:
        """Append reference samples (streaming use: the robot node); support and ZMP are derived."""
        ref, rows = self.ref, self._rows
        k0 = len(ref.t)
        for name, new in (("t", t), ("qpos", qpos), ("qvel", qvel), ("zmp", np.full((len(t), 2), np.nan))):
            rows[name].append(new)
        rows["qacc"].append(np.zeros_like(qvel))
        self._views()
        lo = max(k0 - 1, 0)
        if len(ref.t) - lo >= 2:
            ref.qacc[lo:] = np.gradient(ref.qvel[lo:], ref.t[lo:], axis=0)
        ref.support = list(ref.support) + ["auto"] * len(t)
        self._precompute_from(k0)

    _REF = ("t", "qpos", "qvel", "qacc", "zmp")
    _PER_SAMPLE = ("tau_ff", "com_mb", "comvel_mb", "zmp_mb", "sole_share", "sole_cop", "base_residual", "sole_pos",
                   "sole_R")

    def _views(self) -> None:
        """Points the reference's arrays and the per-sample ones at their rows' kept range."""
        for name in self._REF:
            setattr(self.ref, name, self._rows[name].view())
        for name in self._PER_SAMPLE:
            setattr(self, name, self._rows[name].view())

    def trim(self, before: float) -> int:
        """Streaming use: forgets the reference samples older than ``before`` (s), keeping the one
        just before it for interpolation and at least two; returns how many were dropped. What
        ``compute`` gives from ``before`` on does not change."""
        ref = self.ref
        drop = int(np.searchsorted(ref.t, before, side="right")) - 1
        drop = min(drop, len(ref.t) - 2)
        if drop <= 0:
            return 0
        for r in self._rows.values():
            r.drop(drop)
        self._views()
        ref.support = ref.support[drop:]
        return drop

    def truncate(self, after: float) -> int:
        """Streaming use: forgets the reference samples later than ``after`` (s), keeping at least
        two; returns how many were dropped (a halt's rest, when the controller's references resume)."""
        ref = self.ref
        keep = max(int(np.searchsorted(ref.t, after, side="right")), 2)
        drop = len(ref.t) - keep
        if drop <= 0:
            return 0
        for r in self._rows.values():
            r.drop_last(drop)
        self._views()
        ref.support = ref.support[:keep]
        return drop

    def _precompute_from(self, k0: int) -> None:
        r, ref, m = self.robot, self.ref, self.robot.model
        d = self._d_ref
        n = len(ref.t)
        grow = n - len(self.tau_ff)
        if grow <= 0:
            return
        for name in self._PER_SAMPLE:
            self._rows[name].append(np.zeros((grow,) + self._rows[name].buf.shape[1:]))
        self._views()
        arm = m.dof_armature
        rne = np.zeros(m.nv)
        for k in range(k0, n):
            d.qpos[:] = ref.qpos[k]
            d.qvel[:] = ref.qvel[k]
            # What mj_rne, mj_jacSite and the frames need (no collisions, no mass matrix).
            mujoco.mj_kinematics(m, d)
            mujoco.mj_comPos(m, d)
            mujoco.mj_comVel(m, d)
            mujoco.mj_subtreeVel(m, d)
            self.com_mb[k] = d.subtree_com[r.root_body]
            for i, sole in enumerate(SOLES):
                self.sole_pos[k, i] = d.site_xpos[r.sole_site[sole]]
                self.sole_R[k, i] = d.site_xmat[r.sole_site[sole]].reshape(3, 3)
            self.comvel_mb[k] = d.subtree_linvel[r.root_body]
            d.qacc[:] = ref.qacc[k]
            mujoco.mj_rne(m, d, 1, rne)
            tau = rne + arm * ref.qacc[k]
            F = tau[0:3].copy()
            Rb = d.xmat[r.root_body].reshape(3, 3)
            N_O = Rb @ tau[3:6] + cross(d.xpos[r.root_body], F)
            if F[2] > 1.0:
                p = np.array([-N_O[1] / F[2], N_O[0] / F[2]])
            else:
                p = ref.zmp[k].copy()
            self.zmp_mb[k] = p
            support = ref.support[k]
            if support == "auto":  # from the reference soles' heights
                zl, zr = self.sole_pos[k, 0, 2], self.sole_pos[k, 1, 2]
                support = "double" if max(zl, zr) < 1e-3 else ("left" if zl < zr else "right")
            wl, cops = self._split(d, p, support)
            self.sole_share[k] = wl
            self.sole_cop[k] = cops
            if self.s.feedforward:
                n_free_z = N_O[2] - (p[0] * F[1] - p[1] * F[0])
                contact = np.zeros(m.nv)
                for i, s in enumerate(SOLES):
                    f = wl[i] * F
                    pc = np.array([cops[i][0], cops[i][1], 0.0])
                    n_O = cross(pc, f) + np.array([0.0, 0.0, wl[i] * n_free_z])
                    sp = d.site_xpos[r.sole_site[s]]
                    n_site = n_O - cross(sp, f)
                    mujoco.mj_jacSite(m, d, self.jacp, self.jacr, r.sole_site[s])
                    contact += self.jacp.T @ f + self.jacr.T @ n_site
                gen = tau - contact
                self.base_residual[k] = float(np.linalg.norm(gen[0:6]))
                self.tau_ff[k] = gen[r.vadr]

    def _split(self, d: mujoco.MjData, p: np.ndarray, support: str,
               rots: tuple | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Vertical-force shares (left, right) and per-sole CoPs for a total ZMP ``p``; ``rots``:
        ``_sole_rotations(d)`` if known."""
        r = self.robot
        rots = rots or self._sole_rotations(d)
        sl = d.site_xpos[r.sole_site["l_sole"]][:2]
        sr = d.site_xpos[r.sole_site["r_sole"]][:2]
        if support == "left":
            a = 1.0
        elif support == "right":
            a = 0.0
        else:
            e = sr - sl
            a = 1.0 - geometry.clip(float(np.dot(p - sl, e)) / max(float(np.dot(e, e)), 1e-12), 0.0, 1.0)
        dp = p - (a * sl + (1 - a) * sr)
        cops = np.zeros((2, 2))
        for i, (c, R2) in enumerate(zip((sl, sr), rots)):
            local = (R2.T @ (c + dp - c)).tolist()
            local = np.array([geometry.clip(v, lo, hi) for v, (lo, hi) in zip(local, self.cop_box)])
            cops[i] = c + R2 @ local
        return np.array([a, 1 - a]), cops

    # ------------------------------------------------------------------ robot side
    def reset(self) -> None:
        self.dc = np.zeros(2)  # CoM admittance offset (world x, y)
        self.bias = np.zeros(2)  # estimated CoM bias of the controller's model (world x, y)
        self.dtheta = {s: np.zeros(2) for s in SOLES}  # sole roll, pitch offsets (sole frame)
        self.world_corr = {s: np.zeros(6) for s in SOLES}  # sole world-pose correction (swing tracking)
        self.released = {s: False for s in SOLES}  # a pushed swing, no longer tracking its world reference
        self.releases = 0  # swings released so far (reported: play's and the node's summaries)
        self.last = {}

    def support_polygon(self, w: dict[str, dict], rots: tuple | None = None) -> np.ndarray | None:
        """Convex hull of the loaded soles; ``rots``: ``_sole_rotations`` of the same state, if known."""
        rots = rots or tuple(geometry.rot2(np.arctan2(w[s]["R"][1, 0], w[s]["R"][0, 0])) for s in SOLES)
        pts = [geometry.place(self.corners, w[s]["pos"], rot) for s, rot in zip(SOLES, rots)
               if w[s]["fz"] > self.s.contact_force]
        if not pts:
            return None
        return geometry.convex_hull(np.concatenate(pts))

    def _sole_rotations(self, d: mujoco.MjData) -> tuple[np.ndarray, np.ndarray]:
        """Each sole's yaw in ``d`` as a ``geometry.rot2`` matrix (left, right)."""
        xmat = d.site_xmat
        return tuple(geometry.rot2(np.arctan2(R[3], R[0])) for R in (xmat[self.robot.sole_site[s]] for s in SOLES))

    def compute(self, d: mujoco.MjData, t: float, dt: float) -> np.ndarray:
        """Joint torques (actuator order) at time ``t`` for the measured state in ``d``.

        Only ``d.qpos``, ``d.qvel`` (the joint encoders and a base estimator) and ``d.sensordata``
        (the sole force/torque sensors, possibly one step old) are read: the CoM and the frames come
        from the controller's own model (the nominal one, which may differ from the simulated
        robot's), so a model error in the simulation stays unknown to the controller.
        """
        r, ref, s = self.robot, self.ref, self.s
        m = r.model
        dk = self.dk
        dk.qpos[:] = d.qpos
        dk.qvel[:] = d.qvel
        if s.stabiliser:
            mujoco.mj_kinematics(m, dk)
            mujoco.mj_comPos(m, dk)
            mujoco.mj_comVel(m, dk)
        k, wgt = ref.index(t)
        u = 1 - wgt
        q_ref = u * ref.qpos[k] + wgt * ref.qpos[k + 1]
        v_ref = u * ref.qvel[k] + wgt * ref.qvel[k + 1]
        tau_ff = u * self.tau_ff[k] + wgt * self.tau_ff[k + 1]
        dq = np.zeros(r.nu)
        info = {}
        if s.stabiliser:
            dq, info = self._stabilise(dk, d.sensordata, dt, k, wgt, q_ref)
        q = d.qpos[self.qadr]
        v = d.qvel[self.vadr]
        tau = tau_ff + self.kp * (q_ref[self.qadr] + dq - q) + self.kd * (v_ref[self.vadr] - v)
        # np.clip(tau, -limit, limit) (limits > 0), with less overhead.
        np.minimum(np.maximum(tau, self.neg_limit, out=tau), self.limit, out=tau)
        self.last = info
        return tau

    def _swing_error(self, d: mujoco.MjData, q_ref: np.ndarray, k: int, wgt: float, i: int,
                     fresh: bool) -> np.ndarray:
        """World pose error of sole ``i`` if the joints were at their reference under the measured
        base; ``fresh``: the kinematics of that configuration are not computed yet."""
        r, m, dp = self.robot, self.robot.model, self.dp
        if fresh:
            dp.qpos[:] = q_ref
            dp.qpos[0:7] = d.qpos[0:7]
            mujoco.mj_kinematics(m, dp)
        p_ref = (1 - wgt) * self.sole_pos[k, i] + wgt * self.sole_pos[k + 1, i]
        R_ref = self.sole_R[k if wgt < 0.5 else k + 1, i]
        sid = r.sole_site[SOLES[i]]
        E = (R_ref @ dp.site_xmat[sid].reshape(3, 3).T).tolist()
        rot = 0.5 * np.array([E[2][1] - E[1][2], E[0][2] - E[2][0], E[1][0] - E[0][1]])
        return np.concatenate([p_ref - dp.site_xpos[sid], rot])

    def _stabilise(self, d: mujoco.MjData, sensors: np.ndarray, dt: float, k: int, wgt: float, q_ref: np.ndarray):
        r, s, m = self.robot, self.s, self.robot.model
        lerp = lambda a: (1 - wgt) * a[k, :2] + wgt * a[k + 1, :2]  # noqa: E731
        mujoco.mj_subtreeVel(m, d)
        c = d.subtree_com[r.root_body][:2]
        cv = d.subtree_linvel[r.root_body][:2]
        xi = c + self.bias + cv / self.omega
        xi_ref = lerp(self.com_mb) + lerp(self.comvel_mb) / self.omega
        p_ref = lerp(self.zmp_mb)
        w = sole_wrenches(r, d, sensors)
        p_meas, fz = total_cop(w, s.contact_force)
        measured = math.isfinite(p_meas[0]) and math.isfinite(p_meas[1])
        rots = self._sole_rotations(d)
        poly = self.support_polygon(w, rots)
        p_d = p_ref + s.dcm_gain * (xi - xi_ref)
        if poly is not None and len(poly) >= 3:
            p_d = geometry.project(poly, p_d)
        # CoM admittance on the measured ZMP.
        if s.com_bias_time > 0 and measured and fz > 0.5 * G * r.total_mass:
            e = p_meas - p_ref - self.bias
            if math.sqrt(e.dot(e)) < s.com_bias_gate:  # np.linalg.norm, the same
                self.bias += dt * e / s.com_bias_time
                self.bias[:] = [geometry.clip(v, -s.com_bias_max, s.com_bias_max) for v in self.bias.tolist()]
        if measured:
            self.dc += dt * (s.zmp_admittance * (p_meas - p_d) - self.dc / s.com_leak)
        else:
            self.dc -= dt * self.dc / s.com_leak
        nrm = math.sqrt(self.dc.dot(self.dc))
        if nrm > s.com_offset_max:
            self.dc *= s.com_offset_max / nrm
        # Foot damping: desired sole torques from p_d's split.
        share, cops = self._split(d, p_d, "double" if poly is None else self._contact_support(w), rots)
        J, targets = np.empty((2, 6, 6)), np.zeros((2, 6, 1))  # both legs, solved together
        fresh = True  # the swing kinematics, computed for the first unloaded sole only
        for i, sole in enumerate(SOLES):
            th = self.dtheta[sole]
            ws = w[sole]
            wc = self.world_corr[sole]
            loaded = ws["fz"] > s.contact_force
            if s.swing_tracking:
                if loaded:
                    wc -= dt * wc / s.landing_leak
                    self.released[sole] = False
                else:
                    if not self.released[sole] and s.swing_tracking_gate > 0:
                        e = xi - xi_ref
                        self.released[sole] = math.sqrt(e.dot(e)) > s.swing_tracking_gate
                        self.releases += self.released[sole]
                    if self.released[sole]:
                        wc -= dt * wc / s.swing_release
                    else:
                        wc[:] = self._swing_error(d, q_ref, k, wgt, i, fresh)
                        fresh = False
            if loaded:
                R = ws["R"]
                rel = np.zeros(3)
                rel[:2] = cops[i] - ws["pos"][:2]
                f_des = share[i] * max(fz, 0.0)
                rl = (R.T @ rel).tolist()
                tau_des = np.array([rl[1] * f_des, -rl[0] * f_des])
                err = ws["torque"][:2] - tau_des
                th += dt * (s.foot_damping * err - th / s.foot_leak)
            else:
                th -= dt * th / s.foot_leak
            th[:] = [geometry.clip(v, -s.foot_angle_max, s.foot_angle_max) for v in th.tolist()]
            # Leg joint offsets: the base moves by dc relative to the sole, the sole turns by th.
            mujoco.mj_jacSite(m, d, self.jacp, self.jacr, r.sole_site[sole])
            J[i] = self.jac[:, self.leg_dofs[sole]]
            target = targets[i, :, 0]
            target[0:2] = -self.dc
            target[3:6] = ws["R"] @ np.array([th[0], th[1], 0.0])
            target += wc
        return self._leg_offsets(J, targets), dict(p_d=p_d, p_meas=p_meas, xi=xi, xi_ref=xi_ref, dc=self.dc.copy())

    def _leg_offsets(self, J: np.ndarray, targets: np.ndarray) -> np.ndarray:
        """Joint offsets ``J_leg^-1 target`` of both legs; a singular leg's stay 0."""
        dq = np.zeros(self.robot.nu)
        try:
            x = np.linalg.solve(J, targets)
        except np.linalg.LinAlgError:  # the same results one leg at a time (batched: bit-identical)
            x = np.zeros_like(targets)
            for i in range(2):
                try:
                    x[i] = np.linalg.solve(J[i], targets[i])
                except np.linalg.LinAlgError:
                    pass
        for i, sole in enumerate(SOLES):
            dq[self.leg_act[sole]] = x[i, :, 0]
        return dq

    def _contact_support(self, w: dict[str, dict]) -> str:
        l = w["l_sole"]["fz"] > self.s.contact_force
        rr = w["r_sole"]["fz"] > self.s.contact_force
        if l and rr:
            return "double"
        return "left" if l else "right"
