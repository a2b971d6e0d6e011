//! Footfall: the reactive walking pattern generator of Naveau et al., "A Reactive Walking Pattern
//! Generator Based on Nonlinear Model Predictive Control" (RA-L 2017), as a plain library.
//!
//! The library knows nothing of Zenoh, files or clocks: the scenario runner and the controller
//! node in `main.rs` are thin shells around it.

pub mod qp;
pub mod multibody;
pub mod filter;
