"""``footfall-sim robot``: the simulated robot as a Zenoh node, and ``footfall-sim feed``.

Keys (prefix ``footfall/<robot>/``, JSON payloads, encoding ``application/json``):

* subscribes ``joints`` (``config/schemas/joints.schema.json``, what ``controller run --filter``
  publishes): one whole-body reference sample per message;
  ``trajectory`` (``config/schemas/trajectory.schema.json``): the reference ZMP, logged only;
* publishes ``measured`` (``config/schemas/measured_state.schema.json``) every 5 ms of simulated time;
* with ``--publish-clock``: ``clock`` (``config/schemas/clock.schema.json``) at ``t = 0`` and then
  every 100 ms of simulated time, once the simulation has reached ``t`` (with ``--clock-lead`` as
  it starts the 100 ms before ``t``, so that the producer works while it simulates). In ``--lockstep`` the
  simulation never passes the newest received reference (once the controller has given up, mode
  ``fallen`` in its ``state``, it publishes states but no references: then the newest state, and the
  robot goes on with its last reference), so a producer that answers each tick with
  the next 100 ms of references (``footfall-sim feed --lockstep``, or a controller in
  ``--lockstep``) and the robot advance together.

In real time the simulation runs ``jitter_buffer`` (50 ms) behind the references as they arrive;
when it has passed the newest by ``halt_after`` (20 ms), or none has arrived for ``halt_gap``
(0.15 s) while some are left, the robot halts on its own (``halt.py``: a capturing step, then
standing), says ``halted`` in ``measured``, and takes references again only once their soles agree
with where it stands (``halt.disagreement``), from now (its clock moves on if it ran behind),
blending into them over 0.3 s.

``footfall-sim feed --run-dir DIR`` publishes a ``controller simulate --filter`` output directory's
``joints.csv`` (and its ``trajectory.csv`` as ``trajectory`` messages of 20 samples) per 100 ms: on
every ``clock`` tick with ``--lockstep``, else at the wall-clock rate.
"""

from __future__ import annotations

import json
import math
import queue
import signal
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np

from . import halt as halting
from .controller import Controller, ControllerSettings, sole_wrenches, total_cop
from .metrics import CopMetrics
from .model import SOLES, ModelOptions, build
from .reference import Reference, Steps, _quat_xyzw_to_mat

CLOCK_PERIOD = 0.1
MEASURE_PERIOD = 0.005
REFERENCE_KEPT = 2.0  # s of past reference samples the node keeps
RESUME_BLEND = 0.3  # s over which resumed references take over from the halted pose


def zenoh_config(connect: list[str], listen: list[str], config: str | None = None, mode: str | None = None):
    """A ``zenoh.Config``: the file ``config`` if given (e.g. config/zenoh/secure/sim.json5, mode
    and TLS from it), else a peer (or ``mode``) without multicast scouting; then the endpoint flags."""
    import zenoh

    if config:
        conf = zenoh.Config.from_file(str(config))
    else:
        conf = zenoh.Config()
        conf.insert_json5("mode", json.dumps("peer"))
        conf.insert_json5("scouting/multicast/enabled", "false")
    if mode:
        conf.insert_json5("mode", json.dumps(mode))
    if connect:
        conf.insert_json5("connect/endpoints", json.dumps(connect))
    if listen:
        conf.insert_json5("listen/endpoints", json.dumps(listen))
    conf.insert_json5("timestamping/enabled", json.dumps({"router": True, "peer": True, "client": True}))
    return conf


def _header(stamp: float, seq: int, frame: str = "world") -> dict:
    return {"stamp": float(stamp), "frame": frame, "seq": int(seq)}


BASE_POSE = ("x", "y", "z", "qx", "qy", "qz", "qw")
BASE_TWIST = ("vx", "vy", "vz", "wx", "wy", "wz")


def decode_joints(payload: bytes, names: list[str]) -> tuple[float, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(t, base_pose, base_twist, q, qdot) of a ``joints`` message (``config/schemas/joints.schema.json``),
    in ``names`` order; ValueError if bad."""
    msg = json.loads(payload)
    if not isinstance(msg, dict):
        raise ValueError("not an object")
    for k in ("t", "base", "joints"):
        if k not in msg:
            raise ValueError(f"missing {k}")
    t = float(msg["t"])
    base = msg["base"]
    bp = np.array([float(base[k]) for k in BASE_POSE])
    bt = np.array([float(base[k]) for k in BASE_TWIST])
    by_name = {j["name"]: (float(j["q"]), float(j["qdot"])) for j in msg["joints"]}
    missing = [n for n in names if n not in by_name]
    if missing:
        raise ValueError(f"missing joints {missing}")
    q = np.array([by_name[n][0] for n in names])
    qd = np.array([by_name[n][1] for n in names])
    if not np.all(np.isfinite(np.concatenate([[t], q, qd, bp, bt]))):
        raise ValueError("non-finite value")
    return t, bp, bt, q, qd


@dataclass
class NodeOptions:
    robot: str = "hrp2"  # the Zenoh key's robot name
    model: str = "hrp2"  # the simulated robot, a key of model.ROBOTS
    connect: list[str] = field(default_factory=list)
    listen: list[str] = field(default_factory=list)
    zenoh_config: str | None = None  # Zenoh config file, loaded before the endpoint flags
    mode: str | None = None  # Zenoh mode ("peer", "client"), over the default or the file's
    lockstep: bool = False
    publish_clock: bool = False
    # Each tick one period early (as the simulation starts the interval it ends): a lockstep
    # controller computes the next references while the robot simulates.
    clock_lead: bool = False
    friction: float = 1.0
    com_offset: float = 0.0
    duration: float | None = None
    realtime: bool = True
    stabiliser: bool = True
    idle_timeout: float = 10.0  # s of wall time without a new reference before stopping (lockstep)
    pushes: list = field(default_factory=list)  # play.Push: forces on the trunk's CoM
    # Real time: when the references run out, the robot's own stop (halt.py) instead of holding the
    # last sample; references are taken again once their soles agree with where the robot stands.
    halt: bool = True
    halt_after: float = 0.02  # s past the newest reference sample (held meanwhile) before halting
    halt_gap: float = 0.15  # s of wall time without a reference: halt now, dropping those not yet simulated
    # Real time: the simulation starts this long after the first reference arrives, and so runs this
    # far behind the references as they arrive (each comes as its time is due): a margin for late ones.
    jitter_buffer: float = 0.05


class RobotNode:
    def __init__(self, opts: NodeOptions):
        self.o = opts
        self.sim = build(ModelOptions(robot=opts.model, friction=opts.friction, com_offset=(opts.com_offset, 0.0, 0.0)))
        self.nominal = build(ModelOptions(robot=opts.model))
        self.inbox: queue.Queue = queue.Queue(maxsize=100000)
        self.rejected = 0
        self.zmp_ref: list = []  # (t, x, y) of the `trajectory` samples, in time order
        self._zk = 0
        self.state_t = -math.inf  # the newest controller `state` sample's time
        self.controller_fallen_at: float | None = None
        self.seq = {"measured": 0, "clock": 0}
        self.limp_steps = 0
        self.halts: list[dict] = []  # each halt: when, the swing sole, the touchdown delay
        self.resumed_at: list[float] = []
        self.refused = 0  # reference samples refused while halted
        self.halted = False
        # The controller's clock less the simulation's: moved on when a halted robot that ran
        # behind takes up the references again (measured states are stamped on the controller's).
        self.offset = 0.0
        self._dh = mujoco.MjData(self.nominal.model)  # scratch kinematics of a received sample
        self.stop = threading.Event()  # SIGTERM / SIGINT: the loop ends and the summary is printed

    # Zenoh callbacks only decode and queue.
    def _on_joints(self, sample) -> None:
        try:
            self.inbox.put_nowait(decode_joints(sample.payload.to_bytes(), self.nominal.joint_names))
        except (ValueError, TypeError, KeyError, queue.Full):
            self.rejected += 1

    def _on_state(self, sample) -> None:
        try:
            msg = json.loads(sample.payload.to_bytes())
            t = float(msg["t"])
            self.state_t = max(self.state_t, t)
            if msg["mode"] == "fallen" and self.controller_fallen_at is None:
                self.controller_fallen_at = t
        except (ValueError, TypeError, KeyError):
            self.rejected += 1

    def _on_trajectory(self, sample) -> None:
        try:
            msg = json.loads(sample.payload.to_bytes())
            for s in msg.get("samples", []):
                self.zmp_ref.append((float(s["t"]), float(s["cop"]["x"]), float(s["cop"]["y"])))
        except (ValueError, TypeError, KeyError):
            self.rejected += 1

    def _zmp_at(self, t: float) -> np.ndarray | None:
        """The reference ZMP at ``t``, between two received samples at most 10 ms apart; else None."""
        z, k = self.zmp_ref, self._zk
        while k + 1 < len(z) and z[k + 1][0] <= t:
            k += 1
        self._zk = k
        if k + 1 >= len(z) or z[k][0] > t or z[k + 1][0] - z[k][0] > 0.0101:
            return None
        (t0, x0, y0), (t1, x1, y1) = z[k], z[k + 1]
        w = (t - t0) / (t1 - t0)
        return np.array([x0 + w * (x1 - x0), y0 + w * (y1 - y0)])

    def end_drift(self, ctl: Controller, d: mujoco.MjData, t: float) -> float:
        """The simulated soles against the reference's (forward kinematics of the nominal model at
        the reference configuration of ``t``), the larger of the two, m."""
        r, n = self.sim, self.nominal
        dn = mujoco.MjData(n.model)
        dn.qpos[:] = ctl.ref.qpos_at(min(t, float(ctl.ref.t[-1])))
        mujoco.mj_kinematics(n.model, dn)
        mujoco.mj_kinematics(r.model, d)
        return max(float(np.linalg.norm(d.site_xpos[r.sole_site[s]][:2] - dn.site_xpos[n.sole_site[s]][:2])) for s in SOLES)

    def _to_mujoco(self, bp, bt, q, qd):
        r = self.nominal
        qpos = np.zeros(r.model.nq)
        qvel = np.zeros(r.model.nv)
        qpos[0:3] = bp[0:3]
        qpos[3] = bp[6]
        qpos[4:7] = bp[3:6]
        R = _quat_xyzw_to_mat(bp[3:7] / np.linalg.norm(bp[3:7]))
        qvel[0:3] = R @ bt[0:3]
        qvel[3:6] = bt[3:6]
        qpos[r.qadr] = q
        qvel[r.vadr] = qd
        return qpos, qvel

    def _drain(self, block: float | None = None) -> list:
        out = []
        if block is None and self.inbox.empty():  # the common case, without raising queue.Empty
            return out
        try:
            if block is not None:
                out.append(self.inbox.get(timeout=block))
            while True:
                out.append(self.inbox.get_nowait())
        except queue.Empty:
            pass
        return out

    def measured(self, d: mujoco.MjData, t: float, fallen: bool, w: dict | None = None) -> dict:
        """The ``measured`` message; ``w``: ``sole_wrenches`` of this state, if already known."""
        r = self.sim
        mujoco.mj_subtreeVel(r.model, d)
        w = w or sole_wrenches(r, d)
        p, fz = total_cop(w, 1.0)
        com = d.subtree_com[r.root_body]
        valid = bool(np.all(np.isfinite(p)))
        if not valid:
            p = com[:2]
        qw = d.qpos[3:7]
        R = _quat_xyzw_to_mat(np.array([qw[1], qw[2], qw[3], qw[0]]) / np.linalg.norm(qw))
        v_base = R.T @ d.qvel[0:3]
        cv = d.subtree_linvel[r.root_body]
        qp = d.qpos[0:7].tolist()
        base = dict(zip(BASE_POSE, qp[0:3] + qp[4:7] + qp[3:4]))
        base.update(zip(BASE_TWIST, v_base.tolist() + d.qvel[3:6].tolist()))
        return {
            "header": _header(t, self.seq["measured"]),
            "t": float(t),
            "base": base,
            "com": {"x": float(com[0]), "y": float(com[1]), "z": float(com[2]),
                    "vx": float(cv[0]), "vy": float(cv[1]), "vz": float(cv[2])},
            "cop": {"x": float(p[0]), "y": float(p[1]), "valid": valid},
            "contacts": {
                side: {"in_contact": bool(w[s]["fz"] > 20.0), "force": float(w[s]["fz"])}
                for side, s in (("left", "l_sole"), ("right", "r_sole"))
            },
            "joints": [{"name": n, "q": q, "qdot": qd}
                       for n, q, qd in zip(r.joint_names, d.qpos[r.qadr].tolist(), d.qvel[r.vadr].tolist())],
            "soles": {side: {"x": float(d.site_xpos[r.sole_site[s]][0]), "y": float(d.site_xpos[r.sole_site[s]][1]),
                             "z": float(d.site_xpos[r.sole_site[s]][2]),
                             "yaw": math.atan2(d.site_xmat[r.sole_site[s]][3], d.site_xmat[r.sole_site[s]][0])}
                      for side, s in (("left", "l_sole"), ("right", "r_sole"))},
            "halted": self.halted,
            "fallen": bool(fallen),
        }

    def run(self) -> int:
        import zenoh

        o = self.o
        pre = f"footfall/{o.robot}"
        session = zenoh.open(zenoh_config(o.connect, o.listen, o.zenoh_config, o.mode))
        enc = zenoh.Encoding.APPLICATION_JSON
        pub_meas = session.declare_publisher(f"{pre}/measured", encoding=enc)
        pub_clock = session.declare_publisher(f"{pre}/clock", encoding=enc) if o.publish_clock else None
        subs = [session.declare_subscriber(f"{pre}/joints", self._on_joints),
                session.declare_subscriber(f"{pre}/trajectory", self._on_trajectory),
                session.declare_subscriber(f"{pre}/state", self._on_state)]
        token = session.liveliness().declare_token(f"{pre}/alive/sim")
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGTERM, signal.SIGINT):
                signal.signal(sig, lambda *_: self.stop.set())

        def tick(t: float) -> None:
            if pub_clock is not None:
                pub_clock.put(json.dumps({"header": _header(t, self.seq["clock"]), "t": float(t)}).encode())
                self.seq["clock"] += 1

        print(f"footfall-sim robot: {pre}/joints -> MuJoCo -> {pre}/measured"
              f"{' (lockstep)' if o.lockstep else ''}", file=sys.stderr, flush=True)
        try:
            # The first reference sample sets the initial state.
            got = []
            deadline = time.monotonic() + o.idle_timeout
            while not got:
                if self.stop.is_set():
                    return 0
                if o.publish_clock:
                    tick(0.0)
                got = self._drain(block=0.5)
                if time.monotonic() > deadline:
                    print("footfall-sim robot: no joints reference received", file=sys.stderr)
                    return 1
            rows = [self._to_mujoco(*g[1:]) for g in got]
            ts = np.array([g[0] for g in got])
            qpos = np.array([r[0] for r in rows])
            qvel = np.array([r[1] for r in rows])
            nv = self.nominal.model.nv
            ref = Reference(
                t=ts[:1], qpos=qpos[:1], qvel=qvel[:1], qacc=np.zeros((1, nv)), com=np.zeros((1, 3)),
                com_vel=np.zeros((1, 2)), zmp=np.full((1, 2), np.nan), feet={}, support=["auto"],
                steps=Steps(np.zeros(0), [], np.zeros((0, 2)), np.zeros(0)), run_dir=Path("."),
            )
            ctl = Controller(self.nominal, ref, ControllerSettings(stabiliser=o.stabiliser))
            cop = CopMetrics(ctl.foot_center, ctl.foot_size)
            if len(ts) > 1:
                ctl.extend(ts[1:], qpos[1:], qvel[1:])
            m = self.sim.model
            d = mujoco.MjData(m)
            d.qpos[:] = ref.qpos[0]
            d.qvel[:] = ref.qvel[0]
            mujoco.mj_kinematics(m, d)
            d.qpos[2] -= min(d.site_xpos[self.sim.sole_site[s]][2] for s in SOLES)
            mujoco.mj_forward(m, d)
            dt = m.opt.timestep
            # In lockstep the simulation's clock is the system's and starts at 0; in real time it
            # takes the first reference's time (a controller that has been running for a while).
            t_start = 0.0 if o.lockstep else float(ts[0])
            i, t, fallen = 0, t_start, False
            fell_at = None
            next_clock = t_start + CLOCK_PERIOD
            lead = CLOCK_PERIOD if o.clock_lead else 0.0
            wall_start = time.monotonic() + (0.0 if o.lockstep else o.jitter_buffer)
            last_ref_wall = time.monotonic()
            per_measure = int(round(MEASURE_PERIOD / dt))
            blend, standing, why_refused, halt_end = None, None, None, None
            while (o.duration is None or t - t_start < o.duration - 1e-9) and not self.stop.is_set():
                new = self._drain()
                if new:
                    last_ref_wall = time.monotonic()
                    after = t if self.halted else ctl.ref.t[-1]
                    fresh = [g for g in new if g[0] - self.offset > after + 1e-9]
                    rows = [self._to_mujoco(*g[1:]) for g in fresh]
                    tt = np.array([g[0] for g in fresh]) - self.offset
                    if self.halted and len(tt):
                        why = halting.disagreement(halting.sole_poses(self.nominal, self._dh, rows[0][0]), standing)
                        if why is None:
                            # A robot that ran behind takes them up now, not after its backlog.
                            shift = float(tt[0]) - t - o.jitter_buffer
                            if shift > 0.0:
                                self.offset += shift
                                tt = tt - shift
                                print(f"footfall-sim robot: {shift:.3f} s behind the references: taking them up "
                                      f"from now", file=sys.stderr, flush=True)
                            ctl.truncate(t)
                            blend = halting.Blend(self.nominal.model, ctl.ref.qpos_at(t), rows[0][0], float(tt[0]),
                                                  RESUME_BLEND)
                            self.halted = False
                            self.resumed_at.append(t)
                            print(f"footfall-sim robot: references agree with the stance at t = {t:.3f} s: following "
                                  f"them again", file=sys.stderr, flush=True)
                        else:
                            if why_refused is None:
                                print(f"footfall-sim robot: halted, references refused: {why}", file=sys.stderr, flush=True)
                            why_refused = why
                            self.refused += len(tt)
                            tt = tt[:0]
                    if len(tt):
                        qs, vs = np.array([r[0] for r in rows]), np.array([r[1] for r in rows])
                        if blend is not None and blend.apply(tt, qs, vs):
                            blend = None
                        ctl.extend(tt, qs, vs)
                        # Bounded memory and time per sample over long runs: the last 2 s are kept.
                        ctl.trim(t - REFERENCE_KEPT)
                        if self._zk > 1000:
                            del self.zmp_ref[: self._zk - 1]
                            self._zk = 1
                newest = float(ctl.ref.t[-1])
                # Interpolation needs two samples: the first message may hold one (a race with the
                # feed's first burst), and one sample after t = 0 would otherwise pass the check.
                # A controller that gave up sends states only: the robot then goes by those.
                horizon = newest if self.controller_fallen_at is None else max(newest, self.state_t)
                if len(ctl.ref.t) < 2 or (o.lockstep and t + dt > horizon + 1e-9):
                    if time.monotonic() - last_ref_wall > o.idle_timeout:
                        print("footfall-sim robot: references stopped", file=sys.stderr)
                        break
                    self._drain_wait(ctl)
                    continue
                ran_out = t > newest + o.halt_after
                # Nothing arriving while a backlog is left (a robot behind): the link is gone.
                cut_off = newest > t and time.monotonic() - last_ref_wall > o.halt_gap
                if o.halt and not o.lockstep and not self.halted and not fallen and (ran_out or cut_off):
                    if cut_off:
                        ctl.truncate(t)
                    h = halting.plan(ctl, len(ctl.ref.t) - 1, start=t)
                    ctl.extend(h.t, h.qpos, h.qvel)
                    standing = np.concatenate([ctl.sole_pos[-1], np.array(
                        [[math.atan2(R[1, 0], R[0, 0])] for R in ctl.sole_R[-1]])], axis=1)
                    self.halted, why_refused = True, None
                    self.halts.append(dict(t=newest, swing=h.swing, touchdown=h.touchdown, capture_miss=h.capture_miss,
                                           shrinks=h.shrinks, ik_error=h.ik_error))
                    step = f", touchdown in {h.touchdown:.3f} s" if h.swing else ""
                    miss = f", the DCM {h.capture_miss:.3f} m outside the soles at touchdown" if h.capture_miss else ""
                    print(f"footfall-sim robot: references ended at t = {newest:.3f} s: halting "
                          f"({h.swing or 'both soles down'}{step}{miss})", file=sys.stderr, flush=True)
                    newest = halt_end = float(ctl.ref.t[-1])
                if halt_end is not None and self.halted and t >= halt_end:
                    print(f"footfall-sim robot: halted, standing at t = {t:.3f} s", file=sys.stderr, flush=True)
                    halt_end = None
                if o.realtime:
                    lag = wall_start + (t - t_start) - time.monotonic()
                    if lag > 0:
                        time.sleep(lag)
                d.xfrc_applied[self.sim.torso_body, :] = 0.0
                for p in o.pushes:
                    if p.t <= t + self.offset < p.t + p.duration:
                        d.xfrc_applied[self.sim.torso_body, 0] += p.fx
                        d.xfrc_applied[self.sim.torso_body, 1] += p.fy
                mujoco.mj_step1(m, d)
                tau = ctl.compute(d, min(t, newest), dt)
                # Once fallen, or if the low-level controller diverges, the joints go limp: never
                # a non-finite torque into the simulation (or a NaN into `measured`).
                if fallen or not np.isfinite(tau).all():
                    self.limp_steps += 1
                    tau = np.zeros_like(tau)
                d.ctrl[:] = tau
                mujoco.mj_step2(m, d)
                i += 1
                t = t_start + i * dt
                w = None
                if not fallen:
                    w = sole_wrenches(self.sim, d)
                    cop.add(w, total_cop(w, 1e-6)[0], self._zmp_at(t + self.offset))
                    zz = d.xmat[self.sim.root_body][8]
                    fallen = d.qpos[2] < 0.5 or math.degrees(math.acos(max(-1.0, min(1.0, zz)))) > 30.0
                    if fallen:
                        fell_at = t
                        print(f"footfall-sim robot: fell at t = {t:.3f} s", file=sys.stderr, flush=True)
                if i % per_measure == 0:
                    pub_meas.put(json.dumps(self.measured(d, t + self.offset, fallen, w)).encode())
                    self.seq["measured"] += 1
                if t >= next_clock - lead - 1e-9:
                    tick(next_clock)
                    next_clock += CLOCK_PERIOD
            wall = time.monotonic() - wall_start
            print(json.dumps({"sim_time": t, "fallen": fallen, "fell_at": fell_at, "measured": self.seq["measured"],
                              "references": len(ctl.ref.t), "rejected": self.rejected,
                              "limp_steps": self.limp_steps, "base": [float(v) for v in d.qpos[0:3]],
                              "halts": self.halts, "resumed_at": self.resumed_at, "refused_references": self.refused,
                              "halted": self.halted, "swing_releases": ctl.releases,
                              "controller_fallen_at": self.controller_fallen_at,
                              "wall_time": wall, "real_time_factor": (t - t_start) / wall if wall > 0 else None,
                              "cop_in_sole_fraction": cop.in_sole_fraction(), "cop_vs_zmp_rms": cop.rms("zmp"),
                              "cop_vs_zmp_samples": cop.n["zmp"], "cop_samples": cop.steps,
                              "end_drift_feet": self.end_drift(ctl, d, t)}),
                  flush=True)
            return 0
        finally:
            token.undeclare()
            for s in subs:
                s.undeclare()
            session.close()

    def _drain_wait(self, ctl: Controller) -> None:
        got = self._drain(block=0.05)
        if got:
            for g in got:
                self.inbox.put(g)


def run_node(opts: NodeOptions) -> int:
    return RobotNode(opts).run()


# ---------------------------------------------------------------------------------------------- feed
def joints_messages(run_dir: Path) -> list[tuple[float, bytes]]:
    """``joints.csv`` as ``joints`` payloads."""
    import csv

    with open(run_dir / "joints.csv", newline="") as f:
        rows = list(csv.reader(f))
    head = rows[0]
    names = [h for h in head[8:] if not h.startswith("base_") and not h.endswith("_dot")]
    col = {h: i for i, h in enumerate(head)}
    out = []
    for seq, r in enumerate(rows[1:]):
        v = [float(x) for x in r]
        msg = {
            "header": _header(v[0], seq),
            "t": v[0],
            "base": {k: v[col["base_" + k]] for k in BASE_POSE + BASE_TWIST},
            "joints": [{"name": n, "q": v[col[n]], "qdot": v[col[n + "_dot"]]} for n in names],
        }
        out.append((v[0], json.dumps(msg).encode()))
    return out


def trajectory_messages(run_dir: Path) -> list[tuple[float, bytes]]:
    """``trajectory.csv`` as ``trajectory`` payloads of 20 samples (the controller's format)."""
    import csv

    with open(run_dir / "trajectory.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    out = []
    for k in range(0, len(rows), 20):
        chunk = rows[k : k + 20]
        samples = [{
            "t": float(r["t"]),
            "com": {"x": float(r["com_x"]), "y": float(r["com_y"]), "z": float(r["com_z"])},
            "cop": {"x": float(r["cop_x"]), "y": float(r["cop_y"])},
            "left_foot": {a: float(r[f"lf_{a}"]) for a in ("x", "y", "z", "yaw")},
            "right_foot": {a: float(r[f"rf_{a}"]) for a in ("x", "y", "z", "yaw")},
        } for r in chunk]
        t0 = float(chunk[0]["t"])
        out.append((t0, json.dumps({"header": _header(t0, k // 20), "samples": samples}).encode()))
    return out


def run_feed(run_dir: Path, robot: str, connect: list[str], listen: list[str], lockstep: bool,
             duration: float | None = None, wait: float = 10.0, config: str | None = None) -> int:
    import zenoh

    pre = f"footfall/{robot}"
    joints = joints_messages(run_dir)
    traj = trajectory_messages(run_dir)
    if duration is not None:
        joints = [j for j in joints if j[0] <= duration + 1e-9]
        traj = [j for j in traj if j[0] <= duration + 1e-9]
    session = zenoh.open(zenoh_config(connect, listen, config))
    enc = zenoh.Encoding.APPLICATION_JSON
    pj = session.declare_publisher(f"{pre}/joints", encoding=enc)
    pt = session.declare_publisher(f"{pre}/trajectory", encoding=enc)
    ticks: queue.Queue = queue.Queue()
    sub = session.declare_subscriber(f"{pre}/clock", lambda s: ticks.put(json.loads(s.payload.to_bytes())["t"]))
    sent_j = sent_t = 0
    done = threading.Event()

    def send_until(t_hi: float) -> None:
        nonlocal sent_j, sent_t
        while sent_j < len(joints) and joints[sent_j][0] <= t_hi + 1e-9:
            pj.put(joints[sent_j][1])
            sent_j += 1
        while sent_t < len(traj) and traj[sent_t][0] <= t_hi + 1e-9:
            pt.put(traj[sent_t][1])
            sent_t += 1

    try:
        if lockstep:
            last = -1.0
            while sent_j < len(joints):
                try:
                    t = float(ticks.get(timeout=wait))
                except queue.Empty:
                    print("footfall-sim feed: no clock tick", file=sys.stderr)
                    return 1
                if t <= last:
                    continue
                last = t
                send_until(t + CLOCK_PERIOD)
        else:
            time.sleep(1.0)  # let subscribers connect
            wall0 = time.monotonic()
            while sent_j < len(joints):
                t = time.monotonic() - wall0
                send_until(t + CLOCK_PERIOD)
                time.sleep(CLOCK_PERIOD / 2)
        done.set()
        print(json.dumps({"joints_sent": sent_j, "trajectory_sent": sent_t}), flush=True)
        time.sleep(0.5)
        return 0
    finally:
        sub.undeclare()
        session.close()
