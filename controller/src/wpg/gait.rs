//! The gait state: the walking phase as an explicit state machine, the support schedule's
//! counters, the feet, the swing foot and the CoM. One value of it is the whole state of the
//! walk; the real-time iteration, the 5 ms sampler and the plan reference all read it.

use crate::geometry::{mean_angle, Pose2, Side};
use crate::nmpc::lipm::AxisState;
use crate::nmpc::schedule::{Schedule, Support};
use crate::settings::TimingSettings;

/// Phase of the walk.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Mode {
    /// At rest in double support.
    Standing,
    /// Double-support samples before the first single support.
    Starting,
    Walking,
    /// Every sample in double support: the CoM comes to rest between the feet.
    Stopping,
    /// The walk is lost (`wpg::fall`): no more planning, the last output is held.
    Fallen,
}

impl Mode {
    pub fn as_str(self) -> &'static str {
        match self {
            Mode::Standing => "standing",
            Mode::Starting => "starting",
            Mode::Walking => "walking",
            Mode::Stopping => "stopping",
            Mode::Fallen => "fallen",
        }
    }
}

/// Where the robot starts: both feet flat, the CoM at rest above `com` (default: between the feet).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InitialState {
    pub left: Pose2,
    pub right: Pose2,
    pub com: Option<[f64; 2]>,
}

impl InitialState {
    /// Feet side by side at the nominal distance, facing `yaw`, around `(x, y)`.
    pub fn standing(x: f64, y: f64, yaw: f64, feet_distance: f64) -> Self {
        let c = Pose2::new(x, y, yaw);
        let l = c.to_world([0.0, feet_distance / 2.0]);
        let r = c.to_world([0.0, -feet_distance / 2.0]);
        Self { left: Pose2::new(l[0], l[1], yaw), right: Pose2::new(r[0], r[1], yaw), com: None }
    }

    pub fn is_finite(&self) -> bool {
        self.left.is_finite() && self.right.is_finite() && self.com.is_none_or(|c| c.iter().all(|v| v.is_finite()))
    }
}

/// A footstep that touched down.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LandedStep {
    pub t: f64,
    pub side: Side,
    pub pose: Pose2,
    /// The support foot it was placed from.
    pub from: Pose2,
}

/// Where the current step is while one foot swings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepPhase {
    /// Time since the step started (its first sample is double support), s.
    pub elapsed: f64,
    /// The step's duration, s.
    pub duration: f64,
}

/// Index of a side in `[left, right]` arrays.
pub fn side_index(s: Side) -> usize {
    match s {
        Side::Left => 0,
        Side::Right => 1,
    }
}

/// The state of the walk at the start of a period.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GaitState {
    /// Time at the start of the period (its first output sample is one control period later).
    pub t: f64,
    pub mode: Mode,
    /// Double-support samples left at the start of the preview (the horizon while standing).
    pub double_support: usize,
    /// Samples left on the current support before the next touchdown.
    pub remaining: usize,
    /// Samples of the current step, double support included (nominal `timing.samples_per_step`;
    /// step timing adaptation moves it with `remaining`).
    pub step_samples: usize,
    /// Samples of the next step (previewed step 0 once it has landed), nominal unless step
    /// timing adaptation shortened it.
    pub next_step_samples: usize,
    /// Re-planning periods since the last sample boundary (0 when re-planning once per sample).
    pub phase: usize,
    /// Support at the current instant (the start of period 0 of the preview).
    pub start: Support,
    pub support: Side,
    /// Ground poses of the feet, `[left, right]` (the swing foot's last or next contact).
    pub feet: [Pose2; 2],
    /// CoM state `(c, c', c'')` on x and y.
    pub com: [AxisState; 2],
    /// Swing foot state: `(p, p', p'')` of x, y and yaw.
    pub swing: [[f64; 3]; 3],
    /// Steps landed since the command became zero (stopping waits for the feet to be side by side).
    pub steps_since_stop_request: usize,
}

impl GaitState {
    /// At rest on both feet with the right foot as the nominal support.
    pub fn standing(initial: &InitialState, timing: &TimingSettings) -> Self {
        let com =
            initial.com.unwrap_or([(initial.left.x + initial.right.x) / 2.0, (initial.left.y + initial.right.y) / 2.0]);
        Self {
            t: 0.0,
            mode: Mode::Standing,
            double_support: timing.horizon,
            remaining: timing.samples_per_step,
            step_samples: timing.samples_per_step,
            next_step_samples: timing.samples_per_step,
            phase: 0,
            start: Support::Double,
            support: Side::Right,
            feet: [initial.left, initial.right],
            com: [[com[0], 0.0, 0.0], [com[1], 0.0, 0.0]],
            swing: [[0.0; 3]; 3],
            steps_since_stop_request: 0,
        }
    }

    pub fn support_pose(&self) -> Pose2 {
        self.feet[side_index(self.support)]
    }

    /// The other foot's ground pose (the previous support while it has not lifted).
    pub fn other_pose(&self) -> Pose2 {
        self.feet[side_index(self.support.other())]
    }

    /// Mean yaw of the feet (the robot's heading).
    pub fn heading(&self) -> f64 {
        mean_angle(self.feet[0].yaw, self.feet[1].yaw)
    }

    /// Side of previewed step `j` (the feet alternate, the first is the swing foot).
    pub fn step_side(&self, j: usize) -> Side {
        if j.is_multiple_of(2) {
            self.support.other()
        } else {
            self.support
        }
    }

    /// On one foot with the other swinging during this period's step.
    pub fn swinging(&self) -> bool {
        self.mode == Mode::Walking && self.double_support == 0
    }

    /// Time since the start of the current step (whose first period is double support) and the
    /// step's duration, while swinging.
    pub fn step_time(&self, timing: &TimingSettings) -> Option<StepPhase> {
        self.swinging().then(|| StepPhase {
            elapsed: (self.step_samples - self.remaining) as f64 * timing.sample_period
                + self.phase as f64 * timing.replan_period,
            duration: timing.sample_period * self.step_samples as f64,
        })
    }

    /// The schedule of the preview that starts now (eq. 4).
    pub fn schedule(&self, timing: &TimingSettings, previewed_steps: usize) -> Schedule {
        Schedule {
            horizon: timing.horizon,
            samples_per_step: timing.samples_per_step,
            previewed_steps,
            double_support: self.double_support.min(timing.horizon),
            remaining: self.remaining,
            first_step: self.next_step_samples,
            start: self.start,
        }
    }

    /// Starts walking from rest (or from stopping), the first swing on `first_swing`.
    pub fn start_walking(&mut self, first_swing: Side, timing: &TimingSettings) {
        self.support = first_swing.other();
        self.mode = Mode::Starting;
        self.double_support = timing.start_double_support_samples;
        self.remaining = timing.samples_per_step;
        self.step_samples = timing.samples_per_step;
        self.next_step_samples = timing.samples_per_step;
        self.start = Support::Double;
        self.steps_since_stop_request = 0;
    }

    /// Time to the swing foot's touchdown (s).
    pub fn time_to_touchdown(&self, timing: &TimingSettings) -> f64 {
        self.remaining as f64 * timing.sample_period - self.phase as f64 * timing.replan_period
    }

    /// Every sample of the preview in double support.
    pub fn hold_double_support(&mut self, timing: &TimingSettings) {
        self.double_support = timing.horizon;
        self.start = Support::Double;
    }

    /// Advances the schedule by one sample: `true` when the swing foot touches down now.
    pub fn tick(&mut self) -> bool {
        match self.mode {
            Mode::Standing | Mode::Stopping | Mode::Fallen => false,
            Mode::Starting => {
                self.double_support -= 1;
                if self.double_support == 0 {
                    self.mode = Mode::Walking;
                }
                false
            }
            Mode::Walking => {
                self.start = Support::Current;
                self.remaining -= 1;
                self.remaining == 0
            }
        }
    }

    /// The swing foot lands on `pose` and becomes the support; a new step starts.
    pub fn land(&mut self, pose: Pose2, timing: &TimingSettings) -> LandedStep {
        let side = self.support.other();
        let from = self.support_pose();
        self.feet[side_index(side)] = pose;
        self.support = side;
        self.remaining = self.next_step_samples;
        self.step_samples = self.next_step_samples;
        self.next_step_samples = timing.samples_per_step;
        self.start = Support::Previous;
        LandedStep { t: self.t, side, pose, from }
    }
}
