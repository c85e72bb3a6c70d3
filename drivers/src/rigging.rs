//! The robot's devices, each opened once and shared by whoever drives or watches it (the
//! harvester, the teleop follower, a console's sampler): per arm the simulator's or an xArm
//! controller's, per tool the simulator's or a Dynamixel servo's, per palm camera a RealSense
//! D405 where the file names one (the simulator's cameras need a renderer, which their user
//! brings), the platform and the clock. Built from a devices file ([`Rigging::open`]), or all
//! simulated. A file naming a real driver for every device opens an all-real rigging
//! ([`Rigging::real`]): it is given no simulated world, so its clock is the wall's and it has no
//! platform; only a file that leaves a device to the simulator builds one ([`SimBacking`]).
//!
//! A device that cannot be opened (no answer at its address, a silent servo) is not fatal: it is
//! reported, and stands in the rigging as an offline device whose every command fails with
//! `Disconnected` and that reason, so a console stays up and the harvester stops safely.

use std::sync::{Arc, Mutex, MutexGuard, PoisonError};
use std::time::Duration;

use vader_core::camera::Intrinsics;
use vader_core::collision::CollisionWorld;
use vader_core::hal::{
    Arm, ArmState, CameraPlacement, Cause, Clock, HalError, Platform, RgbdCamera, RgbdFrame, Tool,
    ToolKind, ToolState, WallClock,
};
use vader_core::harvest::Devices;
use vader_core::robot::{Joints, Rig};
use vader_core::teleop::ArmLimits;
use vader_core::trajectory::JointTrajectory;

use crate::device_config::{ArmDriver, CameraDriver, DeviceReport, DevicesConfig, ToolDriver};
use crate::dynamixel::{BusOptions, DynamixelTool, ToolServo};
use crate::real_devices::{DynamixelLink, RealCamera, RealDevices, XarmLink};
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

/// The simulator behind a rigging's simulated devices: the world they move, and how its clock
/// is paced.
#[derive(Clone)]
pub struct SimBacking {
    /// The simulated world.
    pub world: SharedWorld,
    /// How the simulated clock keeps time.
    pub pacing: Pacing,
}

/// Every device of the robot, shared. Which simulator it has is fixed when it is opened: an
/// all-real rigging is given none, and nothing outside this module can hand it one later.
///
/// ```compile_fail,E0616
/// use vader_drivers::rigging::{Rigging, SimBacking};
/// fn bring_the_simulator_back(rigging: &mut Rigging, sim: SimBacking) {
///     rigging.simulator = Some(sim);
/// }
/// ```
pub struct Rigging {
    /// The simulator, where any device is simulated; `None` on an all-real rig, which only
    /// [`Rigging::real`] opens (it is given no world to keep).
    simulator: Option<SimBacking>,
    /// The wall clock of an all-real rig.
    wall: WallClock,
    names: Vec<String>,
    arms: Vec<Shared<dyn Arm>>,
    /// The gripper and the cutter, each with the arm it rides on.
    tools: Vec<(ToolKind, usize, Shared<dyn Tool>)>,
    /// Each arm's palm camera where the file names a real one.
    cameras: Vec<Option<SharedCamera>>,
    reports: Vec<DeviceReport>,
}

/// Opens one device: it (or its offline stand-in) and what became of it.
type Opening<'a, T> = Box<dyn FnOnce() -> (Box<T>, DeviceReport) + Send + 'a>;

impl Rigging {
    /// Every device on the simulated `world`.
    pub fn simulated(world: &SharedWorld, pacing: Pacing) -> Rigging {
        let backing = SimBacking {
            world: world.clone(),
            pacing,
        };
        Rigging::mixed(&DevicesConfig::default(), backing, Duration::ZERO)
    }

    /// The devices `config` names, each real one opened waiting at most `timeout` (what
    /// became of it is in [`Rigging::reports`]). The simulator is built by `simulate` only
    /// where the file leaves a device to it; a file naming a real driver for every device
    /// opens an all-real rigging ([`Rigging::real`]).
    pub fn open<E>(
        config: &DevicesConfig,
        rig: &Rig,
        timeout: Duration,
        simulate: impl FnOnce() -> Result<SimBacking, E>,
    ) -> Result<Rigging, E> {
        match config.all_real(rig) {
            Ok(real) => Ok(Rigging::real(&real, rig, timeout)),
            Err(_) => Ok(Rigging::mixed(config, simulate()?, timeout)),
        }
    }

    /// Every device on its real driver: nothing simulated inside (a wall clock, no platform).
    pub fn real(devices: &RealDevices, rig: &Rig, timeout: Duration) -> Rigging {
        let arms = (devices.arms.iter().enumerate())
            .map(|(i, link)| Box::new(move || open_xarm(rig, i, link, timeout)) as Opening<_>)
            .collect();
        let tools = (devices.tools.iter())
            .map(|(kind, arm, link)| {
                let name = &rig.arms[*arm].name;
                let open = Box::new(move || open_dynamixel(name, *kind, link)) as Opening<_>;
                (*kind, *arm, open)
            })
            .collect();
        let cameras = devices.cameras.iter().cloned().map(Some).collect();
        Rigging::assemble(rig, arms, tools, cameras, None)
    }

    /// The devices `config` names on their real drivers, the rest on `backing`'s world.
    fn mixed(config: &DevicesConfig, backing: SimBacking, timeout: Duration) -> Rigging {
        let (rig, tool_arms) = {
            let w = backing.world.lock().unwrap_or_else(PoisonError::into_inner);
            let arms = [ToolKind::Gripper, ToolKind::Cutter].map(|k| (k, w.tool_arm(k)));
            (w.rig().clone(), arms)
        };
        let (rig, world) = (&rig, &backing.world);
        let arms = (rig.arms.iter().enumerate())
            .map(
                |(i, arm)| match config.arms.get(&arm.name).and_then(ArmDriver::real) {
                    Some(link) => Box::new(move || open_xarm(rig, i, &link, timeout)) as Opening<_>,
                    None => Box::new(move || {
                        let device = Box::new(SimArmDevice::new(world.clone(), i));
                        simulated(format!("arm {}", arm.name), device as Box<dyn Arm>)
                    }),
                },
            )
            .collect();
        let tools = (tool_arms.iter())
            .map(|&(kind, arm)| {
                let name = &rig.arms[arm].name;
                let open = match config.tools.get(name).and_then(ToolDriver::real) {
                    Some(link) => Box::new(move || open_dynamixel(name, kind, &link)) as Opening<_>,
                    None => Box::new(move || {
                        let device = Box::new(SimToolDevice::new(world.clone(), kind));
                        simulated(format!("tool {name}"), device as Box<dyn Tool>)
                    }),
                };
                (kind, arm, open)
            })
            .collect();
        let cameras = (rig.arms.iter())
            .map(|arm| config.cameras.get(&arm.name).and_then(CameraDriver::real))
            .collect();
        Rigging::assemble(rig, arms, tools, cameras, Some(backing.clone()))
    }

    /// Opens every arm and tool at once (devices that do not answer cost one timeout in all),
    /// then the real cameras, which their arms place.
    fn assemble(
        rig: &Rig,
        arms: Vec<Opening<'_, dyn Arm>>,
        tools: Vec<(ToolKind, usize, Opening<'_, dyn Tool>)>,
        cameras: Vec<Option<RealCamera>>,
        simulator: Option<SimBacking>,
    ) -> Rigging {
        let joined = "opening a device does not panic";
        let (opened_arms, opened_tools) = std::thread::scope(|scope| {
            let arms: Vec<_> = arms.into_iter().map(|open| scope.spawn(open)).collect();
            let tools: Vec<_> = (tools.into_iter())
                .map(|(kind, arm, open)| (kind, arm, scope.spawn(open)))
                .collect();
            (
                arms.into_iter()
                    .map(|h| h.join().expect(joined))
                    .collect::<Vec<_>>(),
                tools
                    .into_iter()
                    .map(|(kind, arm, h)| (kind, arm, h.join().expect(joined)))
                    .collect::<Vec<_>>(),
            )
        });
        let mut reports = Vec::new();
        let mut arms = Vec::new();
        for (device, report) in opened_arms {
            reports.push(report);
            arms.push(Arc::new(Mutex::new(device)));
        }
        let opened_cameras: Vec<_> = std::thread::scope(|scope| {
            let handles: Vec<_> = (rig.arms.iter().enumerate().zip(&cameras))
                .map(|((i, arm), camera)| {
                    let handle = SharedArm {
                        name: arm.name.clone(),
                        arm: arms[i].clone(),
                    };
                    camera
                        .as_ref()
                        .map(|camera| scope.spawn(move || open_camera(rig, i, camera, handle)))
                })
                .collect();
            handles
                .into_iter()
                .map(|h| h.map(|h| h.join().expect(joined)))
                .collect()
        });
        let mut cameras = Vec::new();
        for (arm, opened) in rig.arms.iter().zip(opened_cameras) {
            if opened.is_none() {
                // The simulator's, which its user renders.
                reports.push(simulated_report(format!("camera {}", arm.name)));
            }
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
            simulator,
            wall: WallClock::new(),
            names: rig.arms.iter().map(|a| a.name.clone()).collect(),
            arms,
            tools,
            cameras,
            reports,
        }
    }

    /// The simulator behind the simulated devices; `None` on an all-real rig.
    pub fn simulator(&self) -> Option<&SimBacking> {
        self.simulator.as_ref()
    }

    /// The clock every wait runs on: the simulator's where it runs, else the wall's.
    pub fn clock(&self) -> Arc<dyn Clock> {
        match &self.simulator {
            Some(sim) => Arc::new(SimClock::new(sim.world.clone(), sim.pacing)),
            None => Arc::new(self.wall),
        }
    }

    /// The mobile base: the simulator's where it runs; an all-real rig has no platform
    /// driver, so none (the harvester does not drive).
    pub fn platform(&self) -> Option<Box<dyn Platform>> {
        let sim = self.simulator.as_ref()?;
        Some(Box::new(SimPlatformDevice::new(sim.world.clone())))
    }

    /// A handle on arm `i`'s palm camera, where the file names a real one (else the user
    /// brings the simulator's).
    pub fn camera(&self, i: usize) -> Option<SharedCamera> {
        self.cameras.get(i)?.clone()
    }

    /// How many arms the rig has.
    pub fn arm_count(&self) -> usize {
        self.arms.len()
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
            clock: self.clock(),
            platform: self.platform(),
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

/// Arm `i`'s xArm controller at `link`; offline (saying why) when it does not answer.
fn open_xarm(
    rig: &Rig,
    i: usize,
    link: &XarmLink,
    timeout: Duration,
) -> (Box<dyn Arm>, DeviceReport) {
    let arm = &rig.arms[i];
    let address = XArmAddress {
        command: (link.address, link.command_port).into(),
        report: (link.address, link.report_port).into(),
        timeout,
    };
    let driver = format!("xarm at {}", address.command);
    let limits = arm.joint_limits(&rig.config.motion);
    let connected =
        XArm::connect(&arm.name, address, limits).map(|xarm| Box::new(xarm) as Box<dyn Arm>);
    opened(
        format!("arm {}", arm.name),
        driver,
        "connected",
        connected,
        |why| Box::new(OfflineArm(Absent::new(&arm.name, why))),
    )
}

/// The tool of `kind` on arm `name`, a Dynamixel servo at `link`; offline (saying why) when it
/// does not answer.
fn open_dynamixel(
    name: &str,
    kind: ToolKind,
    link: &DynamixelLink,
) -> (Box<dyn Tool>, DeviceReport) {
    let servo = link.servo.apply(match kind {
        ToolKind::Gripper => ToolServo::gripper(link.id),
        ToolKind::Cutter => ToolServo::cutter(link.id),
    });
    let options = BusOptions {
        baud: link.baud,
        ..BusOptions::default()
    };
    let driver = format!("dynamixel {} id {}", link.port.display(), link.id);
    let answering =
        DynamixelTool::open_with(name, kind, &link.port.to_string_lossy(), options, servo)
            .map(|tool| Box::new(tool) as Box<dyn Tool>);
    opened(
        format!("tool {name}"),
        driver,
        "answering",
        answering,
        |why| Box::new(OfflineTool(Absent::new(name, why), kind)),
    )
}

/// Arm `i`'s real palm camera, placed by its arm's reported joints.
fn open_camera(
    rig: &Rig,
    i: usize,
    camera: &RealCamera,
    arm: SharedArm,
) -> (Box<dyn RgbdCamera>, DeviceReport) {
    match camera {
        RealCamera::Realsense { serial } => open_realsense(rig, i, serial, arm),
        RealCamera::Stream { address } => open_stream(rig, i, *address, arm),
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
    (simulated, simulated_report(device))
}

/// The report of a simulated `device`.
fn simulated_report(device: String) -> DeviceReport {
    DeviceReport {
        device,
        driver: "sim".into(),
        state: Ok("simulated".into()),
    }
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
