//! Motion planning for one arm among the rig's obstacles and the other arms: RRT* in joint space
//! under the paper's weighted objective ([`rrt`]), shortcutting and smoothing that keep validity
//! ([`mod@shortcut`], [`mod@smooth`]), straight-line Cartesian moves ([`cartesian`]), and both
//! arms planned and moved at once under a proven schedule ([`dual`], [`schedule`]). Every
//! segment a planner returns has been proven free by the collision world's exact segment check
//! ([`ArmSpace`]).

pub mod cartesian;
pub mod dual;
pub mod report;
pub mod rrt;
pub mod schedule;
pub mod shortcut;
pub mod smooth;
mod space;

pub use cartesian::{CartesianOptions, CartesianPath, cartesian_path};
pub use dual::{DualPlan, plan_together};
pub use rrt::{Budget, Plan, PlannerOptions, plan};
pub use schedule::{Conflict, Motion, Schedule};
pub use shortcut::{path_cost, shortcut};
pub use smooth::smooth_trajectory;
pub use space::ArmSpace;

use thiserror::Error;

/// Which end of a requested path a configuration is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Endpoint {
    /// Where the arm stands.
    Start,
    /// Where it is asked to go.
    Goal,
}

impl std::fmt::Display for Endpoint {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Endpoint::Start => "start",
            Endpoint::Goal => "goal",
        })
    }
}

/// Why a plan could not be made.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum PlanningError {
    /// A configuration holds a value that is not a finite number.
    #[error("the {0} configuration is not finite")]
    NonFinite(Endpoint),
    /// A configuration lies outside the arm's joint limits.
    #[error("the {0} configuration is outside the joint limits")]
    OutOfLimits(Endpoint),
    /// A configuration is in collision.
    #[error("the {0} configuration is in collision")]
    InCollision(Endpoint),
    /// The budget ran out before any path was found.
    #[error("no path found in {iterations} iterations ({nodes} nodes)")]
    NoPath {
        /// Iterations run.
        iterations: usize,
        /// Tree size at the end.
        nodes: usize,
    },
    /// A planner setting is out of its range.
    #[error("bad planner settings: {0}")]
    Options(&'static str),
    /// The rig has no arm with that index, or the configuration list does not match the rig.
    #[error("the rig has no arm {0}, or the configurations do not match its arms")]
    NoArm(usize),
}
