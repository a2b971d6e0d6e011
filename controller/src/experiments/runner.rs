//! Runs a scenario offline through the walking pattern generator as fast as it goes, with or
//! without the online dynamic filter.

use super::filtered::{zmp_error, FilteredRun};
use super::scenario::Scenario;
use crate::filter::online::{OnlineFilter, OnlineFilterError};
use crate::geometry::{Pose2, Side};
use crate::obstacles::Obstacle;
use crate::settings::{ConfigError, WpgSettings};
use crate::wpg::{Counters, Fall, InitialState, IterationReport, LandedStep, OutputSample, Wpg};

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
    /// When and why the walk was lost, if it was.
    pub fall: Option<Fall>,
    /// The generator's counters at the end of the run.
    pub counters: Counters,
}

/// Runs a scenario; `on_iteration` sees the controller after every iteration (progress, recording).
pub fn run(
    settings: &WpgSettings,
    scenario: &Scenario,
    on_iteration: impl FnMut(&Wpg, &IterationRecord),
) -> Result<RunRecord, ConfigError> {
    run_with(standing_wpg(settings, scenario)?, scenario, on_iteration)
}

/// Runs a scenario on a controller built by the caller (e.g. with another QP solver); the
/// controller must stand at the scenario's initial stance.
pub fn run_with(
    wpg: Wpg,
    scenario: &Scenario,
    on_iteration: impl FnMut(&Wpg, &IterationRecord),
) -> Result<RunRecord, ConfigError> {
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
    let initial = InitialState::standing(
        scenario.initial.x,
        scenario.initial.y,
        scenario.initial.yaw,
        settings.robot.feet_distance,
    );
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
    let settings = wpg.settings().clone();
    let (left, right) = wpg.feet();
    let period = settings.timing.replan_period;
    let sub = settings.timing.replan_substeps();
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
    rec.fall = wpg.fall().copied();
    rec.counters = wpg.counters().clone();
    Ok(rec)
}
