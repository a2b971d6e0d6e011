"""Talos, the second robot: its MuJoCo model against Pinocchio on example-robot-data's own URDF,
and its walk in MuJoCo from the real controller's references (``config/talos.toml``)."""

import numpy as np
import mujoco
import pinocchio as pin
import pytest

from footfall_sim import model as M
from footfall_sim.controller import ControllerSettings
from footfall_sim.play import PlayOptions, play
from footfall_sim.reference import robot_of_run

WHEEL_URDF = M.example_robot_data() / "robots" / "talos_data" / "robots" / "talos_reduced.urdf"


@pytest.fixture(scope="module")
def talos():
    return M.build(M.ModelOptions(robot="talos"))


def test_talos_model_matches_pinocchio(talos):
    pm = pin.buildModelFromUrdf(str(WHEEL_URDF), pin.JointModelFreeFlyer())
    pd = pm.createData()
    assert talos.total_mass == pytest.approx(pin.computeTotalMass(pm), rel=1e-9)
    assert sorted(talos.joint_names) == sorted(list(pm.names)[2:])
    efforts = M.urdf_effort_limits(WHEEL_URDF)
    assert np.allclose(talos.effort, [efforts[n] for n in talos.joint_names])
    # Half-sitting with the arms and legs bent: CoM and sole frames agree with Pinocchio.
    rng = np.random.default_rng(3)
    q = pin.neutral(pm)
    q[2] = 1.02
    for name in talos.joint_names:
        j = pm.joints[pm.getJointId(name)]
        q[j.idx_q] = rng.uniform(pm.lowerPositionLimit[j.idx_q], pm.upperPositionLimit[j.idx_q]) * 0.5
    pin.forwardKinematics(pm, pd, q)
    pin.updateFramePlacements(pm, pd)
    m, d = talos.model, mujoco.MjData(talos.model)
    d.qpos[:3] = q[:3]
    d.qpos[3:7] = [q[6], q[3], q[4], q[5]]
    for name, qa in zip(talos.joint_names, talos.qadr):
        d.qpos[qa] = q[pm.joints[pm.getJointId(name)].idx_q]
    mujoco.mj_forward(m, d)
    assert np.allclose(d.subtree_com[0], pin.centerOfMass(pm, pd, q), atol=1e-9)
    for sole, frame in M.ROBOTS["talos"].sole_link.items():
        assert np.allclose(d.site_xpos[talos.sole_site[sole]], pd.oMf[pm.getFrameId(frame)].translation, atol=1e-9)
    # The sole boxes' bottom faces lie on the sole frames.
    box = M.foot_box("talos")
    assert box.center[2] == pytest.approx(box.size[2] / 2)


def test_talos_walks_forward(talos_forward_run, tmp_path):
    assert robot_of_run(talos_forward_run) == "talos"
    s = play(talos_forward_run, PlayOptions(), ControllerSettings(), tmp_path)
    assert s["walked"], f"fell at {s['fell_at']} s ({s['fall_reason']})"
    st = s["steps"]
    assert st["planned"] >= 13 and st["taken"] == st["planned"], f"missed steps at {st['missed_at']}"
    assert st["position_error_max"] < 0.01
    assert s["end_drift"]["feet_vs_reference_max"] < 0.01
    assert s["cop_in_sole_fraction"] >= 0.99
    assert s["cop_vs_zmp_rms"] < 0.01
    print(f"talos forward: steps {st['taken']}/{st['planned']}, drift {s['end_drift']['feet_vs_reference_max'] * 1e3:.1f} mm, "
          f"CoP in sole {s['cop_in_sole_fraction'] * 100:.2f} %, CoP-ZMP RMS {s['cop_vs_zmp_rms'] * 1e3:.1f} mm, "
          f"peak torque {s['peak_torque']:.0f} N m")


def test_an_hrp2_player_refuses_talos_references(talos_forward_run):
    with pytest.raises(ValueError, match="talos"):
        play(talos_forward_run, PlayOptions(robot="hrp2", write_outputs=False), ControllerSettings())
