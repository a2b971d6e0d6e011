//! The scenario runner as a user runs it: `controller simulate`, its files, determinism, errors.

use crate::common;

use std::path::Path;
use std::process::Command;

fn simulate(scenario: &str, out: &Path, config: Option<&Path>) -> std::process::Output {
    let repo = common::repo();
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_controller"));
    cmd.current_dir(&repo).arg("simulate").arg(scenario).arg("--out").arg(out).arg("--quiet");
    if let Some(c) = config {
        cmd.arg("--config").arg(c);
    }
    cmd.output().unwrap()
}

/// Two runs of a scenario with `--no-timing` write byte-identical files, plots included.
#[test]
fn without_timing_two_runs_write_identical_files() {
    let dir = std::env::temp_dir().join(format!("footfall-cli-nt-{}", std::process::id()));
    let (a, b) = (dir.join("a"), dir.join("b"));
    for out in [&a, &b] {
        let o = Command::new(env!("CARGO_BIN_EXE_controller"))
            .current_dir(common::repo())
            .args(["simulate", "config/scenarios/experiment_a.toml", "--quiet", "--no-timing", "--out"])
            .arg(out)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    let summary: serde_json::Value = serde_json::from_str(&read(&a.join("summary.json"))).unwrap();
    assert!(summary["solve_us_median"].is_null(), "no timing, yet solve_us_median = {}", summary["solve_us_median"]);
    let solve_us = read(&a.join("iterations.csv"))
        .lines()
        .skip(1)
        .map(|l| l.split(',').nth(5).unwrap_or("?").to_string())
        .find(|c| !c.is_empty());
    assert_eq!(solve_us, None, "a solve_us value without timing");
    let mut names: Vec<_> = std::fs::read_dir(&a).unwrap().map(|e| e.unwrap().file_name()).collect();
    names.sort();
    assert!(names.len() >= 6, "{names:?}");
    for name in names {
        let (x, y) = (std::fs::read(a.join(&name)).unwrap(), std::fs::read(b.join(&name)).unwrap());
        assert!(x == y, "{} differs between two runs", name.to_string_lossy());
    }
    let _ = std::fs::remove_dir_all(&dir);
}

fn read(p: &Path) -> String {
    std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// Drops the wall-clock columns (`solve_us` in iterations.csv, `solve_us_*` in summary.json).
fn without_timing(name: &str, text: &str) -> String {
    match name {
        "iterations.csv" => text
            .lines()
            .map(|l| l.split(',').enumerate().filter(|(i, _)| *i != 5).map(|(_, c)| c).collect::<Vec<_>>().join(","))
            .collect::<Vec<_>>()
            .join("\n"),
        "summary.json" => text.lines().filter(|l| !l.contains("solve_us")).collect::<Vec<_>>().join("\n"),
        _ => text.to_string(),
    }
}

#[test]
fn simulate_writes_every_file_and_is_deterministic() {
    let dir = std::env::temp_dir().join(format!("footfall-cli-{}", std::process::id()));
    let (a, b) = (dir.join("a"), dir.join("b"));
    for out in [&a, &b] {
        let o = simulate("config/scenarios/forward.toml", out, None);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    let header = read(&a.join("trajectory.csv")).lines().next().unwrap().to_string();
    for col in [
        "t", "com_x", "com_y", "com_z", "com_vx", "com_vy", "cop_x", "cop_y", "lf_x", "lf_y", "lf_z", "lf_yaw", "rf_x",
        "rf_y", "rf_z", "rf_yaw", "support",
    ] {
        assert!(header.split(',').any(|c| c == col), "trajectory.csv lacks {col}");
    }
    assert!(read(&a.join("steps.csv")).starts_with("t,side,x,y,yaw"));
    assert!(read(&a.join("iterations.csv")).starts_with("t,mode,status,backend,qp_iterations,solve_us,fallback"));
    let summary: serde_json::Value = serde_json::from_str(&read(&a.join("summary.json"))).unwrap();
    for key in [
        "distance_walked",
        "mean_velocity",
        "min_obstacle_clearance",
        "max_constraint_violation",
        "fallbacks",
        "solve_us_median",
        "solve_us_p99",
    ] {
        assert!(summary.get(key).is_some(), "summary.json lacks {key}");
    }
    assert!(summary["distance_walked"].as_f64().unwrap() > 1.5);
    let png = std::fs::read(a.join("plot.png")).unwrap();
    assert_eq!(&png[1..4], b"PNG");
    assert!(png.len() > 20_000, "plot.png looks empty");
    assert!(read(&a.join("plot.svg")).contains("<svg"));
    let rows = read(&a.join("trajectory.csv")).lines().count();
    assert_eq!(rows, 1 + 12 * 200, "one row per 5 ms");
    for name in ["trajectory.csv", "steps.csv", "iterations.csv", "summary.json"] {
        assert_eq!(
            without_timing(name, &read(&a.join(name))),
            without_timing(name, &read(&b.join(name))),
            "{name} differs between two runs"
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn malformed_inputs_give_a_clear_error_and_no_panic() {
    let dir = std::env::temp_dir().join(format!("footfall-cli-bad-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let bad_config = dir.join("bad.toml");
    std::fs::write(&bad_config, "[gains]\nalpha = -2.5\n").unwrap();
    let o = simulate("config/scenarios/forward.toml", &dir.join("o1"), Some(&bad_config));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    assert!(err.contains("gains.alpha") && !err.contains("panicked"), "{err}");

    let bad_scenario = dir.join("scenario.toml");
    std::fs::write(&bad_scenario, "name = \"x\"\nduration = 5.0\n[[command]]\nt = 0.0\nvelocity = [0.1, 0.0]\n")
        .unwrap();
    let o = simulate(bad_scenario.to_str().unwrap(), &dir.join("o2"), None);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    assert!(err.contains("velocity") && !err.contains("panicked"), "{err}");

    // An absurd command inside a valid scenario is refused by the controller, reported, and the run completes.
    let absurd = dir.join("absurd.toml");
    std::fs::write(&absurd, "name = \"absurd\"\nduration = 3.0\n[[command]]\nt = 0.0\nvelocity = [0.2, 0.0, 0.0]\n[[command]]\nt = 1.0\nvelocity = [1e9, 0.0, 0.0]\n").unwrap();
    let out = dir.join("o3");
    let o = simulate(absurd.to_str().unwrap(), &out, None);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(err.contains("more than twice the limit"), "{err}");
    let summary: serde_json::Value = serde_json::from_str(&read(&out.join("summary.json"))).unwrap();
    assert_eq!(summary["rejected_inputs"], 1);
    assert_eq!(summary["non_finite_values"], 0);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn simulate_filter_writes_the_online_filter_files() {
    let out = std::env::temp_dir().join(format!("footfall-cli-filter-{}", std::process::id()));
    let repo = common::repo();
    let o = Command::new(env!("CARGO_BIN_EXE_controller"))
        .current_dir(&repo)
        .args(["simulate", "config/scenarios/forward.toml", "--quiet", "--filter", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let joints = read(&out.join("joints.csv"));
    let header = joints.lines().next().unwrap();
    assert!(
        header.starts_with("t,base_x") && header.contains(",RLEG_JOINT0,") && header.contains(",RLEG_JOINT0_dot"),
        "{header}"
    );
    assert_eq!(joints.lines().count(), 1 + 12 * 200, "one row per 5 ms");
    assert!(read(&out.join("filter_zmp.csv")).starts_with("t,zmp_ref_x,zmp_ref_y,zmp_mb_x,zmp_mb_y,zmp_mb_filtered_x"));
    assert_eq!(&std::fs::read(out.join("filter.png")).unwrap()[1..4], b"PNG");
    assert!(read(&out.join("filter.svg")).contains("<svg"));
    let summary: serde_json::Value = serde_json::from_str(&read(&out.join("summary.json"))).unwrap();
    let f = &summary["filter"];
    assert_eq!(f["reinitialise_nmpc"], false);
    let (before, after) =
        (f["zmp_error_before"]["rms"].as_f64().unwrap(), f["zmp_error_after"]["rms"].as_f64().unwrap());
    assert!(after < 0.5 * before, "{before} -> {after}");
    assert!(f["zmp_error_after"]["max"].as_f64().unwrap() < f["zmp_error_before"]["max"].as_f64().unwrap());
    let _ = std::fs::remove_dir_all(&out);
}

/// Run from another directory with no `--config`, the shipped settings are built in and give the
/// same walk as `--config config/hrp2.toml`; `FOOTFALL_CONFIG` names another file, and a missing
/// one is a clear error.
#[test]
fn settings_are_found_from_any_directory() {
    let dir = std::env::temp_dir().join(format!("footfall-cli-cwd-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let scenario = common::repo().join("config/scenarios/forward.toml");
    let run = |out: &str, env: Option<&str>, config: Option<&Path>| {
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_controller"));
        cmd.current_dir(&dir).env_remove("FOOTFALL_CONFIG").arg("simulate").arg(&scenario);
        cmd.args(["--quiet", "--no-timing", "--out", out]);
        if let Some(v) = env {
            cmd.env("FOOTFALL_CONFIG", v);
        }
        if let Some(c) = config {
            cmd.arg("--config").arg(c);
        }
        cmd.output().unwrap()
    };
    let built_in = run("built_in", None, None);
    assert!(built_in.status.success(), "{}", String::from_utf8_lossy(&built_in.stderr));
    let file = run("file", None, Some(&common::repo().join("config/hrp2.toml")));
    assert!(file.status.success());
    assert_eq!(read(&dir.join("built_in/trajectory.csv")), read(&dir.join("file/trajectory.csv")));
    let slow = dir.join("slow.toml");
    std::fs::write(&slow, "[limits]\nvx_max = 0.1\n").unwrap();
    let env = run("env", Some(slow.to_str().unwrap()), None);
    assert!(env.status.success(), "{}", String::from_utf8_lossy(&env.stderr));
    let summary: serde_json::Value = serde_json::from_str(&read(&dir.join("env/summary.json"))).unwrap();
    assert_eq!(summary["saturated_commands"], 1, "FOOTFALL_CONFIG's vx_max 0.1 not used: {summary}");
    let missing = run("missing", Some("/nonexistent/footfall.toml"), None);
    assert!(!missing.status.success());
    assert!(String::from_utf8_lossy(&missing.stderr).contains("/nonexistent/footfall.toml"));
    let _ = std::fs::remove_dir_all(&dir);
}
