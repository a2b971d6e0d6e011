//! footfall-link's integration tests as one test binary: each file is a module.
//!
//! One file: `cargo test --release -p footfall-link --test integration session::`.

mod conformance;
mod no_panic;
mod session;
