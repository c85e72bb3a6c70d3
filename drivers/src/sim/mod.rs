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
pub mod lighting;
pub mod render;
pub mod scene;
pub mod tool;
pub mod world;

pub use camera::CameraRig;
pub use config::{HarvestConfig, PlatformConfig, SimConfig};
pub use devices::{
    Pacing, SharedWorld, SimArmDevice, SimCameraDevice, SimClock, SimPlatformDevice, SimToolDevice,
};
pub use harvest::{HarvestEvent, PepperState};
pub use lighting::Lighting;
pub use scene::{Scene, SceneConfig, SceneError};
pub use world::{SimError, SimWorld, WorldEvent};
