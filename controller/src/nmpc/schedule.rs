//! The support schedule over the preview (eq. 4): which foot carries the CoP at each sample.
//!
//! Convention (`docs/formulation.md`, "Support schedule"): sample `i` is at `t = (i + 1) T`. The first `double_support`
//! samples are in double support (starting, stopping, standing), the next `remaining` samples on
//! the current support foot; previewed step `j` then covers `samples_per_step` samples. The
//! selection vector `v` of eq. 4 is the set of `Current` samples, column `j` of `V` the `Step(j)` ones.

/// The foot (or feet) whose polygon holds the CoP at a point of the preview.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Support {
    /// The current support foot (fixed).
    Current,
    /// The foot that was the support until the current instant (fixed): only at the start of the
    /// first period right after a touchdown.
    Previous,
    /// Both current feet (fixed): the double-support region.
    Double,
    /// Previewed step `j` (a decision variable).
    Step(usize),
}

#[derive(Debug, Clone, PartialEq)]
pub struct Schedule {
    pub horizon: usize,
    pub samples_per_step: usize,
    pub previewed_steps: usize,
    pub double_support: usize,
    pub remaining: usize,
    /// Samples of previewed step 0 (`samples_per_step` unless step timing adaptation shortened
    /// the next step); the later steps have `samples_per_step`.
    pub first_step: usize,
    /// Support at the current instant (the start of period 0).
    pub start: Support,
}

impl Schedule {
    /// Support of sample `i` (`0..horizon`).
    pub fn sample(&self, i: usize) -> Support {
        if i < self.double_support {
            Support::Double
        } else if i < self.double_support + self.remaining {
            Support::Current
        } else {
            let k = i - self.double_support - self.remaining;
            let j = if k < self.first_step { 0 } else { 1 + (k - self.first_step) / self.samples_per_step };
            Support::Step(j.min(self.previewed_steps - 1))
        }
    }

    /// Support at the start of period `i`.
    pub fn period_start(&self, i: usize) -> Support {
        if i == 0 {
            self.start
        } else {
            self.sample(i - 1)
        }
    }

    /// `n_j`: samples of step `j` inside the window.
    pub fn samples_in_step(&self, j: usize) -> usize {
        (0..self.horizon).filter(|&i| self.sample(i) == Support::Step(j)).count()
    }

    /// True when no step is previewed (standing or stopping: every sample in double support).
    pub fn all_double(&self) -> bool {
        self.double_support >= self.horizon
    }

    /// Key of the cost Hessian: two schedules with the same key give the same Hessian.
    pub fn hessian_key(&self) -> u64 {
        let ds = self.double_support.min(self.horizon) as u64;
        let rem = if self.all_double() { 0 } else { self.remaining as u64 };
        1 + ds * 1000 + rem + 1_000_000 * self.first_step as u64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn walking_schedule_follows_the_convention() {
        let s = Schedule {
            horizon: 16,
            samples_per_step: 8,
            previewed_steps: 2,
            double_support: 0,
            remaining: 3,
            first_step: 8,
            start: Support::Current,
        };
        assert_eq!(s.sample(0), Support::Current);
        assert_eq!(s.sample(2), Support::Current);
        assert_eq!(s.sample(3), Support::Step(0));
        assert_eq!(s.sample(10), Support::Step(0));
        assert_eq!(s.sample(11), Support::Step(1));
        assert_eq!(s.samples_in_step(0), 8);
        assert_eq!(s.samples_in_step(1), 5);
        let full = Schedule { remaining: 8, ..s.clone() };
        assert_eq!(full.samples_in_step(1), 0);
        let start = Schedule { double_support: 2, remaining: 8, ..s };
        assert_eq!(start.sample(1), Support::Double);
        assert_eq!(start.sample(2), Support::Current);
        assert_eq!(start.sample(10), Support::Step(0));
        assert_eq!(start.period_start(2), Support::Double);
        let short = Schedule { first_step: 5, ..full };
        assert_eq!(short.sample(12), Support::Step(0));
        assert_eq!(short.sample(13), Support::Step(1));
        assert_eq!(short.samples_in_step(0), 5);
        assert_eq!(short.samples_in_step(1), 3);
    }
}
