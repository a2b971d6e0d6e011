//! What an iteration reports: its outcome, why it fell back, and the counters over the run.

use super::gait::{LandedStep, Mode};
use crate::qp::QpStatus;

/// Why an iteration did not apply a fresh QP solution.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum FallbackReason {
    /// The QP did not solve (its status says why): the shifted previous plan is applied.
    QpFailed(QpStatus),
    /// The QP "solved" but its solution was not finite.
    NonFiniteSolution,
    /// The QP did not solve; the recovery QP with softened rows (`docs/recovery.md`) did, with this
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
    /// Step timing candidates' QPs solved in this iteration (at most `step_timing.max_advance + 2`
    /// when the NMPC re-plans within a sample).
    pub timing_candidates: usize,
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
    /// Commands beyond a limit (within twice it) saturated to it.
    pub saturated_commands: u64,
    pub rejected_obstacles: u64,
    /// Iterations whose step timing differed from the schedule's (step timing adaptation).
    pub timing_changes: u64,
    /// Iterations that solved the step timing candidates (`step_timing.decide`).
    pub timing_decisions: u64,
    /// Iterations where the swing foot's current motion alone broke `swing.max_speed` or
    /// `max_acceleration` by touchdown, so its landing kept the previous plan's.
    pub landing_limit_exceeded: u64,
    /// Falls detected (at most one: the generator stops planning).
    pub falls: u64,
    /// QPs handed to the secondary backend (after an iteration limit or a numerical failure of
    /// the primary; an infeasible QP goes to the recovery at once).
    pub secondary_solves: u64,
    /// Iterations whose QP went to the recovery without being solved again: no step timing
    /// candidate solved, and the planned timing's QP, the same, was found infeasible.
    pub known_infeasible: u64,
}
