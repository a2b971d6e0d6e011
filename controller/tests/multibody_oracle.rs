//! Kinematics and dynamics against Pinocchio: CoM, frame placements, frame and CoM Jacobians,
//! RNEA (all generalised forces, the base wrench first) and the multi-body ZMP, on >= 100 random
//! free-flyer states of the shipped model and of Talos. Agreement to 1e-8 relative.
//!
//! Runs `tests/oracles/pinocchio_oracle.py` with `$FOOTFALL_PYTHON` (default
//! `<repo>/.venv/bin/python`); fails if it cannot.

use crate::common;

use common::{python, repo};
use std::process::Command;

use footfall::multibody::kinematics::{
    center_of_mass, com_jacobian, forward_kinematics, frame_jacobian, frame_placement,
};
use footfall::multibody::{rnea, zmp_flat_ground, Data, Model};
use nalgebra::{DMatrix, DVector};
use serde_json::Value;

const TOL: f64 = 1e-8;

fn run_oracle(source: &[&str], seed: u64, frames: &[&str], jac_frames: &[&str]) -> Value {
    let out = std::env::temp_dir().join(format!("footfall-oracle-{}-{seed}.json", std::process::id()));
    let status = Command::new(python())
        .arg(repo().join("tests/oracles/pinocchio_oracle.py"))
        .args(source)
        .args(["--seed", &seed.to_string(), "--samples", "120"])
        .args(["--frames", &frames.join(","), "--jacobian-frames", &jac_frames.join(",")])
        .arg("--out")
        .arg(&out)
        .status()
        .unwrap_or_else(|e| panic!("cannot run the Pinocchio oracle with {:?}: {e}", python()));
    assert!(status.success(), "Pinocchio oracle failed: {status}");
    let text = std::fs::read_to_string(&out).expect("oracle output");
    std::fs::remove_file(&out).ok();
    serde_json::from_str(&text).expect("oracle JSON")
}

fn floats(v: &Value) -> Vec<f64> {
    v.as_array().expect("array").iter().map(|x| x.as_f64().expect("number")).collect()
}

/// Largest `|x - y| / max(1, |y|_inf)` seen for one quantity.
#[derive(Default)]
struct Worst(f64);

impl Worst {
    fn check(&mut self, got: &[f64], want: &[f64]) {
        assert_eq!(got.len(), want.len());
        let scale = want.iter().fold(1.0f64, |m, x| m.max(x.abs()));
        for (g, w) in got.iter().zip(want) {
            self.0 = self.0.max((g - w).abs() / scale);
        }
    }
}

/// Pinocchio index maps: for each of our joints, its `idx_q` and `idx_v`.
fn index_maps(model: &Model, oracle: &Value) -> (Vec<usize>, Vec<usize>) {
    let joints = oracle["joints"].as_array().unwrap();
    assert_eq!(joints.len(), model.n_joints(), "joint count differs from Pinocchio");
    let mut iq = Vec::new();
    let mut iv = Vec::new();
    for name in model.joint_names() {
        let j = joints.iter().find(|j| j["name"] == name.as_str()).unwrap_or_else(|| panic!("{name} not in Pinocchio"));
        assert_eq!(j["nq"], 1, "{name}: only 1-dof revolute joints are compared");
        iq.push(j["idx_q"].as_u64().unwrap() as usize);
        iv.push(j["idx_v"].as_u64().unwrap() as usize);
    }
    (iq, iv)
}

fn compare(label: &str, source: &[&str], seed: u64, frames: &[&str], jac_frames: &[&str]) {
    let oracle = run_oracle(source, seed, frames, jac_frames);
    let urdf = std::fs::read_to_string(oracle["urdf_path"].as_str().unwrap()).unwrap();
    let model = Model::from_urdf_str(&urdf).expect("model");
    assert_eq!(oracle["gravity"], serde_json::json!([0.0, 0.0, -model.gravity]));
    let mass = oracle["mass"].as_f64().unwrap();
    assert!((model.total_mass - mass).abs() <= TOL * mass, "mass {} vs {mass}", model.total_mass);
    let (iq, iv) = index_maps(&model, &oracle);
    let mut data = Data::new(&model);
    let (nq, nv) = (model.nq(), model.nv());
    let mut jac = DMatrix::zeros(6, nv);
    let mut jcom = DMatrix::zeros(3, nv);
    let [mut w_com, mut w_frame, mut w_jac, mut w_jcom, mut w_tau, mut w_base, mut w_zmp] =
        std::array::from_fn(|_| Worst::default());
    let samples = oracle["samples"].as_array().unwrap();
    assert!(samples.len() >= 100);
    for s in samples {
        let (pq, pv, pa) = (floats(&s["q"]), floats(&s["v"]), floats(&s["a"]));
        let mut q = DVector::zeros(nq);
        let mut v = DVector::zeros(nv);
        let mut a = DVector::zeros(nv);
        for k in 0..7 {
            q[k] = pq[k];
        }
        for k in 0..6 {
            v[k] = pv[k];
            a[k] = pa[k];
        }
        for k in 0..model.n_joints() {
            q[7 + k] = pq[iq[k]];
            v[6 + k] = pv[iv[k]];
            a[6 + k] = pa[iv[k]];
        }
        forward_kinematics(&model, &mut data, &q);
        let c = center_of_mass(&model, &mut data);
        w_com.check(c.as_slice(), &floats(&s["com"]));
        for f in frames {
            let m = frame_placement(&model, &data, model.frame_index(f).unwrap());
            let r: Vec<f64> = (0..9).map(|k| m.r[(k / 3, k % 3)]).collect();
            w_frame.check(m.p.as_slice(), &floats(&s["frames"][*f]["p"]));
            w_frame.check(&r, &floats(&s["frames"][*f]["R"]));
        }
        // Pinocchio's Jacobian columns in our joint order.
        let reorder = |rows: usize, flat: &[f64]| -> Vec<f64> {
            let col = |c: usize| if c < 6 { c } else { iv[c - 6] };
            (0..rows * nv).map(|k| flat[(k / nv) * nv + col(k % nv)]).collect()
        };
        for f in jac_frames {
            frame_jacobian(&model, &data, model.frame_index(f).unwrap(), &mut jac);
            let got: Vec<f64> = (0..6 * nv).map(|k| jac[(k / nv, k % nv)]).collect();
            w_jac.check(&got, &reorder(6, &floats(&s["jacobians"][*f])));
        }
        com_jacobian(&model, &data, &mut jcom);
        let got: Vec<f64> = (0..3 * nv).map(|k| jcom[(k / nv, k % nv)]).collect();
        w_jcom.check(&got, &reorder(3, &floats(&s["com_jacobian"])));
        let wrench = rnea(&model, &mut data, &q, &v, &a);
        let ptau = floats(&s["tau"]);
        let want_tau: Vec<f64> = (0..nv).map(|k| if k < 6 { ptau[k] } else { ptau[iv[k - 6]] }).collect();
        w_tau.check(data.tau.as_slice(), &want_tau);
        let base: Vec<f64> = wrench.f.iter().chain(wrench.n.iter()).copied().collect();
        w_base.check(&base, &floats(&s["base_wrench"]));
        let z = zmp_flat_ground(&model, &mut data, &q, &v, &a);
        w_zmp.check(&z.zmp, &floats(&s["zmp"]));
    }
    println!(
        "{label}: {} samples, max relative error: CoM {:.2e}, frames {:.2e}, frame Jacobians {:.2e}, \
         CoM Jacobian {:.2e}, RNEA tau {:.2e}, base wrench {:.2e}, ZMP {:.2e}",
        samples.len(),
        w_com.0,
        w_frame.0,
        w_jac.0,
        w_jcom.0,
        w_tau.0,
        w_base.0,
        w_zmp.0
    );
    for (name, w) in [
        ("CoM", &w_com),
        ("frames", &w_frame),
        ("frame Jacobians", &w_jac),
        ("CoM Jacobian", &w_jcom),
        ("RNEA", &w_tau),
        ("base wrench", &w_base),
        ("ZMP", &w_zmp),
    ] {
        assert!(w.0 <= TOL, "{label}: {name} differs from Pinocchio by {:.3e} (relative)", w.0);
    }
}

#[test]
fn shipped_model_matches_pinocchio() {
    let urdf = repo().join("config/robots/hrp2.urdf");
    compare(
        "hrp2",
        &["--urdf", urdf.to_str().unwrap()],
        7,
        &["l_sole", "r_sole", "l_hand", "r_hand", "HEAD_LINK1"],
        &["l_sole", "r_sole", "l_hand"],
    );
}

#[test]
fn talos_matches_pinocchio() {
    compare(
        "talos",
        &["--robot", "talos"],
        11,
        &["left_sole_link", "right_sole_link", "gripper_left_base_link", "gripper_right_base_link", "rgbd_link"],
        &["left_sole_link", "right_sole_link", "gripper_right_base_link"],
    );
}
