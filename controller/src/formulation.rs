//! The NMPC problem of eq. 5-19 and its Gauss-Newton linearisation (eq. 21-22).
//!
//! Decision vector (eq. 6), `nv = 2N + 3 nf`: `U = [X'''(N), Fx(nf), Y'''(N), Fy(nf), Ftheta(nf)]`.
//! The cost is quadratic, so the real-time iteration solves, around the shifted guess `U0`,
//!
//! ```text
//! min 1/2 dU' Q dU + (Q U0 + p)' dU   s.t.   lb - g(U0) <= J(U0) dU <= ub - g(U0)
//! ```
//!
//! Constraint rows, in this order (the layout never changes, unused rows get infinite bounds):
//! - CoP (eq. 9-13): for each period, its two inner Bézier points and its end sample, each in the
//!   rotated polygon of its support, `A_cop R(theta_s) (z - f_s) <= b_cop`. In a period whose CoP
//!   moves from one support to another the inner points are free while the new support is a
//!   decision variable, and in the hull of both feet once both are on the ground (the transfer rows);
//!   the period that is executed always has both supports fixed, so its whole CoP curve is guaranteed;
//! - terminal capture point (not in the paper; without it a plan can corner the CoM): the DCM
//!   `c + c'/omega` at the last sample in the CoP polygon of its support, so that every plan ends
//!   capturable and the next, one sample longer, stays feasible;
//! - reachability (eq. 14-15): `A_foot(side) R(theta_{j-1}) (f_j - f_{j-1}) <= b_foot(side)`;
//! - orientation (eq. 16-17): `|theta_j - theta_{j-1}| <= theta_max`;
//! - obstacles (eq. 18-19): `|f_j - c| >= R + m` for every obstacle and previewed step. Written on the
//!   distance, its linearisation is the tangent half-plane at the radial projection of `f_j(U0)`
//!   on the keep-out circle (DESIGN.md 7.5 and 7.7).

use crate::geometry::{double_support_quad, rotate_to_local_derivative, rotate_to_world, ConvexPolygon, Pose2, Side};
use crate::lipm::{AxisState, Preview};
use crate::qp::QpProblem;
use crate::schedule::{Schedule, Support};
use crate::settings::{TerminalCapture, VelocityTracking, WpgSettings};
use nalgebra::{DMatrix, DVector};

/// A circular obstacle in the world frame.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Obstacle {
    pub x: f64,
    pub y: f64,
    pub radius: f64,
}

/// Indices into the decision vector.
#[derive(Debug, Clone, Copy)]
pub struct Layout {
    pub n: usize,
    pub nf: usize,
}

impl Layout {
    pub fn variables(&self) -> usize {
        2 * self.n + 3 * self.nf
    }
    pub fn jerk_x(&self, i: usize) -> usize {
        i
    }
    pub fn step_x(&self, j: usize) -> usize {
        self.n + j
    }
    pub fn jerk_y(&self, i: usize) -> usize {
        self.n + self.nf + i
    }
    pub fn step_y(&self, j: usize) -> usize {
        2 * self.n + self.nf + j
    }
    pub fn step_yaw(&self, j: usize) -> usize {
        2 * self.n + 2 * self.nf + j
    }
    /// Pose of previewed step `j` in `u`.
    pub fn step(&self, u: &DVector<f64>, j: usize) -> Pose2 {
        Pose2::new(u[self.step_x(j)], u[self.step_y(j)], u[self.step_yaw(j)])
    }
    pub fn set_step(&self, u: &mut DVector<f64>, j: usize, p: Pose2) {
        u[self.step_x(j)] = p.x;
        u[self.step_y(j)] = p.y;
        u[self.step_yaw(j)] = p.yaw;
    }
}

/// What the problem depends on at one iteration, besides `U0`.
#[derive(Debug, Clone)]
pub struct IterationData {
    pub schedule: Schedule,
    pub com_x: AxisState,
    pub com_y: AxisState,
    pub support: Pose2,
    pub support_side: Side,
    /// The other foot's pose on the ground (the previous support while it has not lifted).
    pub other: Pose2,
    /// Reference CoM velocity in the world frame at each sample.
    pub velocity_ref: Vec<[f64; 2]>,
    /// Robot-frame command `[vx, vy, wz]`, for the yaw reference and the nominal step of DESIGN.md 7.3.
    pub command: [f64; 3],
    /// CoM positions at `t = (i + 1 - W) T`, `i = 0..W` (the last is now), `W` the velocity window.
    pub past_com: Vec<[f64; 2]>,
    pub obstacles: Vec<Obstacle>,
    /// Step 0 is pinned (DESIGN.md 7.9).
    pub pin_first_step: bool,
}

impl IterationData {
    pub fn left_right(&self) -> (Pose2, Pose2) {
        match self.support_side {
            Side::Left => (self.support, self.other),
            Side::Right => (self.other, self.support),
        }
    }

    /// Side of previewed step `j`.
    pub fn step_side(&self, j: usize) -> Side {
        if j.is_multiple_of(2) {
            self.support_side.other()
        } else {
            self.support_side
        }
    }
}

/// What the recovery QP ([`Formulation::soften`]) may relax, besides every constraint on the
/// future (CoP after the executed period, terminal capture point).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Recovery {
    /// Reachability stays hard; obstacle rows keep the step off the obstacle itself and relax only
    /// its security margin.
    KeepKinematics,
    /// Reachability and whole obstacle rows too: the last resort.
    RelaxAll,
}

/// Rows for one point in the hull of both feet's CoP boxes (at most 8 edges).
const TRANSFER_EDGES: usize = 8;
/// Rows for the terminal capture point (a CoP box or the double-support quadrilateral).
const TERMINAL_EDGES: usize = 4;

/// Row blocks of the constraint vector.
#[derive(Debug, Clone, Copy)]
pub struct RowLayout {
    /// Four rows per CoP point `3 i + k` (the two inner Bézier points and the end of period `i`).
    pub cop: usize,
    pub terminal: usize,
    /// Inner Bézier points of the period whose CoP moves between two fixed supports, in the hull of both feet.
    pub transfer: usize,
    pub reach: usize,
    pub yaw: usize,
    pub obstacle: usize,
    pub total: usize,
    pub reach_edges: usize,
}

/// The problem builder: preview matrices, polygons and workspaces, allocated once.
pub struct Formulation {
    pub settings: WpgSettings,
    pub preview: Preview,
    pub layout: Layout,
    pub rows: RowLayout,
    pub cop_box: ConvexPolygon,
    /// Half diagonal of the foot: the distance from an obstacle that keeps the sole off it.
    foot_radius: f64,
    /// Reachable region for the right foot landing next to a left support, and its mirror.
    reach_left_support: ConvexPolygon,
    reach_right_support: ConvexPolygon,
    velocity_matrix: DMatrix<f64>,
    velocity_state: DMatrix<f64>,
    jerk_block: DMatrix<f64>,
    /// `Q` of eq. 8 for the current schedule (before pinning).
    hessian: DMatrix<f64>,
    hessian_key: u64,
    cost_gradient: DVector<f64>,
    work_n: DVector<f64>,
    values: DVector<f64>,
    lower: DVector<f64>,
    upper: DVector<f64>,
}

impl Formulation {
    pub fn new(settings: &WpgSettings) -> Self {
        let t = &settings.timing;
        let n = t.horizon;
        let nf = t.previewed_steps();
        let preview = Preview::new(n, t.sample_period, settings.robot.com_height, settings.robot.gravity);
        let layout = Layout { n, nf };
        let reach_left_support =
            ConvexPolygon::from_vertices(&settings.reachability.vertices).expect("validated reachability polygon");
        let reach_right_support = reach_left_support.mirrored();
        let reach_edges = reach_left_support.edges();
        let cop = 0;
        let terminal = cop + 3 * n * 4;
        let transfer = terminal + TERMINAL_EDGES;
        let reach = transfer + 2 * TRANSFER_EDGES;
        let yaw = reach + nf * reach_edges;
        let obstacle = yaw + nf;
        let total = obstacle + settings.obstacles.max_obstacles * nf;
        let rows = RowLayout { cop, terminal, transfer, reach, yaw, obstacle, total, reach_edges };
        let window = settings.velocity_window();
        let tw = window as f64 * t.sample_period;
        let (mut velocity_matrix, mut velocity_state) = (DMatrix::zeros(n, n), DMatrix::zeros(n, 3));
        match settings.gains.velocity_tracking {
            VelocityTracking::Instantaneous => {
                velocity_matrix.copy_from(&preview.velocity.jerk);
                velocity_state.copy_from(&preview.velocity.state);
            }
            VelocityTracking::MeanOverStep => {
                for i in 0..n {
                    for j in 0..n {
                        let earlier = if i >= window { preview.position.jerk[(i - window, j)] } else { 0.0 };
                        velocity_matrix[(i, j)] = (preview.position.jerk[(i, j)] - earlier) / tw;
                    }
                    for c in 0..3 {
                        let earlier = if i >= window { preview.position.state[(i - window, c)] } else { 0.0 };
                        velocity_state[(i, c)] = (preview.position.state[(i, c)] - earlier) / tw;
                    }
                }
            }
        }
        let cop_box = ConvexPolygon::centred_box(settings.support_polygon.half_length, settings.support_polygon.half_width);
        let nv = layout.variables();
        Self {
            settings: settings.clone(),
            preview,
            layout,
            rows,
            cop_box,
            foot_radius: 0.5 * settings.robot.foot_length.hypot(settings.robot.foot_width),
            reach_left_support,
            reach_right_support,
            velocity_matrix,
            velocity_state,
            jerk_block: DMatrix::zeros(n, n),
            hessian: DMatrix::zeros(nv, nv),
            hessian_key: 0,
            cost_gradient: DVector::zeros(nv),
            work_n: DVector::zeros(n),
            values: DVector::zeros(total),
            lower: DVector::zeros(total),
            upper: DVector::zeros(total),
        }
    }

    /// Reachable polygon for a step landing next to a support foot of side `support`.
    pub fn reach_polygon(&self, support: Side) -> &ConvexPolygon {
        match support {
            Side::Left => &self.reach_left_support,
            Side::Right => &self.reach_right_support,
        }
    }

    /// The double-support CoP region of the current feet (DESIGN.md section 2): a quadrilateral
    /// inside the hull of both feet's CoP boxes, or the support box if the feet cross.
    pub fn double_support_region(&self, data: &IterationData) -> ConvexPolygon {
        let (l, r) = data.left_right();
        double_support_quad(&self.cop_box, &l, &r).unwrap_or_else(|| self.cop_box.placed(&data.support))
    }

    /// Reference CoP position of a fixed support (J3 of eq. 7).
    fn fixed_reference(data: &IterationData, s: Support) -> [f64; 2] {
        match s {
            Support::Current | Support::Step(_) => [data.support.x, data.support.y],
            Support::Previous => [data.other.x, data.other.y],
            Support::Double => [(data.support.x + data.other.x) / 2.0, (data.support.y + data.other.y) / 2.0],
        }
    }

    /// Nominal place of step `j` from the previous one (DESIGN.md 7.3), used for unseen steps.
    pub fn nominal_step(&self, data: &IterationData, u: &DVector<f64>, j: usize) -> Pose2 {
        let prev = if j == 0 { data.support } else { self.layout.step(u, j - 1) };
        let ts = self.settings.timing.step_period();
        let [vx, vy, wz] = if data.schedule.all_double() { [0.0; 3] } else { data.command };
        let lateral = data.step_side(j).sign() * self.settings.robot.feet_distance;
        let p = prev.to_world([vx * ts, lateral + vy * ts]);
        Pose2::new(p[0], p[1], prev.yaw + wz * ts)
    }

    /// Fills `qp` (Hessian only when the schedule changed) for the iteration around `u0`.
    pub fn build_qp(&mut self, data: &IterationData, u0: &DVector<f64>, qp: &mut QpProblem) {
        self.build_cost(data, u0, qp);
        self.evaluate(data, u0, Some(&mut qp.a));
        for r in 0..self.rows.total {
            qp.lb[r] = self.lower[r] - self.values[r];
            qp.ub[r] = self.upper[r] - self.values[r];
        }
        qp.xlb.fill(f64::NEG_INFINITY);
        qp.xub.fill(f64::INFINITY);
        if data.pin_first_step {
            // dF0 = 0 exactly: decouple its variables (unit Hessian, no gradient, no constraint column).
            for k in [self.layout.step_x(0), self.layout.step_y(0), self.layout.step_yaw(0)] {
                qp.h.row_mut(k).fill(0.0);
                qp.h.column_mut(k).fill(0.0);
                qp.h[(k, k)] = 1.0;
                qp.g[k] = 0.0;
                qp.a.column_mut(k).fill(0.0);
            }
        }
    }

    /// Cost `1/2 U'QU + p'U` of eq. 5-8 with DESIGN.md 7.1-7.3; writes `Q` into `qp.h` (when its key
    /// changed) and `Q U0 + p` into `qp.g`.
    fn build_cost(&mut self, data: &IterationData, u0: &DVector<f64>, qp: &mut QpProblem) {
        let (n, nf) = (self.layout.n, self.layout.nf);
        let g = &self.settings.gains;
        let sched = &data.schedule;
        let l = self.layout;
        // Standing, stopping and decelerating to a zero command track the instantaneous velocity:
        // a mean over a window that reaches into the past would pull the CoM back to where it was.
        let instantaneous = sched.all_double() || data.command.iter().all(|v| *v == 0.0);
        let key = (sched.hessian_key() * 2 + data.pin_first_step as u64) * 2 + instantaneous as u64;
        let empty = |j: usize| sched.samples_in_step(j) == 0;
        if key != self.hessian_key || qp.hessian_version == 0 {
            let h = &mut self.hessian;
            h.fill(0.0);
            // Jerk block: alpha M'M + beta Pzu'Pzu + gamma I (same on both axes).
            let pzu = &self.preview.cop.jerk;
            let vm = if instantaneous { &self.preview.velocity.jerk } else { &self.velocity_matrix };
            self.jerk_block.gemm_tr(g.alpha, vm, vm, 0.0);
            self.jerk_block.gemm_tr(g.beta, pzu, pzu, 1.0);
            for i in 0..n {
                self.jerk_block[(i, i)] += g.gamma;
            }
            for axis in 0..2 {
                let (jo, fo) = if axis == 0 { (l.jerk_x(0), l.step_x(0)) } else { (l.jerk_y(0), l.step_y(0)) };
                for a in 0..n {
                    for b in 0..n {
                        h[(jo + a, jo + b)] = self.jerk_block[(a, b)];
                    }
                }
                // Cross terms -beta Pzu'V and the step block beta V'V (+ pull of unseen steps).
                for i in 0..n {
                    if let Support::Step(j) = sched.sample(i) {
                        for a in 0..n {
                            h[(jo + a, fo + j)] -= g.beta * pzu[(i, a)];
                            h[(fo + j, jo + a)] -= g.beta * pzu[(i, a)];
                        }
                        h[(fo + j, fo + j)] += g.beta;
                    }
                }
                for j in 0..nf {
                    h[(fo + j, fo + j)] += if empty(j) { g.unseen_step_weight } else { g.step_nominal_weight };
                }
            }
            for j in 0..nf {
                let nj = sched.samples_in_step(j).max(1) as f64;
                h[(l.step_yaw(j), l.step_yaw(j))] = g.alpha * nj;
            }
            self.hessian_key = key;
            qp.h.copy_from(&self.hessian);
            for j in 0..nf {
                qp.h[(l.step_yaw(j), l.step_yaw(j))] += self.settings.solver.yaw_damping;
            }
            qp.hessian_version = qp.hessian_version.wrapping_add(1).max(1);
        }
        // Linear term p.
        let mut nominal = [Pose2::default(); 8];
        for (j, nom) in nominal.iter_mut().enumerate().take(nf) {
            *nom = self.nominal_step(data, u0, j);
        }
        let p = &mut self.cost_gradient;
        p.fill(0.0);
        let mean = g.velocity_tracking == VelocityTracking::MeanOverStep && !instantaneous;
        let (vm, vs) = if instantaneous {
            (&self.preview.velocity.jerk, &self.preview.velocity.state)
        } else {
            (&self.velocity_matrix, &self.velocity_state)
        };
        let window = self.settings.velocity_window();
        let tw = window as f64 * self.settings.timing.sample_period;
        let ts = self.settings.timing.step_period();
        for axis in 0..2 {
            let (c, jo, fo) = if axis == 0 { (&data.com_x, l.jerk_x(0), l.step_x(0)) } else { (&data.com_y, l.jerk_y(0), l.step_y(0)) };
            // Velocity residual constant: M_s c^ (- past position / T_step) - vref.
            for i in 0..n {
                let mut r = vs[(i, 0)] * c[0] + vs[(i, 1)] * c[1] + vs[(i, 2)] * c[2];
                if mean && i < window {
                    r -= data.past_com[i][axis] / tw;
                }
                self.work_n[i] = r - data.velocity_ref[i][axis];
            }
            for a in 0..n {
                let mut s = 0.0;
                for i in 0..n {
                    s += vm[(i, a)] * self.work_n[i];
                }
                p[jo + a] += g.alpha * s;
            }
            // CoP centring residual constant: Pzs c^ - (v f_k, or the mid-point in double support).
            for i in 0..n {
                let s = sched.sample(i);
                let fixed = if matches!(s, Support::Step(_)) { 0.0 } else { Self::fixed_reference(data, s)[axis] };
                self.work_n[i] = self.preview.cop.constant(i, c) - fixed;
            }
            for a in 0..n {
                let mut s = 0.0;
                for i in 0..n {
                    s += self.preview.cop.jerk[(i, a)] * self.work_n[i];
                }
                p[jo + a] += g.beta * s;
            }
            for i in 0..n {
                if let Support::Step(j) = sched.sample(i) {
                    p[fo + j] -= g.beta * self.work_n[i];
                }
            }
        }
        let ts_w = data.command[2] * ts;
        for j in 0..nf {
            let nj = sched.samples_in_step(j).max(1) as f64;
            let w = if empty(j) { g.unseen_step_weight } else { g.step_nominal_weight };
            p[l.step_x(j)] -= w * nominal[j].x;
            p[l.step_y(j)] -= w * nominal[j].y;
            let wz_step = if sched.all_double() { 0.0 } else { ts_w };
            let theta_ref = data.support.yaw + (j + 1) as f64 * wz_step;
            p[l.step_yaw(j)] -= g.alpha * nj * theta_ref;
        }
        // Gradient of the QP in dU: Q U0 + p.
        qp.g.gemv(1.0, &self.hessian, u0, 0.0);
        qp.g += &self.cost_gradient;
    }

    /// Constraint values `g(u)` into the internal buffer, their bounds, and (if asked) `J(u)`.
    fn evaluate(&mut self, data: &IterationData, u: &DVector<f64>, mut jac: Option<&mut DMatrix<f64>>) {
        let l = self.layout;
        let n = l.n;
        let sched = &data.schedule;
        let rows = self.rows;
        if let Some(j) = jac.as_deref_mut() {
            j.fill(0.0);
        }
        let double = self.double_support_region(data);
        let (lf, rf) = data.left_right();
        let mut corners = [[0.0; 2]; 8];
        for (k, v) in self.cop_box.vertices().iter().enumerate() {
            corners[k] = lf.to_world(*v);
            corners[4 + k] = rf.to_world(*v);
        }
        let both_feet = ConvexPolygon::hull_of(&corners);
        let ux = u.rows(l.jerk_x(0), n);
        let uy = u.rows(l.jerk_y(0), n);
        for r in rows.transfer..rows.reach {
            self.values[r] = 0.0;
            self.lower[r] = f64::NEG_INFINITY;
            self.upper[r] = f64::INFINITY;
        }
        let mut transfer_used = false;
        for i in 0..n {
            let (s0, s1) = (sched.period_start(i), sched.sample(i));
            let transfer = s0 != s1;
            let fixed = |s: Support| !matches!(s, Support::Step(_));
            let use_transfer = transfer && fixed(s0) && fixed(s1) && !transfer_used && both_feet.is_some();
            transfer_used |= use_transfer;
            for k in 0..3 {
                let point = 3 * i + k;
                let zx = self.preview.cop_points.eval(point, &data.com_x, ux.as_slice());
                let zy = self.preview.cop_points.eval(point, &data.com_y, uy.as_slice());
                let inner = k < 2;
                if inner && use_transfer {
                    let hull = both_feet.as_ref().expect("checked above");
                    for e in 0..hull.edges().min(TRANSFER_EDGES) {
                        let r = rows.transfer + k * TRANSFER_EDGES + e;
                        let nrm = hull.normals[e];
                        self.values[r] = nrm[0] * zx + nrm[1] * zy;
                        self.upper[r] = hull.offsets[e];
                        if let Some(jm) = jac.as_deref_mut() {
                            for a in 0..n {
                                let w = self.preview.cop_points.jerk[(point, a)];
                                jm[(r, l.jerk_x(a))] = nrm[0] * w;
                                jm[(r, l.jerk_y(a))] = nrm[1] * w;
                            }
                        }
                    }
                }
                let support = if inner && transfer { None } else { Some(s1) };
                for e in 0..4 {
                    let r = rows.cop + 4 * point + e;
                    self.lower[r] = f64::NEG_INFINITY;
                    let Some(support) = support else {
                        self.values[r] = 0.0;
                        self.upper[r] = f64::INFINITY;
                        continue;
                    };
                    // Polygon in the world frame: normal, offset, and the foot (if a decision variable).
                    let (normal, offset, step) = match support {
                        Support::Double => (double.normals[e], double.offsets[e], None),
                        Support::Current | Support::Previous => {
                            let f = if support == Support::Current { data.support } else { data.other };
                            let nw = rotate_to_world(f.yaw, self.cop_box.normals[e]);
                            (nw, self.cop_box.offsets[e] + nw[0] * f.x + nw[1] * f.y, None)
                        }
                        Support::Step(j) => (self.cop_box.normals[e], self.cop_box.offsets[e], Some(j)),
                    };
                    match step {
                        None => {
                            self.values[r] = normal[0] * zx + normal[1] * zy;
                            self.upper[r] = offset;
                            if let Some(jm) = jac.as_deref_mut() {
                                for a in 0..n {
                                    let w = self.preview.cop_points.jerk[(point, a)];
                                    jm[(r, l.jerk_x(a))] = normal[0] * w;
                                    jm[(r, l.jerk_y(a))] = normal[1] * w;
                                }
                            }
                        }
                        Some(j) => {
                            let f = l.step(u, j);
                            let d = [zx - f.x, zy - f.y];
                            let nw = rotate_to_world(f.yaw, normal);
                            self.values[r] = nw[0] * d[0] + nw[1] * d[1];
                            self.upper[r] = offset;
                            if let Some(jm) = jac.as_deref_mut() {
                                for a in 0..n {
                                    let w = self.preview.cop_points.jerk[(point, a)];
                                    jm[(r, l.jerk_x(a))] = nw[0] * w;
                                    jm[(r, l.jerk_y(a))] = nw[1] * w;
                                }
                                jm[(r, l.step_x(j))] = -nw[0];
                                jm[(r, l.step_y(j))] = -nw[1];
                                let dr = rotate_to_local_derivative(f.yaw, d);
                                jm[(r, l.step_yaw(j))] = normal[0] * dr[0] + normal[1] * dr[1];
                            }
                        }
                    }
                }
            }
        }
        self.terminal_rows(data, u, &double, jac.as_deref_mut());
        // Reachability and orientation rows.
        let active_steps = !sched.all_double();
        for j in 0..l.nf {
            let prev = if j == 0 { data.support } else { l.step(u, j - 1) };
            let prev_side = if j == 0 { data.support_side } else { data.step_side(j - 1) };
            let f = l.step(u, j);
            let poly = match prev_side {
                Side::Left => &self.reach_left_support,
                Side::Right => &self.reach_right_support,
            };
            let d = [f.x - prev.x, f.y - prev.y];
            for e in 0..rows.reach_edges {
                let r = rows.reach + j * rows.reach_edges + e;
                let nrm = poly.normals[e];
                let nw = rotate_to_world(prev.yaw, nrm);
                self.values[r] = nw[0] * d[0] + nw[1] * d[1];
                self.lower[r] = f64::NEG_INFINITY;
                self.upper[r] = if active_steps { poly.offsets[e] } else { f64::INFINITY };
                if let Some(jm) = jac.as_deref_mut() {
                    jm[(r, l.step_x(j))] = nw[0];
                    jm[(r, l.step_y(j))] = nw[1];
                    if j > 0 {
                        jm[(r, l.step_x(j - 1))] = -nw[0];
                        jm[(r, l.step_y(j - 1))] = -nw[1];
                        let dr = rotate_to_local_derivative(prev.yaw, d);
                        jm[(r, l.step_yaw(j - 1))] = nrm[0] * dr[0] + nrm[1] * dr[1];
                    }
                }
            }
            let r = rows.yaw + j;
            let th = self.settings.reachability.theta_max;
            self.values[r] = f.yaw - prev.yaw;
            self.lower[r] = if active_steps { -th } else { f64::NEG_INFINITY };
            self.upper[r] = if active_steps { th } else { f64::INFINITY };
            if let Some(jm) = jac.as_deref_mut() {
                jm[(r, l.step_yaw(j))] = 1.0;
                if j > 0 {
                    jm[(r, l.step_yaw(j - 1))] = -1.0;
                }
            }
        }
        // Obstacle rows: |f_j - c| >= R + m for steps inside the window and not pinned.
        let margin = self.settings.obstacles.security_margin;
        for k in 0..self.settings.obstacles.max_obstacles {
            for j in 0..l.nf {
                let r = rows.obstacle + k * l.nf + j;
                self.values[r] = 0.0;
                self.lower[r] = f64::NEG_INFINITY;
                self.upper[r] = f64::INFINITY;
                let Some(ob) = data.obstacles.get(k) else { continue };
                let seen = sched.samples_in_step(j) > 0;
                let pinned = j == 0 && data.pin_first_step;
                if !seen || pinned {
                    continue;
                }
                let f = l.step(u, j);
                let (dx, dy) = (f.x - ob.x, f.y - ob.y);
                let dist = (dx * dx + dy * dy).sqrt();
                let nrm = if dist > 1e-9 {
                    [dx / dist, dy / dist]
                } else {
                    let (sx, sy) = (data.support.x - ob.x, data.support.y - ob.y);
                    let s = (sx * sx + sy * sy).sqrt().max(1e-12);
                    [sx / s, sy / s]
                };
                self.values[r] = dist;
                self.lower[r] = ob.radius + margin;
                if let Some(jm) = jac.as_deref_mut() {
                    jm[(r, l.step_x(j))] = nrm[0];
                    jm[(r, l.step_y(j))] = nrm[1];
                }
            }
        }
    }

    /// Terminal capture point rows: the DCM at the last sample (point `3N` of the CoP points) in the
    /// polygon of the last support, `n_w . (xi - f) <= b` (none with [`TerminalCapture::Off`]).
    fn terminal_rows(&mut self, data: &IterationData, u: &DVector<f64>, double: &ConvexPolygon, mut jac: Option<&mut DMatrix<f64>>) {
        let (l, n) = (self.layout, self.layout.n);
        let rows = self.rows;
        for r in rows.terminal..rows.transfer {
            self.values[r] = 0.0;
            self.lower[r] = f64::NEG_INFINITY;
            self.upper[r] = f64::INFINITY;
        }
        let (polygon, foot, step) = match (self.settings.solver.terminal_capture, data.schedule.sample(n - 1)) {
            (TerminalCapture::Off, _) => return,
            (_, Support::Double) => (*double, Pose2::new(0.0, 0.0, 0.0), None),
            (TerminalCapture::Support, Support::Current) => (self.cop_box, data.support, None),
            (TerminalCapture::Support, Support::Previous) => (self.cop_box, data.other, None),
            (TerminalCapture::Support, Support::Step(j)) => (self.cop_box, l.step(u, j), Some(j)),
        };
        let point = 3 * n;
        let xi = [
            self.preview.cop_points.eval(point, &data.com_x, u.rows(l.jerk_x(0), n).as_slice()),
            self.preview.cop_points.eval(point, &data.com_y, u.rows(l.jerk_y(0), n).as_slice()),
        ];
        let d = [xi[0] - foot.x, xi[1] - foot.y];
        for e in 0..polygon.edges().min(TERMINAL_EDGES) {
            let r = rows.terminal + e;
            let normal = polygon.normals[e];
            let nw = rotate_to_world(foot.yaw, normal);
            self.values[r] = nw[0] * d[0] + nw[1] * d[1];
            self.upper[r] = polygon.offsets[e];
            if let Some(jm) = jac.as_deref_mut() {
                for a in 0..n {
                    let w = self.preview.cop_points.jerk[(point, a)];
                    jm[(r, l.jerk_x(a))] = nw[0] * w;
                    jm[(r, l.jerk_y(a))] = nw[1] * w;
                }
                if let Some(j) = step {
                    jm[(r, l.step_x(j))] = -nw[0];
                    jm[(r, l.step_y(j))] = -nw[1];
                    let dr = rotate_to_local_derivative(foot.yaw, d);
                    jm[(r, l.step_yaw(j))] = normal[0] * dr[0] + normal[1] * dr[1];
                }
            }
        }
    }

    /// `g(u)`, `lb`, `ub` and `J(u)` of the nonlinear problem (for tests and diagnostics).
    pub fn constraints(&mut self, data: &IterationData, u: &DVector<f64>) -> (DVector<f64>, DVector<f64>, DVector<f64>, DMatrix<f64>) {
        let mut jac = DMatrix::zeros(self.rows.total, self.layout.variables());
        self.evaluate(data, u, Some(&mut jac));
        (self.values.clone(), self.lower.clone(), self.upper.clone(), jac)
    }

    /// Largest violation of the nonlinear constraints at `u` (0 when feasible).
    pub fn max_violation(&mut self, data: &IterationData, u: &DVector<f64>) -> f64 {
        self.evaluate(data, u, None);
        (0..self.rows.total)
            .map(|r| (self.lower[r] - self.values[r]).max(self.values[r] - self.upper[r]))
            .fold(0.0, f64::max)
    }

    /// The recovery QP of DESIGN.md 7.6: `qp` with two slacks `s >= 0`, each of cost
    /// `rho/2 s^2 + rho s`, that relax the rows the [`Recovery`] level allows: variable `n` the
    /// obstacles' security margins (penalty `rho_margin`), variable `n + 1` everything else
    /// (`rho`, larger: a step into the margin is better than a plan that cannot be walked). Its
    /// first `n` variables are those of `qp`; its last [`Formulation::contact_rows`] rows keep
    /// every step off the obstacles themselves (`R` plus the foot's half diagonal).
    pub fn soften(&self, qp: &QpProblem, soft: &mut QpProblem, [rho_margin, rho]: [f64; 2], level: Recovery) {
        let (n, m) = (qp.n(), qp.m());
        let (km, k) = (n, n + 1);
        soft.h.fill(0.0);
        soft.h.view_mut((0, 0), (n, n)).copy_from(&qp.h);
        soft.h[(km, km)] = rho_margin;
        soft.h[(k, k)] = rho;
        soft.g.rows_mut(0, n).copy_from(&qp.g);
        soft.g[km] = rho_margin;
        soft.g[k] = rho;
        soft.a.fill(0.0);
        soft.a.view_mut((0, 0), (m, n)).copy_from(&qp.a);
        soft.lb.rows_mut(0, m).copy_from(&qp.lb);
        soft.ub.rows_mut(0, m).copy_from(&qp.ub);
        soft.xlb.rows_mut(0, n).copy_from(&qp.xlb);
        soft.xub.rows_mut(0, n).copy_from(&qp.xub);
        for v in [km, k] {
            soft.xlb[v] = 0.0;
            soft.xub[v] = f64::INFINITY;
        }
        // Trust region on the yaws, `theta_max` (the most one step may turn), widened by what the
        // yaw rows need at `U0`: with slacks priced far above the cost, the linearised rotation is
        // otherwise exploited at full 2 theta_max. In 1-hour soaks (margin priced 1e6), 0.05 rad to
        // theta_max fell about as often (17 of 400 seeds each); wider far more (0.2 rad: 36 of 160).
        let yaw_violation = |j: usize| {
            let r = self.rows.yaw + j;
            if j < self.layout.nf { qp.lb[r].max(-qp.ub[r]).max(0.0) } else { 0.0 }
        };
        for j in 0..self.layout.nf {
            let radius = self.settings.reachability.theta_max + yaw_violation(j) + yaw_violation(j + 1);
            let v = self.layout.step_yaw(j);
            soft.xlb[v] = soft.xlb[v].max(-radius);
            soft.xub[v] = soft.xub[v].min(radius);
        }
        let rows = self.rows;
        let kinematics = level == Recovery::KeepKinematics;
        for r in 0..m {
            let hard = r < rows.cop + 12
                || (rows.transfer..rows.reach).contains(&r)
                || (rows.yaw..rows.obstacle).contains(&r)
                || (kinematics && (rows.reach..rows.yaw).contains(&r));
            let column = if kinematics && r >= rows.obstacle { km } else { k };
            soft.a[(r, column)] = if hard {
                0.0
            } else if qp.ub[r].is_finite() {
                -1.0
            } else if qp.lb[r].is_finite() {
                1.0
            } else {
                0.0
            };
        }
        let relaxed_margin = (self.settings.obstacles.security_margin - self.foot_radius).max(0.0);
        for c in 0..self.contact_rows() {
            let (r, sr) = (rows.obstacle + c, m + c);
            let active = kinematics && qp.lb[r].is_finite();
            if active {
                soft.a.view_mut((sr, 0), (1, n)).copy_from(&qp.a.view((r, 0), (1, n)));
            }
            soft.lb[sr] = if active { qp.lb[r] - relaxed_margin } else { f64::NEG_INFINITY };
            soft.ub[sr] = f64::INFINITY;
        }
        soft.hessian_version = soft.hessian_version.wrapping_add(1).max(1);
    }

    /// Rows the recovery QP adds to the problem's (one per obstacle and previewed step).
    pub fn contact_rows(&self) -> usize {
        self.rows.total - self.rows.obstacle
    }

    /// A fresh recovery QP for [`Formulation::soften`].
    pub fn new_recovery_qp(&self) -> QpProblem {
        QpProblem::new(self.layout.variables() + 2, self.rows.total + self.contact_rows())
    }

    /// A fresh QP of this problem's size.
    pub fn new_qp(&self) -> QpProblem {
        QpProblem::new(self.layout.variables(), self.rows.total)
    }
}
