"""Lockstep mode: one NMPC iteration per clock message, and the same inputs give the same plans."""

from __future__ import annotations

import time

from footfall_client import Lockstep, header

MAP = {"circles": [{"x": 1.2, "y": 0.1, "radius": 0.25}, {"x": 2.0, "y": -1.1, "radius": 0.3}], "polygons": []}


def run_script(start_controller, connect, config: str) -> list[dict]:
    ctl = start_controller("--lockstep", config=config)
    client = connect(ctl, "plan/footsteps")
    client.wait_matching("map/obstacles", "goal", "cmd/velocity")
    client.put("map/obstacles", {"header": header(0), **MAP})
    step = Lockstep(client)
    plans = []
    for i in range(120):
        if i < 30 and i % 5 == 0:
            client.put("cmd/velocity", {"header": header(i, frame="base"), "vx": 0.2, "vy": 0.05, "wz": 0.1})
        if i >= 40 and i % 5 == 0:
            client.put("goal", {"header": header(i), "x": 2.5, "y": 0.3, "yaw": 0.5})
        plans.append(step.tick())
    assert ctl.running()
    assert ctl.stop() == 0
    return plans


def test_same_inputs_same_footstep_plans(start_controller, connect, paper_schedule):
    first = run_script(start_controller, connect, paper_schedule)
    second = run_script(start_controller, connect, paper_schedule)
    assert [p["iteration"] for p in first] == list(range(1, 121))
    assert sum(len(p["steps"]) for p in first) > 100, "the robot walked"
    assert first == second


def test_no_clock_no_iteration(start_controller, connect, paper_schedule):
    ctl = start_controller("--lockstep", config=paper_schedule)
    client = connect(ctl, "plan/footsteps", "state")
    step = Lockstep(client)
    step.tick()
    step.tick()
    time.sleep(0.5)
    assert client["plan/footsteps"].count() == 2
    assert client["state"].wait_for(lambda m: m["header"]["seq"] == 39, 2.0) is not None, "20 states per iteration"
    assert client["state"].count() == 40
