//! Fall detection: the walk is lost when the CoM leaves a bound around the feet, or when no
//! reachable step can capture the state any more. Then the generator stops planning, holds its
//! last finite output and says when and why (`docs/recovery.md`, "Falls").
//!
//! The capture test is a necessary condition of N-step capturability (Koolen, Pratt et al. 2012)
//! for the LIPM: with `xi = c + c'/omega` the DCM and the CoP anywhere in the support box `B`,
//! the DCM at the swing foot's touchdown `T1` seconds from now lies in the box
//! `e^(omega T1) xi ⊕ (e^(omega T1) - 1) B` about the support ankle. From there, steps of at most
//! `r` (the farthest vertex of the reachable polygon) every `Ts` seconds (the shortest step) can
//! capture a DCM at most `d_inf = b + r e^(-omega Ts) / (1 - e^(-omega Ts))` from the first new
//! foot (`b` the box's half diagonal). After touchdown both feet are down, so the region that can
//! catch the DCM is the hull of the support box and the reachable polygon; the state is lost when
//! that box is farther than `d_inf` from it for every touchdown time still allowed.

use super::gait::{GaitState, Mode};
use super::report::IterationReport;
use super::{OutputSample, Wpg};
use crate::geometry::{ConvexPolygon, Pose2, MAX_EDGES};
use crate::qp::QpStatus;
use crate::settings::WpgSettings;

/// Why the walk is lost.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
#[serde(rename_all = "snake_case", tag = "kind")]
pub enum FallReason {
    /// The CoM is `distance` m from the nearer foot, beyond `fall.com_bound`.
    ComOutOfBounds { distance: f64 },
    /// No reachable step captures the DCM: it will be at least `gap` m beyond what the steps
    /// after touchdown can bring back.
    NotCapturable { gap: f64 },
}

impl FallReason {
    pub fn describe(&self) -> String {
        match self {
            FallReason::ComOutOfBounds { distance } => {
                format!("com_out_of_bounds ({distance:.3} m from the nearer foot)")
            }
            FallReason::NotCapturable { gap } => format!("not_capturable (DCM {gap:.3} m beyond the reachable steps)"),
        }
    }
}

/// When and why the walk was lost.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Fall {
    pub t: f64,
    pub reason: FallReason,
}

/// Distance from `p` to the convex polygon `poly` (0 inside).
fn distance_to(poly: &ConvexPolygon, p: [f64; 2]) -> f64 {
    if poly.signed_violation(p) <= 0.0 {
        return 0.0;
    }
    let v = poly.vertices();
    (0..v.len())
        .map(|i| {
            let (a, b) = (v[i], v[(i + 1) % v.len()]);
            let e = [b[0] - a[0], b[1] - a[1]];
            let t = (((p[0] - a[0]) * e[0] + (p[1] - a[1]) * e[1]) / (e[0] * e[0] + e[1] * e[1]).max(1e-18))
                .clamp(0.0, 1.0);
            (p[0] - a[0] - t * e[0]).hypot(p[1] - a[1] - t * e[1])
        })
        .fold(f64::INFINITY, f64::min)
}

/// The fall test on the state `gait` at the start of a period (the capture test in single
/// support only). `reach` is the reachable polygon of the swing foot in the support frame,
/// `touchdowns` the times (s) at which the swing foot may land (the state is lost only if none
/// of them can capture it), `shortest_step` the shortest step duration (s).
pub fn check(
    gait: &GaitState,
    settings: &WpgSettings,
    reach: &ConvexPolygon,
    touchdowns: impl Iterator<Item = f64>,
    shortest_step: f64,
) -> Option<FallReason> {
    let f = &settings.fall;
    let [cx, cy] = gait.com;
    let near = gait.feet.iter().map(|p| (cx[0] - p.x).hypot(cy[0] - p.y)).fold(f64::INFINITY, f64::min);
    if near.is_nan() || near > f.com_bound {
        return Some(FallReason::ComOutOfBounds { distance: near });
    }
    // In single support only: during a step's first sample (double support) the CoP may be
    // anywhere in the hull of both feet, so the test's one-foot box does not hold.
    let single = gait.mode == Mode::Walking && gait.double_support == 0 && gait.step_samples > gait.remaining;
    if !f.capture_test || !single {
        return None;
    }
    let omega = settings.robot.omega();
    let support: Pose2 = gait.support_pose();
    let xi = support.to_local([cx[0] + cx[1] / omega, cy[0] + cy[1] / omega]);
    let (hx, hy) = (settings.support_polygon.half_length, settings.support_polygon.half_width);
    // After touchdown both feet are down: the CoP may be anywhere between the support box and the
    // new foot, which lands anywhere in the reachable polygon.
    let mut corners = [[0.0; 2]; 4 + MAX_EDGES];
    for (k, c) in [[hx, hy], [-hx, hy], [-hx, -hy], [hx, -hy]].into_iter().enumerate() {
        corners[k] = c;
    }
    let nr = reach.vertices().len();
    corners[4..4 + nr].copy_from_slice(reach.vertices());
    let landing = ConvexPolygon::hull_of(&corners[..4 + nr])?;
    let r = reach.vertices().iter().map(|v| v[0].hypot(v[1])).fold(0.0, f64::max);
    let shrink = (-omega * shortest_step).exp();
    let d_inf = hx.hypot(hy) + r * shrink / (1.0 - shrink);
    let gap = touchdowns
        .map(|t1| {
            let grow = (omega * t1).exp();
            let centre = [grow * xi[0], grow * xi[1]];
            distance_to(&landing, centre) - (grow - 1.0) * hx.hypot(hy) - d_inf
        })
        .fold(f64::INFINITY, f64::min);
    (gap > 0.0).then_some(FallReason::NotCapturable { gap })
}

impl Wpg {
    /// After a period: the fall test on the new state, over every touchdown time still allowed.
    pub(super) fn detect_fall(&mut self) {
        let pb = self.formulation.problem();
        let (s, tm) = (&pb.settings, &pb.settings.timing);
        let elapsed = self.gait.step_samples - self.gait.remaining;
        let st = &s.step_timing;
        let (earliest, latest, shortest) = if st.adapt {
            let earliest = st.min_step_samples.saturating_sub(elapsed).max(1).min(self.gait.remaining);
            (earliest, st.max_step_samples.saturating_sub(elapsed).max(self.gait.remaining), st.min_step_samples)
        } else {
            (self.gait.remaining, self.gait.remaining, tm.samples_per_step)
        };
        let reach = pb.reach_polygon(self.gait.support);
        let since_boundary = self.gait.phase as f64 * tm.replan_period;
        let touchdowns = (earliest..=latest).map(|k| k as f64 * tm.sample_period - since_boundary);
        if let Some(reason) = check(&self.gait, s, reach, touchdowns, shortest as f64 * tm.sample_period) {
            self.fall = Some(Fall { t: self.gait.t, reason });
            self.gait.mode = Mode::Fallen;
            self.counters.falls += 1;
        }
    }

    /// A period once fallen: no planning, the last output sample held (time goes on).
    pub(super) fn hold(&mut self) -> IterationReport {
        let tm = self.formulation.problem().settings.timing;
        let last = self.output.last().copied().unwrap_or_default();
        let dt = tm.replan_period / self.output.len().max(1) as f64;
        let t0 = self.gait.t;
        for (k, o) in self.output.iter_mut().enumerate() {
            *o = OutputSample { t: t0 + (k + 1) as f64 * dt, ..last };
        }
        self.plan_start = self.gait;
        self.gait.t += tm.replan_period;
        self.counters.iterations += 1;
        IterationReport {
            t: t0,
            mode: Mode::Fallen,
            backend: "none",
            qp_status: QpStatus::Skipped,
            qp_iterations: 0,
            solve_us: 0.0,
            fallback: None,
            safe_mode: self.safe_mode,
            remaining: self.gait.remaining,
            landed: None,
            timing_candidates: 0,
        }
    }
}
