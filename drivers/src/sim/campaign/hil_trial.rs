//! A trial through the hardware-in-the-loop rig: the trial's world is served behind the real
//! devices' protocols ([`HilRig`]), and the harvester drives it through the real drivers on the
//! devices file the rig writes (an all-real rigging: the wall's clock, no platform, the palm
//! cameras as frame streams), in real time. Only the judge looks at the world itself.

use std::path::Path;
use std::time::{Duration, Instant};

use vader_core::hal::Arm;
use vader_core::robot::Rig;

use super::trial::TrialError;
use crate::device_config::DevicesConfig;
use crate::rigging::Rigging;
use crate::sim::SimWorld;
use crate::sim::hil::HilRig;

/// How long each real driver may take to open on the rig, and each arm to send its first
/// report.
const OPEN_TIMEOUT: Duration = Duration::from_secs(5);

/// The trial's `world` served by a rig on loopback, and the real drivers on the file it writes,
/// each arm with its first report in.
pub(super) fn serve(world: SimWorld, rig: &Rig) -> Result<(HilRig, Rigging), TrialError> {
    let hil = HilRig::start(world, [127, 0, 0, 1].into())?;
    let file = hil.devices_toml();
    let config = DevicesConfig::parse(&file, Path::new("the HIL rig's devices file"), rig)
        .map_err(|e| TrialError::HilDevices(e.to_string()))?;
    let real = config
        .all_real(rig)
        .map_err(|e| TrialError::HilDevices(e.to_string()))?;
    let rigging = Rigging::real(&real, rig, OPEN_TIMEOUT);
    if let Some(failed) = rigging.reports().iter().find(|r| r.state.is_err()) {
        let why = failed.state.clone().err().unwrap_or_default();
        let text = format!("{}: {}: {why}", failed.device, failed.driver);
        return Err(TrialError::HilDevices(text));
    }
    for i in 0..rig.arms.len() {
        let mut arm = rigging.arm(i);
        let began = Instant::now();
        while let Err(e) = arm.state() {
            if began.elapsed() > OPEN_TIMEOUT {
                return Err(TrialError::HilDevices(e.to_string()));
            }
            std::thread::sleep(Duration::from_millis(10));
        }
    }
    Ok((hil, rigging))
}
