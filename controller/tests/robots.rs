//! The robots a configuration can name (`[robot] name`): the embedded Talos URDF is
//! example-robot-data's, each robot's nominal posture has the configured CoM height and feet
//! distance within its joint limits, and `config/talos.toml` walks with the dynamic filter.

use crate::common;

use common::*;
use footfall::experiments::{run_filtered, Summary};
use footfall::filter::online::OnlineFilter;
use footfall::filter::FilterSettings;
use footfall::multibody::kinematics::{center_of_mass, forward_kinematics, frame_placement, Data};
use footfall::multibody::{hrp2, talos, Robot, RobotError};
use footfall::settings::WpgSettings;

fn talos_settings() -> WpgSettings {
    WpgSettings::from_toml_str(&std::fs::read_to_string(repo().join("config/talos.toml")).unwrap()).unwrap()
}

#[test]
fn the_embedded_talos_is_example_robot_datas() {
    assert_eq!(talos::URDF, talos_urdf(), "controller/robots/talos_reduced.urdf differs from the installed wheel's");
    let m = talos::model();
    assert!((m.total_mass - 90.272192).abs() < 1e-6, "mass {}", m.total_mass);
    assert!(talos::half_sitting(&m).is_ok());
}

#[test]
fn nominal_postures_have_the_configured_com_and_feet() {
    let hrp2_settings = settings();
    for s in [hrp2_settings.robot.clone(), talos_settings().robot] {
        let r = Robot::from_settings(&s).unwrap();
        let mut d = Data::new(&r.model);
        forward_kinematics(&r.model, &mut d, &r.posture);
        let c = center_of_mass(&r.model, &mut d);
        let l = frame_placement(&r.model, &d, r.model.frame_index(&r.legs.left_foot).unwrap()).p;
        let rf = frame_placement(&r.model, &d, r.model.frame_index(&r.legs.right_foot).unwrap()).p;
        println!("{}: CoM {:.4} m above the soles, feet {:.4} m apart", s.name, c.z - l.z, l.y - rf.y);
        assert!((c.z - l.z - s.com_height).abs() < 1e-8, "{}: CoM height {}", s.name, c.z - l.z);
        assert!((l.y - rf.y - s.feet_distance).abs() < 1e-8, "{}: feet {}", s.name, l.y - rf.y);
        assert!(c.x.hypot(c.y) < 1e-8 && l.z.abs() < 1e-8 && rf.z.abs() < 1e-8);
        within_limits(&r.model, &r.posture).unwrap();
    }
    let hrp2 = Robot::from_settings(&hrp2_settings.robot).unwrap();
    assert_eq!(hrp2.posture, hrp2::nominal_posture(&hrp2.model).unwrap());
}

#[test]
fn an_unknown_robot_or_an_unreachable_posture_is_an_error() {
    let mut s = talos_settings().robot;
    s.name = "atlas".into();
    assert_eq!(Robot::from_settings(&s).unwrap_err(), RobotError::Unknown("atlas".into()));
    let mut s = talos_settings().robot;
    s.com_height = 1.3; // above the stretched legs
    let e = Robot::from_settings(&s).unwrap_err();
    assert!(matches!(e, RobotError::Posture { .. }), "{e}");
    assert!(e.to_string().contains("1.3 m"), "{e}");
}

/// Talos walks forward with the online filter: every sample's IK converges and the filter cuts
/// the multi-body ZMP error (its physics: `sim/tests/test_talos.py`).
#[test]
fn talos_walks_forward_with_the_dynamic_filter() {
    let mut s = talos_settings();
    s.timing.replan_period = s.timing.sample_period;
    let r = Robot::from_settings(&s.robot).unwrap();
    let base = FilterSettings { legs: r.legs, initial_posture: Some(r.posture), ..FilterSettings::default() };
    let mut online = OnlineFilter::new(r.model, &s, base).unwrap();
    let sc = scenario("forward");
    let (rec, f) = run_filtered(&s, &sc, &mut online, |_, _| {}).unwrap();
    let sum = Summary::of(&s, &sc, &rec);
    assert!(sum.fell_at.is_none() && sum.max_cop_violation <= 1e-9 && sum.steps >= 12, "{sum:?}");
    assert_eq!(f.ik_failures, 0, "{:?}", f.first_ik_failure);
    assert!(f.joint_names.iter().any(|n| n == "leg_left_4_joint"));
    println!("talos forward: ZMP error RMS {:.1} -> {:.1} mm", f.error_before.rms * 1e3, f.error_after.rms * 1e3);
    assert!(f.error_after.rms < 0.5 * f.error_before.rms, "{:?} -> {:?}", f.error_before, f.error_after);
}
