//! The session's devices: the palm cameras (a real one where the devices file names it, else the
//! simulator's), what became of each device when the session opened it and which parts the
//! simulator runs, and what an e-stop stops.

use std::sync::{Arc, Mutex};

use vader_core::hal::{Arm, RgbdCamera};
use vader_drivers::rigging::Rigging;
use vader_drivers::sim::{CameraRig, SharedWorld, SimCameraDevice};

use super::SessionError;
use crate::console::teleop::Teleop;
use vader_ui::flow::{DeviceLine, Level, Sink, Source, Update, log};

/// Each arm's palm camera: the rigging's where the devices file names a real one, else the
/// simulator's, rendering through one renderer made for them.
pub(super) fn camera_devices(rigging: &Rigging) -> Result<Vec<Box<dyn RgbdCamera>>, SessionError> {
    let mut renderer: Option<Arc<Mutex<CameraRig>>> = None;
    (0..rigging.arm_count())
        .map(|arm| {
            if let Some(real) = rigging.camera(arm) {
                return Ok(Box::new(real) as Box<dyn RgbdCamera>);
            }
            // A camera the file does not name is the simulator's, which a mixed rig has.
            let sim = rigging.simulator().ok_or(SessionError::SimulatorBroken)?;
            let cameras = match &renderer {
                Some(cameras) => cameras.clone(),
                None => renderer.insert(camera_rig(&sim.world)?).clone(),
            };
            Ok(
                Box::new(SimCameraDevice::new(sim.world.clone(), cameras, arm))
                    as Box<dyn RgbdCamera>,
            )
        })
        .collect()
}

/// One renderer for the simulated palm cameras, shared by the cameras that render through it.
fn camera_rig(world: &SharedWorld) -> Result<Arc<Mutex<CameraRig>>, SessionError> {
    let w = world.lock().map_err(|_| SessionError::SimulatorBroken)?;
    let rig = CameraRig::new(&w).map_err(SessionError::Renderer)?;
    Ok(Arc::new(Mutex::new(rig)))
}

/// What an e-stop stops: every arm and the platform, and the leaders' hold on the arms.
pub(super) struct Devices {
    /// Every device, whatever drives it.
    pub(super) rigging: Arc<Rigging>,
    /// Weak: the link must not outlive the session.
    pub(super) teleop: Option<std::sync::Weak<Teleop>>,
}

impl Devices {
    /// Releases the leaders' hold, then stops every arm and the platform where there is one
    /// (errors ignored: each is stopped whatever the others answer).
    pub(super) fn stop(&self) {
        if let Some(teleop) = self.teleop.as_ref().and_then(std::sync::Weak::upgrade) {
            teleop.enable(false);
        }
        for arm in 0..self.rigging.arm_count() {
            let _ = self.rigging.arm(arm).stop();
        }
        if let Some(mut platform) = self.rigging.platform() {
            let _ = platform.stop();
        }
    }
}

/// Tells the console what became of each device the session opened and what runs the clock,
/// the platform and the plant row; logs the real devices, and on a mixed rig what the simulator
/// runs.
pub(super) fn report_devices(sink: &Sink, rigging: &Rigging) {
    let mut lines: Vec<DeviceLine> = rigging
        .reports()
        .iter()
        .map(|r| DeviceLine {
            device: r.device.clone(),
            driver: r.driver.clone(),
            state: r.state.clone(),
        })
        .collect();
    let line = |device: &str, driver: &str, state: &str| DeviceLine {
        device: device.into(),
        driver: driver.into(),
        state: Ok(state.into()),
    };
    match rigging.simulator() {
        Some(_) => {
            let simulated: Vec<&str> = (lines.iter())
                .filter(|l| l.driver == "sim")
                .map(|l| l.device.as_str())
                .collect();
            if simulated.len() < lines.len() {
                let text = format!(
                    "a mixed rig: the simulator runs {}, the clock, the platform and the plant row",
                    simulated.join(", ")
                );
                log(sink, 0.0, Level::Warn, Source::Device, text);
            }
            for device in ["clock", "platform", "plant row"] {
                lines.push(line(device, "sim", "simulated"));
            }
        }
        None => {
            let text = "an all-real rig: no simulator inside (the wall's clock; no platform \
                        driver, so no drives along the row; the plant only as perceived)";
            log(sink, 0.0, Level::Info, Source::Device, text.into());
            lines.push(line("clock", "wall", "running"));
            lines.push(line(
                "platform",
                "none",
                "no driver: the harvester does not drive",
            ));
        }
    }
    for line in rigging.reports().iter().filter(|l| l.driver != "sim") {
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
