//! What the console does with a live session apart from drawing it: opens the session on a
//! channel of its own, folds the updates that arrive into the console's model, hands the log
//! lines that came of them to the session's recording, carries out the operator's actions (the
//! window's clicks, or a browser's that the web console queued) and opens the next row. The
//! desktop window ([`super::ConsoleApp`]) draws it; `vader --web-listen ADDR --no-window` runs
//! it with no window at all, for a robot computer with no display.

use std::sync::Arc;
use std::sync::mpsc::{Receiver, RecvTimeoutError, channel};
use std::time::Duration;

use vader_core::harvest::HarvestOptions;
use vader_core::robot::Rig;
use vader_core::scene::Scene;
use vader_ui::action::Action;
use vader_ui::flow::{Level, RunStatus, Sink, Source, Update};
use vader_ui::model::{ConsoleModel, Settings};

use super::session::{Session, SessionConfig};
use crate::web::{Commander, WebServer};

/// Tells whoever draws the model that updates arrived: `true` for the steady ones (device
/// samples, camera frames), which may wait for the next frame drawn at a capped rate.
pub type Wake = Arc<dyn Fn(bool) + Send + Sync>;

/// The console's settings as `harvest` starts them.
pub fn settings_of(harvest: &HarvestOptions) -> Settings {
    Settings {
        gates: harvest.gates,
        rule: harvest.rule,
        speed_percent: 100,
    }
}

/// The model a session of `config` starts from.
fn fresh_model(config: &SessionConfig) -> ConsoleModel {
    ConsoleModel::new(
        Arc::new(config.rig.clone()),
        settings_of(&config.harvest),
        config.harvest.same_pepper,
    )
}

/// A sink that queues updates for the console and wakes it; every update goes to the web
/// console's server too, when it serves.
fn channel_to(wake: Wake, web: Option<Arc<WebServer>>) -> (Sink, Receiver<Update>) {
    let (sender, updates) = channel();
    let sink: Sink = Arc::new(move |update: Update| {
        if let Some(web) = &web {
            web.publish(update.clone());
        }
        let steady = matches!(
            update,
            Update::Live(_) | Update::Feed(_) | Update::Teleop(_) | Update::Recording(..)
        );
        if sender.send(update).is_ok() {
            wake(steady);
        }
    });
    (sink, updates)
}

/// A live session, or none (offline, in review), and the model folded from it.
pub struct Supervisor {
    session: Option<Arc<Session>>,
    /// The web console's server, when one serves: it gets every session's updates and
    /// commands the session open now.
    web: Option<Arc<WebServer>>,
    /// What the live session was built from (none offline), for the next row.
    config: Option<SessionConfig>,
    wake: Wake,
    updates: Receiver<Update>,
    model: ConsoleModel,
    /// Log lines handed to the session's recording so far.
    recorded_log: u64,
}

impl Supervisor {
    /// A new session of `config`, started when the config says so and served to browsers when
    /// `web` serves; a session that cannot be built leaves the model saying why.
    pub fn live(config: SessionConfig, web: Option<Arc<WebServer>>, wake: Wake) -> Supervisor {
        let (session, updates) = open(&config, web.as_ref(), &wake);
        if let Some(web) = &web {
            let woken = wake.clone();
            web.on_request(Arc::new(move || woken(false)));
        }
        Supervisor {
            session,
            web,
            model: fresh_model(&config),
            config: Some(config),
            wake,
            updates,
            recorded_log: 0,
        }
    }

    /// No pipeline: the model shows whatever is sent to the returned sink (a recorded
    /// session, a test's scripted stream); commands have nowhere to go.
    pub fn offline(rig: Rig, harvest: &HarvestOptions, wake: Wake) -> (Supervisor, Sink) {
        let (sink, updates) = channel_to(wake.clone(), None);
        let supervisor = Supervisor {
            session: None,
            web: None,
            config: None,
            wake,
            updates,
            model: ConsoleModel::new(Arc::new(rig), settings_of(harvest), harvest.same_pepper),
            recorded_log: 0,
        };
        (supervisor, sink)
    }

    /// Notes that `web` serves what this console shows (a review's server: there is no
    /// session for it to command).
    pub fn shown_on(&mut self, web: Arc<WebServer>) {
        self.web = Some(web);
    }

    /// The web console's server, when one serves.
    pub fn web(&self) -> Option<&Arc<WebServer>> {
        self.web.as_ref()
    }

    /// What the console shows.
    pub fn model(&self) -> &ConsoleModel {
        &self.model
    }

    /// The same, to change (review folds a recording into it; the panels change settings).
    pub fn model_mut(&mut self) -> &mut ConsoleModel {
        &mut self.model
    }

    /// Folds in every update that arrived, records the log lines that came of them, and
    /// carries out what browsers asked for; `true` when a new row began (the panels forget
    /// the old row's frames).
    pub fn drain(&mut self) -> bool {
        while let Ok(update) = self.updates.try_recv() {
            self.model.apply(update);
        }
        if let Some(session) = &self.session {
            for entry in self.model.log_since(self.recorded_log) {
                session.record_log(entry);
            }
        }
        self.recorded_log = self.model.logged();
        let asked = self
            .web
            .as_ref()
            .map(|w| w.take_requests())
            .unwrap_or_default();
        let mut new_row = false;
        for action in asked {
            new_row |= self.act(action);
        }
        new_row
    }

    /// Waits up to `timeout` for the next update, then drains (see [`Supervisor::drain`]).
    pub fn wait(&mut self, timeout: Duration) -> bool {
        match self.updates.recv_timeout(timeout) {
            Ok(update) => self.model.apply(update),
            Err(RecvTimeoutError::Timeout | RecvTimeoutError::Disconnected) => {}
        }
        self.drain()
    }

    /// Carries out the operator's `action`; `true` when it began a new row.
    pub fn act(&mut self, action: Action) -> bool {
        if action == Action::NextRow {
            return self.next_row();
        }
        let Some(session) = &self.session else {
            self.model.log(
                Level::Error,
                Source::Operator,
                "no session: nothing to command".into(),
            );
            return false;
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
        false
    }

    /// Ends this row's session and opens one on the next simulated row (the scene's next
    /// seed), keeping the settings; `true` when it did. Refused while the row's harvest is not
    /// over.
    fn next_row(&mut self) -> bool {
        let Some(config) = &mut self.config else {
            return false;
        };
        if !self.model.row_over() {
            let why = "the next row waits for this row's harvest to end".to_string();
            self.model.log(Level::Warn, Source::Operator, why);
            return false;
        }
        let scene = &config.scene;
        match Scene::generate(&scene.config, scene.seed + 1) {
            Ok(next) => config.scene = next,
            Err(why) => {
                let why = format!("cannot make the next row: {why}");
                self.model.log(Level::Error, Source::Harvester, why);
                return false;
            }
        }
        config.start = false;
        // The old session's threads stop, and its harvester stops the arms, before the new one
        // builds its world.
        self.session = None;
        let (session, updates) = open(config, self.web.as_ref(), &self.wake);
        self.session = session;
        self.updates = updates;
        let settings = self.model.settings;
        self.model =
            ConsoleModel::new(self.model.rig.clone(), settings, config.harvest.same_pepper);
        self.recorded_log = 0;
        true
    }
}

/// A session of `config` reporting to a new channel (`None`, with the reason on the channel,
/// when it cannot be built), started when the config says so, and served to the web console's
/// browsers when `web` serves.
fn open(
    config: &SessionConfig,
    web: Option<&Arc<WebServer>>,
    wake: &Wake,
) -> (Option<Arc<Session>>, Receiver<Update>) {
    if let Some(web) = web {
        web.begin(fresh_model(config));
    }
    let (sink, updates) = channel_to(wake.clone(), web.cloned());
    let session = match Session::new(config.clone(), sink.clone()) {
        Ok(s) => Some(Arc::new(s)),
        Err(why) => {
            sink(Update::Run(RunStatus::Failed(why.to_string())));
            None
        }
    };
    // Browsers command it from before it starts: a harvest never runs without its commander.
    if let (Some(web), Some(session)) = (web, &session) {
        let commander: Arc<dyn Commander> = session.clone();
        web.attach(Arc::downgrade(&commander));
    }
    if let (Some(session), true) = (&session, config.start)
        && let Err(why) = session.start()
    {
        sink(Update::Run(RunStatus::Failed(why.to_string())));
    }
    (session, updates)
}
