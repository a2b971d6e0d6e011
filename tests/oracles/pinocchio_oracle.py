"""Pinocchio oracle for Footfall's multi-body model (controller/tests/multibody_oracle.rs).

For a URDF on a free-flyer base and a seed, draws random (q, v, a) and writes Pinocchio's centre
of mass, frame placements, frame and CoM Jacobians, RNEA torques (the first six are the base
wrench) and the multi-body ZMP on z = 0 to a JSON file.

Conventions (Pinocchio's): q = [p, quaternion (x, y, z, w), joints], v and a = [linear, angular]
of the base in the base frame, then joint rates. Jacobians: LOCAL_WORLD_ALIGNED.

Usage:
  pinocchio_oracle.py --urdf PATH | --robot talos  --seed N --samples N --frames F1,F2 --jacobian-frames F1,F2 --out FILE
"""

import argparse
import json
import os
import sysconfig

import numpy as np
import pinocchio as pin


def talos_urdf():
    """talos_reduced.urdf as shipped by the example-robot-data wheel (a cmeel package)."""
    base = os.path.join(sysconfig.get_paths()["purelib"], "cmeel.prefix", "share", "example-robot-data", "robots")
    path = os.path.join(base, "talos_data", "robots", "talos_reduced.urdf")
    if not os.path.isfile(path):
        raise SystemExit(f"Talos URDF not found at {path}: is example-robot-data installed?")
    return path


def zmp_from_base_wrench(data, tau):
    """ZMP on z = 0 from the base wrench of RNEA: p_x = -n_y / f_z, p_y = n_x / f_z (world)."""
    omb = data.oMi[1]
    f = omb.rotation @ tau[:3]
    n = omb.rotation @ tau[3:6] + np.cross(omb.translation, f)
    return np.array([-n[1] / f[2], n[0] / f[2]])


def zmp_from_centroidal(model, data, q, v, a):
    """Same ZMP from the centroidal momentum derivative: f = m (c'' - g), n_O = c x f + L'."""
    pin.computeCentroidalMomentumTimeVariation(model, data, q, v, a)
    mass = sum(i.mass for i in model.inertias)
    f = data.dhg.linear - mass * model.gravity.linear
    n = np.cross(data.com[0], f) + data.dhg.angular
    return np.array([-n[1] / f[2], n[0] / f[2]])


def random_configuration(model, rng):
    q = pin.neutral(model)
    q[:3] = rng.uniform(-1.0, 1.0, 3)
    quat = rng.normal(size=4)
    q[3:7] = quat / np.linalg.norm(quat)
    for j in model.joints[2:]:
        lo = model.lowerPositionLimit[j.idx_q]
        hi = model.upperPositionLimit[j.idx_q]
        if j.nq == 1:
            if not (np.isfinite(lo) and np.isfinite(hi)) or hi - lo > 2 * np.pi:
                lo, hi = -np.pi, np.pi
            q[j.idx_q] = rng.uniform(lo, hi)
        else:
            th = rng.uniform(-np.pi, np.pi)
            q[j.idx_q:j.idx_q + 2] = [np.cos(th), np.sin(th)]
    return q


def main():
    ap = argparse.ArgumentParser()
    src = ap.add_mutually_exclusive_group(required=True)
    src.add_argument("--urdf")
    src.add_argument("--robot", choices=["talos"])
    ap.add_argument("--seed", type=int, required=True)
    ap.add_argument("--samples", type=int, default=100)
    ap.add_argument("--frames", required=True, help="comma-separated frame (link) names")
    ap.add_argument("--jacobian-frames", default="", help="comma-separated frames for Jacobians")
    ap.add_argument("--out", required=True)
    args = ap.parse_args()

    path = args.urdf if args.urdf else talos_urdf()
    model = pin.buildModelFromUrdf(path, pin.JointModelFreeFlyer())
    data = model.createData()
    frames = [f for f in args.frames.split(",") if f]
    jac_frames = [f for f in args.jacobian_frames.split(",") if f]
    for f in frames + jac_frames:
        if not model.existFrame(f):
            raise SystemExit(f"frame {f} not in the model")
    rng = np.random.default_rng(args.seed)

    samples = []
    worst_zmp_gap = 0.0
    for _ in range(args.samples):
        q = random_configuration(model, rng)
        v = rng.normal(size=model.nv)
        a = rng.normal(size=model.nv)
        pin.forwardKinematics(model, data, q, v, a)
        pin.updateFramePlacements(model, data)
        com = pin.centerOfMass(model, data, q)
        placements = {}
        for f in frames:
            m = data.oMf[model.getFrameId(f)]
            placements[f] = {"p": m.translation.tolist(), "R": m.rotation.flatten().tolist()}
        pin.computeJointJacobians(model, data, q)
        jacobians = {}
        for f in jac_frames:
            j = pin.getFrameJacobian(model, data, model.getFrameId(f), pin.LOCAL_WORLD_ALIGNED)
            jacobians[f] = j.flatten().tolist()
        jcom = pin.jacobianCenterOfMass(model, data, q)
        tau = pin.rnea(model, data, q, v, a)
        zmp = zmp_from_base_wrench(data, tau)
        zmp_c = zmp_from_centroidal(model, data, q, v, a)
        worst_zmp_gap = max(worst_zmp_gap, float(np.max(np.abs(zmp - zmp_c))))
        samples.append({
            "q": q.tolist(), "v": v.tolist(), "a": a.tolist(),
            "com": com.tolist(), "frames": placements, "jacobians": jacobians,
            "com_jacobian": jcom.flatten().tolist(),
            "tau": tau.tolist(), "base_wrench": tau[:6].tolist(), "zmp": zmp.tolist(),
        })
    if worst_zmp_gap > 1e-9:
        raise SystemExit(f"Pinocchio's two ZMP computations disagree by {worst_zmp_gap}")

    joints = []
    for jid in range(2, model.njoints):
        j = model.joints[jid]
        joints.append({"name": model.names[jid], "idx_q": j.idx_q, "idx_v": j.idx_v, "nq": j.nq, "nv": j.nv})
    out = {
        "urdf_path": os.path.abspath(path), "nq": model.nq, "nv": model.nv,
        "mass": float(sum(i.mass for i in model.inertias)), "gravity": model.gravity.linear.tolist(),
        "joints": joints, "frames": frames, "jacobian_frames": jac_frames,
        "zmp_rnea_vs_centroidal": worst_zmp_gap, "samples": samples,
    }
    with open(args.out, "w") as fh:
        json.dump(out, fh)


if __name__ == "__main__":
    main()
