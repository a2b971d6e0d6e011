//! The walking pattern generator: one real-time iteration of the Gauss-Newton SQP per NMPC sample
//! (eq. 21-22), the support schedule with starting and stopping, fallbacks, and the 5 ms output.

use crate::formulation::{Formulation, IterationData, Layout, Obstacle, Recovery};
use crate::geometry::{rotate_to_local, Pose2, Side};
use crate::lipm::AxisState;
use crate::period::{side_index, PeriodStart};
use crate::qp::{active_set::ActiveSetSolver, ClarabelSolver, ClarabelSparseSolver, QpProblem, QpSolution, QpSolver, QpStatus};
use crate::schedule::{Schedule, Support};
use crate::settings::{Backend, WpgSettings};
use nalgebra::DVector;
use std::time::Instant;
use thiserror::Error;

/// A command or obstacle set that was refused; the previous one stays in force.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum InputError {
    #[error("command component `{axis}` is not finite ({value})")]
    NonFinite { axis: &'static str, value: f64 },
    #[error("command component `{axis}` = {value} exceeds the limit {limit}")]
    OutOfRange { axis: &'static str, value: f64, limit: f64 },
    #[error("obstacle {index} is malformed: {reason}")]
    BadObstacle { index: usize, reason: String },
    #[error("obstacle {index} covers the current support foot (distance {distance:.3} m < keep-out radius {keep_out:.3} m)")]
    ObstacleOnSupportFoot { index: usize, distance: f64, keep_out: f64 },
    #[error("{count} obstacles given, the QP has rows for at most {max}")]
    TooManyObstacles { count: usize, max: usize },
    #[error("initial state is invalid: {0}")]
    BadInitialState(String),
    #[error("CoM state component `{component}` is not finite ({value})")]
    NonFiniteComState { component: &'static str, value: f64 },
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
}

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
}

impl Mode {
    pub fn as_str(self) -> &'static str {
        match self {
            Mode::Standing => "standing",
            Mode::Starting => "starting",
            Mode::Walking => "walking",
            Mode::Stopping => "stopping",
        }
    }
}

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

/// Why an iteration did not apply a fresh QP solution.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum FallbackReason {
    /// The QP did not solve (its status says why): the shifted previous plan is applied.
    QpFailed(QpStatus),
    /// The QP "solved" but its solution was not finite.
    NonFiniteSolution,
    /// The QP did not solve; the recovery QP with softened rows (DESIGN.md 7.6) did, with this
    /// largest relaxation (micrometres), and was applied. With `reach_relaxed` false it relaxed
    /// only the future and the obstacles' security margins (never the reachable polygon, never
    /// onto an obstacle); true is the last resort that relaxed every row but the executed period.
    SoftRecovery { slack_um: u32, reach_relaxed: bool },
}

impl FallbackReason {
    pub fn describe(&self) -> String {
        match self {
            FallbackReason::QpFailed(s) => format!("qp_{}", s.as_str()),
            FallbackReason::NonFiniteSolution => "non_finite_solution".into(),
            FallbackReason::SoftRecovery { reach_relaxed: false, .. } => "soft_recovery".into(),
            FallbackReason::SoftRecovery { reach_relaxed: true, .. } => "soft_recovery_reach_relaxed".into(),
        }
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

/// What one NMPC iteration did.
#[derive(Debug, Clone)]
pub struct IterationReport {
    pub t: f64,
    pub mode: Mode,
    pub backend: &'static str,
    pub qp_status: QpStatus,
    pub qp_iterations: usize,
    pub solve_us: f64,
    pub fallback: Option<FallbackReason>,
    /// The reference velocity was forced to zero after repeated failures.
    pub safe_mode: bool,
    /// Samples left on the current support before the next touchdown.
    pub remaining: usize,
    pub landed: Option<LandedStep>,
}

/// Counters over the whole run.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct Counters {
    pub iterations: u64,
    pub fallbacks: u64,
    pub qp_failures: u64,
    pub primary_failures: u64,
    pub safe_mode_iterations: u64,
    pub soft_recoveries: u64,
    pub rejected_commands: u64,
    pub rejected_obstacles: u64,
}

/// Penalty of the slack of the recovery QP (quadratic and linear), far above any multiplier of
/// the hard problem so that the slack is zero whenever the hard rows are feasible.
const SOFT_PENALTY: f64 = 1e7;
/// Penalty of the recovery QP's slack on obstacle security margins, ten thousand times cheaper
/// than relaxing the dynamics, whose slack, once the plan can no longer catch the CoM, grows by
/// `e^(omega T)` every iteration (a fall); the contact rows still keep the sole off the obstacle.
/// One-hour soaks, seeds 1-560: 22 falls at 1e6 (the recovery kept the margin to 1-3 cm and let
/// the CoM go), 4 at 1e4, none at 1e3 (none at 1e2 either, seeds 1-200).
const MARGIN_PENALTY: f64 = 1e3;
/// Velocity errors (relative to the command, + 5 mm/s) beyond which the bias integrates less, and
/// not at all beyond twice as much:
/// the steady deficit it corrects is about 10 %; larger errors are transients (a push, an
/// obstacle in the way) that an integrator would turn into an oscillation.
const INTEGRATION_BAND: f64 = 0.12;
/// Yaw rate command (rad/s) above which the velocity bias is not integrated.
const MAX_INTEGRATED_YAW_RATE: f64 = 0.05;
/// Recovered after this many consecutive successful solves in safe mode.
const SAFE_MODE_RECOVERY: usize = 8;
/// Stopping waits for the feet to be side by side, or for this many steps.
const STOP_MAX_STEPS: usize = 6;

/// The walking pattern generator. Plain data: no threads, no I/O, deterministic.
pub struct Wpg {
    pub settings: WpgSettings,
    formulation: Formulation,
    layout: Layout,
    qp: QpProblem,
    solution: QpSolution,
    soft_qp: QpProblem,
    soft_solution: QpSolution,
    soft_solver: Box<dyn QpSolver>,
    primary: Box<dyn QpSolver>,
    secondary: Option<Box<dyn QpSolver>>,
    data: IterationData,
    /// Current plan `U` and the shifted guess `U0`.
    u: DVector<f64>,
    u0: DVector<f64>,
    mode: Mode,
    t: f64,
    com_x: AxisState,
    com_y: AxisState,
    /// Ground poses of the feet (the swing foot's last or next contact).
    feet: [Pose2; 2],
    /// Swing state of the moving foot: x, y, yaw polynomials and the foot's current state.
    swing_state: [[f64; 3]; 3],
    command: [f64; 3],
    /// Offset-free correction of the linear command (robot frame), and the command it belongs to.
    velocity_bias: [f64; 2],
    bias_command: [f64; 3],
    /// CoM and heading over the last gait cycle (W + 1 samples, oldest first).
    com_history: Vec<[f64; 3]>,
    obstacles: Vec<Obstacle>,
    double_support: usize,
    remaining: usize,
    start: Support,
    consecutive_failures: usize,
    safe_mode_successes: usize,
    safe_mode: bool,
    steps_since_stop_request: usize,
    counters: Counters,
    output: Vec<OutputSample>,
    /// The state the last period's output started from.
    last_period: PeriodStart,
}

impl Wpg {
    /// A controller whose every QP (primary and recovery) is solved by `solver` (no secondary).
    pub fn with_solver(settings: WpgSettings, initial: InitialState, solver: impl Fn() -> Box<dyn QpSolver>) -> Result<Self, crate::settings::ConfigError> {
        let mut w = Self::new(settings, initial)?;
        w.primary = solver();
        w.soft_solver = solver();
        w.secondary = None;
        Ok(w)
    }

    pub fn new(settings: WpgSettings, initial: InitialState) -> Result<Self, crate::settings::ConfigError> {
        settings.validate()?;
        let formulation = Formulation::new(&settings);
        let layout = formulation.layout;
        let qp = formulation.new_qp();
        let solution = QpSolution::new(qp.n(), qp.m());
        let soft_qp = formulation.new_recovery_qp();
        let soft_solution = QpSolution::new(soft_qp.n(), soft_qp.m());
        let sparse = || Box::new(ClarabelSparseSolver::new(layout.n, settings.timing.sample_period, [layout.jerk_x(0), layout.jerk_y(0)]));
        let (primary, secondary): (Box<dyn QpSolver>, Option<Box<dyn QpSolver>>) = match settings.solver.backend {
            Backend::Clarabel => (Box::new(ClarabelSolver::new()), None),
            Backend::ClarabelSparse => (sparse(), None),
            Backend::ActiveSet => (Box::new(ActiveSetSolver::default()), Some(Box::new(ClarabelSolver::new()))),
        };
        let soft_solver: Box<dyn QpSolver> = match settings.solver.backend {
            Backend::Clarabel => Box::new(ClarabelSolver::new()),
            Backend::ClarabelSparse => sparse(),
            Backend::ActiveSet => Box::new(ActiveSetSolver::default()),
        };
        let n = settings.timing.horizon;
        let sps = settings.timing.samples_per_step;
        let ok = initial.left.is_finite() && initial.right.is_finite() && initial.com.is_none_or(|c| c.iter().all(|v| v.is_finite()));
        if !ok {
            return Err(crate::settings::ConfigError::Invalid { key: "initial".into(), reason: "non-finite initial state".into() });
        }
        let com = initial.com.unwrap_or([(initial.left.x + initial.right.x) / 2.0, (initial.left.y + initial.right.y) / 2.0]);
        let schedule = Schedule {
            horizon: n,
            samples_per_step: sps,
            previewed_steps: layout.nf,
            double_support: n,
            remaining: sps,
            start: Support::Double,
        };
        let data = IterationData {
            schedule,
            com_x: [com[0], 0.0, 0.0],
            com_y: [com[1], 0.0, 0.0],
            support: initial.right,
            support_side: Side::Right,
            other: initial.left,
            velocity_ref: vec![[0.0; 2]; n],
            command: [0.0; 3],
            past_com: vec![com; settings.velocity_window()],
            obstacles: Vec::with_capacity(settings.obstacles.max_obstacles),
            pin_first_step: false,
        };
        let nv = layout.variables();
        let mut wpg = Self {
            formulation,
            layout,
            qp,
            solution,
            soft_qp,
            soft_solution,
            soft_solver,
            primary,
            secondary,
            data,
            u: DVector::zeros(nv),
            u0: DVector::zeros(nv),
            mode: Mode::Standing,
            t: 0.0,
            com_x: [com[0], 0.0, 0.0],
            com_y: [com[1], 0.0, 0.0],
            feet: [initial.left, initial.right],
            swing_state: [[0.0; 3]; 3],
            command: [0.0; 3],
            velocity_bias: [0.0; 2],
            bias_command: [0.0; 3],
            com_history: vec![[com[0], com[1], (initial.left.yaw + initial.right.yaw) / 2.0]; settings.velocity_window() + 1],
            obstacles: Vec::with_capacity(settings.obstacles.max_obstacles),
            double_support: n,
            remaining: sps,
            start: Support::Double,
            consecutive_failures: 0,
            safe_mode_successes: 0,
            safe_mode: false,
            steps_since_stop_request: 0,
            counters: Counters::default(),
            output: vec![OutputSample::default(); settings.timing.substeps()],
            last_period: PeriodStart { t: 0.0, com: [[com[0], 0.0, 0.0], [com[1], 0.0, 0.0]], feet: [initial.left, initial.right], support: Side::Right, step_time: None, swing: [[0.0; 3]; 3] },
            settings,
        };
        wpg.set_support(Side::Right);
        Ok(wpg)
    }

    pub fn mode(&self) -> Mode {
        self.mode
    }
    pub fn time(&self) -> f64 {
        self.t
    }
    pub fn counters(&self) -> &Counters {
        &self.counters
    }
    pub fn command(&self) -> [f64; 3] {
        self.command
    }
    pub fn obstacles(&self) -> &[Obstacle] {
        &self.obstacles
    }
    pub fn com_state(&self) -> (AxisState, AxisState) {
        (self.com_x, self.com_y)
    }
    pub fn feet(&self) -> (Pose2, Pose2) {
        (self.feet[0], self.feet[1])
    }
    pub fn support(&self) -> (Side, Pose2) {
        (self.data.support_side, self.data.support)
    }
    pub fn formulation(&self) -> &Formulation {
        &self.formulation
    }
    pub fn layout(&self) -> Layout {
        self.layout
    }
    /// The current plan `U`.
    pub fn plan(&self) -> &DVector<f64> {
        &self.u
    }
    /// The last QP handed to the solver (for recording and cross-checks).
    pub fn last_qp(&self) -> &QpProblem {
        &self.qp
    }
    /// The data of the last iteration.
    pub fn last_data(&self) -> &IterationData {
        &self.data
    }
    /// The 5 ms output of the last iteration.
    pub fn output(&self) -> &[OutputSample] {
        &self.output
    }

    /// Previewed steps of the current plan (shifted to the next iteration) with their side and
    /// touchdown time.
    pub fn planned_steps(&self) -> impl Iterator<Item = (Side, Pose2, f64)> + '_ {
        let period = self.settings.timing.sample_period;
        let (n, sps) = (self.settings.timing.horizon, self.settings.timing.samples_per_step);
        let walking = matches!(self.mode, Mode::Walking | Mode::Starting);
        let first = self.double_support + self.remaining;
        // A step that lands past the preview is only the shift's guess: the QP has not placed it.
        (0..self.layout.nf).filter(move |&j| walking && first + j * sps + 1 < n).map(move |j| {
            let land = (first + j * sps) as f64 * period;
            (self.data.step_side(j), self.layout.step(&self.u0, j), self.t + land)
        })
    }

    /// Sets the robot-frame reference velocity `[vx, vy, wz]` (the paper's input).
    pub fn set_command(&mut self, cmd: [f64; 3]) -> Result<(), InputError> {
        let lim = &self.settings.limits;
        let names = ["vx", "vy", "wz"];
        let limits = [lim.vx_max, lim.vy_max, lim.wz_max];
        for k in 0..3 {
            if !cmd[k].is_finite() {
                self.counters.rejected_commands += 1;
                return Err(InputError::NonFinite { axis: names[k], value: cmd[k] });
            }
            if cmd[k].abs() > limits[k] {
                self.counters.rejected_commands += 1;
                return Err(InputError::OutOfRange { axis: names[k], value: cmd[k], limit: limits[k] });
            }
        }
        self.command = cmd;
        Ok(())
    }

    /// Replaces the obstacle set. Refused (and the old set kept) if an obstacle is malformed, covers
    /// the current support foot, or there are more than the QP has rows for.
    pub fn set_obstacles(&mut self, obstacles: &[Obstacle]) -> Result<(), InputError> {
        let max = self.settings.obstacles.max_obstacles;
        let result = self.check_obstacles(obstacles, max);
        match result {
            Ok(()) => {
                self.obstacles.clear();
                self.obstacles.extend_from_slice(obstacles);
                Ok(())
            }
            Err(e) => {
                self.counters.rejected_obstacles += 1;
                Err(e)
            }
        }
    }

    fn check_obstacles(&self, obstacles: &[Obstacle], max: usize) -> Result<(), InputError> {
        if obstacles.len() > max {
            return Err(InputError::TooManyObstacles { count: obstacles.len(), max });
        }
        let margin = self.settings.obstacles.security_margin;
        for (index, o) in obstacles.iter().enumerate() {
            if !(o.x.is_finite() && o.y.is_finite() && o.radius.is_finite()) {
                return Err(InputError::BadObstacle { index, reason: "non-finite value".into() });
            }
            if o.radius <= 0.0 || o.radius > 100.0 {
                return Err(InputError::BadObstacle { index, reason: format!("radius {} outside (0, 100] m", o.radius) });
            }
            let s = self.data.support;
            let distance = ((s.x - o.x).powi(2) + (s.y - o.y).powi(2)).sqrt();
            let keep_out = o.radius + margin;
            if distance < keep_out {
                return Err(InputError::ObstacleOnSupportFoot { index, distance, keep_out });
            }
        }
        Ok(())
    }

    fn set_support(&mut self, side: Side) {
        self.data.support_side = side;
        self.data.support = self.feet[side_index(side)];
        self.data.other = self.feet[side_index(side.other())];
    }

    fn command_is_zero(&self) -> bool {
        self.command.iter().all(|v| v.abs() < 1e-9)
    }

    /// Mode changes decided at the start of an iteration.
    fn update_mode(&mut self) {
        let n = self.settings.timing.horizon;
        let sps = self.settings.timing.samples_per_step;
        match self.mode {
            Mode::Standing | Mode::Stopping if !self.command_is_zero() => {
                // At rest, swing first the foot on the side of the motion; still moving (a restart
                // while stopping), support on the foot nearer the capture point, where the CoM goes.
                let [_, vy, wz] = self.command;
                let mut first_swing = if vy > 1e-9 || (vy.abs() <= 1e-9 && wz > 1e-9) { Side::Left } else { Side::Right };
                let w_inv = self.formulation.preview.h_over_g.sqrt();
                let (xi_x, xi_y) = (self.com_x[0] + w_inv * self.com_x[1], self.com_y[0] + w_inv * self.com_y[1]);
                let moving = self.com_x[1].hypot(self.com_y[1]) > 0.02;
                if moving {
                    let d = |f: &Pose2| (f.x - xi_x).hypot(f.y - xi_y);
                    first_swing = if d(&self.feet[0]) < d(&self.feet[1]) { Side::Right } else { Side::Left };
                }
                self.set_support(first_swing.other());
                self.mode = Mode::Starting;
                self.double_support = self.settings.timing.start_double_support_samples;
                self.remaining = sps;
                self.start = Support::Double;
                self.steps_since_stop_request = 0;
            }
            Mode::Stopping => {
                let at_rest = self.com_x[1].abs().max(self.com_y[1].abs()) < 1e-3 && self.com_x[2].abs().max(self.com_y[2].abs()) < 1e-2;
                if at_rest {
                    self.mode = Mode::Standing;
                }
            }
            _ => {}
        }
        if matches!(self.mode, Mode::Standing | Mode::Stopping) {
            self.double_support = n;
            self.start = Support::Double;
        }
    }

    /// Fills the iteration data from the current state.
    fn prepare(&mut self) {
        let n = self.settings.timing.horizon;
        let period = self.settings.timing.sample_period;
        self.update_velocity_bias();
        let effective = if self.safe_mode || matches!(self.mode, Mode::Standing | Mode::Stopping) {
            [0.0; 3]
        } else {
            let lim = &self.settings.limits;
            let [vx, vy, wz] = self.command;
            [(vx + self.velocity_bias[0]).clamp(-lim.vx_max, lim.vx_max), (vy + self.velocity_bias[1]).clamp(-lim.vy_max, lim.vy_max), wz]
        };
        let d = &mut self.data;
        d.schedule.double_support = self.double_support.min(n);
        d.schedule.remaining = self.remaining;
        d.schedule.start = self.start;
        d.com_x = self.com_x;
        d.com_y = self.com_y;
        d.command = effective;
        let (l, r) = (self.feet[0].yaw, self.feet[1].yaw);
        let heading = l + (r - l) / 2.0;
        for i in 0..n {
            let psi = heading + effective[2] * (i + 1) as f64 * period;
            let (s, c) = psi.sin_cos();
            d.velocity_ref[i] = [c * effective[0] - s * effective[1], s * effective[0] + c * effective[1]];
        }
        d.obstacles.clear();
        d.obstacles.extend_from_slice(&self.obstacles);
        d.pin_first_step = self.mode == Mode::Walking && self.double_support == 0 && self.remaining <= self.settings.solver.pin_samples;
        // Unseen steps start at their nominal place (DESIGN.md 7.3).
        for j in 0..self.layout.nf {
            if d.schedule.samples_in_step(j) == 0 {
                let nom = self.formulation.nominal_step(d, &self.u0, j);
                self.layout.set_step(&mut self.u0, j, nom);
            }
        }
    }

    /// Integrates the robot-frame error of the mean CoM velocity over the last gait cycle into the
    /// command bias (`gains.velocity_integral`): only while walking with a linear command and
    /// little turning (the sway cancels over a cycle only if its direction does not turn) on a
    /// fresh QP solution, and only when the error is small (anti-windup);
    /// reset when the command changes.
    fn update_velocity_bias(&mut self) {
        if self.command != self.bias_command {
            self.velocity_bias = [0.0; 2];
            self.bias_command = self.command;
        }
        let ki = self.settings.gains.velocity_integral;
        let [vx, vy, wz] = self.command;
        let speed = vx.hypot(vy);
        let turning = wz.abs() > MAX_INTEGRATED_YAW_RATE;
        if ki == 0.0 || self.mode != Mode::Walking || self.safe_mode || self.consecutive_failures > 0 || speed < 1e-3 || turning {
            return;
        }
        let (first, last) = (self.com_history[0], self.com_history[self.com_history.len() - 1]);
        let span = (self.com_history.len() - 1) as f64 * self.settings.timing.sample_period;
        let heading = first[2] + (last[2] - first[2]) / 2.0;
        let measured = rotate_to_local(heading, [(last[0] - first[0]) / span, (last[1] - first[1]) / span]);
        let e = [vx - measured[0], vy - measured[1]];
        // Full gain within the band, fading to none at twice the band (continuous, so that two
        // runs that differ by rounding do not take different branches).
        let band = INTEGRATION_BAND * speed + 0.005;
        let weight = (2.0 - e[0].hypot(e[1]) / band).clamp(0.0, 1.0);
        let gain = ki * weight * self.settings.timing.sample_period;
        let b = [self.velocity_bias[0] + gain * e[0], self.velocity_bias[1] + gain * e[1]];
        let (norm, bound) = (b[0].hypot(b[1]), 0.2 * speed + 0.01);
        let scale = if norm > bound { bound / norm } else { 1.0 };
        self.velocity_bias = [b[0] * scale, b[1] * scale];
    }

    /// The offset-free correction currently added to the linear command (robot frame).
    pub fn velocity_bias(&self) -> [f64; 2] {
        self.velocity_bias
    }

    /// Solves this iteration's QP into `u`: the primary backend, then the secondary one, then the
    /// recovery QP with softened rows; if none solves, `u` is the shifted previous plan.
    fn solve_iteration(&mut self) -> (QpStatus, &'static str, Option<FallbackReason>) {
        let mut status = self.primary.solve(&self.qp, &mut self.solution);
        let mut backend = self.primary.name();
        if status != QpStatus::Solved {
            self.counters.primary_failures += 1;
            if let Some(sec) = self.secondary.as_mut() {
                status = sec.solve(&self.qp, &mut self.solution);
                backend = sec.name();
            }
        }
        let finite = self.solution.x.iter().all(|v| v.is_finite());
        if status == QpStatus::Solved && finite {
            self.u.copy_from(&self.u0);
            self.u += &self.solution.x;
            return (status, backend, None);
        }
        self.counters.qp_failures += 1;
        let n = self.qp.n();
        for level in [Recovery::KeepKinematics, Recovery::RelaxAll] {
            self.formulation.soften(&self.qp, &mut self.soft_qp, [MARGIN_PENALTY, SOFT_PENALTY], level);
            let soft = self.soft_solver.solve(&self.soft_qp, &mut self.soft_solution);
            self.solution.iterations += self.soft_solution.iterations;
            if soft == QpStatus::Solved && self.soft_solution.x.iter().all(|v| v.is_finite()) {
                let slack = self.soft_solution.x[n].max(self.soft_solution.x[n + 1]).max(0.0);
                self.counters.soft_recoveries += 1;
                self.u.copy_from(&self.u0);
                self.u += &self.soft_solution.x.rows(0, n);
                let slack_um = (slack * 1e6).min(u32::MAX as f64) as u32;
                return (status, self.soft_solver.name(), Some(FallbackReason::SoftRecovery { slack_um, reach_relaxed: level == Recovery::RelaxAll }));
            }
        }
        self.u.copy_from(&self.u0);
        let reason = if status == QpStatus::Solved { FallbackReason::NonFiniteSolution } else { FallbackReason::QpFailed(status) };
        (status, backend, Some(reason))
    }

    /// One NMPC iteration: solve, apply the first jerk for one period with the 5 ms output, advance.
    /// `forces` holds an external force on the CoM (N) for each output sample of the period (may be empty).
    pub fn step(&mut self, forces: &[[f64; 2]]) -> IterationReport {
        self.update_mode();
        self.prepare();
        self.formulation.build_qp(&self.data, &self.u0, &mut self.qp);
        let started = Instant::now();
        let (status, backend, fallback) = self.solve_iteration();
        let solve_us = started.elapsed().as_secs_f64() * 1e6;
        // A soft recovery counts as a failure: repeated ones decelerate the walk (safe mode).
        match fallback {
            None => {
                self.consecutive_failures = 0;
                if self.safe_mode {
                    self.safe_mode_successes += 1;
                    if self.safe_mode_successes >= SAFE_MODE_RECOVERY {
                        self.safe_mode = false;
                    }
                }
            }
            Some(_) => {
                self.consecutive_failures += 1;
                self.safe_mode_successes = 0;
                if self.consecutive_failures >= self.settings.solver.max_consecutive_fallbacks {
                    self.safe_mode = true;
                }
            }
        }
        if fallback.is_some() {
            self.counters.fallbacks += 1;
        }
        if self.safe_mode {
            self.counters.safe_mode_iterations += 1;
        }
        self.counters.iterations += 1;
        let report_mode = self.mode;
        let report_remaining = self.remaining;
        self.emit_output(forces);
        let landed = self.advance();
        self.shift(landed.is_some());
        IterationReport {
            t: self.t - self.settings.timing.sample_period,
            mode: report_mode,
            backend,
            qp_status: status,
            qp_iterations: self.solution.iterations,
            solve_us,
            fallback,
            safe_mode: self.safe_mode,
            remaining: report_remaining,
            landed,
        }
    }

    fn emit_output(&mut self, forces: &[[f64; 2]]) {
        let tm = &self.settings.timing;
        let walking = self.mode == Mode::Walking && self.double_support == 0;
        self.last_period = PeriodStart {
            t: self.t,
            com: [self.com_x, self.com_y],
            feet: self.feet,
            support: self.data.support_side,
            step_time: walking.then(|| (tm.samples_per_step - self.remaining) as f64 * tm.sample_period),
            swing: self.swing_state,
        };
        let jerk = [self.u[self.layout.jerk_x(0)], self.u[self.layout.jerk_y(0)]];
        let target = self.layout.step(&self.u, 0);
        let end = self.last_period.sample(&self.settings, self.formulation.preview.h_over_g, jerk, target, forces, &mut self.output);
        [self.com_x, self.com_y] = end.com;
        self.swing_state = end.swing;
    }

    /// Advances time and the schedule; handles touchdown and stopping.
    fn advance(&mut self) -> Option<LandedStep> {
        let sps = self.settings.timing.samples_per_step;
        self.t += self.settings.timing.sample_period;
        let w = self.data.past_com.len();
        self.data.past_com.copy_within(1..w, 0);
        self.data.past_com[w - 1] = [self.com_x[0], self.com_y[0]];
        let h = self.com_history.len();
        self.com_history.copy_within(1..h, 0);
        let (l, r) = (self.feet[0].yaw, self.feet[1].yaw);
        self.com_history[h - 1] = [self.com_x[0], self.com_y[0], l + (r - l) / 2.0];
        match self.mode {
            Mode::Standing | Mode::Stopping => None,
            Mode::Starting => {
                self.double_support -= 1;
                if self.double_support == 0 {
                    self.mode = Mode::Walking;
                }
                None
            }
            Mode::Walking => {
                self.start = Support::Current;
                self.remaining -= 1;
                if self.remaining > 0 {
                    return None;
                }
                let side = self.data.support_side.other();
                let mut pose = self.layout.step(&self.u, 0);
                if !pose.is_finite() {
                    pose = self.feet[side_index(side)];
                }
                let from = self.data.support;
                self.feet[side_index(side)] = pose;
                self.set_support(side);
                self.remaining = sps;
                self.start = Support::Previous;
                let landed = LandedStep { t: self.t, side, pose, from };
                if self.command_is_zero() && !self.safe_mode {
                    self.steps_since_stop_request += 1;
                    let rel = from.to_local([pose.x, pose.y]);
                    let d = self.settings.robot.feet_distance;
                    let side_by_side = rel[0].abs() < 0.06 && (rel[1].abs() - d).abs() < 0.05 && (pose.yaw - from.yaw).abs() < 0.05;
                    // Slow on average over the velocity window (the sway at touchdown is not motion).
                    let past = &self.data.past_com;
                    let window = past.len() as f64 * self.settings.timing.sample_period;
                    let slow = (past[past.len() - 1][0] - past[0][0]).hypot(past[past.len() - 1][1] - past[0][1]) / window < 0.05;
                    if (side_by_side && slow && self.steps_since_stop_request >= 1) || self.steps_since_stop_request >= STOP_MAX_STEPS {
                        self.mode = Mode::Stopping;
                        self.double_support = self.settings.timing.horizon;
                    }
                } else {
                    self.steps_since_stop_request = 0;
                }
                Some(landed)
            }
        }
    }

    /// Shifts the plan by one sample (and one step after a touchdown) into the next guess `U0`
    /// (DESIGN.md 7.4).
    fn shift(&mut self, touchdown: bool) {
        let l = self.layout;
        let n = l.n;
        self.u0.copy_from(&self.u);
        for i in 0..n {
            let k = (i + 1).min(n - 1);
            self.u0[l.jerk_x(i)] = self.u[l.jerk_x(k)];
            self.u0[l.jerk_y(i)] = self.u[l.jerk_y(k)];
        }
        if touchdown {
            let nf = l.nf;
            for j in 0..nf - 1 {
                let p = l.step(&self.u, j + 1);
                l.set_step(&mut self.u0, j, p);
            }
            // New last step: mirror the last pair in the frame of its second step.
            let (a, b) = if nf >= 2 { (l.step(&self.u, nf - 2), l.step(&self.u, nf - 1)) } else { (self.data.other, l.step(&self.u, 0)) };
            let rel = b.to_local([a.x, a.y]);
            let c = b.to_world([-rel[0], rel[1]]);
            l.set_step(&mut self.u0, nf - 1, Pose2::new(c[0], c[1], 2.0 * b.yaw - a.yaw));
        }
    }

    /// The state the last period's output (`output`) started from: the start of the plan `U`.
    pub fn last_period(&self) -> &PeriodStart {
        &self.last_period
    }

    /// Re-initialises the CoM state `(c, c', c'')` on x and y, from which the next `step` plans
    /// (the dynamic filter's corrected state, Fig. 3); the position is also the newest CoM of the
    /// mean-velocity window. Refused, and the state kept, if a component is not finite.
    pub fn set_com_state(&mut self, x: AxisState, y: AxisState) -> Result<(), InputError> {
        const NAMES: [[&str; 3]; 2] = [["x", "vx", "ax"], ["y", "vy", "ay"]];
        for (axis, state) in [x, y].iter().enumerate() {
            if let Some(k) = state.iter().position(|v| !v.is_finite()) {
                return Err(InputError::NonFiniteComState { component: NAMES[axis][k], value: state[k] });
            }
        }
        self.com_x = x;
        self.com_y = y;
        if let Some(now) = self.data.past_com.last_mut() {
            *now = [x[0], y[0]];
        }
        if let Some(now) = self.com_history.last_mut() {
            now[0] = x[0];
            now[1] = y[0];
        }
        Ok(())
    }
}
