//! Footfall bridge: record a Zenoh namespace to MCAP, replay it, inspect and recover recordings,
//! serve it live to Foxglove.
//!
//! Recordings follow the Foxglove convention: one channel per key expression, message encoding
//! `json`, schema encoding `jsonschema` with the schemas of [`footfall_link`]; keys that are not
//! Footfall topics get a channel without schema. Beside them, the Foxglove scene of [`scene`]
//! (well-known schemas, protobuf) on `/footfall/<robot>/...`. Times are nanoseconds since the
//! Unix epoch.

pub mod guard;
pub mod info;
pub mod live;
pub mod namespace;
pub mod record;
pub mod recover;
pub mod replay;
pub mod scene;

use std::time::{SystemTime, UNIX_EPOCH};

pub use footfall_link::signal::shutdown_signal;
pub use info::{read_info, ChannelInfo, FileInfo, InfoError};
pub use record::{record, ChannelStats, RecordError, RecordOptions, RecordStats, Recorder};
pub use recover::{recover, RecoverError, RecoverOptions, RecoverStats};
pub use replay::{replay, ReplayError, ReplayOptions, ReplayStats};

/// Channel metadata key holding the Zenoh encoding of the recorded samples.
pub const ZENOH_ENCODING_KEY: &str = "zenoh.encoding";

/// Nanoseconds since the Unix epoch.
pub fn now_ns() -> u64 {
    SystemTime::now().duration_since(UNIX_EPOCH).map_or(0, |d| d.as_nanos() as u64)
}
