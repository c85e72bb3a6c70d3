//! vader-drivers: everything that touches a device or the simulated world, behind the device
//! traits that vader-core will define. The simulator, the xArm TCP client, the Dynamixel bus and
//! the RealSense driver land here with their issues; the crate is in the workspace now so the
//! layout is fixed from the start.

#![warn(missing_docs)]
