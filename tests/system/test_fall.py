"""A push beyond the limit, sent to the node (`controller run --pushes`, `cmd/push`), ends in
`fallen` within a bounded time: the node reports when and why in `diagnostics` and `state`, stops
publishing `trajectory`, keeps every output finite and keeps answering the clock. A small push
first, and malformed ones, change nothing."""

from __future__ import annotations

import math

from footfall_client import Lockstep, header

PERIOD = 0.1  # lockstep s per tick: `timing.replan_period` of the `paper_schedule` config
FALL_WITHIN = 2.0  # s after the push


def finite(m) -> bool:
    if isinstance(m, dict):
        return all(finite(v) for v in m.values())
    if isinstance(m, list):
        return all(finite(v) for v in m)
    return not isinstance(m, float) or math.isfinite(m)


def test_a_push_beyond_the_limit_ends_in_fallen_and_is_reported(start_controller, connect, paper_schedule):
    ctl = start_controller("--lockstep", "--pushes", config=paper_schedule)
    client = connect(ctl, "plan/footsteps", "diagnostics", "state", "trajectory")
    client.wait_matching("cmd/velocity", "cmd/push")
    step = Lockstep(client, PERIOD)

    def walk(ticks: int) -> None:
        for _ in range(ticks):
            if step.n % 5 == 0:
                client.put("cmd/velocity", {"header": header(step.n, frame="base"), "vx": 0.2, "vy": 0.0, "wz": 0.0})
            step.tick()

    walk(30)
    # Malformed pushes are rejected and counted; a 20 N push for 0.1 s is caught.
    for bad in [
        {"header": header(1), "fx": 1e6, "fy": 0.0, "duration": 0.1},
        {"header": header(2), "fx": 10.0, "fy": 0.0, "duration": 0.0},
        {"header": header(3, frame="base"), "fx": 10.0, "fy": 0.0, "duration": 0.1},
        {"header": header(4), "fx": 10.0, "fy": 0.0, "duration": 30.0},
    ]:
        client.put("cmd/push", bad)
    client.put("cmd/push", {"header": header(5), "fx": 0.0, "fy": 20.0, "duration": 0.1})
    walk(20)
    diag = client["diagnostics"].wait_for(lambda m: m["iterations"] == step.n, 5.0)
    assert diag is not None
    assert diag["mode"] == "walking" and diag.get("fell_at") is None, diag
    assert diag["rejected_messages"] >= 4, diag

    t_push = step.n * PERIOD
    client.put("cmd/push", {"header": header(6), "fx": 0.0, "fy": 600.0, "duration": 0.1})
    walk(int(FALL_WITHIN / PERIOD) + 10)
    assert ctl.running(), "the node goes on after the fall"
    last = client["diagnostics"].wait_for(lambda m: m["iterations"] == step.n, 5.0)
    assert last is not None
    assert last["mode"] == "fallen", last
    assert last["fall_reason"], last
    fell_at = last["fell_at"]
    assert t_push <= fell_at <= t_push + FALL_WITHIN, (t_push, fell_at)

    states = client["state"].messages()
    assert states and all(finite(s) for s in states), "every state finite"
    after = [s for s in states if s["t"] > fell_at + 1e-9]
    assert after and all(s["mode"] == "fallen" for s in after)
    # The CoM stays near the feet: the last finite output is held, not extrapolated.
    for s in after:
        feet = [s["left_foot"], s["right_foot"]]
        near = min(math.hypot(s["com"]["x"] - f["x"], s["com"]["y"] - f["y"]) for f in feet)
        assert near < 1.0, s
    trajectories = client["trajectory"].messages()
    assert trajectories and all(finite(m) for m in trajectories)
    late = [m for m in trajectories if m["header"]["stamp"] > fell_at + 1e-9]
    assert not late, f"{len(late)} trajectory references after the fall"

    assert ctl.stop() == 0
    out = ctl.stdout()
    assert "mode fallen (fell at" in out and "pushes 2" in out, out
