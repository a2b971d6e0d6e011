//! The Rust types and the JSON Schema files agree.
//!
//! Examples serialised by Rust validate against the schemas (checked by Python `jsonschema`),
//! and every mutation of them (field removed or added, wrong type, boundary value, ...) is
//! accepted by Rust decoding exactly when the schema accepts it.

use std::path::PathBuf;
use std::process::Command;
use std::sync::atomic::{AtomicUsize, Ordering};

use footfall_link::*;
use serde_json::{json, Value};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn python() -> String {
    std::env::var("FOOTFALL_PYTHON").unwrap_or_else(|_| root().join(".venv/bin/python").to_string_lossy().into_owned())
}

fn header(seq: u64) -> Header {
    Header::new(12.5, "world", seq)
}

fn foot(y: f64) -> FootPose {
    FootPose { x: 0.1, y, z: 0.0, yaw: 0.05 }
}

fn base() -> BaseState {
    BaseState {
        x: 0.1,
        y: 0.0,
        z: 0.65,
        qx: 0.0,
        qy: 0.0,
        qz: 0.0,
        qw: 1.0,
        vx: 0.2,
        vy: 0.0,
        vz: 0.0,
        wx: 0.0,
        wy: 0.0,
        wz: 0.1,
    }
}

/// One or more examples of every message, with non-empty arrays and both null and non-null options.
fn examples() -> Vec<AnyMessage> {
    vec![
        VelocityCommand { header: Header::new(3.0, "base", 7), vx: 0.3, vy: -0.05, wz: 0.1 }.into(),
        Goal { header: header(1), x: 4.0, y: -1.5, yaw: 1.57 }.into(),
        Waypoints {
            header: header(2),
            goal: Pose2 { x: 4.0, y: -1.5, yaw: 1.57 },
            waypoints: vec![Pose2 { x: 0.0, y: 0.0, yaw: 0.0 }, Pose2 { x: 2.0, y: -0.5, yaw: 0.7 }],
        }
        .into(),
        Waypoints { header: header(3), goal: Pose2 { x: 1.0, y: 0.0, yaw: 0.0 }, waypoints: vec![] }.into(),
        ObstacleMap {
            header: header(4),
            circles: vec![Circle { x: 2.0, y: 0.5, radius: 0.3 }],
            polygons: vec![Polygon::from_xy(&[[1.0, 1.0], [4.0, 1.0], [1.0, 4.0]])],
        }
        .into(),
        ObstacleMap { header: header(5), circles: vec![], polygons: vec![] }.into(),
        RobotState {
            header: header(6),
            t: 12.5,
            com: ComState { x: 0.01, y: 0.02, z: 0.8, vx: 0.2, vy: -0.01, ax: 0.1, ay: 0.3 },
            cop: Vec2 { x: 0.05, y: 0.09 },
            left_foot: foot(0.1),
            right_foot: foot(-0.1),
            support: Support::Double,
            mode: "walking".into(),
        }
        .into(),
        FootstepPlan {
            header: header(7),
            iteration: 42,
            status: "solved".into(),
            support_foot: SupportFoot { side: Side::Left, x: 0.0, y: 0.1, yaw: 0.0 },
            steps: vec![
                Footstep { side: Side::Right, x: 0.2, y: -0.1, yaw: 0.0, t_land: 13.3 },
                Footstep { side: Side::Left, x: 0.4, y: 0.1, yaw: 0.0, t_land: 14.1 },
            ],
        }
        .into(),
        Trajectory {
            header: header(8),
            samples: (0..3)
                .map(|i| TrajectorySample {
                    t: 12.5 + 0.005 * i as f64,
                    com: Point3 { x: 0.01 * i as f64, y: 0.0, z: 0.8 },
                    cop: Vec2 { x: 0.0, y: 0.1 },
                    left_foot: foot(0.1),
                    right_foot: foot(-0.1),
                })
                .collect(),
        }
        .into(),
        Diagnostics {
            header: header(9),
            iterations: 120,
            solver: "clarabel".into(),
            solve_us_median: 850.0,
            solve_us_p99: 2100.5,
            qp_failures: 1,
            fallbacks: 1,
            deadline_misses: 0,
            rejected_messages: 3,
            last_fallback_reason: Some("qp_failed".into()),
            mode: "walking".into(),
            fell_at: None,
            fall_reason: None,
        }
        .into(),
        Diagnostics {
            header: header(10),
            iterations: 0,
            solver: "clarabel".into(),
            solve_us_median: 0.0,
            solve_us_p99: 0.0,
            qp_failures: 0,
            fallbacks: 0,
            deadline_misses: 0,
            rejected_messages: 0,
            last_fallback_reason: None,
            mode: "fallen".into(),
            fell_at: Some(3.25),
            fall_reason: Some("not_capturable".into()),
        }
        .into(),
        Clock { header: header(11), t: 0.0 }.into(),
        Push { header: header(12), fx: 120.0, fy: -40.0, duration: 0.1 }.into(),
        Joints {
            header: header(13),
            t: 0.5,
            base: base(),
            joints: vec![
                JointReference { name: "RLEG_JOINT0".into(), q: 0.01, qdot: -0.2 },
                JointReference { name: "LLEG_JOINT0".into(), q: -0.02, qdot: 0.0 },
            ],
        }
        .into(),
        MeasuredState {
            header: header(14),
            t: 0.5,
            base: base(),
            com: MeasuredCom { x: 0.1, y: 0.01, z: 0.8, vx: 0.2, vy: -0.05, vz: 0.0 },
            cop: MeasuredCop { x: 0.1, y: 0.09, valid: true },
            contacts: Contacts {
                left: Contact { in_contact: true, force: 560.0 },
                right: Contact { in_contact: false, force: 0.0 },
            },
            joints: vec![JointReference { name: "RLEG_JOINT0".into(), q: 0.01, qdot: -0.2 }],
            fallen: false,
            soles: Some(Soles {
                left: SolePose { x: 0.1, y: 0.1, z: 0.0, yaw: 0.05 },
                right: SolePose { x: 0.3, y: -0.1, z: 0.04, yaw: -0.1 },
            }),
            halted: true,
        }
        .into(),
    ]
}

/// Every single-point mutation of `v`, each with a description.
fn mutations(v: &Value, path: &str, out: &mut Vec<(String, Value)>, rebuild: &dyn Fn(Value) -> Value) {
    let mut push = |what: &str, new: Value| out.push((format!("{path}: {what}"), rebuild(new)));
    match v {
        Value::Object(map) => {
            for key in map.keys() {
                let mut m = map.clone();
                m.remove(key);
                push(&format!("remove {key}"), Value::Object(m));
            }
            let mut m = map.clone();
            m.insert("extra".into(), json!(0));
            push("add extra field", Value::Object(m));
            push("array instead of object", json!([]));
            for (key, child) in map {
                let sub = |new: Value| {
                    let mut m = map.clone();
                    m.insert(key.clone(), new);
                    rebuild(Value::Object(m))
                };
                mutations(child, &format!("{path}.{key}"), out, &sub);
            }
        }
        Value::Array(items) => {
            push("object instead of array", json!({}));
            push("empty", json!([]));
            if let Some(first) = items.first() {
                let mut longer = items.clone();
                longer.push(first.clone());
                push("append a copy of the first item", Value::Array(longer));
            }
            for (i, child) in items.iter().enumerate() {
                let sub = |new: Value| {
                    let mut a = items.clone();
                    a[i] = new;
                    rebuild(Value::Array(a))
                };
                mutations(child, &format!("{path}[{i}]"), out, &sub);
            }
        }
        Value::Number(_) => {
            for new in [
                json!("1"),
                Value::Null,
                json!(-1),
                json!(0),
                json!(0.0),
                json!(1.5),
                json!(3.0),
                json!(-0.25),
                json!(1e300),
                json!(9007199254740991u64),
                json!(9007199254740992u64),
            ] {
                push(&format!("number -> {new}"), new);
            }
        }
        Value::String(_) => {
            for new in [json!(5), json!(""), json!("bogus"), json!("left"), json!("double"), Value::Null] {
                push(&format!("string -> {new}"), new);
            }
        }
        Value::Null => {
            for new in [json!("reason"), json!(0), json!(false)] {
                push(&format!("null -> {new}"), new);
            }
        }
        Value::Bool(_) => push("bool -> null", Value::Null),
    }
}

struct Case {
    topic: Topic,
    what: String,
    payload: String,
}

/// Runs the Python validator on every case: `Some(error)` where the schema rejects it.
fn schema_verdicts(cases: &[Case]) -> Vec<Option<String>> {
    static CALLS: AtomicUsize = AtomicUsize::new(0);
    let call = CALLS.fetch_add(1, Ordering::Relaxed);
    let dir = std::env::temp_dir().join(format!("footfall-conformance-{}-{call}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("cases.json");
    let list: Vec<Value> =
        cases.iter().map(|c| json!({"schema": c.topic.schema_name(), "payload": c.payload})).collect();
    std::fs::write(&file, serde_json::to_vec(&list).unwrap()).unwrap();
    let out = Command::new(python())
        .arg(root().join("bridge/link/tests/schema_check.py"))
        .arg(root().join("config/schemas"))
        .arg(&file)
        .output()
        .expect("run the Python schema validator (set FOOTFALL_PYTHON)");
    std::fs::remove_dir_all(&dir).unwrap();
    assert!(out.status.success(), "validator failed: {}", String::from_utf8_lossy(&out.stderr));
    let verdicts: Vec<Value> = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(verdicts.len(), cases.len());
    verdicts.iter().map(|v| v["error"].as_str().map(str::to_string)).collect()
}

#[test]
fn every_topic_has_an_example() {
    let mut topics: Vec<Topic> = examples().iter().map(AnyMessage::topic).collect();
    topics.dedup();
    assert_eq!(topics, Topic::ALL.to_vec());
}

#[test]
fn rust_examples_validate_against_the_schemas() {
    let cases: Vec<Case> = examples()
        .iter()
        .map(|m| Case {
            topic: m.topic(),
            what: format!("example {}", m.header().seq),
            payload: serde_json::to_string(m).unwrap(),
        })
        .collect();
    for (case, verdict) in cases.iter().zip(schema_verdicts(&cases)) {
        assert_eq!(verdict, None, "{} {}: {}", case.topic.schema_name(), case.what, case.payload);
        let back = decode_any(case.topic, case.payload.as_bytes()).unwrap();
        assert_eq!(serde_json::to_string(&back).unwrap(), case.payload);
    }
}

#[test]
fn rust_decoding_agrees_with_the_schemas_on_mutations() {
    let mut cases = Vec::new();
    for msg in examples() {
        let value = serde_json::to_value(&msg).unwrap();
        let mut muts = Vec::new();
        mutations(&value, "$", &mut muts, &|v| v);
        muts.push(("not JSON".into(), Value::Null));
        for (what, new) in muts {
            let payload = if what == "not JSON" { "{\"header\": {".to_string() } else { new.to_string() };
            cases.push(Case { topic: msg.topic(), what, payload });
        }
    }
    let verdicts = schema_verdicts(&cases);
    let (mut valid, mut invalid, mut disagree) = (0, 0, Vec::new());
    for (case, schema_err) in cases.iter().zip(&verdicts) {
        let rust = decode_any(case.topic, case.payload.as_bytes());
        match (schema_err, &rust) {
            (None, Ok(_)) => valid += 1,
            (Some(_), Err(_)) => invalid += 1,
            (None, Err(e)) => {
                disagree.push(format!("{} {}: schema accepts, Rust rejects: {e}", case.topic.schema_name(), case.what))
            }
            (Some(s), Ok(_)) => {
                disagree.push(format!("{} {}: Rust accepts, schema rejects: {s}", case.topic.schema_name(), case.what))
            }
        }
    }
    assert!(disagree.is_empty(), "{} disagreements:\n{}", disagree.len(), disagree.join("\n"));
    assert!(valid > 100 && invalid > 500, "too few cases: {valid} valid, {invalid} invalid");
    eprintln!("{} cases: {valid} valid, {invalid} invalid, Rust and schema agree on all", cases.len());
}

#[test]
fn decoding_rejects_what_the_schema_cannot_express() {
    let map = |points: &str| {
        format!(r#"{{"header":{{"stamp":0,"frame":"world","seq":0}},"circles":[],"polygons":[{{"points":{points}}}]}}"#)
    };
    let dart = map(r#"[{"x":0,"y":0},{"x":2,"y":0},{"x":1,"y":0.5},{"x":2,"y":2},{"x":0,"y":2}]"#);
    let err = decode::<ObstacleMap>(dart.as_bytes()).unwrap_err();
    assert!(matches!(err.invalid(), Some(Invalid::NotConvex { field }) if field == "polygons[0]"), "{err}");
    let cases = [dart, map(r#"[{"x":0,"y":0},{"x":1,"y":0},{"x":2,"y":0}]"#)];
    let checked: Vec<Case> = cases
        .iter()
        .map(|p| Case { topic: Topic::ObstacleMap, what: "non-convex".into(), payload: p.clone() })
        .collect();
    assert!(schema_verdicts(&checked).iter().all(Option::is_none), "the schema itself accepts non-convex polygons");
    for payload in &cases {
        assert!(decode::<ObstacleMap>(payload.as_bytes()).is_err(), "{payload}");
    }
    let huge = decode::<Clock>(br#"{"header":{"stamp":0,"frame":"w","seq":0},"t":1e400}"#);
    assert!(huge.is_err(), "1e400 overflows to infinity and must be rejected");
}
