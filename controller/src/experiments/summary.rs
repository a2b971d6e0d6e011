//! The figures of a run (what `summary.json` holds): CoP and reach margins, obstacle clearance,
//! velocity tracking, fallbacks, solve times.

use super::runner::RunRecord;
use super::scenario::Scenario;
use crate::geometry::{ConvexPolygon, Pose2, Side};
use crate::settings::WpgSettings;
use crate::wpg::{OutputSample, SupportLabel};
use serde::Serialize;

/// Figures of a run (what `summary.json` holds).
#[derive(Debug, Clone, Default, Serialize)]
pub struct Summary {
    pub scenario: String,
    pub duration: f64,
    pub distance_walked: f64,
    pub mean_velocity: f64,
    pub steps: usize,
    /// Smallest `|f - c| - (R + m)` over landed steps and obstacles (null without obstacles).
    pub min_obstacle_clearance: Option<f64>,
    /// Worst CoP excursion outside its support region over the 5 ms samples (m, <= 0 inside).
    pub max_cop_violation: f64,
    /// Worst landed step outside the reachable polygon of its support (m, <= 0 inside).
    pub max_reach_violation: f64,
    /// Worst `|yaw change| - theta_max` over landed steps (rad).
    pub max_yaw_violation: f64,
    pub max_constraint_violation: f64,
    pub iterations: usize,
    pub fallbacks: usize,
    pub fallback_reasons: Vec<(String, usize)>,
    pub backends: Vec<(String, usize)>,
    pub solve_us_median: f64,
    pub solve_us_p99: f64,
    pub solve_us_max: f64,
    pub rejected_inputs: usize,
    /// Commands beyond a limit saturated to it.
    pub saturated_commands: u64,
    pub non_finite_values: usize,
    /// When the walk was lost (s), and why; null while it went on.
    pub fell_at: Option<f64>,
    pub fall_reason: Option<String>,
    /// Iterations whose step timing the NMPC changed (step timing adaptation).
    pub timing_changes: u64,
    /// Iterations that solved the step timing candidates (`step_timing.decide`).
    pub timing_decisions: u64,
}

/// Percentile by nearest rank of an unsorted slice.
pub fn percentile(values: &[f64], q: f64) -> f64 {
    if values.is_empty() {
        return f64::NAN;
    }
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    let idx = ((q * v.len() as f64).ceil() as usize).clamp(1, v.len()) - 1;
    v[idx]
}

/// CoP region at an output sample: the support foot's box, or the hull of both boxes in double support.
pub fn support_region(settings: &WpgSettings, s: &OutputSample) -> ConvexPolygon {
    let b = ConvexPolygon::centred_box(settings.support_polygon.half_length, settings.support_polygon.half_width);
    let pose = |f: &[f64; 4]| Pose2::new(f[0], f[1], f[3]);
    match s.support.unwrap_or(SupportLabel::Double) {
        SupportLabel::Left => b.placed(&pose(&s.left)),
        SupportLabel::Right => b.placed(&pose(&s.right)),
        SupportLabel::Double => {
            let (l, r) = (b.placed(&pose(&s.left)), b.placed(&pose(&s.right)));
            let mut pts = [[0.0; 2]; 8];
            pts[..4].copy_from_slice(l.vertices());
            pts[4..].copy_from_slice(r.vertices());
            ConvexPolygon::hull_of(&pts).unwrap_or(l)
        }
    }
}

impl Summary {
    pub fn of(settings: &WpgSettings, scenario: &Scenario, rec: &RunRecord) -> Self {
        let mut s = Summary {
            scenario: scenario.name.clone(),
            duration: scenario.duration,
            fell_at: rec.fall.map(|f| f.t),
            fall_reason: rec.fall.map(|f| f.reason.describe()),
            timing_changes: rec.counters.timing_changes,
            timing_decisions: rec.counters.timing_decisions,
            saturated_commands: rec.counters.saturated_commands,
            ..Default::default()
        };
        let mut prev: Option<[f64; 3]> = None;
        for o in &rec.samples {
            if let Some(p) = prev {
                s.distance_walked += ((o.com[0] - p[0]).powi(2) + (o.com[1] - p[1]).powi(2)).sqrt();
            }
            prev = Some(o.com);
            let vals = o.com.iter().chain(&o.com_vel).chain(&o.com_acc).chain(&o.cop).chain(&o.left).chain(&o.right);
            s.non_finite_values += vals.filter(|v| !v.is_finite()).count();
            s.max_cop_violation = s.max_cop_violation.max(support_region(settings, o).signed_violation(o.cop));
        }
        if rec.samples.is_empty() {
            s.max_cop_violation = 0.0;
        }
        s.mean_velocity = s.distance_walked / scenario.duration;
        s.steps = rec.steps.len();
        let reach = ConvexPolygon::from_vertices(&settings.reachability.vertices).expect("validated");
        let margin = settings.obstacles.security_margin;
        s.max_reach_violation = f64::NEG_INFINITY;
        s.max_yaw_violation = f64::NEG_INFINITY;
        for st in &rec.steps {
            let poly = if st.side == Side::Right { reach } else { reach.mirrored() };
            s.max_reach_violation =
                s.max_reach_violation.max(poly.signed_violation(st.from.to_local([st.pose.x, st.pose.y])));
            s.max_yaw_violation =
                s.max_yaw_violation.max((st.pose.yaw - st.from.yaw).abs() - settings.reachability.theta_max);
        }
        let obstacles = &scenario.obstacle;
        if !obstacles.is_empty() {
            let mut clearance = f64::INFINITY;
            for st in &rec.steps {
                for o in obstacles.iter().filter(|o| o.t <= st.t) {
                    clearance = clearance
                        .min(((st.pose.x - o.x).powi(2) + (st.pose.y - o.y).powi(2)).sqrt() - (o.radius + margin));
                }
            }
            s.min_obstacle_clearance = clearance.is_finite().then_some(clearance);
        }
        if rec.steps.is_empty() {
            s.max_reach_violation = 0.0;
            s.max_yaw_violation = 0.0;
        }
        let obstacle_violation = s.min_obstacle_clearance.map(|c| (-c).max(0.0)).unwrap_or(0.0);
        s.max_constraint_violation =
            s.max_cop_violation.max(s.max_reach_violation).max(s.max_yaw_violation).max(obstacle_violation).max(0.0);
        s.iterations = rec.iterations.len();
        let mut reasons: Vec<(String, usize)> = Vec::new();
        let mut backends: Vec<(String, usize)> = Vec::new();
        let mut times = Vec::with_capacity(rec.iterations.len());
        for it in &rec.iterations {
            times.push(it.report.solve_us);
            if let Some(f) = it.report.fallback {
                s.fallbacks += 1;
                let d = f.describe();
                match reasons.iter_mut().find(|(r, _)| *r == d) {
                    Some(e) => e.1 += 1,
                    None => reasons.push((d, 1)),
                }
            }
            let b = it.report.backend.to_string();
            match backends.iter_mut().find(|(r, _)| *r == b) {
                Some(e) => e.1 += 1,
                None => backends.push((b, 1)),
            }
        }
        s.fallback_reasons = reasons;
        s.backends = backends;
        s.solve_us_median = percentile(&times, 0.5);
        s.solve_us_p99 = percentile(&times, 0.99);
        s.solve_us_max = times.iter().copied().fold(0.0, f64::max);
        s.rejected_inputs = rec.rejected.len();
        s
    }
}
