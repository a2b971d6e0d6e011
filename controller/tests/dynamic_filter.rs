//! The dynamic filter on a walking reference: one pass cuts the RMS multi-body ZMP error
//! `|z_ref - z_mb|` at least in half, on every one-step window along the walk.

use crate::common;

use footfall::filter::walk::{straight_walk, WalkParams};
use footfall::filter::{
    Continuation, DynamicFilter, FilterError, FilterSettings, PreviewController, PreviewState, PreviewTail,
    ReferenceSample,
};
use footfall::multibody::{hrp2, LegConfig, Model};

/// The test walk: four steps, starting 2 s in (the generator's preview sees the first ZMP transfer
/// from rest) and standing 0.8 s at the end.
fn walk_params() -> WalkParams {
    WalkParams { stand_after: 0.8, ..WalkParams::default() }
}

/// Runs the filter on one-step windows every 100 ms (the NMPC's period) from 1.4 s (before the
/// first ZMP transfer) to the end, as the pattern generator would feed them; returns (RMS before,
/// RMS after, worst window ratio).
fn filter_walk(label: &str, filter: &mut DynamicFilter, walk: &[ReferenceSample]) -> (f64, f64, f64) {
    let horizon = filter.settings().horizon;
    let (mut sum_before, mut sum_after, mut count) = (0.0, 0.0, 0usize);
    let (mut max_before, mut max_after) = (0.0f64, 0.0f64);
    let mut worst_ratio = 0.0f64;
    let mut start = walk.iter().position(|s| s.t >= 1.4 - 1e-9).unwrap();
    while start + horizon <= walk.len() {
        let out = filter.filter(&walk[start..start + horizon]).unwrap();
        assert!(out.ik_failures.is_empty(), "{label}: window at {start}: {:?}", out.ik_failures);
        assert_eq!(out.q.len(), horizon);
        let (b, a) = (out.error_before, out.error_after);
        if b.rms > 1e-3 {
            worst_ratio = worst_ratio.max(a.rms / b.rms);
        }
        sum_before += b.rms * b.rms * horizon as f64;
        sum_after += a.rms * a.rms * horizon as f64;
        count += horizon;
        max_before = max_before.max(b.max);
        max_after = max_after.max(a.max);
        start += 20;
    }
    let (rb, ra) = ((sum_before / count as f64).sqrt(), (sum_after / count as f64).sqrt());
    println!(
        "{label}: {} windows, RMS |z_ref - z_mb| {:.2} -> {:.2} mm (ratio {:.3}), max {:.2} -> {:.2} mm; \
         worst window RMS ratio {:.3}",
        count / horizon,
        1e3 * rb,
        1e3 * ra,
        ra / rb,
        1e3 * max_before,
        1e3 * max_after,
        worst_ratio
    );
    (rb, ra, worst_ratio)
}

#[test]
fn filter_halves_zmp_error_along_the_walk() {
    let walk = straight_walk(&walk_params()).unwrap();
    let mut filter = DynamicFilter::new(hrp2::model(), FilterSettings::default()).unwrap();
    let (rb, ra, worst) = filter_walk("hrp2", &mut filter, &walk);
    assert!(rb > 1e-3, "the walk has a multi-body ZMP error to correct ({rb})");
    assert!(ra <= 0.5 * rb, "RMS {ra} not at most half of {rb}");
    assert!(worst <= 0.5, "a window kept {worst} of its RMS error");
}

/// Talos from example-robot-data (located in `$FOOTFALL_PYTHON`'s environment, default
/// `<repo>/.venv/bin/python`), from its half-sitting, with the walk scaled to its CoM height and
/// feet distance.
#[test]
fn filter_halves_zmp_error_on_talos() {
    let model = Model::from_urdf_str(&common::talos_urdf()).unwrap();
    let legs = LegConfig::talos();
    let (q, com_height, feet_distance) = common::talos_standing(&model, &legs);
    let params = WalkParams { com_height, feet_distance, ..walk_params() };
    let walk = straight_walk(&params).unwrap();
    let settings =
        FilterSettings { com_height: params.com_height, legs, initial_posture: Some(q), ..FilterSettings::default() };
    let mut filter = DynamicFilter::new(model, settings).unwrap();
    let (rb, ra, worst) = filter_walk("talos", &mut filter, &walk);
    assert!(rb > 1e-3 && ra <= 0.5 * rb && worst <= 0.5, "{rb} -> {ra}, worst window {worst}");
}

/// Consecutive windows share one correction signal: the second window resumes from the first's
/// state at its start time; after `reset` it starts from zero again.
#[test]
fn correction_resumes_across_windows() {
    let walk = straight_walk(&WalkParams::default()).unwrap();
    let mut filter = DynamicFilter::new(hrp2::model(), FilterSettings::default()).unwrap();
    let first = filter.filter(&walk[500..660]).unwrap();
    let second = filter.filter(&walk[520..680]).unwrap();
    for axis in 0..2 {
        assert_eq!(second.corrected_com[0][axis], first.corrected_com[20][axis]);
        assert_eq!(second.corrected_com_vel[0][axis], first.corrected_com_vel[20][axis]);
    }
    assert_ne!(second.corrected_com[0][0], walk[520].com[0]);
    filter.reset();
    let fresh = filter.filter(&walk[520..680]).unwrap();
    assert_eq!(fresh.corrected_com[0][0], walk[520].com[0]);
}

/// A pattern generator re-initialised from the corrected CoM position: its next reference is
/// shifted by the correction there. `Reinitialised` continues the corrected CoM (position,
/// velocity, acceleration) instead of applying the correction a second time as `Resume` does.
#[test]
fn reinitialised_correction_continues_the_corrected_com() {
    let walk = straight_walk(&WalkParams::default()).unwrap();
    let run = |continuation| {
        let mut filter =
            DynamicFilter::new(hrp2::model(), FilterSettings { continuation, ..FilterSettings::default() }).unwrap();
        let first = filter.filter(&walk[500..660]).unwrap();
        let shift = [first.corrected_com[20][0] - walk[520].com[0], first.corrected_com[20][1] - walk[520].com[1]];
        let moved: Vec<ReferenceSample> = walk[520..680]
            .iter()
            .map(|s| ReferenceSample { com: [s.com[0] + shift[0], s.com[1] + shift[1], s.com[2]], ..*s })
            .collect();
        let second = filter.filter(&moved).unwrap();
        (first, second, shift)
    };
    let (first, second, shift) = run(Continuation::Reinitialised);
    assert!(shift[0].abs().max(shift[1].abs()) > 1e-4, "no correction to carry ({shift:?})");
    for axis in 0..2 {
        assert!((second.corrected_com[0][axis] - first.corrected_com[20][axis]).abs() < 1e-12);
        assert!((second.corrected_com_vel[0][axis] - first.corrected_com_vel[20][axis]).abs() < 1e-12);
        assert!((second.corrected_com_acc[0][axis] - first.corrected_com_acc[20][axis]).abs() < 1e-12);
    }
    let (first, second, shift) = run(Continuation::Resume);
    let twice = second.corrected_com[0][0] - first.corrected_com[20][0];
    assert!((twice - shift[0]).abs() < 1e-12, "Resume applies the carried correction again");
}

/// The correction is a cart-table trajectory driven by a piecewise-constant jerk `u_k`:
/// `d_{k+1} = d_k + v_k T + a_k T^2/2 + u_k T^3/6`, `v_{k+1} = v_k + a_k T + u_k T^2/2`,
/// `u_k = (a_{k+1} - a_k) / T`, and it starts at zero on a fresh filter.
#[test]
fn correction_is_a_cart_table_trajectory() {
    let walk = straight_walk(&WalkParams::default()).unwrap();
    let mut filter = DynamicFilter::new(hrp2::model(), FilterSettings::default()).unwrap();
    let window = &walk[500..660];
    let out = filter.filter(window).unwrap();
    let t = filter.settings().period;
    let delta = |k: usize, axis: usize| {
        (
            out.corrected_com[k][axis] - window[k].com[axis],
            out.corrected_com_vel[k][axis] - window[k].com_vel[axis],
            out.corrected_com_acc[k][axis] - window[k].com_acc[axis],
        )
    };
    let mut largest = 0.0f64;
    for k in 0..window.len() - 1 {
        for axis in 0..2 {
            let ((d0, v0, a0), (d1, v1, a1)) = (delta(k, axis), delta(k + 1, axis));
            let u = (a1 - a0) / t;
            assert!((d1 - d0 - v0 * t - a0 * t * t / 2.0 - u * t.powi(3) / 6.0).abs() < 1e-12, "sample {k}");
            assert!((v1 - v0 - a0 * t - u * t * t / 2.0).abs() < 1e-10, "sample {k}");
            largest = largest.max(d1.abs());
        }
    }
    assert!(largest > 1e-4, "the correction is not trivially zero ({largest})");
    assert_eq!(delta(0, 0), (0.0, 0.0, 0.0), "a fresh filter starts from dc = 0");
    assert_eq!(out.joint_names.len(), 28);
}

#[test]
fn too_short_reference_is_an_error() {
    let walk = straight_walk(&WalkParams::default()).unwrap();
    let mut filter = DynamicFilter::new(hrp2::model(), FilterSettings::default()).unwrap();
    assert_eq!(filter.filter(&walk[..2]).unwrap_err(), FilterError::TooShort(2));
}

/// Kajita's preview controller tracks a ZMP step with zero steady-state error.
#[test]
fn preview_controller_tracks_a_zmp_step() {
    let pc = PreviewController::new(0.005, 0.814, 9.81, 320, 1.0, 1e-6).unwrap();
    let zref: Vec<f64> = (0..1000).map(|k| if k < 300 { 0.0 } else { 0.1 }).collect();
    let mut states = vec![PreviewState::default(); zref.len()];
    pc.track(&zref, PreviewState::default(), PreviewTail::HoldLast, &mut states);
    let x: Vec<[f64; 3]> = states.iter().map(|s| s.x).collect();
    let z = |s: &[f64; 3]| s[0] - 0.814 / 9.81 * s[2];
    assert!((x[999][0] - 0.1).abs() < 1e-4 && x[999][1].abs() < 1e-4);
    let worst = x.iter().zip(&zref).skip(400).map(|(s, r)| (z(s) - r).abs()).fold(0.0, f64::max);
    assert!(worst < 1e-3, "ZMP tracking error {worst}");
}

/// Finite differences against an analytic free-flyer trajectory: base translating and yawing,
/// joints oscillating. `v = (R^T p', (0, 0, yaw'))`, `a = (R^T p'' - w x v_lin, (0, 0, yaw''))`.
#[test]
fn finite_differences_match_analytic_derivatives() {
    use footfall::filter::differentiate;
    use nalgebra::{DVector, Vector3};
    let model = hrp2::model();
    let (nq, nv, t) = (model.nq(), model.nv(), 0.005);
    let yaw = |s: f64| (0.3 * (2.0 * s).sin(), 0.6 * (2.0 * s).cos(), -1.2 * (2.0 * s).sin());
    let pos = |s: f64| {
        (
            Vector3::new(0.1 * s.sin(), 0.05 * s * s, 0.6),
            Vector3::new(0.1 * s.cos(), 0.1 * s, 0.0),
            Vector3::new(-0.1 * s.sin(), 0.1, 0.0),
        )
    };
    let n = 160;
    let q: Vec<DVector<f64>> = (0..=n)
        .map(|k| {
            let s = k as f64 * t;
            let mut q = DVector::zeros(nq);
            let (p, _, _) = pos(s);
            let (y, _, _) = yaw(s);
            q.as_mut_slice()[..7].copy_from_slice(&[p.x, p.y, p.z, 0.0, 0.0, (y / 2.0).sin(), (y / 2.0).cos()]);
            for j in 0..model.n_joints() {
                q[7 + j] = 0.2 * (s + j as f64).sin();
            }
            q
        })
        .collect();
    let mut diffs = vec![DVector::zeros(nv); 2];
    let mut v = vec![DVector::zeros(nv); n];
    let mut a = vec![DVector::zeros(nv); n];
    // Samples 1..=n, with sample 0 as the known predecessor.
    differentiate(&q[1..], Some(&q[0]), t, &mut diffs, &mut v, &mut a);
    let (mut worst_v, mut worst_a) = (0.0f64, 0.0f64);
    for k in 0..n - 1 {
        let s = (k + 1) as f64 * t;
        let (_, pd, pdd) = pos(s);
        let (y, yd, ydd) = yaw(s);
        let rt = footfall::multibody::spatial::rot_z(y).transpose();
        let w = Vector3::new(0.0, 0.0, yd);
        let v_lin = rt * pd;
        let a_lin = rt * pdd - w.cross(&v_lin);
        let mut want_v = DVector::zeros(nv);
        let mut want_a = DVector::zeros(nv);
        for i in 0..3 {
            want_v[i] = v_lin[i];
            want_a[i] = a_lin[i];
        }
        want_v[5] = yd;
        want_a[5] = ydd;
        for j in 0..model.n_joints() {
            want_v[6 + j] = 0.2 * (s + j as f64).cos();
            want_a[6 + j] = -0.2 * (s + j as f64).sin();
        }
        worst_v = worst_v.max((&v[k] - want_v).amax());
        worst_a = worst_a.max((&a[k] - want_a).amax());
    }
    println!("finite differences: max error v {worst_v:.2e}, a {worst_a:.2e} (T = 5 ms)");
    assert!(worst_v < 3e-5 && worst_a < 3e-5, "v {worst_v}, a {worst_a}");
}

#[test]
fn other_models_need_an_initial_posture() {
    let urdf = r#"<robot name="r"><link name="base"/><link name="a"/>
        <joint name="j" type="revolute"><parent link="base"/><child link="a"/><axis xyz="0 0 1"/>
        <limit lower="-1" upper="1" effort="1" velocity="1"/></joint></robot>"#;
    let model = Model::from_urdf_str(urdf).unwrap();
    assert!(matches!(
        DynamicFilter::new(model, FilterSettings::default()),
        Err(FilterError::Nominal(footfall::multibody::hrp2::NominalPostureError::NotShippedModel(_)))
    ));
}
