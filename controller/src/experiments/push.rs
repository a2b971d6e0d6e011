//! Push recovery (the paper's Sec. V-B): a force on the CoM for 100 ms, walking forward or stepping
//! on the spot, in each horizontal direction, at onsets spread over one gait cycle; the largest
//! force the walk survives. Pure: the CLI (`controller push-sweep`) writes the files.
//!
//! A trial survives when, from start to end, every 5 ms CoP lies in its support region (to
//! `cop_tolerance`), every landed step is reachable and within `theta_max`, nothing is NaN, no fall
//! is detected, at most `max_fallbacks` NMPC samples' worth of iterations fall back (soft
//! recoveries included: `max_fallbacks` times `timing.replans_per_sample()`), and the mean robot-frame
//! velocity over the `recovery_window` ending `recovery_delay` after the onset is within
//! `max(velocity_rel_tol |v|, velocity_abs_tol)` of the command.

use crate::experiments::support_region;
use crate::geometry::{mean_angle, ConvexPolygon, Side};
use crate::settings::WpgSettings;
use crate::wpg::{FallReason, InitialState, OutputSample, Wpg};

/// What the robot does when it is pushed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Situation {
    /// `[0.2, 0, 0]`.
    Forward,
    /// Stepping without moving. A zero command makes the WPG stop, so the command is
    /// `[1e-6, 0, 0]` m/s: above `Wpg`'s zero threshold (1e-9), it keeps the robot stepping.
    OnTheSpot,
}

impl Situation {
    pub const ALL: [Situation; 2] = [Situation::Forward, Situation::OnTheSpot];

    pub fn command(self) -> [f64; 3] {
        match self {
            Situation::Forward => [0.2, 0.0, 0.0],
            Situation::OnTheSpot => [1e-6, 0.0, 0.0],
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Situation::Forward => "walking forward",
            Situation::OnTheSpot => "on the spot",
        }
    }

    pub fn key(self) -> &'static str {
        match self {
            Situation::Forward => "forward",
            Situation::OnTheSpot => "on_spot",
        }
    }
}

/// Direction of the push in the world frame (the robot starts facing +x).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Direction {
    PlusX,
    MinusX,
    PlusY,
    MinusY,
}

impl Direction {
    pub const ALL: [Direction; 4] = [Direction::PlusX, Direction::MinusX, Direction::PlusY, Direction::MinusY];

    pub fn unit(self) -> [f64; 2] {
        match self {
            Direction::PlusX => [1.0, 0.0],
            Direction::MinusX => [-1.0, 0.0],
            Direction::PlusY => [0.0, 1.0],
            Direction::MinusY => [0.0, -1.0],
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Direction::PlusX => "+x",
            Direction::MinusX => "-x",
            Direction::PlusY => "+y",
            Direction::MinusY => "-y",
        }
    }

    /// `+1` or `-1`: the sign the paper gives the force.
    pub fn sign(self) -> f64 {
        match self {
            Direction::PlusX | Direction::PlusY => 1.0,
            Direction::MinusX | Direction::MinusY => -1.0,
        }
    }
}

/// The paper's largest survivable force (N, magnitude), where it gives one. Sec. V-B: lateral 90 N
/// (+y) and 45 N (-y), "roughly the same values for the two walking situations"; on the spot
/// sagittal +-115 N; walking forward -160 N to +70 N.
pub fn paper_force(situation: Situation, direction: Direction) -> Option<f64> {
    match (situation, direction) {
        (_, Direction::PlusY) => Some(90.0),
        (_, Direction::MinusY) => Some(45.0),
        (Situation::OnTheSpot, Direction::PlusX | Direction::MinusX) => Some(115.0),
        (Situation::Forward, Direction::PlusX) => Some(70.0),
        (Situation::Forward, Direction::MinusX) => Some(160.0),
    }
}

/// Parameters of the sweep.
#[derive(Debug, Clone, PartialEq)]
pub struct SweepConfig {
    /// Walking time before the first onset (s), from standing.
    pub warmup: f64,
    /// Onsets are spread evenly over this span (s): one gait cycle (two steps) by default.
    pub cycle: f64,
    pub onsets: usize,
    /// Push duration (s).
    pub duration: f64,
    /// The recovery window ends this long after the onset (s).
    pub recovery_delay: f64,
    pub recovery_window: f64,
    pub max_fallbacks: usize,
    pub cop_tolerance: f64,
    pub reach_tolerance: f64,
    pub velocity_rel_tol: f64,
    pub velocity_abs_tol: f64,
    /// Forces are scanned upwards in `coarse_step` (N) up to `force_max`, then bisected to `resolution`.
    pub coarse_step: f64,
    pub force_max: f64,
    pub resolution: f64,
}

impl Default for SweepConfig {
    fn default() -> Self {
        Self {
            warmup: 4.0,
            cycle: 1.6,
            onsets: 16,
            duration: 0.1,
            recovery_delay: 6.0,
            recovery_window: 1.6,
            max_fallbacks: 2,
            cop_tolerance: 1e-6,
            reach_tolerance: 1e-6,
            velocity_rel_tol: 0.1,
            velocity_abs_tol: 0.02,
            coarse_step: 10.0,
            force_max: 600.0,
            resolution: 1.0,
        }
    }
}

impl SweepConfig {
    /// Onset times (s since the start).
    pub fn onset_times(&self) -> Vec<f64> {
        (0..self.onsets).map(|k| self.warmup + k as f64 * self.cycle / self.onsets as f64).collect()
    }
}

/// What ended a trial, the first check that failed in time.
#[derive(Debug, Clone, PartialEq)]
pub enum Failure {
    /// The WPG could not be built.
    Setup(String),
    NonFinite {
        t: f64,
    },
    /// The CoP left its support region by `violation` m at `t`.
    Cop {
        t: f64,
        violation: f64,
    },
    /// A step landed `violation` m outside its reachable polygon (or turned too much) at `t`.
    Reach {
        t: f64,
        violation: f64,
    },
    /// More than the allowed fallbacks; `first` is the first one's reason.
    Fallbacks {
        count: usize,
        first: String,
    },
    /// The mean velocity over the recovery window missed the command by `error` m/s.
    Velocity {
        error: f64,
        measured: [f64; 2],
    },
    /// The generator detected a fall (`wpg::fall`).
    Fell {
        t: f64,
        reason: FallReason,
    },
}

impl Failure {
    /// Short label for tables.
    pub fn kind(&self) -> &'static str {
        match self {
            Failure::Setup(_) => "setup",
            Failure::NonFinite { .. } => "nan",
            Failure::Cop { .. } => "cop",
            Failure::Reach { .. } => "reach",
            Failure::Fallbacks { .. } => "fallbacks",
            Failure::Velocity { .. } => "velocity",
            Failure::Fell { .. } => "fell",
        }
    }

    pub fn describe(&self, onset: f64) -> String {
        match self {
            Failure::Setup(e) => format!("setup: {e}"),
            Failure::NonFinite { t } => format!("non-finite output {:.3} s after the onset", t - onset),
            Failure::Cop { t, violation } => {
                format!("CoP {:.1} mm outside its support {:.3} s after the onset", violation * 1e3, t - onset)
            }
            Failure::Reach { t, violation } => format!(
                "step {:.1} mm outside its reachable region {:.3} s after the onset",
                violation * 1e3,
                t - onset
            ),
            Failure::Fallbacks { count, first } => format!("{count} fallbacks, the first {first}"),
            Failure::Velocity { error, measured } => {
                format!("velocity {:.3} m/s off the command (mean [{:.3}, {:.3}])", error, measured[0], measured[1])
            }
            Failure::Fell { t, reason } => format!("fell {:.3} s after the onset: {}", t - onset, reason.describe()),
        }
    }
}

/// The outcome of one trial.
#[derive(Debug, Clone, PartialEq)]
pub struct Trial {
    pub failure: Option<Failure>,
    pub fallbacks: usize,
    /// Support side and samples left on it at the onset iteration (the gait phase).
    pub phase: Option<(Side, usize)>,
}

impl Trial {
    pub fn survived(&self) -> bool {
        self.failure.is_none()
    }
}

/// Robot-frame velocity of a sample (heading: the mean of the feet's yaws).
fn robot_frame_velocity(o: &OutputSample) -> [f64; 2] {
    let heading = mean_angle(o.left[3], o.right[3]);
    let (sn, c) = heading.sin_cos();
    [c * o.com_vel[0] + sn * o.com_vel[1], -sn * o.com_vel[0] + c * o.com_vel[1]]
}

/// Walks in `situation`, pushes with `force` (N, world frame) from `onset` for `cfg.duration`, and
/// checks the walk up to `onset + cfg.recovery_delay`.
pub fn trial(settings: &WpgSettings, situation: Situation, force: [f64; 2], onset: f64, cfg: &SweepConfig) -> Trial {
    let mut out = Trial { failure: None, fallbacks: 0, phase: None };
    let initial = InitialState::standing(0.0, 0.0, 0.0, settings.robot.feet_distance);
    let mut wpg = match Wpg::new(settings.clone(), initial) {
        Ok(w) => w,
        Err(e) => {
            out.failure = Some(Failure::Setup(e.to_string()));
            return out;
        }
    };
    let cmd = situation.command();
    if let Err(e) = wpg.set_command(cmd) {
        out.failure = Some(Failure::Setup(e.to_string()));
        return out;
    }
    let period = settings.timing.replan_period;
    let sub = settings.timing.replan_substeps();
    let dt = period / sub as f64;
    let end = onset + cfg.recovery_delay;
    let window = (end - cfg.recovery_window, end);
    let iterations = (end / period - 1e-9).ceil() as usize;
    let reach = ConvexPolygon::from_vertices(&settings.reachability.vertices).expect("validated settings");
    let mut forces = vec![[0.0; 2]; sub];
    let mut first_fallback = None;
    let (mut vsum, mut vcount) = ([0.0; 2], 0usize);
    for k in 0..iterations {
        let t = k as f64 * period;
        let mut pushed = false;
        for (s, f) in forces.iter_mut().enumerate() {
            let ts = t + (s + 1) as f64 * dt;
            let on = ts > onset + 1e-9 && ts <= onset + cfg.duration + 1e-9;
            pushed |= on;
            *f = if on { force } else { [0.0; 2] };
        }
        let side = wpg.support().0;
        let report = wpg.step(&forces);
        if pushed && out.phase.is_none() {
            out.phase = Some((side, report.remaining));
        }
        if let Some(f) = report.fallback {
            out.fallbacks += 1;
            first_fallback.get_or_insert_with(|| format!("{} at {:+.1} s", f.describe(), report.t - onset));
            // The allowance is in NMPC samples: re-planning k times per sample, k fallbacks are
            // as long a recovery as one when re-planning once.
            if out.fallbacks > cfg.max_fallbacks.saturating_mul(settings.timing.replans_per_sample()) {
                out.failure =
                    Some(Failure::Fallbacks { count: out.fallbacks, first: first_fallback.unwrap_or_default() });
                return out;
            }
        }
        for o in wpg.output() {
            if !o.is_finite() {
                out.failure = Some(Failure::NonFinite { t: o.t });
                return out;
            }
            let v = support_region(settings, o).signed_violation(o.cop);
            if v > cfg.cop_tolerance {
                out.failure = Some(Failure::Cop { t: o.t, violation: v });
                return out;
            }
            if o.t > window.0 + 1e-9 && o.t <= window.1 + 1e-9 {
                let v = robot_frame_velocity(o);
                vsum[0] += v[0];
                vsum[1] += v[1];
                vcount += 1;
            }
        }
        if let Some(f) = wpg.fall() {
            out.failure = Some(Failure::Fell { t: f.t, reason: f.reason });
            return out;
        }
        if let Some(st) = report.landed {
            let poly = if st.side == Side::Right { reach } else { reach.mirrored() };
            let v = poly
                .signed_violation(st.from.to_local([st.pose.x, st.pose.y]))
                .max((st.pose.yaw - st.from.yaw).abs() - settings.reachability.theta_max);
            if v > cfg.reach_tolerance {
                out.failure = Some(Failure::Reach { t: st.t, violation: v });
                return out;
            }
        }
    }
    let n = vcount.max(1) as f64;
    let measured = [vsum[0] / n, vsum[1] / n];
    let error = (measured[0] - cmd[0]).hypot(measured[1] - cmd[1]);
    let tol = (cfg.velocity_rel_tol * cmd[0].hypot(cmd[1])).max(cfg.velocity_abs_tol);
    if error.is_nan() || error > tol {
        out.failure = Some(Failure::Velocity { error, measured });
    }
    out
}

/// The result at one onset.
#[derive(Debug, Clone, PartialEq)]
pub struct OnsetResult {
    pub situation: Situation,
    pub direction: Direction,
    pub onset: f64,
    /// Largest survived force magnitude (N); 0 if even the smallest force tried fails.
    pub max_force: f64,
    /// The smallest failing force found and what ended that trial (`None`: survived `force_max`).
    pub limit: Option<(f64, Trial)>,
    /// The trial at `max_force` (the gait phase at the onset, its fallbacks).
    pub survived: Trial,
    /// The first failing force again with any number of fallbacks allowed: what the fallbacks
    /// lead to when they are not counted as a failure.
    pub unbounded: Option<Trial>,
}

/// Largest force magnitude survived at one onset: scanned upwards in `coarse_step` until the first
/// failure, then bisected to `resolution` between the last success and that failure (the scan
/// guards against non-monotone survival that a bisection from `force_max` would skip over).
pub fn sweep_onset(
    settings: &WpgSettings,
    situation: Situation,
    direction: Direction,
    onset: f64,
    cfg: &SweepConfig,
    mut on_trial: impl FnMut(),
) -> OnsetResult {
    let u = direction.unit();
    let mut run = |f: f64| {
        on_trial();
        trial(settings, situation, [u[0] * f, u[1] * f], onset, cfg)
    };
    let mut ok = 0.0;
    let mut ok_trial = run(0.0);
    let mut bad: Option<(f64, Trial)> = if ok_trial.survived() { None } else { Some((0.0, ok_trial.clone())) };
    let mut f = cfg.coarse_step;
    while bad.is_none() && f <= cfg.force_max + 1e-9 {
        let t = run(f);
        if t.survived() {
            ok = f;
            ok_trial = t;
        } else {
            bad = Some((f, t));
        }
        f += cfg.coarse_step;
    }
    if let Some((mut hi, mut hi_trial)) = bad.clone().filter(|(hi, _)| *hi > 0.0) {
        while hi - ok > cfg.resolution + 1e-9 {
            let mid = ((ok + hi) / 2.0 / cfg.resolution).round() * cfg.resolution;
            if mid <= ok || mid >= hi {
                break;
            }
            let t = run(mid);
            if t.survived() {
                ok = mid;
                ok_trial = t;
            } else {
                hi = mid;
                hi_trial = t;
            }
        }
        bad = Some((hi, hi_trial));
    }
    let unbounded = bad.as_ref().filter(|(_, t)| matches!(t.failure, Some(Failure::Fallbacks { .. }))).map(|(f, _)| {
        on_trial();
        trial(
            settings,
            situation,
            [u[0] * f, u[1] * f],
            onset,
            &SweepConfig { max_fallbacks: usize::MAX, ..cfg.clone() },
        )
    });
    OnsetResult { situation, direction, onset, max_force: ok, limit: bad, survived: ok_trial, unbounded }
}

/// Capture-point (DCM) offset `F T / (m omega)` (m) that a push of `force` N for `duration` s
/// gives a LIPM of `settings` (`omega = sqrt(g / h)`): beyond the CoP box the ankles alone cannot
/// bring it back, a step has to.
pub fn dcm_offset(settings: &WpgSettings, force: f64, duration: f64) -> f64 {
    let omega = settings.robot.omega();
    force * duration / (settings.robot.mass * omega)
}

/// Summary of one situation and direction over the onsets.
#[derive(Debug, Clone, PartialEq)]
pub struct Cell {
    pub situation: Situation,
    pub direction: Direction,
    /// Survived at every onset (min over onsets).
    pub guaranteed: f64,
    /// Survived at the best onset (max over onsets).
    pub best: f64,
    pub worst_onset: f64,
    pub best_onset: f64,
    /// How many onsets ended on each failure kind, e.g. `[("cop", 12), ("fallbacks", 4)]`.
    pub limits: Vec<(&'static str, usize)>,
    /// The same where the limit was the fallback count, with any number of fallbacks allowed.
    pub unbounded_limits: Vec<(&'static str, usize)>,
    pub paper: Option<f64>,
}

/// Reduces the onset results of one situation and direction.
pub fn cell(results: &[OnsetResult]) -> Option<Cell> {
    let first = results.first()?;
    let worst = results.iter().min_by(|a, b| a.max_force.total_cmp(&b.max_force))?;
    let best = results.iter().max_by(|a, b| a.max_force.total_cmp(&b.max_force))?;
    let count =
        |kinds: &mut Vec<(&'static str, usize)>, kind: &'static str| match kinds.iter_mut().find(|(k, _)| *k == kind) {
            Some(e) => e.1 += 1,
            None => kinds.push((kind, 1)),
        };
    let (mut limits, mut unbounded_limits) = (Vec::new(), Vec::new());
    for r in results {
        count(&mut limits, r.limit.as_ref().and_then(|(_, t)| t.failure.as_ref()).map(Failure::kind).unwrap_or("none"));
        if let Some(t) = &r.unbounded {
            count(&mut unbounded_limits, t.failure.as_ref().map(Failure::kind).unwrap_or("none"));
        }
    }
    Some(Cell {
        situation: first.situation,
        direction: first.direction,
        guaranteed: worst.max_force,
        best: best.max_force,
        worst_onset: worst.onset,
        best_onset: best.onset,
        limits,
        unbounded_limits,
        paper: paper_force(first.situation, first.direction),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn settings() -> WpgSettings {
        WpgSettings::from_toml_str(
            &std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../config/hrp2.toml")).unwrap(),
        )
        .unwrap()
    }

    #[test]
    fn an_unpushed_walk_survives_in_both_situations() {
        let (s, cfg) = (settings(), SweepConfig::default());
        for situation in Situation::ALL {
            let t = trial(&s, situation, [0.0; 2], cfg.warmup, &cfg);
            assert!(t.survived(), "{}: {:?}", situation.name(), t.failure);
            assert_eq!(t.fallbacks, 0);
            assert!(t.phase.is_some());
        }
    }

    #[test]
    fn a_push_above_the_one_iteration_ceiling_puts_the_cop_out_within_the_push() {
        // Re-planning once per push duration: within it the CoM moves F T^2 / (2 m) off the plan.
        let (mut s, cfg) = (settings(), SweepConfig::default());
        s.timing.replan_period = cfg.duration;
        let ceiling = 2.0 * s.robot.mass * s.support_polygon.half_length / (cfg.duration * cfg.duration);
        let onset = cfg.warmup;
        let t = trial(&s, Situation::OnTheSpot, [1.5 * ceiling, 0.0], onset, &cfg);
        match t.failure {
            Some(Failure::Cop { t, .. }) => assert!(t > onset && t <= onset + cfg.duration + 1e-9, "CoP out at {t}"),
            other => panic!("expected a CoP failure during the push, got {other:?}"),
        }
    }

    #[test]
    fn the_bisection_brackets_the_limit() {
        let s = settings();
        let cfg = SweepConfig { coarse_step: 40.0, resolution: 2.0, ..Default::default() };
        let r = sweep_onset(&s, Situation::Forward, Direction::MinusX, cfg.warmup, &cfg, || {});
        let (bad, fail) = r.limit.clone().expect("fails below force_max");
        assert!(bad - r.max_force <= cfg.resolution + 1e-9 && bad > r.max_force);
        assert!(!fail.survived());
        let u = Direction::MinusX.unit();
        assert!(trial(&s, Situation::Forward, [u[0] * r.max_force, u[1] * r.max_force], cfg.warmup, &cfg).survived());
        assert!(r.max_force > 0.0);
    }

    #[test]
    fn the_paper_gives_every_cell() {
        for s in Situation::ALL {
            for d in Direction::ALL {
                assert!(paper_force(s, d).is_some_and(|f| f > 0.0));
            }
        }
        assert_eq!(paper_force(Situation::Forward, Direction::MinusX), Some(160.0));
    }
}
