//! The plan's own reference (Sec. IV): the NMPC plan `U` of the iteration just solved, sampled at
//! the control period from the start of that iteration, as the pattern generator would output it
//! if it kept the plan: the CoM integrated exactly from the planned jerks, the LIPM's CoP, the
//! feet with their swing trajectories to the previewed steps. Its first NMPC period is the
//! pattern generator's own output (less any push); the rest is the prediction the dynamic filter
//! previews over one step.

use crate::filter::ReferenceSample;
use crate::period::side_index;
use crate::wpg::{OutputSample, Wpg};
use thiserror::Error;

#[derive(Debug, Error, Clone, PartialEq)]
pub enum PlanReferenceError {
    #[error("{samples} samples asked; the plan gives a whole number of NMPC periods of {substeps} samples, at most {max}")]
    Length { samples: usize, substeps: usize, max: usize },
    #[error("the plan gives a non-finite reference at t = {t:.3} s")]
    NonFinite { t: f64 },
}

/// Samples the plan of the iteration `wpg` ran last into `out` (a whole number of NMPC periods,
/// at most the horizon), following the support schedule of that iteration's QP: its remaining
/// double-support samples, then the current support until step 0 lands on its planned pose, then
/// step 0 with the other foot swinging to step 1, and so on.
pub fn sample_plan(wpg: &Wpg, out: &mut [OutputSample]) -> Result<(), PlanReferenceError> {
    let settings = &wpg.settings;
    let tm = &settings.timing;
    let sub = tm.substeps();
    let max = tm.horizon * sub;
    if out.is_empty() || !out.len().is_multiple_of(sub) || out.len() > max {
        return Err(PlanReferenceError::Length { samples: out.len(), substeps: sub, max });
    }
    let (layout, u) = (wpg.layout(), wpg.plan());
    let hg = wpg.formulation().preview.h_over_g;
    let schedule = &wpg.last_data().schedule;
    let (mut double, mut remaining) = (schedule.double_support, schedule.remaining);
    let mut landed = 0;
    let mut start = *wpg.last_period();
    for (i, period) in out.chunks_exact_mut(sub).enumerate() {
        let jerk = [u[layout.jerk_x(i)], u[layout.jerk_y(i)]];
        let target = layout.step(u, landed.min(layout.nf - 1));
        let end = start.sample(settings, hg, jerk, target, &[], period);
        start.t += tm.sample_period;
        start.com = end.com;
        start.swing = end.swing;
        // The schedule advances as in `Wpg::step`: starting, then steps of `samples_per_step`.
        if double >= tm.horizon {
            continue;
        }
        if double > 0 {
            double -= 1;
        } else {
            remaining -= 1;
            if remaining == 0 {
                let side = start.support.other();
                start.feet[side_index(side)] = target;
                start.support = side;
                remaining = tm.samples_per_step;
                landed += 1;
            }
        }
        // Past the last previewed step the plan keeps both feet down.
        let walking = double == 0 && landed < layout.nf;
        start.step_time = walking.then(|| (tm.samples_per_step - remaining) as f64 * tm.sample_period);
    }
    match out.iter().find(|o| !o.com.iter().chain(&o.com_vel).chain(&o.com_acc).chain(&o.cop).chain(&o.left).chain(&o.right).all(|v| v.is_finite())) {
        Some(o) => Err(PlanReferenceError::NonFinite { t: o.t }),
        None => Ok(()),
    }
}

impl From<&OutputSample> for ReferenceSample {
    fn from(o: &OutputSample) -> Self {
        ReferenceSample {
            t: o.t,
            com: o.com,
            com_vel: [o.com_vel[0], o.com_vel[1], 0.0],
            com_acc: [o.com_acc[0], o.com_acc[1], 0.0],
            zmp: o.cop,
            left_foot: o.left,
            right_foot: o.right,
        }
    }
}
