//! The simulator behind the hal traits: handles to one shared [`SimWorld`] for each arm, tool,
//! camera and the platform, and the clock that advances it.

use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use vader_core::camera::Intrinsics;
use vader_core::hal::{
    Arm, ArmState, Cause, Clock, HalError, Platform, PlatformState, RgbdCamera, RgbdFrame, Seconds,
    Tool, ToolKind, ToolState,
};
use vader_core::harvest::Devices;
use vader_core::robot::Joints;
use vader_core::trajectory::JointTrajectory;

use super::camera::{CameraRig, Exposure};
use super::world::SimWorld;
use crate::rigging::Rigging;
use crate::teleop::FollowerRig;

/// The world shared by every device handle.
pub type SharedWorld = Arc<Mutex<SimWorld>>;

fn lock<'a, T>(m: &'a Mutex<T>, device: &str) -> Result<MutexGuard<'a, T>, HalError> {
    m.lock().map_err(|_| HalError::Disconnected {
        device: device.to_string(),
        cause: Cause::said("the simulator panicked"),
    })
}

/// A simulated arm.
pub struct SimArmDevice {
    world: SharedWorld,
    arm: usize,
    name: String,
}

impl SimArmDevice {
    /// The handle of arm `arm` of the world.
    pub fn new(world: SharedWorld, arm: usize) -> Self {
        let name = world
            .lock()
            .map(|w| w.rig().arms[arm].name.clone())
            .unwrap_or_default();
        SimArmDevice { world, arm, name }
    }
}

impl Arm for SimArmDevice {
    fn name(&self) -> &str {
        &self.name
    }

    fn state(&mut self) -> Result<ArmState, HalError> {
        Ok(lock(&self.world, &self.name)?.arm_state(self.arm))
    }

    fn execute(&mut self, trajectory: &JointTrajectory) -> Result<(), HalError> {
        lock(&self.world, &self.name)?.execute(self.arm, trajectory)
    }

    fn servo(&mut self, target: &Joints) -> Result<(), HalError> {
        lock(&self.world, &self.name)?.servo(self.arm, target)
    }

    fn stop(&mut self) -> Result<(), HalError> {
        lock(&self.world, &self.name)?.stop(self.arm);
        Ok(())
    }

    fn clear_fault(&mut self) -> Result<(), HalError> {
        lock(&self.world, &self.name)?.clear_fault(self.arm);
        Ok(())
    }
}

/// A simulated gripper or cutter.
pub struct SimToolDevice {
    world: SharedWorld,
    arm: usize,
    kind: ToolKind,
}

impl SimToolDevice {
    /// The handle of the tool of `kind`.
    pub fn new(world: SharedWorld, kind: ToolKind) -> Self {
        let arm = world.lock().map(|w| w.tool_arm(kind)).unwrap_or_default();
        SimToolDevice { world, arm, kind }
    }

    fn device(&self) -> &'static str {
        match self.kind {
            ToolKind::Gripper => "gripper",
            ToolKind::Cutter => "cutter",
        }
    }
}

impl Tool for SimToolDevice {
    fn kind(&self) -> ToolKind {
        self.kind
    }

    fn command(&mut self, open_percent: f64) -> Result<(), HalError> {
        lock(&self.world, self.device())?.command_tool(self.arm, open_percent)
    }

    fn state(&mut self) -> Result<ToolState, HalError> {
        Ok(lock(&self.world, self.device())?.tool_state(self.arm))
    }
}

/// The simulated platform.
pub struct SimPlatformDevice {
    world: SharedWorld,
}

impl SimPlatformDevice {
    /// The handle of the world's platform.
    pub fn new(world: SharedWorld) -> Self {
        SimPlatformDevice { world }
    }
}

impl Platform for SimPlatformDevice {
    fn name(&self) -> &str {
        "platform"
    }

    fn state(&mut self) -> Result<PlatformState, HalError> {
        Ok(lock(&self.world, "platform")?.platform_state())
    }

    fn drive_to(&mut self, position: f64) -> Result<(), HalError> {
        lock(&self.world, "platform")?.drive_to(position)
    }

    fn stop(&mut self) -> Result<(), HalError> {
        lock(&self.world, "platform")?.stop_platform();
        Ok(())
    }
}

/// A simulated palm camera.
pub struct SimCameraDevice {
    world: SharedWorld,
    cameras: Arc<Mutex<CameraRig>>,
    arm: usize,
    name: String,
}

impl SimCameraDevice {
    /// The palm camera on arm `arm`, rendering through the shared `cameras`.
    pub fn new(world: SharedWorld, cameras: Arc<Mutex<CameraRig>>, arm: usize) -> Self {
        let name = world
            .lock()
            .map(|w| format!("{} camera", w.rig().arms[arm].name))
            .unwrap_or_default();
        SimCameraDevice {
            world,
            cameras,
            arm,
            name,
        }
    }
}

impl RgbdCamera for SimCameraDevice {
    fn name(&self) -> &str {
        &self.name
    }

    fn intrinsics(&self) -> Intrinsics {
        match self.cameras.lock() {
            Ok(c) => c.intrinsics(),
            Err(poisoned) => poisoned.into_inner().intrinsics(),
        }
    }

    /// Copies what the frame needs out of the world, then draws it with the world let go, so
    /// the simulation (and any other camera) goes on while the GPU works.
    fn capture(&mut self) -> Result<RgbdFrame, HalError> {
        let exposure = {
            let world = lock(&self.world, &self.name)?;
            Exposure::of_camera(&world, self.arm)
        };
        let mut cameras = lock(&self.cameras, &self.name)?;
        exposure
            .and_then(|e| cameras.capture_exposure(&e, self.arm))
            .map_err(|e| HalError::Disconnected {
                device: self.name.clone(),
                cause: Cause::of(e),
            })
    }
}

/// Every device the harvester drives, on one simulated world: each arm, both tools, the
/// platform and a clock with `pacing`.
pub fn harvest_devices(world: &SharedWorld, pacing: Pacing) -> Devices {
    Rigging::simulated(world, pacing).harvest_devices()
}

/// The follower's devices on one simulated world: each arm, the tool on each (driven by that
/// leader's trigger) and a collision check of the rig against itself.
pub fn follower_rig(world: &SharedWorld) -> FollowerRig {
    let rig = world
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner)
        .rig()
        .clone();
    Rigging::simulated(world, Pacing::Unpaced).follower_rig(&rig)
}

/// How the simulated clock relates to the wall clock.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Pacing {
    /// As fast as the computer allows (headless campaigns, tests).
    Unpaced,
    /// Simulated seconds per wall second (1.0 for the console).
    RealTime(f64),
}

/// Simulated time: sleeping advances the world.
pub struct SimClock {
    world: SharedWorld,
    pacing: Pacing,
    /// Wall time and simulated time at the last pacing reference.
    origin: Mutex<(Instant, Seconds)>,
}

/// A paced sleep advances the world in slices of this many simulated seconds.
const PACED_SLICE: Seconds = 0.01;

impl SimClock {
    /// A clock on `world` with `pacing`.
    pub fn new(world: SharedWorld, pacing: Pacing) -> Self {
        let now = world.lock().map(|w| w.time()).unwrap_or_default();
        SimClock {
            world,
            pacing,
            origin: Mutex::new((Instant::now(), now)),
        }
    }

    fn world(&self) -> MutexGuard<'_, SimWorld> {
        self.world.lock().unwrap_or_else(|p| p.into_inner())
    }
}

impl Clock for SimClock {
    fn now(&self) -> Seconds {
        self.world().time()
    }

    /// The world moves only while someone sleeps on it.
    fn runs_while_computing(&self) -> bool {
        false
    }

    fn sleep_until(&self, t: Seconds) {
        match self.pacing {
            Pacing::Unpaced => self.world().advance_to(t),
            Pacing::RealTime(rate) => loop {
                let now = self.now();
                if now >= t - 1e-9 {
                    return;
                }
                let slice_end = (now + PACED_SLICE).min(t);
                let reached = {
                    let mut world = self.world();
                    world.advance_to(slice_end);
                    world.time()
                };
                // Steps are never split: when no whole step fits before `t`, the world has
                // come as close to it as it can.
                if reached <= now && slice_end >= t {
                    return;
                }
                let mut origin = self.origin.lock().unwrap_or_else(|p| p.into_inner());
                let wall_due =
                    origin.0 + Duration::from_secs_f64(((slice_end - origin.1) / rate).max(0.0));
                let wall_now = Instant::now();
                if wall_due > wall_now {
                    std::thread::sleep(wall_due - wall_now);
                } else if wall_now - wall_due > Duration::from_millis(200) {
                    // Fell behind (the process was busy): re-anchor rather than rush to catch up.
                    *origin = (wall_now, slice_end);
                }
            },
        }
    }
}
