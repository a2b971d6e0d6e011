//! The shipped HRP-2-like model (`config/robots/hrp2.urdf`, documented in
//! `config/robots/README.md`) and its nominal walking posture.

use nalgebra::DVector;

pub use super::ik::NominalPostureError;
use super::ik::{standing_posture, LegConfig};
use super::model::Model;

/// URDF text of the shipped model, embedded at build time.
pub const URDF: &str = include_str!("../../robots/hrp2.urdf");

/// CoM height of the nominal walking posture (`docs/formulation.md`, section 7), m.
pub const COM_HEIGHT: f64 = 0.814;

/// Lateral distance between the feet centres in the nominal posture, m.
pub const FEET_DISTANCE: f64 = 0.2;

/// HRP-2 half-sitting joint angles (degrees), the IK's starting guess and the upper-body posture:
/// legs (hip pitch, knee, ankle pitch) -26, 50, -24; shoulders pitched 15, elbows -30, arms rolled
/// 10 away from the body.
const HALF_SITTING_DEG: [(&str, f64); 12] = [
    ("LLEG_JOINT2", -26.0),
    ("LLEG_JOINT3", 50.0),
    ("LLEG_JOINT4", -24.0),
    ("RLEG_JOINT2", -26.0),
    ("RLEG_JOINT3", 50.0),
    ("RLEG_JOINT4", -24.0),
    ("LARM_JOINT0", 15.0),
    ("LARM_JOINT1", 10.0),
    ("LARM_JOINT3", -30.0),
    ("RARM_JOINT0", 15.0),
    ("RARM_JOINT1", -10.0),
    ("RARM_JOINT3", -30.0),
];

/// Height of the waist above the soles in the half-sitting guess, m.
const HALF_SITTING_WAIST_HEIGHT: f64 = 0.6487;

/// Parses the shipped model.
pub fn model() -> Model {
    Model::from_urdf_str(URDF).expect("the shipped hrp2.urdf parses (tested)")
}

/// Half-sitting configuration: the IK's starting guess, with the upper-body posture that walking
/// keeps. Panics if `model` is not the shipped model (see [`try_half_sitting`]).
pub fn half_sitting(model: &Model) -> DVector<f64> {
    try_half_sitting(model).expect("the shipped model has the half-sitting joints")
}

/// [`half_sitting`], or the name of the first joint `model` lacks.
pub fn try_half_sitting(model: &Model) -> Result<DVector<f64>, NominalPostureError> {
    let mut q = model.neutral();
    q[2] = HALF_SITTING_WAIST_HEIGHT;
    for (name, deg) in HALF_SITTING_DEG {
        let k = model.joint_index(name).ok_or_else(|| NominalPostureError::NotShippedModel(name.into()))?;
        q[7 + k] = deg.to_radians();
    }
    Ok(q)
}

/// Nominal walking posture `q_nominal`: the walking IK's solution from [`half_sitting`]
/// (knees bent, CoM at 0.814 m, feet 0.2 m apart).
pub fn nominal_posture(model: &Model) -> Result<DVector<f64>, NominalPostureError> {
    standing_posture(model, &LegConfig::hrp2(), try_half_sitting(model)?, COM_HEIGHT, FEET_DISTANCE)
}
