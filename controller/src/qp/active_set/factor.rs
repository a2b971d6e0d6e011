//! The Goldfarb-Idnani factorisation of the active set: `J = L^-T Q` and upper triangular `R` with
//! `J' N = [R; 0]`, where the columns of `N` are the normals of the `q` active constraints.
//! Adding a constraint is one Householder reflection, dropping one a sequence of Givens
//! rotations, both `O(n^2)`.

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
    /// Scratch, `n`.
    w: Vec<f64>,
}

/// `a'b` with four accumulators (independent chains, so that the sum vectorises).
#[inline]
pub(crate) fn dot(a: &[f64], b: &[f64]) -> f64 {
    let (a4, b4) = (a.chunks_exact(4), b.chunks_exact(4));
    let tail: f64 = a4.remainder().iter().zip(b4.remainder()).map(|(x, y)| x * y).sum();
    let mut acc = [0.0; 4];
    for (x, y) in a4.zip(b4) {
        for k in 0..4 {
            acc[k] += x[k] * y[k];
        }
    }
    (acc[0] + acc[2]) + (acc[1] + acc[3]) + tail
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
            self.w = vec![0.0; n];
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
            *dk = dot(self.col(k), v);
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
        for (k, &dk) in d.iter().enumerate().skip(self.q()) {
            if dk != 0.0 {
                for (zi, ji) in z.iter_mut().zip(self.col(k)) {
                    *zi += dk * ji;
                }
            }
        }
    }

    /// `r = R^-1 d[..q]` by back substitution, column by column.
    pub(crate) fn solve_r(&self, d: &[f64], r: &mut [f64]) {
        let (n, q) = (self.n, self.q());
        r[..q].copy_from_slice(&d[..q]);
        for i in (0..q).rev() {
            let col = &self.r[i * n..i * n + i + 1];
            let ri = r[i] / col[i];
            r[i] = ri;
            for (rk, c) in r[..i].iter_mut().zip(col) {
                *rk -= ri * c;
            }
        }
    }

    /// `v = R^-T b[..q]` by forward substitution.
    pub(crate) fn solve_rt(&self, b: &[f64], v: &mut [f64]) {
        let (n, q) = (self.n, self.q());
        for i in 0..q {
            let s = dot(&self.r[i * n..i * n + i], &v[..i]);
            v[i] = (b[i] - s) / self.r[i * n + i];
        }
    }

    /// Appends constraint `id` with multiplier `u`, given `d = J' n_id` (overwritten). The caller
    /// has checked that `d[q..]` is not negligible, i.e. `n_id` is independent of the active normals.
    ///
    /// One Householder reflection `P` with `P d[q..] = (alpha, 0, ..)` is applied to the columns
    /// `q..n` of `J` (`J2 <- J2 P`), so that column `q` of `R` is `(d[..q], alpha)`.
    pub(crate) fn add(&mut self, id: usize, u: f64, d: &mut [f64]) {
        let (n, q) = (self.n, self.q());
        let sigma = d[q..].iter().map(|v| v * v).sum::<f64>().sqrt();
        let alpha = if d[q] > 0.0 { -sigma } else { sigma };
        if q + 1 < n && sigma > 0.0 {
            // v = d[q..] - alpha e_1 (in place), 2 / v'v = 1 / (sigma |v_0|); w = J2 v.
            d[q] -= alpha;
            let beta = 1.0 / (sigma * d[q].abs());
            self.w.iter_mut().for_each(|v| *v = 0.0);
            for (k, &vk) in d.iter().enumerate().skip(q) {
                for (wi, ji) in self.w.iter_mut().zip(&self.j[k * n..(k + 1) * n]) {
                    *wi += vk * ji;
                }
            }
            for (k, &vk) in d.iter().enumerate().skip(q) {
                let f = beta * vk;
                for (ji, wi) in self.j[k * n..(k + 1) * n].iter_mut().zip(&self.w) {
                    *ji -= f * wi;
                }
            }
            d[q] = alpha;
            d[q + 1..].iter_mut().for_each(|v| *v = 0.0);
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
