//! Scenarios: an initial stance, a timed sequence of velocity commands, obstacles and pushes,
//! run offline through the walking pattern generator as fast as it goes.

use crate::filter::{FilterOutput, ReferenceSample};
use crate::formulation::Obstacle;
use crate::geometry::{ConvexPolygon, Pose2, Side};
use crate::multibody::Model;
use crate::online_filter::{OnlineFilter, OnlineFilterError};
use crate::settings::{ConfigError, WpgSettings};
use crate::wpg::{InitialState, IterationReport, LandedStep, OutputSample, SupportLabel, Wpg};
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
            if !(p.t.is_finite() && p.t >= 0.0 && p.duration.is_finite() && p.duration > 0.0 && p.force.iter().all(|f| f.is_finite())) {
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
        self.obstacle.iter().filter(|o| o.t <= t + 1e-9).map(|o| Obstacle { x: o.x, y: o.y, radius: o.radius }).collect()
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

/// One NMPC iteration as recorded by the runner.
#[derive(Debug, Clone)]
pub struct IterationRecord {
    pub report: IterationReport,
    pub command: [f64; 3],
    /// Planned steps after this iteration: side, pose, touchdown time.
    pub plan: Vec<(Side, Pose2, f64)>,
}

/// An input the controller refused during the run.
#[derive(Debug, Clone, PartialEq)]
pub struct RejectedInput {
    pub t: f64,
    pub what: String,
}

/// Everything a run produced.
#[derive(Debug, Clone, Default)]
pub struct RunRecord {
    pub samples: Vec<OutputSample>,
    pub iterations: Vec<IterationRecord>,
    pub steps: Vec<LandedStep>,
    pub rejected: Vec<RejectedInput>,
    /// Obstacles in force at the end of the run.
    pub obstacles: Vec<Obstacle>,
    pub initial: Option<(Pose2, Pose2)>,
}

/// Runs a scenario; `on_iteration` sees the controller after every iteration (progress, recording).
pub fn run(settings: &WpgSettings, scenario: &Scenario, on_iteration: impl FnMut(&Wpg, &IterationRecord)) -> Result<RunRecord, ConfigError> {
    run_with(standing_wpg(settings, scenario)?, scenario, on_iteration)
}

/// Runs a scenario on a controller built by the caller (e.g. with another QP solver); the
/// controller must stand at the scenario's initial stance.
pub fn run_with(wpg: Wpg, scenario: &Scenario, on_iteration: impl FnMut(&Wpg, &IterationRecord)) -> Result<RunRecord, ConfigError> {
    run_loop(wpg, scenario, |_| Ok::<(), ConfigError>(()), on_iteration)
}

/// Runs a scenario with the dynamic filter online (`online_filter`): every NMPC iteration filters
/// the plan's reference over one step and keeps the first period of the correction (and, with
/// `filter.reinitialise_nmpc`, re-initialises the NMPC from it).
pub fn run_filtered(
    settings: &WpgSettings,
    scenario: &Scenario,
    online: &mut OnlineFilter,
    on_iteration: impl FnMut(&Wpg, &IterationRecord),
) -> Result<(RunRecord, FilteredRun), RunError> {
    let mut filtered = FilteredRun::default();
    let rec = run_loop(
        standing_wpg(settings, scenario)?,
        scenario,
        |wpg| {
            online.update(wpg)?;
            filtered.record(online.reference(), online.output(), online.kept(), online.filter().model());
            Ok::<(), RunError>(())
        },
        on_iteration,
    )?;
    filtered.error_before = zmp_error(&filtered.zmp_ref, &filtered.zmp_before);
    filtered.error_after = zmp_error(&filtered.zmp_ref, &filtered.zmp_after);
    Ok((rec, filtered))
}

/// A filtered run that could not go on.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum RunError {
    #[error(transparent)]
    Config(#[from] ConfigError),
    #[error(transparent)]
    Filter(#[from] OnlineFilterError),
}

fn standing_wpg(settings: &WpgSettings, scenario: &Scenario) -> Result<Wpg, ConfigError> {
    let initial = InitialState::standing(scenario.initial.x, scenario.initial.y, scenario.initial.yaw, settings.robot.feet_distance);
    Wpg::new(settings.clone(), initial)
}

/// The scenario loop; `after_step` may adjust the controller after each iteration's output.
fn run_loop<E: From<ConfigError>>(
    mut wpg: Wpg,
    scenario: &Scenario,
    mut after_step: impl FnMut(&mut Wpg) -> Result<(), E>,
    mut on_iteration: impl FnMut(&Wpg, &IterationRecord),
) -> Result<RunRecord, E> {
    scenario.validate()?;
    let settings = wpg.settings.clone();
    let (left, right) = wpg.feet();
    let period = settings.timing.sample_period;
    let sub = settings.timing.substeps();
    let dt = period / sub as f64;
    let iterations = (scenario.duration / period).round() as usize;
    let mut rec = RunRecord { initial: Some((left, right)), ..Default::default() };
    rec.samples.reserve(iterations * sub);
    let mut forces = vec![[0.0; 2]; sub];
    let mut last_command = None;
    let mut last_obstacles: Option<Vec<Obstacle>> = None;
    for k in 0..iterations {
        let t = k as f64 * period;
        let cmd = scenario.command_at(t);
        if last_command != Some(cmd) {
            last_command = Some(cmd);
            if let Err(e) = wpg.set_command(cmd) {
                rec.rejected.push(RejectedInput { t, what: e.to_string() });
            }
        }
        let obstacles = scenario.obstacles_at(t);
        if last_obstacles.as_ref() != Some(&obstacles) {
            if let Err(e) = wpg.set_obstacles(&obstacles) {
                rec.rejected.push(RejectedInput { t, what: e.to_string() });
            }
            last_obstacles = Some(obstacles);
        }
        for (s, f) in forces.iter_mut().enumerate() {
            *f = scenario.force_at(t + (s + 1) as f64 * dt);
        }
        let report = wpg.step(&forces);
        if let Some(l) = report.landed {
            rec.steps.push(l);
        }
        rec.samples.extend_from_slice(wpg.output());
        after_step(&mut wpg)?;
        let record = IterationRecord { report, command: wpg.command(), plan: wpg.planned_steps().collect() };
        on_iteration(&wpg, &record);
        rec.iterations.push(record);
    }
    rec.obstacles = wpg.obstacles().to_vec();
    Ok(rec)
}

/// Figures of a run (what `summary.json` holds).
#[derive(Debug, Clone, Default, Serialize)]
pub struct Summary {
    pub scenario: String,
    pub duration: f64,
    pub distance_walked: f64,
    pub mean_velocity: f64,
    pub steps: usize,
    /// Smallest `|f - c| - (R + m)` over landed steps and obstacles (null without obstacles).
    pub min_obstacle_clearance: Option<f64>,
    /// Worst CoP excursion outside its support region over the 5 ms samples (m, <= 0 inside).
    pub max_cop_violation: f64,
    /// Worst landed step outside the reachable polygon of its support (m, <= 0 inside).
    pub max_reach_violation: f64,
    /// Worst `|yaw change| - theta_max` over landed steps (rad).
    pub max_yaw_violation: f64,
    pub max_constraint_violation: f64,
    pub iterations: usize,
    pub fallbacks: usize,
    pub fallback_reasons: Vec<(String, usize)>,
    pub backends: Vec<(String, usize)>,
    pub solve_us_median: f64,
    pub solve_us_p99: f64,
    pub solve_us_max: f64,
    pub rejected_inputs: usize,
    pub non_finite_values: usize,
}

/// Percentile by nearest rank of an unsorted slice.
pub fn percentile(values: &[f64], q: f64) -> f64 {
    if values.is_empty() {
        return f64::NAN;
    }
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    let idx = ((q * v.len() as f64).ceil() as usize).clamp(1, v.len()) - 1;
    v[idx]
}

/// CoP region at an output sample: the support foot's box, or the hull of both boxes in double support.
pub fn support_region(settings: &WpgSettings, s: &OutputSample) -> ConvexPolygon {
    let b = ConvexPolygon::centred_box(settings.support_polygon.half_length, settings.support_polygon.half_width);
    let pose = |f: &[f64; 4]| Pose2::new(f[0], f[1], f[3]);
    match s.support.unwrap_or(SupportLabel::Double) {
        SupportLabel::Left => b.placed(&pose(&s.left)),
        SupportLabel::Right => b.placed(&pose(&s.right)),
        SupportLabel::Double => {
            let (l, r) = (b.placed(&pose(&s.left)), b.placed(&pose(&s.right)));
            let mut pts = [[0.0; 2]; 8];
            pts[..4].copy_from_slice(l.vertices());
            pts[4..].copy_from_slice(r.vertices());
            ConvexPolygon::hull_of(&pts).unwrap_or(l)
        }
    }
}

impl Summary {
    pub fn of(settings: &WpgSettings, scenario: &Scenario, rec: &RunRecord) -> Self {
        let mut s = Summary { scenario: scenario.name.clone(), duration: scenario.duration, ..Default::default() };
        let mut prev: Option<[f64; 3]> = None;
        for o in &rec.samples {
            if let Some(p) = prev {
                s.distance_walked += ((o.com[0] - p[0]).powi(2) + (o.com[1] - p[1]).powi(2)).sqrt();
            }
            prev = Some(o.com);
            let vals = o.com.iter().chain(&o.com_vel).chain(&o.com_acc).chain(&o.cop).chain(&o.left).chain(&o.right);
            s.non_finite_values += vals.filter(|v| !v.is_finite()).count();
            s.max_cop_violation = s.max_cop_violation.max(support_region(settings, o).signed_violation(o.cop));
        }
        if rec.samples.is_empty() {
            s.max_cop_violation = 0.0;
        }
        s.mean_velocity = s.distance_walked / scenario.duration;
        s.steps = rec.steps.len();
        let reach = ConvexPolygon::from_vertices(&settings.reachability.vertices).expect("validated");
        let margin = settings.obstacles.security_margin;
        s.max_reach_violation = f64::NEG_INFINITY;
        s.max_yaw_violation = f64::NEG_INFINITY;
        for st in &rec.steps {
            let poly = if st.side == Side::Right { reach } else { reach.mirrored() };
            s.max_reach_violation = s.max_reach_violation.max(poly.signed_violation(st.from.to_local([st.pose.x, st.pose.y])));
            s.max_yaw_violation = s.max_yaw_violation.max((st.pose.yaw - st.from.yaw).abs() - settings.reachability.theta_max);
        }
        let obstacles = &scenario.obstacle;
        if !obstacles.is_empty() {
            let mut clearance = f64::INFINITY;
            for st in &rec.steps {
                for o in obstacles.iter().filter(|o| o.t <= st.t) {
                    clearance = clearance.min(((st.pose.x - o.x).powi(2) + (st.pose.y - o.y).powi(2)).sqrt() - (o.radius + margin));
                }
            }
            s.min_obstacle_clearance = clearance.is_finite().then_some(clearance);
        }
        if rec.steps.is_empty() {
            s.max_reach_violation = 0.0;
            s.max_yaw_violation = 0.0;
        }
        let obstacle_violation = s.min_obstacle_clearance.map(|c| (-c).max(0.0)).unwrap_or(0.0);
        s.max_constraint_violation = s.max_cop_violation.max(s.max_reach_violation).max(s.max_yaw_violation).max(obstacle_violation).max(0.0);
        s.iterations = rec.iterations.len();
        let mut reasons: Vec<(String, usize)> = Vec::new();
        let mut backends: Vec<(String, usize)> = Vec::new();
        let mut times = Vec::with_capacity(rec.iterations.len());
        for it in &rec.iterations {
            times.push(it.report.solve_us);
            if let Some(f) = it.report.fallback {
                s.fallbacks += 1;
                let d = f.describe();
                match reasons.iter_mut().find(|(r, _)| *r == d) {
                    Some(e) => e.1 += 1,
                    None => reasons.push((d, 1)),
                }
            }
            let b = it.report.backend.to_string();
            match backends.iter_mut().find(|(r, _)| *r == b) {
                Some(e) => e.1 += 1,
                None => backends.push((b, 1)),
            }
        }
        s.fallback_reasons = reasons;
        s.backends = backends;
        s.solve_us_median = percentile(&times, 0.5);
        s.solve_us_p99 = percentile(&times, 0.99);
        s.solve_us_max = times.iter().copied().fold(0.0, f64::max);
        s.rejected_inputs = rec.rejected.len();
        s
    }
}

/// A run with the dynamic filter of Sec. IV online: per 5 ms sample, the reference ZMP, the
/// multi-body ZMP before and after correction, the corrected CoM and the whole-body trajectory.
#[derive(Debug, Clone, Default)]
pub struct FilteredRun {
    pub t: Vec<f64>,
    pub zmp_ref: Vec<[f64; 2]>,
    pub zmp_before: Vec<[f64; 2]>,
    pub zmp_after: Vec<[f64; 2]>,
    pub corrected_com: Vec<[f64; 3]>,
    pub q: Vec<nalgebra::DVector<f64>>,
    pub qdot: Vec<nalgebra::DVector<f64>>,
    pub joint_names: Vec<String>,
    pub error_before: ZmpError,
    pub error_after: ZmpError,
    pub ik_failures: usize,
    /// The first IK failure kept, for the report.
    pub first_ik_failure: Option<String>,
}

/// RMS and largest distance between the reference ZMP and the multi-body ZMP (m).
#[derive(Debug, Clone, Copy, Default, Serialize)]
pub struct ZmpError {
    pub rms: f64,
    pub max: f64,
}

fn zmp_error(a: &[[f64; 2]], b: &[[f64; 2]]) -> ZmpError {
    let d: Vec<f64> = a.iter().zip(b).map(|(p, q)| (p[0] - q[0]).hypot(p[1] - q[1])).collect();
    let n = d.len().max(1) as f64;
    ZmpError { rms: (d.iter().map(|x| x * x).sum::<f64>() / n).sqrt(), max: d.iter().copied().fold(0.0, f64::max) }
}

impl FilteredRun {
    /// Appends the first `kept` samples of one filtered window.
    fn record(&mut self, reference: &[ReferenceSample], out: &FilterOutput, kept: usize, model: &Model) {
        let kept = kept.min(reference.len());
        for fail in out.ik_failures.iter().filter(|f| f.sample < kept) {
            self.ik_failures += 1;
            if self.first_ik_failure.is_none() {
                let joint = fail.status.joint_name(model).map(|j| format!(" at {j}")).unwrap_or_default();
                self.first_ik_failure = Some(format!("t = {:.3} s, pass {}: {:?}{joint}", reference[fail.sample].t, fail.pass, fail.status));
            }
        }
        for (i, r) in reference.iter().enumerate().take(kept) {
            self.t.push(r.t);
            self.zmp_ref.push(r.zmp);
            self.zmp_before.push(out.zmp_mb_before[i]);
            self.zmp_after.push(out.zmp_mb_after[i]);
            self.corrected_com.push(out.corrected_com[i]);
            self.q.push(out.q[i].clone());
            self.qdot.push(out.qdot[i].clone());
        }
        if self.joint_names.is_empty() {
            self.joint_names = out.joint_names.clone();
        }
    }
}
