//! Footfall: the reactive walking pattern generator of Naveau et al., "A Reactive Walking Pattern
//! Generator Based on Nonlinear Model Predictive Control" (RA-L 2017), as a plain library.
//!
//! The library does no I/O and reads no clock for its decisions (it only times its QP solves):
//! the scenario runner and the controller node in `main.rs` are thin shells around it. Where
//! each equation and concern lives: `docs/README.md`.
//!
//! - [`nmpc`]: the template model, schedule, decision vector, cost, constraints, recovery QP;
//! - [`qp`]: the QP interface and its backends;
//! - [`wpg`]: the real-time iteration on the gait state, fallbacks and the 5 ms output;
//! - [`filter`]: the plan reference and the dynamic filter (Sec. IV), online;
//! - [`multibody`]: the multi-body model from URDF, kinematics, IK, RNEA;
//! - [`experiments`]: scenarios run offline and the push sweep;
//! - [`input`], [`obstacles`], [`geometry`], [`settings`]: input checks, obstacle geometry,
//!   poses and polygons, the validated configuration.

pub mod experiments;
pub mod filter;
pub mod geometry;
pub mod input;
pub mod multibody;
pub mod nmpc;
pub mod obstacles;
pub mod qp;
pub mod settings;
pub mod wpg;
