//! Talos (PAL Robotics), as example-robot-data 6.0.0 ships it (`talos_reduced.urdf`, Apache-2.0,
//! copied to `controller/robots/`; `config/robots/README.md`): the URDF and its half-sitting.

use nalgebra::DVector;

use super::ik::NominalPostureError;
use super::model::Model;

/// URDF text of Talos, embedded at build time.
pub const URDF: &str = include_str!("../../robots/talos_reduced.urdf");

/// Half-sitting of `talos.srdf` (example-robot-data), rad; every other joint zero.
pub const HALF_SITTING: [(&str, f64); 19] = [
    ("arm_left_1_joint", 0.25847),
    ("arm_left_2_joint", 0.173046),
    ("arm_left_3_joint", -0.0002),
    ("arm_left_4_joint", -0.525366),
    ("arm_left_7_joint", 0.1),
    ("arm_right_1_joint", -0.25847),
    ("arm_right_2_joint", -0.173046),
    ("arm_right_3_joint", 0.0002),
    ("arm_right_4_joint", -0.525366),
    ("arm_right_7_joint", 0.1),
    ("leg_left_3_joint", -0.411354),
    ("leg_left_4_joint", 0.859395),
    ("leg_left_5_joint", -0.448041),
    ("leg_left_6_joint", -0.001708),
    ("leg_right_3_joint", -0.411354),
    ("leg_right_4_joint", 0.859395),
    ("leg_right_5_joint", -0.448041),
    ("leg_right_6_joint", -0.001708),
    ("torso_2_joint", 0.006761),
];

/// Height of the base above the soles in half-sitting (`talos.srdf`), m.
const HALF_SITTING_BASE_HEIGHT: f64 = 1.01927;

/// Parses the embedded URDF.
pub fn model() -> Model {
    Model::from_urdf_str(URDF).expect("the shipped talos_reduced.urdf parses (tested)")
}

/// [`HALF_SITTING`] as a configuration, or the name of the first joint `model` lacks.
pub fn half_sitting(model: &Model) -> Result<DVector<f64>, NominalPostureError> {
    let mut q = model.neutral();
    q[2] = HALF_SITTING_BASE_HEIGHT;
    for (name, v) in HALF_SITTING {
        let k = model.joint_index(name).ok_or_else(|| NominalPostureError::NotShippedModel(name.into()))?;
        q[7 + k] = v;
    }
    Ok(q)
}
