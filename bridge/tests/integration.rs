//! The bridge's integration tests as one test binary (one link against Zenoh and the crate
//! instead of one per file): each file is a module. `throughput.rs` stays a binary of its own:
//! it measures a sustained message rate, which the other tests' processes would share.
//!
//! One file: `cargo test --release -p bridge --test integration record_replay::`.

mod common;

mod record_replay;
mod recover;
mod replay_namespace;
mod scene;
