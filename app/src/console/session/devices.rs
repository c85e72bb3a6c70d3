//! The session's devices: the palm cameras (a real one where the devices file names it, else the
//! simulator's), what became of each device when the session opened it, and what an e-stop
//! stops.

use std::sync::{Arc, Mutex};

use vader_core::hal::{Arm, Platform, RgbdCamera};
use vader_drivers::rigging::Rigging;
use vader_drivers::sim::{CameraRig, SharedWorld, SimCameraDevice, SimPlatformDevice};

use super::SessionError;
use crate::console::teleop::Teleop;
use vader_ui::flow::{DeviceLine, Level, Sink, Source, Update, log};

/// One renderer for the simulated palm cameras, shared by the cameras that render through it.
pub(super) fn camera_rig(world: &SharedWorld) -> Result<Arc<Mutex<CameraRig>>, SessionError> {
    let w = world.lock().map_err(|_| SessionError::SimulatorBroken)?;
    let rig = CameraRig::new(&w).map_err(SessionError::Renderer)?;
    Ok(Arc::new(Mutex::new(rig)))
}

/// Each arm's palm camera: the rigging's where the devices file names a real one, else the
/// simulator's, rendering through `cameras`.
pub(super) fn camera_devices(
    world: &SharedWorld,
    rigging: &Rigging,
    cameras: &Arc<Mutex<CameraRig>>,
    arms: usize,
) -> Vec<Box<dyn RgbdCamera>> {
    (0..arms)
        .map(|arm| match rigging.camera(arm) {
            Some(real) => Box::new(real) as Box<dyn RgbdCamera>,
            None => Box::new(SimCameraDevice::new(world.clone(), cameras.clone(), arm)),
        })
        .collect()
}

/// What an e-stop stops: every arm and the platform, and the leaders' hold on the arms.
pub(super) struct Devices {
    /// How many arms the rig has.
    pub(super) arms: usize,
    /// Every device, whatever drives it.
    pub(super) rigging: Arc<Rigging>,
    /// The simulated world (the platform is always simulated).
    pub(super) world: SharedWorld,
    /// Weak: the link must not outlive the session.
    pub(super) teleop: Option<std::sync::Weak<Teleop>>,
}

impl Devices {
    /// Releases the leaders' hold, then stops every arm and the platform (errors ignored: each
    /// is stopped whatever the others answer).
    pub(super) fn stop(&self) {
        if let Some(teleop) = self.teleop.as_ref().and_then(std::sync::Weak::upgrade) {
            teleop.enable(false);
        }
        for arm in 0..self.arms {
            let _ = self.rigging.arm(arm).stop();
        }
        let _ = SimPlatformDevice::new(self.world.clone()).stop();
    }
}

/// Tells the console what became of each device the session opened, and logs the real ones.
pub(super) fn report_devices(sink: &Sink, rigging: &Rigging) {
    let lines: Vec<DeviceLine> = rigging
        .reports()
        .iter()
        .map(|r| DeviceLine {
            device: r.device.clone(),
            driver: r.driver.clone(),
            state: r.state.clone(),
        })
        .collect();
    for line in lines.iter().filter(|l| l.driver != "sim") {
        let (level, text) = match &line.state {
            Ok(state) => (
                Level::Info,
                format!("{}: {}: {state}", line.device, line.driver),
            ),
            Err(why) => (
                Level::Error,
                format!("{}: {}: {why}", line.device, line.driver),
            ),
        };
        log(sink, 0.0, level, Source::Device, text);
    }
    sink(Update::Devices(lines));
}
