//! The recording of a run with the dynamic filter online: reference and multi-body ZMP, the
//! corrected CoM and the whole-body trajectory.

use crate::filter::{FilterOutput, ReferenceSample};
use crate::multibody::Model;
use serde::Serialize;

/// A run with the dynamic filter of Sec. IV online: per 5 ms sample, the reference ZMP, the
/// multi-body ZMP before and after correction, the corrected CoM and the whole-body trajectory.
#[derive(Debug, Clone, Default)]
pub struct FilteredRun {
    pub t: Vec<f64>,
    pub zmp_ref: Vec<[f64; 2]>,
    pub zmp_before: Vec<[f64; 2]>,
    pub zmp_after: Vec<[f64; 2]>,
    pub corrected_com: Vec<[f64; 3]>,
    pub q: Vec<nalgebra::DVector<f64>>,
    pub qdot: Vec<nalgebra::DVector<f64>>,
    pub joint_names: Vec<String>,
    pub error_before: ZmpError,
    pub error_after: ZmpError,
    pub ik_failures: usize,
    /// The first IK failure kept, for the report.
    pub first_ik_failure: Option<String>,
}

/// RMS and largest distance between the reference ZMP and the multi-body ZMP (m).
#[derive(Debug, Clone, Copy, Default, Serialize)]
pub struct ZmpError {
    pub rms: f64,
    pub max: f64,
}

pub(super) fn zmp_error(a: &[[f64; 2]], b: &[[f64; 2]]) -> ZmpError {
    let d: Vec<f64> = a.iter().zip(b).map(|(p, q)| (p[0] - q[0]).hypot(p[1] - q[1])).collect();
    let n = d.len().max(1) as f64;
    ZmpError { rms: (d.iter().map(|x| x * x).sum::<f64>() / n).sqrt(), max: d.iter().copied().fold(0.0, f64::max) }
}

impl FilteredRun {
    /// Appends the first `kept` samples of one filtered window.
    pub(super) fn record(&mut self, reference: &[ReferenceSample], out: &FilterOutput, kept: usize, model: &Model) {
        let kept = kept.min(reference.len());
        for fail in out.ik_failures.iter().filter(|f| f.sample < kept) {
            self.ik_failures += 1;
            if self.first_ik_failure.is_none() {
                let joint = fail.status.joint_name(model).map(|j| format!(" at {j}")).unwrap_or_default();
                self.first_ik_failure = Some(format!(
                    "t = {:.3} s, pass {}: {:?}{joint}",
                    reference[fail.sample].t, fail.pass, fail.status
                ));
            }
        }
        for (i, r) in reference.iter().enumerate().take(kept) {
            self.t.push(r.t);
            self.zmp_ref.push(r.zmp);
            self.zmp_before.push(out.zmp_mb_before[i]);
            self.zmp_after.push(out.zmp_mb_after[i]);
            self.corrected_com.push(out.corrected_com[i]);
            self.q.push(out.q[i].clone());
            self.qdot.push(out.qdot[i].clone());
        }
        if self.joint_names.is_empty() {
            self.joint_names = out.joint_names.clone();
        }
    }
}
