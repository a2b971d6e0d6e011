//! The 5 ms samples of one NMPC period: the CoM integrated exactly from the period's constant
//! jerk (eq. 1-2), the CoP of the LIPM (eq. 3) and both feet, the swing foot on its quintic
//! towards its target. The pattern generator's output and the plan reference
//! (`filter::plan_reference`) both sample their periods here.

use super::gait::{side_index, GaitState, StepPhase};
use super::swing::{swing_height, Quintic};
use crate::geometry::{Pose2, Side};
use crate::nmpc::lipm::{self, AxisState};
use crate::settings::WpgSettings;

/// Which contact carries the robot at an output sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum SupportLabel {
    Left,
    Right,
    Double,
}

impl SupportLabel {
    pub fn as_str(self) -> &'static str {
        match self {
            SupportLabel::Left => "left",
            SupportLabel::Right => "right",
            SupportLabel::Double => "double",
        }
    }
}

/// One 5 ms output sample.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct OutputSample {
    pub t: f64,
    /// CoM position (z is the constant LIPM height), velocity and acceleration.
    pub com: [f64; 3],
    pub com_vel: [f64; 2],
    pub com_acc: [f64; 2],
    pub cop: [f64; 2],
    /// Feet as `[x, y, z, yaw]` (flat: no roll or pitch).
    pub left: [f64; 4],
    pub right: [f64; 4],
    pub support: Option<SupportLabel>,
}

impl OutputSample {
    pub fn is_finite(&self) -> bool {
        self.com
            .iter()
            .chain(&self.com_vel)
            .chain(&self.com_acc)
            .chain(&self.cop)
            .chain(&self.left)
            .chain(&self.right)
            .all(|v| v.is_finite())
    }
}

/// The state one period of output ends in.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PeriodEnd {
    pub com: [AxisState; 2],
    pub swing: [[f64; 3]; 3],
}

/// Writes the samples of the period that starts in `gait` into `out` (one per control period)
/// under the jerk `jerk` on x and y, with the swing foot heading for `target`. `step` is where
/// the current step is while one foot swings (its first period is double support), `None` while
/// both feet stay on the ground. `forces` is an external force on the
/// CoM (N) per sample (may be empty), integrated into its position and velocity only. `out`
/// should hold one period (`timing.substeps()` samples); a shorter one cuts the period short
/// (the end state is then that of its last sample), a longer one is written in part.
#[allow(clippy::too_many_arguments)]
pub fn sample_period(
    gait: &GaitState,
    step: Option<StepPhase>,
    settings: &WpgSettings,
    h_over_g: f64,
    jerk: [f64; 2],
    target: Pose2,
    forces: &[[f64; 2]],
    out: &mut [OutputSample],
) -> PeriodEnd {
    let tm = &settings.timing;
    let (period, sub) = (tm.sample_period, tm.substeps());
    let dt = period / sub as f64;
    let n = sub.min(out.len());
    if n == 0 {
        return PeriodEnd { com: gait.com, swing: gait.swing };
    }
    let mass = settings.robot.mass;
    let [cx0, cy0] = gait.com;
    // Push: extra CoM acceleration integrated into position and velocity (not the jerk state).
    let (mut px, mut py) = ([0.0f64; 2], [0.0f64; 2]);
    let t_step = step.map_or(tm.step_period(), |s| s.duration);
    let ds_time = period;
    let phase0 = step.map_or(0.0, |s| s.elapsed);
    let swing_foot = step.map(|_| side_index(gait.support.other()));
    let polys = step.map(|_| {
        let tau0 = phase0.max(ds_time);
        let left = (t_step - tau0).max(1e-9);
        let st = &gait.swing;
        (
            Quintic::new(st[0][0], st[0][1], st[0][2], target.x, left),
            Quintic::new(st[1][0], st[1][1], st[1][2], target.y, left),
            Quintic::new(st[2][0], st[2][1], st[2][2], target.yaw, left),
            tau0,
        )
    });
    let mut swing_end = gait.swing;
    for (s, o) in out.iter_mut().enumerate().take(n) {
        let tau = (s + 1) as f64 * dt;
        let f = forces.get(s).copied().unwrap_or([0.0; 2]);
        for (pa, fa) in [(&mut px, f[0]), (&mut py, f[1])] {
            let a = fa / mass;
            pa[0] += pa[1] * dt + 0.5 * a * dt * dt;
            pa[1] += a * dt;
        }
        let mut cx = lipm::integrate(cx0, jerk[0], tau);
        let mut cy = lipm::integrate(cy0, jerk[1], tau);
        cx[0] += px[0];
        cx[1] += px[1];
        cy[0] += py[0];
        cy[1] += py[1];
        o.t = gait.t + tau;
        o.com = [cx[0], cy[0], settings.robot.com_height];
        o.com_vel = [cx[1], cy[1]];
        o.com_acc = [cx[2], cy[2]];
        o.cop = [lipm::cop(cx, h_over_g), lipm::cop(cy, h_over_g)];
        let phase = phase0 + tau;
        let mut feet = gait.feet.map(|f| [f.x, f.y, 0.0, f.yaw]);
        let mut single = false;
        if let (Some(foot), Some((qx, qy, qth, tau0))) = (swing_foot, polys.as_ref()) {
            if phase > ds_time + 1e-12 {
                single = true;
                let sl = phase - tau0;
                let (x, y, th) = (qx.eval(sl), qy.eval(sl), qth.eval(sl));
                let z = swing_height(settings.swing.height, (phase - ds_time) / (t_step - ds_time));
                feet[foot] = [x[0], y[0], z, th[0]];
                if s == n - 1 {
                    swing_end = [x, y, th];
                }
            }
        }
        o.left = feet[0];
        o.right = feet[1];
        o.support = Some(if single {
            match gait.support {
                Side::Left => SupportLabel::Left,
                Side::Right => SupportLabel::Right,
            }
        } else {
            SupportLabel::Double
        });
    }
    let last = out[n - 1];
    let covered = if n == sub { period } else { n as f64 * dt };
    if swing_foot.is_none() || phase0 + covered <= ds_time + 1e-12 {
        // The swing foot has not lifted yet: it starts from rest at its ground pose.
        let other = gait.feet[side_index(gait.support.other())];
        swing_end = [[other.x, 0.0, 0.0], [other.y, 0.0, 0.0], [other.yaw, 0.0, 0.0]];
    }
    PeriodEnd {
        com: [[last.com[0], last.com_vel[0], last.com_acc[0]], [last.com[1], last.com_vel[1], last.com_acc[1]]],
        swing: swing_end,
    }
}
