//! Bad input gets a clear error and changes nothing: NaN and absurd commands, malformed or
//! impossible obstacles, malformed configuration.

use crate::common;

use footfall::obstacles::Obstacle;
use footfall::settings::{ConfigError, WpgSettings};
use footfall::wpg::{FallbackReason, InitialState, InputError, Wpg};

fn walking_wpg() -> Wpg {
    let s = common::settings();
    let mut w = Wpg::new(s.clone(), InitialState::standing(0.0, 0.0, 0.0, s.robot.feet_distance)).unwrap();
    w.set_command([0.2, 0.0, 0.0]).unwrap();
    for _ in 0..20 * s.timing.replans_per_sample() {
        w.step(&[]);
    }
    w
}

#[test]
fn nan_and_absurd_commands_are_rejected_those_beyond_a_limit_saturated_and_the_walk_goes_on() {
    let mut w = walking_wpg();
    for (cmd, axis) in
        [([f64::NAN, 0.0, 0.0], "vx"), ([0.1, f64::INFINITY, 0.0], "vy"), ([0.0, 0.0, f64::NEG_INFINITY], "wz")]
    {
        let e = w.set_command(cmd).unwrap_err();
        assert!(matches!(e, InputError::NonFinite { axis: a, .. } if a == axis), "{e}");
        assert!(e.to_string().contains(axis));
    }
    for (cmd, axis) in [([5.0, 0.0, 0.0], "vx"), ([0.0, -3.0, 0.0], "vy"), ([0.0, 0.0, 100.0], "wz")] {
        let e = w.set_command(cmd).unwrap_err();
        assert!(matches!(e, InputError::OutOfRange { axis: a, .. } if a == axis), "{e}");
    }
    assert_eq!(w.command(), [0.2, 0.0, 0.0], "a rejected command changed the reference");
    assert_eq!(w.counters().rejected_commands, 6);
    // Beyond a limit but within twice it: saturated and counted once, however often it is given.
    for _ in 0..3 {
        assert_eq!(w.set_command([0.2, 0.3, 0.0]), Ok(true));
    }
    assert_eq!(w.command(), [0.2, 0.25, 0.0]);
    assert_eq!(w.counters().saturated_commands, 1);
    assert_eq!(w.set_command([0.2, 0.0, 0.0]), Ok(false));
    for _ in 0..30 {
        let r = w.step(&[]);
        assert!(r.fallback.is_none());
        assert!(w.output().iter().all(|o| o.is_finite()));
    }
}

#[test]
fn an_obstacle_on_the_support_foot_is_refused_and_the_old_set_kept() {
    let mut w = walking_wpg();
    let good = [Obstacle { x: 5.0, y: 0.0, radius: 0.2 }];
    w.set_obstacles(&good).unwrap();
    let (_, support) = w.support();
    let e = w.set_obstacles(&[Obstacle { x: support.x + 0.1, y: support.y, radius: 0.2 }]).unwrap_err();
    assert!(matches!(e, InputError::ObstacleOnSupportFoot { index: 0, .. }), "{e}");
    assert!(e.to_string().contains("covers the current support foot"));
    assert_eq!(w.obstacles(), &good);
    let bad = [
        Obstacle { x: f64::NAN, y: 0.0, radius: 0.2 },
        Obstacle { x: 3.0, y: 0.0, radius: -1.0 },
        Obstacle { x: 3.0, y: 0.0, radius: 1e9 },
    ];
    for o in bad {
        assert!(matches!(w.set_obstacles(&[o]), Err(InputError::BadObstacle { .. })));
    }
    let many = vec![Obstacle { x: 9.0, y: 9.0, radius: 0.1 }; w.settings().obstacles.max_obstacles + 1];
    assert!(matches!(w.set_obstacles(&many), Err(InputError::TooManyObstacles { .. })));
    assert_eq!(w.obstacles(), &good);
    assert_eq!(w.counters().rejected_obstacles, 5);
    for _ in 0..10 {
        assert!(w.step(&[]).fallback.is_none());
    }
}

#[test]
fn an_obstacle_that_appears_over_the_next_footstep_is_avoided_without_panic() {
    let mut w = walking_wpg();
    let (_, support) = w.support();
    let step0 = w.planned_steps().next().unwrap().1;
    // On the ray from the support foot through the next step, 0.55 m from the support.
    let (dx, dy) = (step0.x - support.x, step0.y - support.y);
    let d = dx.hypot(dy);
    let ob = Obstacle { x: support.x + 0.55 * dx / d, y: support.y + 0.55 * dy / d, radius: 0.1 };
    let keep_out = ob.radius + w.settings().obstacles.security_margin;
    assert!(
        (step0.x - ob.x).hypot(step0.y - ob.y) < keep_out,
        "the planned step must start inside the keep-out circle"
    );
    w.set_obstacles(&[ob]).unwrap();
    // The step is already under way: the recovery may use the security margin, never the obstacle.
    let on_obstacle = ob.radius + 0.5 * w.settings().robot.foot_length.hypot(w.settings().robot.foot_width);
    let per_sample = w.settings().timing.replans_per_sample();
    let (mut landed, mut recovered_at) = (0, None);
    for k in 0..40 * per_sample {
        let r = w.step(&[]);
        assert!(w.output().iter().all(|o| o.is_finite()));
        if matches!(r.fallback, Some(FallbackReason::SoftRecovery { reach_relaxed: false, .. })) {
            recovered_at = Some(k);
        }
        if let Some(l) = r.landed {
            landed += 1;
            let d = (l.pose.x - ob.x).hypot(l.pose.y - ob.y);
            let recovered = recovered_at.is_some_and(|j| k - j < 8 * per_sample);
            let bound = if recovered { on_obstacle } else { keep_out };
            assert!(d >= bound - 1e-3, "step landed {d:.3} m from the obstacle centre (recovery: {recovered})");
        }
    }
    assert!(landed >= 3);
}

#[test]
fn malformed_configuration_names_the_key() {
    let cases = [
        ("[gains]\nalpha = -1.0\n", "gains.alpha"),
        ("[timing]\nhorizon = 15\n", "timing.horizon"),
        ("[reachability]\nvertices = [[0.0, 0.0], [1.0, 0.0]]\n", "reachability.vertices"),
        ("[reachability]\ntheta_max = 3.0\n", "reachability.theta_max"),
        ("[support_polygon]\nhalf_length = 0.5\n", "support_polygon.half_length"),
        ("[timing]\ncontrol_period = 0.03\n", "timing.control_period"),
        ("[gains]\nbeta = nan\n", "gains.beta"),
    ];
    for (text, key) in cases {
        match WpgSettings::from_toml_str(text) {
            Err(ConfigError::Invalid { key: k, .. }) => assert_eq!(k, key, "{text}"),
            other => panic!("{text}: expected an error naming {key}, got {other:?}"),
        }
    }
    for (text, needle) in
        [("[gains]\nalhpa = 2.5\n", "alhpa"), ("[robot\n", "robot"), ("[gains]\nalpha = \"big\"\n", "alpha")]
    {
        let e = WpgSettings::from_toml_str(text).unwrap_err();
        assert!(matches!(e, ConfigError::Parse(_)));
        assert!(e.to_string().contains(needle), "{text}: {e}");
    }
    assert!(WpgSettings::from_toml_str("").is_ok(), "an empty file takes the defaults");
}
