//! The harvester's settings: the gates, the target rule, the grasp and planning settings it
//! passes on, and its own tolerances and timeouts. Defaults are deterministic (iteration and
//! attempt budgets, no wall-clock limits), so a simulated trial replays exactly from its seed.

use std::time::Duration;

use serde::{Deserialize, Serialize};

use super::scan::{ScanOptions, SurveyViews, survey};
use crate::collision::CollisionWorld;
use crate::grasp::GraspOptions;
use crate::planning::{Budget, CartesianOptions, PlannerOptions};
use crate::plant::PlantOptions;
use crate::robot::{IkOptions, Rig};

/// Where autonomy waits for the operator's approval.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
pub enum Gates {
    /// Never: fully autonomous.
    #[default]
    None,
    /// Before working on each selected target.
    Targets,
    /// Before every planned motion (the plan is published first, so it can be inspected).
    Plans,
}

/// Which reachable pepper goes first.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
pub enum TargetRule {
    /// The one closest to the workspace centre (the paper's rule).
    #[default]
    Centre,
    /// The highest one (the VADER code's rule).
    Highest,
}

/// Everything the harvester is tuned by.
#[derive(Debug, Clone, PartialEq)]
pub struct HarvestOptions {
    /// Where to wait for the operator.
    pub gates: Gates,
    /// Which target first.
    pub rule: TargetRule,
    /// The scan's survey views.
    pub scan: ScanOptions,
    /// Grasp and cut geometry.
    pub grasp: GraspOptions,
    /// Free-space planning.
    pub planner: PlannerOptions,
    /// Straight-line approach and retract.
    pub cartesian: CartesianOptions,
    /// IK of waypoints.
    pub ik: IkOptions,
    /// Clearance every planned motion keeps from the rig, the wall and the other arm, m.
    pub clearance: f64,
    /// Scan estimates are considered when inside the workspace grown by this much, m: they
    /// carry centimetres of error, and the fine estimate (which must lie inside the box itself)
    /// settles a pepper near the boundary.
    pub coarse_margin: f64,
    /// A fine estimate taking longer than this (wall clock) is dropped for the coarse one.
    pub fine_timeout: Duration,
    /// The fine estimate is accepted only within this distance of the coarse one, m.
    pub max_fine_shift: f64,
    /// Peppers this close to a given-up target are that target, m.
    pub same_pepper: f64,
    /// The gripper's approach line must achieve at least this share of its length (the VADER
    /// code: 0.9; the fingers are 75 mm long) ...
    pub min_approach_fraction: f64,
    /// ... and the cutter's line to the peduncle this share: its blades reach only 12 mm past
    /// the tool centre point, so a line cut 1 cm short misses.
    pub min_cut_fraction: f64,
    /// Grasp and cut candidates tried, in order, when the one before cannot be planned.
    pub candidate_tries: usize,
    /// Poll period of commands, arm states and tools, s of clock time (the 100 Hz loop).
    pub tick: f64,
    /// A motion may overrun its planned duration by this much before it counts as a device
    /// failure, s.
    pub motion_grace: f64,
    /// A tool must reach its commanded opening within this time, s.
    pub tool_timeout: f64,
    /// Gripper opening commanded to grasp, percent.
    pub gripper_closed: f64,
    /// Gripper opening commanded to let go, percent.
    pub gripper_open: f64,
    /// Cutter opening commanded to cut, percent.
    pub cutter_closed: f64,
    /// Cutter opening commanded to arm the blades, percent.
    pub cutter_open: f64,
    /// The harvester stops after this many cycles.
    pub max_cycles: usize,
    /// How far the harvester may drive the platform along the row, either way from where it
    /// started, to bring a pepper beyond the arms' reach to the middle of the workspace, m (0:
    /// never; a rig without a platform never drives).
    pub row_travel: f64,
    /// A drive must end within this time, s.
    pub drive_timeout: f64,
    /// When no look saw the target's peduncle but the fine look fitted its fruit, cut on the
    /// fitted axis this far above the fruit's top, m (the peduncle leaves the top along the
    /// axis and is 3 cm long or more); `None` (the default) leaves the cut to the operator: the
    /// target counts as failed, and asks for help once its attempts are spent.
    pub blind_cut_height: Option<f64>,
    /// Looks at one target from its pre-grasp views before the fine estimate is given up (1:
    /// the first look only). Each later look moves both cameras to another viewpoint around
    /// the stem axis (higher when the peduncle is what is missing) and is fused with the ones
    /// before.
    pub looks: usize,
    /// Whether a close look whose fruit fit was refused as no pepper's shape
    /// (`EstimateSource::Implausible`) counts as not good enough, so that the next look is
    /// made (its estimate, the coarse centre, is kept for when none does better). Off by
    /// default: measured on 100 single-pepper full-perception trials (seed 40), it looked
    /// again on 23 in 100 peppers and harvested 80 % against 83 % without, the extra moves
    /// leaving the arms where no close candidate solved, one first attempt won.
    pub look_again_on_refused_fit: bool,
    /// Whether the cutter's palm camera looks at the peduncle again from its pre-cut pose
    /// (the start of its straight line in) and the cut is aimed at what it sees.
    pub closed_loop_cut: bool,
    /// The pre-cut look's cut point is believed only within this distance of the planned one,
    /// m: farther is another peduncle, or a bad estimate.
    pub max_cut_correction: f64,
    /// More attempts at a target after its first one failed and left the fruit on the plant,
    /// each from a fresh look and, where one exists, with other grasp and cut candidates.
    pub retries: usize,
    /// How long the harvester waits, once a target's attempts are spent, for the operator to
    /// take over or skip it before it skips it itself, s of clock time (0: at once, as headless
    /// campaigns do; `None`: wait for the operator however long it takes).
    pub help_timeout: Option<f64>,
    /// Whether, when the perceiver reports no plant, the branch each pepper in view hangs from
    /// is assumed at its peduncle's top (leading back into the row, and bridged to the
    /// perceived plant beyond its keep-out) and planned around.
    pub assume_branch: bool,
    /// Whether, when the perceiver reports no plant, the stems its cameras see are kept in the
    /// perceived plant ([`crate::plant`]) and planned around.
    pub perceived_plant: bool,
    /// How the perceived plant is built.
    pub plant: PlantOptions,
}

impl Default for HarvestOptions {
    fn default() -> Self {
        HarvestOptions {
            gates: Gates::None,
            rule: TargetRule::Centre,
            scan: ScanOptions::default(),
            grasp: GraspOptions::default(),
            planner: PlannerOptions {
                // The first solution, shortcut: a harvest cycle plans a dozen motions, and
                // improving each for 2,000 iterations costs seconds for centimetres of path.
                budget: Budget {
                    iterations: 1000,
                    time: None,
                    give_up: None,
                    first_solution: true,
                },
                through_home: true,
                ..PlannerOptions::default()
            },
            cartesian: CartesianOptions::default(),
            ik: IkOptions {
                time_budget: None,
                ..IkOptions::default()
            },
            clearance: 0.005,
            coarse_margin: 0.03,
            fine_timeout: Duration::from_secs(5),
            max_fine_shift: 0.05,
            same_pepper: 0.05,
            min_approach_fraction: 0.9,
            min_cut_fraction: 0.99,
            candidate_tries: 3,
            tick: 0.01,
            motion_grace: 2.0,
            tool_timeout: 3.0,
            gripper_closed: 0.0,
            gripper_open: 100.0,
            cutter_closed: 0.0,
            cutter_open: 100.0,
            max_cycles: 50,
            // Half a plant spacing each way reaches every pepper of the plants in front.
            row_travel: 0.5,
            drive_timeout: 30.0,
            blind_cut_height: None,
            looks: 3,
            look_again_on_refused_fit: false,
            closed_loop_cut: true,
            max_cut_correction: 0.03,
            retries: 1,
            // A grower on a night shift glances at the console now and then: two minutes.
            help_timeout: Some(120.0),
            assume_branch: true,
            perceived_plant: true,
            plant: PlantOptions::default(),
        }
    }
}

impl HarvestOptions {
    /// The scan's survey views on `rig` with these options, from home, among the rig's own
    /// obstacles.
    pub fn survey_views(&self, rig: &Rig) -> SurveyViews {
        survey(
            rig,
            &CollisionWorld::new(rig),
            &rig.homes(),
            &self.scan,
            &self.ik,
            self.clearance,
        )
    }
}
