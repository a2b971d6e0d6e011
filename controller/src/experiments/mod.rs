//! Offline experiments: scenarios (schema, runner, figures, the filtered recording) and the push
//! sweep.

pub mod filtered;
pub mod push;
pub mod runner;
pub mod scenario;
pub mod summary;

pub use filtered::{FilteredRun, ZmpError};
pub use runner::{run, run_filtered, run_with, IterationRecord, RejectedInput, RunError, RunRecord};
pub use scenario::{Initial, Push, Scenario, TimedCommand, TimedObstacle};
pub use summary::{percentile, support_region, Summary};
