"""The README's main command, ``scripts/demo.sh`` (conftest.py ``demo``): planner, controller in
lockstep with the dynamic filter, the simulated HRP-2 in MuJoCo walking its whole-body references
and publishing the clock, and the recorder. The robot, not only the controller, reaches the goal:
its measured state (``measured``, published by ``footfall-sim robot``) and the recording say so."""
from __future__ import annotations

import json
import math

from mcap.reader import make_reader


def summary(demo) -> dict:
    assert demo.reached_goal, f"the demo did not reach the goal: {(demo.log_dir / 'demo.out').read_text()[-3000:]}"
    return json.loads((demo.log_dir / "summary.json").read_text())


def test_the_simulated_robot_walks_to_the_goal(demo):
    s = summary(demo)
    r = s["robot"]
    assert r is not None, "no measured state: the demo ran without its robot"
    assert not r["fallen"] and r["min_base_height_m"] > 0.5, r
    assert r["goal_error_m"] < 0.15, r
    # The measured CoM follows the controller's: the low-level controller tracks the references.
    assert r["com_tracking_matched"] > 0.9 * r["measured_messages"], r
    assert r["com_tracking_rms_m"] < 0.01 and r["com_tracking_max_m"] < 0.03, r
    assert r["cop_valid_fraction"] == 1.0, r
    # Every step of the plans is a touchdown of the robot (one either way: a contact that
    # flickers at the 20 N threshold).
    assert abs(r["touchdowns"] - r["controller_support_changes"]) <= 1, r
    assert r["touchdowns"] >= 20, r
    assert s["fallbacks"] == 0 and s["qp_failures"] == 0, s


def test_the_robot_summary_is_what_the_simulator_printed(demo):
    """The simulator's own last words (its summary line in robot.log) agree with the watcher's."""
    s = summary(demo)["robot"]
    line = [ln for ln in (demo.log_dir / "robot.log").read_text().splitlines() if ln.startswith("{")][-1]
    sim = json.loads(line)
    assert sim["fallen"] is False and sim["limp_steps"] == 0 and sim["rejected"] == 0, sim
    # The robot-in-the-loop criteria (the simulator's 1 ms steps): CoP in the loaded soles, CoP
    # against the controller's reference ZMP (its `trajectory`), the soles at the end.
    assert sim["cop_in_sole_fraction"] >= 0.99, sim
    assert sim["cop_vs_zmp_samples"] > 0.9 * sim["cop_samples"], sim
    assert sim["cop_vs_zmp_rms"] < 0.015, sim
    assert sim["end_drift_feet"] < 0.05, sim
    assert sim["sim_time"] >= s["sim_time_s"] - 1e-9
    assert math.hypot(sim["base"][0] - s["final_com"]["x"], sim["base"][1] - s["final_com"]["y"]) < 0.05


def test_the_recording_holds_the_robot(demo):
    """Every message of the loop is recorded: references out, measured state and clock in."""
    counts: dict[str, int] = {}
    with open(demo.mcap, "rb") as f:
        reader = make_reader(f)
        for channel in reader.get_summary().channels.values():
            counts[channel.topic] = reader.get_summary().statistics.channel_message_counts.get(channel.id, 0)
    states = counts["footfall/hrp2/state"]
    for topic in ("footfall/hrp2/joints", "footfall/hrp2/measured"):
        assert abs(counts[topic] - states) <= 0.02 * states, (topic, counts)
    assert abs(counts["footfall/hrp2/clock"] - states / 20) <= 5, counts
