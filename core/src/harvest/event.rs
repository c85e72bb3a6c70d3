//! What the harvester publishes: the transitions between its phases ([`super::phase`]), commands taken or refused,
//! perception results, targets, plans, and one record per harvest cycle with its timing and, when
//! it failed, the failure in the paper's taxonomy. The console and the recorder read the same
//! stream.

use std::sync::Arc;
use std::time::Duration;

use nalgebra::Point3;
use serde::{Deserialize, Serialize};

use super::command::{Command, Refusal};
use super::perceive::{PlantObstacle, Stage, View};
use super::phase::Phase;
use crate::grasp::{Candidate, ToolRole};
use crate::hal::Seconds;
use crate::perception::pose::PepperEstimate;
use crate::planning::Schedule;
use crate::plant::{LookUpdate, PlantError, PlantMap};
use crate::robot::Joints;

/// Why a target was not harvested: the paper's taxonomy (cutter offset, grasp failure,
/// planning or storage timeout, pose out of workspace) with collisions, drops and the rest, and
/// the paper's two wide classes split by what happened: a planning failure says which step of
/// planning gave out, a lost estimate says how it was lost. [`Failure::paper_class`] folds the
/// split back for the comparison with the paper.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub enum Failure {
    /// The cutter closed beside the peduncle.
    CutterOffset,
    /// The gripper closed without holding the fruit, or the fruit slipped out.
    GraspFailure,
    /// The planner's budget ran out before it found a collision-free path to the pre-grasp
    /// poses, an approach start, home or a survey view.
    PlanningTimeout,
    /// No plan to the bin.
    StorageTimeout,
    /// The estimate lies outside the workspace box.
    PoseOutOfWorkspace,
    /// No grasp or cut candidate has a collision-free solution.
    Unreachable,
    /// The peduncle was never seen, so there is no cut point.
    PeduncleNotFound,
    /// An arm stopped on contact.
    Collision,
    /// The fruit was cut free and fell outside the bin.
    Dropped,
    /// The pepper was never detected.
    NotDetected,
    /// A device refused a command or stopped answering.
    Device,
    /// The operator rejected it, aborted it, took over or pressed the e-stop.
    Operator,
    /// The close look from the pre-grasp views found no pepper near the coarse estimate.
    LostOnCloseLook,
    /// The close look's estimate lies further from the coarse one than the options allow.
    EstimateStrayed,
    /// A straight tool move (approach, cut, correction or retract) ends short of the share of
    /// its line the step needs: the arm cannot follow it, or something is in the way.
    LineBlocked,
    /// The planner refused to start: an arm's configuration where it stands touches the plant.
    StartInCollision,
    /// The planner refused the goal: the arm's configuration there touches the plant.
    GoalInCollision,
    /// Up close, with the fine estimate: no grasp candidate solves from where the gripper
    /// stands with a cut that solves beside it, or none is left for a tool on its way in.
    NoCloseCandidate,
    /// The planner refused the request itself (a configuration outside the joint limits or
    /// not finite, bad settings): a fault of the harvester's inputs, not of the scene.
    PlanRefused,
}

impl Failure {
    /// Every failure, in report order: the paper's and the project's first classes as they
    /// were first recorded, then the finer ones.
    pub const ALL: [Failure; 19] = [
        Failure::CutterOffset,
        Failure::GraspFailure,
        Failure::PlanningTimeout,
        Failure::StorageTimeout,
        Failure::PoseOutOfWorkspace,
        Failure::Unreachable,
        Failure::PeduncleNotFound,
        Failure::Collision,
        Failure::Dropped,
        Failure::NotDetected,
        Failure::Device,
        Failure::Operator,
        Failure::LostOnCloseLook,
        Failure::EstimateStrayed,
        Failure::LineBlocked,
        Failure::StartInCollision,
        Failure::GoalInCollision,
        Failure::NoCloseCandidate,
        Failure::PlanRefused,
    ];

    /// The failure's name in reports.
    pub fn label(&self) -> &'static str {
        match self {
            Failure::CutterOffset => "cutter offset",
            Failure::GraspFailure => "grasp failure",
            Failure::PlanningTimeout => "planning timeout",
            Failure::StorageTimeout => "storage timeout",
            Failure::PoseOutOfWorkspace => "pose out of workspace",
            Failure::Unreachable => "unreachable",
            Failure::PeduncleNotFound => "peduncle not found",
            Failure::Collision => "collision",
            Failure::Dropped => "dropped",
            Failure::NotDetected => "not detected",
            Failure::Device => "device error",
            Failure::Operator => "operator",
            Failure::LostOnCloseLook => "lost on the close look",
            Failure::EstimateStrayed => "fine estimate strayed",
            Failure::LineBlocked => "straight move blocked",
            Failure::StartInCollision => "start in collision",
            Failure::GoalInCollision => "goal in collision",
            Failure::NoCloseCandidate => "no candidate up close",
            Failure::PlanRefused => "plan refused",
        }
    }

    /// The class the paper's taxonomy would give it: every planning failure but the bin's is
    /// its planning timeout, and an estimate lost or strayed on the close look is its pose out
    /// of workspace (the paper accepts a fine estimate only inside the box and near the coarse
    /// one). The other classes are their own.
    pub fn paper_class(&self) -> Failure {
        match self {
            Failure::LineBlocked
            | Failure::StartInCollision
            | Failure::GoalInCollision
            | Failure::NoCloseCandidate
            | Failure::PlanRefused => Failure::PlanningTimeout,
            Failure::LostOnCloseLook | Failure::EstimateStrayed => Failure::PoseOutOfWorkspace,
            other => *other,
        }
    }

    /// Whether a plan (not the bin's) could not be made: the paper's planning timeout.
    pub fn is_planning(&self) -> bool {
        self.paper_class() == Failure::PlanningTimeout
    }
}

impl std::fmt::Display for Failure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.label())
    }
}

/// How a cycle ended, as the harvester saw it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Outcome {
    /// Every step ran: the fruit was let go over the bin.
    Completed,
    /// A step failed.
    Failed {
        /// The failure class.
        failure: Failure,
        /// What the harvester saw.
        detail: String,
    },
}

/// Where a cycle's time went, s. Motion phases are clock (simulated or real) time; compute is
/// wall-clock time spent in perception, IK and planning.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct PhaseTimes {
    /// Perception and planning (wall clock).
    pub perception_planning: f64,
    /// Looking: the survey views and back home (zero when only home looks), and any drive
    /// along the row that brought the target in.
    pub scan: f64,
    /// Home to pre-grasp, the fine look, the gripper's approach and grasp.
    pub approach: f64,
    /// The cutter's approach and cut, both retracts.
    pub cut: f64,
    /// To the bin, the release, and back home.
    pub storage: f64,
}

impl PhaseTimes {
    /// The whole cycle, s.
    pub fn total(&self) -> f64 {
        self.perception_planning + self.scan + self.approach + self.cut + self.storage
    }

    /// Both cycles' times added, phase by phase (a pepper's attempts together).
    pub fn plus(&self, other: &PhaseTimes) -> PhaseTimes {
        PhaseTimes {
            perception_planning: self.perception_planning + other.perception_planning,
            scan: self.scan + other.scan,
            approach: self.approach + other.approach,
            cut: self.cut + other.cut,
            storage: self.storage + other.storage,
        }
    }
}

/// One attempt at one target.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CycleRecord {
    /// Cycle number from 0.
    pub index: usize,
    /// The target as selected (coarse estimate).
    pub target: PepperEstimate,
    /// The fine estimate, when one was taken and kept.
    pub fine: Option<PepperEstimate>,
    /// When the cycle started and ended, clock time.
    pub span: (Seconds, Seconds),
    /// Where the time went.
    pub times: PhaseTimes,
    /// How it ended.
    pub outcome: Outcome,
    /// The phase it ended in.
    pub last_phase: Phase,
    /// The platform's position along the row during the cycle, m (the estimates are in the
    /// platform frame there).
    pub row: f64,
    /// Which attempt at its target this was, from 1.
    #[serde(default = "first_attempt")]
    pub attempt: usize,
    /// Looks at the target from its pre-grasp views (the first and every look again).
    #[serde(default)]
    pub looks: usize,
    /// Whether the pre-cut look moved the cut ([`Event::CutCorrected`]).
    #[serde(default)]
    pub corrected: bool,
}

/// A cycle recorded before attempts were counted was its target's first.
fn first_attempt() -> usize {
    1
}

/// A pepper the harvester saw but did not attempt.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Skipped {
    /// The estimate's centre, platform frame.
    pub centre: Point3<f64>,
    /// The platform's position along the row when it was seen, m.
    pub row: f64,
    /// The failure that ended its attempt.
    pub failure: Failure,
    /// In words.
    pub detail: String,
}

/// How the operator answered a target that needed help.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum HelpAnswer {
    /// Skipped: left on the plant.
    Skipped,
    /// Nobody answered within the timeout (at once in a headless campaign): skipped.
    TimedOut,
    /// Taken over: the operator works it by hand, and the next look decides its fate.
    TakenOver,
    /// The e-stop: the next look after the reset asks again.
    EStopped,
}

/// One time a target's attempts were spent and the operator was asked.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HelpRequest {
    /// The target's estimated centre, platform frame, m.
    pub centre: Point3<f64>,
    /// The platform's position along the row, m.
    pub row: f64,
    /// Attempts made at it.
    pub attempts: usize,
    /// Why the last one failed.
    pub failure: Failure,
    /// How the operator answered.
    pub answer: HelpAnswer,
}

/// What awaits approval.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Approval {
    /// A selected target.
    Target,
    /// A planned motion (the latest [`Event::Planned`]).
    Plan,
}

/// One published event.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub enum Event {
    /// The phase changed.
    Transition {
        /// When, clock time.
        at: Seconds,
        /// The phase left.
        from: Phase,
        /// The phase entered.
        to: Phase,
        /// Clock time spent in `from`, s.
        spent: Seconds,
        /// The machine's reason for the transition, as the console shows it.
        reason: String,
    },
    /// A command arrived: taken, or refused with the reason.
    Command {
        /// Clock time of the event, s.
        at: Seconds,
        /// The command.
        command: Command,
        /// `Err` with why it was refused.
        result: Result<(), Refusal>,
    },
    /// The cameras looked and perception ran.
    Perceived {
        /// Clock time of the event, s.
        at: Seconds,
        /// Which look.
        stage: Stage,
        /// Every pepper estimated.
        estimates: Vec<PepperEstimate>,
        /// The frames and detections, where the perceiver has them.
        views: Vec<Arc<View>>,
        /// Wall-clock time it took.
        compute: Duration,
    },
    /// The perceived plant after a look folded into it.
    Plant {
        /// Clock time of the event, s.
        at: Seconds,
        /// Cell edge, m.
        cell: f64,
        /// Every cell's centre, platform frame, m.
        centres: Vec<[f32; 3]>,
        /// The stems and branches fitted to the cells (`PlantMap::stems`, no keep-out applied),
        /// as thick as their points say, before the planner's margin. Empty in recordings made
        /// before stems were fitted.
        #[serde(default)]
        stems: Vec<PlantObstacle>,
        /// What the look changed, or why it was refused (the map is then unchanged).
        update: Result<LookUpdate, String>,
    },
    /// The branches the harvester assumes where its perceived plant cannot see them, as they
    /// now stand in its planning world (published whenever they change; empty when none).
    Branches {
        /// Clock time of the event, s.
        at: Seconds,
        /// Rods from each pepper's peduncle top back into the row
        /// (`perceive::assumed_branch`).
        assumed: Vec<PlantObstacle>,
        /// Rods from a peduncle top to the nearest map cells beyond its keep-out
        /// (`harvest::plant::bridged_branch`).
        bridged: Vec<PlantObstacle>,
    },
    /// A target was chosen.
    Target {
        /// Clock time of the event, s.
        at: Seconds,
        /// Its estimate.
        estimate: Box<PepperEstimate>,
        /// Why this one.
        reason: String,
    },
    /// The grasp or cut candidates for the target, as checked from where the arms stand:
    /// everything a check needs to be repeated in another collision world (a campaign replays
    /// it against the true plant to count what the perceived plant rules out).
    Candidates {
        /// Clock time of the event, s.
        at: Seconds,
        /// Which tool.
        role: ToolRole,
        /// Every candidate of the tool, in the candidate order.
        candidates: Vec<Candidate>,
        /// The first one checked: those before it were tried and left earlier in the cycle.
        first: usize,
        /// The arms' configurations the candidates were checked from, one per arm.
        from: Vec<Joints>,
        /// The dividing wall's centre `y` while it stood during the check, m (platform frame).
        wall: Option<f64>,
        /// The one chosen (`None`: none is feasible). Checked in order, so with the first
        /// feasible selection every one from `first` up to it was infeasible.
        chosen: Option<usize>,
    },
    /// A pepper is left alone.
    Skipped {
        /// Clock time of the event, s.
        at: Seconds,
        /// Which and why.
        skipped: Skipped,
    },
    /// A motion was planned and is about to run (or awaits approval).
    Planned {
        /// Clock time of the event, s.
        at: Seconds,
        /// What it does.
        what: String,
        /// The timed motions, from the arms' current configurations.
        schedule: Schedule,
        /// Wall-clock planning time.
        compute: Duration,
    },
    /// The operator's approval is awaited.
    AwaitingApproval {
        /// Clock time of the event, s.
        at: Seconds,
        /// Of what.
        what: Approval,
    },
    /// The cutter's look from its pre-cut pose moved the cut: the straight line in now ends at
    /// `to` instead of `from`, its blades turned with the stalk.
    CutCorrected {
        /// Clock time of the event, s.
        at: Seconds,
        /// The cut point planned from the fine estimate, platform frame, m.
        from: Point3<f64>,
        /// The cut point the pre-cut look saw, m.
        to: Point3<f64>,
        /// How far it moved, m.
        shift: f64,
        /// How far the blades turned to stay across the stalk, rad (0 when its direction did
        /// not move enough to matter).
        turned: f64,
    },
    /// A target's attempts are spent and the harvester asks the operator: take over, or skip.
    NeedsHelp {
        /// Clock time of the event, s.
        at: Seconds,
        /// The target's estimated centre, platform frame, m.
        centre: Point3<f64>,
        /// Attempts made at it.
        attempts: usize,
        /// Why the last attempt failed.
        why: String,
        /// Clock time after which the harvester skips it itself (`None`: it waits).
        skip_at: Option<Seconds>,
    },
    /// A cycle ended.
    Cycle(Box<CycleRecord>),
    /// The harvester stopped.
    Finished {
        /// Clock time of the event, s.
        at: Seconds,
        /// What ended the run (the row done, a stop, a fault), in words.
        reason: String,
    },
}

impl Event {
    /// The perceived plant `map` after a look at `at`, and what the look changed (or why it was
    /// refused).
    pub fn plant(at: Seconds, map: &PlantMap, update: Result<LookUpdate, PlantError>) -> Event {
        Event::Plant {
            at,
            cell: map.options().cell,
            centres: map
                .centres()
                .map(|c| [c.x as f32, c.y as f32, c.z as f32])
                .collect(),
            stems: map
                .stems(&[])
                .into_iter()
                .map(|s| PlantObstacle {
                    from: s.from,
                    to: s.to,
                    radius: s.radius,
                })
                .collect(),
            update: update.map_err(|e| e.to_string()),
        }
    }

    /// When it happened, clock time, s (a cycle: when it ended).
    pub fn at(&self) -> Seconds {
        match self {
            Event::Transition { at, .. }
            | Event::Command { at, .. }
            | Event::Perceived { at, .. }
            | Event::Plant { at, .. }
            | Event::Branches { at, .. }
            | Event::Target { at, .. }
            | Event::Candidates { at, .. }
            | Event::Skipped { at, .. }
            | Event::Planned { at, .. }
            | Event::AwaitingApproval { at, .. }
            | Event::CutCorrected { at, .. }
            | Event::NeedsHelp { at, .. }
            | Event::Finished { at, .. } => *at,
            Event::Cycle(cycle) => cycle.span.1,
        }
    }
}

#[cfg(test)]
mod tests {
    use std::collections::HashSet;

    use super::*;

    #[test]
    fn every_failure_has_its_own_label_and_folds_into_a_first_recorded_class() {
        let labels: HashSet<&str> = Failure::ALL.iter().map(|f| f.label()).collect();
        assert_eq!(labels.len(), Failure::ALL.len());
        // The first twelve are the classes recordings held before the split; every finer
        // class folds into one of them, and those are their own.
        let first = &Failure::ALL[..12];
        for f in Failure::ALL {
            assert!(first.contains(&f.paper_class()), "{f}");
            assert_eq!(f.paper_class().paper_class(), f.paper_class(), "{f}");
        }
        for f in first {
            assert_eq!(f.paper_class(), *f);
        }
        assert!(!Failure::StorageTimeout.is_planning());
        assert!(Failure::NoCloseCandidate.is_planning());
    }

    #[test]
    fn a_failure_is_recorded_by_its_name_so_older_recordings_still_read() {
        let json = serde_json::to_string(&Failure::PoseOutOfWorkspace).unwrap();
        assert_eq!(json, "\"PoseOutOfWorkspace\"");
        let back: Failure = serde_json::from_str("\"PlanningTimeout\"").unwrap();
        assert_eq!(back, Failure::PlanningTimeout);
    }
}
