//! The UFactory xArm controller over its private TCP protocol: the byte format ([`protocol`]),
//! the client behind `vader_core::hal::Arm` ([`client`]), and a protocol-level controller
//! simulator ([`controller`]) with its network server ([`server`]).

pub mod client;
pub mod controller;
pub mod protocol;
pub mod server;
