"""The robot's own stop when its references end (``footfall_sim/halt.py``): the plan's invariants
on the references of the real controller binary, and in MuJoCo the halt stands in every phase,
where holding the last reference falls (left swing: holding falls at 4 of 16 cuts of `forward`)."""

from __future__ import annotations

import math
import tomllib

import mujoco
import numpy as np
import pytest

from conftest import ROOT
from footfall_sim import geometry
from footfall_sim import halt as halting
from footfall_sim.controller import Controller
from footfall_sim.model import ModelOptions, build
from footfall_sim.play import PlayOptions, play
from footfall_sim.reference import cut, load

# On `forward` (0.8 s steps from 1.2 s): the right sole swings at 4.2 s, both are down at 4.45 s,
# the left swings at 4.9 s.
CUTS = {"right swing": 4.2, "double support": 4.45, "left swing": 4.9}


@pytest.fixture(scope="module")
def nominal():
    return build(ModelOptions())


def halted(run_dir, nominal, t_cut: float) -> tuple[Controller, int, halting.Halt]:
    ctl = Controller(nominal, cut(load(run_dir, nominal), t_cut))
    k = len(ctl.ref.t) - 1
    h = halting.plan(ctl, k)
    ctl.extend(h.t, h.qpos, h.qvel)
    return ctl, k, h


@pytest.mark.parametrize("phase", CUTS)
def test_the_plan_lands_the_swing_within_reach_and_ends_at_rest_over_the_feet(forward_run, nominal, phase):
    ctl, k, h = halted(forward_run, nominal, CUTS[phase])
    s = halting.HaltSettings()
    assert h.ik_error < 1e-8, "every sample's IK reached its targets"
    # Continuous with the reference: the first sample one period on.
    step = np.zeros(nominal.model.nv)
    mujoco.mj_differentiatePos(nominal.model, step, 1.0, ctl.ref.qpos[k], h.qpos[0])
    assert np.abs(step).max() < 0.02, f"first halt sample {np.abs(step).max():.4f} from the last reference"
    pos, R = ctl.sole_pos, ctl.sole_R
    if phase == "double support":
        assert h.swing is None and h.landing is None
    else:
        assert h.swing == ("r_sole" if phase == "right swing" else "l_sole")
        i = 0 if h.swing == "l_sole" else 1
        st = 1 - i
        assert np.abs(pos[k:, st] - pos[k, st]).max() < 1e-9, "the stance sole stays where it is"
        landed = k + int(round(h.touchdown / 0.005))
        assert abs(pos[landed, i, 2]) < 1e-9 and pos[k:landed, i, 2].min() >= -1e-9, "down at touchdown, never below"
        yaw_st = math.atan2(R[k, st, 1, 0], R[k, st, 0, 0])
        local = geometry.rot2(yaw_st).T @ (pos[landed, i, :2] - pos[k, st, :2])
        mirror = np.array([1.0, -1.0 if i == 0 else 1.0])
        reach = geometry.convex_hull(np.array(s.reach))
        assert geometry.inside(reach, mirror * local, 1e-9), f"landing {local} outside the reach"
        yaw_land = math.atan2(R[landed, i, 1, 0], R[landed, i, 0, 0])
        assert abs(math.remainder(yaw_land - yaw_st, math.tau)) <= s.yaw_max + 1e-9
        assert s.swing_time[0] - 1e-9 <= h.touchdown <= s.swing_time[1] + 0.005
    assert np.linalg.norm(h.dcm_end) < 1e-3, f"the planned DCM ends {h.dcm_end} from the soles' midpoint"
    assert np.abs(h.qvel[-halting._STILL:]).max() == 0.0, "at rest at the end"
    # Its own multi-body ZMP (inverse dynamics of the planned motion) stays over the soles but in
    # the last 30-55 ms of a fast swing (0.15 s), whose leg dynamics the LIPM plan does not know
    # (measured: up to 4.3 cm off at 2 % of the samples); MuJoCo's stabiliser absorbs that (below).
    box = geometry.sole_corners(ctl.foot_center, ctl.foot_size)
    off = []
    for j in range(k + 1, len(ctl.ref.t)):
        down = [n for n in range(2) if pos[j, n, 2] < 1e-3]
        hull = geometry.convex_hull(np.concatenate(
            [geometry.place(box, pos[j, n, :2], R[j, n, :2, :2]) for n in down]))
        off.append(float(np.linalg.norm(geometry.project(hull, ctl.zmp_mb[j]) - ctl.zmp_mb[j])))
    off = np.array(off)
    assert (off > 1e-3).mean() <= 0.05 and off.max() < 0.05, f"multi-body ZMP off the soles: {off.max():.4f} m, {(off > 1e-3).mean():.1%}"
    if h.swing is not None:
        assert off[int(round(h.touchdown / 0.005)) - 1 :].max() < 1e-3, "on the soles from touchdown on"


def test_holding_the_last_reference_falls_where_the_halt_stands(forward_run):
    held = play(forward_run, PlayOptions(cut=CUTS["left swing"], hold=2.5, write_outputs=False))
    assert held["fell_at"] is not None, "holding mid-swing falls (what the halt is for)"
    for phase, t_cut in CUTS.items():
        s = play(forward_run, PlayOptions(cut=t_cut, halt=True, hold=2.5, write_outputs=False))
        assert s["fell_at"] is None, (phase, s["fell_at"], s["fall_reason"])
        assert s["cop_in_sole_fraction"] >= 0.99, (phase, s["cop_in_sole_fraction"])
        assert s["end_drift"]["feet_vs_reference_max"] < 0.01, (phase, s["end_drift"])
        if s["halt"]["swing"]:
            side = "left" if s["halt"]["swing"] == "l_sole" else "right"
            late = [td for td in s["touchdowns"] if td["side"] == side and td["t"] > t_cut]
            assert late and abs(late[0]["t"] - (t_cut + s["halt"]["touchdown"])) < 0.1, (phase, late)


def test_references_take_over_only_where_the_robot_stands_and_blend_in(nominal):
    standing = np.array([[0.5, 0.1, 0.0, 0.2], [0.5, -0.1, 0.0, 0.2]])
    assert halting.disagreement(standing + [0.01, 0.0, 0.0, 0.03], standing) is None
    up = standing.copy()
    up[1, 2] = 0.02
    assert "above the ground" in halting.disagreement(up, standing)
    assert "from where the robot stands" in halting.disagreement(standing + [0.05, 0.0, 0.0, 0.0], standing)
    assert "from where the robot stands" in halting.disagreement(standing + [0.0, 0.0, 0.0, 0.1], standing)
    m = nominal.model
    q_hold, q_new = np.zeros(m.nq), np.zeros(m.nq)
    q_hold[3] = q_new[3] = 1.0
    q_hold[0], q_new[0], q_new[7] = 0.3, 0.32, 0.1
    b = halting.Blend(m, q_hold, q_new, t0=1.0, duration=0.3)
    t = np.array([1.0, 1.15, 1.3])
    qs, vs = np.repeat(q_new[None], 3, axis=0), np.zeros((3, m.nv))
    assert b.apply(t, qs, vs)
    assert np.allclose(qs[0], q_hold) and np.allclose(qs[2], q_new), "starts at the held pose, ends on the references"
    assert np.isclose(qs[1, 0], 0.31) and np.isclose(vs[0, 0], 0.02 / 0.3), "a linear fade, its rate in the velocity"


def test_settings_are_validated_and_within_the_nmpcs_reach():
    with pytest.raises(ValueError, match="tau"):
        halting.HaltSettings(tau=0.0).validate()
    with pytest.raises(ValueError, match="swing_time"):
        halting.HaltSettings(swing_time=(0.5, 0.3)).validate()
    with pytest.raises(ValueError, match="reach"):
        halting.HaltSettings(reach=((0.0, -0.2), (0.1, -0.3))).validate()
    with pytest.raises(ValueError, match="y < 0"):
        halting.HaltSettings(reach=((0.0, 0.2), (0.1, -0.3), (-0.1, -0.3))).validate()
    cfg = tomllib.loads((ROOT / "config" / "hrp2.toml").read_text())
    nmpc = geometry.convex_hull(np.array(cfg["reachability"]["vertices"], dtype=float))
    s = halting.HaltSettings()
    assert all(geometry.inside(nmpc, np.array(v), 1e-12) for v in s.reach), "never beyond the NMPC's reach"
    assert s.yaw_max <= cfg["reachability"]["theta_max"]
