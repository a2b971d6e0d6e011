"""The Zenoh robot node in lockstep with a feeder of the real controller's references."""

import json
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

CONFIG_SCHEMAS = Path(__file__).resolve().parents[2] / "config" / "schemas"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.parametrize("lead", [False, True], ids=["clock", "clock_lead"])
def test_robot_node_lockstep(forward_run, lead):
    zenoh = pytest.importorskip("zenoh")
    jsonschema = pytest.importorskip("jsonschema")
    from footfall_sim.node import joints_messages, zenoh_config

    measured_schema = json.loads((CONFIG_SCHEMAS / "measured_state.schema.json").read_text())
    joints_schema = json.loads((CONFIG_SCHEMAS / "joints.schema.json").read_text())
    for _, payload in joints_messages(forward_run)[:5]:
        jsonschema.validate(json.loads(payload), joints_schema)

    port = _free_port()
    ep = f"tcp/127.0.0.1:{port}"
    got, clocks = [], []
    newest_at_tick = []  # the newest measured time when each tick arrived
    session = zenoh.open(zenoh_config([ep], []))
    robot = None
    feed = None
    try:
        robot = subprocess.Popen(
            [sys.executable, "-m", "footfall_sim.cli", "robot", "--listen", ep, "--lockstep", "--publish-clock",
             "--fast", "--duration", "3.0"] + (["--clock-lead"] if lead else []), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        time.sleep(1.5)
        # One subscriber for both topics: zenoh-python runs each subscriber's callbacks on its own
        # thread, so two would not see the robot's messages in the order it put them.
        def on_robot(s):
            key = str(s.key_expr)
            if key == "footfall/hrp2/measured":
                got.append(json.loads(s.payload.to_bytes()))
            elif key == "footfall/hrp2/clock":
                clocks.append(json.loads(s.payload.to_bytes()))
                newest_at_tick.append(got[-1]["t"] if got else None)

        sub = session.declare_subscriber("footfall/hrp2/*", on_robot)
        feed = subprocess.Popen(
            [sys.executable, "-m", "footfall_sim.cli", "feed", "--run-dir", str(forward_run), "--connect", ep,
             "--lockstep", "--duration", "3.0"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        out, err = robot.communicate(timeout=150)
        assert robot.returncode == 0, err
        time.sleep(0.5)
        sub.undeclare()
    finally:
        for p in (robot, feed):
            if p is not None and p.poll() is None:
                p.kill()
                p.wait()
        session.close()
    final = json.loads(out.strip().splitlines()[-1])
    assert final["sim_time"] == pytest.approx(3.0) and not final["fallen"] and final["rejected"] == 0
    assert final["measured"] == 600
    # everything published arrived, every 5 ms, in order, and valid
    assert len(got) >= 590
    ts = [m["t"] for m in got]
    assert all(b > a for a, b in zip(ts, ts[1:]))
    for m in got[::50]:
        jsonschema.validate(m, measured_schema)
    last = got[-1]
    assert not last["fallen"] and last["base"]["z"] > 0.6
    assert last["com"]["x"] > 0.15  # it walked forward (reference CoM at 3 s: ~0.5 m)
    assert last["contacts"]["left"]["force"] + last["contacts"]["right"]["force"] > 300
    assert len(clocks) >= 25 and clocks[-1]["t"] == pytest.approx(3.0, abs=0.11)
    # A tick goes out when the simulation reaches its time, or with the lead as it starts the
    # period before it.
    ahead = [c["t"] - n for c, n in zip(clocks, newest_at_tick) if n is not None and c["t"] > 0.5]
    assert len(ahead) >= 20
    if lead:
        assert min(ahead) > 0.08, ahead
    else:
        assert max(ahead) < 0.02, ahead
