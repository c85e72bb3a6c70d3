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

use std::sync::Arc;
use std::sync::mpsc::{Receiver, TryRecvError};
use std::time::{Duration, Instant};

use nalgebra::{Isometry3, Point3, Translation3, Vector3};

use super::command::{Command, Gates, Setting, admissible};
use super::event::{Approval, CycleRecord, Event, Failure, Outcome, Phase, PhaseTimes, Skipped};
use super::motion::{Line, Move, plan_move};
use super::options::{HarvestOptions, TargetRule};
use super::perceive::{Perceiver, Perception, PlantObstacle, Stage, assumed_branch};
use super::plant::{PerceivedPlant, bridged_branch, keep_out};
use super::scan::{SurveyViews, survey_for};
use crate::collision::{CollisionWorld, ObstacleId};
use crate::grasp::{Candidate, Chosen, ToolRole, candidates, choose, storage_configuration};
use crate::hal::{Arm, ArmFault, ArmMotion, Clock, HalError, Platform, Seconds, Tool};
use crate::perception::pose::PepperEstimate;
use crate::planning::Schedule;
use crate::plant::KeepOut;
use crate::robot::rig::MotionConfig;
use crate::robot::{Joints, Rig};
use parry3d_f64::shape::SharedShape;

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
    /// Why the run ended.
    pub reason: String,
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

/// A pepper out of reach from where the platform stands that a drive could bring in.
struct BeyondReach {
    /// Its estimated centre, platform frame.
    centre: Point3<f64>,
    /// Where along the row the platform would bring it to the middle, m.
    drive_to: f64,
}

/// The target being worked on.
struct Attempt {
    coarse: PepperEstimate,
    fine: Option<PepperEstimate>,
    /// Clock time at the ends of the approach and the cut.
    marks: Vec<Seconds>,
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
    scanned: Seconds,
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
    cycles: Vec<CycleRecord>,
    skipped: Vec<Skipped>,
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
    ) -> Result<Self, String> {
        let find = |tool: &str| {
            let arms: Vec<usize> = (0..rig.arms.len())
                .filter(|&i| rig.arms[i].model.tool() == tool)
                .collect();
            match arms[..] {
                [one] => Ok(one),
                _ => Err(format!("the rig needs exactly one {tool} arm")),
            }
        };
        let (gripper, cutter) = (find("gripper")?, find("cutter")?);
        if devices.arms.len() != rig.arms.len() {
            return Err(format!(
                "the rig has {} arms but {} arm devices were given",
                rig.arms.len(),
                devices.arms.len()
            ));
        }
        let since = devices.clock.now();
        let world = CollisionWorld::new(&rig);
        let perceived = options
            .perceived_plant
            .then(|| PerceivedPlant::new(options.plant))
            .transpose()
            .map_err(|e| e.to_string())?;
        let row = match &mut devices.platform {
            Some(p) => p.state().map_err(|e| e.to_string())?.position,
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
            scanned: since,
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
            cycles: Vec::new(),
            skipped: Vec::new(),
        })
    }

    /// Uses `views` as the scan's survey (from [`survey_for`] on the same rig and options), so
    /// many runs on one rig solve it once.
    pub fn with_survey(mut self, views: SurveyViews) -> Self {
        self.survey = Some(views);
        self
    }

    /// The survey views, solved now if not yet.
    fn survey_views(&mut self) -> SurveyViews {
        self.survey
            .get_or_insert_with(|| survey_for(&self.rig, &self.options))
            .clone()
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
                    Err(reason) => fatal = Some(reason),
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
            reason,
        }
    }

    fn now(&self) -> Seconds {
        self.devices.clock.now()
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
            self.store(false)?;
            self.enter(Phase::Home, "gripper open");
        }
        self.actuate(ToolRole::Cutter, self.options.cutter_open)?;
        self.go_home()?;
        let first_survey = self.remembered.is_empty();
        let mut chosen = self.scan_and_select(first_survey)?;
        if chosen.is_none() && !first_survey {
            chosen = self.scan_and_select(true)?;
        }
        let Some((target, gripper, cutter)) = chosen else {
            return self.drive_for_one_beyond_reach();
        };
        if self.options.gates == Gates::Targets && !self.approve(Approval::Target)? {
            self.give_up(&target.centre, Failure::Operator, "target rejected".into());
            return Ok(true);
        }
        self.attempt = Some(Attempt {
            coarse: target.clone(),
            fine: None,
            marks: Vec::new(),
        });
        self.resync_plant();
        match self.harvest(&target, gripper, cutter) {
            Ok(()) => {
                self.finished.push(self.in_row(&target.centre));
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
                // An aborted or failed target is given up, unless its grasp and cut could not
                // be planned and a drive may bring it to the middle; after a take-over or an
                // e-stop the next scan decides (the operator may have picked it by hand).
                let at = self.in_row(&target.centre);
                if failure == Failure::PlanningTimeout
                    && self.phase == Phase::PlanHarvest
                    && self.drive_towards(&target).is_some()
                {
                    self.plan_failed.push(at);
                } else if matches!(stop, Stop::Failed(..) | Stop::Abort) {
                    self.finished.push(at);
                }
                self.close_cycle(Outcome::Failed { failure, detail });
                Err(stop)
            }
        }
    }

    /// The scan (with the survey or not) and the selection of a target.
    fn scan_and_select(
        &mut self,
        survey: bool,
    ) -> Result<Option<(PepperEstimate, Chosen, Chosen)>, Stop> {
        self.enter(
            Phase::Scan,
            if survey { "survey" } else { "look from home" },
        );
        let estimates = self.scan(survey)?;
        self.scanned = self.now();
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
        let end = self.now();
        let mark = |i: usize| attempt.marks.get(i).copied().unwrap_or(end);
        let times = PhaseTimes {
            perception_planning: self.compute.as_secs_f64(),
            scan: self.scanned - self.cycle_began,
            approach: mark(0) - self.scanned,
            cut: mark(1) - mark(0),
            storage: end - mark(1),
        };
        let record = CycleRecord {
            index: self.cycles.len(),
            target: attempt.coarse,
            fine: attempt.fine,
            span: (self.cycle_began, end),
            times,
            outcome,
            last_phase: self.phase,
            row: self.row,
        };
        (self.publish)(&Event::Cycle(Box::new(record.clone())));
        self.cycles.push(record);
    }

    fn mark(&mut self) {
        let now = self.now();
        if let Some(a) = &mut self.attempt {
            a.marks.push(now);
        }
    }

    /// Brings the rig back after a stop; `Ok(Some)` when another stop came on the way, `Err`
    /// when the harvester cannot go on.
    fn handle(&mut self, stop: Stop) -> Result<Option<Stop>, String> {
        if matches!(stop, Stop::Emergency | Stop::TakeOver) {
            // The plants may have been worked by hand: the next cycle surveys afresh.
            self.remembered.clear();
        }
        match stop {
            Stop::Unsupervised => {
                self.halt();
                Err("the operator's command channel closed: the arms were stopped".into())
            }
            Stop::Emergency => {
                self.enter(Phase::EStopped, "e-stop pressed");
                self.wait_for(Command::ResetEStop)
                    .map_err(|s| format!("{s:?}"))?;
                for arm in &mut self.devices.arms {
                    arm.clear_fault().map_err(|e| e.to_string())?;
                }
                Ok(None)
            }
            Stop::TakeOver => {
                self.enter(Phase::TakenOver, "taken over by the operator");
                match self.wait_for(Command::Release) {
                    Ok(()) => Ok(None),
                    Err(stop) => Ok(Some(stop)),
                }
            }
            Stop::Abort => {
                self.enter(Phase::Aborting, "aborted by the operator");
                self.recover()
            }
            Stop::Failed(failure, detail) => {
                if self.phase == Phase::Home || self.phase == Phase::Scan {
                    return Err(format!("{failure}: {detail}"));
                }
                self.enter(Phase::Aborting, &format!("{failure}: {detail}"));
                self.recover()
            }
            Stop::Lost(detail) => {
                self.remembered.clear();
                self.halt();
                let mut why = detail;
                // Latched: nothing is sent until the operator resets; a reset that cannot
                // reconnect latches again.
                loop {
                    self.enter(Phase::Faulted, &format!("{why}; reset to reconnect"));
                    self.wait_for(Command::ResetEStop)
                        .map_err(|s| format!("{s:?}"))?;
                    match self
                        .devices
                        .arms
                        .iter_mut()
                        .try_for_each(|arm| arm.clear_fault())
                    {
                        Ok(()) => break,
                        Err(e) => why = e.to_string(),
                    }
                }
                self.enter(Phase::Aborting, "reconnected: parking the arms");
                self.recover()
            }
        }
    }

    /// Stop, clear faults, open both tools, back both tools away along their axes, go home.
    fn recover(&mut self) -> Result<Option<Stop>, String> {
        let result = (|| {
            self.halt();
            self.settle()?;
            for arm in &mut self.devices.arms {
                arm.clear_fault().map_err(device)?;
            }
            let open = [
                (ToolRole::Cutter, self.options.cutter_open),
                (ToolRole::Gripper, self.options.gripper_open),
            ];
            for (role, percent) in open {
                self.actuate(role, percent)?;
            }
            self.back_away()?;
            self.go_home()
        })();
        match result {
            Ok(()) => Ok(None),
            Err(Stop::Failed(failure, detail)) => Err(format!(
                "cannot bring the arms back to safety ({failure}: {detail}); take over"
            )),
            Err(other) => Ok(Some(other)),
        }
    }

    /// Every tool in or near the plant backs straight out along its axis (as far as it can),
    /// so the way home does not sweep through the plant.
    fn back_away(&mut self) -> Result<(), Stop> {
        let current = self.joints()?;
        let near_plant = self.rig.config.workspace.min[0] - NEAR_PLANT;
        let lines: Vec<Line> = [self.gripper, self.cutter]
            .into_iter()
            .filter_map(|arm| {
                let tcp = self.rig.arms[arm].tcp_pose(&current[arm]);
                let at_home = (current[arm] - self.rig.arms[arm].home).amax() < 1e-3;
                (!at_home && tcp.translation.x > near_plant).then(|| {
                    let back = tcp.rotation * Vector3::z() * -self.options.grasp.retract;
                    Line {
                        arm,
                        target: Isometry3::from_parts(
                            Translation3::from(tcp.translation.vector + back),
                            tcp.rotation,
                        ),
                        min_fraction: 0.0,
                    }
                })
            })
            .collect();
        if lines.is_empty() {
            return Ok(());
        }
        self.execute(
            "back away",
            &Move::Lines(lines),
            false,
            Failure::PlanningTimeout,
        )
    }

    fn joints(&mut self) -> Result<Vec<Joints>, Stop> {
        self.devices
            .arms
            .iter_mut()
            .map(|a| a.state().map(|s| s.positions).map_err(device))
            .collect()
    }

    fn halt(&mut self) {
        // A stop that cannot be sent leaves nothing better to do; the device's own fault
        // handling takes over.
        for arm in &mut self.devices.arms {
            let _ = arm.stop();
        }
        if let Some(platform) = &mut self.devices.platform {
            let _ = platform.stop();
        }
    }

    /// Waits until every arm and the platform stand still, and takes the platform's position
    /// along the row.
    fn settle(&mut self) -> Result<(), Stop> {
        let deadline = self.now() + self.options.motion_grace;
        loop {
            let arm_moving = self.devices.arms.iter_mut().try_fold(false, |any, a| {
                a.state()
                    .map(|s| any || s.velocities.amax() > 1e-6)
                    .map_err(device)
            })?;
            let platform_moving = match &mut self.devices.platform {
                Some(p) => {
                    let state = p.state().map_err(device)?;
                    self.row = state.position;
                    state.moving
                }
                None => false,
            };
            if !arm_moving && !platform_moving {
                return Ok(());
            }
            if self.now() > deadline {
                let what = if arm_moving { "an arm" } else { "the platform" };
                return Err(Stop::Failed(
                    Failure::Device,
                    format!("{what} did not come to a stop"),
                ));
            }
            self.devices.clock.sleep(self.options.tick);
        }
    }

    /// The next command, checked against the phase and published; refused ones are dropped,
    /// settings applied. `Err` when the channel closed: the arms are stopped.
    fn next_command(&mut self) -> Result<Option<Command>, Stop> {
        loop {
            let command = match self.commands.try_recv() {
                Ok(command) => command,
                Err(TryRecvError::Empty) => return Ok(None),
                Err(TryRecvError::Disconnected) => {
                    self.halt();
                    return Err(Stop::Unsupervised);
                }
            };
            let result = admissible(self.phase, self.attempt.is_some(), command);
            let at = self.now();
            (self.publish)(&Event::Command {
                at,
                command,
                result: result.map_err(str::to_string),
            });
            match (result, command) {
                (Ok(()), Command::Set(setting)) => self.apply(setting),
                (Ok(()), _) => return Ok(Some(command)),
                (Err(_), _) => {}
            }
        }
    }

    /// Applies an operator's setting from the next decision on.
    fn apply(&mut self, setting: Setting) {
        match setting {
            Setting::Gates(gates) => self.options.gates = gates,
            Setting::Rule(rule) => self.options.rule = rule,
            Setting::SpeedPercent(percent) => {
                let share = f64::from(percent) / 100.0;
                let motion = &mut self.rig.config.motion;
                motion.max_joint_velocity = self.full_speed.max_joint_velocity * share;
                motion.max_joint_acceleration = self.full_speed.max_joint_acceleration * share;
            }
        }
    }

    /// Takes the commands that arrived while the harvester works: `Ok(true)` after a pause
    /// and resume (the caller plans its motion again).
    fn poll(&mut self) -> Result<bool, Stop> {
        let mut resumed = false;
        while let Some(command) = self.next_command()? {
            match command {
                Command::Pause => {
                    self.halt();
                    let back_to = self.phase;
                    self.enter(Phase::Paused, "paused by the operator");
                    self.wait_for(Command::Resume)?;
                    self.settle()?;
                    self.enter(back_to, "resumed by the operator");
                    resumed = true;
                }
                other => return Err(self.interrupt(other)),
            }
        }
        Ok(resumed)
    }

    /// The stop an abort, take-over or e-stop command means; the arms are stopped at once.
    fn interrupt(&mut self, command: Command) -> Stop {
        self.halt();
        match command {
            Command::EStop => Stop::Emergency,
            Command::TakeOver => Stop::TakeOver,
            _ => Stop::Abort,
        }
    }

    /// Waits in the current phase for `wanted`; an abort, take-over or e-stop (where the phase
    /// admits them) ends the wait instead.
    fn wait_for(&mut self, wanted: Command) -> Result<(), Stop> {
        loop {
            match self.next_command()? {
                Some(command) if command == wanted => return Ok(()),
                Some(command) => return Err(self.interrupt(command)),
                None => self.devices.clock.sleep(self.options.tick),
            }
        }
    }

    /// Waits for the operator's approval: `Ok(false)` when rejected.
    fn approve(&mut self, what: Approval) -> Result<bool, Stop> {
        let back_to = self.phase;
        self.enter(Phase::AwaitingApproval, &format!("{what:?} gate"));
        let at = self.now();
        (self.publish)(&Event::AwaitingApproval { at, what });
        let answer = loop {
            match self.next_command()? {
                Some(Command::Approve) => break true,
                Some(Command::Reject) => break false,
                Some(other) => return Err(self.interrupt(other)),
                None => self.devices.clock.sleep(self.options.tick),
            }
        };
        self.enter(
            back_to,
            if answer {
                "approved by the operator"
            } else {
                "rejected by the operator"
            },
        );
        Ok(answer)
    }

    fn perceive(&mut self, stage: Stage) -> Result<Vec<PepperEstimate>, Stop> {
        self.poll()?;
        let started = Instant::now();
        let result = self.perceiver.perceive(stage);
        let compute = started.elapsed();
        self.compute += compute;
        let perception = result.map_err(|e| Stop::Failed(Failure::Device, e.to_string()))?;
        self.plant_reported = perception.obstacles.is_some();
        // Only the close look places the plant well enough to plan around: centimetres of
        // error would shut the tools out of the peduncle's own branch (whole: the cutter aims
        // lower down the peduncle where the branch is in its way).
        if let (Stage::Fine, Some(obstacles)) = (stage, &perception.obstacles) {
            self.forget_plant();
            for (i, o) in obstacles.iter().enumerate() {
                self.add_plant(format!("plant {i}"), o);
            }
        }
        let at = self.now();
        (self.publish)(&Event::Perceived {
            at,
            stage,
            estimates: perception.estimates.clone(),
            views: perception.views.clone(),
            compute,
        });
        if perception.obstacles.is_none() {
            self.perceive_plant(&perception)?;
        }
        Ok(perception.estimates)
    }

    /// Folds a look's stems into the perceived plant and plans around it from now on, keeping
    /// out the fruit and peduncles seen this cycle. A look the map refuses leaves it as it was.
    fn perceive_plant(&mut self, perception: &Perception) -> Result<(), Stop> {
        if self.perceived.is_none() {
            return Ok(());
        }
        let q = self.joints()?;
        let started = Instant::now();
        let zones = self.target_keep_out();
        let now = self.now();
        let plant = self.perceived.as_mut().expect("checked above");
        let update = plant.integrate(&perception.views, now, &self.world, &q);
        plant.sync(&mut self.world, &zones);
        self.compute += started.elapsed();
        let event = Event::plant(now, plant.map(), update);
        (self.publish)(&event);
        Ok(())
    }

    /// Where the perceived plant must not block: the target's own fruit and peduncle, from its
    /// best estimate so far (the fine one once kept). Only the target's: every other pepper's
    /// peduncle, and the branch beyond the target's, stay obstacles.
    fn target_keep_out(&self) -> Vec<KeepOut> {
        self.attempt
            .as_ref()
            .map(|a| keep_out(a.fine.as_ref().unwrap_or(&a.coarse)).to_vec())
            .unwrap_or_default()
    }

    /// Puts the perceived plant into the planning world anew with the target's keep-out zones,
    /// and the branches assumed with it (after the target or its estimate changed).
    fn resync_plant(&mut self) {
        self.sync_plant(self.target_keep_out());
        self.assume_branches();
    }

    /// Puts the perceived plant into the planning world anew, leaving out the cells in `zones`.
    fn sync_plant(&mut self, zones: Vec<KeepOut>) {
        if let Some(plant) = self.perceived.as_mut() {
            plant.sync(&mut self.world, &zones);
        }
    }

    /// Looks from home, then (when `survey`) from each survey view and back home; a pepper
    /// seen twice (within `same_pepper`) keeps its first estimate. A survey view that cannot be
    /// planned is left out. Without a survey, the last survey's estimates are added to what home
    /// sees.
    fn scan(&mut self, survey: bool) -> Result<Vec<PepperEstimate>, Stop> {
        let mut estimates = self.perceive(Stage::Scan)?;
        let add = |estimates: &mut Vec<PepperEstimate>, more: Vec<PepperEstimate>, same| {
            for e in more {
                if !estimates
                    .iter()
                    .any(|k| (k.centre - e.centre).norm() < same)
                {
                    estimates.push(e);
                }
            }
        };
        let same = self.options.same_pepper;
        if !survey {
            add(&mut estimates, self.remembered.clone(), same);
            return Ok(estimates);
        }
        let views = self.survey_views();
        for view in views.iter() {
            if self.visit(view)? {
                let more = self.perceive(Stage::Scan)?;
                add(&mut estimates, more, same);
            }
        }
        self.remembered = estimates.clone();
        self.enter(Phase::Home, "survey done");
        // Back the way it came: each step between views is a proven straight move.
        for view in views.iter().rev().skip(1) {
            self.visit(view)?;
        }
        self.go_home()?;
        self.enter(Phase::Scan, "back home");
        Ok(estimates)
    }

    /// Both arms to a survey view; `Ok(false)` when it cannot be planned (the view is left out).
    fn visit(&mut self, view: &[(usize, Joints)]) -> Result<bool, Stop> {
        let motion = Move::Free {
            goals: view.to_vec(),
            wall: None,
        };
        match self.execute("survey view", &motion, false, Failure::PlanningTimeout) {
            Ok(()) => Ok(true),
            Err(Stop::Failed(..)) => Ok(false),
            Err(stop) => Err(stop),
        }
    }

    /// Puts a rigid part of the plant, reported by the perceiver, into the planning world.
    fn add_plant(&mut self, name: String, o: &PlantObstacle) {
        let id = self.add_capsule(name, o);
        self.plant.push(id);
    }

    /// Puts `o` into the planning world as a capsule named `name`.
    fn add_capsule(&mut self, name: impl Into<String>, o: &PlantObstacle) -> ObstacleId {
        let shape = SharedShape::capsule(o.from, o.to, o.radius);
        self.world.add_obstacle(name, shape, Isometry3::identity())
    }

    /// Takes the plant obstacles, reported and assumed, out of the planning world.
    fn forget_plant(&mut self) {
        let had_assumed = !self.assumed.is_empty();
        for id in self.plant.drain(..).chain(self.assumed.drain(..)) {
            self.world.remove_obstacle(id);
        }
        if had_assumed {
            let at = self.now();
            (self.publish)(&Event::Branches {
                at,
                assumed: Vec::new(),
                bridged: Vec::new(),
            });
        }
    }

    fn go_home(&mut self) -> Result<(), Stop> {
        let goals = (0..self.rig.arms.len())
            .map(|i| (i, self.rig.arms[i].home))
            .collect();
        self.execute(
            "both arms home",
            &Move::Free { goals, wall: None },
            false,
            Failure::PlanningTimeout,
        )
    }

    fn give_up(&mut self, centre: &Point3<f64>, failure: Failure, detail: String) {
        self.finished.push(self.in_row(centre));
        let skipped = Skipped {
            centre: *centre,
            row: self.row,
            failure,
            detail,
        };
        let at = self.now();
        (self.publish)(&Event::Skipped {
            at,
            skipped: skipped.clone(),
        });
        self.skipped.push(skipped);
    }

    /// The target by the rule among the estimates inside the workspace whose grasp and cut
    /// are both reachable from where the arms stand, with its pre-grasp solutions. Unreachable
    /// ones are given up, unless a drive could bring them in (kept in `beyond_reach`).
    fn select(
        &mut self,
        estimates: Vec<PepperEstimate>,
    ) -> Result<Option<(PepperEstimate, Chosen, Chosen)>, Stop> {
        let ws = self.rig.config.workspace;
        let mut pool = Vec::new();
        self.beyond_reach.clear();
        self.in_view = estimates.clone();
        self.assume_branches();
        for e in estimates {
            let at = self.in_row(&e.centre);
            let same = self.options.same_pepper;
            if near(&self.finished, &at, same) {
                continue;
            }
            // Its grasp and cut could not be planned from here.
            if near(&self.plan_failed, &at, same)
                && let Some(drive_to) = self.drive_towards(&e)
            {
                self.beyond_reach.push(BeyondReach {
                    centre: e.centre,
                    drive_to,
                });
                continue;
            }
            let margin = self.options.coarse_margin;
            let inside = (0..3)
                .all(|i| e.centre[i] >= ws.min[i] - margin && e.centre[i] <= ws.max[i] + margin);
            if !inside {
                let detail = format!(
                    "estimated at ({:.3}, {:.3}, {:.3}), outside the workspace",
                    e.centre.x, e.centre.y, e.centre.z
                );
                self.give_up(&e.centre, Failure::PoseOutOfWorkspace, detail);
                continue;
            }
            pool.push(e);
        }
        let middle = Point3::from(Vector3::from_fn(|i, _| (ws.min[i] + ws.max[i]) / 2.0));
        let key = |e: &PepperEstimate| match self.options.rule {
            TargetRule::Centre => (e.centre - middle).norm(),
            TargetRule::Highest => -e.centre.z,
        };
        pool.sort_by(|a, b| key(a).total_cmp(&key(b)));
        // Both arms move to pre-grasp together, so each is checked with the other where it
        // starts from in the rig's design: home.
        let homes = self.rig.homes();
        for e in pool {
            self.poll()?;
            let started = Instant::now();
            // Checked with its own fruit and peduncle kept out of the perceived plant.
            self.sync_plant(keep_out(&e).to_vec());
            let chosen = self.pre_grasp(&e, &homes);
            self.compute += started.elapsed();
            match chosen {
                Ok((gripper, cutter)) => {
                    let at = self.now();
                    let reason = match self.options.rule {
                        TargetRule::Centre => "reachable, closest to the workspace centre",
                        TargetRule::Highest => "reachable, highest",
                    };
                    (self.publish)(&Event::Target {
                        at,
                        estimate: Box::new(e.clone()),
                        reason: reason.into(),
                    });
                    return Ok(Some((e, gripper, cutter)));
                }
                Err(reason) => match self.drive_towards(&e) {
                    Some(drive_to) => self.beyond_reach.push(BeyondReach {
                        centre: e.centre,
                        drive_to,
                    }),
                    None => self.give_up(&e.centre, Failure::Unreachable, reason),
                },
            }
        }
        Ok(None)
    }

    /// A platform-frame point in the row's frame.
    fn in_row(&self, p: &Point3<f64>) -> Point3<f64> {
        p + Vector3::y() * self.row
    }

    /// Where along the row the platform would drive to bring `e` to the middle of the
    /// workspace: `None` without a platform, for a pepper near the middle already or driven
    /// for before, or beyond the row travel allowed.
    fn drive_towards(&self, e: &PepperEstimate) -> Option<f64> {
        self.devices.platform.as_ref()?;
        let ws = &self.rig.config.workspace;
        let off_middle = e.centre.y - (ws.min[1] + ws.max[1]) / 2.0;
        let before = near(
            &self.driven_for,
            &self.in_row(&e.centre),
            self.options.same_pepper,
        );
        let to = self.row + off_middle;
        (off_middle.abs() >= MIN_DRIVE
            && !before
            && (to - self.row_start).abs() <= self.options.row_travel)
            .then_some(to)
    }

    /// With nothing in reach: drives for the pepper beyond reach that needs the shortest drive
    /// (`Ok(true)`: the next cycle surveys from there); `Ok(false)` when there is none.
    fn drive_for_one_beyond_reach(&mut self) -> Result<bool, Stop> {
        let beyond = std::mem::take(&mut self.beyond_reach);
        let drive = |b: &&BeyondReach| (b.drive_to - self.row).abs();
        let Some(nearest) = beyond.iter().min_by(|a, b| drive(a).total_cmp(&drive(b))) else {
            return Ok(false);
        };
        let (c, to) = (nearest.centre, nearest.drive_to);
        let driven_for = self.in_row(&c);
        self.enter(
            Phase::Drive,
            &format!(
                "the pepper at ({:.3}, {:.3}, {:.3}) is beyond reach: driving {:+.2} m along the row",
                c.x,
                c.y,
                c.z,
                to - self.row
            ),
        );
        // What was seen from here is somewhere else from there.
        self.remembered.clear();
        self.forget_plant();
        self.drive(to)?;
        // Only a drive that arrived counts: one cut short is driven again.
        self.driven_for.push(driven_for);
        self.carried = Some((self.cycle_began, self.compute));
        Ok(true)
    }

    /// Drives the platform to `to` along the row and waits until it stands there; after a
    /// pause the drive goes on.
    fn drive(&mut self, to: f64) -> Result<(), Stop> {
        let deadline = self.now() + self.options.drive_timeout;
        let mut command = true;
        loop {
            let platform = self
                .devices
                .platform
                .as_mut()
                .expect("only a rig with a platform drives");
            if std::mem::take(&mut command) {
                platform.drive_to(to).map_err(device)?;
            }
            let state = platform.state().map_err(device)?;
            if state.position != self.row
                && let Some(plant) = &mut self.perceived
            {
                // The map is in the platform frame: the plant moved in it.
                plant.forget(&mut self.world);
            }
            self.row = state.position;
            if !state.moving && (state.position - to).abs() < 1e-6 {
                return Ok(());
            }
            if self.now() > deadline {
                self.halt();
                return Err(Stop::Failed(
                    Failure::Device,
                    format!(
                        "the platform did not reach {to:.3} m along the row within {:.0} s",
                        self.options.drive_timeout
                    ),
                ));
            }
            command = self.poll()?;
            self.devices.clock.sleep(self.options.tick);
        }
    }

    /// Both tools' candidates for a target, checked by IK and collision from `current` with the
    /// wall raised at the target. A coarse estimate without a peduncle gets a provisional cut
    /// point (6 cm up its axis) to look from; the fine estimate must find the real one.
    fn pre_grasp(
        &mut self,
        target: &PepperEstimate,
        current: &[Joints],
    ) -> Result<(Chosen, Chosen), String> {
        let mut looked_at = target.clone();
        if looked_at.cut_point.is_none() {
            looked_at.cut_point =
                Some(looked_at.centre + looked_at.axis.into_inner() * PROVISIONAL_CUT);
        }
        self.world.set_wall(Some(target.centre.y));
        let chosen = (|| {
            let g = self.choose_from(&looked_at, ToolRole::Gripper, current, 0, false)?;
            let c = self.choose_from(&looked_at, ToolRole::Cutter, current, 0, false)?;
            Ok((g.0, c.0))
        })();
        self.world.set_wall(None);
        chosen
    }

    /// The first feasible candidate of `role` at or after position `from` in the candidate
    /// order, and its position. With `here`, the arm is past its pre-grasp: every candidate
    /// starts from where the arm stands instead.
    fn choose_from(
        &mut self,
        estimate: &PepperEstimate,
        role: ToolRole,
        current: &[Joints],
        from: usize,
        here: bool,
    ) -> Result<(Chosen, usize), String> {
        let arm = self.arm_of(role);
        let mut all: Vec<Candidate> =
            candidates(estimate, role, &self.options.grasp).map_err(|e| e.to_string())?;
        if here {
            let standing = self.rig.arms[arm].tcp_pose(&current[arm]);
            for c in &mut all {
                c.pre_grasp = standing;
            }
        }
        let rest = all.get(from..).unwrap_or_default();
        let chosen = choose(
            &self.rig,
            &self.world,
            arm,
            current,
            rest,
            &self.options.grasp,
            &self.options.ik,
        )
        .map_err(|e| format!("{}: {e}", self.rig.arms[arm].name));
        let at = chosen.as_ref().ok().map(|chosen| {
            rest.iter()
                .position(|c| c.approach_start == chosen.candidate.approach_start)
                .map_or(all.len(), |k| from + k)
        });
        let now = self.now();
        let count = all.len();
        (self.publish)(&Event::Candidates {
            at: now,
            role,
            chosen: at.filter(|&k| k < count),
            candidates: all,
            first: from,
            from: current.to_vec(),
            wall: self.world.wall().map(|w| w.y),
        });
        Ok((chosen?, at.unwrap_or(count)))
    }

    /// Plans `motion` from where the arms stand, has it approved when `gated` and plans are
    /// gated, and runs it; after a pause it is planned again. A plan that cannot be made fails
    /// as `fails_as`.
    fn execute(
        &mut self,
        what: &str,
        motion: &Move,
        gated: bool,
        fails_as: Failure,
    ) -> Result<(), Stop> {
        loop {
            self.poll()?;
            let current = self.joints()?;
            let started = Instant::now();
            let planned = plan_move(&self.rig, &mut self.world, &current, motion, &self.options);
            let compute = started.elapsed();
            self.compute += compute;
            let schedule = planned.map_err(|e| Stop::Failed(fails_as, format!("{what}: {e}")))?;
            if schedule.motions.is_empty() {
                return Ok(());
            }
            let at = self.now();
            (self.publish)(&Event::Planned {
                at,
                what: what.to_string(),
                schedule: schedule.clone(),
                compute,
            });
            if gated && self.options.gates == Gates::Plans && !self.approve(Approval::Plan)? {
                return Err(Stop::Failed(
                    Failure::Operator,
                    format!("{what}: plan rejected"),
                ));
            }
            if !self.run_schedule(&schedule)? {
                return Ok(());
            }
        }
    }

    /// Runs a schedule on the arms, each motion at its start time; `Ok(true)` when a pause
    /// interrupted it (the arms have stopped).
    fn run_schedule(&mut self, schedule: &Schedule) -> Result<bool, Stop> {
        let began = self.now();
        let end = schedule.duration();
        let mut started = vec![false; schedule.motions.len()];
        loop {
            let t = self.now() - began;
            for (m, started) in schedule.motions.iter().zip(&mut started) {
                if !*started && t >= m.start - 1e-9 {
                    self.devices.arms[m.arm]
                        .execute(&m.trajectory)
                        .map_err(device)?;
                    *started = true;
                }
            }
            let mut busy = false;
            for m in &schedule.motions {
                let state = self.devices.arms[m.arm].state().map_err(device)?;
                if let Some(fault) = state.fault {
                    self.halt();
                    let failure = match fault {
                        ArmFault::Collision { .. } | ArmFault::SelfCollision { .. } => {
                            Failure::Collision
                        }
                        _ => Failure::Device,
                    };
                    let name = self.rig.arms[m.arm].name.clone();
                    return Err(Stop::Failed(failure, format!("{name}: {fault}")));
                }
                busy |= state.motion == ArmMotion::Executing;
            }
            if started.iter().all(|s| *s) && t >= end && !busy {
                return Ok(false);
            }
            if t > end + self.options.motion_grace {
                self.halt();
                return Err(Stop::Failed(
                    Failure::Device,
                    format!(
                        "a motion overran its {end:.2} s by more than {:.1} s",
                        self.options.motion_grace
                    ),
                ));
            }
            if self.poll()? {
                return Ok(true);
            }
            self.devices.clock.sleep(self.options.tick);
        }
    }

    /// Commands a tool to an opening and waits until it gets there.
    fn actuate(&mut self, role: ToolRole, percent: f64) -> Result<(), Stop> {
        'command: loop {
            self.tool(role).command(percent).map_err(device)?;
            let deadline = self.now() + self.options.tool_timeout;
            loop {
                if self.tool(role).state().map_err(device)?.settled() {
                    return Ok(());
                }
                if self.now() > deadline {
                    return Err(Stop::Failed(
                        Failure::Device,
                        format!("the {role:?} did not reach {percent:.0} % open").to_lowercase(),
                    ));
                }
                if self.poll()? {
                    continue 'command;
                }
                self.devices.clock.sleep(self.options.tick);
            }
        }
    }

    /// The index of the arm carrying `role`'s tool.
    fn arm_of(&self, role: ToolRole) -> usize {
        match role {
            ToolRole::Gripper => self.gripper,
            ToolRole::Cutter => self.cutter,
        }
    }

    fn tool(&mut self, role: ToolRole) -> &mut dyn Tool {
        match role {
            ToolRole::Gripper => self.devices.gripper.as_mut(),
            ToolRole::Cutter => self.devices.cutter.as_mut(),
        }
    }

    /// The fine estimate from the pre-grasp views: the estimate nearest the coarse one, kept
    /// when inside the workspace and within `max_fine_shift` of it; looked at twice before
    /// giving up. Perception slower than `fine_timeout` keeps the coarse estimate.
    fn fine_estimate(&mut self, coarse: &PepperEstimate) -> Result<PepperEstimate, Stop> {
        let mut why = (Failure::PoseOutOfWorkspace, String::new());
        for _ in 0..2 {
            let started = Instant::now();
            let estimates = self.perceive(Stage::Fine)?;
            if started.elapsed() > self.options.fine_timeout {
                return Ok(coarse.clone());
            }
            let nearest = estimates.into_iter().min_by(|a, b| {
                let d = |e: &PepperEstimate| (e.centre - coarse.centre).norm();
                d(a).total_cmp(&d(b))
            });
            let Some(fine) = nearest else {
                why = (
                    Failure::PoseOutOfWorkspace,
                    "the pre-grasp views found no pepper".into(),
                );
                continue;
            };
            let shift = (fine.centre - coarse.centre).norm();
            if shift > self.options.max_fine_shift {
                why = (
                    Failure::PoseOutOfWorkspace,
                    format!(
                        "the fine estimate is {:.0} mm from the coarse one",
                        shift * 1e3
                    ),
                );
            } else if !self.rig.config.workspace.contains(&fine.centre) {
                why = (
                    Failure::PoseOutOfWorkspace,
                    "the fine estimate lies outside the workspace".into(),
                );
            } else if fine.cut_point.is_none() {
                if coarse.cut_point.is_some() {
                    return Ok(coarse.clone());
                }
                why = (
                    Failure::PeduncleNotFound,
                    "no peduncle in the pre-grasp views".into(),
                );
                if let (Some(above), Some((shape, _))) =
                    (self.options.blind_cut_height, &fine.fitted)
                {
                    let mut blind = fine.clone();
                    blind.cut_point =
                        Some(fine.centre + fine.axis.into_inner() * (shape.c + above));
                    return Ok(blind);
                }
            } else {
                return Ok(fine);
            }
        }
        Err(Stop::Failed(why.0, why.1))
    }

    /// Without plant obstacles from the perceiver, plans around the branch each pepper in view
    /// must hang from: the one assumed at its peduncle's top ([`assumed_branch`]) and the one
    /// bridged to the perceived plant beyond its keep-out ([`bridged_branch`]); the target's
    /// from its best estimate (the fine one once kept), every other pepper's from the scan.
    /// The cutter's jaws are 12 mm thick: without the assumed branch they clip the target's on
    /// short peduncles (measured in full-perception campaigns: 16 % of trials, 5 % with it);
    /// with it, the cut is planned lower down the peduncle when the middle is too close. On
    /// plants of three peppers, the arms moving to pre-grasp hit the neighbours' branches where
    /// they join their peduncles (stalk pixels, not stem, so the map has no cells there) until
    /// those were assumed too.
    fn assume_branches(&mut self) {
        for id in self.assumed.drain(..) {
            self.world.remove_obstacle(id);
        }
        if !self.options.assume_branch || self.plant_reported {
            return;
        }
        let same = self.options.same_pepper;
        let target = self
            .attempt
            .as_ref()
            .map(|a| a.fine.as_ref().unwrap_or(&a.coarse));
        // The target's scan estimate is the attempt's coarse one.
        let coarse = self.attempt.as_ref().map(|a| a.coarse.centre);
        let others = self
            .in_view
            .iter()
            .filter(|e| coarse.is_none_or(|c| (e.centre - c).norm() >= same));
        let map = self.perceived.as_ref().map(PerceivedPlant::map);
        let (mut assumed, mut bridged) = (Vec::new(), Vec::new());
        for e in others.chain(target) {
            assumed.extend(assumed_branch(e));
            bridged.extend(map.and_then(|m| bridged_branch(e, m.centres())));
        }
        let named = assumed
            .iter()
            .map(|o| ("assumed branch", o))
            .chain(bridged.iter().map(|o| ("bridged branch", o)));
        let ids: Vec<ObstacleId> = named.map(|(name, o)| self.add_capsule(name, o)).collect();
        self.assumed = ids;
        let at = self.now();
        (self.publish)(&Event::Branches {
            at,
            assumed,
            bridged,
        });
    }

    /// Before anything touches the fruit: a grasp from where the gripper stands, and a cut with
    /// the gripper holding there, must both solve (a fruit held but not cuttable is worse than
    /// one left alone). Gives the position of the grasp candidate the cut fits with.
    fn check_harvest(&mut self, fine: &PepperEstimate) -> Result<usize, Stop> {
        self.poll()?;
        let standing = self.joints()?;
        let started = Instant::now();
        // The cut is checked with the gripper at its grasp, and which grasp decides whether
        // the cutter's body still fits beside the gripper's palm: when no cut fits one grasp,
        // the next feasible grasp is tried with every cut again.
        let mut from = 0;
        let mut why = Vec::new();
        let checked = loop {
            let grasp = self.choose_from(fine, ToolRole::Gripper, &standing, from, true);
            let (grasp, at) = match grasp {
                Ok(found) => found,
                Err(e) => {
                    why.push(e);
                    break Err(why.join("; then "));
                }
            };
            let mut current = standing.clone();
            current[self.gripper] = grasp.target;
            match self.choose_from(fine, ToolRole::Cutter, &current, 0, true) {
                Ok(_) => break Ok(at),
                Err(e) => {
                    why.push(format!(
                        "with the grasp at {}: {e}",
                        grasp.candidate.label()
                    ));
                    from = at + 1;
                }
            }
        };
        self.compute += started.elapsed();
        checked.map_err(|e| Stop::Failed(Failure::PlanningTimeout, e))
    }

    /// Moves tool `role` to its candidate's approach start and straight in to its target,
    /// trying candidates from position `first` on and the next feasible one when one cannot
    /// be planned.
    fn approach(
        &mut self,
        estimate: &PepperEstimate,
        role: ToolRole,
        first: usize,
    ) -> Result<Chosen, Stop> {
        let arm = self.arm_of(role);
        let mut from = first;
        let mut why: Vec<String> = Vec::new();
        for _ in 0..self.options.candidate_tries {
            let current = self.joints()?;
            let started = Instant::now();
            let chosen = self.choose_from(estimate, role, &current, from, true);
            self.compute += started.elapsed();
            let (chosen, at) = match chosen {
                Ok(found) => found,
                Err(e) => {
                    why.push(e);
                    break;
                }
            };
            from = at + 1;
            let name = self.rig.arms[arm].name.clone();
            let to_start = Move::Free {
                goals: vec![(arm, chosen.approach_start)],
                wall: None,
            };
            let min_fraction = match role {
                ToolRole::Gripper => self.options.min_approach_fraction,
                ToolRole::Cutter => self.options.min_cut_fraction,
            };
            let line = Move::Lines(vec![Line {
                arm,
                target: chosen.candidate.target,
                min_fraction,
            }]);
            let done = self
                .execute(
                    &format!("{name} to its approach"),
                    &to_start,
                    true,
                    Failure::PlanningTimeout,
                )
                .and_then(|()| {
                    self.execute(
                        &format!("{name} straight in"),
                        &line,
                        true,
                        Failure::PlanningTimeout,
                    )
                });
            match done {
                Ok(()) => return Ok(chosen),
                Err(Stop::Failed(Failure::PlanningTimeout, e)) => {
                    why.push(format!("{}: {e}", chosen.candidate.label()))
                }
                Err(other) => return Err(other),
            }
        }
        Err(Stop::Failed(Failure::PlanningTimeout, why.join("; then ")))
    }

    /// Both arms home, then the gripper over the bin and open; plans are gated when `gated`.
    fn store(&mut self, gated: bool) -> Result<(), Stop> {
        // Through home: the straight way from the plant to the bin can sweep the held fruit
        // and the palm through branches; home is clear of them.
        self.back_away()?;
        self.go_home()?;
        let current = self.joints()?;
        let started = Instant::now();
        let storage = storage_configuration(
            &self.rig,
            &self.world,
            self.gripper,
            &current,
            &self.options.grasp,
            &self.options.ik,
        );
        self.compute += started.elapsed();
        let storage = storage.map_err(|e| Stop::Failed(Failure::StorageTimeout, e.to_string()))?;
        let to_bin = Move::Free {
            goals: vec![(self.gripper, storage)],
            wall: None,
        };
        self.execute(
            "gripper to the bin",
            &to_bin,
            gated,
            Failure::StorageTimeout,
        )?;
        self.actuate(ToolRole::Gripper, self.options.gripper_open)
    }

    /// Everything from the pre-grasp move to the fruit in the bin and the arms home.
    fn harvest(
        &mut self,
        target: &PepperEstimate,
        gripper: Chosen,
        cutter: Chosen,
    ) -> Result<(), Stop> {
        self.enter(Phase::PreGrasp, "target selected");
        let to_pre_grasp = Move::Free {
            goals: vec![
                (self.gripper, gripper.pre_grasp),
                (self.cutter, cutter.pre_grasp),
            ],
            wall: Some(target.centre.y),
        };
        self.execute(
            "both arms to pre-grasp",
            &to_pre_grasp,
            true,
            Failure::PlanningTimeout,
        )?;
        self.enter(Phase::FineEstimate, "at pre-grasp");
        let fine = self.fine_estimate(target)?;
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
        self.mark();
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
        self.execute("both tools back", &back, true, Failure::PlanningTimeout)?;
        self.mark();
        self.enter(Phase::Store, "retracted");
        self.store(true)?;
        self.enter(Phase::Home, "fruit let go over the bin");
        self.go_home()
    }
}
