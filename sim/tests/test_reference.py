import numpy as np

from footfall_sim import geometry
from footfall_sim import model as M
from footfall_sim.reference import load, sole_poses


def test_joints_csv_converts_to_mujoco(forward_run):
    r = M.build()
    ref = load(forward_run, r)
    # forward kinematics of the converted configurations put the soles where trajectory.csv says
    for k in range(0, len(ref.t), 97):
        sp = sole_poses(r, ref.qpos[k])
        for s in M.SOLES:
            assert np.allclose(sp[s], ref.feet[s][k], atol=1e-6), (ref.t[k], s, sp[s], ref.feet[s][k])
    # the free joint's linear velocity is in the world frame: it differentiates the base position
    fd = np.gradient(ref.qpos[:, 0:3], ref.t, axis=0)
    assert np.max(np.abs(fd[1:-1] - ref.qvel[1:-1, 0:3])) < 0.02
    assert np.allclose(np.linalg.norm(ref.qpos[:, 3:7], axis=1), 1.0, atol=1e-6)
    assert len(ref.steps.t) >= 13 and set(ref.steps.side) == {"left", "right"}


def test_geometry():
    sq = geometry.convex_hull(np.array([[0, 0], [1, 0], [1, 1], [0, 1], [0.5, 0.5]]))
    assert len(sq) == 4
    assert geometry.inside(sq, np.array([0.5, 0.2]))
    assert not geometry.inside(sq, np.array([1.5, 0.2]))
    assert np.allclose(geometry.project(sq, np.array([1.5, 0.2])), [1.0, 0.2])
    rect = geometry.sole_rectangle(np.array([1.0, 0.0]), np.pi / 2, np.array([0.01, 0.0]), np.array([0.2, 0.1]))
    assert np.allclose(rect.min(axis=0), [0.95, -0.09]) and np.allclose(rect.max(axis=0), [1.05, 0.11])
