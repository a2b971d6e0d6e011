//! Settings of the active-set solver.

use thiserror::Error;

/// A settings value out of its domain; the message names the field.
#[derive(Debug, Error, Clone, PartialEq)]
#[error("invalid active-set setting `{field}`: {reason}")]
pub struct ActiveSetSettingsError {
    pub field: &'static str,
    pub reason: String,
}

/// Settings of [`ActiveSetSolver`](super::ActiveSetSolver).
///
/// Violations are scaled per row: a row `lo <= a'x <= hi` is violated when
/// `lo - a'x > tol * (1 + max(|lo|, |a|_1 |x|_inf))` (likewise for `hi`), bounds with `|a|_1 = 1`.
#[derive(Debug, Clone, PartialEq)]
pub struct ActiveSetSettings {
    /// Largest number of active-set changes (one constraint added or dropped) per attempt; a hot
    /// start that fails is followed by a cold attempt with the same budget. Default 1000.
    pub max_iterations: usize,
    /// Largest scaled violation of a row or bound accepted as feasible. Default `1e-9`.
    pub feasibility_tol: f64,
    /// Largest scaled stationarity residual `|Hx + g + A'y + z|_inf / (1 + max(|Hx|, |g|, |A'y|, |z|))`
    /// accepted before reporting `Solved`; a guard against a broken factorisation. Default `1e-7`.
    pub stationarity_tol: f64,
    /// Start from the previous solve's active set (hot start). Default `true`.
    pub warm_start: bool,
    /// Repeat a hot start that ended `Infeasible` cold. Default `true`; off where a QP only ranks
    /// alternatives (the step timing candidates), to bound the time an infeasible one costs.
    pub cold_retry_infeasible: bool,
}

impl Default for ActiveSetSettings {
    fn default() -> Self {
        Self {
            max_iterations: 1000,
            feasibility_tol: 1e-9,
            stationarity_tol: 1e-7,
            warm_start: true,
            cold_retry_infeasible: true,
        }
    }
}

impl ActiveSetSettings {
    /// Checks every field: `max_iterations >= 1`, tolerances finite and in `(0, 1)`.
    pub fn validate(&self) -> Result<(), ActiveSetSettingsError> {
        if self.max_iterations == 0 {
            return Err(ActiveSetSettingsError { field: "max_iterations", reason: "must be at least 1".into() });
        }
        for (field, v) in [("feasibility_tol", self.feasibility_tol), ("stationarity_tol", self.stationarity_tol)] {
            if !(v.is_finite() && v > 0.0 && v < 1.0) {
                return Err(ActiveSetSettingsError { field, reason: format!("must be in (0, 1), got {v}") });
            }
        }
        Ok(())
    }
}
