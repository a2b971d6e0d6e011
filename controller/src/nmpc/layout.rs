//! Where each decision variable and each constraint row lives.
//!
//! Decision vector (eq. 6), `nv = 2N + 3 nf`: `U = [X'''(N), Fx(nf), Y'''(N), Fy(nf), Ftheta(nf)]`:
//! the CoM jerk on x over the `N` samples, the x of the `nf` previewed steps, the same on y, then
//! the steps' yaws. The constraint rows are laid out once ([`RowLayout`]); rows a given iteration
//! does not use get infinite bounds, so the QP keeps its size.

use crate::geometry::Pose2;
use nalgebra::DVector;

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
    /// First jerk variable and first step variable of axis `0` (x) or `1` (y).
    pub fn axis(&self, axis: usize) -> (usize, usize) {
        if axis == 0 {
            (self.jerk_x(0), self.step_x(0))
        } else {
            (self.jerk_y(0), self.step_y(0))
        }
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

/// Rows for one point in the hull of both feet's CoP boxes (at most 8 edges).
pub const TRANSFER_EDGES: usize = 8;
/// Rows for the terminal capture point (a CoP box or the double-support quadrilateral).
pub const TERMINAL_EDGES: usize = 4;

/// Row blocks of the constraint vector, in this order.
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

impl RowLayout {
    /// Rows for a horizon of `n` samples, `nf` previewed steps, a reachable polygon of
    /// `reach_edges` edges and at most `max_obstacles` obstacles.
    pub fn new(n: usize, nf: usize, reach_edges: usize, max_obstacles: usize) -> Self {
        let cop = 0;
        let terminal = cop + 3 * n * 4;
        let transfer = terminal + TERMINAL_EDGES;
        let reach = transfer + 2 * TRANSFER_EDGES;
        let yaw = reach + nf * reach_edges;
        let obstacle = yaw + nf;
        let total = obstacle + max_obstacles * nf;
        Self { cop, terminal, transfer, reach, yaw, obstacle, total, reach_edges }
    }

    /// The rows of the CoP points of the executed period (period 0), which no recovery relaxes.
    pub fn executed_period(&self) -> std::ops::Range<usize> {
        self.cop..self.cop + 12
    }
}
