//! Dynamic filter of Sec. IV (Kajita et al. 2003, "Biped walking pattern generation by using
//! preview control of zero-moment point"): whole-body IK on the 5 ms reference, multi-body ZMP by
//! RNEA, and a cart-table preview controller driven by the ZMP error `z_ref - z_mb` whose CoM
//! output `dc` corrects the reference, `c~ = c + dc` (`docs/dynamic_filter.md`).
//!
//! Horizon and preview: the filter sees one step of reference (160 samples of 5 ms, Sec. V-A),
//! and the preview controller looks 0.8 s ahead (160 samples), the same one step. Beyond the
//! window the ZMP error is unknown; it is taken as zero, so the correction relaxes to zero
//! instead of extrapolating an error nobody computed. Weights `Q_e = 1`, `R = 1e-4`: Kajita's
//! `R = 1e-6` suits a fixed reference; here the previewed error changes as the window advances (new
//! samples enter the preview), and the softer controller reacts less to that. On the test walk
//! (`tests/dynamic_filter.rs`, windows every 100 ms) `R = 1e-4` against `1e-6` gives RMS error
//! 1.07 against 1.15 mm, max 8.9 against 16.9 mm, and 1.5 against 2.6 mm RMS over the first
//! 100 ms of each window, the part the robot executes before the next window.
//!
//! The correction is one continuous signal: a call whose first sample falls on a sample of the
//! previous call's window (the NMPC advancing by 100 ms) resumes the preview controller from its
//! state there (`dc`, its rates and the error sum); otherwise, or after [`DynamicFilter::reset`],
//! it starts from `dc = 0`. Restarting from rest every window instead makes the controller kick
//! the CoM at the window start to catch up with the previewed error, which on the test walk
//! doubles the ZMP error instead of cutting it. That holds while the pattern generator keeps its
//! own state ([`Continuation::Resume`]). If it is re-initialised from the corrected state (Fig.
//! 3), its next reference already contains part of the correction, and resuming `dc` would apply
//! that part twice. With [`Continuation::Reinitialised`] a resumed window's correction starts at
//! the last corrected state less the new reference there, so that the corrected CoM goes on
//! continuously (position, velocity, acceleration), with the error sum moved so that the
//! controller's jerk goes on too (bumpless transfer); without the sum's move, or restarting from
//! `dc = 0` ([`DynamicFilter::reset`]), the controller kicks at every window and the walk of
//! `tests/online_filter.rs` diverges within 1.5 s.

pub use super::error::FilterError;
use super::preview::{PreviewController, PreviewState, PreviewTail};
use nalgebra::{DVector, Vector3};

use crate::multibody::hrp2::{self};
use crate::multibody::ik::{IkSettings, IkStatus, IkTarget, LegConfig, WholeBodyIk};
use crate::multibody::kinematics::{base_placement, Data};
use crate::multibody::model::{Model, GRAVITY};
use crate::multibody::spatial::log3;
use crate::multibody::zmp_flat_ground;

/// One 5 ms sample of the pattern generator's output.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReferenceSample {
    pub t: f64,
    pub com: [f64; 3],
    pub com_vel: [f64; 3],
    pub com_acc: [f64; 3],
    /// Reference ZMP (CoP) on the ground.
    pub zmp: [f64; 2],
    /// Sole frames as `[x, y, z, yaw]`.
    pub left_foot: [f64; 4],
    pub right_foot: [f64; 4],
}

/// How a window that resumes the previous one (its first sample on one of the previous window's)
/// continues it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Continuation {
    /// The reference is the pattern generator's own: the correction `dc` resumes.
    #[default]
    Resume,
    /// The pattern generator was re-initialised from (part of) the corrected state: `dc` takes
    /// up what the new reference does not contain of it.
    Reinitialised,
}

#[derive(Debug, Clone)]
pub struct FilterSettings {
    /// Sampling period of the reference, s.
    pub period: f64,
    /// Cart-table height `h`, m.
    pub com_height: f64,
    pub gravity: f64,
    /// Preview length of the correcting controller, samples (0.8 s: one step).
    pub preview_samples: usize,
    /// Longest reference window expected; buffers are allocated for it in `new`.
    pub horizon: usize,
    pub qe: f64,
    pub r: f64,
    /// ZMP error assumed past the end of the window.
    pub tail: PreviewTail,
    /// How consecutive windows share the correction.
    pub continuation: Continuation,
    pub legs: LegConfig,
    pub ik: IkSettings,
    /// Warm start of the first IK and the upper-body posture kept throughout; `None` uses the
    /// shipped model's nominal posture (valid only for `config/robots/hrp2.urdf`).
    pub initial_posture: Option<DVector<f64>>,
}

impl Default for FilterSettings {
    fn default() -> Self {
        FilterSettings {
            period: 0.005,
            com_height: hrp2::COM_HEIGHT,
            gravity: GRAVITY,
            preview_samples: 160,
            horizon: 160,
            qe: 1.0,
            r: 1e-4,
            tail: PreviewTail::Zero,
            continuation: Continuation::Resume,
            legs: LegConfig::hrp2(),
            ik: IkSettings::default(),
            initial_posture: None,
        }
    }
}

/// One IK that did not converge: which sample, which pass (0 = reference, 1 = corrected).
#[derive(Debug, Clone, PartialEq)]
pub struct IkFailure {
    pub sample: usize,
    pub pass: usize,
    pub status: IkStatus,
}

/// ZMP error `|z_ref - z_mb|` (Euclidean, per sample) over the window.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ZmpErrorStats {
    pub rms: f64,
    pub max: f64,
}

#[derive(Debug, Clone, Default)]
pub struct FilterOutput {
    pub corrected_com: Vec<[f64; 3]>,
    pub corrected_com_vel: Vec<[f64; 3]>,
    pub corrected_com_acc: Vec<[f64; 3]>,
    pub zmp_mb_before: Vec<[f64; 2]>,
    pub zmp_mb_after: Vec<[f64; 2]>,
    /// Whole-body trajectory of the corrected reference (Pinocchio conventions, see `Model`).
    pub q: Vec<DVector<f64>>,
    pub qdot: Vec<DVector<f64>>,
    pub qddot: Vec<DVector<f64>>,
    pub joint_names: Vec<String>,
    pub error_before: ZmpErrorStats,
    pub error_after: ZmpErrorStats,
    pub ik_failures: Vec<IkFailure>,
}

/// Per-pass trajectory buffers.
#[derive(Debug, Clone)]
struct Pass {
    q: Vec<DVector<f64>>,
    v: Vec<DVector<f64>>,
    a: Vec<DVector<f64>>,
    zmp: Vec<[f64; 2]>,
}

impl Pass {
    fn new(model: &Model, n: usize, q0: &DVector<f64>) -> Pass {
        Pass {
            q: vec![q0.clone(); n],
            v: vec![DVector::zeros(model.nv()); n],
            a: vec![DVector::zeros(model.nv()); n],
            zmp: vec![[0.0; 2]; n],
        }
    }
}

pub struct DynamicFilter {
    model: Model,
    settings: FilterSettings,
    ik: WholeBodyIk,
    data: Data,
    preview: PreviewController,
    passes: [Pass; 2],
    /// Two tangent-difference vectors for [`differentiate`].
    diffs: Vec<DVector<f64>>,
    dz: [Vec<f64>; 2],
    dc: [Vec<PreviewState>; 2],
    last_dc: [Vec<PreviewState>; 2],
    /// Corrected CoM state `(c~, c~', c~'')` per axis over the last call.
    last_com: [Vec<[f64; 3]>; 2],
    /// Times and configurations of the last call (pass 0 and pass 1), for warm starts and for
    /// the backward difference at the first sample of a resumed window.
    last_t: Vec<f64>,
    last_q: [Vec<DVector<f64>>; 2],
    posture: DVector<f64>,
}

impl DynamicFilter {
    pub fn new(model: Model, settings: FilterSettings) -> Result<Self, FilterError> {
        let posture = match &settings.initial_posture {
            Some(q) => q.clone(),
            None => hrp2::nominal_posture(&model)?,
        };
        if posture.len() != model.nq() {
            return Err(FilterError::Posture { got: posture.len(), nq: model.nq() });
        }
        let ik = WholeBodyIk::new(&model, &settings.legs, settings.ik)?;
        let preview = PreviewController::new(
            settings.period,
            settings.com_height,
            settings.gravity,
            settings.preview_samples,
            settings.qe,
            settings.r,
        )?;
        let n = settings.horizon.max(3);
        let passes = [Pass::new(&model, n, &posture), Pass::new(&model, n, &posture)];
        Ok(DynamicFilter {
            data: Data::new(&model),
            diffs: vec![DVector::zeros(model.nv()); 2],
            dz: [vec![0.0; n], vec![0.0; n]],
            dc: [vec![PreviewState::default(); n], vec![PreviewState::default(); n]],
            last_dc: [vec![PreviewState::default(); n], vec![PreviewState::default(); n]],
            last_com: [vec![[0.0; 3]; n], vec![[0.0; 3]; n]],
            last_t: Vec::with_capacity(n),
            last_q: [vec![posture.clone(); n], vec![posture.clone(); n]],
            passes,
            preview,
            ik,
            model,
            settings,
            posture,
        })
    }

    pub fn model(&self) -> &Model {
        &self.model
    }

    pub fn settings(&self) -> &FilterSettings {
        &self.settings
    }

    /// Filters one window of reference; allocates the output.
    pub fn filter(&mut self, reference: &[ReferenceSample]) -> Result<FilterOutput, FilterError> {
        let mut out = FilterOutput::default();
        self.filter_into(reference, &mut out)?;
        Ok(out)
    }

    /// Filters one window into `out`, reusing its buffers.
    pub fn filter_into(&mut self, reference: &[ReferenceSample], out: &mut FilterOutput) -> Result<(), FilterError> {
        let n = reference.len();
        if n < 3 {
            return Err(FilterError::TooShort(n));
        }
        self.reserve(n);
        out.ik_failures.clear();
        out.ik_failures.reserve(2 * n);
        let warm = self.warm_start(reference[0].t);
        let resume = warm.filter(|&i| (self.last_t[i] - reference[0].t).abs() < 0.5 * self.settings.period);
        self.pass(0, reference, warm, resume, &mut out.ik_failures);
        for axis in 0..2 {
            for ((dz, s), z) in self.dz[axis].iter_mut().zip(reference).zip(&self.passes[0].zmp) {
                *dz = s.zmp[axis] - z[axis];
            }
            let init = match (resume, self.settings.continuation) {
                (Some(i), Continuation::Resume) => self.last_dc[axis][i],
                (Some(i), Continuation::Reinitialised) => {
                    let (c, s, last) = (self.last_com[axis][i], &reference[0], self.last_dc[axis][i]);
                    let x = [c[0] - s.com[axis], c[1] - s.com_vel[axis], c[2] - s.com_acc[axis]];
                    PreviewState { x, sum_e: self.preview.bumpless(&last, &x) }
                }
                (None, _) => PreviewState::default(),
            };
            self.preview.track(&self.dz[axis][..n], init, self.settings.tail, &mut self.dc[axis][..n]);
        }
        self.pass(1, reference, None, resume, &mut out.ik_failures);
        self.write_output(reference, out);
        self.last_t.clear();
        self.last_t.extend(reference.iter().map(|s| s.t));
        for (last, pass) in self.last_q.iter_mut().zip(&self.passes) {
            for (l, q) in last.iter_mut().zip(&pass.q[..n]) {
                l.copy_from(q);
            }
        }
        for axis in 0..2 {
            let (src, dst) = (&self.dc[axis], &mut self.last_dc[axis]);
            dst[..n].copy_from_slice(&src[..n]);
            for ((c, s), d) in self.last_com[axis].iter_mut().zip(reference).zip(src) {
                *c = [s.com[axis] + d.x[0], s.com_vel[axis] + d.x[1], s.com_acc[axis] + d.x[2]];
            }
        }
        Ok(())
    }

    /// Forgets the previous call: the next window starts from `dc = 0` and the nominal posture.
    pub fn reset(&mut self) {
        self.last_t.clear();
    }

    fn reserve(&mut self, n: usize) {
        let nv = self.model.nv();
        for p in &mut self.passes {
            while p.q.len() < n {
                p.q.push(self.posture.clone());
                p.v.push(DVector::zeros(nv));
                p.a.push(DVector::zeros(nv));
                p.zmp.push([0.0; 2]);
            }
        }
        for last in &mut self.last_q {
            while last.len() < n {
                last.push(self.posture.clone());
            }
        }
        for axis in 0..2 {
            // Grow only: the last call's `last_dc` must stay indexable by the last call's samples.
            let len = self.dz[axis].len().max(n);
            self.dz[axis].resize(len, 0.0);
            self.dc[axis].resize(len, PreviewState::default());
            self.last_dc[axis].resize(len, PreviewState::default());
            self.last_com[axis].resize(len, [0.0; 3]);
        }
    }

    /// Index into the last call's trajectory nearest to time `t`, if any.
    fn warm_start(&self, t: f64) -> Option<usize> {
        (0..self.last_t.len()).min_by(|&i, &j| (self.last_t[i] - t).abs().total_cmp(&(self.last_t[j] - t).abs()))
    }

    /// IK over the window (pass 0 warm-started by extrapolating the two previous samples, pass 1
    /// with the CoM corrected by `dc` from pass 0's solution), then finite differences (central
    /// at the first sample too when the window resumes the last one at its sample `resume`) and
    /// RNEA.
    fn pass(
        &mut self,
        p: usize,
        reference: &[ReferenceSample],
        warm: Option<usize>,
        resume: Option<usize>,
        failures: &mut Vec<IkFailure>,
    ) {
        let n = reference.len();
        let [p0, p1] = &mut self.passes;
        for (k, s) in reference.iter().enumerate() {
            let mut com = s.com;
            let q = if p == 0 {
                if k == 0 {
                    p0.q[0].copy_from(warm.map_or(&self.posture, |i| &self.last_q[1][i]));
                } else {
                    let (before, after) = p0.q.split_at_mut(k);
                    after[0].copy_from(&before[k - 1]);
                    if k >= 2 {
                        // Linear extrapolation from the two previous solutions.
                        after[0] *= 2.0;
                        after[0] -= &before[k - 2];
                        let norm = after[0].rows(3, 4).norm();
                        after[0].rows_mut(3, 4).unscale_mut(norm);
                    }
                }
                &mut p0.q[k]
            } else {
                com[0] += self.dc[0][k].x[0];
                com[1] += self.dc[1][k].x[0];
                p1.q[k].copy_from(&p0.q[k]);
                &mut p1.q[k]
            };
            let target = IkTarget::new(com, s.left_foot, s.right_foot);
            let status = self.ik.solve(&self.model, &target, q);
            if !status.is_converged() {
                failures.push(IkFailure { sample: k, pass: p, status });
            }
        }
        let pass = &mut self.passes[p];
        // Pass 1 continues the last corrected trajectory; pass 0 the last reference, unless the
        // pattern generator was re-initialised (then it continues neither exactly).
        let continues = p == 1 || self.settings.continuation == Continuation::Resume;
        let before = resume.filter(|&i| i > 0 && continues).map(|i| &self.last_q[p][i - 1]);
        differentiate(&pass.q[..n], before, self.settings.period, &mut self.diffs, &mut pass.v, &mut pass.a);
        for k in 0..n {
            pass.zmp[k] = zmp_flat_ground(&self.model, &mut self.data, &pass.q[k], &pass.v[k], &pass.a[k]).zmp;
        }
    }

    fn write_output(&self, reference: &[ReferenceSample], out: &mut FilterOutput) {
        let n = reference.len();
        out.corrected_com.clear();
        out.corrected_com_vel.clear();
        out.corrected_com_acc.clear();
        for (k, s) in reference.iter().enumerate() {
            let (dx, dy) = (self.dc[0][k].x, self.dc[1][k].x);
            out.corrected_com.push([s.com[0] + dx[0], s.com[1] + dy[0], s.com[2]]);
            out.corrected_com_vel.push([s.com_vel[0] + dx[1], s.com_vel[1] + dy[1], s.com_vel[2]]);
            out.corrected_com_acc.push([s.com_acc[0] + dx[2], s.com_acc[1] + dy[2], s.com_acc[2]]);
        }
        let [p0, p1] = &self.passes;
        out.zmp_mb_before.clear();
        out.zmp_mb_before.extend_from_slice(&p0.zmp[..n]);
        out.zmp_mb_after.clear();
        out.zmp_mb_after.extend_from_slice(&p1.zmp[..n]);
        copy_vectors(&p1.q[..n], &mut out.q);
        copy_vectors(&p1.v[..n], &mut out.qdot);
        copy_vectors(&p1.a[..n], &mut out.qddot);
        if out.joint_names.is_empty() {
            out.joint_names = self.model.joint_names();
        }
        out.error_before = zmp_error(reference, &p0.zmp[..n]);
        out.error_after = zmp_error(reference, &p1.zmp[..n]);
    }
}

fn copy_vectors(src: &[DVector<f64>], dst: &mut Vec<DVector<f64>>) {
    dst.truncate(src.len());
    for (k, s) in src.iter().enumerate() {
        if k < dst.len() {
            dst[k].copy_from(s);
        } else {
            dst.push(s.clone());
        }
    }
}

/// RMS and maximum of `|z_ref - z_mb|` over the window.
pub fn zmp_error(reference: &[ReferenceSample], zmp: &[[f64; 2]]) -> ZmpErrorStats {
    let mut sum = 0.0;
    let mut max: f64 = 0.0;
    for (s, z) in reference.iter().zip(zmp) {
        let e2 = (s.zmp[0] - z[0]).powi(2) + (s.zmp[1] - z[1]).powi(2);
        sum += e2;
        max = max.max(e2.sqrt());
    }
    ZmpErrorStats { rms: (sum / reference.len().max(1) as f64).sqrt(), max }
}

/// Tangent difference `q1 - q0` (per unit of time `dt`): `[R0^T (p1 - p0), log(R0^T R1), theta1 -
/// theta0] / dt`, the base on SO(3) x R^3 in the base frame of `q0` (Pinocchio's `v` layout).
pub fn difference(q0: &DVector<f64>, q1: &DVector<f64>, dt: f64, out: &mut DVector<f64>) {
    let (b0, b1) = (base_placement(q0), base_placement(q1));
    let dp = b0.r.transpose() * (b1.p - b0.p);
    let dw = log3(&(b0.r.transpose() * b1.r));
    for k in 0..3 {
        out[k] = dp[k] / dt;
        out[3 + k] = dw[k] / dt;
    }
    for k in 6..out.len() {
        out[k] = (q1[k + 1] - q0[k + 1]) / dt;
    }
}

/// Velocities and accelerations of a sampled trajectory by central differences in the frame of
/// each sample: with `f_k = (q_{k+1} - q_k) / T` and `b_k = (q_{k-1} - q_k) / T` (both
/// [`difference`]s taken at `q_k`), `v_k = (f_k - b_k) / 2`, `a_k = (f_k + b_k) / T`, and the base's
/// linear acceleration, being the derivative of `R^T p'`, gets `- w x v_lin`. `before` is the
/// sample preceding `q[0]`, if known; without it `a_0 = a_1` and `v_0 = f_0 - a_0 T / 2`. At the
/// end `a_{n-1} = a_{n-2}`, `v_{n-1} = -b_{n-1} + a_{n-1} T / 2`. `scratch` holds two vectors.
pub fn differentiate(
    q: &[DVector<f64>],
    before: Option<&DVector<f64>>,
    period: f64,
    scratch: &mut [DVector<f64>],
    v: &mut [DVector<f64>],
    a: &mut [DVector<f64>],
) {
    let n = q.len();
    let (head, tail) = scratch.split_at_mut(1);
    let (fwd, bwd) = (&mut head[0], &mut tail[0]);
    let first = if before.is_some() { 0 } else { 1 };
    for k in first..n - 1 {
        let prev = if k == 0 { before.expect("first = 0 only with a predecessor") } else { &q[k - 1] };
        difference(&q[k], &q[k + 1], period, fwd);
        difference(&q[k], prev, period, bwd);
        for i in 0..fwd.len() {
            v[k][i] = 0.5 * (fwd[i] - bwd[i]);
            a[k][i] = (fwd[i] + bwd[i]) / period;
        }
        let w = Vector3::new(v[k][3], v[k][4], v[k][5]);
        let coriolis = w.cross(&Vector3::new(v[k][0], v[k][1], v[k][2]));
        for i in 0..3 {
            a[k][i] -= coriolis[i];
        }
    }
    if before.is_none() {
        let (a0, rest) = a.split_at_mut(1);
        a0[0].copy_from(&rest[0]);
        difference(&q[0], &q[1], period, fwd);
        for i in 0..fwd.len() {
            v[0][i] = fwd[i] - 0.5 * period * a[0][i];
        }
    }
    let (rest, last) = a.split_at_mut(n - 1);
    last[0].copy_from(&rest[n - 2]);
    difference(&q[n - 1], &q[n - 2], period, bwd);
    for i in 0..bwd.len() {
        v[n - 1][i] = -bwd[i] + 0.5 * period * a[n - 1][i];
    }
}
