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
//! - [`period`]: the 5 ms samples of one NMPC period (CoM, CoP, swing foot);
//! - [`plan_reference`]: the plan sampled over the next step, the dynamic filter's input;
//! - [`scenario`]: scenarios (commands, obstacles, pushes) run offline;
//! - [`multibody`], [`filter`]: the multi-body model and the dynamic filter (Sec. IV);
//! - [`online_filter`]: the dynamic filter on every NMPC iteration (Fig. 3).

pub mod filter;
pub mod formulation;
pub mod geometry;
pub mod lipm;
pub mod period;
pub mod plan_reference;
pub mod multibody;
pub mod online_filter;
pub mod qp;
pub mod schedule;
pub mod settings;
pub mod swing;
pub mod wpg;
pub mod scenario;
pub mod push;
