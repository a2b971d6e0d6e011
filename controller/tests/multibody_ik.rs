//! Whole-body IK on walking references: CoM and feet reached to 1e-6 m / 1e-6 rad with joint
//! limits respected, or an explicit failure status. Shipped model and Talos (located in the
//! Python environment at test time, `$FOOTFALL_PYTHON`, default `<repo>/.venv/bin/python`).

use crate::common;

use common::{achieved, talos_standing, talos_urdf, within_limits};

use footfall::filter::walk::{straight_walk, WalkParams};
use footfall::filter::ReferenceSample;
use footfall::multibody::ik::IkError;
use footfall::multibody::{hrp2, IkSettings, IkStatus, IkTarget, LegConfig, Model, WholeBodyIk};
use nalgebra::DVector;

const TOL: f64 = 1e-6;

/// Solves every sample warm-started from the previous one and checks the achieved tasks.
fn track(label: &str, model: &Model, legs: &LegConfig, q0: DVector<f64>, walk: &[ReferenceSample]) {
    let mut ik = WholeBodyIk::new(model, legs, IkSettings::default()).unwrap();
    let mut q = q0;
    let (mut worst_com, mut worst_pos, mut worst_rot, mut worst_waist) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
    let (mut iters, mut max_iters) = (0usize, 0usize);
    for (k, s) in walk.iter().enumerate() {
        let target = IkTarget::new(s.com, s.left_foot, s.right_foot);
        let status = ik.solve(model, &target, &mut q);
        let IkStatus::Converged { iterations, .. } = status else {
            panic!("{label}: sample {k} (t = {:.3}): {status:?}", s.t);
        };
        iters += iterations;
        max_iters = max_iters.max(iterations);
        within_limits(model, &q).unwrap_or_else(|e| panic!("{label}: sample {k}: {e}"));
        let a = achieved(model, legs, &target, &q);
        worst_com = worst_com.max(a.com);
        worst_pos = worst_pos.max(a.feet_pos);
        worst_rot = worst_rot.max(a.feet_rot);
        worst_waist = worst_waist.max(a.waist);
    }
    println!(
        "{label}: {} samples, max error CoM {worst_com:.2e} m, feet {worst_pos:.2e} m / {worst_rot:.2e} rad, \
         waist {worst_waist:.2e} rad; Newton iterations mean {:.2}, max {max_iters}",
        walk.len(),
        iters as f64 / walk.len() as f64
    );
    assert!(worst_com < TOL && worst_pos < TOL, "{label}: position error");
    assert!(worst_rot < TOL && worst_waist < TOL, "{label}: orientation error");
}

#[test]
fn hrp2_tracks_straight_walk() {
    let model = hrp2::model();
    let walk = straight_walk(&WalkParams::default()).unwrap();
    track("hrp2 straight walk", &model, &LegConfig::hrp2(), hrp2::half_sitting(&model), &walk);
}

/// The straight walk rotated by 0.6 rad about z, with the feet yawed in and out along the way.
#[test]
fn hrp2_tracks_rotated_walk_with_yawing_feet() {
    let model = hrp2::model();
    let yaw = 0.6f64;
    let rot = |p: [f64; 2]| [yaw.cos() * p[0] - yaw.sin() * p[1], yaw.sin() * p[0] + yaw.cos() * p[1]];
    let walk: Vec<ReferenceSample> = straight_walk(&WalkParams::default())
        .unwrap()
        .into_iter()
        .map(|mut s| {
            let c = rot([s.com[0], s.com[1]]);
            s.com[0] = c[0];
            s.com[1] = c[1];
            let wobble = 0.15 * (2.0 * s.t).sin();
            for (f, w) in [(&mut s.left_foot, wobble), (&mut s.right_foot, -0.5 * wobble)] {
                let p = rot([f[0], f[1]]);
                *f = [p[0], p[1], f[2], yaw + w];
            }
            s
        })
        .collect();
    let mut q = hrp2::half_sitting(&model);
    q.as_mut_slice()[3..7].copy_from_slice(&[0.0, 0.0, (yaw / 2.0).sin(), (yaw / 2.0).cos()]);
    track("hrp2 rotated walk", &model, &LegConfig::hrp2(), q, &walk);
}

#[test]
fn talos_tracks_straight_walk() {
    let model = Model::from_urdf_str(&talos_urdf()).unwrap();
    let legs = LegConfig::talos();
    let (q, com_height, feet_distance) = talos_standing(&model, &legs);
    let params = WalkParams { com_height, feet_distance, ..WalkParams::default() };
    println!("talos half-sitting: CoM height {:.4} m, feet distance {:.4} m", params.com_height, params.feet_distance);
    let walk = straight_walk(&params).unwrap();
    track("talos straight walk", &model, &legs, q, &walk);
}

#[test]
fn out_of_range_hip_yaw_reports_joint_limit() {
    let model = hrp2::model();
    let mut ik = WholeBodyIk::new(&model, &LegConfig::hrp2(), IkSettings::default()).unwrap();
    let mut q = hrp2::nominal_posture(&model).unwrap();
    let target = IkTarget::new([0.0, 0.0, 0.8], [0.0, 0.1, 0.0, 1.5], [0.0, -0.1, 0.0, -1.5]);
    let status = ik.solve(&model, &target, &mut q);
    match &status {
        IkStatus::JointLimit { residual, .. } => {
            let joint = status.joint_name(&model).unwrap();
            assert!(joint == "LLEG_JOINT0" || joint == "RLEG_JOINT0", "{joint}");
            assert!(*residual > 0.1);
        }
        other => panic!("expected a joint-limit failure, got {other:?}"),
    }
    within_limits(&model, &q).unwrap();
}

#[test]
fn unreachable_com_is_not_reported_converged() {
    let model = hrp2::model();
    let mut ik = WholeBodyIk::new(&model, &LegConfig::hrp2(), IkSettings::default()).unwrap();
    let mut q = hrp2::nominal_posture(&model).unwrap();
    let target = IkTarget::new([0.0, 0.0, 1.2], [0.0, 0.1, 0.0, 0.0], [0.0, -0.1, 0.0, 0.0]);
    let status = ik.solve(&model, &target, &mut q);
    assert!(!status.is_converged(), "{status:?}");
    assert!(status.residual() > 0.1);
    within_limits(&model, &q).unwrap();
}

#[test]
fn leg_detection_errors() {
    let model = hrp2::model();
    let bad = LegConfig { left_foot: "nope".into(), right_foot: "r_sole".into() };
    assert_eq!(
        WholeBodyIk::new(&model, &bad, IkSettings::default()).unwrap_err(),
        IkError::UnknownFrame("nope".into())
    );
    let arm = LegConfig { left_foot: "l_hand".into(), right_foot: "r_sole".into() };
    assert_eq!(
        WholeBodyIk::new(&model, &arm, IkSettings::default()).unwrap_err(),
        IkError::LegChain { foot: "l_hand".into(), joints: 8 }
    );
}
