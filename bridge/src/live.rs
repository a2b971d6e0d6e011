//! `bridge serve`: the scene of [`crate::scene`] live, on a Foxglove WebSocket server
//! (subprotocol `foxglove.sdk.v1`, default `ws://localhost:8765`).
//!
//! Zenoh callbacks decode each sample, feed the scene builder and log its outputs to the
//! server's channels at once (no queue: the scene is a few microseconds per message). A channel
//! is advertised when its first message is built; a client that subscribes later first gets the
//! channel's last message, so the map and footprints show without waiting for the next ones.

use std::collections::HashMap;
use std::future::Future;
use std::sync::{Arc, Mutex};

use footfall_link::Topic;
use foxglove::websocket::{ChannelView, Client, ServerListener};
use foxglove::{Context, PartialMetadata, RawChannel, WebSocketServer, WebSocketServerHandle};
use zenoh::key_expr::KeyExpr;
use zenoh::pubsub::Subscriber;
use zenoh::sample::Sample;
use zenoh::Session;

use crate::now_ns;
use crate::scene::{Output, SceneBuilder, SceneOptions};

/// Default port of Foxglove's WebSocket connection.
pub const DEFAULT_PORT: u16 = 8765;

/// What to serve and where.
#[derive(Debug, Clone)]
pub struct LiveOptions {
    /// Key expressions to subscribe to.
    pub keys: Vec<String>,
    pub host: String,
    /// TCP port; 0 picks a free one ([`LiveView::port`]).
    pub port: u16,
    pub scene: SceneOptions,
}

impl LiveOptions {
    pub fn new(keys: Vec<String>) -> Self {
        Self { keys, host: "127.0.0.1".into(), port: DEFAULT_PORT, scene: SceneOptions::default() }
    }
}

/// Why the live view could not start.
#[derive(Debug, thiserror::Error)]
pub enum LiveError {
    #[error("cannot start the Foxglove WebSocket server on {host}:{port}: {source}")]
    Server { host: String, port: u16, source: foxglove::FoxgloveError },
    #[error("invalid key expression {key:?}: {source}")]
    Key { key: String, source: zenoh::Error },
    #[error("cannot subscribe to {key}: {source}")]
    Subscribe { key: String, source: zenoh::Error },
    #[error("no key expression to serve")]
    NoKeys,
}

/// Channels by topic, each with its last message (for late subscribers).
#[derive(Default)]
struct Channels {
    by_topic: HashMap<String, Arc<RawChannel>>,
    last: HashMap<u64, (Vec<u8>, u64)>,
}

struct State {
    ctx: Arc<Context>,
    scene: SceneBuilder,
    channels: Channels,
    messages: u64,
}

impl State {
    fn publish(&mut self, out: Output, ns: u64) {
        let channel = match self.channels.by_topic.get(&out.topic) {
            Some(c) => c.clone(),
            None => {
                let built = self
                    .ctx
                    .channel_builder(out.topic.clone())
                    .message_encoding(crate::scene::Foxglove::message_encoding())
                    .schema(out.message.schema())
                    .build_raw();
                let Ok(c) = built else { return };
                self.channels.by_topic.insert(out.topic.clone(), c.clone());
                c
            }
        };
        let data = out.message.encode();
        channel.log_with_meta(&data, PartialMetadata { log_time: Some(ns) });
        self.channels.last.insert(u64::from(channel.id()), (data, ns));
        self.messages += 1;
    }
}

/// Sends a channel's last message to the client that just subscribed to it.
struct Replay(Arc<Mutex<State>>);

impl ServerListener for Replay {
    fn on_subscribe(&self, client: Client, channel: ChannelView) {
        let id = u64::from(channel.id());
        let last = {
            let state = self.0.lock().expect("live state lock");
            let raw = state.channels.by_topic.values().find(|c| u64::from(c.id()) == id).cloned();
            raw.zip(state.channels.last.get(&id).cloned())
        };
        // Without a sink id the message would go to every client.
        if let (Some((raw, (data, ns))), Some(sink)) = (last, client.sink_id()) {
            raw.log_with_meta_to_sink(&data, PartialMetadata { log_time: Some(ns) }, Some(sink));
        }
    }
}

/// A running live view.
pub struct LiveView {
    subscribers: Vec<Subscriber<()>>,
    server: WebSocketServerHandle,
    state: Arc<Mutex<State>>,
}

impl LiveView {
    /// Starts the server, then subscribes to every key of `opts`.
    pub async fn start(session: &Session, opts: &LiveOptions) -> Result<LiveView, LiveError> {
        if opts.keys.is_empty() {
            return Err(LiveError::NoKeys);
        }
        let keys = opts
            .keys
            .iter()
            .map(|k| KeyExpr::try_from(k.clone()).map_err(|source| LiveError::Key { key: k.clone(), source }))
            .collect::<Result<Vec<_>, _>>()?;
        let ctx = Context::new();
        let state = Arc::new(Mutex::new(State {
            ctx: ctx.clone(),
            scene: SceneBuilder::new(opts.scene.clone()),
            channels: Channels::default(),
            messages: 0,
        }));
        let server = WebSocketServer::new()
            .name(concat!("footfall-bridge ", env!("CARGO_PKG_VERSION")))
            .context(&ctx)
            .bind(opts.host.clone(), opts.port)
            .listener(Arc::new(Replay(state.clone())))
            .start()
            .await
            .map_err(|source| LiveError::Server { host: opts.host.clone(), port: opts.port, source })?;
        let mut subscribers = Vec::with_capacity(keys.len());
        for (i, key) in keys.iter().enumerate() {
            let earlier: Vec<KeyExpr<'static>> = keys[..i].to_vec();
            let state = state.clone();
            let sub = session
                .declare_subscriber(key.clone())
                .callback(move |sample: Sample| {
                    let ns = now_ns();
                    if earlier.iter().any(|k| k.intersects(sample.key_expr())) {
                        return;
                    }
                    let Some((robot, topic)) = Topic::parse_key(sample.key_expr().as_str()) else { return };
                    let Ok(msg) = footfall_link::decode_any(topic, &sample.payload().to_bytes()) else { return };
                    let mut state = state.lock().expect("live state lock");
                    for out in state.scene.on_message(robot, &msg, ns) {
                        state.publish(out, ns);
                    }
                })
                .await
                .map_err(|source| LiveError::Subscribe { key: key.to_string(), source })?;
            subscribers.push(sub);
        }
        Ok(LiveView { subscribers, server, state })
    }

    /// The server's TCP port.
    pub fn port(&self) -> u16 {
        self.server.port()
    }

    /// Foxglove messages sent so far.
    pub fn messages(&self) -> u64 {
        self.state.lock().expect("live state lock").messages
    }

    /// Unsubscribes and shuts the server down; returns the messages sent.
    pub async fn stop(self) -> u64 {
        for sub in self.subscribers {
            let _ = sub.undeclare().await;
        }
        let sent = self.state.lock().expect("live state lock").messages;
        self.server.stop().wait().await;
        sent
    }
}

/// Serves until `stop` resolves; returns the number of Foxglove messages sent.
pub async fn serve(session: &Session, opts: &LiveOptions, stop: impl Future<Output = ()>) -> Result<u64, LiveError> {
    let view = LiveView::start(session, opts).await?;
    eprintln!("Foxglove WebSocket server on ws://{}:{}", opts.host, view.port());
    stop.await;
    Ok(view.stop().await)
}
