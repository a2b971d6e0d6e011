//! Footfall messages, key expressions, Zenoh session arguments and the shutdown signal.
//!
//! The JSON Schemas in `config/schemas/` are the definition of every message; the types in
//! [`messages`] mirror them (the conformance test `tests/conformance.rs` checks both agree).
//! Payloads are JSON (Zenoh encoding `application/json`) on `footfall/<robot>/<suffix>`.

pub mod messages;
pub mod signal;
mod zenoh_args;

use std::fmt;
use std::str::FromStr;

pub use messages::*;
pub use zenoh_args::{
    wait_for_peers, wait_for_peers_blocking, wait_for_subscribers, ConfigError, Mode, WaitError, ZenohArgs,
};

/// First chunk of every Footfall key expression.
pub const KEY_PREFIX: &str = "footfall";
/// Robot name used when none is given.
pub const DEFAULT_ROBOT: &str = "hrp2";
/// MCAP schema encoding of the schemas (Foxglove convention).
pub const SCHEMA_ENCODING: &str = "jsonschema";
/// MCAP message encoding of the payloads.
pub const MESSAGE_ENCODING: &str = "json";

/// The liveliness token a controller declares while it runs: `footfall/<robot>/alive/controller`.
pub fn controller_token(robot: &str) -> String {
    format!("{KEY_PREFIX}/{robot}/alive/controller")
}

/// A Footfall topic: key suffix, schema name and schema text.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Topic {
    VelocityCommand,
    Goal,
    Waypoints,
    ObstacleMap,
    State,
    FootstepPlan,
    Trajectory,
    Diagnostics,
    Clock,
    Push,
    Joints,
    Measured,
}

impl Topic {
    pub const ALL: [Topic; 12] = [
        Topic::VelocityCommand,
        Topic::Goal,
        Topic::Waypoints,
        Topic::ObstacleMap,
        Topic::State,
        Topic::FootstepPlan,
        Topic::Trajectory,
        Topic::Diagnostics,
        Topic::Clock,
        Topic::Push,
        Topic::Joints,
        Topic::Measured,
    ];

    /// Key suffix below `footfall/<robot>/`, e.g. `cmd/velocity`.
    pub fn suffix(self) -> &'static str {
        match self {
            Topic::VelocityCommand => "cmd/velocity",
            Topic::Goal => "goal",
            Topic::Waypoints => "plan/waypoints",
            Topic::ObstacleMap => "map/obstacles",
            Topic::State => "state",
            Topic::FootstepPlan => "plan/footsteps",
            Topic::Trajectory => "trajectory",
            Topic::Diagnostics => "diagnostics",
            Topic::Clock => "clock",
            Topic::Push => "cmd/push",
            Topic::Joints => "joints",
            Topic::Measured => "measured",
        }
    }

    /// Schema name, also the file stem in `config/schemas/`, e.g. `velocity_command`.
    pub fn schema_name(self) -> &'static str {
        match self {
            Topic::VelocityCommand => "velocity_command",
            Topic::Goal => "goal",
            Topic::Waypoints => "waypoints",
            Topic::ObstacleMap => "obstacle_map",
            Topic::State => "robot_state",
            Topic::FootstepPlan => "footstep_plan",
            Topic::Trajectory => "trajectory",
            Topic::Diagnostics => "diagnostics",
            Topic::Clock => "clock",
            Topic::Push => "push",
            Topic::Joints => "joints",
            Topic::Measured => "measured_state",
        }
    }

    /// The JSON Schema (draft 2020-12) of this topic's messages.
    pub fn schema_text(self) -> &'static str {
        match self {
            Topic::VelocityCommand => {
                include_str!("../../../config/schemas/velocity_command.schema.json")
            }
            Topic::Goal => include_str!("../../../config/schemas/goal.schema.json"),
            Topic::Waypoints => include_str!("../../../config/schemas/waypoints.schema.json"),
            Topic::ObstacleMap => include_str!("../../../config/schemas/obstacle_map.schema.json"),
            Topic::State => include_str!("../../../config/schemas/robot_state.schema.json"),
            Topic::FootstepPlan => {
                include_str!("../../../config/schemas/footstep_plan.schema.json")
            }
            Topic::Trajectory => include_str!("../../../config/schemas/trajectory.schema.json"),
            Topic::Diagnostics => include_str!("../../../config/schemas/diagnostics.schema.json"),
            Topic::Clock => include_str!("../../../config/schemas/clock.schema.json"),
            Topic::Push => include_str!("../../../config/schemas/push.schema.json"),
            Topic::Joints => include_str!("../../../config/schemas/joints.schema.json"),
            Topic::Measured => include_str!("../../../config/schemas/measured_state.schema.json"),
        }
    }

    /// `footfall/<robot>/<suffix>`.
    pub fn key_expr(self, robot: &str) -> String {
        format!("{KEY_PREFIX}/{robot}/{}", self.suffix())
    }

    /// The topic whose suffix is `suffix`.
    pub fn from_suffix(suffix: &str) -> Option<Topic> {
        Topic::ALL.into_iter().find(|t| t.suffix() == suffix)
    }

    /// Splits a concrete key `footfall/<robot>/<suffix>` into robot and topic.
    pub fn parse_key(key: &str) -> Option<(&str, Topic)> {
        let rest = key.strip_prefix(KEY_PREFIX)?.strip_prefix('/')?;
        let (robot, suffix) = rest.split_once('/')?;
        if robot.is_empty() {
            return None;
        }
        Some((robot, Topic::from_suffix(suffix)?))
    }
}

impl fmt::Display for Topic {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.suffix())
    }
}

impl FromStr for Topic {
    type Err = UnknownTopic;

    /// Parses a key suffix (`cmd/velocity`) or a schema name (`velocity_command`).
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Topic::ALL
            .into_iter()
            .find(|t| t.suffix() == s || t.schema_name() == s)
            .ok_or_else(|| UnknownTopic(s.to_string()))
    }
}

/// A string that names no Footfall topic.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown topic {0:?}")]
pub struct UnknownTopic(pub String);

/// `footfall/<robot>/**`: every Footfall topic of one robot.
pub fn robot_key_expr(robot: &str) -> String {
    format!("{KEY_PREFIX}/{robot}/**")
}

/// Why a payload was rejected. Decoding never panics.
#[derive(Debug, thiserror::Error)]
pub enum DecodeError {
    #[error("{schema}: payload is not valid JSON: {source}")]
    Json { schema: &'static str, source: serde_json::Error },
    #[error("{schema}: payload has the wrong shape: {source}")]
    Shape { schema: &'static str, source: serde_json::Error },
    #[error("{schema}: {source}")]
    Invalid { schema: &'static str, source: Invalid },
}

impl DecodeError {
    /// The [`Invalid`] value, if the payload parsed but failed validation.
    pub fn invalid(&self) -> Option<&Invalid> {
        match self {
            DecodeError::Invalid { source, .. } => Some(source),
            _ => None,
        }
    }
}

/// Why a message could not be encoded.
#[derive(Debug, thiserror::Error)]
pub enum EncodeError {
    #[error("{schema}: {source}")]
    Invalid { schema: &'static str, source: Invalid },
    #[error("{schema}: {source}")]
    Json { schema: &'static str, source: serde_json::Error },
}

/// Parses and validates a JSON payload as `M`.
pub fn decode<M: Message>(payload: &[u8]) -> Result<M, DecodeError> {
    let schema = M::TOPIC.schema_name();
    let msg: M = serde_json::from_slice(payload).map_err(|source| match source.classify() {
        serde_json::error::Category::Data => DecodeError::Shape { schema, source },
        _ => DecodeError::Json { schema, source },
    })?;
    msg.validate(Path::Root).map_err(|source| DecodeError::Invalid { schema, source })?;
    Ok(msg)
}

/// Parses and validates a payload received on `topic`.
pub fn decode_any(topic: Topic, payload: &[u8]) -> Result<AnyMessage, DecodeError> {
    AnyMessage::decode(topic, payload)
}

/// Validates `msg` and serialises it to JSON (non-finite numbers are refused, not sent as `null`).
pub fn encode<M: Message>(msg: &M) -> Result<Vec<u8>, EncodeError> {
    let schema = M::TOPIC.schema_name();
    msg.validate(Path::Root).map_err(|source| EncodeError::Invalid { schema, source })?;
    serde_json::to_vec(msg).map_err(|source| EncodeError::Json { schema, source })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_round_trip() {
        for t in Topic::ALL {
            let key = t.key_expr(DEFAULT_ROBOT);
            assert_eq!(Topic::parse_key(&key), Some((DEFAULT_ROBOT, t)));
            assert_eq!(t.suffix().parse::<Topic>().unwrap(), t);
            assert_eq!(t.schema_name().parse::<Topic>().unwrap(), t);
            let schema: serde_json::Value = serde_json::from_str(t.schema_text()).unwrap();
            assert_eq!(schema["$id"], format!("footfall/{}", t.schema_name()));
        }
        assert_eq!(Topic::State.key_expr("talos"), "footfall/talos/state");
        assert_eq!(Topic::parse_key("footfall/hrp2/unknown"), None);
        assert_eq!(Topic::parse_key("footfall//state"), None);
        assert_eq!(Topic::parse_key("other/hrp2/state"), None);
    }

    #[test]
    fn errors_name_the_problem() {
        let bad_json = decode::<Clock>(b"{\"header\": ").unwrap_err();
        assert!(matches!(bad_json, DecodeError::Json { .. }), "{bad_json}");
        let shape = decode::<Clock>(br#"{"header":{"stamp":0,"frame":"w","seq":0}}"#).unwrap_err();
        assert!(matches!(shape, DecodeError::Shape { .. }) && shape.to_string().contains("`t`"), "{shape}");
        let radius = decode::<ObstacleMap>(
            br#"{"header":{"stamp":0,"frame":"world","seq":0},"circles":[{"x":0,"y":0,"radius":1},{"x":0,"y":0,"radius":-1}],"polygons":[]}"#,
        )
        .unwrap_err();
        assert_eq!(radius.to_string(), "obstacle_map: circles[1].radius = -1 is out of range: expected > 0");
        let huge = decode::<Clock>(br#"{"header":{"stamp":0,"frame":"w","seq":0},"t":1e400}"#).unwrap_err();
        assert!(!matches!(huge, DecodeError::Json { .. }) || huge.to_string().contains("number"), "{huge}");
    }

    #[test]
    fn encode_refuses_non_finite() {
        let clock = Clock { header: Header::new(0.0, "world", 0), t: f64::NAN };
        let err = encode(&clock).unwrap_err();
        assert_eq!(err.to_string(), "clock: t is not finite (NaN)");
    }

    #[test]
    fn numbers_decode_to_the_double_their_text_names() {
        // Values seen 1 ulp off with serde_json's default parser.
        for x in [3.540841534474292e-17_f64, 2.830347134099306e-17] {
            let json = format!(r#"{{"header":{{"stamp":0,"frame":"w","seq":0}},"t":{x:e}}}"#);
            let t = decode::<Clock>(json.as_bytes()).unwrap().t;
            assert_eq!(t.to_bits(), x.to_bits(), "{json} gave {t:e}");
        }
    }

    #[test]
    fn convexity() {
        let poly = Polygon::from_xy;
        assert!(poly(&[[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]).is_convex());
        assert!(poly(&[[0.0, 1.0], [1.0, 1.0], [1.0, 0.0], [0.0, 0.0]]).is_convex());
        assert!(poly(&[[0.0, 0.0], [0.5, 0.0], [1.0, 0.0], [0.0, 1.0]]).is_convex());
        assert!(!poly(&[[0.0, 0.0], [2.0, 0.0], [1.0, 0.5], [2.0, 2.0], [0.0, 2.0]]).is_convex());
        assert!(!poly(&[[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]]).is_convex());
        let star: Vec<[f64; 2]> = (0..5)
            .map(|i| {
                let a = std::f64::consts::TAU * (2 * i) as f64 / 5.0;
                [a.cos(), a.sin()]
            })
            .collect();
        assert!(!poly(&star).is_convex());
        assert!(!poly(&[[0.0, 0.0], [1.0, 0.0]]).is_convex());
    }
}
