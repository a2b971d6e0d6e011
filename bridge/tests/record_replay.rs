//! Record real Zenoh traffic with the `bridge` binary, read it back with the Rust and the
//! Python `mcap` readers, replay it into a subscriber; SIGKILL the recorder; record garbage.
//!
//! Ports 17410-17439.

use crate::common;

use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use common::*;
use footfall_link::*;
use serde_json::Value;
use zenoh::qos::CongestionControl;

fn header(seq: u64, t: f64) -> Header {
    Header::new(t, "world", seq)
}

fn state(seq: u64, t: f64) -> RobotState {
    let foot = |y| FootPose { x: 0.01 * seq as f64, y, z: 0.0, yaw: 0.0 };
    RobotState {
        header: header(seq, t),
        t,
        com: ComState { x: 0.001 * seq as f64, y: 0.0, z: 0.8, vx: 0.2, vy: 0.0, ax: 0.0, ay: 0.0 },
        cop: Vec2 { x: 0.0, y: 0.0 },
        left_foot: foot(0.1),
        right_foot: foot(-0.1),
        support: if seq.is_multiple_of(2) { Support::Left } else { Support::Double },
        mode: "walking".into(),
    }
}

fn plan(seq: u64, t: f64) -> FootstepPlan {
    FootstepPlan {
        header: header(seq, t),
        iteration: seq,
        status: "solved".into(),
        support_foot: SupportFoot { side: Side::Left, x: 0.0, y: 0.1, yaw: 0.0 },
        steps: (0..4)
            .map(|i| Footstep {
                side: if i % 2 == 0 { Side::Right } else { Side::Left },
                x: 0.2 * i as f64,
                y: 0.0,
                yaw: 0.0,
                t_land: t + 0.8 * i as f64,
            })
            .collect(),
    }
}

fn trajectory(seq: u64, t: f64) -> Trajectory {
    let foot = FootPose { x: 0.0, y: 0.1, z: 0.0, yaw: 0.0 };
    Trajectory {
        header: header(seq, t),
        samples: (0..20)
            .map(|i| TrajectorySample {
                t: t + 0.005 * i as f64,
                com: Point3 { x: 0.0, y: 0.0, z: 0.8 },
                cop: Vec2 { x: 0.0, y: 0.0 },
                left_foot: foot,
                right_foot: FootPose { y: -0.1, ..foot },
            })
            .collect(),
    }
}

fn diagnostics(seq: u64, t: f64) -> Diagnostics {
    Diagnostics {
        header: header(seq, t),
        iterations: seq,
        solver: "clarabel".into(),
        solve_us_median: 800.0,
        solve_us_p99: 1500.0,
        qp_failures: 0,
        fallbacks: 0,
        deadline_misses: 0,
        rejected_messages: 0,
        last_fallback_reason: None,
        mode: "walking".into(),
        fell_at: None,
        fall_reason: None,
    }
}

const UNKNOWN_KEY: &str = "footfall/hrp2/debug/raw";

/// What the test published, in order: key, payload.
type Sent = Vec<(String, Vec<u8>)>;

/// Publishes 1 s of traffic: state and clock every 5 ms, plan, trajectory and diagnostics
/// every 100 ms, raw bytes on an unknown key every 50 ms.
async fn publish_session(port: u16) -> Sent {
    let session = peer(None, Some(port)).await;
    let keys: Vec<String> = [Topic::State, Topic::Clock, Topic::FootstepPlan, Topic::Trajectory, Topic::Diagnostics]
        .iter()
        .map(|t| t.key_expr(DEFAULT_ROBOT))
        .collect();
    let mut all: Vec<&str> = keys.iter().map(String::as_str).collect();
    all.push(UNKNOWN_KEY);
    let pubs = publishers(&session, &all, CongestionControl::Block).await;
    let mut sent = Sent::new();
    let start = Instant::now();
    for i in 0..200u64 {
        let t = i as f64 * 0.005;
        let mut msgs: Vec<(usize, Vec<u8>)> =
            vec![(0, encode(&state(i, t)).unwrap()), (1, encode(&Clock { header: header(i, t), t }).unwrap())];
        if i % 20 == 0 {
            msgs.push((2, encode(&plan(i / 20, t)).unwrap()));
            msgs.push((3, encode(&trajectory(i / 20, t)).unwrap()));
            msgs.push((4, encode(&diagnostics(i / 20, t)).unwrap()));
        }
        if i % 10 == 0 {
            msgs.push((5, vec![0xde, 0xad, i as u8]));
        }
        for (k, payload) in msgs {
            pubs[k].put(payload.clone()).await.unwrap();
            sent.push((all[k].to_string(), payload));
        }
        tokio::time::sleep_until((start + Duration::from_millis(5 * (i + 1))).into()).await;
    }
    tokio::time::sleep(Duration::from_millis(500)).await;
    session.close().await.unwrap();
    sent
}

fn count(sent: &Sent, key: &str) -> u64 {
    sent.iter().filter(|(k, _)| k == key).count() as u64
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn record_read_back_and_replay() {
    let dir = tmp_dir("record-replay");
    let file = dir.join("session.mcap");
    let mut recorder = start_recorder(&file, 17410, &["--no-scene"]);
    let sent = publish_session(17410).await;
    let status = recorder.terminate();
    let stderr = recorder.stderr();
    assert!(status.success(), "recorder failed: {stderr}");
    assert!(stderr.contains("recorded"), "no summary printed: {stderr}");

    // Rust reader: summary, channels, schemas, counts, payloads in order.
    let info = bridge::read_info(&file).unwrap();
    assert!(info.summary && info.truncated.is_none());
    assert_eq!(info.messages, sent.len() as u64);
    assert_eq!(info.channels.len(), 6);
    for c in &info.channels {
        assert_eq!(c.messages, count(&sent, &c.topic), "{}", c.topic);
        match Topic::parse_key(&c.topic) {
            Some((_, t)) => {
                assert_eq!(c.schema_name.as_deref(), Some(t.schema_name()));
                assert_eq!(c.schema_encoding.as_deref(), Some("jsonschema"));
                assert_eq!(c.schema_bytes, t.schema_text().len());
                assert_eq!(c.message_encoding, "json");
            }
            None => {
                assert_eq!(c.topic, UNKNOWN_KEY);
                assert_eq!(c.schema_name, None);
                assert_eq!(c.message_encoding, "json", "published as application/json");
            }
        }
    }
    let read = rust_messages(&file);
    let read_pairs: Sent = read.iter().map(|m| (m.topic.clone(), m.data.clone())).collect();
    for key in sent.iter().map(|(k, _)| k) {
        let mine: Vec<_> = sent.iter().filter(|(k, _)| k == key).collect();
        let theirs: Vec<_> = read_pairs.iter().filter(|(k, _)| k == key).collect();
        assert_eq!(mine, theirs, "payloads on {key} differ or are out of order");
    }
    assert!(read.windows(2).all(|w| w[0].log_time <= w[1].log_time), "log times not monotonic");
    assert!(read.iter().all(|m| m.publish_time <= m.log_time), "publish time (sample timestamp) after receive time");
    assert!(read.iter().all(|m| m.publish_time < m.log_time), "publish time not taken from the sample timestamp");
    for m in read.iter().filter(|m| m.topic != UNKNOWN_KEY) {
        let (_, topic) = Topic::parse_key(&m.topic).unwrap();
        decode_any(topic, &m.data).unwrap();
    }

    // The independent Python reader, through the summary and the index.
    let py = python_dump(&file, "indexed");
    let channels = py["channels"].as_object().unwrap();
    assert_eq!(channels.len(), 6);
    for (topic, c) in channels {
        assert_eq!(c["count"].as_u64().unwrap(), count(&sent, topic), "{topic}");
        assert_eq!(c["summary_count"], c["count"], "{topic}");
        match Topic::parse_key(topic) {
            Some((_, t)) => {
                assert_eq!(c["schema_name"], t.schema_name());
                assert_eq!(c["schema_encoding"], "jsonschema");
                assert_eq!(c["schema_data"], t.schema_text());
                assert_eq!(c["message_encoding"], "json");
            }
            None => assert_eq!(c["schema_name"], Value::Null),
        }
    }
    let py_pairs: Vec<(String, String)> = py["messages"]
        .as_array()
        .unwrap()
        .iter()
        .map(|m| (m["topic"].as_str().unwrap().into(), m["data"].as_str().unwrap().into()))
        .collect();
    let rust_pairs: Vec<(String, String)> = read.iter().map(|m| (m.topic.clone(), hex(&m.data))).collect();
    assert_eq!(py_pairs, rust_pairs, "Python and Rust read different messages");

    // Replay everything at the recorded pace into a subscriber.
    let received = replay_into(17411, &file, &[]).await;
    assert_eq!(
        received.iter().map(|(k, d, _)| (k.clone(), d.clone())).collect::<Sent>(),
        read_pairs,
        "replayed payloads or order differ"
    );
    let recorded_times: Vec<f64> = read.iter().map(|m| (m.log_time - read[0].log_time) as f64 * 1e-9).collect();
    let replay_times: Vec<f64> = received.iter().map(|(_, _, t)| *t - received[0].2).collect();
    let lag: Vec<f64> = recorded_times.iter().zip(&replay_times).map(|(a, b)| b - a).collect();
    let median = quantile(&lag, 0.5);
    let dev: Vec<f64> = lag.iter().map(|l| (l - median).abs()).collect();
    let (p95, worst) = (quantile(&dev, 0.95), quantile(&dev, 1.0));
    eprintln!(
        "replay timing over {:.3} s: median lag {:.1} ms, deviation from it p95 {:.1} ms, max {:.1} ms",
        recorded_times.last().unwrap(),
        median * 1e3,
        p95 * 1e3,
        worst * 1e3
    );
    assert!(
        median.abs() < 0.03 && p95 < 0.05 && worst < 0.5,
        "replay timing off: median {median} s, p95 {p95} s, max {worst} s"
    );

    // Twice as fast, only the clock, from 0.5 s on.
    let clock_key = Topic::Clock.key_expr(DEFAULT_ROBOT);
    let received = replay_into(17412, &file, &["--rate", "2", "--key", "footfall/*/clock", "--start", "0.5"]).await;
    let origin = read[0].log_time + 500_000_000;
    let expected: Vec<&Read> = read.iter().filter(|m| m.topic == clock_key && m.log_time >= origin).collect();
    assert!(expected.len() > 80 && expected.len() < 120, "{} clock messages after 0.5 s", expected.len());
    assert_eq!(
        received.iter().map(|(_, d, _)| d).collect::<Vec<_>>(),
        expected.iter().map(|m| &m.data).collect::<Vec<_>>()
    );
    let span_recorded = (expected.last().unwrap().log_time - expected[0].log_time) as f64 * 1e-9;
    let span_replayed = received.last().unwrap().2 - received[0].2;
    assert!(
        (span_replayed - span_recorded / 2.0).abs() < 0.1,
        "rate 2: {span_replayed} s for {span_recorded} s recorded"
    );
    std::fs::remove_dir_all(dir).unwrap();
}

/// The `q` quantile of `v` (nearest rank).
fn quantile(v: &[f64], q: f64) -> f64 {
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    s[((s.len() - 1) as f64 * q).round() as usize]
}

/// Runs `bridge replay FILE` connected to a subscriber on `port`; returns key, payload and
/// receive time (s) of every sample.
async fn replay_into(port: u16, file: &std::path::Path, extra: &[&str]) -> Vec<(String, Vec<u8>, f64)> {
    let session = peer(Some(port), None).await;
    let got = Arc::new(Mutex::new(Vec::new()));
    let t0 = Instant::now();
    let sink = got.clone();
    let _sub = session
        .declare_subscriber("footfall/**")
        .callback(move |s| {
            let t = t0.elapsed().as_secs_f64();
            sink.lock().unwrap().push((s.key_expr().to_string(), s.payload().to_bytes().into_owned(), t));
        })
        .await
        .unwrap();
    let mut args = vec!["replay".to_string(), file.display().to_string(), "--wait".into(), "10".into()];
    args.extend(extra.iter().map(|s| s.to_string()));
    args.extend(zenoh_flags(None, Some(port)));
    let mut replay = Proc::bridge(&args);
    let status = tokio::task::spawn_blocking(move || {
        let status = replay.wait_timeout(Duration::from_secs(30));
        (status, replay.stderr())
    })
    .await
    .unwrap();
    assert!(status.0.success(), "replay failed: {}", status.1);
    tokio::time::sleep(Duration::from_millis(300)).await;
    session.close().await.unwrap();
    let got = got.lock().unwrap().clone();
    got
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sigkilled_recorder_leaves_a_readable_file() {
    let dir = tmp_dir("crash");
    let file = dir.join("crash.mcap");
    let mut recorder = start_recorder(&file, 17420, &[]);
    let session = peer(None, Some(17420)).await;
    let pubs = publishers(&session, &[&Topic::Clock.key_expr(DEFAULT_ROBOT)], CongestionControl::Block).await;
    let start = Instant::now();
    let mut sent: Vec<(Instant, Vec<u8>)> = Vec::new();
    let mut killed_at = None;
    for i in 0..700u64 {
        let t = i as f64 * 0.005;
        let payload = encode(&Clock { header: header(i, t), t }).unwrap();
        pubs[0].put(payload.clone()).await.unwrap();
        sent.push((Instant::now(), payload));
        if i == 530 {
            recorder.0.kill().unwrap();
            killed_at = Some(Instant::now());
        }
        tokio::time::sleep_until((start + Duration::from_millis(5 * (i + 1))).into()).await;
    }
    recorder.0.wait().unwrap();
    let killed_at = killed_at.unwrap();
    session.close().await.unwrap();

    let info = info_json(&file);
    assert_eq!(info["summary"], false);
    let recovered = info["messages"].as_u64().unwrap();
    let before_kill = sent.iter().filter(|(t, _)| *t <= killed_at).count() as u64;
    let a_second_before = sent.iter().filter(|(t, _)| *t + Duration::from_secs(1) <= killed_at).count() as u64;
    eprintln!("SIGKILL after {before_kill} messages: {recovered} recovered (at least {a_second_before} required)");
    assert!(recovered >= a_second_before && recovered <= before_kill, "{recovered} recovered of {before_kill}");
    assert_eq!(info["channels"][0]["schema_name"], "clock");
    assert_eq!(info["channels"][0]["messages"].as_u64(), Some(recovered));

    let text = {
        let mut p = Proc::bridge(&["info".into(), file.display().to_string()]);
        assert!(p.wait_timeout(Duration::from_secs(30)).success());
        p.stdout()
    };
    assert!(text.contains("summary:  missing") && text.contains(&format!("messages: {recovered}")), "{text}");

    let py = python_dump(&file, "stream");
    let py_msgs = py["messages"].as_array().unwrap();
    assert_eq!(py_msgs.len() as u64, recovered, "Python NonSeekingReader recovers a different count");
    eprintln!("Python NonSeekingReader: {} messages, stopped by {}", py_msgs.len(), py["error"]);
    for (m, (_, payload)) in py_msgs.iter().zip(&sent) {
        assert_eq!(m["data"].as_str().unwrap(), hex(payload));
    }

    let replayed = replay_into(17421, &file, &["--rate", "0"]).await;
    assert_eq!(replayed.len() as u64, recovered, "a cut-short file replays up to its last chunk");
    assert!(replayed.iter().zip(&sent).all(|((_, d, _), (_, p))| d == p));
    std::fs::remove_dir_all(dir).unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn malformed_payloads_are_recorded_as_is_and_rejected_by_decoding() {
    let dir = tmp_dir("malformed");
    let file = dir.join("malformed.mcap");
    let mut recorder = start_recorder(&file, 17430, &["--key", "footfall/**", "--key", "footfall/hrp2/map/obstacles"]);
    let session = peer(None, Some(17430)).await;
    let key = Topic::ObstacleMap.key_expr(DEFAULT_ROBOT);
    let pubs = publishers(&session, &[&key], CongestionControl::Block).await;
    let good = encode(&ObstacleMap {
        header: header(0, 1.0),
        circles: vec![Circle { x: 1.0, y: 0.0, radius: 0.5 }],
        polygons: vec![],
    })
    .unwrap();
    let payloads: Vec<Vec<u8>> = vec![
        good.clone(),
        br#"{"header":{"stamp":1,"frame":"world","seq":1},"circles":[{"x":1,"y":0,"radius":-0.5}],"polygons":[]}"#.to_vec(),
        br#"{"header":{"stamp":1,"frame":"world","seq":2},"circles":[],"polygons":[],"colour":"red"}"#.to_vec(),
        br#"{"header":{"stamp":1,"frame":"world","#.to_vec(),
        vec![0xff, 0xfe, 0x00, 0x01],
        Vec::new(),
        br#"{"header":{"stamp":1,"frame":"world","seq":3},"circles":[],"polygons":[{"points":[{"x":0,"y":0},{"x":2,"y":0},{"x":1,"y":0.5},{"x":2,"y":2},{"x":0,"y":2}]}]}"#.to_vec(),
        good,
    ];
    for p in &payloads {
        pubs[0].put(p.clone()).await.unwrap();
    }
    tokio::time::sleep(Duration::from_millis(500)).await;
    session.close().await.unwrap();
    assert!(recorder.terminate().success());
    let stderr = recorder.stderr();
    assert!(stderr.contains("(6 invalid)"), "the recorder should count 6 invalid samples: {stderr}");

    // The scene's obstacles channel holds one message per valid map; the raw channel every payload.
    let (read, scene): (Vec<_>, Vec<_>) = rust_messages(&file).into_iter().partition(|m| m.topic == key);
    assert_eq!(
        read.iter().map(|m| &m.data).collect::<Vec<_>>(),
        payloads.iter().collect::<Vec<_>>(),
        "bytes not recorded as is"
    );
    assert_eq!(scene.iter().map(|m| m.topic.as_str()).collect::<Vec<_>>(), ["/footfall/hrp2/scene/obstacles"; 2]);
    let errors: Vec<String> =
        read.iter().map(|m| decode::<ObstacleMap>(&m.data).map_or_else(|e| e.to_string(), |_| "ok".into())).collect();
    assert_eq!(errors[0], "ok");
    assert_eq!(errors[1], "obstacle_map: circles[0].radius = -0.5 is out of range: expected > 0");
    assert!(
        errors[2].starts_with("obstacle_map: payload has the wrong shape: unknown field `colour`"),
        "{}",
        errors[2]
    );
    for e in &errors[3..6] {
        assert!(e.starts_with("obstacle_map: payload is not valid JSON"), "{e}");
    }
    assert_eq!(errors[6], "obstacle_map: polygons[0] is not a convex polygon with non-zero area");
    assert_eq!(errors[7], "ok");
    std::fs::remove_dir_all(dir).unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn replay_loops_until_terminated() {
    let dir = tmp_dir("loop");
    let file = dir.join("loop.mcap");
    let key = Topic::Clock.key_expr(DEFAULT_ROBOT);
    let payloads: Vec<Vec<u8>> = (0..10u64)
        .map(|i| encode(&Clock { header: header(i, i as f64 * 0.02), t: i as f64 * 0.02 }).unwrap())
        .collect();
    {
        let mut w = mcap::Writer::new(std::io::BufWriter::new(std::fs::File::create(&file).unwrap())).unwrap();
        let schema = w.add_schema("clock", "jsonschema", Topic::Clock.schema_text().as_bytes()).unwrap();
        let channel = w.add_channel(schema, &key, "json", &Default::default()).unwrap();
        for (i, p) in payloads.iter().enumerate() {
            let t = 1_000_000_000 + i as u64 * 20_000_000;
            let header =
                mcap::records::MessageHeader { channel_id: channel, sequence: i as u32, log_time: t, publish_time: t };
            w.write_to_known_channel(&header, p).unwrap();
        }
        w.finish().unwrap();
    }
    let session = peer(Some(17415), None).await;
    let sub = session.declare_subscriber(key.clone()).await.unwrap();
    let mut args =
        vec!["replay".to_string(), file.display().to_string(), "--loop".into(), "--wait".into(), "10".into()];
    args.extend(zenoh_flags(None, Some(17415)));
    let mut replay = Proc::bridge(&args);
    let mut got = Vec::new();
    while got.len() < 25 {
        let s = tokio::time::timeout(Duration::from_secs(10), sub.recv_async())
            .await
            .expect("replay --loop stalled")
            .unwrap();
        got.push(s.payload().to_bytes().into_owned());
    }
    let status = tokio::task::spawn_blocking(move || replay.terminate()).await.unwrap();
    assert!(status.success(), "replay did not exit cleanly on SIGTERM");
    for (i, p) in got.iter().enumerate() {
        assert_eq!(p, &payloads[i % 10], "message {i} of the looped replay");
    }
    session.close().await.unwrap();
    std::fs::remove_dir_all(dir).unwrap();
}
