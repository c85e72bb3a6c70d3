//! The autonomous harvest loop: home, scan, select a reachable target, both arms to pre-grasp
//! behind the dividing wall, the fine estimate, grasp, cut, retract, storage, and home again,
//! until no pepper is left; under the operator's commands (approval gates, pause, abort,
//! take-over, e-stop) at every step, and publishing every transition, plan and result.
//!
//! [`Harvester`] runs on the [`crate::hal`] traits and a [`Perceiver`], so the same loop drives
//! the simulator and the real rig.

pub mod command;
pub mod event;
mod machine;
pub mod motion;
pub mod options;
pub mod perceive;
pub mod phase;
pub mod plant;
pub mod scan;

pub use command::{Command, Refusal, Setting, UnknownRefusal, admissible};
pub use event::{
    Approval, CycleRecord, Event, Failure, HelpAnswer, HelpRequest, Outcome, PhaseTimes, Skipped,
};
pub use machine::{Devices, Harvester, Publisher, SetupError, Summary};
pub use options::{Gates, HarvestOptions, TargetRule};
pub use perceive::{
    CameraPerceiver, Detector, Perceiver, Perception, PerceptionError, PlantObstacle, Stage, View,
    assumed_branch,
};
pub use phase::Phase;
pub use plant::{PERCEIVED_PLANT, integrate_views, keep_out};
pub use scan::{ScanOptions, SurveyViews, survey};
