//! The harvester: the state machine that runs the whole loop on the device traits, honouring the
//! operator's commands at every 10 ms tick, and publishing everything it does.
//!
//! Control flow is plain sequential code: every step returns `Result<_, Stop>`, and a [`Stop`]
//! (a failure, or the operator's abort, take-over or e-stop) unwinds to the cycle loop, which
//! closes the cycle's record and brings the rig to a safe state. A pause is handled where it
//! arrives: the arms brake, the harvester waits, and the interrupted motion is planned again
//! from where the arms stopped.
//!
//! When nothing in reach is left but a pepper lies beyond the arms' reach towards a row end,
//! the platform (where the rig has one) drives along the row to bring it to the middle of the
//! workspace, once per pepper and within [`HarvestOptions::row_travel`]; the harvester's memory
//! of what it finished is kept in the row's frame, so it survives the drive.
//!
//! This module holds the run loop, the cycle and one target's pipeline (pre-grasp, fine
//! estimate, grasp and cut planned together, approach, grasp, cut, retract, store), each a short
//! script over steps that live in modules of their own: `looking` (perception, scan, fine
//! estimate), `plant_world` (the perceived plant and the assumed branches in the collision
//! world), `selection` (targets, giving up, drives), `grasping` (candidates, approaches,
//! storage), `execution` (planning and running motions, tools), `operator` (commands and
//! gates) and `recovery` (what a stop leaves the rig in).

use std::sync::Arc;
use std::sync::mpsc::Receiver;
use std::time::Duration;

use nalgebra::Point3;
use thiserror::Error;

use super::command::Command;
use super::event::{
    Approval, CycleRecord, Event, Failure, HelpRequest, Outcome, PhaseTimes, Skipped,
};
use super::motion::{Line, Move};
use super::options::{Gates, HarvestOptions};
use super::perceive::Perceiver;
use super::phase::Phase;
use super::plant::PerceivedPlant;
use super::scan::SurveyViews;
use crate::collision::{CollisionWorld, ObstacleId};
use crate::grasp::{Chosen, ToolRole};
use crate::hal::{Arm, Clock, HalError, Platform, Seconds, Tool};
use crate::perception::pose::PepperEstimate;
use crate::plant::PlantError;
use crate::robot::Rig;
use crate::robot::rig::MotionConfig;

mod execution;
mod grasping;

use execution::Unplanned;

/// Whether a motion's plan waits for the operator when plans are gated ([`Gates::Plans`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum PlanGate {
    /// A harvesting motion (an approach, a cut, the way to the bin with a fruit): shown and
    /// approved before it runs.
    Operator,
    /// A motion the operator does not approve: a survey view, the way home, backing away.
    Open,
}

/// Where the scan looks from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Look {
    /// From home, then from each survey view and back home.
    Survey,
    /// From home only, adding what the last survey saw.
    FromHome,
}
mod looking;
mod operator;
mod plant_world;
mod recovery;
mod retries;
mod selection;

/// The devices the harvester drives, arms in the rig's order.
pub struct Devices {
    /// One per rig arm.
    pub arms: Vec<Box<dyn Arm>>,
    /// The gripper on the gripper arm.
    pub gripper: Box<dyn Tool>,
    /// The cutter on the cutter arm.
    pub cutter: Box<dyn Tool>,
    /// The clock every wait runs on.
    pub clock: Arc<dyn Clock>,
    /// The mobile base, when the harvester may drive it along the row.
    pub platform: Option<Box<dyn Platform>>,
}

/// Where the events go (the console's channel, the recorder, a test's observer).
pub type Publisher = Box<dyn FnMut(&Event) + Send>;

/// What a run did.
#[derive(Debug, Clone, PartialEq)]
pub struct Summary {
    /// Every cycle, in order.
    pub cycles: Vec<CycleRecord>,
    /// Peppers seen and left alone.
    pub skipped: Vec<Skipped>,
    /// Every time a target's attempts were spent and the operator was asked.
    pub help: Vec<HelpRequest>,
    /// Why the run ended.
    pub reason: String,
}

/// Why a harvester cannot be built on a rig and its devices.
#[derive(Debug, Error)]
pub enum SetupError {
    /// The rig has none or several arms carrying this tool.
    #[error("the rig needs exactly one {0} arm")]
    ToolArm(&'static str),
    /// The devices hold a different number of arms than the rig.
    #[error("the rig has {rig} arms but {devices} arm devices were given")]
    ArmCount {
        /// Arms in the rig.
        rig: usize,
        /// Arm devices given.
        devices: usize,
    },
    /// The perceived plant's options are unusable.
    #[error("the perceived plant's options: {0}")]
    PlantOptions(#[source] PlantError),
    /// The platform did not say where it stands.
    #[error("the platform's state: {0}")]
    Platform(#[source] HalError),
}

/// Why a step did not finish.
#[derive(Debug, Clone, PartialEq)]
enum Stop {
    /// It failed.
    Failed(Failure, String),
    /// The operator aborted the target.
    Abort,
    /// The operator took over.
    TakeOver,
    /// The operator pressed the e-stop.
    Emergency,
    /// The operator's command channel closed (the console is gone): the arms stop and the run
    /// ends, as nobody is left to supervise it.
    Unsupervised,
    /// A device stopped answering (a lost link): the rig holds still, latched, until the
    /// operator resets, which reconnects.
    Lost(String),
}

/// A tool centre point closer than this to the workspace's near face (m, along x) is in or near
/// the plant.
const NEAR_PLANT: f64 = 0.1;

/// A coarse estimate without a peduncle is looked at as if its cut point were this far up its
/// axis, m.
const PROVISIONAL_CUT: f64 = 0.06;
/// A pepper this close to the middle of the workspace along the row gains nothing from a
/// drive, m.
const MIN_DRIVE: f64 = 0.08;

fn device(e: HalError) -> Stop {
    match e {
        HalError::Disconnected { .. } => Stop::Lost(e.to_string()),
        _ => Stop::Failed(Failure::Device, e.to_string()),
    }
}

/// Whether any of `points` lies within `distance` of `p`.
fn near(points: &[Point3<f64>], p: &Point3<f64>, distance: f64) -> bool {
    points.iter().any(|q| (q - p).norm() < distance)
}

/// The grasp and cut candidates (by label) a target's earlier attempts moved to: a retry tries
/// the others first.
#[derive(Debug, Clone, Default)]
struct Avoid {
    grasps: Vec<String>,
    cuts: Vec<String>,
}

/// What the harvester remembers of a target it attempted, which may still hang.
struct Tries {
    /// Its centre, row frame.
    at: Point3<f64>,
    /// Attempts made at it.
    attempts: usize,
    /// Attempts it may have before the operator is asked (grows by a fresh set after a
    /// take-over, as the operator may have cleared the way).
    allowed: usize,
    /// The candidates its attempts moved to.
    tried: Avoid,
    /// Why the last attempt failed.
    why: (Failure, String),
}

/// A pepper out of reach from where the platform stands that a drive could bring in.
struct BeyondReach {
    /// Its estimated centre, platform frame.
    centre: Point3<f64>,
    /// Where along the row the platform would bring it to the middle, m.
    drive_to: f64,
}

/// The stages of an attempt whose ends its cycle record times.
#[derive(Debug, Clone, Copy)]
enum TimedStage {
    /// Both arms to the fruit, until the gripper has closed on it.
    Approach,
    /// The cutter in, the cut, and both tools back out.
    Cut,
}

/// A moment of a cycle: its clock time, s, and the cycle's compute until then.
#[derive(Debug, Clone, Copy)]
struct Stamp {
    at: Seconds,
    compute: Duration,
}

impl Stamp {
    /// The time from `from` to here spent on the devices: the clock's interval, less the
    /// compute in it where the clock ran while the harvester computed (a wall clock; a
    /// simulated one stands still meanwhile), so a cycle's compute is counted once.
    fn since(self, from: Stamp, clock_ran: bool) -> Seconds {
        let interval = self.at - from.at;
        match clock_ran {
            true => (interval - (self.compute.saturating_sub(from.compute)).as_secs_f64()).max(0.0),
            false => interval,
        }
    }
}

/// When an attempt's timed stages ended.
#[derive(Debug, Default)]
struct StageEnds {
    approach: Option<Stamp>,
    cut: Option<Stamp>,
}

/// The target being worked on.
struct Attempt {
    coarse: PepperEstimate,
    fine: Option<PepperEstimate>,
    /// When its approach and its cut ended, once they have.
    ends: StageEnds,
    /// Which attempt at the target, from 1.
    number: usize,
    /// Looks from the pre-grasp views so far.
    looks: usize,
    /// Whether the pre-cut look moved the cut.
    corrected: bool,
    /// Whether the cut is aimed where no look saw the peduncle, until the pre-cut look finds
    /// it.
    unseen_peduncle: bool,
    /// The candidates this attempt moved to.
    used: Avoid,
}

/// The pre-grasp solutions of a target and where each tool's candidate order goes on from
/// (the next viewpoints around the stem axis).
struct PreGrasp {
    gripper: Chosen,
    cutter: Chosen,
    next: [usize; 2],
}

/// The harvest state machine on a rig's devices.
pub struct Harvester {
    rig: Rig,
    /// The rig's motion limits at 100 % speed (the rig's own are scaled by the speed setting).
    full_speed: MotionConfig,
    world: CollisionWorld,
    devices: Devices,
    perceiver: Box<dyn Perceiver>,
    options: HarvestOptions,
    commands: Receiver<Command>,
    publish: Publisher,
    gripper: usize,
    cutter: usize,
    /// Both arms' configurations at each survey view of the scan, solved on first use.
    survey: Option<SurveyViews>,
    phase: Phase,
    since: Seconds,
    attempt: Option<Attempt>,
    /// Wall-clock compute of the current cycle.
    compute: Duration,
    /// Clock time the current cycle began and its scan ended.
    cycle_began: Seconds,
    /// A cycle that drove the platform hands its start and compute on to the next, so the
    /// pepper driven for is charged for the drive.
    carried: Option<(Seconds, Duration)>,
    scanned: Stamp,
    /// Centres of the targets harvested or given up, row frame: never tried again.
    finished: Vec<Point3<f64>>,
    /// The platform's position along the row now and where the run began, m.
    row: f64,
    row_start: f64,
    /// Centres of the peppers the platform drove for, row frame: never driven for again.
    driven_for: Vec<Point3<f64>>,
    /// Centres of the targets whose grasp or cut could not be planned from here but might be
    /// after a drive, row frame.
    plan_failed: Vec<Point3<f64>>,
    /// The last selection's estimates that were beyond reach but a drive could bring in.
    beyond_reach: Vec<BeyondReach>,
    /// Estimates of the last survey, for the cycles that only look from home.
    remembered: Vec<PepperEstimate>,
    /// The plant obstacles in the planning world, from the latest look that reported them.
    plant: Vec<ObstacleId>,
    /// Whether the latest look reported the plant (else the branches are assumed).
    plant_reported: bool,
    /// The branches assumed at the peduncle tops of the peppers in view
    /// ([`Harvester::assume_branches`]).
    assumed: Vec<ObstacleId>,
    /// The peppers the last selection saw.
    in_view: Vec<PepperEstimate>,
    /// The stems the cameras saw, when the perceiver reports no plant of its own.
    perceived: Option<PerceivedPlant>,
    /// Targets attempted that may still hang, with what their attempts tried.
    tries: Vec<Tries>,
    /// The candidates the target being selected or worked on tried before.
    avoid: Avoid,
    cycles: Vec<CycleRecord>,
    skipped: Vec<Skipped>,
    help: Vec<HelpRequest>,
}

impl Harvester {
    /// A harvester on `rig` with `devices` (arms in the rig's order), estimates from
    /// `perceiver`, the operator's `commands`, and every event sent to `publish`. Fails when
    /// the rig does not have exactly one gripper arm and one cutter arm, or the devices do not
    /// match it.
    pub fn new(
        rig: Rig,
        mut devices: Devices,
        perceiver: Box<dyn Perceiver>,
        options: HarvestOptions,
        commands: Receiver<Command>,
        publish: Publisher,
    ) -> Result<Self, SetupError> {
        let find = |tool: &'static str| {
            let arms: Vec<usize> = (0..rig.arms.len())
                .filter(|&i| rig.arms[i].model.tool() == tool)
                .collect();
            match arms[..] {
                [one] => Ok(one),
                _ => Err(SetupError::ToolArm(tool)),
            }
        };
        let (gripper, cutter) = (find("gripper")?, find("cutter")?);
        if devices.arms.len() != rig.arms.len() {
            return Err(SetupError::ArmCount {
                rig: rig.arms.len(),
                devices: devices.arms.len(),
            });
        }
        let since = devices.clock.now();
        let world = CollisionWorld::new(&rig);
        let perceived = options
            .perceived_plant
            .then(|| PerceivedPlant::new(options.plant))
            .transpose()
            .map_err(SetupError::PlantOptions)?;
        let row = match &mut devices.platform {
            Some(p) => p.state().map_err(SetupError::Platform)?.position,
            None => 0.0,
        };
        Ok(Harvester {
            full_speed: rig.config.motion,
            world,
            survey: None,
            rig,
            devices,
            perceiver,
            options,
            commands,
            publish,
            gripper,
            cutter,
            phase: Phase::Home,
            since,
            attempt: None,
            compute: Duration::ZERO,
            cycle_began: since,
            carried: None,
            scanned: Stamp {
                at: since,
                compute: Duration::ZERO,
            },
            finished: Vec::new(),
            row,
            row_start: row,
            driven_for: Vec::new(),
            plan_failed: Vec::new(),
            beyond_reach: Vec::new(),
            remembered: Vec::new(),
            plant: Vec::new(),
            plant_reported: false,
            assumed: Vec::new(),
            in_view: Vec::new(),
            perceived,
            tries: Vec::new(),
            avoid: Avoid::default(),
            cycles: Vec::new(),
            skipped: Vec::new(),
            help: Vec::new(),
        })
    }

    /// Uses `views` as the scan's survey (from [`HarvestOptions::survey_views`] on the same rig), so
    /// many runs on one rig solve it once.
    pub fn with_survey(mut self, views: SurveyViews) -> Self {
        self.survey = Some(views);
        self
    }

    /// Harvests until no reachable pepper is left, the cycle limit is reached, or the rig
    /// cannot be brought back to a safe state.
    pub fn run(mut self) -> Summary {
        let reason = loop {
            if self.cycles.len() >= self.options.max_cycles {
                break format!(
                    "the limit of {} cycles was reached",
                    self.options.max_cycles
                );
            }
            let mut pending = match self.cycle() {
                Ok(true) => None,
                Ok(false) => break "no reachable pepper is left".to_string(),
                Err(stop) => Some(stop),
            };
            let mut fatal = None;
            while let Some(stop) = pending.take() {
                match self.handle(stop) {
                    Ok(next) => pending = next,
                    Err(halt) => fatal = Some(halt.to_string()),
                }
            }
            if let Some(reason) = fatal {
                break reason;
            }
        };
        self.enter(Phase::Done, &reason);
        let at = self.now();
        (self.publish)(&Event::Finished {
            at,
            reason: reason.clone(),
        });
        Summary {
            cycles: self.cycles,
            skipped: self.skipped,
            help: self.help,
            reason,
        }
    }

    fn now(&self) -> Seconds {
        self.devices.clock.now()
    }

    /// Now, with the cycle's compute so far.
    fn stamp(&self) -> Stamp {
        Stamp {
            at: self.now(),
            compute: self.compute,
        }
    }

    fn enter(&mut self, to: Phase, reason: &str) {
        let at = self.now();
        let from = std::mem::replace(&mut self.phase, to);
        let spent = at - std::mem::replace(&mut self.since, at);
        (self.publish)(&Event::Transition {
            at,
            from,
            to,
            spent,
            reason: reason.to_string(),
        });
    }

    /// One cycle: home, scan, select, and the attempt at the chosen target. `Ok(false)` when
    /// nothing is left to harvest. The first cycle surveys the whole workspace; later ones look
    /// from home and remember the survey, and survey again only when that finds no target.
    fn cycle(&mut self) -> Result<bool, Stop> {
        (self.cycle_began, self.compute) =
            self.carried.take().unwrap_or((self.now(), Duration::ZERO));
        self.forget_plant();
        self.enter(Phase::Home, "start of a cycle");
        // After a take-over or an e-stop the arms (and the platform) may still be braking.
        self.settle()?;
        self.back_away()?;
        // After an interruption a tool may still be closed: a fruit in the gripper goes to the
        // bin before anything else.
        let gripper = self.devices.gripper.state().map_err(device)?;
        if gripper.open_percent < self.options.gripper_open - 1.0 {
            self.enter(
                Phase::Store,
                "the gripper is closed: letting go over the bin first",
            );
            self.store(PlanGate::Open)?;
            self.enter(Phase::Home, "gripper open");
        }
        self.actuate(ToolRole::Cutter, self.options.cutter_open)?;
        self.go_home()?;
        let first = match self.remembered.is_empty() {
            true => Look::Survey,
            false => Look::FromHome,
        };
        let mut chosen = self.scan_and_select(first)?;
        if chosen.is_none() && first == Look::FromHome {
            chosen = self.scan_and_select(Look::Survey)?;
        }
        let Some((target, pre_grasp)) = chosen else {
            return self.drive_for_one_beyond_reach();
        };
        if self.options.gates == Gates::Targets && !self.approve(Approval::Target)? {
            self.give_up(&target.centre, Failure::Operator, "target rejected".into());
            return Ok(true);
        }
        let at = self.in_row(&target.centre);
        self.attempt = Some(Attempt {
            coarse: target.clone(),
            fine: None,
            ends: StageEnds::default(),
            number: self.attempts_at(&at) + 1,
            looks: 0,
            corrected: false,
            unseen_peduncle: false,
            used: Avoid::default(),
        });
        self.resync_plant();
        match self.harvest(&target, pre_grasp) {
            Ok(()) => {
                // In the bin, as far as the harvester can tell: a grasp or cut that missed
                // leaves the fruit hanging where the next look finds it again, and retries.
                self.remember_try(
                    at,
                    Failure::GraspFailure,
                    "every step ran but it still hangs",
                );
                self.forget_estimate(&target.centre);
                self.close_cycle(Outcome::Completed);
                Ok(true)
            }
            Err(stop) => {
                let (failure, detail) = match &stop {
                    Stop::Failed(f, d) => (*f, d.clone()),
                    Stop::Abort => (Failure::Operator, "aborted by the operator".into()),
                    Stop::TakeOver => (Failure::Operator, "taken over by the operator".into()),
                    Stop::Emergency => (Failure::Operator, "e-stop".into()),
                    Stop::Unsupervised => (Failure::Operator, "the operator's link closed".into()),
                    Stop::Lost(detail) => (Failure::Device, detail.clone()),
                };
                // A failed target is tried again from a fresh look (and asks for help once its
                // attempts are spent), unless its grasp and cut could not be planned and a
                // drive may bring it to the middle; an aborted one is given up; after a
                // take-over or an e-stop the next scan decides (the operator may have picked
                // it by hand).
                if failure.is_planning()
                    && self.phase == Phase::PlanHarvest
                    && self.drive_towards(&target).is_some()
                {
                    self.plan_failed.push(at);
                } else if stop == Stop::Abort {
                    self.finished.push(at);
                } else if matches!(stop, Stop::Failed(..)) {
                    self.remember_try(at, failure, &detail);
                }
                self.close_cycle(Outcome::Failed { failure, detail });
                Err(stop)
            }
        }
    }

    /// The scan (with the survey or not) and the selection of a target.
    fn scan_and_select(&mut self, look: Look) -> Result<Option<(PepperEstimate, PreGrasp)>, Stop> {
        self.enter(
            Phase::Scan,
            match look {
                Look::Survey => "survey",
                Look::FromHome => "look from home",
            },
        );
        let estimates = self.scan(look)?;
        self.scanned = self.stamp();
        self.enter(
            Phase::Select,
            &format!("{} peppers in view", estimates.len()),
        );
        self.select(estimates)
    }

    fn close_cycle(&mut self, outcome: Outcome) {
        let Some(attempt) = self.attempt.take() else {
            return;
        };
        let end = self.stamp();
        // A stage the attempt never finished ends with the cycle.
        let approached = attempt.ends.approach.unwrap_or(end);
        let cut = attempt.ends.cut.unwrap_or(end);
        let began = Stamp {
            at: self.cycle_began,
            compute: Duration::ZERO,
        };
        let ran = self.devices.clock.runs_while_computing();
        let times = PhaseTimes {
            perception_planning: self.compute.as_secs_f64(),
            scan: self.scanned.since(began, ran),
            approach: approached.since(self.scanned, ran),
            cut: cut.since(approached, ran),
            storage: end.since(cut, ran),
        };
        let record = CycleRecord {
            index: self.cycles.len(),
            target: attempt.coarse,
            fine: attempt.fine,
            span: (self.cycle_began, end.at),
            times,
            outcome,
            last_phase: self.phase,
            row: self.row,
            attempt: attempt.number,
            looks: attempt.looks,
            corrected: attempt.corrected,
        };
        (self.publish)(&Event::Cycle(Box::new(record.clone())));
        self.cycles.push(record);
    }

    /// Notes that the attempt's `stage` ended now (the first time it does).
    fn mark(&mut self, stage: TimedStage) {
        let now = self.stamp();
        if let Some(a) = &mut self.attempt {
            let end = match stage {
                TimedStage::Approach => &mut a.ends.approach,
                TimedStage::Cut => &mut a.ends.cut,
            };
            end.get_or_insert(now);
        }
    }

    /// Everything from the pre-grasp move to the fruit in the bin and the arms home.
    fn harvest(&mut self, target: &PepperEstimate, pre_grasp: PreGrasp) -> Result<(), Stop> {
        self.enter(Phase::PreGrasp, "target selected");
        self.move_to_view(target, &pre_grasp, "both arms to pre-grasp")?;
        self.enter(Phase::FineEstimate, "at pre-grasp");
        let fine = self.look_closely(target, pre_grasp.next)?;
        if let Some(a) = &mut self.attempt {
            a.fine = Some(fine.clone());
        }
        self.resync_plant();
        self.enter(Phase::PlanHarvest, "fine estimate kept");
        let grasp = self.check_harvest(&fine)?;
        self.enter(Phase::Approach, "grasp and cut both solved");
        let held = self.approach(&fine, ToolRole::Gripper, grasp)?;
        self.enter(Phase::Grasp, "gripper at the fruit");
        self.actuate(ToolRole::Gripper, self.options.gripper_closed)?;
        self.mark(TimedStage::Approach);
        self.enter(Phase::CutterApproach, "gripper closed");
        let cut = self.approach(&fine, ToolRole::Cutter, 0)?;
        self.enter(Phase::Cut, "cutter at the peduncle");
        self.actuate(ToolRole::Cutter, self.options.cutter_closed)?;
        self.actuate(ToolRole::Cutter, self.options.cutter_open)?;
        self.enter(Phase::Retract, "cut");
        let back = Move::Lines(vec![
            Line {
                arm: self.gripper,
                target: held.candidate.retract,
                min_fraction: 0.0,
            },
            Line {
                arm: self.cutter,
                target: cut.candidate.retract,
                min_fraction: 0.0,
            },
        ]);
        self.execute(
            "both tools back",
            &back,
            PlanGate::Operator,
            Unplanned::ByCause,
        )?;
        self.mark(TimedStage::Cut);
        self.enter(Phase::Store, "retracted");
        self.store(PlanGate::Operator)?;
        self.enter(Phase::Home, "fruit let go over the bin");
        self.go_home()
    }
}
