//! Property tests: any finite command and obstacle set gives a valid plan or a clear error, and the
//! configuration parser rejects every malformed field of `WpgSettings` with a message naming it.

use crate::common;

use footfall::obstacles::Obstacle;
use footfall::settings::{ConfigError, WpgSettings};
use footfall::wpg::{InitialState, InputError, Wpg};
use proptest::prelude::*;

/// Any finite `f64`, biased towards the interesting range.
fn finite() -> impl Strategy<Value = f64> {
    prop_oneof![
        3 => -1.0..1.0f64,
        1 => -1e3..1e3f64,
        1 => any::<f64>().prop_filter("finite", |v| v.is_finite()),
        1 => Just(0.0),
    ]
}

fn obstacle() -> impl Strategy<Value = Obstacle> {
    (
        prop_oneof![3 => -3.0..3.0f64, 1 => finite()],
        prop_oneof![3 => -3.0..3.0f64, 1 => finite()],
        prop_oneof![3 => -0.1..1.0f64, 1 => finite()],
    )
        .prop_map(|(x, y, radius)| Obstacle { x, y, radius })
}

fn walking(warmup: usize) -> Wpg {
    let s = common::settings();
    let mut w = Wpg::new(s.clone(), InitialState::standing(0.0, 0.0, 0.0, s.robot.feet_distance)).unwrap();
    w.set_command([0.2, 0.0, 0.0]).unwrap();
    for _ in 0..warmup {
        w.step(&[]);
    }
    w
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, ..ProptestConfig::default() })]

    /// Inputs are accepted or refused with an error naming what is wrong; whatever was accepted,
    /// stepping never panics, the output stays finite, and an iteration that reports no fallback
    /// keeps every 5 ms CoP in its support region.
    #[test]
    fn any_finite_command_and_obstacles_give_a_plan_or_a_clear_error(
        cmd in [finite(), finite(), finite()],
        obstacles in prop::collection::vec(obstacle(), 0..12),
        warmup in 0usize..24,
    ) {
        let s = common::settings();
        let mut w = walking(warmup);
        let before = w.command();
        let lim = [s.limits.vx_max, s.limits.vy_max, s.limits.wz_max];
        match w.set_command(cmd) {
            Ok(saturated) => {
                prop_assert!(cmd.iter().zip(lim).all(|(c, l)| c.abs() <= 2.0 * l));
                let clamped = [0, 1, 2].map(|k| cmd[k].clamp(-lim[k], lim[k]));
                prop_assert_eq!(w.command(), clamped);
                prop_assert_eq!(saturated, clamped != cmd);
            }
            Err(e) => {
                let axis = match &e {
                    InputError::OutOfRange { axis, .. } | InputError::NonFinite { axis, .. } => *axis,
                    other => return Err(TestCaseError::fail(format!("unexpected error kind {other:?}"))),
                };
                prop_assert!(e.to_string().contains(axis));
                prop_assert_eq!(w.command(), before, "a refused command changed the reference");
            }
        }
        let kept = w.obstacles().to_vec();
        match w.set_obstacles(&obstacles) {
            Ok(()) => prop_assert_eq!(w.obstacles(), &obstacles[..]),
            Err(e) => {
                prop_assert!(!e.to_string().is_empty());
                prop_assert_eq!(w.obstacles(), &kept[..], "a refused obstacle set changed the obstacles");
            }
        }
        for _ in 0..30 {
            let r = w.step(&[]);
            for o in w.output() {
                prop_assert!(o.is_finite(), "non-finite output at t = {}", o.t);
                if r.fallback.is_none() {
                    let v = common::cop_violation(&s, o);
                    prop_assert!(v <= 1e-6, "CoP {:.3e} m outside at t = {:.3} without a fallback", v, o.t);
                }
            }
            for (_, p, t) in w.planned_steps() {
                prop_assert!(p.is_finite() && t.is_finite());
            }
        }
    }
}

/// A leaf of the default settings: `section`, `key` and its default value.
fn fields() -> Vec<(String, String, toml::Value)> {
    let v = toml::Value::try_from(WpgSettings::default()).unwrap();
    let mut out = Vec::new();
    for (section, table) in v.as_table().unwrap() {
        for (key, value) in table.as_table().unwrap_or_else(|| panic!("{section} is not a table")) {
            out.push((section.clone(), key.clone(), value.clone()));
        }
    }
    out
}

/// Values of the wrong TOML type for a field of this default value.
fn wrong_types(default: &toml::Value) -> Vec<&'static str> {
    use toml::Value::*;
    match default {
        String(_) => vec!["42", "true", "[1, 2]", "{ a = 1 }"],
        Integer(_) => vec!["\"eight\"", "true", "2.5", "[8]"],
        Float(_) => vec!["\"big\"", "false", "[1.0]", "{ x = 1.0 }", "1979-05-27"],
        Boolean(_) => vec!["\"yes\"", "1", "1.0", "[true]"],
        Array(_) => vec!["\"square\"", "1.0", "[1.0, 2.0]", "[[\"a\", \"b\"]]"],
        _ => vec!["\"bad\""],
    }
}

/// Values of the right type but outside the field's range, for every field that has one; the
/// fields with no range are listed in `NO_RANGE`.
fn out_of_range(path: &str) -> Option<&'static [&'static str]> {
    Some(match path {
        "robot.com_height"
        | "robot.gravity"
        | "robot.mass"
        | "robot.foot_length"
        | "robot.foot_width"
        | "robot.feet_distance" => &["0.0", "-1.0", "nan", "inf", "-inf"],
        "support_polygon.half_length" => &["0.0", "-0.01", "0.2", "nan", "inf"],
        "support_polygon.half_width" => &["0.0", "-0.01", "0.1", "nan"],
        "support_polygon.executed_margin" => &["-1e-4", "0.01", "nan", "inf"],
        "reachability.vertices" => &[
            "[]",
            "[[0.0, 0.0], [1.0, 0.0]]",
            "[[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]]",
            "[[0.0, 0.0], [1.0, nan], [0.0, 1.0]]",
            "[[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0], [0.5, 0.5]]",
        ],
        "reachability.theta_max" => &["0.0", "-0.1", "1.6", "3.0", "nan", "inf"],
        "timing.control_period" => &["0.0", "-0.005", "0.03", "0.2", "nan"],
        "timing.sample_period" => &["0.0", "-0.1", "nan", "inf"],
        "timing.replan_period" => &["0.0", "-0.1", "0.003", "0.03", "0.2", "nan", "inf"],
        "timing.first_jerk_extension" => &["-0.1", "1.5", "nan", "inf"],
        "timing.horizon" => &["0", "15", "4", "128"],
        "timing.samples_per_step" => &["0", "1", "3", "32"],
        "timing.start_double_support_samples" => &["0", "16", "100"],
        "gains.alpha" | "gains.beta" | "gains.gamma" | "gains.unseen_step_weight" => &["0.0", "-1.0", "nan", "inf"],
        "gains.step_nominal_weight" => &["-1.0", "nan", "inf"],
        "gains.velocity_tracking" | "solver.backend" | "solver.terminal_capture" | "step_timing.decide" => {
            &["\"none\"", "\"\"", "\"MeanOverStep\""]
        }
        "gains.velocity_integral" => &["-0.1", "11.0", "nan", "inf"],
        "solver.yaw_damping" => &["-1.0", "nan", "inf"],
        "gains.velocity_window_steps" => &["0", "5", "100"],
        "obstacles.security_margin" => &["-0.1", "nan", "inf"],
        "obstacles.max_obstacles" => &["65", "1000", "-1"],
        "limits.vx_max" | "limits.vy_max" | "limits.wz_max" => &["0.0", "-0.1", "nan", "inf"],
        "swing.height" => &["-0.01", "0.5", "2.0", "nan"],
        "solver.pin_samples" => &["8", "9", "-1"],
        "swing.max_speed" | "swing.max_acceleration" => &["0.0", "-1.0", "nan", "inf"],
        "swing.landing_freeze" => &["-0.01", "1.0", "nan"],
        "fall.com_bound" => &["0.0", "-0.1", "11.0", "nan", "inf"],
        "feedback.com_gain" => &["-0.1", "1.5", "nan", "inf"],
        "feedback.max_error" => &["0.0", "-0.1", "2.0", "nan", "inf"],
        "feedback.dcm_threshold" => &["-0.01", "1.5", "nan", "inf"],
        "step_timing.min_step_samples" => &["1", "9", "-1"],
        "step_timing.max_step_samples" => &["7", "33", "-1"],
        "step_timing.max_advance" => &["5", "-1"],
        "step_timing.deviation_weight" | "step_timing.obstacle_clearance" => &["-1.0", "nan", "inf"],
        _ => return None,
    })
}

/// Fields with no out-of-range value: any value of the right type is meaningful.
const NO_RANGE: &[&str] = &[
    "robot.name",
    "solver.max_consecutive_fallbacks",
    "filter.reinitialise_nmpc",
    "fall.capture_test",
    "step_timing.adapt",
];

fn doc(section: &str, key: &str, value: &str) -> String {
    format!("[{section}]\n{key} = {value}\n")
}

/// The error names the field: a validation error carries its dotted path (or, for a rule between
/// two fields, names it in the reason), a parse error the key (and the offending line).
fn names_the_field(e: &ConfigError, section: &str, key: &str) -> bool {
    let path = format!("{section}.{key}");
    match e {
        ConfigError::Invalid { key: k, reason } => *k == path || reason.contains(&path),
        ConfigError::Parse(m) => m.contains(key),
    }
}

#[test]
fn every_field_of_the_wrong_type_is_rejected_with_a_message_naming_it() {
    let all = fields();
    assert!(all.len() >= 30, "only {} fields found", all.len());
    for (section, key, default) in &all {
        for bad in wrong_types(default) {
            let text = doc(section, key, bad);
            match WpgSettings::from_toml_str(&text) {
                Err(e) => assert!(
                    names_the_field(&e, section, key),
                    "{text:?}: the error does not name `{section}.{key}`: {e}"
                ),
                Ok(_) => panic!("{text:?} was accepted"),
            }
        }
    }
}

#[test]
fn every_field_out_of_its_range_is_rejected_with_a_message_naming_it() {
    let mut covered = 0;
    for (section, key, _) in fields() {
        let path = format!("{section}.{key}");
        let Some(values) = out_of_range(&path) else {
            assert!(
                NO_RANGE.contains(&path.as_str()),
                "`{path}` has neither out-of-range cases nor a place in NO_RANGE"
            );
            continue;
        };
        for bad in values {
            let text = doc(&section, &key, bad);
            match WpgSettings::from_toml_str(&text) {
                Err(e) => {
                    assert!(names_the_field(&e, &section, &key), "{text:?}: the error does not name `{path}`: {e}")
                }
                Ok(_) => panic!("{text:?} was accepted"),
            }
        }
        covered += 1;
    }
    assert!(covered >= 30);
}

#[test]
fn unknown_keys_and_sections_are_rejected_by_name() {
    for (section, key, _) in fields() {
        let text = format!("[{section}]\n{key}_typo = 1\n");
        let e = WpgSettings::from_toml_str(&text).unwrap_err();
        assert!(e.to_string().contains(&format!("{key}_typo")), "{text:?}: {e}");
    }
    let e = WpgSettings::from_toml_str("[robots]\nmass = 1.0\n").unwrap_err();
    assert!(e.to_string().contains("robots"), "{e}");
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, ..ProptestConfig::default() })]

    /// A random out-of-range float for a field that must be positive is rejected by name.
    #[test]
    fn positive_fields_reject_any_non_positive_value(field in 0usize..15, v in prop_oneof![-1e300..=0.0f64, Just(f64::NAN), Just(f64::NEG_INFINITY), Just(f64::INFINITY)]) {
        let paths = [
            "robot.com_height", "robot.gravity", "robot.mass", "robot.foot_length", "robot.foot_width", "robot.feet_distance",
            "support_polygon.half_length", "support_polygon.half_width", "timing.sample_period",
            "gains.alpha", "gains.beta", "gains.gamma", "limits.vx_max", "limits.vy_max", "limits.wz_max",
        ];
        let (section, key) = paths[field].split_once('.').unwrap();
        let value = if v.is_nan() { "nan".to_string() } else if v.is_infinite() { if v > 0.0 { "inf".into() } else { "-inf".into() } } else { format!("{v:e}") };
        let text = doc(section, key, &value);
        match WpgSettings::from_toml_str(&text) {
            Err(e) => prop_assert!(names_the_field(&e, section, key), "{:?}: {}", text, e),
            Ok(_) => prop_assert!(false, "{:?} was accepted", text),
        }
    }

    /// Any text: parsing returns, never panics.
    #[test]
    fn parsing_arbitrary_text_never_panics(text in "(\\[[a-z_]{0,16}\\]\n)?([a-z_]{1,24} = ([-0-9.e]{1,12}|\"[a-z]{0,6}\"|true|nan|\\[[-0-9., \\[\\]]{0,30}\\])\n){0,6}") {
        let _ = WpgSettings::from_toml_str(&text);
        let _ = footfall::experiments::Scenario::from_toml_str(&text);
    }
}

/// Found while writing the config fuzz target: `timing.control_period` had no lower bound, and
/// `Wpg::new` allocates one output sample per control period of an NMPC period, so 1e-9 s asked
/// for 1e8 samples (about 15 GB) and aborted the process. Now at most 1000 per NMPC sample.
#[test]
fn a_control_period_that_asks_for_millions_of_output_samples_is_rejected() {
    for cp in ["1e-9", "1e-7", "1e-300"] {
        let text = doc("timing", "control_period", cp);
        match WpgSettings::from_toml_str(&text) {
            Err(e) => assert!(names_the_field(&e, "timing", "control_period"), "{text:?}: {e}"),
            Ok(s) => panic!("{text:?} accepted: {} output samples per NMPC iteration", s.timing.substeps()),
        }
    }
}

/// Found by `fuzz_config` (controller/fuzz): a subnormal CoP box side passes validation (it is
/// finite and > 0), but the box's area underflows, so the support polygon is not convex and
/// `geometry.rs` panics ("a box with positive sides is convex") on the first step. Either the
/// settings refuse it by name or the walk steps without panicking. Settings now require 1 mm.
#[test]
fn a_subnormal_support_polygon_side_is_refused_or_walks() {
    for (key, value) in [("half_length", "1e-321"), ("half_width", "1e-321"), ("half_length", "1e-160")] {
        let text = doc("support_polygon", key, value);
        let Ok(s) = WpgSettings::from_toml_str(&text) else { continue };
        let result = std::panic::catch_unwind(|| {
            let mut w = Wpg::new(s.clone(), InitialState::standing(0.0, 0.0, 0.0, s.robot.feet_distance)).unwrap();
            w.set_command([0.1, 0.0, 0.0]).unwrap();
            for _ in 0..3 {
                w.step(&[]);
            }
        });
        assert!(result.is_ok(), "{text:?} was accepted and then panicked");
    }
}
