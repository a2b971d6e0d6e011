//! The dynamic filter online (Sec. IV, Fig. 3): after every NMPC iteration the plan's own
//! reference over one step (`plan_reference`) goes through the dynamic filter, and the first NMPC
//! period of the corrected CoM `c~ = c + dc` is the robot's reference.
//!
//! With `filter.reinitialise_nmpc` the pattern generator plans its next iteration from the
//! corrected CoM position, keeping its own velocity and its planned CoP (the acceleration follows
//! from them), and the filter takes up the rest of the correction ([`Continuation::Reinitialised`]).
//! Taking the whole corrected state instead makes the NMPC see its CoP displaced by the very
//! multi-body error the filter compensated, and its velocity disturbed, and it plans the
//! correction away: on the walks of `tests/online_filter.rs` the error was cut by 7 % only (and
//! diverged with the correction restarted from zero); keeping its CoP also keeps the CoP inside
//! its support polygon from the first sample of every period.

use super::dynamic::{Continuation, DynamicFilter, FilterError, FilterOutput, FilterSettings, ReferenceSample};
use super::plan_reference::{sample_plan, PlanReferenceError};
use crate::multibody::Model;
use crate::settings::WpgSettings;
use crate::wpg::{InputError, OutputSample, Wpg};
use thiserror::Error;

#[derive(Debug, Error, PartialEq)]
pub enum OnlineFilterError {
    #[error("plan reference: {0}")]
    Plan(#[from] PlanReferenceError),
    #[error("dynamic filter: {0}")]
    Filter(#[from] FilterError),
    #[error("re-initialising the NMPC from the corrected state: {0}")]
    Reinitialise(#[from] InputError),
    #[error("the online filter runs once per NMPC sample: timing.replan_period must equal timing.sample_period")]
    ReplanPeriod,
}

/// The dynamic filter's settings for the pattern generator's `settings`: the control period,
/// the LIPM's height and gravity, a window and preview of one step, and the continuation the
/// `filter.reinitialise_nmpc` switch asks for; the rest (legs, IK, posture, weights) from `base`.
pub fn filter_settings(settings: &WpgSettings, base: FilterSettings) -> FilterSettings {
    let tm = &settings.timing;
    let window = tm.substeps() * tm.samples_per_step;
    FilterSettings {
        period: tm.control_period,
        com_height: settings.robot.com_height,
        gravity: settings.robot.gravity,
        preview_samples: window,
        horizon: window,
        continuation: if settings.filter.reinitialise_nmpc {
            Continuation::Reinitialised
        } else {
            Continuation::Resume
        },
        ..base
    }
}

/// The dynamic filter run on every NMPC iteration; buffers allocated once.
pub struct OnlineFilter {
    filter: DynamicFilter,
    plan: Vec<OutputSample>,
    reference: Vec<ReferenceSample>,
    output: FilterOutput,
    kept: usize,
    reinitialise: bool,
}

impl OnlineFilter {
    /// A filter on `model` for the pattern generator's `settings` (see [`filter_settings`]).
    pub fn new(model: Model, settings: &WpgSettings, base: FilterSettings) -> Result<Self, OnlineFilterError> {
        if settings.timing.replans_per_sample() != 1 {
            return Err(OnlineFilterError::ReplanPeriod);
        }
        let fs = filter_settings(settings, base);
        let window = fs.horizon;
        Ok(OnlineFilter {
            filter: DynamicFilter::new(model, fs)?,
            plan: vec![OutputSample::default(); window],
            reference: Vec::with_capacity(window),
            output: FilterOutput::default(),
            kept: settings.timing.substeps(),
            reinitialise: settings.filter.reinitialise_nmpc,
        })
    }

    /// Filters the plan of the iteration `wpg` has just run into [`output`](Self::output); with
    /// re-initialisation, sets `wpg`'s CoM state to the corrected state at the end of the period.
    pub fn update(&mut self, wpg: &mut Wpg) -> Result<(), OnlineFilterError> {
        sample_plan(wpg, &mut self.plan)?;
        self.reference.clear();
        self.reference.extend(self.plan.iter().map(ReferenceSample::from));
        self.filter.filter_into(&self.reference, &mut self.output)?;
        if self.reinitialise {
            // At the end of the period: the corrected CoM position, the NMPC's own velocity, and
            // the acceleration that keeps the NMPC's CoP where it planned it.
            let k = self.kept - 1;
            let (c, z) = (self.output.corrected_com[k], self.reference[k].zmp);
            let hg = wpg.formulation().problem().preview.h_over_g;
            let (x, y) = wpg.com_state();
            wpg.set_com_state([c[0], x[1], (c[0] - z[0]) / hg], [c[1], y[1], (c[1] - z[1]) / hg])?;
        }
        Ok(())
    }

    /// Forgets the previous windows (a new stance: the next window starts the correction from 0).
    pub fn reset(&mut self) {
        self.filter.reset();
    }

    /// The filter's output over the last window; its first [`kept`](Self::kept) samples are the
    /// robot's reference.
    pub fn output(&self) -> &FilterOutput {
        &self.output
    }

    /// The plan reference of the last update.
    pub fn reference(&self) -> &[ReferenceSample] {
        &self.reference
    }

    /// Samples of each window the robot executes: one NMPC period.
    pub fn kept(&self) -> usize {
        self.kept
    }

    pub fn filter(&self) -> &DynamicFilter {
        &self.filter
    }
}
