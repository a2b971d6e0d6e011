"""The stack with the robot: ``controller run --lockstep --filter`` publishes whole-body joint
references, ``footfall-sim robot --lockstep --publish-clock`` walks them in MuJoCo and drives the
controller's clock, and a velocity command from this test sets the walk. Real processes, real
Zenoh on loopback (multicast scouting off), no recorded references."""

from __future__ import annotations

import json
import math
import socket
import subprocess
import sys
import time

import pytest

from conftest import ROOT, controller_binary

DURATION = 8.0  # s of simulated time
VX = 0.2


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def walk_command_then_robot(session, ep: str, duration: float, robot: str = "hrp2") -> list[str]:
    """Commands VX (the controller then walks as soon as it has a clock); returns the command line
    of a lockstep robot (``robot``: the model and the keys' name) that drives the clock, unpaced,
    for ``duration`` s."""
    cmd = session.declare_publisher(f"footfall/{robot}/cmd/velocity")
    time.sleep(1.0)
    cmd.put(json.dumps({"header": {"stamp": 0.0, "frame": "base", "seq": 0}, "vx": VX, "vy": 0.0, "wz": 0.0}))
    time.sleep(0.3)
    return [sys.executable, "-m", "footfall_sim.cli", "robot", "--robot", robot, "--model", robot, "--connect", ep,
            "--lockstep", "--publish-clock", "--fast", "--duration", str(duration)]


@pytest.mark.parametrize("robot,com_gain", [("hrp2", 0.0), ("hrp2", 0.1), ("talos", 0.0)])
def test_the_controller_walks_the_simulated_robot(tmp_path, robot, com_gain):
    """Open loop, and with the measured CoM fed back (`[feedback] com_gain`, see docs/topics.md);
    HRP-2 and Talos (``config/talos.toml``)."""
    zenoh = pytest.importorskip("zenoh")
    exe = controller_binary()
    if not exe.is_file():
        pytest.skip(f"controller binary {exe} not found (cargo build --release -p controller)")
    from footfall_sim.node import zenoh_config

    if robot == "talos":
        config = ROOT / "config" / "talos.toml"  # HRP-2's feedback: off
        assert com_gain == 0.0
    else:
        config = tmp_path / "hrp2.toml"
        text = (ROOT / "config" / "hrp2.toml").read_text()
        assert "com_gain = 0.0 " in text
        config.write_text(text.replace("com_gain = 0.0 ", f"com_gain = {com_gain} "))
    port = _free_port()
    ep = f"tcp/127.0.0.1:{port}"
    ctl_log = open(tmp_path / "controller.err", "wb")
    ctl = subprocess.Popen(
        [str(exe), "run", "--config", str(config), "--robot", robot, "--mode", "peer", "--listen", ep,
         "--no-multicast-scouting", "--lockstep", "--filter", "--command-timeout", "30"],
        cwd=ROOT, stdout=subprocess.PIPE, stderr=ctl_log)
    session = zenoh.open(zenoh_config([ep], []))
    measured, joints = [], []
    node = None
    try:
        session.declare_subscriber(f"footfall/{robot}/measured", lambda s: measured.append(json.loads(s.payload.to_bytes())))
        session.declare_subscriber(f"footfall/{robot}/joints", lambda s: joints.append(json.loads(s.payload.to_bytes())))
        node = subprocess.Popen(walk_command_then_robot(session, ep, DURATION, robot),
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        out, err = node.communicate(timeout=300)
        assert node.returncode == 0, err
        time.sleep(0.5)
    finally:
        if node is not None and node.poll() is None:
            node.kill()
        ctl.terminate()
        ctl_out, _ = ctl.communicate(timeout=20)
        ctl_log.close()
        session.close()
    final = json.loads(out.strip().splitlines()[-1])
    assert final["sim_time"] == pytest.approx(DURATION) and not final["fallen"], final
    assert final["rejected"] == 0 and final["limp_steps"] == 0, final
    assert ctl.returncode == 0, (tmp_path / "controller.err").read_text()
    summary = ctl_out.decode()
    assert "dynamic filter failures 0" in summary, summary
    taken = int(summary.split("measured-state feedback: ")[1].split(" taken")[0])
    assert (taken > 0) == (com_gain > 0), summary

    # The references came from the controller, every 5 ms, and the robot followed them.
    assert len(joints) >= DURATION / 0.005 * 0.95, len(joints)
    assert all(math.isfinite(j["base"]["x"]) for j in joints)
    last = measured[-1]
    assert last["t"] == pytest.approx(DURATION, abs=0.01)
    ref = min(joints, key=lambda j: abs(j["t"] - last["t"]))
    walked = last["com"]["x"]
    # Lockstep, unpaced (--fast): the robot and the controller go as fast as the slower of the two.
    names = [j["name"] for j in joints[-1]["joints"]]
    assert any(n.startswith({"hrp2": "LLEG", "talos": "leg_left_"}[robot]) for n in names), names
    print(f"{robot} in the loop: real-time factor {final['real_time_factor']:.2f} (controller --filter and MuJoCo together)")
    assert final["real_time_factor"] > 0
    print(f"{robot} in the loop: {len(joints)} joint references, CoM walked {walked:.3f} m in {DURATION} s, "
          f"final base {last['base']['x']:.3f} m against reference {ref['base']['x']:.3f} m")
    assert walked > 0.5 * VX * (DURATION - 2.0), f"the robot walked only {walked:.2f} m"
    drift = math.hypot(last["base"]["x"] - ref["base"]["x"], last["base"]["y"] - ref["base"]["y"])
    assert drift < 0.05, f"base {drift * 1e3:.0f} mm from its reference at the end"
    assert min(m["base"]["z"] for m in measured) > 0.5, "the base stays up"


def test_a_controller_that_gives_up_does_not_stall_the_robot(tmp_path):
    """A 600 N push on the controller's own model (``--pushes``) makes it fall (mode ``fallen``):
    it stops publishing references but goes on with its states; the robot in lockstep goes on
    with its last reference up to its duration instead of waiting for references, and says when
    the controller gave up."""
    zenoh = pytest.importorskip("zenoh")
    exe = controller_binary()
    if not exe.is_file():
        pytest.skip(f"controller binary {exe} not found (cargo build --release -p controller)")
    from footfall_sim.node import zenoh_config

    duration, push_at = 6.0, 3.0
    ep = f"tcp/127.0.0.1:{_free_port()}"
    ctl = subprocess.Popen(
        [str(exe), "run", "--mode", "peer", "--listen", ep, "--no-multicast-scouting", "--lockstep", "--filter",
         "--pushes", "--command-timeout", "30"],
        cwd=ROOT, stdout=subprocess.PIPE, stderr=open(tmp_path / "controller.err", "wb"))
    session = zenoh.open(zenoh_config([ep], []))
    robot = None
    try:
        pushed = []

        def on_measured(sample):
            m = json.loads(sample.payload.to_bytes())
            if m["t"] >= push_at and not pushed:
                pushed.append(m["t"])
                push.put(json.dumps({"header": {"stamp": 0.0, "frame": "world", "seq": 0},
                                     "fx": 0.0, "fy": 600.0, "duration": 0.1}))

        push = session.declare_publisher("footfall/hrp2/cmd/push")
        session.declare_subscriber("footfall/hrp2/measured", on_measured)
        robot = subprocess.run(walk_command_then_robot(session, ep, duration), capture_output=True, text=True, timeout=300)
        assert robot.returncode == 0, robot.stderr
    finally:
        ctl.terminate()
        out, _ = ctl.communicate(timeout=20)
        session.close()
    final = json.loads(robot.stdout.strip().splitlines()[-1])
    assert pushed, "no measured state reached the push time"
    assert "mode fallen" in out.decode(), out.decode()
    assert final["controller_fallen_at"] is not None and push_at <= final["controller_fallen_at"] <= push_at + 1.5, final
    assert final["sim_time"] == pytest.approx(duration), f"the robot stalled: {final}"
