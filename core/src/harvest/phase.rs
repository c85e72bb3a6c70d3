//! Where the harvester is: its phases, in the order recordings number them, and their names.
//! Both the operator's commands (which phases admit which) and the published events speak of
//! phases, so they have a module of their own that imports neither.

use serde::{Deserialize, Serialize};

/// Where the harvester is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Phase {
    /// Both arms to home, where the cameras see the workspace.
    Home,
    /// Both cameras look; coarse estimates of every pepper.
    Scan,
    /// Picking the next target among the reachable estimates.
    Select,
    /// The platform drives along the row to bring a pepper beyond reach to the middle.
    Drive,
    /// Waiting for the operator to approve a target or a plan.
    AwaitingApproval,
    /// Both arms to their pre-grasp poses, the dividing wall between them.
    PreGrasp,
    /// The fine estimate from the pre-grasp views.
    FineEstimate,
    /// Grasp, cut and their approach and retract lines.
    PlanHarvest,
    /// The gripper to the fruit.
    Approach,
    /// The gripper closes.
    Grasp,
    /// The cutter to the peduncle.
    CutterApproach,
    /// The cutter closes and opens.
    Cut,
    /// Both tools back away along their axes.
    Retract,
    /// The gripper over the bin, lets go; the cutter home.
    Store,
    /// Stopped by the operator.
    Paused,
    /// Giving up the target: tools open, arms back and home.
    Aborting,
    /// The arms belong to teleop.
    TakenOver,
    /// Everything stopped; latched until reset.
    EStopped,
    /// A device stopped answering: everything stopped, nothing sent, latched until a reset,
    /// which reconnects.
    Faulted,
    /// No pepper left (or the harvester cannot go on).
    Done,
    /// Both cameras to another viewpoint on the target and a look fused with the ones before:
    /// the last look missed the peduncle or the fruit, or its estimate was rejected.
    Look,
    /// A target's attempts are spent: the arms wait at home for the operator to take over or
    /// skip it, and skip it themselves when nobody answers in time.
    NeedsHelp,
}

impl Phase {
    /// Every phase: those of a cycle in its order, the operator's states, then the phases
    /// added later (at the end, so the earlier ones keep their indices in recordings and their
    /// colours on the timeline).
    pub const ALL: [Phase; 22] = [
        Phase::Home,
        Phase::Scan,
        Phase::Select,
        Phase::Drive,
        Phase::AwaitingApproval,
        Phase::PreGrasp,
        Phase::FineEstimate,
        Phase::PlanHarvest,
        Phase::Approach,
        Phase::Grasp,
        Phase::CutterApproach,
        Phase::Cut,
        Phase::Retract,
        Phase::Store,
        Phase::Paused,
        Phase::Aborting,
        Phase::TakenOver,
        Phase::EStopped,
        Phase::Faulted,
        Phase::Done,
        Phase::Look,
        Phase::NeedsHelp,
    ];

    /// The phase's name as the console shows it.
    pub fn label(&self) -> &'static str {
        match self {
            Phase::Home => "home",
            Phase::Scan => "scan",
            Phase::Select => "select target",
            Phase::Drive => "drive along the row",
            Phase::AwaitingApproval => "awaiting approval",
            Phase::PreGrasp => "pre-grasp",
            Phase::FineEstimate => "fine estimate",
            Phase::PlanHarvest => "plan grasp and cut",
            Phase::Approach => "gripper approach",
            Phase::Grasp => "grasp",
            Phase::CutterApproach => "cutter approach",
            Phase::Cut => "cut",
            Phase::Retract => "retract",
            Phase::Store => "storage",
            Phase::Paused => "paused",
            Phase::Aborting => "aborting",
            Phase::TakenOver => "teleop",
            Phase::EStopped => "e-stop",
            Phase::Faulted => "device lost",
            Phase::Done => "done",
            Phase::Look => "look again",
            Phase::NeedsHelp => "needs help",
        }
    }
}

impl std::fmt::Display for Phase {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.label())
    }
}
