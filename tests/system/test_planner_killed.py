"""Fault: the real planner is killed (SIGKILL) while the robot follows its waypoints. The
controller keeps running, stops the robot within the command timeout plus the stopping steps,
publishes no NaN, and walks again when a new planner comes up."""

from __future__ import annotations

import signal
import subprocess
import time

from conftest import REPO, free_port

TIMEOUT = 1.0
STOP_MARGIN = 6.0  # at most six 0.8 s steps (controller/src/wpg/mod.rs STOP_MAX_STEPS) and the CoM coming to rest


def speed(state: dict) -> float:
    return (state["com"]["vx"] ** 2 + state["com"]["vy"] ** 2) ** 0.5


def start_planner(controller_endpoint: str, log) -> subprocess.Popen:
    return subprocess.Popen(
        [str(REPO / ".venv/bin/python"), "-m", "footfall_planner", "--map", str(REPO / "config/maps/default.toml"), "--map-goal",
         "--seed", "1", "--publish-period", "0.25", "--mode", "peer", "--listen", f"tcp/127.0.0.1:{free_port()}",
         "--connect", controller_endpoint, "--no-multicast-scouting"],
        cwd=REPO, stdout=log, stderr=subprocess.STDOUT,
    )


def test_killing_the_planner_stops_the_robot_and_a_new_planner_resumes(start_controller, connect, tmp_path):
    ctl = start_controller("--command-timeout", str(TIMEOUT))
    client = connect(ctl, "state", "diagnostics", "plan/waypoints")
    log = open(tmp_path / "planner.log", "w")
    planner = start_planner(ctl.endpoint, log)
    replacement = None
    try:
        walking = client["state"].wait_for(lambda m: m["mode"] == "walking" and speed(m) > 0.1, 30.0)
        assert walking is not None, f"never walked: {client['state'].last()}"
        assert client["plan/waypoints"].last() is not None, "no waypoints from the planner"
        time.sleep(2.0)
        planner.send_signal(signal.SIGKILL)
        planner.wait(timeout=5)
        start = client["state"].count()
        stopped = client["state"].wait_for(lambda m: m["mode"] in ("stopping", "standing") and speed(m) < 0.02, TIMEOUT + STOP_MARGIN, start=start)
        assert stopped is not None, f"did not stop: {client['state'].last()}"
        assert ctl.running(), "the controller died with the planner"
        n_diag = client["diagnostics"].count()
        time.sleep(1.0)
        assert client["diagnostics"].count() > n_diag, "no diagnostics after the planner died"
        # A new planner: the robot walks on towards the goal.
        replacement = start_planner(ctl.endpoint, log)
        x0 = client["state"].last()["com"]["x"]
        again = client["state"].wait_for(lambda m: m["mode"] == "walking" and m["com"]["x"] > x0 + 0.2, 30.0, start=client["state"].count())
        assert again is not None, f"did not resume: {client['state'].last()}"
    finally:
        for p in (planner, replacement):
            if p is not None and p.poll() is None:
                p.kill()
                p.wait()
        log.close()
    assert not client["state"].bad, client["state"].bad[:3]
    assert ctl.stop() == 0
