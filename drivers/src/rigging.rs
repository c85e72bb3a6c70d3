//! The robot's devices, each opened once and shared by whoever drives or watches it (the
//! harvester, the teleop follower, a console's sampler): per arm the simulator's or an xArm
//! controller's, per tool the simulator's or a Dynamixel servo's, per palm camera a RealSense
//! D405 where the file names one (the simulator's cameras need a renderer, which their user
//! brings), the simulated platform and clock. Built from a devices file
//! ([`Rigging::configured`]), or all simulated.
//!
//! A device that cannot be opened (no answer at its address, a silent servo) is not fatal: it is
//! reported, and stands in the rigging as an offline device whose every command fails with
//! `Disconnected` and that reason, so a console stays up and the harvester stops safely.

use std::sync::{Arc, Mutex, MutexGuard, PoisonError};
use std::time::Duration;

use vader_core::camera::Intrinsics;
use vader_core::collision::CollisionWorld;
use vader_core::hal::{
    Arm, ArmState, CameraPlacement, Cause, HalError, RgbdCamera, RgbdFrame, Tool, ToolKind,
    ToolState,
};
use vader_core::harvest::Devices;
use vader_core::robot::{Joints, Rig};
use vader_core::teleop::ArmLimits;
use vader_core::trajectory::JointTrajectory;

use crate::device_config::{ArmDriver, CameraDriver, DeviceReport, DevicesConfig, ToolDriver};
use crate::dynamixel::{BusOptions, DynamixelTool, ToolServo};
use crate::sim::{Pacing, SharedWorld, SimArmDevice, SimClock, SimPlatformDevice, SimToolDevice};
use crate::teleop::FollowerRig;
use crate::xarm::client::{XArm, XArmAddress};

/// A device shared between its users.
type Shared<T> = Arc<Mutex<Box<T>>>;

fn lock<T: ?Sized>(device: &Mutex<Box<T>>) -> MutexGuard<'_, Box<T>> {
    device.lock().unwrap_or_else(PoisonError::into_inner)
}

/// One handle on a shared arm: each call holds the arm for its length only.
pub struct SharedArm {
    name: String,
    arm: Shared<dyn Arm>,
}

impl Arm for SharedArm {
    fn name(&self) -> &str {
        &self.name
    }
    fn state(&mut self) -> Result<ArmState, HalError> {
        lock(&self.arm).state()
    }
    fn execute(&mut self, trajectory: &JointTrajectory) -> Result<(), HalError> {
        lock(&self.arm).execute(trajectory)
    }
    fn servo(&mut self, target: &Joints) -> Result<(), HalError> {
        lock(&self.arm).servo(target)
    }
    fn stop(&mut self) -> Result<(), HalError> {
        lock(&self.arm).stop()
    }
    fn clear_fault(&mut self) -> Result<(), HalError> {
        lock(&self.arm).clear_fault()
    }
}

/// One handle on a shared tool.
pub struct SharedTool {
    kind: ToolKind,
    tool: Shared<dyn Tool>,
}

impl Tool for SharedTool {
    fn kind(&self) -> ToolKind {
        self.kind
    }
    fn command(&mut self, open_percent: f64) -> Result<(), HalError> {
        lock(&self.tool).command(open_percent)
    }
    fn state(&mut self) -> Result<ToolState, HalError> {
        lock(&self.tool).state()
    }
}

/// One handle on a shared camera.
#[derive(Clone)]
pub struct SharedCamera {
    name: String,
    intrinsics: Intrinsics,
    camera: Shared<dyn RgbdCamera>,
}

impl RgbdCamera for SharedCamera {
    fn name(&self) -> &str {
        &self.name
    }
    fn intrinsics(&self) -> Intrinsics {
        self.intrinsics
    }
    fn capture(&mut self) -> Result<RgbdFrame, HalError> {
        lock(&self.camera).capture()
    }
}

/// A device that could not be opened, and why: every call to it fails with that.
struct Absent {
    name: String,
    why: Cause,
}

impl Absent {
    fn new(name: &str, why: Cause) -> Absent {
        Absent {
            name: name.into(),
            why,
        }
    }

    fn error<T>(&self) -> Result<T, HalError> {
        Err(HalError::Disconnected {
            device: self.name.clone(),
            cause: self.why.clone(),
        })
    }
}

/// A camera that could not be opened (with the intrinsics it would have had).
struct OfflineCamera(Absent, Intrinsics);

impl RgbdCamera for OfflineCamera {
    fn name(&self) -> &str {
        &self.0.name
    }
    fn intrinsics(&self) -> Intrinsics {
        self.1
    }
    fn capture(&mut self) -> Result<RgbdFrame, HalError> {
        self.0.error()
    }
}

/// An arm that could not be opened.
struct OfflineArm(Absent);

impl Arm for OfflineArm {
    fn name(&self) -> &str {
        &self.0.name
    }
    fn state(&mut self) -> Result<ArmState, HalError> {
        self.0.error()
    }
    fn execute(&mut self, _: &JointTrajectory) -> Result<(), HalError> {
        self.0.error()
    }
    fn servo(&mut self, _: &Joints) -> Result<(), HalError> {
        self.0.error()
    }
    fn stop(&mut self) -> Result<(), HalError> {
        self.0.error()
    }
    fn clear_fault(&mut self) -> Result<(), HalError> {
        self.0.error()
    }
}

/// A tool that could not be opened (of this kind).
struct OfflineTool(Absent, ToolKind);

impl Tool for OfflineTool {
    fn kind(&self) -> ToolKind {
        self.1
    }
    fn command(&mut self, _: f64) -> Result<(), HalError> {
        self.0.error()
    }
    fn state(&mut self) -> Result<ToolState, HalError> {
        self.0.error()
    }
}

/// Every device of the robot, shared.
pub struct Rigging {
    world: SharedWorld,
    pacing: Pacing,
    names: Vec<String>,
    arms: Vec<Shared<dyn Arm>>,
    /// The gripper and the cutter, each with the arm it rides on.
    tools: Vec<(ToolKind, usize, Shared<dyn Tool>)>,
    /// Each arm's palm camera where the file names a real one.
    cameras: Vec<Option<SharedCamera>>,
    reports: Vec<DeviceReport>,
}

impl Rigging {
    /// Every device on the simulated `world`.
    pub fn simulated(world: &SharedWorld, pacing: Pacing) -> Rigging {
        Rigging::configured(&DevicesConfig::default(), world, pacing, Duration::ZERO)
    }

    /// The devices `config` names, the rest on the simulated `world`; each real device is
    /// opened waiting at most `timeout`, and what became of it is in [`Rigging::reports`].
    pub fn configured(
        config: &DevicesConfig,
        world: &SharedWorld,
        pacing: Pacing,
        timeout: Duration,
    ) -> Rigging {
        let (rig, tool_arms) = {
            let w = world.lock().unwrap_or_else(PoisonError::into_inner);
            let arms = [ToolKind::Gripper, ToolKind::Cutter].map(|k| (k, w.tool_arm(k)));
            (w.rig().clone(), arms)
        };
        // Every device at once, so that devices that do not answer cost one timeout in all.
        let rig = &rig;
        let (opened_arms, opened_tools) = std::thread::scope(|scope| {
            let arms: Vec<_> = rig
                .arms
                .iter()
                .enumerate()
                .map(|(i, arm)| {
                    let driver = config.arms.get(&arm.name).unwrap_or(&ArmDriver::Sim);
                    scope.spawn(move || open_arm(rig, i, driver, world, timeout))
                })
                .collect();
            let tools: Vec<_> = tool_arms
                .iter()
                .map(|&(kind, arm)| {
                    let name = &rig.arms[arm].name;
                    let driver = config.tools.get(name).unwrap_or(&ToolDriver::Sim);
                    scope.spawn(move || (kind, arm, open_tool(name, kind, driver, world)))
                })
                .collect();
            (
                arms.into_iter()
                    .map(|h| h.join().expect("opening a device does not panic"))
                    .collect::<Vec<_>>(),
                tools
                    .into_iter()
                    .map(|h| h.join().expect("opening a device does not panic"))
                    .collect::<Vec<_>>(),
            )
        });
        let mut reports = Vec::new();
        let mut arms = Vec::new();
        for (device, report) in opened_arms {
            reports.push(report);
            arms.push(Arc::new(Mutex::new(device)));
        }
        // The cameras are placed by their arms, so they open once the arms have.
        let opened_cameras: Vec<_> = std::thread::scope(|scope| {
            let handles: Vec<_> = rig
                .arms
                .iter()
                .enumerate()
                .map(|(i, arm)| match config.cameras.get(&arm.name) {
                    None | Some(CameraDriver::Sim) => None,
                    Some(CameraDriver::Realsense { serial }) => {
                        let handle = SharedArm {
                            name: arm.name.clone(),
                            arm: arms[i].clone(),
                        };
                        Some(scope.spawn(move || open_realsense(rig, i, serial, handle)))
                    }
                    Some(CameraDriver::Stream { address }) => {
                        let handle = SharedArm {
                            name: arm.name.clone(),
                            arm: arms[i].clone(),
                        };
                        let address = *address;
                        Some(scope.spawn(move || open_stream(rig, i, address, handle)))
                    }
                })
                .collect();
            handles
                .into_iter()
                .map(|h| h.map(|h| h.join().expect("opening a device does not panic")))
                .collect()
        });
        let mut cameras = Vec::new();
        for (arm, opened) in rig.arms.iter().zip(opened_cameras) {
            cameras.push(opened.map(|(device, report)| {
                reports.push(report);
                SharedCamera {
                    name: format!("{} camera", arm.name),
                    intrinsics: device.intrinsics(),
                    camera: Arc::new(Mutex::new(device)),
                }
            }));
        }
        let mut tools = Vec::new();
        for (kind, arm, (device, report)) in opened_tools {
            reports.push(report);
            tools.push((kind, arm, Arc::new(Mutex::new(device))));
        }
        Rigging {
            world: world.clone(),
            pacing,
            names: rig.arms.iter().map(|a| a.name.clone()).collect(),
            arms,
            tools,
            cameras,
            reports,
        }
    }

    /// A handle on arm `i`'s palm camera, where the file names a real one (else the user
    /// brings the simulator's).
    pub fn camera(&self, i: usize) -> Option<SharedCamera> {
        self.cameras.get(i)?.clone()
    }

    /// What became of each device: its driver and whether it answered.
    pub fn reports(&self) -> &[DeviceReport] {
        &self.reports
    }

    /// A handle on arm `i`.
    pub fn arm(&self, i: usize) -> SharedArm {
        SharedArm {
            name: self.names[i].clone(),
            arm: self.arms[i].clone(),
        }
    }

    /// A handle on the tool of `kind`.
    pub fn tool(&self, kind: ToolKind) -> SharedTool {
        let (_, _, tool) = self
            .tools
            .iter()
            .find(|(k, ..)| *k == kind)
            .expect("the rigging has both tools");
        SharedTool {
            kind,
            tool: tool.clone(),
        }
    }

    /// The harvester's devices: handles on every arm and tool, the platform and the clock.
    pub fn harvest_devices(&self) -> Devices {
        Devices {
            arms: (0..self.arms.len())
                .map(|i| Box::new(self.arm(i)) as Box<dyn Arm>)
                .collect(),
            gripper: Box::new(self.tool(ToolKind::Gripper)),
            cutter: Box::new(self.tool(ToolKind::Cutter)),
            clock: Arc::new(SimClock::new(self.world.clone(), self.pacing)),
            platform: Some(Box::new(SimPlatformDevice::new(self.world.clone()))),
        }
    }

    /// The teleop follower's devices: handles on every arm and on the tool each carries, the
    /// arms' limits, and a collision check of `rig` against itself.
    pub fn follower_rig(&self, rig: &Rig) -> FollowerRig {
        let collision = CollisionWorld::new(rig);
        FollowerRig {
            arms: (0..self.arms.len())
                .map(|i| Box::new(self.arm(i)) as Box<dyn Arm>)
                .collect(),
            tools: (0..self.arms.len())
                .map(|arm| {
                    self.tools
                        .iter()
                        .find(|(_, a, _)| *a == arm)
                        .map(|(kind, ..)| Box::new(self.tool(*kind)) as Box<dyn Tool>)
                })
                .collect(),
            limits: rig.arms.iter().map(ArmLimits::of).collect(),
            check: Box::new(move |q| collision.contacts(q).into_iter().next()),
        }
    }
}

fn open_arm(
    rig: &Rig,
    i: usize,
    driver: &ArmDriver,
    world: &SharedWorld,
    timeout: Duration,
) -> (Box<dyn Arm>, DeviceReport) {
    let arm = &rig.arms[i];
    let device = format!("arm {}", arm.name);
    match driver {
        ArmDriver::Sim => simulated(device, Box::new(SimArmDevice::new(world.clone(), i))),
        ArmDriver::Xarm {
            address,
            command_port,
            report_port,
        } => {
            let address = XArmAddress {
                command: (*address, *command_port).into(),
                report: (*address, *report_port).into(),
                timeout,
            };
            let driver = format!("xarm at {}", address.command);
            let limits = arm.joint_limits(&rig.config.motion);
            let connected = XArm::connect(&arm.name, address, limits)
                .map(|xarm| Box::new(xarm) as Box<dyn Arm>);
            opened(device, driver, "connected", connected, |why| {
                Box::new(OfflineArm(Absent::new(&arm.name, why)))
            })
        }
    }
}

fn open_tool(
    name: &str,
    kind: ToolKind,
    driver: &ToolDriver,
    world: &SharedWorld,
) -> (Box<dyn Tool>, DeviceReport) {
    let device = format!("tool {name}");
    match driver {
        ToolDriver::Sim => simulated(device, Box::new(SimToolDevice::new(world.clone(), kind))),
        ToolDriver::Dynamixel {
            port,
            id,
            baud,
            servo,
        } => {
            let servo = servo.apply(match kind {
                ToolKind::Gripper => ToolServo::gripper(*id),
                ToolKind::Cutter => ToolServo::cutter(*id),
            });
            let options = BusOptions {
                baud: *baud,
                ..BusOptions::default()
            };
            let driver = format!("dynamixel {} id {id}", port.display());
            let answering =
                DynamixelTool::open_with(name, kind, &port.to_string_lossy(), options, servo)
                    .map(|tool| Box::new(tool) as Box<dyn Tool>);
            opened(device, driver, "answering", answering, |why| {
                Box::new(OfflineTool(Absent::new(name, why), kind))
            })
        }
    }
}

/// Arm `i`'s RealSense camera `serial`, placed by its arm's reported joints; offline (saying
/// why) when it cannot be opened or this build has no RealSense driver.
fn open_realsense(
    rig: &Rig,
    i: usize,
    serial: &str,
    arm: SharedArm,
) -> (Box<dyn RgbdCamera>, DeviceReport) {
    let rig_arm = &rig.arms[i];
    let name = format!("{} camera", rig_arm.name);
    let device = format!("camera {}", rig_arm.name);
    let driver = format!("realsense {serial}");
    let streaming = realsense_camera(&name, serial, rig_arm, arm);
    opened(device, driver, "streaming", streaming, |why| {
        let intrinsics = Intrinsics::from(&rig.config.camera);
        Box::new(OfflineCamera(Absent::new(&name, why), intrinsics))
    })
}

/// Arm `i`'s camera served as a frame stream at `address`, placed by its arm's reported
/// joints; offline (saying why) when nothing serves it there.
fn open_stream(
    rig: &Rig,
    i: usize,
    address: std::net::SocketAddr,
    arm: SharedArm,
) -> (Box<dyn RgbdCamera>, DeviceReport) {
    let rig_arm = &rig.arms[i];
    let name = format!("{} camera", rig_arm.name);
    let streaming = crate::framestream::StreamCamera::connect(
        &name,
        address,
        STREAM_TIMEOUT,
        placed_by(rig_arm, arm),
    )
    .map(|c| Box::new(c) as Box<dyn RgbdCamera>);
    let device = format!("camera {}", rig_arm.name);
    opened(
        device,
        format!("stream at {address}"),
        "streaming",
        streaming,
        |why| {
            let intrinsics = Intrinsics::from(&rig.config.camera);
            Box::new(OfflineCamera(Absent::new(&name, why), intrinsics))
        },
    )
}

/// How long a streamed camera may take to connect, or to answer an ask for a frame (a render
/// on a software GPU takes up to a second).
const STREAM_TIMEOUT: std::time::Duration = std::time::Duration::from_secs(5);

/// Where `rig_arm`'s palm camera is: from its arm's reported joints and the hand-eye
/// calibration.
fn placed_by(rig_arm: &vader_core::robot::RigArm, mut arm: SharedArm) -> CameraPlacement {
    let rig_arm = rig_arm.clone();
    Box::new(move || {
        let q = arm.state()?.positions;
        rig_arm.camera_pose(&q).ok_or_else(|| HalError::Refused {
            device: rig_arm.name.clone(),
            reason: vader_core::hal::CommandRefusal::NoCamera,
        })
    })
}

/// A simulated device and its report.
fn simulated<T: ?Sized>(device: String, simulated: Box<T>) -> (Box<T>, DeviceReport) {
    let report = DeviceReport {
        device,
        driver: "sim".into(),
        state: Ok("simulated".into()),
    };
    (simulated, report)
}

/// A real device as its opening went, with its report: it (in state `ok`), or the offline
/// stand-in `offline` makes from why not.
fn opened<T: ?Sized>(
    device: String,
    driver: String,
    ok: &str,
    result: Result<Box<T>, impl std::error::Error + Send + Sync + 'static>,
    offline: impl FnOnce(Cause) -> Box<T>,
) -> (Box<T>, DeviceReport) {
    match result.map_err(Cause::of) {
        Ok(opened) => (
            opened,
            DeviceReport {
                device,
                driver,
                state: Ok(ok.into()),
            },
        ),
        Err(why) => (
            offline(why.clone()),
            DeviceReport {
                device,
                driver,
                state: Err(why.to_string()),
            },
        ),
    }
}

#[cfg(feature = "realsense")]
fn realsense_camera(
    name: &str,
    serial: &str,
    rig_arm: &vader_core::robot::RigArm,
    arm: SharedArm,
) -> Result<Box<dyn RgbdCamera>, HalError> {
    crate::realsense::D405::open(name, serial, placed_by(rig_arm, arm))
        .map(|c| Box::new(c) as Box<dyn RgbdCamera>)
}

#[cfg(not(feature = "realsense"))]
fn realsense_camera(
    _name: &str,
    _serial: &str,
    _rig_arm: &vader_core::robot::RigArm,
    _arm: SharedArm,
) -> Result<Box<dyn RgbdCamera>, crate::device_config::NoRealSense> {
    Err(crate::device_config::NoRealSense)
}
