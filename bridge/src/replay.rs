//! `bridge replay`: republish a recording on Zenoh with its recorded timing.
//!
//! Messages are sent in file order at their log times (scaled by the rate), each on the key it
//! was recorded from (or that key moved to another robot namespace) with its recorded Zenoh
//! encoding. Controller inputs are withheld from namespaces with a live controller unless asked
//! (see [`crate::guard`]). Files cut short by a crash replay up to their last complete chunk.

use std::collections::{BTreeMap, BTreeSet};
use std::future::Future;
use std::path::PathBuf;
use std::time::Duration;

use mcap::read::{MessageStream, Options};
use serde::Serialize;
use zenoh::bytes::Encoding;
use zenoh::key_expr::KeyExpr;
use zenoh::pubsub::Publisher;
use zenoh::qos::CongestionControl;
use zenoh::Session;

use crate::guard::{controller_input, controller_token, live_controllers};
use crate::namespace::{check_robot, remap, InvalidRobot};
use crate::ZENOH_ENCODING_KEY;

/// What to replay and how.
#[derive(Debug, Clone)]
pub struct ReplayOptions {
    pub file: PathBuf,
    /// Speed factor; `0` sends as fast as possible.
    pub rate: f64,
    /// Only channels whose recorded key intersects one of these key expressions (all if empty).
    pub keys: Vec<String>,
    /// Start over at the end until stopped.
    pub looped: bool,
    /// Skip the first `start` seconds of the recording.
    pub start: f64,
    /// Wait at most this long for peers, then for subscribers on every replayed key, before the
    /// first put.
    pub wait: Duration,
    /// Republish `footfall/<recorded robot>/<suffix>` on `footfall/<robot>/<suffix>`; other keys
    /// unchanged. `None`: the recorded keys.
    pub robot: Option<String>,
    /// Replay controller inputs (see [`crate::guard`]) even into a namespace with a live
    /// controller.
    pub allow_inputs: bool,
}

impl ReplayOptions {
    pub fn new(file: impl Into<PathBuf>) -> Self {
        Self {
            file: file.into(),
            rate: 1.0,
            keys: Vec::new(),
            looped: false,
            start: 0.0,
            wait: Duration::from_secs(2),
            robot: None,
            allow_inputs: false,
        }
    }
}

/// What was replayed.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct ReplayStats {
    /// Messages sent per key (the key published on, after `robot` remapping).
    pub channels: BTreeMap<String, u64>,
    pub messages: u64,
    /// Completed passes over the file.
    pub passes: u64,
    /// Why reading stopped before the end of the file, if it did.
    pub truncated: Option<String>,
    /// Channels left out because their topic is not a Zenoh key expression.
    pub skipped_channels: Vec<String>,
    /// Robot namespaces in which a live controller was found before the replay.
    pub live_controllers: Vec<String>,
    /// Controller-input keys not replayed because a live controller obeys them.
    pub withheld: Vec<String>,
}

/// Why replay failed.
#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    #[error("cannot read {path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error("{path} is not a readable MCAP file: {source}")]
    Mcap { path: PathBuf, source: mcap::McapError },
    #[error("invalid key filter {key:?}: {source}")]
    Filter { key: String, source: zenoh::Error },
    #[error("invalid rate {0}: expected a finite number >= 0")]
    Rate(f64),
    #[error("invalid start {0}: expected a finite number >= 0")]
    Start(f64),
    #[error("--robot: {0}")]
    Robot(#[from] InvalidRobot),
    #[error("cannot ask whether a controller is alive on {key}: {source}")]
    Liveliness { key: String, source: zenoh::Error },
    #[error("zenoh: {0}")]
    Zenoh(zenoh::Error),
}

/// A recorded channel to replay.
struct Planned {
    key: KeyExpr<'static>,
    encoding: Encoding,
}

/// Replays `opts.file` on `session` until the end (or forever with `looped`) or until `stop`.
pub async fn replay(
    session: &Session,
    opts: &ReplayOptions,
    stop: impl Future<Output = ()>,
) -> Result<ReplayStats, ReplayError> {
    if !(opts.rate.is_finite() && opts.rate >= 0.0) {
        return Err(ReplayError::Rate(opts.rate));
    }
    if !(opts.start.is_finite() && opts.start >= 0.0) {
        return Err(ReplayError::Start(opts.start));
    }
    if let Some(robot) = &opts.robot {
        check_robot(robot)?;
    }
    let filters = opts
        .keys
        .iter()
        .map(|k| KeyExpr::try_from(k.clone()).map_err(|source| ReplayError::Filter { key: k.clone(), source }))
        .collect::<Result<Vec<_>, _>>()?;
    let path = &opts.file;
    let buf = std::fs::read(path).map_err(|source| ReplayError::Io { path: path.clone(), source })?;
    let mcap_err = |source| ReplayError::Mcap { path: path.clone(), source };

    // First pass: channels to publish on, their keys after remapping, and the time origin.
    let mut stats = ReplayStats::default();
    let mut planned: BTreeMap<u16, Option<Planned>> = BTreeMap::new();
    let mut first_log_time = None;
    for msg in MessageStream::new_with_options(&buf, Options::IgnoreEndMagic.into()).map_err(mcap_err)? {
        let msg = match msg {
            Ok(m) => m,
            Err(e) => {
                stats.truncated = Some(e.to_string());
                break;
            }
        };
        first_log_time.get_or_insert(msg.log_time);
        if planned.contains_key(&msg.channel.id) {
            continue;
        }
        let topic = &msg.channel.topic;
        let target = KeyExpr::try_from(topic.clone())
            .and_then(|recorded| Ok((recorded, KeyExpr::try_from(remap(topic, opts.robot.as_deref()))?)));
        let plan = match target {
            Ok((recorded, key)) if filters.is_empty() || filters.iter().any(|f| f.intersects(&recorded)) => {
                let encoding = msg
                    .channel
                    .metadata
                    .get(ZENOH_ENCODING_KEY)
                    .map_or(Encoding::APPLICATION_JSON, |e| Encoding::from(e.as_str()));
                Some(Planned { key, encoding })
            }
            Ok(_) => None,
            // The Foxglove scene is built from the raw channels, not replayed.
            Err(_) if msg.channel.schema.as_ref().is_some_and(|s| s.name.starts_with("foxglove.")) => None,
            Err(_) => {
                stats.skipped_channels.push(topic.clone());
                None
            }
        };
        planned.insert(msg.channel.id, plan);
    }
    let Some(first_log_time) = first_log_time else {
        return Ok(stats);
    };
    if planned.values().all(Option::is_none) {
        return Ok(stats);
    }

    tokio::pin!(stop);
    let deadline = tokio::time::Instant::now() + opts.wait;
    if !opts.allow_inputs {
        let guarded = async { withhold_inputs_of_live_controllers(session, &mut planned, &mut stats, opts.wait).await };
        tokio::select! {
            _ = &mut stop => return Ok(stats),
            r = guarded => r?,
        }
    }

    let mut channels: BTreeMap<u16, Publisher<'static>> = BTreeMap::new();
    for (&id, plan) in &planned {
        if let Some(Planned { key, encoding }) = plan {
            let publisher = session
                .declare_publisher(key.clone())
                .encoding(encoding.clone())
                .congestion_control(CongestionControl::Block)
                .await
                .map_err(ReplayError::Zenoh)?;
            channels.insert(id, publisher);
        }
    }
    if channels.is_empty() {
        return Ok(stats);
    }

    let wait_all = async {
        for p in channels.values() {
            let left = deadline.saturating_duration_since(tokio::time::Instant::now());
            if footfall_link::wait_for_subscribers(p, left).await.is_err() {
                break;
            }
        }
    };
    tokio::select! {
        _ = &mut stop => return Ok(stats),
        _ = wait_all => {}
    }

    let origin_ns = first_log_time.saturating_add((opts.start * 1e9) as u64);
    loop {
        let wall_origin = tokio::time::Instant::now();
        for msg in MessageStream::new_with_options(&buf, Options::IgnoreEndMagic.into()).map_err(mcap_err)? {
            let Ok(msg) = msg else { break };
            if msg.log_time < origin_ns {
                continue;
            }
            let Some(publisher) = channels.get(&msg.channel.id) else {
                continue;
            };
            if opts.rate > 0.0 {
                let at = wall_origin + Duration::from_secs_f64((msg.log_time - origin_ns) as f64 * 1e-9 / opts.rate);
                tokio::select! {
                    _ = &mut stop => return Ok(stats),
                    _ = tokio::time::sleep_until(at) => {}
                }
            } else if stats.messages % 256 == 0 && tokio::time::timeout(Duration::ZERO, &mut stop).await.is_ok() {
                return Ok(stats);
            }
            publisher.put(msg.data.into_owned()).await.map_err(ReplayError::Zenoh)?;
            stats.messages += 1;
            *stats.channels.entry(publisher.key_expr().to_string()).or_default() += 1;
        }
        stats.passes += 1;
        if !opts.looped {
            return Ok(stats);
        }
        if tokio::time::timeout(Duration::ZERO, &mut stop).await.is_ok() {
            return Ok(stats);
        }
    }
}

/// Asks, for every namespace the replay would send controller inputs into, whether a controller
/// is alive there (see [`live_controllers`]); drops those inputs from `planned` and says so on
/// stderr.
async fn withhold_inputs_of_live_controllers(
    session: &Session,
    planned: &mut BTreeMap<u16, Option<Planned>>,
    stats: &mut ReplayStats,
    wait: Duration,
) -> Result<(), ReplayError> {
    let robots: BTreeSet<String> =
        planned.values().flatten().filter_map(|p| controller_input(p.key.as_str())).map(str::to_string).collect();
    if robots.is_empty() {
        return Ok(());
    }
    let alive = live_controllers(session, &robots, wait)
        .await
        .map_err(|source| ReplayError::Liveliness { key: controller_token("*"), source })?;
    for robot in alive {
        let mut withheld = Vec::new();
        for plan in planned.values_mut() {
            if plan.as_ref().is_some_and(|p| controller_input(p.key.as_str()) == Some(robot.as_str())) {
                withheld.push(plan.take().expect("checked").key.to_string());
            }
        }
        withheld.sort();
        eprintln!(
            "bridge replay: a controller is alive in footfall/{robot}/ ({}): not replaying its inputs {}; \
             pass --allow-inputs to replay them anyway, or --robot NAME to replay into another namespace",
            controller_token(&robot),
            withheld.join(", ")
        );
        stats.live_controllers.push(robot);
        stats.withheld.extend(withheld);
    }
    Ok(())
}
