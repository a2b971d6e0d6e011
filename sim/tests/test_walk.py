"""HRP-2 walks in MuJoCo from the real controller's references: the walk metrics."""

import json

import pytest

from footfall_sim.controller import ControllerSettings
from footfall_sim.play import PlayOptions, Push, play

RMS_TARGET = 0.015  # m, measured CoP vs reference ZMP


def assert_walks(s, drift=0.03, step_error=0.03, rms=RMS_TARGET, min_steps=13):
    assert s["walked"], f"fell at {s['fell_at']} s ({s['fall_reason']})"
    st = s["steps"]
    assert st["planned"] >= min_steps
    assert st["taken"] == st["planned"], f"missed steps landing at {st['missed_at']}"
    assert st["position_error_max"] < step_error
    assert s["end_drift"]["feet_vs_reference_max"] < drift
    assert s["cop_in_sole_fraction"] >= 0.99
    assert s["cop_vs_zmp_rms"] < rms
    assert s["peak_torque"] <= 150.0 + 1e-6


@pytest.fixture(scope="module")
def nominal(forward_run, tmp_path_factory):
    out = tmp_path_factory.mktemp("nominal")
    return out, play(forward_run, PlayOptions(), ControllerSettings(), out)


def test_forward_walks(nominal):
    out, s = nominal
    assert_walks(s, drift=0.01, step_error=0.01, rms=0.005)
    assert s["steps"]["extra_touchdowns"] == 0
    assert s["swing_releases"] == 0, "no swing released from its world reference without a push"
    saved = json.loads((out / "sim_summary.json").read_text())
    assert saved["steps"] == s["steps"]
    assert (out / "sim.png").stat().st_size > 10_000
    lines = (out / "sim.csv").read_text().splitlines()
    assert len(lines) == 1 + 2400 and lines[0].startswith("t,com_x")


def test_forward_at_friction_half(forward_run, tmp_path):
    assert_walks(play(forward_run, PlayOptions(friction=0.5), ControllerSettings(), tmp_path), drift=0.01)


def test_forward_with_the_trunk_com_2cm_off(forward_run, tmp_path):
    # The controller's model does not know the offset: the CoP sits ~8 mm ahead of the reference.
    s = play(forward_run, PlayOptions(com_offset=0.02), ControllerSettings(), tmp_path)
    assert_walks(s)


def test_a_lateral_push_is_survived(forward_run, tmp_path):
    s = play(forward_run, PlayOptions(pushes=[Push(4.0, 0.0, PUSH_OK, 0.1)], duration=8.0), ControllerSettings(), tmp_path)
    assert_walks(s, drift=0.05, step_error=0.05, rms=0.03, min_steps=9)


def test_a_large_push_is_detected_as_a_fall(forward_run, tmp_path):
    s = play(forward_run, PlayOptions(pushes=[Push(4.0, 0.0, 1500.0, 0.2)], duration=8.0), ControllerSettings(), tmp_path)
    assert not s["walked"]
    assert 4.0 < s["fell_at"] < 8.0


def test_without_feedforward_soft_gains_fall(forward_run, tmp_path):
    # Gravity sag: the joint PD alone at kp 3000 cannot hold the walk (the notes: falls near 3 s).
    s = play(forward_run, PlayOptions(duration=8.0), ControllerSettings(feedforward=False, stabiliser=False), tmp_path)
    assert not s["walked"]


PUSH_OK = 100.0  # N for 0.1 s (10 N s) on the trunk, lateral, at 4.0 s


def test_a_pushed_swing_is_released_and_catches_a_push_towards_the_stance_foot(forward_run, tmp_path):
    """150 N for 0.1 s to the left at 5.4 s (left single support: towards the stance foot, the
    weakest onset): survived with the swing sole released from its world reference, fallen with
    it held at the planned landing (``swing_tracking_gate = 0``)."""
    push = PlayOptions(pushes=[Push(5.4, 0.0, 150.0, 0.1)], duration=8.4, write_outputs=False)
    released = play(forward_run, push, ControllerSettings())
    assert released["walked"], released["fall_reason"]
    assert released["swing_releases"] >= 1
    held = play(forward_run, push, ControllerSettings(swing_tracking_gate=0.0))
    assert not held["walked"] and 5.4 < held["fell_at"] < 8.4, held["fell_at"]


def test_turning_on_the_spot(turn_run, tmp_path):
    # The foot damping acts in each sole's frame: in world axes a turning walk fell (team notes).
    s = play(turn_run, PlayOptions(), ControllerSettings(), tmp_path)
    assert_walks(s, drift=0.01, step_error=0.01, rms=0.005, min_steps=20)
    assert s["steps"]["yaw_error_max"] < 0.02
