"""The stack with the MuJoCo robot in lockstep, for measurements: `controller run --lockstep
--filter` with `[feedback] com_gain` set, `footfall-sim robot --lockstep --publish-clock`, a 0.2 m/s
velocity command or a scenario's commands and obstacles (`--scenario`, sent when the simulated clock
reaches their times), optionally a push on the trunk. Prints whether the robot fell, the simulated
time reached, the measured CoM against the NMPC's (RMS and largest), the touchdowns against the
controller's support changes, the simulator's CoP metrics and the feedback counters.

    .venv/bin/python scripts/robot_loop.py [--scenario config/scenarios/experiment_a.toml] [--gain 0.1]
        [--push-fy 150] [--com-offset 0.02] [--friction 0.5] [--json OUT.json]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import socket
import subprocess
import sys
import tempfile
import threading
import time
import tomllib
from pathlib import Path

import zenoh

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "sim"))
from footfall_sim.node import zenoh_config  # noqa: E402

sys.path.insert(0, str(REPO / "scripts"))
from demo_watch import robot_summary  # noqa: E402


TOUCHDOWN_WINDOW = (-0.06, 0.2)  # s about the plan's support change


def header(t: float, seq: int, frame: str = "world") -> dict:
    return {"stamp": t, "frame": frame, "seq": seq}


def velocity(t: float, seq: int, v) -> bytes:
    return json.dumps({"header": header(t, seq, "base"), "vx": v[0], "vy": v[1], "wz": v[2]}).encode()


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--gain", type=float, default=0.0, help="[feedback] com_gain (0: open loop)")
    p.add_argument("--dcm-threshold", type=float, default=0.0, help="[feedback] dcm_threshold (0: never re-initialise)")
    p.add_argument("--push-fy", type=float, default=0.0, help="lateral push on the trunk for 0.1 s (N)")
    p.add_argument("--push-fx", type=float, default=0.0, help="forward push on the trunk for 0.1 s (N)")
    p.add_argument("--push-at", type=float, default=5.1, help="push onset (s)")
    p.add_argument("--com-offset", type=float, default=0.0, help="trunk CoM shift unknown to the controller (m)")
    p.add_argument("--friction", type=float, default=1.0)
    p.add_argument("--duration", type=float, default=None, help="simulated seconds (default: the scenario's, else 12)")
    p.add_argument("--scenario", type=Path, help="a scenario file (config/scenarios/): its commands and obstacles")
    p.add_argument("--clock-lead", action="store_true", help="the robot ticks the clock 100 ms early (footfall-sim robot --clock-lead)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="another config/hrp2.toml key (its first line `KEY = ...`), e.g. half_width=0.03")
    p.add_argument("--json", type=Path, help="also write the result here")
    a = p.parse_args(argv)
    scenario = tomllib.loads(a.scenario.read_text()) if a.scenario else {"command": [{"t": 0.0, "velocity": [0.2, 0.0, 0.0]}]}
    commands = sorted(scenario.get("command", []), key=lambda c: c["t"])
    duration = a.duration or scenario.get("duration", 12.0)
    controller = os.environ.get("FOOTFALL_CONTROLLER", str(REPO / os.environ.get("CARGO_TARGET_DIR", "target") / "release" / "controller"))
    text = (REPO / "config" / "hrp2.toml").read_text()
    keep_out = tomllib.loads(text)["obstacles"]["security_margin"]  # R + m: the margin m
    config = Path(tempfile.mkdtemp()) / "hrp2.toml"
    assert all(f"{k} = 0.0 " in text for k in ("com_gain", "dcm_threshold"))
    text = (text.replace("com_gain = 0.0 ", f"com_gain = {a.gain} ")
            .replace("dcm_threshold = 0.0 ", f"dcm_threshold = {a.dcm_threshold} "))
    for item in a.set:
        key, _, value = item.partition("=")
        pattern = re.compile(rf"^{re.escape(key.strip())} = .*$", re.M)
        if not pattern.search(text):
            p.error(f"--set {item}: no line `{key.strip()} = ...` in config/hrp2.toml")
        text = pattern.sub(f"{key.strip()} = {value.strip()}", text, count=1)
    config.write_text(text)
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        ep = f"tcp/127.0.0.1:{s.getsockname()[1]}"
    ctl = subprocess.Popen([controller, "run", "--config", str(config), "--mode", "peer", "--listen", ep,
                            "--no-multicast-scouting", "--lockstep", "--filter", "--command-timeout", "60"],
                           cwd=REPO, stdout=subprocess.PIPE, stderr=open(config.parent / "controller.err", "wb"))
    session = zenoh.open(zenoh_config([ep], []))
    measured, states, supports = [], [], []
    session.declare_subscriber("footfall/hrp2/measured", lambda s: measured.append(json.loads(s.payload.to_bytes())))
    session.declare_subscriber("footfall/hrp2/state", lambda s: states.append(json.loads(s.payload.to_bytes())))

    def on_plan(sample) -> None:
        msg = json.loads(sample.payload.to_bytes())
        f = msg["support_foot"]
        if not supports or (f["x"], f["y"]) != supports[-1][2:]:
            supports.append((msg["header"]["stamp"], f["side"], f["x"], f["y"]))

    session.declare_subscriber("footfall/hrp2/plan/footsteps", on_plan)
    cmd = session.declare_publisher("footfall/hrp2/cmd/velocity")
    obstacles = session.declare_publisher("footfall/hrp2/map/obstacles")
    time.sleep(1.0)
    circles = [{"x": o["x"], "y": o["y"], "radius": o["radius"]} for o in scenario.get("obstacle", [])]
    if circles:
        obstacles.put(json.dumps({"header": header(0.0, 0), "circles": circles, "polygons": []}).encode())
    # The first command before the robot starts, the others when the robot's clock reaches them.
    pending = [c for c in commands if c["t"] > 0.0]
    first = next((c["velocity"] for c in commands if c["t"] <= 0.0), [0.0, 0.0, 0.0])
    cmd.put(velocity(0.0, 0, first))
    sent = threading.Lock()

    def on_clock(sample) -> None:
        t = json.loads(sample.payload.to_bytes())["t"]
        with sent:
            while pending and pending[0]["t"] <= t + 1e-9:
                c = pending.pop(0)
                cmd.put(velocity(t, len(commands) - len(pending), c["velocity"]))

    session.declare_subscriber("footfall/hrp2/clock", on_clock)
    time.sleep(0.3)
    robot = [sys.executable, "-m", "footfall_sim.cli", "robot", "--connect", ep, "--lockstep", "--publish-clock", "--fast",
             "--duration", str(duration), "--com-offset", str(a.com_offset), "--friction", str(a.friction)]
    if a.clock_lead:
        robot.append("--clock-lead")
    if a.push_fy or a.push_fx:
        robot += ["--push", f"{a.push_at},{a.push_fx},{a.push_fy},0.1"]
    print("robot:", " ".join(robot[3:]), flush=True)
    r = subprocess.run(robot, capture_output=True, text=True, timeout=900, cwd=REPO)
    time.sleep(0.3)
    ctl.terminate()
    out, _ = ctl.communicate(timeout=20)
    session.close()
    if not r.stdout.strip():
        print(f"the robot node failed:\n{r.stderr[-1000:]}", file=sys.stderr)
        return 1
    final = json.loads(r.stdout.strip().splitlines()[-1])
    rs = robot_summary(measured, states, {"x": 0.0, "y": 0.0}, len(supports))
    feedback = next((line.strip() for line in out.decode().splitlines() if "feedback" in line), "")
    final_pose = next((line.strip() for line in out.decode().splitlines() if "final pose" in line), "")
    clearance = min((math.dist(f[2:], (c["x"], c["y"])) - c["radius"] for f in supports for c in circles), default=None)
    # Every step the controller planned to land (a new support foot in its plan, announced up to a
    # sample before touchdown) against the simulated sole of that side coming into contact
    # (20 N) within TOUCHDOWN_WINDOW of it.
    touchdowns = [(b["t"], side) for side in ("left", "right")
                  for a_, b in zip(measured, measured[1:])
                  if b["contacts"][side]["in_contact"] and not a_["contacts"][side]["in_contact"]]
    end = measured[-1]["t"] if measured else 0.0
    lo, hi = TOUCHDOWN_WINDOW
    # A new support foot is a landing only if that foot has moved since it was last down (walking
    # starts from standing by choosing a stance foot, not by a step).
    down = {side: (states[0][f"{side}_foot"]["x"], states[0][f"{side}_foot"]["y"]) for side in ("left", "right")} if states else {}
    landed = []
    for t, side, x, y in supports:
        if side in down and math.dist(down[side], (x, y)) > 1e-3 and t <= end - hi:
            landed.append((t, side))
        down[side] = (x, y)
    missed = [(t, side) for t, side in landed if not any(s == side and t + lo <= u <= t + hi for u, s in touchdowns)]
    taken = len(landed) - len(missed)
    result = {
        "scenario": scenario.get("name", "forward 0.2 m/s"), "gain": a.gain, "dcm_threshold": a.dcm_threshold,
        "set": a.set,
        "push": [a.push_at, a.push_fx, a.push_fy] if (a.push_fx or a.push_fy) else None,
        "com_offset": a.com_offset, "friction": a.friction,
        "fallen": final["fallen"], "fell_at": final["fell_at"], "controller_fallen_at": final.get("controller_fallen_at"),
        "sim_time": final["sim_time"], "limp_steps": final["limp_steps"],
        "steps_landed": len(landed), "steps_taken": taken, "touchdowns": len(touchdowns),
        # A missed step: the plan's landing time and side, and the nearest touchdowns of that side.
        "steps_missed": [{"t": t, "side": side, "touchdowns_near": [round(u - t, 3) for u, s in touchdowns if s == side and abs(u - t) < 1.0]}
                         for t, side in missed],
        "end_drift_feet": final["end_drift_feet"], "cop_in_sole_fraction": final["cop_in_sole_fraction"],
        "cop_vs_zmp_rms": final["cop_vs_zmp_rms"], "real_time_factor": final["real_time_factor"],
        "com_tracking_rms": rs["com_tracking_rms_m"] if rs else None, "com_tracking_max": rs["com_tracking_max_m"] if rs else None,
        "min_step_clearance_to_keep_out": None if clearance is None else clearance - keep_out,
        "feedback": feedback, "controller": final_pose,
    }
    # The bar for a walk in the loop.
    result["passes"] = bool(
        not result["fallen"] and result["sim_time"] >= duration - 0.01 and taken == len(landed) > 0
        and result["end_drift_feet"] is not None and result["end_drift_feet"] < 0.05
        and result["cop_in_sole_fraction"] >= 0.99 and result["cop_vs_zmp_rms"] < 0.015
        and (clearance is None or clearance >= keep_out - 1e-9)  # steps on the circle: an active constraint
    )
    print(f"controller log: {config.parent / 'controller.err'}")
    print(json.dumps(result))
    if a.json:
        a.json.write_text(json.dumps(result, indent=2) + "\n")
    return 0 if result["passes"] else 1


if __name__ == "__main__":
    sys.exit(main())
