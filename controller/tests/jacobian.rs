//! The analytic constraint Jacobian of the Gauss-Newton QP (eq. 22) against central finite
//! differences of the nonlinear constraints, at random points and schedules (shortened next steps
//! and shortened first intervals of the preview included).

use crate::common;

use common::Rng;
use footfall::geometry::{Pose2, Side};
use footfall::nmpc::schedule::{Schedule, Support};
use footfall::nmpc::{Formulation, IterationData};
use footfall::obstacles::Obstacle;
use nalgebra::DVector;

fn random_case(f: &Formulation, rng: &mut Rng, k: usize) -> (IterationData, DVector<f64>) {
    let s = &f.problem().settings;
    let n = s.timing.horizon;
    let sps = s.timing.samples_per_step;
    let double_support = [0, 0, 0, 2, n][k % 5];
    let remaining = 1 + (k / 5) % sps;
    let start = match k % 3 {
        0 => Support::Current,
        1 => Support::Previous,
        _ => Support::Double,
    };
    let schedule = Schedule {
        horizon: n,
        samples_per_step: sps,
        previewed_steps: f.problem().layout.nf,
        double_support,
        remaining,
        // A next step shortened by step timing adaptation, one time in four.
        first_step: if k % 4 == 1 { s.step_timing.min_step_samples } else { sps },
        start,
    };
    let yaw = rng.uniform(-3.0, 3.0);
    let support = Pose2::new(rng.uniform(-1.0, 1.0), rng.uniform(-1.0, 1.0), yaw);
    let side = if k.is_multiple_of(2) { Side::Left } else { Side::Right };
    let o = support.to_world([rng.uniform(-0.1, 0.1), -side.sign() * 0.2]);
    let other = Pose2::new(o[0], o[1], yaw + rng.uniform(-0.1, 0.1));
    let data = IterationData {
        schedule,
        com_x: [support.x + rng.uniform(-0.1, 0.1), rng.uniform(-0.3, 0.3), rng.uniform(-1.0, 1.0)],
        com_y: [support.y + rng.uniform(-0.1, 0.1), rng.uniform(-0.3, 0.3), rng.uniform(-1.0, 1.0)],
        support,
        support_side: side,
        other,
        velocity_ref: vec![[0.1, 0.0]; n],
        command: [0.1, 0.0, 0.1],
        past_com: vec![[support.x, support.y]; s.velocity_window()],
        obstacles: (0..3)
            .map(|_| Obstacle {
                x: support.x + rng.uniform(-2.0, 2.0),
                y: support.y + rng.uniform(-2.0, 2.0),
                radius: rng.uniform(0.05, 0.3),
            })
            .collect(),
        pin_first_step: k.is_multiple_of(7),
        // Re-planning within a sample: the preview's first interval shortened.
        phase: (k * 7) % s.timing.replans_per_sample(),
    };
    let l = f.problem().layout;
    let mut u = DVector::zeros(l.variables());
    for i in 0..l.variables() {
        u[i] = rng.uniform(-2.0, 2.0);
    }
    for j in 0..l.nf {
        let p = support.to_world([rng.uniform(-0.3, 0.3) * (j + 1) as f64, side.sign() * rng.uniform(-0.4, 0.4)]);
        l.set_step(&mut u, j, Pose2::new(p[0], p[1], yaw + rng.uniform(-0.3, 0.3)));
    }
    (data, u)
}

#[test]
fn analytic_jacobian_matches_finite_differences() {
    let mut s = common::settings();
    s.timing.replan_period = s.timing.control_period;
    let mut f = Formulation::new(&s);
    let mut rng = Rng(0x9E3779B97F4A7C15);
    let h = 1e-6;
    let mut worst: f64 = 0.0;
    let mut checked_nonlinear = 0;
    for k in 0..60 {
        let (data, u) = random_case(&f, &mut rng, k);
        let (_, _, _, jac) = f.constraints(&data, &u);
        for c in 0..u.len() {
            let mut up = u.clone();
            up[c] += h;
            let mut dn = u.clone();
            dn[c] -= h;
            let (gp, _, _, _) = f.constraints(&data, &up);
            let (gm, _, _, _) = f.constraints(&data, &dn);
            for r in 0..gp.len() {
                let fd = (gp[r] - gm[r]) / (2.0 * h);
                let err = (fd - jac[(r, c)]).abs() / (1.0 + fd.abs());
                assert!(
                    err < 1e-6,
                    "case {k}, row {r}, column {c}: analytic {} vs finite difference {fd}",
                    jac[(r, c)]
                );
                worst = worst.max(err);
                if c >= 2 * f.problem().layout.n + 2 * f.problem().layout.nf && jac[(r, c)].abs() > 1e-9 {
                    checked_nonlinear += 1;
                }
            }
        }
    }
    assert!(checked_nonlinear > 1000, "too few yaw derivatives exercised ({checked_nonlinear})");
    println!("worst relative error {worst:.2e}, yaw entries checked {checked_nonlinear}");
}

#[test]
fn cop_rows_depend_on_the_state_through_the_yaw() {
    // The derivative of a previewed step's CoP row with respect to its yaw includes the part of the
    // CoP that comes from the current state (`docs/formulation.md`, section 6): changing only the state changes it.
    let mut f = Formulation::new(&common::settings());
    let mut rng = Rng(7);
    let (mut data, u) = random_case(&f, &mut rng, 1);
    data.schedule.double_support = 0;
    data.schedule.remaining = 2;
    let (_, _, _, j1) = f.constraints(&data, &u);
    data.com_x[1] += 0.3;
    let (_, _, _, j2) = f.constraints(&data, &u);
    let yaw0 = f.problem().layout.step_yaw(0);
    let row = f.problem().rows.cop + 4 * (3 * 5 + 2);
    assert!((j1[(row, yaw0)] - j2[(row, yaw0)]).abs() > 1e-6, "yaw derivative ignores the state");
    let rows_differ =
        (0..4).any(|e| (j1[(row + e, yaw0)] - j1[(f.problem().rows.cop + 4 * (3 * 9 + 2) + e, yaw0)]).abs() > 1e-9);
    assert!(rows_differ, "every CoP row has the same yaw derivative");
}
