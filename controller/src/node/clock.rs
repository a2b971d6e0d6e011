//! When to run the next NMPC iteration: on the wall clock, or one iteration per received `clock`
//! message (lockstep). The publisher thread paces the samples (`publish::Outbox::send_at`).

use super::inputs::{Inputs, LockstepEvent};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError};
use std::time::{Duration, Instant};

/// Longest uninterrupted sleep, so that a stop request is seen promptly.
const POLL: Duration = Duration::from_millis(20);

pub enum Pacer {
    /// Iteration `k` is due at `start + k * period`.
    RealTime { start: Instant, period: Duration, k: u64, resyncs: u64 },
    /// Iterations run when a clock tick arrives; samples are published at once. The inputs
    /// received before the tick are stored on the way.
    Lockstep { events: Receiver<LockstepEvent> },
}

impl Pacer {
    pub fn real_time(period: Duration) -> Self {
        Pacer::RealTime { start: Instant::now(), period, k: 0, resyncs: 0 }
    }

    pub fn lockstep(events: Receiver<LockstepEvent>) -> Self {
        Pacer::Lockstep { events }
    }

    /// Times the schedule was reset because an iteration started more than a period late.
    pub fn resyncs(&self) -> u64 {
        match self {
            Pacer::RealTime { resyncs, .. } => *resyncs,
            Pacer::Lockstep { .. } => 0,
        }
    }

    /// Waits until the next iteration is due and returns the instant it was due, or `None` if
    /// `stop` was raised first (or the tick source is gone). In lockstep the inputs queued before
    /// the tick go into their slots of `inputs`.
    pub fn next_iteration(&mut self, stop: &AtomicBool, inputs: &Inputs) -> Option<Instant> {
        match self {
            Pacer::RealTime { start, period, k, resyncs } => {
                let mut due = *start + *period * (*k as u32);
                let now = Instant::now();
                if now > due + *period {
                    *start = now;
                    *k = 0;
                    *resyncs += 1;
                    due = now;
                }
                if !sleep_until(due, stop) {
                    return None;
                }
                // A sample the publisher thread holds may be due at this very instant (an output
                // delay of a whole number of periods): its timer and ours expire together, and the
                // iteration would otherwise keep the core for its whole computation first (3 ms
                // late at the median, `tests/system/test_filter_pacing.py`).
                std::thread::yield_now();
                *k += 1;
                Some(due)
            }
            Pacer::Lockstep { events } => loop {
                if stop.load(Ordering::Relaxed) {
                    return None;
                }
                match events.recv_timeout(POLL) {
                    Ok(LockstepEvent::Input(r)) => inputs.store(r),
                    Ok(LockstepEvent::Tick) => return Some(Instant::now()),
                    Err(RecvTimeoutError::Timeout) => {}
                    Err(RecvTimeoutError::Disconnected) => return None,
                }
            },
        }
    }
}

/// Sleeps until `at` in slices of at most [`POLL`]; false if `stop` was raised.
fn sleep_until(at: Instant, stop: &AtomicBool) -> bool {
    loop {
        if stop.load(Ordering::Relaxed) {
            return false;
        }
        let now = Instant::now();
        if now >= at {
            return true;
        }
        std::thread::sleep((at - now).min(POLL));
    }
}

#[cfg(test)]
mod tests {
    use super::super::pursuit::Limits;
    use super::*;

    fn inputs() -> Inputs {
        Inputs::new(Limits { vx: 0.4, vy: 0.25, wz: 0.4 }, None)
    }

    #[test]
    fn real_time_keeps_the_period_and_resyncs_when_late() {
        let (stop, inputs) = (AtomicBool::new(false), inputs());
        let mut p = Pacer::real_time(Duration::from_millis(10));
        let first = p.next_iteration(&stop, &inputs).unwrap();
        let second = p.next_iteration(&stop, &inputs).unwrap();
        assert_eq!(second - first, Duration::from_millis(10));
        std::thread::sleep(Duration::from_millis(35));
        let late = p.next_iteration(&stop, &inputs).unwrap();
        assert_eq!(p.resyncs(), 1);
        assert!(late.elapsed() < Duration::from_millis(10));
        stop.store(true, Ordering::Relaxed);
        assert!(p.next_iteration(&stop, &inputs).is_none());
    }

    #[test]
    fn lockstep_runs_one_iteration_per_tick() {
        let (tx, rx) = std::sync::mpsc::sync_channel(4);
        let (stop, inputs) = (AtomicBool::new(false), inputs());
        let mut p = Pacer::lockstep(rx);
        tx.send(LockstepEvent::Tick).unwrap();
        assert!(p.next_iteration(&stop, &inputs).is_some());
        drop(tx);
        assert!(p.next_iteration(&stop, &inputs).is_none());
    }
}
