//! vader-drivers: everything that touches a device or the simulated world, behind the device
//! traits of `vader_core::hal`. The built-in simulator lives in [`sim`], the xArm protocol in
//! [`xarm`], the Dynamixel bus in [`dynamixel`]; the RealSense driver lands here with its issue.

#![warn(missing_docs)]

pub mod device_config;
pub mod dynamixel;
pub mod link;
pub mod pace;
pub mod sim;
pub mod teleop;
pub mod xarm;
