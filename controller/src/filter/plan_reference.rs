//! The plan's own reference (Sec. IV): the NMPC plan `U` of the iteration just solved, sampled at
//! the control period from the start of that iteration, as the pattern generator would output it
//! if it kept the plan: the CoM integrated exactly from the planned jerks, the LIPM's CoP, the
//! feet with their swing trajectories to the previewed steps. Its first NMPC period is the
//! pattern generator's own output (less any push); the rest is the prediction the dynamic filter
//! previews over one step.

use super::dynamic::ReferenceSample;
use crate::wpg::output::sample_period;
use crate::wpg::{Mode, OutputSample, Wpg};
use thiserror::Error;

#[derive(Debug, Error, Clone, PartialEq)]
pub enum PlanReferenceError {
    #[error(
        "{samples} samples asked; the plan gives a whole number of NMPC periods of {substeps} samples, at most {max}"
    )]
    Length { samples: usize, substeps: usize, max: usize },
    #[error("the plan gives a non-finite reference at t = {t:.3} s")]
    NonFinite { t: f64 },
}

/// Samples the plan of the iteration `wpg` ran last into `out` (a whole number of NMPC periods,
/// at most the horizon), following the support schedule of that iteration's QP: its remaining
/// double-support samples, then the current support until step 0 lands on its planned pose, then
/// step 0 with the other foot swinging to step 1, and so on.
pub fn sample_plan(wpg: &Wpg, out: &mut [OutputSample]) -> Result<(), PlanReferenceError> {
    let settings = wpg.settings();
    let tm = &settings.timing;
    let sub = tm.substeps();
    let max = tm.horizon * sub;
    if out.is_empty() || !out.len().is_multiple_of(sub) || out.len() > max {
        return Err(PlanReferenceError::Length { samples: out.len(), substeps: sub, max });
    }
    let (layout, u) = (wpg.layout(), wpg.plan());
    let hg = wpg.formulation().problem().preview.h_over_g;
    let mut gait = *wpg.plan_start();
    let mut step_time = gait.step_time(tm);
    let mut landed = 0;
    for (i, period) in out.chunks_exact_mut(sub).enumerate() {
        let jerk = [u[layout.jerk_x(i)], u[layout.jerk_y(i)]];
        let target = layout.step(u, landed.min(layout.nf - 1));
        let end = sample_period(&gait, step_time, settings, hg, jerk, target, &[], period);
        gait.t += tm.sample_period;
        gait.com = end.com;
        gait.swing = end.swing;
        // The schedule advances as in the pattern generator: starting, then steps.
        if matches!(gait.mode, Mode::Standing | Mode::Stopping | Mode::Fallen) {
            continue;
        }
        if gait.tick() {
            gait.land(target, tm);
            landed += 1;
        }
        // Past the last previewed step the plan keeps both feet down.
        step_time = if landed < layout.nf { gait.step_time(tm) } else { None };
    }
    match out.iter().find(|o| !o.is_finite()) {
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
