//! The UFactory xArm controller over its private TCP protocol: the byte format ([`protocol`]);
//! the client behind `vader_core::hal::Arm` and the protocol-level controller simulator arrive
//! with the rest of the real-drivers issue.

pub mod protocol;
