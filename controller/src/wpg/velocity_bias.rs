//! Offset-free velocity tracking (`gains.velocity_integral`, not in the paper): the robot-frame
//! error of the mean CoM velocity over the last gait cycle is integrated into a bias on the
//! linear command (`docs/departures.md`, "Offset-free velocity tracking").

use crate::geometry::rotate_to_local;

/// Velocity errors (relative to the command, + 5 mm/s) beyond which the bias integrates less, and
/// not at all beyond twice as much: the steady deficit it corrects is about 10 %; larger errors
/// are transients (a push, an obstacle in the way) that an integrator would turn into an
/// oscillation.
const INTEGRATION_BAND: f64 = 0.12;
/// Yaw rate command (rad/s) above which the velocity bias is not integrated.
const MAX_INTEGRATED_YAW_RATE: f64 = 0.05;

/// The bias and the command it belongs to.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct VelocityBias {
    pub bias: [f64; 2],
    command: [f64; 3],
}

impl VelocityBias {
    /// One update for `command` with integral gain `ki` (1/s) over a period `period`, from the CoM
    /// and heading history `history` (oldest first, `[x, y, heading]`, one per period). `active`
    /// says whether this iteration may integrate (walking on fresh QP solutions); reset when the
    /// command changes. Only with a linear command and little turning (the sway cancels over a
    /// cycle only if its direction does not turn), and only when the error is small (anti-windup).
    pub fn update(&mut self, command: [f64; 3], ki: f64, period: f64, history: &[[f64; 3]], active: bool) {
        if command != self.command {
            self.bias = [0.0; 2];
            self.command = command;
        }
        let [vx, vy, wz] = command;
        let speed = vx.hypot(vy);
        let turning = wz.abs() > MAX_INTEGRATED_YAW_RATE;
        if ki == 0.0 || !active || speed < 1e-3 || turning {
            return;
        }
        let (first, last) = (history[0], history[history.len() - 1]);
        let span = (history.len() - 1) as f64 * period;
        let heading = first[2] + (last[2] - first[2]) / 2.0;
        let measured = rotate_to_local(heading, [(last[0] - first[0]) / span, (last[1] - first[1]) / span]);
        let e = [vx - measured[0], vy - measured[1]];
        // Full gain within the band, fading to none at twice the band (continuous, so that two
        // runs that differ by rounding do not take different branches).
        let band = INTEGRATION_BAND * speed + 0.005;
        let weight = (2.0 - e[0].hypot(e[1]) / band).clamp(0.0, 1.0);
        let gain = ki * weight * period;
        let b = [self.bias[0] + gain * e[0], self.bias[1] + gain * e[1]];
        let (norm, bound) = (b[0].hypot(b[1]), 0.2 * speed + 0.01);
        let scale = if norm > bound { bound / norm } else { 1.0 };
        self.bias = [b[0] * scale, b[1] * scale];
    }
}
