//! Cached factor `J0 = L^-T` of the Hessian `H = L L'`, the starting point of every solve.

use nalgebra::DMatrix;

/// Smallest accepted Cholesky pivot relative to the largest diagonal entry of `H`.
const PIVOT_TOL: f64 = 1e-14;

/// `L^-T` (upper triangular, column-major) for one Hessian, keyed on its version and size.
#[derive(Debug, Default)]
pub(crate) struct HessianFactor {
    n: usize,
    version: Option<u64>,
    /// Diagonal of the factorised `H`, compared on every solve as a cheap stale-cache guard.
    diag: Vec<f64>,
    l: Vec<f64>,
    /// `L^-T`, `n x n` column-major.
    pub(crate) j0: Vec<f64>,
}

impl HessianFactor {
    /// True when the cached factor belongs to `h` with this version.
    fn is_current(&self, h: &DMatrix<f64>, version: u64) -> bool {
        self.version == Some(version)
            && self.n == h.nrows()
            && self.diag.iter().enumerate().all(|(i, &d)| d == h[(i, i)])
    }

    /// Forces a refactorisation on the next [`Self::update`] (keeping the buffers).
    pub(crate) fn invalidate(&mut self) {
        self.version = None;
    }

    /// Makes `j0` the factor of `h`, refactorising only when needed. False when the symmetric part
    /// of `h` is not numerically positive definite (the cache is then left invalid).
    pub(crate) fn update(&mut self, h: &DMatrix<f64>, version: u64) -> bool {
        if self.is_current(h, version) {
            return true;
        }
        self.version = None;
        let n = h.nrows();
        if self.n != n || self.l.len() != n * n {
            self.n = n;
            self.l = vec![0.0; n * n];
            self.j0 = vec![0.0; n * n];
            self.diag = vec![0.0; n];
        }
        for i in 0..n {
            self.diag[i] = h[(i, i)];
        }
        if !self.factor(h) {
            return false;
        }
        self.invert_transpose();
        self.version = Some(version);
        true
    }

    /// Lower Cholesky factor of `(H + H') / 2` into `l` (column-major, upper part zero).
    fn factor(&mut self, h: &DMatrix<f64>) -> bool {
        let n = self.n;
        let l = &mut self.l;
        let max_diag = (0..n).map(|i| h[(i, i)].abs()).fold(0.0, f64::max);
        for j in 0..n {
            for i in 0..n {
                l[j * n + i] = if i >= j { 0.5 * (h[(i, j)] + h[(j, i)]) } else { 0.0 };
            }
        }
        for j in 0..n {
            let mut d = l[j * n + j];
            for k in 0..j {
                d -= l[k * n + j] * l[k * n + j];
            }
            if !(d > PIVOT_TOL * max_diag) || !d.is_finite() {
                return false;
            }
            let d = d.sqrt();
            l[j * n + j] = d;
            for i in j + 1..n {
                let mut s = l[j * n + i];
                for k in 0..j {
                    s -= l[k * n + i] * l[k * n + j];
                }
                l[j * n + i] = s / d;
            }
        }
        true
    }

    /// `j0 = L^-T`: column `k` solves `L' y = e_k` by back substitution.
    fn invert_transpose(&mut self) {
        let n = self.n;
        let (l, j0) = (&self.l, &mut self.j0);
        j0.iter_mut().for_each(|v| *v = 0.0);
        for k in 0..n {
            let col = &mut j0[k * n..(k + 1) * n];
            col[k] = 1.0 / l[k * n + k];
            for i in (0..k).rev() {
                let li = &l[i * n..(i + 1) * n];
                let s: f64 = (i + 1..=k).map(|r| li[r] * col[r]).sum();
                col[i] = -s / li[i];
            }
        }
    }
}
