//! Goal and waypoint pursuit: turns a target pose into a robot-frame `[vx, vy, wz]` within the
//! robot's velocity limits. Pure: no clock, no I/O.
//!
//! Far from a target the robot turns towards it and walks forward (slower the larger the bearing);
//! within `align_radius` of the final goal it walks holonomically onto it and turns to the goal's
//! yaw, slowing down in proportion to the remaining error, and stops when both errors are within
//! tolerance. [`Follower`] walks a waypoint list with it.

/// A planar pose in the world frame: m, m, rad.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    pub x: f64,
    pub y: f64,
    pub yaw: f64,
}

impl Pose {
    pub const fn new(x: f64, y: f64, yaw: f64) -> Self {
        Self { x, y, yaw }
    }

    fn distance(&self, other: &Pose) -> f64 {
        (other.x - self.x).hypot(other.y - self.y)
    }
}

/// Largest absolute robot-frame velocities (m/s, m/s, rad/s).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Limits {
    pub vx: f64,
    pub vy: f64,
    pub wz: f64,
}

/// Gains and tolerances of the pursuit law.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Gains {
    /// Speed per metre of remaining distance near the goal (1/s).
    pub linear: f64,
    /// Yaw rate per radian of heading error (1/s).
    pub yaw: f64,
    /// The goal is reached within this distance (m) ...
    pub position_tolerance: f64,
    /// ... and this heading error (rad).
    pub yaw_tolerance: f64,
    /// Closer than this to the final goal, walk onto it holonomically and align its yaw (m).
    pub align_radius: f64,
    /// An intermediate waypoint is passed when closer than this (m).
    pub advance_radius: f64,
    /// Once arrived, walk again only if the error grows beyond this many tolerances.
    pub rearm_factor: f64,
}

impl Default for Gains {
    fn default() -> Self {
        Self {
            linear: 0.8,
            yaw: 1.0,
            position_tolerance: 0.1,
            yaw_tolerance: 0.1,
            align_radius: 0.5,
            advance_radius: 0.35,
            rearm_factor: 3.0,
        }
    }
}

/// Angle wrapped to `(-pi, pi]`.
pub use footfall::geometry::wrap_angle as wrap;

/// `[vx, vy, wz]` scaled into the limits: the planar part into the ellipse `(vx/vx_max)^2 +
/// (vy/vy_max)^2 <= 1` (direction kept), the yaw rate clamped. Non-finite input gives zero.
pub fn saturate(cmd: [f64; 3], lim: &Limits) -> [f64; 3] {
    if !cmd.iter().all(|v| v.is_finite()) {
        return [0.0; 3];
    }
    let [vx, vy, wz] = cmd;
    let s = ((vx / lim.vx).powi(2) + (vy / lim.vy).powi(2)).sqrt();
    let k = if s > 1.0 { 1.0 / s } else { 1.0 };
    [(vx * k).clamp(-lim.vx, lim.vx), (vy * k).clamp(-lim.vy, lim.vy), wz.clamp(-lim.wz, lim.wz)]
}

/// The command towards `target`; `final_target` makes it slow down, align and stop there.
/// Returns the command and whether the (final) target is reached.
pub fn command_towards(robot: Pose, target: Pose, final_target: bool, lim: &Limits, g: &Gains) -> ([f64; 3], bool) {
    let (s, c) = robot.yaw.sin_cos();
    let (wx, wy) = (target.x - robot.x, target.y - robot.y);
    let (dx, dy) = (c * wx + s * wy, -s * wx + c * wy);
    let dist = dx.hypot(dy);
    let yaw_error = wrap(target.yaw - robot.yaw);
    if final_target && dist <= g.position_tolerance && yaw_error.abs() <= g.yaw_tolerance {
        return ([0.0; 3], true);
    }
    let cmd = if final_target && dist < g.align_radius {
        let v = g.linear;
        [v * dx, v * dy, g.yaw * yaw_error]
    } else {
        let bearing = dy.atan2(dx);
        let speed = if final_target { g.linear * dist } else { f64::INFINITY };
        let forward = bearing.cos().max(0.0);
        let speed = speed.min(lim.vx.max(lim.vy)) * forward;
        [speed * bearing.cos(), speed * bearing.sin(), g.yaw * bearing]
    };
    (saturate(cmd, lim), false)
}

/// What the follower asks for.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pursuit {
    pub command: [f64; 3],
    /// The final goal is reached (the command is zero).
    pub arrived: bool,
    /// Index of the waypoint being tracked (the list's length once only the goal is left).
    pub target: usize,
}

/// Follows a waypoint list ending at a goal: tracks the first waypoint not yet passed, then the
/// goal; once arrived it stays put until the error grows beyond `rearm_factor` tolerances or the
/// path changes.
#[derive(Debug, Clone, PartialEq)]
pub struct Follower {
    waypoints: Vec<Pose>,
    goal: Pose,
    index: usize,
    arrived: bool,
}

impl Follower {
    pub fn new(waypoints: Vec<Pose>, goal: Pose) -> Self {
        Self { waypoints, goal, index: 0, arrived: false }
    }

    /// Replaces the path; keeps the progress if it is the same path, and the arrival if the goal
    /// did not move.
    pub fn set_path(&mut self, waypoints: &[Pose], goal: Pose) {
        if waypoints == self.waypoints.as_slice() && goal == self.goal {
            return;
        }
        let same_goal = goal.distance(&self.goal) < 1e-3 && wrap(goal.yaw - self.goal.yaw).abs() < 1e-3;
        self.arrived &= same_goal;
        self.waypoints = waypoints.to_vec();
        self.goal = goal;
        self.index = 0;
    }

    pub fn goal(&self) -> Pose {
        self.goal
    }

    /// The command for the robot at `robot`.
    pub fn update(&mut self, robot: Pose, lim: &Limits, g: &Gains) -> Pursuit {
        while self.index < self.waypoints.len() && robot.distance(&self.waypoints[self.index]) < g.advance_radius {
            self.index += 1;
        }
        // The last waypoint is the goal's position: track the goal itself from there.
        let last_is_goal = self.waypoints.last().is_some_and(|w| w.distance(&self.goal) < 1e-6);
        if last_is_goal && self.index + 1 >= self.waypoints.len() {
            self.index = self.waypoints.len();
        }
        if self.arrived {
            let d = robot.distance(&self.goal);
            let e = wrap(self.goal.yaw - robot.yaw).abs();
            if d <= g.rearm_factor * g.position_tolerance && e <= g.rearm_factor * g.yaw_tolerance {
                return Pursuit { command: [0.0; 3], arrived: true, target: self.index };
            }
            self.arrived = false;
        }
        let (target, final_target) = match self.waypoints.get(self.index) {
            Some(w) => (*w, false),
            None => (self.goal, true),
        };
        let (command, arrived) = command_towards(robot, target, final_target, lim, g);
        self.arrived = arrived;
        Pursuit { command, arrived, target: self.index }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    const LIM: Limits = Limits { vx: 0.4, vy: 0.25, wz: 0.4 };

    fn within(cmd: [f64; 3]) -> bool {
        (cmd[0] / LIM.vx).powi(2) + (cmd[1] / LIM.vy).powi(2) <= 1.0 + 1e-12 && cmd[2].abs() <= LIM.wz
    }

    #[test]
    fn wraps_angles() {
        assert!((wrap(3.0 * PI) - PI).abs() < 1e-12);
        assert!((wrap(-PI) - PI).abs() < 1e-12);
        assert!((wrap(0.5) - 0.5).abs() < 1e-12);
        assert!((wrap(-7.0) - (-7.0 + 2.0 * PI)).abs() < 1e-12);
    }

    #[test]
    fn saturation_keeps_direction_and_rejects_nan() {
        let c = saturate([1.0, 1.0, 5.0], &LIM);
        assert!(within(c));
        assert!((c[0] / c[1] - 1.0).abs() < 1e-12);
        assert_eq!(c[2], LIM.wz);
        assert_eq!(saturate([f64::NAN, 0.0, 0.0], &LIM), [0.0; 3]);
        assert_eq!(saturate([0.1, -0.1, 0.2], &LIM), [0.1, -0.1, 0.2]);
    }

    #[test]
    fn far_target_ahead_walks_forward_at_full_speed() {
        let (c, arrived) =
            command_towards(Pose::new(0.0, 0.0, 0.0), Pose::new(5.0, 0.0, 0.0), true, &LIM, &Gains::default());
        assert!(!arrived);
        assert!((c[0] - LIM.vx).abs() < 1e-12 && c[1].abs() < 1e-12 && c[2].abs() < 1e-12, "{c:?}");
    }

    #[test]
    fn target_in_robot_frame() {
        // Facing +y, the target at +x is to the right: turn right (negative yaw rate).
        let (c, _) =
            command_towards(Pose::new(0.0, 0.0, PI / 2.0), Pose::new(3.0, 0.5, 0.0), false, &LIM, &Gains::default());
        assert!(c[2] < 0.0 && c[1] <= 0.0, "{c:?}");
        // A target behind: turn on the spot, no walking backwards.
        let (c, _) =
            command_towards(Pose::new(0.0, 0.0, 0.0), Pose::new(-3.0, 0.01, 0.0), false, &LIM, &Gains::default());
        assert!(c[0].abs() < 1e-9 && c[2].abs() == LIM.wz, "{c:?}");
    }

    #[test]
    fn stops_at_the_goal_only_when_aligned() {
        let g = Gains::default();
        let goal = Pose::new(1.0, 1.0, 0.5);
        let (c, arrived) = command_towards(Pose::new(1.05, 0.97, 0.45), goal, true, &LIM, &g);
        assert!(arrived && c == [0.0; 3]);
        let (c, arrived) = command_towards(Pose::new(1.05, 0.97, 0.2), goal, true, &LIM, &g);
        assert!(!arrived && c[2] > 0.0, "{c:?}");
        // Near the goal, the speed shrinks with the error.
        let (near, _) = command_towards(Pose::new(0.8, 1.0, 0.5), goal, true, &LIM, &g);
        let (nearer, _) = command_towards(Pose::new(0.85, 1.0, 0.5), goal, true, &LIM, &g);
        assert!(near[0].hypot(near[1]) > nearer[0].hypot(nearer[1]) && nearer[0] > 0.0);
    }

    #[test]
    fn commands_always_within_limits() {
        let g = Gains::default();
        for i in 0..40 {
            for j in 0..40 {
                let robot = Pose::new(0.0, 0.0, 0.3 * i as f64);
                let target = Pose::new(0.25 * j as f64 - 5.0, 0.17 * i as f64 - 3.0, -0.2 * j as f64);
                let (c, _) = command_towards(robot, target, j % 2 == 0, &LIM, &g);
                assert!(within(c), "{c:?}");
            }
        }
        let (c, _) = command_towards(Pose::new(0.0, 0.0, 0.0), Pose::new(f64::NAN, 0.0, 0.0), true, &LIM, &g);
        assert_eq!(c, [0.0; 3]);
    }

    /// Integrates the command as an ideal holonomic robot.
    fn drive(f: &mut Follower, mut p: Pose, steps: usize) -> (Pose, Vec<usize>, bool) {
        let mut targets = Vec::new();
        let mut arrived = false;
        for _ in 0..steps {
            let r = f.update(p, &LIM, &Gains::default());
            targets.push(r.target);
            arrived = r.arrived;
            let (s, c) = p.yaw.sin_cos();
            let dt = 0.1;
            p = Pose::new(
                p.x + (c * r.command[0] - s * r.command[1]) * dt,
                p.y + (s * r.command[0] + c * r.command[1]) * dt,
                p.yaw + r.command[2] * dt,
            );
        }
        (p, targets, arrived)
    }

    #[test]
    fn follows_waypoints_in_order_and_stops_at_the_goal() {
        let goal = Pose::new(2.0, 2.0, PI / 2.0);
        let wps = vec![Pose::new(1.0, 0.0, 0.0), Pose::new(2.0, 1.0, 0.8), Pose::new(2.0, 2.0, PI / 2.0)];
        let mut f = Follower::new(wps, goal);
        let (end, targets, arrived) = drive(&mut f, Pose::new(0.0, 0.0, 0.0), 600);
        assert!(arrived, "ended at {end:?}");
        assert!(targets.windows(2).all(|w| w[0] <= w[1]), "targets go back: {targets:?}");
        assert!(targets.contains(&0) && targets.contains(&1), "{targets:?}");
        assert!(end.distance(&goal) <= 0.1 && wrap(end.yaw - goal.yaw).abs() <= 0.1, "{end:?}");
        // Arrived: stays put, and walks again when pushed away.
        let r = f.update(end, &LIM, &Gains::default());
        assert!(r.arrived && r.command == [0.0; 3]);
        let r = f.update(Pose::new(end.x - 0.5, end.y, end.yaw), &LIM, &Gains::default());
        assert!(!r.arrived && (r.command[0] != 0.0 || r.command[1] != 0.0));
    }

    #[test]
    fn same_path_keeps_progress_new_goal_resets_arrival() {
        let goal = Pose::new(1.0, 0.0, 0.0);
        let wps = vec![Pose::new(0.5, 0.0, 0.0), goal];
        let mut f = Follower::new(wps.clone(), goal);
        let (end, _, arrived) = drive(&mut f, Pose::new(0.0, 0.0, 0.0), 300);
        assert!(arrived);
        f.set_path(&wps, goal);
        assert!(f.update(end, &LIM, &Gains::default()).arrived);
        f.set_path(&[Pose::new(1.0, 0.0, 0.0)], goal);
        assert!(f.update(end, &LIM, &Gains::default()).arrived, "same goal, replanned path: still there");
        let far = Pose::new(3.0, 0.0, 0.0);
        f.set_path(&[far], far);
        let r = f.update(end, &LIM, &Gains::default());
        assert!(!r.arrived && r.command[0] > 0.0);
    }

    #[test]
    fn empty_waypoints_track_the_goal() {
        let goal = Pose::new(0.0, 1.0, 0.0);
        let mut f = Follower::new(Vec::new(), goal);
        let (end, _, arrived) = drive(&mut f, Pose::new(0.0, 0.0, 0.0), 400);
        assert!(arrived && end.distance(&goal) <= 0.1, "{end:?}");
    }
}
