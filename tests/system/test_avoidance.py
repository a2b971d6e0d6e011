"""A client that is not the planner sends a goal and an obstacle; the controller's footsteps avoid it:
every planned step (the plan holds the steps touching down within the NMPC horizon) and every
landed step is outside the keep-out circle R + margin. A plan from the recovery QP (status
`soft_recovery`: the QP was infeasible) may use the security margin, never the obstacle itself
(R + the foot's half diagonal); the README's "Where it departs" says why."""

from __future__ import annotations

import math

from footfall_client import Lockstep, header

MARGIN = 0.4  # config/hrp2.toml [obstacles] security_margin
FOOT_RADIUS = 0.5 * math.hypot(0.2172, 0.1380)  # config/hrp2.toml [robot] foot_length, foot_width
OBSTACLE = {"x": 1.4, "y": 0.05, "radius": 0.25}
GOAL = {"x": 3.0, "y": 0.0, "yaw": 0.0}


def clearance(x: float, y: float, margin: float = MARGIN) -> float:
    """Distance to the keep-out circle R + margin (negative inside)."""
    return math.hypot(x - OBSTACLE["x"], y - OBSTACLE["y"]) - (OBSTACLE["radius"] + margin)


def test_goal_and_obstacle_footsteps_avoid_it(start_controller, connect, paper_schedule):
    ctl = start_controller("--lockstep", config=paper_schedule)
    client = connect(ctl, "plan/footsteps", "state", "diagnostics")
    client.wait_matching("map/obstacles", "goal")
    assert client.alive("controller")
    client.put("map/obstacles", {"header": header(0), "circles": [OBSTACLE], "polygons": []})
    step = Lockstep(client)
    plans = []
    for i in range(600):
        if i % 5 == 0:  # the goal is an input like any other: refresh it within the command timeout
            client.put("goal", {"header": header(i), **GOAL})
        plans.append(step.tick())
        state = client["state"].last()
        if state and state["mode"] == "standing" and i > 50:
            break
    assert ctl.running()
    planned = [(s["x"], s["y"]) for p in plans if p["status"] != "soft_recovery" for s in p["steps"]]
    recovery = [(s["x"], s["y"]) for p in plans if p["status"] == "soft_recovery" for s in p["steps"]]
    landed = {(p["support_foot"]["x"], p["support_foot"]["y"]) for p in plans}
    assert len(landed) > 6, "the robot walked"
    worst = min(clearance(x, y) for x, y in planned + list(landed))
    assert worst >= -1e-3, f"a footstep is {-worst:.3f} m inside the keep-out circle"
    on_it = min((clearance(x, y, FOOT_RADIUS) for x, y in recovery), default=1.0)
    assert on_it >= -1e-3, f"a recovery plan puts a foot {-on_it:.3f} m onto the obstacle"
    near = min(clearance(x, y) for x, y in landed)
    assert near < 0.3, f"the walk never came near the obstacle (closest landed step {near:.2f} m outside)"
    # It got past the obstacle and stopped at the goal.
    com = client["state"].last()["com"]
    assert math.hypot(com["x"] - GOAL["x"], com["y"] - GOAL["y"]) < 0.25, com
    assert client["state"].last()["mode"] == "standing"
    diag = client["diagnostics"].last()
    assert diag["rejected_messages"] == 0, diag
    assert not client["plan/footsteps"].bad and not client["state"].bad
