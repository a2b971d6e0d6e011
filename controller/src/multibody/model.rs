//! Kinematic tree of a URDF robot on a free-flyer base.
//!
//! Conventions are Pinocchio's: `q = [p (world), quaternion (x, y, z, w), joint angles]`
//! (`nq = 7 + n`), `v = [v_lin, w (both in the base frame), joint rates]` (`nv = 6 + n`).
//! Body 0 is the URDF root link; every revolute or continuous joint starts a new body; links
//! attached by fixed joints are merged into their parent body (inertia summed) and kept as frames.

use std::collections::HashMap;

use nalgebra::{DVector, Matrix3, Vector3};
use thiserror::Error;

use super::spatial::{Inertia, Se3};

/// Standard gravity used by the dynamics (Pinocchio's default), m/s^2.
pub const GRAVITY: f64 = 9.81;

#[derive(Debug, Error)]
pub enum ModelError {
    #[error("URDF parse error: {0}")]
    Urdf(String),
    #[error("URDF has {0} root links (links that are no joint's child); expected exactly one")]
    Roots(usize),
    #[error("joint `{joint}` has type {kind}, which the model does not support (revolute, continuous, fixed only)")]
    UnsupportedJoint { joint: String, kind: String },
    #[error("joint `{0}` has a zero axis")]
    ZeroAxis(String),
    #[error("joint `{joint}` refers to unknown link `{link}`")]
    UnknownLink { joint: String, link: String },
}

/// One rigid body: the base (no joint) or the subtree of links moved by one revolute joint.
#[derive(Debug, Clone)]
pub struct Body {
    /// URDF link that carries the joint frame (the joint's child link).
    pub link: String,
    /// Revolute joint moving this body; `None` for the free-flyer base.
    pub joint: Option<RevoluteJoint>,
    /// Parent body index (0 for children of the base; unused for the base itself).
    pub parent: usize,
    /// Joint frame in the parent body frame at zero angle (`parentMjoint`).
    pub placement: Se3,
    /// Inertia of the body and of every link merged into it, in the body frame.
    pub inertia: Inertia,
}

#[derive(Debug, Clone)]
pub struct RevoluteJoint {
    pub name: String,
    /// Unit rotation axis in the joint frame.
    pub axis: Vector3<f64>,
    pub lower: f64,
    pub upper: f64,
}

/// A named frame rigidly attached to a body (one per URDF link).
#[derive(Debug, Clone)]
pub struct Frame {
    pub name: String,
    pub body: usize,
    /// Frame in its body frame (`bodyMframe`).
    pub placement: Se3,
}

#[derive(Debug, Clone)]
pub struct Model {
    pub name: String,
    /// Bodies in topological order: a parent always precedes its children; `bodies[0]` is the base.
    pub bodies: Vec<Body>,
    pub frames: Vec<Frame>,
    pub total_mass: f64,
    pub gravity: f64,
}

impl Model {
    /// Builds the tree from URDF text. Mimic tags are ignored (every revolute joint is independent,
    /// as in Pinocchio's default URDF parser).
    pub fn from_urdf_str(urdf: &str) -> Result<Model, ModelError> {
        let robot = urdf_rs::read_from_string(urdf).map_err(|e| ModelError::Urdf(e.to_string()))?;
        let links: HashMap<&str, &urdf_rs::Link> = robot.links.iter().map(|l| (l.name.as_str(), l)).collect();
        let mut children: HashMap<&str, Vec<&urdf_rs::Joint>> = HashMap::new();
        for j in &robot.joints {
            for l in [&j.parent.link, &j.child.link] {
                if !links.contains_key(l.as_str()) {
                    return Err(ModelError::UnknownLink { joint: j.name.clone(), link: l.clone() });
                }
            }
            children.entry(j.parent.link.as_str()).or_default().push(j);
        }
        let roots: Vec<&str> = robot
            .links
            .iter()
            .map(|l| l.name.as_str())
            .filter(|l| !robot.joints.iter().any(|j| j.child.link == *l))
            .collect();
        if roots.len() != 1 {
            return Err(ModelError::Roots(roots.len()));
        }
        let root = roots[0];
        let mut model = Model {
            name: robot.name.clone(),
            bodies: vec![Body {
                link: root.to_string(),
                joint: None,
                parent: 0,
                placement: Se3::identity(),
                inertia: Inertia::zero(),
            }],
            frames: Vec::new(),
            total_mass: 0.0,
            gravity: GRAVITY,
        };
        // Depth-first walk; each stack entry is (link, body, bodyMlink).
        let mut stack = vec![(root, 0usize, Se3::identity())];
        while let Some((link, body, b_m_l)) = stack.pop() {
            let inertia = link_inertia(links[link]).transformed(&b_m_l);
            model.bodies[body].inertia = model.bodies[body].inertia.merged(&inertia);
            model.frames.push(Frame { name: link.to_string(), body, placement: b_m_l });
            let Some(js) = children.get(link) else { continue };
            for j in js.iter().rev() {
                let origin = Se3::from_xyz_rpy(j.origin.xyz.0, j.origin.rpy.0);
                let b_m_j = b_m_l.compose(&origin);
                let child = j.child.link.as_str();
                match j.joint_type {
                    urdf_rs::JointType::Fixed => stack.push((child, body, b_m_j)),
                    urdf_rs::JointType::Revolute | urdf_rs::JointType::Continuous => {
                        let axis = Vector3::from(j.axis.xyz.0);
                        let norm = axis.norm();
                        if norm < 1e-12 {
                            return Err(ModelError::ZeroAxis(j.name.clone()));
                        }
                        let (lower, upper) = if j.joint_type == urdf_rs::JointType::Continuous {
                            (f64::NEG_INFINITY, f64::INFINITY)
                        } else {
                            (j.limit.lower, j.limit.upper)
                        };
                        model.bodies.push(Body {
                            link: child.to_string(),
                            joint: Some(RevoluteJoint { name: j.name.clone(), axis: axis / norm, lower, upper }),
                            parent: body,
                            placement: b_m_j,
                            inertia: Inertia::zero(),
                        });
                        stack.push((child, model.bodies.len() - 1, Se3::identity()));
                    }
                    ref other => {
                        return Err(ModelError::UnsupportedJoint {
                            joint: j.name.clone(),
                            kind: format!("{other:?}").to_lowercase(),
                        })
                    }
                }
            }
        }
        model.total_mass = model.bodies.iter().map(|b| b.inertia.m).sum();
        Ok(model)
    }

    /// Number of revolute joints `n`.
    pub fn n_joints(&self) -> usize {
        self.bodies.len() - 1
    }

    pub fn nq(&self) -> usize {
        7 + self.n_joints()
    }

    pub fn nv(&self) -> usize {
        6 + self.n_joints()
    }

    /// Joint names in configuration order (`q[7 + k]` is joint `k`).
    pub fn joint_names(&self) -> Vec<String> {
        self.bodies.iter().filter_map(|b| b.joint.as_ref().map(|j| j.name.clone())).collect()
    }

    /// Index `k` of a joint (its angle is `q[7 + k]`, its rate `v[6 + k]`).
    pub fn joint_index(&self, name: &str) -> Option<usize> {
        self.bodies.iter().skip(1).position(|b| b.joint.as_ref().is_some_and(|j| j.name == name))
    }

    pub fn frame_index(&self, name: &str) -> Option<usize> {
        self.frames.iter().position(|f| f.name == name)
    }

    /// Configuration with the base at the origin, identity orientation, all joints at zero
    /// (clamped into their limits).
    pub fn neutral(&self) -> DVector<f64> {
        let mut q = DVector::zeros(self.nq());
        q[6] = 1.0;
        for (k, b) in self.bodies.iter().skip(1).enumerate() {
            let j = b.joint.as_ref().expect("non-base body has a joint");
            q[7 + k] = 0.0f64.clamp(j.lower, j.upper);
        }
        q
    }
}

/// A link's inertia in the link frame: `I_c = R I_origin R^T` about the centre of mass.
fn link_inertia(link: &urdf_rs::Link) -> Inertia {
    let inl = &link.inertial;
    let o = Se3::from_xyz_rpy(inl.origin.xyz.0, inl.origin.rpy.0);
    let t = &inl.inertia;
    let i = Matrix3::new(t.ixx, t.ixy, t.ixz, t.ixy, t.iyy, t.iyz, t.ixz, t.iyz, t.izz);
    Inertia { m: inl.mass.value, c: o.p, i_c: o.r * i * o.r.transpose() }
}
