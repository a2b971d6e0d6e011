//! The NMPC of the paper: the template model, the schedule, the decision vector, the cost and
//! constraints, their assembly into one Gauss-Newton QP, and the recovery QP.
//!
//! Data flows one way: [`lipm`] and [`schedule`] know nothing of the rest, [`layout`] indexes the
//! vector, [`cost`] and [`constraints`] fill their parts from the [`problem::Problem`], and
//! [`formulation::Formulation`] assembles them. See `docs/formulation.md`.

pub mod constraints;
pub mod cost;
pub mod formulation;
pub mod layout;
pub mod lipm;
pub mod problem;
pub mod recovery;
pub mod schedule;

pub use formulation::Formulation;
pub use layout::{Layout, RowLayout};
pub use problem::{IterationData, Problem};
pub use recovery::Recovery;
