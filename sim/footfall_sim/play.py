"""Play a Footfall controller output directory in MuJoCo and measure the walk.

The simulation runs at the model's step (1 ms) in lockstep with the reference (5 ms samples,
interpolated). Outputs in ``--out`` (default: the run directory): ``sim_summary.json``, ``sim.csv``
(5 ms), ``sim.png`` (measured vs reference CoP and CoM, footprints) and, with ``--render``, a strip of
frames.
"""

from __future__ import annotations

import csv
import json
import math
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import mujoco
import numpy as np

from .controller import Controller, ControllerSettings, sole_wrenches, total_cop
from .metrics import CopMetrics
from .model import SOLES, ModelOptions, Robot, build
from . import halt as halting
from .reference import Reference, cut, load, robot_of_run

SIDE = {"left": "l_sole", "right": "r_sole"}


@dataclass
class Push:
    """A horizontal force (N, world frame) on the trunk's CoM from ``t`` for ``duration`` s."""

    t: float
    fx: float
    fy: float
    duration: float

    @classmethod
    def parse(cls, text: str) -> "Push":
        parts = [float(v) for v in text.split(",")]
        if len(parts) != 4:
            raise ValueError(f"push {text!r}: expected t,fx,fy,duration")
        p = cls(*parts)
        if p.t < 0 or p.duration <= 0 or not all(map(math.isfinite, parts)):
            raise ValueError(f"push {text!r}: t >= 0, duration > 0, finite values")
        return p

    @property
    def impulse(self) -> float:
        return math.hypot(self.fx, self.fy) * self.duration


@dataclass
class PlayOptions:
    robot: str | None = None  # a key of model.ROBOTS; None: the one joints.csv is for
    friction: float = 1.0
    com_offset: float = 0.0  # m, trunk CoM shift along x (the controller does not know it)
    com_offset_y: float = 0.0
    timestep: float = 0.001
    pushes: list[Push] = field(default_factory=list)
    hold: float = 0.0  # s of holding the last reference sample after the end
    cut: float | None = None  # s: the references end here, as a lost link leaves them
    halt: bool = False  # after the end, the robot's own stop (halt.py) instead of holding
    duration: float | None = None  # s, stop earlier
    fall_height: float = 0.5  # m, base below: fallen
    fall_tilt_deg: float = 30.0  # base tilt beyond: fallen
    touchdown_force: float = 50.0  # N, a sole's contact starts above
    liftoff_force: float = 20.0  # N, and ends below
    match_window: float = 0.3  # s, a touchdown matches a planned step landing within this
    cop_tolerance: float = 0.001  # m, CoP-in-sole tolerance
    progress: bool = False
    render: Path | None = None
    render_frames: int = 8
    render_size: tuple[int, int] = (320, 240)  # width, height of one frame
    csv_period: float = 0.005
    write_outputs: bool = True  # sim_summary.json, sim.csv, sim.png in the output directory


@dataclass
class Touchdown:
    side: str
    t: float
    x: float
    y: float
    yaw: float


class Monitor:
    """Touchdown detection from the sole contact forces (hysteresis) and the landed poses."""

    def __init__(self, on: float, off: float, settle: float = 0.05):
        self.on, self.off, self.settle = on, off, settle
        self.loaded = {s: True for s in SOLES}  # both soles down at the start
        self.pending: dict[str, float] = {}
        self.touchdowns: list[Touchdown] = []

    def update(self, t: float, w: dict[str, dict]) -> None:
        for s in SOLES:
            fz = w[s]["fz"]
            if self.loaded[s] and fz < self.off:
                self.loaded[s] = False
                self.pending.pop(s, None)
            elif not self.loaded[s] and fz > self.on:
                self.loaded[s] = True
                self.pending[s] = t
            if s in self.pending and t - self.pending[s] >= self.settle:
                R = w[s]["R"]
                p = w[s]["pos"]
                side = "left" if s == "l_sole" else "right"
                self.touchdowns.append(
                    Touchdown(side, self.pending.pop(s), float(p[0]), float(p[1]), float(math.atan2(R[1, 0], R[0, 0])))
                )


def match_steps(ref: Reference, tds: list[Touchdown], t_end: float, window: float) -> dict:
    """Match the landed steps of ``steps.csv`` (landing before ``t_end``) with the touchdowns."""
    st = ref.steps
    used = set()
    errors, yaw_err, dt_err, missed = [], [], [], []
    planned = [i for i in range(len(st.t)) if st.t[i] <= t_end]
    for i in planned:
        best, bd = None, window
        for j, td in enumerate(tds):
            if j in used or td.side != st.side[i]:
                continue
            if abs(td.t - st.t[i]) <= bd:
                best, bd = j, abs(td.t - st.t[i])
        if best is None:
            missed.append(float(st.t[i]))
            continue
        used.add(best)
        td = tds[best]
        errors.append(math.hypot(td.x - st.xy[i, 0], td.y - st.xy[i, 1]))
        yaw_err.append(abs((td.yaw - st.yaw[i] + math.pi) % (2 * math.pi) - math.pi))
        dt_err.append(td.t - st.t[i])
    return dict(
        planned=len(planned),
        taken=len(errors),
        missed_at=missed,
        extra_touchdowns=len(tds) - len(used),
        position_error_max=max(errors) if errors else None,
        position_error_mean=float(np.mean(errors)) if errors else None,
        yaw_error_max=max(yaw_err) if yaw_err else None,
        timing_error_max=max(map(abs, dt_err)) if dt_err else None,
    )


def _tilt_deg(d: mujoco.MjData, body: int) -> float:
    zz = d.xmat[body].reshape(3, 3)[2, 2]
    return math.degrees(math.acos(max(-1.0, min(1.0, zz))))


def initial_state(robot: Robot, ref: Reference, d: mujoco.MjData) -> None:
    """The first reference sample, lowered so that the lower sole just touches the floor."""
    d.qpos[:] = ref.qpos[0]
    d.qvel[:] = ref.qvel[0]
    mujoco.mj_kinematics(robot.model, d)
    zmin = min(d.site_xpos[robot.sole_site[s]][2] for s in SOLES)
    d.qpos[2] -= zmin
    mujoco.mj_forward(robot.model, d)


def play(run_dir: str | Path, opts: PlayOptions | None = None, settings: ControllerSettings | None = None,
         out_dir: str | Path | None = None) -> dict:
    """Simulate the run; returns the summary (also written to ``out_dir``)."""
    opts = opts or PlayOptions()
    settings = settings or ControllerSettings()
    run_dir = Path(run_dir)
    out_dir = Path(out_dir) if out_dir else run_dir
    if opts.write_outputs:
        out_dir.mkdir(parents=True, exist_ok=True)
    wall0 = time.perf_counter()
    robot = opts.robot or robot_of_run(run_dir)
    sim = build(ModelOptions(robot=robot, timestep=opts.timestep, friction=opts.friction,
                             com_offset=(opts.com_offset, opts.com_offset_y, 0.0)))
    nominal = build(ModelOptions(robot=robot, timestep=opts.timestep))  # what the controller knows
    ref = load(run_dir, nominal)
    if opts.cut is not None:
        ref = cut(ref, opts.cut)
    ctl = Controller(nominal, ref, settings)
    # The reference's own samples end here; a halt's come after (joints only: the metrics that
    # need the LIPM's CoM, ZMP or feet stop at t_given).
    t_given = ref.duration
    halt_summary = None
    if opts.halt:
        h = halting.plan(ctl, len(ref.t) - 1)
        ctl.extend(h.t, h.qpos, h.qvel)
        halt_summary = dict(from_t=t_given, swing=h.swing, touchdown=h.touchdown,
                            landing=None if h.landing is None else h.landing.tolist(),
                            dcm_end=h.dcm_end.tolist(), ik_error=h.ik_error)
    m = sim.model
    d = mujoco.MjData(m)
    initial_state(sim, ref, d)
    dt = m.opt.timestep
    t_end = ref.duration + opts.hold
    if opts.duration is not None:
        t_end = min(t_end, opts.duration)
    n_steps = int(round(t_end / dt))
    mon = Monitor(opts.touchdown_force, opts.liftoff_force)
    renderer = None
    frames: list[np.ndarray] = []
    frame_at = set()
    if opts.render:
        from .render import FrameGrabber

        renderer = FrameGrabber(m, *opts.render_size, com_height=ctl.com_height)
        frame_at = {int(round(i * (n_steps - 1) / max(opts.render_frames - 1, 1))) for i in range(opts.render_frames)}

    csv_every = max(1, int(round(opts.csv_period / dt)))
    rows = []
    cop = CopMetrics(ctl.foot_center, ctl.foot_size, opts.liftoff_force, opts.cop_tolerance)
    peak_tau = np.zeros(sim.nu)
    fell_at, fall_reason = None, None
    t = 0.0
    last_progress = time.perf_counter()
    torso = sim.torso_body
    for i in range(n_steps):
        # Pushes on the trunk.
        d.xfrc_applied[torso, :] = 0.0
        for p in opts.pushes:
            if p.t <= t < p.t + p.duration:
                d.xfrc_applied[torso, 0] += p.fx
                d.xfrc_applied[torso, 1] += p.fy
        mujoco.mj_step1(m, d)
        tau = ctl.compute(d, min(t, ref.duration), dt)
        d.ctrl[:] = tau
        mujoco.mj_step2(m, d)
        t = (i + 1) * dt
        np.maximum(peak_tau, np.abs(d.actuator_force), out=peak_tau)
        # Measurements at the new state (kinematics of the state before integration are in d; the
        # sensors were computed for it: evaluate position-dependent quantities consistently).
        w = sole_wrenches(sim, d)
        p_meas, fz = total_cop(w, 1e-6)
        mon.update(t, w)
        tr = min(t, t_given - 1e-9 if opts.halt else t_given)
        at = ref.index(tr)
        zref = ref.lerp(ref.zmp, tr, at)
        if opts.halt and t > t_given:  # the halt's ZMP: its reference motion's multi-body ZMP
            cop.add(w, p_meas, None, ref.lerp(ctl.zmp_mb, min(t, ref.duration)))
        else:
            cop.add(w, p_meas, zref, ref.lerp(ctl.zmp_mb, tr, at))
        base_z = float(d.xpos[sim.root_body][2])
        tilt = _tilt_deg(d, sim.root_body)
        if (i + 1) % csv_every == 0:
            com = d.subtree_com[sim.root_body]
            cref = ref.lerp(ref.com, tr, at)
            rows.append([t, *com[:3], *cref[:2], *(p_meas if np.all(np.isfinite(p_meas)) else [np.nan] * 2), *zref,
                         w["l_sole"]["fz"], w["r_sole"]["fz"], *d.qpos[:3], tilt, float(np.abs(tau).max())])
        if renderer is not None and i in frame_at:
            frames.append(renderer.grab(d, sim.root_body))
        if fell_at is None and (base_z < opts.fall_height or tilt > opts.fall_tilt_deg):
            fell_at = t
            fall_reason = "base height" if base_z < opts.fall_height else "base tilt"
            break
        if opts.progress and time.perf_counter() - last_progress > 2.0:
            last_progress = time.perf_counter()
            print(f"  t = {t:6.2f} / {t_end:.2f} s  base ({d.qpos[0]:.2f}, {d.qpos[1]:.2f}, {base_z:.3f})"
                  f"  touchdowns {len(mon.touchdowns)}", file=sys.stderr, flush=True)
    wall = time.perf_counter() - wall0
    t_sim = t

    # End drift: the soles against the reference soles at the end.
    if opts.halt:  # where the halt put the soles
        ref_end = {s: ref.lerp(ctl.sole_pos[:, i], min(t_sim, ref.duration)) for i, s in enumerate(SOLES)}
    else:
        ref_end = {s: ref.lerp(ref.feet[s], min(t_sim, t_given)) for s in SOLES}
    mujoco.mj_kinematics(m, d)
    drift = {s: float(np.linalg.norm(d.site_xpos[sim.sole_site[s]][:2] - ref_end[s][:2])) for s in SOLES}
    final_planned = {}
    st = ref.steps
    for s_name, sole in SIDE.items():
        idx = [k for k in range(len(st.t)) if st.side[k] == s_name and st.t[k] <= t_sim]
        final_planned[sole] = st.xy[idx[-1]] if idx else ref.feet[sole][0][:2]
    steps = match_steps(ref, mon.touchdowns, t_sim - 0.06, opts.match_window)
    summary = dict(
        run_dir=str(run_dir),
        scenario=_scenario(run_dir),
        walked=fell_at is None,
        fell_at=fell_at,
        fall_reason=fall_reason,
        sim_time=t_sim,
        reference_duration=t_given,
        halt=halt_summary,
        steps=steps,
        end_drift=dict(
            feet_vs_reference_max=max(drift.values()),
            left=drift["l_sole"],
            right=drift["r_sole"],
            base_vs_reference=float(np.linalg.norm(d.qpos[:2] - ref.qpos_at(min(t_sim, ref.duration))[:2])),
        ),
        cop_in_sole_fraction=cop.in_sole_fraction(),
        cop_vs_zmp_rms=cop.rms("zmp"),
        cop_vs_zmp_rms_2d=cop.rms("zmp", per_axis=False),
        cop_vs_multibody_zmp_rms=cop.rms("multibody"),
        swing_releases=ctl.releases,
        peak_torque=float(peak_tau.max()),
        peak_torque_joint=sim.joint_names[int(np.argmax(peak_tau))],
        wall_time=wall,
        real_time_factor=t_sim / wall if wall > 0 else None,
        options=dict(
            friction=opts.friction, com_offset=[opts.com_offset, opts.com_offset_y, 0.0],
            timestep=opts.timestep, pushes=[asdict(p) for p in opts.pushes], hold=opts.hold, cut=opts.cut,
            halt=opts.halt,
        ),
        controller=settings.as_dict(),
        touchdowns=[asdict(td) for td in mon.touchdowns],
        metric_notes=dict(
            cop_vs_zmp_rms="per-axis RMS (m) of the measured CoP (sole F/T sensors) minus the reference ZMP "
            "(trajectory.csv cop), over 1 ms samples",
            cop_in_sole_fraction="1 ms samples whose measured CoP is inside the convex hull of the loaded soles",
        ),
    )
    if not opts.write_outputs:
        return summary
    (out_dir / "sim_summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    with open(out_dir / "sim.csv", "w", newline="") as f:
        wr = csv.writer(f)
        wr.writerow(["t", "com_x", "com_y", "com_z", "com_ref_x", "com_ref_y", "cop_x", "cop_y", "zmp_ref_x",
                     "zmp_ref_y", "fz_left", "fz_right", "base_x", "base_y", "base_z", "tilt_deg", "tau_max"])
        for r in rows:
            wr.writerow([f"{v:.6f}" for v in r])
    plot(out_dir / "sim.png", rows, ref, mon.touchdowns, summary)
    if renderer is not None and frames:
        from .render import save_strip

        save_strip(frames, opts.render)
        renderer.close()
        summary["render"] = str(opts.render)
    return summary


def _scenario(run_dir: Path) -> str | None:
    try:
        return json.loads((run_dir / "summary.json").read_text()).get("scenario")
    except (OSError, ValueError):
        return None


def plot(path: Path, rows: list, ref: Reference, tds: list[Touchdown], summary: dict) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    a = np.array(rows) if rows else np.zeros((0, 17))
    fig, ax = plt.subplots(3, 2, figsize=(13, 10))
    labels = [("x", 0), ("y", 1)]
    for col, (nm, k) in enumerate(labels):
        ax[0, col].plot(a[:, 0], a[:, 8 + k], label="reference ZMP", lw=1.2)
        ax[0, col].plot(a[:, 0], a[:, 6 + k], label="measured CoP (sole F/T)", lw=0.8)
        ax[0, col].set_ylabel(f"CoP {nm} (m)")
        ax[1, col].plot(a[:, 0], a[:, 4 + k], label="reference CoM (LIPM)", lw=1.2)
        ax[1, col].plot(a[:, 0], a[:, 1 + k], label="measured CoM", lw=0.8)
        ax[1, col].set_ylabel(f"CoM {nm} (m)")
        for r in (0, 1):
            ax[r, col].set_xlabel("t (s)")
            ax[r, col].legend(fontsize=8)
            ax[r, col].grid(alpha=0.3)
    gs = ax[2, 0].get_gridspec()
    ax[2, 0].remove()
    ax[2, 1].remove()
    top = fig.add_subplot(gs[2, :])
    st = ref.steps
    for side, c in (("left", "tab:blue"), ("right", "tab:red")):
        idx = [i for i in range(len(st.t)) if st.side[i] == side]
        top.scatter(st.xy[idx, 0], st.xy[idx, 1], marker="s", facecolors="none", edgecolors=c, s=60,
                    label=f"planned {side}")
        tt = [td for td in tds if td.side == side]
        top.scatter([td.x for td in tt], [td.y for td in tt], marker="x", color=c, s=30, label=f"touchdown {side}")
    top.plot(a[:, 1], a[:, 2], color="k", lw=0.8, label="measured CoM")
    top.plot(ref.zmp[:, 0], ref.zmp[:, 1], color="gray", lw=0.6, ls="--", label="reference ZMP")
    top.set_aspect("equal", adjustable="datalim")
    top.set_xlabel("x (m)")
    top.set_ylabel("y (m)")
    top.legend(fontsize=7, ncol=3)
    top.grid(alpha=0.3)
    s = summary
    rms = s["cop_vs_zmp_rms"]
    fig.suptitle(
        f"{s.get('scenario') or ''} in MuJoCo: {'walked' if s['walked'] else 'FELL at %.2f s' % s['fell_at']}, "
        f"steps {s['steps']['taken']}/{s['steps']['planned']}, CoP-ZMP RMS "
        f"{rms * 1e3 if rms is not None else float('nan'):.1f} mm, CoP in sole {100 * s['cop_in_sole_fraction']:.2f} %"
    )
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
