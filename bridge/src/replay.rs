//! `bridge replay`: republish a recording on Zenoh with its recorded timing.
//!
//! Messages are sent in file order at their log times (scaled by the rate), each on the key it
//! was recorded from with its recorded Zenoh encoding. Files cut short by a crash replay up to
//! their last complete chunk.

use std::collections::BTreeMap;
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

use crate::ZENOH_ENCODING_KEY;

/// What to replay and how.
#[derive(Debug, Clone)]
pub struct ReplayOptions {
    pub file: PathBuf,
    /// Speed factor; `0` sends as fast as possible.
    pub rate: f64,
    /// Only channels whose key intersects one of these key expressions (all if empty).
    pub keys: Vec<String>,
    /// Start over at the end until stopped.
    pub looped: bool,
    /// Skip the first `start` seconds of the recording.
    pub start: f64,
    /// Wait at most this long for subscribers on every replayed key before the first put.
    pub wait: Duration,
}

impl ReplayOptions {
    pub fn new(file: impl Into<PathBuf>) -> Self {
        Self { file: file.into(), rate: 1.0, keys: Vec::new(), looped: false, start: 0.0, wait: Duration::from_secs(2) }
    }
}

/// What was replayed.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct ReplayStats {
    /// Messages sent per key.
    pub channels: BTreeMap<String, u64>,
    pub messages: u64,
    /// Completed passes over the file.
    pub passes: u64,
    /// Why reading stopped before the end of the file, if it did.
    pub truncated: Option<String>,
    /// Channels left out because their topic is not a Zenoh key expression.
    pub skipped_channels: Vec<String>,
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
    #[error("zenoh: {0}")]
    Zenoh(zenoh::Error),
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
    let filters = opts
        .keys
        .iter()
        .map(|k| KeyExpr::try_from(k.clone()).map_err(|source| ReplayError::Filter { key: k.clone(), source }))
        .collect::<Result<Vec<_>, _>>()?;
    let path = &opts.file;
    let buf = std::fs::read(path).map_err(|source| ReplayError::Io { path: path.clone(), source })?;
    let mcap_err = |source| ReplayError::Mcap { path: path.clone(), source };

    // First pass: channels to publish on and the time origin.
    let mut stats = ReplayStats::default();
    let mut channels: BTreeMap<u16, Option<Publisher<'static>>> = BTreeMap::new();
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
        if channels.contains_key(&msg.channel.id) {
            continue;
        }
        let publisher = match KeyExpr::try_from(msg.channel.topic.clone()) {
            Ok(key) if filters.is_empty() || filters.iter().any(|f| f.intersects(&key)) => {
                let encoding = msg
                    .channel
                    .metadata
                    .get(ZENOH_ENCODING_KEY)
                    .map_or(Encoding::APPLICATION_JSON, |e| Encoding::from(e.as_str()));
                let publisher = session
                    .declare_publisher(key)
                    .encoding(encoding)
                    .congestion_control(CongestionControl::Block)
                    .await
                    .map_err(ReplayError::Zenoh)?;
                Some(publisher)
            }
            Ok(_) => None,
            Err(_) => {
                stats.skipped_channels.push(msg.channel.topic.clone());
                None
            }
        };
        channels.insert(msg.channel.id, publisher);
    }
    let Some(first_log_time) = first_log_time else {
        return Ok(stats);
    };
    let publishers: Vec<&Publisher<'static>> = channels.values().flatten().collect();
    if publishers.is_empty() {
        return Ok(stats);
    }

    tokio::pin!(stop);
    let wait_all = async {
        let deadline = tokio::time::Instant::now() + opts.wait;
        for p in &publishers {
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
            let Some(Some(publisher)) = channels.get(&msg.channel.id) else {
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
            *stats.channels.entry(msg.channel.topic.clone()).or_default() += 1;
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
