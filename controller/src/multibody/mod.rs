//! Multi-body model from URDF: kinematics, RNEA, multi-body ZMP, whole-body IK (issue 4).

pub mod dynamics;
pub mod hrp2;
pub mod ik;
pub mod kinematics;
pub mod model;
pub mod spatial;
pub mod walk;

pub use dynamics::{rnea, zmp_flat_ground, MultibodyZmp};
pub use ik::{IkSettings, IkStatus, IkTarget, LegConfig, WholeBodyIk};
pub use kinematics::Data;
pub use model::{Model, ModelError};
