//! Footfall: the reactive walking pattern generator of Naveau et al., "A Reactive Walking Pattern
//! Generator Based on Nonlinear Model Predictive Control" (RA-L 2017), as a plain library.
//!
//! The library does no I/O and reads no clock for its decisions (it only times its QP solves):
//! the scenario runner and the controller node in `main.rs` are thin shells around it.
//!
//! - [`lipm`]: the template model and its preview matrices (eq. 1-3);
//! - [`schedule`]: the support schedule over the preview (eq. 4);
//! - [`formulation`]: cost, constraints and their Gauss-Newton linearisation (eq. 5-22);
//! - [`qp`]: the QP interface and its backends;
//! - [`wpg`]: the real-time iteration, starting and stopping, fallbacks and the 5 ms output;
//! - [`scenario`]: scenarios (commands, obstacles, pushes) run offline;
//! - [`multibody`], [`filter`]: the multi-body model and the dynamic filter (Sec. IV).

pub mod filter;
pub mod formulation;
pub mod geometry;
pub mod lipm;
pub mod multibody;
pub mod qp;
pub mod schedule;
pub mod settings;
pub mod swing;
pub mod wpg;
pub mod scenario;
pub mod push;
