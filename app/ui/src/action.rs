//! What the operator asks of the session from the console: the [`Action`]s a frame of the
//! panels returns, one of them a [`Jog`] step. The desktop console carries them out on its
//! session; the web console sends them over its link, so they serialise.

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};
use vader_core::harvest::Command;

/// What the operator asked for this frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum Action {
    /// Start the harvest.
    Start,
    /// Send a command.
    Command(Command),
    /// Jog an arm held in teleop.
    Jog(Jog),
    /// End this row's session and start on the next simulated row.
    NextRow,
}

/// One jog step of an arm held by the operator.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum Jog {
    /// Turn one joint (0-based) by this much, rad.
    Joint {
        /// The arm, in the rig's order.
        arm: usize,
        /// The joint.
        joint: usize,
        /// By how much, rad.
        delta: f64,
    },
    /// Move the tool centre point by this much, platform frame, m, keeping its orientation.
    Cartesian {
        /// The arm, in the rig's order.
        arm: usize,
        /// By how much, m.
        delta: Vector3<f64>,
    },
    /// Open or close the arm's tool to this opening, percent.
    Tool {
        /// The arm, in the rig's order.
        arm: usize,
        /// The opening, percent.
        open_percent: f64,
    },
}
