//! The multi-body robot a walking configuration names (`[robot] name`): model, sole frames and
//! nominal walking posture, for the dynamic filter and the joint references.

use nalgebra::DVector;
use thiserror::Error;

use super::hrp2;
use super::ik::{standing_posture, LegConfig, NominalPostureError};
use super::model::Model;
use super::talos;
use crate::settings::RobotSettings;

#[derive(Debug, Error, PartialEq)]
pub enum RobotError {
    #[error("no multi-body model for robot `{0}` (known: hrp2, talos)")]
    Unknown(String),
    #[error(
        "robot `{name}`: no nominal posture with the CoM {com_height} m above feet {feet_distance} m apart: {source}"
    )]
    Posture { name: String, com_height: f64, feet_distance: f64, source: NominalPostureError },
}

/// Immutable description of one robot for the multi-body side of the controller.
#[derive(Debug, Clone)]
pub struct Robot {
    pub name: String,
    pub model: Model,
    pub legs: LegConfig,
    /// Nominal walking posture: the CoM at `com_height` above the midpoint of flat feet
    /// `feet_distance` apart, waist level, the upper body as in the robot's half-sitting.
    pub posture: DVector<f64>,
}

impl Robot {
    /// The model `settings.name` names, in the posture `settings` walk in.
    pub fn from_settings(settings: &RobotSettings) -> Result<Robot, RobotError> {
        let (model, legs, start) = match settings.name.as_str() {
            "hrp2" => {
                let m = hrp2::model();
                let q = hrp2::half_sitting(&m);
                (m, LegConfig::hrp2(), q)
            }
            "talos" => {
                let m = talos::model();
                let q = talos::half_sitting(&m).expect("the embedded Talos has its half-sitting joints (tested)");
                (m, LegConfig::talos(), q)
            }
            other => return Err(RobotError::Unknown(other.into())),
        };
        let posture =
            standing_posture(&model, &legs, start, settings.com_height, settings.feet_distance).map_err(|source| {
                RobotError::Posture {
                    name: settings.name.clone(),
                    com_height: settings.com_height,
                    feet_distance: settings.feet_distance,
                    source,
                }
            })?;
        Ok(Robot { name: settings.name.clone(), model, legs, posture })
    }
}
