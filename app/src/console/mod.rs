//! The operator console on the desktop: a GPU-rendered window (eframe + wgpu) over a session
//! on the built-in simulator or a rig. The pipeline runs on its own threads ([`session`]) and
//! sends `vader_ui::flow::Update`s to a `Sink`; the window folds them into its model and draws
//! it with `vader_ui`'s panels, and only ever sends commands back. Recording, review, the
//! GELLO follower and the Foxglove server live here too: they need files, threads and devices.
//! With no window ([`serve`]), the same [`supervisor`] runs the session for the web console.

pub mod app;
pub mod foxglove;
pub mod frame_cache;
pub mod playback;
pub mod recording;
pub mod review;
pub mod session;
pub mod supervisor;
pub mod teleop;
pub mod watchdog;

pub use app::ConsoleApp;
pub use session::{Session, SessionConfig};
pub use teleop::TeleopConfig;

use std::sync::Arc;

use crate::web::WebServer;

/// Opens the console window on `config` and runs until it is closed (by the operator, the
/// window system or a stop signal, see [`crate::stop`]).
pub fn run(config: SessionConfig, web: Option<Arc<WebServer>>) -> anyhow::Result<()> {
    open_window("VADER console", move |cc| ConsoleApp::new(cc, config, web))
}

/// How long the window-less console waits for an update before it looks for a stop signal.
const HEADLESS_WAIT: std::time::Duration = std::time::Duration::from_millis(100);

/// Runs a session of `config` with no window, served to browsers by `web`, until a stop signal:
/// the console's work (folding the updates, recording the log, carrying out the browsers'
/// commands and next rows) without drawing it, for a robot computer with no display. The stop
/// takes the window's way out: the session is dropped, its harvester stops the arms and its
/// recording is closed with its summary.
pub fn serve(config: SessionConfig, web: Arc<WebServer>) -> anyhow::Result<()> {
    let stop = crate::stop::install()?;
    let mut supervisor = supervisor::Supervisor::live(config, Some(web), Arc::new(|_| {}));
    while !stop.requested() {
        supervisor.wait(HEADLESS_WAIT);
    }
    Ok(())
}

/// Opens the console in review mode on the recorded session at `path`. Its indexes are read
/// first (a file that is no session is refused before a window opens); the window comes up and
/// shows its updates being read.
pub fn review(rig: vader_core::robot::Rig, path: &std::path::Path) -> anyhow::Result<()> {
    let recording = vader_record::Recording::open(path)?;
    if recording.count(&vader_core::record::channels::UPDATES) == 0 {
        return Err(review::ReviewError::NoUpdates(path.to_path_buf()).into());
    }
    for warning in &recording.warnings {
        tracing::warn!("{}: {warning}", path.display());
    }
    let title = format!("VADER review: {}", path.display());
    let harvest = vader_core::harvest::HarvestOptions::default();
    let path = path.to_path_buf();
    open_window(&title, move |cc| {
        ConsoleApp::review_recording(cc, rig, &harvest, recording, &path)
    })
}

/// Opens the console in review mode on `replay`, a session read already and served to
/// browsers by `web`.
pub fn review_served(
    rig: vader_core::robot::Rig,
    replay: review::Replay,
    web: Arc<WebServer>,
) -> anyhow::Result<()> {
    let title = format!("VADER review: {}", replay.path.display());
    let harvest = vader_core::harvest::HarvestOptions::default();
    open_window(&title, move |cc| {
        ConsoleApp::review(cc, rig, &harvest, replay).serving(web)
    })
}

fn open_window(
    title: &str,
    make: impl FnOnce(&eframe::CreationContext<'_>) -> ConsoleApp + 'static,
) -> anyhow::Result<()> {
    let options = eframe::NativeOptions {
        viewport: eframe::egui::ViewportBuilder::default()
            .with_title(title)
            .with_inner_size([1600.0, 1000.0]),
        renderer: eframe::Renderer::Wgpu,
        ..Default::default()
    };
    let stop = crate::stop::install()?;
    eframe::run_native(
        title,
        options,
        Box::new(move |cc| {
            close_on_stop(stop, cc.egui_ctx.clone());
            Ok(Box::new(make(cc)))
        }),
    )
    .map_err(|e| anyhow::anyhow!("the console window: {e}"))
}

/// How often the stop watcher looks at the signal flag.
const STOP_POLL: std::time::Duration = std::time::Duration::from_millis(50);

/// Closes the window once a stop signal came. The close takes the usual way out: the session
/// is dropped, its harvester stops the arms and its recording is closed with its summary.
fn close_on_stop(stop: &'static crate::stop::StopRequest, ctx: eframe::egui::Context) {
    let watch = move || {
        while !stop.requested() {
            std::thread::sleep(STOP_POLL);
        }
        ctx.send_viewport_cmd(eframe::egui::ViewportCommand::Close);
        ctx.request_repaint();
    };
    if let Err(e) = std::thread::Builder::new()
        .name("stop watch".into())
        .spawn(watch)
    {
        tracing::warn!("no stop watcher ({e}): a signal ends the console only at its second");
    }
}
