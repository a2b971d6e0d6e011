//! Shared helpers for the bridge's integration tests: real Zenoh peers on loopback, the real
//! `bridge` binary, the Python `mcap` reader.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

use footfall_link::{wait_for_subscribers, Mode, ZenohArgs};
use mcap::read::{MessageStream, Options};
use serde_json::Value;
use zenoh::bytes::Encoding;
use zenoh::pubsub::Publisher;
use zenoh::qos::CongestionControl;
use zenoh::Session;

pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

pub fn python() -> String {
    std::env::var("FOOTFALL_PYTHON").unwrap_or_else(|_| root().join(".venv/bin/python").to_string_lossy().into_owned())
}

/// A fresh directory for one test.
pub fn tmp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("footfall-bridge-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

pub fn endpoint(port: u16) -> String {
    format!("tcp/127.0.0.1:{port}")
}

/// Zenoh flags of the `bridge` binary: peer, no multicast scouting, explicit endpoints.
pub fn zenoh_flags(listen: Option<u16>, connect: Option<u16>) -> Vec<String> {
    let mut flags = vec!["--mode".to_string(), "peer".into(), "--no-multicast-scouting".into()];
    if let Some(p) = listen {
        flags.extend(["--listen".into(), endpoint(p)]);
    }
    if let Some(p) = connect {
        flags.extend(["--connect".into(), endpoint(p)]);
    }
    flags
}

/// A test peer built through [`ZenohArgs`], like every Footfall node.
pub async fn peer(listen: Option<u16>, connect: Option<u16>) -> Session {
    let args = ZenohArgs {
        mode: Some(Mode::Peer),
        no_multicast_scouting: true,
        listen: listen.map(endpoint).into_iter().collect(),
        connect: connect.map(endpoint).into_iter().collect(),
        ..Default::default()
    };
    args.open().await.expect("open a Zenoh peer")
}

/// A child process killed on drop, so a failing test leaves nothing running.
pub struct Proc(pub Child);

impl Drop for Proc {
    fn drop(&mut self) {
        if self.0.try_wait().ok().flatten().is_none() {
            let _ = self.0.kill();
            let _ = self.0.wait();
        }
    }
}

impl Proc {
    /// Runs the `bridge` binary with `args`, stderr piped.
    pub fn bridge(args: &[String]) -> Proc {
        let child = Command::new(env!("CARGO_BIN_EXE_bridge"))
            .args(args)
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("spawn bridge");
        Proc(child)
    }

    /// Waits up to `timeout` for exit.
    pub fn wait_timeout(&mut self, timeout: Duration) -> ExitStatus {
        let deadline = Instant::now() + timeout;
        loop {
            if let Some(status) = self.0.try_wait().unwrap() {
                return status;
            }
            assert!(Instant::now() < deadline, "bridge did not exit within {timeout:?}");
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// Sends SIGTERM and waits for exit.
    pub fn terminate(&mut self) -> ExitStatus {
        let ok = Command::new("kill").args(["-TERM", &self.0.id().to_string()]).status().unwrap().success();
        assert!(ok, "kill -TERM failed");
        self.wait_timeout(Duration::from_secs(20))
    }

    /// Everything the process wrote to stderr (after it exited).
    pub fn stderr(&mut self) -> String {
        let mut s = String::new();
        if let Some(mut e) = self.0.stderr.take() {
            std::io::Read::read_to_string(&mut e, &mut s).unwrap();
        }
        s
    }

    pub fn stdout(&mut self) -> String {
        let mut s = String::new();
        if let Some(mut e) = self.0.stdout.take() {
            std::io::Read::read_to_string(&mut e, &mut s).unwrap();
        }
        s
    }
}

/// Starts `bridge record` listening on `port` and waits until it is ready.
pub fn start_recorder(out: &Path, port: u16, extra: &[&str]) -> Proc {
    let mut args =
        vec!["record".to_string(), "--out".into(), out.display().to_string(), "--progress".into(), "0".into()];
    args.extend(extra.iter().map(|s| s.to_string()));
    args.extend(zenoh_flags(Some(port), None));
    Proc::bridge(&args)
}

/// Declares a JSON publisher per key and waits until the recorder's subscriber matches each.
pub async fn publishers(session: &Session, keys: &[&str], cc: CongestionControl) -> Vec<Publisher<'static>> {
    let mut out = Vec::new();
    for key in keys {
        let p = session
            .declare_publisher(key.to_string())
            .encoding(Encoding::APPLICATION_JSON)
            .congestion_control(cc)
            .await
            .unwrap();
        wait_for_subscribers(&p, Duration::from_secs(20)).await.expect("the recorder subscribes");
        out.push(p);
    }
    out
}

/// A message as read back: key, log time (ns), payload.
#[derive(Debug, Clone, PartialEq)]
pub struct Read {
    pub topic: String,
    pub log_time: u64,
    pub publish_time: u64,
    pub data: Vec<u8>,
}

/// Every message of `file` in file order, with the Rust linear reader (stops at damage).
pub fn rust_messages(file: &Path) -> Vec<Read> {
    let buf = std::fs::read(file).unwrap();
    MessageStream::new_with_options(&buf, Options::IgnoreEndMagic.into())
        .unwrap()
        .map_while(Result::ok)
        .map(|m| Read {
            topic: m.channel.topic.clone(),
            log_time: m.log_time,
            publish_time: m.publish_time,
            data: m.data.into_owned(),
        })
        .collect()
}

/// The Python `mcap` reader's view of `file` (`mode`: `indexed` or `stream`).
pub fn python_dump(file: &Path, mode: &str) -> Value {
    python_dump_result(file, mode).unwrap_or_else(|e| panic!("mcap_dump.py {mode} failed: {e}"))
}

/// [`python_dump`], or the Python error if the reader refuses the file.
pub fn python_dump_result(file: &Path, mode: &str) -> Result<Value, String> {
    let out = Command::new(python())
        .arg(root().join("bridge/tests/py/mcap_dump.py"))
        .arg(file)
        .arg(mode)
        .output()
        .expect("run Python (set FOOTFALL_PYTHON)");
    if !out.status.success() {
        return Err(String::from_utf8_lossy(&out.stderr).into_owned());
    }
    Ok(serde_json::from_slice(&out.stdout).unwrap())
}

pub fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

/// `bridge info --json FILE`, asserting it succeeds.
pub fn info_json(file: &Path) -> Value {
    let mut p = Proc::bridge(&["info".into(), "--json".into(), file.display().to_string()]);
    let status = p.wait_timeout(Duration::from_secs(30));
    let (out, err) = (p.stdout(), p.stderr());
    assert!(status.success(), "bridge info failed: {err}");
    serde_json::from_str(&out).unwrap_or_else(|e| panic!("bridge info output is not JSON ({e}): {out}"))
}
