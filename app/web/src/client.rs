//! The web console's side of the link, apart from the browser: what it makes of the server's
//! messages (a model built from the welcome's rig, folded from the updates), what it may send
//! (its token's rights, whether it holds control), and what became of what it sent. A recorded
//! session under review comes in parts into a [`Playback`] of the browser's own, whose frames'
//! pixels it asks the server for.

use std::collections::HashMap;
use std::path::Path;
use std::sync::Arc;

use thiserror::Error;
use vader_core::harvest::Command;
use vader_core::robot::{Rig, RigError};
use vader_ui::action::Action;
use vader_ui::flow::{Level, Source};
use vader_ui::model::ConsoleModel;
use vader_ui::playback::{Named, Playback};
use vader_ui::remote::{
    ClientMessage, Control, RecordedPart, Rights, Served, ServerMessage, Welcome,
};
use vader_ui::view::Mode;

use crate::review::RemoteFrames;

/// A recorded session's playback in the browser.
pub type WebPlayback = Playback<RemoteFrames>;

/// Why the client cannot show the session.
#[derive(Debug, Error)]
pub enum ClientError {
    /// The welcome's rig does not load.
    #[error("the server's rig does not load: {0}")]
    Rig(#[source] RigError),
    /// An update came before the welcome.
    #[error("the server sent {0} before its welcome")]
    Early(&'static str),
    /// A recorded part came out of order (or on a live session).
    #[error("a recorded part from update {first} came where update {expected} was due")]
    Gap {
        /// Where the part begins.
        first: usize,
        /// Where it should have.
        expected: usize,
    },
}

/// The link's state as the page shows it.
#[derive(Debug, Clone, PartialEq)]
pub enum Link {
    /// The socket is opening, or open and the welcome has not come.
    Connecting,
    /// Welcomed: the session is shown.
    Open,
    /// Closed, with why (the page must be reloaded to connect again).
    Closed(String),
}

/// What the browser knows of the served session.
pub struct Client {
    welcome: Option<Welcome>,
    model: Option<ConsoleModel>,
    control: Control,
    link: Link,
    next_id: u64,
    /// What each message sent and not yet answered asked for, in words.
    pending: HashMap<u64, String>,
    /// Bumped when the model is new (welcome, reset): the panels start afresh.
    generation: u64,
    /// The recorded session under review, as much of it as has come.
    review: Option<WebPlayback>,
    /// Updates of the recording received so far.
    recorded: usize,
}

impl Default for Client {
    fn default() -> Self {
        Self::new()
    }
}

impl Client {
    /// A client whose socket is opening.
    pub fn new() -> Self {
        Client {
            welcome: None,
            model: None,
            control: Control { holder: None },
            link: Link::Connecting,
            next_id: 1,
            pending: HashMap::new(),
            generation: 0,
            review: None,
            recorded: 0,
        }
    }

    /// Takes one message from the server.
    pub fn receive(&mut self, message: ServerMessage) -> Result<(), ClientError> {
        match message {
            ServerMessage::Welcome(welcome) => {
                let rig = Rig::from_strs(
                    &welcome.rig_toml,
                    &welcome.urdf,
                    Path::new("rig.toml (from the server)"),
                    Path::new("robot.urdf (from the server)"),
                )
                .map_err(ClientError::Rig)?;
                self.model = Some(ConsoleModel::new(
                    Arc::new(rig),
                    welcome.settings,
                    welcome.same_pepper,
                ));
                self.welcome = Some(*welcome);
                self.link = Link::Open;
                self.generation += 1;
            }
            ServerMessage::Reset => {
                let model = self.model.as_ref().ok_or(ClientError::Early("a reset"))?;
                let welcome = self.welcome.as_ref().ok_or(ClientError::Early("a reset"))?;
                self.model = Some(ConsoleModel::new(
                    model.rig.clone(),
                    welcome.settings,
                    welcome.same_pepper,
                ));
                self.generation += 1;
            }
            ServerMessage::Update(update) => {
                self.model
                    .as_mut()
                    .ok_or(ClientError::Early("an update"))?
                    .apply(update);
            }
            ServerMessage::Control(control) => self.control = control,
            ServerMessage::Reply { id, outcome } => {
                let asked = self.pending.remove(&id).unwrap_or_else(|| format!("#{id}"));
                if let Err(why) = outcome {
                    self.note(Level::Warn, format!("the robot refused {asked}: {why}"));
                }
            }
            ServerMessage::Refused(why) => {
                self.note(
                    Level::Warn,
                    format!("the robot could not read a message: {why}"),
                );
            }
            ServerMessage::Recorded(part) => self.recorded_part(part)?,
            ServerMessage::Pixels(pixels) => {
                let result = self
                    .review
                    .as_mut()
                    .ok_or(ClientError::Early("a recorded frame"))?
                    .frames_mut()
                    .arrived(&pixels);
                if let Err(why) = result {
                    let camera = pixels.camera;
                    self.note(Level::Warn, format!("{camera}'s recorded frame: {why}"));
                }
            }
        }
        Ok(())
    }

    /// The next part of the recorded session.
    fn recorded_part(&mut self, part: RecordedPart) -> Result<(), ClientError> {
        let welcome = self
            .welcome
            .as_ref()
            .ok_or(ClientError::Early("a recording"))?;
        if welcome.served != Served::Review || part.first != self.recorded {
            return Err(ClientError::Gap {
                first: part.first,
                expected: self.recorded,
            });
        }
        self.recorded += part.updates.len();
        match &mut self.review {
            Some(playback) => playback.extend(part.updates),
            None => {
                let named = Named {
                    file: part.file.clone(),
                    place: format!("{} on the robot's computer", part.file),
                    to_live: "This browser shows the live robot when its console serves it \
                              (`vader --web-listen`)."
                        .into(),
                };
                self.review = Some(Playback::new(
                    named,
                    part.updates,
                    part.total,
                    RemoteFrames::default(),
                ));
            }
        }
        Ok(())
    }

    /// The link closed (or failed), with why.
    pub fn closed(&mut self, why: String) {
        self.note(Level::Error, format!("link lost: {why}"));
        self.link = Link::Closed(why);
    }

    /// A line of the browser's own in the log (the server never sees it).
    fn note(&mut self, level: Level, text: String) {
        if let Some(model) = &mut self.model {
            model.log(level, Source::Operator, text);
        }
    }

    /// The link's state.
    pub fn link(&self) -> &Link {
        &self.link
    }

    /// The welcome, once it came.
    pub fn welcome(&self) -> Option<&Welcome> {
        self.welcome.as_ref()
    }

    /// Who commands.
    pub fn control(&self) -> &Control {
        &self.control
    }

    /// The model, once welcomed.
    pub fn model(&self) -> Option<&ConsoleModel> {
        self.model.as_ref()
    }

    /// The same, to change (the panels' settings, the browser's own log lines).
    pub fn model_mut(&mut self) -> Option<&mut ConsoleModel> {
        self.model.as_mut()
    }

    /// The recorded session under review, once its first part came.
    pub fn playback(&self) -> Option<&WebPlayback> {
        self.review.as_ref()
    }

    /// Brings the model to the review cursor (see [`Playback::update`]); the messages asking
    /// for the pixels of the frames it shows; and whether the page must keep repainting.
    pub fn review_frame(&mut self) -> (Vec<ClientMessage>, bool) {
        let (Some(playback), Some(model), Some(welcome)) =
            (&mut self.review, &mut self.model, &self.welcome)
        else {
            return (Vec::new(), false);
        };
        let (rig, settings, same) = (model.rig.clone(), welcome.settings, welcome.same_pepper);
        playback.update(model, || ConsoleModel::new(rig, settings, same));
        let busy = playback.busy();
        let asks = playback.frames_mut().take_wanted();
        let messages = asks
            .into_iter()
            .map(|frames| {
                let id = self.next_id;
                self.next_id += 1;
                ClientMessage::Pixels { id, frames }
            })
            .collect();
        (messages, busy)
    }

    /// The same, for the review bar to move its cursor.
    pub fn playback_mut(&mut self) -> Option<&mut WebPlayback> {
        self.review.as_mut()
    }

    /// Counts new models: the panels are rebuilt when it changes.
    pub fn generation(&self) -> u64 {
        self.generation
    }

    /// Whether this browser may command at all (its token).
    pub fn may_command(&self) -> bool {
        self.welcome.as_ref().is_some_and(|w| {
            w.rights == Rights::Command && w.served == Served::Live && self.link == Link::Open
        })
    }

    /// Whether this browser holds control now.
    pub fn holds_control(&self) -> bool {
        self.may_command()
            && self.control.holder.as_deref() == self.welcome.as_ref().map(|w| w.you.as_str())
    }

    /// How the panels are drawn: commanding only while holding control.
    pub fn mode(&self) -> Mode {
        if self.holds_control() {
            Mode::Live
        } else {
            Mode::Watch
        }
    }

    fn send(&mut self, asked: String, make: impl FnOnce(u64) -> ClientMessage) -> ClientMessage {
        let id = self.next_id;
        self.next_id += 1;
        self.pending.insert(id, asked);
        make(id)
    }

    /// The message asking for control.
    pub fn take_control(&mut self) -> Option<ClientMessage> {
        self.may_command().then(|| {
            self.send("taking control".into(), |id| ClientMessage::TakeControl {
                id,
            })
        })
    }

    /// The message giving control back.
    pub fn release_control(&mut self) -> Option<ClientMessage> {
        self.holds_control().then(|| {
            self.send("releasing control".into(), |id| {
                ClientMessage::ReleaseControl { id }
            })
        })
    }

    /// The message carrying the operator's click, if this browser may send it: while holding
    /// control, or an e-stop from any browser that may command (the robot's hardware e-stop
    /// stays the one that counts; this one is a convenience that nothing should stand in front
    /// of).
    pub fn act(&mut self, action: Action) -> Option<ClientMessage> {
        let estop = action == Action::Command(Command::EStop);
        if !(self.holds_control() || (estop && self.may_command())) {
            return None;
        }
        let asked = match action {
            Action::Command(command) => command.to_string(),
            Action::Start => "Start".into(),
            Action::Jog(_) => "a jog step".into(),
            Action::NextRow => "the next row".into(),
        };
        Some(self.send(asked, |id| ClientMessage::Act { id, action }))
    }
}

#[cfg(test)]
mod tests {
    use vader_core::harvest::HarvestOptions;
    use vader_ui::flow::Update;
    use vader_ui::model::Settings;
    use vader_ui::remote::Refusal;

    use super::*;

    fn welcome(you: &str, rights: Rights) -> ServerMessage {
        welcome_to(you, rights, Served::Live)
    }

    fn welcome_to(you: &str, rights: Rights, served: Served) -> ServerMessage {
        let assets = concat!(env!("CARGO_MANIFEST_DIR"), "/../../assets");
        let rig_toml = std::fs::read_to_string(format!("{assets}/rig.toml")).unwrap();
        let urdf = std::fs::read_to_string(format!("{assets}/robot/xarm7.urdf")).unwrap();
        let harvest = HarvestOptions::default();
        ServerMessage::Welcome(Box::new(Welcome {
            you: you.into(),
            rights,
            served,
            rig_toml,
            urdf,
            settings: Settings {
                gates: harvest.gates,
                rule: harvest.rule,
                speed_percent: 100,
            },
            same_pepper: harvest.same_pepper,
        }))
    }

    fn holding(holder: &str) -> ServerMessage {
        ServerMessage::Control(Control {
            holder: Some(holder.into()),
        })
    }

    #[test]
    fn a_viewer_sends_nothing_not_even_an_estop() {
        let mut client = Client::new();
        client.receive(welcome("browser 1", Rights::View)).unwrap();
        client.receive(holding("browser 1")).unwrap();
        assert!(client.take_control().is_none());
        assert!(client.act(Action::Command(Command::EStop)).is_none());
        assert_eq!(client.mode(), Mode::Watch);
    }

    #[test]
    fn a_commander_commands_only_while_holding_control_but_estops_always() {
        let mut client = Client::new();
        client
            .receive(welcome("browser 2", Rights::Command))
            .unwrap();
        assert!(client.act(Action::Command(Command::Pause)).is_none());
        assert!(client.act(Action::Command(Command::EStop)).is_some());
        client.receive(holding("browser 7")).unwrap();
        assert!(
            client.act(Action::Start).is_none(),
            "another browser holds it"
        );
        client.receive(holding("browser 2")).unwrap();
        assert_eq!(client.mode(), Mode::Live);
        let Some(ClientMessage::Act { id, action }) = client.act(Action::Start) else {
            panic!("no message");
        };
        assert_eq!(action, Action::Start);
        client
            .receive(ServerMessage::Reply {
                id,
                outcome: Err(Refusal::TakeControlFirst),
            })
            .unwrap();
        let log = &client.model_mut().unwrap().log;
        assert!(
            log.iter().any(|l| l.level == Level::Warn),
            "the refusal is in the log"
        );
    }

    #[test]
    fn updates_before_the_welcome_are_an_error_and_a_lost_link_stops_commands() {
        let mut client = Client::new();
        let update = ServerMessage::Reset;
        assert!(matches!(client.receive(update), Err(ClientError::Early(_))));
        client
            .receive(welcome("browser 3", Rights::Command))
            .unwrap();
        client.receive(holding("browser 3")).unwrap();
        client.closed("the robot went away".into());
        assert!(client.act(Action::Command(Command::EStop)).is_none());
        assert_eq!(client.link(), &Link::Closed("the robot went away".into()));
    }

    /// A 16x8 frame of `camera` at `stamp`, s, without its pixels (as a recording sends it).
    fn bare_view(camera: &str, stamp: f64) -> vader_core::harvest::View {
        use vader_core::camera::Intrinsics;
        vader_core::harvest::View {
            camera: camera.into(),
            frame: vader_core::hal::RgbdFrame {
                stamp,
                intrinsics: Intrinsics {
                    width: 16,
                    height: 8,
                    fx: 10.0,
                    fy: 10.0,
                    cx: 8.0,
                    cy: 4.0,
                },
                colour: Vec::new(),
                depth: Vec::new(),
                depth_scale: 1e-4,
                camera_pose: nalgebra::Isometry3::identity(),
                truth: None,
            },
            detections: Vec::new(),
        }
    }

    fn part(first: usize, total: usize, updates: Vec<(f64, Update)>) -> ServerMessage {
        ServerMessage::Recorded(RecordedPart {
            file: "s.mcap".into(),
            first,
            total,
            updates,
        })
    }

    #[test]
    fn a_review_comes_in_parts_and_asks_for_the_pixels_its_panels_show() {
        use vader_ui::flow::LogEntry;
        use vader_ui::remote::FramePixels;
        let mut client = Client::new();
        client
            .receive(welcome_to("browser 4", Rights::Command, Served::Review))
            .unwrap();
        assert!(!client.may_command(), "a recording takes no commands");
        let camera = "gripper camera";
        let feed = Update::Feed(Arc::new(bare_view(camera, 0.5)));
        client.receive(part(0, 2, vec![(0.5, feed)])).unwrap();
        assert!(client.playback().unwrap().arrived() < 1.0);
        // A part out of order is refused, not folded in the wrong place.
        assert!(matches!(
            client.receive(part(5, 6, Vec::new())),
            Err(ClientError::Gap {
                first: 5,
                expected: 1
            })
        ));
        let log = Update::Log(LogEntry {
            at: 1.0,
            level: Level::Info,
            source: Source::Harvester,
            text: "cycle 1 harvested".into(),
        });
        client.receive(part(1, 2, vec![(1.0, log)])).unwrap();
        assert_eq!(client.playback().unwrap().arrived(), 1.0);
        // At the start nothing is shown, nothing is asked for.
        let (asks, _) = client.review_frame();
        assert!(asks.is_empty());
        client.playback_mut().unwrap().seek(0.7);
        let (asks, busy) = client.review_frame();
        assert!(busy, "its frame is on its way");
        let [ClientMessage::Pixels { frames, .. }] = asks.as_slice() else {
            panic!("{asks:?}");
        };
        assert_eq!(frames.len(), 1);
        assert_eq!(
            (frames[0].camera.as_str(), frames[0].depth),
            (camera, false)
        );
        // Asked once, not every frame.
        assert!(client.review_frame().0.is_empty());
        let colour = image::RgbImage::from_pixel(16, 8, image::Rgb([200, 40, 40]));
        let mut jpeg = Vec::new();
        image::DynamicImage::from(colour)
            .write_to(
                &mut std::io::Cursor::new(&mut jpeg),
                image::ImageFormat::Jpeg,
            )
            .unwrap();
        client
            .receive(ServerMessage::Pixels(FramePixels {
                camera: camera.into(),
                stamp: frames[0].stamp,
                colour: jpeg,
                depth: Vec::new(),
            }))
            .unwrap();
        client.review_frame();
        let shown = client.model().unwrap().feeds[0].as_ref().unwrap();
        assert_eq!(shown.view.frame.colour.len(), 16 * 8 * 3);
        assert!(shown.view.frame.colour[0] > 150, "the recorded red");
        // Back to the start and forward again: the frame is kept, not asked for again.
        client.playback_mut().unwrap().seek(0.0);
        client.review_frame();
        client.playback_mut().unwrap().seek(1.0);
        let (asks, _) = client.review_frame();
        assert!(asks.is_empty(), "{asks:?}");
        let model = client.model().unwrap();
        assert!(model.feeds[0].as_ref().unwrap().view.frame.colour.len() == 16 * 8 * 3);
        assert!(model.log.iter().any(|l| l.text == "cycle 1 harvested"));
    }
}
