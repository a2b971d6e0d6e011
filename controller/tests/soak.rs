//! Soak: seeded random velocity commands (within the limits) changing every few seconds and random
//! obstacles within reach (never over a foot or the next two planned steps), for many simulated
//! minutes. Every 5 ms CoP in its support region and the CoM over the feet (no fall), every landed
//! step reachable and outside every obstacle's keep-out circle `R + m`, no NaN, every QP failure
//! handled by a fallback and counted, counters consistent with the reports, and memory flat.
//!
//! Obstacles appear suddenly, within the next steps' reach of a robot walking at up to 0.4 m/s, so
//! some situations have no plan that keeps every constraint. The recovery QP then keeps the
//! kinematics (reachable polygon, yaw) and the executed CoP hard, keeps every step off the obstacle
//! itself (`R` + the foot's half diagonal), and relaxes the security margin `m` before the
//! dynamics of the future: a step placed within one step period of a soft recovery may land inside
//! the margin (counted as `margin_intrusions`), never on the obstacle, and the reachable polygon is
//! never relaxed.
//!
//! 5 simulated minutes by default; `FOOTFALL_SOAK_MINUTES=60 cargo test --release --test integration soak::` for
//! a long run (`FOOTFALL_SOAK_SEED` picks another seed).

use crate::common;

use common::Rng;

use footfall::geometry::{ConvexPolygon, Pose2, Side};
use footfall::obstacles::Obstacle;
use footfall::qp::QpStatus;
use footfall::wpg::{FallbackReason, InitialState, Wpg};

/// Resident set size in bytes from `/proc/self/statm` (4 KiB pages, as on x86-64 Linux).
fn rss_bytes() -> u64 {
    let statm = std::fs::read_to_string("/proc/self/statm").expect("/proc/self/statm");
    statm.split_whitespace().nth(1).and_then(|v| v.parse::<u64>().ok()).expect("statm resident field") * 4096
}

fn env_or<T: std::str::FromStr>(name: &str, default: T) -> T {
    std::env::var(name).ok().and_then(|v| v.parse().ok()).unwrap_or(default)
}

#[derive(Default, Debug)]
struct Tally {
    iterations: u64,
    fallbacks: u64,
    soft_recoveries: u64,
    reach_relaxed: u64,
    hard_fallbacks: u64,
    safe_mode_iterations: u64,
    steps: u64,
    commands: u64,
    obstacle_sets: u64,
    obstacle_step_pairs: u64,
    /// Steps placed by a soft recovery inside an obstacle's security margin (never on the obstacle).
    margin_intrusions: u64,
    rejected_obstacles: u64,
    worst_cop: f64,
    worst_reach: f64,
    worst_clearance: f64,
    worst_com_offset: f64,
}

/// A random obstacle set: up to 3 circles 0.05 to 1.0 m beyond their keep-out radius from the
/// support foot, none within its keep-out radius (+ 5 cm) of a foot or the next two planned steps.
fn random_obstacles(rng: &mut Rng, w: &Wpg) -> Vec<Obstacle> {
    let margin = w.settings().obstacles.security_margin;
    let (_, support) = w.support();
    let (l, r) = w.feet();
    let mut keep_clear: Vec<[f64; 2]> = vec![[l.x, l.y], [r.x, r.y]];
    keep_clear.extend(w.planned_steps().map(|(_, p, _)| [p.x, p.y]));
    let count = (rng.next_u64() % 4) as usize;
    let mut out = Vec::new();
    let mut attempts = 0;
    while out.len() < count && attempts < 100 {
        attempts += 1;
        let radius = rng.uniform(0.05, 0.3);
        let keep_out = radius + margin;
        let (d, a) = (keep_out + rng.uniform(0.05, 1.0), rng.uniform(-std::f64::consts::PI, std::f64::consts::PI));
        let c = [support.x + d * a.cos(), support.y + d * a.sin()];
        if keep_clear.iter().all(|p| (p[0] - c[0]).hypot(p[1] - c[1]) >= keep_out + 0.05) {
            out.push(Obstacle { x: c[0], y: c[1], radius });
        }
    }
    out
}

/// Iterations kept for the failure messages.
const HISTORY: usize = 60;

/// The resident set size is the process's: soaks run one at a time so that one does not see
/// another's memory.
static ONE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn soak(minutes: f64, seed: u64) -> Tally {
    soak_with(common::settings(), minutes, seed)
}

fn soak_with(s: footfall::settings::WpgSettings, minutes: f64, seed: u64) -> Tally {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let mut rng = Rng(seed);
    let mut w = Wpg::new(s.clone(), InitialState::standing(0.0, 0.0, 0.0, s.robot.feet_distance)).unwrap();
    let reach = ConvexPolygon::from_vertices(&s.reachability.vertices).unwrap();
    let period = s.timing.replan_period;
    let iterations = (minutes * 60.0 / period).round() as u64;
    let warmup = (60.0 / period) as u64;
    let mut t = Tally {
        worst_cop: f64::NEG_INFINITY,
        worst_reach: f64::NEG_INFINITY,
        worst_clearance: f64::INFINITY,
        ..Default::default()
    };
    let foot_radius = 0.5 * s.robot.foot_length.hypot(s.robot.foot_width);
    // Iteration of the last soft recovery: a step it placed may use the security margin.
    let mut last_soft = None::<u64>;
    let (mut next_command, mut next_obstacles) = (0.0, 2.0);
    let mut rss_after_warmup = None;
    let mut rss_max = 0u64;
    // The last iterations, for the failure messages (bounded: memory must stay flat).
    let mut recent: std::collections::VecDeque<String> = std::collections::VecDeque::with_capacity(HISTORY);
    for k in 0..iterations {
        let now = w.time();
        if now >= next_command {
            // One command in ten is zero (the robot stops, then starts again).
            let lim = &s.limits;
            let cmd = if rng.next_u64().is_multiple_of(10) {
                [0.0; 3]
            } else {
                [
                    rng.uniform(-lim.vx_max, lim.vx_max),
                    rng.uniform(-lim.vy_max, lim.vy_max),
                    rng.uniform(-lim.wz_max, lim.wz_max),
                ]
            };
            w.set_command(cmd).unwrap_or_else(|e| panic!("a command within the limits was refused: {e}"));
            t.commands += 1;
            next_command = now + rng.uniform(2.0, 6.0);
        }
        if now >= next_obstacles {
            let obstacles = random_obstacles(&mut rng, &w);
            match w.set_obstacles(&obstacles) {
                Ok(()) => t.obstacle_sets += 1,
                Err(e) => panic!("t = {now:.1}: an obstacle set clear of the feet was refused: {e}"),
            }
            next_obstacles = now + rng.uniform(3.0, 8.0);
        }
        let report = w.step(&[]);
        t.iterations += 1;
        if recent.len() == HISTORY {
            recent.pop_front();
        }
        let (cx, cy) = w.com_state();
        let (side, support) = w.support();
        let fmt_pose = |p: &Pose2| format!("({:.3} {:.3} {:.3})", p.x, p.y, p.yaw);
        let steps: Vec<String> = w.planned_steps().map(|(_, p, _)| fmt_pose(&p)).collect();
        recent.push_back(format!(
            "t {:.1} {:?} rem {} {:?} fallback {:?} safe {} cmd {:.2?} com ({:.3} {:.3}) v ({:.3} {:.3}) support {side:?} {} plan [{}] obstacles {:.3?}",
            report.t,
            report.mode,
            report.remaining,
            report.qp_status,
            report.fallback,
            report.safe_mode,
            w.command(),
            cx[0],
            cy[0],
            cx[1],
            cy[1],
            fmt_pose(&support),
            steps.join(" "),
            w.obstacles()
        ));
        let history = || recent.iter().cloned().collect::<Vec<_>>().join("\n");
        if report.qp_status != QpStatus::Solved {
            assert!(report.fallback.is_some(), "t = {:.1}: QP {:?} without a fallback", report.t, report.qp_status);
        }
        match report.fallback {
            None => {}
            Some(FallbackReason::SoftRecovery { reach_relaxed, .. }) => {
                t.fallbacks += 1;
                t.soft_recoveries += 1;
                t.reach_relaxed += reach_relaxed as u64;
                last_soft = Some(k);
            }
            Some(_) => {
                t.fallbacks += 1;
                t.hard_fallbacks += 1;
            }
        }
        t.safe_mode_iterations += report.safe_mode as u64;
        for o in w.output() {
            assert!(o.is_finite(), "non-finite output at t = {}", o.t);
            let v = common::cop_violation(&s, o);
            t.worst_cop = t.worst_cop.max(v);
            assert!(
                v <= 1e-6,
                "CoP {v:.3e} m outside its support region at t = {:.3}; last iterations:\n{}",
                o.t,
                history()
            );
            // Not falling: the CoM stays over the feet.
            let d = |f: &[f64; 4]| (o.com[0] - f[0]).hypot(o.com[1] - f[1]);
            let offset = d(&o.left).min(d(&o.right));
            t.worst_com_offset = t.worst_com_offset.max(offset);
            assert!(
                offset <= 0.4,
                "CoM {offset:.2} m from the nearer foot at t = {:.3}; last iterations:\n{}",
                o.t,
                history()
            );
        }
        if let Some(st) = report.landed {
            t.steps += 1;
            let poly = if st.side == Side::Right { reach } else { reach.mirrored() };
            let v = poly.signed_violation(st.from.to_local([st.pose.x, st.pose.y]));
            t.worst_reach = t.worst_reach.max(v);
            assert!(
                v <= 1e-3,
                "step {st:?} lands {v:.2e} m outside the reachable polygon; last iterations:\n{}",
                history()
            );
            assert!(
                (st.pose.yaw - st.from.yaw).abs() <= s.reachability.theta_max + 1e-9,
                "step at t = {:.2} turns too much",
                st.t
            );
            let keep_out =
                |o: &Obstacle, p: &Pose2| (p.x - o.x).hypot(p.y - o.y) - (o.radius + s.obstacles.security_margin);
            let recovered = last_soft.is_some_and(|j| k - j < s.timing.samples_per_step as u64);
            for o in w.obstacles() {
                let c = keep_out(o, &st.pose);
                t.worst_clearance = t.worst_clearance.min(c);
                t.obstacle_step_pairs += 1;
                if c < -1e-3 && recovered {
                    let contact = (st.pose.x - o.x).hypot(st.pose.y - o.y) - (o.radius + foot_radius);
                    assert!(
                        contact >= -1e-3,
                        "step {st:?} is on {o:?} ({:.3} m) after a soft recovery; last iterations:\n{}",
                        -contact,
                        history()
                    );
                    t.margin_intrusions += 1;
                } else {
                    assert!(
                        c >= -1e-3,
                        "step {st:?} is {:.3} m inside the keep-out circle of {o:?}; last iterations:\n{}",
                        -c,
                        history()
                    );
                }
            }
        }
        if (k + 1) % warmup == 0 {
            let rss = rss_bytes();
            match rss_after_warmup {
                None => rss_after_warmup = Some(rss),
                Some(_) => rss_max = rss_max.max(rss),
            }
        }
    }
    let c = w.counters();
    assert_eq!(c.iterations, t.iterations);
    assert_eq!(c.fallbacks, t.fallbacks, "fallback counter vs reports");
    assert_eq!(c.soft_recoveries, t.soft_recoveries, "soft recovery counter vs reports");
    assert_eq!(c.qp_failures, t.fallbacks, "every QP failure is one fallback");
    assert!(c.primary_failures >= c.qp_failures);
    assert_eq!(c.safe_mode_iterations, t.safe_mode_iterations);
    assert_eq!(c.rejected_commands, 0);
    assert_eq!(c.rejected_obstacles, t.rejected_obstacles);
    assert_eq!(t.reach_relaxed, 0, "the recovery relaxed the reachable polygon");
    if let Some(base) = rss_after_warmup.filter(|_| rss_max > 0) {
        let growth = rss_max.saturating_sub(base);
        eprintln!(
            "RSS after warm-up {} KiB, max after {} KiB, growth {} KiB",
            base / 1024,
            rss_max / 1024,
            growth / 1024
        );
        assert!(growth <= 2 << 20, "RSS grew by {} KiB after the warm-up minute", growth / 1024);
    }
    t
}

/// Found by 60-minute soaks of seeds 1 to 3 (t = 1042 s for seed 2): fast walking into obstacles
/// that appear within reach, the hard QP infeasible after a touchdown, and a recovery QP with one
/// slack for every row let the pinned step land 38 mm outside the reachable polygon (seed 0x165d29e36a11:
/// the same slack let the dynamics go and the CoM ran away). Fixed in formulation.rs and wpg.rs:
/// the recovery keeps the reachable polygon hard and relaxes obstacle margins before dynamics.
#[test]
fn obstacles_appearing_within_reach_of_a_fast_walk() {
    regression(18.0, 2);
}

/// A soak that once failed: it passes, reaches a recovery, and needs no hard fallback.
/// A seed found with the paper's fixed step timing: with it, the walk reaches the recovery it
/// checks; with the default (adapted timing, the landing a decision until touchdown) it takes
/// another path, which must not fall either (`soak` checks the CoM stays over the feet).
fn regression(minutes: f64, seed: u64) {
    let t = soak_with(common::paper_schedule(), minutes, seed);
    eprintln!("soak {minutes} min, seed {seed}, fixed timing: {t:?}");
    assert!(t.soft_recoveries > 0, "seed {seed} reached no recovery");
    assert_eq!(t.hard_fallbacks, 0);
    let t = soak(minutes, seed);
    eprintln!("soak {minutes} min, seed {seed}, adapted timing: {t:?}");
    assert_eq!(t.hard_fallbacks, 0);
}

/// Found by 60-minute soaks (seed 12, t = 233 s): walking backward and turning into two obstacles
/// whose keep-out circles overlap around the feet, every iteration a recovery, and the CoM ran
/// away. Passes since the recovery's yaw trust region is `theta_max` instead of 0.05 rad
/// (formulation.rs) and it gives up security margin before balance (wpg.rs).
#[test]
fn a_recovery_between_two_obstacles_catches_the_com() {
    regression(4.5, 12);
}

/// Found by 60-minute soaks with the margin priced 1e4 (seed 444, t = 35.7 s): a support foot at
/// the contact limit of one obstacle, the margin used up, and the recovery let the dynamics slack
/// grow rather than use more margin for the next steps. Fixed in wpg.rs: the margin costs 1e3.
#[test]
fn a_recovery_at_the_contact_limit_gives_up_margin_before_balance() {
    regression(1.0, 444);
}

#[test]
fn soak_random_commands_and_obstacles() {
    let minutes = env_or("FOOTFALL_SOAK_MINUTES", 5.0);
    let seed = env_or("FOOTFALL_SOAK_SEED", 0x5eed_f007_fa11_u64);
    let t = soak(minutes, seed);
    eprintln!("soak {minutes} min, seed {seed:#x}: {t:?}");
    let expected = (minutes * 60.0 / common::settings().timing.replan_period).round() as u64;
    assert_eq!(t.iterations, expected);
    // The inputs did exercise the walk: many steps, several command and obstacle changes, and
    // obstacles next to landed steps.
    assert!(t.steps as f64 >= minutes * 30.0, "only {} steps in {minutes} min", t.steps);
    assert!(t.commands as f64 >= minutes * 10.0 && t.obstacle_sets as f64 >= minutes * 6.0);
    assert!(t.obstacle_step_pairs > 0);
}

/// Found by the 600-minute soak (seed 0x5eedf007fa11, t = 807 s): a command given in the very
/// iteration the walk switches to `Stopping` restarts from double support with the CoM still
/// moving; the hard QP is infeasible at every iteration, the soft recovery's slack grows (21 mm to
/// 597 mm in 1.2 s) and, since a soft recovery resets the failure count, safe mode never engages: a
/// step lands 0.32 m outside the reachable polygon. Fixed in wpg.rs: a restart while moving
/// supports on the foot nearer the capture point, and soft recoveries count towards safe mode.
#[test]
fn a_command_in_the_first_stopping_iteration_keeps_the_constraints() {
    let s = common::settings();
    let mut w = Wpg::new(s.clone(), InitialState::standing(0.0, 0.0, 0.0, s.robot.feet_distance)).unwrap();
    let reach = ConvexPolygon::from_vertices(&s.reachability.vertices).unwrap();
    // Counted in NMPC samples, whatever the re-planning period.
    let per_sample = s.timing.replans_per_sample();
    w.set_command([0.2, 0.0, 0.0]).unwrap();
    for _ in 0..40 * per_sample {
        w.step(&[]);
    }
    w.set_command([0.0; 3]).unwrap();
    let mut steps = 0;
    while w.mode() != footfall::wpg::Mode::Stopping {
        w.step(&[]);
        steps += 1;
        assert!(steps < 100 * per_sample, "never stopped");
    }
    w.set_command([0.393, 0.092, 0.188]).unwrap();
    let mut soft = 0;
    for _ in 0..40 * per_sample {
        let r = w.step(&[]);
        soft += matches!(r.fallback, Some(FallbackReason::SoftRecovery { .. })) as usize;
        for o in w.output() {
            let v = common::cop_violation(&s, o);
            assert!(v <= 1e-6, "CoP {v:.3e} m outside at t = {:.2}", o.t);
        }
        if let Some(st) = r.landed {
            let poly = if st.side == Side::Right { reach } else { reach.mirrored() };
            let v = poly.signed_violation(st.from.to_local([st.pose.x, st.pose.y]));
            assert!(
                v <= 1e-3,
                "step at t = {:.2} lands {v:.3} m outside the reachable polygon after {soft} soft recoveries",
                st.t
            );
        }
    }
}
