//! vader-drivers: everything that touches a device or the simulated world, behind the traits of
//! `vader_core::hal`. The simulator, the xArm TCP client, the Dynamixel bus and the RealSense
//! driver land here with their issues; the crate exists now so the dependency direction
//! (app -> drivers -> core) is fixed from the start.
