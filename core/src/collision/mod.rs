//! The collision world (parry3d): both arms' links posed by forward kinematics, the rig's static
//! obstacles (platform, ground, bin), shapes added at run time (plants, fruit) and the dividing
//! wall.
//!
//! Checked pairs: links of one arm that are not adjacent in the chain (links fixed to the same
//! joint form one rigid body and are never checked against each other), every link of one arm
//! against every link of another, and every moving link against every obstacle. Each query
//! prunes with bounding spheres (arm bodies) and boxes (obstacles) before parry's narrow phase;
//! capsule pairs are resolved by exact segment distance.

mod motion;
mod world;

pub use motion::MotionCheck;
pub use world::{Clearance, CollisionWorld, Contact, ObstacleId, Part, shared_shape};
