"""Faults with the robot in the loop, in real time: ``controller run --filter --robot-timeout``
walks the MuJoCo robot (``footfall-sim robot``, paced to the wall clock) on a velocity command;
the robot's process is killed (SIGKILL): without its measured state the controller stops by
itself within the robot timeout plus the stopping steps; a new robot process starts from the
controller's references: the controller walks on, and so does the new robot. Real processes,
real Zenoh on loopback (multicast scouting off)."""

from __future__ import annotations

import json
import math
import signal
import subprocess
import sys
import threading
import time

import pytest

from conftest import ROOT, controller_binary
from test_robot_in_the_loop import _free_port

ROBOT_TIMEOUT = 0.3  # s
STOP_STEPS_MAX = 6 * 0.8  # s: at most six 0.8 s steps to stop (controller/src/wpg/mod.rs STOP_MAX_STEPS)
SLACK = 2.0  # s of real-time slack on a loaded 2-core machine
VX = 0.15


class Watch:
    """Messages of one topic as ``(monotonic time, message)``."""

    def __init__(self):
        self.items: list = []
        self.lock = threading.Lock()

    def add(self, sample) -> None:
        m = json.loads(sample.payload.to_bytes())
        with self.lock:
            self.items.append((time.monotonic(), m))

    def since(self, t0: float) -> list[dict]:
        with self.lock:
            return [m for t, m in self.items if t >= t0]

    def wait_for(self, pred, timeout: float, since: float) -> tuple[float, dict] | None:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            with self.lock:
                hit = next(((t, m) for t, m in self.items if t >= since and pred(m)), None)
            if hit:
                return hit
            time.sleep(0.05)
        return None


def start_robot(ep: str, log):
    return subprocess.Popen([sys.executable, "-m", "footfall_sim.cli", "robot", "--connect", ep],
                            stdout=subprocess.PIPE, stderr=log, text=True)


def test_robot_killed_stops_the_controller_and_a_new_robot_walks_on(tmp_path):
    zenoh = pytest.importorskip("zenoh")
    exe = controller_binary()
    if not exe.is_file():
        pytest.skip(f"controller binary {exe} not found (cargo build --release -p controller)")
    from footfall_sim.node import zenoh_config

    ep = f"tcp/127.0.0.1:{_free_port()}"
    ctl_log = open(tmp_path / "controller.err", "wb")
    sim_log = open(tmp_path / "robot.err", "w")
    ctl = subprocess.Popen(
        [str(exe), "run", "--mode", "peer", "--listen", ep, "--no-multicast-scouting", "--filter",
         "--robot-timeout", str(ROBOT_TIMEOUT), "--command-timeout", "30"],
        cwd=ROOT, stdout=subprocess.PIPE, stderr=ctl_log)
    session = zenoh.open(zenoh_config([ep], []))
    states, measured = Watch(), Watch()
    robots = []
    figures = {}
    try:
        session.declare_subscriber("footfall/hrp2/state", states.add)
        session.declare_subscriber("footfall/hrp2/measured", measured.add)
        cmd = session.declare_publisher("footfall/hrp2/cmd/velocity")
        cmd_msg = json.dumps({"header": {"stamp": 0.0, "frame": "base", "seq": 0}, "vx": VX, "vy": 0.0, "wz": 0.0})
        stop_cmd = threading.Event()

        def command():
            while not stop_cmd.wait(0.2):
                cmd.put(cmd_msg)

        threading.Thread(target=command, daemon=True).start()
        t0 = time.monotonic()
        assert states.wait_for(lambda m: True, 20, t0), "no state from the controller"
        time.sleep(2.0)
        standing = states.since(time.monotonic() - 0.5)
        assert standing and all(m["mode"] == "standing" for m in standing), "no robot yet: it does not walk"

        # A robot: it walks.
        robots.append(start_robot(ep, sim_log))
        t_robot = time.monotonic()
        first = measured.wait_for(lambda m: True, 30, t_robot)
        assert first is not None, (tmp_path / "robot.err").read_text()
        x0 = first[1]["com"]["x"]
        walked = measured.wait_for(lambda m: m["com"]["x"] > x0 + 0.3, 30, t_robot)
        assert walked is not None, f"the robot did not walk 0.3 m: {measured.since(t_robot)[-1:]}"
        figures["robot walked 0.3 m after its start (s)"] = walked[0] - t_robot

        # Killed: the controller stops by itself.
        robots[0].send_signal(signal.SIGKILL)
        robots[0].wait()
        t_kill = time.monotonic()
        stopping = states.wait_for(lambda m: m["mode"] in ("stopping", "standing"), ROBOT_TIMEOUT + SLACK, t_kill)
        assert stopping is not None, "no stop after the robot was killed"
        figures["mode stopping after the kill (s)"] = stopping[0] - t_kill
        standing = states.wait_for(lambda m: m["mode"] == "standing", ROBOT_TIMEOUT + STOP_STEPS_MAX + SLACK, t_kill)
        assert standing is not None, f"not standing {ROBOT_TIMEOUT + STOP_STEPS_MAX + SLACK} s after the kill"
        figures["standing after the kill (s)"] = standing[0] - t_kill
        time.sleep(1.0)
        still = states.since(standing[0])
        assert all(m["mode"] == "standing" for m in still), "stays standing without a robot, command or not"
        x_stop = still[-1]["com"]["x"]

        # A new robot: the controller walks on, and so does the robot.
        robots.append(start_robot(ep, sim_log))
        t_new = time.monotonic()
        again = states.wait_for(lambda m: m["mode"] == "walking", 30, t_new)
        assert again is not None, "the controller did not walk on with the new robot"
        figures["walking again after the new robot started (s)"] = again[0] - t_new
        on = measured.wait_for(lambda m: m["com"]["x"] > x_stop + 0.3, 30, t_new)
        assert on is not None, f"the new robot did not walk 0.3 m: {measured.since(t_new)[-1:]}"
        figures["new robot walked 0.3 m (s)"] = on[0] - t_new
        new = measured.since(t_new)
        assert not any(m["fallen"] for m in new) and min(m["base"]["z"] for m in new) > 0.5
        stop_cmd.set()
    finally:
        for r in robots:
            if r.poll() is None:
                r.send_signal(signal.SIGTERM)
        outs = []
        for r in robots:
            try:
                outs.append(r.communicate(timeout=20)[0])
            except subprocess.TimeoutExpired:
                r.kill()
                outs.append(r.communicate()[0])
        ctl.send_signal(signal.SIGTERM)
        ctl_out, _ = ctl.communicate(timeout=20)
        ctl_log.close()
        sim_log.close()
        session.close()
        print("figures:", json.dumps(figures, indent=1))
    summary = ctl_out.decode()
    assert "robot timeouts 1," in summary, summary
    assert "no measured state from the robot" in (tmp_path / "controller.err").read_text()
    final = json.loads(outs[-1].strip().splitlines()[-1])
    assert not final["fallen"] and final["limp_steps"] == 0, final
    assert math.isfinite(final["base"][0])
