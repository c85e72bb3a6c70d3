//! vader-core: the robot's brain, pure logic with no device I/O, window or GPU.
//!
//! Units are metres, radians and seconds throughout. Frames are named in each item's docs:
//! the *platform* frame (x towards the plant row, z up), an arm's *base* frame (at its mount),
//! and link frames from the URDF.

// Library code reports what failed; it does not unwrap (its unit tests may: clippy.toml).
#![warn(clippy::unwrap_used)]

pub mod camera;
pub mod collision;
pub mod grasp;
pub mod hal;
pub mod harvest;
pub mod mesh;
pub mod panic;
pub mod perception;
pub mod planning;
pub mod plant;
pub mod record;
pub mod robot;
pub mod scene;
pub mod superellipsoid;
pub mod teleop;
pub mod trajectory;
