//! The Foxglove view of a Footfall namespace, built from its raw messages alone (no Zenoh, no
//! file): footprints, obstacles, the support polygon, the CoM path and the CoP as
//! `foxglove.SceneUpdate`, the robot's frames as `foxglove.FrameTransforms`, mode changes,
//! fallbacks and rejections as `foxglove.Log`, the planner's path as `foxglove.PosesInFrame`.
//!
//! Every output is stamped with the time of the message that caused it (the recorder's log time,
//! the live view's receive time), so the 3D panel finds the transforms at the playback time.

use std::collections::{HashMap, VecDeque};
use std::path::Path;

use footfall_link::{
    AnyMessage, Diagnostics, FootPose, FootstepPlan, ObstacleMap, RobotState, Side, Support, Waypoints,
};
use foxglove::messages::{
    line_primitive, log, Color, CubePrimitive, CylinderPrimitive, FrameTransform, FrameTransforms, KeyValuePair,
    LinePrimitive, Log, Point3, Pose, PosesInFrame, Quaternion, SceneEntity, SceneUpdate, SpherePrimitive, Timestamp,
    Vector3,
};
use foxglove::{Encode, Schema};

/// The world frame of every scene entity.
pub const WORLD: &str = "world";
/// Frame at the CoM, turned by the mean yaw of the feet; parent of the feet.
pub const BASE: &str = "base";
pub const LEFT_FOOT: &str = "left_foot";
pub const RIGHT_FOOT: &str = "right_foot";

/// Built-in robot description, the controller's default (`config/hrp2.toml`).
const BUILTIN_CONFIG: &str = include_str!("../../config/hrp2.toml");

/// Why the scene's robot geometry could not be read.
#[derive(Debug, thiserror::Error)]
pub enum SceneConfigError {
    #[error("cannot read {path}: {source}")]
    Read { path: String, source: std::io::Error },
    #[error("{path}: {source}")]
    Toml { path: String, source: toml::de::Error },
    #[error("{path}: {key} missing or not a positive number")]
    Key { path: String, key: &'static str },
}

/// Geometry and rates of the scene.
#[derive(Debug, Clone, PartialEq)]
pub struct SceneOptions {
    /// Sole size (m): `robot.foot_length`, `robot.foot_width`.
    pub foot_length: f64,
    pub foot_width: f64,
    /// CoP box about each ankle (m): `support_polygon.half_length`, `half_width`.
    pub cop_half_length: f64,
    pub cop_half_width: f64,
    /// Keep-out margin added to each obstacle's radius (m): `obstacles.security_margin`.
    pub security_margin: f64,
    /// Height of the drawn obstacles (m).
    pub obstacle_height: f64,
    /// Controller seconds between CoM/CoP/support updates, and between CoM path updates.
    pub scene_period: f64,
    pub path_update: f64,
    /// Controller seconds between CoM path points at first; when the path has `path_points`
    /// points, every other one is dropped and the spacing doubles (a whole walk stays in view).
    pub path_period: f64,
    pub path_points: usize,
    /// Seconds of CoP trail shown, and between its points.
    pub cop_trail: f64,
    pub cop_period: f64,
    /// Seconds of diagnostics time between two logs of the counters (fallbacks, QP failures,
    /// deadline misses, rejections): a change after a quiet spell is logged at once, later
    /// ones are summed over the period (diagnostics come every iteration, up to 200 Hz).
    pub log_period: f64,
}

impl Default for SceneOptions {
    fn default() -> Self {
        Self::from_toml(BUILTIN_CONFIG, "built-in config/hrp2.toml").expect("the built-in config is valid")
    }
}

impl SceneOptions {
    /// The geometry from a controller config's TOML text (other keys are ignored).
    pub fn from_toml(text: &str, path: &str) -> Result<Self, SceneConfigError> {
        let doc: toml::Table =
            toml::from_str(text).map_err(|source| SceneConfigError::Toml { path: path.to_string(), source })?;
        let get = |table: &str, key: &'static str| {
            doc.get(table)
                .and_then(|t| t.get(key))
                .and_then(|v| v.as_float().or_else(|| v.as_integer().map(|i| i as f64)))
                .filter(|v| v.is_finite() && *v > 0.0)
                .ok_or(SceneConfigError::Key { path: path.to_string(), key })
        };
        Ok(Self {
            foot_length: get("robot", "foot_length")?,
            foot_width: get("robot", "foot_width")?,
            cop_half_length: get("support_polygon", "half_length")?,
            cop_half_width: get("support_polygon", "half_width")?,
            security_margin: get("obstacles", "security_margin")?,
            obstacle_height: 0.5,
            scene_period: 0.1,
            path_update: 0.5,
            path_period: 0.05,
            path_points: 1000,
            cop_trail: 1.0,
            cop_period: 0.01,
            log_period: 1.0,
        })
    }

    /// From a config file, or the built-in one for `None`.
    pub fn load(path: Option<&Path>) -> Result<Self, SceneConfigError> {
        match path {
            None => Ok(Self::default()),
            Some(p) => {
                let name = p.display().to_string();
                let text = std::fs::read_to_string(p)
                    .map_err(|source| SceneConfigError::Read { path: name.clone(), source })?;
                Self::from_toml(&text, &name)
            }
        }
    }
}

/// One Foxglove message of the scene.
#[derive(Debug, Clone, PartialEq)]
pub enum Foxglove {
    Scene(SceneUpdate),
    Transforms(FrameTransforms),
    Log(Log),
    Poses(PosesInFrame),
}

impl Foxglove {
    /// Its schema (name `foxglove.<Type>`, encoding `protobuf`).
    pub fn schema(&self) -> Schema {
        match self {
            Foxglove::Scene(_) => SceneUpdate::get_schema(),
            Foxglove::Transforms(_) => FrameTransforms::get_schema(),
            Foxglove::Log(_) => Log::get_schema(),
            Foxglove::Poses(_) => PosesInFrame::get_schema(),
        }
        .expect("well-known types have a schema")
    }

    /// The message encoding of every Foxglove message (`protobuf`).
    pub fn message_encoding() -> String {
        SceneUpdate::get_message_encoding()
    }

    /// Protobuf bytes.
    pub fn encode(&self) -> Vec<u8> {
        let mut buf = Vec::new();
        let done = match self {
            Foxglove::Scene(m) => m.encode(&mut buf),
            Foxglove::Transforms(m) => m.encode(&mut buf),
            Foxglove::Log(m) => m.encode(&mut buf),
            Foxglove::Poses(m) => m.encode(&mut buf),
        };
        done.expect("a Vec grows as needed");
        buf
    }
}

/// A Foxglove message and the topic it goes out on.
#[derive(Debug, Clone, PartialEq)]
pub struct Output {
    pub topic: String,
    pub message: Foxglove,
}

/// The topics of one robot's scene: `/footfall/<robot>/<suffix>`.
pub mod topics {
    pub const FOOTSTEPS: &str = "scene/footsteps";
    pub const OBSTACLES: &str = "scene/obstacles";
    pub const COM: &str = "scene/com";
    pub const TRANSFORMS: &str = "tf";
    pub const LOG: &str = "log";
    pub const PATH: &str = "path";
    pub const ALL: [&str; 6] = [FOOTSTEPS, OBSTACLES, COM, TRANSFORMS, LOG, PATH];

    /// The full topic name (not a Zenoh key expression: replay leaves it alone).
    pub fn topic(robot: &str, suffix: &str) -> String {
        format!("/footfall/{robot}/{suffix}")
    }
}

const LEFT: Color = Color { r: 0.12, g: 0.35, b: 0.95, a: 1.0 };
const RIGHT: Color = Color { r: 0.85, g: 0.1, b: 0.75, a: 1.0 };
const OBSTACLE: Color = Color { r: 0.85, g: 0.1, b: 0.1, a: 0.9 };
const MARGIN: Color = Color { r: 0.1, g: 0.75, b: 0.2, a: 0.2 };
const COM_PATH: Color = Color { r: 1.0, g: 0.55, b: 0.0, a: 1.0 };
const COP: Color = Color { r: 0.1, g: 0.1, b: 0.1, a: 1.0 };
const SUPPORT: Color = Color { r: 0.1, g: 0.6, b: 0.1, a: 1.0 };

/// Slack on the periods (s): times are sums of 5 ms steps, a period of them may fall short of
/// the nominal one by a rounding error.
const TIME_EPS: f64 = 1e-6;

/// Sole thickness drawn (m).
const SOLE: f64 = 0.01;

fn alpha(c: Color, a: f64) -> Color {
    Color { a, ..c }
}

fn side_colour(side: Side) -> Color {
    match side {
        Side::Left => LEFT,
        Side::Right => RIGHT,
    }
}

fn yaw_quaternion(yaw: f64) -> Quaternion {
    let h = 0.5 * yaw;
    Quaternion { x: 0.0, y: 0.0, z: h.sin(), w: h.cos() }
}

fn pose(x: f64, y: f64, z: f64, yaw: f64) -> Pose {
    Pose { position: Some(Vector3 { x, y, z }), orientation: Some(yaw_quaternion(yaw)) }
}

fn timestamp(ns: u64) -> Timestamp {
    Timestamp::new((ns / 1_000_000_000) as u32, (ns % 1_000_000_000) as u32)
}

fn entity(id: &str, ns: u64) -> SceneEntity {
    SceneEntity { timestamp: Some(timestamp(ns)), frame_id: WORLD.into(), id: id.into(), ..Default::default() }
}

/// Entity metadata naming the message it was drawn from (`seq`, `stamp`, more).
fn source(h: &footfall_link::Header, more: &[(&str, String)]) -> Vec<KeyValuePair> {
    let kv = |key: &str, value: String| KeyValuePair { key: key.into(), value };
    let mut v = vec![kv("seq", h.seq.to_string()), kv("stamp", h.stamp.to_string())];
    v.extend(more.iter().map(|(k, val)| kv(k, val.clone())));
    v
}

fn line(kind: line_primitive::Type, points: Vec<Point3>, thickness: f64, color: Color) -> LinePrimitive {
    LinePrimitive {
        r#type: kind as i32,
        pose: Some(pose(0.0, 0.0, 0.0, 0.0)),
        thickness,
        scale_invariant: false,
        points,
        color: Some(color),
        ..Default::default()
    }
}

fn sphere(x: f64, y: f64, z: f64, d: f64, color: Color) -> SpherePrimitive {
    SpherePrimitive { pose: Some(pose(x, y, z, 0.0)), size: Some(Vector3 { x: d, y: d, z: d }), color: Some(color) }
}

/// A landed or planned footprint.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Footprint {
    pub side: Side,
    pub x: f64,
    pub y: f64,
    pub yaw: f64,
}

impl Footprint {
    fn same_place(&self, o: &Footprint) -> bool {
        self.side == o.side && (self.x - o.x).hypot(self.y - o.y) < 1e-3 && (self.yaw - o.yaw).abs() < 1e-2
    }
}

fn mean_yaw(a: f64, b: f64) -> f64 {
    (a.sin() + b.sin()).atan2(a.cos() + b.cos())
}

/// Convex hull (counter-clockwise, Andrew's monotone chain).
fn hull(mut p: Vec<[f64; 2]>) -> Vec<[f64; 2]> {
    p.sort_by(|a, b| a[0].total_cmp(&b[0]).then(a[1].total_cmp(&b[1])));
    p.dedup();
    if p.len() < 3 {
        return p;
    }
    let cross = |o: [f64; 2], a: [f64; 2], b: [f64; 2]| (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0]);
    let mut h: Vec<[f64; 2]> = Vec::with_capacity(2 * p.len());
    for pass in [p.clone(), p.into_iter().rev().collect()] {
        let start = h.len();
        for q in pass {
            while h.len() >= start + 2 && cross(h[h.len() - 2], h[h.len() - 1], q) <= 0.0 {
                h.pop();
            }
            h.push(q);
        }
        h.pop();
    }
    h
}

/// The scene of one robot namespace.
#[derive(Debug, Default)]
struct RobotScene {
    landed: Vec<Footprint>,
    com_path: Vec<Point3>,
    path_spacing: f64,
    last_path_point: Option<f64>,
    last_path_update: Option<f64>,
    cop_trail: VecDeque<(f64, Point3)>,
    last_scene_t: Option<f64>,
    last_plan_stamp: Option<f64>,
    mode: Option<String>,
    diagnostics: Option<Diagnostics>,
    /// The diagnostics whose counters were last logged, and their stamp.
    logged: Option<(f64, Diagnostics)>,
}

/// Turns raw messages into scene outputs; one [`RobotScene`] per robot namespace.
#[derive(Debug, Default)]
pub struct SceneBuilder {
    opts: SceneOptions,
    robots: HashMap<String, RobotScene>,
}

impl SceneBuilder {
    pub fn new(opts: SceneOptions) -> Self {
        Self { opts, robots: HashMap::new() }
    }

    /// The outputs caused by `msg` of namespace `robot`, received at `ns` (Unix nanoseconds).
    pub fn on_message(&mut self, robot: &str, msg: &AnyMessage, ns: u64) -> Vec<Output> {
        let scene = self.robots.entry(robot.to_string()).or_default();
        let out = |suffix: &str, message: Foxglove| Output { topic: topics::topic(robot, suffix), message };
        let opts = &self.opts;
        match msg {
            AnyMessage::RobotState(s) => {
                let mut v = vec![out(topics::TRANSFORMS, Foxglove::Transforms(transforms(s, ns)))];
                if let Some(log) = scene.mode_change(robot, s, ns) {
                    v.push(out(topics::LOG, Foxglove::Log(log)));
                }
                if let Some(update) = scene.on_state(opts, s, ns) {
                    v.push(out(topics::COM, Foxglove::Scene(update)));
                }
                v
            }
            AnyMessage::FootstepPlan(p) => {
                scene.on_plan(opts, p, ns).map(|u| out(topics::FOOTSTEPS, Foxglove::Scene(u))).into_iter().collect()
            }
            AnyMessage::ObstacleMap(m) => vec![out(topics::OBSTACLES, Foxglove::Scene(obstacles(opts, m, ns)))],
            AnyMessage::Waypoints(w) => vec![out(topics::PATH, Foxglove::Poses(path(w, ns)))],
            AnyMessage::Diagnostics(d) => scene
                .on_diagnostics(opts, robot, d, ns)
                .into_iter()
                .map(|l| out(topics::LOG, Foxglove::Log(l)))
                .collect(),
            _ => Vec::new(),
        }
    }

    /// The landed footprints of `robot` so far, oldest first.
    pub fn landed(&self, robot: &str) -> &[Footprint] {
        self.robots.get(robot).map_or(&[], |r| r.landed.as_slice())
    }
}

fn log(robot: &str, level: log::Level, message: String, ns: u64) -> Log {
    Log {
        timestamp: Some(timestamp(ns)),
        level: level as i32,
        message,
        name: format!("footfall/{robot}/controller"),
        file: String::new(),
        line: 0,
    }
}

/// world -> base (at the CoM, the feet's mean yaw) -> each foot.
fn transforms(s: &RobotState, ns: u64) -> FrameTransforms {
    let yaw = mean_yaw(s.left_foot.yaw, s.right_foot.yaw);
    let (c, sn) = (yaw.cos(), yaw.sin());
    let tf = |parent: &str, child: &str, x: f64, y: f64, z: f64, yaw: f64| FrameTransform {
        timestamp: Some(timestamp(ns)),
        parent_frame_id: parent.into(),
        child_frame_id: child.into(),
        translation: Some(Vector3 { x, y, z }),
        rotation: Some(yaw_quaternion(yaw)),
    };
    let foot = |child: &str, f: &FootPose| {
        let (dx, dy, dz) = (f.x - s.com.x, f.y - s.com.y, f.z - s.com.z);
        tf(BASE, child, c * dx + sn * dy, -sn * dx + c * dy, dz, f.yaw - yaw)
    };
    FrameTransforms {
        transforms: vec![
            tf(WORLD, BASE, s.com.x, s.com.y, s.com.z, yaw),
            foot(LEFT_FOOT, &s.left_foot),
            foot(RIGHT_FOOT, &s.right_foot),
        ],
    }
}

impl RobotScene {
    fn land(&mut self, f: Footprint) {
        if !self.landed.iter().rev().find(|l| l.side == f.side).is_some_and(|l| l.same_place(&f)) {
            self.landed.push(f);
        }
    }

    fn mode_change(&mut self, robot: &str, s: &RobotState, ns: u64) -> Option<Log> {
        if self.mode.as_deref() == Some(s.mode.as_str()) {
            return None;
        }
        let text = match self.mode.replace(s.mode.clone()) {
            Some(old) => format!("mode {old} -> {} at t = {:.3} s", s.mode, s.t),
            None => format!("mode {} at t = {:.3} s", s.mode, s.t),
        };
        let level = if s.mode == "fallen" { log::Level::Error } else { log::Level::Info };
        Some(log(robot, level, text, ns))
    }

    /// Keeps the paths; every `scene_period` of controller time, the CoM/CoP/support update.
    fn on_state(&mut self, o: &SceneOptions, s: &RobotState, ns: u64) -> Option<SceneUpdate> {
        let foot = |side, f: &FootPose| Footprint { side, x: f.x, y: f.y, yaw: f.yaw };
        if self.landed.is_empty() {
            self.land(foot(Side::Left, &s.left_foot));
            self.land(foot(Side::Right, &s.right_foot));
        }
        let com = Point3 { x: s.com.x, y: s.com.y, z: s.com.z };
        // Time running backwards (a restarted controller or replay) starts the paths over.
        if self.last_path_point.is_some_and(|t| s.t < t) {
            self.com_path.clear();
            self.cop_trail.clear();
            (self.last_path_point, self.last_path_update, self.last_scene_t) = (None, None, None);
            self.path_spacing = 0.0;
        }
        if self.last_path_point.is_none_or(|t| s.t - t >= self.path_spacing - TIME_EPS) {
            if self.com_path.len() >= o.path_points {
                let mut keep = false;
                self.com_path.retain(|_| {
                    keep = !keep;
                    keep
                });
                self.path_spacing *= 2.0;
            }
            self.path_spacing = self.path_spacing.max(o.path_period);
            self.com_path.push(com);
            self.last_path_point = Some(s.t);
        }
        if self.cop_trail.back().is_none_or(|(t, _)| s.t - t >= o.cop_period - TIME_EPS) {
            self.cop_trail.push_back((s.t, Point3 { x: s.cop.x, y: s.cop.y, z: 0.002 }));
        }
        while self.cop_trail.front().is_some_and(|(t, _)| s.t - t > o.cop_trail) {
            self.cop_trail.pop_front();
        }
        if self.last_scene_t.is_some_and(|t| s.t - t < o.scene_period - TIME_EPS) {
            return None;
        }
        self.last_scene_t = Some(s.t);
        let mut entities = Vec::with_capacity(4);
        if self.last_path_update.is_none_or(|t| s.t - t >= o.path_update - TIME_EPS) {
            self.last_path_update = Some(s.t);
            let mut path = entity("com_path", ns);
            path.lines.push(line(line_primitive::Type::LineStrip, self.com_path.clone(), 0.01, COM_PATH));
            entities.push(path);
        }
        let mut com_now = entity("com", ns);
        com_now.spheres.push(sphere(com.x, com.y, com.z, 0.06, COM_PATH));
        let mut cop = entity("cop", ns);
        cop.lines.push(line(
            line_primitive::Type::LineStrip,
            self.cop_trail.iter().map(|(_, p)| *p).collect(),
            0.005,
            COP,
        ));
        cop.spheres.push(sphere(s.cop.x, s.cop.y, 0.002, 0.025, COP));
        let mut support = entity("support", ns);
        let polygon = support_polygon(o, s);
        let points = polygon.iter().map(|p| Point3 { x: p[0], y: p[1], z: 0.003 }).collect();
        support.lines.push(line(line_primitive::Type::LineLoop, points, 0.006, SUPPORT));
        entities.extend([com_now, cop, support]);
        Some(SceneUpdate { deletions: Vec::new(), entities })
    }

    /// Landed footprints (each new support foot) and the plan's footprints: on a landing, else
    /// at most every `scene_period` of plan time (plans come every 5 ms when re-planning at 5 ms).
    fn on_plan(&mut self, o: &SceneOptions, p: &FootstepPlan, ns: u64) -> Option<SceneUpdate> {
        let sf = &p.support_foot;
        let landed_before = self.landed.len();
        self.land(Footprint { side: sf.side, x: sf.x, y: sf.y, yaw: sf.yaw });
        let stamp = p.header.stamp;
        let due = self.last_plan_stamp.is_none_or(|t| stamp - t >= o.scene_period - TIME_EPS || stamp < t);
        if !due && self.landed.len() == landed_before {
            return None;
        }
        self.last_plan_stamp = Some(stamp);
        let cube = |f: &Footprint, a: f64| CubePrimitive {
            pose: Some(pose(f.x, f.y, 0.5 * SOLE, f.yaw)),
            size: Some(Vector3 { x: o.foot_length, y: o.foot_width, z: SOLE }),
            color: Some(alpha(side_colour(f.side), a)),
        };
        let mut landed = entity("landed", ns);
        landed.cubes = self.landed.iter().map(|f| cube(f, 0.85)).collect();
        let mut planned = entity("planned", ns);
        planned.metadata = source(&p.header, &[("iteration", p.iteration.to_string()), ("status", p.status.clone())]);
        planned.cubes =
            p.steps.iter().map(|s| cube(&Footprint { side: s.side, x: s.x, y: s.y, yaw: s.yaw }, 0.35)).collect();
        Some(SceneUpdate { deletions: Vec::new(), entities: vec![landed, planned] })
    }

    /// Logs the fall once, and what the counters (fallbacks, QP failures, deadline misses,
    /// rejected messages) gained since they were last logged, at most every `log_period`.
    fn on_diagnostics(&mut self, o: &SceneOptions, robot: &str, d: &Diagnostics, ns: u64) -> Vec<Log> {
        let prev = self.diagnostics.replace(d.clone());
        let stamp = d.header.stamp;
        // A restarted controller counts from 0 again.
        if self.logged.as_ref().is_some_and(|(t, _)| stamp < *t) {
            self.logged = None;
        }
        let mut logs = Vec::new();
        let due = self.logged.as_ref().is_none_or(|(t, _)| stamp - t >= o.log_period - TIME_EPS);
        if due {
            let before = |f: fn(&Diagnostics) -> u64| self.logged.as_ref().map_or(0, |(_, l)| f(l));
            let mut counter = |what: &str, now: u64, was: u64, detail: String| {
                if now > was {
                    let text = format!("{} {what} ({now} in all){detail}", now - was);
                    logs.push(log(robot, log::Level::Warning, text, ns));
                }
            };
            let reason = d.last_fallback_reason.as_ref().map_or(String::new(), |r| format!(", last: {r}"));
            counter("fallback(s)", d.fallbacks, before(|d| d.fallbacks), reason);
            counter("QP failure(s)", d.qp_failures, before(|d| d.qp_failures), String::new());
            counter("deadline miss(es)", d.deadline_misses, before(|d| d.deadline_misses), String::new());
            counter("rejected message(s)", d.rejected_messages, before(|d| d.rejected_messages), String::new());
            if !logs.is_empty() {
                self.logged = Some((stamp, d.clone()));
            }
        }
        if let (Some(t), None) = (d.fell_at, prev.as_ref().and_then(|p| p.fell_at)) {
            let why = d.fall_reason.as_deref().unwrap_or("unknown");
            logs.push(log(robot, log::Level::Error, format!("fell at t = {t:.3} s: {why}"), ns));
        }
        logs
    }
}

/// The CoP's support region: the box about the support ankle, or the hull of both in double support.
fn support_polygon(o: &SceneOptions, s: &RobotState) -> Vec<[f64; 2]> {
    let corners = |f: &FootPose| {
        let (c, sn) = (f.yaw.cos(), f.yaw.sin());
        [(1.0, 1.0), (-1.0, 1.0), (-1.0, -1.0), (1.0, -1.0)].map(|(a, b)| {
            let (dx, dy) = (a * o.cop_half_length, b * o.cop_half_width);
            [f.x + c * dx - sn * dy, f.y + sn * dx + c * dy]
        })
    };
    match s.support {
        Support::Left => corners(&s.left_foot).to_vec(),
        Support::Right => corners(&s.right_foot).to_vec(),
        Support::Double => hull([corners(&s.left_foot), corners(&s.right_foot)].concat()),
    }
}

/// Obstacles as cylinders, each with a translucent keep-out cylinder of radius `R + m`; polygons
/// as line loops at the floor and at the top.
fn obstacles(o: &SceneOptions, m: &ObstacleMap, ns: u64) -> SceneUpdate {
    let cylinder = |x, y, d: f64, h: f64, color| CylinderPrimitive {
        pose: Some(pose(x, y, 0.5 * h, 0.0)),
        size: Some(Vector3 { x: d, y: d, z: h }),
        bottom_scale: 1.0,
        top_scale: 1.0,
        color: Some(color),
    };
    let mut solid = entity("obstacles", ns);
    solid.metadata = source(&m.header, &[]);
    solid.cylinders =
        m.circles.iter().map(|c| cylinder(c.x, c.y, 2.0 * c.radius, o.obstacle_height, OBSTACLE)).collect();
    for p in &m.polygons {
        for z in [0.0, o.obstacle_height] {
            let points = p.points.iter().map(|q| Point3 { x: q.x, y: q.y, z }).collect();
            solid.lines.push(line(line_primitive::Type::LineLoop, points, 0.02, OBSTACLE));
        }
    }
    let mut margin = entity("margins", ns);
    margin.cylinders =
        m.circles.iter().map(|c| cylinder(c.x, c.y, 2.0 * (c.radius + o.security_margin), 0.02, MARGIN)).collect();
    SceneUpdate { deletions: Vec::new(), entities: vec![solid, margin] }
}

/// The planner's waypoints as poses in the world frame.
fn path(w: &Waypoints, ns: u64) -> PosesInFrame {
    PosesInFrame {
        timestamp: Some(timestamp(ns)),
        frame_id: WORLD.into(),
        poses: w.waypoints.iter().map(|p| pose(p.x, p.y, 0.0, p.yaw)).collect(),
    }
}
