//! Offset-free velocity tracking (`gains.velocity_integral`): it removes the side-stepping deficit
//! of the paper's cost, its bias stays bounded and resets with the command, and it does not wind
//! up while an obstacle blocks the walk.

use crate::common;

use common::*;
use footfall::experiments::run;

/// Mean robot-frame lateral speed over whole gait cycles of the first command of `sideways`.
fn sideways_speed(velocity_integral: f64) -> f64 {
    let mut s = settings();
    s.gains.velocity_integral = velocity_integral;
    let rec = run(&s, &scenario("sideways"), |_, _| {}).unwrap();
    mean_velocity(&rec, 3.2, 3.2 + 1.6 * 4.0)[1]
}

#[test]
fn the_integral_removes_the_side_stepping_deficit() {
    let (paper, integral) = (sideways_speed(0.0), sideways_speed(settings().gains.velocity_integral));
    println!("side-stepping on 0.1 m/s: {paper:.4} without the integral, {integral:.4} with it");
    assert!(paper < 0.095, "the paper's cost no longer leaves a deficit ({paper:.4}): is the test still needed?");
    assert!((integral - 0.1).abs() <= 0.005, "with the integral {integral:.4} m/s on 0.1");
}

#[test]
fn the_bias_is_bounded_resets_with_the_command_and_does_not_wind_up_when_blocked() {
    let s = settings();
    let (ki, period) = (s.gains.velocity_integral, s.timing.sample_period);
    for name in ["experiment_a", "long_sequence", "start_walk_stop"] {
        let sc = scenario(name);
        let mut last_command = [f64::NAN; 3];
        let mut biases = Vec::new();
        let rec = run(&s, &sc, |w, it| {
            let b = w.velocity_bias();
            let (cmd, t) = (it.command, it.report.t);
            let speed = cmd[0].hypot(cmd[1]);
            let bound = 0.2 * speed + 0.01;
            assert!(b[0].hypot(b[1]) <= bound + 1e-12, "{name} t = {t:.1}: bias {b:?} beyond {bound}");
            if cmd != last_command {
                // Reset, then at most one integration step on an error within twice the band.
                let one_step = ki * period * 2.0 * (0.12 * speed + 0.005);
                assert!(b[0].hypot(b[1]) <= one_step + 1e-12, "{name} t = {t:.1}: the bias {b:?} outlived its command");
            }
            last_command = cmd;
            biases.push((t, b));
        })
        .unwrap();
        let worst = biases.iter().map(|(_, b)| b[0].hypot(b[1])).fold(0.0, f64::max);
        println!("{name}: largest bias {worst:.4} m/s");
        if name == "experiment_a" {
            // In front of the obstacle the walk is blocked (slow) for seconds: nothing to integrate.
            let (t0, t1) = (6.0, 14.0);
            let speed = mean_velocity(&rec, t0, t1);
            assert!(speed[0].hypot(speed[1]) < 0.1, "not blocked between {t0} and {t1} s: {speed:?}");
            let at = |t: f64| biases.iter().find(|(ti, _)| *ti >= t).expect("iteration").1;
            let (b0, b1) = (at(t0), at(t1));
            let growth = (b1[0] - b0[0]).hypot(b1[1] - b0[1]);
            println!("{name}: bias {b0:?} at {t0} s, {b1:?} at {t1} s");
            assert!(growth <= 1e-3, "{name}: the bias wound up by {growth:.4} m/s while blocked");
        }
    }
}
