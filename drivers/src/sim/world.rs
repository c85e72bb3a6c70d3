//! The simulated world: both arms, their tools and the plant row, stepped in simulated time.
//!
//! Each physics step moves the arms and tools, checks for collisions (every
//! [`SimConfig::collision_every`] steps), applies the harvest rules on tool transitions, and
//! carries held fruit with the gripper. The platform drives along the row: the world is kept in
//! the platform frame, so the plant row (and fruit lying on the ground) moves the other way.
//! Everything is deterministic: the same rig, scene, config and command sequence give the same
//! states and events.

use nalgebra::{Isometry3, Point3, Vector3};
use parry3d_f64::shape::SharedShape;
use thiserror::Error;
use vader_core::collision::{CollisionWorld, ObstacleId, Part};
use vader_core::hal::{
    ArmFault, ArmState, CommandRefusal, HalError, PlatformState, ToolKind, ToolState,
};
use vader_core::robot::{Joints, Rig};
use vader_core::trajectory::JointTrajectory;

use super::arm::{ArmCommand, SimArm};
use super::config::{SimConfig, SimConfigError};
use super::harvest::{self, HarvestEvent, PepperState};
use super::tool::SimTool;
use vader_core::scene::{Scene, SceneError};

/// A trajectory may start this far (rad, any joint) from where the arm stands.
pub const START_TOLERANCE: f64 = 0.01;

/// The world could not be built.
#[derive(Debug, Error)]
pub enum SimError {
    /// The simulator configuration is unusable.
    #[error("simulator config: {0}")]
    Config(#[from] SimConfigError),
    /// The scene is unusable.
    #[error("scene: {0}")]
    Scene(#[from] SceneError),
    /// An arm carries a tool the simulator does not know.
    #[error("rig: arm {arm}: unknown tool {tool:?}")]
    UnknownTool {
        /// The arm's name.
        arm: String,
        /// The tool it names.
        tool: String,
    },
    /// The rig does not have exactly one arm with this tool.
    #[error("rig: the simulator needs exactly one {0:?} arm")]
    ToolCount(ToolKind),
}

/// Something the world reports, with the simulated time it happened.
#[derive(Debug, Clone, PartialEq)]
pub enum WorldEvent {
    /// A harvest rule fired.
    Harvest(HarvestEvent),
    /// An arm collided and stopped.
    Collision {
        /// Arm index.
        arm: usize,
        /// The fault it reports.
        fault: ArmFault,
    },
}

/// The whole simulated world.
pub struct SimWorld {
    rig: Rig,
    scene: Scene,
    config: SimConfig,
    time: f64,
    steps: u64,
    arms: Vec<SimArm>,
    tools: Vec<(ToolKind, SimTool)>,
    last_free: Vec<Joints>,
    peppers: Vec<PepperState>,
    collision: CollisionWorld,
    plant: Vec<ObstacleId>,
    events: Vec<(f64, WorldEvent)>,
    gripper_closed: bool,
    cutter_armed: bool,
    /// The platform's position along the row and where it is driving to, m.
    platform: (f64, f64),
    observer: Option<Observer>,
}

/// What is called with the world at a steady rate of simulated time as it steps.
struct Observer {
    period: f64,
    next: f64,
    call: Box<dyn FnMut(&SimWorld) + Send>,
}

/// The name the platform reports in errors.
const PLATFORM: &str = "platform";

impl SimWorld {
    /// Builds the world with every arm at home, tools open and every pepper hanging.
    pub fn new(rig: Rig, scene: Scene, config: SimConfig) -> Result<Self, SimError> {
        config.validate()?;
        scene.validate()?;
        let mut tools = Vec::new();
        for arm in &rig.config.arms {
            let kind = match arm.tool.as_str() {
                "gripper" => ToolKind::Gripper,
                "cutter" => ToolKind::Cutter,
                other => {
                    return Err(SimError::UnknownTool {
                        arm: arm.name.clone(),
                        tool: other.to_string(),
                    });
                }
            };
            let tool_config = match kind {
                ToolKind::Gripper => config.gripper,
                ToolKind::Cutter => config.cutter,
            };
            tools.push((kind, SimTool::new(tool_config)));
        }
        for kind in [ToolKind::Gripper, ToolKind::Cutter] {
            if tools.iter().filter(|(k, _)| *k == kind).count() != 1 {
                return Err(SimError::ToolCount(kind));
            }
        }
        let motion = rig.config.motion;
        let arms: Vec<SimArm> = rig
            .arms
            .iter()
            .map(|a| SimArm::new(&a.name, a.home, a.joint_limits(&motion)))
            .collect();
        let mut collision = CollisionWorld::new(&rig);
        let plant = add_plant_obstacles(&mut collision, &scene);
        let last_free = arms.iter().map(|a| a.positions).collect();
        let peppers = vec![PepperState::Hanging; scene.peppers.len()];
        Ok(SimWorld {
            rig,
            scene,
            config,
            time: 0.0,
            steps: 0,
            arms,
            tools,
            last_free,
            peppers,
            collision,
            plant,
            events: Vec::new(),
            gripper_closed: false,
            cutter_armed: true,
            platform: (0.0, 0.0),
            observer: None,
        })
    }

    /// Calls `call` with the world every `period` simulated seconds from now on, after the
    /// step that reaches each (a recorder's device sampler; one observer at a time).
    pub fn observe(&mut self, period: f64, call: impl FnMut(&SimWorld) + Send + 'static) {
        let period = period.max(self.config.physics_step);
        self.observer = Some(Observer {
            period,
            next: self.time + period,
            call: Box::new(call),
        });
    }

    /// The rig the world simulates.
    pub fn rig(&self) -> &Rig {
        &self.rig
    }

    /// The scene as the platform sees it now (fruit poses as they hung at the start): as
    /// generated, moved by minus the platform's position along the row.
    pub fn scene(&self) -> &Scene {
        &self.scene
    }

    /// The simulator configuration.
    pub fn config(&self) -> &SimConfig {
        &self.config
    }

    /// The platform's state.
    pub fn platform_state(&self) -> PlatformState {
        let (position, target) = self.platform;
        PlatformState {
            stamp: self.time,
            position,
            target,
            moving: position != target,
        }
    }

    /// Starts the platform driving to `position` along the row; refused outside its travel,
    /// while an arm moves, or while the gripper holds a fruit still on the plant.
    pub fn drive_to(&mut self, position: f64) -> Result<(), HalError> {
        let refuse = |reason: CommandRefusal| {
            Err(HalError::Refused {
                device: PLATFORM.into(),
                reason,
            })
        };
        let travel = self.config.platform.travel;
        if !position.is_finite() || position.abs() > travel {
            return refuse(CommandRefusal::BeyondTravel { position, travel });
        }
        if let Some(arm) = self.arms.iter().find(|a| a.velocities.amax() > 1e-6) {
            return refuse(CommandRefusal::ArmMoving(arm.name.clone()));
        }
        if self
            .peppers
            .iter()
            .any(|p| matches!(p, PepperState::HeldAttached { .. }))
        {
            return refuse(CommandRefusal::HoldingAttachedFruit);
        }
        self.platform.1 = position;
        Ok(())
    }

    /// Brakes the platform where it is.
    pub fn stop_platform(&mut self) {
        self.platform.1 = self.platform.0;
    }

    /// Drives the platform one step towards its target: the plant row and the fruit on the
    /// ground move the other way.
    fn drive_step(&mut self, dt: f64) {
        let (position, target) = self.platform;
        if position == target {
            return;
        }
        let reach = self.config.platform.speed * dt;
        let step = (target - position).clamp(-reach, reach);
        self.platform.0 = if (target - position).abs() <= reach {
            target
        } else {
            position + step
        };
        let by = Vector3::y() * -step;
        self.scene.translate(&by);
        for state in &mut self.peppers {
            if let PepperState::Dropped { pose } = state {
                pose.translation.vector += by;
            }
        }
        for id in self.plant.drain(..) {
            self.collision.remove_obstacle(id);
        }
        self.plant = add_plant_obstacles(&mut self.collision, &self.scene);
    }

    /// Simulated time, s.
    pub fn time(&self) -> f64 {
        self.time
    }

    /// Current joint positions of every arm.
    pub fn joints(&self) -> Vec<Joints> {
        self.arms.iter().map(|a| a.positions).collect()
    }

    /// Index of the arm carrying `kind`.
    pub fn tool_arm(&self, kind: ToolKind) -> usize {
        self.tools
            .iter()
            .position(|(k, _)| *k == kind)
            .expect("checked at construction")
    }

    /// Where each pepper is in its harvest.
    pub fn pepper_states(&self) -> &[PepperState] {
        &self.peppers
    }

    /// The current pose of pepper `i` (hanging, in the gripper or where it fell).
    pub fn pepper_pose(&self, i: usize) -> Isometry3<f64> {
        match self.peppers[i] {
            PepperState::Hanging => self.scene.peppers[i].pose,
            PepperState::HeldAttached { grip } | PepperState::HeldFree { grip } => {
                self.tcp_pose(self.tool_arm(ToolKind::Gripper)) * grip
            }
            PepperState::Dropped { pose } | PepperState::Harvested { pose } => pose,
        }
    }

    /// Every event so far, with its time.
    pub fn events(&self) -> &[(f64, WorldEvent)] {
        &self.events
    }

    /// Tool centre point of arm `arm`, platform frame.
    pub fn tcp_pose(&self, arm: usize) -> Isometry3<f64> {
        self.rig.arms[arm].tcp_pose(&self.arms[arm].positions)
    }

    /// The palm camera's optical frame of arm `arm`, platform frame.
    pub fn camera_pose(&self, arm: usize) -> Option<Isometry3<f64>> {
        self.rig.arms[arm].camera_pose(&self.arms[arm].positions)
    }

    /// State report of arm `arm`.
    pub fn arm_state(&self, arm: usize) -> ArmState {
        let a = &self.arms[arm];
        ArmState {
            stamp: self.time,
            positions: a.positions,
            velocities: a.velocities,
            motion: a.motion(),
            fault: a.fault.clone(),
        }
    }

    fn refuse_if_faulted(&self, arm: usize) -> Result<(), HalError> {
        match &self.arms[arm].fault {
            Some(fault) => Err(HalError::Faulted {
                device: self.arms[arm].name.clone(),
                fault: fault.clone(),
            }),
            None => Ok(()),
        }
    }

    /// Starts a trajectory on arm `arm` (checked against the limits and the current position).
    pub fn execute(&mut self, arm: usize, trajectory: &JointTrajectory) -> Result<(), HalError> {
        self.refuse_if_faulted(arm)?;
        let a = &self.arms[arm];
        let device = a.name.clone();
        trajectory
            .check_limits(&a.limits)
            .map_err(|error| HalError::Trajectory {
                device: device.clone(),
                error,
            })?;
        let gap = (trajectory.start() - a.positions).amax();
        if gap > START_TOLERANCE {
            return Err(HalError::Refused {
                device,
                reason: CommandRefusal::StartsAway {
                    gap,
                    tolerance: START_TOLERANCE,
                },
            });
        }
        if a.velocities.amax() > 1e-6 && !matches!(a.command, ArmCommand::Trajectory { .. }) {
            return Err(HalError::Refused {
                device,
                reason: CommandRefusal::Moving,
            });
        }
        self.arms[arm].command = ArmCommand::Trajectory {
            trajectory: trajectory.clone(),
            start: self.time,
        };
        Ok(())
    }

    /// Sets the servo target of arm `arm` (inside the joint limits).
    pub fn servo(&mut self, arm: usize, target: &Joints) -> Result<(), HalError> {
        self.refuse_if_faulted(arm)?;
        let a = &self.arms[arm];
        if target.iter().any(|v| !v.is_finite()) {
            return Err(HalError::Refused {
                device: a.name.clone(),
                reason: CommandRefusal::TargetNotFinite,
            });
        }
        if let Some(j) = (0..target.len())
            .find(|&j| target[j] < a.limits.lower[j] || target[j] > a.limits.upper[j])
        {
            return Err(HalError::Refused {
                device: a.name.clone(),
                reason: CommandRefusal::TargetOutOfLimits {
                    joint: j + 1,
                    value: target[j],
                },
            });
        }
        self.arms[arm].command = ArmCommand::Servo(*target);
        Ok(())
    }

    /// Brakes arm `arm` to a stop.
    pub fn stop(&mut self, arm: usize) {
        self.arms[arm].command = ArmCommand::Stop;
    }

    /// Clears arm `arm`'s fault.
    pub fn clear_fault(&mut self, arm: usize) {
        self.arms[arm].fault = None;
        self.arms[arm].command = ArmCommand::Hold;
    }

    /// Puts arm `arm` at `positions`, standing: the hardware-in-the-loop rig's controllers move
    /// the arms, and the world follows them for its contacts, its fruit and its cameras. A
    /// collision still halts the arm here and says so ([`SimWorld::arm_state`]'s fault).
    pub fn place_arm(&mut self, arm: usize, positions: &Joints) {
        let a = &mut self.arms[arm];
        if a.fault.is_none() {
            a.positions = *positions;
            a.velocities = Joints::zeros();
            a.command = ArmCommand::Hold;
        }
    }

    /// Puts the tool on arm `arm` at an opening, percent (the rig's tool servo moves it).
    pub fn place_tool(&mut self, arm: usize, open_percent: f64) {
        let tool = &mut self.tools[arm].1;
        tool.open_percent = open_percent.clamp(0.0, 100.0);
        tool.target_percent = tool.open_percent;
    }

    /// Whether the gripper holds a pepper (attached or cut free).
    pub fn holds_pepper(&self) -> bool {
        self.peppers.iter().any(|p| {
            matches!(
                p,
                PepperState::HeldAttached { .. } | PepperState::HeldFree { .. }
            )
        })
    }

    /// Commands the tool on arm `arm` to an opening in percent.
    pub fn command_tool(&mut self, arm: usize, open_percent: f64) -> Result<(), HalError> {
        if !(0.0..=100.0).contains(&open_percent) {
            return Err(HalError::Refused {
                device: format!("{}/{:?}", self.arms[arm].name, self.tools[arm].0).to_lowercase(),
                reason: CommandRefusal::OpeningOutOfRange(open_percent),
            });
        }
        self.tools[arm].1.target_percent = open_percent;
        Ok(())
    }

    /// State report of the tool on arm `arm`.
    pub fn tool_state(&self, arm: usize) -> ToolState {
        let t = &self.tools[arm].1;
        ToolState {
            stamp: self.time,
            open_percent: t.open_percent,
            target_percent: t.target_percent,
            holding: false,
        }
    }

    /// Runs physics steps until simulated time reaches `t` (no step is split).
    pub fn advance_to(&mut self, t: f64) {
        while self.time + 0.5 * self.config.physics_step <= t {
            self.step();
        }
    }

    /// Runs `dt` seconds of physics.
    pub fn advance(&mut self, dt: f64) {
        self.advance_to(self.time + dt);
    }

    /// One physics step.
    pub fn step(&mut self) {
        let dt = self.config.physics_step;
        self.steps += 1;
        self.time = self.steps as f64 * dt;
        for arm in &mut self.arms {
            arm.step(self.time, dt);
        }
        for (_, tool) in &mut self.tools {
            tool.step(dt);
        }
        self.drive_step(dt);
        if self
            .steps
            .is_multiple_of(self.config.collision_every as u64)
        {
            self.check_collisions();
        }
        self.apply_harvest_rules();
        if let Some(mut observer) = self.observer.take() {
            if self.time >= observer.next - 1e-9 {
                (observer.call)(self);
                while observer.next <= self.time + 1e-9 {
                    observer.next += observer.period;
                }
            }
            self.observer = Some(observer);
        }
    }

    fn check_collisions(&mut self) {
        let q = self.joints();
        if self.collision.is_free(&q) {
            self.last_free = q;
            return;
        }
        let contacts = self.collision.contacts(&q);
        let mut faults: Vec<Option<ArmFault>> = vec![None; self.arms.len()];
        for contact in &contacts {
            for (this, other) in [(&contact.a, &contact.b), (&contact.b, &contact.a)] {
                let Part::Link { arm, link } = this else {
                    continue;
                };
                let Some(i) = self.rig.arm_index(arm) else {
                    continue;
                };
                if faults[i].is_some() {
                    continue;
                }
                faults[i] = Some(match other {
                    Part::Link {
                        arm: other_arm,
                        link: other_link,
                    } if other_arm == arm => ArmFault::SelfCollision {
                        link: link.clone(),
                        with: other_link.clone(),
                    },
                    other => ArmFault::Collision {
                        link: link.clone(),
                        with: other.to_string(),
                    },
                });
            }
        }
        for (i, fault) in faults.into_iter().enumerate() {
            if let Some(fault) = fault {
                let last_free = self.last_free[i];
                self.arms[i].halt_with(fault.clone(), last_free);
                self.events
                    .push((self.time, WorldEvent::Collision { arm: i, fault }));
            }
        }
    }

    fn apply_harvest_rules(&mut self) {
        let rules = self.config.harvest;
        let gripper = self.tool_arm(ToolKind::Gripper);
        let cutter = self.tool_arm(ToolKind::Cutter);
        let grip_open = self.tools[gripper].1.open_percent;
        let cut_open = self.tools[cutter].1.open_percent;

        if !self.gripper_closed && grip_open <= rules.grasp_closed_percent {
            self.gripper_closed = true;
            self.close_gripper(gripper);
        } else if self.gripper_closed && grip_open >= rules.release_open_percent {
            self.gripper_closed = false;
            self.open_gripper(gripper);
        }
        if cut_open >= rules.cut_armed_percent {
            self.cutter_armed = true;
        } else if self.cutter_armed && cut_open <= rules.cut_closed_percent {
            self.cutter_armed = false;
            self.close_cutter(cutter);
        }
        self.check_slip(gripper);
    }

    fn close_gripper(&mut self, gripper: usize) {
        let tcp = self.tcp_pose(gripper);
        let rules = self.config.harvest;
        let mut nearest: Option<(usize, f64)> = None;
        for i in 0..self.peppers.len() {
            if !matches!(self.peppers[i], PepperState::Hanging) {
                continue;
            }
            let pose = self.scene.peppers[i].pose;
            if let Some(grip) = harvest::grasp(&tcp, &pose, &rules) {
                self.peppers[i] = PepperState::HeldAttached { grip };
                self.events.push((
                    self.time,
                    WorldEvent::Harvest(HarvestEvent::Grasped { pepper: i }),
                ));
                return;
            }
            let d = (pose.translation.vector - tcp.translation.vector).norm();
            if nearest.is_none_or(|(_, n)| d < n) {
                nearest = Some((i, d));
            }
        }
        self.events.push((
            self.time,
            WorldEvent::Harvest(HarvestEvent::GraspMissed {
                nearest: nearest.map(|n| n.0),
                distance: nearest.map_or(f64::INFINITY, |n| n.1),
            }),
        ));
    }

    fn open_gripper(&mut self, gripper: usize) {
        let tcp = self.tcp_pose(gripper);
        let c = &self.rig.config;
        for i in 0..self.peppers.len() {
            match self.peppers[i] {
                PepperState::HeldAttached { .. } => self.peppers[i] = PepperState::Hanging,
                PepperState::HeldFree { grip } => {
                    let (pose, in_bin) = harvest::drop_fruit(
                        &(tcp * grip),
                        &self.scene.peppers[i],
                        c.bin.centre,
                        c.bin.size,
                        c.ground.z,
                    );
                    self.peppers[i] = if in_bin {
                        PepperState::Harvested { pose }
                    } else {
                        PepperState::Dropped { pose }
                    };
                    let event = if in_bin {
                        HarvestEvent::Harvested { pepper: i }
                    } else {
                        HarvestEvent::Dropped { pepper: i }
                    };
                    self.events.push((self.time, WorldEvent::Harvest(event)));
                }
                _ => {}
            }
        }
    }

    fn close_cutter(&mut self, cutter: usize) {
        let tcp = self.tcp_pose(cutter);
        let rules = self.config.harvest;
        let mut nearest: Option<(usize, f64)> = None;
        for i in 0..self.peppers.len() {
            if !self.peppers[i].attached() {
                continue;
            }
            let peduncle = self.peduncle(i);
            match harvest::blade_crossing(&tcp, &peduncle, &rules) {
                Ok(_) => {
                    let held = self.peppers[i].grip();
                    self.peppers[i] = match held {
                        Some(grip) => PepperState::HeldFree { grip },
                        None => {
                            let c = &self.rig.config;
                            let (pose, in_bin) = harvest::drop_fruit(
                                &self.scene.peppers[i].pose,
                                &self.scene.peppers[i],
                                c.bin.centre,
                                c.bin.size,
                                c.ground.z,
                            );
                            if in_bin {
                                PepperState::Harvested { pose }
                            } else {
                                PepperState::Dropped { pose }
                            }
                        }
                    };
                    self.events.push((
                        self.time,
                        WorldEvent::Harvest(HarvestEvent::Cut {
                            pepper: i,
                            held: held.is_some(),
                        }),
                    ));
                    if held.is_none() {
                        self.events.push((
                            self.time,
                            WorldEvent::Harvest(HarvestEvent::Dropped { pepper: i }),
                        ));
                    }
                    return;
                }
                Err(miss) => {
                    let offset = miss.coords.norm();
                    if nearest.is_none_or(|(_, n)| offset < n) {
                        nearest = Some((i, offset));
                    }
                }
            }
        }
        self.events.push((
            self.time,
            WorldEvent::Harvest(HarvestEvent::CutMissed {
                nearest: nearest.map(|n| n.0),
                offset: nearest.map_or(f64::INFINITY, |n| n.1),
            }),
        ));
    }

    /// Peduncle centreline of pepper `i` where it hangs, platform frame. While held and attached,
    /// the fruit end follows the fruit (the stem end stays on the branch).
    pub fn peduncle(&self, i: usize) -> Vec<Point3<f64>> {
        let pepper = &self.scene.peppers[i];
        let points = pepper.peduncle_points();
        let PepperState::HeldAttached { .. } = self.peppers[i] else {
            return points;
        };
        let moved: Vector3<f64> =
            self.pepper_pose(i).translation.vector - pepper.pose.translation.vector;
        let n = points.len() as f64 - 1.0;
        points
            .iter()
            .enumerate()
            .map(|(k, p)| p + moved * (1.0 - k as f64 / n))
            .collect()
    }

    fn check_slip(&mut self, gripper: usize) {
        for i in 0..self.peppers.len() {
            if let PepperState::HeldAttached { grip } = self.peppers[i] {
                let pulled = (self.tcp_pose(gripper) * grip).translation.vector
                    - self.scene.peppers[i].pose.translation.vector;
                if pulled.norm() > self.config.harvest.slip_distance {
                    self.peppers[i] = PepperState::Hanging;
                    self.events.push((
                        self.time,
                        WorldEvent::Harvest(HarvestEvent::Slipped { pepper: i }),
                    ));
                }
            }
        }
    }
}

/// Stems and branches are rigid: the arms must not hit them. Leaves and fruit are soft.
fn add_plant_obstacles(world: &mut CollisionWorld, scene: &Scene) -> Vec<ObstacleId> {
    let stems = scene.stems.iter().enumerate().map(|(i, stem)| {
        let base = Point3::from(stem.base);
        let top = base + Vector3::z() * stem.height;
        (format!("stem {i}"), base, top, stem.radius)
    });
    let branches = scene.branches.iter().enumerate().map(|(i, branch)| {
        let (from, to) = (Point3::from(branch.from), Point3::from(branch.to));
        (format!("branch {i}"), from, to, branch.radius)
    });
    stems
        .chain(branches)
        .map(|(name, a, b, radius)| {
            world.add_obstacle(
                name,
                SharedShape::capsule(a, b, radius),
                Isometry3::identity(),
            )
        })
        .collect()
}
