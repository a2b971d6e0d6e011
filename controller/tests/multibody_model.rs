//! The shipped HRP-2-like model: structure, physically consistent inertias, nominal posture.

use footfall::multibody::kinematics::{center_of_mass, forward_kinematics, frame_placement};
use footfall::multibody::spatial::log3;
use footfall::multibody::{hrp2, Data, Model};
use nalgebra::{Matrix3, SymmetricEigen};

#[test]
fn shipped_model_structure() {
    let m = hrp2::model();
    assert_eq!(m.n_joints(), 28, "6 + 6 legs, 2 chest, 2 head, 6 + 6 arms");
    assert!((m.total_mass - 58.0).abs() < 1.0, "mass {}", m.total_mass);
    assert_eq!(m.bodies[0].link, "WAIST");
    for f in ["l_sole", "r_sole", "l_hand", "r_hand"] {
        assert!(m.frame_index(f).is_some(), "{f}");
    }
}

/// Every URDF link inertia: positive mass, positive definite about its CoM, and each principal
/// moment at most the sum of the other two (triangle inequality). Checked on the raw URDF
/// values, so a typo in one link cannot hide in a merged body.
#[test]
fn shipped_inertias_are_physical() {
    let robot = urdf_rs::read_from_string(hrp2::URDF).unwrap();
    let mut checked = 0;
    for link in &robot.links {
        let i = &link.inertial;
        if i.mass.value == 0.0 {
            assert!(link.name.ends_with("_sole") || link.name.ends_with("_hand"), "{} has no mass", link.name);
            continue;
        }
        assert!(i.mass.value > 0.0);
        let t = &i.inertia;
        let m = Matrix3::new(t.ixx, t.ixy, t.ixz, t.ixy, t.iyy, t.iyz, t.ixz, t.iyz, t.izz);
        let e = SymmetricEigen::new(m).eigenvalues;
        assert!(e.min() > 0.0, "{}: not positive definite {e:?}", link.name);
        for k in 0..3 {
            let others = e.sum() - e[k];
            assert!(e[k] <= others * (1.0 + 1e-12), "{}: triangle inequality fails {e:?}", link.name);
        }
        checked += 1;
    }
    assert_eq!(checked, 29, "5 trunk and head links, 12 leg links, 12 arm links");
}

/// The merged body inertias are also positive definite (merging is a sum of such).
#[test]
fn merged_body_inertias_are_positive_definite() {
    let m: Model = hrp2::model();
    for b in &m.bodies {
        let e = SymmetricEigen::new(b.inertia.i_c).eigenvalues;
        assert!(b.inertia.m > 0.0 && e.min() > 0.0, "{}: {e:?}", b.link);
    }
}

#[test]
fn nominal_posture_has_com_at_0_814_and_feet_0_2_apart() {
    let m = hrp2::model();
    let q = hrp2::nominal_posture(&m).expect("nominal posture");
    let mut d = Data::new(&m);
    forward_kinematics(&m, &mut d, &q);
    let c = center_of_mass(&m, &mut d);
    assert!((c.z - hrp2::COM_HEIGHT).abs() < 1e-9, "CoM z {}", c.z);
    assert!(c.x.abs() < 1e-9 && c.y.abs() < 1e-9, "CoM {c:?}");
    let l = frame_placement(&m, &d, m.frame_index("l_sole").unwrap());
    let r = frame_placement(&m, &d, m.frame_index("r_sole").unwrap());
    assert!(((l.p - r.p).norm() - hrp2::FEET_DISTANCE).abs() < 1e-9);
    assert!(l.p.z.abs() < 1e-9 && r.p.z.abs() < 1e-9);
    assert!(log3(&l.r).norm() < 1e-9 && log3(&r.r).norm() < 1e-9, "feet flat");
    let knee = q[7 + m.joint_index("LLEG_JOINT3").unwrap()];
    println!("nominal posture: waist height {:.4} m, knee {:.3} rad, q = {:?}", q[2], knee, q.as_slice());
    assert!(knee > 0.5 && knee < 1.2, "knees bent: {knee}");
}

mod spatial_properties {
    use footfall::multibody::spatial::{log3, matrix_to_quat, quat_to_matrix, rot_axis};
    use nalgebra::Vector3;
    use proptest::prelude::*;

    fn axis() -> impl Strategy<Value = Vector3<f64>> {
        (-1.0f64..1.0, -1.0f64..1.0, -1.0f64..1.0)
            .prop_filter("non-zero", |(x, y, z)| x * x + y * y + z * z > 1e-2)
            .prop_map(|(x, y, z)| Vector3::new(x, y, z).normalize())
    }

    proptest! {
        /// `log3(exp(theta u)) = theta u` up to and including angles next to pi.
        #[test]
        fn log3_inverts_rodrigues(u in axis(), theta in 0.0f64..(std::f64::consts::PI - 1e-9)) {
            let w = log3(&rot_axis(&u, theta));
            prop_assert!((w - u * theta).amax() < 1e-9, "{w:?} vs {:?}", u * theta);
        }

        #[test]
        fn quaternion_round_trip(u in axis(), theta in -3.1f64..3.1) {
            let r = rot_axis(&u, theta);
            let q = matrix_to_quat(&r);
            prop_assert!(q[3] >= 0.0);
            prop_assert!(((q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]) - 1.0).abs() < 1e-12);
            prop_assert!((quat_to_matrix(q[0], q[1], q[2], q[3]) - r).amax() < 1e-12);
        }
    }
}
