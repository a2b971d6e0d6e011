//! How fast the `bridge record` process keeps up, on loopback with real Zenoh peers.
//!
//! `sustains_a_fixed_rate_without_loss` runs always; the `max_rate_*` measurements are ignored
//! by default: `cargo test --release -p bridge --test throughput -- --ignored --nocapture`.
//! Ports 17440-17459.

mod common;

use std::time::{Duration, Instant};

use common::*;
use footfall_link::*;
use zenoh::qos::CongestionControl;

/// A 5 ms state message (about 560 bytes of JSON).
fn state(seq: u64) -> Vec<u8> {
    let t = seq as f64 * 0.005;
    let foot = |y| FootPose { x: 0.123456, y, z: 0.0, yaw: 0.012345 };
    encode(&RobotState {
        header: Header::new(t, "world", seq),
        t,
        com: ComState {
            x: 0.1234567,
            y: 0.0123456,
            z: 0.8123456,
            vx: 0.2123456,
            vy: -0.0123456,
            ax: 0.1234567,
            ay: 0.3123456,
        },
        cop: Vec2 { x: 0.0512345, y: 0.0912345 },
        left_foot: foot(0.1),
        right_foot: foot(-0.1),
        support: Support::Double,
        mode: "walking".into(),
    })
    .unwrap()
}

struct Run {
    sent: u64,
    recorded: u64,
    /// Time to publish everything.
    publish_s: f64,
    /// Receive span in the file: last minus first log time.
    receive_s: f64,
    /// SIGTERM to exit: draining the queue and writing the summary.
    stop_s: f64,
    /// CPU time (user + system) the recorder process used, from /proc.
    cpu_s: f64,
    bytes: u64,
}

/// Publishes `n` state messages, `per_ms` per millisecond (0: as fast as possible), to a
/// recorder process on `port`, then stops it and counts what the file holds.
async fn run(port: u16, n: u64, per_ms: u64, cc: CongestionControl) -> Run {
    let dir = tmp_dir(&format!("throughput-{port}"));
    let file = dir.join("t.mcap");
    let mut recorder = start_recorder(&file, port, &["--no-validate", "--no-scene"]);
    let session = peer(None, Some(port)).await;
    let pubs = publishers(&session, &[&Topic::State.key_expr(DEFAULT_ROBOT)], cc).await;
    let payloads: Vec<Vec<u8>> = (0..1000).map(state).collect();
    let bytes = payloads[0].len() as u64;
    let start = Instant::now();
    for i in 0..n {
        pubs[0].put(payloads[(i % 1000) as usize].clone()).await.unwrap();
        if per_ms > 0 && (i + 1) % per_ms == 0 {
            tokio::time::sleep_until((start + Duration::from_millis((i + 1) / per_ms)).into()).await;
        }
    }
    let publish_s = start.elapsed().as_secs_f64();
    tokio::time::sleep(Duration::from_secs(1)).await;
    session.close().await.unwrap();
    let cpu_s = cpu_seconds(recorder.0.id());
    let stop = Instant::now();
    let status = recorder.terminate();
    let stop_s = stop.elapsed().as_secs_f64();
    assert!(status.success(), "recorder failed: {}", recorder.stderr());
    let info = bridge::read_info(&file).unwrap();
    std::fs::remove_dir_all(dir).unwrap();
    Run { sent: n, recorded: info.messages, publish_s, receive_s: info.duration_s(), stop_s, cpu_s, bytes }
}

/// User plus system CPU seconds of process `pid` (Linux; clock ticks of 10 ms).
fn cpu_seconds(pid: u32) -> f64 {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).unwrap_or_default();
    let fields: Vec<&str> = stat.rsplit_once(')').map_or("", |(_, rest)| rest).split_whitespace().collect();
    let ticks = |i: usize| fields.get(i).and_then(|f| f.parse::<f64>().ok()).unwrap_or(0.0);
    (ticks(11) + ticks(12)) / 100.0
}

fn report(name: &str, r: &Run) {
    let rate = r.sent as f64 / r.publish_s;
    eprintln!(
        "{name}: {} sent in {:.3} s = {:.0} msg/s ({:.1} MB/s of {}-byte payloads), received over {:.3} s, \
         {} recorded, {} lost; SIGTERM to exit {:.3} s; recorder CPU {:.2} s",
        r.sent,
        r.publish_s,
        rate,
        rate * r.bytes as f64 / 1e6,
        r.bytes,
        r.receive_s,
        r.recorded,
        r.sent - r.recorded,
        r.stop_s,
        r.cpu_s
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sustains_a_fixed_rate_without_loss() {
    // 2 kHz for 2 s with Zenoh's default (dropping) congestion control: 10 times the 200 Hz
    // state stream, every sample must be in the file, even in a debug build on a busy machine.
    let r = run(17440, 4_000, 2, CongestionControl::Drop).await;
    report("fixed 2 kHz, drop", &r);
    assert_eq!(r.recorded, r.sent);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
#[ignore = "measurement; run with --release --ignored --nocapture"]
async fn footfall_rate_cpu() {
    // About the whole Footfall stream: 200 Hz state + 200 Hz clock + 3 x 10 Hz, rounded up.
    let r = run(17445, 5_000, 1, CongestionControl::Drop).await;
    report("fixed 1 kHz for 5 s, drop", &r);
    assert_eq!(r.recorded, r.sent);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
#[ignore = "measurement; run with --release --ignored --nocapture"]
async fn fixed_10khz() {
    let r = run(17443, 50_000, 10, CongestionControl::Block).await;
    report("fixed 10 kHz, block", &r);
    assert_eq!(r.recorded, r.sent);
    let r = run(17444, 50_000, 10, CongestionControl::Drop).await;
    report("fixed 10 kHz, drop", &r);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
#[ignore = "measurement; run with --release --ignored --nocapture"]
async fn max_rate_blocking() {
    let r = run(17441, 200_000, 0, CongestionControl::Block).await;
    report("as fast as possible, block", &r);
    assert_eq!(r.recorded, r.sent, "blocking congestion control must not lose samples");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
#[ignore = "measurement; run with --release --ignored --nocapture"]
async fn max_rate_dropping() {
    let r = run(17442, 200_000, 0, CongestionControl::Drop).await;
    report("as fast as possible, drop", &r);
}
