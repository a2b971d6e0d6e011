//! Checks of the generator's inputs, shared by the pattern generator, the scenario runner and the
//! controller node: a refused input comes back as an [`InputError`] and the previous one stays in
//! force.

use crate::geometry::Pose2;
use crate::obstacles::{Obstacle, MAX_RADIUS};
use crate::settings::LimitSettings;
use thiserror::Error;

/// A command or obstacle set that was refused; the previous one stays in force.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum InputError {
    #[error("command component `{axis}` is not finite ({value})")]
    NonFinite { axis: &'static str, value: f64 },
    #[error("command component `{axis}` = {value} is more than twice the limit {limit}")]
    OutOfRange { axis: &'static str, value: f64, limit: f64 },
    #[error("obstacle {index} is malformed: {reason}")]
    BadObstacle { index: usize, reason: String },
    #[error(
        "obstacle {index} covers the current support foot (distance {distance:.3} m < keep-out radius {keep_out:.3} m)"
    )]
    ObstacleOnSupportFoot { index: usize, distance: f64, keep_out: f64 },
    #[error("{count} obstacles given, the QP has rows for at most {max}")]
    TooManyObstacles { count: usize, max: usize },
    #[error("CoM state component `{component}` is not finite ({value})")]
    NonFiniteComState { component: &'static str, value: f64 },
    #[error("a new stance is taken only while standing (mode {mode})")]
    NotStanding { mode: &'static str },
    #[error("the new stance is not finite")]
    NonFiniteStance,
}

/// Commands up to this many times a limit are saturated to it; beyond, they are refused as a
/// fault (a unit error, garbage), not a request to walk at full speed.
pub const SATURATION_BAND: f64 = 2.0;

/// A robot-frame command `[vx, vy, wz]`, finite and within [`SATURATION_BAND`] times `limits`,
/// saturated to `limits`; with whether it was saturated.
pub fn check_command(cmd: [f64; 3], limits: &LimitSettings) -> Result<([f64; 3], bool), InputError> {
    let names = ["vx", "vy", "wz"];
    let max = [limits.vx_max, limits.vy_max, limits.wz_max];
    let mut out = cmd;
    for k in 0..3 {
        if !cmd[k].is_finite() {
            return Err(InputError::NonFinite { axis: names[k], value: cmd[k] });
        }
        if cmd[k].abs() > SATURATION_BAND * max[k] {
            return Err(InputError::OutOfRange { axis: names[k], value: cmd[k], limit: max[k] });
        }
        out[k] = cmd[k].clamp(-max[k], max[k]);
    }
    Ok((out, out != cmd))
}

/// An obstacle set: at most `max`, each finite with a radius in `(0, MAX_RADIUS]`, none whose
/// keep-out circle (`radius + margin`) covers the support foot.
pub fn check_obstacles(obstacles: &[Obstacle], max: usize, support: Pose2, margin: f64) -> Result<(), InputError> {
    if obstacles.len() > max {
        return Err(InputError::TooManyObstacles { count: obstacles.len(), max });
    }
    for (index, o) in obstacles.iter().enumerate() {
        if !(o.x.is_finite() && o.y.is_finite() && o.radius.is_finite()) {
            return Err(InputError::BadObstacle { index, reason: "non-finite value".into() });
        }
        if o.radius <= 0.0 || o.radius > MAX_RADIUS {
            return Err(InputError::BadObstacle {
                index,
                reason: format!("radius {} outside (0, {MAX_RADIUS}] m", o.radius),
            });
        }
        let distance = ((support.x - o.x).powi(2) + (support.y - o.y).powi(2)).sqrt();
        let keep_out = o.radius + margin;
        if distance < keep_out {
            return Err(InputError::ObstacleOnSupportFoot { index, distance, keep_out });
        }
    }
    Ok(())
}
