//! The Foxglove scene built from raw messages, without Zenoh: footprints, transforms, obstacles,
//! logs, the planner's path, and the geometry read from the controller's config.

use bridge::scene::{topics, Foxglove, Output, SceneBuilder, SceneConfigError, SceneOptions};
use footfall_link::*;
use foxglove::messages::{log, FrameTransform, Log, Quaternion, SceneEntity, SceneUpdate};

const NS: u64 = 1_700_000_000_123_456_789;

fn opts() -> SceneOptions {
    SceneOptions::default()
}

fn state(t: f64, support: Support, mode: &str) -> RobotState {
    RobotState {
        header: Header::new(t, "world", (t * 200.0) as u64),
        t,
        com: ComState { x: 0.1 + t, y: 0.02, z: 0.814, vx: 0.2, vy: 0.0, ax: 0.0, ay: 0.0 },
        cop: Vec2 { x: 0.05 + t, y: 0.09 },
        left_foot: FootPose { x: 0.1, y: 0.1, z: 0.0, yaw: 0.2 },
        right_foot: FootPose { x: 0.3, y: -0.1, z: 0.03, yaw: -0.1 },
        support,
        mode: mode.into(),
    }
}

fn plan(iteration: u64, support: (Side, f64, f64, f64)) -> FootstepPlan {
    FootstepPlan {
        header: Header::new(iteration as f64 * 0.1, "world", iteration),
        iteration,
        status: "solved".into(),
        support_foot: SupportFoot { side: support.0, x: support.1, y: support.2, yaw: support.3 },
        steps: vec![
            Footstep { side: Side::Right, x: 0.25, y: -0.1, yaw: 0.05, t_land: 0.8 },
            Footstep { side: Side::Left, x: 0.45, y: 0.11, yaw: 0.1, t_land: 1.6 },
        ],
    }
}

fn diagnostics(fallbacks: u64, rejected: u64, fell_at: Option<f64>) -> Diagnostics {
    Diagnostics {
        header: Header::new(1.0, "world", 1),
        iterations: 10,
        solver: "active_set".into(),
        solve_us_median: 100.0,
        solve_us_p99: 300.0,
        qp_failures: 0,
        fallbacks,
        deadline_misses: 0,
        rejected_messages: rejected,
        last_fallback_reason: (fallbacks > 0).then(|| "qp_failed".into()),
        mode: "walking".into(),
        fell_at,
        fall_reason: fell_at.map(|_| "not_capturable".into()),
    }
}

fn on(b: &mut SceneBuilder, msg: impl Into<AnyMessage>) -> Vec<Output> {
    b.on_message("hrp2", &msg.into(), NS)
}

fn scene(out: &[Output], suffix: &str) -> SceneUpdate {
    let topic = topics::topic("hrp2", suffix);
    match out.iter().find(|o| o.topic == topic).map(|o| &o.message) {
        Some(Foxglove::Scene(s)) => s.clone(),
        other => panic!("no scene on {topic}: {other:?}"),
    }
}

fn logs(out: &[Output]) -> Vec<Log> {
    out.iter()
        .filter_map(|o| match &o.message {
            Foxglove::Log(l) => Some(l.clone()),
            _ => None,
        })
        .collect()
}

fn entity<'a>(s: &'a SceneUpdate, id: &str) -> &'a SceneEntity {
    s.entities.iter().find(|e| e.id == id).unwrap_or_else(|| panic!("no entity {id}"))
}

fn yaw(q: &Quaternion) -> f64 {
    assert!(q.x.abs() < 1e-12 && q.y.abs() < 1e-12 && (q.z.hypot(q.w) - 1.0).abs() < 1e-12);
    2.0 * q.z.atan2(q.w)
}

#[test]
fn footprints_are_the_plan_and_each_new_support_foot() {
    let mut b = SceneBuilder::new(opts());
    on(&mut b, state(0.0, Support::Double, "standing"));
    let s = scene(&on(&mut b, plan(1, (Side::Left, 0.1, 0.1, 0.2))), topics::FOOTSTEPS);
    let planned = &entity(&s, "planned").cubes;
    let p = plan(1, (Side::Left, 0.1, 0.1, 0.2));
    assert_eq!(planned.len(), p.steps.len());
    for (cube, step) in planned.iter().zip(&p.steps) {
        let pose = cube.pose.as_ref().unwrap();
        let at = pose.position.as_ref().unwrap();
        assert_eq!((at.x, at.y), (step.x, step.y));
        assert!((yaw(pose.orientation.as_ref().unwrap()) - step.yaw).abs() < 1e-12);
        let size = cube.size.as_ref().unwrap();
        assert_eq!((size.x, size.y), (0.2172, 0.138), "the sole of config/hrp2.toml");
        let c = cube.color.as_ref().unwrap();
        assert_eq!(c.b > c.g && c.r < 0.5, step.side == Side::Left, "left blue, right magenta");
    }
    // The initial stance (both feet) is landed; the same support foot again adds nothing.
    assert_eq!(b.landed("hrp2").len(), 2);
    on(&mut b, plan(2, (Side::Left, 0.1, 0.1, 0.2)));
    assert_eq!(b.landed("hrp2").len(), 2);
    let s = scene(&on(&mut b, plan(9, (Side::Right, 0.25, -0.1, 0.05))), topics::FOOTSTEPS);
    let landed = &entity(&s, "landed").cubes;
    assert_eq!(landed.len(), 3);
    let last = landed[2].pose.as_ref().unwrap().position.as_ref().unwrap();
    assert_eq!((last.x, last.y), (0.25, -0.1));
    assert_eq!(b.landed("hrp2")[2].side, Side::Right);
    let mut soon = plan(9, (Side::Right, 0.25, -0.1, 0.05));
    soon.header.stamp += 0.05;
    assert!(on(&mut b, soon.clone()).is_empty(), "plans within 0.1 s without a landing are not repeated");
    soon.header.stamp += 0.05;
    assert_eq!(on(&mut b, soon).len(), 1);
    assert!(s.entities.iter().all(|e| e.frame_id == "world" && e.timestamp.unwrap().total_nanos() == NS));
}

/// Composes two transforms (yaw-only rotations).
fn compose(a: &FrameTransform, b: &FrameTransform) -> (f64, f64, f64, f64) {
    let (ta, tb) = (a.translation.unwrap(), b.translation.unwrap());
    let ya = yaw(&a.rotation.unwrap());
    let (c, s) = (ya.cos(), ya.sin());
    (ta.x + c * tb.x - s * tb.y, ta.y + s * tb.x + c * tb.y, ta.z + tb.z, ya + yaw(&b.rotation.unwrap()))
}

#[test]
fn transforms_put_the_feet_where_the_state_has_them() {
    let mut b = SceneBuilder::new(opts());
    let s = state(0.5, Support::Left, "walking");
    let out = on(&mut b, s.clone());
    let Some(Foxglove::Transforms(tf)) = out.iter().find(|o| o.topic == "/footfall/hrp2/tf").map(|o| &o.message) else {
        panic!("no transforms: {out:?}")
    };
    let by_child = |c: &str| tf.transforms.iter().find(|t| t.child_frame_id == c).unwrap();
    let base = by_child("base");
    assert_eq!(base.parent_frame_id, "world");
    assert_eq!(base.translation.unwrap().x, s.com.x);
    for (frame, foot) in [("left_foot", s.left_foot), ("right_foot", s.right_foot)] {
        let t = by_child(frame);
        assert_eq!(t.parent_frame_id, "base");
        let (x, y, z, yw) = compose(base, t);
        assert!((x - foot.x).abs() < 1e-12 && (y - foot.y).abs() < 1e-12 && (z - foot.z).abs() < 1e-12);
        assert!((yw - foot.yaw).abs() < 1e-12, "{frame}");
    }
}

#[test]
fn com_scene_every_tenth_of_a_second_with_a_bounded_path() {
    let mut o = opts();
    o.path_points = 50;
    let mut b = SceneBuilder::new(o);
    let mut updates = 0;
    let mut last_path = 0;
    for i in 0..4000 {
        let mut st = state(i as f64 * 0.005, Support::Double, "walking");
        st.left_foot.yaw = 0.0;
        st.right_foot = FootPose { x: 0.1, y: -0.1, z: 0.0, yaw: 0.0 };
        let out = on(&mut b, st);
        if let Some(s) = out.iter().find(|o| o.topic.ends_with("/scene/com")) {
            let Foxglove::Scene(s) = &s.message else { panic!() };
            updates += 1;
            let support = entity(s, "support");
            assert_eq!(support.lines[0].points.len(), 4, "double support: the hull of two aligned boxes");
            if let Some(path) = s.entities.iter().find(|e| e.id == "com_path") {
                last_path = path.lines[0].points.len();
                assert!(last_path <= 50);
            }
        }
    }
    assert!((199..=201).contains(&updates), "{updates} CoM updates over 20 s");
    assert!(last_path >= 25, "the path thins out instead of forgetting the start: {last_path}");
}

#[test]
fn obstacles_with_their_margin() {
    let mut b = SceneBuilder::new(opts());
    let map = ObstacleMap {
        header: Header::new(0.0, "world", 0),
        circles: vec![Circle { x: 1.0, y: 0.2, radius: 0.3 }, Circle { x: 2.0, y: -1.0, radius: 0.1 }],
        polygons: vec![Polygon::from_xy(&[[3.0, 0.0], [4.0, 0.0], [3.5, 1.0]])],
    };
    let s = scene(&on(&mut b, map.clone()), topics::OBSTACLES);
    let solid = entity(&s, "obstacles");
    let margins = entity(&s, "margins");
    for (i, c) in map.circles.iter().enumerate() {
        assert_eq!(solid.cylinders[i].size.unwrap().x, 2.0 * c.radius);
        assert!((margins.cylinders[i].size.unwrap().x - 2.0 * (c.radius + 0.4)).abs() < 1e-12);
        assert!(margins.cylinders[i].color.unwrap().a < 0.5, "the margin is translucent");
        let p = margins.cylinders[i].pose.unwrap().position.unwrap();
        assert_eq!((p.x, p.y), (c.x, c.y));
    }
    assert_eq!(solid.lines.len(), 2, "the polygon at the floor and at the top");
    assert_eq!(solid.lines[0].points.len(), 3);
}

#[test]
fn logs_for_mode_changes_fallbacks_rejections_and_the_fall() {
    let mut b = SceneBuilder::new(opts());
    let first = logs(&on(&mut b, state(0.0, Support::Double, "standing")));
    assert_eq!(first.len(), 1);
    assert!(first[0].message.contains("mode standing"), "{first:?}");
    assert!(logs(&on(&mut b, state(0.005, Support::Double, "standing"))).is_empty());
    let change = logs(&on(&mut b, state(0.01, Support::Double, "walking")));
    assert!(change[0].message.contains("standing -> walking"), "{change:?}");
    assert_eq!(change[0].level, log::Level::Info as i32);

    assert!(logs(&on(&mut b, diagnostics(0, 0, None))).is_empty());
    assert!(logs(&on(&mut b, diagnostics(0, 0, None))).is_empty());
    let fb = logs(&on(&mut b, diagnostics(2, 1, None)));
    assert_eq!(fb.len(), 2, "{fb:?}");
    assert!(fb[0].message.contains("2 fallback(s)") && fb[0].message.contains("qp_failed"), "{fb:?}");
    assert!(fb[1].message.contains("1 rejected message(s)"), "{fb:?}");
    assert!(fb.iter().all(|l| l.level == log::Level::Warning as i32 && l.name == "footfall/hrp2/controller"));
    // Within a second of diagnostics time the counters are summed, not logged each time.
    let at = |stamp: f64, d: Diagnostics| Diagnostics { header: Header::new(stamp, "world", 2), ..d };
    assert!(logs(&on(&mut b, at(1.5, diagnostics(3, 1, None)))).is_empty());
    assert!(logs(&on(&mut b, at(1.9, diagnostics(5, 1, None)))).is_empty());
    let summed = logs(&on(&mut b, at(2.0, diagnostics(6, 1, None))));
    assert_eq!(summed.len(), 1, "{summed:?}");
    assert!(summed[0].message.starts_with("4 fallback(s) (6 in all)"), "{summed:?}");
    assert!(logs(&on(&mut b, at(3.5, diagnostics(6, 1, None)))).is_empty());
    let again = logs(&on(&mut b, at(3.6, diagnostics(7, 1, None))));
    assert!(
        again.len() == 1 && again[0].message.starts_with("1 fallback(s)"),
        "after a quiet spell at once: {again:?}"
    );
    let fell = logs(&on(&mut b, at(3.7, diagnostics(7, 1, Some(3.25)))));
    assert_eq!(fell.len(), 1, "the fall is logged at once: {fell:?}");
    assert!(fell[0].message.contains("3.250") && fell[0].message.contains("not_capturable"), "{fell:?}");
    // A restarted controller (time back to 0) counts from 0 again.
    b = SceneBuilder::new(opts());
    on(&mut b, at(5.0, diagnostics(2, 0, None)));
    let restarted = logs(&on(&mut b, at(0.1, diagnostics(1, 0, None))));
    assert!(restarted.len() == 1 && restarted[0].message.starts_with("1 fallback(s) (1 in all)"), "{restarted:?}");
    let mut b = SceneBuilder::new(opts());
    let fell = logs(&on(&mut b, diagnostics(0, 0, Some(3.25))));
    assert_eq!(fell.len(), 1);
    assert_eq!(fell[0].level, log::Level::Error as i32);
    assert!(logs(&on(&mut b, diagnostics(0, 0, Some(3.25)))).is_empty(), "the fall is logged once");
}

#[test]
fn waypoints_as_poses_in_the_world_frame() {
    let mut b = SceneBuilder::new(opts());
    let w = Waypoints {
        header: Header::new(0.0, "world", 0),
        goal: Pose2 { x: 4.0, y: 0.5, yaw: 0.0 },
        waypoints: vec![Pose2 { x: 1.0, y: 0.2, yaw: 0.3 }, Pose2 { x: 4.0, y: 0.5, yaw: 0.0 }],
    };
    let out = on(&mut b, w.clone());
    let [Output { topic, message: Foxglove::Poses(p) }] = out.as_slice() else { panic!("{out:?}") };
    assert_eq!(topic, "/footfall/hrp2/path");
    assert_eq!(p.frame_id, "world");
    for (pose, wp) in p.poses.iter().zip(&w.waypoints) {
        assert_eq!((pose.position.unwrap().x, pose.position.unwrap().y), (wp.x, wp.y));
        assert!((yaw(&pose.orientation.unwrap()) - wp.yaw).abs() < 1e-12);
    }
}

#[test]
fn robots_have_their_own_topics_and_other_topics_give_nothing() {
    let mut b = SceneBuilder::new(opts());
    let out = b.on_message("other", &state(0.0, Support::Double, "standing").into(), NS);
    assert!(out.iter().all(|o| o.topic.starts_with("/footfall/other/")));
    let clock = Clock { header: Header::new(0.0, "world", 0), t: 0.0 };
    assert!(on(&mut b, clock).is_empty());
}

#[test]
fn schemas_and_encoding_are_foxglove_protobuf() {
    let mut b = SceneBuilder::new(opts());
    let out = on(&mut b, plan(1, (Side::Left, 0.1, 0.1, 0.2)));
    let schema = out[0].message.schema();
    assert_eq!((schema.name.as_str(), schema.encoding.as_str()), ("foxglove.SceneUpdate", "protobuf"));
    assert_eq!(Foxglove::message_encoding(), "protobuf");
    assert!(out[0].message.encode().len() > 100);
}

#[test]
fn geometry_comes_from_the_config() {
    let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../config/hrp2.toml")).unwrap();
    let o = SceneOptions::from_toml(&text, "hrp2.toml").unwrap();
    assert_eq!(o, SceneOptions::default());
    assert_eq!((o.foot_length, o.foot_width, o.security_margin), (0.2172, 0.138, 0.4));
    let broken = text.replace("security_margin", "security_margin_typo");
    let err = SceneOptions::from_toml(&broken, "x.toml").unwrap_err();
    assert!(matches!(err, SceneConfigError::Key { key: "security_margin", .. }), "{err}");
}

#[test]
fn support_region_is_the_cop_box_of_the_support_feet() {
    let o = opts();
    let corners = |f: &FootPose| {
        let (c, s) = (f.yaw.cos(), f.yaw.sin());
        [(1.0, 1.0), (-1.0, 1.0), (-1.0, -1.0), (1.0, -1.0)]
            .map(|(a, b): (f64, f64)| (a * o.cop_half_length, b * o.cop_half_width))
            .map(|(dx, dy)| (f.x + c * dx - s * dy, f.y + s * dx + c * dy))
    };
    let region = |support| {
        let mut b = SceneBuilder::new(opts());
        let s = scene(&on(&mut b, state(0.0, support, "walking")), topics::COM);
        entity(&s, "support").lines[0].points.iter().map(|p| (p.x, p.y)).collect::<Vec<_>>()
    };
    let st = state(0.0, Support::Left, "walking");
    let left = region(Support::Left);
    assert_eq!(left.len(), 4);
    for (p, q) in left.iter().zip(corners(&st.left_foot)) {
        assert!((p.0 - q.0).abs() < 1e-12 && (p.1 - q.1).abs() < 1e-12, "{p:?} {q:?}");
    }
    // Turned feet in double support: a convex hull of more than 4 vertices holding all 8 corners.
    let both = region(Support::Double);
    assert!((5..=8).contains(&both.len()), "{both:?}");
    let n = both.len();
    for (x, y) in corners(&st.left_foot).into_iter().chain(corners(&st.right_foot)) {
        for i in 0..n {
            let (a, b) = (both[i], both[(i + 1) % n]);
            let cross = (b.0 - a.0) * (y - a.1) - (b.1 - a.1) * (x - a.0);
            assert!(cross >= -1e-12, "corner ({x}, {y}) outside the hull {both:?}");
        }
    }
}
