//! The built-in simulator: both arms under joint limits, the tools, a plant row with peppers on
//! detachable peduncles, and the palm cameras rendered with wgpu.

pub mod arm;
pub mod camera;
pub mod campaign;
pub mod config;
pub mod d405;
pub mod dataset;
pub mod devices;
pub mod harvest;
pub mod hil;
pub mod render;
pub mod tool;
pub mod world;

pub use camera::{CameraRig, Exposure};
pub use config::{HarvestConfig, PlatformConfig, SimConfig, SimConfigError};
pub use devices::{
    Pacing, SharedWorld, SimArmDevice, SimCameraDevice, SimClock, SimPlatformDevice, SimToolDevice,
    follower_rig, harvest_devices,
};
pub use harvest::{HarvestEvent, PepperState};
// The row the simulator runs is core's (the console's web client draws it without the simulator).
pub use vader_core::scene::{Lighting, Scene, SceneConfig, SceneError, ScenePart};
pub use world::{SimError, SimWorld, WorldEvent};

/// SplitMix64's increment (2^64 over the golden ratio).
pub(crate) const GOLDEN_GAMMA: u64 = 0x9e37_79b9_7f4a_7c15;

/// SplitMix64's finaliser: spreads `z`'s bits over the whole word, so seeds derived from
/// neighbouring integers are unrelated.
pub(crate) fn splitmix(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}
