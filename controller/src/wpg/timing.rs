//! Step timing as a decision and the late landing adjustment (`docs/formulation.md`, "Step
//! timing"): the candidate timings of an iteration and the bounds on the swing foot's landing.

use super::swing::landing_interval;
use super::Wpg;
use crate::qp::QpStatus;
use crate::settings::{StepTimingSettings, TimingDecision, TimingSettings};

/// A step timing decision's stage left for the next iteration.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum PendingTiming {
    /// The touchdowns again, with the shortest next step: none solved with the next as planned.
    TouchdownShortestNext,
    /// The next step's duration, for the touchdown just chosen.
    NextStep,
}

impl Wpg {
    /// No obstacle's keep-out circle within `step_timing.obstacle_clearance` of the support foot.
    pub(super) fn clear_of_obstacles(&self) -> bool {
        let s = self.settings();
        let f = self.gait.support_pose();
        let keep_out = s.obstacles.security_margin + s.step_timing.obstacle_clearance;
        self.obstacles.iter().all(|o| (f.x - o.x).hypot(f.y - o.y) > o.radius + keep_out)
    }

    /// Whether this sample boundary decides the step timing (`step_timing.decide`).
    pub(super) fn timing_decision_due(&self) -> bool {
        let s = self.settings();
        match s.step_timing.decide {
            TimingDecision::Always => true,
            TimingDecision::WhenDisturbed => {
                let nominal = s.timing.samples_per_step;
                self.recently_disturbed() || self.gait.step_samples != nominal || self.gait.next_step_samples != nominal
            }
        }
    }

    /// The step timing decision's stages of this iteration: one when the NMPC re-plans within a
    /// sample (at most four candidates in a 5 ms iteration), all of them when it re-plans once per
    /// sample (one stage per iteration would put the next one 0.1 s later).
    /// Returns false when the iteration's QP is known to be infeasible: no candidate solved, and
    /// the planned timing's QP (the one the iteration falls back to) was found infeasible.
    pub(super) fn choose_step_timing(&mut self) -> bool {
        self.counters.timing_decisions += 1;
        let planned = (self.gait.remaining, self.gait.next_step_samples);
        let (mut solved, mut planned_infeasible) = self.timing_stage();
        while self.pending_timing.is_some() && self.settings().timing.replans_per_sample() == 1 {
            let (s, p) = self.timing_stage();
            solved |= s;
            planned_infeasible |= p;
        }
        if (self.gait.remaining, self.gait.next_step_samples) != planned {
            self.counters.timing_changes += 1;
        }
        solved || !planned_infeasible
    }

    /// One stage of the step timing decision (`docs/formulation.md`, "Step timing"): first the
    /// current step's touchdown (up to `step_timing.max_advance` samples earlier, as planned, one
    /// later) with the next step as planned (if none solves, at the next iteration again with the
    /// shortest next step); then, at the iteration after a touchdown was chosen, the next step's
    /// duration (as planned, nominal, the shortest, half-way), all within the step duration
    /// bounds. Each candidate's QP is solved from the same guess; the lowest cost plus
    /// `deviation_weight` times the squared changes of the two durations wins, and one that solves
    /// wins over one that does not. The winner is then solved again as the iteration's QP (with
    /// the recovery if need be). Returns whether a candidate solved, and whether the planned
    /// timing's QP was found infeasible.
    fn timing_stage(&mut self) -> (bool, bool) {
        let (st, tm) = {
            let s = &self.formulation.problem().settings;
            (s.step_timing, s.timing)
        };
        let stage = self.pending_timing.take();
        let (remaining, steps, next) = (self.gait.remaining, self.gait.step_samples, self.gait.next_step_samples);
        self.u0_saved.copy_from(&self.u0);
        let mut best: Option<(i64, usize, f64)> = None;
        let mut planned_infeasible = false;
        self.best_timing_active.clear();
        let mut consider = |w: &mut Self, d: i64, n: usize| match w.timing_candidate(
            &st,
            &tm,
            remaining as i64 + d,
            steps as i64 + d,
            n,
        ) {
            Ok(cost) if best.is_none_or(|(_, _, c)| cost < c) => {
                best = Some((d, n, cost));
                w.best_timing_active.clear();
                if let Some((ids, dims)) = w.timing_solver.active_set() {
                    w.best_timing_active.extend_from_slice(ids);
                    w.best_timing_dims = dims;
                }
            }
            Err(Some(QpStatus::Infeasible)) if d == 0 && n == next => planned_infeasible = true,
            _ => {}
        };
        match stage {
            None | Some(PendingTiming::TouchdownShortestNext) => {
                let n = if stage.is_none() { next } else { st.min_step_samples };
                for d in -(st.max_advance as i64)..=1 {
                    consider(self, d, n);
                }
                self.pending_timing = if best.is_some() {
                    Some(PendingTiming::NextStep)
                } else if stage.is_none() && next != st.min_step_samples {
                    Some(PendingTiming::TouchdownShortestNext)
                } else {
                    None
                };
            }
            Some(PendingTiming::NextStep) => {
                let half = (st.min_step_samples + tm.samples_per_step) / 2;
                let ns = [next, tm.samples_per_step, st.min_step_samples, half];
                for (k, &n) in ns.iter().enumerate() {
                    if !ns[..k].contains(&n) {
                        consider(self, 0, n);
                    }
                }
            }
        }
        let (d, n) = best.map_or((0, next), |(d, n, _)| (d, n));
        self.gait.remaining = (remaining as i64 + d) as usize;
        self.gait.step_samples = (steps as i64 + d) as usize;
        self.gait.next_step_samples = n;
        self.u0.copy_from(&self.u0_saved);
        // The iteration's QP is the winner's: its primary solve starts from the winner's active set.
        if !self.best_timing_active.is_empty() {
            self.primary.seed_active_set(&self.best_timing_active, self.best_timing_dims, self.best_timing_dims);
        }
        (best.is_some(), planned_infeasible)
    }

    /// The cost of one timing candidate (touchdown in `r` samples, the current step `total`
    /// samples long, the next `next`); else the solver's status if its QP did not solve, or
    /// `None` if the candidate is out of bounds or its landing out of the swing's reach.
    fn timing_candidate(
        &mut self,
        st: &StepTimingSettings,
        tm: &TimingSettings,
        r: i64,
        total: i64,
        next: usize,
    ) -> Result<f64, Option<QpStatus>> {
        let (lo, hi) = (st.min_step_samples as i64, st.max_step_samples as i64);
        if r < 1 || total < lo || total > hi {
            return Err(None);
        }
        self.gait.remaining = r as usize;
        self.gait.step_samples = total as usize;
        self.gait.next_step_samples = next;
        self.u0.copy_from(&self.u0_saved);
        self.prepare();
        self.formulation.build_qp(&self.data, &self.u0, &mut self.qp);
        if !self.bound_landing() {
            return Err(None);
        }
        self.timing_candidates += 1;
        // From the active set of the last QP that solved, whatever the candidate before it did.
        if let Some((ids, from)) = self.primary.active_set() {
            self.timing_solver.seed_active_set(ids, from, (self.qp.n(), self.qp.m()));
        }
        let status = self.timing_solver.solve(&self.qp, &mut self.solution);
        if status != QpStatus::Solved {
            return Err(Some(status));
        }
        if !self.solution.x.iter().all(|v| v.is_finite()) {
            return Err(None);
        }
        self.u_trial.copy_from(&self.u0);
        self.u_trial += &self.solution.x;
        let nominal = tm.samples_per_step as i64;
        let change = |k: i64| (k - nominal) as f64 * tm.sample_period;
        let deviation = change(total).powi(2) + change(next as i64).powi(2);
        Ok(self.formulation.cost_value(&self.data, &self.u_trial) + st.deviation_weight * deviation)
    }

    /// Late landing adjustment: while the swing foot can still be redirected (step 0 not pinned),
    /// its landing is bounded, per axis, to what a quintic from the foot's current state can reach
    /// by touchdown within `swing.max_speed` and `swing.max_acceleration`. False when the foot's
    /// current motion alone breaks them by then (a touchdown too early for it): the landing then
    /// keeps the previous plan's.
    pub(super) fn bound_landing(&mut self) -> bool {
        let s = &self.formulation.problem().settings;
        let Some(phase) = self.gait.step_time(&s.timing) else { return true };
        if self.data.pin_first_step {
            return true;
        }
        let ds = s.timing.sample_period;
        let (start, left) = if phase.elapsed < ds {
            let f = self.gait.other_pose();
            ([[f.x, 0.0, 0.0], [f.y, 0.0, 0.0]], phase.duration - ds)
        } else {
            ([self.gait.swing[0], self.gait.swing[1]], phase.duration - phase.elapsed)
        };
        let l = self.layout;
        let mut reachable = true;
        for (axis, k) in [l.step_x(0), l.step_y(0)].into_iter().enumerate() {
            let [p, v, a] = start[axis];
            let (lo, hi) = match landing_interval(p, v, a, left, s.swing.max_speed, s.swing.max_acceleration) {
                Some((lo, hi)) => (lo - self.u0[k], hi - self.u0[k]),
                None => {
                    reachable = false;
                    (0.0, 0.0)
                }
            };
            self.qp.xlb[k] = lo;
            self.qp.xub[k] = hi;
        }
        reachable
    }
}
