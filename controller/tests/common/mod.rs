//! Shared helpers of the integration tests: load the shipped configuration and scenarios, run
//! them, and check the walk with an independent oracle (plain geometry written here, not the
//! formulation's rows).
#![allow(dead_code)]

pub mod qp_gen;
pub mod recorded;
pub mod rng;

pub use rng::Rng;

use footfall::experiments::{run, RunRecord, Scenario};
use footfall::settings::WpgSettings;
use footfall::wpg::{OutputSample, SupportLabel};
use std::collections::HashMap;
use std::path::PathBuf;
use std::sync::{Mutex, OnceLock};

pub fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).parent().unwrap().to_path_buf()
}

pub fn settings() -> WpgSettings {
    WpgSettings::from_toml_str(&std::fs::read_to_string(repo().join("config/hrp2.toml")).unwrap()).unwrap()
}

pub fn scenario(name: &str) -> Scenario {
    let p = repo().join("config/scenarios").join(format!("{name}.toml"));
    Scenario::from_toml_str(&std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))).unwrap()
}

/// Every shipped scenario, by name.
pub fn scenario_names() -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(repo().join("config/scenarios"))
        .unwrap()
        .filter_map(|e| {
            let p = e.unwrap().path();
            (p.extension()? == "toml").then(|| p.file_stem().unwrap().to_string_lossy().into_owned())
        })
        .collect();
    v.sort();
    v
}

/// The run of a shipped scenario with the shipped settings, computed once per test binary.
pub fn shipped_run(name: &str) -> &'static RunRecord {
    static RUNS: OnceLock<Mutex<HashMap<String, &'static OnceLock<RunRecord>>>> = OnceLock::new();
    let cell: &'static OnceLock<RunRecord> = RUNS
        .get_or_init(Default::default)
        .lock()
        .unwrap()
        .entry(name.to_string())
        .or_insert_with(|| Box::leak(Box::new(OnceLock::new())));
    cell.get_or_init(|| run(&settings(), &scenario(name), |_, _| {}).unwrap())
}

/// The shipped settings re-planning once per sample (`timing.replan_period = T`), step timing
/// still adapted: the schedule before 5 ms re-planning became the default.
pub fn once_per_sample() -> WpgSettings {
    let mut s = settings();
    s.timing.replan_period = s.timing.sample_period;
    s
}

/// The shipped settings with the paper's schedule: fixed step timing, re-planning once per
/// sample (the behaviour the golden digests hold).
pub fn paper_schedule() -> WpgSettings {
    let mut s = settings();
    s.step_timing.adapt = false;
    s.timing.replan_period = s.timing.sample_period;
    s
}

/// Largest difference between two runs' CoM, CoP and feet over their common samples (m).
pub fn largest_difference(a: &RunRecord, b: &RunRecord) -> f64 {
    let values = |o: &footfall::wpg::OutputSample| -> Vec<f64> {
        o.com.iter().chain(&o.cop).chain(&o.left).chain(&o.right).copied().collect()
    };
    a.samples
        .iter()
        .zip(&b.samples)
        .flat_map(|(x, y)| values(x).into_iter().zip(values(y)).map(|(p, q)| (p - q).abs()))
        .fold(0.0, f64::max)
}

/// World-frame corners of a foot's CoP box.
pub fn box_corners(s: &WpgSettings, x: f64, y: f64, yaw: f64) -> [[f64; 2]; 4] {
    let (hx, hy) = (s.support_polygon.half_length, s.support_polygon.half_width);
    let (sn, c) = yaw.sin_cos();
    [[hx, hy], [-hx, hy], [-hx, -hy], [hx, -hy]].map(|[a, b]| [x + c * a - sn * b, y + sn * a + c * b])
}

/// Distance by which `p` lies outside the foot box (<= 0 inside), in the foot frame.
pub fn outside_box(s: &WpgSettings, foot: &[f64; 4], p: [f64; 2]) -> f64 {
    let (sn, c) = foot[3].sin_cos();
    let (dx, dy) = (p[0] - foot[0], p[1] - foot[1]);
    let (lx, ly) = (c * dx + sn * dy, -sn * dx + c * dy);
    (lx.abs() - s.support_polygon.half_length).max(ly.abs() - s.support_polygon.half_width)
}

/// Distance by which `p` lies outside the convex hull of `pts` (<= 0 inside), brute force over
/// all pairs of points: `p` is inside iff it is on the inner side of every hull edge.
pub fn outside_hull(pts: &[[f64; 2]], p: [f64; 2]) -> f64 {
    let mut worst = f64::NEG_INFINITY;
    for i in 0..pts.len() {
        for j in 0..pts.len() {
            if i == j {
                continue;
            }
            let (a, b) = (pts[i], pts[j]);
            let e = [b[0] - a[0], b[1] - a[1]];
            let len = (e[0] * e[0] + e[1] * e[1]).sqrt();
            if len < 1e-12 {
                continue;
            }
            let n = [e[1] / len, -e[0] / len];
            let side = |q: [f64; 2]| n[0] * (q[0] - a[0]) + n[1] * (q[1] - a[1]);
            // An edge of the hull: all points on its inner side.
            if pts.iter().all(|q| side(*q) <= 1e-12) {
                worst = worst.max(side(p));
            }
        }
    }
    worst
}

/// How far the CoP of a sample lies outside its support region (single foot box, or the hull of
/// both boxes in double support).
pub fn cop_violation(s: &WpgSettings, o: &OutputSample) -> f64 {
    match o.support.expect("every sample has a support") {
        SupportLabel::Left => {
            assert!(o.left[2].abs() < 1e-12, "support foot in the air at t = {}", o.t);
            outside_box(s, &o.left, o.cop)
        }
        SupportLabel::Right => {
            assert!(o.right[2].abs() < 1e-12, "support foot in the air at t = {}", o.t);
            outside_box(s, &o.right, o.cop)
        }
        SupportLabel::Double => {
            assert!(
                o.left[2].abs() < 1e-12 && o.right[2].abs() < 1e-12,
                "a foot in the air in double support at t = {}",
                o.t
            );
            let mut pts = box_corners(s, o.left[0], o.left[1], o.left[3]).to_vec();
            pts.extend(box_corners(s, o.right[0], o.right[1], o.right[3]));
            outside_hull(&pts, o.cop)
        }
    }
}

/// Robot-frame velocity of a sample (the heading is the mean of the feet's yaws).
pub fn robot_frame_velocity(o: &OutputSample) -> [f64; 2] {
    let heading = o.left[3] + (o.right[3] - o.left[3]) / 2.0;
    let (sn, c) = heading.sin_cos();
    [c * o.com_vel[0] + sn * o.com_vel[1], -sn * o.com_vel[0] + c * o.com_vel[1]]
}

/// Mean robot-frame velocity and yaw rate over `[t0, t1]`.
pub fn mean_velocity(rec: &RunRecord, t0: f64, t1: f64) -> [f64; 3] {
    let w: Vec<&OutputSample> = rec.samples.iter().filter(|o| o.t > t0 && o.t <= t1).collect();
    let n = w.len() as f64;
    let vx = w.iter().map(|o| robot_frame_velocity(o)[0]).sum::<f64>() / n;
    let vy = w.iter().map(|o| robot_frame_velocity(o)[1]).sum::<f64>() / n;
    let heading = |o: &OutputSample| o.left[3] + (o.right[3] - o.left[3]) / 2.0;
    let wz = (heading(w[w.len() - 1]) - heading(w[0])) / (w[w.len() - 1].t - w[0].t);
    [vx, vy, wz]
}

/// Worst errors of an IK solution against its target.
pub struct Achieved {
    pub com: f64,
    pub feet_pos: f64,
    pub feet_rot: f64,
    pub waist: f64,
}

/// CoM, feet and waist errors of `q` against `target`, by forward kinematics.
pub fn achieved(
    model: &footfall::multibody::Model,
    legs: &footfall::multibody::LegConfig,
    target: &footfall::multibody::IkTarget,
    q: &nalgebra::DVector<f64>,
) -> Achieved {
    let mut d = footfall::multibody::kinematics::Data::new(model);
    footfall::multibody::kinematics::forward_kinematics(model, &mut d, q);
    let c = footfall::multibody::kinematics::center_of_mass(model, &mut d);
    let mut a = Achieved {
        com: (c - nalgebra::Vector3::from(target.com)).amax(),
        feet_pos: 0.0,
        feet_rot: 0.0,
        waist: footfall::multibody::spatial::log3(
            &(footfall::multibody::spatial::rot_z(target.waist_yaw) * d.world_m_body[0].r.transpose()),
        )
        .amax(),
    };
    for (name, f) in [(&legs.left_foot, target.left_foot), (&legs.right_foot, target.right_foot)] {
        let x = footfall::multibody::kinematics::frame_placement(model, &d, model.frame_index(name).unwrap());
        a.feet_pos = a.feet_pos.max((x.p - nalgebra::Vector3::new(f[0], f[1], f[2])).amax());
        a.feet_rot = a.feet_rot.max(
            footfall::multibody::spatial::log3(&(footfall::multibody::spatial::rot_z(f[3]) * x.r.transpose())).amax(),
        );
    }
    a
}

/// `Err` naming the first joint outside its limits.
pub fn within_limits(model: &footfall::multibody::Model, q: &nalgebra::DVector<f64>) -> Result<(), String> {
    for (k, b) in model.bodies.iter().skip(1).enumerate() {
        let j = b.joint.as_ref().unwrap();
        let v = q[7 + k];
        if v < j.lower || v > j.upper {
            return Err(format!("{} = {v} outside [{}, {}]", j.name, j.lower, j.upper));
        }
    }
    Ok(())
}

/// The Python of the oracles and of example-robot-data: `$FOOTFALL_PYTHON`, default
/// `<repo>/.venv/bin/python`.
pub fn python() -> PathBuf {
    std::env::var_os("FOOTFALL_PYTHON").map(PathBuf::from).unwrap_or_else(|| repo().join(".venv/bin/python"))
}

/// Talos (`talos_reduced.urdf`) from example-robot-data, located in [`python`]'s environment.
pub fn talos_urdf() -> String {
    let python = python();
    let out = std::process::Command::new(&python)
        .args(["-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"])
        .output()
        .unwrap_or_else(|e| panic!("cannot run {python:?}: {e}"));
    assert!(out.status.success());
    let purelib = PathBuf::from(String::from_utf8(out.stdout).unwrap().trim());
    let path = purelib.join("cmeel.prefix/share/example-robot-data/robots/talos_data/robots/talos_reduced.urdf");
    std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("Talos URDF at {path:?}: {e}"))
}

/// Talos standing in half-sitting with the left sole exactly on z = 0: the configuration, the
/// CoM height above the sole and the distance between the feet (left minus right, along y).
pub fn talos_standing(
    model: &footfall::multibody::Model,
    legs: &footfall::multibody::LegConfig,
) -> (nalgebra::DVector<f64>, f64, f64) {
    use footfall::multibody::kinematics::{center_of_mass, forward_kinematics, frame_placement, Data};
    let mut q = footfall::multibody::talos::half_sitting(model).unwrap();
    let mut d = Data::new(model);
    forward_kinematics(model, &mut d, &q);
    let c = center_of_mass(model, &mut d);
    let l = frame_placement(model, &d, model.frame_index(&legs.left_foot).unwrap()).p;
    let r = frame_placement(model, &d, model.frame_index(&legs.right_foot).unwrap()).p;
    q[2] -= l.z;
    (q, c.z - l.z, l.y - r.y)
}
