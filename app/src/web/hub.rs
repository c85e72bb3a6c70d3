//! The web console's hub: every browser's queue, who commands, what a browser that joins late
//! must be sent to catch up, and the commands in flight to the harvester. Sockets and threads
//! are `connection`'s; everything here runs under one lock, so a browser that joins sees each
//! update exactly once, either in its catch-up or live.
//!
//! Catch-up is the session's updates so far, in order, with two savings: of the steady ones
//! (device samples, teleop and recording status, each camera's live frame) only the latest is
//! kept, and only the latest look keeps its frames' pixels (the panels show no older ones).
//! A recorded session's catch-up is the whole recording, in parts sent in the background (a
//! browser's asks for pixels go first); its frames' pixels are sent to whoever asks.

use std::collections::{BTreeMap, HashMap, VecDeque};
use std::net::SocketAddr;
use std::sync::{Arc, Weak};
use std::time::{Duration, Instant};

use tokio::sync::mpsc;
use tokio_tungstenite::tungstenite::{Bytes, Message};
use vader_core::harvest::{Command, Event};
use vader_ui::action::Action;
use vader_ui::flow::{Level, Update};
use vader_ui::model::ConsoleModel;
use vader_ui::remote::{
    ClientMessage, Control, MAX_CLIENT_MESSAGE, MAX_FRAMES_ASKED, Refusal, Rights, Served,
    ServerMessage, WantedFrame, Welcome, encode,
};

use super::Commander;
use super::review::Recorded;

/// Browsers served at once; the next is refused until one leaves.
pub const MAX_BROWSERS: usize = 16;

/// Messages queued for a browser. A live camera frame is not queued for a browser with more
/// than half this waiting (its link is slow: it gets fewer frames); any other message that does
/// not fit drops the browser, whose model could no longer follow.
pub const QUEUE: usize = 1024;

/// How long a command may wait for the harvester's answer before the browser is told it got
/// none.
pub const ANSWER_TIMEOUT: Duration = Duration::from_secs(2);

/// A browser's number.
pub type BrowserId = u64;

/// Why a browser was not let in.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum JoinRefusal {
    /// [`MAX_BROWSERS`] are connected.
    #[error("{MAX_BROWSERS} browsers are connected already")]
    Full,
}

/// A connected browser.
struct Browser {
    name: String,
    rights: Rights,
    queue: mpsc::Sender<Message>,
}

/// A command sent to the harvester for a browser, awaiting its `Event::Command`.
struct InFlight {
    browser: BrowserId,
    id: u64,
    command: Command,
    sent: Instant,
}

/// What the hub serves.
pub enum Serving {
    /// A running session, from this model on.
    Live(Box<ConsoleModel>),
    /// A recorded session.
    Review(Arc<Recorded>),
}

/// Who is connected, as the robot's own console shows it.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Presence {
    /// Each browser's name and rights, in the order they joined.
    pub browsers: Vec<(String, Rights)>,
    /// The browser in control, by name.
    pub holder: Option<String>,
}

/// What a browser that joins is sent before anything else.
pub struct CatchUp {
    /// In order, before any other message: the welcome, who commands, a live session so far.
    pub first: Vec<Bytes>,
    /// In order, whenever nothing else waits: a recorded session's parts.
    pub background: Vec<Bytes>,
}

/// Which steady update a catch-up keeps the latest of.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord)]
enum Steady {
    Live,
    Teleop,
    Recording,
    Feed(String),
}

/// The hub's state (see the module's doc).
pub struct Hub {
    /// The welcome every browser gets, its name and rights filled in.
    welcome: Welcome,
    /// A live session's own fold (the commands' rules are the panels' own), or the recording.
    serving: Serving,
    browsers: HashMap<BrowserId, Browser>,
    next_browser: BrowserId,
    controller: Option<BrowserId>,
    history: Vec<Bytes>,
    /// The latest look's place in `history` and the look, to send again without its pixels
    /// once a newer one comes.
    last_look: Option<(usize, Update)>,
    steady: BTreeMap<Steady, Bytes>,
    in_flight: VecDeque<InFlight>,
    commander: Option<Weak<dyn Commander>>,
    /// What browsers asked of the robot's console itself (the next row), not yet taken.
    requests: Vec<Action>,
    /// Tells the robot's console a request waits.
    wake: Option<Waker>,
}

/// Tells the robot's console something waits for it.
pub type Waker = Arc<dyn Fn() + Send + Sync>;

impl Hub {
    /// A hub serving `serving` to browsers welcomed with `welcome` (its `you` and `rights` are
    /// each browser's own; its `served` is what `serving` is).
    pub fn new(welcome: Welcome, serving: Serving) -> Hub {
        let served = match serving {
            Serving::Live(_) => Served::Live,
            Serving::Review(_) => Served::Review,
        };
        Hub {
            welcome: Welcome { served, ..welcome },
            serving,
            browsers: HashMap::new(),
            next_browser: 1,
            controller: None,
            history: Vec::new(),
            last_look: None,
            steady: BTreeMap::new(),
            in_flight: VecDeque::new(),
            commander: None,
            requests: Vec::new(),
            wake: None,
        }
    }

    /// `wake` is called when a browser asks the robot's console itself for something.
    pub fn on_request(&mut self, wake: Waker) {
        self.wake = Some(wake);
    }

    /// What browsers asked of the robot's console since the last call.
    pub fn take_requests(&mut self) -> Vec<Action> {
        std::mem::take(&mut self.requests)
    }

    /// Commands go to `commander` from now on.
    pub fn attach(&mut self, commander: Weak<dyn Commander>) {
        self.commander = Some(commander);
    }

    /// A new session begins (the next row): every browser starts again from an empty model,
    /// as the desktop console does.
    pub fn begin(&mut self, fresh: ConsoleModel) {
        self.serving = Serving::Live(Box::new(fresh));
        self.history.clear();
        self.steady.clear();
        self.last_look = None;
        self.in_flight.clear();
        if let Some(bytes) = encoded(&ServerMessage::Reset) {
            self.broadcast(&bytes, false);
        }
    }

    /// Lets a browser in with `rights`, its messages to go to `queue`: its number and what it
    /// must be sent first (welcome, who commands, the session so far).
    pub fn join(
        &mut self,
        rights: Rights,
        peer: SocketAddr,
        queue: mpsc::Sender<Message>,
    ) -> Result<(BrowserId, CatchUp), JoinRefusal> {
        if self.browsers.len() >= MAX_BROWSERS {
            return Err(JoinRefusal::Full);
        }
        let id = self.next_browser;
        self.next_browser += 1;
        let name = format!("browser {id} at {}", peer.ip());
        let welcome = Welcome {
            you: name.clone(),
            rights,
            ..self.welcome.clone()
        };
        let mut first: Vec<Bytes> = [
            ServerMessage::Welcome(Box::new(welcome)),
            ServerMessage::Control(self.control()),
        ]
        .iter()
        .filter_map(encoded)
        .collect();
        first.extend(self.history.iter().cloned());
        first.extend(self.steady.values().cloned());
        let background = match &self.serving {
            Serving::Live(_) => Vec::new(),
            Serving::Review(recorded) => recorded.parts().to_vec(),
        };
        self.browsers.insert(
            id,
            Browser {
                name,
                rights,
                queue,
            },
        );
        Ok((id, CatchUp { first, background }))
    }

    /// The browser's name.
    pub fn name(&self, browser: BrowserId) -> Option<&str> {
        self.browsers.get(&browser).map(|b| b.name.as_str())
    }

    /// Browsers connected now.
    pub fn browsers(&self) -> usize {
        self.browsers.len()
    }

    /// Who is connected and who commands.
    pub fn presence(&self) -> Presence {
        let mut ids: Vec<&BrowserId> = self.browsers.keys().collect();
        ids.sort();
        Presence {
            browsers: ids
                .into_iter()
                .map(|id| {
                    let b = &self.browsers[id];
                    (b.name.clone(), b.rights)
                })
                .collect(),
            holder: self.control().holder,
        }
    }

    /// A browser left (or its link was lost). If it commanded, control is free again and a
    /// harvest in motion pauses: a lost link never leaves the arms moving for nobody.
    pub fn leave(&mut self, browser: BrowserId, why: &str) {
        let Some(gone) = self.browsers.remove(&browser) else {
            return;
        };
        self.in_flight.retain(|f| f.browser != browser);
        if self.controller != Some(browser) {
            return;
        }
        self.controller = None;
        self.send_control();
        let Some(commander) = self.commander() else {
            return;
        };
        let pausable = matches!(&self.serving, Serving::Live(model) if model.admissible(Command::Pause).is_ok());
        if pausable {
            commander.note(
                Level::Warn,
                format!(
                    "{} lost its link while commanding ({why}): pausing",
                    gone.name
                ),
            );
            commander.command(Command::Pause);
        } else {
            commander.note(
                Level::Warn,
                format!("{} lost its link while commanding ({why})", gone.name),
            );
        }
    }

    /// One update of the session: folded into the hub's model, answered to a browser whose
    /// command it settles, kept for catch-up and sent to every browser.
    pub fn publish(&mut self, update: Update) {
        if matches!(update, Update::TeleopTick(_)) {
            // The follower's 100 Hz ticks are for the recording; no console is sent them.
            return;
        }
        if let Update::Harvest(Event::Command {
            command, result, ..
        }) = &update
            && let Some(at) = self.in_flight.iter().position(|f| f.command == *command)
            && let Some(done) = self.in_flight.remove(at)
        {
            let outcome = result.map_err(|refusal| Refusal::Harvester {
                command: done.command,
                refusal,
            });
            self.reply(done.browser, done.id, outcome);
        }
        let message = ServerMessage::Update(update.clone());
        let Some(bytes) = encoded(&message) else {
            return;
        };
        match steady_kind(&update) {
            Some(kind) => {
                self.steady.insert(kind, bytes.clone());
            }
            None => {
                if matches!(update, Update::Harvest(Event::Perceived { .. })) {
                    self.strip_last_look();
                    self.last_look = Some((self.history.len(), update.clone()));
                }
                self.history.push(bytes.clone());
            }
        }
        let feed = matches!(update, Update::Feed(_));
        if let Serving::Live(model) = &mut self.serving {
            model.apply(update);
        }
        self.broadcast(&bytes, feed);
    }

    /// Replaces the latest look in the catch-up by the same look without pixels.
    fn strip_last_look(&mut self) {
        let Some((at, mut look)) = self.last_look.take() else {
            return;
        };
        for view in look.views_mut() {
            let frame = &mut Arc::make_mut(view).frame;
            frame.colour = Vec::new();
            frame.depth = Vec::new();
        }
        if let Some(bytes) = encoded(&ServerMessage::Update(look))
            && let Some(slot) = self.history.get_mut(at)
        {
            *slot = bytes;
        }
    }

    /// Answers the commands the harvester has not answered within [`ANSWER_TIMEOUT`].
    pub fn expire(&mut self, now: Instant) {
        while let Some(first) = self.in_flight.front()
            && now.duration_since(first.sent) > ANSWER_TIMEOUT
        {
            if let Some(late) = self.in_flight.pop_front() {
                let why = Refusal::NoAnswer {
                    command: late.command,
                    seconds: ANSWER_TIMEOUT.as_secs(),
                };
                self.reply(late.browser, late.id, Err(why));
            }
        }
    }

    /// A text message from `browser`.
    pub fn handle(&mut self, browser: BrowserId, text: &str, now: Instant) {
        if text.len() > MAX_CLIENT_MESSAGE {
            self.refuse(browser, Refusal::TooLong { bytes: text.len() });
            return;
        }
        let message: ClientMessage = match serde_json::from_str(text) {
            Ok(m) => m,
            Err(e) => {
                self.refuse(browser, Refusal::NotAMessage(e.to_string()));
                return;
            }
        };
        let id = message.id();
        let outcome = match message {
            ClientMessage::TakeControl { .. } => self.take_control(browser),
            ClientMessage::ReleaseControl { .. } => self.release_control(browser),
            ClientMessage::Pixels { frames, .. } => match self.pixels(browser, &frames) {
                // Answered by the pixels themselves.
                Ok(()) => return,
                Err(why) => Err(why),
            },
            ClientMessage::Act { action, .. } => match self.act(browser, id, action, now) {
                // Answered when the harvester has taken or refused it.
                Ok(true) => return,
                Ok(false) => Ok(()),
                Err(why) => Err(why),
            },
        };
        self.reply(browser, id, outcome);
    }

    /// A binary message from `browser`: the protocol has none.
    pub fn refuse_binary(&mut self, browser: BrowserId, len: usize) {
        self.refuse(browser, Refusal::Binary { bytes: len });
    }

    /// Sends `browser` the recorded pixels of `frames`, in order.
    fn pixels(&mut self, browser: BrowserId, frames: &[WantedFrame]) -> Result<(), Refusal> {
        let Serving::Review(recorded) = &self.serving else {
            return Err(Refusal::Live);
        };
        if frames.len() > MAX_FRAMES_ASKED {
            return Err(Refusal::TooManyFrames {
                asked: frames.len(),
            });
        }
        let recorded = recorded.clone();
        for wanted in frames {
            if let Some(bytes) = recorded.pixels(wanted) {
                self.send_to(browser, &bytes, false);
            }
        }
        Ok(())
    }

    fn take_control(&mut self, browser: BrowserId) -> Result<(), Refusal> {
        let rights = self.browsers.get(&browser).map(|b| b.rights);
        if self.welcome.served != Served::Live {
            return Err(Refusal::Recording);
        }
        if rights != Some(Rights::Command) {
            return Err(Refusal::ViewOnly);
        }
        match self.controller {
            Some(holder) if holder == browser => Ok(()),
            Some(holder) => Err(self.held_by(holder)),
            None => {
                self.controller = Some(browser);
                self.send_control();
                if let (Some(commander), Some(name)) = (self.commander(), self.name(browser)) {
                    commander.note(Level::Info, format!("{name} took control"));
                }
                Ok(())
            }
        }
    }

    fn release_control(&mut self, browser: BrowserId) -> Result<(), Refusal> {
        if self.controller != Some(browser) {
            return Err(Refusal::NotHolding);
        }
        self.controller = None;
        self.send_control();
        if let (Some(commander), Some(name)) = (self.commander(), self.name(browser)) {
            commander.note(Level::Info, format!("{name} released control"));
        }
        Ok(())
    }

    /// Carries out `action` for `browser`: `Ok(true)` when a command went to the harvester and
    /// its answer is awaited, `Ok(false)` when it is done, or why it was refused (nothing was
    /// sent). An e-stop is taken from any browser that may command, control or not.
    fn act(
        &mut self,
        browser: BrowserId,
        id: u64,
        action: Action,
        now: Instant,
    ) -> Result<bool, Refusal> {
        let rights = self.browsers.get(&browser).map(|b| b.rights);
        if self.welcome.served != Served::Live {
            return Err(Refusal::Recording);
        }
        if rights != Some(Rights::Command) {
            return Err(Refusal::ViewOnly);
        }
        let estop = action == Action::Command(Command::EStop);
        if self.controller != Some(browser) && !estop {
            return Err(match self.controller {
                Some(holder) => self.held_by(holder),
                None => Refusal::TakeControlFirst,
            });
        }
        let commander = self.commander().ok_or(Refusal::NoSession)?;
        let name = self.name(browser).unwrap_or("a browser").to_string();
        match action {
            Action::Command(command) => {
                let Serving::Live(model) = &self.serving else {
                    return Err(Refusal::Recording);
                };
                model.admissible(command).map_err(|why| Refusal::NotNow {
                    command,
                    why: why.to_string(),
                })?;
                commander.note(Level::Info, format!("{name}: {command}"));
                commander.command(command);
                self.in_flight.push_back(InFlight {
                    browser,
                    id,
                    command,
                    sent: now,
                });
                Ok(true)
            }
            Action::Start => {
                commander.note(Level::Info, format!("{name}: Start"));
                commander
                    .start()
                    .map(|()| false)
                    .map_err(|e| Refusal::CannotStart(e.to_string()))
            }
            Action::Jog(jog) => {
                commander.note(Level::Info, format!("{name}: jog {jog:?}"));
                commander.jog(jog);
                Ok(false)
            }
            Action::NextRow => {
                let Serving::Live(model) = &self.serving else {
                    return Err(Refusal::Recording);
                };
                if !model.row_over() {
                    return Err(Refusal::RowNotOver);
                }
                commander.note(Level::Info, format!("{name}: next row"));
                // The robot's console opens it (it owns the session); the browsers get a Reset.
                self.requests.push(Action::NextRow);
                if let Some(wake) = &self.wake {
                    wake();
                }
                Ok(false)
            }
        }
    }

    /// Another browser, `holder`, holds control.
    fn held_by(&self, holder: BrowserId) -> Refusal {
        Refusal::HeldBy(self.name(holder).unwrap_or("another browser").to_string())
    }

    fn commander(&self) -> Option<Arc<dyn Commander>> {
        self.commander.as_ref().and_then(Weak::upgrade)
    }

    fn control(&self) -> Control {
        Control {
            holder: self
                .controller
                .and_then(|c| self.name(c))
                .map(str::to_string),
        }
    }

    fn send_control(&mut self) {
        if let Some(bytes) = encoded(&ServerMessage::Control(self.control())) {
            self.broadcast(&bytes, false);
        }
    }

    fn reply(&mut self, browser: BrowserId, id: u64, outcome: Result<(), Refusal>) {
        if let Some(bytes) = encoded(&ServerMessage::Reply { id, outcome }) {
            self.send_to(browser, &bytes, false);
        }
    }

    fn refuse(&mut self, browser: BrowserId, why: Refusal) {
        if let Some(bytes) = encoded(&ServerMessage::Refused(why)) {
            self.send_to(browser, &bytes, false);
        }
    }

    fn broadcast(&mut self, bytes: &Bytes, sheddable: bool) {
        let ids: Vec<BrowserId> = self.browsers.keys().copied().collect();
        for id in ids {
            self.send_to(id, bytes, sheddable);
        }
    }

    /// Queues `bytes` for `browser`; a sheddable message is skipped for a browser already far
    /// behind, and a browser whose queue is full is let go.
    fn send_to(&mut self, browser: BrowserId, bytes: &Bytes, sheddable: bool) {
        let Some(b) = self.browsers.get(&browser) else {
            return;
        };
        if sheddable && b.queue.capacity() < QUEUE / 2 {
            return;
        }
        if b.queue.try_send(Message::Binary(bytes.clone())).is_err() {
            // Dropping its queue ends its connection (the connection says why).
            self.leave(browser, "it fell too far behind");
        }
    }
}

/// The kind of steady update `update` is, if it is one.
fn steady_kind(update: &Update) -> Option<Steady> {
    match update {
        Update::Live(_) => Some(Steady::Live),
        Update::Teleop(_) => Some(Steady::Teleop),
        Update::Recording(..) => Some(Steady::Recording),
        Update::Feed(view) => Some(Steady::Feed(view.camera.clone())),
        _ => None,
    }
}

/// `message` encoded; a message that cannot be is logged and skipped (a frame whose pixels the
/// encoder refuses must not stop the rest).
fn encoded(message: &ServerMessage) -> Option<Bytes> {
    match encode(message) {
        Ok(bytes) => Some(Bytes::from(bytes)),
        Err(e) => {
            tracing::warn!("web: cannot send an update: {e}");
            None
        }
    }
}
