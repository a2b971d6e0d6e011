//! The dynamic filter on a walking reference: one pass cuts the RMS multi-body ZMP error
//! `|z_ref - z_mb|` at least in half, on every one-step window along the walk.

use footfall::filter::{DynamicFilter, FilterError, FilterSettings, PreviewController, PreviewState, PreviewTail};
use footfall::multibody::hrp2;
use footfall::multibody::walk::{straight_walk, WalkParams};

/// Windows of one step (160 samples) every 100 ms (the NMPC's period), as the pattern generator
/// would feed them, over the whole four-step walk.
#[test]
fn filter_halves_zmp_error_along_the_walk() {
    let walk = straight_walk(&WalkParams::default()).unwrap();
    let mut filter = DynamicFilter::new(hrp2::model(), FilterSettings::default()).unwrap();
    let horizon = filter.settings().horizon;
    let (mut sum_before, mut sum_after, mut count) = (0.0, 0.0, 0usize);
    let (mut max_before, mut max_after) = (0.0f64, 0.0f64);
    let mut worst_ratio = 0.0f64;
    let mut start = 0;
    while start + horizon <= walk.len() {
        let out = filter.filter(&walk[start..start + horizon]).unwrap();
        assert!(out.ik_failures.is_empty(), "window at {start}: {:?}", out.ik_failures);
        assert_eq!(out.q.len(), horizon);
        let (b, a) = (out.error_before, out.error_after);
        if b.rms > 1e-3 {
            worst_ratio = worst_ratio.max(a.rms / b.rms);
            println!(
                "t = {:.2} s: RMS {:.2} -> {:.2} mm, max {:.2} -> {:.2} mm",
                walk[start].t,
                1e3 * b.rms,
                1e3 * a.rms,
                1e3 * b.max,
                1e3 * a.max
            );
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
        "all windows: RMS {:.2} -> {:.2} mm (ratio {:.3}), max {:.2} -> {:.2} mm; worst window ratio {:.3}",
        1e3 * rb,
        1e3 * ra,
        ra / rb,
        1e3 * max_before,
        1e3 * max_after,
        worst_ratio
    );
    assert!(rb > 1e-3, "the walk has a multi-body ZMP error to correct ({rb})");
    assert!(ra <= 0.5 * rb, "RMS {ra} not at most half of {rb}");
    assert!(worst_ratio <= 0.5, "a window kept {worst_ratio} of its RMS error");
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
