import math

import mujoco
import numpy as np
import pytest

from footfall_sim import model as M
from footfall_sim.controller import Controller, ControllerSettings, sole_wrenches, total_cop
from footfall_sim.play import initial_state
from footfall_sim.reference import constant, load


def test_mass_matches_pinocchio():
    pin = pytest.importorskip("pinocchio")
    r = M.build()
    pm = pin.buildModelFromUrdf(str(M.default_urdf()), pin.JointModelFreeFlyer())
    oracle = sum(i.mass for i in pm.inertias)
    assert r.total_mass == pytest.approx(oracle, abs=1e-9)
    assert r.total_mass == pytest.approx(57.7, abs=0.05)


def test_actuators_have_the_urdf_limits_and_one_per_joint():
    pin = pytest.importorskip("pinocchio")
    r = M.build()
    pm = pin.buildModelFromUrdf(str(M.default_urdf()), pin.JointModelFreeFlyer())
    names = [n for n in pm.names if n not in ("universe", "root_joint")]
    assert sorted(r.joint_names) == sorted(names)
    for name in names:
        jid = pm.getJointId(name)
        eff = pm.effortLimit[pm.joints[jid].idx_v]
        i = r.joint_names.index(name)
        assert r.model.actuator_ctrlrange[i].tolist() == pytest.approx([-eff, eff])
        assert r.model.actuator_forcerange[i].tolist() == pytest.approx([-eff, eff])
        assert r.model.actuator_trntype[i] == mujoco.mjtTrn.mjTRN_JOINT
    assert r.model.actuator_gainprm[:, 0] == pytest.approx(np.ones(r.nu))


def test_structure_and_options():
    r = M.build()
    m = r.model
    assert m.nq == 7 + 28 and m.nv == 6 + 28
    assert m.jnt_type[0] == mujoco.mjtJoint.mjJNT_FREE
    assert m.body_parentid[r.root_body] == 0
    assert m.opt.timestep == 0.001 and m.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    assert np.all(m.dof_armature[6:] == 0.1) and np.all(m.dof_armature[:6] == 0)
    for s in M.SOLES:
        g = r.sole_geom[s]
        # the sole box is the URDF's foot: 0.2172 x 0.138 x 0.05, 0.01 m ahead, bottom on the sole
        assert 2 * m.geom_size[g] == pytest.approx([0.2172, 0.138, 0.05])
        assert m.geom_pos[g] == pytest.approx([0.01, 0.0, 0.025])
        assert m.body_mass[r.sole_body[s]] == 0.0


def test_friction_and_com_offset_options():
    r = M.build(M.ModelOptions(friction=0.5, com_offset=(0.02, 0.0, 0.0)))
    base = M.build()
    assert r.model.geom_friction[r.sole_geom["l_sole"], 0] == 0.5
    assert r.model.geom_friction[r.floor_geom, 0] == 0.5
    d = r.model.body_ipos[r.torso_body] - base.model.body_ipos[base.torso_body]
    assert d == pytest.approx([0.02, 0, 0])
    assert r.total_mass == pytest.approx(base.total_mass)
    with pytest.raises(ValueError):
        M.ModelOptions(friction=-1).validate()


def test_standing_two_seconds_and_the_sole_sensors(forward_run):
    r = M.build()
    ref = constant(load(forward_run, r), duration=2.0)
    ctl = Controller(r, ref, ControllerSettings())
    m = r.model
    d = mujoco.MjData(m)
    initial_state(r, ref, d)
    for i in range(2000):
        mujoco.mj_step1(m, d)
        d.ctrl[:] = ctl.compute(d, i * 0.001, 0.001)
        mujoco.mj_step2(m, d)
    assert d.qpos[2] > 0.6, "the base sank: fell"
    tilt = math.degrees(math.acos(d.xmat[r.root_body][8]))
    assert tilt < 2.0
    assert np.linalg.norm(d.qpos[:2] - ref.qpos[0][:2]) < 0.01
    mujoco.mj_forward(m, d)
    w = sole_wrenches(r, d)
    p, fz = total_cop(w)
    # the sensors carry the weight ...
    assert fz == pytest.approx(r.total_mass * 9.81, rel=0.01)
    # ... and agree with MuJoCo's contact forces (the independent oracle)
    tot = np.zeros(3)
    f6 = np.zeros(6)
    for i in range(d.ncon):
        c = d.contact[i]
        mujoco.mj_contactForce(m, d, i, f6)
        tot += c.frame.reshape(3, 3).T @ f6[:3]
    assert abs(tot[2]) == pytest.approx(fz, rel=1e-6)
    # standing CoP between the feet, under the CoM
    assert np.linalg.norm(p - d.subtree_com[r.root_body][:2]) < 0.01
