//! The walking pattern generator: one real-time iteration of the Gauss-Newton SQP per NMPC sample
//! (eq. 21-22) on the [`gait::GaitState`], fallbacks and recovery, and the 5 ms output.
//!
//! - [`gait`]: the walking phase as explicit states, the schedule counters, feet, swing, CoM;
//! - [`fall`]: the fall test;
//! - [`output`]: the 5 ms samples of one period;
//! - [`report`]: what an iteration reports, and the counters;
//! - [`velocity_bias`]: offset-free velocity tracking;
//! - [`swing`]: the swing foot's polynomials;
//! - [`timing`]: step timing as a decision and the late landing adjustment.

pub mod fall;
pub mod gait;
pub mod output;
pub mod report;
pub mod swing;
pub mod timing;
pub mod velocity_bias;

pub use crate::input::InputError;
pub use fall::{Fall, FallReason};
pub use gait::{GaitState, InitialState, LandedStep, Mode};
pub use output::{OutputSample, SupportLabel};
pub use report::{Counters, FallbackReason, IterationReport};

use crate::geometry::{mean_angle, Pose2, Side};
use crate::input::{check_command, check_obstacles};
use crate::nmpc::lipm::AxisState;
use crate::nmpc::recovery::{MARGIN_PENALTY, SOFT_PENALTY};
use crate::nmpc::{Formulation, IterationData, Layout, Recovery};
use crate::obstacles::Obstacle;
use crate::qp::{
    active_set::{ActiveSetSettings, ActiveSetSolver},
    ClarabelSolver, ClarabelSparseSolver, QpProblem, QpSolution, QpSolver, QpStatus,
};
use crate::settings::{Backend, ConfigError, WpgSettings};
use gait::side_index;
use nalgebra::DVector;
use std::time::Instant;
use timing::PendingTiming;
use velocity_bias::VelocityBias;

/// Recovered after this many consecutive successful solves in safe mode.
const SAFE_MODE_RECOVERY: usize = 8;
/// Stopping waits for the feet to be side by side, or for this many steps.
const STOP_MAX_STEPS: usize = 6;

/// The walking pattern generator. Plain data: no threads, no I/O, deterministic.
pub struct Wpg {
    formulation: Formulation,
    layout: Layout,
    qp: QpProblem,
    solution: QpSolution,
    soft_qp: QpProblem,
    soft_solution: QpSolution,
    soft_solver: Box<dyn QpSolver>,
    primary: Box<dyn QpSolver>,
    secondary: Option<Box<dyn QpSolver>>,
    /// Solves the step timing candidates, so that the primary's warm start follows the QPs that
    /// are applied (with the nominal timing kept, the walk is that of fixed timing).
    timing_solver: Box<dyn QpSolver>,
    /// The last iteration's problem data, refreshed from `gait` before each build.
    data: IterationData,
    /// Current plan `U` and the shifted guess `U0`.
    u: DVector<f64>,
    u0: DVector<f64>,
    /// The state of the walk now.
    gait: GaitState,
    /// The state the last period's output (and the plan `U`) started from.
    plan_start: GaitState,
    command: [f64; 3],
    /// The last command given to [`Wpg::set_command`], before saturation.
    command_given: [f64; 3],
    velocity_bias: VelocityBias,
    /// CoM and heading over the last gait cycle (W + 1 samples, oldest first).
    com_history: Vec<[f64; 3]>,
    obstacles: Vec<Obstacle>,
    consecutive_failures: usize,
    safe_mode_successes: usize,
    safe_mode: bool,
    counters: Counters,
    output: Vec<OutputSample>,
    /// When and why the walk was lost.
    fall: Option<Fall>,
    /// Scratch for the step timing candidates: the guess and a trial plan.
    u0_saved: DVector<f64>,
    u_trial: DVector<f64>,
    /// When the state last left the plan by more than the plan knew of: an external force, or a
    /// corrected CoM state more than [`DISTURBANCE_DCM_JUMP`] off. The velocity bias does not
    /// integrate for a velocity window after it (a push is not a steady deficit).
    disturbed_at: f64,
    /// The stage of a step timing decision the next iteration solves.
    pending_timing: Option<PendingTiming>,
    /// Step timing candidates' QPs solved in this iteration.
    timing_candidates: usize,
    /// The active set of the timing stage's best candidate and its problem size, the primary's
    /// start for the same QP (empty when no candidate solved).
    best_timing_active: Vec<usize>,
    best_timing_dims: (usize, usize),
}

/// A corrected CoM state whose DCM is this far (m) from the planned one is a disturbance.
const DISTURBANCE_DCM_JUMP: f64 = 0.005;

impl Wpg {
    pub fn new(settings: WpgSettings, initial: InitialState) -> Result<Self, ConfigError> {
        settings.validate()?;
        let backend = settings.solver.backend;
        let sparse = |s: &WpgSettings| -> Box<dyn QpSolver> {
            Box::new(ClarabelSparseSolver::new(
                s.timing.horizon,
                s.timing.sample_period,
                [0, s.timing.horizon + s.timing.previewed_steps()],
            ))
        };
        let (primary, secondary): (Box<dyn QpSolver>, Option<Box<dyn QpSolver>>) = match backend {
            Backend::Clarabel => (Box::new(ClarabelSolver::new()), None),
            Backend::ClarabelSparse => (sparse(&settings), None),
            // An infeasible hot start is not repeated cold: the recovery QP follows at once, and a
            // hard QP wrongly found infeasible is solved by it with zero slack.
            Backend::ActiveSet => (
                Box::new(
                    ActiveSetSolver::with_settings(ActiveSetSettings {
                        cold_retry_infeasible: false,
                        ..Default::default()
                    })
                    .expect("valid active-set settings"),
                ),
                Some(Box::new(ClarabelSolver::new())),
            ),
        };
        let own = |s: &WpgSettings| -> Box<dyn QpSolver> {
            match backend {
                Backend::Clarabel => Box::new(ClarabelSolver::new()),
                Backend::ClarabelSparse => sparse(s),
                Backend::ActiveSet => Box::new(ActiveSetSolver::default()),
            }
        };
        let soft_solver = own(&settings);
        let timing_solver: Box<dyn QpSolver> = match backend {
            Backend::ActiveSet => Box::new(
                ActiveSetSolver::with_settings(ActiveSetSettings {
                    cold_retry_infeasible: false,
                    ..Default::default()
                })
                .expect("valid active-set settings"),
            ),
            _ => own(&settings),
        };
        Self::build(settings, initial, [primary, soft_solver, timing_solver], secondary)
    }

    /// A controller whose every QP (primary and recovery) is solved by `solver` (no secondary).
    pub fn with_solver(
        settings: WpgSettings,
        initial: InitialState,
        solver: impl Fn() -> Box<dyn QpSolver>,
    ) -> Result<Self, ConfigError> {
        Self::build(settings, initial, [solver(), solver(), solver()], None)
    }

    /// `solvers`: the primary, the recovery's and the step timing candidates'.
    fn build(
        settings: WpgSettings,
        initial: InitialState,
        solvers: [Box<dyn QpSolver>; 3],
        secondary: Option<Box<dyn QpSolver>>,
    ) -> Result<Self, ConfigError> {
        let [primary, soft_solver, timing_solver] = solvers;
        settings.validate()?;
        if !initial.is_finite() {
            return Err(ConfigError::Invalid { key: "initial".into(), reason: "non-finite initial state".into() });
        }
        let formulation = Formulation::new(&settings);
        let pb = formulation.problem();
        let layout = pb.layout;
        let qp = pb.new_qp();
        let solution = QpSolution::new(qp.n(), qp.m());
        let soft_qp = pb.new_recovery_qp();
        let soft_solution = QpSolution::new(soft_qp.n(), soft_qp.m());
        let gait = GaitState::standing(&initial, &settings.timing);
        let n = settings.timing.horizon;
        let window = settings.velocity_window();
        let com = [gait.com[0][0], gait.com[1][0]];
        let data = IterationData {
            schedule: gait.schedule(&settings.timing, layout.nf),
            com_x: gait.com[0],
            com_y: gait.com[1],
            support: gait.support_pose(),
            support_side: gait.support,
            other: gait.other_pose(),
            velocity_ref: vec![[0.0; 2]; n],
            command: [0.0; 3],
            past_com: vec![com; window],
            obstacles: Vec::with_capacity(settings.obstacles.max_obstacles),
            pin_first_step: false,
            phase: 0,
        };
        let nv = layout.variables();
        Ok(Self {
            formulation,
            layout,
            qp,
            solution,
            soft_qp,
            soft_solution,
            soft_solver,
            primary,
            secondary,
            timing_solver,
            data,
            u: DVector::zeros(nv),
            u0: DVector::zeros(nv),
            gait,
            plan_start: gait,
            command: [0.0; 3],
            command_given: [0.0; 3],
            velocity_bias: VelocityBias::default(),
            com_history: vec![[com[0], com[1], mean_angle(initial.left.yaw, initial.right.yaw)]; window + 1],
            obstacles: Vec::with_capacity(settings.obstacles.max_obstacles),
            consecutive_failures: 0,
            safe_mode_successes: 0,
            safe_mode: false,
            counters: Counters::default(),
            output: vec![OutputSample::default(); settings.timing.replan_substeps()],
            fall: None,
            u0_saved: DVector::zeros(nv),
            u_trial: DVector::zeros(nv),
            disturbed_at: f64::NEG_INFINITY,
            pending_timing: None,
            timing_candidates: 0,
            best_timing_active: Vec::with_capacity(4 * nv),
            best_timing_dims: (0, 0),
        })
    }

    /// The settings (the formulation's: there is one copy).
    pub fn settings(&self) -> &WpgSettings {
        &self.formulation.problem().settings
    }
    /// The walking phase of the gait state (what the mode machine runs on).
    pub fn mode(&self) -> Mode {
        self.gait.mode
    }
    /// The mode as reported (iterations, the node's `state` and `diagnostics`): `Stopping` from
    /// the moment the command is zero, while the gait state is still walking its last steps.
    pub fn reported_mode(&self) -> Mode {
        match self.gait.mode {
            Mode::Starting | Mode::Walking if self.command_is_zero() => Mode::Stopping,
            m => m,
        }
    }
    pub fn time(&self) -> f64 {
        self.gait.t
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
        (self.gait.com[0], self.gait.com[1])
    }
    pub fn feet(&self) -> (Pose2, Pose2) {
        (self.gait.feet[0], self.gait.feet[1])
    }
    pub fn support(&self) -> (Side, Pose2) {
        (self.gait.support, self.gait.support_pose())
    }
    /// The state of the walk now.
    pub fn gait(&self) -> &GaitState {
        &self.gait
    }
    /// The state the last period's output, and the plan `U`, started from.
    pub fn plan_start(&self) -> &GaitState {
        &self.plan_start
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
    /// When and why the walk was lost (`None` while it goes on).
    pub fn fall(&self) -> Option<&Fall> {
        self.fall.as_ref()
    }

    /// The offset-free correction currently added to the linear command (robot frame).
    pub fn velocity_bias(&self) -> [f64; 2] {
        self.velocity_bias.bias
    }

    /// Previewed steps of the current plan (shifted to the next iteration) with their side and
    /// touchdown time.
    pub fn planned_steps(&self) -> impl Iterator<Item = (Side, Pose2, f64)> + '_ {
        let tm = &self.settings().timing;
        let (period, n, sps) = (tm.sample_period, tm.horizon, tm.samples_per_step);
        // Within a sample the next boundary is nearer than a period.
        let since_boundary = self.gait.phase as f64 * tm.replan_period;
        let walking = matches!(self.gait.mode, Mode::Walking | Mode::Starting);
        // At a sample boundary the shifted guess; within a sample the plan keeps its steps.
        let plan = if self.gait.phase == 0 { &self.u0 } else { &self.u };
        let first = self.gait.double_support + self.gait.remaining;
        // A step that lands past the preview is only the shift's guess: the QP has not placed it.
        let at = move |j: usize| first + if j == 0 { 0 } else { self.gait.next_step_samples + (j - 1) * sps };
        (0..self.layout.nf).filter(move |&j| walking && at(j) + 1 < n).map(move |j| {
            let land = at(j) as f64 * period - since_boundary;
            (self.gait.step_side(j), self.layout.step(plan, j), self.gait.t + land)
        })
    }

    /// Sets the robot-frame reference velocity `[vx, vy, wz]` (the paper's input), saturated to
    /// `limits` (counted in `saturated_commands`); true if it was saturated. A non-finite command,
    /// or one beyond twice a limit, is refused and the previous one stays.
    pub fn set_command(&mut self, cmd: [f64; 3]) -> Result<bool, InputError> {
        match check_command(cmd, &self.settings().limits) {
            Ok((c, saturated)) => {
                // Counted once per command given, not per iteration it is given again.
                if saturated && cmd != self.command_given {
                    self.counters.saturated_commands += 1;
                }
                self.command_given = cmd;
                self.command = c;
                Ok(saturated)
            }
            Err(e) => {
                self.counters.rejected_commands += 1;
                Err(e)
            }
        }
    }

    /// Replaces the obstacle set. Refused (and the old set kept) if an obstacle is malformed, covers
    /// the current support foot, or there are more than the QP has rows for.
    pub fn set_obstacles(&mut self, obstacles: &[Obstacle]) -> Result<(), InputError> {
        let o = &self.settings().obstacles;
        if let Err(e) = check_obstacles(obstacles, o.max_obstacles, self.gait.support_pose(), o.security_margin) {
            self.counters.rejected_obstacles += 1;
            return Err(e);
        }
        self.obstacles.clear();
        self.obstacles.extend_from_slice(obstacles);
        Ok(())
    }

    fn command_is_zero(&self) -> bool {
        self.command.iter().all(|v| v.abs() < 1e-9)
    }

    /// Mode changes decided at the start of an iteration.
    fn update_mode(&mut self) {
        let timing = self.formulation.problem().settings.timing;
        let commanded = !self.command_is_zero();
        let g = &mut self.gait;
        match g.mode {
            Mode::Standing | Mode::Stopping if commanded => {
                // At rest, swing first the foot on the side of the motion; still moving (a restart
                // while stopping), support on the foot nearer the capture point, where the CoM goes.
                let [_, vy, wz] = self.command;
                let mut first_swing =
                    if vy > 1e-9 || (vy.abs() <= 1e-9 && wz > 1e-9) { Side::Left } else { Side::Right };
                let w_inv = self.formulation.problem().preview.h_over_g.sqrt();
                let [cx, cy] = g.com;
                let (xi_x, xi_y) = (cx[0] + w_inv * cx[1], cy[0] + w_inv * cy[1]);
                let moving = cx[1].hypot(cy[1]) > 0.02;
                if moving {
                    let d = |f: &Pose2| (f.x - xi_x).hypot(f.y - xi_y);
                    first_swing = if d(&g.feet[0]) < d(&g.feet[1]) { Side::Right } else { Side::Left };
                }
                g.start_walking(first_swing, &timing);
            }
            Mode::Stopping => {
                let [cx, cy] = g.com;
                let at_rest = cx[1].abs().max(cy[1].abs()) < 1e-3 && cx[2].abs().max(cy[2].abs()) < 1e-2;
                if at_rest {
                    g.mode = Mode::Standing;
                }
            }
            _ => {}
        }
        if matches!(g.mode, Mode::Standing | Mode::Stopping) {
            g.hold_double_support(&timing);
        }
    }

    /// Within one velocity window of a disturbance (`disturbed_at`).
    fn recently_disturbed(&self) -> bool {
        let s = self.settings();
        self.gait.t < self.disturbed_at + s.velocity_window() as f64 * s.timing.sample_period
    }

    /// Integrates the velocity bias once per iteration (walking on fresh QP solutions only).
    fn update_velocity_bias(&mut self) {
        if self.gait.phase != 0 {
            return;
        }
        let s = &self.formulation.problem().settings;
        // The history holds the velocity window: a disturbance in it is not integrated.
        let active = self.gait.mode == Mode::Walking
            && !self.safe_mode
            && self.consecutive_failures == 0
            && !self.recently_disturbed();
        self.velocity_bias.update(
            self.command,
            s.gains.velocity_integral,
            s.timing.sample_period,
            &self.com_history,
            active,
        );
    }

    /// Refreshes the iteration data from the gait state, the command and the obstacles.
    fn prepare(&mut self) {
        let pb = self.formulation.problem();
        let s = &pb.settings;
        let (n, period) = (s.timing.horizon, s.timing.sample_period);
        let effective = if self.safe_mode || matches!(self.gait.mode, Mode::Standing | Mode::Stopping) {
            [0.0; 3]
        } else {
            let lim = &s.limits;
            let ([vx, vy, wz], b) = (self.command, self.velocity_bias.bias);
            [(vx + b[0]).clamp(-lim.vx_max, lim.vx_max), (vy + b[1]).clamp(-lim.vy_max, lim.vy_max), wz]
        };
        let g = &self.gait;
        let d = &mut self.data;
        d.schedule = g.schedule(&s.timing, self.layout.nf);
        [d.com_x, d.com_y] = g.com;
        d.support = g.support_pose();
        d.support_side = g.support;
        d.other = g.other_pose();
        for (p, h) in d.past_com.iter_mut().zip(&self.com_history[1..]) {
            *p = [h[0], h[1]];
        }
        d.command = effective;
        let heading = g.heading();
        for i in 0..n {
            let psi = heading + effective[2] * (i + 1) as f64 * period;
            let (sn, c) = psi.sin_cos();
            d.velocity_ref[i] = [c * effective[0] - sn * effective[1], sn * effective[0] + c * effective[1]];
        }
        d.obstacles.clear();
        d.obstacles.extend_from_slice(&self.obstacles);
        // Step 0 is pinned near touchdown: with step timing adaptation once its landing is within
        // `swing.landing_freeze` (the swing bounds limit it before), else `solver.pin_samples`.
        let near_touchdown = if s.step_timing.adapt {
            g.time_to_touchdown(&s.timing) <= s.swing.landing_freeze + 1e-9
        } else {
            g.remaining <= s.solver.pin_samples
        };
        d.pin_first_step = g.mode == Mode::Walking && g.double_support == 0 && near_touchdown;
        // Pinned within a sample: where the last plan put it, not the boundary's guess.
        if d.pin_first_step && g.phase != 0 {
            let last = self.layout.step(&self.u, 0);
            self.layout.set_step(&mut self.u0, 0, last);
        }
        d.phase = g.phase;
        // Unseen steps start at their nominal place.
        for j in 0..self.layout.nf {
            if d.schedule.samples_in_step(j) == 0 {
                let nom = pb.nominal_step(d, &self.u0, j);
                self.layout.set_step(&mut self.u0, j, nom);
            }
        }
    }

    /// Solves this iteration's QP into `u`: the primary backend, then the secondary one, then the
    /// recovery QP with softened rows; if none solves, `u` keeps the previous plan (shifted at a
    /// sample boundary).
    fn solve_iteration(&mut self, feasible: bool) -> (QpStatus, &'static str, Option<FallbackReason>) {
        let mut status = if feasible {
            self.primary.solve(&self.qp, &mut self.solution)
        } else {
            self.counters.known_infeasible += 1;
            QpStatus::Infeasible
        };
        let mut backend = self.primary.name();
        if status != QpStatus::Solved {
            self.counters.primary_failures += 1;
        }
        // The secondary backend for a numerical failure or an iteration limit of the primary; an
        // infeasible QP goes to the recovery at once (Clarabel took 3-4 ms to say infeasible too).
        if matches!(status, QpStatus::IterationLimit | QpStatus::NumericalFailure) {
            if let Some(sec) = self.secondary.as_mut() {
                self.counters.secondary_solves += 1;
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
            self.formulation.problem().soften(&self.qp, &mut self.soft_qp, [MARGIN_PENALTY, SOFT_PENALTY], level);
            // From the active set of the last QP that solved (the plan this one corrects).
            if let Some((ids, from)) = self.primary.active_set() {
                self.soft_solver.seed_active_set(ids, from, (self.soft_qp.n(), self.soft_qp.m()));
            }
            let soft = self.soft_solver.solve(&self.soft_qp, &mut self.soft_solution);
            self.solution.iterations += self.soft_solution.iterations;
            if soft == QpStatus::Solved && self.soft_solution.x.iter().all(|v| v.is_finite()) {
                let slack = self.soft_solution.x[n].max(self.soft_solution.x[n + 1]).max(0.0);
                self.counters.soft_recoveries += 1;
                self.u.copy_from(&self.u0);
                self.u += &self.soft_solution.x.rows(0, n);
                let slack_um = (slack * 1e6).min(u32::MAX as f64) as u32;
                let reason = FallbackReason::SoftRecovery { slack_um, reach_relaxed: level == Recovery::RelaxAll };
                return (status, self.soft_solver.name(), Some(reason));
            }
        }
        // Nothing solved: the shifted plan at a sample boundary, else the last plan (the same samples).
        if self.gait.phase == 0 {
            self.u.copy_from(&self.u0);
        }
        let reason = if status == QpStatus::Solved {
            FallbackReason::NonFiniteSolution
        } else {
            FallbackReason::QpFailed(status)
        };
        (status, backend, Some(reason))
    }

    /// Safe mode after repeated fallbacks (a soft recovery counts as one): the reference velocity
    /// goes to zero until enough consecutive solves succeed.
    fn count_outcome(&mut self, fallback: Option<FallbackReason>) {
        // Thresholds in NMPC samples, whatever the re-planning period.
        let per_sample = self.settings().timing.replans_per_sample();
        match fallback {
            None => {
                self.consecutive_failures = 0;
                if self.safe_mode {
                    self.safe_mode_successes += 1;
                    if self.safe_mode_successes >= SAFE_MODE_RECOVERY * per_sample {
                        self.safe_mode = false;
                    }
                }
            }
            Some(_) => {
                self.consecutive_failures += 1;
                self.safe_mode_successes = 0;
                if self.consecutive_failures >= self.settings().solver.max_consecutive_fallbacks * per_sample {
                    self.safe_mode = true;
                }
                self.counters.fallbacks += 1;
            }
        }
        if self.safe_mode {
            self.counters.safe_mode_iterations += 1;
        }
        self.counters.iterations += 1;
    }

    /// One NMPC iteration: solve, apply the first jerk for one period with the 5 ms output, advance.
    /// `forces` holds an external force on the CoM (N) for each output sample of the period (may be empty).
    pub fn step(&mut self, forces: &[[f64; 2]]) -> IterationReport {
        if self.gait.mode == Mode::Fallen {
            return self.hold();
        }
        self.update_mode();
        self.update_velocity_bias();
        let started = Instant::now();
        let adapt = self.settings().step_timing.adapt;
        // The timing candidates once per sample (`step_timing.decide`), and after an iteration
        // that fell back; a decision's later stage at the next iteration.
        let decide = self.pending_timing.is_some()
            || (self.gait.phase == 0 && self.timing_decision_due())
            || self.consecutive_failures > 0;
        // False when no timing candidate solved and the planned timing's QP, the iteration's, was
        // found infeasible: it goes to the recovery at once.
        let mut feasible = true;
        self.timing_candidates = 0;
        if adapt && decide && self.gait.swinging() && self.clear_of_obstacles() {
            feasible = self.choose_step_timing();
        } else {
            self.pending_timing = None;
        }
        self.prepare();
        self.formulation.build_qp(&self.data, &self.u0, &mut self.qp);
        if adapt && !self.bound_landing() {
            self.counters.landing_limit_exceeded += 1;
        }
        let (status, backend, fallback) = self.solve_iteration(feasible);
        let solve_us = started.elapsed().as_secs_f64() * 1e6;
        self.count_outcome(fallback);
        let (report_mode, report_remaining) = (self.reported_mode(), self.gait.remaining);
        self.emit_output(forces);
        let boundary = self.gait.phase + 1 == self.settings().timing.replans_per_sample();
        let landed = self.advance();
        // Real-time iteration: the QPs are linearised about the guess of the last sample boundary
        // (the shifted plan); within a sample each re-plan is one Gauss-Newton step from it with
        // the state of now, and the guess moves on at the next boundary.
        if boundary {
            self.shift(landed.is_some());
        }
        self.detect_fall();
        IterationReport {
            t: self.gait.t - self.settings().timing.replan_period,
            mode: report_mode,
            backend,
            qp_status: status,
            qp_iterations: self.solution.iterations,
            solve_us,
            fallback,
            safe_mode: self.safe_mode,
            remaining: report_remaining,
            landed,
            timing_candidates: self.timing_candidates,
        }
    }

    fn emit_output(&mut self, forces: &[[f64; 2]]) {
        self.plan_start = self.gait;
        let s = &self.formulation.problem().settings;
        let hg = self.formulation.problem().preview.h_over_g;
        let jerk = [self.u[self.layout.jerk_x(0)], self.u[self.layout.jerk_y(0)]];
        let target = self.layout.step(&self.u, 0);
        let step_time = self.gait.step_time(&s.timing);
        if forces.iter().any(|f| f[0] != 0.0 || f[1] != 0.0) {
            self.disturbed_at = self.gait.t;
        }
        let end = output::sample_period(&self.gait, step_time, s, hg, jerk, target, forces, &mut self.output);
        self.gait.com = end.com;
        self.gait.swing = end.swing;
    }

    /// Advances time and the schedule; handles touchdown and stopping.
    fn advance(&mut self) -> Option<LandedStep> {
        let timing = self.formulation.problem().settings.timing;
        self.gait.t += timing.replan_period;
        self.gait.phase += 1;
        if self.gait.phase < timing.replans_per_sample() {
            return None;
        }
        self.gait.phase = 0;
        let h = self.com_history.len();
        self.com_history.copy_within(1..h, 0);
        let [cx, cy] = self.gait.com;
        self.com_history[h - 1] = [cx[0], cy[0], self.gait.heading()];
        if !self.gait.tick() {
            return None;
        }
        let side = self.gait.support.other();
        let mut pose = self.layout.step(&self.u, 0);
        if !pose.is_finite() {
            pose = self.gait.feet[side_index(side)];
        }
        let landed = self.gait.land(pose, &timing);
        if self.command_is_zero() && !self.safe_mode {
            self.gait.steps_since_stop_request += 1;
            let (from, d) = (landed.from, self.settings().robot.feet_distance);
            let rel = from.to_local([pose.x, pose.y]);
            let side_by_side =
                rel[0].abs() < 0.06 && (rel[1].abs() - d).abs() < 0.05 && (pose.yaw - from.yaw).abs() < 0.05;
            // Slow on average over the velocity window (the sway at touchdown is not motion).
            let (first, last) = (self.com_history[1], self.com_history[h - 1]);
            let window = (h - 1) as f64 * timing.sample_period;
            let slow = (last[0] - first[0]).hypot(last[1] - first[1]) / window < 0.05;
            let steps = self.gait.steps_since_stop_request;
            if (side_by_side && slow && steps >= 1) || steps >= STOP_MAX_STEPS {
                self.gait.mode = Mode::Stopping;
                self.gait.double_support = timing.horizon;
            }
        } else {
            self.gait.steps_since_stop_request = 0;
        }
        Some(landed)
    }

    /// Shifts the plan by one sample (and one step after a touchdown) into the next guess `U0`:
    /// jerks by one sample, the last repeated; after a touchdown the steps by one, and the new
    /// last step mirrors the last pair in the frame of its second step (`docs/formulation.md`).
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
            let (a, b) = if nf >= 2 {
                (l.step(&self.u, nf - 2), l.step(&self.u, nf - 1))
            } else {
                (self.gait.other_pose(), l.step(&self.u, 0))
            };
            let rel = b.to_local([a.x, a.y]);
            let c = b.to_world([-rel[0], rel[1]]);
            l.set_step(&mut self.u0, nf - 1, Pose2::new(c[0], c[1], 2.0 * b.yaw - a.yaw));
        }
    }

    /// Takes a new stance while standing: the feet and the CoM (at rest) where `initial` puts them,
    /// as [`Wpg::new`] would, keeping the time, the settings, the obstacles and the counters. For a
    /// robot whose feet are no longer where the plan left them (it stopped on its own while the
    /// link was down). Refused, and the state kept, unless standing, or if `initial` is not finite.
    pub fn restand(&mut self, initial: &InitialState) -> Result<(), InputError> {
        if self.gait.mode != Mode::Standing {
            return Err(InputError::NotStanding { mode: self.gait.mode.as_str() });
        }
        if !initial.is_finite() {
            return Err(InputError::NonFiniteStance);
        }
        let t = self.gait.t;
        self.gait = GaitState::standing(initial, &self.formulation.problem().settings.timing);
        self.gait.t = t;
        self.plan_start = self.gait;
        self.u.fill(0.0);
        self.u0.fill(0.0);
        self.velocity_bias = VelocityBias::default();
        let (c, yaw) = (self.gait.com, mean_angle(initial.left.yaw, initial.right.yaw));
        self.com_history.fill([c[0][0], c[1][0], yaw]);
        self.consecutive_failures = 0;
        self.pending_timing = None;
        self.best_timing_active.clear();
        self.disturbed_at = f64::NEG_INFINITY;
        Ok(())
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
        let omega = self.settings().robot.omega();
        let [cx, cy] = self.gait.com;
        let jump = (x[0] - cx[0] + (x[1] - cx[1]) / omega).hypot(y[0] - cy[0] + (y[1] - cy[1]) / omega);
        if jump > DISTURBANCE_DCM_JUMP {
            self.disturbed_at = self.gait.t;
        }
        self.gait.com = [x, y];
        if let Some(now) = self.com_history.last_mut() {
            now[0] = x[0];
            now[1] = y[0];
        }
        Ok(())
    }
}
