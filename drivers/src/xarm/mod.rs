//! The UFactory xArm controller over its private TCP protocol: the byte format ([`protocol`]) and
//! a protocol-level controller simulator ([`controller`]); the TCP client behind
//! `vader_core::hal::Arm` and the simulator's network server arrive with the rest of the
//! real-drivers issue.

pub mod controller;
pub mod protocol;
