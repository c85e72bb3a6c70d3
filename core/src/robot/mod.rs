//! The robot model: URDF loading, forward kinematics, Jacobian, inverse kinematics and the
//! dual-arm rig configuration.

pub mod geometry;
pub mod ik;
pub mod model;
pub mod rig;

pub use geometry::{LinkShape, Shape};
pub use ik::{IkError, IkOptions, IkSolution, IkTarget};
pub use model::{ArmModel, Joint, Link, ModelError};
pub use rig::{Rig, RigArm, RigConfig, RigError};

use nalgebra::{SMatrix, SVector};

/// Number of actuated joints of the xArm7.
pub const DOF: usize = 7;

/// A joint configuration in radians, joint 1 first.
pub type Joints = SVector<f64, DOF>;

/// Geometric Jacobian: 3 linear rows (m/rad), then 3 angular rows (rad/rad), one column per joint.
pub type Jacobian = SMatrix<f64, 6, DOF>;

/// Converts a configuration given in degrees (as REFERENCE.md and the xArm studio write them).
pub fn joints_from_degrees(deg: [f64; DOF]) -> Joints {
    Joints::from_iterator(deg.iter().map(|d| d.to_radians()))
}
