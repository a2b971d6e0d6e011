//! Rigid transforms and the spatial-vector operations of Featherstone's algorithms, on 3-vector
//! pairs (linear part first, as Pinocchio orders them).

use nalgebra::{Matrix3, Vector3};

/// A rigid transform `aMb`: a point `x_b` in frame b is `r * x_b + p` in frame a.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Se3 {
    pub r: Matrix3<f64>,
    pub p: Vector3<f64>,
}

impl Se3 {
    pub fn identity() -> Self {
        Se3 { r: Matrix3::identity(), p: Vector3::zeros() }
    }

    pub fn new(r: Matrix3<f64>, p: Vector3<f64>) -> Self {
        Se3 { r, p }
    }

    /// URDF origin: translation `xyz`, rotation `Rz(yaw) Ry(pitch) Rx(roll)`.
    pub fn from_xyz_rpy(xyz: [f64; 3], rpy: [f64; 3]) -> Self {
        let r = rot_z(rpy[2]) * rot_y(rpy[1]) * rot_x(rpy[0]);
        Se3 { r, p: Vector3::from(xyz) }
    }

    /// `aMb * bMc = aMc`.
    pub fn compose(&self, other: &Se3) -> Se3 {
        Se3 { r: self.r * other.r, p: self.r * other.p + self.p }
    }

    pub fn inverse(&self) -> Se3 {
        let rt = self.r.transpose();
        Se3 { r: rt, p: -(rt * self.p) }
    }

    pub fn act_point(&self, x: &Vector3<f64>) -> Vector3<f64> {
        self.r * x + self.p
    }

    /// Motion vector `(v, w)` from frame b to frame a: `w_a = R w`, `v_a = R v + p x R w`.
    pub fn act_motion(&self, m: &Motion) -> Motion {
        let w = self.r * m.w;
        Motion { v: self.r * m.v + self.p.cross(&w), w }
    }

    /// Motion vector from frame a to frame b (the inverse action).
    pub fn act_inv_motion(&self, m: &Motion) -> Motion {
        let rt = self.r.transpose();
        Motion { v: rt * (m.v - self.p.cross(&m.w)), w: rt * m.w }
    }

    /// Force `(f, n)` from frame b to frame a: `f_a = R f`, `n_a = R n + p x R f`.
    pub fn act_force(&self, f: &Force) -> Force {
        let fa = self.r * f.f;
        Force { f: fa, n: self.r * f.n + self.p.cross(&fa) }
    }
}

/// Spatial motion vector (twist or spatial acceleration): linear part `v`, angular part `w`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Motion {
    pub v: Vector3<f64>,
    pub w: Vector3<f64>,
}

impl Motion {
    pub fn zero() -> Self {
        Motion { v: Vector3::zeros(), w: Vector3::zeros() }
    }

    /// Motion cross product `self x m` (Featherstone eq. 2.31).
    pub fn cross_motion(&self, m: &Motion) -> Motion {
        Motion { v: self.w.cross(&m.v) + self.v.cross(&m.w), w: self.w.cross(&m.w) }
    }

    /// Force cross product `self x* f`.
    pub fn cross_force(&self, f: &Force) -> Force {
        Force { f: self.w.cross(&f.f), n: self.w.cross(&f.n) + self.v.cross(&f.f) }
    }
}

impl std::ops::Add for Motion {
    type Output = Motion;
    fn add(self, o: Motion) -> Motion {
        Motion { v: self.v + o.v, w: self.w + o.w }
    }
}

/// Spatial force (wrench): force `f`, moment `n` about the frame origin.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Force {
    pub f: Vector3<f64>,
    pub n: Vector3<f64>,
}

impl Force {
    pub fn zero() -> Self {
        Force { f: Vector3::zeros(), n: Vector3::zeros() }
    }
}

impl std::ops::AddAssign for Force {
    fn add_assign(&mut self, o: Force) {
        self.f += o.f;
        self.n += o.n;
    }
}

/// Rigid-body inertia in a body frame: mass `m`, centre of mass `c`, rotational inertia `i_c` about
/// the centre of mass (body axes).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Inertia {
    pub m: f64,
    pub c: Vector3<f64>,
    pub i_c: Matrix3<f64>,
}

impl Inertia {
    pub fn zero() -> Self {
        Inertia { m: 0.0, c: Vector3::zeros(), i_c: Matrix3::zeros() }
    }

    /// Momentum `I v`: `h = m (v + w x c)`, `k = I_c w + c x h`.
    pub fn mul_motion(&self, m: &Motion) -> Force {
        let h = self.m * (m.v + m.w.cross(&self.c));
        Force { f: h, n: self.i_c * m.w + self.c.cross(&h) }
    }

    /// This inertia expressed in frame a, given `aMb` (b = this inertia's frame).
    pub fn transformed(&self, amb: &Se3) -> Inertia {
        Inertia { m: self.m, c: amb.act_point(&self.c), i_c: amb.r * self.i_c * amb.r.transpose() }
    }

    /// Sum of two inertias expressed in the same frame (parallel-axis theorem).
    pub fn merged(&self, o: &Inertia) -> Inertia {
        let m = self.m + o.m;
        if m <= 0.0 {
            return Inertia::zero();
        }
        let c = (self.m * self.c + o.m * o.c) / m;
        let shift = |mass: f64, d: Vector3<f64>| mass * (Matrix3::identity() * d.dot(&d) - d * d.transpose());
        let i_c = self.i_c + shift(self.m, self.c - c) + o.i_c + shift(o.m, o.c - c);
        Inertia { m, c, i_c }
    }
}

pub fn rot_x(a: f64) -> Matrix3<f64> {
    let (s, c) = a.sin_cos();
    Matrix3::new(1.0, 0.0, 0.0, 0.0, c, -s, 0.0, s, c)
}

pub fn rot_y(a: f64) -> Matrix3<f64> {
    let (s, c) = a.sin_cos();
    Matrix3::new(c, 0.0, s, 0.0, 1.0, 0.0, -s, 0.0, c)
}

pub fn rot_z(a: f64) -> Matrix3<f64> {
    let (s, c) = a.sin_cos();
    Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0)
}

pub fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

/// Rotation by angle `a` about the unit axis `u` (Rodrigues' formula).
pub fn rot_axis(u: &Vector3<f64>, a: f64) -> Matrix3<f64> {
    let (s, c) = a.sin_cos();
    let k = skew(u);
    Matrix3::identity() + s * k + (1.0 - c) * (k * k)
}

/// Rotation vector `theta u` of `r` (the SO(3) logarithm), accurate near 0 and pi.
pub fn log3(r: &Matrix3<f64>) -> Vector3<f64> {
    let cos = ((r.trace() - 1.0) * 0.5).clamp(-1.0, 1.0);
    let axis_sin = Vector3::new(r[(2, 1)] - r[(1, 2)], r[(0, 2)] - r[(2, 0)], r[(1, 0)] - r[(0, 1)]) * 0.5;
    let sin = axis_sin.norm();
    let theta = sin.atan2(cos);
    if cos > -0.99 {
        if sin < 1e-12 {
            return axis_sin;
        }
        return axis_sin * (theta / sin);
    }
    // Near pi: the axis from the symmetric part, sign from the antisymmetric part.
    let b = (r + r.transpose()) * 0.5 - Matrix3::identity() * cos;
    let mut k = 0;
    for j in 1..3 {
        if b[(j, j)] > b[(k, k)] {
            k = j;
        }
    }
    let mut u: Vector3<f64> = b.column(k).into();
    u /= u.norm();
    if u.dot(&axis_sin) < 0.0 {
        u = -u;
    }
    u * theta
}

/// Rotation matrix of the unit quaternion `(x, y, z, w)`.
pub fn quat_to_matrix(x: f64, y: f64, z: f64, w: f64) -> Matrix3<f64> {
    Matrix3::new(
        1.0 - 2.0 * (y * y + z * z),
        2.0 * (x * y - z * w),
        2.0 * (x * z + y * w),
        2.0 * (x * y + z * w),
        1.0 - 2.0 * (x * x + z * z),
        2.0 * (y * z - x * w),
        2.0 * (x * z - y * w),
        2.0 * (y * z + x * w),
        1.0 - 2.0 * (x * x + y * y),
    )
}

/// Unit quaternion `(x, y, z, w)` of a rotation matrix (Shepperd's method), with `w >= 0`.
pub fn matrix_to_quat(r: &Matrix3<f64>) -> [f64; 4] {
    let q = nalgebra::UnitQuaternion::from_rotation_matrix(&nalgebra::Rotation3::from_matrix_unchecked(*r));
    let c = q.as_ref().coords;
    let s = if c[3] < 0.0 { -1.0 } else { 1.0 };
    [s * c[0], s * c[1], s * c[2], s * c[3]]
}
