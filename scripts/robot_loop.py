"""The stack with the MuJoCo robot in lockstep, for measurements: `controller run --lockstep
--filter` with `[feedback] com_gain` set, `footfall-sim robot --lockstep --publish-clock`, a 0.2 m/s
velocity command, optionally a push on the trunk. Prints whether the robot fell, the simulated
time reached, the measured CoM against the NMPC's (RMS and largest) and the feedback counters.

    .venv/bin/python scripts/robot_loop.py [--gain 0.1] [--push-fy 150] [--com-offset 0.02] [--friction 0.5]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import zenoh

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "sim"))
from footfall_sim.node import zenoh_config  # noqa: E402


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--gain", type=float, default=0.0, help="[feedback] com_gain (0: open loop)")
    p.add_argument("--dcm-threshold", type=float, default=0.0, help="[feedback] dcm_threshold (0: never re-initialise)")
    p.add_argument("--push-fy", type=float, default=0.0, help="lateral push on the trunk for 0.1 s (N)")
    p.add_argument("--push-fx", type=float, default=0.0, help="forward push on the trunk for 0.1 s (N)")
    p.add_argument("--push-at", type=float, default=5.1, help="push onset (s)")
    p.add_argument("--com-offset", type=float, default=0.0, help="trunk CoM shift unknown to the controller (m)")
    p.add_argument("--friction", type=float, default=1.0)
    p.add_argument("--duration", type=float, default=12.0, help="simulated seconds")
    a = p.parse_args(argv)
    controller = os.environ.get("FOOTFALL_CONTROLLER", str(REPO / os.environ.get("CARGO_TARGET_DIR", "target") / "release" / "controller"))
    text = (REPO / "config" / "hrp2.toml").read_text()
    config = Path(tempfile.mkdtemp()) / "hrp2.toml"
    assert "com_gain = 0.0 " in text and "dcm_threshold = 0.0 " in text
    config.write_text(text.replace("com_gain = 0.0 ", f"com_gain = {a.gain} ")
                      .replace("dcm_threshold = 0.0 ", f"dcm_threshold = {a.dcm_threshold} "))
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        ep = f"tcp/127.0.0.1:{s.getsockname()[1]}"
    ctl = subprocess.Popen([controller, "run", "--config", str(config), "--mode", "peer", "--listen", ep,
                            "--no-multicast-scouting", "--lockstep", "--filter", "--command-timeout", "60"],
                           cwd=REPO, stdout=subprocess.PIPE, stderr=open(config.parent / "controller.err", "wb"))
    session = zenoh.open(zenoh_config([ep], []))
    measured, states = [], []
    session.declare_subscriber("footfall/hrp2/measured", lambda s: measured.append(json.loads(s.payload.to_bytes())))
    session.declare_subscriber("footfall/hrp2/state", lambda s: states.append(json.loads(s.payload.to_bytes())))
    cmd = session.declare_publisher("footfall/hrp2/cmd/velocity")
    time.sleep(1.0)
    cmd.put(json.dumps({"header": {"stamp": 0.0, "frame": "base", "seq": 0}, "vx": 0.2, "vy": 0.0, "wz": 0.0}))
    time.sleep(0.3)
    robot = [sys.executable, "-m", "footfall_sim.cli", "robot", "--connect", ep, "--lockstep", "--publish-clock", "--fast",
             "--duration", str(a.duration), "--com-offset", str(a.com_offset), "--friction", str(a.friction)]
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
    by_t = {round(s["t"], 3): s for s in states}
    errs = [math.hypot(m["com"]["x"] - by_t[k]["com"]["x"], m["com"]["y"] - by_t[k]["com"]["y"])
            for m in measured if (k := round(m["t"], 3)) in by_t]
    rms = math.sqrt(sum(e * e for e in errs) / len(errs)) if errs else float("nan")
    feedback = next((line.strip() for line in out.decode().splitlines() if "feedback" in line), "")
    final_pose = next((line.strip() for line in out.decode().splitlines() if "final pose" in line), "")
    print(f"controller log: {config.parent / 'controller.err'}")
    print(f"gain {a.gain}, DCM threshold {a.dcm_threshold}, push ({a.push_fx}, {a.push_fy}) N at {a.push_at} s, CoM offset {a.com_offset} m, friction {a.friction}: "
          f"fallen {final['fallen']} (controller gave up at {final.get('controller_fallen_at')}), sim time {final['sim_time']:.2f} s, limp steps {final['limp_steps']}; "
          f"measured CoM vs NMPC CoM RMS {rms * 1e3:.1f} mm, largest {max(errs, default=math.nan) * 1e3:.1f} mm; {feedback}; "
          f"controller: {final_pose}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
