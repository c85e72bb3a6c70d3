//! The wgpu device the simulated cameras render with: any adapter, headless (no window or
//! display needed). On a machine without a GPU this is Mesa's software Vulkan (lavapipe).

use thiserror::Error;

/// Rendering could not start or failed.
#[derive(Debug, Error)]
pub enum RenderError {
    /// No adapter: neither a GPU nor a software Vulkan driver was found.
    #[error(
        "no graphics adapter found ({0}); install a Vulkan driver (Debian: mesa-vulkan-drivers libvulkan1)"
    )]
    NoAdapter(String),
    /// The adapter refused a device.
    #[error("the graphics adapter refused a device: {0}")]
    Device(String),
    /// The arm has no camera to render from.
    #[error("arm {0} carries no camera")]
    NoCamera(usize),
    /// Reading a frame back failed.
    #[error("reading the frame back from the GPU failed: {0}")]
    Readback(String),
}

/// A headless wgpu device and its queue.
pub struct Gpu {
    /// The device.
    pub device: wgpu::Device,
    /// Its queue.
    pub queue: wgpu::Queue,
    /// What the adapter calls itself ("llvmpipe (LLVM 15.0.6)" under lavapipe).
    pub adapter_name: String,
}

impl Gpu {
    /// Opens the first adapter wgpu offers (backends from `WGPU_BACKEND`, default all enabled).
    pub fn new() -> Result<Gpu, RenderError> {
        let instance =
            wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle_from_env());
        let adapter = pollster::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions {
            power_preference: wgpu::PowerPreference::HighPerformance,
            force_fallback_adapter: false,
            compatible_surface: None,
            ..Default::default()
        }))
        .map_err(|e| RenderError::NoAdapter(e.to_string()))?;
        let adapter_name = adapter.get_info().name;
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("vader sim cameras"),
            required_features: wgpu::Features::empty(),
            required_limits: wgpu::Limits::downlevel_defaults().using_resolution(adapter.limits()),
            ..Default::default()
        }))
        .map_err(|e| RenderError::Device(e.to_string()))?;
        Ok(Gpu {
            device,
            queue,
            adapter_name,
        })
    }
}
