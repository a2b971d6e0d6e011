//! Inputs of the node. Zenoh callbacks decode and check a payload and store the newest message of
//! each topic in a briefly locked [`Slot`]; the control loop takes what changed once per NMPC
//! iteration. A rejected payload is counted and logged on stderr (rate-limited) and changes nothing.
//! In lockstep the accepted inputs and the clock ticks go into one queue in the order they
//! arrived, and the loop stores the inputs into their slots when it reaches them: iteration `k`
//! sees exactly the inputs received before tick `k`, whatever the rate (a full queue blocks the
//! sender instead of dropping).

use footfall::input::check_command;
use footfall::obstacles::{self, circumscribed, Obstacle, MAX_RADIUS};
use footfall::settings::LimitSettings;
use footfall_link::{decode, Goal, MeasuredState, Message, ObstacleMap, Push, Topic, VelocityCommand, Waypoints};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::SyncSender;
use std::sync::Mutex;
use std::time::{Duration, Instant};

use super::pursuit::Limits;

/// Larger payloads are rejected before parsing.
pub const MAX_PAYLOAD: usize = 1 << 20;
/// Goals, waypoints and obstacles must lie within this distance of the world origin on each axis (m).
pub const MAX_COORD: f64 = 1e3;
/// Most waypoints, circles or polygons (and vertices per polygon) in one message.
pub const MAX_ITEMS: usize = 4096;
/// Largest accepted push force per axis (N): about four times what HRP-2 survives.
pub const MAX_PUSH_FORCE: f64 = 2000.0;
/// Longest accepted push (s).
pub const MAX_PUSH_DURATION: f64 = 2.0;

/// The newest value of one topic and how many values were stored so far.
pub struct Slot<T> {
    value: Mutex<Option<T>>,
    generation: AtomicU64,
}

impl<T: Clone> Slot<T> {
    pub fn new() -> Self {
        Self { value: Mutex::new(None), generation: AtomicU64::new(0) }
    }

    pub fn store(&self, v: T) {
        *self.value.lock().unwrap_or_else(|e| e.into_inner()) = Some(v);
        self.generation.fetch_add(1, Ordering::Release);
    }

    /// The value if something was stored since generation `*seen` (then updated).
    pub fn take_newer(&self, seen: &mut u64) -> Option<T> {
        let g = self.generation.load(Ordering::Acquire);
        if g == *seen {
            return None;
        }
        *seen = g;
        self.value.lock().unwrap_or_else(|e| e.into_inner()).clone()
    }
}

/// At most `per_second` log lines a second; the rest are counted and reported with the next line.
pub struct RateLimitedLog {
    state: Mutex<(Instant, u32, u64)>,
    per_second: u32,
}

impl RateLimitedLog {
    pub fn new(per_second: u32) -> Self {
        Self { state: Mutex::new((Instant::now(), 0, 0)), per_second }
    }

    pub fn log(&self, line: impl FnOnce() -> String) {
        let mut s = self.state.lock().unwrap_or_else(|e| e.into_inner());
        let now = Instant::now();
        if now.duration_since(s.0) >= Duration::from_secs(1) {
            *s = (now, 0, s.2);
        }
        if s.1 >= self.per_second {
            s.2 += 1;
            return;
        }
        s.1 += 1;
        let suppressed = std::mem::take(&mut s.2);
        drop(s);
        if suppressed > 0 {
            eprintln!("controller: {} ({suppressed} similar lines suppressed)", line());
        } else {
            eprintln!("controller: {}", line());
        }
    }
}

/// What the control loop takes of a `measured` message: the robot's CoM in the ground plane.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Measurement {
    pub t: f64,
    pub com: [f64; 2],
    pub com_vel: [f64; 2],
    pub fallen: bool,
    /// Both soles' `x, y, z, yaw` (left, right), if the robot sends them.
    pub soles: Option<[[f64; 4]; 2]>,
    /// The robot stopped on its own and waits for references that agree with its soles.
    pub halted: bool,
}

/// An accepted input on its way to its slot.
pub enum Received {
    Velocity(VelocityCommand),
    Goal(Goal),
    Waypoints(Waypoints),
    Map(ObstacleMap),
    Push(Push),
    Measured(Measurement),
}

/// What the lockstep loop receives, in arrival order.
pub enum LockstepEvent {
    Input(Received),
    /// A clock tick: one iteration.
    Tick,
}

/// Everything the callbacks share with the control loop.
pub struct Inputs {
    pub velocity: Slot<VelocityCommand>,
    pub goal: Slot<Goal>,
    pub waypoints: Slot<Waypoints>,
    pub map: Slot<ObstacleMap>,
    /// Pushes on the model (`--pushes`); without it `cmd/push` is not subscribed.
    pub push: Slot<Push>,
    /// The robot's measured state (`[feedback] com_gain > 0`); without it `measured` is not
    /// subscribed.
    pub measured: Slot<Measurement>,
    /// Lockstep: the queue of inputs and ticks; `None` in real time, where clock messages are ignored.
    lockstep: Option<SyncSender<LockstepEvent>>,
    last_clock: Mutex<f64>,
    rejected: AtomicU64,
    received: AtomicU64,
    limits: Limits,
    pub log: RateLimitedLog,
}

impl Inputs {
    pub fn new(limits: Limits, lockstep: Option<SyncSender<LockstepEvent>>) -> Self {
        Self {
            velocity: Slot::new(),
            goal: Slot::new(),
            waypoints: Slot::new(),
            map: Slot::new(),
            push: Slot::new(),
            measured: Slot::new(),
            lockstep,
            last_clock: Mutex::new(f64::NEG_INFINITY),
            rejected: AtomicU64::new(0),
            received: AtomicU64::new(0),
            limits,
            log: RateLimitedLog::new(10),
        }
    }

    /// Payloads rejected so far.
    pub fn rejected(&self) -> u64 {
        self.rejected.load(Ordering::Relaxed)
    }

    /// Payloads accepted so far.
    pub fn received(&self) -> u64 {
        self.received.load(Ordering::Relaxed)
    }

    /// Counts and logs a rejection.
    pub fn reject(&self, key: &str, reason: &str) {
        let n = self.rejected.fetch_add(1, Ordering::Relaxed) + 1;
        self.log.log(|| format!("rejected message on {key}: {reason} (rejected: {n})"));
    }

    /// Stores an accepted input into its slot.
    pub fn store(&self, r: Received) {
        match r {
            Received::Velocity(m) => self.velocity.store(m),
            Received::Goal(m) => self.goal.store(m),
            Received::Waypoints(m) => self.waypoints.store(m),
            Received::Map(m) => self.map.store(m),
            Received::Push(m) => self.push.store(m),
            Received::Measured(m) => self.measured.store(m),
        }
    }

    /// An accepted input: into its slot now, or in lockstep into the queue behind the ticks
    /// received before it.
    fn deliver(&self, r: Received) {
        match &self.lockstep {
            Some(tx) => {
                // Only fails once the loop has ended.
                let _ = tx.send(LockstepEvent::Input(r));
            }
            None => self.store(r),
        }
    }

    /// Handles one sample received on `topic`'s key `key`.
    pub fn on_sample(&self, topic: Topic, key: &str, payload: &[u8]) {
        match self.accept(topic, payload) {
            Ok(()) => {
                self.received.fetch_add(1, Ordering::Relaxed);
            }
            Err(reason) => self.reject(key, &reason),
        }
    }

    fn accept(&self, topic: Topic, payload: &[u8]) -> Result<(), String> {
        if payload.len() > MAX_PAYLOAD {
            return Err(format!("payload of {} bytes exceeds {MAX_PAYLOAD}", payload.len()));
        }
        match topic {
            Topic::VelocityCommand => {
                let m: VelocityCommand = parse(payload)?;
                check_velocity(&m, &self.limits)?;
                self.deliver(Received::Velocity(m));
            }
            Topic::Goal => {
                let m: Goal = parse(payload)?;
                check_goal(&m)?;
                self.deliver(Received::Goal(m));
            }
            Topic::Waypoints => {
                let m: Waypoints = parse(payload)?;
                check_waypoints(&m)?;
                self.deliver(Received::Waypoints(m));
            }
            Topic::ObstacleMap => {
                let m: ObstacleMap = parse(payload)?;
                check_map(&m)?;
                self.deliver(Received::Map(m));
            }
            Topic::Push => {
                let m: Push = parse(payload)?;
                check_push(&m)?;
                self.deliver(Received::Push(m));
            }
            Topic::Measured => {
                let m: MeasuredState = parse(payload)?;
                frame_is(&m.header, "world")?;
                let c = m.com;
                self.deliver(Received::Measured(Measurement {
                    t: m.t,
                    com: [c.x, c.y],
                    com_vel: [c.vx, c.vy],
                    fallen: m.fallen,
                    soles: m.soles.map(|s| {
                        [[s.left.x, s.left.y, s.left.z, s.left.yaw], [s.right.x, s.right.y, s.right.z, s.right.yaw]]
                    }),
                    halted: m.halted,
                }));
            }
            Topic::Clock => {
                let m: footfall_link::Clock = parse(payload)?;
                if let Some(tx) = &self.lockstep {
                    let mut last = self.last_clock.lock().unwrap_or_else(|e| e.into_inner());
                    if m.t < *last {
                        return Err(format!("clock t = {} goes back (last {})", m.t, *last));
                    }
                    *last = m.t;
                    // Blocks while the queue is full; only fails once the loop has ended.
                    let _ = tx.send(LockstepEvent::Tick);
                }
            }
            other => return Err(format!("the controller does not subscribe to {other}")),
        }
        Ok(())
    }
}

fn parse<M: Message>(payload: &[u8]) -> Result<M, String> {
    decode::<M>(payload).map_err(|e| e.to_string())
}

fn frame_is(header: &footfall_link::Header, frame: &str) -> Result<(), String> {
    if header.frame == frame {
        Ok(())
    } else {
        Err(format!("header.frame is {:?}, expected {frame:?}", header.frame))
    }
}

fn coord(field: &str, v: f64) -> Result<(), String> {
    if v.abs() <= MAX_COORD {
        Ok(())
    } else {
        Err(format!("{field} = {v} is beyond {MAX_COORD} m"))
    }
}

fn yaw(field: &str, v: f64) -> Result<(), String> {
    if v.abs() <= 100.0 {
        Ok(())
    } else {
        Err(format!("{field} = {v} rad is out of range (|yaw| <= 100)"))
    }
}

fn count(field: &str, n: usize) -> Result<(), String> {
    if n <= MAX_ITEMS {
        Ok(())
    } else {
        Err(format!("{field}: {n} items, at most {MAX_ITEMS}"))
    }
}

/// A velocity command in frame `base`, finite and within twice the robot's limits (the generator
/// saturates it to them).
pub fn check_velocity(m: &VelocityCommand, lim: &Limits) -> Result<(), String> {
    frame_is(&m.header, "base")?;
    let limits = LimitSettings { vx_max: lim.vx, vy_max: lim.vy, wz_max: lim.wz };
    check_command([m.vx, m.vy, m.wz], &limits).map(|_| ()).map_err(|e| e.to_string())
}

/// A goal in frame `world` within [`MAX_COORD`].
pub fn check_goal(m: &Goal) -> Result<(), String> {
    frame_is(&m.header, "world")?;
    coord("x", m.x)?;
    coord("y", m.y)?;
    yaw("yaw", m.yaw)
}

/// A push in frame `world`, at most [`MAX_PUSH_FORCE`] per axis for at most [`MAX_PUSH_DURATION`].
pub fn check_push(m: &Push) -> Result<(), String> {
    frame_is(&m.header, "world")?;
    for (name, f) in [("fx", m.fx), ("fy", m.fy)] {
        if f.abs() > MAX_PUSH_FORCE {
            return Err(format!("{name} = {f} N is beyond {MAX_PUSH_FORCE} N"));
        }
    }
    if m.duration > MAX_PUSH_DURATION {
        return Err(format!("duration = {} s is beyond {MAX_PUSH_DURATION} s", m.duration));
    }
    Ok(())
}

/// Waypoints in frame `world` within [`MAX_COORD`], at most [`MAX_ITEMS`].
pub fn check_waypoints(m: &Waypoints) -> Result<(), String> {
    frame_is(&m.header, "world")?;
    coord("goal.x", m.goal.x)?;
    coord("goal.y", m.goal.y)?;
    yaw("goal.yaw", m.goal.yaw)?;
    count("waypoints", m.waypoints.len())?;
    for (i, w) in m.waypoints.iter().enumerate() {
        coord(&format!("waypoints[{i}].x"), w.x)?;
        coord(&format!("waypoints[{i}].y"), w.y)?;
        yaw(&format!("waypoints[{i}].yaw"), w.yaw)?;
    }
    Ok(())
}

/// An obstacle map in frame `world`: coordinates within [`MAX_COORD`], radii (also of the
/// polygons' circumscribed circles) at most [`MAX_RADIUS`], at most [`MAX_ITEMS`] of everything.
pub fn check_map(m: &ObstacleMap) -> Result<(), String> {
    frame_is(&m.header, "world")?;
    count("circles", m.circles.len())?;
    count("polygons", m.polygons.len())?;
    for (i, c) in m.circles.iter().enumerate() {
        coord(&format!("circles[{i}].x"), c.x)?;
        coord(&format!("circles[{i}].y"), c.y)?;
        if c.radius > MAX_RADIUS {
            return Err(format!("circles[{i}].radius = {} exceeds {MAX_RADIUS} m", c.radius));
        }
    }
    for (i, p) in m.polygons.iter().enumerate() {
        count(&format!("polygons[{i}].points"), p.points.len())?;
        for (j, q) in p.points.iter().enumerate() {
            coord(&format!("polygons[{i}].points[{j}].x"), q.x)?;
            coord(&format!("polygons[{i}].points[{j}].y"), q.y)?;
        }
        let c = circumscribed(&p.xy());
        if c.radius > MAX_RADIUS {
            return Err(format!("polygons[{i}] spans a circle of radius {:.1} m, more than {MAX_RADIUS} m", c.radius));
        }
    }
    Ok(())
}

/// The NMPC's obstacle set from a map ([`obstacles::nearest`]).
pub fn nmpc_obstacles(map: &ObstacleMap, robot: [f64; 2], reach: f64, max: usize) -> Vec<Obstacle> {
    let circles = map.circles.iter().map(|c| Obstacle { x: c.x, y: c.y, radius: c.radius });
    let polygons: Vec<Vec<[f64; 2]>> = map.polygons.iter().map(footfall_link::Polygon::xy).collect();
    obstacles::nearest(circles, polygons.iter().map(Vec::as_slice), robot, reach, max)
}

#[cfg(test)]
mod tests {
    use super::*;
    use footfall_link::Header;

    fn map(circles: Vec<footfall_link::Circle>, polygons: Vec<footfall_link::Polygon>) -> ObstacleMap {
        ObstacleMap { header: Header::new(0.0, "world", 0), circles, polygons }
    }

    #[test]
    fn range_checks() {
        let lim = Limits { vx: 0.4, vy: 0.25, wz: 0.4 };
        let cmd = |vx: f64, frame: &str| VelocityCommand { header: Header::new(0.0, frame, 0), vx, vy: 0.0, wz: 0.0 };
        assert!(check_velocity(&cmd(0.4, "base"), &lim).is_ok());
        assert!(check_velocity(&cmd(0.41, "base"), &lim).is_ok(), "saturated by the generator");
        assert!(check_velocity(&cmd(0.81, "base"), &lim).unwrap_err().contains("vx"));
        assert!(check_velocity(&cmd(0.1, "world"), &lim).unwrap_err().contains("frame"));
        let goal = |x: f64| Goal { header: Header::new(0.0, "world", 0), x, y: 0.0, yaw: 0.0 };
        assert!(check_goal(&goal(4.0)).is_ok());
        assert!(check_goal(&goal(1e9)).unwrap_err().contains("beyond"));
        assert!(check_map(&map(vec![footfall_link::Circle { x: 0.0, y: 0.0, radius: 1e6 }], vec![])).is_err());
        assert!(check_map(&map(
            vec![],
            vec![footfall_link::Polygon::from_xy(&[[0.0, 0.0], [500.0, 0.0], [0.0, 500.0]])]
        ))
        .is_err());
    }

    #[test]
    fn lockstep_inputs_wait_in_order_behind_the_ticks() {
        let (tx, rx) = std::sync::mpsc::sync_channel(16);
        let inputs = Inputs::new(Limits { vx: 0.4, vy: 0.25, wz: 0.4 }, Some(tx));
        let cmd = |vx: f64| format!(r#"{{"header":{{"stamp":0,"frame":"base","seq":0}},"vx":{vx},"vy":0,"wz":0}}"#);
        let tick = |t: f64| format!(r#"{{"header":{{"stamp":0,"frame":"world","seq":0}},"t":{t}}}"#);
        inputs.on_sample(Topic::VelocityCommand, "k", cmd(0.1).as_bytes());
        inputs.on_sample(Topic::Clock, "k", tick(0.1).as_bytes());
        inputs.on_sample(Topic::VelocityCommand, "k", cmd(0.2).as_bytes());
        inputs.on_sample(Topic::Clock, "k", tick(0.2).as_bytes());
        let mut seen = 0;
        // Nothing reaches a slot before the loop takes it from the queue.
        assert!(inputs.velocity.take_newer(&mut seen).is_none());
        let mut order = Vec::new();
        while let Ok(e) = rx.try_recv() {
            match e {
                LockstepEvent::Input(r) => {
                    inputs.store(r);
                    order.push(format!("cmd {}", inputs.velocity.take_newer(&mut seen).unwrap().vx));
                }
                LockstepEvent::Tick => order.push("tick".to_string()),
            }
        }
        assert_eq!(order, ["cmd 0.1", "tick", "cmd 0.2", "tick"]);
        assert_eq!((inputs.received(), inputs.rejected()), (4, 0));
    }

    #[test]
    fn inputs_count_rejections_and_keep_the_last_good_value() {
        let inputs = Inputs::new(Limits { vx: 0.4, vy: 0.25, wz: 0.4 }, None);
        let good = br#"{"header":{"stamp":0,"frame":"base","seq":0},"vx":0.1,"vy":0,"wz":0}"#;
        inputs.on_sample(Topic::VelocityCommand, "k", good);
        for bad in [
            &b"not json"[..],
            br#"{"header":{"stamp":0,"frame":"base","seq":0},"vx":"fast","vy":0,"wz":0}"#,
            br#"{"header":{"stamp":0,"frame":"base","seq":0},"vx":1e400,"vy":0,"wz":0}"#,
            br#"{"header":{"stamp":0,"frame":"base","seq":0},"vx":9,"vy":0,"wz":0}"#,
        ] {
            inputs.on_sample(Topic::VelocityCommand, "k", bad);
        }
        assert_eq!((inputs.received(), inputs.rejected()), (1, 4));
        let mut seen = 0;
        assert_eq!(inputs.velocity.take_newer(&mut seen).map(|c| c.vx), Some(0.1));
        assert!(inputs.velocity.take_newer(&mut seen).is_none());
    }
}
