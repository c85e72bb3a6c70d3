//! The operator console: a GPU-rendered window (eframe + wgpu) over a session on the built-in
//! simulator. The pipeline runs on its own threads ([`session`]); the window folds what they
//! send into its [`model`] and draws it, and only ever sends commands back.

pub mod app;
pub mod bottom;
pub mod controls;
pub mod feeds;
pub mod model;
pub mod recording;
pub mod review;
pub mod scene3d;
pub mod session;
pub mod side;
pub mod teleop;

pub use app::ConsoleApp;
pub use session::{Session, SessionConfig};
pub use teleop::TeleopConfig;

/// Opens the console window on `config` and runs until it is closed.
pub fn run(config: SessionConfig) -> anyhow::Result<()> {
    let options = eframe::NativeOptions {
        viewport: eframe::egui::ViewportBuilder::default()
            .with_title("VADER console")
            .with_inner_size([1600.0, 1000.0]),
        renderer: eframe::Renderer::Wgpu,
        ..Default::default()
    };
    eframe::run_native(
        "VADER console",
        options,
        Box::new(move |cc| Ok(Box::new(ConsoleApp::new(cc, config)))),
    )
    .map_err(|e| anyhow::anyhow!("the console window: {e}"))
}
