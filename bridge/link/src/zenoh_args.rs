//! Zenoh session arguments shared by every Footfall node, in the style of Zenoh's examples.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use zenoh::{Session, Wait};

use crate::{Topic, DEFAULT_ROBOT};

/// Zenoh session mode.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Mode {
    Peer,
    Client,
    Router,
}

impl Mode {
    fn as_str(self) -> &'static str {
        match self {
            Mode::Peer => "peer",
            Mode::Client => "client",
            Mode::Router => "router",
        }
    }
}

/// Command-line arguments that configure the Zenoh session and the robot namespace.
///
/// A config file, if given, is loaded first; the other flags override it. Endpoint flags are
/// repeated (`--connect A --connect B`) or comma-separated (`--connect A,B`).
#[derive(Debug, Clone, PartialEq, Eq, clap::Args)]
pub struct ZenohArgs {
    /// Zenoh configuration file (JSON5).
    #[arg(short = 'c', long = "zenoh", value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Session mode.
    #[arg(short, long, value_enum)]
    pub mode: Option<Mode>,
    /// Endpoint to connect to, e.g. `tcp/127.0.0.1:7447` (repeatable or comma-separated).
    #[arg(short = 'e', long, value_name = "ENDPOINT", value_delimiter = ',')]
    pub connect: Vec<String>,
    /// Endpoint to listen on, e.g. `tcp/0.0.0.0:7447` (repeatable or comma-separated).
    #[arg(short, long, value_name = "ENDPOINT", value_delimiter = ',')]
    pub listen: Vec<String>,
    /// Disable multicast scouting (peer discovery on the LAN).
    #[arg(long)]
    pub no_multicast_scouting: bool,
    /// Robot name: keys live under `footfall/<robot>/`.
    #[arg(long, value_name = "NAME", default_value = DEFAULT_ROBOT)]
    pub robot: String,
}

impl Default for ZenohArgs {
    fn default() -> Self {
        Self {
            config: None,
            mode: None,
            connect: Vec::new(),
            listen: Vec::new(),
            no_multicast_scouting: false,
            robot: DEFAULT_ROBOT.to_string(),
        }
    }
}

/// Why the arguments do not make a Zenoh configuration.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("cannot load Zenoh config file {path}: {source}")]
    File { path: PathBuf, source: zenoh::Error },
    #[error("invalid Zenoh setting {key} = {value}: {source}")]
    Setting { key: &'static str, value: String, source: zenoh::Error },
    #[error("invalid robot name {0:?}: it must be one non-empty key chunk without '/', '*', '$', '?' or '#'")]
    Robot(String),
    #[error("cannot open Zenoh session: {0}")]
    Open(zenoh::Error),
}

impl ZenohArgs {
    /// Builds the Zenoh configuration. Timestamping is switched on so that samples carry
    /// the publisher's time (the recorder stores it as MCAP publish time).
    pub fn to_config(&self) -> Result<zenoh::Config, ConfigError> {
        self.check_robot()?;
        let mut config = match &self.config {
            Some(path) => {
                zenoh::Config::from_file(path).map_err(|source| ConfigError::File { path: path.clone(), source })?
            }
            None => zenoh::Config::default(),
        };
        let mut set = |key: &'static str, value: String| {
            config.insert_json5(key, &value).map_err(|source| ConfigError::Setting { key, value, source })
        };
        if let Some(mode) = self.mode {
            set("mode", format!("\"{}\"", mode.as_str()))?;
        }
        if !self.connect.is_empty() {
            set("connect/endpoints", json_list(&self.connect))?;
        }
        if !self.listen.is_empty() {
            set("listen/endpoints", json_list(&self.listen))?;
        }
        if self.no_multicast_scouting {
            set("scouting/multicast/enabled", "false".into())?;
        }
        set("timestamping/enabled", "true".into())?;
        Ok(config)
    }

    /// Opens a session with [`Self::to_config`].
    pub async fn open(&self) -> Result<Session, ConfigError> {
        zenoh::open(self.to_config()?).await.map_err(ConfigError::Open)
    }

    /// Opens a session without an async runtime of the caller's.
    pub fn open_blocking(&self) -> Result<Session, ConfigError> {
        zenoh::open(self.to_config()?).wait().map_err(ConfigError::Open)
    }

    /// The key expression of `topic` for this robot.
    pub fn key(&self, topic: Topic) -> String {
        topic.key_expr(&self.robot)
    }

    fn check_robot(&self) -> Result<(), ConfigError> {
        let bad = self.robot.is_empty() || self.robot.contains(['/', '*', '$', '?', '#']);
        if bad {
            Err(ConfigError::Robot(self.robot.clone()))
        } else {
            Ok(())
        }
    }
}

fn json_list(items: &[String]) -> String {
    serde_json::to_string(items).expect("a list of strings serialises")
}

/// Nothing showed up before the deadline.
#[derive(Debug, thiserror::Error)]
pub enum WaitError {
    #[error("no Zenoh peer or router seen within {0:?}")]
    NoPeers(Duration),
    #[error("no subscriber matched {key} within {timeout:?}")]
    NoSubscribers { key: String, timeout: Duration },
    #[error("zenoh: {0}")]
    Zenoh(zenoh::Error),
}

const POLL: Duration = Duration::from_millis(10);

async fn connected(session: &Session) -> usize {
    session.info().peers_zid().await.count() + session.info().routers_zid().await.count()
}

/// Waits until `session` is connected to at least one peer or router; returns how many.
///
/// Plain pub/sub keeps no history, so a node should call this before its first put.
pub async fn wait_for_peers(session: &Session, timeout: Duration) -> Result<usize, WaitError> {
    let deadline = Instant::now() + timeout;
    loop {
        let n = connected(session).await;
        if n > 0 {
            return Ok(n);
        }
        if Instant::now() >= deadline {
            return Err(WaitError::NoPeers(timeout));
        }
        tokio::time::sleep(POLL).await;
    }
}

/// [`wait_for_peers`] for synchronous code (sleeps the calling thread).
pub fn wait_for_peers_blocking(session: &Session, timeout: Duration) -> Result<usize, WaitError> {
    let deadline = Instant::now() + timeout;
    loop {
        let n = session.info().peers_zid().wait().count() + session.info().routers_zid().wait().count();
        if n > 0 {
            return Ok(n);
        }
        if Instant::now() >= deadline {
            return Err(WaitError::NoPeers(timeout));
        }
        std::thread::sleep(POLL);
    }
}

/// Waits until some subscriber (local or remote) matches `publisher`'s key expression.
///
/// Stronger than [`wait_for_peers`]: a connected peer may not have declared its subscriber yet.
pub async fn wait_for_subscribers(
    publisher: &zenoh::pubsub::Publisher<'_>,
    timeout: Duration,
) -> Result<(), WaitError> {
    let deadline = Instant::now() + timeout;
    loop {
        if publisher.matching_status().await.map_err(WaitError::Zenoh)?.matching() {
            return Ok(());
        }
        if Instant::now() >= deadline {
            return Err(WaitError::NoSubscribers { key: publisher.key_expr().to_string(), timeout });
        }
        tokio::time::sleep(POLL).await;
    }
}

#[cfg(test)]
mod tests {
    use clap::Parser;

    use super::*;

    #[derive(Parser)]
    struct Cli {
        #[command(flatten)]
        zenoh: ZenohArgs,
    }

    #[test]
    fn parses_flags_into_config() {
        let cli = Cli::parse_from([
            "node",
            "--mode",
            "peer",
            "-e",
            "tcp/127.0.0.1:17401",
            "--connect",
            "tcp/127.0.0.1:17402",
            "--listen",
            "tcp/127.0.0.1:17403",
            "--no-multicast-scouting",
            "--robot",
            "talos",
        ]);
        assert_eq!(cli.zenoh.connect.len(), 2);
        let listen = Cli::parse_from(["node", "-l", "tcp/127.0.0.1:1,tcp/127.0.0.1:2"]).zenoh.listen;
        assert_eq!(listen, ["tcp/127.0.0.1:1", "tcp/127.0.0.1:2"]);
        assert_eq!(cli.zenoh.key(Topic::State), "footfall/talos/state");
        let config = cli.zenoh.to_config().unwrap();
        assert_eq!(config.get_json("mode").unwrap(), "\"peer\"");
        assert_eq!(config.get_json("connect/endpoints").unwrap(), r#"["tcp/127.0.0.1:17401","tcp/127.0.0.1:17402"]"#);
        assert_eq!(config.get_json("listen/endpoints").unwrap(), r#"["tcp/127.0.0.1:17403"]"#);
        assert_eq!(config.get_json("scouting/multicast/enabled").unwrap(), "false");
        assert_eq!(Cli::parse_from(["node"]).zenoh, ZenohArgs::default());
    }

    #[test]
    fn rejects_bad_input() {
        let bad_endpoint = ZenohArgs { connect: vec!["nonsense".into()], ..Default::default() };
        assert!(matches!(bad_endpoint.to_config(), Err(ConfigError::Setting { key: "connect/endpoints", .. })));
        let bad_robot = ZenohArgs { robot: "a/b".into(), ..Default::default() };
        assert!(matches!(bad_robot.to_config(), Err(ConfigError::Robot(_))));
        let missing = ZenohArgs { config: Some("/nonexistent/zenoh.json5".into()), ..Default::default() };
        assert!(matches!(missing.to_config(), Err(ConfigError::File { .. })));
    }

    #[test]
    fn loads_config_file_then_overrides() {
        let dir = std::env::temp_dir().join(format!("footfall-link-cfg-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("zenoh.json5");
        std::fs::write(&path, r#"{ mode: "client", connect: { endpoints: ["tcp/127.0.0.1:17404"] } }"#).unwrap();
        let args =
            ZenohArgs { config: Some(path.clone()), listen: vec!["tcp/127.0.0.1:17405".into()], ..Default::default() };
        let config = args.to_config().unwrap();
        assert_eq!(config.get_json("mode").unwrap(), "\"client\"");
        assert_eq!(config.get_json("connect/endpoints").unwrap(), r#"["tcp/127.0.0.1:17404"]"#);
        assert_eq!(config.get_json("listen/endpoints").unwrap(), r#"["tcp/127.0.0.1:17405"]"#);
        std::fs::remove_dir_all(dir).unwrap();
    }
}
