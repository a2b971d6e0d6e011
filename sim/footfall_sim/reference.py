"""Footfall's controller output (``controller simulate ... --filter``) as MuJoCo references.

Files read from the run directory:

* ``joints.csv``: per 5 ms, the dynamic filter's whole-body IK: base position, quaternion (x, y, z,
  w), named joint angles, then the base twist **in the base frame** (Pinocchio's convention) and the
  joint rates. Converted here to MuJoCo's ``qpos`` (quaternion w, x, y, z) and ``qvel`` (free-joint
  linear velocity in the world frame, angular velocity in the body frame).
* ``trajectory.csv``: the 5 ms LIPM references (CoM, CoP = reference ZMP, both soles, support).
* ``steps.csv``: the footsteps landed by the generator (time, side, x, y, yaw).

The player samples :class:`Reference` at the simulation step with linear interpolation.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from .model import Robot, robot_of_joints


def _read_csv(path: Path) -> tuple[list[str], list[list[str]]]:
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    if not rows:
        raise ValueError(f"{path}: empty")
    return rows[0], rows[1:]


def _quat_xyzw_to_mat(q: np.ndarray) -> np.ndarray:
    x, y, z, w = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


@dataclass
class Steps:
    t: np.ndarray
    side: list[str]  # "left" / "right"
    xy: np.ndarray  # (n, 2)
    yaw: np.ndarray


@dataclass
class Reference:
    """The whole reference, sampled at the controller's period ``dt`` (5 ms)."""

    t: np.ndarray  # (n,)
    qpos: np.ndarray  # (n, nq) MuJoCo convention
    qvel: np.ndarray  # (n, nv)
    qacc: np.ndarray  # (n, nv) central differences of qvel
    com: np.ndarray  # (n, 3) LIPM CoM (trajectory.csv)
    com_vel: np.ndarray  # (n, 2)
    zmp: np.ndarray  # (n, 2) reference ZMP = LIPM CoP
    feet: dict[str, np.ndarray]  # "l_sole"/"r_sole": (n, 4) x, y, z, yaw
    support: list[str]  # "double", "left", "right"
    steps: Steps
    run_dir: Path

    @property
    def dt(self) -> float:
        return float(self.t[1] - self.t[0])

    @property
    def duration(self) -> float:
        return float(self.t[-1])

    def index(self, t: float) -> tuple[int, float]:
        """Sample ``k`` and weight ``w`` so that ``x(t) = (1 - w) x[k] + w x[k + 1]`` (clamped)."""
        ts = self.t
        if t <= ts[0]:
            return 0, 0.0
        if t >= ts[-1]:
            return len(ts) - 2, 1.0
        k = int(ts.searchsorted(t, side="right")) - 1
        k = min(max(k, 0), len(ts) - 2)
        t0, t1 = ts[k : k + 2].tolist()
        return k, (t - t0) / (t1 - t0)

    def lerp(self, arr: np.ndarray, t: float, at: tuple[int, float] | None = None) -> np.ndarray:
        """``arr`` at ``t``; ``at``: ``index(t)`` if already known."""
        k, w = at or self.index(t)
        return (1 - w) * arr[k] + w * arr[k + 1]

    def qpos_at(self, t: float) -> np.ndarray:
        q = self.lerp(self.qpos, t)
        q[3:7] /= np.linalg.norm(q[3:7])
        return q


def load_steps(path: Path) -> Steps:
    head, rows = _read_csv(path)
    c = {n: i for i, n in enumerate(head)}
    return Steps(
        t=np.array([float(r[c["t"]]) for r in rows]),
        side=[r[c["side"]] for r in rows],
        xy=np.array([[float(r[c["x"]]), float(r[c["y"]])] for r in rows]).reshape(-1, 2),
        yaw=np.array([float(r[c["yaw"]]) for r in rows]),
    )


def robot_of_run(run_dir: str | Path) -> str:
    """The robot a ``controller simulate --filter`` output is for (from ``joints.csv``'s columns)."""
    path = Path(run_dir) / "joints.csv"
    if not path.is_file():
        raise FileNotFoundError(f"{path} is missing (run `controller simulate SCENARIO --out DIR --filter`)")
    with open(path) as f:
        return robot_of_joints(f.readline().strip().split(","))


def load(run_dir: str | Path, robot: Robot) -> Reference:
    """Read a ``controller simulate --filter`` output directory for ``robot``'s model."""
    run_dir = Path(run_dir)
    for name in ("joints.csv", "trajectory.csv", "steps.csv"):
        if not (run_dir / name).is_file():
            hint = " (run `controller simulate SCENARIO --out DIR --filter`)" if name == "joints.csv" else ""
            raise FileNotFoundError(f"{run_dir / name} is missing{hint}")
    m = robot.model
    head, rows = _read_csv(run_dir / "joints.csv")
    data = np.array(rows, dtype=float)
    col = {n: i for i, n in enumerate(head)}
    missing = [n for n in robot.joint_names if n not in col or f"{n}_dot" not in col]
    if missing:
        try:
            hint = f": it is for {robot_of_joints(head)}, not {robot.spec.name}"
        except ValueError:
            hint = ""
        raise ValueError(f"joints.csv lacks joints {missing[:4]}... ({len(missing)} in all){hint}")
    n = len(data)
    t = data[:, col["t"]]
    qpos = np.zeros((n, m.nq))
    qvel = np.zeros((n, m.nv))
    base_p = data[:, [col[f"base_{a}"] for a in "xyz"]]
    base_q = data[:, [col[f"base_q{a}"] for a in "xyzw"]]
    base_v = data[:, [col[f"base_v{a}"] for a in "xyz"]]
    base_w = data[:, [col[f"base_w{a}"] for a in "xyz"]]
    qpos[:, 0:3] = base_p
    qpos[:, 3] = base_q[:, 3]
    qpos[:, 4:7] = base_q[:, 0:3]
    for k in range(n):
        R = _quat_xyzw_to_mat(base_q[k] / np.linalg.norm(base_q[k]))
        qvel[k, 0:3] = R @ base_v[k]  # world-frame linear velocity of the free joint
    qvel[:, 3:6] = base_w  # body-frame angular velocity (same in both conventions)
    for name, qa, va in zip(robot.joint_names, robot.qadr, robot.vadr):
        qpos[:, qa] = data[:, col[name]]
        qvel[:, va] = data[:, col[f"{name}_dot"]]
    qacc = np.gradient(qvel, t, axis=0)

    th, trows = _read_csv(run_dir / "trajectory.csv")
    tc = {n: i for i, n in enumerate(th)}
    tdata = np.array([[float(v) if j != tc["support"] else 0.0 for j, v in enumerate(r)] for r in trows])
    if len(tdata) != n or np.max(np.abs(tdata[:, tc["t"]] - t)) > 1e-6:
        raise ValueError("trajectory.csv and joints.csv are not on the same samples")
    feet = {
        "l_sole": tdata[:, [tc["lf_x"], tc["lf_y"], tc["lf_z"], tc["lf_yaw"]]],
        "r_sole": tdata[:, [tc["rf_x"], tc["rf_y"], tc["rf_z"], tc["rf_yaw"]]],
    }
    return Reference(
        t=t,
        qpos=qpos,
        qvel=qvel,
        qacc=qacc,
        com=tdata[:, [tc["com_x"], tc["com_y"], tc["com_z"]]],
        com_vel=tdata[:, [tc["com_vx"], tc["com_vy"]]],
        zmp=tdata[:, [tc["cop_x"], tc["cop_y"]]],
        feet=feet,
        support=[r[tc["support"]] for r in trows],
        steps=load_steps(run_dir / "steps.csv"),
        run_dir=run_dir,
    )


def sole_poses(robot: Robot, qpos: np.ndarray) -> dict[str, np.ndarray]:
    """World (x, y, z, yaw) of both sole frames at ``qpos`` (forward kinematics)."""
    m = robot.model
    d = mujoco.MjData(m)
    d.qpos[:] = qpos
    mujoco.mj_kinematics(m, d)
    out = {}
    for s, sid in robot.sole_site.items():
        R = d.site_xmat[sid].reshape(3, 3)
        out[s] = np.array([*d.site_xpos[sid], np.arctan2(R[1, 0], R[0, 0])])
    return out


def constant(ref: Reference, duration: float, k: int = 0) -> Reference:
    """A reference holding sample ``k`` of ``ref`` still for ``duration`` s (standing tests)."""
    n = int(round(duration / ref.dt)) + 1
    t = ref.t[0] + ref.dt * np.arange(n)
    rep = lambda a: np.repeat(a[k : k + 1], n, axis=0)  # noqa: E731
    qvel = np.zeros((n, ref.qvel.shape[1]))
    return Reference(
        t=t, qpos=rep(ref.qpos), qvel=qvel, qacc=np.zeros_like(qvel), com=rep(ref.com),
        com_vel=np.zeros((n, 2)), zmp=rep(ref.com)[:, :2].copy(),
        feet={s: rep(v) for s, v in ref.feet.items()}, support=["double"] * n,
        steps=Steps(t=np.zeros(0), side=[], xy=np.zeros((0, 2)), yaw=np.zeros(0)), run_dir=ref.run_dir,
    )


def cut(ref: Reference, t_cut: float) -> Reference:
    """``ref`` up to its first sample at or after ``t_cut``: the references a lost link leaves."""
    k = int(np.searchsorted(ref.t, t_cut - 1e-9)) + 1
    if k < 2 or k > len(ref.t):
        raise ValueError(f"cut at {t_cut} s: outside the reference ({ref.t[0]:.3f}-{ref.t[-1]:.3f} s)")
    st = ref.steps
    keep = st.t <= ref.t[k - 1]
    return Reference(
        t=ref.t[:k], qpos=ref.qpos[:k], qvel=ref.qvel[:k], qacc=ref.qacc[:k], com=ref.com[:k],
        com_vel=ref.com_vel[:k], zmp=ref.zmp[:k], feet={s: v[:k] for s, v in ref.feet.items()},
        support=ref.support[:k],
        steps=Steps(t=st.t[keep], side=[s for s, kk in zip(st.side, keep) if kk], xy=st.xy[keep], yaw=st.yaw[keep]),
        run_dir=ref.run_dir,
    )
