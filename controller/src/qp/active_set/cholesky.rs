//! Cached factors `J0 = L^-T` of Hessians `H = L L'`, the starting point of every solve.
//!
//! The NMPC's Hessian follows the support schedule, so it cycles through a handful of matrices
//! (one per remaining-sample count), each with a new `hessian_version`. The cache therefore keeps
//! several factors: a solve whose version matches the factor in use (and whose diagonal matches,
//! a cheap stale-cache guard) reuses it; otherwise `H` is looked up by content (a fingerprint, then
//! an exact comparison) before it is factorised into the least recently used slot.

use super::factor::dot;
use nalgebra::DMatrix;

/// Smallest accepted Cholesky pivot relative to the largest diagonal entry of `H`.
const PIVOT_TOL: f64 = 1e-14;
/// Number of cached factors.
pub(crate) const CACHE_SLOTS: usize = 16;

/// One cached factor.
#[derive(Debug, Default)]
struct Slot {
    /// `Some` when the slot holds the factor of `h`.
    version: Option<u64>,
    fingerprint: f64,
    last_used: u64,
    /// Copy of the factorised `H` (column-major).
    h: Vec<f64>,
    /// `L^-T`, `n x n` column-major, upper triangular.
    j0: Vec<f64>,
}

#[derive(Debug, Default)]
pub(crate) struct HessianCache {
    n: usize,
    slots: Vec<Slot>,
    current: usize,
    clock: u64,
    /// Cholesky factor workspace.
    l: Vec<f64>,
}

/// A deterministic weighted sum of the entries: equal matrices have equal fingerprints.
fn fingerprint(h: &[f64]) -> f64 {
    const W: [f64; 4] = [1.0, 1.25, 1.5, 1.75];
    let chunks = h.chunks_exact(4);
    let tail: f64 = chunks.remainder().iter().sum();
    let mut acc = [0.0; 4];
    for c in chunks {
        for k in 0..4 {
            acc[k] += W[k] * c[k];
        }
    }
    acc.iter().sum::<f64>() + tail
}

impl HessianCache {
    /// `L^-T` of the Hessian of the last successful [`Self::update`].
    pub(crate) fn j0(&self) -> &[f64] {
        &self.slots[self.current].j0
    }

    /// Forgets every factor (keeping the buffers).
    pub(crate) fn invalidate(&mut self) {
        self.slots.iter_mut().for_each(|s| s.version = None);
    }

    /// Makes [`Self::j0`] the factor of `h`, factorising only when no slot holds it. False when
    /// the symmetric part of `h` is not numerically positive definite.
    pub(crate) fn update(&mut self, h: &DMatrix<f64>, version: u64) -> bool {
        let n = h.nrows();
        if self.n != n || self.slots.is_empty() {
            self.n = n;
            self.slots = (0..CACHE_SLOTS)
                .map(|_| Slot { h: vec![0.0; n * n], j0: vec![0.0; n * n], ..Slot::default() })
                .collect();
            self.l = vec![0.0; n * n];
        }
        self.clock += 1;
        let hs = h.as_slice();
        let cur = &self.slots[self.current];
        if cur.version == Some(version) && (0..n).all(|i| cur.h[i * n + i] == hs[i * n + i]) {
            self.slots[self.current].last_used = self.clock;
            return true;
        }
        let fp = fingerprint(hs);
        if let Some(k) = self.slots.iter().position(|s| s.version.is_some() && s.fingerprint == fp && s.h == hs) {
            self.current = k;
            self.slots[k].version = Some(version);
            self.slots[k].last_used = self.clock;
            return true;
        }
        let k =
            (0..CACHE_SLOTS).min_by_key(|&k| (self.slots[k].version.is_some(), self.slots[k].last_used)).unwrap_or(0);
        self.current = k;
        let slot = &mut self.slots[k];
        slot.version = None;
        if !cholesky(h, &mut self.l) {
            return false;
        }
        invert_transpose(n, &self.l, &mut slot.j0);
        slot.h.copy_from_slice(hs);
        slot.fingerprint = fp;
        slot.version = Some(version);
        slot.last_used = self.clock;
        true
    }
}

/// Lower Cholesky factor of `(H + H') / 2` into `l` (column-major, upper part zero), by columns:
/// scale column `j`, then subtract its outer product from the trailing columns.
fn cholesky(h: &DMatrix<f64>, l: &mut [f64]) -> bool {
    let n = h.nrows();
    let max_diag = (0..n).map(|i| h[(i, i)].abs()).fold(0.0, f64::max);
    for j in 0..n {
        for i in 0..n {
            l[j * n + i] = if i >= j { 0.5 * (h[(i, j)] + h[(j, i)]) } else { 0.0 };
        }
    }
    for j in 0..n {
        let d = l[j * n + j];
        if !(d.is_finite() && d > PIVOT_TOL * max_diag) {
            return false;
        }
        let d = d.sqrt();
        let (head, tail) = l.split_at_mut((j + 1) * n);
        let col = &mut head[j * n..];
        col[j] = d;
        col[j + 1..].iter_mut().for_each(|v| *v /= d);
        for k in j + 1..n {
            let f = col[k];
            let target = &mut tail[(k - j - 1) * n..(k - j) * n];
            for (t, c) in target[k..].iter_mut().zip(&col[k..]) {
                *t -= f * c;
            }
        }
    }
    true
}

/// `j0 = L^-T`: column `k` solves `L' y = e_k` by back substitution.
fn invert_transpose(n: usize, l: &[f64], j0: &mut [f64]) {
    j0.iter_mut().for_each(|v| *v = 0.0);
    for k in 0..n {
        let col = &mut j0[k * n..(k + 1) * n];
        col[k] = 1.0 / l[k * n + k];
        for i in (0..k).rev() {
            let li = &l[i * n..(i + 1) * n];
            col[i] = -dot(&li[i + 1..=k], &col[i + 1..=k]) / li[i];
        }
    }
}
