//! The scenario schema: an initial stance, a timed sequence of velocity commands, obstacles and
//! pushes (TOML, `config/scenarios/`), validated on load.

use crate::obstacles::Obstacle;
use crate::settings::ConfigError;
use serde::{Deserialize, Serialize};

/// Standing pose at the start.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Initial {
    pub x: f64,
    pub y: f64,
    pub yaw: f64,
}

/// From time `t` on, the robot-frame reference velocity `[vx, vy, wz]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TimedCommand {
    pub t: f64,
    pub velocity: [f64; 3],
}

/// An obstacle that appears at time `t` (default 0).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TimedObstacle {
    #[serde(default)]
    pub t: f64,
    pub x: f64,
    pub y: f64,
    pub radius: f64,
}

/// A force on the CoM (N, world frame) from `t` for `duration` seconds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Push {
    pub t: f64,
    pub duration: f64,
    pub force: [f64; 2],
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    pub name: String,
    #[serde(default)]
    pub description: String,
    pub duration: f64,
    #[serde(default)]
    pub initial: Initial,
    #[serde(default)]
    pub command: Vec<TimedCommand>,
    #[serde(default)]
    pub obstacle: Vec<TimedObstacle>,
    #[serde(default)]
    pub push: Vec<Push>,
}

impl Scenario {
    pub fn from_toml_str(text: &str) -> Result<Self, ConfigError> {
        let s: Self = toml::from_str(text).map_err(|e| ConfigError::Parse(e.to_string()))?;
        s.validate()?;
        Ok(s)
    }

    /// Checks the file's shape (values the controller itself must judge, such as an absurd
    /// command, are left to it: the run reports their rejection).
    pub fn validate(&self) -> Result<(), ConfigError> {
        let bad = |key: String, reason: &str| Err(ConfigError::Invalid { key, reason: reason.into() });
        if !(self.duration.is_finite() && self.duration > 0.0 && self.duration <= 3600.0) {
            return bad("duration".into(), "must be in (0, 3600] s");
        }
        if ![self.initial.x, self.initial.y, self.initial.yaw].iter().all(|v| v.is_finite()) {
            return bad("initial".into(), "must be finite");
        }
        for (i, c) in self.command.iter().enumerate() {
            if !(c.t.is_finite() && c.t >= 0.0) {
                return bad(format!("command[{i}].t"), "must be finite and >= 0");
            }
            if i > 0 && c.t < self.command[i - 1].t {
                return bad(format!("command[{i}].t"), "commands must be in time order");
            }
        }
        for (i, p) in self.push.iter().enumerate() {
            if !(p.t.is_finite()
                && p.t >= 0.0
                && p.duration.is_finite()
                && p.duration > 0.0
                && p.force.iter().all(|f| f.is_finite()))
            {
                return bad(format!("push[{i}]"), "needs finite t >= 0, duration > 0 and force");
            }
        }
        for (i, o) in self.obstacle.iter().enumerate() {
            if !(o.t.is_finite() && o.t >= 0.0) {
                return bad(format!("obstacle[{i}].t"), "must be finite and >= 0");
            }
        }
        Ok(())
    }

    /// Obstacles present at time `t`.
    pub fn obstacles_at(&self, t: f64) -> Vec<Obstacle> {
        self.obstacle
            .iter()
            .filter(|o| o.t <= t + 1e-9)
            .map(|o| Obstacle { x: o.x, y: o.y, radius: o.radius })
            .collect()
    }

    /// Command in force at time `t`.
    pub fn command_at(&self, t: f64) -> [f64; 3] {
        self.command.iter().rev().find(|c| c.t <= t + 1e-9).map(|c| c.velocity).unwrap_or([0.0; 3])
    }

    /// Total push force at time `t`.
    pub fn force_at(&self, t: f64) -> [f64; 2] {
        let mut f = [0.0; 2];
        for p in &self.push {
            if t > p.t + 1e-9 && t <= p.t + p.duration + 1e-9 {
                f[0] += p.force[0];
                f[1] += p.force[1];
            }
        }
        f
    }
}
