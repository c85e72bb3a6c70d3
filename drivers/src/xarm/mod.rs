//! The UFactory xArm controller over its private TCP protocol: the byte format ([`protocol`]),
//! a protocol-level controller simulator ([`controller`]) and its network server ([`server`]);
//! the TCP client behind `vader_core::hal::Arm` arrives with the rest of the real-drivers issue.

pub mod controller;
pub mod protocol;
pub mod server;
