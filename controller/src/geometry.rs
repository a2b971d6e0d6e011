//! Planar geometry: foot poses, the rotation of eq. 11, convex polygons as half-planes.

use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// A foot on the ground: ankle position and yaw in the world frame.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Pose2 {
    pub x: f64,
    pub y: f64,
    pub yaw: f64,
}

impl Pose2 {
    pub const fn new(x: f64, y: f64, yaw: f64) -> Self {
        Self { x, y, yaw }
    }

    /// World point of a point given in this frame.
    pub fn to_world(&self, local: [f64; 2]) -> [f64; 2] {
        let (s, c) = self.yaw.sin_cos();
        [self.x + c * local[0] - s * local[1], self.y + s * local[0] + c * local[1]]
    }

    /// A world point in this frame: `R(yaw) (p - f)` with `R` of eq. 11.
    pub fn to_local(&self, p: [f64; 2]) -> [f64; 2] {
        rotate_to_local(self.yaw, [p[0] - self.x, p[1] - self.y])
    }

    pub fn is_finite(&self) -> bool {
        self.x.is_finite() && self.y.is_finite() && self.yaw.is_finite()
    }
}

/// `R(theta) d` with `R(theta) = [[cos, sin], [-sin, cos]]` (eq. 11): world to foot frame.
pub fn rotate_to_local(theta: f64, d: [f64; 2]) -> [f64; 2] {
    let (s, c) = theta.sin_cos();
    [c * d[0] + s * d[1], -s * d[0] + c * d[1]]
}

/// `R(theta)' n`: the world-frame normal of a foot-frame normal `n`.
pub fn rotate_to_world(theta: f64, n: [f64; 2]) -> [f64; 2] {
    let (s, c) = theta.sin_cos();
    [c * n[0] - s * n[1], s * n[0] + c * n[1]]
}

/// `dR/dtheta d`.
pub fn rotate_to_local_derivative(theta: f64, d: [f64; 2]) -> [f64; 2] {
    let (s, c) = theta.sin_cos();
    [-s * d[0] + c * d[1], -c * d[0] - s * d[1]]
}

/// `a` wrapped into `(-pi, pi]`.
pub fn wrap_angle(a: f64) -> f64 {
    let w = (a + PI).rem_euclid(2.0 * PI) - PI;
    if w <= -PI {
        w + 2.0 * PI
    } else {
        w
    }
}

/// The mean of two angles along the shorter arc between them (exactly `a + (b - a) / 2` when
/// they are less than half a turn apart, as the unwrapped yaws of two feet always are).
pub fn mean_angle(a: f64, b: f64) -> f64 {
    let d = b - a;
    let d = if d.abs() <= PI { d } else { wrap_angle(d) };
    a + d / 2.0
}

/// Which foot.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Side {
    Left,
    Right,
}

impl Side {
    pub fn other(self) -> Self {
        match self {
            Side::Left => Side::Right,
            Side::Right => Side::Left,
        }
    }

    /// +1 for left, -1 for right: the sign of the lateral offset of this foot from the other.
    pub fn sign(self) -> f64 {
        match self {
            Side::Left => 1.0,
            Side::Right => -1.0,
        }
    }

    pub fn as_str(self) -> &'static str {
        match self {
            Side::Left => "left",
            Side::Right => "right",
        }
    }
}

/// Most edges of a [`ConvexPolygon`] (fixed so that polygons live on the stack: the control loop
/// builds some every iteration and must not allocate).
pub const MAX_EDGES: usize = 8;

/// A convex polygon `{p : n_e . p <= b_e}` with unit outward normals, one row per edge
/// (`normals[..edges()]`, `offsets[..edges()]`), vertices counter-clockwise or as given.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ConvexPolygon {
    pub normals: [[f64; 2]; MAX_EDGES],
    pub offsets: [f64; MAX_EDGES],
    verts: [[f64; 2]; MAX_EDGES],
    n: usize,
}

impl ConvexPolygon {
    /// From the vertices of a convex polygon in either orientation; `None` if not strictly convex
    /// or with more than [`MAX_EDGES`] vertices.
    pub fn from_vertices(vertices: &[[f64; 2]]) -> Option<Self> {
        let n = vertices.len();
        if !(3..=MAX_EDGES).contains(&n) {
            return None;
        }
        let area2: f64 = (0..n)
            .map(|i| {
                let (a, b) = (vertices[i], vertices[(i + 1) % n]);
                a[0] * b[1] - b[0] * a[1]
            })
            .sum();
        if !area2.is_finite() || area2.abs() < 1e-12 {
            return None;
        }
        let orientation = area2.signum();
        let mut poly =
            Self { normals: [[0.0; 2]; MAX_EDGES], offsets: [0.0; MAX_EDGES], verts: [[0.0; 2]; MAX_EDGES], n };
        poly.verts[..n].copy_from_slice(vertices);
        for i in 0..n {
            let (a, b) = (vertices[i], vertices[(i + 1) % n]);
            let e = [b[0] - a[0], b[1] - a[1]];
            let len = (e[0] * e[0] + e[1] * e[1]).sqrt();
            if len < 1e-12 {
                return None;
            }
            let normal = [orientation * e[1] / len, -orientation * e[0] / len];
            poly.offsets[i] = normal[0] * a[0] + normal[1] * a[1];
            poly.normals[i] = normal;
        }
        // Strict convexity: every vertex not on an edge lies strictly inside that edge's half-plane.
        for e in 0..n {
            let (nrm, b) = (poly.normals[e], poly.offsets[e]);
            for (k, v) in vertices.iter().enumerate() {
                if k != e && k != (e + 1) % n && nrm[0] * v[0] + nrm[1] * v[1] - b > -1e-12 {
                    return None;
                }
            }
        }
        Some(poly)
    }

    /// The convex hull of at most 16 points, `None` if degenerate.
    pub fn hull_of(points: &[[f64; 2]]) -> Option<Self> {
        let mut hull = [[0.0; 2]; 2 * 16];
        let n = convex_hull(points, &mut hull);
        Self::from_vertices(&hull[..n])
    }

    /// The axis-aligned box `|x| <= hx, |y| <= hy`.
    pub fn centred_box(hx: f64, hy: f64) -> Self {
        Self::from_vertices(&[[hx, hy], [-hx, hy], [-hx, -hy], [hx, -hy]]).expect("a box with positive sides is convex")
    }

    pub fn vertices(&self) -> &[[f64; 2]] {
        &self.verts[..self.n]
    }

    /// The polygon mirrored about the x axis (y negated).
    pub fn mirrored(&self) -> Self {
        let mut v = [[0.0; 2]; MAX_EDGES];
        for (k, p) in self.vertices().iter().rev().enumerate() {
            v[k] = [p[0], -p[1]];
        }
        Self::from_vertices(&v[..self.n]).expect("the mirror of a convex polygon is convex")
    }

    pub fn edges(&self) -> usize {
        self.n
    }

    /// Largest `n_e . p - b_e` (<= 0 inside).
    pub fn signed_violation(&self, p: [f64; 2]) -> f64 {
        (0..self.n)
            .map(|e| self.normals[e][0] * p[0] + self.normals[e][1] * p[1] - self.offsets[e])
            .fold(f64::NEG_INFINITY, f64::max)
    }

    /// The polygon placed at a foot pose (vertices and half-planes in the world frame).
    pub fn placed(&self, pose: &Pose2) -> Self {
        let mut v = [[0.0; 2]; MAX_EDGES];
        for (k, p) in self.vertices().iter().enumerate() {
            v[k] = pose.to_world(*p);
        }
        Self::from_vertices(&v[..self.n]).expect("a rigid motion keeps a polygon convex")
    }
}

/// Convex hull of at most 16 points, counter-clockwise, collinear points dropped (monotone
/// chain), written into `out`; returns the number of vertices. No allocation.
pub fn convex_hull(points: &[[f64; 2]], out: &mut [[f64; 2]; 32]) -> usize {
    let mut p = [[0.0; 2]; 16];
    let mut np = 0;
    let mut sorted = [[0.0; 2]; 16];
    let m = points.len().min(16);
    sorted[..m].copy_from_slice(&points[..m]);
    sorted[..m].sort_unstable_by(|a, b| a[0].total_cmp(&b[0]).then(a[1].total_cmp(&b[1])));
    for q in &sorted[..m] {
        if np == 0 || p[np - 1] != *q {
            p[np] = *q;
            np += 1;
        }
    }
    if np < 3 {
        out[..np].copy_from_slice(&p[..np]);
        return np;
    }
    let cross = |o: [f64; 2], a: [f64; 2], b: [f64; 2]| (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0]);
    let mut k = 0;
    for pass in 0..2 {
        let start = k;
        for idx in 0..np {
            let q = if pass == 0 { p[idx] } else { p[np - 1 - idx] };
            while k >= start + 2 && cross(out[k - 2], out[k - 1], q) <= 0.0 {
                k -= 1;
            }
            out[k] = q;
            k += 1;
        }
        k -= 1;
    }
    // Drop vertices that are collinear with their neighbours to rounding (points whose x differ
    // only by rounding can leave one on an edge).
    while k > 3 {
        let collinear = (0..k).find(|&i| {
            let (a, b, c) = (out[(i + k - 1) % k], out[i], out[(i + 1) % k]);
            let scale = ((c[0] - a[0]).powi(2) + (c[1] - a[1]).powi(2)).max(1e-300);
            cross(a, b, c) <= 1e-9 * scale
        });
        let Some(i) = collinear else { break };
        out.copy_within(i + 1..k, i);
        k -= 1;
    }
    k
}

/// The double-support CoP region as a quadrilateral inside the convex hull of both feet's CoP
/// boxes: the two outer corners of each box. Fixed size (4 rows) so that the QP keeps its shape;
/// exact when the feet are side by side. `None` if the four corners are not strictly convex.
pub fn double_support_quad(support_box: &ConvexPolygon, left: &Pose2, right: &Pose2) -> Option<ConvexPolygon> {
    let (hx, hy) = (support_box.vertices()[0][0].abs(), support_box.vertices()[0][1].abs());
    let v = [right.to_world([-hx, -hy]), right.to_world([hx, -hy]), left.to_world([hx, hy]), left.to_world([-hx, hy])];
    ConvexPolygon::from_vertices(&v)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn polygon_half_planes_contain_interior_and_exclude_exterior() {
        let p = ConvexPolygon::from_vertices(&ReachDefault::V).unwrap();
        assert!(p.signed_violation([0.0, -0.3]) < 0.0);
        assert!(p.signed_violation([0.0, -0.1]) > 0.0);
        assert!(p.signed_violation([0.0, -0.45]) > 0.0);
        let m = p.mirrored();
        assert!(m.signed_violation([0.0, 0.3]) < 0.0);
        assert!(m.signed_violation([0.0, -0.3]) > 0.0);
    }

    struct ReachDefault;
    impl ReachDefault {
        const V: [[f64; 2]; 5] = [[-0.28, -0.2], [-0.2, -0.3], [0.0, -0.4], [0.2, -0.3], [0.28, -0.2]];
    }

    #[test]
    fn non_convex_is_rejected() {
        assert!(ConvexPolygon::from_vertices(&[[0.0, 0.0], [1.0, 0.0], [0.2, 0.2], [0.0, 1.0]]).is_none());
        assert!(ConvexPolygon::from_vertices(&[[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]]).is_none());
    }

    #[test]
    fn rotation_matches_eq_11() {
        let pose = Pose2::new(1.0, 2.0, 0.3);
        let w = pose.to_world([0.1, -0.2]);
        let l = pose.to_local(w);
        assert!((l[0] - 0.1).abs() < 1e-15 && (l[1] + 0.2).abs() < 1e-15);
        let d = [0.3, -0.7];
        let h = 1e-7;
        let (a, b) = (rotate_to_local(0.4 + h, d), rotate_to_local(0.4 - h, d));
        let fd = rotate_to_local_derivative(0.4, d);
        assert!(((a[0] - b[0]) / (2.0 * h) - fd[0]).abs() < 1e-8);
        assert!(((a[1] - b[1]) / (2.0 * h) - fd[1]).abs() < 1e-8);
    }

    #[test]
    fn hull_of_two_boxes() {
        let b = ConvexPolygon::centred_box(0.02, 0.02);
        let l = b.placed(&Pose2::new(0.1, 0.1, 0.0));
        let r = b.placed(&Pose2::new(0.0, -0.1, 0.0));
        let pts: Vec<_> = l.vertices().iter().chain(r.vertices()).copied().collect();
        let mut hull = [[0.0; 2]; 32];
        let k = convex_hull(&pts, &mut hull);
        assert_eq!(k, 6);
        let hull = &hull[..k];
        let quad = double_support_quad(&b, &Pose2::new(0.1, 0.1, 0.0), &Pose2::new(0.0, -0.1, 0.0)).unwrap();
        let hp = ConvexPolygon::from_vertices(hull).unwrap();
        for v in quad.vertices() {
            assert!(hp.signed_violation(*v) < 1e-12);
        }
    }
}

#[cfg(test)]
mod hull_tests {
    use super::*;

    #[test]
    fn hull_of_aligned_boxes_is_a_rectangle() {
        let b = ConvexPolygon::centred_box(0.0186, 0.019);
        let (l, r) = (b.placed(&Pose2::new(0.0, 0.299999993, 0.0)), b.placed(&Pose2::new(0.0, 0.099999993, -0.0)));
        let pts: Vec<_> = l.vertices().iter().chain(r.vertices()).copied().collect();
        let poly = ConvexPolygon::hull_of(&pts).unwrap();
        assert_eq!(poly.edges(), 4, "{poly:?}");
        assert!(poly.signed_violation([0.0, 0.2]) < 0.0);
    }
}
