//! Kajita's preview controller on the cart-table model (Kajita et al. 2003), the dynamic filter's
//! corrector: it tracks the ZMP error and its CoM output is the correction `dc`.

use super::error::FilterError;
use nalgebra::{Matrix3, Matrix4, Vector3, Vector4};

/// What happens to the preview window past the last reference sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PreviewTail {
    /// Repeat the last sample (a walk that ends standing still).
    HoldLast,
    /// Zero (an error signal that is unknown beyond the window).
    Zero,
}

/// Kajita's preview controller on the cart-table model: state `x = (c, c', c'')`, input the jerk,
/// output `z = c - h/g c''`, sampled with period `T`:
/// `u_k = -G_i sum_{i<=k} (z_i - z_ref_i) - G_x x_k - sum_{j=1}^{N} G_p(j) z_ref_{k+j}`,
/// gains from the discrete Riccati equation of the augmented (error, state increment) system
/// (Katayama 1985) with weights `Q_e` on the tracking error and `R` on the jerk increment.
#[derive(Debug, Clone)]
pub struct PreviewController {
    a: Matrix3<f64>,
    b: Vector3<f64>,
    c: Vector3<f64>,
    gi: f64,
    gx: Vector3<f64>,
    gp: Vec<f64>,
}

impl PreviewController {
    pub fn new(
        period: f64,
        com_height: f64,
        gravity: f64,
        preview: usize,
        qe: f64,
        r: f64,
    ) -> Result<Self, FilterError> {
        let t = period;
        let a = Matrix3::new(1.0, t, t * t / 2.0, 0.0, 1.0, t, 0.0, 0.0, 1.0);
        let b = Vector3::new(t * t * t / 6.0, t * t / 2.0, t);
        let c = Vector3::new(1.0, 0.0, -com_height / gravity);
        let ca = a.transpose() * c;
        let mut at = Matrix4::zeros();
        at[(0, 0)] = 1.0;
        for k in 0..3 {
            at[(0, 1 + k)] = ca[k];
            for l in 0..3 {
                at[(1 + k, 1 + l)] = a[(k, l)];
            }
        }
        let bt = Vector4::new(c.dot(&b), b[0], b[1], b[2]);
        let q = Matrix4::from_diagonal(&Vector4::new(qe, 0.0, 0.0, 0.0));
        let mut p = q;
        const MAX_IT: usize = 200_000;
        let mut converged = false;
        for _ in 0..MAX_IT {
            let pb = p * bt;
            let s = r + bt.dot(&pb);
            let next = q + at.transpose() * (p - pb * pb.transpose() / s) * at;
            let diff = (next - p).abs().max();
            p = next;
            if diff <= 1e-13 * p.abs().max() {
                converged = true;
                break;
            }
        }
        if !converged {
            return Err(FilterError::Riccati(MAX_IT));
        }
        let s = r + bt.dot(&(p * bt));
        let k = (bt.transpose() * p * at) / s;
        let gi = k[0];
        let gx = Vector3::new(k[1], k[2], k[3]);
        let ac = at - bt * k;
        let it = Vector4::new(1.0, 0.0, 0.0, 0.0);
        let mut x = -ac.transpose() * p * it;
        let mut gp = Vec::with_capacity(preview);
        gp.push(-gi);
        for _ in 1..preview {
            gp.push(bt.dot(&x) / s);
            x = ac.transpose() * x;
        }
        Ok(PreviewController { a, b, c, gi, gx, gp })
    }

    /// The error sum with which the controller, moved from `from` to state `x`, applies the same
    /// jerk (bumpless transfer).
    pub(super) fn bumpless(&self, from: &PreviewState, x: &[f64; 3]) -> f64 {
        let dx = Vector3::from(from.x) - Vector3::from(*x);
        from.sum_e + self.gx.dot(&dx) / self.gi
    }

    pub fn preview_len(&self) -> usize {
        self.gp.len()
    }

    /// Tracks `zref` from `init`; writes the controller state at every sample (before that
    /// sample's input is applied).
    pub fn track(&self, zref: &[f64], init: PreviewState, tail: PreviewTail, out: &mut [PreviewState]) {
        let n = zref.len();
        let last = match tail {
            PreviewTail::HoldLast => zref.last().copied().unwrap_or(0.0),
            PreviewTail::Zero => 0.0,
        };
        let mut x = Vector3::from(init.x);
        let mut sum_e = init.sum_e;
        for k in 0..n {
            out[k] = PreviewState { x: [x[0], x[1], x[2]], sum_e };
            sum_e += self.c.dot(&x) - zref[k];
            let mut u = -self.gi * sum_e - self.gx.dot(&x);
            for (j, g) in self.gp.iter().enumerate() {
                let i = k + 1 + j;
                u -= g * if i < n { zref[i] } else { last };
            }
            x = self.a * x + self.b * u;
        }
    }
}

/// State of a [`PreviewController`]: `x = (c, c', c'')` and the running sum of ZMP errors.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PreviewState {
    pub x: [f64; 3],
    pub sum_e: f64,
}
