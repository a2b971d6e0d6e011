//! `bridge replay --robot NAME` moves the recorded namespace; controller inputs are withheld from
//! a namespace whose controller is alive (its liveliness token, declared here by a real Zenoh
//! session as `controller run` does) unless `--allow-inputs`.
//!
//! Ports 17460-17479.

use crate::common;

use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use common::*;
use zenoh::liveliness::LivelinessToken;
use zenoh::Session;

const INPUTS: [&str; 6] = ["cmd/velocity", "goal", "plan/waypoints", "map/obstacles", "cmd/push", "clock"];
const OUTPUTS: [&str; 4] = ["state", "plan/footsteps", "diagnostics", "debug/raw"];
const OUTSIDE: &str = "other/hrp2/clock";

/// Recorded keys: every input and output of `footfall/hrp2/`, and one key outside `footfall/`.
fn recorded_keys() -> Vec<String> {
    INPUTS.iter().chain(&OUTPUTS).map(|s| format!("footfall/hrp2/{s}")).chain([OUTSIDE.to_string()]).collect()
}

/// Key, payload.
type Sent = Vec<(String, Vec<u8>)>;

/// Writes a recording of 5 messages per recorded key, interleaved, 1 ms apart.
fn write_recording(dir: &Path) -> (PathBuf, Sent) {
    let file = dir.join("session.mcap");
    let keys = recorded_keys();
    let mut w = mcap::Writer::new(std::io::BufWriter::new(std::fs::File::create(&file).unwrap())).unwrap();
    let metadata = [("zenoh.encoding".to_string(), "application/json".to_string())].into();
    let ids: Vec<u16> = keys.iter().map(|k| w.add_channel(0, k, "json", &metadata).unwrap()).collect();
    let mut sent = Sent::new();
    let mut t = 1_000_000_000u64;
    for i in 0..5u32 {
        for (k, &id) in keys.iter().zip(&ids) {
            let payload = format!(r#"{{"key":"{k}","i":{i}}}"#).into_bytes();
            let header = mcap::records::MessageHeader { channel_id: id, sequence: i, log_time: t, publish_time: t };
            w.write_to_known_channel(&header, &payload).unwrap();
            sent.push((k.clone(), payload));
            t += 1_000_000;
        }
    }
    w.finish().unwrap();
    (file, sent)
}

/// A stand-in controller: a peer connected to `port` holding `footfall/<robot>/alive/controller`.
async fn live_controller(port: u16, robot: &str) -> (Session, LivelinessToken) {
    let session = peer(None, Some(port)).await;
    let token = session.liveliness().declare_token(format!("footfall/{robot}/alive/controller")).await.unwrap();
    (session, token)
}

/// Runs `bridge replay FILE --rate 0 EXTRA` connected to a subscriber on `**` listening on `port`;
/// returns what it received (key, payload) and the replayer's stderr.
async fn replay_into(port: u16, file: &Path, extra: &[&str], controller: Option<&str>) -> (Sent, String) {
    let session = peer(Some(port), None).await;
    let ctl = match controller {
        Some(robot) => Some(live_controller(port, robot).await),
        None => None,
    };
    if let Some((ctl, _)) = &ctl {
        footfall_link::wait_for_peers(ctl, Duration::from_secs(10)).await.unwrap();
    }
    let got = Arc::new(Mutex::new(Sent::new()));
    let sink = got.clone();
    let _sub = session
        .declare_subscriber("**")
        .callback(move |s| sink.lock().unwrap().push((s.key_expr().to_string(), s.payload().to_bytes().into_owned())))
        .await
        .unwrap();
    let mut args = vec![
        "replay".to_string(),
        file.display().to_string(),
        "--rate".into(),
        "0".into(),
        "--wait".into(),
        "10".into(),
    ];
    args.extend(extra.iter().map(|s| s.to_string()));
    args.extend(zenoh_flags(None, Some(port)));
    let mut replay = Proc::bridge(&args);
    let (status, stderr) = tokio::task::spawn_blocking(move || {
        let status = replay.wait_timeout(Duration::from_secs(30));
        (status, replay.stderr())
    })
    .await
    .unwrap();
    assert!(status.success(), "replay failed: {stderr}");
    tokio::time::sleep(Duration::from_millis(300)).await;
    if let Some((ctl, token)) = ctl {
        token.undeclare().await.unwrap();
        ctl.close().await.unwrap();
    }
    session.close().await.unwrap();
    let got = got.lock().unwrap().clone();
    (got, stderr)
}

/// Compares what was received with what was expected, printing keys (not payload bytes).
fn assert_same(got: &Sent, want: &Sent, stderr: &str) {
    if got != want {
        let keys = |s: &Sent| s.iter().map(|(k, p)| format!("{k} {}", String::from_utf8_lossy(p))).collect::<Vec<_>>();
        panic!("received\n{:#?}\nexpected\n{:#?}\nreplayer stderr:\n{stderr}", keys(got), keys(want));
    }
}

fn suffix_of(key: &str) -> &str {
    key.strip_prefix("footfall/").and_then(|r| r.split_once('/')).map_or(key, |(_, s)| s)
}

fn is_input(key: &str) -> bool {
    key.starts_with("footfall/") && INPUTS.contains(&suffix_of(key))
}

/// `sent` with `footfall/hrp2/` moved to `footfall/<robot>/`, keeping those `keep` accepts.
fn expected(sent: &Sent, robot: &str, keep: impl Fn(&str) -> bool) -> Sent {
    sent.iter()
        .filter(|(k, _)| keep(k))
        .map(|(k, p)| {
            (k.strip_prefix("footfall/hrp2/").map_or(k.clone(), |s| format!("footfall/{robot}/{s}")), p.clone())
        })
        .collect()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn replay_robot_moves_the_namespace_and_replays_inputs_where_no_controller_runs() {
    let dir = tmp_dir("replay-robot");
    let (file, sent) = write_recording(&dir);
    // A controller runs in the recorded namespace, none in the target one: inputs go to `sim`.
    let (got, stderr) = replay_into(17460, &file, &["--robot", "sim"], Some("hrp2")).await;
    assert_same(&got, &expected(&sent, "sim", |_| true), &stderr);
    assert!(got.iter().any(|(k, _)| k == OUTSIDE), "keys outside footfall/<robot>/ are replayed unchanged");
    assert!(got.iter().all(|(k, _)| !k.starts_with("footfall/hrp2/")), "nothing on the recorded namespace");
    assert!(!stderr.contains("not replaying"), "{stderr}");
    assert!(stderr.contains("footfall/sim/cmd/velocity"), "per-key counts name the published keys: {stderr}");

    // A bad namespace is refused before anything is sent.
    let mut p = Proc::bridge(&["replay".into(), file.display().to_string(), "--robot".into(), "a/b".into()]);
    assert!(!p.wait_timeout(Duration::from_secs(30)).success());
    let err = p.stderr();
    assert!(err.contains("invalid robot name \"a/b\""), "{err}");
    std::fs::remove_dir_all(dir).unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn replay_withholds_inputs_from_a_live_controller_unless_allowed() {
    let dir = tmp_dir("replay-guard");
    let (file, sent) = write_recording(&dir);

    // A live controller on hrp2: every input channel skipped, named on stderr; the rest replayed.
    let (got, stderr) = replay_into(17462, &file, &[], Some("hrp2")).await;
    assert_same(&got, &expected(&sent, "hrp2", |k| !is_input(k)), &stderr);
    assert!(got.iter().all(|(k, _)| !is_input(k)), "an input reached the live controller");
    assert!(stderr.contains("a controller is alive in footfall/hrp2/"), "{stderr}");
    assert!(stderr.contains("--allow-inputs"), "{stderr}");
    for suffix in INPUTS {
        assert!(stderr.contains(&format!("footfall/hrp2/{suffix}")), "{suffix} not named: {stderr}");
    }

    // --allow-inputs: everything, in order.
    let (got, stderr) = replay_into(17464, &file, &["--allow-inputs"], Some("hrp2")).await;
    assert_same(&got, &sent, &stderr);
    assert!(!stderr.contains("not replaying"), "{stderr}");

    // No controller: everything (the default replay of a recording into an empty namespace).
    let (got, stderr) = replay_into(17466, &file, &[], None).await;
    assert_same(&got, &sent, &stderr);

    // --robot into a namespace whose controller is alive: withheld there too.
    let (got, stderr) = replay_into(17468, &file, &["--robot", "sim"], Some("sim")).await;
    assert_same(&got, &expected(&sent, "sim", |k| !is_input(k)), &stderr);
    assert!(stderr.contains("a controller is alive in footfall/sim/"), "{stderr}");
    std::fs::remove_dir_all(dir).unwrap();
}
