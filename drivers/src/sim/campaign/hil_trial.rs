//! A trial through the hardware-in-the-loop rig: the trial's world is served behind the real
//! devices' protocols ([`HilRig`]), and the harvester drives it through the real drivers on the
//! devices file the rig writes (an all-real rigging: the wall's clock, no platform, the palm
//! cameras as frame streams), in real time. Only the judge looks at the world itself.

use std::path::Path;
use std::time::{Duration, Instant};

use vader_core::hal::{Arm, HalError};
use vader_core::robot::Rig;

use crate::device_config::{DevicesConfig, DevicesError};
use crate::real_devices::LeftToSimulator;
use crate::rigging::Rigging;
use crate::sim::SimWorld;
use crate::sim::hil::{HilError, HilRig};

/// Why a trial could not be served by a HIL rig.
#[derive(Debug, thiserror::Error)]
pub enum ServeError {
    /// The rig did not start.
    #[error("the HIL rig: {0}")]
    Rig(#[from] HilError),
    /// The rig's devices file did not load.
    #[error("the HIL rig's devices file: {0}")]
    File(#[from] DevicesError),
    /// The rig's devices file left a device to the simulator.
    #[error("the HIL rig's devices file: {0}")]
    NotAllReal(#[from] LeftToSimulator),
    /// A real driver did not open on the rig.
    #[error("the HIL rig's {device} ({driver}): {why}")]
    Offline {
        /// The device.
        device: String,
        /// Its driver.
        driver: String,
        /// Why, as its report says.
        why: String,
    },
    /// An arm sent no report in time.
    #[error("the HIL rig: {0}")]
    Silent(#[source] HalError),
}

/// How long each real driver may take to open on the rig, and each arm to send its first
/// report.
const OPEN_TIMEOUT: Duration = Duration::from_secs(5);

/// The trial's `world` served by a rig on loopback, and the real drivers on the file it writes,
/// each arm with its first report in.
pub(super) fn serve(world: SimWorld, rig: &Rig) -> Result<(HilRig, Rigging), ServeError> {
    let hil = HilRig::start(world, [127, 0, 0, 1].into())?;
    let file = hil.devices_toml();
    let config = DevicesConfig::parse(&file, Path::new("the HIL rig's devices file"), rig)?;
    let rigging = Rigging::real(&config.all_real(rig)?, rig, OPEN_TIMEOUT);
    if let Some(failed) = rigging.reports().iter().find(|r| r.state.is_err()) {
        return Err(ServeError::Offline {
            device: failed.device.clone(),
            driver: failed.driver.clone(),
            why: failed.state.clone().err().unwrap_or_default(),
        });
    }
    for i in 0..rig.arms.len() {
        let mut arm = rigging.arm(i);
        let began = Instant::now();
        while let Err(e) = arm.state() {
            if began.elapsed() > OPEN_TIMEOUT {
                return Err(ServeError::Silent(e));
            }
            std::thread::sleep(Duration::from_millis(10));
        }
    }
    Ok((hil, rigging))
}
