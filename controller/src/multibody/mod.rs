//! Multi-body model from URDF: kinematics, RNEA, multi-body ZMP, whole-body IK (issue 4).
