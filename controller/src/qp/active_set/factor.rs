//! The Goldfarb-Idnani factorisation of the active set: `J = L^-T Q` and upper triangular `R` with
//! `J' N = [R; 0]`, where the columns of `N` are the normals of the `q` active constraints.
//! Adding or dropping a constraint is a sequence of Givens rotations, `O(n^2)`.

/// `J`, `R`, the active constraint ids and their multipliers, all preallocated for `n` variables.
#[derive(Debug, Default)]
pub(crate) struct ActiveFactor {
    n: usize,
    /// `n x n` column-major; columns `0..q` span the active normals (in the `H` metric).
    pub(crate) j: Vec<f64>,
    /// `n x n` column-major upper triangular; the leading `q x q` block is in use.
    r: Vec<f64>,
    /// Active constraint ids, in the order of the columns of `R`.
    pub(crate) ids: Vec<usize>,
    /// Multipliers of the active constraints (`>= 0` for inequalities).
    pub(crate) u: Vec<f64>,
}

/// A rotation `(c, s)` with `[c s; -s c] [a; b] = [h; 0]`.
#[inline]
fn givens(a: f64, b: f64) -> (f64, f64, f64) {
    if b == 0.0 {
        return (1.0, 0.0, a);
    }
    let h = a.hypot(b);
    (a / h, b / h, h)
}

/// Rotates two columns in place: `(x, y) <- (c x + s y, -s x + c y)`.
#[inline]
fn rotate(x: &mut [f64], y: &mut [f64], c: f64, s: f64) {
    for (xi, yi) in x.iter_mut().zip(y.iter_mut()) {
        let (a, b) = (*xi, *yi);
        *xi = c * a + s * b;
        *yi = c * b - s * a;
    }
}

impl ActiveFactor {
    /// Sizes the buffers for `n` variables (allocates only when `n` changes).
    pub(crate) fn resize(&mut self, n: usize) {
        if self.n != n || self.j.len() != n * n {
            self.n = n;
            self.j = vec![0.0; n * n];
            self.r = vec![0.0; n * n];
            self.ids = Vec::with_capacity(n);
            self.u = Vec::with_capacity(n);
        }
    }

    /// Empties the active set: `J = L^-T`.
    pub(crate) fn reset(&mut self, j0: &[f64]) {
        self.j.copy_from_slice(j0);
        self.ids.clear();
        self.u.clear();
    }

    pub(crate) fn q(&self) -> usize {
        self.ids.len()
    }

    /// Column `k` of `J`.
    #[inline]
    pub(crate) fn col(&self, k: usize) -> &[f64] {
        &self.j[k * self.n..(k + 1) * self.n]
    }

    /// `d = J' v`.
    pub(crate) fn jt_times(&self, v: &[f64], d: &mut [f64]) {
        for (k, dk) in d.iter_mut().enumerate() {
            *dk = self.col(k).iter().zip(v).map(|(a, b)| a * b).sum();
        }
    }

    /// `d = J' (sign e_i)`: row `i` of `J`, for a bound on `x_i`.
    pub(crate) fn jt_unit(&self, i: usize, sign: f64, d: &mut [f64]) {
        for (k, dk) in d.iter_mut().enumerate() {
            *dk = sign * self.j[k * self.n + i];
        }
    }

    /// `z = J2 d2 = sum_{k >= q} d_k J_k`, the primal step direction.
    pub(crate) fn null_space_step(&self, d: &[f64], z: &mut [f64]) {
        z.iter_mut().for_each(|v| *v = 0.0);
        for k in self.q()..self.n {
            let dk = d[k];
            if dk != 0.0 {
                for (zi, ji) in z.iter_mut().zip(self.col(k)) {
                    *zi += dk * ji;
                }
            }
        }
    }

    /// `r = R^-1 d[..q]` by back substitution.
    pub(crate) fn solve_r(&self, d: &[f64], r: &mut [f64]) {
        let (n, q) = (self.n, self.q());
        for i in (0..q).rev() {
            let mut s = d[i];
            for k in i + 1..q {
                s -= self.r[k * n + i] * r[k];
            }
            r[i] = s / self.r[i * n + i];
        }
    }

    /// `v = R^-T b[..q]` by forward substitution.
    pub(crate) fn solve_rt(&self, b: &[f64], v: &mut [f64]) {
        let (n, q) = (self.n, self.q());
        for i in 0..q {
            let col = &self.r[i * n..i * n + i];
            let s: f64 = col.iter().zip(&v[..i]).map(|(a, b)| a * b).sum();
            v[i] = (b[i] - s) / self.r[i * n + i];
        }
    }

    /// Appends constraint `id` with multiplier `u`, given `d = J' n_id` (overwritten). The caller
    /// has checked that `d[q..]` is not negligible, i.e. `n_id` is independent of the active normals.
    pub(crate) fn add(&mut self, id: usize, u: f64, d: &mut [f64]) {
        let (n, q) = (self.n, self.q());
        for k in (q + 1..n).rev() {
            if d[k] == 0.0 {
                continue;
            }
            let (c, s, h) = givens(d[k - 1], d[k]);
            d[k - 1] = h;
            d[k] = 0.0;
            let (left, right) = self.j.split_at_mut(k * n);
            rotate(&mut left[(k - 1) * n..], &mut right[..n], c, s);
        }
        self.r[q * n..q * n + q + 1].copy_from_slice(&d[..q + 1]);
        self.ids.push(id);
        self.u.push(u);
    }

    /// Removes the active constraint at position `pos`, restoring `R` to triangular form.
    pub(crate) fn drop(&mut self, pos: usize) {
        let (n, q) = (self.n, self.q());
        for k in pos..q - 1 {
            self.r.copy_within((k + 1) * n..(k + 1) * n + k + 2, k * n);
        }
        for k in pos..q - 1 {
            let (c, s, h) = givens(self.r[k * n + k], self.r[k * n + k + 1]);
            self.r[k * n + k] = h;
            self.r[k * n + k + 1] = 0.0;
            for l in k + 1..q - 1 {
                let (a, b) = (self.r[l * n + k], self.r[l * n + k + 1]);
                self.r[l * n + k] = c * a + s * b;
                self.r[l * n + k + 1] = c * b - s * a;
            }
            let (left, right) = self.j.split_at_mut((k + 1) * n);
            rotate(&mut left[k * n..], &mut right[..n], c, s);
        }
        self.ids.remove(pos);
        self.u.remove(pos);
    }
}
