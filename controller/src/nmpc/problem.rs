//! The immutable description of the NMPC problem (pinocchio's Model): settings, preview
//! matrices, polygons and layouts, allocated once; and [`IterationData`], what one iteration's
//! problem depends on besides the guess `U0`.

use super::layout::{Layout, RowLayout};
use super::lipm::{AxisState, LinearMap, Preview};
use super::schedule::{Schedule, Support};
use crate::geometry::{double_support_quad, ConvexPolygon, Pose2, Side};
use crate::obstacles::Obstacle;
use crate::qp::QpProblem;
use crate::settings::{VelocityTracking, WpgSettings};
use nalgebra::DVector;

/// What the problem depends on at one iteration, besides `U0`: a view of the gait state, the
/// reference and the obstacles, refreshed by the pattern generator before each build.
#[derive(Debug, Clone)]
pub struct IterationData {
    pub schedule: Schedule,
    pub com_x: AxisState,
    pub com_y: AxisState,
    pub support: Pose2,
    pub support_side: Side,
    /// The other foot's pose on the ground (the previous support while it has not lifted).
    pub other: Pose2,
    /// Reference CoM velocity in the world frame at each sample.
    pub velocity_ref: Vec<[f64; 2]>,
    /// Robot-frame command `[vx, vy, wz]`, for the yaw reference and the nominal step.
    pub command: [f64; 3],
    /// CoM positions at `t = (i + 1 - W) T`, `i = 0..W` (the last is now), `W` the velocity window.
    pub past_com: Vec<[f64; 2]>,
    pub obstacles: Vec<Obstacle>,
    /// Step 0 is pinned: it lands where the previous iteration put it (`solver.pin_samples`).
    pub pin_first_step: bool,
    /// Re-planning periods since the last sample boundary (`timing.replan_period`): the first
    /// sample is `T - phase * replan_period` ahead ([`Preview::within_sample`]).
    pub phase: usize,
}

impl IterationData {
    pub fn left_right(&self) -> (Pose2, Pose2) {
        match self.support_side {
            Side::Left => (self.support, self.other),
            Side::Right => (self.other, self.support),
        }
    }

    /// Side of previewed step `j`.
    pub fn step_side(&self, j: usize) -> Side {
        if j.is_multiple_of(2) {
            self.support_side.other()
        } else {
            self.support_side
        }
    }

    /// Support of sample `i` as the reference of J3: a fixed foot's position (the mid-point in
    /// double support); `None` for a previewed step (a decision variable).
    pub fn fixed_reference(&self, s: Support) -> Option<[f64; 2]> {
        match s {
            Support::Current => Some([self.support.x, self.support.y]),
            Support::Previous => Some([self.other.x, self.other.y]),
            Support::Double => Some([(self.support.x + self.other.x) / 2.0, (self.support.y + self.other.y) / 2.0]),
            Support::Step(_) => None,
        }
    }

    /// Standing, stopping and decelerating to a zero command track the instantaneous velocity: a
    /// mean over a window that reaches into the past would pull the CoM back to where it was.
    pub fn tracks_instantaneous_velocity(&self) -> bool {
        self.schedule.all_double() || self.command.iter().all(|v| *v == 0.0)
    }
}

/// The immutable description of the problem: settings, preview matrices, polygons, layouts.
pub struct Problem {
    pub settings: WpgSettings,
    pub preview: Preview,
    pub layout: Layout,
    pub rows: RowLayout,
    pub cop_box: ConvexPolygon,
    /// Half diagonal of the foot: the distance from an obstacle that keeps the sole off it.
    pub foot_radius: f64,
    /// Reachable region for the right foot landing next to a left support, and its mirror.
    reach_left_support: ConvexPolygon,
    reach_right_support: ConvexPolygon,
    /// The velocity J1 tracks at the samples, as a map of the jerks (`velocity.state` on `c^`): the
    /// instantaneous velocity (the paper) or its mean over the velocity window.
    pub tracked_velocity: LinearMap,
    /// The preview and the tracked velocity of a re-plan within a sample, by phase `1..k`
    /// (`k` re-planning periods per sample; empty when the NMPC re-plans once per sample).
    within_sample: Vec<(Preview, LinearMap)>,
}

impl Problem {
    pub fn new(settings: &WpgSettings) -> Self {
        let t = &settings.timing;
        let n = t.horizon;
        let nf = t.previewed_steps();
        let preview = Preview::new(n, t.sample_period, settings.robot.com_height, settings.robot.gravity);
        let layout = Layout { n, nf };
        let reach_left_support =
            ConvexPolygon::from_vertices(&settings.reachability.vertices).expect("validated reachability polygon");
        let reach_right_support = reach_left_support.mirrored();
        let rows = RowLayout::new(n, nf, reach_left_support.edges(), settings.obstacles.max_obstacles);
        let tracked_velocity = match settings.gains.velocity_tracking {
            VelocityTracking::Instantaneous => preview.velocity.clone(),
            VelocityTracking::MeanOverStep => preview.mean_velocity(settings.velocity_window()),
        };
        let cop_box =
            ConvexPolygon::centred_box(settings.support_polygon.half_length, settings.support_polygon.half_width);
        let track = |p: &Preview| match settings.gains.velocity_tracking {
            VelocityTracking::Instantaneous => p.velocity.clone(),
            VelocityTracking::MeanOverStep => p.mean_velocity(settings.velocity_window()),
        };
        let (r, g) = (settings.robot.com_height, settings.robot.gravity);
        let within_sample = (1..t.replans_per_sample())
            .map(|phase| {
                let first = t.sample_period - phase as f64 * t.replan_period;
                let p = Preview::within_sample(n, t.sample_period, first, t.first_jerk_extension, r, g);
                let v = track(&p);
                (p, v)
            })
            .collect();
        Self {
            settings: settings.clone(),
            preview,
            layout,
            rows,
            cop_box,
            foot_radius: 0.5 * settings.robot.foot_length.hypot(settings.robot.foot_width),
            reach_left_support,
            reach_right_support,
            tracked_velocity,
            within_sample,
        }
    }

    /// The preview of an iteration `phase` re-planning periods after a sample boundary.
    pub fn preview_at(&self, phase: usize) -> &Preview {
        if phase == 0 {
            &self.preview
        } else {
            &self.within_sample[phase - 1].0
        }
    }

    /// The velocity J1 tracks, `phase` re-planning periods after a sample boundary.
    pub fn tracked_velocity_at(&self, phase: usize) -> &LinearMap {
        if phase == 0 {
            &self.tracked_velocity
        } else {
            &self.within_sample[phase - 1].1
        }
    }

    /// Reachable polygon for a step landing next to a support foot of side `support`.
    pub fn reach_polygon(&self, support: Side) -> &ConvexPolygon {
        match support {
            Side::Left => &self.reach_left_support,
            Side::Right => &self.reach_right_support,
        }
    }

    /// The double-support CoP region of the current feet: a quadrilateral inside the hull of both
    /// feet's CoP boxes, or the support box if the feet cross.
    pub fn double_support_region(&self, data: &IterationData) -> ConvexPolygon {
        let (l, r) = data.left_right();
        double_support_quad(&self.cop_box, &l, &r).unwrap_or_else(|| self.cop_box.placed(&data.support))
    }

    /// Nominal place of step `j` from the previous one: `f_prev + R(theta_prev) (vx T_step,
    /// +-d + vy T_step)` with `d` the nominal feet distance; the pull target of steps not yet in
    /// the window, and the guess of a new one.
    pub fn nominal_step(&self, data: &IterationData, u: &DVector<f64>, j: usize) -> Pose2 {
        let prev = if j == 0 { data.support } else { self.layout.step(u, j - 1) };
        let ts = self.settings.timing.step_period();
        let [vx, vy, wz] = if data.schedule.all_double() { [0.0; 3] } else { data.command };
        let lateral = data.step_side(j).sign() * self.settings.robot.feet_distance;
        let p = prev.to_world([vx * ts, lateral + vy * ts]);
        Pose2::new(p[0], p[1], prev.yaw + wz * ts)
    }

    /// A fresh QP of this problem's size.
    pub fn new_qp(&self) -> QpProblem {
        QpProblem::new(self.layout.variables(), self.rows.total)
    }
}
