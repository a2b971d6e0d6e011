//! Message types, one per topic, mirroring `config/schemas/*.schema.json`.
//!
//! Every type denies unknown fields. [`Validate`] checks what serde cannot: finite numbers,
//! ranges (`radius > 0`, `stamp >= 0`, ...), non-empty names and convex polygons.

use std::fmt;

use serde::{Deserialize, Deserializer, Serialize};

use crate::Topic;

/// A value that failed validation, naming the field by its JSON path (`circles[2].radius`).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Invalid {
    #[error("{field} is not finite ({value})")]
    NonFinite { field: String, value: f64 },
    #[error("{field} = {value} is out of range: expected {expected}")]
    OutOfRange { field: String, value: String, expected: &'static str },
    #[error("{field} is not a convex polygon with non-zero area")]
    NotConvex { field: String },
}

/// A JSON path built lazily: only formatted when a check fails.
#[derive(Clone, Copy)]
pub enum Path<'a> {
    Root,
    Field(&'a Path<'a>, &'static str),
    Index(&'a Path<'a>, usize),
}

impl Path<'_> {
    /// The path of field `name` below `self`.
    pub fn field(&self, name: &'static str) -> Path<'_> {
        Path::Field(self, name)
    }

    /// The path of element `i` below `self`.
    pub fn index(&self, i: usize) -> Path<'_> {
        Path::Index(self, i)
    }
}

impl fmt::Display for Path<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Path::Root => f.write_str("$"),
            Path::Field(Path::Root, name) => f.write_str(name),
            Path::Field(parent, name) => write!(f, "{parent}.{name}"),
            Path::Index(parent, i) => write!(f, "{parent}[{i}]"),
        }
    }
}

/// Checks the constraints of a message that its serde shape does not express.
pub trait Validate {
    fn validate(&self, at: Path<'_>) -> Result<(), Invalid>;
}

fn finite(at: Path<'_>, v: f64) -> Result<(), Invalid> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(Invalid::NonFinite { field: at.to_string(), value: v })
    }
}

fn non_negative(at: Path<'_>, v: f64) -> Result<(), Invalid> {
    finite(at, v)?;
    if v >= 0.0 {
        Ok(())
    } else {
        Err(Invalid::OutOfRange { field: at.to_string(), value: v.to_string(), expected: ">= 0" })
    }
}

fn positive(at: Path<'_>, v: f64) -> Result<(), Invalid> {
    finite(at, v)?;
    if v > 0.0 {
        Ok(())
    } else {
        Err(Invalid::OutOfRange { field: at.to_string(), value: v.to_string(), expected: "> 0" })
    }
}

fn non_empty(at: Path<'_>, s: &str) -> Result<(), Invalid> {
    if s.is_empty() {
        Err(Invalid::OutOfRange { field: at.to_string(), value: "\"\"".into(), expected: "a non-empty string" })
    } else {
        Ok(())
    }
}

/// Checks the named `f64` fields of `$s` are finite.
macro_rules! finite_fields {
    ($s:expr, $at:expr, $($f:ident),+) => {
        $( finite($at.field(stringify!($f)), $s.$f)?; )+
    };
}

/// Deserialises an optional field that, when present, holds a value (`null` is refused, as the
/// schema does; a missing field is `None` through `#[serde(default)]`).
fn present<'de, D: Deserializer<'de>, T: Deserialize<'de>>(d: D) -> Result<Option<T>, D::Error> {
    T::deserialize(d).map(Some)
}

/// Largest count: 2^53 - 1, exact in a double (JSON readers in Python and JavaScript).
pub const MAX_COUNT: u64 = (1 << 53) - 1;

/// Deserialises a count: a JSON integer in `0..=MAX_COUNT`, also written as an integral float
/// (`3.0`), which JSON Schema's `integer` accepts too.
fn count<'de, D: Deserializer<'de>>(d: D) -> Result<u64, D::Error> {
    struct Count;
    impl serde::de::Visitor<'_> for Count {
        type Value = u64;
        fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
            f.write_str("an integer in 0..=2^53-1")
        }
        fn visit_u64<E: serde::de::Error>(self, v: u64) -> Result<u64, E> {
            if v <= MAX_COUNT {
                Ok(v)
            } else {
                Err(E::invalid_value(serde::de::Unexpected::Unsigned(v), &self))
            }
        }
        fn visit_i64<E: serde::de::Error>(self, v: i64) -> Result<u64, E> {
            match u64::try_from(v) {
                Ok(v) => self.visit_u64(v),
                Err(_) => Err(E::invalid_value(serde::de::Unexpected::Signed(v), &self)),
            }
        }
        fn visit_f64<E: serde::de::Error>(self, v: f64) -> Result<u64, E> {
            if v.fract() == 0.0 && (0.0..=MAX_COUNT as f64).contains(&v) {
                Ok(v as u64)
            } else {
                Err(E::invalid_value(serde::de::Unexpected::Float(v), &self))
            }
        }
    }
    d.deserialize_any(Count)
}

/// Common header of every message.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Header {
    /// Seconds, sim or wall time; `>= 0`.
    pub stamp: f64,
    /// Reference frame, e.g. `"world"` or `"base"`; non-empty.
    pub frame: String,
    /// Per-publisher sequence number.
    #[serde(deserialize_with = "count")]
    pub seq: u64,
}

impl Header {
    pub fn new(stamp: f64, frame: impl Into<String>, seq: u64) -> Self {
        Self { stamp, frame: frame.into(), seq }
    }
}

impl Validate for Header {
    fn validate(&self, at: Path<'_>) -> Result<(), Invalid> {
        non_negative(at.field("stamp"), self.stamp)?;
        non_empty(at.field("frame"), &self.frame)
    }
}

/// Planar pose: m, m, rad.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Pose2 {
    pub x: f64,
    pub y: f64,
    pub yaw: f64,
}

impl Validate for Pose2 {
    fn validate(&self, at: Path<'_>) -> Result<(), Invalid> {
        finite_fields!(self, at, x, y, yaw);
        Ok(())
    }
}

/// Planar point (m).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Vec2 {
    pub x: f64,
    pub y: f64,
}

impl Validate for Vec2 {
    fn validate(&self, at: Path<'_>) -> Result<(), Invalid> {
        finite_fields!(self, at, x, y);
        Ok(())
    }
}

/// Point in space (m).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Point3 {
    pub x: f64,
    pub y: f64,
    pub z: f64,
}

impl Validate for Point3 {
    fn validate(&self, at: Path<'_>) -> Result<(), Invalid> {
        finite_fields!(self, at, x, y, z);
        Ok(())
    }
}

/// Foot sole pose: m, m, m, rad.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FootPose {
    pub x: f64,
    pub y: f64,
    pub z: f64,
    pub yaw: f64,
}

impl Validate for FootPose {
    fn validate(&self, at: Path<'_>) -> Result<(), Invalid> {
        finite_fields!(self, at, x, y, z, yaw);
        Ok(())
    }
}

/// Which foot.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Side {
    Left,
    Right,
}

/// Current support phase.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Support {
    Left,
    Right,
    Double,
}

/// `cmd/velocity`: walking velocity in the robot frame (header frame `"base"`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VelocityCommand {
    pub header: Header,
    /// m/s forward.
    pub vx: f64,
    /// m/s left.
    pub vy: f64,
    /// rad/s yaw rate.
    pub wz: f64,
}

impl Validate for VelocityCommand {
    fn validate(&self, at: Path<'_>) -> Result<(), Invalid> {
        self.header.validate(at.field("header"))?;
        finite_fields!(self, at, vx, vy, wz);
        Ok(())
    }
}

/// `goal`: target pose in the world frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Goal {
    pub header: Header,
    pub x: f64,
    pub y: f64,
    pub yaw: f64,
}

impl Validate for Goal {
    fn validate(&self, at: Path<'_>) -> Result<(), Invalid> {
        self.header.validate(at.field("header"))?;
        finite_fields!(self, at, x, y, yaw);
        Ok(())
    }
}

fn validate_all<T: Validate>(at: Path<'_>, items: &[T]) -> Result<(), Invalid> {
    items.iter().enumerate().try_for_each(|(i, item)| item.validate(at.index(i)))
}

/// `plan/waypoints`: the planner's coarse path, world frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Waypoints {
    pub header: Header,
    pub goal: Pose2,
    pub waypoints: Vec<Pose2>,
}

impl Validate for Waypoints {
    fn validate(&self, at: Path<'_>) -> Result<(), Invalid> {
        self.header.validate(at.field("header"))?;
        self.goal.validate(at.field("goal"))?;
        validate_all(at.field("waypoints"), &self.waypoints)
    }
}

/// Circular obstacle (m).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Circle {
    pub x: f64,
    pub y: f64,
    /// `> 0`.
    pub radius: f64,
}

impl Validate for Circle {
    fn validate(&self, at: Path<'_>) -> Result<(), Invalid> {
        finite_fields!(self, at, x, y);
        positive(at.field("radius"), self.radius)
    }
}

/// Convex polygon obstacle: at least 3 vertices `{x, y}` in order (either winding).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Polygon {
    pub points: Vec<Vec2>,
}

impl Polygon {
    /// A polygon from `[x, y]` vertices.
    pub fn from_xy(points: &[[f64; 2]]) -> Self {
        Self { points: points.iter().map(|&[x, y]| Vec2 { x, y }).collect() }
    }

    /// The vertices as `[x, y]`.
    pub fn xy(&self) -> Vec<[f64; 2]> {
        self.points.iter().map(|p| [p.x, p.y]).collect()
    }

    /// True if the vertices form a simple convex polygon with non-zero area: every turn has
    /// the same sign (collinear and repeated vertices allowed) and the turns add up to one
    /// full revolution.
    pub fn is_convex(&self) -> bool {
        let mut p = self.xy();
        p.dedup();
        while p.len() > 1 && p.first() == p.last() {
            p.pop();
        }
        let n = p.len();
        if n < 3 {
            return false;
        }
        let unit = |a: [f64; 2], b: [f64; 2]| {
            let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
            let len = dx.hypot(dy);
            [dx / len, dy / len]
        };
        let (mut pos, mut neg, mut turning, mut area2) = (false, false, 0.0f64, 0.0f64);
        for i in 0..n {
            let (a, b, c) = (p[i], p[(i + 1) % n], p[(i + 2) % n]);
            let (e1, e2) = (unit(a, b), unit(b, c));
            let cross = e1[0] * e2[1] - e1[1] * e2[0];
            pos |= cross > 0.0;
            neg |= cross < 0.0;
            turning += cross.atan2(e1[0] * e2[0] + e1[1] * e2[1]);
            area2 += cross.abs();
        }
        !(pos && neg) && area2 > 0.0 && (turning.abs() - std::f64::consts::TAU).abs() < 1e-6
    }
}

impl Validate for Polygon {
    fn validate(&self, at: Path<'_>) -> Result<(), Invalid> {
        let points = at.field("points");
        for (i, pt) in self.points.iter().enumerate() {
            finite_fields!(pt, points.index(i), x, y);
        }
        if self.points.len() < 3 {
            return Err(Invalid::OutOfRange {
                field: points.to_string(),
                value: format!("{} points", self.points.len()),
                expected: "at least 3 points",
            });
        }
        if self.is_convex() {
            Ok(())
        } else {
            Err(Invalid::NotConvex { field: at.to_string() })
        }
    }
}

/// `map/obstacles`: obstacles in the world frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObstacleMap {
    pub header: Header,
    pub circles: Vec<Circle>,
    pub polygons: Vec<Polygon>,
}

impl Validate for ObstacleMap {
    fn validate(&self, at: Path<'_>) -> Result<(), Invalid> {
        self.header.validate(at.field("header"))?;
        validate_all(at.field("circles"), &self.circles)?;
        validate_all(at.field("polygons"), &self.polygons)
    }
}

/// Centre of mass: position (m), horizontal velocity (m/s) and acceleration (m/s²).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ComState {
    pub x: f64,
    pub y: f64,
    pub z: f64,
    pub vx: f64,
    pub vy: f64,
    pub ax: f64,
    pub ay: f64,
}

impl Validate for ComState {
    fn validate(&self, at: Path<'_>) -> Result<(), Invalid> {
        finite_fields!(self, at, x, y, z, vx, vy, ax, ay);
        Ok(())
    }
}

/// `state`: robot state every 5 ms.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotState {
    pub header: Header,
    /// Seconds.
    pub t: f64,
    pub com: ComState,
    pub cop: Vec2,
    pub left_foot: FootPose,
    pub right_foot: FootPose,
    pub support: Support,
    /// Controller mode, e.g. `"walking"`; non-empty.
    pub mode: String,
}

impl Validate for RobotState {
    fn validate(&self, at: Path<'_>) -> Result<(), Invalid> {
        self.header.validate(at.field("header"))?;
        finite(at.field("t"), self.t)?;
        self.com.validate(at.field("com"))?;
        self.cop.validate(at.field("cop"))?;
        self.left_foot.validate(at.field("left_foot"))?;
        self.right_foot.validate(at.field("right_foot"))?;
        non_empty(at.field("mode"), &self.mode)
    }
}

/// The foot the robot stands on when a plan starts.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SupportFoot {
    pub side: Side,
    pub x: f64,
    pub y: f64,
    pub yaw: f64,
}

impl Validate for SupportFoot {
    fn validate(&self, at: Path<'_>) -> Result<(), Invalid> {
        finite_fields!(self, at, x, y, yaw);
        Ok(())
    }
}

/// One planned footstep; `t_land` in seconds.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Footstep {
    pub side: Side,
    pub x: f64,
    pub y: f64,
    pub yaw: f64,
    pub t_land: f64,
}

impl Validate for Footstep {
    fn validate(&self, at: Path<'_>) -> Result<(), Invalid> {
        finite_fields!(self, at, x, y, yaw, t_land);
        Ok(())
    }
}

/// `plan/footsteps`: the NMPC's footsteps at every iteration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FootstepPlan {
    pub header: Header,
    #[serde(deserialize_with = "count")]
    pub iteration: u64,
    /// Solver outcome, e.g. `"solved"`, `"fallback_shifted"`; non-empty.
    pub status: String,
    pub support_foot: SupportFoot,
    pub steps: Vec<Footstep>,
}

impl Validate for FootstepPlan {
    fn validate(&self, at: Path<'_>) -> Result<(), Invalid> {
        self.header.validate(at.field("header"))?;
        non_empty(at.field("status"), &self.status)?;
        self.support_foot.validate(at.field("support_foot"))?;
        validate_all(at.field("steps"), &self.steps)
    }
}

/// One 5 ms reference sample.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrajectorySample {
    pub t: f64,
    pub com: Point3,
    pub cop: Vec2,
    pub left_foot: FootPose,
    pub right_foot: FootPose,
}

impl Validate for TrajectorySample {
    fn validate(&self, at: Path<'_>) -> Result<(), Invalid> {
        finite(at.field("t"), self.t)?;
        self.com.validate(at.field("com"))?;
        self.cop.validate(at.field("cop"))?;
        self.left_foot.validate(at.field("left_foot"))?;
        self.right_foot.validate(at.field("right_foot"))
    }
}

/// `trajectory`: the references of the next NMPC period.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Trajectory {
    pub header: Header,
    pub samples: Vec<TrajectorySample>,
}

impl Validate for Trajectory {
    fn validate(&self, at: Path<'_>) -> Result<(), Invalid> {
        self.header.validate(at.field("header"))?;
        validate_all(at.field("samples"), &self.samples)
    }
}

/// `diagnostics`: controller health counters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Diagnostics {
    pub header: Header,
    #[serde(deserialize_with = "count")]
    pub iterations: u64,
    /// Non-empty solver name.
    pub solver: String,
    /// Microseconds, `>= 0`.
    pub solve_us_median: f64,
    /// Microseconds, `>= 0`.
    pub solve_us_p99: f64,
    #[serde(deserialize_with = "count")]
    pub qp_failures: u64,
    #[serde(deserialize_with = "count")]
    pub fallbacks: u64,
    #[serde(deserialize_with = "count")]
    pub deadline_misses: u64,
    #[serde(deserialize_with = "count")]
    pub rejected_messages: u64,
    /// Omitted until a fallback happens.
    #[serde(default, deserialize_with = "present", skip_serializing_if = "Option::is_none")]
    pub last_fallback_reason: Option<String>,
    /// Non-empty controller mode.
    pub mode: String,
    /// When the walk was lost (controller time, s); omitted while it goes on.
    #[serde(default, deserialize_with = "present", skip_serializing_if = "Option::is_none")]
    pub fell_at: Option<f64>,
    /// Why the walk was lost; omitted while it goes on.
    #[serde(default, deserialize_with = "present", skip_serializing_if = "Option::is_none")]
    pub fall_reason: Option<String>,
}

impl Validate for Diagnostics {
    fn validate(&self, at: Path<'_>) -> Result<(), Invalid> {
        self.header.validate(at.field("header"))?;
        non_empty(at.field("solver"), &self.solver)?;
        non_negative(at.field("solve_us_median"), self.solve_us_median)?;
        non_negative(at.field("solve_us_p99"), self.solve_us_p99)?;
        non_empty(at.field("mode"), &self.mode)
    }
}

/// `clock`: simulation or replay time.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Clock {
    pub header: Header,
    /// Seconds, `>= 0`.
    pub t: f64,
}

impl Validate for Clock {
    fn validate(&self, at: Path<'_>) -> Result<(), Invalid> {
        self.header.validate(at.field("header"))?;
        non_negative(at.field("t"), self.t)
    }
}

/// `cmd/push`: a horizontal force on the CoM for a duration, world frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Push {
    pub header: Header,
    /// N.
    pub fx: f64,
    /// N.
    pub fy: f64,
    /// Seconds, `> 0`.
    pub duration: f64,
}

impl Validate for Push {
    fn validate(&self, at: Path<'_>) -> Result<(), Invalid> {
        self.header.validate(at.field("header"))?;
        finite_fields!(self, at, fx, fy);
        positive(at.field("duration"), self.duration)
    }
}

/// The floating base of a [`Joints`] sample: pose in the world, twist in the base frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BaseState {
    pub x: f64,
    pub y: f64,
    pub z: f64,
    pub qx: f64,
    pub qy: f64,
    pub qz: f64,
    pub qw: f64,
    pub vx: f64,
    pub vy: f64,
    pub vz: f64,
    pub wx: f64,
    pub wy: f64,
    pub wz: f64,
}

impl Validate for BaseState {
    fn validate(&self, at: Path<'_>) -> Result<(), Invalid> {
        finite_fields!(self, at, x, y, z, qx, qy, qz, qw, vx, vy, vz, wx, wy, wz);
        Ok(())
    }
}

/// One joint of a [`Joints`] sample.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JointReference {
    pub name: String,
    /// rad.
    pub q: f64,
    /// rad/s.
    pub qdot: f64,
}

impl Validate for JointReference {
    fn validate(&self, at: Path<'_>) -> Result<(), Invalid> {
        non_empty(at.field("name"), &self.name)?;
        finite_fields!(self, at, q, qdot);
        Ok(())
    }
}

/// `joints`: one whole-body reference sample of the dynamic filter, world frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Joints {
    pub header: Header,
    /// Seconds, `>= 0`.
    pub t: f64,
    pub base: BaseState,
    pub joints: Vec<JointReference>,
}

impl Validate for Joints {
    fn validate(&self, at: Path<'_>) -> Result<(), Invalid> {
        self.header.validate(at.field("header"))?;
        non_negative(at.field("t"), self.t)?;
        self.base.validate(at.field("base"))?;
        validate_all(at.field("joints"), &self.joints)
    }
}

/// The whole-body CoM of a [`MeasuredState`], world frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MeasuredCom {
    pub x: f64,
    pub y: f64,
    pub z: f64,
    pub vx: f64,
    pub vy: f64,
    pub vz: f64,
}

impl Validate for MeasuredCom {
    fn validate(&self, at: Path<'_>) -> Result<(), Invalid> {
        finite_fields!(self, at, x, y, z, vx, vy, vz);
        Ok(())
    }
}

/// The measured CoP of both soles.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MeasuredCop {
    pub x: f64,
    pub y: f64,
    /// False when no sole is loaded (`x`, `y` are then the CoM's).
    pub valid: bool,
}

impl Validate for MeasuredCop {
    fn validate(&self, at: Path<'_>) -> Result<(), Invalid> {
        finite_fields!(self, at, x, y);
        Ok(())
    }
}

/// One sole's contact.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Contact {
    pub in_contact: bool,
    /// N, vertical.
    pub force: f64,
}

impl Validate for Contact {
    fn validate(&self, at: Path<'_>) -> Result<(), Invalid> {
        finite(at.field("force"), self.force)
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Contacts {
    pub left: Contact,
    pub right: Contact,
}

/// `measured`: the robot's measured state, world frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MeasuredState {
    pub header: Header,
    /// Seconds, `>= 0`.
    pub t: f64,
    pub base: BaseState,
    pub com: MeasuredCom,
    pub cop: MeasuredCop,
    pub contacts: Contacts,
    pub joints: Vec<JointReference>,
    pub fallen: bool,
    /// Both sole frames' poses, the robot's estimate (optional).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub soles: Option<Soles>,
    /// The robot ran out of references and stopped on its own; it waits for references that agree
    /// with where its soles are (optional, default false).
    #[serde(default)]
    pub halted: bool,
}

/// One sole frame's pose in the world.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SolePose {
    pub x: f64,
    pub y: f64,
    /// Height of the sole frame (0 on the ground).
    pub z: f64,
    pub yaw: f64,
}

impl Validate for SolePose {
    fn validate(&self, at: Path<'_>) -> Result<(), Invalid> {
        finite_fields!(self, at, x, y, z, yaw);
        Ok(())
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Soles {
    pub left: SolePose,
    pub right: SolePose,
}

impl Validate for MeasuredState {
    fn validate(&self, at: Path<'_>) -> Result<(), Invalid> {
        self.header.validate(at.field("header"))?;
        non_negative(at.field("t"), self.t)?;
        self.base.validate(at.field("base"))?;
        self.com.validate(at.field("com"))?;
        self.cop.validate(at.field("cop"))?;
        let c = at.field("contacts");
        self.contacts.left.validate(c.field("left"))?;
        self.contacts.right.validate(c.field("right"))?;
        if let Some(soles) = &self.soles {
            let s = at.field("soles");
            soles.left.validate(s.field("left"))?;
            soles.right.validate(s.field("right"))?;
        }
        validate_all(at.field("joints"), &self.joints)
    }
}

/// A message type bound to its topic.
pub trait Message: Serialize + serde::de::DeserializeOwned + Validate {
    const TOPIC: Topic;
    fn header(&self) -> &Header;
}

macro_rules! messages {
    ($($ty:ident => $topic:ident),+ $(,)?) => {
        $( impl Message for $ty {
            const TOPIC: Topic = Topic::$topic;
            fn header(&self) -> &Header { &self.header }
        } )+

        /// Any Footfall message, as decoded by [`crate::decode_any`].
        #[derive(Debug, Clone, PartialEq, Serialize)]
        #[serde(untagged)]
        pub enum AnyMessage { $( $ty($ty), )+ }

        impl AnyMessage {
            pub fn topic(&self) -> Topic {
                match self { $( AnyMessage::$ty(_) => Topic::$topic, )+ }
            }

            pub fn header(&self) -> &Header {
                match self { $( AnyMessage::$ty(m) => &m.header, )+ }
            }

            pub(crate) fn decode(topic: Topic, payload: &[u8]) -> Result<Self, crate::DecodeError> {
                match topic { $( Topic::$topic => crate::decode::<$ty>(payload).map(AnyMessage::$ty), )+ }
            }
        }

        impl Validate for AnyMessage {
            fn validate(&self, at: Path<'_>) -> Result<(), Invalid> {
                match self { $( AnyMessage::$ty(m) => m.validate(at), )+ }
            }
        }

        $( impl From<$ty> for AnyMessage {
            fn from(m: $ty) -> Self { AnyMessage::$ty(m) }
        } )+
    };
}

messages! {
    VelocityCommand => VelocityCommand,
    Goal => Goal,
    Waypoints => Waypoints,
    ObstacleMap => ObstacleMap,
    RobotState => State,
    FootstepPlan => FootstepPlan,
    Trajectory => Trajectory,
    Diagnostics => Diagnostics,
    Clock => Clock,
    Push => Push,
    Joints => Joints,
    MeasuredState => Measured,
}
