//! The controller's integration tests as one test binary (one link of the crate and its
//! dependencies instead of one per file): each file is a module. `qp_active_set.rs` and
//! `realtime.rs` stay binaries of their own: they count heap allocations with a global allocator,
//! which would see every other test's.
//!
//! One file: `cargo test --release -p controller --test integration golden::`.

mod common;

mod bad_input;
mod cli;
mod dynamic_filter;
mod experiments;
mod filter_scenarios;
mod golden;
mod jacobian;
mod multibody_ik;
mod multibody_model;
mod multibody_oracle;
mod online_filter;
mod properties;
mod qp_recorded;
mod qp_sparse;
mod reactive_stepping;
mod repository;
mod robots;
mod scenarios;
mod soak;
mod start_stop;
mod velocity_integral;
