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
use vader_core::scene::Scene;
use vader_record::Recording;
use vader_ui::action::Action;
use vader_ui::flow::{Level, RunStatus, Sink, Source, Update};
use vader_ui::model::{ConsoleModel, Settings};
use vader_ui::remote::Rights;
use vader_ui::view::{ConsoleView, Mode};

use super::playback::{self, Playback};
use super::review::{self, Replay};
use super::session::{Session, SessionConfig};
use crate::web::{Commander, WebServer};

/// The shortest time between repaints for device samples and camera frames (15 Hz).
const STEADY_REPAINT: Duration = Duration::from_millis(66);

/// A sink that queues updates for the console and asks `ctx` to repaint, and the queue; every
/// update goes to the web console's server too, when it serves.
fn channel_to(ctx: &egui::Context, web: Option<Arc<WebServer>>) -> (Sink, Receiver<Update>) {
    let (sender, updates) = channel();
    let ctx = ctx.clone();
    let sink: Sink = Arc::new(move |update: Update| {
        if let Some(web) = &web {
            web.publish(update.clone());
        }
        // Device samples and camera frames come steadily: they are drawn at a capped rate;
        // everything else at once.
        let steady = matches!(
            update,
            Update::Live(_) | Update::Feed(_) | Update::Teleop(_) | Update::Recording(..)
        );
        if sender.send(update).is_ok() {
            if steady {
                ctx.request_repaint_after(STEADY_REPAINT);
            } else {
                ctx.request_repaint();
            }
        }
    });
    (sink, updates)
}

/// A session of `config` reporting to a new channel of `ctx` (`None`, with the reason on the
/// channel, when it cannot be built), started when the config says so, and served to the web
/// console's browsers when `web` serves.
fn open(
    ctx: &egui::Context,
    config: &SessionConfig,
    web: Option<&Arc<WebServer>>,
) -> (Option<Arc<Session>>, Receiver<Update>) {
    if let Some(web) = web {
        web.begin(fresh_model(config));
    }
    let (sink, updates) = channel_to(ctx, web.cloned());
    let session = match Session::new(config.clone(), sink.clone()) {
        Ok(s) => Some(Arc::new(s)),
        Err(why) => {
            sink(Update::Run(RunStatus::Failed(why.to_string())));
            None
        }
    };
    if let (Some(session), true) = (&session, config.start)
        && let Err(why) = session.start()
    {
        sink(Update::Run(RunStatus::Failed(why.to_string())));
    }
    if let (Some(web), Some(session)) = (web, &session) {
        let commander: Arc<dyn Commander> = session.clone();
        web.attach(Arc::downgrade(&commander));
    }
    (session, updates)
}

/// The model a session of `config` starts from.
fn fresh_model(config: &SessionConfig) -> ConsoleModel {
    ConsoleModel::new(
        Arc::new(config.rig.clone()),
        settings_of(&config.harvest),
        config.harvest.same_pepper,
    )
}

/// The console's settings as `harvest` starts them.
pub fn settings_of(harvest: &HarvestOptions) -> Settings {
    Settings {
        gates: harvest.gates,
        rule: harvest.rule,
        speed_percent: 100,
    }
}

/// The operator console.
pub struct ConsoleApp {
    session: Option<Arc<Session>>,
    /// The web console's server, when `--web-listen` serves one: it gets every session's
    /// updates and commands the session open now.
    web: Option<Arc<WebServer>>,
    /// What the live session was built from (none offline), for the next row.
    config: Option<SessionConfig>,
    ctx: egui::Context,
    updates: Receiver<Update>,
    model: ConsoleModel,
    view: ConsoleView,
    /// Log lines handed to the session's recording so far.
    recorded_log: u64,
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
        let (session, updates) = open(&cc.egui_ctx, &config, web.as_ref());
        let mut app = Self::with(cc, config.rig.clone(), &config.harvest, session, updates);
        app.config = Some(config);
        app.web = web;
        app
    }

    /// Ends this row's session and opens one on the next simulated row (the scene's next seed),
    /// keeping the settings and the view.
    fn next_row(&mut self) {
        let Some(config) = &mut self.config else {
            return;
        };
        let scene = &config.scene;
        match Scene::generate(&scene.config, scene.seed + 1) {
            Ok(next) => config.scene = next,
            Err(why) => {
                let why = format!("cannot make the next row: {why}");
                self.model.log(Level::Error, Source::Harvester, why);
                return;
            }
        }
        config.start = false;
        // The old session's threads stop, and its harvester stops the arms, before the new one
        // builds its world.
        self.session = None;
        let (session, updates) = open(&self.ctx, config, self.web.as_ref());
        self.session = session;
        self.updates = updates;
        let settings = self.model.settings;
        self.model =
            ConsoleModel::new(self.model.rig.clone(), settings, config.harvest.same_pepper);
        self.recorded_log = 0;
        self.view.clear_feeds();
    }

    /// A console without a pipeline, showing whatever is sent to the returned sink (a
    /// recorded session, a test's scripted stream); commands have nowhere to go.
    pub fn offline(
        cc: &eframe::CreationContext<'_>,
        rig: vader_core::robot::Rig,
        harvest: &HarvestOptions,
    ) -> (Self, Sink) {
        let (sink, updates) = channel_to(&cc.egui_ctx, None);
        (Self::with(cc, rig, harvest, None, updates), sink)
    }

    fn with(
        cc: &eframe::CreationContext<'_>,
        rig: vader_core::robot::Rig,
        harvest: &HarvestOptions,
        session: Option<Arc<Session>>,
        updates: Receiver<Update>,
    ) -> Self {
        let settings = settings_of(harvest);
        let rig = Arc::new(rig);
        ConsoleApp {
            session,
            web: None,
            config: None,
            ctx: cc.egui_ctx.clone(),
            updates,
            model: ConsoleModel::new(rig.clone(), settings, harvest.same_pepper),
            view: ConsoleView::new(cc.wgpu_render_state.as_ref(), &rig),
            recorded_log: 0,
            playback: None,
            opening: None,
            same_pepper: harvest.same_pepper,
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
        let (_, updates) = channel();
        let mut app = Self::with(cc, rig, harvest, None, updates);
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
        let (_, updates) = channel();
        let mut app = Self::with(cc, rig, harvest, None, updates);
        let opening = Opening::start(recording, path.to_path_buf(), cc.egui_ctx.clone());
        app.opening = Some(opening);
        app
    }

    fn start_review(&mut self, replay: Replay) {
        for warning in &replay.warnings {
            self.model
                .log(Level::Warn, Source::Device, format!("review: {warning}"));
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
        self.web = Some(web);
        self
    }

    /// The review cursor, in review mode.
    pub fn playback(&mut self) -> Option<&mut Playback> {
        self.playback.as_mut()
    }

    /// What the console shows (for tests and benchmarks).
    pub fn model(&self) -> &ConsoleModel {
        &self.model
    }

    /// Folds in every update that arrived, and records the log lines that came of them.
    fn drain(&mut self) {
        while let Ok(update) = self.updates.try_recv() {
            self.model.apply(update);
        }
        if let Some(session) = &self.session {
            for entry in self.model.log_since(self.recorded_log) {
                session.record_log(entry);
            }
        }
        self.recorded_log = self.model.logged();
    }

    fn act(&mut self, action: Action) {
        if action == Action::NextRow {
            self.next_row();
            return;
        }
        let Some(session) = &self.session else {
            self.model.log(
                Level::Error,
                Source::Operator,
                "no session: nothing to command".into(),
            );
            return;
        };
        match action {
            Action::Start => {
                if let Err(why) = session.start() {
                    self.model
                        .log(Level::Warn, Source::Operator, why.to_string());
                }
            }
            Action::Command(command) => session.command(command),
            Action::Jog(jog) => session.jog(jog),
            Action::NextRow => {}
        }
    }
}

impl eframe::App for ConsoleApp {
    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        if self.show_opening(ui) {
            return;
        }
        self.drain();
        if let Some(web) = &self.web {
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
            let (rig, settings, same) = (
                self.model.rig.clone(),
                self.model.settings,
                self.same_pepper,
            );
            playback.update(&mut self.model, || ConsoleModel::new(rig, settings, same));
            if playback.busy() {
                ui.ctx().request_repaint_after(STEADY_REPAINT);
            }
        }
        let mode = if self.playback.is_some() {
            Mode::Watch
        } else {
            Mode::Live
        };
        let actions = self.view.show(ui, &mut self.model, mode);
        for action in actions {
            self.act(action);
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
