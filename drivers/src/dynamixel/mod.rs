//! Dynamixel protocol 2.0 over a serial port: the packets ([`packet`]), the control table
//! ([`table`]), a bus master ([`bus`]) for the GELLO leaders and the tools' motors, and a
//! protocol-level bus simulator on a pseudo-terminal ([`sim`]).

pub mod bus;
pub mod gello;
pub mod packet;
pub mod sim;
pub mod table;
pub mod tool;

pub use bus::{Bus, BusError, BusOptions, PingReply};
pub use gello::{
    GelloConfig, GelloError, GelloFileError, GelloLeader, LeaderArmConfig, LeaderScript,
    LeaderTrajectory, RowProblem, SimGello, TrajectoryError,
};
pub use sim::{Fault, Motion, SimBus, SimPort};
pub use tool::{DynamixelTool, ToolServo};
