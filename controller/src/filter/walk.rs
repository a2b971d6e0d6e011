//! A standalone straight-walk reference for testing the multi-body model and the dynamic filter
//! without the NMPC: fixed footsteps, ZMP in the support foot (linear transfer in double
//! support), CoM from Kajita's preview controller, swing feet by 5th-order polynomials.

use super::dynamic::ReferenceSample;
use super::error::FilterError;
use super::preview::{PreviewController, PreviewState, PreviewTail};

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WalkParams {
    pub period: f64,
    pub com_height: f64,
    pub gravity: f64,
    /// Number of steps; the last one brings the feet side by side.
    pub steps: usize,
    /// Step length (one foot's advance is twice this in the middle of the walk), m.
    pub step_length: f64,
    pub step_duration: f64,
    pub double_support: f64,
    pub feet_distance: f64,
    pub swing_height: f64,
    /// Standing still before the first and after the last step, s.
    pub stand_before: f64,
    pub stand_after: f64,
    /// Preview length of the generating controller, s.
    pub preview: f64,
}

impl Default for WalkParams {
    /// Four straight steps at 0.2 m/s (0.16 m per 0.8 s step), HRP-2 constants.
    fn default() -> Self {
        WalkParams {
            period: 0.005,
            com_height: crate::multibody::hrp2::COM_HEIGHT,
            gravity: crate::multibody::model::GRAVITY,
            steps: 4,
            step_length: 0.16,
            step_duration: 0.8,
            double_support: 0.1,
            feet_distance: crate::multibody::hrp2::FEET_DISTANCE,
            swing_height: 0.05,
            stand_before: 2.0,
            stand_after: 1.5,
            preview: 1.6,
        }
    }
}

/// `10 s^3 - 15 s^4 + 6 s^5`: 0 to 1 with zero velocity and acceleration at both ends.
fn quintic(s: f64) -> f64 {
    let s = s.clamp(0.0, 1.0);
    s * s * s * (10.0 + s * (-15.0 + 6.0 * s))
}

/// Straight walk along +x starting with the left foot; samples at `t = k T` from 0.
pub fn straight_walk(p: &WalkParams) -> Result<Vec<ReferenceSample>, FilterError> {
    let half = p.feet_distance / 2.0;
    // Foot x positions after each step: the swing foot lands one stride (2 L) ahead of where it
    // was, except the first step (L) and the last (beside the other foot).
    let mut feet = [0.0f64, 0.0f64]; // [left, right]
    let mut plan = Vec::with_capacity(p.steps);
    for i in 0..p.steps {
        let swing = i % 2;
        let from = feet[swing];
        let to = if i == 0 {
            p.step_length
        } else if i + 1 == p.steps {
            feet[1 - swing]
        } else {
            feet[1 - swing] + p.step_length
        };
        plan.push((swing, from, to));
        feet[swing] = to;
    }
    let single = p.step_duration - p.double_support;
    let total = p.stand_before + p.steps as f64 * p.step_duration + p.stand_after;
    let n = (total / p.period).round() as usize + 1;
    let mut samples = Vec::with_capacity(n);
    let mut zmp = [Vec::with_capacity(n), Vec::with_capacity(n)];
    for k in 0..n {
        let t = k as f64 * p.period;
        let mut pos = [0.0f64, 0.0f64];
        let z;
        let mut lift = [0.0f64; 2];
        let te = t - p.stand_before;
        let ds_in = 0.4;
        if te < 0.0 {
            // Transfer the ZMP from the feet midpoint to the first support foot (right).
            let s = ((te + ds_in) / ds_in).clamp(0.0, 1.0);
            z = [0.0, -half * s];
        } else {
            let i = ((te / p.step_duration).floor() as usize).min(p.steps);
            for &(swing, _, to) in plan.iter().take(i) {
                pos[swing] = to;
            }
            if i < p.steps {
                let (swing, from, to) = plan[i];
                let support = 1 - swing;
                let ts = te - i as f64 * p.step_duration;
                let sup = [pos[support], if support == 0 { half } else { -half }];
                if ts < single {
                    let s = ts / single;
                    pos[swing] = from + (to - from) * quintic(s);
                    lift[swing] = p.swing_height * if s <= 0.5 { quintic(2.0 * s) } else { quintic(2.0 - 2.0 * s) };
                    z = sup;
                } else {
                    pos[swing] = to;
                    let s = (ts - single) / p.double_support;
                    let next = if i + 1 == p.steps { [to, 0.0] } else { [to, if swing == 0 { half } else { -half }] };
                    z = [sup[0] + (next[0] - sup[0]) * s, sup[1] + (next[1] - sup[1]) * s];
                }
            } else {
                z = [pos[0], 0.0];
            }
        }
        zmp[0].push(z[0]);
        zmp[1].push(z[1]);
        samples.push(ReferenceSample {
            t,
            com: [0.0, 0.0, p.com_height],
            com_vel: [0.0; 3],
            com_acc: [0.0; 3],
            zmp: z,
            left_foot: [pos[0], half, lift[0], 0.0],
            right_foot: [pos[1], -half, lift[1], 0.0],
        });
    }
    let preview = (p.preview / p.period).round() as usize;
    let pc = PreviewController::new(p.period, p.com_height, p.gravity, preview, 1.0, 1e-6)?;
    let mut state = vec![PreviewState::default(); n];
    for (axis, z) in zmp.iter().enumerate() {
        pc.track(z, PreviewState::default(), PreviewTail::HoldLast, &mut state);
        for (s, PreviewState { x, .. }) in samples.iter_mut().zip(&state) {
            s.com[axis] = x[0];
            s.com_vel[axis] = x[1];
            s.com_acc[axis] = x[2];
        }
    }
    Ok(samples)
}
