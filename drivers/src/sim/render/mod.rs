//! Offscreen rendering of the palm cameras with wgpu: one pass writes colour, per-pixel labels and
//! true depth (shaders/sim_camera.wgsl) over the meshes of `vader_core::mesh`; the frame is read back for the D405 noise model.

pub mod geometry;
pub mod gpu;
pub mod pass;

pub use geometry::SceneGeometry;
pub use gpu::{Gpu, RenderError};
pub use pass::{CameraPass, RawFrame, View};
