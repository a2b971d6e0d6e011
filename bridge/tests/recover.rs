//! `bridge recover`: recordings cut short (bytes cut off a valid file; a SIGKILLed `bridge
//! record`) are rewritten as well-formed MCAP files that the independent Python `mcap` package
//! opens with `make_reader`, holding the original's first N messages.
//!
//! Ports 17480-17489.

use crate::common;

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use common::*;
use footfall_link::*;
use serde_json::Value;
use zenoh::qos::CongestionControl;

/// Runs `bridge recover IN --out OUT`; returns the exit status success and stderr.
fn run_recover(input: &Path, out: &Path) -> (bool, String) {
    let mut p = Proc::bridge(&[
        "recover".into(),
        input.display().to_string(),
        "--out".into(),
        out.display().to_string(),
        "--progress".into(),
        "0".into(),
    ]);
    let ok = p.wait_timeout(Duration::from_secs(60)).success();
    (ok, p.stderr())
}

/// The number in "recovered N messages" of the recover report.
fn recovered_count(stderr: &str) -> u64 {
    let rest = stderr.split("recovered ").nth(1).unwrap_or_else(|| panic!("no count in: {stderr}"));
    rest.split_whitespace().next().unwrap().parse().unwrap()
}

/// A recording written like `bridge record` writes one (zstd chunks closed every 40 messages,
/// no seeking), with two schema'd channels, one without schema and a metadata record.
fn write_recording(file: &Path) -> u64 {
    let mut w = mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        .disable_seeking(true)
        .profile("")
        .create(std::io::BufWriter::new(std::fs::File::create(file).unwrap()))
        .unwrap();
    let enc = |e: &str| [("zenoh.encoding".to_string(), e.to_string())].into();
    let clock_schema = w.add_schema("clock", "jsonschema", Topic::Clock.schema_text().as_bytes()).unwrap();
    let state_schema = w.add_schema("robot_state", "jsonschema", Topic::State.schema_text().as_bytes()).unwrap();
    let clock = w.add_channel(clock_schema, "footfall/hrp2/clock", "json", &enc("application/json")).unwrap();
    let state = w.add_channel(state_schema, "footfall/hrp2/state", "json", &enc("application/json")).unwrap();
    let raw = w.add_channel(0, "footfall/hrp2/debug/raw", "zenoh/bytes", &enc("zenoh/bytes")).unwrap();
    let mut n = 0u64;
    for i in 0..400u64 {
        let t = 1_700_000_000_000_000_000 + i * 5_000_000;
        let (channel, data) = match i % 5 {
            0 => (raw, vec![0xde, 0xad, i as u8, (i >> 8) as u8]),
            1 | 3 => (state, format!(r#"{{"i":{i},"pad":"{}"}}"#, "x".repeat((i % 17) as usize)).into_bytes()),
            _ => (
                clock,
                encode(&Clock { header: Header::new(i as f64 * 0.005, "world", i), t: i as f64 * 0.005 }).unwrap(),
            ),
        };
        let header = mcap::records::MessageHeader {
            channel_id: channel,
            sequence: i as u32,
            log_time: t,
            publish_time: t - 1000,
        };
        w.write_to_known_channel(&header, &data).unwrap();
        n += 1;
        if i % 40 == 39 {
            w.flush().unwrap();
        }
        if i == 20 {
            w.write_metadata(&mcap::records::Metadata {
                name: "session".into(),
                metadata: [("robot".to_string(), "hrp2".to_string())].into(),
            })
            .unwrap();
        }
    }
    w.finish().unwrap();
    n
}

/// Chunks of a complete file as (start offset, end offset, messages), from its chunk indexes.
fn chunks(buf: &[u8]) -> Vec<(usize, usize, u64)> {
    let summary = mcap::Summary::read(buf).unwrap().expect("a summary");
    summary
        .chunk_indexes
        .iter()
        .map(|c| {
            let n = summary.stream_chunk(buf, c).unwrap().count() as u64;
            (c.chunk_start_offset as usize, (c.chunk_start_offset + c.chunk_length) as usize, n)
        })
        .collect()
}

/// The fields of a message as dumped by mcap_dump.py.
fn message_fields(m: &Value) -> (String, u64, u64, u64, String) {
    (
        m["topic"].as_str().unwrap().into(),
        m["log_time"].as_u64().unwrap(),
        m["publish_time"].as_u64().unwrap(),
        m["sequence"].as_u64().unwrap(),
        m["data"].as_str().unwrap().into(),
    )
}

/// Asserts that `recovered`, opened with Python's `make_reader`, holds exactly the first `n`
/// messages of `original` (also dumped with `make_reader`), with the same channels and schemas,
/// and a summary whose counts agree.
fn assert_first_messages(original: &Value, recovered: &Path, n: u64) {
    let rec = python_dump(recovered, "indexed");
    let want: Vec<_> = original["messages"].as_array().unwrap()[..n as usize].iter().map(message_fields).collect();
    let got: Vec<_> = rec["messages"].as_array().unwrap().iter().map(message_fields).collect();
    assert_eq!(got.len(), want.len(), "{} messages read back from {}", got.len(), recovered.display());
    assert!(got == want, "recovered messages differ from the original's first {n}");
    for (topic, c) in rec["channels"].as_object().unwrap() {
        let o = &original["channels"][topic];
        for field in ["id", "message_encoding", "metadata", "schema_name", "schema_encoding", "schema_data"] {
            assert_eq!(c[field], o[field], "{topic}: {field}");
        }
        assert_eq!(c["summary_count"], c["count"], "{topic}: summary statistics");
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn recover_files_cut_at_any_byte_into_well_formed_mcap() {
    let dir = tmp_dir("recover-cut");
    let file = dir.join("whole.mcap");
    let total = write_recording(&file);
    let buf = std::fs::read(&file).unwrap();
    let original = python_dump(&file, "indexed");
    assert_eq!(original["messages"].as_array().unwrap().len() as u64, total);
    let chunks = chunks(&buf);
    assert!(chunks.len() >= 8, "{} chunks", chunks.len());
    let before = |cut: usize| chunks.iter().filter(|c| c.1 <= cut).map(|c| c.2).sum::<u64>();
    let footer = mcap::read::footer(&buf).unwrap();
    let data_end = footer.summary_start as usize - (1 + 8 + 4);

    let (c2, c3) = (chunks[2], chunks[3]);
    let cuts: Vec<(&str, usize)> = vec![
        ("at a chunk boundary, as a killed recorder leaves it", c2.1),
        ("in the middle of a chunk", (c3.0 + c3.1) / 2),
        ("4 bytes into the record after a chunk", c3.1 + 4),
        ("before the data end record", data_end),
        ("in the summary", footer.summary_start as usize + 20),
        ("in the footer, after the data end record", buf.len() - 10),
    ];
    for (what, cut) in cuts {
        let cut_file = dir.join("cut.mcap");
        let out = dir.join("recovered.mcap");
        std::fs::write(&cut_file, &buf[..cut]).unwrap();
        assert!(python_dump_result(&cut_file, "indexed").is_err(), "{what}: make_reader opens the cut file");
        let (ok, stderr) = run_recover(&cut_file, &out);
        assert!(ok, "{what}: recover failed: {stderr}");
        let n = recovered_count(&stderr);
        let expected = if cut > data_end { total } else { before(cut) };
        eprintln!("cut {what} (byte {cut} of {}): {n} of {total} messages recovered", buf.len());
        assert_eq!(n, expected, "{what}: {stderr}");
        assert!(n > 0);
        if cut > data_end {
            assert!(stderr.contains("tail: intact"), "{what}: {stderr}");
        } else {
            assert!(stderr.contains("tail: cut"), "{what}: {stderr}");
            assert!(stderr.contains(&format!(" of {cut} bytes")), "{what}: {stderr}");
        }
        assert_first_messages(&original, &out, n);
        let info = info_json(&out);
        assert_eq!(info["summary"], true, "{what}");
        assert_eq!(info["messages"].as_u64(), Some(n), "{what}");
        let summary = mcap::Summary::read(&std::fs::read(&out).unwrap()).unwrap().unwrap();
        assert_eq!(summary.metadata_indexes.len(), 1, "{what}: the metadata record is kept");
        assert!(!dir.join("recovered.mcap.partial").exists());
    }
    std::fs::remove_dir_all(dir).unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn recover_a_sigkilled_recorder() {
    let dir = tmp_dir("recover-kill");
    let file = dir.join("crash.mcap");
    let mut recorder = start_recorder(&file, 17480, &[]);
    let session = peer(None, Some(17480)).await;
    let keys = [Topic::Clock.key_expr(DEFAULT_ROBOT), Topic::Diagnostics.key_expr(DEFAULT_ROBOT)];
    let pubs = publishers(&session, &[&keys[0], &keys[1]], CongestionControl::Block).await;
    let start = Instant::now();
    let mut sent: Vec<(String, Vec<u8>)> = Vec::new();
    for i in 0..400u64 {
        let t = i as f64 * 0.005;
        let payload = encode(&Clock { header: Header::new(t, "world", i), t }).unwrap();
        pubs[0].put(payload.clone()).await.unwrap();
        sent.push((keys[0].clone(), payload));
        if i % 50 == 0 {
            let payload = format!(r#"{{"i":{i}}}"#).into_bytes();
            pubs[1].put(payload.clone()).await.unwrap();
            sent.push((keys[1].clone(), payload));
        }
        if i == 300 {
            recorder.0.kill().unwrap();
        }
        tokio::time::sleep_until((start + Duration::from_millis(5 * (i + 1))).into()).await;
    }
    recorder.0.wait().unwrap();
    session.close().await.unwrap();

    // The problem: the indexed Python reader refuses the file, the stream reader reads it.
    let err = python_dump_result(&file, "indexed").expect_err("make_reader opened a file without summary");
    eprintln!("make_reader on the crashed file: {}", err.lines().last().unwrap_or(""));
    assert!(err.contains("RecordLengthLimitExceeded") || err.contains("McapError"), "{err}");
    let recipe = {
        let out = std::process::Command::new(python())
            .arg(root().join("bridge/tests/py/stream_recipe.py"))
            .arg(&file)
            .output()
            .unwrap();
        assert!(out.status.success(), "the README recipe failed: {}", String::from_utf8_lossy(&out.stderr));
        serde_json::from_slice::<Value>(&out.stdout).unwrap()
    };
    let linear = info_json(&file)["messages"].as_u64().unwrap();
    assert!(linear > 100, "{linear} messages recorded before the kill");
    assert_eq!(recipe["messages"].as_u64(), Some(linear), "the README recipe reads what the linear reader reads");

    let out = dir.join("recovered.mcap");
    let (ok, stderr) = run_recover(&file, &out);
    assert!(ok, "recover failed: {stderr}");
    eprint!("{stderr}");
    assert!(stderr.contains("tail: cut"), "{stderr}");
    let n = recovered_count(&stderr);
    assert_eq!(n, linear);
    let rec = python_dump(&out, "indexed");
    let got: Vec<(String, String)> = rec["messages"]
        .as_array()
        .unwrap()
        .iter()
        .map(|m| (m["topic"].as_str().unwrap().into(), m["data"].as_str().unwrap().into()))
        .collect();
    let want: Vec<(String, String)> = sent[..n as usize].iter().map(|(k, p)| (k.clone(), hex(p))).collect();
    assert_eq!(got, want, "the recovered file holds the first {n} messages sent");
    let recorded = rust_messages(&file);
    let recovered = rust_messages(&out);
    assert_eq!(recovered, recorded, "log and publish times kept");
    assert_eq!(rec["channels"][&keys[0]]["schema_name"], "clock");
    assert_eq!(rec["channels"][&keys[0]]["schema_data"], Topic::Clock.schema_text());
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn recover_refuses_what_it_cannot_recover() {
    let dir = tmp_dir("recover-bad");
    let out = dir.join("out.mcap");
    let garbage = dir.join("garbage.mcap");
    std::fs::write(&garbage, b"this is not an MCAP file at all").unwrap();
    let cases: Vec<(PathBuf, PathBuf, &str)> = vec![
        (garbage.clone(), out.clone(), "is not an MCAP file"),
        (dir.join("missing.mcap"), out.clone(), "cannot read"),
        (garbage.clone(), garbage.clone(), "is not an MCAP file"),
    ];
    for (input, output, message) in cases {
        let (ok, stderr) = run_recover(&input, &output);
        assert!(!ok, "recover {} succeeded", input.display());
        assert!(stderr.starts_with("bridge: ") && stderr.contains(message), "{stderr}");
        assert!(!stderr.contains("panicked"), "{stderr}");
        assert!(!out.exists() && !dir.join("out.mcap.partial").exists(), "output left behind");
    }
    let file = dir.join("whole.mcap");
    write_recording(&file);
    let (ok, stderr) = run_recover(&file, &file);
    assert!(!ok && stderr.contains("is the input file"), "{stderr}");
    assert_eq!(python_dump(&file, "indexed")["messages"].as_array().unwrap().len(), 400, "input untouched");
    std::fs::remove_dir_all(dir).unwrap();
}
