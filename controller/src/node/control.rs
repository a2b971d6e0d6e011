//! One NMPC iteration of the node: pick the command from the freshest input (velocity command,
//! waypoints, goal, or none), refresh the NMPC's obstacle set, step the walking pattern generator.
//! No Zenoh: inputs come from [`Inputs`]' slots, time is the generator's simulated time.

use footfall::geometry::{mean_angle, Pose2};
use footfall::obstacles::Obstacle;
use footfall::wpg::{InitialState, IterationReport, Mode, Wpg};
use footfall_link::{Goal, ObstacleMap, VelocityCommand, Waypoints};

use super::inputs::{nmpc_obstacles, Inputs, Measurement, RateLimitedLog};
use super::pursuit::{Follower, Gains, Limits, Pose};

/// Where the command of an iteration came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Source {
    Velocity,
    Waypoints,
    /// The planner published an empty list: no feasible path, stop.
    NoPath,
    Goal,
    /// Goal reached.
    Arrived,
    /// No input for longer than the command timeout (or none yet).
    Timeout,
    /// `--robot-timeout`: no measured state from the robot for longer than the timeout (or none
    /// yet): stop, whatever the inputs say.
    RobotLost,
}

impl Source {
    pub fn as_str(self) -> &'static str {
        match self {
            Source::Velocity => "velocity",
            Source::Waypoints => "waypoints",
            Source::NoPath => "no_path",
            Source::Goal => "goal",
            Source::Arrived => "arrived",
            Source::Timeout => "timeout",
            Source::RobotLost => "robot_lost",
        }
    }
}

/// Tuning of the node's shell around the generator.
#[derive(Debug, Clone, Copy)]
pub struct ControlSettings {
    /// Seconds without velocity command, waypoints or goal before commanding zero.
    pub command_timeout: f64,
    /// Obstacles whose edge is within this distance of the robot go to the NMPC (m).
    pub obstacle_reach: f64,
    pub gains: Gains,
    /// Seconds without a measured state before commanding zero; `None`: the measured state is
    /// not required.
    pub robot_timeout: Option<f64>,
}

/// Newest value of an input and the simulated time it was first seen.
struct Fresh<T> {
    seen: u64,
    value: Option<T>,
    at: f64,
}

impl<T: Clone> Fresh<T> {
    fn new() -> Self {
        Self { seen: 0, value: None, at: f64::NEG_INFINITY }
    }

    fn poll(&mut self, slot: &super::inputs::Slot<T>, now: f64) -> bool {
        match slot.take_newer(&mut self.seen) {
            Some(v) => {
                self.value = Some(v);
                self.at = now;
                true
            }
            None => false,
        }
    }

    fn fresh(&self, now: f64, timeout: f64) -> Option<&T> {
        self.value.as_ref().filter(|_| now - self.at <= timeout + 1e-9)
    }
}

/// The generator and what the node keeps between iterations.
pub struct Controller {
    pub wpg: Wpg,
    settings: ControlSettings,
    limits: Limits,
    velocity: Fresh<VelocityCommand>,
    goal: Fresh<Goal>,
    waypoints: Fresh<Waypoints>,
    map: Fresh<ObstacleMap>,
    path: Option<Follower>,
    direct: Option<Follower>,
    /// Obstacle set refused by the generator, not retried until it or the support foot changes.
    refused: Option<(Vec<Obstacle>, [f64; 2])>,
    pub source: Source,
    pub command: [f64; 3],
    /// Obstacle sets the generator refused.
    pub refused_obstacle_sets: u64,
    pub timeouts: u64,
    pub last_fallback: Option<String>,
    /// The push being applied: force (N, world frame) and the time it ends; one force per
    /// output sample of the iteration.
    push: ([f64; 2], f64),
    push_seen: u64,
    forces: Vec<[f64; 2]>,
    pub pushes: u64,
    /// The CoM reference the robot tracks over the last two periods: `(t, position, velocity)`,
    /// oldest first (what [`Controller::set_tracked`] was given).
    tracked: Vec<(f64, [f64; 2], [f64; 2])>,
    measured_seen: u64,
    /// Controller time at which the newest measured state arrived.
    measured_at: f64,
    /// Times the robot's measured state stopped for longer than `robot_timeout`.
    pub robot_timeouts: u64,
    /// With `robot_timeout`: from the start and after each loss of the robot, inputs are not obeyed
    /// until the generator stands where the robot's soles are ([`Controller::resynchronise`]).
    resync: bool,
    last_measured: Option<Measurement>,
    /// New stances taken from the robot's soles.
    pub restands: u64,
    /// A stance was taken in the last iteration: the node restarts the dynamic filter.
    restood: bool,
    /// Generator time before which a new stance is held still.
    settle_until: f64,
    pub feedback: FeedbackCounters,
    log: RateLimitedLog,
}

/// What the measured-state feedback did (`[feedback]`).
#[derive(Debug, Clone, Copy, Default)]
pub struct FeedbackCounters {
    /// Iterations whose NMPC state took the measured tracking error.
    pub applied: u64,
    /// Measurements refused: error beyond `feedback.max_error`, no reference at their time, or
    /// the robot reporting a fall.
    pub refused: u64,
    /// Largest taken CoM position error (m).
    pub largest_error: f64,
    /// Of the applied ones, re-initialisations (DCM error beyond `feedback.dcm_threshold`).
    pub reinitialised: u64,
}

fn pose(p: &footfall_link::Pose2) -> Pose {
    Pose::new(p.x, p.y, p.yaw)
}

impl Controller {
    pub fn new(wpg: Wpg, settings: ControlSettings) -> Self {
        let l = &wpg.settings().limits;
        let limits = Limits { vx: l.vx_max, vy: l.vy_max, wz: l.wz_max };
        let samples = wpg.settings().timing.replan_substeps();
        Self {
            wpg,
            settings,
            limits,
            velocity: Fresh::new(),
            goal: Fresh::new(),
            waypoints: Fresh::new(),
            map: Fresh::new(),
            path: None,
            direct: None,
            refused: None,
            source: Source::Timeout,
            command: [0.0; 3],
            refused_obstacle_sets: 0,
            timeouts: 0,
            last_fallback: None,
            push: ([0.0; 2], f64::NEG_INFINITY),
            push_seen: 0,
            forces: vec![[0.0; 2]; samples],
            pushes: 0,
            tracked: Vec::with_capacity(2 * samples),
            measured_seen: 0,
            measured_at: f64::NEG_INFINITY,
            robot_timeouts: 0,
            resync: settings.robot_timeout.is_some(),
            last_measured: None,
            restands: 0,
            restood: false,
            settle_until: f64::NEG_INFINITY,
            feedback: FeedbackCounters::default(),
            log: RateLimitedLog::new(5),
        }
    }

    pub fn limits(&self) -> Limits {
        self.limits
    }

    /// The robot's pose: CoM position and the mean yaw of the feet.
    pub fn robot(&self) -> Pose {
        let (cx, cy) = self.wpg.com_state();
        let (l, r) = self.wpg.feet();
        Pose::new(cx[0], cy[0], mean_angle(l.yaw, r.yaw))
    }

    /// The goal being pursued, if any.
    pub fn goal(&self) -> Option<Pose> {
        match self.source {
            Source::Waypoints | Source::Arrived if self.path.is_some() => self.path.as_ref().map(|f| f.goal()),
            Source::Goal | Source::Arrived => self.direct.as_ref().map(|f| f.goal()),
            _ => None,
        }
    }

    fn select_command(&mut self, now: f64) -> ([f64; 3], Source) {
        let timeout = self.settings.command_timeout;
        let robot = self.robot();
        let (lim, gains) = (self.limits, self.settings.gains);
        if let Some(v) = self.velocity.fresh(now, timeout) {
            return ([v.vx, v.vy, v.wz], Source::Velocity);
        }
        if let Some(w) = self.waypoints.fresh(now, timeout) {
            if w.waypoints.is_empty() {
                return ([0.0; 3], Source::NoPath);
            }
            let wps: Vec<Pose> = w.waypoints.iter().map(pose).collect();
            let goal = pose(&w.goal);
            let f = self.path.get_or_insert_with(|| Follower::new(Vec::new(), goal));
            f.set_path(&wps, goal);
            let p = f.update(robot, &lim, &gains);
            return (p.command, if p.arrived { Source::Arrived } else { Source::Waypoints });
        }
        if let Some(g) = self.goal.fresh(now, timeout) {
            let goal = Pose::new(g.x, g.y, g.yaw);
            let f = self.direct.get_or_insert_with(|| Follower::new(Vec::new(), goal));
            f.set_path(&[], goal);
            let p = f.update(robot, &lim, &gains);
            return (p.command, if p.arrived { Source::Arrived } else { Source::Goal });
        }
        ([0.0; 3], Source::Timeout)
    }

    fn refresh_obstacles(&mut self, map_changed: bool) {
        let Some(map) = &self.map.value else { return };
        let r = self.robot();
        let wanted =
            nmpc_obstacles(map, [r.x, r.y], self.settings.obstacle_reach, self.wpg.settings().obstacles.max_obstacles);
        if wanted.as_slice() == self.wpg.obstacles() {
            return;
        }
        let (_, support) = self.wpg.support();
        let foot = [support.x, support.y];
        if !map_changed && self.refused.as_ref().is_some_and(|(set, at)| *set == wanted && *at == foot) {
            return;
        }
        match self.wpg.set_obstacles(&wanted) {
            Ok(()) => self.refused = None,
            Err(e) => {
                self.refused_obstacle_sets += 1;
                self.log.log(|| format!("obstacle set refused, keeping the previous one: {e}"));
                self.refused = Some((wanted, foot));
            }
        }
    }

    /// Records the CoM reference of the period just published (position and velocity per sample),
    /// against which the next measurements are compared; keeps the last two periods.
    pub fn set_tracked(&mut self, samples: impl Iterator<Item = (f64, [f64; 2], [f64; 2])>) {
        Self::keep_tracked(&mut self.tracked, samples);
    }

    /// [`set_tracked`](Self::set_tracked) with the generator's own output: the reference without
    /// the dynamic filter.
    pub fn track_output(&mut self) {
        Self::keep_tracked(&mut self.tracked, self.wpg.output().iter().map(|o| (o.t, [o.com[0], o.com[1]], o.com_vel)));
    }

    /// Appends a period to `tracked` after dropping all but its last period; never grows it.
    fn keep_tracked(
        tracked: &mut Vec<(f64, [f64; 2], [f64; 2])>,
        samples: impl Iterator<Item = (f64, [f64; 2], [f64; 2])>,
    ) {
        let keep = tracked.capacity() / 2;
        if tracked.len() > keep {
            tracked.drain(..tracked.len() - keep);
        }
        let room = tracked.capacity() - tracked.len();
        tracked.extend(samples.take(room));
    }

    /// The measured-state feedback (`[feedback]`): the NMPC's CoM position and velocity move by
    /// `com_gain` times the robot's tracking error, the measured CoM against the reference it was
    /// tracking at the time of the measurement; the acceleration changes so that the NMPC's CoP
    /// stays where it was (`c'' = (c - z) / (h / g)`), as the online filter's re-initialisation does.
    fn take_measurement(&mut self, m: Measurement) {
        let fb = self.wpg.settings().feedback;
        if !fb.enabled() {
            return;
        }
        let half = 0.5 * self.wpg.settings().timing.control_period;
        let Some(&(_, c, v)) = self.tracked.iter().find(|(t, _, _)| (t - m.t).abs() <= half + 1e-9) else {
            self.feedback.refused += 1;
            return;
        };
        let e = [m.com[0] - c[0], m.com[1] - c[1]];
        let ev = [m.com_vel[0] - v[0], m.com_vel[1] - v[1]];
        let err = e[0].hypot(e[1]);
        if m.fallen || err > fb.max_error {
            self.feedback.refused += 1;
            self.log.log(|| format!("measured CoM {err:.3} m off its reference (fallen: {}): not taken", m.fallen));
            return;
        }
        let hg = self.wpg.formulation().problem().preview.h_over_g;
        // The DCM error, xi = c + c' / omega with omega = sqrt(g / h).
        let inv_omega = hg.sqrt();
        let dcm = (e[0] + inv_omega * ev[0]).hypot(e[1] + inv_omega * ev[1]);
        let reinitialise = fb.dcm_threshold > 0.0 && dcm > fb.dcm_threshold;
        let gain = if reinitialise { 1.0 } else { fb.com_gain };
        if gain == 0.0 {
            return;
        }
        let (mut x, mut y) = self.wpg.com_state();
        for (axis, s) in [&mut x, &mut y].into_iter().enumerate() {
            let dp = gain * e[axis];
            s[0] += dp;
            s[1] += gain * ev[axis];
            s[2] += dp / hg;
        }
        if self.wpg.set_com_state(x, y).is_ok() {
            self.feedback.applied += 1;
            self.feedback.largest_error = self.feedback.largest_error.max(err);
            if reinitialise {
                self.feedback.reinitialised += 1;
                self.log.log(|| format!("DCM {dcm:.3} m off its reference: NMPC re-initialised from the measured CoM"));
            }
        }
    }

    /// Whether the generator stands where the robot does, after a loss of the robot (or at the
    /// start): once it stands (its stopping steps walked) it takes the robot's soles and CoM as a
    /// new stance if they are more than [`STANCE_TOLERANCE`] from its own (the robot stopped on
    /// its own elsewhere, and says `halted`), and inputs are obeyed again. Not while the robot is
    /// fallen, has a sole in the air, or has not halted (a measurement sent before a cut arrives
    /// after it); a robot without `soles` is taken as standing where the generator does.
    fn resynchronise(&mut self) -> bool {
        let Some(m) = self.last_measured else { return false };
        if self.wpg.mode() != Mode::Standing || m.fallen {
            return false;
        }
        let Some(soles) = m.soles else {
            self.log.log(|| "the robot's measured state has no soles: walking on from the generator's stance".into());
            self.resync = false;
            return true;
        };
        let (l, r) = self.wpg.feet();
        let (mut dxy, mut dyaw) = (0.0_f64, 0.0_f64);
        for (f, s) in [(l, soles[0]), (r, soles[1])] {
            dxy = dxy.max((s[0] - f.x).hypot(s[1] - f.y));
            dyaw = dyaw.max(footfall::geometry::wrap_angle(s[3] - f.yaw).abs());
        }
        if dxy <= STANCE_TOLERANCE[0] && dyaw <= STANCE_TOLERANCE[1] {
            self.resync = false;
            return true;
        }
        if !m.halted {
            // Moving, or a measurement sent before a cut and delivered after it.
            self.log.log(|| "the robot is not where the generator stands and has not halted: waiting".into());
            return false;
        }
        let lifted = soles[0][2].max(soles[1][2]);
        if lifted > SOLE_DOWN {
            self.log.log(|| format!("the robot has a sole {lifted:.3} m up: waiting for it to stand"));
            return false;
        }
        let initial = InitialState {
            left: Pose2::new(soles[0][0], soles[0][1], soles[0][3]),
            right: Pose2::new(soles[1][0], soles[1][1], soles[1][3]),
            com: Some(m.com),
        };
        match self.wpg.restand(&initial) {
            Ok(()) => {
                self.restands += 1;
                self.restood = true;
                self.resync = false;
                self.tracked.clear();
                // The path followers' progress belongs to the old stance; the generator stands a
                // moment on the new one before it obeys.
                self.path = None;
                self.direct = None;
                self.settle_until = self.wpg.time() + RESTAND_SETTLE;
                let t = self.wpg.time();
                let (l, r, c) = (initial.left, initial.right, m.com);
                self.log.log(|| {
                    format!(
                        "the robot stands {dxy:.3} m / {dyaw:.3} rad from the generator's feet: new stance from its soles at t = {t:.3} s \
                         (left {:.3} {:.3} {:.3}, right {:.3} {:.3} {:.3}, CoM {:.3} {:.3})",
                        l.x, l.y, l.yaw, r.x, r.y, r.yaw, c[0], c[1]
                    )
                });
                true
            }
            Err(e) => {
                self.log.log(|| format!("new stance from the robot's soles refused: {e}"));
                false
            }
        }
    }

    /// True once after an iteration that took a new stance from the robot's soles.
    pub fn take_restood(&mut self) -> bool {
        std::mem::take(&mut self.restood)
    }

    /// Takes the new inputs, sets command and obstacles, runs one NMPC iteration.
    pub fn iterate(&mut self, inputs: &Inputs) -> IterationReport {
        let now = self.wpg.time();
        self.velocity.poll(&inputs.velocity, now);
        self.goal.poll(&inputs.goal, now);
        self.waypoints.poll(&inputs.waypoints, now);
        let map_changed = self.map.poll(&inputs.map, now);
        let measured = inputs.measured.take_newer(&mut self.measured_seen);
        if measured.is_some() {
            self.measured_at = now;
            self.last_measured = measured;
        }
        let lost = self.settings.robot_timeout.is_some_and(|to| now - self.measured_at > to + 1e-9);
        if lost && self.source != Source::RobotLost && self.measured_at.is_finite() {
            self.resync = true;
        }
        // A robot that halted on its own (its references stopped for a moment) follows none until
        // the generator stands where it does: as after a loss.
        if self.settings.robot_timeout.is_some() && measured.is_some_and(|m| m.halted) && !self.resync {
            if self.source != Source::RobotLost {
                self.log.log(|| "the robot halted on its own: stopping".into());
            }
            self.resync = true;
        }
        let hold = lost || (self.resync && !self.resynchronise()) || now < self.settle_until - 1e-9;
        let (cmd, source) = if hold { ([0.0; 3], Source::RobotLost) } else { self.select_command(now) };
        if source == Source::Timeout && self.source != Source::Timeout && self.wpg.time() > 0.0 {
            self.timeouts += 1;
            self.log.log(|| format!("no command, waypoints or goal for {} s: stopping", self.settings.command_timeout));
        }
        if lost && self.source != Source::RobotLost && self.measured_at.is_finite() {
            self.robot_timeouts += 1;
            let to = self.settings.robot_timeout.unwrap_or_default();
            self.log.log(|| format!("no measured state from the robot for {to} s: stopping"));
        }
        if !hold && self.source == Source::RobotLost {
            self.log.log(|| format!("measured state from the robot at t = {now:.3} s: inputs obeyed again"));
        }
        self.source = source;
        let before = self.wpg.counters().saturated_commands;
        if self.wpg.set_command(cmd).is_err() {
            let _ = self.wpg.set_command([0.0; 3]);
        }
        if self.wpg.counters().saturated_commands > before {
            let c = self.wpg.command();
            self.log.log(|| format!("command {cmd:?} beyond the limits: saturated to {c:?}"));
        }
        self.command = self.wpg.command();
        self.refresh_obstacles(map_changed);
        if let Some(m) = measured {
            self.take_measurement(m);
        }
        if let Some(p) = inputs.push.take_newer(&mut self.push_seen) {
            self.push = ([p.fx, p.fy], now + p.duration);
            self.pushes += 1;
            self.log.log(|| format!("push of ({}, {}) N for {} s at t = {now:.3} s", p.fx, p.fy, p.duration));
        }
        let ([fx, fy], until) = self.push;
        let dt = self.wpg.settings().timing.control_period;
        // Sample s of the iteration ends at now + (s + 1) dt; it is pushed if that is within the push.
        for (s, f) in self.forces.iter_mut().enumerate() {
            *f = if now + (s + 1) as f64 * dt <= until + 1e-9 { [fx, fy] } else { [0.0; 2] };
        }
        let report = self.wpg.step(&self.forces);
        if let Some(f) = report.fallback {
            self.last_fallback = Some(f.describe());
        }
        report
    }
}

/// The robot's soles and the generator's feet agree within this (m, rad).
pub const STANCE_TOLERANCE: [f64; 2] = [0.02, 0.05];
/// Seconds a new stance is held still before the inputs are obeyed.
pub const RESTAND_SETTLE: f64 = 0.5;
/// A sole frame this high (m) is in the air.
const SOLE_DOWN: f64 = 1e-3;

#[cfg(test)]
mod tests {
    use super::super::inputs::Received;
    use super::*;
    use footfall::settings::WpgSettings;
    use footfall::wpg::InitialState;
    use footfall_link::Topic;

    fn controller(timeout: f64) -> (Controller, Inputs) {
        controller_with(timeout, None)
    }

    fn controller_with(timeout: f64, robot_timeout: Option<f64>) -> (Controller, Inputs) {
        let s = WpgSettings::from_toml_str(
            &std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../config/hrp2.toml")).unwrap(),
        )
        .unwrap();
        let wpg = Wpg::new(s.clone(), InitialState::standing(0.0, 0.0, 0.0, s.robot.feet_distance)).unwrap();
        let c = Controller::new(
            wpg,
            ControlSettings { command_timeout: timeout, obstacle_reach: 3.0, gains: Gains::default(), robot_timeout },
        );
        let lim = c.limits();
        (c, Inputs::new(lim, None))
    }

    /// `n` iterations: the command source and forward speed of each.
    fn iterate(c: &mut Controller, inputs: &Inputs, n: usize) -> Vec<(Source, f64)> {
        (0..n)
            .map(|_| {
                c.iterate(inputs);
                (c.source, c.command[0])
            })
            .collect()
    }

    #[test]
    fn velocity_command_times_out_then_resumes() {
        let (mut c, inputs) = controller(0.5);
        let cmd = br#"{"header":{"stamp":0,"frame":"base","seq":0},"vx":0.2,"vy":0,"wz":0}"#;
        inputs.on_sample(Topic::VelocityCommand, "k", cmd);
        // The command is 0.5 s old at iteration `last`, one period older at the next.
        let last = (0.5 / c.wpg.settings().timing.replan_period).round() as usize;
        let sources = iterate(&mut c, &inputs, 2 * last);
        assert_eq!(sources[0], (Source::Velocity, 0.2));
        assert_eq!(sources[last], (Source::Velocity, 0.2), "{sources:?}");
        assert_eq!(sources[last + 1], (Source::Timeout, 0.0), "{sources:?}");
        assert_eq!(c.timeouts, 1);
        inputs.on_sample(Topic::VelocityCommand, "k", cmd);
        c.iterate(&inputs);
        assert_eq!((c.source, c.command[0]), (Source::Velocity, 0.2));
    }

    #[test]
    fn without_the_robots_measured_state_it_stops_and_with_it_obeys_again() {
        let (mut c, inputs) = controller_with(30.0, Some(0.2));
        let measured = || Received::Measured(measurement(None));
        let cmd = br#"{"header":{"stamp":0,"frame":"base","seq":0},"vx":0.2,"vy":0,"wz":0}"#;
        inputs.on_sample(Topic::VelocityCommand, "k", cmd);
        c.iterate(&inputs);
        assert_eq!((c.source, c.command[0]), (Source::RobotLost, 0.0), "no robot yet: no walking");
        assert_eq!(c.robot_timeouts, 0, "a robot not yet heard from has not been lost");
        let period = c.wpg.settings().timing.replan_period;
        let within = (0.2 / period).round() as usize;
        inputs.store(measured());
        let sources = iterate(&mut c, &inputs, 2 * within);
        // The state arrived at the first of these iterations: 0.2 s old `within` iterations later.
        assert_eq!(sources[0], (Source::Velocity, 0.2));
        assert_eq!(sources[within], (Source::Velocity, 0.2), "{sources:?}");
        assert_eq!(sources[within + 1], (Source::RobotLost, 0.0), "{sources:?}");
        assert_eq!(c.robot_timeouts, 1);
        // A robot back: the generator first walks its stopping steps, then obeys again.
        let waited = keep_measuring(&mut c, &inputs, None, 2000);
        let stop = (6.0 * 0.8 / period) as usize + 1; // at most six 0.8 s steps (wpg STOP_MAX_STEPS)
        assert!(waited > 1 && waited < 2000 && waited <= stop, "stopped first: {waited} iterations");
        assert_eq!((c.source, c.command[0]), (Source::Velocity, 0.2), "then walks on");
        assert_eq!((c.restands, c.timeouts), (0, 0), "no soles: no new stance; the command never timed out");
    }

    fn measurement(soles: Option<[[f64; 4]; 2]>) -> Measurement {
        Measurement { t: 0.0, com: [0.0; 2], com_vel: [0.0; 2], fallen: false, soles, halted: soles.is_some() }
    }

    /// Iterations with a fresh measurement each until the command source is no longer
    /// `RobotLost` (at most `n`); how many.
    fn keep_measuring(c: &mut Controller, inputs: &Inputs, soles: Option<[[f64; 4]; 2]>, n: usize) -> usize {
        for i in 1..=n {
            inputs.store(Received::Measured(measurement(soles)));
            c.iterate(inputs);
            if c.source != Source::RobotLost {
                return i;
            }
        }
        n
    }

    /// Walks 2 s on a velocity command with the robot measured, then loses it for `lost` s.
    fn walk_then_lose(lost: f64) -> (Controller, Inputs) {
        let (mut c, inputs) = controller_with(30.0, Some(0.2));
        let cmd = br#"{"header":{"stamp":0,"frame":"base","seq":0},"vx":0.2,"vy":0,"wz":0}"#;
        inputs.on_sample(Topic::VelocityCommand, "k", cmd);
        let period = c.wpg.settings().timing.replan_period;
        keep_measuring(&mut c, &inputs, Some([[0.0, 0.1, 0.0, 0.0], [0.0, -0.1, 0.0, 0.0]]), 10);
        for _ in 0..(2.0 / period) as usize {
            inputs.store(Received::Measured(measurement(None)));
            c.iterate(&inputs);
        }
        assert!(c.robot().x > 0.1, "walked: {:?}", c.robot());
        iterate(&mut c, &inputs, (lost / period) as usize);
        assert_eq!(c.robot_timeouts, 1);
        (c, inputs)
    }

    #[test]
    fn a_robot_back_elsewhere_gives_the_generator_its_stance_once_stopped() {
        let (mut c, inputs) = walk_then_lose(6.0);
        assert_eq!(c.wpg.mode(), Mode::Standing, "stopped meanwhile");
        let (l, r) = c.wpg.feet();
        // The robot halted 0.2 m behind, turned by 0.1 rad; then a sole lifted: it waits.
        let soles = [[l.x - 0.2, l.y, 0.0, 0.1], [r.x - 0.2, r.y, 0.0, 0.1]];
        let mut moving = measurement(Some(soles));
        moving.halted = false;
        for _ in 0..20 {
            inputs.store(Received::Measured(moving));
            c.iterate(&inputs);
        }
        assert_eq!((c.source, c.restands), (Source::RobotLost, 0), "not halted (moving, or a stale sample): waits");
        let mut up = soles;
        up[1][2] = 0.03;
        assert_eq!(keep_measuring(&mut c, &inputs, Some(up), 20), 20, "a sole in the air: no new stance");
        assert_eq!(c.restands, 0);
        let t = c.wpg.time();
        let settle = (RESTAND_SETTLE / c.wpg.settings().timing.replan_period).round() as usize;
        let waited = keep_measuring(&mut c, &inputs, Some(soles), settle + 20);
        assert_eq!(waited, settle + 1, "both soles down: a new stance at once, held still {RESTAND_SETTLE} s");
        assert!(c.take_restood() && !c.take_restood(), "the node is told once");
        assert_eq!(c.restands, 1);
        let (l2, r2) = c.wpg.feet();
        for (f, s) in [(l2, soles[0]), (r2, soles[1])] {
            assert!((f.x - s[0]).abs() < 1e-12 && (f.y - s[1]).abs() < 1e-12 && (f.yaw - s[3]).abs() < 1e-12, "{f:?}");
        }
        assert!(c.wpg.time() > t, "time goes on");
        assert_eq!((c.source, c.command[0]), (Source::Velocity, 0.2), "and walks on from there");
        let out = c.wpg.output();
        assert!(out.iter().all(|o| (o.com[0] - 0.0).abs() < 0.2), "output from the measured CoM: {:?}", out[0].com);
    }

    #[test]
    fn a_robot_back_where_the_generator_stands_needs_no_new_stance_and_a_fallen_one_is_not_followed() {
        let (mut c, inputs) = walk_then_lose(6.0);
        let (l, r) = c.wpg.feet();
        let soles = [[l.x + 0.01, l.y, 0.0, l.yaw], [r.x, r.y - 0.01, 0.0, r.yaw + 0.02]];
        let mut fallen = measurement(Some(soles));
        fallen.fallen = true;
        for _ in 0..10 {
            inputs.store(Received::Measured(fallen));
            c.iterate(&inputs);
        }
        assert_eq!(c.source, Source::RobotLost, "a fallen robot: still stopped");
        assert_eq!(keep_measuring(&mut c, &inputs, Some(soles), 20), 1);
        assert_eq!((c.restands, c.source), (0, Source::Velocity), "within the tolerance: walks on, same stance");
        assert_eq!(c.wpg.feet(), (l, r));
    }

    #[test]
    fn empty_waypoints_mean_stop_and_goal_is_pursued_directly() {
        let (mut c, inputs) = controller(1.0);
        inputs.on_sample(Topic::Goal, "k", br#"{"header":{"stamp":0,"frame":"world","seq":0},"x":3,"y":0,"yaw":0}"#);
        c.iterate(&inputs);
        assert_eq!(c.source, Source::Goal);
        assert!(c.command[0] > 0.0);
        assert_eq!(c.goal(), Some(Pose::new(3.0, 0.0, 0.0)));
        inputs.on_sample(
            Topic::Waypoints,
            "k",
            br#"{"header":{"stamp":0,"frame":"world","seq":0},"goal":{"x":3,"y":0,"yaw":0},"waypoints":[]}"#,
        );
        c.iterate(&inputs);
        assert_eq!((c.source, c.command), (Source::NoPath, [0.0; 3]));
    }

    #[test]
    fn obstacles_on_the_support_foot_are_refused_once() {
        let (mut c, inputs) = controller(1.0);
        let map = br#"{"header":{"stamp":0,"frame":"world","seq":0},"circles":[{"x":0,"y":-0.1,"radius":0.2}],"polygons":[]}"#;
        inputs.on_sample(Topic::ObstacleMap, "k", map);
        for _ in 0..5 {
            c.iterate(&inputs);
        }
        assert_eq!(c.refused_obstacle_sets, 1);
        assert!(c.wpg.obstacles().is_empty());
        let far = br#"{"header":{"stamp":0,"frame":"world","seq":1},"circles":[{"x":2,"y":0,"radius":0.2},{"x":9,"y":0,"radius":0.2}],"polygons":[]}"#;
        inputs.on_sample(Topic::ObstacleMap, "k", far);
        c.iterate(&inputs);
        assert_eq!(c.wpg.obstacles().len(), 1, "only the obstacle within reach");
    }
}
