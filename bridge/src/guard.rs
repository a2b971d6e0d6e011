//! The replay guard: recorded controller inputs are not republished into a namespace where a
//! live controller obeys them, unless asked to.
//!
//! `controller run` declares the Zenoh liveliness token `footfall/<robot>/alive/controller`; a
//! liveliness query for it answers whether a controller is running in that namespace now.

use std::collections::BTreeSet;
use std::time::Duration;

use footfall_link::Topic;
use zenoh::sample::SampleKind;
use zenoh::Session;

use crate::namespace::split_robot;

/// The topics a controller obeys: replaying them into a live controller drives the robot.
pub const CONTROLLER_INPUTS: [Topic; 6] =
    [Topic::VelocityCommand, Topic::Goal, Topic::Waypoints, Topic::ObstacleMap, Topic::Push, Topic::Clock];

/// How long, once a peer is connected, answers and token declarations are collected: peers found
/// by gossip connect (and send their tokens) a little after the first one.
pub const LIVELINESS_SETTLE: Duration = Duration::from_millis(1000);

/// The robot namespace of `key` if it is a controller input `footfall/<robot>/<input>`.
pub fn controller_input(key: &str) -> Option<&str> {
    Topic::parse_key(key).and_then(|(robot, topic)| CONTROLLER_INPUTS.contains(&topic).then_some(robot))
}

pub use footfall_link::controller_token;

/// The robots among `robots` whose controller token some session reachable from `session` holds.
///
/// Waits up to `wait` for a first peer (without one only this session is seen), then collects
/// for [`LIVELINESS_SETTLE`] both the answers to a liveliness query and the tokens a liveliness
/// subscriber (with history) is told about, so that a controller on a peer connected a moment
/// after the first is not missed.
pub async fn live_controllers(
    session: &Session,
    robots: &BTreeSet<String>,
    wait: Duration,
) -> Result<BTreeSet<String>, zenoh::Error> {
    let any = controller_token("*");
    let tokens = session.liveliness().declare_subscriber(&any).history(true).await?;
    let _ = footfall_link::wait_for_peers(session, wait).await;
    let deadline = tokio::time::Instant::now() + LIVELINESS_SETTLE;
    let replies = session.liveliness().get(&any).timeout(LIVELINESS_SETTLE).await?;
    let mut alive = BTreeSet::new();
    let robot_of = |key: &str| split_robot(key).map(|(r, _)| r.to_string());
    while let Ok(Ok(reply)) = tokio::time::timeout_at(deadline, replies.recv_async()).await {
        if let Ok(sample) = reply.result() {
            alive.extend(robot_of(sample.key_expr().as_str()));
        }
    }
    while let Ok(Ok(sample)) = tokio::time::timeout_at(deadline, tokens.recv_async()).await {
        if let Some(robot) = robot_of(sample.key_expr().as_str()) {
            match sample.kind() {
                SampleKind::Put => alive.insert(robot),
                SampleKind::Delete => alive.remove(&robot),
            };
        }
    }
    let _ = tokens.undeclare().await;
    Ok(alive.intersection(robots).cloned().collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn inputs_are_the_controller_inputs() {
        for key in [
            "footfall/hrp2/cmd/velocity",
            "footfall/hrp2/goal",
            "footfall/hrp2/plan/waypoints",
            "footfall/hrp2/map/obstacles",
            "footfall/sim/cmd/push",
            "footfall/sim/clock",
        ] {
            assert!(controller_input(key).is_some(), "{key}");
        }
        assert_eq!(controller_input("footfall/sim/clock"), Some("sim"));
        for key in [
            "footfall/hrp2/state",
            "footfall/hrp2/plan/footsteps",
            "footfall/hrp2/trajectory",
            "footfall/hrp2/diagnostics",
            "footfall/hrp2/joints",
            "footfall/hrp2/measured",
            "footfall/hrp2/debug/raw",
            "other/hrp2/clock",
        ] {
            assert_eq!(controller_input(key), None, "{key}");
        }
        assert_eq!(controller_token("sim"), "footfall/sim/alive/controller");
    }
}
