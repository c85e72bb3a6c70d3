//! vader-drivers: everything that touches a device or the simulated world, behind the device
//! traits of `vader_core::hal`. The built-in simulator lives in [`sim`], the xArm protocol in
//! [`xarm`], the Dynamixel bus and the tools on it in [`dynamixel`], the RealSense D405
//! driver in `realsense` (with the `realsense` feature, which links librealsense2), and the
//! segmentation models on ONNX Runtime in [`onnx`].

// Library code reports what failed; it does not unwrap (its unit tests may: clippy.toml).
#![warn(clippy::unwrap_used)]

pub mod device_config;
pub mod dynamixel;
pub mod framestream;
pub mod link;
pub mod onnx;
pub mod pace;
pub mod real_devices;
#[cfg(feature = "realsense")]
pub mod realsense;
pub mod rigging;
pub mod sim;
pub mod teleop;
pub mod xarm;
