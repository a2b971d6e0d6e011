//! Multi-body model from URDF: kinematics, RNEA, multi-body ZMP, whole-body IK.
//!
//! - [`Model::from_urdf_str`]: kinematic tree on a free-flyer base (Pinocchio's conventions,
//!   `q = [p, quat xyzw, joints]`, `v` with the base twist in the base frame); [`hrp2`] has the
//!   shipped model, its half-sitting and nominal walking posture; [`talos`] Talos; [`robot`] the
//!   model a configuration's `[robot] name` selects.
//! - [`kinematics`]: forward kinematics, CoM, frame and CoM Jacobians (world-aligned).
//! - [`dynamics`]: floating-base RNEA and the multi-body ZMP on flat ground.
//! - [`ik`]: walking IK (CoM, flat feet, waist yaw) for any model with two 6-DoF legs.
//!
//! All of it is checked against Pinocchio in `controller/tests/multibody_oracle.rs`.

pub mod dynamics;
pub mod hrp2;
pub mod ik;
pub mod kinematics;
pub mod model;
pub mod robot;
pub mod spatial;
pub mod talos;

pub use dynamics::{rnea, zmp_flat_ground, MultibodyZmp};
pub use ik::{IkSettings, IkStatus, IkTarget, LegConfig, WholeBodyIk};
pub use kinematics::Data;
pub use model::{Model, ModelError};
pub use robot::{Robot, RobotError};
