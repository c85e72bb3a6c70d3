//! The console window on the desktop: `vader_ui`'s panels over a session (or, in review, a
//! recording's playback bar above them). Each frame folds in what the pipeline sent, draws, and
//! turns the operator's clicks into session calls.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicU32, Ordering};
use std::sync::mpsc::{Receiver, channel};
use std::time::Duration;

use eframe::egui;
use vader_core::harvest::HarvestOptions;
use vader_record::Recording;
use vader_ui::flow::{Level, Sink, Source};
use vader_ui::model::ConsoleModel;
use vader_ui::remote::Rights;
use vader_ui::view::{ConsoleView, Mode};

use super::playback::{self, Playback};
use super::review::{self, Replay};
use super::session::SessionConfig;
use super::supervisor::{Supervisor, Wake};
use crate::web::WebServer;

pub use super::supervisor::settings_of;

/// The shortest time between repaints for device samples and camera frames (15 Hz).
const STEADY_REPAINT: Duration = Duration::from_millis(66);

/// Wakes the window: steady updates are drawn at a capped rate, everything else at once.
fn repaint(ctx: &egui::Context) -> Wake {
    let ctx = ctx.clone();
    Arc::new(move |steady| {
        if steady {
            ctx.request_repaint_after(STEADY_REPAINT);
        } else {
            ctx.request_repaint();
        }
    })
}

/// The operator console.
pub struct ConsoleApp {
    /// The session and the model folded from it (none offline and in review).
    supervisor: Supervisor,
    view: ConsoleView,
    /// Review mode: the recorded session and the cursor.
    playback: Option<Playback>,
    /// Review mode: the session being opened.
    opening: Option<Opening>,
    /// Estimates this close are one pepper, m (for a fresh model).
    same_pepper: f64,
}

impl ConsoleApp {
    /// The console on a new session of `config`, its renderer registered with egui's wgpu
    /// state. A session that cannot be built leaves the console up, saying why.
    pub fn new(
        cc: &eframe::CreationContext<'_>,
        config: SessionConfig,
        web: Option<Arc<WebServer>>,
    ) -> Self {
        let same_pepper = config.harvest.same_pepper;
        let view = ConsoleView::new(cc.wgpu_render_state.as_ref(), &config.rig);
        let supervisor = Supervisor::live(config, web, repaint(&cc.egui_ctx));
        ConsoleApp::with(supervisor, view, same_pepper)
    }

    /// A console without a pipeline, showing whatever is sent to the returned sink (a
    /// recorded session, a test's scripted stream); commands have nowhere to go.
    pub fn offline(
        cc: &eframe::CreationContext<'_>,
        rig: vader_core::robot::Rig,
        harvest: &HarvestOptions,
    ) -> (Self, Sink) {
        let view = ConsoleView::new(cc.wgpu_render_state.as_ref(), &rig);
        let (supervisor, sink) = Supervisor::offline(rig, harvest, repaint(&cc.egui_ctx));
        (
            ConsoleApp::with(supervisor, view, harvest.same_pepper),
            sink,
        )
    }

    fn with(supervisor: Supervisor, view: ConsoleView, same_pepper: f64) -> Self {
        ConsoleApp {
            supervisor,
            view,
            playback: None,
            opening: None,
            same_pepper,
        }
    }

    /// The console in review mode on a recorded session: no pipeline; the panels show the
    /// session at the review cursor.
    pub fn review(
        cc: &eframe::CreationContext<'_>,
        rig: vader_core::robot::Rig,
        harvest: &HarvestOptions,
        replay: Replay,
    ) -> Self {
        let (mut app, _) = ConsoleApp::offline(cc, rig, harvest);
        app.start_review(replay);
        app
    }

    /// The console in review mode on `recording`, read from `path`: its updates are read on a
    /// thread of their own while the window shows how far it has got.
    pub fn review_recording(
        cc: &eframe::CreationContext<'_>,
        rig: vader_core::robot::Rig,
        harvest: &HarvestOptions,
        recording: Recording,
        path: &Path,
    ) -> Self {
        let (mut app, _) = ConsoleApp::offline(cc, rig, harvest);
        let opening = Opening::start(recording, path.to_path_buf(), cc.egui_ctx.clone());
        app.opening = Some(opening);
        app
    }

    fn start_review(&mut self, replay: Replay) {
        for warning in &replay.warnings {
            self.supervisor.model_mut().log(
                Level::Warn,
                Source::Device,
                format!("review: {warning}"),
            );
        }
        self.playback = Some(playback::of(replay));
    }

    /// While a session is being opened, shows how far it has got (or why it failed) and
    /// `true`; once it is open, starts reviewing it.
    fn show_opening(&mut self, ui: &mut egui::Ui) -> bool {
        let Some(opening) = &mut self.opening else {
            return false;
        };
        if let Ok(result) = opening.done.try_recv() {
            match result {
                Ok(replay) => {
                    self.opening = None;
                    self.start_review(replay);
                    return false;
                }
                Err(why) => opening.failed = Some(why.to_string()),
            }
        }
        egui::CentralPanel::default().show(ui, |ui| {
            ui.add_space(ui.available_height() * 0.4);
            ui.vertical_centered(|ui| match &opening.failed {
                Some(why) => {
                    ui.colored_label(
                        egui::Color32::from_rgb(230, 90, 80),
                        "Cannot open the session",
                    );
                    ui.label(why);
                }
                None => {
                    let done = f32::from_bits(opening.progress.load(Ordering::Relaxed));
                    ui.label(format!("Opening {}", opening.path.display()));
                    ui.add(
                        egui::ProgressBar::new(done)
                            .show_percentage()
                            .desired_width(420.0),
                    );
                }
            });
        });
        true
    }

    /// Serves this console's session to browsers through `web` too (a review's; a live
    /// session's server is given to [`ConsoleApp::new`]): the window shows who is connected.
    pub fn serving(mut self, web: Arc<WebServer>) -> Self {
        self.supervisor.shown_on(web);
        self
    }

    /// The review cursor, in review mode.
    pub fn playback(&mut self) -> Option<&mut Playback> {
        self.playback.as_mut()
    }

    /// What the console shows (for tests and benchmarks).
    pub fn model(&self) -> &ConsoleModel {
        self.supervisor.model()
    }
}

impl eframe::App for ConsoleApp {
    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        if self.show_opening(ui) {
            return;
        }
        if self.supervisor.drain() {
            self.view.clear_feeds();
        }
        if let Some(web) = self.supervisor.web() {
            egui::Panel::top("browsers").show(ui, |ui| browsers(ui, web));
            // Browsers come and go without an update to repaint for.
            ui.ctx().request_repaint_after(PRESENCE_REPAINT);
        }
        if let Some(playback) = &mut self.playback {
            egui::Panel::top("review").show(ui, |ui| {
                ui.add_space(4.0);
                playback.bar(ui);
                ui.add_space(2.0);
            });
            let model = self.supervisor.model_mut();
            let (rig, settings, same) = (model.rig.clone(), model.settings, self.same_pepper);
            playback.update(model, || ConsoleModel::new(rig, settings, same));
            if playback.busy() {
                ui.ctx().request_repaint_after(STEADY_REPAINT);
            }
        }
        let mode = if self.playback.is_some() {
            Mode::Watch
        } else {
            Mode::Live
        };
        let actions = self.view.show(ui, self.supervisor.model_mut(), mode);
        for action in actions {
            if self.supervisor.act(action) {
                self.view.clear_feeds();
            }
        }
    }
}

/// How often the window looks again at who is connected from a browser.
const PRESENCE_REPAINT: Duration = Duration::from_secs(1);

/// The colour of the browser commanding the robot.
const COMMANDING: egui::Color32 = egui::Color32::from_rgb(230, 160, 60);

/// One line on the browsers connected to the web console and which one commands, so the
/// operator at the robot knows who else is steering it.
fn browsers(ui: &mut egui::Ui, web: &WebServer) {
    let presence = web.presence();
    ui.horizontal_wrapped(|ui| {
        ui.label(format!("web console on http://{}:", web.addr()));
        if presence.browsers.is_empty() {
            ui.weak("no browser connected");
        } else {
            let who: Vec<String> = presence
                .browsers
                .iter()
                .map(|(name, rights)| match rights {
                    Rights::View => format!("{name} views"),
                    Rights::Command => format!("{name} may command"),
                })
                .collect();
            let n = presence.browsers.len();
            let plural = if n == 1 { "" } else { "s" };
            ui.label(format!("{n} browser{plural} ({})", who.join("; ")));
        }
        if let Some(holder) = &presence.holder {
            ui.separator();
            ui.colored_label(COMMANDING, format!("{holder} commands the robot"));
        }
    });
}

/// A session being read for review.
struct Opening {
    path: PathBuf,
    /// How far, 0..1, as an `f32`'s bits.
    progress: Arc<AtomicU32>,
    done: Receiver<Result<Replay, review::ReviewError>>,
    failed: Option<String>,
}

impl Opening {
    fn start(recording: Recording, path: PathBuf, ctx: egui::Context) -> Opening {
        let progress = Arc::new(AtomicU32::new(0));
        let (send, done) = channel();
        let (file, shared) = (path.clone(), progress.clone());
        std::thread::Builder::new()
            .name("open session".into())
            .spawn(move || {
                let result = review::replay_of(recording, &file, &|p| {
                    shared.store((p as f32).to_bits(), Ordering::Relaxed);
                    ctx.request_repaint();
                });
                let _ = send.send(result);
                ctx.request_repaint();
            })
            .expect("a thread to open the session");
        Opening {
            path,
            progress,
            done,
            failed: None,
        }
    }
}
