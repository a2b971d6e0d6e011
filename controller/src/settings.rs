//! Parameters of the walking pattern generator: one documented struct per concern, HRP-2 defaults
//! (`docs/formulation.md`, section 7), loaded from TOML and validated with errors that name the offending key.

use serde::{Deserialize, Serialize};
use thiserror::Error;

/// A configuration that could not be loaded; the message names the key at fault.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum ConfigError {
    #[error("malformed configuration: {0}")]
    Parse(String),
    #[error("invalid value for `{key}`: {reason}")]
    Invalid { key: String, reason: String },
}

fn invalid(key: &str, reason: impl Into<String>) -> ConfigError {
    ConfigError::Invalid { key: key.to_string(), reason: reason.into() }
}

fn positive(key: &str, v: f64) -> Result<(), ConfigError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(invalid(key, format!("must be a finite number > 0, got {v}")))
    }
}

/// Robot geometry and the LIPM height.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RobotSettings {
    pub name: String,
    /// CoM height above the ground `h` (m), constant in the LIPM.
    pub com_height: f64,
    pub gravity: f64,
    pub mass: f64,
    pub foot_length: f64,
    pub foot_width: f64,
    /// Nominal lateral distance between the ankles (m).
    pub feet_distance: f64,
}

impl RobotSettings {
    /// The LIPM's natural frequency `omega = sqrt(g / h)` (1/s).
    pub fn omega(&self) -> f64 {
        (self.gravity / self.com_height).sqrt()
    }
}

impl Default for RobotSettings {
    fn default() -> Self {
        Self {
            name: "hrp2".into(),
            com_height: 0.814,
            gravity: 9.81,
            mass: 58.0,
            foot_length: 0.2172,
            foot_width: 0.1380,
            feet_distance: 0.2,
        }
    }
}

/// The CoP region of one foot (eq. 9): a box about the ankle, the foot less its security margins.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SupportPolygonSettings {
    pub half_length: f64,
    pub half_width: f64,
    /// The executed period's CoP rows are this much (m) inside the polygon, so that a disturbance
    /// the plan cannot know of keeps the CoP inside: a force `F` acting during a period of `dt`
    /// moves the CoM, and with it the CoP, `F dt^2 / (2 m)` off the plan, 0.13 mm for 600 N over
    /// 5 ms (`docs/formulation.md`, section 5.1).
    pub executed_margin: f64,
}

impl Default for SupportPolygonSettings {
    fn default() -> Self {
        Self { half_length: 0.0186, half_width: 0.019, executed_margin: 2e-4 }
    }
}

/// Where the swing foot may land (eq. 14) and how much it may turn (eq. 16).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ReachabilitySettings {
    /// Convex polygon (counter-clockwise or clockwise) in the frame of a LEFT support foot, where
    /// the right foot may land; the right support uses its mirror image (y negated).
    pub vertices: Vec<[f64; 2]>,
    /// Largest yaw change between consecutive steps, `theta_max` (rad).
    pub theta_max: f64,
}

impl Default for ReachabilitySettings {
    fn default() -> Self {
        Self { vertices: vec![[-0.28, -0.2], [-0.2, -0.3], [0.0, -0.4], [0.2, -0.3], [0.28, -0.2]], theta_max: 0.17 }
    }
}

/// Sampling of the preview and of the output.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TimingSettings {
    /// Output (control) period (s).
    pub control_period: f64,
    /// NMPC sampling period `T` (s).
    pub sample_period: f64,
    /// The NMPC re-plans this often (s): a whole number of control periods that divides `T`. At
    /// `T` (the paper) it re-plans on the sample grid; shorter, the samples stay on the grid and
    /// the first one comes nearer until the boundary (`first_jerk_extension`).
    pub replan_period: f64,
    /// Re-planning `T - first` after a boundary, the executed jerk acts over
    /// `[0, first + lambda (T - first)]` and the next one over the rest of the next period
    /// (`Preview::within_sample`). 0: a first interval that shrinks to the boundary, where the
    /// executed jerk loses its say and the plan lags (the start of `start_walk_stop` drifts
    /// 0.18 m sideways at 5 ms); 0.25 and more couples the first two samples and QPs near a
    /// support change turn infeasible. In `[0, 1]`; no effect at `replan_period = T`.
    pub first_jerk_extension: f64,
    /// Preview length `N` in samples.
    pub horizon: usize,
    /// Samples per step (the first of them is double support in the output).
    pub samples_per_step: usize,
    /// Double-support samples before the first single support when starting.
    pub start_double_support_samples: usize,
}

impl Default for TimingSettings {
    fn default() -> Self {
        Self {
            control_period: 0.005,
            sample_period: 0.1,
            replan_period: 0.005,
            first_jerk_extension: 0.1,
            horizon: 16,
            samples_per_step: 8,
            start_double_support_samples: 4,
        }
    }
}

impl TimingSettings {
    /// `T_step`.
    pub fn step_period(&self) -> f64 {
        self.sample_period * self.samples_per_step as f64
    }

    /// Output samples per NMPC sample.
    pub fn substeps(&self) -> usize {
        (self.sample_period / self.control_period).round() as usize
    }

    /// Output samples per re-planning period (one NMPC iteration's output).
    pub fn replan_substeps(&self) -> usize {
        (self.replan_period / self.control_period).round() as usize
    }

    /// Re-planning periods per NMPC sample.
    pub fn replans_per_sample(&self) -> usize {
        (self.sample_period / self.replan_period).round() as usize
    }

    /// Previewed steps `nf`.
    pub fn previewed_steps(&self) -> usize {
        self.horizon / self.samples_per_step
    }
}

/// How the linear velocity is tracked in the cost.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum VelocityTracking {
    /// The mean CoM velocity over one step, `(c_i - c_{i-8}) / T_step` (`docs/departures.md`, section 4), default.
    MeanOverStep,
    /// The paper's instantaneous CoM velocity at every sample (J1 of eq. 5).
    Instantaneous,
}

/// Cost weights of eq. 5.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GainSettings {
    /// Velocity tracking weight `alpha` (also the yaw tracking weight).
    pub alpha: f64,
    /// CoP centring weight `beta`.
    pub beta: f64,
    /// Jerk weight `gamma`.
    pub gamma: f64,
    /// Weight of the pull of a step not yet in the window to its nominal place (`docs/departures.md`, section 7).
    pub unseen_step_weight: f64,
    /// Weight of a pull of every previewed step to its nominal place (0 = the paper's cost). A
    /// small pull keeps the gait centred: with velocity tracking alone, the lateral offset of the
    /// first step persists (`docs/departures.md`, section 13).
    pub step_nominal_weight: f64,
    pub velocity_tracking: VelocityTracking,
    /// Steps the mean velocity is taken over (`mean_over_step`): 1 is the mean over one step; 2 spans a
    /// whole left-right gait cycle, so that the lateral sway cancels when walking sideways.
    pub velocity_window_steps: usize,
    /// Integral gain (1/s) of the offset-free correction of the linear velocity command (not in
    /// the paper; 0 turns it off): the cost trades velocity against CoP centring and jerk, which
    /// leaves a steady-state deficit (10 % when side-stepping at 0.1 m/s with the paper's gains).
    /// The robot-frame error of the mean velocity over the window is integrated into a bias added
    /// to the command, while walking, fading out between 12 % + 5 mm/s of error and twice that
    /// (anti-windup: blocked by an obstacle or pushed, it does not integrate), bounded to 20 % of
    /// the command + 1 cm/s.
    pub velocity_integral: f64,
}

impl Default for GainSettings {
    fn default() -> Self {
        Self {
            alpha: 2.5,
            beta: 1e3,
            gamma: 1e-5,
            unseen_step_weight: 1.0,
            step_nominal_weight: 0.0,
            velocity_tracking: VelocityTracking::MeanOverStep,
            velocity_window_steps: 2,
            velocity_integral: 0.5,
        }
    }
}

/// Circular obstacles (eq. 18).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ObstacleSettings {
    /// Security margin `m` added to each radius (m): the keep-out radius is `R + m`.
    pub security_margin: f64,
    /// Obstacles the QP has rows for (its size is fixed); extra obstacles are rejected.
    pub max_obstacles: usize,
}

impl Default for ObstacleSettings {
    fn default() -> Self {
        Self { security_margin: 0.4, max_obstacles: 8 }
    }
}

/// Commands beyond these are rejected.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LimitSettings {
    pub vx_max: f64,
    pub vy_max: f64,
    pub wz_max: f64,
}

impl Default for LimitSettings {
    fn default() -> Self {
        Self { vx_max: 0.4, vy_max: 0.25, wz_max: 0.4 }
    }
}

/// Swing foot trajectory.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SwingSettings {
    pub height: f64,
    /// Largest speed (m/s) and acceleration (m/s^2) of the swing foot on each horizontal axis,
    /// which bound how far a late landing adjustment may move the step (with step timing
    /// adaptation on). The nominal swing (0.4 m in 0.7 s from rest) peaks at 1.07 m/s and
    /// 4.7 m/s^2; a 0.4 s swing over the same distance at 1.9 m/s and 14 m/s^2.
    pub max_speed: f64,
    pub max_acceleration: f64,
    /// With step timing adaptation, the swing foot's landing stays a decision until this long
    /// before touchdown (s); the NMPC's last decision comes one sample before touchdown.
    pub landing_freeze: f64,
}

impl Default for SwingSettings {
    fn default() -> Self {
        Self { height: 0.05, max_speed: 2.0, max_acceleration: 20.0, landing_freeze: 0.05 }
    }
}

/// QP backend selection.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Backend {
    Clarabel,
    ActiveSet,
    /// Clarabel on the states-as-variables form (sparse KKT), see `qp::ClarabelSparseSolver`.
    ClarabelSparse,
}

/// The real-time iteration and its fallbacks.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SolverSettings {
    pub backend: Backend,
    /// Step 0 is pinned when this many samples or fewer remain before its touchdown (`docs/departures.md`, section 9).
    pub pin_samples: usize,
    /// Proximal weight `rho/2 dtheta^2` on each step yaw's Gauss-Newton step (Levenberg-Marquardt
    /// damping; it vanishes at a fixed point, so it does not change the solution). The CoP and
    /// reachability rows are linearised in the yaws; undamped, the yaws can flip between
    /// +-theta_max every iteration until the step is pinned at the wrong one.
    pub yaw_damping: f64,
    /// Consecutive QP failures after which the reference velocity is set to zero (step in place).
    pub max_consecutive_fallbacks: usize,
    /// Where the capture point at the end of the preview must lie (not in the paper: it keeps the
    /// real-time iteration recursively feasible near obstacles).
    pub terminal_capture: TerminalCapture,
}

/// Terminal constraint on the DCM `c + c'/omega` at the last previewed sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TerminalCapture {
    /// No terminal constraint (the paper).
    Off,
    /// In the CoP polygon of the last support: the plan could stop there without another step.
    Support,
}

impl Default for SolverSettings {
    fn default() -> Self {
        Self {
            backend: Backend::ActiveSet,
            pin_samples: 2,
            yaw_damping: 100.0,
            max_consecutive_fallbacks: 3,
            terminal_capture: TerminalCapture::Support,
        }
    }
}

/// The dynamic filter of Sec. IV when it runs online (`controller simulate --filter`).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DynamicFilterSettings {
    /// Re-initialise the NMPC from the corrected CoM `c~` at every iteration (the paper's Fig. 3):
    /// its CoM position becomes `c~`'s, its velocity and planned CoP stay (see `online_filter`).
    /// Off, the NMPC keeps its own state and only its output is corrected.
    pub reinitialise_nmpc: bool,
}

/// Closing the loop on the robot's measured state (`controller run`, topic `measured`): before
/// each NMPC iteration the CoM state the NMPC plans from is moved towards the measured one by
/// `com_gain` times the robot's tracking error, the measured CoM against the reference it was
/// tracking at the same time, and by the whole error when the robot's DCM is more than
/// `dcm_threshold` off its reference's (`docs/topics.md`, "Closing the loop").
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FeedbackSettings {
    /// Fraction of the measured CoM position and velocity error taken into the NMPC's state, in
    /// `[0, 1]`; 0 (the default) leaves the NMPC open loop.
    pub com_gain: f64,
    /// A measured position error larger than this (m) is not taken (counted as refused): a
    /// sensor fault or a fall, not a tracking error.
    pub max_error: f64,
    /// Re-initialise the NMPC's CoM state from the measured one when the DCM error
    /// `|(c - c_ref) + (c' - c'_ref) / omega|` exceeds this (m): the robot's stabiliser handles
    /// small errors, the NMPC (its steps and timing) a push. 0 (the default): never.
    pub dcm_threshold: f64,
}

impl Default for FeedbackSettings {
    fn default() -> Self {
        Self { com_gain: 0.0, max_error: 0.1, dcm_threshold: 0.0 }
    }
}

impl FeedbackSettings {
    /// Whether the controller takes the measured state at all.
    pub fn enabled(&self) -> bool {
        self.com_gain > 0.0 || self.dcm_threshold > 0.0
    }
}

/// Fall detection (`docs/recovery.md`, "Falls").
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FallSettings {
    /// The walk is lost when the CoM is farther than this from the nearer foot (m).
    pub com_bound: f64,
    /// Also when no reachable step can capture the DCM any more (a necessary condition of
    /// N-step capturability, evaluated while one foot swings).
    pub capture_test: bool,
}

impl Default for FallSettings {
    fn default() -> Self {
        Self { com_bound: 0.4, capture_test: true }
    }
}

/// Step timing as a decision (`docs/formulation.md`, "Step timing"): the touchdown of the swing
/// foot may come earlier or later than nominal, in whole NMPC samples, within these bounds.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct StepTimingSettings {
    /// Adapt the current step's duration online (off: the paper's fixed timing).
    pub adapt: bool,
    /// Shortest and longest step (double support sample included), in NMPC samples.
    pub min_step_samples: usize,
    pub max_step_samples: usize,
    /// Most samples one iteration may bring the touchdown forward (candidates: this many earlier,
    /// nominal, one later).
    pub max_advance: usize,
    /// Cost of a step duration off its nominal, per s^2: the timing changes only when it lowers
    /// the NMPC's cost by more than this, or restores feasibility.
    pub deviation_weight: f64,
    /// The timing stays nominal while an obstacle's keep-out circle (`R + m`) is within this
    /// distance (m) of the support foot: near obstacles a changed timing that restored one QP's
    /// feasibility led to runs of recoveries (experiment A re-initialised from the dynamic filter:
    /// 15 fallbacks against 1, a step 87 mm into the margin).
    pub obstacle_clearance: f64,
    /// At which sample boundaries the timing candidates are solved.
    pub decide: TimingDecision,
}

/// When the step timing is decided (`docs/formulation.md`, 6.2). Either way also after an
/// iteration that fell back.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TimingDecision {
    /// At every sample boundary.
    Always,
    /// At the sample boundaries within one velocity window (`velocity_window_steps` steps) of a
    /// disturbance (a push, or a corrected CoM state whose DCM jumped by more than 5 mm), and while
    /// the current or next step's duration is off nominal. Default: an undisturbed plan never
    /// changed its timing when decided at every boundary (the eight shipped scenarios, 0 changes),
    /// and the candidates are most of an iteration's worst-case time.
    WhenDisturbed,
}

impl Default for StepTimingSettings {
    fn default() -> Self {
        Self {
            adapt: true,
            min_step_samples: 5,
            max_step_samples: 10,
            max_advance: 2,
            deviation_weight: 1000.0,
            obstacle_clearance: 1.0,
            decide: TimingDecision::WhenDisturbed,
        }
    }
}

/// Everything the walking pattern generator needs.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct WpgSettings {
    pub robot: RobotSettings,
    pub support_polygon: SupportPolygonSettings,
    pub reachability: ReachabilitySettings,
    pub timing: TimingSettings,
    pub gains: GainSettings,
    pub obstacles: ObstacleSettings,
    pub limits: LimitSettings,
    pub swing: SwingSettings,
    pub solver: SolverSettings,
    pub filter: DynamicFilterSettings,
    pub fall: FallSettings,
    pub step_timing: StepTimingSettings,
    pub feedback: FeedbackSettings,
}

impl WpgSettings {
    /// Samples `W` of the mean-velocity window.
    pub fn velocity_window(&self) -> usize {
        self.timing.samples_per_step * self.gains.velocity_window_steps
    }

    /// Parses and validates a TOML document (missing keys take the HRP-2 defaults).
    pub fn from_toml_str(text: &str) -> Result<Self, ConfigError> {
        let s: Self = toml::from_str(text).map_err(|e| ConfigError::Parse(e.to_string()))?;
        s.validate()?;
        Ok(s)
    }

    pub fn validate(&self) -> Result<(), ConfigError> {
        let r = &self.robot;
        positive("robot.com_height", r.com_height)?;
        positive("robot.gravity", r.gravity)?;
        positive("robot.mass", r.mass)?;
        positive("robot.foot_length", r.foot_length)?;
        positive("robot.foot_width", r.foot_width)?;
        positive("robot.feet_distance", r.feet_distance)?;
        let p = &self.support_polygon;
        for (key, v) in [("support_polygon.half_length", p.half_length), ("support_polygon.half_width", p.half_width)] {
            positive(key, v)?;
            if v < 1e-3 {
                return Err(invalid(key, format!("must be at least 1 mm, got {v}")));
            }
        }
        if !(p.executed_margin.is_finite()
            && p.executed_margin >= 0.0
            && p.executed_margin < p.half_length.min(p.half_width) / 2.0)
        {
            return Err(invalid(
                "support_polygon.executed_margin",
                "must be finite, >= 0 and under half the smaller half size",
            ));
        }
        if p.half_length > r.foot_length / 2.0 {
            return Err(invalid("support_polygon.half_length", "larger than half the foot length"));
        }
        if p.half_width > r.foot_width / 2.0 {
            return Err(invalid("support_polygon.half_width", "larger than half the foot width"));
        }
        let v = &self.reachability.vertices;
        if v.len() < 3 || v.len() > crate::geometry::MAX_EDGES || v.iter().flatten().any(|x| !x.is_finite()) {
            return Err(invalid("reachability.vertices", "needs 3 to 8 finite vertices"));
        }
        if crate::geometry::ConvexPolygon::from_vertices(v).is_none() {
            return Err(invalid("reachability.vertices", "not a convex polygon with non-zero area"));
        }
        let th = self.reachability.theta_max;
        if !(th.is_finite() && th > 0.0 && th < std::f64::consts::FRAC_PI_2) {
            return Err(invalid("reachability.theta_max", format!("must be in (0, pi/2), got {th}")));
        }
        let t = &self.timing;
        positive("timing.control_period", t.control_period)?;
        positive("timing.sample_period", t.sample_period)?;
        let ratio = t.sample_period / t.control_period;
        if (ratio - ratio.round()).abs() > 1e-9 || ratio.round() < 1.0 {
            return Err(invalid("timing.control_period", "sample_period must be a whole multiple of it"));
        }
        if ratio.round() > 1000.0 {
            return Err(invalid("timing.control_period", "at most 1000 output samples per NMPC sample"));
        }
        positive("timing.replan_period", t.replan_period)?;
        let per_replan = t.replan_period / t.control_period;
        let per_sample = t.sample_period / t.replan_period;
        let whole = |x: f64| (x - x.round()).abs() <= 1e-9 && x.round() >= 1.0;
        if !whole(per_replan) || !whole(per_sample) || per_sample.round() > 50.0 {
            return Err(invalid(
                "timing.replan_period",
                "must be a whole number of control periods that divides sample_period (at most 50 per sample)",
            ));
        }
        if !(0.0..=1.0).contains(&t.first_jerk_extension) {
            return Err(invalid("timing.first_jerk_extension", "must be in [0, 1]"));
        }
        if self.solver.backend == Backend::ClarabelSparse && per_sample.round() != 1.0 {
            return Err(invalid(
                "solver.backend",
                "clarabel_sparse models a preview of equal intervals: it needs timing.replan_period = timing.sample_period",
            ));
        }
        if t.samples_per_step < 2 {
            return Err(invalid("timing.samples_per_step", "must be at least 2"));
        }
        if t.horizon < t.samples_per_step || !t.horizon.is_multiple_of(t.samples_per_step) {
            return Err(invalid("timing.horizon", "must be a positive multiple of timing.samples_per_step"));
        }
        if t.horizon > 64 || t.previewed_steps() > 8 {
            return Err(invalid("timing.horizon", "at most 64 samples and 8 previewed steps"));
        }
        if t.start_double_support_samples == 0 || t.start_double_support_samples >= t.horizon {
            return Err(invalid("timing.start_double_support_samples", "must be in 1..horizon"));
        }
        let g = &self.gains;
        if !(g.velocity_integral.is_finite() && (0.0..=10.0).contains(&g.velocity_integral)) {
            return Err(invalid(
                "gains.velocity_integral",
                format!("must be in [0, 10] 1/s, got {}", g.velocity_integral),
            ));
        }
        positive("gains.alpha", g.alpha)?;
        positive("gains.beta", g.beta)?;
        positive("gains.gamma", g.gamma)?;
        positive("gains.unseen_step_weight", g.unseen_step_weight)?;
        if g.velocity_window_steps == 0 || g.velocity_window_steps > 4 {
            return Err(invalid("gains.velocity_window_steps", "must be in 1..=4"));
        }
        if !(g.step_nominal_weight.is_finite() && g.step_nominal_weight >= 0.0) {
            return Err(invalid("gains.step_nominal_weight", "must be finite and >= 0"));
        }
        let o = &self.obstacles;
        if !(o.security_margin.is_finite() && o.security_margin >= 0.0) {
            return Err(invalid("obstacles.security_margin", "must be finite and >= 0"));
        }
        if o.max_obstacles > 64 {
            return Err(invalid("obstacles.max_obstacles", "at most 64"));
        }
        positive("limits.vx_max", self.limits.vx_max)?;
        positive("limits.vy_max", self.limits.vy_max)?;
        positive("limits.wz_max", self.limits.wz_max)?;
        let h = self.swing.height;
        if !(h.is_finite() && (0.0..0.5).contains(&h)) {
            return Err(invalid("swing.height", "must be in [0, 0.5) m"));
        }
        positive("swing.max_speed", self.swing.max_speed)?;
        positive("swing.max_acceleration", self.swing.max_acceleration)?;
        if !(self.swing.landing_freeze.is_finite() && (0.0..1.0).contains(&self.swing.landing_freeze)) {
            return Err(invalid("swing.landing_freeze", "must be in [0, 1) s"));
        }
        let y = self.solver.yaw_damping;
        if !(y.is_finite() && y >= 0.0) {
            return Err(invalid("solver.yaw_damping", format!("must be finite and >= 0, got {y}")));
        }
        if self.solver.pin_samples >= t.samples_per_step {
            return Err(invalid("solver.pin_samples", "must be smaller than timing.samples_per_step"));
        }
        let f = &self.fall;
        if !(f.com_bound.is_finite() && f.com_bound > 0.0 && f.com_bound <= 10.0) {
            return Err(invalid("fall.com_bound", "must be in (0, 10] m"));
        }
        let fb = &self.feedback;
        if !(fb.com_gain.is_finite() && (0.0..=1.0).contains(&fb.com_gain)) {
            return Err(invalid("feedback.com_gain", "must be in [0, 1]"));
        }
        if !(fb.max_error.is_finite() && fb.max_error > 0.0 && fb.max_error <= 1.0) {
            return Err(invalid("feedback.max_error", "must be in (0, 1] m"));
        }
        if !(fb.dcm_threshold.is_finite() && (0.0..=1.0).contains(&fb.dcm_threshold)) {
            return Err(invalid("feedback.dcm_threshold", "must be in [0, 1] m"));
        }
        let st = &self.step_timing;
        if st.min_step_samples < 2 || st.min_step_samples > t.samples_per_step {
            return Err(invalid("step_timing.min_step_samples", "must be in 2..=timing.samples_per_step"));
        }
        if st.max_step_samples < t.samples_per_step || st.max_step_samples > 4 * t.samples_per_step {
            return Err(invalid(
                "step_timing.max_step_samples",
                "must be in timing.samples_per_step..=4 timing.samples_per_step",
            ));
        }
        if st.max_advance > 4 {
            return Err(invalid("step_timing.max_advance", "at most 4"));
        }
        if !(st.obstacle_clearance.is_finite() && st.obstacle_clearance >= 0.0) {
            return Err(invalid("step_timing.obstacle_clearance", "must be finite and >= 0"));
        }
        if !(st.deviation_weight.is_finite() && st.deviation_weight >= 0.0) {
            return Err(invalid("step_timing.deviation_weight", "must be finite and >= 0"));
        }
        Ok(())
    }
}
