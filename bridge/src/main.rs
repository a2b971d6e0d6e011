//! `bridge`: record Footfall's Zenoh traffic to MCAP, replay it, inspect recordings.

use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use bridge::live::{serve, LiveOptions, LiveView};
use bridge::scene::SceneOptions;
use bridge::{read_info, record, recover, replay, shutdown_signal, RecordOptions, RecoverOptions, ReplayOptions};
use clap::parser::ValueSource;
use clap::{Args, CommandFactory, FromArgMatches, Parser, Subcommand};
use footfall_link::{robot_key_expr, ZenohArgs};

#[derive(Parser)]
#[command(version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

/// The Foxglove scene's robot geometry and the live view's address.
#[derive(Args, Clone)]
struct SceneArgs {
    /// Controller config giving the feet, CoP box and security margin drawn in the scene
    /// (default: $FOOTFALL_CONFIG, else the built-in config/hrp2.toml).
    // Its own id: ZenohArgs' `--zenoh` field is also named `config`, and a shared id would hand
    // the Zenoh file to the scene.
    #[arg(long = "config", id = "scene_config", value_name = "FILE")]
    config: Option<PathBuf>,
    /// Address of the Foxglove WebSocket server (serve, record --serve).
    #[arg(long, value_name = "HOST", default_value = "127.0.0.1")]
    ws_host: String,
    /// Port of the Foxglove WebSocket server; 0 for any free one.
    #[arg(long, value_name = "PORT", default_value_t = bridge::live::DEFAULT_PORT)]
    ws_port: u16,
}

impl SceneArgs {
    fn scene(&self) -> Result<SceneOptions, String> {
        let env = std::env::var_os("FOOTFALL_CONFIG").map(PathBuf::from);
        SceneOptions::load(self.config.as_deref().or(env.as_deref())).map_err(|e| e.to_string())
    }

    fn live(&self, keys: Vec<String>) -> Result<LiveOptions, String> {
        Ok(LiveOptions { keys, host: self.ws_host.clone(), port: self.ws_port, scene: self.scene()? })
    }
}

#[derive(Subcommand)]
enum Command {
    /// Record samples to an MCAP file until Ctrl-C or SIGTERM.
    ///
    /// Beside the raw channels, the file holds a Foxglove scene built from them (SceneUpdate,
    /// FrameTransforms, Log, PosesInFrame on /footfall/<robot>/...) unless --no-scene.
    Record {
        /// Output file.
        #[arg(long, value_name = "FILE.mcap")]
        out: PathBuf,
        /// Key expression to record (repeatable); default `footfall/<robot>/**`.
        #[arg(long, value_name = "KEYEXPR")]
        key: Vec<String>,
        /// Seconds between progress reports on stderr; 0 for none.
        #[arg(long, value_name = "SECONDS", default_value_t = 5.0)]
        progress: f64,
        /// Do not count samples that fail footfall-link decoding.
        #[arg(long)]
        no_validate: bool,
        /// Raw channels only: no Foxglove scene.
        #[arg(long)]
        no_scene: bool,
        /// Also serve the scene live on a Foxglove WebSocket server (see `serve`).
        #[arg(long)]
        serve: bool,
        #[command(flatten)]
        scene: SceneArgs,
        #[command(flatten)]
        zenoh: ZenohArgs,
    },
    /// Serve the Foxglove scene live on a WebSocket server (ws://127.0.0.1:8765 by default)
    /// until Ctrl-C or SIGTERM: Foxglove's "Foxglove WebSocket" connection shows the walk.
    Serve {
        /// Key expression to serve (repeatable); default `footfall/<robot>/**`.
        #[arg(long, value_name = "KEYEXPR")]
        key: Vec<String>,
        #[command(flatten)]
        scene: SceneArgs,
        #[command(flatten)]
        zenoh: ZenohArgs,
    },
    /// Republish a recording with its recorded timing.
    ///
    /// `--robot NAME` republishes `footfall/<recorded robot>/<suffix>` on `footfall/NAME/<suffix>`
    /// (other keys unchanged); without it, on the recorded keys. Controller inputs (cmd/velocity,
    /// goal, plan/waypoints, map/obstacles, cmd/push, clock) are not replayed into a namespace
    /// whose controller is alive (liveliness token footfall/<robot>/alive/controller) unless
    /// --allow-inputs is given.
    Replay {
        file: PathBuf,
        /// Speed factor; 0 for as fast as possible.
        #[arg(long, default_value_t = 1.0)]
        rate: f64,
        /// Only replay keys intersecting this key expression (repeatable).
        #[arg(long, value_name = "FILTER")]
        key: Vec<String>,
        /// Start over at the end until stopped.
        #[arg(long = "loop")]
        looped: bool,
        /// Skip the first SECONDS of the recording.
        #[arg(long, value_name = "SECONDS", default_value_t = 0.0)]
        start: f64,
        /// Wait at most SECONDS for peers and subscribers before the first message.
        #[arg(long, value_name = "SECONDS", default_value_t = 2.0)]
        wait: f64,
        /// Replay controller inputs even into a namespace with a live controller.
        #[arg(long)]
        allow_inputs: bool,
        #[command(flatten)]
        zenoh: ZenohArgs,
        /// Set from the command line: whether `--robot` was given (it has a default).
        #[arg(skip)]
        remap: bool,
    },
    /// Rewrite a recording cut short by a crash (no summary) as a well-formed MCAP file.
    Recover {
        /// The damaged recording.
        #[arg(value_name = "IN.mcap")]
        input: PathBuf,
        /// The recovered file (written as OUT.partial, then renamed).
        #[arg(long, value_name = "OUT.mcap")]
        out: PathBuf,
        /// Seconds between progress reports on stderr; 0 for none.
        #[arg(long, value_name = "SECONDS", default_value_t = 2.0)]
        progress: f64,
    },
    /// Print channels, schemas, counts and duration; works on files cut short by a crash.
    Info {
        file: PathBuf,
        /// Print JSON instead of text.
        #[arg(long)]
        json: bool,
    },
}

fn seconds(s: f64) -> Result<Duration, String> {
    Duration::try_from_secs_f64(s).map_err(|e| format!("invalid duration {s}: {e}"))
}

async fn run(command: Command) -> Result<(), String> {
    let stop = shutdown_signal().map_err(|e| format!("cannot install signal handlers: {e}"))?;
    match command {
        Command::Record { out, key, progress, no_validate, no_scene, serve, scene, zenoh } => {
            let keys = if key.is_empty() { vec![robot_key_expr(&zenoh.robot)] } else { key };
            let mut opts = RecordOptions::new(out, keys.clone());
            opts.progress_interval = (progress > 0.0).then(|| seconds(progress)).transpose()?;
            opts.validate = !no_validate;
            opts.scene = if no_scene { None } else { Some(scene.scene()?) };
            let session = zenoh.open().await.map_err(|e| e.to_string())?;
            let live = match serve {
                true => Some(LiveView::start(&session, &scene.live(keys)?).await.map_err(|e| e.to_string())?),
                false => None,
            };
            if let Some(view) = &live {
                eprintln!("Foxglove WebSocket server on ws://{}:{}", scene.ws_host, view.port());
            }
            eprintln!("recording {} to {}", opts.keys.join(", "), opts.out.display());
            let stats = record(&session, &opts, stop).await.map_err(|e| e.to_string());
            if let Some(view) = live {
                eprintln!("served {} Foxglove messages", view.stop().await);
            }
            eprint!("recorded {}: {}", opts.out.display(), stats?);
            let _ = session.close().await;
        }
        Command::Serve { key, scene, zenoh } => {
            let keys = if key.is_empty() { vec![robot_key_expr(&zenoh.robot)] } else { key };
            let opts = scene.live(keys)?;
            let session = zenoh.open().await.map_err(|e| e.to_string())?;
            let sent = serve(&session, &opts, stop).await.map_err(|e| e.to_string())?;
            eprintln!("served {sent} Foxglove messages");
            let _ = session.close().await;
        }
        Command::Replay { file, rate, key, looped, start, wait, allow_inputs, zenoh, remap } => {
            let opts = ReplayOptions {
                file,
                rate,
                keys: key,
                looped,
                start,
                wait: seconds(wait)?,
                robot: remap.then(|| zenoh.robot.clone()),
                allow_inputs,
            };
            let session = zenoh.open().await.map_err(|e| e.to_string())?;
            let stats = replay(&session, &opts, stop).await.map_err(|e| e.to_string())?;
            eprintln!("replayed {} messages in {} pass(es)", stats.messages, stats.passes);
            for (key, n) in &stats.channels {
                eprintln!("  {n:>9}  {key}");
            }
            if let Some(e) = &stats.truncated {
                eprintln!("file cut short: {e}");
            }
            for topic in &stats.skipped_channels {
                eprintln!("skipped channel {topic:?}: not a key expression");
            }
            if !stats.withheld.is_empty() {
                eprintln!(
                    "withheld (a controller is alive in {}): {}",
                    stats.live_controllers.join(", "),
                    stats.withheld.join(", ")
                );
            }
            let _ = session.close().await;
        }
        Command::Recover { input, out, progress } => {
            let mut opts = RecoverOptions::new(input, out);
            opts.progress_interval = (progress > 0.0).then(|| seconds(progress)).transpose()?;
            let cancel = opts.cancel.clone();
            let out = opts.out.clone();
            let mut job = tokio::task::spawn_blocking(move || recover(&opts));
            let done = tokio::select! {
                done = &mut job => done,
                _ = stop => {
                    cancel.store(true, std::sync::atomic::Ordering::Relaxed);
                    job.await
                }
            };
            let stats = done.map_err(|e| format!("recovery thread failed: {e}"))?.map_err(|e| e.to_string())?;
            eprint!("{}: {stats}", out.display());
        }
        Command::Info { file, json } => {
            let info = read_info(&file).map_err(|e| e.to_string())?;
            let text = if json {
                serde_json::to_string_pretty(&info).map_err(|e| e.to_string())? + "\n"
            } else {
                info.to_string()
            };
            match std::io::stdout().lock().write_all(text.as_bytes()) {
                Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => return Err(e.to_string()),
                _ => {}
            }
        }
    }
    Ok(())
}

/// Parses the command line; notes whether `replay --robot` was given explicitly.
fn parse() -> Command {
    let matches = Cli::command().get_matches();
    let robot_given =
        matches.subcommand_matches("replay").is_some_and(|m| m.value_source("robot") == Some(ValueSource::CommandLine));
    let mut command = Cli::from_arg_matches(&matches).unwrap_or_else(|e| e.exit()).command;
    if let Command::Replay { remap, .. } = &mut command {
        *remap = robot_given;
    }
    command
}

#[tokio::main]
async fn main() -> ExitCode {
    match run(parse()).await {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("bridge: {e}");
            ExitCode::FAILURE
        }
    }
}
