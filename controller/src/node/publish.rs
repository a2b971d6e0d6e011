//! Outputs of the node: the messages built from the walking pattern generator, encoded (and
//! refused if not finite) in the control loop and put on Zenoh by a publisher thread, so the
//! control loop never blocks on the network. A message may carry the instant it is due: the
//! publisher thread holds it until then, so an iteration's 5 ms samples keep their pace while
//! the loop computes the next one.

use footfall::filter::online::OnlineFilter;
use footfall::geometry::Side as WpgSide;
use footfall::wpg::{IterationReport, OutputSample, SupportLabel, Wpg};
use footfall_link::{
    encode, BaseState, ComState, Diagnostics, FootPose, Footstep, FootstepPlan, Header, JointReference, Joints,
    Message, Point3, RobotState, Side, Support, SupportFoot, Topic, Trajectory, TrajectorySample, Vec2,
};
use std::collections::VecDeque;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{sync_channel, Receiver, RecvTimeoutError, SyncSender, TrySendError};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Instant;
use zenoh::bytes::Encoding;
use zenoh::qos::CongestionControl;
use zenoh::{Session, Wait};

/// Frame of every published message.
pub const FRAME: &str = "world";

/// Topics the node publishes, in the order of [`Outbox`]'s publishers.
pub const OUTPUTS: [Topic; 5] =
    [Topic::State, Topic::FootstepPlan, Topic::Trajectory, Topic::Diagnostics, Topic::Joints];

/// One encoded message for the publisher thread: its publisher's index, the bytes, and the
/// instant it is due (`None`: at once).
type Queued = (usize, Vec<u8>, Option<Instant>);

/// Queue capacity, in messages: a second of every output at 5 ms, and then some.
const QUEUE: usize = 2048;

/// Queue of encoded messages to the publisher thread.
pub struct Outbox {
    tx: Option<SyncSender<Queued>>,
    seq: [u64; OUTPUTS.len()],
    /// Messages dropped because the queue was full.
    pub dropped: Arc<AtomicU64>,
    /// Messages refused by encoding (a non-finite value): never sent.
    pub refused: u64,
    /// Put errors reported by Zenoh.
    pub failed: Arc<AtomicU64>,
    thread: Option<JoinHandle<()>>,
    /// Lockstep: a full queue blocks the loop and Zenoh blocks the publisher (nothing dropped).
    block: bool,
}

impl Outbox {
    /// Declares the publishers on `session` and starts the publisher thread; with `block`
    /// (lockstep) nothing is dropped: a full queue or link waits.
    pub fn start(session: &Session, robot: &str, block: bool) -> Result<Self, String> {
        let mut publishers = Vec::with_capacity(OUTPUTS.len());
        for topic in OUTPUTS {
            let key = topic.key_expr(robot);
            let p = session
                .declare_publisher(key.clone())
                .encoding(Encoding::APPLICATION_JSON)
                .congestion_control(if block { CongestionControl::Block } else { CongestionControl::Drop })
                .wait()
                .map_err(|e| format!("cannot declare publisher {key}: {e}"))?;
            publishers.push(p);
        }
        let (tx, rx) = sync_channel(QUEUE);
        let failed = Arc::new(AtomicU64::new(0));
        let thread = {
            let failed = failed.clone();
            std::thread::Builder::new()
                .name("publisher".into())
                .spawn(move || publish_loop(publishers, rx, &failed))
                .map_err(|e| format!("cannot start the publisher thread: {e}"))?
        };
        Ok(Self {
            tx: Some(tx),
            seq: [0; OUTPUTS.len()],
            dropped: Arc::new(AtomicU64::new(0)),
            refused: 0,
            failed,
            thread: Some(thread),
            block,
        })
    }

    /// The next sequence number of `topic`.
    pub fn next_seq(&mut self, topic: Topic) -> u64 {
        let i = index(topic);
        let s = self.seq[i];
        self.seq[i] += 1;
        s
    }

    /// Encodes and queues `msg`, without blocking unless in lockstep.
    pub fn send<M: Message>(&mut self, msg: &M) {
        self.send_at(msg, None);
    }

    /// As [`send`](Self::send), the message put on Zenoh at `at` (at once if that has passed, or
    /// if `None`). Messages with a time go out in the order of their times, the others as they come.
    pub fn send_at<M: Message>(&mut self, msg: &M, at: Option<Instant>) {
        let bytes = match encode(msg) {
            Ok(b) => b,
            Err(_) => {
                self.refused += 1;
                return;
            }
        };
        if let Some(tx) = &self.tx {
            if self.block {
                if tx.send((index(M::TOPIC), bytes, at)).is_err() {
                    self.dropped.fetch_add(1, Ordering::Relaxed);
                }
                return;
            }
            match tx.try_send((index(M::TOPIC), bytes, at)) {
                Ok(()) => {}
                Err(TrySendError::Full(_)) | Err(TrySendError::Disconnected(_)) => {
                    self.dropped.fetch_add(1, Ordering::Relaxed);
                }
            }
        }
    }

    /// Sends what is queued, undeclares the publishers and stops the thread.
    pub fn finish(&mut self) {
        self.tx = None;
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl Drop for Outbox {
    fn drop(&mut self) {
        self.finish();
    }
}

fn index(topic: Topic) -> usize {
    OUTPUTS.iter().position(|t| *t == topic).expect("an output topic")
}

/// Puts what comes on `rx`: at once, or held in time order until it is due. When the queue
/// closes, what is held goes out at once.
fn publish_loop(publishers: Vec<zenoh::pubsub::Publisher<'static>>, rx: Receiver<Queued>, failed: &AtomicU64) {
    let put = |i: usize, bytes: Vec<u8>| {
        if publishers[i].put(bytes).wait().is_err() {
            failed.fetch_add(1, Ordering::Relaxed);
        }
    };
    let mut held: VecDeque<(Instant, usize, Vec<u8>)> = VecDeque::with_capacity(QUEUE);
    loop {
        let now = Instant::now();
        while held.front().is_some_and(|(at, _, _)| *at <= now) {
            let (_, i, bytes) = held.pop_front().expect("a held message");
            put(i, bytes);
        }
        let next = match held.front() {
            Some((at, _, _)) => rx.recv_timeout(*at - now),
            None => rx.recv().map_err(|_| RecvTimeoutError::Disconnected),
        };
        match next {
            Ok((i, bytes, None)) => put(i, bytes),
            Ok((i, bytes, Some(at))) => {
                let k = held.partition_point(|(t, _, _)| *t <= at);
                held.insert(k, (at, i, bytes));
            }
            Err(RecvTimeoutError::Timeout) => {}
            Err(RecvTimeoutError::Disconnected) => break,
        }
    }
    for (_, i, bytes) in held {
        put(i, bytes);
    }
    for p in publishers {
        let _ = p.undeclare().wait();
    }
}

fn foot(f: [f64; 4]) -> FootPose {
    FootPose { x: f[0], y: f[1], z: f[2], yaw: f[3] }
}

fn side(s: WpgSide) -> Side {
    match s {
        WpgSide::Left => Side::Left,
        WpgSide::Right => Side::Right,
    }
}

/// `state` of one 5 ms sample.
pub fn state(s: &OutputSample, mode: &str, seq: u64) -> RobotState {
    RobotState {
        header: Header::new(s.t.max(0.0), FRAME, seq),
        t: s.t,
        com: ComState {
            x: s.com[0],
            y: s.com[1],
            z: s.com[2],
            vx: s.com_vel[0],
            vy: s.com_vel[1],
            ax: s.com_acc[0],
            ay: s.com_acc[1],
        },
        cop: Vec2 { x: s.cop[0], y: s.cop[1] },
        left_foot: foot(s.left),
        right_foot: foot(s.right),
        support: match s.support {
            Some(SupportLabel::Left) => Support::Left,
            Some(SupportLabel::Right) => Support::Right,
            Some(SupportLabel::Double) | None => Support::Double,
        },
        mode: mode.to_string(),
    }
}

/// Solver outcome of an iteration: `solved` or the fallback's reason.
pub fn status(report: &IterationReport) -> String {
    report.fallback.map(|f| f.describe()).unwrap_or_else(|| "solved".into())
}

/// `plan/footsteps` after an iteration: the previewed steps that touch down within the horizon of
/// the iteration just solved (a later one is the unseen nominal guess of the shifted plan, not
/// yet constrained by the QP, e.g. by obstacles).
pub fn footsteps(wpg: &Wpg, report: &IterationReport, seq: u64) -> FootstepPlan {
    let tm = &wpg.settings().timing;
    let horizon_end = report.t + tm.horizon as f64 * tm.sample_period - 1e-6;
    let (s, pose) = wpg.support();
    FootstepPlan {
        header: Header::new(report.t.max(0.0), FRAME, seq),
        iteration: wpg.counters().iterations,
        status: status(report),
        support_foot: SupportFoot { side: side(s), x: pose.x, y: pose.y, yaw: pose.yaw },
        steps: wpg
            .planned_steps()
            .filter(|(_, _, t_land)| *t_land < horizon_end)
            .map(|(s, p, t_land)| Footstep { side: side(s), x: p.x, y: p.y, yaw: p.yaw, t_land })
            .collect(),
    }
}

/// `trajectory`: the 5 ms references of the period just computed.
pub fn trajectory(wpg: &Wpg, report: &IterationReport, seq: u64) -> Trajectory {
    Trajectory {
        header: Header::new(report.t.max(0.0), FRAME, seq),
        samples: wpg
            .output()
            .iter()
            .map(|s| TrajectorySample {
                t: s.t,
                com: Point3 { x: s.com[0], y: s.com[1], z: s.com[2] },
                cop: Vec2 { x: s.cop[0], y: s.cop[1] },
                left_foot: foot(s.left),
                right_foot: foot(s.right),
            })
            .collect(),
    }
}

/// Counters of the node that are not the walking pattern generator's.
#[derive(Debug, Clone, Copy, Default)]
pub struct NodeCounters {
    pub deadline_misses: u64,
    pub rejected_messages: u64,
    /// Periods without joint references because the dynamic filter failed.
    pub filter_failures: u64,
}

/// `joints`: sample `i` of the dynamic filter's window, the corrected whole-body reference
/// (configuration `[x y z qx qy qz qw joints]`, velocity `[v w joints]`, Pinocchio's order).
pub fn joints(f: &OnlineFilter, i: usize, seq: u64) -> Joints {
    let out = f.output();
    let (q, v) = (&out.q[i], &out.qdot[i]);
    let t = f.reference()[i].t;
    Joints {
        header: Header::new(t.max(0.0), FRAME, seq),
        t: t.max(0.0),
        base: BaseState {
            x: q[0],
            y: q[1],
            z: q[2],
            qx: q[3],
            qy: q[4],
            qz: q[5],
            qw: q[6],
            vx: v[0],
            vy: v[1],
            vz: v[2],
            wx: v[3],
            wy: v[4],
            wz: v[5],
        },
        joints: out
            .joint_names
            .iter()
            .enumerate()
            .map(|(k, name)| JointReference { name: name.clone(), q: q[7 + k], qdot: v[6 + k] })
            .collect(),
    }
}

/// `diagnostics` after an iteration.
pub fn diagnostics(
    wpg: &Wpg,
    report: &IterationReport,
    solve_us: (f64, f64),
    node: NodeCounters,
    last_fallback: &Option<String>,
    seq: u64,
) -> Diagnostics {
    let c = wpg.counters();
    Diagnostics {
        header: Header::new(report.t.max(0.0), FRAME, seq),
        iterations: c.iterations,
        solver: report.backend.to_string(),
        solve_us_median: solve_us.0.max(0.0),
        solve_us_p99: solve_us.1.max(0.0),
        qp_failures: c.qp_failures,
        fallbacks: c.fallbacks,
        deadline_misses: node.deadline_misses,
        rejected_messages: node.rejected_messages + c.rejected_commands + c.rejected_obstacles,
        last_fallback_reason: last_fallback.clone(),
        mode: wpg.reported_mode().as_str().to_string(),
        fell_at: wpg.fall().map(|f| f.t),
        fall_reason: wpg.fall().map(|f| f.reason.describe()),
    }
}

/// Median and 99th percentile of the last [`SolveTimes::WINDOW`] solve times (µs).
pub struct SolveTimes {
    window: Vec<f64>,
    next: usize,
    sorted: Vec<f64>,
}

impl SolveTimes {
    pub const WINDOW: usize = 1000;

    pub fn new() -> Self {
        Self { window: Vec::with_capacity(Self::WINDOW), next: 0, sorted: Vec::with_capacity(Self::WINDOW) }
    }

    pub fn push(&mut self, us: f64) {
        if !us.is_finite() {
            return;
        }
        if self.window.len() < Self::WINDOW {
            self.window.push(us);
        } else {
            self.window[self.next] = us;
            self.next = (self.next + 1) % Self::WINDOW;
        }
    }

    /// `(median, p99)`, zero before the first sample.
    pub fn quantiles(&mut self) -> (f64, f64) {
        if self.window.is_empty() {
            return (0.0, 0.0);
        }
        self.sorted.clear();
        self.sorted.extend_from_slice(&self.window);
        self.sorted.sort_by(f64::total_cmp);
        let q = |p: f64| self.sorted[((self.sorted.len() - 1) as f64 * p).round() as usize];
        (q(0.5), q(0.99))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_over_a_sliding_window() {
        let mut s = SolveTimes::new();
        assert_eq!(s.quantiles(), (0.0, 0.0));
        for i in 0..=100 {
            s.push(i as f64);
        }
        s.push(f64::NAN);
        assert_eq!(s.quantiles(), (50.0, 99.0));
        for _ in 0..SolveTimes::WINDOW {
            s.push(7.0);
        }
        assert_eq!(s.quantiles(), (7.0, 7.0));
    }

    #[test]
    fn non_finite_state_is_refused_by_encoding() {
        let mut sample = OutputSample { t: 0.1, support: Some(SupportLabel::Double), ..Default::default() };
        assert!(encode(&state(&sample, "standing", 0)).is_ok());
        sample.com[0] = f64::NAN;
        assert!(encode(&state(&sample, "standing", 1)).is_err());
    }
}
